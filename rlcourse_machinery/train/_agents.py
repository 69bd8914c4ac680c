"""``rlcourse train ALGO --env ID``: one of the course's agents on any compatible Gymnasium id.

Each algorithm's module (`dqn`, `a2c`, `reinforce` in this package) holds one dataclass of
options: the run's own (`RunOptions`: env, steps, seed, run folder, evaluation) and the
algorithm's hyperparameters, with the library class's defaults (tests/test_train_agents.py
checks that they agree). tyro makes the command line from it, so ``rlcourse train dqn
--help`` lists every hyperparameter with its default and its line of documentation.

A run works in its folder (``--run-dir``, by default ``runs/ALGO-ENV-seedN``):

- ``progress.csv``: one row per evaluation, in Stable-Baselines3's column names
  (``time/total_timesteps``, ``rollout/ep_rew_mean`` over the last 100 training episodes,
  ``eval/mean_reward`` of ``--eval-episodes`` deterministic episodes, ...), written as it
  goes, so a plot can follow a run;
- ``best_model.pt`` (the best evaluation's model) and, at the end, ``model.pt``;
- ``run.json``: the command line, the options, the commit, the packages' versions, the CPU,
  wall and CPU seconds.

A folder that already holds a run is never written over: give another ``--run-dir``.
"""

import csv
import dataclasses
import json
import os
import sys
import time
from collections import deque
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rlcourse.deep.common import Evaluator
from rlcourse.deep.episodes import run_episodes
from rlcourse.errors import UsageError
from rlcourse_machinery.train import _runs

COLUMNS = ("time/total_timesteps", "time/episodes", "time/time_elapsed", "time/fps",
           "rollout/ep_rew_mean", "eval/mean_reward", "eval/std_reward", "eval/mean_ep_length")


@dataclasses.dataclass
class RunOptions:
    env: str
    """Gymnasium id of the environment, e.g. CartPole-v1 (discrete actions)"""
    steps: int = 50_000
    """environment steps to train for"""
    seed: int = 0
    """seed of the agent, its environment and the first evaluation episode"""
    run_dir: Path | None = None
    """the run's folder (progress.csv, models, run.json); default runs/ALGO-ENV-seedN"""
    eval_every: int = 5_000
    """environment steps between evaluations (a row of progress.csv each)"""
    eval_episodes: int = 10
    """deterministic episodes per evaluation, seeds 10000, 10001, ..."""
    threads: int = 1
    """torch CPU threads"""
    json: bool = False
    """print the run's summary as one JSON object on the last line"""


def check_env(algorithm: str, env_id: str):
    """The environment `env_id`, made; a one-line UsageError if it is unknown or its spaces do
    not suit the course's discrete-action agents."""
    try:
        env = gym.make(env_id)
    except Exception as error:     # unknown id, a missing extra, a wrong version
        raise UsageError(f"cannot make the environment {env_id!r} ({type(error).__name__}: "
                         f"{str(error).splitlines()[0] if str(error) else ''}); give a "
                         "registered Gymnasium id such as CartPole-v1") from None
    action, observation = env.action_space, env.observation_space
    if not isinstance(action, spaces.Discrete):
        env.close()
        raise UsageError(f"{env_id} has the action space {action}; {algorithm} needs a "
                         "discrete one (CartPole-v1, Acrobot-v1, LunarLander-v3, ...)")
    flat_box = isinstance(observation, spaces.Box) and len(observation.shape) == 1
    if not (flat_box or isinstance(observation, spaces.Discrete)):
        env.close()
        raise UsageError(f"{env_id} has the observation space {observation}; {algorithm} "
                         "takes a vector (a 1-D Box) or a Discrete state")
    return env


def run_folder(options: RunOptions, algorithm: str) -> Path:
    folder = options.run_dir or Path("runs") / f"{algorithm}-{options.env}-seed{options.seed}"
    folder = Path(folder)
    if folder.exists() and any((folder / name).exists()
                               for name in ("progress.csv", "run.json", "model.pt")):
        raise UsageError(f"{folder} already holds a run; give another --run-dir (nothing "
                         "was written)")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


