"""Q-table edges mutation testing found unpinned (tests/MUTANTS.md): the values of the rows are
floats whatever numbers come in, whole-table arrays are float64 even when a user wrote integers
into the rows, a lazy table starts at 0.0 by default, and a dense refinement too large is refused
by name."""

from __future__ import annotations

import numpy as np
import pytest

from asf.qtable import DENSE_LIMIT, DenseTable, LazyTable, Refinement


def test_from_array_of_integers_gives_rows_of_floats() -> None:
    # the module's contract: a row is a list with one *float* per action; integer input is
    # converted (1 -> 1.0), not kept as Python ints
    t = DenseTable.from_array([[1, 2], [3, 4]])
    assert t.rows == [[1.0, 2.0], [3.0, 4.0]]
    assert all(type(x) is float for row in t.rows for x in row)


def test_dense_to_numpy_is_float64_after_integers_were_written_into_the_rows() -> None:
    # rows are written in place by learners and users; a table whose every value is now a
    # Python int still exports float64 (to_numpy is documented as a float array)
    t = DenseTable(2, 1)
    t.rows[0][0] = 3
    t.rows[1][0] = 4
    out = t.to_numpy()
    assert out.dtype == np.float64
    assert out.tolist() == [[3.0], [4.0]]


def test_lazy_snapshot_is_float64_after_integers_were_written_into_the_rows() -> None:
    t = LazyTable(1, 2, initial=0.5)
    t.rows[0][0] = 3
    t.rows[0][1] = 4  # the only key, so every value of the table is an int
    out = t.snapshot()
    assert out.dtype == np.float64
    assert out.tolist() == [[3.0, 4.0]]


def test_a_lazy_table_starts_at_zero_by_default() -> None:
    # the documented default initial value is 0.0, for read rows and untouched ones alike
    t = LazyTable(3, 2)
    assert t.initial == 0.0
    assert t.snapshot().tolist() == [[0.0, 0.0]] * 3
    assert t.rows[2] == [0.0, 0.0]


class _Fan(Refinement):
    """Every one of ``n`` new keys refines the single old key 0."""

    def __init__(self, n: int) -> None:
        self.n_keys_before = 1
        self.n_keys_after = n

    def parent(self, key: int) -> int:
        return 0


def test_refining_a_dense_table_beyond_the_limit_is_refused_by_name() -> None:
    # DENSE_LIMIT + 1 keys of 1 action: one entry too many, refused before anything is built
    with pytest.raises(ValueError, match=r"^refining a DenseTable: n_keys="):
        DenseTable(1, 1).refine(_Fan(DENSE_LIMIT + 1))
