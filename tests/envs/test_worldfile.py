"""World files: parsing, validation (through the command line), round trips, experiments."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asf import cli
from asf._toml import loads
from asf.envs import (
    PEER_WORLDS,
    GridWorld,
    Layout,
    WorldFileError,
    parse_world_file,
    read_world_file,
    to_world_file,
    world,
)
from asf.experiments import RunSpec, read_results
from asf.experiments.experiment import Experiment, experiment_toml, load_experiment
from tests import hyp

E, S, W, N, STAY = range(5)

#: Each agent starts on the other's goal; agents 1 and 2 share a goal; a thin wall.
GOOD = """\
name = "swap-and-share"
description = "each starts on the other's goal, two share one"
grid = [
    "....",
    ".##.",
    "....",
]
walls = [[[0, 1], [0, 2]]]

[[agents]]
start = [0, 0]
goal = [2, 3]

[[agents]]
start = [2, 3]
goal = [0, 0]

[[agents]]
start = [2, 0]
goal = [0, 0]

[rules]
swaps = true
block_other_goals = false
"""


def _main(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def test_a_good_world_file() -> None:
    wf = parse_world_file(GOOD)
    lay = wf.layout
    assert (lay.height, lay.width, lay.n_agents) == (3, 4, 3)
    assert lay.starts == (0, 11, 8) and lay.goals == (11, 0, 0)
    assert lay.walls == frozenset({(1, 2)})
    assert wf.name == "swap-and-share" and wf.rules == {"swaps": True, "block_other_goals": False}
    env = wf.make_env()
    assert env.swaps and not env.block_other_goals and env.state_sizes == (12,) * 3
    env.reset()
    assert env.step([E, STAY, STAY])[0] == (1, 11, 8)
    assert env.step([E, STAY, STAY])[0] == (1, 11, 8)  # the thin wall


def test_grid_as_one_string() -> None:
    text = GOOD.replace(
        'grid = [\n    "....",\n    ".##.",\n    "....",\n]', 'grid = """\n....\n.##.\n....\n"""'
    )
    assert parse_world_file(text).layout == parse_world_file(GOOD).layout


def test_preset_and_rules_table() -> None:
    text = GOOD.replace("[rules]\n", 'preset = "cq"\n[rules]\ncollision_reward = -3\n')
    text = text.replace('preset = "cq"\n[rules]', "[rules]").replace(
        'name = "swap-and-share"', 'name = "swap-and-share"\npreset = "cq"'
    )
    wf = parse_world_file(text)
    env = wf.make_env()
    assert wf.preset == "cq" and env.collision_reward == -3.0 and env.n_actions == (4,) * 3
    assert wf.make_env(rules="default").rules() == GridWorld("0.a").rules() | {
        "block_other_goals": True
    }


def test_to_world_file_round_trips() -> None:
    wf = parse_world_file(GOOD)
    again = parse_world_file(to_world_file(wf.make_env(), name=wf.name))
    assert again.layout == wf.layout and again.make_env().rules() == wf.make_env().rules()
    for name in PEER_WORLDS:
        env = world(name)
        back = parse_world_file(to_world_file(env, preset="cq", name=name))
        assert back.layout == env.layout and back.make_env().rules() == env.rules()
    text = to_world_file("0..a\n1#.b")
    assert parse_world_file(text).layout == Layout.parse("0..a\n1#.b")
    assert "[rules]" not in text


def test_read_world_file(tmp_path: Path) -> None:
    path = tmp_path / "w.toml"
    path.write_text(GOOD, encoding="utf-8")
    assert read_world_file(path).layout == parse_world_file(GOOD).layout
    with pytest.raises(WorldFileError, match="no such world file"):
        read_world_file(tmp_path / "missing.toml")
    with pytest.raises(WorldFileError, match=r"w\.toml"):
        (tmp_path / "w.toml").write_text("grid = 1\n", encoding="utf-8")
        read_world_file(path)


