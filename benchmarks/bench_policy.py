"""Policy costs on the CPU: ACT inference per chunk at the deployed resolution, training throughput,
and (optionally) one full evaluation's wall time (issue 4's benchmark).

- inference: :class:`~harvest_bt.policy.lerobot.LeRobotPolicy` on a full-resolution 480×640 wrist
  frame (downscale to the checkpoint's input, processors, ``predict_action_chunk`` of the whole
  100×7 chunk), median and 90th percentile over ``--queries`` queries after 3 warm-up queries; the
  shipped checkpoint unless ``--checkpoint`` says otherwise;
- training: ``--train-steps`` steps of :func:`harvest_bt.learning.training.train.train` for ``--method`` on a
  dataset (``--dataset``, a ``harvest-bt collect`` folder; without one, 2 demonstrations are
  collected into a temporary folder first), batch 8, the default model: steps/s over the steps after
  the first 5 (data loading included, checkpoint writing excluded);
- evaluation (``--eval``): ``harvest-bt eval`` of the checkpoint on 25 cases (the paper's protocol),
  its wall time.

Run: .venv/bin/python benchmarks/bench_policy.py [--checkpoint PATH] [--dataset DIR] [--eval]
Torch uses every core it is given; the figures in the README say whether the other core was busy.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np


def bench_inference(checkpoint: str, queries: int) -> None:
    from harvest_bt.policy.lerobot import LeRobotPolicy

    policy = LeRobotPolicy.from_checkpoint(checkpoint)
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)
    x_t = np.array([0.35, 0.0, 0.55, 0.0, 1.57, 0.0, 1.0])
    e_t = np.array([0.25, 0.02, -0.05, 0.60, 0.02, 0.50, 1.0, 0.9])
    masks = np.zeros_like(rgb) if policy.uses_masks else None
    times = []
    for i in range(queries + 3):
        t0 = time.perf_counter()
        chunk = policy.predict(rgb, x_t, e_t, masks) if masks is not None else policy.predict(rgb, x_t, e_t)
        if i >= 3:
            times.append(time.perf_counter() - t0)
    times.sort()
    print(f"inference ({policy.method}, input {policy.image_shape[0]}×{policy.image_shape[1]}, chunk "
          f"{chunk.shape[0]}×{chunk.shape[1]}, torch threads {_threads()}): median "
          f"{1e3 * statistics.median(times):.1f} ms, p90 {1e3 * times[int(0.9 * (len(times) - 1))]:.1f} ms "
          f"per chunk over {len(times)} queries (goal ≤ 100 ms)")


def bench_training(dataset: str | None, method: str, steps: int) -> None:
    from harvest_bt.learning.collection.collect import collect
    from harvest_bt.learning.collection.schema import REPO_ID
    from harvest_bt.learning.training.train import train

    with tempfile.TemporaryDirectory() as tmp:
        if dataset is None:
            dataset = str(Path(tmp) / "demos")
            print("collecting 2 demonstrations for the training benchmark…")
            collect(Path(dataset), 2, seed=0, progress=False)
        report = train(Path(dataset), REPO_ID, Path(tmp) / "train", method=method, steps=steps,
                           batch_size=8, save_every=10 * steps, log_every=1, progress=False)
    timed = np.diff([rec["elapsed_s"] for rec in report.history][5:])
    print(f"training ({method}, batch 8, torch threads {_threads()}): {1.0 / float(np.median(timed)):.2f} steps/s "
          f"(median {float(np.median(timed)):.3f} s per step over {len(timed)} steps)")


def bench_eval(checkpoint: str) -> None:
    from harvest_bt.learning.evaluation.evaluate import evaluate

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        report = evaluate({"hp-act": checkpoint}, Path(tmp), cases=25, seed=0, progress=False)
        wall = time.perf_counter() - t0
    s = report.methods["hp-act"].summary
    print(f"evaluation (25 cases, seed 0): {wall:.1f} s wall; success {100 * (s['success_rate'] or 0):.0f} %, "
          f"approach {100 * (s['approach_rate'] or 0):.0f} %")


def _threads() -> int:
    import torch

    return torch.get_num_threads()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default="shipped:hp-act")
    parser.add_argument("--queries", type=int, default=50)
    parser.add_argument("--dataset", default=None, help="a harvest-bt collect folder (default: 2 fresh demos)")
    parser.add_argument("--method", default="hp-act")
    parser.add_argument("--train-steps", type=int, default=40)
    parser.add_argument("--eval", action="store_true", help="also time one full evaluation (25 cases)")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering, for the demonstrations and the evaluation
    bench_inference(args.checkpoint, args.queries)
    if args.train_steps > 0:
        bench_training(args.dataset, args.method, args.train_steps)
    if args.eval:
        bench_eval(args.checkpoint)


if __name__ == "__main__":
    main()
