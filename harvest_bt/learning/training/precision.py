"""One optimiser update in the run's precision: fp32, or CUDA autocast in bf16 or fp16 (with a gradient
scaler, as LeRobot's trainer does through accelerate; docs/design.md §8.4).

bf16 keeps fp32's exponent range, so its gradients need no scaling; fp16 does: the loss is scaled up
before ``backward`` and the gradients unscaled before clipping, and a step whose gradients overflowed
is skipped (the scaler lowers its scale and tries again on the next batch). The scaler's state (its
scale and growth tracker) is saved with every checkpoint and restored on resume, so a resumed fp16 run
steps as the unbroken one would: the policy's in ``training_state/grad_scaler.pt`` beside LeRobot's
optimiser state, the detector's in its ``state.pt``.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

from harvest_bt.devices import amp_dtype

#: the fp16 gradient scaler's state in a policy checkpoint's ``training_state/``
SCALER_FILE = "grad_scaler.pt"


class Precision:
    """``amp`` ("off", "bf16", "fp16"; checked for ``device`` by :func:`~harvest_bt.devices.check_amp`)."""

    def __init__(self, amp: str, device: str) -> None:
        import torch

        self.amp, self.device = amp, device
        self.dtype = amp_dtype(amp)
        device_type = device.split(":")[0]
        self.scaler = torch.amp.GradScaler(device_type) if amp == "fp16" else None

    def state_dict(self) -> dict[str, Any] | None:
        """The scaler's state (None without a scaler: fp32 and bf16 have nothing to keep)."""
        return None if self.scaler is None else self.scaler.state_dict()

    def load_state_dict(self, state: dict[str, Any] | None) -> bool:
        """Restore a saved scaler state; False when there is none to restore (or no scaler, e.g. a
        run saved in fp16 resumed in bf16), and the scaler then starts from its default scale."""
        if self.scaler is None or not state:
            return False
        self.scaler.load_state_dict(state)
        return True

    def save(self, folder: Path) -> None:
        """Write the scaler's state into ``folder`` (a checkpoint's ``training_state/``), if any."""
        import torch

        if self.scaler is not None:
            torch.save(self.scaler.state_dict(), Path(folder) / SCALER_FILE)

    def load(self, folder: Path) -> bool:
        """Restore the state :meth:`save` wrote into ``folder``; False when there is none."""
        import torch

        path = Path(folder) / SCALER_FILE
        if self.scaler is None or not path.is_file():
            return False
        return self.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))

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
