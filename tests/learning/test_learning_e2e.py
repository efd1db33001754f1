"""The learning loop end to end, tiny: collect 2 demonstrations in the sim, train a tiny ACT for a few
steps through LeRobot, load it back with ``from_pretrained``, and run it in the harvest tree for one
attempt. Nothing here checks that the tiny policy harvests: only that every link of the chain holds."""

from __future__ import annotations

import numpy as np

from harvest_bt.drivers.profiles import load_profile
from harvest_bt.learning.collection.collect import collect
from harvest_bt.learning.collection.schema import REPO_ID
from harvest_bt.learning.training.train import train
from harvest_bt.policy.lerobot import LeRobotPolicy
from harvest_bt.run import run_tree

TINY = {"dim_model": 32, "n_heads": 2, "dim_feedforward": 64, "n_encoder_layers": 1, "n_decoder_layers": 1,
        "n_vae_encoder_layers": 1, "latent_dim": 8}


def test_collect_train_load_and_run_one_attempt(library, tmp_path):
    report = collect(tmp_path / "demos", 2, seed=3, progress=False, image_shape=(48, 64))
    assert report.kept == 2 and report.complete
    trained = train(tmp_path / "demos", REPO_ID, tmp_path / "train", method="hp-act", steps=4,
                    batch_size=4, save_every=4, log_every=2, progress=False, **TINY)
    assert trained.step == 4
    policy = LeRobotPolicy.from_checkpoint(tmp_path / "train")
    profile = load_profile("sim")
    profile.config["policy"] = {"type": "demonstrator"}  # the scripted one, not the shipped ACT
    drivers = profile.build()
    drivers.policy = policy
    run = run_tree(library, "harvest", drivers, out_dir=tmp_path / "run", overrides={"max_attempts": 1})
    assert run.error is None, run.error
    assert len(run.attempts) == 1
    chunk = np.load(tmp_path / "run" / "trace.npz")["q"]
    assert len(chunk) > 0  # the arm moved under the learned policy's chunks
