"""The focus interface: which part of the joint state an agent looks at.

A focus is a map ``key(joint_state) -> int``. When a detector reports that learning does not
settle, the agent asks its focus to :meth:`~asf.strategies.StateFocus.expand`; a strategy that
agrees returns a :class:`~asf.qtable.Refinement` and from then on produces finer keys.

Override
--------
:meth:`~asf.strategies.StateFocus.key`, :attr:`~asf.strategies.StateFocus.n_keys`,
:meth:`~asf.strategies.StateFocus.expand`, and :meth:`~asf.strategies.StateFocus.local_state`.
Most strategies are easier to write on top of
:class:`asf.strategies.ComponentFocus`, which implements all four from a single decision: which
other state components to look at in which local states. A focus with state of its own (what
it expanded to) also overrides :meth:`~asf.strategies.StateFocus.state_dict` and
:meth:`~asf.strategies.StateFocus.load_state_dict`, so that saved agents keep it
(:mod:`asf.saving`).

Invariants a subclass must keep
-------------------------------
For the focus before an expansion (``key``) and after it (``key'``), with the returned refinement's
``parent`` map, for every joint state ``s``:

* refinement: ``key(s) == parent(key'(s))``;
* value preservation then follows for every table backend: ``Q'(key'(s), a) == Q(key(s), a)``
  for every action ``a`` (eq. 3.3 of the paper).

Keys are integers in ``range(n_keys)``; ``local_state(key(s))`` is the agent's own component of
``s``. :func:`asf.testing.check_focus_strategy` checks all of this on a user's subclass.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence
from typing import Any

from asf.components import BuildContext
from asf.qtable import QTable, Refinement
from asf.stats import UpdateStats, Verdict

__all__ = ["JointState", "StateFocus"]

#: A joint state: one integer local state per component (for the grid world: one cell per agent).
JointState = Sequence[int]


class StateFocus(abc.ABC):
    """Abstract focus of one agent (see the module docstring for the contract).

    Attributes
    ----------
    agent : int
        Index of the agent's own component in the joint state.
    sizes : tuple[int, ...]
        Number of local states of every component of the joint state.
    """

    agent: int
    sizes: tuple[int, ...]
    #: Set to ``True`` in a subclass whose :meth:`observe` should be called after every update
    #: (relevance measures); ``False`` spares the per-step call.
    observes: bool = False
    #: ``True`` in a subclass that may drop dimensions again (:meth:`contraction`); the agent then
    #: asks it between trials.
    contracts: bool = False

    @classmethod
    def from_context(cls, ctx: BuildContext, **params: Any) -> StateFocus:
        """Build the focus of agent ``ctx.agent`` for a method (see :mod:`asf.components`).

        The default calls ``cls(ctx.agent, ctx.sizes, **params)``; override it when the focus
        needs more of its context (a grid-aware focus reads ``ctx.env``). ``params`` are the
        values of the parameters the class declares (its nested ``Params`` attrs class).
        """
        return cls(ctx.agent, ctx.sizes, **params)  # type: ignore[call-arg]

    @abc.abstractmethod
    def key(self, joint: JointState) -> int:
        """Return the key, in ``range(self.n_keys)``, of joint state ``joint``."""

    @property
    @abc.abstractmethod
    def n_keys(self) -> int:
        """Number of distinct keys of the current focus."""

    @abc.abstractmethod
    def expand(self, verdict: Verdict) -> Refinement | None:
        """Refine the focus in answer to ``verdict``; return the refinement, or ``None`` to decline.

        A strategy that returns a refinement must already produce the new keys when this method
        returns. Returning ``None`` leaves the focus unchanged.
        """

    @abc.abstractmethod
    def local_state(self, key: int) -> int:
        """Return the agent's own local state of the joint states that map to ``key``."""

    def observe(self, joint: JointState, stats: UpdateStats) -> None:
        """See one update: ``joint`` is the joint state the updated transition started from.

        Called only when :attr:`observes` is ``True``. Default: nothing.
        """
        return None

    def contraction(self, table: QTable, visits: Mapping[int, Sequence[int]]) -> Refinement | None:
        """Between trials: coarsen the focus again if some dimensions stopped mattering.

        Called only when :attr:`contracts` is ``True``, with the learner's table and visit counts.
        A strategy that contracts switches to the coarser keys and returns the refinement *from
        the coarse keys to the current ones* (its ``parent`` maps a current key to the coarse key
        it merges into); the learner then merges rows (:meth:`asf.qtable.DenseTable.coarsen`).
        Default: ``None``.
        """
        return None

    @property
    def exhausted(self) -> bool:
        """Whether no verdict can make this focus expand any more.

        ``False`` unless a subclass says otherwise.
        """
        return False

    def describe(self) -> dict[str, object]:
        """Plain-data account of the current focus (for results files)."""
        return {"type": type(self).__name__, "n_keys": self.n_keys}

    def state_dict(self) -> dict[str, Any]:
        """What the focus learned, as plain data, for saved agents (:mod:`asf.saving`).

        Plain data: dicts with string keys, lists, strings, numbers, booleans and ``None``.
        Only what ``from_context`` with the same parameters does not rebuild: a focus that
        expands saves what it expanded to. Default: ``{}`` (nothing changes);
        :class:`~asf.strategies.ComponentFocus` saves its map.
        """
        return {}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict`'s ``state`` into a focus just built by ``from_context``.

        Raise ``ValueError`` or ``TypeError`` if ``state`` is not what :meth:`state_dict` gives.
        Default: accepts ``{}`` only.
        """
        if state:
            raise ValueError(
                f"{type(self).__name__} does not define load_state_dict, but the saved state "
                f"has {', '.join(sorted(map(str, state)))}"
            )
