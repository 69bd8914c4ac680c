"""What the DQN and A2C CartPole benchmarks share: their options and the per-seed loop.

Every ``eval_every`` environment steps the greedy policy plays ``eval_episodes`` episodes
(seeds 10,000 onwards); a run counts as solved at the first evaluation whose mean return
reaches ``threshold`` (475).
"""

import sys
import time

import gymnasium as gym
import torch

from rlcourse_machinery import arguments
from rlcourse.errors import UsageError


def add_arguments(parser, steps):
    parser.add_argument("--seeds", type=int, action=arguments.SEED, nargs="+", default=[0, 1, 2],
                        help="one training run per seed (default: 0 1 2)")
    parser.add_argument("--steps", type=int, action=arguments.COUNT, default=steps,
                        help=f"environment steps per run (default: {steps})")
    parser.add_argument("--eval-every", type=int, action=arguments.COUNT, default=2_000,
                        help="evaluate every this many environment steps (default: 2000)")
    parser.add_argument("--eval-episodes", type=int, action=arguments.COUNT, default=20,
                        help="greedy episodes per evaluation (default: 20)")
    parser.add_argument("--threshold", type=float, action=arguments.FINITE, default=475.0,
                        help="mean return that counts as solved (default: 475)")
    parser.add_argument("--stop-when-solved", action="store_true",
                        help="stop a run at its first solved evaluation (steps then says "
                             "how many were trained)")


def check_arguments(args):
    if len(set(args.seeds)) != len(args.seeds):
        raise UsageError(f"--seeds {' '.join(map(str, args.seeds))}: a seed is repeated; "
                         f"give each seed once")


def run_seeds(args, make_model, make_evaluator):
    """Train ``make_model(seed)`` once per seed with an evaluator callback; report each run.

    Per seed: ``solved_step`` (None if never), ``final_eval``, ``steps`` trained,
    ``seconds`` (the run's wall time, evaluations included), ``cpu_seconds`` (this
    process's CPU time, less sensitive to other load) and ``eval_seconds``.
    """
    check_arguments(args)
    torch.set_num_threads(1)
    results = {}
    for seed in args.seeds:
        start, cpu_start = time.perf_counter(), time.process_time()
        evaluator = make_evaluator(
            [gym.make("CartPole-v1") for _ in range(args.eval_episodes)], every=args.eval_every,
            stop_at=args.threshold if args.stop_when_solved else None)
        model = make_model(seed).learn(args.steps, callback=evaluator,
                                       progress_bar=False)
        results[str(seed)] = {
            "solved_step": evaluator.solved_step(args.threshold),
            "final_eval": evaluator.means[-1] if evaluator.means else None,
            "steps": model.num_timesteps,
            "seconds": round(time.perf_counter() - start, 2),
            "cpu_seconds": round(time.process_time() - cpu_start, 2),
            "eval_seconds": round(evaluator.seconds, 2),
        }
        print(f"seed {seed}: {results[str(seed)]}", file=sys.stderr, flush=True)
    return results
