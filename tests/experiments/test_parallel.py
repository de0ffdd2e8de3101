"""Runs in parallel: seeds derived from (seed, run), results independent of the worker count."""

from __future__ import annotations

import itertools
import json
import multiprocessing
import platform
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import attrs
import numpy as np
import pytest

import asf
from asf import DeltaQDetector, OneLeapFocus
from asf.envs import GridWorld
from asf.envs.base import MultiAgentEnv, StepResult
from asf.experiments import (
    Component,
    Method,
    RunsInterrupted,
    RunSpec,
    make_env,
    read_results,
    run_many,
    run_one,
    run_seed,
    write_results,
)
from asf.experiments.parallel import DENSE_LIMIT, make_results, prepare
from asf.learners.qlambda import QLambda
from tests import extras

HERE = "tests.experiments.test_parallel"

#: The paper's parameters, as the asf method resolves them (section 4.1).
ASF_DEFAULTS = {
    "w": 256,
    "sigma": 16,
    "tau": 0.1,
    "detector": "robust",
    "plateau_drop": 0.25,
    "trend_windows": 1.25,
    "plateau_level": 0.5,
    "alpha": 0.3,
    "gamma": 0.95,
    "lam": 0.5,
    "trace": "replacing",
    "watkins": True,
    "trace_cutoff": 1e-4,
    "initial": 0.0,
    "epsilon0": 0.3,
    "schedule": "paper",
}

# -- a user's method and environments, named "module:attr" as a user would -----------------------

#: One leap on a quick detector, with a learning rate of its own.
mine = Method(
    "mine",
    focus=OneLeapFocus,
    detector=Component(DeltaQDetector, defaults={"w": 64}, rename={"variant": "detector"}),
    learner=Component(QLambda, defaults={"alpha": 0.2}),
    description="a user's method",
)


class Chain(MultiAgentEnv):
    """Agents on their own line of ``size`` cells; action 1 moves right, the right end is the
    goal; each step costs 1."""

    def __init__(self, n_agents: int = 2, size: int = 4) -> None:
        self.n_agents = n_agents
        self.n_actions = (2,) * n_agents
        self.state_sizes = (size,) * n_agents
        self.size = size
        self._pos = [0] * n_agents
        self._fin = [False] * n_agents

    def reset(self, rng: np.random.Generator | None = None) -> tuple[int, ...]:
        self._pos = [0] * self.n_agents
        self._fin = [False] * self.n_agents
        return tuple(self._pos)

    def step(self, actions: Sequence[int]) -> StepResult:
        rewards = [0.0] * self.n_agents
        arrived = [False] * self.n_agents
        for i, a in enumerate(actions):
            if self._fin[i]:
                continue
            self._pos[i] = max(0, min(self.size - 1, self._pos[i] + (1 if a == 1 else -1)))
            rewards[i] = -1.0
            if self._pos[i] == self.size - 1:
                arrived[i] = self._fin[i] = True
        return tuple(self._pos), rewards, arrived

    @property
    def finished(self) -> list[bool]:
        return list(self._fin)


def chain(n_agents: int = 2, size: int = 4) -> Chain:
    """A factory returning an asf environment."""
    return Chain(n_agents, size)


def parallel_grid(layout: str = "0..a\n1..b", max_cycles: int | None = None) -> Any:
    """A factory returning a PettingZoo ParallelEnv (a GridWorldParallelEnv)."""
    from asf.envs.pettingzoo import GridWorldParallelEnv

    return GridWorldParallelEnv(layout, max_cycles=max_cycles)


def not_an_env() -> object:
    return object()


BAD_DETECTOR = 42  # not callable


def test_run_seeds_are_deterministic_distinct_and_json_safe() -> None:
    seeds = {(s, r): run_seed(s, r) for s in range(4) for r in range(50)}
    assert len(set(seeds.values())) == len(seeds)
    assert all(0 <= v < 2**53 for v in seeds.values())
    assert run_seed(3, 7) == seeds[3, 7]
    with pytest.raises(ValueError, match="seed"):
        run_seed(-1, 0)


