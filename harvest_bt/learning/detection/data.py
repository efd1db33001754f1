"""COCO datasets (:mod:`.coco`) as torchvision detection targets, in a seeded order that a resumed
run repeats exactly, rendered and real frames mixed at a set ratio (docs/design.md §12).

Per image: the RGB as float 3×H×W in [0, 1]; per fruit its mask, its box, its keypoint and
``has_mask``. A fruit labelled with a mask has the mask's tight box; one labelled with a box only
(:attr:`~.coco.CocoAnnotation.has_mask` False) has its label's box, clipped to the image, a zero
mask as a placeholder and ``has_mask`` False, so that the RoI heads train no mask on it
(:mod:`harvest_bt.detection.partial_labels`). Either box is grown to contain the harvest point with
a 2 px margin: torchvision ignores a keypoint outside its ground-truth box, and a harvest point
hidden behind a leaf (visibility 1) often lies outside the visible mask's box. Keypoints go in
torchvision's continuous convention (:data:`~harvest_bt.detection.inference.PIXEL_CENTRE`); an
unlabelled one (visibility 0, or a fruit labelled without one) has visibility 0 and trains nothing.
Empty masks and boxes thinner than :data:`MIN_BOX_SIDE` in the frame are left out. Crowd
annotations are left out too: torchvision's samplers have no "ignore" label, so a crowd region's
proposals train as background, which is wrong only where a file marks fruit as crowd
(render-frames never does).

Rendered frames are taken at their own pixels (the network's transform resizes them, as it does
the camera's frames). A real photograph (:class:`RealFrames`) is first fitted into the network's
frame by the letterbox ``eval-detector`` fits it with (:func:`~.fitting.views`, the same geometry
and PAD_GREY), and its labels mapped with that view's scale and offset, so training sees real
frames as evaluation and the detector's users do.

Augmentation: a horizontal flip (a mirrored canopy is a canopy; the harvest point stays below the
equator), drawn per (seed, step, slot); for real frames also a scale jitter: the photograph
letterboxed into the frame scaled by a zoom drawn from [1 − j, 1 + j] and that canvas placed at a
drawn position in the frame, cropped (zoom > 1; fruits cut off are clipped or dropped, harvest
points cut off become unlabelled) or padded with PAD_GREY (zoom < 1). Real photographs come at
every size, so their fruits' size in the frame is worth varying; rendered frames all have the
camera's.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from harvest_bt.detection.inference import PIXEL_CENTRE, image_tensor

from .coco import CocoError, CocoImage
from .fitting import PAD_GREY, Fit, View, views

#: margin (px) kept around the harvest point when a box is grown to contain it
KEYPOINT_MARGIN = 2.0
#: the shortest side (px, in the frame trained on) a fruit's box keeps after clipping: a thinner
#: one (a box-only label cut by the border or a crop) is left out
MIN_BOX_SIDE = 1.0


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
    """(RGB, target arrays: boxes N×4 (x0, y0, x1, y1), masks N×H×W uint8 (zeros for a box-only
    fruit), keypoints N×1×3, has_mask N bool) of one image at its own pixels (module doc)."""
    rgb = read_rgb(image)
    return _targets(image, View(rgb, (1.0, 1.0), (0.0, 0.0), image.width, image.height), flip)


def real_target_of(image: CocoImage, frame: tuple[int, int], flip: bool = False, zoom: float = 1.0,
                   place: tuple[float, float] = (0.5, 0.5)) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """:func:`target_of` for a real photograph fitted into ``frame`` (width, height) by
    :func:`fit_view`: the RGB is frame-sized and every label is in the frame's pixels."""
    return _targets(image, fit_view(read_rgb(image), frame, zoom, place), flip)


