"""Methods as registered compositions: the built-ins, the registry, and a user's own method.

The built-in methods are checked seed for seed against the agents that the flat-``Params``
``make_agents`` of before built, wired here by hand (:func:`hand_wired`), so the registry cannot
change what a method is.
"""

from __future__ import annotations

import importlib.metadata
import inspect
import json
import logging
import math
import re
from collections.abc import Callable, Iterator
from typing import Any

import attrs
import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

import asf.experiments.methods as methods_module
from asf._validate import positive_int
from asf.agent import Agent
from asf.components import BuildContext, param, parameters
from asf.detectors import (
    ConvergenceDetector,
    DeltaQDetector,
    NeverDetector,
    PerStateDeltaQDetector,
    SoloCQDetector,
)
from asf.detectors.delta_q import VARIANTS
from asf.envs import world
from asf.envs.base import MultiAgentEnv
from asf.experiments import (
    ENTRY_POINT_GROUP,
    Component,
    Method,
    MethodParameter,
    available_methods,
    get_method,
    make_agents,
    register_method,
    run_trials,
)
from asf.experiments.methods import import_object
from asf.exploration import EpsilonGreedy
from asf.learners import QLambda
from asf.qtable import DenseTable, LazyTable
from asf.stats import Verdict
from asf.strategies import (
    AgentwiseFocus,
    ComponentFocus,
    ContractingFocus,
    FocusMap,
    FullStateFocus,
    OneLeapFocus,
    RegionFocus,
    SingleAgentFocus,
    StateFocus,
)
from asf.strategies.region import grid_neighbours

BUILTIN = "asf (built-in)"

PARTS = {
    "single": (SingleAgentFocus, NeverDetector),
    "full": (FullStateFocus, NeverDetector),
    "asf": (OneLeapFocus, DeltaQDetector),
    "region": (RegionFocus, PerStateDeltaQDetector),
    "agentwise": (AgentwiseFocus, DeltaQDetector),
    "region-agentwise": (AgentwiseFocus, PerStateDeltaQDetector),
    "asf-contract": (ContractingFocus, DeltaQDetector),
    "asf-oscillation": (OneLeapFocus, PerStateDeltaQDetector),
}
#: Every built-in: the methods of before (PARTS), and those added since, whose defaults are
#: their own (cq: CQ-learning's parameters).
BUILTINS = {**PARTS, "cq": (RegionFocus, SoloCQDetector)}

#: The fields of the flat ``Params`` of before, with their defaults (the paper's, section 4.1).
LEGACY_DEFAULTS: dict[str, Any] = {
    "alpha": 0.3,
    "gamma": 0.95,
    "lam": 0.5,
    "epsilon0": 0.3,
    "w": 256,
    "sigma": 16,
    "tau": 0.1,
    "watkins": True,
    "trace_cutoff": 1e-4,
    "detector": "robust",
    "plateau_drop": 0.25,
    "trend_windows": 1.25,
    "plateau_level": 0.5,
    "region_w": 128,
    "region_sigma": 16,
    "drift": 0.5,
    "radius": 1,
    "contract_min_visits": 10,
}


def builtin_names() -> set[str]:
    return {n for n, (_m, src) in available_methods().items() if src == BUILTIN}


def exposed(method: str) -> set[str]:
    return {mp.name for mp in get_method(method).parameters()}


def only_exposed(method: str, values: dict[str, Any]) -> dict[str, Any]:
    names = exposed(method)
    return {k: v for k, v in values.items() if k in names}


@pytest.fixture
def registry(monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, Any]]:
    """A private copy of the registry (entry points counted as loaded), restored afterwards."""
    copy = dict(methods_module._REGISTRY)
    monkeypatch.setattr(methods_module, "_REGISTRY", copy)
    monkeypatch.setattr(methods_module, "_ENTRY_POINTS_LOADED", True)
    yield copy


# -- the built-in methods ---------------------------------------------------------------------


def test_every_method_is_wired() -> None:
    assert builtin_names() == set(BUILTINS)
    env = world("b")
    for method, (focus_type, detector_type) in BUILTINS.items():
        agents = make_agents(env, method)
        assert [a.index for a in agents] == [0, 1]
        for a in agents:
            assert type(a.focus) is focus_type, method
            assert type(a.detector) is detector_type, method
            assert type(a.learner) is QLambda and type(a.exploration) is EpsilonGreedy
            assert a.learner.table.n_keys == a.focus.n_keys
        # nothing is shared between agents
        assert agents[0].focus is not agents[1].focus
        assert agents[0].detector is not agents[1].detector
        assert agents[0].learner is not agents[1].learner
        assert agents[0].exploration is not agents[1].exploration


def test_builtins_are_registered_compositions_not_a_chain_of_ifs() -> None:
    for name in BUILTINS:
        m, src = available_methods()[name]
        assert src == BUILTIN
        assert isinstance(m, Method) and m.name == name
        assert get_method(name) is m
        assert m.description
    source = inspect.getsource(methods_module)
    assert not re.search(r"\bmethod\s*==|==\s*[\"'](single|full|asf|region)", source)


def test_builtin_defaults_are_those_of_before() -> None:
    """Every option of a built-in that the flat Params had keeps its default."""
    for name in PARTS:
        for mp in get_method(name).parameters():
            if mp.name in LEGACY_DEFAULTS:
                want = (
                    512 if (name, mp.name) == ("asf-oscillation", "w") else LEGACY_DEFAULTS[mp.name]
                )
                assert mp.default == want, (name, mp.name)


