"""The ``asf`` command line: ``asf run``, ``compare``, ``reproduce``, ``methods``, ``export``,
``replay``.

A method's parameters become options ``--name`` (underscores as hyphens) with their types,
defaults and help taken from the components' own declarations (:mod:`asf.components`), so a
user's method gets options the same way as the built-ins. ``asf run --method NAME --help``
shows the options of that method only, and an option the chosen method does not use exits with
status 2, naming the method's parameters. Bad input ends with exit status 2 and one line on
stderr that says what is wrong and what is allowed; everything is checked before the first run,
and outputs are written atomically. Ctrl-C stops cleanly: the runs that finished are written,
marked partial, and the exit status is 130. See ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import logging
import os
import shlex
import signal
import sys
import time
import types
import typing
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, Literal, NoReturn

from asf._files import read_text_capped
from asf._version import __version__
from asf.envs import (
    RULE_PRESETS,
    WORLD_NAMES,
    Layout,
    WorldFileError,
    parse_rules,
    read_world_file,
)
from asf.experiments.compare import result_file_name, write_finished
from asf.experiments.experiment import ExperimentError, experiment_toml, load_experiment
from asf.experiments.methods import (
    Method,
    MethodParameter,
    available_methods,
    class_path,
    get_method,
    method_parameter_names,
)
from asf.experiments.output import Output, OutputError, OutputLockedError, check_out
from asf.experiments.parallel import (
    ENGINES,
    MAX_RUNS,
    MAX_STEPS,
    MAX_TRIALS,
    STORAGES,
    RunsInterrupted,
    RunSpec,
    available_cpus,
    engine_reason,
    make_results,
    prepare,
)
from asf.experiments.parallel import run_many as _run_many
from asf.experiments.progress import Progress, format_duration
from asf.experiments.results import write_results, write_text_atomic
from asf.experiments.saved_agents import SaveAgents
from asf.experiments.summary import check_claims, config_stats, verdict_counts

__all__ = ["UsageError", "main"]

#: Exit status for bad input (as argparse's).
EXIT_USAGE = 2
#: Exit status after Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130
#: Exit status after SIGTERM (128 + SIGTERM).
EXIT_TERMINATED = 143


class UsageError(Exception):
    """Bad input found after parsing; ``main`` prints it as one line and exits with status 2."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line: ``prog: error: message (see prog --help)``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)  # --w must never mean --workers
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        self.exit(
            EXIT_USAGE, f"{self.prog}: error: {_one_line(message)} (see {self.prog} --help)\n"
        )


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


# --- option types ----------------------------------------------------------------------------


#: Largest integer any option takes (the machine's 64-bit range).
MAX_INT = 2**63 - 1
#: Default --budget: the most joint steps a command may plan, runs × (trials × max-steps +
#: greedy-cap) summed over its configurations (at ~5 µs a step, about 14 hours on one core).
BUDGET = 10_000_000_000


def _rules_type(text: str) -> str:
    try:
        parse_rules(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _int_type(
    name: str, minimum: int | None = None, maximum: int = MAX_INT
) -> Callable[[str], int]:
    def parse(text: str) -> int:
        if len(text) > 40:
            raise argparse.ArgumentTypeError(
                f"expected an integer up to {maximum:,}, got {text[:20]!r}..."
            )
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if minimum is not None and value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {value}")
        if value > maximum:
            raise argparse.ArgumentTypeError(f"must be at most {maximum:,}, got {value:,}")
        return value

    parse.__name__ = name
    return parse


def _float_type(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def _optional(parse: Callable[[str], Any]) -> Callable[[str], Any]:
    def opt(text: str) -> Any:
        return None if text.lower() == "none" else parse(text)

    return opt


def _parser_for(hint: Any, name: str) -> tuple[Callable[[str], Any] | None, list[Any] | None]:
    """The argparse ``type`` and ``choices`` for a field of type ``hint``."""
    origin = typing.get_origin(hint)
    if origin is typing.Literal:
        return None, list(typing.get_args(hint))
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:
            parse, choices = _parser_for(args[0], name)
            return _optional(parse or str), choices
        return str, None
    if hint is int:
        return _int_type(name), None
    if hint is float:
        return _float_type, None
    return str, None


# --- method parameters as options -------------------------------------------------------------


def _flag(name: str) -> str:
    return f"--{name.replace('_', '-')}"


def _add_param_options(
    parser: argparse.ArgumentParser,
    methods: Sequence[Method],
    title: str,
    *,
    lenient: bool = False,
) -> list[MethodParameter]:
    """Options for the parameters of ``methods`` (their union, first declaration wins).

    ``lenient`` (the first pass over every registered method): values are read as text, so
    that one method's type never rejects another method's value; the second pass checks them.
    """
    group = parser.add_argument_group(title)
    seen: dict[str, MethodParameter] = {}
    for m in methods:
        for mp in m.parameters():
            seen.setdefault(mp.name, mp)
    for mp in seen.values():
        users = [m.name for m in methods if any(p.name == mp.name for p in m.parameters())]
        flags = [_flag(mp.name)]
        if "_" in mp.name:
            flags.append(f"--{mp.name}")
        defaults = {repr(m.resolve()[mp.name]) for m in methods if m.name in users}
        default = " / ".join(sorted(defaults))
        whose = f"; {', '.join(users)}" if len(methods) > 1 and len(users) < len(methods) else ""
        help_text = f"{mp.help} ({mp.role}{whose}; default: {default})".replace("%", "%%")
        hint = mp.type
        if hint is bool:
            group.add_argument(
                *flags,
                dest=f"p_{mp.name}",
                action=argparse.BooleanOptionalAction,
                default=argparse.SUPPRESS,  # absent when not given (None is a value: "none")
                help=help_text,
            )
            continue
        parse, choices = _parser_for(hint, mp.name)
        if mp.parameter.choices is not None:
            choices = list(mp.parameter.choices)
        if lenient:
            parse, choices = str, None
        group.add_argument(
            *flags,
            dest=f"p_{mp.name}",
            type=parse or str,
            choices=choices,
            default=argparse.SUPPRESS,
            metavar=mp.name.upper() if choices is None else None,
            help=help_text,
        )
    return list(seen.values())


def _given_params(args: argparse.Namespace) -> dict[str, Any]:
    """The method parameters given on the command line (``--drift none`` gives ``None``)."""
    return {k[2:]: v for k, v in vars(args).items() if k.startswith("p_")}


def _for_method(method: Method, given: dict[str, Any]) -> dict[str, Any]:
    names = {mp.name for mp in method.parameters()}
    return {k: v for k, v in given.items() if k in names}


def _reject_unused(
    extras: Sequence[str], methods: Sequence[Method], parser: argparse.ArgumentParser
) -> None:
    """Leftover options: a parameter of another method gets a line naming these methods'."""
    if not extras:
        return
    known = method_parameter_names()
    for token in extras:
        if not token.startswith("--"):
            continue
        name = token[2:].split("=", 1)[0].replace("-", "_")
        if name.startswith("no_") and name[3:] in known:
            name = name[3:]
        if name in known:
            names = sorted({mp.name for m in methods for mp in m.parameters()})
            which = ", ".join(m.name for m in methods)
            listed = ", ".join(_flag(n) for n in names) or "none"
            raise UsageError(
                f"{token.split('=', 1)[0]} is not a parameter of method {which}; its "
                f"parameters: {listed}"
            )
    parser.error(f"unrecognized arguments: {' '.join(extras)}")


# --- shared options --------------------------------------------------------------------------


def _add_engine_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="auto",
        help="compiled: the compiled engine (the fast extra, numba), refused if a part has no "
        "compiled counterpart; python: the Python path; auto (default): compiled where every "
        "part can be, else Python. The records are the same bit for bit",
    )


def _add_run_options(p: argparse.ArgumentParser, out_default: str) -> None:
    p.add_argument(
        "--runs",
        type=_int_type("runs", 1, MAX_RUNS),
        default=None,
        help="independent runs per configuration (default: 25)",
    )
    p.add_argument(
        "--trials",
        type=_int_type("trials", 1, MAX_TRIALS),
        default=None,
        help="learning trials per run (default: 100)",
    )
    p.add_argument(
        "--seed",
        type=_int_type("seed", 0),
        default=None,
        help="base seed; run r uses a seed derived from it and r (default: 0)",
    )
    p.add_argument(
        "--workers",
        type=_int_type("workers", 1),
        default=None,
        help="worker processes; results do not depend on it "
        f"(default: the CPUs available, here {available_cpus()})",
    )
    p.add_argument(
        "--out", metavar="DIR", default=None, help=f"output folder (default: {out_default})"
    )
    p.add_argument(
        "--max-steps",
        dest="max_steps",
        type=_int_type("max-steps", 1, MAX_STEPS),
        default=None,
        help="step cap of a learning trial (default: 1000)",
    )
    p.add_argument(
        "--greedy-cap",
        dest="greedy_cap",
        type=_int_type("greedy-cap", 1, MAX_STEPS),
        default=None,
        help="step cap of the final greedy trial (ε = 0, learning off) after the last "
        "trial; it succeeds if every agent reaches its goal within it (default: 100)",
    )
    p.add_argument(
        "--storage", choices=STORAGES, default=None, help="Q-table backend (default: dense)"
    )
    _add_engine_option(p)
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an --out folder that holds results already (without it, such a folder is "
        "refused before anything runs; the new folder replaces the old one whole)",
    )
    p.add_argument(
        "--budget",
        type=_int_type("budget", 1),
        default=BUDGET,
        metavar="STEPS",
        help="refuse a command that could take more joint steps than this, counted as runs × "
        f"(trials × max-steps + greedy-cap) over its configurations (default: {BUDGET:,})",
    )
    p.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        help="no progress bar (it is shown only when stderr is a terminal anyway)",
    )
    p.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        help="log what the library does (the 'asf' logger, level INFO) on stderr",
    )


