"""Pre-labelling: a detector run over a folder of photographs, written as labels that CVAT and
Label Studio import, so that a user corrects labels instead of drawing them (``harvest-bt
prelabel``; docs/design.md §12).

**Images.** Every file under the images folder, recursively (CVAT's tasks and Label Studio's
local storage both take sub-folders), whose suffix is one of :data:`IMAGE_SUFFIXES` in any case;
names starting with a dot and the output folder (when it lies inside) are passed over. They are read
as ``train-detector`` reads them (OpenCV, EXIF orientation applied: the orientation a browser shows,
so the coordinates are where the tools draw them); an image OpenCV cannot read is skipped with a
warning, counted, and tried again on the next run.

**What is written** (``OUT/``, each file whole or not at all):

- ``coco.json``: COCO instances with this project's category block (:data:`~.coco.CATEGORIES`:
  ``fruit`` with the keypoint ``harvest_point``, no skeleton), ``file_name`` relative to the images
  folder (``/`` separated). Per detection at or above ``c_min``: ``segmentation`` as polygons
  (default; :func:`mask_polygons`) or COCO compressed RLE (``counts`` a str), the tight ``bbox``
  [x, y, w, h] and ``area`` of the mask so written, ``iscrowd`` 0, ``keypoints`` [u, v, 2] with
  ``num_keypoints`` 1, and ``score`` (the detector's confidence: with RLE masks the annotations
  are a result list for pycocotools' ``loadRes``, which takes no polygons; CVAT ignores it).
- ``label_studio.json``: one Label Studio task per image, ``data.image`` its URL (:func:`image_url`:
  the images folder served as Label Studio's local files by default, else under a given URL prefix)
  and one prediction (pre-annotation) of ``rectanglelabels``, ``polygonlabels`` and
  ``keypointlabels`` results in percent of the image, named as in ``label_studio_config.xml``
  (:func:`label_config`). Polygons whatever ``masks`` is: Label Studio takes no COCO RLE.
- ``detections.jsonl``: what the detector found on each image, every detection it returned (the
  two files above keep those at or above ``c_min``), appended and flushed image by image. A run that
  is stopped keeps it; the same command goes on from it (images already there, unchanged, are not
  run again) and rewrites the two files from it, so a changed ``--c-min`` or ``--masks`` costs no
  inference. Its first line names the checkpoint, its weights' SHA-256 and the fit; detections of
  other weights or another fit are refused unless ``overwrite`` (the same weights under another name
  are the same detector).

**Conventions.** Boxes and polygons are continuous (pixel i spans [i, i+1)), as in COCO, pycocotools,
CVAT and Label Studio. Keypoints are written in this project's COCO convention, the pixel index
(pixel i centred at u = i; :mod:`.coco`), and put into Label Studio as u / width × 100, as
label-studio-converter's COCO import does: CVAT (Datumaro's COCO reader) and Label Studio both take
the numbers unchanged and give them back unchanged on export, so a pre-label the user leaves alone
returns exactly as predicted. Both tools' canvases are continuous, so they draw the point half a
pixel up and left of the pixel centre, and a point the user moves comes back in the continuous
convention (0.5 px off, as every point labelled from scratch in those tools).
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable
from urllib.parse import quote
from xml.sax.saxutils import quoteattr

import numpy as np

from harvest_bt.detection.model import CATEGORY, KEYPOINT
from harvest_bt.outputs import OutputError, write_atomic, write_failure
from harvest_bt.types import Detection

from .coco import coco_annotation, encode_mask, write_coco
from .labels.images import IMAGE_SUFFIXES

#: how a mask is written into coco.json
MASK_FORMATS = ("polygon", "rle")
COCO_FILE, LS_FILE, LS_CONFIG_FILE, STORE_FILE = ("coco.json", "label_studio.json", "label_studio_config.xml",
                                                  "detections.jsonl")
STORE_FORMAT = "harvest-bt prelabel 1"
#: Label Studio: the image a task shows (the $image of the config) and the control tags' names
LS_IMAGE, LS_BOX, LS_POLYGON, LS_POINT = "image", "box", "polygon", "harvest_point"
#: Label Studio draws a keypoint this wide, in percent of the image's width (visible at any size)
LS_POINT_WIDTH = 0.5
#: Label Studio's local file serving (docs: "Set up local storage"): the default URL prefix, for the
#: images folder as LABEL_STUDIO_LOCAL_FILES_DOCUMENT_ROOT
LS_LOCAL_FILES = "/data/local-files/?d="
#: polygons are traced on the mask upsampled this many times: vertices within 0.5 / 4 px of the edge
TRACE_UPSAMPLE = 4
#: the polygon's largest departure from the traced outline (px; Douglas–Peucker)
POLYGON_TOLERANCE = 0.5
#: a mask's part smaller than this share of its largest part is dropped (a speck, not half a fruit)
PART_FRACTION = 0.1


class PrelabelError(ValueError):
    """Input prelabel cannot use: one line naming the folder, file or value."""


@dataclass
class PrelabelSummary:
    """What a run did: images found, images run now, images taken from an earlier run, images
    skipped as unreadable (with their reasons), annotations written, and whether it was stopped."""

    images: int
    run: int
    resumed: int
    skipped: list[str] = field(default_factory=list)
    annotations: int = 0
    interrupted: bool = False


def find_images(folder: Path, exclude: Path | None = None) -> list[Path]:
    """The image files under ``folder`` (module doc), sorted by their relative path."""
    folder = Path(folder)
    if not folder.exists():
        raise PrelabelError(f"images folder {folder}: no such folder")
    if not folder.is_dir():
        raise PrelabelError(f"images folder {folder}: a file, not a folder of images")
    skip = exclude.resolve() if exclude is not None else None
    found = []
    for root, dirs, files in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if not d.startswith(".") and (Path(root) / d).resolve() != skip)
        found += [Path(root) / f for f in files if not f.startswith(".") and Path(f).suffix.lower() in IMAGE_SUFFIXES]
    if not found:
        raise PrelabelError(f"images folder {folder}: no images ({', '.join(s[1:] for s in IMAGE_SUFFIXES)}) in it "
                            "or its sub-folders")
    return sorted(found, key=lambda p: p.relative_to(folder).as_posix())


def read_image(path: Path) -> np.ndarray | str:
    """The image as uint8 H×W×3 RGB, or why it cannot be read (one line)."""
    import cv2

    try:
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    except cv2.error as e:
        return str(e).strip().splitlines()[-1]
    if bgr is None or bgr.size == 0:
        return "not an image OpenCV can read"
    return np.ascontiguousarray(bgr[..., ::-1])


def mask_polygons(mask: np.ndarray) -> list[list[float]]:
    """A bool H×W mask as COCO polygons [x1, y1, x2, y2, …] in continuous coordinates, largest first.

    Each outer outline is traced on the mask upsampled :data:`TRACE_UPSAMPLE` times (so a vertex
    lies on a pixel's edge, not its centre: a polygon through the boundary pixels' centres would
    lose half a pixel all round) and simplified to within :data:`POLYGON_TOLERANCE` px. Parts under
    :data:`PART_FRACTION` of the largest are dropped, as are outlines of fewer than three vertices;
    holes are not kept (a COCO polygon has none). Rasterised by pycocotools they give the mask back.
    """
    import cv2

    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if not len(rows):
        return []
    y0, x0 = rows[0], cols[0]
    crop = np.asarray(mask[y0:rows[-1] + 1, x0:cols[-1] + 1], np.uint8)
    s = TRACE_UPSAMPLE
    big = np.pad(np.repeat(np.repeat(crop, s, axis=0), s, axis=1), 1)
    contours, _ = cv2.findContours(big, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    parts = sorted(((cv2.contourArea(c), c) for c in contours), key=lambda p: -p[0])
    if not parts:
        return []
    polygons = []
    for area, contour in parts:
        if area < PART_FRACTION * parts[0][0]:
            break
        simple = cv2.approxPolyDP(contour, POLYGON_TOLERANCE * s, True)
        points = (simple if len(simple) >= 3 else contour).reshape(-1, 2).astype(float)
        if len(points) < 3:
            continue
        # big pixel k (after the 1-px pad) is centred at (k - 1 + 0.5) / s in the crop's pixels
        xy = (points - 1 + 0.5) / s + (x0, y0)
        polygons.append([round(float(v), 2) for v in xy.ravel()])
    return polygons


def polygons_mask(polygons: list[list[float]], height: int, width: int) -> np.ndarray:
    """The bool mask pycocotools (and so every COCO reader) rasterises ``polygons`` into."""
    from pycocotools import mask as mask_utils

    return mask_utils.decode(mask_utils.merge(mask_utils.frPyObjects(polygons, height, width))).astype(bool)


def coco_record(ann_id: int, image_id: int, detection: Detection, masks: str
                ) -> tuple[dict[str, Any], list[list[float]]]:
    """(the COCO annotation of one detection, its polygons) — see the module doc. Box and area are
    those of the mask as written (with polygons: as pycocotools rasterises them, so that every
    reader agrees). ({}, []) for a mask that yields no polygon, or polygons that cover no pixel
    (the annotation is then not written: a tool would drop or choke on an empty shape)."""
    height, width = detection.mask.shape
    polygons = mask_polygons(detection.mask)
    if not polygons:
        return {}, []
    kept = polygons_mask(polygons, height, width) if masks == "polygon" else detection.mask
    if not kept.any():
        return {}, []
    u = float(np.clip(detection.u[0], 0.0, width - 1))
    v = float(np.clip(detection.u[1], 0.0, height - 1))
    record = coco_annotation(ann_id, image_id, kept, (u, v, 2), score=round(float(detection.confidence), 4))
    if masks == "polygon":
        record["segmentation"] = polygons
    return record, polygons


def _percent(value: float, size: int) -> float:
    """Pixels as Label Studio's percent of the image's side, kept within the image."""
    return round(min(max(100.0 * value / size, 0.0), 100.0), 4)


def label_studio_results(record: dict[str, Any], polygons: list[list[float]], width: int, height: int,
                         region: str) -> list[dict[str, Any]]:
    """The Label Studio results of one annotation: its box, each polygon and its harvest point, in
    percent of the image (Label Studio's RectangleLabels, PolygonLabels and KeyPointLabels result
    formats). ``region``: a prefix unique in the file, for the results' ids."""
    common = {"to_name": LS_IMAGE, "original_width": width, "original_height": height, "image_rotation": 0,
              "score": record["score"]}
    x, y, w, h = record["bbox"]
    results = [{"id": f"{region}_box", "type": "rectanglelabels", "from_name": LS_BOX, **common,
                "value": {"x": _percent(x, width), "y": _percent(y, height), "width": _percent(w, width),
                          "height": _percent(h, height), "rotation": 0, "rectanglelabels": [CATEGORY]}}]
    for k, polygon in enumerate(polygons):
        points = [[_percent(px, width), _percent(py, height)] for px, py in zip(polygon[0::2], polygon[1::2])]
        results.append({"id": f"{region}_polygon{k}", "type": "polygonlabels", "from_name": LS_POLYGON, **common,
                        "value": {"points": points, "polygonlabels": [CATEGORY]}})
    u, v, _ = record["keypoints"]
    results.append({"id": f"{region}_point", "type": "keypointlabels", "from_name": LS_POINT, **common,
                    "value": {"x": _percent(u, width), "y": _percent(v, height), "width": LS_POINT_WIDTH,
                              "keypointlabels": [KEYPOINT]}})
    return results


