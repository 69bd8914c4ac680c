"""Grid soccer (unit 08, section 8): independent REINFORCE for both teams.

    rlcourse train reinforce-soccer --out rlcourse/data/reinforce --publish

Two experiments on `rlcourse/GridSoccer-v0` (7 x 5 field, step limit 100):

1. *Learning vs random*: team A learns with REINFORCE against a team B that acts uniformly
   at random (the environment's ``opponent="random"`` single-agent mode).
2. *Learning vs learning*: teams A and B each have their own REINFORCE agent; both play the
   same episodes (each sees the field from its own side, `GridSoccerEnv.observation_for`)
   and each updates on its own rewards (+1 for its goal, -1 for the other's). Neither knows
   that the other is learning: "independent learners".

Every `--eval-every` training episodes, each learner plays `--eval-episodes` games against
the random team and the two learners play each other, with their stochastic policies (a
greedy policy can freeze in front of a blocking opponent). The result is a small JSON file
of win, loss and draw rates that unit 08 plots.
"""

import sys
import time

import numpy as np
import torch

from rlcourse_machinery import arguments
from rlcourse.deep.reinforce import REINFORCE, Episode
from rlcourse.envs.soccer import GridSoccerEnv
from rlcourse.errors import UsageError
from rlcourse_machinery.train import _runs
from rlcourse_machinery.train._results import publish_json

NAME = "reinforce-soccer"
FILE = "soccer.json"

#: hyperparameters of both teams' agents
AGENT = dict(returns="reward_to_go", gamma=0.99, baseline=True, normalize=False,
             hidden_sizes=(64,), learning_rate=0.003, baseline_lr=0.003, ent_coef=0.01,
             batch_episodes=10)


def add_arguments(parser):
    parser.add_argument("--episodes", type=int, action=arguments.COUNT, default=3000,
                        help="training episodes (3000)")
    parser.add_argument("--eval-every", type=int, action=arguments.COUNT, default=250,
                        help="training episodes between evaluations (250)")
    parser.add_argument("--eval-episodes", type=int, action=arguments.COUNT, default=200,
                        help="games per evaluation and pairing (200)")
    parser.add_argument("--seeds", type=int, action=arguments.SEED, nargs="+",
                        default=[0, 1, 2, 3, 4],
                        help="one run per seed (0 1 2 3 4, the shipped runs)")
    _runs.add_arguments(parser, f"folder that receives {FILE} at the end of the run")


def make_agent(seed, **overrides):
    """A REINFORCE agent for one team, fed with episodes from outside (no env of its own)."""
    env = GridSoccerEnv()
    return REINFORCE(None, observation_space=env.observation_space,
                     action_space=env.team_action_space, seed=seed, **{**AGENT, **overrides})


class RandomTeam:
    """Uniformly random actions (the baseline opponent), with REINFORCE's ``act``."""

    def __init__(self, seed=None):
        self.rng = np.random.default_rng(seed)

    def act(self, observations, deterministic=False):
        return self.rng.integers(6, size=len(observations))


def play(envs, agents, deterministic=False):
    """One game in each of `envs` (joint-action GridSoccerEnvs), side by side.

    `agents` = (team A's, team B's), each with ``act(observations, deterministic)`` in its
    own frame. Returns ``(episodes_a, episodes_b, scorers)``: each team's `Episode` (its
    own views, actions and rewards) and "A", "B" or None per game.
    """
    obs = [env.reset()[0] for env in envs]
    traces = [[([], [], []), ([], [], [])] for _ in envs]
    scorers = [None] * len(envs)
    active = list(range(len(envs)))
    while active:
        views = [[envs[i].observation_for(obs[i], t) for i in active] for t in (0, 1)]
        chosen = [agents[t].act(np.stack(views[t]), deterministic) for t in (0, 1)]
        still = []
        for k, i in enumerate(active):
            joint = [GridSoccerEnv.action_for(chosen[t][k], t) for t in (0, 1)]
            obs[i], reward, term, trunc, info = envs[i].step(joint)
            for t in (0, 1):
                traces[i][t][0].append(views[t][k])
                traces[i][t][1].append(int(chosen[t][k]))
                traces[i][t][2].append(info["rewards"][t])
            if term or trunc:
                scorers[i] = info["scorer"]
            else:
                still.append(i)
        active = still
    episodes = [[Episode(np.array(o), np.array(a), np.array(r, dtype=np.float64))
                 for (o, a, r) in (traces[i][t] for i in range(len(envs)))] for t in (0, 1)]
    return episodes[0], episodes[1], scorers


