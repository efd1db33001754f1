"""`harvest-bt run`'s output directory: one writer at a time, the previous run's files replaced,
bad directories refused in one line, and a full disk or a file that cannot grow reported in one
line with the summary files still written whole."""

from __future__ import annotations

import errno
import json
import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import mock_drivers
from harvest_bt import outputs
from harvest_bt.outputs import OutputDir, OutputError, write_atomic
from harvest_bt.run import run_tree
from harvest_bt.viz import recorder as recorder_module

EXE = Path(sys.executable).with_name("harvest-bt")


def cli(*args: str, preexec_fn=None) -> subprocess.CompletedProcess:
    return subprocess.run([str(EXE), *args], capture_output=True, text=True, stdin=subprocess.DEVNULL, timeout=300,
                          preexec_fn=preexec_fn)


def test_a_second_writer_is_refused_in_one_line(tmp_path, library):
    out = tmp_path / "run"
    with OutputDir(out):  # another run holds it
        result = cli("run", "harvest", "--profile", "mock", "--out", str(out))
        assert result.returncode == 2 and "Traceback" not in result.stderr
        assert result.stderr.strip() == (f"harvest-bt: error: {out} is being written by another harvest-bt run "
                                         f"(pid {os.getpid()}); wait for it to end or pass another --out")
        with pytest.raises(OutputError, match="being written by another harvest-bt run"):
            run_tree(library, "harvest", mock_drivers(), out_dir=out)
    assert cli("run", "harvest", "--profile", "mock", "--out", str(out)).returncode == 0  # free again


def test_a_new_run_replaces_the_previous_runs_files_and_nothing_else(tmp_path, library):
    out = tmp_path / "run"
    (out / "overlays").mkdir(parents=True)
    (out / "overlays" / "query_0999.png").write_bytes(b"an older run's")
    (out / "summary.json").write_text("{not json")
    (out / "notes.txt").write_text("mine")
    report = run_tree(library, "harvest", mock_drivers(), out_dir=out)
    assert report.write_errors == []
    assert not (out / "overlays" / "query_0999.png").exists() and list((out / "overlays").glob("query_*.png"))
    assert json.loads((out / "summary.json").read_text())["attempts"] == 4
    assert (out / "notes.txt").read_text() == "mine"
    assert not (out / outputs.RESERVE_FILE).exists()


@pytest.mark.parametrize("case", ["a file", "under a file", "too long"])
def test_an_unusable_out_is_one_line_and_exit_2(tmp_path, case):
    (tmp_path / "f").write_text("x")
    out, says = {"a file": (tmp_path / "f", f"output directory {tmp_path / 'f'} is a file"),
                 "under a file": (tmp_path / "f" / "run", "cannot create the output directory"),
                 "too long": (tmp_path / ("x" * 300), "File name too long")}[case]
    result = cli("run", "harvest", "--profile", "mock", "--out", str(out))
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert says in result.stderr


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only directory")
def test_a_read_only_out_is_one_line(tmp_path):
    (tmp_path / "ro").mkdir(mode=0o500)
    result = cli("run", "harvest", "--profile", "mock", "--out", str(tmp_path / "ro"))
    assert result.returncode == 2 and "Permission denied" in result.stderr


def test_a_file_that_cannot_grow_ends_in_one_line_with_the_summary_written(tmp_path):
    """A real write failure: the run's files are limited to 512 kB (RLIMIT_FSIZE; Python ignores
    SIGXFSZ, so the write fails with EFBIG)."""
    out = tmp_path / "run"

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (512 * 1024, 512 * 1024))

    result = cli("run", "harvest", "--profile", "mock", "--out", str(out), preexec_fn=small_files)
    assert result.returncode == 1 and "Traceback" not in result.stderr
    [line] = result.stderr.strip().splitlines()
    assert line.startswith(f"harvest-bt: cannot write {out / 'ticks.jsonl'}: File too large (at tick ")
    assert line.endswith("; the files listed above are complete")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["attempts"] == len(json.loads((out / "attempts.json").read_text())) == 4  # the run went on
    ticks = [json.loads(t)["tick"] for t in (out / "ticks.jsonl").read_text().splitlines()]
    assert ticks == list(range(1, len(ticks) + 1)) and len(ticks) < summary["ticks"]  # whole lines only


class FullDisk:
    """A text file whose writes fail with ENOSPC after ``room`` characters."""

    def __init__(self, path, room):
        self.real, self.room = open(path, "w", encoding="utf-8"), room  # noqa: SIM115

    def write(self, text):
        if len(text) > self.room:
            raise OSError(errno.ENOSPC, "No space left on device")
        self.room -= len(text)
        return self.real.write(text)

    def flush(self):
        self.real.flush()

    def tell(self):
        return self.real.tell()

    def close(self):
        self.real.close()


def test_a_full_disk_is_said_so_and_the_summary_files_survive(tmp_path, library, monkeypatch):
    out = tmp_path / "run"
    monkeypatch.setattr(recorder_module, "open", lambda path, mode, encoding: FullDisk(path, 20_000), raising=False)
    report = run_tree(library, "harvest", mock_drivers(), out_dir=out)
    assert report.write_errors[0].startswith(f"disk full while writing {out / 'ticks.jsonl'} (at tick ")
    assert "ticks" not in report.files and json.loads((out / "summary.json").read_text())["attempts"] == 4


def test_an_atomic_write_keeps_the_old_file_when_the_disk_is_full(tmp_path, monkeypatch):
    target = tmp_path / "summary.json"
    target.write_text("old")

    def full(path, mode):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(outputs, "open", full, raising=False)
    with pytest.raises(OutputError, match=f"^disk full while writing {target}$"):
        write_atomic(target, "new")
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]
