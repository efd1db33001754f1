"""What every `harvest-bt` command shares: the one-line usage error, the exit codes and the device options."""

from __future__ import annotations

import argparse

from harvest_bt.devices import AMP_CHOICES, DEVICE_CHOICES

EXIT_FAULT, EXIT_USAGE = 1, 2


def add_device_options(p: argparse.ArgumentParser, training: bool = False, loader: bool = False) -> None:
    """``--device``; for training also ``--amp``, and with ``loader`` ``--compile`` and ``--num-workers``
    (docs/design.md §8.4)."""
    p.add_argument("--device", default="auto" if training else None, metavar=DEVICE_CHOICES,
                   help="where the models run: auto (CUDA, then MPS, then the CPU), cpu, cuda, cuda:N, mps (default: "
                        + ("auto)" if training else "the profile's policy and detector device, else auto)"))
    if training:
        p.add_argument("--amp", choices=AMP_CHOICES, default="off",
                       help="mixed precision on CUDA: bf16, or fp16 with a gradient scaler (default off: fp32)")
    if loader:
        p.add_argument("--compile", action="store_true", help="torch.compile the model's forward pass")
        p.add_argument("--num-workers", type=int, default=None, metavar="N",
                       help="DataLoader workers (default: 0 on the CPU, up to 4 on an accelerator)")


class UsageError(Exception):
    """A one-line complaint about the command's input."""


def add_gpus_option(p: argparse.ArgumentParser) -> None:
    """``--gpus N``: data-parallel training on N GPUs (:func:`relaunch_data_parallel`)."""
    p.add_argument("--gpus", type=int, default=None, metavar="N",
                   help="data-parallel on N GPUs (accelerate launch; each takes --batch-size, a step sees N times as many)")


def relaunch_data_parallel(args: argparse.Namespace) -> int | None:
    """With ``--gpus N`` > 1 in a single process: run this same command under ``accelerate launch``
    on N GPUs (the arguments as given, less ``--gpus``) and return its exit status; None otherwise
    (this process trains: alone, or as one of the launched ones)."""
    import subprocess

    from harvest_bt.learning.training.distributed import launch_command, world_size

    if args.gpus is None or args.gpus <= 1 or world_size() > 1:
        return None
    given = args.argv
    argv = [a for i, a in enumerate(given)
            if a != "--gpus" and not a.startswith("--gpus=") and (i == 0 or given[i - 1] != "--gpus")]
    try:
        command = launch_command(args.gpus, argv)
    except ValueError as err:
        raise UsageError(str(err)) from err
    return subprocess.call(command)
