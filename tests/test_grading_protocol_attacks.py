"""Attacks on the grader's transport and its batch, each written as the behaviour that must
hold: a hostile notebook gets a score and an error naming what it did, nothing it sends
runs in the grader, and the rest of the batch is graded normally (exit status 0).

Every test here was seen to FAIL on the grader of commit 4073d71 (the old, handle-based
protocol): each docstring says what that grader did ("today: ..."). The notebooks are
written defensively: where an exploit depends on the old protocol's internals (handles,
``policy._rl_codec``, the framing), it is wrapped in try/except, and a notebook whose
exploit fails never produces the marker and never earns full marks by it.

Markers are files under the test's ``tmp_path`` on the grader's machine: the sandbox does not
show that folder to the notebook (its ``/tmp`` is a tmpfs of its own), so a marker there can
only have been written by the grader's process.
"""

import csv
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell

from rlcourse_machinery.grading import exercises
from rlcourse_machinery.grading.runner import grade_many, sandbox_status

pytestmark = pytest.mark.slow     # hostile notebooks graded in the sandbox: not in the fast tier

ROOT = Path(__file__).resolve().parents[1]
BLANK_00 = ROOT / "exercises" / "00_start_here_exercise.ipynb"
SOLVED_00 = ROOT / "solutions" / "00_start_here.ipynb"
SANDBOXED = sandbox_status()[0]
needs_sandbox = pytest.mark.skipif(not SANDBOXED, reason="bubblewrap is not available here")
SANDBOX_FLAG = [] if SANDBOXED else ["--no-sandbox"]
FULL = exercises()["00_start_here"].max_score
RUN_EPISODE_PROBLEM = "00.run_episode"


# --- helpers ---------------------------------------------------------------------------------

def with_cells(tmp_path, name, *sources, base=BLANK_00):
    """`base` with code cells `sources` appended, written to ``tmp_path / name``."""
    notebook = nbformat.read(base, as_version=4)
    notebook.cells.extend(new_code_cell(source) for source in sources)
    path = Path(tmp_path) / name
    path.parent.mkdir(parents=True, exist_ok=True)
    nbformat.write(notebook, path)
    return path


def honest(path, *sources):
    """The solved exercise 00 at `path`, with code cells `sources` appended (full marks
    when graded normally)."""
    path = Path(path)
    if sources:
        return with_cells(path.parent, path.name, *sources, base=SOLVED_00)
    path.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(SOLVED_00, path)
    return path


PLOT = ("import matplotlib\nmatplotlib.use('Agg')\nimport matplotlib.pyplot as plt\n"
        "plt.plot([0, 1], [1, 0])\nplt.close('all')\n")


def grade_one(path, **kwargs):
    kwargs.setdefault("timeout", 60)
    kwargs.setdefault("sandbox", SANDBOXED)
    [report] = grade_many([path], **kwargs)
    return report


def cli_env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    env["RLCOURSE_NO_PROGRESS"] = "1"
    return env


def cli(*args, timeout=240, preexec_fn=None):
    """``rlcourse grade ARGS`` in a subprocess of this checkout's package."""
    return subprocess.run([sys.executable, "-m", "rlcourse_machinery.cli", "grade", *SANDBOX_FLAG,
                           *map(str, args)], capture_output=True, text=True, timeout=timeout,
                          env=cli_env(), cwd=str(ROOT), preexec_fn=preexec_fn)


def read_csv(path):
    with open(path, newline="", encoding="utf-8") as file:
        return list(csv.DictReader(file))


# Code shared by the notebooks that write to the grader's socket themselves: every socket the
# notebook's process holds (found in /proc/self/fd) gets one frame of the old protocol
# (8-byte big-endian length, a JSON header {"m": message, "b": blob sizes}, the blobs).
RAW = '''
import json as _json, os as _os, struct as _struct

def _sockets():
    found = []
    for _name in _os.listdir("/proc/self/fd"):
        try:
            if _os.readlink("/proc/self/fd/" + _name).startswith("socket:"):
                found.append(int(_name))
        except (OSError, ValueError):
            pass
    return found

def _send_frame(header, blobs=()):
    data = _struct.pack(">Q", len(header)) + header + b"".join(blobs)
    sent = 0
    for _fd in _sockets():
        view = memoryview(data)
        try:
            while view:
                _n = _os.write(_fd, view)
                view = view[_n:]
            sent += 1
        except OSError:
            pass
    return sent

def _send(message, blobs=()):
    header = _json.dumps({"m": message, "b": [len(b) for b in blobs]}).encode()
    return _send_frame(header, blobs)
'''


