"""The ``asf`` command line: help, runs end to end, experiment files, any method and any
environment, compare, methods, Ctrl-C, progress, and every kind of bad input.

Most tests call ``asf.cli.main`` in this process; the ones about signals, terminals and the
console script start a real process.
"""

from __future__ import annotations

import json
import os
import re
import select
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from asf import cli
from asf._toml import loads
from asf.envs import WORLDS, Layout
from asf.experiments import (
    RunsInterrupted,
    RunSpec,
    available_methods,
    get_method,
    read_results,
    run_one,
    run_seed,
)
from asf.experiments.compare import result_file_name
from asf.experiments.plots import FORMATS
from asf.experiments.results import FORMAT, FORMAT_VERSION
from tests import extras

SMALL = ["--runs", "2", "--trials", "6", "--workers", "1"]
TINY = ["--runs", "2", "--trials", "5", "--workers", "1"]
RUN_FIELDS = {
    "run",
    "seed",
    "steps_per_trial",
    "expansions",
    "q_entries",
    "greedy_steps",
    "returns_per_trial",
    "reached_per_trial",
    "collisions_per_trial",
    "greedy",
}
SETTINGS = ("n_trials", "max_steps", "greedy_cap", "storage", "record_signals")
#: Options of ``asf run`` besides the method's parameters.
RUN_OPTIONS = {"--runs", "--trials", "--seed", "--workers", "--out", "--max-steps"}
RUN_OPTIONS |= {"--greedy-cap", "--storage", "--quiet", "--world", "--layout", "--env"}
RUN_OPTIONS |= {"--env-arg", "--method", "--record-signals", "--help"}


def _main(argv: list[str]) -> int:
    """``asf.cli.main`` in-process; argparse's ``SystemExit`` becomes the exit status."""
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip("\n").split("\n")
    assert len(lines) == 1, err
    return lines[0]


def _doc(path: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return doc


def _flags_of(method: str) -> set[str]:
    """Every option ``asf run --method method`` must accept for the method's parameters."""
    flags = set()
    for mp in get_method(method).parameters():
        flags.add(f"--{mp.name.replace('_', '-')}")
        if mp.type is bool:
            flags.add(f"--no-{mp.name.replace('_', '-')}")
    return flags


def _flags_in(help_text: str) -> set[str]:
    return {f.replace("_", "-") for f in re.findall(r"(?<![\w-])--[a-z][\w-]*", help_text)}


def _asf() -> list[str]:
    """The console script (or ``python -m asf.cli`` where it is not installed)."""
    script = Path(sys.executable).with_name("asf")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "asf.cli"]


def _env_without_pythonpath() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    return env


needs_proc = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="reads /proc and uses a pseudo-terminal"
)


# --- help ------------------------------------------------------------------------------------


def test_top_level_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: asf")
    for command in ("run", "compare", "reproduce", "methods", "export"):
        assert command in out


