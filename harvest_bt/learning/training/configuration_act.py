"""HarvestPoint-ACT and its two ACT baselines: LeRobot's ``ACTConfig`` for a dataset (docs/design.md §8).

The paper's one change to ACT is at the input: the 8-D harvest-point state e_t is
``observation.environment_state``, which LeRobot's ACT projects to its own encoder token next to the
token of ``observation.state`` (x_t). Everything else is LeRobot's own ACT.

- ``"hp-act"``: RGB + ``observation.state`` (x_t) + ``observation.environment_state`` (e_t, its own
  encoder token): HarvestPoint-ACT.
- ``"act-rgb"``: RGB + x_t, no e_t (the original ACT formulation, baseline 1).
- ``"act-mask"``: RGB + a fruit-mask image + x_t (baseline 2). The mask image is added by the
  dataset side as ``observation.images.masks`` (H×W×3, the union of fruit masks replicated over the
  channels, same size as the RGB); LeRobot's ACT encodes it with the shared ResNet as a second
  image (its token grid next to the RGB's) — the closest LeRobot ACT gets to the paper's "fourth
  channel" without changing the backbone. A dataset without it is refused.

LeRobot defaults overridden (docs/design.md §10): ``push_to_hub`` defaults to true (``False`` here);
``pretrained_backbone_weights`` defaults to ImageNet weights from a hub (``None`` here: no downloads,
the ResNet-18 is trained from scratch); the normalisation mapping is
:data:`~.normalization.NORMALIZATION_MAPPING_NAMES` (ACT's own has no ``ENV`` entry).

Model size (chosen for CPU training here, 2 shared cores): ResNet-18 from scratch, ``dim_model`` 256,
8 heads, 2 encoder layers, 1 decoder layer, feed-forward 1024, VAE with 2 encoder layers and latent
32, KL weight 10, dropout 0.1: 15.6 M parameters (11.2 M of them the ResNet), 62 MB of fp32 weights.
Recommended input 96×128 (:data:`~harvest_bt.policy.features.DEFAULT_IMAGE_SHAPE`: the 480×640 wrist
frame ÷ 5, ``cv2.INTER_AREA``); the config takes whatever resolution the dataset was recorded at.
Measured on this machine's CPU, batch 8, data loading included (image dataset; an AV1 video dataset
adds ~0.1 s at 96×128):

    input      train step   chunk (100×7) at inference, full-res downscale included
    96×128     0.33 s       17 ms
    120×160    0.41 s       23 ms
    240×320    0.98 s       48 ms
"""

from __future__ import annotations

from typing import Any

from .configuration import TAG, action_output, method_input_features
from .normalization import normalization_mapping

#: The small ACT chosen for CPU training (see the module docstring for the measured step times).
MODEL_DEFAULTS: dict[str, Any] = {
    "vision_backbone": "resnet18",
    "pretrained_backbone_weights": None,
    "dim_model": 256,
    "n_heads": 8,
    "dim_feedforward": 1024,
    "n_encoder_layers": 2,
    "n_decoder_layers": 1,
    "use_vae": True,
    "latent_dim": 32,
    "n_vae_encoder_layers": 2,
    "kl_weight": 10.0,
    "dropout": 0.1,
}


def make_act_config(method: str, dataset_meta: Any, image_shape: Any = None, chunk_size: int | None = None,
                    n_action_steps: int | None = None, *, device: str = "cpu", lr: float | None = None,
                    lr_backbone: float | None = None, **overrides: Any) -> Any:
    """LeRobot's ``ACTConfig`` for ACT method ``method`` (see the module doc) on a dataset:
    :data:`MODEL_DEFAULTS`, chunk_size 100, n_action_steps 50 and lr 1e-4 unless given.

    ``dataset_meta`` is a ``LeRobotDatasetMetadata`` (or the dataset, or its feature dict);
    ``image_shape`` (H, W) defaults to the dataset's image size and must equal it (the dataset stores
    frames at the policy input resolution). ``lr`` sets both ACT learning rates (the backbone is
    trained from scratch here, so it gets the same rate unless ``lr_backbone`` says otherwise);
    ``overrides`` replace any ``ACTConfig`` field (e.g. ``dim_model=64`` for tests).
    """
    from lerobot.policies.act.configuration_act import ACTConfig

    chunk_size = 100 if chunk_size is None else chunk_size
    n_action_steps = 50 if n_action_steps is None else n_action_steps
    lr = 1e-4 if lr is None else lr
    inputs = method_input_features(method, dataset_meta, image_shape)

    params = dict(MODEL_DEFAULTS)
    params.update(
        device=device,
        push_to_hub=False,
        chunk_size=chunk_size,
        n_action_steps=n_action_steps,
        input_features=inputs,
        output_features=action_output(),
        normalization_mapping=normalization_mapping(),
        optimizer_lr=lr,
        optimizer_lr_backbone=lr if lr_backbone is None else lr_backbone,
        tags=[TAG, method],
    )
    params.update(overrides)
    if params.get("pretrained_backbone_weights") is not None:
        raise ValueError("pretrained_backbone_weights must be None: nothing may be downloaded here")
    return ACTConfig(**params)
