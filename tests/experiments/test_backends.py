"""Backends: the process backend and Ray give records identical to run_one, report each job once,
propagate a job's exception and turn Ctrl-C / SIGTERM into RunsInterrupted.

The Ray tests start one local Ray instance for the whole module (about 5-20 s). CI installs the
``ray`` extra (.ci/run): there a missing Ray fails the tests instead of skipping them.
"""

from __future__ import annotations

import collections
import logging
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

import asf.experiments.parallel as par
from asf.experiments import RunsInterrupted, RunSpec, run_one
from asf.experiments.backends import (
    BACKENDS,
    RAY_HINT,
    Backend,
    Done,
    Job,
    ProcessBackend,
    RayBackend,
    _check_reachable,
    _import_ray,
    execute,
    get_backend,
)
from tests import extras

HERE = "tests.experiments.test_backends"

#: Several worlds and methods (a user's method named "module:attr", the example's method),
#: dense and lazy storage.
SPECS = {
    "a-single": RunSpec(world="a", method="single", n_runs=3, n_trials=8),
    "b-asf-lazy": RunSpec(world="b", method="asf", n_runs=3, n_trials=15, storage="lazy"),
    "b-mine": RunSpec(
        world="b", method="tests.experiments.test_parallel:mine", n_runs=2, n_trials=10
    ),
    "passage": RunSpec(
        world="b", method="examples.passage_focus:passage", n_runs=2, n_trials=10, seed=7
    ),
    "c-region": RunSpec(world="c", method="region", n_runs=2, n_trials=5, storage="lazy"),
}
JOBS = [Job(key, spec, r) for key, spec in SPECS.items() for r in range(spec.n_runs)]


def boom() -> Any:
    """An environment factory that fails: every run of its configuration raises."""
    raise RuntimeError("boom: this environment cannot be built")


FAILING = Job("boom", RunSpec(env_factory=f"{HERE}:boom", method="single", n_trials=2), 0)


@pytest.fixture(scope="module")
def expected() -> dict[tuple[str, int], Any]:
    return {(j.key, j.run): run_one(j.spec, j.run) for j in JOBS}


def collect(backend: Backend, jobs: list[Job]) -> list[Done]:
    got: list[Done] = []
    backend.run(jobs, got.append)
    return got


def check_records(got: list[Done], expected: dict[tuple[str, int], Any]) -> None:
    counts = collections.Counter((d.key, d.run) for d in got)
    assert counts == collections.Counter({k: 1 for k in expected})  # once per job
    for d in got:
        assert d.record == expected[d.key, d.run]
        assert d.record.to_dict() == expected[d.key, d.run].to_dict()
        assert d.started <= d.finished
        host, pid = d.worker.rsplit(":", 1)
        assert host and int(pid) > 0


# -- execute, get_backend --------------------------------------------------------------------


def test_execute_is_run_one_timed_and_stamped(expected: dict[tuple[str, int], Any]) -> None:
    before = time.time()
    done = execute(JOBS[1])
    assert (done.key, done.run) == (JOBS[1].key, JOBS[1].run)
    assert done.record == expected[JOBS[1].key, JOBS[1].run]
    assert before <= done.started <= done.finished <= time.time()
    assert done.worker.endswith(f":{os.getpid()}")


def test_get_backend() -> None:
    assert BACKENDS == ("process", "ray")
    proc = get_backend("process", workers=2)
    assert isinstance(proc, ProcessBackend) and proc.workers == 2 and proc.name == "process"
    default, every = get_backend("process"), get_backend("process", workers=None)
    assert isinstance(default, ProcessBackend) and default.workers == 1
    assert isinstance(every, ProcessBackend) and every.workers == par.available_cpus()
    ray = get_backend("ray", workers=3, address="auto")
    assert isinstance(ray, RayBackend) and (ray.workers, ray.address) == (3, "auto")
    assert ray.name == "ray"
    with pytest.raises(ValueError, match="unknown backend 'dask'; allowed: process, ray"):
        get_backend("dask")
    with pytest.raises(ValueError, match="address is for the ray backend"):
        get_backend("process", address="auto")
    with pytest.raises(ValueError, match="workers"):
        ProcessBackend(0)
    with pytest.raises(ValueError, match="workers"):
        RayBackend(workers=0)
    with pytest.raises(ValueError, match="address"):
        RayBackend(address="")


