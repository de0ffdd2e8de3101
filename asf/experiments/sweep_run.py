"""Running a sweep into its folder: the plan, the time estimate, resume, progress.

:func:`run_sweep` is what ``asf sweep`` does: it records the sweep in the folder's
:class:`~asf.experiments.store.Store`, works out what is left (runs not done: new ones, and
those that were in flight when an earlier sweep stopped), estimates the time, and runs what is
left on a :class:`~asf.experiments.backends.Backend`, committing each run as it finishes.

Examples
--------
>>> import tempfile
>>> from asf.experiments.backends import ProcessBackend
>>> from asf.experiments.sweep import Sweep
>>> sweep = Sweep.from_dict({"runs": 2, "trials": 3, "env": {"world": "a"},
...                          "methods": {"asf": {"w": [64, 128]}}})
>>> with tempfile.TemporaryDirectory() as folder:
...     first = run_sweep(sweep, folder, backend=ProcessBackend(1), calibrate=False)
...     again = run_sweep(sweep, folder, backend=ProcessBackend(1), calibrate=False)
>>> first.plan.todo, first.ran, again.plan.todo, again.ran
(4, 4, 0, 0)
"""

from __future__ import annotations

import json
import logging
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

import attrs

from asf.experiments.backends import Backend, Done, Job
from asf.experiments.parallel import RunSpec, run_one
from asf.experiments.progress import Progress, format_duration
from asf.experiments.results import write_text_atomic
from asf.experiments.runner import Callback, TrialRecord
from asf.experiments.store import Store, is_sweep_folder
from asf.experiments.sweep import Sweep, describe_axes

__all__ = ["Plan", "SweepOutcome", "plan_sweep", "run_sweep"]

log = logging.getLogger(__name__)

#: Seconds a calibration run of one kind of configuration may take before it is cut short.
CALIBRATION_RUN_BUDGET = 1.0
#: Seconds after which calibration stops trying further kinds of configuration.
CALIBRATION_BUDGET = 3.0


@attrs.frozen
class Plan:
    """What a sweep will do.

    Attributes
    ----------
    folder : Path
    n_configs : int
        Configurations of the sweep file.
    n_runs : int
        Their runs.
    done : int
        Of those, already done (from earlier sweeps on this folder).
    todo : int
        Runs to do now.
    new_configs : int
        Configurations the store did not have.
    axes : str
        The axes and their number of values (``"world 3 × w 2"``).
    merged : int
        Configurations of the file that repeat another one (run once).
    estimate : float or None
        Seconds the runs to do should take, ``None`` if not estimated.
    estimate_basis : str
        What the estimate rests on.
    parallel : int
        Runs at a time assumed by the estimate.
    """

    folder: Path
    n_configs: int
    n_runs: int
    done: int
    todo: int
    new_configs: int
    axes: str
    merged: int
    estimate: float | None
    estimate_basis: str
    parallel: int

    def text(self) -> str:
        """The plan as ``asf sweep`` prints it."""
        lines = [
            f"sweep → {self.folder}",
            f"  {self.n_configs} configurations ({self.axes}) × runs = {self.n_runs} runs"
            + (f"; {self.merged} repeated configurations run once" if self.merged else ""),
        ]
        if self.done:
            lines.append(
                f"  {self.done} runs already done, kept; {self.todo} to run "
                f"({self.new_configs} new configurations)"
            )
        else:
            lines.append(f"  {self.todo} runs to run")
        if self.todo and self.estimate is not None:
            lines.append(
                f"  estimate: ~{format_duration(self.estimate)} with {self.parallel} at a time "
                f"({self.estimate_basis})"
            )
        return "\n".join(lines)


@attrs.frozen
class SweepOutcome:
    """What :func:`run_sweep` did: its plan, the runs it ran and the time it took."""

    plan: Plan
    ran: int
    seconds: float


def _kind(spec: RunSpec) -> str:
    return json.dumps([spec.env_config(), spec.method_name], sort_keys=True, default=str)


class _CutShort(Exception):
    """Raised by :class:`_Budget` to end a calibration run."""


class _Budget(Callback):
    """Ends a run (raising :class:`_CutShort`) once it has taken ``seconds``."""

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds
        self.trials = 0
        self.start = time.perf_counter()

    def on_trial_end(self, record: TrialRecord) -> None:
        self.trials += 1
        if time.perf_counter() - self.start > self.seconds:
            raise _CutShort


