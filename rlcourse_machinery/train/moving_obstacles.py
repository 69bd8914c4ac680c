"""``rlcourse train moving-obstacles``: A2C on the world of moving obstacles (unit 10).

    rlcourse train moving-obstacles --seeds 0 1 2 --save-policy --out rlcourse/data/moving_obstacles --publish

`rlcourse.deep.actor_critic.A2C` (8 environments x 5 steps per update) learns
`rlcourse/MovingObstacles-v0` with its default settings (5 x 5, three obstacles that move
at random, +1 at the goal, -1 for a collision or a step off the grid). Every
`--eval-every` steps the greedy policy plays `--eval-episodes` episodes (seeds 20,000 and
up); the rows (seed, step, mean_return, success, collision) go to the run folder
(`rlcourse_machinery.train._runs`) and, at the end of a successful run, to
``OUT/moving_obstacles.csv`` (the whole file replaced). With ``--save-policy`` the first
seed's model is saved at its best evaluation and published with the log as
``OUT/moving_obstacles_a2c.pt``. ``OUT`` inside ``rlcourse/data/`` needs ``--publish``.
`load_policy()` loads the shipped one.
"""

import sys
import time
from pathlib import Path

import gymnasium as gym
import torch

import rlcourse.envs  # noqa: F401  (registers the ids)
from rlcourse import data
from rlcourse.deep.common import Evaluator
from rlcourse.envs.moving_obstacles import evaluate_outcomes
from rlcourse_machinery import arguments
from rlcourse.errors import UsageError
from rlcourse_machinery.train import _runs
from rlcourse_machinery.train._results import csv_text

NAME = "moving-obstacles"

ENV_ID = "rlcourse/MovingObstacles-v0"
DATA = data.ROOT / "moving_obstacles"
COLUMNS = ["seed", "step", "mean_return", "success", "collision"]


def add_arguments(parser):
    parser.add_argument("--seeds", type=int, action=arguments.SEED, nargs="+", default=[0],
                        help="one run per seed (default: 0)")
    parser.add_argument("--steps", type=int, action=arguments.COUNT, default=200_000,
                        help="environment steps per run (default: 200000)")
    parser.add_argument("--eval-every", type=int, action=arguments.COUNT, default=10_000,
                        help="evaluate every this many steps (default: 10000)")
    parser.add_argument("--eval-episodes", type=int, action=arguments.COUNT, default=200,
                        help="greedy episodes per evaluation (default: 200)")
    _runs.add_arguments(parser, "folder that receives the CSV and the policy at the end")
    parser.add_argument("--save-policy", action="store_true",
                        help="save the first seed's model at its best evaluation")


class OutcomeLogger(Evaluator):
    """A `learn` callback (`rlcourse.deep.common.Evaluator`): every `every` steps the greedy
    policy plays one episode in each of `envs` (seeds 20,000 and up); one row of mean return,
    success and collision rates per evaluation; the model saved at its best mean return."""

    def __init__(self, run_seed, envs, every, save_to=None):
        super().__init__(envs, every, seed=20_000, save_to=save_to)
        self.run_seed, self.rows = run_seed, []

    def evaluate(self, model):
        returns, success, collision = evaluate_outcomes(
            lambda obs: model.predict(obs, deterministic=True)[0], self.envs, self.seed)
        self.rows.append({"seed": self.run_seed, "step": model.num_timesteps,
                          "mean_return": round(float(returns.mean()), 4),
                          "success": round(float(success.mean()), 4),
                          "collision": round(float(collision.mean()), 4)})
        return float(returns.mean())


def run(args):
    files = ["moving_obstacles.csv", *(["moving_obstacles_a2c.pt"] if args.save_policy else [])]
    torch.set_num_threads(1)
    with _runs.Run(NAME, args, args.seeds, files) as run:
        return _train(args, run)


def _train(args, run):
    from rlcourse.deep.actor_critic import A2C

    envs = [gym.make(ENV_ID) for _ in range(args.eval_episodes)]
    rows, summary = [], {}
    for i, seed in enumerate(args.seeds):
        start = time.perf_counter()
        save_to = run.path("moving_obstacles_a2c.pt") if args.save_policy and i == 0 else None
        logger = OutcomeLogger(seed, envs, args.eval_every, save_to)
        A2C(ENV_ID, seed=seed).learn(args.steps, callback=logger, progress_bar=False)
        rows += logger.rows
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
    """The shipped curves (`rlcourse.data.read_csv`, the lectures' reader)."""
    return data.read_csv(Path(path) if path is not None else DATA / "moving_obstacles.csv")
