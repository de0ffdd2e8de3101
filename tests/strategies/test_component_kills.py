"""FocusMap's text form, pinned (mutation testing found no test reading it)."""

from __future__ import annotations

from asf.strategies import FocusMap


def test_repr_names_the_agent_the_key_count_and_the_distinct_seen_sets() -> None:
    # agent 0 of sizes (2, 3): own state 0 sees nothing (1 key), own state 1 sees agent 1 (3 keys)
    fmap = FocusMap(0, (2, 3)).with_seen([1], (1,))
    assert repr(fmap) == "FocusMap(agent=0, n_keys=4, seen-sets=[(), (1,)])"
