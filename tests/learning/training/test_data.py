"""The training data (harvest_bt.learning.training.data): the in-memory chunk gathering gives LeRobot's
items; the augmentation moves every image of an item together."""

from __future__ import annotations

import torch

from harvest_bt.learning.training.data import ChunkedFrames, open_dataset
from harvest_bt.learning.training.factory import make_config
from harvest_bt.policy.features import IMAGE_KEY, MASK_KEY, STATE_KEY

from tiny_lerobot import REPO, dataset, meta  # noqa: F401  (dataset, meta: fixtures)


def test_chunked_frames_are_lerobots_items(dataset, meta):
    """The in-memory chunk gathering gives exactly LeRobot's items (values, padding, episode ends)."""
    cfg = make_config("hp-act", meta)
    fast = open_dataset(REPO, dataset, cfg)
    slow = open_dataset(REPO, dataset, cfg, fast_chunks=False)
    assert isinstance(fast, ChunkedFrames) and len(fast) == len(slow) == 90
    for i in (0, 17, 29, 30, 59, 89):
        a, b = fast[i], slow[i]
        assert set(a) == set(b)
        for k in a:
            if isinstance(a[k], torch.Tensor):
                assert torch.equal(a[k], b[k]), (i, k)
            else:
                assert a[k] == b[k], (i, k)
    assert fast[89]["action_is_pad"][1:].all() and not fast[0]["action_is_pad"][:30].any()



def test_augmentation_moves_rgb_and_mask_together_and_leaves_the_mask_colours():
    """One draw of the random parameters for every image of an item: under a shift the mask moves
    with the RGB frame; a colour jitter changes the RGB frame only."""
    from types import SimpleNamespace

    from torchvision.transforms import v2

    image = torch.zeros(3, 48, 64, dtype=torch.uint8)
    image[:, 20:30, 25:40] = 200
    item = {IMAGE_KEY: image.clone(), MASK_KEY: image.clone(), STATE_KEY: torch.ones(7)}
    shift = SimpleNamespace(image_transforms=v2.RandomAffine(degrees=0.0, translate=(0.2, 0.2)))
    torch.manual_seed(3)
    ChunkedFrames._augment(shift, item)
    assert not torch.equal(item[IMAGE_KEY], image)
    assert torch.equal(item[IMAGE_KEY], item[MASK_KEY])
    assert type(item[MASK_KEY]) is torch.Tensor and torch.equal(item[STATE_KEY], torch.ones(7))

    item = {IMAGE_KEY: image.clone(), MASK_KEY: image.clone()}
    ChunkedFrames._augment(SimpleNamespace(image_transforms=v2.ColorJitter(brightness=(0.5, 0.5))), item)
    assert int(item[IMAGE_KEY].max()) == 100 and torch.equal(item[MASK_KEY], image)
