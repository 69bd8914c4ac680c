"""The instructor's batch: folders, parallel jobs, results appended as they come, reruns,
the gradebook, feedback files, written answers, and output paths checked first."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

from rlcourse_machinery.grading import exercises, runner
from rlcourse_machinery.grading.runner import sandbox_status

pytestmark = pytest.mark.slow     # whole grading batches: not in the fast tier

SANDBOXED = sandbox_status()[0]
SANDBOX_FLAG = [] if SANDBOXED else ["--no-sandbox"]

ROOT = Path(__file__).resolve().parents[1]


def _solved_00():
    """The graded functions of the solved exercise 00 (its definitions, not its experiments)."""
    solved = nbformat.read(ROOT / "solutions" / "00_start_here.ipynb", as_version=4)
    return "\n\n".join(c.source for c in solved.cells if c.cell_type == "code"
                        and c.source.lstrip().startswith(("def ", "import ", "from ")))


RUN_EPISODE = _solved_00()
FULL = f"{exercises()['00_start_here'].max_score:g}"
BLANK = "def run_episode(env, policy, seed):\n    raise NotImplementedError()\n"


def write(path, *sources, answer=None):
    cells = [new_code_cell(s) for s in sources]
    if answer is not None:
        cell = new_markdown_cell(f"**Your answer (00.why):** {answer}")
        cell.metadata["rlcourse"] = {"answer": "00.why"}
        cells.append(cell)
    notebook = new_notebook(cells=cells)
    notebook.metadata["rlcourse"] = {"exercise": "00_start_here"}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    nbformat.write(notebook, path)
    return path


def grade(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "rlcourse_machinery.cli", "grade", *SANDBOX_FLAG,
                           *map(str, args)], capture_output=True, text=True, timeout=timeout)


def test_folders_jobs_results_gradebook_feedback_and_rerun(tmp_path):
    subs = tmp_path / "submissions"
    write(subs / "alice" / "00_start_here.ipynb", RUN_EPISODE, answer="the seed fixes it")
    write(subs / "bob" / "00_start_here.ipynb", BLANK)
    flat = tmp_path / "flat"
    write(flat / "carol_00_start_here.ipynb", RUN_EPISODE)
    out = tmp_path / "out"
    out.mkdir()
    result = grade(subs, flat, "--jobs", "2", "--csv", out / "grades.csv", "--jsonl",
                   out / "grades.jsonl", "--gradebook", out / "book.csv", "--feedback",
                   out / "feedback")
    assert result.returncode == 0, result.stderr
    rows = list(csv.DictReader(open(out / "grades.csv")))
    assert sorted((r["student"], r["score"]) for r in rows) == \
        [("alice", FULL), ("bob", "0"), ("carol", FULL)]
    reports = [json.loads(line) for line in open(out / "grades.jsonl")]
    alice = next(r for r in reports if r["student"] == "alice")
    assert alice["answers"] == {"00.why": "the seed fixes it"}
    book = list(csv.reader(open(out / "book.csv")))
    assert book[0] == ["student", "00_start_here", "total", "max_total"]
    assert book[1:] == [["alice", FULL, FULL, FULL], ["bob", "0", "0", FULL],
                        ["carol", FULL, FULL, FULL]]
    feedback = (out / "feedback" / "alice_00_start_here.md").read_text()
    assert f"Score: {FULL} / {FULL}" in feedback and "the seed fixes it" in feedback
    bob = (out / "feedback" / "bob_00_start_here.md").read_text()
    assert "Score: 0 /" in bob and "not implemented" in bob

    again = grade(subs, flat, "--csv", out / "grades.csv", "--gradebook", out / "book.csv")
    assert again.returncode == 0 and "skipping 3 notebook(s) already graded" in again.stderr
    assert len(list(csv.DictReader(open(out / "grades.csv")))) == 3
    assert list(csv.reader(open(out / "book.csv")))[1:] == book[1:]  # from the earlier rows

    write(subs / "bob" / "00_start_here.ipynb", RUN_EPISODE)          # bob resubmits
    third = grade(subs, "--csv", out / "grades.csv", "--gradebook", out / "book.csv")
    assert "skipping 1 notebook(s)" in third.stderr
    book = list(csv.reader(open(out / "book.csv")))
    assert ["bob", FULL, FULL, FULL] in book                              # the latest counts
    regrade = grade(flat, "--csv", out / "grades.csv", "--regrade")
    assert "skipping" not in regrade.stderr
    assert len(list(csv.DictReader(open(out / "grades.csv")))) == 5    # appended, not lost


def test_output_paths_are_checked_before_any_notebook_runs(tmp_path):
    path = write(tmp_path / "a_00_start_here.ipynb", "open('ran', 'w').write('x')\n" + BLANK)
    for args, message in [(["--csv", tmp_path], "is a folder"),
                          (["--csv", tmp_path / "missing" / "g.csv"], "does not exist"),
                          (["--gradebook", path], "overwrite a submission"),
                          (["--jsonl", tmp_path / "x.ipynb"], "notebook name")]:
        result = grade(path, *args, timeout=120)
        assert result.returncode == 2 and message in result.stderr, (args, result.stderr)
    assert not (tmp_path / "ran").exists()


def test_odd_file_names_are_graded_and_written(tmp_path):
    name = os.fsdecode(b"\xe9l\xe8ve_00_start_here.ipynb")  # Latin-1 bytes: not UTF-8
    path = write(tmp_path / name, RUN_EPISODE)
    result = grade(path, "--csv", tmp_path / "g.csv", "--json")
    assert result.returncode == 0, result.stderr
    [line] = result.stdout.strip().splitlines()
    report = json.loads(line)
    assert report["score"] == report["max_score"] and "\\xe9l\\xe8ve" in report["path"]
    assert "\\xe9l\\xe8ve" in (tmp_path / "g.csv").read_text()


def test_interrupting_the_batch_keeps_the_finished_grades(tmp_path):
    first = write(tmp_path / "a" / "00_start_here.ipynb", RUN_EPISODE)
    slow = write(tmp_path / "b" / "00_start_here.ipynb", "import time\ntime.sleep(120)")
    grades = tmp_path / "grades.csv"
    process = subprocess.Popen([sys.executable, "-m", "rlcourse_machinery.cli", "grade", *SANDBOX_FLAG,
                                str(first), str(slow), "--jobs", "1", "--csv", str(grades)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline:
        if grades.is_file() and len(grades.read_text().splitlines()) >= 2:
            break
        time.sleep(0.5)
    time.sleep(1)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    rows = list(csv.DictReader(open(grades)))
    assert [r["score"] for r in rows] == [FULL] and "interrupted" in stderr


def test_without_a_sandbox_grading_refuses_and_says_how_to_install_one(tmp_path):
    path = write(tmp_path / "a_00_start_here.ipynb", RUN_EPISODE)
    env = dict(os.environ, PATH=str(tmp_path))  # no bwrap on this PATH
    result = subprocess.run([sys.executable, "-m", "rlcourse_machinery.cli", "grade", str(path)],
                            capture_output=True, text=True, timeout=120, env=env)
    assert result.returncode == 2 and "bubblewrap" in result.stderr
    assert "apt-get install bubblewrap" in result.stderr and "--no-sandbox" in result.stderr
    unsafe = subprocess.run([sys.executable, "-m", "rlcourse_machinery.cli", "grade", str(path),
                             "--no-sandbox", "--json"], capture_output=True, text=True,
                            timeout=120, env=env)
    report = json.loads(unsafe.stdout.strip().splitlines()[-1])
    assert report["score"] == report["max_score"] and not report["sandboxed"]
    assert "not sandboxed" in report["sandbox_note"]


def test_each_notebook_is_loaded_only_when_its_turn_comes(tmp_path, monkeypatch):
    paths = [write(tmp_path / f"s{i}_00_start_here.ipynb", RUN_EPISODE) for i in range(3)]
    events = []
    load, run_cells = runner.load_submission, runner._Session.run_cells
    monkeypatch.setattr(runner, "load_submission",
                        lambda path: (events.append(("load", path.name)), load(path))[1])
    monkeypatch.setattr(runner._Session, "run_cells",
                        lambda self: (events.append(("run", None)), run_cells(self))[1])
    reports = runner.grade_many(paths, timeout=60, sandbox=SANDBOXED)
    assert [e[0] for e in events] == ["load", "run"] * 3
    assert all(r["score"] == r["max_score"] for r in reports)


@pytest.mark.parametrize("jobs", [2])
def test_parallel_grades_match_sequential(tmp_path, jobs):
    paths = [write(tmp_path / f"s{i}_00_start_here.ipynb", RUN_EPISODE if i % 2 else BLANK)
             for i in range(4)]
    order = []
    reports = runner.grade_many(paths, timeout=60, sandbox=SANDBOXED, jobs=jobs,
                                on_report=lambda i, r: order.append(i))
    full = reports[1]["max_score"]
    assert [r["score"] for r in reports] == [0, full, 0, full] and sorted(order) == [0, 1, 2, 3]
