"""The results.json format: round trip, strict JSON, validation that names the field."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import attrs
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asf.experiments import (
    FORMAT_VERSION,
    Results,
    ResultsFormatError,
    RunRecord,
    read_results,
    write_results,
)
from asf.experiments.results import SIGNAL_COLUMNS, dumps, validate_results

DOCS_RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"
GRID = "asf.envs.gridworld:GridWorld"


def _results(runs: list[RunRecord], n_trials: int, n_agents: int = 2, **kw: Any) -> Results:
    return Results(
        world="b",
        layout=(
            "0...b\n.....\n##.##\n.....\n1...a"
            if n_agents == 2
            else "\n".join(f"{i}...{'abc'[i]}" for i in range(n_agents))
        ),
        layout_file=None,
        method="asf",
        method_description="ASF-Q",
        params={"alpha": 0.3, "n_trials": n_trials, "storage": "dense"},
        seed=3,
        seed_derivation="SeedSequence([seed, r])",
        env={"type": GRID, "n_agents": n_agents},
        q_entries_initial=[125] * n_agents,
        runs=runs,
        config={
            "env": {"world": "b"},
            "method": {"name": "asf", "components": {}},
            "params": {"alpha": 0.3},
            "versions": {"asf": "0.1.0", "numpy": "2.0", "python": "3.11"},
        },
        **kw,
    )


@st.composite
def results_docs(draw: st.DrawFn) -> Results:
    n_trials = draw(st.integers(1, 6))
    n_agents = draw(st.integers(1, 3))
    runs = []
    for r in range(draw(st.integers(1, 3))):  # a complete file has at least one run
        expansions = [
            {
                "agent": draw(st.integers(0, n_agents - 1)),
                "trial": draw(st.integers(1, n_trials)),
                "step": draw(st.integers(0, 50)),
                "agent_step": draw(st.integers(0, 500)),
                "n_keys_before": 25,
                "n_keys_after": 625,
                "added": {"states": "all", "components": [1]},
                "reason": draw(st.text(max_size=20)),
            }
            for _ in range(draw(st.integers(0, 2)))
        ]
        signals = None
        if draw(st.booleans()):
            signals = []
            for _ in range(n_agents):
                k = draw(st.integers(0, 4))
                signals.append(
                    {
                        "agent_step": list(range(k)),
                        "trial": [1] * k,
                        "segment": [0] * k,
                        "index": list(range(k)),
                        "mean": draw(st.lists(st.floats(0, 10), min_size=k, max_size=k)),
                        "diff": draw(
                            st.lists(st.none() | st.floats(-1, 1), min_size=k, max_size=k)
                        ),
                        "fired": draw(st.lists(st.booleans(), min_size=k, max_size=k)),
                    }
                )
        returns = st.floats(-1e6, 1e6, allow_nan=False)
        per_agent = st.lists(returns, min_size=n_agents, max_size=n_agents)
        goals = st.lists(st.booleans(), min_size=n_agents, max_size=n_agents)
        greedy: dict[str, Any] | None = None
        if draw(st.booleans()):
            reached = draw(goals)
            greedy = {
                "steps": draw(st.integers(1, 100)),
                "returns": draw(per_agent),
                "reached": reached,
                "success": all(reached),
                "collisions": draw(st.none() | st.integers(0, 100)),
            }
        runs.append(
            RunRecord(
                run=r,
                seed=draw(st.integers(0, 2**53)),
                steps_per_trial=draw(
                    st.lists(st.integers(1, 1000), min_size=n_trials, max_size=n_trials)
                ),
                expansions=expansions,
                q_entries=draw(
                    st.lists(st.integers(0, 10**6), min_size=n_agents, max_size=n_agents)
                ),
                greedy_steps=greedy["steps"] if greedy and greedy["success"] else None,
                signals=signals,
                returns_per_trial=draw(st.lists(per_agent, min_size=n_trials, max_size=n_trials)),
                reached_per_trial=draw(st.lists(goals, min_size=n_trials, max_size=n_trials)),
                collisions_per_trial=draw(
                    st.none() | st.lists(st.integers(0, 1000), min_size=n_trials, max_size=n_trials)
                ),
                greedy=greedy,
            )
        )
    # a partial file: some runs may be missing (runs keep their indices)
    cut: bool = draw(st.booleans())
    if runs and cut:
        planned = 2 * len(runs)
        kept = sorted(draw(st.sets(st.sampled_from(range(len(runs))))))
        some = [attrs.evolve(runs[i], run=2 * i + 1) for i in kept]  # the last is 2 * len - 1
        return _results(some, n_trials, n_agents, partial=True, n_runs_planned=planned)
    return _results(runs, n_trials, n_agents)


@settings(max_examples=40, deadline=None)
@given(res=results_docs())
def test_write_then_read_gives_the_same_results(res: Results, tmp_path_factory: Any) -> None:
    path = tmp_path_factory.mktemp("r") / "results.json"
    write_results(path, res)
    back = read_results(path)
    assert back == res
    assert back.runs == res.runs and back.config == res.config
    assert back.partial == res.partial and back.n_runs_planned == res.n_runs_planned
    assert json.loads(path.read_text(encoding="utf-8"))["format_version"] == FORMAT_VERSION == 2
    # Strict JSON: no NaN/Infinity tokens, readable by any JSON parser.
    json.loads(path.read_text(encoding="utf-8"), parse_constant=pytest.fail)


def _good() -> dict[str, Any]:
    run = RunRecord(
        run=0,
        seed=11,
        steps_per_trial=[30, 20, 10],
        expansions=[
            {
                "agent": 1,
                "trial": 2,
                "step": 4,
                "agent_step": 40,
                "n_keys_before": 25,
                "n_keys_after": 625,
                "added": {"states": "all", "components": [0]},
                "reason": "r",
            }
        ],
        q_entries=[125, 3125],
        greedy_steps=None,
        returns_per_trial=[[-20.0, -5.0], [-12.0, 3.0], [1.0, 4.0]],
        reached_per_trial=[[False, True], [True, True], [True, True]],
        collisions_per_trial=[3, 1, 0],
        greedy={
            "steps": 100,
            "returns": [-100.0, 6.0],
            "reached": [False, True],
            "success": False,
            "collisions": 0,
        },
    )
    return _results([run], 3).to_dict()


def test_a_good_document_validates() -> None:
    validate_results(_good())


def _set(doc: dict[str, Any], path: tuple[Any, ...], value: Any) -> None:
    node = doc
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value


_DELETE = object()


@pytest.mark.parametrize(
    ("path", "value", "names"),
    [
        (("format",), "something-else", "format"),
        (("format_version",), 99, "format_version"),
        (("asf_version",), _DELETE, "asf_version"),
        (("world",), 3, "world"),
        (("layout_file",), "x.txt", "layout_file"),
        (("params", "n_trials"), _DELETE, "n_trials"),
        (("params", "n_trials"), 4, "steps_per_trial"),
        (("env", "n_agents"), 3, "q_entries_initial"),
        (("n_runs",), 2, "n_runs"),
        (("runs", 0, "run"), 1, "runs[0].run"),
        (("runs", 0, "seed"), -1, "runs[0].seed"),
        (("runs", 0, "steps_per_trial", 1), "20", "runs[0].steps_per_trial[1]"),
        (("runs", 0, "steps_per_trial", 1), True, "runs[0].steps_per_trial[1]"),
        (("runs", 0, "q_entries"), [125], "runs[0].q_entries"),
        (("runs", 0, "greedy_steps"), 0, "runs[0].greedy_steps"),
        (("runs", 0, "expansions", 0, "agent"), 2, "runs[0].expansions[0].agent"),
        (("runs", 0, "expansions", 0, "trial"), 4, "runs[0].expansions[0].trial"),
        (("runs", 0, "expansions", 0, "step"), _DELETE, "runs[0].expansions[0]"),
        (("runs", 0, "expansions", 0, "added"), [], "runs[0].expansions[0].added"),
        (("runs", 0, "signals"), [{}], "runs[0].signals"),
        # format version 2: returns, goals, collisions, the greedy trial, partial files
        (("format_version",), 3, "format_version"),
        (("runs", 0, "returns_per_trial"), _DELETE, "runs[0]: missing field 'returns_per_trial'"),
        (("runs", 0, "returns_per_trial"), [[1.0, 2.0]] * 2, "runs[0].returns_per_trial"),
        (("runs", 0, "returns_per_trial"), [[1.0, 2.0]] * 4, "runs[0].returns_per_trial"),
        (("runs", 0, "returns_per_trial", 1), [1.0], "runs[0].returns_per_trial[1]"),
        (("runs", 0, "returns_per_trial", 1), 1.0, "runs[0].returns_per_trial[1]"),
        (("runs", 0, "returns_per_trial", 1, 0), "1", "runs[0].returns_per_trial[1][0]"),
        (("runs", 0, "returns_per_trial", 1, 0), True, "runs[0].returns_per_trial[1][0]"),
        (("runs", 0, "reached_per_trial"), _DELETE, "runs[0]: missing field 'reached_per_trial'"),
        (("runs", 0, "reached_per_trial"), [[True, True]], "runs[0].reached_per_trial"),
        (("runs", 0, "reached_per_trial", 0), [True], "runs[0].reached_per_trial[0]"),
        (("runs", 0, "reached_per_trial", 2, 1), 1, "runs[0].reached_per_trial[2][1]"),
        (("runs", 0, "reached_per_trial", 2, 1), "true", "runs[0].reached_per_trial[2][1]"),
        (("runs", 0, "collisions_per_trial"), _DELETE, "collisions_per_trial"),
        (("runs", 0, "collisions_per_trial"), [1, 2], "runs[0].collisions_per_trial"),
        (("runs", 0, "collisions_per_trial", 0), -1, "runs[0].collisions_per_trial[0]"),
        (("runs", 0, "greedy"), _DELETE, "runs[0]: missing field 'greedy'"),
        (("runs", 0, "greedy"), 5, "runs[0].greedy"),
        (("runs", 0, "greedy", "steps"), 0, "runs[0].greedy.steps"),
        (("runs", 0, "greedy", "success"), True, "runs[0].greedy.success"),
        (("runs", 0, "greedy", "success"), 0, "runs[0].greedy.success"),
        (("runs", 0, "greedy", "reached"), [False], "runs[0].greedy.reached"),
        (("runs", 0, "greedy", "reached"), [0, 1], "runs[0].greedy.reached"),
        (("runs", 0, "greedy", "returns"), [1.0], "runs[0].greedy.returns"),
        (("runs", 0, "greedy", "collisions"), -3, "runs[0].greedy.collisions"),
        (("runs", 0, "greedy_steps"), 100, "runs[0].greedy_steps"),  # the greedy trial failed
        (("partial",), _DELETE, "partial"),
        (("partial",), "yes", "partial"),
        (("n_runs_planned",), _DELETE, "n_runs_planned"),
        (("n_runs_planned",), 0, "n_runs_planned"),  # fewer than the runs there are
        (("n_runs_planned",), 4, "n_runs_planned"),  # more, but the file is not partial
        (("config",), _DELETE, "config"),
        (("config",), [], "config"),
    ],
)
def test_validation_names_what_is_wrong(path: tuple[Any, ...], value: Any, names: str) -> None:
    doc = copy.deepcopy(_good())
    _set(doc, path, value)
    with pytest.raises(ResultsFormatError, match=names.replace("[", r"\[").replace("]", r"\]")):
        validate_results(doc)


def test_signal_columns_must_agree() -> None:
    doc = _good()
    cols: dict[str, list[Any]] = {c: [0] for c in SIGNAL_COLUMNS}
    cols.update(trial=[1], mean=[0.5], diff=[None], fired=[False])
    doc["runs"][0]["signals"] = [cols, copy.deepcopy(cols)]
    validate_results(doc)
    doc["runs"][0]["signals"][1]["mean"] = [0.5, 0.4]
    with pytest.raises(ResultsFormatError, match=r"signals\[1\].*differ in length"):
        validate_results(doc)
    doc["runs"][0]["signals"][1]["mean"] = [float("nan")]
    with pytest.raises(ResultsFormatError, match=r"signals\[1\].mean\[0\]"):
        validate_results(doc)


def test_invalid_results_are_not_written(tmp_path: Path) -> None:
    bad = _results([RunRecord(0, 1, [5, 5], [], [1, 1], None)], n_trials=3)
    with pytest.raises(ResultsFormatError, match="steps_per_trial"):
        write_results(tmp_path / "results.json", bad)
    assert list(tmp_path.iterdir()) == []  # no file, no temporary left behind


def test_reading_reports_the_file_and_field(tmp_path: Path) -> None:
    path = tmp_path / "results.json"
    path.write_text("{not json", encoding="utf-8")
    with pytest.raises(ResultsFormatError, match="not JSON"):
        read_results(path)
    doc = _good()
    del doc["runs"][0]["q_entries"]
    path.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(ResultsFormatError, match=r"results.json: runs\[0\]: missing field"):
        read_results(path)


def test_dumps_keeps_lists_of_numbers_on_one_line() -> None:
    text = dumps({"a": [1, 2, 3], "b": {"c": [None, True]}, "d": [{"e": 1}]})
    assert '"a": [1, 2, 3]' in text
    assert '"c": [null, true]' in text
    assert json.loads(text) == {"a": [1, 2, 3], "b": {"c": [None, True]}, "d": [{"e": 1}]}
    with pytest.raises(ValueError):
        dumps({"x": float("nan")})


# -- format version 2: the greedy trial, partial files, non-grid environments ---------------------


def _greedy_success(doc: dict[str, Any]) -> dict[str, Any]:
    doc["runs"][0]["greedy"].update(reached=[True, True], success=True, steps=12)
    return doc


def test_greedy_steps_is_the_greedy_trial_s_length_exactly_when_it_succeeded() -> None:
    doc = _greedy_success(_good())
    with pytest.raises(ResultsFormatError, match=r"runs\[0\].greedy_steps: expected 12"):
        validate_results(doc)
    doc["runs"][0]["greedy_steps"] = 11
    with pytest.raises(ResultsFormatError, match=r"runs\[0\].greedy_steps"):
        validate_results(doc)
    doc["runs"][0]["greedy_steps"] = 12
    validate_results(doc)
    # no greedy trial recorded: no greedy length either
    doc["runs"][0]["greedy"] = None
    with pytest.raises(ResultsFormatError, match=r"runs\[0\].greedy_steps"):
        validate_results(doc)
    doc["runs"][0]["greedy_steps"] = None
    validate_results(doc)


def _runs_doc(indices: list[int], **top: Any) -> dict[str, Any]:
    base = _good()
    doc = copy.deepcopy(base)
    doc["runs"] = []
    for i in indices:
        run = copy.deepcopy(base["runs"][0])
        run["run"] = i
        doc["runs"].append(run)
    doc["n_runs"] = len(indices)
    doc["n_runs_planned"] = len(indices)
    doc.update(top)
    return doc


def test_runs_may_have_gaps_only_in_a_partial_file() -> None:
    with pytest.raises(ResultsFormatError, match=r"runs\[1\].run: expected 1"):
        validate_results(_runs_doc([0, 2]))
    with pytest.raises(ResultsFormatError, match="n_runs_planned"):
        validate_results(_runs_doc([0, 2], n_runs_planned=3))  # not partial
    validate_results(_runs_doc([0, 2], partial=True, n_runs_planned=3))
    validate_results(_runs_doc([1, 4], partial=True, n_runs_planned=5))
    validate_results(_runs_doc([], partial=True, n_runs_planned=5))
    # in order, each run once, within the runs planned
    with pytest.raises(ResultsFormatError, match=r"runs\[1\].run"):
        validate_results(_runs_doc([2, 0], partial=True, n_runs_planned=3))
    with pytest.raises(ResultsFormatError, match=r"runs\[1\].run"):
        validate_results(_runs_doc([1, 1], partial=True, n_runs_planned=3))
    with pytest.raises(ResultsFormatError, match=r"runs\[1\].run"):
        validate_results(_runs_doc([0, 3], partial=True, n_runs_planned=3))
    with pytest.raises(ResultsFormatError, match="n_runs_planned"):
        validate_results(_runs_doc([0, 1], partial=True, n_runs_planned=1))


def test_a_partial_file_round_trips(tmp_path: Path) -> None:
    doc = _runs_doc([0, 2], partial=True, n_runs_planned=4)
    path = tmp_path / "results.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    res = read_results(path)
    assert res.partial is True and res.n_runs_planned == 4 and res.n_runs == 2
    assert [r.run for r in res.runs] == [0, 2]
    write_results(path, res)
    assert read_results(path) == res


def test_results_without_n_runs_planned_plan_the_runs_they_have(tmp_path: Path) -> None:
    run = Results.from_dict(_good()).runs[0]
    res = _results([run], 3)
    assert res.n_runs_planned == 1 and not res.partial
    assert read_results(write_results(tmp_path / "results.json", res)) == res


def test_a_non_grid_environment_has_no_layout(tmp_path: Path) -> None:
    doc = _good()
    doc["layout"] = None
    doc["env"]["type"] = "tests.experiments.test_runner:FixedLength"
    doc["runs"][0]["collisions_per_trial"] = None
    doc["runs"][0]["greedy"]["collisions"] = None
    res = Results.from_dict(doc)
    assert res.layout is None and res.runs[0].collisions_per_trial is None
    assert read_results(write_results(tmp_path / "results.json", res)) == res


def test_the_new_fields_are_read_as_written() -> None:
    res = Results.from_dict(_good())
    run = res.runs[0]
    assert run.returns_per_trial == [[-20.0, -5.0], [-12.0, 3.0], [1.0, 4.0]]
    assert run.reached_per_trial == [[False, True], [True, True], [True, True]]
    assert run.collisions_per_trial == [3, 1, 0]
    assert run.greedy == {
        "steps": 100,
        "returns": [-100.0, 6.0],
        "reached": [False, True],
        "success": False,
        "collisions": 0,
    }
    assert res.config["versions"] == {"asf": "0.1.0", "numpy": "2.0", "python": "3.11"}
    assert res.partial is False and res.n_runs_planned == 1


# -- format version 1 still reads; later versions are refused --------------------------------------

_V2_RUN_FIELDS = ("returns_per_trial", "reached_per_trial", "collisions_per_trial", "greedy")


def _v1(doc: dict[str, Any]) -> dict[str, Any]:
    """``doc`` as format version 1 wrote it: none of version 2's fields."""
    doc = copy.deepcopy(doc)
    doc["format_version"] = 1
    for key in ("partial", "n_runs_planned", "config"):
        del doc[key]
    for run in doc["runs"]:
        for key in _V2_RUN_FIELDS:
            del run[key]
    return doc


