"""The layers import in one direction only (docs/design.md §2), and nothing imports in a circle.

Every module of the installed package is read from its source file — found through pyproject.toml's
``package-dir`` map, so ``behaviours/`` is checked as ``harvest_bt.behaviours`` and the map cannot
hide an upward import — and every ``import``/``from … import`` naming a ``harvest_bt`` module is
checked, at module level and inside functions alike (a deferred import is still a dependency):

    core (harvest_bt.*)  ←  drivers (harvest_bt.drivers), leaves (harvest_bt.behaviours)
                         ←  session (harvest_bt.session)  ←  learning (harvest_bt.learning)  ←  cli

A module may import its own layer and those to its left; drivers and leaves never import each
other. Module-level imports between harvest_bt modules must not form a cycle.
"""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: (layer, rank, module prefix); the first prefix that matches wins, so the core is last.
LAYERS = (
    ("cli", 4, "harvest_bt.cli"),
    ("learning", 3, "harvest_bt.learning"),
    ("session", 2, "harvest_bt.session"),
    ("drivers", 1, "harvest_bt.drivers"),
    ("leaves", 1, "harvest_bt.behaviours"),
    ("core", 0, "harvest_bt"),
)
#: layers of one rank that must not import each other
APART = {frozenset({"drivers", "leaves"})}


def layer_of(module: str) -> tuple[str, int]:
    for name, rank, prefix in LAYERS:
        if module == prefix or module.startswith(prefix + "."):
            return name, rank
    raise ValueError(f"{module} is not a harvest_bt module")


def source_modules(repo: Path = REPO) -> dict[str, Path]:
    """Module name → source file of every module the package installs (pyproject's package-dir)."""
    tool = tomllib.loads((repo / "pyproject.toml").read_text())["tool"]["setuptools"]
    package_dir = tool["package-dir"]
    modules = {}
    for package in tool["packages"]:
        # the longest mapped prefix gives the folder (setuptools' rule)
        base = max((p for p in package_dir if package == p or package.startswith(p + ".")), key=len)
        folder = repo / package_dir[base] / Path(*package[len(base):].strip(".").split(".")) \
            if package != base else repo / package_dir[base]
        for path in sorted(folder.glob("*.py")):
            name = package if path.stem == "__init__" else f"{package}.{path.stem}"
            modules[name] = path
    return modules


def imports_of(module: str, source: str, is_package: bool, known: set[str]) -> list[tuple[str, int, bool]]:
    """(imported harvest_bt module, line, at module level) for every import in ``source``."""
    tree = ast.parse(source)
    # imports run at import time: module-level statements and those in module-level try/if blocks
    # (not `if TYPE_CHECKING:`), not those inside functions or classes
    top_level: set[int] = set()
    pending = list(tree.body)
    while pending:
        node = pending.pop()
        top_level.add(id(node))
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        if isinstance(node, (ast.If, ast.Try)):
            pending.extend(getattr(node, "body", []) + getattr(node, "orelse", []) + getattr(node, "finalbody", [])
                           + [s for h in getattr(node, "handlers", []) for s in h.body])
    package = module if is_package else module.rpartition(".")[0]
    found = []

    def add(target: str, node: ast.AST) -> None:
        if target == "harvest_bt" or target.startswith("harvest_bt."):
            while target not in known and "." in target:  # an attribute, not a module: its module
                target = target.rpartition(".")[0]
            found.append((target, node.lineno, id(node) in top_level))

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name, node)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parent = ".".join(parts[:len(parts) - node.level + 1])
                base = f"{parent}.{base}" if base else parent
            for alias in node.names:
                add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base, node)
    return found


def upward_imports(modules: dict[str, str]) -> list[str]:
    """One line per import that breaks the layering, for sources ``{module: source}``."""
    known = set(modules)
    problems = []
    for module, source in sorted(modules.items()):
        own, rank = layer_of(module)
        for target, line, _ in imports_of(module, source, module.endswith("__init__") or _is_package(module, known),
                                          known):
            other, other_rank = layer_of(target)
            if other_rank > rank or (other != own and frozenset({own, other}) in APART):
                problems.append(f"{module}:{line}: {own} imports {other} ({target})")
    return problems


def _is_package(module: str, known: set[str]) -> bool:
    return any(m.startswith(module + ".") for m in known)


def import_cycles(modules: dict[str, str]) -> list[list[str]]:
    """The cycles (strongly connected components of more than one module) of module-level imports."""
    known = set(modules)
    graph = {m: {t for t, _, top in imports_of(m, s, _is_package(m, known), known) if top and t != m}
             for m, s in modules.items()}
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v: str) -> None:  # Tarjan
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _sources() -> dict[str, str]:
    return {m: p.read_text() for m, p in source_modules().items()}


def test_every_installed_module_is_found_through_the_package_dir_map():
    modules = source_modules()
    assert "harvest_bt.behaviours.tracking" in modules and modules["harvest_bt.behaviours.tracking"] == \
        REPO / "behaviours" / "tracking.py"
    assert "harvest_bt.drivers.sim.profile" in modules and "harvest_bt.tree.loader" in modules
    on_disk = {p for d in ("harvest_bt", "behaviours", "drivers", "trees") for p in (REPO / d).rglob("*.py")}
    assert on_disk == set(modules.values()), "a source folder is missing from pyproject's packages"


def test_no_module_imports_a_layer_above_its_own():
    assert upward_imports(_sources()) == []


def test_module_level_imports_form_no_cycle():
    assert import_cycles(_sources()) == []


def test_the_check_fails_on_an_upward_or_sideways_import_and_on_a_cycle():
    modules = {
        "harvest_bt": "",
        "harvest_bt.motion": "",
        "harvest_bt.motion.executor": "def f():\n    from harvest_bt.drivers.sim import world\n",
        "harvest_bt.drivers": "", "harvest_bt.drivers.sim": "", "harvest_bt.drivers.sim.world": "",
        "harvest_bt.behaviours": "", "harvest_bt.behaviours.policy": "from ..drivers.sim import world\n",
        "harvest_bt.learning": "", "harvest_bt.learning.a": "from . import b\n", "harvest_bt.learning.b": "from .a import x\n",
    }
    problems = upward_imports(modules)
    assert problems == ["harvest_bt.behaviours.policy:1: leaves imports drivers (harvest_bt.drivers.sim.world)",
                        "harvest_bt.motion.executor:2: core imports drivers (harvest_bt.drivers.sim.world)"]
    assert import_cycles(modules) == [["harvest_bt.learning.a", "harvest_bt.learning.b"]]
