"""Tables I and II of the paper from the evaluation's results: Markdown, CSV, JSON and PNG
(``table1.*``, ``table2.*`` in the evaluation folder; :mod:`.evaluate` rewrites them after every
episode, so an interrupted evaluation keeps what it had).

- Table I: methods × success (with its 95 % interval), approach success, mean cycle time over
  successes, attempts, failure reasons (:func:`harvest_bt.metrics.summarise`); a method that crashed
  says ``failed: <reason>``.
- Table II: success, approach success and mean cycle time by occlusion level φ.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from harvest_bt.metrics import PHI_BINS, summarise
from harvest_bt.outputs import write_atomic

if TYPE_CHECKING:
    from .evaluate import MethodResult

DASH = "—"


def seed_text(seed: int | Sequence[int]) -> str:
    """A seed or a list of seeds as the CLI takes it: ``0`` or ``0,2,6``."""
    return str(seed) if isinstance(seed, (int, np.integer)) else ",".join(str(s) for s in seed)



# --------------------------------------------------------------------------------------------------
# formatting (the paper's tables)


def fmt_pct(x: float | None) -> str:
    """A rate as percent: no decimal when whole (88), else one (88.5); ``—`` when undefined."""
    if x is None:
        return DASH
    p = round(100.0 * x, 1)
    return f"{p:.0f}" if p == int(p) else f"{p:.1f}"


def fmt_interval(interval: Sequence[float] | None) -> str:
    """A rate's interval as whole percents, ``77–91``; ``—`` when undefined."""
    if interval is None:
        return DASH
    return f"{100.0 * interval[0]:.0f}–{100.0 * interval[1]:.0f}"


def fmt_s(x: float | None) -> str:
    return DASH if x is None else f"{x:.1f}"


def _cell(text: Any) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _reasons(summary: dict[str, Any]) -> str:
    items = sorted(summary["failure_reasons"].items(), key=lambda kv: (-kv[1], str(kv[0])))
    return ", ".join(f"{r} ×{n}" for r, n in items)


def phi_label(lo: float, hi: float, plain: bool = False) -> str:
    """``φ ∈ [0.25, 0.50)`` (the last bin closed: ``[0.75, 1.00]``); ``plain``: ``[0.25,0.50)`` (ASCII, plots)."""
    close = "]" if hi == PHI_BINS[-1][1] else ")"
    return f"[{lo:.2f},{hi:.2f}{close}" if plain else f"φ ∈ [{lo:.2f}, {hi:.2f}{close}"


