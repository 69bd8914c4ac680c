"""One colour per method, the same in every unit, and the small rules every figure follows.

    from rlcourse.plotting.colors import method_color, shades, REFERENCE, legend_outside

    ax.plot(x, y, color=method_color("Q-learning"), label="Q-learning")
    ax.axhline(0.744, **REFERENCE, label="optimum")          # black dashed reference line
    for colour, eps in zip(shades("epsilon-greedy", 3), (0.01, 0.05, 0.1)):
        ax.plot(..., color=colour, label=f"epsilon = {eps}")   # settings of one method
    legend_outside(ax)                                        # a legend that covers no data

The methods and their colours (`METHOD_COLORS`; names are matched ignoring case, spaces,
hyphens and a trailing "(0)", so "TD(0)", "td" and "Monte-Carlo" all work):

    unit 01  greedy            #bcbd22 olive        epsilon-greedy  #393b79 navy
             ucb               #ad494a brick        thompson        #637939 moss
             gradient bandit   #7b4173 plum
    02-03    value iteration   #8c564b brown        policy iteration #e377c2 pink
    04-06    monte carlo       #1f77b4 blue         td              #ff7f0e orange
             mc control        #17becf cyan         q-learning      #2ca02c green
             sarsa             #d62728 red          expected sarsa  #9467bd purple
    08-11    reinforce         #e7ba52 gold         reinforce with baseline #8c6d31 bronze
             dqn               #6b6ecf periwinkle   double dqn      #3f3fa0 indigo
             actor-critic      #d6616b salmon       elite           #a55194 magenta
             ddpg+her          #0e6e6e teal
    all      optimum / exact   #000000 black (dashed: `REFERENCE`)
             random            #7f7f7f grey

Every hex code names one method only. Batch Monte Carlo and batch TD are Monte Carlo and TD
(same colours); aliases: "mc" = "monte carlo", "every-visit mc" too; "a2c" = "actor-critic";
"ucb1" = "ucb"; "exact", "true values", "dp" = "optimum".

Figure rules (what `tests/test_notebooks.py` and `rlcourse.plotting.checks` enforce or ask):
a title and labelled axes on every axis that shows data; a legend where several lines are
drawn, placed where it covers no data (`legend_outside`, or a corner the data leaves empty);
y-limits that cut nothing off without saying so in the title or caption; a band's legend
entry says what it is ("+- 1 std over 20 runs", "min to max", "95% CI").
"""

import matplotlib.colors as mcolors
import numpy as np

METHOD_COLORS = {
    # unit 01: bandits
    "greedy": "#bcbd22",
    "epsilon-greedy": "#393b79",
    "ucb": "#ad494a",
    "thompson": "#637939",
    "gradient bandit": "#7b4173",
    # units 02-03: dynamic programming
    "value iteration": "#8c564b",
    "policy iteration": "#e377c2",
    # units 04-06: tabular prediction and control
    "monte carlo": "#1f77b4",
    "td": "#ff7f0e",
    "mc control": "#17becf",
    "q-learning": "#2ca02c",
    "sarsa": "#d62728",
    "expected sarsa": "#9467bd",
    # units 08-11: deep methods
    "reinforce": "#e7ba52",
    "reinforce with baseline": "#8c6d31",
    "dqn": "#6b6ecf",
    "double dqn": "#3f3fa0",
    "actor-critic": "#d6616b",
    "elite": "#a55194",
    "ddpg+her": "#0e6e6e",
    # references drawn in every unit
    "optimum": "#000000",
    "random": "#7f7f7f",
}

ALIASES = {
    "mc": "monte carlo", "every-visit mc": "monte carlo", "first-visit mc": "monte carlo",
    "batch mc": "monte carlo", "batch monte carlo": "monte carlo", "batch td": "td",
    "td prediction": "td", "monte carlo control": "mc control", "a2c": "actor-critic",
    "advantage actor-critic": "actor-critic", "ucb1": "ucb", "thompson sampling": "thompson",
    "exact": "optimum", "true values": "optimum", "dp": "optimum", "optimal": "optimum",
    "elite batch": "elite", "ddpg + her": "ddpg+her", "her": "ddpg+her",
    "random policy": "random", "random agent": "random",
}

# keyword arguments of a reference line (the optimum, a true value, a target)
REFERENCE = {"color": METHOD_COLORS["optimum"], "linestyle": "--", "linewidth": 1.0}


def _key(name: str) -> str:
    key = " ".join(str(name).lower().replace("_", " ").split())
    key = key.replace("-", " ").replace("  ", " ")
    if key.endswith("(0)"):
        key = key[:-3].strip()
    for known in list(METHOD_COLORS) + list(ALIASES):
        if key == known.replace("-", " "):
            return ALIASES.get(known, known)
    return key


def method_color(name: str) -> str:
    """The course's colour (hex) for a method, e.g. ``method_color("Q-learning")``."""
    key = _key(name)
    if key not in METHOD_COLORS:
        raise ValueError(f"no colour for the method {name!r}: use one of "
                         f"{sorted(METHOD_COLORS)} (or an alias: {sorted(ALIASES)}), or add "
                         "the method to METHOD_COLORS in rlcourse/plotting/colors.py")
    return METHOD_COLORS[key]


def shades(name: str, n: int, light: float = 0.55):
    """`n` shades of one method's colour, light to dark, for settings of that method
    (three epsilons, four step sizes): the method stays recognisable, the settings differ.

    The last shade is the method's own colour; `light` (0 to 1) is how far the first is mixed
    with white.
    """
    if n < 1:
        raise ValueError(f"ask for at least one shade, got n = {n}")
    base = np.array(mcolors.to_rgb(method_color(name)))
    mix = np.linspace(light, 0.0, n) if n > 1 else np.zeros(1)
    return [mcolors.to_hex(base + (1.0 - base) * m) for m in mix]


def legend_outside(ax, loc="upper left", **kwargs):
    """A legend to the right of the axis, outside it, so that it covers no data."""
    kwargs.setdefault("frameon", False)
    return ax.legend(loc=loc, bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **kwargs)
