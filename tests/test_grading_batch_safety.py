"""The batch side of the grader under hostile or broken input: one notebook never stops the
batch, only regular files are read (bounded), the grader's own analysis of a notebook's
source is bounded, the library's implementation is found whatever route reaches it, and
what the instructor opens (terminal, CSV, JSON lines, feedback) cannot be forged or run.

Most tests work at the unit level (files made here, report dictionaries, cell sources,
`grade_many` with a monkeypatched `grade_notebook`), so they need no sandbox and no
student process.
"""

import argparse
import csv
import json
import os
import signal
import sys
import time
from pathlib import Path

import nbformat
import pytest

from rlcourse.errors import UsageError
from rlcourse_machinery.grading import analysis, batch, exercises, runner
from rlcourse_machinery.grading import report as reporting

from tests.test_grading_batch import write  # a notebook of exercise 00 from cell sources

pytestmark = pytest.mark.slow     # notebooks graded in the sandbox: not in the fast tier

ROOT = Path(__file__).resolve().parents[1]
GRADER_FAILURE = "the grader could not grade this notebook: "
BLANK = "def run_episode(env, policy, seed):\n    raise NotImplementedError()\n"
LIBRARY_00 = {"00.run_episode": ["rlcourse.tabular.run_episode"]}


class Blocked(Exception):
    """Raised in a test whose code under test blocked."""


@pytest.fixture
def deadline():
    """Fail a test whose code under test blocks (a FIFO, a hung worker) instead of hanging."""
    def expire(signum, frame):
        raise Blocked("the grader blocked")  # not an OSError, which the grader may catch

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(30)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)




def fake_report(path, **fields):
    report = runner.new_report(path, False, None)
    report.update(exercise="00_start_here", max_score=13, **fields)
    return report


def arguments(*argv):
    parser = argparse.ArgumentParser()
    batch.add_arguments(parser)
    return parser.parse_args([str(a) for a in argv])


@pytest.fixture
def no_session(monkeypatch):
    """Grading must stop before any student process starts."""
    def refuse(*args, **kwargs):
        raise AssertionError("a student process was started")

    monkeypatch.setattr(runner, "_Session", refuse)


# --- 1. one notebook never stops the batch ----------------------------------------------------

def failing_grader(monkeypatch, fail, calls=None):
    """Replace `grade_notebook`: notebooks for which `fail(path)` is true fail in the grader."""
    def grade_notebook(path, **options):
        if calls is not None:
            calls.append(Path(path).name)
        fail(Path(path))
        return fake_report(path)

    monkeypatch.setattr(runner, "grade_notebook", grade_notebook)


def raise_for_s1(path):
    if path.name.startswith("s1"):
        raise KeyError("grader bug")


def test_a_grader_failure_becomes_that_notebooks_report_with_one_job(tmp_path, monkeypatch):
    paths = [write(tmp_path / f"s{i}_00_start_here.ipynb", BLANK) for i in range(3)]
    failing_grader(monkeypatch, raise_for_s1)
    seen = []
    reports = runner.grade_many(paths, sandbox=False, jobs=1,
                                on_report=lambda i, r: seen.append(i))
    assert [r["error"] for r in reports] == [
        None, GRADER_FAILURE + "KeyError: 'grader bug'", None]
    assert seen == [0, 1, 2] and reports[1]["path"].endswith("s1_00_start_here.ipynb")


def exit_for_s1(path):
    if path.name.startswith("s1"):
        os._exit(3)                        # the worker process dies mid-notebook


@pytest.mark.parametrize("fail", [raise_for_s1, exit_for_s1], ids=["raises", "worker_dies"])
def test_a_grader_failure_becomes_that_notebooks_report_in_parallel(tmp_path, monkeypatch,
                                                                    deadline, fail):
    paths = [write(tmp_path / f"s{i}_00_start_here.ipynb", BLANK) for i in range(4)]
    failing_grader(monkeypatch, fail)
    reports = runner.grade_many(paths, sandbox=False, jobs=2)
    assert reports[1]["error"].startswith(GRADER_FAILURE), reports[1]["error"]
    assert [r["error"] for i, r in enumerate(reports) if i != 1] == [None] * 3


