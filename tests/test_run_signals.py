"""Ctrl-C and SIGTERM during `harvest-bt run`: the tree is halted, the drivers stopped, every dump
written, one line on stderr, exit 128 + the signal (130, 143)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import mock_drivers
from harvest_bt.run import RunInterrupted, run_tree
from harvest_bt.tree.loader import TreeLibrary

FOREVER = """\
trees:
  forever:                 # a scan that never ends: the run stops only when it is told to
    root:
      SuccessIsRunning:
        child: Detect
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_mid_run_halts_the_tree_and_keeps_every_dump(tmp_path, sig):
    (tmp_path / "forever.yaml").write_text(FOREVER)
    out = tmp_path / "out"
    exe = Path(sys.executable).with_name("harvest-bt")
    proc = subprocess.Popen([str(exe), "run", "forever", "--trees", str(tmp_path / "forever.yaml"), "--profile",
                             "mock", "--out", str(out)], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:  # until it is ticking
            ticks = out / "ticks.jsonl"
            if ticks.exists() and ticks.read_text().count("\n") >= 5:
                break
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 128 + sig, stderr
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines() == [f"harvest-bt: interrupted by {sig.name}: tree halted, drivers stopped, "
                                           f"the dumps written to {out}"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["end_reason"] == f"interrupted by {sig.name}" and summary["ticks"] >= 5
    assert json.loads((out / "attempts.json").read_text()) == []
    lines = (out / "ticks.jsonl").read_text().splitlines()
    assert len(lines) == summary["ticks"] and all(json.loads(line)["tick"] for line in lines)
    assert (out / "replay.html").stat().st_size > 0 and (out / "trace.npz").stat().st_size > 0
    assert f"episode ended: interrupted by {sig.name}" in stdout


def test_an_interrupt_inside_a_tick_stops_the_arm(tmp_path):
    (tmp_path / "forever.yaml").write_text(FOREVER)
    library = TreeLibrary.load([tmp_path])
    drivers = mock_drivers()

    def ctrl_c_at_tick_3(tick, clock_s):
        if tick == 3:
            raise KeyboardInterrupt

    with pytest.raises(RunInterrupted) as stopped:  # a KeyboardInterrupt: collect and eval stop as on Ctrl-C
        run_tree(library, "forever", drivers, out_dir=tmp_path / "out", on_tick=ctrl_c_at_tick_3)
    report = stopped.value.report
    assert report.result.interrupted == signal.SIGINT and report.result.ticks == 3
    assert report.end_reason == "interrupted by SIGINT"
    assert drivers.arm.stopped
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["end_reason"] == "interrupted by SIGINT"
