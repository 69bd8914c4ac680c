"""Two-team grid soccer (after Littman 1994, with a kick), with rules in which the ball really moves."""

from __future__ import annotations

import numpy as np
from gymnasium import Env, spaces

from rlcourse import validate
from rlcourse.envs._render import checked_render_mode, without_render_mode

STAY, UP, DOWN, LEFT, RIGHT, KICK = range(6)
ACTION_NAMES = ("STAY", "UP", "DOWN", "LEFT", "RIGHT", "KICK")
_ACTIONS_FIX = "a player's action is a whole number 0..5 (" + ", ".join(
    f"{i} {name}" for i, name in enumerate(ACTION_NAMES)) + ")"
MOVES = {UP: (-1, 0), DOWN: (1, 0), LEFT: (0, -1), RIGHT: (0, 1)}
LOOSE, TEAM_A, TEAM_B = 0, 1, 2
_MIRROR_ACTION = np.array([STAY, UP, DOWN, RIGHT, LEFT, KICK])


class GridSoccerEnv(Env):
    """
    Two teams, one player each, play soccer on a small grid: carry the ball, kick it, score.

    ## Description
    The field has `height` rows and `width` columns. Team A (blue) defends the left edge
    and attacks the right one; team B (red) the opposite. A goal mouth is the middle
    `goal_width` rows of each end line. The rules follow Littman's grid soccer ("Markov
    games as a framework for multi-agent reinforcement learning", ICML 1994), with a kick
    added:

    * Each step both players act; their actions are carried out one after the other, in a
      random order (a fair coin from the environment's generator).
    * A move goes one cell up, down, left or right; a move off the field fails, except that
      a player carrying the ball into the opponent's goal mouth scores.
    * Possession: a player carries the ball with it. A move into the other player's cell
      fails, and the ball goes to (or stays with) the player that was standing there
      (Littman's rule): to take the ball, stand in the carrier's way.
    * A loose ball is picked up by the player that steps onto its cell.
    * KICK (only with the ball): the ball flies up to `kick_distance` cells straight towards
      the opponent's end line. It scores if it crosses the line inside the goal mouth, stops
      at the line outside it, and is caught by the other player if it meets them; otherwise
      it lies loose where it stopped. KICK without the ball does nothing.

    Seed 001's `SoccerEnv` never moves the ball (its `take_action` moves only players, and
    "kick" is an action number that nothing handles), so neither team can ever score; it
    has no step limit either. These rules fix that.

    ## Action Space
    Each player has 6 actions: 0 STAY, 1 UP, 2 DOWN, 3 LEFT, 4 RIGHT, 5 KICK.

    * `opponent=None` (default): the environment takes both teams' actions,
      `MultiDiscrete([6, 6])` = (team A's action, team B's action). Two independent
      learners each choose their own component.
    * `opponent="random"` or a callable: a single-agent game for team A, `Discrete(6)`;
      team B's action comes from the opponent, which sees the field *from team B's side*
      (`observation_for(obs, 1)`) and answers in its own frame (mirrored back with
      `action_for(action, 1)`), so a policy trained as team A can play as team B.

    ## Observation Space
    `MultiDiscrete([height, width, height, width, height, width, 3])`:
    (A's row, A's column, B's row, B's column, the ball's row, the ball's column,
    possession), where possession is 0 for a loose ball, 1 for team A and 2 for team B.
    Rows count from the top, columns from team A's end. `observation_for(obs, team)` gives
    each team the same layout from its own side: itself first, the field mirrored left-right
    for team B, possession 1 meaning "mine".

    ## Starting State
    A stands in the middle row next to its own end line (column 1), B in the mirror cell
    (column `width - 2`). The ball starts with one of them, chosen by a fair coin.

    ## Rewards
    Zero-sum, from team A's side: +1 when A scores, -1 when B scores, 0 otherwise. Team B's
    reward is the negative; both are in `info["rewards"]`. (Seed 001's -0.1 per move cancels
    out between the teams, and its -1 for "an unstrategic position" is not defined.)

    ## Episode End
    * Termination: a goal.
    * Truncation: `max_steps` steps (default 100) without a goal, a draw. The limit is part of
      the environment, so `gymnasium.make` needs no `max_episode_steps`.

    ## Information
    `step` and `reset` return `info` with `"rewards"` (A's, B's), `"scorer"` ("A", "B" or
    None) and `"steps"` (steps taken in this episode).

    ## Arguments
    ```python
    import gymnasium as gym
    import rlcourse.envs
    gym.make("rlcourse/GridSoccer-v0", width=7, height=5, goal_width=3, kick_distance=3,
             max_steps=100, opponent=None, render_mode=None)
    ```
    * `width`, `height`: the field in cells (width >= 4, height >= 1).
    * `goal_width`: rows in each goal mouth, centred (1 <= goal_width <= height, same parity
      as `height` so that it can be centred).
    * `kick_distance`: how far a kick flies, in cells (>= 1).
    * `max_steps`: the step limit (>= 1).
    * `opponent`: None (both teams act through `step`), "random", or a callable
      `opponent(observation_from_B_side) -> action`.
    * `render_mode`: "ansi" (text) or "rgb_array" (an image, 32 pixels a cell).

    ## Version History
    * v0: Initial version (rlcourse).
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(self, width: int = 7, height: int = 5, goal_width: int = 3,
                 kick_distance: int = 3, max_steps: int = 100, opponent=None,
                 render_mode: str | None = None):
        if width < 4 or height < 1:
            raise ValueError(f"the field needs width >= 4 and height >= 1, got {width}x{height}")
        if not 1 <= goal_width <= height or (height - goal_width) % 2:
            raise ValueError(f"goal_width must be in [1, height={height}] with the same parity as "
                             f"height (to be centred), got {goal_width}")
        if kick_distance < 1 or max_steps < 1:
            raise ValueError(f"kick_distance and max_steps must be >= 1, got {kick_distance} "
                             f"and {max_steps}")
        if not (opponent is None or opponent == "random" or callable(opponent)):
            raise ValueError(f"opponent must be None, 'random' or a callable, got {opponent!r}")
        checked_render_mode(render_mode, self.metadata)
        self.width, self.height, self.goal_width = width, height, goal_width
        self.kick_distance, self.max_steps, self.opponent = kick_distance, max_steps, opponent
        self.render_mode = render_mode
        top = (height - goal_width) // 2
        self.goal_rows = range(top, top + goal_width)
        self.observation_space = spaces.MultiDiscrete([height, width, height, width,
                                                       height, width, 3])
        self.action_space = (spaces.MultiDiscrete([6, 6]) if opponent is None
                             else spaces.Discrete(6))
        self.team_action_space = spaces.Discrete(6)
        self.positions = np.zeros((2, 2), dtype=np.int64)
        self.ball = np.zeros(2, dtype=np.int64)
        self.possession = LOOSE
        self.steps = 0

    # the two teams' views ---------------------------------------------------------------

    def observation_for(self, observation, team: int) -> np.ndarray:
        """`observation` as team `team` (0 = A, 1 = B) sees it: itself first, attacking right."""
        obs = np.asarray(observation, dtype=np.int64)
        if team == 0:
            return obs.copy()
        if team != 1:
            raise ValueError(f"team must be 0 (A) or 1 (B), got {team}")
        flip = self.width - 1
        possession = {LOOSE: LOOSE, TEAM_A: TEAM_B, TEAM_B: TEAM_A}[int(obs[6])]
        return np.array([obs[2], flip - obs[3], obs[0], flip - obs[1],
                         obs[4], flip - obs[5], possession], dtype=np.int64)

    @staticmethod
    def action_for(action: int, team: int) -> int:
        """Team `team`'s action in its own frame -> the field's frame (B swaps LEFT/RIGHT)."""
        return int(action) if team == 0 else int(_MIRROR_ACTION[int(action)])

    # Gymnasium API ----------------------------------------------------------------------

    def _observation(self):
        return np.array([*self.positions[0], *self.positions[1], *self.ball, self.possession],
                        dtype=np.int64)

    def _info(self, rewards=(0.0, 0.0), scorer=None):
        return {"rewards": rewards, "scorer": scorer, "steps": self.steps}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        middle = self.height // 2
        self.positions = np.array([[middle, 1], [middle, self.width - 2]], dtype=np.int64)
        holder = int(self.np_random.integers(2))
        self.possession = TEAM_A if holder == 0 else TEAM_B
        self.ball = self.positions[holder].copy()
        self.steps = 0
        return self._observation(), self._info()

    def step(self, action):
        if self.opponent is None:
            # a tuple's own items (np.asarray would turn (True, 0) into [1, 0])
            action = list(action) if isinstance(action, (tuple, list)) \
                else np.asarray(action).reshape(-1)
            if len(action) != 2:
                raise ValueError(f"this environment takes both teams' actions (a, b), got {action}; "
                                 "give opponent= for a single-agent game")
            actions = [validate.index(f"team {team}'s action", a, 6, fix=_ACTIONS_FIX)
                       for team, a in zip("AB", action)]
        else:
            actions = [validate.index("action", action, 6, fix=_ACTIONS_FIX)]
            mine = self._observation()
            if self.opponent == "random":
                theirs = int(self.np_random.integers(6))
            else:
                theirs = validate.index("the opponent's action",
                                        self.opponent(self.observation_for(mine, 1)), 6,
                                        fix=_ACTIONS_FIX)
            actions.append(self.action_for(theirs, 1))
        scorer = None
        order = (0, 1) if self.np_random.random() < 0.5 else (1, 0)
        for team in order:
            scorer = self._act(team, actions[team])
            if scorer is not None:
                break
        self.steps += 1
        reward = 0.0 if scorer is None else (1.0 if scorer == 0 else -1.0)
        terminated = scorer is not None
        truncated = not terminated and self.steps >= self.max_steps
        info = self._info((reward, -reward), None if scorer is None else "AB"[scorer])
        return self._observation(), reward, terminated, truncated, info

    def _attacking_column(self, team):
        """The column just beyond the end line that `team` attacks."""
        return self.width if team == 0 else -1

    def _act(self, team, action):
        """Carry out one player's action; return the team that scored, or None."""
        other = 1 - team
        has_ball = self.possession == (TEAM_A if team == 0 else TEAM_B)
        if action == KICK:
            return self._kick(team) if has_ball else None
        if action == STAY:
            return None
        row, col = self.positions[team] + MOVES[action]
        if not (0 <= row < self.height and 0 <= col < self.width):
            if has_ball and col == self._attacking_column(team) and row in self.goal_rows:
                return team
            return None
        if (row, col) == tuple(self.positions[other]):
            if has_ball:  # Littman's rule: the ball goes to the player standing there
                self.possession = TEAM_A if other == 0 else TEAM_B
                self.ball = self.positions[other].copy()
            return None
        self.positions[team] = (row, col)
        if has_ball or (self.possession == LOOSE and (row, col) == tuple(self.ball)):
            self.possession = TEAM_A if team == 0 else TEAM_B
            self.ball = self.positions[team].copy()
        return None

    def _kick(self, team):
        other = 1 - team
        step = 1 if team == 0 else -1
        row, col = self.positions[team]
        self.possession = LOOSE
        for _ in range(self.kick_distance):
            nxt = col + step
            if not 0 <= nxt < self.width:
                if row in self.goal_rows:
                    return team
                break  # stops at the end line outside the goal mouth
            if (row, nxt) == tuple(self.positions[other]):
                self.possession = TEAM_A if other == 0 else TEAM_B
                col = nxt
                break
            col = nxt
        self.ball = np.array([row, col], dtype=np.int64)
        return None

    # rendering --------------------------------------------------------------------------

    def render(self):
        if without_render_mode(self):
            return None
        if self.render_mode == "ansi":
            return self._render_text()
        return self._render_rgb()

    def _render_text(self):
        lines = []
        for r in range(self.height):
            left = "|" if r in self.goal_rows else "#"
            cells = []
            for c in range(self.width):
                here = [("A" if t == 0 else "B") for t in (0, 1) if tuple(self.positions[t]) == (r, c)]
                ball_here = tuple(self.ball) == (r, c)
                if here:
                    symbol = here[0].lower() if not ball_here else here[0]
                    cells.append(symbol)  # upper case: this player has the ball
                else:
                    cells.append("o" if ball_here else ".")
            lines.append(left + "".join(cells) + left)
        holder = {LOOSE: "loose", TEAM_A: "A", TEAM_B: "B"}[self.possession]
        return "\n".join(lines) + f"\nstep {self.steps}, ball: {holder}\n"

    def _render_rgb(self, cell: int = 32):
        h, w = self.height * cell, (self.width + 2) * cell
        image = np.zeros((h, w, 3), dtype=np.uint8)
        image[:] = (60, 140, 60)
        for r in range(self.height):
            colour = (240, 240, 240) if r in self.goal_rows else (40, 40, 40)
            image[r * cell:(r + 1) * cell, :cell] = colour
            image[r * cell:(r + 1) * cell, -cell:] = colour
        image[:, cell::cell, :] //= 2  # grid lines
        image[cell - 1::cell, :, :] //= 2
        for team, colour in ((0, (40, 90, 220)), (1, (210, 50, 50))):
            r, c = self.positions[team]
            pad = cell // 6
            image[r * cell + pad:(r + 1) * cell - pad, (c + 1) * cell + pad:(c + 2) * cell - pad] = colour
        r, c = self.ball
        y, x = r * cell + cell // 2, (c + 1) * cell + cell // 2
        rad = cell // 6
        image[y - rad:y + rad, x - rad:x + rad] = (255, 255, 255)
        return image