def label_config() -> str:
    """The Label Studio labelling config the tasks' results are named after (paste it into the
    project's Settings → Labeling Interface → Code)."""
    return "\n".join([
        "<View>",
        f"  <Image name={quoteattr(LS_IMAGE)} value={quoteattr('$' + LS_IMAGE)} zoom=\"true\" zoomControl=\"true\"/>",
        f"  <RectangleLabels name={quoteattr(LS_BOX)} toName={quoteattr(LS_IMAGE)}>",
        f"    <Label value={quoteattr(CATEGORY)} background=\"#ff8800\"/>",
        "  </RectangleLabels>",
        f"  <PolygonLabels name={quoteattr(LS_POLYGON)} toName={quoteattr(LS_IMAGE)} strokeWidth=\"2\">",
        f"    <Label value={quoteattr(CATEGORY)} background=\"#ff8800\"/>",
        "  </PolygonLabels>",
        f"  <KeyPointLabels name={quoteattr(LS_POINT)} toName={quoteattr(LS_IMAGE)}>",
        f"    <Label value={quoteattr(KEYPOINT)} background=\"#00c0ff\"/>",
        "  </KeyPointLabels>",
        "</View>",
        ""])


def image_url(file_name: str, url_prefix: str = LS_LOCAL_FILES) -> str:
    """The URL Label Studio loads an image from: ``url_prefix`` + the URL-quoted ``file_name``
    (relative to the images folder). The default, :data:`LS_LOCAL_FILES`, serves the images folder
    as Label Studio's local files (LABEL_STUDIO_LOCAL_FILES_DOCUMENT_ROOT set to it); a document
    root above it takes ``/data/local-files/?d=SUB/FOLDER/``, a web server ``http(s)://HOST/PATH``
    (a ``/`` is put after an http(s) prefix that ends without one)."""
    if url_prefix.lower().startswith(("http://", "https://")) and not url_prefix.endswith("/"):
        url_prefix += "/"
    return url_prefix + quote(file_name)


