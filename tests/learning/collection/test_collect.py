"""Demonstration collection: the recorder against what the policy is given, and `collect` into a
LeRobotDataset read back with LeRobot's own loader, resumed, and rolled back after a hard stop."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import GROUND_TRUTH, sim_profile
from harvest_bt.drivers.sim.canopies import mixed_canopy_params
from harvest_bt.learning.collection.collect import PRESET_SEEDS, CollectReport, episode_seed
from harvest_bt.learning.collection.collect import collect as _collect
from harvest_bt.learning.collection.dataset import CHECKPOINT_FILE, LOG_FILE
from harvest_bt.learning.collection.recorder import DemoRecorder
from harvest_bt.learning.collection.schema import (ACTION_NAMES, DATASET_FEATURES, ENV_NAMES, FPS, REPO_ID,
                                                   STATE_NAMES, TASK)
from harvest_bt.policy.features import ACTION_KEY, ENV_KEY, IMAGE_KEY, MASK_KEY, STATE_KEY, downscale, mask_image
from harvest_bt.run import run_tree

SHAPE = (48, 64)  # small images keep the test fast; the default is 240×320
K = 50            # actions per policy query (trees/params.yaml)


def collect(out_dir, episodes, **options):
    """:func:`~harvest_bt.learning.collection.collect.collect` on the sim's ground-truth detector
    (fast, and what these tests are not about; the learned default is tested in test_collect_detector)."""
    return _collect(out_dir, episodes, **{"detector": GROUND_TRUTH, **options})


def test_features_and_seeds():
    features = DATASET_FEATURES((240, 320))
    assert features[IMAGE_KEY]["shape"] == (240, 320, 3) and features[IMAGE_KEY]["dtype"] == "video"
    assert features[STATE_KEY] == {"dtype": "float32", "shape": (7,), "names": STATE_NAMES}
    assert features[ENV_KEY]["shape"] == (8,) and features[ENV_KEY]["names"] == ENV_NAMES
    assert features[ACTION_KEY]["shape"] == (7,) and features[ACTION_KEY]["names"] == ACTION_NAMES
    assert DATASET_FEATURES((240, 320), use_videos=False)[IMAGE_KEY]["dtype"] == "image"
    assert MASK_KEY not in features
    assert DATASET_FEATURES((240, 320), masks=True)[MASK_KEY] == features[IMAGE_KEY]
    union = mask_image([np.eye(4, dtype=bool), np.fliplr(np.eye(4, dtype=bool))], (4, 4))
    assert union.shape == (4, 4, 3) and union.dtype == np.uint8
    assert np.array_equal(union[..., 0], 255 * (np.eye(4) + np.fliplr(np.eye(4)) > 0)) and not mask_image([], (2, 3)).any()
    with pytest.raises(ValueError, match="mask of shape"):
        mask_image([np.ones((3, 3), bool)], (4, 4))
    rgb = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    small = downscale(rgb, (240, 320))
    assert small.shape == (240, 320, 3) and small.dtype == np.uint8
    assert abs(float(small.mean()) - float(rgb.mean())) < 1.0  # area averaging keeps the mean
    seeds = [episode_seed(0, i) for i in range(200)]
    assert seeds == [episode_seed(0, i) for i in range(200)] and len(set(seeds)) == 200
    assert not set(seeds) & PRESET_SEEDS and episode_seed(1, 0) != episode_seed(0, 0)


class Spy:
    """The demonstrator, remembering what QueryPolicy gave it (masks too: it says it uses them)."""

    uses_masks = True

    def __init__(self, inner):
        self.inner, self.name, self.calls = inner, inner.name, []

    def reset(self):
        self.inner.reset()

    def predict(self, rgb, x_t, e_t, masks=None):
        self.calls.append((np.array(rgb), np.array(x_t), np.array(e_t), np.array(masks)))
        return self.inner.predict(rgb, x_t, e_t)


def sim_drivers(seed):
    profile = sim_profile(policy={"type": "demonstrator"}, layout=None)  # the scripted one, not the shipped ACT
    return profile.build(seed=seed)


def test_the_recorder_takes_what_the_policy_is_given_and_does_not_change_the_run(library):
    seed = episode_seed(0, 1)
    drivers = sim_drivers(seed)
    drivers.policy = Spy(drivers.policy)
    drivers.detector.dropout = 0.0  # every fruit detected: the recorded masks are then the detector's
    recorder = DemoRecorder(drivers, SHAPE, masks=True)
    with recorder:
        report = run_tree(library, "harvest", drivers, overrides={"max_attempts": 1})
    assert "execute_action" not in vars(drivers.motion)  # detached
    assert report.error is None and report.attempts[0]["success"], report.attempts
    frames, calls = recorder.frames, drivers.policy.calls
    # one frame per policy action, only in the policy phase: each query starts a chunk of ≤ k actions
    queries = [i for i, f in enumerate(frames) if f.query]
    assert queries == list(range(0, len(frames), K)) and len(queries) == len(calls)
    assert np.allclose(np.diff([f.stamp for f in frames]), 1.0 / FPS, atol=1e-6)
    for i, (rgb, x_t, e_t, masks) in zip(queries, calls):
        f = frames[i]
        assert np.array_equal(f.state, x_t) and np.array_equal(f.env, e_t)
        assert np.array_equal(f.image, downscale(rgb, SHAPE))  # the camera's pixels, downscaled
        # QueryPolicy gave the union of the detected masks; the recorder took the same view's masks
        assert masks.shape == rgb.shape and set(np.unique(masks)) <= {0, 255} and masks.any()
        assert np.array_equal(f.masks, downscale(masks, SHAPE))
    env = np.array([f.env for f in frames])
    state = np.array([f.state for f in frames])
    assert np.allclose(env[:, :3], env[:, 3:6] - state[:, :3], atol=1e-6)  # eq. (9)
    # the held target changes only when tracking runs, i.e. at a query
    changed = np.nonzero(np.any(np.diff(env[:, 3:], axis=0) != 0, axis=1))[0] + 1
    assert set(changed) <= set(queries)
    g = np.array([f.action[6] for f in frames])  # the sim profile's demonstrator parts the leaves:
    assert g[0] == pytest.approx(0.1) and (g[:-1] == 1.0).any() and g[-1] == 0.0  # nearly closed, open, closed
    # the same run without a recorder: the same attempt, to the millimetre and the tick
    plain_drivers = sim_drivers(seed)
    plain_drivers.detector.dropout = 0.0
    plain = run_tree(library, "harvest", plain_drivers, overrides={"max_attempts": 1})
    assert plain.attempts == report.attempts and plain.result.ticks == report.result.ticks


def load(root: Path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(REPO_ID, root=root)


def columns(ds) -> dict[str, np.ndarray]:
    hf = ds.hf_dataset.with_format("numpy")
    return {k: np.asarray(hf[k]) for k in (STATE_KEY, ENV_KEY, ACTION_KEY, "episode_index", "frame_index")}


def test_collect_loads_in_lerobot_and_resumes(tmp_path):
    root = tmp_path / "demos"
    report = collect(root, 2, seed=0, progress=False, image_shape=SHAPE)
    assert isinstance(report, CollectReport)
    assert (report.kept, report.total_episodes, report.complete, report.interrupted) == (2, 2, True, False)
    assert report.kept + report.dropped == report.tries == len((root / LOG_FILE).read_text().splitlines())
    assert sum(report.reasons.values()) == report.dropped

    ds = load(root)
    assert ds.fps == FPS and ds.num_episodes == 2 and ds.num_frames == report.frames
    features = ds.meta.features
    assert features[IMAGE_KEY]["dtype"] == "video" and tuple(features[IMAGE_KEY]["shape"]) == (*SHAPE, 3)
    assert features[MASK_KEY]["dtype"] == "video" and tuple(features[MASK_KEY]["shape"]) == (*SHAPE, 3)
    for key, names in ((STATE_KEY, STATE_NAMES), (ENV_KEY, ENV_NAMES), (ACTION_KEY, ACTION_NAMES)):
        assert features[key]["dtype"] == "float32" and list(features[key]["names"]) == names
    item = ds[0]
    assert tuple(item[IMAGE_KEY].shape) == (3, *SHAPE) and item[IMAGE_KEY].max() <= 1.0
    assert tuple(item[STATE_KEY].shape) == (7,) and tuple(item[ENV_KEY].shape) == (8,)
    assert tuple(item[ACTION_KEY].shape) == (7,) and str(item[ACTION_KEY].dtype) == "torch.float32"
    assert item["task"] == TASK
    assert float(item[IMAGE_KEY].std()) > 0.02  # a real picture, not a blank frame
    mask = item[MASK_KEY].numpy()  # a grey image (the codec), bright on the fruits, dark elsewhere
    assert mask.shape == (3, *SHAPE) and 0.01 < float((mask > 0.5).mean()) < 0.6
    assert np.allclose(mask[0], mask[1], atol=0.1) and np.allclose(mask[0], mask[2], atol=0.1)

    cols = columns(ds)
    env, state, action = cols[ENV_KEY], cols[STATE_KEY], cols[ACTION_KEY]
    assert np.allclose(env[:, :3], env[:, 3:6] - state[:, :3], atol=1e-5)  # e_t[0:3] = P̂ − p
    assert set(np.unique(env[:, 6])) <= {0.0, 1.0} and np.all((env[:, 7] >= 0) & (env[:, 7] <= 1))
    for ep in range(2):
        sel = cols["episode_index"] == ep
        e, s, a, fi = env[sel], state[sel], action[sel], cols["frame_index"][sel]
        assert np.array_equal(fi, np.arange(len(fi))) and len(fi) > K // 2
        # P̂ only changes where a chunk starts (a query: every k frames)
        changed = np.nonzero(np.any(np.diff(e[:, 3:6], axis=0) != 0, axis=1))[0] + 1
        assert np.all(changed % K == 0), changed
        # the actions move the hand: the summed Δp is where the TCP went (tracking lag aside)
        assert np.linalg.norm(s[-1, :3] - s[0, :3] - a[:-1, :3].sum(0)) < 0.01
        # the approach ends near the held harvest point, closing
        assert np.linalg.norm(e[-1, :3]) < 0.06 and a[-1, 6] == 0.0
    first = {k: v.copy() for k, v in cols.items()}
    first_image = ds[ds.num_frames - 1][IMAGE_KEY].numpy()
    del ds

    # LeRobot's own viewer reads it: lerobot-dataset-viz writes an episode's Rerun recording
    viz = Path(sys.executable).with_name("lerobot-dataset-viz")
    done = subprocess.run([str(viz), "--repo-id", REPO_ID, "--root", str(root), "--episode-index", "1",
                           "--save", "1", "--output-dir", str(tmp_path / "viz"), "--num-workers", "0"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    rrd = tmp_path / "viz" / f"{REPO_ID.replace('/', '_')}_episode_1.rrd"
    assert rrd.is_file() and rrd.stat().st_size > 10_000

    with pytest.raises(FileExistsError):
        collect(root, 3, seed=0, progress=False, image_shape=SHAPE, resume=False)
    with pytest.raises(ValueError, match="other settings"):
        collect(root, 3, seed=1, progress=False, image_shape=SHAPE)
    with pytest.raises(TypeError, match="unknown option"):
        collect(root, 3, progress=False, image_shpae=SHAPE)
    with pytest.raises(ValueError, match="layouts: 'mixed' → None"):  # collected on mixed canopies
        collect(root, 3, seed=0, progress=False, image_shape=SHAPE, layouts="fixed")
    with pytest.raises(ValueError, match="layouts: 'mixed' → 'occluded'"):
        collect(root, 3, seed=0, progress=False, image_shape=SHAPE, layouts="occluded")
    with pytest.raises(ValueError, match="layouts must be one of mixed, occluded, fixed, got 'jungle'"):
        collect(root, 3, seed=0, progress=False, image_shape=SHAPE, layouts="jungle")

    more = collect(root, 3, seed=0, progress=False, image_shape=SHAPE)
    assert (more.kept, more.resumed_from, more.total_episodes) == (1, 2, 3)
    ds = load(root)
    assert ds.num_episodes == 3 and ds.num_frames == report.frames + more.frames
    cols = columns(ds)
    n = len(first[STATE_KEY])
    for key, value in first.items():  # the first two episodes are unchanged
        assert np.array_equal(cols[key][:n], value), key
    assert np.array_equal(ds[n - 1][IMAGE_KEY].numpy(), first_image)
    assert np.all(cols["episode_index"][n:] == 2) and ds[n]["task"] == TASK
    logged = [json.loads(line) for line in (root / LOG_FILE).read_text().splitlines()]
    assert [e["episode_index"] for e in logged if e["kept"]] == [0, 1, 2]
    assert len({e["seed"] for e in logged}) == len(logged)  # a new layout every try
    for e in logged:  # each canopy drawn from the mixed range by its seed, and built with it
        assert e["layout_params"] == mixed_canopy_params(e["seed"]) and e["fruits"] == e["layout_params"]["n_fruits"]
    del ds

    # a hard stop after the checkpoint: files and counts beyond it are rolled back on resume
    info_path = root / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    stray = root / "data" / "chunk-000" / "file-099.parquet"
    stray.write_bytes(b"PAR1 no footer")
    info_path.write_text(json.dumps(dict(info, total_episodes=4, total_frames=info["total_frames"] + 50)))
    again = collect(root, 3, seed=0, progress=False, image_shape=SHAPE)
    assert (again.tries, again.total_episodes) == (0, 3) and not stray.exists()
    assert json.loads(info_path.read_text())["total_episodes"] == 3
    assert json.loads((root / CHECKPOINT_FILE).read_text())["next_try"] == len(logged)
    assert load(root).num_episodes == 3


def test_failed_demonstrations_are_dropped_with_their_reason(tmp_path):
    root = tmp_path / "fails"
    # a 0.5 s attempt budget ends every policy phase before the grasp
    report = collect(root, 1, progress=False, max_tries=1, image_shape=SHAPE, params={"attempt_budget": 0.5})
    assert (report.kept, report.dropped, report.tries, report.complete) == (0, 1, 1, False)
    assert report.reasons == {"budget exceeded": 1} and "budget exceeded ×1" in report.format()
    [entry] = [json.loads(line) for line in (root / LOG_FILE).read_text().splitlines()]
    assert not entry["kept"] and entry["reason"] == "budget exceeded" and entry["frames"] == 0
    assert json.loads((root / "meta" / "info.json").read_text())["total_episodes"] == 0
    # an empty dataset resumes too, with the next try
    again = collect(root, 1, progress=False, max_tries=1, image_shape=SHAPE, params={"attempt_budget": 0.5})
    assert again.dropped == 1 and json.loads((root / CHECKPOINT_FILE).read_text())["next_try"] == 2


def test_varied_targets_take_the_nearest_fruit_on_every_other_try():
    from harvest_bt.learning.collection.collect import try_overrides

    varied, scheduler = {"targets": "varied"}, {"targets": "scheduler"}
    assert try_overrides(0, varied, {"max_attempts": 1}) == {"max_attempts": 1}
    assert try_overrides(1, varied, {"max_attempts": 1}) == {"max_attempts": 1, "w_o": 0.0}
    assert try_overrides(1, scheduler, {"max_attempts": 1}) == {"max_attempts": 1}


def test_multi_attempt_collection_keeps_every_successful_attempt_as_its_own_episode(tmp_path):
    root = tmp_path / "multi"
    report = collect(root, 3, seed=3, progress=False, image_shape=SHAPE, masks=False, attempts=3)
    logged = [json.loads(line) for line in (root / LOG_FILE).read_text().splitlines()]
    assert report.tries == 1 and [e["attempt"] for e in logged] == [1, 2, 3]
    assert len({e["seed"] for e in logged}) == 1 and len({e["fruit_id"] for e in logged}) == 3  # one canopy
    kept = [e for e in logged if e["kept"]]
    assert report.kept == len(kept) == report.total_episodes and report.kept + report.dropped == 3
    assert json.loads((root / "collect_config.json").read_text())["attempts"] == 3
    ds = load(root)
    cols = columns(ds)
    env, state, action = cols[ENV_KEY], cols[STATE_KEY], cols[ACTION_KEY]
    home = state[0, :3]
    for ep, e in enumerate(kept):
        sel = cols["episode_index"] == ep
        assert sel.sum() == e["frames"] and np.array_equal(cols["frame_index"][sel], np.arange(e["frames"]))
        # each episode is one whole attempt: from the home pose, queries every k frames, ending in the close
        assert np.linalg.norm(state[sel][0, :3] - home) < 0.01
        changed = np.nonzero(np.any(np.diff(env[sel][:, 3:6], axis=0) != 0, axis=1))[0] + 1
        assert np.all(changed % K == 0), changed
        assert np.linalg.norm(env[sel][-1, :3]) < 0.06 and action[sel][-1, 6] == 0.0
    with pytest.raises(ValueError, match="other settings.*attempts"):
        collect(root, 4, seed=3, progress=False, image_shape=SHAPE, masks=False)
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="attempts must be an integer ≥ 1"):
            collect(tmp_path / "bad", 1, progress=False, attempts=bad)
    with pytest.raises(ValueError, match="take one attempt per canopy"):
        collect(tmp_path / "bad", 1, progress=False, attempts=2, offset=(0.01, 0.02))
    assert not (tmp_path / "bad").exists()


def test_collect_detector(tmp_path, capsys):
    """e_t is recorded from the profile's detector (the shipped learned one by default), which is part
    of what a collection resumes with: a dataset recorded on the ground truth, as every one before the
    learned detector was, refuses the learned default and resumes with ``--detector ground_truth``."""
    from harvest_bt.cli import main

    learned = tmp_path / "learned"
    report = _collect(learned, 1, seed=0, progress=False, image_shape=SHAPE, masks=False, max_tries=0)
    assert report.total_episodes == 0
    recorded = json.loads((learned / "collect_config.json").read_text())
    assert recorded["detector"] == {"type": "learned", "checkpoint": "shipped:hp-detector"}
    truth = tmp_path / "truth"
    collect(truth, 1, seed=0, progress=False, image_shape=SHAPE, masks=False, max_tries=0)
    assert "detector" not in json.loads((truth / "collect_config.json").read_text())
    with pytest.raises(ValueError, match="other settings \\(detector: None → {'type': 'learned'"):
        _collect(truth, 1, seed=0, progress=False, image_shape=SHAPE, masks=False, max_tries=0)
    argv = ["collect", "--episodes", "0", "--out", str(truth), "--image-shape", "48", "64", "--no-masks"]
    assert main(argv + ["--detector", "ground_truth"]) == 0  # resumed: the same settings
    capsys.readouterr()
    assert main(argv + ["--detector", str(tmp_path / "no-such-detector")]) == 2
    assert "no-such-detector" in capsys.readouterr().err
