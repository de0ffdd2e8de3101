"""Sweep files: grids and explicit lists of configurations, in the experiment-file vocabulary.

A sweep file is an experiment file (:mod:`asf.experiments.experiment`) in which a value may be a
list: a list is an *axis*, and the sweep runs every point of the product of its axes::

    runs = 25
    trials = 100
    seed = [0, 1000]            # run settings may be axes too

    [env]
    world = ["a", "b", "c"]     # or layout = ["x.txt", ...], world_file = ["m.toml", ...],
                                # grid = [...], factory with [env.kwargs] whose list values
                                # are axes; rules = ["cq", ...] with any but factory

    [methods.asf]               # one configuration per point of its own grid
    detector = ["paper", "robust"]
    w = [128, 256]

    [methods.single]            # no list: one configuration

    [[methods.region]]          # an array of tables: an explicit list of configurations
    region_w = 128
    [[methods.region]]
    region_w = 64
    radius = [0, 2]             # lists inside an entry expand too

``[[env]]`` (an array of tables) is an explicit list of environments in the same way. A value
that is itself a list (rare) is written as a one-element axis: ``goals = [[[1, 2], [3, 4]]]``.

Configurations that are not one product are written as *parts*: each ``[[part]]`` is a sweep
document of its own, whose keys replace the top level's (a part's ``[part.env]`` replaces the
top level's ``[env]``, its ``[part.methods.NAME]`` tables the top level's methods, its run keys
the top level's); the sweep is the union of its parts::

    runs = 25
    [methods.asf]
    w = [128, 256]

    [[part]]
    env = {world = ["a", "b", "c"]}
    trials = 100

    [[part]]
    env = {world = "passage-9x9"}
    trials = 150

The configurations are the product of the environments, the methods' configurations and the
run-setting axes. Each is one :class:`~asf.experiments.RunSpec`, identified by
:func:`config_hash` (which leaves out the number of runs: raising ``runs`` adds runs to the
same configurations). The *axes* of a sweep are the names whose value differs between its
configurations (:attr:`Sweep.axes`); :meth:`Sweep.coordinates` gives each configuration's value
of each.

Examples
--------
>>> sweep = Sweep.from_dict({"runs": 2, "trials": 3, "env": {"world": ["a", "b"]},
...                          "methods": {"asf": {"w": [64, 128]}, "single": {}}})
>>> len(sweep.specs), sweep.axes
(6, ('world', 'method', 'w'))
>>> [(s.world, s.method_name, s.params) for s in sweep.specs[:3]]
[('a', 'asf', {'w': 64}), ('a', 'asf', {'w': 128}), ('a', 'single', {})]
>>> sweep.coordinates(sweep.specs[2])
{'world': 'a', 'method': 'single', 'w': None}
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import attrs

from asf._files import read_text_capped
from asf._toml import TomlError, loads
from asf.experiments.experiment import (
    ENV_KEYS,
    RUN_KEYS,
    Experiment,
    ExperimentError,
)
from asf.experiments.parallel import RunSpec, prepare

__all__ = [
    "MAX_CONFIGURATIONS",
    "Sweep",
    "SweepError",
    "config_hash",
    "load_sweep",
]

#: Most configurations one sweep file may make (a guard against a mistyped grid).
MAX_CONFIGURATIONS = 100_000
#: Largest sweep file read.
MAX_SWEEP_BYTES = 4 * 1024 * 1024


class SweepError(ExperimentError):
    """A sweep file is not valid; the message names the field (and the file)."""


def config_hash(spec: RunSpec) -> str:
    """The identity of a configuration: its full configuration without versions or run count.

    The sha256 (hexadecimal) of the canonical JSON of ``spec.config()`` without ``versions``
    and ``run.n_runs``: the same environment, method, parameters and run settings give the same
    hash in any sweep, and asking for more runs keeps it.

    Examples
    --------
    >>> a = RunSpec(world="b", method="asf", n_runs=5)
    >>> b = RunSpec(world="b", method="asf", n_runs=50, params={"w": 256})
    >>> config_hash(a) == config_hash(b)   # 256 is the default w: the same configuration
    True
    >>> config_hash(a) == config_hash(RunSpec(world="b", method="asf", seed=1))
    False
    """
    return _hash_config(spec.config())


def _hash_config(config: Mapping[str, Any]) -> str:
    doc = {k: v for k, v in config.items() if k != "versions"}
    doc["run"] = {k: v for k, v in config["run"].items() if k != "n_runs"}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def _axes_of(table: Mapping[str, Any], where: str) -> Iterator[dict[str, Any]]:
    """Every point of the grid of ``table``'s list values (the other values as they are)."""
    keys = list(table)
    choices = []
    for k in keys:
        v = table[k]
        if isinstance(v, list):
            if not v:
                raise SweepError(f"{where}{k}: an axis needs at least one value, got []")
            choices.append(v)
        else:
            choices.append([v])
    for point in itertools.product(*choices):
        yield dict(zip(keys, point, strict=True))


