"""HarvestPoint-ACT through LeRobot 0.6: the config per method, training, compact export (DESIGN §8).

The paper's one change to ACT is at the input: the 8-D harvest-point state e_t is
``observation.environment_state``, which LeRobot's ACT projects to its own encoder token next to the
token of ``observation.state`` (x_t). Everything else is LeRobot's own machinery:

- the policy: ``ACTPolicy`` built by ``lerobot.policies.make_policy`` from the dataset metadata;
- the processors: ``make_pre_post_processors(config, dataset_stats=...)`` (rename → batch → device →
  normalise; unnormalise → cpu), saved next to the weights so ``from_pretrained`` gets them back;
- the optimiser: ``config.get_optimizer_preset()`` (AdamW, weight decay 1e-4, grad-clip 10) on
  ``policy.get_optim_params()``, built as LeRobot's ``make_optimizer_and_scheduler`` does but with
  torch's fused AdamW kernel (same update, ~4× faster on CPU); ACT has no scheduler preset;
- the data: ``LeRobotDataset`` with ``delta_timestamps`` for the action chunk from
  ``config.action_delta_indices`` (``resolve_delta_timestamps``, as ``make_dataset`` does), the chunk
  gathered from memory by :class:`ChunkedFrames` (LeRobot 0.6.1 decodes all 100 images of a chunk's
  rows to read its actions); LeRobot's ``EpisodeAwareSampler`` seeded from the run seed;
- checkpoints: ``lerobot.common.train_utils.save_checkpoint`` — LeRobot's layout, so
  ``lerobot-train --resume`` and ``ACTPolicy.from_pretrained`` read them::

      OUT/checkpoints/000010/pretrained_model/   config.json, model.safetensors, train_config.json,
                                                 policy_preprocessor*.json|safetensors,
                                                 policy_postprocessor*.json|safetensors
      OUT/checkpoints/000010/training_state/     optimizer state + param groups, rng state, step
      OUT/checkpoints/last -> 000010             (symlink to the newest)

LeRobot pitfalls handled here (DESIGN §10):

- ACT's default ``normalization_mapping`` has no ``ENV`` entry, which would leave e_t un-normalised:
  :data:`NORMALIZATION_MAPPING_NAMES` sets every type explicitly (MEAN_STD, ``ENV`` included).
- ``push_to_hub`` defaults to true (``False`` here); the dataset's ``use_imagenet_stats`` defaults to
  true (``False`` here: the image statistics are the dataset's own, the backbone is not ImageNet's);
  ``pretrained_backbone_weights`` defaults to ImageNet weights from a hub (``None`` here: no downloads,
  the ResNet-18 is trained from scratch).
- A feature that is constant in the demonstrations (e_t's validity flag v is 1 in every recorded frame
  when the target is never lost) has a std of ~0 (exactly 0, or ~3e-4·|x| from LeRobot's float32
  sqrt(E[x²] − E[x]²)), and LeRobot normalises as (x − mean)/(std + 1e-8): a v = 0 at run time would
  become −1e8. :func:`safe_stats` sets the std of components whose min equals their max to 1 (centred,
  not scaled) before the processors are made, so the saved processors carry it. For MIN_MAX features
  (the diffusion baseline's state and action) it widens such a component's [min, max] to
  [c − 1, c + 1], which maps c to 0 with unit scale instead of dividing by 1e-8.

Baselines (DESIGN §8), through the same :func:`train` loop, checkpoints and resume:

- ``"diffusion"``: LeRobot's ``DiffusionConfig`` on the same RGB + ``observation.state`` (no e_t),
  :data:`DIFFUSION_DEFAULTS`. ``n_obs_steps`` is 1 (the tree queries the policy once per executed
  chunk, so there is no recent observation history to give it), ``horizon`` 64 (a multiple of
  2^len(down_dims) = 8, as its U-Net needs) and ``n_action_steps`` 56: the policy returns the 56
  actions from the current step on (LeRobot allows at most horizon − n_obs_steps + 1 = 64), ≥ the
  k = 50 the tree executes. ResNet-18 from scratch with GroupNorm (``use_group_norm``: no pretrained
  BatchNorm statistics to keep), no crop (the dataset frames are already the policy input),
  a small U-Net (down_dims 64/128/256), DDIM with 100 training and 10 inference steps; the state and
  action are MIN_MAX-normalised (its ``clip_sample`` assumes actions in [−1, 1]), images MEAN_STD.
  LeRobot's Adam + cosine-with-warmup presets; its ``forward`` returns ``(loss, None)`` (no l1/kld:
  logged as null). Needs the ``diffusers`` package (``lerobot[diffusion]``).
- ``"smolvla"``: LeRobot's ``SmolVLAConfig``. It needs the pretrained VLM
  (:data:`SMOLVLA_VLM`) in the local Hugging Face cache; :func:`make_config` looks for it there
  (on disk only: nothing is downloaded) and otherwise raises a one-line FileNotFoundError
  naming the model and the cache directory.

Model size (chosen for CPU training here, 2 shared cores): ResNet-18 from scratch, ``dim_model`` 256,
8 heads, 2 encoder layers, 1 decoder layer, feed-forward 1024, VAE with 2 encoder layers and latent
32, KL weight 10, dropout 0.1: 15.6 M parameters (11.2 M of them the ResNet), 62 MB of fp32 weights.
Recommended input 96×128 (:data:`DEFAULT_IMAGE_SHAPE`: the 480×640 wrist frame ÷ 5, ``cv2.INTER_AREA``);
the config takes whatever resolution the dataset was recorded at. Measured on this machine's CPU,
batch 8, data loading included (image dataset; an AV1 video dataset adds ~0.1 s at 96×128):

    input      train step   chunk (100×7) at inference, full-res downscale included
    96×128     0.33 s       17 ms
    120×160    0.41 s       23 ms
    240×320    0.98 s       48 ms
"""

from __future__ import annotations

