"""The HarvestPoint-ACT checkpoint that ships with harvest-bt: it loads through LeRobot's own
``from_pretrained``, predicts a full chunk from a full-resolution frame, and is the sim profile's
default policy."""

from __future__ import annotations

import json

import numpy as np
import pytest

from harvest_bt.drivers.profiles import load_profile
from harvest_bt.policy.checkpoints import shipped_checkpoint, shipped_names
from harvest_bt.policy.features import ENV_KEY, IMAGE_KEY, STATE_KEY
from harvest_bt.policy.lerobot import LeRobotPolicy


def test_the_shipped_checkpoint_is_an_hp_act_policy_with_its_processors_and_card():
    folder = shipped_checkpoint("hp-act")
    assert "hp-act" in shipped_names()
    names = {f.name for f in folder.iterdir()}
    assert {"config.json", "model.safetensors", "policy_preprocessor.json", "policy_postprocessor.json",
            "MODEL_CARD.md"} <= names
    config = json.loads((folder / "config.json").read_text())
    assert config["type"] == "act" and config["chunk_size"] == 100 and config["n_action_steps"] == 50
    assert set(config["input_features"]) == {IMAGE_KEY, STATE_KEY, ENV_KEY}
    assert config["pretrained_backbone_weights"] is None and config["push_to_hub"] is False
    card = (folder / "MODEL_CARD.md").read_text()
    for needed in ("harvest-bt collect", "harvest-bt train-policy", "steps", "seed"):
        assert needed in card
    assert (folder / "model.safetensors").stat().st_size < 40e6  # compact: fp16


def test_lerobot_from_pretrained_loads_it():
    from lerobot.policies.act.modeling_act import ACTPolicy

    policy = ACTPolicy.from_pretrained(shipped_checkpoint("hp-act"))
    assert policy.config.env_state_feature is not None  # e_t is an input
    assert all(np.isfinite(p.detach().numpy()).all() for p in policy.parameters())


def test_it_predicts_a_finite_100_by_7_chunk_from_a_full_resolution_frame():
    policy = LeRobotPolicy.from_checkpoint("shipped:hp-act")
    assert policy.method == "hp-act" and policy.chunk_size == 100
    rgb = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    x_t = np.array([0.35, 0.0, 0.55, 0.0, 1.571, 0.0, 1.0])
    e_t = np.array([0.25, 0.0, -0.05, 0.60, 0.0, 0.50, 1.0, 0.9])  # a target 25 cm ahead, 5 cm down
    chunk = policy.predict(rgb, x_t, e_t)
    assert chunk.shape == (100, 7) and np.isfinite(chunk).all()
    # the first second of the chunk heads towards the harvest point (what e_t is for)
    assert float(chunk[:12, :3].sum(0) @ e_t[:3]) > 0


def test_the_sim_profile_runs_it_by_default_and_names_what_is_missing():
    profile = load_profile("sim")
    assert profile.config["policy"] == {"type": "act", "checkpoint": "shipped:hp-act"}
    with pytest.raises(FileNotFoundError, match="no shipped checkpoint 'nonesuch' \\(shipped: .*hp-act"):
        LeRobotPolicy.from_checkpoint("shipped:nonesuch")


@pytest.mark.slow
def test_the_main_job_harvests_with_the_shipped_policy(library, tmp_path):
    """`harvest-bt run harvest` as the README runs it, on the sparse preset: the shipped
    HarvestPoint-ACT drives every attempt, the run ends without a fault, most fruits reach the bin
    (the evaluation's figures are in the README; this is a floor, not the figure)."""
    from harvest_bt.run import run_tree

    profile = load_profile("sim")
    profile.config["layout"] = "sparse"
    drivers = profile.build()
    assert isinstance(drivers.policy, LeRobotPolicy) and drivers.policy.method == "hp-act"
    report = run_tree(library, "harvest", drivers, out_dir=tmp_path)
    assert report.error is None, report.error
    successes = sum(a["success"] for a in report.attempts)
    assert len(report.attempts) >= 5 and successes >= 3, report.attempts
    assert sorted(drivers.extras["world"].fruits_in_bin()) == sorted(
        a["fruit_id"] for a in report.attempts if a["success"])
