"""Where runs run: local processes or a Ray cluster, with the same records bit for bit.

A :class:`Job` is one run of one configuration; :func:`execute` is what a worker does with it
(:func:`~asf.experiments.parallel.run_one`, timed and stamped with the worker). A
:class:`Backend` runs a sequence of jobs and hands each :class:`Done` to a callback in the calling
process as it finishes. Run ``r`` of a configuration draws all its randomness from its seed
(:func:`~asf.experiments.parallel.run_seed`), so the records do not depend on the backend, the
number of workers or the order the runs finish in.

* :class:`ProcessBackend` — worker processes on this machine (``workers=1``: in this process),
  with :func:`~asf.experiments.parallel.run_many`'s guarantees: Ctrl-C and SIGTERM stop the
  workers at once, and workers die with the calling process even when it is SIGKILLed.
* :class:`RayBackend` — a local Ray instance, or an existing cluster (``address``); needs the
  ``ray`` extra (``pip install 'asf-marl[ray]'``).

Examples
--------
>>> from asf.experiments import RunSpec, run_one
>>> spec = RunSpec(world="a", method="single", n_runs=2, n_trials=3)
>>> done = []
>>> get_backend("process").run([Job("a-single", spec, r) for r in range(2)], done.append)
>>> [d.run for d in done], done[1].record == run_one(spec, 1)
([0, 1], True)
"""

from __future__ import annotations

import abc
import contextlib
import importlib
import logging
import math
import os
import signal
import socket
import sys
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import attrs

from asf._validate import positive_int
from asf.experiments.parallel import (
    _POLL,
    RunsInterrupted,
    RunSpec,
    _cap_workers,
    _interrupt_signal,
    _Pending,
    _run_pool,
    _Seen,
    _signals_deferred,
    _signals_seen,
    _sigterm_interrupts,
    available_cpus,
    run_one,
)
from asf.experiments.results import RunRecord

__all__ = [
    "BACKENDS",
    "Backend",
    "Done",
    "Job",
    "ProcessBackend",
    "RayBackend",
    "execute",
    "get_backend",
]

log = logging.getLogger("asf")

#: The names :func:`get_backend` knows.
BACKENDS: tuple[str, ...] = ("process", "ray")

#: What to install when Ray is missing.
RAY_HINT = "pip install 'asf-marl[ray]'"


@attrs.frozen
class Job:
    """One run of one configuration.

    Attributes
    ----------
    key : str
        What identifies the configuration (a sweep's configuration hash); handed back in
        :class:`Done`.
    spec : RunSpec
        The configuration.
    run : int
        The run's index (from 0): its seed is ``run_seed(spec.seed, run)``.
    """

    key: str
    spec: RunSpec
    run: int


@attrs.frozen
class Done:
    """A finished :class:`Job`.

    Attributes
    ----------
    key : str
        The job's key.
    run : int
        The job's run index.
    record : RunRecord
        What :func:`~asf.experiments.parallel.run_one` returned.
    started : float
        ``time.time()`` in the worker when the run started.
    finished : float
        ``time.time()`` in the worker when the run ended.
    worker : str
        Where it ran, ``"host:pid"``.
    """

    key: str
    run: int
    record: RunRecord
    started: float
    finished: float
    worker: str


def execute(job: Job) -> Done:
    """Run ``job`` here (what a worker of every backend does)."""
    started = time.time()
    record = run_one(job.spec, job.run)
    finished = time.time()
    return Done(
        job.key, job.run, record, started, finished, f"{socket.gethostname()}:{os.getpid()}"
    )