def fit_view(rgb: np.ndarray, frame: tuple[int, int], zoom: float = 1.0,
             place: tuple[float, float] = (0.5, 0.5)) -> View:
    """Photograph ``rgb`` letterboxed into ``frame`` (width, height) as ``eval-detector`` fits it
    (:func:`~.fitting.views`); with ``zoom`` ≠ 1 letterboxed into the frame scaled by ``zoom``
    (each side at least 32 px) and that canvas put in the frame with ``place`` (per axis, 0 to 1)
    of the difference in size before it: cropped where larger, padded with PAD_GREY where smaller."""
    fw, fh = frame
    zw, zh = max(32, round(fw * zoom)), max(32, round(fh * zoom))
    view = views(rgb, Fit("letterbox", (zw, zh)))[0]
    if (zw, zh) == (fw, fh):
        return view
    dx, dy = round(place[0] * (fw - zw)), round(place[1] * (fh - zh))
    canvas = np.full((fh, fw, 3), PAD_GREY, np.uint8)
    x0, y0, x1, y1 = max(0, dx), max(0, dy), min(fw, dx + zw), min(fh, dy + zh)
    canvas[y0:y1, x0:x1] = view.rgb[y0 - dy:y1 - dy, x0 - dx:x1 - dx]
    return View(canvas, view.scale, (view.offset[0] + dx, view.offset[1] + dy), view.width, view.height)


def _warp_mask(mask: np.ndarray, view: View, size: tuple[int, int]) -> np.ndarray:
    """A photo-sized bool mask in the view's ``size`` (width, height) frame, nearest-neighbour:
    frame pixel i takes the photo pixel whose centre maps to it, i = (p + ½)·s + o − ½."""
    import cv2

    (sx, sy), (ox, oy) = view.scale, view.offset
    matrix = np.float32([[sx, 0.0, ox + 0.5 * sx - 0.5], [0.0, sy, oy + 0.5 * sy - 0.5]])
    return cv2.warpAffine(mask.astype(np.uint8), matrix, size, flags=cv2.INTER_NEAREST, borderValue=0).astype(bool)


