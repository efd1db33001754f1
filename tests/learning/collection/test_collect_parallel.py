"""collect --workers: tries on Ray workers, written in try order by one process — the dataset of a
sequential collection with the same seed, frame for frame (slow: Ray and real sim tries)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import GROUND_TRUTH
from harvest_bt.learning.collection.collect import collect
from harvest_bt.learning.collection.dataset import CHECKPOINT_FILE, LOG_FILE
from harvest_bt.learning.collection.schema import REPO_ID
from harvest_bt.policy.features import ACTION_KEY, ENV_KEY, IMAGE_KEY, MASK_KEY, STATE_KEY

SHAPE = (48, 64)


def _collect(root, episodes, **options):
    return collect(root, episodes, seed=3, progress=False, image_shape=SHAPE, detector=GROUND_TRUTH,
                   checkpoint_every=2, **options)


def _contents(root) -> tuple[dict[str, np.ndarray], list[np.ndarray], list[dict], dict]:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(REPO_ID, root=root)
    hf = ds.hf_dataset.with_format("numpy")
    columns = {k: np.asarray(hf[k]) for k in (STATE_KEY, ENV_KEY, ACTION_KEY, "episode_index", "frame_index")}
    images = [np.concatenate([ds[i][IMAGE_KEY].numpy(), ds[i][MASK_KEY].numpy()]) for i in range(ds.num_frames)]
    log = [{k: v for k, v in json.loads(line).items() if k != "wall_s"}
           for line in (root / LOG_FILE).read_text().splitlines()]
    return columns, images, log, json.loads((root / CHECKPOINT_FILE).read_text())["next_try"]


@pytest.mark.slow
def test_two_workers_collect_the_dataset_one_process_collects(tmp_path) -> None:
    pytest.importorskip("ray")
    one = _collect(tmp_path / "one", 3)
    two = _collect(tmp_path / "two", 3, workers=2)
    assert (two.kept, two.dropped, two.tries, two.total_episodes) == (one.kept, one.dropped, one.tries, 3)
    columns, images, log, next_try = _contents(tmp_path / "one")
    columns2, images2, log2, next_try2 = _contents(tmp_path / "two")
    assert log2 == log and next_try2 == next_try
    for key, value in columns.items():
        assert np.array_equal(columns2[key], value), key
    assert len(images2) == len(images) and all(np.array_equal(a, b) for a, b in zip(images, images2))

    # grown on workers, resumed from its checkpoint: still the sequential collection's next episode
    more = _collect(tmp_path / "two", 4, workers=2)
    again = _collect(tmp_path / "one", 4)
    assert (more.resumed_from, more.total_episodes) == (again.resumed_from, again.total_episodes) == (3, 4)
    assert _contents(tmp_path / "two")[2] == _contents(tmp_path / "one")[2]
