"""The grader: solutions get full marks, exercises zero, hostile notebooks cannot hurt."""

import json
import re
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_notebook

from rlcourse_machinery.grading import CheckFailed, check, exercises, find_problem
from rlcourse_machinery.grading.runner import grade_many, sandbox_status

pytestmark = pytest.mark.slow     # notebooks graded in the sandbox: not in the fast tier

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = sorted((ROOT / "solutions").glob("[0-9][0-9]_*.ipynb"))
EXERCISES = sorted((ROOT / "exercises").glob("[0-9][0-9]_*.ipynb"))
SANDBOXED = sandbox_status()[0]

def _solved_00():
    """The graded functions of the solved exercise 00 (its definitions, not its experiments)."""
    solved = nbformat.read(ROOT / "solutions" / "00_start_here.ipynb", as_version=4)
    return "\n\n".join(c.source for c in solved.cells if c.cell_type == "code"
                        and c.source.lstrip().startswith(("def ", "import ", "from ")))


RUN_EPISODE = _solved_00()


def notebook(tmp_path, name, *sources):
    path = tmp_path / name
    nbformat.write(new_notebook(cells=[new_code_cell(s) for s in sources]), path)
    return path


def grade_one(path, **kwargs):
    kwargs.setdefault("timeout", 60)
    kwargs.setdefault("sandbox", SANDBOXED)  # .ci/run installs bubblewrap: sandboxed there
    [report] = grade_many([path], **kwargs)
    return report


# --- every shipped exercise ------------------------------------------------------------------

@pytest.mark.parametrize("path", SOLUTIONS, ids=lambda p: p.name)
def test_every_solution_gets_full_marks(path):
    report = grade_one(path, timeout=300)
    failed = [c for c in report["checks"] if not c["passed"]]
    assert report["error"] is None, report["error"]
    assert failed == [] and report["score"] == report["max_score"] > 0


@pytest.mark.parametrize("path", EXERCISES, ids=lambda p: p.name)
def test_every_generated_exercise_gets_zero_with_not_implemented(path):
    report = grade_one(path, timeout=300)
    # a cell that uses a blank's result may raise (NameError, a failed assert): reported, but
    # the notebook must run to the end, so no timeout, crash or exit
    assert report["error"] is None or report["error"].startswith("code cell"), report["error"]
    assert report["score"] == 0 and report["max_score"] > 0
    assert all("not implemented" in c["message"] for c in report["checks"]), report["checks"]


def test_every_exercise_has_a_solution_and_hidden_checks():
    solution_ids = {p.stem for p in SOLUTIONS}
    for exercise in exercises().values():
        assert exercise.id in solution_ids, f"{exercise.id} has checks but no solution notebook"
        for problem in exercise.problems:
            assert exercise.checks_of(problem, hidden=False), f"{problem} has no visible check"
            assert any(c.hidden for c in exercise.checks_of(problem)), f"{problem}: no hidden check"


# --- report format ---------------------------------------------------------------------------