class Backend(abc.ABC):
    """Runs jobs somewhere and reports each one, as it finishes, in the calling process.

    A backend may hold resources between calls of :meth:`run` (a Ray instance): :meth:`close`
    (or a ``with`` block) releases them.
    """

    #: The backend's name, as :func:`get_backend` takes it.
    name: str

    @abc.abstractmethod
    def run(self, jobs: Sequence[Job], on_done: Callable[[Done], None]) -> None:
        """Run every job; ``on_done(done)`` for each, in this process, as it finishes.

        Parameters
        ----------
        jobs : sequence of Job
        on_done : callable
            Called one at a time, in any order of the jobs, from the calling thread.

        Raises
        ------
        RunsInterrupted
            On Ctrl-C (``KeyboardInterrupt``, also one raised by ``on_done``) or SIGTERM: the
            workers are stopped at once; ``records`` and ``complete`` are empty (what finished
            was handed to ``on_done`` already) and ``signal`` says which signal it was.
        Exception
            What a job or ``on_done`` raised, after the workers are stopped.
        """

    def close(self) -> None:  # noqa: B027 - a no-op unless the backend holds something
        """Release what the backend holds between runs (nothing, unless it says otherwise)."""

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ProcessBackend(Backend):
    """Worker processes on this machine (:mod:`multiprocessing`).

    Parameters
    ----------
    workers : int, default 1
        Worker processes; 1 runs the jobs in this process. At most the CPUs available to this
        process (more are cut, with a warning). Processes start with the platform's default
        method; where that is "spawn" or "forkserver" (macOS, Windows, Python >= 3.14), run from
        under ``if __name__ == "__main__":``.

    Notes
    -----
    The guarantees of :func:`~asf.experiments.parallel.run_many`: run from the main thread, SIGTERM
    is handled while :meth:`run` runs (the previous handler is back when it returns); workers
    ignore SIGINT (the calling process stops them) and never outlive the calling process, even
    when it is SIGKILLed.
    """

    name = "process"

    def __init__(self, workers: int = 1) -> None:
        positive_int("workers")(None, None, workers)
        self.workers = workers

    def __repr__(self) -> str:
        return f"ProcessBackend(workers={self.workers})"

    def run(self, jobs: Sequence[Job], on_done: Callable[[Done], None]) -> None:
        """See :meth:`Backend.run`."""
        jobs = list(jobs)
        workers = _cap_workers(self.workers)
        try:
            with _sigterm_interrupts():
                if workers == 1 or len(jobs) <= 1:
                    for job in jobs:
                        on_done(execute(job))
                else:
                    _run_pool(min(workers, len(jobs)), jobs, on_done, execute)
        except KeyboardInterrupt as exc:
            sig = _interrupt_signal(exc)
            log.info("interrupted (%s)", sig.name)
            raise RunsInterrupted([], [], signal=sig) from None


# -- Ray -----------------------------------------------------------------------------------------

#: Environment variables set (unless already set) before Ray is imported: no usage statistics
#: (and no prompt about them), no import-order warning, no future-behaviour warning about
#: accelerators.
RAY_ENV_DEFAULTS: dict[str, str] = {
    "RAY_USAGE_STATS_ENABLED": "0",
    "RAY_DISABLE_IMPORT_WARNING": "1",
    "RAY_ACCEL_ENV_VAR_OVERRIDE_ON_ZERO": "0",
}


def _import_ray() -> Any:
    """The ``ray`` module, imported on first use."""
    for name, value in RAY_ENV_DEFAULTS.items():
        os.environ.setdefault(name, value)
    try:
        return importlib.import_module("ray")
    except ImportError as exc:
        raise ImportError(f"the ray backend needs Ray: {RAY_HINT}") from exc


def _ray_batch(spec: RunSpec, key: str, runs: list[int], paths: list[str]) -> list[Done]:
    """A Ray task: runs ``runs`` of ``spec`` (``paths``: the driver's ``sys.path``)."""
    for path in paths:  # modules the driver found (a user's method) are found here too
        if path not in sys.path and os.path.isdir(path):
            sys.path.append(path)
    return [execute(Job(key, spec, r)) for r in runs]


