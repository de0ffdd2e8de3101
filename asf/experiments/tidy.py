"""Results files as tidy tables (pandas): one row per run and trial, or one row per run.

Needs the ``data`` extra (pandas, imported only when a table is made; without it the functions
raise :class:`ImportError` with the install command).

- :func:`load` — one row per run × learning trial (columns :data:`TRIAL_COLUMNS`, then one
  ``return_<agent>`` column per agent);
- :func:`runs_table` — one row per run (columns :data:`RUN_COLUMNS`);
- :func:`export_csv` — :func:`load`'s table as a CSV file, written atomically;
  :func:`load_csv` reads it back with the same dtypes.

Each takes a results file, a folder (every ``*.json`` in it that is an asf results file, in
order of file name: what ``asf compare`` and ``asf reproduce`` write), an already loaded
:class:`~asf.experiments.Results`, or a list of any of these. Files of format version 1 (such as
``docs/results/``) load too: what they do not record (returns, goals, collisions) is missing
(``NaN`` / ``<NA>``).

The columns of :func:`load`'s table and their dtypes:

============================ =============== ====================================================
column                       dtype           meaning
============================ =============== ====================================================
``world``                    str             the world's name (:attr:`Results.name`: for a layout
                                             file its stem)
``method``                   str             the method's name
``run``                      int64           index of the run, from 0
``seed``                     int64           the run's seed
``trial``                    int64           learning trial, from 1
``steps``                    int64           steps of the trial
``return``                   float64         sum over the agents of their returns (``NaN``:
                                             not recorded, format version 1)
``success``                  boolean         every agent reached its goal (``<NA>``: not
                                             recorded)
``collisions``               Int64           collisions in the trial (``<NA>``: not reported)
``expanded``                 bool            an expansion (kind ``"expand"``) happened in this
                                             trial or before, in this run
``partial``                  bool            the file is partial (an interrupted command)
``return_0``, ``return_1``…  float64         each agent's return; ``NaN`` also for agents a
                                             world with fewer agents does not have
============================ =============== ====================================================

``str`` is pandas' default string dtype (``object`` before pandas 3).

In the CSV file :func:`export_csv` writes, missing values are empty fields and booleans are
``True``/``False``. ``pandas.read_csv`` gives back equal values and dtypes for ``method``,
``run``, ``seed``, ``trial``, ``steps``, ``return``, ``expanded``, ``partial`` and the
``return_<agent>`` columns. The nullable columns come back as ``success``: ``bool``, ``object``
or ``float64`` and ``collisions``: ``int64`` or ``float64`` (depending on what is missing), and
a world or method name that looks like a number or like ``NA`` is parsed as one.
``.astype(CSV_DTYPES)`` of what a plain ``read_csv`` gives restores the table (up to such
names); :func:`load_csv` — ``read_csv`` with these dtypes and only empty fields missing — gives
back the table itself.
"""

from __future__ import annotations

import errno
import importlib
import json
import math
import os
import statistics
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

from asf.experiments.results import FORMAT, Results, ResultsFormatError, RunRecord, read_results
from asf.experiments.results import write_text_atomic as _write_text_atomic

if TYPE_CHECKING:
    #: ``pandas.DataFrame`` (pandas ships no type information of its own).
    DataFrame: TypeAlias = Any

__all__ = [
    "CSV_DTYPES",
    "RUN_COLUMNS",
    "TRIAL_COLUMNS",
    "Source",
    "export_csv",
    "load",
    "load_csv",
    "runs_table",
]

#: Columns of :func:`load`'s table, in order; one ``return_<agent>`` column per agent follows.
TRIAL_COLUMNS = (
    "world",
    "method",
    "run",
    "seed",
    "trial",
    "steps",
    "return",
    "success",
    "collisions",
    "expanded",
    "partial",
)
#: Columns of :func:`runs_table`'s table, in order.
RUN_COLUMNS = (
    "world",
    "method",
    "run",
    "seed",
    "first_expansion",
    "n_expansions",
    "n_contractions",
    "q_entries",
    "greedy_steps",
    "greedy_success",
    "greedy_return",
    "partial",
)
#: dtypes that ``pandas.read_csv`` of an exported table does not infer by itself.
CSV_DTYPES: Mapping[str, str] = {
    "world": "str",
    "method": "str",
    "success": "boolean",
    "collisions": "Int64",
}

_INSTALL = "pip install 'asf-marl[data]' (or: pip install pandas)"

#: A results file or folder, or results already loaded.
Source: TypeAlias = "str | os.PathLike[str] | Results"