import json
import logging
import math
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

# The dataset schema (DESIGN §8) and the one downscale shared by the recorder and the policy driver.
from .action_frames import (DEFAULT_ACTION_FRAME, check_action_frame, chunk_targets, episode_poses,
                            read_action_frame, write_policy_meta)
from .features import ACTION_KEY, ENV_KEY, IMAGE_KEY, MASK_KEY, STATE_KEY, downscale

log = logging.getLogger(__name__)

#: The ACT methods (HarvestPoint-ACT and its two ACT baselines).
METHODS = ("hp-act", "act-rgb", "act-mask")
#: The other LeRobot policies compared against (DESIGN §8).
BASELINES = ("diffusion", "smolvla")
ALL_METHODS = METHODS + BASELINES

#: Recommended policy input resolution (H, W) for CPU training: the 480×640 wrist frame ÷ 5. The
#: config takes the resolution the dataset was recorded at (features.DEFAULT_IMAGE_SHAPE there).
DEFAULT_IMAGE_SHAPE = (96, 128)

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

#: The VLM SmolVLA is built on (``SmolVLAConfig.vlm_model_name``); it must be in the local HF cache.
SMOLVLA_VLM = "HuggingFaceTB/SmolVLM2-500M-Video-Instruct"

#: Every feature type normalised explicitly; ACT's default mapping lacks "ENV" (DESIGN §10).
NORMALIZATION_MAPPING_NAMES = {"VISUAL": "MEAN_STD", "STATE": "MEAN_STD", "ENV": "MEAN_STD",
                               "ACTION": "MEAN_STD"}

#: Tag stored in the config (``config.tags``) so a checkpoint says which method it is.
TAG = "harvest-bt"


def _normalization_mapping(names: dict | None = None) -> dict:
    from lerobot.configs.types import NormalizationMode

    return {k: NormalizationMode(v) for k, v in (names or NORMALIZATION_MAPPING_NAMES).items()}


def _hw(image_shape) -> tuple[int, int]:
    """(H, W) from (H, W), (H, W, 3) or (3, H, W)."""
    s = tuple(int(v) for v in image_shape)
    if len(s) == 2:
        return s
    if len(s) == 3 and s[2] == 3:
        return s[0], s[1]
    if len(s) == 3 and s[0] == 3:
        return s[1], s[2]
    raise ValueError(f"image_shape must be (H, W), (H, W, 3) or (3, H, W), got {image_shape}")


def _features_of(dataset_meta) -> dict[str, dict]:
    """The LeRobot feature dict of a ``LeRobotDatasetMetadata``, a ``LeRobotDataset`` or a plain dict."""
    if isinstance(dataset_meta, dict):
        return dataset_meta
    meta = getattr(dataset_meta, "meta", dataset_meta)
    features = getattr(meta, "features", None)
    if not isinstance(features, dict):
        raise TypeError(f"expected LeRobot dataset metadata or a feature dict, got {type(dataset_meta).__name__}")
    return features


def method_inputs(method: str) -> tuple[str, ...]:
    """The dataset keys a method feeds the policy."""
    if method == "hp-act":
        return (IMAGE_KEY, STATE_KEY, ENV_KEY)
    if method == "act-rgb":
        return (IMAGE_KEY, STATE_KEY)
    if method == "act-mask":
        return (IMAGE_KEY, MASK_KEY, STATE_KEY)
    if method in BASELINES:
        return (IMAGE_KEY, STATE_KEY)
    raise ValueError(f"unknown ACT method {method!r}: expected one of {', '.join(ALL_METHODS)}")


def make_config(method: str, dataset_meta, image_shape=None, chunk_size: int | None = None,
                n_action_steps: int | None = None, *, device: str = "cpu", lr: float | None = None,
                lr_backbone: float | None = None, **overrides):
    """The LeRobot policy config for one of the project's methods on a dataset: an ``ACTConfig``
    for the ACT methods (chunk_size 100, n_action_steps 50 and lr 1e-4 unless given), a
    ``DiffusionConfig`` for ``"diffusion"`` (:func:`make_diffusion_config`; ``chunk_size`` is its
    horizon) and a ``SmolVLAConfig`` for ``"smolvla"`` (:func:`make_smolvla_config`).

    - ``"hp-act"``: RGB + ``observation.state`` (x_t) + ``observation.environment_state`` (e_t, its own
      encoder token): HarvestPoint-ACT.
    - ``"act-rgb"``: RGB + x_t, no e_t (the original ACT formulation, baseline 1).
    - ``"act-mask"``: RGB + a fruit-mask image + x_t (baseline 2). The mask image is added by the
      dataset side as ``observation.images.masks`` (H×W×3, the union of fruit masks replicated over the
      channels, same size as the RGB); LeRobot's ACT encodes it with the shared ResNet as a second
      image (its token grid next to the RGB's) — the closest LeRobot ACT gets to the paper's "fourth
      channel" without changing the backbone. A dataset without it is refused.

    ``dataset_meta`` is a ``LeRobotDatasetMetadata`` (or the dataset, or its feature dict);
    ``image_shape`` (H, W) defaults to the dataset's image size and must equal it (the dataset stores
    frames at the policy input resolution). ``lr`` sets both ACT learning rates (the backbone is
    trained from scratch here, so it gets the same rate unless ``lr_backbone`` says otherwise);
    ``overrides`` replace any ``ACTConfig`` field (e.g. ``dim_model=64`` for tests).
    """
    from lerobot.policies.act.configuration_act import ACTConfig

    if method == "diffusion":
        return make_diffusion_config(dataset_meta, image_shape, horizon=chunk_size,
                                     n_action_steps=n_action_steps, device=device, lr=lr, **overrides)
    if method == "smolvla":
        return make_smolvla_config(dataset_meta, image_shape, chunk_size=chunk_size,
                                   n_action_steps=n_action_steps, device=device, lr=lr, **overrides)
    chunk_size = 100 if chunk_size is None else chunk_size
    n_action_steps = 50 if n_action_steps is None else n_action_steps
    lr = 1e-4 if lr is None else lr
    inputs = _method_input_features(method, dataset_meta, image_shape)

    params = dict(MODEL_DEFAULTS)
    params.update(
        device=device,
        push_to_hub=False,
        chunk_size=chunk_size,
        n_action_steps=n_action_steps,
        input_features=inputs,
        output_features=_action_output(),
        normalization_mapping=_normalization_mapping(),
        optimizer_lr=lr,
        optimizer_lr_backbone=lr if lr_backbone is None else lr_backbone,
        tags=[TAG, method],
    )
    params.update(overrides)
    if params.get("pretrained_backbone_weights") is not None:
        raise ValueError("pretrained_backbone_weights must be None: nothing may be downloaded here")
    return ACTConfig(**params)