def test_run_help_without_a_method_has_no_method_options(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert _main(["run", "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: asf run")
    assert RUN_OPTIONS <= _flags_in(out)
    every = set().union(*(_flags_of(n) for n in available_methods()))
    assert not every & _flags_in(out), "method options without --method"
    assert "--method NAME --help" in " ".join(out.split())  # says where they are
    assert all(name in out for name in WORLDS)


@pytest.mark.parametrize("method", sorted(available_methods()))
def test_run_help_shows_the_methods_options_only(
    method: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _main(["run", "--method", method, "--help"]) == 0
    shown = _flags_in(capsys.readouterr().out)
    mine = _flags_of(method)
    others = set().union(*(_flags_of(n) for n in available_methods())) - mine
    assert mine <= shown
    assert not others & shown, f"options of other methods in {method}'s help"
    assert RUN_OPTIONS <= shown


def test_region_and_asf_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["run", "--method", "region", "--help"]) == 0
    region = capsys.readouterr().out
    assert {"--radius", "--region-w", "--region-sigma"} <= _flags_in(region)
    assert "--w" not in _flags_in(region) and "--detector" not in _flags_in(region)
    assert "default: 128" in " ".join(region.split())  # region-w's default
    assert _main(["run", "--method", "asf", "--help"]) == 0
    asf = capsys.readouterr().out
    assert {"--w", "--sigma", "--detector"} <= _flags_in(asf)
    assert "--radius" not in _flags_in(asf)


def test_compare_and_reproduce_help_show_the_union(capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["compare", "--methods", "asf", "region", "--help"]) == 0
    shown = _flags_in(capsys.readouterr().out)
    assert _flags_of("asf") | _flags_of("region") <= shown
    assert "--format" in shown
    assert _main(["reproduce", "--help"]) == 0
    shown = _flags_in(capsys.readouterr().out)
    assert _flags_of("single") | _flags_of("full") | _flags_of("asf") <= shown
    assert "--radius" not in shown
    assert {"--runs", "--trials", "--seed", "--workers", "--out", "--format"} <= shown


# --- a run end to end ------------------------------------------------------------------------


def test_run_writes_results_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    argv = ["run", "--world", "b", "--method", "asf", *SMALL, "--seed", "4", "--out", str(out)]
    argv += ["--alpha", "0.25", "--no-watkins", "--greedy-cap", "50", "--w", "128"]
    assert _main(argv) == 0
    captured = capsys.readouterr()
    assert "\r" not in captured.err and captured.err == ""  # stderr is no terminal: no bar
    printed = captured.out
    assert f"wrote {out / 'results.json'}, {out / 'experiment.toml'}" in printed
    assert "b, method asf, 2 runs × 6 trials, seed 4, 1 worker(s)" in printed
    assert "return per trial" in printed
    doc = _doc(out / "results.json")
    assert doc["format"] == FORMAT and doc["format_version"] == FORMAT_VERSION
    assert doc["world"] == "b" and doc["method"] == "asf" and doc["seed"] == 4
    assert doc["partial"] is False and doc["n_runs_planned"] == doc["n_runs"] == 2
    resolved = get_method("asf").resolve({"alpha": 0.25, "watkins": False, "w": 128})
    settings = dict(zip(SETTINGS, [6, 1000, 50, "dense", False], strict=True))
    assert doc["params"] == {**resolved, **settings}
    config = doc["config"]
    assert config["env"] == {"world": "b"} and config["params"] == resolved
    assert config["run"] == {"n_runs": 2, "seed": 4, **settings}
    learner = config["method"]["components"]["learner"]
    assert learner["class"] == "asf.learners.qlambda:QLambda"
    assert learner["params"]["alpha"] == 0.25 and learner["params"]["watkins"] is False
    assert config["method"]["components"]["detector"]["params"]["w"] == 128
    assert set(config["versions"]) == {"asf", "numpy", "python"}
    for run in doc["runs"]:
        assert set(run) == RUN_FIELDS
        assert len(run["steps_per_trial"]) == 6
        assert len(run["returns_per_trial"]) == len(run["reached_per_trial"]) == 6
        assert all(
            len(r) == 2 and all(isinstance(x, float) for x in r) for r in run["returns_per_trial"]
        )
        assert all(len(r) == 2 for r in run["reached_per_trial"])
        assert len(run["collisions_per_trial"]) == 6  # a grid world reports collisions
        greedy = run["greedy"]
        assert greedy["success"] == all(greedy["reached"])
        assert run["greedy_steps"] == (greedy["steps"] if greedy["success"] else None)
        assert run["greedy_steps"] is None or 1 <= run["greedy_steps"] <= 50
    res = read_results(out / "results.json")  # validates against the documented schema
    assert [r.seed for r in res.runs] == [run_seed(4, 0), run_seed(4, 1)]
    assert sorted(p.name for p in out.iterdir()) == ["experiment.toml", "results.json"]


def test_bool_and_none_options(tmp_path: Path) -> None:
    out = tmp_path / "out"
    argv = ["run", "--world", "b", "--method", "region", *TINY, "--out", str(out)]
    assert _main([*argv, "--drift", "none", "--no-watkins", "--no-grow", "--radius", "0"]) == 0
    params = _doc(out / "results.json")["params"]
    assert params["drift"] is None and params["watkins"] is False and params["grow"] is False
    assert params["radius"] == 0
    detector = _doc(out / "results.json")["config"]["method"]["components"]["detector"]
    assert detector["params"]["drift"] is None and detector["params"]["w"] == 128
    written = loads((out / "experiment.toml").read_text(encoding="utf-8"))
    assert written["methods"]["region"]["drift"] == "none"  # TOML has no null
    again = tmp_path / "again"
    assert _main(["run", str(out / "experiment.toml"), "--out", str(again)]) == 0
    assert (again / "results.json").read_bytes() == (out / "results.json").read_bytes()
    assert _main([*argv, "--watkins", "--drift", "0.25", "--out", str(tmp_path / "o2")]) == 0
    params = _doc(tmp_path / "o2" / "results.json")["params"]
    assert params["watkins"] is True and params["drift"] == 0.25


def test_run_on_a_layout_file(tmp_path: Path) -> None:
    layout = tmp_path / "corridor.txt"
    layout.write_text("\n  0..a\n  1..b\n", encoding="utf-8")
    out = tmp_path / "out"
    argv = ["run", "--layout", str(layout), "--method", "full", *SMALL, "--record-signals"]
    assert _main([*argv, "--out", str(out)]) == 0
    res = read_results(out / "results.json")
    assert res.world is None and res.layout_file == str(layout)
    assert Layout.parse(res.layout) == Layout.parse(layout.read_text(encoding="utf-8"))
    assert res.q_entries_initial == [320, 320]  # 8 cells: 8 * 8 joint states x 5 actions
    assert all(r.signals is not None and len(r.signals) == 2 for r in res.runs)
    again = tmp_path / "again"
    assert _main(["run", str(out / "experiment.toml"), "--out", str(again)]) == 0
    assert read_results(again / "results.json") == res  # the layout is inline in the TOML


@pytest.mark.parametrize(
    "where",
    [
        ["--world", "c", "--method", "asf", "--runs", "3", "--trials", "15"],
        pytest.param(
            ["--env", "tests.cli_envs:fixed_length", "--method", "tests.cli_envs:user_method"],
            marks=extras.needs("pettingzoo", "gymnasium"),  # tests/cli_envs.py's environments
        ),
    ],
    ids=["world-c-asf", "env-and-method-of-a-module"],
)
def test_workers_do_not_change_the_results(where: list[str], tmp_path: Path) -> None:
    files = []
    for k in ("1", "2"):
        out = tmp_path / k
        argv = ["run", *where, "--workers", k, "--out", str(out)]
        if "--runs" not in where:
            argv += ["--runs", "4", "--trials", "10"]
        assert _main(argv) == 0
        files.append((out / "results.json").read_bytes())
    assert files[0] == files[1]
    assert len(json.loads(files[0])["runs"]) >= 3


def test_default_output_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert _main(["run", "--world", "a", "--method", "single", *SMALL]) == 0
    folder = tmp_path / "results" / "a-single"
    assert sorted(p.name for p in folder.iterdir()) == ["experiment.toml", "results.json"]


# --- options of other methods, unknown options, abbreviations --------------------------------


def test_an_option_of_another_method_names_the_methods_parameters(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    argv = ["run", "--world", "b", "--method", "region", "--w", "256", *TINY, "--out", str(out)]
    assert _main(argv) == 2
    line = _one_line_error(capsys)
    assert line.startswith("asf run: error: --w is not a parameter of method region")
    listed = set(line.split("parameters:", 1)[1].replace(",", " ").split())
    assert listed == {f"--{mp.name.replace('_', '-')}" for mp in get_method("region").parameters()}
    assert not out.exists()
    for bad in (["--sigma", "8"], ["--detector", "paper"], ["--no-grow"]):  # not single's
        argv = ["run", "--world", "b", "--method", "single", *bad, *TINY, "--out", str(out)]
        assert _main(argv) == 2
        assert "is not a parameter of method single" in _one_line_error(capsys)
    argv = ["compare", "--world", "b", "--methods", "asf", "single", "--radius", "1", *TINY]
    assert _main([*argv, "--out", str(out)]) == 2
    assert "--radius is not a parameter of method asf, single" in _one_line_error(capsys)
    assert _main(["reproduce", "--radius", "1", "--out", str(out)]) == 2
    assert "--radius is not a parameter of method single, full, asf" in _one_line_error(capsys)
    assert not out.exists()


@pytest.mark.parametrize(
    "extra",
    [
        ["--colour", "red"],
        ["--colour=red"],
        ["--work", "2"],  # not --workers
        ["--work=2"],
        ["--tri", "5"],  # not --trials
        ["--rad", "0"],  # not --radius
        ["--region", "64"],  # not --region-w
        ["--no-watk"],  # not --no-watkins
    ],
    ids=lambda a: a[0],
)
def test_unknown_options_and_abbreviations_are_refused(
    extra: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    argv = ["run", "--world", "b", "--method", "region", *TINY, "--out", str(out), *extra]
    assert _main(argv) == 2
    line = _one_line_error(capsys)
    assert line.startswith("asf run: error: unrecognized arguments: ")
    assert extra[0] in line
    assert not out.exists()


# --- a method of one's own: package.module:name ----------------------------------------------

USER_PACKAGE = "asf_cli_test_methods"
USER_MODULE = """
from asf import NeverDetector, SingleAgentFocus
from asf.experiments import Component, Method
from asf.learners.qlambda import QLambda

method = Method(
    "mine",
    focus=SingleAgentFocus,
    detector=NeverDetector,
    learner=Component(QLambda, defaults={"alpha": 0.2}),
    description="a method of a module in the current folder",
)
not_a_method = 3
"""


@pytest.fixture
def user_package(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """A package in ``tmp_path``, the current folder, which is not on ``sys.path``."""
    pkg = tmp_path / USER_PACKAGE
    pkg.mkdir()
    (pkg / "__init__.py").write_text("", encoding="utf-8")
    (pkg / "mine.py").write_text(USER_MODULE, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    here = {"", ".", str(tmp_path)}
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in here])
    assert not any(m == USER_PACKAGE or m.startswith(USER_PACKAGE + ".") for m in sys.modules)
    yield f"{USER_PACKAGE}.mine:method"
    for name in [m for m in sys.modules if m == USER_PACKAGE or m.startswith(USER_PACKAGE + ".")]:
        del sys.modules[name]


def test_a_method_from_a_module_in_the_current_folder(
    user_package: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    argv = ["run", "--world", "b", "--method", user_package, *TINY, "--out", str(out)]
    assert _main([*argv, "--workers", "2", "--gamma", "0.9"]) == 0
    doc = _doc(out / "results.json")
    assert doc["method"] == user_package
    assert doc["params"]["alpha"] == 0.2 and doc["params"]["gamma"] == 0.9  # its own default
    components = doc["config"]["method"]["components"]
    assert components["focus"]["class"] == "asf.strategies.paper:SingleAgentFocus"
    assert components["detector"]["class"] == "asf.detectors.never:NeverDetector"
    toml = (out / "experiment.toml").read_text(encoding="utf-8")
    assert f'[methods."{user_package}"]' in toml
    again = tmp_path / "again"
    assert _main(["run", str(out / "experiment.toml"), "--out", str(again), "--workers", "1"]) == 0
    assert (again / "results.json").read_bytes() == (out / "results.json").read_bytes()
    capsys.readouterr()

    assert _main(["run", "--method", user_package, "--help"]) == 0
    shown = _flags_in(capsys.readouterr().out)
    assert {"--alpha", "--gamma", "--epsilon0"} <= shown and "--w" not in shown
    assert _main([*argv, "--w", "64"]) == 2
    line = _one_line_error(capsys)
    assert "--w is not a parameter of method " in line
    assert line.endswith("--initial, --lam, --schedule, --trace, --trace-cutoff, --watkins")
    bad = f"{USER_PACKAGE}.mine:not_a_method"
    assert _main(["run", "--world", "b", "--method", bad, *TINY]) == 2
    assert "is a int, not an asf.experiments.Method" in _one_line_error(capsys)
    assert _main(["run", "--world", "b", "--method", f"{USER_PACKAGE}.nothere:m", *TINY]) == 2
    assert "cannot import" in _one_line_error(capsys)

    assert _main(["methods", user_package]) == 0
    listing = capsys.readouterr().out
    assert listing.startswith("mine  (module path)") and "--alpha 0.2" in listing


def test_a_method_from_the_current_folder_in_a_real_process(
    user_package: str, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    argv = ["run", "--world", "b", "--method", user_package, *TINY, "--workers", "2"]
    done = subprocess.run(
        [*_asf(), *argv, "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        stdin=subprocess.DEVNULL,
        timeout=120,
        env=_env_without_pythonpath(),
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""  # not a terminal: no progress bar
    assert _doc(out / "results.json")["method"] == user_package


# --- any environment: package.module:factory -------------------------------------------------


@extras.needs("pettingzoo", "gymnasium")
def test_a_pettingzoo_environment_of_a_test_module(tmp_path: Path) -> None:
    out = tmp_path / "out"
    argv = ["run", "--env", "tests.cli_envs:fixed_length", "--method", "asf", "--out", str(out)]
    argv += ["--runs", "2", "--trials", "12", "--workers", "1", "--env-arg", "length=10"]
    assert _main(argv) == 0
    res = read_results(out / "results.json")
    assert res.world is None and _doc(out / "results.json")["layout"] is None  # no grid
    assert res.config["env"] == {"factory": "tests.cli_envs:fixed_length", "kwargs": {"length": 10}}
    assert res.env["type"] == "asf.envs.pettingzoo:ParallelEnvAdapter"
    for run in res.runs:
        assert run.steps_per_trial == [10] * 12  # fixed-length episodes: steps say nothing
        returns = run.returns_per_trial
        assert returns is not None and len(returns) == 12 and all(len(r) == 2 for r in returns)
        assert len({tuple(r) for r in returns}) > 1  # the returns do: they change over trials
        assert run.reached_per_trial == [[False, False]] * 12  # truncated is no arrival
        assert run.greedy is not None and run.greedy["success"] is False
        assert run.greedy_steps is None  # an episode that ends otherwise is a failure
        assert run.collisions_per_trial is None  # the environment reports none

    def team(trial: int) -> float:
        return sum(sum(run.returns_per_trial[trial]) for run in res.runs if run.returns_per_trial)

    assert team(-1) > team(0)  # and they improve
    again = tmp_path / "again"
    assert _main(["run", str(out / "experiment.toml"), "--out", str(again)]) == 0
    assert read_results(again / "results.json") == res


@extras.needs("pettingzoo", "gymnasium")
def test_env_args_are_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    argv = ["run", "--env", "tests.cli_envs:corridor", "--method", "full", *TINY]
    assert _main([*argv, "--env-arg", "size=3", "--out", str(out)]) == 0
    res = read_results(out / "results.json")
    assert res.config["env"]["kwargs"] == {"size": 3}  # an int, not "3"
    assert res.env["state_sizes"] == [6, 6]
    assert res.q_entries_initial == [6 * 6 * 5] * 2
    assert all(r.returns_per_trial and len(r.returns_per_trial) == 5 for r in res.runs)
    capsys.readouterr()
    bad = [
        (["--env-arg", "size=1"], "size must be >= 2, got 1"),
        (["--env-arg", "colour=3"], "unexpected keyword argument 'colour'"),
        (["--env-arg", "size"], "expected KEY=VALUE"),
        (["--env-arg", "max_cycles=null"], "null cannot be recorded in an experiment file"),
    ]
    for extra, message in bad:
        assert _main([*argv, *extra, "--out", str(tmp_path / "bad")]) == 2
        assert message in _one_line_error(capsys)
    argv = ["run", "--world", "b", "--method", "asf", "--env-arg", "size=3", *TINY]
    assert _main([*argv, "--out", str(tmp_path / "bad")]) == 2
    assert "give --env too" in _one_line_error(capsys)
    assert not (tmp_path / "bad").exists()


# --- experiment files ------------------------------------------------------------------------

EXPERIMENT = """\
runs = 2
trials = 5
[env]
world = "b"
[methods.asf]
w = 128
"""
SEVERAL = """\
runs = 2
trials = 5
seed = 3
[env]
world = "b"
[methods.asf]
w = 128
[methods.single]
[methods.region]
radius = 0
[methods."tests.cli_envs:user_method"]
"""


def _write(tmp_path: Path, name: str, text: str) -> str:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_an_experiment_file_and_the_file_written_beside_it(tmp_path: Path) -> None:
    exp = _write(tmp_path, "exp.toml", EXPERIMENT)
    first, second = tmp_path / "first", tmp_path / "second"
    assert _main(["run", exp, "--out", str(first), "--workers", "1"]) == 0
    res = read_results(first / "results.json")
    assert res.method == "asf" and res.world == "b" and res.n_runs == 2
    assert res.params["w"] == 128 and res.params["n_trials"] == 5
    written = loads((first / "experiment.toml").read_text(encoding="utf-8"))
    assert written["runs"] == 2 and written["trials"] == 5 and written["env"] == {"world": "b"}
    assert set(written["methods"]["asf"]) == {mp.name for mp in get_method("asf").parameters()}
    assert written["methods"]["asf"]["w"] == 128  # every parameter explicit
    assert _main(["run", str(first / "experiment.toml"), "--out", str(second)]) == 0
    again = read_results(second / "results.json")
    assert again.runs == res.runs and again.config == res.config and again == res
    assert (second / "results.json").read_bytes() == (first / "results.json").read_bytes()
    assert (second / "experiment.toml").read_bytes() == (first / "experiment.toml").read_bytes()


@extras.needs("pettingzoo", "gymnasium")
def test_an_experiment_file_with_several_methods(tmp_path: Path) -> None:
    exp = _write(tmp_path, "exp.toml", SEVERAL)
    first, second = tmp_path / "first", tmp_path / "second"
    assert _main(["run", exp, "--out", str(first), "--workers", "2"]) == 0
    names = ["asf", "single", "region", "tests.cli_envs:user_method"]
    files = [result_file_name(n) for n in names]
    assert sorted(p.name for p in first.iterdir()) == sorted([*files, "experiment.toml"])
    results = [read_results(first / f) for f in files]
    assert [r.method for r in results] == names
    assert results[0].params["w"] == 128 and results[2].params["radius"] == 0
    assert results[3].params["alpha"] == 0.2
    seeds = {tuple(run.seed for run in r.runs) for r in results}
    assert seeds == {(run_seed(3, 0), run_seed(3, 1))}  # the same seeds for every method
    written = loads((first / "experiment.toml").read_text(encoding="utf-8"))
    assert list(written["methods"]) == names
    assert _main(["run", str(first / "experiment.toml"), "--out", str(second)]) == 0
    for f in files:
        assert (second / f).read_bytes() == (first / f).read_bytes()


def test_the_command_line_overrides_the_file(tmp_path: Path) -> None:
    exp = _write(tmp_path, "exp.toml", EXPERIMENT)
    out = tmp_path / "out"
    argv = ["run", exp, "--runs", "3", "--trials", "4", "--seed", "9", "--w", "64"]
    assert _main([*argv, "--out", str(out), "--workers", "1"]) == 0
    res = read_results(out / "results.json")
    assert res.n_runs == 3 and res.seed == 9 and res.params["n_trials"] == 4
    assert res.params["w"] == 64
    written = loads((out / "experiment.toml").read_text(encoding="utf-8"))
    assert (written["runs"], written["trials"], written["seed"]) == (3, 4, 9)
    assert written["methods"]["asf"]["w"] == 64


@extras.needs("pettingzoo", "gymnasium")
def test_an_experiment_file_with_a_layout_and_a_factory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "exp").mkdir()
    _write(tmp_path / "exp", "corridor.txt", "0..a\n1..b\n")
    layout = _write(
        tmp_path / "exp",
        "layout.toml",
        EXPERIMENT.replace('world = "b"', 'layout = "corridor.txt"'),
    )
    factory = EXPERIMENT.replace(
        'world = "b"', 'factory = "tests.cli_envs:corridor"\nkwargs = { size = 3 }'
    )
    fact = _write(tmp_path / "exp", "factory.toml", factory)
    assert _main(["run", layout, "--out", str(tmp_path / "l"), "--workers", "1"]) == 0
    res = read_results(tmp_path / "l" / "results.json")
    assert res.layout_file == "corridor.txt"  # read relative to the experiment file
    assert Layout.parse(res.layout) == Layout.parse("0..a\n1..b\n")
    assert _main(["run", fact, "--out", str(tmp_path / "f"), "--workers", "1"]) == 0
    res = read_results(tmp_path / "f" / "results.json")
    assert res.config["env"] == {"factory": "tests.cli_envs:corridor", "kwargs": {"size": 3}}
    assert res.env["state_sizes"] == [6, 6]


BAD_EXPERIMENTS = [
    (EXPERIMENT + 'colour = "red"\n', "methods.asf: method 'asf' has no parameter 'colour'"),
    ('colour = "red"\n' + EXPERIMENT, "unknown field colour; allowed: "),
    (
        EXPERIMENT.replace("[methods.asf]\nw = 128", "[methods.region]\nw = 256"),
        "methods.region: method 'region' has no parameter 'w'; its parameters: radius, ",
    ),
    (
        EXPERIMENT.replace('world = "b"', 'world = "b"\nfactory = "tests.cli_envs:corridor"'),
        "env: give exactly one of world, layout, grid, world_file, world_text, factory; "
        "got world, factory",
    ),
    (EXPERIMENT.split("[methods.asf]")[0], "methods: name at least one method"),
    (EXPERIMENT.replace("[methods.asf]", "[methods.asf"), "invalid TOML"),
    (EXPERIMENT.replace("runs = 2", "runs = two"), "invalid TOML"),
    (EXPERIMENT.replace("[methods.asf]", "[methods.sarsa]"), "unknown method 'sarsa'"),
    (EXPERIMENT.replace('world = "b"', 'world = "zz"'), "unknown world 'zz'"),
    (EXPERIMENT.replace("w = 128", "w = 100"), "w must be divisible by sigma"),
    (EXPERIMENT.replace("runs = 2", "runs = 0"), "runs"),
    (EXPERIMENT.replace('world = "b"', 'layout = "missing.txt"'), "missing.txt"),
]


@pytest.mark.parametrize(
    ("text", "message"), BAD_EXPERIMENTS, ids=[m[:30] for _t, m in BAD_EXPERIMENTS]
)
def test_bad_experiment_files(
    text: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    exp = _write(tmp_path, "exp.toml", text)
    out = tmp_path / "out"
    assert _main(["run", exp, "--out", str(out)]) == 2
    line = _one_line_error(capsys)
    assert line.startswith("asf run: error: ")
    assert message in line
    assert not out.exists()


def test_a_toml_syntax_error_names_the_file_and_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    exp = _write(tmp_path, "exp.toml", EXPERIMENT.replace("[methods.asf]", "[methods.asf"))
    assert _main(["run", exp, "--out", str(tmp_path / "out")]) == 2
    line = _one_line_error(capsys)
    assert line.count(exp) == 1 and "line 5" in line
    assert _main(["run", str(tmp_path / "missing.toml")]) == 2
    assert "does not exist" in _one_line_error(capsys)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--world", "a"], "drop --world/--layout/--env"),
        (["--method", "region"], "the experiment file names the methods; drop --method"),
        (["--env-arg", "size=3"], "drop --env-arg"),
        (["--radius", "1"], "--radius is not a parameter of method asf"),
    ],
)
def test_an_experiment_file_and_contradicting_options(
    extra: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    exp = _write(tmp_path, "exp.toml", EXPERIMENT)
    out = tmp_path / "out"
    assert _main(["run", exp, *extra, "--out", str(out)]) == 2
    assert message in _one_line_error(capsys)
    assert not out.exists()


# --- compare ---------------------------------------------------------------------------------


@extras.needs("matplotlib")
def test_compare_writes_results_table_figure_and_experiment(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmp"
    argv = ["compare", "--world", "b", "--methods", "asf", "single", *TINY, "--out", str(out)]
    assert _main(argv) == 0
    assert capsys.readouterr().err == ""
    files = ["results-asf.json", "results-single.json", "compare.md", "compare.png"]
    pictures = ["maps-asf.png", "policy-asf.png", "maps-single.png", "policy-single.png"]
    assert sorted(p.name for p in out.iterdir()) == sorted([*files, "experiment.toml", *pictures])
    asf, single = (read_results(out / f"results-{m}.json") for m in ("asf", "single"))
    assert [r.seed for r in asf.runs] == [r.seed for r in single.runs]
    table = (out / "compare.md").read_text(encoding="utf-8")
    assert "| asf |" in table and "| single |" in table
    assert (out / "compare.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    written = loads((out / "experiment.toml").read_text(encoding="utf-8"))
    assert list(written["methods"]) == ["asf", "single"] and written["env"] == {"world": "b"}
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left
    again = tmp_path / "again"
    assert _main(["compare", str(out / "experiment.toml"), "--out", str(again)]) == 0
    for m in ("asf", "single"):
        assert read_results(again / f"results-{m}.json") == read_results(out / f"results-{m}.json")


@extras.needs("matplotlib", "pettingzoo", "gymnasium")
def test_compare_formats_and_user_methods(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmp"
    user = "tests.cli_envs:user_method"
    argv = ["compare", "--world", "b", "--methods", "asf", user, *TINY, "--out", str(out)]
    assert _main([*argv, "--format", "png,svg"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"compare.png", "compare.svg", result_file_name(user), "compare.md"} <= names
    assert "compare.pdf" not in names
    assert (out / "compare.svg").read_text(encoding="utf-8").lstrip().startswith("<?xml")
    assert read_results(out / result_file_name(user)).params["alpha"] == 0.2
    capsys.readouterr()
    bad = tmp_path / "bad"
    assert _main([*argv[:-1], str(bad), "--format", "gif"]) == 2
    line = _one_line_error(capsys)
    assert "gif" in line and all(f in line for f in FORMATS)
    assert _main(["compare", "--world", "b", "--methods", "asf", "nosuch", "--out", str(bad)]) == 2
    assert "unknown method 'nosuch'" in _one_line_error(capsys)
    assert _main(["reproduce", "--format", "png,gif", "--out", str(bad)]) == 2
    assert "allowed: " in _one_line_error(capsys)
    assert not bad.exists()


# --- methods ---------------------------------------------------------------------------------


def _sections(text: str) -> dict[str, str]:
    return {block.split()[0]: block for block in text.strip().split("\n\n")}


def test_methods_lists_every_method_with_components_and_parameters(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert _main(["methods"]) == 0
    sections = _sections(capsys.readouterr().out)
    assert set(sections) == set(available_methods())
    builtin = {"single", "full", "asf", "region", "agentwise", "region-agentwise"}
    assert builtin | {"asf-contract", "asf-oscillation"} <= set(sections)
    for name, block in sections.items():
        method = get_method(name)
        for comp in method.components().values():
            assert f"{comp.cls.__module__}:{comp.cls.__qualname__}" in block
        for mp in method.parameters():
            assert re.search(rf"--{re.escape(mp.name.replace('_', '-'))} \S", block), (
                name,
                mp.name,
            )
    assert "--region-w 128" in sections["region"] and "--radius 1" in sections["region"]
    assert "--w 256" in sections["asf"] and "--w " not in sections["region"]
    assert "--w 512" in sections["asf-oscillation"]
    assert "asf.strategies.region:RegionFocus" in sections["region"]


@extras.needs("pettingzoo", "gymnasium")
def test_methods_of_some_names(capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["methods", "region", "tests.cli_envs:user_method"]) == 0
    sections = _sections(capsys.readouterr().out)
    assert list(sections) == ["region", "user-single"]
    assert "--alpha 0.2" in sections["user-single"] and "--alpha 0.3" in sections["region"]
    assert _main(["methods", "sarsa"]) == 2
    assert "unknown method 'sarsa'" in _one_line_error(capsys)


# --- bad input -------------------------------------------------------------------------------


def _bad_files(tmp: Path) -> dict[str, str]:
    (tmp / "invalid.txt").write_text("0..a\n1.xb\n", encoding="utf-8")
    (tmp / "latin1.txt").write_bytes("0.a\n1.b é".encode("latin-1"))
    (tmp / "folder").mkdir()
    (tmp / "afile").write_text("x", encoding="utf-8")
    return {"tmp": str(tmp)}


BAD = [
    (["--world", "zz", "--method", "asf"], "invalid choice: 'zz' (choose from 'a', 'b', 'c'"),
    (["--world", "a", "--method", "sarsa"], "unknown method 'sarsa'; allowed: single, full, asf"),
    (["--world", "a"], "give --method NAME"),
    (["--method", "asf"], "give an environment: --world NAME, --layout FILE or --env"),
    (["--world", "a", "--layout", "{tmp}/invalid.txt", "--method", "asf"], "not allowed with"),
    (["--world", "a", "--env", "tests.cli_envs:corridor", "--method", "asf"], "not allowed with"),
    (["--layout", "{tmp}/missing.txt", "--method", "asf"], "'{tmp}/missing.txt' does not exist"),
    (["--layout", "{tmp}/folder", "--method", "asf"], "is a directory, not a file"),
    (["--layout", "{tmp}/latin1.txt", "--method", "asf"], "is not UTF-8 text"),
    (
        ["--layout", "{tmp}/invalid.txt", "--method", "asf"],
        "invalid layout in '{tmp}/invalid.txt': unknown character 'x' at row 2, column 3; allowed",
    ),
    (["--env", "nosuchmodule:f", "--method", "asf"], "cannot import 'nosuchmodule'"),
    (["--env", "os:getcwd", "--method", "asf"], "expected an asf.envs.MultiAgentEnv or a Petting"),
    (["--env", "tests.cli_envs", "--method", "asf"], "expected 'package.module:name'"),
    (["--world", "a", "--method", "asf", "--alpha", "1.5"], "alpha must be in (0, 1], got 1.5"),
    (
        ["--world", "a", "--method", "asf", "--alpha", "fast"],
        "argument --alpha: expected a number, got 'fast'",
    ),
    (["--world", "a", "--method", "asf", "--w", "2.5"], "argument --w: expected an integer"),
    (["--world", "a", "--method", "asf", "--w", "100"], "w must be divisible by sigma"),
    (["--world", "a", "--method", "asf", "--tau", "0"], "tau must be in (0, 1), got 0.0"),
    (["--world", "a", "--method", "asf", "--detector", "x"], "invalid choice: 'x'"),
    (["--world", "a", "--method", "region", "--drift", "2"], "drift must be in (0, 1], got 2.0"),
    (["--world", "a", "--method", "region", "--radius", "x"], "--radius: expected an integer"),
    (["--world", "a", "--method", "asf", "--watkins=1"], "--watkins"),
    (["--world", "a", "--method", "asf", "--runs", "0"], "--runs: must be an integer >= 1, got 0"),
    (["--world", "a", "--method", "asf", "--trials", "ten"], "--trials: expected an integer"),
    (["--world", "a", "--method", "asf", "--workers", "0"], "--workers: must be an integer >= 1"),
    (["--world", "a", "--method", "asf", "--seed", "-2"], "--seed: must be an integer >= 0"),
    (["--world", "a", "--method", "asf", "--greedy-cap", "0"], "--greedy-cap: must be an integer"),
    (["--world", "a", "--method", "asf", "--storage", "disk"], "invalid choice: 'disk'"),
    (["--world", "a", "--method", "asf", "--out", "{tmp}/afile"], "exists and is not a folder"),
    (["{tmp}/nofile", "--world", "a", "--method", "asf"], "'{tmp}/nofile' is not an experiment"),
    (["{tmp}/afile", "--method", "asf"], "{tmp}/afile: invalid TOML"),
]


@pytest.mark.parametrize(("args", "message"), BAD, ids=[m[:40] for _a, m in BAD])
def test_bad_input_is_one_line_and_exit_2(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fill = _bad_files(tmp_path)
    out = tmp_path / "out"
    argv = ["run", *[a.format(**fill) for a in args], *SMALL]
    if "--out" not in argv:
        argv += ["--out", str(out)]
    assert _main(argv) == 2
    line = _one_line_error(capsys)
    assert line.startswith("asf run: error: ")
    assert message.format(**fill) in line
    assert not out.exists()


@needs_proc
def test_a_dense_table_too_large_is_refused(tmp_path: Path) -> None:
    """Four agents on 100 cells: 100**4 * 5 joint entries per agent, too many for dense storage.

    In a process limited to 1 GB of address space, so that a failed check ends in a
    MemoryError instead of filling the machine's memory.
    """
    import resource

    huge = tmp_path / "huge.txt"
    huge.write_text("\n".join(["0123......", *["." * 10] * 8, "......abcd"]), encoding="utf-8")

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))

    out = tmp_path / "out"
    done = subprocess.run(
        [*_asf(), "run", "--layout", str(huge), "--method", "full", *SMALL, "--out", str(out)],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        cwd=tmp_path,
        timeout=120,
        preexec_fn=limit,
    )
    assert done.returncode == 2, done.stderr[-2000:]
    assert done.stderr.count("\n") == 1 and "use storage 'lazy'" in done.stderr
    assert not out.exists()


@extras.needs("matplotlib")
def test_bad_reproduce_parameters(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "rep"
    assert _main(["reproduce", "--sigma", "0", "--out", str(out)]) == 2
    assert "sigma must be an integer >= 1, got 0" in _one_line_error(capsys)
    assert _main(["reproduce", "--runs", "-1", "--out", str(out)]) == 2
    assert "--runs: must be an integer >= 1" in _one_line_error(capsys)
    assert not out.exists()


# --- Ctrl-C ---------------------------------------------------------------------------------------


def test_an_interrupt_before_any_run_finished_writes_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def interrupt(*_a: object, **_k: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_run_many", interrupt)
    out = tmp_path / "out"
    assert _main(["run", "--world", "a", "--method", "asf", *SMALL, "--out", str(out)]) == 130
    assert "interrupted" in _one_line_error(capsys)
    assert not out.exists()


def test_an_interrupt_while_a_sweep_starts_up_says_it_resumes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # Ctrl-C while the sweep file is read, before the runs began: the same command resumes
    import asf.experiments.sweep as sweep_module

    def interrupt(*_a: object, **_k: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep_module, "load_sweep", interrupt)
    path = tmp_path / "grid.toml"
    path.write_text("# read by the patched loader only\n")
    assert _main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 130
    assert _one_line_error(capsys) == (
        "asf sweep: interrupted before its runs began; run the same command again to resume"
    )


def test_an_interrupt_writes_the_finished_runs_as_partial(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = RunSpec(world="a", method="asf", n_runs=3, n_trials=6)
    finished = [run_one(spec, 1)]

    def interrupt(*_a: object, **_k: object) -> None:
        raise RunsInterrupted([finished], [False])

    monkeypatch.setattr(cli, "_run_many", interrupt)
    out = tmp_path / "out"
    argv = ["run", "--world", "a", "--method", "asf", "--runs", "3", "--trials", "6"]
    assert _main([*argv, "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert "interrupted; 1 finished run(s) written" in err and "Traceback" not in err
    res = read_results(out / "results.json")
    assert res.partial is True and res.n_runs_planned == 3 and res.runs == finished
    assert sorted(p.name for p in out.iterdir()) == ["experiment.toml", "results.json"]


class _Terminal:
    """A process whose stderr is a pseudo-terminal (so that it draws its progress bar)."""

    def __init__(self, argv: list[str], cwd: Path) -> None:
        import pty

        self.master, slave = pty.openpty()
        self.proc = subprocess.Popen(
            argv,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=slave,
            cwd=cwd,
        )
        os.close(slave)
        self.text = b""

    def read(self, timeout: float) -> bool:
        """Read what is there within ``timeout`` s; False once the terminal is closed."""
        ready, _, _ = select.select([self.master], [], [], timeout)
        if not ready:
            return True
        try:
            chunk = os.read(self.master, 4096)
        except OSError:  # EIO: every writer is gone
            return False
        self.text += chunk
        return bool(chunk)

    def wait_for(self, pattern: bytes, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not re.search(pattern, self.text):
            assert time.monotonic() < deadline, f"not seen {pattern!r} in {self.text!r}"
            assert self.proc.poll() is None, f"ended early: {self.text!r}"
            self.read(0.1)

    def children(self) -> list[int]:
        path = Path(f"/proc/{self.proc.pid}/task/{self.proc.pid}/children")
        return [int(p) for p in path.read_text().split()] if path.exists() else []

    def finish(self, timeout: float) -> str:
        stdout, _ = self.proc.communicate(timeout=timeout)
        while self.read(0.2):
            pass
        os.close(self.master)
        return stdout.decode()


def _gone(pids: list[int], timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        alive = [p for p in pids if Path(f"/proc/{p}").exists() and _not_zombie(p)]
        if not alive:
            return True
        time.sleep(0.05)
    return False


def _not_zombie(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


RUNS_DONE = rb"\b[1-9][0-9]*/[0-9]+ runs"


@needs_proc
@extras.needs("matplotlib")
def test_sigint_during_reproduce(tmp_path: Path) -> None:
    """Interrupted after its first finished run: every file valid, complete or partial."""
    parent = tmp_path / "work"
    parent.mkdir()
    out = parent / "out"
    trials = 1000  # world b with single-agent learning takes seconds per run at this length
    argv = [*_asf(), "reproduce", "--runs", "3", "--trials", str(trials), "--workers", "2"]
    term = _Terminal([*argv, "--out", str(out)], tmp_path)
    try:
        term.wait_for(RUNS_DONE, timeout=60)
        workers = term.children()
        assert workers, "no worker processes"
        term.proc.send_signal(signal.SIGINT)
        stdout = term.finish(timeout=60)
    finally:
        if term.proc.poll() is None:
            term.proc.kill()
    assert term.proc.returncode == 130, (stdout, term.text)
    assert b"asf reproduce: interrupted; " in term.text and b"Traceback" not in term.text
    assert _gone(workers), "worker processes left"
    assert [p.name for p in parent.iterdir()] == ["out"]  # no hidden temporary folder
    files = sorted(out.iterdir())
    assert files, "no finished run written"
    assert all(re.fullmatch(r"results-[abc]-(single|full|asf)\.json", f.name) for f in files)
    for f in files:
        res = read_results(f)
        assert res.n_runs_planned == 3
        if res.partial:
            assert 1 <= res.n_runs < 3
        else:
            assert res.n_runs == 3
        assert all(len(r.steps_per_trial) == trials for r in res.runs)
        assert all(r.seed == run_seed(0, r.run) for r in res.runs)
        assert len({r.run for r in res.runs}) == res.n_runs
    assert not (out / "summary.md").exists() and not list(out.glob("figure*"))


@needs_proc
def test_sigint_during_run(tmp_path: Path) -> None:
    parent = tmp_path / "work"
    parent.mkdir()
    out = parent / "out"
    trials = 150  # about a second per run
    argv = [*_asf(), "run", "--world", "b", "--method", "single", "--runs", "6"]
    argv += ["--trials", str(trials), "--workers", "2", "--out", str(out)]
    term = _Terminal(argv, tmp_path)
    try:
        term.wait_for(RUNS_DONE, timeout=60)
        workers = term.children()
        term.proc.send_signal(signal.SIGINT)
        stdout = term.finish(timeout=60)
    finally:
        if term.proc.poll() is None:
            term.proc.kill()
    assert term.proc.returncode == 130, (stdout, term.text)
    assert b"asf run: interrupted; " in term.text and b"Traceback" not in term.text
    assert _gone(workers), "worker processes left"
    assert [p.name for p in parent.iterdir()] == ["out"]
    assert sorted(p.name for p in out.iterdir()) == ["experiment.toml", "results.json"]
    assert loads((out / "experiment.toml").read_text(encoding="utf-8"))["runs"] == 6  # all
    res = read_results(out / "results.json")
    assert res.partial is True and res.n_runs_planned == 6 and 1 <= res.n_runs < 6
    assert all(len(r.steps_per_trial) == trials for r in res.runs)
    spec = RunSpec(world="b", method="single", n_runs=6, n_trials=trials)
    first = res.runs[0]
    assert run_one(spec, first.run) == first  # a finished run, whole and right


# --- progress -------------------------------------------------------------------------------------


@extras.needs("matplotlib")
def test_no_progress_bar_when_stderr_is_not_a_terminal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _main(["reproduce", *TINY, "--horizon", "6", "--out", str(tmp_path / "rep")]) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and "\r" not in captured.out
    assert "claims of section 4.2" in captured.out
    done = subprocess.run(
        [*_asf(), "run", "--world", "b", "--method", "asf", *TINY, "--out", str(tmp_path / "r")],
        capture_output=True,
        stdin=subprocess.DEVNULL,
        cwd=tmp_path,
        timeout=120,
    )
    assert done.returncode == 0 and done.stderr == b""
    assert b"\r" not in done.stdout


@needs_proc
@pytest.mark.parametrize("quiet", [False, True])
def test_progress_bar_on_a_terminal_unless_quiet(quiet: bool, tmp_path: Path) -> None:
    argv = [*_asf(), "run", "--world", "b", "--method", "asf", *TINY, "--out", str(tmp_path / "o")]
    term = _Terminal([*argv, "--quiet"] if quiet else argv, tmp_path)
    try:
        stdout = term.finish(timeout=120)
    finally:
        if term.proc.poll() is None:
            term.proc.kill()
    assert term.proc.returncode == 0
    assert "wrote" in stdout
    if quiet:
        assert term.text == b""
    else:
        # the bar is redrawn in place (a pty turns every "\n" into "\r\n": look for more)
        assert re.search(rb"\rasf run \[[#.]{20}\] [12]/2 runs ", term.text), term.text
        assert b"asf run: 2/2 runs, " in term.text  # the closing line


# --- the console script ---------------------------------------------------------------------------


def test_the_console_script_in_a_subprocess(tmp_path: Path) -> None:
    bad = subprocess.run(
        [*_asf(), "run", "--world", "a", "--method", "asf", "--lam", "2"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        stdin=subprocess.DEVNULL,
        timeout=60,
    )
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr
    assert "lam must be in [0, 1], got 2.0" in bad.stderr
    assert not (tmp_path / "results").exists()


def test_python_dash_m_asf_is_the_command_line(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "asf", "run", "--world", "a", "--method", "asf", "--lam", "2"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        stdin=subprocess.DEVNULL,
        timeout=60,
    )
    assert done.returncode == 2
    assert done.stderr.startswith("asf run: error:") and "lam must be in [0, 1]" in done.stderr
    listed = subprocess.run(
        [sys.executable, "-m", "asf", "methods", "single"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert listed.returncode == 0 and listed.stdout.startswith("single")
