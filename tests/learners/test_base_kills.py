"""What a user's learner inherits from :class:`~asf.learners.TabularLearner`, pinned.

:class:`~asf.learners.QLambda` overrides ``from_context`` and ``load_state_dict``, so the defaults
run only for a user's subclass -- and mutation testing found no test of the selection calling
them. A minimal learner (a table and nothing else) is built here the way a method builds it.
"""

from __future__ import annotations

from collections.abc import Sequence

import pytest

from asf import OneLeapFocus
from asf.components import BuildContext
from asf.envs import GridWorld
from asf.learners import TabularLearner
from asf.qtable import DenseTable, Refinement
from asf.stats import UpdateStats


class TableOnly(TabularLearner):
    """The smallest learner: keys x actions of zeros; never learns."""

    def __init__(self, n_keys: int, n_actions: int, *, init: float = 0.0) -> None:
        self.n_actions = n_actions
        self.table = DenseTable.from_array([[init] * n_actions for _ in range(n_keys)])

    def values(self, key: int) -> Sequence[float]:
        return self.table.rows[key]

    def start_trial(self) -> None:
        pass

    def update(self, key: int, action: int, reward: float, next_key: int, next_action: int,
               next_greedy: bool, terminal: bool) -> UpdateStats:  # fmt: skip
        return UpdateStats(0.0, 0)

    def refine(self, refinement: Refinement) -> None:
        self.table = self.table.refine(refinement)


def context() -> BuildContext:
    # two agents on a 2 x 3 grid: 6 own states; a one-leap focus starts on them; 5 actions
    env = GridWorld("0.a\n1.b")
    return BuildContext(env, 0, focus=OneLeapFocus(0, env.state_sizes))


def test_from_context_builds_over_the_focus_keys_and_the_actions() -> None:
    learner = TableOnly.from_context(context(), init=2.0)
    assert isinstance(learner, TableOnly)
    assert (learner.table.n_keys, learner.n_actions) == (6, 5)
    assert list(learner.values(5)) == [2.0] * 5  # the parameters are handed on


def test_the_default_load_takes_a_table_with_the_same_actions() -> None:
    learner = TableOnly.from_context(context())
    saved = DenseTable.from_array([[float(k)] * 5 for k in range(6)])
    learner.load_state_dict({}, saved)
    assert learner.table is saved and list(learner.values(3)) == [3.0] * 5
    with pytest.raises(ValueError, match="the saved table has 4 actions, the learner 5"):
        learner.load_state_dict({}, DenseTable.from_array([[0.0] * 4] * 6))
    assert learner.table is saved
