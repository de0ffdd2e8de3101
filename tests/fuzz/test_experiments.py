"""Target 4: experiment TOML files through ``load_experiment``.

Documents of the right shape with hostile values (every field of an experiment, any TOML value,
layout paths to special files), and random TOML text (and random bytes). ``load_experiment``
returns an Experiment or raises ExperimentError / OSError; nothing else.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from asf.experiments import Experiment, ExperimentError, available_methods, load_experiment
from tests.fuzz._harness import FUZZ, Target, report

TOML = Target("experiment files: load_experiment")
DOCUMENTED = (ExperimentError, OSError)


@pytest.fixture(scope="module", autouse=True)
def _report() -> Iterator[None]:
    yield
    report([TOML])


@pytest.fixture(scope="module")
def place() -> Iterator[Path]:
    """A folder with the special files layout paths can name."""
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        os.mkfifo(root / "fifo")
        (root / "dir").mkdir()
        (root / "dangling").symlink_to(root / "missing")
        (root / "ok.txt").write_text("0.a\n1.b\n")
        (root / "bad.txt").write_bytes(b"\xff\xfe0a")
        (root / "unreachable.txt").write_text("0#a\n")
        yield root


def toml_str(s: str) -> str:
    out = []
    for ch in s:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F or 0xD800 <= ord(ch) <= 0xDFFF:
            out.append(f"\\u{ord(ch):04x}" if ord(ch) < 0x10000 else "?")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return toml_str(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_str(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


leaf = st.one_of(
    st.integers(-3, 200),
    st.integers(-(2**63), 2**63 - 1),
    st.sampled_from([2**62, 2**63 - 1, -(2**63), 10**12, 0, 1]),
    st.floats(allow_nan=True),
    st.booleans(),
    st.text(max_size=10),
    st.sampled_from(["none", "paper", "robust", "dense", "lazy", "55", ""]),
)
tvalue = st.recursive(
    leaf,
    lambda inner: st.one_of(
        st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=4), inner, max_size=3)
    ),
    max_leaves=6,
)
METHODS = sorted(available_methods())
PARAM_NAMES = sorted(
    {p.name for m, _ in available_methods().values() for p in m.parameters()} | {"bogus"}
)
RUN_KEYS = ["runs", "trials", "seed", "max_steps", "greedy_cap", "storage", "record_signals"]
# fmt: off
LAYOUTS = ["fifo", "dir", "dangling", "ok.txt", "bad.txt", "unreachable.txt", "missing",
           "/dev/zero", "/dev/null", "/proc/self/mem", "/dev/urandom", "", ".", "../" * 40]
FACTORIES = ["tests.cli_envs:corridor", "tests.cli_envs:nothing", "no_such_module_xyz:f", ":",
             "asf.envs:GridWorld", "asf"]
# fmt: on


@st.composite
def documents(draw: st.DrawFn) -> str:
    lines = []
    extra = ["asf_version", "bogus"] if draw(st.integers(0, 4)) == 0 else []
    for key in draw(st.lists(st.sampled_from(RUN_KEYS + extra), unique=True)):
        good = {"runs": st.integers(1, 3), "trials": st.integers(1, 5), "storage": st.just("lazy")}
        hostile = draw(st.integers(0, 2)) == 0
        v = draw(st.one_of(leaf, tvalue) if hostile else good.get(key, leaf))
        lines.append(f"{key} = {toml_value(v)}")
    kind = draw(
        st.sampled_from(
            ["world", "world", "layout", "grid", "grid", "factory", "two", "none", "scalar"]
        )
    )
    if kind == "scalar":
        lines.append(f"env = {toml_value(draw(leaf))}")
    else:
        lines.append("[env]")
        if kind in ("world", "two"):
            w = draw(st.sampled_from(["a", "b", "c", "x"]) if draw(st.booleans()) else leaf)
            lines.append(f"world = {toml_value(w)}")
        if kind in ("layout", "two"):
            lines.append(f"layout = {toml_value(draw(st.one_of(st.sampled_from(LAYOUTS), leaf)))}")
        if kind == "grid":
            g = draw(
                st.sampled_from(["0.a\n1.b", "0a", "0#a", ""])
                if draw(st.booleans())
                else st.text(max_size=20)
            )
            lines.append(f"grid = {toml_value(g)}")
        if kind == "factory":
            lines.append(f"factory = {toml_value(draw(st.sampled_from(FACTORIES)))}")
            if draw(st.booleans()):
                kwargs = draw(st.dictionaries(st.text(max_size=4), leaf, max_size=2))
                lines.append(f"kwargs = {toml_value(kwargs)}")
        if draw(st.integers(0, 4)) == 0:
            key = draw(st.sampled_from(["kwargs", "layout_file", "x"]))
            lines.append(f"{key} = {toml_value(draw(tvalue))}")
    names = st.sampled_from([*METHODS, "nope", "x" * 100, "asf:nothing"])
    for name in draw(
        st.lists(names, min_size=draw(st.sampled_from([0, 1, 1, 1])), max_size=3, unique=True)
    ):
        lines.append(f"[methods.{toml_str(name)}]")
        params = draw(
            st.dictionaries(st.sampled_from(PARAM_NAMES), st.one_of(leaf, tvalue), max_size=3)
            if draw(st.booleans())
            else st.just({})
        )
        lines += [f"{k} = {toml_value(v)}" for k, v in params.items()]
    if draw(st.integers(0, 5)) == 0:
        lines.insert(draw(st.integers(0, len(lines))), draw(st.text(max_size=20)))
    return "\n".join(lines) + "\n"


@st.composite
def near_valid_documents(draw: st.DrawFn) -> str:
    """A valid experiment, at most one parameter with a plausible or hostile value."""
    lines = [f"runs = {draw(st.integers(1, 3))}", f"trials = {draw(st.integers(1, 5))}"]
    lines.append(draw(st.sampled_from(['storage = "lazy"', 'storage = "dense"', "seed = 7", ""])))
    lines.append("[env]")
    lines.append(
        draw(
            st.sampled_from(
                ['world = "b"', 'world = "a"', 'grid = "0.a\n1.b"', 'layout = "ok.txt"']
            )
        )
    )
    lines.append(f"[methods.{toml_str(draw(st.sampled_from(METHODS)))}]")
    if draw(st.booleans()):
        value = draw(
            st.one_of(
                st.integers(1, 256), st.floats(0, 1), st.sampled_from(["paper", "robust"]), leaf
            )
        )
        lines.append(f"{draw(st.sampled_from(PARAM_NAMES))} = {toml_value(value)}")
    return "\n".join(lines) + "\n"


random_toml = st.one_of(
    st.text(st.sampled_from("[]{}=\"'.,=#\n abc123-_+:\\"), max_size=80),
    st.text(max_size=60),
    st.dictionaries(st.text(max_size=5), tvalue, max_size=4).map(
        lambda d: "".join(f"{toml_str(k)} = {toml_value(v)}\n" for k, v in d.items())
    ),
)


@FUZZ
@given(doc=st.one_of(documents(), near_valid_documents(), random_toml, st.binary(max_size=40)))
def _fuzz_files(place: Path, doc: str | bytes) -> None:
    path = place / "experiment.toml"
    if isinstance(doc, bytes):
        path.write_bytes(doc)
    else:
        path.write_text(doc, encoding="utf-8", errors="surrogatepass")

    def check(result: Any) -> str | None:
        if not isinstance(result, Experiment):
            return f"returned {type(result).__name__}, not an Experiment"
        return None

    TOML.classify(lambda: load_experiment(path), DOCUMENTED, doc, check)


def test_experiment_files(place: Path) -> None:
    _fuzz_files(place)
    TOML.assert_no_defects()
