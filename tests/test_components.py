"""Components declare their own parameters (:mod:`asf.components`) and are built from a context.

What every built-in component declares is pinned here name by name with its default (the
paper's section 4.1 values where the paper gives them), and checked against what the class does
when built without arguments, so a declaration cannot drift from the component it describes.
"""

from __future__ import annotations

import inspect
import math
import typing
from collections.abc import Sequence
from typing import Any

import attrs
import pytest
from hypothesis import given
from hypothesis import strategies as st

from asf.components import (
    CHOICES_KEY,
    PARAM_KEY,
    BuildContext,
    Parameter,
    check_params,
    param,
    parameters,
    params_class,
)
from asf.detectors import (
    ConvergenceDetector,
    DeltaQDetector,
    NeverDetector,
    PerStateDeltaQDetector,
)
from asf.envs import world
from asf.envs.base import MultiAgentEnv
from asf.exploration import EpsilonGreedy
from asf.learners import QLambda
from asf.qtable import DenseTable, LazyTable
from asf.strategies import (
    AgentwiseFocus,
    ComponentFocus,
    ContractingFocus,
    FullStateFocus,
    OneLeapFocus,
    RegionFocus,
    SingleAgentFocus,
    StateFocus,
)
from asf.strategies.region import grid_neighbours

# name -> (default, choices); in declaration order
EXPECTED: dict[type, list[tuple[str, Any, tuple[Any, ...] | None]]] = {
    DeltaQDetector: [
        ("w", 256, None),
        ("sigma", 16, None),
        ("tau", 0.1, None),
        ("variant", "robust", ("robust", "paper", "plateau", "gated")),
        ("plateau_drop", 0.25, None),
        ("trend_windows", 1.25, None),
        ("plateau_level", 0.5, None),
    ],
    PerStateDeltaQDetector: [
        ("w", 128, None),
        ("sigma", 16, None),
        ("tau", 0.1, None),
        ("drift", 0.5, None),
        ("localise", True, None),
    ],
    NeverDetector: [],
    QLambda: [
        ("alpha", 0.3, None),
        ("gamma", 0.95, None),
        ("lam", 0.5, None),
        ("trace", "replacing", None),
        ("watkins", True, None),
        ("trace_cutoff", 1e-4, None),
        ("initial", 0.0, None),
    ],
    EpsilonGreedy: [("epsilon0", 0.3, None), ("schedule", "paper", ("paper", "constant"))],
    SingleAgentFocus: [],
    FullStateFocus: [],
    OneLeapFocus: [],
    ComponentFocus: [],
    RegionFocus: [
        ("radius", 1, None),
        ("unlocalised", "all", ("all", "decline")),
        ("grow", True, None),
    ],
    AgentwiseFocus: [
        ("signal", "reward", ("reward", "td")),
        ("control_time", True, None),
        ("min_df", 30, None),
        ("window", 4096, None),
        ("min_samples", 32, None),
        ("min_relevance", 0.05, None),
        ("significance", 0.001, None),
        ("fallback", "first", ("first", "decline")),
        ("localise", True, None),
        ("recheck", 256, None),
    ],
    ContractingFocus: [("min_visits", 10, None), ("min_children", 2, None), ("every", 1, None)],
}
#: Foci that declare their parameters in a nested ``Params`` class (they are not attrs classes).
NESTED = (RegionFocus, AgentwiseFocus, ContractingFocus)
#: Attrs components whose own fields are the parameters.
ATTRS = (DeltaQDetector, PerStateDeltaQDetector, QLambda, EpsilonGreedy)


def names(component: type) -> list[str]:
    return [p.name for p in parameters(component)]


# -- what the built-ins declare ----------------------------------------------------------------


