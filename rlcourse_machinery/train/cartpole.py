"""``rlcourse train cartpole``: CartPole-v1 policies and learning curves for units 09 and 10.

    rlcourse train cartpole --algo dqn --seeds 0 --save-policy --out rlcourse/data/cartpole --publish
    rlcourse train cartpole --algo a2c --seeds 0 --save-policy --out rlcourse/data/cartpole --publish
    rlcourse train cartpole --algo dqn --variant no-replay --seeds 0 1 2 --out DIR
    rlcourse train cartpole --algo one-step-ac --seeds 0 1 2 --out DIR
    rlcourse train cartpole --algo dqn --variant no-target --seeds 0 1 2 3 4 --out DIR

Every `--eval-every` environment steps (2,000) the greedy policy plays `--eval-episodes`
(20) episodes, seeds 10,000 and up, exactly as the benchmarks ``rlcourse bench
dqn-cartpole`` / ``a2c-cartpole`` do. While it runs, the command writes only into its run
folder (``--run-dir``; see `rlcourse_machinery.train._runs`). At the end of a successful run its
evaluations are merged into ``DIR/curves.csv`` (columns algo, variant, seed, step,
mean_return, seconds), replacing earlier rows of the same algo, variant and seed. With
``--save-policy`` the model of the first seed is saved at its best evaluation (the first
one to reach the best mean) and published as ``DIR/<algo>.pt`` with the log, so the
shipped policy is the one whose score the log shows. ``DIR`` inside ``rlcourse/data/``
needs ``--publish``.

The DQN variants are the ablations of unit 09: ``no-replay`` trains on the latest
transition only (buffer and batch of 1), ``no-target`` bootstraps from the online network
(target copied every step), ``neither`` does both, and ``no-target-small-lr`` is
``no-target`` with a ten times smaller learning rate (2.3e-4); ``single-q`` is the full agent
with the max of the target network in the target instead of Double DQN's (``double_q=False``). DQN runs also write
``DIR/dqn_diagnostics.csv`` (columns variant, seed, step, mean_return, loss, q_batch,
q_start, push_left; rows of the same variant and seed replaced): at each evaluation the
mean Huber loss and the mean Q(s, a) of the replayed batches since the previous
evaluation, the mean of max_a Q(s_0, a) over the evaluation episodes' start states, and
the share of those start states whose greedy action is 0 (push left). Unit 09 diagnoses
the ablations with it: on CartPole no discounted return exceeds 1 / (1 - 0.99) = 100.

`load_policy("dqn")` / `load_policy("a2c")` loads the shipped policies.
"""

import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from rlcourse import data
from rlcourse.deep.common import Evaluator
from rlcourse_machinery import arguments
from rlcourse.errors import UsageError
from rlcourse_machinery.train import _runs
from rlcourse_machinery.train._results import csv_text, merger

NAME = "cartpole"

DATA = data.ROOT / "cartpole"
ALGOS = ("dqn", "a2c", "one-step-ac", "reinforce")
DEFAULT_STEPS = {"dqn": 50_000, "a2c": 200_000, "one-step-ac": 100_000, "reinforce": 100_000}
VARIANTS = {
    "full": {},
    "no-replay": {"buffer_size": 1, "batch_size": 1, "learning_starts": 1},
    "no-target": {"target_update_interval": 1, "tau": 1.0},
    "neither": {"buffer_size": 1, "batch_size": 1, "learning_starts": 1,
                "target_update_interval": 1, "tau": 1.0},
    "no-target-small-lr": {"target_update_interval": 1, "tau": 1.0, "learning_rate": 2.3e-4},
    "single-q": {"double_q": False},
}
#: A2C with the same 40 transitions per update, collected as n_envs x n_steps: only the
#: length of the bootstrapped return changes (1 step, 5 as by default, or 20)
A2C_VARIANTS = {
    "full": {},
    "n-steps-1": {"n_envs": 40, "n_steps": 1},
    "n-steps-20": {"n_envs": 2, "n_steps": 20},
}
COLUMNS = ["algo", "variant", "seed", "step", "mean_return", "seconds"]
DIAGNOSTIC_COLUMNS = ["variant", "seed", "step", "mean_return", "loss", "q_batch", "q_start",
                      "push_left"]


