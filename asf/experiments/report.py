"""Reports of sweeps and results folders: per configuration, a mean and a confidence interval.

``asf report DIR`` (and :func:`write_report`) reads a sweep folder (what ``asf sweep`` writes) or a
results folder or file (what ``asf run``, ``asf compare`` and ``asf reproduce`` write) and writes,
per configuration, the number of runs and the mean over runs, with a confidence interval, of

============================ ================================================================
metric (:data:`METRICS`)     what each run contributes
============================ ================================================================
``final_steps``              the mean steps of its last ``last`` learning trials (all of its
                             trials if it has fewer)
``final_return``             the mean over the same trials of the return summed over the agents
``first_expansion``          the trial of its first expansion; only runs that expanded count,
                             and the ``_n`` column says how many did
``expansion_rate``           whether it expanded (kind ``"expand"``) at all
``greedy_success``           whether every agent reached its goal in the final greedy trial
``q_entries``                its Q-table entries at the end, mean over the agents
============================ ================================================================

**Intervals.** Means (``final_steps``, ``final_return``, ``first_expansion``, ``q_entries``) get a
*percentile bootstrap* interval: the runs of a configuration are resampled with replacement
``n_boot`` times, and the interval runs from the ``(1 - confidence) / 2`` to the
``(1 + confidence) / 2`` quantile of the resampled means. The resampling draws from one
:func:`numpy.random.default_rng(seed) <numpy.random.default_rng>` Generator, configuration after
configuration and metric after metric in the order of the table, so the same runs, ``seed`` and
``n_boot`` give the same intervals, bit for bit. The rates (``expansion_rate``, ``greedy_success``)
get the *Wilson score interval* (no resampling; it stays inside [0, 1] and is not a zero-width
interval when every run or none succeeded). Over few runs the percentile bootstrap is too narrow
rather than too wide: for normal data a nominal 95 % interval covers the mean about 83 % of the
time at 5 runs, 91 % at 10 and 93 % at 25.

**Degenerate cases.** A metric with no value (no run of the configuration expanded, returns not
recorded) has mean, ``lo`` and ``hi`` ``NaN`` and ``_n`` 0. A mean over *one* run has that run's
value as its mean and ``NaN`` bounds: one run says nothing about the spread. A mean over two or
more runs that are all equal has that value as mean and both bounds, exactly. Otherwise the
interval always contains the mean.

**The files** (:func:`write_report`, in ``DIR/report/`` by default, written as a whole — a temporary
folder renamed into place, see :class:`~asf.experiments.Output` — so that a report folder is the
old one or the new one, never half of each):

- ``report.csv``: :func:`summarize_runs`'s table, one row per configuration;
- ``report.md``: the same as a Markdown table, an interval written ``12.8 [12.1, 13.6]``;
- figures, in each of ``formats``: where one axis of a sweep varies (besides world and method),
  ``<metric>-<axis>.png``, each metric against the axis with a band for the interval, one line
  per (world, method) (:func:`line_figure`); where two vary, ``<metric>-<axis>-<axis>.png``, an
  annotated heatmap per (world, method) (:func:`heatmap_figure`); where none varies (a results
  folder), ``<metric>.png``, the intervals of the configurations one above the other
  (:func:`interval_figure`). Three or more varying axes get no figure (``report.md`` says so).

Tables in Python: :func:`run_metrics` (one row per run) and :func:`summarize_runs` (one row per
configuration) take the DataFrames of :func:`~asf.experiments.load` and
:func:`~asf.experiments.runs_table`, of a sweep or of results, or any with the same columns.

Needs pandas (the ``data`` extra); figures need matplotlib (the ``plot`` extra).

Examples
--------
>>> import pathlib, tempfile
>>> from asf.experiments import RunSpec, make_results, run_many, write_results
>>> with tempfile.TemporaryDirectory() as folder:
...     for method in ("single", "asf"):
...         spec = RunSpec(world="b", method=method, n_runs=3, n_trials=30)
...         res = make_results(spec, run_many([spec])[0])
...         _ = write_results(pathlib.Path(folder) / f"results-{method}.json", res)
...     rep = write_report(folder, last=10)
...     print(sorted(p.name for p in rep.paths))  # doctest: +NORMALIZE_WHITESPACE
['expansion_rate.png', 'final_return.png', 'final_steps.png', 'first_expansion.png',
 'greedy_success.png', 'q_entries.png', 'report.csv', 'report.md']
>>> rep.table[["world", "method", "n_runs"]].values.tolist()
[['b', 'asf', 3], ['b', 'single', 3]]
>>> row = rep.table.iloc[0]
>>> bool(row["final_steps_lo"] <= row["final_steps_mean"] <= row["final_steps_hi"])
True
"""

from __future__ import annotations

import importlib
import json
import math
import os
import statistics
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

import attrs
import numpy as np

from asf.experiments.output import Output, OutputError
from asf.experiments.report_cli import add_report_parser as add_report_parser  # the CLI's
from asf.experiments.report_cli import cmd_report as cmd_report
from asf.experiments.results import write_text_atomic

if TYPE_CHECKING:
    #: ``pandas.DataFrame`` (pandas ships no type information of its own).
    DataFrame: TypeAlias = Any

__all__ = [
    "METRICS",
    "Report",
    "ReportFigure",
    "bootstrap_ci",
    "heatmap_figure",
    "interval_figure",
    "line_figure",
    "report_markdown",
    "run_metrics",
    "summarize_runs",
    "wilson_interval",
    "write_report",
]

#: The metrics of a report, in the order of its columns.
METRICS = (
    "final_steps",
    "final_return",
    "first_expansion",
    "expansion_rate",
    "greedy_success",
    "q_entries",
)
#: The metrics that are rates (fractions of runs): Wilson score intervals.
RATES = frozenset({"expansion_rate", "greedy_success"})
#: Default number of final trials of each run averaged for ``final_steps`` and ``final_return``.
LAST = 20
#: Default confidence level of the intervals.
CONFIDENCE = 0.95
#: Default number of bootstrap resamples.
N_BOOT = 2000
#: Most values drawn at once while resampling (bounds the memory of a large ``n_boot``).
_CHUNK = 1 << 20
#: Columns :func:`summarize_runs` adds; an axis must not be named like one of them.
_ID_COLUMNS = ("world", "method")
_REPORT_FILES = ("report.csv", "report.md")
#: What a folder may hold for :func:`write_report` to replace it: what it writes.
_REPORT_SUFFIXES = (".csv", ".md", ".png", ".svg", ".pdf")

_MISSING = "–"


def _pandas() -> Any:
    try:
        return importlib.import_module("pandas")
    except ImportError as exc:
        raise ImportError(
            "asf.experiments.report needs pandas: pip install 'asf-marl[data]' "
            "(or: pip install pandas)"
        ) from exc


#: Per metric: (axis label, title, table header); ``{last}`` is the number of final trials.
_LABELS = {
    "final_steps": (
        "final steps (mean of the last {last} trials)",
        "final steps (last {last} trials)",
        "final steps (last {last})",
    ),
    "final_return": (
        "final return (mean of the last {last} trials)",
        "final return (last {last} trials)",
        "final return (last {last})",
    ),
    "first_expansion": (
        "first-expansion trial (runs that expanded)",
        "first-expansion trial",
        "first expansion (n)",
    ),
    "expansion_rate": ("expansion rate (fraction of runs)", "expansion rate", "expansion rate"),
    "greedy_success": (
        "greedy success rate (fraction of runs)",
        "greedy success rate",
        "greedy success",
    ),
    "q_entries": ("Q entries per agent at the end", "Q entries per agent", "Q entries"),
}


