"""The ``results.json`` format: what one configuration's runs produced, as plain JSON.

One file holds every run of one method on one world (or layout) with one set of parameters. The
format is documented field by field in ``docs/results-format.md``; :func:`validate_results` checks
a decoded document against it, and :func:`read_results` / :func:`write_results` go through that
check, so a file this module writes can always be read back and a file it reads is complete.

Files are written atomically (a temporary file in the same folder, then a rename), so a reader
never sees half a file.

Examples
--------
>>> import tempfile, pathlib
>>> greedy = {"steps": 5, "returns": [6.0, 7.0], "reached": [True, True], "success": True,
...           "collisions": 0}
>>> run = RunRecord(run=0, seed=7, steps_per_trial=[9, 5], expansions=[], q_entries=[2, 2],
...                 greedy_steps=5, returns_per_trial=[[2.0, 3.0], [6.0, 7.0]],
...                 reached_per_trial=[[True, True], [True, True]],
...                 collisions_per_trial=[1, 0], greedy=greedy)
>>> res = Results(world="tiny", layout="0a\\n1b", layout_file=None, method="single",
...               method_description="", params={"n_trials": 2}, seed=0, seed_derivation="",
...               env={"n_agents": 2}, q_entries_initial=[2, 2], runs=[run])
>>> with tempfile.TemporaryDirectory() as d:
...     path = write_results(pathlib.Path(d) / "results.json", res)
...     read_results(path) == res
True
"""

from __future__ import annotations

import codecs
import json
import math
import os
import reprlib
import secrets
import stat
from collections.abc import Iterable, Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import attrs

from asf._version import __version__
from asf.envs.gridworld import Layout

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "MAX_BYTES",
    "MAX_DEPTH",
    "SIGNAL_COLUMNS",
    "Results",
    "ResultsFormatError",
    "RunRecord",
    "read_results",
    "results_schema",
    "validate_results",
    "write_results",
]

#: Value of the ``format`` field of every results file.
FORMAT = "asf-results"
#: Version of the format; bumped when a field changes meaning or disappears.
FORMAT_VERSION = 2
#: Versions this asf reads (version 1 files lack returns, goals, collisions and the config).
READABLE_VERSIONS = (1, 2)
#: Columns of a recorded detector signal (``runs[].signals[agent]``), in order.
SIGNAL_COLUMNS = ("agent_step", "trial", "segment", "index", "mean", "diff", "fired")
#: The format's JSON Schema, a file of the ``asf.experiments`` package (:func:`results_schema`).
_SCHEMA_FILE = "results.schema.json"


#: Largest results file :func:`read_results` reads, in bytes (512 MiB; asf's own files of 25
#: runs × 100 trials are well under 2 MB, or tens of MB with recorded signals).
MAX_BYTES = 512 * 2**20


class ResultsFormatError(ValueError):
    """A results document does not follow the format; the message names the field."""