def _env_kwarg(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep or not key.isidentifier():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE with KEY a name, got {text!r}")
    try:
        parsed = json.loads(value)
    except json.JSONDecodeError:
        parsed = value
    if _has_null(parsed):
        # experiment.toml could not repeat it (TOML has no null): refuse rather than drop it
        raise argparse.ArgumentTypeError(
            f"{key}: null cannot be recorded in an experiment file; leave the argument out to "
            "use the factory's default"
        )
    return key, parsed


def _has_null(value: Any) -> bool:
    if value is None:
        return True
    if isinstance(value, dict):
        return any(_has_null(v) for v in value.values())
    if isinstance(value, list):
        return any(_has_null(v) for v in value)
    return False


def _add_world_options(p: argparse.ArgumentParser, *, required: bool = False) -> None:
    where = p.add_mutually_exclusive_group(required=required)
    where.add_argument(
        "--world",
        metavar="NAME",
        choices=sorted(WORLD_NAMES),
        help="a named world: a, b, c are the paper's Figure 2; isr, tunnel2goal, cmu, "
        "tunnel2goal-3 the CQ-learning mazes (with the cq rules); all: "
        + ", ".join(sorted(WORLD_NAMES)),
    )
    where.add_argument(
        "--layout",
        metavar="FILE",
        help="an ASCII layout file: '.' free, '#' obstacle, digits 0-9 agents' "
        "starts, letters a-j their goals",
    )
    where.add_argument(
        "--world-file",
        metavar="FILE",
        help="a world file (TOML): grid, agents' starts and goals, thin walls, rules "
        "(docs/environments.md)",
    )
    p.add_argument(
        "--rules",
        metavar="RULES",
        type=_rules_type,
        help="the grid world's rules: a preset ("
        + ", ".join(sorted(RULE_PRESETS))
        + ") in place of its own, KEY=VALUE overrides (goal_reward=100,stay=false), or both "
        "(cq,collision_reward=-5)",
    )
    where.add_argument(
        "--env",
        metavar="MODULE:FACTORY",
        help="a callable returning an asf MultiAgentEnv or a PettingZoo ParallelEnv "
        "(the current folder is importable)",
    )
    p.add_argument(
        "--env-arg",
        dest="env_args",
        metavar="KEY=VALUE",
        type=_env_kwarg,
        action="append",
        default=[],
        help="a keyword argument of --env's factory (VALUE read as JSON, else as text); repeat",
    )


_RUN_DEFAULTS = {
    "n_runs": 25,
    "n_trials": 100,
    "seed": 0,
    "max_steps": 1000,
    "greedy_cap": 100,
    "storage": "dense",
}


def _run_overrides(args: argparse.Namespace) -> dict[str, Any]:
    return {
        "n_runs": args.runs,
        "n_trials": args.trials,
        "seed": args.seed,
        "max_steps": args.max_steps,
        "greedy_cap": args.greedy_cap,
        "storage": args.storage,
    }


def _run_settings(args: argparse.Namespace) -> dict[str, Any]:
    given = {k: v for k, v in _run_overrides(args).items() if v is not None}
    return {**_RUN_DEFAULTS, **given}


def _parser(
    command: str | None = None, methods: Sequence[Method] = (), *, lenient: bool = False
) -> argparse.ArgumentParser:
    p = _Parser(
        prog="asf",
        description="Multi-agent Q(λ) learning with adaptive state focus (Buşoniu, De Schutter "
        "& Babuška, 2005): run methods on worlds, compare them, reproduce the paper.",
    )
    p.add_argument("--version", action="version", version=f"asf {__version__}")
    sub = p.add_subparsers(
        dest="command",
        required=True,
        metavar="{run,compare,reproduce,sweep,report,methods,export,replay}",
    )
    note = (
        "A method's own parameters are listed with --method NAME --help; asf methods lists "
        "every method."
    )

    run = sub.add_parser(
        "run",
        help="run one method (or an experiment file's methods) and write results.json",
        description="Run a method on an environment, several runs with derived seeds, and "
        "write DIR/results.json (format: docs/results-format.md) and DIR/experiment.toml, "
        "which repeats the runs. With an experiment file, its methods each write "
        "results-<method>.json. " + note,
    )
    run.add_argument("experiment", nargs="?", metavar="EXPERIMENT.toml", help="experiment file")
    _add_world_options(run)
    run.add_argument(
        "--method",
        metavar="NAME",
        help="a registered method (asf methods lists them) or package.module:name of a Method",
    )
    run.add_argument(
        "--record-signals",
        dest="record_signals",
        action="store_true",
        default=None,
        help="store every agent's ΔQ detector signals in the results "
        "(baselines get ASF's detector as an observer; runs are unchanged)",
    )
    run.add_argument(
        "--save-agents",
        dest="save_agents",
        action="store_true",
        help="save every run's agents at the end of the run into DIR/agents/<method>-run<r>.npz "
        "(read them with asf.load_agents; docs/saved-agents.md)",
    )
    _add_run_options(run, "results/<env>-<method>")

    cmp_ = sub.add_parser(
        "compare",
        help="several methods on one environment: results-<method>.json, compare.png, compare.md, "
        "maps-<method>.png, policy-<method>.png",
        description="Run several methods on one environment with the same seeds and write "
        "results-<method>.json, a figure (compare.png) and a table with steps, returns, "
        "expansions and Q entries side by side (compare.md) into DIR; on a grid world also each "
        "method's expansion maps (maps-<method>.png) and greedy policies (policy-<method>.png) "
        "of one run. Needs matplotlib. " + note,
    )
    cmp_.add_argument("experiment", nargs="?", metavar="EXPERIMENT.toml", help="experiment file")
    _add_world_options(cmp_)
    cmp_.add_argument(
        "--methods",
        nargs="+",
        default=None,
        metavar="METHOD",
        help="methods to compare: registered names or package.module:name (default: asf "
        "region agentwise)",
    )
    cmp_.add_argument(
        "--format",
        default="png",
        metavar="FMT[,FMT]",
        help="figure formats, among png, svg, pdf (default: png)",
    )
    cmp_.add_argument(
        "--no-maps",
        dest="maps",
        action="store_false",
        help="leave out the expansion maps and greedy policies (maps-<method>.png, "
        "policy-<method>.png)",
    )
    cmp_.add_argument(
        "--maps-run",
        dest="maps_run",
        type=_int_type("maps-run", 0),
        default=0,
        metavar="R",
        help="the run whose agents the maps show, run again from its seed after the runs "
        "(default: 0)",
    )
    _add_run_options(cmp_, "results/compare-<env>")

    rep = sub.add_parser(
        "reproduce",
        help="the paper's worlds × methods: results files, figure1.png, figure3.png, summary.md",
        description="Run the three paper worlds (a, b, c) × the three methods (single, full, "
        "asf) and write results-<world>-<method>.json, figure1.png, figure3.png and summary.md "
        "into DIR; then the same runs continued to --horizon trials "
        "(N-trials/results-<world>-<method>.json, N-trials/figure3.png, a second part of "
        "summary.md). Needs matplotlib (the plot extra).",
    )
    rep.add_argument(
        "--format",
        default="png",
        metavar="FMT[,FMT]",
        help="figure formats, among png, svg, pdf (default: png)",
    )
    rep.add_argument(
        "--horizon",
        type=_int_type("horizon", 0, MAX_TRIALS),
        default=None,
        metavar="N",
        help="trials of the second part, the same runs continued (more than --trials; 0 leaves "
        "it out; default: 300, or none when --trials is 300 or more)",
    )
    _add_run_options(rep, "results/reproduce")

    _add_sweep_parser(sub)
    _add_report_parser(sub)

    met = sub.add_parser(
        "methods",
        help="list every method with its components and parameters",
        description="List the registered methods (built-in and from the asf.methods entry "
        "points), or the given ones (names or package.module:name), with their components, "
        "parameters and defaults.",
    )
    met.add_argument("names", nargs="*", metavar="METHOD")

    exp = sub.add_parser(
        "export",
        help="results files as one tidy CSV (one row per run × trial)",
        description="Write the runs of a results file, or of every results file in a folder, "
        "as one CSV table: one row per run × trial with method, run, seed, trial, steps, "
        "return and more (asf.experiments.load gives the same table). Needs pandas.",
    )
    exp.add_argument("path", metavar="PATH", help="a results file or a folder of them")
    exp.add_argument("--csv", metavar="FILE", required=True, help="the CSV file to write")

    _add_replay_parser(sub)

    if command == "reproduce":
        _add_param_options(rep, methods, "parameters of single, full and asf", lenient=lenient)
    elif command == "run" and methods:
        names = ", ".join(m.name for m in methods)
        _add_param_options(run, methods, f"parameters of method {names}", lenient=lenient)
    elif command == "compare" and methods:
        _add_param_options(cmp_, methods, "parameters of the methods compared", lenient=lenient)
    return p


# --- helpers ---------------------------------------------------------------------------------


def _methods_named(names: Sequence[str]) -> list[Method]:
    out = []
    for n in names:
        try:
            out.append(get_method(n))
        except (ValueError, TypeError) as exc:
            raise UsageError(_one_line(exc)) from None
    return out


def _stage1(argv: Sequence[str]) -> tuple[str | None, list[Method], Any]:
    """Which subcommand, which methods, which experiment file (before the full parse)."""
    command = next((a for a in argv if not a.startswith("-")), None)
    if command not in ("run", "compare", "reproduce"):
        return command, [], None
    every = [m for m, _src in available_methods().values()]
    known, unknown = _parser(command, every, lenient=True).parse_known_args(
        [a for a in argv if a not in ("-h", "--help")]
    )
    if command == "reproduce":
        return command, _methods_named(["single", "full", "asf"]), None
    experiment = None
    path = known.experiment
    if path is not None:
        if not path.endswith(".toml") and not os.path.isfile(path):  # (never raises)
            if any(u.startswith("-") for u in unknown):
                raise UsageError(f"unrecognized arguments: {' '.join([*unknown, path])}")
            raise UsageError(f"{path!r} is not an experiment file (EXPERIMENT.toml)")
        try:
            experiment = load_experiment(path)
        except FileNotFoundError:
            raise UsageError(f"experiment file {path!r} does not exist") from None
        except (ExperimentError, OSError) as exc:
            raise UsageError(_one_line(exc)) from None
        names = [m for m, _p in experiment.methods]
    elif command == "run":
        names = [known.method] if known.method is not None else []
    else:
        names = known.methods or ["asf", "region", "agentwise"]
    return command, _methods_named(names), experiment


def _formats(text: str) -> list[str]:
    from asf.experiments.plots import parse_formats

    try:
        return parse_formats(text)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


#: Largest layout file read (a 1000 × 1000 grid is about 1 MB).
MAX_LAYOUT_BYTES = 4 * 1024 * 1024


def _read_layout(path: str) -> str:
    """The text of a layout file: a regular file, at most MAX_LAYOUT_BYTES, UTF-8."""
    try:
        text = read_text_capped(path, MAX_LAYOUT_BYTES, "layout file")
    except FileNotFoundError:
        raise UsageError(f"layout file {path!r} does not exist") from None
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise UsageError(f"cannot read layout file {path!r}: {exc.strerror or exc}") from None
    try:
        Layout.parse(text)
    except ValueError as exc:
        raise UsageError(f"invalid layout in {path!r}: {_one_line(exc)}") from None
    return text


def _check_out(out: Path, force: bool = False) -> None:
    """Fail early if ``out`` cannot become an output folder (:func:`check_out`)."""
    try:
        check_out(out, force=force)
    except (OutputError, OutputLockedError) as exc:
        raise UsageError(str(exc)) from None


@contextlib.contextmanager
def _output(out: Path, args: argparse.Namespace) -> Iterator[Output]:
    """:class:`Output` for ``out``, its refusals as usage errors."""
    try:
        o = Output(out, force=args.force).__enter__()
    except (OutputError, OutputLockedError) as exc:
        raise UsageError(str(exc)) from None
    try:
        yield o
    except BaseException as exc:
        o.__exit__(type(exc), exc, exc.__traceback__)  # cleans up; never swallows
        raise
    else:
        o.__exit__(None, None, None)


def _checked(build: Callable[[], Any], what: str) -> Any:
    try:
        return build()
    except (ValueError, TypeError) as exc:
        raise UsageError(f"{what}: {_one_line(exc)}") from None


def _workers(args: argparse.Namespace) -> int:
    cpus = available_cpus()
    if args.workers is None:
        return cpus
    if args.workers > cpus:
        raise UsageError(
            f"--workers {args.workers}: at most {cpus}, the CPUs available to this process "
            "(more workers than CPUs only share them)"
        )
    return int(args.workers)


def _check_budget(args: argparse.Namespace, specs: Sequence[RunSpec]) -> None:
    """Refuse a plan larger than --budget joint steps, before anything runs."""
    steps = sum(s.n_runs * (s.n_trials * s.max_steps + s.greedy_cap) for s in specs)
    if steps > args.budget:
        raise UsageError(
            f"this command could take up to {steps:,} joint steps (runs × (trials × max-steps "
            f"+ greedy-cap)), more than --budget {args.budget:,}; lower --runs, --trials or "
            "--max-steps, or raise --budget"
        )


def _cpu_seconds() -> float:
    """CPU time of this process and of its finished children (the worker processes)."""
    try:
        import resource
    except ImportError:  # pragma: no cover - not on Unix
        return time.process_time()
    me, kids = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _where(args: argparse.Namespace) -> tuple[dict[str, Any], str]:
    """The environment arguments of a RunSpec and a short name."""
    if args.env_args and args.env is None:
        raise UsageError("--env-arg is an argument of --env's factory; give --env too")
    rules = getattr(args, "rules", None)
    if rules is not None and args.env is not None:
        raise UsageError("--rules applies to grid worlds, not to --env's environment")
    extra = {} if rules is None else {"rules": rules}
    if args.layout is not None:
        layout = _read_layout(args.layout)
        return {"layout": layout, "layout_file": args.layout, **extra}, Path(args.layout).stem
    if getattr(args, "world_file", None) is not None:
        path = args.world_file
        try:
            wf = read_world_file(path)
            wf.make_env(rules=rules)
        except WorldFileError as exc:
            raise UsageError(f"invalid world file: {_one_line(exc)}") from None
        except ValueError as exc:
            raise UsageError(f"invalid world file {path}: {_one_line(exc)}") from None
        text = read_text_capped(path, MAX_LAYOUT_BYTES, "world file")
        return {"world_text": text, "world_file": path, **extra}, Path(path).stem
    if args.env is not None:
        kwargs = dict(args.env_args)
        return {"env_factory": args.env, "env_kwargs": kwargs}, args.env.rpartition(":")[2]
    if args.world is not None:
        return {"world": args.world, **extra}, args.world
    raise UsageError(
        "give an environment: --world NAME, --layout FILE or --env MODULE:FACTORY, or "
        "--world-file FILE"
    )


def _specs(
    args: argparse.Namespace, methods: Sequence[Method], experiment: Any, names: Sequence[str]
) -> tuple[list[RunSpec], str]:
    """The RunSpecs of a run or compare command, and the environment's short name."""
    given = _given_params(args)
    extra: dict[str, Any] = {}
    if getattr(args, "record_signals", None):
        extra["record_signals"] = True
    if experiment is not None:
        if args.world or args.layout or args.env or getattr(args, "world_file", None):
            raise UsageError(
                "the experiment file names the environment; drop "
                "--world/--layout/--env/--world-file"
            )
        if getattr(args, "rules", None):
            raise UsageError("the experiment file names the environment; drop --rules")
        if getattr(args, "method", None) or getattr(args, "methods", None):
            flag = "--method" if getattr(args, "method", None) else "--methods"
            raise UsageError(f"the experiment file names the methods; drop {flag}")
        if args.env_args:
            raise UsageError("the experiment file names the environment; drop --env-arg")
        specs = _checked(
            lambda: experiment.specs(**_run_overrides(args), **extra), "invalid configuration"
        )
        specs = [
            _checked(
                functools.partial(_evolve, s, params={**s.params, **_for_method(m, given)}),
                "invalid configuration",
            )
            for s, m in zip(specs, methods, strict=True)
        ]
        return specs, specs[0].env_name
    where, name = _where(args)
    settings = {**_run_settings(args), **extra}
    specs = [
        _checked(
            functools.partial(RunSpec, method=n, params=_for_method(m, given), **where, **settings),
            f"invalid configuration ({n})",
        )
        for n, m in zip(names, methods, strict=True)
    ]
    return specs, name


def _evolve(spec: RunSpec, **changes: Any) -> RunSpec:
    import attrs

    return attrs.evolve(spec, **changes)


def _prepare_all(specs: Sequence[RunSpec], args: argparse.Namespace) -> list[RunSpec]:
    """Every spec built once (bad values fail here) and given ``--engine``; with ``--engine
    compiled``, a part without a compiled counterpart is a usage error naming it."""
    out = []
    for spec in specs:
        spec = _evolve(spec, engine=args.engine)
        build = functools.partial(prepare, spec, remember=True)  # the header reuses its counts
        env, agents = _checked(build, f"invalid configuration ({spec.method_name})")
        _refuse_uncompiled(spec, env, agents)
        out.append(spec)
    return out


def _refuse_uncompiled(spec: RunSpec, env: Any, agents: Sequence[Any]) -> None:
    """With ``--engine compiled``, a usage error naming the part of ``spec``'s runs that has no
    compiled counterpart (none otherwise)."""
    reason = engine_reason(spec, env, agents) if spec.engine == "compiled" else None
    if reason is not None:
        raise UsageError(
            f"--engine compiled: {reason} ({spec.method_name}; --engine auto runs it on the "
            "Python path)"
        )


def _progress(args: argparse.Namespace, specs: Sequence[RunSpec], desc: str) -> Progress:
    total = sum(s.n_runs for s in specs)
    return Progress(total, desc=desc, enabled=False if args.quiet else None)


def _interrupted(prog: str, written: Sequence[Path], stop: RunsInterrupted) -> int:
    done = sum(len(r) for r in stop.records)
    where = ", ".join(str(p) for p in written) or "nothing"
    print(
        f"{prog}: interrupted; {done} finished run(s) written ({where}); files of "
        'configurations not finished are marked "partial": true',
        file=sys.stderr,
    )
    return EXIT_TERMINATED if getattr(stop, "signal", None) == signal.SIGTERM else EXIT_INTERRUPTED


def _report(res: Any, greedy_cap: int) -> list[str]:
    st = config_stats(res)
    first = [r.steps_per_trial[0] for r in res.runs]
    lines = [
        f"steps per trial (mean over runs): trial 1 {sum(first) / len(first):.1f}, last "
        f"{st.last_n} trials {st.last_mean:.2f}; total over all trials {st.total_mean:.0f}"
    ]
    rets = [r.returns_per_trial for r in res.runs if r.returns_per_trial]
    if rets:

        def team(run: Any, t: int) -> float:
            return float(sum(run[t]))

        k = st.last_n
        r1 = sum(team(r, 0) for r in rets) / len(rets)
        rl = sum(sum(team(r, t) for t in range(-k, 0)) / k for r in rets) / len(rets)
        lines.append(
            f"return per trial (sum over agents, mean over runs): trial 1 {r1:.1f}, "
            f"last {k} trials {rl:.1f}"
        )
    if st.n_expanded:
        lines.append(
            f"expanded in {st.n_expanded}/{st.n_runs} runs; first expansion: median trial "
            f"{st.median_first:g}, range {min(st.first_expansions)}–{max(st.first_expansions)}"
        )
    else:
        lines.append(f"expanded in 0/{st.n_runs} runs")
    lines.append(
        f"greedy trial: every agent reached its goal within {greedy_cap} steps in "
        f"{st.greedy_successes}/{st.n_runs} runs"
    )
    before = "/".join(str(q) for q in sorted(set(st.q_before)))
    lines.append(f"Q-table entries per agent: {before} before, {st.q_after:.0f} at the end (mean)")
    return lines


# --- subcommands -----------------------------------------------------------------------------


def _cmd_run(args: argparse.Namespace, methods: list[Method], experiment: Any) -> int:
    if experiment is None and args.method is None:
        raise UsageError("give --method NAME (asf methods lists them) or an experiment file")
    names = [m for m, _p in experiment.methods] if experiment is not None else [args.method]
    specs, name = _specs(args, methods, experiment, names)
    _check_budget(args, specs)
    specs = _prepare_all(specs, args)
    label = specs[0].method_name if len(specs) == 1 else "methods"
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in label)
    out = Path(args.out if args.out is not None else f"results/{name}-{safe}")
    _check_out(out, args.force)
    workers = _workers(args)
    one = len(specs) == 1

    def file_name(spec: RunSpec) -> str:
        return "results.json" if one else result_file_name(spec.method_name)

    first = specs[0]
    print(
        f"asf run: {name}, method {', '.join(s.method_name for s in specs)}, {first.n_runs} "
        f"runs × {first.n_trials} trials, seed {first.seed}, {workers} worker(s)"
    )
    start = time.perf_counter()
    progress = _progress(args, specs, "asf run")
    with _output(out, args) as o:
        saver = SaveAgents.for_runs(o.tmp / "agents") if args.save_agents else None
        try:
            with progress:
                records = _run_many(
                    specs, workers, on_run=lambda _i, _r: progress.update(), callbacks=saver
                )
        except RunsInterrupted as stop:
            if saver is not None:
                saver.remove_partial()  # a file a stopped worker was writing
            written = write_finished(o.tmp, specs, stop, file_name)
            if written:  # what repeats the whole configuration, the unfinished runs included
                written.append(write_text_atomic(o.tmp / "experiment.toml", experiment_toml(specs)))
                final = o.commit()
                written = [final / f.name for f in written]
            return _interrupted("asf run", written, stop)
        results = [make_results(s, r) for s, r in zip(specs, records, strict=True)]
        try:
            files = [
                write_results(o.tmp / file_name(s), r) for s, r in zip(specs, results, strict=True)
            ]
            files.append(write_text_atomic(o.tmp / "experiment.toml", experiment_toml(specs)))
            final = o.commit()
        except OSError as exc:
            raise UsageError(f"cannot write to {str(out)!r}: {exc.strerror or exc}") from None
        paths = [final / f.name for f in files]
        if saver is not None:
            paths.append(final / "agents")
    elapsed = time.perf_counter() - start
    if results[0].layout:
        print(results[0].layout)
    for spec, res in zip(specs, results, strict=True):
        if not one:
            print(f"method {spec.method_name}:")
        for line in _report(res, spec.greedy_cap):
            print(("  " if not one else "") + line)
    print(f"wrote {', '.join(str(p) for p in paths)} ({elapsed:.1f} s)")
    return 0


