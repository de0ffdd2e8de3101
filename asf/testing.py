"""Conformance checks for your own focus strategies, detectors and learners.

The framework's promise is that *any* focus strategy keeps the learned values when it expands.
These checks turn that promise, and the other contracts of the three interfaces, into something you
can run on your own subclass from your own pytest, in the spirit of scikit-learn's
``check_estimator``::

    from asf.testing import check_focus_strategy

    def test_my_focus():
        check_focus_strategy(lambda agent, sizes: MyFocus(agent, sizes))

or one test per named check::

    import pytest
    from asf.testing import focus_checks

    @pytest.mark.parametrize("check", focus_checks(), ids=lambda c: c.__name__)
    def test_my_focus(check):
        check(lambda agent, sizes: MyFocus(agent, sizes))

A focus written for one world (say, one whose constructor needs the state sizes of a particular
grid) is checked on that world by passing its sizes; every check then builds its foci on exactly
those::

    check_focus_strategy(lambda agent, sizes: MyFocus(agent, sizes), sizes=env.state_sizes)

A failing check raises :class:`ConformanceError` (an ``AssertionError``) whose message names the
check, the invariant that broke and a concrete counterexample. The checks draw their random cases
from one seeded :class:`numpy.random.Generator`, so a failure reproduces exactly.

Factories
---------
focus factory
    ``factory(agent, sizes) -> StateFocus``: a fresh focus of agent ``agent`` over components with
    ``sizes`` local states. ``sizes`` is one of :data:`DEFAULT_SIZES`, or one of the worlds passed
    as the checks' ``sizes`` argument.
detector factory
    ``factory() -> ConvergenceDetector``: a fresh detector.
learner factory
    ``factory(n_keys, n_actions) -> TabularLearner``: a fresh learner over a dense table.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Iterator, Sequence
from typing import NoReturn

import numpy as np

from asf.detectors.base import ConvergenceDetector
from asf.learners.base import TabularLearner
from asf.qtable import DenseTable, LazyTable, QTable, Refinement
from asf.stats import UpdateStats, Verdict
from asf.strategies.base import StateFocus
from asf.strategies.component import FocusMap, MapRefinement

__all__ = [
    "DEFAULT_SIZES",
    "ConformanceError",
    "check_detector",
    "check_focus_strategy",
    "check_learner",
    "detector_checks",
    "focus_checks",
    "learner_checks",
]

FocusFactory = Callable[[int, Sequence[int]], StateFocus]
DetectorFactory = Callable[[], ConvergenceDetector]
LearnerFactory = Callable[[int, int], TabularLearner]
#: The ``sizes`` argument of the focus checks: one world (a state size per component) or several.
WorldSizes = Sequence[int] | Sequence[Sequence[int]]

#: Component sizes the focus checks run on: 2 to 4 components, every one as the own component.
DEFAULT_SIZES: tuple[tuple[int, ...], ...] = ((4, 3), (3, 2, 4), (2, 3, 2, 3), (5, 5))
#: Largest key space on which a dense table is built during the checks.
_DENSE_LIMIT = 200_000
#: Fewest components a world of the focus checks may have: with one, there is nothing besides the
#: agent's own component to focus on, and every expansion check would pass without testing anything.
_MIN_COMPONENTS = 2
#: Joint spaces up to this size are enumerated whole when the keys before an expansion are recorded
#: (every one of :data:`DEFAULT_SIZES` is); larger ones, from a user's ``sizes``, are sampled.
_ENUMERATE_LIMIT = 20_000
#: Joint states sampled from a joint space larger than ``_ENUMERATE_LIMIT``.
_N_SAMPLED = 2_000
_SIZES_ALLOWED = (
    f"a sequence of per-component state sizes (ints >= 1, at least {_MIN_COMPONENTS} components), "
    "or a non-empty sequence of such sequences (several worlds)"
)


class ConformanceError(AssertionError):
    """A conformance check failed; the message names the check and the broken invariant."""


def _fail(check: str, message: str) -> NoReturn:
    raise ConformanceError(f"[{check}] {message}")


def _is(obj: object, cls: type) -> bool:
    """``isinstance`` for values whose declared type a user's subclass may not honour."""
    return isinstance(obj, cls)


