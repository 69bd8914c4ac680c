"""`rlcourse train ALGO --env ID`: the course's agents on any compatible Gymnasium id.

Tiny runs (a few hundred steps) check what a run writes and what is refused; the options'
defaults are the library classes' own."""

import csv
import dataclasses
import inspect
import json

import pytest

from rlcourse_machinery import commands
from rlcourse_machinery.cli import main
from rlcourse_machinery.train import _agents, a2c, dqn, reinforce

MODULES = {"dqn": dqn, "a2c": a2c, "reinforce": reinforce}


def train(capsys, *argv):
    code = main(["train", *argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def rows(folder):
    with open(folder / "progress.csv") as file:
        return list(csv.reader(file))


def test_dqn_on_cartpole_writes_progress_models_and_its_record(tmp_path, capsys):
    from rlcourse.deep.dqn import DQN

    folder = tmp_path / "run"
    code, out, err = train(capsys, "dqn", "--env", "CartPole-v1", "--steps", "600",
                           "--learning-starts", "100", "--eval-every", "300",
                           "--eval-episodes", "2", "--run-dir", str(folder), "--json")
    assert code == 0, err
    table = rows(folder)
    assert tuple(table[0]) == _agents.COLUMNS                 # Stable-Baselines3's names
    assert [row[0] for row in table[1:]] == ["300", "600"]
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["steps"] == 600 and summary["run_dir"] == str(folder)
    assert float(table[-1][5]) == summary["final_eval_mean_reward"]
    record = json.loads((folder / "run.json").read_text())
    assert record["options"]["learning_starts"] == 100 and record["options"]["env"] == "CartPole-v1"
    model = DQN.load(folder / "model.pt")
    assert model.num_timesteps == 600 and model.hyperparameters["learning_starts"] == 100
    assert (folder / "best_model.pt").exists()


@pytest.mark.parametrize("argv", [
    ["a2c", "--env", "Acrobot-v1", "--steps", "400", "--n-envs", "2", "--eval-every", "200"],
    ["reinforce", "--env", "CartPole-v1", "--steps", "300", "--baseline", "--eval-every", "150"],
])
def test_a2c_and_reinforce_train_on_the_id_they_are_given(tmp_path, capsys, argv):
    code, out, err = train(capsys, *argv, "--eval-episodes", "1", "--run-dir", str(tmp_path))
    assert code == 0, err
    table = rows(tmp_path)
    assert len(table) >= 3 and int(table[-1][0]) >= int(argv[argv.index("--steps") + 1])
    assert json.loads((tmp_path / "run.json").read_text())["env"] == argv[2]


@pytest.mark.parametrize("argv, message", [
    (["dqn", "--env", "Pendulum-v1"], "needs a discrete one"),
    (["a2c", "--env", "MountainCarContinuous-v0"], "needs a discrete one"),
    (["reinforce", "--env", "NoSuch-v9"], "cannot make the environment 'NoSuch-v9'"),
    (["dqn", "--env", "CartPole-v1", "--steps", "0"], "--steps must be at least 1"),
    (["dqn", "--env", "CartPole-v1", "--gamma", "2"], "gamma must be a number in [0, 1]"),
    (["a2c", "--env", "CartPole-v1", "--seed", "-1"], "--seed must be a whole number"),
])
def test_what_cannot_train_is_refused_in_one_line_before_any_folder(tmp_path, capsys, argv,
                                                                    message):
    folder = tmp_path / "run"
    code, out, err = train(capsys, *argv, "--run-dir", str(folder))
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not folder.exists()


def test_a_finished_run_is_never_written_over(tmp_path, capsys):
    (tmp_path / "progress.csv").write_text("time/total_timesteps\n5000\n")
    code, out, err = train(capsys, "dqn", "--env", "CartPole-v1", "--run-dir", str(tmp_path))
    assert code == 2 and "already holds a run" in err
    assert (tmp_path / "progress.csv").read_text() == "time/total_timesteps\n5000\n"


@pytest.mark.parametrize("name", commands.GENERIC)
def test_the_options_are_the_library_classes_hyperparameters_with_their_defaults(name):
    from rlcourse.deep.actor_critic import A2C
    from rlcourse.deep.dqn import DQN
    from rlcourse.deep.reinforce import REINFORCE

    cls = {"dqn": DQN, "a2c": A2C, "reinforce": REINFORCE}[name]
    options = MODULES[name].CONFIG
    own = {f.name: f.default for f in dataclasses.fields(options)
           if f.name not in {g.name for g in dataclasses.fields(_agents.RunOptions)}}
    library = {p.name: p.default for p in inspect.signature(cls).parameters.values()
               if p.kind is p.KEYWORD_ONLY and p.name not in (
                   "seed", "verbose", "env_kwargs", "observation_space", "action_space")}
    assert own == library


@pytest.mark.parametrize("name", commands.GENERIC)
def test_the_options_follow_the_command_lines_conventions(name, capsys):
    from tests.test_cli import RETIRED

    import re

    assert main(["train", name, "--help"]) == 0
    options = set(re.findall(r"(--[a-z][a-z-]*)", capsys.readouterr().out)) - {"--no-json"}
    assert {"--env", "--steps", "--seed", "--run-dir", "--eval-every", "--json",
            "--learning-rate"} <= options
    assert not RETIRED & options, RETIRED & options
    assert "--out" not in options           # --out is where results are published
