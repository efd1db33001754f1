"""Photographs fitted into the camera frame and detections brought back (fitting.py), on
hand-computed cases: letterbox scale and offset, the keypoint's half-pixel convention, masks, tiles
and their merge."""

from __future__ import annotations

import numpy as np
import pytest

from harvest_bt.learning.detection.fitting import PAD_GREY, Fit, detect, views
from harvest_bt.types import Detection


def test_a_square_photo_letterboxed_into_640x480():
    photo = np.full((640, 640, 3), 200, np.uint8)
    (view,) = views(photo, Fit("letterbox", (640, 480)))
    assert view.scale == (0.75, 0.75) and view.offset == (80.0, 0.0)
    assert view.rgb.shape == (480, 640, 3)
    assert (view.rgb[:, :80] == PAD_GREY).all() and (view.rgb[:, 560:] == PAD_GREY).all()
    assert (view.rgb[:, 80:560] == 200).all()
    assert view.box_to_photo(np.array([80.0, 0.0, 560.0, 480.0])) == pytest.approx([0, 0, 640, 640])
    # photo pixel (100, 200) is centred at continuous (100.5, 200.5) → frame (155.375, 150.375),
    # pixel index (154.875, 149.875); and back
    assert view.point_to_photo(np.array([154.875, 149.875])) == pytest.approx([100.0, 200.0])


def test_a_wide_photo_is_padded_above_and_below():
    (view,) = views(np.zeros((500, 1000, 3), np.uint8), Fit("letterbox", (640, 480)))
    assert view.scale == (0.64, 0.64) and view.offset == (0.0, 80.0)
    assert (view.rgb[:80] == PAD_GREY).all() and (view.rgb[400:] == PAD_GREY).all() and (view.rgb[80:400] == 0).all()


def test_a_photo_of_the_frames_size_is_left_as_it_is():
    photo = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    for mode in ("letterbox", "none"):
        (view,) = views(photo, Fit(mode, (640, 480)))
        assert view.rgb is photo and view.scale == (1.0, 1.0) and view.offset == (0.0, 0.0)


def test_a_frame_mask_comes_back_at_the_photos_size():
    (view,) = views(np.zeros((640, 640, 3), np.uint8), Fit("letterbox", (640, 480)))
    mask = np.zeros((480, 640), bool)
    mask[75:150, 155:230] = True  # photo [100, 200) × [200, 300) at scale 0.75, x + 80
    back = view.mask_to_photo(mask)
    assert back.shape == (640, 640)
    rows, cols = np.flatnonzero(back.any(1)), np.flatnonzero(back.any(0))
    assert (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1) == (100, 200, 100, 200)


def test_tiles_cover_the_photo_with_the_overlap_asked_for():
    tiles = views(np.zeros((700, 1000, 3), np.uint8), Fit("tiles", (640, 480), overlap=0.2))
    # x: 1000 px in 640-px tiles at least 128 px shared → origins 0, 360; y: 700 in 480 → 0, 220
    assert sorted(v.offset for v in tiles) == [(-360.0, -220.0), (-360.0, 0.0), (0.0, -220.0), (0.0, 0.0)]
    assert all(v.rgb.shape == (480, 640, 3) and v.scale == (1.0, 1.0) for v in tiles)
    (small,) = views(np.zeros((300, 400, 3), np.uint8), Fit("tiles", (640, 480)))
    assert (small.rgb[300:] == PAD_GREY).all() and (small.rgb[:, 400:] == PAD_GREY).all()


def test_a_fruit_seen_by_two_tiles_is_one_detection_in_the_photos_pixels():
    """A fruit at photo x ∈ [400, 460) lies in both tiles of a 1000×480 photo (origins 0 and 360):
    each tile reports it in its own pixels, and the merge keeps the higher score."""
    fit = Fit("tiles", (640, 480), overlap=0.2)
    photo = np.zeros((480, 1000, 3), np.uint8)
    photo[100:160, 400:460] = 255

    def predict(_model, rgb):
        cols = np.flatnonzero(rgb[:, :, 0].any(0) & (rgb[:, :, 0].max(0) == 255))
        rows = np.flatnonzero((rgb[:, :, 0] == 255).any(1))
        if not len(cols):
            return []
        mask = np.zeros(rgb.shape[:2], bool)
        mask[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1] = True
        box = np.array([cols[0], rows[0], cols[-1] + 1, rows[-1] + 1], float)
        score = 0.9 if cols[0] == 400 else 0.7  # the first tile scores it higher
        return [Detection(mask=mask, u=box[:2] + 10.0, confidence=score, box=box)]

    (det,) = detect(None, photo, fit, predict=predict)
    assert det.confidence == 0.9 and det.box == pytest.approx([400, 100, 460, 160])
    assert det.u == pytest.approx([410.0, 110.0]) and det.mask.shape == (480, 1000) and det.mask.sum() == 3600


@pytest.mark.parametrize("kwargs, needle", [
    ({"mode": "crop"}, "unknown mode"), ({"frame": (640, 10)}, "frame"), ({"overlap": 1.0}, "overlap"),
    ({"merge_iou": 0.0}, "merge IoU")])
def test_bad_fits_are_refused_in_words(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        Fit(**kwargs)


def _white_box_predict(_model, rgb):
    """A stand-in network: the box of the white pixels of a tile, score 0.9 (0.8 when cut by the border)."""
    rows, cols = np.flatnonzero((rgb[:, :, 0] == 255).any(1)), np.flatnonzero((rgb[:, :, 0] == 255).any(0))
    if not len(cols):
        return []
    mask = np.zeros(rgb.shape[:2], bool)
    mask[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1] = True
    box = np.array([cols[0], rows[0], cols[-1] + 1, rows[-1] + 1], float)
    cut = box[2] >= rgb.shape[1] or box[0] <= 0
    return [Detection(mask=mask, u=box[:2] + 10.0, confidence=0.8 if cut else 0.9, box=box)]


def test_a_fruit_cut_by_one_tiles_edge_is_kept_whole_from_the_other():
    """Tiles of a 1000×480 photo start at x = 0 and 360; a fruit at x ∈ [620, 680) is cut by the
    first tile's right edge (a 20-px piece, IoU 0.33 with the whole: NMS would keep both) and whole
    in the second."""
    photo = np.zeros((480, 1000, 3), np.uint8)
    photo[100:160, 620:680] = 255
    (det,) = detect(None, photo, Fit("tiles", (640, 480), overlap=0.2), predict=_white_box_predict)
    assert det.box == pytest.approx([620, 100, 680, 160]) and det.confidence == 0.9


def test_a_fruit_at_the_photos_own_border_is_kept():
    photo = np.zeros((480, 1000, 3), np.uint8)
    photo[100:160, 960:1000] = 255  # cut by the photo, not by a tile
    (det,) = detect(None, photo, Fit("tiles", (640, 480), overlap=0.2), predict=_white_box_predict)
    assert det.box == pytest.approx([960, 100, 1000, 160])
