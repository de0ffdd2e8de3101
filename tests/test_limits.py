"""Hostile input to the library constructors: documented refusals, before anything is allocated.

Issue 8 ("memory bombs", "nonsense accepted"): table sizes, focus sizes, grid sizes, unreachable
goals, BOM and CRLF layouts, the parts of an agent and integers beyond the machine range.
"""

from __future__ import annotations

import resource
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import asf.qtable
from asf._validate import MAX_INT, positive_int
from asf.agent import Agent
from asf.detectors import NeverDetector
from asf.envs import WORLDS, GridWorld, Layout
from asf.envs.gridworld import MAX_CELLS, MAX_SIDE
from asf.exploration import EpsilonGreedy
from asf.learners import QLambda
from asf.qtable import DENSE_LIMIT, MAX_KEYS, DenseTable, LazyTable
from asf.stats import Verdict
from asf.strategies import FocusMap, FullStateFocus, OneLeapFocus, SingleAgentFocus
from asf.strategies.component import MAX_JOINT_STATES, MAX_LOCAL_STATES


def _rss_mb() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024


def test_limits_have_their_documented_values() -> None:
    from asf.experiments.parallel import DENSE_LIMIT as RUN_DENSE_LIMIT

    assert DENSE_LIMIT == RUN_DENSE_LIMIT == 10_000_000
    assert MAX_KEYS == MAX_INT == 2**63 - 1
    assert MAX_LOCAL_STATES == 1_000_000 and MAX_JOINT_STATES == 2**62
    assert MAX_CELLS == 1_000_000 and MAX_SIDE == 10_000


# -- tables -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "build",
    [
        lambda: DenseTable(10**9, 5),
        lambda: DenseTable(DENSE_LIMIT + 1, 1),
        lambda: QLambda(10**9, 5),
        lambda: QLambda(2_000_001, 5, storage="dense"),
    ],
)
def test_dense_tables_beyond_the_limit_are_refused_before_allocating(build: object) -> None:
    before = _rss_mb()
    t0 = time.perf_counter()
    with pytest.raises(ValueError) as info:
        build()  # type: ignore[operator]
    msg = str(info.value)
    assert "DENSE_LIMIT" in msg and "10,000,000" in msg and "storage='lazy'" in msg
    assert "n_keys=" in msg and "n_actions=" in msg
    assert time.perf_counter() - t0 < 1.0 and _rss_mb() - before < 50