def _check_v1(res: Results) -> None:
    for run in res.runs:
        assert run.returns_per_trial is None
        assert run.reached_per_trial is None
        assert run.collisions_per_trial is None
        assert run.greedy is None
    assert res.config == {}
    assert res.partial is False
    assert res.n_runs_planned == res.n_runs


def test_a_version_1_document_reads_with_the_new_fields_empty(tmp_path: Path) -> None:
    doc = _v1(_good())
    doc["runs"][0]["greedy_steps"] = 17  # version 1 had no greedy record to agree with
    path = tmp_path / "results.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    res = read_results(path)
    _check_v1(res)
    assert res.runs[0].greedy_steps == 17 and res.runs[0].steps_per_trial == [30, 20, 10]
    # version 1 files always had a layout, and runs without gaps
    bad = copy.deepcopy(doc)
    bad["layout"] = None
    with pytest.raises(ResultsFormatError, match="layout"):
        validate_results(bad)
    bad = _v1(_runs_doc([0, 2], partial=True, n_runs_planned=3))
    with pytest.raises(ResultsFormatError, match=r"runs\[1\].run"):
        validate_results(bad)
    # written again, it becomes a version 2 file (without the data version 1 lacked it fails)
    with pytest.raises(ResultsFormatError, match="returns_per_trial"):
        write_results(tmp_path / "again.json", res)