def _cmd_compare(args: argparse.Namespace, methods: list[Method], experiment: Any) -> int:
    from asf.experiments import plots
    from asf.experiments.compare import compare_methods

    try:
        plots.require_matplotlib()
    except plots.PlotDependencyError as exc:
        raise UsageError(str(exc)) from None
    formats = _formats(args.format)
    if experiment is not None:
        names = [m for m, _p in experiment.methods]
    else:
        names = list(dict.fromkeys(args.methods or ["asf", "region", "agentwise"]))
        methods = _methods_named(names)
    specs, name = _specs(args, methods, experiment, names)
    if len({s.method_name for s in specs}) != len(specs):
        raise UsageError("each method can be compared once")
    _check_budget(args, specs)
    if args.maps and any(args.maps_run >= s.n_runs for s in specs):
        fewest = min(s.n_runs for s in specs)
        raise UsageError(
            f"--maps-run {args.maps_run}: the runs are 0 to {fewest - 1} (--runs {fewest})"
        )
    specs = _prepare_all(specs, args)
    out = Path(args.out if args.out is not None else f"results/compare-{name}")
    _check_out(out, args.force)
    workers = _workers(args)
    first = specs[0]
    print(
        f"asf compare: {name}, methods {', '.join(names)}; {first.n_runs} runs × "
        f"{first.n_trials} trials, seed {first.seed}, {workers} worker(s)"
    )
    start = time.perf_counter()
    progress = _progress(args, specs, "asf compare")
    try:
        with progress:
            done = compare_methods(
                out,
                specs,
                name=name,
                workers=workers,
                on_run=lambda _i, _r: progress.update(),
                formats=formats,
                force=args.force,
                extra_files={"experiment.toml": experiment_toml(specs)},
                maps=args.maps,
                maps_run=args.maps_run,
            )
    except RunsInterrupted as stop:
        written = sorted(out.glob("results-*.json")) if out.is_dir() else []
        return _interrupted("asf compare", written, stop)
    except (OutputError, OutputLockedError) as exc:
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise UsageError(f"cannot write to {str(out)!r}: {exc.strerror or exc}") from None
    width = max(17, *(len(m) for m in done["results"]))
    for m, res in done["results"].items():
        st = config_stats(res)
        print(
            f"  {m:<{width}} expanded {st.n_expanded}/{st.n_runs}, last {st.last_n} trials "
            f"{st.last_mean:.2f} steps, total {st.total_mean:.0f}, greedy "
            f"{st.greedy_successes}/{st.n_runs}, Q entries per agent {st.q_after:.0f}"
        )
    files = done["files"]
    print(f"wrote {len(files)} files to {out}/: {', '.join(f.name for f in files)}")
    print(f"elapsed: {time.perf_counter() - start:.1f} s")
    return 0


