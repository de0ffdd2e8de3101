"""compiled_reason names the part without a compiled counterpart; it needs no numba."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import asf.engine
from asf.engine import NUMBA_MISSING, NotCompilable, compiled_reason, run_trials_compiled
from asf.envs import GridWorld, world
from asf.experiments import make_agents
from asf.qtable import Refinement
from asf.stats import Verdict
from asf.strategies import OneLeapFocus


@pytest.fixture
def numba_present(monkeypatch: pytest.MonkeyPatch) -> None:
    """Whether numba is installed does not matter for which part is named."""
    monkeypatch.setattr(asf.engine, "_numba_available", lambda: True)


class MyLeap(OneLeapFocus):
    """A user's subclass: its overrides must not be ignored."""


@pytest.mark.usefixtures("numba_present")
def test_reason_names_a_subclass() -> None:
    env = world("b")
    agents = make_agents(env, "asf")
    agents[1].focus = MyLeap(1, env.state_sizes)
    reason = compiled_reason(env, agents)
    assert reason == "agent 1's focus MyLeap has no compiled counterpart"
    with pytest.raises(NotCompilable, match="MyLeap"):
        run_trials_compiled(env, agents, 2, np.random.default_rng(0))


@pytest.mark.usefixtures("numba_present")
def test_reason_names_an_agentwise_focus() -> None:
    env = world("b")
    reason = compiled_reason(env, make_agents(env, "agentwise"))
    assert reason == "agent 0's focus AgentwiseFocus has no compiled counterpart"


@pytest.mark.usefixtures("numba_present")
def test_reason_other_parts() -> None:
    env = world("b")
    assert compiled_reason(env, make_agents(env, "asf", storage="lazy")) is None
    cq = GridWorld(world("b").layout, rules="cq")  # any rules have a compiled counterpart
    assert compiled_reason(cq, make_agents(cq, "single")) is None
    for method in ("single", "full", "asf", "region", "asf-oscillation"):
        assert compiled_reason(env, make_agents(env, method)) is None
    assert compiled_reason(env, make_agents(env, "region", storage="lazy")) is None
    fixed = compiled_reason(env, make_agents(env, "region", {"grow": False}))
    assert fixed == "agent 0's focus RegionFocus(grow=False) has no compiled counterpart"
    recording = make_agents(env, "region")
    recording[1].detector.record = True  # type: ignore[attr-defined]
    assert compiled_reason(env, recording) == (
        "agent 1's detector PerStateDeltaQDetector(record=True) has no compiled counterpart"
    )
    cq = compiled_reason(env, make_agents(env, "cq"))
    assert cq == "agent 0's detector SoloCQDetector has no compiled counterpart"


@pytest.mark.usefixtures("numba_present")
def test_reason_names_a_lazy_chain_of_other_refinements() -> None:
    """A lazy table refined by a focus map's refinement compiles; by any other refinement it
    does not (its parents cannot be read from focus maps)."""
    env = world("b")
    agents = make_agents(env, "asf", storage="lazy")
    refinement = agents[1].focus.expand(Verdict(None, 0, "a test"))
    assert refinement is not None
    agents[1].learner.refine(refinement)
    assert compiled_reason(env, agents) is None

    class Halves(Refinement):
        n_keys_before, n_keys_after = 25, 25

        def parent(self, key: int) -> int:
            return key

    agents = make_agents(env, "asf", storage="lazy")
    agents[1].learner.refine(Halves())
    reason = compiled_reason(env, agents)
    assert reason is not None and reason.startswith("agent 1's lazy table reads untouched rows")


@pytest.mark.usefixtures("numba_present")
def test_reason_names_a_leap_beyond_dense_storage() -> None:
    """The Python path would refuse the expansion's table; the compiled one does not try."""
    env = world("passages-4")
    reason = compiled_reason(env, make_agents(env, "asf"))
    assert reason is not None and reason.startswith("agent 0's one-leap expansion could need")


@pytest.mark.usefixtures("numba_present")
def test_reason_is_logged(caplog: pytest.LogCaptureFixture) -> None:
    env = world("b")
    with caplog.at_level("DEBUG", logger="asf.engine"):
        compiled_reason(env, make_agents(env, "agentwise"))
    assert "AgentwiseFocus has no compiled counterpart" in caplog.text


def test_reason_without_numba(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(asf.engine, "_numba_available", lambda: False)
    env = world("a")
    assert compiled_reason(env, make_agents(env, "single")) == NUMBA_MISSING
    assert NUMBA_MISSING == "numba is not installed (pip install 'asf-marl[fast]')"
    with pytest.raises(NotCompilable, match="numba is not installed"):
        run_trials_compiled(env, make_agents(env, "single"), 1, np.random.default_rng(0))


def test_import_without_numba() -> None:
    """``import asf.engine`` (and its modules) works when numba cannot be imported."""
    code = (
        "import sys; sys.modules['numba'] = None\n"
        "from asf.engine import compiled_reason\n"
        "import asf.engine.compiled, asf.engine._runner\n"
        "from asf.envs import world\n"
        "from asf.experiments import make_agents\n"
        "env = world('a'); print(compiled_reason(env, make_agents(env, 'single')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == NUMBA_MISSING


def test_arguments_checked_like_run_trials() -> None:
    env = world("a")
    agents = make_agents(env, "single")
    with pytest.raises(ValueError, match="n_trials"):
        run_trials_compiled(env, agents, 0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="2 agents, got 1"):
        run_trials_compiled(env, agents[:1], 1, np.random.default_rng(0))
