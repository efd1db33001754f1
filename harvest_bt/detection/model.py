"""The detector's network: torchvision's Mask R-CNN with a one-keypoint branch (eq. 4, docs/design.md §12).

One model gives, per instance, a box, a mask, the harvest-point keypoint and a score — the paper's
architecture (Mask R-CNN with an added keypoint branch). torchvision's ``MaskRCNN`` is built with
its mask head, and its ``RoIHeads`` is given the keypoint pooler, head and predictor that
``KeypointRCNN`` uses, so the two heads share the backbone, the RPN and the box branch. The RoI
heads are :class:`~.partial_labels.PartialLabelRoIHeads`: torchvision's, with a mask loss that
leaves out the fruits labelled with a box only (same modules, same state-dict keys).

Backbones (:data:`BACKBONES`): the paper's ResNet-50-FPN and two CPU-sized ones. Every backbone is
built without weights (nothing is downloaded); its BatchNorm layers are trainable, since frozen
statistics of a random initialisation would normalise nothing (docs/design.md §12 says how the
schedule keeps them stable). :class:`DetectorConfig` is the whole recipe: it is stored in every
checkpoint, so a checkpoint rebuilds its own network.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

#: The one category and the one keypoint of the dataset (COCO names).
CATEGORY = "fruit"
KEYPOINT = "harvest_point"

#: the backbone ``train-detector`` uses when none is named (the CPU-sized one that ships)
DEFAULT_BACKBONE = "mobilenet_v3_large_fpn"

#: how a keypoint heatmap becomes a point. "expectation": the softmax-weighted mean of the map's
#: cells (sub-cell, and between two modes it hedges; chosen on validation frames,
#: docs/experiments.md); "argmax": torchvision's, the peak of the map resized to the box.
KEYPOINT_DECODES = ("expectation", "argmax")

#: backbone name → the torchvision network it is built from
BACKBONES = {
    "resnet50_fpn": "resnet50",        # the paper's
    "resnet18_fpn": "resnet18",
    "mobilenet_v3_large_fpn": "mobilenet_v3_large",
}


@dataclass(frozen=True)
class DetectorConfig:
    """What builds the network. ``min_size``/``max_size``: the resolution the network sees (the
    input is resized to it and the outputs scaled back to the frame's pixels). ``mask_channels``,
    ``keypoint_layers``, ``keypoint_channels``: widths of the mask and keypoint heads (torchvision's
    defaults, 256 and 8×512, are for the ResNet-50 model; the CPU-sized model uses narrower ones);
    ``box_representation``: the box head's hidden width (torchvision: 1024). ``proposals``: RPN
    proposals kept per image at inference (twice as many in training); ``rois_per_image``: proposals
    sampled per image for the box loss (torchvision: 512).
    ``anchor_sizes``: one per FPN level (px at the network's resolution). ``detections_per_image``:
    the most instances kept per frame after NMS; ``score_threshold``: the lowest score kept.
    ``keypoint_decode``: how a keypoint heatmap becomes a point (:data:`KEYPOINT_DECODES`)."""

    backbone: str = DEFAULT_BACKBONE
    min_size: int = 240
    max_size: int = 320
    mask_channels: int = 128
    keypoint_layers: int = 4
    keypoint_channels: int = 128
    anchor_sizes: tuple[int, ...] = (16, 32, 64, 128, 256)
    box_representation: int = 512
    proposals: int = 100
    rois_per_image: int = 128
    detections_per_image: int = 30
    score_threshold: float = 0.05
    keypoint_decode: str = "expectation"

    def __post_init__(self) -> None:
        if self.backbone not in BACKBONES:
            raise ValueError(f"unknown detector backbone {self.backbone!r} (choose from {', '.join(BACKBONES)})")
        if self.keypoint_decode not in KEYPOINT_DECODES:
            raise ValueError(f"unknown keypoint_decode {self.keypoint_decode!r} (choose from {', '.join(KEYPOINT_DECODES)})")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["anchor_sizes"] = list(self.anchor_sizes)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "DetectorConfig":
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"detector config: unknown key(s) {sorted(unknown)}")
        data = dict(data)
        if "anchor_sizes" in data:
            data["anchor_sizes"] = tuple(int(a) for a in data["anchor_sizes"])
        return cls(**data)

    @classmethod
    def paper(cls) -> "DetectorConfig":
        """The paper's model: ResNet-50-FPN with torchvision's head widths, at the camera's 640×480."""
        return cls(backbone="resnet50_fpn", min_size=480, max_size=640, mask_channels=256, keypoint_layers=8,
                   keypoint_channels=512, box_representation=1024, proposals=1000, rois_per_image=512,
                   anchor_sizes=(32, 64, 128, 256, 512))


def config_for(backbone: str) -> DetectorConfig:
    """The recipe for a backbone: the paper's for ResNet-50-FPN, the CPU-sized one otherwise."""
    if backbone == "resnet50_fpn":
        return DetectorConfig.paper()
    return DetectorConfig(backbone=backbone)


def _backbone(config: DetectorConfig):
    """The feature extractor with its FPN: torchvision's builders, no weights, trainable BatchNorm."""
    from torch import nn
    from torchvision.models import mobilenet_v3_large
    from torchvision.models.detection.backbone_utils import _mobilenet_extractor, resnet_fpn_backbone

    family = BACKBONES[config.backbone]
    if family.startswith("resnet"):
        return resnet_fpn_backbone(backbone_name=family, weights=None, norm_layer=nn.BatchNorm2d, trainable_layers=5)
    body = mobilenet_v3_large(weights=None, norm_layer=nn.BatchNorm2d)
    # The outputs of the blocks that open the stride-16 and stride-32 stages and of the last block:
    # strides 16, 32 and 32 (torchvision's default returns only the last two, both at stride 32, too
    # coarse for a fruit 10 px across at the network's resolution).
    stage_indices = [0] + [i for i, b in enumerate(body.features) if getattr(b, "_is_cn", False)] + [len(body.features) - 1]
    returned = [len(stage_indices) - 3, len(stage_indices) - 2, len(stage_indices) - 1]
    return _mobilenet_extractor(body, True, trainable_layers=len(stage_indices), returned_layers=returned)


def build_model(config: DetectorConfig):
    """torchvision ``MaskRCNN`` (2 classes: background, fruit) with a one-keypoint branch and
    partial-label RoI heads (box-only fruits train no mask), untrained."""
    from torchvision.models.detection import MaskRCNN
    from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
    from torchvision.models.detection.anchor_utils import AnchorGenerator
    from torchvision.models.detection.keypoint_rcnn import KeypointRCNNHeads, KeypointRCNNPredictor
    from torchvision.models.detection.mask_rcnn import MaskRCNNHeads, MaskRCNNPredictor
    from torchvision.ops import MultiScaleRoIAlign

    from .partial_labels import PartialLabelRoIHeads

    backbone = _backbone(config)
    n_levels = _feature_levels(backbone)
    names = [str(i) for i in range(n_levels - 1)]  # the FPN's own maps; "pool" is the RPN's extra level
    sizes = tuple(config.anchor_sizes)
    if len(sizes) < n_levels:
        raise ValueError(f"detector config: {n_levels} FPN levels need {n_levels} anchor sizes, got {list(sizes)}")
    anchors = AnchorGenerator(tuple((s,) for s in sizes[-n_levels:]), ((0.5, 1.0, 2.0),) * n_levels)
    c = backbone.out_channels
    model = MaskRCNN(
        backbone, num_classes=None, min_size=config.min_size, max_size=config.max_size,
        rpn_anchor_generator=anchors,
        box_roi_pool=MultiScaleRoIAlign(names, output_size=7, sampling_ratio=2),
        box_head=TwoMLPHead(c * 7 * 7, config.box_representation),
        box_predictor=FastRCNNPredictor(config.box_representation, 2),
        mask_roi_pool=MultiScaleRoIAlign(names, output_size=14, sampling_ratio=2),
        mask_head=MaskRCNNHeads(c, [config.mask_channels] * 4, 1),
        mask_predictor=MaskRCNNPredictor(config.mask_channels, config.mask_channels, 2),
        rpn_pre_nms_top_n_test=500, rpn_post_nms_top_n_test=config.proposals,
        rpn_pre_nms_top_n_train=1000, rpn_post_nms_top_n_train=2 * config.proposals,
        box_batch_size_per_image=config.rois_per_image,
        box_detections_per_img=config.detections_per_image, box_score_thresh=config.score_threshold)
    heads = model.roi_heads = PartialLabelRoIHeads.like(model.roi_heads)  # box-only labels train no mask
    heads.keypoint_roi_pool = MultiScaleRoIAlign(names, output_size=14, sampling_ratio=2)
    heads.keypoint_head = KeypointRCNNHeads(c, [config.keypoint_channels] * config.keypoint_layers)
    heads.keypoint_predictor = KeypointRCNNPredictor(config.keypoint_channels, 1)
    model.keypoint_decode = config.keypoint_decode  # read by inference.predict
    return model


def _feature_levels(backbone) -> int:
    """How many maps the backbone + FPN returns (its levels and the extra max-pooled one)."""
    import torch

    with torch.no_grad():
        was = backbone.training
        backbone.eval()
        out = backbone(torch.zeros(1, 3, 64, 64))
        backbone.train(was)
    return len(out)
