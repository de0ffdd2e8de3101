"""Statistics of results files, and ``summary.md``: the table per world and the paper's claims.

:func:`config_stats` reduces one :class:`~asf.experiments.results.Results` to the numbers of the
summary table; :func:`check_claims` confronts the statistics of the paper's three worlds with
each claim of section 4.2 of the paper, using issue 3's acceptance thresholds where they apply;
:func:`summary_markdown` writes both as Markdown.

Thresholds are stated for 25 runs and scale with the number of runs ``N``: "at most 1 of 25" is
at most ``ceil(N / 25)``, "at least 24 of 25" is at least ``N - ceil(N / 25)``, "at most 15 of 25"
is at most ``floor(0.6 N)``.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence

import attrs

from asf.experiments.results import Results

__all__ = [
    "Check",
    "Claim",
    "ConfigStats",
    "check_claims",
    "config_stats",
    "summary_markdown",
    "verdict_counts",
]

#: Number of final trials averaged for "mean steps over the last trials".
LAST = 20
#: Methods in the order of the tables.
METHOD_ORDER = ("single", "full", "asf")
#: Short names of the methods in tables and figures.
METHOD_LABELS = {"single": "single-agent", "full": "full-state", "asf": "ASF-Q"}
#: What the paper's worlds are (section 4.1).
WORLD_TITLES = {
    "a": "(a) no conflict",
    "b": "(b) symmetric passage",
    "c": "(c) larger, asymmetric passage",
}


@attrs.frozen
class ConfigStats:
    """The summary numbers of one configuration (one method on one world).

    Attributes
    ----------
    n_runs : int
        Runs.
    n_trials : int
        Learning trials per run.
    n_expanded : int
        Runs in which at least one agent expanded its focus.
    first_expansions : list[int]
        First-expansion trial of each run that expanded.
    last_n : int
        Number of final trials in ``last_mean`` (``min(LAST, n_trials)``).
    last_mean : float
        Mean over runs of each run's mean steps over its last ``last_n`` trials.
    last_sd : float
        Standard deviation across runs of those run means.
    last_wobble : float
        Mean over runs of the standard deviation of steps within the last ``last_n`` trials: how
        much the policy still oscillates at the end of learning.
    total_mean : float
        Mean over runs of the steps summed over all trials.
    total_sd : float
        Standard deviation over runs of the steps summed over all trials.
    greedy_successes : int
        Runs whose final greedy trial finished within the cap.
    q_before : list[int]
        Q-table entries per agent before learning.
    q_after : float
        Mean Q-table entries per agent at the end, over runs and agents.
    """

    n_runs: int
    n_trials: int
    n_expanded: int
    first_expansions: list[int]
    last_n: int
    last_mean: float
    last_sd: float
    last_wobble: float
    total_mean: float
    total_sd: float
    greedy_successes: int
    q_before: list[int]
    q_after: float

    @property
    def median_first(self) -> float | None:
        """Median first-expansion trial over the runs that expanded."""
        return statistics.median(self.first_expansions) if self.first_expansions else None

    @property
    def mean_first(self) -> float | None:
        """Mean first-expansion trial over the runs that expanded."""
        return statistics.fmean(self.first_expansions) if self.first_expansions else None


def _sd(xs: Sequence[float]) -> float:
    return statistics.stdev(xs) if len(xs) > 1 else 0.0


def config_stats(res: Results) -> ConfigStats:
    """The summary numbers of one results file."""
    runs = res.runs
    if not runs:
        raise ValueError("results have no runs")
    n_trials = len(runs[0].steps_per_trial)
    last_n = min(LAST, n_trials)
    lasts = [r.steps_per_trial[-last_n:] for r in runs]
    last_means = [statistics.fmean(x) for x in lasts]
    totals = [float(sum(r.steps_per_trial)) for r in runs]
    firsts = [t for t in (r.first_expansion_trial for r in runs) if t is not None]
    return ConfigStats(
        n_runs=len(runs),
        n_trials=n_trials,
        n_expanded=len(firsts),
        first_expansions=firsts,
        last_n=last_n,
        last_mean=statistics.fmean(last_means),
        last_sd=_sd(last_means),
        last_wobble=statistics.fmean(_sd(x) for x in lasts),
        total_mean=statistics.fmean(totals),
        total_sd=_sd(totals),
        greedy_successes=sum(r.greedy_steps is not None for r in runs),
        q_before=list(res.q_entries_initial),
        q_after=statistics.fmean(q for r in runs for q in r.q_entries),
    )


@attrs.frozen
class Check:
    """One test of a claim on one world.

    Attributes
    ----------
    what : str
        The test, with its threshold (issue 3's acceptance threshold where there is one).
    numbers : str
        Our numbers.
    passed : bool
    paper : str, optional
        The paper's figure this check confronts ours with ("around trial 20").
    exact : bool, default False
        Whether the check tests a number of the paper rather than its qualitative claim: failing
        it leaves the claim standing, with a deviation (see :attr:`Claim.verdict`).
    plain : str, optional
        The deviation in plain words, for the summary's first lines when the check fails.
    """

    what: str
    numbers: str
    passed: bool
    paper: str | None = None
    exact: bool = False
    plain: str | None = None


#: The three verdicts of a claim.
HELD, DEVIATION, NOT_HELD = "held", "held with a deviation", "not held"


@attrs.frozen
class Claim:
    """One claim of the paper's section 4.2, confronted with our numbers.

    Attributes
    ----------
    text : str
        The claim, close to the paper's words.
    checks : list[Check]
        The tests of the claim; it holds if every one passes.
    n_trials : int, optional
        The trials of the runs it was checked on.
    """

    text: str
    checks: list[Check]
    n_trials: int | None = None

    @property
    def verdict(self) -> str:
        """``"held"`` (every check passes), ``"held with a deviation"`` (every qualitative
        check passes, a number of the paper does not: :attr:`deviations`) or ``"not held"``."""
        if any(not c.passed and not c.exact for c in self.checks):
            return NOT_HELD
        return DEVIATION if self.deviations else HELD

    @property
    def held(self) -> bool:
        """Whether the claim holds in full (:attr:`verdict` is ``"held"``)."""
        return all(c.passed for c in self.checks)

    @property
    def deviations(self) -> list[Check]:
        """The checks of the paper's numbers that fail."""
        return [c for c in self.checks if c.exact and not c.passed]


def _few(n: int) -> int:
    """'1 of 25' scaled to ``n`` runs."""
    return math.ceil(n / 25)


def _f(x: float | None, digits: int = 1) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def _identical_when_not_expanded(single: Results, asf: Results) -> tuple[int, int]:
    """Runs of ``asf`` without expansion, and how many of them equal ``single``'s run exactly."""
    by_seed = {r.seed: r.steps_per_trial for r in single.runs}
    quiet = [r for r in asf.runs if not r.expansions]
    same = sum(by_seed.get(r.seed) == r.steps_per_trial for r in quiet)
    return len(quiet), same


#: The paper's first-expansion trials (section 4.2).
PAPER_SWITCH = {"b": 20, "c": 10}
#: "Around trial N" holds within this many trials of N.
SWITCH_TOLERANCE = 5


def check_claims(results: Mapping[tuple[str, str], Results]) -> list[Claim]:
    """Each claim of section 4.2 that the given results can test, with its checks.

    Parameters
    ----------
    results : mapping
        ``(world, method) -> Results`` for the paper's worlds ``a``, ``b``, ``c`` and methods
        ``single``, ``full``, ``asf``; checks whose configurations are missing are left out, and
        claims without any check.
    """
    st = {k: config_stats(v) for k, v in results.items()}

    def have(w: str, *methods: str) -> bool:
        return all((w, m) in st for m in methods)

    conflict = [w for w in ("b", "c") if have(w, "single", "full", "asf")]
    claims: list[Claim] = []
    n_trials = max((s.n_trials for s in st.values()), default=None)

    def claim(text: str, checks: list[Check]) -> None:
        if checks:
            claims.append(Claim(text, checks, n_trials))

    checks = []
    if have("a", "single", "full"):
        s, f = st["a", "single"], st["a", "full"]
        checks.append(
            Check(
                "(a) full-state's total steps over all trials > single-agent's",
                f"full {f.total_mean:.0f}, single {s.total_mean:.0f} (Q-table entries per agent "
                f"from the start: full {max(f.q_before)}, single {max(s.q_before)})",
                f.total_mean > s.total_mean,
            )
        )
    for w in conflict:
        f, a = st[w, "full"], st[w, "asf"]
        checks.append(
            Check(
                f"({w}) ASF-Q's total steps over all trials < full-state's (issue 3)",
                f"ASF-Q {a.total_mean:.0f}, full {f.total_mean:.0f} "
                f"(ratio {a.total_mean / f.total_mean:.2f})",
                a.total_mean < f.total_mean,
            )
        )
    claim(
        "Learning on the full state is very inefficient: besides taking more resources, "
        "learning is considerably slower.",
        checks,
    )

    checks = []
    if have("a", "single", "full"):
        s, f = st["a", "single"], st["a", "full"]
        checks.append(
            Check(
                f"(a) full-state's mean steps over the last {s.last_n} trials > single-agent's",
                f"full {f.last_mean:.2f}, single {s.last_mean:.2f}",
                f.last_mean > s.last_mean,
            )
        )
    claim(
        "Full-state learning even learns (on average) slightly worse policies than the "
        "single-agent version on world (a).",
        checks,
    )

    checks = []
    for w in conflict:
        f, a = st[w, "full"], st[w, "asf"]
        checks.append(
            Check(
                f"({w}) ASF-Q's mean steps over the last {a.last_n} trials <= 1.1 × full-state's "
                "(issue 3)",
                f"ASF-Q {a.last_mean:.2f}, full {f.last_mean:.2f} "
                f"(ratio {a.last_mean / f.last_mean:.3f})",
                a.last_mean <= 1.1 * f.last_mean,
            )
        )
        checks.append(
            Check(
                f"({w}) ASF-Q's mean over the last {a.last_n} trials < full-state's (the paper's "
                "'slightly better')",
                f"difference {a.last_mean - f.last_mean:+.2f} steps",
                a.last_mean < f.last_mean,
            )
        )
        checks.append(
            Check(
                f"({w}) full-state's mean over the last {a.last_n} trials at most 25 % above "
                "ASF-Q's ('slightly' worse)",
                f"full {f.last_mean:.2f}, ASF-Q {a.last_mean:.2f}: full "
                f"{100 * (f.last_mean / a.last_mean - 1):+.0f} %",
                f.last_mean <= 1.25 * a.last_mean,
                paper="slightly worse",
                exact=True,
                plain=f"on ({w}) full-state learning is not slightly but much worse than ASF-Q "
                f"after {a.n_trials} trials: {f.last_mean:.2f} steps per trial over the last "
                f"{a.last_n} against ASF-Q's {a.last_mean:.2f} "
                f"({100 * (f.last_mean / a.last_mean - 1):+.0f} %; 'slightly' allows +25 %)",
            )
        )
    claim(
        "On (b) and (c), full-state learning learns slightly worse policies than ASF-Q.",
        checks,
    )

    checks = []
    if have("a", "single", "asf"):
        a = st["a", "asf"]
        limit = _few(a.n_runs)
        quiet, same = _identical_when_not_expanded(results["a", "single"], results["a", "asf"])
        checks.append(
            Check(
                f"(a) ASF-Q expands in at most {limit} of {a.n_runs} runs (issue 3)",
                f"{a.n_expanded}/{a.n_runs} runs expanded"
                + (f", first at trials {sorted(a.first_expansions)}" if a.first_expansions else ""),
                a.n_expanded <= limit,
            )
        )
        checks.append(
            Check(
                "(a) every ASF-Q run without expansion has exactly single-agent's steps per trial "
                "for the same seed (issue 3)",
                f"{same} of {quiet} runs identical",
                same == quiet,
            )
        )
    claim(
        "On world (a), ASF-Q performs as well as single-agent Q-learning, being in fact "
        "equivalent to it as no focus adjustment takes place.",
        checks,
    )

    checks = []
    for w in conflict:
        s, a = st[w, "single"], st[w, "asf"]
        limit = math.floor(0.6 * s.n_runs)
        checks.append(
            Check(
                f"({w}) single-agent's final greedy trial (ε = 0, learning off) succeeds in "
                f"at most {limit} of {s.n_runs} runs (issue 3)",
                f"single-agent {s.greedy_successes}/{s.n_runs} (ASF-Q {a.greedy_successes}/"
                f"{a.n_runs}, full {st[w, 'full'].greedy_successes}/{a.n_runs})",
                s.greedy_successes <= limit,
            )
        )
    claim(
        "When coordination is needed, single-agent Q-learning cannot solve the task: if "
        "learning were stopped, the agents would not reach their goals.",
        checks,
    )

    checks = []
    for w in conflict:
        s, a = st[w, "single"], st[w, "asf"]
        checks.append(
            Check(
                f"({w}) single-agent's spread of steps within the last {s.last_n} trials (standard "
                "deviation, mean over runs) > ASF-Q's",
                f"single {s.last_wobble:.2f}, ASF-Q {a.last_wobble:.2f}, full "
                f"{st[w, 'full'].last_wobble:.2f}",
                s.last_wobble > a.last_wobble,
            )
        )
    claim(
        "Single-agent policies keep oscillating until the end of learning (clearly in (b), "
        "less visibly in (c)).",
        checks,
    )

    checks = []
    for w in conflict:
        a = st[w, "asf"]
        need = a.n_runs - _few(a.n_runs)
        med = a.median_first
        checks.append(
            Check(
                f"({w}) ASF-Q expands in at least {need} of {a.n_runs} runs (issue 3)",
                f"{a.n_expanded}/{a.n_runs}",
                a.n_expanded >= need,
            )
        )
        rng = (
            f", range {min(a.first_expansions)}–{max(a.first_expansions)}"
            if a.first_expansions
            else ""
        )
        checks.append(
            Check(
                f"({w}) median first-expansion trial between 5 and 50 (issue 3: 'soon')",
                f"median {_f(med)}{rng}",
                med is not None and 5 <= med <= 50,
            )
        )
        checks.append(
            Check(
                f"({w}) median first-expansion trial within ±{SWITCH_TOLERANCE} of the paper's "
                f"{PAPER_SWITCH[w]}",
                f"median {_f(med)}, paper around {PAPER_SWITCH[w]}"
                + ("" if med is None else f" ({med - PAPER_SWITCH[w]:+.1f} trials)"),
                med is not None and abs(med - PAPER_SWITCH[w]) <= SWITCH_TOLERANCE,
                paper=f"around trial {PAPER_SWITCH[w]}",
                exact=True,
                plain=f"on ({w}) ASF-Q switches later than the paper says: median first "
                f"expansion at trial {_f(med)}, the paper's is around trial {PAPER_SWITCH[w]} "
                f"(±{SWITCH_TOLERANCE} allowed)",
            )
        )
    claim(
        "ASF-Q soon detects the convergence problem and switches to the full state "
        "(consistently around trial 20 in (b) and around trial 10 in (c)).",
        checks,
    )

    checks = []
    for w in conflict:
        a = st[w, "asf"]
        need = a.n_runs - _few(a.n_runs)
        checks.append(
            Check(
                f"({w}) ASF-Q's final greedy trial succeeds in at least {need} of {a.n_runs} runs "
                "(issue 3)",
                f"{a.greedy_successes}/{a.n_runs}",
                a.greedy_successes >= need,
            )
        )
    claim("After a short while, ASF-Q converges (much faster than full-state learning).", checks)
    return claims


def _q(s: ConfigStats) -> str:
    before = "/".join(str(q) for q in sorted(set(s.q_before)))
    after = f"{s.q_after:.0f}"
    return f"{before} → {after}"


def _table(world_stats: Mapping[str, ConfigStats]) -> list[str]:
    any_stats = next(iter(world_stats.values()))
    n = any_stats.last_n
    lines = [
        f"| method | runs that expanded | median first-expansion trial | mean steps, last {n} "
        "trials (sd over runs) | total steps, all trials (sd) | greedy successes | "
        "Q entries per agent, before → after (mean) |",
        "|---|---|---|---|---|---|---|",
    ]
    for m, s in world_stats.items():
        lines.append(
            f"| {METHOD_LABELS.get(m, m)} | {s.n_expanded}/{s.n_runs} | {_f(s.median_first)} | "
            f"{s.last_mean:.2f} ({s.last_sd:.2f}) | {s.total_mean:.0f} ({s.total_sd:.0f}) | "
            f"{s.greedy_successes}/{s.n_runs} | {_q(s)} |"
        )
    return lines


def summary_markdown(
    results: Mapping[tuple[str, str], Results],
    *,
    title: str | None = None,
    command: str = "",
    figures: Sequence[tuple[str, str]] = (),
    horizon: Mapping[tuple[str, str], Results] | None = None,
    horizon_figures: Sequence[tuple[str, str]] = (),
) -> str:
    """``summary.md``: a table per world, then each claim of section 4.2, held or not.

    With ``horizon`` (the same configurations run longer), a second part follows: its tables,
    figures, and each claim's verdict at both lengths; the deviations listed first then say how
    each fares in the longer runs.

    Parameters
    ----------
    results : mapping
        ``(world, method) -> Results``; worlds and methods appear in the mapping's order.
    title : str, optional
        First heading.
    command : str
        The command that produced the results, quoted under the title.
    figures : sequence of (str, str)
        ``(file name, caption)`` of figures to show after the tables.
    horizon : mapping, optional
        ``(world, method) -> Results`` of the longer runs (the same keys, more trials).
    horizon_figures : sequence of (str, str)
        ``(file name, caption)`` of the second part's figures.
    """
    if not results:
        raise ValueError("no results to summarise")
    first = next(iter(results.values()))
    params: dict[str, object] = {}
    for res in results.values():  # every method's parameters, each once, in order of appearance
        for k, v in res.params.items():
            if k != "record_signals":
                params.setdefault(k, v)
    out = [f"# {title or 'Reproduction of Buşoniu, De Schutter & Babuška (2005), section 4'}", ""]
    if command:
        out += [f"Produced by `{command}` (asf {first.asf_version}).", ""]
    out += [
        f"{first.n_runs} runs per configuration, {first.params['n_trials']} trials, base seed "
        f"{first.seed} (run r uses the seed derived from it and r; the same seeds for every "
        "method). Parameters: " + ", ".join(f"{k} = {v}" for k, v in params.items()) + ".",
        "",
        f"Columns: runs in which any agent expanded its focus; median over those runs of the "
        f"first expansion's trial; each run's mean steps per trial over its last "
        f"{config_stats(first).last_n} trials, averaged over runs; steps summed over all trials, "
        f"averaged over runs; runs whose final greedy trial (ε = 0, learning off) finished within "
        f"{first.params.get('greedy_cap')} steps; Q-table entries per agent at the start and "
        "at the end.",
        "",
    ]
    worlds: dict[str, dict[str, ConfigStats]] = {}
    layouts: dict[str, str | None] = {}
    for (w, m), res in results.items():
        worlds.setdefault(w, {})[m] = config_stats(res)
        layouts[w] = res.layout
    for w, ws in worlds.items():
        out += [f"## World {WORLD_TITLES.get(w, w)}", ""]
        if layouts[w]:
            out += ["```", str(layouts[w]), "```", ""]
        out += _table(ws)
        out.append("")
    for name, caption in figures:
        out += [f"![{name}]({name})", "", caption, ""]
    claims = check_claims(results)
    if claims:
        out += [
            "## The claims of section 4.2",
            "",
            f"Of {len(claims)} claims: {verdict_counts(claims)}. A claim is held when every "
            "check under it passes; held with a deviation when its qualitative checks pass but "
            "a number of the paper's is off (✗ beside the paper's figure and ours); not held "
            "when a qualitative check fails. Thresholds for 25 runs scale with the number of "
            "runs.",
            "",
        ]
        for i, c in enumerate(claims, 1):
            out.append(f"{i}. *{c.text}* — **{c.verdict}**")
            for ch in c.checks:
                mark = "✓" if ch.passed else "✗"
                paper = f" [paper: {ch.paper}]" if ch.paper else ""
                out.append(f"   - {mark} {ch.what}{paper}: {ch.numbers}")
            out.append("")
        longer = check_claims(horizon) if horizon else []
        lines = _deviation_lines(claims, longer)
        if lines:  # the deviations first, in plain words, right under the title
            head = [
                "**Where this reproduction departs from the paper:**",
                "",
                *[f"- {line}" for line in lines],
                "",
            ]
            at = 2 + (2 if command else 0)
            out[at:at] = head
    if horizon:
        out += _horizon_part(claims, horizon, horizon_figures)
    return "\n".join(out).rstrip() + "\n"


def _same_check(claims: Sequence[Claim], claim: Claim, check: Check) -> Check | None:
    """The check of ``claims`` that tests what ``check`` of ``claim`` tests: the same claim, the
    same place among its checks (``None``: none)."""
    at = next((i for i, ch in enumerate(claim.checks) if ch is check), None)
    for c in claims:
        if c.text == claim.text and at is not None and len(c.checks) == len(claim.checks):
            return c.checks[at]
    return None


def verdict_counts(claims: Sequence[Claim]) -> str:
    """How many ``claims`` have each verdict: ``"6 held, 2 held with a deviation, 0 not held"``."""
    counts = [sum(c.verdict == v for c in claims) for v in (HELD, DEVIATION, NOT_HELD)]
    return f"{counts[0]} held, {counts[1]} held with a deviation, {counts[2]} not held"


def _deviation_lines(claims: Sequence[Claim], longer: Sequence[Claim] = ()) -> list[str]:
    """One plain sentence per failing check of a claim that is not held in full, with how the
    same check fares in the ``longer`` runs' claims."""
    out = []
    for c in claims:
        if c.verdict == HELD:
            continue
        for ch in c.checks:
            if not ch.passed:
                text = ch.plain or f"{ch.what}: {ch.numbers}"
                line = f"{text[0].upper()}{text[1:]} ({c.verdict}: *{c.text}*)."
                later = _same_check(longer, c, ch)
                if later is not None:
                    n = _n_trials(longer)
                    fares = "passes" if later.passed else "still fails"
                    line += f" At {n} trials: {later.numbers} ({fares})."
                out.append(line)
    return out


def _n_trials(claims: Sequence[Claim]) -> int | None:
    return claims[0].n_trials if claims else None


def _horizon_part(
    claims: Sequence[Claim],
    horizon: Mapping[tuple[str, str], Results],
    figures: Sequence[tuple[str, str]],
) -> list[str]:
    """The second part of summary.md: the longer runs' tables, figures and claims."""
    stats = {k: config_stats(v) for k, v in horizon.items()}
    first = next(iter(stats.values()))
    n = first.n_trials
    out = [
        f"## The paper's horizon: the same runs continued to {n} trials",
        "",
        "The paper does not say how many trials its Figure 3 spans, and what it says of "
        "full-state learning, whose table is 25–36 times larger, depends on it. The same "
        f"configurations run here for {n} trials with the same seeds: each run's first trials "
        "are the run above, as exploration decays with the trial number alone. Columns as "
        f"above, the last {first.last_n} trials being trials {n - first.last_n + 1}–{n}.",
        "",
    ]
    worlds: dict[str, dict[str, ConfigStats]] = {}
    for (w, m), s in stats.items():
        worlds.setdefault(w, {})[m] = s
    for w, ws in worlds.items():
        out += [f"### World {WORLD_TITLES.get(w, w)}, {n} trials", "", *_table(ws), ""]
    for name, caption in figures:
        out += [f"![{name}]({name})", "", caption, ""]
    longer = check_claims(horizon)
    if not longer:
        return out
    short = _n_trials(claims)
    out += [
        f"### The claims at {n} trials",
        "",
        f"| claim | {short} trials | {n} trials |",
        "|---|---|---|",
    ]
    before = {c.text: c.verdict for c in claims}
    for i, c in enumerate(longer, 1):
        out.append(f"| {i}. {c.text} | {before.get(c.text, '–')} | **{c.verdict}** |")
    out.append("")
    changed = []
    for c in longer:
        for ch in c.checks:
            was = _same_check(claims, c, ch)
            if was is not None and was.passed != ch.passed:
                mark = "✓" if ch.passed else "✗"
                changed.append(
                    f"- {mark} {ch.what}: {ch.numbers} (at {short} trials "
                    f"{'✓' if was.passed else '✗'}: {was.numbers})"
                )
    if changed:
        out += [f"Checks whose outcome differs at {n} trials:", "", *changed, ""]
    else:
        out += [f"Every check has the same outcome at {n} trials as at {short}.", ""]
    return out
