"""What every figure of the course must have, checked on the matplotlib objects themselves.

    from rlcourse.plotting import check_figures
    check_figures()      # first code cell of a lecture notebook

After `check_figures()`, every figure the notebook displays (by `plt.show()`, at the end of
a cell, or as a cell's value) is inspected just before it is drawn, and a figure that breaks
a rule is shown as an error with the list of what is missing: under the test suite (nbval)
that cell fails. `figure_problems(fig)` returns the same list, for a script or a test.

The rules, for every axis that shows data (an axis turned off, a colour bar, and an axis
with nothing drawn on it count separately):

- a title: the axis's own, or the figure's `suptitle`;
- a label on both axes (x and y), its own or one shared by `sharex`/`sharey` neighbours or
  the figure's `supxlabel`/`supylabel`; a colour bar has a label;
- a legend covers no data point of a line (put it outside, `colors.legend_outside`, or in a
  corner the data leave empty);
- no line runs off the top or bottom of the y-limits, unless the title says so ("cut",
  "clipped" or "zoomed");
- a shaded band (`fill_between`, violins) says what it is: a legend entry, or its title,
  labels or legend mention std, min/max, CI, interval, quantile, percentile, error, band,
  distribution or density;
- an axis with nothing on it is removed or turned off.
"""

import re

import numpy as np
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

_BAND_WORDS = re.compile(r"std|standard dev|min|max|\bci\b|confidence|interval|quantile|"
                         r"percentile|error|band|shaded|spread|range|distribution|density", re.IGNORECASE)
_CUT_WORDS = re.compile(r"\bcut\b|clipped|zoom", re.IGNORECASE)


def _title(ax) -> str:
    return " ".join(ax.get_title(loc) for loc in ("left", "center", "right")).strip()


def _suptitle(fig) -> str:
    return fig._suptitle.get_text().strip() if getattr(fig, "_suptitle", None) else ""


def _sup_label(fig, name) -> str:
    text = getattr(fig, f"_sup{name}", None)
    return text.get_text().strip() if text is not None else ""


def _has_label(ax, which: str, fig) -> bool:
    getter = "get_xlabel" if which == "x" else "get_ylabel"
    if getattr(ax, getter)().strip():
        return True
    shared = ax.get_shared_x_axes() if which == "x" else ax.get_shared_y_axes()
    if any(getattr(other, getter)().strip() for other in shared.get_siblings(ax)):
        return True
    return bool(_sup_label(fig, f"{which}label"))


def _is_colorbar(ax) -> bool:
    return getattr(ax, "_colorbar", None) is not None or ax.get_label() == "<colorbar>"


def _shows_data(ax) -> bool:
    return bool(ax.lines or ax.collections or ax.images or ax.patches or ax.texts
                or ax.artists or getattr(ax, "tables", None))


def _name(ax, index: int) -> str:
    title = _title(ax)
    return f"axis {index + 1}" + (f" ({title!r})" if title else "")


def _bands(ax):
    return [c for c in ax.collections if type(c).__name__ == "FillBetweenPolyCollection"
            or (type(c) is PolyCollection and getattr(c, "_rlcourse_band", False))]


def _xy(line) -> np.ndarray:
    """A line's data as floats (after matplotlib's unit conversion: categories, dates)."""
    try:
        return np.asarray(line.get_xydata(), dtype=float).reshape(-1, 2)
    except (TypeError, ValueError):
        return np.zeros((0, 2))


def _legend_covers_data(ax, legend) -> bool:
    box = legend.get_window_extent()
    for line in ax.lines:
        if not line.get_visible() or line.get_label() in ("", None):
            continue
        xy = _xy(line)
        if xy.size == 0:
            continue
        xy = xy[np.isfinite(xy).all(axis=1)]
        if len(xy) == 0:
            continue
        points = line.get_transform().transform(xy)
        inside = ((points[:, 0] > box.x0) & (points[:, 0] < box.x1)
                  & (points[:, 1] > box.y0) & (points[:, 1] < box.y1))
        if inside.any():
            return True
    return False


def _runs_off(ax) -> bool:
    if ax.get_yscale() != "linear" or ax.name != "rectilinear":
        return False
    low, high = sorted(ax.get_ylim())
    span = high - low
    for line in ax.lines:
        if not line.get_visible() or line.get_transform() != ax.transData:
            continue
        y = _xy(line)[:, 1]
        y = y[np.isfinite(y)]
        if y.size and (y.min() < low - 1e-9 * span or y.max() > high + 1e-9 * span):
            return True
    return False


