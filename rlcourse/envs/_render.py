"""Rendering shared by the course's environments: the render-mode contract of every one,
and the pictures and text of the robot grid worlds (`robot.py`, `moving_obstacles.py`).

    checked_render_mode(mode, metadata)   the constructor's check: None or a listed mode
    without_render_mode(env)              render()'s guard: warns, as Gymnasium does, if None
    draw_grid(...)   the ``rgb_array`` render: an RGB picture, 32 pixels a cell
    text_grid(...)   the ``ansi`` render: one character a cell, the last action above
"""

import gymnasium as gym
import numpy as np


def _modes(metadata) -> str:
    return " or ".join(repr(mode) for mode in metadata["render_modes"])


def checked_render_mode(render_mode, metadata):
    """`render_mode` if it is None or one of ``metadata["render_modes"]``; otherwise a
    ValueError that names the modes (the check of Gymnasium's toy-text constructors)."""
    if render_mode is not None and render_mode not in metadata["render_modes"]:
        raise ValueError(f"render_mode must be None or one of {metadata['render_modes']}, got "
                         f"{render_mode!r}: use {_modes(metadata)}")
    return render_mode


def without_render_mode(env) -> bool:
    """True when `env` was made without a render_mode: then ``render()`` warns, as
    Gymnasium's toy-text environments do, and returns None."""
    if env.render_mode is not None:
        return False
    gym.logger.warn("render() was called without a render_mode: make the environment with "
                    f"render_mode={_modes(env.metadata)}")
    return True

COLOURS = {
    "floor": (236, 236, 228), "line": (190, 190, 180), "obstacle": (70, 70, 80),
    "object": (236, 170, 20), "robot": (40, 100, 220), "goal": (60, 170, 80),
    "moving": (210, 60, 50),
}


def draw_grid(nrow, ncol, cell=32, obstacles=(), objects=(), goals=(), movers=(),
              robot=None) -> np.ndarray:
    """An RGB picture (uint8, H x W x 3) of a grid world, `cell` pixels per square.

    Obstacles are dark squares, objects yellow diamonds, goals green squares, moving
    obstacles red discs and the robot a blue disc; all positions are (row, col).
    """
    image = np.empty((nrow * cell, ncol * cell, 3), dtype=np.uint8)
    image[:] = COLOURS["floor"]
    image[::cell, :] = COLOURS["line"]
    image[:, ::cell] = COLOURS["line"]
    yy, xx = np.mgrid[0:cell, 0:cell] - (cell - 1) / 2

    def paint(position, mask, colour):
        r, c = position
        block = image[r * cell:(r + 1) * cell, c * cell:(c + 1) * cell]
        block[mask] = colour

    square = (np.abs(yy) < cell * 0.42) & (np.abs(xx) < cell * 0.42)
    diamond = np.abs(yy) + np.abs(xx) < cell * 0.32
    disc = yy ** 2 + xx ** 2 < (cell * 0.36) ** 2
    for position in obstacles:
        paint(position, square, COLOURS["obstacle"])
    for position in goals:
        paint(position, square, COLOURS["goal"])
    for position in objects:
        paint(position, diamond, COLOURS["object"])
    for position in movers:
        paint(position, disc, COLOURS["moving"])
    if robot is not None:
        paint(robot, disc, COLOURS["robot"])
    return image


def text_grid(nrow, ncol, marks, last_action=None) -> str:
    """The ``ansi`` render of a grid world: one character per cell, rows joined by newlines.

    `marks` is a sequence of ``(character, cells)``: a cell (row, col) shows the character
    of the first entry whose `cells` hold it, and ``.`` when none does. `last_action`, the
    name of the action just taken, if any, is a header line ``  (name)``.
    """
    rows = []
    for r in range(nrow):
        cells = []
        for c in range(ncol):
            cells.append(next((char for char, where in marks if (r, c) in where), "."))
        rows.append(" ".join(cells))
    header = f"  ({last_action})\n" if last_action is not None else ""
    return header + "\n".join(rows) + "\n"
