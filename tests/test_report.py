"""Reports of sweeps and results folders: asf.experiments.report and ``asf report``.

The intervals (bootstrap and Wilson) as properties and by their coverage on known distributions;
the per-configuration table on results folders and on synthetic sweep tables (a ``config``
column and axis columns, as ``asf.experiments.load`` gives them for a sweep folder); the files,
the figure chosen by the number of varying axes, atomic writing, and bad input.
"""

from __future__ import annotations

import importlib
import itertools
import math
import shutil
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests import extras

extras.need("pandas")
extras.need("matplotlib")

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from asf import cli
from asf.experiments import RunSpec, make_results, run_many, write_results
from asf.experiments.output import OutputError
from asf.experiments.report import (
    METRICS,
    Report,
    bootstrap_ci,
    heatmap_figure,
    interval_figure,
    line_figure,
    report_markdown,
    run_metrics,
    summarize_runs,
    wilson_interval,
    write_report,
)
from asf.experiments.results import ResultsFormatError

pd: Any = importlib.import_module("pandas")

ROOT = Path(__file__).resolve().parents[1]
V1_FILE = ROOT / "tests" / "data" / "results-v1-b-asf.json"
MAGIC = {"png": b"\x89PNG", "svg": b"<?xml", "pdf": b"%PDF"}
#: Bootstrap resamples where the intervals' precision does not matter.
BOOT = 200


@pytest.fixture(autouse=True)
def _close_figures() -> Iterator[None]:
    yield
    plt.close("all")


# --- data ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def results_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder like ``asf compare``'s: single and asf on world b, 4 runs × 40 trials."""
    out = tmp_path_factory.mktemp("results")
    for method in ("single", "asf"):
        spec = RunSpec(world="b", method=method, n_runs=4, n_trials=40)
        write_results(out / f"results-{method}.json", make_results(spec, run_many([spec])[0]))
    return out


def _copy(folder: Path, tmp_path: Path) -> Path:
    dest = tmp_path / folder.name
    shutil.copytree(folder, dest)
    return dest


def sweep_tables(
    grid: dict[str, Sequence[Any]],
    *,
    worlds: Sequence[str] = ("b",),
    methods: Sequence[str] = ("asf",),
    runs: int = 4,
    trials: int = 30,
    seed: int = 1,
    extra: Sequence[tuple[str, str, dict[str, Any]]] = (),
) -> tuple[Any, Any]:
    """Tables like ``load`` / ``runs_table`` of a sweep folder: the grid × worlds × methods
    (and ``extra`` configurations), a ``config`` column and then one column per axis."""
    rng = np.random.default_rng(seed)
    names = list(grid)
    configs = [
        (w, m, dict(zip(names, values, strict=True)))
        for w in worlds
        for m in methods
        for values in itertools.product(*grid.values())
    ]
    configs += list(extra)
    trial_rows, run_rows = [], []
    for c, (w, m, coords) in enumerate(configs):
        for r in range(runs):
            level = 10 + 5 * c
            for t in range(1, trials + 1):
                trial_rows.append(
                    {
                        "world": w,
                        "method": m,
                        "run": r,
                        "seed": 100 + r,
                        "trial": t,
                        "steps": int(level + rng.integers(0, 10)),
                        "return": float(-level - rng.random()),
                        "config": f"h{c:03d}",
                        **coords,
                    }
                )
            run_rows.append(
                {
                    "world": w,
                    "method": m,
                    "run": r,
                    "seed": 100 + r,
                    "first_expansion": int(rng.integers(2, 20)) if rng.random() < 0.7 else None,
                    "q_entries": float(100 + c),
                    "greedy_success": bool(rng.random() < 0.5),
                    "partial": False,
                    "config": f"h{c:03d}",
                    **coords,
                }
            )
    trials_df = pd.DataFrame(trial_rows)
    runs_df = pd.DataFrame(run_rows)
    runs_df["first_expansion"] = runs_df["first_expansion"].astype("Int64")
    runs_df["greedy_success"] = runs_df["greedy_success"].astype("boolean")
    front = [c for c in runs_df.columns if c not in names]
    trial_front = [c for c in trials_df.columns if c not in names]
    return trials_df[trial_front + names], runs_df[front + names]


def _gids(fig: Figure, prefix: str) -> list[str]:
    found = fig.findobj(lambda a: str(a.get_gid() or "").startswith(prefix))
    return [str(a.get_gid())[len(prefix) :] for a in found]


# --- intervals -------------------------------------------------------------------------------

values_st = st.lists(
    st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_subnormal=False),
    min_size=2,
    max_size=25,
)
non_constant = values_st.filter(lambda xs: len(set(xs)) > 1)


@given(
    st.floats(min_value=-1e9, max_value=1e9, allow_nan=False),
    st.integers(min_value=2, max_value=50),
)
def test_the_interval_of_a_constant_is_that_constant(value: float, n: int) -> None:
    assert bootstrap_ci([value] * n) == (value, value, value)


