"""Parameters that components declare, and what a component is built from.

A *component* is one of the four parts of an agent: a focus (:class:`~asf.strategies.StateFocus`),
a convergence detector (:class:`~asf.detectors.ConvergenceDetector`), a learner
(:class:`~asf.learners.TabularLearner`) and an exploration rule
(:class:`~asf.exploration.EpsilonGreedy`). Each declares its own *parameters* once, as attrs
fields made with :func:`param` — with a default, a validator and a line of help — in its own
module:

* an attrs component marks its parameter fields with :func:`param` (fields made with plain
  ``attrs.field`` are wiring, e.g. a learner's number of keys, and are not parameters);
* a component that is not an attrs class (the foci take the agent and the state sizes) declares
  a nested attrs class ``Params`` whose fields are its parameters.

:func:`parameters` lists them; the experiment layer (methods, the command line, results files)
is built from that listing alone, so a user's component gets options, validation and records
through the same path as the built-ins.

Each component is built per agent by its classmethod ``from_context(ctx, **params)``, given a
:class:`BuildContext`: the environment, the agent's index, the run's storage and the components
built before it (focus first, then detector, then learner, then exploration). The interfaces
provide defaults that fit most subclasses; override ``from_context`` when a component needs more
from its context (a grid-aware focus reads ``ctx.env``).

Examples
--------
>>> import attrs
>>> from asf.components import param, parameters
>>> @attrs.define
... class MyDetector:
...     window: int = param(64, help="samples per window")
...     record: bool = attrs.field(default=False)    # not a parameter
>>> [(p.name, p.default, p.help) for p in parameters(MyDetector)]
[('window', 64, 'samples per window')]
"""

from __future__ import annotations

import typing
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import attrs

if TYPE_CHECKING:  # pragma: no cover - typing only; these modules import this one's users
    from asf.detectors.base import ConvergenceDetector
    from asf.envs.base import MultiAgentEnv
    from asf.strategies.base import StateFocus

__all__ = ["PARAM_KEY", "BuildContext", "Parameter", "param", "parameters", "params_class"]

#: Key of the attrs field metadata that marks a field as a parameter (its value is the help).
PARAM_KEY = "asf.param"
#: Key of the metadata that holds a parameter's allowed values.
CHOICES_KEY = "asf.choices"

_NOTHING: Any = attrs.NOTHING


def param(
    default: Any = _NOTHING,
    *,
    help: str,
    validator: Any = None,
    converter: Any = None,
    choices: Sequence[Any] | None = None,
    factory: Any = None,
    kw_only: bool = False,
) -> Any:
    """An attrs field that is a component parameter.

    Parameters
    ----------
    default : Any
        The default value (a parameter always has one, or a ``factory``).
    help : str
        One line that says what the parameter is and what values are allowed; shown by
        ``asf methods`` and ``asf run --method NAME --help``.
    validator, converter : callable, optional
        As for ``attrs.field``; validators should name the parameter in their messages.
    choices : sequence, optional
        The allowed values, when there are few (the command line offers them as choices).
    factory : callable, optional
        Instead of ``default``.
    kw_only : bool, default False

    Returns
    -------
    attrs field
    """
    if default is _NOTHING and factory is None:
        raise TypeError("a parameter needs a default (or a factory)")
    metadata: dict[str, Any] = {PARAM_KEY: help}
    if choices is not None:
        metadata[CHOICES_KEY] = tuple(choices)
    if factory is not None:
        return attrs.field(
            factory=factory,
            validator=validator,
            converter=converter,
            metadata=metadata,
            kw_only=kw_only,
        )
    return attrs.field(
        default=default,
        validator=validator,
        converter=converter,
        metadata=metadata,
        kw_only=kw_only,
    )


@attrs.frozen
class Parameter:
    """One declared parameter of a component.

    Attributes
    ----------
    name : str
        The field's name (the keyword the component's ``from_context`` takes).
    type : Any
        The field's type hint (``int``, ``float``, ``bool``, ``str``, a ``Literal``, ...).
    default : Any
        Its default value.
    help : str
        What it is and what is allowed.
    choices : tuple or None
        The allowed values, if declared.
    owner : type
        The class that declares it (the component, or its ``Params`` class).
    """

    name: str
    type: Any
    default: Any
    help: str
    choices: tuple[Any, ...] | None
    owner: type


def params_class(component: type) -> type | None:
    """The attrs class whose marked fields are ``component``'s parameters, or ``None``.

    ``component.Params`` if the class defines one, else ``component`` itself if it is an attrs
    class.
    """
    nested = component.__dict__.get("Params")
    if nested is None:
        for base in component.__mro__[1:]:
            if "Params" in base.__dict__:
                nested = base.__dict__["Params"]
                break
    if isinstance(nested, type) and attrs.has(nested):
        return nested
    if attrs.has(component):
        return component
    return None


_CACHE: dict[type, tuple[Parameter, ...]] = {}


def parameters(component: type) -> tuple[Parameter, ...]:
    """The parameters ``component`` declares, in field order.

    Parameters
    ----------
    component : type
        A component class.

    Returns
    -------
    tuple of Parameter
        Empty if it declares none.
    """
    hit = _CACHE.get(component)
    if hit is not None:
        return hit
    owner = params_class(component)
    out: list[Parameter] = []
    if owner is not None:
        try:
            hints = typing.get_type_hints(owner)
        except Exception:  # pragma: no cover - unresolvable annotations: fall back to defaults
            hints = {}
        for f in attrs.fields(owner):
            if PARAM_KEY not in f.metadata or not f.init:
                continue
            if isinstance(f.default, attrs.Factory):  # type: ignore[arg-type]
                default = f.default.factory()
            else:
                default = f.default
            hint = hints.get(f.name, f.type if f.type is not None else type(default))
            out.append(
                Parameter(
                    f.name,
                    hint,
                    default,
                    str(f.metadata[PARAM_KEY]),
                    f.metadata.get(CHOICES_KEY),
                    owner,
                )
            )
    result = tuple(out)
    _CACHE[component] = result
    return result


def check_params(component: type, given: Mapping[str, Any]) -> None:
    """Raise ``ValueError`` if ``given`` names something ``component`` does not declare."""
    names = [p.name for p in parameters(component)]
    unknown = [k for k in given if k not in names]
    if unknown:
        allowed = ", ".join(names) if names else "none"
        raise ValueError(
            f"{component.__name__} has no parameter {', '.join(map(repr, unknown))}; "
            f"its parameters: {allowed}"
        )


@attrs.frozen
class BuildContext:
    """What a component of one agent is built from.

    Attributes
    ----------
    env : MultiAgentEnv
        The environment of the run.
    agent : int
        Index of the agent being built.
    storage : {"dense", "lazy"}
        The Q-table backend the run asked for.
    focus : StateFocus or None
        The agent's focus, once built (set for the detector, the learner and exploration).
    detector : ConvergenceDetector or None
        The agent's detector, once built (set for the learner and exploration).
    """

    env: MultiAgentEnv
    agent: int
    storage: str = "dense"
    focus: StateFocus | None = None
    detector: ConvergenceDetector | None = None

    @property
    def sizes(self) -> tuple[int, ...]:
        """The state sizes of the environment's joint state."""
        return tuple(self.env.state_sizes)

    @property
    def n_actions(self) -> int:
        """The number of actions of this agent."""
        return int(self.env.n_actions[self.agent])

    def need_focus(self) -> StateFocus:
        """The focus, which must have been built already."""
        if self.focus is None:
            raise ValueError("this component needs the agent's focus, which is built first")
        return self.focus
