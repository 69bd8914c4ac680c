"""Figures for the course. One module per kind of picture:

    grids.py     values, policies (arrows) and Q-values drawn on a grid map
    curves.py    learning curves: mean over runs with a band for their spread
    colors.py    the course palette: one colour per method (`method_color("Q-learning")`),
                 shades for settings of one method, `REFERENCE` lines, `legend_outside`

Every figure has labelled axes (with units), a title, and a legend when it has more than one
line (placed where it covers no data), and a band says what it shows. Colours come from
colors.py, so that a method looks the same in every unit. `plt.show()` is left to the notebook.
"""

from rlcourse.plotting.checks import check_figures, figure_problems  # noqa: E402,F401
