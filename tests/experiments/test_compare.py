"""``asf compare``: several methods on one world, with the same seeds."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from asf import cli
from tests import extras


@extras.needs("matplotlib")
def test_compare_writes_the_table_the_figure_and_one_results_file_per_method(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmp"
    argv = [
        "compare",
        "--world",
        "b",
        "--methods",
        "asf",
        "region",
        "single",
        "--runs",
        "2",
        "--trials",
        "12",
        "--workers",
        "1",
        "--w",
        "32",
        "--out",
        str(out),
    ]
    assert cli.main(argv) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "compare.md",
        "compare.png",
        "experiment.toml",
        "maps-asf.png",
        "maps-region.png",
        "maps-single.png",
        "policy-asf.png",
        "policy-region.png",
        "policy-single.png",
        "results-asf.json",
        "results-region.json",
        "results-single.json",
    ]
    table = (out / "compare.md").read_text()
    for m in ("asf", "region", "single"):
        assert f"| {m} |" in table
    assert "mean return, last 12 trials" in table
    # --w is asf's detector window: it reaches asf and nothing else
    params = {
        m: json.loads((out / f"results-{m}.json").read_text())["params"]
        for m in ("asf", "region", "single")
    }
    assert params["asf"]["w"] == 32 and "w" not in params["region"] and "w" not in params["single"]
    # the return column is the mean over runs of the team return over the last trials
    doc = json.loads((out / "results-single.json").read_text())
    mean = sum(sum(sum(t) for t in r["returns_per_trial"]) / 12 for r in doc["runs"]) / 2
    row = next(line for line in table.splitlines() if line.startswith("| single |"))
    assert row.split(" | ")[4] == f"{mean:.1f}"
    seeds = {
        m: [r["seed"] for r in json.loads((out / f"results-{m}.json").read_text())["runs"]]
        for m in ("asf", "region", "single")
    }
    assert seeds["asf"] == seeds["region"] == seeds["single"]
    printed = capsys.readouterr().out
    assert "region" in printed and "Q entries per agent" in printed
    assert not list(tmp_path.glob(".cmp.*")), "temporary folder left behind"


def test_compare_rejects_an_unknown_method(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["compare", "--world", "b", "--methods", "asf", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope" in err[0] and "region" in err[0]


@extras.needs("matplotlib")
def test_compare_rejects_contraction_on_lazy_storage(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmp"
    code = cli.main(
        [
            "compare",
            "--world",
            "b",
            "--methods",
            "asf-contract",
            "--storage",
            "lazy",
            "--runs",
            "1",
            "--trials",
            "2",
            "--out",
            str(out),
        ]
    )
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "dense" in err[0]
    assert not out.exists()


@extras.needs("matplotlib")
def test_compare_formats_and_the_figure_named_in_the_table(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    argv = [
        "compare",
        "--world",
        "a",
        "--methods",
        "single",
        "full",
        "--runs",
        "1",
        "--trials",
        "3",
        "--workers",
        "1",
        "--format",
        "svg,pdf",
        "--out",
        str(out),
        "-q",
    ]
    assert cli.main(argv) == 0
    assert (out / "compare.svg").exists() and (out / "compare.pdf").exists()
    assert not (out / "compare.png").exists()
    assert "![compare.svg](compare.svg)" in (out / "compare.md").read_text()


def test_compare_refuses_an_option_none_of_the_methods_has(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = cli.main(["compare", "--world", "b", "--methods", "single", "full", "--w", "32"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--w" in err[0] and "--alpha" in err[0]


# --- expansion maps and greedy policies -------------------------------------------------------

MAPS_ARGV = ["--world", "b", "--methods", "asf", "region", "--runs", "2", "--trials", "20"]
MAPS_ARGV += ["--workers", "1", "--w", "16", "-q"]


@extras.needs("matplotlib")
def test_compare_writes_each_methods_maps_and_policy_beside_its_table(tmp_path: Path) -> None:
    from asf.experiments.maps import expansion_map, trained_agents
    from asf.experiments.replay import spec_of
    from asf.experiments.results import read_results

    out, plain = tmp_path / "cmp", tmp_path / "plain"
    assert cli.main(["compare", *MAPS_ARGV, "--out", str(out)]) == 0
    assert cli.main(["compare", *MAPS_ARGV, "--out", str(plain), "--no-maps"]) == 0
    pictures = ["maps-asf.png", "maps-region.png", "policy-asf.png", "policy-region.png"]
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([*(p.name for p in plain.iterdir()), *pictures])
    for name in pictures:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the maps change nothing else: the results files are the same bytes
    for m in ("asf", "region"):
        assert (out / f"results-{m}.json").read_bytes() == (
            plain / f"results-{m}.json"
        ).read_bytes()
    table = (out / "compare.md").read_text()
    assert "| maps |" not in (plain / "compare.md").read_text()
    assert "## Expansion maps" not in (plain / "compare.md").read_text()
    row = next(line for line in table.splitlines() if line.startswith("| region |"))
    assert row.endswith("| [maps](maps-region.png), [policy](policy-region.png) |")
    assert (
        "![maps-asf.png](maps-asf.png)" in table
        and "![policy-region.png](policy-region.png)" in table
    )
    assert "Run 0 of each method" in table
    # the maps are of run 0: the agents of its record
    res = read_results(out / "results-region.json")
    trained = trained_agents(spec_of(res), 0)
    assert trained.result.steps_per_trial == res.runs[0].steps_per_trial
    assert any(expansion_map(a, trained.env).expanded.any() for a in trained.agents)


@extras.needs("matplotlib")
def test_compare_maps_follow_the_formats_and_the_chosen_run(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    argv = ["compare", *MAPS_ARGV, "--out", str(out), "--format", "svg", "--maps-run", "1"]
    assert cli.main(argv) == 0
    names = {p.name for p in out.iterdir()}
    assert {"maps-asf.svg", "policy-asf.svg", "maps-region.svg", "policy-region.svg"} <= names
    assert not [n for n in names if n.endswith(".png")]
    table = (out / "compare.md").read_text()
    assert "Run 1 of each method" in table and "[maps](maps-asf.svg)" in table


@extras.needs("matplotlib")
def test_compare_refuses_a_maps_run_it_does_not_make(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cmp"
    assert cli.main(["compare", *MAPS_ARGV, "--out", str(out), "--maps-run", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--maps-run 2" in err[0] and "0 to 1" in err[0]
    assert not out.exists()
    # without maps, the run number does not matter
    assert cli.main(["compare", *MAPS_ARGV, "--out", str(out), "--maps-run", "2", "--no-maps"]) == 0


def test_compare_methods_checks_the_maps_run_before_running(tmp_path: Path) -> None:
    from asf.experiments import RunSpec, compare_methods

    specs = [RunSpec(world="b", method=m, n_runs=2, n_trials=3) for m in ("single", "full")]
    for bad in (2, -1, True):
        with pytest.raises(ValueError, match="maps_run"):
            compare_methods(tmp_path / "cmp", specs, name="b", maps_run=bad)
    assert not (tmp_path / "cmp").exists()


@extras.needs("matplotlib", "pettingzoo", "gymnasium")
def test_compare_on_an_environment_that_is_not_a_grid_world_notes_it_has_no_maps(
    tmp_path: Path,
) -> None:
    out = tmp_path / "cmp"
    argv = ["compare", "--env", "tests.cli_envs:fixed_length", "--methods", "single", "full"]
    argv += ["--runs", "1", "--trials", "3", "--workers", "1", "--out", str(out), "-q"]
    assert cli.main(argv) == 0
    assert not list(out.glob("maps-*")) and not list(out.glob("policy-*"))
    table = (out / "compare.md").read_text()
    assert "No maps for `single` (its environment is not a grid world)" in table
    assert "| maps |" not in table