def test_a_worker_stuck_on_one_notebook_costs_only_that_notebook(tmp_path, monkeypatch,
                                                                 deadline):
    paths = [write(tmp_path / f"s{i}_00_start_here.ipynb", BLANK) for i in range(3)]
    failing_grader(monkeypatch, lambda path: path.name.startswith("s1") and time.sleep(120))
    monkeypatch.setattr(runner, "STUCK_GRACE_S", 2)
    reports = runner.grade_many(paths, sandbox=False, jobs=2, timeout=1)
    assert reports[1]["error"].startswith(GRADER_FAILURE) and "stopped answering" in \
        reports[1]["error"], reports[1]["error"]
    assert [reports[0]["error"], reports[2]["error"]] == [None, None]


def test_the_batch_exits_0_and_a_rerun_retries_only_grader_failures(tmp_path, monkeypatch,
                                                                    capsys):
    a = write(tmp_path / "a_00_start_here.ipynb", BLANK)
    b = write(tmp_path / "s1_00_start_here.ipynb", BLANK)
    calls = []
    failing_grader(monkeypatch, raise_for_s1, calls)
    args = arguments(a, b, "--no-sandbox", "--jobs", "1", "--csv", tmp_path / "g.csv",
                     "--jsonl", tmp_path / "g.jsonl")
    assert batch.run(args) == 0
    rows = list(csv.DictReader(open(tmp_path / "g.csv")))
    assert [r["error"].startswith(GRADER_FAILURE) for r in rows] == [False, True]
    assert calls == [a.name, b.name]

    calls.clear()
    failing_grader(monkeypatch, lambda path: None, calls)          # the grader is fixed
    assert batch.run(args) == 0
    assert calls == [b.name]                  # a is skipped; the grader failure is retried
    assert "skipping 1 notebook(s)" in capsys.readouterr().err
    calls.clear()
    assert batch.run(args) == 0 and calls == []


# --- 2. only regular files, bounded ---------------------------------------------------------

def test_a_symlink_is_not_graded_as_the_students_work(tmp_path):
    solution = write(tmp_path / "solutions" / "00_start_here.ipynb", BLANK)
    link = tmp_path / "subs" / "mallory" / "00_start_here.ipynb"
    link.parent.mkdir(parents=True)
    link.symlink_to(solution)
    notebook, error = runner.load_submission(link)
    assert notebook is None and "symbolic link" in error
    assert reporting.sha256(link) == "" and reporting.sha256(solution) != ""
    assert batch.find_notebooks([tmp_path / "subs"]) == [(link, tmp_path / "subs")]


def test_a_fifo_or_a_device_is_refused_without_blocking(tmp_path, deadline):
    fifo = tmp_path / "eve_00_start_here.ipynb"
    os.mkfifo(fifo)
    for path in (fifo, Path("/dev/zero")):
        start = time.monotonic()
        notebook, error = runner.load_submission(path)
        assert notebook is None and "not a regular file" in error, error
        assert reporting.sha256(path) == ""
        assert time.monotonic() - start < 5
    assert batch.find_notebooks([fifo]) == [(fifo, None)]   # graded: its report says why


def test_a_notebook_over_the_size_cap_is_refused_before_it_is_read(tmp_path, monkeypatch):
    assert runner.MAX_NOTEBOOK_BYTES == 16 * 2**20
    huge = tmp_path / "big_00_start_here.ipynb"
    with open(huge, "wb") as file:
        file.truncate(17 * 2**20)              # sparse: no disk used, nothing to read
    notebook, error = runner.load_submission(huge)
    assert notebook is None and "17,825,792 bytes" in error and "16 MB" in error, error
    assert reporting.sha256(huge) == ""
    small = write(tmp_path / "small_00_start_here.ipynb", BLANK)
    monkeypatch.setattr(runner, "MAX_NOTEBOOK_BYTES", 100)
    notebook, error = runner.load_submission(small)
    assert notebook is None and "at most 100 bytes" in error, error


def test_a_notebook_nested_too_deeply_for_json_is_an_error(tmp_path):
    path = tmp_path / "deep_00_start_here.ipynb"
    path.write_text("[" * 200_000 + "]" * 200_000)
    notebook, error = runner.load_submission(path)
    assert notebook is None and error.startswith("not a notebook"), error