def _action_output() -> dict:
    from lerobot.configs.types import FeatureType, PolicyFeature

    return {ACTION_KEY: PolicyFeature(type=FeatureType.ACTION, shape=(7,))}


def _method_input_features(method: str, dataset_meta, image_shape) -> dict:
    """The checked LeRobot input features a method takes from a dataset."""
    from lerobot.configs.types import FeatureType
    from lerobot.utils.feature_utils import dataset_to_policy_features

    keys = method_inputs(method)
    features = _features_of(dataset_meta)
    if method == "act-mask" and MASK_KEY not in features:
        raise ValueError("act-mask needs the mask image feature in the dataset "
                         f"({MASK_KEY!r}, H×W×3 like the RGB); this dataset has none")
    for key in (*keys, ACTION_KEY):
        if key not in features:
            raise ValueError(f"dataset has no {key!r} feature, which method {method!r} needs "
                             f"(it has: {', '.join(sorted(features))})")
    policy_features = dataset_to_policy_features(features)
    inputs = {k: policy_features[k] for k in keys}
    if inputs[STATE_KEY].shape != (7,) or policy_features[ACTION_KEY].shape != (7,):
        raise ValueError(f"expected observation.state (7,) and action (7,), got "
                         f"{inputs[STATE_KEY].shape} and {policy_features[ACTION_KEY].shape}")
    if ENV_KEY in inputs and inputs[ENV_KEY].shape != (8,):
        raise ValueError(f"expected observation.environment_state (8,), got {inputs[ENV_KEY].shape}")
    if ENV_KEY in inputs and inputs[ENV_KEY].type is not FeatureType.ENV:
        raise ValueError("observation.environment_state is not typed ENV by LeRobot")
    img = inputs[IMAGE_KEY].shape  # (3, H, W)
    if image_shape is not None and _hw(image_shape) != (img[1], img[2]):
        raise ValueError(f"dataset images are {img[1]}×{img[2]} but image_shape is "
                         f"{_hw(image_shape)[0]}×{_hw(image_shape)[1]}: the dataset stores frames at the "
                         "policy input resolution")
    for k in keys:
        if inputs[k].type is FeatureType.VISUAL and inputs[k].shape != img:
            raise ValueError(f"{k} is {inputs[k].shape}, LeRobot ACT needs every image as {img}")
    return inputs


def make_diffusion_config(dataset_meta, image_shape=None, horizon: int | None = None,
                          n_action_steps: int | None = None, *, device: str = "cpu",
                          lr: float | None = None, **overrides):
    """LeRobot's ``DiffusionConfig`` for the Diffusion Policy baseline: RGB + x_t (no e_t),
    :data:`DIFFUSION_DEFAULTS` (horizon 64, n_action_steps 56, n_obs_steps 1; see the module doc),
    ``lr`` the Adam rate (its preset 1e-4 when None), ``overrides`` any ``DiffusionConfig`` field."""
    import importlib.util

    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

    if importlib.util.find_spec("diffusers") is None:
        raise ImportError("the diffusion baseline needs the 'diffusers' package "
                          "(pip install 'lerobot[diffusion]'); it is not installed")
    inputs = _method_input_features("diffusion", dataset_meta, image_shape)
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
        output_features=_action_output(),
        normalization_mapping=_normalization_mapping(DIFFUSION_NORMALIZATION_NAMES),
        tags=[TAG, "diffusion"],
    )
    if lr is not None:
        params["optimizer_lr"] = lr
    if params.get("pretrained_backbone_weights") is not None:
        raise ValueError("pretrained_backbone_weights must be None: nothing may be downloaded here")
    return DiffusionConfig(**params)


def hf_cache_dir() -> Path:
    """The local Hugging Face hub cache (HF_HUB_CACHE / HF_HOME honoured; ~/.cache/huggingface/hub)."""
    import os

    if os.environ.get("HF_HUB_CACHE"):
        return Path(os.environ["HF_HUB_CACHE"]).expanduser()
    home = os.environ.get("HF_HOME") or str(Path(os.environ.get("XDG_CACHE_HOME", str(Path.home() / ".cache")))
                                            / "huggingface")
    return Path(home).expanduser() / "hub"


def find_local_model(repo_id: str, cache_dir: str | Path | None = None) -> Path | None:
    """The snapshot directory of ``repo_id`` in the local HF cache when it holds a config.json and
    safetensors weights, else None. Looks on disk only (never contacts a hub)."""
    cache = Path(cache_dir) if cache_dir is not None else hf_cache_dir()
    snapshots = cache / f"models--{repo_id.replace('/', '--')}" / "snapshots"
    if not snapshots.is_dir():
        return None
    order = sorted(snapshots.iterdir(), key=lambda d: d.stat().st_mtime, reverse=True)
    ref = snapshots.parent / "refs" / "main"
    if ref.is_file() and (snapshots / ref.read_text().strip()).is_dir():
        order.insert(0, snapshots / ref.read_text().strip())
    for snap in order:
        if (snap / "config.json").is_file() and any(snap.glob("*.safetensors")):
            return snap
    return None


