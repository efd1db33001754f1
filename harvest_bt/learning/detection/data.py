"""A COCO dataset (:mod:`.coco`) as torchvision detection targets, in a seeded order that a resumed
run repeats exactly (docs/design.md §12).

Per image: the RGB as float 3×H×W in [0, 1]; per fruit its mask, its box and its keypoint. The box
is the mask's tight box grown to contain the harvest point with a 2 px margin: torchvision ignores a
keypoint outside its ground-truth box, and a harvest point hidden behind a leaf (visibility 1) often
lies outside the visible mask's box. Keypoints go in torchvision's continuous convention
(:data:`~harvest_bt.detection.inference.PIXEL_CENTRE`); an unlabelled one (visibility 0, or a
fruit kept for the mask loss only) has visibility 0 and trains nothing. Crowd annotations and empty
masks are left out. Augmentation: a horizontal flip (a mirrored canopy is a canopy; the harvest
point stays below the equator), drawn per (step, sample) from the run's seed.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from harvest_bt.detection.inference import PIXEL_CENTRE, image_tensor

from .coco import CocoError, CocoImage, CocoSet

#: margin (px) kept around the harvest point when a box is grown to contain it
KEYPOINT_MARGIN = 2.0


def read_rgb(image: CocoImage) -> np.ndarray:
    """The frame's RGB (uint8 H×W×3); a missing or unreadable file, or one of another size than the
    COCO file says, is a one-line CocoError."""
    import cv2

    bgr = cv2.imread(str(image.path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise CocoError(f"{image.path}: missing or not an image")
    if bgr.shape[:2] != (image.height, image.width):
        raise CocoError(f"{image.path}: {bgr.shape[1]}×{bgr.shape[0]} px, the COCO file says {image.width}×{image.height}")
    return np.ascontiguousarray(bgr[..., ::-1])


def target_of(image: CocoImage, flip: bool = False) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(RGB, target arrays: boxes N×4 (x0, y0, x1, y1), masks N×H×W uint8, keypoints N×1×3) of one image."""
    rgb = read_rgb(image)
    h, w = image.height, image.width
    boxes, masks, keypoints = [], [], []
    for ann in image.annotations:
        if ann.extra.get("iscrowd"):
            continue
        mask = ann.mask(h, w)
        if not mask.any():
            continue
        rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
        box = [float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1)]
        kp = [0.0, 0.0, 0.0]
        if ann.keypoint is not None and ann.keypoint[2] > 0:
            u, v = ann.keypoint[0] + PIXEL_CENTRE, ann.keypoint[1] + PIXEL_CENTRE
            if 0.0 <= u < w and 0.0 <= v < h:
                kp = [u, v, float(ann.keypoint[2])]
                box = [max(0.0, min(box[0], u - KEYPOINT_MARGIN)), max(0.0, min(box[1], v - KEYPOINT_MARGIN)),
                       min(float(w), max(box[2], u + KEYPOINT_MARGIN)), min(float(h), max(box[3], v + KEYPOINT_MARGIN))]
        boxes.append(box)
        masks.append(mask)
        keypoints.append([kp])
    boxes_a = np.asarray(boxes, np.float32).reshape(-1, 4)
    masks_a = np.asarray(masks, np.uint8).reshape(-1, h, w)
    kps_a = np.asarray(keypoints, np.float32).reshape(-1, 1, 3)
    if flip:
        rgb = rgb[:, ::-1].copy()
        masks_a = masks_a[:, :, ::-1].copy()
        boxes_a = np.stack([w - boxes_a[:, 2], boxes_a[:, 1], w - boxes_a[:, 0], boxes_a[:, 3]], axis=1).reshape(-1, 4)
        labelled = kps_a[:, 0, 2] > 0
        kps_a[labelled, 0, 0] = w - kps_a[labelled, 0, 0]
    return rgb, {"boxes": boxes_a, "masks": masks_a, "keypoints": kps_a}


def to_torch(rgb: np.ndarray, target: dict[str, np.ndarray]):
    """Image tensor and torchvision target dict (labels all 1: fruit)."""
    import torch

    n = len(target["boxes"])
    return image_tensor(rgb), {"boxes": torch.from_numpy(target["boxes"]), "labels": torch.ones(n, dtype=torch.int64),
                               "masks": torch.from_numpy(target["masks"]), "keypoints": torch.from_numpy(target["keypoints"])}


@dataclass
class BatchOrder:
    """Which images make batch ``step`` of a run: each epoch a permutation seeded by (seed, epoch),
    batches taken in turn across epoch boundaries; flips drawn per (seed, step, slot). Data-parallel
    over ``processes``, a step's batch is ``batch_size × processes`` images and process ``rank`` takes
    its own ``batch_size`` of them (one process: the whole batch)."""

    n_images: int
    batch_size: int
    seed: int
    flip: bool = True
    processes: int = 1
    rank: int = 0

    def batch(self, step: int) -> list[tuple[int, bool]]:
        """(image index, flipped) of each sample of this process's share of batch ``step`` (0-based)."""
        out = []
        total = self.batch_size * self.processes
        start = step * total
        flips = np.random.default_rng([self.seed, step, 0xF11B]).random(total) < 0.5
        for slot in range(self.rank * self.batch_size, (self.rank + 1) * self.batch_size):
            epoch, pos = divmod(start + slot, self.n_images)
            order = np.random.default_rng([self.seed, epoch, 0x0DE7]).permutation(self.n_images)
            out.append((int(order[pos]), bool(self.flip and flips[slot])))
        return out


def load_batch(data: CocoSet, order: BatchOrder, step: int) -> tuple[list, list]:
    """Batch ``step``: (images, targets) as torchvision takes them."""
    images, targets = [], []
    for index, flip in order.batch(step):
        image, target = to_torch(*target_of(data.images[index], flip))
        images.append(image)
        targets.append(target)
    return images, targets


def batches(data: CocoSet, order: BatchOrder, first_step: int) -> Iterator[tuple[list, list]]:
    """Batches from ``first_step`` on. The next batch is read in a thread while the current one
    trains (image decoding and RLE masks release the GIL), on the core the network's single-threaded
    parts (RoIAlign) leave idle; the batches are the same as read one after another."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="detector-data") as pool:
        pending = pool.submit(load_batch, data, order, first_step)
        step = first_step
        while True:
            batch = pending.result()
            step += 1
            pending = pool.submit(load_batch, data, order, step)
            yield batch
