"""Grading: feedback in the notebook (`check`) and the instructor's grader (`runner`).

In a notebook::

    from rlcourse_machinery.grading import check
    check("01.epsilon_greedy", epsilon_greedy)

runs the problem's visible checks here, in the notebook, and prints what passed, or raises
`CheckFailed` with what is wrong and a hint. ``rlcourse grade`` runs the visible and the
hidden checks in the grader's own process, calling the student's functions in a sandboxed
student process (see DEVELOPING.md, "Grading").

Importing this module in IPython also installs a hook: a cell that fails because an
unfinished blank still raises NotImplementedError says which blank to finish first.
"""

import importlib
import os
import pkgutil

from rlcourse_machinery.grading.core import CheckFailed, Exercise, expect, expect_close, library_use

__all__ = ["check", "exercises", "find_problem", "CheckFailed", "Exercise", "expect",
           "expect_close"]


def exercises() -> dict:
    """Every exercise defined in `rlcourse_machinery.grading.checks`, by id (``"01_bandits"``)."""
    from rlcourse_machinery.grading import checks

    found = {}
    for info in sorted(pkgutil.iter_modules(checks.__path__), key=lambda i: i.name):
        module = importlib.import_module(f"{checks.__name__}.{info.name}")
        exercise = getattr(module, "EXERCISE", None)
        if isinstance(exercise, Exercise):
            found[exercise.id] = exercise
    return found


def find_problem(problem: str) -> Exercise:
    """The exercise that holds `problem` (``"NN.function_name"``)."""
    for exercise in exercises().values():
        if problem in exercise.problems:
            return exercise
    known = [p for e in exercises().values() for p in e.problems]
    raise KeyError(f"no problem named {problem!r}; known problems: {', '.join(known)}")


def check(problem: str, obj) -> None:
    """Run the visible checks of `problem` on `obj` and report in the student's terms."""
    if os.environ.get("RLCOURSE_GRADING") == "1":  # the grader runs the checks itself
        print(f"{problem}: checked by the grader")
        return
    exercise = find_problem(problem)
    use = library_use(obj, exercise.library.get(problem, []))
    if use is not None:
        how, name = use
        verb = "is" if how == "is" else "calls"
        raise CheckFailed(f"{problem}: your `{problem.split('.', 1)[1]}` {verb} the course "
                          f"library's own {name}. Handing in the library's implementation "
                          "earns no points: write it yourself")
    checks = exercise.checks_of(problem, hidden=False)
    failures = []
    for item in checks:
        passed, message = item.run(obj)
        if not passed:
            failures.append(f"  - {item.description}: {message}")
    if failures:
        raise CheckFailed(f"{problem}: {len(failures)} of {len(checks)} checks failed\n"
                          + "\n".join(failures))
    print(f"{problem}: all {len(checks)} checks passed")


def _install_notebook_hook():
    """In IPython: a NotImplementedError from an unfinished blank names the blank."""
    try:
        from IPython import get_ipython
    except ImportError:
        return
    shell = get_ipython()
    if shell is None or getattr(shell, "_rlcourse_hook", False):
        return
    from rlcourse_machinery.grading.core import unfinished_blank_message

    def handler(self, etype, value, tb, tb_offset=None):
        message = unfinished_blank_message(value, tb)
        if message is None:
            return self.showtraceback((etype, value, tb), tb_offset=tb_offset)
        print(f"\x1b[31m{message}\x1b[0m")
        return [message]

    shell.set_custom_exc((NotImplementedError,), handler)
    shell._rlcourse_hook = True


_install_notebook_hook()
