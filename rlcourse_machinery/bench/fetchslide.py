"""``rlcourse bench fetchslide``: evaluate a FetchSlide policy on seeded episodes.

    rlcourse bench fetchslide [--checkpoint PATH] --episodes 100 --seed S --json

Runs the policy deterministically (no exploration noise) on the episodes that
``env.reset(seed=s)`` starts for s = S .. S + episodes - 1, ten environments in lockstep, and
reports the success rate (puck within 5 cm of the goal at the last of the 50 steps), the
mean final puck-goal distance in metres, and the seconds it took. Policies of either
algorithm load (a ``policy.pt``, or the ``checkpoint.pt`` of a HER or an elite run), and no
file is unpickled beyond weights and numbers.
"""

import sys
import time
from pathlib import Path

from rlcourse.errors import UsageError


def add_arguments(parser):
    from rlcourse_machinery import arguments

    parser.add_argument("--checkpoint", default="fetchslide", metavar="PATH",
                        help="a policy.pt, checkpoint.pt or run folder of `rlcourse train "
                        "fetchslide` (default: the shipped policy)")
    parser.add_argument("--episodes", type=int, default=100, metavar="N", action=arguments.COUNT,
                        help="number of episodes (default 100)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", action=arguments.SEED,
                        help="episodes use seeds S .. S+N-1 (default 0)")


def run(args):
    from rlcourse.fetchslide import evaluate_policy, load_policy

    if args.checkpoint != "fetchslide" and not Path(args.checkpoint).exists():
        raise UsageError(f"--checkpoint {args.checkpoint}: no such file or folder")
    policy = load_policy(args.checkpoint)
    print(f"evaluating {policy} on seeds {args.seed}..{args.seed + args.episodes - 1}",
          file=sys.stderr)
    start = time.perf_counter()
    result = evaluate_policy(policy, args.episodes, args.seed)
    seconds = time.perf_counter() - start
    return {"policy": str(policy.info.get("path", args.checkpoint)),
            "algo": policy.info.get("algo"),
            "episodes": args.episodes, "seed": args.seed,
            "success_rate": float(result["success"].mean()),
            "mean_final_distance": round(float(result["final_distance"].mean()), 4),
            "seconds": round(seconds, 2)}
