"""Where the models run: the ``--device`` and ``--amp`` choices of training, evaluation and runs
(docs/design.md §8.4).

``auto`` picks CUDA, then Apple's MPS, then the CPU; ``cuda`` is the current CUDA device, ``cuda:N``
the N-th. A device the machine lacks is a one-line ValueError naming what there is. Mixed precision
(``amp``: ``bf16``, or ``fp16`` with a gradient scaler) is a CUDA feature here: on the CPU and MPS
it is refused rather than silently ignored. torch is imported when a function is called, so
importing this module stays cheap.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

#: what ``--device`` accepts
DEVICE_CHOICES = "auto|cpu|cuda|cuda:N|mps"
#: what ``--amp`` accepts (``off``: full fp32)
AMP_CHOICES = ("off", "bf16", "fp16")


@dataclass(frozen=True)
class Accelerators:
    """What the machine offers: CUDA devices (their count) and MPS."""

    cuda_devices: int
    mps: bool

    @classmethod
    def here(cls) -> Accelerators:
        import torch

        cuda = torch.cuda.device_count() if torch.cuda.is_available() else 0
        mps = bool(getattr(torch.backends, "mps", None) and torch.backends.mps.is_available())
        return cls(cuda_devices=cuda, mps=mps)


def resolve_device(spec: str | None = "auto", available: Accelerators | None = None) -> str:
    """The torch device string for ``spec`` (one of :data:`DEVICE_CHOICES`; None is ``auto``):
    ``cuda:N``, ``mps`` or ``cpu``. ValueError, one line, for a malformed or absent device."""
    spec = "auto" if spec is None else str(spec).strip().lower()
    have = available or Accelerators.here()
    if spec == "auto":
        return "cuda:0" if have.cuda_devices else "mps" if have.mps else "cpu"
    if spec == "cpu":
        return "cpu"
    if spec == "mps":
        if not have.mps:
            raise ValueError(f"device 'mps' is not available here ({_what_there_is(have)})")
        return "mps"
    match = re.fullmatch(r"cuda(?::(\d+))?", spec)
    if match is None:
        raise ValueError(f"device {spec!r} is not one of {DEVICE_CHOICES}")
    index = int(match.group(1) or 0)
    if index >= have.cuda_devices:
        raise ValueError(f"device {spec!r} is not available here ({_what_there_is(have)})")
    return f"cuda:{index}"


def _what_there_is(have: Accelerators) -> str:
    parts = [f"{have.cuda_devices} CUDA device(s)" if have.cuda_devices else "no CUDA device"]
    parts.append("MPS" if have.mps else "no MPS")
    return ", ".join(parts) + "; the CPU is always there"


def check_amp(amp: str | None, device: str) -> str:
    """``amp`` (one of :data:`AMP_CHOICES`; None is ``off``) if ``device`` supports it, else a one-line
    ValueError: mixed precision needs CUDA (bf16 also a GPU that has it)."""
    amp = "off" if amp is None else str(amp).lower()
    if amp not in AMP_CHOICES:
        raise ValueError(f"amp {amp!r} is not one of {', '.join(AMP_CHOICES)}")
    if amp == "off":
        return amp
    if not device.startswith("cuda"):
        raise ValueError(f"amp {amp!r} needs a CUDA device (the run is on {device}); leave amp off")
    if amp == "bf16":
        import torch

        if not torch.cuda.is_bf16_supported():
            raise ValueError(f"amp 'bf16': {torch.cuda.get_device_name(device)} has no bf16; use fp16")
    return amp


def amp_dtype(amp: str):
    """The autocast dtype of a checked ``amp`` (None when off)."""
    import torch

    return {"off": None, "bf16": torch.bfloat16, "fp16": torch.float16}[amp]


def describe_device(device: str) -> str:
    """For the first line of a command: the device and what it is (``cuda:0 (NVIDIA H100 …)``,
    ``cpu (2 threads)``)."""
    import torch

    if device.startswith("cuda"):
        return f"{device} ({torch.cuda.get_device_name(device)})"
    if device == "mps":
        return "mps (Apple GPU)"
    return f"cpu ({torch.get_num_threads()} threads)"


def default_loader_workers(device: str) -> int:
    """DataLoader workers for a training run on ``device``: none on the CPU (the main process's
    threads already use every core for the model), up to 4 on an accelerator, whose steps would
    otherwise wait on decoding and collation."""
    if device == "cpu":
        return 0
    return max(0, min(4, (os.cpu_count() or 1) - 1))
