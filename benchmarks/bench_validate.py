"""How long ``harvest-bt validate`` takes on a large tree file, and how much memory (issue goal: seconds
for a 5 MB file).

The file is the shipped harvest tree family (``trees/harvest.yaml``'s trees, each renamed with a
suffix and its Subtree references with it) repeated until it reaches ``--mb`` megabytes; the
``*_tree`` parameters still name the shipped subtrees, which validate loads beside the file.
``validate`` is run as a user runs it, in a fresh process, ``--repeat`` times; wall time and the
peak resident memory of those processes are printed.

Run: .venv/bin/python benchmarks/bench_validate.py [--mb 5] [--repeat 3]
"""

from __future__ import annotations

import argparse
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TREES = Path(__file__).resolve().parents[1] / "trees"


def big_library(size: int) -> tuple[str, int]:
    """A tree file of about ``size`` bytes made of renamed copies of the harvest trees; and the copy count."""
    text = (TREES / "harvest.yaml").read_text()
    head, body = text.split("trees:\n", 1)
    names = re.findall(r"^  (\w+):$", body, flags=re.M)
    referenced = "|".join(sorted(names, key=len, reverse=True))
    parts, copies = [head, "trees:\n"], 0
    while sum(map(len, parts)) < size:
        renamed = re.sub(r"^  (\w+):$", rf"  \1_{copies}:", body, flags=re.M)
        renamed = re.sub(rf"tree: ({referenced})\b", rf"tree: \1_{copies}", renamed)
        parts.append(renamed)
        copies += 1
    return "".join(parts), copies


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mb", type=float, default=5.0, help="size of the tree file")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copy(TREES / "params.yaml", Path(tmp) / "params.yaml")
        text, copies = big_library(int(args.mb * 1e6))
        file = Path(tmp) / "big.yaml"
        file.write_text(text)
        exe = Path(sys.executable).with_name("harvest-bt")
        walls = []
        for _ in range(args.repeat):
            start = time.perf_counter()
            result = subprocess.run([str(exe), "validate", str(file)], capture_output=True, text=True)
            walls.append(time.perf_counter() - start)
            if result.returncode != 0:
                print(result.stdout[:400], result.stderr[:400], file=sys.stderr)
                return 1
        peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        print(f"{len(text) / 1e6:.1f} MB, {copies} copies of the harvest trees "
              f"({result.stdout.split(' trees')[0].removeprefix('ok: ')} trees)")
        print(f"validate: median {statistics.median(walls):.2f} s (min {min(walls):.2f}, max {max(walls):.2f}), "
              f"peak RSS {peak_mb:.0f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
