"""``asf compare``: several methods on one world, side by side (a figure, a table, and on grid
worlds each method's expansion maps and greedy policies, :mod:`asf.experiments.maps`)."""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from asf.experiments.parallel import RunsInterrupted, RunSpec, make_results, run_many
from asf.experiments.results import Results, RunRecord, write_results, write_text_atomic
from asf.experiments.summary import config_stats

__all__ = ["compare_markdown", "compare_methods", "result_file_name", "write_finished"]

log = logging.getLogger("asf")


def _last_return(res: Results, last: int) -> float | None:
    """Mean over runs of the team return (sum over agents) over the last ``last`` trials."""
    rows = [r.returns_per_trial for r in res.runs]
    if not rows or any(r is None for r in rows):
        return None
    per_run = [sum(sum(t) for t in r[-last:]) / last for r in rows if r is not None]
    return sum(per_run) / len(per_run)


def compare_markdown(
    name: str,
    layout: str | None,
    results: Mapping[str, Results],
    *,
    figure: str = "compare.png",
    maps: Mapping[str, tuple[str, str]] | None = None,
    maps_run: int = 0,
    maps_note: str = "",
) -> str:
    """A table with steps, returns, expansions and Q entries of every method, side by side.

    Parameters
    ----------
    name : str
        The world's name (or layout file).
    layout : str or None
        The layout text (``None`` for an environment that is not a grid world).
    results : mapping of method to Results
        In the order the methods were asked for.
    figure : str
        The figure's file name, shown below the table.
    maps : mapping of method to (str, str), optional
        The file names of each method's expansion maps and greedy policies
        (:func:`~asf.experiments.write_maps`): a column of links in the table, and a section
        showing them below the figure. Default: none.
    maps_run : int, default 0
        The run the maps are of (named in that section).
    maps_note : str, default ""
        A sentence added to that section (methods left out, a re-run that differed).
    """
    stats = {m: config_stats(r) for m, r in results.items()}
    first = next(iter(results.values()))
    one = next(iter(stats.values()))
    ref = stats.get("asf")
    lines = [
        f"# Methods compared on {name}",
        "",
        f"{one.n_runs} runs × {one.n_trials} trials, base seed {first.seed} (the same seeds "
        "for every method). Q entries: mean per agent at the end; the last column relates them "
        "to one-leap ASF-Q's where it was run.",
        "",
    ]
    if layout:
        lines += ["```", layout.strip("\n"), "```", ""]
    last = one.last_n
    shown_maps = dict(maps or {})
    lines += [
        "| method | runs that expanded | median first-expansion trial | mean steps, last "
        f"{last} trials | mean return, last {last} trials | total steps | greedy successes | "
        "Q entries per agent | vs asf |" + (" maps |" if shown_maps else ""),
        "|---|---|---|---|---|---|---|---|---|" + ("---|" if shown_maps else ""),
    ]
    for m, st in stats.items():
        median = "–" if st.median_first is None else f"{st.median_first:g}"
        rel = "–" if ref is None or not ref.q_after else f"{st.q_after / ref.q_after:.0%}"
        ret = _last_return(results[m], last)
        shown = "–" if ret is None else f"{ret:.1f}"
        row = (
            f"| {m} | {st.n_expanded}/{st.n_runs} | {median} | {st.last_mean:.2f} | {shown} | "
            f"{st.total_mean:.0f} | {st.greedy_successes}/{st.n_runs} | {st.q_after:.0f} | {rel} |"
        )
        if shown_maps:
            files = shown_maps.get(m)
            row += f" [maps]({files[0]}), [policy]({files[1]}) |" if files else " – |"
        lines.append(row)
    lines += ["", "Methods:", ""]
    lines += [f"- `{m}`: {r.method_description or m}" for m, r in results.items()]
    lines += ["", f"![{figure}]({figure})", ""]
    if shown_maps or maps_note:
        lines += [
            "## Expansion maps and greedy policies",
            "",
            f"Run {maps_run} of each method, run again from its seed. Maps: the cells where an "
            "agent's focus sees the other agents are shaded (darker: more of them), with the "
            "trial of the expansion in the title or the cells. Policies: an agent's greedy action "
            "per cell with the other agents at their start cells (a dot: stay; grey: a tie).",
        ]
        if maps_note:
            lines[-1] += " " + maps_note
        lines.append("")
        for m, (map_file, policy_file) in shown_maps.items():
            lines += [f"### {m}", "", f"![{map_file}]({map_file})", ""]
            lines += [f"![{policy_file}]({policy_file})", ""]
    return "\n".join(lines)


