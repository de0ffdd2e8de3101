"""The multi-agent grid world: movement and collision rules, rewards, and layout errors."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from asf.envs import ACTIONS, GridWorld, Layout, paper_world
from tests import hyp
from tests.hyp import at

DELTAS = {"east": (0, 1), "south": (1, 0), "west": (0, -1), "north": (-1, 0), "stay": (0, 0)}

# -- an independent model of the documented rules ------------------------------------------------


def reference_step(
    env: GridWorld, pos: Sequence[int], fin: Sequence[bool], actions: Sequence[int]
) -> tuple[list[int], list[float], list[bool]]:
    """One step by the rules of the GridWorld docstring, written out pair by pair."""
    lay = env.layout
    n = len(pos)
    prop = list(pos)
    for i in range(n):
        if fin[i]:
            continue
        r, c = lay.coords(pos[i])
        dr, dc = DELTAS[ACTIONS[actions[i]]]
        rr, cc = r + dr, c + dc
        cell = rr * lay.width + cc
        blocked = (
            not (0 <= rr < lay.height and 0 <= cc < lay.width)
            or cell in lay.obstacles
            or (env.block_other_goals and cell in [g for j, g in enumerate(lay.goals) if j != i])
        )
        prop[i] = pos[i] if blocked else cell
    hit = [False] * n
    while True:
        bad = set()
        for i in range(n):
            for j in range(i + 1, n):
                same_cell = prop[i] == prop[j]
                swap = prop[i] == pos[j] and prop[j] == pos[i]
                if same_cell or swap:
                    bad |= {i, j}
        if not bad:
            break
        for i in bad:
            prop[i] = pos[i]
            hit[i] = True
    rewards = [0.0] * n
    arrived = [False] * n
    for i in range(n):
        if fin[i]:
            continue
        if prop[i] == lay.goals[i]:
            rewards[i], arrived[i] = env.goal_reward, True
        elif hit[i]:
            rewards[i] = env.collision_reward
        else:
            rewards[i] = env.step_reward
    return prop, rewards, arrived


reward_triples = st.permutations([-1.0, -2.0, 10.0, -0.5, 3.0]).map(lambda p: tuple(p[:3]))


@settings(max_examples=150)
@given(
    spec=hyp.layout_specs(),
    rewards=reward_triples,
    block=st.booleans(),
    data=st.data(),
)
def test_random_play_keeps_the_rules(
    spec: hyp.LayoutSpec, rewards: tuple[float, float, float], block: bool, data: st.DataObject
) -> None:
    step_r, coll_r, goal_r = rewards
    env = GridWorld(
        spec.text,
        step_reward=step_r,
        collision_reward=coll_r,
        goal_reward=goal_r,
        block_other_goals=block,
    )
    n = env.n_agents
    lay = env.layout
    assert env.state_sizes == (lay.n_cells,) * n and env.n_actions == (5,) * n
    assert lay.starts == tuple(r * lay.width + c for r, c in spec.starts)
    assert lay.goals == tuple(r * lay.width + c for r, c in spec.goals)
    pos = list(env.reset())
    assert pos == list(lay.starts)
    assert env.trial_info() == {"collisions": 0}
    arrivals = [0] * n
    n_collisions = 0
    collision_steps = 0
    for actions in data.draw(hyp.action_sequences(n, max_size=80)):
        fin = env.finished
        new, rew, arrived = env.step(list(actions))
        exp_pos, exp_rew, exp_arr = reference_step(env, pos, fin, actions)
        assert (list(new), rew, arrived) == (exp_pos, exp_rew, exp_arr)
        # trial_info counts the steps at which some agent still going got the collision reward
        collision_steps += any(not fin[i] and rew[i] == coll_r for i in range(n))
        assert env.trial_info() == {"collisions": collision_steps}
        # no two agents share a cell, none swap
        assert len(set(new)) == n
        for i in range(n):
            for j in range(i + 1, n):
                assert not (new[i] == pos[j] and new[j] == pos[i])
        for i in range(n):
            moved = new[i] != pos[i]
            r0, c0 = lay.coords(pos[i])
            r1, c1 = lay.coords(new[i])
            assert abs(r1 - r0) + abs(c1 - c0) <= 1
            assert new[i] not in lay.obstacles
            if block:
                assert new[i] not in [g for j, g in enumerate(lay.goals) if j != i]
            if fin[i]:
                # finished agents never move, get nothing, do not arrive again
                assert not moved and rew[i] == 0.0 and not arrived[i]
                continue
            assert rew[i] in (step_r, coll_r, goal_r)
            assert (rew[i] == goal_r) == arrived[i] == (new[i] == lay.goals[i])
            if rew[i] == coll_r:
                assert not moved
                n_collisions += 1
            if moved and not arrived[i]:
                assert rew[i] == step_r
        arrivals = [a + int(x) for a, x in zip(arrivals, arrived, strict=True)]
        assert max(arrivals) <= 1
        assert env.finished == [a == 1 for a in arrivals]
        assert env.positions == tuple(new)
        assert env.done == all(env.finished)
        pos = list(new)
    event(f"collisions: {'0' if not n_collisions else '1-4' if n_collisions < 5 else '5+'}")
    event(f"agents arrived: {sum(arrivals)} of {n}")
    assert env.reset() == lay.starts
    assert env.finished == [False] * n
    assert env.trial_info() == {"collisions": 0}  # counted per trial


@given(spec=hyp.layout_specs(max_height=4, max_width=4, obstacles=False), data=st.data())
def test_crowded_play_agrees_with_the_reference(spec: hyp.LayoutSpec, data: st.DataObject) -> None:
    """Small open grids with up to four agents: many collisions and chains."""
    env = GridWorld(spec.text)
    pos = list(env.reset())
    for actions in data.draw(hyp.action_sequences(env.n_agents, max_size=40)):
        fin = env.finished
        new, rew, arrived = env.step(actions)
        assert (list(new), rew, arrived) == reference_step(env, pos, fin, actions)
        pos = list(new)


# -- fixed cases --------------------------------------------------------------------------------

E, S, W, N, STAY = range(5)


def _env(text: str) -> GridWorld:
    return GridWorld(text)


def test_actions_are_east_south_west_north_stay() -> None:
    assert ACTIONS == ("east", "south", "west", "north", "stay")
    env = _env(
        """
        ...
        .0.
        ..a
        1.b
        """
    )
    for a, target in [(E, 5), (S, 7), (W, 3), (N, 1), (STAY, 4)]:
        env.reset()
        (p0, _), rewards, _ = env.step([a, STAY])
        assert p0 == target
        assert rewards == [-1.0, -1.0]


def test_chain_of_three_is_put_back() -> None:
    """2 is blocked by a wall, 1 would enter 2's cell, 0 would enter 1's: all stay, all collide."""
    env = _env(
        """
        012#
        ....
        abc.
        """
    )
    env.reset()
    pos, rewards, arrived = env.step([E, E, E])
    assert pos == (0, 1, 2)
    assert rewards == [-2.0, -2.0, -2.0]
    assert arrived == [False] * 3


def test_train_of_three_moves() -> None:
    """Entering a cell that its occupant leaves in the same step is no collision."""
    env = _env(
        """
        012.
        abc.
        """
    )
    env.reset()
    assert env.step([E, E, E]) == ((1, 2, 3), [-1.0] * 3, [False] * 3)


def test_swap_and_same_cell_collide() -> None:
    env = _env("0.1\nb.a")
    env.reset()
    assert env.step([E, W]) == ((0, 2), [-2.0, -2.0], [False, False])  # both to the middle
    env = _env("01.\nba.")
    env.reset()
    assert env.step([E, W]) == ((0, 1), [-2.0, -2.0], [False, False])  # swap
    env.reset()
    # the standing agent is involved in the collision too
    assert env.step([E, STAY]) == ((0, 1), [-2.0, -2.0], [False, False])


def test_collision_cascade_hits_a_third_agent() -> None:
    """0 and 1 collide in the middle; 2 followed 1 into its old cell and is put back in turn."""
    env = _env(
        """
        0.12
        ....
        .ab.
        c...
        """
    )
    env.reset()
    pos, rewards, _ = env.step([E, W, W])
    assert pos == (0, 2, 3)
    assert rewards == [-2.0, -2.0, -2.0]


def test_trial_info_counts_the_steps_with_a_collision_per_trial() -> None:
    env = _env("01.\nba.")
    env.reset()
    assert env.trial_info() == {"collisions": 0}
    env.step([E, W])  # swap: two agents, one step with a collision
    assert env.trial_info() == {"collisions": 1}
    env.step([STAY, STAY])  # no collision
    env.step([E, STAY])  # the standing agent is hit: a collision
    assert env.trial_info() == {"collisions": 2}
    env.reset()
    assert env.trial_info() == {"collisions": 0}
    # a cascade of three agents is one step with a collision
    env = _env("0.12\n....\n.ab.\nc...")
    env.reset()
    env.step([E, W, W])
    assert env.trial_info() == {"collisions": 1}
    # one agent alone never collides
    env = _env("0.a")
    env.reset()
    env.step([E])
    assert env.trial_info() == {"collisions": 0}


def test_rotation_of_four_is_not_a_collision() -> None:
    """Four agents turning round a 2x2 block: no two end in one cell and no pair swaps."""
    env = _env(
        """
        01..
        32..
        abcd
        """
    )
    env.reset()
    pos, rewards, _ = env.step([E, S, W, N])
    assert pos == (1, 5, 4, 0)
    assert rewards == [-1.0] * 4


def test_walls_edges_and_other_goals_block() -> None:
    # Agent 0 is not boxed in (it goes round by the west): an unreachable goal is refused.
    env = _env(
        """
        .0#a
        .b..
        ..1.
        """
    )
    env.reset()
    assert env.step([N, S]) == ((1, 10), [-1.0, -1.0], [False, False])  # off the grid
    assert env.step([E, W]) == ((1, 9), [-1.0, -1.0], [False, False])  # wall; free
    env.reset()
    assert env.step([S, STAY])[0] == (1, 10)  # agent 1's goal is closed to agent 0
    open_env = GridWorld(env.layout, block_other_goals=False)
    open_env.reset()
    assert open_env.step([S, STAY])[0] == (5, 10)


def test_goal_finishes_and_finished_agents_stay() -> None:
    env = _env("0a.\n..1\n..b")
    env.reset()
    assert env.step([E, STAY]) == ((1, 5), [10.0, -1.0], [True, False])
    assert env.finished == [True, False] and not env.done
    # agent 0's actions are ignored now, even invalid ones, and it gets nothing
    assert env.step([99, S]) == ((1, 8), [0.0, 10.0], [False, True])
    assert env.done
    assert env.step([W, W]) == ((1, 8), [0.0, 0.0], [False, False])


def test_custom_rewards() -> None:
    env = GridWorld("0.a\n1.b", step_reward=-0.5, collision_reward=-7, goal_reward=3)
    env.reset()
    assert env.step([S, N])[1] == [-7.0, -7.0]
    assert env.step([E, STAY])[1] == [-0.5, -0.5]
    assert env.step([E, E])[1] == [3.0, -0.5]


@pytest.mark.parametrize("name", ["step_reward", "collision_reward", "goal_reward"])
def test_numpy_rewards_are_accepted(name: str) -> None:
    for value in (np.int64(-3), np.float32(0.5), np.float64(2.0)):
        env = GridWorld("0a", **{name: value})  # type: ignore[arg-type]
        got = getattr(env, name)
        assert type(got) is float and got == float(value)


@pytest.mark.parametrize("name", ["step_reward", "collision_reward", "goal_reward"])
@pytest.mark.parametrize("value", [float("nan"), float("inf"), "1", True, None])
def test_rewards_are_validated(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=f"{name} must be a finite number"):
        GridWorld("0a", **{name: value})  # type: ignore[arg-type]


def test_step_validates_actions() -> None:
    env = _env("0.a\n1.b")
    env.reset()
    with pytest.raises(ValueError, match="expected 2 actions, got 3"):
        env.step([0, 0, 0])
    for bad in (5, -1):
        with pytest.raises(
            ValueError, match=rf"action of agent 1 must be in range\(5\), got {bad}"
        ):
            env.step([0, bad])
    # a rejected step changes nothing
    assert env.positions == (0, 3)
    assert env.step(np.array([0, 0])) == ((1, 4), [-1.0, -1.0], [False, False])


def test_docstring_example_and_render() -> None:
    env = GridWorld("0.a\n1.b")
    assert env.reset() == (0, 3)
    assert env.step([0, 0]) == ((1, 4), [-1.0, -1.0], [False, False])
    assert env.render() == ".0a\n.1b"
    assert env.step([0, 0]) == ((2, 5), [10.0, 10.0], [True, True])
    assert env.render() == "..0\n..1"


@pytest.mark.parametrize("name", ["a", "b", "c"])
def test_paper_worlds_parse(name: str) -> None:
    env = paper_world(name)
    assert env.n_agents == 2
    assert env.state_sizes == ((36, 36) if name == "c" else (25, 25))
    assert Layout.parse(env.layout.render()) == env.layout


# -- layout errors ------------------------------------------------------------------------------


def _error(text: str) -> str:
    with pytest.raises(ValueError) as info:
        Layout.parse(text)
    return str(info.value)


@given(text=st.text(alphabet=" \n\t", max_size=20))
def test_empty_layout(text: str) -> None:
    assert "layout is empty" in _error(text)


@given(spec=hyp.layout_specs(), data=st.data())
def test_layout_without_agents(spec: hyp.LayoutSpec, data: st.DataObject) -> None:
    keep_goals = data.draw(st.booleans())
    grid = [
        "".join(ch if ch in ".#" or (keep_goals and ch.isalpha()) else "." for ch in row)
        for row in spec.grid
    ]
    assert "layout has no agent" in _error("\n".join(grid))


@given(spec=hyp.layout_specs(), data=st.data())
def test_agent_without_goal(spec: hyp.LayoutSpec, data: st.DataObject) -> None:
    i = data.draw(st.integers(0, spec.n_agents - 1))
    msg = _error("\n".join(spec.with_cell(*spec.goals[i], ".")))
    assert f"agent {i} at {at(*spec.starts[i])} has no goal" in msg
    assert f"'{'abcdefghij'[i]}'" in msg


@given(spec=hyp.layout_specs(), data=st.data())
def test_goal_without_agent(spec: hyp.LayoutSpec, data: st.DataObject) -> None:
    i = data.draw(st.integers(0, spec.n_agents - 1))
    letter = "abcdefghij"[i]
    msg = _error("\n".join(spec.with_cell(*spec.starts[i], ".")))
    assert f"goal '{letter}' at {at(*spec.goals[i])} has no agent" in msg


@given(spec=hyp.layout_specs(), data=st.data())
def test_digit_twice(spec: hyp.LayoutSpec, data: st.DataObject) -> None:
    free = spec.cells(".#")
    if not free:
        free = [spec.goals[-1]]  # overwrite a goal: the duplicate is found while reading
    cell = data.draw(st.sampled_from(free))
    i = data.draw(st.integers(0, spec.n_agents - 1))
    msg = _error("\n".join(spec.with_cell(*cell, str(i))))
    first, second = sorted([spec.starts[i], cell])
    assert f"agent {i} starts twice: at {at(*first)} and at {at(*second)}" in msg


@given(spec=hyp.layout_specs(), data=st.data())
def test_letter_twice(spec: hyp.LayoutSpec, data: st.DataObject) -> None:
    free = spec.cells(".#") or [spec.starts[-1]]
    cell = data.draw(st.sampled_from(free))
    i = data.draw(st.integers(0, spec.n_agents - 1))
    letter = "abcdefghij"[i]
    msg = _error("\n".join(spec.with_cell(*cell, letter)))
    first, second = sorted([spec.goals[i], cell])
    assert f"goal '{letter}' appears twice: at {at(*first)} and at {at(*second)}" in msg


@given(spec=hyp.layout_specs(min_agents=2), data=st.data())
def test_ragged_rows(spec: hyp.LayoutSpec, data: st.DataObject) -> None:
    if spec.height == 1:
        rows = [*spec.grid, "." * (spec.width + 1)]
        r = 1
    else:
        r = data.draw(st.integers(1, spec.height - 1))
        length = data.draw(st.integers(1, spec.width + 3).filter(lambda x: x != spec.width))
        row = (spec.grid[r] + "...")[:length]
        rows = [*spec.grid[:r], row, *spec.grid[r + 1 :]]
    msg = _error("\n".join(rows))
    assert f"row {r + 1} has {len(rows[r])} cells, row 1 has {spec.width}" in msg


UNKNOWN = st.characters(
    exclude_categories=("Cs", "Zs", "Zl", "Zp", "Cc"), exclude_characters=".#abcdefghij0123456789"
).filter(lambda ch: not ch.isspace())


@given(spec=hyp.layout_specs(), ch=UNKNOWN, data=st.data())
def test_unknown_character(spec: hyp.LayoutSpec, ch: str, data: st.DataObject) -> None:
    free = spec.cells(".#") or [spec.goals[-1]]
    cell = data.draw(st.sampled_from(free))
    msg = _error("\n".join(spec.with_cell(*cell, ch)))
    assert f"unknown character {ch!r} at {at(*cell)}" in msg
    assert "allowed" in msg and "'.' free" in msg


def test_space_inside_a_row_is_an_unknown_character() -> None:
    assert "unknown character ' ' at row 1, column 2" in _error("0 a\n1.b")


@given(spec=hyp.layout_specs(max_agents=4), data=st.data())
def test_non_contiguous_agent_numbers(spec: hyp.LayoutSpec, data: st.DataObject) -> None:
    n = spec.n_agents
    i = n - 1
    k = data.draw(st.integers(n, 9))
    grid = spec.with_cell(*spec.starts[i], str(k))
    grid = hyp.LayoutSpec(grid, spec.starts, spec.goals).with_cell(*spec.goals[i], "abcdefghij"[k])
    msg = _error("\n".join(grid))
    assert f"agents must be numbered 0..{n - 1}; agent {i} is missing" in msg
    assert f"agent {k} is at {at(*spec.starts[i])}" in msg


def test_layout_errors_fixed_examples() -> None:
    assert _error("") == "layout is empty: give at least one row of cells"
    assert _error("..\n#.") == "layout has no agent: place agents with the digits 0-9"
    assert _error("0..") == "agent 0 at row 1, column 1 has no goal: add 'a'"
    assert _error("0a.b") == "goal 'b' at row 1, column 4 has no agent: add '1'"
    assert _error("0.0\nab.") == ("agent 0 starts twice: at row 1, column 1 and at row 1, column 3")
    assert _error("0a.\n.a.") == (
        "goal 'a' appears twice: at row 1, column 2 and at row 2, column 2"
    )
    assert _error("0.a\n..") == "layout rows differ in length: row 2 has 2 cells, row 1 has 3"
    assert _error("0xa").startswith("unknown character 'x' at row 1, column 2; allowed:")
    assert _error("0kA").startswith("unknown character 'k' at row 1, column 2")
    assert _error("0.a\n2.c").startswith("agents must be numbered 0..1; agent 1 is missing")
    with pytest.raises(TypeError, match="layout must be a string"):
        Layout.parse(["0a"])  # type: ignore[arg-type]


def test_indentation_and_blank_lines_are_ignored() -> None:
    lay = Layout.parse(
        """

            0.a
            1#b

        """
    )
    assert (lay.height, lay.width, lay.starts, lay.goals) == (2, 3, (0, 3), (2, 5))
    assert lay.obstacles == frozenset({4})
    # columns in messages count from the dedented text
    assert "row 2, column 2" in _error("\n    0.a\n    1xb\n")