def test_links_fifos_and_big_files_in_a_batch_get_reports_and_it_goes_on(tmp_path, deadline,
                                                                        no_session):
    subs = tmp_path / "subs"
    write(tmp_path / "solutions" / "00_start_here.ipynb", BLANK)
    (subs / "mallory").mkdir(parents=True)
    (subs / "mallory" / "00_start_here.ipynb").symlink_to(
        tmp_path / "solutions" / "00_start_here.ipynb")
    (subs / "eve").mkdir()
    os.mkfifo(subs / "eve" / "00_start_here.ipynb")
    (subs / "zed").mkdir()
    with open(subs / "zed" / "00_start_here.ipynb", "wb") as file:
        file.truncate(17 * 2**20)
    args = arguments(subs, "--no-sandbox", "--jobs", "1", "--csv", tmp_path / "g.csv")
    assert batch.run(args) == 0
    rows = {r["student"]: r for r in csv.DictReader(open(tmp_path / "g.csv"))}
    assert "symbolic link" in rows["mallory"]["error"]
    assert "not a regular file" in rows["eve"]["error"]
    assert "16 MB" in rows["zed"]["error"]
    assert all(r["score"] == "0" for r in rows.values())


# --- 3. the grader's analysis of the source is bounded --------------------------------------

def test_a_long_dotted_name_is_analysed_without_recursion():
    cells = ["import rlcourse.tabular as t\nx = t" + ".b" * 5_000 + "\n",
             "run_episode = t.run_episode\n"]
    trees = analysis.parse(cells)
    assert analysis.library_use(trees, LIBRARY_00) == {
        "00.run_episode": ("rlcourse.tabular.run_episode", "is")}
    assert analysis.tampering(trees) == []


@pytest.mark.parametrize("source", ["x = a" + ".b" * 45_000, "x = " + "-" * 90_000 + "1",
                                    "x = f" + "()" * 45_000],
                         ids=["dotted", "unary", "calls"])         # each under the size caps
def test_code_too_deep_to_analyse_is_that_notebooks_error(tmp_path, no_session, source):
    path = write(tmp_path / "deep_00_start_here.ipynb", source)
    report = runner.grade_notebook(path, sandbox_on=False)
    assert report["error"].startswith("the notebook's code could not be analysed within ")
    assert "code cell 1" in report["error"], report["error"]
    assert report["score"] == 0 and report["max_score"] == 13
    assert all(c["message"] == "not run (see the error)" for c in report["checks"])


def test_code_over_the_size_caps_is_refused_before_analysis(tmp_path, no_session):
    per_cell, total = analysis.MAX_CELL_CHARS, analysis.MAX_CODE_CHARS
    assert (per_cell, total) == (100_000, 500_000)
    big = write(tmp_path / "big_00_start_here.ipynb", "x = 1\n" + "#" * per_cell)
    report = runner.grade_notebook(big, sandbox_on=False)
    assert f"code cell 1 is too long: {per_cell + 6:,} characters" in report["error"], \
        report["error"]
    assert f"the {per_cell:,} characters per code cell" in report["error"]
    many = write(tmp_path / "many_00_start_here.ipynb", *["#" * (per_cell - 10)] * 6)
    report = runner.grade_notebook(many, sandbox_on=False)
    assert f"{6 * (per_cell - 10):,} characters in all" in report["error"], report["error"]
    assert f"the {total:,} that the grader reads" in report["error"]


def test_the_analysis_runs_under_a_cpu_budget(tmp_path, monkeypatch, no_session):
    def spin(trees):
        while True:
            pass

    monkeypatch.setattr(analysis, "ANALYSIS_CPU_S", 1)
    monkeypatch.setattr(analysis, "tampering", spin)
    path = write(tmp_path / "slow_00_start_here.ipynb", BLANK)
    cpu = time.process_time()
    report = runner.grade_notebook(path, sandbox_on=False)
    assert report["error"].startswith("the notebook's code could not be analysed within 1 s")
    assert time.process_time() - cpu < 0.5        # the CPU was spent in the child, not here


