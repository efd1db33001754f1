"""``convert-labels``: the labels a user has (COCO from CVAT, Label Studio or Roboflow; YOLO; Pascal
VOC) written as this project's COCO file, which every detector command reads (docs/design.md §12;
``learning/detection/labels``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import UsageError


def cmd_convert_labels(args: argparse.Namespace) -> int:
    from harvest_bt.learning.detection.coco import CocoError
    from harvest_bt.learning.detection.labels import load_labels
    from harvest_bt.learning.detection.labels.write import write_labels
    from harvest_bt.outputs import OutputError

    out = Path(args.out)
    classes = [c.strip() for c in args.classes.split(",") if c.strip()] if args.classes is not None else None
    try:
        data = load_labels(args.source, args.images, format=args.format, split=args.subset, classes=classes)
    except CocoError as err:
        raise UsageError(str(err)) from err
    except OSError as err:  # a folder that cannot be listed
        raise UsageError(f"convert-labels: cannot read {args.source}: {err.strerror or err}") from err
    if out.exists() and out.resolve() == data.path.resolve():
        raise UsageError(f"convert-labels: {out} is the file being read; write to another")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        write_labels(data, out)
    except OutputError as err:
        raise UsageError(str(err)) from err
    except OSError as err:  # the output's folder cannot be made
        raise UsageError(f"convert-labels: cannot write {out}: {err.strerror or err}") from err
    read = data.info["labels"]
    extras = [f"{data.box_only} with a box only"] if data.box_only else []
    extras += [f"{data.missing_keypoints} with a mask and no harvest point"] if data.missing_keypoints else []
    print(f"wrote {out}: {len(data.images)} images, {data.n_annotations} fruits"
          + (f" ({', '.join(extras)})" if extras else "")
          + f" from {read['format']} {args.source}" + (f" ({read['split']})" if read["split"] else "")
          + f", classes {', '.join(read['classes'])}")
    return 0


def add_convert_command(sub: argparse._SubParsersAction) -> None:
    """Register ``convert-labels`` on the CLI's subparsers (importing nothing: ``load_labels`` checks
    ``--format``, so the CLI starts as fast without it)."""
    p = sub.add_parser("convert-labels", help="write COCO, YOLO or Pascal VOC labels as this project's COCO file")
    p.add_argument("source", help="a COCO .json (or a Roboflow/Label Studio export folder), a YOLO data.yaml or "
                                  "export folder (CVAT YOLO 1.1, Label Studio), or a folder of Pascal VOC .xml")
    p.add_argument("out", help="the COCO file to write (image names relative to its folder)")
    p.add_argument("--format", default="auto", metavar="auto|coco|yolo|voc",
                   help="the source's format (default: auto, told from the path)")
    p.add_argument("--images", help="the folder the labels' image names are relative to (default: the format's own)")
    p.add_argument("--subset", metavar="NAME",
                   help="which split of the source: train/val/test of a data.yaml, a CVAT subset, a Roboflow "
                        "folder, a VOC ImageSets/Main list (needed when it has several)")
    p.add_argument("--classes", metavar="A,B", help="the class names that count as fruit (default: all)")
    p.set_defaults(func=cmd_convert_labels)
