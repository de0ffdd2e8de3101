"""Results files as tidy tables: asf.experiments.tidy."""

from __future__ import annotations

import json
import math
import statistics
import sys
from pathlib import Path
from typing import Any

import pytest

from asf.experiments import RunSpec, make_results, read_results, run_many, write_results
from asf.experiments.results import Results, ResultsFormatError
from asf.experiments.tidy import (
    CSV_DTYPES,
    RUN_COLUMNS,
    TRIAL_COLUMNS,
    export_csv,
    load,
    load_csv,
    runs_table,
)
from tests import extras

pd: Any = extras.need("pandas")

ROOT = Path(__file__).resolve().parents[2]
# A format-version-1 file (two runs of docs/results/results-b-asf.json as version 1 wrote it).
V1_FILE = ROOT / "tests" / "data" / "results-v1-b-asf.json"
V1_ROWS = 2 * 100
DOCS_RESULTS = ROOT / "docs" / "results"
METHODS = ("single", "asf", "asf-contract")
N_RUNS = 3
N_TRIALS = 60  # long enough for asf to expand in every run on world b


def _results(
    method: str, world: str = "b", n_runs: int = N_RUNS, n_trials: int = N_TRIALS
) -> Results:
    spec = RunSpec(world=world, method=method, n_runs=n_runs, n_trials=n_trials)
    return make_results(spec, run_many([spec])[0])


@pytest.fixture(scope="module")
def compare_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder like the one ``asf compare`` writes: results-<method>.json and more."""
    out = tmp_path_factory.mktemp("compare")
    for method in METHODS:
        write_results(out / f"results-{method}.json", _results(method))
    (out / "compare.md").write_text("| method | steps |\n", encoding="utf-8")
    (out / "compare.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    return out


@pytest.fixture(scope="module")
def loaded(compare_dir: Path) -> list[Results]:
    """The folder's results, in order of file name (the order :func:`load` reads them in)."""
    return [read_results(p) for p in sorted(compare_dir.glob("results-*.json"))]


# --- load -------------------------------------------------------------------------------------


def test_one_row_per_run_and_trial_in_file_run_trial_order(
    compare_dir: Path, loaded: list[Results]
) -> None:
    df = load(compare_dir)
    assert len(df) == sum(res.n_runs * res.params["n_trials"] for res in loaded)
    assert tuple(df.columns) == (*TRIAL_COLUMNS, "return_0", "return_1")
    assert list(df.index) == list(range(len(df)))
    expected = [
        (res.method, run.run, run.seed, t, steps)
        for res in loaded
        for run in res.runs
        for t, steps in enumerate(run.steps_per_trial, start=1)
    ]
    got = list(df[["method", "run", "seed", "trial", "steps"]].itertuples(index=False, name=None))
    assert got == expected
    assert set(df["world"]) == {"b"}
    assert not df["partial"].any()


def test_dtypes(compare_dir: Path) -> None:
    dtypes = load(compare_dir).dtypes
    for col in ("run", "seed", "trial", "steps"):
        assert dtypes[col] == "int64", col
    for col in ("return", "return_0", "return_1"):
        assert dtypes[col] == "float64", col
    assert dtypes["success"] == "boolean"
    assert dtypes["collisions"] == "Int64"
    assert dtypes["expanded"] == "bool"
    assert dtypes["partial"] == "bool"
    assert pd.api.types.is_string_dtype(dtypes["world"])
    assert pd.api.types.is_string_dtype(dtypes["method"])


def test_mean_steps_per_method_and_trial(compare_dir: Path, loaded: list[Results]) -> None:
    means = load(compare_dir).groupby(["method", "trial"])["steps"].mean()
    assert len(means) == len(METHODS) * N_TRIALS
    for res in loaded:
        for t in range(N_TRIALS):
            direct = statistics.fmean(run.steps_per_trial[t] for run in res.runs)
            assert means[(res.method, t + 1)] == pytest.approx(direct)


def test_returns_success_and_collisions_follow_the_records(
    compare_dir: Path, loaded: list[Results]
) -> None:
    df = load(compare_dir).set_index(["method", "run", "trial"])
    for res in loaded:
        for run in res.runs:
            assert run.returns_per_trial is not None
            assert run.reached_per_trial is not None
            assert run.collisions_per_trial is not None
            for t in range(N_TRIALS):
                row = df.loc[(res.method, run.run, t + 1)]
                returns = run.returns_per_trial[t]
                assert row["return"] == pytest.approx(sum(returns))
                assert [row["return_0"], row["return_1"]] == returns
                assert row["success"] == all(run.reached_per_trial[t])
                assert row["collisions"] == run.collisions_per_trial[t]