class RayBackend(Backend):
    """Runs on Ray: a local instance, or an existing cluster.

    Parameters
    ----------
    workers : int, optional
        Runs at a time. Without ``address``, the CPUs of the local instance started (default:
        the CPUs available, at most those); with ``address``, at most that many runs at a time
        on the cluster (default: all its CPUs).
    address : str, optional
        An existing cluster: ``"auto"`` (the one ``ray start`` started on this machine, or
        ``RAY_ADDRESS``) or ``"host:port"`` of its head node. Without it, a new local instance is
        started on the first :meth:`run` and kept until :meth:`close` (or the end of the process).
    runtime_env : mapping, optional
        Ray's ``runtime_env`` for the workers (e.g. ``{"py_modules": [...]}`` or
        ``{"pip": [...]}``, to bring asf or a user's module to the nodes of a cluster).
    batch : int, optional
        Runs per Ray task. By default tasks are sized to last about :attr:`TASK_SECONDS` each,
        from the run times seen so far (one run per task to start with), and shrink towards the
        end so that the last runs spread over the workers.
    in_flight : int, optional
        Tasks submitted and not yet collected, at most. By default twice the CPUs of the
        instance (so that a next task is always waiting for a worker), or ``workers`` when given
        with ``address`` (so that no more than ``workers`` runs run at a time).

    Notes
    -----
    The records are those of :class:`ProcessBackend`, bit for bit: every worker calls the same
    :func:`execute`. Each configuration is sent to the object store once (``ray.put``), and the
    workers get the driver's ``sys.path`` (entries that exist on their node are appended), so a
    user's method importable here is importable in a local instance's workers. On a cluster,
    asf and any module a configuration names must be installed on every node (or be brought by
    ``runtime_env``). Ray retries a task whose worker or node died (its runs are done again
    elsewhere, with the same records); a job that raises is not retried: its exception (the
    original type and message) propagates. Ctrl-C and SIGTERM cancel every outstanding task,
    shut down the local instance (or disconnect from the cluster) this backend started (connected
    to) and raise :class:`~asf.experiments.parallel.RunsInterrupted`.
    """

    name = "ray"
    #: Target duration (seconds) of one Ray task when ``batch`` is not given.
    TASK_SECONDS = 0.25
    #: Most runs in one Ray task when ``batch`` is not given.
    MAX_BATCH = 256

    def __init__(
        self,
        workers: int | None = None,
        address: str | None = None,
        *,
        runtime_env: Mapping[str, Any] | None = None,
        batch: int | None = None,
        in_flight: int | None = None,
    ) -> None:
        if workers is not None:
            positive_int("workers")(None, None, workers)
        if batch is not None:
            positive_int("batch")(None, None, batch)
        if in_flight is not None:
            positive_int("in_flight")(None, None, in_flight)
        if address is not None and (not isinstance(address, str) or not address.strip()):
            raise ValueError(f"address must be 'auto' or 'host:port', got {address!r}")
        self.workers = workers
        self.address = address
        self.runtime_env = dict(runtime_env) if runtime_env is not None else None
        self.batch = batch
        self.in_flight = in_flight
        self._ray: Any = None
        self._connected = False  # this backend called ray.init (and not yet ray.shutdown)
        self._local = False  # ... and that started a local instance
        self._remote: Any = None
        self._per_run: float | None = None  # seconds one run takes, as seen so far
        self.startup_seconds: float | None = None
        """How long connecting to Ray (or starting the local instance) took, once it was done."""

    def __repr__(self) -> str:
        return f"RayBackend(workers={self.workers}, address={self.address!r})"

    # -- connection --------------------------------------------------------------------------

    def connect(self) -> None:
        """Start the local instance or connect to the cluster, unless already done.

        :meth:`run` does this itself; call it to pay the start-up before the runs. A Ray
        connection this process made already (``ray.init`` called by the user) is used as it is.
        """
        ray = _import_ray()
        self._ray = ray
        if ray.is_initialized():
            if self._remote is None:
                self._remote = ray.remote(num_cpus=1)(_ray_batch)
            return
        self._connected = self._local = False
        start = time.perf_counter()
        kwargs: dict[str, Any] = {
            "logging_level": logging.WARNING,
            "include_dashboard": False,
        }
        if self.runtime_env is not None:
            kwargs["runtime_env"] = self.runtime_env
        if self.address is None:
            cpus = _cap_workers(self.workers) if self.workers is not None else available_cpus()
            # "local": a new instance even if RAY_ADDRESS or a `ray start` cluster exists
            kwargs.update(address="local", num_cpus=cpus)
        else:
            _check_reachable(self.address)
            kwargs["address"] = self.address
            del kwargs["include_dashboard"]  # the cluster's head decides
        # Starting a local instance must not be cut in the middle (its processes would be left
        # without a driver to stop them): signals wait the few seconds it takes. Connecting to a
        # cluster can take long (an address that does not answer): Ctrl-C acts at once.
        with (
            _signals_deferred()
            if self.address is None
            else contextlib.nullcontext(_Pending()) as pending,
            _handlers_kept(),
        ):
            ray.init(**kwargs)
            self._connected, self._local = True, self.address is None
        self.startup_seconds = time.perf_counter() - start
        self._remote = ray.remote(num_cpus=1)(_ray_batch)
        log.info(
            "ray: %s in %.1f s (%s CPUs)",
            "local instance started" if self._local else f"connected to {self.address}",
            self.startup_seconds,
            self._cluster_cpus(),
        )
        pending.deliver()

    def close(self) -> None:
        """Shut down the local instance this backend started, or disconnect from the cluster it
        connected to (a no-op for a connection it did not make)."""
        if self._connected and self._ray is not None:
            with _signals_deferred():
                self._ray.shutdown()
        self._connected = self._local = False
        self._remote = None

    def _cluster_cpus(self) -> int:
        cpus = self._ray.cluster_resources().get("CPU", 1)
        return max(1, int(cpus))

    def _in_flight(self) -> int:
        """How many tasks to keep submitted: twice the CPUs (a next task waits for every worker),
        or ``workers`` on an instance this backend did not start (at most that many at a time)."""
        if self.in_flight is not None:
            return self.in_flight
        if self.workers is not None and not self._local:
            return self.workers
        return 2 * self._cluster_cpus()

    # -- runs --------------------------------------------------------------------------------

    def run(self, jobs: Sequence[Job], on_done: Callable[[Done], None]) -> None:
        """See :meth:`Backend.run`."""
        jobs = list(jobs)
        if not jobs:
            return
        pending: dict[Any, int] = {}  # task -> runs in it
        seen = _Seen()
        try:
            with _sigterm_interrupts(), _signals_seen(seen):
                self.connect()
                self._run(jobs, on_done, pending, seen)
        except KeyboardInterrupt as exc:
            # Ray turns an exception raised by a signal handler while it waits into a plain
            # KeyboardInterrupt: which signal it was is known from the handler
            sig = _interrupt_signal(exc) if seen.signum is None else signal.Signals(seen.signum)
            with _signals_deferred():
                self._cancel(pending)
                self.close()
            log.info("interrupted (%s)", sig.name)
            raise RunsInterrupted([], [], signal=sig) from None
        except BaseException:
            with _signals_deferred():
                self._cancel(pending)
            raise

    def _cancel(self, pending: Mapping[Any, int]) -> None:
        """Cancel the tasks still running; those already finished are left alone (cancelling a
        finished task can make Ray abort the process: "Tried to complete task that was not
        pending")."""
        if self._ray is None or not self._ray.is_initialized() or not pending:
            return
        refs = list(pending)
        with contextlib.suppress(Exception):
            finished, _ = self._ray.wait(refs, num_returns=len(refs), timeout=0)
            done = set(finished)
            refs = [r for r in refs if r not in done]
        for ref in refs:
            with contextlib.suppress(Exception):
                self._ray.cancel(ref, force=True)

    def _run(
        self,
        jobs: list[Job],
        on_done: Callable[[Done], None],
        pending: dict[Any, int],
        seen: _Seen,
    ) -> None:
        ray = self._ray
        max_pending = self._in_flight()
        parallelism = min(max_pending, self._cluster_cpus())  # runs at a time
        paths = ray.put([p for p in sys.path if p])
        queue = deque(jobs)
        refs: dict[str, list[tuple[RunSpec, Any]]] = {}

        def spec_ref(job: Job) -> Any:
            seen = refs.setdefault(job.key, [])
            for spec, ref in seen:
                if spec is job.spec or spec == job.spec:
                    return ref
            ref = ray.put(job.spec)
            seen.append((job.spec, ref))
            return ref

        def size() -> int:
            if self.batch is not None:
                return self.batch
            if self._per_run is None:
                return 1
            target = max(1, round(self.TASK_SECONDS / max(self._per_run, 1e-6)))
            spread = math.ceil(len(queue) / (2 * parallelism))  # the tail over every worker
            return max(1, min(target, spread, self.MAX_BATCH))

        def submit() -> None:
            first = queue.popleft()
            ref = spec_ref(first)
            runs = [first.run]
            limit = size()
            while queue and len(runs) < limit:
                nxt = queue[0]
                if nxt.key != first.key or spec_ref(nxt) is not ref:
                    break
                runs.append(queue.popleft().run)
            pending[self._remote.remote(ref, first.key, runs, paths)] = len(runs)

        while queue or pending:
            while queue and len(pending) < max_pending:
                submit()
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=_POLL)
            for ref in ready:
                # out of pending first: a finished task must never be cancelled (Ray aborts
                # the process: "Tried to complete task that was not pending")
                del pending[ref]
                done = _get(ray, ref)
                took = sum(d.finished - d.started for d in done) / len(done)
                prev = self._per_run
                self._per_run = took if prev is None else 0.7 * prev + 0.3 * took
                for d in done:
                    on_done(d)
                    seen.check()
            seen.check()  # an interruption whose exception Python dropped while waiting


