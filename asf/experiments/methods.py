"""Methods: named recipes of an agent's focus, detector, learner and exploration.

A :class:`Method` says which component class each agent gets in each of the four roles, which
of the components' declared parameters (:mod:`asf.components`) it fixes, which it exposes and
under what names, and with which defaults. Methods live in one open registry:

* the built-in methods (``single``, ``full``, ``asf``, ``region``, ``agentwise``,
  ``region-agentwise``, ``asf-contract``, ``asf-oscillation``, ``cq``) are registered below with
  :func:`register_method`, the same public call a user has;
* a package's methods appear by themselves through the entry-point group ``asf.methods``
  (each entry point names a :class:`Method`);
* ``"package.module:name"`` names a :class:`Method` object anywhere importable, without
  registering or installing anything (the current folder is searched too, as ``python -m``
  does).

:func:`get_method` resolves a name in that order; :func:`available_methods` lists them all.

Examples
--------
>>> from asf.experiments import get_method
>>> m = get_method("region")
>>> [p.name for p in m.parameters()][:5]
['radius', 'unlocalised', 'grow', 'region_w', 'region_sigma']
>>> from asf.envs import paper_world
>>> [a.learner.table.n_entries for a in make_agents(paper_world("c"), "full")]
[6480, 6480]
"""

from __future__ import annotations

import importlib
import logging
import os
import re
import sys
import types
import typing
from collections.abc import Iterable, Mapping
from typing import Any

import attrs

from asf.agent import Agent
from asf.components import BuildContext, Parameter, parameters, params_class
from asf.detectors.cq_solo import SoloCQDetector
from asf.detectors.delta_q import DeltaQDetector
from asf.detectors.never import NeverDetector
from asf.detectors.per_state import PerStateDeltaQDetector
from asf.envs.base import MultiAgentEnv
from asf.exploration import EpsilonGreedy
from asf.learners.qlambda import QLambda
from asf.strategies.agentwise import AgentwiseFocus
from asf.strategies.contraction import ContractingFocus
from asf.strategies.paper import FullStateFocus, OneLeapFocus, SingleAgentFocus
from asf.strategies.region import RegionFocus

__all__ = [
    "ENTRY_POINT_GROUP",
    "ROLES",
    "Component",
    "Method",
    "MethodParameter",
    "available_methods",
    "class_path",
    "get_method",
    "import_object",
    "make_agents",
    "register_method",
]

#: The entry-point group through which installed packages provide methods.
ENTRY_POINT_GROUP = "asf.methods"
#: The four roles of an agent's components, in the order they are built.
ROLES = ("focus", "detector", "learner", "exploration")


def class_path(obj: Any) -> str:
    """``"module:QualName"`` of a class or function (how results files name components)."""
    return f"{obj.__module__}:{obj.__qualname__}"


def import_object(path: str) -> Any:
    """The object named ``"package.module:attribute"`` (attributes may be dotted).

    The module is imported as usual; if it is not found, the current working folder is tried
    as well (so ``examples.mine:method`` works from a project's root without installing it).

    Raises
    ------
    ValueError
        If ``path`` is not of the form ``module:attribute``, the module cannot be imported, or
        it has no such attribute; the message says which.
    """
    if not isinstance(path, str) or path.count(":") != 1:
        raise ValueError(f"expected 'package.module:name', got {path!r}")
    module_name, _, attr = path.partition(":")
    if not module_name or not attr:
        raise ValueError(f"expected 'package.module:name', got {path!r}")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        cwd = os.getcwd()
        top = module_name.split(".")[0]
        if exc.name not in (top, module_name) or cwd in sys.path:
            raise ValueError(f"cannot import {module_name!r} (from {path!r}): {exc}") from None
        sys.path.insert(0, cwd)
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc2:
            raise ValueError(
                f"cannot import {module_name!r} (from {path!r}): {exc2}; looked in sys.path and "
                f"in the current folder {cwd}"
            ) from None
    except ImportError as exc:
        raise ValueError(f"cannot import {module_name!r} (from {path!r}): {exc}") from None
    obj: Any = module
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ValueError(f"module {module_name!r} has no attribute {attr!r}") from None
    return obj