def _labels(metric: str, last: int) -> str:
    return _LABELS[metric][0].format(last=last)


def _title_label(metric: str, last: int) -> str:
    return _LABELS[metric][1].format(last=last)


def _short_label(metric: str, last: int) -> str:
    return _LABELS[metric][2].format(last=last)


# --- intervals -------------------------------------------------------------------------------


def _check_confidence(confidence: float) -> float:
    c = float(confidence)
    if not 0.0 < c < 1.0:
        raise ValueError(f"confidence must be between 0 and 1 (exclusive), got {confidence!r}")
    return c


def _check_n_boot(n_boot: int) -> int:
    if isinstance(n_boot, bool) or not isinstance(n_boot, (int, np.integer)) or n_boot < 1:
        raise ValueError(f"n_boot (bootstrap resamples) must be an integer >= 1, got {n_boot!r}")
    return int(n_boot)


def _check_last(last: int) -> int:
    if isinstance(last, bool) or not isinstance(last, (int, np.integer)) or last < 1:
        raise ValueError(f"last (final trials averaged) must be an integer >= 1, got {last!r}")
    return int(last)


def bootstrap_ci(
    values: Iterable[float],
    *,
    confidence: float = CONFIDENCE,
    n_boot: int = N_BOOT,
    rng: np.random.Generator | int | None = 0,
) -> tuple[float, float, float]:
    """The mean of ``values`` and its percentile bootstrap confidence interval.

    Parameters
    ----------
    values : iterable of float
        One value per run; ``NaN`` values are left out.
    confidence : float, default 0.95
        The interval's level, in (0, 1).
    n_boot : int, default 2000
        Resamples (each of as many values as there are, drawn with replacement).
    rng : numpy.random.Generator or int, default 0
        The Generator to draw from (it advances), or a seed for
        :func:`numpy.random.default_rng`.

    Returns
    -------
    (mean, lo, hi) : tuple of float
        ``lo`` and ``hi`` are the ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` quantiles
        (linear interpolation) of the resampled means, kept within the values and widened to
        the mean if rounding put it outside. No values: three ``NaN``. One value: that value
        and ``NaN`` bounds. Values that are all equal: that value three times (nothing is drawn
        from ``rng`` then).

    Raises
    ------
    ValueError
        If ``confidence`` is not in (0, 1) or ``n_boot`` is not an integer >= 1.

    Examples
    --------
    >>> mean, lo, hi = bootstrap_ci([10.0, 12.0, 11.0, 13.0, 9.0], rng=0)
    >>> mean, lo <= mean <= hi
    (11.0, True)
    >>> bootstrap_ci([3.5, 3.5, 3.5])
    (3.5, 3.5, 3.5)
    >>> bootstrap_ci([7.0])
    (7.0, nan, nan)
    """
    c = _check_confidence(confidence)
    k = _check_n_boot(n_boot)
    x = np.asarray(list(values) if not isinstance(values, np.ndarray) else values, dtype=float)
    x = x[~np.isnan(x)]
    n = len(x)
    if n == 0:
        return math.nan, math.nan, math.nan
    if n > 1 and bool((x == x[0]).all()):
        v = float(x[0])
        return v, v, v
    mean = float(x.mean())
    if n == 1:
        return mean, math.nan, math.nan
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    means = np.empty(k)
    chunk = max(1, _CHUNK // n)
    for start in range(0, k, chunk):
        size = min(chunk, k - start)
        means[start : start + size] = x[gen.integers(0, n, size=(size, n))].mean(axis=1)
    lo, hi = np.quantile(means, [(1.0 - c) / 2.0, (1.0 + c) / 2.0])
    # Rounding may put a resampled mean a hair outside the values, or the mean outside the
    # quantiles: the bounds stay within the values and the interval holds the mean.
    lo, hi = max(float(lo), float(x.min())), min(float(hi), float(x.max()))
    return mean, min(lo, mean), max(hi, mean)


def wilson_interval(
    successes: int, n: int, *, confidence: float = CONFIDENCE
) -> tuple[float, float, float]:
    """The fraction ``successes / n`` and its Wilson score confidence interval.

    Returns
    -------
    (rate, lo, hi) : tuple of float
        Three ``NaN`` if ``n`` is 0. ``lo`` is exactly 0 when ``successes`` is 0 and ``hi``
        exactly 1 when it is ``n``.

    Raises
    ------
    ValueError
        If ``confidence`` is not in (0, 1), or not ``0 <= successes <= n``.

    Examples
    --------
    >>> rate, lo, hi = wilson_interval(18, 25)
    >>> f"{rate:.2f} [{lo:.2f}, {hi:.2f}]"
    '0.72 [0.52, 0.86]'
    >>> wilson_interval(0, 5)[:2]
    (0.0, 0.0)
    """
    c = _check_confidence(confidence)
    k, m = int(successes), int(n)
    if not 0 <= k <= m:
        raise ValueError(f"need 0 <= successes <= n, got {successes} of {n}")
    if m == 0:
        return math.nan, math.nan, math.nan
    z = statistics.NormalDist().inv_cdf((1.0 + c) / 2.0)
    p = k / m
    denom = 1.0 + z * z / m
    centre = (p + z * z / (2 * m)) / denom
    half = z * math.sqrt(p * (1.0 - p) / m + z * z / (4 * m * m)) / denom
    lo = 0.0 if k == 0 else max(0.0, min(p, centre - half))
    hi = 1.0 if k == m else min(1.0, max(p, centre + half))
    return p, lo, hi


# --- the tables ------------------------------------------------------------------------------


def _require(df: Any, columns: Iterable[str], what: str) -> None:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ValueError(
            f"the {what} table lacks the column(s) {', '.join(missing)} "
            "(asf.experiments.load / runs_table give them)"
        )


def _axis_columns(runs: Any, axes: Sequence[str] | None) -> tuple[str, ...]:
    """The axis columns: given, or (a sweep's table) the columns after ``config``."""
    if axes is None:
        cols = list(runs.columns)
        found = cols[cols.index("config") + 1 :] if "config" in cols else []
    else:
        if isinstance(axes, str):
            axes = [axes]
        found = list(dict.fromkeys(axes))
        _require(runs, found, "runs")
    out = tuple(a for a in found if a not in _ID_COLUMNS)
    taken = {"n_runs", "config", "run", *(f"{m}_{s}" for m in METRICS for s in _STATS)}
    clash = [a for a in out if a in taken]
    if clash:
        raise ValueError(f"an axis cannot be named {', '.join(clash)} (a column of the report)")
    return out


_STATS = ("n", "mean", "lo", "hi")


def _key(runs: Any, axes: Sequence[str]) -> list[str]:
    """What identifies a configuration: ``config`` (a sweep), else world, method and the axes."""
    return ["config"] if "config" in runs.columns else [*_ID_COLUMNS, *axes]


def _describe(row: Mapping[str, Any], key: Sequence[str]) -> str:
    return ", ".join(f"{k} {row[k]}" for k in key)


def run_metrics(
    trials: DataFrame,
    runs: DataFrame,
    axes: Sequence[str] | None = None,
    *,
    last: int = LAST,
) -> DataFrame:
    """One row per run: the values each run contributes to a report.

    A configuration is one value of ``config`` when the tables have that column (a sweep: its
    hash), and otherwise one (world, method, axis values) combination (a results folder: one
    file).

    Parameters
    ----------
    trials : pandas.DataFrame
        One row per run and trial, as :func:`~asf.experiments.load` gives it (used: the
        configuration's columns, ``run``, ``trial``, ``steps``, ``return``).
    runs : pandas.DataFrame
        One row per run, as :func:`~asf.experiments.runs_table` gives it (used: the
        configuration's columns, ``run``, ``seed``, ``first_expansion``, ``greedy_success``,
        ``q_entries``).
    axes : sequence of str, optional
        The columns of the parameters that vary between configurations. Default: with a
        ``config`` column (a sweep), every column after it; without, none.
    last : int, default 20
        Final trials averaged.

    Returns
    -------
    pandas.DataFrame
        ``world``, ``method``, the axes, ``config`` (if given), ``run``, ``seed``, then
        ``final_steps``, ``final_return`` (float64, ``NaN`` without trials or returns),
        ``first_expansion`` (float64, ``NaN`` if the run did not expand), ``expanded`` (bool),
        ``greedy_success`` (float64: 1.0, 0.0 or ``NaN``), ``q_entries`` (float64) and
        ``trials_averaged`` (int64); rows in the order of ``runs``. ``attrs`` holds ``axes`` and
        ``last``.

    Raises
    ------
    ValueError
        If a table lacks a column, has no rows, holds a run twice (two results files of one world
        and method: give a ``config`` column or report them separately), or ``trials`` holds runs
        ``runs`` does not.
    """
    pd = _pandas()
    n_last = _check_last(last)
    ax = _axis_columns(runs, axes)
    key = _key(runs, ax)
    _require(runs, [*_ID_COLUMNS, *key, "run", "first_expansion", "greedy_success", "q_entries"],
             "runs")  # fmt: skip
    _require(trials, [*key, "run", "trial", "steps", "return"], "trials")
    if len(runs) == 0:
        raise ValueError("no runs to report (the runs table is empty)")
    ids = [*key, "run"]
    dup = runs.duplicated(ids)
    if bool(dup.any()):
        row = runs[dup].iloc[0]
        raise ValueError(
            f"the runs table holds run {row['run']} of {_describe(row, key)} more than once: "
            "in a results folder a configuration is one (world, method) file; report such files "
            "separately, or give the tables a config column"
        )
    t = trials[[*ids, "trial", "steps", "return"]]
    if len(t):
        top = t.groupby(ids, sort=False, dropna=False)["trial"].transform("max")
        t = t[t["trial"] > top - n_last]
    g = t.groupby(ids, sort=False, dropna=False)
    per_trial = pd.DataFrame(
        {
            "final_steps": g["steps"].mean().astype("float64"),
            "final_return": g["return"].mean().astype("float64"),
            "trials_averaged": g["trial"].size().astype("int64"),
        }
    ).reset_index()
    base_cols = [c for c in [*_ID_COLUMNS, *ax, *key] if c != "config"]
    base_cols = list(dict.fromkeys(base_cols))
    if "config" in key:
        base_cols.append("config")
    cols = [*base_cols, "run"] + (["seed"] if "seed" in runs.columns and "seed" not in ax else [])
    out = runs[cols].reset_index(drop=True)
    merged = out[ids].merge(per_trial, on=ids, how="left", validate="one_to_one", indicator=True)
    if len(per_trial) and len(merged.query("_merge == 'both'")) < len(per_trial):
        raise ValueError("the trials table holds runs that the runs table does not")
    out["final_steps"] = merged["final_steps"].to_numpy(dtype=float, na_value=np.nan)
    out["final_return"] = merged["final_return"].to_numpy(dtype=float, na_value=np.nan)
    first = pd.array(runs["first_expansion"], dtype="Float64")
    out["first_expansion"] = first.to_numpy(dtype=float, na_value=np.nan)
    out["expanded"] = ~np.isnan(out["first_expansion"].to_numpy())
    greedy = pd.array(runs["greedy_success"], dtype="boolean").astype("Float64")
    out["greedy_success"] = greedy.to_numpy(dtype=float, na_value=np.nan)
    out["q_entries"] = pd.array(runs["q_entries"], dtype="Float64").to_numpy(
        dtype=float, na_value=np.nan
    )
    averaged = merged["trials_averaged"].astype("Float64").fillna(0)
    out["trials_averaged"] = averaged.to_numpy(dtype="int64")
    out.attrs = {"axes": list(ax), "last": n_last}
    return out


def summarize_runs(
    trials: DataFrame,
    runs: DataFrame,
    axes: Sequence[str] | None = None,
    *,
    last: int = LAST,
    confidence: float = CONFIDENCE,
    n_boot: int = N_BOOT,
    seed: int | np.random.Generator = 0,
) -> DataFrame:
    """One row per configuration: its runs and the mean and interval of every metric.

    Parameters
    ----------
    trials, runs, axes, last
        As for :func:`run_metrics`.
    confidence : float, default 0.95
        The intervals' level.
    n_boot : int, default 2000
        Bootstrap resamples per interval.
    seed : int or numpy.random.Generator, default 0
        Seed of the one Generator (:func:`numpy.random.default_rng`) all resampling draws from,
        or that Generator.

    Returns
    -------
    pandas.DataFrame
        Columns ``world``, ``method``, the axes, ``config`` (a sweep), ``n_runs``, then for each
        metric of :data:`METRICS` ``<metric>_n`` (runs that have a value: for
        ``first_expansion`` the runs that expanded), ``<metric>_mean``, ``<metric>_lo``,
        ``<metric>_hi``; rows in the order the configurations first appear in ``runs``.
        ``attrs`` holds ``axes``, ``last``, ``confidence``, ``n_boot`` and ``seed``.

    Raises
    ------
    ValueError
        As :func:`run_metrics`, and for a ``confidence`` outside (0, 1) or an ``n_boot`` < 1.

    Examples
    --------
    >>> import pandas as pd
    >>> trials = pd.DataFrame({"config": ["h1"] * 4 + ["h2"] * 4, "world": "b",
    ...                        "method": "asf", "run": [0, 0, 1, 1] * 2, "trial": [1, 2] * 4,
    ...                        "steps": [30, 10, 40, 12, 30, 20, 50, 22], "return": -1.0})
    >>> runs = pd.DataFrame({"world": "b", "method": "asf", "run": [0, 1, 0, 1],
    ...                      "first_expansion": pd.array([5, None, 3, 4], dtype="Int64"),
    ...                      "q_entries": 100.0, "greedy_success": True,
    ...                      "config": ["h1", "h1", "h2", "h2"], "w": [128, 128, 256, 256]})
    >>> table = summarize_runs(trials, runs, last=1)
    >>> table["w"].tolist(), table["n_runs"].tolist(), table["final_steps_mean"].tolist()
    ([128, 256], [2, 2], [11.0, 21.0])
    >>> table["first_expansion_n"].tolist(), table["first_expansion_mean"].tolist()
    ([1, 2], [5.0, 3.5])
    """
    _check_confidence(confidence)
    _check_n_boot(n_boot)
    per_run = run_metrics(trials, runs, axes, last=last)
    return _summarize(per_run, confidence=confidence, n_boot=n_boot, seed=seed)


def _summarize(
    per_run: Any, *, confidence: float, n_boot: int, seed: int | np.random.Generator
) -> Any:
    """:func:`summarize_runs` of :func:`run_metrics`'s table."""
    pd = _pandas()
    c = _check_confidence(confidence)
    k = _check_n_boot(n_boot)
    ax = tuple(per_run.attrs["axes"])
    key = _key(per_run, ax)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    id_cols = list(dict.fromkeys([*_ID_COLUMNS, *ax, *(["config"] if "config" in key else [])]))
    firsts = per_run.drop_duplicates(key)[id_cols].reset_index(drop=True)
    stats: dict[str, list[Any]] = {"n_runs": []}
    for m in METRICS:
        for s in _STATS:
            stats[f"{m}_{s}"] = []
    for _name, g in per_run.groupby(key, sort=False, dropna=False):
        stats["n_runs"].append(len(g))
        for m in METRICS:
            if m == "expansion_rate":
                n = len(g)
                est = wilson_interval(int(g["expanded"].sum()), n, confidence=c)
            elif m == "greedy_success":
                v = g["greedy_success"].to_numpy(dtype=float)
                v = v[~np.isnan(v)]
                n = len(v)
                est = wilson_interval(int(v.sum()), n, confidence=c)
            else:
                v = g[m].to_numpy(dtype=float)
                v = v[~np.isnan(v)]
                n = len(v)
                est = bootstrap_ci(v, confidence=c, n_boot=k, rng=rng)
            stats[f"{m}_n"].append(n)
            for s, value in zip(_STATS[1:], est, strict=True):
                stats[f"{m}_{s}"].append(value)
    table = pd.concat(
        [
            firsts,
            pd.DataFrame(
                {
                    col: pd.Series(
                        vals, dtype="int64" if col == "n_runs" or col.endswith("_n") else "float64"
                    )
                    for col, vals in stats.items()
                }
            ),
        ],
        axis=1,
    )
    table.attrs = {
        "axes": list(ax),
        "last": per_run.attrs["last"],
        "confidence": c,
        "n_boot": k,
        "seed": None if isinstance(seed, np.random.Generator) else int(seed),
    }
    return table


# --- levels of an axis -----------------------------------------------------------------------


def _is_missing(value: Any) -> bool:
    """None, NaN, ``pandas.NA`` or ``NaT``."""
    if value is None or type(value).__name__ in ("NAType", "NaTType"):
        return True
    return isinstance(value, float) and math.isnan(value)


def _level(value: Any) -> Any:
    """A hashable form of an axis value (missing: None)."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value, sort_keys=True, default=str)
    if _is_missing(value):
        return None
    return value


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _show(v: Any) -> str:
    if v is None:
        return _MISSING
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


@attrs.frozen
class _Levels:
    """The levels of one axis, in order: by value if all are numbers, else as they appear."""

    values: tuple[Any, ...]
    numeric: bool

    @classmethod
    def of(cls, column: Iterable[Any]) -> _Levels:
        seen = list(dict.fromkeys(_level(v) for v in column))
        if seen and all(_is_number(v) for v in seen):
            return cls(tuple(sorted(seen)), True)
        return cls(tuple(seen), False)

    def index(self, value: Any) -> int:
        return self.values.index(_level(value))

    def position(self, value: Any) -> float:
        v = _level(value)
        return float(v) if self.numeric else float(self.values.index(v))

    @property
    def positions(self) -> list[float]:
        return [float(v) for v in self.values] if self.numeric else list(range(len(self.values)))

    @property
    def labels(self) -> list[str]:
        return [_show(v) for v in self.values]


def _combos(table: Any) -> list[tuple[str, str]]:
    return list(dict.fromkeys(zip(table["world"], table["method"], strict=True)))


def _combo_rows(table: Any, combo: tuple[str, str]) -> Any:
    return table[(table["world"] == combo[0]) & (table["method"] == combo[1])]


def _combo_label(combo: tuple[str, str], combos: Sequence[tuple[str, str]]) -> str:
    worlds = {w for w, _m in combos}
    methods = {m for _w, m in combos}
    if len(worlds) == 1:
        return combo[1]
    if len(methods) == 1:
        return f"world {combo[0]}"
    return f"{combo[0]} / {combo[1]}"


def _scope(combos: Sequence[tuple[str, str]]) -> str:
    """What is common to all ``combos``, for a title (``world b``, ``asf``)."""
    worlds = list(dict.fromkeys(w for w, _m in combos))
    methods = list(dict.fromkeys(m for _w, m in combos))
    parts = []
    if len(worlds) == 1:
        parts.append(f"world {worlds[0]}")
    if len(methods) == 1:
        parts.append(methods[0])
    return ", ".join(parts)


def _varying(rows: Any, axes: Sequence[str]) -> list[str]:
    return [a for a in axes if len({_level(v) for v in rows[a]}) > 1]


# --- figures ---------------------------------------------------------------------------------


def _check_metric(table: Any, metric: str) -> None:
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; the metrics are {', '.join(METRICS)}")
    _require(table, [*_ID_COLUMNS, *(f"{metric}_{s}" for s in _STATS)], "report")


def _interval_name(table: Any, metric: str, *, short: bool = False) -> str:
    c = table.attrs.get("confidence", CONFIDENCE)
    how = "Wilson" if metric in RATES else ("bootstrap" if short else "bootstrap over runs")
    return f"{100 * c:g} % interval ({how})"


def _arr(rows: Any, col: str) -> np.ndarray:
    return np.asarray(rows[col].to_numpy(dtype=float, na_value=np.nan), dtype=float)


def _rate_limits(ax: Any, metric: str) -> None:
    if metric in RATES:
        ax.set_ylim(-0.04, 1.04)


def line_figure(
    table: DataFrame,
    metric: str,
    axis: str,
    path: str | os.PathLike[str] | None = None,
    *,
    ax: Any = None,
) -> Any:
    """A metric against one axis: one line per (world, method), a band for the interval.

    Each (world, method) of ``table`` gets its own colour, line style and marker (the compare
    figure's, so that it reads in greyscale too). A (world, method) whose single row has no value
    for ``axis`` (a method without that parameter) is drawn flat across the figure as a
    reference, with its own style (its marker at both ends only). A numeric axis is drawn to
    scale (logarithmic when its values are positive and span a factor of 20 or more); any other
    axis has its values evenly spaced, in the order they first appear in ``table``.

    The artists carry ids (``Artist.get_gid()``): ``"mean:<world>/<method>"`` for the lines,
    ``"ci:<world>/<method>"`` for the bands, ``"reference:<world>/<method>"`` for the reference
    lines.

    Parameters
    ----------
    table : pandas.DataFrame
        :func:`summarize_runs`'s table, or rows of it; within each (world, method), ``axis``
        must tell the rows apart.
    metric : str
        One of :data:`METRICS`.
    axis : str
        A column of ``table``.
    path : path-like, optional
        Also save the figure there; the suffix (``.png``, ``.svg`` or ``.pdf``) names the format.
    ax : matplotlib Axes, optional
        Draw into these Axes instead of creating a figure.

    Returns
    -------
    matplotlib.figure.Figure
        The new figure, or the figure of ``ax``.

    Raises
    ------
    ValueError
        If ``metric`` is unknown, ``axis`` not a column, two rows of one (world, method) share a
        value of ``axis``, or ``path``'s suffix is not a figure format (all checked before
        anything is drawn).
    """
    from asf.experiments import plots

    _check_metric(table, metric)
    _require(table, [axis], "report")
    if path is not None:
        plots._format_of(path)
    combos = _combos(table)
    lines: list[tuple[tuple[str, str], Any]] = []
    refs: list[tuple[tuple[str, str], Any]] = []
    for combo in combos:
        rows = _combo_rows(table, combo)
        found = [_level(v) for v in rows[axis]]
        if all(v is None for v in found):
            if len(rows) > 1:
                raise ValueError(
                    f"line_figure: world {combo[0]}, method {combo[1]} has {len(rows)} rows "
                    f"without a value of {axis}; filter the table so that only {axis} varies"
                )
            refs.append((combo, rows))
            continue
        if len(set(found)) != len(found):
            raise ValueError(
                f"line_figure: world {combo[0]}, method {combo[1]} has several rows with the "
                f"same {axis}; filter the table so that only {axis} varies"
            )
        lines.append((combo, rows))
    given = None if ax is None else plots._given_axes(ax, 1, "line_figure has one panel")
    plots.require_matplotlib()
    import matplotlib
    from matplotlib.patches import Patch

    levels = _Levels.of(v for _c, rows in lines for v in rows[axis])
    last = int(table.attrs.get("last", LAST))
    with matplotlib.rc_context(plots._RC):
        if given is None:
            n_rows = -(-(len(lines) + len(refs) + 1) // 3)
            fig = plots._figure(plots.PAGE_WIDTH * 0.75, 3.2 + 0.2 * n_rows)
            ax = fig.subplots()
        else:
            ax, fig = given[0][0], given[1]
        xs = levels.positions
        for i, (combo, rows) in enumerate([*lines, *refs]):
            style = plots._method_style(i)
            gid = f"{combo[0]}/{combo[1]}"
            label = _combo_label(combo, combos)
            mean = _arr(rows, f"{metric}_mean")
            lo, hi = _arr(rows, f"{metric}_lo"), _arr(rows, f"{metric}_hi")
            if i >= len(lines):
                x = np.asarray(xs if xs else [0.0], dtype=float)
                ax.plot(
                    x,
                    np.full(len(x), mean[0]),
                    lw=1.1,
                    ms=4,
                    alpha=0.9,
                    markevery=[0, len(x) - 1],
                    label=f"{label} (no {axis})",
                    gid=f"reference:{gid}",
                    **style,
                )
                if not math.isnan(lo[0]):
                    ax.fill_between(
                        x, lo[0], hi[0], color=style["color"], alpha=0.08, lw=0, gid=f"ci:{gid}"
                    )
                continue
            x = np.array([levels.position(v) for v in rows[axis]], dtype=float)
            order = np.argsort(x, kind="stable")
            x, mean, lo, hi = x[order], mean[order], lo[order], hi[order]
            ax.fill_between(x, lo, hi, color=style["color"], alpha=0.18, lw=0, gid=f"ci:{gid}")
            ax.plot(x, mean, lw=1.4, ms=5, label=label, gid=f"mean:{gid}", **style)
        if levels.numeric and xs and min(xs) > 0 and max(xs) >= 20 * min(xs):
            ax.set_xscale("log")
            from matplotlib.ticker import NullLocator

            ax.xaxis.set_minor_locator(NullLocator())
        if xs:
            ax.set_xticks(xs, levels.labels)
        ax.set_xlabel(axis)
        ax.set_ylabel(_labels(metric, last))
        _rate_limits(ax, metric)
        ax.grid(True, alpha=0.3)
        scope = _scope(combos)
        title = f"{_title_label(metric, last)} against {axis}"
        ax.set_title(title + (f", {scope}" if scope else ""))
        handles, _ = ax.get_legend_handles_labels()
        handles.append(Patch(color="0.5", alpha=0.3, lw=0, label=_interval_name(table, metric)))
        if given is None:
            fig.legend(
                handles=handles,
                loc="outside lower center",
                ncol=min(3, len(handles)),
                frameon=False,
                handlelength=2.6,
            )
        else:
            ax.legend(
                handles=handles,
                loc="upper left",
                bbox_to_anchor=(1.02, 1),
                frameon=False,
                handlelength=2.6,
            )
        return plots._finish(fig, path)


def heatmap_figure(
    table: DataFrame,
    metric: str,
    axes: Sequence[str],
    path: str | os.PathLike[str] | None = None,
    *,
    ax: Any = None,
) -> Any:
    """A metric over two axes: an annotated heatmap per (world, method).

    The first axis runs along the columns, the second along the rows; each cell shows the mean
    and, when the grid is small enough (at most 6 × 8 cells), the interval below it; a cell the
    table has no row for is left pale and marked ``–``. The colour scale (``cividis``, whose
    lightness grows steadily, so that it reads in greyscale) is shared by the panels; the text
    is black on light cells and white on dark ones.

    The images carry the id ``"heatmap:<world>/<method>"`` (``Artist.get_gid()``), the cells'
    texts ``"cell:<world>/<method>"``.

    Parameters
    ----------
    table : pandas.DataFrame
        :func:`summarize_runs`'s table, or rows of it; within each (world, method), the two axes
        must tell the rows apart.
    metric : str
        One of :data:`METRICS`.
    axes : (str, str)
        Two columns of ``table``.
    path : path-like, optional
        Also save the figure there; the suffix names the format.
    ax : sequence of matplotlib Axes, optional
        One Axes per (world, method), in the order they appear in ``table``: draw into them
        instead of creating a figure.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        If ``metric`` is unknown, ``axes`` not two columns, two rows of one (world, method) share
        their values of both, ``ax`` is not one Axes per (world, method), or ``path``'s suffix is
        not a figure format (all checked before anything is drawn).
    """
    from asf.experiments import plots

    _check_metric(table, metric)
    pair = [axes] if isinstance(axes, str) else list(axes)
    if len(pair) != 2 or pair[0] == pair[1]:
        raise ValueError(f"heatmap_figure needs two different axes, got {pair!r}")
    xa, ya = pair
    _require(table, pair, "report")
    if path is not None:
        plots._format_of(path)
    combos = _combos(table)
    for combo in combos:
        rows = _combo_rows(table, combo)
        cells = list(zip(map(_level, rows[xa]), map(_level, rows[ya]), strict=True))
        if len(set(cells)) != len(cells):
            raise ValueError(
                f"heatmap_figure: world {combo[0]}, method {combo[1]} has several rows with the "
                f"same {xa} and {ya}; filter the table so that only these two vary"
            )
    given = None
    if ax is not None:
        given = plots._given_axes(ax, len(combos), f"heatmap_figure draws {len(combos)} panels")
    plots.require_matplotlib()
    import matplotlib
    from matplotlib.colors import Normalize

    xl, yl = _Levels.of(table[xa]), _Levels.of(table[ya])
    nx, ny = len(xl.values), len(yl.values)
    means = _arr(table, f"{metric}_mean")
    finite = means[np.isfinite(means)]
    if metric in RATES:
        vmin, vmax = 0.0, 1.0
    elif len(finite):
        vmin, vmax = float(finite.min()), float(finite.max())
    else:
        vmin, vmax = 0.0, 1.0
    if vmin == vmax:
        vmin, vmax = vmin - 0.5, vmax + 0.5
    norm = Normalize(vmin=vmin, vmax=vmax)
    cmap = matplotlib.colormaps["cividis"].with_extremes(bad="0.93")
    show_ci = nx <= 6 and ny <= 8
    last = int(table.attrs.get("last", LAST))
    n = len(combos)
    with matplotlib.rc_context(plots._RC):
        if given is None:
            cols = min(n, 3)
            nrows = -(-n // cols)
            width = min(plots.PAGE_WIDTH, max(3.2, 0.9 + cols * (0.6 + 0.75 * nx)))
            fig = plots._figure(width, 0.8 + nrows * (0.9 + 0.45 * ny))
            panels = list(fig.subplots(nrows, cols, squeeze=False).flat)
            for extra in panels[n:]:
                extra.set_visible(False)
            panels = panels[:n]
        else:
            panels, fig = given
        image = None
        fontsize = 7.0 if nx <= 4 else 6.0
        for a, combo in zip(panels, combos, strict=True):
            rows = _combo_rows(table, combo)
            grid = np.full((ny, nx), np.nan)
            text: dict[tuple[int, int], str] = {}
            for _i, row in rows.iterrows():
                j, i = xl.index(row[xa]), yl.index(row[ya])
                grid[i, j] = row[f"{metric}_mean"]
                text[i, j] = _cell_text(row, metric, show_ci)
            gid = f"{combo[0]}/{combo[1]}"
            image = a.imshow(
                np.ma.masked_invalid(grid),
                cmap=cmap,
                norm=norm,
                aspect="auto",
                origin="lower",
                interpolation="nearest",
                gid=f"heatmap:{gid}",
            )
            for i in range(ny):
                for j in range(nx):
                    v = grid[i, j]
                    label = text.get((i, j), _MISSING) if not math.isnan(v) else _MISSING
                    dark = not math.isnan(v) and norm(v) < 0.5
                    a.text(
                        j,
                        i,
                        label,
                        ha="center",
                        va="center",
                        fontsize=fontsize,
                        color="white" if dark else "black",
                        gid=f"cell:{gid}",
                    )
            a.set_xticks(range(nx), xl.labels)
            a.set_yticks(range(ny), yl.labels)
            a.set_xlabel(xa)
            a.set_ylabel(ya)
            a.set_title(f"{combo[0]} / {combo[1]}")
        assert image is not None
        bar = fig.colorbar(image, ax=panels, shrink=0.9)
        bar.set_label(_labels(metric, last))
        if given is None:
            fig.suptitle(
                f"{_title_label(metric, last)}; cells: mean "
                f"[{_interval_name(table, metric, short=True)}]"
            )
        return plots._finish(fig, path)


def _cell_text(row: Mapping[str, Any], metric: str, show_ci: bool) -> str:
    mean, lo, hi = (float(row[f"{metric}_{s}"]) for s in ("mean", "lo", "hi"))
    d = _decimals(mean, lo, hi, rate=metric in RATES)
    out = f"{mean:.{d}f}"
    if show_ci and not math.isnan(lo):
        out += f"\n[{lo:.{d}f}, {hi:.{d}f}]"
    return out


def interval_figure(
    table: DataFrame,
    metric: str,
    path: str | os.PathLike[str] | None = None,
    *,
    ax: Any = None,
) -> Any:
    """A metric for every configuration: its mean as a marker, its interval as a bar.

    One row per row of ``table``, from the top in the order of the table, labelled with its
    world, method and axis values; each (world, method) has the marker and colour of its line in
    :func:`line_figure`. The markers carry the id ``"interval:<row number>"``.

    Parameters
    ----------
    table : pandas.DataFrame
        :func:`summarize_runs`'s table, or rows of it.
    metric : str
        One of :data:`METRICS`.
    path : path-like, optional
        Also save the figure there; the suffix names the format.
    ax : matplotlib Axes, optional
        Draw into these Axes instead of creating a figure.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        If ``metric`` is unknown or ``path``'s suffix is not a figure format.
    """
    from asf.experiments import plots

    _check_metric(table, metric)
    if path is not None:
        plots._format_of(path)
    given = None if ax is None else plots._given_axes(ax, 1, "interval_figure has one panel")
    plots.require_matplotlib()
    import matplotlib

    combos = _combos(table)
    ax_cols = [a for a in table.attrs.get("axes", []) if a in table.columns]
    last = int(table.attrs.get("last", LAST))
    n = len(table)
    with matplotlib.rc_context(plots._RC):
        if given is None:
            fig = plots._figure(plots.PAGE_WIDTH * 0.75, 1.2 + 0.28 * n)
            ax = fig.subplots()
        else:
            ax, fig = given[0][0], given[1]
        labels = []
        for r, (_i, row) in enumerate(table.iterrows()):
            combo = (row["world"], row["method"])
            style = plots._method_style(combos.index(combo))
            y = n - 1 - r
            mean, lo, hi = (float(row[f"{metric}_{s}"]) for s in ("mean", "lo", "hi"))
            if not math.isnan(lo):
                ax.plot([lo, hi], [y, y], color=style["color"], lw=1.6, solid_capstyle="butt")
            if not math.isnan(mean):
                ax.plot(
                    [mean],
                    [y],
                    marker=style["marker"],
                    color=style["color"],
                    ms=5,
                    ls="",
                    gid=f"interval:{r}",
                )
            parts = [f"{row['world']} / {row['method']}"]
            parts += [f"{a} {_show(_level(row[a]))}" for a in ax_cols]
            labels.append(", ".join(parts))
        ax.set_yticks(range(n), labels[::-1])
        ax.set_ylim(-0.6, n - 0.4)
        ax.set_xlabel(_labels(metric, last))
        _rate_limits_x(ax, metric)
        ax.grid(True, axis="x", alpha=0.3)
        ax.set_title(
            f"{_title_label(metric, last)}: mean and {_interval_name(table, metric, short=True)}"
        )
        return plots._finish(fig, path)


def _rate_limits_x(ax: Any, metric: str) -> None:
    if metric in RATES:
        ax.set_xlim(-0.04, 1.04)


# --- Markdown --------------------------------------------------------------------------------


def _decimals(
    mean: float, lo: float = math.nan, hi: float = math.nan, *, rate: bool = False
) -> int:
    """Decimals to show: one significant digit of the interval's width (and up to one more, for
    three significant digits of the mean); without an interval, three significant digits."""
    if rate:
        return 2
    if not math.isfinite(mean) or mean == 0:
        d_mean = 1
    else:
        d_mean = min(3, max(0, 2 - math.floor(math.log10(abs(mean)))))
    width = hi - lo
    if not (math.isfinite(width) and width > 0):
        return 0 if math.isfinite(mean) and mean == round(mean) else d_mean
    d_width = min(3, max(0, -math.floor(math.log10(width))))
    return max(d_width, min(d_mean, d_width + 1))


def _format_estimate(row: Mapping[str, Any], metric: str) -> str:
    n = int(row[f"{metric}_n"])
    mean, lo, hi = (float(row[f"{metric}_{s}"]) for s in ("mean", "lo", "hi"))
    if n == 0 or math.isnan(mean):
        return _MISSING
    d = _decimals(mean, lo, hi, rate=metric in RATES)
    out = f"{mean:.{d}f}"
    if not math.isnan(lo):
        out += f" [{lo:.{d}f}, {hi:.{d}f}]"
    if metric in RATES:
        out += f" ({round(mean * n)}/{n})"
    elif n < int(row["n_runs"]):
        out += f" (n = {n})"
    return out


def _md_cell(text: str) -> str:
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def report_markdown(
    table: DataFrame,
    *,
    title: str = "Report",
    source: str = "",
    figures: Sequence[tuple[str, str]] = (),
    notes: Sequence[str] = (),
) -> str:
    """``report.md``: what was computed, the table, the figures and the notes.

    Parameters
    ----------
    table : pandas.DataFrame
        :func:`summarize_runs`'s table.
    title : str
        The first heading.
    source : str
        What was read (a folder), named under the title.
    figures : sequence of (str, str)
        ``(file name, caption)`` of the figures to show after the table.
    notes : sequence of str
        Remarks listed at the end.
    """
    attrs_ = table.attrs
    last = int(attrs_.get("last", LAST))
    c = float(attrs_.get("confidence", CONFIDENCE))
    n_boot = attrs_.get("n_boot", N_BOOT)
    seed = attrs_.get("seed")
    ax_cols = [a for a in attrs_.get("axes", []) if a in table.columns]
    n_conf = len(table)
    runs = int(table["n_runs"].sum()) if n_conf else 0
    out = [f"# {title}", ""]
    if source:
        out += [f"From `{source}`: {n_conf} configurations, {runs} runs.", ""]
    seed_text = "" if seed is None else f", seed {seed}"
    out += [
        f"Per configuration, the mean over its runs and a {100 * c:g} % confidence interval, "
        f"written `mean [lo, hi]`. Final steps and final return: each run's mean over its last "
        f"{last} learning trials (the return summed over the agents). First expansion: the trial "
        "of the first expansion, over the runs that expanded (their number in parentheses when "
        "not all did). Expansion rate and greedy success: fractions of runs (the runs in "
        "parentheses); greedy success is every agent reaching its goal in the final greedy trial. "
        "Q entries: per agent at the end, mean over the agents. Means have percentile bootstrap "
        f"intervals over runs ({n_boot} resamples{seed_text}); rates have Wilson score "
        "intervals. A mean over one run has no interval; `–`: no value.",
        "",
    ]
    header = ["world", "method", *ax_cols, "runs", *(_short_label(m, last) for m in METRICS)]
    out.append("| " + " | ".join(_md_cell(h) for h in header) + " |")
    out.append("|" + "|".join(["---"] * (2 + len(ax_cols)) + ["---:"] * (1 + len(METRICS))) + "|")
    for _i, row in table.iterrows():
        cells = [str(row["world"]), str(row["method"])]
        cells += [_show(_level(row[a])) for a in ax_cols]
        cells.append(str(int(row["n_runs"])))
        cells += [_format_estimate(row, m) for m in METRICS]
        out.append("| " + " | ".join(_md_cell(x) for x in cells) + " |")
    out.append("")
    if figures:
        out += ["## Figures", ""]
        for name, caption in figures:
            out += [f"![{caption}]({name})", ""]
    if notes:
        out += ["## Notes", ""]
        out += [f"- {note}" for note in notes]
        out.append("")
    return "\n".join(out).rstrip() + "\n"


# --- the report ------------------------------------------------------------------------------


@attrs.frozen
class ReportFigure:
    """One figure of a report.

    Attributes
    ----------
    kind : str
        ``"line"`` (:func:`line_figure`), ``"heatmap"`` (:func:`heatmap_figure`) or
        ``"interval"`` (:func:`interval_figure`).
    metric : str
        One of :data:`METRICS`.
    axes : tuple of str
        The varying axes it is drawn against (one for a line, two for a heatmap, none).
    combos : tuple of (str, str)
        The (world, method) pairs it shows.
    paths : tuple of pathlib.Path
        The files, one per format (in the report folder; empty if none was written).
    figure : matplotlib.figure.Figure
        The figure itself.
    """

    kind: str
    metric: str
    axes: tuple[str, ...]
    combos: tuple[tuple[str, str], ...]
    paths: tuple[Path, ...]
    figure: Any = attrs.field(repr=False, eq=False)


@attrs.frozen
class Report:
    """What :func:`write_report` computed and wrote.

    Attributes
    ----------
    table : pandas.DataFrame
        :func:`summarize_runs`'s table (``report.csv``).
    out : pathlib.Path
        The report folder.
    csv : pathlib.Path
        ``report.csv``.
    markdown : pathlib.Path
        ``report.md``.
    figures : tuple of ReportFigure
        The figures, in the order of ``report.md``.
    notes : tuple of str
        The remarks at the end of ``report.md`` (runs shorter than ``last``, axes without a
        figure, ...).
    """

    table: Any = attrs.field(eq=False, repr=False)
    out: Path
    csv: Path
    markdown: Path
    figures: tuple[ReportFigure, ...]
    notes: tuple[str, ...]

    @property
    def paths(self) -> list[Path]:
        """Every file written -- ``report.csv``, ``report.md``, then the figures'."""
        return [self.csv, self.markdown, *(p for f in self.figures for p in f.paths)]


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


