"""``asf reproduce``: the paper's three worlds × three methods, figures 1 and 3, and summary.md.

A second part runs the same configurations for longer (:data:`HORIZON` trials, same seeds; the
first trials of each run are the same as the main part's): the paper does not say how long its
Figure 3 runs, and full-state learning on (c) converges only after about 300 trials.

The output folder is checked and locked before the first run; everything is written into a
temporary folder beside it, which replaces it in one atomic exchange when complete
(:class:`~asf.experiments.Output`), so a failed reproduction leaves the output folder as it was
and a reader never sees old and new files mixed.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import attrs

from asf.envs import PAPER_WORLDS
from asf.experiments.parallel import RunsInterrupted, RunSpec, make_results, prepare, run_many
from asf.experiments.results import Results, RunRecord, write_results, write_text_atomic
from asf.experiments.summary import METHOD_ORDER, summary_markdown

__all__ = [
    "HORIZON",
    "Reproduction",
    "horizon_folder",
    "horizon_specs",
    "reproduce_paper",
    "reproduce_specs",
]

#: Worlds of Figure 1 (single-agent learning, agent 0): converging (a), not converging (b).
FIGURE1_WORLDS = ("a", "b")


#: Trials of the reproduction's second part (the paper's horizon question).
HORIZON = 300

#: Captions of the figures in summary.md.
FIGURE_CAPTIONS = (
    (
        "figure3.png",
        "**Figure 3.** Steps to complete a trial against the trial number (log scale): the mean "
        "over runs, and a band from the 25th to the 75th percentile over runs. The dotted green "
        "line is ASF-Q's mean first-expansion trial, the green ticks at the bottom the first "
        "expansion of each run that expanded. Where ASF-Q does not expand it is the same run as "
        "single-agent learning (same seeds), so on (a) the two curves lie on each other.",
    ),
    (
        "figure1.png",
        "**Figure 1.** The ΔQ detector's signals for agent 0 learning with single-agent focus "
        "(its detector observes and never acts): the window mean of ΔQ (eq. 3.5, top) and its "
        "mean first-order difference (eq. 3.6, bottom), against the number of ΔQ values seen; "
        "trial numbers on the top edge. The line is one run, the blue band the 25th-75th "
        "percentile over runs. The first mean is sampled after w + m ΔQ values (m = w / σ), "
        "the first difference after 2w + m. "
        "Grey: the paper's tolerance bands (τ times the running maximum of the mean, and ± τ "
        "times that of the absolute difference; the literal test fires when the difference is "
        "inside its band while the mean is above its band); red dots: samples where the "
        "detector's failure test, with the parameters above, passed. On (a) learning "
        "converges and the mean decays to zero; on (b) it does not, and the mean stays up.",
    ),
)


@attrs.frozen
class Reproduction:
    """What :func:`reproduce_paper` wrote.

    Attributes
    ----------
    files : list[Path]
        The files in the output folder.
    results : dict
        ``(world, method) -> Results``, in the order of the specs.
    horizon : dict
        The same for the longer runs of the second part (empty without it).
    """

    files: list[Path]
    results: dict[tuple[str, str], Results]
    horizon: dict[tuple[str, str], Results] = attrs.field(factory=dict)


def reproduce_specs(
    *,
    n_runs: int = 25,
    n_trials: int = 100,
    seed: int = 0,
    params: Mapping[str, Any] | None = None,
    max_steps: int = 1000,
    greedy_cap: int = 100,
    storage: str = "dense",
) -> list[RunSpec]:
    """The nine configurations, in the order of the outputs (world, then method).

    Single-agent runs on the worlds of Figure 1 and every ASF-Q run record the ΔQ detector's
    signals (recording does not change a run).
    """
    p = dict(params or {})
    return [
        RunSpec(
            world=w,
            method=m,
            params=p,
            n_runs=n_runs,
            n_trials=n_trials,
            seed=seed,
            max_steps=max_steps,
            greedy_cap=greedy_cap,
            storage=storage,
            record_signals=m == "asf" or (m == "single" and w in FIGURE1_WORLDS),
        )
        for w in sorted(PAPER_WORLDS)
        for m in METHOD_ORDER
    ]


def horizon_specs(specs: Sequence[RunSpec], n_trials: int = HORIZON) -> list[RunSpec]:
    """The configurations of the second part: ``specs`` with ``n_trials`` trials, without
    recorded signals (no figure of the second part uses them).

    Raises
    ------
    ValueError
        If ``n_trials`` is not more than the trials of every spec.
    """
    longest = _longest(specs)
    if not isinstance(n_trials, int) or isinstance(n_trials, bool) or n_trials <= longest:
        raise ValueError(
            f"the horizon must be a number of trials above the reproduction's {longest}; "
            f"got {n_trials!r}"
        )
    return [attrs.evolve(s, n_trials=n_trials, record_signals=False) for s in specs]


def _horizon_for(specs: Sequence[RunSpec], horizon: int | Literal["auto"] | None) -> int | None:
    """The second part's trials for ``specs``: ``horizon`` itself, or for ``"auto"``
    :data:`HORIZON` if that is more than ``specs``' trials (else ``None``, no second part)."""
    if horizon != "auto":
        return horizon
    return HORIZON if HORIZON > _longest(specs) else None


