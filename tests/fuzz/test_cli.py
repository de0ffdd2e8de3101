"""Target 3: the command line in process, ``asf.cli.main(argv)``, with argv from a grammar.

A subcommand (run, compare, methods, export, reproduce), then options among the real ones and
made-up ones, with hostile values: huge and negative integers, nan, empty and very long strings,
``/dev/zero``, ``/proc/self/mem``, a FIFO, a directory, a dangling symlink, generated experiment
files. Work is always bounded: ``--budget 20000`` is appended to every command that takes it
(the last one wins), and ``--workers 1`` and a fresh ``--out`` unless the grammar gave its own.
The command runs in a scratch folder, so that relative paths land there.

Outcome: return status 0 or 2 (or SystemExit 0 / 2 from argparse's --help and --version);
a refusal (status 2) prints exactly one line on stderr. Any other status or exception (also
KeyboardInterrupt), more than one line of refusal, or a hang is a defect.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from asf import cli
from tests.fuzz._harness import FUZZ, Target, report

CLI = Target("command line: asf.cli.main")
COUNTER = itertools.count()


@pytest.fixture(scope="module", autouse=True)
def _report() -> Iterator[None]:
    yield
    report([CLI])


@pytest.fixture(scope="module")
def place() -> Iterator[Path]:
    """A scratch folder with the special files the grammar names; the commands run in it."""
    old = Path.cwd()
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        os.mkfifo(root / "fifo")
        (root / "dir").mkdir()
        (root / "dangling").symlink_to(root / "missing")
        (root / "layout.txt").write_text("0.a\n1.b\n")
        (root / "unreachable.txt").write_text("0#a\n")
        (root / "big.txt").write_text(("." * 3000 + "\n") * 3000)
        (root / "bom.txt").write_bytes(b"\xef\xbb\xbf0.a\r\n\r\n1.b\r\n")
        (root / "bad.txt").write_bytes(b"\xff0a")
        (root / "exp-ok.toml").write_text(
            'runs = 1\ntrials = 2\nmax_steps = 50\n[env]\nworld = "b"\n[methods.asf]\n'
        )
        (root / "exp-big.toml").write_text('runs = 100000\n[env]\nworld = "b"\n[methods.asf]\n')
        (root / "exp-bad.toml").write_text("[env\n")
        os.chdir(root)
        try:
            # a real results file for export
            cli.main(["run", "--world", "b", "--method", "single", "--runs", "1", "--trials",
                      "2", "--workers", "1", "--out", str(root / "res"), "-q"])  # fmt: skip
            yield root
        finally:
            os.chdir(old)


def _paths(root: Path) -> list[str]:
    return [
        "/dev/zero", "/dev/null", "/proc/self/mem", "/dev/urandom", str(root / "fifo"),
        str(root / "dir"), str(root / "dangling"), str(root / "layout.txt"),
        str(root / "unreachable.txt"), str(root / "big.txt"), str(root / "bom.txt"),
        str(root / "bad.txt"), str(root / "missing"), str(root / "res"),
        str(root / "res" / "results.json"), str(root / "exp-ok.toml"), str(root / "exp-big.toml"),
        str(root / "exp-bad.toml"), str(root / "gen.toml"), "x" * 300, "a/" * 3000,
        "layout.txt", "dir/" + "y" * 256,
    ]  # fmt: skip


INT_TEXT = st.one_of(
    st.integers(-3, 5).map(str),
    st.sampled_from(
        [
            "0",
            "-1",
            "1",
            "2",
            "1000",
            str(2**63 - 1),
            str(2**63),
            str(2**70),
            str(10**12),
            str(10**30),
            "1e3",
            "nan",
            "inf",
            "",
            " 3",
            "0x10",
            "٣",
            "1_000",
            "+2",
            "3.0",
            "9" * 5000,
        ]
    ),
)
TEXT = st.one_of(st.text(max_size=12), st.sampled_from(["", "-", "--", "-q", "x" * 10000]))
WORLDS = st.sampled_from(["a", "b", "c", "zz", "", "B"])
# fmt: off
METHODS = st.sampled_from(["asf", "single", "full", "region", "agentwise", "region-agentwise",
                           "asf-contract", "nope", "", "tests.cli_envs:user_method",
                           "no_such_module_xyz:m", "asf:nothing"])
ENVS = st.sampled_from(["tests.cli_envs:corridor", "tests.cli_envs:fixed_length",
                        "tests.cli_envs:nothing", "no_such_module_xyz:f", ":", "asf", ""])
# fmt: on
ENV_ARGS = st.one_of(
    st.sampled_from(
        [
            "size=3",
            "size=10000000",
            "size=-1",
            "size=null",
            "max_cycles=5",
            "size=[1]",
            "x=1",
            "=1",
            "size",
            "size=" + "9" * 400,
            "size=1e999",
        ]
    ),
    TEXT,
)


@st.composite
def argvs(draw: st.DrawFn, root: Path) -> list[str]:
    paths = st.one_of(st.sampled_from(_paths(root)), TEXT)
    cmd = draw(st.sampled_from(["run", "run", "run", "compare", "compare", "methods", "export",
                                "reproduce", "", "bogus", "--help", "--version"]))  # fmt: skip
    argv = [cmd] if cmd else []
    options = {
        "--world": WORLDS, "--method": METHODS, "--methods": METHODS, "--runs": INT_TEXT,
        "--trials": INT_TEXT, "--max-steps": INT_TEXT, "--greedy-cap": INT_TEXT,
        "--seed": INT_TEXT, "--w": INT_TEXT, "--region-w": INT_TEXT, "--radius": INT_TEXT,
        "--alpha": st.sampled_from(["0.3", "nan", "inf", "-0.0", "2", "1e-400", "x"]),
        "--workers": INT_TEXT, "--out": paths, "--layout": paths, "--format": st.sampled_from(
            ["png", "svg,pdf", "png,png", "", "jpg", ",", "svg," * 100]),
        "--budget": INT_TEXT, "--env": ENVS, "--env-arg": ENV_ARGS, "--storage":
        st.sampled_from(["dense", "lazy", "x"]), "--csv": paths, "--xyz": TEXT,
        "--record-signals": None, "--force": None, "-q": None, "-v": None, "--help": None,
    }  # fmt: skip
    names = list(options)
    for _ in range(draw(st.integers(0, 6))):
        name = draw(st.one_of(st.sampled_from(names), st.sampled_from(names),
                              st.text(max_size=6).map(lambda t: "--" + t)))  # fmt: skip
        argv.append(name)
        strategy = options.get(name, TEXT)
        if strategy is not None and draw(st.integers(0, 9)) > 0:  # sometimes the value is missing
            argv.append(draw(strategy))
    if draw(st.integers(0, 2)) == 0:  # positional: an experiment file, a method, a results path
        argv.insert(min(1, len(argv)), draw(paths))
        if draw(st.booleans()):
            _write_experiment(root / "gen.toml", draw(st.text(max_size=80)), draw)
    if cmd == "run" and draw(st.booleans()):  # often a valid, small command
        argv += ["--world", "b", "--method", draw(METHODS), "--runs", "1", "--trials", "2",
                 "--max-steps", "40", "--greedy-cap", "10"]  # fmt: skip
    if cmd in ("run", "compare", "reproduce"):
        if "--workers" not in argv:
            argv += ["--workers", "1"]
        if "--out" not in argv:
            argv += ["--out", str(root / "out" / f"o{next(COUNTER)}")]
        argv += ["--budget", "20000"]
    return argv


def _write_experiment(path: Path, noise: str, draw: st.DrawFn) -> None:
    runs = draw(st.sampled_from(["1", "0", "-1", str(2**63), "1e3", '"1"', "nan"]))
    world = draw(st.sampled_from(['world = "b"', 'world = "q"', 'grid = "0a"', 'layout = "fifo"',
                                  'layout = "/dev/zero"', 'factory = ":"', ""]))  # fmt: skip
    method = draw(st.sampled_from(["asf", "nope", '"x y"', "single"]))
    text = f"runs = {runs}\ntrials = 2\nmax_steps = 30\n[env]\n{world}\n[methods.{method}]\n"
    if draw(st.integers(0, 3)) == 0:
        text += noise
    path.write_text(text, encoding="utf-8", errors="surrogatepass")


def _run(argv: list[str]) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status: Any = cli.main(argv)
        except SystemExit as exc:  # argparse: --help, --version, usage errors
            status = ("exit", exc.code)
    return status, err.getvalue()


class Refused(Exception):
    """Status 2 with one line on stderr: the documented refusal."""


class Defect(Exception):
    """Any other outcome of a command that returned."""


def _outcome(argv: list[str]) -> None:
    reason = _check(_run(argv))
    if reason == "refused":
        raise Refused
    if reason:
        raise Defect(reason)


def _check(result: tuple[Any, str]) -> str | None:
    status, err = result
    if isinstance(status, tuple):
        code = status[1]
        if code not in (0, 2, None):
            return f"SystemExit({code!r})"
        if code == 2 and len(err.splitlines()) != 1:
            return f"usage error of {len(err.splitlines())} lines: {err!r}"
        return "refused" if code == 2 else None
    if status not in (0, 2):
        return f"status {status!r}: {err[-300:]!r}"
    if status == 2:
        lines = err.splitlines()
        if len(lines) != 1:
            return f"refusal of {len(lines)} lines: {err[-600:]!r}"
        return "refused"
    return None


@FUZZ
@given(data=st.data())
def _fuzz_cli(place: Path, data: st.DataObject) -> None:
    argv = data.draw(argvs(place), label="argv")
    CLI.classify(lambda: _outcome(argv), (Refused,), argv)
    shutil.rmtree(place / "out", ignore_errors=True)


def test_command_line(place: Path) -> None:
    _fuzz_cli(place)
    CLI.assert_no_defects()
