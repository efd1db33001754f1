"""The tiny dataset and hp-act run the training tests share (session-scoped: made once).

A test module may define its own ``dataset``/``trained`` fixture (test_baselines: diffusion); pytest
then uses that one there.
"""

from __future__ import annotations

import pytest

from tiny_lerobot import REPO, TINY, make_dataset


@pytest.fixture(scope="session")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("act") / "ds")


@pytest.fixture(scope="session")
def meta(dataset):
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    return LeRobotDatasetMetadata(REPO, root=dataset)


@pytest.fixture(scope="session")
def trained(dataset, tmp_path_factory):
    """hp-act, 20 steps, a checkpoint every 10."""
    from harvest_bt.learning.training.train import train

    out = tmp_path_factory.mktemp("act") / "run"
    return train(dataset, REPO, out, method="hp-act", steps=20, batch_size=8, save_every=10,
                 log_every=5, seed=0, progress=False, **TINY)
