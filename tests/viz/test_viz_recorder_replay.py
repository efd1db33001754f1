"""Per-tick dumps (statuses, blackboard activity by node path, feedback) and the HTML replay built from them."""

from __future__ import annotations

import dataclasses
import html.parser
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import py_trees
import pytest
from py_trees.blackboard import Blackboard
from py_trees.common import Access, Status

from harvest_bt.tree.spec import NodeMeta
from harvest_bt.viz.dot import render, to_dot
from harvest_bt.viz.paths import walk
from harvest_bt.viz.recorder import TickRecorder, load_records, summarise_value, tree_structure
from harvest_bt.viz.replay import write_replay_html


class Writer(py_trees.behaviour.Behaviour):
    """Writes ``value_fn(tick count)`` to ``key``; both writers use the same client name on purpose."""

    def __init__(self, name: str, key: str, value_fn) -> None:  # noqa: ANN001
        super().__init__(name)
        self.key, self.value_fn, self.count = key, value_fn, 0
        self.bb = self.attach_blackboard_client(name="shared")
        self.bb.register_key(key=key, access=Access.WRITE)

    def update(self) -> Status:
        self.count += 1
        self.bb.set(self.key, self.value_fn(self.count))
        self.feedback_message = f"wrote {self.key} #{self.count}"
        return Status.SUCCESS


class Reader(py_trees.behaviour.Behaviour):
    """Reads ``key`` and stays RUNNING."""

    def __init__(self, name: str, key: str) -> None:
        super().__init__(name)
        self.key = key
        self.bb = self.attach_blackboard_client(name="reader")
        self.bb.register_key(key=key, access=Access.READ)

    def update(self) -> Status:
        self.bb.get(self.key)
        return Status.RUNNING


@dataclasses.dataclass
class Target:
    P_hat: np.ndarray
    valid: bool
    confidence: float


def depth_image(n: int) -> np.ndarray:
    image = np.full((32, 32), 0.5 + n, dtype=np.float32)
    image[0, 0] = np.nan
    return image


def build_tree() -> py_trees.behaviour.Behaviour:
    root = py_trees.composites.Sequence("Root", memory=False)
    root.hbt = NodeMeta("Sequence", "demo/Root", {"memory": False})
    fallback = py_trees.composites.Selector(
        "Choose", memory=False,
        children=[py_trees.behaviours.Success("ok"), py_trees.behaviours.Failure("never")],
    )
    root.add_children([
        Writer("Writer", "/perception/frame", depth_image),
        Writer("Writer", "/target/state",
               lambda n: Target(P_hat=np.array([0.1, 0.2, n / 3]), valid=True, confidence=float("nan"))),
        fallback,
        Reader("Reader", "/target/state"),
    ])
    return root


def run(tmp_path: Path, ticks: int = 3, reads: bool = False) -> tuple[py_trees.behaviour.Behaviour, TickRecorder]:
    root = build_tree()
    recorder = TickRecorder(root, tmp_path / "ticks.jsonl", reads=reads)
    for tick in range(ticks):
        root.tick_once()
        recorder.record(tick, tick / 12.0)
    recorder.close()
    return root, recorder


