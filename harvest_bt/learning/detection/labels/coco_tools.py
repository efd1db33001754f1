"""COCO files from labelling tools — CVAT, Label Studio, Roboflow — read as this project's COCO.

The tools' exports are COCO with quirks that :func:`..coco.load_coco` (one ``fruit`` category)
does not expect; each is undone here and the content then goes through the same checks
(:func:`..coco.coco_from_dict`), so what is wrong with an annotation is reported as ``load_coco``
reports it (file, annotation id, image):

- **Classes.** Any number of categories, named anything: those named in ``classes`` (default: all)
  become the one fruit category (:mod:`.classes`). Roboflow writes a placeholder category (id 0,
  the project's name, the ``supercategory`` of every real one, labelling nothing) above its real
  classes, whose ids then start at 1: a category that is another's supercategory and labels nothing
  is a group, not a class, and is left out of the default. An annotation of a category the file does
  not declare is an error.
- **Keypoints** are per category: each counting category's ``harvest_point`` (or its only keypoint)
  is the harvest point, taken as the file has it (this project's pixel-index convention, :mod:`..coco`).
- **Boxes.** CVAT writes ``segmentation: []`` for a box; that is a box-only label already. CVAT's
  ``attributes`` (``occluded``, ``rotation``, its users' own) are kept in ``extra["attributes"]``,
  where the evaluation's counting rules read flags such as ``difficult``.
- **Image names.** Label Studio writes ``file_name`` as ``images/abc.jpg`` (inside its export) or
  as the URL it served the image at (``/data/upload/1/abc.jpg``, ``/data/local-files/?d=photos/abc.jpg``,
  ``http://…``); the name is looked for under the images folder as written, as the local-files path,
  as the bare file name and in ``images/`` (where Label Studio's export puts the images), and the
  first that exists is kept.
- **Roboflow's layout**: a folder with ``train/``, ``valid/``, ``test/``, each holding
  ``_annotations.coco.json`` beside its images; ``split`` picks one.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path, PurePosixPath
from typing import Any
from urllib.parse import parse_qs, unquote, urlsplit

from harvest_bt.detection.model import CATEGORY, KEYPOINT

from ..coco import CocoSet, coco_from_dict, read_coco_json
from .classes import ClassChoice, choose_classes
from .shared import fail, provenance

#: the COCO file in each split folder of a Roboflow export
ROBOFLOW_FILE = "_annotations.coco.json"


def coco_file(source: Path, split: str | None) -> Path:
    """The COCO file ``source`` names: the file itself, a folder's only ``.json`` (Label Studio's
    export: ``result.json`` beside ``images/``), or in a Roboflow export the file of ``split``."""
    if source.is_file():
        if split is not None:
            raise fail(source, f"split {split!r}: a COCO file is one split already (give the file of the split)")
        return source
    splits = {d.name: d / ROBOFLOW_FILE for d in sorted(source.iterdir()) if (d / ROBOFLOW_FILE).is_file()}
    own = sorted(source.glob("*.json"))
    if splits and not own:
        if split is None:
            raise fail(source, f"has the splits {', '.join(splits)}: choose one (--subset)")
        if split not in splits:
            raise fail(source, f"no split {split!r} (it has {', '.join(splits)})")
        return splits[split]
    if len(own) != 1:
        raise fail(source, "no COCO file here" if not own else
                   f"{len(own)} .json files here ({', '.join(p.name for p in own[:4])}): name the COCO file")
    return coco_file(own[0], split)


def read_coco_labels(source: Path, images_dir: Path | None, split: str | None, classes: Iterable[str] | None,
                     allow_missing_keypoints: bool) -> CocoSet:
    """A tool's COCO export (module doc) as this project's :class:`..coco.CocoSet`."""
    path = coco_file(source, split)
    data = read_coco_json(path)
    base = images_dir if images_dir is not None else path.parent
    choice = _fruit_categories(path, data, classes)
    _as_one_category(path, data, choice)
    for image in data["images"]:
        if isinstance(image, dict) and isinstance(image.get("file_name"), str):
            image["file_name"] = local_name(image["file_name"], base)
    data["info"] = {**(data.get("info") if isinstance(data.get("info"), dict) else {}),
                    **provenance("coco", source, split, [choice.names[i] for i in sorted(choice.chosen)])}
    return coco_from_dict(path, data, base, allow_missing_keypoints)


def local_name(file_name: str, base: Path) -> str:
    """``file_name`` as a name under ``base``: as written, the local-files path of a Label Studio URL,
    the bare file name, or that in ``images/`` — the first whose file exists, else the first (module doc)."""
    parts = urlsplit(file_name)
    names = []
    if not parts.scheme and not parts.query and not PurePosixPath(file_name).is_absolute():
        names.append(file_name)
    local = parse_qs(parts.query).get("d")
    if local:
        names.append(local[0])
    bare = PurePosixPath(unquote(parts.path)).name
    names += [bare, f"images/{bare}"]
    return next((name for name in names if (base / name).is_file()), names[0])


def _fruit_categories(path: Path, data: dict[str, Any], classes: Iterable[str] | None) -> ClassChoice:
    categories = data.get("categories")
    if not isinstance(categories, list) or not all(
            isinstance(c, dict) and isinstance(c.get("id"), int) and isinstance(c.get("name"), str) for c in categories):
        raise fail(path, "'categories' must be a list of {id, name}")
    names = {c["id"]: c["name"] for c in categories}
    used = {a.get("category_id") for a in data.get("annotations") or [] if isinstance(a, dict)}
    supercategories = {c.get("supercategory") for c in categories if c.get("supercategory") != c["name"]}
    groups = [c["id"] for c in categories if c["name"] in supercategories and c["id"] not in used]
    return choose_classes(path, names, classes, groups)


def _as_one_category(path: Path, data: dict[str, Any], choice: ClassChoice) -> None:
    """Rewrite ``data`` in place to the one fruit category :func:`..coco.coco_from_dict` reads: the
    counting categories' annotations take its id and keep their harvest point alone; the others are
    left out (their category id becomes None)."""
    index = {c["id"]: _harvest_index(path, c) for c in data["categories"] if c["id"] in choice.chosen}
    with_keypoint = any(i is not None for i in index.values())
    data["categories"] = [{"id": 1, "name": CATEGORY, "keypoints": [KEYPOINT] if with_keypoint else []}]
    for i, ann in enumerate(data.get("annotations") or []):
        if not isinstance(ann, dict):
            continue  # coco_from_dict names it
        category = ann.get("category_id")
        if category not in choice.names:
            raise fail(path, f"annotation {ann.get('id', i)}: category_id {category!r} is not in 'categories'")
        if category not in choice.chosen:
            ann["category_id"] = None
            continue
        ann["category_id"] = 1
        ann.update(choice.label(category))
        kp, keypoints = index[category], ann.pop("keypoints", None)
        if kp is not None and isinstance(keypoints, list):
            ann["keypoints"] = keypoints[3 * kp: 3 * kp + 3]


def _harvest_index(path: Path, category: dict[str, Any]) -> int | None:
    """Index of the harvest point among ``category``'s keypoints: ``harvest_point``, else its only
    one; None when it has none."""
    keypoints = category.get("keypoints") or []
    if KEYPOINT in keypoints:
        return keypoints.index(KEYPOINT)
    if len(keypoints) > 1:
        raise fail(path, f"category {category['name']!r} has keypoints {keypoints} but no {KEYPOINT!r}")
    return 0 if keypoints else None
