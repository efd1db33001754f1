"""One evaluation episode: a method's policy on one (layout, variant, noise seed), to the end.

The unit of work of :func:`~harvest_bt.learning.evaluation.evaluate.evaluate`, run in the evaluating
process (``--workers 1``) or on a Ray worker (:mod:`harvest_bt.learning.workers`) through the same
code: :func:`run_episode` takes a :class:`~harvest_bt.session.Session` and an :class:`EpisodeJob`
and returns an :class:`EpisodeResult` holding every attempt record, so a worker sends back what the
evaluating process would have written (docs/design.md §9). :class:`PolicyCache` loads each method's
checkpoint once per process and hands the same policy to every episode of that process.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .query_log import ComparedPolicy

log = logging.getLogger("harvest_bt.evaluate")

DEMONSTRATOR = "demonstrator"


def policy_config(spec: str | None) -> dict[str, Any]:
    """A method's policy spec as the sim profile's ``policy`` config."""
    if spec is None or str(spec) == DEMONSTRATOR:
        return {"type": DEMONSTRATOR}
    return {"type": "act", "checkpoint": str(spec)}


def one_line(exc: BaseException) -> str:
    """``Type: first line of the message``, at most 240 characters; a node fault names its leaf."""
    inner, path = getattr(exc, "error", None), getattr(exc, "path", None)
    if isinstance(inner, BaseException) and isinstance(path, str):  # NodeExecutionError: the leaf, then the cause
        return one_line_text(f"node {path.rsplit('/', 1)[-1]} ({getattr(exc, 'phase', '?')}): {one_line(inner)}")
    text = str(exc).strip().splitlines()
    msg = f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__
    return one_line_text(msg)


def one_line_text(msg: str, limit: int = 240) -> str:
    msg = " ".join(msg.split())
    return msg if len(msg) <= limit else msg[:limit - 3] + "..."


def jsonable(value: Any) -> Any:
    """``value`` as plain JSON types (arrays as lists, anything else as its string)."""
    return json.loads(json.dumps(value, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


@dataclass(frozen=True)
class EpisodeJob:
    """One episode of one method: where (``ep``: round, layout, variant, noise_seed; ``index`` in the
    plan), with which policy (``spec``), for at most ``max_attempts`` attempts."""

    method: str
    spec: str | None
    index: int
    ep: dict[str, Any]
    max_attempts: int
    run_dir: Path | None = None     # the run's dumps (eval's ``dumps``), or none
    max_ticks: int = 200_000
    keep_going: bool = False        # a fault in the run ends only the episode
    queries: bool = False           # log each query beside the demonstrator's chunk (checkpoints only)
    executed: int = 1               # actions executed per query (for the query log)

    @property
    def meta(self) -> dict[str, Any]:
        """The ids every attempt record of this episode carries."""
        ep = self.ep
        return {"method": self.method, "layout": ep["layout"], "variant": ep["variant"], "round": ep["round"],
                "episode": self.index, "noise_seed": ep["noise_seed"]}


@dataclass
class EpisodeResult:
    """What an episode produced: its attempt rows (records + ids), query rows, how it ended.

    ``error`` (one line) fails the method: the policy did not load, a driver or the policy raised
    outside the tree, or the run faulted without ``keep_going``; ``fault`` is a run fault that ended
    only this episode."""

    job: EpisodeJob
    attempts: list[dict[str, Any]] = field(default_factory=list)
    queries: list[dict[str, Any]] = field(default_factory=list)
    end_reason: str | None = None
    error: str | None = None
    fault: str | None = None
    policy_name: str | None = None
    wall_s: float = 0.0

    def record(self) -> dict[str, Any]:
        """The episode's line of ``episodes.jsonl``."""
        return dict(self.job.meta, attempts=len(self.attempts),
                    successes=sum(1 for a in self.attempts if a["success"]), end_reason=self.end_reason,
                    error=self.error, wall_s=round(self.wall_s, 2), **({"fault": self.fault} if self.fault else {}))


