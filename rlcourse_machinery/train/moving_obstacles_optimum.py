"""The exact optimum of question 14's moving-obstacles world, beside random and A2C (unit 10).

    rlcourse train moving-obstacles-optimum --out rlcourse/data/moving_obstacles --publish

Backward induction over the 50 steps of `rlcourse/MovingObstacles-v0` (robot cell x ordered
obstacle tuple x time, `rlcourse.moving_obstacles_dp`) gives the best the robot can do,
measured as ``rlcourse train moving-obstacles`` measures A2C: the probability of reaching
the goal within the time limit (`success`) and the expected undiscounted sum of rewards
(`mean_return`; gamma = 1, as its evaluations sum the rewards). The two optima come from
different policies: the success-optimal one may step off the grid (-1 each, no effect on
success) to wait, the return-optimal one pays for every such step and for a collision. The
optimum of A2C's own training objective, the return discounted with A2C's gamma (0.99), is
given as well. The random policy and the shipped A2C policy
(``moving_obstacles_a2c.pt``; greedy and sampled) are evaluated exactly by the same
backups on every state. Each optimal policy and the greedy A2C network are then played for
``--episodes`` episodes in the real environment (reset seeds ``--seed`` and up): the
Monte Carlo means with their 99.9% normal intervals (3.29 standard errors) are recorded
beside the exact values. The result goes to ``OUT/optimum.json`` at the end of the run
(``OUT`` inside ``rlcourse/data/`` needs ``--publish``). ``--size``, ``--obstacles`` and
``--max-steps`` solve another world (A2C is evaluated only in the default one, where it
was trained).
"""

import hashlib
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from rlcourse import data
from rlcourse_machinery import arguments
from rlcourse import moving_obstacles_dp as dp
from rlcourse.errors import InvalidValue, UsageError
from rlcourse_machinery.train import _runs

NAME = "moving-obstacles-optimum"

FILE = "optimum.json"
DATA = data.ROOT / "moving_obstacles"
POLICY = "moving_obstacles_a2c.pt"
DEFAULT_WORLD = (5, 3, 50)          # size, obstacles, time limit: the one A2C learned
Z = 3.29                            # a 99.9% normal interval
DIGITS = 6


def add_arguments(parser):
    parser.add_argument("--episodes", type=int, action=arguments.COUNT, default=10_000,
                        help="Monte Carlo episodes per checked policy (default: 10000)")
    parser.add_argument("--seed", type=int, action=arguments.SEED, default=0,
                        help="episode i starts from reset(seed=SEED + i) (default: 0)")
    parser.add_argument("--size", type=int, default=DEFAULT_WORLD[0],
                        help="side of the grid (default: 5)")
    parser.add_argument("--obstacles", type=int, default=DEFAULT_WORLD[1],
                        help="number of obstacles (default: 3)")
    parser.add_argument("--max-steps", type=int, action=arguments.COUNT,
                        default=DEFAULT_WORLD[2], help="time limit (default: 50)")
    _runs.add_arguments(parser, f"folder that receives {FILE} at the end of the run")


def _round(x):
    return round(float(x), DIGITS)


def _exact(model, policy, gamma_a2c=None):
    """Success, collision and undiscounted return of `policy` (and its discounted return)."""
    value = {"success": dp.SUCCESS, "collision": dp.COLLISION, "return": dp.ENV_REWARDS}
    result = {k: _round(dp.start_value(model, dp.evaluate_policy(model, policy, rewards)))
              for k, rewards in value.items()}
    if gamma_a2c is not None:
        result["discounted_return"] = _round(dp.start_value(
            model, dp.evaluate_policy(model, policy, dp.ENV_REWARDS, gamma_a2c)))
    return result


def _monte_carlo(runs: dp.Simulation):
    def interval(values):
        mean, half_width = runs.interval(values, Z)
        return {"mean": _round(mean), "half_width": _round(half_width)}

    return {"success": interval(runs.success), "collision": interval(runs.collision),
            "return": interval(runs.returns)}


def _a2c_monte_carlo(agent, episodes, seed, batch=500):
    """The greedy network itself (not its table) in the real environment, as the training
    command's evaluations play it."""
    from rlcourse.envs.moving_obstacles import evaluate_outcomes

    parts = []
    for first in range(0, episodes, batch):
        envs = [gym.make(dp.ENV_ID) for _ in range(min(batch, episodes - first))]
        parts.append(evaluate_outcomes(lambda o: agent.predict(o, deterministic=True)[0],
                                       envs, seed + first))
    returns, success, collision = (np.concatenate(column) for column in zip(*parts))
    return dp.Simulation(returns, success, collision)


