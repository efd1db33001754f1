"""Scheduling leaves: Schedule (eq. 8, replanning every attempt) and the fixed-order pair
PlanOrder/NextInOrder (the plan made once from the first scan: the paper's counter-example)."""

from __future__ import annotations

import numpy as np

from harvest_bt import blackboard as bbk
from harvest_bt.method.params import SCHEDULING
from harvest_bt.method.persistence import start_target
from harvest_bt.method.scheduling import rank_candidates, split_by_reach
from harvest_bt.tree.registry import register_leaf
from harvest_bt.tree.spec import HarvestBehaviour, ParamInfo
from harvest_bt.types import Candidate

from .common import Status
from .params import STANDOFF, WORKSPACE_DIAMETER

RANKING_PARAMS = {
    "w_o": ParamInfo(float, required=False, default_value=SCHEDULING.w_o, minimum=0.0, description="occlusion weight w_o of eq. (8)"),
    "w_d": ParamInfo(float, required=False, default_value=SCHEDULING.w_d, minimum=0.0, description="travel weight w_d of eq. (8)"),
    "standoff": STANDOFF,
    "workspace_diameter": WORKSPACE_DIAMETER,
}
REACH_CHECK = ParamInfo(bool, required=False, default_value=True,
                        description="drop candidates whose pre-grasp or grasp pose the arm cannot reach (IK)")
START_KEYS = bbk.TARGET_KEYS + (bbk.PHI, bbk.P_SELECTED, bbk.T_START, bbk.ATTEMPT_INDEX, bbk.FAILURE_REASON,
                            bbk.END_REASON)


class _StartsAttempts(HarvestBehaviour):
    """Shared by the leaves that select a target and so start an attempt."""

    def start_attempt(self, candidate: Candidate) -> None:
        """Algorithm 1 line 6: P̂ ← P_i*, M̂ ← M_i*, n_lost ← 0; stamp the attempt start."""
        bbk.write_target(self, start_target(candidate))
        self.write(bbk.PHI, float(candidate.phi))
        self.write(bbk.P_SELECTED, np.asarray(candidate.P_B, float).copy())
        frame = self.read(bbk.FRAME)
        self.write(bbk.T_START, float(frame.stamp) if frame is not None else float(self.drivers.clock.now()))
        self.write(bbk.ATTEMPT_INDEX, int(self.read(bbk.ATTEMPT_INDEX, 0)) + 1)
        self.write(bbk.FAILURE_REASON, None)
        referee = self.drivers.referee
        if referee is not None:
            referee.begin_attempt(candidate.source_id, np.asarray(candidate.P_B, float))
        self.feedback_message = (f"target {candidate.source_id if candidate.source_id is not None else '?'}"
                                 f" φ={candidate.phi:.2f} J={candidate.priority if candidate.priority is not None else float('nan'):.3f}")

    def end_episode(self, reason: str) -> Status:
        self.write(bbk.END_REASON, reason)
        self.feedback_message = reason
        return Status.FAILURE


def within_reach(leaf: HarvestBehaviour, candidates: list[Candidate]) -> tuple[list[Candidate], list[Candidate]]:
    """(reachable, out of reach) by the leaf's motion driver when its ``reach_check`` is on, else
    (all, none)."""
    if not leaf.params["reach_check"]:
        return list(candidates), []
    return split_by_reach(candidates, leaf.drivers.motion.reachable, leaf.params["standoff"])