@attrs.frozen
class _Planned:
    kind: str
    axes: tuple[str, ...]
    combos: tuple[tuple[str, str], ...]
    rows: Any = attrs.field(eq=False)


def _plan(table: Any, axes: Sequence[str], notes: list[str]) -> list[_Planned]:
    """Which figures: by the axes that vary within each (world, method)."""
    combos = _combos(table)
    groups: dict[tuple[str, ...], list[tuple[str, str]]] = {}
    for combo in combos:
        rows = _combo_rows(table, combo)
        vary = tuple(_varying(rows, axes))
        if len(rows) > 1 and not vary:
            notes.append(
                f"world {combo[0]}, method {combo[1]}: {len(rows)} configurations that no "
                "axis tells apart; no figure shows them"
            )
            continue
        if vary:
            cells = list(zip(*(map(_level, rows[a]) for a in vary), strict=True))
            if len(set(cells)) != len(cells):
                notes.append(
                    f"world {combo[0]}, method {combo[1]}: its varying axes "
                    f"({', '.join(vary)}) do not tell its configurations apart; no figure "
                    "shows them"
                )
                continue
        groups.setdefault(vary, []).append(combo)
    plan: list[_Planned] = []
    single = groups.get((), [])
    if set(groups) <= {()}:
        if single:
            plan.append(_Planned("interval", (), tuple(single), table))
        return plan
    for vary, members in groups.items():
        if len(vary) == 1:
            worlds = {w for w, _m in members}
            refs = [c for c in single if c[0] in worlds]
            shown = [*members, *refs]
            mask = np.zeros(len(table), dtype=bool)
            for combo in shown:
                mask |= ((table["world"] == combo[0]) & (table["method"] == combo[1])).to_numpy()
            plan.append(_Planned("line", vary, tuple(shown), table[mask]))
        elif len(vary) == 2:
            mask = np.zeros(len(table), dtype=bool)
            for combo in members:
                mask |= ((table["world"] == combo[0]) & (table["method"] == combo[1])).to_numpy()
            plan.append(_Planned("heatmap", vary, tuple(members), table[mask]))
        elif len(vary) > 2:
            who = "; ".join(f"{w} / {m}" for w, m in members)
            notes.append(
                f"{who}: {len(vary)} axes vary ({', '.join(vary)}); no figure (a line needs one, "
                "a heatmap two: filter the table with summarize_runs and draw line_figure or "
                "heatmap_figure)"
            )
    return plan