def add_arguments(parser):
    parser.add_argument("--algo", choices=ALGOS, required=True, help="the method to train")
    parser.add_argument("--variant", choices=sorted(set(VARIANTS) | set(A2C_VARIANTS)),
                        default="full", help="DQN ablation, or A2C's rollout shape "
                        "(n-steps-1, n-steps-20) (default: full)")
    parser.add_argument("--seeds", type=int, action=arguments.SEED, nargs="+", default=[0],
                        help="one run per seed (default: 0)")
    parser.add_argument("--steps", type=int, action=arguments.COUNT, default=None,
                        help="environment steps per run (default: dqn 50000, a2c 200000, "
                             "one-step-ac and reinforce 100000)")
    parser.add_argument("--eval-every", type=int, action=arguments.COUNT, default=2_000,
                        help="evaluate every this many environment steps (default: 2000)")
    parser.add_argument("--eval-episodes", type=int, action=arguments.COUNT, default=20,
                        help="greedy episodes per evaluation (default: 20)")
    _runs.add_arguments(parser, "folder that receives curves.csv (and the policy) at the end")
    parser.add_argument("--save-policy", action="store_true",
                        help="save the first seed's model at its best evaluation as OUT/ALGO.pt")


def _model(algo, variant, seed, env_id="CartPole-v1"):
    from rlcourse.deep.actor_critic import A2C, OneStepActorCritic
    from rlcourse.deep.dqn import DQN
    from rlcourse.deep.reinforce import REINFORCE

    if algo == "dqn":
        return DQN(gym.make(env_id), seed=seed, **VARIANTS[variant])
    if algo == "a2c":
        return A2C(env_id, seed=seed, **A2C_VARIANTS[variant])
    if algo == "one-step-ac":
        return OneStepActorCritic(gym.make(env_id), seed=seed)
    return REINFORCE(env_id, baseline=True, seed=seed, batch_episodes=4, learning_rate=0.003,
                     baseline_lr=0.01)


class CurveLogger(Evaluator):
    """A `learn` callback: evaluate at every multiple of `every` steps (or the first update
    after it), keep the rows, save the model at its best evaluation if `save_to` is given
    (`rlcourse.deep.common.Evaluator`, evaluation seeds 10,000 and up)."""

    def __init__(self, algo, variant, seed, every, episodes, save_to=None):
        super().__init__([gym.make("CartPole-v1") for _ in range(episodes)], every,
                         seed=10_000, save_to=save_to)
        self.algo, self.variant, self.run_seed = algo, variant, seed
        self.rows = []
        self.diagnostics = []        # DQN only: loss and Q-values at each evaluation
        self.start_states = np.stack([env.reset(seed=self.seed + i)[0]
                                      for i, env in enumerate(self.envs)])

    def evaluate(self, model):
        mean = super().evaluate(model)
        steps = model.num_timesteps
        self.rows.append({"algo": self.algo, "variant": self.variant, "seed": self.run_seed,
                          "step": steps, "mean_return": round(mean, 2),
                          "seconds": round(time.perf_counter() - self.start, 2)})
        if self.algo == "dqn":
            self.diagnostics.append(self._diagnose(model, steps, mean))
        return mean

    def _diagnose(self, model, steps, mean):
        """The DQN's loss and Q-values at this evaluation (see the module docstring)."""
        since = self.diagnostics[-1]["step"] if self.diagnostics else 0
        recent = [i for i, s in enumerate(model.loss_steps) if since < s <= steps]
        q_start = model.q_values(self.start_states)

        def average(values):
            return round(float(np.mean([values[i] for i in recent])), 4) if recent else ""

        return {"variant": self.variant, "seed": self.run_seed, "step": steps,
                "mean_return": round(mean, 2), "loss": average(model.losses),
                "q_batch": average(model.q_means),
                "q_start": round(float(q_start.max(axis=1).mean()), 4),
                "push_left": round(float((q_start.argmax(axis=1) == 0).mean()), 4)}


def _learn(model, algo, timesteps, callback):
    if algo == "reinforce":
        return model.learn(total_timesteps=timesteps, callback=callback, progress_bar=False)
    return model.learn(timesteps, callback=callback, progress_bar=False)


