"""The course palette and figure helpers (rlcourse.plotting.colors)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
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
