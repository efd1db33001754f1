"""A collection's tries on Ray workers, written by one process in try order (``collect --workers N``).

Each try (a canopy seeded by ``(seed, try)``, the tree run for its attempts) is one Ray task running
:func:`~.collect._run_try` on the collection's session, exactly as the sequential loop does; it
returns the try's outcomes, frames included. The collecting process takes them back strictly in try
order through the same ``take`` as the sequential loop, so the dataset, its episode indices, the log,
the checkpoints and a later resume are those of a sequential collection with the same seed. Tries
are dispatched while the episodes kept plus a guess for those in flight stay below the goal; a try
the goal turned out not to need is dropped unwritten, so it is not logged and a resume makes it
again, as a sequential collection would (docs/design.md §13). A try whose worker died is run again
by Ray; one that still fails ends the collection with its error, the tries before it written.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

#: episodes a try in flight is guessed to keep before any has returned (one attempt per try: a
#: demonstration kept or dropped)
FIRST_GUESS = 1.0


def _try_on_worker(cache: dict[str, Any], task: tuple[int, int, dict[str, Any], dict[str, Any]]) -> list:
    """On a worker: try ``index`` on the session, the learner loaded once per worker process."""
    from .collect import _run_try

    index, seed, settings, overrides = task
    learner = None
    if settings["learner"] is not None:
        if "learner" not in cache:
            from harvest_bt.policy.lerobot import LeRobotPolicy

            cache["learner"] = LeRobotPolicy.from_checkpoint(settings["learner"])
        learner = cache["learner"]
    return _run_try(index, seed, cache["session"], settings, overrides, learner=learner)


def run_tries_on_workers(pool, session, settings: dict[str, Any], overrides: dict[str, Any], first_try: int,
                         max_tries: int, wanted_episodes: int, take: Callable[[int, list], bool]) -> None:
    """Tries ``first_try``, … on ``pool``'s workers until ``take`` (called in try order with each
    try's outcomes) returns False or ``max_tries`` tries were taken; ``wanted_episodes`` is how many
    the collection still needs (for the dispatch guess only)."""
    from .collect import episode_seed, try_overrides

    shared = pool.share(session)
    in_flight: dict[Any, int] = {}          # task reference -> try index
    returned: dict[int, list] = {}
    next_try, next_take, last_try = first_try, first_try, first_try + max_tries
    kept = taken = 0

    def guess() -> float:
        return kept / taken if taken else FIRST_GUESS

    def dispatch() -> None:
        nonlocal next_try
        while len(in_flight) < pool.slots and next_try < last_try:
            coming = sum(sum(o.success for o in r) for r in returned.values()) + guess() * len(in_flight)
            if kept + coming >= wanted_episodes:
                return
            index = next_try
            next_try += 1
            task = (index, episode_seed(settings["seed"], index), settings, try_overrides(index, settings, overrides))
            in_flight[pool.submit(shared, _try_on_worker, task)] = index

    try:
        dispatch()
        while in_flight:
            for ref in pool.wait(list(in_flight)):
                returned[in_flight.pop(ref)] = pool.result(ref)  # a try that cannot finish ends the collection
            while next_take in returned:
                outcomes = returned.pop(next_take)
                more = take(next_take, outcomes)
                next_take += 1
                taken += 1
                kept += sum(o.success for o in outcomes)
                if not more:
                    pool.cancel(list(in_flight))
                    return
            dispatch()
    except BaseException:
        pool.cancel(list(in_flight), force=True)
        raise
