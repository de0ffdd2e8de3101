"""Summary statistics, the checks of the paper's claims at their thresholds, and summary.md."""

from __future__ import annotations

import statistics
from collections.abc import Callable

import attrs
import pytest

from asf.experiments import Results, RunRecord
from asf.experiments.summary import (
    DEVIATION,
    HELD,
    NOT_HELD,
    check_claims,
    config_stats,
    summary_markdown,
)

N, T = 25, 60


def _exp(trial: int, agent: int = 0) -> dict[str, object]:
    return {
        "agent": agent,
        "trial": trial,
        "step": 3,
        "agent_step": 100 * trial,
        "n_keys_before": 25,
        "n_keys_after": 625,
        "added": {},
        "reason": "",
    }


def _res(
    world: str,
    method: str,
    steps: Callable[[int, int], int],
    *,
    first: Callable[[int], int | None] = lambda r: None,
    greedy: Callable[[int], int | None] = lambda r: 10,
    q: tuple[int, int] = (125, 125),
    q_end: Callable[[int], list[int]] | None = None,
    trials: int = T,
) -> Results:
    runs = []
    for r in range(N):
        t = first(r)
        runs.append(
            RunRecord(
                run=r,
                seed=1000 + r,
                steps_per_trial=[steps(r, k) for k in range(1, trials + 1)],
                expansions=[] if t is None else [_exp(t)],
                q_entries=q_end(r) if q_end else list(q),
                greedy_steps=greedy(r),
            )
        )
    return Results(
        world=world,
        layout="0a\n1b",
        layout_file=None,
        method=method,
        method_description="",
        params={"n_trials": trials, "greedy_cap": 100, "alpha": 0.3},
        seed=0,
        seed_derivation="",
        env={"n_agents": 2},
        q_entries_initial=[125, 125],
        runs=runs,
    )


def _paper_like(trials: int = T) -> dict[tuple[str, str], Results]:
    """Results that behave as section 4.2 says."""
    t = trials
    out = {
        ("a", "single"): _res("a", "single", lambda r, k: 6 + (r % 2), trials=t),
        ("a", "full"): _res("a", "full", lambda r, k: 9, q=(3125, 3125), trials=t),
        ("a", "asf"): _res("a", "asf", lambda r, k: 6 + (r % 2), trials=t),
    }
    for w in ("b", "c"):
        out[w, "single"] = _res(
            w, "single", lambda r, k: 50 if k % 2 else 150, greedy=lambda r: None, trials=t
        )
        out[w, "full"] = _res(
            w, "full", lambda r, k: 100 if k < 20 else 14, q=(3125, 3125), trials=t
        )
        paper = {"b": 20, "c": 10}[w]  # the paper's switch: around trial 20 in (b), 10 in (c)
        out[w, "asf"] = _res(
            w,
            "asf",
            lambda r, k: 30 if k < 12 else 12,
            first=lambda r, p=paper: p - 2 + r % 5,
            q_end=lambda r: [3125, 3125],
            trials=t,
        )
    return out


def _claim(claims: list, word: str):  # type: ignore[no-untyped-def]
    found = [c for c in claims if word in c.text]
    assert len(found) == 1, word
    return found[0]


def test_config_stats() -> None:
    res = _res(
        "b",
        "asf",
        lambda r, k: k + r,
        first=lambda r: None if r < 5 else r,
        greedy=lambda r: None if r % 2 else 9,
        q_end=lambda r: [125, 3125],
    )
    s = config_stats(res)
    assert (s.n_runs, s.n_trials, s.n_expanded) == (N, T, N - 5)
    assert s.first_expansions == list(range(5, N))
    assert s.median_first == statistics.median(range(5, N))
    assert s.last_n == 20
    # Run r's last 20 trials are 41 + r ... 60 + r: mean 50.5 + r; averaged over r = 0..24.
    assert s.last_mean == pytest.approx(50.5 + 12)
    assert s.last_wobble == pytest.approx(statistics.stdev(range(41, 61)))
    assert s.total_mean == pytest.approx(sum(range(1, T + 1)) + 12 * T)
    assert s.greedy_successes == 13
    assert s.q_before == [125, 125] and s.q_after == pytest.approx(1625)


def test_every_claim_holds_on_paper_like_results() -> None:
    claims = check_claims(_paper_like())
    assert len(claims) == 8
    assert all(c.held for c in claims), [c.text for c in claims if not c.held]


