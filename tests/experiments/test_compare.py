"""``asf compare``: several methods on one world, with the same seeds."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from asf import cli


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
