"""Checkpoint sweeps: every saved checkpoint of a training run as a method (``eval --methods run:DIR``
or a glob of step folders), and the success-against-step table and plot they make.

A run's checkpoints are LeRobot's step folders (``DIR/checkpoints/002000/pretrained_model``,
:mod:`harvest_bt.learning.training.train`); each becomes the method ``NAME@STEP`` (``NAME`` the
run folder's name, ``STEP`` the training step). Methods named so are a sweep: besides Tables I and
II the evaluation writes ``sweep.{md,csv,json,png}`` (success with its 95 % interval and approach
success against the step, one curve per run), so a checkpoint choice is one command.
"""

from __future__ import annotations

import csv
import glob
import io
import json
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from harvest_bt.outputs import write_atomic

from .tables import fmt_interval, fmt_pct

if TYPE_CHECKING:
    from .evaluate import MethodResult

RUN_PREFIX = "run:"
#: a sweep method's name: the run and the step
SWEEP_NAME = re.compile(r"^(?P<run>.+)@(?P<step>\d+)$")
GLOB_CHARS = re.compile(r"[*?\[]")


def _step_folders(checkpoints: Path) -> list[Path]:
    """The step folders (digits only, holding a ``pretrained_model``) of a run's ``checkpoints/``."""
    return sorted((p for p in checkpoints.iterdir() if p.is_dir() and p.name.isdigit() and not p.is_symlink()
                   and (p / "pretrained_model").is_dir()), key=lambda p: int(p.name))


def _sweep_name(step_dir: Path) -> str:
    return f"{step_dir.parent.parent.name}@{int(step_dir.name)}"


def expand_run(text: str) -> dict[str, str]:
    """``run:DIR`` → ``{NAME@STEP: path}`` for every saved checkpoint of the training run at DIR, in
    step order; a one-line ValueError when DIR has none."""
    folder = Path(text[len(RUN_PREFIX):]).expanduser()
    checkpoints = folder / "checkpoints"
    if not checkpoints.is_dir():
        raise ValueError(f"--methods {text}: {folder} is not a training run (no checkpoints/ folder)")
    steps = _step_folders(checkpoints)
    if not steps:
        raise ValueError(f"--methods {text}: {checkpoints} holds no saved checkpoint")
    return {_sweep_name(p): str(p) for p in steps}


def expand_glob(pattern: str) -> dict[str, str]:
    """A glob of checkpoint folders → ``{name: path}``, sorted: a run's step folder is named
    ``NAME@STEP`` (one without weights, a save cut short, is skipped), anything else by its folder
    name; a one-line ValueError when nothing matches."""
    def is_step(p: Path) -> bool:
        return p.name.isdigit() and p.parent.name == "checkpoints"

    matches = [Path(p) for p in glob.glob(str(Path(pattern).expanduser()))]
    matches = [p for p in matches if p.is_dir() and not (is_step(p) and not (p / "pretrained_model").is_dir())]
    real = {p.resolve() for p in matches if not p.is_symlink()}
    matches = [p for p in matches if not (p.is_symlink() and p.resolve() in real)]  # checkpoints/last: once
    if not matches:
        raise ValueError(f"--methods {pattern!r}: no checkpoint folder matches")
    named: dict[str, str] = {}
    for p in sorted(matches, key=lambda p: (str(p.parent), int(p.name) if p.name.isdigit() else -1, p.name)):
        name = _sweep_name(p) if is_step(p) else p.name
        if name in named:
            raise ValueError(f"--methods {pattern!r}: two matches are both named {name!r}")
        named[name] = str(p)
    return named


def sweep_points(methods: dict[str, MethodResult]) -> dict[str, list[tuple[int, str]]]:
    """Run → [(step, method name)] in step order, over the methods named ``NAME@STEP``."""
    runs: dict[str, list[tuple[int, str]]] = {}
    for name in methods:
        m = SWEEP_NAME.match(name)
        if m:
            runs.setdefault(m["run"], []).append((int(m["step"]), name))
    return {run: sorted(points) for run, points in runs.items()}


def sweep_rows(methods: dict[str, MethodResult]) -> list[dict[str, Any]]:
    rows = []
    for run, points in sweep_points(methods).items():
        for step, name in points:
            m = methods[name]
            s = m.summary
            rows.append({"run": run, "step": step, "method": name, "status": "failed" if m.failed else "ok",
                         "success_rate": s["success_rate"], "success_ci95": s["success_ci95"],
                         "approach_rate": s["approach_rate"], "attempts": s["attempts"],
                         "successes": s["successes"], "error": m.error})
    return rows


