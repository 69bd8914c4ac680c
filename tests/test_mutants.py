"""Checks are proven to discriminate: typical wrong answers fail a visible check, right
answers written another way pass everything (see tests/mutants/__init__.py)."""

import importlib
import pkgutil

import pytest

from rlcourse_machinery.grading import exercises

from tests import mutants

pytestmark = pytest.mark.slow     # every check run on 500-odd attempts: not in the fast tier

MODULES = [importlib.import_module(f"{mutants.__name__}.{info.name}")
           for info in sorted(pkgutil.iter_modules(mutants.__path__), key=lambda i: i.name)]
WRONG = [case for module in MODULES for case in getattr(module, "WRONG", [])]
RIGHT = [case for module in MODULES for case in getattr(module, "RIGHT", [])]
MIN_WRONG = 10                 # every exercise (06-11 had five until issue 29)
MIN_WRONG_BEFORE = 5
TEN_FROM = ("00", "01", "02", "03", "04", "05", "06", "07", "08", "09", "10", "11")


def _exercise_of(problem):
    number = problem.split(".", 1)[0]
    [exercise] = [e for e in exercises().values() if e.number == number]
    assert problem in exercise.problems, f"{problem} is not a graded problem of {exercise.id}"
    return exercise


def _ids(case):
    return f"{case[0]}: {case[1]}"


@pytest.mark.parametrize("case", WRONG, ids=_ids)
def test_a_wrong_implementation_fails_a_visible_check(case):
    problem, label, implementation = case
    exercise = _exercise_of(problem)
    for check in exercise.checks_of(problem, hidden=False):   # until the first that fails
        passed, message = check.run(implementation)
        if not passed:     # the student is told something, not a bare assertion
            assert message and message != "passed", f"{label}: {check.name} says nothing"
            return
    pytest.fail(f"{label}: passes every visible check of {problem}")


@pytest.mark.parametrize("case", RIGHT, ids=_ids)
def test_a_right_implementation_gets_full_marks(case):
    problem, label, implementation = case
    exercise = _exercise_of(problem)
    failed = [(c.name, message) for c in exercise.checks_of(problem, hidden=True)
              for passed, message in [c.run(implementation)] if not passed]
    assert failed == [], f"{label}: {failed}"


@pytest.mark.parametrize("problem", sorted({p for e in exercises().values() for p in e.problems}))
def test_every_graded_problem_has_wrong_and_right_implementations(problem):
    wrong = [case for case in WRONG if case[0] == problem]
    right = [case for case in RIGHT if case[0] == problem]
    needed = MIN_WRONG if problem.split(".")[0] in TEN_FROM else MIN_WRONG_BEFORE
    assert len(wrong) >= needed, f"{problem}: {len(wrong)} wrong implementations in " \
        f"tests/mutants/, at least {needed} needed"
    assert right, f"{problem}: no right implementation written another way in tests/mutants/"