def run(args):
    allowed = {"dqn": VARIANTS, "a2c": A2C_VARIANTS}.get(args.algo, {"full": {}})
    if args.variant not in allowed:
        owners = [algo for algo, variants in (("dqn", VARIANTS), ("a2c", A2C_VARIANTS))
                  if args.variant in variants]
        use = f"; use it with --algo {owners[0]}" if owners else ""
        raise UsageError(f"--variant {args.variant} does not apply to --algo {args.algo} "
                         f"(its variants: {', '.join(sorted(allowed))}){use}")
    timesteps = args.steps or DEFAULT_STEPS[args.algo]
    files = ["curves.csv", *(["dqn_diagnostics.csv"] if args.algo == "dqn" else []),
             *([f"{args.algo}.pt"] if args.save_policy else [])]
    torch.set_num_threads(1)
    with _runs.Run(NAME, args, args.seeds, files) as run:
        return _train(args, timesteps, run)


def _train(args, timesteps, run):
    summary, rows, diagnostics = {}, [], []
    policy = run.path(f"{args.algo}.pt")
    for i, seed in enumerate(args.seeds):
        save_to = policy if args.save_policy and i == 0 else None
        logger = CurveLogger(args.algo, args.variant, seed, args.eval_every,
                             args.eval_episodes, save_to)
        model = _model(args.algo, args.variant, seed)
        _learn(model, args.algo, timesteps, logger)
        rows += logger.rows
        diagnostics += logger.diagnostics
        # the run folder holds every finished seed's rows (nothing is published yet)
        run.path("curves.csv").write_text(csv_text(rows, COLUMNS))
        if diagnostics:
            run.path("dqn_diagnostics.csv").write_text(csv_text(diagnostics,
                                                                DIAGNOSTIC_COLUMNS))
        best = max(logger.rows, key=lambda r: r["mean_return"]) if logger.rows else None
        summary[str(seed)] = {"steps": model.num_timesteps,
                              "best_eval": best and best["mean_return"],
                              "best_step": best and best["step"],
                              "final_eval": logger.rows[-1]["mean_return"] if logger.rows else None,
                              "seconds": round(time.perf_counter() - logger.start, 1)}
        print(f"{args.algo} {args.variant} seed {seed}: {summary[str(seed)]}", file=sys.stderr,
              flush=True)
    files = {"curves.csv": merger(rows, COLUMNS, ("algo", "variant", "seed"),
                                  [(args.algo, args.variant, s) for s in args.seeds])}
    if args.algo == "dqn":
        files["dqn_diagnostics.csv"] = merger(diagnostics, DIAGNOSTIC_COLUMNS,
                                              ("variant", "seed"),
                                              [(args.variant, s) for s in args.seeds])
    if args.save_policy and policy.exists():
        files[f"{args.algo}.pt"] = policy
    run.publish(files)
    return summary


def load_policy(algo: str = "dqn", path=None):
    """The shipped CartPole-v1 policy of `algo` ("dqn" or "a2c"), ready to `predict`."""
    from rlcourse.deep.actor_critic import A2C
    from rlcourse.deep.dqn import DQN

    classes = {"dqn": DQN, "a2c": A2C}
    if algo not in classes:
        raise UsageError(f"shipped CartPole policies: {sorted(classes)}; got {algo!r}")
    path = Path(path) if path is not None else DATA / f"{algo}.pt"
    if not path.exists():
        raise UsageError(f"no shipped policy at {path}: run `rlcourse train cartpole --algo "
                         f"{algo} --seeds 0 --save-policy --out {path.parent} --publish`")
    return classes[algo].load(path)


def load_curves(path=None):
    """The shipped curves (`rlcourse.data.read_csv`, the lectures' reader): a list of dicts
    with numeric step, seed and mean_return."""
    return data.read_csv(Path(path) if path is not None else DATA / "curves.csv")


def load_diagnostics(path=None):
    """The shipped DQN diagnostics (``dqn_diagnostics.csv``): a list of dicts of numbers
    (loss and q_batch None before the first update)."""
    path = Path(path) if path is not None else DATA / "dqn_diagnostics.csv"
    if not path.exists():
        raise UsageError(f"no DQN diagnostics at {path}: run `rlcourse train cartpole --algo "
                         f"dqn --variant VARIANT --seeds 0 1 2 3 4 --out {path.parent}`"
                         f" (with --publish for the shipped data)")

    return data.read_csv(path)           # the lectures' reader: empty fields become None