def test_the_dense_limit_is_exactly_the_limit_and_can_be_lifted(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(asf.qtable, "DENSE_LIMIT", 20)
    assert DenseTable(10, 2).n_entries == 20
    with pytest.raises(ValueError, match="DENSE_LIMIT = 20"):
        DenseTable(7, 3)
    with pytest.raises(ValueError, match="DENSE_LIMIT"):
        QLambda(7, 3)
    assert QLambda(7, 3, storage="lazy").table.n_entries == 0
    monkeypatch.setattr(asf.qtable, "DENSE_LIMIT", 100)
    assert DenseTable(7, 3).n_keys == 7


def test_refining_a_dense_table_beyond_the_limit_is_refused(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    focus = OneLeapFocus(0, (10, 10))
    learner = QLambda(focus.n_keys, 5)
    refinement = focus.expand(Verdict())
    assert refinement is not None
    monkeypatch.setattr(asf.qtable, "DENSE_LIMIT", 100)
    with pytest.raises(ValueError, match=r"refining a DenseTable.*storage='lazy'"):
        learner.refine(refinement)


def test_lazy_tables_take_the_whole_machine_range_and_no_more() -> None:
    assert LazyTable(MAX_KEYS, 5).n_entries == 0
    assert QLambda(MAX_KEYS, 5, storage="lazy").n_keys == MAX_KEYS
    for build in (lambda: LazyTable(MAX_KEYS + 1, 5), lambda: QLambda(2**70, 5, storage="lazy")):
        with pytest.raises(ValueError, match=r"n_keys must be at most 2\*\*63 - 1.*MAX_KEYS"):
            build()
    with pytest.raises(ValueError, match="n_actions must be at most"):
        LazyTable(3, 2**64)


@pytest.mark.parametrize("cls", [DenseTable, LazyTable, QLambda])
@pytest.mark.parametrize("bad", [True, 0, -1, 2.0, "5", None, np.float64(3.0)])
def test_table_sizes_must_be_positive_integers(cls: type, bad: object) -> None:
    with pytest.raises(ValueError, match="n_keys must be a positive integer"):
        cls(bad, 2)
    with pytest.raises(ValueError, match="n_actions must be a positive integer"):
        cls(2, bad)


@settings(max_examples=60, deadline=None)
@given(
    n_keys=st.one_of(st.integers(), st.integers(2**40, 2**80)),
    n_actions=st.one_of(st.integers(-5, 10), st.integers(2**20, 2**70)),
    storage=st.sampled_from(["dense", "lazy"]),
)
def test_random_table_sizes_build_small_or_raise_a_documented_error(
    n_keys: int, n_actions: int, storage: str
) -> None:
    try:
        q = QLambda(n_keys, n_actions, storage=storage)  # type: ignore[arg-type]
    except ValueError as exc:
        msg = str(exc)
        assert "n_keys" in msg or "n_actions" in msg
        return
    assert 1 <= n_keys <= MAX_KEYS and 1 <= n_actions <= MAX_KEYS
    if storage == "dense":
        assert n_keys * n_actions <= DENSE_LIMIT
    else:
        assert q.table.n_entries == 0


# -- focus key spaces ---------------------------------------------------------------------------


@pytest.mark.parametrize("cls", [SingleAgentFocus, FullStateFocus, OneLeapFocus])
def test_huge_local_state_counts_are_refused_before_allocating(cls: type) -> None:
    before = _rss_mb()
    t0 = time.perf_counter()
    with pytest.raises(ValueError) as info:
        cls(0, [10**8])
    msg = str(info.value)
    assert "sizes[0] = 100,000,000" in msg and "1,000,000" in msg and "MAX_LOCAL_STATES" in msg
    assert time.perf_counter() - t0 < 1.0 and _rss_mb() - before < 50
    assert cls(0, [MAX_LOCAL_STATES]).n_keys == MAX_LOCAL_STATES


@pytest.mark.parametrize("cls", [SingleAgentFocus, FullStateFocus, OneLeapFocus, FocusMap])
@pytest.mark.parametrize(
    ("sizes", "exc", "words"),
    [
        ("55", TypeError, ["sizes", "'55'", "str"]),
        (b"55", TypeError, ["sizes"]),
        (55, TypeError, ["sizes", "int"]),
        ({5: 5}, TypeError, ["sizes", "dict"]),
        ({5, 6}, TypeError, ["sizes", "set"]),
        (np.array([[5, 5]]), TypeError, ["one-dimensional"]),
        ((5, True), ValueError, ["sizes", "True"]),
        ([5.0, 5], ValueError, ["sizes", "5.0"]),
        (np.array([5.0, 5.0]), ValueError, ["sizes"]),
        ((5, 0), ValueError, ["sizes", "positive"]),
        ((5, -3), ValueError, ["sizes", "positive"]),
        ((), ValueError, ["sizes", "non-empty"]),
        ((2**40, 2**40), ValueError, ["too large", "2**62"]),
        ((5, "5"), ValueError, ["sizes"]),
    ],
)
def test_focus_sizes_must_be_a_sequence_of_positive_ints(
    cls: type, sizes: object, exc: type, words: list[str]
) -> None:
    with pytest.raises(exc) as info:
        cls(0, sizes)
    for w in words:
        assert w in str(info.value)


@pytest.mark.parametrize("cls", [SingleAgentFocus, FullStateFocus, FocusMap])
def test_integer_sequences_of_any_kind_are_accepted(cls: type) -> None:
    for sizes in ((5, 5), [5, 5], range(5, 7), np.array([5, 5]), (np.int64(5), np.int32(5))):
        f = cls(1, sizes)
        assert f.sizes[0] == 5 and all(type(x) is int for x in f.sizes)


@pytest.mark.parametrize("agent", ["0", 0.0, True, None])
def test_the_agent_of_a_focus_must_be_an_integer(agent: object) -> None:
    for cls in (SingleAgentFocus, FullStateFocus):
        with pytest.raises(TypeError, match="agent must be an integer"):
            cls(agent, (3, 3))


@settings(max_examples=80, deadline=None)
@given(
    sizes=st.lists(
        st.one_of(
            st.integers(-3, 2 * MAX_LOCAL_STATES),
            st.integers(2**30, 2**80),
            st.floats(allow_nan=True),
            st.booleans(),
            st.text(max_size=3),
        ),
        max_size=4,
    ),
    agent=st.integers(-2, 4),
)
def test_random_focus_sizes_build_within_the_limits_or_raise_documented_errors(
    sizes: list[object], agent: int
) -> None:
    try:
        f = FullStateFocus(agent, sizes)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        assert "sizes" in str(exc) or "agent" in str(exc) or "joint space" in str(exc)
        return
    assert all(isinstance(x, int) and not isinstance(x, bool) for x in sizes)
    assert all(1 <= x <= MAX_LOCAL_STATES for x in sizes)  # type: ignore[operator]
    assert f.n_keys == int(np.prod([int(x) for x in sizes], dtype=object))  # type: ignore[call-overload]


# -- grid worlds --------------------------------------------------------------------------------


def test_every_named_world_parses_and_every_goal_is_reachable() -> None:
    for name, text in WORLDS.items():
        lay = Layout.parse(text)
        assert lay.unreachable() == [] and lay.unreachable(block_other_goals=True) == [], name
        GridWorld(text)
        GridWorld(text, block_other_goals=False)


@pytest.mark.parametrize(
    ("height", "width", "words"),
    [
        (2000, 2000, ["2,000 x 2,000 = 4,000,000 cells", "MAX_CELLS", "1,000,000"]),
        (3000, 3000, ["9,000,000 cells", "MAX_CELLS"]),
        (1, 10_001, ["width is 10,001", "MAX_SIDE", "10,000"]),
        (10_001, 1, ["height is 10,001", "MAX_SIDE"]),
    ],
)
def test_grids_beyond_the_limits_are_refused_before_building(
    height: int, width: int, words: list[str]
) -> None:
    rows = ["." * width] * height
    rows[0] = "0a" + rows[0][2:] if width > 1 else "0"
    if width == 1:
        rows[1] = "a"
    text = "\n".join(rows)
    t0 = time.perf_counter()
    for build in (lambda: Layout.parse(text), lambda: GridWorld(text)):
        with pytest.raises(ValueError) as info:
            build()
        for w in words:
            assert w in str(info.value)
    with pytest.raises(ValueError, match="MAX_"):
        Layout(height, width, frozenset(), (0,), (1,))
    assert time.perf_counter() - t0 < 5.0


def test_a_layout_built_by_hand_is_checked_for_range() -> None:
    with pytest.raises(ValueError, match=r"starts must be cells in range\(6\), got 6"):
        Layout(2, 3, frozenset(), (6,), (1,))
    with pytest.raises(ValueError, match="one goal per agent"):
        Layout(2, 3, frozenset(), (0, 2), (1,))
    with pytest.raises(ValueError, match="width must be a positive integer"):
        Layout(2, 0, frozenset(), (0,), (1,))


def test_an_unreachable_goal_is_an_error_naming_the_agent_and_its_cells() -> None:
    text = "0#a\n.#.\n1#b"
    with pytest.raises(ValueError) as info:
        Layout.parse(text)
    assert str(info.value) == (
        "agent 0 cannot reach its goal 'a' at row 1, column 3 from its start at row 1, "
        "column 1: obstacles and the grid's edges are in the way"
    )
    with pytest.raises(ValueError, match="agent 0 cannot reach"):
        GridWorld(text)
    lay = Layout(3, 3, frozenset({1, 4, 7}), (0, 6), (2, 8))  # built by hand: allowed
    assert lay.unreachable() == [0, 1] and lay.unreachable(block_other_goals=True) == [0, 1]
    with pytest.raises(ValueError, match="agent 0 cannot reach"):
        GridWorld(lay)


def test_other_goals_block_only_under_the_rule_that_closes_them() -> None:
    # Agent 1's goal 'b' is the only way from agent 0 to 'a'.
    text = "0ba\n#.#\n1.."
    lay = Layout.parse(text)
    assert lay.unreachable() == [] and lay.unreachable(block_other_goals=True) == [0]
    with pytest.raises(ValueError) as info:
        GridWorld(text)
    msg = str(info.value)
    assert msg.startswith("agent 0 cannot reach its goal 'a' at row 1, column 3 from its start")
    assert "other agents' goals" in msg and "block_other_goals=True" in msg
    env = GridWorld(text, block_other_goals=False)
    env.reset()
    assert env.step([0, 4])[0] == (1, 6)  # agent 0 walks onto 'b'


def test_a_goal_next_to_the_start_is_reachable_even_when_boxed_in() -> None:
    lay = Layout.parse("0a#\n###\n1b.")
    assert lay.unreachable(block_other_goals=True) == []
    GridWorld("0a#\n###\n1b.")


def test_bom_crlf_and_blank_lines_are_accepted() -> None:
    plain = Layout.parse(WORLDS["b"])
    body = WORLDS["b"].strip("\n")
    variants = [
        "\ufeff" + body,
        body.replace("\n", "\r\n"),
        "\ufeff\r\n\r\n" + body.replace("\n", "\r\n") + "\r\n\r\n",
        "\r\n  \r\n" + body.replace("\n", "\r\n") + "\r\n \r\n",
        body.replace("\n", "\r"),
        "\n\n" + body + "\n\n\n",
    ]
    for text in variants:
        assert Layout.parse(text) == plain, repr(text)
        assert GridWorld(text).layout == plain


def test_blank_lines_inside_a_layout_are_still_refused() -> None:
    body = WORLDS["b"].strip("\n").split("\n")
    text = "\r\n".join([*body[:2], "", *body[2:]])
    with pytest.raises(ValueError, match="rows differ in length: row 3 has 0 cells"):
        Layout.parse(text)
    with pytest.raises(ValueError, match="unknown character"):
        Layout.parse("0.a\ufeff\n1.b.")  # a BOM anywhere but first is not a cell


def _bfs_reachable(lay: Layout, agent: int, block_other_goals: bool) -> bool:
    """Reference: breadth-first search over the grid world's own move table."""
    env = GridWorld.__new__(GridWorld)
    env.layout = lay
    env.block_other_goals = block_other_goals
    moves = env._move_table(agent)
    seen = {lay.starts[agent]}
    frontier = [lay.starts[agent]]
    while frontier:
        cell = frontier.pop()
        for nxt in moves[cell]:
            if nxt not in seen:
                seen.add(nxt)
                frontier.append(nxt)
    return lay.goals[agent] in seen


_CHARS = st.sampled_from([*".....####0123abcdx\t ", "\r\n", "\n", "\ufeff"])


@settings(max_examples=300, deadline=None)
@given(
    text=st.one_of(
        st.lists(_CHARS, max_size=40).map("".join),
        st.builds(
            lambda rows: "\n".join(rows),
            st.lists(st.text(alphabet="....##01ab", min_size=3, max_size=3), max_size=5),
        ),
    )
)
def test_random_layouts_parse_with_reachable_goals_or_raise_value_error(text: str) -> None:
    try:
        lay = Layout.parse(text)
    except ValueError as exc:
        assert str(exc)
        return
    for i in range(lay.n_agents):
        assert _bfs_reachable(lay, i, False)
    for block in (True, False):
        bad = [i for i in range(lay.n_agents) if not _bfs_reachable(lay, i, block)]
        assert lay.unreachable(block_other_goals=block) == bad
        try:
            GridWorld(lay, block_other_goals=block)
        except ValueError as exc:
            assert bad and f"agent {bad[0]} cannot reach" in str(exc)
        else:
            assert not bad


@settings(max_examples=200, deadline=None)
@given(
    height=st.integers(1, 6),
    width=st.integers(2, 6),
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 4),
    density=st.sampled_from([0.0, 0.2, 0.4, 0.7]),
)
def test_generated_layouts_agree_with_a_search_of_the_move_tables(
    height: int, width: int, seed: int, n: int, density: float
) -> None:
    if 2 * n > height * width:
        return
    rng = np.random.default_rng(seed)
    cells = rng.permutation(height * width).tolist()
    walls = frozenset(c for c in cells[2 * n :] if rng.random() < density)
    lay = Layout(height, width, walls, tuple(cells[:n]), tuple(cells[n : 2 * n]))
    for block in (False, True):
        expected = [i for i in range(n) if not _bfs_reachable(lay, i, block)]
        assert lay.unreachable(block_other_goals=block) == expected


def test_move_tables_are_the_same_as_built_cell_by_cell() -> None:
    """Shared rows (only cells next to another goal differ) give the same tables as before."""
    for text in WORLDS.values():
        env = GridWorld(text)
        lay = env.layout
        for i, table in enumerate(env._moves):
            closed = set(lay.obstacles) | {g for j, g in enumerate(lay.goals) if j != i}
            for cell in range(lay.n_cells):
                r, c = lay.coords(cell)
                want = []
                for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0), (0, 0)):
                    rr, cc = r + dr, c + dc
                    t = rr * lay.width + cc
                    ok = 0 <= rr < lay.height and 0 <= cc < lay.width and t not in closed
                    want.append(t if ok else cell)
                assert table[cell] == tuple(want)


