"""Values, policies and q-values drawn on a grid.

Each function draws on an axis it is given (``fig, ax = plt.subplots()``) and returns what
it drew, titled and labelled; `plt.show()` is left to the notebook. Units 02-03 wrote the
first functions; later units append theirs at the end of this file, each self-contained
(imports at the top of the file, no shared state).

    plot_values(ax, V, shape)           annotated heatmap of a value table
    plot_policy(ax, policy, shape)      arrows of a (deterministic or stochastic) policy
    plot_jack_policy(ax, moves)         Jack's car rental policy, S&B Fig 4.2 style
    plot_value_surface(ax3d, values)    a value table as a 3-D surface (S&B Fig 4.2, v*)
"""

import matplotlib.pyplot as plt
import numpy as np

# (row, column) change of each action, FrozenLake's and GridWorldEnv's numbering:
# 0 left, 1 down, 2 right, 3 up
FROZENLAKE_DELTAS = ((0, -1), (1, 0), (0, 1), (-1, 0))
# CliffWalking-v1's numbering: 0 up, 1 right, 2 down, 3 left
CLIFFWALKING_DELTAS = ((-1, 0), (0, 1), (1, 0), (0, -1))


def _grid(values, shape):
    values = np.asarray(values, dtype=float)
    if shape is None:
        if values.ndim != 2:
            raise ValueError(f"give the grid's shape for a flat table of {values.size} values")
        return values
    if values.size != shape[0] * shape[1]:
        raise ValueError(f"{values.size} values do not fill a {shape[0]} x {shape[1]} grid")
    return values.reshape(shape)


def _cell_ticks(ax, shape):
    ax.set_xticks(range(shape[1]))
    ax.set_yticks(range(shape[0]))
    ax.set_xlabel("column")
    ax.set_ylabel("row")


def plot_values(ax, values, shape=None, title="state values", fmt="{:.1f}", mask=None,
                cmap="viridis", colorbar_label="value", fontsize=9, vmin=None, vmax=None,
                text_dy=0.0, colorbar=True):
    """Heatmap of `values` (flat with `shape`, or 2-D) with each cell's number written in.

    Cells where `mask` is True (walls, say) are left blank. Rows are drawn from the top,
    as in the grid worlds; `text_dy` moves the numbers down (in cells; negative: up).
    ``colorbar=False`` leaves out the colour bar (the numbers are written in the cells).
    Returns the image.
    """
    grid = _grid(values, shape)
    masked = np.ma.masked_array(grid, mask=None if mask is None else _grid(mask, grid.shape)
                                .astype(bool))
    image = ax.imshow(masked, cmap=cmap, vmin=vmin, vmax=vmax)
    low, high = np.nanmin(masked), np.nanmax(masked)
    middle = (low + high) / 2
    for (row, col), value in np.ndenumerate(grid):
        if masked.mask is not np.ma.nomask and masked.mask[row, col]:
            continue
        colour = "black" if value > middle else "white"
        ax.text(col, row + text_dy, fmt.format(value), ha="center", va="center",
                color=colour, fontsize=fontsize)
    _cell_ticks(ax, grid.shape)
    ax.set_title(title)
    if colorbar:
        ax.figure.colorbar(image, ax=ax, label=colorbar_label, fraction=0.046, pad=0.04)
    return image