def _targets(image: CocoImage, view: View, flip: bool) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The target arrays of ``image``'s labels in ``view``'s frame (frame = photo × scale + offset,
    continuous coordinates), flipped when ``flip``."""
    h, w = image.height, image.width
    fh, fw = view.rgb.shape[:2]
    (sx, sy), (ox, oy) = view.scale, view.offset
    identity = (sx, sy, ox, oy, fw, fh) == (1.0, 1.0, 0.0, 0.0, w, h)
    boxes, masks, keypoints, has_mask = [], [], [], []
    for ann in image.annotations:
        if ann.is_crowd:
            continue
        if ann.has_mask:
            mask = ann.mask(h, w)
            if not identity:
                mask = _warp_mask(mask, view, (fw, fh))
            if not mask.any():
                continue
            rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
            box = [float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1)]
        else:
            x, y, bw, bh = ann.box(h, w)
            x0, y0, x1, y1 = max(0.0, x), max(0.0, y), min(float(w), x + bw), min(float(h), y + bh)  # in the photo
            box = [max(0.0, x0 * sx + ox), max(0.0, y0 * sy + oy), min(float(fw), x1 * sx + ox), min(float(fh), y1 * sy + oy)]
            if box[2] - box[0] < MIN_BOX_SIDE or box[3] - box[1] < MIN_BOX_SIDE:
                continue  # outside the photo or the frame, or a sliver of it
            mask = np.zeros((fh, fw), bool)
        kp = [0.0, 0.0, 0.0]
        if ann.keypoint is not None and ann.keypoint[2] > 0:
            u, v = ann.keypoint[0] + PIXEL_CENTRE, ann.keypoint[1] + PIXEL_CENTRE
            fu, fv = u * sx + ox, v * sy + oy
            if 0.0 <= u < w and 0.0 <= v < h and 0.0 <= fu < fw and 0.0 <= fv < fh:
                kp = [fu, fv, float(ann.keypoint[2])]
                box = [max(0.0, min(box[0], fu - KEYPOINT_MARGIN)), max(0.0, min(box[1], fv - KEYPOINT_MARGIN)),
                       min(float(fw), max(box[2], fu + KEYPOINT_MARGIN)), min(float(fh), max(box[3], fv + KEYPOINT_MARGIN))]
        boxes.append(box)
        masks.append(mask)
        keypoints.append([kp])
        has_mask.append(ann.has_mask)
    rgb = view.rgb
    boxes_a = np.asarray(boxes, np.float32).reshape(-1, 4)
    masks_a = np.asarray(masks, np.uint8).reshape(-1, fh, fw)
    kps_a = np.asarray(keypoints, np.float32).reshape(-1, 1, 3)
    if flip:
        rgb = rgb[:, ::-1].copy()
        masks_a = masks_a[:, :, ::-1].copy()
        boxes_a = np.stack([fw - boxes_a[:, 2], boxes_a[:, 1], fw - boxes_a[:, 0], boxes_a[:, 3]], axis=1).reshape(-1, 4)
        labelled = kps_a[:, 0, 2] > 0
        kps_a[labelled, 0, 0] = fw - kps_a[labelled, 0, 0]
    return rgb, {"boxes": boxes_a, "masks": masks_a, "keypoints": kps_a, "has_mask": np.asarray(has_mask, bool)}


def to_torch(rgb: np.ndarray, target: dict[str, np.ndarray]):
    """Image tensor and torchvision target dict (labels all 1: fruit; ``has_mask`` for
    :class:`~harvest_bt.detection.partial_labels.PartialLabelRoIHeads`)."""
    import torch

    n = len(target["boxes"])
    return image_tensor(rgb), {"boxes": torch.from_numpy(target["boxes"]), "labels": torch.ones(n, dtype=torch.int64),
                               "masks": torch.from_numpy(target["masks"]), "keypoints": torch.from_numpy(target["keypoints"]),
                               "has_mask": torch.from_numpy(target["has_mask"])}


@dataclass
class BatchOrder:
    """Which frames make batch ``step`` of a run, as indices into the pool of the ``n_images``
    rendered frames followed by the ``real_images`` real ones; everything a function of (seed, step,
    slot), so a resumed run repeats an unbroken one.

    Of the run's samples, the share ``real_ratio`` is real: the first k samples hold
    floor(k × ratio) real ones (the ratio read as the fraction it was written as, e.g. 0.3 = 3/10),
    so each step's batch has that share to within one sample and the run has it exactly; which
    slots of a step take them is a permutation seeded by (seed, step). Each source is read in its
    own epochs, each a permutation seeded by (seed, epoch), taken in turn across epoch boundaries
    (with no real frames this is the order of a rendered-only run, as it always was). Flips, and
    the other augmentation draws (:meth:`draws`), per (seed, step, slot). Data-parallel over
    ``processes``, a step's batch is ``batch_size × processes`` samples and process ``rank`` takes
    its own ``batch_size`` of them (one process: the whole batch)."""

    n_images: int
    batch_size: int
    seed: int
    flip: bool = True
    processes: int = 1
    rank: int = 0
    real_images: int = 0
    real_ratio: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.real_ratio <= 1.0:
            raise ValueError(f"real_ratio must lie in [0, 1], got {self.real_ratio}")
        if self.real_ratio > 0 and self.real_images < 1:
            raise ValueError(f"real_ratio {self.real_ratio} needs real frames, and there are none")
        if self.real_ratio < 1 and self.n_images < 1:
            raise ValueError(f"real_ratio {self.real_ratio} below 1 needs rendered frames, and there are none")

    def real_before(self, sample: int) -> int:
        """How many of the run's first ``sample`` samples are real: floor(sample × ratio), exactly."""
        return math.floor(Fraction(self.real_ratio).limit_denominator(1_000_000) * sample)

    def batch(self, step: int) -> list[tuple[int, bool]]:
        """(pool index, flipped) of each sample of this process's share of batch ``step`` (0-based)."""
        total = self.batch_size * self.processes
        start = step * total
        real_before = self.real_before(start)
        n_real = self.real_before(start + total) - real_before
        real_slots = np.zeros(total, bool)
        real_slots[np.random.default_rng([self.seed, step, 0x5EA1]).permutation(total)[:n_real]] = True
        # the k-th sample of a source in this step is that source's (samples before this step + k)-th
        nth = np.where(real_slots, real_before + np.cumsum(real_slots) - 1,
                       start - real_before + np.cumsum(~real_slots) - 1)
        flips = np.random.default_rng([self.seed, step, 0xF11B]).random(total) < 0.5
        out = []
        for slot in range(self.rank * self.batch_size, (self.rank + 1) * self.batch_size):
            if real_slots[slot]:
                index = self.n_images + self._draw(int(nth[slot]), self.real_images, 0x4EA1)
            else:
                index = self._draw(int(nth[slot]), self.n_images, 0x0DE7)
            out.append((index, bool(self.flip and flips[slot])))
        return out

    def draws(self, step: int, k: int) -> np.random.Generator:
        """The augmentation draws (beyond the flip) of this process's ``k``-th sample of batch
        ``step``: a generator seeded by (seed, step, slot)."""
        return np.random.default_rng([self.seed, step, self.rank * self.batch_size + k, 0x5CA1])

    def _draw(self, k: int, n: int, stream: int) -> int:
        """The k-th sample of a source of ``n`` frames: its epochs are permutations seeded by (seed, epoch)."""
        epoch, pos = divmod(k, n)
        return int(np.random.default_rng([self.seed, epoch, stream]).permutation(n)[pos])


