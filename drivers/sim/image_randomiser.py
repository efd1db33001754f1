"""The image part of render-frames' domain randomisation (docs/design.md §12):
:class:`ImageRandomiser`, once per frame, a function of the frame's seed (:func:`frame_seed`, from
the canopy's layout seed and the view's index), with the image ranges of
:class:`~.randomisation.RandomisationRanges`.

First an optional real background photo (render-frames' ``--backgrounds``) pasted where the render
shows the far background (beyond a drawn depth; feathered edges, so the paste has no seam to learn),
then the photometric part by albumentations (:func:`photometric_pipeline`): exposure, contrast,
gamma, white balance (black-body temperature), hue and saturation, cast shadows and a sun flare,
motion or defocus blur, sensor noise, JPEG. It changes pixels only: masks, boxes and harvest points
stay as rendered.

The per-canopy scene part is :mod:`.scene_draw`; the ranges, their parsing and their record are
:mod:`.randomisation`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .randomisation import RandomisationRanges

_IMAGE_SALT = 0x1A6E


@lru_cache(maxsize=32)
def _load_background(path: str) -> np.ndarray:
    """A background photo as RGB uint8, its long side at most 1600 px (decoded once, kept for reuse)."""
    import cv2

    bgr = cv2.imread(path, cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"--backgrounds: cannot read {path}")
    scale = 1600.0 / max(bgr.shape[:2])
    if scale < 1.0:
        bgr = cv2.resize(bgr, (round(bgr.shape[1] * scale), round(bgr.shape[0] * scale)), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(bgr[..., ::-1])


def photometric_pipeline(r: RandomisationRanges):
    """The albumentations pipeline of the photometric ranges (pixel-level transforms only)."""
    # albumentations asks PyPI for a newer version when first imported (a 2 s timeout): nothing is
    # fetched here
    os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")
    import albumentations as A

    return A.Compose([
        A.RandomShadow(shadow_roi=(0.0, 0.0, 1.0, 1.0), num_shadows_limit=tuple(r.shadows), shadow_dimension=5,
                       shadow_intensity_range=r.shadow_intensity, p=r.p_shadow),
        A.RandomSunFlare(flare_roi=(0.0, 0.0, 1.0, 0.5), src_radius=int(r.sun_flare_radius),
                         num_flare_circles_range=tuple(r.sun_flare_circles), p=r.p_sun_flare),
        A.RandomBrightnessContrast(brightness_limit=r.brightness, contrast_limit=r.contrast, p=r.p_exposure),
        A.RandomGamma(gamma_limit=r.gamma, p=r.p_gamma),
        A.PlanckianJitter(mode="blackbody", temperature_limit=tuple(r.white_balance), p=r.p_white_balance),
        A.HueSaturationValue(hue_shift_limit=r.hue_shift, sat_shift_limit=r.saturation_shift, val_shift_limit=(0, 0),
                             p=r.p_hue),
        A.MotionBlur(blur_limit=tuple(r.motion_blur), p=r.p_motion_blur),
        A.GaussianBlur(blur_limit=0, sigma_limit=r.defocus, p=r.p_defocus),
        A.ISONoise(color_shift=r.iso_colour_shift, intensity=r.iso_intensity, p=r.p_iso_noise),
        A.GaussNoise(std_range=r.noise_std, p=r.p_gauss_noise),
        A.ImageCompression(quality_range=tuple(r.jpeg_quality), p=r.p_jpeg),
    ], seed=0, save_applied_params=True)


def frame_seed(layout_seed: int, view: int) -> int:
    """The seed of the image randomisation of view ``view`` of the canopy with ``layout_seed``."""
    return int(np.random.SeedSequence([int(layout_seed), int(view), _IMAGE_SALT]).generate_state(1, dtype=np.uint32)[0])


class ImageRandomiser:
    """The image part (module doc) with ``ranges`` and the ``backgrounds`` photos: call it on a
    rendered frame (RGB uint8 H×W×3 and its unclipped depth, m) with the frame's seed to get the
    randomised RGB and a record of what was applied (JSON values)."""

    def __init__(self, ranges: RandomisationRanges | None = None, backgrounds: Sequence[Path] = ()) -> None:
        self.ranges = ranges or RandomisationRanges()
        self.backgrounds = [Path(p) for p in backgrounds]
        self._pipeline = photometric_pipeline(self.ranges)

    def __call__(self, rgb: np.ndarray, depth: np.ndarray | None, seed: int) -> tuple[np.ndarray, dict[str, Any]]:
        rng = np.random.default_rng([int(seed), _IMAGE_SALT])
        r, record = self.ranges, {}
        out = rgb
        if self.backgrounds and depth is not None and rng.random() < r.background_share:
            out, record["background"] = self._paste(out, depth, rng)
        # albumentations 2.0's Compose.set_random_seed gives every transform the same seed, so each
        # would draw the same number to decide whether it applies: each gets its own
        self._pipeline.set_random_seed(int(rng.integers(2**31)))
        for transform in self._pipeline.transforms:
            transform.set_random_seed(int(rng.integers(2**31)))
        result = self._pipeline(image=np.ascontiguousarray(out))
        record["photometric"] = {name: _scalars(params) for name, params in result["applied_transforms"]}
        return result["image"], record

    def _paste(self, rgb: np.ndarray, depth: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, Any]]:
        """A background photo behind what is nearer than a drawn depth, the edges feathered."""
        import cv2

        r = self.ranges
        path = self.backgrounds[int(rng.integers(len(self.backgrounds)))]
        photo = _load_background(str(path))
        h, w = rgb.shape[:2]
        zoom = float(rng.uniform(*r.background_zoom))
        scale = zoom * max(h / photo.shape[0], w / photo.shape[1])
        size = (max(w, math.ceil(photo.shape[1] * scale)), max(h, math.ceil(photo.shape[0] * scale)))
        big = cv2.resize(photo, size, interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
        x0, y0 = int(rng.integers(size[0] - w + 1)), int(rng.integers(size[1] - h + 1))
        crop = big[y0:y0 + h, x0:x0 + w]
        if rng.random() < r.background_mirror_share:
            crop = crop[:, ::-1]
        gain = float(rng.uniform(*r.background_gain))
        beyond = float(rng.uniform(*r.background_depth))
        sigma = float(rng.uniform(*r.background_feather))
        alpha = cv2.GaussianBlur((depth > beyond).astype(np.float32), (0, 0), sigma)[..., None]
        mixed = rgb.astype(np.float32) * (1.0 - alpha) + np.clip(crop.astype(np.float32) * gain, 0, 255) * alpha
        record = {"file": path.name, "beyond_m": round(beyond, 3), "feather_px": round(sigma, 2),
                  "zoom": round(zoom, 3), "gain": round(gain, 3), "share": round(float(alpha.mean()), 4)}
        return np.clip(mixed + 0.5, 0, 255).astype(np.uint8), record


def _scalars(params: dict[str, Any]) -> dict[str, Any]:
    """The scalar parameters of one applied albumentations transform, rounded (arrays and shapes left out)."""
    out = {}
    for key, value in params.items():
        if key == "shape" or isinstance(value, np.ndarray):
            continue
        if isinstance(value, (float, np.floating)):
            out[key] = round(float(value), 4)
        elif isinstance(value, (int, np.integer, str, bool)):
            out[key] = value.item() if isinstance(value, np.generic) else value
    return out
