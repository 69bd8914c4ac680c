"""Build the student notebooks in ``exercises/`` from the solved ones in ``solutions/``.

``solutions/NN_name.ipynb`` is the single source of an exercise. In its code cells, each
block between ``### BEGIN SOLUTION`` and ``### END SOLUTION`` (nbgrader's markers) becomes

    # YOUR CODE HERE
    raise NotImplementedError()

at the indentation of the ``### BEGIN SOLUTION`` line; in markdown cells the block becomes
``YOUR ANSWER HERE``. Outputs and execution counts are cleared, and the notebook's metadata
records which exercise it is (``metadata.rlcourse.exercise``), which the grader reads.
Building is deterministic, so ``check`` can compare what is on disk with what build writes.
"""

import re
import sys
from pathlib import Path

import nbformat

BEGIN = "### BEGIN SOLUTION"
END = "### END SOLUTION"
EXERCISE_NAME = re.compile(r"^\d\d_[a-z0-9_]+$")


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
    blanks = 0
    for index, cell in enumerate(notebook.cells):
        where = f"{solution_path} cell {index}"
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
    return nbformat.writes(notebook) + "\n"


def solution_paths(solutions: Path):
    return sorted(solutions.glob("[0-9][0-9]_*.ipynb"))


def build_all(solutions: Path, out: Path):
    """Write ``out/NN_name.ipynb`` for every solution; return the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for path in solution_paths(solutions):
        text = build_notebook(path)
        target = out / path.name
        if not target.exists() or target.read_text(encoding="utf-8") != text:
            target.write_text(text, encoding="utf-8")
        written.append(target)
    return written


def check_all(solutions: Path, out: Path):
    """The ways `out` differs from what `build_all` would write (empty when current)."""
    problems, expected = [], set()
    for path in solution_paths(solutions):
        target = out / path.name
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
