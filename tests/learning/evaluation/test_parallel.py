"""eval --workers: episodes on Ray workers, accepted in plan order (harvest_bt.learning.evaluation.parallel,
harvest_bt.learning.workers). The scheduling is tested on a pool that runs nothing; the Ray paths
(two local workers, a killed worker, a two-node cluster on this machine) against an in-process run
of the same cases, and are slow (Ray starts in ~5 s, each episode is a real sim episode)."""

from __future__ import annotations

import json
import socket
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from conftest import sim_profile
from harvest_bt.learning.evaluation import evaluate as ev
from harvest_bt.learning.evaluation.episodes import EpisodeJob, EpisodeResult, PolicyCache
from harvest_bt.learning.evaluation.parallel import run_on_workers


def _job(index: int, max_attempts: int, method: str = "m") -> EpisodeJob:
    ep = {"round": 0, "layout": f"L{index}", "variant": 0, "noise_seed": 0}
    return EpisodeJob(method=method, spec=None, index=index, ep=ep, max_attempts=max_attempts)


def _rows(job: EpisodeJob, n: int) -> list[dict]:
    return [dict(job.meta, attempt=i + 1, success=True, approach=True, outcome="success", failure_reason=None,
                 phi=0.1, cycle_time_s=10.0) for i in range(n)]


class BackwardsPool:
    """A pool that runs nothing: each task's result is made from ``sizes`` (attempts per plan index,
    capped by the job's budget), and the task submitted last always finishes first."""

    def __init__(self, slots: int, sizes: dict[int, int], lost: set[int] = frozenset()) -> None:
        self.slots, self.sizes, self.lost = slots, sizes, set(lost)
        self.submitted: list[EpisodeJob] = []
        self.cancelled: list[int] = []
        self.jobs: dict[int, EpisodeJob] = {}

    def share(self, session):
        return ("token", [session])

    def submit(self, shared, fn, task):
        job, _seed = task
        ref = len(self.submitted)
        self.submitted.append(job)
        self.jobs[ref] = job
        return ref

    def wait(self, refs):
        return [max(refs)]

    def result(self, ref):
        job = self.jobs[ref]
        if job.index in self.lost:
            raise RuntimeError("the worker died 4 times")
        return EpisodeResult(job, attempts=_rows(job, min(self.sizes[job.index], job.max_attempts)),
                             end_reason="no candidates")

    def cancel(self, refs, force=False):
        self.cancelled.extend(refs)


def _schedule(pool: BackwardsPool, cases: int, plan_length: int, methods=("m",)):
    """Run the scheduler with an ``accept`` that cuts as evaluate's does; what was accepted, and the
    wall times ``finish`` got."""
    accepted: dict[str, list[EpisodeResult]] = {m: [] for m in methods}
    finished: list[str] = []

    def accept(result: EpisodeResult) -> bool:
        rows = accepted[result.job.method]
        had = sum(len(r.attempts) for r in rows)
        ev._cut_to_cases(result, cases - had)
        rows.append(result)
        return result.error is None and had + len(result.attempts) < cases

    run_on_workers(pool, None, list(methods), plan_length, cases, 0, lambda m, i, n: _job(i, n, m), accept,
                   lambda name, wall: finished.append(name))
    return accepted, finished


def test_results_are_accepted_in_plan_order_and_cut_to_the_cases() -> None:
    pool = BackwardsPool(slots=3, sizes={0: 5, 1: 6, 2: 7, 3: 7, 4: 5, 5: 6, 6: 7, 7: 7})
    accepted, finished = _schedule(pool, cases=15, plan_length=8)
    rows = accepted["m"]
    assert [r.job.index for r in rows] == [0, 1, 2]            # in order, although they came back backwards
    assert [len(r.attempts) for r in rows] == [5, 6, 4]         # the third cut to what was still needed
    assert rows[2].end_reason == "cases reached" and rows[0].end_reason == "no candidates"
    assert [r["attempt"] for r in rows[2].attempts] == [1, 2, 3, 4]
    assert finished == ["m"]
    assert pool.submitted[0].max_attempts == 15                 # dispatched before anything came back
    assert all(job.index < 8 for job in pool.submitted)


def test_a_lost_episode_fails_its_method_and_the_rest_is_dropped() -> None:
    pool = BackwardsPool(slots=2, sizes=dict.fromkeys(range(8), 3), lost={1})
    accepted, finished = _schedule(pool, cases=20, plan_length=8)
    rows = accepted["m"]
    assert [r.job.index for r in rows] == [0, 1]
    assert rows[1].error.startswith("worker lost on L1 (round 0): the worker died")
    assert finished == ["m"]


