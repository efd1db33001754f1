"""What every label reader shares: the one-line error for bad input, and the :class:`~..coco.CocoSet`
it returns, so that training, evaluation and splits take any reader's output unchanged."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..coco import CocoError, CocoImage, CocoSet


def fail(path: Path, what: str) -> CocoError:
    """The error for a label file that cannot be used: one line naming the file, then the entry (a
    line, an annotation, an object) and what is wrong with it — as :mod:`..coco` reports its own."""
    return CocoError(f"{path}: {what}")


def text_lines(path: Path) -> list[str]:
    """The stripped lines of a small text file (class names, image lists), trailing blank lines dropped."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise fail(path, f"cannot be read ({e})") from None
    while lines and not lines[-1].strip():
        lines.pop()
    return [line.strip() for line in lines]


def provenance(format: str, source: Path, split: str | None, classes: list[str]) -> dict[str, Any]:
    """The ``info`` entry that says where a set's labels came from (kept by ``convert-labels``)."""
    return {"labels": {"format": format, "source": str(source), "split": split, "classes": classes}}


def labelled_set(path: Path, images: list[CocoImage], info: dict[str, Any]) -> CocoSet:
    """The set of ``images``, with the counts :func:`..coco.load_coco` keeps: fruits with a mask and
    no keypoint, and fruits labelled with a box only. ``path`` is what the set's messages name."""
    if not images:
        raise fail(path, "has no images")
    annotations = [ann for image in images for ann in image.annotations]
    return CocoSet(path, images, info,
                   missing_keypoints=sum(ann.has_mask and ann.keypoint is None for ann in annotations),
                   box_only=sum(not ann.has_mask for ann in annotations))
