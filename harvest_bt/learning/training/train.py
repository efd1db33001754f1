"""Training a policy through LeRobot 0.6 (``harvest-bt train-policy``; docs/design.md §8).

Everything is LeRobot's own machinery, assembled as ``lerobot-train`` assembles it:

- the config: one per method (:func:`~.factory.make_config`: :mod:`.configuration_act`,
  :mod:`.configuration_diffusion`, :mod:`.configuration_smolvla`);
- the policy: built by ``lerobot.policies.make_policy`` from the dataset metadata;
- the processors: ``make_pre_post_processors(config, dataset_stats=...)`` (rename → batch → device →
  normalise; unnormalise → cpu) with the statistics of :func:`~.normalization.training_stats`, saved
  next to the weights so ``from_pretrained`` gets them back;
- the optimiser: ``config.get_optimizer_preset()`` (AdamW, weight decay 1e-4, grad-clip 10) on
  ``policy.get_optim_params()``, built as LeRobot's ``make_optimizer_and_scheduler`` does but with
  torch's fused AdamW kernel (:func:`~.optim.make_optimizer`: same update, ~4× faster on CPU); ACT
  has no scheduler preset;
- the data: ``LeRobotDataset`` with ``delta_timestamps`` for the action chunk from
  ``config.action_delta_indices`` (``resolve_delta_timestamps``, as ``make_dataset`` does), the chunk
  gathered from memory by :class:`~.data.ChunkedFrames`; LeRobot's ``EpisodeAwareSampler`` seeded
  from the run seed;
- checkpoints: ``lerobot.common.train_utils.save_checkpoint`` — LeRobot's layout, so
  ``lerobot-train --resume`` and ``ACTPolicy.from_pretrained`` read them::

      OUT/checkpoints/000010/pretrained_model/   config.json, model.safetensors, train_config.json,
                                                 policy_preprocessor*.json|safetensors,
                                                 policy_postprocessor*.json|safetensors,
                                                 harvest_bt_policy.json (the action frame)
      OUT/checkpoints/000010/training_state/     optimizer state + param groups, rng state, step
      OUT/checkpoints/last -> 000010             (symlink to the newest)
      OUT/harvest_bt_train.json                  harvest-bt's own settings of the run (a resume keeps them)
      OUT/train_log.jsonl                        the losses

:func:`train` goes in four steps: resolve the run (:func:`_resolve_run`: new, resumed or fine-tuned
from a checkpoint), build the policy and its processors and optimiser (:func:`_prepare`), step
(:func:`_train_loop`, one update per :func:`_step`), checkpoint (:func:`_save_checkpoint`).
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harvest_bt.devices import check_amp, default_loader_workers, describe_device, resolve_device
from harvest_bt.policy.action_frames import (DEFAULT_ACTION_FRAME, check_action_frame, read_action_frame,
                                             write_policy_meta)
from harvest_bt.policy.checkpoints import last_checkpoint, method_of, resolve_pretrained_dir

from .data import open_dataset
from .distributed import DataParallel, world_size
from .factory import make_config
from .normalization import training_stats
from .optim import load_training_state, lerobot_param_groups, make_optimizer, optimizer_steps
from .precision import Precision

log = logging.getLogger(__name__)

#: harvest-bt's own training settings next to LeRobot's checkpoints (what a resume must keep)
TRAIN_SETTINGS_FILE = "harvest_bt_train.json"

HOLD_AFTER_END_WHY = """A demonstration ends when the gripper holds the fruit, about 3 control steps
after the close command, so every chunk's only closed-gripper targets are its last ~3 steps before
the episode's end; LeRobot masks the steps past the end out of the loss. Under ACT's L1 loss (the
conditional median) a 3-step event whose timing the model knows to ±2 steps is never predicted:
trained that way, HarvestPoint-ACT kept the gripper open in every chunk (0 of 12 successes, all
"knocked off" at 2,000 steps, the motion itself learned to ~1 cm). The teleoperator's real
continuation of the last action is to keep the hand closed and still — exactly the copy LeRobot
already puts there — so it is trained on instead of masked."""


@dataclass
class TrainReport:
    """What :func:`train` did. ``checkpoint`` is the newest ``pretrained_model`` directory (what
    ``ACTPolicy.from_pretrained`` and :class:`~harvest_bt.policy.lerobot.LeRobotPolicy` load)."""

    method: str
    out_dir: Path
    checkpoint: Path
    start_step: int
    step: int
    optimizer_steps: int
    seconds: float
    sec_per_step: float
    n_params: int
    final_loss: float | None
    history: list[dict] = field(default_factory=list)
    checkpoints: list[Path] = field(default_factory=list)
    device: str = "cpu"      # where the updates ran (describe_device: with the GPU's name)
    amp: str = "off"
    processes: int = 1       # data-parallel processes (accelerate launch)

    def summary(self) -> str:
        loss = "n/a" if self.final_loss is None else f"{self.final_loss:.4f}"
        precision = ("" if self.amp == "off" else f", {self.amp}") + (
            "" if self.processes == 1 else f", {self.processes} processes")
        return (f"{self.method} on {self.device}{precision}: steps {self.start_step}→{self.step} in {self.seconds:.1f} s "
                f"({self.sec_per_step:.3f} s/step), {self.n_params / 1e6:.1f} M params, loss {loss}; "
                f"checkpoint {self.checkpoint}")


def train(dataset_root: str | Path, repo_id: str, out_dir: str | Path, method: str = "hp-act",
          steps: int = 10_000, batch_size: int = 8, lr: float | None = None, seed: int = 0,
          save_every: int = 1_000, log_every: int = 100, resume: bool = False, progress: bool = True,
          num_workers: int | None = None, min_std: float = 1e-6, fast_chunks: bool = True, hold_after_end: bool = True,
          action_frame: str | None = None, augment: bool = False, init_from: str | Path | None = None,
          device: str | None = "auto", amp: str | None = None, compile: bool = False,
          **config_overrides: Any) -> TrainReport:
    """Train an ACT policy for ``method`` on the LeRobotDataset at ``dataset_root``.

    ``device`` (:func:`~harvest_bt.devices.resolve_device`: ``auto`` picks CUDA, then MPS, then the
    CPU), ``amp`` (mixed precision on CUDA: "bf16", or "fp16" with a gradient scaler; :mod:`.precision`)
    and ``compile`` (``torch.compile`` of the policy's forward pass) say where and how the updates
    run; ``num_workers`` (None: :func:`~harvest_bt.devices.default_loader_workers`, 0 on the CPU)
    feeds them, with pinned memory on CUDA. The device and precision of every session of the run are
    recorded in ``harvest_bt_train.json`` (``devices``); a resume may run on another device.

    Checkpoints (LeRobot layout, see the module doc) every ``save_every`` steps and after the last;
    losses (loss, l1, kld) every ``log_every`` steps to the tqdm bar, ``OUT/train_log.jsonl`` and the
    report. ``resume=True`` continues from ``OUT/checkpoints/last``: weights, processors, optimizer
    state, RNG state, step count and the sampler's position are restored, so a run resumed at step 10
    and taken to 20 makes the same updates as one run straight to 20. The config of a resumed run is
    the checkpoint's (``method`` and ``config_overrides`` are ignored then); ``lr`` (default 1e-4,
    the policy preset's for diffusion) given to a resume sets the learning rate of every parameter
    group from there on — a step schedule, e.g. 1e-4 to step 7000 then 1e-5 (annealing: ACT's
    checkpoints at a constant 1e-4 scatter widely in closed-loop success) — recorded in
    ``OUT/harvest_bt_train.json`` as ``lr_schedule``.
    ``fast_chunks`` gathers the action chunks through :class:`~.data.ChunkedFrames` (same items, no
    decoding of 100 images per sample); ``False`` uses LeRobot's dataset indexing unchanged.
    ``hold_after_end`` (default) trains on the chunk steps past an episode's end as the episode's
    last action held — LeRobot copies that action there and masks it out of the loss
    (``action_is_pad``); here the mask is cleared (see :data:`HOLD_AFTER_END_WHY`). It is saved in
    ``OUT/harvest_bt_train.json``, and a resume keeps the run's setting.
    ``action_frame`` (:mod:`harvest_bt.policy.action_frames`): "chunk" (default, None) learns every
    chunk entry relative to the commanded pose at the query, "step" the recorded per-step
    displacements; saved in ``harvest_bt_train.json`` (a resume keeps it) and with every checkpoint
    (:data:`~harvest_bt.policy.action_frames.POLICY_META_FILE`), where the policy driver reads it.
    ``augment`` turns on LeRobot's image augmentation (:func:`~.data.image_augmentation`) for the
    training images; saved in ``harvest_bt_train.json`` and LeRobot's ``train_config.json`` (a resume
    keeps it).
    ``init_from`` (a checkpoint, as :func:`~harvest_bt.policy.checkpoints.resolve_pretrained_dir`
    takes it) fine-tunes: a new run from step 0 that starts from that checkpoint's weights, config,
    action frame and processors — its normalisation statistics, which the weights were trained with,
    not the new dataset's — with a fresh optimizer at ``lr`` (default: the checkpoint's); e.g. on a
    merge of the original demonstrations and recovery demonstrations
    (:mod:`harvest_bt.learning.collection.handover`). A resume of a run trained on another dataset
    is refused.
    Deterministic for a seed on one device as far as torch is (a resume on the same device stays
    exact); across devices the kernels differ, so runs agree only to rounding (docs/design.md §8.4).
    """
    from lerobot.utils.constants import PRETRAINED_MODEL_DIR

    dataset_root, out_dir = Path(dataset_root).expanduser().resolve(), Path(out_dir).expanduser().resolve()
    if not (dataset_root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"no LeRobotDataset at {dataset_root} (meta/info.json missing)")
    if steps < 1 or batch_size < 1:
        raise ValueError(f"steps and batch_size must be ≥ 1, got {steps} and {batch_size}")
    device = resolve_device(device)
    parallel = DataParallel(device) if world_size() > 1 else None  # under accelerate launch
    if parallel is not None:
        device = parallel.device
    amp = check_amp(amp, device)
    if num_workers is None:
        num_workers = default_loader_workers(device)
    start = _resolve_run(out_dir, dataset_root, resume, init_from, hold_after_end, action_frame, augment)
    run = _prepare(start, dataset_root, repo_id, out_dir, method, steps, batch_size, lr, seed, save_every,
                   log_every, num_workers, min_std, fast_chunks, config_overrides, device, parallel)
    run.precision = Precision(amp, device)
    if start.resume_dir is not None:
        from lerobot.utils.constants import TRAINING_STATE_DIR

        run.precision.load(start.resume_dir / TRAINING_STATE_DIR)
    run.cfg.policy.use_amp = amp != "off"  # what train_config.json says of the run
    forward = parallel.wrap_model(run.policy) if parallel is not None else run.policy.forward
    if compile:
        import torch

        forward = torch.compile(forward)
    run.forward = forward
    if run.is_main:
        _record_settings(run, start, dataset_root, seed, batch_size)
    start_step = run.step
    history, saved, seconds = _train_loop(run, steps, save_every, log_every, progress and run.is_main)
    last = last_checkpoint(out_dir)
    if last is None:  # resumed at or past the final step with nothing new to save
        raise RuntimeError(f"no checkpoint in {out_dir}")
    done = run.step - start_step
    return TrainReport(
        method=run.method, out_dir=out_dir, checkpoint=last / PRETRAINED_MODEL_DIR, start_step=start_step,
        step=run.step, optimizer_steps=optimizer_steps(run.optimizer), seconds=seconds,
        sec_per_step=seconds / done if done else 0.0, n_params=sum(p.numel() for p in run.policy.parameters()),
        final_loss=history[-1]["loss"] if history else None, history=history, checkpoints=saved,
        device=describe_device(device), amp=amp, processes=parallel.processes if parallel is not None else 1)


# -- the run: new, resumed or fine-tuned ---------------------------------------------------------------------


@dataclass
class _Start:
    """Where a run starts: from nothing, from its own last checkpoint (``resume_dir``, a step
    directory) or from another checkpoint's weights (``init_dir``, a ``pretrained_model`` folder),
    with the harvest-bt settings it trains under (a resume's are the run's own)."""

    resume_dir: Path | None
    init_dir: Path | None
    hold_after_end: bool
    action_frame: str
    augment: bool

    @property
    def source_dir(self) -> Path | None:
        """The ``pretrained_model`` folder the config, weights and processors come from (None: new)."""
        from lerobot.utils.constants import PRETRAINED_MODEL_DIR

        return self.resume_dir / PRETRAINED_MODEL_DIR if self.resume_dir is not None else self.init_dir


def _resolve_run(out_dir: Path, dataset_root: Path, resume: bool, init_from: str | Path | None,
                 hold_after_end: bool, action_frame: str | None, augment: bool) -> _Start:
    """The run's start, checked: a resume needs a checkpoint and its dataset, a new run an output
    directory without checkpoints, a fine-tune keeps its checkpoint's action frame."""
    resume_dir = init_dir = None
    settings_path = out_dir / TRAIN_SETTINGS_FILE
    if resume and init_from is not None:
        raise ValueError("init_from starts a new run from a checkpoint's weights; a resume continues its own run")
    if resume:
        resume_dir = last_checkpoint(out_dir)
        if resume_dir is None:
            raise FileNotFoundError(f"nothing to resume: {out_dir}/checkpoints/last does not exist")
        # runs from before this file existed masked the padding as LeRobot does, per-step actions
        previous = json.loads(settings_path.read_text()) if settings_path.is_file() else {}
        if previous.get("dataset") not in (None, str(dataset_root)):
            raise ValueError(f"{out_dir} was trained on {previous['dataset']}, not {dataset_root}: resume it on that "
                             f"dataset, or start a new run from its checkpoint with init_from (--init-from)")
        hold_after_end = bool(previous.get("hold_after_end", False))
        action_frame = previous.get("action_frame", "step")
        augment = bool(previous.get("augment", False))
    elif last_checkpoint(out_dir) is not None:
        raise FileExistsError(f"{out_dir} already holds checkpoints: pass resume=True (--resume) or "
                              "choose another output directory")
    if init_from is not None:
        init_dir = resolve_pretrained_dir(init_from)
        frame = read_action_frame(init_dir)
        if action_frame not in (None, frame):
            raise ValueError(f"{init_dir} predicts in the {frame!r} action frame; a fine-tune keeps it "
                             f"(action_frame {action_frame!r} given)")
        action_frame = frame
    return _Start(resume_dir=resume_dir, init_dir=init_dir, hold_after_end=hold_after_end,
                  action_frame=check_action_frame(action_frame or DEFAULT_ACTION_FRAME), augment=augment)


