"""``rlcourse bench dqn-cartpole``: how fast our DQN solves CartPole-v1, seed by seed.

One training run per seed with `rlcourse.deep.dqn.DQN`'s default hyperparameters. Every
2,000 environment steps the greedy policy plays 20 episodes (seeds 10,000 to 10,019); the
run counts as solved at the first evaluation whose mean return reaches 475. Target: solved
within 50,000 steps for every seed.

Per seed: ``solved_step`` (None if never), ``final_eval`` (the last evaluation's mean),
``steps`` trained, ``seconds`` (the whole run's wall time, evaluations included),
``cpu_seconds`` (this process's CPU time, less sensitive to other load on the machine)
and ``eval_seconds`` (the part of ``seconds`` spent in evaluations); see `_cartpole`.

``--compare-sb3`` (needs ``pip install stable-baselines3``) then times, per seed, one
training run of ``--steps`` steps without evaluations of our DQN and of Stable-Baselines3's
DQN with the same hyperparameters (`sb3_dqn`), one after the other in this process with one
torch thread, and adds ``ours`` and ``sb3`` (wall and CPU seconds) and ``cpu_ratio`` (ours
/ SB3) to the seed's entry: both measured on the same machine at the same time, so the
ratio, not the seconds, is the result. Target: a ratio of at most 1/3 for every seed
(``meets_speed_target``).
"""

import sys
import time

from rlcourse_machinery.bench import _cartpole
from rlcourse.errors import UsageError

TARGET_CPU_RATIO = 1 / 3        # our DQN's CPU time over SB3's, for every seed


def add_arguments(parser):
    _cartpole.add_arguments(parser, steps=50_000)
    parser.add_argument("--compare-sb3", action="store_true",
                        help="also time our DQN and Stable-Baselines3's (same hyperparameters, "
                             "no evaluations) per seed, side by side")


def sb3_dqn(ours):
    """Stable-Baselines3's DQN on CartPole-v1 with our DQN's hyperparameters `ours` (a
    `DQN.hyperparameters` dict, the seed included).

    SB3's DQN has no Double-DQN targets (ours uses them by default) and always uses the
    Huber loss; the rest maps one to one (``hidden_sizes`` is SB3's ``net_arch``).
    """
    try:
        from stable_baselines3 import DQN as SB3DQN
    except ImportError:
        raise UsageError("--compare-sb3 needs Stable-Baselines3: pip install stable-baselines3")
    same = ("learning_rate", "buffer_size", "learning_starts", "batch_size", "gamma",
            "train_freq", "gradient_steps", "target_update_interval", "tau",
            "exploration_fraction", "exploration_initial_eps", "exploration_final_eps",
            "max_grad_norm")
    return SB3DQN("MlpPolicy", "CartPole-v1", **{k: ours[k] for k in same},
                  policy_kwargs={"net_arch": list(ours["hidden_sizes"])}, seed=ours["seed"],
                  device="cpu", verbose=0)


def _timed(learn):
    start, cpu = time.perf_counter(), time.process_time()
    learn()
    return {"seconds": round(time.perf_counter() - start, 2),
            "cpu_seconds": round(time.process_time() - cpu, 2)}


def run(args):
    from rlcourse.deep.common import Evaluator
    from rlcourse.deep.dqn import DQN

    if args.compare_sb3:
        sb3_dqn(DQN("CartPole-v1").hyperparameters)      # refuse before any work
    results = _cartpole.run_seeds(args, lambda seed: DQN("CartPole-v1", seed=seed), Evaluator)
    if args.compare_sb3:
        for seed in args.seeds:
            model = DQN("CartPole-v1", seed=seed)
            ours = _timed(lambda: model.learn(args.steps, progress_bar=False))
            theirs = sb3_dqn(model.hyperparameters)
            sb3 = _timed(lambda: theirs.learn(args.steps))
            results[str(seed)].update(ours=ours, sb3=sb3, cpu_ratio=round(
                ours["cpu_seconds"] / sb3["cpu_seconds"], 3))
            print(f"seed {seed}: ours {ours}, SB3 {sb3}", file=sys.stderr, flush=True)
        results["meets_speed_target"] = all(
            results[str(seed)]["cpu_ratio"] <= TARGET_CPU_RATIO for seed in args.seeds)
    return results