@pytest.mark.parametrize("component", list(EXPECTED), ids=lambda c: c.__name__)
def test_every_builtin_declares_exactly_its_parameters(component: type) -> None:
    got = [(p.name, p.default, p.choices) for p in parameters(component)]
    assert got == EXPECTED[component]
    for p in parameters(component):
        assert isinstance(p, Parameter)
        assert p.help.strip() and "\n" not in p.help, (component, p.name)
        # the default is of the declared type
        hint = p.type
        allowed = typing.get_args(hint) if typing.get_origin(hint) is not None else (hint,)
        if typing.get_origin(hint) is typing.Literal:
            assert p.default in allowed, (component, p.name)
        else:
            assert isinstance(p.default, tuple(allowed)), (component, p.name)
        if p.choices is not None:
            assert p.default in p.choices


def test_the_paper_values_of_section_4_1() -> None:
    def defaults(c: type) -> dict[str, Any]:
        return {p.name: p.default for p in parameters(c)}

    d, q, e = defaults(DeltaQDetector), defaults(QLambda), defaults(EpsilonGreedy)
    assert (d["w"], d["sigma"], d["tau"], d["variant"], d["plateau_drop"]) == (
        256,
        16,
        0.1,
        "robust",
        0.25,
    )
    assert (q["alpha"], q["gamma"], q["lam"]) == (0.3, 0.95, 0.5)
    assert e["epsilon0"] == 0.3


def test_type_hints_are_resolved() -> None:
    by_name = {p.name: p for p in parameters(PerStateDeltaQDetector)}
    assert by_name["w"].type is int
    assert by_name["localise"].type is bool
    drift = by_name["drift"].type
    assert set(typing.get_args(drift)) == {float, type(None)}
    trace = {p.name: p for p in parameters(QLambda)}["trace"].type
    assert typing.get_origin(trace) is typing.Literal
    assert set(typing.get_args(trace)) == {"replacing", "accumulating"}
    window = {p.name: p for p in parameters(AgentwiseFocus)}["window"].type
    assert set(typing.get_args(window)) == {int, type(None)}


@pytest.mark.parametrize(
    ("component", "wiring"),
    [
        (QLambda, {"n_keys", "n_actions", "storage", "record_by_state", "state_of_key"}),
        (DeltaQDetector, {"record", "samples"}),
        (PerStateDeltaQDetector, {"record", "samples"}),
        (EpsilonGreedy, {"epsilon"}),
    ],
    ids=lambda x: getattr(x, "__name__", ""),
)
def test_wiring_fields_are_not_parameters(component: type, wiring: set[str]) -> None:
    fields = {f.name for f in attrs.fields(component)}
    assert wiring <= fields
    assert not wiring & set(names(component))
    assert "count_visits" not in names(QLambda)


@pytest.mark.parametrize("component", NESTED, ids=lambda c: c.__name__)
def test_foci_declare_a_nested_params_class(component: type) -> None:
    assert not attrs.has(component)
    owner = params_class(component)
    assert owner is component.Params  # type: ignore[attr-defined]
    assert attrs.has(owner)
    assert {p.owner for p in parameters(component)} == {owner}
    # the Params class holds exactly the declared fields, and its defaults are theirs
    assert attrs.asdict(owner()) == {p.name: p.default for p in parameters(component)}


@pytest.mark.parametrize("component", ATTRS, ids=lambda c: c.__name__)
def test_attrs_components_are_their_own_params_class(component: type) -> None:
    assert params_class(component) is component
    assert {p.owner for p in parameters(component)} == {component}


def _built_with_defaults(component: type) -> Any:
    if component is QLambda:
        return QLambda(6, 3)
    return component()


@pytest.mark.parametrize("component", ATTRS, ids=lambda c: c.__name__)
def test_declared_defaults_are_the_class_defaults(component: type) -> None:
    obj = _built_with_defaults(component)
    for p in parameters(component):
        assert getattr(obj, p.name) == p.default, p.name


def test_foci_parameters_are_the_constructor_keywords() -> None:
    """Each focus parameter is a keyword of its constructor (or of from_context), same default."""
    for component in NESTED:
        init = inspect.signature(component.__init__).parameters
        build = inspect.signature(component.from_context).parameters
        for p in parameters(component):
            where = init if p.name in init else build
            assert p.name in where, (component, p.name)
            assert where[p.name].default == p.default, (component, p.name)
            assert where[p.name].kind is inspect.Parameter.KEYWORD_ONLY


