"""The exercise builder: blanks, cleared outputs, metadata, and `check` catching staleness."""

import subprocess
import sys
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook, new_output

from rlcourse_machinery.exercises import (KERNELSPEC, MarkerError, build_all, build_notebook, check_all,
                                start, strip_solutions)

ROOT = Path(__file__).resolve().parents[1]


def test_shipped_exercises_are_up_to_date():
    result = subprocess.run([sys.executable, "-m", "rlcourse_machinery.cli", "exercises", "check"],
                            capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.returncode == 0, result.stderr


def test_strip_keeps_indentation_and_surrounding_code():
    source = ("def f(x):\n    \"\"\"Double x.\"\"\"\n    ### BEGIN SOLUTION\n    y = 2 * x\n"
              "    return y\n    ### END SOLUTION\n\nprint('after')")
    assert strip_solutions(source) == ("def f(x):\n    \"\"\"Double x.\"\"\"\n    # YOUR CODE HERE\n"
                                       "    raise NotImplementedError()\n\nprint('after')")
    assert strip_solutions("### BEGIN SOLUTION\nIt is 4.\n### END SOLUTION", markdown=True) == \
        "YOUR ANSWER HERE"


@pytest.mark.parametrize("source, message", [
    ("### BEGIN SOLUTION\nx = 1", "never closed"),
    ("x = 1\n### END SOLUTION", "without"),
    ("### BEGIN SOLUTION\n### BEGIN SOLUTION\n### END SOLUTION", "inside another"),
])
def test_unbalanced_markers_are_errors(source, message):
    with pytest.raises(MarkerError, match=message):
        strip_solutions(source, where="cell 3")


def _solution(tmp_path, name="07_demo.ipynb", cells=()):
    solutions = tmp_path / "solutions"
    solutions.mkdir(exist_ok=True)
    cell = new_code_cell("def f():\n    ### BEGIN SOLUTION\n    return 1\n    ### END SOLUTION",
                         execution_count=3, outputs=[new_output("stream", text="hi\n")])
    nb = new_notebook(cells=[new_markdown_cell("# Demo"), cell, *cells])
    nbformat.write(nb, solutions / name)
    return solutions


def test_build_clears_outputs_and_records_the_exercise(tmp_path):
    solutions = _solution(tmp_path)
    [written] = build_all(solutions, tmp_path / "exercises")
    assert written == tmp_path / "exercises" / "07_demo_exercise.ipynb"
    nb = nbformat.read(written, as_version=4)
    code = nb.cells[1]
    assert code.outputs == [] and code.execution_count is None
    assert "raise NotImplementedError()" in code.source and "return 1" not in code.source
    assert nb.metadata["rlcourse"]["exercise"] == "07_demo"
    assert nb.metadata["kernelspec"] == KERNELSPEC and nb.metadata["language_info"]["name"] == "python"
    assert build_notebook(solutions / "07_demo.ipynb") == written.read_text()  # deterministic


def test_check_reports_missing_stale_and_stray_files(tmp_path):
    solutions, out = _solution(tmp_path), tmp_path / "exercises"
    out.mkdir()
    assert any("missing" in p for p in check_all(solutions, out))
    build_all(solutions, out)
    assert check_all(solutions, out) == []
    built = out / "07_demo_exercise.ipynb"
    built.write_text(built.read_text().replace("Demo", "Edited"))
    assert any("differs" in p for p in check_all(solutions, out))
    build_all(solutions, out)
    (out / "99_orphan.ipynb").write_text("{}")
    assert any("no solution notebook" in p for p in check_all(solutions, out))


def test_solution_without_markers_or_bad_name_is_refused(tmp_path):
    solutions = tmp_path / "solutions"
    solutions.mkdir()
    nbformat.write(new_notebook(cells=[new_code_cell("x = 1")]), solutions / "08_plain.ipynb")
    with pytest.raises(MarkerError, match="nothing to ask"):
        build_notebook(solutions / "08_plain.ipynb")
    nbformat.write(new_notebook(cells=[new_code_cell("x = 1")]), solutions / "Bad Name.ipynb")
    with pytest.raises(MarkerError, match="NN_name"):
        build_notebook(solutions / "Bad Name.ipynb")


def test_build_removes_the_old_exercise_name_and_nothing_else(tmp_path):
    solutions, out = _solution(tmp_path), tmp_path / "exercises"
    [built] = build_all(solutions, out)
    built.rename(out / "07_demo.ipynb")  # the name before the _exercise suffix
    (out / "notes.txt").write_text("mine")
    build_all(solutions, out)
    assert sorted(p.name for p in out.iterdir()) == ["07_demo_exercise.ipynb", "notes.txt"]


def test_build_into_a_folder_of_lectures_deletes_no_lecture(tmp_path):
    """A lecture notebooks/07_demo.ipynb has the solution's name but is not generated:
    `build --out notebooks` writes the exercise beside it and keeps it."""
    solutions, lectures = _solution(tmp_path), tmp_path / "notebooks"
    lectures.mkdir()
    nbformat.write(new_notebook(cells=[new_markdown_cell("# The lecture")]),
                   lectures / "07_demo.ipynb")
    before = (lectures / "07_demo.ipynb").read_bytes()
    build_all(solutions, lectures)
    assert (lectures / "07_demo.ipynb").read_bytes() == before
    assert sorted(p.name for p in lectures.iterdir()) == ["07_demo.ipynb",
                                                           "07_demo_exercise.ipynb"]


def test_a_marker_error_writes_nothing(tmp_path):
    solutions, out = _solution(tmp_path), tmp_path / "exercises"
    nbformat.write(new_notebook(cells=[new_code_cell("### BEGIN SOLUTION\nx = 1")]),
                   solutions / "08_broken.ipynb")
    with pytest.raises(MarkerError, match="never closed"):
        build_all(solutions, out)
    assert not out.exists() or list(out.iterdir()) == []


ANSWER = ("**Your answer (07.why_explore):**\n\n### BEGIN SOLUTION\nA greedy agent never "
          "tries the arm it underestimates.\n### END SOLUTION")


def test_written_answer_is_blanked_and_tagged(tmp_path):
    solutions = _solution(tmp_path, cells=[new_markdown_cell(ANSWER)])
    [written] = build_all(solutions, tmp_path / "exercises")
    cells = nbformat.read(written, as_version=4).cells
    answer, plain = cells[2], cells[0]
    assert answer.source == "**Your answer (07.why_explore):**\n\nYOUR ANSWER HERE"
    assert answer.metadata["rlcourse"] == {"answer": "07.why_explore"}
    assert "rlcourse" not in plain.metadata and "rlcourse" not in cells[1].metadata


def test_markdown_that_merely_mentions_an_answer_is_not_tagged(tmp_path):
    text = "Write **Your answer (07.why_explore):** below."
    solutions = _solution(tmp_path, cells=[new_markdown_cell(text)])
    [written] = build_all(solutions, tmp_path / "exercises")
    cell = nbformat.read(written, as_version=4).cells[2]
    assert cell.source == text and "rlcourse" not in cell.metadata


@pytest.mark.parametrize("source, message", [
    ("**Your answer (08.why_explore):**\n### BEGIN SOLUTION\nx\n### END SOLUTION", "exercise 08"),
    ("**Your answer (07.Why):**\n### BEGIN SOLUTION\nx\n### END SOLUTION", "starts with"),
    ("**Your answer:**\n### BEGIN SOLUTION\nx\n### END SOLUTION", "starts with"),
    ("**Your answer (07.why_explore):**\nThe model answer, unmarked.", "no model answer"),
])
def test_malformed_written_answers_are_refused(tmp_path, source, message):
    solutions = _solution(tmp_path, cells=[new_markdown_cell(source)])
    with pytest.raises(MarkerError, match=message):
        build_notebook(solutions / "07_demo.ipynb")


def test_two_written_answers_with_one_id_are_refused(tmp_path):
    solutions = _solution(tmp_path, cells=[new_markdown_cell(ANSWER), new_markdown_cell(ANSWER)])
    with pytest.raises(MarkerError, match="second written answer"):
        build_notebook(solutions / "07_demo.ipynb")


def test_start_copies_once_and_never_overwrites(tmp_path):
    out, work = tmp_path / "exercises", tmp_path / "my-work"
    build_all(_solution(tmp_path), out)
    build_all(_solution(tmp_path, "08_more.ipynb"), out)
    copied, kept = start(out, work)
    assert [p.name for p in copied] == ["07_demo_exercise.ipynb", "08_more_exercise.ipynb"]
    assert kept == [] and (work / "07_demo_exercise.ipynb").read_text() == \
        (out / "07_demo_exercise.ipynb").read_text()
    (work / "07_demo_exercise.ipynb").write_text("the student's work")
    (work / "08_more_exercise.ipynb").unlink()
    copied, kept = start(out, work)
    assert [p.name for p in copied] == ["08_more_exercise.ipynb"]
    assert [p.name for p in kept] == ["07_demo_exercise.ipynb"]
    assert (work / "07_demo_exercise.ipynb").read_text() == "the student's work"
    assert sorted(p.name for p in work.iterdir()) == ["07_demo_exercise.ipynb",
                                                      "08_more_exercise.ipynb"]  # no temp files


def test_shipped_exercises_have_the_new_names_and_my_work_is_ignored():
    names = sorted(p.name for p in (ROOT / "exercises").glob("*.ipynb"))
    solutions = sorted(p.stem for p in (ROOT / "solutions").glob("[0-9][0-9]_*.ipynb"))
    assert names == [f"{stem}_exercise.ipynb" for stem in solutions]
    ignored = subprocess.run(["git", "check-ignore", "-q", "my-work/01_bandits_exercise.ipynb"],
                             cwd=ROOT)
    assert ignored.returncode == 0, "add my-work/ to .gitignore: it holds the students' work"


def test_the_readmes_points_are_each_exercises_maximum():
    import re

    from rlcourse_machinery.grading import exercises

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    stated = dict(re.findall(r"^\| (\d\d) \| (\d+) \| ", readme, re.MULTILINE))
    actual = {e.number: str(e.max_score) for e in exercises().values()}
    assert stated == actual
