"""``train-detector``: the Mask R-CNN + harvest-point network trained on a COCO dataset, from scratch,
from the project's weights, or from weights a user has on disk (docs/design.md §12).

A run's folder ``OUT``:

- ``run.json``: what it trains on and with (dataset files and sizes, the real frames if any, the
  network's config, the options);
- ``state.pt``: the whole training state at the last save (weights, optimiser, step, RNG, best score,
  the fp16 gradient scaler),
  written atomically every ``save_every`` steps and when the run is stopped (Ctrl-C, SIGTERM);
  ``--resume`` continues from it and repeats exactly what an unbroken run would have done (the batch
  order, the flips and the real frames' jitter are functions of (seed, step, slot), the RNG state
  is restored), and only when the data, the real frames (file, split, the frames selected), the
  network and every option but ``steps`` are the run's;
- ``model/``: the latest weights as a detector checkpoint; ``best/``: the best on the validation
  set so far (:func:`val_score`); with no validation set ``best/`` is the last;
- ``log.jsonl``: the losses every ``log_every`` steps and the validation figures every ``eval_every``.

Data-parallel (``train-detector --gpus N``, or under ``accelerate launch``/``torchrun``): every process
builds the run, DDP (through accelerate, as for the policy: :mod:`harvest_bt.learning.training.distributed`)
all-reduces the gradients, each process takes its ``batch_size`` share of a step's
``batch_size × processes`` images (:class:`~.data.BatchOrder`), and the main process alone validates,
logs and saves. A run resumes only on as many processes as it was trained on.

**Real frames** (``--real``): labelled photographs, boxes only or masks, mixed into every batch at
the share ``real_ratio`` (:class:`~.data.BatchOrder`), each fitted into the network's frame (its
input size, ``max_size`` × ``min_size``) by the letterbox ``eval-detector`` uses, flipped and
scale-jittered (:class:`~.data.RealFrames`); box-only fruits train the RPN, box and class heads and
no mask (:mod:`harvest_bt.detection.partial_labels`). A split file (``real_split``,
:mod:`.splits`) keeps only the frames of one split, so that the crops of a validation or test
photograph are never trained on. Validation frames are fitted by the same letterbox, so the
figures logged are those ``eval-detector`` gives with its default fit.

Schedule: AdamW, a linear warm-up of ``warmup`` steps, then a cosine decay to ``final_lr_fraction``
of the rate; gradients clipped to norm ``clip_norm``. The warm-up matters: the backbone's BatchNorm
starts from random statistics (docs/design.md §10).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from harvest_bt.detection.checkpoints import DetectorCheckpointError, load_detector, save_detector
from harvest_bt.detection.model import DetectorConfig, build_model
from harvest_bt.devices import check_amp, describe_device, resolve_device
from harvest_bt.interrupts import interrupts_deferred, sigterm_as_interrupt
from harvest_bt.learning.training.distributed import DataParallel, world_size
from harvest_bt.learning.training.precision import Precision

from .coco import CocoSet, load_coco
from .data import BatchOrder, RealFrames, batches
from .fitting import Fit
from .labels import load_labels
from .splits import load_split, select

RUN_FILE = "run.json"
STATE_FILE = "state.pt"
LOG_FILE = "log.jsonl"


@dataclass(frozen=True)
class TrainOptions:
    """The training recipe (see the module doc)."""

    steps: int = 8000
    batch_size: int = 4
    lr: float = 5e-4
    weight_decay: float = 1e-4
    warmup: int = 300
    final_lr_fraction: float = 0.02
    clip_norm: float = 10.0
    save_every: int = 200
    log_every: int = 10
    eval_every: int = 1000
    eval_images: int = 100
    seed: int = 0
    flip: bool = True
    real_ratio: float = 0.0
    real_scale_jitter: float = 0.2

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in ("int", int) and (isinstance(value, bool) or not isinstance(value, int) or value < (1 if f.name in (
                    "steps", "batch_size", "save_every", "log_every", "eval_every", "eval_images") else 0)):
                raise ValueError(f"train-detector: {f.name} must be a whole number ≥ 1, got {value!r}")
            if f.type in ("float", float) and not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"train-detector: {f.name} must be a finite number ≥ 0, got {value!r}")
        if self.real_ratio > 1:
            raise ValueError(f"train-detector: real_ratio is the share of real frames per batch (0 to 1), "
                             f"got {self.real_ratio!r}")
        if self.real_scale_jitter > 0.5:
            raise ValueError(f"train-detector: real_scale_jitter must be at most 0.5 (zoom 0.5 to 1.5), "
                             f"got {self.real_scale_jitter!r}")

    def lr_at(self, step: int) -> float:
        """The learning rate of step ``step`` (0-based)."""
        if step < self.warmup:
            return self.lr * (0.01 + 0.99 * step / self.warmup)
        span = max(1, self.steps - self.warmup)
        t = min(1.0, (step - self.warmup) / span)
        floor = self.final_lr_fraction
        return self.lr * (floor + (1.0 - floor) * 0.5 * (1.0 + math.cos(math.pi * t)))


def val_score(summary: dict[str, Any]) -> float | None:
    """The validation score that picks ``best/``: mask AP − 0.02 × the median harvest-point error
    in px (10 px when none is measured), so 5 px of keypoint error costs 0.1 of AP. A validation set
    labelled (in part) with boxes only has no mask AP: box AP50 stands in for it (hand-drawn boxes
    are not tight enough for the stricter IoUs of AP .50:.95 to rank checkpoints by). None: no AP
    at all."""
    ap, px = summary.get("mask_ap"), summary.get("hp_error_px_median")
    if ap is None:
        ap = summary.get("box_ap50")
    if ap is None:
        return None
    return float(ap) - 0.02 * (float(px) if px is not None else 10.0)


def train_detector(coco: str | Path, images: str | Path | None, out_dir: str | Path,
                   config: DetectorConfig | None = None, options: TrainOptions | None = None,
                   val: str | Path | None = None, val_images: str | Path | None = None, resume: bool = False,
                   init_from: str | Path | None = None, allow_missing_keypoints: bool = False,
                   progress: bool = True, threads: int | None = None,
                   on_step: Callable[[int], None] | None = None, device: str | None = "auto",
                   amp: str | None = None, real: str | Path | None = None, real_images: str | Path | None = None,
                   real_split: tuple[Path, str] | None = None, val_split: tuple[Path, str] | None = None,
                   ) -> dict[str, Any]:
    """Train (or continue) a run into ``out_dir``; returns its summary (steps, wall time, the last
    validation figures, whether it was interrupted, the device). ``on_step(step)`` is called after
    each step (a KeyboardInterrupt raised there stops the run as Ctrl-C does). ``device`` and ``amp``
    as for the policy (:mod:`harvest_bt.devices`, :mod:`harvest_bt.learning.training.precision`); a
    resume may change them. ``config`` None: the backbone's default recipe, or on a resume the run's own.
    ``real``/``real_images``: labelled real photographs (what :func:`~.labels.load_labels` reads:
    COCO, YOLO, Pascal VOC) and their folder, mixed in at ``options.real_ratio`` (module doc);
    ``real_split`` (file, split name): only their frames of that split; ``val_split`` likewise for
    ``val`` (the val parents of a real set, labelled in any format :func:`~.labels.load_labels` reads).
    One-line ValueError/CocoError/DetectorCheckpointError for what cannot start."""
    import torch

    device = resolve_device(device)
    parallel = DataParallel(device, find_unused_parameters=True) if world_size() > 1 else None  # accelerate launch
    if parallel is not None:
        device = parallel.device
    amp = check_amp(amp, device)
    writer = parallel is None or parallel.is_main

    out = Path(out_dir)
    opts = options or TrainOptions()
    train_set = load_coco(coco, images, allow_missing_keypoints)
    val_set = _validation_set(val, val_images, val_split, allow_missing_keypoints)
    if val_set is not None:
        shared = train_set.layout_seeds() & val_set.layout_seeds()
        if shared:
            raise ValueError(f"{val}: shares {len(shared)} canopy layout seed(s) with {coco} (e.g. {min(shared)}); "
                             "train and validation frames must come from different canopies (render them with other --seed)")
    real_set = _real_frames(real, real_images, real_split, opts, val_set)
    if config is None and resume:
        config = _saved_config(out)
    run = _run_record(train_set, val_set, config, opts, init_from, real_set, real_split)
    processes = 1 if parallel is None else parallel.processes
    state = _start(out, run, resume, processes, writer)
    run = state["run"]  # on a resume the run's own record (what it was started from), with this call's steps
    cfg = DetectorConfig.from_dict(run["config"])
    torch.set_num_threads(int(threads or os.cpu_count() or 1))
    torch.manual_seed(opts.seed)  # the initial weights and the samplers' draws are the seed's
    model = build_model(cfg).to(device)
    init_note = None
    if state.get("model") is not None:
        model.load_state_dict(state["model"])
    elif init_from is not None:
        init_note = init_weights(model, init_from)
    optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=opts.lr,
                                  weight_decay=opts.weight_decay)
    if state.get("optimizer") is not None:
        optimizer.load_state_dict(state["optimizer"])
    if state.get("rng") is not None:
        torch.set_rng_state(state["rng"])
    step, best = int(state.get("step", 0)), state.get("best")
    order = BatchOrder(len(train_set.images), opts.batch_size, opts.seed, opts.flip, processes,
                       0 if parallel is None else parallel.rank, 0 if real_set is None else len(real_set.images),
                       opts.real_ratio)
    frames = None if real_set is None else RealFrames(real_set.images, _frame(cfg), opts.real_scale_jitter)
    with (out / LOG_FILE if writer else Path(os.devnull)).open("a", encoding="utf-8") as log:
        if init_note:
            log.write(json.dumps({"event": "init", **init_note}) + "\n")
        log.write(json.dumps({"event": "session", "step": step, "device": describe_device(device), "amp": amp,
                              "processes": processes}) + "\n")
        precision = Precision(amp, device)
        precision.load_state_dict(state.get("scaler"))
        result = _loop(model, optimizer, order, train_set, frames, val_set, opts, cfg, out, log, step, best,
                       progress and writer, run, on_step, precision, parallel)
    return {**result, "device": describe_device(device), "amp": amp, "processes": processes}


def _validation_set(val: str | Path | None, val_images: str | Path | None, val_split: tuple[Path, str] | None,
                    allow_missing_keypoints: bool) -> CocoSet | None:
    """The validation frames: rendered COCO, or real labels of one split (``val_split``)."""
    if val is None:
        if val_split is not None:
            raise ValueError("train-detector: --val-split needs --val (the validation frames' labels)")
        return None
    if val_split is None:
        return load_coco(val, val_images, allow_missing_keypoints)
    data = select(load_labels(val, val_images, allow_missing_keypoints=True), load_split(val_split[0]), val_split[1])
    if not data.images:
        raise ValueError(f"train-detector: split {val_split[1]!r} of {val_split[0]} holds no frame of {val}")
    return data


def _real_frames(real: str | Path | None, real_images: str | Path | None, real_split: tuple[Path, str] | None,
                 opts: TrainOptions, val_set: CocoSet | None) -> CocoSet | None:
    """The real photographs to mix in (only ``real_split``'s when given), checked against the
    options and the validation set; None without ``real``."""
    if real is None:
        if opts.real_ratio > 0 or real_split is not None or real_images is not None:
            raise ValueError("train-detector: --real-ratio, --real-split and --real-images need --real (the real frames' labels)")
        return None
    if opts.real_ratio <= 0:
        raise ValueError(f"train-detector: --real {real} needs --real-ratio, the share of each batch drawn from it (0 to 1)")
    data = load_labels(real, real_images, allow_missing_keypoints=True)  # boxes, masks, harvest points if any
    if real_split is not None:
        data = select(data, load_split(real_split[0]), real_split[1])
    if not data.images:
        raise ValueError(f"train-detector: no real frames to train on in {real}"
                         + (f" (split {real_split[1]!r} of {real_split[0]} has none)" if real_split else ""))
    if val_set is not None:
        shared = {im.path.resolve() for im in data.images} & {im.path.resolve() for im in val_set.images}
        if shared:
            raise ValueError(f"{val_set.path}: shares {len(shared)} frame(s) with the real frames of {real} "
                             f"(e.g. {min(shared).name}); validate on frames not trained on (--real-split)")
    return data


def _frame(config: DetectorConfig) -> tuple[int, int]:
    """The network's frame (width, height): what real photographs are fitted into, as ``eval-detector``
    fits them by default."""
    return config.max_size, config.min_size


def _run_record(train_set: CocoSet, val_set: CocoSet | None, config: DetectorConfig | None, opts: TrainOptions,
                init_from, real_set: CocoSet | None = None, real_split: tuple[Path, str] | None = None) -> dict[str, Any]:
    """What the run trains on and with; ``train``, ``real`` and ``config`` must match on a resume."""
    return {"train": {"coco": str(train_set.path), "images": len(train_set.images), "fruits": train_set.n_annotations,
                      "without_keypoint": train_set.missing_keypoints, "canopies": len(train_set.layout_seeds())},
            "real": None if real_set is None else {
                "coco": str(real_set.path), "split": None if real_split is None else f"{real_split[0]}:{real_split[1]}",
                "images": len(real_set.images), "fruits": real_set.n_annotations,
                "box_only": sum(not a.has_mask for im in real_set.images for a in im.annotations),
                "frames_sha256": _frames_digest(real_set)},
            "val": None if val_set is None else {"coco": str(val_set.path), "images": len(val_set.images),
                                                 "fruits": val_set.n_annotations},
            "config": (config or DetectorConfig()).to_dict(), "options": asdict(opts),
            "init_from": None if init_from is None else str(init_from)}


def _frames_digest(data: CocoSet) -> str:
    """A digest of which frames a set holds, in order (names as the file gives them), so a resume
    notices a split file that now selects other frames of the same count."""
    names = "\n".join(str(im.path.relative_to(im.root)) if im.root else im.path.name for im in data.images)
    return hashlib.sha256(names.encode("utf-8")).hexdigest()[:16]


def _saved_config(out: Path) -> DetectorConfig | None:
    """The network config of the run in ``out`` (what a ``--resume`` that names none continues)."""
    try:
        return DetectorConfig.from_dict(json.loads((out / RUN_FILE).read_text())["config"])
    except (OSError, ValueError, KeyError, TypeError):
        return None  # no run there, or an unreadable one: _start says so


def _start(out: Path, run: dict[str, Any], resume: bool, processes: int = 1, writer: bool = True) -> dict[str, Any]:
    """The state to start from: a fresh one, or the saved one (checked against this call: the same
    network, data and options but ``steps``, and as many data-parallel processes, since they make the
    batch). Only the ``writer`` (the main process) creates the run's folder."""
    import torch

    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file, not a directory")
    state_path = out / STATE_FILE
    if state_path.exists():
        if not resume:
            raise ValueError(f"{out} already holds a training run; --resume continues it, or give another --out")
        try:
            state = torch.load(state_path, map_location="cpu", weights_only=False)
        except Exception as e:  # a torn or foreign file: say which
            raise ValueError(f"{state_path}: cannot be read ({str(e).splitlines()[0] if str(e) else type(e).__name__})") from None
        before = state["run"]
        for key in ("config", "train", "real"):
            if before.get(key) != run[key]:  # a run from before real frames has no "real": it had none
                raise ValueError(f"--resume: {out} was trained with another {key} "
                                 f"({_diff(before.get(key) or {}, run[key] or {})}); give another --out for a new run")
        defaults = asdict(TrainOptions())  # an option the run predates had its default
        changed = {k for k in run["options"]
                   if k != "steps" and before["options"].get(k, defaults[k]) != run["options"][k]}
        if changed:
            raise ValueError(f"--resume: options {sorted(changed)} differ from the run's; only --steps may change")
        if int(state.get("processes", 1)) != processes:
            raise ValueError(f"--resume: {out} was trained on {state.get('processes', 1)} data-parallel process(es), "
                             f"this is {processes} (a step's batch is --batch-size × processes); resume it on as many")
        state["run"] = {**before, "options": run["options"]}
        return state
    if resume and not (out / RUN_FILE).exists():
        raise ValueError(f"--resume: no training run in {out} (no {STATE_FILE})")
    if writer:
        out.mkdir(parents=True, exist_ok=True)
        (out / RUN_FILE).write_text(json.dumps(run, indent=2))
    return {"run": run}


def _diff(a: dict[str, Any], b: dict[str, Any]) -> str:
    keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    return ", ".join(f"{k}: {a.get(k)!r} → {b.get(k)!r}" for k in keys[:3])


def init_weights(model, source: str | Path) -> dict[str, Any]:
    """Copy into ``model`` every tensor of ``source`` with its name and shape: a detector checkpoint
    (``shipped:NAME``, a folder) or a torch/safetensors file of weights on disk (torchvision's COCO
    Mask R-CNN or Keypoint R-CNN weights, for the ResNet-50 model). Nothing is downloaded."""
    import torch

    text = str(source)
    try:
        state = load_detector(source)[0].state_dict()
    except DetectorCheckpointError:
        path = Path(source).expanduser()
        if text.startswith("shipped:") or path.is_dir() or not path.exists():
            if not path.exists() and not text.startswith("shipped:"):
                raise DetectorCheckpointError(f"--init-from: no weights at {path} (nothing is downloaded: give a file "
                                              "or detector checkpoint on this machine)") from None
            raise
        try:
            if path.suffix == ".safetensors":
                from safetensors.torch import load_file

                state = load_file(str(path))
            else:
                state = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as e:
            raise DetectorCheckpointError(f"--init-from {path}: cannot be read ({str(e).splitlines()[0] if str(e) else e!r})") from None
        for key in ("model", "state_dict"):
            if isinstance(state, dict) and isinstance(state.get(key), dict):
                state = state[key]
    own = model.state_dict()
    fitting = {k: v for k, v in state.items() if k in own and hasattr(v, "shape") and tuple(v.shape) == tuple(own[k].shape)}
    if not fitting:
        raise DetectorCheckpointError(f"--init-from {text}: no tensor fits this network (names or shapes differ)")
    model.load_state_dict({k: v.to(own[k].dtype) for k, v in fitting.items()}, strict=False)
    return {"init_from": text, "tensors_loaded": len(fitting), "tensors_total": len(own)}


def _loop(model, optimizer, order: BatchOrder, train_set: CocoSet, real: RealFrames | None,
          val_set: CocoSet | None, opts: TrainOptions,
          cfg: DetectorConfig, out: Path, log, step: int, best: float | None, progress: bool,
          run: dict[str, Any], on_step: Callable[[int], None] | None, precision: Precision,
          parallel: DataParallel | None = None) -> dict[str, Any]:
    """Step to ``opts.steps``; data-parallel, every process steps its share of each batch through DDP
    and the main one alone validates, logs and saves (the others wait for it)."""
    import torch
    from tqdm import tqdm

    forward = model if parallel is None else parallel.wrap_model(model)
    writer = parallel is None or parallel.is_main
    model.train()
    bar = tqdm(total=opts.steps, initial=step, desc="train-detector", unit="step", disable=not progress,
               dynamic_ncols=True)
    start, interrupted, last_val = time.perf_counter(), False, None
    data = batches(train_set.images, order, step, real)
    sums: dict[str, float] = {}
    counted = 0
    try:
        with sigterm_as_interrupt():
            while step < opts.steps:
                images, targets = next(data)
                if precision.device != "cpu":
                    images = [image.to(precision.device, non_blocking=True) for image in images]
                    targets = [{k: v.to(precision.device, non_blocking=True) for k, v in t.items()} for t in targets]
                for group in optimizer.param_groups:
                    group["lr"] = opts.lr_at(step)
                with precision.autocast():
                    losses = forward(images, targets)
                loss = sum(losses.values())
                if not torch.isfinite(loss):
                    raise FloatingPointError(f"train-detector: the loss became {float(loss)} at step {step + 1} "
                                             f"({ {k: round(float(v), 3) for k, v in losses.items()} }); "
                                             f"lower --lr or resume from the last save")
                precision.update(loss, optimizer, model.parameters(), opts.clip_norm)
                step += 1
                for k, v in losses.items():
                    sums[k] = sums.get(k, 0.0) + float(v.detach())
                counted += 1
                bar.update(1)
                if step % opts.log_every == 0 or step == opts.steps:
                    means = {k.removeprefix("loss_"): v / counted for k, v in sums.items()}
                    bar.set_postfix({k: f"{v:.3f}" for k, v in means.items()}, refresh=False)
                    log.write(json.dumps({"step": step, "lr": opts.lr_at(step - 1), "loss": sum(means.values()),
                                          **means, "wall_s": round(time.perf_counter() - start, 1)}) + "\n")
                    log.flush()
                    sums, counted = {}, 0
                validating = val_set is not None and (step % opts.eval_every == 0 or step == opts.steps)
                saving = step % opts.save_every == 0 or step == opts.steps
                if validating and writer:
                    last_val, best = _validate(model, val_set, opts, cfg, out, log, step, best, run)
                if saving and writer:
                    _save(model, optimizer, precision, cfg, out, step, best, run, order.processes,
                          last_final=(val_set is None))
                if parallel is not None and (validating or saving):
                    parallel.wait()  # the others go on once the main process has validated and saved
                if on_step is not None:
                    on_step(step)
    except KeyboardInterrupt:
        interrupted = True
        if writer:
            _save(model, optimizer, precision, cfg, out, step, best, run, order.processes, last_final=(val_set is None))
    finally:
        data.close()
        bar.close()
    return {"out": str(out), "step": step, "steps": opts.steps, "interrupted": interrupted,
            "wall_s": time.perf_counter() - start, "val": last_val, "best_score": best}


def _validate(model, val_set: CocoSet, opts: TrainOptions, cfg: DetectorConfig, out: Path, log, step: int,
              best: float | None, run: dict[str, Any]) -> tuple[dict[str, Any], float | None]:
    """Validation figures now; a better score than ``best`` writes ``best/``."""
    from .metrics import evaluate_detector

    model.eval()
    evaluation, _ = evaluate_detector(model, val_set, max_images=opts.eval_images, fit=Fit("letterbox", _frame(cfg)))
    model.train()
    summary = evaluation.summary()
    score = val_score(summary)
    figures = {k: summary[k] for k in ("mask_ap", "mask_ap50", "box_ap", "box_ap50", "hp_error_px_median",
                                       "hp_error_mm_median", "recall_at_c_min", "precision_at_c_min")}
    log.write(json.dumps({"step": step, "val": figures, "score": score}) + "\n")
    log.flush()
    if score is not None and (best is None or score > best):
        best = score
        with interrupts_deferred():
            save_detector(model, cfg, out / "best", training=_training_meta(run, step, figures))
    return figures, best


def _training_meta(run: dict[str, Any], step: int, val: dict[str, Any] | None = None) -> dict[str, Any]:
    return {"step": step, "train": run["train"], "real": run.get("real"), "val": run["val"], "options": run["options"],
            "init_from": run["init_from"], "val_figures": val}


def _save(model, optimizer, precision: Precision, cfg: DetectorConfig, out: Path, step: int, best: float | None,
          run: dict[str, Any], processes: int, last_final: bool) -> None:
    """``state.pt`` (with the fp16 gradient scaler's state, if any) and ``model/`` (and ``best/`` when
    there is no validation), atomically, with Ctrl-C held until they are written."""
    import torch

    with interrupts_deferred():
        state = {"run": run, "step": step, "best": best, "model": model.state_dict(),
                 "optimizer": optimizer.state_dict(), "rng": torch.get_rng_state(), "scaler": precision.state_dict(),
                 "processes": processes}
        tmp = out / (STATE_FILE + ".tmp")
        torch.save(state, tmp)
        tmp.replace(out / STATE_FILE)
        save_detector(model, cfg, out / "model", training=_training_meta(run, step))
        if last_final:
            save_detector(model, cfg, out / "best", training=_training_meta(run, step))

