"""Pictures of tabular methods on grid maps: the map, Q-value heatmaps, paths.

Policy arrows, on a map or a value heatmap, are `rlcourse.plotting.grids.plot_policy`
(``plot_policy(ax, policy, desc.shape, desc=desc)``).

A grid environment numbers its states row by row (state = row * ncol + col, row 0 at the
top), as FrozenLake and CliffWalking do. Action numberings differ between environments, so
every function that draws actions takes the names of the actions in order:

    FROZENLAKE_ACTIONS = ("left", "down", "right", "up")     # Gymnasium FrozenLake-v1
    CLIFF_ACTIONS      = ("up", "right", "down", "left")     # Gymnasium CliffWalking-v1
    HAND_BUILT_LAKE_ACTIONS = ("up", "down", "left", "right")  # unit 05's lake in numpy

Each function draws on a matplotlib axis and returns it; titles and labels are set, and
`plt.show()` is left to the notebook.
"""

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import PolyCollection

FROZENLAKE_ACTIONS = ("left", "down", "right", "up")
CLIFF_ACTIONS = ("up", "right", "down", "left")
HAND_BUILT_LAKE_ACTIONS = ("up", "down", "left", "right")

# (dx, dy) on screen, with y growing downwards as rows do
_DIRECTIONS = {"left": (-1, 0), "right": (1, 0), "up": (0, -1), "down": (0, 1)}
_TILE_COLOURS = {"S": "#9ecae1", "F": "#deebf7", "H": "#252525", "G": "#31a354",
                 "C": "#8c2d04", ".": "#f7f7f7"}


def lake_map(desc) -> np.ndarray:
    """A map as a 2-D array of one-letter strings, from rows of text or bytes (``desc``)."""
    rows = [row.decode() if isinstance(row, (bytes, np.bytes_)) else
            "".join(c.decode() if isinstance(c, (bytes, np.bytes_)) else str(c) for c in row)
            if not isinstance(row, str) else row for row in desc]
    lengths = {len(row) for row in rows}
    if len(lengths) != 1:
        raise ValueError(f"every row of a map must have the same length, got {sorted(lengths)}")
    return np.array([list(row) for row in rows])


def _as_grid(grid) -> np.ndarray:
    """A 2-D array of one-letter str from rows of text, bytes, or a (bytes) array."""
    if isinstance(grid, np.ndarray) and grid.ndim == 2:
        return grid.astype(str)
    return lake_map(grid)


def cliff_map(shape=(4, 12)) -> np.ndarray:
    """CliffWalking's map: start S bottom-left, goal G bottom-right, cliff C between."""
    grid = np.full(shape, ".")
    grid[-1, 0], grid[-1, -1], grid[-1, 1:-1] = "S", "G", "C"
    return grid


def _action_names(actions, n):
    actions = tuple(actions)
    unknown = [a for a in actions if a not in _DIRECTIONS]
    if unknown or len(actions) != n:
        raise ValueError(f"actions must name the {n} actions in order with words from "
                         f"{sorted(_DIRECTIONS)}; got {actions}")
    return actions


def draw_map(ax, grid, title=None, letters=True):
    """Draw the tiles of a map (S start, F frozen, H hole, G goal, C cliff, . plain)."""
    grid = _as_grid(grid)
    nrow, ncol = grid.shape
    for r in range(nrow):
        for c in range(ncol):
            letter = str(grid[r, c])
            ax.add_patch(plt.Rectangle((c - 0.5, r - 0.5), 1, 1, edgecolor="grey",
                                       facecolor=_TILE_COLOURS.get(letter, "white"), lw=0.5))
            if letters and letter in "SHGC":
                ax.text(c - 0.38, r - 0.3, letter, fontsize=8, va="center", ha="left",
                        color="white" if letter in "HGC" else "black")
    ax.set_xlim(-0.5, ncol - 0.5)
    ax.set_ylim(nrow - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_xticks(range(ncol))
    ax.set_yticks(range(nrow))
    ax.set_xlabel("column")
    ax.set_ylabel("row")
    if title:
        ax.set_title(title)
    return ax


def plot_q_heatmap(ax, grid, Q, actions=FROZENLAKE_ACTIONS, title="Q-values",
                   cmap="viridis", annotate=True, fmt="{:.2f}", vmin=None, vmax=None):
    """Each cell split into four triangles, one per action, coloured by Q(s, a).

    The triangle pointing left holds the value of moving left, and so on. Returns the
    collection, for a colour bar: ``fig.colorbar(collection, ax=ax, label=...)``.
    """
    grid = _as_grid(grid)
    Q = np.asarray(Q, dtype=float)
    nrow, ncol = grid.shape
    if Q.shape[0] != nrow * ncol:
        raise ValueError(f"Q must have one row for each of the {nrow * ncol} cells, got "
                         f"shape {Q.shape}")
    names = _action_names(actions, Q.shape[1])
    polygons, values, centres = [], [], []
    for s in range(nrow * ncol):
        r, c = divmod(s, ncol)
        corners = {"up": [(c - .5, r - .5), (c + .5, r - .5)],
                   "right": [(c + .5, r - .5), (c + .5, r + .5)],
                   "down": [(c + .5, r + .5), (c - .5, r + .5)],
                   "left": [(c - .5, r + .5), (c - .5, r - .5)]}
        for a, name in enumerate(names):
            polygons.append([(c, r), *corners[name]])
            values.append(Q[s, a])
            dx, dy = _DIRECTIONS[name]
            centres.append((c + 0.3 * dx, r + 0.3 * dy))
    collection = PolyCollection(polygons, array=np.array(values), cmap=cmap, edgecolors="grey",
                                linewidths=0.3)
    collection.set_clim(vmin, vmax)
    ax.add_collection(collection)
    if annotate and nrow * ncol <= 20:
        for (x, y), value in zip(centres, values):
            ax.text(x, y, fmt.format(value), fontsize=6, ha="center", va="center",
                    color="white")
    for s in range(nrow * ncol):
        r, c = divmod(s, ncol)
        if grid[r, c] in "SHGC":
            ax.text(c, r, grid[r, c], fontsize=9, ha="center", va="center", color="red",
                    fontweight="bold")
    ax.set_xlim(-0.5, ncol - 0.5)
    ax.set_ylim(nrow - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_xticks(range(ncol))
    ax.set_yticks(range(nrow))
    ax.set(xlabel="column", ylabel="row", title=title)
    return collection


def plot_path(ax, states, ncol, label=None, color="red", offset=0.0, **kwargs):
    """A path of states (row-major numbering) as a line through the cell centres.

    `offset` shifts the line vertically by that fraction of a cell, so that two paths
    along the same cells stay visible.
    """
    states = np.asarray(states, dtype=int)
    rows, cols = np.divmod(states, ncol)
    (line,) = ax.plot(cols, rows + offset, "-o", color=color, label=label, markersize=3,
                      lw=2, **kwargs)
    return line
