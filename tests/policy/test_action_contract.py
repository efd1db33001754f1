"""The shipped checkpoint's action contract for LeRobot users: ``predict_action_chunk`` and
``select_action`` outputs are chunk-frame poses, and the helpers turn them into the per-step actions
harvest-bt itself executes (the same chunk LeRobotPolicy.predict returns)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from harvest_bt.policy.action_frames import chunk_from_steps
from harvest_bt.policy.contract import SelectActionSteps, action_frame_of, executable_actions
from harvest_bt.policy.lerobot import LeRobotPolicy

X_T = np.array([0.35, 0.0, 0.55, 0.0, 1.571, 0.0, 1.0])
E_T = np.array([0.25, 0.0, -0.05, 0.60, 0.0, 0.50, 1.0, 0.9])


@pytest.fixture(scope="module")
def shipped():
    return LeRobotPolicy.from_checkpoint("shipped:hp-act")


def test_the_shipped_checkpoint_says_chunk_and_lerobots_own_path_gives_the_same_steps(shipped):
    assert action_frame_of("shipped:hp-act") == "chunk"
    rgb = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    ours = shipped.predict(rgb, X_T, E_T)
    # what a LeRobot user does: preprocess, predict_action_chunk, postprocess
    with torch.inference_mode():
        batch = shipped.preprocessor(shipped.observation(rgb, X_T, E_T))
        raw = shipped.postprocessor(shipped.policy.predict_action_chunk(batch))
    np.testing.assert_allclose(executable_actions(raw, "chunk"), ours, atol=1e-6)
    # the raw outputs are poses from the query, far larger than a step late in the chunk
    raw = raw[0].numpy()
    assert np.linalg.norm(raw[49, :3]) > 5 * np.linalg.norm(ours[49, :3])
    # select_action pops the same chunk's first n_action_steps entries; the stream helper agrees
    shipped.reset()
    stream = SelectActionSteps(shipped.config.n_action_steps, "chunk")
    with torch.inference_mode():
        steps = [stream(shipped.postprocessor(shipped.policy.select_action(batch))) for _ in range(3)]
    np.testing.assert_allclose(np.stack(steps), ours[:3], atol=1e-5)


def test_the_stream_restarts_at_every_chunk_and_step_checkpoints_pass_through():
    rng = np.random.default_rng(3)
    steps_a, steps_b = rng.normal(0, 0.01, (4, 7)), rng.normal(0, 0.01, (4, 7))
    stream = SelectActionSteps(4, "chunk")
    out = [stream(a) for a in np.concatenate([chunk_from_steps(steps_a), chunk_from_steps(steps_b)])]
    np.testing.assert_allclose(np.stack(out), np.concatenate([steps_a, steps_b]), atol=1e-12)
    assert np.array_equal(SelectActionSteps(4, "step")(steps_a[0]), steps_a[0])
    np.testing.assert_allclose(executable_actions(chunk_from_steps(steps_a)[None], "chunk"), steps_a, atol=1e-12)
    with pytest.raises(ValueError, match="H×7"):
        executable_actions(np.zeros((4, 6)), "chunk")
    with pytest.raises(ValueError, match="action_frame must be one of"):
        SelectActionSteps(4, "pose")
