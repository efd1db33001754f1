"""IK success and time on the shipped arms: random reachable poses (FK of uniform random joints within
the limits) solved from the arm's home posture, with 0, 8 and 16 restarts (harvest_bt.motion.kinematics).

    .venv/bin/python benchmarks/bench_ik.py [--goals 200] [--seed 7]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from harvest_bt.motion.config import ARMS_DIR, load_arm


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", type=int, default=200)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    print("| arm | joints | restarts | reached | mean time per solve |")
    print("|---|:-:|:-:|:-:|:-:|")
    for name in ("harvest_arm", "ur5", "panda"):
        arm = load_arm(ARMS_DIR / name / "arm.yaml")
        kin = arm.kinematics
        rng = np.random.default_rng(args.seed)
        goals = [kin.fk(rng.uniform(kin.lower, kin.upper)) for _ in range(args.goals)]
        for restarts in (0, 8, 16):
            t0 = time.perf_counter()
            reached = sum(kin.ik(T, arm.home, max_iter=200, restarts=restarts).success for T in goals)
            ms = (time.perf_counter() - t0) / len(goals) * 1e3
            print(f"| {name} | {kin.nq} | {restarts} | {reached / len(goals):.1%} | {ms:.1f} ms |")


if __name__ == "__main__":
    main()
