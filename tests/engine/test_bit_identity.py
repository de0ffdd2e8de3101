"""The compiled engine gives bit-identical runs to the Python path, and says when it cannot run.

Without numba these tests skip, unless ``ASF_REQUIRE_EXTRAS=1`` (CI, which installs the ``fast``
extra), where a missing numba is a failure.
"""

from __future__ import annotations

from typing import Any

import attrs
import numpy as np
import pytest

from asf.agent import Agent
from asf.detectors import DeltaQDetector
from asf.detectors.delta_q import VARIANTS
from asf.engine import compiled_reason, run_trials_compiled
from asf.envs import GridWorld, world
from asf.experiments import Component, Method, make_agents, run_trials
from asf.experiments.runner import RunResult
from asf.strategies import SingleAgentFocus
from tests import extras

extras.need("numba")

WORLDS = ("a", "b", "c", "passage-7x7")
CASES = [
    ("single", {}),
    ("full", {}),
    ("asf", {}),
    ("asf", {"detector": "robust"}),
    ("asf", {"detector": "paper"}),
    ("asf", {"detector": "plateau"}),
    *[("asf", {"detector": v}) for v in VARIANTS if v not in ("robust", "paper", "plateau")],
    ("region", {}),
    ("region", {"radius": 0, "region_w": 64, "region_sigma": 8}),
    ("region", {"drift": None, "region_w": 32, "region_sigma": 4, "unlocalised": "decline"}),
    ("asf-oscillation", {}),
]
#: The built-in methods with no compiled counterpart: they take the Python path by themselves.
PYTHON_ONLY = ("agentwise", "region-agentwise", "asf-contract", "cq")
SEEDS = (0, 1, 2)

#: Every field of a run's result, compared one by one (the failing one is named).
FIELDS = tuple(f.name for f in attrs.fields(RunResult))


def assert_same_result(a: RunResult, b: RunResult) -> None:
    """Field by field: lists of Python floats compare exactly with ``==``."""
    for name in FIELDS:
        assert getattr(a, name) == getattr(b, name), name
    for x, y in zip(a.returns_per_trial, b.returns_per_trial, strict=True):
        assert [float(v).hex() for v in x] == [float(v).hex() for v in y]
    assert a == b


def agent_state(ag: Agent) -> dict[str, Any]:
    """Everything of an agent that a run changes."""
    learner: Any = ag.learner
    traces = {k: (v[1], v[2], v[3], list(v[0])) for k, v in learner._traces.items()}
    table = learner.table
    return {
        "q": table.to_numpy(),
        # a lazy table: which rows are held, in the order they were created, and its parents'
        "rows": (type(table).__name__, table.n_entries, _row_order(table)),
        "n_keys": (learner.n_keys, learner.table.n_keys, ag.focus.n_keys),
        "focus": ag.focus.state_dict(),
        "exhausted": ag.focus.exhausted,
        "detector": ag.detector.state_dict(),
        "epsilon": ag.exploration.epsilon,
        "counters": (ag.agent_steps, ag.trial, ag.step, ag._key, ag._joint, ag._action, ag._learn),
        "traces": (list(traces), traces, learner._trial_step[0]),
        "expansions": list(ag.expansions),
    }


def _row_order(table: Any) -> list[Any]:
    """A lazy table's rows in the order they were created, then its parent table's (the one
    it reads untouched rows from), and so on; nothing for a dense table."""
    out = []
    rows = table.rows
    while isinstance(rows, dict):
        out.append([(k, v) for k, v in rows.items()])
        rows = getattr(rows, "_parent_rows", None)
    return out


def assert_same_agents(xs: list[Agent], ys: list[Agent]) -> None:
    for x, y in zip(xs, ys, strict=True):
        sx, sy = agent_state(x), agent_state(y)
        assert sx["q"].tobytes() == sy["q"].tobytes()
        np.testing.assert_array_equal(sx.pop("q"), sy.pop("q"))
        assert sx == sy


def run_both(
    name: str,
    method: str | Method,
    params: dict[str, Any],
    seed: int,
    n_trials: int,
    storage: str = "dense",
    **kw: Any,
) -> tuple[Any, Any]:
    env_py, env_c = world(name), world(name)
    ag_py = make_agents(env_py, method, params, storage=storage)
    ag_c = make_agents(env_c, method, params, storage=storage)
    assert compiled_reason(env_c, ag_c) is None
    rng_py, rng_c = np.random.default_rng(seed), np.random.default_rng(seed)
    res_py = run_trials(env_py, ag_py, n_trials, rng_py, **kw)
    res_c = run_trials_compiled(env_c, ag_c, n_trials, rng_c, **kw)
    return (res_py, ag_py, env_py, rng_py), (res_c, ag_c, env_c, rng_c)


#: Every case on both storages.
STORED = [(m, p, st) for m, p in CASES for st in ("dense", "lazy")]