def test_each_method_exposes_only_what_it_uses() -> None:
    learning = ["alpha", "gamma", "lam", "trace", "watkins", "trace_cutoff", "initial"]
    learning += ["epsilon0", "schedule"]
    delta_q = ["w", "sigma", "tau", "detector", "plateau_drop", "trend_windows", "plateau_level"]
    per_state = ["region_w", "region_sigma", "tau", "drift"]
    agentwise = [p.name for p in parameters(AgentwiseFocus)]
    assert agentwise[:3] == ["signal", "control_time", "min_df"]
    want = {
        "single": learning,
        "full": learning,
        "asf": delta_q + learning,
        "region": ["radius", "unlocalised", "grow", *per_state, *learning],
        "agentwise": agentwise + delta_q + learning,
        "region-agentwise": agentwise + per_state + learning,
        "asf-contract": ["contract_min_visits", "min_children", "every", *delta_q, *learning],
        "asf-oscillation": ["w", "sigma", "tau", "drift", *learning],
        "cq": [
            "cq_window",
            "cq_significance",
            "min_reference",
            "solo_trials",
            "solo_seed",
            *learning,
        ],
    }
    for name, names in want.items():
        assert [mp.name for mp in get_method(name).parameters()] == names, name
    roles = {mp.name: mp.role for mp in get_method("region").parameters()}
    assert (roles["radius"], roles["region_w"], roles["alpha"], roles["epsilon0"]) == (
        "focus",
        "detector",
        "learner",
        "exploration",
    )


@pytest.mark.parametrize("method", [m for m in BUILTINS if m != "asf-contract"])
def test_lazy_and_dense_storage_give_identical_runs(method: str) -> None:
    runs = []
    for storage in ("dense", "lazy"):
        env = world("b")
        values = only_exposed(method, {"w": 64, "region_w": 32})
        agents = make_agents(env, method, values, storage=storage)
        table = DenseTable if storage == "dense" else LazyTable
        assert all(type(a.learner.table) is table for a in agents)
        runs.append(run_trials(env, agents, 40, np.random.default_rng(11), greedy_cap=50))
    dense, lazy = runs
    assert dense.steps_per_trial == lazy.steps_per_trial
    assert dense.expansions == lazy.expansions
    assert dense.greedy_steps == lazy.greedy_steps
    if dense.expansions:
        assert lazy.q_entries <= dense.q_entries


def test_the_oscillation_rule_drives_one_leap_with_the_global_per_state_analysis() -> None:
    env = world("b")
    agents = make_agents(env, "asf-oscillation", {"w": 512, "drift": 0.4})
    det = agents[0].detector
    assert isinstance(det, PerStateDeltaQDetector)
    assert (det.w, det.drift, det.localise) == (512, 0.4, False)
    assert isinstance(agents[0].focus, OneLeapFocus)
    assert not agents[0].learner.record_by_state  # the analysis is not localised
    # w = 512 is the method's own default, not the per-state detector's
    default = make_agents(env, "asf-oscillation")[0].detector
    assert (default.w, default.sigma, default.drift, default.localise) == (512, 16, 0.5, False)
    # "oscillation" is no longer a rule of the ΔQ detector, and the method has no rule option
    for bad in ("nope", "oscillation"):
        with pytest.raises(ValueError, match="detector must be one of robust, paper"):
            make_agents(env, "asf", {"detector": bad})
    with pytest.raises(ValueError, match=r"'asf-oscillation' has no parameter 'detector'"):
        make_agents(env, "asf-oscillation", {"detector": "robust"})
    with pytest.raises(ValueError, match=r"has no parameter 'localise'"):
        make_agents(env, "asf-oscillation", {"localise": True})


def test_contraction_needs_dense_storage() -> None:
    with pytest.raises(ValueError, match=r"contracting focus.*storage='dense'"):
        make_agents(world("b"), "asf-contract", storage="lazy")


def test_region_neighbourhood_follows_the_radius_parameter() -> None:
    env = world("b")
    wide = make_agents(env, "region", {"radius": 2})[0].focus
    none = make_agents(env, "region", {"radius": 0})[0].focus
    centre = 2 * 5 + 2  # the passage cell of world (b)
    wide.expand(Verdict(frozenset({centre})))
    none.expand(Verdict(frozenset({centre})))
    assert none.n_keys < wide.n_keys
    assert sum(1 for c in none.map.seen if c) == 1


@pytest.mark.parametrize(
    ("method", "field", "value", "error", "message"),
    [
        ("region", "region_w", 100, ValueError, "region_w must be divisible by region_sigma"),
        ("region-agentwise", "region_w", 100, ValueError, "region_w must be divisible by"),
        ("region", "region_sigma", 0, ValueError, "region_sigma must be an integer >= 1"),
        ("region", "drift", 0.0, ValueError, "drift must be in"),
        ("region-agentwise", "drift", 1.5, ValueError, "drift must be in"),
        ("region", "radius", -1, ValueError, "radius must be an integer >= 0"),
        (
            "asf-contract",
            "contract_min_visits",
            0,
            ValueError,
            "contract_min_visits must be an integer >= 1",
        ),
        ("asf", "w", 100, ValueError, "w must be divisible by sigma"),
        ("asf", "plateau_drop", 1.0, ValueError, "plateau_drop must be in"),
        ("asf", "alpha", 0.0, ValueError, "alpha must be in"),
        ("single", "epsilon0", 1.5, ValueError, "epsilon0 must be in"),
        ("agentwise", "min_df", 0, ValueError, "min_df must be"),
        ("asf", "tau", "0.1", TypeError, "tau must be a real number"),
    ],
)
def test_parameters_are_validated_when_agents_are_built(
    method: str, field: str, value: object, error: type[Exception], message: str
) -> None:
    with pytest.raises(error, match=message) as exc:
        make_agents(world("b"), method, {field: value})
    # the message names the option as the method exposes it
    assert re.search(rf"(?<![\w.]){field}(?!\w)", str(exc.value))


