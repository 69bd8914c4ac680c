"""rlcourse.plotting.interactive: the explorations' controls, defaults, redraws and errors.
(A control moved in a real browser: tests/test_browser.py.)"""

import ipywidgets as widgets
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from rlcourse.plotting.interactive import Exploration, explore  # noqa: E402


def draw(slope=1.0, n=3, kind="line", log=False, colour="C0"):
    fig, ax = plt.subplots()
    ax.plot(range(n), [slope * i for i in range(n)], color=colour)
    ax.set(title=f"{kind} slope {slope} n {n} log {log}", xlabel="x", ylabel="y")
    return fig


def test_each_kind_of_control_starts_at_the_default_of_draw():
    e = Exploration(draw, "Predict first?", slope=(0.0, 2.0, 0.5), n=(1, 10, 1),
                    kind=["line", "dots"], log=True,
                    colour=widgets.Dropdown(options=["C0", "C1"], value="C0"))
    assert e.values == {"slope": 1.0, "n": 3, "kind": "line", "log": False, "colour": "C0"}
    assert isinstance(e.controls["slope"], widgets.FloatSlider)
    assert isinstance(e.controls["n"], widgets.IntSlider)
    assert isinstance(e.controls["kind"], widgets.ToggleButtons)
    assert isinstance(e.controls["log"], widgets.Checkbox)
    assert not e.controls["slope"].continuous_update      # redraws on release, not per pixel
    assert e.figure.axes[0].get_title() == "line slope 1.0 n 3 log False"
    many = Exploration(draw, "Which?", kind=["line", "dots", "a", "b", "c"])
    assert isinstance(many.controls["kind"], widgets.Dropdown)


def test_moving_a_control_redraws_with_every_controls_value():
    e = Exploration(draw, "Predict first?", slope=(0.0, 2.0, 0.5), kind=["line", "dots"])
    e.set(slope=2.0, kind="dots")
    assert e.figure.axes[0].get_title() == "dots slope 2.0 n 3 log False"
    e.controls["slope"].value = 0.5          # as the browser does: one change, one redraw
    assert e.figure.axes[0].get_title() == "dots slope 0.5 n 3 log False"
    assert plt.get_fignums() == []           # each drawn figure is closed, none piles up


def test_a_shown_exploration_replaces_its_figure_in_place(monkeypatch):
    shown, updates = [], []

    class Handle:
        def update(self, obj):
            updates.append(obj)

    def fake_display(obj, display_id=False):
        if hasattr(obj, "_ipython_display_"):       # as IPython's display does
            return obj._ipython_display_()
        shown.append(obj)
        return Handle() if display_id else None

    monkeypatch.setattr("rlcourse.plotting.interactive.display", fake_display)
    e = explore(draw, "Predict first?", slope=(0.0, 2.0, 0.5))
    assert "Predict first?" in shown[0].data
    assert isinstance(shown[1], widgets.HBox) and shown[2] is e.figure
    e._ipython_display_()                    # a cell ending in the exploration: shown once
    assert len(shown) == 3
    e.set(slope=1.5)
    assert updates == [e.figure] and e.figure.axes[0].get_title().startswith("line slope 1.5")


@pytest.mark.parametrize("kwargs, message", [
    ({}, "at least one control"),
    ({"speed": (0, 1, 0.1)}, "'speed' needs an argument of draw"),
    ({"slope": (2.0, 3.0, 0.5)}, "outside its slider"),
    ({"kind": ["dots", "stars"]}, "is not one of its choices"),
    ({"slope": "fast"}, "is not a control"),
])
def test_a_control_that_cannot_work_is_refused_with_the_fix(kwargs, message):
    with pytest.raises((ValueError, TypeError), match=message):
        Exploration(draw, "Predict first?", **kwargs)


def test_an_exploration_needs_a_question_and_a_function():
    with pytest.raises(ValueError, match="question"):
        Exploration(draw, "  ", slope=(0.0, 2.0, 0.5))
    with pytest.raises(TypeError, match="must be a function"):
        Exploration("draw", "Why?", slope=(0.0, 2.0, 0.5))
    with pytest.raises(ValueError, match="no control named"):
        Exploration(draw, "Why?", slope=(0.0, 2.0, 0.5)).set(speed=1)