@given(non_constant)
def test_the_mean_is_pandas_mean_and_inside_its_interval(xs: list[float]) -> None:
    mean, lo, hi = bootstrap_ci(xs, n_boot=500)
    assert mean == pytest.approx(float(pd.Series(xs).mean()), rel=1e-12, abs=1e-9)
    assert lo <= mean <= hi
    assert min(min(xs), mean) <= lo and hi <= max(max(xs), mean)


@settings(max_examples=30)
@given(non_constant, st.integers(min_value=0, max_value=2**32))
def test_the_interval_is_deterministic_for_a_seed(xs: list[float], seed: int) -> None:
    first = bootstrap_ci(xs, n_boot=300, rng=seed)
    assert bootstrap_ci(xs, n_boot=300, rng=seed) == first
    assert bootstrap_ci(xs, n_boot=300, rng=np.random.default_rng(seed)) == first


@settings(max_examples=30)
@given(non_constant)
def test_more_runs_of_the_same_spread_give_a_narrower_interval(xs: list[float]) -> None:
    _m1, lo1, hi1 = bootstrap_ci(xs, n_boot=2000, rng=1)
    _m4, lo4, hi4 = bootstrap_ci(xs * 4, n_boot=2000, rng=1)
    assert hi4 - lo4 < hi1 - lo1


def test_one_value_has_no_interval_and_none_has_no_mean() -> None:
    one = bootstrap_ci([7.5])
    assert one[0] == 7.5 and math.isnan(one[1]) and math.isnan(one[2])
    mean, lo, hi = bootstrap_ci([7.5, math.nan])
    assert mean == 7.5 and math.isnan(lo) and math.isnan(hi)
    assert all(math.isnan(v) for v in bootstrap_ci([]))
    assert all(math.isnan(v) for v in bootstrap_ci([math.nan, math.nan]))


def test_one_generator_advances_across_intervals() -> None:
    rng = np.random.default_rng(5)
    a = bootstrap_ci([1.0, 2.0, 4.0, 8.0], n_boot=300, rng=rng)
    b = bootstrap_ci([1.0, 2.0, 4.0, 8.0], n_boot=300, rng=rng)
    assert a != b  # the second drew further along the same Generator
    assert bootstrap_ci([1.0, 2.0, 4.0, 8.0], n_boot=300, rng=5) == a


@pytest.mark.parametrize(
    ("draw", "true_mean"),
    [
        (lambda rng, n: rng.normal(5.0, 2.0, n), 5.0),
        (lambda rng, n: rng.exponential(3.0, n), 3.0),
        (lambda rng, n: rng.integers(0, 2, n).astype(float), 0.5),
    ],
    ids=["normal", "exponential", "bernoulli"],
)
def test_bootstrap_coverage_on_known_distributions(draw: Any, true_mean: float) -> None:
    rng = np.random.default_rng(2024)
    boot = np.random.default_rng(7)
    hits = 0
    n_sets = 300
    for _ in range(n_sets):
        _m, lo, hi = bootstrap_ci(draw(rng, 40), n_boot=1000, rng=boot)
        hits += lo <= true_mean <= hi
    # A 95 % percentile bootstrap covers about 93-95 % at n = 40; 300 sets: sd about 1.3 %.
    assert 0.88 <= hits / n_sets <= 0.99


@pytest.mark.parametrize("p", [0.05, 0.3, 0.5])
def test_wilson_coverage(p: float) -> None:
    rng = np.random.default_rng(3)
    n, sets = 40, 2000
    ks = rng.binomial(n, p, size=sets)
    hits = sum(lo <= p <= hi for _r, lo, hi in (wilson_interval(int(k), n) for k in ks))
    assert 0.90 <= hits / sets <= 0.99


def test_wilson_known_values_and_edges() -> None:
    rate, lo, hi = wilson_interval(18, 25)
    assert rate == 0.72
    assert lo == pytest.approx(0.52420, abs=1e-4) and hi == pytest.approx(0.85718, abs=1e-4)
    assert wilson_interval(0, 10)[:2] == (0.0, 0.0)
    assert wilson_interval(10, 10)[0::2] == (1.0, 1.0)
    assert 0.0 < wilson_interval(0, 10)[2] < 0.35
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    narrow = wilson_interval(50, 100, confidence=0.5)
    wide = wilson_interval(50, 100, confidence=0.99)
    assert wide[1] < narrow[1] < 0.5 < narrow[2] < wide[2]


@pytest.mark.parametrize("bad", [0, 1, 1.5, -0.1])
def test_a_confidence_outside_0_1_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="confidence"):
        bootstrap_ci([1.0, 2.0], confidence=bad)
    with pytest.raises(ValueError, match="confidence"):
        wilson_interval(1, 2, confidence=bad)


def test_bad_counts_are_refused() -> None:
    with pytest.raises(ValueError, match="n_boot"):
        bootstrap_ci([1.0, 2.0], n_boot=0)
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(3, 2)


# --- the tables ------------------------------------------------------------------------------


