"""The studies under ``studies/`` are valid sweeps of the size their README says.

Every sweep file parses and every configuration builds (what ``asf sweep`` checks before it
runs anything); its number of configurations and runs is the one ``studies/README.md`` gives.
Running them is the studies' job (``bash studies/run_all.sh``), not the tests'.
"""

from __future__ import annotations

import re
import statistics
from pathlib import Path

import pytest

from asf.experiments import load_sweep

ROOT = Path(__file__).resolve().parent.parent
STUDIES = ROOT / "studies"
README = (STUDIES / "README.md").read_text(encoding="utf-8")
#: ``| `detector/named.toml` | ... | 56 × 25 (1,400 runs) | ...``
ROW = re.compile(r"^\| `(?P<file>[\w/-]+\.toml)` \|[^|]*\| (?P<n>[\d,]+) × (?P<runs>\d+) \(", re.M)
ROWS = {m["file"]: (int(m["n"].replace(",", "")), int(m["runs"])) for m in ROW.finditer(README)}


def test_the_readme_lists_every_sweep_file() -> None:
    files = sorted(str(p.relative_to(STUDIES)) for p in STUDIES.glob("*/*.toml"))
    assert files, "no sweep files under studies/"
    assert sorted(ROWS) == files


@pytest.mark.parametrize("name", sorted(ROWS))
def test_a_study_is_a_valid_sweep_of_its_stated_size(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.syspath_prepend(str(ROOT))  # the studies name studies.methods:NAME
    monkeypatch.chdir(ROOT)
    sweep = load_sweep(STUDIES / name)
    n_configs, runs = ROWS[name]
    assert len(sweep.specs) == n_configs
    assert {s.n_runs for s in sweep.specs} == {runs}


def test_the_window_table_is_what_asf_run_gives_for_the_same_cells(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """studies/detector/window.py's cells, from a small sweep of the study's shape, are the
    first expansions and greedy successes that ``asf run`` gives for each configuration."""
    import importlib.util

    from asf import cli
    from asf.experiments import read_results

    monkeypatch.syspath_prepend(str(ROOT))
    spec = importlib.util.spec_from_file_location("window", STUDIES / "detector" / "window.py")
    assert spec is not None and spec.loader is not None
    window = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(window)
    sweep = tmp_path / "window.toml"
    sweep.write_text(
        "runs = 3\ntrials = 30\nseed = 0\ngreedy_cap = 100\n"
        '[env]\nworld = ["b", "c", "wall-5x5"]\nrules = ["goal_reward=10", "goal_reward=100"]\n'
        '[methods.asf]\ndetector = ["paper", "robust"]\nw = 128\n',
        encoding="utf-8",
    )
    folder = tmp_path / "sweep"
    assert cli.main(["sweep", str(sweep), "--out", str(folder), "--workers", "1", "-q"]) == 0
    from studies._common import runs

    got = window.cells(runs(folder))
    assert sorted(got) == sorted(
        (rule, 128, f"goal_reward={g}") for rule in ("paper", "robust") for g in (10, 100)
    )
    for (rule, w, rules), row in got.items():
        never = 0
        for world in ("b", "c", "wall-5x5"):
            out = tmp_path / f"{rule}-{rules}-{world}"
            argv = ["run", "--world", world, "--method", "asf", "--detector", rule]
            argv += ["--w", str(w), "--rules", rules, "--runs", "3", "--trials", "30"]
            assert cli.main([*argv, "--workers", "1", "--out", str(out)]) == 0
            res = read_results(out / "results.json")
            firsts = [r.first_expansion_trial for r in res.runs]
            expanded = [t for t in firsts if t is not None]
            if world == "wall-5x5":
                never = len(expanded)
                continue
            assert row[f"{world}_expanded"] == len(expanded)
            assert row[f"{world}_median"] == (statistics.median(expanded) if expanded else None)
            assert row[f"{world}_greedy"] == sum(r.greedy_steps is not None for r in res.runs)
        assert (row["never_runs"], row["never_expanded"]) == (3, never)
    lines = window.table(runs(folder))
    assert lines[0].startswith("| rule | w | goal +10: (b) expanded (median first) |")
    assert [ln.split(" | ")[:2] for ln in lines[2:]] == [["| paper", "128"], ["| robust", "128"]]
