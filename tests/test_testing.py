"""The conformance suite itself: every built-in passes it, and broken parts fail it clearly."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt
import pytest

from asf import Verdict
from asf.detectors import (
    CQDetector,
    DeltaQDetector,
    NeverDetector,
    PerStateDeltaQDetector,
)
from asf.learners import QLambda
from asf.qtable import Refinement
from asf.stats import UpdateStats
from asf.strategies import (
    AgentwiseFocus,
    ContractingFocus,
    FullStateFocus,
    OneLeapFocus,
    RegionFocus,
    SingleAgentFocus,
)
from asf.strategies.base import StateFocus
from asf.strategies.component import MapRefinement
from asf.testing import (
    DEFAULT_SIZES,
    ConformanceError,
    check_detector,
    check_focus_strategy,
    check_learner,
    detector_checks,
    focus_checks,
    learner_checks,
)

FOCI: dict[str, Callable[..., object]] = {
    "single": SingleAgentFocus,
    "full": FullStateFocus,
    "one-leap": OneLeapFocus,
    "region": RegionFocus,
    "agentwise": AgentwiseFocus,
    "contracting": lambda a, s: ContractingFocus(OneLeapFocus(a, s), min_visits=1),
}
DETECTORS: dict[str, Callable[[], object]] = {
    "never": NeverDetector,
    "delta-q-robust": lambda: DeltaQDetector(w=64, sigma=8),
    "delta-q-paper": lambda: DeltaQDetector(w=64, sigma=8, variant="paper"),
    "per-state": lambda: PerStateDeltaQDetector(w=32, sigma=8),
    "cq": lambda: CQDetector(),
}
LEARNERS: dict[str, dict[str, object]] = {
    "replacing-watkins": {},
    "accumulating": {"trace": "accumulating"},
    "naive": {"watkins": False},
    "lazy": {"storage": "lazy"},
    "one-step": {"lam": 0.0},
    "visits": {"count_visits": True},
}


@pytest.mark.parametrize("check", focus_checks(), ids=lambda c: c.__name__)
@pytest.mark.parametrize("name", list(FOCI))
def test_every_built_in_focus_passes(name: str, check: Callable[..., None]) -> None:
    check(FOCI[name])


@pytest.mark.parametrize("check", detector_checks(), ids=lambda c: c.__name__)
@pytest.mark.parametrize("name", list(DETECTORS))
def test_every_built_in_detector_passes(name: str, check: Callable[..., None]) -> None:
    check(DETECTORS[name])


@pytest.mark.parametrize("check", learner_checks(), ids=lambda c: c.__name__)
@pytest.mark.parametrize("name", list(LEARNERS))
def test_every_learner_configuration_passes(name: str, check: Callable[..., None]) -> None:
    kwargs = LEARNERS[name]
    check(lambda n_keys, n_actions: QLambda(n_keys, n_actions, **kwargs))


class _ResetRefinement(MapRefinement):
    """Claims every new key refines key 0: the table then copies one row everywhere."""

    def parent(self, key: int) -> int:
        return 0

    def parents(self) -> npt.NDArray[np.int64]:
        return np.zeros(self.n_keys_after, dtype=np.int64)


class ResettingFocus(OneLeapFocus):
    """Deliberately broken: its expansion does not keep the learned values."""

    def expand(self, verdict: Verdict) -> Refinement | None:
        r = super().expand(verdict)
        return None if r is None else _ResetRefinement(r.old, r.new)  # type: ignore[attr-defined]


def test_a_strategy_that_resets_values_fails_and_says_which_invariant_broke() -> None:
    with pytest.raises(ConformanceError, match=r"\[check_focus_refinement\] refinement invariant"):
        check_focus_strategy(ResettingFocus)
    with pytest.raises(ConformanceError, match=r"values changed by an expansion"):
        focus_checks()[2](ResettingFocus)


class KeyOutOfRange(OneLeapFocus):
    def key(self, joint):  # type: ignore[no-untyped-def]
        return super().key(joint) + self.n_keys


def test_keys_outside_the_key_space_are_reported() -> None:
    with pytest.raises(ConformanceError, match=r"outside range\(n_keys"):
        check_focus_strategy(KeyOutOfRange)


class ForgetfulDetector(DeltaQDetector):
    """Deliberately broken: reset() does not forget the window."""

    def reset(self) -> None:
        if not hasattr(self, "_window"):
            super().reset()


def test_a_detector_whose_reset_forgets_nothing_fails() -> None:
    with pytest.raises(ConformanceError, match=r"\[check_detector_reset\]"):
        check_detector(lambda: ForgetfulDetector(w=32, sigma=4, variant="paper"))


class LyingLearner(QLambda):
    def update(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        stats = super().update(*args, **kwargs)
        return UpdateStats(stats.abs_change, stats.n_changed + 1)


def test_a_learner_with_wrong_statistics_fails() -> None:
    with pytest.raises(ConformanceError, match=r"\[check_learner_statistics\] update 0"):
        check_learner(lambda n, a: LyingLearner(n, a))


# -- the focus checks on the user's own sizes ----------------------------------------------------

GRID = (25, 25)  # a 5x5 world with two agents
WORLDS = [(25, 25), (12, 12, 12)]
#: The focus checks that go through every agent of a world; the others use agent 0.
EVERY_AGENT = {
    "check_focus_keys",
    "check_focus_refinement",
    "check_focus_value_preservation",
    "check_focus_contraction",
}


class GridOnlyFocus(OneLeapFocus):
    """A grid-aware focus: it only works on the joint space of a 5x5 world with two agents."""

    def __init__(self, agent: int, sizes: Sequence[int]) -> None:
        if tuple(sizes) != GRID:
            raise ValueError(f"GridOnlyFocus needs sizes {GRID}, got {tuple(sizes)}")
        super().__init__(agent, sizes)


def test_a_grid_aware_focus_passes_on_its_own_sizes_and_cannot_be_built_on_others() -> None:
    check_focus_strategy(GridOnlyFocus, sizes=GRID)
    check_focus_strategy(GridOnlyFocus, sizes=list(GRID), seed=3)
    check_focus_strategy(GridOnlyFocus, sizes=[GRID])
    with pytest.raises(ValueError, match="GridOnlyFocus needs sizes"):
        check_focus_strategy(GridOnlyFocus)


@pytest.mark.parametrize("check", focus_checks(), ids=lambda c: c.__name__)
def test_every_focus_check_uses_the_given_sizes(check: Callable[..., None]) -> None:
    check(GridOnlyFocus, sizes=GRID)
    with pytest.raises(ValueError, match="GridOnlyFocus needs sizes"):
        check(GridOnlyFocus)


def _recording(calls: list[tuple[int, tuple[int, ...]]]) -> Callable[..., StateFocus]:
    """A contracting one-leap factory (so every check builds foci) that records its calls."""

    def factory(agent: int, sizes: Sequence[int]) -> StateFocus:
        calls.append((agent, tuple(sizes)))
        return ContractingFocus(OneLeapFocus(agent, sizes), min_visits=1)

    return factory


@pytest.mark.parametrize("check", focus_checks(), ids=lambda c: c.__name__)
@pytest.mark.parametrize("worlds", [[GRID], [(12, 12, 12)], WORLDS], ids=str)
def test_a_check_builds_foci_on_exactly_the_given_sizes(
    check: Callable[..., None], worlds: list[tuple[int, ...]]
) -> None:
    calls: list[tuple[int, tuple[int, ...]]] = []
    check(_recording(calls), sizes=worlds[0] if len(worlds) == 1 else worlds)
    if check.__name__ in EVERY_AGENT:
        expected = {(agent, w) for w in worlds for agent in range(len(w))}
    else:
        expected = {(0, w) for w in worlds}
    assert set(calls) == expected


def test_check_focus_strategy_passes_the_sizes_to_every_check() -> None:
    calls: list[tuple[int, tuple[int, ...]]] = []
    check_focus_strategy(_recording(calls), sizes=WORLDS)
    assert {sizes for _, sizes in calls} == set(WORLDS)
    assert {agent for agent, sizes in calls if sizes == (12, 12, 12)} == {0, 1, 2}


def test_without_sizes_the_checks_use_their_own() -> None:
    calls: list[tuple[int, tuple[int, ...]]] = []
    check_focus_strategy(_recording(calls))
    assert {sizes for _, sizes in calls} == set(DEFAULT_SIZES)
    assert GRID not in DEFAULT_SIZES


def test_numpy_sizes_are_accepted_and_passed_as_ints() -> None:
    seen: list[tuple[int, ...]] = []

    def factory(agent: int, sizes: Sequence[int]) -> StateFocus:
        seen.append(tuple(sizes))
        assert all(type(s) is int for s in sizes)
        return OneLeapFocus(agent, sizes)

    check_focus_strategy(factory, sizes=np.array(GRID))
    check_focus_strategy(factory, sizes=(np.int64(25), np.int64(25)))
    assert set(seen) == {GRID}


def test_a_broken_focus_still_fails_on_the_given_sizes() -> None:
    with pytest.raises(ConformanceError, match=r"\[check_focus_refinement\] refinement invariant"):
        check_focus_strategy(ResettingFocus, sizes=GRID)
    with pytest.raises(ConformanceError, match=r"values changed by an expansion"):
        focus_checks()[2](ResettingFocus, sizes=(12, 12, 12))
    with pytest.raises(ConformanceError, match=r"outside range\(n_keys"):
        check_focus_strategy(KeyOutOfRange, sizes=WORLDS)


def test_a_broken_focus_fails_on_a_joint_space_too_large_to_enumerate() -> None:
    # 10**6 joint states: the refinement check samples them instead of enumerating.
    with pytest.raises(ConformanceError, match=r"\[check_focus_refinement\] refinement invariant"):
        check_focus_strategy(ResettingFocus, sizes=(100, 100, 100))


class WrongOnLargeCells(OneLeapFocus):
    """Broken only where the own state is 20 or more, which the suite's own sizes never reach."""

    def local_state(self, key: int) -> int:
        own = super().local_state(key)
        return own if own < 20 else 0


