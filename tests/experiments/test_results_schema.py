"""The published JSON Schema of results files agrees with asf's reader.

``asf/experiments/results.schema.json`` must accept every file asf writes and, wherever JSON
Schema can say it, refuse exactly what :func:`asf.experiments.validate_results` refuses. What it
cannot say (lengths that must match across fields, comparisons between fields, the layout's
meaning, ``5.0`` for an integer) is listed in its description; the last tests pin those gaps down
so the list stays true.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Iterator
from importlib import resources
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from asf import cli
from asf.experiments import ResultsFormatError, read_results, validate_results
from asf.experiments.results import results_schema

ROOT = Path(__file__).resolve().parents[2]
SCHEMA_PATH = ROOT / "asf" / "experiments" / "results.schema.json"
V1_FILE = ROOT / "tests" / "data" / "results-v1-b-asf.json"
DOCS_FILES = sorted((ROOT / "docs" / "results").rglob("results-*.json"))

Path_ = tuple[str | int, ...]


@pytest.fixture(scope="module")
def validator() -> Any:
    schema = results_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def schema_accepts(validator: Any, doc: Any) -> bool:
    return bool(validator.is_valid(doc))


def reader_accepts(doc: Any) -> bool:
    try:
        validate_results(doc)
    except ResultsFormatError:
        return False
    return True


# -- files the real writers wrote --------------------------------------------------------------


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Results files of ``asf run`` on world b: signals recorded, expansions and failed greedy
    trials, and three methods as ``asf compare`` runs them (successful greedy trials)."""
    base = tmp_path_factory.mktemp("written")
    run = base / "run"
    argv = ["run", "--world", "b", "--method", "asf", "--runs", "2", "--trials", "40"]
    argv += ["--w", "32", "--record-signals", "--workers", "1", "--out", str(run)]
    assert cli.main(argv) == 0
    files = {"run": run / "results.json"}
    for method in ("asf", "single", "full"):  # what asf compare runs, without its figures
        out = base / method
        argv = ["run", "--world", "b", "--method", method, "--runs", "2", "--trials", "60"]
        argv += [*(["--w", "32"] if method == "asf" else []), "--workers", "1", "--out", str(out)]
        assert cli.main(argv) == 0
        files[f"results-{method}"] = out / "results.json"
    assert len(files) == 4
    return files


def _load(path: Path) -> Any:
    return json.loads(path.read_text(encoding="utf-8"))


def test_the_schema_file_is_json_and_a_valid_draft_2020_12_schema() -> None:
    schema = json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema == results_schema()


def test_the_schema_is_reachable_from_the_installed_package() -> None:
    resource = resources.files("asf.experiments").joinpath("results.schema.json")
    assert resource.is_file()
    assert json.loads(resource.read_text(encoding="utf-8")) == results_schema()


def test_files_the_writers_wrote_validate(validator: Any, written: dict[str, Path]) -> None:
    docs = {name: _load(path) for name, path in written.items()}
    for name, doc in docs.items():
        read_results(written[name])
        errors = [e.message for e in validator.iter_errors(doc)]
        assert not errors, (name, errors[:3])
    # the files exercise the optional parts of the schema
    runs = [r for doc in docs.values() for r in doc["runs"]]
    assert any(r.get("signals") for r in runs)
    assert any(r["expansions"] for r in runs)
    assert any(r["greedy"]["success"] for r in runs)
    assert any(not r["greedy"]["success"] for r in runs)


@pytest.mark.parametrize("path", [V1_FILE, *DOCS_FILES], ids=lambda p: p.name)
def test_published_and_version_1_files_validate(validator: Any, path: Path) -> None:
    doc = _load(path)
    read_results(path)
    assert not [e.message for e in validator.iter_errors(doc)][:3]


# -- mutations: schema and reader agree --------------------------------------------------------