@register_leaf()
class Schedule(_StartsAttempts):
    """Rank the candidates by J(i) = w_o(1−φ_i) − w_d d̂_i (eq. 8) and select the argmax.

    FAILURE when no candidate is left, which ends the episode (Algorithm 1 line 3). A fruit whose
    attempts already failed ``max_failures`` times (judged by position, within ``skip_radius``) is
    skipped, so a fruit the arm cannot get does not hold the episode forever. With ``reach_check``
    a candidate whose pre-grasp or grasp pose has no IK solution is not ranked either: a learned
    eye's false detection beyond the canopy is not an attempt (docs/design.md §5).
    """

    PARAMS = dict(RANKING_PARAMS,
                  max_failures=ParamInfo(int, required=False, default_value=2, minimum=1,
                                         description="failed attempts after which a fruit is no longer scheduled"),
                  skip_radius=ParamInfo(float, required=False, default_value=0.03, minimum=0.0,
                                        description="distance within which a candidate is the same fruit as a failed one (m)"),
                  reach_check=REACH_CHECK)
    READS = bbk.ports(bbk.CANDIDATES, bbk.FRAME, bbk.ATTEMPTS)
    WRITES = bbk.ports(*START_KEYS)
    DRIVERS = ("motion", "clock")

    def update(self) -> Status:
        candidates = [c for c in self.read(bbk.CANDIDATES, []) if not self._given_up(c)]
        candidates, out = within_reach(self, candidates)
        if not candidates:
            status = self.end_episode("no candidates")
            if out:
                self.feedback_message += f" ({len(out)} out of reach)"
            return status
        p_ee = self.drivers.motion.ee_pose()[:3, 3]
        ranking = {k: self.params[k] for k in RANKING_PARAMS}
        best = rank_candidates(candidates, p_ee, **ranking)[0]
        self.start_attempt(best)
        if out:
            self.feedback_message += f"; {len(out)} out of reach at " + ", ".join(
                str(np.round(c.P_B, 2).tolist()) for c in out)
        return Status.SUCCESS

    def _given_up(self, candidate: Candidate) -> bool:
        failures = [a for a in self.read(bbk.ATTEMPTS, []) if not a["success"]
                    and np.linalg.norm(np.asarray(a["P_selected"]) - candidate.P_B) <= self.params["skip_radius"]]
        return len(failures) >= self.params["max_failures"]


@register_leaf()
class PlanOrder(HarvestBehaviour):
    """Rank the first scan once and keep the whole order (no replanning after a pick); with
    ``reach_check``, as in Schedule, only the candidates the arm can reach."""

    PARAMS = dict(RANKING_PARAMS, reach_check=REACH_CHECK)
    READS = bbk.ports(bbk.CANDIDATES)
    WRITES = bbk.ports(bbk.ORDER, bbk.END_REASON)
    DRIVERS = ("motion",)

    def update(self) -> Status:
        candidates, out = within_reach(self, self.read(bbk.CANDIDATES, []))
        p_ee = self.drivers.motion.ee_pose()[:3, 3]
        order = rank_candidates(candidates, p_ee, **{k: self.params[k] for k in RANKING_PARAMS})
        self.write(bbk.ORDER, order)
        self.feedback_message = f"planned {len(order)} fruits" + (f", {len(out)} out of reach" if out else "")
        return Status.SUCCESS


@register_leaf()
class NextInOrder(_StartsAttempts):
    """Take the next fruit of the fixed plan, as it was seen in the first scan; FAILURE when the plan is done."""

    READS = bbk.ports(bbk.ORDER, bbk.FRAME)
    WRITES = bbk.ports(bbk.ORDER, *START_KEYS)
    DRIVERS = ("clock",)

    def update(self) -> Status:
        order = list(self.read(bbk.ORDER, []))
        if not order:
            return self.end_episode("plan exhausted")
        self.write(bbk.ORDER, order[1:])
        self.start_attempt(order[0])
        return Status.SUCCESS




@register_leaf()
class Rank(HarvestBehaviour):
    """Rank the candidates by J(i) (eq. 8) and show the best as the target, without starting an
    attempt: what Schedule would select, for trees that only look (the look-only profile).
    SUCCESS with an empty set too (the target is cleared)."""

    PARAMS = dict(RANKING_PARAMS)
    READS = bbk.ports(bbk.CANDIDATES)
    WRITES = bbk.ports(*bbk.TARGET_KEYS)
    DRIVERS = ("motion",)

    def update(self) -> Status:
        candidates = list(self.read(bbk.CANDIDATES, []))
        if not candidates:
            for key in bbk.TARGET_KEYS:
                self.write(key, None)
            self.feedback_message = "no candidates"
            return Status.SUCCESS
        ranked = rank_candidates(candidates, self.drivers.motion.ee_pose()[:3, 3], **self.params)
        bbk.write_target(self, start_target(ranked[0]))
        self.feedback_message = f"{len(ranked)} ranked; best φ={ranked[0].phi:.2f} J={ranked[0].priority:.3f}"
        return Status.SUCCESS
