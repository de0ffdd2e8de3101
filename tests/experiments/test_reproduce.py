"""``asf reproduce`` with tiny runs: every output, atomic replacement, and plotting errors."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from asf import cli
from asf.experiments import RunSpec, load, read_results
from asf.experiments import plots as plots_module
from asf.experiments.plots import PlotDependencyError, figure1, require_matplotlib
from asf.experiments.reproduce import reproduce_paper, reproduce_specs
from tests import extras

PNG = b"\x89PNG\r\n\x1a\n"
OUTPUTS = sorted(
    [f"results-{w}-{m}.json" for w in "abc" for m in ("single", "full", "asf")]
    + ["figure1.png", "figure3.png", "summary.md"]
)
HORIZON_OUTPUTS = sorted(
    [f"results-{w}-{m}.json" for w in "abc" for m in ("single", "full", "asf")] + ["figure3.png"]
)


def _main(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


@extras.needs("matplotlib")
def test_reproduce_writes_every_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "docs" / "results"
    argv = ["reproduce", "--runs", "2", "--trials", "4", "--horizon", "8", "--workers", "1"]
    assert _main([*argv, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == sorted([*OUTPUTS, "8-trials"])
    assert sorted(p.name for p in (out / "8-trials").iterdir()) == HORIZON_OUTPUTS
    assert sorted(p.name for p in out.parent.iterdir()) == ["results"]  # no temporary folder
    for w in "abc":
        for m in ("single", "full", "asf"):
            res = read_results(out / f"results-{w}-{m}.json")
            assert (res.world, res.method, res.n_runs) == (w, m, 2)
            assert res.params["n_trials"] == 4
            # Figure 1's single-agent runs on (a), (b) and every ASF-Q run keep their signals.
            assert (res.runs[0].signals is not None) == (
                m == "asf" or (m, w) in {("single", "a"), ("single", "b")}
            )
            # the second part: the same runs, continued
            longer = read_results(out / "8-trials" / f"results-{w}-{m}.json")
            assert (longer.world, longer.method, longer.n_runs) == (w, m, 2)
            assert longer.params["n_trials"] == 8 and longer.runs[0].signals is None
            for short, long in zip(res.runs, longer.runs, strict=True):
                assert short.seed == long.seed
                assert long.steps_per_trial[:4] == short.steps_per_trial
    for fig in ("figure1.png", "figure3.png", "8-trials/figure3.png"):
        assert (out / fig).read_bytes().startswith(PNG)
    summary = (out / "summary.md").read_text(encoding="utf-8")
    assert "`asf reproduce --runs 2 --trials 4 --horizon 8 --workers 1 --out" in summary
    assert summary.count("\n## World") == 3 and "## The claims of section 4.2" in summary
    assert "![figure3.png](figure3.png)" in summary
    assert "## The paper's horizon: the same runs continued to 8 trials" in summary
    assert summary.count("\n### World") == 3 and "### The claims at 8 trials" in summary
    assert "![8-trials/figure3.png](8-trials/figure3.png)" in summary
    assert "elapsed:" in printed and "claims of section 4.2:" in printed
    assert "the same claims at 8 trials:" in printed
    assert "then the same runs to 8 trials" in printed
    assert "8-trials/results-c-asf.json" in printed and "8-trials/figure3.png" in printed
    # each part is a results folder of its own
    assert len(load(out)) == 9 * 2 * 4 and len(load(out / "8-trials")) == 9 * 2 * 8


@extras.needs("matplotlib")
@pytest.mark.parametrize(
    ("trials", "horizon", "expected"),
    [(100, None, 300), (299, None, 300), (300, None, None), (400, None, None), (4, 0, None)],
)
def test_the_default_horizon_is_300_trials_unless_the_runs_are_that_long(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    trials: int,
    horizon: int | None,
    expected: int | None,
) -> None:
    from asf.experiments import reproduce as reproduce_module

    planned: list[list[RunSpec]] = []

    def no_runs(specs: list[RunSpec], *_a: object, **_k: object) -> None:
        planned.append(list(specs))
        raise RuntimeError("planned")

    monkeypatch.setattr(reproduce_module, "run_many", no_runs)
    argv = ["reproduce", "--runs", "1", "--trials", str(trials), "--out", str(tmp_path / "r")]
    if horizon is not None:
        argv += ["--horizon", str(horizon)]
    with pytest.raises(RuntimeError, match="planned"):
        cli.main(argv)
    (specs,) = planned
    assert [s.n_trials for s in specs[:9]] == [trials] * 9
    assert [s.n_trials for s in specs[9:]] == ([expected] * 9 if expected else [])


@extras.needs("matplotlib")
@pytest.mark.parametrize("horizon", ["4", "3"])
def test_a_horizon_not_beyond_the_trials_is_refused_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], horizon: str
) -> None:
    out = tmp_path / "r"
    argv = ["reproduce", "--runs", "1", "--trials", "4", "--horizon", horizon, "--out", str(out)]
    assert _main(argv) == 2
    err = capsys.readouterr().err
    assert f"--horizon {horizon}" in err and "above the reproduction's 4" in err
    assert "0 leaves the second part out" in err
    assert not out.exists()
    with pytest.raises(ValueError, match="above the reproduction's 4; got 4"):
        reproduce_paper(out, reproduce_specs(n_runs=1, n_trials=4), horizon=4)
    assert not out.exists()


@extras.needs("matplotlib")
def test_a_failed_reproduction_leaves_the_folder_as_it_was(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "results"
    out.mkdir()
    (out / "summary.md").write_text("old", encoding="utf-8")
    (out / "notes.txt").write_text("mine", encoding="utf-8")

    def broken(*_a: object, **_k: object) -> None:
        raise RuntimeError("figure failed")

    monkeypatch.setattr(plots_module, "figure3", broken)
    specs = reproduce_specs(n_runs=1, n_trials=2)
    with pytest.raises(RuntimeError, match="figure failed"):
        reproduce_paper(out, specs, log=lambda _s: None, force=True, horizon=None)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "summary.md"]
    assert (out / "summary.md").read_text(encoding="utf-8") == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]


@extras.needs("matplotlib")
def test_reproduce_needs_the_signals_of_figure1(tmp_path: Path) -> None:
    specs = [RunSpec(world=w, method="single", n_runs=1, n_trials=2) for w in "ab"]
    with pytest.raises(ValueError, match="figure 1 needs the signals"):
        reproduce_paper(tmp_path / "r", specs)
    assert not (tmp_path / "r").exists()


def test_missing_matplotlib_is_a_clear_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    with pytest.raises(PlotDependencyError, match=r"pip install 'asf-marl\[plot\]'"):
        require_matplotlib()
    out = tmp_path / "rep"
    assert _main(["reproduce", "--runs", "1", "--trials", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and "matplotlib" in err
    assert not out.exists()


def test_figure1_refuses_results_without_signals(tmp_path: Path) -> None:
    from asf.experiments.parallel import make_results, run_many

    spec = RunSpec(world="a", method="single", n_runs=1, n_trials=2)
    res = make_results(spec, run_many([spec])[0])
    with pytest.raises(ValueError, match="hold no detector signals"):
        figure1({"a": res}, tmp_path / "f.png")
    assert not (tmp_path / "f.png").exists()


@extras.needs("matplotlib")
def test_ctrl_c_while_drawing_keeps_every_finished_result(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from asf.experiments import RunsInterrupted

    def interrupted(*_a: object, **_k: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(plots_module, "figure1", interrupted)
    out = tmp_path / "out"
    specs = reproduce_specs(n_runs=2, n_trials=3)
    with pytest.raises(RunsInterrupted) as stop:
        reproduce_paper(out, specs, horizon=5)
    assert stop.value.complete == [True] * 2 * len(specs)
    names = sorted(str(p.relative_to(out)) for p in out.rglob("*.json"))
    assert names == sorted(
        [f"results-{s.world}-{s.method_name}.json" for s in specs]
        + [f"5-trials/results-{s.world}-{s.method_name}.json" for s in specs]
    )
    for name in names:
        res = read_results(out / name)
        assert not res.partial and res.n_runs == 2
    assert not list(tmp_path.glob(".out.*")), "temporary folder left behind"


@extras.needs("matplotlib")
def test_a_folder_with_results_is_refused_before_any_run_without_force(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from asf.experiments import OutputError
    from asf.experiments import reproduce as reproduce_module

    out = tmp_path / "results"
    out.mkdir()
    (out / "summary.md").write_text("old", encoding="utf-8")

    def no_runs(*_a: object, **_k: object) -> None:
        raise AssertionError("a run started")

    monkeypatch.setattr(reproduce_module, "run_many", no_runs)
    with pytest.raises(OutputError, match="--force"):
        reproduce_paper(out, reproduce_specs(n_runs=1, n_trials=2))
    assert [p.name for p in out.iterdir()] == ["summary.md"]


@extras.needs("matplotlib")
def test_force_replaces_the_folder_whole(tmp_path: Path) -> None:
    out = tmp_path / "results"
    out.mkdir()
    (out / "notes.txt").write_text("mine", encoding="utf-8")
    done = reproduce_paper(out, reproduce_specs(n_runs=1, n_trials=2), force=True, horizon=3)
    names = sorted(p.name for p in out.iterdir())
    assert "notes.txt" not in names and "summary.md" in names and "3-trials" in names
    assert sorted(str(p.relative_to(out)) for p in done.files) == sorted(
        str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]
