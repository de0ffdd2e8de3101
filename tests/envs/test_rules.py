"""GridWorld's rule options and the ``cq`` preset (hand-worked transitions)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asf.envs import RULE_PRESETS, GridWorld, paper_world, parse_rules, world
from tests import hyp

E, S, W, N, STAY = range(5)


_layout = hyp.cell_layout


def test_defaults_are_todays_rules() -> None:
    env = paper_world("b")
    assert env.rules() == {
        "stay": True,
        "swaps": False,
        "collision": "revert",
        "step_reward": -1.0,
        "bump_reward": -1.0,
        "collision_reward": -2.0,
        "goal_reward": 10.0,
        "wait_reward": 0.0,
        "shared_goal": False,
        "block_other_goals": True,
        "free_states": False,
    }
    assert env.default_rules
    assert env.state_sizes == (25, 25) and env.n_actions == (5, 5)
    assert paper_world("c").state_sizes == (36, 36)
    assert type(env).step is GridWorld.step and "step" not in vars(env)  # the fast path


def test_no_stay_has_four_actions() -> None:
    env = GridWorld("0.a\n1.b", stay=False)
    assert env.n_actions == (4, 4)
    env.reset()
    with pytest.raises(ValueError, match=r"range\(4\)"):
        env.step([STAY, E])


def test_swaps_allowed_or_not() -> None:
    text = "01..\nab.."
    env = GridWorld(text, block_other_goals=False)
    env.reset()
    assert env.step([E, W]) == ((0, 1), [-2.0, -2.0], [False, False])
    env = GridWorld(text, swaps=True, block_other_goals=False)
    env.reset()
    assert env.step([E, W]) == ((1, 0), [-1.0, -1.0], [False, False])


def test_bump_reward() -> None:
    env = GridWorld("0#a.\n1..b", bump_reward=-3.0)
    env.reset()
    # agent 0 into the obstacle, agent 1 off the grid: bumps; stay is an ordinary step
    assert env.step([E, S]) == ((0, 4), [-3.0, -3.0], [False, False])
    assert env.step([STAY, E]) == ((0, 5), [-1.0, -1.0], [False, False])


def test_collision_stay_hits_only_the_first_round() -> None:
    # 0 and 2 both go to the middle cell; 1, following 0 ... no: 1 moves into 0's cell
    text = "1.0.2\nc.a.b"
    # agents 0 (col 2) and 2 (col 4) meet at col 3; agent 1 (col 0) moves east to col 1: free.
    env = GridWorld(text, collision="stay", bump_reward=-5.0)
    env.reset()
    assert env.step([E, E, W]) == ((2, 1, 4), [-2.0, -1.0, -2.0], [False, False, False])
    # a chain: 0 and 2 collide at col 3, 1 follows 0 into col 2 and is blocked (a bump)
    env = GridWorld("..10.2\n...cab", collision="stay", bump_reward=-5.0, block_other_goals=False)
    env.reset()
    assert env.step([E, E, W]) == ((3, 2, 5), [-2.0, -5.0, -2.0], [False, False, False])
    env = GridWorld("..10.2\n...cab", collision="revert", bump_reward=-5.0, block_other_goals=False)
    env.reset()
    assert env.step([E, E, W]) == ((3, 2, 5), [-2.0, -2.0, -2.0], [False, False, False])


def test_thin_walls_block_moves() -> None:
    lay = _layout(["...", "..."], [(0, 0), (1, 2)], [(0, 2), (1, 0)], walls=[((0, 0), (0, 1))])
    env = GridWorld(lay, bump_reward=-4.0, block_other_goals=False)
    env.reset()
    assert env.step([E, W]) == ((0, 4), [-4.0, -1.0], [False, False])
    assert lay.unreachable() == []
    walled = _layout(
        ["..", ".."], [(0, 0), (1, 1)], [(0, 1), (1, 0)], walls=[((0, 0), (0, 1)), ((0, 0), (1, 0))]
    )
    assert walled.unreachable() == [0]
    with pytest.raises(ValueError, match="cannot reach"):
        GridWorld(walled)
    with pytest.raises(ValueError, match="adjacent"):
        _layout(["..."], [(0, 0)], [(0, 2)], walls=[((0, 0), (0, 2))])


def test_starts_on_goals_and_shared_goals() -> None:
    # agent 0 starts on agent 1's goal and vice versa; agents 1 and 2 share a goal
    lay = _layout(["....", "...."], [(0, 0), (0, 3), (1, 3)], [(0, 3), (0, 0), (0, 0)])
    env = GridWorld(lay, block_other_goals=False, swaps=True)
    assert env.reset() == (0, 3, 7)
    env.step([E, W, N])  # 0 -> 1, 1 -> 2; 2 north into 3? 3 is free after 1 leaves
    assert env.positions == (1, 2, 3)
    env.step([E, W, STAY])  # swap: allowed
    assert env.positions == (2, 1, 3)
    env.step([E, W, W])  # 0 reaches its goal 3? no: 3 is taken by 2 -> agent 2 moves to 2
    # (0 and 2 would share cell ... resolved by the rules; only check exclusivity)
    pos = env.positions
    assert len(set(pos)) == 3


def test_shared_goal_cell_holds_its_agents() -> None:
    lay = _layout(["..."], [(0, 0), (0, 2)], [(0, 1), (0, 1)])
    env = GridWorld(lay)
    env.reset()
    assert env.step([E, W]) == ((1, 1), [10.0, 10.0], [True, True])


def test_free_states_number_free_cells() -> None:
    text = "0.a\n#.#\n1.b"
    env = GridWorld(text, free_states=True)
    assert env.state_sizes == (7, 7)
    assert [env.cell_of(s) for s in range(7)] == [0, 1, 2, 4, 6, 7, 8]
    assert env.reset() == (0, 4)
    assert env.step([E, E]) == ((1, 5), [-1.0, -1.0], [False, False])
    assert env.positions == (1, 7)
    assert env.render() == ".0a\n#.#\n.1b"
    assert env.step([S, N]) == ((1, 5), [-2.0, -2.0], [False, False])  # both into cell 4
    assert env.step([E, E]) == ((2, 6), [10.0, 10.0], [True, True])
    cells = GridWorld(text)
    assert cells.state_sizes == (9, 9) and cells.reset() == (0, 6)


def test_rules_are_validated() -> None:
    with pytest.raises(ValueError, match="unknown rules"):
        GridWorld("0.a", rules="nope")
    with pytest.raises(ValueError, match="collision must be one of"):
        GridWorld("0.a", collision="bounce")
    with pytest.raises(ValueError, match="stay must be true or false"):
        GridWorld("0.a", stay=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="bump_reward must be a finite number"):
        GridWorld("0.a", bump_reward=float("inf"))


def test_preset_and_overrides() -> None:
    env = GridWorld("0.a\n1.b", rules="cq")
    assert env.rules() == RULE_PRESETS["cq"]
    assert GridWorld("0.a\n1.b", rules="cq", collision_reward=-3.0).collision_reward == -3.0
    assert GridWorld("0.a\n1.b", rules="default").rules() == GridWorld("0.a\n1.b").rules()


# -- the cq preset against the peer's per-step rewards (tkujiraski/MARL, MultiMaze.env_update) --


def test_cq_collision_both_stay_minus_10() -> None:
    # two agents into one cell: both stay where they were, -10 each
    env = GridWorld("0.1\n.ab", rules="cq")
    env.reset()
    assert env.step([E, W]) == ((0, 2), [-10.0, -10.0], [False, False])
    # into a cell whose agent bumps (stays): also a collision, both -10
    env = GridWorld("01.\nba.", rules="cq")
    env.reset()
    assert env.step([E, N]) == ((0, 1), [-10.0, -10.0], [False, False])


def test_cq_bump_and_step_minus_1_and_swaps() -> None:
    env = GridWorld("0#a\n1.b", rules="cq")
    env.reset()  # free states: 0 -> 0, 2 -> 1, 3 -> 2, 4 -> 3, 5 -> 4
    # agent 0 east into the obstacle (-1, stays), agent 1 south off the grid (-1, stays)
    assert env.step([E, S]) == ((0, 2), [-1.0, -1.0], [False, False])
    # a swap is no collision: 0 goes south, 1 north
    assert env.step([S, N]) == ((2, 0), [-1.0, -1.0], [False, False])


def test_cq_shared_goal_reward() -> None:
    # ISR-like: each starts on the other's goal; the goal reward (0) comes only when both are
    # home, an agent home early waits (0 per step) and its actions are ignored
    lay = _layout(["....."], [(0, 1), (0, 3)], [(0, 0), (0, 4)])
    env = GridWorld(lay, rules="cq")
    env.reset()
    assert env.step([W, W]) == ((0, 2), [-1.0, -1.0], [False, False])  # 0 home, not done
    assert env.step([E, E]) == ((0, 3), [0.0, -1.0], [False, False])  # 0 waits: 0, ignored
    assert env.step([E, E]) == ((0, 4), [0.0, 0.0], [True, True])  # both home: goal 0 each
    assert env.done
    # Tunnel2Goal-like: one goal cell for both; the second arrival ends the trial
    lay = _layout(["..."], [(0, 0), (0, 2)], [(0, 1), (0, 1)])
    env = GridWorld(lay, rules="cq")
    env.reset()
    assert env.step([E, S]) == ((1, 2), [-1.0, -1.0], [False, False])
    assert env.step([E, W]) == ((1, 1), [0.0, 0.0], [True, True])


def test_cq_collision_with_a_waiting_agent() -> None:
    lay = _layout(["...."], [(0, 1), (0, 3)], [(0, 0), (0, 2)])
    env = GridWorld(lay, rules="cq")
    env.reset()
    assert env.step([W, N]) == ((0, 3), [-1.0, -1.0], [False, False])  # 0 home; 1 bumps
    env2 = GridWorld(_layout(["...."], [(0, 1), (0, 3)], [(0, 0), (0, 1)]), rules="cq")
    env2.reset()
    env2.step([W, W])  # 0 home at 0, 1 to 2
    assert env2.step([E, W]) == ((0, 1), [0.0, 0.0], [True, True])
    env3 = GridWorld(_layout(["...."], [(0, 1), (0, 2)], [(0, 0), (0, 3)]), rules="cq")
    env3.reset()
    env3.step([W, W])  # 0 home at 0; 1 moves to 1
    # 1 moves west into the waiting agent 0: both stay, -10 each (the peer's rule)
    assert env3.step([E, W]) == ((0, 1), [-10.0, -10.0], [False, False])


def test_isr_under_cq_is_the_peers_world() -> None:
    env = world("isr")
    assert env.rules() == RULE_PRESETS["cq"]
    assert env.state_sizes == (43, 43) and env.n_actions == (4, 4)
    assert env.layout.coords(env.layout.starts[0]) == (6, 3)
    assert env.layout.coords(env.layout.goals[0]) == (7, 0)
    assert env.layout.starts == env.layout.goals[::-1]
    # --rules default gives asf's own rules on the same grid
    own = world("isr", rules="default")
    assert own.state_sizes == (90, 90) and own.n_actions == (5, 5)


@settings(max_examples=80, deadline=None)
@given(spec=hyp.layout_specs(), block=st.booleans(), data=st.data())
def test_the_general_step_agrees_with_the_fast_one(
    spec: hyp.LayoutSpec, block: bool, data: st.DataObject
) -> None:
    """Under the default rules the general step (used by any other rules) is the fast one."""
    try:
        fast = GridWorld(spec.text, block_other_goals=block)
    except ValueError:
        return
    general = GridWorld(spec.text, block_other_goals=block)
    assert "step" not in vars(fast)
    fast.reset()
    general.reset()
    for joint in data.draw(hyp.action_sequences(fast.n_agents)):
        assert general._step_rules(list(joint)) == fast.step(list(joint))
        assert general.trial_info() == fast.trial_info()
        if fast.done:
            break


# -- rules strings: a preset, KEY=VALUE overrides, or both ------------------------------------


def test_a_rules_string_is_a_preset_overrides_or_both() -> None:
    assert parse_rules("default") == {}
    assert parse_rules("cq") == RULE_PRESETS["cq"]
    assert parse_rules("goal_reward=100") == {"goal_reward": 100.0}
    assert parse_rules(" stay = false , collision=stay,bump_reward=none") == {
        "stay": False,
        "collision": "stay",
        "bump_reward": None,
    }
    both = parse_rules("cq,collision_reward=-5")
    assert both == {**RULE_PRESETS["cq"], "collision_reward": -5.0}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("nope", "unknown rules 'nope' (first item of 'nope'); allowed: a preset (cq, default)"),
        ("goal_reward=1,cq", "unknown rules 'cq' (item 'cq' of 'goal_reward=1,cq')"),
        ("teleport=1", "unknown rule 'teleport' in rules 'teleport=1'; allowed: block_other"),
        ("goal_reward=abc", "rule goal_reward must be a finite number, got 'abc'"),
        ("goal_reward=inf", "rule goal_reward must be a finite number, got 'inf'"),
        ("goal_reward=", "rule goal_reward must be a finite number, got ''"),
        ("stay=1", "rule stay must be true or false, got '1'"),
        ("collision=bounce", "rule collision must be one of revert, stay, got 'bounce'"),
        ("goal_reward=1,goal_reward=2", "rule 'goal_reward' given twice"),
        ("", "unknown rules ''"),
    ],
)
def test_a_bad_rules_string_names_what_is_wrong(text: str, message: str) -> None:
    with pytest.raises(ValueError) as info:
        parse_rules(text)
    assert message in str(info.value)
    with pytest.raises(ValueError):
        GridWorld("0.a", rules=text)


@given(goal=st.integers(-1000, 1000), step=st.integers(-50, 50))
@settings(max_examples=40, deadline=None)
def test_overrides_change_those_options_and_no_other(goal: int, step: int) -> None:
    env = world("b", rules=f"goal_reward={goal},step_reward={step}")
    base = world("b")
    assert env.goal_reward == goal and env.step_reward == step
    assert env.bump_reward == step  # bump_reward None: the step reward
    changed = {"goal_reward", "step_reward", "bump_reward"}
    assert {k: v for k, v in env.rules().items() if k not in changed} == {
        k: v for k, v in base.rules().items() if k not in changed
    }


def test_overrides_apply_on_top_of_a_peer_worlds_own_rules_and_a_preset_replaces_them() -> None:
    isr = world("isr")
    tweaked = world("isr", rules="collision_reward=-3")
    assert tweaked.collision_reward == -3.0 and tweaked.stay is isr.stay is False
    assert {k: v for k, v in tweaked.rules().items() if k != "collision_reward"} == {
        k: v for k, v in isr.rules().items() if k != "collision_reward"
    }
    replaced = world("isr", rules="default,goal_reward=5")
    assert replaced.stay is True and replaced.goal_reward == 5.0 and replaced.swaps is False