@pytest.mark.parametrize("name", WORLDS)
@pytest.mark.parametrize(("method", "params", "storage"), STORED, ids=lambda c: str(c))
@pytest.mark.parametrize("seed", SEEDS)
def test_bit_identical(
    name: str, method: str, params: dict[str, Any], seed: int, storage: str
) -> None:
    n_trials = 40 + 30 * seed  # 40, 70, 100
    py, c = run_both(name, method, params, seed, n_trials, storage, greedy_cap=100)
    assert_same_result(py[0], c[0])
    assert_same_agents(py[1], c[1])
    # the environment and the generator are left where the Python path leaves them
    assert py[2].positions == c[2].positions and py[2].finished == c[2].finished
    assert py[2].trial_info() == c[2].trial_info()
    assert py[3].bit_generator.state == c[3].bit_generator.state


def test_expansions_happen() -> None:
    """The asf cases above do exercise the one-leap expansion (and on several agents)."""
    py, c = run_both("b", "asf", {}, 1, 100, greedy_cap=100)
    assert len(c[0].expansions) >= 1
    assert c[0].expansions == py[0].expansions
    assert c[0].q_entries == py[0].q_entries


@pytest.mark.parametrize(
    ("params", "kw"),
    [
        ({"lam": 0.9, "gamma": 1.0, "trace_cutoff": 0.0}, {}),
        ({"trace": "accumulating", "watkins": False}, {"max_steps": 30}),
        ({"alpha": 1.0, "lam": 0.0, "initial": 1.5, "schedule": "constant"}, {"greedy_cap": 7}),
        ({"epsilon0": 0.0, "w": 32, "sigma": 4}, {"greedy_cap": 50}),
        ({"detector": "paper", "w": 64, "sigma": 8, "tau": 0.3}, {"max_steps": 50}),
    ],
)
def test_parameters(params: dict[str, Any], kw: dict[str, Any]) -> None:
    """Other learner, exploration and detector parameters, caps, and no greedy trial."""
    py, c = run_both("c", "asf", params, 5, 40, **kw)
    assert_same_result(py[0], c[0])
    assert_same_agents(py[1], c[1])
    assert py[3].bit_generator.state == c[3].bit_generator.state


def test_continued_runs() -> None:
    """Agents carried from one run to the next (Q-tables, detector state, expansions)."""
    env_py, env_c = world("b"), world("b")
    ag_py, ag_c = make_agents(env_py, "asf"), make_agents(env_c, "asf")
    rng_py, rng_c = np.random.default_rng(3), np.random.default_rng(3)
    for n_trials in (15, 25, 40):
        a = run_trials(env_py, ag_py, n_trials, rng_py, greedy_cap=60)
        b = run_trials_compiled(env_c, ag_c, n_trials, rng_c, greedy_cap=60)
        assert_same_result(a, b)
        assert_same_agents(ag_py, ag_c)
    # and a compiled run continues on the Python path (and back) with the same outcome
    a = run_trials(env_py, ag_py, 10, rng_py)
    b = run_trials(env_c, ag_c, 10, rng_c)
    assert_same_result(a, b)
    assert_same_agents(ag_py, ag_c)


def test_three_agents_and_rewards() -> None:
    """More than two agents (the general collision resolution) and other rewards."""
    layout = """
    0...a
    .....
    ##.##
    2...c
    1...b
    """
    for method in ("asf", "full"):
        env_py = GridWorld(layout, goal_reward=100.0, collision_reward=-5.0)
        env_c = GridWorld(layout, goal_reward=100.0, collision_reward=-5.0)
        ag_py, ag_c = make_agents(env_py, method), make_agents(env_c, method)
        a = run_trials(env_py, ag_py, 40, np.random.default_rng(8), greedy_cap=100)
        b = run_trials_compiled(env_c, ag_c, 40, np.random.default_rng(8), greedy_cap=100)
        assert_same_result(a, b)
        assert_same_agents(ag_py, ag_c)
    py, c = run_both("passage-3agents-7x5", "asf", {}, 9, 60, greedy_cap=100)
    assert_same_result(py[0], c[0])
    assert_same_agents(py[1], c[1])


def test_verdicts_on_an_exhausted_focus() -> None:
    """A detector that fires on a focus that cannot expand: no expansion, no reset."""
    method = Method(
        "single-with-detector",
        focus=SingleAgentFocus,
        detector=Component(DeltaQDetector, fixed={"variant": "paper", "w": 32, "sigma": 4}),
    )
    py, c = run_both("b", method, {}, 2, 40, greedy_cap=30)
    assert_same_result(py[0], c[0])
    assert_same_agents(py[1], c[1])


@pytest.mark.parametrize("options", [{"free_states": True}, {"block_other_goals": False}])
def test_default_rules_options(options: dict[str, Any]) -> None:
    """Options that keep the grid world's default-rules step."""
    env_py, env_c = world("c", **options), world("c", **options)
    ag_py, ag_c = make_agents(env_py, "asf"), make_agents(env_c, "asf")
    assert compiled_reason(env_c, ag_c) is None
    a = run_trials(env_py, ag_py, 50, np.random.default_rng(4), greedy_cap=100)
    b = run_trials_compiled(env_c, ag_c, 50, np.random.default_rng(4), greedy_cap=100)
    assert_same_result(a, b)
    assert_same_agents(ag_py, ag_c)