# -- agents -------------------------------------------------------------------------------------


def _parts() -> dict[str, object]:
    focus = SingleAgentFocus(0, (4, 4))
    return {
        "index": 0,
        "learner": QLambda(focus.n_keys, 5),
        "focus": focus,
        "detector": NeverDetector(),
        "exploration": EpsilonGreedy(0.3),
    }


@pytest.mark.parametrize(
    ("part", "value", "words"),
    [
        ("focus", object(), ["focus must be a asf.strategies.base.StateFocus", "object"]),
        ("focus", (4, 4), ["focus must be", "tuple"]),
        ("detector", "never", ["detector must be", "ConvergenceDetector", "str"]),
        ("learner", DenseTable(4, 5), ["learner must be", "TabularLearner", "DenseTable"]),
        ("exploration", 0.3, ["exploration must have", "select", "start_trial", "float"]),
        ("exploration", NeverDetector(), ["exploration must have", "NeverDetector"]),
        ("index", "0", ["index must be an integer >= 0", "'0'"]),
        ("index", 0.0, ["index must be an integer"]),
        ("index", True, ["index must be an integer"]),
    ],
)
def test_agent_parts_must_be_of_their_interfaces(
    part: str, value: object, words: list[str]
) -> None:
    parts = _parts()
    parts[part] = value
    with pytest.raises(TypeError) as info:
        Agent(**parts)  # type: ignore[arg-type]
    for w in words:
        assert w in str(info.value)


