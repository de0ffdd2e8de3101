"""``--engine`` on the command line: the same records from either engine, a clear refusal when a
part has no compiled counterpart, and the Python path for it under ``auto``."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from asf import cli
from asf.experiments import RunSpec, run_one
from tests import extras

extras.need("numba")

RUNS = ["--runs", "3", "--trials", "30", "--workers", "1"]


def _main(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


@pytest.mark.parametrize(("world", "method"), [("b", "asf"), ("c", "full"), ("a", "single")])
def test_either_engine_writes_the_same_results(tmp_path: Path, world: str, method: str) -> None:
    files = {}
    for engine in ("python", "compiled", "auto"):
        out = tmp_path / engine
        argv = ["run", "--world", world, "--method", method, *RUNS, "--engine", engine]
        assert _main([*argv, "--out", str(out), "-q"]) == 0
        files[engine] = (out / "results.json").read_bytes()
    assert files["python"] == files["compiled"] == files["auto"]


def test_compiled_refuses_a_part_without_a_counterpart_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    argv = ["run", "--world", "b", "--method", "examples.passage_focus:passage", *RUNS]
    assert _main([*argv, "--engine", "compiled", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "--engine compiled: agent 0's focus PassageFocus has no compiled counterpart" in err
    assert "--engine auto runs it on the Python path" in err
    assert not out.exists()
    assert _main([*argv, "--engine", "auto", "--out", str(out), "-q"]) == 0


def test_auto_says_why_at_debug_level(caplog: pytest.LogCaptureFixture) -> None:
    spec = RunSpec(world="b", method="agentwise", n_runs=1, n_trials=3)
    with caplog.at_level(logging.DEBUG, logger="asf"):
        auto = run_one(spec, 0)
    assert "AgentwiseFocus has no compiled counterpart" in caplog.text
    python = run_one(
        RunSpec(world="b", method="agentwise", n_runs=1, n_trials=3, engine="python"), 0
    )
    assert auto == python


def test_the_engine_is_not_part_of_a_configuration() -> None:
    a = RunSpec(world="b", method="asf", engine="python")
    b = RunSpec(world="b", method="asf", engine="compiled")
    assert a == b and a.config() == b.config()
    with pytest.raises(ValueError, match="unknown engine 'numba'; allowed: auto, python, compiled"):
        RunSpec(world="b", engine="numba")


def test_a_sweep_on_either_engine_stores_the_same_and_refuses_like_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from asf.experiments.store import read_sweep

    sweep = tmp_path / "s.toml"
    sweep.write_text(
        'runs = 2\ntrials = 20\n[env]\nworld = ["b", "c"]\n[methods.asf]\n[methods.single]\n',
        encoding="utf-8",
    )
    got = {}
    for engine in ("python", "compiled"):
        out = tmp_path / engine
        argv = ["sweep", str(sweep), "--out", str(out), "--workers", "1", "-q"]
        assert _main([*argv, "--engine", engine]) == 0
        got[engine] = [(e.config, e.results.runs) for e in read_sweep(out)]
    assert got["python"] == got["compiled"] and len(got["python"]) == 4
    bad = tmp_path / "bad.toml"
    bad.write_text(
        'runs = 1\ntrials = 2\n[env]\nworld = "b"\n[methods.agentwise]\n', encoding="utf-8"
    )
    capsys.readouterr()
    argv = ["sweep", str(bad), "--out", str(tmp_path / "b"), "--engine", "compiled"]
    assert _main(argv) == 2
    assert "AgentwiseFocus has no compiled counterpart" in capsys.readouterr().err


def test_auto_keeps_huge_tables_on_the_python_path(caplog: pytest.LogCaptureFixture) -> None:
    from asf.experiments import parallel

    spec = RunSpec(world="b", method="full", n_runs=1, n_trials=2)
    with caplog.at_level(logging.DEBUG, logger="asf"):
        run_one(spec, 0)
    assert "Python path" not in caplog.text  # 2 x 625 keys: compiled
    caplog.clear()
    small_limit = 1000
    old, parallel.AUTO_MAX_KEYS = parallel.AUTO_MAX_KEYS, small_limit
    try:
        with caplog.at_level(logging.DEBUG, logger="asf"):
            auto = run_one(spec, 0)
        assert "1,250 Q-table rows: converting them would cost more" in caplog.text
        caplog.clear()
        # a lazy table holds only the rows touched: none at the start, so it compiles
        lazy = RunSpec(world="b", method="full", n_runs=1, n_trials=2, storage="lazy")
        with caplog.at_level(logging.DEBUG, logger="asf"):
            run_one(lazy, 0)
        assert "Python path" not in caplog.text
        compiled = run_one(
            RunSpec(world="b", method="full", n_runs=1, n_trials=2, engine="compiled"), 0
        )
    finally:
        parallel.AUTO_MAX_KEYS = old
    assert auto == compiled
