"""The lectures are a self-contained textbook: they speak to a student who has only the
course, and each lets the student explore one experiment with a control.

- No text refers to documents the student never sees, and none is development talk
  (machines, runs, benchmark targets, the test suite, how outputs are stored).
- Lectures import the library `rlcourse`, never the course machinery.
- Every lecture has an exploration: a code cell tagged ``exploration`` that calls
  `explore(...)` and needs nothing from the notebook but its first code cell (the imports),
  so that tests/test_browser.py can run the explorations of every unit on their own.
"""

import re
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
LECTURES = sorted((ROOT / "notebooks").glob("*.ipynb"))

#: what a lecture must not say, with why
FORBIDDEN = {
    r"\bsheets?\b": "a document the student never sees",
    r"\bquestions? \d": "a numbered question of a document the student never sees",
    r"\bconversation\b": "a document the student never sees",
    r"\bstudent report\b|\bthe report\b": "a document the student never sees",
    r"source documents?": "a document the student never sees",
    r"\bnbval\b|NBVAL_": "how the test suite runs the notebook",
    r"\btest suite\b|\bthe course's tests\b|\bsee the tests\b|\btests/": "the test suite",
    r"rlcourse bench\b|\bbenchmark": "benchmark commands and their targets",
    r"--publish\b|\bshipped\b|\bpublished run\b": "how results are made and stored",
    r"\btarget: ": "a benchmark target",
    r"(?<!slot )\bmachines?\b(?! learning)": "machines the course was developed on",
    r"\bAVX|AuthenticAMD|GenuineIntel": "machines the course was developed on",
    r"\brun(?:'s)? folder\b|\brun folders\b": "run folders",
    r"\bworking session\b": "development history",
    r"rlcourse_machinery": "lectures import the library only",
}
PATTERNS = {re.compile(p, re.IGNORECASE): why for p, why in FORBIDDEN.items()}
DIRECTIVE = re.compile(r"^\s*# NBVAL_[A-Z_]+\s*$")       # nbval's own markers, kept as they are


def text_problems(notebook) -> list:
    """(cell number, the phrase, why) for each forbidden phrase in `notebook`'s cells."""
    found = []
    for number, cell in enumerate(notebook.cells, 1):
        for line in cell.source.splitlines():
            if cell.cell_type == "code" and DIRECTIVE.match(line):
                continue
            for pattern, why in PATTERNS.items():
                found += [(number, match.group(0), why) for match in pattern.finditer(line)]
    return found


def explorations(notebook) -> list:
    """The code cells tagged ``exploration``."""
    return [cell for cell in notebook.cells if cell.cell_type == "code"
            and "exploration" in cell.metadata.get("tags", [])]


@pytest.mark.parametrize("path", LECTURES, ids=lambda p: p.name)
def test_a_lecture_speaks_only_of_the_course(path):
    problems = text_problems(nbformat.read(path, as_version=4))
    assert not problems, f"{path.name}: " + "; ".join(
        f"cell {n}: {phrase!r} ({why})" for n, phrase, why in problems)


@pytest.mark.parametrize("path", LECTURES, ids=lambda p: p.name)
def test_a_lecture_has_an_exploration(path):
    cells = explorations(nbformat.read(path, as_version=4))
    assert cells, f"{path.name}: no code cell tagged 'exploration' (see rlcourse.plotting." \
        "interactive: explore(draw, question, control=...))"
    for cell in cells:
        assert "explore(" in cell.source, \
            f"{path.name}: a cell tagged 'exploration' calls no explore(...): {cell.source[:80]!r}"


def test_the_phrase_check_finds_what_it_forbids():
    """Wrong texts a lecture could contain, each found; the right ones pass."""
    from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

    wrong = ["As the sheet asks in Question 3, ...", "The student report says 0.8.",
             "In the conversation, alpha was 0.1.", "target: 0.1 s on this machine",
             "Run `rlcourse bench cliff` to time it.", "python -m rlcourse train x --publish",
             "The shipped policy succeeds.", "nbval compares these outputs.",
             "# NBVAL_IGNORE_OUTPUT: timings differ", "the run folder was gone",
             "from rlcourse_machinery.bench import frozenlake", "see the tests",
             "recorded on AVX2, AuthenticAMD"]
    for text in wrong:
        cell = new_code_cell(text) if text.startswith(("#", "from")) else new_markdown_cell(text)
        assert text_problems(new_notebook(cells=[cell])), text
    right = [new_markdown_cell("Machine learning needs data; the question is which."),
             new_markdown_cell("A slot machine is a one-armed bandit; a puck sitting still."),
             new_code_cell("# NBVAL_IGNORE_OUTPUT\nprint(seconds)"),
             new_markdown_cell("The robot arm's policy reaches the goal in 74 of 100 episodes.")]
    assert text_problems(new_notebook(cells=right)) == []


def test_the_fetchslide_lecture_is_cut_to_what_teaches():
    path = ROOT / "notebooks" / "11_fetchslide_policy_gradient.ipynb"
    notebook = nbformat.read(path, as_version=4)
    words = sum(len(cell.source.split()) for cell in notebook.cells
                if cell.cell_type == "markdown")
    assert path.stat().st_size <= 600_000, f"{path.name}: {path.stat().st_size} bytes"
    assert words <= 2500, f"{path.name}: {words} words of prose"


#: the phrases of FORBIDDEN that name documents the student never sees
DOCUMENTS = {p: why for p, why in FORBIDDEN.items() if why == "a document the student never sees"
             or "numbered question" in why}


def test_the_library_source_speaks_only_of_the_course():
    """The lectures show library source (inspect.getsource): its docstrings and comments
    follow the same rule."""
    patterns = [re.compile(p, re.IGNORECASE) for p in DOCUMENTS]
    found = []
    for path in sorted((ROOT / "rlcourse").rglob("*.py")):
        for number, line in enumerate(path.read_text().splitlines(), 1):
            found += [f"{path.relative_to(ROOT)}:{number}: {m.group(0)!r}"
                      for pattern in patterns for m in pattern.finditer(line)]
    assert not found, "\n".join(found)
