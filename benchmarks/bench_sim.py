"""Time the simulated canopy: physics with the arm moving, one RGB-D(+segmentation) frame, ground truth.

The world is the ``moderate`` preset. Physics: the arm follows a smooth joint-space motion around the
home pose (targets and feed-forward velocities streamed at 125 Hz, i.e. ``set_arm_targets(q, qd,
duration=0.008)`` then ``step(4)`` at the 0.002 s timestep), the gripper opening and closing; the figure is physics steps per
wall second, magnet checks included, and the real-time factor it implies. Render: one
:meth:`SimRenderer.render` at 640×480 (colour, depth with D405-like noise and holes, segmentation).
Ground truth: one :func:`ground_truth` on that frame. Medians over the repetitions, after a warm-up.

    python benchmarks/bench_sim.py [--steps 4000] [--frames 30]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from typing import TYPE_CHECKING  # noqa: E402

import numpy as np  # noqa: E402

if TYPE_CHECKING:
    from harvest_bt.drivers.sim.world import SimWorld


def bench_physics(world: SimWorld, steps: int, substeps: int = 4) -> tuple[float, float]:
    """(steps per second, max joint tracking error in rad) with the arm in motion."""
    world.reset()
    amp = np.array([0.35, 0.15, 0.15, 0.5, 0.4, 0.6])
    freq = np.array([0.25, 0.3, 0.35, 0.4, 0.45, 0.5])  # Hz
    dt = world.model.opt.timestep * substeps
    n = steps // substeps
    err = 0.0
    t0 = time.perf_counter()
    for k in range(n):
        t = (k + 1) * dt
        w = 2 * np.pi * freq
        q = world.initial_q + amp * np.sin(w * t)
        qd = amp * w * np.cos(w * t)
        world.set_arm_targets(q, qd, duration=dt)
        if k % 60 == 0:
            world.set_gripper_opening(0.0 if (k // 60) % 2 else 1.0)
        world.step(substeps)
        err = max(err, float(np.max(np.abs(world.arm_q() - q))))
    wall = time.perf_counter() - t0
    return n * substeps / wall, err


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--layout", default="moderate")
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; before MuJoCo is first imported
    from harvest_bt.drivers.sim.groundtruth import ground_truth
    from harvest_bt.drivers.sim.presets import preset
    from harvest_bt.drivers.sim.render import SimRenderer
    from harvest_bt.drivers.sim.world import SimWorld

    world = SimWorld(preset(args.layout))
    bench_physics(world, 400)  # warm-up
    sps, err = bench_physics(world, args.steps)
    rtf = sps * world.model.opt.timestep
    print(f"physics: {sps:,.0f} steps/s with the arm moving ({args.layout}, timestep "
          f"{world.model.opt.timestep} s): real-time factor {rtf:.1f}x; max tracking error {err * 1e3:.2f} mrad")

    world.reset()
    renderer = SimRenderer(world)
    renderer.render()
    render_ms, gt_ms = [], []
    for _ in range(args.frames):
        t0 = time.perf_counter()
        out = renderer.render()
        t1 = time.perf_counter()
        ground_truth(world, out)
        t2 = time.perf_counter()
        render_ms.append((t1 - t0) * 1e3)
        gt_ms.append((t2 - t1) * 1e3)
        world.step(4)
    cfg = renderer.config
    print(f"render: {statistics.median(render_ms):.1f} ms per RGB-D + segmentation frame at {cfg.width}×{cfg.height} "
          f"(median of {args.frames})")
    print(f"ground truth: {statistics.median(gt_ms):.1f} ms per frame ({len(world.fruit_ids)} fruits, median of {args.frames})")
    renderer.close()


if __name__ == "__main__":
    main()
