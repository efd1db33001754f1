"""Self-training on a grower's unlabelled photographs (``harvest-bt self-train``; docs/design.md §12).

A detector trained on renders finds some real fruit with confidence and misses others. Self-training
turns the confident finds into labels and trains again on them beside the renders, so that the
network sees real light, real leaves and real fruit with no one drawing a box; each round's detector
labels the photos for the next. Round k (``OUT/round-k/``):

1. ``pseudo.json``: the round's teacher (the starting detector, then round k−1's ``best/``) run over
   every photo, fitted into its frame as ``eval-detector`` fits them (:mod:`.fitting`); its
   detections scoring ≥ ``keep_score`` are written as **box-only** labels (COCO, no mask, no
   keypoint), so they train the RPN, the box and the class heads and never the mask or keypoint
   heads: those keep learning from the renders' exact masks and points alone, rather than from the
   teacher's own errors. A photo with no detection above the floor is kept as a frame with no fruit
   only when ``keep_empty`` (a confident-looking empty frame teaches background; a wrong one
   teaches the detector to miss).
2. ``run/``: ``train-detector`` from the teacher's weights on the renders with the pseudo-labelled
   photos mixed in at ``real_ratio`` (:class:`~.train.TrainOptions`), validated on the validation
   set given (real photos with labels: the split's val parents), ``best/`` chosen on it.

Every round's files are written whole; a stopped run goes on where it stopped (a round whose
``pseudo.json`` exists is not labelled again; its training resumes from ``state.pt``). The floor
and the number of rounds are choices to make on validation frames, never on test frames.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from harvest_bt.outputs import write_atomic

from .coco import CATEGORIES
from .fitting import Fit, detect, detection_box
from .labels.images import list_images
from .prelabel import read_image
from .splits import Split

PSEUDO_FILE = "pseudo.json"
RUN_DIR = "run"


@dataclass(frozen=True)
class SelfTrainOptions:
    """How many rounds, and which detections become labels (module doc)."""

    rounds: int = 2
    keep_score: float = 0.7
    keep_empty: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.rounds, int) and self.rounds >= 1):
            raise ValueError(f"self-train: rounds must be a whole number ≥ 1, got {self.rounds!r}")
        if not 0.0 < self.keep_score <= 1.0:
            raise ValueError(f"self-train: keep_score must be in (0, 1], got {self.keep_score!r}")


def photos_to_label(folder: str | Path, split: tuple[Split, str] | None = None) -> list[Path]:
    """The photos under ``folder`` (sub-folders too), only those of one split of a split file when
    ``split`` is given (the train parents: labelling the val or test photos would leak them)."""
    from .coco import CocoError

    folder = Path(folder)
    if not folder.is_dir():
        raise CocoError(f"self-train: photos folder {folder} is not a folder")
    photos = list_images(folder)
    if split is not None:
        file, name = split
        if name not in file.splits:
            raise CocoError(f"{file.path}: no split {name!r} (it has {', '.join(sorted(file.splits))})")
        photos = [p for p in photos if file.split_of(p.name) == name]
    if not photos:
        raise CocoError(f"self-train: no photos to label under {folder}" + (f" in split {split[1]!r}" if split else ""))
    return photos


def pseudo_label(model: Any, photos: list[Path], root: Path, fit: Fit, options: SelfTrainOptions,
                 path: Path, teacher: str, progress: bool = True) -> dict[str, Any]:
    """Label ``photos`` with ``model``'s detections scoring ≥ ``options.keep_score`` as box-only COCO
    at ``path`` (file names relative to ``root``); returns the counts written into its ``info``."""
    from tqdm import tqdm

    images, annotations = [], []
    kept_frames = unreadable = 0
    for image_id, photo in enumerate(tqdm(photos, desc="pseudo-labels", unit="photo", disable=not progress,
                                          dynamic_ncols=True), start=1):
        rgb = read_image(photo)
        if isinstance(rgb, str):
            unreadable += 1
            print(f"self-train: skipped {photo}: {rgb}", file=sys.stderr)
            continue
        found = [d for d in detect(model, rgb, fit) if d.confidence >= options.keep_score]
        if not found and not options.keep_empty:
            continue
        kept_frames += 1
        images.append({"id": image_id, "file_name": photo.relative_to(root).as_posix(),
                       "width": int(rgb.shape[1]), "height": int(rgb.shape[0])})
        for det in found:
            x0, y0, x1, y1 = (float(v) for v in detection_box(det))
            annotations.append({"id": len(annotations) + 1, "image_id": image_id, "category_id": 1,
                                "bbox": [round(x0, 2), round(y0, 2), round(x1 - x0, 2), round(y1 - y0, 2)],
                                "area": round((x1 - x0) * (y1 - y0), 2), "iscrowd": 0, "segmentation": [],
                                "score": round(float(det.confidence), 4)})
    counts = {"photos": len(photos), "frames": kept_frames, "fruits": len(annotations), "unreadable": unreadable}
    info = {"description": "pseudo-labels (harvest-bt self-train)", "teacher": teacher,
            "keep_score": options.keep_score, "keep_empty": options.keep_empty,
            "fit": {"mode": fit.mode, "frame": list(fit.frame)}, **counts}
    write_atomic(path, json.dumps({"info": info, "images": images, "annotations": annotations,
                                   "categories": CATEGORIES}))
    return counts


def self_train(detector: str | Path, photos: list[Path], photos_root: Path, out_dir: str | Path,
               options: SelfTrainOptions, train: Callable[..., dict[str, Any]], progress: bool = True,
               ) -> list[dict[str, Any]]:
    """Run the rounds (module doc) into ``out_dir``. ``train(out=, init_from=, real=, real_images=)``
    trains one round (``train_detector`` with the renders, the options and the validation set bound)
    and returns its summary. Returns per round the pseudo-label counts and the training summary."""
    from harvest_bt.detection.checkpoints import load_detector, resolve_detector
    from harvest_bt.detection.inference import for_inference

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "self_train.json", json.dumps({"detector": str(detector), "photos": str(photos_root),
                                                      "n_photos": len(photos), "options": asdict(options)}, indent=2))
    teacher: str | Path = detector
    rounds = []
    for k in range(1, options.rounds + 1):
        folder = out / f"round-{k}"
        folder.mkdir(exist_ok=True)
        pseudo = folder / PSEUDO_FILE
        if pseudo.exists():
            counts = {key: json.loads(pseudo.read_text())["info"][key] for key in ("photos", "frames", "fruits")}
        else:
            model, config, _ = load_detector(teacher)
            fit = Fit("letterbox", (config.max_size, config.min_size))
            counts = pseudo_label(for_inference(model), photos, photos_root, fit, options, pseudo,
                                  str(resolve_detector(teacher)), progress)
        if progress:
            print(f"round {k}: {counts['fruits']} pseudo-labelled fruits on {counts['frames']} of "
                  f"{counts['photos']} photos (score ≥ {options.keep_score})")
        run = folder / RUN_DIR
        summary = train(out=run, init_from=teacher, real=pseudo, real_images=photos_root,
                        resume=(run / "state.pt").exists())
        rounds.append({"round": k, **counts, "train": summary})
        if summary.get("interrupted"):
            break
        teacher = run / "best"
    return rounds
