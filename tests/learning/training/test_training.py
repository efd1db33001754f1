"""ACT through LeRobot (harvest_bt.learning.act / .policies): config per method, training with
LeRobot checkpoints and resume, the Policy driver on full-resolution frames, the compact export.

Everything runs on CPU on a tiny LeRobotDataset made here (3 episodes × 30 frames, 48×64 images)
whose actions are a function of e_t, with a tiny transformer (the ResNet-18 is LeRobot ACT's
smallest backbone).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from harvest_bt.learning import act
from harvest_bt.learning.policies import LeRobotPolicy

REPO = "test/tiny"
TASK = "harvest the selected orange"
SHAPE = (48, 64)
TINY = {"dim_model": 64, "n_heads": 4, "dim_feedforward": 128, "n_encoder_layers": 1,
        "n_vae_encoder_layers": 1}


def features(shape=SHAPE, masks=False, use_videos=False):
    image = {"dtype": "video" if use_videos else "image", "shape": (*shape, 3),
             "names": ["height", "width", "channels"]}
    out = {
        act.IMAGE_KEY: dict(image),
        act.STATE_KEY: {"dtype": "float32", "shape": (7,), "names": None},
        act.ENV_KEY: {"dtype": "float32", "shape": (8,), "names": None},
        act.ACTION_KEY: {"dtype": "float32", "shape": (7,), "names": None},
    }
    if masks:
        out[act.MASK_KEY] = dict(image)
    return out


def make_dataset(root: Path, episodes=3, frames=30, shape=SHAPE, seed=0, masks=False, noise=True):
    """Synthetic demonstrations: per episode a harvest point P; the TCP starts at the origin and moves
    by a = 0.1 P every step, the gripper open for the first two thirds; e_t = [P − p, P, v = 1,
    ĉ = 0.9] (v and ĉ constant), x_t = [p, 0, g]. The image is noise (or grey: ``noise=False``): the
    action chunk is a function of e_t only."""
    from lerobot.datasets import LeRobotDataset

    rng = np.random.default_rng(seed)
    ds = LeRobotDataset.create(repo_id=REPO, fps=12, features=features(shape, masks), root=root,
                               use_videos=False)
    for _ in range(episodes):
        P = rng.uniform(-0.1, 0.1, 3)
        p, g = np.zeros(3), 1.0
        for t in range(frames):
            target_g = 1.0 if t < 2 * frames // 3 else 0.0
            e = np.concatenate([P - p, P, [1.0, 0.9]]).astype(np.float32)
            x = np.concatenate([p, np.zeros(3), [g]]).astype(np.float32)
            a = np.concatenate([0.1 * P, np.zeros(3), [target_g]]).astype(np.float32)
            image = rng.integers(0, 256, (*shape, 3), dtype=np.uint8) if noise else np.full((*shape, 3), 128, np.uint8)
            frame = {act.IMAGE_KEY: image,
                     act.STATE_KEY: x, act.ENV_KEY: e, act.ACTION_KEY: a, "task": TASK}
            if masks:
                frame[act.MASK_KEY] = np.zeros((*shape, 3), np.uint8)
            ds.add_frame(frame)
            p, g = p + 0.1 * P, target_g
        ds.save_episode()
    ds.finalize()
    return root


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("act") / "ds")


@pytest.fixture(scope="module")
def meta(dataset):
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    return LeRobotDatasetMetadata(REPO, root=dataset)


@pytest.fixture(scope="module")
def trained(dataset, tmp_path_factory):
    """hp-act, 20 steps, a checkpoint every 10."""
    out = tmp_path_factory.mktemp("act") / "run"
    report = act.train(dataset, REPO, out, method="hp-act", steps=20, batch_size=8, save_every=10,
                       log_every=5, seed=0, progress=False, **TINY)
    return report


RGB = np.random.default_rng(1).integers(0, 256, (480, 640, 3), dtype=np.uint8)
X_T = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
E_T = np.array([0.05, -0.03, 0.02, 0.05, -0.03, 0.02, 1.0, 0.9])


# --- config --------------------------------------------------------------------------------------

def test_hp_act_config_normalises_every_feature_type_and_downloads_nothing(meta):
    cfg = act.make_config("hp-act", meta)
    from lerobot.configs.types import FeatureType, NormalizationMode

    assert set(cfg.input_features) == {act.IMAGE_KEY, act.STATE_KEY, act.ENV_KEY}
    assert cfg.env_state_feature.type is FeatureType.ENV and cfg.env_state_feature.shape == (8,)
    assert cfg.input_features[act.IMAGE_KEY].shape == (3, *SHAPE)
    for t in ("VISUAL", "STATE", "ENV", "ACTION"):
        assert cfg.normalization_mapping[t] == NormalizationMode.MEAN_STD
    assert cfg.push_to_hub is False and cfg.pretrained_backbone_weights is None
    assert cfg.device == "cpu" and (cfg.chunk_size, cfg.n_action_steps) == (100, 50)
    assert act.method_of(cfg) == "hp-act"


def test_act_rgb_drops_environment_state(meta):
    cfg = act.make_config("act-rgb", meta)
    assert act.ENV_KEY not in cfg.input_features and cfg.env_state_feature is None
    assert act.method_of(cfg) == "act-rgb"


def test_act_mask_needs_the_mask_image_feature(meta, tmp_path):
    with pytest.raises(ValueError, match="act-mask needs the mask image feature in the dataset"):
        act.make_config("act-mask", meta)
    cfg = act.make_config("act-mask", features(masks=True))
    assert set(cfg.input_features) == {act.IMAGE_KEY, act.MASK_KEY, act.STATE_KEY}


def test_config_rejects_unknown_methods_and_wrong_resolutions(meta):
    with pytest.raises(ValueError, match="unknown ACT method"):
        act.make_config("act-depth", meta)
    with pytest.raises(ValueError, match="48×64"):
        act.make_config("hp-act", meta, image_shape=(96, 128))
    assert act.make_config("hp-act", meta, image_shape=(48, 64, 3)).input_features[act.IMAGE_KEY].shape == (3, 48, 64)
    with pytest.raises(ValueError, match="pretrained_backbone_weights"):
        act.make_config("hp-act", meta, pretrained_backbone_weights="ResNet18_Weights.IMAGENET1K_V1")


def test_chunked_frames_are_lerobots_items(dataset, meta):
    """The in-memory chunk gathering gives exactly LeRobot's items (values, padding, episode ends)."""
    cfg = act.make_config("hp-act", meta)
    fast = act.open_dataset(REPO, dataset, cfg)
    slow = act.open_dataset(REPO, dataset, cfg, fast_chunks=False)
    assert isinstance(fast, act.ChunkedFrames) and len(fast) == len(slow) == 90
    for i in (0, 17, 29, 30, 59, 89):
        a, b = fast[i], slow[i]
        assert set(a) == set(b)
        for k in a:
            if isinstance(a[k], torch.Tensor):
                assert torch.equal(a[k], b[k]), (i, k)
            else:
                assert a[k] == b[k], (i, k)
    assert fast[89]["action_is_pad"][1:].all() and not fast[0]["action_is_pad"][:30].any()


