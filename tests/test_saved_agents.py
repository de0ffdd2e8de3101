"""Saved agents (asf.saving): round trips that act and learn on identically, user components
through the documented hooks, ``--save-agents``, and every kind of corrupt or tampered file
refused with one :class:`~asf.saving.AgentFileError`.
"""

from __future__ import annotations

import io
import json
import math
import os
import struct
import sys
import zipfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import attrs
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import asf
from asf import saving
from asf.agent import Agent
from asf.cli import main
from asf.components import param
from asf.detectors import ConvergenceDetector, CQDetector, RewardReference
from asf.envs import MultiAgentEnv, paper_world, world
from asf.experiments import (
    Component,
    Method,
    RunSpec,
    SaveAgents,
    agents_file_name,
    available_methods,
    make_agents,
    run_one,
    run_seed,
    run_trials,
)
from asf.experiments.runner import TrialRecord, _trial
from asf.qtable import Refinement
from asf.rng import UniformStream
from asf.saving import AgentFileError, load_agent, load_agents, save_agents
from asf.stats import UpdateStats, Verdict
from asf.strategies import RegionFocus, StateFocus
from asf.strategies.base import JointState

BUILTIN = sorted(m for m, (_obj, src) in available_methods().items() if src == "asf (built-in)")
STORAGES = ("dense", "lazy")


def _combos() -> list[tuple[str, str]]:
    return [(m, s) for m in BUILTIN for s in STORAGES if not (m == "asf-contract" and s == "lazy")]


def trained(
    env: MultiAgentEnv,
    method: str | Method,
    storage: str = "dense",
    trials: int = 40,
    seed: int = 0,
    params: Mapping[str, Any] | None = None,
) -> list[Agent]:
    agents = make_agents(env, method, params, storage=storage)
    run_trials(env, agents, trials, np.random.default_rng(seed))
    return agents


def greedy(env: MultiAgentEnv, agents: Sequence[Agent], seed: int = 7) -> TrialRecord:
    """One greedy trial (ε = 0, no learning) from a fresh generator."""
    rng = np.random.default_rng(seed)
    return _trial(env, agents, 1000, rng, UniformStream(rng), 100, False)


def q_bits(agent: Agent) -> tuple[list[int], bytes]:
    """The stored keys and the bits of every Q-value of every key."""
    table = agent.learner.table
    return table.stored_keys().tolist(), table.snapshot().tobytes()


