"""Exercises, problems and checks: the feedback a student sees and the grader's marks.

An exercise notebook ``NN_name`` asks for several problems, one function (or class) each.
Each problem has checks: small functions that call the student's object and raise
`CheckFailed` with a message in the student's terms when it misbehaves. Visible checks run
in the notebook's check cells (``check("01.epsilon_greedy", epsilon_greedy)``); hidden
checks, on other inputs, run only when the instructor grades, so hard-coding the visible
answer does not pass. Checks live in `rlcourse_machinery.grading.checks`, one module per exercise,
never in the notebook: editing a check cell changes nothing.

A checks module looks like this::

    from rlcourse_machinery.grading.core import Exercise, expect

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

import re
import sys
import traceback
import types
from dataclasses import dataclass, field


class CheckFailed(AssertionError):
    """A check's verdict, worded for the student. Shown without a traceback in Jupyter."""

    def __init__(self, message=""):
        super().__init__(clean_message(str(message)))

    def _render_traceback_(self):  # IPython shows just the message
        return [f"\x1b[31m{self}\x1b[0m"]


class NotImplementedYet(CheckFailed):
    """The student's function still raises NotImplementedError."""


# --- messages --------------------------------------------------------------------------------

_NP_SCALAR = re.compile(r"\bnp\.(?:u?int\d*|float\d*|complex\d*|longdouble|str_|bytes_)"
                        r"\(([^()]*)\)")
_NP_BOOL = re.compile(r"\bnp\.(True|False)_")
_NEG_ZERO = re.compile(r"(?<![\w.\d])-0(?:\.0+)?(?:e[+-]?0+)?(?![\w.\d])")


def clean_message(text: str) -> str:
    """`text` with NumPy 2 reprs as plain numbers (``np.int64(0)`` -> ``0``) and no -0.0."""
    text = _NP_SCALAR.sub(lambda m: m.group(1).strip("'\""), str(text))
    text = _NP_BOOL.sub(r"\1", text)
    return _NEG_ZERO.sub(lambda m: m.group(0)[1:], text)


def number(x) -> str:
    """A value as a student writes it, for every message of the checks: ``0.5``, ``3``,
    ``-1.25e-07``, ``True``, ``None``, ``nan``, ``inf``; never ``np.float64(..)`` or ``-0``
    (and below 5e-10 in size, ``0``); anything else as its repr."""
    if isinstance(x, str):
        return clean_message(repr(x))
    if x is None or isinstance(x, bool) or type(x).__name__ in ("bool", "bool_"):
        return str(bool(x)) if x is not None else "None"      # numpy's bool too
    try:
        value = float(x)
    except (TypeError, ValueError):
        return clean_message(repr(x))
    if value != value or value in (float("inf"), float("-inf")):
        return str(value)                   # nan, inf, -inf
    if abs(value) < 5e-10:  # rounding noise of a sum that should be 0: no "-1e-17"
        return "0"
    if value == int(value) and abs(value) < 1e15:
        return str(int(value))
    return f"{value:.6g}"


def numbers(values) -> str:
    """A short list of numbers: ``[0.5, 1, -2.25]``."""
    import numpy as np

    return "[" + ", ".join(number(v) for v in np.asarray(values, dtype=float).ravel()) + "]"


def expect(condition, message):
    """Raise `CheckFailed(message)` unless `condition` holds."""
    if not condition:
        raise CheckFailed(message)


def _array_text(array, limit=8):
    import numpy as np

    flat = np.asarray(array, dtype=float).ravel()
    items = [number(v) for v in flat[:limit]]
    more = f", ... ({flat.size} numbers)" if flat.size > limit else ""
    return "[" + ", ".join(items) + more + "]" if array.ndim else number(flat[0])


def expect_close(actual, expected, message, *, rtol=1e-6, atol=1e-8):
    """Raise `CheckFailed` unless arrays `actual` and `expected` agree (shape and values).

    A long array's message names the first entries that differ, not the whole array.
    """
    import numpy as np

    try:
        actual_array = np.asarray(actual, dtype=float)
    except (TypeError, ValueError):
        raise CheckFailed(f"{message}: expected numbers, got {_short(actual)}") from None
    expected_array = np.asarray(expected, dtype=float)
    if actual_array.shape != expected_array.shape:
        raise CheckFailed(f"{message}: expected shape {tuple(expected_array.shape)}, "
                          f"got shape {tuple(actual_array.shape)}")
    close = np.isclose(actual_array, expected_array, rtol=rtol, atol=atol)
    if np.all(close):
        return
    if expected_array.size <= 8:
        raise CheckFailed(f"{message}: expected {_array_text(expected_array)}, "
                          f"got {_array_text(actual_array)}")
    wrong = np.argwhere(~close)
    shown = []
    for index in wrong[:3]:
        where = tuple(int(i) for i in index)
        where = where[0] if len(where) == 1 else where
        shown.append(f"at index {where} expected {number(expected_array[tuple(index)])}, "
                     f"got {number(actual_array[tuple(index)])}")
    raise CheckFailed(f"{message}: {len(wrong)} of {expected_array.size} entries differ; "
                      + "; ".join(shown))