def _notes(per_run: Any, table: Any, last: int) -> list[str]:
    notes = []
    short = per_run[per_run["trials_averaged"] < last]
    if len(short):
        fewest = int(short["trials_averaged"].min())
        notes.append(
            f"{_count(len(short), 'run')} with fewer than {last} trials (the fewest: {fewest}): "
            "their final steps and return are the mean of all their trials"
        )
    if "partial" in per_run.columns and bool(per_run["partial"].any()):
        notes.append("some results files are partial (an interrupted command): their runs count")
    quiet = int((table["first_expansion_n"] == 0).sum())
    if quiet:
        notes.append(
            f"{_count(quiet, 'configuration')} had no run that expanded: no first-expansion trial"
        )
    if bool((table["final_return_n"] == 0).any()):
        notes.append("returns are not recorded for some configurations (results format 1)")
    single = int((table["n_runs"] == 1).sum())
    if single:
        notes.append(f"{_count(single, 'configuration')} with one run: no interval for its means")
    return notes


def _count(n: int, what: str) -> str:
    return f"{n} {what}" if n == 1 else f"{n} {what}s"


def _figure_name(planned: _Planned, metric: str) -> str:
    return _safe("-".join([metric, *planned.axes]))


def _load(source: Any) -> tuple[Any, Any, Path | None, str]:
    """(trials, runs, default out, name) of ``source``."""
    if (
        isinstance(source, tuple)
        and len(source) == 2
        and all(hasattr(x, "columns") for x in source)
    ):
        return source[0], source[1], None, "tables"
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        if not path.exists():
            raise FileNotFoundError(
                f"{os.fspath(source)}: no such sweep folder, results folder or results file"
            )
        if path.is_dir():
            if not (path / "store.sqlite").exists() and not any(path.glob("*.json")):
                raise ValueError(
                    f"{os.fspath(source)}: nothing to report: not a sweep folder (no "
                    "store.sqlite) and no results files (*.json) in it"
                )
            default, name = path / "report", path.resolve().name
        else:
            default, name = path.parent / "report", path.stem
    else:
        default, name = None, "results"
    experiments = importlib.import_module("asf.experiments")
    return experiments.load(source), experiments.runs_table(source), default, name