def test_ticks_jsonl_has_every_status_and_attributes_writes(tmp_path: Path) -> None:
    root, recorder = run(tmp_path)
    lines = (tmp_path / "ticks.jsonl").read_text().splitlines()
    assert len(lines) == 3
    records = [json.loads(line) for line in lines]
    assert records == recorder.records == load_records(tmp_path / "ticks.jsonl")
    paths = [path for path, _ in walk(root)]
    assert paths[1:3] == ["demo/Root/Writer", "demo/Root/Writer#2"]
    for tick, record in enumerate(records):
        assert record["tick"] == tick and record["t"] == pytest.approx(tick / 12.0)
        assert record["root"] == "RUNNING"
        assert list(record["status"]) == paths
        assert record["status"]["demo/Root/Choose/never"] == "INVALID"
        assert record["status"]["demo/Root/Choose/ok"] == "SUCCESS"
        assert record["status"]["demo/Root/Reader"] == "RUNNING"
        writes = {a["key"]: a for a in record["activity"]}
        assert set(writes) == {"/perception/frame", "/target/state"}  # reads are off by default
        assert writes["/perception/frame"]["by"] == "demo/Root/Writer"
        assert writes["/target/state"]["by"] == "demo/Root/Writer#2"
        assert writes["/perception/frame"]["op"] == ("INITIALISED" if tick == 0 else "WRITE")
        frame = writes["/perception/frame"]["value"]
        assert frame["shape"] == [32, 32] and frame["dtype"] == "float32"
        assert frame["min"] == frame["max"] == pytest.approx(0.5 + tick + 1)
        state = writes["/target/state"]["value"]
        assert state["valid"] is True and state["confidence"] == "nan"
        assert state["P_hat"] == [0.1, 0.2, round((tick + 1) / 3, 6)]
        assert record["feedback"]["demo/Root/Writer"] == f"wrote /perception/frame #{tick + 1}"
        assert "demo/Root/Choose/never" not in record["feedback"]


def test_reads_are_recorded_on_request_and_stream_is_cleared(tmp_path: Path) -> None:
    _, recorder = run(tmp_path, ticks=2, reads=True)
    for record in recorder.records:
        reads = [a for a in record["activity"] if a["op"] == "READ"]
        assert [(a["key"], a["by"]) for a in reads] == [("/target/state", "demo/Root/Reader")]
        assert len(record["activity"]) == 3  # per tick only: the stream is cleared after each record
    assert Blackboard.activity_stream is None  # the recorder turned it on, close() turned it off


def test_client_outside_the_tree_falls_back_to_its_name(tmp_path: Path) -> None:
    root = build_tree()
    recorder = TickRecorder(root, None)
    outsider = py_trees.blackboard.Client(name="harness")
    outsider.register_key(key="/episode/attempts", access=Access.WRITE)
    outsider.set("/episode/attempts", 4)
    record = recorder.record(0, 0.0)
    assert record["activity"] == [{"key": "/episode/attempts", "by": "harness", "op": "INITIALISED", "value": 4}]
    recorder.close()


def test_summarise_value() -> None:
    assert summarise_value(np.array([1.23456789, 2.0, np.nan, np.inf])) == [1.23457, 2.0, "nan", "inf"]
    assert summarise_value(np.arange(16).reshape(4, 4))[3] == [12, 13, 14, 15]
    big = summarise_value(np.linspace(0.0, 1.0, 101))
    assert big == {"shape": [101], "dtype": "float64", "min": 0.0, "max": 1.0, "mean": 0.5}
    mask = np.zeros((20, 20), dtype=bool)
    mask[:3, :5] = True
    assert summarise_value(mask) == {"shape": [20, 20], "dtype": "bool", "true": 15}
    assert summarise_value(np.full(100, np.nan)) == {"shape": [100], "dtype": "float64"}
    assert summarise_value(float("nan")) == "nan"
    assert summarise_value(float("-inf")) == "-inf"
    assert summarise_value(np.float32(0.1)) == pytest.approx(0.1)
    assert summarise_value(1 / 3) == 0.333333
    assert summarise_value(Status.RUNNING) == "RUNNING"
    assert summarise_value(list(range(25))) == list(range(20)) + ["... (5 more)"]
    assert summarise_value("x" * 300) == "x" * 200 + "…"

    @dataclasses.dataclass
    class Nested:
        inner: object

    deep = summarise_value(Nested(Nested(Nested(Nested(1)))))
    assert deep["inner"]["inner"]["inner"].startswith("test_summarise_value.<locals>.Nested(")
    assert summarise_value(Target(np.zeros(3), False, 0.25)) == {"P_hat": [0.0, 0.0, 0.0], "valid": False,
                                                                 "confidence": 0.25}

    class Broken:
        def __str__(self) -> str:
            raise RuntimeError("no")

    assert summarise_value(Broken()) == "<Broken>"
    json.dumps(summarise_value({"a": [np.nan, {"b": np.ones((5, 5))}]}), allow_nan=False)


