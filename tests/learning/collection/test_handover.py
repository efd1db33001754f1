"""Recovery demonstrations: the handover policy on hand-made chunks, and `collect --learner` in the sim
with the shipped policy as the learner."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import GROUND_TRUTH
from harvest_bt.learning.collection.collect import collect as _collect
from harvest_bt.learning.collection.collect import handover_step
from harvest_bt.learning.collection.dataset import LOG_FILE
from harvest_bt.learning.collection.handover import (AttemptProgress, HandoverPolicy, OffsetDemonstrator,
                                                    draw_offset, offset_vector, state_after)
from harvest_bt.method.transforms import matrix_to_rotvec, rotvec_to_matrix
from harvest_bt.policy.features import ENV_KEY, STATE_KEY

SHAPE = (48, 64)


def collect(out_dir, episodes, **options):
    """:func:`~harvest_bt.learning.collection.collect.collect` on the sim's ground-truth detector
    (fast, and what these tests are not about; the learned default is tested in test_collect_detector)."""
    return _collect(out_dir, episodes, **{"detector": GROUND_TRUTH, **options})


def test_state_after_adds_the_displacements_and_composes_the_rotations():
    x_t = np.array([0.3, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0])
    quarter = np.array([0.0, 0.0, np.pi / 4])  # 45° about z, twice: 90°
    actions = np.array([[0.01, 0.0, 0.0, *quarter, 1.0], [0.0, 0.02, -0.01, *quarter, 0.0]])
    x = state_after(x_t, actions)
    assert np.allclose(x[:3], [0.31, 0.02, 0.49]) and x[6] == 0.0
    assert np.allclose(rotvec_to_matrix(x[3:6]), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-6)
    R0 = rotvec_to_matrix(np.array([0.1, -0.2, 0.3]))  # Exp(Δr)·R: the step rotates the current pose
    x = state_after(np.array([0, 0, 0, *matrix_to_rotvec(R0), 1.0]), actions[:1])
    assert np.allclose(rotvec_to_matrix(x[3:6]), rotvec_to_matrix(quarter) @ R0, atol=1e-6)
    assert np.array_equal(state_after(x_t, np.zeros((0, 7))), x_t.astype(np.float32))


class Constant:
    """A policy returning H copies of one action; remembers what it was asked."""

    def __init__(self, action, H=100, uses_masks=False):
        self.action, self.H, self.calls, self.uses_masks = np.asarray(action, float), H, [], uses_masks
        self.resets = 0

    def reset(self):
        self.resets += 1

    def predict(self, rgb, x_t, e_t, masks=None):
        self.calls.append((np.array(x_t), np.array(e_t), masks))
        return np.tile(self.action, (self.H, 1))


def test_the_learner_drives_until_the_handover_then_the_expert_plans_from_where_it_left_the_hand():
    learner, expert = Constant([0.001, 0, 0, 0, 0, 0, 1.0]), Constant([0, 0.002, 0, 0, 0, 0, 1.0])
    executed = {"n": 0}
    policy = HandoverPolicy(learner, expert, 70, steps_executed=lambda: executed["n"])
    x_t = np.array([0.3, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0])
    P = np.array([0.6, 0.1, 0.5])
    e_t = np.concatenate([P - x_t[:3], P, [1.0, 0.9]])
    first = policy.predict(None, x_t, e_t)  # the handover falls inside the first chunk: 70 + 30
    assert first.shape == (100, 7) and np.all(first[:70, 0] == 0.001) and np.all(first[70:, 1] == 0.002)
    x_seen, e_seen, _ = expert.calls[-1]
    assert np.allclose(x_seen[:3], [0.3 + 70 * 0.001, 0.0, 0.5], atol=1e-6)  # the pose after step 70
    assert np.allclose(e_seen[3:6], P) and np.allclose(e_seen[:3], P - x_seen[:3], atol=1e-6)  # eq. (9) there
    executed["n"] = 50  # the tree executed k = 50 and asks again: 20 learner steps, then the expert
    second = policy.predict(None, state_after(x_t, first[:50]), e_t)
    assert second.shape == (100, 7) and not policy.handed_over
    assert np.all(second[:20, 0] == 0.001) and np.all(second[20:, 1] == 0.002)
    assert np.allclose(expert.calls[-1][0], x_seen, atol=1e-6)  # the same handover pose
    executed["n"] = 100
    assert policy.handed_over and np.all(policy.predict(None, x_t, e_t)[:, 1] == 0.002)
    assert len(learner.calls) == 2
    policy.reset()
    assert (learner.resets, expert.resets) == (1, 1)


def test_a_bad_learner_chunk_is_passed_on_for_query_policy_to_refuse_and_masks_reach_the_learner():
    expert = Constant([0, 0, 0, 0, 0, 0, 1.0])
    bad = Constant([np.nan, 0, 0, 0, 0, 0, 1.0], uses_masks=True)
    policy = HandoverPolicy(bad, expert, 10, steps_executed=lambda: 0)
    assert policy.uses_masks
    masks = np.zeros((4, 4, 3), np.uint8)
    chunk = policy.predict(None, np.zeros(7), np.zeros(8), masks=masks)
    assert np.isnan(chunk).any() and not expert.calls and bad.calls[0][2] is masks
    with pytest.raises(ValueError, match="handover_step"):
        HandoverPolicy(bad, expert, -1, steps_executed=lambda: 0)


def test_handover_steps_are_drawn_per_try_in_the_range():
    steps = [handover_step(s, (12, 72)) for s in range(200)]
    assert min(steps) >= 12 and max(steps) <= 72 and len(set(steps)) > 30
    assert steps == [handover_step(s, (12, 72)) for s in range(200)] and handover_step(5, (30, 30)) == 30
    # every attempt of a try its own draw; the first attempt's is the one-attempt draw
    assert steps == [handover_step(s, (12, 72), attempt=1) for s in range(200)]
    later = [handover_step(7, (12, 72), attempt=a) for a in range(1, 41)]
    assert min(later) >= 12 and max(later) <= 72 and len(set(later)) > 15
    assert later == [handover_step(7, (12, 72), attempt=a) for a in range(1, 41)]


def test_the_handover_step_can_follow_the_attempt_in_progress():
    learner, expert = Constant([0.001, 0, 0, 0, 0, 0, 1.0]), Constant([0, 0.002, 0, 0, 0, 0, 1.0])
    state = {"attempt": 1, "steps": 0}
    policy = HandoverPolicy(learner, expert, lambda: {1: 30, 2: 60}[state["attempt"]],
                            steps_executed=lambda: state["steps"])
    x_t, e_t = np.array([0.3, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0]), np.array([0.3, 0.1, 0, 0.6, 0.1, 0.5, 1, 0.9])
    assert policy.handover_step == 30 and np.sum(policy.predict(None, x_t, e_t)[:, 0] == 0.001) == 30
    state.update(steps=40)
    assert policy.handed_over
    state.update(attempt=2, steps=0)  # the next attempt starts: the learner again, to its own step
    assert not policy.handed_over and policy.handover_step == 60
    assert np.sum(policy.predict(None, x_t, e_t)[:, 0] == 0.001) == 60 and "per attempt" in policy.name


def test_attempt_progress_counts_the_frames_of_the_attempt_in_progress():
    import py_trees
    from types import SimpleNamespace

    from harvest_bt import blackboard as bbk

    py_trees.blackboard.Blackboard.clear()
    recorder = SimpleNamespace(frames=[])
    progress = AttemptProgress(recorder)
    assert progress.attempt() == 0 and progress.steps() == 0  # nothing started yet
    writer = py_trees.blackboard.Client(name="test-writer")
    for key in (bbk.ATTEMPT_INDEX, bbk.T_START):
        writer.register_key(key=key, access=py_trees.common.Access.WRITE)
    writer.set(bbk.ATTEMPT_INDEX, 1)
    writer.set(bbk.T_START, 1.0)
    recorder.frames = [SimpleNamespace(stamp=1.0 + i / 12) for i in range(30)]  # attempt 1: 30 actions
    assert progress.attempt() == 1 and progress.steps() == 30
    writer.set(bbk.ATTEMPT_INDEX, 2)
    writer.set(bbk.T_START, 9.0)  # attempt 2 starts after retract, bin and home
    assert progress.steps() == 0
    recorder.frames += [SimpleNamespace(stamp=9.0 + i / 12) for i in range(7)]
    assert progress.attempt() == 2 and progress.steps() == 7
    py_trees.blackboard.Blackboard.clear()


def test_collect_with_a_learner_keeps_the_demonstrators_part_from_the_handover(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from harvest_bt.learning.collection.schema import REPO_ID

    plain, recovery = tmp_path / "plain", tmp_path / "recovery"
    collect(plain, 1, seed=3, progress=False, image_shape=SHAPE, masks=False)
    report = collect(recovery, 1, seed=3, progress=False, image_shape=SHAPE, masks=False,
                     learner="shipped:hp-act", handover=(20, 20), max_tries=4)
    assert report.kept == 1, report.reasons
    entries = [json.loads(line) for line in (recovery / LOG_FILE).read_text().splitlines()]
    kept = [e for e in entries if e["kept"]]
    assert all(e["handover_step"] == 20 for e in entries)
    assert kept[0]["learner_steps"] == 20 and kept[0]["failed_before_handover"] is None
    for e in entries:
        if not e["kept"] and e["reason"] == "knocked off":
            assert isinstance(e["failed_before_handover"], bool)
    ds_plain, ds = LeRobotDataset(REPO_ID, root=plain), LeRobotDataset(REPO_ID, root=recovery)
    assert ds.num_frames == kept[0]["frames"]
    first, home = ds[0][STATE_KEY].numpy(), ds_plain[0][STATE_KEY].numpy()
    moved = np.linalg.norm(first[:3] - home[:3])  # 20 actions in, about 7 mm each at 8 cm/s
    assert 0.05 < moved < 0.3, moved
    assert np.allclose(ds[0][ENV_KEY].numpy()[:3], ds[0][ENV_KEY].numpy()[3:6] - first[:3], atol=1e-5)
    config = json.loads((recovery / "collect_config.json").read_text())
    assert config["learner"] == "shipped:hp-act" and config["handover"] == [20, 20]
    assert config["demonstrator"]["turn_zone"] == 0.08  # the sim profile's demonstrator, recorded
    assert config["demonstrator"]["part_at"] == 0.04
    assert "learner" not in json.loads((plain / "collect_config.json").read_text())
    with pytest.raises(ValueError, match="other settings.*learner"):
        collect(recovery, 2, seed=3, progress=False, image_shape=SHAPE, masks=False)
    with pytest.raises(ValueError, match="handover must be"):
        collect(tmp_path / "x", 1, progress=False, learner="shipped:hp-act", handover=(30, 10))


def test_collect_with_a_learner_and_attempts_hands_every_attempt_over_at_its_own_step(tmp_path):
    from harvest_bt.learning.collection.schema import REPO_ID
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path / "later"
    report = collect(root, 2, seed=3, progress=False, image_shape=SHAPE, masks=False, attempts=3,
                     learner="shipped:hp-act", handover=(15, 40), max_tries=3)
    entries = [json.loads(line) for line in (root / LOG_FILE).read_text().splitlines()]
    first_try = [e for e in entries if e["try"] == entries[0]["try"]]
    assert [e["attempt"] for e in first_try] == [1, 2, 3], entries
    for e in entries:  # each attempt handed over at its own draw, counted from its own start
        assert e["handover_step"] == handover_step(e["seed"], (15, 40), e["attempt"])
        if e["kept"]:
            assert e["learner_steps"] == e["handover_step"]
    assert len({e["handover_step"] for e in entries}) > 1
    kept = [e for e in entries if e["kept"]]
    assert report.kept == len(kept) >= 2 and any(e["attempt"] > 1 for e in kept), entries
    collect(tmp_path / "plain", 1, seed=3, progress=False, image_shape=SHAPE, masks=False)
    home = LeRobotDataset(REPO_ID, root=tmp_path / "plain")[0][STATE_KEY].numpy()[:3]  # every attempt starts there
    ds = LeRobotDataset(REPO_ID, root=root)
    for ep, e in enumerate(kept):
        start, end = ds.meta.episodes["dataset_from_index"][ep], ds.meta.episodes["dataset_to_index"][ep]
        assert end - start == e["frames"]
        x0, env0 = ds[int(start)][STATE_KEY].numpy(), ds[int(start)][ENV_KEY].numpy()
        moved = np.linalg.norm(x0[:3] - home)  # the learner's h actions from home, not the demonstrator's start
        assert 0.03 < moved < 0.35, (e, moved)
        assert np.allclose(env0[:3], env0[3:6] - x0[:3], atol=1e-5)  # eq. (9) at the handover pose
    assert json.loads((root / "collect_config.json").read_text())["attempts"] == 3


@pytest.mark.parametrize("argv, says", [
    (["collect", "--episodes", "1", "--out", "{tmp}/d", "--handover", "12:72"], "--handover needs --learner"),
    (["collect", "--episodes", "1", "--out", "{tmp}/d", "--learner", "shipped:hp-act", "--handover", "twelve"],
     "--handover 'twelve': expected FIRST:LAST"),
    (["collect", "--episodes", "1", "--out", "{tmp}/d", "--learner", "{tmp}/no-such-checkpoint"],
     "ACT checkpoint not found"),
    (["train-policy", "--dataset", "{tmp}/none", "--out", "{tmp}/t", "--init-from", "shipped:hp-act"],
     "no LeRobotDataset"),
])
def test_recovery_and_fine_tuning_flags_fail_in_one_line(tmp_path, capsys, argv, says):
    from harvest_bt.cli import main

    assert main([a.replace("{tmp}", str(tmp_path)) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0], err
    assert not (tmp_path / "d").exists()


def test_a_failed_recovery_try_says_whether_the_learner_or_the_demonstrator_lost_the_fruit():
    from types import SimpleNamespace

    from harvest_bt.learning.collection.collect import _failed_before

    class World:
        def __init__(self, detached_at):
            self.detached_at = detached_at

        def fruit_state(self, fruit_id):
            return SimpleNamespace(detached_at=self.detached_at)

    frames = [SimpleNamespace(stamp=0.5 + i / 12) for i in range(40)]  # handover at frame 30: t = 3.0 s
    attempt = {"fruit_id": 2}
    assert _failed_before(World(2.9), attempt, frames, 30) is True    # knocked off before the handover
    assert _failed_before(World(3.1), attempt, frames, 30) is False   # after it: the demonstrator's
    assert _failed_before(World(None), attempt, frames, 30) is False  # not knocked, failed later
    assert _failed_before(World(None), attempt, frames[:20], 30) is True  # the attempt ended before it
    assert _failed_before(None, attempt, frames, 30) is None and _failed_before(World(1.0), {}, frames, 30) is None


def test_the_offset_is_across_the_approach_axis_sideways_at_zero_and_up_at_a_quarter_turn():
    m = 0.02
    assert np.allclose(offset_vector(np.array([0.6, 0.0, 0.5]), m, 0.0), [0.0, m, 0.0])  # z × x = y
    assert np.allclose(offset_vector(np.array([0.6, 0.0, 0.5]), m, np.pi / 2), [0.0, 0.0, m])
    diagonal = offset_vector(np.array([0.4, 0.4, 0.5]), m, np.pi)  # axis (1, 1, 0)/√2, side (−1, 1, 0)/√2
    assert np.allclose(diagonal, [m / np.sqrt(2), -m / np.sqrt(2), 0.0])
    draws = [draw_offset(s, (0.005, 0.025)) for s in range(300)]
    sizes, angles = np.array(draws).T
    assert 0.005 <= sizes.min() and sizes.max() <= 0.025 and 0 <= angles.min() and angles.max() < 2 * np.pi
    assert np.histogram(angles, bins=4, range=(0, 2 * np.pi))[0].min() > 50  # every direction
    assert draws == [draw_offset(s, (0.005, 0.025)) for s in range(300)]


def test_the_offset_demonstrator_comes_in_parallel_to_the_line_where_the_demonstrator_converges_on_it():
    from harvest_bt.drivers.demonstrator import ScriptedDemonstrator
    from harvest_bt.method.approach import grasp_orientation
    from harvest_bt.method.state import ee_state, harvest_point_state

    P = np.array([0.6, 0.0, 0.5])
    R = grasp_orientation(np.array([1.0, 0.0, 0.0]))
    p = P + np.array([-0.10, 0.01, 0.0])  # at the pre-grasp distance, 1 cm to the side (+y) of the line
    x_t = ee_state(p, matrix_to_rotvec(R), 1.0)
    e_t = harvest_point_state(P, p, True, 0.9)
    plain = ScriptedDemonstrator().predict(None, x_t, e_t)
    offset = OffsetDemonstrator(ScriptedDemonstrator(), 0.01, 0.0)  # aims 1 cm to +y: the hand's own line
    chunk = offset.predict(None, x_t, e_t)
    # in along x, its own line (P̂ + δ has an approach axis 1° off P̂'s: 0.6 mm over the 13 cm)
    assert abs(chunk[:, 1].sum()) < 1e-3 and chunk[:, 0].sum() > 0.1
    assert plain[:, 1].sum() == pytest.approx(-0.01, abs=1e-3)  # the demonstrator comes back onto the line
    assert np.array_equal(e_t, harvest_point_state(P, p, True, 0.9))  # the tree's e_t is left as it was
    with pytest.raises(ValueError, match="offset magnitude"):
        OffsetDemonstrator(ScriptedDemonstrator(), -0.01, 0.0)


def test_collect_with_an_offset_keeps_the_correction_back_onto_the_line(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from harvest_bt.method.approach import approach_axis
    from harvest_bt.learning.collection.schema import REPO_ID

    out = tmp_path / "offset"
    report = collect(out, 1, seed=3, progress=False, image_shape=SHAPE, masks=False, offset=(0.015, 0.015),
                     handover=(40, 40), max_tries=4)
    assert report.kept == 1, report.reasons
    entries = [json.loads(line) for line in (out / LOG_FILE).read_text().splitlines()]
    assert all(e["offset_m"] == 0.015 and e["handover_step"] == 40 for e in entries)
    ds = LeRobotDataset(REPO_ID, root=out)

    def off_line(i):
        x, e = ds[i][STATE_KEY].numpy(), ds[i][ENV_KEY].numpy()
        rel = x[:3] - e[3:6]
        axis = approach_axis(e[3:6])
        return float(np.linalg.norm(rel - (rel @ axis) * axis))

    assert 0.008 < off_line(0) < 0.02  # handed over off the line …
    assert off_line(ds.num_frames - 1) < 0.003  # … and closed on it
    config = json.loads((out / "collect_config.json").read_text())
    assert config["offset"] == [0.015, 0.015] and config["handover"] == [40, 40] and "learner" not in config
    with pytest.raises(ValueError, match="other settings.*offset"):
        collect(out, 2, seed=3, progress=False, image_shape=SHAPE, masks=False, offset=(0.01, 0.02), handover=(40, 40))
    assert json.loads((out / "collect_config.json").read_text()) == config


@pytest.mark.parametrize("options, says", [
    ({"offset": (0.02, 0.01)}, "offset must be 0 ≤ min ≤ max ≤ 0.1 m"),
    ({"offset": (0.0, 0.5)}, "offset must be 0 ≤ min ≤ max ≤ 0.1 m"),
    ({"offset": "wide"}, "offset must be \\(min, max\\) metres"),
    ({"offset": (0.01, 0.02), "learner": "shipped:hp-act"}, "one learner per collection"),
    ({"offset": (0.01, 0.02), "attempts": 3}, "take one attempt per canopy"),
])
def test_bad_offsets_are_refused_before_any_dataset(tmp_path, options, says):
    with pytest.raises(ValueError, match=says):
        collect(tmp_path / "d", 1, progress=False, **options)
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("argv, says", [
    (["--offset", "near"], "--offset 'near': expected MIN:MAX metres"),
    (["--offset", "0.01:0.02", "--learner", "shipped:hp-act"], "--offset and --learner: one learner"),
    (["--offset", "0.03:0.01"], "offset must be 0 ≤ min ≤ max ≤ 0.1 m"),
])
def test_offset_flags_fail_in_one_line(tmp_path, capsys, argv, says):
    from harvest_bt.cli import main

    assert main(["collect", "--episodes", "1", "--out", str(tmp_path / "d")] + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0], err
    assert not (tmp_path / "d").exists()


def test_collect_takes_a_profile_file_whose_demonstrator_options_it_records(tmp_path):
    import yaml

    from harvest_bt.cli import main
    from harvest_bt.drivers.profiles import load_profile

    sim = load_profile("sim")
    text = sim.path.read_text()
    data = yaml.safe_load(text)
    data["backend"] = sim.backend
    data["config"]["demonstrator"] = {"speed": 0.08, "noise": 0.0, "rot_speed": 0.8, "turn_zone": 0.0}
    older = tmp_path / "sim-v1.yaml"
    older.write_text(yaml.safe_dump(data))
    assert main(["collect", "--episodes", "1", "--out", str(tmp_path / "d"), "--seed", "3", "--profile", str(older),
                 "--image-shape", "48", "64", "--no-masks", "--layouts", "fixed", "--detector", "ground_truth"]) == 0
    config = json.loads((tmp_path / "d" / "collect_config.json").read_text())
    assert config["profile"] == str(older) and config["demonstrator"]["rot_speed"] == 0.8
    assert "layouts" not in config  # as the datasets collected before mixed canopies existed
    [entry] = [json.loads(line) for line in (tmp_path / "d" / LOG_FILE).read_text().splitlines()]
    assert entry["layout_params"] is None and entry["fruits"] == 6  # the generator's defaults
    assert main(["collect", "--episodes", "1", "--out", str(tmp_path / "e"), "--profile", str(tmp_path / "none.yaml")]) == 2