def test_records_do_not_depend_on_the_number_of_workers() -> None:
    specs = [
        RunSpec(world="b", method="asf", n_runs=3, n_trials=12, seed=5),
        RunSpec(world="a", method="full", n_runs=2, n_trials=4, seed=5),
    ]
    done: list[int] = []
    one = run_many(specs, workers=1)
    two = run_many(specs, workers=2, on_done=lambda i, recs: done.append(i))
    assert one == two
    assert sorted(done) == [0, 1]  # as each finishes: the order is the workers'
    assert [len(x) for x in one] == [3, 2]
    assert [r.seed for r in one[0]] == [run_seed(5, r) for r in range(3)]


def test_a_run_depends_on_its_index_not_on_how_many_runs_there_are() -> None:
    spec = RunSpec(world="b", method="single", n_runs=3, n_trials=8, seed=2)
    many = run_many([spec])[0]
    assert many[2] == run_one(attrs.evolve(spec, n_runs=1), 2)
    assert many[0].steps_per_trial != many[1].steps_per_trial  # independent streams


@pytest.mark.parametrize("method", ["single", "full", "asf"])
def test_recording_signals_does_not_change_the_run(method: str) -> None:
    spec = RunSpec(world="b", method=method, n_runs=1, n_trials=25, seed=1)
    plain = run_one(spec, 0)
    recorded = run_one(attrs.evolve(spec, record_signals=True), 0)
    assert recorded.signals is not None and plain.signals is None
    assert attrs.evolve(recorded, signals=None) == plain


def test_signals_follow_the_detector_and_its_resets() -> None:
    spec = RunSpec(world="b", method="asf", n_runs=1, n_trials=60, seed=0, record_signals=True)
    p = spec.resolved_params()
    assert (p["w"], p["sigma"]) == (256, 16)
    rec = run_one(spec, 0)
    assert rec.signals is not None and rec.expansions
    m = p["w"] // p["sigma"]
    for agent, sig in enumerate(rec.signals):
        assert len({len(v) for v in sig.values()}) == 1
        assert sig["trial"] == sorted(sig["trial"])
        assert sig["agent_step"] == sorted(sig["agent_step"])
        mine = [e for e in rec.expansions if e["agent"] == agent]
        # The detector is reset at each expansion: one segment more per expansion (the last
        # segment may hold no sample yet).
        assert sig["segment"] == sorted(sig["segment"])
        assert set(sig["segment"]) >= set(range(len(mine)))
        assert max(sig["segment"], default=0) <= len(mine)
        for seg in set(sig["segment"]):
            idx = [i for i, s in zip(sig["index"], sig["segment"], strict=True) if s == seg]
            assert all(b - a == m for a, b in itertools.pairwise(idx))
        # Each expansion happened at a sample where the test fired, the last of its segment.
        for k, e in enumerate(mine):
            at = [i for i, s in enumerate(sig["segment"]) if s == k][-1]
            assert sig["fired"][at]
            assert sig["agent_step"][at] == e["agent_step"]


def test_baselines_record_what_asf_would_have_seen() -> None:
    spec = RunSpec(world="b", method="single", n_runs=1, n_trials=60, seed=0, record_signals=True)
    rec = run_one(spec, 0)
    assert rec.signals is not None
    assert not rec.expansions
    assert all(s == 0 for sig in rec.signals for s in sig["segment"])
    assert any(f for sig in rec.signals for f in sig["fired"])  # (b) does not converge


def test_spec_validation() -> None:
    with pytest.raises(ValueError, match=r"unknown world 'zz'; allowed: .*a, b, c"):
        RunSpec(world="zz")
    with pytest.raises(ValueError, match="unknown method 'x'; allowed: single, full, asf"):
        RunSpec(world="a", method="x")
    with pytest.raises(ValueError, match="exactly one"):
        RunSpec(world="a", layout="0a")
    with pytest.raises(ValueError, match="storage"):
        RunSpec(world="a", storage="sparse")
    with pytest.raises(ValueError, match="runs must be an integer >= 1"):
        RunSpec(world="a", n_runs=0)


@pytest.mark.parametrize(
    "where",
    [
        {},
        {"world": "a", "layout": "0a"},
        {"world": "a", "env_factory": f"{HERE}:chain"},
        {"layout": "0a", "env_factory": f"{HERE}:chain"},
        {"world": "a", "layout": "0a", "env_factory": f"{HERE}:chain"},
    ],
)
def test_a_spec_has_exactly_one_environment(where: dict[str, Any]) -> None:
    with pytest.raises(
        ValueError, match="exactly one of a world name, a layout and an env factory"
    ):
        RunSpec(**where)


