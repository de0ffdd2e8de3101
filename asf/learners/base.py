"""The learner interface: tabular value learning over focus keys.

Subclass :class:`TabularLearner` to plug in another tabular method (SARSA(λ), double Q, ...). A
learner owns its :class:`~asf.qtable.QTable` and whatever per-trial memory it needs (eligibility
traces). It knows nothing of joint states, detectors or focus strategies: it sees integer keys and
hands back :class:`~asf.stats.UpdateStats`.

Override
--------
``n_actions`` (attribute), :meth:`values`, :meth:`start_trial`, :meth:`update`, :meth:`refine`, and
the ``table`` attribute; for saved agents (:mod:`asf.saving`), :meth:`state_dict` and
:meth:`load_state_dict` when the learner keeps more than its table or holds references into it.

Invariants a subclass must keep
-------------------------------
* :meth:`update` returns the *exact* statistics of what it did: ``n_changed`` is the number of
  table entries whose value is different afterwards, ``abs_change`` the sum of the absolute
  differences. They are computed from the entries the update touched, never by scanning the table,
  so that the per-step cost does not grow with the table.
* :meth:`refine` replaces the table by ``table.refine(refinement)`` and leaves every Q-value the
  agent reads for a joint state unchanged (eq. 3.3); per-trial memory keyed by old keys (traces) is
  dropped or mapped.
* Optional: :meth:`coarsen` merges keys again (contraction), with visit counts in ``visits``
  (key -> per-action counts) when the learner keeps them.
* No randomness: learners are deterministic functions of their inputs. Exploration is a separate
  part (:mod:`asf.exploration`).
"""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence
from typing import Any

from asf.components import BuildContext
from asf.qtable import QTable, Refinement
from asf.stats import UpdateStats

__all__ = ["TabularLearner"]


class TabularLearner(abc.ABC):
    """Abstract tabular learner over integer focus keys (see the module docstring)."""

    #: Number of actions of the agent (length of every row).
    n_actions: int
    #: The Q-table; replaced by :meth:`refine`.
    table: QTable

    @classmethod
    def from_context(cls, ctx: BuildContext, **params: Any) -> TabularLearner:
        """Build the learner of agent ``ctx.agent`` for a method (see :mod:`asf.components`).

        The default calls ``cls(ctx.focus.n_keys, ctx.n_actions, **params)``: the learner is
        built after the focus, over the focus's keys. ``params`` are the values of the
        parameters the class declares.
        """
        return cls(ctx.need_focus().n_keys, ctx.n_actions, **params)  # type: ignore[call-arg]

    @abc.abstractmethod
    def values(self, key: int) -> Sequence[float]:
        """Return the Q-values of ``key``, one per action (do not modify the result)."""

    @abc.abstractmethod
    def start_trial(self) -> None:
        """Forget per-trial memory (eligibility traces) at the start of a trial."""

    @abc.abstractmethod
    def update(
        self,
        key: int,
        action: int,
        reward: float,
        next_key: int,
        next_action: int,
        next_greedy: bool,
        terminal: bool,
    ) -> UpdateStats:
        """Learn from one transition and report what changed.

        Parameters
        ----------
        key, action : int
            The key of the state the action was taken in, and the action.
        reward : float
            Reward received for the transition.
        next_key : int
            Key of the state reached (ignored when ``terminal``).
        next_action : int
            The action already chosen in the state reached (SARSA uses it; Watkins's Q(λ) uses
            ``next_greedy`` to decide whether traces survive).
        next_greedy : bool
            Whether ``next_action`` is greedy with respect to the current values of ``next_key``.
        terminal : bool
            The agent finished: no bootstrapping from ``next_key``.

        Returns
        -------
        UpdateStats
            Exact statistics of the entries this update changed.
        """

    @abc.abstractmethod
    def refine(self, refinement: Refinement) -> None:
        """Switch to the refined table (values preserved, eq. 3.3) and drop old-key memory."""

    def coarsen(self, refinement: Refinement) -> None:
        """Switch to a coarser table whose rows merge their children (contraction).

        ``refinement`` goes from the coarse keys to the current ones. Optional: the default
        raises ``NotImplementedError``. Learners that support it keep per-entry visit counts
        (``visits``) to weight the merge.
        """
        raise NotImplementedError(f"{type(self).__name__} does not support contraction")

    def state_dict(self) -> dict[str, Any]:
        """What the learner keeps besides its table, as plain data, for saved agents.

        Plain data: dicts with string keys, lists, strings, numbers, booleans and ``None``.
        The table is saved apart (:mod:`asf.saving`), and per-trial memory (traces) is not
        saved: agents are saved between trials. Default: ``{}``.
        """
        return {}

    def load_state_dict(self, state: Mapping[str, Any], table: QTable) -> None:
        """Restore ``state`` (from :meth:`state_dict`) and the saved ``table`` into a learner just
        built by ``from_context``.

        Raise ``ValueError`` or ``TypeError`` if they do not fit. Default: accepts ``state == {}``
        and sets :attr:`table`; a learner that keeps references into its table (as
        :class:`~asf.learners.QLambda` keeps its rows) overrides it.
        """
        if state:
            raise ValueError(
                f"{type(self).__name__} does not define load_state_dict, but the saved state "
                f"has {', '.join(sorted(map(str, state)))}"
            )
        if table.n_actions != self.n_actions:
            raise ValueError(
                f"the saved table has {table.n_actions} actions, the learner {self.n_actions}"
            )
        self.table = table