def test_an_option_of_another_method_is_refused_with_the_methods_parameters() -> None:
    with pytest.raises(
        ValueError, match=r"method 'region' has no parameter 'w'; its parameters: "
    ) as exc:
        make_agents(world("b"), "region", {"w": 256})
    listed = str(exc.value).split("its parameters: ")[1].split(", ")
    assert listed == [mp.name for mp in get_method("region").parameters()]
    with pytest.raises(ValueError, match=r"has no parameter 'region_w', 'radius'"):
        make_agents(world("b"), "asf", {"region_w": 64, "radius": 1})


# -- seed for seed: the registry builds exactly what the flat Params did ------------------------


def _learner(
    env: MultiAgentEnv, i: int, focus: StateFocus, p: dict[str, Any], per_state: bool
) -> QLambda:
    return QLambda(
        focus.n_keys,
        env.n_actions[i],
        alpha=p["alpha"],
        gamma=p["gamma"],
        lam=p["lam"],
        watkins=p["watkins"],
        trace_cutoff=p["trace_cutoff"],
        storage="dense",
        record_by_state=per_state,
        state_of_key=focus.local_state if per_state else None,
        count_visits=focus.contracts,
    )


def _delta_q(p: dict[str, Any]) -> DeltaQDetector:
    return DeltaQDetector(
        w=p["w"],
        sigma=p["sigma"],
        tau=p["tau"],
        variant=p["detector"],
        plateau_drop=p["plateau_drop"],
    )


def _per_state(p: dict[str, Any]) -> PerStateDeltaQDetector:
    return PerStateDeltaQDetector(
        w=p["region_w"], sigma=p["region_sigma"], tau=p["tau"], drift=p["drift"]
    )


Parts = Callable[[MultiAgentEnv, int, dict[str, Any]], tuple[StateFocus, ConvergenceDetector, bool]]

#: What the make_agents of before built for each method: focus, detector, per-state learner.
HAND_WIRED: dict[str, Parts] = {
    "single": lambda env, i, p: (SingleAgentFocus(i, env.state_sizes), NeverDetector(), False),
    "full": lambda env, i, p: (FullStateFocus(i, env.state_sizes), NeverDetector(), False),
    "asf": lambda env, i, p: (OneLeapFocus(i, env.state_sizes), _delta_q(p), False),
    "region": lambda env, i, p: (
        RegionFocus(
            i,
            env.state_sizes,
            neighbours=grid_neighbours(env, p["radius"], agent=i) if p["radius"] else None,
        ),
        _per_state(p),
        True,
    ),
    "agentwise": lambda env, i, p: (AgentwiseFocus(i, env.state_sizes), _delta_q(p), False),
    "region-agentwise": lambda env, i, p: (AgentwiseFocus(i, env.state_sizes), _per_state(p), True),
    "asf-contract": lambda env, i, p: (
        ContractingFocus(OneLeapFocus(i, env.state_sizes), min_visits=p["contract_min_visits"]),
        _delta_q(p),
        False,
    ),
    "asf-oscillation": lambda env, i, p: (
        OneLeapFocus(i, env.state_sizes),
        PerStateDeltaQDetector(
            w=p["w"], sigma=p["sigma"], tau=p["tau"], drift=p["drift"], localise=False
        ),
        False,
    ),
}


def hand_wired(env: MultiAgentEnv, method: str, values: dict[str, Any]) -> list[Agent]:
    p = dict(LEGACY_DEFAULTS)
    if method == "asf-oscillation":
        p["w"] = 512  # Params(detector="oscillation", w=512)
    p.update(values)
    agents = []
    for i in range(env.n_agents):
        focus, detector, per_state = HAND_WIRED[method](env, i, p)
        learner = _learner(env, i, focus, p, per_state)
        agents.append(Agent(i, learner, focus, detector, EpsilonGreedy(p["epsilon0"])))
    return agents


def run_signature(
    env: MultiAgentEnv, agents: list[Agent], n_trials: int, seed: int
) -> tuple[Any, ...]:
    r = run_trials(env, agents, n_trials, np.random.default_rng(seed), greedy_cap=100)
    q = [[tuple(a.learner.values(k)) for k in range(a.learner.table.n_keys)] for a in agents]
    return (
        r.steps_per_trial,
        r.expansions,
        r.q_entries,
        r.greedy_steps,
        r.returns_per_trial,
        r.reached_per_trial,
        q,
    )


