"""Build the student notebooks in ``exercises/`` from the solved ones in ``solutions/``.

``solutions/NN_name.ipynb`` is the single source of an exercise; ``build`` writes
``exercises/NN_name_exercise.ipynb`` (a different name from the lecture
``notebooks/NN_name.ipynb``, so the two tabs differ in JupyterLab). In its code cells, each
block between ``### BEGIN SOLUTION`` and ``### END SOLUTION`` (nbgrader's markers) becomes

    # YOUR CODE HERE
    raise NotImplementedError()

at the indentation of the ``### BEGIN SOLUTION`` line; in markdown cells the block becomes
``YOUR ANSWER HERE``. A written answer is a markdown cell whose source starts with
``**Your answer (NN.name):**`` followed by the model answer between the markers: its answer
is blanked the same way and the cell is tagged ``{"rlcourse": {"answer": "NN.name"}}``, which
the grader reads to copy the student's text into the report (it earns no points).

Outputs and execution counts are cleared, the notebook's metadata records which exercise it
is (``metadata.rlcourse.exercise``), which the grader reads, and it keeps the course's
``kernelspec`` and ``language_info``. Building is deterministic, so ``check`` can compare
what is on disk with what build writes. A student's own copy lives in
``my-work/NN_name_exercise.ipynb`` (git-ignored): `start` copies the exercises there and never
overwrites a file.
"""

import os
import re
import shutil
import sys
from pathlib import Path

import nbformat

BEGIN = "### BEGIN SOLUTION"
END = "### END SOLUTION"
EXERCISE_NAME = re.compile(r"^\d\d_[a-z0-9_]+$")
SUFFIX = "_exercise"
ANSWER = re.compile(r"\*\*Your answer \((?P<problem>(?P<number>\d\d)\.[a-z0-9_]+)\):\*\*")
WORK_FOLDER = "my-work"


# The notebook metadata JupyterLab writes when it opens a notebook with the course's kernel.
# Every notebook in notebooks/, solutions/ and exercises/ carries it (tools/execute_notebooks.py
# writes it, `build` copies it), so opening a notebook does not mark it modified.
KERNELSPEC = {"display_name": "Python 3 (ipykernel)", "language": "python", "name": "python3"}


def language_info() -> dict:
    """ipykernel's ``language_info`` for this Python (what its kernel_info reply says)."""
    return {"codemirror_mode": {"name": "ipython", "version": sys.version_info[0]},
            "file_extension": ".py", "mimetype": "text/x-python", "name": "python",
            "nbconvert_exporter": "python", "pygments_lexer": f"ipython{sys.version_info[0]}",
            "version": sys.version.split()[0]}


def set_kernel_metadata(notebook) -> None:
    """Give `notebook` (an nbformat node) the course's kernelspec and language_info."""
    notebook.metadata["kernelspec"] = dict(KERNELSPEC)
    notebook.metadata["language_info"] = language_info()


class MarkerError(ValueError):
    """Unbalanced or nested solution markers in a solution notebook."""


def strip_solutions(source: str, markdown: bool = False, where: str = "") -> str:
    """Replace every marked solution block in one cell's source with a blank."""
    lines, out, inside = source.split("\n"), [], False
    for number, line in enumerate(lines, 1):
        stripped = line.strip()
        if stripped.startswith(BEGIN):
            if inside:
                raise MarkerError(f"{where} line {number}: {BEGIN} inside another solution block")
            inside = True
            indent = line[: len(line) - len(line.lstrip())]
            if markdown:
                out.append(f"{indent}YOUR ANSWER HERE")
            else:
                out += [f"{indent}# YOUR CODE HERE", f"{indent}raise NotImplementedError()"]
        elif stripped.startswith(END):
            if not inside:
                raise MarkerError(f"{where} line {number}: {END} without {BEGIN}")
            inside = False
        elif not inside:
            out.append(line)
    if inside:
        raise MarkerError(f"{where}: {BEGIN} is never closed by {END}")
    return "\n".join(out)


def build_notebook(solution_path: Path) -> str:
    """The exercise notebook for `solution_path`, as the text `build` writes."""
    exercise_id = solution_path.stem
    if not EXERCISE_NAME.match(exercise_id):
        raise MarkerError(f"{solution_path}: name solution notebooks NN_name.ipynb "
                          "(two digits, then lower-case words joined by _)")
    notebook = nbformat.read(solution_path, as_version=4)
    blanks, answers = 0, set()
    for index, cell in enumerate(notebook.cells):
        where = f"{solution_path} cell {index}"
        problem = _written_answer(cell, exercise_id, where)
        if problem is not None:
            if problem in answers:
                raise MarkerError(f"{where}: a second written answer for {problem}: give each "
                                  "question its own NN.name")
            answers.add(problem)
            cell.metadata["rlcourse"] = {"answer": problem}
        if BEGIN in cell.source:
            blanks += cell.source.count(BEGIN)
            cell.source = strip_solutions(cell.source, cell.cell_type == "markdown", where)
        if cell.cell_type == "code":
            cell.outputs = []
            cell.execution_count = None
        cell.metadata.pop("execution", None)
    if blanks == 0:
        raise MarkerError(f"{solution_path}: no {BEGIN} block, so there is nothing to ask")
    notebook.metadata["rlcourse"] = {"exercise": exercise_id,
                                     "source": f"solutions/{solution_path.name}"}
    notebook.metadata["kernelspec"] = dict(KERNELSPEC)
    notebook.metadata.setdefault("language_info", language_info())
    return nbformat.writes(notebook) + "\n"