def test_the_version_1_files_in_docs_still_read() -> None:
    paths = sorted(DOCS_RESULTS.glob("*.json"))
    assert paths
    for path in paths:
        version = json.loads(path.read_text(encoding="utf-8"))["format_version"]
        res = read_results(path)
        assert res.n_runs == 25 and len(res.runs[0].steps_per_trial) == res.params["n_trials"]
        if version == 1:
            _check_v1(res)
        else:
            assert version == FORMAT_VERSION
            assert all(r.returns_per_trial is not None for r in res.runs)


def test_a_later_version_is_refused_naming_format_version(tmp_path: Path) -> None:
    doc = _good()
    doc["format_version"] = 3
    path = tmp_path / "results.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(ResultsFormatError, match=r"results.json: format_version: expected 1 or 2"):
        read_results(path)
    doc["format_version"] = 0
    with pytest.raises(ResultsFormatError, match="format_version"):
        validate_results(doc)
    doc["format_version"] = "2"
    with pytest.raises(ResultsFormatError, match="format_version"):
        validate_results(doc)


def test_a_version_1_file_as_version_1_wrote_it_still_reads() -> None:
    path = Path(__file__).resolve().parents[1] / "data" / "results-v1-b-asf.json"
    assert json.loads(path.read_text(encoding="utf-8"))["format_version"] == 1
    res = read_results(path)
    _check_v1(res)
    assert res.n_runs == 2 and res.method == "asf" and res.runs[0].expansions
