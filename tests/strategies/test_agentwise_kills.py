"""AgentwiseFocus's decision rule and saved state, pinned where mutation testing found it loose.

Most tests feed the *clock scenario* (:func:`feed`), small enough to work by hand. Agent 0 has
own state 0 throughout, takes action 0; in trial ``t`` agent 1 sits in state ``t % 2`` and agent 2
is a clock (its state is ``step - 1``, steps 1 and 2). The reward is ``2 (step - 1) + s1``, so
every two trials give the rewards 0, 2 (s1 = 0) and 1, 3 (s1 = 1). Over ``n = 4m`` updates:

* overall (one cell): mean 1.5, ``SST = 5m``; agent 1 groups {0, 2} / {1, 3} (means 1, 2):
  ``SSB = m``, ``eta2 = 0.2``, ``eps2 = 0.2 - 4 / (5 (4m - 2))`` (0.192 at m = 25), F test with
  ``(1, 4m - 2)`` df: ``F = (4m - 2) / 4`` = 24.5, p about 3e-6; agent 2 groups {0, 1} / {2, 3}
  (means 0.5, 2.5): ``SSB = 4m``, ``eps2 = 0.8 - 1 / (5 (4m - 2))`` (0.798);
* same step (cells {0, 1} and {2, 3}): agent 1 explains everything (``eps2`` 1, p 0); agent 2 is
  constant inside a cell: no between-group df, ``eps2 = 0``, p = 1;
* so the scores are 0.192 (agent 1, p about 3e-6) and 0 (agent 2, p 1), while the overall share
  -- the order candidates are tried in -- puts agent 2 first; the smallest within-group df is
  ``4m - 4`` (agent 1, same step).

With the defaults (``min_relevance`` 0.05, ``significance`` 1e-3) agent 2 is tried first, fails,
and agent 1 is added.
"""

from __future__ import annotations

from typing import Any

import pytest

from asf.stats import UpdateStats, Verdict
from asf.strategies.agentwise import AgentwiseFocus


def feed(focus: AgentwiseFocus, trials: int, reward: Any = None) -> None:
    """The clock scenario (module docs): two updates per trial, own state 0."""
    for t in range(trials):
        s1 = t % 2
        for step in (1, 2):
            r = 2.0 * (step - 1) + s1 if reward is None else reward
            focus.observe((0, s1, step - 1), UpdateStats(1.0, 1, None, 0.0, 0, 0, float(r), step))


def clock(trials: int = 50, sizes: tuple[int, ...] = (1, 2, 2), **kw: Any) -> AgentwiseFocus:
    f = AgentwiseFocus(0, sizes, **kw)
    feed(f, trials)
    return f


# -- choosing -----------------------------------------------------------------------------------


def test_tries_by_overall_share_and_adds_the_first_that_passes() -> None:
    # 100 updates, default recheck 256: a fresh focus has no pending decline and scores now
    f = clock()
    r = f.expand(Verdict(None, 7))
    assert r is not None
    assert r.describe()["components"] == [1] and r.describe()["choice"] == "relevance"
    assert f.map.seen == ((1,),)
    d = f.decisions[-1]
    # the chosen agent is recorded, not the first tried (agent 2, the larger overall share)
    assert (d["step"], d["states"], d["choice"], d["agent"]) == (7, "all", "relevance", 1)
    assert sorted(d["scores"]) == [1, 2]
    assert d["scores"][2]["overall"]["epsilon2"] > d["scores"][1]["overall"]["epsilon2"]


def test_a_decline_records_the_best_candidate_by_overall_share() -> None:
    # min_relevance 0.5: agent 1 (0.19, significant) and agent 2 (0) both fail
    f = clock(min_relevance=0.5)
    assert f.expand(Verdict()) is None
    assert f.map.seen == ((),)
    d = f.decisions[-1]
    assert (d["choice"], d["agent"]) == ("declined", 2)


def test_a_candidate_without_evidence_stops_the_search() -> None:
    # min_df 99 > 98 = the largest within-group df: agent 2, tried first, lacks evidence
    f = clock(min_df=99)
    assert f.expand(Verdict()) is None
    assert len(f.decisions) == 1
    d = f.decisions[-1]
    assert (d["choice"], d["agent"], d["states"]) == ("waiting", 2, "all")
    # waiting counts as a decline: the next verdict is not scored before `recheck` updates
    assert f.expand(Verdict()) is None
    assert len(f.decisions) == 1


def test_thresholds_are_inclusive() -> None:
    # a constant reward: nothing to explain, every share 0.0 and every p-value 1.0 exactly;
    # min_relevance 0 and significance 1 admit exactly that, agent 1 first (tie: lowest number)
    f = AgentwiseFocus(0, (1, 2, 2), min_relevance=0.0, significance=1.0, min_df=1)
    feed(f, 50, reward=-1.0)
    sc = f.scores()
    assert (sc[1].score, sc[1].p_value, sc[1].evidence) == (0.0, 1.0, True)
    r = f.expand(Verdict())
    assert r is not None and r.describe()["components"] == [1]
    assert f.decisions[-1]["choice"] == "relevance"


def test_a_significant_but_small_share_is_not_enough() -> None:
    # agent 1: p about 3e-6 <= 1e-3, but score 0.19 < 0.3: both conditions are needed
    f = clock(min_relevance=0.3)
    assert f.scores()[1].p_value <= 1e-3
    assert f.expand(Verdict()) is None


