"""Box and mask AP by pycocotools' COCOeval, with ignored fruits and size bins in camera-frame
pixels (docs/design.md §12; which fruits are ignored: :mod:`.labelled`).

pycocotools' ``COCOeval._prepare`` overwrites a ground truth's ``ignore`` flag with its ``iscrowd``
(so a plain ``ignore`` is lost); :class:`_COCOevalWithIgnore` keeps it, which makes an ignored fruit
behave as COCO's fruits outside an area range do: a detection that matches it is not counted, and it
is never missed. Areas are given in camera-frame pixels (each photo's box area times its fit scale²),
so the size bins are the sizes the detector saw.
"""

from __future__ import annotations

import contextlib
import io
from typing import Any

import numpy as np

from .labelled import SIZE_BINS


def _cocoeval_class():
    from pycocotools.cocoeval import COCOeval

    class _COCOevalWithIgnore(COCOeval):
        def _prepare(self):
            super()._prepare()
            for gts in self._gts.values():
                for g in gts:
                    g["ignore"] = int(bool(g.get("ignore_region")) or bool(g.get("iscrowd")))

    return _COCOevalWithIgnore


def average_precision(gt_images: list[dict[str, Any]], gt_anns: list[dict[str, Any]],
                      results: list[dict[str, Any]], iou_type: str, area_scale: dict[int, float],
                      by_size: bool = False) -> dict[str, Any]:
    """{"ap", "ap50"} over everything and, with ``by_size``, per size bin ({"ap", "ap50"} each) for
    ``results`` (COCO result records) against ``gt_anns`` (each with ``ignore_region`` when ignored).
    ``area_scale[image_id]``: camera-frame pixels per photo pixel. None figures where no fruit counts."""
    from pycocotools.coco import COCO

    empty = {"ap": None, "ap50": None, "by_size": [{"ap": None, "ap50": None} for _ in SIZE_BINS] if by_size else None}
    if not any(not a.get("ignore_region") and not a.get("iscrowd") for a in gt_anns):
        return empty
    gt_anns = [{**a, "area": float(a["area"]) * area_scale[a["image_id"]] ** 2} for a in gt_anns]
    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO()
        gt.dataset = {"images": gt_images, "annotations": gt_anns, "categories": [{"id": 1, "name": "fruit"}]}
        gt.createIndex()
        if not results:
            zero = {"ap": 0.0, "ap50": 0.0}
            return {**zero, "by_size": [dict(zero) for _ in SIZE_BINS] if by_size else None}
        dt = gt.loadRes([dict(r) for r in results])
        for d in dt.dataset["annotations"]:
            d["area"] = float(d["area"]) * area_scale[d["image_id"]] ** 2
        ev = _cocoeval_class()(gt, dt, iou_type)
        ranges = [[0.0, 1e12]] + ([[lo ** 2, min(hi, 1e6) ** 2] for lo, hi in SIZE_BINS] if by_size else [])
        ev.params.areaRng = ranges
        ev.params.areaRngLbl = ["all"] + [f"bin{i}" for i in range(len(ranges) - 1)]
        ev.params.maxDets = [100]
        ev.evaluate()
        ev.accumulate()
    precision = ev.eval["precision"]  # [IoU thresholds, recall points, classes, areas, max dets]

    def figures(area: int) -> dict[str, Any]:
        counted = [g for gts in ev._gts.values() for g in gts if not g["ignore"]
                   and ranges[area][0] <= g["area"] < ranges[area][1]]
        if not counted:
            return {"ap": None, "ap50": None}
        p = precision[:, :, 0, area, 0]
        p50 = p[0][p[0] > -1]
        return {"ap": float(np.mean(p[p > -1])) if (p > -1).any() else 0.0,
                "ap50": float(np.mean(p50)) if len(p50) else 0.0}

    out = figures(0)
    out["by_size"] = [figures(i + 1) for i in range(len(SIZE_BINS))] if by_size else None
    return out


def rle(mask: np.ndarray) -> dict[str, Any]:
    """A bool mask as pycocotools' compressed RLE (bytes counts, for ``loadRes``)."""
    from pycocotools import mask as mask_utils

    encoded = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    return {"size": list(encoded["size"]), "counts": encoded["counts"]}


def xywh(box_xyxy: np.ndarray) -> list[float]:
    x0, y0, x1, y1 = (float(v) for v in box_xyxy)
    return [x0, y0, max(0.0, x1 - x0), max(0.0, y1 - y0)]
