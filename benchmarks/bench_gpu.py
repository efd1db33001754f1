"""CPU against GPU in one run: training steps/s of hp-act and of the detector, inference per policy
chunk and per detector frame (docs/design.md §8.4). Meant for a GPU machine, a few minutes; on a
CPU-only one it measures the CPU rows and says there is no GPU.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_gpu.py [--steps 20] [--amp bf16] [--out runs/bench_gpu]

- hp-act: the shipped checkpoint's architecture (ResNet-18 ACT, dim 256, 96×128 input) trained by
  ``train-policy``'s own loop (``harvest_bt.learning.training.train``) on a synthetic LeRobotDataset
  of that shape, batch 8; steps/s after the first 3 steps (warm-up, cuDNN autotuning).
- detector: the shipped network (its own config: backbone and input size) with the keypoint head,
  forward + backward on synthetic 640×480 images with 3 fruits each, batch 4.
- inference: the shipped checkpoints, one chunk from a 480×640 frame; one detection of a frame.
- multi-GPU, where the machine has two or more: a 2-step data-parallel smoke run of each trainer on
  2 GPUs (``train-policy --gpus 2`` on the synthetic dataset, ``train-detector --gpus 2`` on 8
  rendered frames), its exit status and wall time.

Prints a Markdown table (and writes it to ``--out``/bench_gpu.md); the figures go in the README with
the GPU named.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from harvest_bt.devices import check_amp, describe_device, resolve_device


def synthetic_dataset(root: Path, episodes: int = 4, frames: int = 60) -> Path:
    """A LeRobotDataset with the demonstrations' features at the shipped policy's 96×128."""
    from lerobot.datasets import LeRobotDataset

    from harvest_bt.learning.collection.schema import DATASET_FEATURES, FPS, REPO_ID, TASK
    from harvest_bt.policy.features import ACTION_KEY, ENV_KEY, IMAGE_KEY, STATE_KEY

    rng = np.random.default_rng(0)
    ds = LeRobotDataset.create(repo_id=REPO_ID, fps=FPS, features=DATASET_FEATURES((96, 128), use_videos=False),
                               root=root, use_videos=False)
    for _ in range(episodes):
        for _ in range(frames):
            ds.add_frame({IMAGE_KEY: rng.integers(0, 256, (96, 128, 3), dtype=np.uint8),
                          STATE_KEY: rng.normal(size=7).astype(np.float32), ENV_KEY: rng.normal(size=8).astype(np.float32),
                          ACTION_KEY: rng.normal(0, 0.01, 7).astype(np.float32), "task": TASK})
        ds.save_episode()
    ds.finalize()
    return root


def policy_steps_per_s(dataset: Path, device: str, amp: str, steps: int, work: Path) -> float:
    from harvest_bt.learning.collection.schema import REPO_ID
    from harvest_bt.learning.training.train import train

    out = work / f"policy-{device.replace(':', '-')}"
    train(dataset, REPO_ID, out, steps=3, batch_size=8, save_every=10_000, log_every=1, progress=False,
          device=device, amp=amp)  # the warm-up, then the timed steps as its resume
    run = train(dataset, REPO_ID, out, steps=3 + steps, batch_size=8, save_every=10_000, log_every=1,
                progress=False, resume=True, device=device, amp=amp)
    return steps / run.seconds


def detector_steps_per_s(device: str, amp: str, steps: int) -> float:
    from harvest_bt.detection.checkpoints import load_detector
    from harvest_bt.detection.model import build_model
    from harvest_bt.learning.training.precision import Precision

    model = build_model(load_detector("shipped:hp-detector")[1]).to(device).train()
    optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-4)
    precision = Precision(amp, device)
    g = torch.Generator().manual_seed(0)

    def batch():
        images, targets = [], []
        for _ in range(4):
            images.append(torch.rand(3, 480, 640, generator=g).to(device))
            boxes = torch.tensor([[100.0, 100, 180, 180], [300, 200, 390, 290], [450, 50, 520, 120]])
            masks = torch.zeros(3, 480, 640, dtype=torch.uint8)
            for i, (x0, y0, x1, y1) in enumerate(boxes.int().tolist()):
                masks[i, y0:y1, x0:x1] = 1
            keypoints = torch.stack([(boxes[:, 0] + boxes[:, 2]) / 2, boxes[:, 3] - 5, torch.full((3,), 2.0)], 1)[:, None]
            targets.append({"boxes": boxes.to(device), "labels": torch.ones(3, dtype=torch.int64, device=device),
                            "masks": masks.to(device), "keypoints": keypoints.to(device)})
        return images, targets

    def one() -> None:
        images, targets = batch()
        with precision.autocast():
            loss = sum(model(images, targets).values())
        precision.update(loss, optimizer, model.parameters(), 10.0)

    return 1.0 / _timed(one, steps, device)


def inference_ms(device: str, repeats: int = 20) -> tuple[float, float]:
    from harvest_bt.drivers.learned_detector import LearnedDetector
    from harvest_bt.policy.lerobot import LeRobotPolicy
    from harvest_bt.types import RGBDFrame

    rgb = np.random.default_rng(1).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    policy = LeRobotPolicy.from_checkpoint("shipped:hp-act", device=device)
    detector = LearnedDetector("shipped:hp-detector", device=device)
    frame = RGBDFrame(rgb=rgb, depth=np.full((480, 640), 0.5, np.float32), K=np.eye(3))
    x_t, e_t = np.array([0.35, 0, 0.55, 0, 1.571, 0, 1]), np.array([0.25, 0, -0.05, 0.6, 0, 0.5, 1, 0.9])
    return (_timed(lambda: policy.predict(rgb, x_t, e_t), repeats, device) * 1e3,
            _timed(lambda: detector.detect(frame), repeats, device) * 1e3)


def multi_gpu_smoke(dataset: Path, work: Path) -> list[str]:
    """Two data-parallel steps of each trainer on 2 GPUs through its ``--gpus 2``: one line each."""
    import subprocess
    import sys

    cli = str(Path(sys.executable).parent / "harvest-bt")
    subprocess.run([cli, "render-frames", "--frames", "8", "--seed", "0", "--out", str(work / "frames")], check=True,
                   capture_output=True)
    runs = {"train-policy": ["--dataset", str(dataset), "--out", str(work / "ddp-policy"), "--batch-size", "8"],
            "train-detector": ["--coco", str(work / "frames" / "coco.json"), "--out", str(work / "ddp-detector"),
                               "--batch-size", "2"]}
    lines = []
    for command, extra in runs.items():
        t0 = time.perf_counter()
        done = subprocess.run([cli, command, *extra, "--steps", "2", "--gpus", "2"], capture_output=True, text=True)
        tail = (done.stdout.strip().splitlines() or done.stderr.strip().splitlines() or [""])[-1]
        lines.append(f"- `{command} --gpus 2 --steps 2`: exit {done.returncode} in {time.perf_counter() - t0:.0f} s: {tail}")
        print(lines[-1], flush=True)
    return lines


def _timed(call, repeats: int, device: str) -> float:
    """Seconds per call after 3 warm-up calls (the device synchronised before and after)."""
    for _ in range(3):
        call()
    _sync(device)
    t0 = time.perf_counter()
    for _ in range(repeats):
        call()
    _sync(device)
    return (time.perf_counter() - t0) / repeats


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize(device)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20, help="timed training steps per device")
    parser.add_argument("--amp", default="off", help="mixed precision on the GPU rows (off, bf16, fp16)")
    parser.add_argument("--out", default="runs/bench_gpu")
    args = parser.parse_args()
    devices = ["cpu"]
    gpu = resolve_device("auto")
    if gpu != "cpu":
        devices.append(gpu)
    work = Path(tempfile.mkdtemp(prefix="bench_gpu-"))
    try:
        dataset = synthetic_dataset(work / "dataset")
        rows = []
        for device in devices:
            amp = check_amp(args.amp if device != "cpu" else "off", device)
            policy = policy_steps_per_s(dataset, device, amp, args.steps, work)
            detector = detector_steps_per_s(device, amp, max(2, args.steps // 4))
            chunk_ms, frame_ms = inference_ms(device)
            rows.append(f"| {describe_device(device)} | {amp} | {policy:.2f} | {detector:.2f} | {chunk_ms:.1f} | {frame_ms:.1f} |")
            print(rows[-1], flush=True)
        smoke = multi_gpu_smoke(dataset, work) if torch.cuda.is_available() and torch.cuda.device_count() >= 2 else []
    finally:
        shutil.rmtree(work, ignore_errors=True)
    table = "\n".join(["| device | amp | hp-act train steps/s (batch 8) | detector train steps/s (batch 4, 640×480) "
                       "| policy chunk (ms) | detector frame (ms) |", "|---|:-:|:-:|:-:|:-:|:-:|", *rows])
    if gpu == "cpu":
        table += "\n\nNo GPU on this machine: the GPU rows are not measured."
    table += "\n\n" + ("\n".join(smoke) if smoke else "Fewer than 2 GPUs: no multi-GPU smoke run.")
    print(table)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_gpu.md").write_text(table + "\n")


if __name__ == "__main__":
    main()
