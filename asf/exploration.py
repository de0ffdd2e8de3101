"""ε-greedy exploration with random tie-breaking and the paper's schedule."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import attrs

from asf._plain import as_float, fields
from asf._validate import in_closed, one_of
from asf.components import BuildContext, param
from asf.rng import UniformStream

__all__ = ["EpsilonGreedy"]


@attrs.define(eq=False)
class EpsilonGreedy:
    """ε-greedy action selection; ties between greedy actions are broken uniformly at random.

    The paper's schedule is "random exploration with ε = 0.3 decaying with the trials count
    (ε ← ε/N_trials at the beginning of each trial)". We read it as ``ε_N = ε0 / N`` at the start of
    trial ``N = 1, 2, ...`` (dividing the *current* ε by ``N`` every trial would give ``ε0 / N!``,
    which stops exploring after a handful of trials). ``schedule="constant"`` keeps ``ε0``.

    Parameters
    ----------
    epsilon0 : float, default 0.3
        Initial exploration probability, in ``[0, 1]``. Paper: 0.3.
    schedule : {"paper", "constant"}, default "paper"
        ``ε0 / N`` or constant ``ε0``.

    Examples
    --------
    >>> import numpy as np
    >>> from asf.rng import UniformStream
    >>> pol = EpsilonGreedy(0.3)
    >>> pol.start_trial(3)
    >>> round(pol.epsilon, 3)
    0.1
    >>> pol.select([0.0, 2.0, 1.0], UniformStream(np.random.default_rng(1)))[1]
    True
    """

    epsilon0: float = param(
        0.3,
        validator=in_closed("epsilon0", 0.0, 1.0),
        help="initial exploration probability ε0, in [0, 1]",
    )
    schedule: str = param(
        "paper",
        validator=one_of("schedule", ("paper", "constant")),
        choices=("paper", "constant"),
        help="ε schedule: paper (ε0/N in trial N) or constant",
    )
    epsilon: float = attrs.field(init=False)

    @classmethod
    def from_context(cls, ctx: BuildContext, **params: Any) -> EpsilonGreedy:
        """Exploration of ``ctx.agent`` for a method: ``cls(**params)``."""
        return cls(**params)

    def __attrs_post_init__(self) -> None:
        self.epsilon = self.epsilon0

    def start_trial(self, trial: int) -> None:
        """Set ε for trial ``trial`` (counted from 1)."""
        if trial < 1:
            raise ValueError(f"trial must be >= 1, got {trial}")
        self.epsilon = self.epsilon0 / trial if self.schedule == "paper" else self.epsilon0

    def state_dict(self) -> dict[str, Any]:
        """The current ε, for saved agents (:mod:`asf.saving`); subclasses with more state
        extend it."""
        return {"epsilon": self.epsilon}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict`'s ``state`` (``ValueError``/``TypeError`` if it does not
        fit)."""
        st = fields(state, type(self).__name__, ("epsilon",))
        eps = as_float(st["epsilon"], "epsilon")
        if not 0.0 <= eps <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {eps}")
        self.epsilon = eps

    def select(self, values: Sequence[float], stream: UniformStream) -> tuple[int, bool]:
        """Choose an action for a row of Q-values.

        Returns
        -------
        action : int
        greedy : bool
            Whether the action is among the greedy ones (Watkins's Q(λ) keeps traces then).
        """
        best = max(values)
        eps = self.epsilon
        if eps and stream.random() < eps:
            a = stream.integer(len(values))
            return a, values[a] == best
        if values.count(best) == 1:
            return values.index(best), True
        return greedy_action(values, best, stream), True


def greedy_action(values: Sequence[float], best: float, stream: UniformStream) -> int:
    """A greedy action of ``values`` (whose maximum is ``best``), ties broken at random."""
    ties = values.count(best)
    i = values.index(best)
    if ties == 1:
        return i
    pick = stream.integer(ties)
    while pick:
        i = values.index(best, i + 1)
        pick -= 1
    return i