def test_env_kwargs_need_an_env_factory() -> None:
    with pytest.raises(ValueError, match="env_kwargs"):
        RunSpec(world="a", env_kwargs={"size": 3})
    RunSpec(env_factory=f"{HERE}:chain", env_kwargs={"size": 3})


def test_unknown_parameters_fail_at_construction_naming_the_method_s() -> None:
    with pytest.raises(ValueError) as info:
        RunSpec(world="a", method="region", params={"w": 256})
    msg = str(info.value)
    assert "method 'region' has no parameter 'w'" in msg
    names = msg.partition("its parameters: ")[2].split(", ")
    assert {"radius", "region_w", "region_sigma", "alpha", "epsilon0"} <= set(names)
    assert "w" not in names and "sigma" not in names  # asf's, not region's
    with pytest.raises(ValueError, match=r"method 'mine' has no parameter 'radius'.*: w, sigma"):
        RunSpec(world="a", method=f"{HERE}:mine", params={"radius": 2})
    with pytest.raises(ValueError, match="no parameter 'w'"):
        RunSpec(world="a", method="single", params={"w": 64})
    assert (
        RunSpec(world="a", method="region", params={"region_w": 64}).resolved_params()["region_w"]
        == 64
    )


def test_a_user_method_by_module_and_name() -> None:
    spec = RunSpec(world="a", method=f"{HERE}:mine", params={"w": 32})
    assert spec.method_obj is mine
    assert spec.method_name == f"{HERE}:mine"
    resolved = spec.resolved_params()
    assert resolved["w"] == 32 and resolved["alpha"] == 0.2 and resolved["sigma"] == 16
    by_object = RunSpec(world="a", method=mine)
    assert by_object.method_obj is mine and by_object.method_name == "mine"
    with pytest.raises(ValueError, match=r"not an asf\.experiments\.Method"):
        RunSpec(world="a", method=f"{HERE}:chain")


# -- environments from factories -----------------------------------------------------------------


def test_an_env_factory_returning_an_asf_environment() -> None:
    spec = RunSpec(
        env_factory=f"{HERE}:chain",
        env_kwargs={"n_agents": 3, "size": 5},
        method="single",
        n_runs=2,
        n_trials=10,
        greedy_cap=30,
    )
    env, agents = prepare(spec)
    assert isinstance(env, Chain) and env.size == 5 and len(agents) == 3
    assert spec.env_name == "chain"
    rec = run_one(spec, 1)
    assert rec.seed == run_seed(0, 1)
    assert all(s >= 4 for s in rec.steps_per_trial)
    assert rec.collisions_per_trial is None  # Chain reports nothing
    assert rec.returns_per_trial is not None and rec.reached_per_trial is not None
    for steps, returns, reached in zip(
        rec.steps_per_trial, rec.returns_per_trial, rec.reached_per_trial, strict=True
    ):
        assert len(returns) == len(reached) == 3
        assert max(-r for r in returns) <= steps  # -1 per step until the agent is done
    assert rec.greedy is not None and rec.greedy["success"] is True
    assert rec.greedy_steps == rec.greedy["steps"] == 4  # straight to the right end
    assert rec.greedy["returns"] == [-4.0, -4.0, -4.0]


@extras.needs("pettingzoo", "gymnasium")
def test_an_env_factory_returning_a_pettingzoo_env_is_wrapped() -> None:
    from asf.envs.pettingzoo import ParallelEnvAdapter

    env = make_env(f"{HERE}:parallel_grid", {"max_cycles": 12})
    assert isinstance(env, ParallelEnvAdapter) and env.n_agents == 2
    spec = RunSpec(
        env_factory=f"{HERE}:parallel_grid",
        env_kwargs={"layout": "0...a\n.....\n1...b", "max_cycles": 30},
        method="asf",
        n_runs=1,
        n_trials=12,
        greedy_cap=30,
    )
    env, _agents = prepare(spec)
    assert isinstance(env, ParallelEnvAdapter)
    assert env.state_sizes == (15, 15)
    rec = run_one(spec, 0)
    assert rec.returns_per_trial is not None and rec.reached_per_trial is not None
    for steps, reached in zip(rec.steps_per_trial, rec.reached_per_trial, strict=True):
        assert steps <= 30
        assert all(reached) or steps == 30  # only PettingZoo's truncation stops an agent short
    # an agent that arrived got the goal reward once: its return is 10 less its other steps
    for returns, reached in zip(rec.returns_per_trial, rec.reached_per_trial, strict=True):
        for ret, got_there in zip(returns, reached, strict=True):
            assert (ret > 0) <= got_there


