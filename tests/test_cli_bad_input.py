"""Bad input anywhere in the CLI is one line on stderr and exit 2, never a traceback: checkpoints
that do not load, unusable --out paths, values that do not parse, files that are not text, profile
backends and options that do not fit."""

from __future__ import annotations

import shutil

import pytest

from harvest_bt.cli import main
from harvest_bt.policy.checkpoints import shipped_checkpoint


@pytest.fixture(scope="module")
def broken(tmp_path_factory):
    """Broken things a user might point the CLI at."""
    root = tmp_path_factory.mktemp("broken")
    (root / "empty").mkdir()
    (root / "a-file").write_text("x")
    for name in ("truncated", "bad-config"):
        shutil.copytree(shipped_checkpoint("hp-act"), root / name)
    weights = root / "truncated" / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:1000])
    (root / "bad-config" / "config.json").write_text('{"type": "act",')
    (root / "utf16.yaml").write_bytes("trees:\n  t:\n    root: Detect\n".encode("utf-16-le"))
    (root / "incdir").mkdir()
    (root / "picture.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64))
    for name, target in (("inc-devnull", "/dev/null"), ("inc-dir", "incdir"), ("inc-png", "picture.png")):
        (root / f"{name}.yaml").write_text(f"include: [{target}]\ntrees:\n  {name}:\n    root: Detect\n")
    (root / "no-trees").mkdir()
    (root / "backend.yaml").write_text("description: x\nbackend: json:dumps\nconfig: {}\n")
    (root / "typo.yaml").write_text("description: x\nbackend: harvest_bt.drivers.sim.profile:build\n"
                                    "config:\n  detector: {type: ground_truth, pixel_nosie: 1}\n")
    return root


CASES = [
    (["run", "harvest", "--policy", "{root}/nonexistent"], "ACT checkpoint not found: {root}/nonexistent"),
    (["run", "harvest", "--policy", "shipped:nope"], "no shipped checkpoint 'nope'"),
    (["run", "harvest", "--policy", "{root}/empty"], "no LeRobot policy checkpoint"),
    (["run", "harvest", "--policy", "{root}/truncated"], "{root}/truncated/model.safetensors: the weights do not load"),
    (["run", "harvest", "--policy", "{root}/bad-config"], "{root}/bad-config/config.json: not a LeRobot policy config"),
    (["run", "harvest", "--profile", "mock", "--policy", "shipped:hp-act"], "profile 'mock' takes no --policy"),
    (["run", "harvest", "--profile", "mock", "--out", "{root}/a-file"], "output directory {root}/a-file is a file"),
    (["run", "harvest", "--profile", "mock", "--set", "T_max=[1"], "--set 'T_max=[1': the value is not valid YAML"),
    (["run", "harvest", "--profile", "mock", "--seed", "-1"], "--seed must be ≥ 0, got -1"),
    (["run", "harvest", "--profile", "mock", "--max-ticks", "-5"], "--max-ticks must be ≥ 1, got -5"),
    (["run", "harvest", "--profile", "{root}/backend.yaml"], "backend 'json:dumps' must be callable as"),
    (["run", "harvest", "--profile", "{root}/typo.yaml"], "config.detector: unknown key 'pixel_nosie' (did you mean 'pixel_noise'?)"),
    (["export", "harvest", "--format", "btcpp", "--out", "{root}/a-file/x.xml"], "{root}/a-file is a file, not a folder"),
    (["validate", "{root}/no-trees"], "{root}/no-trees: no tree files (*.yaml, *.yml) in this directory"),
    (["validate", "{root}/utf16.yaml"], "is it UTF-16 without a byte-order mark?"),
    (["validate", "{root}/inc-devnull.yaml"], "inc-devnull.yaml:1:11: cannot include '/dev/null': it is not a regular file"),
    (["validate", "{root}/inc-dir.yaml"], "inc-dir.yaml:1:11: cannot include 'incdir': it is a directory"),
    (["validate", "{root}/inc-png.yaml"], "inc-png.yaml:1:11: cannot include 'picture.png': it is not a YAML params file"),
]


@pytest.mark.parametrize("argv, says", CASES, ids=[" ".join(a[:4]) for a, _ in CASES])
def test_bad_input_is_one_line_and_exit_2(broken, tmp_path, capsys, argv, says):
    argv = [a.format(root=broken) for a in argv]
    if argv[0] == "run" and "--out" not in argv:
        argv += ["--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert says.format(root=broken) in err, err
    lines = err.strip().splitlines()
    assert "Traceback" not in err and len(lines) <= 3  # the line (validate: its file's own, and the count)
    assert all(line.startswith(("harvest-bt: ", str(broken))) for line in lines), err


def test_show_and_export_make_a_missing_output_folder(tmp_path):
    assert main(["export", "harvest", "--format", "btcpp", "--out", str(tmp_path / "new" / "harvest.xml")]) == 0
    assert (tmp_path / "new" / "harvest.xml").read_text().startswith("<")


def test_a_tree_directory_loads_yml_files_too(tmp_path, capsys):
    (tmp_path / "mine.yml").write_text("trees:\n  from_yml:\n    root: Detect\n")
    assert main(["validate", str(tmp_path)]) == 0 and "from_yml" in capsys.readouterr().out


def test_a_tree_that_fails_says_where_and_exits_1(tmp_path, capsys):
    (tmp_path / "fails.yaml").write_text("trees:\n  fails:\n    root:\n      Sequence:\n        memory: true\n"
                                         "        children: [Detect, RecordAttempt: {outcome: success}]\n")
    assert main(["run", "fails", "--trees", str(tmp_path), "--profile", "mock", "--out", str(tmp_path / "o")]) == 1
    captured = capsys.readouterr()
    says = "the tree failed at fails/Sequence/RecordAttempt: no attempt started"
    assert f"episode ended: {says}" in captured.out and captured.err.startswith(f"harvest-bt: {says}")