def _mapping(value: Mapping[str, Any] | None) -> dict[str, Any]:
    return dict(value) if value else {}


@attrs.frozen
class Component:
    """One role of a method: a component class and what the method does with its parameters.

    Parameters
    ----------
    cls : type
        The component class; built per agent with ``cls.from_context(ctx, **params)``.
    fixed : mapping, optional
        Parameter (or ``from_context`` keyword) values the method sets and does not expose.
    defaults : mapping, optional
        The method's own defaults for exposed parameters (the class's defaults otherwise).
    rename : mapping, optional
        ``parameter -> option name``: the name under which the method exposes a parameter
        (two components of one method cannot expose the same name).
    """

    cls: type
    fixed: dict[str, Any] = attrs.field(factory=dict, converter=_mapping)
    defaults: dict[str, Any] = attrs.field(factory=dict, converter=_mapping)
    rename: dict[str, str] = attrs.field(factory=dict, converter=_mapping)

    def __attrs_post_init__(self) -> None:
        if not isinstance(self.cls, type) or not hasattr(self.cls, "from_context"):
            raise TypeError(
                f"a component must be a class with a from_context classmethod (a subclass of "
                f"StateFocus, ConvergenceDetector, TabularLearner or EpsilonGreedy), got "
                f"{self.cls!r}"
            )
        names = {p.name for p in parameters(self.cls)}
        for what, keys in (("defaults", self.defaults), ("rename", self.rename)):
            unknown = sorted(set(keys) - names)
            if unknown:
                raise ValueError(
                    f"{what} of {self.cls.__name__} name {', '.join(unknown)}, which it does "
                    f"not declare; its parameters: {', '.join(sorted(names)) or 'none'}"
                )
        both = sorted(set(self.fixed) & set(self.defaults))
        if both:
            raise ValueError(f"{', '.join(both)} cannot be both fixed and given a default")

    def exposed(self) -> list[tuple[str, Parameter, Any]]:
        """``(option name, parameter, default)`` of every parameter the method exposes."""
        return [
            (self.rename.get(p.name, p.name), p, self.defaults.get(p.name, p.default))
            for p in parameters(self.cls)
            if p.name not in self.fixed
        ]


def _component(value: Component | type) -> Component:
    return value if isinstance(value, Component) else Component(value)


@attrs.frozen
class MethodParameter:
    """A parameter as a method exposes it.

    Attributes
    ----------
    name : str
        The option name (``asf run --NAME``, the key in experiment files and results).
    role : str
        One of :data:`ROLES`.
    parameter : Parameter
        The component's declaration (its field name, type, help, choices).
    default : Any
        The method's default.
    """

    name: str
    role: str
    parameter: Parameter
    default: Any

    @property
    def help(self) -> str:
        return self.parameter.help

    @property
    def type(self) -> Any:
        return self.parameter.type


def _optional(hint: Any) -> bool:
    origin = typing.get_origin(hint)
    return origin in (typing.Union, types.UnionType) and type(None) in typing.get_args(hint)