#: name -> (values, trials): the paper's defaults; short windows, so every ΔQ method expands;
#: and every shared option away from its default.
CASES: dict[str, tuple[dict[str, Any], int]] = {
    "defaults": ({}, 30),
    "expanding": ({"w": 64, "region_w": 32}, 60),
    "changed": (
        {
            "alpha": 0.2,
            "gamma": 0.9,
            "lam": 0.7,
            "epsilon0": 0.2,
            "watkins": False,
            "trace_cutoff": 1e-3,
            "w": 96,
            "sigma": 8,
            "tau": 0.15,
            "detector": "paper",
            "plateau_drop": 0.3,
            "region_w": 48,
            "region_sigma": 8,
            "drift": 0.4,
            "radius": 2,
            "contract_min_visits": 5,
        },
        40,
    ),
}


@pytest.mark.parametrize(
    ("method", "case"),
    # single and full have no detector: short windows change nothing for them
    [(m, c) for m in PARTS for c in CASES if not (c == "expanding" and m in ("single", "full"))],
)
def test_seed_for_seed_as_the_flat_params_built_it(method: str, case: str) -> None:
    values, n_trials = CASES[case]
    values = only_exposed(method, values)
    expanded = 0
    for seed in range(3):
        env = world("b")
        registered = run_signature(env, make_agents(env, method, values), n_trials, seed)
        env = world("b")
        legacy = run_signature(env, hand_wired(env, method, values), n_trials, seed)
        assert registered == legacy, (method, case, seed)
        expanded += len(registered[1])
        if case == "defaults":
            env = world("b")
            direct = get_method(method).make_agents(env, {})
            assert run_signature(env, direct, n_trials, seed) == registered
    if case == "expanding" and method not in ("single", "full"):
        assert expanded, f"{method} never expanded: the comparison says little"


# -- Method ---------------------------------------------------------------------------------------


def test_two_components_exposing_one_name_must_rename() -> None:
    with pytest.raises(
        ValueError, match=r"the focus and the detector both expose a parameter 'localise'"
    ):
        Method("clash", focus=AgentwiseFocus, detector=PerStateDeltaQDetector)
    with pytest.raises(
        ValueError, match=r"the detector and the learner both expose a parameter 'alpha'"
    ):
        Method(
            "clash",
            focus=OneLeapFocus,
            detector=Component(DeltaQDetector, rename={"tau": "alpha"}),
        )
    m = Method(
        "ok",
        focus=AgentwiseFocus,
        detector=Component(PerStateDeltaQDetector, rename={"localise": "detector_localise"}),
    )
    roles = {mp.name: mp.role for mp in m.parameters()}
    assert roles["localise"] == "focus" and roles["detector_localise"] == "detector"
    kw = m.component_params({"localise": False, "detector_localise": True})
    assert kw["focus"]["localise"] is False and kw["detector"]["localise"] is True
    # fixing the parameter also removes the clash
    fixed = Method(
        "ok2",
        focus=AgentwiseFocus,
        detector=Component(PerStateDeltaQDetector, fixed={"localise": True}),
    )
    assert [mp.role for mp in fixed.parameters() if mp.name == "localise"] == ["focus"]


def test_component_refuses_names_it_does_not_declare() -> None:
    with pytest.raises(ValueError, match=r"rename of DeltaQDetector name nope.*its parameters: "):
        Component(DeltaQDetector, rename={"nope": "x"})
    with pytest.raises(ValueError, match=r"defaults of QLambda name beta"):
        Component(QLambda, defaults={"beta": 1.0})
    with pytest.raises(ValueError, match=r"defaults of SingleAgentFocus name w.*none"):
        Component(SingleAgentFocus, defaults={"w": 1})
    with pytest.raises(ValueError, match=r"w cannot be both fixed and given a default"):
        Component(DeltaQDetector, fixed={"w": 64}, defaults={"w": 128})
    with pytest.raises(TypeError, match="from_context"):
        Component(int)
    with pytest.raises(TypeError, match="from_context"):
        Component(DeltaQDetector())  # type: ignore[arg-type]


def test_method_names_are_single_words() -> None:
    for bad in ("", "two words", " x", 3):
        with pytest.raises(ValueError, match="non-empty word"):
            Method(bad, focus=SingleAgentFocus, detector=NeverDetector)  # type: ignore[arg-type]


def test_fixed_values_are_passed_and_not_exposed() -> None:
    m = Method(
        "fixed",
        focus=OneLeapFocus,
        detector=Component(DeltaQDetector, fixed={"w": 64, "sigma": 8}, defaults={"tau": 0.2}),
        learner=Component(QLambda, defaults={"alpha": 0.1}),
    )
    names = [mp.name for mp in m.parameters()]
    assert "w" not in names and "sigma" not in names
    assert {mp.name: mp.default for mp in m.parameters()}["tau"] == 0.2
    with pytest.raises(ValueError, match="has no parameter 'w'"):
        m.resolve({"w": 128})
    det = m.make_agents(world("b"))[0].detector
    assert (det.w, det.sigma, det.tau) == (64, 8, 0.2)
    assert m.make_agents(world("b"), {"alpha": 0.5})[1].learner.alpha == 0.5


