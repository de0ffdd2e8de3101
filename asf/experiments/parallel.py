"""Many runs of one or more configurations, in parallel processes, with reproducible seeds.

A :class:`RunSpec` says everything a run needs (environment, method and its parameters, trials,
caps, storage); run ``r`` of a spec draws all its randomness from
``numpy.random.default_rng(run_seed(spec.seed, r))``. Runs share nothing, so they can be computed
in any order by any number of worker processes: the records are identical whatever ``workers`` is.

Examples
--------
>>> spec = RunSpec(world="a", method="single", n_runs=2, n_trials=3)
>>> [len(r.steps_per_trial) for r in run_many([spec])[0]]
[3, 3]
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import logging
import math
import multiprocessing
import os
import platform
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from types import FrameType
from typing import Any, TypeVar, get_args

import attrs
import numpy as np

from asf._validate import positive_int
from asf._version import __version__
from asf.agent import Agent
from asf.detectors.base import ConvergenceDetector
from asf.envs import GridWorld, parse_rules, parse_world_file, world
from asf.envs.base import MultiAgentEnv
from asf.experiments.methods import Method, class_path, get_method, import_object
from asf.experiments.results import Results, RunRecord, signal_columns
from asf.experiments.runner import Callback, TrialRecord, run_trials
from asf.qtable import Storage
from asf.stats import UpdateStats, Verdict

__all__ = [
    "DENSE_LIMIT",
    "ENGINES",
    "SEED_DERIVATION",
    "RunSpec",
    "RunsInterrupted",
    "SignalRecorder",
    "engine_reason",
    "make_env",
    "make_results",
    "prepare",
    "run_many",
    "run_one",
    "run_seed",
]

log = logging.getLogger("asf")

#: How :func:`run_seed` derives a run's seed (stored in every results file).
SEED_DERIVATION = (
    "seed of run r = int(numpy.random.SeedSequence([seed, r]).generate_state(1, numpy.uint64)[0])"
    " >> 11; the run's generator is numpy.random.default_rng(seed of run r)"
)
#: Largest runs and trials of a configuration: every run and every trial is a record held in
#: memory (and run_many plans one job per run).
MAX_RUNS = 1_000_000
MAX_TRIALS = 1_000_000
#: Largest step cap of a trial.
MAX_STEPS = 1_000_000_000
#: Largest per-agent joint Q-table (entries) dense storage is allowed to allocate.
DENSE_LIMIT = 10_000_000

STORAGES: tuple[str, ...] = get_args(Storage)


def run_seed(seed: int, run: int) -> int:
    """Seed of run ``run`` of a configuration with base seed ``seed``.

    Independent streams for different ``(seed, run)`` pairs (numpy's ``SeedSequence``), cut to 53
    bits so that the number survives any JSON reader.

    Examples
    --------
    >>> run_seed(0, 0) == run_seed(0, 0) != run_seed(0, 1)
    True
    """
    positive_int("seed", 0)(None, None, seed)
    positive_int("run", 0)(None, None, run)
    state = np.random.SeedSequence([seed, run]).generate_state(1, np.uint64)[0]
    return int(state) >> 11


def _check_world(_inst: Any, _attr: Any, value: str | None) -> None:
    if value is not None:
        world(value)  # raises ValueError naming the allowed worlds


def _check_rules(_inst: Any, _attr: Any, value: str | None) -> None:
    if value is not None:
        parse_rules(value)  # raises ValueError naming the item and what is allowed


def _check_method(_inst: Any, _attr: Any, value: str | Method) -> None:
    get_method(value)  # raises ValueError naming the registered methods


def _check_storage(_inst: Any, _attr: Any, value: str) -> None:
    if value not in STORAGES:
        raise ValueError(f"unknown storage {value!r}; allowed: {', '.join(STORAGES)}")


#: Engines a run can take (:attr:`RunSpec.engine`).
ENGINES = ("auto", "python", "compiled")
#: ``engine="auto"`` keeps runs whose agents start with more Q-table rows than this (summed) on
#: the Python path: the compiled engine converts the tables to arrays and back on every run
#: (a dense table holds a row per key, a lazy one only the rows touched).
AUTO_MAX_KEYS = 200_000


def _check_engine(_inst: Any, _attr: Any, value: str) -> None:
    if value not in ENGINES:
        raise ValueError(f"unknown engine {value!r}; allowed: {', '.join(ENGINES)}")


def _dict(value: Mapping[str, Any] | None) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise TypeError(f"expected a mapping of names to values, got {type(value).__name__}")
    return dict(value)


def make_env(factory: str, kwargs: Mapping[str, Any] | None = None) -> MultiAgentEnv:
    """The environment ``factory(**kwargs)``, ``factory`` naming a callable ``"module:name"``.

    A PettingZoo ``ParallelEnv`` is wrapped in
    :class:`~asf.envs.pettingzoo.ParallelEnvAdapter` (needs the ``pettingzoo`` extra).

    Raises
    ------
    ValueError
        If the callable cannot be found.
    TypeError
        If it does not return an environment asf can run.
    """
    fn = import_object(factory)
    if not callable(fn):
        raise ValueError(f"{factory!r} is not callable")
    env = fn(**dict(kwargs or {}))
    if isinstance(env, MultiAgentEnv):
        return env
    if hasattr(env, "possible_agents") and hasattr(env, "action_space"):
        from asf.envs.pettingzoo import ParallelEnvAdapter

        return ParallelEnvAdapter(env)
    raise TypeError(
        f"{factory!r} returned a {type(env).__name__}; expected an asf.envs.MultiAgentEnv or "
        "a PettingZoo ParallelEnv"
    )


@attrs.frozen
class RunSpec:
    """Everything the runs of one configuration need.

    Parameters
    ----------
    world : str, optional
        A name in :data:`asf.envs.WORLD_NAMES`. Exactly one of ``world``, ``layout``,
        ``world_text`` and ``env_factory`` is given.
    layout : str, optional
        An ASCII layout (:meth:`asf.envs.Layout.parse`).
    layout_file : str, optional
        Where ``layout`` came from (recorded in the results only).
    world_text : str, optional
        The text of a world file (:func:`asf.envs.parse_world_file`).
    world_file : str, optional
        Where ``world_text`` came from (recorded in the results only).
    rules : str, optional
        Rules of the grid world (:func:`asf.envs.parse_rules`): a preset of
        :data:`asf.envs.RULE_PRESETS` in place of the world's own rules, ``KEY=VALUE``
        overrides (``"goal_reward=100"``), or both; not with ``env_factory``.
    env_factory : str, optional
        ``"package.module:callable"`` returning the environment (see :func:`make_env`).
    env_kwargs : mapping, optional
        Keyword arguments of ``env_factory`` (plain data, so that results can record them).
    method : str or Method, default "asf"
        A registered method name, ``"package.module:name"``, or a :class:`Method`.
    params : mapping, optional
        Values of the method's parameters; the rest take the method's defaults.
    n_runs : int, default 25
    n_trials : int, default 100
        Learning trials per run.
    seed : int, default 0
        Base seed (see :func:`run_seed`).
    max_steps : int, default 1000
        Step cap of a learning trial.
    greedy_cap : int, default 100
        Step cap of the final greedy trial.
    storage : {"dense", "lazy"}, default "dense"
        Q-table backend.
    record_signals : bool, default False
        Record every agent's ΔQ detector signals (see :class:`SignalRecorder`).
    engine : {"auto", "python", "compiled"}, default "auto"
        Which engine runs the trials (:mod:`asf.engine`): ``"compiled"`` when every part of the
        run has a compiled counterpart (a run that has not raises ``NotCompilable`` naming the
        part), ``"python"`` always the Python path, ``"auto"`` the compiled engine when it can
        and the Python path otherwise (saying why at DEBUG level on the ``asf.engine`` logger).
        The records are the same bit for bit, so the engine is not part of the configuration:
        it is in neither :meth:`config` nor the results, and specs differing only in it are
        equal.
    """

    world: str | None = attrs.field(default=None, validator=_check_world)
    layout: str | None = None
    layout_file: str | None = None
    world_text: str | None = None
    world_file: str | None = None
    rules: str | None = attrs.field(default=None, validator=_check_rules)
    env_factory: str | None = None
    env_kwargs: dict[str, Any] = attrs.field(factory=dict, converter=_dict)
    method: str | Method = attrs.field(default="asf", validator=_check_method)
    params: dict[str, Any] = attrs.field(factory=dict, converter=_dict)
    n_runs: int = attrs.field(default=25, validator=positive_int("runs", 1, MAX_RUNS))
    n_trials: int = attrs.field(default=100, validator=positive_int("trials", 1, MAX_TRIALS))
    seed: int = attrs.field(default=0, validator=positive_int("seed", 0))
    max_steps: int = attrs.field(default=1000, validator=positive_int("max_steps", 1, MAX_STEPS))
    greedy_cap: int = attrs.field(default=100, validator=positive_int("greedy_cap", 1, MAX_STEPS))
    storage: str = attrs.field(default="dense", validator=_check_storage)
    record_signals: bool = attrs.field(default=False, validator=attrs.validators.instance_of(bool))
    engine: str = attrs.field(default="auto", validator=_check_engine, eq=False)

    def __attrs_post_init__(self) -> None:
        given = [
            self.world is not None,
            self.layout is not None,
            self.world_text is not None,
            self.env_factory is not None,
        ]
        if sum(given) != 1:
            raise ValueError(
                "give exactly one of a world name, a layout and an env factory, or a world "
                "file's text"
            )
        if self.rules is not None and self.env_factory is not None:
            raise ValueError("rules apply to grid worlds, not to an env factory")
        if self.env_kwargs and self.env_factory is None:
            raise ValueError("env_kwargs are the arguments of env_factory, which is not given")
        self.resolved_params()  # unknown parameter names fail here, naming the method's

    @property
    def method_obj(self) -> Method:
        """The :class:`Method` this spec runs."""
        return get_method(self.method)

    @property
    def method_name(self) -> str:
        """The name the method was asked for by (a registered name or ``module:name``)."""
        return self.method if isinstance(self.method, str) else self.method.name

    def resolved_params(self) -> dict[str, Any]:
        """Every parameter of the method, given or default."""
        return self.method_obj.resolve(self.params)

    @property
    def env_name(self) -> str:
        """A short name of the environment -- the world, the layout file's stem, the factory."""
        if self.world is not None:
            return self.world
        if self.layout is not None:
            return (
                os.path.splitext(os.path.basename(self.layout_file))[0]
                if self.layout_file
                else "layout"
            )
        if self.world_text is not None:
            return (
                os.path.splitext(os.path.basename(self.world_file))[0]
                if self.world_file
                else "world"
            )
        return str(self.env_factory).rpartition(":")[2]

    def make_env(self) -> MultiAgentEnv:
        """A fresh environment of this configuration."""
        if self.world is not None:
            return world(self.world, rules=self.rules)
        if self.layout is not None:
            return GridWorld(self.layout, rules=self.rules)
        if self.world_text is not None:
            return parse_world_file(self.world_text, source=self.world_file).make_env(
                rules=self.rules
            )
        assert self.env_factory is not None
        return make_env(self.env_factory, self.env_kwargs)

    def env_config(self) -> dict[str, Any]:
        """The environment as an experiment file names it."""
        out: dict[str, Any]
        if self.world is not None:
            out = {"world": self.world}
        elif self.layout is not None:
            out = {"grid": self.layout}
            if self.layout_file is not None:
                out["layout_file"] = self.layout_file
        elif self.world_text is not None:
            out = {"world_text": self.world_text}
            if self.world_file is not None:
                out["world_file"] = self.world_file
        else:
            return {"factory": self.env_factory, "kwargs": dict(self.env_kwargs)}
        if self.rules is not None:
            out["rules"] = self.rules
        return out

    def run_settings(self) -> dict[str, Any]:
        """The settings of the runs besides the method's parameters."""
        return {
            "n_runs": self.n_runs,
            "n_trials": self.n_trials,
            "seed": self.seed,
            "max_steps": self.max_steps,
            "greedy_cap": self.greedy_cap,
            "storage": self.storage,
            "record_signals": self.record_signals,
        }

    def all_params(self) -> dict[str, Any]:
        """Every parameter the runs use, as stored in ``results.json``'s ``params``."""
        settings = self.run_settings()
        del settings["n_runs"], settings["seed"]
        return {**self.resolved_params(), **settings}

    def config(self) -> dict[str, Any]:
        """The full resolved configuration, as plain data (``results.json``'s ``config``)."""
        method = self.method_obj
        return {
            "env": self.env_config(),
            # the name the method was asked for ("module:attr" for a user's method), which
            # get_method resolves again; describe() alone gives the Method's own name
            "method": {**method.describe(self.params), "name": self.method_name},
            "params": self.resolved_params(),
            "run": self.run_settings(),
            "versions": {
                "asf": __version__,
                "numpy": np.__version__,
                "python": platform.python_version(),
            },
        }


class SignalRecorder(ConvergenceDetector):
    """Wraps a recording detector and keeps its samples across resets, with time stamps.

    The agent resets its detector after every expansion, which clears a
    :class:`~asf.detectors.DeltaQDetector`'s ``samples``; this wrapper copies each sample as it is
    taken, together with the agent's learning step and trial and the number of resets so far
    (``segment``). Verdicts pass through unchanged, so a run with a recorder is the same run.

    Parameters
    ----------
    inner : ConvergenceDetector
        A detector with ``record=True`` and a ``samples`` list of
        :class:`~asf.detectors.DeltaQSample`.
    agent : Agent, optional
        The agent whose ``agent_steps`` and ``trial`` stamp the samples (set it after building
        the agent).
    """

    def __init__(self, inner: ConvergenceDetector, agent: Agent | None = None) -> None:
        if not hasattr(inner, "samples"):
            raise TypeError(f"{type(inner).__name__} does not record samples")
        self.inner: Any = inner
        self.agent = agent
        self.rows: list[tuple[int, int, int, int, float, float, bool]] = []
        self.segment = 0
        self._seen = 0

    def observe(self, stats: UpdateStats) -> Verdict | None:
        verdict: Verdict | None = self.inner.observe(stats)
        samples = self.inner.samples
        if len(samples) > self._seen:
            ag = self.agent
            step, trial = (ag.agent_steps, ag.trial) if ag is not None else (0, 0)
            for s in samples[self._seen :]:
                self.rows.append((step, trial, self.segment, s.index, s.mean, s.diff, s.fired))
            self._seen = len(samples)
        return verdict

    def reset(self) -> None:
        self.inner.reset()
        self.segment += 1
        self._seen = 0

    def columns(self) -> dict[str, list[Any]]:
        """The recorded samples as columns :data:`~asf.experiments.results.SIGNAL_COLUMNS`."""
        return signal_columns(self.rows)


def _recording_detector(det: Any) -> ConvergenceDetector:
    if not (attrs.has(type(det)) and "record" in attrs.fields_dict(type(det))):
        raise ValueError(
            f"recording signals needs a detector with a 'record' option; "
            f"{type(det).__name__} has none"
        )
    out: ConvergenceDetector = attrs.evolve(det, record=True)
    return out


def _attach_recorders(
    agents: Sequence[Agent], spec: RunSpec, env: MultiAgentEnv
) -> list[SignalRecorder]:
    """Give every agent a recording ΔQ detector configured as ASF's.

    Agents whose focus never expands get ASF's detector (with ASF's defaults, and the spec's
    values of parameters ASF shares) as an observer: its verdicts are declined by the focus, so
    learning is unchanged and the signals show what ASF would have seen.
    """
    own = [ag.detector for ag in agents]
    if all(hasattr(d, "record") and hasattr(d, "samples") for d in own):
        detectors = own
    else:
        asf = get_method("asf")
        names = {mp.name for mp in asf.parameters()}
        shared = {k: v for k, v in spec.resolved_params().items() if k in names}
        detectors = [ag.detector for ag in asf.make_agents(env, shared)]
    recorders = []
    for ag, det in zip(agents, detectors, strict=True):
        if det is not ag.detector and not ag.focus.exhausted:
            raise ValueError(
                f"cannot record signals for method {spec.method_name!r}: its detector does not "
                "record and its focus expands"
            )
        rec = SignalRecorder(_recording_detector(det), ag)
        ag.detector = rec
        recorders.append(rec)
    return recorders


def _check_size(spec: RunSpec, env: MultiAgentEnv) -> None:
    if spec.storage != "dense":
        return
    joint = math.prod(env.state_sizes) * max(env.n_actions)
    if joint <= DENSE_LIMIT:
        return
    # Build lazily (no rows allocated) to see what the dense tables would hold: the initial
    # focus's keys, and the joint space if the focus can still expand.
    probe = spec.method_obj.make_agents(env, spec.params, storage="lazy")
    if all(ag.focus.exhausted for ag in probe) and all(
        ag.focus.n_keys * env.n_actions[ag.index] <= DENSE_LIMIT for ag in probe
    ):
        return
    raise ValueError(
        f"the joint Q-table of this environment has {joint:,} entries per agent, more than "
        f"dense storage allows ({DENSE_LIMIT:,}); use storage 'lazy' or a smaller environment"
    )


#: Q entries per agent of freshly built agents, per configuration (:func:`_build_key`), noted by
#: ``prepare(spec, remember=True)``: a results header (:func:`make_results`) of a configuration
#: validated in this process then needs no second build of its tables (a dense joint table of
#: 10^6 keys takes a second or more per agent to build). At most this many are kept.
_INITIAL_ENTRIES: dict[str, list[int]] = {}
_INITIAL_ENTRIES_LIMIT = 4096


def _build_key(spec: RunSpec) -> str:
    """What the agents' construction depends on: environment, method, parameters, storage."""
    config = spec.config()
    key = {"env": config["env"], "method": config["method"], "params": config["params"]}
    return json.dumps({**key, "storage": spec.storage}, sort_keys=True, default=str)


def prepare(spec: RunSpec, *, remember: bool = False) -> tuple[MultiAgentEnv, list[Agent]]:
    """Build the environment and agents of ``spec`` (what every run starts from).

    Call it before launching runs: it raises the ``ValueError``/``TypeError`` that a bad
    configuration would raise in every run, and refuses dense tables too large for memory.
    With ``remember=True`` the agents' initial Q entries are noted for the configuration's
    results header (:func:`make_results`), which then builds no tables.
    """
    env = spec.make_env()
    _check_size(spec, env)
    agents = spec.method_obj.make_agents(env, spec.params, storage=spec.storage)
    if spec.record_signals:
        _attach_recorders(agents, spec, env)
    if remember:
        if len(_INITIAL_ENTRIES) >= _INITIAL_ENTRIES_LIMIT:
            _INITIAL_ENTRIES.clear()
        _INITIAL_ENTRIES[_build_key(spec)] = [ag.learner.table.n_entries for ag in agents]
    return env, agents


def _initial_entries(spec: RunSpec) -> tuple[MultiAgentEnv, list[int]]:
    """The environment of ``spec`` and its agents' initial Q entries, built only if not noted."""
    noted = _INITIAL_ENTRIES.get(_build_key(spec)) if _INITIAL_ENTRIES else None
    if noted is not None:
        return spec.make_env(), list(noted)
    env, agents = prepare(spec)
    return env, [ag.learner.table.n_entries for ag in agents]


def _greedy_dict(rec: TrialRecord | None) -> dict[str, Any] | None:
    if rec is None:
        return None
    return {
        "steps": rec.steps,
        "returns": list(rec.returns),
        "reached": list(rec.reached),
        "success": rec.success,
        "collisions": rec.collisions,
    }


def engine_reason(spec: RunSpec, env: MultiAgentEnv, agents: Sequence[Agent]) -> str | None:
    """Why the runs of ``spec`` cannot take the compiled engine (``None``: they can); see
    :func:`asf.engine.compiled_reason`. Recorded signals keep a run on the Python path too, and
    so do callbacks given to :func:`run_one` (whatever the engine: they watch every trial)."""
    if spec.record_signals:
        return "recording the detector's signals has no compiled counterpart"
    from asf.engine import compiled_reason

    return compiled_reason(env, agents)


def _compiled(
    spec: RunSpec, env: MultiAgentEnv, agents: Sequence[Agent], callbacks: Sequence[Callback]
) -> bool:
    """Whether this run takes the compiled engine (raises for ``engine="compiled"`` when it
    cannot)."""
    if spec.engine == "python":
        return False
    if callbacks:  # they watch every trial: a run with them takes the Python path
        log.debug("engine %s: callbacks keep %s on the Python path", spec.engine, spec.method_name)
        return False
    reason = engine_reason(spec, env, agents)
    if reason is None and spec.engine == "auto":
        # the compiled engine turns the Python tables into arrays and back on every run: for
        # 10^6 rows that costs seconds, more than a short run's steps (benchmarks/run.py, p2);
        # a lazy table holds only the rows touched
        keys = sum(ag.learner.table.n_entries // ag.learner.table.n_actions for ag in agents)
        if keys > AUTO_MAX_KEYS:
            reason = f"{keys:,} Q-table rows: converting them would cost more than compiling saves"
    if reason is None:
        return True
    if spec.engine == "compiled":
        from asf.engine import NotCompilable

        raise NotCompilable(f"--engine compiled: {reason}")
    log.debug("engine auto: the Python path runs %s (%s)", spec.method_name, reason)
    return False


def run_one(spec: RunSpec, run: int, callbacks: Sequence[Callback] = ()) -> RunRecord:
    """Run ``run`` (from 0) of ``spec``."""
    env, agents = prepare(spec)
    seed = run_seed(spec.seed, run)
    rng = np.random.default_rng(seed)
    if _compiled(spec, env, agents, callbacks):
        from asf.engine import run_trials_compiled

        res = run_trials_compiled(
            env, agents, spec.n_trials, rng, max_steps=spec.max_steps, greedy_cap=spec.greedy_cap
        )
    else:
        res = run_trials(
            env,
            agents,
            spec.n_trials,
            rng,
            max_steps=spec.max_steps,
            greedy_cap=spec.greedy_cap,
            callbacks=callbacks,
        )
    signals = None
    if spec.record_signals:
        signals = [
            ag.detector.columns() for ag in agents if isinstance(ag.detector, SignalRecorder)
        ]
    return RunRecord(
        run=run,
        seed=seed,
        steps_per_trial=list(res.steps_per_trial),
        expansions=[e.to_dict() for e in res.expansions],
        q_entries=list(res.q_entries),
        greedy_steps=res.greedy_steps,
        signals=signals,
        returns_per_trial=[list(r) for r in res.returns_per_trial],
        reached_per_trial=[list(r) for r in res.reached_per_trial],
        collisions_per_trial=(
            None if res.collisions_per_trial is None else list(res.collisions_per_trial)
        ),
        greedy=_greedy_dict(res.greedy),
    )


#: ``callbacks(spec, run) -> callbacks of that run`` (see :func:`run_many`).
CallbackFactory = Callable[[RunSpec, int], Sequence[Callback]]


def _task(
    job: tuple[int, RunSpec, int, CallbackFactory | None],
) -> tuple[int, RunRecord]:
    i, spec, r, factory = job
    return i, run_one(spec, r, factory(spec, r) if factory is not None else ())


#: How often (seconds) a worker's watchdog checks that its parent is still there.
WATCHDOG_INTERVAL = 0.5
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (a dead process not yet reaped)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, someone else's
        pass
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except FileNotFoundError:
        return not sys.platform.startswith("linux")
    except OSError:  # no /proc here: trust kill(0)
        return True
    # "pid (comm) state ...": comm may hold spaces and parentheses, the state follows the last ")"
    fields = stat[stat.rfind(b")") + 1 :].split()
    return not fields or fields[0] not in (b"Z", b"X")


def _parent_gone(parent: int, ppid: int) -> bool:
    # A process whose parent died is handed to init (or a subreaper): its ppid changes. When
    # ``parent`` is not the ppid (a fork server's workers), whether it still exists is looked at.
    return os.getppid() != ppid or (parent != ppid and not _pid_alive(parent))


def _set_pdeathsig() -> bool:
    """Ask Linux to SIGKILL this process when its parent dies (``PR_SET_PDEATHSIG``).

    Returns whether the request was accepted (never on other systems). The signal follows the
    thread that created the process: workers are made by the thread that calls :func:`run_many`
    (which waits for them) or by the pool's own thread while the pool lives.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        prctl = libc.prctl
        prctl.restype = ctypes.c_int
        ok = prctl(
            ctypes.c_int(_PR_SET_PDEATHSIG),
            ctypes.c_ulong(signal.SIGKILL),
            ctypes.c_ulong(0),
            ctypes.c_ulong(0),
            ctypes.c_ulong(0),
        )
    except (OSError, AttributeError, TypeError, ValueError):  # pragma: no cover - no libc
        return False
    return bool(ok == 0)


def _start_watchdog(parent: int, ppid: int, interval: float = WATCHDOG_INTERVAL) -> None:
    """A daemon thread ending this process (``os._exit(1)``) once ``parent`` is gone.

    Every ``interval`` seconds it checks that this process's parent is still ``ppid`` and, if
    ``parent`` is another process (workers made by a fork server), that ``parent`` still exists.
    """

    def watch() -> None:
        while True:
            time.sleep(interval)
            if _parent_gone(parent, ppid):
                os._exit(1)

    threading.Thread(target=watch, name="asf-parent-watchdog", daemon=True).start()


def _die_with_parent(parent: int) -> None:
    """Make sure this worker does not outlive the process ``parent`` that started the pool.

    Linux's parent-death signal where available (immediate, even when the parent is SIGKILLed),
    and everywhere a watchdog thread checking every :data:`WATCHDOG_INTERVAL` seconds.
    """
    ppid = os.getppid()
    if ppid != parent and not _pid_alive(parent):
        # The parent died before this process could look: it was handed to init already.
        os._exit(1)
    if _set_pdeathsig() and os.getppid() != ppid:
        # The parent died before the request took effect: no signal will come.
        os._exit(1)
    _start_watchdog(parent, ppid)


def _worker_init(parent: int | None = None) -> None:
    """Initializer of the pool's workers; ``parent``: the pid of the process running the pool."""
    # The main process alone handles Ctrl-C and SIGTERM; it stops the workers (Pool.terminate,
    # which sends them SIGTERM: its default action, not a handler inherited through fork).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if parent is not None:
        _die_with_parent(parent)


def available_cpus() -> int:
    """CPUs this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


class RunsInterrupted(KeyboardInterrupt):
    """Raised by :func:`run_many` on Ctrl-C or SIGTERM; ``records`` holds every finished run.

    Attributes
    ----------
    records : list of list of RunRecord
        ``records[i]``: the finished runs of ``specs[i]``, in run order (maybe with gaps).
    complete : list of bool
        Whether every run of ``specs[i]`` finished.
    signal : signal.Signals
        What stopped the runs: ``SIGINT`` (Ctrl-C, or a ``KeyboardInterrupt`` raised by a
        callback) or ``SIGTERM``. A command exits with ``128 + signal`` (130 or 143).
    """

    def __init__(
        self,
        records: list[list[RunRecord]],
        complete: list[bool],
        *,
        signal: signal.Signals = signal.SIGINT,
    ) -> None:
        sig = _Signals(signal)
        super().__init__("interrupted" if sig == _Signals.SIGINT else f"interrupted by {sig.name}")
        self.records = records
        self.complete = complete
        self.signal = sig


_Signals = signal.Signals


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread while :func:`run_many` runs."""


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _restore(signum: int, previous: Any) -> None:
    # getsignal gives None for a handler not installed from Python: the default is the best guess
    signal.signal(signum, signal.SIG_DFL if previous is None else previous)


def _as_default_in_child(owner: int, signum: int) -> bool:
    """In a process forked from ``owner`` before its initializer ran: act as by default."""
    if os.getpid() == owner:
        return False
    if signum == signal.SIGTERM:
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
    return True


@contextlib.contextmanager
def _sigterm_interrupts() -> Iterator[None]:
    """While in the block, SIGTERM raises :class:`_Terminated` (a ``KeyboardInterrupt``).

    Only in the main thread (the only one Python runs signal handlers in); the previous handler
    is restored at the end. A second SIGTERM while the first is being handled is ignored.
    """
    if not _in_main_thread():
        yield
        return
    owner = os.getpid()
    fired = False

    def on_sigterm(signum: int, _frame: FrameType | None) -> None:
        nonlocal fired
        if _as_default_in_child(owner, signum) or fired:
            return
        fired = True
        raise _Terminated

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        yield
    finally:
        _restore(signal.SIGTERM, previous)


class _Pending:
    """The first signal received while signals were deferred (``None``: none)."""

    signum: int | None = None

    def deliver(self) -> None:
        """Raise the signal again, now that its handler is back (a no-op without one)."""
        if self.signum is not None:
            signum, self.signum = self.signum, None
            signal.raise_signal(signum)


#: Seconds between checks for a lost interruption while waiting for results.
_POLL = 0.1


class _Seen:
    """What the SIGINT and SIGTERM handlers wrapped by :func:`_signals_seen` did.

    ``signum`` is the last signal whose handler ran; ``raised`` a signal whose handler raised
    (``None``: none). Python drops an exception that a signal handler raises while a garbage
    collector callback or a ``__del__`` runs (it only prints "Exception ignored"), so a loop that
    waits for results calls :meth:`check` to raise such a lost interruption again.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self.raised: int | None = None

    def check(self) -> None:
        """Raise the interruption whose exception was lost, if there is one: a
        :class:`_Terminated` for SIGTERM, a ``KeyboardInterrupt`` for SIGINT."""
        if self.raised is None:
            return
        signum, self.raised = self.raised, None
        if signum == signal.SIGTERM:
            raise _Terminated
        raise KeyboardInterrupt


@contextlib.contextmanager
def _signals_seen(seen: _Seen) -> Iterator[None]:
    """While in the block, SIGINT's and SIGTERM's Python handlers note in ``seen`` the signal
    and whether they raised (main thread only; the handlers are put back after the block)."""
    if not _in_main_thread():
        yield
        return
    saved: dict[int, Any] = {}

    def wrap(handler: Callable[[int, FrameType | None], Any]) -> Any:
        def noting(signum: int, frame: FrameType | None) -> Any:
            seen.signum = signum
            try:
                return handler(signum, frame)
            except BaseException:
                seen.raised = signum
                raise

        return noting

    try:
        for signum in (signal.SIGINT, signal.SIGTERM):
            handler = signal.getsignal(signum)
            if callable(handler):
                saved[signum] = handler
                signal.signal(signum, wrap(handler))
        yield
    finally:
        for saved_signum, previous in saved.items():
            signal.signal(saved_signum, previous)


@contextlib.contextmanager
def _signals_deferred() -> Iterator[_Pending]:
    """SIGINT and SIGTERM are recorded, not acted on, inside the block (main thread only).

    For what must not be cut in the middle: starting the pool (a ``KeyboardInterrupt`` inside
    ``Pool()`` would leave started workers without a pool to stop them) and stopping it. An
    ignored signal stays ignored.
    """
    pending = _Pending()
    if not _in_main_thread():
        yield pending
        return
    owner = os.getpid()

    def record(signum: int, _frame: FrameType | None) -> None:
        if not _as_default_in_child(owner, signum) and pending.signum is None:
            pending.signum = signum

    saved: dict[int, Any] = {}
    try:
        for signum in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(signum) is not signal.SIG_IGN:
                saved[signum] = signal.signal(signum, record)
        yield pending
    finally:
        for saved_signum, previous in saved.items():
            _restore(saved_signum, previous)


_Job = TypeVar("_Job")
_Out = TypeVar("_Out")


def _next_result(results: Any, seen: _Seen) -> Any:
    """The next result of a pool's ``imap_unordered``, waiting in steps of :data:`_POLL` and
    raising an interruption whose exception Python dropped meanwhile (:meth:`_Seen.check`)."""
    while True:
        try:
            return results.next(timeout=_POLL)
        except multiprocessing.TimeoutError:
            seen.check()


def _run_pool(
    n: int,
    jobs: Sequence[_Job],
    collect: Callable[[_Out], None],
    task: Callable[[_Job], _Out],
) -> None:
    """``task(job)`` for every job on a pool of ``n`` workers, ``collect(out)`` as each finishes.

    ``task`` must pickle (a module-level function). On any exception (Ctrl-C, SIGTERM, a failing
    task or ``collect``) the workers are stopped at once (``Pool.terminate``) before it
    propagates. The workers ignore SIGINT and die with this process, even when it is SIGKILLed
    (:func:`_die_with_parent`).
    """
    ctx = multiprocessing.get_context()
    with _signals_deferred() as pending:
        pool = ctx.Pool(n, initializer=_worker_init, initargs=(os.getpid(),))
    seen = _Seen()
    try:
        with _signals_seen(seen):
            pending.deliver()  # a signal that came while the pool started acts now
            results = pool.imap_unordered(task, jobs, chunksize=1)
            for _ in range(len(jobs)):
                collect(_next_result(results, seen))
                seen.check()
    except BaseException:
        with _signals_deferred():  # another Ctrl-C must not leave the workers half-stopped
            pool.terminate()
            pool.join()
        raise
    pool.close()
    pool.join()


def _cap_workers(workers: int) -> int:
    """``workers``, validated, and at most the CPUs available (with a warning when cut)."""
    positive_int("workers")(None, None, workers)
    cpus = available_cpus()
    if workers > cpus:  # more processes than CPUs only share them, and each costs memory
        log.warning("%d workers asked for, %d CPUs available: using %d", workers, cpus, cpus)
        return cpus
    return workers


def _interrupt_signal(exc: KeyboardInterrupt) -> signal.Signals:
    """The signal a ``KeyboardInterrupt`` caught around runs stands for."""
    if isinstance(exc, RunsInterrupted):
        return exc.signal
    return signal.SIGTERM if isinstance(exc, _Terminated) else signal.SIGINT


def run_many(
    specs: Sequence[RunSpec],
    workers: int = 1,
    on_done: Callable[[int, list[RunRecord]], None] | None = None,
    on_run: Callable[[int, RunRecord], None] | None = None,
    callbacks: CallbackFactory | None = None,
) -> list[list[RunRecord]]:
    """Every run of every spec; ``workers > 1`` uses that many processes.

    Parameters
    ----------
    specs : sequence of RunSpec
    workers : int, default 1
        Worker processes (1: run in this process). The records do not depend on it. Processes
        start with the platform's default method; where that is "spawn" or "forkserver" (macOS,
        Windows, Python >= 3.14), call this from under ``if __name__ == "__main__":``.
    on_done : callable, optional
        Called as ``on_done(i, records)`` as soon as every run of ``specs[i]`` is done.
    on_run : callable, optional
        Called as ``on_run(i, record)`` after every finished run (progress), after ``on_done``
        when that run was the last of ``specs[i]``.
    callbacks : callable, optional
        ``callbacks(spec, run) -> sequence of Callback``: the callbacks of run ``run`` of
        ``spec``, made where the run runs (in its worker process), e.g.
        ``lambda spec, r: [CSVLogger(f"log-{spec.method_name}-{r}.csv")]``. With workers it is
        sent to them, so it must pickle: a module-level function or an instance of a
        module-level class. Callbacks observe only: the records do not change.

    Returns
    -------
    list of list of RunRecord
        ``out[i][r]`` is run ``r`` of ``specs[i]``.

    Raises
    ------
    RunsInterrupted
        On Ctrl-C (``KeyboardInterrupt``) or SIGTERM: the workers are stopped at once and the
        exception carries the runs that finished and the signal (its ``signal`` attribute).
        Called from the main thread, ``run_many`` handles SIGTERM while it runs (the previous
        handler is back when it returns or raises). Worker processes never outlive the calling
        process, even when it is killed with SIGKILL.
    """
    workers = _cap_workers(workers)
    jobs = [(i, spec, r, callbacks) for i, spec in enumerate(specs) for r in range(spec.n_runs)]
    got: list[dict[int, RunRecord]] = [{} for _ in specs]

    def collect(i: int, rec: RunRecord) -> None:
        got[i][rec.run] = rec
        # on_done first: an interrupt in on_run (a progress bar's update) must not leave a
        # configuration that finished (complete in RunsInterrupted) without its on_done.
        if len(got[i]) == specs[i].n_runs and on_done is not None:
            on_done(i, [got[i][r] for r in range(specs[i].n_runs)])
        if on_run is not None:
            on_run(i, rec)

    def ordered() -> list[list[RunRecord]]:
        return [[g[r] for r in sorted(g)] for g in got]

    try:
        with _sigterm_interrupts():
            if workers == 1 or len(jobs) <= 1:
                for job in jobs:
                    collect(*_task(job))
            else:
                _run_pool(min(workers, len(jobs)), jobs, lambda out: collect(*out), _task)
    except KeyboardInterrupt as exc:
        sig = _interrupt_signal(exc)
        done = ordered()
        complete = [len(d) == s.n_runs for d, s in zip(done, specs, strict=True)]
        log.info("interrupted (%s): %d runs had finished", sig.name, sum(len(d) for d in done))
        raise RunsInterrupted(done, complete, signal=sig) from None
    return ordered()


def make_results(spec: RunSpec, records: Sequence[RunRecord], *, partial: bool = False) -> Results:
    """The :class:`Results` of ``spec`` from its run records.

    With ``partial=True`` the records may be fewer than ``spec.n_runs`` (an interrupted
    command); the file says so.
    """
    env, initial = _initial_entries(spec)
    layout = env.layout.render() if isinstance(env, GridWorld) and env.layout.is_ascii else None
    info: dict[str, Any] = {
        "type": class_path(type(env)),
        "n_agents": env.n_agents,
        "state_sizes": list(env.state_sizes),
        "n_actions": list(env.n_actions),
    }
    if isinstance(env, GridWorld):
        info.update(
            height=env.layout.height,
            width=env.layout.width,
            step_reward=env.step_reward,
            collision_reward=env.collision_reward,
            goal_reward=env.goal_reward,
            block_other_goals=env.block_other_goals,
        )
        if not env.default_rules:  # beyond the default rules: record all of them
            info.update(env.rules())
    method = spec.method_obj
    return Results(
        world=spec.world,
        layout=layout,
        layout_file=spec.layout_file if spec.layout is not None else None,
        method=spec.method_name,
        method_description=method.description,
        params=spec.all_params(),
        seed=spec.seed,
        seed_derivation=SEED_DERIVATION,
        env=info,
        q_entries_initial=initial,
        runs=list(records),
        config=spec.config(),
        partial=partial or len(records) != spec.n_runs,
        n_runs_planned=spec.n_runs,
    )