def _joints(rng: np.random.Generator, sizes: Sequence[int], n: int) -> Iterator[tuple[int, ...]]:
    """``n`` random joint states, the all-zero and the all-maximal state first."""
    yield tuple(0 for _ in sizes)
    yield tuple(s - 1 for s in sizes)
    for _ in range(max(0, n - 2)):
        yield tuple(int(rng.integers(s)) for s in sizes)


def _verdicts(rng: np.random.Generator, n_own: int) -> Iterator[Verdict]:
    """An endless mix of global and localised verdicts."""
    step = 0
    while True:
        step += 1
        if rng.random() < 0.4:
            yield Verdict(None, step, "conformance: global")
        else:
            k = int(rng.integers(1, n_own + 1))
            states = frozenset(int(x) for x in rng.choice(n_own, size=k, replace=False))
            yield Verdict(states, step, "conformance: localised")


def _is_sequence(obj: object) -> bool:
    return isinstance(obj, Sequence) and not isinstance(obj, str | bytes | bytearray)


def _world(obj: object, name: str) -> tuple[int, ...]:
    """One world of the ``sizes`` argument, checked; ``name`` is how the messages call it."""
    if isinstance(obj, np.ndarray):
        obj = obj.tolist()
    if not _is_sequence(obj):
        raise TypeError(
            f"{name} must be a sequence of ints, got {obj!r} ({type(obj).__name__}); "
            f"sizes must be {_SIZES_ALLOWED}"
        )
    assert isinstance(obj, Sequence)
    out = []
    for i, x in enumerate(obj):
        if isinstance(x, bool) or not isinstance(x, numbers.Integral):
            raise TypeError(
                f"{name}[{i}] must be an int (a state size >= 1), got {x!r} "
                f"({type(x).__name__}); sizes must be {_SIZES_ALLOWED}"
            )
        if x < 1:
            raise ValueError(
                f"{name}[{i}] must be a state size >= 1, got {x!r}; sizes must be {_SIZES_ALLOWED}"
            )
        out.append(int(x))
    if len(out) < _MIN_COMPONENTS:
        raise ValueError(
            f"{name} must have at least {_MIN_COMPONENTS} components (the focus checks need a "
            f"component other than the agent's own), got {len(out)}: {obj!r}; "
            f"sizes must be {_SIZES_ALLOWED}"
        )
    return tuple(out)


def _worlds(sizes: object, default: Sequence[tuple[int, ...]]) -> tuple[tuple[int, ...], ...]:
    """The worlds a focus check runs on: ``default`` if ``sizes`` is None, else ``sizes``, checked.

    ``sizes`` is one world (a sequence of ints) or a sequence of worlds.
    """
    if sizes is None:
        return tuple(default)
    if isinstance(sizes, np.ndarray):
        sizes = sizes.tolist()
    if not _is_sequence(sizes):
        raise TypeError(f"sizes must be {_SIZES_ALLOWED}, got {sizes!r} ({type(sizes).__name__})")
    assert isinstance(sizes, Sequence)
    if len(sizes) == 0:
        raise ValueError(f"sizes must be {_SIZES_ALLOWED}, got an empty {type(sizes).__name__}")
    if all(_is_sequence(w) or isinstance(w, np.ndarray) for w in sizes):
        return tuple(_world(w, f"sizes[{i}]") for i, w in enumerate(sizes))
    return (_world(sizes, "sizes"),)


def _random_table(rng: np.random.Generator, backend: str, n_keys: int, n_actions: int) -> QTable:
    if backend == "dense":
        return DenseTable.from_array(rng.normal(size=(n_keys, n_actions)).round(3))
    table = LazyTable(n_keys, n_actions)
    for k in rng.integers(n_keys, size=min(n_keys, 64)).tolist():
        table.rows[k] = rng.normal(size=n_actions).round(3).tolist()
    return table


# -- focus strategies ---------------------------------------------------------------------------


