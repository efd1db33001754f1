"""A shipping copy of a checkpoint (``harvest-bt export-policy``): what ``harvest_bt/models`` holds."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from harvest_bt.policy.checkpoints import resolve_pretrained_dir


def export_compact(checkpoint_dir: str | Path, out_dir: str | Path, dtype: str = "float16") -> Path:
    """Write a shipping copy of a checkpoint: the weights in fp16 (half the size), the config and the
    processors (their statistics stay fp32) as they were, less the config's ``pretrained_path`` (the
    training machine's folder); no optimizer or training state.

    ``ACTPolicy.from_pretrained(out_dir)`` (and :class:`~harvest_bt.policy.lerobot.LeRobotPolicy`) load
    it as is: LeRobot loads ``model.safetensors`` with ``safetensors.torch.load_model`` →
    ``load_state_dict``, which copies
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
