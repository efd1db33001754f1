"""The local Hugging Face hub cache, searched on disk only (nothing here contacts a hub).

SmolVLA (:mod:`.configuration_smolvla`) is built on a pretrained VLM; :func:`find_local_model` says
whether its snapshot is in the cache and where, so that the config can name that folder instead of
a hub repository.
"""

from __future__ import annotations

import os
from pathlib import Path


def hf_cache_dir() -> Path:
    """The local Hugging Face hub cache (HF_HUB_CACHE / HF_HOME honoured; ~/.cache/huggingface/hub)."""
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
