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

from rlcourse import validate
from rlcourse.errors import UsageError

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


class MarkerError(UsageError, ValueError):
    """A solution notebook the builder cannot use: unbalanced or nested markers, no marker,
    a bad name, a file that is not a notebook. The message names the file and the problem
    (the ``rlcourse`` command prints it on one line and exits with status 2)."""


def shown(path) -> str:
    """`path` as printable text: bytes of a name that are not UTF-8 appear as ``\\xff``
    (printing the raw name would itself fail with UnicodeEncodeError)."""
    return os.fsencode(path).decode("utf-8", "backslashreplace")


def _read(path: Path):
    """The notebook at `path`, or MarkerError saying why it is not one."""
    try:
        return nbformat.read(path, as_version=4)
    except UnicodeDecodeError as error:
        raise MarkerError(f"{shown(path)} is not UTF-8 text (byte {error.start}): save the "
                          "notebook again from JupyterLab, or restore it from git") from None
    except OSError as error:
        raise MarkerError(f"cannot read {shown(path)}: {error.strerror}") from None
    except Exception as error:  # nbformat's NotJSONError, a JSON error, a validation error
        first = str(error).strip().splitlines()[0][:200] if str(error).strip() else ""
        if type(error).__name__ == "NotJSONError" or isinstance(error, ValueError):
            raise MarkerError(f"{shown(path)} is not a notebook: its JSON is invalid ({first}):"
                              " fix the file, or restore it from git") from None
        raise MarkerError(f"{shown(path)} is not a notebook nbformat can read "
                          f"({type(error).__name__}: {first})") from None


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
        raise MarkerError(f"{shown(solution_path)}: name solution notebooks NN_name.ipynb "
                          "(two digits, then lower-case ASCII words joined by _)")
    notebook = _read(solution_path)
    blanks, answers = 0, set()
    for index, cell in enumerate(notebook.cells):
        where = f"{shown(solution_path)} cell {index}"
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
        raise MarkerError(f"{shown(solution_path)}: no {BEGIN} block, so there is nothing to "
                          f"ask: mark the solution of each blank with {BEGIN} ... {END}")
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


def _solutions_folder(solutions: Path):
    """The solution notebooks in `solutions`, or UsageError when there are none to build."""
    solutions = Path(solutions)
    if not solutions.is_dir():
        what = "is a file, not a folder" if solutions.exists() else "does not exist"
        raise UsageError(f"--solutions {shown(solutions)} {what}: give the folder of solution "
                         "notebooks (default: solutions/ in the course folder)")
    paths = solution_paths(solutions)
    if not paths:
        raise UsageError(f"--solutions {shown(solutions)} holds no solution notebook "
                         "NN_name.ipynb: give the folder of solution notebooks (default: "
                         "solutions/ in the course folder)")
    return paths


def _is_generated(path: Path, exercise_id: str) -> bool:
    """True when `path` is an exercise `build` wrote for `exercise_id` (never a lecture or a
    solution, which have the same NN_name.ipynb names)."""
    try:
        metadata = nbformat.reads(path.read_text(encoding="utf-8"), as_version=4).metadata
    except Exception:  # unreadable: not ours to remove
        return False
    return metadata.get("rlcourse", {}).get("exercise") == exercise_id \
        and "source" in metadata.get("rlcourse", {})


def _write_atomically(target: Path, text: str):
    """Write `text` to a hidden file beside `target`, then rename it into place: a crash or
    a full disk never leaves a half-written notebook, nor a temporary file."""
    partial = target.with_name(f".{target.name}.partial")
    try:
        partial.write_text(text, encoding="utf-8")
        os.replace(partial, target)
    finally:
        partial.unlink(missing_ok=True)


def build_all(solutions: Path, out: Path):
    """Write ``out/NN_name_exercise.ipynb`` for every solution; return the paths written.

    Every notebook is built before any is written, so an error leaves `out` as it was;
    `solutions` must hold solution notebooks and `out` must be a folder that can be
    written, other than `solutions` (UsageError otherwise). ``out/NN_name.ipynb`` (the
    name exercises had before they got the ``_exercise`` suffix) is removed when `build`
    wrote it, and only then (``--out notebooks`` must not delete the lectures).
    """
    paths = _solutions_folder(solutions)
    out = validate.output_folder("--out", out, fix="give the folder the exercise notebooks "
                                 "go to (default: exercises/ in the course folder)")
    if out.resolve() == Path(solutions).resolve():
        raise UsageError(f"--out {shown(out)} is the solutions folder: the exercises go to "
                         "a folder of their own (default: exercises/)")
    texts = {out / exercise_name(path): build_notebook(path) for path in paths}
    out.mkdir(parents=True, exist_ok=True)
    for target, text in texts.items():
        if not target.exists() or target.read_text(encoding="utf-8") != text:
            _write_atomically(target, text)
    for path in paths:
        old = out / path.name
        if old.is_file() and _is_generated(old, path.stem):
            old.unlink()
    return list(texts)


def check_all(solutions: Path, out: Path):
    """The ways `out` differs from what `build_all` would write (empty when current).

    UsageError when `solutions` holds no solution notebook or `out` is not a folder (one
    line naming the folder, not one per exercise).
    """
    paths = _solutions_folder(solutions)
    out = Path(out)
    if not out.is_dir():
        what = "is a file, not a folder" if out.exists() else "does not exist"
        raise UsageError(f"--out {shown(out)} {what}: run `rlcourse exercises build` to "
                         "write the exercises, or give --out the folder that holds them")
    problems, expected = [], set()
    for path in paths:
        target = out / exercise_name(path)
        expected.add(target.name)
        try:
            text = build_notebook(path)
        except MarkerError as error:
            problems.append(str(error))
            continue
        if not target.exists():
            problems.append(f"{shown(target)} is missing")
        elif target.read_text(encoding="utf-8", errors="replace") != text:
            problems.append(f"{shown(target)} differs from what {shown(path)} builds")
    for stray in sorted(out.glob("*.ipynb")):
        if stray.name not in expected:
            problems.append(f"{shown(stray)} has no solution notebook in {shown(solutions)}")
    return problems


def start(exercises: Path, work: Path):
    """Copy every exercise notebook into the student's `work` folder, never overwriting.

    Returns ``(copied, kept)``: the files written now, and the student's files already there
    (left exactly as they are). Each copy is written to a hidden temporary file first and
    then linked into place, so a crash never leaves a half-written notebook, and a file that
    appears meanwhile is not replaced.
    """
    work = validate.output_folder(WORK_FOLDER, work, fix=f"move the file away: your exercises "
                                  f"are copied into the folder {WORK_FOLDER}/")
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