def _entries(doc: Any, where: str) -> list[Mapping[str, Any]]:
    """A table, or an array of tables (an explicit list), as a list of tables."""
    if isinstance(doc, Mapping):
        return [doc]
    if isinstance(doc, list) and doc and all(isinstance(e, Mapping) for e in doc):
        return list(doc)
    kind = "an empty list" if doc == [] else type(doc).__name__
    raise SweepError(f"{where}: expected a table or an array of tables ([[{where}]]), got {kind}")


def _env_points(doc: Any) -> list[dict[str, Any]]:
    points: list[dict[str, Any]] = []
    for n, entry in enumerate(_entries(doc, "env")):
        where = "env." if not isinstance(doc, list) else f"env[{n}]."
        kwargs = entry.get("kwargs", {})
        if not isinstance(kwargs, Mapping):
            raise SweepError(f"{where}kwargs: expected a table, got {type(kwargs).__name__}")
        top = {k: v for k, v in entry.items() if k != "kwargs"}
        for p in _axes_of(top, where):
            for kw in _axes_of(kwargs, where + "kwargs."):
                points.append({**p, "kwargs": kw} if "kwargs" in entry else p)
    return points


def _method_points(doc: Any) -> list[tuple[str, dict[str, Any]]]:
    if not isinstance(doc, Mapping) or not doc:
        raise SweepError("methods: name at least one method, as a table [methods.NAME]")
    out = []
    for name, entry_doc in doc.items():
        for entry in _entries(entry_doc, f"methods.{name}"):
            for p in _axes_of(entry, f"methods.{name}."):
                out.append((str(name), p))
    return out


