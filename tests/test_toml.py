"""asf._toml: TOML reading (tomllib/tomli) and the dependency-free emitter."""

from __future__ import annotations

import datetime
import math
import os
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from asf import _toml as tomlio
from asf._toml import MAX_BYTES, TomlError, dump, dumps, load, loads

# -- strict comparison ---------------------------------------------------------------------------


def assert_same(a: Any, b: Any, path: str = "") -> None:
    """``a`` and ``b`` are equal with the same types, floats bit for bit (signed zeros) or NaN."""
    assert type(a) is type(b), f"{path}: {type(a).__name__} != {type(b).__name__}"
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            assert_same(a[k], b[k], f"{path}.{k!r}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, float):
        if math.isnan(a):
            assert math.isnan(b), path
        else:
            assert a == b and math.copysign(1.0, a) == math.copysign(1.0, b), f"{path}: {a} {b}"
    else:
        assert a == b, path


# -- strategies ----------------------------------------------------------------------------------

TRICKY = ["", "a", "a.b", '"', "'", "\\", " ", "x y", "é", "日本", "#", "=", "[x]", "a\nb", "\x7f"]
keys = st.one_of(st.text(max_size=8), st.sampled_from(TRICKY))
texts = st.one_of(st.text(), st.sampled_from([*TRICKY, '"""', "'''", "\\u0041", "\r\n", "\t\x00"]))
ints = st.one_of(st.integers(-(2**63), 2**63 - 1), st.sampled_from([-(2**63), 2**63 - 1, 0]))
floats = st.one_of(st.floats(), st.sampled_from([math.inf, -math.inf, -0.0, 5e-324, 1e16]))
scalars = st.one_of(texts, ints, floats, st.booleans())
arrays = st.one_of(
    st.lists(texts, max_size=4),
    st.lists(ints, max_size=4),
    st.lists(floats, max_size=4),
    st.lists(st.booleans(), max_size=4),
    st.lists(st.lists(ints, max_size=3), max_size=3),  # lists of lists of scalars
    st.lists(st.lists(texts, max_size=3), max_size=3),
)


def _containers(children: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    tables = st.dictionaries(keys, children, max_size=4)
    return st.one_of(
        tables,  # nested tables
        st.lists(tables, min_size=1, max_size=3),  # arrays of tables
        # Tables inside nested lists: inline tables.
        st.lists(st.lists(st.dictionaries(keys, children, max_size=2), max_size=2), max_size=2),
    )


values = st.recursive(st.one_of(scalars, arrays), _containers, max_leaves=24)
documents = st.dictionaries(keys, values, max_size=6)


# -- round trip ----------------------------------------------------------------------------------


@given(documents)
def test_round_trip(doc: dict[str, Any]) -> None:
    text = dumps(doc)
    assert_same(loads(text), doc)
    text.encode("utf-8")  # no lone surrogates made it out


# What a comment may hold: no control characters except tab (and newlines, which end a line).
comment_texts = st.text(
    st.one_of(st.characters(exclude_categories=("Cs", "Cc")), st.sampled_from("\t\n"))
)


@given(documents, comment_texts)
def test_round_trip_with_header(doc: dict[str, Any], header: str) -> None:
    text = dumps(doc, header=header)
    if header:
        assert text.startswith("#")
    assert_same(loads(text), doc)


@given(st.floats())
def test_floats_round_trip_exactly(x: float) -> None:
    back = loads(dumps({"x": x}))["x"]
    assert type(back) is float
    if math.isnan(x):
        assert math.isnan(back)
    else:
        assert back.hex() == x.hex()


def test_nan_and_infinities() -> None:
    text = dumps({"a": math.nan, "b": [math.inf, -math.inf, -math.nan]})
    assert text == "a = nan\nb = [inf, -inf, nan]\n"
    back = loads(text)
    assert math.isnan(back["a"]) and math.isnan(back["b"][2])
    assert back["b"][:2] == [math.inf, -math.inf]


def test_round_trip_of_tuples_and_mixed_arrays() -> None:
    doc = {"t": (1, 2), "mixed": [1, "a", 2.5, True, [1], {"k": [{"z": 0}]}], "e": [{}], "n": []}
    assert loads(dumps(doc)) == {**doc, "t": [1, 2]}


def test_nested_tables_in_arrays_of_tables() -> None:
    doc = {
        "runs": [
            {"seed": 1, "cfg": {"inner": {"x": 1}}, "sub": [{"a": 1}, {"a": 2}]},
            {"cfg": {"inner": {"x": 2}}, "sub": [{"b": {"c": []}}]},
            {},
        ]
    }
    text = dumps(doc)
    assert text == (
        "[[runs]]\nseed = 1\n\n[runs.cfg.inner]\nx = 1\n\n"
        "[[runs.sub]]\na = 1\n\n[[runs.sub]]\na = 2\n\n"
        "[[runs]]\n\n[runs.cfg.inner]\nx = 2\n\n[[runs.sub]]\n\n[runs.sub.b]\nc = []\n\n"
        "[[runs]]\n"
    )
    assert loads(text) == doc


# -- layout --------------------------------------------------------------------------------------


def test_layout_is_pinned() -> None:
    doc = {
        "name": "asf",
        "methods": {"asf": {"alpha": 0.1, "params": {"window": 20}}, "single": {}},
        "seed": 7,
        "tags": ["a", "b"],
        "runs": [{"seed": 1, "steps": [3, 4]}, {"seed": 2, "extra": {"k": True}}],
        "examples.passage_focus:passage": {"n": 2, "nested": [[1, 2], [3]]},
        "ratio": 0.5,
        "big": -(2**63),
    }
    assert dumps(doc, header="experiment file\nsecond line\n\nafter a blank line") == (
        "# experiment file\n"
        "# second line\n"
        "#\n"
        "# after a blank line\n"
        "\n"
        'name = "asf"\n'
        "seed = 7\n"
        'tags = ["a", "b"]\n'
        "ratio = 0.5\n"
        "big = -9223372036854775808\n"
        "\n"
        "[methods.asf]\n"
        "alpha = 0.1\n"
        "\n"
        "[methods.asf.params]\n"
        "window = 20\n"
        "\n"
        "[methods.single]\n"
        "\n"
        "[[runs]]\n"
        "seed = 1\n"
        "steps = [3, 4]\n"
        "\n"
        "[[runs]]\n"
        "seed = 2\n"
        "\n"
        "[runs.extra]\n"
        "k = true\n"
        "\n"
        '["examples.passage_focus:passage"]\n'
        "n = 2\n"
        "nested = [[1, 2], [3]]\n"
    )


def test_strings_and_keys_are_escaped() -> None:
    doc = {'a"b': 'q"b\\s\b\t\n\f\r\x00\x1b\x7f é 日本 \u2028', "bare-key_1": "", "": 1, " ": {}}
    text = dumps(doc)
    assert text == (
        '"a\\"b" = "q\\"b\\\\s\\b\\t\\n\\f\\r\\u0000\\u001B\\u007F é 日本 \u2028"\n'
        'bare-key_1 = ""\n'
        '"" = 1\n'
        "\n"
        '[" "]\n'
    )
    assert loads(text) == doc


def test_special_floats_and_ints_text() -> None:
    doc = {"f": [math.inf, -math.inf, -0.0, 1e300, 5e-324, 0.1, 1e16], "i": [2**63 - 1, -1]}
    assert dumps(doc) == (
        "f = [inf, -inf, -0.0, 1e+300, 5e-324, 0.1, 1e+16]\ni = [9223372036854775807, -1]\n"
    )


def test_inline_tables() -> None:
    doc = {"grid": [[{"a": 1, "b c": {"d": [1]}}, {}]], "mix": [1, {"x": "y"}]}
    text = dumps(doc)
    assert text == 'grid = [[{ a = 1, "b c" = { d = [1] } }, {}]]\nmix = [1, { x = "y" }]\n'
    assert loads(text) == doc


def test_empty_documents_and_headers() -> None:
    assert dumps({}) == ""
    assert dumps({}, header="only a comment") == "# only a comment\n"
    assert dumps({"a": {}}) == "[a]\n"
    assert dumps({"a": {"b": {}}}) == "[a.b]\n"
    assert dumps({"a": 1}, header="h\r\n\r\n") == "# h\n#\n\na = 1\n"
    assert loads(dumps({"a": {"b": {}}})) == {"a": {"b": {}}}


def test_numpy_scalars_are_converted() -> None:
    doc = {
        "i": np.int64(-3),
        "u": np.uint8(200),
        "f": np.float32(0.1),
        "d": np.float64(math.inf),
        "b": np.bool_(True),
        "l": [np.int32(1), np.float16(0.5)],
    }
    back = loads(dumps(doc))
    assert_same(
        back,
        {"i": -3, "u": 200, "f": float(np.float32(0.1)), "d": math.inf, "b": True, "l": [1, 0.5]},
    )


# -- refusals ------------------------------------------------------------------------------------


def test_none_is_refused_with_its_key_path() -> None:
    with pytest.raises(ValueError, match=r"methods\.asf\.params\.window: None .*left out"):
        dumps({"methods": {"asf": {"params": {"a": 1, "window": None}}}})
    with pytest.raises(ValueError, match=r"^runs\[1\]\.steps\[2\]: None"):
        dumps({"runs": [{"steps": [1]}, {"steps": [1, 2, None]}]})
    with pytest.raises(ValueError, match=r'^"a\.b"\.c: None'):
        dumps({"a.b": {"c": None}})
    with pytest.raises(ValueError, match=r'^x\[0\]\[0\]\."k k": None'):
        dumps({"x": [[{"k k": None}]]})


@pytest.mark.parametrize("n", [2**63, -(2**63) - 1, 10**30, np.uint64(2**64 - 1)])
def test_integers_outside_64_bits_are_refused(n: Any) -> None:
    with pytest.raises(ValueError, match=rf"^t\.n: integer {int(n)} is outside TOML's 64-bit"):
        dumps({"t": {"n": n}})


@pytest.mark.parametrize(
    ("value", "name"),
    [
        (object(), "object"),
        (b"bytes", "bytes"),
        (1j, "complex"),
        ({1, 2}, "set"),
        (datetime.date(2024, 1, 1), "datetime.date"),
        (np.array([1, 2]), "numpy.ndarray"),
        (np.complex128(1), "numpy.complex128"),
        (Path("x"), "PosixPath" if os.name != "nt" else "WindowsPath"),
    ],
)
def test_other_types_are_refused_with_path_and_type(value: object, name: str) -> None:
    with pytest.raises(TypeError, match=rf"^a\.b\[1\]: cannot write a value of type \S*{name} "):
        dumps({"a": {"b": [0, value]}})


def test_non_string_keys_are_refused() -> None:
    with pytest.raises(
        TypeError, match=r"^<top level>: key 1 is of type int; TOML keys must be str"
    ):
        dumps({1: 2})  # type: ignore[dict-item]
    with pytest.raises(TypeError, match=r"^a\.b: key \('x',\) is of type tuple"):
        dumps({"a": {"b": {("x",): 1}}})
    with pytest.raises(TypeError, match=r"^l\[0\]: key None is of type NoneType"):
        dumps({"l": [{None: 1}]})


def test_other_refusals() -> None:
    with pytest.raises(TypeError, match="a TOML document is a mapping, not list"):
        dumps([1])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^s: string contains a lone surrogate"):
        dumps({"s": "\ud800"})
    with pytest.raises(ValueError, match=r"lone surrogate"):
        dumps({"k\udfff": 1})
    with pytest.raises(ValueError, match=r"header: '\\r' cannot appear in a TOML comment"):
        dumps({}, header="a\rb")
    with pytest.raises(ValueError, match=r"header: '\\x00'"):
        dumps({}, header="\x00")
    cyclic: dict[str, Any] = {"a": {}}
    cyclic["a"]["b"] = cyclic
    with pytest.raises(ValueError, match=r"^a\.b: circular reference"):
        dumps(cyclic)
    loop: list[Any] = [1]
    loop.append(loop)
    with pytest.raises(ValueError, match=r"^x\[1\]: circular reference"):
        dumps({"x": loop})


def test_shared_values_are_not_cycles() -> None:
    shared = {"k": [1]}
    assert loads(dumps({"a": shared, "b": shared, "c": [shared, shared]})) == {
        "a": shared,
        "b": shared,
        "c": [shared, shared],
    }


def test_other_mappings_are_accepted() -> None:
    class Frozen(Mapping[str, Any]):
        def __init__(self, **kw: Any) -> None:
            self._d = kw

        def __getitem__(self, k: str) -> Any:
            return self._d[k]

        def __iter__(self) -> Any:
            return iter(self._d)

        def __len__(self) -> int:
            return len(self._d)

    assert loads(dumps(Frozen(a=Frozen(b=1), c=[Frozen(d=2)]))) == {"a": {"b": 1}, "c": [{"d": 2}]}


# -- reading -------------------------------------------------------------------------------------


def test_loads_reports_line_and_column() -> None:
    with pytest.raises(TomlError, match=r"^invalid TOML: .*line 3, column 5") as info:
        loads("a = 1\n\nb = \n")
    assert isinstance(info.value, ValueError)
    assert (info.value.path, info.value.lineno, info.value.colno) == (None, 3, 5)


def test_load_bad_syntax_names_file_and_line(tmp_path: Path) -> None:
    p = tmp_path / "exp.toml"
    p.write_text('name = "asf"\n[methods]\nwindow = = 3\n', encoding="utf-8")
    with pytest.raises(TomlError, match=rf"^{p}: invalid TOML: .*line 3") as info:
        load(p)
    assert info.value.path == str(p) and info.value.lineno == 3


def test_load_reads_what_dump_wrote(tmp_path: Path) -> None:
    doc = {"seed": 7, "methods": {"asf": {"w": [1.5, -0.0]}}, "runs": [{"a": "é"}]}
    p = dump(doc, tmp_path / "exp.toml", header="written by a test")
    assert p == tmp_path / "exp.toml"
    assert p.read_text(encoding="utf-8") == dumps(doc, header="written by a test")
    assert_same(load(p), doc)
    assert_same(load(str(p)), doc)


def test_load_missing_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        load(tmp_path / "missing.toml")


def test_load_refuses_a_directory(tmp_path: Path) -> None:
    with pytest.raises(TomlError, match=rf"^{tmp_path}: not a regular file \(a directory\)"):
        load(tmp_path)


def _load_in_thread(path: Path) -> BaseException | None:
    """``load(path)``'s exception, from a thread, so that a blocking open fails the test."""
    caught: list[BaseException] = []

    def target() -> None:
        try:
            load(path)
        except BaseException as exc:
            caught.append(exc)

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(timeout=10)
    if thread.is_alive():
        # Release the reader blocked in open() (a writer end), then fail.
        fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
        os.close(fd)
        thread.join(timeout=10)
        pytest.fail(f"load({path}) blocked")
    return caught[0] if caught else None


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_load_refuses_a_fifo_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    exc = _load_in_thread(fifo)
    assert isinstance(exc, TomlError)
    assert str(exc) == f"{fifo}: not a regular file (a FIFO (named pipe)); cannot read it as TOML"


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero")
def test_load_refuses_a_device() -> None:
    with pytest.raises(TomlError, match=r"^/dev/zero: not a regular file \(a character device\)"):
        load("/dev/zero")


def test_load_follows_symlinks_to_regular_files(tmp_path: Path) -> None:
    target = dump({"a": 1}, tmp_path / "real.toml")
    link = tmp_path / "link.toml"
    try:
        link.symlink_to(target)
    except OSError:
        pytest.skip("no symbolic links here")
    assert load(link) == {"a": 1}


def test_load_size_limit(tmp_path: Path) -> None:
    p = tmp_path / "big.toml"
    p.write_bytes(b"#" * MAX_BYTES)  # exactly the limit: accepted
    assert load(p) == {}
    p.write_bytes(b"#" * (MAX_BYTES + 1))
    with pytest.raises(
        TomlError, match=rf"^{p}: file is {MAX_BYTES + 1} bytes, larger than the limit of 1048576"
    ):
        load(p)
    p.write_bytes(b"a = 1\n")
    with pytest.raises(TomlError, match="file is 6 bytes, larger than the limit of 5 bytes"):
        load(p, max_bytes=5)
    assert load(p, max_bytes=6) == {"a": 1}


def test_load_reads_at_most_the_limit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # A file that grows between the size check and the read is still cut at limit + 1 bytes.
    p = tmp_path / "growing.toml"
    p.write_bytes(b"#" * 10)
    monkeypatch.setattr(tomlio, "_check_stat", lambda st, name, max_bytes: None)
    with pytest.raises(TomlError, match=r"larger than the limit of 5 bytes \(it grew"):
        load(p, max_bytes=5)


def test_load_refuses_non_utf8(tmp_path: Path) -> None:
    p = tmp_path / "latin1.toml"
    p.write_bytes('a = 1\nname = "caf\xe9"\n'.encode("latin-1"))
    with pytest.raises(TomlError, match=rf"^{p}: not UTF-8 text: byte 0xe9 .*\(line 2\)") as info:
        load(p)
    assert info.value.lineno == 2


# -- atomic writing ------------------------------------------------------------------------------


def _names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_dump_refused_document_writes_nothing(tmp_path: Path) -> None:
    target = tmp_path / "exp.toml"
    with pytest.raises(ValueError, match="None"):
        dump({"a": None}, target)
    assert _names(tmp_path) == []
    dump({"a": 1}, target)
    with pytest.raises(TypeError):
        dump({"a": object()}, target)
    assert _names(tmp_path) == ["exp.toml"]
    assert load(target) == {"a": 1}


@pytest.mark.parametrize("failing", ["replace", "fsync"])
def test_dump_failure_leaves_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, failing: str
) -> None:
    target = dump({"old": True}, tmp_path / "exp.toml")

    def boom(*args: object) -> None:
        raise OSError("disk on fire")

    monkeypatch.setattr(os, failing, boom)
    with pytest.raises(OSError, match="disk on fire"):
        dump({"new": True}, target)
    monkeypatch.undo()
    assert _names(tmp_path) == ["exp.toml"]
    assert load(target) == {"old": True}


def test_dump_replaces_an_existing_file(tmp_path: Path) -> None:
    target = tmp_path / "exp.toml"
    target.write_text("stale = 1\n", encoding="utf-8")
    dump({"fresh": 2}, str(target))
    assert load(target) == {"fresh": 2}
    assert _names(tmp_path) == ["exp.toml"]