def _expected_final(trials: Any, key: list[str], last: int) -> Any:
    """Each run's mean steps over its last ``last`` trials, computed another way."""
    ordered = trials.sort_values([*key, "run", "trial"])
    tail = ordered.groupby([*key, "run"], sort=False).tail(last)
    return tail.groupby([*key, "run"])["steps"].mean()


def test_run_metrics_of_a_sweep_table() -> None:
    trials, runs = sweep_tables({"w": [64, 128]}, trials=30)
    per_run = run_metrics(trials, runs, last=5)
    assert per_run.attrs["axes"] == ["w"]
    assert list(per_run.columns[:6]) == ["world", "method", "w", "config", "run", "seed"]
    assert len(per_run) == len(runs)
    expected = _expected_final(trials, ["config"], 5)
    got = per_run.set_index(["config", "run"])["final_steps"]
    assert np.allclose(got.sort_index().to_numpy(), expected.sort_index().to_numpy())
    assert (per_run["trials_averaged"] == 5).all()
    fe = runs["first_expansion"]
    assert (per_run["expanded"].to_numpy() == fe.notna().to_numpy()).all()
    assert per_run["greedy_success"].isin([0.0, 1.0]).all()


def test_summary_means_equal_pandas_group_means() -> None:
    trials, runs = sweep_tables({"w": [32, 64, 128]}, methods=("asf", "region"), runs=6)
    table = summarize_runs(trials, runs, last=10, n_boot=BOOT)
    per_run = run_metrics(trials, runs, last=10)
    by = per_run.groupby("config", sort=False)
    assert list(table["config"]) == list(dict.fromkeys(runs["config"]))
    assert table["n_runs"].tolist() == by.size().tolist()
    for metric in ("final_steps", "final_return", "q_entries"):
        assert table[f"{metric}_mean"].tolist() == pytest.approx(by[metric].mean().tolist())
    assert table["first_expansion_n"].tolist() == by["expanded"].sum().tolist()
    assert table["first_expansion_mean"].tolist() == pytest.approx(
        by["first_expansion"].mean().tolist(), nan_ok=True
    )
    assert table["expansion_rate_mean"].tolist() == pytest.approx(by["expanded"].mean().tolist())
    assert table["greedy_success_mean"].tolist() == pytest.approx(
        by["greedy_success"].mean().tolist()
    )
    for metric in METRICS:
        have = table[f"{metric}_lo"].notna()
        assert (table.loc[have, f"{metric}_lo"] <= table.loc[have, f"{metric}_mean"]).all()
        assert (table.loc[have, f"{metric}_mean"] <= table.loc[have, f"{metric}_hi"]).all()


def test_summary_columns_and_attrs() -> None:
    trials, runs = sweep_tables({"w": [64, 128], "detector": ["paper", "robust"]})
    table = summarize_runs(trials, runs, confidence=0.9, n_boot=100, seed=3)
    stats = [f"{m}_{s}" for m in METRICS for s in ("n", "mean", "lo", "hi")]
    assert list(table.columns) == ["world", "method", "w", "detector", "config", "n_runs", *stats]
    assert table["n_runs"].dtype == "int64" and table["first_expansion_n"].dtype == "int64"
    assert table["final_steps_mean"].dtype == "float64"
    assert table.attrs == {
        "axes": ["w", "detector"],
        "last": 20,
        "confidence": 0.9,
        "n_boot": 100,
        "seed": 3,
    }


def test_summary_is_deterministic_for_a_seed() -> None:
    trials, runs = sweep_tables({"w": [64, 128]})
    a = summarize_runs(trials, runs, seed=11, n_boot=BOOT)
    b = summarize_runs(trials, runs, seed=11, n_boot=BOOT)
    c = summarize_runs(trials, runs, seed=12, n_boot=BOOT)
    pd.testing.assert_frame_equal(a, b)
    assert not a["final_steps_lo"].equals(c["final_steps_lo"])
    assert a["final_steps_mean"].equals(c["final_steps_mean"])


def test_degenerate_configurations() -> None:
    trials, runs = sweep_tables({"w": [64, 128, 256]}, runs=3)
    # w = 64: no run expanded; w = 128: every run has the same steps; w = 256: one run.
    runs.loc[runs["w"] == 64, "first_expansion"] = pd.NA
    trials.loc[trials["w"] == 128, "steps"] = 17
    keep = (trials["w"] != 256) | (trials["run"] == 0)
    trials, runs = trials[keep], runs[(runs["w"] != 256) | (runs["run"] == 0)]
    table = summarize_runs(trials, runs, n_boot=BOOT).set_index("w")
    none = table.loc[64]
    assert none["first_expansion_n"] == 0
    assert math.isnan(none["first_expansion_mean"]) and math.isnan(none["first_expansion_hi"])
    assert none["expansion_rate_mean"] == 0.0 and none["expansion_rate_lo"] == 0.0
    assert 0.0 < none["expansion_rate_hi"] < 1.0  # Wilson: not a zero-width interval
    same = table.loc[128]
    assert same["final_steps_mean"] == same["final_steps_lo"] == same["final_steps_hi"] == 17.0
    one = table.loc[256]
    assert one["n_runs"] == 1 and one["final_steps_n"] == 1
    assert not math.isnan(one["final_steps_mean"])
    assert math.isnan(one["final_steps_lo"]) and math.isnan(one["final_steps_hi"])
    text = report_markdown(table.reset_index())
    assert "| 1 | " in text