def write_sweep(methods: dict[str, MethodResult], out_dir: Path, cases: int) -> dict[str, Path]:
    """``sweep.{md,csv,json,png}`` when some methods are a sweep (else nothing); the paths."""
    rows = sweep_rows(methods)
    if not rows:
        return {}
    files = {k: out_dir / f"sweep.{k}" for k in ("md", "csv", "json", "png")}
    lines = ["# Success against training step", "", f"{cases} cases per checkpoint.", "",
             "| run | step | Success (%) | 95 % CI | Approach (%) | Attempts |", "|---|--:|:-:|:-:|:-:|:-:|"]
    for r in rows:
        success = f"failed: {r['error']}" if r["status"] == "failed" else fmt_pct(r["success_rate"])
        lines.append(f"| {r['run']} | {r['step']} | {success} | {fmt_interval(r['success_ci95'])} | "
                     f"{fmt_pct(r['approach_rate'])} | {r['attempts']} |")
    write_atomic(files["md"], "\n".join(lines) + "\n")
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows({**r, "success_ci95": "" if r["success_ci95"] is None else
                      f"{r['success_ci95'][0]:.4f}-{r['success_ci95'][1]:.4f}"} for r in rows)
    write_atomic(files["csv"], buf.getvalue())
    write_atomic(files["json"], json.dumps({"cases": cases, "rows": rows}, indent=1, ensure_ascii=False))
    _plot(files["png"], rows)
    return files


def _plot(path: Path, rows: list[dict[str, Any]], width: int = 900, height: int = 480) -> None:
    """Success (dots, 95 % interval bars, a line per run) and approach success (a thin line) against step."""
    import cv2

    colours = [(180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148)]  # BGR
    img = np.full((height, width, 3), 255, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    x0, x1, y0, y1 = 60, width - 20, 50, height - 70
    cv2.putText(img, "success (%) against training step; thin: approach success", (60, 30), font, 0.6, (0, 0, 0),
                1, cv2.LINE_AA)
    steps = [r["step"] for r in rows]
    lo, hi = min(steps), max(steps)
    span = max(1, hi - lo)

    def sx(step: int) -> int:
        return int(x0 + (x1 - x0) * ((step - lo) / span if hi > lo else 0.5))

    def sy(rate: float) -> int:
        return int(y1 - (y1 - y0) * max(0.0, min(1.0, rate)))

    for pct in range(0, 101, 20):
        cv2.line(img, (x0, sy(pct / 100)), (x1, sy(pct / 100)), (225, 225, 225), 1)
        cv2.putText(img, f"{pct}", (x0 - 40, sy(pct / 100) + 5), font, 0.45, (60, 60, 60), 1, cv2.LINE_AA)
    cv2.line(img, (x0, y1), (x1, y1), (0, 0, 0), 1)
    for step in sorted(set(steps)):
        cv2.putText(img, str(step), (sx(step) - 15, y1 + 20), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    runs = list(dict.fromkeys(r["run"] for r in rows))
    for k, run in enumerate(runs):
        colour = colours[k % len(colours)]
        mine = [r for r in rows if r["run"] == run and r["success_rate"] is not None]
        pts = [(sx(r["step"]), sy(r["success_rate"])) for r in mine]
        approach = [(sx(r["step"]), sy(r["approach_rate"])) for r in mine if r["approach_rate"] is not None]
        for a, b in zip(pts, pts[1:]):
            cv2.line(img, a, b, colour, 2, cv2.LINE_AA)
        for a, b in zip(approach, approach[1:]):
            cv2.line(img, a, b, colour, 1, cv2.LINE_AA)
        for r, p in zip(mine, pts):
            if r["success_ci95"] is not None:
                cv2.line(img, (p[0], sy(r["success_ci95"][0])), (p[0], sy(r["success_ci95"][1])), colour, 1)
            cv2.circle(img, p, 4, colour, -1, cv2.LINE_AA)
        cv2.putText(img, run, (60 + 200 * k, height - 20), font, 0.5, colour, 2, cv2.LINE_AA)
    ok, data = cv2.imencode(".png", img)
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
        raise RuntimeError(f"cannot encode {path}")
    write_atomic(path, data.tobytes())
