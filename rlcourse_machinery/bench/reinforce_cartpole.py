"""REINFORCE on CartPole-v1 (unit 08, section 7): episodes until solved, per seed.

    rlcourse bench reinforce-cartpole --seeds 0 1 2 --json

Trains the course's best REINFORCE configuration (reward-to-go with gamma = 0.99, returns
normalised per batch, a learned state-value baseline, a 64-unit tanh policy, Adam with
learning rate 0.01, one gradient step per 5 episodes) once per seed. Every 10 training
episodes the greedy policy is evaluated on 20 episodes (seeded, so every seed sees the same
evaluation starts). "Solved" is the first evaluation whose mean return reaches 475 (of the
500 possible), Gymnasium's reward threshold for CartPole-v1. Target: at most 1000 episodes
for every seed.

The last line (with --json) is one object keyed by seed (as a string), each holding
``solved_episode`` and ``solved_step`` (training episodes and environment steps until the
first evaluation at or above the threshold; null if never), ``final_eval`` (the mean of the
evaluation after the last training episode; with ``--stop-when-solved``, which stops at the
first of three evaluations in a row at 475 or more and keeps that policy
(``stopped_episode``), its mean on 100 held-out episodes) and ``seconds``. ``--save FILE`` also writes every
evaluation (seed, episode, timesteps, mean and std of the 20 returns) and each seed's
summary above as JSON, which is how
``rlcourse/data/reinforce/cartpole_curves.json`` was made. The log is written atomically at
the end (a reader sees the old file or the whole new one), with its provenance beside it as
``FILE.provenance.json`` (`rlcourse_machinery.train._runs`).
"""

import json
import shlex
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import gymnasium as gym
import torch

from rlcourse_machinery import arguments
from rlcourse.deep.common import evaluate
from rlcourse.deep.reinforce import REINFORCE
from rlcourse.errors import UsageError

NAME = "reinforce-cartpole"

ENV_ID = "CartPole-v1"
THRESHOLD = 475.0
EVAL_EPISODES = 20
EVAL_EVERY = 10
EVAL_SEED = 10_000
HELD_OUT_EPISODES = 100
SOLVED_STREAK = 3           # the stopping rule: this many evaluations in a row at 475 or more
HELD_OUT_SEED = 50_000      # episodes no evaluation during training starts from

#: the course's best configuration (unit 08 writes it out as its CARTPOLE arguments and
#: checks them against the stored runs' config)
BEST = dict(returns="reward_to_go", gamma=0.99, normalize=True, baseline=True,
            hidden_sizes=(64,), activation="tanh", learning_rate=0.01, baseline_lr=0.01,
            batch_episodes=5, ent_coef=0.0, optimizer="adam")


def add_arguments(parser):
    parser.add_argument("--seeds", type=int, nargs="+", action=arguments.SEED, default=[0, 1, 2],
                        metavar="S",
                        help="training seeds (default: 0 1 2)")
    parser.add_argument("--episodes", type=int, action=arguments.COUNT, default=1000,
                        help="training episodes per seed (default 1000)")
    parser.add_argument("--eval-every", type=int, action=arguments.COUNT, default=EVAL_EVERY,
                        help=f"evaluate every this many episodes (default {EVAL_EVERY}; a "
                             "multiple of the batch of 5 episodes)")
    parser.add_argument("--eval-episodes", type=int, action=arguments.COUNT,
                        default=EVAL_EPISODES,
                        help=f"episodes per evaluation (default {EVAL_EPISODES})")
    parser.add_argument("--stop-when-solved", action="store_true",
                        help=f"stop training once {SOLVED_STREAK} evaluations in a row reach "
                        "475 and keep that policy (a stopping rule); its final evaluation is "
                        f"then on {HELD_OUT_EPISODES} held-out episodes")
    parser.add_argument("--save", metavar="FILE", action=arguments.output_file(".json"),
                        help="also write every evaluation to FILE (JSON)")