def _written_answer(cell, exercise_id, where):
    """The problem id of a written-answer cell (``**Your answer (NN.name):**``), else None."""
    if cell.cell_type != "markdown":
        return None
    source = cell.source.lstrip()
    if not source.startswith("**Your answer"):
        return None
    match = ANSWER.match(source)
    if match is None:
        raise MarkerError(f"{where}: a written answer starts with **Your answer (NN.name):** "
                          f"(e.g. **Your answer ({exercise_id[:2]}.why_explore):**), "
                          f"got {source.splitlines()[0]!r}")
    if match["number"] != exercise_id[:2]:
        raise MarkerError(f"{where}: written answer {match['problem']} belongs to exercise "
                          f"{match['number']}, not {exercise_id}: number it {exercise_id[:2]}.")
    rest = source[match.end():]
    if BEGIN not in rest:
        raise MarkerError(f"{where}: written answer {match['problem']} has no model answer: "
                          f"put it between {BEGIN} and {END} after the heading")
    return match["problem"]


def exercise_name(solution_path: Path) -> str:
    """``solutions/01_bandits.ipynb`` -> ``01_bandits_exercise.ipynb``."""
    return f"{solution_path.stem}{SUFFIX}.ipynb"


def solution_paths(solutions: Path):
    return sorted(solutions.glob("[0-9][0-9]_*.ipynb"))


def build_all(solutions: Path, out: Path):
    """Write ``out/NN_name_exercise.ipynb`` for every solution; return the paths written.

    Every notebook is built before any is written, so a marker error leaves `out` as it was.
    ``out/NN_name.ipynb`` (the name exercises had before they got the ``_exercise`` suffix)
    is removed: it is generated, and keeping it would show two copies of the exercise.
    """
    texts = {out / exercise_name(path): build_notebook(path) for path in solution_paths(solutions)}
    out.mkdir(parents=True, exist_ok=True)
    for target, text in texts.items():
        if not target.exists() or target.read_text(encoding="utf-8") != text:
            target.write_text(text, encoding="utf-8")
    for path in solution_paths(solutions):
        (out / path.name).unlink(missing_ok=True)
    return list(texts)


def check_all(solutions: Path, out: Path):
    """The ways `out` differs from what `build_all` would write (empty when current)."""
    problems, expected = [], set()
    for path in solution_paths(solutions):
        target = out / exercise_name(path)
        expected.add(target.name)
        try:
            text = build_notebook(path)
        except MarkerError as error:
            problems.append(str(error))
            continue
        if not target.exists():
            problems.append(f"{target} is missing")
        elif target.read_text(encoding="utf-8") != text:
            problems.append(f"{target} differs from what {path} builds")
    if out.is_dir():
        for stray in sorted(out.glob("*.ipynb")):
            if stray.name not in expected:
                problems.append(f"{stray} has no solution notebook in {solutions}")
    return problems


def start(exercises: Path, work: Path):
    """Copy every exercise notebook into the student's `work` folder, never overwriting.

    Returns ``(copied, kept)``: the files written now, and the student's files already there
    (left exactly as they are). Each copy is written to a hidden temporary file first and
    then linked into place, so a crash never leaves a half-written notebook, and a file that
    appears meanwhile is not replaced.
    """
    work.mkdir(parents=True, exist_ok=True)
    copied, kept = [], []
    for source in sorted(exercises.glob(f"[0-9][0-9]_*{SUFFIX}.ipynb")):
        target = work / source.name
        if target.exists():
            kept.append(target)
            continue
        partial = work / f".{source.name}.partial"
        shutil.copyfile(source, partial)
        try:
            os.link(partial, target)  # fails if target exists: never replaces
        except FileExistsError:
            kept.append(target)
        except OSError:  # a file system without hard links
            try:
                with open(target, "xb") as file:
                    file.write(partial.read_bytes())
            except FileExistsError:
                kept.append(target)
            else:
                copied.append(target)
        else:
            copied.append(target)
        finally:
            partial.unlink(missing_ok=True)
    return copied, kept