def test_env_factories_that_do_not_give_an_environment() -> None:
    with pytest.raises(TypeError, match=r"not_an_env' returned a object; expected"):
        make_env(f"{HERE}:not_an_env")
    with pytest.raises(ValueError, match="not callable"):
        make_env(f"{HERE}:BAD_DETECTOR")
    with pytest.raises(ValueError, match="cannot import"):
        make_env("tests.no_such_module:factory")
    with pytest.raises(TypeError):
        prepare(RunSpec(env_factory=f"{HERE}:not_an_env"))


@extras.needs("pettingzoo", "gymnasium")
def test_user_methods_and_pettingzoo_envs_are_the_same_in_worker_processes() -> None:
    specs = [
        RunSpec(world="b", method=f"{HERE}:mine", n_runs=3, n_trials=15, seed=4),
        RunSpec(world="a", method=mine, params={"alpha": 0.5}, n_runs=2, n_trials=6, seed=4),
        RunSpec(
            env_factory=f"{HERE}:parallel_grid",
            env_kwargs={"layout": "0...a\n.....\n1...b", "max_cycles": 40},
            method="asf",
            params={"w": 64},
            n_runs=3,
            n_trials=10,
            seed=1,
        ),
    ]
    one = run_many(specs, workers=1)
    two = run_many(specs, workers=2)
    assert one == two
    assert [len(x) for x in one] == [3, 2, 3]
    assert any(r.expansions for r in one[0])  # the user's quick detector fired
    assert len({tuple(r.steps_per_trial) for r in one[2]}) == 3  # the runs differ
    assert all(r.collisions_per_trial is None for r in one[2])  # the adapter reports none


# -- Ctrl-C: the finished runs survive -----------------------------------------------------------


@pytest.mark.parametrize("stop_after", [2, 3])
@pytest.mark.parametrize("workers", [1, 2])
def test_an_interrupt_carries_exactly_the_finished_runs(workers: int, stop_after: int) -> None:
    specs = [
        RunSpec(world="a", method="single", n_runs=2, n_trials=4, seed=1),
        RunSpec(world="a", method="asf", n_runs=3, n_trials=4, seed=2),
        RunSpec(world="b", method="single", n_runs=2, n_trials=4, seed=3),
    ]
    seen: list[tuple[int, int]] = []
    done: list[int] = []

    def on_run(i: int, rec: Any) -> None:
        seen.append((i, rec.run))
        if len(seen) == stop_after:
            raise KeyboardInterrupt

    with pytest.raises(RunsInterrupted) as info:
        run_many(specs, workers=workers, on_run=on_run, on_done=lambda i, recs: done.append(i))
    exc = info.value
    assert isinstance(exc, KeyboardInterrupt)  # a plain Ctrl-C handler still catches it
    assert len(seen) == stop_after
    assert sum(len(r) for r in exc.records) == stop_after
    assert len(exc.records) == len(exc.complete) == len(specs)
    for i, (spec, recs) in enumerate(zip(specs, exc.records, strict=True)):
        assert [r.run for r in recs] == sorted(r for j, r in seen if j == i)
        assert recs == [run_one(spec, r.run) for r in recs]
        assert exc.complete[i] == (len(recs) == spec.n_runs)
        # a configuration that finished had its on_done, even when the interrupt came in
        # on_run for its last run (a progress bar's update)
        assert (i in done) == exc.complete[i]
    if workers == 1:  # in order: both runs of the first spec, then the first of the second
        expected = [[0, 1], [0], []] if stop_after == 3 else [[0, 1], [], []]
        assert [[r.run for r in recs] for recs in exc.records] == expected
        assert exc.complete == [True, False, False]
        assert done == [0]
    assert multiprocessing.active_children() == []
    # nothing is left in a broken state: the next call runs normally, to the same records
    again = run_many(specs, workers=workers)
    assert [
        [r for r in recs if r.run in {x.run for x in cut}]
        for recs, cut in zip(again, exc.records, strict=True)
    ] == exc.records
    assert multiprocessing.active_children() == []


# -- results files -------------------------------------------------------------------------------


