"""The built-in method ``cq``: CQ-learning's reward test driving per-state augmentation."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asf.cli import main
from asf.detectors import CQDetector, RewardReference, SoloCQDetector, solo_world
from asf.detectors.cq_solo import record_solo_reference
from asf.envs import paper_world, world
from asf.experiments import RunRecord, RunSpec, available_methods, get_method, make_agents, run_one
from asf.learners.qlambda import QLambda
from asf.stats import Verdict
from asf.strategies.region import RegionFocus
from asf.testing import check_detector

_REASON = re.compile(r"rewards of \(state (\d+), action (\d+)\)")


def test_cq_is_a_builtin_method(capsys: pytest.CaptureFixture[str]) -> None:
    methods = available_methods()
    assert methods["cq"][1] == "asf (built-in)"
    assert main(["methods"]) == 0
    out = capsys.readouterr().out
    block = next(b for b in out.strip().split("\n\n") if b.split()[0] == "cq")
    assert "asf.strategies.region:RegionFocus" in block
    assert "asf.detectors.cq_solo:SoloCQDetector" in block
    for flag in ("--cq-window", "--cq-significance", "--solo-trials", "--alpha", "--epsilon0"):
        assert flag in block


def test_cq_defaults_are_cq_learnings_parameters() -> None:
    method = get_method("cq")
    defaults = {mp.name: mp.default for mp in method.parameters()}
    assert defaults["cq_window"] == 20
    assert defaults["cq_significance"] == 0.01
    assert defaults["alpha"] == 0.1
    assert defaults["gamma"] == 1.0
    assert defaults["lam"] == 0.0
    assert defaults["epsilon0"] == 0.1
    assert defaults["schedule"] == "constant"
    # the focus is fixed: the failing local state only, never everything
    assert method.focus.fixed == {"radius": 0, "unlocalised": "decline", "grow": True}
    assert not [mp for mp in method.parameters() if mp.role == "focus"]
    for mp in method.parameters():
        assert mp.help, mp.name


@pytest.mark.parametrize("name", ["b", "c", "distant-3", "passage-9x9"])
def test_cq_builds_and_runs_on_several_worlds(name: str) -> None:
    env = world(name)
    agents = make_agents(env, "cq")
    assert len(agents) == env.n_agents
    for i, agent in enumerate(agents):
        assert isinstance(agent.focus, RegionFocus)
        assert agent.focus.neighbours is None  # radius 0
        assert agent.focus.unlocalised == "decline"
        det = agent.detector
        assert isinstance(det, SoloCQDetector)
        assert (det.window, det.significance) == (20, 0.01)
        assert det.reference is not None and det.reference.pairs()
        # every pair seen alone has a deterministic reward in asf's grid worlds
        assert all(det.reference.get(s, a)[2] == 0.0 for s, a in det.reference.pairs())  # type: ignore[index]
        assert {s for s, _a in det.reference.pairs()} <= set(range(env.state_sizes[i]))
        assert isinstance(agent.learner, QLambda)
        assert (agent.learner.alpha, agent.learner.gamma, agent.learner.lam) == (0.1, 1.0, 0.0)
        assert agent.exploration.epsilon0 == 0.1
        assert agent.exploration.schedule == "constant"
    rec = run_one(RunSpec(world=name, method="cq", n_runs=1, n_trials=10), 0)
    assert len(rec.steps_per_trial) == 10


def _records(name: str, n_runs: int, n_trials: int, **params: object) -> list[RunRecord]:
    spec = RunSpec(world=name, method="cq", params=params, n_runs=n_runs, n_trials=n_trials)
    return [run_one(spec, r) for r in range(n_runs)]


def test_cq_expands_only_the_states_where_the_test_fired() -> None:
    n_own = paper_world("b").state_sizes[0]
    total = 0
    for rec in _records("b", 3, 100):
        seen: dict[int, set[int]] = {}
        for e in rec.expansions:
            m = _REASON.search(e["reason"])
            assert m, e["reason"]  # a verdict of the CQ test, naming its (state, action)
            fired = int(m.group(1))
            added = e["added"]
            # exactly the state of the pair whose rewards differed, with every other agent
            assert added["states"] == [fired]
            assert added["components"] == [1 - e["agent"]]
            # a state is augmented once; each augmentation adds |S_other| - 1 keys
            assert fired not in seen.setdefault(e["agent"], set())
            seen[e["agent"]].add(fired)
            assert e["n_keys_after"] - e["n_keys_before"] == 25 - 1
            total += 1
        for i, states in seen.items():
            assert rec.q_entries[i] == (n_own + 24 * len(states)) * 5
    assert total > 0


def test_cq_never_expands_where_rewards_match_the_solo_ones() -> None:
    # a single agent never meets anyone: its rewards are the solo ones, so the test never fires
    env = world("b")
    (agent, *_rest) = make_agents(env, "cq")
    det = agent.detector
    assert isinstance(det, SoloCQDetector) and det.reference is not None
    from asf.stats import UpdateStats

    for _ in range(50):
        for s, a in det.reference.pairs():
            _n, mean, _var = det.reference.get(s, a)  # type: ignore[misc]
            stats = UpdateStats(0.1, 1, None, 0.0, key=s, action=a, reward=mean, step=1)
            assert det.observe(stats) is None
    assert det.flagged == {}


@settings(max_examples=25, deadline=None)
@given(
    values=st.lists(st.floats(-50, 50, allow_nan=False), min_size=125, max_size=125),
    state=st.integers(0, 24),
    agent=st.integers(0, 1),
    joints=st.lists(st.tuples(st.integers(0, 24), st.integers(0, 24)), min_size=1, max_size=40),
)
def test_cq_expansion_keeps_the_local_values(
    values: list[float], state: int, agent: int, joints: list[tuple[int, int]]
) -> None:
    """Eq. 3.3: the augmented entries of a local state start from its local values."""
    env = paper_world("b")
    ag = make_agents(env, "cq")[agent]
    rows = ag.learner.table.rows
    for k in range(25):
        rows[k][:] = values[5 * k : 5 * k + 5]
    before = [list(r) for r in rows]
    ag._expand(Verdict(frozenset({state}), 1, "test"), None)
    assert ag.focus.n_keys == 25 + 24
    assert ag.focus.region == frozenset({state})
    new_rows = ag.learner.table.rows
    for joint in [*joints, (state, 0), (state, 24)]:
        own = joint[agent]
        assert new_rows[ag.focus.key(joint)] == before[own]
    # a second verdict on the same state is declined: nothing changes
    assert ag._expand(Verdict(frozenset({state}), 2, "again"), None) is None
    assert ag.focus.n_keys == 49


def test_cq_same_seed_same_results() -> None:
    a = _records("b", 2, 60)
    b = _records("b", 2, 60)
    assert [r.to_dict() for r in a] == [r.to_dict() for r in b]
    # the solo phase has its own seed: another solo seed may change the reference coverage, never
    # break determinism
    c = _records("b", 1, 30, solo_seed=3)
    d = _records("b", 1, 30, solo_seed=3)
    assert c[0].to_dict() == d[0].to_dict()


def test_cq_parameters_reach_the_components() -> None:
    env = paper_world("c")
    agents = make_agents(
        env, "cq", {"cq_window": 8, "cq_significance": 0.05, "solo_trials": 5, "alpha": 0.3}
    )
    det = agents[0].detector
    assert isinstance(det, SoloCQDetector)
    assert (det.window, det.significance, det.solo_trials) == (8, 0.05, 5)
    assert agents[0].learner.alpha == 0.3
    with pytest.raises(ValueError, match="cq_window"):
        make_agents(env, "cq", {"cq_window": 1})
    with pytest.raises(ValueError, match="solo_trials"):
        make_agents(env, "cq", {"solo_trials": 0})


def test_cli_run_cq(tmp_path: object, capsys: pytest.CaptureFixture[str]) -> None:
    out = str(tmp_path) + "/cq"
    code = main(["run", "--world", "b", "--method", "cq", "--runs", "2", "--trials", "30",
                 "--out", out, "-q"])  # fmt: skip
    assert code == 0
    import json

    with open(out + "/results.json", encoding="utf-8") as fh:
        data = json.load(fh)
    assert len(data["runs"]) == 2
    assert data["method"] == "cq" and data["params"]["cq_window"] == 20
    detector = data["config"]["method"]["components"]["detector"]
    assert detector["class"] == "asf.detectors.cq_solo:SoloCQDetector"


# -- the solo phase and the detector ----------------------------------------------------------


def test_solo_world_removes_the_other_agents() -> None:
    env = paper_world("b")
    for i in range(env.n_agents):
        solo = solo_world(env, i)
        assert solo.n_agents == 1
        assert solo.layout.starts == (env.layout.starts[i],)
        assert solo.layout.goals == (env.layout.goals[i],)
        other_goal = env.layout.goals[1 - i]
        assert other_goal in solo.layout.obstacles  # closed to it in the run too
        assert env.layout.starts[1 - i] not in solo.layout.obstacles
        assert (solo.step_reward, solo.collision_reward, solo.goal_reward) == (-1.0, -2.0, 10.0)
    with pytest.raises(TypeError, match="GridWorld"):
        solo_world(object(), 0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="agent"):
        solo_world(env, 2)


def test_solo_reference_is_deterministic() -> None:
    env = paper_world("c")
    a = record_solo_reference(env, 0, 10, seed=1).to_dict()
    b = record_solo_reference(env, 0, 10, seed=1).to_dict()
    assert a == b
    rewards = {row[3] / row[2] for row in a["pairs"]}
    assert rewards <= {-1.0, 10.0}  # alone: a step (or a bump) or the goal


def test_solo_cq_detector_conforms() -> None:
    ref = RewardReference.from_samples([(s, a, -1.0) for s in range(8) for a in range(4)] * 3)
    check_detector(lambda: SoloCQDetector(reference=ref, window=8, significance=0.01))
    check_detector(lambda: SoloCQDetector(window=8, significance=0.01))


def test_solo_cq_detector_is_cq_detector_given_the_reference() -> None:
    """With a deterministic reference the Welch test is CQ's one-sample t-test."""
    ref = RewardReference.from_samples([(4, 1, -1.0)] * 20)
    rng = np.random.default_rng(0)
    rewards = rng.choice([-1.0, -2.0], p=[0.6, 0.4], size=300)
    from asf.stats import UpdateStats

    a = SoloCQDetector(reference=ref, window=20, significance=0.01)
    b = CQDetector(reference=ref, window=20, significance=0.01)
    for r in rewards:
        stats = UpdateStats(0.1, 1, None, 0.0, key=4, action=1, reward=float(r), step=1)
        va, vb = a.observe(stats), b.observe(stats)
        assert (va is None) == (vb is None)
    assert a.flagged == b.flagged and a.flagged
    # at 0.01 a window of 20 needs seven odd rewards: t = sqrt(k (n-1) / (n-k)) is 2.85 for six
    for k, fires in ((6, False), (7, True)):
        c = SoloCQDetector(reference=ref, window=20, significance=0.01)
        out = [
            c.observe(UpdateStats(0.1, 1, None, 0.0, key=4, action=1, reward=r, step=1))
            for r in [-1.0] * (20 - k) + [-2.0] * k
        ]
        assert all(v is None for v in out[:-1])
        assert (out[-1] is not None) == fires


def test_solo_reference_uses_the_runs_state_numbers() -> None:
    """A world that numbers free cells only: the solo world (the other goal closed) numbers its
    cells differently, and the reference is mapped back to the run's numbers."""
    import inspect

    from asf.envs import GridWorld
    from asf.envs.worlds import WORLDS

    if "free_states" not in inspect.signature(GridWorld.__init__).parameters:
        pytest.skip("this GridWorld has no free_states option")
    env = GridWorld(WORLDS["b"], free_states=True)  # type: ignore[call-arg]
    solo = solo_world(env, 0)
    assert solo.state_sizes[0] == env.state_sizes[0] - 1  # agent 1's goal is closed alone
    ref = record_solo_reference(env, 0, 30)
    cells = {env.cell_of(s) for s, _a in ref.pairs()}  # type: ignore[attr-defined]
    assert env.layout.goals[1] not in cells
    assert {s for s, _a in ref.pairs()} <= set(range(env.state_sizes[0]))