class Progress(Evaluator):
    """A `learn` callback (`rlcourse.deep.common.Evaluator`): every `every` environment steps,
    evaluate the deterministic policy on `episodes` episodes (seeds 10000, 10001, ...), save
    the best model to best_model.pt and append a row to progress.csv."""

    def __init__(self, env_id, folder: Path, every: int, episodes: int):
        super().__init__([gym.make(env_id) for _ in range(episodes)], every=every,
                         seed=10_000, save_to=folder / "best_model.pt")
        self.folder, self.rows = folder, []
        with open(folder / "progress.csv", "w", newline="") as file:
            csv.writer(file).writerow(COLUMNS)

    def evaluate(self, model) -> float:
        episodes = run_episodes(self.envs, lambda obs: model.predict(obs, deterministic=True)[0],
                                [self.seed + i for i in range(len(self.envs))])
        returns = np.array([episode.running_return for episode in episodes])
        seconds = time.perf_counter() - self.start
        returns_so_far = training_returns(model)
        recent = deque(returns_so_far, maxlen=100)
        row = {"time/total_timesteps": model.num_timesteps,
               "time/episodes": len(returns_so_far),
               "time/time_elapsed": round(seconds, 2),
               "time/fps": int(model.num_timesteps / max(seconds, 1e-9)),
               "rollout/ep_rew_mean": float(np.mean(recent)) if recent else "",
               "eval/mean_reward": float(returns.mean()),
               "eval/std_reward": float(returns.std()),
               "eval/mean_ep_length": float(np.mean([len(e) for e in episodes]))}
        self.rows.append(row)
        with open(self.folder / "progress.csv", "a", newline="") as file:
            csv.writer(file).writerow([row[column] for column in COLUMNS])
        return row["eval/mean_reward"]

    def final(self, model) -> None:
        """Evaluate the final policy too, unless the last evaluation was at this step."""
        if not self.steps or self.steps[-1] != model.num_timesteps:
            self.next_at = model.num_timesteps
            self(model)


def training_returns(model) -> list:
    """The return of every finished training episode (REINFORCE keeps them in its history)."""
    if hasattr(model, "episode_returns"):
        return list(model.episode_returns)
    return [entry["return"] for entry in model.history]


def main(algorithm: str, config_type, build, argv, learn=None) -> int:
    """Parse `argv` into `config_type` with tyro, train ``build(config, env)`` and report.
    `learn(model, steps, callback)` trains (default: ``model.learn(steps, callback, False)``)."""
    import tyro

    prog = f"rlcourse train {algorithm}"
    try:
        config = tyro.cli(config_type, args=argv, prog=prog,
                          description=(sys.modules[config_type.__module__].__doc__ or "")
                          .split("\n\n")[0])
    except SystemExit as stop:
        return stop.code
    try:
        return _train(algorithm, config, build, learn, prog)
    except UsageError as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 2


def _train(algorithm, config, build, learn, prog) -> int:
    import torch

    for name in ("steps", "eval_every", "eval_episodes", "threads"):
        if getattr(config, name) < 1:
            raise UsageError(f"--{name.replace('_', '-')} must be at least 1, got "
                             f"{getattr(config, name)}")
    if config.seed < 0:
        raise UsageError(f"--seed must be a whole number >= 0, got {config.seed}")
    env = check_env(algorithm, config.env)
    torch.set_num_threads(config.threads)
    command = " ".join([prog, *sys.argv[3:]]) if sys.argv[1:3] == ["train", algorithm] \
        else prog
    wall, cpu = time.perf_counter(), time.process_time()
    try:
        model = build(config, env)
    except (ValueError, TypeError) as error:      # a hyperparameter the library refuses
        raise UsageError(str(error)) from None
    folder = run_folder(config, algorithm)        # made only once everything is accepted
    progress = Progress(config.env, folder, config.eval_every, config.eval_episodes)
    if learn is None:
        model.learn(config.steps, callback=progress, progress_bar=False)
    else:
        learn(model, config.steps, progress)
    progress.final(model)                          # the final policy is always evaluated
    model.save(folder / "model.pt")
    summary = {
        "algorithm": algorithm, "env": config.env, "steps": model.num_timesteps,
        "episodes": len(training_returns(model)), "run_dir": str(folder),
        "final_eval_mean_reward": progress.rows[-1]["eval/mean_reward"],
        "best_eval_mean_reward": progress.best,
        "wall_seconds": round(time.perf_counter() - wall, 1),
        "cpu_seconds": round(time.process_time() - cpu, 1)}
    commit, changed = _runs.git_commit()
    record = {"command": command, "options": _jsonable(dataclasses.asdict(config)),
              "commit": commit, "uncommitted_changes": changed,
              "packages": _runs.package_versions(), "cores": os.cpu_count(), **summary}
    _runs.write_atomic(folder / "run.json", json.dumps(record, indent=1) + "\n")
    if config.json:
        print(json.dumps(summary))
    else:
        print(f"{algorithm} on {config.env}: {summary['steps']} steps, "
              f"{summary['episodes']} episodes, final evaluation "
              f"{summary['final_eval_mean_reward']:.1f} (best {progress.best:.1f}); "
              f"{folder}/progress.csv")
    return 0


def _jsonable(options: dict) -> dict:
    return {key: str(value) if isinstance(value, Path) else
            list(value) if isinstance(value, tuple) else value for key, value in options.items()}


def hyperparameters(config, run_type=RunOptions) -> dict:
    """The algorithm's own fields of `config`: every field that RunOptions does not have."""
    own = {field.name for field in dataclasses.fields(run_type)}
    return {field.name: getattr(config, field.name) for field in dataclasses.fields(config)
            if field.name not in own}
