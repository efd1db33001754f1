"""A Session: everything one run is assembled from, in one place, for `run`, `eval` and `collect`.

A session holds a driver profile (with the caller's config edits), the tree library (the shipped
trees plus ``HARVEST_BT_TREE_PATH`` and extra paths), the named tree and its parameter overrides —
the profile's ``params`` where the tree has them, then the caller's (``--set``), validated by
building the tree once before any driver starts. :meth:`Session.drivers` opens the profile's drivers
for one run (a seed, optionally a policy brought by the caller) and closes them afterwards;
:meth:`Session.run` runs the tree on them with the dumps. The policy's control rate is the tree's
``control_rate`` parameter (docs/design.md §4), handed to the backend and to :meth:`make_policy`.

This is the assembly layer (docs/design.md §2): above the core, the drivers and the leaves, below
learning and the CLI.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from harvest_bt.drivers.policies import make_policy
from harvest_bt.drivers.profiles import Profile, ProfileError, load_profile
from harvest_bt.interfaces import Drivers, Policy
from harvest_bt.method.params import EXECUTION
from harvest_bt.run import RunReport, run_tree
from harvest_bt.tree.errors import did_you_mean
from harvest_bt.tree.loader import TreeLibrary, default_tree_paths

#: The tree parameter that sets the control rate (Hz); trees without it run at EXECUTION's.
CONTROL_RATE_PARAM = "control_rate"


@dataclass(frozen=True)
class Session:
    """A profile + tree library + tree + overrides; see the module doc."""

    profile: Profile
    library: TreeLibrary
    tree: str
    overrides: dict[str, Any]

    @classmethod
    def create(cls, tree: str = "harvest", profile: str | Path | Profile = "sim", *,
               trees: Sequence[str | Path] = (), config: dict[str, Any] | None = None,
               params: dict[str, Any] | None = None, library: TreeLibrary | None = None) -> Session:
        """Load ``profile`` (a name, a file or a :class:`Profile`) and the tree library, set the
        ``config`` entries (:meth:`Profile.with_config`) and the tree parameter overrides: the
        profile's params that the tree has, then ``params``. Raises ProfileError, TreeLoadError
        (an unknown tree or parameter, an invalid value) before any driver is built."""
        prof = profile if isinstance(profile, Profile) else load_profile(str(profile))
        if config:
            prof = prof.with_config(config)
        if library is None:
            library = TreeLibrary.load(default_tree_paths() + [Path(p) for p in trees])
        prof.check()  # the config against the backend's schema
        known = {name for t in library.names() for name in library.params_of(t)}
        for name in prof.params:
            if name not in known:
                raise ProfileError(f"{prof.path}: params: {name!r} is no tree's parameter"
                                   f"{did_you_mean(str(name), sorted(known))}")
        scope = library.params_of(tree)
        overrides = {k: v for k, v in prof.params.items() if k in scope}
        overrides.update(params or {})
        session = cls(prof, library, tree, overrides)
        session.build_tree()  # validates the overrides before any driver starts
        return session

    def with_config(self, edits: dict[str, Any], merge: bool = False) -> Session:
        """The same session on the profile with ``edits`` set in its config (``merge``: mappings
        merged into those there, :meth:`~harvest_bt.drivers.profiles.Profile.with_config`)."""
        return replace(self, profile=self.profile.with_config(edits, merge=merge))

    def with_params(self, **params: Any) -> Session:
        """The same session with more tree parameter overrides (validated)."""
        session = replace(self, overrides={**self.overrides, **params})
        session.build_tree()
        return session

    @property
    def params(self) -> dict[str, Any]:
        """The tree's parameters as this session runs it: the tree file's scope with the overrides."""
        return {**self.library.params_of(self.tree), **self.overrides}

    @property
    def control_rate(self) -> float:
        """The control rate (Hz) of the tree's ``control_rate`` parameter."""
        return float(self.params.get(CONTROL_RATE_PARAM, EXECUTION.control_rate))

    def build_tree(self):
        """A fresh py_trees tree of :attr:`tree` with the overrides."""
        return self.library.build(self.tree, overrides=self.overrides)

    def make_policy(self, policy_config: dict[str, Any], seed: int) -> Policy:
        """A policy from a profile-style ``policy`` config (``{type: act, checkpoint: ...}`` or
        ``{type: demonstrator}``, with the profile's demonstrator options) at the tree's rate; a
        checkpoint runs on the profile policy's ``device`` unless the config names one."""
        config = dict(policy_config)
        device = (self.profile.config.get("policy") or {}).get("device")
        if config.get("type") == "act" and device is not None:
            config.setdefault("device", device)
        return make_policy(config, self.control_rate, seed, self.profile.config.get("demonstrator"))

    def open_drivers(self, seed: int | None = None, policy: Policy | None = None) -> Drivers:
        """The profile's drivers for one run; the caller closes them (:meth:`Drivers.close`)."""
        return self.profile.build(seed=seed, control_rate=self.control_rate, policy=policy)

    @contextlib.contextmanager
    def drivers(self, seed: int | None = None, policy: Policy | None = None) -> Iterator[Drivers]:
        """:meth:`open_drivers` as a context: the drivers are closed however the block ends."""
        drivers = self.open_drivers(seed, policy)
        try:
            yield drivers
        finally:
            drivers.close()

    def run(self, drivers: Drivers, out_dir: Path | None = None, max_ticks: int = 200_000,
            on_attempt: Callable[[dict[str, Any]], None] | None = None,
            on_tick: Callable[[int, float], None] | None = None, **params: Any) -> RunReport:
        """Run the tree on ``drivers`` to the end with the dumps in ``out_dir``; ``params`` are
        overrides for this run only (e.g. ``max_attempts``)."""
        return run_tree(self.library, self.tree, drivers, out_dir=out_dir, overrides={**self.overrides, **params},
                        max_ticks=max_ticks, on_attempt=on_attempt, on_tick=on_tick)