def _check_formats(formats: str | Iterable[str]) -> list[str]:
    from asf.experiments.plots import FORMATS

    items = [formats] if isinstance(formats, str) else list(formats)
    fmts = [str(f).lower().removeprefix(".") for f in items]
    bad = [str(f) for f, g in zip(items, fmts, strict=True) if g not in FORMATS]
    if bad:
        raise ValueError(
            f"unknown figure format {', '.join(repr(b) for b in bad)}; the formats are "
            f"{', '.join(FORMATS)}"
        )
    return list(dict.fromkeys(fmts))


def _check_replaceable(folder: Path, shown: str) -> None:
    """Refuse to replace a folder that holds anything but a report."""
    if not folder.is_dir():
        return
    entries = list(folder.iterdir())
    if not entries:
        return
    foreign = [
        e.name
        for e in entries
        if not (e.is_file() and not e.is_symlink() and e.suffix.lower() in _REPORT_SUFFIXES)
    ]
    if foreign or not any(e.name in _REPORT_FILES for e in entries):
        names = sorted(foreign or (e.name for e in entries))
        more = f", and {len(names) - 3} more" if len(names) > 3 else ""
        raise OutputError(
            f"--out {shown}: holds files asf report did not write ({', '.join(names[:3])}{more});"
            " choose another --out"
        )