def test_resolve() -> None:
    region = get_method("region")
    resolved = region.resolve()
    assert list(resolved) == [mp.name for mp in region.parameters()]
    assert resolved == {mp.name: mp.default for mp in region.parameters()}
    assert region.resolve({"region_w": 64})["region_w"] == 64
    with pytest.raises(ValueError) as exc:
        region.resolve({"nope": 1, "w": 2})
    text = str(exc.value)
    assert "method 'region' has no parameter 'nope', 'w'" in text
    for mp in region.parameters():
        assert mp.name in text.split("its parameters: ")[1].split(", ")
    # "none" is None where the parameter allows None (experiment files cannot hold None) ...
    for spelling in ("none", "None", "NONE"):
        assert region.resolve({"drift": spelling})["drift"] is None
    assert get_method("agentwise").resolve({"window": "none"})["window"] is None
    # ... and stays a string where it does not (the component's validator rejects it)
    assert get_method("asf").resolve({"detector": "none"})["detector"] == "none"
    with pytest.raises(ValueError, match="detector must be one of"):
        make_agents(world("b"), "asf", {"detector": "none"})
    agents = make_agents(world("b"), "region", {"drift": "none"})
    assert agents[0].detector.drift is None


def test_method_parameter_carries_the_declaration() -> None:
    mp = next(mp for mp in get_method("region").parameters() if mp.name == "region_w")
    assert isinstance(mp, MethodParameter)
    assert (mp.role, mp.parameter.name, mp.default, mp.type) == ("detector", "w", 128, int)
    assert mp.help == mp.parameter.help and mp.parameter.owner is PerStateDeltaQDetector


def test_component_params_are_what_from_context_receives() -> None:
    params = get_method("region").component_params({"region_w": 64, "radius": 2, "alpha": 0.1})
    assert params["focus"] == {"radius": 2, "unlocalised": "all", "grow": True}
    assert params["detector"] == {"localise": True, "w": 64, "sigma": 16, "tau": 0.1, "drift": 0.5}
    assert params["learner"]["alpha"] == 0.1 and "storage" not in params["learner"]
    assert params["exploration"] == {"epsilon0": 0.3, "schedule": "paper"}
    contract = get_method("asf-contract").component_params({"contract_min_visits": 4})
    assert contract["focus"] == {
        "inner": OneLeapFocus,
        "min_visits": 4,
        "min_children": 2,
        "every": 1,
    }


def test_describe_is_plain_data_with_class_paths() -> None:
    for name in PARTS:
        m = get_method(name)
        d = m.describe()
        assert json.loads(json.dumps(d)) == d, name
        assert d["name"] == name and d["description"] == m.description
        assert list(d["components"]) == ["focus", "detector", "learner", "exploration"]
        for role, comp in m.components().items():
            path = d["components"][role]["class"]
            assert re.fullmatch(r"[\w.]+:\w+", path)
            assert import_object(path) is comp.cls
    region = get_method("region").describe({"drift": "none", "region_w": 64})
    det = region["components"]["detector"]
    assert det["class"] == "asf.detectors.per_state:PerStateDeltaQDetector"
    assert det["params"] == {"localise": True, "w": 64, "sigma": 16, "tau": 0.1, "drift": None}
    focus = get_method("asf-contract").describe()["components"]["focus"]
    assert focus["class"] == "asf.strategies.contraction:ContractingFocus"
    assert focus["params"]["inner"] == "asf.strategies.paper:OneLeapFocus"
    assert import_object(focus["params"]["inner"]) is OneLeapFocus


# -- the order of building, and what each component is given ------------------------------------

BUILT: list[tuple[str, BuildContext, Any]] = []


class RecordingFocus(OneLeapFocus):
    @classmethod
    def from_context(cls, ctx: BuildContext, **params: Any) -> RecordingFocus:
        focus = super().from_context(ctx, **params)
        BUILT.append(("focus", ctx, focus))
        return focus  # type: ignore[return-value]


class RecordingDetector(DeltaQDetector):
    @classmethod
    def from_context(cls, ctx: BuildContext, **params: Any) -> RecordingDetector:
        det = super().from_context(ctx, **params)
        BUILT.append(("detector", ctx, det))
        return det  # type: ignore[return-value]


class RecordingLearner(QLambda):
    @classmethod
    def from_context(cls, ctx: BuildContext, **params: Any) -> RecordingLearner:
        learner = super().from_context(ctx, **params)
        BUILT.append(("learner", ctx, learner))
        return learner  # type: ignore[return-value]


class RecordingExploration(EpsilonGreedy):
    @classmethod
    def from_context(cls, ctx: BuildContext, **params: Any) -> RecordingExploration:
        exploration = super().from_context(ctx, **params)
        BUILT.append(("exploration", ctx, exploration))
        return exploration  # type: ignore[return-value]


RECORDING = Method(
    "recording",
    focus=RecordingFocus,
    detector=RecordingDetector,
    learner=RecordingLearner,
    exploration=RecordingExploration,
)


def test_components_are_built_in_order_with_their_context() -> None:
    BUILT.clear()
    env = world("b")
    agents = RECORDING.make_agents(env, {"w": 64, "alpha": 0.2, "epsilon0": 0.1}, storage="lazy")
    assert [(role, ctx.agent) for role, ctx, _ in BUILT] == [
        (role, i) for i in range(2) for role in ("focus", "detector", "learner", "exploration")
    ]
    for i, agent in enumerate(agents):
        (_, cf, focus), (_, cd, det), (_, cl, learner), (_, ce, expl) = BUILT[4 * i : 4 * i + 4]
        assert (focus, det, learner, expl) == (
            agent.focus,
            agent.detector,
            agent.learner,
            agent.exploration,
        )
        assert focus is agent.focus and det is agent.detector and learner is agent.learner
        for ctx in (cf, cd, cl, ce):
            assert ctx.env is env and ctx.agent == i and ctx.storage == "lazy"
        assert cf.focus is None and cf.detector is None
        assert cd.focus is agent.focus and cd.detector is None
        assert cl.focus is agent.focus and cl.detector is agent.detector
        assert ce.focus is agent.focus and ce.detector is agent.detector
        assert (det.w, learner.alpha, expl.epsilon0) == (64, 0.2, 0.1)
        assert type(learner.table) is LazyTable
    BUILT.clear()


