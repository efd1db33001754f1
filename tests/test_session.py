"""The Session (harvest_bt.session): one assembly of profile, overrides, tree library and drivers for
run, eval and collect; the tree's control rate reaches the drivers and the policy; drivers are closed."""

from __future__ import annotations

import pytest

from harvest_bt.drivers.demonstrator import ScriptedDemonstrator
from harvest_bt.drivers.profiles import load_profile
from harvest_bt.interfaces import Drivers
from harvest_bt.session import Session
from harvest_bt.tree.errors import TreeLoadError


def test_profile_params_apply_where_the_tree_has_them_and_bad_overrides_fail_before_any_driver(library):
    session = Session.create("harvest", "mock", library=library, params={"T_max": 2})
    assert session.overrides == {"k": 10, "T_max": 2}                       # mock.yaml's k, then the caller's
    assert session.params["T_max"] == 2 and session.params["alpha"] == 0.5  # the tree's scope under them
    with pytest.raises(TreeLoadError, match="no parameter 'T_maks'"):
        Session.create("harvest", "mock", library=library, params={"T_maks": 2})
    with pytest.raises(TreeLoadError, match="'k'"):
        session.with_params(k=-1)


def test_the_trees_control_rate_reaches_the_drivers_and_the_policies_it_makes(library):
    session = Session.create("harvest", "mock", library=library, params={"control_rate": 6.0})
    assert session.control_rate == 6.0
    with session.drivers(seed=0) as drivers:
        assert drivers.motion.control_rate == 6.0
    demonstrator = session.make_policy({"type": "demonstrator", "speed": 0.06}, seed=1)
    assert isinstance(demonstrator, ScriptedDemonstrator)
    assert demonstrator.control_rate == 6.0 and demonstrator.step == pytest.approx(0.01)
    parting = session.make_policy({"type": "demonstrator", "part_at": 0.04, "grip_rate": 3.0}, seed=1)
    assert parting.part_at == 0.04 and parting.grip_step == pytest.approx(0.5)  # opening per control period
    assert Session.create("harvest", "mock", library=library).control_rate == 12.0  # trees/params.yaml


def test_a_policy_brought_by_the_caller_drives_and_the_drivers_are_closed_however_the_run_ends(library, monkeypatch):
    session = Session.create("harvest", "mock", library=library)
    closed = []
    monkeypatch.setattr(Drivers, "close", lambda self: closed.append(self) or [])
    mine = ScriptedDemonstrator(seed=3)
    with pytest.raises(RuntimeError, match="stop here"):
        with session.drivers(seed=0, policy=mine) as drivers:
            assert drivers.policy is mine
            raise RuntimeError("stop here")
    assert closed == [drivers]


def test_a_run_takes_per_run_overrides_and_config_edits_replace_or_merge(library):
    session = Session.create("harvest", "mock", library=library)
    with session.drivers(seed=0) as drivers:
        report = session.run(drivers, max_attempts=1)
    assert len(report.attempts) == 1 and report.end_reason is not None
    merged = session.with_config({"policy": {"step": 0.02}}, merge=True)
    assert merged.profile.config["policy"] == {"chunk_size": 100, "step": 0.02}
    replaced = session.with_config({"policy": {"step": 0.02}})
    assert replaced.profile.config["policy"] == {"step": 0.02}
    assert session.profile.config["policy"] == load_profile("mock").config["policy"]  # the original is untouched


class _Device:
    def __init__(self, log, name, fail=False):
        self.log, self.name, self.fail = log, name, fail

    def close(self):
        self.log.append(self.name)
        if self.fail:
            raise OSError("device gone")


def test_drivers_close_each_driver_once_and_report_a_failing_one_without_raising():
    log: list[str] = []
    shared = _Device(log, "arm+gripper")
    drivers = Drivers(clock=None, camera=_Device(log, "camera", fail=True), arm=shared, gripper=shared,
                      detector=_Device(log, "detector"))
    problems = drivers.close()
    assert log == ["detector", "camera", "arm+gripper"]
    assert problems == ["camera.close() failed: device gone"]
