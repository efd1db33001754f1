"""RecoveryNode, RoundRobin and the clock-aware Timeout, tick by tick."""

from __future__ import annotations

import time
from types import SimpleNamespace

import py_trees
import pytest
from py_trees.common import Status

from harvest_bt.tree.controls import RecoveryNode, RoundRobin, Timeout

S, F, R = Status.SUCCESS, Status.FAILURE, Status.RUNNING


class Scripted(py_trees.behaviours.StatusQueue):
    """Returns its scripted statuses one per tick (then ``eventually``) and counts its ticks and halts."""

    def __init__(self, name: str, *statuses: Status, eventually: Status | None = None) -> None:
        super().__init__(name=name, queue=list(statuses), eventually=eventually)
        self.ticks = 0
        self.halts = 0

    def update(self) -> Status:
        self.ticks += 1
        return super().update()

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self.status == Status.RUNNING:
            self.halts += 1


def tick(node: py_trees.behaviour.Behaviour) -> Status:
    node.tick_once()
    return node.status


# ---------------------------------------------------------------------------------------------
# RecoveryNode


def test_recovery_success_passes_through() -> None:
    action, recovery = Scripted("action", S), Scripted("recovery", S)
    node = RecoveryNode("r", [action, recovery], number_of_retries=1)
    assert tick(node) == S
    assert (action.ticks, recovery.ticks) == (1, 0)


def test_recovery_runs_recovery_then_retries_action_in_the_same_tick() -> None:
    action, recovery = Scripted("action", F, S), Scripted("recovery", S)
    node = RecoveryNode("r", [action, recovery], number_of_retries=1)
    assert tick(node) == S
    assert (action.ticks, recovery.ticks) == (2, 1)


def test_recovery_running_children_keep_the_node_running() -> None:
    action, recovery = Scripted("action", R, F, R, S), Scripted("recovery", R, S)
    node = RecoveryNode("r", [action, recovery], number_of_retries=1)
    assert tick(node) == R and node.current_child is action      # action running
    assert tick(node) == R and node.current_child is recovery    # action failed, recovery running
    assert tick(node) == R and node.current_child is action      # recovery ok, action running again
    assert node.retry_count == 1
    assert tick(node) == S


def test_recovery_failure_of_the_recovery_fails() -> None:
    action, recovery = Scripted("action", F), Scripted("recovery", F)
    node = RecoveryNode("r", [action, recovery], number_of_retries=3)
    assert tick(node) == F
    assert (action.ticks, recovery.ticks) == (1, 1)


def test_recovery_fails_when_retries_are_used_up() -> None:
    action, recovery = Scripted("action", eventually=F), Scripted("recovery", eventually=S)
    node = RecoveryNode("r", [action, recovery], number_of_retries=2)
    assert tick(node) == F
    assert (action.ticks, recovery.ticks) == (3, 2)


def test_recovery_with_zero_retries_never_recovers() -> None:
    action, recovery = Scripted("action", F), Scripted("recovery", S)
    assert tick(RecoveryNode("r", [action, recovery], number_of_retries=0)) == F
    assert recovery.ticks == 0


def test_recovery_count_resets_on_success_and_on_a_fresh_run() -> None:
    action, recovery = Scripted("action", F, S, F, F), Scripted("recovery", eventually=S)
    node = RecoveryNode("r", [action, recovery], number_of_retries=1)
    assert tick(node) == S and node.retry_count == 0
    assert tick(node) == F      # a fresh run gets its retry again: F, recover, F → no retries left
    assert recovery.ticks == 2


def test_recovery_interrupt_halts_the_running_child() -> None:
    action, recovery = Scripted("action", F), Scripted("recovery", eventually=R)
    node = RecoveryNode("r", [action, recovery])
    assert tick(node) == R
    node.stop(Status.INVALID)
    assert recovery.halts == 1 and recovery.status == Status.INVALID
    assert node.status == Status.INVALID


def test_recovery_needs_two_children() -> None:
    with pytest.raises(ValueError, match="exactly 2 children, got 1"):
        RecoveryNode("r", [Scripted("a", S)])


# ---------------------------------------------------------------------------------------------
# RoundRobin