def figure_problems(fig) -> list:
    """What `fig` lacks under the course's figure rules (module docstring); [] when none."""
    if not isinstance(fig, Figure):
        raise TypeError(f"figure_problems needs a matplotlib Figure, got {type(fig).__name__}")
    if any(ax.get_legend() is not None for ax in fig.axes):
        fig.draw_without_rendering()  # legends placed with loc="best" find their place
    problems = []
    suptitle = _suptitle(fig)
    for index, ax in enumerate(fig.axes):
        where = _name(ax, index)
        if _is_colorbar(ax):
            if not (ax.get_ylabel().strip() or ax.get_xlabel().strip()):
                problems.append(f"{where}: a colour bar without a label "
                                "(fig.colorbar(..., label='what the colours mean'))")
            continue
        if not ax.axison:
            if _shows_data(ax) and not (_title(ax) or suptitle):
                problems.append(f"{where}: no title (ax.set_title or fig.suptitle)")
            continue
        if not _shows_data(ax):
            problems.append(f"{where}: an empty axis (remove it with ax.remove() or "
                            "ax.set_axis_off())")
            continue
        if not (_title(ax) or suptitle):
            problems.append(f"{where}: no title (ax.set_title or fig.suptitle)")
        for which in ("x", "y"):
            if not _has_label(ax, which, fig):
                problems.append(f"{where}: no {which}-axis label (ax.set_{which}label)")
        if ax.name == "3d" and not ax.get_zlabel().strip():
            problems.append(f"{where}: no z-axis label (ax.set_zlabel)")
        legend = ax.get_legend()
        if legend is not None and legend.get_visible() and _legend_covers_data(ax, legend):
            problems.append(f"{where}: the legend covers data points (place it outside with "
                            "rlcourse.plotting.colors.legend_outside(ax), or in an empty "
                            "corner)")
        if _runs_off(ax) and not _CUT_WORDS.search(_title(ax) + " " + suptitle):
            problems.append(f"{where}: a line runs past the y-limits (widen them, or say "
                            "'cut at ...' in the title)")
        bands = _bands(ax)
        if bands and not any(not str(b.get_label()).startswith("_") for b in bands):
            words = [_title(ax), suptitle, ax.get_xlabel(), ax.get_ylabel()]
            for owner in (ax.get_legend(), fig.legends[0] if fig.legends else None):
                if owner is not None:
                    words += [t.get_text() for t in owner.get_texts()]
            if not _BAND_WORDS.search(" ".join(words)):
                problems.append(f"{where}: a shaded band that does not say what it is "
                                "(label it, e.g. '+- 1 std over 20 runs', 'min to max')")
    if not fig.axes:
        problems.append("a figure with no axes")
    return problems


class FigureRulesError(AssertionError):
    """A displayed figure breaks the course's figure rules (rlcourse.plotting.checks)."""


def _checked(printer):
    def print_checked(fig, *args, **kwargs):
        problems = figure_problems(fig)
        if problems:
            raise FigureRulesError("this figure breaks the course's figure rules:\n- "
                                   + "\n- ".join(problems))
        return printer(fig, *args, **kwargs)

    print_checked._rlcourse_checked = True
    return print_checked


def check_figures(shell=None) -> None:
    """Inspect every figure this IPython kernel displays from now on (see module docstring).

    Outside IPython (a plain script) it does nothing. Calling it twice is harmless.
    """
    if shell is None:
        try:
            from IPython import get_ipython
        except ImportError:  # pragma: no cover - IPython comes with Jupyter
            return
        shell = get_ipython()
    if shell is None:
        return
    import matplotlib.pyplot as plt

    plt.close(plt.figure())   # loads the backend, which installs the inline formatters
    _wrap_printers(shell)
    if not getattr(shell, "_rlcourse_checks_figures", False):   # again after a %matplotlib
        shell.events.register("pre_run_cell", _rewrap)
        shell._rlcourse_checks_figures = True


def _rewrap(info=None) -> None:
    from IPython import get_ipython

    shell = get_ipython()
    if shell is not None:
        _wrap_printers(shell)


def _wrap_printers(shell) -> None:
    for mime in ("image/png", "image/svg+xml", "image/jpeg", "application/pdf"):
        formatter = shell.display_formatter.formatters.get(mime)
        if formatter is None:
            continue
        try:
            printer = formatter.lookup_by_type(Figure)
        except KeyError:
            continue
        if not getattr(printer, "_rlcourse_checked", False):
            formatter.for_type(Figure, _checked(printer))
