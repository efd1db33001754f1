"""An evaluation's episodes on Ray workers, taken back in plan order (``eval --workers N``).

Sequentially, a method runs the episodes of the plan one after another, each for the attempts it
still needs, until it has its cases. Here every free worker slot gets the next episode of the first
method that may still need one (its accepted attempts plus a guess for those in flight, below its
cases), run for at most the attempts not yet accepted. Results are accepted strictly in plan order
per method, through the same ``accept`` as the sequential path; an episode that ran for more than
the method needed by then is cut to its first attempts (:func:`.evaluate._cut_to_cases`: the same
records as a run for exactly that many), and episodes the method turned out not to need are dropped.
So the attempt records, their order and the tables are those of ``--workers 1``; only wall times
differ (docs/design.md §13).

A task whose worker died is run again by Ray (:data:`~harvest_bt.learning.workers.TASK_RETRIES`)
and arrives once; one that still cannot finish fails its method with a "failed: worker lost" row.
Ctrl-C cancels every task in flight and keeps what was accepted.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .episodes import EpisodeJob, EpisodeResult, PolicyCache, run_episode

#: attempts an episode in flight is guessed to give before any of the method's have returned (the
#: protocol's presets have 5-7 fruits); a guess too low only runs an episode that is then dropped
FIRST_GUESS = 6
#: checkpoints a worker process keeps loaded (a sweep runs many methods; each ACT is ~100 MB)
WORKER_POLICIES = 2


def _episode_on_worker(cache: dict[str, Any], task: tuple[EpisodeJob, int]) -> EpisodeResult:
    """On a worker: the episode, with the policies this process has loaded for the session."""
    job, seed = task
    policies = cache.setdefault("policies", PolicyCache(max_size=WORKER_POLICIES))
    return run_episode(cache["session"], job, policies, seed)


@dataclass
class _Method:
    """One method's episodes: the next to dispatch, those in flight, those back but not yet accepted."""

    name: str
    next_index: int = 0
    accept_index: int = 0
    accepted: int = 0
    in_flight: dict[int, Any] = field(default_factory=dict)        # plan index -> task reference
    returned: dict[int, EpisodeResult] = field(default_factory=dict)
    sizes: list[int] = field(default_factory=list)                  # attempts of accepted episodes
    started: float | None = None
    done: bool = False

    def projected(self) -> float:
        guess = sum(self.sizes) / len(self.sizes) if self.sizes else FIRST_GUESS
        return self.accepted + sum(len(r.attempts) for r in self.returned.values()) + guess * len(self.in_flight)


def run_on_workers(pool, session, methods: list[str], plan_length: int, cases: int, seed: int,
                   make_job: Callable[[str, int, int], EpisodeJob], accept: Callable[[EpisodeResult], bool],
                   finish: Callable[[str, float], None]) -> None:
    """Run the methods' episodes on ``pool``'s workers; ``accept`` (plan order, per method) returns
    False once the method is done, ``finish`` is called once per method with its wall time."""
    shared = pool.share(session)
    state = {name: _Method(name) for name in methods}
    owner: dict[Any, tuple[_Method, int, EpisodeJob]] = {}

    def dispatch() -> None:
        while len(owner) < pool.slots:
            method = next((m for m in state.values() if not m.done and m.next_index < plan_length
                           and m.projected() < cases), None)
            if method is None:
                return
            index = method.next_index
            method.next_index += 1
            method.started = method.started or time.perf_counter()
            job = make_job(method.name, index, cases - method.accepted)
            ref = pool.submit(shared, _episode_on_worker, (job, seed))
            method.in_flight[index] = ref
            owner[ref] = (method, index, job)

    def close(method: _Method) -> None:
        method.done = True
        pool.cancel(list(method.in_flight.values()))
        for ref in method.in_flight.values():
            owner.pop(ref, None)
        method.in_flight.clear()
        method.returned.clear()
        finish(method.name, time.perf_counter() - (method.started or time.perf_counter()))

    try:
        for method in state.values():
            if plan_length == 0:
                close(method)
        dispatch()
        while owner:
            for ref in pool.wait(list(owner)):
                method, index, job = owner.pop(ref)
                del method.in_flight[index]
                try:
                    method.returned[index] = pool.result(ref)
                except Exception as exc:  # noqa: BLE001 (a lost worker or an error outside run_episode)
                    method.returned[index] = EpisodeResult(job, error=f"worker lost on {job.ep['layout']} "
                                                                      f"(round {job.ep['round']}): {exc}")
                while not method.done and method.accept_index in method.returned:
                    result = method.returned.pop(method.accept_index)
                    method.accept_index += 1
                    more = accept(result)
                    method.accepted += len(result.attempts)
                    method.sizes.append(len(result.attempts))
                    if not more or method.accept_index >= plan_length:
                        close(method)
            dispatch()
    except KeyboardInterrupt:
        pool.cancel(list(owner), force=True)
        raise