def test_round_robin_resumes_after_the_child_that_succeeded() -> None:
    a, b, c = Scripted("a", eventually=S), Scripted("b", eventually=S), Scripted("c", eventually=S)
    node = RoundRobin("rr", [a, b, c])
    assert [tick(node) for _ in range(4)] == [S, S, S, S]
    assert (a.ticks, b.ticks, c.ticks) == (2, 1, 1)


def test_round_robin_failing_child_passes_the_turn_in_the_same_tick() -> None:
    a, b, c = Scripted("a", eventually=F), Scripted("b", F, S), Scripted("c", eventually=S)
    node = RoundRobin("rr", [a, b, c])
    assert tick(node) == S and node.current_child is c     # a F, b F, c S
    assert (a.ticks, b.ticks, c.ticks) == (1, 1, 1)
    assert tick(node) == S and node.current_child is b     # from a: a F, b S
    assert (a.ticks, b.ticks, c.ticks) == (2, 2, 1)


def test_round_robin_fails_when_a_whole_round_failed_and_restarts_from_the_first() -> None:
    a, b = Scripted("a", S, F, S), Scripted("b", F)
    node = RoundRobin("rr", [a, b])
    assert tick(node) == S and node.position == 1
    assert tick(node) == F                                 # b F, a F: one full round
    assert (a.ticks, b.ticks) == (2, 1) and node.position == 0
    assert tick(node) == S and node.current_child is a


def test_round_robin_running_child_keeps_the_turn() -> None:
    a, b = Scripted("a", R, R, S), Scripted("b", eventually=S)
    node = RoundRobin("rr", [a, b])
    assert [tick(node) for _ in range(3)] == [R, R, S]
    assert b.ticks == 0
    assert tick(node) == S and node.current_child is b


def test_round_robin_interrupt_halts_the_running_child_and_rewinds() -> None:
    a, b = Scripted("a", S), Scripted("b", eventually=R)
    node = RoundRobin("rr", [a, b])
    assert tick(node) == S
    assert tick(node) == R and node.current_child is b
    node.stop(Status.INVALID)
    assert b.halts == 1 and b.status == Status.INVALID and node.position == 0


def test_round_robin_keeps_its_position_across_parent_resets() -> None:
    a, b = Scripted("a", eventually=S), Scripted("b", eventually=S)
    node = RoundRobin("rr", [a, b])
    parent = py_trees.composites.Sequence("seq", memory=True, children=[node])
    for _ in range(3):
        parent.tick_once()   # a fresh sequence run resets (stop(INVALID)) the finished round robin
    assert (a.ticks, b.ticks) == (2, 1)


# ---------------------------------------------------------------------------------------------
# Timeout


class FakeClock:
    """A settable clock: the sim clock stand-in."""

    def __init__(self) -> None:
        self.t = 100.0

    def now(self) -> float:
        return self.t


def test_timeout_runs_on_the_driver_clock() -> None:
    clock = FakeClock()
    child = Scripted("child", eventually=R)
    node = Timeout("budget", child, duration=10.0)
    node.setup(drivers=SimpleNamespace(clock=clock))
    assert tick(node) == R
    clock.t += 9.5
    assert tick(node) == R
    clock.t += 1.0
    assert tick(node) == F
    assert child.halts == 1 and child.status == Status.INVALID
    assert node.feedback_message == "timed out"


def test_timeout_restarts_its_budget_on_a_fresh_run_and_reflects_the_child() -> None:
    clock = FakeClock()
    child = Scripted("child", R, S, eventually=R)
    node = Timeout("budget", child, duration=1.0)
    node.setup(drivers=SimpleNamespace(clock=clock))
    assert tick(node) == R
    assert tick(node) == S
    clock.t += 5.0                  # a new run starts a new budget
    assert tick(node) == R


def test_timeout_without_a_clock_uses_monotonic_time() -> None:
    node = Timeout("budget", Scripted("child", eventually=R), duration=1.0)
    node.setup(drivers=SimpleNamespace())
    assert node.now is time.monotonic
    node.setup()
    assert node.now is time.monotonic
    assert tick(node) == R
