"""The labelling commands: ``prelabel``, a detector's labels over a folder of photographs for CVAT
and Label Studio to correct, and ``split-labels``, a labelled set split by parent photo
(docs/design.md §12)."""

from __future__ import annotations

import argparse
from dataclasses import asdict

from .common import UsageError


def cmd_prelabel(args: argparse.Namespace) -> int:
    """Load the detector, fit the photographs to its frame and run
    :func:`~harvest_bt.learning.detection.prelabel.prelabel`; every bad input (folders, checkpoint,
    an earlier run of another detector) is one line."""
    from harvest_bt.detection.checkpoints import WEIGHTS_FILE, DetectorCheckpointError, load_detector, resolve_detector
    from harvest_bt.detection.inference import for_inference
    from harvest_bt.learning.detection.fitting import Fit, detect
    from harvest_bt.learning.detection.prelabel import (COCO_FILE, LS_CONFIG_FILE, LS_FILE, PrelabelError, prelabel,
                                                        weights_digest)

    if not 0.0 <= args.c_min <= 1.0:  # before the detector loads
        raise UsageError(f"--c-min must be in [0, 1], got {args.c_min}")
    try:
        folder = resolve_detector(args.detector)
        model, config, _ = load_detector(folder)
        model = for_inference(model)  # the network as the driver runs it
        # the frame the network was trained on: min_size is its height, max_size its width
        fit = Fit(args.fit, frame=(config.max_size, config.min_size))
        source = {"checkpoint": args.detector, "sha256": weights_digest(folder / WEIGHTS_FILE), "fit": asdict(fit)}
        summary = prelabel(args.images, args.out, lambda rgb: detect(model, rgb, fit), source, c_min=args.c_min,
                           masks=args.masks, url_prefix=args.url_prefix, overwrite=args.overwrite)
    except (DetectorCheckpointError, PrelabelError) as err:
        raise UsageError(str(err)) from err
    counts = (f"{summary.images} image{'s' if summary.images != 1 else ''}: {summary.run} run now, "
              f"{summary.resumed} from an earlier run"
              + (f", {len(summary.skipped)} unreadable (skipped; tried again next time)" if summary.skipped else ""))
    if summary.interrupted:
        print(f"interrupted ({counts}); the detections so far are kept in {args.out}: run the same command to go on")
        return 130
    print(f"prelabel {counts}; {summary.annotations} fruits at confidence ≥ {args.c_min:g}; wrote "
          f"{args.out}/{COCO_FILE} (CVAT), {args.out}/{LS_FILE} and {args.out}/{LS_CONFIG_FILE} (Label Studio)")
    return 0


def cmd_split_labels(args: argparse.Namespace) -> int:
    """Draw a split by group (parent photo) of a labelled set and write the split file."""
    from harvest_bt.learning.detection.coco import CocoError, load_coco
    from harvest_bt.learning.detection.splits import make_split, write_split

    shares = _shares(args.shares)
    try:
        data = load_coco(args.coco, args.images, allow_missing_keypoints=True)
        content = make_split(data, args.pattern, shares, seed=args.seed)
    except CocoError as err:
        raise UsageError(str(err)) from err
    write_split(args.out, content)
    for name in shares:
        print(f"{name}: {content['groups'][name]} groups, {content['frames'][name]} frames, "
              f"{content['fruits'][name]} fruits")
    print(f"wrote {args.out}")
    return 0


def _shares(text: str) -> dict[str, float]:
    """``--shares test=0.2,val=0.2,train=0.6`` → {name: share}, in the order given (the last split
    takes what is left)."""
    shares: dict[str, float] = {}
    for part in text.split(","):
        name, sep, value = part.partition("=")
        try:
            share = float(value)
        except ValueError:
            share = -1.0
        if not sep or not name.strip() or not share > 0 or name.strip() in shares:
            raise UsageError(f"--shares: expected NAME=SHARE,... with distinct names and shares > 0 "
                             f"(e.g. test=0.2,val=0.2,train=0.6), got {text!r}")
        shares[name.strip()] = share
    return shares


def add_label_commands(subparsers) -> None:
    """Register ``prelabel`` and ``split-labels`` on the CLI's subparsers."""
    from harvest_bt.detection.checkpoints import DEFAULT_DETECTOR
    from harvest_bt.learning.detection.fitting import FIT_MODES
    from harvest_bt.learning.detection.prelabel import LS_LOCAL_FILES, MASK_FORMATS
    from harvest_bt.method.params import PERCEPTION

    p = subparsers.add_parser("prelabel", help="a detector's labels over a folder of photographs, for CVAT and "
                                               "Label Studio to correct (coco.json, label_studio.json)")
    p.add_argument("images", metavar="IMAGES", help="folder of photographs (sub-folders too)")
    p.add_argument("out", metavar="OUT",
                   help="folder for coco.json, label_studio.json, label_studio_config.xml and detections.jsonl; "
                        "a stopped run goes on when run again")
    p.add_argument("--detector", default=DEFAULT_DETECTOR, metavar="CHECKPOINT",
                   help="shipped:NAME, a detector checkpoint or a train-detector run folder "
                        f"(default {DEFAULT_DETECTOR})")
    p.add_argument("--c-min", type=float, default=PERCEPTION.c_min,
                   help="confidence floor of the labels written (all detections are kept in detections.jsonl: "
                        "a rerun with another floor runs no detector)")
    p.add_argument("--masks", choices=MASK_FORMATS, default="polygon",
                   help="coco.json's masks: polygons (editable in CVAT) or RLE (exact); Label Studio gets polygons")
    p.add_argument("--fit", choices=FIT_MODES, default="letterbox",
                   help="how a photograph meets the network's frame: letterbox (whole, scaled), tiles (at its own "
                        "scale, overlapping frame-sized tiles) or none (the network's own resize)")
    p.add_argument("--overwrite", action="store_true",
                   help="start again when OUT holds the detections of another detector or fit")
    p.add_argument("--url-prefix", default=LS_LOCAL_FILES, metavar="PREFIX",
                   help="what Label Studio's image URLs start with, before the path under IMAGES (default "
                        f"{LS_LOCAL_FILES}: IMAGES is LABEL_STUDIO_LOCAL_FILES_DOCUMENT_ROOT; e.g. "
                        f"{LS_LOCAL_FILES}photos/ for a root above it, or http://HOST/photos/)")
    p.set_defaults(func=cmd_prelabel)

    p = subparsers.add_parser("split-labels", help="split a labelled set by parent photo (no fruit in two splits)")
    p.add_argument("coco", metavar="COCO", help="the labelled set (COCO)")
    p.add_argument("--images", help="folder of the images (default: the file's folder)")
    p.add_argument("--pattern", required=True, metavar="REGEX",
                   help=r"reads a frame's group (its parent photo) off its file name: group 1 of the match, "
                        r"e.g. '^(DSC_\d+)_'")
    p.add_argument("--shares", default="test=0.2,val=0.2,train=0.6", help="each split's share of the frames")
    p.add_argument("--seed", type=int, default=0, help="shuffles the groups")
    p.add_argument("--out", required=True, help="the split file (JSON) for --split FILE:NAME")
    p.set_defaults(func=cmd_split_labels)
