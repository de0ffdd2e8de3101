"""Q-value storage keyed by focus keys.

A table maps an integer focus key to a *row*: a mutable Python list with one float per action. The
learner reads and writes rows in place, so the per-step path touches only Python lists and floats
(cheaper than scalar numpy indexing; see ``docs/architecture.md``). Whole-table work -- refining the
table after an expansion, saving, plotting -- goes through numpy.

Two backends share that row interface and give bit-identical learning for the same seed:

* :class:`DenseTable` pre-allocates a row for every key of the key space. The default, and the
  right choice for small spaces (the paper's tables have at most a few thousand entries).
* :class:`LazyTable` creates a row the first time a key is touched, copying its parent's values, so
  memory grows with the joint keys visited rather than with the size of the joint space.

A :class:`Refinement` is what a focus strategy hands a table when its keys become finer: the map
from each new key to the old key it refines. Tables never need to know how keys are built.
"""

from __future__ import annotations

import abc
import contextlib
import gc
import itertools
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

__all__ = [
    "DENSE_LIMIT",
    "MAX_KEYS",
    "DenseTable",
    "LazyTable",
    "QTable",
    "Refinement",
    "Storage",
    "check_dense_size",
    "make_table",
]

Storage = Literal["dense", "lazy"]
Row = list[float]

#: Most Q-values (keys x actions) a :class:`DenseTable` may allocate: 10,000,000 entries, about
#: 1 GB as Python lists. The same value as ``asf.experiments.parallel.DENSE_LIMIT``, which applies
#: it to whole runs. Larger tables are refused *before* anything is allocated; use
#: ``storage='lazy'`` (:class:`LazyTable`), or assign a larger value to
#: ``asf.qtable.DENSE_LIMIT`` if the memory is there.
DENSE_LIMIT = 10_000_000

#: Largest key space of any table: ``2**63 - 1`` keys, so that every key fits numpy's int64
#: (:meth:`QTable.stored_keys`, :meth:`Refinement.parents`).
MAX_KEYS = 2**63 - 1


class Refinement(abc.ABC):
    """A map from the keys of a finer focus to the keys of the focus it replaces.

    For every joint state ``s``: ``old_key(s) == parent(new_key(s))``. A table refined with it gives
    every new key a copy of its parent's row, which is eq. 3.3 of the paper: right after the
    refinement the agent reads the same Q-values for every joint state.

    Subclasses implement :meth:`parent`; :meth:`parents` has a vectorised default that subclasses
    may override for speed.
    """

    #: Number of keys of the focus before the refinement.
    n_keys_before: int
    #: Number of keys of the focus after the refinement.
    n_keys_after: int

    @abc.abstractmethod
    def parent(self, key: int) -> int:
        """Return the old key that new key ``key`` refines."""

    def parents(self) -> npt.NDArray[np.int64]:
        """Return ``parent(k)`` for every new key ``k`` as an array of length ``n_keys_after``."""
        return np.fromiter(
            (self.parent(k) for k in range(self.n_keys_after)), np.int64, self.n_keys_after
        )

    def describe(self) -> dict[str, Any]:
        """Plain-data account of what the refinement added (stored in expansion records)."""
        return {"n_keys_before": self.n_keys_before, "n_keys_after": self.n_keys_after}