def _pandas() -> Any:
    try:
        return importlib.import_module("pandas")
    except ImportError as exc:
        raise ImportError(f"asf.experiments.tidy needs pandas: {_INSTALL}") from exc


# --- finding and reading the files -----------------------------------------------------------


def _read(path: Path, *, skip_other: bool) -> Results | None:
    """The results in ``path``; ``None`` for a file that is not asf results if ``skip_other``.

    Read with :func:`~asf.experiments.read_results`, so with its checks and its errors.
    """
    try:
        return read_results(path)
    except ResultsFormatError as exc:
        if _claims_to_be_results(path):
            raise
        if skip_other:
            return None
        raise ResultsFormatError(
            f'{path}: not an asf results file (it has no "format": "{FORMAT}"): {exc}'
        ) from None


def _claims_to_be_results(path: Path) -> bool:
    """Whether the start of ``path`` says it is an asf results file."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    return f'"format": "{FORMAT}"'.encode() in head


def _collect(source: Source | Iterable[Source]) -> list[Results]:
    """Every results of ``source``, in order (a folder's files in order of name)."""
    return _collect_tagged(source)[0]


def _collect_tagged(
    source: Source | Iterable[Source],
) -> tuple[list[Results], list[dict[str, Any] | None], list[str]]:
    """Every results of ``source``; for those of a sweep folder its ``config`` and axes.

    Returns the results, for each either ``None`` (a results file) or ``{"config": hash,
    axis: value, ...}``, and the axes of every sweep folder met, in order.
    """
    from asf.experiments.store import Store, is_sweep_folder

    items: list[Source]
    if isinstance(source, (str, os.PathLike, Results)):
        items = [source]
    else:
        items = list(source)
        if not items:
            raise ValueError("no results files given (an empty list)")
    out: list[Results] = []
    tags: list[dict[str, Any] | None] = []
    axes: list[str] = []
    for item in items:
        if isinstance(item, Results):
            out.append(item)
            tags.append(None)
            continue
        path = Path(item)
        if path.is_dir() and is_sweep_folder(path):
            with Store.read(path) as store, store.snapshot():
                store_axes = [a for a in store.axes() if a not in TRIAL_COLUMNS]
                found_sweep = store.results()
            if not found_sweep:
                raise ValueError(f"{path}: a sweep folder with no finished run yet")
            axes.extend(a for a in store_axes if a not in axes)
            for stored, cfg in found_sweep:
                out.append(stored)
                tags.append({"config": cfg.hash, **{a: cfg.coords.get(a) for a in store_axes}})
        elif path.is_dir():
            found = [
                res
                for p in sorted(path.glob("*.json"))
                if p.is_file() and (res := _read(p, skip_other=True)) is not None
            ]
            if not found:
                raise ValueError(
                    f'{path}: no asf results files in this folder (*.json with "format": '
                    f'"{FORMAT}") and no sweep store'
                )
            out.extend(found)
            tags.extend([None] * len(found))
        elif path.exists():
            res = _read(path, skip_other=False)
            assert res is not None
            out.append(res)
            tags.append(None)
        else:
            raise FileNotFoundError(errno.ENOENT, "no such results file or folder", str(path))
    return out, tags, axes


def _sweep_columns(
    pd: Any,
    tags: list[dict[str, Any] | None],
    axes: list[str],
    counts: list[int],
) -> dict[str, Any]:
    """The ``config`` and axis columns (``counts[i]`` rows for results ``i``); {} if no sweep."""
    if not any(t is not None for t in tags):
        return {}
    out: dict[str, Any] = {}
    for name in ["config", *axes]:
        values: list[Any] = []
        for tag, n in zip(tags, counts, strict=True):
            values.extend([None if tag is None else tag.get(name)] * n)
        out[name] = _axis_column(pd, values, str if name == "config" else None)
    return out


def _axis_column(pd: Any, values: list[Any], dtype: Any) -> Any:
    """An axis's values: a numeric column if they are all numbers (or missing), else text."""
    if dtype is None:
        present = [v for v in values if v is not None]
        if present and all(isinstance(v, bool) for v in present):
            dtype = "boolean"
        elif present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
            dtype = "Int64"
        elif present and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in present
        ):
            dtype = "float64"
            values = [float("nan") if v is None else float(v) for v in values]
        else:
            dtype = object
            values = [v if v is None or isinstance(v, str) else json.dumps(v) for v in values]
    return pd.Series(values, dtype=dtype)