def write_report(
    source: Any,
    out: str | os.PathLike[str] | None = None,
    *,
    last: int = LAST,
    confidence: float = CONFIDENCE,
    n_boot: int = N_BOOT,
    seed: int = 0,
    formats: str | Iterable[str] = ("png",),
    axes: Sequence[str] | None = None,
    title: str | None = None,
) -> Report:
    """Write a report of a sweep or of results: ``report.csv``, ``report.md`` and figures.

    Parameters
    ----------
    source : path-like or Results or list or tuple of DataFrame
        A sweep folder, a results folder or file (anything :func:`~asf.experiments.load` reads),
        or the tables ``(trials, runs)`` themselves.
    out : path-like, optional
        The report folder. Default: ``report/`` in the folder (for a file: beside it). Required
        when ``source`` is not a path. It is replaced as a whole; a folder that holds anything
        but a report's files (``*.csv``, ``*.md``, figures, with a ``report.csv`` or
        ``report.md``) is refused, so a sweep or results folder is never replaced.
    last : int, default 20
        Final trials of each run averaged for final steps and return.
    confidence : float, default 0.95
        The intervals' level.
    n_boot : int, default 2000
        Bootstrap resamples per interval.
    seed : int, default 0
        Seed of the resampling's Generator.
    formats : str or iterable of str, default ("png",)
        Figure formats, among :data:`~asf.experiments.FORMATS`; empty: no figure (and no
        matplotlib needed).
    axes : sequence of str, optional
        The axis columns (default: a sweep's, none for results; see :func:`run_metrics`).
    title : str, optional
        The first heading of ``report.md`` (default: ``Report: <folder name>``).

    Returns
    -------
    Report
        The table, the paths written and the figures.

    Raises
    ------
    FileNotFoundError
        If ``source`` does not exist.
    ValueError
        If ``source`` holds nothing to report (an empty folder, no finished run), the tables lack
        columns, a parameter is out of range or a format unknown (the message says which);
        nothing is written then.
    asf.experiments.ResultsFormatError
        If a results file does not follow the format.
    asf.experiments.OutputError, asf.experiments.OutputLockedError
        If ``out`` cannot be a report folder (it holds other files, it cannot be written) or
        another process is writing it.
    asf.experiments.PlotDependencyError
        If figures are asked for and matplotlib is not installed.
    """
    fmts = _check_formats(formats)
    last = _check_last(last)
    _check_confidence(confidence)
    _check_n_boot(n_boot)
    if fmts:
        from asf.experiments.plots import require_matplotlib

        require_matplotlib()
    trials, runs, default, name = _load(source)
    if out is None:
        if default is None:
            raise ValueError("give out, the report folder, when the source is not a path")
        out = default
    if len(runs) == 0:
        raise ValueError(f"{name}: no finished runs to report")
    per_run = run_metrics(trials, runs, axes, last=last)
    table = _summarize(per_run, confidence=confidence, n_boot=n_boot, seed=seed)
    if "partial" in runs.columns:
        per_run["partial"] = runs["partial"].to_numpy(dtype=bool)
    ax_cols = list(table.attrs["axes"])
    notes = _notes(per_run, table, last)
    plan = _plan(table, ax_cols, notes) if fmts else []
    heading = title or f"Report: {name}"
    shown = os.fspath(out)
    with Output(out, force=True) as o:
        _check_replaceable(o.path, shown)
        tmp = o.tmp
        figures: list[ReportFigure] = []
        captions: list[tuple[str, str]] = []
        if fmts:
            from asf.experiments.plots import save_figure

            for planned in plan:
                for metric in METRICS:
                    if not bool(planned.rows[f"{metric}_n"].gt(0).any()):
                        continue
                    fig = _draw(planned, metric)
                    base = _figure_name(planned, metric)
                    written = save_figure(fig, tmp / base, fmts)
                    paths = tuple(o.path / p.name for p in written)
                    figures.append(
                        ReportFigure(planned.kind, metric, planned.axes, planned.combos, paths, fig)
                    )
                    captions.append((paths[0].name, _caption(planned, metric, last)))
        csv = write_text_atomic(tmp / "report.csv", table.to_csv(index=False, lineterminator="\n"))
        md = report_markdown(table, title=heading, source=name, figures=captions, notes=notes)
        markdown = write_text_atomic(tmp / "report.md", md)
        final = o.commit()
    return Report(
        table=table,
        out=final,
        csv=final / csv.name,
        markdown=final / markdown.name,
        figures=tuple(figures),
        notes=tuple(notes),
    )


def _draw(planned: _Planned, metric: str) -> Any:
    if planned.kind == "line":
        return line_figure(planned.rows, metric, planned.axes[0])
    if planned.kind == "heatmap":
        return heatmap_figure(planned.rows, metric, planned.axes)
    return interval_figure(planned.rows, metric)


def _caption(planned: _Planned, metric: str, last: int) -> str:
    what = _labels(metric, last)
    if planned.kind == "line":
        return f"{what} against {planned.axes[0]}, one line per world and method"
    if planned.kind == "heatmap":
        return f"{what} over {planned.axes[0]} × {planned.axes[1]}, per world and method"
    return f"{what} of every configuration"
