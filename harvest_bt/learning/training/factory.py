"""The config of any of the project's methods: :func:`make_config` picks the policy family's maker."""

from __future__ import annotations

from typing import Any

from .configuration_act import make_act_config
from .configuration_diffusion import make_diffusion_config
from .configuration_smolvla import make_smolvla_config


def make_config(method: str, dataset_meta: Any, image_shape: Any = None, chunk_size: int | None = None,
                n_action_steps: int | None = None, *, device: str = "cpu", lr: float | None = None,
                lr_backbone: float | None = None, **overrides: Any) -> Any:
    """The LeRobot policy config for one of the project's methods on a dataset: an ``ACTConfig``
    for the ACT methods ("hp-act", "act-rgb", "act-mask": :func:`~.configuration_act.make_act_config`),
    a ``DiffusionConfig`` for ``"diffusion"`` (:func:`~.configuration_diffusion.make_diffusion_config`;
    ``chunk_size`` is its horizon, ``lr_backbone`` does not apply) and a ``SmolVLAConfig`` for
    ``"smolvla"`` (:func:`~.configuration_smolvla.make_smolvla_config`). An unknown method is a
    one-line ValueError naming the known ones.

    ``dataset_meta`` is a ``LeRobotDatasetMetadata`` (or the dataset, or its feature dict);
    ``image_shape`` (H, W) must equal the dataset's image size when given; ``overrides`` replace any
    field of the family's config.
    """
    if method == "diffusion":
        return make_diffusion_config(dataset_meta, image_shape, horizon=chunk_size,
                                     n_action_steps=n_action_steps, device=device, lr=lr, **overrides)
    if method == "smolvla":
        return make_smolvla_config(dataset_meta, image_shape, chunk_size=chunk_size,
                                   n_action_steps=n_action_steps, device=device, lr=lr, **overrides)
    return make_act_config(method, dataset_meta, image_shape, chunk_size, n_action_steps, device=device,
                           lr=lr, lr_backbone=lr_backbone, **overrides)