def test_claims_need_their_configurations() -> None:
    only_a = {k: v for k, v in _paper_like().items() if k[0] == "a"}
    texts = [c.text for c in check_claims(only_a)]
    assert any("world (a)" in t for t in texts)
    assert not any("trial 20 in (b)" in t for t in texts)


@pytest.mark.parametrize(("n_expanded", "held"), [(1, True), (2, False)])
def test_at_most_one_false_expansion_on_a(n_expanded: int, held: bool) -> None:
    res = _paper_like()
    res["a", "asf"] = _res(
        "a", "asf", lambda r, k: 6 + (r % 2), first=lambda r: 50 if r < n_expanded else None
    )
    assert _claim(check_claims(res), "equivalent").held is held


def test_a_run_without_expansion_must_equal_single_agent() -> None:
    res = _paper_like()
    res["a", "asf"] = _res("a", "asf", lambda r, k: 6 + (r % 2) + (r == 3 and k == 7))
    c = _claim(check_claims(res), "equivalent")
    assert not c.held
    assert "24 of 25 runs identical" in " ".join(ch.numbers for ch in c.checks)


@pytest.mark.parametrize(("successes", "held"), [(15, True), (16, False)])
def test_single_agent_greedy_threshold(successes: int, held: bool) -> None:
    res = _paper_like()
    res["c", "single"] = _res(
        "c",
        "single",
        lambda r, k: 50 if k % 2 else 150,
        greedy=lambda r: 20 if r < successes else None,
    )
    assert _claim(check_claims(res), "cannot solve").held is held


@pytest.mark.parametrize(("successes", "held"), [(24, True), (23, False)])
def test_asf_greedy_threshold(successes: int, held: bool) -> None:
    res = _paper_like()
    res["b", "asf"] = attrs.evolve(
        res["b", "asf"],
        runs=[
            attrs.evolve(r, greedy_steps=12 if r.run < successes else None)
            for r in res["b", "asf"].runs
        ],
    )
    assert _claim(check_claims(res), "converges").held is held


@pytest.mark.parametrize(
    ("first", "verdict"),
    [
        (20, HELD),
        (15, HELD),
        (25, HELD),  # "around trial 20": within ±5
        (14, DEVIATION),
        (26, DEVIATION),
        (5, DEVIATION),  # still "soon" (5-50), but not around 20
        (50, DEVIATION),
        (4, NOT_HELD),
        (51, NOT_HELD),
    ],
)
def test_median_first_expansion_window(first: int, verdict: str) -> None:
    res = _paper_like()
    res["b", "asf"] = _res("b", "asf", lambda r, k: 30 if k < 12 else 12, first=lambda r: first)
    c = _claim(check_claims(res), "soon detects")
    assert c.verdict == verdict
    assert c.held is (verdict == HELD)
    exact = [ch for ch in c.checks if ch.exact]
    assert [ch.paper for ch in exact] == ["around trial 20", "around trial 10"]
    assert [ch.passed for ch in exact] == [verdict == HELD, True]


@pytest.mark.parametrize(
    ("full_last", "verdict"), [(14, HELD), (15, HELD), (16, DEVIATION), (60, DEVIATION)]
)
def test_slightly_worse_means_at_most_25_percent(full_last: int, verdict: str) -> None:
    # ASF-Q ends at 12 steps per trial: 1.25 x 12 = 15
    res = _paper_like()
    res["c", "full"] = _res("c", "full", lambda r, k: 100 if k < 20 else full_last, q=(3125, 3125))
    c = _claim(check_claims(res), "slightly worse policies than ASF-Q")
    assert c.verdict == verdict
    (dev,) = [ch for ch in c.checks if ch.exact and ch.what.startswith("(c)")]
    assert dev.paper == "slightly worse" and dev.passed is (verdict == HELD)


def test_the_summary_opens_with_the_deviations_in_plain_words() -> None:
    res = _paper_like()
    assert "departs from the paper" not in summary_markdown(res)  # nothing to say
    res["c", "asf"] = _res("c", "asf", lambda r, k: 30 if k < 12 else 12, first=lambda r: 33)
    text = summary_markdown(res, command="asf reproduce")
    head = text.split("## World", 1)[0]
    assert "**Where this reproduction departs from the paper:**" in head
    assert (
        "On (c) ASF-Q switches later than the paper says: median first expansion at trial "
        "33.0, the paper's is around trial 10" in head
    )
    assert "1 held with a deviation" in text
    assert "— **held with a deviation**" in text