def make_smolvla_config(dataset_meta, image_shape=None, chunk_size: int | None = None,
                        n_action_steps: int | None = None, *, device: str = "cpu",
                        lr: float | None = None, cache_dir: str | Path | None = None, **overrides):
    """LeRobot's ``SmolVLAConfig`` on RGB + x_t (chunk 50, executes 50), when its pretrained VLM
    (``vlm_model_name``, :data:`SMOLVLA_VLM` by default) is in the local HF cache; otherwise a
    one-line FileNotFoundError naming the model and where it was looked for. Never downloads:
    ``HF_HUB_OFFLINE=1`` is set for the process once the model is found."""
    import importlib.util
    import os

    vlm = overrides.get("vlm_model_name", SMOLVLA_VLM)
    cache = Path(cache_dir) if cache_dir is not None else hf_cache_dir()
    if find_local_model(vlm, cache) is None:
        raise FileNotFoundError(f"SmolVLA needs the pretrained VLM {vlm!r} in the local Hugging Face cache "
                                f"({cache}); not found — copy it there to train smolvla")
    if importlib.util.find_spec("transformers") is None:
        raise ImportError("the smolvla baseline needs the 'transformers' package "
                          "(pip install 'lerobot[smolvla]'); it is not installed")
    os.environ["HF_HUB_OFFLINE"] = "1"
    if cache_dir is not None:
        os.environ["HF_HUB_CACHE"] = str(cache)
    from lerobot.policies.smolvla.configuration_smolvla import SmolVLAConfig

    inputs = _method_input_features("smolvla", dataset_meta, image_shape)
    params = {"chunk_size": 50 if chunk_size is None else chunk_size,
              "n_action_steps": 50 if n_action_steps is None else n_action_steps,
              "vlm_model_name": vlm, "load_vlm_weights": True}
    params.update(overrides)
    params.update(device=device, push_to_hub=False, input_features=inputs,
                  output_features=_action_output(), tags=[TAG, "smolvla"])
    if lr is not None:
        params["optimizer_lr"] = lr
    return SmolVLAConfig(**params)


def method_of(config) -> str:
    """The method a config was made for (its tag; inferred from the inputs for foreign checkpoints)."""
    for tag in config.tags or []:
        if tag in ALL_METHODS:
            return tag
    if getattr(config, "type", "act") in BASELINES:
        return config.type
    if MASK_KEY in (config.input_features or {}):
        return "act-mask"
    return "hp-act" if config.env_state_feature is not None else "act-rgb"


def safe_stats(stats: dict, keys, min_std: float = 1e-6, min_max_keys=()) -> dict:
    """A copy of the dataset stats where a feature component that is constant in the data has std 1,
    so the normaliser centres it instead of dividing run-time deviations by ~0 (see the module doc).

    Constant means max − min ≤ ``min_std`` · max(1, |mean|) (from the exact min/max stats). LeRobot's
    std of a constant is not 0 in general: it is computed as sqrt(E[x²] − E[x]²) in float32, so a
    constant 0.9 comes out as 3.5e-4 and a run-time 0.5 would normalise to −1000.
    For ``min_max_keys`` (MIN_MAX-normalised features) the [min, max] of a constant component c is
    widened to [c − 1, c + 1] as well (c ↦ 0, unit scale).
    """
    out = {}
    for key, st in stats.items():
        st = dict(st)
        if key in keys and "std" in st:
            std = np.asarray(st["std"], dtype=np.float64)
            if "min" in st and "max" in st:
                spread = np.asarray(st["max"], np.float64) - np.asarray(st["min"], np.float64)
                scale = np.maximum(1.0, np.abs(np.asarray(st.get("mean", 0.0), np.float64)))
                constant = spread <= min_std * scale
            else:
                constant = std < min_std
            if np.any(constant):
                log.info("%s: %d component(s) constant in the data, normalised by 1 there",
                         key, int(np.sum(constant)))
            st["std"] = np.where(constant, 1.0, std)
            if key in min_max_keys and "min" in st and "max" in st and np.any(constant):
                st["min"] = np.where(constant, np.asarray(st["min"], np.float64) - 1.0, st["min"])
                st["max"] = np.where(constant, np.asarray(st["max"], np.float64) + 1.0, st["max"])
        out[key] = st
    return out


#: harvest-bt's own training settings next to LeRobot's checkpoints (what a resume must keep)
TRAIN_SETTINGS_FILE = "harvest_bt_train.json"

HOLD_AFTER_END_WHY = """A demonstration ends when the gripper holds the fruit, about 3 control steps
after the close command, so every chunk's only closed-gripper targets are its last ~3 steps before
the episode's end; LeRobot masks the steps past the end out of the loss. Under ACT's L1 loss (the
conditional median) a 3-step event whose timing the model knows to ±2 steps is never predicted:
trained that way, HarvestPoint-ACT kept the gripper open in every chunk (0 of 12 successes, all
"knocked off" at 2,000 steps, the motion itself learned to ~1 cm). The teleoperator's real
continuation of the last action is to keep the hand closed and still — exactly the copy LeRobot
already puts there — so it is trained on instead of masked."""


@dataclass
class TrainReport:
    """What :func:`train` did. ``checkpoint`` is the newest ``pretrained_model`` directory (what
    ``ACTPolicy.from_pretrained`` and :class:`~harvest_bt.learning.policies.LeRobotPolicy` load)."""

    method: str
    out_dir: Path
    checkpoint: Path
    start_step: int
    step: int
    optimizer_steps: int
    seconds: float
    sec_per_step: float
    n_params: int
    final_loss: float | None
    history: list[dict] = field(default_factory=list)
    checkpoints: list[Path] = field(default_factory=list)

    def summary(self) -> str:
        loss = "n/a" if self.final_loss is None else f"{self.final_loss:.4f}"
        return (f"{self.method}: steps {self.start_step}→{self.step} in {self.seconds:.1f} s "
                f"({self.sec_per_step:.3f} s/step), {self.n_params / 1e6:.1f} M params, loss {loss}; "
                f"checkpoint {self.checkpoint}")