def _policy_config(start: _Start, method: str, meta: Any, lr: float | None,
                   config_overrides: dict[str, Any], device: str) -> tuple[Any, str, float | None]:
    """(the run's policy config, its method, the lr still to set on a resumed optimiser): the source
    checkpoint's config (a fine-tune's at ``lr`` when given), else :func:`~.factory.make_config`."""
    from lerobot.configs.policies import PreTrainedConfig

    source_dir = start.source_dir
    if source_dir is None:
        config = make_config(method, meta, chunk_size=config_overrides.pop("chunk_size", None),
                             n_action_steps=config_overrides.pop("n_action_steps", None), device=device,
                             lr=lr, **config_overrides)
        return config, method, None  # the config has the lr
    config = PreTrainedConfig.from_pretrained(source_dir)
    config.device = device  # this session's, whatever the checkpoint was trained on
    config.pretrained_path = source_dir
    if start.init_dir is not None and lr is not None:  # a fresh optimizer: every group at lr, as a resume sets it
        if lr <= 0:
            raise ValueError(f"lr must be > 0, got {lr}")
        config.optimizer_lr, lr = float(lr), None
        if hasattr(config, "optimizer_lr_backbone"):
            config.optimizer_lr_backbone = config.optimizer_lr
    return config, method_of(config), lr


