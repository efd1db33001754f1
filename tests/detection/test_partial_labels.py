"""Partial-label RoI heads: box-only fruits train the box and class heads but no mask (the mask loss
is torchvision's over the masked fruits alone), a fruit without a harvest point adds no keypoint
loss, the losses equal torchvision's when every fruit has a mask, the mirrored signature is the
installed one, the state-dict keys are torchvision's, and the shipped checkpoint loads and infers
exactly as through torchvision's own heads."""

from __future__ import annotations

import inspect

import numpy as np
import torch
import torchvision.models.detection.roi_heads as tv_roi_heads
from torchvision.models.detection.roi_heads import RoIHeads, maskrcnn_loss

from harvest_bt.detection.model import build_model
from harvest_bt.detection.partial_labels import PartialLabelRoIHeads
from tiny_detector import TINY, H, W, disc


def _target(centres, has_mask, keypoints=True):
    """Discs of radius 10 at ``centres``; ``has_mask`` per fruit (False: a zero placeholder)."""
    masks, boxes, kps = [], [], []
    for (u, v), flag in zip(centres, has_mask):
        m = disc((u, v), 10.0)
        masks.append(m if flag else np.zeros_like(m))
        boxes.append([u - 10, v - 10, u + 11, v + 11])
        kps.append([[u + 0.5, v + 5.5, 2.0 if keypoints else 0.0]])
    return {"boxes": torch.tensor(boxes, dtype=torch.float32), "labels": torch.ones(len(centres), dtype=torch.int64),
            "masks": torch.from_numpy(np.asarray(masks, np.uint8)), "keypoints": torch.tensor(kps),
            "has_mask": torch.tensor(has_mask)}


def _images():
    g = torch.Generator().manual_seed(3)
    return [torch.rand(3, H, W, generator=g), torch.rand(3, H, W, generator=g)]


def _losses(model, images, targets, seed=0):
    torch.manual_seed(seed)  # the RoI sampler's draw
    return model(images, targets)


def _torchvisions(model, images, targets, seed=0):
    """The losses of torchvision's own ``RoIHeads.forward`` on the same modules and draws."""
    model.roi_heads.__class__ = RoIHeads
    try:
        return _losses(model, images, targets, seed)
    finally:
        model.roi_heads.__class__ = PartialLabelRoIHeads


def _grads(module):
    return [p.grad for p in module.parameters()]


def test_the_mirrored_forward_is_torchvisions():
    """Fails when torchvision's RoIHeads.forward changes under us (the training branch mirrors it)."""
    params = list(inspect.signature(RoIHeads.forward).parameters)
    assert params == ["self", "features", "proposals", "image_shapes", "targets"]
    assert list(inspect.signature(PartialLabelRoIHeads.forward).parameters) == params
    for name in ("select_training_samples", "has_mask", "has_keypoint"):
        assert getattr(PartialLabelRoIHeads, name) is getattr(RoIHeads, name)


def test_like_keeps_every_setting_and_module():
    model = build_model(TINY)
    heads = model.roi_heads
    assert type(heads) is PartialLabelRoIHeads
    plain = RoIHeads(heads.box_roi_pool, heads.box_head, heads.box_predictor, 0.5, 0.5, 16, 0.25, None, 0.05, 0.5, 5)
    again = PartialLabelRoIHeads.like(plain)
    assert set(vars(again)) == set(vars(plain))
    for name in ("proposal_matcher", "fg_bg_sampler", "box_coder"):
        assert vars(getattr(again, name)) == vars(getattr(plain, name)), name
    for name in ("score_thresh", "nms_thresh", "detections_per_img"):
        assert getattr(again, name) == getattr(plain, name)
    assert dict(again.named_modules()).keys() == dict(plain.named_modules()).keys()


def test_with_every_fruit_masked_the_losses_are_torchvisions():
    torch.manual_seed(0)
    model = build_model(TINY).train()
    images, targets = _images(), [_target([(20, 20), (55, 35)], [True, True]), _target([(40, 30)], [True])]
    ours = _losses(model, images, targets)
    theirs = _torchvisions(model, images, targets)
    assert ours.keys() == theirs.keys()
    for k in ours:
        assert torch.equal(ours[k], theirs[k]), k