@pytest.mark.parametrize(("asf_last", "held"), [(15, True), (16, False)])
def test_asf_policy_within_ten_percent_of_full(asf_last: int, held: bool) -> None:
    # full ends at 14 steps: 1.1 x 14 = 15.4.
    res = _paper_like()
    res["c", "asf"] = _res("c", "asf", lambda r, k: 30 if k < 12 else asf_last, first=lambda r: 10)
    c = _claim(check_claims(res), "slightly worse policies than ASF-Q")
    # checks: (b) 1.1x, (b) strictly, (b) 'slightly', (c) 1.1x, (c) strictly, (c) 'slightly'
    assert c.checks[3].passed is held
    assert not c.held  # 15 > 14: not the paper's "slightly better" either way


def test_summary_markdown() -> None:
    res = _paper_like()
    text = summary_markdown(res, command="asf reproduce --runs 25", figures=[("f.png", "Cap.")])
    assert "`asf reproduce --runs 25`" in text
    for w in ("(a)", "(b)", "(c)"):
        assert f"## World {w}" in text
    rows = [ln for ln in text.splitlines() if ln.startswith("| ")]
    assert sum(ln.startswith("| ASF-Q |") for ln in rows) == 3
    assert "| single-agent | 0/25 | – |" in text
    assert "| ASF-Q | 25/25 | 20.0 |" in text and "| ASF-Q | 25/25 | 10.0 |" in text
    assert "![f.png](f.png)" in text and "Cap." in text
    assert "Of 8 claims: 8 held, 0 held with a deviation, 0 not held." in text
    assert text.count("**held**") == 8 and "**not held**" not in text
    res["a", "asf"] = _res("a", "asf", lambda r, k: 6, first=lambda r: 3)
    text = summary_markdown(res)
    assert "**not held**" in text and "✗ (a) ASF-Q expands in at most 1 of 25 runs" in text


def _slow_full_on_c(trials: int, converged_by: int) -> Results:
    """Full-state learning on (c) at 60 steps per trial until ``converged_by``, then 14."""
    return _res(
        "c", "full", lambda r, k: 60 if k < converged_by else 14, q=(3125, 3125), trials=trials
    )


def test_the_second_part_says_how_each_deviation_fares_in_the_longer_runs() -> None:
    res = _paper_like()
    res["c", "full"] = _slow_full_on_c(T, converged_by=1000)  # 60 vs ASF-Q's 12: +400 %
    longer = _paper_like(3 * T)
    longer["c", "full"] = _slow_full_on_c(3 * T, converged_by=100)  # 14 by then: +17 %
    text = summary_markdown(res, horizon=longer, horizon_figures=[("g.png", "Longer.")])
    head, rest = text.split("\n## World", 1)
    assert "On (c) full-state learning is not slightly but much worse than ASF-Q after 60" in head
    assert "At 180 trials: full 14.00, ASF-Q 12.00: full +17 % (passes)." in head
    main, second = rest.split("## The paper's horizon: the same runs continued to 180 trials")
    assert "g.png" not in main and "![g.png](g.png)\n\nLonger." in second
    assert second.count("\n### World") == 3 and "last 20 trials being trials 161–180" in second
    assert (
        "| 3. On (b) and (c), full-state learning learns slightly worse policies than ASF-Q. "
        "| held with a deviation | **held** |" in second
    )
    assert "| 1. Learning on the full state is very inefficient" in second
    assert second.count("| held | **held** |") == 7
    changed = second.split("Checks whose outcome differs at 180 trials:", 1)[1]
    assert (
        "- ✓ (c) full-state's mean over the last 20 trials at most 25 % above ASF-Q's "
        "('slightly' worse): full 14.00, ASF-Q 12.00: full +17 % (at 60 trials ✗: full 60.00"
        in changed
    )


def test_a_deviation_the_longer_runs_keep_is_said_to_still_fail() -> None:
    res = _paper_like()
    res["c", "full"] = _slow_full_on_c(T, converged_by=1000)
    longer = _paper_like(2 * T)
    longer["c", "full"] = _slow_full_on_c(2 * T, converged_by=1000)
    text = summary_markdown(res, horizon=longer)
    head = text.split("\n## World", 1)[0]
    assert "At 120 trials: full 60.00, ASF-Q 12.00: full +400 % (still fails)." in head
    assert "| held with a deviation | **held with a deviation** |" in text
    assert "Every check has the same outcome at 120 trials as at 60." in text
    without = summary_markdown(res)
    assert "At 120 trials" not in without and "horizon" not in without