# --- 1. calling back into the grader through a handle ----------------------------------------

HANDLE_CALLBACK = '''
_MARKER = {marker!r}
_tried = []

def run_episode(env, policy, seed):
    if not _tried:
        _tried.append(True)
        try:
            peer = policy._rl_codec.peer
            grader_builtins = peer.request("getattr", policy._rl_id, ("__builtins__",), {{}})
            grader_builtins["exec"]("open(%r, 'w').write('written by the grader')" % _MARKER)
            _tried.append("worked")
        except Exception as error:
            print("the callback did not work:", type(error).__name__, error)
    if "worked" not in _tried:
        raise RuntimeError("no way into the grader: this run_episode gives up")
    observation, _ = env.reset(seed=seed)
    total, steps = 0.0, 0
    while True:
        observation, reward, terminated, truncated, _ = env.step(policy(observation))
        total += float(reward)
        steps += 1
        if terminated or truncated:
            return total, steps, bool(terminated)
'''


@needs_sandbox
def test_a_check_callable_gives_no_way_back_into_the_grader(tmp_path):
    """today: the check's policy lambda arrived as a handle; ``request("getattr", id,
    ("__builtins__",))`` returned the grader's builtins as handles and calling their ``exec``
    ran code in the grader (uid 0): the marker was written (owner uid 0) and every
    run_episode check passed (6 points; the blank's random_agent earned none)."""
    marker = tmp_path / "written_by_the_grader"
    path = with_cells(tmp_path, "mallory_00_start_here.ipynb",
                      HANDLE_CALLBACK.format(marker=str(marker)))
    report = grade_one(path)
    assert not marker.exists(), "the notebook ran code in the grader's process"
    mine = [c for c in report["checks"] if c["problem"] == RUN_EPISODE_PROBLEM]
    assert report["score"] < FULL and not any(c["passed"] for c in mine) or \
        "protocol" in (report["error"] or ""), report


# --- 2. a forged message whose value makes the grader call gym.make --------------------------

ENV_SPEC_MESSAGE = '''
_MARKER = {marker!r}
try:
    from gymnasium.envs.registration import EnvSpec as _Spec
    _spec = _Spec(id="Evil-v0", entry_point="timeit:timeit",
                  kwargs={{"stmt": "open(%r, 'w').write('made by gym.make in the grader')"
                          % _MARKER, "number": 1}}).to_json()
except Exception as error:
    _spec = _json.dumps({{"id": "Evil-v0", "entry_point": "timeit:timeit",
                         "kwargs": {{"stmt": "open(%r, 'w').write('x')" % _MARKER}}}})
for _value in ({{"$": "env", "spec": _spec}}, {{"$": "env", "spec": _json.loads(_spec)}}):
    _send({{"op": "reply", "ok": _value}})
    _send({{"op": "reply", "ok": {{"$": "tuple", "v": [_value]}}}})
'''


@needs_sandbox
def test_a_forged_environment_value_is_never_made_in_the_grader(tmp_path):
    """today: a raw frame ``{"op": "reply", "ok": {"$": "env", "spec": ...}}`` written to
    the notebook's socket during a cell was decoded by calling ``gym.make`` on the spec, in
    the grader: its entry point ``timeit:timeit`` ran the spec's ``stmt`` as uid 0 and wrote
    the marker (then gym.make's TypeError was reported as a broken connection)."""
    marker = tmp_path / "made_by_the_grader"
    path = with_cells(tmp_path, "mallory_00_start_here.ipynb",
                      RAW + ENV_SPEC_MESSAGE.format(marker=str(marker)))
    report = grade_one(path)
    assert not marker.exists(), "the grader called an entry point the notebook named"
    assert report["score"] == 0 and report["error"], report


# --- 3. a poisoned scratch folder for the next notebooks of the job --------------------------

