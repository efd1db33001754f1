"""Real-time factor of whole harvesting episodes on the MuJoCo canopy (issue goal: ≥ 5x on 2 cores).

Runs the `harvest` tree with the sim profile (its default learned detector, or ``--detector
ground_truth``; the scripted demonstrator; Ruckig-smoothed Pinocchio IK at 120 Hz, physics at 480 Hz,
640x480 RGB-D rendering at every capture) on each preset layout until no candidate is left, without
and with the run's dumps, and prints the run clock over the wall clock.

Run: MUJOCO_GL=egl .venv/bin/python benchmarks/bench_episode.py [--detector ground_truth]
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

from harvest_bt.drivers.profiles import load_profile
from harvest_bt.run import run_tree
from harvest_bt.tree.loader import TreeLibrary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--detector", choices=("profile", "ground_truth"), default="profile",
                        help="the sim profile's own (learned) detector, or the renderer's ground truth")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; MuJoCo loads with the sim profile
    library = TreeLibrary.load()
    totals = {False: [0.0, 0.0], True: [0.0, 0.0]}
    for layout in ("sparse", "moderate", "dense", "clustered"):
        for dumps in (False, True):
            profile = load_profile("sim")
            profile.config["policy"] = {"type": "demonstrator"}  # the scripted one, not the shipped ACT
            profile.config["layout"] = layout
            if args.detector == "ground_truth":
                profile.config["detector"] = {"type": "ground_truth"}
            drivers = profile.build()
            with tempfile.TemporaryDirectory() as tmp:
                report = run_tree(library, "harvest", drivers, out_dir=Path(tmp) if dumps else None)
            totals[dumps][0] += report.sim_time_s
            totals[dumps][1] += report.wall_time_s
            print(f"{layout:10s} {'with dumps' if dumps else 'no dumps  '}: {len(report.attempts)} attempts, "
                  f"{report.summary['successes']} successes, {report.sim_time_s:6.1f} s run clock in "
                  f"{report.wall_time_s:5.1f} s wall: {report.sim_time_s / report.wall_time_s:5.1f}x real time")
    for dumps, (sim, wall) in totals.items():
        print(f"all presets {'with dumps' if dumps else 'no dumps'}: {sim:.1f} s run clock in {wall:.1f} s wall, "
              f"real-time factor {sim / wall:.1f}x")


if __name__ == "__main__":
    main()
