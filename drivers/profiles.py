"""Driver profiles: YAML files that pick the backends of a run (docs/design.md §6).

A profile is ``trees/profiles/<name>.yaml`` (or any path)::

    description: what it runs on
    backend: package.module:function   # function(config, seed, *, control_rate, policy=None) -> Drivers
    params: {k: 10}                    # tree parameter overrides for runs with this profile
    config: {...}                      # handed to the backend, checked first against its CONFIG_SPEC

The backend is imported only when the profile is used, so the core never imports a concrete driver.
It is called with the profile's ``config``, the run's seed, the tree's ``control_rate`` (Hz) and, when
the caller brings one, the ``policy`` to drive the arm instead of the one the config names; runs
assemble all this through :class:`harvest_bt.session.Session`.
"""

from __future__ import annotations

import copy
import importlib
import inspect
from dataclasses import dataclass, field, replace
from importlib.resources import files
from pathlib import Path
from typing import Any

import yaml

from harvest_bt.config_schema import check_config
from harvest_bt.interfaces import Drivers, Policy
from harvest_bt.method.params import EXECUTION

KEYS = {"description", "backend", "params", "config"}


class ProfileError(ValueError):
    """A profile that cannot be used; the message is one line naming the file and the value."""


@dataclass
class Profile:
    name: str
    path: Path
    backend: str
    description: str = ""
    params: dict[str, Any] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)

    def backend_function(self) -> tuple[Any, Any]:
        """(the backend's module, its build function); ProfileError when it cannot be imported."""
        module_name, _, func_name = self.backend.partition(":")
        try:
            module = importlib.import_module(module_name)
            return module, getattr(module, func_name)
        except (ImportError, AttributeError) as exc:
            raise ProfileError(f"{self.path}: backend '{self.backend}' cannot be loaded: {exc}") from exc

    def check(self) -> None:
        """Check the config against the backend's ``CONFIG_SPEC`` (when it declares one; see
        :mod:`harvest_bt.config_schema`): ProfileError with every problem, before anything is built."""
        module, _ = self.backend_function()
        spec = getattr(module, "CONFIG_SPEC", None)
        problems = check_config(self.config, spec) if spec is not None else []
        if problems:
            raise ProfileError(f"{self.path}: " + "; ".join(problems))

    def build(self, seed: int | None = None, *, control_rate: float = EXECUTION.control_rate,
              policy: Policy | None = None) -> Drivers:
        """Check the config, import the backend and build the drivers (see the module doc for the arguments)."""
        self.check()
        _, func = self.backend_function()
        try:
            inspect.signature(func).bind(self.config, seed, control_rate=control_rate, policy=policy)
        except (TypeError, ValueError) as exc:
            raise ProfileError(f"{self.path}: backend '{self.backend}' must be callable as "
                               f"(config, seed, *, control_rate, policy): {exc}") from exc
        return func(self.config, seed, control_rate=control_rate, policy=policy)

    def with_config(self, edits: dict[str, Any], merge: bool = False) -> Profile:
        """A copy whose config has each entry of ``edits`` set (``{"policy": {"type": "demonstrator"}}``
        replaces the policy). ``merge``: a mapping merges into the mapping already there, one level
        deep (``{"demonstrator": {"speed": 0.1}}`` keeps the other options), as a user's config
        overrides are applied."""
        config = copy.deepcopy(self.config)
        for key, value in edits.items():
            if merge and isinstance(value, dict) and isinstance(config.get(key), dict):
                config[key] = {**config[key], **copy.deepcopy(value)}
            else:
                config[key] = copy.deepcopy(value)
        return replace(self, config=config, params=dict(self.params))


def profiles_dir() -> Path:
    return Path(str(files("harvest_bt.trees"))) / "profiles"


def available_profiles() -> list[str]:
    return sorted(p.stem for p in profiles_dir().glob("*.yaml"))


def load_profile(name_or_path: str) -> Profile:
    """Load a shipped profile by name, or a profile file by path."""
    path = Path(name_or_path)
    if not (path.suffix in (".yaml", ".yml") and path.exists()):
        path = profiles_dir() / f"{name_or_path}.yaml"
        if not path.exists():
            raise ProfileError(f"unknown profile '{name_or_path}' (available: {', '.join(available_profiles())})")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}:{mark.column + 1}" if mark else ""
        raise ProfileError(f"{path}{where}: invalid YAML: {getattr(exc, 'problem', exc)}") from exc
    if not isinstance(data, dict):
        raise ProfileError(f"{path}: a profile must be a mapping with 'backend'")
    unknown = set(data) - KEYS
    if unknown:
        raise ProfileError(f"{path}: unknown key(s) {sorted(unknown)} (allowed: {sorted(KEYS)})")
    backend = data.get("backend")
    if not isinstance(backend, str) or ":" not in backend:
        raise ProfileError(f"{path}: 'backend' must be 'module:function', got {backend!r}")
    for key in ("params", "config"):
        if not isinstance(data.get(key) or {}, dict):
            raise ProfileError(f"{path}: '{key}' must be a mapping, got {data[key]!r}")
    return Profile(name=path.stem, path=path, backend=backend, description=str(data.get("description", "")),
                   params=dict(data.get("params") or {}), config=dict(data.get("config") or {}))