@dataclass(frozen=True)
class RealFrames:
    """A run's real photographs and how each is put into the network's ``frame`` (width, height):
    letterboxed as ``eval-detector`` fits it, zoomed by a factor drawn from [1 − scale_jitter,
    1 + scale_jitter] and placed at a drawn position (module doc)."""

    images: Sequence[CocoImage]
    frame: tuple[int, int]
    scale_jitter: float = 0.0

    def sample(self, k: int, flip: bool, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Photograph ``k`` as a training sample, its zoom and place drawn from ``rng``."""
        zoom_draw, place_x, place_y = rng.random(3)
        zoom = 1.0 + self.scale_jitter * (2.0 * zoom_draw - 1.0)
        return real_target_of(self.images[k], self.frame, flip, zoom, (place_x, place_y))


def load_batch(rendered: Sequence[CocoImage], order: BatchOrder, step: int,
               real: RealFrames | None = None) -> tuple[list, list]:
    """Batch ``step``: (images, targets) as torchvision takes them, from the ``rendered`` frames and
    the ``real`` ones (:class:`BatchOrder`'s pool indices ``n_images`` on)."""
    images, targets = [], []
    for k, (index, flip) in enumerate(order.batch(step)):
        if index < order.n_images:
            sample = target_of(rendered[index], flip)
        else:
            sample = real.sample(index - order.n_images, flip, order.draws(step, k))
        image, target = to_torch(*sample)
        images.append(image)
        targets.append(target)
    return images, targets


def batches(rendered: Sequence[CocoImage], order: BatchOrder, first_step: int,
            real: RealFrames | None = None) -> Iterator[tuple[list, list]]:
    """Batches from ``first_step`` on. The next batch is read in a thread while the current one
    trains (image decoding and RLE masks release the GIL), on the core the network's single-threaded
    parts (RoIAlign) leave idle; the batches are the same as read one after another."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="detector-data") as reader:
        pending = reader.submit(load_batch, rendered, order, first_step, real)
        step = first_step
        while True:
            batch = pending.result()
            step += 1
            pending = reader.submit(load_batch, rendered, order, step, real)
            yield batch