def plot_policy(ax, policy, shape, deltas=FROZENLAKE_DELTAS, mask=None, title="policy",
                values=None, colour="black", tol=1e-9, colorbar_label="value", desc=None):
    """Arrows of `policy` on a `shape` grid, over a value heatmap (`values`), a map of
    tiles (`desc`, e.g. ``env.unwrapped.desc``: FrozenLake's S/F/H/G, `tabular.cliff_map`)
    or plain cells.

    `policy` is (S,) action indices or (S, A) probabilities; for a stochastic policy every
    action within `tol` of the most probable one gets an arrow, so ties show as several
    arrows. `deltas[a]` is the (row, column) move of action a (`FROZENLAKE_DELTAS`,
    `CLIFFWALKING_DELTAS`); cells where `mask` is True (terminal states, walls) and, on a
    map, the H, G and C tiles get no arrow.
    """
    policy = np.asarray(policy)
    S = shape[0] * shape[1]
    if policy.shape[0] != S:
        raise ValueError(f"a policy of {policy.shape[0]} states does not fit a "
                         f"{shape[0]} x {shape[1]} grid")
    if policy.ndim == 1:
        chosen = np.zeros((S, len(deltas)), dtype=bool)
        chosen[np.arange(S), policy.astype(int)] = True
    else:
        chosen = policy >= policy.max(axis=1, keepdims=True) - tol
    mask = np.zeros(S, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).ravel()
    if desc is not None:
        from rlcourse.plotting.tabular import draw_map, lake_map

        tiles = lake_map(desc)
        if tiles.shape != tuple(shape):
            raise ValueError(f"the map is {tiles.shape[0]} x {tiles.shape[1]}, the grid "
                             f"{shape[0]} x {shape[1]}: give the map's shape")
        mask = mask | np.isin(tiles.ravel(), ["H", "G", "C"])
        draw_map(ax, tiles, title)
    elif values is not None:  # numbers in the upper part of each cell, arrows below
        plot_values(ax, values, shape, title=title, mask=None, text_dy=-0.28,
                    colorbar_label=colorbar_label)
    else:
        ax.imshow(np.where(mask.reshape(shape), 0.6, 1.0), cmap="gray", vmin=0, vmax=1)
        _cell_ticks(ax, shape)
        ax.set_title(title)
    for s in range(S):
        if mask[s]:
            continue
        row, col = divmod(s, shape[1])
        centre = row + (0.12 if values is not None else 0.0)
        for a in np.flatnonzero(chosen[s]):
            drow, dcol = deltas[a]
            ax.annotate("", xy=(col + 0.3 * dcol, centre + 0.3 * drow), xytext=(col, centre),
                        arrowprops=dict(arrowstyle="->", color=colour, lw=1.5))
    ax.set_xlim(-0.5, shape[1] - 0.5)
    ax.set_ylim(shape[0] - 0.5, -0.5)
    return ax


def plot_jack_policy(ax, moves, title="policy", colorbar=True):
    """Jack's policy as S&B Fig 4.2 draws it: cars at location 1 up, at location 2 across.

    `moves` is the 21 x 21 grid of net moves (row = cars at location 1, column = cars at
    location 2; positive = from location 1 to 2), e.g. `car_rental.policy_grid(policy)`.
    The numbers of cars moved are shown as colours with contour lines between them.
    """
    moves = np.asarray(moves)
    levels = np.arange(-5.5, 6.5)
    image = ax.imshow(moves, origin="lower", cmap="RdBu_r", vmin=-5.5, vmax=5.5,
                      interpolation="nearest")
    ax.contour(moves, levels=levels[1:-1], colors="black", linewidths=0.6, origin="lower")
    ax.set(title=title, xlabel="cars at location 2 (end of day)",
           ylabel="cars at location 1 (end of day)")
    ax.set_xticks(range(0, moves.shape[1], 5))
    ax.set_yticks(range(0, moves.shape[0], 5))
    if colorbar:
        ax.figure.colorbar(image, ax=ax, ticks=range(-5, 6), fraction=0.046, pad=0.04,
                           label="cars moved from 1 to 2")
    return image


def plot_value_surface(ax, values, title="optimal state values",
                       xlabel="cars at location 2", ylabel="cars at location 1",
                       zlabel="value ($)"):
    """A 2-D value table as a surface on a 3-D axis (``projection="3d"``).

    Row i of `values` is plotted at y = i, column j at x = j (Jack: cars at location 1 and
    at location 2), as in S&B Fig 4.2's v_pi4.
    """
    values = np.asarray(values, dtype=float)
    if getattr(ax, "name", "") != "3d":
        raise ValueError("plot_value_surface needs a 3-D axis: "
                         "fig.add_subplot(projection='3d')")
    y, x = np.mgrid[:values.shape[0], :values.shape[1]]
    surface = ax.plot_surface(x, y, values, cmap="viridis", linewidth=0, antialiased=True)
    ax.set(title=title, xlabel=xlabel, ylabel=ylabel, zlabel=zlabel)
    return surface


def figure_row(n, width=4.0, height=3.6, **kwargs):
    """A figure with `n` axes side by side (``plt.subplots(1, n)``), returned as (fig, axes)."""
    fig, axes = plt.subplots(1, n, figsize=(width * n, height), squeeze=False, **kwargs)
    return fig, axes[0]