def _cmd_reproduce(args: argparse.Namespace, methods: list[Method], argv: Sequence[str]) -> int:
    from asf.experiments import plots, reproduce

    try:
        plots.require_matplotlib()
    except plots.PlotDependencyError as exc:
        raise UsageError(str(exc)) from None
    formats = _formats(args.format)
    given = _given_params(args)
    settings = _run_settings(args)
    specs = _checked(
        lambda: [
            _evolve(s, params=_for_method(get_method(s.method_name), given))
            for s in reproduce.reproduce_specs(**settings)
        ],
        "invalid configuration",
    )
    asked: int | Literal["auto"] | None = "auto" if args.horizon is None else args.horizon or None
    horizon = reproduce._horizon_for(specs, asked)
    longer = _checked(
        lambda: [] if horizon is None else reproduce.horizon_specs(specs, horizon),
        f"--horizon {args.horizon} (0 leaves the second part out)",
    )
    _check_budget(args, [*specs, *longer])
    specs = _prepare_all(specs, args)
    longer = [_evolve(s, engine=args.engine) for s in longer]
    out = Path(args.out if args.out is not None else "results/reproduce")
    _check_out(out, args.force)
    workers = _workers(args)
    then = f", then the same runs to {horizon} trials" if horizon else ""
    print(
        f"asf reproduce: worlds a, b, c × methods single, full, asf; {settings['n_runs']} runs × "
        f"{settings['n_trials']} trials{then}, seed {settings['seed']}, {workers} worker(s)"
    )
    start, cpu0 = time.perf_counter(), _cpu_seconds()
    command = shlex.join(["asf", "reproduce", *argv])
    progress = _progress(args, [*specs, *longer], "asf reproduce")
    try:
        with progress:
            done = reproduce.reproduce_paper(
                out,
                specs,
                workers=workers,
                command=command,
                on_run=lambda _i, _r: progress.update(),
                formats=formats,
                force=args.force,
                horizon=horizon,
            )
    except RunsInterrupted as stop:
        written = sorted(out.rglob("results-*.json")) if out.is_dir() else []
        return _interrupted("asf reproduce", written, stop)
    except (OutputError, OutputLockedError) as exc:
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise UsageError(f"cannot write to {str(out)!r}: {exc.strerror or exc}") from None
    elapsed = time.perf_counter() - start
    files = done.files
    claims = check_claims(done.results)
    print(f"claims of section 4.2: {verdict_counts(claims)} (of {len(claims)})")
    for c in claims:
        print(f"  {c.verdict.upper():22}  {c.text}")
        for ch in c.deviations:
            print(f"      {ch.what}: {ch.numbers}")
    if done.horizon:
        later = verdict_counts(check_claims(done.horizon))
        print(f"the same claims at {horizon} trials: {later} (summary.md, second part)")
    base = next((f.parent for f in files if f.name == "summary.md"), out)
    shown = ", ".join(str(f.relative_to(base)) if f.is_relative_to(base) else f.name for f in files)
    print(f"wrote {len(files)} files to {out}/: {shown}")
    print(f"elapsed: {elapsed:.1f} s wall, {_cpu_seconds() - cpu0:.1f} s CPU, {workers} worker(s)")
    return 0


