"""Episode bookkeeping: the episode budget condition and the attempt recorder."""

from __future__ import annotations

from harvest_bt import blackboard as bbk
from harvest_bt.attempt_record import attempt_record
from harvest_bt.tree.registry import register_leaf
from harvest_bt.tree.spec import HarvestBehaviour, ParamInfo

from .common import Status


@register_leaf()
class EpisodeBudget(HarvestBehaviour):
    """SUCCESS while attempts and time remain (Algorithm 1 line 1); FAILURE ends the episode."""

    PARAMS = {
        "max_attempts": ParamInfo(int, required=False, default_value=30, minimum=1,
                                  description="attempts per episode"),
        "max_duration": ParamInfo(float, required=False, default_value=900.0, minimum=0.0,
                                  description="episode time budget on the run's clock (s)"),
    }
    READS = bbk.ports(bbk.ATTEMPT_INDEX)
    WRITES = bbk.ports(bbk.END_REASON)
    DRIVERS = ("clock",)

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.t0 = self.drivers.clock.now()

    def update(self) -> Status:
        if int(self.read(bbk.ATTEMPT_INDEX, 0)) >= self.params["max_attempts"]:
            self.write(bbk.END_REASON, f"attempt budget of {self.params['max_attempts']} spent")
            return Status.FAILURE
        if self.drivers.clock.now() - self.t0 >= self.params["max_duration"]:
            self.write(bbk.END_REASON, f"time budget of {self.params['max_duration']} s spent")
            return Status.FAILURE
        return Status.SUCCESS


@register_leaf()
class EndEpisode(HarvestBehaviour):
    """Close the episode: SUCCESS, keeping the end reason a leaf gave (no candidates, budget spent) or
    naming the failure that stopped the loop (e.g. a retract that could not be made)."""

    READS = bbk.ports(bbk.FAILURE_REASON)
    WRITES = bbk.ports(bbk.END_REASON)

    def update(self) -> Status:
        reason = self.read(bbk.END_REASON)
        if reason is None:
            failure = self.read(bbk.FAILURE_REASON)
            reason = f"stopped: {failure}" if failure else "stopped"
            self.write(bbk.END_REASON, reason)
        self.feedback_message = reason
        return Status.SUCCESS


@register_leaf()
class RecordAttempt(HarvestBehaviour):
    """Append the finished attempt to /episode/attempts: target, φ, selected point, tree outcome and reason,
    cycle time (from the start of detection to now: after the release for a success), its start and
    end on the run clock (``t_start``, ``t_end``: what splits a recording by attempt), and, where a
    referee (ground truth) is present, the paper's success and approach success."""

    PARAMS = {
        "outcome": ParamInfo(str, required=True, choices=("success", "failure"),
                             description="what the branch holding this leaf means"),
        "default_reason": ParamInfo(str, required=False, default_value="budget exceeded",
                                    description="failure reason when no leaf gave one (the attempt budget ran out)"),
    }
    READS = bbk.ports(bbk.SOURCE_ID, bbk.PHI, bbk.P_SELECTED, bbk.T_START, bbk.FAILURE_REASON,
                      bbk.ATTEMPT_INDEX, bbk.N_LOST)
    WRITES = bbk.ports(bbk.ATTEMPTS, bbk.FAILURE_REASON)
    DRIVERS = ("clock",)

    def update(self) -> Status:
        if self.read(bbk.T_START) is None:  # a tree that records before any leaf started an attempt
            self.feedback_message = "no attempt started: nothing to record (does the tree schedule a target first?)"
            return Status.FAILURE
        succeeded = self.params["outcome"] == "success"
        reason = None if succeeded else (self.read(bbk.FAILURE_REASON) or self.params["default_reason"])
        record = attempt_record(self.read, self.drivers.clock.now(), self.params["outcome"], reason,
                                self.drivers.referee)
        self.write(bbk.ATTEMPTS, list(self.read(bbk.ATTEMPTS, [])) + [record])
        self.write(bbk.FAILURE_REASON, None)
        self.feedback_message = f"attempt {record['attempt']}: {'success' if record['success'] else reason}"
        return Status.SUCCESS