def assert_same_agents(a: Sequence[Agent], b: Sequence[Agent]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert (x.index, x.agent_steps, x.trial) == (y.index, y.agent_steps, y.trial)
        assert type(x.learner.table) is type(y.learner.table)
        assert q_bits(x) == q_bits(y)
        assert x.learner.table.n_entries == y.learner.table.n_entries
        assert x.focus.n_keys == y.focus.n_keys
        for role in saving.INTERFACES:
            assert type(getattr(x, role)) is type(getattr(y, role))
            assert getattr(x, role).state_dict() == getattr(y, role).state_dict(), role
        assert x.expansions == y.expansions


# --- round trips -----------------------------------------------------------------------------


@pytest.mark.parametrize(("method", "storage"), _combos())
@pytest.mark.parametrize("with_method", [True, False], ids=["method", "introspected"])
def test_round_trip_acts_and_learns_on_identically(
    method: str, storage: str, with_method: bool, tmp_path: Path
) -> None:
    env = paper_world("b")
    agents = trained(env, method, storage)
    path = save_agents(tmp_path / "a.npz", agents, method=method if with_method else None)
    loaded = load_agents(path)
    assert_same_agents(agents, loaded)
    assert greedy(env, agents) == greedy(env, loaded)
    # learning on from both with one seed: the same records, expansions included
    a = run_trials(env, agents, 25, np.random.default_rng(3), greedy_cap=100)
    b = run_trials(env, loaded, 25, np.random.default_rng(3), greedy_cap=100)
    assert a == b
    assert_same_agents(agents, loaded)


@pytest.mark.parametrize("method", ["agentwise", "region-agentwise", "region", "asf"])
@pytest.mark.parametrize("storage", STORAGES)
def test_round_trip_three_agents(method: str, storage: str, tmp_path: Path) -> None:
    env = world("distant-3")
    agents = trained(env, method, storage, trials=60)
    loaded = load_agents(save_agents(tmp_path / "a.npz", agents, method=method), env)
    assert_same_agents(agents, loaded)
    assert greedy(env, agents) == greedy(env, loaded)
    a = run_trials(env, agents, 20, np.random.default_rng(1))
    b = run_trials(env, loaded, 20, np.random.default_rng(1))
    assert a == b


def test_the_runs_really_expanded() -> None:
    # Guards the round trips above: they must cover expanded foci, lazy chains and contraction.
    env = paper_world("b")
    for method, storage in (("asf", "lazy"), ("region", "lazy"), ("asf-contract", "dense")):
        agents = trained(env, method, storage)
        kinds = {e.kind for a in agents for e in a.expansions}
        assert "expand" in kinds, method
        if method == "asf-contract":
            assert "contract" in kinds
    ags = trained(world("distant-3"), "agentwise", "lazy", trials=60)
    assert any(a.expansions for a in ags)
    assert any(len(a.focus.relevance.overall._recent) for a in ags)


def test_region_without_the_environment(tmp_path: Path) -> None:
    # The neighbourhood is saved as a table: no environment is needed to learn on identically.
    env = paper_world("c")
    agents = trained(env, "region", "lazy")
    loaded = load_agents(save_agents(tmp_path / "r.npz", agents))
    assert all(isinstance(a.focus, RegionFocus) and a.focus.neighbours for a in loaded)
    a = run_trials(env, agents, 30, np.random.default_rng(2))
    b = run_trials(env, loaded, 30, np.random.default_rng(2))
    assert a == b and a.expansions


def test_agent_save_and_load_agent(tmp_path: Path) -> None:
    env = paper_world("b")
    agents = trained(env, "asf")
    agents[1].save(tmp_path / "one.npz")
    one = asf.load_agent(tmp_path / "one.npz")
    assert one.index == 1
    assert_same_agents([agents[1]], [one])
    both = save_agents(tmp_path / "both.npz", agents)
    with pytest.raises(AgentFileError, match="holds 2 agents; pass index="):
        load_agent(both)
    assert load_agent(both, index=0).index == 0
    with pytest.raises(ValueError, match="no agent with index 5"):
        load_agent(both, index=5)


def test_metadata(tmp_path: Path) -> None:
    env = paper_world("b")
    agents = trained(env, "region", params={"radius": 2})
    path = save_agents(tmp_path / "m.npz", agents, method="region", params={"radius": 2})
    meta = saving.read_agent_metadata(path)
    assert (meta["format"], meta["version"], meta["asf_version"]) == (
        "asf-agents",
        1,
        asf.__version__,
    )
    assert meta["method"]["name"] == "region" and meta["method"]["params"]["radius"] == 2
    agent = meta["agents"][0]
    focus = agent["components"]["focus"]
    assert focus["class"] == "asf.strategies.region:RegionFocus"
    assert focus["params"]["radius"] == 2
    assert agent["components"]["detector"]["class"].endswith(":PerStateDeltaQDetector")
    # the focus map: which other agents each local state sees
    assert len(agent["focus_map"]["seen"]) == 25
    assert agent["focus_map"]["seen"] == focus["state"]["seen"]
    assert agent["table"]["storage"] == "dense"
    # the JSON is readable with numpy alone
    with np.load(path, allow_pickle=False) as npz:
        text = bytes(npz["meta"]).decode("utf-8")
        assert json.loads(text)["checksum"]["algorithm"] == "sha256"
        assert sorted(npz.files) == ["agent0.q", "agent1.q", "meta"]


def test_env_mismatch_is_refused(tmp_path: Path) -> None:
    path = save_agents(tmp_path / "b.npz", trained(paper_world("b"), "asf"))
    with pytest.raises(AgentFileError, match="does not fit the environment"):
        load_agents(path, paper_world("c"))


def test_a_loaded_agent_needs_its_environment_to_run(tmp_path: Path) -> None:
    # Built without one, an agent still acts in a real environment; its stand-in does not run.
    env = paper_world("a")
    loaded = load_agents(save_agents(tmp_path / "a.npz", trained(env, "single", trials=3)))
    assert greedy(env, loaded).steps > 0


@given(
    method=st.sampled_from(["asf", "region", "agentwise", "asf-contract", "full", "single"]),
    storage=st.sampled_from(STORAGES),
    seed=st.integers(0, 2**32 - 1),
    trials=st.integers(1, 30),
    world_name=st.sampled_from(["a", "b", "c"]),
)
@settings(max_examples=25)
def test_property_round_trip_preserves_every_q_value(
    method: str, storage: str, seed: int, trials: int, world_name: str, tmp_path_factory: Any
) -> None:
    if method == "asf-contract":
        storage = "dense"
    env = paper_world(world_name)
    agents = trained(env, method, storage, trials=trials, seed=seed)
    path = tmp_path_factory.mktemp("prop") / "p.npz"
    loaded = load_agents(save_agents(path, agents))
    assert_same_agents(agents, loaded)
    for a, b in zip(agents, loaded, strict=True):
        # and every key's value through the focus: the same key for every joint state
        for s0 in range(env.state_sizes[0]):
            for s1 in range(0, env.state_sizes[1], 3):
                joint = (s0, s1)
                assert a.focus.key(joint) == b.focus.key(joint)
                assert list(a.learner.values(a.focus.key(joint))) == list(
                    b.learner.values(b.focus.key(joint))
                )


# --- user components through the hooks -------------------------------------------------------


class ParityRefinement(Refinement):
    """Own state -> own state and the parity of the other agent's state."""

    def __init__(self, n_own: int) -> None:
        self.n_keys_before = n_own
        self.n_keys_after = 2 * n_own

    def parent(self, key: int) -> int:
        return key // 2


class ParityFocus(StateFocus):
    """A focus from scratch (not a ComponentFocus) with state of its own: ``expanded``."""

    def __init__(self, agent: int, sizes: Sequence[int]) -> None:
        self.agent = agent
        self.sizes = tuple(sizes)
        self.expanded = False

    def key(self, joint: JointState) -> int:
        s = joint[self.agent]
        return 2 * s + joint[1 - self.agent] % 2 if self.expanded else s

    @property
    def n_keys(self) -> int:
        return self.sizes[self.agent] * (2 if self.expanded else 1)

    def expand(self, verdict: Verdict) -> Refinement | None:
        if self.expanded:
            return None
        self.expanded = True
        return ParityRefinement(self.sizes[self.agent])

    def local_state(self, key: int) -> int:
        return key // 2 if self.expanded else key

    @property
    def exhausted(self) -> bool:
        return self.expanded

    def state_dict(self) -> dict[str, Any]:
        return {"expanded": self.expanded}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if set(state) != {"expanded"} or not isinstance(state["expanded"], bool):
            raise ValueError(f"bad ParityFocus state {state!r}")
        self.expanded = state["expanded"]


class ForgetfulParityFocus(ParityFocus):
    """The same focus without the hooks: what it expanded to is not saved."""

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        StateFocus.load_state_dict(self, state)


@attrs.define(eq=False)
class EveryN(ConvergenceDetector):
    """Fires at every ``n``-th update: a detector with a parameter and state."""

    n: int = param(50, help="updates between verdicts")
    count: int = attrs.field(init=False, default=0)

    def observe(self, stats: UpdateStats) -> Verdict | None:
        self.count += 1
        return Verdict() if self.count % self.n == 0 else None

    def reset(self) -> None:
        self.count = 0

    def state_dict(self) -> dict[str, Any]:
        return {"count": self.count}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.count = int(state["count"])


PARITY = Method("parity", focus=ParityFocus, detector=Component(EveryN, defaults={"n": 300}))
FORGETFUL = Method("forgetful", focus=ForgetfulParityFocus, detector=EveryN)


@pytest.mark.parametrize("storage", STORAGES)
def test_a_user_focus_from_scratch_saves_through_its_hooks(storage: str, tmp_path: Path) -> None:
    # A lazy table refined by a user's Refinement is saved as a snapshot of its keys.
    env = paper_world("b")
    agents = trained(env, PARITY, storage, trials=10)
    assert all(a.focus.expanded for a in agents)
    loaded = load_agents(save_agents(tmp_path / "p.npz", agents, method=PARITY))
    assert_same_agents(agents, loaded)
    assert [a.detector.n for a in loaded] == [300, 300]
    assert greedy(env, agents) == greedy(env, loaded)
    a = run_trials(env, agents, 10, np.random.default_rng(4))
    b = run_trials(env, loaded, 10, np.random.default_rng(4))
    assert a == b
    meta = saving.read_agent_metadata(tmp_path / "p.npz")
    assert meta["agents"][0]["focus_map"] is None  # no FocusMap: nothing to show
    if storage == "lazy":
        assert [lv["link"] for lv in meta["agents"][0]["table"]["levels"]] == [None, "same"]
        # saved again, still the same
        again = load_agents(save_agents(tmp_path / "p2.npz", loaded))
        assert_same_agents(loaded, again)


def test_a_focus_without_hooks_is_refused_when_loaded(tmp_path: Path) -> None:
    env = paper_world("b")
    agents = trained(env, FORGETFUL, trials=5)
    path = save_agents(tmp_path / "f.npz", agents)
    with pytest.raises(AgentFileError, match="do not fit together") as info:
        load_agents(path)
    assert "f.npz" in str(info.value)


def test_default_hooks_refuse_unknown_state() -> None:
    focus = ForgetfulParityFocus(0, (4, 4))
    with pytest.raises(ValueError, match="does not define load_state_dict"):
        focus.load_state_dict({"expanded": True})
    det = EveryN()
    assert ConvergenceDetector.state_dict(det) == {}
    with pytest.raises(ValueError, match="does not define load_state_dict"):
        ConvergenceDetector.load_state_dict(det, {"x": 1})


def test_cq_detector_with_a_reference(tmp_path: Path) -> None:
    env = paper_world("b")
    ref = RewardReference.from_samples([(s, a, -1.0) for s in range(25) for a in range(5)] * 3)
    method = Method(
        "cq-region",
        focus=RegionFocus,
        detector=Component(CQDetector, fixed={"reference": ref}, defaults={"window": 8}),
    )
    agents = trained(env, method, "lazy", trials=30)
    assert any(a.detector.flagged for a in agents)
    path = save_agents(tmp_path / "cq.npz", agents, method=method)
    loaded = load_agents(path, env)
    assert all(a.detector.reference is not None for a in loaded)
    assert all(a.detector.window == 8 for a in loaded)
    assert_same_agents(agents, loaded)
    a = run_trials(env, agents, 15, np.random.default_rng(5))
    b = run_trials(env, loaded, 15, np.random.default_rng(5))
    assert a == b


def test_cq_first_phase_proxy(tmp_path: Path) -> None:
    env = paper_world("b")
    method = Method("cq", focus=RegionFocus, detector=CQDetector)
    agents = trained(env, method, trials=20)
    loaded = load_agents(save_agents(tmp_path / "cq.npz", agents, method=method))
    a = run_trials(env, agents, 10, np.random.default_rng(5))
    b = run_trials(env, loaded, 10, np.random.default_rng(5))
    assert a == b


def test_what_cannot_be_saved(tmp_path: Path) -> None:
    env = paper_world("a")
    agents = make_agents(env, "single")
    with pytest.raises(ValueError, match="no agents"):
        save_agents(tmp_path / "x.npz", [])
    with pytest.raises(ValueError, match="indices repeat"):
        save_agents(tmp_path / "x.npz", [agents[0], agents[0]])
    with pytest.raises(TypeError, match="Agent"):
        save_agents(tmp_path / "x.npz", ["agent"])  # type: ignore[list-item]

    class Local(EveryN):
        pass

    agents[0].detector = Local()
    with pytest.raises(TypeError, match="cannot be imported by that path"):
        save_agents(tmp_path / "x.npz", agents)
    agents = make_agents(env, "single")
    agents[0].learner.table.rows[3][1] = math.nan
    with pytest.raises(ValueError, match="not finite"):
        save_agents(tmp_path / "x.npz", agents)
    assert not list(tmp_path.iterdir())  # nothing written, nothing left behind


def test_writes_are_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    env = paper_world("a")
    agents = trained(env, "single", trials=2)
    path = save_agents(tmp_path / "a.npz", agents)
    before = path.read_bytes()
    calls = []

    def broken(fp: Any, array: Any, *args: Any, **kwargs: Any) -> None:
        calls.append(1)
        if len(calls) == 2:
            raise OSError("disk full")
        real(fp, array, *args, **kwargs)

    real = np.lib.format.write_array
    monkeypatch.setattr(np.lib.format, "write_array", broken)
    with pytest.raises(OSError, match="disk full"):
        save_agents(path, trained(env, "single", trials=4))
    monkeypatch.undo()
    assert path.read_bytes() == before  # the old file, whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz"]  # no temporary left
    assert oct(path.stat().st_mode & 0o777) != oct(0o600)


# --- security and corrupt files --------------------------------------------------------------


def read_members(path: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    with zipfile.ZipFile(path) as zf:
        arrays = {
            i.filename[:-4]: np.lib.format.read_array(io.BytesIO(zf.read(i)), allow_pickle=False)
            for i in zf.infolist()
        }
    meta = json.loads(arrays.pop("meta").tobytes().decode("utf-8"))
    return meta, arrays


def npy(array: np.ndarray) -> bytes:
    bio = io.BytesIO()
    np.lib.format.write_array(bio, array, allow_pickle=False)
    return bio.getvalue()


def meta_bytes(meta: Any) -> bytes:
    text = json.dumps(meta).encode("utf-8")
    return npy(np.frombuffer(text, dtype=np.uint8))


def write_members(
    path: Path,
    meta: Any,
    arrays: Mapping[str, np.ndarray],
    *,
    resign: bool = True,
    raw: Mapping[str, bytes] | None = None,
    compression: int = zipfile.ZIP_DEFLATED,
) -> Path:
    """An npz of ``meta`` and ``arrays``; ``resign`` recomputes the checksum (a deliberate
    tamper that the checksum cannot catch), ``raw`` adds members as given bytes."""
    if resign and isinstance(meta, dict):
        meta = {
            **meta,
            "checksum": {"algorithm": "sha256", "value": saving._checksum(meta, arrays)},
        }
    with zipfile.ZipFile(path, "w", compression) as zf:
        zf.writestr("meta.npy", meta_bytes(meta))
        for name, a in arrays.items():
            zf.writestr(f"{name}.npy", npy(a))
        for name, data in (raw or {}).items():
            zf.writestr(name, data)
    return path


@pytest.fixture(scope="module")
def good(tmp_path_factory: Any) -> Path:
    env = paper_world("b")
    path = tmp_path_factory.mktemp("good") / "good.npz"
    return save_agents(path, trained(env, "asf"), method="asf")


@pytest.fixture(scope="module")
def good_lazy(tmp_path_factory: Any) -> Path:
    env = paper_world("b")
    path = tmp_path_factory.mktemp("good") / "lazy.npz"
    return save_agents(path, trained(env, "region", "lazy"), method="region")


Case = Callable[[Path, Path, Path], Path]  # (good, good_lazy, out) -> the corrupt file


def _edit(
    fn: Callable[[dict[str, Any], dict[str, np.ndarray]], Any], *, resign: bool = True
) -> Case:
    """A case that edits the members of the good (dense) file."""

    def make(good: Path, _lazy: Path, out: Path) -> Path:
        meta, arrays = read_members(good)
        fn(meta, arrays)
        meta.pop("checksum") if resign else None
        return write_members(out, meta, arrays, resign=resign)

    return make


def _edit_lazy(fn: Callable[[dict[str, Any], dict[str, np.ndarray]], Any]) -> Case:
    def make(_good: Path, lazy: Path, out: Path) -> Path:
        meta, arrays = read_members(lazy)
        fn(meta, arrays)
        meta.pop("checksum")
        return write_members(out, meta, arrays)

    return make


def _bytes(fn: Callable[[bytes], bytes]) -> Case:
    def make(good: Path, _lazy: Path, out: Path) -> Path:
        out.write_bytes(fn(good.read_bytes()))
        return out

    return make


def _agent0(meta: dict[str, Any]) -> dict[str, Any]:
    agent: dict[str, Any] = meta["agents"][0]
    return agent


def _set_role(role: str, path: str) -> Callable[[dict[str, Any], dict[str, np.ndarray]], None]:
    def fn(meta: dict[str, Any], _a: dict[str, np.ndarray]) -> None:
        _agent0(meta)["components"][role]["class"] = path

    return fn


def _object_member(good: Path, _lazy: Path, out: Path) -> Path:
    meta, arrays = read_members(good)
    q = arrays.pop("agent0.q")
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "|O", "fortran_order": False, "shape": q.shape}
    )
    # pickle opcodes would follow; they are never read
    payload = header.getvalue() + b"\x80\x04\x95" + b"\x00" * 64
    return write_members(out, meta, arrays, resign=False, raw={"agent0.q.npy": payload})


