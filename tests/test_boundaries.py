"""Contraction of Q-tables (``DenseTable.coarsen``) at the edges of its rule, worked by hand.

``coarsen(refinement, visits)`` merges the rows of the keys that share a coarse key: by the
visit-weighted mean when some child was visited, the plain mean when none was, the one visited
child's row exactly when only one was, clipped to the children's range. The refinements here are
written out key by key (:class:`Parents`).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
import pytest

from asf.qtable import DenseTable, LazyTable, Refinement

# 0.2 and the double just below it: their plain mean as numpy sums it, (a + 0.2 + 0.2) / 3, is
# 0.20000000000000004, above both (rounding); the merge clips it back into the children's range.
BELOW = 0.19999999999999998


class Parents(Refinement):
    """The refinement with ``parent(k) = parents[k]`` from ``n_before`` coarse keys."""

    def __init__(self, parents: Sequence[int], n_before: int) -> None:
        self._parents = list(parents)
        self.n_keys_before = n_before
        self.n_keys_after = len(parents)

    def parent(self, key: int) -> int:
        return self._parents[key]


def merged(rows: list[list[float]], parents: Sequence[int], n_before: int, visits=None):  # type: ignore[no-untyped-def]
    table = DenseTable.from_array(rows)
    return table.coarsen(Parents(parents, n_before), visits).to_numpy().tolist()


def test_a_child_visited_once_counts_as_visited() -> None:
    # children 0 (Q 1, one visit) and 1 (Q 2, three visits): (1 * 1 + 3 * 2) / 4 = 1.75
    assert merged([[1.0], [2.0]], [0, 0], 1, {0: [1], 1: [3]}) == [[1.75]]
    # one visit and none: that child's value exactly, not the plain mean 1.5
    assert merged([[1.0], [2.0]], [0, 0], 1, {0: [1]}) == [[1.0]]
    assert merged([[1.0], [2.0]], [0, 0], 1, {1: [1]}) == [[2.0]]
    # no visit: the plain mean
    assert merged([[1.0], [2.0]], [0, 0], 1, {0: [0]}) == [[1.5]]


def test_visits_are_summed_over_actions() -> None:
    # weights 1 + 2 = 3 and 1: (3 * [4, 0] + 1 * [0, 8]) / 4 = [3, 2]
    assert merged([[4.0, 0.0], [0.0, 8.0]], [0, 0], 1, {0: [1, 2], 1: [0, 1]}) == [[3.0, 2.0]]


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_merged_value_is_clipped_to_the_children(sign: float) -> None:
    rows = [[sign * BELOW], [sign * 0.2], [sign * 0.2]]
    unclipped = (sign * BELOW + sign * 0.2 + sign * 0.2) / 3
    assert abs(unclipped) > 0.2  # the rounding the clip is there for
    assert merged(rows, [0, 0, 0], 1) == [[sign * 0.2]]


def test_merging_unvisited_groups_warns_of_nothing() -> None:
    # an unvisited group has weight 0: the weighted mean must not divide 0 by 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert merged([[1.0], [3.0], [5.0], [7.0]], [0, 0, 1, 1], 2, {2: [1], 3: [1]}) == [
            [2.0],
            [6.0],
        ]


def test_only_children_keep_their_rows_and_signs_of_zero() -> None:
    # coarse keys 0 <- {0}, 1 <- {1, 2}: key 0 is only renumbered. An unvisited only child keeps
    # its row object's values as they are (-0.0 stays -0.0); a visited one is added to 0.0, as
    # the whole-table mean would (-0.0 + 0.0 = 0.0).
    rows = [[-0.0, 1.0], [2.0, 2.0], [4.0, 4.0]]
    out = merged(rows, [0, 1, 1], 2)
    assert out == [[0.0, 1.0], [3.0, 3.0]] and np.signbit(out[0][0])
    for zero_counts in ({0: [0, 0]}, {}, None):
        out = merged(rows, [0, 1, 1], 2, zero_counts)
        assert np.signbit(out[0][0]), zero_counts
    out = merged(rows, [0, 1, 1], 2, {0: [0, 1]})
    assert out[0] == [0.0, 1.0] and not np.signbit(out[0][0])


@pytest.mark.parametrize("parents", [[1, 0, 2], [0, 1, 1]], ids=["renumbering", "merge"])
@pytest.mark.parametrize("key", [-1, 3])
def test_visit_keys_outside_the_table_are_refused(parents: list[int], key: int) -> None:
    # keys 0..2 exist; -1 would wrap onto the last key's weight, 3 (= n_keys) index past it --
    # on either path, a renumbering (every group one child) or a merge of keys 1 and 2
    rows = [[1.0], [2.0], [3.0]]
    with pytest.raises(
        ValueError, match=rf"visits: keys must be this table's keys, 0 to 2; got {key}"
    ):
        merged(rows, parents, max(parents) + 1, {key: [5], 1: [1]})


def test_the_refusal_names_only_the_keys_outside() -> None:
    # keys 0 and 2 are the table's first and last: only -1 and 3 are named, in order
    with pytest.raises(ValueError, match=r"0 to 2; got -1, 3$"):
        merged([[1.0], [2.0], [3.0]], [0, 1, 1], 2, {0: [1], 3: [1], 2: [1], -1: [1]})


def test_visit_keys_at_the_table_edges_are_accepted() -> None:
    # 0 and n_keys - 1 are keys: key 2 (visited) and key 1 (not) merge into key 1's group
    rows = [[1.0], [2.0], [3.0]]
    assert merged(rows, [0, 1, 1], 2, {0: [1], 2: [4]}) == [[1.0], [3.0]]


def test_every_coarse_key_needs_a_child() -> None:
    table = DenseTable.from_array([[1.0], [2.0]])
    # coarse key 1 of 2 has no child (the last one: bincount must count up to n_before)
    with pytest.raises(ValueError, match="every coarse key must have at least one child"):
        table.coarsen(Parents([0, 0], 2))
    # coarse key 0 of 2 has no child
    with pytest.raises(ValueError, match="every coarse key must have at least one child"):
        table.coarsen(Parents([1, 1], 2))
    assert table.coarsen(Parents([1, 0], 2)).to_numpy().tolist() == [[2.0], [1.0]]


def test_the_refinement_must_end_at_this_table() -> None:
    table = DenseTable.from_array([[1.0], [2.0], [3.0]])
    with pytest.raises(ValueError, match="coarsening expects a table of 2 keys, this one has 3"):
        table.coarsen(Parents([0, 0], 1))


def test_lazy_tables_refuse_to_contract() -> None:
    table = LazyTable(4, 2)
    with pytest.raises(NotImplementedError, match="LazyTable does not support contraction"):
        table.coarsen(Parents([0, 0, 1, 1], 2))


def test_the_coarsened_table_is_new_and_the_old_one_unchanged() -> None:
    table = DenseTable.from_array([[1.0], [3.0], [5.0]])
    out = table.coarsen(Parents([0, 0, 1], 2), {0: [1], 1: [1]})
    assert (out.n_keys, out.n_actions) == (2, 1)
    assert out.to_numpy().tolist() == [[2.0], [5.0]]
    out.rows[1][0] = 9.0  # rows are copies: writing one leaves the old table alone
    assert table.to_numpy().tolist() == [[1.0], [3.0], [5.0]]
