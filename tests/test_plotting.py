"""The course palette and figure helpers (rlcourse.plotting.colors)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from rlcourse.plotting.colors import (ALIASES, METHOD_COLORS, REFERENCE,  # noqa: E402
                                      legend_outside, method_color, shades)


def test_every_method_has_its_own_colour():
    assert len(set(METHOD_COLORS.values())) == len(METHOD_COLORS)


def test_names_match_ignoring_case_hyphens_and_td0():
    assert method_color("Q-learning") == method_color("q learning") == METHOD_COLORS["q-learning"]
    assert method_color("TD(0)") == method_color("batch TD") == METHOD_COLORS["td"]
    assert method_color("Monte-Carlo") == method_color("MC") == METHOD_COLORS["monte carlo"]
    assert all(alias_target in METHOD_COLORS for alias_target in ALIASES.values())
    assert REFERENCE["color"] == method_color("optimum")


def test_an_unknown_method_names_the_known_ones():
    with pytest.raises(ValueError, match="q-learning"):
        method_color("my method")


def test_shades_end_on_the_method_colour_and_get_darker():
    colours = shades("epsilon-greedy", 3)
    assert colours[-1] == METHOD_COLORS["epsilon-greedy"]
    brightness = [sum(matplotlib.colors.to_rgb(c)) for c in colours]
    assert brightness[0] > brightness[1] > brightness[2]
    with pytest.raises(ValueError):
        shades("sarsa", 0)


def test_legend_outside_sits_right_of_the_axis():
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1], label="a")
    ax.plot([0, 1], [1, 0], label="b")
    legend = legend_outside(ax)
    fig.canvas.draw()
    box = legend.get_window_extent()
    assert box.x0 >= ax.get_window_extent().x1
    plt.close(fig)


from rlcourse.plotting.checks import figure_problems  # noqa: E402


def _fig():
    fig, ax = plt.subplots()
    return fig, ax


def test_a_complete_figure_has_no_problems():
    fig, ax = _fig()
    ax.plot(range(10), range(10), label="a")
    ax.plot(range(10), range(10, 0, -1), label="b")
    ax.set(title="two lines", xlabel="step", ylabel="value")
    legend_outside(ax)
    assert figure_problems(fig) == []
    plt.close(fig)


def test_missing_title_and_labels_are_named():
    fig, ax = _fig()
    ax.plot([0, 1], [0, 1])
    problems = figure_problems(fig)
    assert len(problems) == 3 and "no title" in problems[0]
    fig.suptitle("a title for the figure")
    ax.set_xlabel("x")
    assert [p for p in figure_problems(fig)] == [
        "axis 1: no y-axis label (ax.set_ylabel)"]
    plt.close(fig)


def test_shared_axes_and_colour_bars():
    fig, axes = plt.subplots(1, 2, sharey=True)
    for ax in axes:
        image = ax.imshow([[0, 1], [2, 3]])
        ax.set(title="panel", xlabel="column")
    axes[0].set_ylabel("row")                    # the shared y axis is labelled once
    bar = fig.colorbar(image, ax=axes[1])
    assert [p for p in figure_problems(fig)] == [
        "axis 3: a colour bar without a label (fig.colorbar(..., label='what the colours "
        "mean'))"]
    bar.set_label("value")
    assert figure_problems(fig) == []
    plt.close(fig)


def test_a_legend_over_data_points_is_found():
    fig, ax = _fig()
    x = np.linspace(0, 1, 200)
    for k in range(4):
        ax.plot(x, x + k, label=f"line {k}")
    ax.set(title="flat lines", xlabel="x", ylabel="y")
    ax.legend(loc="center")
    assert any("legend covers data" in p for p in figure_problems(fig))
    legend_outside(ax)
    assert figure_problems(fig) == []
    plt.close(fig)


def test_a_line_cut_off_by_the_y_limits_must_say_so():
    fig, ax = _fig()
    ax.plot([0, 1, 2], [0, 5, 100])
    ax.set(title="a curve", xlabel="x", ylabel="y", ylim=(0, 10))
    assert any("runs past the y-limits" in p for p in figure_problems(fig))
    ax.set_title("a curve (y axis cut at 10)")
    assert figure_problems(fig) == []
    plt.close(fig)


def test_a_band_says_what_it_is():
    fig, ax = _fig()
    ax.plot([0, 1], [0, 1])
    ax.fill_between([0, 1], [-1, 0], [1, 2], alpha=0.2)
    ax.set(title="mean", xlabel="x", ylabel="y")
    assert any("shaded band" in p for p in figure_problems(fig))
    ax.set_title("mean, band: +- 1 std over 5 runs")
    assert figure_problems(fig) == []
    plt.close(fig)


def test_an_empty_axis_and_a_non_figure():
    fig, axes = plt.subplots(1, 2)
    axes[0].plot([0, 1], [0, 1])
    axes[0].set(title="t", xlabel="x", ylabel="y")
    assert any("empty axis" in p for p in figure_problems(fig))
    axes[1].set_axis_off()
    assert figure_problems(fig) == []
    plt.close(fig)
    with pytest.raises(TypeError, match="Figure"):
        figure_problems("not a figure")


def test_categorical_axes_are_checked_too():
    fig, ax = _fig()
    ax.plot(list("ABCDE"), [0.1, 0.2, 0.3, 0.4, 0.5], "o-", label="estimate")
    ax.plot(list("ABCDE"), [0.2, 0.3, 0.4, 0.5, 0.6], "o-", label="truth")
    ax.set(title="values", xlabel="state", ylabel="value", ylim=(0, 0.55))
    ax.legend(loc="upper left")
    problems = figure_problems(fig)
    assert any("runs past the y-limits" in p for p in problems)
    plt.close(fig)


def test_plot_runs_can_label_its_band():
    from rlcourse.plotting.curves import band_name, plot_runs

    fig, ax = _fig()
    runs = np.random.default_rng(0).normal(size=(5, 20))
    plot_runs(ax, np.arange(20), runs, "mean", band="minmax", band_label=True)
    ax.set(title="five runs", xlabel="episode", ylabel="return")
    legend_outside(ax)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["mean", "min to max over 5 runs"]
    assert figure_problems(fig) == []
    assert band_name("std", 3) == "$\\pm$ 1 std over 3 runs"
    with pytest.raises(ValueError):
        band_name("iqr", 3)
    plt.close(fig)
