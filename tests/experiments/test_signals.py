"""Signals and run_many: SIGINT and SIGTERM stop the workers promptly and keep the finished runs;
workers never outlive the main process, even when it is SIGKILLed. Real processes throughout."""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from asf.experiments import RunsInterrupted, RunSpec, run_many
from asf.experiments.parallel import _pid_alive

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="looks at processes through /proc"
)

ROOT = Path(__file__).resolve().parents[2]
STOP_WITHIN = 5.0  # seconds (issue 8's acceptance)

# A long sweep (about 20 s on 2 workers) whose first run takes about a second. After the first
# run the main process prints its pid and its workers'. SIGINT gets Python's usual handler even
# when this test runs with SIGINT ignored (a background job of a non-interactive shell), as a
# command line would install it.
JOB = textwrap.dedent(
    """
    import multiprocessing, os, signal, sys
    from asf.experiments import RunSpec, RunsInterrupted, run_many

    def on_run(i, rec, seen=[]):
        if not seen:
            kids = [p.pid for p in multiprocessing.active_children()]
            print("READY", os.getpid(), *kids, flush=True)
        seen.append(rec.run)

    if __name__ == "__main__":
        signal.signal(signal.SIGINT, signal.default_int_handler)
        spec = RunSpec(world="passage-9x9", method="full", n_runs=100, n_trials=300)
        try:
            run_many([spec], workers=int(sys.argv[1]), on_run=on_run)
        except RunsInterrupted as stop:
            n = sum(len(r) for r in stop.records)
            print("INTERRUPTED", stop.signal.name, n, flush=True)
            sys.exit(128 + stop.signal)
        print("FINISHED", flush=True)
    """
)

# A process that forks a child running only the portable watchdog (no parent-death signal).
ORPHAN = textwrap.dedent(
    """
    import os, sys, time
    from asf.experiments.parallel import _start_watchdog

    parent = os.getpid()  # taken before the fork: the child may run after the parent died
    ready_r, ready_w = os.pipe()
    pid = os.fork()
    if pid == 0:
        _start_watchdog(parent, parent, interval=0.1)
        os.write(ready_w, b"x")  # the watchdog runs: now the parent may be killed
        time.sleep(60)
        os._exit(0)
    os.read(ready_r, 1)
    print("READY", os.getpid(), pid, flush=True)
    time.sleep(60)
    """
)


def _gone(pids: list[int], within: float) -> float | None:
    """Seconds until no process of ``pids`` is alive (zombies are dead), None if not ``within``."""
    start = time.monotonic()
    while True:
        elapsed = time.monotonic() - start
        if not any(_pid_alive(p) for p in pids):
            return elapsed
        if elapsed > within:
            return None
        time.sleep(0.02)


