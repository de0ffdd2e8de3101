"""The relevance statistics on tiny exact examples, pinned where mutation testing found them loose.

What this file pins, worked by hand: every field of the :class:`Anova` that
``GroupedStats.scores`` returns in each of its four cases (nothing to explain; no degrees of
freedom; a perfect separation, ``f = inf``; the ordinary F test), with the F tail taken from a
closed form; that the analysis does not depend on the unit of the signal; that rounding noise of
``1e-13`` per update is nothing to explain; and how ``RelevanceMeasure.scores`` passes the own
states asked for to both analyses and applies the ``min_df`` floor (inclusive).

The main example: one cell (own state 0), agent 1 in state 0 for the values 1, 3 and in state 1
for 5, 7. Mean 4: ``SST = 9 + 1 + 1 + 9 = 20``; group means 2 and 6: ``SSB = 2 * 4 + 2 * 4 = 16``,
``SSE = 4``; one cell, two groups: ``df_b = 2 - 1 = 1``, ``df_w = 4 - 2 = 2``; ``MSE = 4 / 2 = 2``,
``η² = 16 / 20 = 0.8``, ``ε² = (16 - 1 * 2) / 20 = 0.7``, ``F = (16 / 1) / 2 = 8``. The tail of
F(1, 2) at 8 is ``I_x(1, 1/2)`` with ``x = 2 / (2 + 8) = 0.2``, and ``I_x(1, b) = 1 - (1 - x)^b``:
``p = 1 - sqrt(0.8)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import pytest

from asf.strategies.relevance import Anova, GroupedStats, RelevanceMeasure, anova

#: (agent 1's state, value) of the main example
MAIN = ((0, 1.0), (0, 3.0), (1, 5.0), (1, 7.0))
P_MAIN = 1.0 - math.sqrt(0.8)


def one_cell(updates: Sequence[tuple[int, float]], scale: float = 1.0) -> Anova:
    """The analysis by agent 1 of ``updates`` in one cell (agent 0, sizes ``(1, 2)``)."""
    st = GroupedStats(0, (1, 2), window=None)
    for s1, x in updates:
        st.add(0, (0, s1), x * scale)
    return st.scores()[1]


def test_no_variance_gives_nothing_to_explain() -> None:
    # three equal values: SST = 0; one cell, agent 1 in states 0, 1, 0: g = 2, df_b = 1, df_w = 1
    a = one_cell([(0, 2.0), (1, 2.0), (0, 2.0)])
    assert (a.n, a.eta2, a.epsilon2, a.df_between, a.df_within, a.p_value) == (
        3,
        0.0,
        0.0,
        1,
        1,
        1.0,
    )
    assert isinstance(a.f, float) and math.isnan(a.f)


def test_no_within_group_freedom_gives_eta2_but_no_test() -> None:
    # values 1 and 3 in groups of their own: SST = SSB = 2, eta2 = 2 / 2 = 1;
    # g = 2: df_b = 1, df_w = 2 - 2 = 0 -- no test (f nan, p 1, epsilon2 0)
    a = one_cell([(0, 1.0), (1, 3.0)])
    assert (a.n, a.eta2, a.epsilon2, a.df_between, a.df_within, a.p_value) == (
        2,
        1.0,
        0.0,
        1,
        0,
        1.0,
    )
    assert isinstance(a.f, float) and math.isnan(a.f)


def test_perfect_separation_gives_an_infinite_f_and_p_zero() -> None:
    # 1, 1 with agent 1 in state 0 and 5, 5 in state 1: SST = 4 * 2^2 = 16 = SSB, SSE = 0;
    # df_b = 1, df_w = 2; eps2 = (16 - 1 * 0) / 16 = 1
    a = one_cell([(0, 1.0), (0, 1.0), (1, 5.0), (1, 5.0)])
    assert (a.n, a.df_between, a.df_within, a.f, a.p_value) == (4, 1, 2, math.inf, 0.0)
    assert math.isclose(a.eta2, 1.0) and math.isclose(a.epsilon2, 1.0)


def test_the_f_test_of_the_main_example() -> None:
    # see the module docstring: eta2 0.8, eps2 0.7, F 8 on (1, 2), p = 1 - sqrt(0.8)
    a = one_cell(MAIN)
    assert (a.n, a.df_between, a.df_within) == (4, 1, 2)
    assert math.isclose(a.eta2, 0.8) and math.isclose(a.epsilon2, 0.7)
    assert math.isclose(a.f, 8.0) and math.isclose(a.p_value, P_MAIN)


def test_the_f_test_with_one_within_group_degree_of_freedom() -> None:
    # 1, 3 (agent 1 in state 0) and 8 (state 1): mean 4, SST = 9 + 1 + 16 = 26; group means 2
    # and 8: SSB = 2 * 4 + 16 = 24, SSE = 2; df_b = 1, df_w = 3 - 2 = 1, MSE = 2; F = 24 / 2 = 12;
    # eps2 = (24 - 2) / 26 = 11 / 13. F(1, 1) is the square of a Cauchy t: p = 1 - 2 atan(t) / pi
    a = one_cell([(0, 1.0), (0, 3.0), (1, 8.0)])
    assert (a.n, a.df_between, a.df_within) == (3, 1, 1)
    assert math.isclose(a.eta2, 24 / 26) and math.isclose(a.epsilon2, 11 / 13)
    assert math.isclose(a.f, 12.0)
    assert math.isclose(a.p_value, 1 - 2 * math.atan(math.sqrt(12.0)) / math.pi)


@pytest.mark.parametrize("scale", [1e-4, 0.125, 1e4])
def test_the_analysis_does_not_depend_on_the_unit_of_the_signal(scale: float) -> None:
    # the main example in other units: sums of squares scale by scale^2, every share, F and p
    # stay (at 1/8, SST = 20 / 64 < 1 and SSE = 4 / 64 < 1; at 1e-4, SST = 2e-7)
    a = one_cell(MAIN, scale)
    assert (a.n, a.df_between, a.df_within) == (4, 1, 2)
    assert math.isclose(a.eta2, 0.8) and math.isclose(a.epsilon2, 0.7)
    assert math.isclose(a.f, 8.0) and math.isclose(a.p_value, P_MAIN)


def test_rounding_noise_per_update_is_nothing_to_explain() -> None:
    # 1000 updates whose sums of squares are 1e-10 in all (1e-13 each): below the noise level
    # of 1e-12 per update, so no share, no test -- even though SSB = SST would mean eta2 = 1
    a = anova(1000, 1, 2, 1e-10, 1e-10)
    assert (a.n, a.eta2, a.epsilon2, a.df_between, a.df_within, a.p_value) == (
        1000,
        0.0,
        0.0,
        1,
        998,
        1.0,
    )
    assert math.isnan(a.f)
    # the same sums of squares over 10 updates (1e-11 each) are above it: all explained
    b = anova(10, 1, 2, 1e-10, 1e-10)
    assert (b.eta2, b.f, b.p_value) == (1.0, math.inf, 0.0)


# -- RelevanceMeasure.scores ----------------------------------------------------------------------


def measure(control_time: bool, min_df: int) -> RelevanceMeasure:
    """The main example at key 0 (own state 0), all at step 1, plus the value 100 at key 1."""
    m = RelevanceMeasure(0, (2, 2), window=None, control_time=control_time, min_df=min_df)
    for s1, x in MAIN:
        m.add(0, (0, s1), x, action=0, step=1)
    m.add(1, (1, 0), 100.0, action=0, step=1)
    return m


def test_scores_without_time_control_of_one_own_state() -> None:
    # own state 0 holds the main example; the update at own state 1 is a cell of one value
    # (no sum of squares, one cell and one group more: n 5, same degrees of freedom)
    m = measure(False, 2)
    r = m.scores([0])[1]
    assert (r.agent, r.evidence, r.same_step) == (1, True, None)  # df_w 2 reaches min_df 2
    assert r.overall.n == 4
    assert math.isclose(r.score, 0.7) and math.isclose(r.p_value, P_MAIN)
    assert m.scores()[1].overall.n == 5
    # with min_df 3 the two within-group degrees of freedom are no evidence yet
    assert measure(False, 3).scores([0])[1].evidence is False


def test_scores_with_time_control_of_one_own_state() -> None:
    # every update at step 1: the same-step cells hold the same updates as the overall ones,
    # so both analyses are the main example (own state 0 only: n 4, not 5)
    m = measure(True, 2)
    r = m.scores([0])[1]
    assert r.same_step is not None
    assert (r.agent, r.evidence, r.overall.n, r.same_step.n) == (1, True, 4, 4)
    assert r.same_step.df_within == 2
    assert math.isclose(r.score, 0.7) and math.isclose(r.p_value, P_MAIN)
    assert measure(True, 3).scores([0])[1].evidence is False