def _short(value, limit=200):
    text = clean_message(repr(value))
    return text if len(text) <= limit else text[:limit] + "..."


# --- where an error came from ----------------------------------------------------------------

_CELL_FILE = re.compile(r"(^<(?!frozen)[^>]*>$)|(ipykernel_\d+[/\\]\d+\.py$)")


def cell_frame(tb):
    """The innermost traceback frame in a notebook cell (or other code typed in, such as
    ``exec``), or None: such a frame is the student's code."""
    frames = traceback.extract_tb(tb)
    return next((f for f in reversed(frames) if _CELL_FILE.search(f.filename or "")), None)


def describe_cell(filename, lineno):
    """``line 3 of the cell `def f(x):``` (with ``In [5]`` when IPython knows it)."""
    import linecache

    lines = linecache.getlines(filename)
    first = next((line.strip() for line in lines if line.strip()), "")
    label = ""
    shell = _ipython()
    if shell is not None:
        count = getattr(shell.compile, "_filename_map", {}).get(filename)
        if count is not None:
            label = f" In [{count}]"
    match = re.match(r"^<code cell (\d+)>$", filename or "")
    if match:
        label = f" code cell {match.group(1)}"
    first = f" `{first[:60]}`" if first else ""
    return f"line {lineno} of{label or ' the'} cell{first}"


def _ipython():
    try:
        from IPython import get_ipython
    except ImportError:
        return None
    return get_ipython()


def student_where(info) -> str:
    """`` (line 3 of code cell 4 `def f(x):`)`` from a student error's record."""
    if not info or "line" not in info:
        return ""
    first = f" `{info['first_line'][:60]}`" if info.get("first_line") else ""
    return f" (line {info['line']} of code cell {info['cell']}{first})"


def unfinished_blank_message(error, tb=None):
    """For a NotImplementedError raised by a blank function written in a notebook cell:
    which blank to finish first (None when the error did not come from such a blank)."""
    frames = [f for f in traceback.extract_tb(tb or error.__traceback__)
              if _CELL_FILE.search(f.filename or "")]
    if len(frames) < 2 or frames[-1].name in ("<module>", "<lambda>"):
        return None
    blank = frames[-1]
    import linecache

    lines = linecache.getlines(blank.filename)
    first = next((line.strip() for line in lines if line.strip()), "")
    where = f" (the cell that starts `{first[:60]}`)" if first else ""
    return (f"`{blank.name}` is not finished yet: it still raises NotImplementedError. "
            f"Finish its blank first{where}, run that cell, then run this one again.")


def not_implemented_message(problem):
    name = problem.split(".", 1)[1]
    return (f"not implemented: replace `raise NotImplementedError()` in `{name}` with your "
            "code")


# --- library equivalents ---------------------------------------------------------------------

def resolve(qualified, only_loaded=False):
    """The object named by ``"package.module.attribute"``, or None (also when
    `only_loaded` and its module has not been imported yet)."""
    import importlib

    module_name, _, attribute = qualified.rpartition(".")
    if only_loaded and module_name not in sys.modules:
        return None
    try:
        return getattr(importlib.import_module(module_name), attribute)
    except (ImportError, AttributeError, ValueError):
        return None


def library_use(obj, qualified_names):
    """``(how, name)`` when `obj` is, aliases or calls one of the library functions
    `qualified_names` (its code and the code it calls, as far as the names it uses can be
    resolved in its globals); else None."""
    targets = {}
    for name in qualified_names:
        target = resolve(name, only_loaded=True)  # not loaded: nothing can refer to it yet
        targets[name] = target
    if not targets:
        return None

    def same(value, target):
        seen = 0
        while value is not None and seen < 5:
            if value is target:
                return True
            value = getattr(value, "__wrapped__", None)
            seen += 1
        return False

    for name, target in targets.items():
        if target is not None and (same(obj, target) or same(getattr(obj, "func", None), target)):
            return "is", name
    seen = set()
    todo = [obj]
    while todo:
        current = todo.pop()
        if id(current) in seen:
            continue
        seen.add(id(current))
        for code, namespace, closure in _code_of(current):
            names = _names(code)
            values = [namespace.get(n) for n in names if n in namespace] + closure
            for name, target in targets.items():
                if set(name.split(".")) <= names:  # e.g. `import scipy.special` inside it
                    return "calls", name
                if target is None:
                    continue
                module_name, _, attribute = name.rpartition(".")
                for value in values:
                    if same(value, target):
                        return "calls", name
                    if isinstance(value, types.ModuleType) and attribute in names and (
                            value is sys.modules.get(module_name)
                            or module_name.startswith(value.__name__ + ".")):
                        return "calls", name
            for value in values:
                if _user_code(value):
                    todo.append(value)
    return None