def check_focus_keys(
    factory: FocusFactory, *, sizes: WorldSizes | None = None, seed: int = 0
) -> None:
    """Keys are Python ints in ``range(n_keys)`` and ``local_state(key(s)) == s[agent]``.

    Checked for every agent of every world.

    Parameters
    ----------
    factory : callable
        ``factory(agent, sizes) -> StateFocus``, see the module docstring.
    sizes : sequence of int, or sequence of sequences of int, optional
        The world to check on (one state size >= 1 per component, at least two components), or
        several worlds. When given, the check builds every focus on exactly these sizes; ``None``
        (the default) checks on :data:`DEFAULT_SIZES`.
    seed : int, optional
        Seed of the random cases.
    """
    worlds = _worlds(sizes, DEFAULT_SIZES)
    rng = np.random.default_rng(seed)
    for sizes in worlds:
        for agent in range(len(sizes)):
            focus = factory(agent, sizes)
            _keys_ok("check_focus_keys", focus, sizes, agent, rng)


def _keys_ok(
    check: str, focus: StateFocus, sizes: Sequence[int], agent: int, rng: np.random.Generator
) -> None:
    n = focus.n_keys
    if not isinstance(n, int) or n < 1:
        _fail(check, f"n_keys must be a positive int, got {n!r}")
    for s in _joints(rng, sizes, 40):
        k = focus.key(s)
        if not isinstance(k, int) or isinstance(k, bool):
            _fail(check, f"key({s}) must be an int, got {k!r} ({type(k).__name__})")
        if not 0 <= k < n:
            _fail(check, f"key({s}) = {k} is outside range(n_keys={n})")
        own = focus.local_state(k)
        if own != s[agent]:
            _fail(check, f"local_state(key({s})) = {own}, but the agent's own state is {s[agent]}")


def check_focus_refinement(
    factory: FocusFactory, *, sizes: WorldSizes | None = None, seed: int = 0, n_expansions: int = 6
) -> None:
    """Over random expansion sequences: ``key(s) == parent(key'(s))`` and sizes are consistent.

    Checked for every agent of every world, on every joint state (on a sample of them in joint
    spaces of more than 20 000 states).

    Parameters
    ----------
    factory : callable
        ``factory(agent, sizes) -> StateFocus``, see the module docstring.
    sizes : sequence of int, or sequence of sequences of int, optional
        The world to check on (one state size >= 1 per component, at least two components), or
        several worlds. When given, the check builds every focus on exactly these sizes; ``None``
        (the default) checks on :data:`DEFAULT_SIZES`.
    seed : int, optional
        Seed of the random cases.
    n_expansions : int, optional
        Number of verdicts given to each focus.
    """
    check = "check_focus_refinement"
    worlds = _worlds(sizes, DEFAULT_SIZES)
    for focus, sizes, agent, before, refinement, rng in _expansions(
        factory, worlds, seed, n_expansions
    ):
        if refinement.n_keys_before != before.n_keys:
            _fail(
                check,
                f"refinement.n_keys_before = {refinement.n_keys_before}, but the focus had "
                f"{before.n_keys} keys before expanding",
            )
        if refinement.n_keys_after != focus.n_keys:
            _fail(
                check,
                f"refinement.n_keys_after = {refinement.n_keys_after}, but the focus has "
                f"{focus.n_keys} keys after expanding",
            )
        _keys_ok(check, focus, sizes, agent, rng)
        seen: dict[int, int] = {}
        for s, old in before.keys.items():
            new = focus.key(s)
            parent = refinement.parent(new)
            if parent != old:
                _fail(
                    check,
                    f"refinement invariant broken for joint state {s}: old key {old}, new key "
                    f"{new}, but parent(new key) = {parent}",
                )
            if seen.setdefault(new, old) != old:
                _fail(check, f"new key {new} stands for joint states with different old keys")
        if refinement.n_keys_after <= _DENSE_LIMIT:
            parents = np.asarray(refinement.parents())
            if parents.shape != (refinement.n_keys_after,):
                _fail(
                    check,
                    f"parents() has shape {parents.shape}, expected ({refinement.n_keys_after},)",
                )
            for k in rng.integers(refinement.n_keys_after, size=50).tolist():
                if int(parents[k]) != refinement.parent(k):
                    _fail(
                        check,
                        f"parents()[{k}] = {parents[k]} but parent({k}) = {refinement.parent(k)}",
                    )
            if parents.min() < 0 or parents.max() >= refinement.n_keys_before:
                _fail(check, "parents() names keys outside the old key range")


