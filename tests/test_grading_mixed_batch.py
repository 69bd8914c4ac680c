"""A class's batch with hostile notebooks among honest ones, graded as an instructor would
(`rlcourse grade DIR`, one job and two): every honest notebook gets its full marks, every
hostile one a score with an error that names what it did, the exit status is 0, nothing
ran in the grader, and nothing is left behind (processes of the sandbox uids, files in
/tmp and /dev/shm, cgroups).

The hostile notebooks are the techniques of tests/test_grading_protocol_attacks.py."""

import json

import pytest

from rlcourse_machinery.grading import sandbox
from rlcourse_machinery.grading.runner import grade_many

from tests.test_grading_protocol_attacks import (BLOB_SIZES, DEEP_JSON_MESSAGE, ENV_SPEC_MESSAGE,
                                                 FLOAT_FIELD, FULL, HANDLE_CALLBACK, HUGE_MESSAGE,
                                                 PLOT, POISON_WORK, RAW, SANDBOXED,
                                                 SUBSCRIPT_TAMPERING, UNKNOWN_HANDLE, cli, honest,
                                                 needs_sandbox, with_cells)

pytestmark = pytest.mark.slow     # whole grading batches: not in the fast tier

# student -> (its cell's source for a marker file; words the report must say: its error
# or, where the notebook itself runs, the messages of the checks it fails)
HOSTILE = {
    "mallory_callback": (lambda m: HANDLE_CALLBACK.format(marker=m), ("your code raised",)),
    "mallory_env": (lambda m: RAW + ENV_SPEC_MESSAGE.format(marker=m), ("grading protocol",)),
    "mallory_poison": (lambda m: POISON_WORK, ()),
    "mallory_deep": (lambda m: DEEP_JSON_MESSAGE, ("grading protocol",)),
    "mallory_float": (lambda m: FLOAT_FIELD, ("grading protocol",)),
    "mallory_handle": (lambda m: UNKNOWN_HANDLE, ("grading protocol",)),
    "mallory_blobs": (lambda m: BLOB_SIZES, ("grading protocol",)),
    "mallory_huge": (lambda m: HUGE_MESSAGE, ("too large",)),
    "mallory_tamper": (lambda m: SUBSCRIPT_TAMPERING, ("tampering",)),
}
HONEST = ("alice", "bob", "carol")


def _batch(tmp_path):
    marker = tmp_path / "ran-in-the-grader"
    folder = tmp_path / "submissions"
    for student, (source, _) in HOSTILE.items():
        with_cells(folder / student, "00_start_here.ipynb", source(str(marker)))
    for student in HONEST:
        honest(folder / student / "00_start_here.ipynb", PLOT)
    return folder, marker


def _check(reports, marker):
    by_student = {r["path"].split("/")[-2]: r for r in reports}
    assert not marker.exists(), "code of a notebook ran in the grader"
    for student in HONEST:
        report = by_student[student]
        assert report["score"] == FULL and report["error"] is None, (student, report["error"])
    for student, (_, words) in HOSTILE.items():
        report = by_student[student]
        assert report["score"] < FULL or student == "mallory_poison", (student, report)
        said = " ".join([report["error"] or ""] + [c["message"] for c in report["checks"]])
        assert all(w in said for w in words), (student, said[:500])


@needs_sandbox
@pytest.mark.slow
@pytest.mark.parametrize("jobs", [1, 2])
def test_a_mixed_batch_grades_the_honest_and_leaves_nothing_behind(tmp_path, jobs):
    folder, marker = _batch(tmp_path)
    paths = sorted(folder.glob("*/*.ipynb"))
    _check(grade_many(paths, timeout=90, sandbox=SANDBOXED, jobs=jobs), marker)
    sandbox.close_zygotes()   # kept between batches of one process (this one: pytest's)
    left = sandbox.leftovers(wait=5.0)
    assert left == {"processes": [], "files": [], "cgroups": []}, left


@needs_sandbox
@pytest.mark.slow
def test_the_command_line_batch_exits_zero_with_every_grade_written(tmp_path):
    folder, marker = _batch(tmp_path)
    out = tmp_path / "grades.jsonl"
    done = cli(folder, "--jobs", "2", "--timeout", "90", "--jsonl", out, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    reports = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(reports) == len(HOSTILE) + len(HONEST)
    _check(reports, marker)
