"""The SmolVLA baseline: LeRobot's ``SmolVLAConfig`` for a dataset (docs/design.md §8).

SmolVLA is built on a pretrained VLM (:data:`SMOLVLA_VLM`), which must be in the local Hugging Face
cache: :func:`make_smolvla_config` looks for it there (on disk only, :mod:`.hf_cache`) and
otherwise raises a one-line FileNotFoundError naming the model and the cache directory.

Nothing is downloaded, and no environment variable is set: the config's ``vlm_model_name`` is the
snapshot folder found in the cache, and LeRobot's SmolVLA loads the VLM, its processor and its
tokenizer from that folder (transformers' ``from_pretrained`` on a local directory never asks a
hub). Setting ``HF_HUB_OFFLINE`` here instead would not prevent downloads anyway: huggingface_hub
reads it once, when it is imported, which LeRobot has done long before a config is made.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

from .configuration import TAG, action_output, method_input_features
from .hf_cache import find_local_model, hf_cache_dir

#: The VLM SmolVLA is built on (``SmolVLAConfig.vlm_model_name``); it must be in the local HF cache.
SMOLVLA_VLM = "HuggingFaceTB/SmolVLM2-500M-Video-Instruct"


def make_smolvla_config(dataset_meta: Any, image_shape: Any = None, chunk_size: int | None = None,
                        n_action_steps: int | None = None, *, device: str = "cpu",
                        lr: float | None = None, cache_dir: str | Path | None = None, **overrides: Any) -> Any:
    """LeRobot's ``SmolVLAConfig`` on RGB + x_t (chunk 50, executes 50), when its pretrained VLM
    (``vlm_model_name``, :data:`SMOLVLA_VLM` by default: a hub repository id) is in the local HF cache
    (``cache_dir``, default :func:`~.hf_cache.hf_cache_dir`); otherwise a one-line FileNotFoundError
    naming the model and where it was looked for. The config names the snapshot folder found there
    as its ``vlm_model_name``, so building the policy reads the VLM from disk (see the module doc)."""
    vlm = overrides.pop("vlm_model_name", SMOLVLA_VLM)
    cache = Path(cache_dir) if cache_dir is not None else hf_cache_dir()
    snapshot = find_local_model(vlm, cache)
    if snapshot is None:
        raise FileNotFoundError(f"SmolVLA needs the pretrained VLM {vlm!r} in the local Hugging Face cache "
                                f"({cache}); not found — copy it there to train smolvla")
    if importlib.util.find_spec("transformers") is None:
        raise ImportError("the smolvla baseline needs the 'transformers' package "
                          "(pip install 'lerobot[smolvla]'); it is not installed")
    from lerobot.policies.smolvla.configuration_smolvla import SmolVLAConfig

    inputs = method_input_features("smolvla", dataset_meta, image_shape)
    params = {"chunk_size": 50 if chunk_size is None else chunk_size,
              "n_action_steps": 50 if n_action_steps is None else n_action_steps,
              "vlm_model_name": str(snapshot), "load_vlm_weights": True}
    params.update(overrides)
    params.update(device=device, push_to_hub=False, input_features=inputs,
                  output_features=action_output(), tags=[TAG, "smolvla"])
    if lr is not None:
        params["optimizer_lr"] = lr
    return SmolVLAConfig(**params)