def test_expanded_flips_at_the_first_expansion_trial(
    compare_dir: Path, loaded: list[Results]
) -> None:
    df = load(compare_dir)
    for res in loaded:
        for run in res.runs:
            rows = df[(df["method"] == res.method) & (df["run"] == run.run)]
            flags = list(rows["expanded"])
            first = run.first_expansion_trial
            if res.method == "single":
                assert first is None
            else:
                assert first is not None, "the fixture is meant to expand in every asf run"
            expected = [first is not None and t >= first for t in range(1, N_TRIALS + 1)]
            # Stays True after a contraction (asf-contract): it marks "has expanded".
            assert flags == expected


def test_contract_runs_do_contract(loaded: list[Results]) -> None:
    # Guards the previous test: the contraction case is really exercised.
    contract = next(res for res in loaded if res.method == "asf-contract")
    assert any(e["kind"] == "contract" for run in contract.runs for e in run.expansions)


def test_version_1_file_loads_with_missing_values() -> None:
    res = read_results(V1_FILE)
    df = load(V1_FILE)
    assert len(df) == res.n_runs * res.params["n_trials"]
    assert tuple(df.columns) == (*TRIAL_COLUMNS, "return_0", "return_1")
    assert df["return"].isna().all()  # float NaN, so arithmetic still works
    assert math.isnan(df["return"].iloc[0])
    assert df["return_0"].isna().all()
    assert df["success"].isna().all()
    assert df["success"].dtype == "boolean"
    assert df["collisions"].isna().all()
    assert list(df["steps"]) == [s for run in res.runs for s in run.steps_per_trial]
    assert set(df["world"]) == {"b"}
    assert set(df["method"]) == {"asf"}
    firsts = df[df["expanded"]].groupby("run")["trial"].min()
    for run in res.runs:
        if run.first_expansion_trial is not None:
            assert firsts[run.run] == run.first_expansion_trial


def test_the_docs_results_folder_loads() -> None:
    folder = DOCS_RESULTS
    files = sorted(folder.glob("results-*.json"))
    df = load(folder)
    assert len(df) == sum(r.n_runs * r.params["n_trials"] for r in (read_results(p) for p in files))
    assert list(dict.fromkeys(zip(df["world"], df["method"], strict=True))) == [
        tuple(p.stem.split("-")[1:3]) for p in files
    ]


def test_a_list_of_paths_and_results_in_the_given_order(
    compare_dir: Path, loaded: list[Results]
) -> None:
    single = compare_dir / "results-single.json"
    asf = next(res for res in loaded if res.method == "asf")
    df = load([single, str(V1_FILE), asf])
    n = N_RUNS * N_TRIALS
    assert len(df) == n + V1_ROWS + n
    assert set(df["method"].iloc[:n]) == {"single"}
    v1 = df.iloc[n : n + V1_ROWS]
    assert set(v1["method"]) == {"asf"} and v1["return"].isna().all()
    assert set(df["method"].iloc[n + V1_ROWS :]) == {"asf"}
    assert df["return"].iloc[n + V1_ROWS :].notna().all()


def test_agents_missing_in_a_file_are_na(tmp_path: Path) -> None:
    write_results(tmp_path / "results-2.json", _results("single", "b", 2, 3))
    write_results(tmp_path / "results-4.json", _results("single", "crossing-4-10x10", 2, 3))
    df = load(tmp_path)
    assert tuple(df.columns[-4:]) == ("return_0", "return_1", "return_2", "return_3")
    two = df[df["world"] == "b"]
    four = df[df["world"] == "crossing-4-10x10"]
    assert len(two) == len(four) == 6
    assert two["return_2"].isna().all() and two["return_3"].isna().all()
    assert two["return_1"].notna().all()
    assert four[["return_0", "return_1", "return_2", "return_3"]].notna().all().all()
    total = four[["return_0", "return_1", "return_2", "return_3"]].sum(axis=1)
    assert list(four["return"]) == pytest.approx(list(total))


def test_layout_world_is_named_by_its_file_and_partial_is_recorded(tmp_path: Path) -> None:
    layout = "0...b\n.....\n##.##\n.....\n1...a"
    spec = RunSpec(
        layout=layout, layout_file="mazes/gap.txt", method="single", n_runs=3, n_trials=2
    )
    records = run_many([spec])[0]
    res = make_results(spec, records[:2], partial=True)
    assert res.world is None and res.name == "gap"
    df = load(write_results(tmp_path / "results.json", res))
    assert set(df["world"]) == {"gap"}
    assert df["partial"].all()
    assert len(df) == 2 * 2


