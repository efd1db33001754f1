"""The detector's commands: ``render-frames``, ``train-detector``, ``export-detector`` and
``eval-detector`` (docs/design.md §12)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from .common import EXIT_FAULT, UsageError, add_device_options, add_gpus_option, relaunch_data_parallel


def cmd_render_frames(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from harvest_bt.learning.detection.frames import FrameOptions, render_frames

    options = FrameOptions()
    if args.frames_per_canopy is not None:
        if args.frames_per_canopy < 1:
            raise UsageError(f"--frames-per-canopy must be ≥ 1, got {args.frames_per_canopy}")
        options = replace(options, frames_per_canopy=args.frames_per_canopy)
    if args.seed < 0:
        raise UsageError(f"--seed must be ≥ 0, got {args.seed}")
    try:
        summary = render_frames(Path(args.out), args.frames, seed=args.seed, options=options, profile=args.profile,
                                overwrite=args.overwrite, randomise=not args.no_randomise, backgrounds=args.backgrounds)
    except KeyboardInterrupt:
        print(f"interrupted: the finished canopies are kept in {args.out}; run the same command to go on")
        return 130
    except (FileNotFoundError, ValueError) as err:
        raise UsageError(str(err)) from err
    if summary.get("resumed") and "annotations" not in summary:
        print(f"{args.out} is complete already ({args.frames} frames)")
    else:
        size = summary["fruit_size_px"]
        print(f"wrote {summary['frames']} frames, {summary['annotations']} fruits, to {args.out}/coco.json "
              f"({summary['wall_s']:.0f} s); fruit √area median {size.get('median', 0)} px "
              f"(5–95 %: {size.get('p5', 0)}–{size.get('p95', 0)})")
    return 0


def cmd_train_detector(args: argparse.Namespace) -> int:
    from harvest_bt.detection.checkpoints import DetectorCheckpointError
    from harvest_bt.learning.detection.coco import CocoError
    from harvest_bt.learning.detection.train import train_detector

    launched = relaunch_data_parallel(args)  # --gpus N: accelerate launches this command N times
    if launched is not None:
        return launched
    try:
        options = train_options(args)
        real_split = split_option(args.real_split, "--real-split") if args.real_split else None
        val_split = split_option(args.val_split, "--val-split") if args.val_split else None
        result = train_detector(args.coco, args.images, args.out, config=_network_config(args), options=options,
                                val=args.val, val_images=args.val_images, resume=args.resume, init_from=args.init_from,
                                allow_missing_keypoints=args.allow_missing_keypoints, device=args.device,
                                amp=args.amp, real=args.real, real_images=args.real_images, real_split=real_split,
                                val_split=val_split)
    except (CocoError, DetectorCheckpointError, FloatingPointError, ValueError) as err:
        raise UsageError(str(err)) from err
    if os.environ.get("RANK", "0") != "0":  # a data-parallel run's one line comes from its main process
        return 130 if result["interrupted"] else 0
    state = "interrupted at" if result["interrupted"] else "finished at"
    val = result["val"]
    figures = ""
    if val:  # a validation set with box-only labels has no mask AP
        ap = (f"mask AP {val['mask_ap']:.3f}, AP50 {val['mask_ap50']:.3f}" if val["mask_ap"] is not None
              else f"box AP50 {val['box_ap50']:.3f}" if val["box_ap50"] is not None else "no AP")
        figures = (f"; validation: {ap}, harvest point "
                   f"{val['hp_error_px_median'] if val['hp_error_px_median'] is not None else float('nan'):.1f} px")
    where = result["device"] + ("" if result["amp"] == "off" else ", " + result["amp"]) + (
        f", {result['processes']} processes" if result["processes"] > 1 else "")
    print(f"train-detector on {where} {state} "
          f"step {result['step']}/{result['steps']} ({result['wall_s']:.0f} s){figures}; "
          f"checkpoints in {args.out}/ (best/, model/, state.pt)")
    return 130 if result["interrupted"] else 0


def train_options(args: argparse.Namespace):
    """The :class:`~harvest_bt.learning.detection.train.TrainOptions` the training options name
    (:func:`add_training_options`), the defaults where they are left out."""
    from harvest_bt.learning.detection.train import TrainOptions

    defaults = TrainOptions()

    def given(name: str):
        value = getattr(args, name)
        return getattr(defaults, name) if value is None else value

    return TrainOptions(steps=args.steps, batch_size=args.batch_size, lr=given("lr"), warmup=given("warmup"),
                        save_every=args.save_every, eval_every=args.eval_every, eval_images=given("eval_images"),
                        seed=args.seed, real_ratio=given("real_ratio"), real_scale_jitter=given("real_scale_jitter"))


def _network_config(args: argparse.Namespace):
    """The network to train: ``--backbone``'s recipe, or with ``--init-from`` a detector checkpoint and
    no ``--backbone`` that checkpoint's own network (fine-tuning keeps the network it starts from),
    at ``--input-size`` when given; None on a ``--resume`` that names none (the run's own is used)."""
    from dataclasses import replace

    from harvest_bt.detection.checkpoints import DetectorCheckpointError, read_meta, resolve_detector
    from harvest_bt.detection.model import DEFAULT_BACKBONE, DetectorConfig, config_for

    config = None
    if args.backbone is None and args.init_from is not None:
        try:
            config = DetectorConfig.from_dict(read_meta(resolve_detector(args.init_from))["config"])
        except DetectorCheckpointError:
            config = None  # a weights file, not a checkpoint: the recipe below (train_detector checks the file)
    if config is None:
        if args.resume and args.backbone is None and args.input_size is None:
            return None
        config = config_for(args.backbone or DEFAULT_BACKBONE)
    if args.input_size is not None:
        width, height = _input_size(args.input_size)
        config = replace(config, min_size=height, max_size=width)
    return config


def _input_size(text: str, option: str = "--input-size") -> tuple[int, int]:
    """``WxH`` → (W, H): a landscape resolution (the network's input, the camera frame); a UsageError otherwise."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"{option}: expected WIDTHxHEIGHT (e.g. 640x480), got {text!r}") from None
    if not 32 <= height <= width <= 4096:
        raise UsageError(f"{option}: expected 32 ≤ height ≤ width ≤ 4096 (landscape, e.g. 640x480), got {text!r}")
    return width, height


def cmd_export_detector(args: argparse.Namespace) -> int:
    from harvest_bt.detection.checkpoints import DetectorCheckpointError, load_detector, resolve_detector, save_detector

    try:
        source = resolve_detector(args.checkpoint)
        model, config, meta = load_detector(source)
        out = Path(args.out)
        if out.resolve() == source.resolve():
            raise UsageError("export-detector: --out must be another folder than the checkpoint")
        save_detector(model, config, out, training={**meta.get("training", {}), "exported_from": str(source)},
                      dtype=args.dtype)
    except (DetectorCheckpointError, OSError) as err:
        raise UsageError(str(err)) from err
    size = (out / "model.safetensors").stat().st_size / 1e6
    print(f"wrote {out} ({args.dtype} weights, {size:.1f} MB)")
    return 0


def cmd_eval_detector(args: argparse.Namespace) -> int:
    from harvest_bt.detection.checkpoints import DetectorCheckpointError, load_detector, resolve_detector
    from harvest_bt.detection.inference import for_inference
    from harvest_bt.learning.detection.coco import CocoError
    from harvest_bt.learning.detection.labelled import CountingRules
    from harvest_bt.learning.detection.metrics import evaluate_detector
    from harvest_bt.learning.detection.report import OverlayWriter, figure_picks, write_report
    from harvest_bt.learning.detection.splits import load_split, select

    try:
        model, config, _ = load_detector(args.checkpoint)
        model = for_inference(model)  # the network as the driver runs it
        data = _labels(args)
        if args.split:
            path, name = split_option(args.split)
            data = select(data, load_split(path), name)
        frame = _input_size(args.frame, "--frame") if args.frame else (config.max_size, config.min_size)
        fit = _fit(args.fit, frame, args.tile_overlap)
        try:
            rules = CountingRules(min_size=args.min_size, ignore_truncated=args.ignore_truncated)
        except ValueError as err:
            raise UsageError(str(err)) from None
        out = Path(args.out)
        n = min(len(data.images), args.max_images or len(data.images))
        overlays = OverlayWriter(out, args.c_min, limit=args.overlays) if args.overlays != 0 else None
        evaluation, predictions = evaluate_detector(model, data, c_min=args.c_min, max_images=args.max_images,
                                                    progress=True, keep_predictions=figure_picks(n, args.figure_frames),
                                                    fit=fit, rules=rules, on_frame=overlays)
    except (CocoError, DetectorCheckpointError) as err:
        raise UsageError(str(err)) from err
    summary = {"checkpoint": str(resolve_detector(args.checkpoint)), "coco": str(args.coco), "split": args.split,
               **evaluation.summary()}
    title = f"Detector {args.checkpoint} on {args.coco}" + (f" ({args.split})" if args.split else "")
    paths = write_report(out, summary, title, predictions, args.figure_frames, args.c_min, evaluation.results)
    print(Path(paths[1]).read_text().split("\n\n", 1)[1].rstrip())
    written = [str(p) for p in paths] + ([f"{overlays.dir}/ ({overlays.written} frames)"] if overlays else [])
    print(f"wrote {', '.join(written)}")
    return 0 if summary["fruits"] else EXIT_FAULT


def _labels(args: argparse.Namespace):
    """The labelled frames ``--coco`` names (with ``--images``), in any format ``convert-labels``
    reads (COCO and its tools' exports, YOLO, Pascal VOC)."""
    from harvest_bt.learning.detection.labels import load_labels

    return load_labels(args.coco, args.images, allow_missing_keypoints=True)


def split_option(text: str, option: str = "--split") -> tuple[Path, str]:
    """``OPTION FILE:NAME`` → (file, split name); a UsageError when it is not that form."""
    from harvest_bt.learning.detection.splits import parse_split_option

    try:
        return parse_split_option(text)
    except ValueError:
        raise UsageError(f"{option}: expected FILE:NAME (e.g. splits.json:val), got {text!r}") from None


def _fit(mode: str, frame: tuple[int, int], overlap: float):
    """``--fit``/``--frame``/``--tile-overlap`` as a :class:`~harvest_bt.learning.detection.fitting.Fit`."""
    from harvest_bt.learning.detection.fitting import Fit

    try:
        return Fit(mode, frame, overlap)
    except ValueError as err:
        raise UsageError(str(err)) from None


def add_training_options(p: argparse.ArgumentParser) -> None:
    """The options ``train-detector`` and ``self-train`` share: validation, schedule, real-frame mixing."""
    p.add_argument("--val", metavar="LABELS", help="validation frames (rendered COCO of other canopies, or real labels "
                                                   "with --val-split); picks best/")
    p.add_argument("--val-images", help="folder of the validation images (default: the file's folder)")
    p.add_argument("--val-split", metavar="FILE:NAME", help="only the --val frames of split NAME (e.g. splits.json:val)")
    p.add_argument("--steps", type=int, default=8000)
    p.add_argument("--batch-size", type=int, default=4)
    p.add_argument("--lr", type=float, default=None, help="peak learning rate (default 5e-4)")
    p.add_argument("--warmup", type=int, default=None, help="steps of linear warm-up to the peak rate (default 300)")
    p.add_argument("--save-every", type=int, default=200, help="steps between saves")
    p.add_argument("--eval-every", type=int, default=1000, help="steps between validations")
    p.add_argument("--eval-images", type=int, default=None,
                   help="validation frames each validation runs on: the first N of --val (default 100)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--real-ratio", type=float, default=None, metavar="R",
                   help="share of each batch drawn from the real frames (0 to 1; e.g. 0.25: one frame in four), "
                        "the rest rendered")
    p.add_argument("--real-scale-jitter", type=float, default=None, metavar="J",
                   help="real frames are zoomed by a factor drawn from [1-J, 1+J] after the letterbox (default 0.2; "
                        "0: none; at most 0.5)")
    add_device_options(p, training=True)


def add_detector_commands(sub) -> None:
    """Register the four commands on the CLI's subparsers."""
    from harvest_bt.detection.model import BACKBONES
    from harvest_bt.method.params import PERCEPTION

    p = sub.add_parser("render-frames", help="render annotated wrist-camera frames of the sim canopy (COCO)")
    p.add_argument("--frames", type=int, required=True, help="how many frames")
    p.add_argument("--out", required=True, help="dataset folder (coco.json, images/, depth/); resumed when re-run")
    p.add_argument("--seed", type=int, default=0, help="picks the canopies: give train, validation and test other seeds")
    p.add_argument("--frames-per-canopy", type=int, default=None, help="views per canopy (default 6)")
    p.add_argument("--profile", default="sim", help="the sim driver profile the canopies are built with")
    p.add_argument("--overwrite", action="store_true", help="start --out again when it holds other settings")
    p.add_argument("--no-randomise", action="store_true",
                   help="no domain randomisation (textures, light, scenery, hard negatives, photometric): the sim's looks")
    p.add_argument("--backgrounds", metavar="DIR",
                   help="photos (without fruit: they are not labelled) pasted behind the canopy's far background")
    p.set_defaults(func=cmd_render_frames)

    p = sub.add_parser("train-detector", help="train the Mask R-CNN + harvest-point detector on COCO frames")
    p.add_argument("--coco", required=True, help="training COCO file (render-frames, CVAT, Label Studio)")
    p.add_argument("--images", help="folder the file's image names are relative to (default: the file's folder)")
    p.add_argument("--backbone", choices=sorted(BACKBONES), default=None,
                   help="mobilenet_v3_large_fpn (CPU-sized, shipped; the default, or the --init-from checkpoint's), "
                        "resnet18_fpn, resnet50_fpn (the paper's)")
    p.add_argument("--input-size", metavar="WxH",
                   help="the resolution the network sees, e.g. 640x480 (default: the --init-from checkpoint's, "
                        "else the backbone's recipe: 320x240 for the CPU-sized ones, 640x480 for resnet50_fpn)")
    p.add_argument("--out", required=True, help="run folder (state.pt, model/, best/, log.jsonl)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out exactly where it stopped")
    p.add_argument("--init-from", metavar="CKPT",
                   help="start from these weights: shipped:NAME, a detector checkpoint, or a weights file on disk "
                        "(e.g. torchvision's COCO Mask R-CNN .pth); nothing is downloaded")
    p.add_argument("--allow-missing-keypoints", action="store_true",
                   help="keep fruits without a harvest_point keypoint for the mask and box losses only")
    p.add_argument("--real", metavar="LABELS",
                   help="labelled real photographs (COCO, YOLO or Pascal VOC; boxes only or masks) to mix into every "
                        "batch (--real-ratio)")
    p.add_argument("--real-images", metavar="DIR", help="folder of the --real images (default: the file's folder)")
    p.add_argument("--real-split", metavar="FILE:NAME",
                   help="only the --real frames of split NAME in a split file (e.g. splits.json:train)")
    add_training_options(p)
    add_gpus_option(p)
    p.set_defaults(func=cmd_train_detector)

    p = sub.add_parser("export-detector", help="write a compact (fp16) copy of a detector checkpoint, for shipping")
    p.add_argument("checkpoint", help="a detector checkpoint folder, a train-detector run folder or shipped:NAME")
    p.add_argument("--out", required=True)
    p.add_argument("--dtype", choices=("float16", "float32"), default="float16")
    p.set_defaults(func=cmd_export_detector)

    p = sub.add_parser("eval-detector", help="box and mask AP, recall and precision by size, harvest-point error, overlays")
    p.add_argument("checkpoint", help="a detector checkpoint folder, a train-detector run folder or shipped:NAME")
    p.add_argument("--coco", required=True, metavar="LABELS",
                   help="labelled frames: COCO (masks, or boxes only), a YOLO data.yaml or folder, Pascal VOC XML")
    p.add_argument("--images", help="folder of the images (default: the file's folder)")
    p.add_argument("--split", metavar="FILE:NAME", help="only the frames of split NAME in a split file (e.g. val)")
    p.add_argument("--out", required=True, help="folder for detector_eval.json/.md, predictions.json/.png, overlays/")
    p.add_argument("--fit", choices=("letterbox", "tiles", "none"), default="letterbox",
                   help="how a photo is put into the camera frame (default letterbox)")
    p.add_argument("--frame", metavar="WxH", help="the camera frame (default: the network's input size)")
    p.add_argument("--tile-overlap", type=float, default=0.2, help="least overlap of --fit tiles, share of a side")
    p.add_argument("--min-size", type=float, default=0.0, metavar="PX",
                   help="fruits whose box's shorter side is under PX in the camera frame are ignored")
    p.add_argument("--ignore-truncated", action="store_true", help="ignore fruits labelled truncated")
    p.add_argument("--c-min", type=float, default=PERCEPTION.c_min, help="confidence floor for recall and precision (the tree's c_min)")
    p.add_argument("--max-images", type=int, default=None)
    p.add_argument("--figure-frames", type=int, default=8, help="frames in predictions.png")
    p.add_argument("--overlays", type=int, default=None, metavar="N", help="overlay images to write (default: every frame; 0: none)")
    p.set_defaults(func=cmd_eval_detector)