# --- training and checkpoints ---------------------------------------------------------------------

def test_training_writes_lerobot_checkpoints(trained):
    from lerobot.policies.act.modeling_act import ACTPolicy

    out = trained.out_dir
    assert (trained.start_step, trained.step, trained.optimizer_steps) == (0, 20, 20)
    assert [c.name for c in trained.checkpoints] == ["000010", "000020"]
    last = out / "checkpoints" / "last"
    assert last.is_symlink() and last.resolve().name == "000020"
    assert trained.checkpoint == last.resolve() / "pretrained_model"
    for step in ("000010", "000020"):
        pm, ts = out / "checkpoints" / step / "pretrained_model", out / "checkpoints" / step / "training_state"
        for f in ("config.json", "model.safetensors", "train_config.json", "policy_preprocessor.json",
                  "policy_postprocessor.json"):
            assert (pm / f).is_file(), f
        for f in ("optimizer_state.safetensors", "optimizer_param_groups.json", "rng_state.safetensors",
                  "training_step.json"):
            assert (ts / f).is_file(), f
    assert json.loads((out / "checkpoints/000010/training_state/training_step.json").read_text())["step"] == 10
    train_cfg = json.loads((trained.checkpoint / "train_config.json").read_text())
    assert train_cfg["dataset"]["use_imagenet_stats"] is False and train_cfg["policy"]["push_to_hub"] is False

    policy = ACTPolicy.from_pretrained(trained.checkpoint)
    assert policy.config.env_state_feature is not None
    assert hasattr(policy.model, "encoder_env_state_input_proj")

    losses = [h["loss"] for h in trained.history]
    assert [h["step"] for h in trained.history] == [5, 10, 15, 20]
    assert all(np.isfinite(losses)) and losses[-1] < losses[0]
    assert len((out / "train_log.jsonl").read_text().splitlines()) == 4