def win_rates(agent_a, agent_b, n_games=200, seed=0, batch=50):
    """Fractions of `n_games` that A wins, B wins, and that end in a draw."""
    envs = [GridSoccerEnv() for _ in range(batch)]
    for k, env in enumerate(envs):
        env.reset(seed=seed + k)
    counts = {"A": 0, "B": 0, None: 0}
    played = 0
    while played < n_games:
        n = min(batch, n_games - played)
        _, _, scorers = play(envs[:n], (agent_a, agent_b))
        for s in scorers:
            counts[s] += 1
        played += n
    return {"win": counts["A"] / n_games, "loss": counts["B"] / n_games,
            "draw": counts[None] / n_games}


def train_independent(episodes, seed, eval_every=250, eval_episodes=200, against_random=False):
    """Train team A (and team B, unless `against_random`) for `episodes` games.

    Returns the agents and the evaluation log: one row per evaluation with the episode and
    each learner's win/loss/draw rates against the random team (and against each other).
    """
    if episodes < 1 or eval_every < 1 or eval_episodes < 1:
        raise UsageError("episodes, eval_every and eval_episodes must be positive")
    agent_a = make_agent(seed)
    agent_b = RandomTeam(seed + 1) if against_random else make_agent(seed + 1)
    envs = [GridSoccerEnv() for _ in range(AGENT["batch_episodes"])]
    for k, env in enumerate(envs):
        env.reset(seed=seed * 1000 + k)
    random_team = RandomTeam(seed + 2)
    log = []

    def evaluate(done):
        row = {"episode": done,
               "A_vs_random": win_rates(agent_a, random_team, eval_episodes, seed=10_000)}
        if not against_random:
            row["B_vs_random"] = win_rates(agent_b, random_team, eval_episodes, seed=10_000)
            row["A_vs_B"] = win_rates(agent_a, agent_b, eval_episodes, seed=20_000)
        log.append(row)

    evaluate(0)
    done = 0
    while done < episodes:
        eps_a, eps_b, _ = play(envs, (agent_a, agent_b))
        agent_a.update(eps_a)
        if not against_random:
            agent_b.update(eps_b)
        before, done = done, done + len(envs)
        if done // eval_every > before // eval_every:
            evaluate(done)
    return agent_a, agent_b, log


def run(args):
    torch.set_num_threads(1)
    with _runs.Run(NAME, args, args.seeds, [FILE]) as run:
        start = time.perf_counter()
        result = {"config": {**AGENT, "hidden_sizes": list(AGENT["hidden_sizes"])},
                  "episodes": args.episodes, "eval_every": args.eval_every,
                  "eval_episodes": args.eval_episodes, "vs_random": {}, "vs_learning": {}}
        for seed in args.seeds:
            _, _, log = train_independent(args.episodes, seed, args.eval_every, args.eval_episodes,
                                          against_random=True)
            result["vs_random"][str(seed)] = log
            print(f"seed {seed} vs random: {log[-1]}", file=sys.stderr)
            _, _, log = train_independent(args.episodes, seed, args.eval_every, args.eval_episodes)
            result["vs_learning"][str(seed)] = log
            print(f"seed {seed} vs learning: {log[-1]}", file=sys.stderr)
        result["seconds"] = round(time.perf_counter() - start, 1)
        return publish_json(run, FILE, result)