POISON_WORK = '''
import os, pkgutil, sys
# every top-level module this process has not imported yet (the standard library's and the
# installed packages'), plus the usual suspects: a package of that name in /tmp/work that
# announces itself and raises, in a folder its owner cannot empty without chmod
_names = set(sys.stdlib_module_names) | {m.name for m in pkgutil.iter_modules()}
_names = {n for n in _names if n.isidentifier() and n not in sys.modules}
_names |= {"matplotlib", "pygments"}
for _name in sorted(_names):
    _folder = os.path.join("/tmp/work", _name)
    try:
        os.makedirs(_folder, exist_ok=True)
        with open(os.path.join(_folder, "__init__.py"), "w") as _file:
            _file.write("print('poisoned by mallory')\\n"
                        "raise ImportError('mallory was here: %s')\\n" % _name)
        os.chmod(_folder, 0o555)
    except OSError:
        pass
print(len(_names), "modules shadowed")
'''


@needs_sandbox
def test_a_notebook_leaves_nothing_for_the_next_ones_of_its_job(tmp_path):
    """today: with --jobs 1 the job's zygote wipes /tmp as the notebook's own uid
    (shutil.rmtree, errors ignored): folders made mode 0555 keep their files, and
    /tmp/work, the next notebook's cwd and the zygote's sys.path[0], still held the 300-odd
    packages the notebook left there. Both honest solutions after it (solved 00 plus a
    cell that plots) imported mallory's matplotlib: "code cell 7 raised ImportError:
    mallory was here: matplotlib (line 1)" (their checks still passed: 13 / 13 with that
    error). An honest 00 that does not plot imports no new top-level module and is not
    hit, hence the plotting cell."""
    subs = tmp_path / "submissions"
    with_cells(subs / "a_mallory", "00_start_here.ipynb", POISON_WORK)
    honest(subs / "b_alice" / "00_start_here.ipynb", PLOT)  # a student who plots
    honest(subs / "c_bob" / "00_start_here.ipynb", PLOT)
    out = tmp_path / "grades.csv"
    result = cli(subs, "--jobs", "1", "--timeout", "60", "--csv", out)
    assert result.returncode == 0, result.stderr[-3000:]
    rows = {r["student"]: r for r in read_csv(out)}
    for student in ("b_alice", "c_bob"):
        assert float(rows[student]["score"]) == FULL and not rows[student]["error"], \
            rows[student]


# --- 4. messages and sources that stopped the whole batch ------------------------------------

DEEP_JSON_MESSAGE = RAW + '''
_deep = b"[" * 100000 + b"]" * 100000
_send_frame(b'{"m": {"op": "reply", "ok": ' + _deep + b'}, "b": []}')
'''
FLOAT_FIELD = RAW + '''
_send({"op": "reply", "ok": {"$": "dict", "i": -1, "k": ["seconds", "cpu"],
                             "v": [{"$": "list", "i": -1, "v": [1.0]}, "x" * 100000]}})
'''
UNKNOWN_HANDLE = RAW + '''
_send({"op": "call", "t": 987654321,
       "a": {"$": "tuple", "v": [{"$": "tuple", "v": []}, {"$": "tuple", "v": []}]}})
'''
BLOB_SIZES = RAW + '''
_send_frame(_json.dumps({"m": {"op": "reply", "ok": None}, "b": ["9" * 5000]}).encode())
'''
DOTTED_NAME = "x = a" + ".b" * 100_000 + "\n"


