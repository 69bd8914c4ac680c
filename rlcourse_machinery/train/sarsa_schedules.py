"""SARSA on slippery FrozenLake 8x8 with two exploration schedules (unit 06).

    rlcourse train sarsa-schedules --out rlcourse/data/frozenlake --publish

SARSA learns the values of the policy it follows, so how exploration ends matters. This
command trains SARSA on ``FrozenLake8x8-v1`` (200-step limit) with the settings of
``rlcourse bench frozenlake`` (30,000 episodes, gamma 0.995, the step size falling linearly
from 0.1 to 0.01) and each schedule in `SCHEDULES`:

* ``linear``: epsilon falls linearly from 1 to 0 over the first 80% of the episodes (the
  schedule the benchmark gives Q-learning), then stays 0;
* ``harmonic``: epsilon = 1000 / (1000 + episode), GLIE (greedy in the limit, every action
  still tried infinitely often; the benchmark's schedule for SARSA).

For every seed in ``--seeds`` (default 0-4) the greedy policy of the learned table is
evaluated on 10,000 episodes (evaluation seed = training seed + 1, as in the benchmark).
The JSON holds each run's success rate and standard error, the benchmark's target and the
best success within the time limit (finite-horizon value iteration).
"""

import sys
import time

from rlcourse import policies, tabular

from rlcourse_machinery import arguments
from rlcourse_machinery.bench import frozenlake as lake
from rlcourse.errors import UsageError
from rlcourse_machinery.train import _runs
from rlcourse_machinery.train._results import publish_json

NAME = "sarsa-schedules"

FILE = "sarsa_schedules.json"
SIZE = "8x8"
SCHEDULES = {
    "linear": lambda episodes: policies.linear_schedule(1.0, 0.0, max(1, int(0.8 * episodes))),
    "harmonic": lambda episodes: policies.harmonic_schedule(1000),
}


def add_arguments(parser):
    parser.add_argument("--seeds", type=int, nargs="+", action=arguments.SEED,
                        default=[0, 1, 2, 3, 4],
                        help="training seeds (default: 0 1 2 3 4)")
    parser.add_argument("--episodes-scale", type=float, action=arguments.POSITIVE, default=1.0,
                        help="multiply the 30,000 training episodes (e.g. 0.01 for a test)")
    _runs.add_arguments(parser, f"folder that receives {FILE} at the end of the run")


def train(schedule: str, seed: int, episodes_scale: float = 1.0):
    """SARSA on FrozenLake8x8-v1 with the benchmark's settings and `schedule`; the result."""
    if schedule not in SCHEDULES:
        raise UsageError(f"unknown schedule {schedule!r}: use one of {sorted(SCHEDULES)}")
    settings = lake.SETTINGS[("sarsa", SIZE)]
    episodes = max(1, int(round(settings["episodes"] * episodes_scale)))
    decay = max(1, int(settings["decay"] * episodes))
    model = tabular.ToyTextModel(lake.make(SIZE))
    return tabular.sarsa(model, episodes, alpha=policies.linear_schedule(*settings["alpha"], decay),
                         gamma=settings["gamma"], epsilon=SCHEDULES[schedule](episodes),
                         seed=seed)


def run(args):
    with _runs.Run(NAME, args, args.seeds, [FILE]) as run:
        start = time.perf_counter()
        runs = []
        for schedule in SCHEDULES:
            for seed in args.seeds:
                print(f"SARSA, {schedule} epsilon, seed {seed} ...", file=sys.stderr, flush=True)
                result = train(schedule, seed, args.episodes_scale)
                evaluation = tabular.evaluate(lake.make(SIZE), result.policy,
                                              lake.EVALUATION_EPISODES, seed=seed + 1)
                runs.append({"schedule": schedule, "seed": seed,
                             "success": evaluation.success_rate,
                             "std_error": round(evaluation.std_error, 4)})
        settings = lake.SETTINGS[("sarsa", SIZE)]
        result = {"env_id": lake.MAPS[SIZE][0], "episodes": int(round(settings["episodes"]
                                                                       * args.episodes_scale)),
                  "gamma": settings["gamma"], "alpha": list(settings["alpha"]),
                  "evaluation_episodes": lake.EVALUATION_EPISODES, "target": lake.TARGETS[SIZE],
                  "optimum": round(lake.optimum(SIZE), 4), "runs": runs,
                  "seconds": round(time.perf_counter() - start, 1)}
        return publish_json(run, FILE, result)