def test_saved_processors_normalise_environment_state(trained, meta):
    from lerobot.policies import make_pre_post_processors
    from lerobot.policies.act.modeling_act import ACTPolicy

    policy = ACTPolicy.from_pretrained(trained.checkpoint)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(trained.checkpoint))
    norm = next(s for s in pre.steps if type(s).__name__ == "NormalizerProcessorStep")
    stats = norm._tensor_stats[act.ENV_KEY]
    mean, std = np.asarray(meta.stats[act.ENV_KEY]["mean"]), np.asarray(meta.stats[act.ENV_KEY]["std"])
    np.testing.assert_allclose(stats["mean"].numpy(), mean, rtol=1e-5, atol=1e-6)
    # v and ĉ are constant in the demos: LeRobot's std is ~0 (0 for v = 1, 3e-4 for ĉ = 0.9 by
    # float32 cancellation); the saved normaliser uses 1 there, the dataset's std elsewhere
    assert std[6] < 1e-3 and std[7] < 1e-3
    std = np.r_[std[:6], 1.0, 1.0]
    np.testing.assert_allclose(stats["std"].numpy(), std, rtol=1e-5)

    batch = {act.IMAGE_KEY: torch.rand(1, 3, *SHAPE), act.STATE_KEY: torch.zeros(1, 7),
             act.ENV_KEY: torch.tensor(E_T, dtype=torch.float32)[None]}
    out = pre(batch)
    expected = (E_T - mean) / (std + 1e-8)
    np.testing.assert_allclose(out[act.ENV_KEY][0].numpy(), expected, rtol=1e-4, atol=1e-5)
    # the postprocessor unnormalises actions with the statistics of the targets the run learned: the
    # default chunk frame's (every entry relative to the pose at the query), not the recorded actions'
    from harvest_bt.learning.action_frames import read_action_frame

    assert read_action_frame(trained.checkpoint) == "chunk"
    view = act.open_dataset(REPO, meta.root, policy.config, action_frame="chunk")
    a = post(torch.zeros(1, 100, 7))
    np.testing.assert_allclose(a[0, 0].numpy(), view.action_target_stats()["mean"], atol=1e-6)
    assert not np.allclose(a[0, 0].numpy(), np.asarray(meta.stats["action"]["mean"]), atol=1e-3)