def test_results_record_the_full_resolved_configuration(tmp_path: Path) -> None:
    spec = RunSpec(
        world="c", method="asf", params={"w": 128}, n_runs=2, n_trials=3, seed=9, greedy_cap=7
    )
    res = make_results(spec, run_many([spec])[0])
    config = res.config
    assert config["env"] == {"world": "c"}
    method = config["method"]
    assert method["name"] == "asf"
    components = method["components"]
    assert {role: c["class"] for role, c in components.items()} == {
        "focus": "asf.strategies.paper:OneLeapFocus",
        "detector": "asf.detectors.delta_q:DeltaQDetector",
        "learner": "asf.learners.qlambda:QLambda",
        "exploration": "asf.exploration:EpsilonGreedy",
    }
    assert components["detector"]["params"] == {
        "w": 128,
        "sigma": 16,
        "tau": 0.1,
        "variant": "robust",  # the component's own name for the option "detector"
        "plateau_drop": 0.25,
        "trend_windows": 1.25,
        "plateau_level": 0.5,
    }
    assert components["learner"]["params"]["alpha"] == 0.3
    assert components["exploration"]["params"] == {"epsilon0": 0.3, "schedule": "paper"}
    assert config["params"] == {**ASF_DEFAULTS, "w": 128}
    assert config["run"] == {
        "n_runs": 2,
        "n_trials": 3,
        "seed": 9,
        "max_steps": 1000,
        "greedy_cap": 7,
        "storage": "dense",
        "record_signals": False,
    }
    assert config["versions"] == {
        "asf": asf.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }
    path = write_results(tmp_path / "results.json", res)
    back = read_results(path)
    assert back == res and back.config == config
    json.dumps(config)  # plain data


def test_results_of_a_user_method_on_a_factory_environment(tmp_path: Path) -> None:
    spec = RunSpec(
        env_factory=f"{HERE}:chain",
        env_kwargs={"size": 6},
        method=f"{HERE}:mine",
        n_runs=2,
        n_trials=5,
    )
    res = make_results(spec, run_many([spec])[0])
    assert res.world is None and res.layout is None and res.layout_file is None
    assert res.method == f"{HERE}:mine" and res.method_description == "a user's method"
    assert res.env["type"] == f"{HERE}:Chain" and res.env["state_sizes"] == [6, 6]
    assert res.config["env"] == {"factory": f"{HERE}:chain", "kwargs": {"size": 6}}
    assert res.config["method"]["name"] == f"{HERE}:mine"
    assert res.config["params"]["alpha"] == 0.2 and res.config["params"]["w"] == 64
    assert read_results(write_results(tmp_path / "results.json", res)) == res


def test_partial_results_say_so_and_read_back(tmp_path: Path) -> None:
    spec = RunSpec(world="a", method="single", n_runs=4, n_trials=3, seed=2)
    records = run_many([spec])[0]
    for kept in ([records[0]], [records[0], records[2]], [records[3]], []):
        res = make_results(spec, kept, partial=True)
        path = write_results(tmp_path / "results.json", res)
        back = read_results(path)
        assert back.partial is True
        assert back.n_runs_planned == 4 and back.n_runs == len(kept)
        assert back.runs == kept
        assert json.loads(path.read_text(encoding="utf-8"))["partial"] is True
    # fewer runs than planned is partial even when not said
    assert make_results(spec, records[:2]).partial is True
    full = make_results(spec, records)
    assert full.partial is False and full.n_runs_planned == 4
    assert read_results(write_results(tmp_path / "full.json", full)).partial is False
    # records from an interrupted run_many make a partial file too
    with pytest.raises(RunsInterrupted) as info:

        def stop(i: int, rec: Any) -> None:
            if rec.run == 1:
                raise KeyboardInterrupt

        run_many([spec], on_run=stop)
    (got,) = info.value.records
    res = make_results(spec, got, partial=not info.value.complete[0])
    assert read_results(write_results(tmp_path / "cut.json", res)).runs == records[:2]


def test_dense_tables_too_large_are_refused_before_running() -> None:
    layout = "\n".join(["0123......", *["." * 10] * 8, "......abcd"])  # 100^4 joint states
    spec = RunSpec(layout=layout, method="full")
    with pytest.raises(ValueError, match=f"more than dense storage allows \\({DENSE_LIMIT:,}\\)"):
        prepare(spec)
    prepare(attrs.evolve(spec, method="single"))  # own state only: small
    prepare(attrs.evolve(spec, storage="lazy"))


