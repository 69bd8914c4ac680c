"""The checks that hand the student's code fixtures (a table policy, a bandit's pull) still
tell right from wrong when the code runs in a real student process: every wrong attempt in
tests/mutants/ fails a visible check there, every right one passes every check."""

import inspect

import pytest

from rlcourse_machinery.grading import exercises
from rlcourse_machinery.grading.runner import _Session, sandbox_status

from tests.mutants import ex00_start_here, ex01_bandits

pytestmark = pytest.mark.slow     # checks run through the protocol: not in the fast tier

SANDBOXED = sandbox_status()[0]
CASES = [(ex00_start_here, "00.run_episode"), (ex01_bandits, "01.thompson_step")]


@pytest.mark.parametrize("module, problem", CASES, ids=[c[1] for c in CASES])
def test_fixture_checks_judge_the_mutants_in_the_student_process(module, problem):
    [exercise] = [e for e in exercises().values() if problem in e.problems]
    session = _Session([inspect.getsource(module)], {}, timeout=600, memory_mb=4096,
                       sandboxed=SANDBOXED, slot=7, processes=64, disk_mb=64)
    try:
        assert session.run_cells() is None and session.cell_errors == []
        wrong = [(label, f) for p, label, f in module.WRONG if p == problem]
        right = [(label, f) for p, label, f in module.RIGHT if p == problem]
        assert len(wrong) >= 5 and right
        for label, function in wrong:
            student, _ = session.lookup(function.__name__)
            outcomes = [c.outcome(student) for c in exercise.checks_of(problem, hidden=False)]
            assert not all(o["passed"] for o in outcomes), f"{label}: passes every visible check"
            assert all(o["blame"] != "check" for o in outcomes), f"{label}: {outcomes}"
        for label, function in right:
            student, _ = session.lookup(function.__name__)
            failed = [(c.name, o["message"]) for c in exercise.checks_of(problem)
                      for o in [c.outcome(student)] if not o["passed"]]
            assert failed == [], f"{label}: {failed}"
    finally:
        session.close()