def test_in_a_mixed_batch_the_mask_loss_is_torchvisions_over_the_masked_fruits(monkeypatch):
    """Images with masks, with a box-only fruit beside a masked one, and box-only alone: the mask loss
    is torchvision's ``maskrcnn_loss`` over just the positive proposals matched to a masked fruit,
    with torchvision's own forward giving the proposals, matches and mask logits (same draws)."""
    torch.manual_seed(0)
    model = build_model(TINY).train()
    images = _images() + [torch.rand(3, H, W, generator=torch.Generator().manual_seed(9))]
    mixed = [_target([(20, 20), (55, 35)], [True, True]), _target([(20, 20), (55, 35)], [True, False]),
             _target([(40, 30)], [False])]
    ours = _losses(model, images, mixed)
    seen = {}

    def spy(mask_logits, proposals, gt_masks, gt_labels, matched):
        seen.update(logits=mask_logits, proposals=proposals, matched=matched)
        return maskrcnn_loss(mask_logits, proposals, gt_masks, gt_labels, matched)

    monkeypatch.setattr(tv_roi_heads, "maskrcnn_loss", spy)
    theirs = _torchvisions(model, images, mixed)
    for k in ("loss_classifier", "loss_box_reg", "loss_keypoint", "loss_objectness", "loss_rpn_box_reg"):
        assert torch.equal(ours[k], theirs[k]), k  # the same draws: everything but the mask loss is torchvision's
    keep = [t["has_mask"][m] for t, m in zip(mixed, seen["matched"])]
    assert sum(int(k.sum()) for k in keep) > 0 and sum(int((~k).sum()) for k in keep) > 0  # both kinds matched
    rows = torch.cat(keep)  # torchvision's logits are per proposal, images in turn
    expected = maskrcnn_loss(seen["logits"][rows], [p[k] for p, k in zip(seen["proposals"], keep)],
                             [t["masks"] for t in mixed], [t["labels"] for t in mixed],
                             [m[k] for m, k in zip(seen["matched"], keep)])
    assert torch.allclose(ours["loss_mask"], expected, rtol=1e-5, atol=1e-7)
    assert not torch.allclose(theirs["loss_mask"], expected)  # torchvision's own counts the placeholders


def test_box_only_fruits_train_no_mask_in_a_mixed_batch():
    """One image with masks, one with a box-only fruit beside a masked one, one box-only alone: the mask
    loss is the loss over the masked fruits alone; the box, class and RPN losses see every fruit."""
    torch.manual_seed(0)
    model = build_model(TINY).train()
    images = _images() + [torch.rand(3, H, W, generator=torch.Generator().manual_seed(9))]
    mixed = [_target([(20, 20), (55, 35)], [True, True]), _target([(20, 20), (55, 35)], [True, False]),
             _target([(40, 30)], [False])]
    losses = _losses(model, images, mixed)
    assert set(losses) >= {"loss_classifier", "loss_box_reg", "loss_objectness", "loss_rpn_box_reg", "loss_mask",
                           "loss_keypoint"}
    assert all(torch.isfinite(v) for v in losses.values())
    # the placeholder (an empty mask) would pull the mask loss; flagged box-only it does not count:
    # filling the placeholders with anything at all leaves every loss the same
    filled = [dict(t) for t in mixed]
    for t in filled:
        t["masks"] = t["masks"].clone()
        t["masks"][~t["has_mask"]] = 1
    again = _losses(model, images, filled)
    for k in losses:
        assert torch.equal(losses[k], again[k]), k
    # and unflagged, the placeholders do count
    unflagged = [{k: v for k, v in t.items() if k != "has_mask"} for t in mixed]
    assert not torch.equal(_losses(model, images, unflagged)["loss_mask"], losses["loss_mask"])


