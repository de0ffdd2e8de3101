"""The solo phase of CQ-learning pinned where mutation testing found it loosely tested.

Pinned here: the defaults and bounds of :func:`record_solo_reference` (seed 0, step cap 1000,
``trials`` and ``max_steps`` from 1), the solo learner as the module docs describe it (one-step
Q-learning, constant ε-greedy, ties broken at random, generator ``[seed, 7919, agent]``), the
mapping of the reference to the run's state numbers, what :func:`solo_world` keeps and closes
(also for a world without ``rules()``), and the keywords :meth:`SoloCQDetector.from_context`
hands on. Worlds are tiny so that the file runs in well under a second.

In asf's grid worlds action 0 moves east; rewards are -1 a step and +10 at the goal.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from asf.components import BuildContext
from asf.detectors.cq import RewardReference
from asf.detectors.cq_solo import (
    SOLO_LEARNING,
    SoloCQDetector,
    record_solo_reference,
    solo_world,
)
from asf.envs import GridWorld
from asf.envs.gridworld import Layout
from asf.stats import UpdateStats
from asf.strategies import FocusMap

#: Two agents, two rows; agent 0 from cell 0 to its goal at cell 3, agent 1 from 4 to 7.
TWO_ROWS = """
0..a
1..b
"""

EAST = 0


def total_rewards(ref: RewardReference) -> int:
    """How many rewards the reference holds (one per solo step)."""
    return sum(ref.get(s, a)[0] for s, a in ref.pairs())  # type: ignore[index]


# -- record_solo_reference: defaults and bounds ----------------------------------------------------


def test_default_seed_is_zero() -> None:
    env = GridWorld(TWO_ROWS)
    default = record_solo_reference(env, 0, 3).to_dict()
    assert default == record_solo_reference(env, 0, 3, seed=0).to_dict()
    # the comparison means something: another seed explores differently
    assert default != record_solo_reference(env, 0, 3, seed=1).to_dict()


def test_default_step_cap_is_1000() -> None:
    """A corridor of 100 cells: the learner starts at 0 everywhere, so every untried action
    looks best and the first trial wanders far longer than 1000 steps; capped at the default
    1000 steps, it records exactly 1000 rewards (one per step)."""
    env = GridWorld("0" + "." * 98 + "a")
    assert total_rewards(record_solo_reference(env, 0, 1, max_steps=5000)) > 1000
    assert total_rewards(record_solo_reference(env, 0, 1)) == 1000


def test_one_trial_and_one_step_are_allowed() -> None:
    env = GridWorld(TWO_ROWS)
    # three trials of one step each: three rewards, all from the start cell 0
    ref = record_solo_reference(env, 0, 3, max_steps=1)
    assert total_rewards(ref) == 3 and {s for s, _a in ref.pairs()} == {0}
    # one trial runs to the goal: the last step moves east from cell 2 into the goal
    ref = record_solo_reference(env, 0, 1)
    assert ref.get(2, EAST) == (1, 10.0, 0.0)


@pytest.mark.parametrize(
    ("kwargs", "field"), [({"trials": 0}, "trials"), ({"max_steps": 0}, "max_steps")]
)
def test_bounds_are_refused_by_name(kwargs: dict[str, int], field: str) -> None:
    args: dict[str, Any] = {"trials": 2, **kwargs}
    with pytest.raises(ValueError, match=field):
        record_solo_reference(GridWorld(TWO_ROWS), 0, **args)


# -- the solo learner, as the module docs describe it ---------------------------------------------


def documented_solo_phase(
    env: GridWorld, agent: int, trials: int, seed: int
) -> dict[Any, list[float]]:
    """The solo phase written from the module docs: one-step Q-learning (α 0.1, γ 1) from zero
    values, constant ε = 0.1 (one uniform draw per step; below ε an action drawn uniformly),
    otherwise greedy with ties between best actions broken by a uniform draw among them; the
    generator is ``default_rng([seed, 7919, agent])``; the rewards of every (state, action)."""
    solo = solo_world(env, agent)
    n_act = solo.n_actions[0]
    q = [[0.0] * n_act for _ in range(solo.state_sizes[0])]
    rng = np.random.default_rng([seed, 7919, agent])
    seen: dict[Any, list[float]] = {}
    for _ in range(trials):
        (s,) = solo.reset()
        for _ in range(1000):
            if rng.random() < 0.1:
                a = int(rng.integers(n_act))
            else:
                top = max(q[s])
                best = [b for b in range(n_act) if q[s][b] == top]
                a = best[0] if len(best) == 1 else best[int(rng.integers(len(best)))]
            (nxt,), (r,), (done,) = solo.step([a])[:3]
            seen.setdefault((s, a), []).append(r)
            target = r if done else r + 1.0 * max(q[nxt])
            q[s][a] += 0.1 * (target - q[s][a])
            s = nxt
            if done:
                break
    return seen


def start_on_goal() -> GridWorld:
    """4x4, no stay action, the agent starting on its own goal (cell 5, inside the grid; a
    Layout built in Python may say so): every trial leaves the goal and comes back, so the
    goal's own values are learnt too, and a trial's last update must still target the goal
    reward alone (not the reward plus the goal's best value)."""
    lay = Layout(height=4, width=4, obstacles=frozenset(), starts=(5,), goals=(5,))
    return GridWorld(lay, stay=False)


@pytest.mark.parametrize(
    ("world", "agent", "trials", "seed"),
    [
        (lambda: GridWorld(TWO_ROWS), 0, 20, 0),
        (lambda: GridWorld(TWO_ROWS), 1, 20, 0),  # agent 1's cells are 4..7 alone too
        (lambda: GridWorld(TWO_ROWS), 0, 20, 5),
        (start_on_goal, 0, 100, 1),
    ],
)
def test_solo_phase_is_the_documented_learner(
    world: Any, agent: int, trials: int, seed: int
) -> None:
    assert SOLO_LEARNING == {"alpha": 0.1, "gamma": 1.0, "lam": 0.0, "epsilon": 0.1}
    env = world()
    ref = record_solo_reference(env, agent, trials, seed)
    expected = documented_solo_phase(env, agent, trials, seed)
    assert ref.pairs() == sorted(expected)
    rows = ref.to_dict()["pairs"]
    for pair, rewards in expected.items():
        # every reward alone is -1 or +10: the sums are exact
        assert rows[ref.pairs().index(pair)][2:4] == [len(rewards), sum(rewards)]


# -- the run's state numbers ----------------------------------------------------------------------


def test_single_agent_world() -> None:
    """A world with one agent is its own solo world: five trials, each ending with the move
    east from cell 2 into the goal at cell 3."""
    env = GridWorld("0..a")
    ref = record_solo_reference(env, 0, 5)
    assert ref.get(2, EAST) == (5, 10.0, 0.0)
    assert {s for s, _a in ref.pairs()} <= {0, 1, 2}


def test_reference_is_renumbered_when_the_solo_world_numbers_cells_differently() -> None:
    """``free_states`` numbers free cells only. Run (cells 0 and 4 are obstacles): cells
    1 2 3 5 6 7 are states 0..5. Agent 1's solo world also closes agent 0's goal (cell 3): its
    cells 1 2 5 6 7 are solo states 0..4, so cell 6 is solo state 3 but run state 4. Every trial
    ends with the move east from cell 6 into the goal at cell 7."""
    env = GridWorld("#0.a\n#1.b", free_states=True)
    assert [env.cell_of(s) for s in range(env.state_sizes[1])] == [1, 2, 3, 5, 6, 7]
    ref = record_solo_reference(env, 1, 4)
    assert ref.get(4, EAST) == (4, 10.0, 0.0)  # run state 4 = cell 6, with its statistics
    assert ref.get(3, EAST) != (4, 10.0, 0.0)
    # run state 2 is cell 3, closed to agent 1 alone: never visited
    assert all(s != 2 for s, _a in ref.pairs())
    rewards = {ref.get(s, a)[1] for s, a in ref.pairs()}  # type: ignore[index]
    assert rewards == {-1.0, 10.0}


def test_reference_is_renumbered_when_only_the_solo_world_skips_a_cell() -> None:
    """No obstacle: the run numbers every cell, state = cell 0..5. Agent 1's solo world closes
    agent 0's goal (cell 2), so its cells 0 1 3 4 5 are solo states 0..4: solo state 2 is cell 3.
    Every trial ends with the move east from cell 4 into agent 1's goal at cell 5 -- run state 4,
    solo state 3. (A regression: the shortcut for an unchanged numbering compared a cell with its
    run state, which holds for every cell here, and kept the solo numbering.)"""
    env = GridWorld("0.a\n1.b", free_states=True)
    assert [env.cell_of(s) for s in range(env.state_sizes[1])] == [0, 1, 2, 3, 4, 5]
    ref = record_solo_reference(env, 1, 5)
    assert ref.get(4, EAST) == (5, 10.0, 0.0)
    # cell 2 (run state 2) is closed to agent 1 alone, and cell 5 is its goal: never left
    assert {s for s, _a in ref.pairs()} <= {0, 1, 3, 4}


def test_reference_is_renumbered_when_every_solo_state_moves() -> None:
    """No obstacle; agent 0's goal is cell 0, which agent 1's solo world closes: solo state k is
    cell k + 1, run state k is cell k -- no state keeps its number. Every trial ends with the
    move east from cell 4 (run state 4, solo state 3) into agent 1's goal at cell 5."""
    env = GridWorld("a0.\n1.b", free_states=True)
    assert solo_world(env, 1).cell_of(0) == 1
    ref = record_solo_reference(env, 1, 5)
    assert ref.get(4, EAST) == (5, 10.0, 0.0)
    assert all(s != 0 for s, _a in ref.pairs())  # cell 0 is closed to agent 1 alone


# -- solo_world -----------------------------------------------------------------------------------


def test_another_agents_goal_on_the_own_start_stays_open() -> None:
    """Agent 1's goal is agent 0's start (a Layout built in Python may say so): the solo world of
    agent 0 never closes its own start or goal."""
    env = GridWorld(Layout(height=1, width=3, obstacles=frozenset(), starts=(0, 2), goals=(2, 0)))
    solo = solo_world(env, 0)
    assert solo.layout.obstacles == frozenset()
    assert (solo.layout.starts, solo.layout.goals) == ((0,), (2,))


class _WorldWithoutRules(GridWorld):
    """A grid world without a ``rules()`` method (as a world predating it)."""

    rules = None  # type: ignore[assignment]


def test_rules_are_copied_from_attributes_without_a_rules_method() -> None:
    env = _WorldWithoutRules(
        TWO_ROWS, step_reward=-3.0, goal_reward=5.0, collision_reward=-4.0, stay=False
    )
    solo = solo_world(env, 0)
    assert type(solo) is GridWorld and solo.n_agents == 1
    assert (solo.step_reward, solo.goal_reward, solo.collision_reward) == (-3.0, 5.0, -4.0)
    assert solo.bump_reward == -3.0 and solo.stay is False and solo.n_actions == (4,)
    assert solo.block_other_goals is True and 3 + 4 in solo.layout.obstacles  # agent 1's goal


# -- SoloCQDetector.from_context ------------------------------------------------------------------


def context(env: GridWorld, agent: int = 0) -> BuildContext:
    return BuildContext(env, agent, focus=FocusMap(agent, env.state_sizes))


def test_from_context_records_with_the_given_trials_and_seed() -> None:
    env = GridWorld(TWO_ROWS)
    det = SoloCQDetector.from_context(context(env, 1), solo_trials=5, solo_seed=3)
    expected = record_solo_reference(env, 1, 5, 3).to_dict()
    assert det.reference is not None and det.reference.to_dict() == expected
    assert (det.solo_trials, det.solo_seed) == (5, 3)
    # the comparison means something: the defaults (100 trials, seed 0) give another reference
    assert expected != record_solo_reference(env, 1, 5, 0).to_dict()
    assert total_rewards(det.reference) < total_rewards(record_solo_reference(env, 1, 100, 3))


def test_from_context_defaults_are_100_trials_seed_0() -> None:
    env = GridWorld(TWO_ROWS)
    det = SoloCQDetector.from_context(context(env))
    assert det.reference is not None
    assert det.reference.to_dict() == record_solo_reference(env, 0, 100, 0).to_dict()
    # 100 trials: the goal (from cell 2, east) is reached once per trial
    assert det.reference.get(2, EAST) == (100, 10.0, 0.0)


def test_from_context_allows_one_trial() -> None:
    env = GridWorld(TWO_ROWS)
    det = SoloCQDetector.from_context(context(env), solo_trials=1)
    assert det.reference is not None and det.reference.get(2, EAST) == (1, 10.0, 0.0)


def test_from_context_tests_the_focus_local_state_of_a_key() -> None:
    """The detector maps keys to local states with the focus: with agent 1 seen everywhere,
    key 8 * 1 + 5 = 13 is own state 1. Two rewards -2 against a reference of -1 at (1, east)
    differ exactly (both constant): the verdict names state 1."""
    env = GridWorld(TWO_ROWS)
    focus = FocusMap(0, env.state_sizes, seen=[(1,)] * 8)
    assert focus.local_state(13) == 1
    ref = RewardReference.from_samples([(1, EAST, -1.0)] * 2)
    det = SoloCQDetector.from_context(BuildContext(env, 0, focus=focus), reference=ref, window=2)
    stats = UpdateStats(0.1, 1, key=13, action=EAST, reward=-2.0)
    assert det.observe(stats) is None
    v = det.observe(stats)
    assert v is not None and v.states == frozenset({1})