# --- errors -----------------------------------------------------------------------------------


def test_a_folder_skips_json_that_is_not_results(tmp_path: Path) -> None:
    write_results(tmp_path / "results-single.json", _results("single", n_runs=2, n_trials=3))
    (tmp_path / "config.json").write_text('{"format": "something-else"}', encoding="utf-8")
    (tmp_path / "list.json").write_text("[1, 2, 3]", encoding="utf-8")
    (tmp_path / "broken.json").write_text("{not json", encoding="utf-8")
    (tmp_path / "binary.json").write_bytes(b"\xff\xfe\x00garbage")
    (tmp_path / "notes.txt").write_text("hello", encoding="utf-8")
    (tmp_path / "sub").mkdir()
    write_results(tmp_path / "sub" / "results-asf.json", _results("asf", n_runs=2, n_trials=3))
    df = load(tmp_path)
    assert len(df) == 2 * 3
    assert set(df["method"]) == {"single"}  # not recursive


def test_a_broken_results_file_in_a_folder_is_not_skipped(tmp_path: Path) -> None:
    write_results(tmp_path / "results-single.json", _results("single", n_runs=2, n_trials=3))
    doc = json.loads((tmp_path / "results-single.json").read_text(encoding="utf-8"))
    doc["runs"][0]["steps_per_trial"] = [1]
    bad = tmp_path / "results-bad.json"
    bad.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(ResultsFormatError, match=r"results-bad\.json.*steps_per_trial"):
        load(tmp_path)


def test_an_empty_folder_is_an_error_naming_it(tmp_path: Path) -> None:
    folder = tmp_path / "empty-run"
    folder.mkdir()
    with pytest.raises(ValueError, match=r"empty-run.*no asf results files"):
        load(folder)
    (folder / "other.json").write_text("{}", encoding="utf-8")
    with pytest.raises(ValueError, match=r"empty-run.*no asf results files"):
        runs_table(folder)


def test_a_missing_path_is_an_error_naming_it(tmp_path: Path) -> None:
    missing = tmp_path / "no-such-results.json"
    with pytest.raises(FileNotFoundError, match="no-such-results"):
        load(missing)
    with pytest.raises(FileNotFoundError, match="no-such-results"):
        load([V1_FILE, missing])


def test_a_file_that_is_not_results_is_an_error_naming_it(tmp_path: Path) -> None:
    other = tmp_path / "settings.json"
    other.write_text('{"format": "other", "x": 1}', encoding="utf-8")
    with pytest.raises(ResultsFormatError, match=r"settings\.json.*not an asf results file"):
        load(other)
    broken = tmp_path / "broken.json"
    broken.write_text("[1, 2", encoding="utf-8")
    with pytest.raises(ValueError, match=r"broken\.json.*not JSON"):
        load(broken)


def test_an_empty_list_is_an_error() -> None:
    with pytest.raises(ValueError, match="no results files given"):
        load([])


def test_missing_pandas_names_the_extra(
    monkeypatch: pytest.MonkeyPatch, compare_dir: Path, tmp_path: Path
) -> None:
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match=r"pip install 'asf-marl\[data\]'"):
        load(compare_dir)
    with pytest.raises(ImportError, match=r"pip install 'asf-marl\[data\]'"):
        runs_table(compare_dir)
    csv = tmp_path / "trials.csv"
    with pytest.raises(ImportError, match=r"asf-marl\[data\]"):
        export_csv(compare_dir, csv)
    assert not csv.exists()
    with pytest.raises(ImportError, match=r"asf-marl\[data\]"):
        load_csv(csv)


# --- runs_table -------------------------------------------------------------------------------