def solve(size, obstacles, max_steps, episodes, seed, policy_path=None):
    """The whole result (a dict) for one world; `policy_path`: the A2C checkpoint or None."""
    def say(text):
        print(text, file=sys.stderr, flush=True)

    model = dp.obstacle_model(size, obstacles, max_steps)
    say(f"{model.n_cells} robot cells x {len(model.tuples)} obstacle tuples x {max_steps} steps")
    result = {"env_id": dp.ENV_ID, "size": size, "n_obstacles": obstacles,
              "max_steps": max_steps, "step_reward": 0.0, "gamma": 1.0,
              "states_per_step": model.n_cells * len(model.tuples),
              "start_states": len(model.starts),
              "monte_carlo": {"episodes": episodes, "seeds": [seed, seed + episodes - 1],
                              "interval": f"mean +- half_width, {Z} standard errors (99.9%)"}}
    agent = None
    gamma_a2c = 0.99
    if policy_path is not None:
        from rlcourse_machinery.train.moving_obstacles import load_policy

        agent = load_policy(policy_path)
        gamma_a2c = float(agent.hyperparameters["gamma"])

    def play(policy):
        return _monte_carlo(dp.simulate(model, dp.table_policy(model, policy), episodes, seed))

    say("optimal success probability ...")
    V0, best_success = dp.backward_induction(model, dp.SUCCESS)
    result["optimal_success"] = {
        "objective": "probability of reaching the goal within max_steps",
        "success": _round(dp.start_value(model, V0)),
        "monte_carlo": play(best_success)}
    say("optimal expected return ...")
    V0, best_return = dp.backward_induction(model, dp.ENV_REWARDS)
    result["optimal_return"] = {
        "objective": "expected undiscounted return (+1 goal, -1 collision, -1 off the grid)",
        **_exact(model, best_return), "monte_carlo": play(best_return)}
    assert result["optimal_return"]["return"] == _round(dp.start_value(model, V0))
    say(f"optimal discounted return (gamma {gamma_a2c}) ...")
    V0, best_discounted = dp.backward_induction(model, dp.ENV_REWARDS, gamma_a2c)
    result["optimal_discounted_return"] = {
        "objective": "expected return discounted with A2C's gamma (its training objective)",
        "gamma": gamma_a2c, "discounted_return": _round(dp.start_value(model, V0)),
        **_exact(model, best_discounted)}
    say("random policy ...")
    result["random"] = _exact(model, np.full(4, 0.25), gamma_a2c)
    result["a2c"] = None
    if agent is not None:
        say("shipped A2C policy ...")
        greedy = dp.policy_table(model, lambda o: agent.predict(o, deterministic=True)[0])
        sampled = dp.policy_table(model, lambda o: agent.policy.probabilities(o)).astype(float)
        sampled /= sampled.sum(axis=-1, keepdims=True)
        result["a2c"] = {
            "file": POLICY, "sha256": hashlib.sha256(policy_path.read_bytes()).hexdigest(),
            "trained_steps": int(agent.num_timesteps),
            "greedy": {**_exact(model, greedy, gamma_a2c),
                       "monte_carlo": _monte_carlo(_a2c_monte_carlo(agent, episodes, seed))},
            "sampled": _exact(model, sampled, gamma_a2c)}
    return result


def run(args):
    world = (args.size, args.obstacles, args.max_steps)
    try:                                     # the world's own checks, before any work
        gym.make(dp.ENV_ID, size=args.size, n_obstacles=args.obstacles,
                 max_steps=args.max_steps)
    except ValueError as error:
        raise InvalidValue(f"--size {args.size} --obstacles {args.obstacles} --max-steps "
                           f"{args.max_steps}: {error}") from None
    policy = shipped_policy() if world == DEFAULT_WORLD else None
    with _runs.Run(NAME, args, [args.seed], [FILE]) as run:
        start = time.perf_counter()
        result = solve(*world, args.episodes, args.seed, policy)
        result["seconds"] = round(time.perf_counter() - start, 1)
        text = json.dumps(result, indent=1) + "\n"
        run.path(FILE).write_text(text)                # the run folder keeps its own copy
        run.publish({FILE: text})
    summary = {"out": str(run.out / FILE), "optimal_success": result["optimal_success"]["success"],
               "optimal_return": result["optimal_return"]["return"],
               "seconds": result["seconds"]}
    if result["a2c"] is not None:
        summary["a2c_success"] = result["a2c"]["greedy"]["success"]
    return summary


def shipped_policy():
    """The shipped A2C checkpoint."""
    return DATA / POLICY


def load(path=None) -> dict:
    """The shipped ``optimum.json`` (or the one at `path`)."""
    path = Path(path) if path is not None else DATA / FILE
    if not path.exists():
        raise UsageError(f"no optimum at {path}: run `rlcourse train moving-obstacles-optimum "
                         f"--out {path.parent} --publish`")
    return json.loads(path.read_text())