@pytest.mark.parametrize("component", NESTED, ids=lambda c: c.__name__)
def test_params_classes_validate(component: type) -> None:
    owner = params_class(component)
    assert owner is not None
    for p in parameters(component):
        bad: Any = "not a value" if not isinstance(p.default, str) else "not-a-choice"
        if p.choices is None and isinstance(p.default, str):
            continue
        with pytest.raises((ValueError, TypeError), match=p.name):
            owner(**{p.name: bad})


# -- param() and parameters() on user classes ---------------------------------------------------


def test_param_needs_a_default() -> None:
    with pytest.raises(TypeError, match="needs a default"):
        param(help="no default")


def test_param_needs_help() -> None:
    with pytest.raises(TypeError):
        param(1)  # type: ignore[call-arg]


def test_param_marks_metadata_and_keeps_validators() -> None:
    @attrs.define
    class Mine:
        n: int = param(4, help="how many", validator=attrs.validators.gt(0), choices=(1, 2, 4))
        tags: list[str] = param(factory=lambda: ["a"], help="labels")  # noqa: RUF009
        scale: float = param(1, converter=float, help="a factor")
        other: int = attrs.field(default=0)
        later: int = attrs.field(init=False, default=1, metadata={PARAM_KEY: "not init"})

    f = attrs.fields(Mine)
    assert f.n.metadata == {PARAM_KEY: "how many", CHOICES_KEY: (1, 2, 4)}
    got = parameters(Mine)
    assert [(p.name, p.default, p.help, p.choices, p.owner) for p in got] == [
        ("n", 4, "how many", (1, 2, 4), Mine),
        ("tags", ["a"], "labels", None, Mine),
        ("scale", 1, "a factor", None, Mine),
    ]
    assert got[0].type is int
    assert Mine().tags == ["a"] and Mine().tags is not Mine().tags
    assert Mine(scale=2).scale == 2.0 and isinstance(Mine(scale=2).scale, float)
    with pytest.raises(ValueError):
        Mine(n=0)


def test_param_kw_only() -> None:
    @attrs.define
    class Mine:
        a: int = param(1, help="a", kw_only=True)

    with pytest.raises(TypeError):
        Mine(2)  # type: ignore[misc]
    assert Mine(a=2).a == 2


def test_a_class_without_declarations_has_none() -> None:
    class Plain:
        pass

    @attrs.define
    class Wiring:
        n: int = attrs.field(default=1)

    assert params_class(Plain) is None
    assert parameters(Plain) == ()
    assert params_class(Wiring) is Wiring
    assert parameters(Wiring) == ()


def test_a_subclass_inherits_the_nested_params() -> None:
    class Wider(RegionFocus):
        pass

    class Own(RegionFocus):
        @attrs.frozen
        class Params:
            size: int = param(2, help="own")

    assert params_class(Wider) is RegionFocus.Params
    assert names(Wider) == names(RegionFocus)
    assert names(Own) == ["size"]

    class Detector(DeltaQDetector):
        pass

    assert names(Detector) == names(DeltaQDetector)


def test_a_nested_params_that_is_not_attrs_is_not_a_declaration() -> None:
    class Odd(ComponentFocus):
        class Params:
            x = 1

    assert params_class(Odd) is None
    assert parameters(Odd) == ()


def test_check_params_names_the_unknown_and_the_allowed() -> None:
    check_params(DeltaQDetector, {"w": 1, "tau": 2})
    with pytest.raises(ValueError, match=r"DeltaQDetector has no parameter 'nope'.*w, sigma"):
        check_params(DeltaQDetector, {"nope": 1})
    with pytest.raises(ValueError, match=r"its parameters: none"):
        check_params(NeverDetector, {"x": 1})


# -- BuildContext and from_context ----------------------------------------------------------------