def _train_pipeline_config(config: Any, dataset_root: Path, repo_id: str, out_dir: Path, steps: int,
                           batch_size: int, seed: int, save_every: int, log_every: int,
                           num_workers: int, augment: bool = False) -> Any:
    """LeRobot's TrainPipelineConfig for this run: saved as train_config.json in every checkpoint
    (what ``lerobot-train --config_path=... --resume=true`` reads) and used by LeRobot's dataset and
    optimiser factories. Built directly (``validate()`` parses sys.argv, so it is not called)."""
    from lerobot.configs.default import DatasetConfig
    from lerobot.configs.train import TrainPipelineConfig
    from lerobot.transforms.transforms import ImageTransformsConfig

    return TrainPipelineConfig(
        dataset=DatasetConfig(repo_id=repo_id, root=str(dataset_root), use_imagenet_stats=False,
                              image_transforms=ImageTransformsConfig(enable=augment)),
        policy=config,
        output_dir=out_dir,
        job_name=f"harvest-bt-{method_of(config)}",
        seed=seed,
        num_workers=num_workers,
        batch_size=batch_size,
        steps=steps,
        env_eval_freq=0,
        log_freq=log_every,
        save_freq=save_every,
        optimizer=config.get_optimizer_preset(),
        scheduler=config.get_scheduler_preset(),
    )


