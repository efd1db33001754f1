"""The policy commands: train-policy (LeRobot's training loop, on any device, data-parallel through
accelerate) and export-policy (a compact copy for shipping)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from .common import UsageError, add_device_options, add_gpus_option, relaunch_data_parallel


def cmd_train_policy(args: argparse.Namespace) -> int:
    from harvest_bt.learning.collection.schema import REPO_ID
    from harvest_bt.learning.training.train import train

    launched = relaunch_data_parallel(args)  # --gpus N: accelerate launches this command N times
    if launched is not None:
        return launched
    try:
        report = train(Path(args.dataset), REPO_ID, Path(args.out), method=args.method,
                           steps=args.steps, batch_size=args.batch_size, seed=args.seed,
                           save_every=args.save_every, resume=args.resume, progress=True,
                           hold_after_end=not args.mask_padding, lr=args.lr,
                           action_frame=args.action_frame, augment=args.augment, init_from=args.init_from,
                           device=args.device, amp=args.amp, compile=args.compile, num_workers=args.num_workers)
    except (FileExistsError, FileNotFoundError, ValueError) as err:
        raise UsageError(str(err)) from err
    if os.environ.get("RANK", "0") == "0":  # one line for a data-parallel run, from its main process
        print(report.summary())
    return 0


def cmd_export_policy(args: argparse.Namespace) -> int:
    from harvest_bt.learning.training.export import export_compact

    try:
        out = export_compact(args.checkpoint, args.out, dtype=args.dtype)
    except (FileNotFoundError, ValueError) as err:
        raise UsageError(str(err)) from err
    size = (out / "model.safetensors").stat().st_size / 1e6
    print(f"wrote {out} ({args.dtype} weights, {size:.1f} MB; config and processors as trained)")
    return 0


def add_policy_commands(sub) -> None:
    """Register train-policy and export-policy on the CLI's subparsers."""
    p = sub.add_parser("train-policy", help="train a policy through LeRobot on collected demonstrations")
    p.add_argument("--dataset", required=True, help="the LeRobotDataset directory (harvest-bt collect)")
    p.add_argument("--method", default="hp-act", choices=("hp-act", "act-rgb", "act-mask", "diffusion", "smolvla"))
    p.add_argument("--steps", type=int, default=10_000)
    p.add_argument("--batch-size", type=int, default=8)
    p.add_argument("--save-every", type=int, default=1_000, help="checkpoint period (steps)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="output directory (LeRobot checkpoint layout)")
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint in --out")
    p.add_argument("--lr", type=float, default=None,
                   help="learning rate (default 1e-4 for ACT); with --resume: the rate from the checkpoint on; "
                        "with --init-from: the fine-tune's (default: the checkpoint's)")
    p.add_argument("--mask-padding", action="store_true",
                   help="mask the chunk steps past an episode's end out of the loss (LeRobot's default) instead of "
                        "training them as the held last action")
    p.add_argument("--action-frame", choices=("step", "chunk"), default=None,
                   help="learn each chunk entry relative to the pose at the query (chunk, the default) or to "
                        "the step before (step: the per-step actions as recorded); a resume or --init-from keeps "
                        "the run's")
    p.add_argument("--augment", action="store_true",
                   help="LeRobot's image augmentation on the training images (colour, sharpness, ±5° ±5%% affine); "
                        "a resume keeps the run's")
    p.add_argument("--init-from", metavar="CHECKPOINT",
                   help="fine-tune: start a new run from this checkpoint's weights, config and normalisation "
                        "(e.g. on demonstrations merged with recovery demonstrations); pair with a low --lr")
    add_device_options(p, training=True, loader=True)
    add_gpus_option(p)
    p.set_defaults(func=cmd_train_policy)

    p = sub.add_parser("export-policy", help="write a compact (fp16) copy of a policy checkpoint, for shipping")
    p.add_argument("checkpoint", help="a checkpoint: pretrained_model folder, step folder or training output")
    p.add_argument("--out", required=True, help="the folder to write (config, fp16 weights, processors)")
    p.add_argument("--dtype", choices=("float16", "bfloat16"), default="float16")
    p.set_defaults(func=cmd_export_policy)