@attrs.frozen
class _Calibration:
    """Seconds per learning trial of each kind of configuration, and how many were run whole."""

    rates: dict[str, float]
    whole: int
    cut: int


def _calibrate(specs: list[RunSpec], budget: float) -> _Calibration:
    """Time run 0 of one configuration of each kind (environment × method).

    A run is timed whole if it takes at most :data:`CALIBRATION_RUN_BUDGET`; a longer one is
    cut short after that and its early trials, the longest (the agents still explore), stand
    for all of them, so its estimate is high. Kinds are tried until ``budget`` seconds are
    spent.
    """
    rates: dict[str, float] = {}
    whole = cut = 0
    start = time.perf_counter()
    for spec in specs:
        kind = _kind(spec)
        if kind in rates:
            continue
        if time.perf_counter() - start > budget:
            break
        timer = _Budget(CALIBRATION_RUN_BUDGET)
        try:
            run_one(attrs.evolve(spec, n_runs=1), 0, callbacks=[timer])
            whole += 1
        except _CutShort:
            cut += 1
        rates[kind] = (time.perf_counter() - timer.start) / max(1, timer.trials)
    return _Calibration(rates, whole, cut)


def _basis(cal: _Calibration) -> str:
    if not cal.cut:
        return "from a calibration run of each kind of configuration"
    return (
        f"from calibration runs, {cal.cut} of {cal.whole + cal.cut} cut short after "
        f"{CALIBRATION_RUN_BUDGET:g} s: early trials are the longest, so likely less"
    )


def plan_sweep(
    sweep: Sweep,
    store: Store,
    folder: Path,
    *,
    parallel: int,
    calibrate: bool = True,
    new_configs: int = 0,
) -> Plan:
    """The :class:`Plan` of ``sweep`` on a store it has been added to (see :func:`run_sweep`)."""
    by_key = dict(zip(sweep.keys, sweep.specs, strict=True))
    pending = store.pending(sweep.keys)
    todo_per: dict[str, int] = {}
    for h, _ in pending:
        todo_per[h] = todo_per.get(h, 0) + 1
    estimate: float | None = None
    basis = ""
    if todo_per:
        durations = store.durations()
        per_run: dict[str, float] = {
            h: statistics.median(durations[h]) for h in todo_per if durations.get(h)
        }
        kinds_done: dict[str, list[float]] = {}
        for h, ds in durations.items():
            if h in by_key:
                kinds_done.setdefault(_kind(by_key[h]), []).extend(
                    d / by_key[h].n_trials for d in ds
                )
        missing = [h for h in todo_per if h not in per_run]
        rates = {k: statistics.median(v) for k, v in kinds_done.items()}
        cal = _Calibration({}, 0, 0)
        unrated = [by_key[h] for h in missing if _kind(by_key[h]) not in rates]
        if calibrate and unrated:
            cal = _calibrate(unrated, CALIBRATION_BUDGET)
            rates.update(cal.rates)
        for h in missing:
            rate = rates.get(_kind(by_key[h]))
            if rate is None and rates:
                rate = statistics.median(rates.values())
            if rate is not None:
                per_run[h] = rate * by_key[h].n_trials
        if len(per_run) == len(todo_per):
            total = sum(per_run[h] * n for h, n in todo_per.items())
            estimate = total / max(1, min(parallel, len(pending)))
            if missing and (cal.whole or cal.cut):
                basis = _basis(cal)
            elif missing:
                basis = "partly from the runs already done of other configurations"
            else:
                basis = "from the runs already done"
    return Plan(
        folder=folder,
        n_configs=len(sweep.specs),
        n_runs=sweep.n_runs,
        done=sweep.n_runs - len(pending),
        todo=len(pending),
        new_configs=new_configs,
        axes=describe_axes(sweep),
        merged=sweep.merged,
        estimate=estimate,
        estimate_basis=basis,
        parallel=parallel,
    )