def test_last_longer_than_the_runs_averages_every_trial() -> None:
    trials, runs = sweep_tables({"w": [64]}, trials=8, runs=2)
    per_run = run_metrics(trials, runs, last=20)
    assert (per_run["trials_averaged"] == 8).all()
    expected = trials.groupby("run")["steps"].mean().tolist()
    assert per_run["final_steps"].tolist() == pytest.approx(expected)


def test_axes_can_be_given_and_a_table_without_config_uses_them() -> None:
    trials, runs = sweep_tables({"w": [64, 128]})
    trials, runs = trials.drop(columns="config"), runs.drop(columns="config")
    table = summarize_runs(trials, runs, axes=["w"], n_boot=BOOT)
    assert table["w"].tolist() == [64, 128] and "config" not in table.columns
    # Without the axes, two configurations of one (world, method) hold the same runs twice.
    with pytest.raises(ValueError, match=r"run 0 of world b, method asf more than once"):
        summarize_runs(trials, runs, n_boot=BOOT)


def test_tables_missing_columns_are_refused_naming_them() -> None:
    trials, runs = sweep_tables({"w": [64]})
    with pytest.raises(ValueError, match=r"the runs table lacks the column.*q_entries"):
        summarize_runs(trials, runs.drop(columns="q_entries"))
    with pytest.raises(ValueError, match=r"the trials table lacks the column.*steps"):
        summarize_runs(trials.drop(columns="steps"), runs)
    with pytest.raises(ValueError, match="no runs"):
        summarize_runs(trials.iloc[:0], runs.iloc[:0])
    with pytest.raises(ValueError, match="an axis cannot be named n_runs"):
        summarize_runs(trials.assign(n_runs=1), runs.assign(n_runs=1), axes=["n_runs"])


def test_trials_of_runs_the_runs_table_lacks_are_refused() -> None:
    trials, runs = sweep_tables({"w": [64]}, runs=3)
    with pytest.raises(ValueError, match="trials table holds runs"):
        summarize_runs(trials, runs[runs["run"] != 2])


# --- the report of a results folder ----------------------------------------------------------


def test_report_of_a_results_folder(results_dir: Path, tmp_path: Path) -> None:
    folder = _copy(results_dir, tmp_path)
    rep = write_report(folder, n_boot=BOOT)
    assert isinstance(rep, Report)
    assert rep.out == (folder / "report").resolve()
    assert [p.name for p in rep.paths[:2]] == ["report.csv", "report.md"]
    assert all(p.is_file() and p.parent == rep.out for p in rep.paths)
    assert rep.table[["world", "method", "n_runs"]].values.tolist() == [
        ["b", "asf", 4],
        ["b", "single", 4],
    ]
    back = pd.read_csv(rep.csv)
    assert list(back.columns) == list(rep.table.columns)
    assert np.allclose(
        back["final_steps_mean"].to_numpy(), rep.table["final_steps_mean"].to_numpy()
    )
    # No axis varies in a results folder: one interval figure per metric.
    assert {f.kind for f in rep.figures} == {"interval"}
    assert [f.metric for f in rep.figures] == [
        m for m in METRICS if rep.table[f"{m}_n"].gt(0).any()
    ]
    assert rep.figures[0].paths[0].name == "final_steps.png"
    assert rep.figures[0].paths[0].read_bytes().startswith(MAGIC["png"])
    text = rep.markdown.read_text(encoding="utf-8")
    assert text.startswith(f"# Report: {folder.name}\n")
    assert "| world | method | runs | final steps (last 20) |" in text
    single = rep.table.set_index("method").loc["single"]
    assert "0.00 [0.00, " in text and "(0/4)" in text  # single-agent never expands
    assert single["first_expansion_n"] == 0
    caption = "final steps (mean of the last 20 trials) of every configuration"
    assert f"![{caption}](final_steps.png)" in text


def test_the_same_report_twice_is_the_same_and_replaces_the_folder(
    results_dir: Path, tmp_path: Path
) -> None:
    folder = _copy(results_dir, tmp_path)
    first = write_report(folder, formats=(), n_boot=BOOT)
    csv, md = first.csv.read_bytes(), first.markdown.read_bytes()
    (first.out / "final_steps.png").write_bytes(b"\x89PNG old figure")
    again = write_report(folder, formats=(), n_boot=BOOT)
    assert again.csv.read_bytes() == csv and again.markdown.read_bytes() == md
    assert not (again.out / "final_steps.png").exists()  # replaced as a whole
    other_seed = write_report(folder, formats=(), seed=1, n_boot=BOOT)
    assert other_seed.csv.read_bytes() != csv


