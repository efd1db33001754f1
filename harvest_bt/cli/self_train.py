"""``self-train``: a detector labels a grower's unlabelled photos, keeps its confident finds and trains
again on them beside the renders, for a few rounds (docs/design.md §12)."""

from __future__ import annotations

import argparse
import functools
from pathlib import Path

from .common import UsageError
from .detector import add_training_options, split_option, train_options


def cmd_self_train(args: argparse.Namespace) -> int:
    from harvest_bt.detection.checkpoints import DetectorCheckpointError, read_meta, resolve_detector
    from harvest_bt.detection.model import DetectorConfig
    from harvest_bt.learning.detection.coco import CocoError
    from harvest_bt.learning.detection.self_training import SelfTrainOptions, photos_to_label, self_train
    from harvest_bt.learning.detection.splits import load_split
    from harvest_bt.learning.detection.train import train_detector

    try:
        options = SelfTrainOptions(rounds=args.rounds, keep_score=args.keep_score, keep_empty=args.keep_empty)
        training = train_options(args)
        if training.real_ratio <= 0:
            raise UsageError("self-train: --real-ratio must be above 0 (the share of each batch from the photos)")
        val_split = split_option(args.val_split, "--val-split") if args.val_split else None
        photos_split = None
        if args.photos_split:
            file, name = split_option(args.photos_split, "--photos-split")
            photos_split = (load_split(file), name)
        photos = photos_to_label(args.photos, photos_split)
        config = DetectorConfig.from_dict(read_meta(resolve_detector(args.detector))["config"])
        train = functools.partial(train_detector, args.coco, args.images, config=config, options=training,
                                  val=args.val, val_images=args.val_images, val_split=val_split,
                                  device=args.device, amp=args.amp)

        def one_round(out: Path, init_from, real: Path, real_images: Path, resume: bool):
            return train(out_dir=out, init_from=init_from, real=real, real_images=real_images, resume=resume)

        rounds = self_train(args.detector, photos, Path(args.photos), args.out, options, one_round)
    except (CocoError, DetectorCheckpointError, FloatingPointError, ValueError) as err:
        raise UsageError(str(err)) from err
    for r in rounds:
        val = r["train"].get("val") or {}
        ap = val.get("mask_ap") if val.get("mask_ap") is not None else val.get("box_ap50")
        print(f"round {r['round']}: {r['fruits']} pseudo-labels on {r['frames']} photos; trained to step "
              f"{r['train']['step']}" + (f", validation AP {ap:.3f}" if ap is not None else ""))
    interrupted = bool(rounds and rounds[-1]["train"].get("interrupted"))
    print(("interrupted; run the same command to go on" if interrupted else "finished")
          + f"; the last round's detector: {Path(args.out) / f'round-{len(rounds)}' / 'run' / 'best'}")
    return 130 if interrupted else 0


def add_self_train_command(sub) -> None:
    """Register ``self-train`` on the CLI's subparsers."""
    from harvest_bt.detection.checkpoints import DEFAULT_DETECTOR

    p = sub.add_parser("self-train", help="train on unlabelled photos: a detector's confident finds become labels, "
                                          "round after round")
    p.add_argument("--detector", default=DEFAULT_DETECTOR, metavar="CKPT",
                   help=f"the first round's teacher and starting weights (default {DEFAULT_DETECTOR})")
    p.add_argument("--photos", required=True, metavar="DIR", help="folder of unlabelled photos (sub-folders too)")
    p.add_argument("--photos-split", metavar="FILE:NAME",
                   help="only the photos of split NAME in a split file (e.g. the train parents)")
    p.add_argument("--coco", required=True, help="the rendered training frames (COCO) the photos are mixed with")
    p.add_argument("--images", help="folder of the rendered frames (default: the file's folder)")
    p.add_argument("--out", required=True, help="folder of the rounds (round-K/pseudo.json, round-K/run/)")
    p.add_argument("--rounds", type=int, default=2, help="label-and-train rounds (default 2)")
    p.add_argument("--keep-score", type=float, default=0.7,
                   help="a detection scoring at least this becomes a label (choose it on validation photos)")
    p.add_argument("--keep-empty", action="store_true",
                   help="keep photos with no detection above --keep-score as frames without fruit")
    add_training_options(p)
    p.set_defaults(func=cmd_self_train)