@attrs.frozen
class Sweep:
    """A parsed sweep: its configurations, in the order of the file, duplicates merged.

    Attributes
    ----------
    specs : tuple of RunSpec
        One per configuration: environments outermost, then methods (in the file's order, each
        method's grid in the order of its keys), then the run-setting axes.
    axes : tuple of str
        The names whose value differs between configurations: ``world`` (or ``layout``,
        ``grid``, ``factory``, a factory's keyword), ``method``, method parameters and run
        settings (by their file names, ``trials``, ``storage``, ...; the base seed ``seed``
        as ``base_seed``, since a table's ``seed`` column holds each run's own seed).
    merged : int
        Configurations of the file that repeat an earlier one (the same :func:`config_hash`),
        left out of :attr:`specs`.
    keys : tuple of str
        :func:`config_hash` of each configuration, in the order of :attr:`specs`.
    """

    specs: tuple[RunSpec, ...]
    axes: tuple[str, ...]
    merged: int = 0
    _coords: tuple[dict[str, Any], ...] = attrs.field(default=(), repr=False, alias="coords")
    keys: tuple[str, ...] = attrs.field(default=(), repr=False)

    def __attrs_post_init__(self) -> None:
        if len(self.keys) != len(self.specs):  # built by hand: hash them here
            object.__setattr__(self, "keys", tuple(config_hash(s) for s in self.specs))

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], *, base: str | os.PathLike[str] = ".") -> Sweep:
        """Expand and validate a decoded sweep document; ``base`` resolves relative layouts.

        Raises
        ------
        SweepError
            Naming the field that is wrong, or the first configuration that is not valid.
        """
        allowed = {*RUN_KEYS, "env", "methods", "asf_version", "description", "part"}
        unknown = sorted(set(doc) - allowed)
        if unknown:
            raise SweepError(
                f"unknown field {', '.join(unknown)}; allowed: {', '.join(sorted(allowed))}"
            )
        if "description" in doc and not isinstance(doc["description"], str):
            raise SweepError("description: expected a string")
        if "part" in doc:
            top = {k: v for k, v in doc.items() if k not in ("part", "description")}
            parts = []
            for n, raw in enumerate(_entries(doc["part"], "part")):
                inner = sorted({"part", "description"} & set(raw))
                if inner:
                    raise SweepError(f"part[{n}]: a part cannot hold {', '.join(inner)}")
                parts.append(({**top, **raw}, f"part[{n}]: "))
        else:
            parts = [(dict(doc), "")]
        specs: list[RunSpec] = []
        coords: list[dict[str, Any]] = []
        seen: dict[str, None] = {}
        merged = 0
        total = 0
        for part, where in parts:
            try:
                found = _expand(part, base, budget=MAX_CONFIGURATIONS - total)
            except SweepError as exc:
                raise SweepError(f"{where}{exc}" if where else str(exc)) from None
            total += len(found)
            for spec, c in found:
                h = config_hash(spec)
                if h in seen:
                    merged += 1
                    continue
                seen[h] = None
                specs.append(spec)
                coords.append(c)
        names: list[str] = []
        for c in coords:
            names.extend(k for k in c if k not in names)
        for spec, c in zip(specs, coords, strict=True):  # a parameter left at its default
            resolved = spec.resolved_params()
            for k in names:
                if k not in c and k in resolved:
                    c[k] = resolved[k]
        axes = tuple(
            k for k in names if len({json.dumps(c.get(k), sort_keys=True) for c in coords}) > 1
        )
        return cls(tuple(specs), axes, merged, coords=tuple(coords), keys=tuple(seen))

    def coordinates(self, spec: RunSpec) -> dict[str, Any]:
        """``spec``'s value of each axis (``None`` where its method has no such parameter)."""
        h = config_hash(spec)
        if h not in self.keys:
            raise KeyError(f"configuration {h[:12]} is not part of this sweep")
        c = self._coords[self.keys.index(h)]
        return {a: c.get(a) for a in self.axes}

    def all_coordinates(self) -> list[dict[str, Any]]:
        """:meth:`coordinates` of every configuration, in the order of :attr:`specs`."""
        return [{a: c.get(a) for a in self.axes} for c in self._coords]

    def given_coordinates(self) -> list[dict[str, Any]]:
        """Every name the file gave each configuration, with its value (axes or not)."""
        return [dict(c) for c in self._coords]

    @property
    def n_runs(self) -> int:
        """Runs of the whole sweep."""
        return sum(s.n_runs for s in self.specs)


def _expand(
    doc: Mapping[str, Any], base: str | os.PathLike[str], budget: int
) -> list[tuple[RunSpec, dict[str, Any]]]:
    """Every configuration of one sweep document (no parts), with its given coordinates."""
    if "env" not in doc:
        raise SweepError(f"env: give a table [env] with one of {', '.join(ENV_KEYS)}")
    envs = _env_points(doc["env"])
    methods = _method_points(doc.get("methods"))
    run_keys = {k: doc[k] for k in RUN_KEYS if k in doc}
    runs = list(_axes_of(run_keys, ""))
    total = len(envs) * len(methods) * len(runs)
    if total > budget:
        raise SweepError(
            f"the sweep makes {total:,} configurations ({len(envs)} environments × "
            f"{len(methods)} method configurations × {len(runs)} run settings); at most "
            f"{MAX_CONFIGURATIONS:,} are allowed"
        )
    out = []
    checked: dict[tuple[str, str], None] = {}
    for env in envs:
        for name, params in methods:
            for run in runs:
                one = {**run, "env": env, "methods": {name: params}}
                try:
                    key = (json.dumps(env, sort_keys=True, default=str), name)
                    if key not in checked:  # the file's own checks, once per env × method
                        Experiment.from_dict(one, base=base)
                        checked[key] = None
                    exp = _experiment(one, base)
                    (spec,) = exp.specs()
                    # values a method refuses only when it builds agents; the store's results
                    # header of a new configuration reuses the counts noted here
                    prepare(spec, remember=True)
                except (ExperimentError, ValueError, TypeError) as exc:
                    raise SweepError(f"{_describe(env, name, params, run)}: {exc}") from None
                out.append((spec, _coordinates(spec, env, params, run)))
    return out