def test_results_describe_the_configuration() -> None:
    spec = RunSpec(world="c", method="asf", n_runs=2, n_trials=3, seed=9, greedy_cap=7)
    res = make_results(spec, run_many([spec])[0])
    assert res.world == "c" and res.layout_file is None
    assert res.params == {
        **ASF_DEFAULTS,
        "n_trials": 3,
        "max_steps": 1000,
        "greedy_cap": 7,
        "storage": "dense",
        "record_signals": False,
    }
    assert res.env["n_agents"] == 2 and res.env["state_sizes"] == [36, 36]
    assert res.env["type"] == "asf.envs.gridworld:GridWorld"
    assert res.env["n_actions"] == [5, 5] and res.env["collision_reward"] == -2.0
    assert res.layout is not None
    assert res.layout == GridWorld(res.layout).layout.render()  # the world's layout, re-parseable
    assert res.q_entries_initial == [180, 180]
    assert [r.run for r in res.runs] == [0, 1]
    assert not res.partial and res.n_runs_planned == 2


class _LogTo:
    """A picklable callback factory: one CSV log per run in ``folder``."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder

    def __call__(self, spec: RunSpec, run: int) -> list[asf.experiments.Callback]:
        return [asf.experiments.CSVLogger(self.folder / f"{spec.method_name}-{run}.csv")]


@pytest.mark.parametrize("workers", [1, 2])
def test_run_many_gives_every_run_its_callbacks_and_the_same_records(
    tmp_path: Path, workers: int
) -> None:
    specs = [RunSpec(world="b", method=m, n_runs=3, n_trials=6) for m in ("single", "asf")]
    plain = run_many(specs, 1)
    logged = run_many(specs, workers, callbacks=_LogTo(tmp_path))
    assert logged == plain
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == sorted(f"{m}-{r}.csv" for m in ("single", "asf") for r in range(3))
    for spec, records in zip(specs, plain, strict=True):
        for rec in records:
            lines = (tmp_path / f"{spec.method_name}-{rec.run}.csv").read_text().splitlines()
            steps = [int(line.split(",")[2]) for line in lines[1:] if line.split(",")[1] == "1"]
            assert steps == rec.steps_per_trial


def test_run_many_uses_no_more_workers_than_cpus(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    import asf.experiments.parallel as par

    used: list[int] = []
    real = par._run_pool

    def spy(n: int, *a: Any, **k: Any) -> Any:
        used.append(n)
        return real(n, *a, **k)

    monkeypatch.setattr(par, "_run_pool", spy)
    monkeypatch.setattr(par, "available_cpus", lambda: 2)
    spec = RunSpec(world="a", method="single", n_runs=4, n_trials=2)
    with caplog.at_level("WARNING", logger="asf"):
        records = run_many([spec], 1000)
    assert used == [2] and records == run_many([spec], 1)
    assert "1000 workers asked for, 2 CPUs available" in caplog.text


@pytest.mark.parametrize(
    ("method", "storage", "params"),
    [("full", "dense", {}), ("asf", "lazy", {}), ("region", "dense", {"radius": 0})],
)
def test_a_validated_configurations_header_builds_no_tables(
    monkeypatch: pytest.MonkeyPatch, method: str, storage: str, params: dict[str, Any]
) -> None:
    spec = RunSpec(world="c", method=method, params=params, n_runs=2, n_trials=3, storage=storage)
    fresh = make_results(spec, [])  # built, nothing noted
    other = attrs.evolve(spec, n_trials=50)  # the same agents: run settings do not matter
    prepare(spec, remember=True)
    built: list[str] = []
    real = QLambda.__attrs_post_init__

    def counting(self: QLambda) -> None:
        built.append("table")
        real(self)

    monkeypatch.setattr(QLambda, "__attrs_post_init__", counting)
    assert make_results(spec, []).to_dict() == fresh.to_dict()
    assert make_results(other, []).q_entries_initial == fresh.q_entries_initial
    assert built == []
    changed = attrs.evolve(spec, params={**params, "alpha": 0.5})  # not noted: built again
    assert make_results(changed, []).q_entries_initial == fresh.q_entries_initial
    assert built == ["table", "table"]