def test_a_box_only_image_trains_the_box_and_class_heads_and_no_mask():
    """Box-only fruits without harvest points: the mask and keypoint losses are zero and stay in the
    graph (DDP needs every parameter's gradient), the mask head's gradient is zero, and the box
    regression, classifier and RPN have gradient."""
    torch.manual_seed(0)
    model = build_model(TINY).train()
    images = _images()[:1]
    targets = [_target([(20, 20), (55, 35)], [False, False], keypoints=False)]
    losses = _losses(model, images, targets)
    assert float(losses["loss_mask"].detach()) == 0.0 and float(losses["loss_keypoint"].detach()) == 0.0
    assert float(losses["loss_classifier"].detach()) > 0 and float(losses["loss_box_reg"].detach()) > 0
    model.zero_grad()
    sum(losses.values()).backward()
    heads = model.roi_heads
    mask = _grads(heads.mask_head) + _grads(heads.mask_predictor)
    assert all(g is not None and float(g.abs().sum()) == 0.0 for g in mask)
    for name, module in (("cls_score", heads.box_predictor.cls_score), ("bbox_pred", heads.box_predictor.bbox_pred),
                         ("box_head", heads.box_head), ("rpn", model.rpn)):
        assert any(g is not None and float(g.abs().sum()) > 0 for g in _grads(module)), name


def test_a_fruit_without_a_harvest_point_adds_no_keypoint_loss():
    """Visibility 0 leaves a fruit out of the keypoint loss: where its point is written makes no
    difference, whereas the same fruit labelled (visibility 2) does."""
    torch.manual_seed(0)
    model = build_model(TINY).train()
    images = _images()
    targets = [_target([(20, 20), (55, 35)], [True, False]), _target([(40, 30)], [True])]
    targets[0]["keypoints"][1, 0, 2] = 0.0
    losses = _losses(model, images, targets)
    moved = [dict(t) for t in targets]
    moved[0]["keypoints"] = targets[0]["keypoints"].clone()
    moved[0]["keypoints"][1, 0, :2] = torch.tensor([50.0, 30.0])
    assert torch.equal(_losses(model, images, moved)["loss_keypoint"], losses["loss_keypoint"])
    moved[0]["keypoints"][1, 0, 2] = 2.0
    assert not torch.equal(_losses(model, images, moved)["loss_keypoint"], losses["loss_keypoint"])


def test_the_state_dict_is_torchvisions(monkeypatch):
    """The same keys and shapes as the model built with torchvision's own RoIHeads."""
    torch.manual_seed(0)
    ours = build_model(TINY).state_dict()
    monkeypatch.setattr(PartialLabelRoIHeads, "like", classmethod(lambda cls, heads: heads))
    plain = build_model(TINY)
    assert type(plain.roi_heads) is RoIHeads
    theirs = plain.state_dict()
    assert list(ours) == list(theirs)
    assert all(ours[k].shape == theirs[k].shape for k in ours)


def test_inference_is_torchvisions():
    torch.manual_seed(0)
    model = build_model(TINY).eval()
    model.roi_heads.box_predictor.cls_score.bias.data = torch.tensor([0.0, 5.0])  # some detections
    image = [_images()[0]]
    with torch.no_grad():
        ours = model(image)[0]
        model.roi_heads.__class__ = RoIHeads
        theirs = model(image)[0]
    assert len(ours["boxes"]) > 0 and ours.keys() == theirs.keys()
    assert all(torch.equal(ours[k], theirs[k]) for k in ours)


def test_the_shipped_checkpoint_loads_and_infers_as_before():
    """Same state-dict keys as torchvision's heads, and the same outputs on a frame of fruit."""
    from safetensors.torch import load_file

    from harvest_bt.detection.checkpoints import WEIGHTS_FILE, load_detector, resolve_detector
    from harvest_bt.detection.inference import predict

    folder = resolve_detector("shipped:hp-detector")
    model, _, _ = load_detector(folder)
    assert type(model.roi_heads) is PartialLabelRoIHeads
    assert set(model.state_dict()) == set(load_file(str(folder / WEIGHTS_FILE)))
    rgb = np.zeros((480, 640, 3), np.uint8)
    rgb[:] = (60, 110, 50)
    for centre, radius in (((200, 220), 40), ((420, 260), 55)):
        rgb[disc(centre, radius, (480, 640))] = (235, 130, 30)
    ours = predict(model, rgb)
    model.roi_heads.__class__ = RoIHeads
    theirs = predict(model, rgb)
    assert ours and len(ours) == len(theirs)
    for a, b in zip(ours, theirs):
        assert a.confidence == b.confidence and np.array_equal(a.u, b.u) and np.array_equal(a.mask, b.mask)