def check_focus_value_preservation(
    factory: FocusFactory, *, sizes: WorldSizes | None = None, seed: int = 0, n_expansions: int = 6
) -> None:
    """Eq. 3.3: after every expansion the agent reads the same Q-values for every joint state.

    Checked for every agent of every world, on a dense and a lazy table.

    Parameters
    ----------
    factory : callable
        ``factory(agent, sizes) -> StateFocus``, see the module docstring.
    sizes : sequence of int, or sequence of sequences of int, optional
        The world to check on (one state size >= 1 per component, at least two components), or
        several worlds. When given, the check builds every focus on exactly these sizes; ``None``
        (the default) checks on :data:`DEFAULT_SIZES`.
    seed : int, optional
        Seed of the random cases.
    n_expansions : int, optional
        Number of verdicts given to each focus.
    """
    check = "check_focus_value_preservation"
    worlds = _worlds(sizes, DEFAULT_SIZES)
    for backend in ("dense", "lazy"):
        rng = np.random.default_rng(seed)
        for sizes in worlds:
            for agent in range(len(sizes)):
                focus = factory(agent, sizes)
                if backend == "dense" and focus.n_keys > _DENSE_LIMIT:
                    continue
                table = _random_table(rng, backend, focus.n_keys, 3)
                verdicts = _verdicts(rng, sizes[agent])
                for _ in range(n_expansions):
                    probe = list(_joints(rng, sizes, 40))
                    before = [list(table.rows[focus.key(s)]) for s in probe]
                    refinement = focus.expand(next(verdicts))
                    if refinement is None:
                        continue
                    if backend == "dense" and refinement.n_keys_after > _DENSE_LIMIT:
                        break
                    table = table.refine(refinement)
                    for s, old in zip(probe, before, strict=True):
                        new = list(table.rows[focus.key(s)])
                        if new != old:
                            _fail(
                                check,
                                f"values changed by an expansion ({backend} table) for joint "
                                f"state {s}: {old} before, {new} after",
                            )


def check_focus_determinism(
    factory: FocusFactory, *, sizes: WorldSizes | None = None, seed: int = 0
) -> None:
    """Two foci built alike and given the same verdicts produce the same keys.

    Checked for agent 0 of every world (of the first two of :data:`DEFAULT_SIZES` by default).

    Parameters
    ----------
    factory : callable
        ``factory(agent, sizes) -> StateFocus``, see the module docstring.
    sizes : sequence of int, or sequence of sequences of int, optional
        The world to check on (one state size >= 1 per component, at least two components), or
        several worlds. When given, the check builds every focus on exactly these sizes; ``None``
        (the default) checks on :data:`DEFAULT_SIZES`.
    seed : int, optional
        Seed of the random cases.
    """
    check = "check_focus_determinism"
    worlds = _worlds(sizes, DEFAULT_SIZES[:2])
    for sizes in worlds:
        a, b = factory(0, sizes), factory(0, sizes)
        va, vb = (
            _verdicts(np.random.default_rng(seed), sizes[0]),
            _verdicts(np.random.default_rng(seed), sizes[0]),
        )
        rng = np.random.default_rng(seed + 1)
        for _ in range(4):
            ra, rb = a.expand(next(va)), b.expand(next(vb))
            if (ra is None) != (rb is None) or a.n_keys != b.n_keys:
                _fail(check, "two identical foci answered the same verdict differently")
            for s in _joints(rng, sizes, 20):
                if a.key(s) != b.key(s):
                    _fail(check, f"two identical foci give different keys for {s}")