#: (what, world file text, a fragment of the message)
_AGENTS2 = "[[agents]]\nstart = [0, 0]\ngoal = [0, 2]\n[[agents]]\nstart = [1, 0]\ngoal = [1, 2]\n"
BAD = [
    ("not TOML", "grid = [\n", "invalid TOML"),
    ("unknown key", 'grid = ["..."]\ncolour = 1\n' + _AGENTS2, "colour: unknown field"),
    ("no grid", _AGENTS2, "grid: missing"),
    ("grid of wrong type", "grid = 3\n" + _AGENTS2, "grid: expected an array of strings"),
    ("grid row of wrong type", "grid = [1]\n" + _AGENTS2, "grid[0]: expected a string"),
    ("empty grid", "grid = []\n" + _AGENTS2, "grid: empty"),
    ("ragged rows", 'grid = ["...", ".."]\n' + _AGENTS2, "grid row 1: 2 cells"),
    ("unknown character", 'grid = ["...", ".x."]\n' + _AGENTS2, "grid row 1, column 1: unknown"),
    ("too large", 'grid = ["' + "." * 10_001 + '"]\n' + _AGENTS2, "MAX_SIDE"),
    ("no agents", 'grid = ["...", "..."]\n', "agents: missing"),
    ("agents not tables", 'grid = ["...", "..."]\nagents = [1, 2]\n', "agents: expected an array"),
    (
        "unknown agent key",
        'grid = ["...", "..."]\n[[agents]]\nstart = [0, 0]\ngoal = [0, 2]\nspeed = 2\n',
        "agents[0].speed: unknown field",
    ),
    (
        "agent without goal",
        'grid = ["...", "..."]\n[[agents]]\nstart = [0, 0]\n',
        "agents[0].goal: missing",
    ),
    (
        "cell of wrong type",
        'grid = ["...", "..."]\n[[agents]]\nstart = "a1"\ngoal = [0, 2]\n',
        "agents[0].start: expected a cell [row, column]",
    ),
    (
        "cell of three numbers",
        'grid = ["...", "..."]\n[[agents]]\nstart = [0, 0, 1]\ngoal = [0, 2]\n',
        "agents[0].start: expected a cell",
    ),
    (
        "cell outside the grid",
        'grid = ["...", "..."]\n[[agents]]\nstart = [0, 0]\ngoal = [2, 0]\n',
        "agents[0].goal: cell [2, 0] is outside the 2 x 3 grid",
    ),
    (
        "negative cell",
        'grid = ["...", "..."]\n[[agents]]\nstart = [0, -1]\ngoal = [0, 2]\n',
        "agents[0].start: cell [0, -1] is outside",
    ),
    (
        "start on an obstacle",
        'grid = ["#..", "..."]\n[[agents]]\nstart = [0, 0]\ngoal = [0, 2]\n',
        "agents[0].start: cell [0, 0] is an obstacle",
    ),
    (
        "goal on an obstacle",
        'grid = ["..#", "..."]\n[[agents]]\nstart = [0, 0]\ngoal = [0, 2]\n',
        "agents[0].goal: cell [0, 2] is an obstacle",
    ),
    (
        "duplicate starts",
        'grid = ["...", "..."]\n[[agents]]\nstart = [0, 0]\ngoal = [0, 2]\n'
        "[[agents]]\nstart = [0, 0]\ngoal = [1, 2]\n",
        "agents[1].start: cell [0, 0] is agent 0's",
    ),
    (
        "start on its own goal",
        'grid = ["...", "..."]\n[[agents]]\nstart = [0, 0]\ngoal = [0, 0]\n',
        "agents[0].goal: cell [0, 0] is its own start",
    ),
    (
        "walls not an array",
        'grid = ["...", "..."]\nwalls = 1\n' + _AGENTS2,
        "walls: expected an array",
    ),
    (
        "wall not a pair",
        'grid = ["...", "..."]\nwalls = [[[0, 0]]]\n' + _AGENTS2,
        "walls[0]: expected a pair of cells",
    ),
    (
        "wall between non-adjacent cells",
        'grid = ["...", "..."]\nwalls = [[[0, 0], [1, 1]]]\n' + _AGENTS2,
        "walls[0]: cells [0, 0] and [1, 1] are not adjacent",
    ),
    (
        "wall outside the grid",
        'grid = ["...", "..."]\nwalls = [[[0, 0], [0, 5]]]\n' + _AGENTS2,
        "walls[0][1]: cell [0, 5] is outside",
    ),
    (
        "wall twice",
        'grid = ["...", "..."]\nwalls = [[[0, 0], [0, 1]], [[0, 1], [0, 0]]]\n' + _AGENTS2,
        "walls[1]: the wall between",
    ),
    (
        "goal unreachable",
        'grid = [".#.", ".#."]\n' + _AGENTS2,
        "agents[0].goal: cell [0, 2] cannot be reached from its start [0, 0]",
    ),
    (
        "goal walled off",
        'grid = ["...", "..."]\nwalls = [[[0, 1], [0, 2]], [[0, 2], [1, 2]]]\n'
        "[[agents]]\nstart = [0, 0]\ngoal = [0, 2]\n",
        "agents[0].goal: cell [0, 2] cannot be reached",
    ),
    (
        "unknown preset",
        'preset = "fast"\ngrid = ["...", "..."]\n' + _AGENTS2,
        "preset: unknown rule preset 'fast'",
    ),
    (
        "rules not a table",
        'rules = 1\ngrid = ["...", "..."]\n' + _AGENTS2,
        "rules: expected a table",
    ),
    (
        "unknown rule",
        'grid = ["...", "..."]\n' + _AGENTS2 + "[rules]\nteleport = true\n",
        "rules.teleport: unknown rule",
    ),
    (
        "rule of wrong type",
        'grid = ["...", "..."]\n' + _AGENTS2 + '[rules]\nstay = "no"\n',
        "rules.stay: expected true or false",
    ),
    (
        "reward not a number",
        'grid = ["...", "..."]\n' + _AGENTS2 + '[rules]\ngoal_reward = "x"\n',
        "rules.goal_reward: expected a number",
    ),
    (
        "reward not finite",
        'grid = ["...", "..."]\n' + _AGENTS2 + "[rules]\nstep_reward = nan\n",
        "rules.step_reward: expected a finite number",
    ),
    (
        "unknown collision rule",
        'grid = ["...", "..."]\n' + _AGENTS2 + '[rules]\ncollision = "x"\n',
        "rules.collision: expected one of",
    ),
    (
        "name of wrong type",
        'name = 1\ngrid = ["...", "..."]\n' + _AGENTS2,
        "name: expected a string",
    ),
]