# -- the policy, its processors and optimiser, the batches ---------------------------------------------------


@dataclass
class _Run:
    """A training run ready to step (``step``: the updates made so far, a resume's included)."""

    method: str
    out_dir: Path
    cfg: Any                 # LeRobot's TrainPipelineConfig
    policy: Any
    preprocessor: Any
    postprocessor: Any
    optimizer: Any
    scheduler: Any
    batches: Iterator[dict]
    camera_keys: list[str]
    hold_after_end: bool
    action_frame: str
    step: int = 0
    precision: Precision | None = None   # set by train() before stepping
    forward: Any = None      # the policy's forward (behind DDP, compiled when asked), set by train()
    parallel: DataParallel | None = None

    @property
    def is_main(self) -> bool:
        """The process that logs and writes (the only one, unless data-parallel)."""
        return self.parallel is None or self.parallel.is_main


def _prepare(start: _Start, dataset_root: Path, repo_id: str, out_dir: Path, method: str, steps: int,
             batch_size: int, lr: float | None, seed: int, save_every: int, log_every: int, num_workers: int,
             min_std: float, fast_chunks: bool, config_overrides: dict[str, Any], device: str = "cpu",
             parallel: DataParallel | None = None) -> _Run:
    """Seed, then build the config, the dataset, the policy (the source checkpoint's weights when
    resuming or fine-tuning), its processors (the source's, else with :func:`~.normalization.
    training_stats`), the optimiser (a resume's state restored) and the batches, in the order that
    makes a seed give the same run."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.policies import make_policy, make_pre_post_processors
    from lerobot.utils.random_utils import set_seed

    set_seed(seed)
    meta = LeRobotDatasetMetadata(repo_id, root=dataset_root)
    config, method, lr = _policy_config(start, method, meta, lr, config_overrides, device)
    cfg = _train_pipeline_config(config, dataset_root, repo_id, out_dir, steps, batch_size, seed,
                                 save_every, log_every, num_workers, augment=start.augment)
    dataset = open_dataset(repo_id, dataset_root, config, fast_chunks=fast_chunks, action_frame=start.action_frame,
                           augment=start.augment)
    policy = make_policy(cfg=config, ds_meta=dataset.meta)  # loads the weights when resuming or fine-tuning
    if start.source_dir is not None:
        preprocessor, postprocessor = make_pre_post_processors(
            config, pretrained_path=str(start.source_dir),
            preprocessor_overrides={"device_processor": {"device": device}})
    else:
        preprocessor, postprocessor = make_pre_post_processors(
            config, dataset_stats=training_stats(config, dataset, start.action_frame, min_std=min_std))
    optimizer, scheduler, step = _optimizer(cfg, policy, start.resume_dir, lr, steps)
    return _Run(method=method, out_dir=out_dir, cfg=cfg, policy=policy, preprocessor=preprocessor,
                postprocessor=postprocessor, optimizer=optimizer, scheduler=scheduler,
                batches=_batches(dataset, config, seed, batch_size, num_workers, step, pin=device.startswith("cuda"),
                                 parallel=parallel), parallel=parallel,
                camera_keys=list(dataset.meta.camera_keys), hold_after_end=start.hold_after_end,
                action_frame=start.action_frame, step=step)


def _optimizer(cfg: Any, policy: Any, resume_dir: Path | None, lr: float | None, steps: int) -> tuple[Any, Any, int]:
    """(optimiser, scheduler, step): fresh (:func:`~.optim.make_optimizer`), or a resume's restored
    from its training state and set to ``lr`` when given."""
    optimizer, scheduler = make_optimizer(cfg, policy)
    step = 0
    if resume_dir is not None:
        step, optimizer, scheduler = load_training_state(resume_dir, optimizer, scheduler)
        if lr is not None:
            if lr <= 0:
                raise ValueError(f"lr must be > 0, got {lr}")
            for group in optimizer.param_groups:
                group["lr"] = float(lr)
        if step >= steps:
            log.info("checkpoint is at step %d ≥ %d: nothing to train", step, steps)
    return optimizer, scheduler, step


def _batches(dataset: Any, config: Any, seed: int, batch_size: int, num_workers: int, step: int,
             pin: bool = False, parallel: DataParallel | None = None) -> Iterator[dict]:
    """The run's batches without end: LeRobot's episode-aware sampler seeded from the run seed, at the
    position of ``step`` (a resume goes on where the run stopped)."""
    import torch
    from lerobot.datasets import EpisodeAwareSampler, compute_sampler_state
    from lerobot.utils.utils import cycle

    sampler = EpisodeAwareSampler(
        dataset.meta.episodes["dataset_from_index"], dataset.meta.episodes["dataset_to_index"],
        episode_indices_to_use=dataset.episodes, shuffle=True, seed=seed,
        drop_n_last_frames=int(getattr(config, "drop_n_last_frames", 0) or 0),
        absolute_to_relative_idx=dataset.absolute_to_relative_idx)
    processes = parallel.processes if parallel is not None else 1
    if step > 0:
        sampler.load_state_dict(compute_sampler_state(step, len(sampler), batch_size, processes))
    # Its own generator: a DataLoader iterator otherwise draws its base seed from the global RNG at
    # every epoch, which would make a resumed run's dropout/VAE noise differ from an uninterrupted one.
    loader = torch.utils.data.DataLoader(dataset, batch_size=batch_size, sampler=sampler,
                                         num_workers=num_workers, drop_last=False, pin_memory=pin,
                                         generator=torch.Generator().manual_seed(seed))
    return cycle(parallel.wrap_loader(loader) if parallel is not None else loader)


def _record_settings(run: _Run, start: _Start, dataset_root: Path, seed: int, batch_size: int) -> None:
    """Write :data:`TRAIN_SETTINGS_FILE` (a resume keeps the run's), with the learning rate from this
    step on appended to its ``lr_schedule`` when it changed."""
    run.out_dir.mkdir(parents=True, exist_ok=True)
    settings_path = run.out_dir / TRAIN_SETTINGS_FILE
    settings = json.loads(settings_path.read_text()) if settings_path.is_file() else {
        "method": run.method, "dataset": str(dataset_root), "seed": seed, "batch_size": batch_size,
        "hold_after_end": start.hold_after_end, "action_frame": start.action_frame, "augment": start.augment,
        **({"init_from": str(start.init_dir)} if start.init_dir is not None else {})}
    schedule = settings.setdefault("lr_schedule", [])
    current = sorted({float(g["lr"]) for g in run.optimizer.param_groups})
    if not schedule or schedule[-1]["lr"] != current:
        schedule.append({"from_step": run.step, "lr": current})
    devices = settings.setdefault("devices", [])
    here = {"device": run.cfg.policy.device, "amp": run.precision.amp}
    if not devices or {k: devices[-1][k] for k in here} != here:
        devices.append({"from_step": run.step, **here})
    settings_path.write_text(json.dumps(settings, indent=1))


# -- stepping and checkpointing ------------------------------------------------------------------------------


def _train_loop(run: _Run, steps: int, save_every: int, log_every: int,
                progress: bool) -> tuple[list[dict], list[Path], float]:
    """Step ``run`` to ``steps``: the mean losses every ``log_every`` steps (and at the last) to
    ``train_log.jsonl``, a checkpoint where LeRobot's ``should_save_checkpoint`` says. Returns the
    log records, the checkpoints written and the seconds taken."""
    from lerobot.common.train_utils import should_save_checkpoint
    from tqdm import tqdm

    log_path = run.out_dir / "train_log.jsonl"
    history: list[dict] = []
    saved: list[Path] = []
    t0 = time.perf_counter()
    window: list[tuple[float, float, float]] = []
    bar = tqdm(total=steps, initial=run.step, desc=f"train {run.method}", unit="step", disable=not progress,
               dynamic_ncols=True)
    run.policy.train()
    try:
        while run.step < steps:
            l, l1, kld = _step(run)
            window.append((l, l1, kld))
            bar.update(1)
            bar.set_postfix(loss=f"{l:.3f}", l1=f"{l1:.3f}", kld=f"{kld:.3f}", refresh=False)
            if (log_every > 0 and run.step % log_every == 0) or run.step == steps:
                a = np.mean(np.asarray(window), axis=0)
                rec = {"step": run.step, "loss": float(a[0]), "l1": _finite_or_none(a[1]),
                       "kld": _finite_or_none(a[2]),
                       "elapsed_s": round(time.perf_counter() - t0, 3)}
                history.append(rec)
                if run.is_main:
                    with log_path.open("a") as f:
                        f.write(json.dumps(rec) + "\n")
                window.clear()
            if should_save_checkpoint(run.step, save_every, steps):
                if run.is_main:
                    saved.append(_save_checkpoint(run, steps))
                if run.parallel is not None:
                    run.parallel.wait()  # the others go on once the checkpoint is there
                run.policy.train()
    finally:
        bar.close()
    return history, saved, time.perf_counter() - t0


def _step(run: _Run) -> tuple[float, float, float]:
    """One optimiser update on the next batch; (loss, l1, kld), NaN for the parts a policy does not
    report (diffusion returns no l1/kld). A non-finite loss is a FloatingPointError."""
    import torch

    batch = next(run.batches)
    for key in run.camera_keys:
        if key in batch and batch[key].dtype == torch.uint8:
            batch[key] = batch[key].to(torch.float32) / 255.0
    if run.hold_after_end and "action_is_pad" in batch:
        batch["action_is_pad"] = torch.zeros_like(batch["action_is_pad"])
    batch = run.preprocessor(batch)
    with run.precision.autocast():
        loss, out = run.forward(batch)
    out = out or {}  # diffusion returns (loss, None)
    run.precision.update(loss, run.optimizer, run.policy.parameters(), run.cfg.optimizer.grad_clip_norm)
    if run.scheduler is not None:
        run.scheduler.step()
    run.step += 1
    l, l1, kld = float(loss.item()), float(out.get("l1_loss", math.nan)), float(out.get("kld_loss", math.nan))
    if not math.isfinite(l):
        raise FloatingPointError(f"training loss is {l} at step {run.step}")
    return l, l1, kld


def _save_checkpoint(run: _Run, steps: int) -> Path:
    """LeRobot's checkpoint of the run at its step, with the action frame beside the config
    (:func:`~harvest_bt.policy.action_frames.write_policy_meta`); ``checkpoints/last`` points to it."""
    from lerobot.common.train_utils import get_step_checkpoint_dir, save_checkpoint, update_last_checkpoint
    from lerobot.utils.constants import PRETRAINED_MODEL_DIR, TRAINING_STATE_DIR

    ckpt = get_step_checkpoint_dir(run.out_dir, steps, run.step)
    with lerobot_param_groups(run.optimizer):  # as lerobot-train saves them, so that it resumes from them
        save_checkpoint(checkpoint_dir=ckpt, step=run.step, cfg=run.cfg, policy=run.policy, optimizer=run.optimizer,
                        scheduler=run.scheduler, preprocessor=run.preprocessor, postprocessor=run.postprocessor,
                        num_processes=run.parallel.processes if run.parallel is not None else 1,
                        batch_size=run.cfg.batch_size)
    write_policy_meta(ckpt / PRETRAINED_MODEL_DIR, run.action_frame)
    if run.is_main:
        run.precision.save(ckpt / TRAINING_STATE_DIR)
    update_last_checkpoint(ckpt)
    return ckpt


def _finite_or_none(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None