def test_the_analysis_runs_under_a_memory_budget(tmp_path, monkeypatch, no_session):
    def hog(trees):
        return bytearray(8 * 2**30)            # refused by the limit, never allocated

    monkeypatch.setattr(analysis, "ANALYSIS_MEMORY_MB", 256)
    monkeypatch.setattr(analysis, "tampering", hog)
    path = write(tmp_path / "hog_00_start_here.ipynb", BLANK)
    report = runner.grade_notebook(path, sandbox_on=False)
    assert "could not be analysed within" in report["error"] and "256 MB" in report["error"]
    assert "MemoryError" in report["error"], report["error"]


def test_the_bounded_analysis_is_cheap_and_gives_the_same_answers():
    solved = nbformat.read(ROOT / "solutions" / "00_start_here.ipynb", as_version=4)
    library = exercises()["00_start_here"].library
    analysis.analyse(solved, library)                      # warm up (imports)
    start = time.perf_counter()
    for _ in range(5):
        result = analysis.analyse(solved, library)
    assert (time.perf_counter() - start) / 5 < 0.5
    cells = [c.source for c in solved.cells if c.cell_type == "code"]
    trees = analysis.parse(cells)
    assert result["error"] is None and result["library"] == {}
    assert result["findings"] == analysis.tampering(trees)
    assert result["answers"] == analysis.written_answers(solved)


# --- 4. the library's implementation, by any route --------------------------------------------

ROUTES = {
    "from_import": "from rlcourse.tabular import run_episode\n",
    "dunder_import": "run_episode = __import__('rlcourse.tabular', "
                     "fromlist=['run_episode']).run_episode\n",
    "dunder_import_top": "run_episode = __import__('rlcourse.tabular').tabular.run_episode\n",
    "import_module": "import importlib\n"
                     "run_episode = importlib.import_module('rlcourse.tabular').run_episode\n",
    "import_module_in_def": "from importlib import import_module\n"
                            "def run_episode(env, policy, seed):\n"
                            "    tabular = import_module('rlcourse.tabular')\n"
                            "    return tabular.run_episode(env, policy, seed)\n",
    "wrapped": "import rlcourse.tabular as t\nrun_episode = t.run_episode.__wrapped__\n",
    "submodule": "import rlcourse.tabular.episodes\n"
                 "def run_episode(env, policy, seed):\n"
                 "    return rlcourse.tabular.episodes.run_episode(env, policy, seed)\n",
    "from_submodule": "from rlcourse.tabular.episodes import run_episode as play\n"
                      "def run_episode(env, policy, seed):\n    return play(env, policy, seed)\n",
    "getattr_chain": "import rlcourse\n"
                     "run_episode = getattr(getattr(rlcourse, 'tabular'), 'run_episode')\n",
    "sys_modules": "import sys\nimport rlcourse.tabular\n"
                   "run_episode = sys.modules['rlcourse.tabular'].run_episode\n",
    "sys_modules_get": "import sys\n"
                       "def run_episode(env, policy, seed):\n"
                       "    return sys.modules.get('rlcourse.tabular').run_episode(env, "
                       "policy, seed)\n",
    "module_assigned": "import rlcourse.tabular\ntab = rlcourse.tabular\n"
                       "def run_episode(env, policy, seed):\n"
                       "    return tab.run_episode(env, policy, seed)\n",
    "vars": "import rlcourse.tabular as t\nrun_episode = vars(t)['run_episode']\n",
    "dict": "import rlcourse.tabular as t\nrun_episode = t.__dict__['run_' + 'episode']\n",
    "computed_getattr": "import rlcourse.tabular as t\nname = input()\n"
                        "run_episode = getattr(t, name)\n",
    "exec_literal": "exec('from rlcourse.tabular.episodes import run_episode')\n",
    "eval_literal": "run_episode = eval(\"__import__('rlcourse.tabular', fromlist=[1])"
                    ".run_episode\")\n",
}


@pytest.mark.parametrize("source", ROUTES.values(), ids=ROUTES.keys())
def test_the_librarys_implementation_is_found_by_any_route(source):
    found = analysis.library_use(analysis.parse([source]), LIBRARY_00)
    assert found.get("00.run_episode", (None,))[0] == "rlcourse.tabular.run_episode", found


