"""Expansion maps and greedy policies (:mod:`asf.experiments.maps`): the data on hand-worked
cases and random foci, the pictures, the files, and what is refused."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from tests import extras

extras.need("matplotlib")

from hypothesis import given
from hypothesis import strategies as st
from matplotlib.collections import PathCollection
from matplotlib.quiver import Quiver

from asf.agent import Agent, ExpansionEvent
from asf.detectors.never import NeverDetector
from asf.envs import ACTIONS, GridWorld, paper_world
from asf.experiments import (
    PlotDependencyError,
    RunSpec,
    make_agents,
    run_one,
    run_trials,
)
from asf.experiments.maps import (
    ExpansionMap,
    MapError,
    PolicyMap,
    components_seen,
    draw_expansion_maps,
    draw_policy,
    expansion_map,
    greedy_policy,
    map_file_names,
    trained_agents,
    write_maps,
)
from asf.learners.qlambda import QLambda
from asf.stats import Verdict
from asf.strategies import ComponentFocus, FocusMap, StateFocus
from asf.strategies.base import JointState
from tests import hyp

#: World (b): the passage is cell 12 (row 2, column 2), between cells 7 above and 17 below.
PASSAGE, ABOVE, BELOW = 12, 7, 17
#: Three agents on a 3x3 grid, each in its own row.
THREE = """
0.a
1.b
2.c
"""


def _expand(agent: Agent, verdict: Verdict, trial: int) -> None:
    """Expand ``agent``'s focus on ``verdict`` as :class:`Agent` does, as if in ``trial``."""
    before = agent.focus.n_keys
    refinement = agent.focus.expand(verdict)
    assert refinement is not None
    agent.learner.refine(refinement)
    agent.expansions.append(
        ExpansionEvent(
            agent.index, trial, 1, 0, before, agent.focus.n_keys, refinement.describe(), "test"
        )
    )


def _cells(mask: np.ndarray) -> set[int]:
    return {int(c) for c in np.flatnonzero(mask)}


# --- expansion maps: hand-worked ----------------------------------------------------------


def test_single_agent_learning_never_sees_anyone() -> None:
    env = paper_world("b")
    agents = make_agents(env, "single")
    run_trials(env, agents, 5, np.random.default_rng(0))
    for a in agents:
        m = expansion_map(a, env)
        assert m.agent == a.index
        assert not m.seen.any() and not m.expanded.any()
        assert (m.trial == -1).all() and (m.count == 0).all()


def test_full_state_sees_the_other_agent_in_every_state() -> None:
    env = paper_world("b")
    m = expansion_map(make_agents(env, "full")[1], env)
    assert m.seen[0].all() and not m.seen[1].any()
    assert (m.count == 1).all()


def test_one_leap_sees_everyone_everywhere_with_the_trial_of_its_expansion() -> None:
    env = paper_world("b")
    agents = make_agents(env, "asf", {"w": 16})
    before = [expansion_map(a, env) for a in agents]
    assert not any(m.expanded.any() for m in before)
    res = run_trials(env, agents, 40, np.random.default_rng(3))
    assert res.expansions, "the run must expand for this test to mean anything"
    for a in agents:
        m = expansion_map(a, env)
        mine = [e for e in res.expansions if e.agent == a.index]
        if not mine:
            assert not m.expanded.any()
            continue
        (event,) = mine  # one leap
        assert event.added["states"] == "all"
        other = 1 - a.index
        assert m.seen[other].all() and not m.seen[a.index].any()
        assert (m.trial == event.trial).all()


def test_region_sees_the_named_state_and_its_neighbours_only() -> None:
    env = paper_world("b")
    agent = make_agents(env, "region", {"radius": 1})[0]
    _expand(agent, Verdict(frozenset({PASSAGE})), trial=7)
    m = expansion_map(agent, env)
    assert _cells(m.seen[1]) == {ABOVE, PASSAGE, BELOW}
    assert not m.seen[0].any()
    assert _cells(m.trial == 7) == {ABOVE, PASSAGE, BELOW}
    assert _cells(m.trial == -1) == set(range(25)) - {ABOVE, PASSAGE, BELOW}
    # a second region, later: its own trial; the first keeps its trial
    _expand(agent, Verdict(frozenset({0})), trial=11)
    m = expansion_map(agent, env)
    assert _cells(m.seen[1]) == {ABOVE, PASSAGE, BELOW, 0, 1, 5}
    assert _cells(m.trial == 11) == {0, 1, 5}
    assert _cells(m.trial == 7) == {ABOVE, PASSAGE, BELOW}


