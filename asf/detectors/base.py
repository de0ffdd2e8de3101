"""The detector interface: does learning settle?

A detector consumes the :class:`~asf.stats.UpdateStats` of every learning step of one agent and
answers with a :class:`~asf.stats.Verdict` when it judges that learning does not settle, ``None``
otherwise. It knows nothing of focus strategies, tables or environments.

Override
--------
:meth:`~asf.detectors.ConvergenceDetector.observe` and
:meth:`~asf.detectors.ConvergenceDetector.reset`; for saved agents (:mod:`asf.saving`), also
:meth:`~asf.detectors.ConvergenceDetector.state_dict` and
:meth:`~asf.detectors.ConvergenceDetector.load_state_dict` when the detector keeps windows or
statistics.

Invariants a subclass must keep
-------------------------------
* Deterministic: the same sequence of statistics gives the same verdicts (no randomness).
* Cheap: ``observe`` runs once per agent step; its cost must not grow with the Q-table or with the
  number of steps seen (bounded windows only).
* After :meth:`reset` the detector behaves as if newly constructed (the agent resets it after every
  expansion, since statistics of the old focus say nothing about the new one).
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from typing import Any

from asf.components import BuildContext
from asf.stats import UpdateStats, Verdict

__all__ = ["ConvergenceDetector"]


class ConvergenceDetector(abc.ABC):
    """Abstract convergence detector of one agent (see the module docstring for the contract)."""

    #: ``True`` when the detector reads per-state statistics
    #: (:attr:`UpdateStats.by_state <asf.stats.UpdateStats.by_state>`): a learner built for a
    #: method then records them.
    wants_state_stats: bool = False

    @classmethod
    def from_context(cls, ctx: BuildContext, **params: Any) -> ConvergenceDetector:
        """Build the detector of agent ``ctx.agent`` for a method (see :mod:`asf.components`).

        The default calls ``cls(**params)``, the detector knowing nothing of its context; the
        focus is built before it (``ctx.focus``). ``params`` are the values of the parameters
        the class declares.
        """
        return cls(**params)

    @abc.abstractmethod
    def observe(self, stats: UpdateStats) -> Verdict | None:
        """Take the statistics of one update; return a verdict if learning does not settle."""

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget everything observed so far."""

    def state_dict(self) -> dict[str, Any]:
        """What the detector has observed, as plain data, for saved agents (:mod:`asf.saving`).

        Plain data: dicts with string keys, lists, strings, numbers, booleans and ``None``.
        Its parameters are saved apart; this is the rest (windows, running statistics).
        Default: ``{}``, right for a detector without memory.
        """
        return {}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict`'s ``state`` into a detector just built by ``from_context``.

        Raise ``ValueError`` or ``TypeError`` if ``state`` is not what :meth:`state_dict` gives.
        Default: accepts ``{}`` only.
        """
        if state:
            raise ValueError(
                f"{type(self).__name__} does not define load_state_dict, but the saved state "
                f"has {', '.join(sorted(map(str, state)))}"
            )
