"""``rlcourse train moving-obstacles``: A2C on question 14's world of moving obstacles.

    rlcourse train moving-obstacles --seeds 0 1 2 --save-policy --out rlcourse/data/moving_obstacles --publish

`rlcourse.deep.actor_critic.A2C` (8 environments x 5 steps per update) learns
`rlcourse/MovingObstacles-v0` with its default settings (5 x 5, three obstacles that move
at random, +1 at the goal, -1 for a collision or a step off the grid). Every
`--eval-every` steps the greedy policy plays `--eval-episodes` episodes (seeds 20,000 and
up); the rows (seed, step, mean_return, success, collision) go to the run folder
(`rlcourse.train._runs`) and, at the end of a successful run, to
``OUT/moving_obstacles.csv`` (the whole file replaced). With ``--save-policy`` the first
seed's model is saved at its best evaluation and published with the log as
``OUT/moving_obstacles_a2c.pt``. ``OUT`` inside ``rlcourse/data/`` needs ``--publish``.
`load_policy()` loads the shipped one.
"""

import csv
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import rlcourse.envs  # noqa: F401  (registers the ids)
from rlcourse.errors import UsageError
from rlcourse.train import _runs
from rlcourse.train._results import csv_text

NAME = "moving-obstacles"
HELP = "train A2C on the moving-obstacles robot world (question 14); log curves"

ENV_ID = "rlcourse/MovingObstacles-v0"
DATA = Path(__file__).resolve().parent.parent / "data" / "moving_obstacles"
COLUMNS = ["seed", "step", "mean_return", "success", "collision"]


def add_arguments(parser):
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="one run per seed")
    parser.add_argument("--timesteps", type=int, default=200_000,
                        help="environment steps per run (default: 200000)")
    parser.add_argument("--eval-every", type=int, default=10_000,
                        help="evaluate every this many steps (default: 10000)")
    parser.add_argument("--eval-episodes", type=int, default=200,
                        help="greedy episodes per evaluation (default: 200)")
    _runs.add_arguments(parser, "folder that receives the CSV and the policy at the end")
    parser.add_argument("--save-policy", action="store_true",
                        help="save the first seed's model at its best evaluation")


def evaluate_outcomes(policy, envs, seed=20_000):
    """Run one episode per env side by side: (returns, reached the goal, collided)."""
    observations = [env.reset(seed=seed + i)[0] for i, env in enumerate(envs)]
    returns = np.zeros(len(envs))
    success = np.zeros(len(envs), dtype=bool)
    collision = np.zeros(len(envs), dtype=bool)
    alive = list(range(len(envs)))
    while alive:
        actions = policy(np.stack([observations[i] for i in alive]))
        still = []
        for i, action in zip(alive, actions):
            observations[i], reward, terminated, truncated, info = envs[i].step(int(action))
            returns[i] += reward
            if terminated:
                collision[i] = info["collision"]
                success[i] = not info["collision"]
            elif not truncated:
                still.append(i)
        alive = still
    return returns, success, collision


def run(args):
    for name in ("timesteps", "eval_every", "eval_episodes"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name.replace('_', '-')} must be a positive integer")
    torch.set_num_threads(1)
    with _runs.Run(NAME, args, args.seeds) as run:
        return _train(args, run)


def _train(args, run):
    from rlcourse.deep.actor_critic import A2C

    envs = [gym.make(ENV_ID) for _ in range(args.eval_episodes)]
    rows, summary = [], {}
    for i, seed in enumerate(args.seeds):
        start, best, next_at = time.perf_counter(), -np.inf, args.eval_every
        save_to = run.path("moving_obstacles_a2c.pt") if args.save_policy and i == 0 else None

        def callback(model):
            nonlocal best, next_at
            if model.num_timesteps < next_at:
                return True
            while next_at <= model.num_timesteps:
                next_at += args.eval_every
            returns, success, collision = evaluate_outcomes(
                lambda obs: model.predict(obs, deterministic=True)[0], envs)
            rows.append({"seed": seed, "step": model.num_timesteps,
                         "mean_return": round(float(returns.mean()), 4),
                         "success": round(float(success.mean()), 4),
                         "collision": round(float(collision.mean()), 4)})
            if save_to is not None and returns.mean() > best:
                best = returns.mean()
                model.save(save_to)
            return True

        A2C(ENV_ID, seed=seed).learn(args.timesteps, callback=callback, progress_bar=False)
        run.path("moving_obstacles.csv").write_text(csv_text(rows, COLUMNS))  # finished seeds
        last = rows[-1]
        summary[str(seed)] = {**{k: last[k] for k in ("mean_return", "success", "collision")},
                              "seconds": round(time.perf_counter() - start, 1)}
        print(f"seed {seed}: {summary[str(seed)]}", file=sys.stderr, flush=True)
    files = {"moving_obstacles.csv": csv_text(rows, COLUMNS)}
    if run.path("moving_obstacles_a2c.pt").exists():
        files["moving_obstacles_a2c.pt"] = run.path("moving_obstacles_a2c.pt")
    run.publish(files)
    return summary


def load_policy(path=None):
    """The shipped A2C policy for `rlcourse/MovingObstacles-v0`."""
    from rlcourse.deep.actor_critic import A2C

    path = Path(path) if path is not None else DATA / "moving_obstacles_a2c.pt"
    if not path.exists():
        raise UsageError(f"no shipped policy at {path}: run `rlcourse train moving-obstacles "
                         f"--seeds 0 --save-policy --out {path.parent} --publish`")
    return A2C.load(path)


def load_curves(path=None):
    path = Path(path) if path is not None else DATA / "moving_obstacles.csv"
    with open(path, newline="") as file:
        return [{k: (int(v) if k in ("seed", "step") else float(v)) for k, v in r.items()}
                for r in csv.DictReader(file)]
