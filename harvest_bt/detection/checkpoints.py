"""Detector checkpoints: a folder with ``detector.json`` (format, the network's
:class:`~.model.DetectorConfig`, how it was trained) and ``model.safetensors`` (the weights, fp32 or
the fp16 of a shipping copy).

Named wherever a detector checkpoint is taken as that folder, a ``train-detector`` output folder
(its ``best/``, else its latest ``model/``) or ``shipped:NAME`` (the folders of
``harvest_bt/models`` holding a ``detector.json``, each with a MODEL_CARD.md). Every failure to
find or load one is a :class:`DetectorCheckpointError` with one line naming the path.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .model import DetectorConfig, build_model

CONFIG_FILE = "detector.json"
WEIGHTS_FILE = "model.safetensors"
FORMAT = "harvest-bt detector 1"
SHIPPED_DIR = Path(__file__).resolve().parent.parent / "models"
SHIPPED_PREFIX = "shipped:"
#: the detector a learned-detector config without a checkpoint loads (the one that ships)
DEFAULT_DETECTOR = "shipped:hp-detector"
#: the sub-folders of a train-detector output that hold checkpoints, in the order they are preferred
RUN_CHECKPOINTS = ("best", "model")


class DetectorCheckpointError(RuntimeError):
    """A detector checkpoint that cannot be found or loaded (one line, naming the path)."""


def shipped_detectors() -> list[str]:
    """Names of the shipped detector checkpoints."""
    if not SHIPPED_DIR.is_dir():
        return []
    return sorted(d.name for d in SHIPPED_DIR.iterdir() if (d / CONFIG_FILE).is_file())


def resolve_detector(path: str | Path) -> Path:
    """The checkpoint folder meant by ``path`` (see the module doc)."""
    text = str(path)
    if text.startswith(SHIPPED_PREFIX):
        name = text[len(SHIPPED_PREFIX):]
        names = shipped_detectors()
        if name not in names:
            raise DetectorCheckpointError(f"no shipped detector {name!r} (shipped: {', '.join(names) or 'none'}; "
                                          f"they live in {SHIPPED_DIR})")
        return SHIPPED_DIR / name
    p = Path(path).expanduser()
    if not p.exists():
        raise DetectorCheckpointError(f"detector checkpoint not found: {p}")
    if not p.is_dir():
        raise DetectorCheckpointError(f"a detector checkpoint is a directory ({CONFIG_FILE} + {WEIGHTS_FILE}), "
                                      f"not a file: {p}")
    for candidate in [p] + [p / sub for sub in RUN_CHECKPOINTS]:
        if (candidate / CONFIG_FILE).is_file():
            if not (candidate / WEIGHTS_FILE).is_file():
                raise DetectorCheckpointError(f"{candidate} has {CONFIG_FILE} but no {WEIGHTS_FILE}")
            return candidate
    raise DetectorCheckpointError(f"no detector checkpoint ({CONFIG_FILE} + {WEIGHTS_FILE}) in {p} or its "
                                  f"{'/, '.join(RUN_CHECKPOINTS)}/")


def read_meta(folder: Path) -> dict[str, Any]:
    """The checkpoint's ``detector.json``, checked for its format and config."""
    path = folder / CONFIG_FILE
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DetectorCheckpointError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or not isinstance(meta.get("config"), dict):
        raise DetectorCheckpointError(f"{path}: not a harvest-bt detector checkpoint (format {FORMAT!r} with a config)")
    try:
        DetectorConfig.from_dict(meta["config"])
    except (TypeError, ValueError) as e:
        raise DetectorCheckpointError(f"{path}: {e}") from None
    return meta


def load_detector(path: str | Path):
    """(model in eval mode, fp32, on the CPU; its DetectorConfig; the checkpoint's metadata)."""
    import torch
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    folder = resolve_detector(path)
    meta = read_meta(folder)
    config = DetectorConfig.from_dict(meta["config"])
    model = build_model(config)
    weights = folder / WEIGHTS_FILE
    try:
        state = load_file(str(weights))
    except (SafetensorError, OSError, ValueError) as e:
        raise DetectorCheckpointError(f"{weights}: cannot be read ({str(e).splitlines()[0]})") from None
    expected = model.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    if missing or unexpected:
        raise DetectorCheckpointError(f"{weights}: weights do not fit a {config.backbone} detector "
                                      f"({len(missing)} missing, {len(unexpected)} unexpected, e.g. "
                                      f"{(missing or unexpected)[0]})")
    bad = [k for k, v in state.items() if tuple(v.shape) != tuple(expected[k].shape)]
    if bad:
        raise DetectorCheckpointError(f"{weights}: {bad[0]} has shape {tuple(state[bad[0]].shape)}, "
                                      f"the network needs {tuple(expected[bad[0]].shape)}")
    model.load_state_dict({k: v.to(expected[k].dtype) for k, v in state.items()})
    model.eval()
    if not all(torch.isfinite(p).all() for p in model.parameters()):
        raise DetectorCheckpointError(f"{weights}: holds NaN or infinite weights")
    return model, config, meta


def save_detector(model, config: DetectorConfig, folder: str | Path, training: dict[str, Any] | None = None,
                  dtype: str = "float32") -> Path:
    """Write ``model`` as a checkpoint folder (atomically per file); ``dtype`` "float16" for a
    shipping copy (BatchNorm counters stay integers)."""
    import torch
    from safetensors.torch import save_file

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    target = {"float32": torch.float32, "float16": torch.float16}[dtype]
    state = {k: (v.detach().to(target) if v.is_floating_point() else v.detach()).contiguous().cpu()
             for k, v in model.state_dict().items()}
    tmp = folder / (WEIGHTS_FILE + ".tmp")
    save_file(state, str(tmp))
    tmp.replace(folder / WEIGHTS_FILE)
    meta = {"format": FORMAT, "config": config.to_dict(), "dtype": dtype, "training": training or {}}
    tmp = folder / (CONFIG_FILE + ".tmp")
    tmp.write_text(json.dumps(meta, indent=2), encoding="utf-8")
    tmp.replace(folder / CONFIG_FILE)
    return folder
