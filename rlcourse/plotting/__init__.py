"""Figures for the course, one module per kind of picture:

    grids.py     values and policies on a grid, as in S&B's figures (units 02-06):
                 `plot_values`, `plot_policy` (over values, a FrozenLake/CliffWalking map
                 with ``desc=``, or plain cells), `plot_jack_policy`, `plot_value_surface`
    tabular.py   tabular control on FrozenLake and CliffWalking maps (units 05-06): the map,
                 Q-value heatmaps, paths; each takes the environment's action names, since
                 the numberings differ
    curves.py    learning curves: the mean over runs with a band for their spread
    colors.py    the course palette: one colour per method (`method_color("Q-learning")`),
                 shades for settings of one method, `REFERENCE` lines, `legend_outside`
    interactive.py  explorations: `explore(draw, question, control=...)` shows a question,
                 controls and `draw`'s figure, and redraws it when a control moves
    checks.py    the figure rules, checked on the matplotlib objects: `check_figures()` (in
                 every lecture's first code cell) and `figure_problems(fig)`, both exported here

Every figure has labelled axes (with units), a title, and a legend when it has more than one
line (placed where it covers no data), and a band says what it shows; checks.py holds the
rules. Colours come from colors.py, so that a method looks the same in every unit.
`plt.show()` is left to the notebook.
"""

from rlcourse.plotting.checks import check_figures, figure_problems  # noqa: E402,F401