def _longest(specs: Sequence[RunSpec]) -> int:
    """The most trials of any of ``specs`` (0: none)."""
    return max((s.n_trials for s in specs), default=0)


def horizon_folder(n_trials: int) -> str:
    """The subfolder of the output folder that holds the second part (``"300-trials"``): its
    own results folder, so that :func:`~asf.experiments.load` reads either part alone."""
    return f"{n_trials}-trials"


def _horizon_name(spec: RunSpec) -> str:
    """The results file of a second-part configuration, relative to the output folder."""
    return f"{horizon_folder(spec.n_trials)}/results-{spec.world}-{spec.method_name}.json"


def _horizon_caption(n_trials: int) -> tuple[str, str]:
    """``(file name, caption)`` of the second part's Figure 3 (relative to the output folder)."""
    return (
        f"{horizon_folder(n_trials)}/figure3.png",
        f"**Figure 3 at {n_trials} trials.** As Figure 3, for the same runs (same seeds) "
        f"continued to {n_trials} trials.",
    )


def reproduce_paper(
    out: str | os.PathLike[str],
    specs: Sequence[RunSpec] | None = None,
    *,
    workers: int = 1,
    command: str = "",
    log: Callable[[str], None] | None = None,
    on_run: Callable[[int, RunRecord], None] | None = None,
    formats: Sequence[str] = ("png",),
    force: bool = False,
    horizon: int | Literal["auto"] | None = "auto",
) -> Reproduction:
    """Run the paper's experiments and write every output into ``out``.

    Writes ``results-<world>-<method>.json`` for each configuration, ``figure1.png``,
    ``figure3.png`` and ``summary.md``; with a ``horizon``, also the second part's
    ``<horizon>-trials/results-<world>-<method>.json`` and ``<horizon>-trials/figure3.png``
    (:func:`horizon_folder`), and its tables and claims in summary.md. Needs matplotlib (the
    ``plot`` extra).

    Parameters
    ----------
    out : path-like
        Output folder (created if missing; files of the same names are replaced).
    specs : sequence of RunSpec, optional
        Default :func:`reproduce_specs`.
    workers : int, default 1
        Worker processes.
    command : str
        The command line, quoted in summary.md.
    log : callable, optional
        Receives a line as each configuration finishes (default: the ``asf`` logger, INFO).
    on_run : callable, optional
        Called as ``on_run(i, record)`` after every finished run (progress).
    formats : sequence of str, default ("png",)
        Formats of the figures, among ``"png"``, ``"svg"``, ``"pdf"``.
    force : bool, default False
        Replace an ``out`` that holds results already (otherwise refused before any run).
    horizon : int, "auto" or None, default "auto"
        Trials of the second part (:func:`horizon_specs`), more than ``specs``' trials;
        ``None`` leaves it out; ``"auto"`` is :data:`HORIZON` when that is more than
        ``specs``' trials and none otherwise.

    Returns
    -------
    Reproduction
        The files written (in ``out``) and the results.

    Raises
    ------
    PlotDependencyError
        If matplotlib is missing (checked before any run).
    ValueError, TypeError
        If a configuration or the horizon is invalid (checked before any run).
    RunsInterrupted
        On Ctrl-C: the results of every configuration that finished are in ``out``, those of
        the interrupted ones with their finished runs, marked ``"partial": true``; no figures
        and no summary.
    """
    if log is None:
        log = logging.getLogger("asf").info
    from asf.experiments import plots

    plots.require_matplotlib()
    specs = list(specs) if specs is not None else reproduce_specs()
    for spec in specs:
        prepare(spec, remember=True)
        if spec.world is None:
            raise ValueError("reproduce runs named worlds only")
    keys = [(spec.world or "", spec.method_name) for spec in specs]
    missing = [w for w in FIGURE1_WORLDS if (w, "single") not in keys]
    if missing:
        raise ValueError(f"figure 1 needs single-agent runs on worlds {', '.join(missing)}")
    for w in FIGURE1_WORLDS:
        if not specs[keys.index((w, "single"))].record_signals:
            raise ValueError(f"figure 1 needs the signals of single-agent runs on world {w}")
    n_horizon = _horizon_for(specs, horizon)
    longer = [] if n_horizon is None else horizon_specs(specs, n_horizon)
    n_main = len(specs)
    names = [f"results-{s.world}-{s.method_name}.json" for s in specs]
    names += [_horizon_name(s) for s in longer]
    from asf.experiments.output import Output

    start = time.perf_counter()
    # out is checked and locked, its temporary sibling made, before the first run; the
    # temporary folder replaces out in one rename (old results or new, never a mix).
    with Output(out, force=force) as o:
        tmp = o.tmp
        results: dict[tuple[str, str], Results] = {}
        longer_results: dict[tuple[str, str], Results] = {}
        files: list[Path] = []
        every = [*specs, *longer]
        if longer:
            (tmp / horizon_folder(longer[0].n_trials)).mkdir()

        def done(i: int, records: list[RunRecord]) -> None:
            spec = every[i]
            res = make_results(spec, records)
            (results if i < n_main else longer_results)[keys[i % n_main]] = res
            files.append(write_results(tmp / names[i], res))
            exp = sum(bool(r.expansions) for r in res.runs)
            total = sum(sum(r.steps_per_trial) for r in res.runs) / res.n_runs
            log(
                f"world {spec.world}, {spec.method_name:6s}, {spec.n_trials} trials: "
                f"{res.n_runs} runs, mean total steps {total:.0f}, expanded in {exp}, "
                f"{time.perf_counter() - start:.1f} s"
            )

        try:
            run_many(every, workers, done, on_run)
        except RunsInterrupted as stop:
            for i, (spec, recs) in enumerate(zip(every, stop.records, strict=True)):
                name = names[i]
                if not recs or (stop.complete[i] and (tmp / name).exists()):
                    continue
                # partial, or complete but interrupted before its file was written
                res = make_results(spec, recs, partial=not stop.complete[i])
                written = write_results(tmp / name, res)
                if written not in files:
                    files.append(written)
            o.commit()
            raise
        ordered = {k: results[k] for k in keys}
        ordered_longer = {k: longer_results[k] for k in keys} if longer else {}
        n_results = len(files)
        try:
            fig1 = plots.figure1({w: ordered[w, "single"] for w in FIGURE1_WORLDS})
            files += plots.save_figure(fig1, tmp / "figure1", list(formats))
            files += plots.save_figure(plots.figure3(ordered), tmp / "figure3", list(formats))
            horizon_figures: list[tuple[str, str]] = []
            if longer:
                name, caption = _horizon_caption(longer[0].n_trials)
                fig = plots.figure3(ordered_longer)
                files += plots.save_figure(fig, (tmp / name).with_suffix(""), list(formats))
                horizon_figures.append((name, caption))
            text = summary_markdown(
                ordered,
                command=command,
                figures=FIGURE_CAPTIONS,
                horizon=ordered_longer,
                horizon_figures=horizon_figures,
            )
            files.append(write_text_atomic(tmp / "summary.md", text))
        except KeyboardInterrupt:
            # Every run finished: keep the results files, drop the figures and the summary.
            for f in files[n_results:]:
                f.unlink(missing_ok=True)
            o.commit()
            records = [list(r.runs) for r in (*ordered.values(), *ordered_longer.values())]
            raise RunsInterrupted(records, [True] * len(records)) from None
        final = o.commit()
        return Reproduction([final / f.relative_to(tmp) for f in files], ordered, ordered_longer)