@pytest.fixture(scope="module")
def base(written: dict[str, Path]) -> dict[str, Any]:
    """A valid version 2 document with signals, expansions, a failed and a successful greedy
    trial: the ``asf run`` file, with a successful run of ``asf compare``'s appended."""
    doc = _load(written["run"])
    success = next(
        r
        for name, path in written.items()
        if name != "run"
        for r in _load(path)["runs"]
        if r["greedy"]["success"]
    )
    n_trials = doc["params"]["n_trials"]
    extra = copy.deepcopy(success)
    keep = min(n_trials, len(extra["steps_per_trial"]))
    assert keep == n_trials  # compare ran at least as many trials
    for key in ("steps_per_trial", "returns_per_trial", "reached_per_trial"):
        extra[key] = extra[key][:n_trials]
    extra["collisions_per_trial"] = extra["collisions_per_trial"][:n_trials]
    extra["expansions"] = [e for e in extra["expansions"] if e["trial"] <= n_trials]
    extra["run"] = len(doc["runs"])
    doc["runs"].append(extra)
    doc["n_runs"] = doc["n_runs_planned"] = len(doc["runs"])
    validate_results(doc)
    return doc


@pytest.fixture(scope="module")
def v1() -> dict[str, Any]:
    doc: dict[str, Any] = _load(V1_FILE)
    doc["runs"] = doc["runs"][:2]
    doc["n_runs"] = 2
    validate_results(doc)
    return doc


def _get(doc: Any, path: Path_) -> Any:
    for key in path:
        doc = doc[key]
    return doc


def mutated(doc: Any, path: Path_, value: Any = None, *, delete: bool = False) -> Any:
    """A deep copy of ``doc`` with the value at ``path`` replaced (or its key deleted)."""
    new = copy.deepcopy(doc)
    if not path:
        return value
    parent = _get(new, path[:-1])
    if delete:
        del parent[path[-1]]
    else:
        parent[path[-1]] = value
    return new


def agree(validator: Any, doc: Any) -> tuple[bool, bool]:
    return schema_accepts(validator, doc), reader_accepts(doc)


R0 = ("runs", 0)
R_OK = ("runs", 2)  # the run whose greedy trial succeeded
E0 = (*R0, "expansions", 0)
S0 = (*R0, "signals", 0)

# (path, new value or DELETE, whether both accept it)
DELETE = object()
MUTATIONS: list[tuple[Path_, Any, bool]] = [
    # required fields dropped
    (("params",), DELETE, False),
    (("format",), DELETE, False),
    (("layout",), DELETE, False),
    (("config",), DELETE, False),
    (("partial",), DELETE, False),
    (("params", "n_trials"), DELETE, False),
    (("env", "n_agents"), DELETE, False),
    ((*R0, "steps_per_trial"), DELETE, False),
    ((*R0, "greedy"), DELETE, False),
    ((*R0, "collisions_per_trial"), DELETE, False),
    ((*R0, "greedy", "collisions"), DELETE, False),
    ((*E0, "reason"), DELETE, False),
    ((*E0, "n_keys_after"), DELETE, False),
    ((*S0, "diff"), DELETE, False),
    # optional fields dropped
    ((*R0, "signals"), DELETE, True),
    ((*E0, "kind"), DELETE, True),
    (("env", "height"), DELETE, True),
    (("params", "alpha"), DELETE, True),
    # wrong types
    (("seed",), "0", False),
    (("n_runs",), 1.5, False),
    (("world",), 2, False),
    (("layout_file",), [], False),
    (("config",), [], False),
    (("partial",), 0, False),
    (("params",), [], False),
    ((*R0, "greedy_steps"), "5", False),
    ((*R0, "steps_per_trial", 3), None, False),
    ((*R0, "returns_per_trial", 0, 1), "x", False),
    ((*R0, "reached_per_trial", 0, 0), 1, False),
    ((*R0, "collisions_per_trial", 0), None, False),
    ((*E0, "added"), "all", False),
    ((*E0, "agent"), True, False),
    ((*S0, "fired", 0), 0, False),
    ((*S0, "mean", 0), None, False),
    ((*R_OK, "greedy", "returns", 0), None, False),
    # bad values of an enumeration or beyond a bound
    (("format",), "asf-result", False),
    (("format_version",), 3, False),
    (("format_version",), 0, False),
    (("format_version",), True, False),
    (("seed",), -1, False),
    (("seed",), 2**63, False),
    (("seed",), 2**63 - 1, True),
    (("params", "n_trials"), 0, False),
    (("env", "n_agents"), 0, False),
    ((*R0, "steps_per_trial", 0), 0, False),
    ((*R0, "q_entries", 0), -1, False),
    ((*E0, "n_keys_before"), 0, False),
    ((*E0, "trial"), 0, False),
    ((*E0, "step"), -1, False),
    ((*S0, "trial", 0), 0, False),
    ((*S0, "segment", 0), -1, False),
    # fields that must agree with one another, where JSON Schema can say it
    (("layout_file",), "b.txt", False),  # with world set
    (("world",), None, True),
    (("layout",), None, True),  # version 2: not a grid world
    ((*R0, "greedy"), None, True),  # no greedy trial, and greedy_steps is null
    ((*R_OK, "greedy"), None, False),  # greedy_steps set without a greedy trial
    ((*R_OK, "greedy_steps"), None, False),  # the greedy trial succeeded
    ((*R0, "greedy_steps"), 100, False),  # it failed
    ((*R_OK, "greedy", "success"), False, False),  # every agent reached its goal
    ((*R0, "greedy", "success"), True, False),  # none did
    ((*R_OK, "greedy", "reached", 0), False, False),
    ((*R0, "collisions_per_trial"), None, True),
    ((*R0, "signals"), None, True),
    # extra fields: the reader keeps or ignores them, so the schema allows them
    (("comment",), "made by hand", True),
    ((*R0, "note"), {"any": [1, None]}, True),
    ((*E0, "extra"), 1.5, True),
    ((*R0, "greedy", "extra"), "x", True),
    ((*S0, "extra"), [1, 2], True),
    (("params", "new_parameter"), None, True),
]


