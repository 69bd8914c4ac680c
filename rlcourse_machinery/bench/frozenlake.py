"""``rlcourse bench frozenlake``: Q-learning and SARSA on slippery FrozenLake, 4x4 and 8x8.

Each method learns on FrozenLake-v1 (4x4, time limit 100 steps) and FrozenLake8x8-v1 (8x8,
200 steps), both slippery, with the settings in `SETTINGS`: a fixed number of episodes, a
step size decaying linearly, and epsilon decaying from 1 (linearly to 0 for Q-learning,
harmonically for SARSA). Training steps the
environment's own table (`rlcourse.tabular.ToyTextModel`: the same trajectories as
``gymnasium.make`` for the same seed, faster). The learned greedy policy is then evaluated
on 10,000 seeded episodes, and compared with the optimum: the best success probability
within the time limit, computed by finite-horizon value iteration on ``env.unwrapped.P``
(0.744 and 0.913). A learned table gives a *stationary* policy, which cannot use the clock;
`stationary_optimum` is the success of value iteration's policy for the same gamma, the
best a perfect learner with these settings could reach.

Targets: success at least 0.72 (4x4) and 0.88 (8x8), each trained in at most 30 s.
`success` is an estimate from 10,000 episodes (standard error about 0.004, reported), so
it can come out a little above the exact `optimum`. `seconds` is wall-clock training time
and `cpu_seconds` the process's CPU time: on a shared machine the first can be several
times the second.

    rlcourse bench frozenlake [--seed 0] [--json]
"""

import sys
import time

from rlcourse import policies, tabular
from rlcourse.tabular import toytext

from rlcourse_machinery import arguments
from rlcourse.errors import UsageError


MAPS = toytext.FROZENLAKE_MAPS           # the maps, the optimum: one home, in the library
TARGETS = {"4x4": 0.72, "8x8": 0.88}
SECONDS_TARGET = 30.0

# episodes, gamma, the step size falling linearly from alpha[0] to alpha[1] over `decay` of
# the episodes, and epsilon: ("linear", fraction) falls from 1 to 0 over that fraction of the
# episodes; ("harmonic", c) is c / (c + episode), GLIE. Q-learning learns the greedy policy's
# values whatever it does, so it can stop exploring; SARSA learns the values of what it
# does, and its non-greedy values go stale unless exploration fades slowly. On 8x8 over
# seeds 0-4, SARSA's greedy policy succeeds in 0.853-0.879 of 10,000 episodes with the
# linear schedule and in 0.859-0.894 with the harmonic one (higher on 4 of the 5 seeds):
# rlcourse/data/frozenlake/sarsa_schedules.json, from `rlcourse train sarsa-schedules`.
SETTINGS = {
    ("q_learning", "4x4"): dict(episodes=20_000, gamma=0.99, alpha=(0.1, 0.01), decay=0.8,
                                epsilon=("linear", 0.8)),
    ("sarsa", "4x4"): dict(episodes=20_000, gamma=0.99, alpha=(0.1, 0.01), decay=1.0,
                           epsilon=("harmonic", 1000)),
    ("q_learning", "8x8"): dict(episodes=30_000, gamma=0.995, alpha=(0.1, 0.01), decay=0.8,
                                epsilon=("linear", 0.8)),
    ("sarsa", "8x8"): dict(episodes=30_000, gamma=0.995, alpha=(0.1, 0.01), decay=1.0,
                           epsilon=("harmonic", 1000)),
}
EVALUATION_EPISODES = 10_000


def add_arguments(parser):
    parser.add_argument("--seed", type=int, action=arguments.SEED, default=0,
                        help="training seed; the evaluation uses seed + 1 (default 0)")
    parser.add_argument("--save", metavar="FILE", action=arguments.output_file(".npz"),
                        help="also write the learned Q tables to FILE (.npz, keys like "
                             "q_learning_8x8)")
    parser.add_argument("--episodes-scale", type=float, action=arguments.POSITIVE, default=1.0,
                        help="multiply every episode budget (e.g. 0.01 for a quick look; "
                        "the targets assume 1)")


def make(size):
    return toytext.make_frozenlake(size)


def optimum(size) -> float:
    """The best success probability within the time limit (finite-horizon DP)."""
    return toytext.best_success_within_limit(make(size))


def stationary_optimum(size, gamma, seed=1) -> float:
    """Success within the time limit of value iteration's (stationary) policy for `gamma`."""
    return toytext.stationary_success(make(size), gamma, EVALUATION_EPISODES, seed=seed)


def train(method_name, size, seed=0, episodes_scale=1.0, callback=None):
    """Train one method on one map with `SETTINGS`; returns (ControlResult, seconds).

    `callback(episode, Q)` is passed on to the method (for learning curves).
    """
    settings = SETTINGS[(method_name, size)]
    episodes = max(1, int(round(settings["episodes"] * episodes_scale)))
    decay = max(1, int(settings["decay"] * episodes))
    kind, value = settings["epsilon"]
    if kind == "linear":
        epsilon = policies.linear_schedule(1.0, 0.0, max(1, int(value * episodes)))
    else:
        epsilon = policies.harmonic_schedule(value)
    method = getattr(tabular, method_name)
    model = tabular.ToyTextModel(make(size))
    start = time.perf_counter()
    result = method(model, episodes, alpha=policies.linear_schedule(*settings["alpha"], decay),
                    gamma=settings["gamma"], epsilon=epsilon,
                    seed=seed, callback=callback)
    return result, time.perf_counter() - start


def run(args):
    out, tables, optima = {}, {}, {size: optimum(size) for size in MAPS}
    for method_name in ("q_learning", "sarsa"):
        for size in MAPS:
            print(f"training {method_name} on {size} ...", file=sys.stderr, flush=True)
            cpu_start = time.process_time()
            result, seconds = train(method_name, size, args.seed, args.episodes_scale)
            cpu_seconds = time.process_time() - cpu_start
            evaluation = tabular.evaluate(make(size), result.policy, EVALUATION_EPISODES,
                                          seed=args.seed + 1)
            gamma = SETTINGS[(method_name, size)]["gamma"]
            tables[f"{method_name}_{size}"] = result.Q
            out[f"{method_name}_{size}"] = {
                "episodes": len(result.returns),
                "steps": int(result.lengths.sum()),
                "success": evaluation.success_rate,
                "success_std_error": round(evaluation.std_error, 4),
                "optimum": round(optima[size], 4),
                "stationary_optimum": stationary_optimum(size, gamma, args.seed + 1),
                "gamma": gamma,
                "seconds": round(seconds, 2),
                "cpu_seconds": round(cpu_seconds, 2),
                "target": TARGETS[size],
                "met": bool(evaluation.success_rate >= TARGETS[size]
                            and seconds <= SECONDS_TARGET),
            }
    if args.save:
        save_tables(args.save, tables)
    return out


def save_tables(path, tables):
    """Write the Q tables to `path` (.npz) atomically: a failed run leaves no partial file."""
    import os
    from pathlib import Path

    import numpy as np

    path = Path(path)
    if path.suffix != ".npz":
        raise UsageError(f"--save {path}: the file name must end in .npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial.npz")
    np.savez_compressed(partial, **tables)
    os.replace(partial, path)