# -- a user's method ----------------------------------------------------------------------------


class FirstCellsFocus(ComponentFocus):
    """Own cell only; on a verdict, the other agents too in the first ``cells`` own cells."""

    @attrs.frozen
    class Params:
        cells: int = param(3, validator=positive_int("cells", 1), help="own cells that expand")

    def __init__(self, agent: int, sizes: tuple[int, ...], *, cells: int = 3) -> None:
        super().__init__(agent, sizes)
        self.cells = cells

    def propose(self, verdict: Verdict) -> FocusMap | None:
        return self.map.with_seen(range(self.cells), self.others())

    @property
    def exhausted(self) -> bool:
        return all(self.map.sees(c) for c in range(self.cells))


USER_METHOD = Method(
    "first-cells",
    focus=FirstCellsFocus,
    detector=Component(DeltaQDetector, rename={"variant": "detector"}, defaults={"w": 64}),
    description="a test's own method",
)
NOT_A_METHOD = 42


@pytest.mark.parametrize("cells", [1, 4])
def test_a_users_method_runs_and_its_parameter_reaches_the_focus(cells: int) -> None:
    assert [mp.name for mp in USER_METHOD.parameters()][:2] == ["cells", "w"]
    env = world("b")
    agents = make_agents(env, USER_METHOD, {"cells": cells})
    assert [a.focus.cells for a in agents] == [cells, cells]  # type: ignore[attr-defined]
    assert all(a.detector.w == 64 for a in agents)
    result = run_trials(env, agents, 30, np.random.default_rng(0), greedy_cap=100)
    grown = [e for e in result.expansions if e.kind == "expand"]
    assert grown, "the detector never fired: nothing shows the parameter at work"
    for e in grown:
        assert (e.n_keys_before, e.n_keys_after) == (25, 25 + cells * 24)
    assert len(result.steps_per_trial) == 30
    with pytest.raises(ValueError, match="cells must be an integer >= 1"):
        make_agents(env, USER_METHOD, {"cells": 0})
    with pytest.raises(ValueError, match="'first-cells' has no parameter 'radius'"):
        make_agents(env, USER_METHOD, {"radius": 1})


def test_module_attribute_names_a_method_anywhere_importable(registry: dict[str, Any]) -> None:
    path = f"{__name__}:USER_METHOD"
    assert get_method(path) is USER_METHOD
    assert get_method(USER_METHOD) is USER_METHOD
    assert "first-cells" not in available_methods()  # named, not registered
    env = world("b")
    a = run_trials(env, make_agents(env, path, {"cells": 2}), 10, np.random.default_rng(1))
    env = world("b")
    b = run_trials(env, make_agents(env, USER_METHOD, {"cells": 2}), 10, np.random.default_rng(1))
    assert a.steps_per_trial == b.steps_per_trial
    with pytest.raises(ValueError, match=r"is a int, not an asf.experiments.Method"):
        get_method(f"{__name__}:NOT_A_METHOD")
    with pytest.raises(ValueError, match=r"has no attribute 'MISSING'"):
        get_method(f"{__name__}:MISSING")
    with pytest.raises(ValueError, match=r"cannot import 'no_such_module_xyz'"):
        get_method("no_such_module_xyz:m")
    with pytest.raises(TypeError, match="a method is a name or a Method"):
        get_method(3)  # type: ignore[arg-type]


def test_an_unknown_name_lists_the_registered_ones(registry: dict[str, Any]) -> None:
    register_method(attrs.evolve(USER_METHOD, name="mine"), source="tests")
    with pytest.raises(ValueError, match=r"unknown method 'nope'; allowed: ") as exc:
        get_method("nope")
    allowed = str(exc.value).split("allowed: ")[1]
    for name in [*BUILTINS, "mine"]:
        assert re.search(rf"(?<![\w-]){re.escape(name)}(?![\w-])", allowed), name
    assert "package.module:name" in allowed


# -- the registry -------------------------------------------------------------------------------


def test_register_method(registry: dict[str, Any]) -> None:
    mine = attrs.evolve(USER_METHOD, name="mine")
    assert register_method(mine) is mine
    assert available_methods()["mine"] == (mine, __name__)  # the caller's module by default
    assert get_method("mine") is mine
    env = world("b")
    assert [type(a.focus) for a in make_agents(env, "mine")] == [FirstCellsFocus] * 2
    other = attrs.evolve(mine, description="other")
    register_method(other, source="my package", replace=True)
    assert available_methods()["mine"] == (other, "my package")
    # the registry holds the built-ins and the user's methods alike
    assert {n for n, (_m, s) in registry.items() if s == BUILTIN} == set(BUILTINS)