def _id(m: tuple[Path_, Any, bool]) -> str:
    path, value, _ = m
    where = ".".join(map(str, path))
    return f"{where}-deleted" if value is DELETE else f"{where}={value!r}"[:60]


@pytest.mark.parametrize("mutation", MUTATIONS, ids=_id)
def test_a_mutation_is_refused_by_both_or_by_neither(
    validator: Any, base: dict[str, Any], mutation: tuple[Path_, Any, bool]
) -> None:
    path, value, accepted = mutation
    doc = mutated(base, path, value, delete=value is DELETE)
    assert agree(validator, doc) == (accepted, accepted)


def test_runs_may_be_empty_only_in_a_partial_file(validator: Any, base: dict[str, Any]) -> None:
    empty = {**copy.deepcopy(base), "runs": [], "n_runs": 0}
    assert agree(validator, empty) == (False, False)
    partial = {**empty, "partial": True}
    assert agree(validator, partial) == (True, True)
    old = {**copy.deepcopy(base), "format_version": 1, "partial": True, "runs": [], "n_runs": 0}
    assert agree(validator, old) == (False, False)  # version 1 knows no partial files


V1_MUTATIONS: list[tuple[Path_, Any, bool]] = [
    (("layout",), None, False),  # version 1: always a grid world
    (("partial",), "not read in version 1", True),
    (("config",), "not read in version 1", True),
    ((*R0, "greedy"), "not read in version 1", True),
    ((*R0, "steps_per_trial"), DELETE, False),
    (("format_version",), 2, False),  # then the fields of version 2 are missing
]


@pytest.mark.parametrize("mutation", V1_MUTATIONS, ids=_id)
def test_a_version_1_mutation_is_refused_by_both_or_by_neither(
    validator: Any, v1: dict[str, Any], mutation: tuple[Path_, Any, bool]
) -> None:
    path, value, accepted = mutation
    doc = mutated(v1, path, value, delete=value is DELETE)
    assert agree(validator, doc) == (accepted, accepted)


# -- random mutations (hypothesis) ---------------------------------------------------------------


def _paths(doc: Any, prefix: Path_ = ()) -> Iterator[Path_]:
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, (*prefix, i))


def _kind(x: Any) -> str:
    if isinstance(x, bool) or x is None:
        return repr(x) if x is None else "bool"
    if isinstance(x, int):
        return "int"
    return type(x).__name__


#: One value of each JSON kind; a replacement is of another kind than the value it replaces.
REPLACEMENTS = [None, True, 7, 2.5, "text", [], {}, [1, "a"], {"k": None}]
#: Where a value of another kind is refused by the reader for a reason JSON Schema cannot state
#: (env.height and env.width must equal the layout's), so the schema accepts it.
UNEXPRESSIBLE = {("env", "height"), ("env", "width")}