def test_a_missing_ray_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'asf-marl\[ray\]'"):
        _import_ray()
    with pytest.raises(ImportError, match="ray backend needs Ray"):
        RayBackend().run(JOBS[:1], lambda d: None)
    assert RAY_HINT == "pip install 'asf-marl[ray]'"


def test_an_address_nothing_answers_at_fails_at_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with socket.create_server(("127.0.0.1", 0)) as server:  # a head that answers
        host, port = server.getsockname()[:2]
        _check_reachable(f"{host}:{port}")
    with pytest.raises(ConnectionError, match=f"no Ray cluster answers at {host}:{port}"):
        _check_reachable(f"{host}:{port}", timeout=2)  # closed now
    # "auto": RAY_ADDRESS, else the cluster `ray start` left its address for
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setenv("RAY_TMPDIR", str(tmp_path))
    _check_reachable("auto")  # nothing found: left to Ray, which says so
    (tmp_path / "ray").mkdir()
    (tmp_path / "ray" / "ray_current_cluster").write_text(f"{host}:{port}\n")
    with pytest.raises(ConnectionError, match="what 'auto' found"):
        _check_reachable("auto", timeout=2)
    monkeypatch.setenv("RAY_ADDRESS", "ray://somewhere:10001")
    _check_reachable("auto")  # a Ray client address: left to Ray


# -- the process backend ---------------------------------------------------------------------


@pytest.mark.parametrize("workers", [1, 2])
def test_process_backend_records_are_run_one_s(
    workers: int, expected: dict[tuple[str, int], Any]
) -> None:
    got = collect(ProcessBackend(workers), JOBS)
    check_records(got, expected)
    pids = {d.worker.rsplit(":", 1)[1] for d in got}
    assert (pids == {str(os.getpid())}) == (workers == 1)
    assert collect(ProcessBackend(workers), []) == []


@pytest.mark.parametrize("workers", [1, 2])
def test_process_backend_a_failing_job_raises(workers: int) -> None:
    with pytest.raises(RuntimeError, match="boom: this environment cannot be built"):
        collect(ProcessBackend(workers), [*JOBS[:3], FAILING, *JOBS[3:]])


@pytest.mark.parametrize("workers", [1, 2])
def test_process_backend_an_on_done_exception_propagates(workers: int) -> None:
    def on_done(d: Done) -> None:
        raise LookupError("the store is full")

    with pytest.raises(LookupError, match="the store is full"):
        ProcessBackend(workers).run(JOBS, on_done)


