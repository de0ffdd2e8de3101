"""Experiment files: the environment, the methods with their parameters, runs, trials and seed.

An experiment file is TOML (read with the standard library's ``tomllib``, ``tomli`` on
Python 3.10)::

    runs = 4              # runs per method (default 25)
    trials = 100          # learning trials per run (default 100)
    seed = 0              # base seed (default 0)
    max_steps = 1000      # step cap of a learning trial
    greedy_cap = 100      # step cap of the final greedy trial
    storage = "dense"     # or "lazy"

    [env]                 # exactly one of world, layout, grid, world_file, world_text, factory
    world = "b"           # a named world; layout = "file.txt" an ASCII layout file (relative
                          # to the experiment file); grid = "..." the layout inline;
                          # world_file = "maze.toml" a world file (asf.envs.worldfile),
                          # world_text = "..." one inline; factory = "package.module:callable"
                          # with [env.kwargs]
    rules = "cq"          # optional, not with factory: a rule preset (asf.envs.RULE_PRESETS)
                          # in place of the world's own rules

    [methods.asf]         # one table per method, in order; its keys are the method's parameters
    w = 256

    [methods."examples.passage_focus:passage"]

Every results file records the full resolved configuration, and :func:`experiment_toml` writes
the file that repeats it: every parameter explicit, the layout inline. ``asf run`` and
``asf compare`` write it beside their results as ``experiment.toml``.

Examples
--------
>>> from asf._toml import loads
>>> exp = Experiment.from_dict({"runs": 2, "trials": 3, "env": {"world": "a"},
...                             "methods": {"single": {}}})
>>> [(s.method, s.n_runs, s.n_trials) for s in exp.specs()]
[('single', 2, 3)]
>>> again = Experiment.from_dict(loads(experiment_toml(exp.specs()))).specs()
>>> [s.config() for s in again] == [s.config() for s in exp.specs()]
True
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import attrs

from asf._files import read_text_capped
from asf._toml import TomlError, dumps, load
from asf._version import __version__
from asf.experiments.methods import get_method
from asf.experiments.parallel import RunSpec

__all__ = ["Experiment", "ExperimentError", "experiment_toml", "load_experiment"]

#: Run settings of an experiment file and the RunSpec fields they set.
RUN_KEYS = {
    "runs": "n_runs",
    "trials": "n_trials",
    "seed": "seed",
    "max_steps": "max_steps",
    "greedy_cap": "greedy_cap",
    "storage": "storage",
    "record_signals": "record_signals",
}
ENV_KEYS = ("world", "layout", "grid", "world_file", "world_text", "factory")
#: Largest layout file an experiment names.
MAX_LAYOUT_BYTES = 4 * 1024 * 1024


class ExperimentError(ValueError):
    """An experiment file (or document) is not valid; the message names the field."""


def _table(doc: Mapping[str, Any], key: str, where: str) -> Mapping[str, Any]:
    value = doc.get(key, {})
    if not isinstance(value, Mapping):
        raise ExperimentError(f"{where}{key}: expected a table, got {type(value).__name__}")
    return value


@attrs.frozen
class Experiment:
    """A parsed experiment: the environment, the methods and the run settings.

    Attributes
    ----------
    env : dict
        ``{"world": name}``, ``{"grid": layout text, "layout_file": path?}``,
        ``{"world_text": world file text, "world_file": path?}`` (each with ``"rules"``
        optionally) or ``{"factory": "module:callable", "kwargs": {...}}``.
    methods : list of (str, dict)
        Method names (or ``module:name``) and their parameter values, in order.
    run : dict
        RunSpec keyword arguments (``n_runs``, ``n_trials``, ``seed``, ...).
    """

    env: dict[str, Any]
    methods: list[tuple[str, dict[str, Any]]]
    run: dict[str, Any]

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], *, base: str | os.PathLike[str] = ".") -> Experiment:
        """Validate a decoded experiment document; ``base`` resolves a relative layout path.

        Raises
        ------
        ExperimentError
            Naming the field that is missing, unknown or of the wrong kind.
        """
        allowed = {*RUN_KEYS, "env", "methods", "asf_version"}
        unknown = sorted(set(doc) - allowed)
        if unknown:
            raise ExperimentError(
                f"unknown field {', '.join(unknown)}; allowed: {', '.join(sorted(allowed))}"
            )
        run = {RUN_KEYS[k]: doc[k] for k in RUN_KEYS if k in doc}
        env_doc = _table(doc, "env", "")
        given = [k for k in ENV_KEYS if k in env_doc]
        if set(given) == {"world_file", "world_text"}:
            given = ["world_text"]  # the text, and where it came from (a record)
        if len(given) != 1:
            raise ExperimentError(
                f"env: give exactly one of {', '.join(ENV_KEYS)}; got {', '.join(given) or 'none'}"
            )
        kind = given[0]
        allowed_extra = {kind, "kwargs", "layout_file", "rules"}
        if kind == "world_text":
            allowed_extra.add("world_file")
        extra = sorted(set(env_doc) - allowed_extra)
        if extra or ("kwargs" in env_doc and kind != "factory"):
            bad = extra or ["kwargs"]
            raise ExperimentError(f"env: field {', '.join(bad)} does not go with {kind}")
        if "rules" in env_doc and kind == "factory":
            raise ExperimentError("env: field rules does not go with factory")
        value = env_doc[kind]
        if not isinstance(value, str):
            raise ExperimentError(f"env.{kind}: expected a string, got {type(value).__name__}")
        rules = env_doc.get("rules")
        if rules is not None and not isinstance(rules, str):
            raise ExperimentError(f"env.rules: expected a string, got {type(rules).__name__}")
        env: dict[str, Any]
        if kind == "world":
            env = {"world": value}
        elif kind == "factory":
            env = {"factory": value, "kwargs": dict(_table(env_doc, "kwargs", "env."))}
        elif kind == "grid":
            env = {"grid": value}
            if isinstance(env_doc.get("layout_file"), str):
                env["layout_file"] = env_doc["layout_file"]
        elif kind == "world_text":
            env = {"world_text": value}
            if isinstance(env_doc.get("world_file"), str):
                env["world_file"] = env_doc["world_file"]
        elif kind == "world_file":
            path = Path(base) / value
            try:
                text = read_text_capped(path, MAX_LAYOUT_BYTES, "world file")
            except (OSError, ValueError) as exc:
                raise ExperimentError(f"env.world_file: cannot read {str(path)!r}: {exc}") from None
            env = {"world_text": text, "world_file": value}
        else:
            path = Path(base) / value
            try:
                text = read_text_capped(path, MAX_LAYOUT_BYTES, "layout file")
            except (OSError, ValueError) as exc:
                raise ExperimentError(f"env.layout: cannot read {str(path)!r}: {exc}") from None
            env = {"grid": text, "layout_file": value}
        if rules is not None:
            env["rules"] = rules
        methods_doc = _table(doc, "methods", "")
        if not methods_doc:
            raise ExperimentError("methods: name at least one method, as a table [methods.NAME]")
        methods = []
        for name, params in methods_doc.items():
            if not isinstance(params, Mapping):
                raise ExperimentError(
                    f"methods.{name}: expected a table of parameters, got {type(params).__name__}"
                )
            try:
                get_method(name).resolve(params)
            except ValueError as exc:
                raise ExperimentError(f"methods.{name}: {exc}") from None
            methods.append((str(name), dict(params)))
        exp = cls(env, methods, run)
        try:
            exp.specs()
        except (ValueError, TypeError) as exc:
            raise ExperimentError(str(exc)) from None
        return exp

    def specs(self, **overrides: Any) -> list[RunSpec]:
        """One :class:`RunSpec` per method; ``overrides`` replace run settings."""
        env = dict(self.env)
        where: dict[str, Any]
        if "world" in env:
            where = {"world": env["world"]}
        elif "grid" in env:
            where = {"layout": env["grid"], "layout_file": env.get("layout_file")}
        elif "world_text" in env:
            where = {"world_text": env["world_text"], "world_file": env.get("world_file")}
        else:
            where = {"env_factory": env["factory"], "env_kwargs": env.get("kwargs", {})}
        if env.get("rules") is not None:
            where["rules"] = env["rules"]
        run = {**self.run, **{k: v for k, v in overrides.items() if v is not None}}
        return [RunSpec(method=m, params=p, **where, **run) for m, p in self.methods]


def load_experiment(path: str | os.PathLike[str]) -> Experiment:
    """Read and validate an experiment file.

    Raises
    ------
    ExperimentError
        If it is not valid TOML or not a valid experiment (the message names the file).
    OSError
        If it cannot be read.
    """
    try:
        doc = load(path)
    except TomlError as exc:  # its message names the file already
        raise ExperimentError(str(exc)) from None
    try:
        return Experiment.from_dict(doc, base=Path(path).parent)
    except ValueError as exc:
        raise ExperimentError(f"{path}: {exc}") from None


def _toml_value(v: Any) -> Any:
    if v is None:
        return "none"
    if isinstance(v, Mapping):
        return {k: _toml_value(x) for k, x in v.items() if x is not None}
    if isinstance(v, (list, tuple)):
        return [_toml_value(x) for x in v]
    return v


def experiment_toml(specs: Sequence[RunSpec]) -> str:
    """The experiment file that repeats ``specs`` (one environment, one method each).

    Every parameter is written out, ``None`` as ``"none"``; a layout is written inline.
    """
    if not specs:
        raise ValueError("no configurations to write")
    first = specs[0]
    for s in specs[1:]:
        if s.env_config() != first.env_config() or s.run_settings() != first.run_settings():
            raise ValueError("an experiment file holds one environment and one set of settings")
    settings = first.run_settings()
    doc: dict[str, Any] = {k: settings[v] for k, v in RUN_KEYS.items()}
    if not doc["record_signals"]:
        del doc["record_signals"]
    doc["env"] = _toml_value(first.env_config())
    # A parameter set to None is written "none" (Method.resolve reads it back as None); only
    # None inside env kwargs, which TOML cannot hold, is left out.
    doc["methods"] = {
        s.method_name: {k: _toml_value(v) for k, v in s.resolved_params().items()} for s in specs
    }
    header = (
        f"asf experiment, written by asf {__version__}: `asf run THIS_FILE` repeats these runs "
        "exactly."
    )
    return dumps(doc, header=header)
