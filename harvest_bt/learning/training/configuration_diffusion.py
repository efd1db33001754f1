"""The Diffusion Policy baseline: LeRobot's ``DiffusionConfig`` for a dataset (docs/design.md §8).

On the same RGB + ``observation.state`` as the ACT methods (no e_t), :data:`DIFFUSION_DEFAULTS`.
``n_obs_steps`` is 1 (the tree queries the policy once per executed chunk, so there is no recent
observation history to give it), ``horizon`` 64 (a multiple of 2^len(down_dims) = 8, as its U-Net
needs) and ``n_action_steps`` 56: the policy returns the 56 actions from the current step on
(LeRobot allows at most horizon − n_obs_steps + 1 = 64), ≥ the k = 50 the tree executes. ResNet-18
from scratch with GroupNorm (``use_group_norm``: no pretrained BatchNorm statistics to keep), no crop
(the dataset frames are already the policy input), a small U-Net (down_dims 64/128/256), DDIM with
100 training and 10 inference steps; the state and action are MIN_MAX-normalised (its
``clip_sample`` assumes actions in [−1, 1]), images MEAN_STD. LeRobot's Adam + cosine-with-warmup
presets; its ``forward`` returns ``(loss, None)`` (no l1/kld: logged as null). Needs the
``diffusers`` package (``lerobot[diffusion]``).
"""

from __future__ import annotations

import importlib.util
from typing import Any

from .configuration import TAG, action_output, method_input_features
from .normalization import normalization_mapping

#: The small Diffusion Policy chosen for CPU training (see the module doc; overridable per field).
DIFFUSION_DEFAULTS: dict[str, Any] = {
    "n_obs_steps": 1,
    "horizon": 64,
    "n_action_steps": 56,
    "vision_backbone": "resnet18",
    "pretrained_backbone_weights": None,
    "use_group_norm": True,
    "crop_shape": None,
    "spatial_softmax_num_keypoints": 32,
    "down_dims": (64, 128, 256),
    "kernel_size": 5,
    "n_groups": 8,
    "diffusion_step_embed_dim": 64,
    "noise_scheduler_type": "DDIM",
    "num_train_timesteps": 100,
    "num_inference_steps": 10,
    "prediction_type": "epsilon",
}

#: Diffusion's own normalisation (MIN_MAX state/action: its sampler clips to [−1, 1]).
DIFFUSION_NORMALIZATION_NAMES = {"VISUAL": "MEAN_STD", "STATE": "MIN_MAX", "ENV": "MIN_MAX",
                                 "ACTION": "MIN_MAX"}


def make_diffusion_config(dataset_meta: Any, image_shape: Any = None, horizon: int | None = None,
                          n_action_steps: int | None = None, *, device: str = "cpu",
                          lr: float | None = None, **overrides: Any) -> Any:
    """LeRobot's ``DiffusionConfig`` for the Diffusion Policy baseline: RGB + x_t (no e_t),
    :data:`DIFFUSION_DEFAULTS` (horizon 64, n_action_steps 56, n_obs_steps 1; see the module doc),
    ``lr`` the Adam rate (its preset 1e-4 when None), ``overrides`` any ``DiffusionConfig`` field."""
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

    if importlib.util.find_spec("diffusers") is None:
        raise ImportError("the diffusion baseline needs the 'diffusers' package "
                          "(pip install 'lerobot[diffusion]'); it is not installed")
    inputs = method_input_features("diffusion", dataset_meta, image_shape)
    params = dict(DIFFUSION_DEFAULTS)
    if horizon is not None:
        params["horizon"] = horizon
    if n_action_steps is not None:
        params["n_action_steps"] = n_action_steps
    params.update(overrides)
    h, a, o = params["horizon"], params["n_action_steps"], params["n_obs_steps"]
    if a > h - o + 1:
        raise ValueError(f"diffusion n_action_steps {a} > horizon − n_obs_steps + 1 = {h - o + 1}")
    params.setdefault("drop_n_last_frames", h - a - o + 1)
    params.update(
        device=device,
        push_to_hub=False,
        input_features=inputs,
        output_features=action_output(),
        normalization_mapping=normalization_mapping(DIFFUSION_NORMALIZATION_NAMES),
        tags=[TAG, "diffusion"],
    )
    if lr is not None:
        params["optimizer_lr"] = lr
    if params.get("pretrained_backbone_weights") is not None:
        raise ValueError("pretrained_backbone_weights must be None: nothing may be downloaded here")
    return DiffusionConfig(**params)