#: Seconds to wait for a cluster's head to accept a connection before Ray is asked to connect.
CONNECT_TIMEOUT = 10.0


def _auto_address() -> str | None:
    """What Ray's ``address="auto"`` stands for: ``RAY_ADDRESS``, or the cluster ``ray start``
    last started on this machine (``None``: neither, Ray says so itself)."""
    env = os.environ.get("RAY_ADDRESS")
    if env:
        return env
    tmp = os.environ.get("RAY_TMPDIR") or (
        os.environ.get("TMPDIR") if sys.platform.startswith("linux") else None
    )
    path = os.path.join(tmp or "/tmp", "ray", "ray_current_cluster")
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.read().strip() or None
    except OSError:
        return None


def _check_reachable(address: str, timeout: float = CONNECT_TIMEOUT) -> None:
    """Raise ``ConnectionError`` at once if the head at ``"host:port"`` (or what ``"auto"``
    stands for) does not accept connections: Ray itself would retry for minutes. Other forms
    (``"ray://..."``) are left to Ray."""
    given = address
    if address == "auto":
        found = _auto_address()
        if found is None:
            return
        address = found
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or "/" in address:
        return
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            pass
    except OSError as exc:
        where = address if given == address else f"{address} (what {given!r} found)"
        raise ConnectionError(
            f"no Ray cluster answers at {where} ({exc.strerror or exc}); start its head with "
            "`ray start --head --port=PORT` and check the address"
        ) from None


