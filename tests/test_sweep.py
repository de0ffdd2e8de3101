"""Sweep files, the sweep store, resume and ``asf sweep``."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asf.cli import main
from asf.experiments.backends import ProcessBackend
from asf.experiments.parallel import RunSpec, run_one
from asf.experiments.store import STORE_FILE, Store, StoreError, StoreLockedError
from asf.experiments.sweep import (
    MAX_CONFIGURATIONS,
    Sweep,
    SweepError,
    config_hash,
    load_sweep,
)
from asf.experiments.sweep_run import run_sweep
from asf.experiments.tidy import RUN_COLUMNS, TRIAL_COLUMNS, load, runs_table
from tests import extras

pd = extras.need("pandas")


def small(**extra: Any) -> dict[str, Any]:
    doc: dict[str, Any] = {"runs": 2, "trials": 4, "env": {"world": "a"}}
    doc.update(extra)
    doc.setdefault("methods", {"single": {}})
    return doc


# --- the file ------------------------------------------------------------------------------


def test_lists_are_axes_and_the_grid_is_their_product() -> None:
    sweep = Sweep.from_dict(
        small(
            seed=[0, 7],
            env={"world": ["a", "b"]},
            methods={"asf": {"w": [64, 128], "detector": ["paper", "robust"]}, "single": {}},
        )
    )
    # 2 worlds × (4 asf + 1 single) × 2 seeds
    assert len(sweep.specs) == 20
    assert sweep.axes == ("world", "method", "w", "detector", "base_seed")
    first = sweep.specs[0]
    assert (first.world, first.method_name, first.params, first.seed) == (
        "a",
        "asf",
        {"w": 64, "detector": "paper"},
        0,
    )
    assert sweep.specs[1].seed == 7  # run settings innermost
    assert sweep.coordinates(sweep.specs[8]) == {
        "world": "a",
        "method": "single",
        "w": None,
        "detector": None,
        "base_seed": 0,
    }
    assert sweep.n_runs == 40


def test_arrays_of_tables_are_explicit_lists() -> None:
    sweep = Sweep.from_dict(
        small(
            env=[{"world": "a"}, {"world": "b"}],
            methods={"region": [{"region_w": 64}, {"region_w": 32, "radius": [0, 2]}]},
        )
    )
    got = [(s.world, s.params) for s in sweep.specs]
    assert got == [
        ("a", {"region_w": 64}),
        ("a", {"region_w": 32, "radius": 0}),
        ("a", {"region_w": 32, "radius": 2}),
        ("b", {"region_w": 64}),
        ("b", {"region_w": 32, "radius": 0}),
        ("b", {"region_w": 32, "radius": 2}),
    ]
    # radius 1 is region's default: the first entry's value, not None
    assert [sweep.coordinates(s)["radius"] for s in sweep.specs[:3]] == [1, 0, 2]


def test_factory_kwargs_and_layout_files_are_axes(tmp_path: Path) -> None:
    (tmp_path / "w1.txt").write_text("0..\n...\n..a\n")
    (tmp_path / "w2.txt").write_text("0...\n....\n...a\n")
    (tmp_path / "s.toml").write_text(
        'runs = 1\ntrials = 2\n[env]\nlayout = ["w1.txt", "w2.txt"]\n[methods.single]\n'
    )
    sweep = load_sweep(tmp_path / "s.toml")
    assert [s.layout_file for s in sweep.specs] == ["w1.txt", "w2.txt"]
    assert sweep.axes == ("layout",)
    fac = Sweep.from_dict(
        small(env={"factory": "tests.test_sweep:tiny_env", "kwargs": {"width": [3, 4]}})
    )
    assert [s.env_kwargs for s in fac.specs] == [{"width": 3}, {"width": 4}]
    assert fac.axes == ("width",)


def tiny_env(width: int = 3) -> Any:
    from asf.envs import GridWorld

    return GridWorld("0" + "." * (width - 1) + "\n" + "." * (width - 1) + "a\n")


def test_parts_are_a_union_of_sweeps_that_inherit_the_top_level() -> None:
    sweep = Sweep.from_dict(
        {
            "runs": 2,
            "trials": 4,
            "methods": {"asf": {"w": [32, 64]}},
            "part": [
                {"env": {"world": ["a", "b"]}},
                {"env": {"world": "c"}, "trials": 6, "methods": {"asf": {"w": 128}}},
                {"env": {"world": "a"}},  # repeats the first part's a: merged
            ],
        }
    )
    got = [(s.world, s.params["w"], s.n_trials) for s in sweep.specs]
    assert got == [("a", 32, 4), ("a", 64, 4), ("b", 32, 4), ("b", 64, 4), ("c", 128, 6)]
    assert sweep.merged == 2
    assert sweep.axes == ("world", "w", "trials")
    assert sweep.coordinates(sweep.specs[0])["trials"] == 4


@pytest.mark.parametrize(
    ("parts", "message"),
    [
        ([{"env": {"world": "zz"}}], r"part\[0\]: configuration world='zz'"),
        ([{}, {"part": []}], r"part\[1\]: a part cannot hold part"),
        ([], "part: expected a table or an array of tables"),
    ],
)
def test_bad_parts_name_the_part(parts: list[Any], message: str) -> None:
    doc = {"runs": 1, "env": {"world": "a"}, "methods": {"single": {}}, "part": parts}
    with pytest.raises(SweepError, match=message):
        Sweep.from_dict(doc)


def test_repeated_configurations_are_merged() -> None:
    # w = 256 is asf's default: the same configuration as no w at all
    sweep = Sweep.from_dict(small(methods={"asf": [{}, {"w": [256, 128]}]}))
    assert len(sweep.specs) == 2
    assert sweep.merged == 1


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        (small(bogus=1), "unknown field bogus"),
        (small(env={"world": []}), "env.world: an axis needs at least one value"),
        (small(methods={"asf": {"w": []}}), "methods.asf.w: an axis needs at least one value"),
        (small(methods={"asf": {"nope": [1, 2]}}), "nope"),
        (small(methods={"asf": {"w": [64, -1]}}), "w=-1"),
        (small(methods={}), "name at least one method"),
        (small(methods={"asf": 3}), "methods.asf: expected a table or an array of tables"),
        (small(env={"world": ["a", "zz"]}), "zz"),
        (small(env=[]), "env: expected a table or an array of tables"),
        (small(runs=[1, 0]), "runs"),
        ({"runs": 1, "methods": {"single": {}}}, "env: give a table"),
        (small(description=3), "description: expected a string"),
    ],
)
def test_bad_sweeps_name_the_field(doc: dict[str, Any], message: str) -> None:
    with pytest.raises(SweepError, match=message):
        Sweep.from_dict(doc)


def test_too_many_configurations_are_refused_before_building_any() -> None:
    side = int(MAX_CONFIGURATIONS**0.5) + 1
    doc = small(methods={"asf": {"w": list(range(1, side + 1)), "sigma": list(range(side))}})
    with pytest.raises(SweepError, match="at most 100,000 are allowed"):
        Sweep.from_dict(doc)


def test_load_sweep_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("runs = [\n")
    with pytest.raises(SweepError, match=r"bad\.toml"):
        load_sweep(bad)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text('[env]\nworld = "a"\n[methods.asf]\nw = [0]\n')
    with pytest.raises(SweepError, match=r"wrong.toml: configuration world='a', method asf"):
        load_sweep(wrong)


# --- the configuration hash ----------------------------------------------------------------


def test_hash_ignores_the_number_of_runs_and_spelled_out_defaults() -> None:
    base = RunSpec(world="b", method="asf", n_runs=3)
    assert config_hash(base) == config_hash(RunSpec(world="b", method="asf", n_runs=30))
    assert config_hash(base) == config_hash(
        RunSpec(world="b", method="asf", params={"w": 256, "alpha": 0.3})
    )
    for other in (
        RunSpec(world="c", method="asf"),
        RunSpec(world="b", method="single"),
        RunSpec(world="b", method="asf", params={"w": 128}),
        RunSpec(world="b", method="asf", n_trials=50),
        RunSpec(world="b", method="asf", seed=1),
        RunSpec(world="b", method="asf", storage="lazy"),
    ):
        assert config_hash(other) != config_hash(base)


@settings(max_examples=30, deadline=None)
@given(
    params=st.dictionaries(
        st.sampled_from(["w", "sigma", "alpha", "epsilon0"]),
        st.integers(1, 50),
        max_size=4,
    )
)
def test_hash_does_not_depend_on_the_order_parameters_are_given(params: dict[str, int]) -> None:
    values = {k: (v / 100 if k in ("alpha", "epsilon0") else v) for k, v in params.items()}
    forward = RunSpec(world="a", method="asf", params=values)
    backward = RunSpec(world="a", method="asf", params=dict(reversed(list(values.items()))))
    assert config_hash(forward) == config_hash(backward)


# --- the store and resume ------------------------------------------------------------------


def test_stored_runs_are_the_runs_themselves(tmp_path: Path) -> None:
    sweep = Sweep.from_dict(
        small(
            runs=3,
            storage=["dense", "lazy"],
            env={"world": ["a", "b"]},
            methods={"asf": {"w": 32}, "full": {}},
        )
    )
    out = run_sweep(sweep, tmp_path, backend=ProcessBackend(1), calibrate=False)
    assert out.ran == 24
    with Store.read(tmp_path) as store:
        for spec in sweep.specs:
            got = store.records(config_hash(spec))
            assert got == [run_one(spec, r) for r in range(spec.n_runs)]
        assert store.counts() == {"done": 24, "pending": 0}


def test_same_sweep_again_runs_nothing_and_more_runs_add_runs(tmp_path: Path) -> None:
    doc = small(methods={"asf": {"w": [32, 64]}})
    sweep = Sweep.from_dict(doc)
    assert run_sweep(sweep, tmp_path, backend=ProcessBackend(1), calibrate=False).ran == 4
    again = run_sweep(sweep, tmp_path, backend=ProcessBackend(1), calibrate=False)
    assert (again.ran, again.plan.todo, again.plan.done) == (0, 0, 4)
    more = Sweep.from_dict({**doc, "runs": 3})
    out = run_sweep(more, tmp_path, backend=ProcessBackend(1), calibrate=False)
    assert (out.ran, out.plan.new_configs) == (2, 0)
    with Store.read(tmp_path) as store:
        for spec in more.specs:
            assert store.records(config_hash(spec)) == [run_one(spec, r) for r in range(3)]


def test_a_changed_sweep_adds_configurations_and_keeps_the_old(tmp_path: Path) -> None:
    first = Sweep.from_dict(small(methods={"asf": {"w": [32, 64]}}))
    run_sweep(first, tmp_path, backend=ProcessBackend(1), calibrate=False)
    second = Sweep.from_dict(small(methods={"asf": {"w": [64, 128]}}))
    out = run_sweep(second, tmp_path, backend=ProcessBackend(1), calibrate=False)
    assert (out.plan.new_configs, out.ran) == (1, 2)
    table = runs_table(tmp_path)
    assert sorted(table["w"].unique().tolist()) == [32, 64, 128]
    assert len(table) == 6
    with Store.read(tmp_path) as store:
        texts = [t for (t,) in store._conn.execute("SELECT text FROM sweeps ORDER BY id")]
    assert len(texts) == 2


def test_in_flight_runs_are_redone_and_none_twice(tmp_path: Path) -> None:
    sweep = Sweep.from_dict(small(runs=3, methods={"asf": {"w": 32}}))
    spec = sweep.specs[0]
    key = config_hash(spec)
    with Store.open(tmp_path) as store:
        store.add_sweep(sweep, "")
        rec = run_one(spec, 1)
        assert store.commit_run(key, rec, 0.0, 1.0, "here:1")
        assert not store.commit_run(key, rec, 0.0, 1.0, "here:1")  # never stored twice
        assert store.pending() == [(key, 0), (key, 2)]
        with pytest.raises(StoreError, match="never planned"):
            store.commit_run(key, run_one(spec, 5), 0.0, 1.0, "here:1")
    out = run_sweep(sweep, tmp_path, backend=ProcessBackend(1), calibrate=False)
    assert out.ran == 2
    with Store.read(tmp_path) as store:
        assert store.records(key) == [run_one(spec, r) for r in range(3)]
        assert store._conn.execute("SELECT count(*) FROM trials").fetchone()[0] == 12


def test_a_second_writer_is_refused(tmp_path: Path) -> None:
    with Store.open(tmp_path):
        with pytest.raises(StoreLockedError, match="another asf sweep is writing"):
            Store.open(tmp_path)
        with Store.read(tmp_path) as reader:  # readers are welcome
            assert reader.counts() == {"done": 0, "pending": 0}
    with Store.open(tmp_path):  # released
        pass


def test_a_writer_in_another_process_is_refused(tmp_path: Path) -> None:
    import subprocess
    import sys

    code = (
        "import sys; from asf.experiments.store import Store, StoreLockedError\n"
        "try:\n    Store.open(sys.argv[1])\nexcept StoreLockedError as e:\n"
        "    print(e); sys.exit(3)\n"
    )
    with Store.open(tmp_path):
        done = subprocess.run(
            [sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True
        )
        assert done.returncode == 3, done.stderr
        assert f"pid {__import__('os').getpid()}" in done.stdout
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True)
    assert done.returncode == 0


def test_what_is_not_a_store_is_refused(tmp_path: Path) -> None:
    (tmp_path / STORE_FILE).write_bytes(b"not a database at all" * 100)
    with pytest.raises(StoreError, match="not a readable sweep store"):
        Store.open(tmp_path)
    other = tmp_path / "other"
    other.mkdir()
    conn = sqlite3.connect(other / STORE_FILE)
    conn.execute("CREATE TABLE x (a)")
    conn.commit()
    conn.close()
    with pytest.raises(StoreError, match="not an asf sweep store"):
        Store.open(other)
    with pytest.raises(StoreError, match="not an asf sweep store"):
        Store.read(other)
    with pytest.raises(FileNotFoundError, match="no sweep store"):
        Store.read(tmp_path / "missing")


def test_a_tampered_configuration_is_refused(tmp_path: Path) -> None:
    sweep = Sweep.from_dict(small())
    run_sweep(sweep, tmp_path, backend=ProcessBackend(1), calibrate=False)
    conn = sqlite3.connect(tmp_path / STORE_FILE)
    cfg = json.loads(conn.execute("SELECT config FROM configs").fetchone()[0])
    cfg["run"]["n_trials"] = 99
    conn.execute("UPDATE configs SET config = ?", (json.dumps(cfg),))
    conn.commit()
    conn.close()
    with pytest.raises(StoreError, match="does not match its hash"):
        load(tmp_path)


# --- tables --------------------------------------------------------------------------------


def test_load_of_a_sweep_folder_is_the_results_table_plus_config_and_axes(
    tmp_path: Path,
) -> None:
    sweep = Sweep.from_dict(small(env={"world": ["a", "b"]}, methods={"asf": {"w": [32, 64]}}))
    run_sweep(sweep, tmp_path, backend=ProcessBackend(1), calibrate=False)
    df = load(tmp_path)
    n_agents = 2
    assert list(df.columns) == [
        *TRIAL_COLUMNS,
        *(f"return_{a}" for a in range(n_agents)),
        "config",
        "w",
    ]
    assert len(df) == 4 * 2 * 4  # configurations × runs × trials
    assert str(df["w"].dtype) == "Int64"
    runs = runs_table(tmp_path)
    assert list(runs.columns) == [*RUN_COLUMNS, "config", "w"]
    assert runs.groupby("config").size().tolist() == [2, 2, 2, 2]
    # the same numbers as results files of the same configurations
    from asf.experiments import make_results

    spec = sweep.specs[3]
    res = make_results(spec, [run_one(spec, r) for r in range(2)])
    ref = load(res)
    mine = df[df["config"] == config_hash(spec)].reset_index(drop=True)
    pd.testing.assert_frame_equal(mine[list(ref.columns)], ref)


def test_a_seed_axis_is_a_column_of_its_own(tmp_path: Path) -> None:
    sweep = Sweep.from_dict(small(seed=[0, 100]))
    run_sweep(sweep, tmp_path, backend=ProcessBackend(1), calibrate=False)
    runs = runs_table(tmp_path)
    assert runs["base_seed"].tolist() == [0, 0, 100, 100]
    assert runs["seed"].nunique() == 4  # each run's own seed, as in any table


def test_an_empty_sweep_folder_says_so(tmp_path: Path) -> None:
    with Store.open(tmp_path) as store:
        store.add_sweep(Sweep.from_dict(small()), "")
    with pytest.raises(ValueError, match="no finished run yet"):
        load(tmp_path)


# --- the command ---------------------------------------------------------------------------


def write(tmp_path: Path, text: str, name: str = "grid.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


GRID = 'runs = 2\ntrials = 4\n[env]\nworld = ["a", "b"]\n[methods.asf]\nw = [32, 64]\n'


def test_asf_sweep_prints_the_plan_runs_and_resumes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, GRID)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert "4 configurations (world 2 × w 2) × runs = 8 runs" in text
    assert "estimate: ~" in text
    assert not out.exists()  # a dry run writes nothing
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2"]) == 0
    text = capsys.readouterr().out
    assert "8 runs to run" in text and "8 runs in" in text and "8 of 8 done" in text
    assert (out / "sweep.toml").read_text() == GRID
    assert main(["sweep", str(path), "--out", str(out), "--no-calibrate"]) == 0
    text = capsys.readouterr().out
    assert "8 runs already done, kept; 0 to run" in text
    assert "0 runs in" in text


def test_asf_sweep_default_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    write(tmp_path, GRID, "mine.toml")
    assert main(["sweep", "mine.toml", "-q"]) == 0
    assert (tmp_path / "sweeps" / "mine" / STORE_FILE).is_file()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["missing.toml"], "sweep file 'missing.toml' does not exist"),
        (["grid.toml", "--workers", "0"], "--workers"),
        (["grid.toml", "--address", "x:1"], "an address is for the ray backend"),
        (["bad.toml"], "bad.toml"),
        (["grid.toml", "--out", "grid.toml"], "exists and is not a folder"),
    ],
)
def test_asf_sweep_bad_input_is_one_line_and_exit_2(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    args: list[str],
    message: str,
) -> None:
    monkeypatch.chdir(tmp_path)
    write(tmp_path, GRID)
    write(tmp_path, '[env]\nworld = "a"\n[methods.asf]\nw = [1, 0]\n', "bad.toml")
    try:
        code = main(["sweep", *args])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1
    assert not (tmp_path / "sweeps").exists()


def test_asf_sweep_on_a_locked_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, GRID)
    with Store.open(tmp_path / "out"):
        assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "another asf sweep is writing" in capsys.readouterr().err


def test_the_estimate_says_what_it_rests_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import asf.experiments.sweep_run as sr

    doc = small(runs=2, trials=30, methods={"asf": {"w": [32, 64]}})
    whole = run_sweep(Sweep.from_dict(doc), tmp_path / "a", backend=ProcessBackend(1), dry_run=True)
    assert whole.plan.estimate is not None and whole.plan.estimate > 0
    assert whole.plan.estimate_basis == "from a calibration run of each kind of configuration"
    assert not (tmp_path / "a").exists()
    monkeypatch.setattr(sr, "CALIBRATION_RUN_BUDGET", 0.0)  # every calibration run cut short
    cut = run_sweep(Sweep.from_dict(doc), tmp_path / "b", backend=ProcessBackend(1), dry_run=True)
    assert "1 of 1 cut short" in cut.plan.estimate_basis
    run_sweep(Sweep.from_dict(doc), tmp_path / "c", backend=ProcessBackend(1), calibrate=False)
    more = run_sweep(
        Sweep.from_dict({**doc, "runs": 4}),
        tmp_path / "c",
        backend=ProcessBackend(1),
        calibrate=False,
    )
    assert more.plan.estimate_basis == "from the runs already done"
    assert more.plan.estimate is not None and more.plan.todo == 4
    assert "estimate: ~" in more.plan.text()


def test_a_store_whose_sweep_stopped_while_creating_it(tmp_path: Path) -> None:
    sqlite3.connect(tmp_path / STORE_FILE).close()  # the file, no tables yet
    with pytest.raises(StoreError, match="an empty sweep store"):
        Store.read(tmp_path)
    sweep = Sweep.from_dict(small())
    assert run_sweep(sweep, tmp_path, backend=ProcessBackend(1), calibrate=False).ran == 2
    with Store.read(tmp_path) as store:  # the next sweep makes it whole
        assert store.counts() == {"done": 2, "pending": 0}