def weights_digest(path: Path) -> str:
    """SHA-256 of a file (the checkpoint's weights: what a resumed run must have been run with)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _stat(path: Path) -> list[int]:
    """[size, mtime in ns]: what tells a resumed run that an image is unchanged (no need to read it)."""
    st = path.stat()
    return [st.st_size, st.st_mtime_ns]


def _same_detector(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two sources are the same weights under the same fit (whatever the checkpoint's name)."""
    return a.get("sha256") == b.get("sha256") and a.get("fit") == b.get("fit")


def _load_store(path: Path, source: dict[str, Any], overwrite: bool) -> dict[str, dict[str, Any]]:
    """The per-image records of an earlier run of the same detector (none when there is no store,
    or with ``overwrite``); a store of another detector is a PrelabelError. The store is rewritten
    with its whole lines only (a run killed mid-line leaves half of one), under ``source``."""
    source = json.loads(json.dumps(source))  # as it reads back (tuples become lists)
    header = {"format": STORE_FORMAT, "source": source}
    records: dict[str, dict[str, Any]] = {}
    if path.exists() and not overwrite:
        lines = path.read_text(encoding="utf-8").splitlines()
        try:
            first = json.loads(lines[0]) if lines else None
        except json.JSONDecodeError:
            first = None
        if not isinstance(first, dict) or first.get("format") != STORE_FORMAT:
            raise PrelabelError(f"{path}: not a prelabel detections file (pass --overwrite to start again, "
                                "or another output folder)")
        was = first.get("source") if isinstance(first.get("source"), dict) else {}
        if not _same_detector(was, source):
            raise PrelabelError(f"{path}: holds the detections of {was.get('checkpoint')} (weights "
                                f"{str(was.get('sha256'))[:12]}, fit {was.get('fit')}), not of {source['checkpoint']} "
                                f"(weights {source['sha256'][:12]}, fit {source['fit']}); pass --overwrite to start "
                                "again, or another output folder")
        for line in lines[1:]:
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(record, dict) and isinstance(record.get("file"), str):
                records[record["file"]] = record
    write_atomic(path, "".join(json.dumps(r) + "\n" for r in [header, *records.values()]))
    return records


