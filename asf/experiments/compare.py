"""``asf compare``: several methods on one world, side by side (a figure and a table)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from asf.experiments.parallel import RunsInterrupted, RunSpec, make_results, run_many
from asf.experiments.results import Results, write_results, write_text_atomic
from asf.experiments.summary import config_stats

__all__ = ["compare_markdown", "compare_methods", "result_file_name", "write_finished"]


def _last_return(res: Results, last: int) -> float | None:
    """Mean over runs of the team return (sum over agents) over the last ``last`` trials."""
    rows = [r.returns_per_trial for r in res.runs]
    if not rows or any(r is None for r in rows):
        return None
    per_run = [sum(sum(t) for t in r[-last:]) / last for r in rows if r is not None]
    return sum(per_run) / len(per_run)


def compare_markdown(
    name: str, layout: str | None, results: Mapping[str, Results], *, figure: str = "compare.png"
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
    lines += [
        "| method | runs that expanded | median first-expansion trial | mean steps, last "
        f"{last} trials | mean return, last {last} trials | total steps | greedy successes | "
        "Q entries per agent | vs asf |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for m, st in stats.items():
        median = "–" if st.median_first is None else f"{st.median_first:g}"
        rel = "–" if ref is None or not ref.q_after else f"{st.q_after / ref.q_after:.0%}"
        ret = _last_return(results[m], last)
        shown = "–" if ret is None else f"{ret:.1f}"
        lines.append(
            f"| {m} | {st.n_expanded}/{st.n_runs} | {median} | {st.last_mean:.2f} | {shown} | "
            f"{st.total_mean:.0f} | {st.greedy_successes}/{st.n_runs} | {st.q_after:.0f} | {rel} |"
        )
    lines += ["", "Methods:", ""]
    lines += [f"- `{m}`: {r.method_description or m}" for m, r in results.items()]
    lines += ["", f"![{figure}]({figure})", ""]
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
) -> dict[str, Any]:
    """Run ``specs`` (one per method, same world); write results, compare.md and compare.png.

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

    Returns
    -------
    dict
        ``{"results": {method: Results}, "files": [Path, ...]}``.
    """
    names = [spec.method_name for spec in specs]
    if len(set(names)) != len(names):
        raise ValueError(f"each method is compared once; got {', '.join(names)}")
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
        text = compare_markdown(name, layout, results, figure=figures[0].name)
        files.append(write_text_atomic(tmp / "compare.md", text))
        files += _write_extra(tmp, extra_files or {})
        final = o.commit()
    return {"results": results, "files": [final / f.name for f in files]}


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