class Job:
    """A script run in a session of its own; whatever is left of it is killed at the end."""

    def __init__(self, script: Path, *args: str) -> None:
        env = {
            **os.environ,
            "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
        }
        self.proc = subprocess.Popen(
            [sys.executable, str(script), *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
            env=env,
            start_new_session=True,  # its own process group: the workers are in it too
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.out: list[str] = []
        self.pids: list[int] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line)

    def ready(self, timeout: float = 30.0) -> tuple[int, list[int]]:
        """The main pid and the other pids of the READY line."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                pytest.fail(f"no READY line within {timeout} s: {self.stderr()}")
            self.out.append(line)
            if line.startswith("READY"):
                main, *others = (int(x) for x in line.split()[1:])
                self.pids = [main, *others]
                return main, others

    def wait(self, timeout: float) -> tuple[int, float]:
        """The exit code and the seconds it took."""
        start = time.monotonic()
        rc = self.proc.wait(timeout=timeout)
        return rc, time.monotonic() - start

    def output(self) -> list[str]:
        time.sleep(0.05)  # the reader thread's last lines
        while not self.lines.empty():
            self.out.append(self.lines.get())
        return self.out

    def stderr(self) -> str:
        if self.proc.poll() is None:
            return "(still running)"
        assert self.proc.stderr is not None
        return self.proc.stderr.read()

    def kill(self) -> None:
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        for pid in self.pids:  # in the group too, unless one made a session of its own
            if _pid_alive(pid):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        self.proc.wait(timeout=10)
        for stream in (self.proc.stdout, self.proc.stderr):
            if stream is not None:
                stream.close()


@pytest.fixture
def job(tmp_path: Path) -> Iterator[Any]:
    started: list[Job] = []

    def start(source: str, *args: str) -> Job:
        script = tmp_path / f"job{len(started)}.py"
        script.write_text(source, encoding="utf-8")
        j = Job(script, *args)
        started.append(j)
        return j

    try:
        yield start
    finally:
        for j in started:
            j.kill()


def test_workers_die_with_a_sigkilled_main_process(job: Any) -> None:
    j = job(JOB, "2")
    main, workers = j.ready()
    assert len(workers) == 2 and all(_pid_alive(p) for p in workers)
    os.kill(main, signal.SIGKILL)
    rc, _ = j.wait(STOP_WITHIN)
    assert rc == -signal.SIGKILL
    took = _gone(workers, STOP_WITHIN)
    assert took is not None, f"workers {workers} outlived their SIGKILLed parent"
    print(f"SIGKILL: workers gone {took:.3f} s after the main process died")


@pytest.mark.parametrize(
    ("sig", "workers"), [(signal.SIGTERM, 2), (signal.SIGINT, 2), (signal.SIGTERM, 1)]
)
def test_a_signal_to_the_main_process_alone_stops_the_run_and_keeps_finished_runs(
    job: Any, sig: signal.Signals, workers: int
) -> None:
    j = job(JOB, str(workers))
    main, kids = j.ready()
    assert len(kids) == (workers if workers > 1 else 0)
    os.kill(main, sig)  # the main process alone, not its group
    rc, took = j.wait(STOP_WITHIN)
    assert rc == 128 + sig, j.stderr()
    (last,) = [line for line in j.output() if line.startswith(("INTERRUPTED", "FINISHED"))]
    word, name, finished = last.split()
    assert (word, name) == ("INTERRUPTED", sig.name)
    assert 1 <= int(finished) < 100
    assert "Traceback" not in j.stderr()  # neither the main process nor a worker complained
    assert _gone(kids, 1.0) is not None, f"workers {kids} outlived the run"
    print(f"{sig.name} (workers={workers}): main process exited {took:.3f} s after the signal")


def test_the_watchdog_ends_a_worker_whose_parent_died_without_pdeathsig(job: Any) -> None:
    j = job(ORPHAN)
    parent, (child,) = j.ready()
    assert _pid_alive(child)
    os.kill(parent, signal.SIGKILL)
    j.wait(STOP_WITHIN)
    took = _gone([child], STOP_WITHIN)
    assert took is not None, "the watchdog did not end the orphan"
    print(f"watchdog (interval 0.1 s): orphan gone {took:.3f} s after its parent died")


@pytest.mark.parametrize("workers", [1, 2])
def test_sigterm_in_process_raises_runs_interrupted_and_restores_the_handler(
    workers: int,
) -> None:
    spec = RunSpec(world="a", method="single", n_runs=6, n_trials=4)
    seen: list[int] = []

    def on_run(i: int, rec: Any) -> None:
        seen.append(rec.run)
        if len(seen) == 2:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler interrupts this at once

    def mine(signum: int, frame: Any) -> None:
        raise AssertionError("run_many's handler should be the one in place")

    previous = signal.signal(signal.SIGTERM, mine)
    try:
        start = time.monotonic()
        with pytest.raises(RunsInterrupted) as info:
            run_many([spec], workers=workers, on_run=on_run)
        assert time.monotonic() - start < 4
        assert signal.getsignal(signal.SIGTERM) is mine  # put back
    finally:
        signal.signal(signal.SIGTERM, previous)
    stop = info.value
    assert stop.signal == signal.SIGTERM and isinstance(stop, KeyboardInterrupt)
    assert [r.run for r in stop.records[0]] == sorted(seen)
    assert stop.complete == [False]


def test_a_callback_s_keyboard_interrupt_is_sigint() -> None:
    def on_run(i: int, rec: Any) -> None:
        raise KeyboardInterrupt

    with pytest.raises(RunsInterrupted) as info:
        run_many([RunSpec(world="a", method="single", n_runs=2, n_trials=3)], on_run=on_run)
    assert info.value.signal == signal.SIGINT
    # the old signature still works (asf.experiments.reproduce builds one)
    assert RunsInterrupted([[]], [False]).signal == signal.SIGINT


def test_run_many_from_another_thread_leaves_signals_alone() -> None:
    spec = RunSpec(world="a", method="single", n_runs=3, n_trials=3)
    before = signal.getsignal(signal.SIGTERM)
    out: list[Any] = []
    t = threading.Thread(target=lambda: out.append(run_many([spec], workers=2)))
    t.start()
    t.join(30)
    assert out and out[0] == run_many([spec])
    assert signal.getsignal(signal.SIGTERM) is before


def test_process_liveness_counts_zombies_as_dead() -> None:
    assert _pid_alive(os.getpid())
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    deadline = time.monotonic() + 10
    while _pid_alive(child.pid) and time.monotonic() < deadline:  # exited, not reaped: a zombie
        time.sleep(0.01)
    assert not _pid_alive(child.pid)
    child.wait()
    assert not _pid_alive(child.pid)


def test_a_worker_whose_parent_is_already_gone_exits_at_once() -> None:
    # _worker_init with a parent that does not exist: the race of a parent dying first
    code = textwrap.dedent(
        """
        import subprocess, sys
        p = subprocess.Popen([sys.executable, "-c", "pass"]); p.wait()
        from asf.experiments.parallel import _worker_init
        _worker_init(p.pid)
        print("survived")
        """
    )
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=30
    )
    assert res.returncode == 1 and "survived" not in res.stdout, res.stderr