def test_region_on_a_world_that_numbers_free_cells_only_maps_states_back_to_cells() -> None:
    env = GridWorld(paper_world("b").layout, free_states=True)
    passage = next(k for k in range(env.state_sizes[0]) if env.cell_of(k) == PASSAGE)
    assert passage != PASSAGE  # the obstacles before it are not numbered
    agent = make_agents(env, "region", {"radius": 1})[1]
    _expand(agent, Verdict(frozenset({passage})), trial=4)
    m = expansion_map(agent, env)
    assert _cells(m.seen[0]) == {ABOVE, PASSAGE, BELOW}
    assert _cells(m.trial == 4) == {ABOVE, PASSAGE, BELOW}
    obstacles = set(env.layout.obstacles)
    assert _cells(~m.states) == obstacles and not (m.seen[:, ~m.states]).any()


def test_agentwise_names_the_agent_seen_in_each_state() -> None:
    env = GridWorld(THREE)
    agent = make_agents(env, "agentwise")[1]
    centre, left = 4, 3
    _expand(agent, Verdict(frozenset({centre})), trial=2)  # nothing observed: the first other, 0
    _expand(agent, Verdict(frozenset({centre})), trial=5)  # 0 is seen there: the next, 2
    _expand(agent, Verdict(frozenset({left})), trial=9)
    m = expansion_map(agent, env)
    assert _cells(m.seen[0]) == {centre, left}
    assert _cells(m.seen[2]) == {centre}
    assert not m.seen[1].any()
    assert m.count.reshape(-1)[centre] == 2 and m.count.reshape(-1)[left] == 1
    # the trial of a cell is that of its first expansion
    assert m.trial.reshape(-1)[centre] == 2 and m.trial.reshape(-1)[left] == 9


def test_a_contraction_restarts_the_trial_of_the_states_it_drops() -> None:
    env = paper_world("b")
    focus = ComponentFocus(0, env.state_sizes, [(1,) if s in (3, 4) else () for s in range(25)])
    agent = Agent(0, QLambda(focus.n_keys, 5), focus, NeverDetector())
    n = focus.n_keys
    agent.expansions[:] = [
        ExpansionEvent(0, 2, 1, 0, 25, n, {"states": [3, 4]}),
        ExpansionEvent(0, 5, 0, 0, n, 25, {"states": [3]}, kind="contract"),
        ExpansionEvent(0, 9, 1, 0, 25, n, {"states": [3]}),
        ExpansionEvent(0, 12, 1, 0, n, n, {"no": "states"}),  # says nothing: changes nothing
    ]
    m = expansion_map(agent, env)
    assert m.trial.reshape(-1)[[3, 4]].tolist() == [9, 2]
    assert _cells(m.trial >= 0) == {3, 4}