def methods_text(names: Sequence[str] = ()) -> str:
    """What ``asf methods`` prints: every method, its components and its parameters."""
    if names:
        listing = [(get_method(n), "module path" if ":" in n else "") for n in names]
    else:
        listing = list(available_methods().values())
    lines = []
    for m, source in listing:
        lines.append(f"{m.name}  ({source})" if source else m.name)
        if m.description:
            lines.append(f"    {m.description}")
        resolved = m.resolve()
        for role, comp in m.components().items():
            fixed = ", ".join(f"{k}={_shown(v)}" for k, v in comp.fixed.items())
            lines.append(
                f"    {role:<11} {class_path(comp.cls)}" + (f"  [fixed: {fixed}]" if fixed else "")
            )
            for name, p, _default in comp.exposed():
                option = f"--{name.replace('_', '-')} {_shown(resolved[name])}"
                lines.append(f"        {option:<26} {p.help}")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def _shown(value: Any) -> str:
    if isinstance(value, type):
        return value.__name__
    return repr(value) if isinstance(value, str) else str(value)


def _cmd_methods(args: argparse.Namespace) -> int:
    try:
        text = methods_text(args.names)
    except (ValueError, TypeError) as exc:
        raise UsageError(_one_line(exc)) from None
    sys.stdout.write(text)
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from asf.experiments.tidy import export_csv

    try:
        path = export_csv(args.path, args.csv)
    except ImportError as exc:
        raise UsageError(_one_line(exc)) from None
    except (ValueError, OSError) as exc:
        raise UsageError(_one_line(exc)) from None
    print(f"wrote {path}")
    return 0