def test_a_taken_name_needs_replace(registry: dict[str, Any]) -> None:
    with pytest.raises(
        ValueError,
        match=r"'asf' is registered already \(from asf \(built-in\)\); pass replace=True",
    ):
        register_method(attrs.evolve(USER_METHOD, name="asf"))
    assert get_method("asf").focus.cls is OneLeapFocus
    register_method(attrs.evolve(USER_METHOD, name="dup"), source="first package")
    with pytest.raises(ValueError, match=r"from first package"):
        register_method(attrs.evolve(USER_METHOD, name="dup"), source="second")
    replaced = register_method(attrs.evolve(USER_METHOD, name="asf"), replace=True)
    assert get_method("asf") is replaced


def test_registered_names_cannot_hold_a_colon(registry: dict[str, Any]) -> None:
    with pytest.raises(ValueError, match="cannot contain ':'"):
        register_method(attrs.evolve(USER_METHOD, name="pkg:thing"))
    assert "pkg:thing" not in registry
    with pytest.raises(TypeError, match="register_method takes a Method"):
        register_method("asf")  # type: ignore[arg-type]


def test_the_registry_is_left_as_it_was() -> None:
    """The fixture's copies are gone: no test method leaked into the real registry."""
    names = set(available_methods())
    assert not names & {"mine", "dup", "first-cells", "plugged", "orig"}
    assert get_method("asf").focus.cls is OneLeapFocus


# -- entry points -------------------------------------------------------------------------------


@attrs.frozen
class FakeEntryPoint:
    name: str
    value: str
    obj: Any = None
    error: Exception | None = None

    def load(self) -> Any:
        if self.error is not None:
            raise self.error
        return self.obj


@pytest.fixture
def entry_points(
    monkeypatch: pytest.MonkeyPatch, registry: dict[str, Any]
) -> Iterator[list[FakeEntryPoint]]:
    """Entry points of the group asf.methods, as an installed package would provide them."""
    eps: list[FakeEntryPoint] = []
    groups: list[Any] = []

    def fake(**kwargs: Any) -> list[FakeEntryPoint]:
        groups.append(kwargs.get("group"))
        return list(eps) if kwargs.get("group") == ENTRY_POINT_GROUP else []

    monkeypatch.setattr(importlib.metadata, "entry_points", fake)
    monkeypatch.setattr(methods_module, "_ENTRY_POINTS_LOADED", False)
    yield eps
    assert groups in ([], [ENTRY_POINT_GROUP])  # read once, for the one group


def test_an_entry_point_provides_a_method(entry_points: list[FakeEntryPoint]) -> None:
    plugged = attrs.evolve(USER_METHOD, name="plugged")
    entry_points.append(FakeEntryPoint("plugged", "somepkg.methods:plugged", plugged))
    entry_points.append(
        FakeEntryPoint("renamed", "somepkg.methods:orig", attrs.evolve(USER_METHOD, name="orig"))
    )
    listed = available_methods()
    assert listed["plugged"] == (plugged, "entry point somepkg.methods:plugged")
    m, src = listed["renamed"]
    assert m.name == "renamed" and src == "entry point somepkg.methods:orig"
    assert set(PARTS) <= set(listed)
    assert get_method("plugged") is plugged
    assert [type(a.focus) for a in make_agents(world("b"), "renamed")] == [FirstCellsFocus] * 2


def test_get_method_finds_an_entry_point_before_listing(entry_points: list[FakeEntryPoint]) -> None:
    plugged = attrs.evolve(USER_METHOD, name="plugged")
    entry_points.append(FakeEntryPoint("plugged", "somepkg.methods:plugged", plugged))
    assert get_method("plugged") is plugged


def test_a_broken_entry_point_is_logged_and_left_out(
    entry_points: list[FakeEntryPoint], caplog: pytest.LogCaptureFixture
) -> None:
    good = attrs.evolve(USER_METHOD, name="good")
    entry_points.extend(
        [
            FakeEntryPoint("broken", "brokenpkg:method", error=ImportError("no module brokenpkg")),
            FakeEntryPoint("crash", "crashpkg:method", error=RuntimeError("boom at import")),
            FakeEntryPoint("notamethod", "pkg:thing", obj=object()),
            FakeEntryPoint("asf", "squatter:asf", obj=attrs.evolve(USER_METHOD, name="asf")),
            FakeEntryPoint("good", "pkg:good", obj=good),
        ]
    )
    with caplog.at_level(logging.WARNING, logger="asf"):
        listed = available_methods()
    assert get_method("good") is good
    assert set(PARTS) | {"good"} <= set(listed)
    assert not {"broken", "crash", "notamethod"} & set(listed)
    assert listed["asf"][1] == BUILTIN and listed["asf"][0].focus.cls is OneLeapFocus
    messages = [r.getMessage() for r in caplog.records if r.name == "asf"]
    assert all(r.levelno == logging.WARNING for r in caplog.records if r.name == "asf")
    for name, text in [
        ("broken", "no module brokenpkg"),
        ("crash", "boom at import"),
        ("notamethod", "not an asf.experiments.Method"),
        ("asf", "registered already"),
    ]:
        assert any(repr(name) in m and text in m for m in messages), (name, messages)
    # asf still works: a built-in method builds and a second listing does not reload
    assert len(make_agents(world("b"), "asf")) == 2
    caplog.clear()
    available_methods()
    assert not caplog.records


# -- properties: parameter values reach the components ---------------------------------------