def _bins(attempts: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Table II rows: metrics.summarise's φ bins, with each bin's mean cycle time (summarise of the bin)."""
    from harvest_bt.metrics import phi_bin

    out = []
    for i, b in enumerate(summarise(attempts)["by_occlusion"]):
        group = summarise([a for a in attempts if phi_bin(a["phi"]) == i])
        out.append(dict(b, successes=group["successes"], mean_cycle_time_s=group["mean_cycle_time_s"]))
    return out


def table1_rows(methods: dict[str, MethodResult], cases: int) -> list[dict[str, Any]]:
    rows = []
    for name, m in methods.items():
        s = m.summary
        rows.append({"method": name, "spec": m.spec, "policy": m.policy_name,
                     "status": "failed" if m.failed else ("complete" if s["attempts"] >= cases else "incomplete"),
                     "error": m.error, "attempts": s["attempts"], "cases": cases, "successes": s["successes"],
                     "success_rate": s["success_rate"], "success_ci95": s["success_ci95"],
                     "approach_rate": s["approach_rate"], "mean_cycle_time_s": s["mean_cycle_time_s"],
                     "failure_reasons": s["failure_reasons"],
                     "episodes": len(m.episodes), "wall_s": round(m.wall_s, 2)})
    return rows


def table1_markdown(methods: dict[str, MethodResult], cases: int) -> str:
    lines = ["| Method | Success (%) | 95 % CI | Approach Success (%) | Cycle time (s) | Attempts | Failure reasons |",
             "|---|:-:|:-:|:-:|:-:|:-:|---|"]
    for row in table1_rows(methods, cases):
        attempts = str(row["attempts"]) if row["attempts"] >= cases else f"{row['attempts']} of {cases}"
        if row["status"] == "failed":
            cells = [row["method"], f"failed: {row['error']}", DASH, DASH, DASH, attempts, _reasons(row)]
        else:
            cells = [row["method"], fmt_pct(row["success_rate"]), fmt_interval(row["success_ci95"]),
                     fmt_pct(row["approach_rate"]),
                     fmt_s(row["mean_cycle_time_s"]), attempts, _reasons(row)]
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"


def table2_rows(methods: dict[str, MethodResult]) -> list[dict[str, Any]]:
    rows = []
    for name, m in methods.items():
        for b in _bins(m.attempts):
            rows.append({"method": name, "status": "failed" if m.failed else "ok", "phi_range": b["phi_range"],
                         "attempts": b["attempts"], "successes": b["successes"], "success_rate": b["success_rate"],
                         "success_ci95": b["success_ci95"],
                         "approach_rate": b["approach_rate"], "mean_cycle_time_s": b["mean_cycle_time_s"]})
    return rows


def table2_markdown(methods: dict[str, MethodResult]) -> str:
    out = []
    rows = table2_rows(methods)
    for name, m in methods.items():
        out.append(f"### {name}" + (f" (failed: {_cell(m.error)})" if m.failed else ""))
        out.append("")
        out.append("| Occlusion level | Success (%) | 95 % CI | Approach Success (%) | Avg. (s) | Attempts |")
        out.append("|---|:-:|:-:|:-:|:-:|:-:|")
        for r in (r for r in rows if r["method"] == name):
            out.append("| " + " | ".join([phi_label(*r["phi_range"]), fmt_pct(r["success_rate"]),
                                          fmt_interval(r["success_ci95"]),
                                          fmt_pct(r["approach_rate"]), fmt_s(r["mean_cycle_time_s"]),
                                          str(r["attempts"])]) + " |")
        out.append("")
    return "\n".join(out)


def _csv(rows: list[dict[str, Any]], columns: list[str]) -> str:
    """Rows as CSV; ``success_ci95`` becomes two numeric columns, ``success_ci95_low`` and ``_high``."""
    rows = [dict(r, **dict(zip(("success_ci95_low", "success_ci95_high"), r.get("success_ci95") or (None, None))))
            for r in rows]
    columns = [c for col in columns for c in
               (("success_ci95_low", "success_ci95_high") if col == "success_ci95" else (col,))]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        values = []
        for c in columns:
            v = row.get(c)
            if isinstance(v, (dict, list)):
                v = json.dumps(v, ensure_ascii=False)
            values.append("" if v is None else v)
        writer.writerow(values)
    return buf.getvalue()


# --------------------------------------------------------------------------------------------------
# plots (OpenCV, a declared dependency: no matplotlib needed)


def bar_chart(path: Path, title: str, groups: list[str], series: list[tuple[str, list[float | None]]],
              width: int = 900, height: int = 480) -> None:
    """Grouped bars of percentages (0–100); a missing value draws no bar and says ``n/a``."""
    import cv2

    colours = [(180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148)]  # BGR
    img = np.full((height, width, 3), 255, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    left, right, top, bottom = 60, 20, 50, 80
    x0, x1, y0, y1 = left, width - right, top, height - bottom
    cv2.putText(img, title, (left, 30), font, 0.7, (0, 0, 0), 2, cv2.LINE_AA)
    for pct in range(0, 101, 20):
        y = int(y1 - (y1 - y0) * pct / 100)
        cv2.line(img, (x0, y), (x1, y), (225, 225, 225), 1)
        cv2.putText(img, f"{pct}", (x0 - 40, y + 5), font, 0.45, (60, 60, 60), 1, cv2.LINE_AA)
    cv2.line(img, (x0, y1), (x1, y1), (0, 0, 0), 1)
    cv2.line(img, (x0, y0), (x0, y1), (0, 0, 0), 1)
    n_groups, n_series = max(1, len(groups)), max(1, len(series))
    group_w = (x1 - x0) / n_groups
    bar_w = group_w * 0.8 / n_series
    for g, label in enumerate(groups):
        gx = x0 + g * group_w + group_w * 0.1
        for s, (_, values) in enumerate(series):
            v = values[g] if g < len(values) else None
            bx = int(gx + s * bar_w)
            if v is None:
                cv2.putText(img, "n/a", (bx + 2, y1 - 6), font, 0.4, (120, 120, 120), 1, cv2.LINE_AA)
                continue
            by = int(y1 - (y1 - y0) * max(0.0, min(100.0, v)) / 100)
            cv2.rectangle(img, (bx, by), (int(bx + bar_w) - 2, y1), colours[s % len(colours)], -1)
            cv2.putText(img, fmt_pct(v / 100), (bx, by - 4), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        text = label if len(label) <= 22 else label[:21] + "."
        (tw, _), _ = cv2.getTextSize(text, font, 0.45, 1)
        cv2.putText(img, text, (int(x0 + g * group_w + group_w / 2 - tw / 2), y1 + 20), font, 0.45, (0, 0, 0), 1,
                    cv2.LINE_AA)
    lx = left
    for s, (name, _) in enumerate(series):
        cv2.rectangle(img, (lx, height - 30), (lx + 14, height - 16), colours[s % len(colours)], -1)
        cv2.putText(img, name, (lx + 20, height - 18), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        lx += 30 + cv2.getTextSize(name, font, 0.45, 1)[0][0]
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, data = cv2.imencode(".png", img)
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
        raise RuntimeError(f"cannot encode {path}")
    path.write_bytes(data.tobytes())


def _pct_or_none(x: float | None) -> float | None:
    return None if x is None else 100.0 * x


# --------------------------------------------------------------------------------------------------
# writing


def write_tables(methods: dict[str, MethodResult], out_dir: Path, cases: int, extra: dict[str, Any] | None = None
                 ) -> dict[str, Path]:
    """Write Tables I and II (md/csv/json) and their plots into ``out_dir``; returns the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    files = {k: out_dir / k.replace("_", ".") for k in
             ("table1_md", "table1_csv", "table1_json", "table1_png", "table2_md", "table2_csv", "table2_json",
              "table2_png")}
    rows1 = table1_rows(methods, cases)
    extra = extra or {}
    where = (f"Layouts {', '.join(extra['layouts'])}; seed {seed_text(extra.get('seed', 0))}.\n\n"
             if extra.get("layouts") else "")
    write_atomic(files["table1_md"], "# Table I: harvesting performance\n\n" + where
                       + table1_markdown(methods, cases))
    write_atomic(files["table1_csv"], _csv(rows1, ["method", "status", "success_rate", "success_ci95",
                                                         "approach_rate",
                                                         "mean_cycle_time_s", "attempts", "successes", "cases",
                                                         "failure_reasons", "error", "spec", "policy"]))
    write_atomic(files["table1_json"], json.dumps({"cases": cases, **extra, "methods": rows1},
                                                        indent=1, ensure_ascii=False))
    rows2 = table2_rows(methods)
    write_atomic(files["table2_md"], "# Table II: by occlusion index φ\n\n" + where + table2_markdown(methods))
    write_atomic(files["table2_csv"], _csv(rows2, ["method", "status", "phi_range", "attempts", "successes",
                                                         "success_rate", "success_ci95", "approach_rate",
                                                         "mean_cycle_time_s"]))
    write_atomic(files["table2_json"], json.dumps({**extra, "bins": [list(b) for b in PHI_BINS],
                                                         "rows": rows2},
                                                        indent=1, ensure_ascii=False))
    names = list(methods)
    bar_chart(files["table1_png"], "Table I: success and approach success (%)", names,
              [("success", [_pct_or_none(r["success_rate"]) for r in rows1]),
               ("approach success", [_pct_or_none(r["approach_rate"]) for r in rows1])])
    bar_chart(files["table2_png"], "Table II: success (%) by occlusion index phi",
              [phi_label(lo, hi, plain=True) for lo, hi in PHI_BINS],
              [(name, [_pct_or_none(r["success_rate"]) for r in rows2 if r["method"] == name]) for name in names])
    return files