def test_build_context_properties() -> None:
    env = world("b")
    ctx = BuildContext(env, 1)
    assert ctx.storage == "dense" and ctx.focus is None and ctx.detector is None
    assert ctx.sizes == tuple(env.state_sizes) == (25, 25)
    assert ctx.n_actions == env.n_actions[1] == 5
    with pytest.raises(ValueError, match="needs the agent's focus"):
        ctx.need_focus()
    focus = OneLeapFocus(1, ctx.sizes)
    assert attrs.evolve(ctx, focus=focus).need_focus() is focus
    with pytest.raises(attrs.exceptions.FrozenInstanceError):
        ctx.agent = 0  # type: ignore[misc]


def test_default_from_context_of_each_interface() -> None:
    env = world("b")
    ctx = BuildContext(env, 1, "lazy")
    focus = SingleAgentFocus.from_context(ctx)
    assert isinstance(focus, SingleAgentFocus) and focus.agent == 1 and focus.sizes == (25, 25)
    det = DeltaQDetector.from_context(attrs.evolve(ctx, focus=focus), w=64, sigma=8)
    assert (det.w, det.sigma) == (64, 8)
    ctx = attrs.evolve(ctx, focus=focus, detector=det)
    learner = QLambda.from_context(ctx, alpha=0.2)
    assert (learner.n_keys, learner.n_actions, learner.alpha) == (25, 5, 0.2)
    assert isinstance(learner.table, LazyTable)
    assert not learner.record_by_state and not learner.count_visits
    exploration = EpsilonGreedy.from_context(ctx, epsilon0=0.1)
    assert exploration.epsilon0 == 0.1 == exploration.epsilon
    assert StateFocus.from_context.__func__ is ComponentFocus.from_context.__func__  # type: ignore[attr-defined]


def test_qlambda_records_per_state_statistics_when_its_detector_reads_them() -> None:
    ctx = BuildContext(world("b"), 0)
    focus = RegionFocus(0, ctx.sizes)
    for localise in (True, False):
        det = PerStateDeltaQDetector(localise=localise)
        assert det.wants_state_stats is localise
        learner = QLambda.from_context(attrs.evolve(ctx, focus=focus, detector=det))
        assert learner.record_by_state is localise
        assert (learner.state_of_key is not None) is localise
        if localise:
            assert [learner.state_of_key(k) for k in range(focus.n_keys)] == [  # type: ignore[operator]
                focus.local_state(k) for k in range(focus.n_keys)
            ]
    assert not ConvergenceDetector.wants_state_stats
    assert not DeltaQDetector().wants_state_stats and not NeverDetector().wants_state_stats


def test_qlambda_counts_visits_for_a_contracting_focus() -> None:
    ctx = BuildContext(world("b"), 0)
    focus = ContractingFocus.from_context(ctx, min_visits=3)
    assert type(focus.inner) is OneLeapFocus and focus.min_visits == 3
    learner = QLambda.from_context(attrs.evolve(ctx, focus=focus, detector=DeltaQDetector()))
    assert learner.count_visits
    assert isinstance(learner.table, DenseTable)


def test_contracting_focus_wraps_the_named_inner_focus() -> None:
    ctx = BuildContext(world("b"), 1)
    for inner in (OneLeapFocus, "asf.strategies.paper:OneLeapFocus", AgentwiseFocus):
        focus = ContractingFocus.from_context(ctx, inner=inner, min_visits=7, every=2)
        assert focus.contracts
        assert focus.n_keys == 25
        want = inner if isinstance(inner, type) else OneLeapFocus
        assert type(focus.inner) is want and focus.inner.agent == 1
        assert (focus.min_visits, focus.min_children, focus.every) == (7, 2, 2)
    with pytest.raises((ValueError, TypeError), match="min_visits"):
        ContractingFocus.from_context(ctx, min_visits=0)