def test_lazy_pool_grows() -> None:
    """A lazy table that outgrows its first pool of rows (status 2: the pool doubles)."""
    layout = """
    0......a
    ........
    ...##...
    2......c
    1......b
    """
    env_py, env_c = GridWorld(layout), GridWorld(layout)
    ag_py = make_agents(env_py, "full", storage="lazy")
    ag_c = make_agents(env_c, "full", storage="lazy")
    a = run_trials(env_py, ag_py, 30, np.random.default_rng(6), max_steps=400, greedy_cap=50)
    b = run_trials_compiled(env_c, ag_c, 30, np.random.default_rng(6), max_steps=400, greedy_cap=50)
    assert max(a.q_entries) // env_py.n_actions[0] > 4 * 1024  # several doublings of 1024 rows
    assert_same_result(a, b)
    assert_same_agents(ag_py, ag_c)


@pytest.mark.parametrize("method", ["asf", "region", "asf-oscillation"])
def test_lazy_continued_runs(method: str) -> None:
    """Lazy agents carried over: rows created in one run are found again in the next, and after
    expansions the chain of older tables a lazy table reads its untouched rows from is loaded
    too (the compiled engine runs every call)."""
    env_py, env_c = world("b"), world("b")
    ag_py = make_agents(env_py, method, storage="lazy")
    ag_c = make_agents(env_c, method, storage="lazy")
    rng_py, rng_c = np.random.default_rng(1), np.random.default_rng(1)
    for n_trials in (5, 10, 15, 20, 25):
        a = run_trials(env_py, ag_py, n_trials, rng_py, greedy_cap=60)
        assert compiled_reason(env_c, ag_c) is None
        b = run_trials_compiled(env_c, ag_c, n_trials, rng_c, greedy_cap=60)
        assert_same_result(a, b)
        assert_same_agents(ag_py, ag_c)
    chains = [len(_row_order(ag.learner.table)) for ag in ag_c]
    assert max(chains) >= 2  # it did run on top of older tables
    # and back: the Python path continues what the compiled one left
    a = run_trials(env_py, ag_py, 10, rng_py)
    b = run_trials(env_c, ag_c, 10, rng_c)
    assert_same_result(a, b)
    assert_same_agents(ag_py, ag_c)


@pytest.mark.parametrize("name", ["b", "c"])
@pytest.mark.parametrize("storage", ["dense", "lazy"])
def test_every_built_in_method(name: str, storage: str) -> None:
    """Every built-in method through the runner's public path: ``engine="auto"`` gives the
    records of ``engine="python"``, on the compiled engine wherever it has a counterpart."""
    from asf.experiments import RunSpec, available_methods, run_many

    methods = [m for m, (_, origin) in available_methods().items() if origin.endswith("built-in)")]
    assert set(methods) == {c[0] for c in CASES} | set(PYTHON_ONLY)  # none left out
    for method in methods:
        if storage == "lazy" and method == "asf-contract":
            continue  # contraction needs dense storage (refused on lazy, as on the Python path)
        spec = {"world": name, "method": method, "n_runs": 2, "n_trials": 30, "storage": storage}
        auto = run_many([RunSpec(**spec, engine="auto")], 1)
        python = run_many([RunSpec(**spec, engine="python")], 1)
        assert auto == python, method


RULES = [
    "cq",
    "bump_reward=-3,goal_reward=100",
    "cq,collision_reward=-5,bump_reward=-2",
    "swaps=true,collision=stay,stay=false",
    "shared_goal=true,wait_reward=-0.5,free_states=true",
]


@pytest.mark.parametrize("rules", RULES)
@pytest.mark.parametrize("name", ["b", "tunnel2goal", "isr", "passage-3agents-7x5"])
@pytest.mark.parametrize(
    ("method", "storage"), [("asf", "dense"), ("asf", "lazy"), ("region", "dense")]
)
def test_rules(rules: str, name: str, method: str, storage: str) -> None:
    """The grid world under other rules (the general step: bumps, swaps, shared goals, waiting),
    worlds with goal cells shared in the layout and thin walls (isr, tunnel2goal)."""
    env_py, env_c = world(name, rules=rules), world(name, rules=rules)
    assert "step" in vars(env_c)  # the general step, not the default-rules one
    ag_py = make_agents(env_py, method, storage=storage)
    ag_c = make_agents(env_c, method, storage=storage)
    assert compiled_reason(env_c, ag_c) is None
    a = run_trials(env_py, ag_py, 50, np.random.default_rng(7), greedy_cap=100)
    b = run_trials_compiled(env_c, ag_c, 50, np.random.default_rng(7), greedy_cap=100)
    assert_same_result(a, b)
    assert_same_agents(ag_py, ag_c)
    assert env_py.positions == env_c.positions and env_py.finished == env_c.finished
    assert env_py.trial_info() == env_c.trial_info()
