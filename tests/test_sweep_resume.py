"""A sweep killed at random moments and resumed ends with the store of an uninterrupted one.

``asf sweep`` runs in a child process with two workers; it is stopped (SIGKILL, or SIGINT as
Ctrl-C sends it) at a random moment, ten times, and the same command is run again after each.
The final store must hold exactly the runs of a sweep that was never stopped: the same runs,
identical records and per-trial metrics, none missing, none twice.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from asf.experiments.backends import ProcessBackend
from asf.experiments.store import Store, StoreError
from asf.experiments.sweep import load_sweep
from asf.experiments.sweep_run import run_sweep

SWEEP = """\
runs = 80
trials = 40
[env]
world = ["a", "b"]
[methods.asf]
w = [32, 64, 128]
[methods.single]
"""
N_RUNS = 2 * 4 * 80
KILLS = 10
#: Stops of the ten that come at any moment of start-up (the others once runs are going).
EARLY = 2


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("sweep") / "grid.toml"
    path.write_text(SWEEP)
    return path


@pytest.fixture(scope="module")
def reference(sweep_file: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    folder = tmp_path_factory.mktemp("reference")
    run_sweep(load_sweep(sweep_file), folder, backend=ProcessBackend(2), calibrate=False)
    with Store.read(folder) as store:
        return store.dump()


def command(sweep_file: Path, out: Path) -> list[str]:
    # the Python path: the compiled engine would finish before the stops (the records are the
    # same on either engine, so resume is tested as well on one)
    cmd = [sys.executable, "-m", "asf.cli", "sweep", str(sweep_file), "--out", str(out)]
    return [*cmd, "--engine", "python"]


def done_runs(out: Path) -> int:
    if not (out / "store.sqlite").exists():
        return 0
    try:
        store = Store.read(out)
    except StoreError as exc:  # stopped while it created the store: nothing in it yet
        assert "an empty sweep store" in str(exc)
        return 0
    with store:
        return store.counts()["done"]


@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_stopped_ten_times_and_resumed_equals_one_uninterrupted_sweep(
    sweep_file: Path, reference: dict[str, Any], tmp_path: Path, signum: int
) -> None:
    out = tmp_path / "sweep"
    rng = np.random.default_rng(20261216 + signum)
    progress = []
    codes = []
    for k in range(KILLS):
        child = subprocess.Popen(
            [*command(sweep_file, out), "--workers", "2", "--no-calibrate", "-q"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        if k < EARLY:  # anywhere in start-up: parsing, recording the plan, starting workers
            time.sleep(float(rng.uniform(0.0, 0.6)))
        else:  # while runs are being done and committed
            _wait_until_running(out, child, before=progress[-1] if progress else 0)
            time.sleep(float(rng.uniform(0.0, 0.3)))
        child.send_signal(signum)
        _, err = child.communicate(timeout=60)
        codes.append(child.returncode)
        assert child.returncode != 0, "the sweep finished before it was stopped"
        if signum == signal.SIGINT and child.returncode == 130:
            assert b"run the same command again to resume" in err
        progress.append(done_runs(out))
    # the stops came while runs were being done, not all before the first or after the last
    assert progress == sorted(progress)
    assert 0 < progress[-1] < N_RUNS
    assert len(set(progress[EARLY:])) >= KILLS // 2, progress
    if signum == signal.SIGINT:  # mostly caught by asf (not during Python's own start-up)
        assert codes.count(130) >= KILLS // 2, codes
    # workers die with the sweep: none is left writing
    time.sleep(0.2)
    finish = subprocess.run(
        [*command(sweep_file, out), "--workers", "2", "--no-calibrate"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert finish.returncode == 0, finish.stderr
    assert f"{N_RUNS} of {N_RUNS} done" in finish.stdout
    with Store.read(out) as store:
        got = store.dump()
        assert store.counts() == {"done": N_RUNS, "pending": 0}
    assert len(got["runs"]) == N_RUNS
    assert got == reference


def test_workers_do_not_outlive_a_killed_sweep(sweep_file: Path, tmp_path: Path) -> None:
    child = subprocess.Popen(
        [*command(sweep_file, tmp_path / "s"), "--workers", "2", "--no-calibrate", "-q"]
    )
    time.sleep(1.0)
    kids = _children(child.pid)
    assert kids, "expected worker processes"
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=30)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(k) for k in kids):
        time.sleep(0.05)
    assert not any(_alive(k) for k in kids)


def _wait_until_running(out: Path, child: subprocess.Popen[bytes], before: int) -> None:
    """Until the sweep has committed a run (more than ``before`` are done)."""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and child.poll() is None:
        if (out / "store.sqlite").exists():
            try:
                with Store.read(out) as store:
                    if store.counts()["done"] > before:
                        return
            except Exception:  # the store is being created: look again
                pass
        time.sleep(0.01)


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(p) for p in path.read_text().split()] if path.exists() else []


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except OSError:
        return False


def test_the_folder_reads_whole_while_a_sweep_writes_it(sweep_file: Path, tmp_path: Path) -> None:
    from asf.experiments.store import read_sweep
    from asf.experiments.tidy import runs_table

    out = tmp_path / "s"
    child = subprocess.Popen(
        [*command(sweep_file, out), "--workers", "1", "--no-calibrate", "-q"],
        stdout=subprocess.DEVNULL,
    )
    seen = []
    try:
        _wait_until_running(out, child, before=0)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and child.poll() is None and len(set(seen)) < 3:
            entries = read_sweep(out)  # must never see a run without its trials
            n = sum(e.results.n_runs for e in entries)
            assert len(runs_table(out)) >= n
            seen.append(n)
    finally:
        child.kill()
        child.wait()
    assert len(set(seen)) >= 3, seen  # read several times while runs were being added
