"""Leaves come in through the ``harvest_bt.leaves`` entry-point group (the built-in ones included); importing registers nothing."""

from __future__ import annotations

import importlib
import sys
import textwrap

import pytest

from harvest_bt.tree.builtins import register_builtins
from harvest_bt.tree.loader import TreeLibrary
from harvest_bt.tree.plugins import PluginError, load_entry_points
from harvest_bt.tree.registry import Registry


def install_fake_distribution(tmp_path, monkeypatch, entry_points: str, module_source: str) -> None:
    """A minimal installed distribution (dist-info with entry_points.txt) on sys.path."""
    (tmp_path / "spray_leaves.py").write_text(textwrap.dedent(module_source))
    dist = tmp_path / "spray_leaves-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: spray-leaves\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[harvest_bt.leaves]\n" + entry_points)
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    monkeypatch.delitem(sys.modules, "spray_leaves", raising=False)


LEAF = """
    import py_trees
    from harvest_bt.tree.spec import HarvestBehaviour, ParamInfo

    class SprayLeaf(HarvestBehaviour):
        '''Spray the canopy.'''
        PARAMS = {"litres": ParamInfo(float, required=False, default_value=0.5, minimum=0.0)}

        def update(self):
            return py_trees.common.Status.SUCCESS
"""


def test_an_entry_point_leaf_is_registered_and_usable_in_a_tree(tmp_path, monkeypatch):
    install_fake_distribution(tmp_path, monkeypatch, "Spray = spray_leaves:SprayLeaf\n", LEAF)
    registry = Registry()
    register_builtins(registry)
    assert "Spray" in load_entry_points(registry)
    tree = tmp_path / "spray.yaml"
    tree.write_text("trees:\n  spray:\n    root:\n      Spray: {litres: 2.0}\n")
    root = TreeLibrary.load([tree], registry=registry).build("spray")
    assert type(root).__name__ == "SprayLeaf" and root.params["litres"] == 2.0
    tree.write_text("trees:\n  spray:\n    root:\n      Spray: {litres: -1.0}\n")
    with pytest.raises(Exception, match="litres"):
        TreeLibrary.load([tree], registry=registry)


def test_a_broken_entry_point_is_one_clear_error(tmp_path, monkeypatch):
    install_fake_distribution(tmp_path, monkeypatch, "Spray = spray_leaves:NoSuchLeaf\n", LEAF)
    with pytest.raises(PluginError, match=r"entry point 'Spray = spray_leaves:NoSuchLeaf' \(harvest_bt.leaves\)"):
        load_entry_points(Registry())


MODULE_LEAVES = """
    import py_trees
    from harvest_bt.tree.registry import register_leaf
    from harvest_bt.tree.spec import HarvestBehaviour

    @register_leaf()
    class Prune(HarvestBehaviour):
        def update(self):
            return py_trees.common.Status.SUCCESS

    @register_leaf("Mow")
    class MowLeaf(HarvestBehaviour):
        def update(self):
            return py_trees.common.Status.SUCCESS

    class Unmarked(HarvestBehaviour):
        pass

    def register(registry):
        registry.add_leaf("Weed", Unmarked, origin="spray_leaves")
"""


def test_a_module_entry_point_registers_its_marked_leaves_and_a_function_is_called(tmp_path, monkeypatch):
    install_fake_distribution(tmp_path, monkeypatch, "mine = spray_leaves\nmore = spray_leaves:register\n",
                              MODULE_LEAVES)
    registry = Registry()
    assert {"mine", "more"} <= set(load_entry_points(registry))
    assert {"Prune", "Mow", "Weed"} <= set(registry.names()) and "Unmarked" not in registry.names()


def test_importing_the_leaves_registers_nothing_and_the_default_registry_has_them():
    import harvest_bt.behaviours as leaves
    from harvest_bt.tree.plugins import default_registry

    assert Registry().names() == []          # no global registry filled by the import above
    fresh = Registry()
    leaves.register(fresh)
    shipped = {"Detect", "BuildCandidates", "Schedule", "TrackTarget", "QueryPolicy", "ExecuteChunk", "RecordAttempt"}
    assert shipped <= set(fresh.names())
    registry = default_registry()            # built-ins + the package's own harvest_bt.leaves entry point
    assert shipped | {"Sequence", "Subtree", "Recovery"} <= set(registry.names())
    assert registry is not default_registry()  # a new one per call: nothing shared between callers
