"""One optimiser update in the run's precision: fp32, or CUDA autocast in bf16 or fp16 (with a gradient
scaler, as LeRobot's trainer does through accelerate; docs/design.md §8.4).

bf16 keeps fp32's exponent range, so its gradients need no scaling; fp16 does: the loss is scaled up
before ``backward`` and the gradients unscaled before clipping, and a step whose gradients overflowed
is skipped (the scaler lowers its scale and tries again on the next batch). The scaler's state is
not part of a checkpoint: a resumed fp16 run starts from the default scale, which settles within a
few hundred steps.
"""

from __future__ import annotations

import contextlib
from typing import Any

from harvest_bt.devices import amp_dtype


class Precision:
    """``amp`` ("off", "bf16", "fp16"; checked for ``device`` by :func:`~harvest_bt.devices.check_amp`)."""

    def __init__(self, amp: str, device: str) -> None:
        import torch

        self.amp, self.device = amp, device
        self.dtype = amp_dtype(amp)
        self.scaler = torch.amp.GradScaler("cuda") if amp == "fp16" else None

    def autocast(self) -> Any:
        """The context the forward pass runs in (autocast on CUDA, nothing in fp32)."""
        import torch

        if self.dtype is None:
            return contextlib.nullcontext()
        return torch.autocast(device_type="cuda", dtype=self.dtype)

    def update(self, loss: Any, optimizer: Any, parameters: Any, grad_clip: float) -> None:
        """``backward``, clip the gradients' norm to ``grad_clip`` (≤ 0: no clipping), step, zero."""
        import torch

        limit = grad_clip if grad_clip > 0 else float("inf")
        if self.scaler is None:
            loss.backward()
            torch.nn.utils.clip_grad_norm_(parameters, limit)
            optimizer.step()
        else:
            self.scaler.scale(loss).backward()
            self.scaler.unscale_(optimizer)
            torch.nn.utils.clip_grad_norm_(parameters, limit)
            self.scaler.step(optimizer)
            self.scaler.update()
        optimizer.zero_grad()