def _experiment(doc: Mapping[str, Any], base: str | os.PathLike[str]) -> Experiment:
    """An Experiment of one configuration, without re-reading a layout file each time."""
    env = dict(doc["env"])
    if "layout" in env:
        path = Path(base) / env["layout"]
        try:
            text = _read_layout(str(path))
        except (OSError, ValueError) as exc:
            raise SweepError(f"env.layout: cannot read {str(path)!r}: {exc}") from None
        env = {"grid": text, "layout_file": env["layout"], **_rules_of(env)}
    elif "world_file" in env and "world_text" not in env:
        path = Path(base) / env["world_file"]
        try:
            text = _read_layout(str(path))
        except (OSError, ValueError) as exc:
            raise SweepError(f"env.world_file: cannot read {str(path)!r}: {exc}") from None
        env = {"world_text": text, "world_file": env["world_file"], **_rules_of(env)}
    return Experiment(
        env,
        [(n, dict(p)) for n, p in doc["methods"].items()],
        {RUN_KEYS[k]: doc[k] for k in RUN_KEYS if k in doc},
    )


_LAYOUTS: dict[str, str] = {}


def _rules_of(env: Mapping[str, Any]) -> dict[str, Any]:
    return {"rules": env["rules"]} if env.get("rules") is not None else {}


def _read_layout(path: str) -> str:
    if path not in _LAYOUTS:
        from asf.experiments.experiment import MAX_LAYOUT_BYTES

        _LAYOUTS[path] = read_text_capped(path, MAX_LAYOUT_BYTES, "layout file")
    return _LAYOUTS[path]


def _coordinates(
    spec: RunSpec, env: Mapping[str, Any], params: Mapping[str, Any], run: Mapping[str, Any]
) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k in ENV_KEYS:
        if k in env:
            out["world" if k == "world" else k] = env[k]
    if "world_text" in out and "world_file" in env:
        del out["world_text"]  # the file names it (its text is in the configuration)
    if env.get("rules") is not None:
        out["rules"] = env["rules"]
    for k, v in dict(env.get("kwargs", {})).items():
        out[k] = v
    out["method"] = spec.method_name
    resolved = spec.resolved_params()
    for k in params:
        out[k] = resolved.get(k, params[k])
    for k, v in run.items():
        # the base seed; a table's ``seed`` column is each run's own seed (run_seed)
        out["base_seed" if k == "seed" else k] = v
    return out


def _describe(
    env: Mapping[str, Any], name: str, params: Mapping[str, Any], run: Mapping[str, Any]
) -> str:
    where = ", ".join(
        f"{k}={v!r}" for k, v in env.items() if k in ENV_KEYS and k not in ("grid", "world_text")
    )
    given = ", ".join(f"{k}={v!r}" for k, v in {**params, **run}.items())
    return f"configuration {where or 'env'}, method {name}" + (f" ({given})" if given else "")


def load_sweep(path: str | os.PathLike[str]) -> Sweep:
    """Read, expand and validate a sweep file.

    Raises
    ------
    SweepError
        If it is not valid TOML or not a valid sweep (the message names the file and field).
    OSError
        If it cannot be read.
    """
    text = read_text_capped(path, MAX_SWEEP_BYTES, "sweep file")
    try:
        doc = loads(text)
    except TomlError as exc:
        raise SweepError(f"{path}: {exc}") from None
    try:
        return Sweep.from_dict(doc, base=Path(path).parent)
    except ValueError as exc:
        raise SweepError(f"{path}: {exc}") from None


def sweep_text(path: str | os.PathLike[str]) -> str:
    """The text of a sweep file (as :func:`load_sweep` reads it)."""
    return read_text_capped(path, MAX_SWEEP_BYTES, "sweep file")


def describe_axes(sweep: Sweep) -> str:
    """``"world 3 × method 2 × w 2"``: each axis with its number of values."""
    coords = sweep.all_coordinates()
    parts = []
    for a in sweep.axes:  # values of the configurations that have the axis at all
        values = {json.dumps(c.get(a), sort_keys=True) for c in coords if c.get(a) is not None}
        parts.append(f"{a} {len(values)}")
    return " × ".join(parts) if parts else "no axes"
