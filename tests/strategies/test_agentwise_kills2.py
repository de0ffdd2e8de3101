"""AgentwiseFocus pinned where mutation testing found it loose (a second batch), by hand.

* The constructor's keyword defaults must be the documented ones, which are also the defaults of
  :class:`AgentwiseFocus.Params` (what a method built from a configuration gets): a focus built
  with no options and one built from ``Params()`` must be configured alike.
* ``observe`` keeps the updates of different actions, and of different steps, apart.
* An expansion clears a pending decline: the next verdict is scored at once.
"""

from __future__ import annotations

import attrs
import pytest

from asf.stats import UpdateStats, Verdict
from asf.strategies.agentwise import AgentwiseFocus


def settings(f: AgentwiseFocus) -> dict[str, object]:
    """Every option as the focus holds it (the relevance statistics hold three of them)."""
    rel = f.relevance
    return {
        "signal": f.signal,
        "control_time": rel.same_step is not None,
        "min_df": rel.min_df,
        "window": rel.overall.window,
        "min_samples": f.min_samples,
        "min_relevance": f.min_relevance,
        "significance": f.significance,
        "fallback": f.fallback,
        "localise": f.localise,
        "recheck": f.recheck,
    }


def test_defaults_are_the_documented_ones() -> None:
    """The values of the class docstring (``Parameters``)."""
    assert settings(AgentwiseFocus(0, (2, 2))) == {
        "signal": "reward",
        "control_time": True,
        "min_df": 30,
        "window": 4096,
        "min_samples": 32,
        "min_relevance": 0.05,
        "significance": 0.001,
        "fallback": "first",
        "localise": True,
        "recheck": 256,
    }


def test_defaults_agree_with_params() -> None:
    """A focus built from the default Params is the focus built with no options."""
    params = attrs.asdict(AgentwiseFocus.Params())
    assert settings(AgentwiseFocus(0, (2, 2), **params)) == settings(AgentwiseFocus(0, (2, 2)))
    assert params == settings(AgentwiseFocus(0, (2, 2)))


def update(action: int, reward: float, step: int) -> UpdateStats:
    """An update of key 0 reporting ``action``, ``reward`` and ``step``."""
    return UpdateStats(1.0, 1, None, 0.0, 0, action, reward, step)


def test_updates_of_different_actions_are_apart() -> None:
    """Own state 0, step 1 always; agent 1's state *is* the action ``a``, agent 2's state ``s2``
    varies; reward ``a + s2``; each of the four (a, s2) ten times. Kept apart by action, each
    action's cell holds one state of agent 1 (no between-group df, share 0) and two of agent 2,
    which explain the cell entirely (2 between-group df, one per cell; share 1). Merged into one
    cell, both agents would have 1 df and explain half."""
    f = AgentwiseFocus(0, (1, 2, 2))
    for _ in range(10):
        for a in (0, 1):
            for s2 in (0, 1):
                f.observe((0, a, s2), update(a, float(a + s2), 1))
    sc = f.scores()
    assert (sc[1].overall.df_between, sc[1].overall.epsilon2) == (0, 0.0)
    assert (sc[2].overall.df_between, sc[2].overall.epsilon2) == (2, 1.0)
    assert sc[2].score == 1.0


def clock(f: AgentwiseFocus, trials: int = 50) -> None:
    """The clock scenario of test_agentwise_kills: steps 1 and 2 of each trial, agent 1 in state
    ``t % 2``, agent 2 in state ``step - 1``, reward ``2 (step - 1) + s1``."""
    for t in range(trials):
        s1 = t % 2
        for step in (1, 2):
            f.observe((0, s1, step - 1), update(0, 2.0 * (step - 1) + s1, step))


def test_updates_of_different_steps_are_apart() -> None:
    """Agent 2 is the step: over all updates it explains the two steps' reward levels (overall
    share 0.8 - 1 / (5 * 98) = 0.798 with 100 updates), but within one step it is constant (no
    between-group df, same-step share 0), so its score -- the smaller share -- is 0. Agent 1
    explains everything within a step (same-step share 1, 2 df: one per step)."""
    f = AgentwiseFocus(0, (1, 2, 2))
    clock(f)
    sc = f.scores()
    assert sc[2].overall.epsilon2 == pytest.approx(0.8 - 1.0 / 490.0, rel=1e-12)
    assert sc[2].same_step is not None and sc[2].same_step.df_between == 0
    assert sc[2].score == 0.0
    assert sc[1].same_step is not None
    assert (sc[1].same_step.df_between, sc[1].same_step.epsilon2) == (2, 1.0)


def test_an_expansion_clears_a_pending_decline() -> None:
    """The clock scenario adds agent 1 (test_agentwise_kills). 100 more updates -- fewer than
    the default recheck of 256 -- and a verdict: it is scored at once (agent 2 now explains
    the reward overall but nothing within a step: declined), a second decision recorded."""
    f = AgentwiseFocus(0, (1, 2, 2))
    clock(f)
    assert f.expand(Verdict(None, 7)) is not None
    assert f.map.seen == ((1,),)
    assert f.state_dict()["declined_at"] == -1
    clock(f)
    assert f.expand(Verdict(None, 9)) is None
    assert [(d["step"], d["choice"], d["agent"]) for d in f.decisions] == [
        (7, "relevance", 1),
        (9, "declined", 2),
    ]