def _add_sweep_parser(sub: Any) -> None:
    sw = sub.add_parser(
        "sweep",
        help="a grid of configurations × runs into a sweep folder (resumable; processes or Ray)",
        description="Run every configuration of a sweep file (an experiment file whose list "
        "values are axes: docs/sweeps.md) into DIR/store.sqlite, each run committed as it "
        "finishes. Prints the plan and a time estimate first. Running the same command again "
        "resumes: finished runs are kept, unfinished ones run; a changed sweep file adds its "
        "new configurations. asf report DIR summarises the folder.",
    )
    sw.add_argument("sweep", metavar="SWEEP.toml", help="sweep file")
    sw.add_argument(
        "--out", metavar="DIR", default=None, help="sweep folder (default: sweeps/<file stem>)"
    )
    sw.add_argument(
        "--workers",
        type=_int_type("workers", 1),
        default=None,
        metavar="N",
        help="runs at a time (process: worker processes, default the CPUs available, here "
        f"{available_cpus()}; ray: default every CPU of the instance or cluster)",
    )
    sw.add_argument(
        "--backend",
        choices=("process", "ray"),
        default="process",
        help="where the runs run: local processes (default) or Ray (extra ray)",
    )
    sw.add_argument(
        "--address",
        metavar="ADDR",
        default=None,
        help="the Ray cluster to join (host:port, or auto); default: start a local instance",
    )
    sw.add_argument(
        "--dry-run",
        action="store_true",
        help="print the plan and the estimate; run and write nothing",
    )
    sw.add_argument(
        "--no-calibrate",
        dest="calibrate",
        action="store_false",
        help="no short timing runs for the estimate",
    )
    _add_engine_option(sw)
    sw.add_argument("-q", "--quiet", action="store_true", help="no plan and no progress line")
    sw.add_argument("-v", "--verbose", action="store_true", help="log what happens (stderr)")


