"""``asf replay`` and :mod:`asf.experiments.replay`: greedy trials of trained agents as GIFs."""

from __future__ import annotations

import itertools
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from asf import load_agents
from asf.agent import Agent
from asf.cli import _main
from asf.envs import GridWorld, paper_world
from asf.envs.base import MultiAgentEnv, StepResult
from asf.experiments import PlotDependencyError, read_results
from asf.experiments.replay import (
    ReplayError,
    check_output,
    draw_replay,
    draw_strip,
    greedy_trajectory,
    replay_source,
    strip_frames,
)
from asf.experiments.runner import _trial
from asf.rng import UniformStream
from tests import extras

PIL = extras.need("PIL.Image")
extras.need("matplotlib")

#: A seed whose run of 40 trials ends with a greedy trial that reaches both goals.
RUN_ARGS = ["--world", "b", "--method", "asf", "--runs", "1", "--trials", "40", "--seed", "1"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("replay") / "b-asf"
    assert (
        _main(["run", *RUN_ARGS, "--save-agents", "--workers", "1", "--out", str(out), "-q"]) == 0
    )
    assert (out / "agents" / "asf-run0.npz").is_file()
    return out


class _Recorder(MultiAgentEnv):
    """A grid world that notes its positions after every reset and step."""

    def __init__(self, env: GridWorld) -> None:
        self.env = env
        self.n_agents, self.n_actions, self.state_sizes = (
            env.n_agents,
            env.n_actions,
            env.state_sizes,
        )
        self.seen: list[tuple[int, ...]] = []

    def reset(self, rng: np.random.Generator | None = None) -> tuple[int, ...]:
        joint = self.env.reset(rng)
        self.seen = [self.env.positions]
        return joint

    def step(self, actions: Sequence[int]) -> StepResult:
        out = self.env.step(actions)
        self.seen.append(self.env.positions)
        return out

    @property
    def finished(self) -> Sequence[bool]:
        return self.env.finished

    def trial_info(self) -> dict[str, float]:
        return self.env.trial_info()


def _runner_greedy(env: GridWorld, agents: list[Agent], seed: int, cap: int) -> tuple[object, list]:
    rec_env = _Recorder(env)
    rng = np.random.default_rng(seed)
    trial = max(a.trial for a in agents) + 1
    rec = _trial(rec_env, agents, trial, rng, UniformStream(rng), cap, False)
    return rec, rec_env.seen


def _frames(path: Path) -> list[bytes]:
    with PIL.open(path) as im:
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(im.convert("RGB").tobytes())
        return frames


def test_replay_of_saved_agents_is_the_runners_greedy_trial(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gif, strip = tmp_path / "x.gif", tmp_path / "x.png"
    assert _main(["replay", str(trained), "--out", str(gif), "--strip", str(strip)]) == 0
    printed = capsys.readouterr().out
    assert "saved agents" in printed and "2/2 agents at their goals" in printed
    env = paper_world("b")
    agents = load_agents(trained / "agents" / "asf-run0.npz", env)
    traj = greedy_trajectory(env, agents, np.random.default_rng(0), 100)
    assert traj.success and traj.steps > 1
    frames = _frames(gif)
    assert len(frames) == traj.steps + 1
    assert all(a != b for a, b in itertools.pairwise(frames))
    assert len(set(traj.positions)) > 1  # the agents move
    with PIL.open(strip) as im:
        assert im.format == "PNG" and im.width > im.height
    # the runner's own greedy trial, with a generator of the same seed: the same cells
    again = load_agents(trained / "agents" / "asf-run0.npz", env)
    rec, seen = _runner_greedy(env, again, 0, 100)
    assert seen == traj.positions
    assert (rec.steps, rec.returns, rec.reached, rec.collisions) == (  # type: ignore[attr-defined]
        traj.steps,
        traj.returns,
        traj.reached,
        traj.n_collisions,
    )
    # and the results file's greedy trial (no ties on the greedy path: any generator)
    greedy = read_results(trained / "results.json").runs[0].greedy
    assert greedy is not None
    assert (greedy["steps"], greedy["returns"]) == (traj.steps, traj.returns)
    assert not list(tmp_path.glob(".*tmp*"))


def test_replay_from_a_results_file_runs_the_run_again(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "no-agents"
    folder.mkdir()
    shutil.copy(trained / "results.json", folder / "results.json")
    gif = tmp_path / "y.gif"
    assert _main(["replay", str(folder), "--out", str(gif)]) == 0
    assert "run again from results.json" in capsys.readouterr().out
    src = replay_source(folder, 0)
    assert src.agents_file is None and src.reproduced
    traj = greedy_trajectory(src.env, src.agents, np.random.default_rng(0), src.spec.greedy_cap)
    saved = replay_source(trained, 0)
    assert saved.agents_file is not None
    same = greedy_trajectory(saved.env, saved.agents, np.random.default_rng(0), 100)
    assert traj == same
    assert len(_frames(gif)) == traj.steps + 1


def test_collisions_are_recorded_per_step() -> None:
    env = GridWorld("0.1\na.b")  # both step onto the middle cell: a collision
    from asf.experiments import make_agents

    agents = make_agents(env, "single")
    for ag in agents:  # east for agent 0, west for agent 1, everywhere
        table = ag.learner.table
        for key in range(table.n_keys):
            table[key][0 if ag.index == 0 else 2] = 1.0
    traj = greedy_trajectory(env, agents, np.random.default_rng(0), 3)
    assert traj.steps == 3 and traj.collisions == [(0, 1)] * 3 and traj.n_collisions == 3
    assert traj.positions == [(0, 2)] * 4


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["replay", "{tmp}/nothing"], "does not exist"),
        (["replay", "{dir}", "--run", "3"], "no run 3 in the results file; it holds runs 0 to 0"),
        (["replay", "{dir}", "--run", "-1"], "must be an integer >= 0"),
        (["replay", "{dir}", "--out", "{tmp}/x.avi"], ".gif, .mp4"),
        (["replay", "{dir}", "--strip", "{tmp}/x.gif"], ".png, .svg, .pdf"),
        (["replay", "{dir}", "--out", "{tmp}/no/x.gif"], "does not exist"),
        (["replay", "{tmp}"], "holds no results file"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    trained: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    argv: list[str],
    message: str,
) -> None:
    args = [a.format(tmp=tmp_path, dir=trained) for a in argv]
    try:
        status = _main(args)
    except SystemExit as exc:  # argparse's own errors (--run -1)
        status = exc.code  # type: ignore[assignment]
    assert status == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and message in err
    assert err.startswith("asf replay: error:")
    assert not list(tmp_path.glob("*.gif"))


def test_not_a_grid_world_and_bad_paths(tmp_path: Path) -> None:
    env = paper_world("a")
    from asf.experiments import make_agents

    traj = greedy_trajectory(env, make_agents(env, "single"), np.random.default_rng(0), 2)

    class Other(_Recorder):
        pass

    with pytest.raises(ReplayError, match="grid worlds"):
        draw_replay(Other(env), traj, tmp_path / "a.gif")
    with pytest.raises(ReplayError, match=r"\.gif, \.mp4"):
        check_output(tmp_path / "a.webm")
    with pytest.raises(ReplayError, match="1 to 50 frames"):
        draw_strip(env, traj, tmp_path / "s.png", 0)
    assert strip_frames(12, 5) == [0, 3, 6, 9, 12] and strip_frames(1, 5) == [0, 1]
    assert not list(tmp_path.iterdir())


def test_missing_matplotlib_names_the_plot_extra(
    trained: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    env = paper_world("a")
    from asf.experiments import make_agents

    traj = greedy_trajectory(env, make_agents(env, "single"), np.random.default_rng(0), 2)
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(PlotDependencyError, match=r"asf-marl\[plot\]"):
        draw_replay(env, traj, tmp_path / "a.gif")
    assert _main(["replay", str(trained), "--out", str(tmp_path / "a.gif")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "plot" in err
    assert not list(tmp_path.iterdir())


def test_importing_asf_and_its_cli_does_not_import_matplotlib() -> None:
    code = "import sys, asf, asf.cli, asf.experiments.replay; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
