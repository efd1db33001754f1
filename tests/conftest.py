"""Shared fixtures: the shipped tree library and mock drivers on a scripted scene."""

from __future__ import annotations

import copy
import os
from pathlib import Path

import py_trees
import pytest
import yaml

os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
MOCK_PROFILE = yaml.safe_load((REPO / "trees" / "profiles" / "mock.yaml").read_text())


LEARNING_TESTS = Path(__file__).resolve().parent / "learning"


def pytest_collection_modifyitems(config, items):
    """Every test under tests/learning/ carries the ``learning`` marker (``-m "not learning"`` skips them)."""
    for item in items:
        if LEARNING_TESTS in Path(str(item.fspath)).resolve().parents:
            item.add_marker(pytest.mark.learning)


@pytest.fixture(autouse=True)
def clean_blackboard():
    """py_trees' blackboard is process-wide: give every test an empty one."""
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()
    py_trees.blackboard.Blackboard.disable_activity_stream()


@pytest.fixture(scope="session")
def library():
    from harvest_bt.tree.loader import TreeLibrary

    return TreeLibrary.load([REPO / "trees"])


def mock_config(fruits=None, leaves=None, dropouts=None, **extra):
    """The mock profile's config with the scene (and any other entry) replaced."""
    config = copy.deepcopy(MOCK_PROFILE["config"])
    if fruits is not None:
        config["scene"]["fruits"] = fruits
    if leaves is not None:
        config["scene"]["leaves"] = leaves
    if dropouts is not None:
        config["scene"]["dropouts"] = dropouts
    config.update(extra)
    return config


def mock_drivers(**kwargs):
    from harvest_bt.drivers.mock.profile import build

    return build(mock_config(**kwargs))


PROFILE_PARAMS = dict(MOCK_PROFILE["params"])

#: the sim's ground-truth detector: the renderer's masks and harvest points with the world's fruit ids,
#: fast and independent of a trained model (the learned default has its own tests)
GROUND_TRUTH = {"type": "ground_truth"}


def sim_profile(**config):
    """The sim profile on the ground-truth detector, with any other config entries replaced."""
    from harvest_bt.drivers.profiles import load_profile

    profile = load_profile("sim")
    profile.config.update({"detector": dict(GROUND_TRUTH), **config})
    return profile
