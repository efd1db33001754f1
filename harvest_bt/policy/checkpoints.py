"""Where a checkpoint is, and what it was made for.

A checkpoint is LeRobot's ``pretrained_model`` folder (``config.json``, ``model.safetensors``, the
pre/post processors; harvest-bt adds ``harvest_bt_policy.json``, :mod:`.action_frames`). It is named
wherever a checkpoint path is taken as that folder, a step folder holding one, a training run's
output folder (its ``checkpoints/last``) or ``shipped:NAME``, one of the checkpoints that ship with
harvest-bt (compact fp16 copies in ``harvest_bt/models``, each with a MODEL_CARD.md saying how it
was made). :func:`method_of` reads the method back from the config's tags.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from .features import MASK_KEY

if TYPE_CHECKING:
    from lerobot.configs.policies import PreTrainedConfig

#: The ACT methods (HarvestPoint-ACT and its two ACT baselines).
METHODS = ("hp-act", "act-rgb", "act-mask")
#: The other LeRobot policies compared against (docs/design.md §8).
BASELINES = ("diffusion", "smolvla")
ALL_METHODS = METHODS + BASELINES

#: The checkpoints that ship with harvest-bt, named ``shipped:<name>`` wherever a checkpoint path is taken.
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


def last_checkpoint(out_dir: str | Path) -> Path | None:
    """The newest step directory of a training run (``OUT/checkpoints/last`` resolved), or None."""
    from lerobot.utils.constants import CHECKPOINTS_DIR, LAST_CHECKPOINT_LINK

    last = Path(out_dir) / CHECKPOINTS_DIR / LAST_CHECKPOINT_LINK
    return last.resolve() if last.exists() else None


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


def method_of(config: PreTrainedConfig) -> str:
    """The method a config was made for (its tag; inferred from the inputs for foreign checkpoints)."""
    for tag in config.tags or []:
        if tag in ALL_METHODS:
            return tag
    if getattr(config, "type", "act") in BASELINES:
        return config.type
    if MASK_KEY in (config.input_features or {}):
        return "act-mask"
    return "hp-act" if config.env_state_feature is not None else "act-rgb"