def test_runs_table_one_row_per_run(compare_dir: Path, loaded: list[Results]) -> None:
    df = runs_table(compare_dir)
    assert tuple(df.columns) == RUN_COLUMNS
    assert len(df) == sum(res.n_runs for res in loaded)
    dtypes = df.dtypes
    assert dtypes["first_expansion"] == "Int64"
    assert dtypes["greedy_steps"] == "Int64"
    assert dtypes["greedy_success"] == "boolean"
    for col in ("run", "seed", "n_expansions", "n_contractions"):
        assert dtypes[col] == "int64", col
    assert dtypes["q_entries"] == "float64"
    assert dtypes["greedy_return"] == "float64"
    rows = (row for _, row in df.iterrows())
    for res in loaded:
        for run in res.runs:
            row = next(rows)
            assert (row["world"], row["method"], row["run"], row["seed"]) == (
                "b",
                res.method,
                run.run,
                run.seed,
            )
            first = run.first_expansion_trial
            assert (None if pd.isna(row["first_expansion"]) else row["first_expansion"]) == first
            kinds = [e["kind"] for e in run.expansions]
            assert row["n_expansions"] == kinds.count("expand")
            assert row["n_contractions"] == kinds.count("contract")
            assert row["q_entries"] == pytest.approx(statistics.fmean(run.q_entries))
            greedy_steps = None if pd.isna(row["greedy_steps"]) else row["greedy_steps"]
            assert greedy_steps == run.greedy_steps
            assert run.greedy is not None
            assert row["greedy_success"] == run.greedy["success"]
            assert row["greedy_return"] == pytest.approx(sum(run.greedy["returns"]))
            assert not row["partial"]


def test_runs_table_of_a_version_1_file() -> None:
    res = read_results(V1_FILE)
    df = runs_table(V1_FILE)
    assert len(df) == res.n_runs
    assert df["greedy_return"].isna().all()
    assert list(df["greedy_success"]) == [run.greedy_steps is not None for run in res.runs]
    firsts = [run.first_expansion_trial for run in res.runs]
    assert [None if v is pd.NA else v for v in df["first_expansion"]] == firsts


# --- CSV --------------------------------------------------------------------------------------


def test_export_csv_round_trips_through_read_csv(compare_dir: Path, tmp_path: Path) -> None:
    frame = load(compare_dir)
    csv = tmp_path / "trials.csv"
    assert export_csv(compare_dir, csv) == csv
    assert [p.name for p in tmp_path.iterdir()] == ["trials.csv"]  # no temporary file left
    back = pd.read_csv(csv)
    # These columns come back as they were, values and dtypes, with a plain read_csv.
    plain = ["method", "run", "seed", "trial", "steps", "return", "expanded", "partial"]
    pd.testing.assert_frame_equal(back[plain], frame[plain])
    pd.testing.assert_frame_equal(back[["return_0", "return_1"]], frame[["return_0", "return_1"]])
    # The documented normalisation restores the rest.
    pd.testing.assert_frame_equal(back.astype(dict(CSV_DTYPES)), frame)
    pd.testing.assert_frame_equal(load_csv(csv), frame)


def test_export_csv_of_version_1_and_mixed_files(compare_dir: Path, tmp_path: Path) -> None:
    sources = [compare_dir / "results-asf.json", V1_FILE]
    frame = load(sources)
    assert frame["success"].isna().any() and frame["success"].notna().any()
    csv = export_csv(sources, tmp_path / "mixed.csv")
    back = pd.read_csv(csv)
    plain = ["method", "run", "seed", "trial", "steps", "return"]
    pd.testing.assert_frame_equal(back[plain], frame[plain])
    assert back["return"].isna().sum() == frame["return"].isna().sum() == V1_ROWS
    pd.testing.assert_frame_equal(back.astype(dict(CSV_DTYPES)), frame)
    pd.testing.assert_frame_equal(load_csv(csv), frame)


def test_export_csv_overwrites_atomically_and_keeps_odd_names(tmp_path: Path) -> None:
    layout = "0...b\n.....\n##.##\n.....\n1...a"
    spec = RunSpec(layout=layout, layout_file="NA.txt", method="single", n_runs=1, n_trials=2)
    res = make_results(spec, run_many([spec])[0])
    csv = tmp_path / "out.csv"
    csv.write_text("old contents\n", encoding="utf-8")
    export_csv(res, csv)
    back = load_csv(csv)
    assert list(back["world"]) == ["NA", "NA"]  # not taken for a missing value
    pd.testing.assert_frame_equal(back, load(res))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_export_csv_writes_nothing_on_error(tmp_path: Path) -> None:
    csv = tmp_path / "out.csv"
    with pytest.raises(FileNotFoundError):
        export_csv(tmp_path / "missing", csv)
    assert not csv.exists()


# --- packaging --------------------------------------------------------------------------------


def test_the_data_extra_installs_pandas() -> None:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib  # type: ignore[import-not-found, unused-ignore]
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    extras = meta["project"]["optional-dependencies"]
    assert any(req.startswith("pandas") for req in extras["data"])
    assert any(req.startswith("pandas") for req in extras["dev"])
