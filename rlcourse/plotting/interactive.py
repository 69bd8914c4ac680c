"""Explorations: predict what a change will do, then move the control and see.

    from rlcourse.plotting.interactive import explore

    def draw(epsilon=0.1, runs=200):
        fig, ax = plt.subplots()
        ...                         # an experiment that takes about a second
        return fig

    explore(draw, "Predict first: what does a larger epsilon do to the final reward?",
            epsilon=(0.0, 0.5, 0.05), runs=[50, 200, 1000])

The cell shows the question, the controls and the figure `draw` returns for its default
arguments. That figure is an ordinary output: it is there when the notebook is read without
a kernel, and the course's figure rules (`check_figures`) inspect it. Moving a control calls
`draw` again with the controls' values and replaces the figure in place.

A control is given by keyword, named after the argument of `draw` it sets:

- ``(low, high, step)``: a slider (whole numbers if all three are ints);
- a list or tuple of other values: a drop-down menu (buttons for up to four choices);
- ``True`` or ``False``: a check box;
- any ipywidgets control, as it is.

The starting value of every control is `draw`'s default for that argument, so the figure
first shown is the one `draw()` draws. `draw` may return a matplotlib figure or anything
else Jupyter can display (a string, a table).
"""

import inspect

import ipywidgets as widgets
import matplotlib.pyplot as plt
from IPython.display import HTML, display
from matplotlib.figure import Figure


def explore(draw, question: str, **controls) -> "Exploration":
    """Show `question`, a control per keyword and `draw`'s figure; return the Exploration."""
    exploration = Exploration(draw, question, **controls)
    display(exploration)
    return exploration


class Exploration:
    """The controls of one exploration and the figure they drew last.

    `set(name=value, ...)` moves controls as a student would (it redraws once);
    `values` are the controls' current values; `figure` is what `draw` last returned.
    """

    def __init__(self, draw, question: str, **controls):
        if not callable(draw):
            raise TypeError(f"explore(draw, ...): draw must be a function, got {draw!r}")
        if not isinstance(question, str) or not question.strip():
            raise ValueError("explore(draw, question, ...): give the question the student "
                             "answers before moving a control, as a sentence")
        if not controls:
            raise ValueError("explore(draw, question, name=control): give at least one "
                             "control, named after an argument of draw")
        parameters = inspect.signature(draw).parameters
        self.draw, self.question = draw, question
        self.controls = {}
        for name, spec in controls.items():
            if name not in parameters or parameters[name].default is inspect.Parameter.empty:
                raise ValueError(f"explore: control {name!r} needs an argument of "
                                 f"{draw.__name__} with a default value: def "
                                 f"{draw.__name__}({name}=..., ...)")
            self.controls[name] = _control(name, spec, parameters[name].default)
        self.figure = self._render()
        self._handle = None
        self._busy = False
        for control in self.controls.values():
            control.observe(self._changed, names="value")

    @property
    def values(self) -> dict:
        return {name: control.value for name, control in self.controls.items()}

    def set(self, **values) -> None:
        """Move the named controls to `values`, then redraw once."""
        unknown = set(values) - set(self.controls)
        if unknown:
            raise ValueError(f"no control named {sorted(unknown)}: the controls are "
                             f"{sorted(self.controls)}")
        self._busy = True
        try:
            for name, value in values.items():
                self.controls[name].value = value
        finally:
            self._busy = False
        self._changed()

    def _render(self):
        shown = self.draw(**self.values)
        if isinstance(shown, Figure):
            plt.close(shown)       # shown through the display below, not again at cell end
        return shown

    def _changed(self, change=None) -> None:
        if self._busy:
            return
        self.figure = self._render()
        if self._handle is not None:
            self._handle.update(self.figure)

    def _ipython_display_(self) -> None:
        if self._handle is not None:      # already on the page: its figure follows it
            return
        display(HTML(f"<p><b>Explore.</b> {self.question}</p>"))
        display(widgets.HBox(list(self.controls.values())))
        self._handle = display(self.figure, display_id=True)


def _control(name: str, spec, default):
    style = {"description_width": "initial"}
    if isinstance(spec, widgets.ValueWidget):
        return spec
    if isinstance(spec, bool):
        return widgets.Checkbox(value=bool(default), description=name, style=style)
    if isinstance(spec, tuple) and len(spec) == 3 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in spec):
        low, high, step = spec
        if not low <= default <= high:
            raise ValueError(f"explore: {name}'s default {default!r} lies outside its "
                             f"slider ({low}, {high}): widen the range or change the default")
        kind = widgets.IntSlider if all(isinstance(x, int) for x in (*spec, default)) \
            else widgets.FloatSlider
        return kind(value=default, min=low, max=high, step=step, description=name,
                    continuous_update=False, style=style)
    if isinstance(spec, (list, tuple)) and spec:
        options = list(spec)
        if default not in options:
            raise ValueError(f"explore: {name}'s default {default!r} is not one of its "
                             f"choices {options}: add it to the list")
        kind = widgets.ToggleButtons if len(options) <= 4 else widgets.Dropdown
        return kind(options=options, value=default, description=name, style=style)
    raise TypeError(f"explore: control {name}={spec!r} is not a control: give "
                    "(low, high, step) for a slider, a list of choices, True/False for a "
                    "check box, or an ipywidgets control")