def check_focus_declines_cleanly(
    factory: FocusFactory, *, sizes: WorldSizes | None = None, seed: int = 0
) -> None:
    """``expand`` returning ``None`` leaves keys unchanged; an exhausted focus always declines.

    Checked for agent 0 of every world (of the first three of :data:`DEFAULT_SIZES` by default).

    Parameters
    ----------
    factory : callable
        ``factory(agent, sizes) -> StateFocus``, see the module docstring.
    sizes : sequence of int, or sequence of sequences of int, optional
        The world to check on (one state size >= 1 per component, at least two components), or
        several worlds. When given, the check builds every focus on exactly these sizes; ``None``
        (the default) checks on :data:`DEFAULT_SIZES`.
    seed : int, optional
        Seed of the random cases.
    """
    check = "check_focus_declines_cleanly"
    worlds = _worlds(sizes, DEFAULT_SIZES[:3])
    rng = np.random.default_rng(seed)
    for sizes in worlds:
        focus = factory(0, sizes)
        verdicts = _verdicts(rng, sizes[0])
        for _ in range(8):
            probe = list(_joints(rng, sizes, 20))
            keys = [focus.key(s) for s in probe]
            n = focus.n_keys
            was_exhausted = focus.exhausted
            refinement = focus.expand(next(verdicts))
            if refinement is None:
                if focus.n_keys != n or [focus.key(s) for s in probe] != keys:
                    _fail(check, "expand() returned None but the keys changed")
            elif was_exhausted:
                _fail(check, "an exhausted focus expanded")
            elif not _is(refinement, Refinement):
                _fail(check, f"expand() must return a Refinement or None, got {refinement!r}")


def _expansions(
    factory: FocusFactory, worlds: Sequence[tuple[int, ...]], seed: int, n_expansions: int
) -> Iterator[tuple[StateFocus, Sequence[int], int, _Frozen, Refinement, np.random.Generator]]:
    rng = np.random.default_rng(seed)
    for sizes in worlds:
        for agent in range(len(sizes)):
            focus = factory(agent, sizes)
            verdicts = _verdicts(rng, sizes[agent])
            for _ in range(n_expansions):
                before = _Frozen(focus, sizes, rng)
                refinement = focus.expand(next(verdicts))
                if refinement is not None:
                    yield focus, sizes, agent, before, refinement, rng


class _Frozen:
    """The key of every joint state under a focus, recorded before it expands.

    A joint space of more than ``_ENUMERATE_LIMIT`` states (only a user's ``sizes`` make one) is
    sampled instead: ``_N_SAMPLED`` joint states drawn from ``rng``, the extreme ones first.
    """

    def __init__(self, focus: StateFocus, sizes: Sequence[int], rng: np.random.Generator) -> None:
        self.n_keys = focus.n_keys
        if math.prod(sizes) <= _ENUMERATE_LIMIT:
            joints = _all_joints(sizes)
        else:
            joints = list(_joints(rng, sizes, _N_SAMPLED))
        self.keys = {s: focus.key(s) for s in joints}

    def key(self, joint: tuple[int, ...]) -> int:
        return self.keys[joint]


def _all_joints(sizes: Sequence[int]) -> list[tuple[int, ...]]:
    return [tuple(s) for s in np.indices(tuple(sizes)).reshape(len(sizes), -1).T.tolist()]