def last_checkpoint(out_dir: str | Path) -> Path | None:
    """The newest step directory of a training run (``OUT/checkpoints/last`` resolved), or None."""
    from lerobot.utils.constants import CHECKPOINTS_DIR, LAST_CHECKPOINT_LINK

    last = Path(out_dir) / CHECKPOINTS_DIR / LAST_CHECKPOINT_LINK
    return last.resolve() if last.exists() else None


#: The checkpoints that ship with harvest-bt (compact fp16 copies, each with a MODEL_CARD.md saying
#: how it was made), named ``shipped:<name>`` wherever a checkpoint path is taken.
SHIPPED_DIR = Path(__file__).resolve().parent.parent / "models"
SHIPPED_PREFIX = "shipped:"


def shipped_names() -> list[str]:
    """The names of the shipped checkpoints (folders of :data:`SHIPPED_DIR` with a ``config.json``)."""
    if not SHIPPED_DIR.is_dir():
        return []
    return sorted(d.name for d in SHIPPED_DIR.iterdir() if (d / "config.json").is_file())


def shipped_checkpoint(name: str) -> Path:
    """The folder of shipped checkpoint ``name``; one-line FileNotFoundError naming those there are."""
    names = shipped_names()
    if name not in names:
        raise FileNotFoundError(f"no shipped checkpoint {name!r} (shipped: {', '.join(names) or 'none'}; "
                                f"they live in {SHIPPED_DIR})")
    return SHIPPED_DIR / name