def _detections_record(file_name: str, stat: list[int], rgb: np.ndarray, found: list[Detection]) -> dict[str, Any]:
    """One image's line of the detections file: its name, stat, size and every detection (RLE mask)."""
    height, width = rgb.shape[:2]
    return {"file": file_name, "stat": stat, "width": width, "height": height,
            "detections": [{"score": round(float(d.confidence), 6), "u": [round(float(x), 3) for x in d.u],
                            "mask": encode_mask(d.mask)} for d in found]}


def _stored_detections(record: dict[str, Any]) -> list[Detection]:
    """The detections of one line of the detections file, as the detector returned them."""
    from pycocotools import mask as mask_utils

    out = []
    for d in record["detections"]:
        rle = {"size": d["mask"]["size"], "counts": d["mask"]["counts"].encode("ascii")}
        out.append(Detection(mask=mask_utils.decode(rle).astype(bool), u=np.asarray(d["u"], float),
                             confidence=float(d["score"])))
    return out


def write_outputs(out: Path, records: list[dict[str, Any]], c_min: float, masks: str, url_prefix: str,
                  model_version: str, info: dict[str, Any]) -> int:
    """Write coco.json, label_studio.json and label_studio_config.xml from the per-image records
    (in order); returns the number of annotations."""
    images, annotations, tasks = [], [], []
    for image_id, record in enumerate(records, start=1):
        width, height, name = record["width"], record["height"], record["file"]
        images.append({"id": image_id, "file_name": name, "width": width, "height": height})
        results, scores = [], []
        for detection in _stored_detections(record):
            if detection.confidence < c_min:
                continue
            ann, polygons = coco_record(len(annotations) + 1, image_id, detection, masks)
            if not ann:
                continue
            annotations.append(ann)
            scores.append(ann["score"])
            results += label_studio_results(ann, polygons, width, height, f"i{image_id}a{ann['id']}")
        prediction: dict[str, Any] = {"model_version": model_version, "result": results}
        if scores:
            prediction["score"] = min(scores)  # the least sure fruit: sorting by it puts the images to check first
        tasks.append({"data": {LS_IMAGE: image_url(name, url_prefix)}, "predictions": [prediction]})
    write_coco(out / COCO_FILE, images, annotations, info)
    write_atomic(out / LS_FILE, json.dumps(tasks))
    write_atomic(out / LS_CONFIG_FILE, label_config())
    return len(annotations)