def test_formats_are_written_and_none_skips_figures(results_dir: Path, tmp_path: Path) -> None:
    rep = write_report(results_dir, tmp_path / "rep", formats=("svg", "pdf"), n_boot=BOOT)
    fig = rep.figures[0]
    assert [p.suffix for p in fig.paths] == [".svg", ".pdf"]
    for p in fig.paths:
        assert p.read_bytes().startswith(MAGIC[p.suffix[1:]])
    bare = write_report(results_dir, tmp_path / "bare", formats=(), n_boot=BOOT)
    assert bare.figures == () and [p.name for p in bare.paths] == ["report.csv", "report.md"]
    assert "## Figures" not in bare.markdown.read_text(encoding="utf-8")


def test_a_version_1_file_has_no_returns(tmp_path: Path) -> None:
    rep = write_report(V1_FILE, tmp_path / "rep", formats=(), n_boot=BOOT)
    row = rep.table.iloc[0]
    assert row["final_return_n"] == 0 and math.isnan(row["final_return_mean"])
    assert row["final_steps_n"] == 2
    assert any("returns are not recorded" in n for n in rep.notes)


def test_a_results_file_reports_beside_itself(results_dir: Path, tmp_path: Path) -> None:
    folder = _copy(results_dir, tmp_path)
    rep = write_report(folder / "results-asf.json", formats=(), n_boot=BOOT)
    assert rep.out == (folder / "report").resolve()
    assert rep.table["method"].tolist() == ["asf"]


# --- figures by the number of varying axes ---------------------------------------------------


def test_one_numeric_axis_draws_lines_with_bands(tmp_path: Path) -> None:
    trials, runs = sweep_tables(
        {"w": [32, 64, 128, 256]},
        methods=("asf", "region"),
        extra=[("b", "single", {"w": None})],
    )
    rep = write_report((trials, runs), tmp_path / "rep", n_boot=BOOT)
    assert {f.kind for f in rep.figures} == {"line"}
    assert [f.metric for f in rep.figures] == list(METRICS)
    assert [p.name for p in rep.figures[0].paths] == ["final_steps-w.png"]
    assert rep.figures[0].axes == ("w",)
    assert rep.figures[0].combos == (("b", "asf"), ("b", "region"), ("b", "single"))
    fig = rep.figures[0].figure
    assert sorted(_gids(fig, "mean:")) == ["b/asf", "b/region"]
    assert _gids(fig, "reference:") == ["b/single"]  # the method without w: a flat line
    assert sorted(_gids(fig, "ci:")) == ["b/asf", "b/region", "b/single"]
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["32", "64", "128", "256"]
    assert ax.get_xlabel() == "w"
    lines = {str(a.get_gid()): a for a in fig.findobj(lambda a: a.get_gid() is not None)}
    asf_line = lines["mean:b/asf"]
    assert asf_line.get_xdata().tolist() == [32, 64, 128, 256]
    table = rep.table[rep.table["method"] == "asf"]
    assert asf_line.get_ydata().tolist() == pytest.approx(table["final_steps_mean"].tolist())
    # Greyscale-safe: no two lines share their line style and marker.
    styles = {
        (str(line.get_linestyle()), str(line.get_marker()))
        for gid, line in lines.items()
        if gid.startswith(("mean:", "reference:"))
    }
    assert len(styles) == 3
    text = rep.markdown.read_text(encoding="utf-8")
    assert "| world | method | w | runs |" in text and "| b | single | – | 4 |" in text


def test_an_unordered_numeric_axis_is_drawn_in_order_of_value(tmp_path: Path) -> None:
    trials, runs = sweep_tables({"w": [256, 32, 128]})
    fig = line_figure(summarize_runs(trials, runs, n_boot=BOOT), "final_steps", "w")
    line = fig.findobj(lambda a: a.get_gid() == "mean:b/asf")[0]
    assert line.get_xdata().tolist() == [32, 128, 256]
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["32", "128", "256"]


def test_a_categorical_axis_keeps_the_sweep_order(tmp_path: Path) -> None:
    trials, runs = sweep_tables(
        {"detector": ["paper", "robust", "cq"]}, worlds=("b", "c"), methods=("asf",)
    )
    rep = write_report((trials, runs), tmp_path / "rep", formats=("png",), n_boot=BOOT)
    assert {f.kind for f in rep.figures} == {"line"}
    fig = rep.figures[0].figure
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["paper", "robust", "cq"]
    assert sorted(_gids(fig, "mean:")) == ["b/asf", "c/asf"]
    assert rep.figures[0].paths[0].name == "final_steps-detector.png"


