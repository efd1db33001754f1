"""Control nodes py_trees lacks, with the semantics Nav2 gives them, and a sim-clock-aware Timeout.

- :class:`RecoveryNode` (Nav2 ``RecoveryNode``): run an action, and on failure run a recovery and try
  the action again, up to ``number_of_retries`` times. It is the natural shape of the harvest
  loop's retract/reschedule recovery.
- :class:`RoundRobin` (Nav2 ``RoundRobin``): try alternatives in turn, resuming after the last one
  that worked, e.g. rotating recovery strategies.
- :class:`Timeout`: ``py_trees.decorators.Timeout`` reading time from the injected driver clock, since
  the simulator runs faster than real time and the paper's attempt budget is in sim seconds.

Both composites follow py_trees' composite conventions: statuses of children are reset when the
composite is entered afresh, a RUNNING child is halted (``stop(INVALID)``) when the composite is
interrupted, and ``current_child`` names the child ticked last.
"""

from __future__ import annotations

import time
import typing
from collections.abc import Callable

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import Status


def _reset_children(composite: py_trees.composites.Composite) -> None:
    """Invalidate children left with a status from a previous run (py_trees does so on entry)."""
    for child in composite.children:
        if child.status != Status.INVALID:
            child.stop(Status.INVALID)


class RecoveryNode(py_trees.composites.Composite):
    """Action (child 0) with a recovery (child 1), retried ``number_of_retries`` times.

    Tick child 0: SUCCESS → SUCCESS (the retry count resets), RUNNING → RUNNING. FAILURE → if retries
    remain, tick child 1 (in the same tick): RUNNING → RUNNING, SUCCESS → count one retry and go back
    to child 0 (in the same tick), FAILURE → FAILURE. No retries left → FAILURE.
    """

    def __init__(self, name: str, children: typing.Sequence[Behaviour], number_of_retries: int = 1) -> None:
        if len(children) != 2:
            raise ValueError(f"RecoveryNode takes exactly 2 children, got {len(children)}")
        super().__init__(name, children)
        self.number_of_retries = number_of_retries
        self.retry_count = 0

    def tick(self) -> typing.Iterator[Behaviour]:
        """Tick the action, or the recovery while recovering; see the class docstring."""
        if self.status != Status.RUNNING:
            self.retry_count = 0
            self.current_child = self.children[0]
            _reset_children(self)
            self.initialise()
        action, recovery = self.children
        while True:
            child = self.current_child
            assert child is not None
            yield from child.tick()
            if child.status == Status.RUNNING:
                self.status = Status.RUNNING
                yield self
                return
            if child is action:
                if child.status == Status.SUCCESS or self.retry_count >= self.number_of_retries:
                    if child.status == Status.SUCCESS:
                        self.retry_count = 0
                    self.feedback_message = f"{child.status.value} after {self.retry_count} retries"
                    self.stop(child.status)
                    yield self
                    return
                self.current_child = recovery
            elif child.status == Status.FAILURE:
                self.feedback_message = "recovery failed"
                self.stop(Status.FAILURE)
                yield self
                return
            else:
                self.retry_count += 1
                self.current_child = action


class RoundRobin(py_trees.composites.Composite):
    """Tick children in turn; SUCCESS as soon as one succeeds, FAILURE when all failed in one round.

    A failing child passes the turn to the next one within the same tick; a RUNNING child keeps the
    turn. The position is remembered across ticks and across runs: after a success the next run
    starts with the child after the successful one. As in Nav2, a round that fails entirely, or an
    interruption while RUNNING (``stop(INVALID)``, which halts the running child), starts the next
    run from the first child. A mere status reset by a parent (``stop(INVALID)`` while not RUNNING,
    which py_trees parents do routinely) keeps the position.
    """

    def __init__(self, name: str, children: typing.Sequence[Behaviour] | None = None) -> None:
        super().__init__(name, children)
        self.position = 0

    def tick(self) -> typing.Iterator[Behaviour]:
        """Tick from the remembered position; see the class docstring."""
        if self.status != Status.RUNNING:
            _reset_children(self)
            self.initialise()
        if not self.children:
            self.stop(Status.FAILURE)
            yield self
            return
        self.position %= len(self.children)
        for _ in range(len(self.children)):
            child = self.children[self.position]
            self.current_child = child
            yield from child.tick()
            if child.status == Status.RUNNING:
                self.status = Status.RUNNING
                yield self
                return
            self.position = (self.position + 1) % len(self.children)
            if child.status == Status.SUCCESS:
                self.stop(Status.SUCCESS)
                yield self
                return
        self.position = 0
        self.stop(Status.FAILURE)
        yield self

    def stop(self, new_status: Status = Status.INVALID) -> None:
        """Stop; an interruption while RUNNING also rewinds the position to the first child."""
        if new_status == Status.INVALID and self.status == Status.RUNNING:
            self.position = 0
        super().stop(new_status)


class Timeout(py_trees.decorators.Timeout):
    """``py_trees.decorators.Timeout`` on the driver clock.

    ``setup(drivers=...)`` with a drivers object that has a ``clock`` makes the budget run on
    ``drivers.clock.now()`` (sim seconds); otherwise it runs on ``time.monotonic``.
    """

    def __init__(self, name: str, child: Behaviour, duration: float) -> None:
        super().__init__(name=name, child=child, duration=duration)
        self.now: Callable[[], float] = time.monotonic

    def setup(self, **kwargs: typing.Any) -> None:
        """Pick the clock: ``drivers.clock.now`` if provided, else ``time.monotonic``."""
        clock = getattr(kwargs.get("drivers"), "clock", None)
        self.now = clock.now if clock is not None else time.monotonic

    def initialise(self) -> None:
        """Start the budget on entry."""
        self.finish_time = self.now() + self.duration
        self.feedback_message = ""

    def update(self) -> Status:
        """FAILURE (halting the child) once the budget is spent while the child runs; else the child's."""
        current_time = self.now()
        if self.decorated.status == Status.RUNNING and current_time > self.finish_time:
            self.feedback_message = "timed out"
            self.decorated.stop(Status.INVALID)
            return Status.FAILURE
        if self.decorated.status == Status.RUNNING:
            self.feedback_message = f"time still ticking ... [remaining: {self.finish_time - current_time}s]"
        else:
            self.feedback_message = "child finished before timeout triggered"
        return self.decorated.status