def test_agent_index_must_not_be_negative() -> None:
    parts = _parts()
    parts["index"] = -1
    with pytest.raises(ValueError, match="index must be an integer >= 0, got -1"):
        Agent(**parts)  # type: ignore[arg-type]
    parts["index"] = np.int64(1)
    assert Agent(**parts).index == 1  # type: ignore[arg-type]


def test_an_exploration_rule_need_only_have_the_two_methods() -> None:
    class Greedy:
        def start_trial(self, trial: int) -> None:
            pass

        def select(self, values: list[float], stream: object) -> tuple[int, bool]:
            return values.index(max(values)), True

    parts = _parts()
    parts["exploration"] = Greedy()
    assert Agent(**parts).exploration is parts["exploration"]  # type: ignore[arg-type]


# -- integers from the outside ------------------------------------------------------------------


@pytest.mark.parametrize("value", [2**63, 2**70, 10**30])
def test_positive_int_refuses_integers_beyond_the_machine_range(value: int) -> None:
    with pytest.raises(ValueError) as info:
        positive_int("w", 2)(None, None, value)
    assert str(info.value) == (
        f"w must be an integer <= 2**63 - 1, the largest machine integer, got {value}"
    )
    positive_int("w", 2)(None, None, MAX_INT)


def test_positive_int_takes_a_smaller_maximum() -> None:
    check = positive_int("radius", 0, 100)
    check(None, None, 100)
    with pytest.raises(ValueError, match="radius must be an integer <= 100, got 101"):
        check(None, None, 101)


