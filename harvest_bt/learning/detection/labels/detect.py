"""Which format a label source is in (``format="auto"``), from its path alone.

- a ``.json`` file, a folder with one ``.json`` (Label Studio's COCO export) or with Roboflow's
  ``<split>/_annotations.coco.json`` → COCO;
- a ``.yaml``/``.yml`` file, or a folder with ``data.yaml``, ``obj.names``/``obj.data`` (CVAT's
  YOLO 1.1) or ``classes.txt`` (Label Studio's YOLO export), or one of those files → YOLO;
- an ``.xml`` file, a folder of ``.xml`` files or a VOC root with ``Annotations/`` → Pascal VOC.

The YOLO markers are looked for before ``.xml`` and ``.json`` files, which a YOLO export may hold
beside its labels (Label Studio's ``notes.json``).
"""

from __future__ import annotations

from pathlib import Path

from .coco_tools import ROBOFLOW_FILE
from .shared import fail
from .yolo_layouts import CVAT_DATA, CVAT_NAMES, LABEL_STUDIO, ULTRALYTICS

#: the formats :func:`detect_format` tells apart (and ``load_labels`` reads)
FORMATS = ("coco", "yolo", "voc")
YOLO_MARKERS = (ULTRALYTICS, CVAT_NAMES, CVAT_DATA, LABEL_STUDIO)


def detect_format(source: Path) -> str:
    """One of :data:`FORMATS` for ``source`` (module doc); an error naming it when none fits."""
    if source.is_file():
        suffix = source.suffix.lower()
        if suffix == ".json":
            return "coco"
        if suffix in (".yaml", ".yml") or source.name in YOLO_MARKERS:
            return "yolo"
        if suffix == ".xml":
            return "voc"
        raise fail(source, "cannot tell the labels' format from this file (a .json, a data.yaml, obj.names, "
                           "classes.txt or a .xml); give it (--format)")
    if not source.is_dir():
        raise fail(source, "no such file or folder")
    if any((source / marker).is_file() for marker in YOLO_MARKERS):
        return "yolo"
    if any(source.glob("*.xml")) or any((source / "Annotations").glob("*.xml")):
        return "voc"
    if any(source.glob("*.json")) or any(source.glob(f"*/{ROBOFLOW_FILE}")):
        return "coco"
    raise fail(source, f"cannot tell the labels' format: no {', '.join(YOLO_MARKERS)}, .xml or .json files here; "
                       "give it (--format)")
