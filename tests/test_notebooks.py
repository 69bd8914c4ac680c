"""Checks of the committed notebooks' form; nbval executes the lectures and compares outputs.

Figures are checked on the matplotlib objects, not on the source text. Three tests make
that hold for every figure a lecture shows:

- every lecture calls `rlcourse.plotting.check_figures()` at the top level of a cell that
  nbval runs, before its first figure, and no cell that shows a figure is one nbval skips or
  expects to raise (`test_lecture_checks_every_figure_it_shows`);
- after that call a figure that breaks a rule is an error output, which fails the cell under
  nbval, even with NBVAL_IGNORE_OUTPUT: shown on a crafted notebook run by nbval
  (`test_nbval_fails_exactly_the_cells_that_show_a_figure_breaking_the_rules`);
- the rules themselves, figure by figure: tests/test_plotting.py (`figure_problems`).

Solutions are not executed by nbval (pyproject.toml's testpaths): tests/test_grading.py runs
each one, once, in the grader. They do not call check_figures(), so their figures are not
checked by these rules.
"""

import re
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
LECTURES = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
SOLUTIONS = sorted((ROOT / "solutions").glob("[0-9][0-9]_*.ipynb"))
CHECK_CALL = re.compile(r"^check_figures\(\)", re.MULTILINE)   # top level, not under an if
IMAGES = ("image/png", "image/svg+xml", "image/jpeg", "application/pdf")
# what makes nbval skip a cell or accept its error (nbval.plugin's comment markers and tags)
UNCHECKED_MARKERS = ("NBVAL_SKIP", "NBVAL_RAISES_EXCEPTION")
UNCHECKED_TAGS = ("nbval-skip", "nbval-raises-exception", "raises-exception")


def _code_cells(notebook):
    return [cell for cell in notebook.cells if cell.cell_type == "code" and cell.source.strip()]


def _draws(cell) -> bool:
    return any(mime in output.get("data", {}) for output in cell.outputs for mime in IMAGES)


def _unchecked_by_nbval(cell) -> list:
    """nbval's markers on `cell` that would let a broken figure pass: skipped, or its error
    expected."""
    comments = [line.strip().lstrip("#").strip() for line in cell.source.splitlines()
                if line.strip().startswith("#")]
    return ([m for m in UNCHECKED_MARKERS if m in comments]
            + [t for t in cell.metadata.get("tags", []) if t in UNCHECKED_TAGS])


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
    if path.parent.name == "notebooks":      # a figure's claim is checked beside it
        for i, cell in enumerate(code):
            near = code[max(i - 1, 0):i + 2]
            assert not _draws(cell) or any("assert " in c.source for c in near), \
                f"a figure without an assert in its cell or the next to it: {cell.source[:80]}"


@pytest.mark.parametrize("path", LECTURES, ids=lambda p: p.name)
def test_lecture_checks_every_figure_it_shows(path):
    """check_figures() runs before the first figure, in a cell nbval runs, and nbval runs
    every cell that shows a figure and fails it on an error, so it inspects every figure."""
    problems = lecture_figure_problems(nbformat.read(path, as_version=4))
    assert not problems, f"{path.name}: " + "; ".join(problems)


def lecture_figure_problems(notebook) -> list:
    """Why some figure of `notebook` would escape check_figures() under nbval; [] if none."""
    installed, problems = False, []
    for number, cell in enumerate(notebook.cells, 1):
        if cell.cell_type != "code" or not cell.source.strip():
            continue
        if not installed and CHECK_CALL.search(cell.source):
            installed = True
            if _unchecked_by_nbval(cell):
                problems.append(f"cell {number} calls check_figures() but nbval does not run "
                                f"it normally ({', '.join(_unchecked_by_nbval(cell))})")
                installed = False
        if _draws(cell):
            if not installed:
                problems.append(f"cell {number} shows a figure before `check_figures()` is "
                                "called: add `from rlcourse.plotting import check_figures` and "
                                f"`check_figures()` to the first code cell ({cell.source[:60]!r})")
            if _unchecked_by_nbval(cell):
                problems.append(f"cell {number} shows a figure that nbval does not check "
                                f"({', '.join(_unchecked_by_nbval(cell))}): "
                                f"{cell.source[:60]!r}")
    if not installed and not problems:
        problems.append("never calls check_figures(): add `from rlcourse.plotting import "
                        "check_figures` and `check_figures()` to its first code cell")
    return problems


def test_a_figure_that_would_escape_the_check_is_found():
    """lecture_figure_problems can fail: each way a figure escapes nbval's check is named."""
    from nbformat.v4 import new_code_cell, new_notebook, new_output

    def drawing(source, tags=()):
        cell = new_code_cell(source, metadata={"tags": list(tags)} if tags else {})
        cell.outputs = [new_output("display_data", data={"image/png": "iVBORw0KGgo="})]
        return cell

    install = new_code_cell("from rlcourse.plotting import check_figures\ncheck_figures()")
    assert lecture_figure_problems(new_notebook(cells=[install, drawing("plt.show()")])) == []
    cases = {
        "before": [drawing("plt.show()"), install],
        "never": [new_code_cell("x = 1"), drawing("plt.show()")],
        "under an if": [new_code_cell("if False:\n    check_figures()"), drawing("plt.show()")],
        "skipped install": [new_code_cell("# NBVAL_SKIP\ncheck_figures()"), drawing("plt.show()")],
        "skipped figure": [install, drawing("# NBVAL_SKIP\nplt.show()")],
        "expected error": [install, drawing("# NBVAL_RAISES_EXCEPTION\nplt.show()")],
        "tagged": [install, drawing("plt.show()", tags=["raises-exception"])],
    }
    found = {name: lecture_figure_problems(new_notebook(cells=cells))
             for name, cells in cases.items()}
    assert all(found.values()), found
    assert "before `check_figures()`" in found["before"][0]
    assert "before `check_figures()`" in found["never"][0]
    assert "before `check_figures()`" in found["under an if"][0]
    assert "NBVAL_SKIP" in found["skipped install"][0]
    assert "NBVAL_SKIP" in found["skipped figure"][0]
    assert "NBVAL_RAISES_EXCEPTION" in found["expected error"][0]
    assert "raises-exception" in found["tagged"][0]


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


