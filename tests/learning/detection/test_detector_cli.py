"""The detector's commands end to end on tiny inputs, and their bad input: one line, exit 2."""

from __future__ import annotations

import json

import pytest

from harvest_bt.cli import main
from tiny_detector import write_dataset


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    return write_dataset(root / "train", n_images=4), write_dataset(root / "val", n_images=2, seed=1, layout_seed0=900)


def _one_line_exit_2(capsys, argv, *needles):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("harvest-bt: error:"), err
    for needle in needles:
        assert needle in err, err


def test_train_export_and_evaluate(tmp_path, sets, capsys):
    train, val = sets
    out = tmp_path / "run"
    assert main(["train-detector", "--coco", str(train), "--val", str(val), "--backbone", "mobilenet_v3_large_fpn",
                 "--out", str(out), "--steps", "2", "--batch-size", "2", "--save-every", "1", "--eval-every", "2",
                 "--eval-images", "1"]) == 0
    text = capsys.readouterr().out
    assert "finished at step 2/2" in text and (out / "best" / "detector.json").exists()
    assert json.loads((out / "run.json").read_text())["options"]["eval_images"] == 1
    assert main(["export-detector", str(out), "--out", str(tmp_path / "ship")]) == 0
    assert "float16 weights" in capsys.readouterr().out
    assert json.loads((tmp_path / "ship" / "detector.json").read_text())["dtype"] == "float16"
    assert main(["eval-detector", str(tmp_path / "ship"), "--coco", str(val), "--out", str(tmp_path / "ev"),
                 "--figure-frames", "1"]) == 0
    assert "| mask AP |" in capsys.readouterr().out
    summary = json.loads((tmp_path / "ev" / "detector_eval.json").read_text())
    assert summary["fruits"] == 4 and len(summary["phi_bins"]) == 4
    assert (tmp_path / "ev" / "predictions.png").exists()


def test_bad_input_is_one_line_exit_2(tmp_path, sets, capsys):
    train, val = sets
    _one_line_exit_2(capsys, ["train-detector", "--coco", str(tmp_path / "none.json"), "--out", str(tmp_path / "o")],
                     "none.json", "no such file")
    _one_line_exit_2(capsys, ["train-detector", "--coco", str(train), "--val", str(train), "--out", str(tmp_path / "o")],
                     "canopy layout seed")
    _one_line_exit_2(capsys, ["train-detector", "--coco", str(train), "--out", str(tmp_path / "o"), "--steps", "0"],
                     "steps")
    _one_line_exit_2(capsys, ["train-detector", "--coco", str(train), "--out", str(tmp_path / "o"), "--eval-images", "0"],
                     "eval_images")
    _one_line_exit_2(capsys, ["train-detector", "--coco", str(train), "--out", str(tmp_path / "o2"),
                              "--init-from", str(tmp_path / "coco.pth")], "nothing is downloaded")
    _one_line_exit_2(capsys, ["eval-detector", str(tmp_path / "nockpt"), "--coco", str(val), "--out", str(tmp_path / "e")],
                     "detector checkpoint not found")
    _one_line_exit_2(capsys, ["eval-detector", "shipped:nope", "--coco", str(val), "--out", str(tmp_path / "e")],
                     "no shipped detector 'nope'")
    _one_line_exit_2(capsys, ["export-detector", str(tmp_path), "--out", str(tmp_path / "x")], "no detector checkpoint")
    _one_line_exit_2(capsys, ["run", "harvest", "--detector", str(tmp_path / "nockpt"), "--out", str(tmp_path / "r")],
                     "detector checkpoint not found")
    _one_line_exit_2(capsys, ["eval", "--methods", "demonstrator", "--cases", "1", "--detector", "shipped:nope",
                              "--out", str(tmp_path / "ev2")], "no shipped detector 'nope'")
    _one_line_exit_2(capsys, ["run", "harvest", "--profile", "mock", "--detector", "ground_truth"],
                     "takes no --detector")
    _one_line_exit_2(capsys, ["render-frames", "--frames", "0", "--out", str(tmp_path / "f")], "--frames must be ≥ 1")
    _one_line_exit_2(capsys, ["render-frames", "--frames", "2", "--seed", "-1", "--out", str(tmp_path / "f")], "--seed")


def test_input_size_sets_the_networks_resolution_and_a_resume_keeps_it(tmp_path, sets, capsys):
    train, _ = sets
    out = tmp_path / "run"
    assert main(["train-detector", "--coco", str(train), "--out", str(out), "--input-size", "160x120", "--steps", "1",
                 "--batch-size", "2", "--warmup", "1"]) == 0
    config = json.loads((out / "run.json").read_text())["config"]
    assert (config["min_size"], config["max_size"], config["backbone"]) == (120, 160, "mobilenet_v3_large_fpn")
    assert json.loads((out / "run.json").read_text())["options"]["warmup"] == 1
    # a resume that names no network continues the run's own; naming another one is refused
    assert main(["train-detector", "--coco", str(train), "--out", str(out), "--resume", "--steps", "2",
                 "--batch-size", "2", "--warmup", "1"]) == 0
    assert "finished at step 2/2" in capsys.readouterr().out
    assert json.loads((out / "model" / "detector.json").read_text())["config"]["min_size"] == 120
    _one_line_exit_2(capsys, ["train-detector", "--coco", str(train), "--out", str(out), "--resume", "--steps", "3",
                              "--batch-size", "2", "--warmup", "1", "--input-size", "320x240"],
                     "another config", "min_size")
    # fine-tuning from a checkpoint keeps its network (here 160×120) unless told otherwise
    assert main(["train-detector", "--coco", str(train), "--out", str(tmp_path / "ft"), "--init-from", str(out),
                 "--steps", "1", "--batch-size", "2", "--warmup", "1"]) == 0
    assert json.loads((tmp_path / "ft" / "run.json").read_text())["config"] == config
    assert main(["train-detector", "--coco", str(train), "--out", str(tmp_path / "ft2"), "--init-from", str(out),
                 "--input-size", "128x96", "--steps", "1", "--batch-size", "2", "--warmup", "1"]) == 0
    assert json.loads((tmp_path / "ft2" / "run.json").read_text())["config"] == {**config, "min_size": 96, "max_size": 128}
    capsys.readouterr()  # the runs' progress bars
    for bad in ("640", "480x640", "axb", "16x8"):
        _one_line_exit_2(capsys, ["train-detector", "--coco", str(train), "--out", str(tmp_path / "b"),
                                  "--input-size", bad], "--input-size", bad)
