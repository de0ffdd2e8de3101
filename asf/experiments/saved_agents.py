"""Saving every run's agents at the end of the run: the :class:`SaveAgents` callback.

``asf run --save-agents`` uses it through :func:`~asf.experiments.run_many`'s ``callbacks=``
factory, so each run's agents are written by the worker that ran them, into
``<folder>/<method>-run<r>.npz`` (:func:`agents_file_name`); :func:`asf.load_agents` reads them
back.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from asf.agent import Agent
from asf.envs.base import MultiAgentEnv
from asf.experiments.methods import Method
from asf.experiments.parallel import RunSpec, SignalRecorder
from asf.experiments.runner import Callback, RunResult
from asf.saving import save_agents

__all__ = ["RunAgentsSaver", "SaveAgents", "agents_file_name"]


def agents_file_name(method: str, run: int) -> str:
    """``<method>-run<r>.npz``, with characters a file name cannot hold replaced by ``_``.

    Examples
    --------
    >>> agents_file_name("asf", 3), agents_file_name("mypkg.methods:mine", 0)
    ('asf-run3.npz', 'mypkg.methods_mine-run0.npz')
    """
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in method)
    return f"{safe}-run{run}.npz"


class SaveAgents(Callback):
    """Writes the run's agents into one file when the run ends (:func:`asf.save_agents`).

    Nothing is written if the run fails. A detector wrapped by ``record_signals``
    (:class:`~asf.experiments.SignalRecorder`) is saved as the detector it wraps; for a method
    whose focus never expands that is the ΔQ observer the recorder watched, whose verdicts the
    focus declines, so the saved agents act and learn as the run's did.

    Parameters
    ----------
    path : path-like
        The file; its folder is created if missing.
    method : str or Method, optional
        The method that built the agents (recorded, and used to rebuild each component with
        exactly the method's keywords).
    params : mapping, optional
        The method's parameter values.

    Examples
    --------
    >>> import numpy as np, tempfile, pathlib
    >>> from asf import load_agents
    >>> from asf.envs import paper_world
    >>> from asf.experiments import make_agents, run_trials
    >>> env = paper_world("a")
    >>> with tempfile.TemporaryDirectory() as d:
    ...     path = pathlib.Path(d) / "a.npz"
    ...     _ = run_trials(env, make_agents(env, "single"), 3, np.random.default_rng(0),
    ...                    callbacks=[SaveAgents(path, method="single")])
    ...     [a.index for a in load_agents(path)]
    [0, 1]
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        method: str | Method | None = None,
        params: dict[str, Any] | None = None,
    ) -> None:
        self.path = Path(path)
        self.method = method
        self.params = dict(params or {})
        self._agents: list[Agent] = []

    @classmethod
    def for_runs(cls, folder: str | os.PathLike[str]) -> RunAgentsSaver:
        """The ``callbacks=`` factory of :func:`~asf.experiments.run_many` that saves run ``r``
        of every spec into ``folder/<method>-run<r>.npz``."""
        return RunAgentsSaver(folder)

    def on_run_start(self, env: MultiAgentEnv, agents: Sequence[Agent]) -> None:
        self._agents = list(agents)

    def on_run_end(self, result: RunResult | None) -> None:
        agents, self._agents = self._agents, []
        if result is None or not agents:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        save_agents(
            self.path,
            [_unwrapped(a) for a in agents],
            method=self.method,
            params=self.params if self.method is not None else None,
        )


class RunAgentsSaver:
    """``factory(spec, run) -> [SaveAgents(folder / agents_file_name(method, run))]``.

    An object of a module-level class, so that it reaches worker processes
    (:func:`~asf.experiments.run_many`).

    Parameters
    ----------
    folder : path-like
        Where the files go (created when the first run ends).
    """

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        self.folder = Path(folder)

    def __call__(self, spec: RunSpec, run: int) -> list[Callback]:
        path = self.folder / agents_file_name(spec.method_name, run)
        return [SaveAgents(path, method=spec.method_obj, params=spec.params)]

    def remove_partial(self) -> list[Path]:
        """Remove the temporary files a worker stopped in the middle of a write left in
        :attr:`folder` (after an interruption); return them."""
        gone = []
        if self.folder.is_dir():
            for p in self.folder.glob(".*.npz.*.tmp"):
                p.unlink(missing_ok=True)
                gone.append(p)
        return gone


def _unwrapped(agent: Agent) -> Agent:
    """``agent``, or a view of it with the detector a :class:`SignalRecorder` wraps."""
    det = agent.detector
    if not isinstance(det, SignalRecorder):
        return agent
    view = Agent(agent.index, agent.learner, agent.focus, det.inner, agent.exploration)
    view.agent_steps = agent.agent_steps
    view.trial = agent.trial
    view.expansions = list(agent.expansions)
    return view