def _kind(expansion: Mapping[str, Any]) -> str:
    return str(expansion.get("kind", "expand"))


def _first_expansion(run: RunRecord) -> int | None:
    return min((e["trial"] for e in run.expansions if _kind(e) == "expand"), default=None)


# --- the tables ------------------------------------------------------------------------------


def load(source: Source | Iterable[Source]) -> DataFrame:
    """One row per run and learning trial of every results file of ``source``.

    Parameters
    ----------
    source : path-like or Results or list
        A results file; a folder, of which every ``*.json`` file that is an asf results file
        (``"format": "asf-results"``) is read, in order of file name, and other JSON files are
        skipped; a :class:`~asf.experiments.Results`; or a list of any of these.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`TRIAL_COLUMNS` and then ``return_0``, ``return_1``, … up to the largest
        number of agents (dtypes in the module's documentation); rows in the order of the
        files, then of the runs, then of the trials; a fresh ``RangeIndex``.

    Raises
    ------
    ImportError
        If pandas is not installed (the message gives the install command).
    FileNotFoundError
        If a path does not exist.
    ValueError
        If a folder holds no results file, or the list is empty.
    ResultsFormatError
        If a file given directly is not an asf results file, or a results file (given
        directly or found in a folder) does not follow the format; the message names the file.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from asf.experiments import RunSpec, make_results, run_many, write_results
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     for method in ("single", "asf"):
    ...         spec = RunSpec(world="b", method=method, n_runs=2, n_trials=3)
    ...         res = make_results(spec, run_many([spec])[0])
    ...         _ = write_results(pathlib.Path(folder) / f"results-{method}.json", res)
    ...     df = load(folder)
    >>> len(df)  # 2 methods × 2 runs × 3 trials
    12
    >>> list(df.columns)  # doctest: +NORMALIZE_WHITESPACE
    ['world', 'method', 'run', 'seed', 'trial', 'steps', 'return', 'success', 'collisions',
     'expanded', 'partial', 'return_0', 'return_1']
    >>> df.groupby("method", sort=False)["trial"].max().to_dict()
    {'asf': 3, 'single': 3}
    >>> bool((df["return"] == df["return_0"] + df["return_1"]).all())
    True
    """
    pd = _pandas()
    loaded, tags, axes = _collect_tagged(source)
    n_agents = max(int(res.env["n_agents"]) for res in loaded)
    cols: dict[str, list[Any]] = {c: [] for c in TRIAL_COLUMNS}
    per_agent: list[list[float]] = [[] for _ in range(n_agents)]
    for res in loaded:
        for run in res.runs:
            first = _first_expansion(run)
            for t, steps in enumerate(run.steps_per_trial, start=1):
                returns = None if run.returns_per_trial is None else run.returns_per_trial[t - 1]
                reached = None if run.reached_per_trial is None else run.reached_per_trial[t - 1]
                hits = run.collisions_per_trial
                cols["world"].append(res.name)
                cols["method"].append(res.method)
                cols["run"].append(run.run)
                cols["seed"].append(run.seed)
                cols["trial"].append(t)
                cols["steps"].append(steps)
                cols["return"].append(math.nan if returns is None else math.fsum(returns))
                cols["success"].append(None if reached is None else all(reached))
                cols["collisions"].append(None if hits is None else hits[t - 1])
                cols["expanded"].append(first is not None and t >= first)
                cols["partial"].append(res.partial)
                row = [] if returns is None else [float(v) for v in returns]
                for a, column in enumerate(per_agent):
                    column.append(row[a] if a < len(row) else math.nan)
    dtypes = {
        "world": "str",
        "method": "str",
        "run": "int64",
        "seed": "int64",
        "trial": "int64",
        "steps": "int64",
        "return": "float64",
        "success": "boolean",
        "collisions": "Int64",
        "expanded": "bool",
        "partial": "bool",
    }
    data = {c: _column(pd, cols[c], dtypes[c]) for c in TRIAL_COLUMNS}
    for a, column in enumerate(per_agent):
        data[f"return_{a}"] = _column(pd, column, "float64")
    counts = [sum(len(run.steps_per_trial) for run in res.runs) for res in loaded]
    data.update(_sweep_columns(pd, tags, axes, counts))
    return pd.DataFrame(data)


def _column(pd: Any, values: list[Any], dtype: str) -> Any:
    return pd.Series(values, dtype=str if dtype == "str" else dtype)


