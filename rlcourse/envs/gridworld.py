"""A configurable grid world, defined once: a Gymnasium environment and its `TabularMDP`.

    >>> env = sutton_barto_4x4()          # S&B Example 4.1
    >>> mdp = env.to_mdp()                # the same dynamics as arrays, for rlcourse.dp
    >>> env = gymnasium.make("rlcourse/GridWorld-v0", preset="goal_3x3")
    >>> mdp = jumps_5x5()                 # S&B Example 3.5, as a TabularMDP

Actions use FrozenLake's numbering (0 left, 1 down, 2 right, 3 up), so that policies of
this world and of Gymnasium's FrozenLake read the same way.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rlcourse import validate
from rlcourse.envs._render import checked_render_mode, without_render_mode
from rlcourse.mdp import TabularMDP

LEFT, DOWN, RIGHT, UP = 0, 1, 2, 3
ACTION_NAMES = ("left", "down", "right", "up")
ACTION_ARROWS = ("\u2190", "\u2193", "\u2192", "\u2191")
DELTAS = ((0, -1), (1, 0), (0, 1), (-1, 0))  # (row, column) change of each action

PRESETS = {
    # S&B 2nd ed., Example 4.1 (Figure 4.1): terminal corners, -1 on every step
    "sutton_barto_4x4": dict(shape=(4, 4), terminals={(0, 0): -1.0, (3, 3): -1.0},
                             step_reward=-1.0, start=None),
    # a 3x3 world: -1 per move (bumping into a wall too), +10 for the move that reaches
    # the bottom-right goal, which ends the episode
    "goal_3x3": dict(shape=(3, 3), terminals={(2, 2): 10.0}, step_reward=-1.0,
                     start=(0, 0)),
}

_COLOURS = {"empty": (235, 238, 242), "wall": (70, 70, 80), "good": (120, 200, 120),
            "bad": (220, 110, 100), "neutral": (160, 170, 200), "agent": (40, 90, 200),
            "line": (190, 195, 205)}


def _cell(value, shape, what):
    try:
        row, col = value
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a (row, column) pair, got {value!r}") from None
    row = validate.integer(f"the row of {what} {value!r}", row)  # not 1.5, never truncated
    col = validate.integer(f"the column of {what} {value!r}", col)
    if not (0 <= row < shape[0] and 0 <= col < shape[1]):
        raise ValueError(f"{what} {value!r} is outside the {shape[0]} x {shape[1]} grid")
    return row, col


class GridWorldEnv(gym.Env):
    """
    An agent walks on a grid of cells to terminal cells, one step up, down, left or right.

    ## Description
    A rectangular grid of `shape` = (rows, columns) cells. Some cells are terminal (the
    episode ends on entering one, with that cell's reward), some are walls (never entered:
    a move into a wall or off the grid leaves the agent where it is). Every other move
    earns `step_reward`, unless the cell entered has its own reward in `rewards`. With
    `slip` > 0 the agent moves at right angles to the chosen direction with probability
    `slip` (half to each side), as on Gymnasium's FrozenLake.

    The same dynamics are available as arrays: `to_mdp()` returns the `TabularMDP`
    (``P[s, a, s']``, expected ``R[s, a]``, terminal flags), and ``env.unwrapped.P`` is the
    toy-text dictionary ``P[s][a] = [(probability, next_state, reward, terminated), ...]``.

    Presets: ``GridWorldEnv(preset="sutton_barto_4x4")`` is S&B's Example 4.1 (the
    default); ``preset="goal_3x3"`` is a 3x3 world with a goal in the bottom-right corner
    (+10 for the move that enters it), started in the top-left corner. Keyword
    arguments override a preset's settings.

    ## Action Space
    `Discrete(4)`, FrozenLake's numbering:

    - 0: move left
    - 1: move down
    - 2: move right
    - 3: move up

    ## Observation Space
    `Discrete(rows * columns)`: the agent's cell as ``row * columns + column`` (rows from
    the top, both from 0). Wall cells have numbers too but are never observed.

    ## Starting State
    The cell `start`, or, when `start` is None, a uniformly random cell that is neither a
    wall nor terminal.

    ## Rewards
    Entering a terminal cell earns its reward in `terminals`; entering a cell listed in
    `rewards` earns that reward; any other move earns `step_reward` (bumping into a wall
    or the edge included, unless `bump_reward` is given). For S&B's 4x4 world every move
    earns -1, the last one into a corner included; in the 3x3 goal world the move
    into the goal earns +10 (instead of -1, not in addition to it).

    ## Episode End
    - Termination: the agent enters a terminal cell.
    - Truncation: none by default; use ``gym.make(..., max_episode_steps=N)``.

    ## Information
    `step()` and `reset()` return ``{"prob": p}``, the probability of the transition that
    happened (1 unless the world is slippery).

    ## Arguments
    ```python
    gym.make("rlcourse/GridWorld-v0", preset=None, shape=(4, 4),
             terminals={(0, 0): -1.0, (3, 3): -1.0}, walls=(), step_reward=-1.0,
             rewards=None, bump_reward=None, slip=0.0, start=None, render_mode=None)
    ```
    * `preset`: "sutton_barto_4x4" or "goal_3x3", or None (then the defaults above,
      which are S&B's 4x4 world).
    * `shape`: (rows, columns).
    * `terminals`: {(row, column): reward for entering it}; at least one.
    * `walls`: cells that cannot be entered.
    * `step_reward`: the reward of an ordinary move.
    * `rewards`: {(row, column): reward} for entering particular non-terminal cells.
    * `bump_reward`: the reward for a move into a wall or the edge (default: as entering
      the cell the agent stays in).
    * `slip`: probability of moving at right angles to the chosen direction.
    * `start`: (row, column), or None for a random non-terminal cell.
    * `render_mode`: None, "ansi" (text) or "rgb_array" (an image, 32 pixels per cell).

    ## Version History
    * v0: initial version
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(self, render_mode=None, preset=None, **settings):
        config = dict(PRESETS["sutton_barto_4x4"])
        if preset is not None:
            if preset not in PRESETS:
                raise ValueError(f"unknown preset {preset!r}; choose one of "
                                 f"{', '.join(PRESETS)}")
            config = dict(PRESETS[preset])
        unknown = set(settings) - {"shape", "terminals", "walls", "step_reward", "rewards",
                                   "bump_reward", "slip", "start"}
        if unknown:
            raise TypeError(f"GridWorldEnv got unknown settings {sorted(unknown)}")
        config.update(settings)
        checked_render_mode(render_mode, self.metadata)
        self.render_mode = render_mode
        self.preset = preset

        shape = tuple(validate.positive_int("each size in shape", n) for n in config["shape"])
        if len(shape) != 2:
            raise ValueError(f"shape must be (rows, columns) of positive sizes, got "
                             f"{config['shape']!r}")
        self.shape = self.nrow, self.ncol = shape
        terminals = config.get("terminals") or {}
        if not terminals:
            raise ValueError("a grid world needs at least one terminal cell, e.g. "
                             "terminals={(0, 0): 0.0}")
        what = "terminal cell" if "terminals" in settings or preset else (
            "terminal cell (the default terminals are S&B's corners; pass terminals=...)")
        self.terminals = {_cell(c, shape, what): validate.finite(f"the reward of terminal {c}", r)
                          for c, r in terminals.items()}
        self.walls = {_cell(c, shape, "wall") for c in config.get("walls", ())}
        self.rewards = {_cell(c, shape, "rewarded cell"): validate.finite(f"the reward of {c}", r)
                        for c, r in (config.get("rewards") or {}).items()}
        clash = (self.walls & set(self.terminals)) | (self.walls & set(self.rewards)) | (
            set(self.rewards) & set(self.terminals))
        if clash:
            raise ValueError(f"cells {sorted(clash)} are given two roles (wall, terminal, "
                             "rewarded): give each cell one")
        self.step_reward = validate.finite("step_reward", config["step_reward"])
        bump = config.get("bump_reward")
        self.bump_reward = None if bump is None else validate.finite("bump_reward", bump)
        self.slip = validate.probability("slip", config.get("slip", 0.0),
                                         fix="slip is the probability of a random move")
        start = config.get("start")
        self.start = None if start is None else _cell(start, shape, "start")
        if self.start is not None and (self.start in self.walls or self.start in self.terminals):
            raise ValueError(f"start {self.start} is a wall or terminal cell")

        nS = self.nrow * self.ncol
        self.initial_state_distrib = np.zeros(nS)
        if self.start is not None:
            self.initial_state_distrib[self.to_state(*self.start)] = 1.0
        else:
            for s in range(nS):
                if self.to_cell(s) not in self.walls and self.to_cell(s) not in self.terminals:
                    self.initial_state_distrib[s] = 1.0
            if self.initial_state_distrib.sum() == 0:
                raise ValueError("every cell is a wall or terminal: there is nowhere to start")
            self.initial_state_distrib /= self.initial_state_distrib.sum()

        self._build_model()
        self.observation_space = spaces.Discrete(nS)
        self.action_space = spaces.Discrete(4)
        self.s = int(np.argmax(self.initial_state_distrib))
        self.lastaction = None

    # --- cells and states ---------------------------------------------------------------------

    def to_state(self, row, col) -> int:
        return int(row) * self.ncol + int(col)

    def to_cell(self, s) -> tuple:
        return divmod(int(s), self.ncol)

    def _move(self, cell, action):
        row, col = cell[0] + DELTAS[action][0], cell[1] + DELTAS[action][1]
        if not (0 <= row < self.nrow and 0 <= col < self.ncol) or (row, col) in self.walls:
            return cell, True
        return (row, col), False

    def _reward(self, cell, bumped):
        if bumped and self.bump_reward is not None:
            return self.bump_reward
        if cell in self.terminals:
            return self.terminals[cell]
        return self.rewards.get(cell, self.step_reward)

    def _build_model(self):
        nS, nA = self.nrow * self.ncol, 4
        P, R = np.zeros((nS, nA, nS)), np.zeros((nS, nA))
        terminal = np.zeros(nS, dtype=bool)
        self.P = {s: {a: [] for a in range(nA)} for s in range(nS)}
        for s in range(nS):
            cell = self.to_cell(s)
            if cell in self.terminals or cell in self.walls:
                terminal[s] = True
                for a in range(nA):
                    P[s, a, s] = 1.0
                    self.P[s][a].append((1.0, s, 0.0, True))
                continue
            for a in range(nA):
                outcomes = [(1.0 - self.slip, a), (self.slip / 2, (a - 1) % 4),
                            (self.slip / 2, (a + 1) % 4)]
                for p, direction in outcomes:
                    if p == 0.0:
                        continue
                    target, bumped = self._move(cell, direction)
                    s2 = self.to_state(*target)
                    reward = self._reward(target, bumped)
                    P[s, a, s2] += p
                    R[s, a] += p * reward
                    self.P[s][a].append((p, s2, reward, target in self.terminals))
        self._arrays = (P, R, terminal)

    def to_mdp(self) -> TabularMDP:
        """This world as a `TabularMDP` (wall cells are listed as terminal, value 0)."""
        P, R, terminal = self._arrays
        names = [f"{r},{c}" for r in range(self.nrow) for c in range(self.ncol)]
        return TabularMDP(P.copy(), R.copy(), terminal.copy(), state_names=names,
                          action_names=list(ACTION_NAMES), initial=self.initial_state_distrib,
                          info={"shape": self.shape, "walls": sorted(self.walls),
                                "terminals": dict(self.terminals)})

    # --- Gymnasium API ------------------------------------------------------------------------

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        probs = self.initial_state_distrib
        self.s = int(self.np_random.choice(len(probs), p=probs))
        self.lastaction = None
        return self.s, {"prob": 1.0}

    def step(self, action):
        if isinstance(action, (bool, np.bool_)) or not self.action_space.contains(action):
            raise ValueError(f"action must be 0 (left), 1 (down), 2 (right) or 3 (up), got "
                             f"{action!r}")
        transitions = self.P[self.s][int(action)]
        probs = np.array([t[0] for t in transitions])
        index = int(self.np_random.choice(len(transitions), p=probs / probs.sum()))
        p, s2, reward, terminated = transitions[index]
        self.s, self.lastaction = int(s2), int(action)
        return self.s, float(reward), bool(terminated), False, {"prob": float(p)}

    def render(self):
        if without_render_mode(self):
            return None
        if self.render_mode == "ansi":
            return self._render_text()
        return self._render_rgb()

    def _symbol(self, cell):
        if cell in self.walls:
            return "#"
        if cell in self.terminals:
            return "G" if self.terminals[cell] > self.step_reward else "T"
        if cell == self.start:
            return "S"
        return "."

    def _render_text(self):
        agent = self.to_cell(self.s)
        lines = []
        if self.lastaction is not None:
            lines.append(f"  ({ACTION_NAMES[self.lastaction]})")
        for row in range(self.nrow):
            cells = []
            for col in range(self.ncol):
                symbol = self._symbol((row, col))
                cells.append(f"[{symbol}]" if (row, col) == agent else f" {symbol} ")
            lines.append("".join(cells))
        return "\n".join(lines) + "\n"

    def _render_rgb(self, size=32):
        image = np.zeros((self.nrow * size, self.ncol * size, 3), dtype=np.uint8)
        for row in range(self.nrow):
            for col in range(self.ncol):
                cell = (row, col)
                if cell in self.walls:
                    colour = _COLOURS["wall"]
                elif cell in self.terminals:
                    reward = self.terminals[cell]
                    colour = _COLOURS["good" if reward > self.step_reward
                                      else "bad" if reward < self.step_reward else "neutral"]
                else:
                    colour = _COLOURS["empty"]
                image[row * size:(row + 1) * size, col * size:(col + 1) * size] = colour
        image[::size, :] = _COLOURS["line"]
        image[:, ::size] = _COLOURS["line"]
        row, col = self.to_cell(self.s)
        yy, xx = np.mgrid[:size, :size]
        disc = (yy - size / 2 + 0.5) ** 2 + (xx - size / 2 + 0.5) ** 2 <= (size / 3) ** 2
        image[row * size:(row + 1) * size, col * size:(col + 1) * size][disc] = _COLOURS["agent"]
        return image


def sutton_barto_4x4(**overrides) -> GridWorldEnv:
    """S&B Example 4.1: 4x4, corners (0, 0) and (3, 3) terminal, -1 per step."""
    return GridWorldEnv(preset="sutton_barto_4x4", **overrides)


def goal_3x3(**overrides) -> GridWorldEnv:
    """3x3, -1 per move, +10 for the move entering the terminal goal (2, 2), start (0, 0)."""
    return GridWorldEnv(preset="goal_3x3", **overrides)




def jumps_5x5() -> TabularMDP:
    """S&B 2nd ed., Example 3.5 (Figures 3.2 and 3.5): a continuing 5x5 grid world.

    Cells are numbered ``5 * row + column`` from the top left; actions use this module's
    numbering (0 left, 1 down, 2 right, 3 up). Every action in cell A = (0, 1) earns +10
    and moves the agent to A' = (4, 1); every action in B = (0, 3) earns +5 and moves it
    to B' = (2, 3). A move off the grid earns -1 and leaves the agent where it is; every
    other move earns 0. No state is terminal (S&B use gamma = 0.9).
    """
    from rlcourse.mdp import from_outcomes

    jumps = {(0, 1): ((4, 1), 10.0), (0, 3): ((2, 3), 5.0)}

    def outcomes(cell, action):
        if cell in jumps:
            landing, reward = jumps[cell]
            return [(1.0, landing, reward, False)]
        drow, dcol = DELTAS[ACTION_NAMES.index(action)]
        row, col = cell[0] + drow, cell[1] + dcol
        if 0 <= row < 5 and 0 <= col < 5:
            return [(1.0, (row, col), 0.0, False)]
        return [(1.0, cell, -1.0, False)]

    cells = [(row, col) for row in range(5) for col in range(5)]
    return from_outcomes(cells, list(ACTION_NAMES), outcomes)
