"""``read_results`` on hostile input: only its documented errors, and documents that make sense.

``read_results`` raises ``OSError`` for a file that cannot be read and ``ResultsFormatError`` for
everything else; ``Results.from_dict`` and ``validate_results`` only the latter. The fuzz tests
corrupt real results files (byte flips, truncations, insertions) and tamper with them at the JSON
level (any value replaced, keys deleted, runs duplicated, NaN, huge integers, deep nesting) and
check that nothing else ever comes out, and that what is accepted can be written and read back.

Examples per fuzz test: ``ASF_FUZZ_EXAMPLES`` (default 200). With ``ASF_FUZZ_REPORT=path`` the
counts of outcomes are written to ``path`` (JSON) at the end of the module.
"""

from __future__ import annotations

import copy
import json
import math
import os
import stat
import threading
import time
from collections import Counter
from collections.abc import Iterator
from functools import cache
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from asf.experiments import (
    Results,
    ResultsFormatError,
    RunSpec,
    make_results,
    read_results,
    run_many,
    validate_results,
    write_results,
)
from asf.experiments import results as results_module

ROOT = Path(__file__).resolve().parents[2]
DOCS_RESULTS = ROOT / "docs" / "results"
V1_FILE = ROOT / "tests" / "data" / "results-v1-b-asf.json"
EXAMPLES = int(os.environ.get("ASF_FUZZ_EXAMPLES", "200"))
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

OUTCOMES: Counter[str] = Counter()


@pytest.fixture(scope="module", autouse=True)
def _report_outcomes() -> Iterator[None]:
    yield
    target = os.environ.get("ASF_FUZZ_REPORT")
    if target:
        Path(target).write_text(json.dumps(dict(OUTCOMES), indent=1, sort_keys=True) + "\n")


@cache
def _small_text() -> str:
    """A real results file: 2 runs × 5 trials of ASF-Q on world b."""
    spec = RunSpec(world="b", method="asf", n_runs=2, n_trials=5)
    (records,) = run_many([spec])
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = write_results(Path(d) / "results.json", make_results(spec, records))
        return path.read_text(encoding="utf-8")


@cache
def _sources() -> tuple[str, ...]:
    """The texts the fuzz tests start from: the small file, a docs file, a version 1 file."""
    return (
        _small_text(),
        (DOCS_RESULTS / "results-a-full.json").read_text(encoding="utf-8"),
        V1_FILE.read_text(encoding="utf-8"),
    )


def _outcome(path: Path, kind: str) -> str:
    """Read ``path``; the outcome's name. Anything but the documented errors fails the test."""
    try:
        res = read_results(path)
    except ResultsFormatError:
        OUTCOMES[f"{kind}: refused (ResultsFormatError)"] += 1
        return "refused"
    except OSError:
        OUTCOMES[f"{kind}: OSError"] += 1
        return "oserror"
    # What is accepted makes sense: it writes back (validation passes) and reads back the same;
    # from a version 1 file (which lacks data version 2 needs), it encodes as strict JSON.
    if any(r.returns_per_trial is None for r in res.runs):
        json.loads(results_module.dumps(res.to_dict()), parse_constant=pytest.fail)
    else:
        again = write_results(path.with_name("again.json"), res)
        assert read_results(again) == res
    OUTCOMES[f"{kind}: accepted"] += 1
    return "accepted"


# -- byte-level corruption -------------------------------------------------------------------------

_byte_edit = st.one_of(
    st.tuples(st.just("flip"), st.floats(0, 1), st.integers(0, 255)),
    st.tuples(st.just("truncate"), st.floats(0, 1), st.just(0)),
    st.tuples(st.just("insert"), st.floats(0, 1), st.binary(min_size=1, max_size=8)),
    st.tuples(st.just("delete"), st.floats(0, 1), st.integers(1, 64)),
)


def _apply_byte_edit(data: bytes, edit: tuple[str, float, Any]) -> bytes:
    kind, where, arg = edit
    at = min(int(where * len(data)), max(len(data) - 1, 0))
    if kind == "flip" and data:
        return data[:at] + bytes([arg]) + data[at + 1 :]
    if kind == "truncate":
        return data[:at]
    if kind == "insert":
        return data[:at] + bytes(arg) + data[at:]
    if kind == "delete":
        return data[:at] + data[at + arg :]
    return data


