"""Training targets from COCO records: boxes grown to hold the harvest point, torchvision's keypoint
convention, the flip, images without fruit, and a batch order a resumed run repeats."""

from __future__ import annotations

import numpy as np
import pytest

from harvest_bt.learning.detection.coco import load_coco
from harvest_bt.learning.detection.data import KEYPOINT_MARGIN, BatchOrder, target_of, to_torch
from tiny_detector import H, W, write_dataset


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return load_coco(write_dataset(tmp_path_factory.mktemp("tiny"), n_images=3))


def test_targets_hold_the_harvest_point_in_continuous_pixels(data):
    image = data.images[0]
    rgb, target = target_of(image)
    assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8
    assert target["masks"].shape == (2, H, W) and target["boxes"].shape == (2, 4)
    for ann, box, kp in zip(image.annotations, target["boxes"], target["keypoints"][:, 0]):
        u, v, vis = ann.keypoint
        assert kp[2] == vis and kp[0] == pytest.approx(u + 0.5) and kp[1] == pytest.approx(v + 0.5)
        assert box[0] <= kp[0] - KEYPOINT_MARGIN + 1e-6 or box[0] == 0.0
        assert box[0] < kp[0] < box[2] and box[1] < kp[1] < box[3]
    # the hidden harvest point of the second fruit lies outside its visible disc: its box was grown
    m = target["masks"][1].astype(bool)
    cols = np.flatnonzero(m.any(axis=0))
    assert target["boxes"][1, 2] > cols[-1] + 1


def test_unlabelled_keypoint_trains_nothing(data):
    _, target = target_of(data.images[2])            # its second fruit's point is outside the image
    assert target["keypoints"][1, 0].tolist() == [0.0, 0.0, 0.0]


def test_flip_mirrors_image_mask_box_and_point(data):
    image = data.images[0]
    rgb, t = target_of(image)
    frgb, f = target_of(image, flip=True)
    assert np.array_equal(frgb, rgb[:, ::-1]) and np.array_equal(f["masks"], t["masks"][:, :, ::-1])
    assert np.allclose(f["boxes"][:, [0, 2]], W - t["boxes"][:, [2, 0]])
    assert np.allclose(f["keypoints"][:, 0, 0], W - t["keypoints"][:, 0, 0])
    assert np.allclose(f["keypoints"][:, 0, 1], t["keypoints"][:, 0, 1])


def test_image_without_fruit_gives_empty_targets(data):
    image = data.images[0]
    empty = type(image)(image.id, image.path, image.width, image.height, [], image.extra)
    tensor, target = to_torch(*target_of(empty, flip=True))
    assert tuple(tensor.shape) == (3, H, W) and 0.0 <= float(tensor.min()) and float(tensor.max()) <= 1.0
    assert tuple(target["boxes"].shape) == (0, 4) and tuple(target["keypoints"].shape) == (0, 1, 3)
    assert tuple(target["masks"].shape) == (0, H, W) and target["labels"].numel() == 0


def test_batch_order_is_a_function_of_seed_and_step():
    order = BatchOrder(n_images=7, batch_size=3, seed=4)
    first = [order.batch(s) for s in range(7)]
    assert first == [BatchOrder(7, 3, 4).batch(s) for s in range(7)]
    seen = [i for s in range(7) for i, _ in order.batch(s)]
    for epoch in range(3):  # every epoch visits every image once
        assert sorted(seen[7 * epoch: 7 * epoch + 7]) == list(range(7))
    assert first != [BatchOrder(7, 3, 5).batch(s) for s in range(7)]
    assert not any(flip for s in range(7) for _, flip in BatchOrder(7, 3, 4, flip=False).batch(s))


def test_data_parallel_processes_share_each_batch():
    """Two processes of batch 3 take, between them, exactly the single-process batch of 6 of each step."""
    whole = BatchOrder(n_images=7, batch_size=6, seed=4)
    shares = [BatchOrder(7, 3, 4, processes=2, rank=r) for r in (0, 1)]
    for step in range(5):
        assert shares[0].batch(step) + shares[1].batch(step) == whole.batch(step)