EXERCISES = sorted((ROOT / "exercises").glob("**/*.ipynb"))
CODE_LINE = re.compile(r"^(assert |import |from \w+ import |print\()")


def markdown_code_lines(notebook) -> list:
    """Lines of markdown cells, outside code fences, that read as Python statements: a
    check written there is shown as text and never runs."""
    found = []
    for index, cell in enumerate(notebook.cells):
        if cell.cell_type != "markdown":
            continue
        fenced = False
        for line in cell.source.splitlines():
            if line.lstrip().startswith("```"):
                fenced = not fenced
            elif not fenced and CODE_LINE.match(line):
                found.append((index, line.strip()))
    return found


@pytest.mark.parametrize("path", LECTURES + SOLUTIONS + EXERCISES,
                         ids=lambda p: f"{p.parent.name}/{p.name}")
def test_no_check_is_left_in_a_markdown_cell(path):
    assert markdown_code_lines(nbformat.read(path, as_version=4)) == []


def test_a_check_in_a_markdown_cell_is_found():
    notebook = nbformat.v4.new_notebook(cells=[
        nbformat.v4.new_markdown_cell("The rate is low.\nassert rate < 0.05"),
        nbformat.v4.new_markdown_cell("Run:\n```\nprint(rate)\n```\nprint is a function."),
        nbformat.v4.new_code_cell("assert True")])
    assert markdown_code_lines(notebook) == [(0, "assert rate < 0.05")]


GOOD = ("fig, ax = plt.subplots()\nax.plot([0, 1], [0, 1])\n"
        "ax.set(title='a line', xlabel='x (m)', ylabel='y (m)')")


@pytest.mark.slow
def test_nbval_fails_exactly_the_cells_that_show_a_figure_breaking_the_rules(tmp_path):
    """The figure rules reach the suite: nbval, run as the suite runs it, fails each cell that
    shows an untitled, unlabelled or half-empty figure, by plt.show(), at the end of a cell, or
    under NBVAL_IGNORE_OUTPUT (which hides outputs, not errors), and passes good figures before
    and after. (--nbval-lax: the crafted notebook has no stored outputs to compare; nbval
    raises on an error output in both modes, before any comparison.)"""
    import subprocess
    import sys
    import xml.etree.ElementTree as ET

    from nbformat.v4 import new_code_cell, new_notebook

    cells = {
        "install": "import matplotlib.pyplot as plt\n"
                   "from rlcourse.plotting import check_figures\ncheck_figures()",
        "good, end of cell": GOOD,
        "good, plt.show()": GOOD + "\nplt.show()",
        "no title or labels, plt.show()": "fig, ax = plt.subplots()\nax.plot([0, 1], [0, 1])\n"
                                          "plt.show()",
        "no title, output ignored": "# NBVAL_IGNORE_OUTPUT\nfig, ax = plt.subplots()\n"
                                    "ax.plot([0, 1], [0, 1])\nax.set(xlabel='x (m)', "
                                    "ylabel='y (m)')",
        "an empty second axis": "fig, (ax, spare) = plt.subplots(1, 2)\nax.plot([0, 1], [0, 1])\n"
                                "ax.set(title='a line', xlabel='x (m)', ylabel='y (m)')",
        "good again": GOOD,
    }
    nbformat.write(new_notebook(cells=[new_code_cell(c) for c in cells.values()]),
                   tmp_path / "figures.ipynb")
    (tmp_path / "pytest.ini").write_text("[pytest]\n")
    subprocess.run([sys.executable, "-m", "pytest", "-c", str(tmp_path / "pytest.ini"),
                    "--nbval-lax", "--nbval-current-env", "-p", "no:cacheprovider",
                    f"--junitxml={tmp_path / 'result.xml'}", "figures.ipynb"],
                   cwd=tmp_path, capture_output=True, text=True, timeout=600)
    cases = ET.parse(tmp_path / "result.xml").getroot().iter("testcase")
    failures = [(case.find("failure").text or "") if case.find("failure") is not None else None
                for case in cases]
    assert len(failures) == len(cells), failures
    result = dict(zip(cells, failures))
    assert [name for name, failure in result.items() if failure is not None] == [
        "no title or labels, plt.show()", "no title, output ignored", "an empty second axis"]
    assert all("FigureRulesError" in f for f in result.values() if f is not None)
    shown = result["no title or labels, plt.show()"]
    assert "no title" in shown and "no x-axis label" in shown and "no y-axis label" in shown
    ignored = result["no title, output ignored"]
    assert "no title" in ignored and "axis label" not in ignored
    assert "axis 2: an empty axis" in result["an empty second axis"]
