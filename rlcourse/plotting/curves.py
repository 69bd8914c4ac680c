"""Learning curves: the mean over independent runs with a band for their spread."""

import matplotlib.pyplot as plt
import numpy as np


def smooth(values, window: int):
    """Moving average over the last axis with a `window`-long box (valid part only)."""
    values = np.asarray(values, dtype=float)
    if window <= 1:
        return values
    kernel = np.ones(window) / window
    return np.apply_along_axis(lambda row: np.convolve(row, kernel, mode="valid"), -1, values)


def band_name(band, n_runs) -> str:
    """What a band of `plot_runs` shows, for its legend entry: "+- 1 std over 20 runs"."""
    if band == "std":
        return f"$\\pm$ 1 std over {n_runs} runs"
    if band == "minmax":
        return f"min to max over {n_runs} runs"
    raise ValueError(f"band must be 'std' or 'minmax', got {band!r}")


def plot_runs(ax, x, runs, label, band="std", color=None, window=1, band_label=None):
    """Plot the mean of `runs` (shape: runs x points) against `x`, with a shaded band.

    `band` is ``"std"`` (mean +- one standard deviation), ``"minmax"`` or None.
    `band_label` labels the band in the legend: a string, or True for `band_name`'s
    ("+- 1 std over 20 runs"); a band must say what it is, here or in the title.
    Returns the line.
    """
    runs = smooth(np.atleast_2d(np.asarray(runs, dtype=float)), window)
    x = np.asarray(x)[window - 1:] if window > 1 else np.asarray(x)
    mean = runs.mean(axis=0)
    (line,) = ax.plot(x, mean, label=label, color=color)
    if band and runs.shape[0] > 1:
        if band == "std":
            low, high = mean - runs.std(axis=0), mean + runs.std(axis=0)
        else:
            low, high = runs.min(axis=0), runs.max(axis=0)
        if band_label is True:
            band_label = band_name(band, runs.shape[0])
        ax.fill_between(x, low, high, color=line.get_color(), alpha=0.2, linewidth=0,
                        label=band_label or None)
    return line


def figure(title, xlabel, ylabel, figsize=(7, 4)):
    """A new figure with one axis, titled and labelled."""
    fig, ax = plt.subplots(figsize=figsize)
    ax.set(title=title, xlabel=xlabel, ylabel=ylabel)
    ax.grid(alpha=0.3)
    return fig, ax
