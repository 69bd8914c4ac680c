"""A point on a table that must reach a goal: the smallest goal-conditioned task (unit 11).

FetchSlide's interface (observations as a dict with ``observation``, ``achieved_goal`` and
``desired_goal``, a sparse -1/0 reward, `compute_reward` for relabelled goals, episodes that
end only by the time limit) on a task that DDPG with hindsight experience replay learns in
seconds on a laptop CPU.
"""

import numpy as np
import gymnasium as gym
from gymnasium import spaces
from rlcourse.envs._render import checked_render_mode, without_render_mode


class PointGoalEnv(gym.Env):
    """
    A point moves on a square table towards a goal drawn at random for each episode.

    ## Description
    The point and the goal lie on the table ``[-1, 1] x [-1, 1]``. Each step the point
    moves by ``max_speed`` times the action (at most `max_speed` along each axis) and
    stops at the table's edge. The goal is reached when the point is within
    `distance_threshold` of it. Reaching it does not end the episode: as in the Fetch
    tasks, the point should get there and stay, until the time limit cuts the episode.

    The interface is that of Gymnasium-Robotics' goal environments (`GoalEnv`), so the
    methods written for FetchSlide work here unchanged: the observation says which goal
    was asked (``desired_goal``) and what was achieved (``achieved_goal``), and
    `compute_reward` gives the reward for any pair of them, which is what hindsight
    experience replay needs to relabel a stored episode with a goal it did reach.

    ## Action Space
    `Box(-1, 1, (2,), float32)`: the wished-for move along x and y, in units of
    `max_speed`. Actions outside [-1, 1] are clipped.

    ## Observation Space
    `Dict` of three `Box(-1, 1, (2,), float32)`:
    - ``observation``: the point's position (x, y);
    - ``achieved_goal``: the point's position again (the goal is a position);
    - ``desired_goal``: the goal's position.

    ## Starting State
    Point and goal uniformly at random on the table, at least ``2 * distance_threshold``
    apart, drawn with ``self.np_random`` (seed it with ``reset(seed=...)``).

    ## Rewards
    Sparse, as in FetchSlide: 0 when the point ends the step within `distance_threshold`
    of the goal, -1 otherwise. ``compute_reward(achieved_goal, desired_goal, info)`` gives
    it for arrays of goals (leading batch dimensions allowed).

    ## Episode End
    - Termination: never (``compute_terminated`` is always False).
    - Truncation: after `max_episode_steps` steps (20 in the registration).

    ## Information
    ``{"is_success": 1.0 or 0.0, "distance": float}`` from ``reset`` and ``step``:
    whether the point is within `distance_threshold` of the goal, and how far it is.

    ## Arguments
    ```python
    gym.make("rlcourse/PointGoal-v0", max_speed=0.2, distance_threshold=0.1,
             render_mode=None, max_episode_steps=20)
    ```
    - `max_speed`: the largest move along each axis in one step (0.2: the farthest goal
      is about 14 steps away).
    - `distance_threshold`: how close counts as reached (0.1).
    - `render_mode`: ``"ansi"`` (a text grid) or ``"rgb_array"`` (a 64 x 64 picture).

    ## Version History
    * v0: Initial version (rlcourse unit 11).
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 10}

    def __init__(self, max_speed: float = 0.2, distance_threshold: float = 0.1,
                 render_mode=None):
        if not 0.0 < max_speed <= 2.0:
            raise ValueError(f"max_speed must be in (0, 2], got {max_speed}")
        if not 0.0 < distance_threshold < 0.5:
            raise ValueError(f"distance_threshold must be in (0, 0.5), got {distance_threshold}")
        checked_render_mode(render_mode, self.metadata)
        self.max_speed = float(max_speed)
        self.distance_threshold = float(distance_threshold)
        self.render_mode = render_mode
        box = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = spaces.Dict(
            {"observation": box, "achieved_goal": box, "desired_goal": box})
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.position = np.zeros(2, np.float32)
        self.goal = np.zeros(2, np.float32)

    def compute_reward(self, achieved_goal, desired_goal, info=None):
        """0 where `achieved_goal` is within `distance_threshold` of `desired_goal`, else -1."""
        distance = np.linalg.norm(np.asarray(achieved_goal, np.float64)
                                  - np.asarray(desired_goal, np.float64), axis=-1)
        return -(distance > self.distance_threshold).astype(np.float64)

    def compute_terminated(self, achieved_goal, desired_goal, info=None):
        return False

    def compute_truncated(self, achieved_goal, desired_goal, info=None):
        return False

    def _obs(self):
        return {"observation": self.position.copy(), "achieved_goal": self.position.copy(),
                "desired_goal": self.goal.copy()}

    def _info(self):
        distance = float(np.linalg.norm(self.position - self.goal))
        return {"is_success": float(distance <= self.distance_threshold), "distance": distance}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        while True:
            position, goal = self.np_random.uniform(-1.0, 1.0, (2, 2))
            if np.linalg.norm(position - goal) >= 2 * self.distance_threshold:
                break
        self.position = position.astype(np.float32)
        self.goal = goal.astype(np.float32)
        return self._obs(), self._info()

    def step(self, action):
        given = action
        try:
            action = np.asarray(action)
        except (TypeError, ValueError):  # ragged lists
            action = None
        if action is not None and action.dtype.kind in "iuf":  # no strings, bools, objects
            action = np.clip(action.astype(np.float64).reshape(-1), -1.0, 1.0)
        else:
            action = None
        if action is None or action.shape != (2,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be two finite numbers (the move along x and y), "
                             f"got {given!r}")
        self.position = np.clip(self.position + self.max_speed * action, -1.0, 1.0).astype(
            np.float32)
        reward = float(self.compute_reward(self.position, self.goal))
        return self._obs(), reward, False, False, self._info()

    def render(self):
        if without_render_mode(self):
            return None
        if self.render_mode == "ansi":
            size = 11
            cells = [["." for _ in range(size)] for _ in range(size)]

            def cell(p):
                col, row = np.round((np.asarray(p) + 1.0) / 2.0 * (size - 1)).astype(int)
                return size - 1 - row, col

            r, c = cell(self.goal)
            cells[r][c] = "G"
            r, c = cell(self.position)
            cells[r][c] = "P"
            return "\n".join(" ".join(row) for row in cells) + "\n"
        size = 64
        image = np.full((size, size, 3), 236, dtype=np.uint8)
        yy, xx = np.mgrid[0:size, 0:size]
        x = (xx + 0.5) / size * 2.0 - 1.0
        y = 1.0 - (yy + 0.5) / size * 2.0
        near_goal = (x - self.goal[0]) ** 2 + (y - self.goal[1]) ** 2 <= self.distance_threshold ** 2
        image[near_goal] = (60, 170, 80)
        point = (x - self.position[0]) ** 2 + (y - self.position[1]) ** 2 <= 0.05 ** 2
        image[point] = (40, 100, 220)
        return image
