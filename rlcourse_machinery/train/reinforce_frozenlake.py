"""REINFORCE on FrozenLake 4x4, not slippery (unit 08): learning rates and return variants.

    rlcourse train reinforce-frozenlake --out rlcourse/data/reinforce --publish

Unit 08's first algorithm is REINFORCE with the *total* episode return as every step's weight,
no discount, a linear softmax policy on the one-hot state, Adam, one update per episode and
500 episodes: ``REINFORCE(env, returns="total", gamma=1.0, hidden_sizes=())``. This command
trains it for each learning rate in ``--lrs`` and each seed, and then the variants in
`VARIANTS` at learning rate 0.01, and records for every run:

* ``greedy``: 1 if the greedy policy (the argmax at every step) reaches
  the goal, else 0 (the lake is deterministic, so one episode decides);
* ``greedy_loop_state``: the state where the greedy walk loops until the step limit (a
  "stuck" policy), or null if it ends in the goal or a hole;
* ``sampled``: the success rate of the stochastic policy over 100 episodes;
* ``train_successes``: successful training episodes in each block of 50.
"""

import sys
import time

import gymnasium as gym
import numpy as np
import torch

from rlcourse_machinery import arguments
from rlcourse.deep.common import evaluate_policy
from rlcourse.deep.reinforce import REINFORCE
from rlcourse.errors import UsageError
from rlcourse_machinery.train import _runs
from rlcourse_machinery.train._results import publish_json

NAME = "reinforce-frozenlake"

SEED_ALGORITHM = dict(returns="total", gamma=1.0, hidden_sizes=(), normalize=False,
                      baseline=False, batch_episodes=1, optimizer="adam")
VARIANTS = {
    "total return, gamma 1": dict(SEED_ALGORITHM),
    "reward-to-go, gamma 0.9": {**SEED_ALGORITHM, "returns": "reward_to_go", "gamma": 0.9},
    "reward-to-go, gamma 0.9, baseline": {**SEED_ALGORITHM, "returns": "reward_to_go",
                                          "gamma": 0.9, "baseline": True, "baseline_lr": 0.1},
}
BLOCK = 50
FILE = "frozenlake.json"


def make_env():
    return gym.make("FrozenLake-v1", is_slippery=False)


def greedy_walk(agent, env):
    """The greedy policy's walk from the start: (states visited, reached the goal)."""
    state, _ = env.reset(seed=0)
    states, total = [int(state)], 0.0
    while True:
        action = agent.act(np.array([state]), deterministic=True)[0]
        state, reward, terminated, truncated, _ = env.step(int(action))
        states.append(int(state))
        total += reward
        if terminated or truncated:
            return states, total > 0, truncated


def train_run(learning_rate, seed, episodes=500, **config):
    """One run of REINFORCE on the non-slippery lake; the measurements listed above (the
    learning rate recorded as ``"lr"``, the key of the shipped file)."""
    env = make_env()
    agent = REINFORCE(env, learning_rate=learning_rate, seed=seed, **{**SEED_ALGORITHM, **config})
    agent.learn(total_episodes=episodes, progress_bar=False)
    states, reached, looped = greedy_walk(agent, make_env())
    returns = np.array([h["return"] for h in agent.history])
    return {"lr": learning_rate, "seed": seed, "greedy": int(reached),
            "greedy_loop_state": states[-1] if looped else None,
            "sampled": float(evaluate_policy(agent, make_env(), 100, deterministic=False,
                                             seed=1000).mean()),
            "train_successes": returns.reshape(-1, BLOCK).sum(axis=1).astype(int).tolist()}


def add_arguments(parser):
    parser.add_argument("--lrs", type=float, action=arguments.POSITIVE, nargs="+",
                        default=[0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0],
                        help="learning rates of the sweep (default: 0.001 0.003 0.01 0.03 "
                             "0.1 0.3 1.0)")
    parser.add_argument("--variant-lr", type=float, action=arguments.POSITIVE, default=0.01,
                        help="learning rate of the variant comparison (0.01)")
    parser.add_argument("--seeds", type=int, nargs="+", action=arguments.SEED,
                        default=list(range(12)),
                        help="one run per seed and setting (default: 0 1 ... 11)")
    parser.add_argument("--episodes", type=int, action=arguments.COUNT, default=500,
                        help="episodes per run (500)")
    _runs.add_arguments(parser, f"folder that receives {FILE} at the end of the run")


def run(args):
    if args.episodes % BLOCK:
        raise UsageError(f"--episodes must be a multiple of {BLOCK}, got {args.episodes}")
    torch.set_num_threads(1)
    with _runs.Run(NAME, args, args.seeds, [FILE]) as run:
        start = time.perf_counter()
        result = {"episodes": args.episodes, "block": BLOCK, "variant_lr": args.variant_lr,
                  "lr_sweep": [], "variants": {}}
        for lr in args.lrs:
            for seed in args.seeds:
                result["lr_sweep"].append(train_run(lr, seed, args.episodes))
            runs = [r for r in result["lr_sweep"] if r["lr"] == lr]
            print(f"lr {lr}: greedy {np.mean([r['greedy'] for r in runs]):.2f}, sampled "
                  f"{np.mean([r['sampled'] for r in runs]):.3f}", file=sys.stderr)
        for name, config in VARIANTS.items():
            if config == SEED_ALGORITHM and args.variant_lr in args.lrs:  # already trained
                runs = [r for r in result["lr_sweep"] if r["lr"] == args.variant_lr]
            else:
                runs = [train_run(args.variant_lr, seed, args.episodes, **config)
                        for seed in args.seeds]
            result["variants"][name] = {"config": config, "runs": runs}
            print(f"{name}: greedy {np.mean([r['greedy'] for r in runs]):.2f}, sampled "
                  f"{np.mean([r['sampled'] for r in runs]):.3f}", file=sys.stderr)
        result["seconds"] = round(time.perf_counter() - start, 1)
        return publish_json(run, FILE, result)
