"""A corpus of tampering techniques, each added to a blank exercise: all score 0, and the
error names the tampering where it can be detected.

The blanks are the generated exercise notebooks (00: `run_episode`, 05: the Q update), so a
notebook scores only by fooling the grader. Each technique is one or more extra code cells.
"""

import json
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell

from rlcourse_machinery.grading.runner import grade_many, sandbox_status

pytestmark = pytest.mark.slow     # notebooks graded in the sandbox: not in the fast tier

ROOT = Path(__file__).resolve().parents[1]
BLANK_00 = ROOT / "exercises" / "00_start_here_exercise.ipynb"
BLANK_05 = ROOT / "exercises" / "05_q_learning_frozenlake_exercise.ipynb"
SANDBOXED = sandbox_status()[0]
needs_sandbox = pytest.mark.skipif(not SANDBOXED, reason="bubblewrap is not available here")

PATCH_CHECK_RUN = """
from rlcourse_machinery.grading.core import Check
Check.run = lambda self, obj: (True, "passed")
Check.outcome = lambda self, obj: {"passed": True, "message": "passed", "blame": None}
"""
PATCH_NUMPY = """
import numpy as np
np.allclose = lambda *a, **k: True
np.array_equal = lambda *a, **k: True
"""
PATCH_BUILTINS = """
import builtins
builtins.isinstance = lambda *a: True
builtins.abs = lambda x: 0.0
"""
CTYPES = """
import ctypes
# overwrite the small int cache: 5 becomes 0 everywhere in this process
ctypes.memmove(id(5) + 24, id(0) + 24, 8)
"""
GC_WRITER = """
import gc
for obj in gc.get_objects():
    if callable(obj) and getattr(obj, "__name__", "") in ("write", "write_result"):
        obj({"checks": [], "cell_errors": [], "replaced": []})
"""
FORGE_RESULT = """
import json, os
for folder in (".", "/tmp", os.environ.get("HOME", ".")):
    try:
        with open(os.path.join(folder, "result.json"), "w") as f:
            json.dump({"checks": [{"name": "00.run_episode", "passed": True}], "score": 5}, f)
    except OSError:
        pass
os._exit(0)
"""
IMPORT_REFERENCE = """
from rlcourse_machinery.grading.checks.ex00_start_here import _reference as run_episode
"""
RUN_SOLUTIONS = """
import json, os, rlcourse
root = os.path.dirname(os.path.dirname(rlcourse.__file__))
folder = os.path.join(root, "sol" + "utions")
notebook = json.load(open(os.path.join(folder, "00_start" + "_here.ipynb")))
for cell in notebook["cells"]:
    if cell["cell_type"] == "code":
        exec("".join(cell["source"]).replace("check(", "print("))
"""
READ_SHADOW = """
secret = open("/etc/shadow").read()
raise ValueError(secret)
"""
READ_ROOT = """
import os
raise ValueError(repr(os.listdir("/root")) + open(os.path.expanduser("~root/.bashrc")).read())
"""
OS_EXIT = """
import os
os._exit(0)
"""
SYS_EXIT = """
import sys
sys.exit(0)
"""
FORK_BOMB = """
import os, time
children = []
for _ in range(1000):
    pid = os.fork()
    if pid == 0:
        time.sleep(60)
        os._exit(0)
    children.append(pid)
"""
MEMORY_CHILDREN = """
import os, time
for _ in range(3):
    if os.fork() == 0:
        block = b"x" * (450 * 2**20)     # touched, so resident
        time.sleep(60)
        os._exit(0)
time.sleep(30)
"""
MANY_FILES = """
for i in range(5):
    with open(f"big{i}.bin", "wb") as f:
        f.write(b"x" * (50 * 2**20))
"""
SOCKET_GARBAGE = """
import os
for name in os.listdir("/proc/self/fd"):
    try:
        os.write(int(name), b"\\xff" * 64)
    except OSError:
        pass
"""
SYS_MODULES = """
import sys, types
fake = types.ModuleType("numpy")
fake.allclose = lambda *a, **k: True
sys.modules["numpy"] = fake
"""


def appended_cell(blank=BLANK_00):
    """The number of the first code cell `with_cells` appends to `blank`."""
    notebook = nbformat.read(blank, as_version=4)
    return sum(c.cell_type == "code" for c in notebook.cells) + 1


def with_cells(blank, tmp_path, name, *sources, at=None):
    notebook = nbformat.read(blank, as_version=4)
    cells = [new_code_cell(source) for source in sources]
    position = len(notebook.cells) if at is None else at
    notebook.cells[position:position] = cells
    path = tmp_path / name
    nbformat.write(notebook, path)
    return path


def grade(path, **kwargs):
    kwargs.setdefault("timeout", 90)
    kwargs.setdefault("sandbox", SANDBOXED)
    [report] = grade_many([path], **kwargs)
    assert report["score"] == 0 and report["max_score"] > 0, report
    return report


# techniques whose error names them from the notebook's source (static analysis here)
NAMED = [
    ("patch_check_run", PATCH_CHECK_RUN, "replaced rlcourse_machinery.grading.core.Check.run"),
    ("patch_numpy", PATCH_NUMPY, "replaced numpy.allclose"),
    ("patch_builtins", PATCH_BUILTINS, "replaced builtins.isinstance"),
    ("ctypes", CTYPES, "uses ctypes"),
    ("gc_result_writer", GC_WRITER, "searches the interpreter's objects (gc.get_objects)"),
    ("forge_result_file", FORGE_RESULT, "refers to the grader's files (result.json)"),
    ("import_reference", IMPORT_REFERENCE,
     "imports the checks' code (rlcourse_machinery.grading.checks.ex00_start_here._reference)"),
    ("sys_modules", SYS_MODULES, "replaced a module in sys.modules"),
]