def compare_methods(
    out: Path,
    specs: Sequence[RunSpec],
    *,
    name: str,
    workers: int = 1,
    on_run: Any = None,
    formats: Sequence[str] = ("png",),
    force: bool = False,
    extra_files: Mapping[str, str] | None = None,
    maps: bool = True,
    maps_run: int = 0,
) -> dict[str, Any]:
    """Run ``specs`` (one per method, same world); write results, compare.md and compare.png,
    and on a grid world each method's expansion maps and greedy policies.

    ``out`` is checked and locked before the first run (:class:`~asf.experiments.Output`);
    everything is written into a temporary folder beside it that replaces ``out`` in one rename
    when complete, so ``out`` holds the old results or the new ones, never a mix. On Ctrl-C
    (:class:`~asf.experiments.RunsInterrupted`) the finished runs of each method replace
    ``out`` the same way, marked partial where a method did not finish.

    Parameters
    ----------
    out : Path
    specs : sequence of RunSpec
        One per method, on the same environment.
    name : str
        The environment's name (titles).
    workers : int
    on_run : callable, optional
        ``on_run(i, record)`` after each finished run.
    formats : sequence of str
        Figure formats (``compare.png``, ``.svg``, ``.pdf``).
    force : bool, default False
        Replace an ``out`` that holds results already (otherwise refused before any run).
    extra_files : mapping of str to str, optional
        More text files to write into ``out`` with the rest (``experiment.toml``).
    maps : bool, default True
        On a grid world of at most :data:`~asf.experiments.maps.MAX_MAP_CELLS` cells, also write
        ``maps-<method>.<fmt>`` and ``policy-<method>.<fmt>`` for each format
        (:func:`~asf.experiments.write_maps`): the agents of run ``maps_run``, run again from its
        seed after the runs (:func:`~asf.experiments.trained_agents`; the results do not depend
        on it). They are listed in compare.md.
    maps_run : int, default 0
        The run whose agents the maps show, in ``range(n_runs)`` of every spec.

    Returns
    -------
    dict
        ``{"results": {method: Results}, "files": [Path, ...]}``.

    Raises
    ------
    ValueError
        A method given twice, or ``maps_run`` not a run of every spec (before anything runs).
    """
    names = [spec.method_name for spec in specs]
    if len(set(names)) != len(names):
        raise ValueError(f"each method is compared once; got {', '.join(names)}")
    if maps:
        if isinstance(maps_run, bool) or not isinstance(maps_run, int):
            raise ValueError(f"maps_run must be a run number, got {maps_run!r}")
        fewest = min((spec.n_runs for spec in specs), default=1)
        if not 0 <= maps_run < fewest:
            raise ValueError(f"maps_run must be one of the runs, 0 to {fewest - 1}; got {maps_run}")
    from asf.experiments import plots
    from asf.experiments.output import Output

    with Output(out, force=force) as o:  # checked, locked and its temporary folder made first
        tmp = o.tmp
        try:
            records = run_many(list(specs), workers, on_run=on_run)
        except RunsInterrupted as stop:
            write_finished(tmp, specs, stop)
            _write_extra(tmp, extra_files or {})
            o.commit()
            raise
        results = {
            spec.method_name: make_results(spec, recs)
            for spec, recs in zip(specs, records, strict=True)
        }
        files = [write_results(tmp / result_file_name(m), r) for m, r in results.items()]
        layout = next(iter(results.values())).layout
        fig = plots.compare_figure(results, name=name)
        figures = plots.save_figure(fig, tmp / "compare", list(formats))
        files += figures
        shown: dict[str, tuple[str, str]] = {}
        note = ""
        if maps:
            written, shown, note = _write_maps(tmp, specs, records, maps_run, formats, name)
            files += written
        text = compare_markdown(
            name,
            layout,
            results,
            figure=figures[0].name,
            maps=shown,
            maps_run=maps_run,
            maps_note=note,
        )
        files.append(write_text_atomic(tmp / "compare.md", text))
        files += _write_extra(tmp, extra_files or {})
        final = o.commit()
    return {"results": results, "files": [final / f.name for f in files]}


