"""The broken-tree corpus: one fault per case, each with its exact expected message.

A case is a ``*.yaml`` file in ``tests/broken_trees/`` or a subfolder (loaded as a directory). The
file that holds the fault starts with ``# expect: LINE:COL: PATH: MESSAGE``; the test loads the case
and asserts that the only error reported is exactly that, prefixed by the file name.
"""

from __future__ import annotations

from pathlib import Path

import py_trees
import pytest
import yaml

from harvest_bt.tree import located_yaml
from harvest_bt.tree.errors import TreeError, TreeLoadError, format_errors
from harvest_bt.tree.loader import TreeLibrary
from harvest_bt.tree.registry import Registry
from standins import Detect, Execute, TrackTarget, standin_registry


CORPUS = Path(__file__).parent / "broken_trees"
#: the syntax errors' wording is libyaml's (PyYAML's wheels carry it; the loader uses it when there)
pytestmark = pytest.mark.skipif(not yaml.__with_libyaml__, reason="messages are worded by libyaml")
EXPECT = "# expect: "


@pytest.fixture(autouse=True)
def clean_blackboard() -> None:
    py_trees.blackboard.Blackboard.clear()


@pytest.fixture
def registry() -> Registry:
    return standin_registry(Detect, TrackTarget, Execute)


def cases() -> list[str]:
    return sorted(p.name for p in CORPUS.iterdir() if p.is_dir() or p.suffix == ".yaml")


def expectations(case: Path) -> list[str]:
    """``FILE:EXPECTED`` for each file of the case carrying an ``# expect:`` first line."""
    files = sorted(case.glob("*.yaml")) if case.is_dir() else [case]
    out = []
    for file in files:
        first = file.read_text().splitlines()[0]
        if first.startswith(EXPECT):
            out.append(f"{file}:{first.removeprefix(EXPECT)}")
    return out


def load_errors(paths: list[str], registry: Registry) -> list[TreeError]:
    with pytest.raises(TreeLoadError) as info:
        TreeLibrary.load(paths, registry)
    return info.value.errors


def test_corpus_covers_the_required_faults() -> None:
    required = {"yaml_syntax_error.yaml", "empty_file.yaml", "top_level_list.yaml", "unknown_node_type.yaml",
                "unknown_parameter.yaml", "missing_required_parameter.yaml", "mistyped_parameter.yaml",
                "out_of_range_parameter.yaml", "value_not_in_choices.yaml", "decorator_with_two_children.yaml",
                "leaf_with_children.yaml", "unknown_subtree.yaml", "subtree_cycle.yaml", "dup_trees",
                "unresolved_param.yaml", "unknown_subtree_override.yaml", "bad_include.yaml"}
    assert required <= set(cases())


@pytest.mark.parametrize("case", cases())
def test_broken_tree(case: str, registry: Registry, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(CORPUS)     # file names in messages are relative, as given
    expected = expectations(Path(case))
    assert expected, f"{case}: no '{EXPECT}' line"
    assert [str(e) for e in load_errors([case], registry)] == expected


def test_all_errors_of_all_files_are_reported_in_one_pass(registry: Registry, tmp_path: Path) -> None:
    (tmp_path / "one.yaml").write_text(
        "trees:\n"
        "  harvest:\n"
        "    root:\n"
        "      Sequence:\n"
        "        children:\n"
        "          - Detcet\n"
        "          - TrackTarget: {T_max: -1, alpha: 2}\n"
        "          - Subtree: {tree: elsewhere}\n")
    (tmp_path / "two.yaml").write_text("trees:\n  other:\n    root: {Inverter: {child: Detect, extra: 1}}\n")
    (tmp_path / "three.yaml").write_text("trees: [\n")
    errors = load_errors([str(tmp_path)], registry)
    one, three, two = (str(tmp_path / n) for n in ("one.yaml", "three.yaml", "two.yaml"))
    assert format_errors(errors).splitlines() == [
        f"{one}:4:7: harvest/Sequence: missing required parameter 'memory'",
        f"{one}:6:13: harvest/Sequence: unknown node type 'Detcet' (did you mean 'Detect'?)",
        f"{one}:7:34: harvest/Sequence/TrackTarget: parameter 'T_max' = -1 is below the minimum 0",
        f"{one}:7:45: harvest/Sequence/TrackTarget: parameter 'alpha' = 2.0 is above the maximum 1.0",
        f"{one}:8:29: harvest/Sequence/elsewhere: unknown tree 'elsewhere'",
        f"{three}:2:1: invalid YAML: did not find expected node content (while parsing a flow node at 2:1)",
        f"{two}:3:38: other/Inverter: Inverter takes no parameters, got 'extra'",
    ]


def test_missing_search_path_entry(registry: Registry, tmp_path: Path) -> None:
    errors = load_errors([str(tmp_path / "nope")], registry)
    assert [str(e) for e in errors] == [f"{tmp_path / 'nope'}: no such file or directory"]


@pytest.mark.parametrize(("text", "expected"), [
    ("a: 1\n---\nb: 2\n", "f.yaml:2:1: invalid YAML: but found another document"
                           " (expected a single document in the stream at 1:1)"),
    ("a: !custom 1\n", "f.yaml:1:4: invalid YAML: could not determine a constructor for the tag '!custom'"),
    ("a: !!set {x}\n", "f.yaml:1:4: invalid YAML: unsupported tag 'tag:yaml.org,2002:set'"),
    ("b: &b {x: 1}\nc:\n  <<: *b\n", "f.yaml:3:3: invalid YAML: merge keys ('<<') are not supported"),
    ("? [1]\n: 2\n", "f.yaml:1:3: invalid YAML: a mapping key must be a plain value"),
])
def test_yaml_faults(text: str, expected: str) -> None:
    assert [str(e) for e in located_yaml.parse(text, "f.yaml").errors] == [expected]


def test_located_values_remember_their_marks() -> None:
    doc = located_yaml.parse("a: &x [1, {b: 2}]\nc: *x\n", "f.yaml")
    assert doc.errors == [] and located_yaml.to_plain(doc.value) == {"a": [1, {"b": 2}], "c": [1, {"b": 2}]}
    assert doc.value.key_marks["c"] == located_yaml.Mark("f.yaml", 2, 1)
    assert doc.value["a"].item_marks[1] == located_yaml.Mark("f.yaml", 1, 11)
    assert doc.value["a"][1].value_marks["b"] == located_yaml.Mark("f.yaml", 1, 15)


def test_tree_error_format() -> None:
    assert str(TreeError("t.yaml", 3, 5, "harvest/Attempt", "boom")) == "t.yaml:3:5: harvest/Attempt: boom"
    assert str(TreeError("t.yaml", 3, 5, "", "boom")) == "t.yaml:3:5: boom"
    assert str(TreeError("", 0, 0, "", "unknown tree 'x'")) == "unknown tree 'x'"
