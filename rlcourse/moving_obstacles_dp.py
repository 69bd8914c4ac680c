"""The exact optimum of `rlcourse/MovingObstacles-v0` by backward induction (unit 10).

The world is small enough to solve exactly. Its state is the robot's cell, the ORDERED
tuple of obstacle cells (the obstacles move one at a time in index order, so which one is
first matters) and the number of steps taken (the time limit truncates after `max_steps`).
On the default 5 x 5 grid with 3 obstacles that is 25 robot cells x 24 * 23 * 22 = 12,144
obstacle tuples per time step. The obstacles move whatever the robot does, so their
transition p(o' | o) is computed once (`obstacle_model`) and every backup is a gather over
it. With ``V[max_steps] = 0`` and, for t = max_steps - 1 down to 0 (S&B 2nd ed., section 4.4,
value iteration, run as finite-horizon backward induction; section 3.6, the Bellman
optimality equations 3.19 and 3.20):

    Q[t](r, o, a) = sum_o' p(o' | o) [ R_collision                    if r' in o'
                                       R(r, a) + gamma V[t+1](r', o')  otherwise ]
    V[t](r, o)    = max_a Q[t](r, o, a)

where r' is the robot's cell after action a (it stays, and R(r, a) is the off-grid
penalty, when a leads off the grid; otherwise R is the step reward); walking into an
obstacle (r' in o) gives R_collision and reaching the goal R_goal at once, before the
obstacles move. A fixed policy is evaluated by the same recursion with the expectation
over its actions in place of the max (S&B eq. 4.4, one backup per step of the horizon).

Which quantity is "optimal" depends on the rewards: `ENV_REWARDS` are the environment's
(+1 goal, -1 collision, -1 off the grid), and with gamma = 1 V is the expected
undiscounted return, the `mean_return` that ``rlcourse train moving-obstacles`` logs;
`SUCCESS` (+1 at the goal, nothing else) with gamma = 1 makes V the probability of
reaching the goal within the time limit, its `success`. The two optimal policies differ: the
return-optimal one also avoids collisions and off-grid steps that cost nothing in success.

    obstacle_model(size, n_obstacles)     the states and p(o' | o)
    backward_induction(model, ...)        optimal V[0] and the time-dependent optimal policy
    evaluate_policy(model, policy, ...)   V[0] of a fixed policy, exactly
    start_value(model, V0)                V[0] averaged over the reset distribution
    state_of(model, env)                  (t, robot, tuple index) of a running environment
    table_policy(model, table)            the policy that reads a (t, robot, tuple) table
    simulate(model, policy, episodes)     Monte Carlo in the real environment
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import rlcourse.envs  # noqa: F401  (registers the ids)
from rlcourse import validate
from rlcourse.envs.moving_obstacles import OBSTACLE_MOVES
from rlcourse.envs.robot import MOVES

ENV_ID = "rlcourse/MovingObstacles-v0"


@dataclass(frozen=True)
class Rewards:
    """The rewards of the model: at the goal, for a collision, for a step off the grid
    (the robot stays) and for any other step."""

    goal: float = 1.0
    collision: float = -1.0
    off_grid: float = -1.0
    step: float = 0.0


#: the environment's rewards (with step_reward 0): V is the expected return
ENV_REWARDS = Rewards()
#: +1 at the goal only: with gamma = 1, V is the probability of reaching the goal in time
SUCCESS = Rewards(goal=1.0, collision=0.0, off_grid=0.0, step=0.0)
#: +1 for a collision only: with gamma = 1, V is the probability of a collision
COLLISION = Rewards(goal=0.0, collision=1.0, off_grid=0.0, step=0.0)


@dataclass(frozen=True)
class ObstacleModel:
    """The states of a ``size`` x ``size`` world with `n_obstacles`, and p(o' | o).

    Cells are numbered row by row, ``cell = row * size + col``; the goal is the last one,
    ``size**2 - 1``, so the cells an obstacle may occupy are 0 .. size**2 - 2.
    `tuples[i]` is the i-th ordered tuple of distinct obstacle cells; `index` maps a tuple
    to i (``index[c0, c1, ...]``, -1 where two cells coincide). The obstacles' move is a
    sequence of `stages`, one per obstacle in index order: in stage j, from tuple i the
    tuple becomes ``successors[i, b]`` with probability ``probabilities[i, b]`` (padding
    has probability 0), so p(o' | o) is the product of the stages' matrices.
    `occupied[i, cell]` says whether tuple i covers cell; `starts` are the tuples ``reset``
    draws, each with the same probability.
    """

    size: int
    n_obstacles: int
    max_steps: int
    tuples: np.ndarray
    index: np.ndarray
    stages: tuple            # of (successors, probabilities), each [tuple, branch]
    occupied: np.ndarray
    starts: np.ndarray

    @property
    def n_cells(self) -> int:
        return self.size * self.size

    @property
    def goal(self) -> int:
        return self.n_cells - 1

    @property
    def start(self) -> int:
        return 0


def _moves(size):
    """``(next_cell[cell, action], off_grid[cell, action])`` for the robot (MOVES' numbering)."""
    cells = np.arange(size * size)
    rows, cols = np.divmod(cells, size)
    next_cell = np.empty((size * size, len(MOVES)), dtype=np.int64)
    off_grid = np.zeros((size * size, len(MOVES)), dtype=bool)
    for action, (dr, dc) in MOVES.items():
        r, c = rows + dr, cols + dc
        inside = (0 <= r) & (r < size) & (0 <= c) & (c < size)
        next_cell[:, action] = np.where(inside, r * size + c, cells)
        off_grid[:, action] = ~inside
    return next_cell, off_grid


def obstacle_model(size: int = 5, n_obstacles: int = 3, max_steps: int = 50) -> ObstacleModel:
    """The states and the obstacles' transition of ``MovingObstaclesEnv(size, n_obstacles)``.

    As in its `_move_obstacles`: obstacle 0, then 1, ... each takes a move uniformly at
    random among stay/up/down/left/right that keep it on the grid, off the goal and off the
    cells the other obstacles occupy at that moment (the earlier ones already moved). So
    stage j moves obstacle j given the tuple as the earlier stages left it.
    """
    # the environment checks these arguments itself and says what is allowed
    gym.make(ENV_ID, size=size, n_obstacles=n_obstacles, max_steps=max_steps)
    size, k = int(size), int(n_obstacles)
    m = size * size - 1                                       # cells an obstacle may occupy
    tuples = np.array(list(itertools.permutations(range(m), k)), dtype=np.int64).reshape(-1, k)
    n = len(tuples)
    index = np.full((m,) * k, -1, dtype=np.int64)
    index[tuple(tuples.T)] = np.arange(n)

    moves = np.array(OBSTACLE_MOVES)
    stages = []
    for j in range(k):
        rows, cols = np.divmod(tuples[:, j], size)
        r, c = rows[:, None] + moves[:, 0], cols[:, None] + moves[:, 1]
        target = r * size + c                                             # [tuple, move]
        allowed = (0 <= r) & (r < size) & (0 <= c) & (c < size) & (target != m)
        others = np.delete(tuples, j, axis=1)
        allowed &= ~(target[:, :, None] == others[:, None, :]).any(axis=2)
        moved = np.repeat(tuples[:, None, :], len(moves), axis=1)
        moved[:, :, j] = np.where(allowed, target, tuples[:, j:j + 1])
        successors = np.where(allowed, index[tuple(np.moveaxis(moved, 2, 0))], 0)
        probabilities = allowed / allowed.sum(axis=1, keepdims=True)     # staying is allowed
        stages.append((successors, probabilities))

    occupied = np.zeros((n, size * size), dtype=bool)
    occupied[np.repeat(np.arange(n), k), tuples.reshape(-1)] = True
    near_start = {0, 1, size, size + 1}
    allowed_start = np.array([c not in near_start for c in range(m)])
    starts = np.nonzero(allowed_start[tuples].all(axis=1))[0]
    return ObstacleModel(size, k, int(max_steps), tuples, index, tuple(stages), occupied,
                         starts)


def _after_obstacles_move(model, values):
    """E[values[r, o'] | o] = sum_o' p(o' | o) values[r, o'] for every r and o: [r, o].

    The last stage first: with the stages' matrices P_0 ... P_{k-1}, p = P_0 P_1 ... P_{k-1}.
    """
    for successors, probabilities in reversed(model.stages):
        values = (values[:, successors] * probabilities).sum(axis=2)
    return values


def _backup(model, V_next, rewards, gamma, hit):
    """Q[a, r, o] for one step, from V_next[r, o] (the value one step later) and
    hit[r, o] = p(an obstacle moves onto cell r | o)."""
    next_cell, off_grid = _moves(model.size)
    walked_in = model.occupied.T                                   # [cell, o]
    # after the obstacles move: R_collision if they hit the robot, else gamma V(r', o')
    landing = np.where(walked_in, rewards.collision, gamma * V_next)      # [r', o']
    expected = _after_obstacles_move(model, landing)                      # [r', o]
    Q = np.empty((len(MOVES), *landing.shape))
    for action in MOVES:
        target = next_cell[:, action]                                     # [r]
        base = np.where(off_grid[:, action], rewards.off_grid, rewards.step)[:, None]
        q = expected[target] + base * (1.0 - hit[target])
        q = np.where(walked_in[target], rewards.collision, q)
        q[target == model.goal] = rewards.goal
        Q[action] = q
    return Q


def _check(model, gamma):
    if not isinstance(model, ObstacleModel):
        raise TypeError(f"expected an ObstacleModel, got {type(model).__name__}: build one "
                        f"with obstacle_model(size, n_obstacles, max_steps)")
    return validate.discount("gamma", gamma, fix="gamma is the discount rate (S&B eq. 3.8), "
                             "1.0 for the undiscounted return the evaluations report")


def backward_induction(model: ObstacleModel, rewards: Rewards = ENV_REWARDS, gamma=1.0):
    """The optimal values and policy over the whole time limit: ``(V0, policy)``.

    ``V0[r, o]`` is the best expected sum of (discounted) rewards from robot cell r and
    obstacle tuple o at time 0 (meaningless where the robot stands on the goal or an
    obstacle: those states end the episode); ``policy[t, r, o]`` the optimal action at time t
    (int8, the first best action where several tie). S&B 2nd ed., section 4.4 and the
    Bellman optimality equation (3.19/3.20), backed up from ``V[max_steps] = 0``.
    """
    gamma = _check(model, gamma)
    V = np.zeros((model.n_cells, len(model.tuples)))
    policy = np.empty((model.max_steps, model.n_cells, len(model.tuples)), dtype=np.int8)
    hit = _after_obstacles_move(model, model.occupied.T)
    for t in range(model.max_steps - 1, -1, -1):
        Q = _backup(model, V, rewards, gamma, hit)
        policy[t] = Q.argmax(axis=0)
        V = Q.max(axis=0)
    return V, policy


def _probabilities(model, policy, t):
    """pi(a | r, o) at time t as an array [a, r, o] from an action table or probabilities."""
    policy = np.asarray(policy)
    shape = (model.n_cells, len(model.tuples))
    if policy.dtype.kind in "iu":
        table = policy[t] if policy.shape == (model.max_steps, *shape) else policy
        if table.shape != shape:
            raise ValueError(f"an action table has shape {shape} (robot cell, obstacle tuple) "
                             f"or {(model.max_steps, *shape)} (time first), got {policy.shape}")
        return (table[None] == np.arange(len(MOVES))[:, None, None]).astype(float)
    table = policy[t] if policy.shape == (model.max_steps, *shape, len(MOVES)) else policy
    table = np.broadcast_to(table, (*shape, len(MOVES)))
    if not np.allclose(table.sum(axis=-1), 1.0):
        raise ValueError("policy probabilities must sum to 1 over the 4 actions in every state")
    return np.moveaxis(table, -1, 0)


def evaluate_policy(model: ObstacleModel, policy, rewards: Rewards = ENV_REWARDS, gamma=1.0):
    """``V0[r, o]`` of a fixed policy: the same backups with the expectation over its actions.

    `policy` is an integer action table ``[r, o]`` (stationary) or ``[t, r, o]``, or
    probabilities ``[r, o, a]`` / ``[t, r, o, a]`` (anything that broadcasts to them, e.g.
    ``np.full(4, 0.25)`` for the random policy). S&B 2nd ed., eq. 4.4, as backward induction.
    """
    gamma = _check(model, gamma)
    V = np.zeros((model.n_cells, len(model.tuples)))
    hit = _after_obstacles_move(model, model.occupied.T)
    for t in range(model.max_steps - 1, -1, -1):
        V = (_probabilities(model, policy, t) * _backup(model, V, rewards, gamma, hit)).sum(axis=0)
    return V


def start_value(model: ObstacleModel, V0) -> float:
    """V0 at the start, averaged over ``reset``'s obstacles (uniform over `model.starts`)."""
    return float(np.asarray(V0)[model.start, model.starts].mean())


def state_of(model: ObstacleModel, env):
    """``(t, robot cell, obstacle tuple index)`` of a (wrapped) MovingObstacles environment."""
    world = env.unwrapped
    cells = tuple(r * model.size + c for r, c in world.obstacles)
    return world.steps, world.robot[0] * model.size + world.robot[1], \
        int(model.index[cells]) if cells else 0


def table_policy(model: ObstacleModel, table):
    """A policy ``env -> action`` that looks its action up in a ``[t, r, o]`` table."""
    return lambda env: int(table[state_of(model, env)])


def observations(model: ObstacleModel) -> np.ndarray:
    """The environment's observation of every state ``[r, o]``: (cells * tuples, 3, size, size).

    For an agent that reads observations (`policy_table`); rows where the robot stands on
    an obstacle are observations no episode shows.
    """
    n, size = len(model.tuples), model.size
    planes = np.zeros((model.n_cells, n, 3, model.n_cells), dtype=np.float32)
    planes[np.arange(model.n_cells), :, 0, np.arange(model.n_cells)] = 1.0
    planes[:, :, 1, model.goal] = 1.0
    planes[:, :, 2, :] = model.occupied[None].astype(np.float32)
    return planes.reshape(model.n_cells * n, 3, size, size)


def policy_table(model: ObstacleModel, act, batch: int = 20_000) -> np.ndarray:
    """``act(observations) -> actions`` (or probabilities, batch x 4) on every state, as a
    stationary table ``[r, o]`` (or ``[r, o, a]``) for `evaluate_policy`."""
    obs = observations(model)
    parts = [np.asarray(act(obs[i:i + batch])) for i in range(0, len(obs), batch)]
    table = np.concatenate(parts)
    return table.reshape(model.n_cells, len(model.tuples), *table.shape[1:])


@dataclass
class Simulation:
    """Monte Carlo episodes in the real environment: per-episode return, success, collision."""

    returns: np.ndarray
    success: np.ndarray
    collision: np.ndarray

    def interval(self, values, z=3.29):
        """(mean, half-width) of the normal interval, z = 3.29 for 99.9%."""
        values = np.asarray(values, dtype=float)
        return float(values.mean()), float(z * values.std(ddof=1) / np.sqrt(len(values)))


def simulate(model: ObstacleModel, policy, episodes: int, seed: int = 0) -> Simulation:
    """Play `episodes` episodes of ``gym.make(ENV_ID, ...)`` (the model's size, obstacles and
    time limit), episode i from ``reset(seed=seed + i)``, with ``policy(env) -> action``."""
    episodes = validate.positive_int("episodes", episodes)
    seed = validate.seed("seed", seed)
    env = gym.make(ENV_ID, size=model.size, n_obstacles=model.n_obstacles,
                   max_steps=model.max_steps)
    returns, success, collision = np.zeros(episodes), np.zeros(episodes), np.zeros(episodes)
    for i in range(episodes):
        env.reset(seed=seed + i)
        terminated = truncated = False
        while not (terminated or truncated):
            _, reward, terminated, truncated, info = env.step(policy(env))
            returns[i] += reward
        collision[i] = info["collision"]
        success[i] = terminated and not info["collision"]
    return Simulation(returns, success, collision)