def run_sweep(
    sweep: Sweep,
    folder: str | os.PathLike[str],
    *,
    backend: Backend,
    text: str = "",
    calibrate: bool = True,
    dry_run: bool = False,
    parallel: int | None = None,
    on_plan: Callable[[Plan], None] | None = None,
    stream: TextIO | None = None,
    progress: bool | None = None,
) -> SweepOutcome:
    """Run what is left of ``sweep`` in ``folder``, committing each run as it finishes.

    Parameters
    ----------
    sweep : Sweep
    folder : path
        The sweep folder (created if needed): ``store.sqlite`` and ``sweep.toml``.
    backend : Backend
        Where the runs run.
    text : str, default ""
        The sweep file's text, kept in the store's history and as ``sweep.toml``.
    calibrate : bool, default True
        Time short runs for the estimate when no run of a kind of configuration is done yet.
    dry_run : bool, default False
        Record nothing, run nothing, create nothing: only the plan.
    parallel : int, optional
        Runs at a time the estimate assumes (default: the backend's ``workers``, else 1).
    on_plan : callable, optional
        Called with the :class:`Plan` before anything runs (``asf sweep`` prints it).
    stream, progress
        Where the progress line goes and whether it is shown (see
        :class:`~asf.experiments.progress.Progress`).

    Raises
    ------
    asf.experiments.parallel.RunsInterrupted
        On Ctrl-C or SIGTERM: the runs that finished are in the store; the same call resumes.
    asf.experiments.store.StoreLockedError
        If another sweep is writing ``folder``.
    """
    root = Path(folder)
    started = time.perf_counter()
    if parallel is None:
        parallel = int(getattr(backend, "workers", None) or 1)
    if dry_run:
        counts: dict[str, int] = {}
        if is_sweep_folder(root):
            with Store.read(root) as existing:
                counts = existing.done_counts()
        plan = _dry_plan(sweep, counts, root, parallel, calibrate)
        if on_plan is not None:
            on_plan(plan)
        return SweepOutcome(plan, 0, time.perf_counter() - started)
    with Store.open(root) as store:
        new_configs, _ = store.add_sweep(sweep, text)
        if text:
            write_text_atomic(root / "sweep.toml", text)
        plan = plan_sweep(
            sweep, store, root, parallel=parallel, calibrate=calibrate, new_configs=new_configs
        )
        if on_plan is not None:
            on_plan(plan)
        if not plan.todo:
            return SweepOutcome(plan, 0, time.perf_counter() - started)
        by_key = dict(zip(sweep.keys, sweep.specs, strict=True))
        jobs = [Job(h, by_key[h], r) for h, r in store.pending(sweep.keys)]
        ran = 0
        with Progress(len(jobs), desc="sweep", stream=stream, enabled=progress) as bar:

            def on_done(done: Done) -> None:
                nonlocal ran
                if store.commit_run(
                    done.key, done.record, done.started, done.finished, done.worker
                ):
                    ran += 1
                else:  # pragma: no cover - a backend that delivers a run twice
                    log.warning("run %d of %s delivered twice; kept once", done.run, done.key[:12])
                bar.update()

            backend.run(jobs, on_done)
        return SweepOutcome(plan, ran, time.perf_counter() - started)


def _dry_plan(
    sweep: Sweep, counts: dict[str, int], root: Path, parallel: int, calibrate: bool
) -> Plan:
    """The plan without recording the sweep: runs not done in the store count as to do."""
    todo_specs = []
    todo = 0
    for h, s in zip(sweep.keys, sweep.specs, strict=True):
        left = max(0, s.n_runs - counts.get(h, 0))
        if left:
            todo_specs.append((s, left))
            todo += left
    estimate = None
    basis = ""
    if calibrate and todo_specs:
        cal = _calibrate([s for s, _ in todo_specs], CALIBRATION_BUDGET)
        rates = cal.rates
        if rates:
            fallback = statistics.median(rates.values())
            total = sum(rates.get(_kind(s), fallback) * s.n_trials * n for s, n in todo_specs)
            estimate = total / max(1, min(parallel, todo))
            basis = _basis(cal)
    return Plan(
        folder=root,
        n_configs=len(sweep.specs),
        n_runs=sweep.n_runs,
        done=sweep.n_runs - todo,
        todo=todo,
        new_configs=sum(1 for h in sweep.keys if h not in counts),
        axes=describe_axes(sweep),
        merged=sweep.merged,
        estimate=estimate,
        estimate_basis=basis,
        parallel=parallel,
    )