def test_process_backend_uses_no_more_workers_than_cpus(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    used: list[int] = []
    real = par._run_pool

    def spy(n: int, *a: Any, **k: Any) -> Any:
        used.append(n)
        return real(n, *a, **k)

    import asf.experiments.backends as backends

    monkeypatch.setattr(backends, "_run_pool", spy)
    monkeypatch.setattr(par, "available_cpus", lambda: 2)
    with caplog.at_level(logging.WARNING, logger="asf"):
        got = collect(ProcessBackend(1000), JOBS[:4])
    assert used == [2] and len(got) == 4
    assert "1000 workers asked for, 2 CPUs available" in caplog.text


@pytest.fixture
def sigint_raises() -> Iterator[None]:
    """Python's usual SIGINT handler, even where the tests run with SIGINT ignored."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class _LostOnCollection:
    """An object whose ``__del__`` sends ``sig`` to this process and lets the handler run
    there: Python drops the exception the handler raises (it only reports it as unraisable),
    as it does for a handler that runs inside a garbage collector callback."""

    def __init__(self, sig: signal.Signals) -> None:
        self.sig = sig

    def __del__(self) -> None:
        os.kill(os.getpid(), self.sig)
        time.sleep(0.05)  # the handler runs in here


def interrupting(
    sig: signal.Signals, after: int, seen: list[Done], *, waiting: bool = False, lost: bool = False
) -> Callable[[Done], None]:
    """An on_done that sends ``sig`` to this process once ``after`` jobs are done: at once (the
    signal comes in on_done), or with ``waiting`` a little later from another thread (it comes
    while the backend waits for results), or with ``lost`` from inside a ``__del__``, where
    the exception its handler raises is dropped."""

    def on_done(d: Done) -> None:
        seen.append(d)
        if len(seen) != after:
            return
        if lost:
            _LostOnCollection(sig)  # collected at once
        elif waiting:
            threading.Timer(0.05, os.kill, (os.getpid(), sig)).start()
        else:
            os.kill(os.getpid(), sig)
            time.sleep(10)  # the handler interrupts this at once

    return on_done


@pytest.fixture
def dropped(monkeypatch: pytest.MonkeyPatch) -> list[BaseException]:
    """The exceptions Python drops as unraisable while the test runs (collected, not
    printed)."""
    got: list[BaseException] = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: got.append(u.exc_value))
    return got


SIGNALS = [signal.SIGINT, signal.SIGTERM]
SIGNAL_IDS = [s.name for s in SIGNALS]
LONG = [Job("long", RunSpec(world="b", method="asf", n_runs=40), r) for r in range(40)]


@pytest.mark.usefixtures("sigint_raises")
@pytest.mark.parametrize("sig", SIGNALS, ids=SIGNAL_IDS)
@pytest.mark.parametrize("workers", [1, 2])
def test_process_backend_interrupted_raises_runs_interrupted(
    sig: signal.Signals, workers: int
) -> None:
    def mine(signum: int, frame: Any) -> None:
        raise AssertionError("the backend's handler should be the one in place")

    previous = signal.signal(signal.SIGTERM, mine)
    seen: list[Done] = []
    try:
        start = time.monotonic()
        with pytest.raises(RunsInterrupted) as info:
            ProcessBackend(workers).run(LONG, interrupting(sig, 2, seen))
        assert time.monotonic() - start < 8
        assert signal.getsignal(signal.SIGTERM) is mine  # put back
    finally:
        signal.signal(signal.SIGTERM, previous)
    stop = info.value
    assert stop.signal == sig and isinstance(stop, KeyboardInterrupt)
    assert (stop.records, stop.complete) == ([], [])
    assert len(seen) == 2


@pytest.mark.usefixtures("sigint_raises")
@pytest.mark.parametrize("sig", SIGNALS, ids=SIGNAL_IDS)
def test_process_backend_acts_on_an_interruption_whose_exception_python_dropped(
    sig: signal.Signals, dropped: list[BaseException]
) -> None:
    seen: list[Done] = []
    with pytest.raises(RunsInterrupted) as info:
        ProcessBackend(2).run(LONG, interrupting(sig, 2, seen, lost=True))
    assert len(dropped) == 1 and isinstance(dropped[0], KeyboardInterrupt)  # it was lost
    assert info.value.signal == sig
    assert 2 <= len(seen) < len(LONG)


# -- Ray -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ray_backend() -> Iterator[RayBackend]:
    """One local Ray instance (2 CPUs) for every Ray test of the module."""
    extras.need("ray")
    backend = RayBackend(workers=2)
    backend.connect()
    try:
        yield backend
    finally:
        backend.close()


def test_ray_backend_records_are_the_process_backend_s(
    ray_backend: RayBackend, expected: dict[tuple[str, int], Any]
) -> None:
    started = time.perf_counter()
    got = collect(ray_backend, JOBS)
    check_records(got, expected)
    assert {d.worker.rsplit(":", 1)[1] for d in got} != {str(os.getpid())}  # ran elsewhere
    # in this process: forking a pool from a process connected to Ray is unsafe (its children
    # copy Ray's core worker), and the records do not depend on the number of workers
    by_process = {(d.key, d.run): d.record for d in collect(ProcessBackend(1), JOBS)}
    assert {(d.key, d.run): d.record for d in got} == by_process
    print(f"ray: {len(JOBS)} runs in {time.perf_counter() - started:.2f} s")


def test_a_sweep_on_ray_stores_what_a_sweep_on_processes_stores(
    ray_backend: RayBackend, tmp_path: Path
) -> None:
    from asf.experiments import Store, Sweep, run_sweep

    sweep = Sweep.from_dict(
        {
            "runs": 3,
            "trials": 12,
            "storage": ["dense", "lazy"],
            "env": {"world": ["a", "b"]},
            "methods": {"asf": {"w": [32, 64]}, "region": {"region_w": 32}, "single": {}},
        }
    )
    dumps = []
    # ProcessBackend(1): no pool forked from a process connected to Ray (see above)
    for name, backend in (("process", ProcessBackend(1)), ("ray", ray_backend)):
        out = run_sweep(sweep, tmp_path / name, backend=backend, calibrate=False)
        assert out.ran == sweep.n_runs == 48
        with Store.read(tmp_path / name) as store:
            dumps.append(store.dump())
            workers = {w for (w,) in store._conn.execute("SELECT DISTINCT worker FROM runs")}
        if name == "ray":  # the runs ran in Ray's workers, not here
            assert all(not w.endswith(f":{os.getpid()}") for w in workers)
    assert dumps[0] == dumps[1]
    assert len(dumps[0]["trials"]) == 48 * 12


def test_ray_backend_batches_and_fixed_batches_give_the_same_records(
    ray_backend: RayBackend, expected: dict[tuple[str, int], Any]
) -> None:
    fixed = RayBackend(batch=3, in_flight=1)  # uses the instance already there
    check_records(collect(fixed, JOBS), expected)
    fixed.close()  # not its instance: nothing is shut down
    check_records(collect(ray_backend, JOBS), expected)


def test_ray_backend_a_failing_job_raises_its_exception(ray_backend: RayBackend) -> None:
    with pytest.raises(RuntimeError, match="boom: this environment cannot be built") as info:
        collect(ray_backend, [*JOBS[:3], FAILING, *JOBS[3:]])
    assert type(info.value) is RuntimeError
    assert str(info.value) == "boom: this environment cannot be built"
    assert collect(ray_backend, JOBS[:2])  # the instance is still there


def test_ray_backend_an_on_done_exception_propagates(ray_backend: RayBackend) -> None:
    def on_done(d: Done) -> None:
        raise LookupError("the store is full")

    with pytest.raises(LookupError, match="the store is full"):
        ray_backend.run(LONG, on_done)
    assert collect(ray_backend, JOBS[:2])


@pytest.mark.usefixtures("sigint_raises")
@pytest.mark.parametrize("waiting", [False, True], ids=["in-on-done", "while-waiting"])
@pytest.mark.parametrize("sig", SIGNALS, ids=SIGNAL_IDS)
def test_ray_backend_interrupted_cancels_and_shuts_down_its_instance(
    ray_backend: RayBackend, monkeypatch: pytest.MonkeyPatch, sig: signal.Signals, waiting: bool
) -> None:
    closed: list[bool] = []
    # what the instance's shutdown would be; kept here so that the module starts Ray once
    monkeypatch.setattr(ray_backend, "close", lambda: closed.append(True))
    previous = signal.getsignal(signal.SIGTERM)
    seen: list[Done] = []
    start = time.monotonic()
    with pytest.raises(RunsInterrupted) as info:
        ray_backend.run(LONG, interrupting(sig, 1, seen, waiting=waiting))
    assert time.monotonic() - start < 15
    assert signal.getsignal(signal.SIGTERM) is previous
    stop = info.value
    assert stop.signal == sig and (stop.records, stop.complete) == ([], [])
    assert closed == [True] and 1 <= len(seen) < len(LONG)
    monkeypatch.undo()
    assert collect(ray_backend, JOBS[:2])  # the cancelled tasks are gone, the instance is there


@pytest.mark.usefixtures("sigint_raises")
@pytest.mark.parametrize("sig", SIGNALS, ids=SIGNAL_IDS)
def test_ray_backend_acts_on_an_interruption_whose_exception_python_dropped(
    ray_backend: RayBackend,
    monkeypatch: pytest.MonkeyPatch,
    sig: signal.Signals,
    dropped: list[BaseException],
) -> None:
    closed: list[bool] = []
    monkeypatch.setattr(ray_backend, "close", lambda: closed.append(True))
    seen: list[Done] = []
    with pytest.raises(RunsInterrupted) as info:
        ray_backend.run(LONG, interrupting(sig, 1, seen, lost=True))
    assert len(dropped) == 1 and isinstance(dropped[0], KeyboardInterrupt)  # it was lost
    assert info.value.signal == sig and closed == [True]
    assert 1 <= len(seen) < len(LONG)
    monkeypatch.undo()
    assert collect(ray_backend, JOBS[:2])