def test_two_axes_draw_an_annotated_heatmap_per_world_and_method(tmp_path: Path) -> None:
    trials, runs = sweep_tables(
        {"w": [128, 256], "detector": ["paper", "robust", "cq"]}, worlds=("b", "c")
    )
    rep = write_report((trials, runs), tmp_path / "rep", n_boot=BOOT)
    assert {f.kind for f in rep.figures} == {"heatmap"}
    first = rep.figures[0]
    assert first.axes == ("w", "detector") and first.combos == (("b", "asf"), ("c", "asf"))
    assert [p.name for p in first.paths] == ["final_steps-w-detector.png"]
    fig = first.figure
    assert sorted(_gids(fig, "heatmap:")) == ["b/asf", "c/asf"]
    panel = next(a for a in fig.axes if a.get_title() == "b / asf")
    assert [t.get_text() for t in panel.get_xticklabels()] == ["128", "256"]
    assert [t.get_text() for t in panel.get_yticklabels()] == ["paper", "robust", "cq"]
    cells = [t for t in panel.texts if t.get_gid() == "cell:b/asf"]
    assert len(cells) == 6
    # Each cell shows the mean and the interval of its configuration.
    row = rep.table[
        (rep.table["world"] == "b") & (rep.table["w"] == 256) & (rep.table["detector"] == "cq")
    ].iloc[0]
    cell = next(t for t in cells if t.get_position() == (1, 2))
    mean_text, interval_text = cell.get_text().split("\n")
    assert float(mean_text) == pytest.approx(row["final_steps_mean"], abs=0.06)
    lo, hi = (float(v) for v in interval_text.strip("[]").split(", "))
    assert lo == pytest.approx(row["final_steps_lo"], abs=0.06)
    assert hi == pytest.approx(row["final_steps_hi"], abs=0.06)
    image = fig.findobj(lambda a: a.get_gid() == "heatmap:b/asf")[0]
    assert image.get_array().shape == (3, 2)
    assert image.get_cmap().name.startswith("cividis")


def test_a_missing_cell_of_a_heatmap_is_marked(tmp_path: Path) -> None:
    trials, runs = sweep_tables({"w": [128, 256], "detector": ["paper", "robust"]})
    drop = runs[(runs["w"] == 256) & (runs["detector"] == "robust")]["config"].iloc[0]
    trials, runs = trials[trials["config"] != drop], runs[runs["config"] != drop]
    fig = heatmap_figure(
        summarize_runs(trials, runs, n_boot=BOOT), "final_steps", ("w", "detector")
    )
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert texts.count("–") == 1


def test_three_axes_get_no_figure_and_a_note(tmp_path: Path) -> None:
    trials, runs = sweep_tables({"w": [128, 256], "detector": ["paper", "cq"], "tau": [0.1, 0.2]})
    rep = write_report((trials, runs), tmp_path / "rep", n_boot=BOOT)
    assert rep.figures == ()
    assert any("3 axes vary (w, detector, tau)" in n for n in rep.notes)
    assert "3 axes vary (w, detector, tau)" in rep.markdown.read_text(encoding="utf-8")


def test_methods_with_different_axes_get_their_own_figures(tmp_path: Path) -> None:
    asf_t, asf_r = sweep_tables({"w": [64, 128]}, methods=("asf",))
    reg_t, reg_r = sweep_tables({"radius": [0, 1, 2]}, methods=("region",), seed=2)
    reg_t["config"] = "r" + reg_t["config"]
    reg_r["config"] = "r" + reg_r["config"]
    trials = pd.concat([asf_t.assign(radius=None), reg_t.assign(w=None)], ignore_index=True)
    runs = pd.concat([asf_r.assign(radius=None), reg_r.assign(w=None)], ignore_index=True)
    cols = [c for c in runs.columns if c not in ("w", "radius")] + ["w", "radius"]
    runs = runs[cols]
    rep = write_report((trials, runs), tmp_path / "rep", n_boot=BOOT)
    names = {p.name for f in rep.figures for p in f.paths}
    assert {"final_steps-w.png", "final_steps-radius.png"} <= names
    by_axis = {f.axes: f.combos for f in rep.figures if f.metric == "final_steps"}
    assert by_axis == {("w",): (("b", "asf"),), ("radius",): (("b", "region"),)}


def test_figures_draw_into_given_axes() -> None:
    trials, runs = sweep_tables({"w": [64, 128], "detector": ["paper", "cq"]}, worlds=("b", "c"))
    table = summarize_runs(trials, runs, n_boot=BOOT)
    fig, axes = plt.subplots(1, 2)
    assert heatmap_figure(table, "q_entries", ("w", "detector"), ax=axes) is fig
    assert axes[0].get_title() == "b / asf" and axes[1].get_title() == "c / asf"
    with pytest.raises(ValueError, match="2 panels"):
        heatmap_figure(table, "q_entries", ("w", "detector"), ax=axes[0])
    one = table[table["detector"] == "paper"]
    fig2, ax = plt.subplots()
    assert line_figure(one, "expansion_rate", "w", ax=ax) is fig2
    assert ax.get_ylim() == pytest.approx((-0.04, 1.04))
    fig3, ax3 = plt.subplots()
    assert interval_figure(table, "final_steps", ax=ax3) is fig3
    assert len(ax3.get_yticklabels()) == len(table)


