"""Exercises, problems and checks: the feedback a student sees and the grader's marks.

An exercise notebook ``NN_name`` asks for several problems, one function (or class) each.
Each problem has checks: small functions that call the student's object and raise
`CheckFailed` with a message in the student's terms when it misbehaves. Visible checks run
in the notebook's check cells (``check("01.epsilon_greedy", epsilon_greedy)``); hidden
checks, on other inputs, run only when the instructor grades, so hard-coding the visible
answer does not pass. Checks live in `rlcourse.grading.checks`, one module per exercise,
never in the notebook: editing a check cell changes nothing.

A checks module looks like this::

    from rlcourse.grading.core import Exercise, expect

    EXERCISE = Exercise("01_bandits", "Multi-armed bandits")

    @EXERCISE.check("01.epsilon_greedy", points=1)
    def picks_the_greedy_arm_when_epsilon_is_zero(epsilon_greedy):
        action = epsilon_greedy(np.array([0.0, 2.0, 1.0]), 0.0, np.random.default_rng(0))
        expect(action == 1, f"with epsilon = 0 and Q = [0, 2, 1] you chose arm {action}; "
               "the greedy arm is 1 (hint: np.argmax)")

    @EXERCISE.check("01.epsilon_greedy", points=2, hidden=True)
    def ...

A problem's id is ``NN.function_name``; the notebook's object of that name is checked.
"""

import traceback
from dataclasses import dataclass, field


class CheckFailed(AssertionError):
    """A check's verdict, worded for the student. Shown without a traceback in Jupyter."""

    def _render_traceback_(self):  # IPython shows just the message
        return [f"\x1b[31m{self}\x1b[0m"]


class NotImplementedYet(CheckFailed):
    """The student's function still raises NotImplementedError."""


def expect(condition, message):
    """Raise `CheckFailed(message)` unless `condition` holds."""
    if not condition:
        raise CheckFailed(message)


def expect_close(actual, expected, message, *, rtol=1e-6, atol=1e-8):
    """Raise `CheckFailed` unless arrays `actual` and `expected` agree (shape and values)."""
    import numpy as np

    try:
        actual_array = np.asarray(actual, dtype=float)
    except (TypeError, ValueError):
        raise CheckFailed(f"{message}: expected numbers, got {actual!r}") from None
    expected_array = np.asarray(expected, dtype=float)
    if actual_array.shape != expected_array.shape:
        raise CheckFailed(f"{message}: expected shape {expected_array.shape}, "
                          f"got shape {actual_array.shape}")
    if not np.allclose(actual_array, expected_array, rtol=rtol, atol=atol):
        raise CheckFailed(f"{message}: expected {np.round(expected_array, 6).tolist()}, "
                          f"got {np.round(actual_array, 6).tolist()}")


@dataclass
class Check:
    problem: str
    name: str
    function: object
    points: float
    hidden: bool
    description: str

    def run(self, obj):
        """Run on the student's object: ``(passed, message)``; never raises an Exception."""
        try:
            self.function(obj)
        except NotImplementedError:
            return False, (f"not implemented: replace `raise NotImplementedError()` in "
                           f"`{self.problem.split('.', 1)[1]}` with your code")
        except CheckFailed as failure:
            return False, str(failure)
        except Exception as error:  # the student's code raised: say where, briefly
            frames = traceback.extract_tb(error.__traceback__)
            where = next((f" (line {f.lineno} of your code)" for f in reversed(frames)
                          if f.filename.startswith("<")), "")
            return False, f"your code raised {type(error).__name__}: {error}{where}"
        return True, "passed"


@dataclass
class Exercise:
    """One exercise notebook: its id (``NN_name``), title and checks in order."""

    id: str
    title: str
    checks: list = field(default_factory=list)
    library: dict = field(default_factory=dict)

    @property
    def number(self):
        return self.id.split("_", 1)[0]

    def check(self, problem, points=1, hidden=False):
        """Decorator: register a check of `problem` (``"NN.function_name"``)."""
        if not problem.startswith(self.number + "."):
            raise ValueError(f"problem {problem!r} of exercise {self.id} must start with "
                             f"{self.number}.")

        def register(function):
            doc = (function.__doc__ or function.__name__.replace("_", " ")).strip()
            self.checks.append(Check(problem, function.__name__, function, points, hidden,
                                     doc.splitlines()[0]))
            return function

        return register

    def library_equivalents(self, problem, *qualified_names):
        """Declare the course library's implementations of `problem`.

        ``EXERCISE.library_equivalents("05.q_learning_update",
        "rlcourse.tabular.q_learning_update")``: a submission whose function is one of these,
        or calls one, earns no points for the problem, and the message says why.
        """
        if not problem.startswith(self.number + "."):
            raise ValueError(f"problem {problem!r} of exercise {self.id} must start with "
                             f"{self.number}.")
        self.library.setdefault(problem, []).extend(qualified_names)

    @property
    def problems(self):
        """Problem ids in the order their first check was registered."""
        return list(dict.fromkeys(check.problem for check in self.checks))

    def checks_of(self, problem, hidden=True):
        return [c for c in self.checks if c.problem == problem and (hidden or not c.hidden)]

    @property
    def max_score(self):
        return sum(check.points for check in self.checks)
