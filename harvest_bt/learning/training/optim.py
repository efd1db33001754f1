"""The optimiser of a training run: LeRobot's preset for the policy, with torch's fused kernel.

The kernel is not a hyperparameter, but torch keeps it in the param groups (``fused``), and LeRobot
saves and reloads the param groups with a strict type check: ``lerobot-train --resume`` builds the
preset unfused (``fused: None``) and refuses a checkpoint saved fused (``fused: True``). So the
checkpoints are saved with the preset's value (:func:`lerobot_param_groups` around the save) and a
resume here loads either form (:func:`load_training_state`), then runs fused again.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def make_optimizer(cfg: Any, policy: Any) -> tuple[Any, Any]:
    """LeRobot's optimiser and scheduler for the config's preset (``make_optimizer_and_scheduler``),
    except that ACT's AdamW preset is built with torch's fused CPU kernel: the same update with the
    same hyperparameters (lr, betas, eps, weight decay; per-group backbone lr), ~4× faster here
    than the per-tensor loop torch uses by default on CPU (0.10 vs 0.42 s per step for 11 M params).
    Diffusion's Adam preset is fused the same way. ``cfg`` is the run's ``TrainPipelineConfig``."""
    import torch
    from lerobot.optim import AdamConfig, AdamWConfig
    from lerobot.optim.factory import make_optimizer_and_scheduler

    opt_cfg = cfg.optimizer
    fused = {AdamWConfig: torch.optim.AdamW, AdamConfig: torch.optim.Adam}.get(type(opt_cfg))
    if fused is not None and cfg.use_policy_training_preset:  # diffusion's preset is Adam
        optimizer = fused(policy.get_optim_params(), lr=opt_cfg.lr, betas=tuple(opt_cfg.betas),
                          eps=opt_cfg.eps, weight_decay=opt_cfg.weight_decay, fused=True)
        scheduler = cfg.scheduler.build(optimizer, cfg.steps) if cfg.scheduler is not None else None
        return optimizer, scheduler
    return make_optimizer_and_scheduler(cfg, policy)


def optimizer_steps(optimizer: Any) -> int:
    """The optimiser's own step count (the same for every parameter it has updated)."""
    counts = [int(s["step"]) for s in optimizer.state.values() if "step" in s]
    return max(counts) if counts else 0


@contextlib.contextmanager
def lerobot_param_groups(optimizer: Any) -> Iterator[None]:
    """Within the block the param groups say ``fused: None``, as LeRobot's own preset does (a save
    that ``lerobot-train --resume`` loads); the fused kernel is back after it."""
    fused = [group.get("fused") for group in optimizer.param_groups]
    for group in optimizer.param_groups:
        if group.get("fused"):
            group["fused"] = None
    try:
        yield
    finally:
        for group, value in zip(optimizer.param_groups, fused):
            group["fused"] = value


def load_training_state(resume_dir: Path, optimizer: Any, scheduler: Any) -> tuple[int, Any, Any]:
    """LeRobot's ``load_training_state`` into the fused optimiser, from a checkpoint saved in either
    form (LeRobot's ``fused: None``, or ``fused: True`` as harvest-bt saved before)."""
    from lerobot.common.train_utils import load_training_state as lerobot_load

    try:
        with lerobot_param_groups(optimizer):
            return lerobot_load(resume_dir, optimizer, scheduler)
    except TypeError:
        return lerobot_load(resume_dir, optimizer, scheduler)