# -- when to score ----------------------------------------------------------------------------


def test_min_samples_is_the_smallest_count_that_is_scored() -> None:
    assert clock(min_samples=100).expand(Verdict()) is not None  # 100 updates: enough
    f = clock(min_samples=101)
    assert f.expand(Verdict()) is None and len(f.decisions) == 0


def test_samples_are_counted_in_the_verdicts_states() -> None:
    # two own states, every update in state 0: a verdict on state 1 has no samples at all
    f = clock(sizes=(2, 2, 2))
    assert f.expand(Verdict(frozenset({1}))) is None
    assert len(f.decisions) == 0
    r = f.expand(Verdict(frozenset({0}), 3))
    assert r is not None and f.map.seen == ((1,), ())
    assert f.decisions[-1]["states"] == [0]  # a localised decision records its states


def test_recheck_counts_updates_since_the_decline() -> None:
    f = clock(min_relevance=0.5, recheck=4)
    assert f.expand(Verdict()) is None and len(f.decisions) == 1  # declined at count 100
    feed(f, 1)  # 102: 2 < 4 updates since
    assert f.expand(Verdict()) is None and len(f.decisions) == 1
    feed(f, 1)  # 104: 4 updates since, not fewer than recheck: scored again
    assert f.expand(Verdict()) is None and len(f.decisions) == 2


def test_a_loaded_decline_at_zero_is_pending() -> None:
    # declined_at 0 is a valid saved value (>= -1): 100 - 0 < 256 updates since, so no scoring
    st = clock().state_dict()
    assert st["declined_at"] == -1
    g = AgentwiseFocus(0, (1, 2, 2))
    g.load_state_dict({**st, "declined_at": 0})
    assert g.expand(Verdict()) is None and len(g.decisions) == 0


# -- the verdict's states -----------------------------------------------------------------------


def test_fallback_adds_the_first_agent_in_the_named_states_only() -> None:
    # nothing observed: fallback, agent 1 added in state 1 (the one named) and not in state 0
    f = AgentwiseFocus(0, (2, 2, 2))
    r = f.expand(Verdict(frozenset({1})))
    assert r is not None and r.describe()["choice"] == "fallback"
    assert f.map.seen == ((), (1,))


@pytest.mark.parametrize("state", [2, -1, True, 1.5], ids=["n_own", "negative", "bool", "float"])
def test_verdict_states_that_are_not_own_states_are_refused(state: object) -> None:
    # as RegionFocus refuses them: not dropped (2, -1), not read as state 1 (True), no bare
    # TypeError (1.5)
    f = AgentwiseFocus(0, (2, 2, 2))
    with pytest.raises(ValueError, match=r"verdict states must be own local states in range\(2\)"):
        f.expand(Verdict(frozenset({0, state})))  # type: ignore[arg-type]
    assert f.map.seen == ((), ())


# -- the saved state ----------------------------------------------------------------------------


def test_load_refuses_declined_at_below_minus_one() -> None:
    g = AgentwiseFocus(0, (1, 2, 2))
    st = g.state_dict()
    g.load_state_dict({**st, "declined_at": -1})
    with pytest.raises(ValueError, match="declined_at"):
        g.load_state_dict({**st, "declined_at": -2})


def _decision(step: int, scores: list[Any]) -> dict[str, Any]:
    return {"step": step, "states": "all", "choice": "declined", "agent": 2, "scores": scores}


def test_load_keeps_the_last_hundred_decisions() -> None:
    st = clock(min_relevance=0.5).state_dict()
    g = AgentwiseFocus(0, (1, 2, 2), min_relevance=0.5)
    with pytest.raises(ValueError, match="decisions"):
        g.load_state_dict({**st, "decisions": [_decision(i, []) for i in range(101)]})
    g.load_state_dict({**st, "decisions": [_decision(i, [[1, None]]) for i in range(100)]})
    assert g.decisions[0]["scores"] == {1: None}
    # a new decision pushes the oldest out: still 100
    assert g.expand(Verdict(None, 999)) is None
    assert len(g.decisions) == 100
    assert (g.decisions[0]["step"], g.decisions[-1]["step"]) == (1, 999)


@pytest.mark.parametrize("pair", [[1], [1, None, 0]])
def test_load_refuses_a_score_pair_of_the_wrong_length(pair: list[Any]) -> None:
    g = AgentwiseFocus(0, (1, 2, 2))
    st = g.state_dict()
    with pytest.raises(ValueError, match="decision 0 scores"):
        g.load_state_dict({**st, "decisions": [_decision(0, [pair])]})


def test_scores_are_taken_over_the_given_own_states() -> None:
    # two own states, every update in state 0: over state 1 there is nothing to score, over
    # every state there is (the clock's evidence)
    # (the clock's 100 updates; F values of empty analyses are nan, so counts are compared)
    f = clock(sizes=(2, 2, 2))
    assert [(r.overall.n, r.evidence) for r in f.scores([1]).values()] == [(0, False)] * 2
    assert [(r.overall.n, r.evidence) for r in f.scores().values()] == [(100, True)] * 2
    assert f.scores()[1].score == f.relevance.scores(None)[1].score > 0