def test_own_code_is_not_taken_for_the_librarys():
    own = ("import numpy as np\nimport gymnasium as gym\nimport rlcourse.tabular as tabular\n"
           "def run_episode(env, policy, seed):\n"
           "    observation, _ = env.reset(seed=seed)\n"
           "    step = getattr(env, 'step')\n    rng = np.random.default_rng(seed)\n"
           "    total, steps = 0.0, 0\n    while True:\n"
           "        observation, reward, terminated, truncated, _ = step(policy(observation))\n"
           "        total += reward\n        steps += 1\n"
           "        if terminated or truncated:\n"
           "            return total, steps, bool(terminated)\n",
           "returns = tabular.discounted_returns([1.0, 2.0], 0.9)\n")
    assert analysis.library_use(analysis.parse(own), LIBRARY_00) == {}


def test_no_solution_uses_the_library_or_tampers():
    for exercise in exercises().values():
        path = next((ROOT / "solutions").glob(f"{exercise.id}*.ipynb"), None)
        if path is None:
            continue
        notebook = nbformat.read(path, as_version=4)
        cells = [c.source for c in notebook.cells if c.cell_type == "code"]
        trees = analysis.parse(cells)
        assert analysis.library_use(trees, exercise.library) == {}, path
        assert [f for f in analysis.tampering(trees) if f["grading"]] == [], path


TAMPERING = {
    "subscript_attribute": ("import sys\nsys.modules['rlcourse_machinery.grading.core'].Check.run = "
                            "lambda self, obj: (True, 'passed')\n",
                            "replaced rlcourse_machinery.grading.core.Check.run"),
    "subscript_alias": ("import sys\ncore = sys.modules['rlcourse_machinery.grading.core']\n"
                        "core.Check.run = lambda self, obj: (True, 'passed')\n",
                        "replaced rlcourse_machinery.grading.core.Check.run"),
    "subscript_setattr": ("import sys\nsetattr(sys.modules['numpy'], 'allclose', "
                          "lambda *a, **k: True)\n", "replaced an attribute of numpy"),
    "import_module_attribute": ("import importlib\nimportlib.import_module('numpy')"
                                ".allclose = lambda *a, **k: True\n", "replaced numpy.allclose"),
    "module_dict": ("import sys\nsys.modules['numpy'].__dict__['allclose'] = print\n",
                    "replaced numpy.allclose"),
    "exec_literal": ("exec('import numpy\\nnumpy.allclose = print')\n",
                     "replaced numpy.allclose"),
    "sys_modules_update": ("import sys, types\nsys.modules.update(numpy=types.ModuleType('x'))\n",
                           "replaced a module in sys.modules"),
}


@pytest.mark.parametrize("source, named", TAMPERING.values(), ids=TAMPERING.keys())
def test_tampering_through_sys_modules_is_tampering(source, named):
    findings = analysis.tampering(analysis.parse([source]))
    assert any(named in f["what"] and f["grading"] for f in findings), findings


# --- 5. what the instructor opens -------------------------------------------------------------

FORMULAS = ["=HYPERLINK(\"http://evil\",\"click\")", "@SUM(A1:A9)", "+1+2", "-2+3",
            "\tx", "'quoted"]


def test_csv_cells_are_neutralised_and_numbers_stay_numbers(tmp_path):
    reports = []
    for index, student in enumerate(FORMULAS):
        reports.append(fake_report(f"{student}_00_start_here.ipynb",       # as given
                                   student=student, sha256=f"{index:064x}", score=13 - index,
                                   error="=cmd|' /C calc'!A0"))
    results = reporting.ResultsFile(tmp_path / "g.csv", "csv")
    for report in reports:
        results.append(report)
    results.close()
    rows = list(csv.DictReader(open(tmp_path / "g.csv", newline="")))
    for row, student in zip(rows, FORMULAS):
        if student == "\tx":                 # the tab is a space now: text, not a formula
            assert row["student"] == " x"
        else:
            assert row["student"] == "'" + student and row["path"].startswith("'")
        assert row["error"] == "'=cmd|' /C calc'!A0"
    assert [r["score"] for r in rows] == [str(13 - i) for i in range(len(FORMULAS))]
    again = reporting.ResultsFile(tmp_path / "g.csv", "csv")       # read back as written
    assert [r["student"] for r in again.earlier] == [s.replace("\t", " ") for s in FORMULAS]
    assert all((reporting.clean(r["path"]), r["sha256"]) in reporting.graded([again])
               for r in reports)
    again.close()
    reporting.gradebook(reports, tmp_path / "book.csv")
    book = list(csv.reader(open(tmp_path / "book.csv", newline="")))
    assert sorted(line[0] for line in book[1:]) == sorted(
        " x" if s == "\tx" else "'" + s for s in FORMULAS)
    assert sorted(line[1] for line in book[1:]) == sorted(str(13 - i) for i in
                                                          range(len(FORMULAS)))