def test_every_method_gets_its_cases_when_methods_share_the_workers() -> None:
    pool = BackwardsPool(slots=2, sizes=dict.fromkeys(range(6), 4))
    accepted, finished = _schedule(pool, cases=10, plan_length=6, methods=("a", "b", "c"))
    assert sorted(finished) == ["a", "b", "c"]
    for rows in accepted.values():
        assert [r.job.index for r in rows] == [0, 1, 2]
        assert sum(len(r.attempts) for r in rows) == 10


def test_a_short_plan_leaves_the_method_incomplete() -> None:
    accepted, finished = _schedule(BackwardsPool(slots=4, sizes={0: 2, 1: 1}), cases=9, plan_length=2)
    assert [len(r.attempts) for r in accepted["m"]] == [2, 1] and finished == ["m"]


def test_an_episode_cut_to_the_cases_drops_its_later_fault() -> None:
    job = _job(0, 9)
    result = EpisodeResult(job, attempts=_rows(job, 6), queries=[{"attempt": 2}, {"attempt": 5}],
                           end_reason=None, error="fault on L0 (round 0): boom", fault="fault on L0 (round 0): boom")
    ev._cut_to_cases(result, 4)
    assert len(result.attempts) == 4 and result.queries == [{"attempt": 2}]
    assert (result.end_reason, result.error, result.fault) == ("cases reached", None, None)
    cut_short = EpisodeResult(job, attempts=_rows(job, 4), end_reason="fault: boom", fault="fault on L0: boom")
    cut_short.attempts[-1]["failure_reason"] = "fault: tree 'harvest': node … raised"
    ev._cut_to_cases(cut_short, 4)   # the fault ended the 4th attempt: a run for 4 ends with it too
    assert (len(cut_short.attempts), cut_short.end_reason, cut_short.fault) == (4, "fault: boom", "fault on L0: boom")
    short = EpisodeResult(job, attempts=_rows(job, 2), end_reason="no candidates", error="crash")
    ev._cut_to_cases(short, 4)
    assert (len(short.attempts), short.end_reason, short.error) == (2, "no candidates", "crash")


def test_a_worker_keeps_at_most_its_share_of_checkpoints() -> None:
    class Session:
        loads: list[str] = []

        def make_policy(self, config, seed):
            self.loads.append(config["checkpoint"])
            return object()

    cache, session = PolicyCache(max_size=2), Session()
    first = cache.get(session, "a", 0)
    assert cache.get(session, "a", 0) is first
    cache.get(session, "b", 0)
    cache.get(session, "c", 0)            # drops a, the least recently used
    cache.get(session, "b", 0)
    cache.get(session, "a", 0)
    assert session.loads == ["a", "b", "c", "a"]
    assert cache.get(session, None, 0) is None    # the demonstrator: the episode's drivers bring it