def _sweep_on_engine(sweep: Any, engine: str) -> Any:
    """``sweep`` with every configuration on ``engine`` (the engine is not part of a
    configuration's hash); with ``compiled``, a configuration that cannot is a usage error."""
    import attrs

    specs = tuple(_evolve(spec, engine=engine) for spec in sweep.specs)
    if engine == "compiled":
        for spec in specs:
            _refuse_uncompiled(spec, *prepare(spec))
    return attrs.evolve(sweep, specs=specs, keys=sweep.keys)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from asf.experiments.backends import get_backend
    from asf.experiments.parallel import RunsInterrupted
    from asf.experiments.store import StoreError
    from asf.experiments.sweep import SweepError, load_sweep, sweep_text
    from asf.experiments.sweep_run import Plan, run_sweep

    path = args.sweep
    if not os.path.isfile(path):
        what = "does not exist" if not os.path.exists(path) else "is not a file"
        raise UsageError(f"sweep file {path!r} {what}")
    try:
        text = sweep_text(path)
        sweep = load_sweep(path)
    except (SweepError, ValueError) as exc:
        raise UsageError(_one_line(exc)) from None
    except OSError as exc:
        raise UsageError(f"cannot read sweep file {path!r}: {exc.strerror or exc}") from None
    sweep = _sweep_on_engine(sweep, args.engine)
    out = (
        args.out
        if args.out is not None
        else os.path.join("sweeps", os.path.splitext(os.path.basename(path))[0])
    )
    if os.path.exists(out) and not os.path.isdir(out):
        raise UsageError(f"--out {out!r} exists and is not a folder")
    workers = args.workers
    if workers is None and args.backend == "process":
        workers = available_cpus()
    try:
        backend = get_backend(args.backend, workers=workers, address=args.address)
    except (ValueError, ImportError) as exc:
        raise UsageError(_one_line(exc)) from None

    def show(plan: Plan) -> None:
        if not args.quiet:
            print(plan.text(), flush=True)

    try:
        with backend:
            outcome = run_sweep(
                sweep,
                out,
                backend=backend,
                text=text,
                calibrate=args.calibrate,
                dry_run=args.dry_run,
                parallel=workers,
                on_plan=show,
                progress=False if args.quiet else None,
            )
    except KeyboardInterrupt as stop:  # RunsInterrupted, or a signal before runs began
        print(
            f"asf sweep: interrupted; the runs that finished are in {out}; run the same "
            "command again to resume",
            file=sys.stderr,
        )
        terminated = isinstance(stop, _Terminated) or (
            isinstance(stop, RunsInterrupted) and stop.signal == signal.SIGTERM
        )
        return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED
    except (StoreError, SweepError) as exc:
        raise UsageError(_one_line(exc)) from None
    except OSError as exc:
        raise UsageError(f"cannot write sweep folder {out!r}: {exc.strerror or exc}") from None
    if not args.quiet and not args.dry_run:
        print(
            f"{outcome.ran} runs in {format_duration(outcome.seconds)}; "
            f"{outcome.plan.done + outcome.ran} of {outcome.plan.n_runs} done in {out} "
            f"(asf report {out})"
        )
    return 0


def _add_report_parser(sub: Any) -> None:
    try:
        from asf.experiments.report import add_report_parser
    except ImportError:  # pragma: no cover - while the report module is being written
        return
    add_report_parser(sub)


def _cmd_report(args: argparse.Namespace) -> int:
    from asf.experiments.report import cmd_report

    try:
        return cmd_report(args)
    except (ValueError, OSError, ImportError) as exc:
        raise UsageError(_one_line(exc)) from None