def runs_table(source: Source | Iterable[Source]) -> DataFrame:
    """One row per run of every results file of ``source``.

    Parameters
    ----------
    source : path-like or Results or list
        As for :func:`load`.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`RUN_COLUMNS`, rows in the order of the files, then of the runs:

        - ``world``, ``method`` (str), ``run``, ``seed`` (int64): as in :func:`load`;
        - ``first_expansion`` (Int64): trial of the run's first expansion (kind ``"expand"``),
          ``<NA>`` if none;
        - ``n_expansions``, ``n_contractions`` (int64): expansions of kind ``"expand"`` and
          ``"contract"``;
        - ``q_entries`` (float64): Q-table entries at the end of the run, mean over the agents;
        - ``greedy_steps`` (Int64): steps of the greedy trial, ``<NA>`` if the agents did not
          all finish within the greedy cap;
        - ``greedy_success`` (boolean): every agent reached its goal in the greedy trial (for
          files of format version 1: ``greedy_steps`` is not missing);
        - ``greedy_return`` (float64): sum over the agents of their greedy returns (``NaN`` for
          format version 1);
        - ``partial`` (bool): the file is partial.

    Raises
    ------
    ImportError, FileNotFoundError, ValueError, ResultsFormatError
        As :func:`load`.
    """
    pd = _pandas()
    loaded, tags, axes = _collect_tagged(source)
    cols: dict[str, list[Any]] = {c: [] for c in RUN_COLUMNS}
    for res in loaded:
        for run in res.runs:
            kinds = [_kind(e) for e in run.expansions]
            greedy = run.greedy
            cols["world"].append(res.name)
            cols["method"].append(res.method)
            cols["run"].append(run.run)
            cols["seed"].append(run.seed)
            cols["first_expansion"].append(_first_expansion(run))
            cols["n_expansions"].append(kinds.count("expand"))
            cols["n_contractions"].append(kinds.count("contract"))
            cols["q_entries"].append(statistics.fmean(run.q_entries))
            cols["greedy_steps"].append(run.greedy_steps)
            if greedy is None:
                cols["greedy_success"].append(run.greedy_steps is not None)
                cols["greedy_return"].append(math.nan)
            else:
                cols["greedy_success"].append(bool(greedy["success"]))
                cols["greedy_return"].append(math.fsum(greedy["returns"]))
            cols["partial"].append(res.partial)
    dtypes = {
        "world": "str",
        "method": "str",
        "run": "int64",
        "seed": "int64",
        "first_expansion": "Int64",
        "n_expansions": "int64",
        "n_contractions": "int64",
        "q_entries": "float64",
        "greedy_steps": "Int64",
        "greedy_success": "boolean",
        "greedy_return": "float64",
        "partial": "bool",
    }
    data = {c: _column(pd, cols[c], dtypes[c]) for c in RUN_COLUMNS}
    data.update(_sweep_columns(pd, tags, axes, [len(res.runs) for res in loaded]))
    return pd.DataFrame(data)


# --- CSV -------------------------------------------------------------------------------------


def export_csv(source: Source | Iterable[Source], csv_path: str | os.PathLike[str]) -> Path:
    """Write :func:`load`'s table of ``source`` to ``csv_path`` atomically; return the path.

    The file is ``load(source).to_csv(index=False)``: a header line, missing values as empty
    fields, booleans as ``True``/``False``, floats exactly (shortest round-trip form). It goes
    through a temporary file in the same folder and a rename, so a reader never sees half a
    file. :func:`load_csv` reads it back as the same table; what a plain ``pandas.read_csv``
    gives is in the module's documentation.

    Raises
    ------
    ImportError, FileNotFoundError, ValueError, ResultsFormatError
        As :func:`load` (nothing is written then).
    OSError
        If the file cannot be written.
    """
    text = load(source).to_csv(index=False, lineterminator="\n")
    return _write_text_atomic(csv_path, text)


def load_csv(csv_path: str | os.PathLike[str]) -> DataFrame:
    """Read a CSV file :func:`export_csv` wrote, with :func:`load`'s dtypes.

    ``pandas.read_csv`` with the dtypes :data:`CSV_DTYPES` and only empty fields taken as
    missing (so a world named ``NA`` stays a name): ``load_csv(export_csv(src, path))`` equals
    ``load(src)``.

    Raises
    ------
    ImportError
        If pandas is not installed.
    """
    pd = _pandas()
    dtype = {c: (str if t == "str" else t) for c, t in CSV_DTYPES.items()}
    return pd.read_csv(csv_path, dtype=dtype, keep_default_na=False, na_values=[""])