def test_region_maps_agree_with_the_focus_and_its_expansions_after_a_run() -> None:
    env = paper_world("b")
    agents = make_agents(env, "region")
    res = run_trials(env, agents, 60, np.random.default_rng(0))
    assert res.expansions
    for a in agents:
        m = expansion_map(a, env)
        focus = a.focus
        assert isinstance(focus, ComponentFocus)
        for s in range(25):
            assert tuple(np.flatnonzero(m.seen[:, s // 5, s % 5])) == focus.map.seen[s]
            named = [
                e.trial
                for e in res.expansions
                if e.agent == a.index and (e.added["states"] == "all" or s in e.added["states"])
            ]
            assert m.trial[s // 5, s % 5] == (min(named) if named else -1)


class EvenStatesFocus(StateFocus):
    """A user's focus, not a ComponentFocus: agent 0 sees agent 1 in even own states only."""

    def __init__(self, sizes: Sequence[int]) -> None:
        self.agent = 0
        self.sizes = tuple(sizes)

    def key(self, joint: JointState) -> int:
        s, other = joint[0], joint[1]
        n = self.sizes[0]
        return s if s % 2 else n + s * self.sizes[1] + other

    @property
    def n_keys(self) -> int:
        return self.sizes[0] + self.sizes[0] * self.sizes[1]

    def expand(self, verdict: Verdict) -> None:
        return None

    def local_state(self, key: int) -> int:
        n = self.sizes[0]
        return key if key < n else (key - n) // self.sizes[1]


def test_a_users_focus_gets_its_map_through_the_public_interface() -> None:
    env = paper_world("b")
    focus = EvenStatesFocus(env.state_sizes)
    agent = Agent(0, QLambda(focus.n_keys, 5), focus, NeverDetector())
    m = expansion_map(agent, env)
    assert _cells(m.seen[1]) == set(range(0, 25, 2))
    assert components_seen(focus, 4, (0, 0)) == (1,) and components_seen(focus, 5, (0, 0)) == ()


class OneValueFocus(StateFocus):
    """Agent 0 tells apart only whether agent 1 is in local state ``value``."""

    def __init__(self, sizes: Sequence[int], value: int) -> None:
        self.agent = 0
        self.sizes = tuple(sizes)
        self.value = value

    def key(self, joint: JointState) -> int:
        return 2 * joint[0] + (joint[1] == self.value)

    @property
    def n_keys(self) -> int:
        return 2 * self.sizes[0]

    def expand(self, verdict: Verdict) -> None:
        return None

    def local_state(self, key: int) -> int:
        return key // 2


def test_components_seen_tries_every_value_or_an_even_spread_of_a_large_component(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from asf.experiments import maps

    sizes = (3, 10)
    assert components_seen(OneValueFocus(sizes, 6), 0, (0, 0)) == (1,)
    monkeypatch.setattr(maps, "MAX_PROBE_VALUES", 4)  # tries 0, 3, 6, 9
    assert components_seen(OneValueFocus(sizes, 6), 0, (0, 0)) == (1,)
    assert components_seen(OneValueFocus(sizes, 9), 0, (0, 0)) == (1,)
    assert components_seen(OneValueFocus(sizes, 5), 0, (0, 0)) == ()  # between the ones tried
    assert components_seen(OneValueFocus(sizes, 5), 0, (0, 5)) == (1,)  # unless the reference


@given(
    problem=hyp.focus_problems(max_joint=400),
    data=st.data(),
)
def test_components_seen_is_the_map_of_every_component_focus(
    problem: tuple[int, tuple[int, ...]], data: st.DataObject
) -> None:
    agent, sizes = problem
    fmap = data.draw(hyp.focus_maps(agent, sizes))
    focus = ComponentFocus(agent, sizes, fmap.seen)
    reference = data.draw(hyp.joint_states(sizes))
    for s in range(sizes[agent]):
        # a component with one local state has nothing to tell apart: never seen
        expected = tuple(j for j in fmap.seen[s] if sizes[j] > 1)
        assert components_seen(focus, s, reference) == expected


@given(lay=hyp.layouts(), free=st.booleans(), data=st.data())
def test_maps_of_random_worlds_put_each_states_components_on_its_cell(
    lay: object, free: bool, data: st.DataObject
) -> None:
    env = GridWorld(lay, free_states=free)  # type: ignore[arg-type]
    i = data.draw(st.integers(0, env.n_agents - 1))
    fmap: FocusMap = data.draw(hyp.focus_maps(i, env.state_sizes))
    focus = ComponentFocus(i, env.state_sizes, fmap.seen)
    agent = Agent(i, QLambda(focus.n_keys, env.n_actions[i]), focus, NeverDetector())
    m = expansion_map(agent, env)
    expected = np.zeros_like(m.seen)
    w = env.layout.width
    for s in range(env.state_sizes[0]):
        r, c = divmod(env.cell_of(s), w)
        expected[list(fmap.seen[s]), r, c] = True
    assert (m.seen == expected).all()
    assert _cells(m.states) == {env.cell_of(s) for s in range(env.state_sizes[0])}


# --- greedy policies ------------------------------------------------------------------------


def _trained_region_agent(seed: int = 0) -> tuple[GridWorld, Agent]:
    env = paper_world("b")
    agents = make_agents(env, "region")
    run_trials(env, agents, 30, np.random.default_rng(seed))
    return env, agents[0]


@given(seed=st.integers(0, 2**32 - 1), other=st.sampled_from([0, 4, 7, 12, 17, 20, 22, 23]))
def test_the_arrows_are_the_argmax_of_the_q_table_for_the_others_position(
    seed: int, other: int
) -> None:
    env = paper_world("b")
    agent = make_agents(env, "full")[0]
    rng = np.random.default_rng(seed)
    rows = agent.learner.table.rows
    for k in range(agent.focus.n_keys):  # ties on purpose: values from a small set
        rows[k][:] = rng.integers(-3, 1, size=5).astype(float).tolist()
    p = greedy_policy(agent, env, others={1: other})
    assert p.positions == (env.layout.starts[0], other)
    assert greedy_policy(agent, env, others=[3, other]).positions == p.positions
    for cell in range(25):
        r, c = divmod(cell, 5)
        values = np.array(rows[agent.focus.key((cell, other))])
        assert p.values[r, c].tolist() == values.tolist()
        assert p.actions[r, c] == int(np.argmax(values))
        assert p.tied[r, c] == ((values == values.max()).sum() > 1)


def test_the_policy_depends_on_the_other_agents_cell_only_where_the_agent_sees_it() -> None:
    env = paper_world("b")
    agent = make_agents(env, "region")[0]
    _expand(agent, Verdict(frozenset({PASSAGE})), trial=1)
    rows = agent.learner.table.rows
    for k in range(agent.focus.n_keys):
        rows[k][:] = [0.0, 0.0, 0.0, 0.0, 0.0]
        rows[k][k % 5] = 1.0  # a different greedy action for (nearly) every key
    a = greedy_policy(agent, env)
    b = greedy_policy(agent, env, others=[0, 22])
    changed = _cells(a.actions != b.actions)
    assert changed and changed <= {ABOVE, PASSAGE, BELOW}
    assert not a.tied.any()


def test_greedy_policy_marks_untrained_cells_as_ties_and_skips_no_local_state() -> None:
    env = GridWorld(paper_world("b").layout, free_states=True)
    agent = make_agents(env, "single")[0]
    p = greedy_policy(agent, env)
    assert (p.actions[p.states] == 0).all() and p.tied[p.states].all()
    assert (p.actions[~p.states] == -1).all() and np.isnan(p.values[~p.states]).all()
    assert _cells(~p.states) == set(env.layout.obstacles)


def test_maps_and_policies_are_read_only_plain_data() -> None:
    env, agent = _trained_region_agent()
    m = expansion_map(agent, env)
    p = greedy_policy(agent, env)
    with pytest.raises(ValueError, match="read-only"):
        m.seen[0, 0, 0] = True
    with pytest.raises(ValueError, match="read-only"):
        p.actions[0, 0] = 3
    d = m.to_dict()
    assert d["seen"] == m.seen.tolist() and d["trial"] == m.trial.tolist()
    assert p.to_dict()["actions"] == p.actions.tolist() and "values" not in p.to_dict()


# --- drawing and files ----------------------------------------------------------------------


def test_the_policy_picture_draws_one_arrow_per_shown_cell_the_way_of_its_action() -> None:
    env, agent = _trained_region_agent(1)
    p = greedy_policy(agent, env)
    fig = draw_policy(env, p)
    (ax,) = fig.axes
    lay = env.layout
    hidden = {lay.goals[0], lay.goals[1], lay.starts[1], *lay.obstacles}
    arrows: dict[tuple[float, float], tuple[float, float]] = {}
    for q in (c for c in ax.collections if isinstance(c, Quiver)):
        for (x, y), u, v in zip(q.get_offsets(), q.U, q.V, strict=True):
            arrows[(round(x + u / 2, 6), round(y + v / 2, 6))] = (
                float(np.sign(u)),
                float(np.sign(v)),
            )
    dots = {
        (round(x, 6), round(y, 6))
        for col in ax.collections
        if isinstance(col, PathCollection)
        for x, y in col.get_offsets()
    }
    moves = {"east": (1.0, 0.0), "south": (0.0, 1.0), "west": (-1.0, 0.0), "north": (0.0, -1.0)}
    for cell in range(25):
        r, c = divmod(cell, 5)
        centre = (c + 0.5, r + 0.5)
        action = ACTIONS[int(p.actions[r, c])]
        if cell in hidden:
            assert centre not in arrows and centre not in dots
        elif action == "stay":
            assert centre in dots
        else:
            assert arrows[centre] == moves[action]
    assert len(arrows) + len(dots) == 25 - len(hidden)


def test_the_expansion_picture_shades_the_share_of_the_others_seen() -> None:
    env = GridWorld(THREE)
    agent = make_agents(env, "agentwise")[1]
    _expand(agent, Verdict(frozenset({4})), trial=2)
    _expand(agent, Verdict(frozenset({4})), trial=5)
    _expand(agent, Verdict(frozenset({3})), trial=9)
    m = expansion_map(agent, env)
    fig = draw_expansion_maps(env, [m], title="three")
    (ax,) = fig.axes
    shown = ax.images[0].get_array()
    assert shown[1, 1] == 1.0 and shown[1, 0] == 0.5 and shown[0, 1] == 0.0
    assert shown.mask[0, 2] and shown.mask[2, 2]  # the goals of agents 0 and 2: closed
    assert shown.mask[1, 2]  # its own: it does not act there
    texts = {t.get_text() for t in ax.texts}
    assert {"0,2", "0", "2", "9"} <= texts  # the agents seen, the trials in the cells
    assert "trials 2–9" in ax.get_title()


def test_one_leap_puts_its_single_trial_in_the_title() -> None:
    env = paper_world("b")
    agent = make_agents(env, "asf")[0]
    _expand(agent, Verdict(), trial=6)
    fig = draw_expansion_maps(env, expansion_map(agent, env))
    title = fig.axes[0].get_title()
    assert "expanded in trial 6" in title and "19/19 cells" in title
    assert not [t for t in fig.axes[0].texts if t.get_text() == "6"]


def test_write_maps_writes_both_pictures_in_every_format(tmp_path: Path) -> None:
    env = paper_world("b")
    agents = make_agents(env, "region")
    run_trials(env, agents, 10, np.random.default_rng(0))
    files = write_maps(env, agents, tmp_path, "my:method", formats=("png", "svg"))
    assert [f.name for f in files] == map_file_names("my:method", ("png", "svg"))
    assert [f.name for f in files] == [
        "maps-my_method.png",
        "maps-my_method.svg",
        "policy-my_method.png",
        "policy-my_method.svg",
    ]
    assert files[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in files[1].read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f.name for f in files)


def test_trained_agents_are_those_of_the_run_of_the_same_seed() -> None:
    spec = RunSpec(world="b", method="region", n_runs=3, n_trials=25)
    trained = trained_agents(spec, 2)
    record = run_one(spec, 2)
    res = trained.result
    assert trained.run == 2 and trained.seed == record.seed
    assert res.steps_per_trial == record.steps_per_trial
    assert [e.to_dict() for e in res.expansions] == record.expansions
    assert res.greedy_steps == record.greedy_steps and res.q_entries == record.q_entries
    assert [a.learner.table.n_entries for a in trained.agents] == record.q_entries


# --- refused --------------------------------------------------------------------------------


def test_maps_refuse_what_is_not_a_grid_world_or_not_its_agent(tmp_path: Path) -> None:
    env = paper_world("b")
    agent = make_agents(env, "single")[0]
    with pytest.raises(MapError, match="grid worlds"):
        expansion_map(agent, object())  # type: ignore[arg-type]
    with pytest.raises(MapError, match="grid worlds"):
        greedy_policy(agent, object())  # type: ignore[arg-type]
    with pytest.raises(MapError, match=r"asf\.Agent"):
        expansion_map(object(), env)  # type: ignore[arg-type]
    with pytest.raises(MapError, match=r"\(9, 9, 9\), but this world's joint state has \(25, 25\)"):
        expansion_map(make_agents(GridWorld(THREE), "single")[0], env)
    with pytest.raises(MapError, match="grid worlds"):
        draw_expansion_maps(object(), [])  # type: ignore[arg-type]
    with pytest.raises(MapError, match="non-empty sequence of ExpansionMap"):
        draw_expansion_maps(env, [])
    with pytest.raises(MapError, match=r"maps\[0\] must be a ExpansionMap"):
        draw_expansion_maps(env, [greedy_policy(agent, env)])  # type: ignore[list-item]
    other = GridWorld(THREE)
    with pytest.raises(MapError, match="3x3 grid, this world's is 5x5"):
        draw_policy(env, greedy_policy(make_agents(other, "single")[0], other))
    with pytest.raises(MapError, match="does not exist"):
        write_maps(env, make_agents(env, "single"), tmp_path / "nope", "x")
    with pytest.raises(MapError, match="2 agents, got 1"):
        write_maps(env, [agent], tmp_path, "x")
    with pytest.raises(MapError, match="index order"):
        write_maps(env, make_agents(env, "single")[::-1], tmp_path, "x")
    with pytest.raises(ValueError, match=r"gif.*png, svg, pdf"):
        write_maps(env, make_agents(env, "single"), tmp_path, "x", formats=("gif",))
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("others", "match"),
    [
        ([0], "one cell per agent \\(2\\), got 1"),
        ([0, 10], "cell 10 \\(row 2, column 0\\) is an obstacle"),
        ([0, 25], "in range\\(25\\)"),
        ([0, True], "got True"),
        ({5: 3}, "agents in range\\(2\\); got 5"),
        ("ab", "a cell per agent"),
    ],
)
def test_bad_positions_of_the_others_are_refused(others: object, match: str) -> None:
    env = paper_world("b")
    agent = make_agents(env, "single")[0]
    with pytest.raises(MapError, match=match):
        greedy_policy(agent, env, others=others)  # type: ignore[arg-type]
    with pytest.raises(MapError, match=match):
        expansion_map(agent, env, others=others)  # type: ignore[arg-type]


def test_components_seen_and_trained_agents_refuse_bad_arguments() -> None:
    focus = ComponentFocus(0, (4, 4))
    with pytest.raises(MapError, match="range\\(4\\), got 4"):
        components_seen(focus, 4, (0, 0))
    with pytest.raises(MapError, match="reference must be a joint state"):
        components_seen(focus, 0, (0,))
    with pytest.raises(MapError, match="reference must be a joint state"):
        components_seen(focus, 0, (0, 9))
    with pytest.raises(MapError, match="StateFocus"):
        components_seen(object(), 0, (0, 0))  # type: ignore[arg-type]
    spec = RunSpec(world="b", method="single", n_runs=2, n_trials=2)
    with pytest.raises(MapError, match="0 to 1; got 2"):
        trained_agents(spec, 2)
    with pytest.raises(MapError, match="RunSpec"):
        trained_agents("b")  # type: ignore[arg-type]


def test_without_matplotlib_the_data_works_and_the_pictures_name_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    env = paper_world("b")
    agents = make_agents(env, "single")
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    m = expansion_map(agents[0], env)
    p = greedy_policy(agents[0], env)
    assert isinstance(m, ExpansionMap) and isinstance(p, PolicyMap)
    with pytest.raises(PlotDependencyError, match=r"asf-marl\[plot\]"):
        draw_expansion_maps(env, m)
    with pytest.raises(PlotDependencyError, match=r"asf-marl\[plot\]"):
        draw_policy(env, p)
    with pytest.raises(PlotDependencyError, match=r"asf-marl\[plot\]"):
        write_maps(env, agents, tmp_path, "single")
    assert not list(tmp_path.iterdir())


def test_importing_the_maps_does_not_import_matplotlib() -> None:
    code = "import sys, asf.experiments.maps; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