@pytest.mark.parametrize("command", [["eval", "--methods", "demonstrator"], ["collect", "--episodes", "2"]])
def test_workers_without_ray_say_how_to_install_it(monkeypatch, capsys, tmp_path, command) -> None:
    from harvest_bt.cli import main

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    code = main([*command, "--workers", "2", "--out", str(tmp_path / "e")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err == ["harvest-bt: error: --workers 2 needs Ray, which is not installed: "
                                 "pip install 'harvest-bt[ray]' (scripts/setup.sh installs it)"]
    assert not (tmp_path / "e").exists()
    assert main([*command, "--workers", "0", "--out", str(tmp_path / "e")]) == 2
    assert "--workers must be ≥ 1, got 0" in capsys.readouterr().err


def test_a_cluster_that_cannot_be_reached_is_one_line(capsys, tmp_path) -> None:
    pytest.importorskip("ray")
    from harvest_bt.cli import main

    with socket.socket() as free:
        free.bind(("127.0.0.1", 0))
        port = free.getsockname()[1]
    code = main(["eval", "--methods", "demonstrator", "--address", f"127.0.0.1:{port}", "--out", str(tmp_path / "e")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err == [f"harvest-bt: error: cannot reach the Ray cluster at 127.0.0.1:{port}: "
                                 "Connection refused"]
    code = main(["eval", "--methods", "demonstrator", "--address", "nonsense", "--out", str(tmp_path / "e")])
    assert code == 2 and "give HOST:PORT" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------
# on Ray: the same records as in this process

CASES, LAYOUTS = 8, ("sparse", "moderate")   # sparse gives 5, moderate is cut at 3


def _evaluate(out: Path, profile=None, **kwargs):
    return ev.evaluate({"demonstrator": None}, out, cases=CASES, seed=0, progress=False,
                       profile=profile or sim_profile(), layouts=LAYOUTS, **kwargs)


def _records(out: Path) -> tuple[list[dict], list[dict], str]:
    def lines(name):
        return [json.loads(line) for line in (out / "demonstrator" / name).read_text().splitlines()]

    episodes = [{k: v for k, v in e.items() if k != "wall_s"} for e in lines("episodes.jsonl")]
    return lines("attempts.jsonl"), episodes, (out / "table1.csv").read_text()


@pytest.fixture(scope="module")
def in_process(tmp_path_factory) -> tuple[list[dict], list[dict], str]:
    out = tmp_path_factory.mktemp("eval-1")
    _evaluate(out)
    return _records(out)


@pytest.mark.slow
def test_two_workers_write_what_one_process_writes(in_process, tmp_path) -> None:
    pytest.importorskip("ray")
    report = _evaluate(tmp_path, workers=2)
    assert report.complete
    attempts, episodes, table = _records(tmp_path)
    assert (attempts, episodes, table) == in_process
    assert [e["end_reason"] for e in episodes] == ["no candidates", "cases reached"]


@pytest.mark.slow
def test_a_worker_killed_mid_episode_has_its_episode_run_again_once(in_process, tmp_path) -> None:
    pytest.importorskip("ray")
    from harvest_bt.drivers.profiles import load_profile

    marker = tmp_path / "exited"
    faults = replace(load_profile("sim"), name="sim+faults", backend="harvest_bt.drivers.faults:build")
    faults = faults.with_config({"detector": {"type": "ground_truth"},
                                 "faults": {"process_exits_at": 300, "exit_marker": str(marker)}})
    report = _evaluate(tmp_path / "eval", profile=faults, workers=2)
    assert marker.read_text().startswith("process ")         # a worker did die mid-episode
    assert report.complete
    assert _records(tmp_path / "eval") == in_process          # its episode counted once, nothing lost


@pytest.mark.slow
def test_an_evaluation_sent_to_a_two_node_cluster(in_process, tmp_path) -> None:
    pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        report = _evaluate(tmp_path, address=cluster.address, workers=None)
        assert report.complete
        assert _records(tmp_path) == in_process
    finally:
        cluster.shutdown()


class FakeWorkers(BackwardsPool):
    """A WorkerPool stand-in for evaluate(): 4 attempts an episode; Ctrl-C while waiting for the
    ``interrupt_at``-th result."""

    interrupt_at: int | None = None
    last: FakeWorkers | None = None

    def __init__(self, workers=None, address=None):
        super().__init__(slots=workers or 2, sizes={i: 4 for i in range(64)})
        self.address, self.waits, self.forced = address, 0, []
        FakeWorkers.last = self

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.closed = True

    def wait(self, refs):
        self.waits += 1
        if self.interrupt_at is not None and self.waits >= self.interrupt_at:
            raise KeyboardInterrupt
        return super().wait(refs)

    def cancel(self, refs, force=False):
        super().cancel(refs)
        if force:
            self.forced.extend(refs)


def test_evaluate_on_workers_writes_in_plan_order_and_ctrl_c_keeps_what_was_accepted(monkeypatch, tmp_path):
    from harvest_bt.learning import workers

    monkeypatch.setattr(workers, "WorkerPool", FakeWorkers)
    monkeypatch.setattr(workers, "import_ray", lambda n=None: None)
    report = ev.evaluate({"a": None, "b": None}, tmp_path / "all", cases=10, progress=False,
                         profile=sim_profile(), workers=2)
    assert report.complete and FakeWorkers.last.closed
    for name in ("a", "b"):
        rows = [json.loads(line) for line in (tmp_path / "all" / name / "attempts.jsonl").read_text().splitlines()]
        assert [r["episode"] for r in rows] == [0] * 4 + [1] * 4 + [2] * 2
        episodes = (tmp_path / "all" / name / "episodes.jsonl").read_text().splitlines()
        assert [json.loads(e)["end_reason"] for e in episodes] == ["no candidates", "no candidates", "cases reached"]

    monkeypatch.setattr(FakeWorkers, "interrupt_at", 3)
    report = ev.evaluate({"a": None}, tmp_path / "cut", cases=10, progress=False, profile=sim_profile(), workers=2)
    assert report.interrupted and not report.complete and FakeWorkers.last.closed
    assert FakeWorkers.last.forced                       # the tasks in flight were killed
    kept = (tmp_path / "cut" / "a" / "attempts.jsonl").read_text().splitlines()
    assert len(kept) == 8                                # the two episodes accepted before Ctrl-C
    assert json.loads((tmp_path / "cut" / "eval.json").read_text())["interrupted"] is True
