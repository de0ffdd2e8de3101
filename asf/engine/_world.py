"""The grid world's general-rules step as a numba kernel.

:func:`step_rules` mirrors :meth:`asf.envs.GridWorld._step_rules` and ``_resolve_rules``
operation by operation (options ``stay``, ``swaps``, ``collision``, the five rewards,
``shared_goal``, ``block_other_goals``, ``free_states`` and goal cells shared in the layout), so
the same positions and actions give the same positions, bit-identical rewards, the same arrival
and finish flags and the same collision count. :func:`rule_arrays` builds the arrays it reads.

Arrays of :func:`rule_arrays`, in order (``n`` agents, ``S`` local states, every index a local
state as :class:`~asf.envs.GridWorld` numbers them, over the free cells with ``free_states``):

``moves``, int64 ``[n, S, 5]``
    ``moves[i, s, a]``: agent ``i``'s next state from ``s`` under action ``a`` (``env._moves``;
    five columns, one per :data:`~asf.envs.ACTIONS`, whatever ``stay`` says: without it the
    actions are ``0 .. 3`` only).
``goals``, int64 ``[n]``
    Agent ``i``'s goal state (``env._goals``).
``shared_cells``, bool ``[S]``
    True on the goal states of several agents (``env._shared_cells``): all of them may stand
    there together.
``rew``, float64 ``[5]``
    Rewards, indexed by :data:`REW_STEP`, :data:`REW_BUMP`, :data:`REW_COLLISION`,
    :data:`REW_GOAL`, :data:`REW_WAIT` (``bump_reward`` resolved: the step reward when None).
``flags``, int64 ``[4]``
    Indexed by :data:`FLAG_N_ACT` (number of actions, 5 with ``stay``, else 4),
    :data:`FLAG_SWAPS` (1: swaps allowed), :data:`FLAG_STAY_COLLISION` (1: ``collision="stay"``,
    0: ``"revert"``), :data:`FLAG_SHARED_GOAL` (1: ``shared_goal``).

The environment's state is the caller's: ``pos`` (int64 ``[n]``, local states) and ``fin`` (bool
``[n]``), starting from ``env._starts`` and all false; the kernel advances them in place and
returns whether the step counts as a collision (``GridWorld.trial_info()["collisions"]`` counts
such steps). Scratch arrays (int64 ``prop``; bool ``hit``, ``bumped``, ``waiting``, ``bad``; all
``[n]``) and the outputs (float64 ``rewards``, bool ``arrived``, ``[n]``) are allocated once by
the caller: nothing is allocated here (the kernels run without numba's runtime).
"""

from __future__ import annotations

import numpy as np

from asf.engine.compiled import B1, F64, I64, _jit
from asf.envs.gridworld import GridWorld

#: Nothing here is public API.
__all__: list[str] = []

#: Columns of ``rew``.
REW_STEP = 0
REW_BUMP = 1
REW_COLLISION = 2
REW_GOAL = 3
REW_WAIT = 4

#: Columns of ``flags``.
FLAG_N_ACT = 0
FLAG_SWAPS = 1
FLAG_STAY_COLLISION = 2
FLAG_SHARED_GOAL = 3


def rule_arrays(env: GridWorld) -> tuple[I64, I64, B1, F64, I64]:
    """The arrays :func:`step_rules` reads, built from a grid world (layouts: module docstring).

    Parameters
    ----------
    env : GridWorld
        Any grid world, under any rules (its default rules included: :func:`step_rules` then
        gives what :meth:`GridWorld.step` gives).

    Returns
    -------
    moves : numpy.ndarray of int64, shape (n_agents, n_states, 5)
    goals : numpy.ndarray of int64, shape (n_agents,)
    shared_cells : numpy.ndarray of bool, shape (n_states,)
    rew : numpy.ndarray of float64, shape (5,)
        Step, bump, collision, goal and wait rewards.
    flags : numpy.ndarray of int64, shape (4,)
        Number of actions, swaps, ``collision == "stay"``, ``shared_goal``.
    """
    moves = np.array(env._moves, dtype=np.int64)
    goals = np.array(env._goals, dtype=np.int64)
    shared_cells = np.zeros(env.state_sizes[0], dtype=np.bool_)
    for c in env._shared_cells:
        shared_cells[c] = True
    rew = np.array(
        [
            env.step_reward,
            env.bump_reward,
            env.collision_reward,
            env.goal_reward,
            env.wait_reward,
        ],
        dtype=np.float64,
    )
    flags = np.array(
        [env._n_act, env.swaps, env.collision == "stay", env.shared_goal], dtype=np.int64
    )
    return moves, goals, shared_cells, rew, flags


