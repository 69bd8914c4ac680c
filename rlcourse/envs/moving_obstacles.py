"""A dynamic world: a robot walks to its goal while obstacles move at random (unit 10).

The obstacles really move, one random step each per time step, drawn from the generator
that ``reset(seed=...)`` seeds, and the observation shows them. `evaluate_outcomes` plays a
policy and counts how its episodes end (goal, collision or time limit).
"""

import numpy as np
import gymnasium as gym
from gymnasium import spaces

from rlcourse.envs._render import checked_render_mode, draw_grid, text_grid, without_render_mode
from rlcourse.envs.robot import ACTION_NAMES, MOVES

# An obstacle's possible moves: stay, up, down, left, right.
OBSTACLE_MOVES = ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1))


class MovingObstaclesEnv(gym.Env):
    """
    A robot crosses a grid to a goal while obstacles wander about at random.

    ## Description
    The robot starts in the top-left corner of a `size` x `size` grid (5 x 5 by default)
    and must reach the goal in the bottom-right corner. `n_obstacles` obstacles (3 by
    default) start on random free cells and, after every move of the robot, each one
    either stays or moves one cell up, down, left or right, uniformly at random among the
    moves that keep it on the grid, off the goal and off the other obstacles. Running into an obstacle, or an obstacle running into the robot,
    is a collision and ends the episode. The robot cannot plan one fixed path: it has to
    look at where the obstacles are now.

    ## Action Space
    `Discrete(4)`, FrozenLake's numbering: 0 left, 1 down, 2 right, 3 up.

    ## Observation Space
    `Box(0, 1, (3, size, size), float32)`: three 0/1 planes, the robot's cell, the
    goal's cell and the obstacles' cells (an image with three channels).

    ## Starting State
    The robot at (0, 0), the goal at (size - 1, size - 1), the obstacles on distinct
    random cells that are neither of those two nor next to the robot's start, drawn with
    ``self.np_random``.

    ## Rewards
    +1 for reaching the goal; -1 for a collision; -1 for trying to step off
    the grid (the robot stays); `step_reward` (0 by default) otherwise.

    ## Episode End
    - Termination: the robot reaches the goal, or collides with an obstacle.
    - Truncation: `max_steps` steps have passed (50 by default).

    ## Information
    ``{"collision": bool, "obstacles": list of (row, col)}`` from ``reset`` and ``step``.

    ## Arguments
    ```python
    gym.make("rlcourse/MovingObstacles-v0", size=5, n_obstacles=3, max_steps=50,
             step_reward=0.0, render_mode=None)
    ```
    - `size`: the side of the grid (at least 3).
    - `n_obstacles`: how many obstacles (at least 0, leaving free cells for them).
    - `max_steps`: the time limit, counted in this environment, reported as `truncated`.
    - `step_reward`: the reward of an ordinary step (a small negative value hurries the
      robot; with 0 only the discount does).
    - `render_mode`: ``"ansi"`` (text) or ``"rgb_array"`` (a picture, 32 pixels a cell).

    ## Version History
    * v0: Initial version (rlcourse unit 10).
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(self, size: int = 5, n_obstacles: int = 3, max_steps: int = 50,
                 step_reward: float = 0.0, render_mode=None):
        if size < 3:
            raise ValueError(f"size must be at least 3, got {size}")
        free = size * size - 5          # minus the goal, the start and the start's 3 neighbours
        if not 0 <= n_obstacles <= free - 1:
            raise ValueError(f"n_obstacles must be between 0 and {free - 1} on a {size}x{size} "
                             f"grid, got {n_obstacles}")
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps}")
        checked_render_mode(render_mode, self.metadata)
        self.size, self.n_obstacles = int(size), int(n_obstacles)
        self.max_steps, self.step_reward = int(max_steps), float(step_reward)
        self.render_mode = render_mode
        self.start, self.goal = (0, 0), (size - 1, size - 1)
        self.observation_space = spaces.Box(0.0, 1.0, (3, size, size), dtype=np.float32)
        self.action_space = spaces.Discrete(4)
        self.robot, self.obstacles, self.steps = self.start, [], 0
        self.collision, self.last_action = False, None

    def _observation(self):
        planes = np.zeros((3, self.size, self.size), dtype=np.float32)
        planes[0][self.robot] = 1.0
        planes[1][self.goal] = 1.0
        for position in self.obstacles:
            planes[2][position] = 1.0
        return planes

    def _info(self):
        return {"collision": self.collision, "obstacles": list(self.obstacles)}

    def _move_obstacles(self):
        """Each obstacle in turn takes a uniformly random allowed move (staying is allowed)."""
        for i, (r, c) in enumerate(self.obstacles):
            others = set(self.obstacles[:i] + self.obstacles[i + 1:])
            allowed = []
            for dr, dc in OBSTACLE_MOVES:
                cell = (r + dr, c + dc)
                if (0 <= cell[0] < self.size and 0 <= cell[1] < self.size
                        and cell not in others and cell != self.goal):
                    allowed.append(cell)
            self.obstacles[i] = allowed[int(self.np_random.integers(len(allowed)))]

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        near_start = {self.start, (0, 1), (1, 0), (1, 1)}
        cells = [(r, c) for r in range(self.size) for c in range(self.size)
                 if (r, c) not in near_start and (r, c) != self.goal]
        chosen = self.np_random.choice(len(cells), size=self.n_obstacles, replace=False)
        self.obstacles = [cells[int(i)] for i in chosen]
        self.robot, self.steps = self.start, 0
        self.collision, self.last_action = False, None
        return self._observation(), self._info()

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action must be 0 (left), 1 (down), 2 (right) or 3 (up), "
                             f"got {action!r}")
        self.steps += 1
        self.last_action = int(action)
        dr, dc = MOVES[int(action)]
        r, c = self.robot[0] + dr, self.robot[1] + dc
        reward, terminated = self.step_reward, False
        if not (0 <= r < self.size and 0 <= c < self.size):
            reward = -1.0                              # off the grid: stay, pay
        else:
            self.robot = (r, c)
        if self.robot in self.obstacles:               # walked into an obstacle
            self.collision, reward, terminated = True, -1.0, True
        elif self.robot == self.goal:
            reward, terminated = 1.0, True
        else:
            self._move_obstacles()
            if self.robot in self.obstacles:           # an obstacle walked into the robot
                self.collision, reward, terminated = True, -1.0, True
        truncated = self.steps >= self.max_steps and not terminated
        return self._observation(), reward, terminated, truncated, self._info()

    def render(self):
        if without_render_mode(self):
            return None
        if self.render_mode == "rgb_array":
            return draw_grid(self.size, self.size, goals=[self.goal], movers=self.obstacles,
                             robot=self.robot)
        last = ACTION_NAMES[self.last_action] if self.last_action is not None else None
        return text_grid(self.size, self.size, [("X" if self.collision else "R", [self.robot]),
                                                ("*", self.obstacles), ("G", [self.goal])], last)


def evaluate_outcomes(policy, envs, seed=20_000):
    """Play one episode per environment side by side: (returns, reached the goal, collided).

    `policy(obs_batch) -> actions`, as for `rlcourse.deep.common.evaluate`; episode i starts
    from ``reset(seed=seed + i)``. An episode that terminates ends at the goal or in a
    collision (``info["collision"]``); one cut off by the time limit did neither.
    """
    from rlcourse.deep.common import evaluate

    returns, terminated, infos = evaluate(policy, envs, seed, outcomes=True)
    collision = np.array([t and bool(info["collision"]) for t, info in zip(terminated, infos)],
                         dtype=bool)
    return returns, terminated & ~collision, collision
