"""Data-parallel training over several processes, one per GPU, through accelerate — the library
LeRobot's own trainer uses for it (docs/design.md §8.4). The policy's trainer is described here; the
detector's (``train-detector --gpus N``, :mod:`harvest_bt.learning.detection.train`) works the same way.

A run is data-parallel when it is started by ``accelerate launch`` or ``torchrun`` (``WORLD_SIZE`` > 1),
e.g. ``accelerate launch --multi_gpu --num_processes 2 $(which harvest-bt) train-policy ...`` or
``harvest-bt train-policy --gpus 2 ...``, which launches that itself (on the CPU, for a test:
``torchrun --nproc_per_node 2 $(which harvest-bt) train-policy --device cpu ...``, gloo). Every process builds the same
run; accelerate wraps the policy for gradient all-reduce (DDP) and shards the batches (each process
takes its own ``batch_size``, so a step sees ``batch_size × processes`` samples); only the main
process logs and writes checkpoints, the others wait for it. The updates themselves (precision,
clipping, the fused optimiser) are the single-process ones (:mod:`.precision`).
"""

from __future__ import annotations

import os
import shutil
import sys
from typing import Any


def world_size() -> int:
    """The number of processes of this run (1 unless started by ``accelerate launch``/torchrun)."""
    return int(os.environ.get("WORLD_SIZE", "1"))


class DataParallel:
    """accelerate's ``Accelerator`` for this process: its device, rank and the wrapping."""

    def __init__(self, device: str, find_unused_parameters: bool = False) -> None:
        from accelerate import Accelerator
        from accelerate.utils import DistributedDataParallelKwargs

        # find_unused_parameters: for a model some of whose parameters a batch may leave without a
        # gradient (the detector's keypoint head on a batch without a labelled harvest point)
        kwargs = [DistributedDataParallelKwargs(find_unused_parameters=True)] if find_unused_parameters else None
        self.accelerator = Accelerator(cpu=device == "cpu", kwargs_handlers=kwargs)
        kind = self.accelerator.device.type
        self.device = f"cuda:{self.accelerator.device.index or 0}" if kind == "cuda" else kind
        self.processes = self.accelerator.num_processes
        self.rank = self.accelerator.process_index
        self.is_main = self.accelerator.is_main_process

    def wrap_model(self, model: Any) -> Any:
        """The model behind DDP (the same parameters): call it instead of ``model`` (or ``policy.forward``)."""
        return self.accelerator.prepare_model(model)

    def wrap_loader(self, loader: Any) -> Any:
        """The DataLoader sharded over the processes (even batches, as LeRobot's resume assumes)."""
        return self.accelerator.prepare_data_loader(loader)

    def wait(self) -> None:
        self.accelerator.wait_for_everyone()


def launch_command(gpus: int, argv: list[str]) -> list[str]:
    """The ``accelerate launch`` command that runs ``argv`` (this command's arguments, without
    ``--gpus``) on ``gpus`` GPUs; a one-line ValueError when the machine has fewer."""
    import torch

    have = torch.cuda.device_count() if torch.cuda.is_available() else 0
    if gpus > have:
        raise ValueError(f"--gpus {gpus}: this machine has {have} CUDA device(s)")
    launcher = shutil.which("accelerate") or os.path.join(os.path.dirname(sys.executable), "accelerate")
    return [launcher, "launch", "--num_processes", str(gpus), "--multi_gpu", sys.argv[0], *argv]