def test_resume_continues_the_same_run(dataset, trained, tmp_path):
    out = tmp_path / "resumed"
    first = act.train(dataset, REPO, out, steps=10, batch_size=8, save_every=10, log_every=5, seed=0,
                      progress=False, **TINY)
    assert (first.step, first.optimizer_steps) == (10, 10)
    with pytest.raises(FileExistsError, match="resume"):
        act.train(dataset, REPO, out, steps=20, progress=False, **TINY)
    second = act.train(dataset, REPO, out, steps=20, batch_size=8, save_every=10, log_every=5, seed=0,
                       progress=False, resume=True)
    assert (second.start_step, second.step, second.optimizer_steps) == (10, 20, 20)
    assert second.checkpoint.parent.name == "000020"
    # same weights as the uninterrupted 20-step run: optimizer, RNG and data order were restored
    from safetensors.torch import load_file

    a, b = load_file(str(trained.checkpoint / "model.safetensors")), load_file(str(second.checkpoint / "model.safetensors"))
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=1e-6)


def test_resume_needs_a_checkpoint(dataset, tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing to resume"):
        act.train(dataset, REPO, tmp_path / "none", steps=2, progress=False, resume=True)
    with pytest.raises(FileNotFoundError, match="no LeRobotDataset"):
        act.train(tmp_path, REPO, tmp_path / "out", steps=2, progress=False)


def test_act_rgb_policy_has_no_environment_state_input(dataset, tmp_path):
    report = act.train(dataset, REPO, tmp_path / "rgb", method="act-rgb", steps=2, batch_size=4,
                       save_every=0, progress=False, **TINY)
    assert report.method == "act-rgb" and report.step == 2
    policy = LeRobotPolicy.from_checkpoint(tmp_path / "rgb")
    assert policy.method == "act-rgb" and not policy.uses_env_state
    assert act.ENV_KEY not in policy.config.input_features
    assert not hasattr(policy.policy.model, "encoder_env_state_input_proj")
    assert act.ENV_KEY not in policy.observation(RGB, X_T, E_T)
    np.testing.assert_array_equal(policy.predict(RGB, X_T, E_T), policy.predict(RGB, X_T, np.zeros(8)))


# --- the Policy driver ----------------------------------------------------------------------------

def test_lerobot_policy_predicts_a_full_chunk_from_a_full_resolution_frame(trained):
    from harvest_bt.drivers.interfaces import Policy

    policy = LeRobotPolicy.from_checkpoint(trained.out_dir)  # the run dir: its checkpoints/last
    assert isinstance(policy, Policy)
    assert policy.name == f"hp-act (ACT, {trained.checkpoint})"
    assert policy.image_shape == SHAPE and policy.uses_env_state and policy.chunk_size == 100
    policy.reset()
    chunk = policy.predict(RGB, X_T, E_T)
    assert chunk.shape == (100, 7) and chunk.dtype == np.float64 and np.all(np.isfinite(chunk))
    np.testing.assert_array_equal(chunk, policy.predict(RGB, X_T, E_T))  # eval mode: deterministic
    # e_t is an input: a different harvest point changes the chunk; v = 0 (held target) stays sane
    assert not np.allclose(chunk, policy.predict(RGB, X_T, E_T * np.r_[-1, -1, -1, -1, -1, -1, 1, 1]))
    held = policy.predict(RGB, X_T, np.r_[E_T[:6], 0.0, 0.5])
    assert np.all(np.isfinite(held)) and np.abs(held).max() < 100
    obs = policy.observation(RGB, X_T, E_T)
    assert obs[act.IMAGE_KEY].shape == (1, 3, *SHAPE) and obs[act.IMAGE_KEY].max() <= 1.0
    np.testing.assert_array_equal((obs[act.IMAGE_KEY][0].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8),
                                  act.downscale(RGB, SHAPE))
    # a step directory and the pretrained_model directory load the same policy
    for path in (trained.checkpoint.parent, trained.checkpoint):
        np.testing.assert_array_equal(LeRobotPolicy.from_checkpoint(path).predict(RGB, X_T, E_T), chunk)


def test_lerobot_policy_errors_are_one_line(trained, tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        LeRobotPolicy.from_checkpoint(tmp_path / "missing")
    with pytest.raises(FileNotFoundError, match="no LeRobot policy checkpoint"):
        LeRobotPolicy.from_checkpoint(tmp_path)
    bare = tmp_path / "bare"
    shutil.copytree(trained.checkpoint, bare)
    (bare / "policy_preprocessor.json").unlink()
    with pytest.raises(FileNotFoundError, match="policy_preprocessor.json") as info:
        LeRobotPolicy.from_checkpoint(bare)
    assert "\n" not in str(info.value)
    policy = LeRobotPolicy.from_checkpoint(trained.checkpoint)
    with pytest.raises(ValueError, match="x_t must have 7"):
        policy.predict(RGB, np.zeros(6), E_T)
    with pytest.raises(ValueError, match="e_t must have 8"):
        policy.predict(RGB, X_T, np.zeros(7))
    with pytest.raises(ValueError, match="H×W×3"):
        policy.predict(RGB[..., 0], X_T, E_T)


def test_compact_export_loads_and_predicts_like_the_original(trained, tmp_path):
    from lerobot.policies.act.modeling_act import ACTPolicy

    out = act.export_compact(trained.out_dir, tmp_path / "compact")
    full, small = trained.checkpoint / "model.safetensors", out / "model.safetensors"
    assert small.stat().st_size < 0.55 * full.stat().st_size
    assert not (out / "train_config.json").exists() and (out / "policy_preprocessor.json").is_file()
    assert json.loads((out / "config.json").read_text())["pretrained_path"] is None
    from safetensors.torch import load_file

    assert {t.dtype for t in load_file(str(small)).values() if t.is_floating_point()} == {torch.float16}
    policy = ACTPolicy.from_pretrained(out)
    assert all(p.dtype == torch.float32 for p in policy.parameters())
    original = LeRobotPolicy.from_checkpoint(trained.checkpoint).predict(RGB, X_T, E_T)
    compact = LeRobotPolicy.from_checkpoint(out).predict(RGB, X_T, E_T)
    scale = np.abs(original).max() + 1e-3
    np.testing.assert_allclose(compact, original, atol=1e-2 * scale, rtol=1e-2)
    with pytest.raises(ValueError, match="other than"):
        act.export_compact(out, out)


def test_export_policy_command(trained, tmp_path, capsys):
    from harvest_bt.cli import main

    assert main(["export-policy", str(trained.out_dir), "--out", str(tmp_path / "ship")]) == 0
    assert "float16 weights" in capsys.readouterr().out
    assert (tmp_path / "ship" / "config.json").is_file() and (tmp_path / "ship" / "model.safetensors").is_file()
    assert main(["export-policy", str(tmp_path / "nothing"), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "checkpoint not found" in err


# --- learning (slow) ------------------------------------------------------------------------------

@pytest.mark.slow
def test_hp_act_learns_the_action_from_the_harvest_point(tmp_path):
    """With uninformative (grey) images the chunk must come from e_t (and x_t): after 150 steps the
    predicted first action follows the demonstrated one over the demonstration frames (R² ≈ 0.97
    measured; asserted > 0.8). The per-step frame, whose first entry is that action itself (in the
    chunk frame it is one small entry among the chunk's large cumulative ones: R² −150 at 150 steps)."""
    root = make_dataset(tmp_path / "ds", episodes=8, frames=24, noise=False)
    report = act.train(root, REPO, tmp_path / "run", steps=150, batch_size=8, save_every=0,
                       log_every=50, progress=False, action_frame="step", **TINY)
    policy = LeRobotPolicy.from_checkpoint(report.checkpoint)
    from lerobot.datasets import LeRobotDataset

    ds = LeRobotDataset(REPO, root=root)
    truth, pred = [], []
    for i in range(0, len(ds), 3):
        item = ds[i]
        img = (item[act.IMAGE_KEY].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
        chunk = policy.predict(img, item[act.STATE_KEY].numpy(), item[act.ENV_KEY].numpy())
        truth.append(item[act.ACTION_KEY].numpy()[:3])
        pred.append(chunk[0, :3])
    truth, pred = np.asarray(truth), np.asarray(pred)
    r2 = 1 - np.sum((pred - truth) ** 2) / np.sum((truth - truth.mean(0)) ** 2)
    assert r2 > 0.8, f"R² = {r2:.2f} after {report.step} steps (loss {report.final_loss:.3f})"


@pytest.mark.parametrize("hold", [True, False])
def test_chunk_steps_past_the_episode_end_are_trained_as_the_held_last_action(dataset, tmp_path, monkeypatch, hold):
    """hold_after_end (the default) clears LeRobot's padding mask: the copies of the last action past
    an episode's end (close, stand still) are targets; without it they are masked as LeRobot does.
    The setting is saved next to the checkpoints and kept by a resume."""
    from lerobot.policies.act.modeling_act import ACTPolicy

    seen = []
    forward = ACTPolicy.forward

    def spy(self, batch):
        seen.append(bool(batch["action_is_pad"].any()))
        return forward(self, batch)

    monkeypatch.setattr(ACTPolicy, "forward", spy)
    out = tmp_path / "run"
    act.train(dataset, REPO, out, steps=2, batch_size=8, save_every=2, log_every=1, progress=False,
              hold_after_end=hold, **TINY)
    # 30-frame episodes, 100-step chunks: every sample runs past its episode's end
    assert seen == [not hold, not hold]
    assert json.loads((out / act.TRAIN_SETTINGS_FILE).read_text())["hold_after_end"] is hold
    act.train(dataset, REPO, out, steps=3, batch_size=8, save_every=3, log_every=1, progress=False,
              resume=True, hold_after_end=not hold)
    assert seen[-1] == (not hold)  # the run's own setting, not the argument


def test_a_resume_with_a_learning_rate_anneals_from_there(dataset, tmp_path):
    out = tmp_path / "run"
    act.train(dataset, REPO, out, steps=2, batch_size=8, save_every=2, log_every=1, progress=False, **TINY)
    act.train(dataset, REPO, out, steps=4, batch_size=8, save_every=2, log_every=1, progress=False,
              resume=True, lr=1e-5)
    act.train(dataset, REPO, out, steps=5, batch_size=8, save_every=5, log_every=1, progress=False, resume=True)
    groups = json.loads((out / "checkpoints/last/training_state/optimizer_param_groups.json").read_text())
    assert {g["lr"] for g in groups} == {1e-5}  # kept by a later resume without lr
    schedule = json.loads((out / act.TRAIN_SETTINGS_FILE).read_text())["lr_schedule"]
    assert schedule == [{"from_step": 0, "lr": [1e-4]}, {"from_step": 2, "lr": [1e-5]}]
    with pytest.raises(ValueError, match="lr must be"):
        act.train(dataset, REPO, out, steps=6, progress=False, resume=True, lr=0.0)


def test_augmentation_moves_rgb_and_mask_together_and_leaves_the_mask_colours():
    """One draw of the random parameters for every image of an item: under a shift the mask moves
    with the RGB frame; a colour jitter changes the RGB frame only."""
    from types import SimpleNamespace

    from torchvision.transforms import v2

    image = torch.zeros(3, 48, 64, dtype=torch.uint8)
    image[:, 20:30, 25:40] = 200
    item = {act.IMAGE_KEY: image.clone(), act.MASK_KEY: image.clone(), act.STATE_KEY: torch.ones(7)}
    shift = SimpleNamespace(image_transforms=v2.RandomAffine(degrees=0.0, translate=(0.2, 0.2)))
    torch.manual_seed(3)
    act.ChunkedFrames._augment(shift, item)
    assert not torch.equal(item[act.IMAGE_KEY], image)
    assert torch.equal(item[act.IMAGE_KEY], item[act.MASK_KEY])
    assert type(item[act.MASK_KEY]) is torch.Tensor and torch.equal(item[act.STATE_KEY], torch.ones(7))

    item = {act.IMAGE_KEY: image.clone(), act.MASK_KEY: image.clone()}
    act.ChunkedFrames._augment(SimpleNamespace(image_transforms=v2.ColorJitter(brightness=(0.5, 0.5))), item)
    assert int(item[act.IMAGE_KEY].max()) == 100 and torch.equal(item[act.MASK_KEY], image)


def test_augmented_training_uses_lerobots_transforms_and_a_resume_keeps_them(dataset, tmp_path):
    from lerobot.transforms.transforms import ImageTransforms

    assert act.image_augmentation(False) is None
    assert isinstance(act.image_augmentation(True), ImageTransforms)
    out = tmp_path / "run"
    act.train(dataset, REPO, out, steps=2, batch_size=8, save_every=2, log_every=1, progress=False,
              augment=True, **TINY)
    assert json.loads((out / act.TRAIN_SETTINGS_FILE).read_text())["augment"] is True
    recorded = json.loads((out / "checkpoints/last/pretrained_model/train_config.json").read_text())
    assert recorded["dataset"]["image_transforms"]["enable"] is True
    act.train(dataset, REPO, out, steps=3, batch_size=8, save_every=3, log_every=1, progress=False,
              resume=True)
    recorded = json.loads((out / "checkpoints/last/pretrained_model/train_config.json").read_text())
    assert recorded["dataset"]["image_transforms"]["enable"] is True


def test_fine_tuning_starts_from_a_checkpoints_weights_and_normalisation(dataset, trained, tmp_path):
    from safetensors.torch import load_file

    other = make_dataset(tmp_path / "other", episodes=2, seed=5)  # other harvest points: other stats
    out = tmp_path / "tuned"
    report = act.train(other, REPO, out, steps=2, batch_size=4, save_every=2, log_every=1, progress=False,
                       init_from=trained.checkpoint, lr=1e-5)
    assert (report.start_step, report.step, report.optimizer_steps) == (0, 2, 2)
    groups = json.loads((out / "checkpoints/last/training_state/optimizer_param_groups.json").read_text())
    assert {g["lr"] for g in groups} == {1e-5}
    settings = json.loads((out / act.TRAIN_SETTINGS_FILE).read_text())
    assert settings["init_from"] == str(trained.checkpoint) and settings["dataset"] == str(other.resolve())
    # the normalisation the weights were trained with, not the new dataset's
    stats = "policy_preprocessor_step_3_normalizer_processor.safetensors"
    source, tuned = load_file(str(trained.checkpoint / stats)), load_file(str(report.checkpoint / stats))
    key = f"{act.ENV_KEY}.mean"
    torch.testing.assert_close(tuned[key], source[key], rtol=0, atol=0)
    # the weights moved from the source's, a little (2 steps at 1e-5), not from a fresh initialisation
    a, b = load_file(str(trained.checkpoint / "model.safetensors")), load_file(str(report.checkpoint / "model.safetensors"))
    moved = max(float((a[k].float() - b[k].float()).abs().max()) for k in a)
    assert 0 < moved < 1e-3
    # a resume stays on its dataset; a fine-tune keeps the checkpoint's action frame
    with pytest.raises(ValueError, match="was trained on"):
        act.train(dataset, REPO, out, steps=4, progress=False, resume=True)
    with pytest.raises(ValueError, match="init_from starts a new run"):
        act.train(other, REPO, out, steps=4, progress=False, resume=True, init_from=trained.checkpoint)
    with pytest.raises(ValueError, match="action frame"):
        act.train(other, REPO, tmp_path / "stepwise", steps=2, progress=False, init_from=trained.checkpoint,
                  action_frame="step")
