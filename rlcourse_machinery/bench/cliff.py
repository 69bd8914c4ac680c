"""``rlcourse bench cliff``: SARSA vs Q-learning on cliff walking, S&B Example 6.6 (Fig 6.4).

Both learn with epsilon = 0.1, alpha = 0.5 and gamma = 1 (S&B's settings) for 500 episodes
on Gymnasium's CliffWalking-v1, in `--runs` independent runs. The online return is the
undiscounted return of the epsilon-greedy behaviour itself, averaged over episodes 100-500
and over runs: SARSA learns the safe path and collects about -25 per episode, Q-learning
learns the optimal path along the cliff edge (its greedy return is -13) but falls off it
now and then while exploring, about -50 per episode.

    rlcourse bench cliff [--runs 100] [--episodes 500] [--seed 0] [--json]
"""

import time

import numpy as np

from rlcourse import tabular

from rlcourse_machinery import arguments


TARGETS = {"sarsa_online": (-30.0, -20.0), "q_learning_online": (-60.0, -40.0),
           "q_learning_greedy": -13.0}


def add_arguments(parser):
    parser.add_argument("--runs", type=int, action=arguments.COUNT, default=100,
                        help="independent runs (default 100)")
    parser.add_argument("--episodes", type=int, action=arguments.COUNT, default=500,
                        help="episodes per run (default 500, as S&B)")
    parser.add_argument("--seed", type=int, action=arguments.SEED, default=0,
                        help="seed of the first run; run i uses seed + i (default 0)")
    parser.add_argument("--alpha", type=float, action=arguments.STEP_SIZE, default=0.5,
                        help="step size in (0, 1] (default 0.5)")
    parser.add_argument("--epsilon", type=float, action=arguments.PROBABILITY, default=0.1,
                        help="exploration rate (default 0.1)")


def cliff_walking(runs, episodes, seed=0, alpha=0.5, epsilon=0.1, progress=True):
    """Train SARSA and Q-learning `runs` times; the per-episode returns and greedy paths."""
    model = tabular.ToyTextModel("CliffWalking-v1")
    results = {}
    for name, method in (("sarsa", tabular.sarsa), ("q_learning", tabular.q_learning)):
        start = time.perf_counter()
        learned = tabular.run_many(method, lambda: model, runs, seed=seed, progress=progress,
                                   n_episodes=episodes, alpha=alpha, gamma=1.0,
                                   epsilon=epsilon)
        seconds = time.perf_counter() - start
        paths = [tabular.greedy_path(model, r.policy, max_steps=200) for r in learned]
        results[name] = {"returns": np.array([r.returns for r in learned]),
                         "greedy_returns": np.array([p.total_reward for p in paths]),
                         "paths": paths, "Q": [r.Q for r in learned], "seconds": seconds}
    return results


def run(args):
    first = min(100, args.episodes - 1)
    results = cliff_walking(args.runs, args.episodes, args.seed, args.alpha, args.epsilon)
    out = {}
    for name, result in results.items():
        greedy = result["greedy_returns"]
        out[name] = {
            "online_return": round(float(result["returns"][:, first:].mean()), 3),
            "greedy_return": float(np.median(greedy)),
            "greedy_return_mean": round(float(greedy.mean()), 3),
            "greedy_optimal_runs": round(float(np.mean(greedy == -13)), 3),
            "seconds": round(result["seconds"], 2),
        }
    out["settings"] = {"runs": args.runs, "episodes": args.episodes, "seed": args.seed,
                       "alpha": args.alpha, "epsilon": args.epsilon, "gamma": 1.0,
                       "online_return_over": f"episodes {first + 1}-{args.episodes}"}
    s_low, s_high = TARGETS["sarsa_online"]
    q_low, q_high = TARGETS["q_learning_online"]
    out["targets_met"] = {
        "sarsa_online_in_[-30,-20]": bool(s_low <= out["sarsa"]["online_return"] <= s_high),
        "q_learning_online_in_[-60,-40]":
            bool(q_low <= out["q_learning"]["online_return"] <= q_high),
        "q_learning_greedy_is_-13": out["q_learning"]["greedy_return"] == -13.0,
    }
    return out