@_jit
def _resolve_rules(
    pos: I64,
    prop: I64,
    bumped: B1,
    hit: B1,
    bad: B1,
    goals: I64,
    shared_cells: B1,
    swaps: bool,
    stay_collision: bool,
) -> bool:
    """``GridWorld._resolve_rules``: put colliding agents back; ``True`` where Python returns
    the list ``hit``, ``False`` where it returns ``None``.

    Dictionaries become loops over the agents: ``groups[c]`` is every agent proposing cell
    ``c``, ``where[c]`` every agent standing on it. Python's set ``bad`` is a mask here; the
    order of its loop does not matter, as each member changes only its own ``hit``, ``bumped``
    and ``prop`` and reads only its own ``prop``.
    """
    n = pos.shape[0]
    for i in range(n):
        hit[i] = False
    first = True
    any_hit = False
    while True:
        anybad = False
        for i in range(n):
            bad[i] = False
        # a group of several agents on one proposed cell, unless it is their common goal
        for i in range(n):
            c = prop[i]
            count = 0
            own = True
            for j in range(n):
                if prop[j] == c:
                    count += 1
                    if goals[j] != c:
                        own = False
            if count > 1 and not (shared_cells[c] and own):
                bad[i] = True
                anybad = True
        if not swaps:
            for i in range(n):
                if prop[i] != pos[i]:
                    for k in range(n):  # every agent standing on the cell i moves into
                        if pos[k] == prop[i] and k != i and prop[k] == pos[i]:
                            bad[i] = True
                            bad[k] = True
                            anybad = True
        if not anybad:
            return any_hit
        moved = False
        for i in range(n):
            if bad[i]:
                if first or not stay_collision:
                    hit[i] = True
                    any_hit = True
                elif prop[i] != pos[i]:
                    bumped[i] = True
                if prop[i] != pos[i]:
                    moved = True
                prop[i] = pos[i]
        if not moved:  # the next round would be this one again: Python would loop forever
            raise RuntimeError("asf.engine: agents collide on the cells they stand on")
        first = False


@_jit
def step_rules(
    pos: I64,
    fin: B1,
    actions: I64,
    prop: I64,
    rewards: F64,
    arrived: B1,
    hit: B1,
    bumped: B1,
    waiting: B1,
    bad: B1,
    moves: I64,
    goals: I64,
    shared_cells: B1,
    rew: F64,
    flags: I64,
) -> bool:
    """``GridWorld._step_rules``: one step of every agent under the world's rules.

    Parameters
    ----------
    pos : numpy.ndarray of int64, shape (n_agents,)
        Every agent's local state (``env._pos``); set to the new states.
    fin : numpy.ndarray of bool, shape (n_agents,)
        Whether each agent has finished (``env._finished``); updated.
    actions : numpy.ndarray of int64, shape (n_agents,)
        The joint action, each in ``range(flags[FLAG_N_ACT])`` (not checked here); finished and
        waiting agents' actions are ignored.
    prop, hit, bumped, waiting, bad : numpy.ndarray, shape (n_agents,)
        Scratch arrays (``prop`` int64, the others bool): any contents on entry; on return
        ``prop`` equals ``pos`` and ``hit`` says who collided (meaningful when the step counts as
        a collision).
    rewards : numpy.ndarray of float64, shape (n_agents,)
        Set to the step's rewards (0.0 for agents finished before it).
    arrived : numpy.ndarray of bool, shape (n_agents,)
        Set to whether each agent finished at this step.
    moves, goals, shared_cells, rew, flags : numpy.ndarray
        From :func:`rule_arrays`.

    Returns
    -------
    bool
        Whether the step counts as a collision (Python's ``hit is not None``).
    """
    n = pos.shape[0]
    shared = flags[FLAG_SHARED_GOAL] != 0
    for i in range(n):
        prop[i] = pos[i]
        bumped[i] = False
        waiting[i] = shared and not fin[i] and pos[i] == goals[i]
    for i in range(n):
        if not fin[i]:
            a = actions[i]
            if waiting[i]:
                continue
            prop[i] = moves[i, pos[i], a]
            bumped[i] = prop[i] == pos[i] and a != 4
    collided = False
    if n > 1:
        collided = _resolve_rules(
            pos,
            prop,
            bumped,
            hit,
            bad,
            goals,
            shared_cells,
            flags[FLAG_SWAPS] != 0,
            flags[FLAG_STAY_COLLISION] != 0,
        )
    home = shared
    if shared:
        for i in range(n):
            if prop[i] != goals[i]:
                home = False
    for i in range(n):
        rewards[i] = 0.0
        arrived[i] = False
        if fin[i]:
            continue
        if home or (not shared and prop[i] == goals[i]):
            rewards[i] = rew[REW_GOAL]
            arrived[i] = True
            fin[i] = True
        elif collided and hit[i]:
            rewards[i] = rew[REW_COLLISION]
        elif waiting[i]:
            rewards[i] = rew[REW_WAIT]
        elif bumped[i]:
            rewards[i] = rew[REW_BUMP]
        else:
            rewards[i] = rew[REW_STEP]
    for i in range(n):
        pos[i] = prop[i]
    return collided
