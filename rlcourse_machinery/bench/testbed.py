"""``rlcourse bench testbed``: S&B's 10-armed testbed, five agents, speed and quality.

Runs Sutton & Barto's settings (section 2.3; by default 2000 runs x 1000 steps, q* ~ N(0, 1),
rewards ~ N(q*, 1)) for greedy, epsilon-greedy 0.01 and 0.1 (sample averages, Figure 2.2),
UCB with c = 2 (Figure 2.4) and the gradient bandit with alpha = 0.1 and a baseline
(Figure 2.5's setting, here on the mean-0 testbed). Every agent faces the same problems
(the testbed's seed) and gets its own reward and choice streams (seed + its position).

For each agent the result holds ``avg_reward`` and ``optimal_fraction``, the average reward
and the fraction of optimal actions over the last 100 steps (or all steps when fewer), across
all runs, and ``seconds``, the wall time of that agent's simulation. Target: at most 0.5 s
per agent for 2000 x 1000 on the course's 2-core machine.
"""

import sys
import time

from rlcourse_machinery import arguments
from rlcourse.bandits import UCB, EpsilonGreedy, GaussianTestbed, GradientBandit, simulate


LAST = 100  # steps at the end over which the averages are taken


def agents():
    """The benchmark's agents by result key, in S&B's order."""
    return {
        "greedy": EpsilonGreedy(epsilon=0.0),
        "epsilon_0.01": EpsilonGreedy(epsilon=0.01),
        "epsilon_0.1": EpsilonGreedy(epsilon=0.1),
        "ucb_2": UCB(c=2.0),
        "gradient_0.1": GradientBandit(alpha=0.1, baseline=True),
    }


def add_arguments(parser):
    parser.add_argument("--seed", type=int, action=arguments.SEED, default=0,
                        help="seed of the testbed's true values; agent i uses seed + 1 + i "
                        "(default 0)")
    parser.add_argument("--runs", type=int, action=arguments.COUNT, default=2000,
                        help="independent bandit problems (default 2000, as in S&B)")
    parser.add_argument("--steps", type=int, action=arguments.COUNT, default=1000,
                        help="time steps per run (default 1000, as in S&B)")
    parser.add_argument("--arms", type=int, action=arguments.COUNT, default=10,
                        help="arms per problem (default 10)")


def run(args) -> dict:
    testbed = GaussianTestbed(k=args.arms, runs=args.runs, seed=args.seed)
    last = min(LAST, args.steps)
    result = {}
    for index, (key, agent) in enumerate(agents().items()):
        start, cpu_start = time.perf_counter(), time.process_time()
        outcome = simulate(agent, testbed, args.steps, seed=args.seed + 1 + index)
        seconds = time.perf_counter() - start
        cpu_seconds = time.process_time() - cpu_start  # robust to other load on the machine
        result[key] = {
            "avg_reward": float(outcome.rewards[:, -last:].mean()),
            "optimal_fraction": float(outcome.optimal[:, -last:].mean()),
            "seconds": round(seconds, 4),
            "cpu_seconds": round(cpu_seconds, 4),
        }
        print(f"{key}: {seconds:.2f} s", file=sys.stderr)
    return result
