"""The training data: a LeRobotDataset opened as LeRobot's ``make_dataset`` opens it, its action
chunks gathered from memory (:class:`ChunkedFrames`), optionally in the chunk frame
(:mod:`harvest_bt.policy.action_frames`) and with LeRobot's image augmentation.

The chunk is gathered by :class:`ChunkedFrames` because LeRobot 0.6.1 decodes all 100 images of a
chunk's rows to read its actions (~40 ms per item at 96×128, as long as the model's training step
for a batch of 8); the items are the same as LeRobot's (tested), ~10× faster.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from harvest_bt.policy.action_frames import check_action_frame, chunk_targets, episode_poses
from harvest_bt.policy.features import ACTION_KEY, IMAGE_KEY, MASK_KEY


class ChunkedFrames:
    """A ``LeRobotDataset``'s frames with the delta-indexed keys (ACT: the action chunk) gathered from
    columns held in memory: the same items as ``LeRobotDataset(..., delta_timestamps=...)[i]``
    (values, ``action_is_pad``, clamping at the episode ends; tested), ~10× faster.

    LeRobot 0.6.1 gathers a chunk with ``hf_dataset[key][indices]``, which decodes the stored image of
    every one of the H = 100 rows (~40 ms per item at 96×128, as long as the model's training step for
    a batch of 8); here only the current frame's image is decoded. ``base`` is the dataset opened
    without ``delta_timestamps``; ``delta_indices`` maps keys to frame offsets
    (``{"action": config.action_delta_indices}``).

    ``action_frame="chunk"`` gives the action chunk in the chunk frame
    (:func:`~harvest_bt.policy.action_frames.chunk_targets`: every entry relative to the commanded
    pose at the frame, held past the episode's end) instead of the recorded per-step displacements; its normalisation
    statistics are :meth:`action_target_stats`.
    """

    def __init__(self, base: Any, delta_indices: dict[str, list[int]], action_frame: str = "step",
                 image_transforms: Any = None) -> None:
        import torch

        self.action_frame = check_action_frame(action_frame)
        self.image_transforms = image_transforms
        self.base, self.meta = base, base.meta
        self.episodes, self.absolute_to_relative_idx = base.episodes, base.absolute_to_relative_idx
        self.delta_indices = {k: torch.as_tensor(list(v), dtype=torch.long) for k, v in delta_indices.items()}
        hf = base.hf_dataset
        self._columns = {k: torch.stack(list(hf.select_columns([k])[:][k])) for k in self.delta_indices}
        # episode index → [from, to) absolute frame indices (the episodes table is in episode order)
        self._bounds = dict(enumerate(zip((int(a) for a in self.meta.episodes["dataset_from_index"]),
                                          (int(b) for b in self.meta.episodes["dataset_to_index"]), strict=True)))
        if self.absolute_to_relative_idx is not None:
            lookup = torch.full((max(self.absolute_to_relative_idx) + 1,), -1, dtype=torch.long)
            for a, r in self.absolute_to_relative_idx.items():
                lookup[a] = r
            self._to_relative = lookup
        else:
            self._to_relative = None
        self._poses = {}
        if self.action_frame == "chunk" and ACTION_KEY in self.delta_indices:
            actions = self._columns[ACTION_KEY]
            for ep, (start, end) in self._bounds.items():
                rows = torch.arange(start, end)
                if self._to_relative is not None:
                    rows = self._to_relative[rows]
                    if bool((rows < 0).any()):
                        continue  # an episode outside the selected subset
                steps = actions[rows].numpy()
                self._poses[ep] = (*episode_poses(steps), steps[:, 6])

    def __len__(self) -> int:
        return len(self.base)

    def _chunk_frame_actions(self, ep: int, t: int):
        """The chunk-frame action targets for episode step ``t`` (float32 tensor H×7)."""
        import torch

        positions, rotations, gripper = self._poses[ep]
        offsets = self.delta_indices[ACTION_KEY].numpy()
        return torch.from_numpy(chunk_targets(positions, rotations, gripper, t, offsets).astype(np.float32))

    def action_target_stats(self) -> dict[str, np.ndarray]:
        """Mean, std, min, max of the chunk-frame action targets over every frame and chunk entry."""
        offsets = self.delta_indices[ACTION_KEY].numpy()
        total, total_sq, count = np.zeros(7), np.zeros(7), 0
        lo, hi = np.full(7, np.inf), np.full(7, -np.inf)
        for positions, rotations, gripper in self._poses.values():
            for t in range(len(gripper)):
                c = chunk_targets(positions, rotations, gripper, t, offsets)
                total += c.sum(0)
                total_sq += (c * c).sum(0)
                count += len(c)
                lo, hi = np.minimum(lo, c.min(0)), np.maximum(hi, c.max(0))
        mean = total / count
        std = np.sqrt(np.maximum(total_sq / count - mean * mean, 0.0))
        return {"mean": mean.astype(np.float32), "std": std.astype(np.float32), "min": lo.astype(np.float32),
                "max": hi.astype(np.float32), "count": np.array([count])}

    def _augment(self, item: dict) -> None:
        """Apply :attr:`image_transforms` to the item's images in place, with one draw of the random
        parameters for all of them: the mask image stays aligned with the RGB frame under the affine
        part, and, wrapped as a ``tv_tensors.Mask``, is left alone by the photometric part."""
        from torchvision import tv_tensors

        keys = [k for k in (IMAGE_KEY, MASK_KEY) if k in item]
        if not keys:
            return
        images = [item[k] if k == IMAGE_KEY else tv_tensors.Mask(item[k]) for k in keys]
        out = self.image_transforms(*images)
        out = out if len(keys) > 1 else (out,)
        for k, image in zip(keys, out, strict=True):
            item[k] = image.as_subclass(type(item[k])) if k == MASK_KEY else image

    def __getitem__(self, idx: int) -> dict[str, Any]:
        item = self.base[idx]
        if self.image_transforms is not None:
            self._augment(item)
        abs_idx, ep = int(item["index"]), int(item["episode_index"])
        start, end = self._bounds[ep]
        for key, deltas in self.delta_indices.items():
            wanted = abs_idx + deltas
            rows = wanted.clamp(start, end - 1)
            if self._to_relative is not None:
                rows = self._to_relative[rows]
            if key == ACTION_KEY and self._poses:
                item[key] = self._chunk_frame_actions(ep, abs_idx - start)
            else:
                item[key] = self._columns[key][rows]
            item[f"{key}_is_pad"] = (wanted < start) | (wanted >= end)
        return item


def image_augmentation(enable: bool) -> Any:
    """LeRobot's own training-time image augmentation (``ImageTransformsConfig``'s defaults: up to 3
    of brightness, contrast, saturation, hue, sharpness jitter and a ±5°, ±5 % random affine), as
    ``lerobot-train --dataset.image_transforms.enable=true`` uses it, or ``None`` when off."""
    from lerobot.transforms.transforms import ImageTransforms, ImageTransformsConfig

    return ImageTransforms(ImageTransformsConfig(enable=True)) if enable else None


def open_dataset(repo_id: str, root: str | Path, config: Any, fast_chunks: bool = True, action_frame: str = "step",
                 augment: bool = False) -> Any:
    """The training dataset for ``config``: LeRobot's ``make_dataset`` semantics (``delta_timestamps``
    from the config's delta indices, dataset statistics rather than ImageNet's), returned as a
    :class:`ChunkedFrames` view when ``fast_chunks``, else LeRobot's ``LeRobotDataset`` as is.
    ``augment`` applies :func:`image_augmentation` to the images of every item (jointly in the
    chunked view; per camera in LeRobot's)."""
    from lerobot.datasets import LeRobotDataset
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata(repo_id, root=root)
    delta_timestamps = resolve_delta_timestamps(config, meta)
    if delta_timestamps and config.observation_delta_indices == [0]:
        # Diffusion with n_obs_steps 1 asks for every observation.* at offset [0] only: the current
        # frame, which its forward takes without the time axis for images. Keep the offsets of the
        # non-image inputs it uses (its state must be (B, 1, D)) and of the action.
        delta_timestamps = {k: v for k, v in delta_timestamps.items()
                            if k == ACTION_KEY or (k in (config.input_features or {})
                                                   and k not in meta.camera_keys)}
    if check_action_frame(action_frame) != "step" and not (fast_chunks and delta_timestamps):
        raise ValueError(f"action_frame {action_frame!r} needs the chunked dataset view (fast_chunks=True)")
    transforms = image_augmentation(augment)
    if not fast_chunks or not delta_timestamps:
        return LeRobotDataset(repo_id, root=root, delta_timestamps=delta_timestamps, return_uint8=True,
                              image_transforms=transforms)
    base = LeRobotDataset(repo_id, root=root, return_uint8=True)
    fps = meta.fps
    return ChunkedFrames(base, {k: [round(t * fps) for t in ts] for k, ts in delta_timestamps.items()},
                         action_frame=action_frame, image_transforms=transforms)
