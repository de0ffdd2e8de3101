"""RelevanceMeasure, GroupedStats and AgentwiseFocus pinned where mutation testing found them loose.

Worked by hand, each test says how:

* ``GroupedStats`` refuses an ``agent`` that is not an integer (``True`` included) or is not a
  component; its default ``window`` (4096) and ``RelevanceMeasure``'s (4096) and ``min_df`` (30)
  are the documented ones, seen in how many updates count and when evidence starts;
* ``RelevanceMeasure.add``: an update without a ``step`` is at step 0; steps below
  ``STEP_RADIX - 1`` are apart, steps from ``STEP_RADIX - 1`` on share one cell; the cells of the
  saved state follow the documented encoding (``key * ACTION_RADIX + action + 1``, then
  ``cell * STEP_RADIX + step``), and a state with action -1 and a step round-trips;
* ``AgentwiseFocus``: ``min_samples`` 1 is allowed, the decisions kept are the last 100, and the
  refinement's description carries the chosen agent's relevance.
"""

from __future__ import annotations

import pytest

from asf.stats import UpdateStats, Verdict
from asf.strategies.agentwise import AgentwiseFocus
from asf.strategies.relevance import ACTION_RADIX, STEP_RADIX, GroupedStats, RelevanceMeasure

# -- GroupedStats: the agent ----------------------------------------------------------------------


@pytest.mark.parametrize("agent", [True, 1.0], ids=["bool", "float"])
def test_grouped_agent_must_be_an_integer(agent: object) -> None:
    """``True`` would otherwise pass the range check as agent 1; ``1.0`` too."""
    with pytest.raises(TypeError, match="agent must be an integer"):
        GroupedStats(agent, (2, 2, 2))  # type: ignore[arg-type]


@pytest.mark.parametrize("agent", [3, -1])
def test_grouped_agent_must_be_a_component(agent: int) -> None:
    """Three components: agents 0, 1 and 2; 3 (= the number of components) and -1 are not."""
    with pytest.raises(ValueError, match=r"agent must be in range\(3\)"):
        GroupedStats(agent, (2, 2, 2))
    assert GroupedStats(2, (2, 2, 2)).others == (0, 1)  # the last component is one


# -- the documented defaults ----------------------------------------------------------------------


def test_grouped_default_window_is_4096_updates() -> None:
    """4097 updates: the default window keeps the last 4096."""
    st = GroupedStats(0, (1, 1))
    assert st.window == 4096
    for _ in range(4097):
        st.add(0, (0, 0), 1.0)
    assert (st.count, st.n_samples()) == (4097, 4096)


def test_measure_default_window_is_4096_updates() -> None:
    """4097 updates: both analyses keep the last 4096."""
    m = RelevanceMeasure(0, (1, 1))
    for _ in range(4097):
        m.add(0, (0, 0), 1.0, action=0, step=1)
    assert m.same_step is not None
    assert (m.count, m.n_samples(), m.same_step.n_samples()) == (4097, 4096, 4096)
    assert (m.overall.window, m.same_step.window) == (4096, 4096)


def test_measure_default_min_df_is_30() -> None:
    """Agent 1 has one state, so each analysis has one cell and one group: ``n`` updates give
    ``n - 1`` within-group degrees of freedom. 30 updates (29 df) are no evidence, 31 (30 df)
    are."""
    m = RelevanceMeasure(0, (1, 1))
    assert m.min_df == 30
    for _ in range(30):
        m.add(0, (0, 0), 1.0, action=0, step=1)
    assert m.scores()[1].overall.df_within == 29
    assert m.scores()[1].evidence is False
    m.add(0, (0, 0), 1.0, action=0, step=1)
    assert m.scores()[1].evidence is True


# -- RelevanceMeasure.add: the cells --------------------------------------------------------------


def test_an_update_without_a_step_is_at_step_zero() -> None:
    """Adding without ``step`` must be the same as ``step=0`` (one same-step cell with both
    values) and not ``step=1``."""
    a = RelevanceMeasure(0, (1, 2), window=None)
    b = RelevanceMeasure(0, (1, 2), window=None)
    a.add(0, (0, 0), 1.0, action=0)
    b.add(0, (0, 0), 1.0, action=0, step=0)
    assert a.state_dict() == b.state_dict()
    # with step=1 the same-step analysis has two cells of one update each: nothing in common
    a.add(0, (0, 1), 3.0, action=0, step=1)
    s = a.same_step
    assert s is not None and s.scores()[1].df_between == 0


def same_step_of_two(step1: int, step2: int) -> tuple[int, float]:
    """Two updates of key 0, action 0, at ``step1`` and ``step2``, agent 1 in states 0 and 1,
    values 0 and 1. In one same-step cell agent 1 separates them: 1 between-group df and
    ``eta2 = 1``; in two cells there is no between-group df and nothing to explain (``eta2 0``).
    """
    m = RelevanceMeasure(0, (1, 2), window=None)
    m.add(0, (0, 0), 0.0, action=0, step=step1)
    m.add(0, (0, 1), 1.0, action=0, step=step2)
    assert m.same_step is not None
    a = m.same_step.scores()[1]
    return a.df_between, a.eta2