def _get(ray: Any, ref: Any) -> list[Done]:
    """A task's results; a job's exception is raised as itself (the remote one chained)."""
    try:
        out: list[Done] = ray.get(ref)
    except ray.exceptions.RayTaskError as exc:
        cause = getattr(exc, "cause", None)
        if isinstance(cause, Exception):
            raise cause from exc
        raise
    return out


@contextlib.contextmanager
def _handlers_kept() -> Iterator[None]:
    """SIGINT's and SIGTERM's handlers are put back as they were after the block (``ray.init``
    installs a SIGTERM handler of its own)."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for signum, handler in saved.items():
            if handler is not None and signal.getsignal(signum) is not handler:
                with contextlib.suppress(ValueError):  # not the main thread
                    signal.signal(signum, handler)


def get_backend(name: str, *, workers: int | None = 1, address: str | None = None) -> Backend:
    """The backend called ``name`` (one of :data:`BACKENDS`).

    Parameters
    ----------
    name : {"process", "ray"}
    workers : int, optional
        Worker processes (``process``; ``None``: the CPUs available) or runs at a time
        (``ray``; ``None``: every CPU of the instance or cluster). See :class:`ProcessBackend`
        and :class:`RayBackend`.
    address : str, optional
        The Ray cluster to use (``ray`` only).

    Raises
    ------
    ValueError
        For an unknown name, or an address given to the process backend.
    """
    if name == "process":
        if address is not None:
            raise ValueError("an address is for the ray backend; the process backend runs here")
        return ProcessBackend(available_cpus() if workers is None else workers)
    if name == "ray":
        return RayBackend(workers=workers, address=address)
    raise ValueError(f"unknown backend {name!r}; allowed: {', '.join(BACKENDS)}")