DELTA_Q_DEFAULTS = {
    "w": 256,
    "sigma": 16,
    "tau": 0.1,
    "detector": "robust",
    "plateau_drop": 0.25,
    "trend_windows": 1.25,
    "plateau_level": 0.5,
}
open01 = st.floats(0.0, 1.0, exclude_min=True, exclude_max=True)


@st.composite
def delta_q_values(draw: st.DrawFn) -> dict[str, Any]:
    sigma = draw(st.integers(1, 32))
    w = sigma * draw(st.integers(1, 32))
    full = {
        "w": w,
        "sigma": sigma,
        "tau": draw(open01),
        "detector": draw(st.sampled_from(list(VARIANTS))),
        "plateau_drop": draw(open01),
        "trend_windows": draw(st.integers(1, 8)),
        "plateau_level": draw(open01),
    }
    keys = draw(st.sets(st.sampled_from(sorted(full))))
    values = {k: full[k] for k in keys}
    merged = {**DELTA_Q_DEFAULTS, **values}
    assume(merged["w"] >= 2 and merged["w"] % merged["sigma"] == 0)
    return values


@given(method=st.sampled_from(["asf", "agentwise", "asf-contract"]), values=delta_q_values())
def test_any_valid_detector_values_build_exactly_those_detectors(
    method: str, values: dict[str, Any]
) -> None:
    want = {**DELTA_Q_DEFAULTS, **values}
    agents = make_agents(world("b"), method, values)
    for a in agents:
        det = a.detector
        assert type(det) is DeltaQDetector
        got = {"w": det.w, "sigma": det.sigma, "tau": det.tau, "detector": det.variant}
        got["plateau_drop"] = det.plateau_drop
        got["trend_windows"], got["plateau_level"] = det.trend_windows, det.plateau_level
        assert got == want
    assert agents[0].detector is not agents[1].detector


@given(
    values=st.fixed_dictionaries(
        {},
        optional={
            "region_w": st.sampled_from([32, 64, 128, 256]),
            "region_sigma": st.sampled_from([1, 2, 4, 8, 16, 32]),
            "tau": open01,
            "drift": st.floats(0.0, 1.0, exclude_min=True) | st.none(),
            "alpha": st.floats(0.0, 1.0, exclude_min=True),
            "epsilon0": st.floats(0.0, 1.0),
        },
    )
)
def test_any_valid_per_state_values_reach_the_region_agents(values: dict[str, Any]) -> None:
    agents = make_agents(world("b"), "region", values)
    want = {**get_method("region").resolve(), **values}
    for a in agents:
        det = a.detector
        assert (det.w, det.sigma, det.tau, det.drift) == (
            want["region_w"],
            want["region_sigma"],
            want["tau"],
            want["drift"],
        )
        assert a.learner.alpha == want["alpha"] and a.exploration.epsilon0 == want["epsilon0"]


not_int = st.floats(allow_nan=True) | st.text(max_size=3) | st.booleans() | st.none()
not_number = (
    st.text(max_size=3).filter(lambda s: s.lower() != "none")
    | st.booleans()
    | st.lists(st.integers(), max_size=1)
)
outside_open01 = st.floats(allow_nan=True).filter(lambda x: math.isnan(x) or not 0 < x < 1)

INVALID: dict[tuple[str, str], st.SearchStrategy[Any]] = {
    ("asf", "w"): st.integers(max_value=1)
    | not_int
    | st.integers(2, 1000).filter(lambda w: w % 16),
    ("asf", "sigma"): st.integers(max_value=0) | not_int | st.sampled_from([3, 5, 7, 9, 24, 512]),
    ("asf", "tau"): outside_open01 | not_number,
    ("asf", "plateau_drop"): outside_open01 | not_number,
    ("asf", "detector"): st.text(max_size=8).filter(lambda s: s not in VARIANTS)
    | st.integers()
    | st.none(),
    ("region", "region_w"): st.integers(max_value=1)
    | not_int
    | st.integers(2, 1000).filter(lambda w: w % 16),
    ("region", "region_sigma"): st.integers(max_value=0)
    | not_int
    | st.sampled_from([3, 5, 7, 256]),
    ("region", "drift"): st.floats(allow_nan=True).filter(lambda x: math.isnan(x) or not 0 < x <= 1)
    | not_number,
    ("region", "radius"): st.integers(max_value=-1) | not_int,
    ("asf-contract", "contract_min_visits"): st.integers(max_value=0) | not_int,
}


@given(data=st.data())
@pytest.mark.parametrize(("method", "option"), list(INVALID), ids=lambda x: str(x))
def test_invalid_values_are_refused_naming_the_option(
    method: str, option: str, data: st.DataObject
) -> None:
    bad = data.draw(INVALID[(method, option)])
    with pytest.raises((ValueError, TypeError)) as exc:
        make_agents(world("b"), method, {option: bad})
    text = str(exc.value)
    assert re.search(rf"(?<![\w.]){option}(?!\w)", text), text
    text = text.replace(repr(bad), "")
    if option in ("region_w", "region_sigma", "detector", "contract_min_visits"):
        # the component's own field name does not leak into the message
        field = {"region_w": "w", "region_sigma": "sigma", "detector": "variant"}.get(
            option, "min_visits"
        )
        assert not re.search(rf"(?<![\w.]){field}(?!\w)", text), text