def test_huge_integers_do_not_leak_overflow_errors_from_components() -> None:
    from asf.detectors import DeltaQDetector

    with pytest.raises(ValueError, match=r"w must be an integer <= 2\*\*63 - 1"):
        DeltaQDetector(w=2**70)
    with pytest.raises(ValueError, match=r"n_keys must be at most 2\*\*63 - 1"):
        QLambda(2**63, 5, storage="lazy")


@settings(max_examples=100, deadline=None)
@given(height=st.integers(3, 9), width=st.integers(2, 9), data=st.data(), block=st.booleans())
def test_a_generated_wall_across_the_grid_cuts_off_the_goal(
    height: int, width: int, data: st.DataObject, block: bool
) -> None:
    wall = data.draw(st.integers(1, height - 2), label="wall row")
    sc = data.draw(st.integers(0, width - 1), label="start column")
    gc = data.draw(st.integers(0, width - 1), label="goal column")
    rows = [["."] * width for _ in range(height)]
    rows[wall] = ["#"] * width
    rows[0][sc], rows[height - 1][gc] = "0", "a"
    text = "\n".join("".join(r) for r in rows)
    with pytest.raises(ValueError) as info:
        GridWorld(text, block_other_goals=block)
    assert str(info.value).startswith(
        f"agent 0 cannot reach its goal 'a' at row {height}, column {gc + 1} from its start "
        f"at row 1, column {sc + 1}: "
    )
