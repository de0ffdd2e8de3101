"""Target 2: library constructors with hostile arguments.

Each constructor gets arguments drawn from small, negative and huge integers (up to 10**30),
special floats (nan, inf, -0.0), bools, numeric strings, None, lists, numpy scalars and arrays.
It returns, or refuses with ValueError / TypeError. A MemoryError (with ``ASF_FUZZ_LIMIT_MEMORY=1``
the process is capped at 2 GB), any other exception or a hang is a defect.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from functools import cache
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from asf.detectors import DeltaQDetector, PerStateDeltaQDetector
from asf.envs import GridWorld, paper_world
from asf.experiments import RunSpec, available_methods, make_agents
from asf.exploration import EpsilonGreedy
from asf.learners.qlambda import QLambda
from asf.qtable import DenseTable, LazyTable
from asf.strategies import (
    AgentwiseFocus,
    FullStateFocus,
    OneLeapFocus,
    RegionFocus,
    SingleAgentFocus,
)
from tests.fuzz._harness import FUZZ, Target, report

DOCUMENTED = (ValueError, TypeError)
TABLES = Target("constructors: DenseTable/LazyTable")
LEARNER = Target("constructors: QLambda")
FOCI = Target("constructors: focus classes")
DETECTORS = Target("constructors: detectors, EpsilonGreedy")
RUNSPEC = Target("constructors: RunSpec")
AGENTS = Target("constructors: make_agents")
TARGETS = [TABLES, LEARNER, FOCI, DETECTORS, RUNSPEC, AGENTS]


@pytest.fixture(scope="module", autouse=True)
def _report() -> Iterator[None]:
    yield
    report(TARGETS)


small_ints = st.integers(-3, 12)
huge_ints = st.sampled_from(
    [2**31, 2**32, 2**53 + 1, 2**62, 2**63 - 1, 2**63, 2**64, 10**9, 10**12, 10**18, 10**30]
).flatmap(lambda n: st.sampled_from([n, -n, n - 1]))
ints = st.one_of(small_ints, st.integers(-(10**30), 10**30), huge_ints)
floats = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, -0.0, 0.0, 1.0, 0.5, 1e-300, 1e308, 5e-324]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-2, 2),
)
numpy_values = st.one_of(
    st.sampled_from(
        [np.int64(5), np.int32(-1), np.uint8(255), np.float64("nan"), np.float32(0.3), np.bool_(1)]
    ),
    st.sampled_from([np.array(3), np.array([1, 2]), np.zeros((2, 2)), np.array([]), np.array("x")]),
    st.sampled_from([np.int64(2**62), np.uint64(2**64 - 1), np.float64(1e30)]),
)
strings = st.one_of(
    st.sampled_from(["55", "1", "0.3", "nan", "inf", "", "none", "None", "-1", "1e9", " 2"]),
    st.text(max_size=8),
)
plausible = st.one_of(st.integers(1, 64), st.floats(0, 1), st.sampled_from([True, False, 0.5]))
scalars = st.one_of(ints, floats, st.booleans(), strings, st.none(), numpy_values)
values = st.one_of(
    plausible,
    scalars,
    st.lists(st.one_of(small_ints, ints, floats, strings, st.none()), max_size=5),
    st.tuples(small_ints, small_ints),
    st.dictionaries(st.text(max_size=3), small_ints, max_size=2),
    st.builds(object),
)


def _sizes() -> st.SearchStrategy[Any]:
    """Local-state counts: mostly plausible lists, some huge, some of the wrong type."""
    return st.one_of(
        st.lists(st.integers(1, 30), min_size=1, max_size=4),
        st.lists(st.integers(1, 30), min_size=2, max_size=4),
        st.lists(st.one_of(small_ints, huge_ints, st.integers(1, 10**7)), max_size=5),
        st.lists(scalars, max_size=4),
        values,
    )


@FUZZ
@given(
    cls=st.sampled_from([DenseTable, LazyTable]),
    n_keys=st.one_of(values, st.integers(1, 10**8)),
    n_actions=st.one_of(values, st.integers(1, 10)),
    initial=st.one_of(st.just(0.0), values),
)
def _fuzz_tables(cls: type, n_keys: Any, n_actions: Any, initial: Any) -> None:
    TABLES.classify(
        lambda: cls(n_keys, n_actions, initial),
        DOCUMENTED,
        (cls.__name__, n_keys, n_actions, initial),
    )


QLAMBDA_KW = [
    "alpha", "gamma", "lam", "trace", "watkins", "trace_cutoff", "initial", "storage",
    "record_by_state", "bogus",
]  # fmt: skip


@FUZZ
@given(
    n_keys=st.one_of(values, st.integers(1, 10**8)),
    n_actions=st.one_of(values, st.integers(1, 10)),
    kw=st.dictionaries(st.sampled_from(QLAMBDA_KW), values, max_size=4),
)
def _fuzz_qlambda(n_keys: Any, n_actions: Any, kw: dict[str, Any]) -> None:
    LEARNER.classify(lambda: QLambda(n_keys, n_actions, **kw), DOCUMENTED, (n_keys, n_actions, kw))


FOCUS_CLASSES = [SingleAgentFocus, FullStateFocus, OneLeapFocus, RegionFocus, AgentwiseFocus]


@FUZZ
@given(
    cls=st.sampled_from(FOCUS_CLASSES),
    agent=st.one_of(st.integers(0, 3), values),
    sizes=_sizes(),
)
def _fuzz_foci(cls: type, agent: Any, sizes: Any) -> None:
    FOCI.classify(lambda: cls(agent, sizes), DOCUMENTED, (cls.__name__, agent, sizes))


def _fields(cls: type) -> list[str]:
    import attrs

    return [f.name for f in attrs.fields(cls)] + ["bogus"]


DETECTOR_CLASSES = [DeltaQDetector, PerStateDeltaQDetector, EpsilonGreedy]


@FUZZ
@given(
    cls=st.sampled_from(DETECTOR_CLASSES),
    data=st.data(),
)
def _fuzz_detectors(cls: type, data: st.DataObject) -> None:
    kw = data.draw(
        st.dictionaries(
            st.sampled_from(_fields(cls)),
            st.one_of(values, st.integers(1, 10**9), st.sampled_from(["paper", "robust", "x"])),
            max_size=4,
        ),
        label="kw",
    )
    DETECTORS.classify(lambda: cls(**kw), DOCUMENTED, (cls.__name__, kw))


RUNSPEC_SAFE_FACTORIES = [
    "tests.cli_envs:corridor", "tests.cli_envs:nothing", "no_such_module_xyz:f", "asf", ":",
    "asf.envs:GridWorld", "",
]  # fmt: skip
METHOD_NAMES = [
    *sorted(available_methods()), "", "ASF", "nope", "x" * 300, "asf:nothing",
    "tests.cli_envs:user_method", "no_such_module_xyz:m", "asf.envs:GridWorld", ":",
]  # fmt: skip


def _param_names() -> list[str]:
    names: set[str] = set()
    for method, _ in available_methods().values():
        names |= {p.name for p in method.parameters()}
    return [*sorted(names), "bogus", "n_keys", ""]


def _params() -> st.SearchStrategy[dict[str, Any]]:
    return st.dictionaries(
        st.sampled_from(_param_names()),
        st.one_of(
            plausible, values, st.integers(1, 10**9), st.sampled_from(["paper", "robust", "none"])
        ),
        max_size=5,
    )


@st.composite
def runspec_kwargs(draw: st.DrawFn) -> dict[str, Any]:
    kw: dict[str, Any] = {}
    where = draw(st.sampled_from(["world", "layout", "env_factory", "none", "two"]))
    if where in ("world", "two"):
        kw["world"] = draw(st.one_of(st.sampled_from(["a", "b", "c", "A", "", "zz"]), values))
    if where in ("layout", "two"):
        kw["layout"] = draw(st.one_of(st.sampled_from(["0a\n1b", "0.a", "#"]), values))
    if where == "env_factory":
        kw["env_factory"] = draw(st.one_of(st.sampled_from(RUNSPEC_SAFE_FACTORIES), scalars))
    keys = ["n_runs", "n_trials", "seed", "max_steps", "greedy_cap", "storage", "record_signals",
            "layout_file", "env_kwargs", "params", "bogus"]  # fmt: skip
    extra = draw(st.dictionaries(st.sampled_from(keys), values, max_size=4))
    if draw(st.booleans()):
        extra["params"] = draw(_params())
    kw.update(extra)
    if draw(st.booleans()):
        kw["method"] = draw(st.one_of(st.sampled_from(METHOD_NAMES), values))
    return kw


@FUZZ
@given(kw=runspec_kwargs())
def _fuzz_runspec(kw: dict[str, Any]) -> None:
    RUNSPEC.classify(lambda: RunSpec(**kw), DOCUMENTED, kw)


@cache
def _envs() -> tuple[Any, ...]:
    return (paper_world("b"), paper_world("a"), GridWorld("0.a\n1.b"), GridWorld("0a"))


@FUZZ
@given(
    env=st.integers(0, 3),
    method=st.sampled_from(METHOD_NAMES),
    params=st.one_of(_params(), st.none(), values),
    storage=st.sampled_from(["dense", "lazy", "dense", "x", None]),
)
def _fuzz_agents(env: int, method: str, params: Any, storage: Any) -> None:
    AGENTS.classify(
        lambda: make_agents(_envs()[env], method, params, storage=storage),
        DOCUMENTED,
        (
            ["paper_world('b')", "paper_world('a')", "'0.a\\n1.b'", "'0a'"][env],
            method,
            params,
            storage,
        ),
    )


def test_q_tables() -> None:
    _fuzz_tables()
    TABLES.assert_no_defects()


def test_qlambda() -> None:
    _fuzz_qlambda()
    LEARNER.assert_no_defects()


def test_foci() -> None:
    _fuzz_foci()
    FOCI.assert_no_defects()


def test_detectors_and_exploration() -> None:
    _fuzz_detectors()
    DETECTORS.assert_no_defects()


def test_runspec() -> None:
    _fuzz_runspec()
    RUNSPEC.assert_no_defects()


def test_make_agents() -> None:
    _fuzz_agents()
    AGENTS.assert_no_defects()
