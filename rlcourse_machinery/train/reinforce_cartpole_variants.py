"""CartPole-v1: which of REINFORCE's return variants matter (unit 08, section 5).

    rlcourse train reinforce-cartpole-variants --out rlcourse/data/reinforce --publish

Trains the benchmark's configuration (`rlcourse_machinery.bench.reinforce_cartpole.BEST`) with parts
switched off: the total return instead of the reward-to-go, no baseline, no normalisation.
Records every training episode's return per variant and seed.
"""

import sys
import time

import torch

from rlcourse_machinery import arguments
from rlcourse_machinery.bench.reinforce_cartpole import BEST, ENV_ID
from rlcourse.deep.reinforce import REINFORCE
from rlcourse_machinery.train import _runs
from rlcourse_machinery.train._results import publish_json

NAME = "reinforce-cartpole-variants"
FILE = "cartpole_variants.json"

VARIANTS = {
    "total return": {**BEST, "returns": "total", "baseline": False, "normalize": False},
    "reward-to-go": {**BEST, "baseline": False, "normalize": False},
    "reward-to-go + baseline": {**BEST, "normalize": False},
    "reward-to-go + baseline + normalisation": dict(BEST),
}


def add_arguments(parser):
    parser.add_argument("--seeds", type=int, nargs="+", action=arguments.SEED,
                        default=[0, 1, 2, 3, 4],
                        help="one run per seed and variant (default: 0 1 2 3 4)")
    parser.add_argument("--episodes", type=int, action=arguments.COUNT, default=300,
                        help="episodes per run (300)")
    _runs.add_arguments(parser, f"folder that receives {FILE} at the end of the run")


def run(args):
    torch.set_num_threads(1)
    with _runs.Run(NAME, args, args.seeds, [FILE]) as run:
        start = time.perf_counter()
        result = {"episodes": args.episodes, "variants": {}}
        for name, config in VARIANTS.items():
            runs = {}
            for seed in args.seeds:
                agent = REINFORCE(ENV_ID, seed=seed, **config)
                agent.learn(total_episodes=args.episodes, progress_bar=False)
                runs[str(seed)] = [h["return"] for h in agent.history]
                print(f"{name}, seed {seed}: last 50 episodes {sum(runs[str(seed)][-50:]) / 50:.1f}",
                      file=sys.stderr)
            result["variants"][name] = {"config": {**config, "hidden_sizes": list(config["hidden_sizes"])},
                                        "returns": runs}
        result["seconds"] = round(time.perf_counter() - start, 1)
        return publish_json(run, FILE, result)