def _code_of(obj):
    """(code, globals, closure values) of a function, or of each method of a class."""
    if isinstance(obj, types.FunctionType):
        closure = [c.cell_contents for c in (obj.__closure__ or ())
                   if _has_contents(c)]
        return [(obj.__code__, obj.__globals__, closure)]
    if isinstance(obj, types.MethodType):
        return _code_of(obj.__func__)
    if isinstance(obj, type):
        out = []
        for value in vars(obj).values():
            if isinstance(value, (staticmethod, classmethod)):
                value = value.__func__
            if isinstance(value, property):
                value = value.fget
            out.extend(_code_of(value) if isinstance(value, types.FunctionType) else [])
        return out
    func = getattr(obj, "func", None)  # functools.partial
    return _code_of(func) if isinstance(func, types.FunctionType) else []


def _has_contents(cell):
    try:
        cell.cell_contents
    except ValueError:
        return False
    return True


def _names(code):
    names = set(code.co_names) | set(code.co_freevars) | set(code.co_varnames)
    names |= {part for name in code.co_names if "." in name for part in name.split(".")}
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _names(const)
    return names


def _user_code(value):
    """A function or class written in the notebook (not in an installed module)."""
    if isinstance(value, (types.FunctionType, types.MethodType)):
        code = getattr(value, "__code__", None) or getattr(value.__func__, "__code__", None)
        return code is not None and bool(_CELL_FILE.search(code.co_filename or ""))
    if isinstance(value, type):
        return value.__module__ == "__main__"
    return False


# --- checks ----------------------------------------------------------------------------------

@dataclass
class Check:
    problem: str
    name: str
    function: object
    points: float
    hidden: bool
    description: str

    def run(self, obj):
        """Run on the student's object: ``(passed, message)``; never raises an Exception
        (except that the student process died or timed out, which the grader handles)."""
        outcome = self.outcome(obj)
        return outcome["passed"], outcome["message"]

    def outcome(self, obj):
        """``{"passed", "message", "blame"}``; blame is None, "student" or "check"."""
        from rlcourse_machinery.grading.client import StudentObject
        from rlcourse_machinery.grading.fixtures import LocalObject
        from rlcourse_machinery.grading.protocol import (ProtocolError, StudentError, StudentGone,
                                               StudentTimeout)

        if callable(obj) and not isinstance(obj, (StudentObject, LocalObject)):
            obj = LocalObject(obj)
        try:
            self.function(obj)
        except (StudentGone, StudentTimeout, ProtocolError):
            raise
        except StudentError as error:
            info = error.info or {}
            if info.get("not_implemented"):
                return _outcome(False, not_implemented_message(self.problem), "student")
            where = student_where(info)
            return _outcome(False, f"your code raised {info.get('type')}: "
                            f"{first_line(info.get('message'))}{where}", "student")
        except CheckFailed as failure:
            return _outcome(False, clean_message(str(failure)), "student")
        except NotImplementedError as error:
            frame = cell_frame(error.__traceback__)
            if frame is not None or _ipython() is None:
                return _outcome(False, not_implemented_message(self.problem), "student")
            return self._own_error(error)
        except Exception as error:  # the student's code raised in this process, or the check's
            frame = cell_frame(error.__traceback__)
            if frame is None:
                return self._own_error(error)
            where = f" ({describe_cell(frame.filename, frame.lineno)})"
            return _outcome(False, f"your code raised {type(error).__name__}: "
                            f"{first_line(str(error))}{where}", "student")
        return _outcome(True, "passed", None)

    def _own_error(self, error):
        frames = traceback.extract_tb(error.__traceback__)
        line = f" at `{frames[-1].line}`" if frames and frames[-1].line else ""
        return _outcome(False, f"this check could not finish: its own code raised "
                        f"{type(error).__name__}: {first_line(str(error))}{line}. This is "
                        "not an error in your code, but what your function returned may not "
                        "be what the exercise asks for (a type, a shape, a tensor without a "
                        "gradient); if it is, tell your instructor", "check")


def first_line(text, limit=300):
    """The first line of `text`, cleaned for a message, cut at `limit` characters."""
    text = clean_message(str(text or "")).strip()
    line = text.splitlines()[0] if text else ""
    return line if len(line) <= limit else line[:limit] + "..."


def _outcome(passed, message, blame):
    return {"passed": passed, "message": message, "blame": blame}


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
