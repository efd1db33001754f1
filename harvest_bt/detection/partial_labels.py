"""RoI heads that train on partial labels: a fruit labelled with a box only trains the RPN, the box
regression and the classifier, never the mask head (docs/design.md §12).

torchvision's ``RoIHeads.forward`` (training) computes the mask loss over every positive proposal of
every image against ``targets[i]["masks"]``; a box-only fruit has no mask to learn from, and its
zero placeholder would teach the mask head that fruit are empty. :class:`PartialLabelRoIHeads` takes
a flag per fruit, ``targets[i]["has_mask"]`` (bool N; absent: every fruit has a mask), and feeds the
mask loss only the positives whose matched fruit has one; with none left the loss is torchvision's
gradient-safe zero (``mask_logits.sum() * 0``, as ``maskrcnn_loss`` returns for no positives).

The keypoint loss needs no such flag: torchvision's ``keypointrcnn_loss`` already leaves out every
keypoint of visibility 0 (``keypoints_to_heatmap``'s ``valid``), which is how a fruit without a
harvest point is given to it (:mod:`harvest_bt.learning.detection.data`).

Only the training branch is replaced, and it mirrors torchvision 0.26's ``RoIHeads.forward``
(sampling, box branch, mask branch, keypoint branch, each through torchvision's own loss functions;
the target dtype checks are left out, the targets being this project's own). Inference is
torchvision's ``forward`` itself. The module tree is torchvision's, so the state-dict keys, and
every checkpoint, are unchanged. ``tests/detection/test_partial_labels.py`` pins the signature
mirrored and checks that, with every fruit masked, the losses equal torchvision's.
"""

from __future__ import annotations

from typing import Optional

import torch
from torchvision.models.detection.roi_heads import (RoIHeads, fastrcnn_loss, keypointrcnn_loss,
                                                    maskrcnn_loss)


class PartialLabelRoIHeads(RoIHeads):
    """torchvision's ``RoIHeads`` whose mask loss skips the fruit labelled without a mask (module doc)."""

    @classmethod
    def like(cls, heads: RoIHeads) -> "PartialLabelRoIHeads":
        """The same heads (the same modules, sampler, matcher, box coder and thresholds) with the
        partial-label training branch."""
        matcher, sampler = heads.proposal_matcher, heads.fg_bg_sampler
        new = cls(heads.box_roi_pool, heads.box_head, heads.box_predictor,
                  fg_iou_thresh=matcher.high_threshold, bg_iou_thresh=matcher.low_threshold,
                  batch_size_per_image=sampler.batch_size_per_image, positive_fraction=sampler.positive_fraction,
                  bbox_reg_weights=heads.box_coder.weights, score_thresh=heads.score_thresh,
                  nms_thresh=heads.nms_thresh, detections_per_img=heads.detections_per_img,
                  mask_roi_pool=heads.mask_roi_pool, mask_head=heads.mask_head, mask_predictor=heads.mask_predictor,
                  keypoint_roi_pool=heads.keypoint_roi_pool, keypoint_head=heads.keypoint_head,
                  keypoint_predictor=heads.keypoint_predictor)
        new.proposal_matcher.allow_low_quality_matches = matcher.allow_low_quality_matches
        new.box_coder.bbox_xform_clip = heads.box_coder.bbox_xform_clip
        return new

    def forward(self, features: dict[str, torch.Tensor], proposals: list[torch.Tensor],
                image_shapes: list[tuple[int, int]], targets: Optional[list[dict[str, torch.Tensor]]] = None,
                ) -> tuple[list[dict[str, torch.Tensor]], dict[str, torch.Tensor]]:
        if not self.training:
            return super().forward(features, proposals, image_shapes, targets)
        proposals, matched_idxs, labels, regression_targets = self.select_training_samples(proposals, targets)
        box_features = self.box_head(self.box_roi_pool(features, proposals, image_shapes))
        class_logits, box_regression = self.box_predictor(box_features)
        loss_classifier, loss_box_reg = fastrcnn_loss(class_logits, box_regression, labels, regression_targets)
        losses = {"loss_classifier": loss_classifier, "loss_box_reg": loss_box_reg}
        positive = [torch.where(image_labels > 0)[0] for image_labels in labels]
        pos_proposals = [p[i] for p, i in zip(proposals, positive)]
        pos_matched = [m[i] for m, i in zip(matched_idxs, positive)]
        if self.has_mask():
            losses["loss_mask"] = self._mask_loss(features, pos_proposals, pos_matched, image_shapes, targets)
        if self.has_keypoint():
            keypoint_logits = self.keypoint_predictor(
                self.keypoint_head(self.keypoint_roi_pool(features, pos_proposals, image_shapes)))
            losses["loss_keypoint"] = keypointrcnn_loss(keypoint_logits, pos_proposals,
                                                        [t["keypoints"] for t in targets], pos_matched)
        return [], losses

    def _mask_loss(self, features, proposals, matched, image_shapes, targets) -> torch.Tensor:
        """torchvision's mask loss over the positives matched to a fruit with a mask."""
        kept_proposals, kept_matched = [], []
        for p, m, t in zip(proposals, matched, targets):
            flags = t.get("has_mask")
            keep = flags[m] if flags is not None else torch.ones_like(m, dtype=torch.bool)
            kept_proposals.append(p[keep])
            kept_matched.append(m[keep])
        mask_logits = self.mask_predictor(self.mask_head(self.mask_roi_pool(features, kept_proposals, image_shapes)))
        return maskrcnn_loss(mask_logits, kept_proposals, [t["masks"] for t in targets], [t["labels"] for t in targets],
                             kept_matched)