def _negative_header(good: Path, _lazy: Path, out: Path) -> Path:
    meta, arrays = read_members(good)
    q = arrays.pop("agent0.q")
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": (-q.shape[0], q.shape[1])}
    )
    return write_members(
        out, meta, arrays, resign=False, raw={"agent0.q.npy": header.getvalue() + q.tobytes()}
    )


def _duplicate_member(good: Path, _lazy: Path, out: Path) -> Path:
    meta, arrays = read_members(good)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile warns of the duplicate name
        return write_members(
            out, meta, arrays, resign=False, raw={"agent0.q.npy": npy(arrays["agent0.q"])}
        )


def _flip_a_data_byte(data: bytes) -> bytes:
    # a byte inside the compressed data of the largest member: its CRC fails
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        info = max(zf.infolist(), key=lambda i: i.compress_size)
    name_len, extra_len = struct.unpack(
        "<HH", data[info.header_offset + 26 : info.header_offset + 30]
    )
    start = info.header_offset + 30 + name_len + extra_len
    pos = start + info.compress_size // 2
    return data[:pos] + bytes([data[pos] ^ 0xFF]) + data[pos + 1 :]


def _bzip2(good: Path, _lazy: Path, out: Path) -> Path:
    meta, arrays = read_members(good)
    return write_members(out, meta, arrays, resign=False, compression=zipfile.ZIP_BZIP2)