def test_figure_functions_refuse_ambiguous_tables() -> None:
    trials, runs = sweep_tables({"w": [64, 128], "detector": ["paper", "cq"]})
    table = summarize_runs(trials, runs, n_boot=BOOT)
    with pytest.raises(ValueError, match="several rows with the same w"):
        line_figure(table, "final_steps", "w")
    with pytest.raises(ValueError, match="unknown metric 'steps'"):
        line_figure(table, "steps", "w")
    with pytest.raises(ValueError, match="two different axes"):
        heatmap_figure(table, "final_steps", ("w", "w"))
    with pytest.raises(ValueError, match=r"lacks the column.*nope"):
        line_figure(table, "final_steps", "nope")


# --- Markdown --------------------------------------------------------------------------------


def _row(**stats: float) -> dict[str, Any]:
    row: dict[str, Any] = {"world": "b", "method": "asf", "n_runs": 25}
    for m in METRICS:
        row.update({f"{m}_n": 25, f"{m}_mean": math.nan, f"{m}_lo": math.nan, f"{m}_hi": math.nan})
    row.update(stats)
    return row


def test_markdown_formats_means_and_intervals() -> None:
    table = pd.DataFrame(
        [
            _row(
                final_steps_mean=12.84,
                final_steps_lo=12.11,
                final_steps_hi=13.62,
                first_expansion_n=18,
                first_expansion_mean=14.2,
                first_expansion_lo=12.0,
                first_expansion_hi=16.5,
                expansion_rate_mean=0.72,
                expansion_rate_lo=0.524,
                expansion_rate_hi=0.857,
                q_entries_mean=1925.0,
                q_entries_lo=1625.0,
                q_entries_hi=2525.0,
                final_return_mean=-30.49,
                final_return_lo=-30.52,
                final_return_hi=-30.46,
            )
        ]
    )
    table.attrs = {"axes": [], "last": 20, "confidence": 0.95, "n_boot": 2000, "seed": 0}
    text = report_markdown(table, title="T", notes=["a note"])
    row = next(line for line in text.splitlines() if line.startswith("| b |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[:4] == ["b", "asf", "25", "12.8 [12.1, 13.6]"]
    assert cells[4] == "-30.49 [-30.52, -30.46]"
    assert cells[5] == "14.2 [12.0, 16.5] (n = 18)"
    assert cells[6] == "0.72 [0.52, 0.86] (18/25)"
    assert cells[7] == "–"
    assert cells[8] == "1925 [1625, 2525]"
    assert text.startswith("# T\n") and "- a note" in text
    assert "95 % confidence interval" in text and "2000 resamples, seed 0" in text


def test_markdown_escapes_pipes_in_names() -> None:
    table = pd.DataFrame([_row(final_steps_mean=3.0)])
    table["world"] = "a|b"
    assert "| a\\|b | asf |" in report_markdown(table)


# --- bad input and atomic writing ------------------------------------------------------------


def test_a_missing_source_is_named(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="nope: no such sweep folder, results folder"):
        write_report(tmp_path / "nope")


def test_an_empty_folder_is_named(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match=r"empty: nothing to report: not a sweep folder"):
        write_report(tmp_path / "empty")
    assert list((tmp_path / "empty").iterdir()) == []


def test_a_file_that_is_not_results_is_refused(tmp_path: Path) -> None:
    (tmp_path / "notes.json").write_text('{"hello": 1}', encoding="utf-8")
    with pytest.raises(ResultsFormatError, match=r"notes\.json"):
        write_report(tmp_path / "notes.json")


@pytest.mark.parametrize("formats", [("gif",), ("png", "jpeg")])
def test_an_unknown_format_is_refused_before_anything(
    results_dir: Path, tmp_path: Path, formats: tuple[str, ...]
) -> None:
    with pytest.raises(ValueError, match=rf"unknown figure format '{formats[-1]}'.*png, svg, pdf"):
        write_report(results_dir, tmp_path / "rep", formats=formats)
    assert not (tmp_path / "rep").exists()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"last": 0}, "last"), ({"confidence": 1.0}, "confidence"), ({"n_boot": 0}, "n_boot")],
)
def test_bad_parameters_are_refused(
    results_dir: Path, tmp_path: Path, kwargs: dict[str, Any], match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        write_report(results_dir, tmp_path / "rep", **kwargs)
    assert not (tmp_path / "rep").exists()


def test_tables_need_an_out() -> None:
    trials, runs = sweep_tables({"w": [64]})
    with pytest.raises(ValueError, match="give out"):
        write_report((trials, runs))


def test_an_out_holding_other_files_is_never_replaced(results_dir: Path, tmp_path: Path) -> None:
    folder = _copy(results_dir, tmp_path)
    before = sorted(p.name for p in folder.iterdir())
    with pytest.raises(OutputError, match=r"holds files asf report did not write"):
        write_report(folder, folder, formats=(), n_boot=BOOT)
    assert sorted(p.name for p in folder.iterdir()) == before
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.md").write_text("my notes", encoding="utf-8")
    with pytest.raises(OutputError, match=r"thesis\.md"):
        write_report(folder, mine, formats=(), n_boot=BOOT)
    assert (mine / "thesis.md").read_text(encoding="utf-8") == "my notes"


def test_a_failure_while_writing_leaves_the_old_report(
    results_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = _copy(results_dir, tmp_path)
    old = write_report(folder, formats=("png",), n_boot=BOOT)
    before = {p.name: p.read_bytes() for p in old.out.iterdir()}
    plots = importlib.import_module("asf.experiments.plots")
    real = plots.save_figure
    calls = []

    def failing(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        return real(*args, **kwargs)

    monkeypatch.setattr(plots, "save_figure", failing)
    with pytest.raises(OSError, match="No space left"):
        write_report(folder, seed=5, formats=("png",), n_boot=BOOT)
    assert {p.name: p.read_bytes() for p in old.out.iterdir()} == before
    assert sorted(p.name for p in folder.iterdir()) == [
        "report",
        "results-asf.json",
        "results-single.json",
    ]  # no temporary folder, no lock file left


# --- the command line ------------------------------------------------------------------------


def _main(argv: list[str]) -> int:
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


def test_cli_report(results_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "rep"
    argv = ["report", str(results_dir), "--out", str(out), "--last", "10"]
    argv += ["--confidence", "0.9", "--bootstrap", "300", "--seed", "4", "--format", "png", "svg"]
    assert _main(argv) == 0
    printed = capsys.readouterr().out
    assert "asf report: 2 configurations, 8 runs" in printed and "wrote 14 files" in printed
    assert (out / "final_steps.svg").is_file() and (out / "final_steps.png").is_file()
    lib = write_report(results_dir, tmp_path / "lib", last=10, confidence=0.9, n_boot=300, seed=4)
    assert (out / "report.csv").read_bytes() == lib.csv.read_bytes()
    assert "last 10 trials" in (out / "report.md").read_text(encoding="utf-8")


def test_cli_formats_comma_separated(
    results_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "rep"
    assert _main(["report", str(results_dir), "--out", str(out), "--format", "pdf,svg"]) == 0
    assert (out / "q_entries.pdf").is_file() and (out / "q_entries.svg").is_file()
    assert not (out / "q_entries.png").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["{missing}"], "no such sweep folder, results folder or results file"),
        (["{empty}"], "nothing to report: not a sweep folder"),
        (["{results}", "--format", "gif"], "--format: unknown format gif; allowed: png, svg, pdf"),
        (["{results}", "--out", "{results}"], "holds files asf report did not write"),
        (["{results}", "--confidence", "95"], "argument --confidence: must be a level between"),
        (["{results}", "--bootstrap", "0"], "argument --bootstrap: must be an integer from 1"),
        (["{results}", "--last", "x"], "argument --last: expected an integer, got 'x'"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(
    results_dir: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    args: list[str],
    message: str,
) -> None:
    (tmp_path / "empty").mkdir()
    folder = _copy(results_dir, tmp_path)
    where = {"missing": tmp_path / "missing", "empty": tmp_path / "empty", "results": folder}
    argv = ["report", *(a.format(**where) for a in args)]
    before = sorted(p.name for p in folder.iterdir())
    assert _main(argv) == 2
    line = _one_line_error(capsys)
    assert line.startswith("asf report: error: ") and message in line
    assert sorted(p.name for p in folder.iterdir()) == before


def test_report_of_a_sweep_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The whole path: asf sweep writes a store, asf.experiments.load reads it with config and
    # axis columns, asf report draws w as a line, with single-agent (no w) as a reference.
    pytest.importorskip("asf.experiments.store")
    sweep = tmp_path / "small.toml"
    sweep.write_text(
        'runs = 2\ntrials = 12\nseed = 0\n[env]\nworld = "b"\n'
        "[methods.asf]\nw = [64, 128]\n[methods.single]\n",
        encoding="utf-8",
    )
    folder = tmp_path / "sweep"
    assert _main(["sweep", str(sweep), "--out", str(folder), "-q"]) == 0
    capsys.readouterr()
    assert _main(["report", str(folder), "--bootstrap", "200"]) == 0
    assert "3 configurations, 6 runs" in capsys.readouterr().out
    table = pd.read_csv(folder / "report" / "report.csv")
    assert table["method"].tolist() == ["asf", "asf", "single"]
    assert table["w"].tolist()[:2] == [64, 128] and math.isnan(table["w"].iloc[2])
    assert table["config"].str.len().eq(64).all()
    assert (folder / "report" / "final_steps-w.png").is_file()
    text = (folder / "report" / "report.md").read_text(encoding="utf-8")
    assert "| b | single | – | 2 |" in text


def test_ctrl_c_during_asf_report_says_nothing_was_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def interrupted(*_args: Any, **_kwargs: Any) -> Any:
        raise KeyboardInterrupt

    monkeypatch.setattr("asf.experiments.report.write_report", interrupted)
    assert cli.main(["report", str(tmp_path)]) == 130
    err = capsys.readouterr().err
    assert err == "asf report: interrupted; nothing written\n"
    assert not (tmp_path / "report").exists()