class PolicyCache:
    """Each method's policy, loaded once per process (a checkpoint takes seconds to load); the
    demonstrator is the profile's own and is built by each episode's drivers."""

    def __init__(self, max_size: int | None = None) -> None:
        self._policies: dict[tuple[str, bool], Any] = {}   # in order of last use
        self.max_size = max_size                            # None: keep all; else drop the least recently used

    def get(self, session, spec: str | None, seed: int, queries: bool = False, executed: int = 1):
        """The policy of ``spec`` (None for the demonstrator); raises what loading raises."""
        config = policy_config(spec)
        if config["type"] == DEMONSTRATOR:
            return None
        key = (str(spec), bool(queries))
        policy = self._policies.pop(key, None)
        if policy is None:
            if self.max_size is not None:
                while len(self._policies) >= max(1, self.max_size):
                    self._policies.pop(next(iter(self._policies)))
            policy = session.make_policy(config, seed)
            if queries:
                policy = ComparedPolicy(policy, session.make_policy({"type": DEMONSTRATOR}, seed), executed=executed)
        self._policies[key] = policy
        return policy


def run_episode(session, job: EpisodeJob, policies: PolicyCache, seed: int,
                on_attempt: Callable[[dict[str, Any]], None] | None = None) -> EpisodeResult:
    """Run ``job`` on ``session``'s profile (the episode's layout, the method's policy) to its end.

    ``seed`` is the evaluation's first seed (what a checkpoint's policy is made with);
    ``on_attempt`` sees each attempt row as it is recorded. Never raises for what the method did:
    a policy that does not load or a run that crashes becomes ``error``."""
    t_start = time.perf_counter()
    result = EpisodeResult(job)
    try:
        policy = policies.get(session, job.spec, seed, job.queries, job.executed)
    except Exception as exc:  # a checkpoint that does not load: the method fails
        result.error = f"policy does not load: {one_line(exc)}"
        return result
    result.policy_name = None if policy is None else getattr(policy, "name", type(policy).__name__)
    meta = job.meta

    def record(row_in: dict[str, Any]) -> None:
        row = jsonable(dict(row_in, **meta))
        result.attempts.append(row)
        if isinstance(policy, ComparedPolicy):
            ids = {**meta, "attempt": row.get("attempt"), "fruit_id": row.get("fruit_id"), "success": row.get("success")}
            result.queries.extend(jsonable(dict(ids, query=i, **q)) for i, q in enumerate(policy.take()))
        if on_attempt is not None:
            on_attempt(row)

    drivers = None
    where = f"{job.ep['layout']} (round {job.ep['round']})"
    try:
        episode_session = session.with_config({"layout": job.ep["layout"], "layout_variant": job.ep["variant"],
                                               "policy": {"type": DEMONSTRATOR}})
        if policy is not None:
            policy.reset()
            if isinstance(policy, ComparedPolicy):
                policy.take()  # nothing of an episode that crashed mid-attempt
        # a checkpoint's policy, loaded once, drives every episode; else the profile's demonstrator
        drivers = episode_session.open_drivers(seed=job.ep["noise_seed"], policy=policy)
        result.policy_name = result.policy_name or getattr(drivers.policy, "name", type(drivers.policy).__name__)
        run = episode_session.run(drivers, out_dir=job.run_dir, max_ticks=job.max_ticks, on_attempt=record,
                                  max_attempts=job.max_attempts)
        # attempts recorded at the last tick may not have reached on_attempt: take them from the report
        for row in run.attempts[len(result.attempts):]:
            record(row)
        result.end_reason = run.end_reason
        if run.error is not None:
            result.fault = f"fault on {where}: {one_line(run.error)}"
            if not job.keep_going:
                result.error = result.fault
    except Exception as exc:  # the policy (or a driver) raised: the method fails, the others run
        result.error = f"crash on {where}: {one_line(exc)}"
        log.debug("method %s crashed", job.method, exc_info=True)
    finally:
        if drivers is not None:
            drivers.close()
        result.wall_s = time.perf_counter() - t_start
    return result