def test_late_steps_share_the_last_step_cell() -> None:
    """Steps from ``STEP_RADIX - 1`` on share one cell (``add``'s docs)."""
    assert same_step_of_two(STEP_RADIX - 1, STEP_RADIX) == (1, 1.0)
    assert same_step_of_two(STEP_RADIX - 1, 10**9) == (1, 1.0)


def test_steps_below_the_last_are_apart() -> None:
    """``STEP_RADIX - 2`` and ``STEP_RADIX - 1`` are different steps; so are 0 and 1."""
    assert same_step_of_two(STEP_RADIX - 2, STEP_RADIX - 1) == (0, 0.0)
    assert same_step_of_two(0, 1) == (0, 0.0)
    assert same_step_of_two(5, 5) == (1, 1.0)


def test_saved_cells_follow_the_documented_encoding() -> None:
    """A saved state is plain data read back by later versions: the overall cell of key 3,
    action 2 is ``3 * ACTION_RADIX + 3``; with action -1 (unknown) it is ``3 * ACTION_RADIX``.
    The same-step cell appends the step: ``cell * STEP_RADIX + step``."""
    m = RelevanceMeasure(0, (1, 1), window=None)
    m.add(3, (0, 0), 1.0, action=2, step=5)
    m.add(3, (0, 0), 2.0, step=7)
    st = m.state_dict()
    c1, c2 = 3 * ACTION_RADIX + 3, 3 * ACTION_RADIX
    assert st["overall"]["cells"] == [[c1, 1.0, 1.0], [c2, 1.0, 2.0]]
    assert st["same_step"]["cells"] == [
        [c1 * STEP_RADIX + 5, 1.0, 1.0],
        [c2 * STEP_RADIX + 7, 1.0, 2.0],
    ]


def test_a_state_with_unknown_action_and_a_step_round_trips() -> None:
    """Key 0, action -1 is overall cell 0; at step 1 its same-step cell is 1 (not negative, which
    a saved state may not hold)."""
    m = RelevanceMeasure(0, (1, 2), window=4)
    m.add(0, (0, 0), 1.0, step=1)
    m.add(0, (0, 1), 2.0, step=1)
    back = RelevanceMeasure(0, (1, 2), window=4)
    back.load_state_dict(m.state_dict())
    assert back.state_dict() == m.state_dict()
    assert back.same_step is not None and back.same_step.n_samples() == 2


# -- AgentwiseFocus -------------------------------------------------------------------------------


def update(action: int, reward: float, step: int) -> UpdateStats:
    """An update of key 0 reporting ``action``, ``reward`` and ``step``."""
    return UpdateStats(1.0, 1, None, 0.0, 0, action, reward, step)


def clock(f: AgentwiseFocus, trials: int) -> None:
    """The clock scenario of test_agentwise_kills: steps 1 and 2 of each trial, agent 1 in state
    ``t % 2``, agent 2 in state ``step - 1``, reward ``2 (step - 1) + s1``. With 100 updates the
    scores are 0.19 (agent 1, p about 3e-6) and 0 (agent 2): the defaults add agent 1."""
    for t in range(trials):
        s1 = t % 2
        for step in (1, 2):
            f.observe((0, s1, step - 1), update(0, 2.0 * (step - 1) + s1, step))


def test_min_samples_one_is_allowed() -> None:
    """One recorded update is enough with ``min_samples=1``: the verdict is scored (a decision
    is recorded; with 0 within-group df there is no evidence yet: waiting). 0 is refused."""
    f = AgentwiseFocus(0, (1, 2, 2), min_samples=1)
    f.observe((0, 0, 0), update(0, 1.0, 1))
    assert f.expand(Verdict()) is None
    assert [d["choice"] for d in f.decisions] == ["waiting"]
    with pytest.raises(ValueError, match="min_samples"):
        AgentwiseFocus(0, (1, 2, 2), min_samples=0)


def test_the_last_hundred_decisions_are_kept() -> None:
    """``min_relevance`` 0.5: every verdict is declined (best score 0.19); ``recheck`` 1 and two
    updates between verdicts: each is scored. 101 decisions: the first is dropped."""
    f = AgentwiseFocus(0, (1, 2, 2), min_relevance=0.5, recheck=1)
    clock(f, 50)
    for i in range(101):
        if i:
            clock(f, 1)
        assert f.expand(Verdict(None, i)) is None
    assert len(f.decisions) == 100
    assert (f.decisions[0]["step"], f.decisions[-1]["step"]) == (1, 100)


def test_the_refinement_describes_the_chosen_agents_relevance() -> None:
    """Agent 1 is added by relevance; the description holds its scores as they were."""
    f = AgentwiseFocus(0, (1, 2, 2))
    clock(f, 50)
    expected = f.scores()[1].to_dict()
    r = f.expand(Verdict())
    assert r is not None
    d = r.describe()
    assert d["choice"] == "relevance" and d["relevance"] == expected
    assert d["relevance"]["agent"] == 1 and d["relevance"]["score"] > 0.05