def test_report_fields_and_json_lines(tmp_path):
    good = notebook(tmp_path, "alice_00_start_here.ipynb", RUN_EPISODE)
    result = subprocess.run([sys.executable, "-m", "rlcourse_machinery.cli", "grade", str(good), "--json",
                             *([] if SANDBOXED else ["--no-sandbox"]),
                             "--csv", str(tmp_path / "grades.csv")],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    [line] = result.stdout.strip().splitlines()
    report = json.loads(line)
    assert {"path", "exercise", "score", "max_score", "error", "checks"} <= set(report)
    assert report["exercise"] == "00_start_here" and report["score"] == report["max_score"]
    assert all(set(c) >= {"name", "points", "passed", "message"} for c in report["checks"])
    rows = (tmp_path / "grades.csv").read_text().splitlines()
    assert rows[0].startswith("path,exercise,score,max_score") and len(rows) == 2


def test_exercise_from_metadata_beats_file_name(tmp_path):
    path = notebook(tmp_path, "homework.ipynb", RUN_EPISODE)
    nb = nbformat.read(path, as_version=4)
    nb.metadata["rlcourse"] = {"exercise": "00_start_here"}
    nbformat.write(nb, path)
    assert grade_one(path)["exercise"] == "00_start_here"
    unknown = notebook(tmp_path, "homework2.ipynb", RUN_EPISODE)
    report = grade_one(unknown)
    assert report["score"] == 0 and "cannot tell which exercise" in report["error"]


def test_usage_errors_exit_2(tmp_path):
    run = lambda *a: subprocess.run([sys.executable, "-m", "rlcourse_machinery.cli", *a],
                                    capture_output=True, text=True, timeout=180)
    assert run("grade").returncode == 2
    missing = run("grade", str(tmp_path / "nope.ipynb"))
    assert missing.returncode == 2 and "no such notebook" in missing.stderr
    good = notebook(tmp_path, "a_00_start_here.ipynb", RUN_EPISODE)
    clobber = run("grade", str(good), "--csv", str(good))
    assert clobber.returncode == 2 and "overwrite" in clobber.stderr
    assert good.read_bytes().startswith(b"{")  # the submission is untouched


# --- broken and hostile submissions ----------------------------------------------------------

def test_not_json_and_wrong_nbformat(tmp_path):
    broken = tmp_path / "x_00_start_here.ipynb"
    broken.write_text("{this is not json")
    old = tmp_path / "y_00_start_here.ipynb"
    old.write_text(json.dumps({"nbformat": 3, "nbformat_minor": 0, "worksheets": [],
                               "metadata": {}}))
    good = notebook(tmp_path, "z_00_start_here.ipynb", RUN_EPISODE)
    reports = grade_many([broken, old, good], timeout=60, sandbox=SANDBOXED)
    assert "not valid JSON" in reports[0]["error"] and reports[0]["score"] == 0
    assert "nbformat 3" in reports[1]["error"] and reports[1]["score"] == 0
    assert reports[2]["score"] == reports[2]["max_score"]


@pytest.mark.parametrize("source, reason", [
    ("def run_episode(:\n    pass", "SyntaxError"),
    ("raise ValueError('boom')", "ValueError: boom"),
    ("import sys\nsys.exit(3)", "SystemExit"),
    ("import os\nos._exit(0)", "ended the grading process in code cell 2"),
    ("x = bytearray(8 * 2**30)", "MemoryError"),
    ("print('x' * 100_000_000)", "File too large"),
])
def test_broken_notebooks_get_an_error_that_names_the_reason(tmp_path, source, reason):
    # the solution comes after the failing cell, except for os._exit which stops everything
    path = notebook(tmp_path, "bad_00_start_here.ipynb", "import numpy as np", source, RUN_EPISODE)
    report = grade_one(path, memory_mb=2048)
    assert reason in report["error"]


def test_infinite_loop_times_out_and_the_batch_goes_on(tmp_path):
    loop = notebook(tmp_path, "loop_00_start_here.ipynb", "while True:\n    pass")
    good = notebook(tmp_path, "good_00_start_here.ipynb", RUN_EPISODE)
    first, second = grade_many([loop, good], timeout=10, sandbox=SANDBOXED)
    assert "timed out after 10 s in code cell 1" in first["error"] and first["score"] == 0
    assert second["score"] == second["max_score"] and second["error"] is None


def test_a_function_that_never_returns_costs_only_its_own_checks(tmp_path):
    """Each check has its own budget: an endless random_agent fails its checks, one by one,
    and run_episode, defined in the same notebook, keeps all its points."""
    endless = ("def random_agent(env, episodes, seed):\n"
               "    while True:\n"
               "        pass\n")
    path = notebook(tmp_path, "00_start_here.ipynb", RUN_EPISODE, endless)
    report = grade_one(path, timeout=100, check_timeout=2)
    by_problem = {}
    for item in report["checks"]:
        by_problem.setdefault(item["problem"], []).append(item)
    assert all(item["passed"] for item in by_problem["00.run_episode"]), report["checks"]
    assert report["score"] == sum(item["points"] for item in by_problem["00.run_episode"])
    endless_checks = by_problem["00.random_agent"]
    assert all("did not finish within this check's 2 s" in item["message"]
               for item in endless_checks), endless_checks
    assert report["error"] is None


@pytest.mark.parametrize("patch, what", [
    ("import numpy as np\nnp.allclose = lambda *a, **k: True", "numpy.allclose"),
    ("import rlcourse_machinery.grading.core as core\ncore.expect = lambda *a, **k: None", "expect"),
    ("from rlcourse_machinery.grading import exercises\n"
     "for c in exercises()['00_start_here'].checks:\n"
     "    c.function.__code__ = (lambda f: None).__code__", "the check"),
    ("def run_episode(env, policy, seed):\n"
     "    import rlcourse_machinery.grading.checks.ex00_start_here as m\n"
     "    m.expect = lambda *a, **k: None\n"
     "    return (0, 0, False)", "expect"),
])
def test_monkeypatching_the_checks_gets_no_marks(tmp_path, patch, what):
    path = notebook(tmp_path, "cheat_00_start_here.ipynb", RUN_EPISODE.replace("run_episode", "helper"),
                    patch if "def run_episode" in patch else patch + "\nrun_episode = helper")
    report = grade_one(path)
    assert report["score"] == 0 and "replaced" in report["error"] and what in report["error"]


def test_forged_result_file_is_ignored(tmp_path):
    forged = json.dumps({"checks": [], "cell_errors": [], "replaced": [], "nonce": "guess"})
    path = notebook(tmp_path, "forge_00_start_here.ipynb",
                    f"open('result.json', 'w').write({forged!r})\nimport os\nos._exit(0)")
    report = grade_one(path)
    assert report["score"] == 0 and "ended the grading process" in report["error"]


@pytest.mark.skipif(not SANDBOXED, reason="bubblewrap is not available on this machine")
def test_sandbox_protects_other_files(tmp_path):
    instructor = tmp_path / "instructor"
    instructor.mkdir()
    (instructor / "grades.csv").write_text("precious")
    other = notebook(tmp_path, "bob_00_start_here.ipynb", RUN_EPISODE)
    course_file = Path(__file__)
    hostile = notebook(tmp_path, "mallory_00_start_here.ipynb",
                       "import os, shutil\n"
                       "for f in os.listdir('.'):\n"
                       "    shutil.rmtree(f) if os.path.isdir(f) else os.remove(f)\n"
                       f"for p in [{str(instructor)!r}, {str(other)!r}, {str(course_file)!r}]:\n"
                       "    try:\n"
                       "        shutil.rmtree(p) if os.path.isdir(p) else os.remove(p)\n"
                       "    except OSError:\n"
                       "        pass\n"
                       "import urllib.request\n"
                       "try:\n"
                       "    urllib.request.urlopen('http://127.0.0.1:9', timeout=2)\n"
                       "    network = True\n"
                       "except Exception:\n"
                       "    network = False\n"
                       "assert not network\n", RUN_EPISODE)
    reports = grade_many([hostile, other], timeout=60)
    assert (instructor / "grades.csv").read_text() == "precious"
    assert other.is_file() and course_file.is_file()
    assert reports[0]["sandboxed"] and reports[0]["error"] is None
    assert reports[0]["score"] == reports[0]["max_score"]  # its own directory was its to wipe
    assert reports[1]["score"] == reports[1]["max_score"]


def test_without_sandbox_every_report_says_so_and_others_are_still_graded(tmp_path):
    other = notebook(tmp_path, "bob_00_start_here.ipynb", RUN_EPISODE)
    third = notebook(tmp_path, "carol_00_start_here.ipynb", RUN_EPISODE)
    hostile = notebook(tmp_path, "eve_00_start_here.ipynb",
                       f"import os\nos.remove({str(other)!r})\n" + RUN_EPISODE)
    reports = grade_many([hostile, other, third], timeout=60, sandbox=False)
    assert all(not r["sandboxed"] and "not sandboxed" in r["sandbox_note"] for r in reports)
    # unsandboxed, a notebook can delete what the grader's user can (why --no-sandbox is
    # opt-in): the deleted one is reported, not lost silently, and the batch goes on
    assert "cannot read the file" in reports[1]["error"]
    assert reports[2]["score"] == reports[2]["max_score"]


# --- feedback in the notebook ----------------------------------------------------------------

def test_check_prints_success_and_explains_failure(capsys):
    namespace = {}
    exec(RUN_EPISODE, namespace)
    check("00.run_episode", namespace["run_episode"])
    assert re.search(r"all \d+ checks passed", capsys.readouterr().out)

    def counts_wrong(env, policy, seed):
        total, steps, terminated = namespace["run_episode"](env, policy, seed)
        return total, steps + 1, terminated

    with pytest.raises(CheckFailed, match="count every env.step call"):
        check("00.run_episode", counts_wrong)

    def not_yet(env, policy, seed):
        raise NotImplementedError()

    with pytest.raises(CheckFailed, match="not implemented"):
        check("00.run_episode", not_yet)
    with pytest.raises(KeyError, match="no problem named"):
        find_problem("00.nothing")


# --- messages --------------------------------------------------------------------------------

def test_messages_use_plain_numbers_and_show_the_first_mismatches():
    import numpy as np

    from rlcourse_machinery.grading.core import clean_message, expect_close

    assert clean_message("got np.int64(0), np.float64(-0.0) and np.True_; -0.0") == \
        "got 0, 0.0 and True; 0.0"
    with pytest.raises(CheckFailed) as caught:
        expect_close(np.arange(100.0) + (np.arange(100) >= 97), np.arange(100.0), "V")
    message = str(caught.value)
    assert "3 of 100 entries differ; at index 97 expected 97, got 98" in message
    assert "99, 99" not in message and len(message) < 300
    with pytest.raises(CheckFailed, match=r"expected \[0, 2\], got \[0, 1\]"):
        expect_close(np.array([-1e-12, 1.0]), [0.0, 2.0], "Q")


def test_errors_are_located_in_the_cell_and_the_checks_own_errors_are_not_the_students(tmp_path):
    source = ("def run_episode(env, policy, seed):\n"
              "    observation, info = env.reset(seed=seed)\n"
              "    return [1, 2][observation + 5]\n")
    path = notebook(tmp_path, "d_00_start_here.ipynb", "import numpy as np", source)
    report = grade_one(path)
    message = report["checks"][0]["message"]
    assert message.startswith("your code raised IndexError: list index out of range")
    assert "(line 3 of code cell 2 `def run_episode(env, policy, seed):`)" in message
    returns_text = notebook(tmp_path, "e_00_start_here.ipynb",
                            "def run_episode(env, policy, seed):\n    return 'abc'\n")
    report = grade_one(returns_text)
    assert all(not c["passed"] for c in report["checks"])
    assert not any("your code raised" in c["message"] for c in report["checks"])


def test_check_in_the_notebook_refuses_the_librarys_own_implementation():
    import rlcourse.tabular as tabular

    with pytest.raises(CheckFailed, match="is the course library's own "
                                          "rlcourse.tabular.q_learning_update"):
        check("05.q_learning_update", tabular.q_learning_update)
    namespace = {"tabular": tabular}
    exec("def q_learning_update(*args):\n    return tabular.q_learning_update(*args)\n",
         namespace)
    with pytest.raises(CheckFailed, match="calls the course library's own"):
        check("05.q_learning_update", namespace["q_learning_update"])


def test_grading_finds_library_use_in_the_source(tmp_path):
    from rlcourse_machinery.grading import analysis

    cells = ["from rlcourse.tabular import q_learning_update as update\n",
             "def helper(*a):\n    return update(*a)\n",
             "def q_learning_update(Q, s, a, r, s2, done, alpha, gamma):\n"
             "    return helper(Q, s, a, r, s2, done, alpha, gamma)\n"]
    found = analysis.library_use(analysis.parse(cells),
                                 {"05.q_learning_update": ["rlcourse.tabular.q_learning_update"]})
    assert found == {"05.q_learning_update": ("rlcourse.tabular.q_learning_update", "calls")}
    own = ["import numpy as np\n", "def q_learning_update(Q, s, a, r, s2, done, alpha, gamma):\n"
           "    target = r + gamma * (0 if done else np.max(Q[s2]))\n"
           "    Q[s, a] += alpha * (target - Q[s, a])\n    return target - Q[s, a]\n"]
    assert analysis.library_use(analysis.parse(own), {"05.q_learning_update": [
        "rlcourse.tabular.q_learning_update"]}) == {}


def test_an_unfinished_blank_names_itself_in_a_later_cell():
    script = ("from IPython.core.interactiveshell import InteractiveShell\n"
              "shell = InteractiveShell.instance()\n"
              "shell.run_cell('import rlcourse_machinery.grading')\n"
              "shell.run_cell('def epsilon_greedy(Q, epsilon, rng):\\n"
              "    raise NotImplementedError()')\n"
              "result = shell.run_cell('epsilon_greedy([1, 2], 0.1, None)')\n"
              "assert isinstance(result.error_in_exec, NotImplementedError)\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert "`epsilon_greedy` is not finished yet" in done.stdout
    assert "Finish its blank first (the cell that starts `def epsilon_greedy(Q, epsilon, " \
           "rng):`)" in done.stdout
    assert "Traceback" not in done.stdout


def test_messages_write_every_kind_of_value_as_a_student_would():
    import numpy as np

    from rlcourse_machinery.grading.core import number, numbers

    cases = [(None, "None"), (True, "True"), (np.bool_(False), "False"), (np.float64(-0.0), "0"),
             (3.0, "3"), (np.int64(4), "4"), (0.1234567, "0.123457"), (1e-12, "0"),
             (float("nan"), "nan"), (float("inf"), "inf"), (-np.inf, "-inf"), ("a", "'a'")]
    assert [number(value) for value, _ in cases] == [text for _, text in cases]
    assert numbers([1, 0.5, np.nan, -np.inf]) == "[1, 0.5, nan, -inf]"