class QTable(abc.ABC):
    """Storage of Q-values: an integer key gives a mutable row of ``n_actions`` floats.

    Attributes
    ----------
    rows
        Indexable by key (``rows[key]`` returns the row list, creating it if the backend is lazy).
        Learners hold on to it and write rows in place.
    n_keys : int
        Size of the key space.
    n_actions : int
        Length of every row.
    """

    rows: Any
    n_keys: int
    n_actions: int

    @property
    @abc.abstractmethod
    def n_entries(self) -> int:
        """Number of Q-values held in memory (rows materialised times actions)."""

    @abc.abstractmethod
    def refine(self, refinement: Refinement) -> QTable:
        """Return a new table over the refined keys, every row copied from its parent (eq. 3.3)."""

    def coarsen(
        self, refinement: Refinement, visits: Mapping[int, Sequence[int]] | None = None
    ) -> QTable:
        """Return a table over coarser keys, each row merging the rows of its children.

        ``refinement`` goes from the *coarse* keys to this table's keys (``parent`` maps a key of
        this table to the coarse key it merges into). See :meth:`DenseTable.coarsen` for the rule.
        Backends that cannot merge raise ``NotImplementedError`` (the default).
        """
        raise NotImplementedError(
            f"{type(self).__name__} does not support contraction; use storage='dense'"
        )

    @abc.abstractmethod
    def stored_keys(self) -> npt.NDArray[np.int64]:
        """Keys whose rows are held in memory, ascending."""

    def to_numpy(self) -> npt.NDArray[np.float64]:
        """Rows of :meth:`stored_keys` as a ``(len(keys), n_actions)`` float array (a copy)."""
        keys = self.stored_keys()
        rows = self.rows
        out = np.empty((len(keys), self.n_actions))
        for i, k in enumerate(keys.tolist()):
            out[i] = rows[k]
        return out

    def snapshot(self) -> npt.NDArray[np.float64]:
        """Values of *every* key, ``(n_keys, n_actions)``, without materialising lazy rows.

        Meant for small key spaces (tests, checks); it allocates the full table.
        """
        return self.to_numpy()

    def __getitem__(self, key: int) -> Row:
        return self.rows[key]  # type: ignore[no-any-return]