def _json_text(text: bytes) -> Case:
    def make(good: Path, _lazy: Path, out: Path) -> Path:
        _meta, arrays = read_members(good)
        with zipfile.ZipFile(out, "w") as zf:
            zf.writestr("meta.npy", npy(np.frombuffer(text, dtype=np.uint8)))
            for name, a in arrays.items():
                zf.writestr(f"{name}.npy", npy(a))
        return out

    return make


def _two_agents_one_index(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    meta["agents"][1]["index"] = 0


def _nan(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    arrays["agent0.q"][3, 2] = np.nan


def _wrong_shape(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    arrays["agent0.q"] = arrays["agent0.q"][:-1]


def _float32(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    arrays["agent0.q"] = arrays["agent0.q"].astype(np.float32)


def _extra(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    arrays["agent9.q"] = np.zeros((2, 2))


def _missing_array(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    del arrays["agent1.q"]


def _window_too_long(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    _agent0(meta)["components"]["detector"]["state"]["window"] = [0.5] * 10_000


def _bad_param(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    _agent0(meta)["components"]["detector"]["params"]["w"] = -3


def _focus_map_differs(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    _agent0(meta)["focus_map"]["seen"][0] = []


def _seen_bad(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    _agent0(meta)["components"]["focus"]["state"]["seen"][0] = [0]  # its own component


def _expansion_bad(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    _agent0(meta)["expansions"][0]["kind"] = "explode"


def _lazy_keys_unsorted(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    keys = arrays["agent0.level0.keys"]
    arrays["agent0.level0.keys"] = keys[::-1].copy()


def _lazy_key_out_of_range(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    arrays["agent0.level0.keys"][-1] = 10**12


def _lazy_link_bad(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    levels = _agent0(meta)["table"]["levels"]
    assert len(levels) > 1
    levels[1]["link"]["new"] = levels[1]["link"]["old"]


CASES: dict[str, tuple[Case, str]] = {
    # truncated, damaged, not a zip
    "empty file": (_bytes(lambda d: b""), "empty"),
    "truncated to 10 bytes": (_bytes(lambda d: d[:10]), "not an .npz"),
    "truncated at half": (_bytes(lambda d: d[: len(d) // 2]), "not an .npz"),
    "truncated by 30 bytes": (_bytes(lambda d: d[:-30]), "not an .npz"),
    "not a zip": (_bytes(lambda d: b"hello, I am a text file\n" * 20), "not an .npz"),
    "a bare .npy file": (_bytes(lambda d: npy(np.zeros(3))), "not an .npz"),
    "a flipped byte": (_bytes(_flip_a_data_byte), "cannot be read"),
    "bzip2 members": (_bzip2, "unsupported compression"),
    # members
    "zip without meta": (lambda g, lz, out: _no_meta(out, g), "no 'meta' member"),
    "member missing": (_edit(_missing_array), "agent1.q is missing"),
    "extra member": (_edit(_extra), "unexpected members agent9.q"),
    "foreign member name": (
        lambda g, lz, out: _with_raw(g, out, {"../../evil.sh": b"rm -rf /"}),
        "unexpected member",
    ),
    "duplicated member": (_duplicate_member, "more than once"),
    "object array": (_object_member, "only float64, int64 and uint8"),
    "float32 array": (_edit(_float32), "only float64, int64 and uint8"),
    "negative shape in header": (_negative_header, "invalid layout"),
    "shape mismatch": (_edit(_wrong_shape), "agent0.q has shape (624, 5), the JSON says (625, 5)"),
    "NaN in Q": (_edit(_nan), "not finite"),
    # the JSON
    "JSON not UTF-8": (_json_text(b"\xff\xfe{}"), "JSON cannot be read"),
    "JSON not JSON": (_json_text(b"{'format': 'asf-agents'"), "JSON cannot be read"),
    "JSON not an object": (_json_text(b'["asf-agents", 1]'), "not an object"),
    "JSON nested too deeply": (_json_text(b"[" * 100_000 + b"]" * 100_000), "JSON"),
    "JSON huge integer": (
        _json_text(b'{"format": "asf-agents", "version": 1' + b"0" * 5000 + b"}"),
        "JSON cannot be read",
    ),
    "wrong format name": (
        _edit(lambda m, a: m.update(format="asf-results")),
        "not a saved-agents file",
    ),
    "newer format version": (_edit(lambda m, a: m.update(version=2)), "newer asf"),
    "version not an integer": (_edit(lambda m, a: m.update(version="1")), "not an integer"),
    "checksum mismatch (Q)": (
        _edit(lambda m, a: a["agent0.q"].__setitem__((0, 0), 1.5), resign=False),
        "checksum mismatch",
    ),
    "checksum mismatch (JSON)": (
        _edit(lambda m, a: _agent0(m).update(agent_steps=1), resign=False),
        "checksum mismatch",
    ),
    "checksum missing": (_edit(lambda m, a: m.pop("checksum"), resign=False), "checksum entry"),
    "missing key": (_edit(lambda m, a: _agent0(m).pop("table")), "lacks table"),
    "unknown key": (_edit(lambda m, a: _agent0(m).update(colour="red")), "unknown entries colour"),
    "negative size": (
        _edit(lambda m, a: _agent0(m)["table"].update(n_keys=-5)),
        "n_keys must be in [1",
    ),
    "huge number": (
        _edit(lambda m, a: _agent0(m).update(agent_steps=10**400)),
        "agent_steps must be in [0",
    ),
    "infinite number": (
        _edit(lambda m, a: _agent0(m).update(trial=1e999)),
        "trial must be an integer",
    ),
    "no agents": (_edit(lambda m, a: m.update(agents=[])), "no agents"),
    "duplicated agent index": (_edit(_two_agents_one_index), "index 0 appears twice"),
    # components
    "unknown class path": (_edit(_set_role("focus", "asf.nowhere:Focus")), "cannot be imported"),
    "class that does not exist": (
        _edit(_set_role("focus", "asf.strategies:NoSuchFocus")),
        "does not exist",
    ),
    "os:system": (_edit(_set_role("detector", "os:system")), "not a subclass of asf.detectors"),
    "not a subclass": (
        _edit(_set_role("focus", "asf.qtable:DenseTable")),
        "not a subclass of asf.strategies.base.StateFocus",
    ),
    "wrong role": (
        _edit(_set_role("learner", "asf.detectors:DeltaQDetector")),
        "not a subclass of asf.learners",
    ),
    "malformed class path": (_edit(_set_role("focus", "__import__('os')")), "not a 'module:Class'"),
    "invalid parameter": (_edit(_bad_param), "cannot build its detector"),
    "detector state too long": (_edit(_window_too_long), "at most 256 items"),
    "focus state invalid": (_edit(_seen_bad), "cannot restore the state of its focus"),
    "focus map differs": (_edit(_focus_map_differs), "focus_map differs"),
    "expansion malformed": (_edit(_expansion_bad), "kind must be"),
    # lazy tables
    "lazy keys not increasing": (_edit_lazy(_lazy_keys_unsorted), "keys must be increasing"),
    "lazy key out of range": (_edit_lazy(_lazy_key_out_of_range), "keys must be increasing"),
    "lazy link inconsistent": (
        _edit_lazy(_lazy_link_bad),
        "table level 1: its link does not go from 25",
    ),
}


def _no_meta(out: Path, good: Path) -> Path:
    _meta, arrays = read_members(good)
    np.savez(out, **arrays)
    return out


def _with_raw(good: Path, out: Path, raw: Mapping[str, bytes]) -> Path:
    meta, arrays = read_members(good)
    return write_members(out, meta, arrays, resign=False, raw=raw)


def test_there_are_at_least_twenty_kinds() -> None:
    assert len(CASES) >= 20


@pytest.mark.parametrize("case", sorted(CASES))
def test_corrupt_files_are_refused(case: str, good: Path, good_lazy: Path, tmp_path: Path) -> None:
    make, fragment = CASES[case]
    path = make(good, good_lazy, tmp_path / "bad.npz")
    with pytest.raises(Exception) as info:
        load_agents(path)
    assert type(info.value) is AgentFileError, f"{case}: {type(info.value).__name__}: {info.value}"
    message = str(info.value)
    assert str(path) in message
    assert fragment in message, f"{case}: {message}"
    assert "\n" not in message
    assert info.value.path == path
    # the metadata reader refuses it the same way (when the damage is not in the build)
    try:
        saving.read_agent_metadata(path)
    except Exception as exc:
        assert type(exc) is AgentFileError


def test_the_good_files_load(good: Path, good_lazy: Path) -> None:
    # the cases start from files that load
    assert len(load_agents(good)) == 2 and len(load_agents(good_lazy)) == 2
    meta, arrays = read_members(good)
    meta.pop("checksum")
    assert saving._checksum(meta, arrays) == saving.read_agent_metadata(good)["checksum"]["value"]


@given(data=st.data())
@settings(max_examples=60)
def test_property_damaged_bytes_are_refused(
    data: st.DataObject, good: Path, good_lazy: Path, tmp_path_factory: Any
) -> None:
    source = data.draw(st.sampled_from([good, good_lazy]))
    raw = bytearray(source.read_bytes())
    how = data.draw(st.sampled_from(["truncate", "flip", "insert"]))
    if how == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw) - 1))]
    elif how == "flip":
        for _ in range(data.draw(st.integers(1, 4))):
            i = data.draw(st.integers(0, len(raw) - 1))
            raw[i] ^= data.draw(st.integers(1, 255))
    else:
        i = data.draw(st.integers(0, len(raw)))
        raw[i:i] = data.draw(st.binary(min_size=1, max_size=16))
    path = tmp_path_factory.mktemp("bytes") / "damaged.npz"
    path.write_bytes(bytes(raw))
    try:
        loaded = load_agents(path)
    except AgentFileError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc)
    else:  # only the zip's own bookkeeping was hit (a date, padding): the same agents
        assert_same_agents(load_agents(source), loaded)


def _leaves(obj: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [path] if path else []
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += _leaves(v, (*path, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj[:4]):
            out += _leaves(v, (*path, i))
    return out


JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=6,
)


@given(data=st.data())
@settings(max_examples=80)
def test_property_tampered_json_is_refused_or_acts(
    data: st.DataObject, good: Path, good_lazy: Path, tmp_path_factory: Any
) -> None:
    # A tamper that recomputes the checksum: refused with AgentFileError, or agents that act.
    source = data.draw(st.sampled_from([good, good_lazy]))
    meta, arrays = read_members(source)
    meta.pop("checksum")
    for _ in range(data.draw(st.integers(1, 3))):
        where = data.draw(st.sampled_from(_leaves(meta)))
        target = meta
        for k in where[:-1]:
            target = target[k]
        if data.draw(st.booleans()) or not isinstance(target, dict):
            target[where[-1]] = data.draw(JSON_VALUES)
        else:
            del target[where[-1]]
    path = write_members(tmp_path_factory.mktemp("json") / "tampered.npz", meta, arrays)
    try:
        loaded = load_agents(path)
    except AgentFileError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc)
    else:
        greedy(paper_world("b"), loaded)


class Trap:
    """Not a component: building it would record that it ran."""

    ran: ClassVar[list[str]] = []

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        Trap.ran.append("init")

    @classmethod
    def from_context(cls, *args: Any, **kwargs: Any) -> Trap:
        Trap.ran.append("from_context")
        return cls()


def test_a_tampered_class_is_refused_before_anything_is_called(good: Path, tmp_path: Path) -> None:
    meta, arrays = read_members(good)
    meta.pop("checksum")
    # the second agent's focus is the trap: no agent is built before every class is checked
    meta["agents"][1]["components"]["focus"]["class"] = f"{__name__}:Trap"
    path = write_members(tmp_path / "trap.npz", meta, arrays)
    with pytest.raises(AgentFileError, match="not a subclass"):
        load_agents(path)
    assert Trap.ran == []


def test_a_package_that_is_not_imported_stays_so(good: Path, tmp_path: Path) -> None:
    # `this` prints the Zen of Python when imported: a file must not make asf import it.
    assert "this" not in sys.modules
    meta, arrays = read_members(good)
    meta.pop("checksum")
    _agent0(meta)["components"]["focus"]["class"] = "this:Zen"
    path = write_members(tmp_path / "zen.npz", meta, arrays)
    with pytest.raises(AgentFileError, match="package 'this' is not imported"):
        load_agents(path)
    assert "this" not in sys.modules


def test_contracting_focus_checks_its_inner_class() -> None:
    from asf.components import BuildContext
    from asf.strategies import ContractingFocus

    ctx = BuildContext(paper_world("b"), 0)
    with pytest.raises(TypeError, match="not a subclass"):
        ContractingFocus.from_context(ctx, inner="os:system")
    with pytest.raises(ValueError, match="not imported"):
        ContractingFocus.from_context(ctx, inner="antigravity:Fly")
    assert "antigravity" not in sys.modules
    f = ContractingFocus.from_context(ctx, inner="asf.strategies.region:RegionFocus")
    assert isinstance(f.inner, RegionFocus)


def test_paths_that_are_not_files(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        load_agents(tmp_path / "missing.npz")
    with pytest.raises(AgentFileError, match="is a directory"):
        load_agents(tmp_path)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(AgentFileError, match="not a regular file"):
        load_agents(fifo)


def test_a_forged_member_size_is_refused(good: Path, tmp_path: Path) -> None:
    # A central directory that claims a huge uncompressed size (a zip bomb's trick).
    data = bytearray(good.read_bytes())
    with zipfile.ZipFile(io.BytesIO(bytes(data))) as zf:
        info = zf.getinfo("agent0.q.npy")
    # the central directory entry of that member
    name = info.filename.encode()
    start = 0
    while True:
        pos = data.find(b"PK\x01\x02", start)
        assert pos >= 0
        n_len = struct.unpack("<H", data[pos + 28 : pos + 30])[0]
        if data[pos + 46 : pos + 46 + n_len] == name:
            break
        start = pos + 4
    extra_len = struct.unpack("<H", data[pos + 30 : pos + 32])[0]
    extra = data[pos + 46 + n_len : pos + 46 + n_len + extra_len]
    if struct.unpack("<I", data[pos + 24 : pos + 28])[0] == 0xFFFFFFFF:  # zip64: size in extra
        i = 0
        while i < len(extra):
            tag, size = struct.unpack("<HH", extra[i : i + 4])
            if tag == 1:
                off = pos + 46 + n_len + i + 4
                data[off : off + 8] = struct.pack("<Q", 2**40)
                break
            i += 4 + size
    else:
        data[pos + 24 : pos + 28] = struct.pack("<I", 2**31)
    bad = tmp_path / "bomb.npz"
    bad.write_bytes(bytes(data))
    with pytest.raises(AgentFileError, match="claims a size") as info2:
        load_agents(bad)
    assert str(bad) in str(info2.value)


# --- SaveAgents and asf run --save-agents -------------------------------------------------------


def test_save_agents_callback_matches_the_run(tmp_path: Path) -> None:
    spec = RunSpec(world="b", method="asf", n_runs=1, n_trials=30)
    path = tmp_path / "cb.npz"
    record = run_one(spec, 0, [SaveAgents(path, method=spec.method_obj, params=spec.params)])
    loaded = load_agents(path, spec.make_env())
    assert [e.to_dict() for a in loaded for e in a.expansions] == record.expansions
    assert [a.learner.table.n_entries for a in loaded] == record.q_entries
    # the same run in this process, saved by hand: the same agents
    env = spec.make_env()
    agents = make_agents(env, "asf")
    run_trials(env, agents, 30, np.random.default_rng(run_seed(0, 0)), greedy_cap=100)
    assert_same_agents(agents, loaded)


def test_a_failed_run_saves_nothing(tmp_path: Path) -> None:
    cb = SaveAgents(tmp_path / "x" / "f.npz")
    cb.on_run_start(paper_world("a"), make_agents(paper_world("a"), "single"))
    cb.on_run_end(None)
    assert not (tmp_path / "x").exists()


def test_agents_file_name() -> None:
    assert agents_file_name("asf", 0) == "asf-run0.npz"
    assert agents_file_name("pkg.mod:meth", 12) == "pkg.mod_meth-run12.npz"


def test_cli_save_agents(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    argv = ["run", "--world", "b", "--method", "asf", "--runs", "2", "--trials", "30"]
    assert main([*argv, "--workers", "2", "--save-agents", "--out", str(out), "-q"]) == 0
    printed = capsys.readouterr().out
    assert str(out / "agents") in printed
    files = sorted(p.name for p in (out / "agents").iterdir())
    assert files == ["asf-run0.npz", "asf-run1.npz"]
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no temporaries
    results = json.loads((out / "results.json").read_text())
    env = paper_world("b")
    for r in range(2):
        meta = saving.read_agent_metadata(out / "agents" / f"asf-run{r}.npz")
        assert meta["method"]["name"] == "asf"
        loaded = load_agents(out / "agents" / f"asf-run{r}.npz", env)
        run = results["runs"][r]
        assert [a.learner.table.n_entries for a in loaded] == run["q_entries"]
        assert [e.to_dict() for a in loaded for e in a.expansions] == sorted(
            run["expansions"], key=lambda e: (e["agent"], e["trial"], e["step"])
        ) or run["expansions"]
    # the in-process run with the same seed saved the same agents
    spec = RunSpec(world="b", method="asf", n_runs=2, n_trials=30)
    run_one(spec, 1, [SaveAgents(tmp_path / "mine.npz", method=spec.method_obj)])
    assert_same_agents(
        load_agents(tmp_path / "mine.npz"), load_agents(out / "agents" / "asf-run1.npz")
    )
    # without the flag: no agents folder, and the same results
    again = tmp_path / "again"
    assert main([*argv, "--workers", "1", "--out", str(again), "-q"]) == 0
    assert not (again / "agents").exists()
    assert json.loads((again / "results.json").read_text())["runs"] == results["runs"]


def test_cli_save_agents_with_signals_and_an_experiment_file(tmp_path: Path) -> None:
    exp = tmp_path / "exp.toml"
    exp.write_text(
        'runs = 1\ntrials = 20\n[env]\nworld = "b"\n[methods.single]\n[methods.region]\n'
    )
    out = tmp_path / "out"
    code = main(["run", str(exp), "--record-signals", "--save-agents", "--out", str(out), "-q"])
    assert code == 0
    names = sorted(p.name for p in (out / "agents").iterdir())
    assert names == ["region-run0.npz", "single-run0.npz"]
    env = paper_world("b")
    for name in names:
        loaded = load_agents(out / "agents" / name, env)
        assert greedy(env, loaded).steps > 0


def test_remove_partial(tmp_path: Path) -> None:
    saver = SaveAgents.for_runs(tmp_path)
    (tmp_path / ".asf-run0.npz.ab12cd.tmp").write_bytes(b"half")
    (tmp_path / "asf-run1.npz").write_bytes(b"whole")
    assert [p.name for p in saver.remove_partial()] == [".asf-run0.npz.ab12cd.tmp"]
    assert [p.name for p in tmp_path.iterdir()] == ["asf-run1.npz"]
    assert saver(RunSpec(world="a", method="single"), 3)[0].path == tmp_path / "single-run3.npz"  # type: ignore[attr-defined]