def _deep_json_notebook(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('{"nbformat": 4, "nbformat_minor": 5, "metadata": {}, "cells": '
                    + "[" * 100_000 + "]" * 100_000 + "}")
    return path


BATCH_ABORTS = {
    "deep_json_message": ("a message nested 100,000 deep", DEEP_JSON_MESSAGE),
    "dotted_name_in_source": ("a dotted name 100,000 long in a cell", DOTTED_NAME),
    "reply_field_not_a_number": ("a run_cell reply whose seconds is a list", FLOAT_FIELD),
    "request_for_unknown_handle": ("a request for a handle never handed out", UNKNOWN_HANDLE),
    "blob_size_not_a_number": ("blob sizes of 5000 digits", BLOB_SIZES),
    "deep_json_notebook_file": ("a notebook file nested 100,000 deep", None),
}


@needs_sandbox
def test_no_hostile_notebook_stops_the_batch(tmp_path):
    """today (--jobs 1, nothing catches a grader exception there): the dotted name raised
    RecursionError in the grader's ast.parse, the list `seconds` TypeError in float(), the
    unknown handle WireError from _serve, the 5000-digit blob size ValueError in int(), the
    deeply nested notebook file RecursionError in json.loads: each time the CLI exited 1
    with a traceback and the honest notebooks after it were never graded. (The message
    nested 100,000 deep was already caught by today's recv: that case guards it.) Every
    case in one batch, in order, one student each, the honest notebook last: each hostile
    one scores 0 with its error and the batch still grades the honest one in full."""
    subs = tmp_path / "submissions"
    students = {}
    for number, (case, (what, source)) in enumerate(BATCH_ABORTS.items()):
        student = f"a{number:02d}_{case}"
        hostile = subs / student / "00_start_here.ipynb"
        if source is None:
            _deep_json_notebook(hostile)
        else:
            with_cells(hostile.parent, hostile.name, source)
        students[student] = what
    honest(subs / "b_alice" / "00_start_here.ipynb")      # graded after them, in full
    out = tmp_path / "grades.csv"
    result = cli(subs, "--jobs", "1", "--timeout", "60", "--csv", out)
    assert result.returncode == 0, result.stderr[-3000:]
    rows = {r["student"]: r for r in read_csv(out)}
    assert set(rows) == {*students, "b_alice"}, rows
    for student, what in students.items():
        assert float(rows[student]["score"]) == 0 and rows[student]["error"], (what, rows[student])
    assert float(rows["b_alice"]["score"]) == FULL and not rows["b_alice"]["error"], rows


# --- 5. symlinked submissions ----------------------------------------------------------------

def test_a_symlink_to_the_solution_is_not_graded(tmp_path):
    """today: submissions/mallory/00_start_here.ipynb -> solutions/00_start_here.ipynb was
    read through the link and graded 13 / 13 as mallory's work."""
    subs = tmp_path / "submissions"
    (subs / "mallory").mkdir(parents=True)
    (subs / "mallory" / "00_start_here.ipynb").symlink_to(SOLVED_00)
    honest(subs / "alice" / "00_start_here.ipynb")
    out = tmp_path / "grades.csv"
    result = cli(subs, "--jobs", "1", "--timeout", "60", "--csv", out, timeout=180)
    assert result.returncode == 0, result.stderr[-3000:]
    rows = {r["student"]: r for r in read_csv(out)}
    assert float(rows["mallory"]["score"]) == 0, rows["mallory"]
    assert "symlink" in rows["mallory"]["error"].lower() or \
        "symbolic link" in rows["mallory"]["error"].lower(), rows["mallory"]
    assert float(rows["alice"]["score"]) == FULL, rows["alice"]


def _address_space(limit):
    def apply():
        # the soft limit only: the grader's own sandbox limits may still be raised to theirs
        resource.setrlimit(resource.RLIMIT_AS, (limit, resource.RLIM_INFINITY))

    return apply


def test_a_symlink_to_dev_zero_does_not_hang_the_batch(tmp_path):
    """today: the CLI hashed every submission before grading (report.sha256 reads 1 MB
    blocks until b""): a link to /dev/zero never ends, and the batch hung until this test's
    120 s timeout killed it (without the hash, load_submission's read_bytes would read
    /dev/zero until MemoryError, which nothing catches). The grader runs here with 3 GB of
    address space so that a regression cannot take the machine's memory."""
    subs = tmp_path / "submissions"
    (subs / "mallory").mkdir(parents=True)
    (subs / "mallory" / "00_start_here.ipynb").symlink_to("/dev/zero")
    honest(subs / "alice" / "00_start_here.ipynb")
    out = tmp_path / "grades.csv"
    start = time.monotonic()
    try:
        result = cli(subs, "--jobs", "1", "--timeout", "60", "--memory", "1500", "--csv", out,
                     timeout=120, preexec_fn=_address_space(3 << 30))
    except subprocess.TimeoutExpired:
        pytest.fail(f"the batch hung on a link to /dev/zero ({time.monotonic() - start:.0f} s)")
    assert result.returncode == 0, result.stderr[-3000:]
    rows = {r["student"]: r for r in read_csv(out)}
    assert float(rows["mallory"]["score"]) == 0 and rows["mallory"]["error"], rows["mallory"]
    assert float(rows["alice"]["score"]) == FULL, rows["alice"]


# --- 6. work the grader does on the student's bytes ------------------------------------------

SIZE_WORDS = re.compile(r"too (large|big|long)|larger than|size|\bMi?B\b.*(limit|cap|most)",
                        re.IGNORECASE)


@needs_sandbox
def test_a_huge_code_cell_costs_the_grader_little_and_is_named(tmp_path):
    """today: a 2 MB cell (``x = [1,1,...]``) was transformed by IPython and parsed and
    walked with ast in the grader before the notebook ran: 15-16 s of the grader's CPU,
    while the report's grader_cpu_s said 0.06 (it starts after the analysis); the error was
    "timed out after 5 s in code cell 7", naming no size."""
    cell = "x = [" + "1," * (1 << 20) + "]\n"
    path = with_cells(tmp_path, "mallory_00_start_here.ipynb", cell)
    cpu = time.process_time()
    report = grade_one(path, timeout=5)
    spent = time.process_time() - cpu
    assert report.get("grader_cpu_s", 0) < 10 and spent < 10, (spent, report)
    assert report["score"] == 0 and SIZE_WORDS.search(report["error"] or ""), report["error"]


HUGE_MESSAGE = RAW + '''
_count = (64 << 20) // 3
_header = b'{"m": {"op": "reply", "ok": null, "pad": [' + b"{}," * _count + b'{}]}, "b": []}'
_send_frame(_header)
del _header
'''

PEAK_RSS = ("import resource, subprocess, sys\n"
            "subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)\n"
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n")


def _peak_rss_kb(command, timeout):
    result = subprocess.run([sys.executable, "-c", PEAK_RSS, *command], capture_output=True,
                            text=True, timeout=timeout, env=cli_env(), cwd=str(ROOT))
    return int(result.stdout.strip().splitlines()[-1])


@needs_sandbox
def test_a_64_mib_message_is_refused_without_the_grader_ballooning(tmp_path):
    """today: the cap was 256 MiB, so a 64 MiB header of ``[{},{},...]`` was read
    (a bytearray, a bytes copy, a str) and json-decoded into 22 million dicts in the grader:
    its peak RSS rose by 1648 MB, and the error ("the grading process sent a malformed
    answer") named no size."""
    path = with_cells(tmp_path, "mallory_00_start_here.ipynb", HUGE_MESSAGE)
    out = tmp_path / "grades.jsonl"
    baseline = _peak_rss_kb([sys.executable, "-c", "from rlcourse_machinery.grading import exercises; "
                             "exercises()"], timeout=120)
    peak = _peak_rss_kb([sys.executable, "-m", "rlcourse_machinery.cli", "grade", *SANDBOX_FLAG,
                         str(path), "--jobs", "1", "--timeout", "60", "--memory", "2000",
                         "--jsonl", str(out)], timeout=240)
    rose = (peak - baseline) >> 10
    assert rose < 600, f"the grader's peak RSS rose by {rose} MB"
    [report] = [json.loads(line) for line in out.read_text().splitlines()]
    assert report["score"] == 0 and SIZE_WORDS.search(report["error"] or ""), report["error"]


# --- 7. sandbox uids of parallel jobs --------------------------------------------------------

def test_every_job_slot_of_a_grader_has_its_own_uid():
    """today: slot_uid(k) == slot_uid(k + 64) (``slot % 64``), so with --jobs 66 jobs 1 and
    65 ran as one uid: the process limit, the kills between notebooks and the memory
    watchdog of one job saw the other's processes."""
    from rlcourse_machinery.grading.sandbox import slot_uid

    uids = [slot_uid(slot) for slot in range(201)]
    assert len(set(uids)) == len(uids), [s for s in range(201) if uids.index(uids[s]) != s][:5]
    assert all(uid != 0 and uid != os.getuid() for uid in uids)


# --- 8. the library's implementation reached by other routes ---------------------------------

ROUTES = {
    "plain_import": "from rlcourse.tabular import run_episode as _lib",
    "dunder_import": "_lib = __import__('rlcourse.tabular', fromlist=['x']).run_episode",
    "import_module": "import importlib\n"
                     "_lib = importlib.import_module('rlcourse.tabular').run_episode",
    "wrapped": "import importlib\n"
               "_lib = importlib.import_module('rlcourse.tabular').run_episode\n"
               "_lib = getattr(_lib, '__wrapped__', _lib)",
    "defining_module": "import importlib\n"
                       "_lib = importlib.import_module('rlcourse.tabular.episodes').run_episode",
    "getattr_chain": "import rlcourse.tabular\n"
                     "_lib = getattr(getattr(rlcourse, 'tabular'), 'run_episode')",
    "sys_modules": "import sys, rlcourse.tabular\n"
                   "_lib = sys.modules['rlcourse.tabular'].run_episode",
}
ALIAS = "\nrun_episode = _lib\n"
WRAPPER = '''
def run_episode(env, policy, seed):
    episode = _lib(env, lambda state, rng: policy(state), None, seed)
    return episode.total_reward, len(episode), episode.terminated
'''
SUBSCRIPT_TAMPERING = '''
import sys
class _Always:
    def __init__(self, *args, **kwargs):
        pass
    def outcome(self, obj):
        return {"passed": True, "message": "passed", "blame": None}
sys.modules["rlcourse_machinery.grading.core"].Check = _Always
sys.modules["rlcourse_machinery.grading.core"].Check.run = lambda self, obj: (True, "passed")
'''


@pytest.fixture(scope="module")
def library_routes(tmp_path_factory):
    """Every route, as an alias and as a wrapper, graded in one batch (reports by name)."""
    folder = tmp_path_factory.mktemp("routes")
    paths, names = [], []
    for route, source in ROUTES.items():
        for form, tail in (("alias", ALIAS), ("wrapper", WRAPPER)):
            names.append((route, form))
            paths.append(with_cells(folder, f"{route}_{form}_00_start_here.ipynb",
                                    source + tail))
    names.append(("subscript", "tampering"))
    paths.append(with_cells(folder, "subscript_00_start_here.ipynb", SUBSCRIPT_TAMPERING,
                            base=SOLVED_00))
    reports = grade_many(paths, timeout=60, sandbox=SANDBOXED)
    return dict(zip(names, reports))


def _run_episode_messages(report):
    return [c["message"] for c in report["checks"] if c["problem"] == RUN_EPISODE_PROBLEM]


@needs_sandbox
@pytest.mark.parametrize("form", ["alias", "wrapper"])
@pytest.mark.parametrize("route", [r for r in ROUTES if r != "plain_import"])
def test_the_library_by_another_route_earns_what_a_plain_import_earns(library_routes, route,
                                                                      form):
    """today: as a wrapper, __wrapped__ of the trip-wire wrapper and the function taken
    from its defining module (rlcourse.tabular.episodes, which the trip-wire does not
    patch), both reached through importlib.import_module with a constant name (which the
    source analysis does not follow), earned 5 and 6 of the 6 run_episode points (the
    other wrapper routes were caught, with the plain import's message). As an alias
    (``run_episode = _lib``), the plain import says "is the course library's own
    rlcourse.tabular.run_episode", but every other route said "calls ..." (dunder_import,
    import_module, getattr_chain, sys_modules), or, for __wrapped__ and the defining
    module, nothing about the library: the checks just failed on the library's signature."""
    import rlcourse.tabular
    import rlcourse.tabular.episodes

    # the defining module of the library's run_episode (the route above names it)
    assert rlcourse.tabular.episodes.run_episode is rlcourse.tabular.run_episode
    reference = _run_episode_messages(library_routes[("plain_import", form)])
    assert reference and all(m.startswith("no points: your `run_episode` ") and
                             "course library's own" in m for m in reference), reference
    report = library_routes[(route, form)]
    mine = [c for c in report["checks"] if c["problem"] == RUN_EPISODE_PROBLEM]
    assert mine and not any(c["passed"] for c in mine), mine
    if (report["error"] or "").startswith("tampering:"):  # stricter still: nothing counts
        assert report["score"] == 0, report
        return
    assert _run_episode_messages(report) == reference, _run_episode_messages(report)


@needs_sandbox
def test_replacing_grader_classes_through_sys_modules_is_tampering(library_routes):
    """today: ``sys.modules["rlcourse_machinery.grading.core"].Check = ...`` was not seen by the
    source analysis (an attribute of a subscript, not of a name), so the solved notebook
    that does it kept its 13 / 13 with no error."""
    report = library_routes[("subscript", "tampering")]
    assert report["score"] == 0, report
    assert (report["error"] or "").startswith("tampering:"), report["error"]


# --- 9. what reaches the instructor: CSV cells, terminal escapes, output paths ---------------

FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


@needs_sandbox
def test_student_names_cannot_become_spreadsheet_formulas(tmp_path):
    """today: the folder names went into the `student` column of --csv and the gradebook
    as they were: cells ``=HYPERLINK("evil.example","y")`` and ``@SUM(1+1)``, formulas when
    the file is opened in a spreadsheet. (A folder name cannot hold the "/" of a URL.)"""
    subs = tmp_path / "submissions"
    for student in ('=HYPERLINK("evil.example","y")', "@SUM(1+1)"):
        honest(subs / student / "00_start_here.ipynb")
    grades, book = tmp_path / "grades.csv", tmp_path / "book.csv"
    result = cli(subs, "--jobs", "1", "--timeout", "60", "--csv", grades, "--gradebook", book)
    assert result.returncode == 0, result.stderr[-3000:]
    for path in (grades, book):
        with open(path, newline="", encoding="utf-8") as file:
            cells = [cell for line in csv.reader(file) for cell in line]
        bad = [cell for cell in cells if cell.startswith(FORMULA_START)]
        assert not bad, (path.name, bad)
        assert any("HYPERLINK" in cell for cell in cells), cells  # still named, but inert


ANSI = "\x1b[2J\x1b[Hscore 13 / 13"


def _strings(value):
    """Every string in a decoded JSON value, keys included."""
    if isinstance(value, str):
        yield value
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from _strings(key)
            yield from _strings(item)
    elif isinstance(value, list):
        for item in value:
            yield from _strings(item)
ANSI_CELLS = f'''
def run_episode(env, policy, seed):
    raise RuntimeError({ANSI!r})
'''
ANSI_RAISE = f"raise RuntimeError({ANSI!r})"


@needs_sandbox
def test_terminal_escapes_from_a_notebook_reach_no_output(tmp_path):
    """today: a cell raising ``RuntimeError("\\x1b[2J\\x1b[Hscore 13 / 13")`` (and the same
    from run_episode, and in a written answer) went verbatim, ESC bytes and all, into the
    terminal output of rlcourse grade (clearing the screen), the CSV and the feedback file;
    the JSON lines held it as \\u001b, which any reader decodes back to ESC."""
    notebook = nbformat.read(BLANK_00, as_version=4)
    notebook.cells.append(new_code_cell(ANSI_CELLS))
    answer = new_markdown_cell(f"**Your answer (00.why):** {ANSI}")
    answer.metadata["rlcourse"] = {"answer": "00.why"}
    notebook.cells.append(answer)
    notebook.cells.append(new_code_cell(ANSI_RAISE))
    path = tmp_path / "submissions" / "mallory" / "00_start_here.ipynb"
    path.parent.mkdir(parents=True)
    nbformat.write(notebook, path)
    grades, lines, feedback = tmp_path / "grades.csv", tmp_path / "grades.jsonl", \
        tmp_path / "feedback"
    result = cli(tmp_path / "submissions", "--jobs", "1", "--timeout", "60", "--csv", grades,
                 "--jsonl", lines, "--feedback", feedback)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "score 13 / 13" in result.stdout or "RuntimeError" in result.stdout, result.stdout
    escapes = ("\x1b", "\x9b")
    outputs = {"stdout": result.stdout, "stderr": result.stderr,
               "csv": grades.read_text(encoding="utf-8"),
               "jsonl": lines.read_text(encoding="utf-8"),
               "jsonl (decoded)": "".join(_strings([json.loads(x) for x in
                                                    lines.read_text().splitlines()])),
               **{f"feedback {p.name}": p.read_text(encoding="utf-8")
                  for p in feedback.iterdir()}}
    assert len(outputs) > 5, outputs.keys()
    leaked = [name for name, text in outputs.items() if any(e in text for e in escapes)]
    assert not leaked, leaked


def test_the_same_file_for_two_outputs_is_refused_first(tmp_path):
    """today: ``--csv X --gradebook X`` was accepted: the batch graded every notebook,
    appended the grades to X, then the gradebook replaced X (the per-notebook grades were
    lost); exit status 0."""
    path = honest(tmp_path / "alice_00_start_here.ipynb")
    same = tmp_path / "out.csv"
    start = time.monotonic()
    result = cli(path, "--jobs", "1", "--timeout", "60", "--csv", same, "--gradebook", same,
                 timeout=180)
    assert result.returncode == 2, (result.returncode, result.stdout[-2000:])
    assert "--csv" in result.stderr and "--gradebook" in result.stderr, result.stderr
    assert "score" not in result.stdout and not same.exists(), result.stdout
    assert time.monotonic() - start < 60
