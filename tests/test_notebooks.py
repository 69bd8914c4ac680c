"""Checks of the committed notebooks' form; nbval executes them and compares their outputs.

Figures are checked on the matplotlib objects, not on the source text: every lecture
notebook calls `rlcourse.plotting.check_figures()` before its first figure, which makes a
figure without a title or axis labels (or with a legend over data, a line cut off by the
y-limits, a band that does not say what it is) an error output, so nbval fails that cell.
"""

import re
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
LECTURES = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
SOLUTIONS = sorted((ROOT / "solutions").glob("[0-9][0-9]_*.ipynb"))
CHECK_CALL = re.compile(r"^\s*check_figures\(\)", re.MULTILINE)


def _code_cells(notebook):
    return [cell for cell in notebook.cells if cell.cell_type == "code" and cell.source.strip()]


def _draws(cell) -> bool:
    return any("image/png" in output.get("data", {}) for output in cell.outputs)


@pytest.mark.parametrize("path", LECTURES + SOLUTIONS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_notebook_is_committed_executed_and_clean(path):
    notebook = nbformat.read(path, as_version=4)
    first = notebook.cells[0]
    assert first.cell_type == "markdown" and first.source.startswith("# "), \
        "start with a title cell"
    code = _code_cells(notebook)
    assert all(cell.execution_count is not None for cell in code), \
        "store the outputs: python tools/execute_notebooks.py " + str(path.relative_to(ROOT))
    for cell in code:
        for output in cell.outputs:
            assert output.output_type != "error", \
                f"a stored output is an error ({output.get('ename')}: " \
                f"{output.get('evalue', '')[:300]}) in the cell: {cell.source[:80]}"
            if output.output_type == "stream" and output.name == "stderr" \
                    and "NBVAL_IGNORE_OUTPUT" not in cell.source:
                assert not re.search(r"Warning|Traceback", output.text), \
                    f"stderr noise in a stored output: {output.text[:200]}"
    assert any("assert " in cell.source for cell in code), "check the notebook's claims with asserts"


@pytest.mark.parametrize("path", LECTURES, ids=lambda p: p.name)
def test_lecture_checks_every_figure_it_shows(path):
    """check_figures() runs before the first figure, so nbval inspects every figure."""
    notebook = nbformat.read(path, as_version=4)
    for cell in _code_cells(notebook):
        if CHECK_CALL.search(cell.source):
            break
        assert not _draws(cell), (
            f"{path.name} shows a figure before `check_figures()` is called: add "
            "`from rlcourse.plotting import check_figures` and `check_figures()` to its "
            f"first code cell (the figure's cell: {cell.source[:80]!r})")
    else:
        pytest.fail(f"{path.name} never calls check_figures(): add `from rlcourse.plotting "
                    "import check_figures` and `check_figures()` to its first code cell")


@pytest.mark.parametrize("path", LECTURES, ids=lambda p: p.name)
def test_every_lecture_section_that_shows_results_asserts_them(path):
    """A section (## heading) whose code prints or draws something checks it with an assert."""
    notebook = nbformat.read(path, as_version=4)
    sections, current = [], None
    for cell in notebook.cells:
        if cell.cell_type == "markdown" and cell.source.lstrip().startswith("## "):
            current = {"title": cell.source.strip().splitlines()[0], "shows": False,
                       "asserts": False}
            sections.append(current)
        elif cell.cell_type == "code" and current is not None:
            current["shows"] |= any(o.output_type in ("stream", "display_data", "execute_result")
                                    for o in cell.outputs)
            current["asserts"] |= bool(re.search(r"^\s*assert\b|\bassert_\w+\(|np\.testing\.",
                                                 cell.source, re.MULTILINE))
    unchecked = [s["title"] for s in sections if s["shows"] and not s["asserts"]]
    assert not unchecked, f"{path.name}: sections that show results and assert nothing: " \
        f"{unchecked}"


def test_the_figure_check_turns_a_bad_figure_into_an_error_output():
    """The hook really inspects figures: in a kernel, an untitled figure is an error output,
    shown by plt.show() or at the end of the cell alike, and a good figure passes."""
    from nbclient import NotebookClient
    from nbformat.v4 import new_code_cell, new_notebook

    notebook = new_notebook(cells=[
        new_code_cell("import matplotlib.pyplot as plt\n"
                      "from rlcourse.plotting import check_figures\ncheck_figures()"),
        new_code_cell("fig, ax = plt.subplots()\nax.plot([0, 1], [0, 1])\n"
                      "ax.set(title='a line', xlabel='x (m)', ylabel='y (m)')"),
        new_code_cell("fig, ax = plt.subplots()\nax.plot([0, 1], [0, 1])\nplt.show()"),
        new_code_cell("fig, ax = plt.subplots()\nax.plot([0, 1], [0, 1])\n"
                      "ax.set(xlabel='x (m)', ylabel='y (m)')"),
    ])
    NotebookClient(notebook, timeout=120, kernel_name="python3", allow_errors=True).execute()
    errors = [[o for o in cell.outputs if o.output_type == "error"] for cell in notebook.cells]
    assert errors[0] == [] and errors[1] == []
    assert [e.ename for e in errors[2]] == ["FigureRulesError"]
    assert "no title" in errors[2][0].evalue and "no x-axis label" in errors[2][0].evalue
    assert [e.ename for e in errors[3]] == ["FigureRulesError"]
    assert "no title" in errors[3][0].evalue and "label" not in errors[3][0].evalue