def test_region_focus_reads_the_grid_from_its_context() -> None:
    env = world("b")
    ctx = BuildContext(env, 0)

    def table(f: Any) -> list[Any]:
        return [sorted(f(s)) for s in range(25)]

    for radius in (1, 2):
        built = RegionFocus.from_context(ctx, radius=radius).neighbours
        assert table(built) == table(grid_neighbours(env, radius, agent=0))
    assert table(RegionFocus.from_context(ctx).neighbours) == table(
        grid_neighbours(env, 1, agent=0)
    )
    assert table(grid_neighbours(env, 1, agent=0)) != table(grid_neighbours(env, 2, agent=0))
    assert RegionFocus.from_context(ctx, radius=0).neighbours is None
    with pytest.raises(ValueError, match="radius must be an integer >= 0"):
        RegionFocus.from_context(ctx, radius=-1)
    with pytest.raises(TypeError, match="radius must be an integer"):
        RegionFocus.from_context(ctx, radius=1.5)


class _NoGrid(MultiAgentEnv):
    """A minimal non-grid environment: two agents, 4 states each (never stepped here)."""

    n_agents = 2
    n_actions = (2, 2)
    state_sizes = (4, 4)

    def reset(self, rng: Any = None) -> tuple[int, ...]:  # pragma: no cover - not run
        raise NotImplementedError

    def step(self, actions: Any) -> Any:  # pragma: no cover - not run
        raise NotImplementedError

    def finished(self) -> Sequence[bool]:  # pragma: no cover - not run
        raise NotImplementedError


def test_region_focus_off_the_grid_has_no_neighbourhood() -> None:
    focus = RegionFocus.from_context(BuildContext(_NoGrid(), 1), radius=3)
    assert focus.neighbours is None and focus.sizes == (4, 4)


@given(
    alpha=st.floats(0.0, 1.0, exclude_min=True),
    gamma=st.floats(0.0, 1.0),
    lam=st.floats(0.0, 1.0),
    cutoff=st.floats(0.0, 1.0, exclude_max=True),
)
def test_qlambda_from_context_takes_any_valid_rates(
    alpha: float, gamma: float, lam: float, cutoff: float
) -> None:
    ctx = BuildContext(world("b"), 0)
    ctx = attrs.evolve(ctx, focus=SingleAgentFocus(0, ctx.sizes))
    q = QLambda.from_context(ctx, alpha=alpha, gamma=gamma, lam=lam, trace_cutoff=cutoff)
    assert (q.alpha, q.gamma, q.lam, q.trace_cutoff) == (alpha, gamma, lam, cutoff)


@given(bad=st.floats(allow_nan=True).filter(lambda x: math.isnan(x) or not 0 < x <= 1))
def test_qlambda_from_context_names_a_bad_alpha(bad: float) -> None:
    ctx = BuildContext(world("b"), 0)
    ctx = attrs.evolve(ctx, focus=SingleAgentFocus(0, ctx.sizes))
    with pytest.raises(ValueError, match="alpha must be"):
        QLambda.from_context(ctx, alpha=bad)


def test_the_cq_detector_declares_its_parameters_and_gets_the_focus_states() -> None:
    from asf.detectors import CQDetector
    from asf.envs import paper_world
    from asf.experiments import Component, Method
    from asf.strategies import AgentwiseFocus

    names = [p.name for p in parameters(CQDetector)]
    assert names == ["window", "significance", "reference_samples", "min_reference"]
    with pytest.raises(ValueError, match="focus and the detector both expose a parameter 'window'"):
        Method("cq-like", focus=AgentwiseFocus, detector=CQDetector)
    method = Method(
        "cq-like",
        focus=AgentwiseFocus,
        detector=Component(CQDetector, rename={"window": "cq_window", "significance": "cq_level"}),
    )
    agents = method.make_agents(paper_world("b"), {"cq_window": 8, "cq_level": 0.01})
    det = agents[1].detector
    assert isinstance(det, CQDetector) and (det.window, det.significance) == (8, 0.01)
    assert det.state_of_key is not None
    assert det.state_of_key(agents[1].focus.key((3, 7))) == 7
