"""Device choice (issue 18) on any machine: the selection logic by hand for every kind of machine,
mixed precision refused off CUDA, checkpoints that say "cuda" loading on the CPU, and the commands'
one-line errors. The CUDA paths themselves run only where CUDA is (skipped here, never faked)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from harvest_bt.cli import main
from harvest_bt.devices import Accelerators, check_amp, default_loader_workers, resolve_device

CPU_ONLY, ONE_GPU, TWO_GPUS, MAC = Accelerators(0, False), Accelerators(1, False), Accelerators(2, False), Accelerators(0, True)
needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")


@pytest.mark.parametrize("spec, machine, expected", [
    ("auto", CPU_ONLY, "cpu"), (None, CPU_ONLY, "cpu"), ("auto", ONE_GPU, "cuda:0"), ("auto", MAC, "mps"),
    ("auto", Accelerators(1, True), "cuda:0"),  # CUDA before MPS
    ("cpu", TWO_GPUS, "cpu"), ("cuda", TWO_GPUS, "cuda:0"), ("CUDA:1", TWO_GPUS, "cuda:1"), ("mps", MAC, "mps"),
])
def test_the_device_is_chosen_as_documented(spec, machine, expected):
    assert resolve_device(spec, machine) == expected


@pytest.mark.parametrize("spec, machine, message", [
    ("cuda", CPU_ONLY, "device 'cuda' is not available here (no CUDA device, no MPS; the CPU is always there)"),
    ("cuda:2", TWO_GPUS, "device 'cuda:2' is not available here (2 CUDA device(s), no MPS"),
    ("mps", ONE_GPU, "device 'mps' is not available here (1 CUDA device(s), no MPS"),
    ("tpu", CPU_ONLY, "device 'tpu' is not one of auto|cpu|cuda|cuda:N|mps"),
    ("cuda:x", ONE_GPU, "device 'cuda:x' is not one of"),
])
def test_a_device_the_machine_lacks_is_one_line(spec, machine, message):
    with pytest.raises(ValueError) as info:
        resolve_device(spec, machine)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_this_machine_is_described_truthfully():
    here = Accelerators.here()
    assert here.cuda_devices == (torch.cuda.device_count() if torch.cuda.is_available() else 0)
    assert resolve_device("cpu") == "cpu" and resolve_device("auto") == resolve_device(None)


def test_mixed_precision_is_a_cuda_feature():
    assert check_amp(None, "cpu") == check_amp("off", "mps") == "off"
    for amp in ("bf16", "fp16"):
        with pytest.raises(ValueError, match=f"amp '{amp}' needs a CUDA device \\(the run is on cpu\\)"):
            check_amp(amp, "cpu")
    with pytest.raises(ValueError, match="amp 'fp8' is not one of off, bf16, fp16"):
        check_amp("fp8", "cuda:0")
    assert default_loader_workers("cpu") == 0 and 0 <= default_loader_workers("cuda:0") <= 4


@needs_cuda
def test_fp16_is_accepted_on_cuda():
    assert check_amp("fp16", "cuda:0") == "fp16"


def _as_if_trained_on_cuda(folder):
    """Edit a CPU checkpoint to say what one trained on a GPU says: config and processors on cuda."""
    config = json.loads((folder / "config.json").read_text())
    config["device"] = "cuda"
    (folder / "config.json").write_text(json.dumps(config))
    pre = json.loads((folder / "policy_preprocessor.json").read_text())
    for step in pre["steps"]:
        if "device" in step.get("config", {}):
            step["config"]["device"] = "cuda"
    (folder / "policy_preprocessor.json").write_text(json.dumps(pre))


def test_a_checkpoint_that_says_cuda_loads_and_predicts_on_the_cpu(tmp_path):
    import shutil

    from harvest_bt.learning.training.train import train
    from harvest_bt.policy.lerobot import LeRobotPolicy
    from tiny_lerobot import E_T, REPO, RGB, TINY, X_T, make_dataset

    dataset = make_dataset(tmp_path / "ds", episodes=2, frames=12)
    report = train(dataset, REPO, tmp_path / "run", steps=2, batch_size=4, save_every=2, log_every=1,
                   progress=False, device="cpu", **TINY)
    settings = json.loads((tmp_path / "run" / "harvest_bt_train.json").read_text())
    assert settings["devices"] == [{"from_step": 0, "device": "cpu", "amp": "off"}]
    assert report.device.startswith("cpu (") and "cpu" in report.summary()
    before = LeRobotPolicy.from_checkpoint(report.checkpoint, device="cpu").predict(RGB, X_T, E_T)
    moved = tmp_path / "from_a_gpu"
    shutil.copytree(report.checkpoint, moved)
    _as_if_trained_on_cuda(moved)
    policy = LeRobotPolicy.from_checkpoint(moved, device=resolve_device("auto"))
    np.testing.assert_allclose(policy.predict(RGB, X_T, E_T), before, atol=1e-6)
    if not torch.cuda.is_available():  # LeRobot's own loader falls back to what the machine has
        from lerobot.policies.act.modeling_act import ACTPolicy

        assert ACTPolicy.from_pretrained(moved).config.device == "cpu"


def test_amp_off_cuda_is_refused_before_anything_is_written(tmp_path):
    from harvest_bt.learning.training.train import train
    from tiny_lerobot import REPO, make_dataset

    dataset = make_dataset(tmp_path / "ds", episodes=1, frames=5)
    with pytest.raises(ValueError, match="amp 'bf16' needs a CUDA device"):
        train(dataset, REPO, tmp_path / "run", steps=1, device="cpu", amp="bf16")
    assert not (tmp_path / "run").exists()


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA: the error is for one without")
@pytest.mark.parametrize("argv", [
    ["train-policy", "--dataset", "{ds}", "--out", "{out}", "--device", "cuda"],
    ["train-policy", "--dataset", "{ds}", "--out", "{out}", "--amp", "fp16"],
    ["train-detector", "--coco", "{ds}/coco.json", "--out", "{out}", "--device", "cuda:1"],
    ["train-policy", "--dataset", "{ds}", "--out", "{out}", "--gpus", "2"],
    ["train-detector", "--coco", "{ds}/coco.json", "--out", "{out}", "--gpus=2"],
    ["run", "harvest", "--profile", "mock", "--out", "{out}", "--device", "cuda"],
    ["eval", "--methods", "demonstrator", "--out", "{out}", "--device", "mps"],
])
def test_the_commands_refuse_a_missing_device_in_one_line(argv, tmp_path, capsys):
    from tiny_lerobot import make_dataset

    dataset = make_dataset(tmp_path / "ds", episodes=1, frames=5)
    (dataset / "coco.json").write_text(json.dumps({"images": [], "annotations": [], "categories": []}))
    argv = [a.format(ds=dataset, out=tmp_path / "out") for a in argv]
    capsys.readouterr()  # the dataset's own progress output
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and any(m in err[0] for m in ("not available here", "needs a CUDA device", "CUDA device(s)")), err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["train-policy", "train-detector"])
def test_gpus_relaunches_the_command_as_given_under_accelerate(command, monkeypatch):
    """--gpus N runs the same arguments, less --gpus, through ``accelerate launch`` on N GPUs."""
    import subprocess

    from harvest_bt.learning.training import distributed

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 4)
    calls = []
    monkeypatch.setattr(subprocess, "call", lambda cmd: calls.append(cmd) or 0)
    monkeypatch.setattr(distributed.shutil, "which", lambda name: "/bin/accelerate")
    source = ["--dataset", "d"] if command == "train-policy" else ["--coco", "c.json"]
    assert main([command, *source, "--gpus", "3", "--out", "o", "--steps", "5"]) == 0
    (cmd,) = calls
    assert cmd[:6] == ["/bin/accelerate", "launch", "--num_processes", "3", "--multi_gpu", cmd[5]]
    assert cmd[6:] == [command, *source, "--out", "o", "--steps", "5"]


@needs_cuda
@pytest.mark.parametrize("amp", ["off", "bf16", "fp16"])
def test_both_trainers_step_and_resume_on_cuda(amp, tmp_path):
    """What the CPU cannot check: the CUDA paths themselves (autocast, the fp16 scaler, pinned batches)."""
    from harvest_bt.learning.detection.train import TrainOptions, train_detector
    from harvest_bt.learning.training.train import train
    from tiny_detector import TINY, write_dataset
    from tiny_lerobot import REPO, TINY as TINY_ACT, make_dataset

    coco = write_dataset(tmp_path / "frames", n_images=4)
    opts = dict(batch_size=2, warmup=1, save_every=2, log_every=1, eval_every=100, lr=1e-3)
    first = train_detector(coco, None, tmp_path / "det", TINY, TrainOptions(steps=2, **opts), progress=False,
                           device="cuda", amp=amp)
    again = train_detector(coco, None, tmp_path / "det", TINY, TrainOptions(steps=3, **opts), resume=True,
                           progress=False, device="cuda", amp=amp)
    assert first["step"] == 2 and again["step"] == 3 and again["device"].startswith("cuda")
    scaler = torch.load(tmp_path / "det" / "state.pt", weights_only=False)["scaler"]
    assert (scaler is not None) == (amp == "fp16")
    dataset = make_dataset(tmp_path / "ds", episodes=1, frames=8)
    report = train(dataset, REPO, tmp_path / "policy", steps=2, batch_size=2, save_every=2, log_every=1,
                   progress=False, device="cuda", amp=amp, **TINY_ACT)
    assert report.step == 2 and report.device.startswith("cuda")
