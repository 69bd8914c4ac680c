"""``rlcourse train dqn-grids``: DQN against tabular Q-learning on the robot world and Taxi.

    rlcourse train dqn-grids --env robot --seeds 0 1 2 --out rlcourse/data/dqn_grids --publish
    rlcourse train dqn-grids --env taxi --seeds 0 1 2 --out rlcourse/data/dqn_grids --publish

Both learners see the same problem: question 11's `rlcourse/RobotCollect-v0` or
Gymnasium's `Taxi-v4` (question 12), the same discount, the same number of environment
steps. DQN (`rlcourse.deep.dqn.DQN`, one-hot inputs) and Q-learning
(`rlcourse.tabular.q_learning`, epsilon = 0.1) are scored every `--eval-every` steps by the
mean undiscounted return of their greedy policy, computed exactly on the environment's own
table by `rlcourse.tabular.evaluate` (1,000 episodes for Taxi's random starts, one for the
deterministic robot). The greedy policy of the DQN is read off its network for every state
at once. While it runs the command writes only into its run folder (`rlcourse_machinery.train._runs`);
at the end of a successful run the rows are merged into ``OUT/grids.csv`` (env, method,
seed, step, mean_return), replacing earlier rows of the same env, method and seed. ``OUT``
inside ``rlcourse/data/`` needs ``--publish``.
"""

import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from rlcourse import data
from rlcourse_machinery import arguments
from rlcourse.errors import UsageError
from rlcourse_machinery.train import _runs
from rlcourse_machinery.train._results import csv_text, merger

NAME = "dqn-grids"

DATA = data.ROOT / "dqn_grids"
COLUMNS = ["env", "method", "seed", "step", "mean_return"]

SETTINGS = {
    "robot": dict(id="rlcourse/RobotCollect-v0", steps=20_000, every=500, episodes=1, limit=100,
                  gamma=0.99, alpha=0.5,
                  dqn=dict(learning_rate=1e-3, learning_starts=500, exploration_fraction=0.3,
                           target_update_interval=250)),
    "taxi": dict(id="Taxi-v4", steps=100_000, every=2_500, episodes=1_000, limit=200,
                 gamma=0.99, alpha=0.5,
                 dqn=dict(learning_rate=1e-3, learning_starts=1_000, exploration_fraction=0.3,
                          exploration_final_eps=0.05, target_update_interval=500,
                          buffer_size=100_000)),
}


def add_arguments(parser):
    parser.add_argument("--env", choices=sorted(SETTINGS), required=True, help="the problem")
    parser.add_argument("--methods", nargs="+", choices=["dqn", "q-learning"],
                        default=["q-learning", "dqn"], help="which learners (default: both)")
    parser.add_argument("--seeds", type=int, action=arguments.SEED, nargs="+", default=[0],
                        help="one run per seed (default: 0)")
    parser.add_argument("--steps", type=int, action=arguments.COUNT, default=None,
                        help="environment steps per run (default: robot 20000, taxi 100000)")
    _runs.add_arguments(parser, "folder that receives grids.csv at the end")


def greedy_score(model, policy, settings, seed=0):
    """Mean undiscounted return of a deterministic `policy` (one action per state)."""
    from rlcourse.tabular import evaluate

    return evaluate(model, policy, n_episodes=settings["episodes"], seed=seed,
                    max_steps=settings["limit"]).mean_return


def run_q_learning(settings, seed, timesteps):
    """Q-learning episode by episode, scored whenever another `every` steps have passed."""
    from rlcourse.tabular import ToyTextModel, q_learning

    model = ToyTextModel(gym.make(settings["id"]))
    n_states, n_actions = model.n_states, model.n_actions
    Q = np.zeros((n_states, n_actions))
    rows, steps, next_at, episode = [], 0, settings["every"], 0
    rng_seed = seed
    while steps < timesteps:
        result = q_learning(model, 1, alpha=settings["alpha"], gamma=settings["gamma"],
                            epsilon=0.1, seed=rng_seed + 7919 * episode, Q=Q,
                            max_steps=min(settings["limit"], timesteps - steps))
        Q = result.Q
        steps += int(result.lengths.sum())
        episode += 1
        while steps >= next_at:
            rows.append((next_at, greedy_score(model, Q.argmax(axis=1), settings)))
            next_at += settings["every"]
    return rows


def run_dqn(settings, seed, timesteps):
    from rlcourse.deep.dqn import DQN
    from rlcourse.tabular import ToyTextModel

    env = gym.make(settings["id"])
    model = ToyTextModel(gym.make(settings["id"]))
    states = np.arange(model.n_states)
    rows = []

    def callback(dqn):
        if dqn.num_timesteps % settings["every"] == 0:
            policy = dqn.q_values(states).argmax(axis=1)
            rows.append((dqn.num_timesteps, greedy_score(model, policy, settings)))
        return True

    agent = DQN(env, seed=seed, gamma=settings["gamma"], **settings["dqn"])
    agent.learn(timesteps, callback=callback, progress_bar=False)
    return rows


def run(args):
    settings = SETTINGS[args.env]
    timesteps = args.steps or settings["steps"]
    if timesteps < settings["every"]:
        raise UsageError(f"--steps {timesteps}: {args.env} is evaluated every "
                         f"{settings['every']} steps; give at least {settings['every']}")
    torch.set_num_threads(1)
    with _runs.Run(NAME, args, args.seeds, ["grids.csv"]) as run:
        return _train(args, settings, timesteps, run)


def _train(args, settings, timesteps, run):
    summary, logged = {}, []
    for method in args.methods:
        for seed in args.seeds:
            start = time.perf_counter()
            learner = run_dqn if method == "dqn" else run_q_learning
            rows = learner(settings, seed, timesteps)
            logged += [{"env": args.env, "method": method, "seed": seed, "step": s,
                        "mean_return": round(float(m), 3)} for s, m in rows]
            run.path("grids.csv").write_text(csv_text(logged, COLUMNS))   # finished runs
            summary[f"{method}/{seed}"] = {"final": rows[-1][1] if rows else None,
                                           "seconds": round(time.perf_counter() - start, 1)}
            print(f"{args.env} {method} seed {seed}: {summary[f'{method}/{seed}']}",
                  file=sys.stderr, flush=True)
    run.publish({"grids.csv": merger(logged, COLUMNS, ("env", "method", "seed"),
                                     [(args.env, m, s) for m in args.methods
                                      for s in args.seeds])})
    return summary


def load_curves(path=None):
    """The shipped curves as a list of dicts (numeric seed, step and mean_return)."""
    return data.read_csv(Path(path) if path is not None else DATA / "grids.csv")