@attrs.frozen
class RunRecord:
    """One run of one configuration.

    Attributes
    ----------
    run : int
        Index of the run, from 0.
    seed : int
        Seed of the run's generator: ``numpy.random.default_rng(seed)`` reproduces the run.
    steps_per_trial : list[int]
        Steps until every agent finished (or the step cap), per learning trial.
    expansions : list[dict]
        Every focus expansion, in order of ``(trial, step, agent)``; see ``docs/results-format.md``.
    q_entries : list[int]
        Q-table entries of each agent at the end of the run.
    greedy_steps : int or None
        Steps of the final greedy trial (ε = 0, learning off) until every agent finished, ``None``
        if not within the greedy cap.
    signals : list[dict] or None
        Per agent, the convergence detector's recorded signals as columns :data:`SIGNAL_COLUMNS`
        (``None`` unless recording was asked for).
    returns_per_trial : list[list[float]] or None
        ``[trial][agent]``: each agent's return (sum of rewards) in each learning trial
        (``None`` in files of format version 1).
    reached_per_trial : list[list[bool]] or None
        ``[trial][agent]``: whether each agent reached its goal in each learning trial.
    collisions_per_trial : list[int] or None
        Collisions per learning trial, where the environment reports them.
    greedy : dict or None
        The greedy evaluation trial: ``{"steps", "returns", "reached", "success",
        "collisions"}``; ``success`` means every agent reached its goal.
    """

    run: int
    seed: int
    steps_per_trial: list[int]
    expansions: list[dict[str, Any]]
    q_entries: list[int]
    greedy_steps: int | None
    signals: list[dict[str, list[Any]]] | None = None
    returns_per_trial: list[list[float]] | None = None
    reached_per_trial: list[list[bool]] | None = None
    collisions_per_trial: list[int] | None = None
    greedy: dict[str, Any] | None = None

    @property
    def first_expansion_trial(self) -> int | None:
        """Trial of the run's first expansion (any agent), ``None`` if nothing expanded."""
        return min((e["trial"] for e in self.expansions), default=None)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (``signals`` left out when not recorded)."""
        d = attrs.asdict(self, recurse=False)
        if d["signals"] is None:
            del d["signals"]
        return d


@attrs.frozen
class Results:
    """Every run of one method on one world with one set of parameters.

    Attributes
    ----------
    world : str or None
        Name of the world in :data:`asf.envs.WORLDS`, ``None`` for a layout file.
    layout : str or None
        The layout, as :meth:`asf.envs.Layout.render` draws it (re-parseable); ``None`` for an
        environment that is not a grid world.
    layout_file : str or None
        The layout file given on the command line, ``None`` for a named world.
    method : str
        Method name (:func:`asf.experiments.available_methods`).
    method_description : str
        What the method is.
    params : dict
        Every parameter the runs used: the method's parameters
        (:meth:`asf.experiments.Method.resolve`), plus ``n_trials``, ``max_steps``,
        ``greedy_cap``, ``storage`` and ``record_signals``.
    seed : int
        The base seed; run ``r`` uses the seed derived from it as ``seed_derivation`` says.
    seed_derivation : str
        How a run's seed follows from ``seed`` and its index.
    env : dict
        The environment and its parameters (type, size, agents, rewards).
    q_entries_initial : list[int]
        Q-table entries of each agent before the first step.
    runs : list[RunRecord]
        In run order.
    asf_version : str
        Version of asf that wrote the file.
    config : dict
        The full resolved configuration: the environment, the method's components with their
        classes and parameters, the run settings, and the versions of asf, numpy and Python
        (empty in files of format version 1). ``asf.experiments.experiment_toml`` turns it
        into the experiment file that repeats the runs.
    partial : bool
        ``True`` if the command was interrupted: ``runs`` holds only the runs that finished.
    n_runs_planned : int
        Runs asked for (differs from ``n_runs`` only in a partial file); ``None`` when building
        stands for ``n_runs``.
    """

    world: str | None
    layout: str | None
    layout_file: str | None
    method: str
    method_description: str
    params: dict[str, Any]
    seed: int
    seed_derivation: str
    env: dict[str, Any]
    q_entries_initial: list[int]
    runs: list[RunRecord]
    asf_version: str = __version__
    config: dict[str, Any] = attrs.field(factory=dict)
    partial: bool = False
    n_runs_planned: int | None = None

    def __attrs_post_init__(self) -> None:
        # None stands for "as many as there are", which is what the file records: a Results
        # written and read back must be equal to itself.
        if self.n_runs_planned is None:
            object.__setattr__(self, "n_runs_planned", len(self.runs))

    @property
    def name(self) -> str:
        """The world's name, the layout file's stem, or the environment factory's name."""
        if self.world is not None:
            return self.world
        if self.layout_file:
            return Path(self.layout_file).stem
        factory = self.config.get("env", {}).get("factory")
        if isinstance(factory, str):
            return factory.rpartition(":")[2]
        return "layout"

    @property
    def n_runs(self) -> int:
        return len(self.runs)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, in the documented field order."""
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "asf_version": self.asf_version,
            "world": self.world,
            "layout": self.layout,
            "layout_file": self.layout_file,
            "method": self.method,
            "method_description": self.method_description,
            "params": dict(self.params),
            "seed": self.seed,
            "seed_derivation": self.seed_derivation,
            "n_runs": self.n_runs,
            "env": dict(self.env),
            "q_entries_initial": list(self.q_entries_initial),
            "partial": self.partial,
            "n_runs_planned": self.n_runs if self.n_runs_planned is None else self.n_runs_planned,
            "config": dict(self.config),
            "runs": [r.to_dict() for r in self.runs],
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> Results:
        """Build from a decoded document, after :func:`validate_results`.

        Fields of format version 2 in a version 1 document are ignored (version 1 has none).

        Raises
        ------
        ResultsFormatError
            If ``doc`` does not follow the format (nothing else, whatever ``doc`` is).
        """
        validate_results(doc)
        v2 = doc["format_version"] >= 2
        runs = [
            RunRecord(
                run=r["run"],
                seed=r["seed"],
                steps_per_trial=list(r["steps_per_trial"]),
                expansions=[dict(e) for e in r["expansions"]],
                q_entries=list(r["q_entries"]),
                greedy_steps=r["greedy_steps"],
                signals=None if r.get("signals") is None else [dict(s) for s in r["signals"]],
                returns_per_trial=_copy_rows(r["returns_per_trial"]) if v2 else None,
                reached_per_trial=_copy_rows(r["reached_per_trial"]) if v2 else None,
                collisions_per_trial=(
                    None
                    if not v2 or r["collisions_per_trial"] is None
                    else list(r["collisions_per_trial"])
                ),
                greedy=None if not v2 or r["greedy"] is None else dict(r["greedy"]),
            )
            for r in doc["runs"]
        ]
        return cls(
            world=doc["world"],
            layout=doc["layout"],
            layout_file=doc["layout_file"],
            method=doc["method"],
            method_description=doc["method_description"],
            params=dict(doc["params"]),
            seed=doc["seed"],
            seed_derivation=doc["seed_derivation"],
            env=dict(doc["env"]),
            q_entries_initial=list(doc["q_entries_initial"]),
            runs=runs,
            asf_version=doc["asf_version"],
            config=dict(doc["config"]) if v2 else {},
            partial=doc["partial"] if v2 else False,
            n_runs_planned=doc["n_runs_planned"] if v2 else None,
        )


def _copy_rows(rows: Any) -> Any:
    return None if rows is None else [list(r) for r in rows]


# --- validation ------------------------------------------------------------------------------

#: Integers in a results file fit in 64 bits (numpy's ``int64``), so every reader can use them.
_INT_MIN = -(2**63)
_INT_MAX = 2**63 - 1
#: Objects and lists nest at most this deep in a results file (asf writes about 7 levels).
MAX_DEPTH = 64

_REPR = reprlib.Repr()
_REPR.maxlevel = 3
_REPR.maxlist = _REPR.maxtuple = 8
_REPR.maxdict = 4
_REPR.maxstring = 50
_REPR.maxlong = 40
_REPR.maxother = 50


def _show(got: Any) -> str:
    """A short ``repr`` for a message; safe for deep, huge or cyclic values."""
    try:
        shown = _REPR.repr(got)
    except Exception:  # e.g. an int beyond str()'s digit limit, a repr that fails
        shown = f"<{type(got).__name__}>"
    if len(shown) > 60:
        shown = shown[:57] + "..."
    return shown


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_num(x: Any) -> bool:
    """A finite float, or an integer a float can hold (never a bool)."""
    if isinstance(x, float):
        return math.isfinite(x)
    return isinstance(x, int) and not isinstance(x, bool) and _INT_MIN <= x <= _INT_MAX


def _fail(where: str, what: str, got: Any) -> ResultsFormatError:
    return ResultsFormatError(f"{where}: expected {what}, got {_show(got)}")


def _need(doc: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in doc:
        raise ResultsFormatError(f"{where}: missing field {key!r}")
    return doc[key]


def _int(x: Any, where: str, minimum: int | None = None, maximum: int = _INT_MAX) -> int:
    if not _is_int(x):
        raise _fail(where, "an integer", x)
    if minimum is not None and x < minimum:
        raise _fail(where, f"an integer >= {minimum}", x)
    if x > maximum or x < _INT_MIN:
        limit = "2**63 - 1" if maximum == _INT_MAX else str(maximum)
        raise _fail(where, f"an integer in {_INT_MIN if minimum is None else minimum}..{limit}", x)
    return int(x)


def _check_text(s: str, where: str) -> None:
    """``s`` can be written as UTF-8 (a JSON ``\\ud800`` escape gives a lone surrogate)."""
    if not s.isascii():
        try:
            s.encode("utf-8")
        except UnicodeEncodeError as exc:
            bad = f"\\u{ord(s[exc.start]):04x}"
            raise ResultsFormatError(
                f"{where}: a string with a lone surrogate ({bad}) is not text"
            ) from None


def _str(x: Any, where: str, optional: bool = False) -> str | None:
    if x is None and optional:
        return None
    if not isinstance(x, str):
        raise _fail(where, "a string" + (" or null" if optional else ""), x)
    _check_text(x, where)
    return x


def _list(x: Any, where: str) -> list[Any]:
    if not isinstance(x, list):
        raise _fail(where, "a list", x)
    return x


def _dict(x: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(x, Mapping):
        raise _fail(where, "an object", x)
    return x


def _ints(x: Any, where: str, minimum: int | None = None) -> list[int]:
    xs = _list(x, where)
    # Fast path (a run has hundreds of these); the loop below names the first bad entry.
    lo = _INT_MIN if minimum is None else minimum
    if all(type(v) is int for v in xs) and (not xs or (min(xs) >= lo and max(xs) <= _INT_MAX)):
        return xs
    for i, v in enumerate(xs):
        _int(v, f"{where}[{i}]", minimum)
    return xs


def _plain(x: Any, where: str, depth: int) -> None:
    """``x`` is JSON data a reader can use: objects with string keys, lists, text, finite
    numbers (integers within 64 bits), booleans and null, nested at most :data:`MAX_DEPTH`
    levels (``depth`` is the level of ``x``)."""
    if x is None or isinstance(x, bool):
        return
    if isinstance(x, str):
        _check_text(x, where)
    elif isinstance(x, (int, float)):
        if not _is_num(x):
            what = "a finite number" if isinstance(x, float) else "an integer within ±2**63"
            raise _fail(where, what, x)
    elif isinstance(x, (Mapping, list, tuple)):
        if depth >= MAX_DEPTH:
            raise ResultsFormatError(f"{where}: nested more than {MAX_DEPTH} levels deep")
        if isinstance(x, Mapping):
            for k, v in x.items():
                if not isinstance(k, str):
                    raise _fail(f"{where}: a key", "a string", k)
                _check_text(k, f"{where}: a key")
                _plain(v, f"{where}.{k}", depth + 1)
        else:
            for i, v in enumerate(x):
                _plain(v, f"{where}[{i}]", depth + 1)
    else:
        raise _fail(where, "JSON data (object, list, string, number, boolean or null)", x)


_EXPANSION_INTS = ("agent", "trial", "step", "agent_step", "n_keys_before", "n_keys_after")
_EXPANSION_MINIMUM = {"n_keys_before": 1, "n_keys_after": 1}


def _validate_signal(sig: Any, where: str, n_trials: int) -> None:
    cols = _dict(sig, where)
    lengths = {len(_list(_need(cols, c, where), f"{where}.{c}")) for c in SIGNAL_COLUMNS}
    if len(lengths) > 1:
        raise ResultsFormatError(f"{where}: columns {', '.join(SIGNAL_COLUMNS)} differ in length")
    for c in ("agent_step", "trial", "segment", "index"):
        _ints(cols[c], f"{where}.{c}", 0)
    for i, v in enumerate(cols["mean"]):
        if not _is_num(v):
            raise _fail(f"{where}.mean[{i}]", "a finite number", v)
    for i, v in enumerate(cols["diff"]):
        if v is not None and not _is_num(v):
            raise _fail(f"{where}.diff[{i}]", "a finite number or null", v)
    for i, v in enumerate(cols["fired"]):
        if not isinstance(v, bool):
            raise _fail(f"{where}.fired[{i}]", "true or false", v)
    for i, t in enumerate(cols["trial"]):
        if not 1 <= t <= n_trials:
            raise _fail(f"{where}.trial[{i}]", f"a trial in 1..{n_trials}", t)
    for key, value in cols.items():  # anything else travels into the Results as it is
        if key not in SIGNAL_COLUMNS:
            _plain(value, f"{where}.{key}", 5)


def _validate_layout(layout: str, env: Mapping[str, Any], n_agents: int) -> None:
    try:
        lay = Layout.parse(layout)
    except (ValueError, TypeError) as exc:
        raise ResultsFormatError(
            f"layout: not a layout asf.envs.Layout.parse reads: {exc}"
        ) from None
    if lay.n_agents != n_agents:
        raise ResultsFormatError(
            f"layout: has {lay.n_agents} agents, but env.n_agents is {n_agents}"
        )
    for key in ("height", "width"):
        if key in env and env[key] != getattr(lay, key):
            raise _fail(f"env.{key}", f"{getattr(lay, key)} (the layout's {key})", env[key])


def validate_results(doc: Any) -> None:
    """Check a decoded results document against the format: its shape and its meaning.

    Beyond the types of the fields, the document must make sense: every number finite
    (``params``, ``env`` and ``config`` included) and every integer within 64 bits; seeds in
    ``0..2**63 - 1``; ``layout``, when set, a layout :meth:`asf.envs.Layout.parse` reads, with
    ``env.n_agents`` agents (and ``env.height`` × ``env.width`` cells where given); at least one
    run unless the file is ``partial``; per run, ``params.n_trials`` entries in every per-trial
    list and ``env.n_agents`` in every per-agent one; expansions with an agent and a trial in
    range and at least one key before and after; strings that are text (no lone surrogates);
    nesting at most :data:`MAX_DEPTH` levels deep.

    Parameters
    ----------
    doc : Any
        What ``json.load`` returned (or plain data built in Python).

    Raises
    ------
    ResultsFormatError
        Naming the first field that is missing, of the wrong type, or inconsistent with the
        others (e.g. ``runs[2].steps_per_trial`` not of length ``params.n_trials``). Nothing
        else, whatever ``doc`` is.
    """
    doc = _dict(doc, "results")
    if _need(doc, "format", "results") != FORMAT:
        raise _fail("format", repr(FORMAT), doc["format"])
    version = _int(_need(doc, "format_version", "results"), "format_version")
    if version not in READABLE_VERSIONS:
        allowed = " or ".join(map(str, READABLE_VERSIONS))
        raise _fail("format_version", f"{allowed} (the versions this asf reads)", version)
    _str(_need(doc, "asf_version", "results"), "asf_version")
    world = _str(_need(doc, "world", "results"), "world", optional=True)
    layout = _str(_need(doc, "layout", "results"), "layout", optional=version >= 2)
    layout_file = _str(_need(doc, "layout_file", "results"), "layout_file", optional=True)
    if world is not None and layout_file is not None:
        raise ResultsFormatError("results: 'world' and 'layout_file' cannot both be set")
    _str(_need(doc, "method", "results"), "method")
    _str(_need(doc, "method_description", "results"), "method_description")
    params = _dict(_need(doc, "params", "results"), "params")
    n_trials = _int(_need(params, "n_trials", "params"), "params.n_trials", 1)
    _plain(params, "params", 1)
    _int(_need(doc, "seed", "results"), "seed", 0)
    _str(_need(doc, "seed_derivation", "results"), "seed_derivation")
    env = _dict(_need(doc, "env", "results"), "env")
    n_agents = _int(_need(env, "n_agents", "env"), "env.n_agents", 1)
    _plain(env, "env", 1)
    initial = _ints(_need(doc, "q_entries_initial", "results"), "q_entries_initial", 0)
    if len(initial) != n_agents:
        raise _fail("q_entries_initial", f"{n_agents} entries (env.n_agents)", initial)
    if layout is not None:
        _validate_layout(layout, env, n_agents)
    runs = _list(_need(doc, "runs", "results"), "runs")
    n_runs = _int(_need(doc, "n_runs", "results"), "n_runs", 0)
    if n_runs != len(runs):
        raise ResultsFormatError(f"n_runs is {n_runs} but runs has {len(runs)} entries")
    partial = False
    planned = n_runs
    if version >= 2:
        partial = _need(doc, "partial", "results")
        if not isinstance(partial, bool):
            raise _fail("partial", "true or false", partial)
        planned = _int(_need(doc, "n_runs_planned", "results"), "n_runs_planned", 0)
        if planned < n_runs or (planned != n_runs and not partial):
            raise _fail("n_runs_planned", f"n_runs ({n_runs}) unless partial", planned)
        _plain(_dict(_need(doc, "config", "results"), "config"), "config", 1)
    if not runs and not partial:
        raise _fail("runs", "at least one run (only a partial file may have none)", runs)
    previous = -1
    for i, run in enumerate(runs):
        where = f"runs[{i}]"
        run = _dict(run, where)
        index = _int(_need(run, "run", where), f"{where}.run", 0)
        if partial:
            if index <= previous:
                raise _fail(f"{where}.run", f"more than {previous} (runs are in order)", index)
            if index >= planned:
                raise _fail(f"{where}.run", f"less than {planned} (n_runs_planned)", index)
        elif index != i:
            raise _fail(f"{where}.run", f"{i} (runs are in order)", run["run"])
        previous = index
        _int(_need(run, "seed", where), f"{where}.seed", 0)
        steps = _ints(_need(run, "steps_per_trial", where), f"{where}.steps_per_trial", 1)
        if len(steps) != n_trials:
            raise _fail(f"{where}.steps_per_trial", f"{n_trials} entries (params.n_trials)", steps)
        q = _ints(_need(run, "q_entries", where), f"{where}.q_entries", 0)
        if len(q) != n_agents:
            raise _fail(f"{where}.q_entries", f"{n_agents} entries (env.n_agents)", q)
        greedy = _need(run, "greedy_steps", where)
        if greedy is not None:
            _int(greedy, f"{where}.greedy_steps", 1)
        for j, e in enumerate(_list(_need(run, "expansions", where), f"{where}.expansions")):
            ew = f"{where}.expansions[{j}]"
            e = _dict(e, ew)
            for key in _EXPANSION_INTS:
                _int(_need(e, key, ew), f"{ew}.{key}", _EXPANSION_MINIMUM.get(key, 0))
            if not 0 <= e["agent"] < n_agents:
                raise _fail(f"{ew}.agent", f"an agent in 0..{n_agents - 1}", e["agent"])
            if not 1 <= e["trial"] <= n_trials:
                raise _fail(f"{ew}.trial", f"a trial in 1..{n_trials}", e["trial"])
            _dict(_need(e, "added", ew), f"{ew}.added")
            _str(_need(e, "reason", ew), f"{ew}.reason")
            _plain(e, ew, 4)
        if version >= 2:
            _validate_v2_run(run, where, n_trials, n_agents)
        signals = run.get("signals")
        if signals is not None:
            sigs = _list(signals, f"{where}.signals")
            if len(sigs) != n_agents:
                raise _fail(f"{where}.signals", f"{n_agents} entries (env.n_agents)", sigs)
            for a, sig in enumerate(sigs):
                _validate_signal(sig, f"{where}.signals[{a}]", n_trials)


def _is_bool(v: Any) -> bool:
    return isinstance(v, bool)


def _rows_fine(rows: list[Any], n_agents: int, numbers: bool) -> bool:
    """Fast check of a ``[trial][agent]`` table (the slow loop names what is wrong)."""
    if not all(type(row) is list and len(row) == n_agents for row in rows):
        return False
    if numbers:
        values = [v for row in rows for v in row]
        # sum() of finite floats is finite unless it overflows (then the slow loop decides)
        return all(type(v) is float for v in values) and math.isfinite(sum(values))
    return all(type(v) is bool for row in rows for v in row)


def _validate_v2_run(run: Mapping[str, Any], where: str, n_trials: int, n_agents: int) -> None:
    for key, check, what in (
        ("returns_per_trial", _is_num, "a finite number"),
        ("reached_per_trial", _is_bool, "true or false"),
    ):
        rows = _list(_need(run, key, where), f"{where}.{key}")
        if len(rows) != n_trials:
            raise _fail(f"{where}.{key}", f"{n_trials} entries (params.n_trials)", rows)
        if _rows_fine(rows, n_agents, numbers=check is _is_num):
            continue
        for t, row in enumerate(rows):
            row = _list(row, f"{where}.{key}[{t}]")
            if len(row) != n_agents:
                raise _fail(f"{where}.{key}[{t}]", f"{n_agents} entries (env.n_agents)", row)
            for a, v in enumerate(row):
                if not check(v):
                    raise _fail(f"{where}.{key}[{t}][{a}]", what, v)
    hits = _need(run, "collisions_per_trial", where)
    if hits is not None:
        hits = _ints(hits, f"{where}.collisions_per_trial", 0)
        if len(hits) != n_trials:
            raise _fail(f"{where}.collisions_per_trial", f"{n_trials} entries", hits)
    greedy = _need(run, "greedy", where)
    if greedy is None and run["greedy_steps"] is not None:
        raise _fail(f"{where}.greedy_steps", "null (no greedy trial)", run["greedy_steps"])
    if greedy is not None:
        gw = f"{where}.greedy"
        greedy = _dict(greedy, gw)
        steps = _int(_need(greedy, "steps", gw), f"{gw}.steps", 1)
        success = _need(greedy, "success", gw)
        if not isinstance(success, bool):
            raise _fail(f"{gw}.success", "true or false", success)
        rets = _list(_need(greedy, "returns", gw), f"{gw}.returns")
        reached = _list(_need(greedy, "reached", gw), f"{gw}.reached")
        if len(rets) != n_agents or not all(_is_num(v) for v in rets):
            raise _fail(f"{gw}.returns", f"{n_agents} finite numbers", rets)
        if len(reached) != n_agents or not all(isinstance(v, bool) for v in reached):
            raise _fail(f"{gw}.reached", f"{n_agents} booleans", reached)
        if success != all(reached):
            raise _fail(f"{gw}.success", "whether every agent reached its goal", success)
        c = _need(greedy, "collisions", gw)
        if c is not None:
            _int(c, f"{gw}.collisions", 0)
        expected = steps if success else None
        if run["greedy_steps"] != expected:
            raise _fail(
                f"{where}.greedy_steps",
                f"{expected} (greedy.steps if success)",
                run["greedy_steps"],
            )
        _plain(greedy, gw, 3)


# --- writing and reading ---------------------------------------------------------------------


def _scalar(x: Any) -> bool:
    return x is None or isinstance(x, (bool, int, float, str))


def _encode(obj: Any, indent: int, level: int) -> str:
    """JSON with objects indented and lists of scalars kept on one line."""
    pad = " " * (indent * (level + 1))
    end = " " * (indent * level)
    if isinstance(obj, Mapping):
        if not obj:
            return "{}"
        items = [
            f"{pad}{json.dumps(str(k), ensure_ascii=False)}: {_encode(v, indent, level + 1)}"
            for k, v in obj.items()
        ]
        return "{\n" + ",\n".join(items) + "\n" + end + "}"
    if isinstance(obj, (list, tuple)):
        if all(_scalar(x) for x in obj):
            return json.dumps(list(obj), ensure_ascii=False, allow_nan=False)
        return (
            "[\n" + ",\n".join(pad + _encode(x, indent, level + 1) for x in obj) + "\n" + end + "]"
        )
    return json.dumps(obj, ensure_ascii=False, allow_nan=False)


def dumps(doc: Any, indent: int = 1) -> str:
    """Encode plain data as strict JSON (no NaN/Infinity), lists of scalars on one line."""
    return _encode(doc, indent, 0) + "\n"


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename.

    The temporary file is created with the ordinary permissions (the umask applies), so the
    result has the permissions any new file would have.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "x", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_results(path: str | os.PathLike[str], results: Results) -> Path:
    """Validate and write ``results`` to ``path`` atomically; return the path.

    Raises
    ------
    ResultsFormatError
        If the results do not follow the format (nothing is written then).
    OSError
        If the file cannot be written.
    """
    doc = results.to_dict()
    validate_results(doc)
    return write_text_atomic(path, dumps(doc))


_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _check_regular(path: str | os.PathLike[str], mode: int) -> None:
    if not stat.S_ISREG(mode):
        kind = next((name for test, name in _KINDS if test(mode)), "not a regular file")
        raise ResultsFormatError(f"{path}: is {kind}, not a results file (a regular file)")


def _too_big(path: str | os.PathLike[str], size: str) -> ResultsFormatError:
    return ResultsFormatError(
        f"{path}: {size} bytes, more than a results file may have "
        f"(asf.experiments.results.MAX_BYTES = {MAX_BYTES})"
    )


def _read_bytes(path: str | os.PathLike[str]) -> bytes:
    """The bytes of a regular file of at most :data:`MAX_BYTES`, read without blocking on a
    FIFO or reading a device without end."""
    _check_regular(path, os.stat(path).st_mode)  # before opening: a FIFO's open would block
    flags = os.O_RDONLY
    for name in ("O_NONBLOCK", "O_NOCTTY", "O_CLOEXEC", "O_BINARY"):
        flags |= getattr(os, name, 0)
    fd = os.open(path, flags)
    with open(fd, "rb") as f:
        info = os.fstat(f.fileno())  # what was opened, should the path have changed since
        _check_regular(path, info.st_mode)
        if info.st_size > MAX_BYTES:
            raise _too_big(path, str(info.st_size))
        data = f.read(MAX_BYTES + 1)
    if len(data) > MAX_BYTES:
        raise _too_big(path, f"over {MAX_BYTES}")
    return data


def _refuse_constant(name: str) -> Any:
    raise ResultsFormatError(f"{name} is not JSON (strict JSON has no NaN or Infinity)")


def _refuse_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    obj = dict(pairs)
    if len(obj) != len(pairs):
        seen: set[str] = set()
        for key, _ in pairs:
            if key in seen:
                raise ResultsFormatError(f"the key {key!r} appears twice in one object")
            seen.add(key)
    return obj


def loads_strict(text: str) -> Any:
    """Decode JSON text as a results file is read: strict JSON, no key twice in an object.

    Raises
    ------
    ResultsFormatError
        If ``text`` is not JSON (the message says where), has ``NaN``, ``Infinity`` or a key
        twice in one object, an integer beyond Python's digit limit, or nests too deeply for
        the parser.
    """
    try:
        return json.loads(
            text, parse_constant=_refuse_constant, object_pairs_hook=_refuse_duplicates
        )
    except ResultsFormatError:
        raise
    except RecursionError:
        raise ResultsFormatError("not JSON this reader can parse: nested too deeply") from None
    except ValueError as exc:  # a JSONDecodeError, or an integer of too many digits
        raise ResultsFormatError(f"not JSON: {exc}") from None


def read_results(path: str | os.PathLike[str]) -> Results:
    """Read and validate a results file.

    The file must be a regular file of at most :data:`MAX_BYTES` bytes, in UTF-8 (a leading
    byte order mark is allowed and ignored), strict JSON (no ``NaN`` or ``Infinity``, no key
    twice in one object), following the format in shape and meaning (:func:`validate_results`).

    Raises
    ------
    OSError
        If the file cannot be read: it does not exist (``FileNotFoundError``), may not be read
        (``PermissionError``), or the system fails to read it.
    ResultsFormatError
        For anything else, the message starting with the path: not a regular file (a directory,
        a FIFO, a device), larger than :data:`MAX_BYTES`, not UTF-8, not strict JSON, or not
        following the format (the message names the field). No other exception.
    """
    data = _read_bytes(path)
    start = len(codecs.BOM_UTF8) if data.startswith(codecs.BOM_UTF8) else 0
    try:
        text = data[start:].decode("utf-8") if start else data.decode("utf-8")
    except UnicodeDecodeError as exc:
        at = start + exc.start
        raise ResultsFormatError(
            f"{path}: not UTF-8 text: byte {data[at]:#04x} at offset {at} ({exc.reason})"
        ) from None
    try:
        return Results.from_dict(loads_strict(text))
    except ResultsFormatError as exc:
        raise ResultsFormatError(f"{path}: {exc}") from None


def results_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a results file, from the package's
    ``results.schema.json``.

    It states what :func:`validate_results` accepts as far as JSON Schema can: not the lengths
    that must match across fields, comparisons between fields, nor the layout's meaning (its
    ``description`` lists them; ``docs/results-format.md`` too). For other languages' validators.

    Examples
    --------
    >>> schema = results_schema()
    >>> schema["$schema"], schema["properties"]["format"]
    ('https://json-schema.org/draft/2020-12/schema', {'const': 'asf-results'})
    """
    text = resources.files("asf.experiments").joinpath(_SCHEMA_FILE).read_text(encoding="utf-8")
    schema: dict[str, Any] = json.loads(text)
    return schema


def signal_columns(rows: Iterable[Sequence[Any]]) -> dict[str, list[Any]]:
    """Turn rows ordered as :data:`SIGNAL_COLUMNS` into columns (NaN becomes ``None``)."""
    cols: dict[str, list[Any]] = {c: [] for c in SIGNAL_COLUMNS}
    for row in rows:
        for c, v in zip(SIGNAL_COLUMNS, row, strict=True):
            if isinstance(v, float) and math.isnan(v):
                v = None
            cols[c].append(v)
    return cols