@FUZZ
@given(
    source=st.integers(0, 2),
    edits=st.lists(_byte_edit, min_size=1, max_size=6),
    bom=st.booleans(),
)
def test_corrupted_bytes_raise_only_documented_errors(
    source: int, edits: list[tuple[str, float, Any]], bom: bool, tmp_path_factory: Any
) -> None:
    data = _sources()[source].encode("utf-8")
    for edit in edits:
        data = _apply_byte_edit(data, edit)
    if bom:
        data = b"\xef\xbb\xbf" + data
    path = tmp_path_factory.mktemp("bytes") / "results.json"
    path.write_bytes(data)
    _outcome(path, "bytes")


# -- JSON-level tampering --------------------------------------------------------------------------

_RAW = "__raw_json_text__"
#: Raw JSON text put where a value was: what json.dumps cannot write.
_RAW_TEXTS = (
    "NaN",
    "Infinity",
    "-Infinity",
    "1e400",
    "-1e400",
    "9" * 5000,  # beyond Python's integer digit limit
    "9" * 30,
    "[" * 100_000 + "]" * 100_000,
    "[" * 500 + "]" * 500,
    '"\\ud800"',  # a lone surrogate
    '{"a": 1, "a": 2}',
    "",
)

_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.integers(-(2**70), 2**70),
    st.sampled_from([0, 1, -1, 2**63 - 1, 2**63, -(2**63) - 1, 10**300]),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=12),
    st.sampled_from(["", "0a", "0.a\n1.b", "#", "asf-results", "\n"]),
)
_json_values = st.recursive(
    _scalars,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        # long lists: a few positions only, the paths stay few
        for i in sorted({0, 1, len(node) // 2, len(node) - 1} & set(range(len(node)))):
            yield from _paths(node[i], (*prefix, i))


@cache
def _source_docs() -> tuple[tuple[Any, tuple[tuple[Any, ...], ...]], ...]:
    docs = []
    for text in _sources():
        doc = json.loads(text)
        docs.append((doc, tuple(_paths(doc))))
    return tuple(docs)


_tamper = st.one_of(
    st.tuples(st.just("replace"), _json_values),
    st.tuples(st.just("raw"), st.sampled_from(_RAW_TEXTS)),
    st.tuples(st.just("delete"), st.none()),
    st.tuples(st.just("duplicate"), st.none()),  # a list entry twice (a run, a trial, ...)
    st.tuples(st.just("nest"), st.integers(1, 200)),  # the value inside n lists
    st.tuples(st.just("empty"), st.none()),  # [] or {} in place of the value
)


def _tamper_with(doc: Any, path: tuple[Any, ...], how: tuple[str, Any]) -> tuple[Any, str | None]:
    kind, arg = how
    raw = None
    if not path:  # the whole document
        if kind == "replace":
            return arg, None
        if kind == "raw":
            return _RAW, arg
        return ([doc] if kind in ("nest", "duplicate") else {}), None
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    key = path[-1]
    value = parent[key]
    if kind == "replace":
        parent[key] = arg
    elif kind == "raw":
        parent[key] = _RAW
        raw = arg
    elif kind == "delete":
        del parent[key]
    elif kind == "duplicate":
        if isinstance(parent, list):
            parent.insert(key, copy.deepcopy(value))
        else:
            parent[key] = [value, copy.deepcopy(value)]
    elif kind == "nest":
        for _ in range(arg):
            value = [value]
        parent[key] = value
    elif kind == "empty":
        parent[key] = {} if isinstance(value, list) else []
    return doc, raw


@FUZZ
@given(
    source=st.integers(0, 2),
    picks=st.lists(st.tuples(st.floats(0, 1), _tamper), min_size=1, max_size=3),
    fix_counts=st.booleans(),
)
def test_tampered_documents_raise_only_documented_errors(
    source: int, picks: list[tuple[float, tuple[str, Any]]], fix_counts: bool, tmp_path_factory: Any
) -> None:
    original, paths = _source_docs()[source]
    doc = copy.deepcopy(original)
    raws = []
    for where, how in picks:
        # a path of the original: it may have gone by an earlier edit (then skip the edit)
        path = paths[min(int(where * len(paths)), len(paths) - 1)]
        try:
            doc, raw = _tamper_with(doc, path, how)
        except (KeyError, IndexError, TypeError):
            continue
        if raw is not None:
            raws.append(raw)
    if fix_counts and isinstance(doc, dict) and isinstance(doc.get("runs"), list):
        # keep n_runs in step, so that the tampering gets past that first check
        doc["n_runs"] = len(doc["runs"])
        if "n_runs_planned" in doc:
            doc["n_runs_planned"] = len(doc["runs"])
    text = json.dumps(doc, ensure_ascii=False)
    for raw in raws:
        text = text.replace(json.dumps(_RAW), raw, 1)
    path = tmp_path_factory.mktemp("json") / "results.json"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    _outcome(path, "json")


def test_the_sources_are_accepted(tmp_path: Path) -> None:
    for i, text in enumerate(_sources()):
        path = tmp_path / f"{i}.json"
        path.write_text(text, encoding="utf-8")
        assert _outcome(path, "source") == "accepted"


# -- files that are not results files --------------------------------------------------------------


def _refused(path: Path, *match: str) -> str:
    with pytest.raises(ResultsFormatError) as info:
        read_results(path)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    for m in match:
        assert m in message, message
    return message


def test_a_directory_is_refused_naming_it(tmp_path: Path) -> None:
    _refused(tmp_path, "is a directory")


def test_a_missing_file_is_an_oserror(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        read_results(tmp_path / "nothing.json")
    (tmp_path / "dangling.json").symlink_to(tmp_path / "nothing.json")
    with pytest.raises(FileNotFoundError):
        read_results(tmp_path / "dangling.json")


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero")
def test_dev_zero_is_refused_without_reading_it() -> None:
    _refused(Path("/dev/zero"), "character device")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "results.json"
    os.mkfifo(fifo)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    outcome: list[BaseException | None] = []

    def read() -> None:
        try:
            read_results(fifo)
        except BaseException as exc:  # handed to the test's thread
            outcome.append(exc)
        else:
            outcome.append(None)

    thread = threading.Thread(target=read, daemon=True)
    thread.start()
    thread.join(timeout=5)
    if thread.is_alive():  # unblock it (a writer opens the FIFO), then fail
        fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        os.close(fd)
        pytest.fail("read_results blocked on a FIFO")
    assert len(outcome) == 1 and isinstance(outcome[0], ResultsFormatError), outcome
    assert "FIFO" in str(outcome[0]) and str(fifo) in str(outcome[0])


def test_a_file_over_the_size_limit_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "results.json"
    path.write_text(_small_text(), encoding="utf-8")
    assert results_module.MAX_BYTES == 512 * 2**20
    monkeypatch.setattr(results_module, "MAX_BYTES", path.stat().st_size - 1)
    _refused(path, "MAX_BYTES")
    monkeypatch.setattr(results_module, "MAX_BYTES", path.stat().st_size)
    assert isinstance(read_results(path), Results)


def test_non_utf8_bytes_are_refused_naming_the_file_and_offset(tmp_path: Path) -> None:
    path = tmp_path / "results.json"
    text = _small_text()
    at = text.index('"method"')
    path.write_bytes(text[:at].encode() + b"\xff\xfe" + text[at:].encode())
    _refused(path, "not UTF-8", "0xff", f"offset {at}")
    path.write_bytes(text.encode("utf-16"))
    _refused(path, "not UTF-8")


def test_a_utf8_byte_order_mark_is_accepted(tmp_path: Path) -> None:
    path = tmp_path / "results.json"
    path.write_bytes(b"\xef\xbb\xbf" + _small_text().encode("utf-8"))
    res = read_results(path)
    assert res == Results.from_dict(json.loads(_small_text()))
    path.write_bytes(b"\xef\xbb\xbf\xef\xbb\xbf" + _small_text().encode("utf-8"))
    _refused(path, "not JSON")  # one mark, not two


@pytest.mark.parametrize(
    "text",
    ["[" * 100_000, "[" * 100_000 + "]" * 100_000, '{"a":' * 100_000, "[" * 5000 + "]" * 5000],
)
def test_deep_nesting_is_refused(tmp_path: Path, text: str) -> None:
    path = tmp_path / "results.json"
    path.write_text(text, encoding="utf-8")
    _refused(path)


def test_deep_nesting_inside_the_document_is_refused_naming_where(tmp_path: Path) -> None:
    doc = json.loads(_small_text())
    doc["config"]["extra"] = json.loads("[" * 100 + "]" * 100)
    path = tmp_path / "results.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    _refused(path, "config.extra", f"more than {results_module.MAX_DEPTH} levels")
    doc["config"]["extra"] = json.loads("[" * 20 + "]" * 20)
    path.write_text(json.dumps(doc), encoding="utf-8")
    read_results(path)


@pytest.mark.parametrize(
    ("raw", "names"),
    [
        ("NaN", "NaN is not JSON"),
        ("-Infinity", "-Infinity is not JSON"),
        ("1e400", "params.alpha: expected a finite number"),  # json reads it as inf
        ("9" * 5000, "not JSON"),  # beyond the digit limit
        ("9" * 30, "params.alpha: expected an integer within"),
    ],
)
def test_non_finite_and_huge_numbers_are_refused(tmp_path: Path, raw: str, names: str) -> None:
    text = _small_text()
    start = text.index('"alpha": ') + len('"alpha": ')
    end = text.index(",", start)
    path = tmp_path / "results.json"
    path.write_text(text[:start] + raw + text[end:], encoding="utf-8")
    _refused(path, names)


def test_a_key_twice_in_one_object_is_refused(tmp_path: Path) -> None:
    text = _small_text().replace('"n_runs": 2,', '"n_runs": 2, "n_runs": 3,', 1)
    path = tmp_path / "results.json"
    path.write_text(text, encoding="utf-8")
    _refused(path, "'n_runs' appears twice")


def test_a_lone_surrogate_is_refused(tmp_path: Path) -> None:
    text = _small_text().replace('"method": "asf"', '"method": "asf\\udc80"', 1)
    path = tmp_path / "results.json"
    path.write_text(text, encoding="utf-8")
    _refused(path, "method: a string with a lone surrogate (\\udc80)")
    # a surrogate pair is a character
    path.write_text(text.replace("\\udc80", "\\ud83d\\ude00"), encoding="utf-8")
    assert read_results(path).method == "asf\U0001f600"


# -- meaning, not only shape -----------------------------------------------------------------------


def _doc() -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(_small_text())
    return doc


def _refuses(doc: Any, names: str) -> None:
    with pytest.raises(ResultsFormatError) as info:
        validate_results(doc)
    assert names in str(info.value), str(info.value)
    with pytest.raises(ResultsFormatError):
        Results.from_dict(doc)


def test_the_small_document_is_what_the_tests_expect() -> None:
    doc = _doc()
    validate_results(doc)
    assert doc["n_runs"] == 2 and doc["params"]["n_trials"] == 5 and doc["env"]["n_agents"] == 2


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_parameters_must_be_finite(value: float) -> None:
    doc = _doc()
    doc["params"]["alpha"] = value
    _refuses(doc, "params.alpha: expected a finite number")
    doc = _doc()
    doc["env"]["step_reward"] = value
    _refuses(doc, "env.step_reward")
    doc = _doc()
    doc["config"]["params"]["alpha"] = value
    _refuses(doc, "config.params.alpha")


def test_parameters_must_be_json_data() -> None:
    doc = _doc()
    doc["params"]["alpha"] = {1, 2}
    _refuses(doc, "params.alpha: expected JSON data")
    doc = _doc()
    doc["params"]["cycle"] = doc["params"]  # a cycle: caught by the depth limit
    _refuses(doc, "levels deep")
    doc = _doc()
    doc["config"][3] = "x"
    _refuses(doc, "config: a key: expected a string")


@pytest.mark.parametrize(
    ("layout", "names"),
    [
        ("0x\n1b", "layout: not a layout asf.envs.Layout.parse reads"),
        ("", "layout: not a layout"),
        ("0...a", "layout: has 1 agents, but env.n_agents is 2"),
        ("0...b\n1...a\n.....", "env.height: expected 3"),
    ],
)
def test_the_layout_must_parse_and_agree_with_env(layout: str, names: str) -> None:
    doc = _doc()
    doc["layout"] = layout
    _refuses(doc, names)


def test_a_null_layout_is_not_parsed() -> None:
    doc = _doc()
    doc["layout"] = None
    validate_results(doc)


def test_at_least_one_run_unless_partial() -> None:
    doc = _doc()
    doc.update(runs=[], n_runs=0, n_runs_planned=0)
    _refuses(doc, "runs: expected at least one run")
    doc.update(partial=True, n_runs_planned=2)
    validate_results(doc)
    assert Results.from_dict(doc).n_runs == 0


@pytest.mark.parametrize(
    ("key", "names"),
    [
        ("steps_per_trial", "runs[1].steps_per_trial: expected 5 entries"),
        ("returns_per_trial", "runs[1].returns_per_trial: expected 5 entries"),
        ("reached_per_trial", "runs[1].reached_per_trial: expected 5 entries"),
        ("collisions_per_trial", "runs[1].collisions_per_trial: expected 5 entries"),
        ("q_entries", "runs[1].q_entries: expected 2 entries"),
    ],
)
def test_per_run_lengths_agree(key: str, names: str) -> None:
    for change in (lambda xs: xs[:-1], lambda xs: [*xs, xs[-1]]):
        doc = _doc()
        doc["runs"][1][key] = change(doc["runs"][1][key])
        _refuses(doc, names)


def test_per_agent_rows_and_signals_agree() -> None:
    doc = _doc()
    doc["runs"][0]["returns_per_trial"][3] = [1.0]
    _refuses(doc, "runs[0].returns_per_trial[3]: expected 2 entries")
    doc = _doc()
    doc["runs"][0]["returns_per_trial"][3][1] = math.nan
    _refuses(doc, "runs[0].returns_per_trial[3][1]: expected a finite number")
    doc = _doc()
    doc["runs"][0]["reached_per_trial"][4] = [True, True, False]
    _refuses(doc, "runs[0].reached_per_trial[4]: expected 2 entries")
    doc = _doc()
    cols: dict[str, list[Any]] = {c: [1] for c in results_module.SIGNAL_COLUMNS}
    cols.update(mean=[0.5], diff=[None], fired=[False])
    doc["runs"][0]["signals"] = [cols]
    _refuses(doc, "runs[0].signals: expected 2 entries")
    doc["runs"][0]["signals"] = [cols, {**cols, "trial": [6]}]
    _refuses(doc, "runs[0].signals[1].trial[0]: expected a trial in 1..5")
    doc["runs"][0]["signals"] = [cols, {**cols, "mean": [0.5, 0.5]}]
    _refuses(doc, "runs[0].signals[1]: columns")


@pytest.mark.parametrize("where", ["seed", "run"])
def test_seeds_are_within_0_and_2_to_the_63(where: str) -> None:
    def put(doc: dict[str, Any], seed: int) -> None:
        if where == "seed":
            doc["seed"] = seed
        else:
            doc["runs"][0]["seed"] = seed

    name = "seed" if where == "seed" else "runs[0].seed"
    for bad in (-1, 2**63, 2**200):
        doc = _doc()
        put(doc, bad)
        _refuses(doc, f"{name}: expected an integer")
    doc = _doc()
    put(doc, 2**63 - 1)
    validate_results(doc)


def _with_expansion(**change: Any) -> dict[str, Any]:
    doc = _doc()
    expansion = {
        "agent": 1,
        "trial": 2,
        "step": 4,
        "agent_step": 40,
        "n_keys_before": 25,
        "n_keys_after": 625,
        "added": {"states": "all", "components": [0]},
        "reason": "r",
    }
    expansion.update(change)
    doc["runs"][0]["expansions"] = [expansion]
    return doc


def test_expansions_make_sense() -> None:
    validate_results(_with_expansion())
    _refuses(_with_expansion(n_keys_after=0), "runs[0].expansions[0].n_keys_after")
    _refuses(_with_expansion(n_keys_before=0), "runs[0].expansions[0].n_keys_before")
    _refuses(_with_expansion(trial=0), "runs[0].expansions[0].trial: expected a trial in 1..5")
    _refuses(_with_expansion(trial=6), "runs[0].expansions[0].trial: expected a trial in 1..5")
    _refuses(_with_expansion(agent=2), "runs[0].expansions[0].agent")
    _refuses(_with_expansion(added={"x": math.nan}), "runs[0].expansions[0].added.x")
    _refuses(_with_expansion(step=2**64), "runs[0].expansions[0].step")


def test_a_version_1_document_ignores_version_2_fields() -> None:
    doc = json.loads(V1_FILE.read_text(encoding="utf-8"))
    plain = Results.from_dict(doc)
    doc.update(config=5, partial="yes", n_runs_planned="many")
    for run in doc["runs"]:
        run.update(returns_per_trial=5, reached_per_trial=[1], collisions_per_trial={}, greedy=3)
    assert Results.from_dict(doc) == plain


@pytest.mark.parametrize(
    "doc",
    [
        None,
        [],
        "x",
        3,
        {"format": "asf-results"},
        {"format": "asf-results", "format_version": 2**80},
    ],
)
def test_any_value_gives_a_results_format_error(doc: Any) -> None:
    with pytest.raises(ResultsFormatError):
        Results.from_dict(doc)


def test_error_messages_stay_short_for_huge_values() -> None:
    doc = _doc()
    doc["runs"][0]["seed"] = 10**5000  # beyond str()'s digit limit
    with pytest.raises(ResultsFormatError, match=r"runs\[0\]\.seed: expected .* got <int>"):
        validate_results(doc)
    doc = _doc()
    doc["runs"][0]["q_entries"] = list(range(10**5))
    with pytest.raises(ResultsFormatError) as info:
        validate_results(doc)
    assert len(str(info.value)) < 200


def test_validation_is_fast_on_the_docs_files() -> None:
    path = DOCS_RESULTS / "results-b-asf.json"
    doc = json.loads(path.read_text(encoding="utf-8"))
    best = math.inf
    for _ in range(5):
        start = time.perf_counter()
        validate_results(doc)
        best = min(best, time.perf_counter() - start)
    assert best < 0.1, f"validating {path.name} took {best * 1e3:.1f} ms"
