"""The labelling commands: ``prelabel``, a detector's labels over a folder of photographs for CVAT
and Label Studio to correct (docs/design.md §12)."""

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


def add_label_commands(subparsers) -> None:
    """Register ``prelabel`` on the CLI's subparsers."""
    from harvest_bt.detection.checkpoints import DEFAULT_DETECTOR
    from harvest_bt.learning.detection.fitting import FIT_MODES
    from harvest_bt.learning.detection.prelabel import LS_LOCAL_FILES, MASK_FORMATS

    p = subparsers.add_parser("prelabel", help="a detector's labels over a folder of photographs, for CVAT and "
                                               "Label Studio to correct (coco.json, label_studio.json)")
    p.add_argument("images", metavar="IMAGES", help="folder of photographs (sub-folders too)")
    p.add_argument("out", metavar="OUT",
                   help="folder for coco.json, label_studio.json, label_studio_config.xml and detections.jsonl; "
                        "a stopped run goes on when run again")
    p.add_argument("--detector", default=DEFAULT_DETECTOR, metavar="CHECKPOINT",
                   help="shipped:NAME, a detector checkpoint or a train-detector run folder "
                        f"(default {DEFAULT_DETECTOR})")
    p.add_argument("--c-min", type=float, default=0.5,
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