def resolve_pretrained_dir(path: str | Path) -> Path:
    """The ``pretrained_model`` directory (``config.json`` + ``model.safetensors``) meant by ``path``:
    ``shipped:<name>`` (:func:`shipped_checkpoint`), a directory itself, a step directory holding one,
    or a training output directory (its last checkpoint). Raises FileNotFoundError with one line when
    there is none."""
    from lerobot.utils.constants import PRETRAINED_MODEL_DIR

    p = shipped_checkpoint(str(path)[len(SHIPPED_PREFIX):]) if str(path).startswith(SHIPPED_PREFIX) \
        else Path(path).expanduser()
    if not p.exists():
        raise FileNotFoundError(f"ACT checkpoint not found: {p}")
    if not p.is_dir():
        raise FileNotFoundError(f"ACT checkpoint must be a directory: {p}")
    candidates = [p, p / PRETRAINED_MODEL_DIR]
    last = last_checkpoint(p)
    if last is not None:
        candidates.append(last / PRETRAINED_MODEL_DIR)
    for c in candidates:
        if (c / "config.json").is_file():
            if not (c / "model.safetensors").is_file():
                raise FileNotFoundError(f"{c} has config.json but no model.safetensors")
            return c
    raise FileNotFoundError(f"no LeRobot policy checkpoint (config.json + model.safetensors) in {p}, "
                            f"{p / PRETRAINED_MODEL_DIR} or {p}/checkpoints/last")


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
    (:func:`~.action_frames.chunk_targets`: every entry relative to the commanded pose at the frame,
    held past the episode's end) instead of the recorded per-step displacements; its normalisation
    statistics are :meth:`action_target_stats`.
    """

    def __init__(self, base, delta_indices: dict[str, list[int]], action_frame: str = "step",
                 image_transforms=None) -> None:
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

    def __getitem__(self, idx):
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


def image_augmentation(enable: bool):
    """LeRobot's own training-time image augmentation (``ImageTransformsConfig``'s defaults: up to 3
    of brightness, contrast, saturation, hue, sharpness jitter and a ±5°, ±5 % random affine), as
    ``lerobot-train --dataset.image_transforms.enable=true`` uses it, or ``None`` when off."""
    from lerobot.transforms.transforms import ImageTransforms, ImageTransformsConfig

    return ImageTransforms(ImageTransformsConfig(enable=True)) if enable else None


def open_dataset(repo_id: str, root: str | Path, config, fast_chunks: bool = True, action_frame: str = "step",
                 augment: bool = False):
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


def _set_seed(seed: int) -> None:
    from lerobot.utils.random_utils import set_seed

    set_seed(seed)


def _train_pipeline_config(config, dataset_root: Path, repo_id: str, out_dir: Path, steps: int,
                           batch_size: int, seed: int, save_every: int, log_every: int,
                           num_workers: int, augment: bool = False):
    """LeRobot's TrainPipelineConfig for this run: saved as train_config.json in every checkpoint
    (what ``lerobot-train --config_path=... --resume=true`` reads) and used by LeRobot's dataset and
    optimiser factories. Built directly (``validate()`` parses sys.argv, so it is not called)."""
    from lerobot.configs.default import DatasetConfig
    from lerobot.configs.train import TrainPipelineConfig
    from lerobot.transforms.transforms import ImageTransformsConfig

    return TrainPipelineConfig(
        dataset=DatasetConfig(repo_id=repo_id, root=str(dataset_root), use_imagenet_stats=False,
                              image_transforms=ImageTransformsConfig(enable=augment)),
        policy=config,
        output_dir=out_dir,
        job_name=f"harvest-bt-{method_of(config)}",
        seed=seed,
        num_workers=num_workers,
        batch_size=batch_size,
        steps=steps,
        env_eval_freq=0,
        log_freq=log_every,
        save_freq=save_every,
        optimizer=config.get_optimizer_preset(),
        scheduler=config.get_scheduler_preset(),
    )


def train(dataset_root: str | Path, repo_id: str, out_dir: str | Path, method: str = "hp-act",
          steps: int = 10_000, batch_size: int = 8, lr: float | None = None, seed: int = 0,
          save_every: int = 1_000, log_every: int = 100, resume: bool = False, progress: bool = True,
          num_workers: int = 0, min_std: float = 1e-6, fast_chunks: bool = True, hold_after_end: bool = True,
          action_frame: str | None = None, augment: bool = False, init_from: str | Path | None = None,
          **config_overrides) -> TrainReport:
    """Train an ACT policy for ``method`` on the LeRobotDataset at ``dataset_root`` (on CPU).

    Checkpoints (LeRobot layout, see the module doc) every ``save_every`` steps and after the last;
    losses (loss, l1, kld) every ``log_every`` steps to the tqdm bar, ``OUT/train_log.jsonl`` and the
    report. ``resume=True`` continues from ``OUT/checkpoints/last``: weights, processors, optimizer
    state, RNG state, step count and the sampler's position are restored, so a run resumed at step 10
    and taken to 20 makes the same updates as one run straight to 20. The config of a resumed run is
    the checkpoint's (``method`` and ``config_overrides`` are ignored then); ``lr`` (default 1e-4,
    the policy preset's for diffusion) given to a resume sets the learning rate of every parameter
    group from there on — a step schedule, e.g. 1e-4 to step 7000 then 1e-5 (annealing: ACT's
    checkpoints at a constant 1e-4 scatter widely in closed-loop success) — recorded in
    ``OUT/harvest_bt_train.json`` as ``lr_schedule``.
    ``fast_chunks`` gathers the action chunks through :class:`ChunkedFrames` (same items, no
    decoding of 100 images per sample); ``False`` uses LeRobot's dataset indexing unchanged.
    ``hold_after_end`` (default) trains on the chunk steps past an episode's end as the episode's
    last action held — LeRobot copies that action there and masks it out of the loss
    (``action_is_pad``); here the mask is cleared (see :data:`HOLD_AFTER_END_WHY`). It is saved in
    ``OUT/harvest_bt_train.json``, and a resume keeps the run's setting.
    ``action_frame`` (:mod:`.action_frames`): "chunk" (default, None) learns every chunk entry
    relative to the commanded pose at the query, "step" the recorded per-step displacements; saved in
    ``harvest_bt_train.json`` (a resume keeps it) and with every checkpoint
    (:data:`~.action_frames.POLICY_META_FILE`), where the policy driver reads it.
    ``augment`` turns on LeRobot's image augmentation (:func:`image_augmentation`) for the training
    images; saved in ``harvest_bt_train.json`` and LeRobot's ``train_config.json`` (a resume keeps it).
    ``init_from`` (a checkpoint, as :func:`resolve_pretrained_dir` takes it) fine-tunes: a new run from
    step 0 that starts from that checkpoint's weights, config, action frame and processors — its
    normalisation statistics, which the weights were trained with, not the new dataset's — with a
    fresh optimizer at ``lr`` (default: the checkpoint's); e.g. on a merge of the original
    demonstrations and recovery demonstrations (:mod:`.handover`). A resume of a run trained on
    another dataset is refused.
    Deterministic for a seed on CPU as far as torch is (single process data loading by default).
    """
    import torch
    from lerobot.common.train_utils import (
        get_step_checkpoint_dir,
        load_training_state,
        save_checkpoint,
        should_save_checkpoint,
        update_last_checkpoint,
    )
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.datasets import EpisodeAwareSampler, compute_sampler_state
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.policies import make_policy, make_pre_post_processors
    from lerobot.utils.constants import PRETRAINED_MODEL_DIR
    from lerobot.utils.utils import cycle
    from tqdm import tqdm

    dataset_root, out_dir = Path(dataset_root).expanduser().resolve(), Path(out_dir).expanduser().resolve()
    if not (dataset_root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"no LeRobotDataset at {dataset_root} (meta/info.json missing)")
    if steps < 1 or batch_size < 1:
        raise ValueError(f"steps and batch_size must be ≥ 1, got {steps} and {batch_size}")

    resume_dir = init_dir = None
    settings_path = out_dir / TRAIN_SETTINGS_FILE
    if resume and init_from is not None:
        raise ValueError("init_from starts a new run from a checkpoint's weights; a resume continues its own run")
    if resume:
        resume_dir = last_checkpoint(out_dir)
        if resume_dir is None:
            raise FileNotFoundError(f"nothing to resume: {out_dir}/checkpoints/last does not exist")
        # runs from before this file existed masked the padding as LeRobot does, per-step actions
        previous = json.loads(settings_path.read_text()) if settings_path.is_file() else {}
        if previous.get("dataset") not in (None, str(dataset_root)):
            raise ValueError(f"{out_dir} was trained on {previous['dataset']}, not {dataset_root}: resume it on that "
                             f"dataset, or start a new run from its checkpoint with init_from (--init-from)")
        hold_after_end = bool(previous.get("hold_after_end", False))
        action_frame = previous.get("action_frame", "step")
        augment = bool(previous.get("augment", False))
    elif last_checkpoint(out_dir) is not None:
        raise FileExistsError(f"{out_dir} already holds checkpoints: pass resume=True (--resume) or "
                              "choose another output directory")
    if init_from is not None:
        init_dir = resolve_pretrained_dir(init_from)
        frame = read_action_frame(init_dir)
        if action_frame not in (None, frame):
            raise ValueError(f"{init_dir} predicts in the {frame!r} action frame; a fine-tune keeps it "
                             f"(action_frame {action_frame!r} given)")
        action_frame = frame
    action_frame = check_action_frame(action_frame or DEFAULT_ACTION_FRAME)

    _set_seed(seed)
    meta = LeRobotDatasetMetadata(repo_id, root=dataset_root)
    source_dir = resume_dir / PRETRAINED_MODEL_DIR if resume_dir is not None else init_dir
    if source_dir is not None:
        config = PreTrainedConfig.from_pretrained(source_dir)
        config.device = "cpu"
        config.pretrained_path = source_dir
        method = method_of(config)
        if init_dir is not None and lr is not None:  # a fresh optimizer: every group at lr, as a resume sets it
            if lr <= 0:
                raise ValueError(f"lr must be > 0, got {lr}")
            config.optimizer_lr, lr = float(lr), None
            if hasattr(config, "optimizer_lr_backbone"):
                config.optimizer_lr_backbone = config.optimizer_lr
    else:
        config = make_config(method, meta, chunk_size=config_overrides.pop("chunk_size", None),
                             n_action_steps=config_overrides.pop("n_action_steps", None), device="cpu",
                             lr=lr, **config_overrides)
        lr = None  # the config has it
    cfg = _train_pipeline_config(config, dataset_root, repo_id, out_dir, steps, batch_size, seed,
                                 save_every, log_every, num_workers, augment=augment)
    dataset = open_dataset(repo_id, dataset_root, config, fast_chunks=fast_chunks, action_frame=action_frame,
                           augment=augment)

    policy = make_policy(cfg=config, ds_meta=dataset.meta)  # loads the weights when resuming or fine-tuning
    if source_dir is not None:
        preprocessor, postprocessor = make_pre_post_processors(
            config, pretrained_path=str(source_dir),
            preprocessor_overrides={"device_processor": {"device": "cpu"}})
    else:
        from lerobot.configs.types import NormalizationMode

        features = {**config.input_features, **config.output_features}
        min_max = {k for k, f in features.items()
                   if config.normalization_mapping.get(f.type.value) is NormalizationMode.MIN_MAX}
        stats = dict(dataset.meta.stats)
        if action_frame == "chunk":
            stats[ACTION_KEY] = dataset.action_target_stats()
        stats = safe_stats(stats, set(features), min_std=min_std, min_max_keys=min_max)
        preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=stats)

    optimizer, lr_scheduler = _make_optimizer(cfg, policy)
    step = 0
    if resume_dir is not None:
        step, optimizer, lr_scheduler = load_training_state(resume_dir, optimizer, lr_scheduler)
        if lr is not None:
            if lr <= 0:
                raise ValueError(f"lr must be > 0, got {lr}")
            for group in optimizer.param_groups:
                group["lr"] = float(lr)
        if step >= steps:
            log.info("checkpoint is at step %d ≥ %d: nothing to train", step, steps)

    sampler = EpisodeAwareSampler(
        dataset.meta.episodes["dataset_from_index"], dataset.meta.episodes["dataset_to_index"],
        episode_indices_to_use=dataset.episodes, shuffle=True, seed=seed,
        drop_n_last_frames=int(getattr(config, "drop_n_last_frames", 0) or 0),
        absolute_to_relative_idx=dataset.absolute_to_relative_idx)
    if step > 0:
        sampler.load_state_dict(compute_sampler_state(step, len(sampler), batch_size, 1))
    # Its own generator: a DataLoader iterator otherwise draws its base seed from the global RNG at
    # every epoch, which would make a resumed run's dropout/VAE noise differ from an uninterrupted one.
    loader = torch.utils.data.DataLoader(dataset, batch_size=batch_size, sampler=sampler,
                                         num_workers=num_workers, drop_last=False,
                                         generator=torch.Generator().manual_seed(seed))
    batches = cycle(loader)
    grad_clip = cfg.optimizer.grad_clip_norm
    n_params = sum(p.numel() for p in policy.parameters())
    log_path = out_dir / "train_log.jsonl"
    out_dir.mkdir(parents=True, exist_ok=True)
    settings = json.loads(settings_path.read_text()) if settings_path.is_file() else {
        "method": method, "dataset": str(dataset_root), "seed": seed, "batch_size": batch_size,
        "hold_after_end": hold_after_end, "action_frame": action_frame, "augment": augment,
        **({"init_from": str(init_dir)} if init_dir is not None else {})}
    schedule = settings.setdefault("lr_schedule", [])
    current = sorted({float(g["lr"]) for g in optimizer.param_groups})
    if not schedule or schedule[-1]["lr"] != current:
        schedule.append({"from_step": step, "lr": current})
    settings_path.write_text(json.dumps(settings, indent=1))

    start_step, history, saved = step, [], []
    t0 = time.perf_counter()
    window: list[tuple[float, float, float]] = []
    bar = tqdm(total=steps, initial=step, desc=f"train {method}", unit="step", disable=not progress,
               dynamic_ncols=True)
    policy.train()
    try:
        while step < steps:
            batch = next(batches)
            for key in dataset.meta.camera_keys:
                if key in batch and batch[key].dtype == torch.uint8:
                    batch[key] = batch[key].to(torch.float32) / 255.0
            if hold_after_end and "action_is_pad" in batch:
                batch["action_is_pad"] = torch.zeros_like(batch["action_is_pad"])
            batch = preprocessor(batch)
            loss, out = policy.forward(batch)
            out = out or {}  # diffusion returns (loss, None)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), grad_clip if grad_clip > 0 else float("inf"))
            optimizer.step()
            optimizer.zero_grad()
            if lr_scheduler is not None:
                lr_scheduler.step()
            step += 1
            l, l1, kld = float(loss.item()), float(out.get("l1_loss", math.nan)), float(out.get("kld_loss", math.nan))
            if not math.isfinite(l):
                raise FloatingPointError(f"training loss is {l} at step {step}")
            window.append((l, l1, kld))
            bar.update(1)
            bar.set_postfix(loss=f"{l:.3f}", l1=f"{l1:.3f}", kld=f"{kld:.3f}", refresh=False)
            if (log_every > 0 and step % log_every == 0) or step == steps:
                a = np.mean(np.asarray(window), axis=0)
                rec = {"step": step, "loss": float(a[0]), "l1": _finite_or_none(a[1]),
                       "kld": _finite_or_none(a[2]),
                       "elapsed_s": round(time.perf_counter() - t0, 3)}
                history.append(rec)
                with log_path.open("a") as f:
                    f.write(json.dumps(rec) + "\n")
                window.clear()
            if should_save_checkpoint(step, save_every, steps):
                ckpt = get_step_checkpoint_dir(out_dir, steps, step)
                save_checkpoint(checkpoint_dir=ckpt, step=step, cfg=cfg, policy=policy, optimizer=optimizer,
                                scheduler=lr_scheduler, preprocessor=preprocessor,
                                postprocessor=postprocessor, num_processes=1, batch_size=batch_size)
                write_policy_meta(ckpt / PRETRAINED_MODEL_DIR, action_frame)
                update_last_checkpoint(ckpt)
                saved.append(ckpt)
                policy.train()
    finally:
        bar.close()
    seconds = time.perf_counter() - t0
    last = last_checkpoint(out_dir)
    if last is None:  # resumed at or past the final step with nothing new to save
        raise RuntimeError(f"no checkpoint in {out_dir}")
    done = step - start_step
    return TrainReport(
        method=method, out_dir=out_dir, checkpoint=last / PRETRAINED_MODEL_DIR, start_step=start_step,
        step=step, optimizer_steps=_optimizer_steps(optimizer), seconds=seconds,
        sec_per_step=seconds / done if done else 0.0, n_params=n_params,
        final_loss=history[-1]["loss"] if history else None, history=history, checkpoints=saved)


def _finite_or_none(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _make_optimizer(cfg, policy):
    """LeRobot's optimiser and scheduler for the config's preset (``make_optimizer_and_scheduler``),
    except that ACT's AdamW preset is built with torch's fused CPU kernel: the same update with the
    same hyperparameters (lr, betas, eps, weight decay; per-group backbone lr), ~4× faster here
    than the per-tensor loop torch uses by default on CPU (0.10 vs 0.42 s per step for 11 M params)."""
    import torch
    from lerobot.optim import AdamWConfig
    from lerobot.optim.factory import make_optimizer_and_scheduler

    from lerobot.optim import AdamConfig

    opt_cfg = cfg.optimizer
    fused = {AdamWConfig: torch.optim.AdamW, AdamConfig: torch.optim.Adam}.get(type(opt_cfg))
    if fused is not None and cfg.use_policy_training_preset:  # diffusion's preset is Adam
        optimizer = fused(policy.get_optim_params(), lr=opt_cfg.lr, betas=tuple(opt_cfg.betas),
                          eps=opt_cfg.eps, weight_decay=opt_cfg.weight_decay, fused=True)
        scheduler = cfg.scheduler.build(optimizer, cfg.steps) if cfg.scheduler is not None else None
        return optimizer, scheduler
    return make_optimizer_and_scheduler(cfg, policy)


def _optimizer_steps(optimizer) -> int:
    """AdamW's own step count (the same for every parameter it has updated)."""
    counts = [int(s["step"]) for s in optimizer.state.values() if "step" in s]
    return max(counts) if counts else 0


def export_compact(checkpoint_dir: str | Path, out_dir: str | Path, dtype: str = "float16") -> Path:
    """Write a shipping copy of a checkpoint: the weights in fp16 (half the size), the config and the
    processors (their statistics stay fp32) as they were, less the config's ``pretrained_path`` (the
    training machine's folder); no optimizer or training state.

    ``ACTPolicy.from_pretrained(out_dir)`` (and :class:`LeRobotPolicy`) load it as is: LeRobot loads
    ``model.safetensors`` with ``safetensors.torch.load_model`` → ``load_state_dict``, which copies
    each fp16 tensor into the fp32 parameter of a freshly built model, so the policy runs in fp32 with
    fp16-rounded weights (actions agree with the original to ~1e-3 relative). Tensors whose values
    do not fit fp16 are kept fp32. Returns ``out_dir``.
    """
    import torch
    from safetensors.torch import load_file, save_file

    src = resolve_pretrained_dir(checkpoint_dir)
    dst = Path(out_dir).expanduser()
    if dst.resolve() == src.resolve():
        raise ValueError("export_compact needs an output directory other than the checkpoint")
    target = {"float16": torch.float16, "bfloat16": torch.bfloat16}.get(dtype)
    if target is None:
        raise ValueError(f"dtype must be float16 or bfloat16, got {dtype!r}")
    dst.mkdir(parents=True, exist_ok=True)
    state = load_file(str(src / "model.safetensors"))
    limit = torch.finfo(target).max
    compact = {}
    for name, t in state.items():
        if t.is_floating_point() and t.dtype == torch.float32 and (t.numel() == 0 or t.abs().max() < limit):
            compact[name] = t.to(target).contiguous()
        else:
            compact[name] = t.contiguous()
    save_file(compact, str(dst / "model.safetensors"), metadata={"format": "pt", "harvest_bt": f"compact-{dtype}"})
    for f in src.iterdir():
        if f.name == "config.json":  # without the training machine's path, which would only mislead
            config = json.loads(f.read_text())
            config["pretrained_path"] = None
            (dst / f.name).write_text(json.dumps(config, indent=4) + "\n")
        elif f.is_file() and f.name not in ("model.safetensors", "train_config.json"):
            shutil.copy2(f, dst / f.name)
    return dst


__all__ = [
    "ACTION_KEY", "ALL_METHODS", "BASELINES", "DEFAULT_IMAGE_SHAPE", "DIFFUSION_DEFAULTS", "SMOLVLA_VLM",
    "SHIPPED_DIR", "SHIPPED_PREFIX", "shipped_checkpoint", "shipped_names", "find_local_model", "hf_cache_dir", "make_diffusion_config", "make_smolvla_config", "ENV_KEY", "IMAGE_KEY", "MASK_KEY", "METHODS", "MODEL_DEFAULTS",
    "NORMALIZATION_MAPPING_NAMES", "STATE_KEY", "ChunkedFrames", "TrainReport", "downscale", "export_compact",
    "last_checkpoint", "make_config", "method_inputs", "method_of", "open_dataset", "resolve_pretrained_dir",
    "safe_stats", "train",
]
