"""A 5x5 robot world: collect every object, avoid the obstacles (unit 09).

Standalone (not built on `rlcourse.envs.gridworld`): its state is the robot's cell *and*
which objects are still lying around, which a plain cell-indexed gridworld does not hold.
"""

import numpy as np
import gymnasium as gym
from gymnasium import spaces

from rlcourse.envs._render import checked_render_mode, draw_grid, text_grid, without_render_mode

# FrozenLake's numbering, as in rlcourse.envs.gridworld.
LEFT, DOWN, RIGHT, UP = 0, 1, 2, 3
MOVES = {LEFT: (0, -1), DOWN: (1, 0), RIGHT: (0, 1), UP: (-1, 0)}
ACTION_NAMES = ("left", "down", "right", "up")

# The robot starts top-left; four obstacles and three objects scattered over the grid.
DEFAULT_MAP = (
    "R...O",
    ".#.#.",
    "..#..",
    ".#.O.",
    "O....",
)

class RobotCollectEnv(gym.Env):
    """
    A robot in a small grid collects every object while avoiding obstacles.

    ## Description
    The robot starts in the cell marked ``R`` of the map and moves one cell per step.
    Objects (``O``) are picked up by stepping onto them; obstacles (``#``) and the outer
    wall block the way. The episode ends when the last object is picked up, so the best
    policy is the shortest tour through all the objects that avoids the obstacles.

    The default map (5x5, three objects, four obstacles)::

        R . . . O
        . # . # .
        . . # . .
        . # . O .
        O . . . .

    ## Action Space
    `Discrete(4)`, FrozenLake's numbering (as `rlcourse.envs.gridworld`):
    - 0: left
    - 1: down
    - 2: right
    - 3: up

    ## Observation Space
    `Discrete(nrow * ncol * 2**k)` for k objects: the integer
    ``(row * ncol + col) * 2**k + collected``, where bit i of ``collected`` is 1 once object
    i (in reading order of the map) has been picked up. `decode` turns it back into
    ``(row, col, collected)`` and `encode` the other way round. States whose cell is an
    obstacle are never visited.

    ## Starting State
    The robot on ``R``, no object collected (``collected = 0``).

    ## Rewards
    - `object_reward` (+10) for a step that picks up an object;
    - `obstacle_reward` (-10) for trying to move into an obstacle (the robot stays);
    - `step_reward` (-1) for every other step, bumping into the outer wall included
      (the robot stays).
    On the default map the shortest tour takes 12 steps, 3 of them pick up an object, so
    the best return is 3 * 10 - 9 = 21 (value iteration on `P` confirms it).

    ## Episode End
    - Termination: the last object is picked up.
    - Truncation: `max_steps` steps have passed (100 by default).

    ## Information
    ``step`` and ``reset`` return ``{"collected": number of objects picked up,
    "position": (row, col)}``.

    ## Arguments
    ```python
    gym.make("rlcourse/RobotCollect-v0", desc=None, max_steps=100, step_reward=-1.0,
             obstacle_reward=-10.0, object_reward=10.0, render_mode=None)
    ```
    - `desc`: the map as a list of equal-length strings of ``R`` (exactly one),
      ``O`` (at least one, at most 10), ``#`` and ``.``; `None` gives `DEFAULT_MAP`.
    - `max_steps`: the time limit, counted in this environment (its registration has no
      `max_episode_steps`), reported as `truncated`.
    - `render_mode`: ``"ansi"`` (text) or ``"rgb_array"`` (a picture, 32 pixels a cell).

    ``env.unwrapped.P[s][a]`` is the list ``[(1.0, next_state, reward, terminated)]`` of
    the (deterministic) model and ``initial_state_distrib`` the start distribution, as in
    Gymnasium's toy-text environments (so `rlcourse.tabular.ToyTextModel` can step it).

    ## Version History
    * v0: Initial version (rlcourse unit 09).
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(self, desc=None, max_steps: int = 100, step_reward: float = -1.0,
                 obstacle_reward: float = -10.0, object_reward: float = 10.0,
                 render_mode=None):
        desc = [str(row) for row in (DEFAULT_MAP if desc is None else desc)]
        if not desc or len({len(row) for row in desc}) != 1:
            raise ValueError("desc must be a non-empty list of strings of equal length, "
                             f"got {desc!r}")
        grid = np.array([list(row) for row in desc])
        unknown = set(grid.ravel()) - set("RO#.")
        if unknown:
            raise ValueError(f"desc may hold only 'R', 'O', '#' and '.', found {sorted(unknown)}")
        if (grid == "R").sum() != 1:
            raise ValueError(f"desc needs exactly one robot 'R', found {(grid == 'R').sum()}")
        if not 1 <= (grid == "O").sum() <= 10:
            raise ValueError(f"desc needs between 1 and 10 objects 'O', found {(grid == 'O').sum()}")
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps}")
        checked_render_mode(render_mode, self.metadata)
        self.desc = grid
        self.nrow, self.ncol = grid.shape
        self.start = tuple(int(v) for v in np.argwhere(grid == "R")[0])
        self.objects = [tuple(int(v) for v in p) for p in np.argwhere(grid == "O")]
        self.obstacles = {tuple(int(v) for v in p) for p in np.argwhere(grid == "#")}
        self.n_objects = len(self.objects)
        self.all_collected = 2 ** self.n_objects - 1
        self.max_steps = int(max_steps)
        self.step_reward = float(step_reward)
        self.obstacle_reward = float(obstacle_reward)
        self.object_reward = float(object_reward)
        self.render_mode = render_mode
        self.observation_space = spaces.Discrete(self.nrow * self.ncol * 2 ** self.n_objects)
        self.action_space = spaces.Discrete(4)
        self.P = {s: {a: [self._transition(s, a)] for a in range(4)}
                  for s in range(self.observation_space.n)}
        self.initial_state_distrib = np.zeros(self.observation_space.n)
        self.initial_state_distrib[self.encode(*self.start, 0)] = 1.0
        self.position, self.collected, self.steps = self.start, 0, 0
        self.last_action = None

    # -- the state as an integer --------------------------------------------------------

    def encode(self, row: int, col: int, collected: int) -> int:
        return (row * self.ncol + col) * 2 ** self.n_objects + collected

    def decode(self, state: int):
        cell, collected = divmod(int(state), 2 ** self.n_objects)
        return cell // self.ncol, cell % self.ncol, collected

    def _transition(self, state, action):
        """(probability, next state, reward, terminated) of `action` in `state`."""
        row, col, collected = self.decode(state)
        if collected == self.all_collected:      # absorbing: the episode has ended
            return (1.0, state, 0.0, True)
        dr, dc = MOVES[action]
        r, c = row + dr, col + dc
        if not (0 <= r < self.nrow and 0 <= c < self.ncol):
            return (1.0, state, self.step_reward, False)
        if (r, c) in self.obstacles:
            return (1.0, state, self.obstacle_reward, False)
        reward = self.step_reward
        if (r, c) in self.objects:
            bit = 1 << self.objects.index((r, c))
            if not collected & bit:
                collected |= bit
                reward = self.object_reward
        return (1.0, self.encode(r, c, collected), reward, collected == self.all_collected)

    def _state(self):
        return self.encode(*self.position, self.collected)

    def _info(self):
        return {"collected": int(bin(self.collected).count("1")), "position": self.position}

    # -- Gymnasium API -------------------------------------------------------------------

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.position, self.collected, self.steps = self.start, 0, 0
        self.last_action = None
        return self._state(), self._info()

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action must be 0 (left), 1 (down), 2 (right) or 3 (up), "
                             f"got {action!r}")
        _, state, reward, terminated = self.P[self._state()][int(action)][0]
        row, col, self.collected = self.decode(state)
        self.position = (row, col)
        self.steps += 1
        self.last_action = int(action)
        truncated = self.steps >= self.max_steps and not terminated
        return state, reward, terminated, truncated, self._info()

    def render(self):
        if without_render_mode(self):
            return None
        remaining = [p for i, p in enumerate(self.objects) if not self.collected & (1 << i)]
        if self.render_mode == "rgb_array":
            return draw_grid(self.nrow, self.ncol, obstacles=self.obstacles,
                             objects=remaining, robot=self.position)
        last = ACTION_NAMES[self.last_action] if self.last_action is not None else None
        return text_grid(self.nrow, self.ncol, [("R", [self.position]), ("#", self.obstacles),
                                                ("O", remaining)], last)
