"""The network: torchvision's Mask R-CNN with the one-keypoint branch, forward/backward on a tiny
input, the eq. (4) output contract, and detector checkpoints (save, fp16 copy, load errors)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from harvest_bt.detection.checkpoints import (DetectorCheckpointError, load_detector, resolve_detector,
                                              save_detector, shipped_detectors)
from harvest_bt.detection.inference import PIXEL_CENTRE, expected_keypoints, for_inference, predict, to_detections
from harvest_bt.detection.model import BACKBONES, DetectorConfig, build_model, config_for
from tiny_detector import TINY


def _target():
    masks = torch.zeros(1, 60, 80, dtype=torch.uint8)
    masks[0, 10:30, 10:30] = 1
    return {"boxes": torch.tensor([[10.0, 10.0, 30.0, 31.0]]), "labels": torch.tensor([1]), "masks": masks,
            "keypoints": torch.tensor([[[20.0, 28.0, 2.0]]])}


def test_one_model_carries_mask_and_keypoint_heads_and_learns():
    torch.manual_seed(0)
    model = build_model(TINY)
    assert model.roi_heads.has_mask() and model.roi_heads.has_keypoint()
    model.train()
    images = [torch.rand(3, 60, 80), torch.rand(3, 60, 80)]
    targets = [_target(), _target()]
    losses = model(images, targets)
    assert {"loss_classifier", "loss_box_reg", "loss_mask", "loss_keypoint", "loss_objectness",
            "loss_rpn_box_reg"} <= set(losses)
    total = sum(losses.values())
    total.backward()
    grads = [p.grad for p in model.roi_heads.keypoint_predictor.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads) and any(g.abs().sum() > 0 for g in grads)
    model.eval()
    with torch.no_grad():
        out = model([torch.rand(3, 60, 80)])[0]
    assert set(out) >= {"boxes", "scores", "masks", "keypoints"}
    assert out["keypoints"].shape[1:] == (1, 3) and out["masks"].shape[1:] == (1, 60, 80)


def test_configs_and_backbones():
    assert config_for("resnet50_fpn").keypoint_layers == 8 and config_for("resnet50_fpn").max_size == 640
    assert config_for("mobilenet_v3_large_fpn") == DetectorConfig()
    assert set(BACKBONES) == {"resnet50_fpn", "resnet18_fpn", "mobilenet_v3_large_fpn"}
    with pytest.raises(ValueError, match="unknown detector backbone"):
        DetectorConfig(backbone="vgg")
    assert DetectorConfig.from_dict(TINY.to_dict()) == TINY
    with pytest.raises(ValueError, match="unknown key"):
        DetectorConfig.from_dict({"backbone": "resnet18_fpn", "depth": 3})
    with pytest.raises(ValueError, match="unknown keypoint_decode"):
        DetectorConfig(keypoint_decode="mode")


def test_expected_keypoints_by_hand():
    # a 4x4 map over the box (10, 20)-(50, 60): a cell is 10 px; one sharp peak at row 1, col 2
    maps = torch.full((2, 1, 4, 4), -1e4)
    maps[0, 0, 1, 2] = 0.0
    # two equal peaks, cells (0, 0) and (2, 2): the expectation lies between them, at cell (1, 1)
    maps[1, 0, 0, 0] = maps[1, 0, 2, 2] = 0.0
    boxes = torch.tensor([[10.0, 20.0, 50.0, 60.0], [0.0, 0.0, 8.0, 4.0]])
    xy = expected_keypoints(maps, boxes)
    assert xy.shape == (2, 1, 3)
    assert np.allclose(xy[0, 0].numpy(), [10 + 2.5 * 10, 20 + 1.5 * 10, 1.0])
    assert np.allclose(xy[1, 0].numpy(), [1.5 * 2, 1.5 * 1, 1.0])
    # a flat map: the box's centre
    flat = expected_keypoints(torch.zeros(1, 1, 4, 4), boxes[:1])
    assert np.allclose(flat[0, 0, :2].numpy(), [30.0, 40.0])


def test_predict_decodes_keypoints_from_the_heatmaps_by_the_configured_rule():
    torch.manual_seed(0)
    model = build_model(TINY).eval()
    for p in model.parameters():
        p.data.mul_(0)
    # every proposal scores through: the box branch's fruit logit is raised above the background's
    model.roi_heads.box_predictor.cls_score.bias.data = torch.tensor([0.0, 5.0])
    rgb = np.random.default_rng(0).integers(0, 255, (60, 80, 3), dtype=np.uint8)
    captured = []
    hook = model.roi_heads.keypoint_predictor.register_forward_hook(lambda m, i, o: captured.append(o))
    with torch.inference_mode():
        out = model([torch.from_numpy(rgb).permute(2, 0, 1).float() / 255])[0]
    hook.remove()
    assert len(out["boxes"]) > 0
    assert model.keypoint_decode == "expectation"
    dets = predict(model, rgb)
    want = expected_keypoints(captured[0], out["boxes"])[:, 0, :2].numpy() - PIXEL_CENTRE
    assert np.allclose(sorted(d.u.tolist() for d in dets), sorted(want.tolist()), atol=1e-4)
    model.keypoint_decode = "argmax"  # torchvision's own decoding, untouched
    argmax = out["keypoints"][:, 0, :2].numpy() - PIXEL_CENTRE
    assert np.allclose(sorted(d.u.tolist() for d in predict(model, rgb)), sorted(argmax.tolist()), atol=1e-4)


def test_for_inference_folds_batchnorm_and_keeps_the_outputs():
    import copy

    torch.manual_seed(0)
    model = build_model(TINY).eval()
    norms = [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    assert norms
    for norm in norms:  # trained-looking statistics and affine, so the fold has something to fold
        norm.running_mean.uniform_(-0.5, 0.5)
        norm.running_var.uniform_(0.5, 2.0)
        norm.weight.data.uniform_(0.5, 1.5)
        norm.bias.data.uniform_(-0.2, 0.2)
    model.roi_heads.box_predictor.cls_score.bias.data = torch.tensor([0.0, 5.0])  # some detections
    ready = for_inference(copy.deepcopy(model))
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in ready.modules())
    assert all(m.weight.is_contiguous(memory_format=torch.channels_last)
               for m in ready.modules() if isinstance(m, torch.nn.Conv2d))
    image = torch.rand(1, 3, 64, 80)
    with torch.inference_mode():
        want, got = model.backbone(image), ready.backbone(image)
    assert all(torch.allclose(want[k], got[k], atol=1e-4, rtol=1e-4) for k in want)
    rgb = np.random.default_rng(1).integers(0, 255, (60, 80, 3), dtype=np.uint8)
    before, after = predict(model, rgb), predict(ready, rgb)
    assert before and len(before) == len(after)
    for a, b in zip(before, after):
        assert a.confidence == pytest.approx(b.confidence, abs=1e-4) and np.allclose(a.u, b.u, atol=1e-3)
        assert np.count_nonzero(a.mask != b.mask) <= 2
    stand_in = object()
    assert for_inference(stand_in) is stand_in


def test_outputs_become_detections_in_the_methods_pixel_convention():
    masks = torch.zeros(2, 1, 6, 8)
    masks[0, 0, 1:4, 1:4] = 0.9
    masks[1, 0, 0, 0] = 0.6  # one pixel: below min_pixels
    out = {"masks": masks, "keypoints": torch.tensor([[[3.5, 2.5, 1.0]], [[1.0, 1.0, 1.0]]]),
           "scores": torch.tensor([0.8, 0.7]), "boxes": torch.tensor([[1.0, 1.0, 4.0, 4.0], [0.0, 0.0, 1.0, 1.0]])}
    dets = to_detections(out, mask_threshold=0.5, min_pixels=2)
    assert len(dets) == 1
    d = dets[0]
    assert d.mask.dtype == bool and d.mask.shape == (6, 8) and d.mask.sum() == 9
    assert np.allclose(d.u, [3.5 - PIXEL_CENTRE, 2.5 - PIXEL_CENTRE]) and d.confidence == pytest.approx(0.8)
    assert d.source_id is None and d.box.tolist() == [1.0, 1.0, 4.0, 4.0]  # the box as it came (pixel edges)


def test_save_load_and_fp16_copy(tmp_path):
    torch.manual_seed(1)
    model = build_model(TINY).eval()
    save_detector(model, TINY, tmp_path / "fp32", training={"step": 3})
    save_detector(model, TINY, tmp_path / "fp16", dtype="float16")
    a, config, meta = load_detector(tmp_path / "fp32")
    b, _, _ = load_detector(tmp_path / "fp16")
    assert config == TINY and meta["training"]["step"] == 3
    assert (tmp_path / "fp16" / "model.safetensors").stat().st_size < 0.6 * (tmp_path / "fp32" / "model.safetensors").stat().st_size
    for (k, va), vb in zip(a.state_dict().items(), b.state_dict().values()):
        assert va.dtype == vb.dtype
        if va.is_floating_point():
            assert torch.allclose(va, vb, rtol=1e-2, atol=1e-3), k
    rgb = np.random.default_rng(0).integers(0, 255, (60, 80, 3), dtype=np.uint8)
    assert isinstance(predict(a, rgb), list)
    # a run folder resolves to its best/, then its model/
    save_detector(model, TINY, tmp_path / "run" / "model")
    assert resolve_detector(tmp_path / "run") == tmp_path / "run" / "model"
    save_detector(model, TINY, tmp_path / "run" / "best")
    assert resolve_detector(tmp_path / "run") == tmp_path / "run" / "best"


def test_checkpoints_that_do_not_load_are_one_line(tmp_path):
    model = build_model(TINY)
    save_detector(model, TINY, tmp_path / "good")
    cases = {}
    cases["missing"] = tmp_path / "nope"
    (tmp_path / "file").write_text("x")
    cases["file"] = tmp_path / "file"
    (tmp_path / "empty").mkdir()
    cases["empty"] = tmp_path / "empty"
    trunc = tmp_path / "trunc"
    save_detector(model, TINY, trunc)
    data = (trunc / "model.safetensors").read_bytes()
    (trunc / "model.safetensors").write_bytes(data[: len(data) // 2])
    cases["truncated"] = trunc
    other = tmp_path / "other"
    save_detector(build_model(DetectorConfig(**{**TINY.to_dict(), "anchor_sizes": TINY.anchor_sizes, "mask_channels": 16})),
                  TINY, other)
    cases["shapes"] = other
    badjson = tmp_path / "badjson"
    save_detector(model, TINY, badjson)
    (badjson / "detector.json").write_text("{")
    cases["json"] = badjson
    for name, path in cases.items():
        with pytest.raises(DetectorCheckpointError) as err:
            load_detector(path)
        assert "\n" not in str(err.value), name
        assert str(path) in str(err.value), name
    with pytest.raises(DetectorCheckpointError, match="no shipped detector 'nope'"):
        load_detector("shipped:nope")
    assert isinstance(shipped_detectors(), list)
