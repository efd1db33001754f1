"""Time the per-frame perception and scheduling math, eq. (5)–(8), on one core.

A synthetic 640×480 RGB-D frame holds 10 disk-shaped fruits (radius 25–40 px): some overlap, some have
a nearer leaf rectangle partly in front, a few have a depth outlier at the predicted harvest point u
(forcing eq. 5's window search). The timed call is ``build_candidates`` followed by ``rank_candidates``;
the figure is the median over the repetitions, after a warm-up. Goal: ≤ 5 ms per frame.

    python benchmarks/bench_perception.py [--reps 300]
"""

from __future__ import annotations

import os

# One core, one thread: set before numpy/cv2 load their thread pools.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from harvest_bt.method.candidates import build_candidates  # noqa: E402
from harvest_bt.method.scheduling import rank_candidates  # noqa: E402
from harvest_bt.types import Detection, RGBDFrame  # noqa: E402

H, W = 480, 640
K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
# Fruit centre (col, row), radius px, depth m, leaf in front?, depth outlier at u?
FRUITS = [
    ((100, 100), 30, 0.62, False, False),
    ((150, 120), 35, 0.60, False, True),  # overlaps the first
    ((300, 110), 40, 0.70, True, False),
    ((480, 90), 25, 0.55, False, False),
    ((560, 140), 32, 0.66, True, True),
    ((120, 330), 38, 0.58, False, False),
    ((200, 360), 28, 0.64, True, False),  # overlaps the previous
    ((360, 300), 36, 0.72, False, True),
    ((420, 340), 30, 0.68, False, False),  # overlaps the previous
    ((560, 380), 40, 0.75, True, False),
]


def make_scene(rng: np.random.Generator) -> tuple[RGBDFrame, list[Detection]]:
    """The synthetic frame and its 10 detections (u offset from the centre, confidence ≥ 0.6)."""
    depth = np.full((H, W), 1.5, dtype=np.float32)  # background canopy, behind every fruit
    rows, cols = np.mgrid[0:H, 0:W]
    taken = np.zeros((H, W), dtype=bool)  # pixels already claimed by something nearer
    detections = []
    # Nearest fruits first: a mask is the visible part of its disk, as a detector would return it.
    for (cx, cy), rad, z, leaf, outlier in sorted(FRUITS, key=lambda f: f[2]):
        if leaf:
            r0, c0 = cy - rad // 2, cx - rad - 10
            leaf_px = np.zeros((H, W), dtype=bool)
            leaf_px[r0 : r0 + rad, c0 : c0 + rad] = True
            leaf_px &= ~taken
            depth[leaf_px] = z - 0.08
            taken |= leaf_px
        mask = ((cols - cx) ** 2 + (rows - cy) ** 2 <= rad**2) & ~taken
        taken |= mask
        depth[mask] = z + rng.normal(0.0, 0.002, size=np.count_nonzero(mask)).astype(np.float32)
        u = np.array([cx + 0.3 * rad, cy - 0.2 * rad])
        if outlier:
            ui, vi = np.floor(u + 0.5).astype(int)
            depth[vi - 1 : vi + 2, ui - 1 : ui + 2] = z + 0.2
        detections.append(Detection(mask=mask, u=u, confidence=float(rng.uniform(0.6, 0.99))))
    depth[rng.random((H, W)) < 0.02] = 0.0  # sensor dropouts
    rgb = np.zeros((H, W, 3), dtype=np.uint8)
    return RGBDFrame(rgb=rgb, depth=depth, K=K), detections


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=300)
    parser.add_argument("--warmup", type=int, default=20)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {0})
    cv2.setNumThreads(1)

    frame, detections = make_scene(np.random.default_rng(0))
    T_BC = np.eye(4)
    p_ee = np.array([0.0, 0.0, 0.3])

    def once() -> list:
        return rank_candidates(build_candidates(frame, detections, T_BC), p_ee)

    for _ in range(args.warmup):
        ranked = once()
    times = []
    for _ in range(args.reps):
        t0 = time.perf_counter()
        once()
        times.append(time.perf_counter() - t0)
    ms = 1e3 * float(np.median(times))
    moved = sum(not np.array_equal(c.u_star, np.floor(c.detection.u + 0.5)) for c in ranked)
    print(
        f"  {len(ranked)} candidates, {moved} moved by the eq. 5 window search, "
        f"phi = {', '.join(f'{c.phi:.2f}' for c in ranked)}"
    )
    print(f"perception eq.5-8, {len(detections)} fruits, {W}x{H}: {ms:.2f} ms/frame (median of {args.reps})")


if __name__ == "__main__":
    main()
