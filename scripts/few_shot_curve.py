"""The few-shot curve: a detector fine-tuned on 10, 25, 50 and 100 labelled real frames, each scored
on one split of the real set beside the detector it started from (docs/design.md §12).

For each size N the first N frames of the train split (the train parents' crops, shuffled by
``--seed``; the sets are nested, 10 ⊂ 25 ⊂ 50 ⊂ 100) are written as a split file
(``OUT/frames-N.split.json``, one group per frame) and ``train-detector`` fine-tunes ``--detector``
on them, box-only, mixed with the rendered frames at ``--real-ratio``, ``best/`` chosen on the val
split. Then ``eval-detector`` scores ``best/`` on ``--eval-split`` (val while choosing steps and
ratios; test once, for the report) with the issue's counting rule (``--min-size 16``: shorter side
≥ 16 px in the camera frame). ``OUT/curve.md`` and ``curve.json`` hold the table. Every step is
skipped when its output is there, and a stopped training resumes, so the same command goes on.

Example (the apple set, the committed split)::

    .venv/bin/python scripts/few_shot_curve.py --labels ../shared/real-frames/apple_bbch81/coco.json \\
        --images ../shared/real-frames/apple_bbch81/images --split benchmarks/real_photos/apple_bbch81.split.json \\
        --renders data/frames/train/coco.json --out runs/few-shot --eval-split val
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

SIZES = (10, 25, 50, 100)


def cli(*argv: str) -> None:
    """One ``harvest-bt`` command in this interpreter; stops the script when it fails."""
    print("$ harvest-bt " + " ".join(argv), flush=True)
    done = subprocess.run([sys.executable, "-c", "import sys; from harvest_bt.cli import main; sys.exit(main())", *argv])
    if done.returncode != 0:
        sys.exit(f"few-shot curve: harvest-bt {argv[0]} failed (exit {done.returncode})")


def subset_split(labels: Path, images: Path | None, split: Path, n: int, seed: int, out: Path) -> Path:
    """A split file whose split ``fewshot`` is the first ``n`` train frames (shuffled by ``seed``)
    and ``rest`` every other frame of the set."""
    from harvest_bt.learning.detection.labels import load_labels
    from harvest_bt.learning.detection.splits import load_split, select

    data = load_labels(labels, images, allow_missing_keypoints=True)
    train = sorted(im.path.name for im in select(data, load_split(split), "train").images)
    if n > len(train):
        sys.exit(f"few-shot curve: {n} frames asked for, the train split has {len(train)}")
    order = [train[i] for i in np.random.default_rng(seed).permutation(len(train))]
    chosen = set(order[:n])
    rest = sorted(im.path.name for im in data.images if im.path.name not in chosen)
    path = out / f"frames-{n}.split.json"
    path.write_text(json.dumps({"group_pattern": r"^(.+)$", "seed": seed, "made_from": str(split),
                                "splits": {"fewshot": sorted(chosen), "rest": rest}}, indent=1) + "\n")
    return path


def figures(eval_dir: Path) -> dict:
    s = json.loads((eval_dir / "detector_eval.json").read_text())
    return {k: s[k] for k in ("images", "fruits", "box_ap", "box_ap50", "recall_at_c_min", "precision_at_c_min")}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--labels", required=True, help="the real set's labels (COCO, YOLO, VOC)")
    p.add_argument("--images", help="its images folder")
    p.add_argument("--split", required=True, help="the split file (train/val/test by parent photo)")
    p.add_argument("--renders", required=True, help="rendered training frames (COCO) mixed in")
    p.add_argument("--render-images", help="their folder (default: the file's)")
    p.add_argument("--detector", default="shipped:hp-detector", help="the detector fine-tuned")
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--sizes", default=",".join(map(str, SIZES)), help="train-frame counts, comma-separated")
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--lr", type=float, default=2.5e-4)
    p.add_argument("--warmup", type=int, default=50)
    p.add_argument("--real-ratio", type=float, default=0.5)
    p.add_argument("--batch-size", type=int, default=4)
    p.add_argument("--eval-every", type=int, default=100)
    p.add_argument("--eval-split", default="val", choices=("val", "test"))
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()

    args.out.mkdir(parents=True, exist_ok=True)
    images = ["--images", args.images] if args.images else []
    evaluate = ["--coco", args.labels, *images, "--split", f"{args.split}:{args.eval_split}", "--min-size", "16"]
    rows = []
    zero = args.out / f"zero-shot-eval-{args.eval_split}"
    if not (zero / "detector_eval.json").exists():
        cli("eval-detector", args.detector, *evaluate, "--out", str(zero))
    rows.append({"frames": 0, **figures(zero)})
    for n in [int(v) for v in args.sizes.split(",")]:
        run = args.out / f"frames-{n}"
        if not _finished(run, args.steps):
            split = subset_split(Path(args.labels), Path(args.images) if args.images else None, Path(args.split), n,
                                 args.seed, args.out)
            cli("train-detector", "--coco", args.renders, *(["--images", args.render_images] if args.render_images else []),
                "--real", args.labels, *(["--real-images", args.images] if args.images else []),
                "--real-split", f"{split}:fewshot", "--real-ratio", str(args.real_ratio),
                "--val", args.labels, *(["--val-images", args.images] if args.images else []),
                "--val-split", f"{args.split}:val", "--init-from", args.detector, "--out", str(run),
                "--steps", str(args.steps), "--lr", str(args.lr), "--warmup", str(args.warmup),
                "--batch-size", str(args.batch_size), "--eval-every", str(args.eval_every), "--save-every", "50",
                "--seed", str(args.seed), *(["--resume"] if (run / "state.pt").exists() else []))
        scored = run / f"eval-{args.eval_split}"
        if not (scored / "detector_eval.json").exists():
            cli("eval-detector", str(run / "best"), *evaluate, "--out", str(scored))
        rows.append({"frames": n, **figures(scored)})
    lines = [f"# Few-shot curve: {args.detector} fine-tuned on N train frames, scored on {args.eval_split}", "",
             f"{args.steps} steps, lr {args.lr}, real ratio {args.real_ratio}, batch {args.batch_size}, seed {args.seed}; "
             "c_min 0.5, IoU 0.5, fruits ≥ 16 px (shorter side, camera frame)", "",
             "| real frames | box AP50 | box AP | recall@c_min | precision@c_min | fruits |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['frames']} | {r['box_ap50']:.3f} | {r['box_ap']:.3f} | {100 * r['recall_at_c_min']:.1f} % | "
                     + (f"{100 * r['precision_at_c_min']:.1f} %" if r["precision_at_c_min"] is not None else "–")
                     + f" | {r['fruits']} |")
    (args.out / "curve.md").write_text("\n".join(lines) + "\n")
    (args.out / "curve.json").write_text(json.dumps(rows, indent=2) + "\n")
    print("\n".join(lines))


def _finished(run: Path, steps: int) -> bool:
    """Whether the run in ``run`` reached ``steps`` (its last logged step)."""
    log = run / "log.jsonl"
    last = 0
    for line in log.read_text().splitlines() if log.exists() else []:
        record = json.loads(line)
        last = max(last, int(record.get("step", 0)))
    return last >= steps


if __name__ == "__main__":
    main()