def test_at_least_twenty_kinds() -> None:
    assert len(BAD) >= 20 and len({what for what, _, _ in BAD}) == len(BAD)


@pytest.mark.parametrize(("what", "text", "fragment"), BAD, ids=[b[0] for b in BAD])
def test_bad_world_file_is_refused(what: str, text: str, fragment: str) -> None:
    with pytest.raises(WorldFileError) as err:
        parse_world_file(text)
    assert fragment in str(err.value), what
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(("what", "text", "fragment"), BAD, ids=[b[0] for b in BAD])
def test_bad_world_file_exits_2_with_one_line(
    what: str, text: str, fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    assert _main(["run", "--world-file", str(path), "--method", "asf", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert fragment in lines[0] and "bad.toml" in lines[0]
    assert not out.exists()


def test_run_a_world_file(tmp_path: Path) -> None:
    path = tmp_path / "share.toml"
    path.write_text(GOOD, encoding="utf-8")
    out = tmp_path / "out"
    argv = ["run", "--world-file", str(path), "--method", "asf", "--runs", "2", "--trials", "5"]
    assert _main([*argv, "--out", str(out), "--workers", "1"]) == 0
    res = read_results(out / "results.json")
    assert res.layout is None  # no ASCII layout can say this world
    assert res.config["env"] == {"world_text": GOOD, "world_file": str(path)}
    assert res.env["swaps"] is True and res.env["shared_goal"] is False
    written = loads((out / "experiment.toml").read_text(encoding="utf-8"))
    assert written["env"] == {"world_text": GOOD, "world_file": str(path)}
    again = tmp_path / "again"
    assert _main(["run", str(out / "experiment.toml"), "--out", str(again)]) == 0
    assert (again / "results.json").read_bytes() == (out / "results.json").read_bytes()


def test_run_a_peer_world_with_rules(tmp_path: Path) -> None:
    out = tmp_path / "out"
    argv = ["run", "--world", "tunnel2goal", "--method", "single", "--runs", "1", "--trials", "3"]
    assert _main([*argv, "--out", str(out)]) == 0
    res = read_results(out / "results.json")
    assert res.config["env"] == {"world": "tunnel2goal"} and res.env["state_sizes"] == [25, 25]
    out2 = tmp_path / "out2"
    argv = ["run", "--world", "b", "--rules", "cq", "--method", "single", "--runs", "1"]
    assert _main([*argv, "--trials", "3", "--out", str(out2)]) == 0
    res = read_results(out2 / "results.json")
    assert res.config["env"] == {"world": "b", "rules": "cq"}
    assert res.env["n_actions"] == [4, 4] and res.env["state_sizes"] == [21, 21]


def test_run_with_rule_overrides_repeats_from_its_experiment_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    argv = ["run", "--world", "b", "--rules", "goal_reward=100", "--method", "single"]
    assert _main([*argv, "--runs", "2", "--trials", "3", "--out", str(out)]) == 0
    res = read_results(out / "results.json")
    assert res.config["env"] == {"world": "b", "rules": "goal_reward=100"}
    assert res.env["goal_reward"] == 100.0 and res.env["step_reward"] == -1.0
    assert max(max(map(max, r.returns_per_trial or [])) for r in res.runs) > 50  # goal: 100
    written = loads((out / "experiment.toml").read_text(encoding="utf-8"))
    assert written["env"] == {"world": "b", "rules": "goal_reward=100"}
    again = tmp_path / "again"
    assert _main(["run", str(out / "experiment.toml"), "--out", str(again)]) == 0
    assert (again / "results.json").read_bytes() == (out / "results.json").read_bytes()
    capsys.readouterr()
    assert _main([*argv[:4], "goal_reward=lots", *argv[5:], "--out", str(tmp_path / "x")]) == 2
    assert "rule goal_reward must be a finite number, got 'lots'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_rules_not_with_env(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["run", "--env", "tests.cli_envs:corridor", "--rules", "cq", "--method", "single"]
    assert _main([*argv, "--out", str(tmp_path / "o")]) == 2
    assert "--rules applies to grid worlds" in capsys.readouterr().err


def test_experiment_file_names_a_world_file(tmp_path: Path) -> None:
    (tmp_path / "mazes").mkdir()
    (tmp_path / "mazes" / "share.toml").write_text(GOOD, encoding="utf-8")
    exp_path = tmp_path / "exp.toml"
    exp_path.write_text(
        'runs = 1\ntrials = 2\n[env]\nworld_file = "mazes/share.toml"\nrules = "cq"\n'
        "[methods.single]\n",
        encoding="utf-8",
    )
    exp = load_experiment(exp_path)
    (spec,) = exp.specs()
    assert spec.world_text == GOOD and spec.world_file == "mazes/share.toml"
    assert spec.rules == "cq" and spec.make_env().n_actions == (4,) * 3
    again = Experiment.from_dict(loads(experiment_toml([spec]))).specs()
    assert [s.config() for s in again] == [spec.config()]
    with pytest.raises(ValueError, match=r"env\.world_file: cannot read"):
        Experiment.from_dict(
            {"env": {"world_file": "nope.toml"}, "methods": {"single": {}}}, base=tmp_path
        )
    with pytest.raises(ValueError, match="rules does not go with factory"):
        Experiment.from_dict(
            {
                "env": {"factory": "tests.cli_envs:corridor", "rules": "cq"},
                "methods": {"single": {}},
            }
        )


def test_sweep_over_world_files(tmp_path: Path) -> None:
    from asf.experiments.sweep import Sweep

    (tmp_path / "one.toml").write_text(GOOD, encoding="utf-8")
    (tmp_path / "two.toml").write_text(to_world_file("0.a\n1.b"), encoding="utf-8")
    sweep = Sweep.from_dict(
        {
            "runs": 1,
            "trials": 2,
            "env": {"world_file": ["one.toml", "two.toml"]},
            "methods": {"single": {}},
        },
        base=tmp_path,
    )
    assert len(sweep.specs) == 2 and "world_file" in sweep.axes
    assert [s.world_file for s in sweep.specs] == ["one.toml", "two.toml"]
    assert sweep.specs[1].make_env().n_agents == 2
    json.dumps([sweep.coordinates(s) for s in sweep.specs])


def test_runspec_world_text() -> None:
    spec = RunSpec(world_text=GOOD, method="single", n_runs=1, n_trials=2)
    assert spec.env_name == "world" and spec.env_config() == {"world_text": GOOD}
    with pytest.raises(ValueError, match="exactly one"):
        RunSpec(world="a", world_text=GOOD)
    with pytest.raises(ValueError, match="unknown rules"):
        RunSpec(world="a", rules="nope")


# -- an ASCII layout and the world file written from it are the same environment ---------------


@settings(max_examples=60, deadline=None)
@given(spec=hyp.layout_specs(), block=st.booleans(), data=st.data())
def test_layout_and_its_world_file_are_the_same_environment(
    spec: hyp.LayoutSpec, block: bool, data: st.DataObject
) -> None:
    try:
        ascii_env = GridWorld(spec.text, block_other_goals=block)
    except ValueError:  # unreachable under these rules: the world file must refuse it too
        with pytest.raises(WorldFileError):
            parse_world_file(to_world_file(spec.text, rules={"block_other_goals": block}))
        return
    file_env = parse_world_file(to_world_file(ascii_env)).make_env()
    assert file_env.rules() == ascii_env.rules()
    assert file_env.state_sizes == ascii_env.state_sizes
    assert file_env.n_actions == ascii_env.n_actions
    n = ascii_env.n_agents
    actions = data.draw(hyp.action_sequences(n, max_size=40))
    assert file_env.reset() == ascii_env.reset()
    for joint in actions:
        assert file_env.step(list(joint)) == ascii_env.step(list(joint))
        assert file_env.finished == ascii_env.finished
        assert file_env.trial_info() == ascii_env.trial_info()
        if ascii_env.done:
            assert file_env.done
            assert file_env.reset() == ascii_env.reset()


@settings(max_examples=60, deadline=None)
@given(
    spec=hyp.layout_specs(),
    rules=st.fixed_dictionaries(
        {
            "stay": st.booleans(),
            "swaps": st.booleans(),
            "collision": st.sampled_from(["revert", "stay"]),
            "shared_goal": st.booleans(),
            "free_states": st.booleans(),
            "bump_reward": st.sampled_from([-1.0, -4.0]),
            "block_other_goals": st.booleans(),
        }
    ),
    data=st.data(),
)
def test_world_file_keeps_the_rules(
    spec: hyp.LayoutSpec, rules: dict[str, object], data: st.DataObject
) -> None:
    try:
        ascii_env = GridWorld(spec.text, **rules)  # type: ignore[arg-type]
    except ValueError:
        return
    file_env = parse_world_file(to_world_file(ascii_env)).make_env()
    assert file_env.rules() == ascii_env.rules()
    actions = data.draw(hyp.action_sequences(ascii_env.n_agents, ascii_env.n_actions[0]))
    assert file_env.reset() == ascii_env.reset()
    for joint in actions:
        assert file_env.step(list(joint)) == ascii_env.step(list(joint))
        assert file_env.positions == ascii_env.positions
        if ascii_env.done:
            assert file_env.done
            break