def test_tree_structure_matches_dot_ids() -> None:
    root = build_tree()
    structure = tree_structure(root)
    assert structure["id"] == "n0" and structure["kind"] == "composite" and structure["type"] == "Sequence"
    assert structure["params"] == {"memory": False}
    flat = []

    def flatten(node: dict) -> None:
        flat.append(node)
        for child in node["children"]:
            flatten(child)

    flatten(structure)
    assert [n["id"] for n in flat] == [f"n{k}" for k in range(len(flat))]
    assert [n["path"] for n in flat] == [p for p, _ in walk(root)]
    source = to_dot(root)
    for node in flat:
        assert f'id="{node["id"]}", label=' in source and f'tooltip="{node["path"]}"' in source
    assert flat[3]["kind"] == "composite" and flat[4]["kind"] == "leaf"
    assert flat[1]["subtree"] is None


class _Scripts(html.parser.HTMLParser):
    """Collects the text of every <script> element with its attributes."""

    def __init__(self) -> None:
        super().__init__()
        self.scripts: list[tuple[dict, str]] = []
        self._attrs: dict | None = None

    def handle_starttag(self, tag: str, attrs: list) -> None:
        if tag == "script":
            self._attrs = dict(attrs)
            self.scripts.append((self._attrs, ""))

    def handle_data(self, data: str) -> None:
        if self._attrs is not None:
            attrs, text = self.scripts[-1]
            self.scripts[-1] = (attrs, text + data)

    def handle_endtag(self, tag: str) -> None:
        if tag == "script":
            self._attrs = None


def check_replay(path: Path, records: list[dict], tmp_path: Path) -> str:
    page = path.read_text(encoding="utf-8")
    assert not re.search(r"\b(?:src|href)\s*=", page, flags=re.IGNORECASE)
    assert "url(" not in page and "@import" not in page
    parser = _Scripts()
    parser.feed(page)
    data = [text for attrs, text in parser.scripts if attrs.get("type") == "application/json"]
    code = [text for attrs, text in parser.scripts if "type" not in attrs]
    assert len(data) == 1 and len(code) == 1
    assert [attrs.get("id") for attrs, _ in parser.scripts if attrs.get("type")] == ["replay-data"]
    assert json.loads(data[0])["records"] == records
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: cannot syntax-check the replay script")
    script = tmp_path / "replay.js"
    script.write_text(code[0], encoding="utf-8")
    result = subprocess.run([node, "--check", str(script)], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    return page


def test_replay_html_without_svg(tmp_path: Path) -> None:
    root, recorder = run(tmp_path)
    recorder.records[1]["feedback"]["demo/Root/Reader"] = "</script><script>alert(1)</script> <!--"
    out = tmp_path / "replay" / "replay.html"
    write_replay_html(out, tree_structure(root), recorder.records, title="demo <run>")
    page = check_replay(out, recorder.records, tmp_path)
    assert "<title>demo &lt;run&gt;</title>" in page
    assert 'id="tree-view"' in page and "<svg" not in page


@pytest.mark.skipif(shutil.which("dot") is None, reason="graphviz (dot) is not installed")
def test_replay_html_with_svg(tmp_path: Path) -> None:
    root, recorder = run(tmp_path)
    svg = render(to_dot(root), "svg").decode("utf-8")
    out = tmp_path / "replay.html"
    write_replay_html(out, tree_structure(root), recorder.records, title="demo", svg=svg)
    page = check_replay(out, recorder.records, tmp_path)
    assert "<?xml" not in page and "<!DOCTYPE svg" not in page
    assert '<g id="n0" class="node">' in page and 'id="tree-view"' in page


def test_replay_html_with_no_records(tmp_path: Path) -> None:
    out = tmp_path / "empty.html"
    write_replay_html(out, tree_structure(build_tree()), [], title="empty")
    check_replay(out, [], tmp_path)
