"""The paper's three foci: single agent, full state, and the one-leap expansion (ASF-Q)."""

from __future__ import annotations

from collections.abc import Sequence

from asf.stats import Verdict
from asf.strategies.component import ComponentFocus, FocusMap, _check_agent, _check_sizes

__all__ = ["FullStateFocus", "OneLeapFocus", "SingleAgentFocus"]


class SingleAgentFocus(ComponentFocus):
    """The agent's own local state only; never expands (eq. 3.1, "single-agent Q-learning").

    Parameters
    ----------
    agent : int
        Own component.
    sizes : sequence of int
        Local-state counts of every component.

    Examples
    --------
    >>> f = SingleAgentFocus(0, (25, 25))
    >>> f.n_keys, f.key((7, 3))
    (25, 7)
    """

    def __init__(self, agent: int, sizes: Sequence[int]) -> None:
        super().__init__(agent, sizes)

    @property
    def exhausted(self) -> bool:
        return True


class FullStateFocus(ComponentFocus):
    """The complete joint state from the start ("full-state Q-learning"); never expands.

    Examples
    --------
    >>> FullStateFocus(0, (25, 25)).n_keys
    625
    """

    def __init__(self, agent: int, sizes: Sequence[int]) -> None:
        # Checked before the per-state list is built: bad sizes must not allocate.
        checked = _check_sizes(sizes)
        _check_agent(agent, len(checked))
        others = tuple(j for j in range(len(checked)) if j != agent)
        super().__init__(agent, checked, [others] * checked[agent])

    @property
    def exhausted(self) -> bool:
        return True


class OneLeapFocus(ComponentFocus):
    """The paper's ASF-Q focus: own state until the first verdict, then the full state in one leap.

    On the first verdict every key ``s_i`` is replaced by the keys ``(s_1, ..., s_n)`` with that
    own state, each starting from the learned ``Q(s_i, ·)`` (eq. 3.3). Later verdicts are declined.

    Examples
    --------
    >>> from asf.stats import Verdict
    >>> f = OneLeapFocus(0, (25, 25))
    >>> f.n_keys
    25
    >>> r = f.expand(Verdict())
    >>> (r.n_keys_before, r.n_keys_after, f.n_keys, f.exhausted)
    (25, 625, 625, True)
    """

    def __init__(self, agent: int, sizes: Sequence[int]) -> None:
        super().__init__(agent, sizes)

    def propose(self, verdict: Verdict) -> FocusMap | None:
        return self.map.with_seen(None, self.others())

    @property
    def exhausted(self) -> bool:
        return all(len(c) == len(self.sizes) - 1 for c in self.map.seen)