def train_one(seed: int, episodes: int = 1000, eval_every: int = EVAL_EVERY,
              eval_episodes: int = EVAL_EPISODES, stop_when_solved: bool = False,
              **overrides) -> dict:
    """Train one seed; return the solved point, the final evaluation and the curve.

    With `stop_when_solved`, training stops once `SOLVED_STREAK` evaluations in a row reach
    the threshold (the policy at the last of them is kept; ``stopped_episode``), and
    ``final_eval`` is the mean return of that policy on `HELD_OUT_EPISODES` episodes seeded
    from `HELD_OUT_SEED`, which no evaluation during training used: the stopping rule chose
    the policy on the 20 evaluation episodes, so only other episodes say whether it holds.
    (Stopping at the first solve held on 2 of 3 seeds, 451 on the third: one good
    evaluation of 20 episodes can be luck; three in a row held on the 6 seeds tried.)
    """
    config = {**BEST, **overrides}
    if eval_every % config["batch_episodes"]:
        raise UsageError(f"--eval-every {eval_every} must be a multiple of the batch of "
                         f"{config['batch_episodes']} episodes")
    start = time.perf_counter()
    agent = REINFORCE(ENV_ID, seed=seed, **config)
    envs = [gym.make(ENV_ID) for _ in range(eval_episodes)]
    curve, solved, streak = [], None, 0

    def evaluate_every(agent):       # after every update (episodes, not steps, are counted)
        if agent.episodes_done % eval_every == 0:
            returns = evaluate(lambda obs: agent.predict(obs, deterministic=True)[0], envs,
                               EVAL_SEED)
            point = {"episode": agent.episodes_done, "timesteps": agent.num_timesteps,
                     "mean": float(returns.mean()), "std": float(returns.std())}
            curve.append(point)
            nonlocal solved, streak
            if solved is None and point["mean"] >= THRESHOLD:
                solved = point
            streak = streak + 1 if point["mean"] >= THRESHOLD else 0
            if stop_when_solved and streak >= SOLVED_STREAK:
                return False

    agent.learn(total_episodes=episodes, callback=evaluate_every, progress_bar=False)
    final = curve[-1]["mean"] if curve else None
    if stop_when_solved:
        held_out = [gym.make(ENV_ID) for _ in range(HELD_OUT_EPISODES)]
        final = float(evaluate(lambda obs: agent.predict(obs, deterministic=True)[0],
                               held_out, HELD_OUT_SEED).mean())
    seconds = time.perf_counter() - start
    return {"solved_episode": solved and solved["episode"],
            "solved_step": solved and solved["timesteps"],
            "final_eval": final,
            **({"stopped_episode": agent.episodes_done} if stop_when_solved else {}),
            "seconds": round(seconds, 1), "curve": curve,
            "train_returns": [h["return"] for h in agent.history]}


def run(args):
    torch.set_num_threads(1)
    from rlcourse_machinery.train._runs import git_commit, write_with_provenance

    started, wall, cpu = datetime.now(timezone.utc), time.perf_counter(), time.process_time()
    code = git_commit()
    result, log = {}, {"config": {**BEST, "hidden_sizes": list(BEST["hidden_sizes"])},
                       "threshold": THRESHOLD, "eval_episodes": args.eval_episodes,
                       "eval_every": args.eval_every, "stop_when_solved": args.stop_when_solved,
                       "runs": {}}
    for seed in args.seeds:
        one = train_one(seed, args.episodes, args.eval_every, args.eval_episodes,
                        args.stop_when_solved)
        print(f"seed {seed}: solved at episode {one['solved_episode']}, final eval "
              f"{one['final_eval']}, {one['seconds']} s", file=sys.stderr)
        log["runs"][str(seed)] = {"curve": one.pop("curve"),
                                  "train_returns": one.pop("train_returns"), **one}
        result[str(seed)] = one
    if args.save:     # atomically: a reader sees the old log or the whole new one
        command = shlex.join(["rlcourse", "bench", NAME, "--seeds", *map(str, args.seeds),
                              "--episodes", str(args.episodes), "--eval-every",
                              str(args.eval_every), "--eval-episodes", str(args.eval_episodes),
                              *(["--stop-when-solved"] if args.stop_when_solved else []),
                              "--save", args.save])
        write_with_provenance(Path(args.save), json.dumps(log, separators=(",", ":")), command,
                              args.seeds, started, wall, cpu, code)
    return result