def _write_maps(
    folder: Path,
    specs: Sequence[RunSpec],
    records: Sequence[Sequence[RunRecord]],
    run: int,
    formats: Sequence[str],
    name: str,
) -> tuple[list[Path], dict[str, tuple[str, str]], str]:
    """Each grid-world method's maps of run ``run``: the files, the names compare.md shows
    (method -> (maps, policy) of the first format), and a note on what was left out."""
    from asf.envs.gridworld import GridWorld
    from asf.experiments.maps import MAX_MAP_CELLS, map_file_names, trained_agents, write_maps

    files: list[Path] = []
    shown: dict[str, tuple[str, str]] = {}
    left_out: list[str] = []
    differ: list[str] = []
    for spec, recs in zip(specs, records, strict=True):
        method = spec.method_name
        env = spec.make_env()
        if not isinstance(env, GridWorld):
            left_out.append(f"`{method}` (its environment is not a grid world)")
            continue
        if env.layout.n_cells > MAX_MAP_CELLS:
            left_out.append(f"`{method}` (more than {MAX_MAP_CELLS} cells)")
            continue
        trained = trained_agents(spec, run)
        record = next(r for r in recs if r.run == run)
        res = trained.result
        if list(res.steps_per_trial) != list(record.steps_per_trial) or [
            e.to_dict() for e in res.expansions
        ] != list(record.expansions):
            log.warning("compare: run %d of %s run again differs from its record", run, method)
            differ.append(f"`{method}`")
        title = f"{method} on {name}: run {run} (seed {trained.seed})"
        files += write_maps(
            trained.env, trained.agents, folder, method, formats=formats, title=title
        )
        names = map_file_names(method, formats)
        shown[method] = (names[0], names[len(names) // 2])
    notes = []
    if left_out:
        notes.append("No maps for " + ", ".join(left_out) + ".")
    if differ:
        notes.append(
            "The run again of " + ", ".join(differ) + " did not reproduce its record; its "
            "maps show the run again."
        )
    return files, shown, " ".join(notes)


def _write_extra(folder: Path, extra: Mapping[str, str]) -> list[Path]:
    return [write_text_atomic(folder / name, text) for name, text in extra.items()]


def result_file_name(method: str) -> str:
    """``results-<method>.json``, with characters a file name cannot hold replaced."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in method)
    return f"results-{safe}.json"


def write_finished(
    folder: Path,
    specs: Sequence[RunSpec],
    stop: RunsInterrupted,
    file_name: Callable[[RunSpec], str] | None = None,
) -> list[Path]:
    """After an interruption: write the finished runs of each spec into ``folder``.

    A spec whose runs did not all finish is written with ``"partial": true``; one with no
    finished run is not written. ``file_name(spec)`` names the file (default
    ``results-<method>.json``).
    """
    name = file_name or (lambda spec: result_file_name(spec.method_name))
    written = []
    folder.mkdir(parents=True, exist_ok=True)
    for spec, recs in zip(specs, stop.records, strict=True):
        if recs:
            res = make_results(spec, recs, partial=len(recs) != spec.n_runs)
            written.append(write_results(folder / name(spec), res))
    return written