def _trim(doc: dict[str, Any]) -> dict[str, Any]:
    """Short signal columns, so that hypothesis draws its paths from every part of the file."""
    doc = copy.deepcopy(doc)
    for run in doc["runs"]:
        for sig in run.get("signals") or []:
            for col in list(sig):
                sig[col] = sig[col][:3]
    validate_results(doc)
    return doc


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_random_changes_of_kind_deletions_and_additions_agree(
    validator: Any, base: dict[str, Any], v1: dict[str, Any], data: st.DataObject
) -> None:
    doc = _trim(base) if data.draw(st.booleans(), label="version 2") else v1
    path = data.draw(st.sampled_from(list(_paths(doc))), label="path")
    old = _get(doc, path)
    parent = _get(doc, path[:-1]) if path else None
    ops = ["replace"]
    if isinstance(parent, dict):
        ops.append("delete")
    if isinstance(old, dict):
        ops.append("add")
    op = data.draw(st.sampled_from(ops), label="operation")
    if op == "delete":
        new = mutated(doc, path, delete=True)
    elif op == "add":
        value = data.draw(st.sampled_from(REPLACEMENTS), label="value")
        new = mutated(doc, (*path, "zz_extra"), value)
    else:
        if path in UNEXPRESSIBLE:
            return
        value = data.draw(
            st.sampled_from([v for v in REPLACEMENTS if _kind(v) != _kind(old)]), label="value"
        )
        new = mutated(doc, path, value)
    schema_ok, reader_ok = agree(validator, new)
    assert schema_ok == reader_ok, (op, path, "schema" if schema_ok else "reader", "accepts")


@settings(
    max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_the_schema_accepts_what_the_reader_accepts(
    validator: Any, base: dict[str, Any], data: st.DataObject
) -> None:
    # any same-kind change the reader still accepts (new numbers, texts, booleans), the schema
    # accepts too: it is never stricter
    doc = _trim(base)
    paths = [p for p in _paths(doc) if _kind(_get(doc, p)) in ("int", "float", "str", "bool")]
    path = data.draw(st.sampled_from(paths), label="path")
    old = _get(doc, path)
    value = data.draw(
        {
            "int": st.integers(-(2**64), 2**64),
            "float": st.floats(allow_nan=False, allow_infinity=False),
            "str": st.text(max_size=5),
            "bool": st.booleans(),
        }[_kind(old)],
        label="value",
    )
    new = mutated(doc, path, value)
    if reader_accepts(new):
        assert schema_accepts(validator, new), (path, value)


# -- what the schema cannot say ---------------------------------------------------------------


GAPS: list[tuple[str, Path_, Any]] = [
    ("a per-trial list of another length", (*R0, "steps_per_trial"), [5]),
    ("a per-agent list of another length", (*R0, "q_entries"), [1, 2, 3]),
    ("n_runs not the length of runs", ("n_runs",), 7),
    ("an agent beyond env.n_agents", (*E0, "agent"), 9),
    ("a trial beyond params.n_trials", (*E0, "trial"), 10**6),
    ("runs out of order", (*R0, "run"), 5),
    ("n_runs_planned above n_runs in a complete file", ("n_runs_planned",), 9),
    ("greedy_steps not greedy.steps", (*R_OK, "greedy_steps"), 99),
    ("a layout Layout.parse refuses", ("layout",), "0..a\n1..x"),
    ("an integer written as a float", (*R0, "steps_per_trial", 0), 5.0),
    ("an integer beyond 64 bits where a number is asked", (*R0, "returns_per_trial", 0, 0), 2**64),
    ("a lone surrogate", ("method_description",), "\ud800"),
]


@pytest.mark.parametrize("gap", GAPS, ids=lambda g: g[0])
def test_what_only_the_reader_checks(
    validator: Any, base: dict[str, Any], gap: tuple[str, Path_, Any]
) -> None:
    # listed in the schema's description and in docs/results-format.md
    _, path, value = gap
    assert agree(validator, mutated(base, path, value)) == (True, False)


def test_the_schema_description_names_its_gaps() -> None:
    text = results_schema()["description"]
    for words in ("lengths", "n_runs_planned", "Layout.parse", "5.0", "surrogates", "64 levels"):
        assert words in text
    page = (ROOT / "docs" / "results-format.md").read_text(encoding="utf-8")
    assert "results.schema.json" in page


def test_the_pages_minimal_example_is_valid(validator: Any) -> None:
    page = (ROOT / "docs" / "results-format.md").read_text(encoding="utf-8")
    start = page.index("```json\n", page.index("A minimal valid version 2 file")) + len("```json\n")
    doc = json.loads(page[start : page.index("```", start)])
    assert agree(validator, doc) == (True, True)
