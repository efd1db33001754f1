"""Training through LeRobot (harvest_bt.learning.training.train): LeRobot checkpoints, the saved
processors, resume, annealing, augmentation, fine-tuning, the padding past an episode's end.

Everything runs on CPU on the tiny LeRobotDataset of tests/tiny_lerobot.py (3 episodes × 30
frames, 48×64 images) whose actions are a function of e_t, with a tiny transformer."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from harvest_bt.learning.training.data import image_augmentation, open_dataset
from harvest_bt.learning.training.train import TRAIN_SETTINGS_FILE, train
from harvest_bt.policy.features import ACTION_KEY, ENV_KEY, IMAGE_KEY, STATE_KEY
from harvest_bt.policy.lerobot import LeRobotPolicy

from standins import cpu_fp16_precisions
from tiny_lerobot import E_T, REPO, RGB, SHAPE, TINY, X_T, dataset, make_dataset, meta  # noqa: F401  (dataset, meta: fixtures)


@pytest.fixture(scope="module")
def trained(dataset, tmp_path_factory):
    """hp-act, 20 steps, a checkpoint every 10."""
    out = tmp_path_factory.mktemp("act") / "run"
    return train(dataset, REPO, out, method="hp-act", steps=20, batch_size=8, save_every=10, log_every=5,
                 seed=0, progress=False, **TINY)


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
    stats = norm._tensor_stats[ENV_KEY]
    mean, std = np.asarray(meta.stats[ENV_KEY]["mean"]), np.asarray(meta.stats[ENV_KEY]["std"])
    np.testing.assert_allclose(stats["mean"].numpy(), mean, rtol=1e-5, atol=1e-6)
    # v and ĉ are constant in the demos: LeRobot's std is ~0 (0 for v = 1, 3e-4 for ĉ = 0.9 by
    # float32 cancellation); the saved normaliser uses 1 there, the dataset's std elsewhere
    assert std[6] < 1e-3 and std[7] < 1e-3
    std = np.r_[std[:6], 1.0, 1.0]
    np.testing.assert_allclose(stats["std"].numpy(), std, rtol=1e-5)

    batch = {IMAGE_KEY: torch.rand(1, 3, *SHAPE), STATE_KEY: torch.zeros(1, 7),
             ENV_KEY: torch.tensor(E_T, dtype=torch.float32)[None]}
    out = pre(batch)
    expected = (E_T - mean) / (std + 1e-8)
    np.testing.assert_allclose(out[ENV_KEY][0].numpy(), expected, rtol=1e-4, atol=1e-5)
    # the postprocessor unnormalises actions with the statistics of the targets the run learned: the
    # default chunk frame's (every entry relative to the pose at the query), not the recorded actions'
    from harvest_bt.policy.action_frames import read_action_frame

    assert read_action_frame(trained.checkpoint) == "chunk"
    view = open_dataset(REPO, meta.root, policy.config, action_frame="chunk")
    a = post(torch.zeros(1, 100, 7))
    np.testing.assert_allclose(a[0, 0].numpy(), view.action_target_stats()["mean"], atol=1e-6)
    assert not np.allclose(a[0, 0].numpy(), np.asarray(meta.stats["action"]["mean"]), atol=1e-3)


def test_resume_continues_the_same_run(dataset, trained, tmp_path):
    out = tmp_path / "resumed"
    first = train(dataset, REPO, out, steps=10, batch_size=8, save_every=10, log_every=5, seed=0,
                      progress=False, **TINY)
    assert (first.step, first.optimizer_steps) == (10, 10)
    with pytest.raises(FileExistsError, match="resume"):
        train(dataset, REPO, out, steps=20, progress=False, **TINY)
    second = train(dataset, REPO, out, steps=20, batch_size=8, save_every=10, log_every=5, seed=0,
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
        train(dataset, REPO, tmp_path / "none", steps=2, progress=False, resume=True)
    with pytest.raises(FileNotFoundError, match="no LeRobotDataset"):
        train(tmp_path, REPO, tmp_path / "out", steps=2, progress=False)


def test_act_rgb_policy_has_no_environment_state_input(dataset, tmp_path):
    report = train(dataset, REPO, tmp_path / "rgb", method="act-rgb", steps=2, batch_size=4,
                       save_every=0, progress=False, **TINY)
    assert report.method == "act-rgb" and report.step == 2
    policy = LeRobotPolicy.from_checkpoint(tmp_path / "rgb")
    assert policy.method == "act-rgb" and not policy.uses_env_state
    assert ENV_KEY not in policy.config.input_features
    assert not hasattr(policy.policy.model, "encoder_env_state_input_proj")
    assert ENV_KEY not in policy.observation(RGB, X_T, E_T)
    np.testing.assert_array_equal(policy.predict(RGB, X_T, E_T), policy.predict(RGB, X_T, np.zeros(8)))



@pytest.mark.slow
def test_hp_act_learns_the_action_from_the_harvest_point(tmp_path):
    """With uninformative (grey) images the chunk must come from e_t (and x_t): after 150 steps the
    predicted first action follows the demonstrated one over the demonstration frames (R² ≈ 0.97
    measured; asserted > 0.8). The per-step frame, whose first entry is that action itself (in the
    chunk frame it is one small entry among the chunk's large cumulative ones: R² −150 at 150 steps)."""
    root = make_dataset(tmp_path / "ds", episodes=8, frames=24, noise=False)
    report = train(root, REPO, tmp_path / "run", steps=150, batch_size=8, save_every=0,
                       log_every=50, progress=False, action_frame="step", **TINY)
    policy = LeRobotPolicy.from_checkpoint(report.checkpoint)
    from lerobot.datasets import LeRobotDataset

    ds = LeRobotDataset(REPO, root=root)
    truth, pred = [], []
    for i in range(0, len(ds), 3):
        item = ds[i]
        img = (item[IMAGE_KEY].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
        chunk = policy.predict(img, item[STATE_KEY].numpy(), item[ENV_KEY].numpy())
        truth.append(item[ACTION_KEY].numpy()[:3])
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
    train(dataset, REPO, out, steps=2, batch_size=8, save_every=2, log_every=1, progress=False,
              hold_after_end=hold, **TINY)
    # 30-frame episodes, 100-step chunks: every sample runs past its episode's end
    assert seen == [not hold, not hold]
    assert json.loads((out / TRAIN_SETTINGS_FILE).read_text())["hold_after_end"] is hold
    train(dataset, REPO, out, steps=3, batch_size=8, save_every=3, log_every=1, progress=False,
              resume=True, hold_after_end=not hold)
    assert seen[-1] == (not hold)  # the run's own setting, not the argument


def test_a_resume_with_a_learning_rate_anneals_from_there(dataset, tmp_path):
    out = tmp_path / "run"
    train(dataset, REPO, out, steps=2, batch_size=8, save_every=2, log_every=1, progress=False, **TINY)
    train(dataset, REPO, out, steps=4, batch_size=8, save_every=2, log_every=1, progress=False,
              resume=True, lr=1e-5)
    train(dataset, REPO, out, steps=5, batch_size=8, save_every=5, log_every=1, progress=False, resume=True)
    groups = json.loads((out / "checkpoints/last/training_state/optimizer_param_groups.json").read_text())
    assert {g["lr"] for g in groups} == {1e-5}  # kept by a later resume without lr
    schedule = json.loads((out / TRAIN_SETTINGS_FILE).read_text())["lr_schedule"]
    assert schedule == [{"from_step": 0, "lr": [1e-4]}, {"from_step": 2, "lr": [1e-5]}]
    with pytest.raises(ValueError, match="lr must be"):
        train(dataset, REPO, out, steps=6, progress=False, resume=True, lr=0.0)


def test_augmented_training_uses_lerobots_transforms_and_a_resume_keeps_them(dataset, tmp_path):
    from lerobot.transforms.transforms import ImageTransforms

    assert image_augmentation(False) is None
    assert isinstance(image_augmentation(True), ImageTransforms)
    out = tmp_path / "run"
    train(dataset, REPO, out, steps=2, batch_size=8, save_every=2, log_every=1, progress=False,
              augment=True, **TINY)
    assert json.loads((out / TRAIN_SETTINGS_FILE).read_text())["augment"] is True
    recorded = json.loads((out / "checkpoints/last/pretrained_model/train_config.json").read_text())
    assert recorded["dataset"]["image_transforms"]["enable"] is True
    train(dataset, REPO, out, steps=3, batch_size=8, save_every=3, log_every=1, progress=False,
              resume=True)
    recorded = json.loads((out / "checkpoints/last/pretrained_model/train_config.json").read_text())
    assert recorded["dataset"]["image_transforms"]["enable"] is True


def test_fine_tuning_starts_from_a_checkpoints_weights_and_normalisation(dataset, trained, tmp_path):
    from safetensors.torch import load_file

    other = make_dataset(tmp_path / "other", episodes=2, seed=5)  # other harvest points: other stats
    out = tmp_path / "tuned"
    report = train(other, REPO, out, steps=2, batch_size=4, save_every=2, log_every=1, progress=False,
                       init_from=trained.checkpoint, lr=1e-5)
    assert (report.start_step, report.step, report.optimizer_steps) == (0, 2, 2)
    groups = json.loads((out / "checkpoints/last/training_state/optimizer_param_groups.json").read_text())
    assert {g["lr"] for g in groups} == {1e-5}
    settings = json.loads((out / TRAIN_SETTINGS_FILE).read_text())
    assert settings["init_from"] == str(trained.checkpoint) and settings["dataset"] == str(other.resolve())
    # the normalisation the weights were trained with, not the new dataset's
    stats = "policy_preprocessor_step_3_normalizer_processor.safetensors"
    source, tuned = load_file(str(trained.checkpoint / stats)), load_file(str(report.checkpoint / stats))
    key = f"{ENV_KEY}.mean"
    torch.testing.assert_close(tuned[key], source[key], rtol=0, atol=0)
    # the weights moved from the source's, a little (2 steps at 1e-5), not from a fresh initialisation
    a, b = load_file(str(trained.checkpoint / "model.safetensors")), load_file(str(report.checkpoint / "model.safetensors"))
    moved = max(float((a[k].float() - b[k].float()).abs().max()) for k in a)
    assert 0 < moved < 1e-3
    # a resume stays on its dataset; a fine-tune keeps the checkpoint's action frame
    with pytest.raises(ValueError, match="was trained on"):
        train(dataset, REPO, out, steps=4, progress=False, resume=True)
    with pytest.raises(ValueError, match="init_from starts a new run"):
        train(other, REPO, out, steps=4, progress=False, resume=True, init_from=trained.checkpoint)
    with pytest.raises(ValueError, match="action frame"):
        train(other, REPO, tmp_path / "stepwise", steps=2, progress=False, init_from=trained.checkpoint,
                  action_frame="step")


def test_the_fp16_scaler_is_checkpointed_and_resumed(dataset, tmp_path, monkeypatch):
    """Each checkpoint's training_state/ holds the fp16 gradient scaler's state and a resume restores
    it (a CPU GradScaler stands in: fp16 training itself needs CUDA)."""
    from harvest_bt.learning.training import train as policy_train
    from harvest_bt.learning.training.precision import SCALER_FILE

    made = cpu_fp16_precisions(monkeypatch, policy_train)
    out = tmp_path / "run"
    train(dataset, REPO, out, steps=2, batch_size=8, save_every=2, log_every=1, progress=False, **TINY)
    saved = out / "checkpoints" / "000002" / "training_state" / SCALER_FILE
    state = torch.load(saved, weights_only=True)
    assert state["_growth_tracker"] == 2
    torch.save({**state, "scale": 256.0, "_growth_tracker": 5}, saved)
    train(dataset, REPO, out, steps=3, batch_size=8, save_every=3, log_every=1, progress=False, resume=True)
    assert made[1].state_dict()["_growth_tracker"] == 6 and made[1].state_dict()["scale"] == 256.0
