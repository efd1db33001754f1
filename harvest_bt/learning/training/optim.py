"""The optimiser of a training run: LeRobot's preset for the policy, with torch's fused kernel."""

from __future__ import annotations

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
