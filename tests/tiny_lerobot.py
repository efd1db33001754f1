"""A tiny LeRobotDataset for the policy and training tests (imported by tests/policy and
tests/learning; tests/ is on sys.path as the folder of the root conftest).

3 episodes × 30 frames of 48×64 images whose actions are a function of e_t, the settings of a tiny
ACT transformer (the ResNet-18 is LeRobot ACT's smallest backbone).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from harvest_bt.policy.features import ACTION_KEY, ENV_KEY, IMAGE_KEY, MASK_KEY, STATE_KEY

REPO = "test/tiny"
TASK = "harvest the selected orange"
SHAPE = (48, 64)
#: ACT overrides for a CPU-tiny model
TINY = {"dim_model": 64, "n_heads": 4, "dim_feedforward": 128, "n_encoder_layers": 1,
        "n_vae_encoder_layers": 1}

#: a full-resolution wrist frame and a state to query policies with
RGB = np.random.default_rng(1).integers(0, 256, (480, 640, 3), dtype=np.uint8)
X_T = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
E_T = np.array([0.05, -0.03, 0.02, 0.05, -0.03, 0.02, 1.0, 0.9])


def features(shape: tuple[int, int] = SHAPE, masks: bool = False, use_videos: bool = False) -> dict[str, dict]:
    image = {"dtype": "video" if use_videos else "image", "shape": (*shape, 3),
             "names": ["height", "width", "channels"]}
    out = {
        IMAGE_KEY: dict(image),
        STATE_KEY: {"dtype": "float32", "shape": (7,), "names": None},
        ENV_KEY: {"dtype": "float32", "shape": (8,), "names": None},
        ACTION_KEY: {"dtype": "float32", "shape": (7,), "names": None},
    }
    if masks:
        out[MASK_KEY] = dict(image)
    return out


def make_dataset(root: Path, episodes: int = 3, frames: int = 30, shape: tuple[int, int] = SHAPE, seed: int = 0,
                 masks: bool = False, noise: bool = True, sessions: int = 1) -> Path:
    """Synthetic demonstrations: per episode a harvest point P; the TCP starts at the origin and moves
    by a = 0.1 P every step, the gripper open for the first two thirds; e_t = [P − p, P, v = 1,
    ĉ = 0.9] (v and ĉ constant), x_t = [p, 0, g]. The image is noise (or grey: ``noise=False``): the
    action chunk is a function of e_t only. ``sessions`` > 1 writes the episodes in that many
    finalize/resume sessions, as ``collect`` does (one episode-metadata file each)."""
    from lerobot.datasets import LeRobotDataset

    rng = np.random.default_rng(seed)
    ds = LeRobotDataset.create(repo_id=REPO, fps=12, features=features(shape, masks), root=root,
                               use_videos=False)
    for episode in range(episodes):
        if episode and sessions > 1 and episode % -(-episodes // sessions) == 0:
            ds.finalize()
            ds = LeRobotDataset.resume(REPO, root=root)
        P = rng.uniform(-0.1, 0.1, 3)
        p, g = np.zeros(3), 1.0
        for t in range(frames):
            target_g = 1.0 if t < 2 * frames // 3 else 0.0
            e = np.concatenate([P - p, P, [1.0, 0.9]]).astype(np.float32)
            x = np.concatenate([p, np.zeros(3), [g]]).astype(np.float32)
            a = np.concatenate([0.1 * P, np.zeros(3), [target_g]]).astype(np.float32)
            image = rng.integers(0, 256, (*shape, 3), dtype=np.uint8) if noise else np.full((*shape, 3), 128, np.uint8)
            frame = {IMAGE_KEY: image, STATE_KEY: x, ENV_KEY: e, ACTION_KEY: a, "task": TASK}
            if masks:
                frame[MASK_KEY] = np.zeros((*shape, 3), np.uint8)
            ds.add_frame(frame)
            p, g = p + 0.1 * P, target_g
        ds.save_episode()
    ds.finalize()
    return root


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A tiny dataset (:func:`make_dataset` defaults), one per test module that imports this fixture."""
    return make_dataset(tmp_path_factory.mktemp("act") / "ds")


@pytest.fixture(scope="module")
def meta(dataset):
    """The tiny dataset's LeRobot metadata."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    return LeRobotDatasetMetadata(REPO, root=dataset)
