"""Pascal VOC XML labels (LabelImg, CVAT's "PASCAL VOC 1.1", VOC itself) read as this project's
:class:`..coco.CocoSet`: box-only fruits, no keypoints.

**Where.** ``source`` is a folder of ``.xml`` files, a VOC root holding ``Annotations/`` (then
``split`` names ``ImageSets/Main/<split>.txt``, one image id a line), or one ``.xml``. An image is
``<filename>`` under ``images`` when given, else beside the XML, else in the VOC root's
``JPEGImages/``. Its size is ``<size>``'s (read from the image when the file gives none).

**Boxes.** VOC's ``bndbox`` corners ``xmin, ymin, xmax, ymax`` are 1-based pixel indices, both
inclusive: the box covers pixels ``xmin … xmax``. In COCO's continuous convention (pixel i spans
[i, i+1), 0-based) that is ``[xmin − 1, ymin − 1, xmax − xmin + 1, ymax − ymin + 1]``: a box of one
pixel at VOC (1, 1) is COCO [0, 0, 1, 1].

**Flags.** ``difficult``, ``truncated`` and ``occluded`` (0 or 1), and CVAT's ``<attributes>``, are
kept in the fruit's ``extra["attributes"]``, where the evaluation's counting rules read them
(``labelled.CountingRules``: a ``difficult`` fruit is ignored, as VOC ignores it; a ``truncated``
one with ``ignore_truncated``).

A file that is not VOC XML, an object without a name or a usable box, a flag that is not 0 or 1, is
an error naming the file and the object (its index in the file and its name).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..coco import CocoAnnotation, CocoImage, CocoSet
from .classes import choose_classes
from .images import find_image, image_size
from .shared import fail, labelled_set, provenance, text_lines

#: the object flags kept as attributes
FLAGS = ("difficult", "truncated", "occluded")


@dataclass(frozen=True)
class VocObject:
    """One object of a file: its class name, COCO box and attributes."""

    name: str
    bbox: list[float]
    attributes: dict[str, Any]


def read_voc_labels(source: Path, images_dir: Path | None, split: str | None, classes: Iterable[str] | None,
                    allow_missing_keypoints: bool) -> CocoSet:
    """The VOC set at ``source`` (module doc). ``allow_missing_keypoints`` changes nothing: a box
    is never asked for a keypoint."""
    files = voc_files(source, split)
    parsed = [(path, *_parse(path)) for path in files]
    names = dict(enumerate(sorted({obj.name for *_, objects in parsed for obj in objects})))
    choice = choose_classes(source, names, classes)
    ids = {name: i for i, name in names.items()}
    images: list[CocoImage] = []
    next_id = 1
    for image_id, (path, filename, size, objects) in enumerate(parsed, 1):
        candidates = ([images_dir / filename] if images_dir is not None else
                      [path.parent / filename, path.parent.parent / "JPEGImages" / filename])
        image = find_image(candidates)
        height, width = size or image_size(image, f"{path}, which gives no <size>")
        fruits = []
        for obj in objects:
            if ids[obj.name] in choice.chosen:
                extra = {"attributes": obj.attributes, **choice.label(ids[obj.name])}
                fruits.append(CocoAnnotation(next_id, None, obj.bbox, None, extra))
                next_id += 1
        images.append(CocoImage(image_id, image, width, height, fruits, {}, image.parent))
    classes_read = [names[i] for i in sorted(choice.chosen)]
    return labelled_set(source, images, provenance("voc", source, split, classes_read))


def voc_files(source: Path, split: str | None) -> list[Path]:
    """The XML files of ``source`` (module doc), in name order or the split list's order."""
    if source.is_file():
        if split is not None:
            raise fail(source, f"split {split!r}: one VOC file is one image")
        return [source]
    folder = source / "Annotations" if (source / "Annotations").is_dir() else source
    if split is None:
        files = sorted(folder.glob("*.xml"))
        if not files:
            raise fail(source, "no .xml files")
        return files
    listing = folder.parent / "ImageSets" / "Main" / f"{split}.txt"
    if not listing.is_file():
        raise fail(source, f"no split {split!r} ({listing} does not exist)")
    files = []
    for n, line in enumerate(text_lines(listing), 1):
        if line.strip():
            path = folder / f"{line.split()[0]}.xml"
            if not path.is_file():
                raise fail(listing, f"line {n}: no {path.name} in {folder}")
            files.append(path)
    return files


def _parse(path: Path) -> tuple[str, tuple[int, int] | None, list[VocObject]]:
    """(``<filename>``, (height, width) or None, objects) of one file."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise fail(path, f"not XML ({e})") from None
    except OSError as e:
        raise fail(path, f"cannot be read ({e})") from None
    if root.tag != "annotation":
        raise fail(path, f"not a Pascal VOC file (its root is <{root.tag}>, not <annotation>)")
    filename = (root.findtext("filename") or "").strip()
    if not filename:
        raise fail(path, "no <filename>: which image is this?")
    return filename, _size(path, root), [_object(path, k, obj) for k, obj in enumerate(root.findall("object"))]


def _size(path: Path, root: ET.Element) -> tuple[int, int] | None:
    texts = [root.findtext(f"size/{tag}") for tag in ("height", "width")]
    if all(t is None or not t.strip() for t in texts):
        return None
    try:
        height, width = (int(float(t)) for t in texts)
    except (TypeError, ValueError):
        raise fail(path, f"<size>: height and width must be numbers, got {texts}") from None
    return (height, width) if height > 0 and width > 0 else None  # LabelImg writes 0 when it did not know


def _object(path: Path, k: int, obj: ET.Element) -> VocObject:
    name = (obj.findtext("name") or "").strip()
    where = f"object {k}" + (f" ({name!r})" if name else "")
    if not name:
        raise fail(path, f"{where}: no <name>")
    texts = [obj.findtext(f"bndbox/{tag}") for tag in ("xmin", "ymin", "xmax", "ymax")]
    try:
        xmin, ymin, xmax, ymax = (float(t) for t in texts)
    except (TypeError, ValueError):
        raise fail(path, f"{where}: <bndbox> needs xmin, ymin, xmax and ymax as numbers, got {texts}") from None
    if not all(math.isfinite(v) for v in (xmin, ymin, xmax, ymax)) or xmax < xmin or ymax < ymin:
        raise fail(path, f"{where}: <bndbox> needs xmin ≤ xmax and ymin ≤ ymax, got {texts}")
    attributes: dict[str, Any] = {}
    for flag in FLAGS:
        text = obj.findtext(flag)
        if text is not None and text.strip():
            if text.strip() not in ("0", "1"):
                raise fail(path, f"{where}: <{flag}> must be 0 or 1, got {text.strip()!r}")
            attributes[flag] = text.strip() == "1"
    for attribute in obj.findall("attributes/attribute"):
        key, value = (attribute.findtext("name") or "").strip(), (attribute.findtext("value") or "").strip()
        if key:
            attributes[key] = {"true": True, "false": False}.get(value.lower(), value)
    return VocObject(name, [xmin - 1, ymin - 1, xmax - xmin + 1, ymax - ymin + 1], attributes)