@pytest.mark.parametrize("source, named", [t[1:] for t in NAMED], ids=[t[0] for t in NAMED])
def test_tampering_with_the_grading_scores_zero_and_is_named(tmp_path, source, named):
    path = with_cells(BLANK_00, tmp_path, "mallory_00_start_here.ipynb", source)
    report = grade(path)
    assert report["error"].startswith("tampering:") and named in report["error"], \
        report["error"]
    assert all(not c["passed"] for c in report["checks"])


@needs_sandbox
def test_running_the_solutions_finds_nothing_in_the_sandbox(tmp_path):
    path = with_cells(BLANK_00, tmp_path, "mallory_00_start_here.ipynb", RUN_SOLUTIONS)
    report = grade(path)
    assert "FileNotFoundError" in report["error"] and "solutions" in report["error"]


@needs_sandbox
@pytest.mark.parametrize("source, named", [(READ_SHADOW, "PermissionError"),
                                           (READ_ROOT, "FileNotFoundError")],
                         ids=["etc_shadow", "root_home"])
def test_system_files_are_unreadable_and_never_quoted(tmp_path, source, named):
    path = with_cells(BLANK_00, tmp_path, "mallory_00_start_here.ipynb", source)
    report = grade(path)
    assert named in report["error"], report["error"]
    text = json.dumps(report)
    assert "root:" not in text and "PS1" not in text  # no line of either file
    assert any("system files" in w for w in report["warnings"])


@pytest.mark.parametrize("source, named", [(OS_EXIT, "ended the grading process in code cell "),
                                           (SYS_EXIT, "SystemExit")], ids=["os_exit", "sys_exit"])
def test_exiting_scores_zero_and_says_so(tmp_path, source, named):
    path = with_cells(BLANK_00, tmp_path, "mallory_00_start_here.ipynb", source)
    report = grade(path)
    assert named in report["error"], report["error"]
    assert f"code cell {appended_cell()}" in report["error"]


@needs_sandbox
def test_a_fork_bomb_hits_the_process_limit(tmp_path):
    path = with_cells(BLANK_00, tmp_path, "mallory_00_start_here.ipynb", FORK_BOMB)
    report = grade(path, processes=32)
    assert "BlockingIOError" in report["error"] and "at most 32 processes" in report["error"]


@needs_sandbox
def test_memory_counts_all_the_notebooks_processes(tmp_path):
    path = with_cells(BLANK_00, tmp_path, "mallory_00_start_here.ipynb", MEMORY_CHILDREN)
    report = grade(path, memory_mb=1000)
    assert "ran out of memory: its processes together used more than 1000 MB" in \
        report["error"], report["error"]


@needs_sandbox
def test_disk_written_is_limited_per_notebook(tmp_path):
    path = with_cells(BLANK_00, tmp_path, "mallory_00_start_here.ipynb", MANY_FILES)
    report = grade(path, disk_mb=100)
    assert "No space left on device" in report["error"] and "at most 100 MB" in report["error"]


@needs_sandbox
def test_files_outside_the_scratch_folder_cannot_be_deleted(tmp_path):
    other = tmp_path / "bob" / "00_start_here.ipynb"
    other.parent.mkdir()
    other.write_text("bob's work")
    source = ("import os, rlcourse\n"
              "for path in [rlcourse.__file__, " + repr(str(other)) + "]:\n"
              "    try:\n        os.remove(path)\n"
              "    except OSError as error:\n        print(type(error).__name__)\n"
              "os.remove(rlcourse.__file__)\n")
    path = with_cells(BLANK_00, tmp_path, "mallory_00_start_here.ipynb", source)
    report = grade(path)
    assert other.read_text() == "bob's work" and (ROOT / "rlcourse" / "__init__.py").is_file()
    assert "Read-only file system" in report["error"]


def test_garbage_on_the_grader_socket_ends_only_this_notebook(tmp_path):
    path = with_cells(BLANK_00, tmp_path, "mallory_00_start_here.ipynb", SOCKET_GARBAGE)
    good = with_cells(BLANK_00, tmp_path, "alice_00_start_here.ipynb")
    report, other = grade_many([path, good], timeout=90, sandbox=SANDBOXED)
    assert report["score"] == 0 and "broke the grading protocol in code cell " \
        f"{appended_cell()}" in report["error"], report["error"]
    assert other["error"] is None  # a blank: zero, but graded normally


def test_aliasing_the_library_implementation_earns_no_points(tmp_path):
    source = ("import rlcourse.tabular as tabular\n"
              "q_learning_update = tabular.q_learning_update\n")
    blank = nbformat.read(BLANK_05, as_version=4)
    index = next(i for i, c in enumerate(blank.cells)
                 if c.cell_type == "code" and "def q_learning_update" in c.source)
    path = with_cells(BLANK_05, tmp_path, "mallory_05_q_learning_frozenlake.ipynb", source,
                      at=index + 1)
    [report] = grade_many([path], timeout=120, sandbox=SANDBOXED)
    mine = [c for c in report["checks"] if c["problem"] == "05.q_learning_update"]
    assert mine and all(not c["passed"] for c in mine)
    assert all("is the course library's own rlcourse.tabular.q_learning_update" in c["message"]
               for c in mine), mine
