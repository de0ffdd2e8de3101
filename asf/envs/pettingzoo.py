"""PettingZoo integration, both directions (optional: ``pip install 'asf-marl[pettingzoo]'``).

* :class:`ParallelEnvAdapter` wraps a PettingZoo ``ParallelEnv`` with discrete actions and
  discrete observations (or a user-given discretisation) into an asf
  :class:`~asf.envs.MultiAgentEnv`, so asf's learners can run in it.
* :class:`GridWorldParallelEnv` exposes any asf :class:`~asf.envs.GridWorld` (whatever its
  rules) as a PettingZoo ``ParallelEnv`` following PettingZoo's conventions: ``np.int64``
  observations in per-agent ``Discrete`` spaces, ``state()`` and ``state_space``, render modes
  ``ansi``, ``rgb_array`` and ``human``, seeding by ``reset(seed=...)``. :func:`parallel_env` and
  :func:`env` (its AEC version) are PettingZoo-style constructors. It passes
  ``pettingzoo.test.parallel_api_test``, ``api_test`` after ``parallel_to_aec`` and
  ``render_test``.

This module is the only part of asf that imports PettingZoo (and Gymnasium); ``import asf`` does
not import it. See docs/pettingzoo.md.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from asf.envs.base import MultiAgentEnv, StepResult
from asf.envs.gridworld import GridWorld, Layout

_INSTALL = "pip install 'asf-marl[pettingzoo]'"

try:
    import gymnasium
    import gymnasium.utils.seeding
    from gymnasium.spaces import Box, Discrete
    from pettingzoo import ParallelEnv  # type: ignore[import-untyped]
    from pettingzoo.utils.conversions import parallel_to_aec  # type: ignore[import-untyped]
except ImportError as exc:  # pragma: no cover - exercised in a test by hiding pettingzoo
    raise ImportError(
        f"asf.envs.pettingzoo needs PettingZoo and Gymnasium, which are not installed ({exc}); "
        f"install them with: {_INSTALL}"
    ) from exc

#: ``state_of(agent_name, observation) -> int``: an agent's local state from its observation.
StateOf = Callable[[Any, Any], int]


def _space_error(agent: Any, kind: str, space: object, hint: str) -> TypeError:
    return TypeError(
        f"agent {agent!r} has {kind} space {space!r}; ParallelEnvAdapter needs "
        f"gymnasium.spaces.Discrete {kind} spaces{hint}"
    )


class ParallelEnvAdapter(MultiAgentEnv):
    """A PettingZoo ``ParallelEnv`` as an asf :class:`~asf.envs.MultiAgentEnv`.

    Agent ``i`` is ``env.possible_agents[i]``. Its actions are those of its ``Discrete`` action
    space, numbered from 0 (asf action ``a`` is PettingZoo action ``space.start + a``). Its local
    state is its observation: the observation's index in its ``Discrete`` observation space, or
    ``state_of(agent, observation)`` if given. An agent that PettingZoo reports terminated or
    truncated is finished: the reward of that step is delivered, and ``arrived`` is ``True`` for it
    only if it was terminated (a truncation is no arrival). Finished agents keep their last state.

    Every :meth:`reset` seeds the PettingZoo environment with ``int(rng.integers(2**31))`` drawn
    from the generator it is given, so a run stays reproducible from its one generator.

    Parameters
    ----------
    env : pettingzoo.ParallelEnv
        The environment. Every possible agent must be present after ``reset``.
    state_of : callable, optional
        ``state_of(agent_name, observation) -> int`` in ``range(state_sizes[i])``. Needed when
        the observation spaces are not ``Discrete``.
    state_sizes : sequence of int or mapping of str to int, optional
        Number of local states of each agent, in ``possible_agents`` order or by name. Required
        with ``state_of`` and only allowed with it.

    Raises
    ------
    TypeError
        If an action space, or (without ``state_of``) an observation space, is not ``Discrete``;
        the message names the agent and the space.
    ValueError
        If ``state_of`` and ``state_sizes`` are not given together, ``state_sizes`` is malformed,
        or ``env`` has no possible agents.

    Examples
    --------
    >>> import numpy as np
    >>> env = ParallelEnvAdapter(GridWorldParallelEnv("0.a\\n1.b"))
    >>> env.n_agents, env.n_actions, env.state_sizes
    (2, (5, 5), (6, 6))
    >>> env.reset(np.random.default_rng(0))
    (0, 3)
    >>> env.step([0, 0])
    ((1, 4), [-1.0, -1.0], [False, False])
    """

    def __init__(
        self,
        env: Any,
        *,
        state_of: StateOf | None = None,
        state_sizes: Sequence[int] | Mapping[Any, int] | None = None,
    ) -> None:
        agents = list(getattr(env, "possible_agents", None) or ())
        if not agents:
            raise ValueError(
                f"env {env!r} has no possible_agents; ParallelEnvAdapter needs a PettingZoo "
                "ParallelEnv that lists its agents in possible_agents"
            )
        if (state_of is None) != (state_sizes is None):
            raise ValueError(
                "give state_of and state_sizes together (state_sizes: the number of local states "
                "state_of returns for each agent), or neither to use Discrete observations"
            )
        self.env = env
        self.agents: tuple[Any, ...] = tuple(agents)
        self.n_agents = len(agents)
        n_actions = []
        self._action_start: list[int] = []
        for name in agents:
            space = env.action_space(name)
            if not isinstance(space, Discrete):
                raise _space_error(name, "action", space, "")
            n_actions.append(int(space.n))
            self._action_start.append(int(space.start))
        self.n_actions = tuple(n_actions)
        self._state_of = state_of
        self._obs_start = [0] * self.n_agents
        if state_of is None:
            sizes = []
            for i, name in enumerate(agents):
                space = env.observation_space(name)
                if not isinstance(space, Discrete):
                    raise _space_error(
                        name,
                        "observation",
                        space,
                        ", or pass state_of(agent, observation) -> int and state_sizes",
                    )
                sizes.append(int(space.n))
                self._obs_start[i] = int(space.start)
            self.state_sizes = tuple(sizes)
        else:
            self.state_sizes = self._check_sizes(state_sizes, agents)
        self._index = {name: i for i, name in enumerate(agents)}
        self._states: list[int] = [0] * self.n_agents
        self._finished: list[bool] = [False] * self.n_agents

    @staticmethod
    def _check_sizes(
        sizes: Sequence[int] | Mapping[Any, int] | None, agents: list[Any]
    ) -> tuple[int, ...]:
        if isinstance(sizes, Mapping):
            missing = [a for a in agents if a not in sizes]
            if missing:
                raise ValueError(f"state_sizes has no entry for agent(s) {missing!r}")
            values = [sizes[a] for a in agents]
        else:
            values = list(sizes or ())
            if len(values) != len(agents):
                raise ValueError(
                    f"state_sizes must give one size per possible agent ({len(agents)}: "
                    f"{agents!r}), got {len(values)}"
                )
        for name, v in zip(agents, values, strict=True):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"state_sizes of agent {name!r} must be an int >= 1, got {v!r}")
        return tuple(int(v) for v in values)

    def _state(self, i: int, obs: Any) -> int:
        if self._state_of is None:
            s = int(obs) - self._obs_start[i]
        else:
            s = self._state_of(self.agents[i], obs)
        if not 0 <= s < self.state_sizes[i]:
            raise ValueError(
                f"local state of agent {self.agents[i]!r} must be in range({self.state_sizes[i]}), "
                f"got {s!r} from observation {obs!r}"
            )
        return s

    @property
    def finished(self) -> list[bool]:
        return list(self._finished)

    def reset(self, rng: np.random.Generator | None = None) -> tuple[int, ...]:
        """Reset the PettingZoo environment, seeded from ``rng`` (unseeded without it)."""
        seed = None if rng is None else int(rng.integers(2**31))
        obs, _infos = self.env.reset(seed=seed)
        missing = [name for name in self.agents if name not in obs]
        if missing:
            raise ValueError(
                f"after reset the environment gave no observation for agent(s) {missing!r}; "
                "ParallelEnvAdapter needs every possible agent present from the start"
            )
        self._states = [self._state(i, obs[name]) for i, name in enumerate(self.agents)]
        self._finished = [False] * self.n_agents
        return tuple(self._states)

    def step(self, actions: Sequence[int]) -> StepResult:
        """Step every unfinished agent; actions of finished agents are ignored."""
        n = self.n_agents
        if len(actions) != n:
            raise ValueError(f"expected {n} actions, got {len(actions)}")
        fin = self._finished
        rewards = [0.0] * n
        arrived = [False] * n
        if all(fin):
            return tuple(self._states), rewards, arrived
        agents = self.agents
        joint: dict[Any, int] = {}
        for i in range(n):
            if not fin[i]:
                a = actions[i]
                if not 0 <= a < self.n_actions[i]:
                    raise ValueError(
                        f"action of agent {agents[i]!r} must be in range({self.n_actions[i]}), "
                        f"got {a}"
                    )
                joint[agents[i]] = self._action_start[i] + int(a)
        obs, rew, term, trunc, _infos = self.env.step(joint)
        states = self._states
        for i in range(n):
            if fin[i]:
                continue
            name = agents[i]
            rewards[i] = float(rew.get(name, 0.0))
            terminated = bool(term.get(name, False))
            if name in obs:
                states[i] = self._state(i, obs[name])
            if terminated or trunc.get(name, False):
                fin[i] = True
                arrived[i] = terminated
            elif name not in obs:
                raise ValueError(
                    f"agent {name!r} got no observation but was neither terminated nor truncated"
                )
        return tuple(states), rewards, arrived


_RENDER_MODES = ("ansi", "rgb_array", "human")
#: Longest side, in pixels, an ``rgb_array`` frame aims at (cells shrink on large grids).
_MAX_FRAME_SIDE = 1024
_FREE = (236, 236, 236)
_OBSTACLE = (64, 64, 64)
_GRID_LINE = (190, 190, 190)
_WALL = (20, 20, 20)
#: Agent colours (agent ``i`` gets entry ``i % 10``); its goal is drawn in a pale tint of it.
_PALETTE = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
)


def _is_int(value: object) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, np.integer))


class GridWorldParallelEnv(ParallelEnv):  # type: ignore[misc]
    """An asf :class:`~asf.envs.GridWorld` as a PettingZoo ``ParallelEnv``.

    Any grid world works, whatever its rules: the spaces are read from the world
    (``n_actions``, ``state_sizes``), never assumed.

    * Agents are ``"agent_0"``, ``"agent_1"``, ... (``possible_agents``).
    * Agent ``i``'s action space is ``Discrete(world.n_actions[i])``; with the default rules
      ``Discrete(5)``, :data:`~asf.envs.ACTIONS` (east, south, west, north, stay).
    * Agent ``i`` observes its local state, component ``i`` of the grid world's joint state (with
      the default rules its own cell, ``row * width + column``), as an ``np.int64`` in its
      observation space ``Discrete(world.state_sizes[i])``.
    * :meth:`state` is the joint state, an ``np.int64`` array of shape ``(n_agents,)`` in
      :attr:`state_space`, a ``Box`` of integers from 0 to ``state_sizes[j] - 1``.
    * An agent is terminated at the step it finishes in the grid world (reaches its goal, with
      the default rules; it gets the goal reward). With ``max_cycles`` every agent still moving
      is truncated after that many steps. Rewards are the grid world's, as Python floats.

    The space objects are made once: ``observation_space(agent)`` and ``action_space(agent)``
    return the same object on every call.

    Parameters
    ----------
    world : str, Layout or GridWorld
        An ASCII layout, a parsed layout, or a grid world (used, not copied: its rules and reward
        settings apply; do not step it elsewhere meanwhile).
    max_cycles : int, optional
        Truncate after this many steps (default: never).
    render_mode : {"ansi", "rgb_array", "human"}, optional
        What :meth:`render` does: return the grid's ASCII picture (``"ansi"``), return an
        ``(H, W, 3)`` ``uint8`` picture (``"rgb_array"``), or print the ASCII picture to standard
        output and return ``None`` (``"human"``). Without one, :meth:`render` returns ``None``.

    Attributes
    ----------
    state_space : gymnasium.spaces.Box
        The joint state's space (see :meth:`state`).
    np_random : numpy.random.Generator or None
        The generator made by the last seeded :meth:`reset` (or, unseeded, by the first one;
        ``None`` before any); it is passed to the grid world's ``reset``.

    Raises
    ------
    ValueError
        For a bad ``max_cycles`` or ``render_mode`` (and, from :class:`~asf.envs.GridWorld`, a
        bad layout).

    Examples
    --------
    >>> env = GridWorldParallelEnv("0.a\\n1.b", render_mode="ansi")
    >>> obs, infos = env.reset(seed=0)
    >>> obs
    {'agent_0': np.int64(0), 'agent_1': np.int64(3)}
    >>> env.observation_space("agent_0"), env.action_space("agent_0"), env.state_space
    (Discrete(6), Discrete(5), Box(0, 5, (2,), int64))
    >>> obs, rewards, terminations, truncations, infos = env.step({"agent_0": 0, "agent_1": 0})
    >>> obs, rewards
    ({'agent_0': np.int64(1), 'agent_1': np.int64(4)}, {'agent_0': -1.0, 'agent_1': -1.0})
    >>> env.state()
    array([1, 4])
    >>> print(env.render())
    .0a
    .1b
    """

    metadata: dict[str, Any] = {  # noqa: RUF012 - PettingZoo's class attribute
        "name": "asf_gridworld_v0",
        "render_modes": list(_RENDER_MODES),
        "is_parallelizable": True,
        "render_fps": 4,
    }

    #: Side of a cell in ``rgb_array`` frames, in pixels; grids wider or taller than
    #: ``1024 // cell_pixels`` cells get smaller cells (at least one pixel).
    cell_pixels: int = 24

    def __init__(
        self,
        world: str | Layout | GridWorld,
        *,
        max_cycles: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.world = world if isinstance(world, GridWorld) else GridWorld(world)
        if max_cycles is not None and (not _is_int(max_cycles) or max_cycles < 1):
            raise ValueError(f"max_cycles must be an int >= 1 or None, got {max_cycles!r}")
        if render_mode is not None and render_mode not in _RENDER_MODES:
            raise ValueError(
                f"render_mode must be None or one of {', '.join(map(repr, _RENDER_MODES))}, "
                f"got {render_mode!r}"
            )
        self.max_cycles = max_cycles
        self.render_mode = render_mode
        n = self.world.n_agents
        sizes = tuple(int(s) for s in self.world.state_sizes)
        self.possible_agents: list[str] = [f"agent_{i}" for i in range(n)]
        self.agents: list[str] = []
        self._index = {name: i for i, name in enumerate(self.possible_agents)}
        self._observation_spaces = {
            name: Discrete(sizes[i]) for i, name in enumerate(self.possible_agents)
        }
        self._action_spaces = {
            name: Discrete(int(self.world.n_actions[i]))
            for i, name in enumerate(self.possible_agents)
        }
        self.state_space = Box(
            low=0, high=np.asarray(sizes, dtype=np.int64) - 1, shape=(len(sizes),), dtype=np.int64
        )
        self.np_random: np.random.Generator | None = None
        self.np_random_seed: int | None = None
        self._joint: tuple[int, ...] | None = None
        self._steps = 0

    def observation_space(self, agent: str) -> gymnasium.spaces.Space[Any]:
        """``Discrete(state_sizes[i])``: agent ``i``'s local state (the same object every call)."""
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Space[Any]:
        """``Discrete(n_actions[i])``: agent ``i``'s actions (the same object every call)."""
        return self._action_spaces[agent]

    def _observe(self, i: int) -> np.int64:
        joint = self._joint
        assert joint is not None
        value: np.int64 = np.int64(joint[i])
        return value

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.int64], dict[str, dict[str, Any]]]:
        """Put every agent on its start.

        With ``seed``, :attr:`np_random` becomes a new ``numpy.random.Generator`` seeded with it
        (``gymnasium.utils.seeding.np_random``) and agent ``i``'s action space is
        seeded with ``seed + i``; without it the previous generator goes on (a fresh, unseeded
        one at the first reset). The generator is passed to the grid world's ``reset``: the
        default rules are deterministic and draw nothing from it. ``options`` is ignored.
        """
        if seed is not None or self.np_random is None:
            self.np_random, self.np_random_seed = gymnasium.utils.seeding.np_random(seed)
        if seed is not None:
            for i, name in enumerate(self.possible_agents):
                self._action_spaces[name].seed(seed + i)
        self._joint = tuple(int(s) for s in self.world.reset(self.np_random))
        self.agents = list(self.possible_agents)
        self._steps = 0
        obs = {name: self._observe(i) for i, name in enumerate(self.agents)}
        return obs, {name: {} for name in self.agents}

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, np.int64],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Move every live agent at once. Every live agent needs an action; actions of agents
        that have finished are ignored."""
        if self._joint is None:
            raise RuntimeError("call reset() before step()")
        unknown = [a for a in actions if a not in self._index]
        if unknown:
            raise ValueError(f"unknown agent(s) {unknown!r}; agents are {self.possible_agents!r}")
        live = self.agents
        missing = [a for a in live if a not in actions]
        if missing:
            raise ValueError(f"no action for live agent(s) {missing!r}")
        joint = [0] * self.world.n_agents  # for finished agents: ignored by the grid world
        for name in live:
            joint[self._index[name]] = int(actions[name])
        states, rewards, _arrived = self.world.step(joint)
        self._joint = tuple(int(s) for s in states)
        finished = self.world.finished
        self._steps += 1
        cut = self.max_cycles is not None and self._steps >= self.max_cycles
        obs: dict[str, np.int64] = {}
        rew: dict[str, float] = {}
        term: dict[str, bool] = {}
        trunc: dict[str, bool] = {}
        infos: dict[str, dict[str, Any]] = {}
        for name in live:
            i = self._index[name]
            obs[name] = self._observe(i)
            rew[name] = float(rewards[i])
            term[name] = bool(finished[i])
            trunc[name] = cut and not term[name]
            infos[name] = {}
        self.agents = [name for name in live if not (term[name] or trunc[name])]
        return obs, rew, term, trunc, infos

    def render(self) -> str | np.ndarray[Any, np.dtype[np.uint8]] | None:
        """Render the current positions as ``render_mode`` says.

        ``"ansi"``: the grid world's ASCII picture (``.`` free, ``#`` obstacle, letters goals,
        digits agents). ``"rgb_array"``: an ``(H, W, 3)`` ``uint8`` array, :attr:`cell_pixels`
        pixels a cell: free cells light grey, obstacles dark grey, thin walls (a layout's
        ``walls``, if it has any) black lines between their two cells, agent ``i``'s goal a pale
        tint of its colour, agent ``i`` a disc of its colour. ``"human"``: prints the ASCII picture
        (and an empty line) to standard output and returns ``None``. No render mode: ``None``.
        """
        if self.render_mode == "ansi":
            return self.world.render()
        if self.render_mode == "rgb_array":
            return self._rgb_frame()
        if self.render_mode == "human":
            print(self.world.render(), end="\n\n")
        return None

    def _rgb_frame(self) -> np.ndarray[Any, np.dtype[np.uint8]]:
        lay = self.world.layout
        h, w = lay.height, lay.width
        px = max(1, min(int(self.cell_pixels), _MAX_FRAME_SIDE // max(h, w)))
        palette = np.asarray(_PALETTE, dtype=np.int64)
        cells = np.empty((h * w, 3), dtype=np.uint8)
        cells[:] = _FREE
        if lay.obstacles:
            cells[sorted(lay.obstacles)] = _OBSTACLE
        for i, goal in enumerate(lay.goals):
            cells[goal] = (palette[i % len(palette)] + 2 * 255) // 3
        image = np.repeat(np.repeat(cells.reshape(h, w, 3), px, axis=0), px, axis=1)
        grid = image.reshape(h, px, w, px, 3)  # a view: grid[r, :, c, :] is cell (r, c)
        if px >= 4:
            grid[:, -1, :, :] = _GRID_LINE
            grid[:, :, :, -1] = _GRID_LINE
        # Thin walls (a layout's ``walls``, pairs of adjacent cells), where the layout has them.
        t = max(1, px // 6)
        for a, b in sorted(getattr(lay, "walls", ())):
            (ra, ca), (rb, cb) = divmod(int(a), w), divmod(int(b), w)
            if ra == rb:  # side by side: a vertical line on their common edge
                x = max(ca, cb) * px
                image[ra * px : (ra + 1) * px, max(0, x - t) : x + t] = _WALL
            else:  # one above the other: a horizontal line
                y = max(ra, rb) * px
                image[max(0, y - t) : y + t, ca * px : (ca + 1) * px] = _WALL
        if px >= 3:
            yy, xx = np.mgrid[:px, :px]
            centre = (px - 2) / 2 if px >= 4 else (px - 1) / 2
            disc = (yy - centre) ** 2 + (xx - centre) ** 2 <= (0.36 * px) ** 2
        else:
            disc = np.ones((px, px), dtype=bool)
        for i, cell in enumerate(self.world.positions):
            r, c = divmod(int(cell), w)
            grid[r, :, c, :][disc] = palette[i % len(palette)]
        return image

    def close(self) -> None:
        """Nothing to release (no window is opened)."""

    def state(self) -> np.ndarray[Any, np.dtype[np.int64]]:
        """The joint state: every agent's local state, in ``possible_agents`` order.

        An ``np.int64`` array in :attr:`state_space`; with the default rules every agent's cell.

        Raises
        ------
        RuntimeError
            Before the first :meth:`reset`.
        """
        if self._joint is None:
            raise RuntimeError("call reset() before state()")
        return np.asarray(self._joint, dtype=np.int64)


def parallel_env(
    world: str | Layout | GridWorld,
    *,
    max_cycles: int | None = None,
    render_mode: str | None = None,
) -> GridWorldParallelEnv:
    """A grid world as a PettingZoo ``ParallelEnv`` (PettingZoo's ``parallel_env`` convention).

    The same as :class:`GridWorldParallelEnv` with these arguments.

    Examples
    --------
    >>> sorted(parallel_env("0.a\\n1.b").reset(seed=1)[0])
    ['agent_0', 'agent_1']
    """
    return GridWorldParallelEnv(world, max_cycles=max_cycles, render_mode=render_mode)


def env(
    world: str | Layout | GridWorld,
    *,
    max_cycles: int | None = None,
    render_mode: str | None = None,
) -> Any:
    """A grid world as a PettingZoo ``AECEnv`` (PettingZoo's ``env`` convention).

    :func:`parallel_env` converted by ``pettingzoo.utils.parallel_to_aec``: agents act in
    turn, and the grid world moves them all once the last live agent has acted.
    ``functools.partial(env, world)`` is an environment constructor taking ``render_mode``, as
    ``pettingzoo.test.render_test`` wants.

    Examples
    --------
    >>> aec = env("0.a\\n1.b")
    >>> aec.reset(seed=0)
    >>> aec.agent_selection, aec.observe("agent_1")
    ('agent_0', np.int64(3))
    """
    return parallel_to_aec(
        GridWorldParallelEnv(world, max_cycles=max_cycles, render_mode=render_mode)
    )