@contextlib.contextmanager
def _gc_paused() -> Iterator[None]:
    """Pause the cyclic garbage collector while a whole table's rows are built.

    Every new row list counts towards the collector's allocation threshold, and the collections
    it triggers walk the young lists again and again (and, now and then, every table alive).
    Rows (lists of floats) never form reference cycles, so pausing misses no garbage; one
    collection over the new rows follows when the collector runs again. Measured in distant-3
    runs of method asf-contract (91,125 keys): a refinement took 31-50 ms with the collector
    running and 14-19 ms paused. The previous state is restored, also on an exception.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _check_sizes(n_keys: int, n_actions: int) -> None:
    for name, value in (("n_keys", n_keys), ("n_actions", n_actions)):
        # ValueError for a wrong type too: the documented contract of the table constructors.
        if (
            isinstance(value, (bool, np.bool_))
            or not isinstance(value, (int, np.integer))
            or value < 1
        ):
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if value > MAX_KEYS:
            raise ValueError(
                f"{name} must be at most 2**63 - 1 (asf.qtable.MAX_KEYS, keys must fit int64), "
                f"got {value!r}"
            )


def check_dense_size(n_keys: int, n_actions: int, what: str = "DenseTable") -> None:
    """Refuse a dense table of more than :data:`DENSE_LIMIT` entries, before it is allocated.

    Raises
    ------
    ValueError
        Naming ``what``, the sizes, the limit and how to lift it (and for sizes that are not
        positive integers within :data:`MAX_KEYS`).
    """
    _check_sizes(n_keys, n_actions)
    entries = int(n_keys) * int(n_actions)
    if entries > DENSE_LIMIT:
        raise ValueError(
            f"{what}: n_keys={int(n_keys):,} x n_actions={int(n_actions):,} = {entries:,} "
            f"Q-values, more than dense storage allows (asf.qtable.DENSE_LIMIT = "
            f"{DENSE_LIMIT:,}); use storage='lazy' (rows allocated only when touched) or raise "
            f"asf.qtable.DENSE_LIMIT"
        )


class DenseTable(QTable):
    """Every row of the key space allocated up front.

    Parameters
    ----------
    n_keys, n_actions : int
        Shape of the table.
    initial : float, default 0.0
        Initial Q-value.

    Examples
    --------
    >>> t = DenseTable(3, 2)
    >>> t.rows[1][0] = 5.0
    >>> t.to_numpy().tolist()
    [[0.0, 0.0], [5.0, 0.0], [0.0, 0.0]]
    """

    def __init__(self, n_keys: int, n_actions: int, initial: float = 0.0) -> None:
        check_dense_size(n_keys, n_actions)
        self.n_keys = int(n_keys)
        self.n_actions = int(n_actions)
        # list(map(list, repeat(row, n))) copies one template row n times at C speed: 1.5x
        # faster than a comprehension for a 10^6-key table, the same rows.
        template = [float(initial)] * self.n_actions
        with _gc_paused():
            self.rows: list[Row] = list(map(list, itertools.repeat(template, self.n_keys)))

    @classmethod
    def from_array(cls, values: npt.ArrayLike) -> DenseTable:
        """Build a dense table from a ``(n_keys, n_actions)`` array."""
        arr = np.asarray(values, dtype=np.float64)
        if arr.ndim != 2:
            raise ValueError(
                f"values must be 2-dimensional (keys x actions), got shape {arr.shape}"
            )
        table = cls.__new__(cls)
        table.n_keys, table.n_actions = (int(x) for x in arr.shape)
        _check_sizes(table.n_keys, table.n_actions)
        table.rows = arr.tolist()
        return table

    @property
    def n_entries(self) -> int:
        return self.n_keys * self.n_actions

    def stored_keys(self) -> npt.NDArray[np.int64]:
        return np.arange(self.n_keys, dtype=np.int64)

    def to_numpy(self) -> npt.NDArray[np.float64]:
        return np.array(self.rows, dtype=np.float64).reshape(self.n_keys, self.n_actions)

    def refine(self, refinement: Refinement) -> DenseTable:
        _check_refinement(self, refinement)
        check_dense_size(refinement.n_keys_after, self.n_actions, "refining a DenseTable")
        rows = self.rows
        # Copying each parent's row list shares its float objects: the values are the same
        # objects, and the new table holds 0.47x the memory of one rebuilt through numpy
        # (benchmarks/bench_memory.py).
        table = DenseTable.__new__(DenseTable)
        table.n_keys = refinement.n_keys_after
        table.n_actions = self.n_actions
        parents = refinement.parents().tolist()
        # map(list.copy, ...) instead of a comprehension of rows[p][:]: 20% faster at 91,125 keys
        with _gc_paused():
            table.rows = list(map(list.copy, map(rows.__getitem__, parents)))
        return table

    def coarsen(
        self, refinement: Refinement, visits: Mapping[int, Sequence[int]] | None = None
    ) -> DenseTable:
        """Merge the rows of every group of keys that share a coarse key (contraction).

        For every coarse key ``c``, with ``n(k)`` the number of updates of child key ``k`` (its
        visit counts summed over actions):

        * if some child was visited, every value is the visit-weighted mean
          ``Q(c, a) = sum_k n(k) Q(k, a) / sum_k n(k)`` (unvisited children carry no weight);
        * if none was, the plain mean of the children's rows.

        What this preserves: every merged value lies between the smallest and the largest value
        of its children (it is clipped there against rounding); a group whose children all hold
        the same value, or in which only one child was visited, keeps that child's value exactly,
        so refining and then coarsening back without learning in between is the identity; and an
        action that is greedy in every visited child stays greedy in the merged row. What it does
        not preserve: the values of children that disagree (the detail is lost; that is the
        point of dropping a dimension).

        Parameters
        ----------
        refinement : Refinement
            From the coarse keys (``n_keys_before``) to this table's keys (``n_keys_after``).
        visits : mapping of int to sequence of int, optional
            Visit counts of this table's keys, per action; missing keys count as unvisited.

        Raises
        ------
        ValueError
            If the refinement does not end at this table, a coarse key has no child, or a key of
            ``visits`` is not one of this table's keys.
        """
        if refinement.n_keys_after != self.n_keys:
            raise ValueError(
                f"coarsening expects a table of {refinement.n_keys_after} keys, this one has "
                f"{self.n_keys}"
            )
        if visits and not (0 <= min(visits) and max(visits) < self.n_keys):
            outside = sorted(k for k in visits if not 0 <= k < self.n_keys)
            raise ValueError(
                f"visits: keys must be this table's keys, 0 to {self.n_keys - 1}; got "
                f"{', '.join(map(str, outside[:5]))}{' ...' if len(outside) > 5 else ''}"
            )
        n_coarse = refinement.n_keys_before
        parents = refinement.parents()
        counts = np.bincount(parents, minlength=n_coarse)
        if np.any(counts == 0):
            raise ValueError("every coarse key must have at least one child")
        rows = self.rows
        # Only the groups of several children need the numpy merge below; every other coarse key
        # takes its one child's row. A contraction merges the keys of a few local states and
        # only renumbers the rest, so this skips the round trip of the whole table through numpy
        # (to_numpy, ten grouped ufunc passes, tolist). Contracting 3 of 45 local states of a
        # distant-3 table (91,125 keys, three other tables alive): 260 ms that way, 37 ms now,
        # the collector's pass over the new rows included. Values are those of the whole-table
        # computation bit for bit (tests/strategies/test_contraction.py).
        child = np.empty(n_coarse, dtype=np.int64)
        child[parents] = np.arange(self.n_keys, dtype=np.int64)  # the child, for single groups
        # list.copy shares the float objects (the values are exact); each row a list of its own
        with _gc_paused():
            table_rows: list[Row] = list(map(list.copy, map(rows.__getitem__, child.tolist())))
        single = counts[parents] == 1
        if visits:
            for k, v in visits.items():
                if single[k] and sum(v) > 0:
                    # the whole-table rule adds a visited only child to 0.0 (turns -0.0 into 0.0)
                    table_rows[int(parents[k])] = [x + 0.0 for x in rows[k]]
        members = np.flatnonzero(~single)
        if len(members):
            groups, sub_parents = np.unique(parents[members], return_inverse=True)
            per_key = np.zeros(self.n_keys)
            if visits:
                keys = np.fromiter(visits.keys(), np.int64, len(visits))
                per_key[keys] = [float(sum(v)) for v in visits.values()]
            q = np.array([rows[k] for k in members.tolist()], dtype=np.float64).reshape(
                len(members), self.n_actions
            )
            merged = _merge_groups(q, per_key[members], sub_parents.ravel(), len(groups))
            for c, row in zip(groups.tolist(), merged.tolist(), strict=True):
                table_rows[c] = row
        table = DenseTable.__new__(DenseTable)
        table.n_keys = n_coarse
        table.n_actions = self.n_actions
        table.rows = table_rows
        return table


def _merge_groups(
    q: npt.NDArray[np.float64],
    per_key: npt.NDArray[np.float64],
    parents: npt.NDArray[np.intp],
    n_groups: int,
) -> npt.NDArray[np.float64]:
    """The merged rows of :meth:`DenseTable.coarsen`: ``q[i]`` (weight ``per_key[i]``) goes into
    group ``parents[i]``; rows in ascending key order, every group non-empty."""
    n_actions = q.shape[1]
    # One weight per key, the same for every action: a convex combination of whole rows,
    # which is what keeps a shared greedy action greedy.
    w = np.repeat(per_key[:, None], n_actions, axis=1)
    shape = (n_groups, n_actions)

    def group_sum(values: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        out = np.zeros(shape)
        np.add.at(out, parents, values)
        return out

    wsum = group_sum(w)
    counts = np.bincount(parents, minlength=n_groups).astype(np.float64)[:, None]
    weighted = group_sum(w * q) / np.where(wsum > 0, wsum, 1.0)
    plain = group_sum(q) / counts
    merged = np.where(wsum > 0, weighted, plain)
    lo = np.full(shape, np.inf)
    hi = np.full(shape, -np.inf)
    np.minimum.at(lo, parents, q)
    np.maximum.at(hi, parents, q)
    merged = np.clip(merged, lo, hi)
    merged = np.where(lo == hi, lo, merged)  # children agree: exact
    n_visited = group_sum((w > 0).astype(np.float64))
    only = group_sum(np.where(w > 0, q, 0.0))  # the one visited child's value, exactly
    return np.asarray(np.where(n_visited == 1, only, merged), dtype=np.float64)


class _LazyRows(dict[int, Row]):
    """A dict whose missing rows are copied from the parent table on first access."""

    __slots__ = ("_init", "_n_actions", "_parent", "_parent_rows")

    def __init__(
        self,
        n_actions: int,
        initial: float,
        parent: Callable[[int], int] | None,
        parent_rows: _LazyRows | None,
    ) -> None:
        super().__init__()
        self._n_actions = n_actions
        self._init = initial
        self._parent = parent
        self._parent_rows = parent_rows

    def peek(self, key: int) -> Row:
        """The row of ``key`` without materialising it (a stored row itself, else a fresh list)."""
        row = self.get(key)
        if row is not None:
            return row
        if self._parent is None or self._parent_rows is None:
            return [self._init] * self._n_actions
        return list(self._parent_rows.peek(self._parent(key)))

    def __missing__(self, key: int) -> Row:
        if self._parent is None or self._parent_rows is None:
            row = [self._init] * self._n_actions
        else:
            row = list(self._parent_rows.peek(self._parent(key)))
        self[key] = row
        return row


class LazyTable(QTable):
    """Rows created on first touch, copied from the parent table when there is one.

    Reading a key materialises its row (reads and writes both count as touching). After a
    refinement the old table is kept, read-only, as the source of the rows not yet touched, so
    learning is identical to :class:`DenseTable` for the same seed while memory grows with the keys
    visited.

    Parameters
    ----------
    n_keys, n_actions : int
        Shape of the key space (``n_keys`` may be astronomically large).
    initial : float, default 0.0
        Initial Q-value of rows that have no parent.

    Examples
    --------
    >>> t = LazyTable(10**12, 5)
    >>> t.rows[123456789][2] += 1.0
    >>> t.n_entries
    5
    """

    def __init__(self, n_keys: int, n_actions: int, initial: float = 0.0) -> None:
        _check_sizes(n_keys, n_actions)
        self.n_keys = int(n_keys)
        self.n_actions = int(n_actions)
        self.initial = float(initial)
        self.rows: _LazyRows = _LazyRows(self.n_actions, self.initial, None, None)

    @property
    def n_entries(self) -> int:
        return len(self.rows) * self.n_actions

    def stored_keys(self) -> npt.NDArray[np.int64]:
        return np.array(sorted(self.rows), dtype=np.int64)

    def snapshot(self) -> npt.NDArray[np.float64]:
        rows = self.rows
        return np.array([rows.peek(k) for k in range(self.n_keys)], dtype=np.float64).reshape(
            self.n_keys, self.n_actions
        )

    def refine(self, refinement: Refinement) -> LazyTable:
        _check_refinement(self, refinement)
        new = LazyTable.__new__(LazyTable)
        new.n_keys = refinement.n_keys_after
        new.n_actions = self.n_actions
        new.initial = self.initial
        new.rows = _LazyRows(self.n_actions, self.initial, refinement.parent, self.rows)
        return new


def _check_refinement(table: QTable, refinement: Refinement) -> None:
    if refinement.n_keys_before != table.n_keys:
        raise ValueError(
            f"refinement starts from {refinement.n_keys_before} keys but the table has "
            f"{table.n_keys}"
        )


def make_table(storage: Storage, n_keys: int, n_actions: int, initial: float = 0.0) -> QTable:
    """Create an empty table with backend ``storage`` (``"dense"`` or ``"lazy"``)."""
    if storage == "dense":
        return DenseTable(n_keys, n_actions, initial)
    if storage == "lazy":
        return LazyTable(n_keys, n_actions, initial)
    raise ValueError(f"storage must be 'dense' or 'lazy', got {storage!r}")


def table_summary(table: QTable) -> Mapping[str, int]:
    """Sizes of a table as plain data."""
    return {"n_keys": table.n_keys, "n_actions": table.n_actions, "n_entries": table.n_entries}