def check_focus_contraction(
    factory: FocusFactory, *, sizes: WorldSizes | None = None, seed: int = 0, n_rounds: int = 4
) -> None:
    """What contraction promises, for foci with ``contracts = True`` (others pass trivially).

    After random expansions, a random table and random visit counts: a returned refinement maps
    every current key to the coarse key of the same joint state; the merged table gives every
    value within the range of the values it merges, keeps a value exactly where the merged keys
    agreed, and keeps an action greedy where it was greedy in every visited merged key. Checked
    for every agent of every world, as long as the focus has at most 200 000 keys.

    Parameters
    ----------
    factory : callable
        ``factory(agent, sizes) -> StateFocus``, see the module docstring.
    sizes : sequence of int, or sequence of sequences of int, optional
        The world to check on (one state size >= 1 per component, at least two components), or
        several worlds. When given, the check builds every focus on exactly these sizes; ``None``
        (the default) checks on :data:`DEFAULT_SIZES`.
    seed : int, optional
        Seed of the random cases.
    n_rounds : int, optional
        Number of expansions, each followed by a contraction, of each focus.
    """
    check = "check_focus_contraction"
    worlds = _worlds(sizes, DEFAULT_SIZES)
    rng = np.random.default_rng(seed)
    for sizes in worlds:
        for agent in range(len(sizes)):
            focus = factory(agent, sizes)
            if not focus.contracts:
                return
            verdicts = _verdicts(rng, sizes[agent])
            for _ in range(n_rounds):
                focus.expand(next(verdicts))
                n = focus.n_keys
                if n > _DENSE_LIMIT:
                    break
                fine = _Frozen(focus, sizes, rng)
                q = rng.integers(-3, 3, size=(n, 3)).astype(np.float64)
                table = DenseTable.from_array(q)
                visits = {
                    int(k): rng.integers(0, 30, size=3).tolist()
                    for k in rng.choice(n, size=min(n, 3 * n // 4 + 1), replace=False)
                }
                refinement = focus.contraction(table, visits)
                if refinement is None:
                    continue
                if refinement.n_keys_after != n or refinement.n_keys_before != focus.n_keys:
                    _fail(
                        check,
                        "contraction's refinement must go from the new (coarse) keys "
                        "to the keys before it",
                    )
                groups: dict[int, list[int]] = {}
                for s, k in fine.keys.items():
                    c = focus.key(s)
                    if refinement.parent(k) != c:
                        _fail(
                            check,
                            f"joint state {s}: key {k} before the contraction, coarse "
                            f"key {c} after it, but parent({k}) = {refinement.parent(k)}",
                        )
                    groups.setdefault(c, [])
                    if k not in groups[c]:
                        groups[c].append(k)
                merged = table.coarsen(refinement, visits).to_numpy()
                for c, children in groups.items():
                    rows = q[children]
                    if np.any(merged[c] < rows.min(axis=0)) or np.any(merged[c] > rows.max(axis=0)):
                        _fail(
                            check,
                            f"merged row {merged[c].tolist()} of coarse key {c} "
                            f"leaves the range of the rows it merges",
                        )
                    same = rows.min(axis=0) == rows.max(axis=0)
                    if np.any(merged[c][same] != rows[0][same]):
                        _fail(check, f"coarse key {c}: merged keys agreed but the value changed")
                table = DenseTable.from_array(merged)
                _keys_ok(check, focus, sizes, agent, rng)


def focus_checks() -> list[Callable[..., None]]:
    """The named focus checks, for ``pytest.mark.parametrize``."""
    return [
        check_focus_keys,
        check_focus_refinement,
        check_focus_value_preservation,
        check_focus_determinism,
        check_focus_declines_cleanly,
        check_focus_contraction,
    ]


def check_focus_strategy(
    factory: FocusFactory, *, sizes: WorldSizes | None = None, seed: int = 0
) -> None:
    """Run every focus check on ``factory(agent, sizes)``; raise :class:`ConformanceError`.

    Parameters
    ----------
    factory : callable
        ``factory(agent, sizes) -> StateFocus``: a fresh focus of agent ``agent`` over components
        with ``sizes`` local states.
    sizes : sequence of int, or sequence of sequences of int, optional
        The world to check on: one state size (an int >= 1) per component, at least two
        components, e.g. ``env.state_sizes``; or a sequence of such worlds. When given, every
        check calls ``factory`` with exactly these sizes and no others — for every agent in
        ``range(len(sizes))`` where a check goes through the agents, for agent 0 where it uses
        one. ``None`` (the default) checks on the small worlds of :data:`DEFAULT_SIZES`.
    seed : int, optional
        Seed of the random cases: the same seed gives the same cases.

    Raises
    ------
    ConformanceError
        If a check fails; the message names the check, the broken invariant and a counterexample.
    TypeError
        If ``sizes`` is not a sequence of ints (or of sequences of ints); a bool is not a size.
    ValueError
        If ``sizes`` is empty, holds a size < 1, or a world with fewer than two components.

    Examples
    --------
    >>> from asf.strategies import OneLeapFocus
    >>> check_focus_strategy(OneLeapFocus)

    On the joint space of a 5x5 grid world with two agents, then also on a 12-cell world with
    three agents:

    >>> check_focus_strategy(OneLeapFocus, sizes=(25, 25))
    >>> check_focus_strategy(OneLeapFocus, sizes=[(25, 25), (12, 12, 12)])
    """
    worlds = _worlds(sizes, DEFAULT_SIZES)
    for check in focus_checks():
        check(factory, sizes=None if sizes is None else worlds, seed=seed)


# -- detectors ----------------------------------------------------------------------------------


def _stats_sequence(rng: np.random.Generator, n: int) -> list[UpdateStats]:
    out = []
    level = 1.0
    for t in range(n):
        if rng.random() < 0.05:
            out.append(UpdateStats(0.0, 0))
            continue
        level = level * 0.999 if t < n // 2 else level
        c = int(rng.integers(1, 8))
        out.append(UpdateStats(float(abs(rng.normal(level, 0.3 * level)) * c), c))
    return out


def check_detector_determinism(factory: DetectorFactory, *, seed: int = 0) -> None:
    """The same statistics give the same verdicts; ``observe`` returns ``Verdict`` or ``None``."""
    check = "check_detector_determinism"
    seq = _stats_sequence(np.random.default_rng(seed), 3000)
    runs = []
    for _ in range(2):
        det = factory()
        verdicts = []
        for t, st in enumerate(seq):
            v = det.observe(st)
            if v is not None and not _is(v, Verdict):
                _fail(check, f"observe() must return a Verdict or None, got {v!r}")
            verdicts.append(None if v is None else (t, v.states))
        runs.append(verdicts)
    if runs[0] != runs[1]:
        _fail(check, "two detectors built alike gave different verdicts on the same statistics")


def check_detector_reset(factory: DetectorFactory, *, seed: int = 0) -> None:
    """After ``reset()`` a detector behaves exactly as a new one."""
    check = "check_detector_reset"
    rng = np.random.default_rng(seed)
    warm, seq = _stats_sequence(rng, 2000), _stats_sequence(rng, 3000)
    used = factory()
    for st in warm:
        used.observe(st)
    used.reset()
    fresh = factory()
    for t, st in enumerate(seq):
        a, b = used.observe(st), fresh.observe(st)
        if (a is None) != (b is None) or (a is not None and b is not None and a.states != b.states):
            _fail(check, f"after reset() the detector differs from a new one at observation {t}")


def check_detector_no_change(factory: DetectorFactory, *, seed: int = 0) -> None:
    """Updates that changed nothing (``n_changed == 0``) are accepted without error."""
    det = factory()
    for _ in range(5000):
        v = det.observe(UpdateStats(0.0, 0))
        if v is not None and not _is(v, Verdict):
            _fail("check_detector_no_change", f"observe() returned {v!r}")


def detector_checks() -> list[Callable[..., None]]:
    """The named detector checks, for ``pytest.mark.parametrize``."""
    return [check_detector_determinism, check_detector_reset, check_detector_no_change]


def check_detector(factory: DetectorFactory, *, seed: int = 0) -> None:
    """Run every detector check on ``factory()``; raise :class:`ConformanceError`.

    Examples
    --------
    >>> from asf.detectors import DeltaQDetector
    >>> check_detector(lambda: DeltaQDetector(w=64, sigma=8))
    """
    for check in detector_checks():
        check(factory, seed=seed)


# -- learners -----------------------------------------------------------------------------------


def _transitions(
    rng: np.random.Generator, n_keys: int, n_actions: int, n: int
) -> Iterator[tuple[int, int, float, int, int, bool, bool]]:
    for _ in range(n):
        yield (
            int(rng.integers(n_keys)),
            int(rng.integers(n_actions)),
            float(rng.choice([-1.0, -2.0, 10.0, 0.5])),
            int(rng.integers(n_keys)),
            int(rng.integers(n_actions)),
            bool(rng.random() < 0.8),
            bool(rng.random() < 0.05),
        )


def check_learner_statistics(factory: LearnerFactory, *, seed: int = 0) -> None:
    """``update`` reports exactly what changed: a brute-force diff of the table agrees."""
    check = "check_learner_statistics"
    rng = np.random.default_rng(seed)
    n_keys, n_actions = 12, 3
    learner = factory(n_keys, n_actions)
    learner.start_trial()
    for t, tr in enumerate(_transitions(rng, n_keys, n_actions, 400)):
        before = learner.table.snapshot()
        stats = learner.update(*tr)
        after = learner.table.snapshot()
        diff = np.abs(after - before)
        changed = int(np.count_nonzero(after != before))
        if stats.n_changed != changed:
            _fail(
                check, f"update {t}: n_changed = {stats.n_changed}, but {changed} entries changed"
            )
        if not math.isclose(stats.abs_change, float(diff.sum()), rel_tol=1e-9, abs_tol=1e-12):
            _fail(
                check,
                f"update {t}: abs_change = {stats.abs_change!r}, but the table changed by "
                f"{float(diff.sum())!r} in total",
            )
        if tr[6]:
            learner.start_trial()


def check_learner_refine(factory: LearnerFactory, *, seed: int = 0) -> None:
    """``refine`` keeps every value (each new key reads its parent's row) and keeps learning."""
    check = "check_learner_refine"
    rng = np.random.default_rng(seed)
    sizes = (4, 3)
    old = FocusMap(0, sizes)
    new = old.with_seen([0, 2], (1,))
    learner = factory(old.n_keys, 3)
    learner.start_trial()
    for tr in _transitions(rng, old.n_keys, 3, 200):
        learner.update(*tr)
    joints = _all_joints(sizes)
    before = {s: list(learner.values(old.key(s))) for s in joints}
    learner.refine(MapRefinement(old, new))
    for s in joints:
        got = list(learner.values(new.key(s)))
        if got != before[s]:
            _fail(check, f"refine() changed the values of joint state {s}: {before[s]} -> {got}")
    if learner.table.n_keys != new.n_keys:
        _fail(
            check,
            f"after refine() the table has {learner.table.n_keys} keys, expected {new.n_keys}",
        )
    for tr in _transitions(rng, new.n_keys, 3, 50):
        learner.update(*tr)


def check_learner_determinism(factory: LearnerFactory, *, seed: int = 0) -> None:
    """Two learners given the same transitions end with the same table and statistics."""
    check = "check_learner_determinism"
    outs = []
    for _ in range(2):
        rng = np.random.default_rng(seed)
        learner = factory(10, 4)
        learner.start_trial()
        stats = [learner.update(*tr) for tr in _transitions(rng, 10, 4, 300)]
        outs.append((learner.table.snapshot().tolist(), [tuple(s)[:2] for s in stats]))
    if outs[0] != outs[1]:
        _fail(check, "two learners given the same transitions ended differently")


def check_learner_values(factory: LearnerFactory, *, seed: int = 0) -> None:
    """``values(key)`` has one float per action for every key, and ``n_actions`` is right."""
    check = "check_learner_values"
    learner = factory(7, 4)
    if learner.n_actions != 4:
        _fail(check, f"n_actions = {learner.n_actions}, expected 4")
    for k in range(7):
        row = learner.values(k)
        if len(row) != 4:
            _fail(check, f"values({k}) has {len(row)} entries, expected 4")


def learner_checks() -> list[Callable[..., None]]:
    """The named learner checks, for ``pytest.mark.parametrize``."""
    return [
        check_learner_values,
        check_learner_statistics,
        check_learner_refine,
        check_learner_determinism,
    ]


def check_learner(factory: LearnerFactory, *, seed: int = 0) -> None:
    """Run every learner check on ``factory(n_keys, n_actions)``; raise :class:`ConformanceError`.

    Examples
    --------
    >>> from asf.learners import QLambda
    >>> check_learner(lambda n_keys, n_actions: QLambda(n_keys, n_actions))
    """
    for check in learner_checks():
        check(factory, seed=seed)