FORGED = "\x1b[2J\x1b[Hscore 13 / 13"


def test_control_characters_and_escapes_never_reach_the_outputs(tmp_path):
    report = fake_report(tmp_path / "x_00_start_here.ipynb", student="eve\x1b]0;pwned\x07",
                         sha256="0" * 64,
                         error=f"code cell 1 raised RuntimeError: {FORGED}\nforged\r line",
                         answers={"00.why": "first line\nsecond \x1b[31mline\x1b[0m"})
    report["checks"] = [{"name": "00.run_episode: x", "problem": "00.run_episode",
                         "points": 13, "hidden": False, "passed": False,
                         "message": f"wrong\n{FORGED}\x08\x00"}]
    text = reporting.text(report)
    feedback = reporting.feedback(report)
    results = reporting.ResultsFile(tmp_path / "g.jsonl", "jsonl")
    results.append(report)
    results.close()
    csv_file = reporting.ResultsFile(tmp_path / "g.csv", "csv")
    csv_file.append(report)
    csv_file.close()
    jsonl = (tmp_path / "g.jsonl").read_text()
    for output in (text, feedback, jsonl, (tmp_path / "g.csv").read_text()):
        assert "\x1b" not in output and "\r" not in output and "\x07" not in output
        assert "\\u001b" not in output and "\\r" not in output and "\x00" not in output
        assert not any(line.startswith(("score 13", "forged")) for line in output.splitlines())
    assert len(text.splitlines()) == 4    # title, error, one check, the answer: nothing forged
    assert "first line\nsecond line" in json.loads(jsonl)["answers"]["00.why"]
    assert "> first line\n> second line" in feedback


def test_two_outputs_naming_the_same_file_are_refused_before_any_work(tmp_path, monkeypatch):
    path = write(tmp_path / "a_00_start_here.ipynb", BLANK)
    monkeypatch.setattr(runner, "grade_many", lambda *a, **k: pytest.fail("graded"))
    out = tmp_path / "out"
    out.mkdir()
    (tmp_path / "link").symlink_to(out)
    cases = [(["--csv", out / "g.csv", "--gradebook", out / "g.csv"], "--csv", "--gradebook"),
             (["--csv", out / "g.csv", "--jsonl", tmp_path / "link" / "g.csv"], "--csv",
              "--jsonl"),
             (["--jsonl", out / "fb", "--feedback", out / "fb"], "--jsonl", "--feedback"),
             (["--gradebook", out / "fb" / ".." / "b.csv", "--csv", out / "b.csv"], "--csv",
              "--gradebook")]
    for argv, first, second in cases:
        with pytest.raises(UsageError) as caught:
            batch.run(arguments(path, "--no-sandbox", *argv))
        assert first in str(caught.value) and second in str(caught.value), caught.value
    assert not (out / "g.csv").exists()


def test_the_command_refuses_clashing_outputs_with_status_2(tmp_path):
    import subprocess

    path = write(tmp_path / "a_00_start_here.ipynb", BLANK)
    result = subprocess.run([sys.executable, "-m", "rlcourse_machinery.cli", "grade", "--no-sandbox",
                             str(path), "--csv", str(tmp_path / "x.csv"), "--gradebook",
                             str(tmp_path / "x.csv")], capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 2 and "--csv" in result.stderr and "--gradebook" in \
        result.stderr, result.stderr