def prelabel(images_dir: str | Path, out: str | Path, detect: Callable[[np.ndarray], list[Detection]],
             source: dict[str, Any], c_min: float = 0.5, masks: str = "polygon",
             url_prefix: str = LS_LOCAL_FILES, overwrite: bool = False, progress: bool = True) -> PrelabelSummary:
    """Run ``detect`` (uint8 RGB → detections in the image's pixels) over the images of
    ``images_dir`` and write ``out``'s files (module doc). ``source`` names the detector:
    {"checkpoint": its name, "sha256": its weights' digest (:func:`weights_digest`), "fit": how
    photos are fitted}, JSON-ready; a resumed run must have the same weights and fit. Label Studio's
    ``model_version`` is ``checkpoint@`` the digest's first 12 digits. A Ctrl-C stops the run
    (the image in hand is run again next time), writes the files from what is done and returns with
    ``interrupted``; a failed write is a PrelabelError too."""
    from tqdm import tqdm

    images_dir, out = Path(images_dir), Path(out)
    if not 0.0 <= c_min <= 1.0:
        raise PrelabelError(f"--c-min must be in [0, 1], got {c_min}")
    if masks not in MASK_FORMATS:
        raise PrelabelError(f"--masks must be one of {', '.join(MASK_FORMATS)}, got {masks!r}")
    paths = find_images(images_dir, exclude=out)
    names = [p.relative_to(images_dir).as_posix() for p in paths]
    blocking = next((a for a in [out, *out.parents] if a.exists() and not a.is_dir()), None)
    if blocking is not None:
        raise PrelabelError(f"output folder {out}: {blocking} is a file, not a folder")
    store = out / STORE_FILE
    try:
        out.mkdir(parents=True, exist_ok=True)
        done = _load_store(store, source, overwrite)
    except OSError as e:  # OutputError (write_atomic's one line) is one too
        reason = str(e) if isinstance(e, OutputError) else f"{e.filename or out}: {e.strerror or e}"
        raise PrelabelError(reason) from None
    summary = PrelabelSummary(images=len(paths), run=0, resumed=0)
    records: dict[str, dict[str, Any]] = {}
    pending = []
    for path, name in zip(paths, names):
        if name in done and done[name].get("stat") == _stat(path):
            records[name] = done[name]
            summary.resumed += 1
        else:
            pending.append((path, name))
    try:
        with open(store, "a", encoding="utf-8") as handle, \
                tqdm(pending, desc="prelabel", unit="image", disable=None if progress else True,
                     dynamic_ncols=True) as bar:
            for path, name in bar:
                rgb = read_image(path)
                if isinstance(rgb, str):
                    summary.skipped.append(f"{path}: {rgb}")
                    tqdm.write(f"harvest-bt: warning: skipped {path}: {rgb}", file=sys.stderr)
                    continue
                records[name] = _detections_record(name, _stat(path), rgb, detect(rgb))
                handle.write(json.dumps(records[name]) + "\n")
                handle.flush()
                summary.run += 1
    except KeyboardInterrupt:
        summary.interrupted = True
    except OSError as e:
        raise PrelabelError(write_failure(e, store)) from None
    if not records:
        if summary.interrupted:
            return summary
        raise PrelabelError(f"images folder {images_dir}: none of its {len(paths)} images could be read "
                            f"({summary.skipped[0]})")
    info = {"description": "harvest-bt prelabel: detector pre-labels, to be corrected", **source,
            "c_min": c_min, "masks": masks}
    ordered = [records[n] for n in names if n in records]
    try:
        summary.annotations = write_outputs(out, ordered, c_min, masks, url_prefix,
                                            f"{source['checkpoint']}@{source['sha256'][:12]}", info)
    except OutputError as e:
        raise PrelabelError(str(e)) from None
    return summary
