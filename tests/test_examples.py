"""examples/passage_focus.py: a user's focus through every command, as the tutorial promises."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from asf.cli import main
from asf.envs import paper_world
from asf.experiments import get_method, make_agents, read_results, run_trials
from asf.testing import check_focus_strategy
from tests import extras

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from examples.passage_focus import PassageFocus, passage, passage_cells  # noqa: E402

PATH = "examples.passage_focus:passage"


@pytest.fixture(autouse=True)
def _at_root(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)


def test_passage_cells_are_the_gap_and_its_free_neighbours() -> None:
    layout = paper_world("b").layout
    gap = 2 * layout.width + 2  # "##.##" in row 2
    assert passage_cells(layout, 0) == [gap]
    assert passage_cells(layout, 1) == [gap - layout.width, gap, gap + layout.width]


def test_the_focus_passes_the_conformance_suite_on_its_world() -> None:
    env = paper_world("b")
    cells = passage_cells(env.layout)
    check_focus_strategy(lambda a, s: PassageFocus(a, s, cells), sizes=env.state_sizes)


def test_the_method_resolves_by_path_and_its_radius_reaches_the_focus() -> None:
    assert get_method(PATH) is passage
    env = paper_world("b")
    wide = make_agents(env, PATH, {"radius": 2})[0].focus
    narrow = make_agents(env, PATH, {"radius": 0})[0].focus
    assert isinstance(wide, PassageFocus) and isinstance(narrow, PassageFocus)
    assert narrow.cells == [12] and set(narrow.cells) < set(wide.cells)


def test_expansion_sees_the_other_agent_only_near_the_passage() -> None:
    env = paper_world("b")
    agents = make_agents(env, passage)
    res = run_trials(env, agents, 60, __import__("numpy").random.default_rng(0))
    expanded = [ag for ag in agents if ag.expansions]
    assert expanded, "world b makes the detector fire within 60 trials"
    for ag in expanded:
        assert ag.learner.table.n_keys == 25 - 3 + 3 * 25
    assert all(q <= 97 * 5 for q in res.q_entries)


def _records(path: Path) -> list[dict[str, object]]:
    doc = json.loads(path.read_text())
    runs: list[dict[str, object]] = doc["runs"]
    return runs


def test_cli_run_is_the_same_with_one_and_two_workers(tmp_path: Path) -> None:
    outs = []
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        argv = ["run", "--method", PATH, "--world", "b", "--runs", "4", "--trials", "40"]
        assert main([*argv, "--workers", str(workers), "--out", str(out), "-q"]) == 0
        outs.append(_records(out / "results.json"))
    assert outs[0] == outs[1]
    res = read_results(tmp_path / "w1" / "results.json")
    assert res.method == PATH
    assert res.config["method"]["components"]["focus"]["class"] == (
        "examples.passage_focus:PassageFocus"
    )
    assert res.params["radius"] == 1


@extras.needs("matplotlib")
def test_cli_compare_with_the_builtins_writes_table_and_figure(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    argv = ["compare", "--world", "b", "--methods", "asf", PATH, "--runs", "3", "--trials", "30"]
    assert main([*argv, "--out", str(out), "-q"]) == 0
    table = (out / "compare.md").read_text()
    assert f"| {PATH} |" in table and "| asf |" in table
    assert (out / "compare.png").read_bytes().startswith(b"\x89PNG")
    assert read_results(out / "results-examples.passage_focus_passage.json").method == PATH


def test_cli_methods_lists_the_user_method(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["methods", PATH]) == 0
    text = capsys.readouterr().out
    assert "examples.passage_focus:PassageFocus" in text and "--radius 1" in text


def test_the_sweep_example_of_the_docs() -> None:
    from asf.experiments.sweep import load_sweep

    sweep = load_sweep(ROOT / "examples" / "window.toml")
    # docs/sweeps.md: 3 worlds × (2 rules × 3 windows + single) = 21 configurations, 525 runs
    assert len(sweep.specs) == 21
    assert sweep.n_runs == 525
    assert sweep.axes == ("world", "method", "detector", "w")
    assert {s.method_name for s in sweep.specs} == {"asf", "single"}
