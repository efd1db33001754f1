"""The `harvest-bt` commands as a user runs them: exit codes, one-line errors, the files they write."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from harvest_bt.cli import main

REPO = Path(__file__).resolve().parents[1]


def cli(*args: str) -> subprocess.CompletedProcess:
    """Run the installed console script in a subprocess (no stdin, as CI does)."""
    exe = Path(sys.executable).with_name("harvest-bt")
    return subprocess.run([str(exe), *args], capture_output=True, text=True, stdin=subprocess.DEVNULL, timeout=300)


def test_validate_accepts_every_shipped_tree():
    result = cli("validate")
    assert result.returncode == 0, result.stderr
    for name in ("harvest", "harvest_no_persistence", "harvest_backoff", "harvest_retry", "harvest_fixed_order"):
        assert name in result.stdout


def test_validate_reports_a_broken_file_in_one_line_with_exit_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("trees:\n  mine:\n    root:\n      Sequence:\n        memory: true\n        children:\n"
                   "          - Detcet\n")
    result = cli("validate", str(bad))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    first = result.stderr.splitlines()[0]
    assert first == f"{bad}:7:13: mine/Sequence: unknown node type 'Detcet' (did you mean 'Detect'?)"


def test_list_shows_trees_files_and_leaf_parameters():
    result = cli("list")
    assert result.returncode == 0
    assert "harvest_backoff" in result.stdout and "harvest_backoff.yaml" in result.stdout
    assert "TrackTarget" in result.stdout and "T_max: int, default 5" in result.stdout
    assert "Recovery" in result.stdout and "RoundRobin" in result.stdout


def test_show_ascii_and_svg(tmp_path, capsys):
    assert main(["show", "harvest", "--format", "ascii"]) == 0
    out = capsys.readouterr().out
    assert "TrackTarget" in out and "AttemptBudget" in out
    if shutil.which("dot") is None:
        pytest.skip("graphviz is not installed")
    svg = tmp_path / "t.svg"
    assert main(["show", "harvest", "--format", "svg", "--out", str(svg)]) == 0
    assert svg.read_text().lstrip().startswith("<?xml") and "TrackTarget" in svg.read_text()
    png = tmp_path / "t.png"
    assert main(["show", "harvest", "--format", "png", "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_export_btcpp_is_well_formed(tmp_path):
    out = tmp_path / "harvest.xml"
    assert main(["export", "harvest", "--format", "btcpp", "--out", str(out)]) == 0
    root = ET.parse(out).getroot()
    assert root.get("BTCPP_format") == "4" and root.get("main_tree_to_execute") == "harvest"
    assert {bt.get("ID") for bt in root.findall("BehaviorTree")} >= {"harvest", "policy_loop", "deliver"}


def test_run_mock_writes_the_dumps(tmp_path):
    out = tmp_path / "run"
    result = cli("run", "harvest", "--profile", "mock", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[0].startswith("tree 'harvest' on profile 'mock'; policy: mock-servo")
    assert "episode ended: no candidates" in result.stdout
    for name in ("ticks.jsonl", "attempts.json", "summary.json", "replay.html"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    attempts = json.loads((out / "attempts.json").read_text())
    assert summary["attempts"] == len(attempts) == 4 and summary["success_rate"] == 1.0
    first_tick = json.loads((out / "ticks.jsonl").read_text().splitlines()[0])
    assert first_tick["tick"] == 1 and "harvest/Harvest" in "".join(first_tick["status"])
    if shutil.which("dot"):
        assert (out / "tree.svg").is_file()


def test_run_rejects_bad_input_in_one_line(tmp_path):
    for args, expected in (
        (["run", "harvest", "--profile", "nonesuch"], "unknown profile 'nonesuch'"),
        (["run", "harvst"], "unknown tree 'harvst'"),
        (["run", "harvest", "--set", "T_max=-1", "--out", str(tmp_path)], "T_max"),
        (["run", "harvest", "--set", "T_mx=3", "--out", str(tmp_path)], "T_mx"),
    ):
        result = cli(*args)
        assert result.returncode == 2, (args, result.stderr)
        assert "Traceback" not in result.stderr
        assert expected in result.stderr.splitlines()[0], result.stderr


def test_same_seed_gives_the_same_run(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        assert cli("run", "harvest", "--profile", "mock", "--seed", "7", "--out", str(out)).returncode == 0
    assert (a / "attempts.json").read_text() == (b / "attempts.json").read_text()


def test_eval_takes_a_profile_and_refuses_one_without_layouts_in_one_line(tmp_path):
    result = cli("eval", "--methods", "demonstrator", "--profile", "mock", "--out", str(tmp_path / "ev"))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip() == ("harvest-bt: error: profile 'mock' has no layouts/policy: the evaluation "
                                     "needs the sim profile")
    result = cli("eval", "--methods", "demonstrator", "--profile", str(tmp_path / "nowhere.yaml"))
    assert result.returncode == 2 and result.stderr.startswith("harvest-bt: error: unknown profile")