def _add_replay_parser(sub: Any) -> None:
    rp = sub.add_parser(
        "replay",
        help="a greedy trial of a run's trained agents as an animated GIF (and a still strip)",
        description="Play one greedy trial (ε = 0, learning off) of run R's agents and draw it "
        "as an animation: the grid, the obstacles, each agent's goal in its colour, its trail so "
        "far, a red ring where agents collide. The agents are those asf run --save-agents saved "
        "(DIR/agents/<method>-run<R>.npz), or else those run R of the results file's "
        "configuration trains when run again with its seed. Grid worlds only. Needs matplotlib "
        "(the plot extra); docs/replay.md.",
    )
    rp.add_argument("path", metavar="PATH", help="a results folder (what asf run writes) or file")
    rp.add_argument(
        "--run", type=_int_type("run", 0), default=0, metavar="R", help="the run (default: 0)"
    )
    rp.add_argument(
        "--method",
        metavar="NAME",
        default=None,
        help="the method whose results file to take, in a folder of several",
    )
    rp.add_argument(
        "--seed",
        type=_int_type("seed", 0),
        default=0,
        help="seed of the greedy trial's generator (its ties between greedy actions; default: 0)",
    )
    rp.add_argument(
        "--out",
        metavar="FILE",
        default=None,
        help="the animation, .gif or .mp4 (needs ffmpeg) (default: "
        "replay-<env>-<method>-run<R>.gif in the current folder)",
    )
    rp.add_argument(
        "--fps", type=_int_type("fps", 1, 100), default=4, help="frames per second (default: 4)"
    )
    rp.add_argument(
        "--strip",
        metavar="PATH",
        default=None,
        help="also write a still strip of a few frames side by side (.png, .svg or .pdf)",
    )
    rp.add_argument(
        "--strip-frames",
        dest="strip_frames",
        type=_int_type("strip-frames", 1, 50),
        default=5,
        metavar="K",
        help="frames of the strip, evenly spread, the first and last included (default: 5)",
    )
    rp.add_argument(
        "--greedy-cap",
        dest="greedy_cap",
        type=_int_type("greedy-cap", 1, 9_999),
        default=None,
        help="step cap of the trial (default: the results file's greedy cap)",
    )
    rp.add_argument(
        "--rerun",
        action="store_true",
        help="run the run again from the results file even if its agents were saved",
    )
    rp.add_argument("-v", "--verbose", action="store_true", help="log what happens (stderr)")


def _cmd_replay(args: argparse.Namespace) -> int:
    import numpy as np

    from asf.experiments import plots, replay

    try:
        plots.require_matplotlib()
    except plots.PlotDependencyError as exc:
        raise UsageError(str(exc)) from None
    try:
        if args.out is not None:
            replay.check_output(args.out, "animation", "--out")
        if args.strip is not None:
            replay.check_output(args.strip, "strip", "--strip")
    except ValueError as exc:
        raise UsageError(_one_line(exc)) from None
    try:
        src = replay.replay_source(args.path, args.run, method=args.method, rerun=args.rerun)
    except (ValueError, OSError) as exc:
        raise UsageError(_one_line(exc)) from None
    spec = src.spec
    how = (
        f"saved agents {src.agents_file}"
        if src.agents_file is not None
        else f"run again from {src.results_file.name} with its seed {src.record.seed}"
    )
    print(f"asf replay: {spec.env_name}, method {spec.method_name}, run {args.run} ({how})")
    if not src.reproduced:
        print(
            "asf replay: warning: the run run again differs from the results file's record "
            "(another asf or numpy?); the replay shows the agents of the run run again",
            file=sys.stderr,
        )
    cap = args.greedy_cap if args.greedy_cap is not None else min(spec.greedy_cap, 9_999)
    traj = replay.greedy_trajectory(src.env, src.agents, np.random.default_rng(args.seed), cap)
    hits = "" if traj.n_collisions is None else f", {traj.n_collisions} collision(s)"
    print(
        f"greedy trial (seed {args.seed}, cap {cap}): {traj.steps} steps, "
        f"{sum(traj.reached)}/{len(traj.reached)} agents at their goals{hits}"
    )
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in spec.method_name)
    out = Path(args.out or f"replay-{spec.env_name}-{safe}-run{args.run}.gif")
    try:
        written = [replay.draw_replay(src.env, traj, out, fps=args.fps)]
        if args.strip is not None:
            written.append(replay.draw_strip(src.env, traj, args.strip, args.strip_frames))
    except ValueError as exc:
        raise UsageError(_one_line(exc)) from None
    except OSError as exc:
        raise UsageError(f"cannot write {str(out)!r}: {exc.strerror or exc}") from None
    print(f"wrote {', '.join(str(p) for p in written)} ({traj.steps + 1} frames)")
    return 0


class _Terminated(KeyboardInterrupt):
    """SIGTERM, turned into an exception so that every clean-up runs as for Ctrl-C."""


def _on_sigterm(_signum: int, _frame: object) -> None:
    raise _Terminated


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``asf`` console script; returns the exit status.

    Bad input prints one line on stderr and returns 2 (argparse's own errors exit with 2);
    Ctrl-C returns 130 and SIGTERM 143, after writing the runs that finished.
    """
    import threading

    if threading.current_thread() is not threading.main_thread():
        return _main(argv)
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    # A shell starts a background job with SIGINT ignored, and Python keeps it so: then
    # `kill -INT` could not stop a command. Ctrl-C and SIGINT always stop it cleanly.
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return _main(argv)
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)


def _main(argv: Sequence[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        command, methods, experiment = _stage1(argv)
    except UsageError as exc:
        cmd = next((a for a in argv if not a.startswith("-")), "")
        print(f"asf {cmd}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    parser = _parser(command, methods)
    args, extras = parser.parse_known_args(argv)
    prog = f"asf {args.command}"
    if getattr(args, "verbose", False):
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(name)s: %(message)s"))
        logger = logging.getLogger("asf")
        logger.addHandler(handler)
        logger.setLevel(logging.INFO)
    try:
        if extras:
            sub = next(
                a
                for a in parser._subparsers._group_actions  # type: ignore[union-attr]
                if isinstance(a, argparse._SubParsersAction)
            ).choices[args.command]
            _reject_unused(extras, methods, sub)
        if args.command == "run":
            return _cmd_run(args, methods, experiment)
        if args.command == "compare":
            return _cmd_compare(args, methods, experiment)
        if args.command == "methods":
            return _cmd_methods(args)
        if args.command == "export":
            return _cmd_export(args)
        if args.command == "sweep":
            return _cmd_sweep(args)
        if args.command == "report":
            return _cmd_report(args)
        if args.command == "replay":
            return _cmd_replay(args)
        return _cmd_reproduce(args, methods, argv[1:])
    except UsageError as exc:
        print(f"{prog}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        if args.command in ("run", "compare", "reproduce"):
            print(
                f"{prog}: interrupted before any run finished; no output written", file=sys.stderr
            )
        elif args.command == "sweep":  # stopped while it started up, before its runs began
            print(
                f"{prog}: interrupted before its runs began; run the same command again to resume",
                file=sys.stderr,
            )
        else:  # a command that runs nothing (report, export, methods)
            print(f"{prog}: interrupted; nothing written", file=sys.stderr)
        return EXIT_TERMINATED if isinstance(exc, _Terminated) else EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