def test_a_focus_broken_only_on_large_worlds_is_caught_with_their_sizes() -> None:
    check_focus_strategy(WrongOnLargeCells)  # the generated sizes miss the bug
    with pytest.raises(ConformanceError, match=r"\[check_focus_keys\] local_state"):
        check_focus_strategy(WrongOnLargeCells, sizes=GRID)


def _never_called(agent: int, sizes: Sequence[int]) -> StateFocus:
    raise AssertionError("bad sizes must be rejected before any focus is built")


BAD_SIZES: dict[str, tuple[object, type[Exception], str]] = {
    "int": (25, TypeError, r"sizes must be a sequence .* got 25 \(int\)"),
    "str": ("25", TypeError, r"sizes must be a sequence .* got '25' \(str\)"),
    "set": ({25, 26}, TypeError, r"got \{25, 26\} \(set\)"),
    "bool": ((25, True), TypeError, r"sizes\[1\] must be an int .* got True \(bool\)"),
    "float": ((25, 2.0), TypeError, r"sizes\[1\] must be an int .* got 2\.0 \(float\)"),
    "zero": ((25, 0), ValueError, r"sizes\[1\] must be a state size >= 1, got 0"),
    "negative": ((-1, 25), ValueError, r"sizes\[0\] must be a state size >= 1, got -1"),
    "one component": ((25,), ValueError, r"sizes must have at least 2 components.* got 1"),
    "empty": ((), ValueError, r"sizes must be .* got an empty tuple"),
    "no worlds": ([], ValueError, r"sizes must be .* got an empty list"),
    "mixed": ([GRID, 4], TypeError, r"sizes\[0\] must be an int .* got \(25, 25\) \(tuple\)"),
    "short world": ([GRID, (3,)], ValueError, r"sizes\[1\] must have at least 2 components"),
    "bad world": ([GRID, (0, 3)], ValueError, r"sizes\[1\]\[0\] must be a state size >= 1"),
    "bool in world": ([GRID, (3, False)], TypeError, r"sizes\[1\]\[1\] must be an int"),
}


@pytest.mark.parametrize("check", [check_focus_strategy, *focus_checks()], ids=lambda c: c.__name__)
@pytest.mark.parametrize("name", list(BAD_SIZES))
def test_bad_sizes_are_rejected_clearly(name: str, check: Callable[..., None]) -> None:
    sizes, error, pattern = BAD_SIZES[name]
    with pytest.raises(error, match=pattern) as info:
        check(_never_called, sizes=sizes)
    assert "ints >= 1, at least 2 components" in str(info.value)  # what is allowed