@attrs.frozen
class Method:
    """A named recipe for the agents of a run.

    Parameters
    ----------
    name : str
        The method's name (``asf run --method NAME``).
    focus, detector : Component or type
        The components of those roles (a bare class is ``Component(cls)``).
    learner : Component or type, default QLambda
    exploration : Component or type, default EpsilonGreedy
    description : str
        One line: what the method is.

    Examples
    --------
    >>> from asf import NeverDetector, SingleAgentFocus
    >>> m = Method("mine", focus=SingleAgentFocus, detector=NeverDetector,
    ...            learner=Component(QLambda, defaults={"alpha": 0.1}))
    >>> m.resolve({"gamma": 0.9})["alpha"], m.resolve({"gamma": 0.9})["gamma"]
    (0.1, 0.9)
    """

    name: str = attrs.field()
    focus: Component = attrs.field(converter=_component)
    detector: Component = attrs.field(converter=_component)
    learner: Component = attrs.field(factory=lambda: Component(QLambda), converter=_component)
    exploration: Component = attrs.field(
        factory=lambda: Component(EpsilonGreedy), converter=_component
    )
    description: str = ""

    @name.validator
    def _check_name(self, _attr: Any, value: Any) -> None:
        if not isinstance(value, str) or not value or value.split() != [value]:
            raise ValueError(f"a method name must be a non-empty word, got {value!r}")

    def __attrs_post_init__(self) -> None:
        seen: dict[str, str] = {}
        for mp in self.parameters():
            if mp.name in seen:
                raise ValueError(
                    f"method {self.name!r}: the {seen[mp.name]} and the {mp.role} both expose a "
                    f"parameter {mp.name!r}; rename one (Component(..., rename={{...}}))"
                )
            seen[mp.name] = mp.role

    def components(self) -> dict[str, Component]:
        """``role -> Component`` in build order."""
        return {role: getattr(self, role) for role in ROLES}

    def parameters(self) -> list[MethodParameter]:
        """Every parameter the method exposes, by role in build order."""
        return [
            MethodParameter(name, role, p, default)
            for role, comp in self.components().items()
            for name, p, default in comp.exposed()
        ]

    def resolve(self, values: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Every exposed parameter's value: ``values`` over the method's defaults.

        The string ``"none"`` stands for ``None`` where a parameter allows ``None`` (experiment
        files cannot hold ``None``).

        Raises
        ------
        ValueError
            If ``values`` names a parameter the method does not expose; the message lists the
            method's parameters. (Values themselves are checked by the components'
            validators when agents are built.)
        """
        values = dict(values or {})
        params = self.parameters()
        names = [mp.name for mp in params]
        unknown = [k for k in values if k not in names]
        if unknown:
            raise ValueError(
                f"method {self.name!r} has no parameter {', '.join(map(repr, unknown))}; its "
                f"parameters: {', '.join(names) or 'none'}"
            )
        out = {}
        for mp in params:
            v = values.get(mp.name, mp.default)
            if isinstance(v, str) and v.lower() == "none" and _optional(mp.type):
                v = None
            out[mp.name] = v
        return out

    def component_params(
        self, values: Mapping[str, Any] | None = None
    ) -> dict[str, dict[str, Any]]:
        """``role -> {keyword: value}``: what each component's ``from_context`` receives."""
        resolved = self.resolve(values)
        out: dict[str, dict[str, Any]] = {}
        for role, comp in self.components().items():
            kw = dict(comp.fixed)
            for name, p, _default in comp.exposed():
                kw[p.name] = resolved[name]
            out[role] = kw
        return out

    def describe(self, values: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The resolved composition as plain data (what results files record)."""
        params = self.component_params(values)
        return {
            "name": self.name,
            "description": self.description,
            "components": {
                role: {
                    "class": class_path(comp.cls),
                    "params": {k: _plain(v) for k, v in params[role].items()},
                }
                for role, comp in self.components().items()
            },
        }

    def make_agents(
        self,
        env: MultiAgentEnv,
        values: Mapping[str, Any] | None = None,
        *,
        storage: str = "dense",
    ) -> list[Agent]:
        """One agent per agent of ``env``, each built from this recipe.

        Components are built in the order focus, detector, learner, exploration, each with
        ``cls.from_context(ctx, **params)`` (:class:`~asf.components.BuildContext`).
        A component that declares its parameters in a nested ``Params`` class (the foci) has
        them checked by that class's validators first. A validator names the component's own
        field; where the method exposes that field under another name
        (``Component(rename=...)``), the error names the option instead.
        """
        params = self.component_params(values)
        for role, comp in self.components().items():
            params[role] = _validated(comp, params[role])
        agents = []
        for i in range(env.n_agents):
            ctx = BuildContext(env, i, storage)
            focus = _build(self.focus, ctx, params["focus"])
            ctx = attrs.evolve(ctx, focus=focus)
            detector = _build(self.detector, ctx, params["detector"])
            ctx = attrs.evolve(ctx, detector=detector)
            learner = _build(self.learner, ctx, params["learner"])
            exploration = _build(self.exploration, ctx, params["exploration"])
            agents.append(Agent(i, learner, focus, detector, exploration))
        return agents


def _validated(comp: Component, params: dict[str, Any]) -> dict[str, Any]:
    """``params`` checked (and converted) by ``comp.cls``'s nested ``Params`` class, if any.

    An attrs component validates its own fields when built; a focus is not an attrs class, so
    the validators it declares in ``Params`` would otherwise never run.
    """
    owner = params_class(comp.cls)
    if owner is None or owner is comp.cls:
        return params
    declared = {p.name for p in parameters(comp.cls)}
    given = {k: v for k, v in params.items() if k in declared}
    try:
        checked = owner(**given)
    except (ValueError, TypeError) as exc:
        renamed = _renamed_error(exc, comp.rename, params)
        if renamed is None:
            raise
        raise renamed from exc
    return {**params, **{k: getattr(checked, k) for k in given}}


def _build(comp: Component, ctx: BuildContext, params: dict[str, Any]) -> Any:
    """``comp.cls.from_context(ctx, **params)``, its errors naming the method's option names."""
    try:
        return comp.cls.from_context(ctx, **params)  # type: ignore[attr-defined]
    except (ValueError, TypeError) as exc:
        renamed = _renamed_error(exc, comp.rename, params)
        if renamed is None:
            raise
        raise renamed from exc


def _renamed_error(
    exc: Exception, rename: Mapping[str, str], params: Mapping[str, Any]
) -> Exception | None:
    """``exc`` with every whole-word field name of ``rename`` replaced by its option name, or
    ``None`` if nothing is renamed (or the exception cannot be rebuilt from a message).

    The ``repr`` of the string values given (``got 'w'``) is left as it is.
    """
    if not rename:
        return None
    text = str(exc)
    values = sorted({repr(v) for v in params.values() if isinstance(v, str)}, key=len, reverse=True)
    held = {f"\x00{i}\x00": r for i, r in enumerate(values)}
    for token, r in held.items():
        text = text.replace(r, token)
    names = sorted(rename, key=len, reverse=True)
    pattern = re.compile(r"(?<![\w.])(" + "|".join(map(re.escape, names)) + r")(?!\w)")
    new = pattern.sub(lambda m: rename[m.group(1)], text)
    for token, r in held.items():
        new = new.replace(token, r)
    if new == str(exc):
        return None
    try:
        return type(exc)(new)
    except Exception:  # an exception class that is not built from a message: keep the original
        return None


def _plain(value: Any) -> Any:
    if isinstance(value, type) or isinstance(value, types.FunctionType):
        return class_path(value)
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


# --- the registry ------------------------------------------------------------------------------

_REGISTRY: dict[str, tuple[Method, str]] = {}
_ENTRY_POINTS_LOADED = False


def register_method(method: Method, *, source: str | None = None, replace: bool = False) -> Method:
    """Add ``method`` to the registry under ``method.name``; return it.

    Parameters
    ----------
    method : Method
    source : str, optional
        Where it comes from, for listings (default: the calling module's name).
    replace : bool, default False
        Allow replacing a method of the same name.

    Raises
    ------
    ValueError
        If the name is taken (and ``replace`` is false) or contains ``:`` (reserved for
        ``module:name`` paths).
    """
    if not isinstance(method, Method):
        raise TypeError(f"register_method takes a Method, got {type(method).__name__}")
    if ":" in method.name:
        raise ValueError(f"method names cannot contain ':', got {method.name!r}")
    if method.name in _REGISTRY and not replace:
        raise ValueError(
            f"a method named {method.name!r} is registered already (from "
            f"{_REGISTRY[method.name][1]}); pass replace=True to replace it"
        )
    if source is None:
        frame = sys._getframe(1)
        source = str(frame.f_globals.get("__name__", "?"))
    _REGISTRY[method.name] = (method, source)
    return method


def _load_entry_points() -> None:
    global _ENTRY_POINTS_LOADED
    if _ENTRY_POINTS_LOADED:
        return
    _ENTRY_POINTS_LOADED = True
    log = logging.getLogger("asf")
    import importlib.metadata  # here, not at import: it costs ~20 ms and is rarely needed

    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in _REGISTRY:
            log.warning(
                "method %r of entry point %s ignored: a method of that name is registered "
                "already (from %s)",
                ep.name,
                ep.value,
                _REGISTRY[ep.name][1],
            )
            continue
        # a broken plugin must not break asf: it is logged and left out
        try:
            obj = ep.load()
        except Exception as exc:
            log.warning("cannot load method %r (%s): %s", ep.name, ep.value, exc)
            continue
        if not isinstance(obj, Method):
            log.warning(
                "method %r of entry point %s ignored: it is a %s, not an asf.experiments.Method",
                ep.name,
                ep.value,
                type(obj).__name__,
            )
            continue
        try:
            if ":" in ep.name:
                raise ValueError(f"method names cannot contain ':', got {ep.name!r}")
            if obj.name != ep.name:
                obj = attrs.evolve(obj, name=ep.name)
        except ValueError as exc:
            log.warning("method %r of entry point %s ignored: %s", ep.name, ep.value, exc)
            continue
        _REGISTRY[ep.name] = (obj, f"entry point {ep.value}")


def available_methods() -> dict[str, tuple[Method, str]]:
    """``name -> (Method, source)`` of every registered method, entry points included."""
    _load_entry_points()
    return dict(_REGISTRY)


def get_method(name: str | Method) -> Method:
    """The method called ``name``: registered, from an entry point, or ``"module:attr"``.

    Raises
    ------
    ValueError
        If there is no such method; the message lists the registered ones.
    """
    if isinstance(name, Method):
        return name
    if not isinstance(name, str):
        raise TypeError(f"a method is a name or a Method, got {type(name).__name__}")
    if name in _REGISTRY:
        return _REGISTRY[name][0]
    if ":" in name:
        obj = import_object(name)
        if isinstance(obj, Method):
            return obj
        raise ValueError(f"{name!r} is a {type(obj).__name__}, not an asf.experiments.Method")
    _load_entry_points()
    if name in _REGISTRY:
        return _REGISTRY[name][0]
    raise ValueError(
        f"unknown method {name!r}; allowed: {', '.join(_REGISTRY)}, or 'package.module:name' "
        "of a Method"
    )


def method_parameter_names() -> set[str]:
    """The option names of every registered method (to tell 'not for this method' apart)."""
    return {mp.name for m, _src in available_methods().values() for mp in m.parameters()}


def make_agents(
    env: MultiAgentEnv,
    method: str | Method,
    params: Mapping[str, Any] | None = None,
    *,
    storage: str = "dense",
) -> list[Agent]:
    """Build one agent per agent of ``env`` for a method.

    Parameters
    ----------
    env : MultiAgentEnv
    method : str or Method
        A registered name (:func:`available_methods`), ``"package.module:name"``, or a
        :class:`Method`.
    params : mapping, optional
        Values of the method's parameters (``Method.parameters``); the rest take the method's
        defaults, which for the built-ins are the paper's (section 4.1).
    storage : {"dense", "lazy"}
        Q-table backend.

    Examples
    --------
    >>> from asf.envs import paper_world
    >>> agents = make_agents(paper_world("b"), "asf", {"w": 128})
    >>> agents[0].detector.w, agents[0].learner.alpha
    (128, 0.3)
    """
    return get_method(method).make_agents(env, params, storage=storage)


# --- the built-in methods ----------------------------------------------------------------------

_DETECTOR = Component(DeltaQDetector, rename={"variant": "detector"})
_PER_STATE = Component(
    PerStateDeltaQDetector,
    fixed={"localise": True},
    rename={"w": "region_w", "sigma": "region_sigma"},
)


def _builtin(methods: Iterable[Method]) -> None:
    for m in methods:
        register_method(m, source="asf (built-in)")


_builtin(
    [
        Method(
            "single",
            focus=SingleAgentFocus,
            detector=NeverDetector,
            description="single-agent Q(λ): own state only, never expands",
        ),
        Method(
            "full",
            focus=FullStateFocus,
            detector=NeverDetector,
            description="full-state Q(λ): the complete joint state from the start",
        ),
        Method(
            "asf",
            focus=OneLeapFocus,
            detector=_DETECTOR,
            description="ASF-Q: own state, one-leap expansion to the full state on the ΔQ "
            "detector's verdict",
        ),
        Method(
            "region",
            focus=RegionFocus,
            detector=_PER_STATE,
            description="region-limited ASF: the other agents' state added only around the "
            "local states where the per-state ΔQ analysis fails (RegionFocus + "
            "PerStateDeltaQDetector)",
        ),
        Method(
            "agentwise",
            focus=AgentwiseFocus,
            detector=_DETECTOR,
            description="per-agent ASF: one other agent at a time, the most relevant one, on "
            "each ΔQ verdict (AgentwiseFocus)",
        ),
        Method(
            "region-agentwise",
            focus=Component(AgentwiseFocus),
            detector=_PER_STATE,
            description="per-state agent sets: the most relevant other agent, added only where "
            "the per-state ΔQ analysis fails",
        ),
        Method(
            "asf-contract",
            focus=Component(
                ContractingFocus,
                fixed={"inner": OneLeapFocus},
                rename={"min_visits": "contract_min_visits"},
            ),
            detector=_DETECTOR,
            description="ASF-Q with contraction: one leap, and between trials the local states "
            "whose keys all agree on the greedy action return to the own state "
            "(ContractingFocus)",
        ),
        Method(
            "asf-oscillation",
            focus=OneLeapFocus,
            detector=Component(
                PerStateDeltaQDetector, fixed={"localise": False}, defaults={"w": 512}
            ),
            description="one leap driven by the ΔQ analysis with the oscillation condition "
            "over all updates (PerStateDeltaQDetector(localise=False)); works across world "
            "sizes with w = 512",
        ),
        Method(
            "cq",
            focus=Component(
                RegionFocus, fixed={"radius": 0, "unlocalised": "decline", "grow": True}
            ),
            detector=Component(
                SoloCQDetector,
                fixed={"reference_samples": 16},
                defaults={"window": 20, "significance": 0.01},
                rename={"window": "cq_window", "significance": "cq_significance"},
            ),
            learner=Component(QLambda, defaults={"alpha": 0.1, "gamma": 1.0, "lam": 0.0}),
            exploration=Component(
                EpsilonGreedy, defaults={"epsilon0": 0.1, "schedule": "constant"}
            ),
            description="CQ-learning in asf: each agent first learns alone and records its "
            "rewards; a local state is augmented with the other agents' state where a t-test "
            "finds a (state, action)'s recent rewards differ from the solo ones "
            "(RegionFocus(radius=0) + SoloCQDetector; CQ's α, γ, λ=0, constant ε as defaults)",
        ),
    ]
)
