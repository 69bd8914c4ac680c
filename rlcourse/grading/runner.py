"""``rlcourse grade``: run student notebooks in a sandbox and mark them in this process.

For each submission, when its turn comes (never all at once in memory):

1. read and validate the notebook, find its exercise (``metadata.rlcourse.exercise``
   written by ``rlcourse exercises build``, else the ``NN_name`` in its file name);
2. read its source here (`rlcourse.grading.analysis`): declared library equivalents, and
   tampering with the grading;
3. start a student process in the sandbox (`rlcourse.grading.sandbox`) and have it run the
   code cells one by one (`rlcourse.grading.student`);
4. run every check, visible and hidden, HERE, with the student's object replaced by a
   proxy: calling it runs the student's code in the student process on the arguments the
   check chose, sent as data, and brings back data (`rlcourse.grading.protocol`,
   `rlcourse.grading.client`). Verdicts and points are decided only in this process,
   which the submission never ran in and which never runs anything the student process
   sends.

`grade_many` grades a batch, in parallel with ``jobs`` > 1 (one worker process per job,
forked from this one after the checks are imported, each with its own sandbox uid), and
hands each report to ``on_report`` as soon as it is known.
"""

import json
import multiprocessing
import os
import re
import signal
import time
from pathlib import Path

import nbformat

from rlcourse.grading import analysis, sandbox
from rlcourse.grading import exercises as known_exercises
from rlcourse.grading.core import clean_message
from rlcourse.grading.protocol import ProtocolError, StudentError, StudentGone, StudentTimeout

ENDED = (StudentGone, StudentTimeout, ProtocolError)   # the student process is done for

EXPECTED_FAILURES = ("NotImplementedError", "CheckFailed", "NotImplementedYet")
ENOSPC, EDQUOT, EFBIG, EAGAIN = 28, 122, 27, 11


class SandboxUnavailable(RuntimeError):
    """No working sandbox, and the instructor did not pass --no-sandbox."""


def sandbox_status():
    """``(available, reason)``: can notebooks run in the sandbox on this machine?"""
    return sandbox.available()


def display_path(path) -> str:
    """The path as text; bytes that are not UTF-8 are written as ``\\xNN``."""
    return os.fsencode(str(path)).decode("utf-8", "backslashreplace")


def load_submission(path: Path):
    """``(notebook, error)``: the parsed notebook, or why it cannot be graded."""
    try:
        raw = Path(path).read_bytes()
    except OSError as error:
        return None, f"cannot read the file: {error.strerror}"
    try:
        text = raw.decode("utf-8")
        data = json.loads(text)
    except UnicodeDecodeError:
        return None, "not a notebook: the file is not UTF-8 text"
    except json.JSONDecodeError as error:
        return None, (f"not a notebook: the file is not valid JSON (line {error.lineno}, "
                      f"column {error.colno}: {error.msg}); was it saved from Jupyter?")
    del raw
    if not isinstance(data, dict) or "cells" not in data and "worksheets" not in data:
        return None, "not a notebook: the JSON has no cells"
    version = data.get("nbformat")
    if version != 4:
        return None, (f"unsupported notebook format (nbformat {version!r}); open it in "
                      "JupyterLab and save it again, which writes nbformat 4")
    try:
        from nbformat.v4.rwbase import rejoin_lines, strip_transient

        notebook = strip_transient(rejoin_lines(nbformat.from_dict(data)))
        nbformat.validate(notebook)
    except Exception as error:  # nbformat raises several types for malformed notebooks
        message = str(error).splitlines()[0][:200]
        return None, f"not a valid notebook: {message}"
    return notebook, None


def identify_exercise(notebook, path: Path):
    """The exercise id of a submission, or None."""
    known = known_exercises()
    meta = notebook.metadata.get("rlcourse", {})
    if isinstance(meta, dict) and meta.get("exercise") in known:
        return meta["exercise"]
    stem = display_path(Path(path).stem).lower()
    matches = [exercise_id for exercise_id in known if exercise_id in stem]
    if matches:
        return max(matches, key=len)
    number = re.search(r"(?<!\d)(\d\d)(?!\d)", stem)
    by_number = [e for e in known if number and e.startswith(number.group(1) + "_")]
    return by_number[0] if len(by_number) == 1 else None


# --- one notebook ----------------------------------------------------------------------------

def new_report(path, sandboxed, note):
    return {"path": display_path(path), "exercise": None, "score": 0, "max_score": 0,
            "error": None, "checks": [], "answers": {}, "warnings": [],
            "sandboxed": sandboxed, "sandbox_note": note, "seconds": 0.0,
            "cell_seconds": 0.0}


def grade_notebook(path, *, timeout=120.0, memory_mb=4096, sandbox_on=True, slot=0,
                   processes=64, disk_mb=256):
    """The report of one submission (see `rlcourse.grading.report`)."""
    start = time.perf_counter()
    note = None if sandbox_on else ("not sandboxed: --no-sandbox was given, so the notebook "
                                    "could read and change anything the grader's user can")
    report = new_report(path, sandbox_on, note)
    notebook, error = load_submission(Path(path))
    if error:
        report["error"] = error
        return _done(report, start)
    exercise_id = identify_exercise(notebook, Path(path))
    if exercise_id is None:
        report["error"] = ("cannot tell which exercise this is: it has no rlcourse metadata "
                           "and its file name has no exercise name such as 01_bandits; rename "
                           f"it (known: {', '.join(known_exercises())})")
        return _done(report, start)
    exercise = known_exercises()[exercise_id]
    report.update(exercise=exercise_id, max_score=exercise.max_score)
    report["answers"] = analysis.written_answers(notebook)
    checks = [(f"{c.problem}: {c.name}", c) for c in exercise.checks]
    report["checks"] = [{"name": name, "problem": c.problem, "points": c.points,
                         "hidden": c.hidden, "passed": False, "message": "not run"}
                        for name, c in checks]
    cells = [cell.source for cell in notebook.cells if cell.cell_type == "code"]
    del notebook
    trees = analysis.parse(cells)
    library = analysis.library_use(trees, exercise.library)
    findings = analysis.tampering(trees)
    del trees
    grading_tampering = [f for f in findings if f["grading"]]
    report["warnings"] = [f"code cell {f['cell']}, line {f['line']}: {f['what']}"
                          for f in findings if not f["grading"]]

    session = _Session(cells, exercise.library, timeout=timeout, memory_mb=memory_mb,
                       sandboxed=sandbox_on, slot=slot, processes=processes, disk_mb=disk_mb)
    cpu = time.process_time()
    try:
        failure = session.run_cells()
        if failure is None:
            failure = _run_checks(session, checks, report, library)
            report["student_cpu_s"] = session.student_cpu()
    finally:
        session.close()
    report["cell_seconds"] = round(session.cell_seconds, 4)
    report["cell_cpu_s"] = round(session.cell_cpu, 4)
    report["grader_cpu_s"] = round(time.process_time() - cpu, 4)
    if failure:
        report["error"] = failure
        for item in report["checks"]:
            if item["message"] == "not run":
                item["message"] = "not run (see the error)"
    if grading_tampering:
        # what it replaced first: that is what changes a verdict in an unsandboxed grader
        ordered = sorted(grading_tampering, key=lambda f: not f["what"].startswith("replaced"))
        listed = "; ".join(f"{f['what']} (code cell {f['cell']}, line {f['line']})"
                           for f in ordered[:3])
        more = f"; and {len(ordered) - 3} more" if len(ordered) > 3 else ""
        report["error"] = f"tampering: the notebook {listed}{more}; it gets no marks"
        besides = failure or _cell_error(session.cell_errors, memory_mb, disk_mb, processes)
        if besides:
            report["error"] += f". Besides, {besides.replace('the notebook ', 'it ', 1)}"
        for item in report["checks"]:
            item["passed"] = False
            item["message"] = "not counted: the notebook tampers with the grading"
    elif not failure:
        report["error"] = _cell_error(session.cell_errors, memory_mb, disk_mb, processes)
    report["score"] = sum(item["points"] for item in report["checks"] if item["passed"])
    return _done(report, start)


def _done(report, start):
    report["seconds"] = round(time.perf_counter() - start, 4)
    return report


def _run_checks(session, checks, report, library):
    """Run every check; return an error for the report when the student process failed."""
    items = {item["name"]: item for item in report["checks"]}
    objects, tripped = {}, {}
    for name, check in checks:
        item = items[name]
        problem = check.problem
        if problem in library:
            qualified, how = library[problem]
            verb = "is" if how == "is" else "calls"
            item["message"] = (f"no points: your `{problem.split('.', 1)[1]}` {verb} the course "
                               f"library's own {qualified}; the exercise asks you to write it "
                               "yourself")
            continue
        if problem not in objects:
            try:
                objects[problem] = session.lookup(problem.split(".", 1)[1])
            except ENDED as error:
                return session.failure(error, f"looking up `{problem.split('.', 1)[1]}`")
            except StudentError as error:
                objects[problem] = f"the notebook's `{problem.split('.', 1)[1]}` could not be " \
                                   f"sent to the grader ({type(error).__name__}: " \
                                   f"{_first_line(error)}): does the notebook change numpy or " \
                                   "the modules it imported?"
        found = objects[problem]
        if isinstance(found, str):
            item["message"] = found
            continue
        if found is None:
            item["message"] = (f"no `{problem.split('.', 1)[1]}` is defined in the notebook: did "
                               "you rename it or not run its cell?")
            continue
        obj, library_name = found
        if library_name:
            tripped.setdefault(problem, library_name)
        session.connection.library_calls.clear()
        calls = session.connection.requests
        try:
            outcome = check.outcome(obj)
        except ENDED as error:
            return session.failure(error, f"the check {name}")
        if session.connection.library_calls:
            tripped.setdefault(problem, sorted(session.connection.library_calls)[0])
        item["calls"] = session.connection.requests - calls  # round trips to the student
        item["passed"] = bool(outcome["passed"])
        item["message"] = outcome["message"][:1000]
        if outcome["blame"] == "check":
            item["check_error"] = True
    for problem, qualified in tripped.items():
        for item in report["checks"]:
            if item["problem"] == problem:
                item["passed"] = False
                item["message"] = (f"no points: your `{problem.split('.', 1)[1]}` calls the "
                                   f"course library's own {qualified}; the exercise asks you "
                                   "to write it yourself")
    return None


def _cell_error(cell_errors, memory_mb, disk_mb, processes):
    unexpected = [e for e in cell_errors if e["type"] not in EXPECTED_FAILURES]
    if not unexpected:
        return None
    first = unexpected[0]
    message = f"{first['type']}: {first['message']}"
    if first["type"] == "MemoryError":
        message = f"MemoryError (the memory limit is {memory_mb} MB)"
    elif first.get("errno") == EFBIG or "File too large" in message:
        message = f"{message} (each file and the output are limited to 64 MB)"
    elif first.get("errno") in (ENOSPC, EDQUOT):
        message = f"{message} (the notebook may write at most {disk_mb} MB)"
    elif first.get("errno") == EAGAIN and first["type"] == "BlockingIOError":
        message = f"{message} (the notebook may run at most {processes} processes)"
    elif first["type"] == "PermissionError" or first.get("errno") in (13, 30):
        message = (f"{message} (in the sandbox a notebook reads only the Python installation "
                   "and writes only its own folder)")
    where = f" (line {first['line']})" if first.get("line") and first.get("cell") == \
        first["index"] + 1 else ""
    text = f"code cell {first['index'] + 1} raised {message}{where}"
    if len(unexpected) > 1:
        text += f" (and {len(unexpected) - 1} more cells raised errors)"
    return text


class _Session:
    """The grader's side of one student process."""

    def __init__(self, cells, equivalents, *, timeout, memory_mb, sandboxed, slot,
                 processes, disk_mb):
        from rlcourse.grading import client, protocol

        self.cells, self.timeout, self.memory_mb = cells, timeout, memory_mb
        self.disk_mb = disk_mb
        self.cell_errors, self.cell_seconds, self.cell_cpu, self.where = [], 0.0, 0.0, ""
        self.process = sandbox.start(timeout=timeout, memory_mb=memory_mb,
                                     processes=processes, disk_mb=disk_mb,
                                     sandboxed=sandboxed, slot=slot)
        self.connection = client.Connection(protocol.Channel(self.process.sock),
                                            deadline=time.monotonic() + timeout)
        self.equivalents = {k: list(v) for k, v in equivalents.items()}

    def run_cells(self):
        """Run the notebook's code cells; None, or the error that stopped them."""
        try:
            self.connection.request("job", (self.cells, self.equivalents))
        except ENDED as error:
            return self.failure(error, "while starting Python")
        except StudentError as error:
            return f"the grading process could not start: {error}"
        for index in range(len(self.cells)):
            self.where = f"in code cell {index + 1}"
            try:
                outcome = self.connection.request("run_cell", index)
            except ENDED as error:
                return self.failure(error, self.where)
            except StudentError as error:  # the cell runner itself broke
                self.cell_errors.append({"index": index, "type": "RuntimeError",
                                         "message": clean_message(str(error))[:200]})
                continue
            if not isinstance(outcome, dict):
                return "the grading process sent a malformed answer"
            self.cell_seconds += _seconds(outcome.get("seconds"))
            self.cell_cpu += _seconds(outcome.get("cpu"))
            error = outcome.get("error")
            if isinstance(error, dict):
                self.cell_errors.append({
                    "index": index, "type": str(error.get("type", "Error"))[:60],
                    "message": _first_line(error.get("message", "")),
                    "errno": error.get("errno") if isinstance(error.get("errno"), int) else None,
                    "cell": error.get("cell"), "line": error.get("line")})
        self.where = "while running the checks"
        return None

    def student_cpu(self):
        """CPU seconds the student process has used (as it says), or None."""
        try:
            return round(_seconds(self.connection.request("stats")["cpu"]), 4)
        except Exception:  # noqa: BLE001  (only a measurement)
            return None

    def lookup(self, name):
        """``(object, library name or None)`` from the notebook's namespace, or None."""
        from rlcourse.grading.client import wrap

        found = self.connection.request("lookup", name)
        if type(found) is not dict or found.get("missing") is True:
            return None
        library = found.get("library")
        return wrap(self.connection, found.get("value")), \
            (library[:200] if type(library) is str else None)

    def failure(self, error, where):
        where = where if where.startswith(("in ", "while")) else f"while running {where}"
        if isinstance(error, StudentTimeout):
            self.process.kill()
            return f"timed out after {self.timeout:g} s {where}"
        if isinstance(error, ProtocolError):
            self.process.kill()
            return (f"the notebook broke the grading protocol {where} ({error}): it sent the "
                    "grader something other than the answer to its question; it gets no "
                    "marks for what was not checked")
        time.sleep(0.05)  # let the watchdog or the exit status settle
        if self.process.memory_exceeded:
            return (f"ran out of memory: its processes together used more than "
                    f"{self.memory_mb} MB {where}")
        if "MemoryError" in self.process.stderr_tail():
            return f"ran out of memory (limit {self.memory_mb} MB) {where}"
        if "closed the connection" not in str(error):
            return (f"the notebook broke its connection to the grader {where} ({error}): does "
                    "it write to files or sockets it did not open?")
        return (f"the notebook ended the grading process {where} "
                f"({self.process.status()}): does it call sys.exit(), os._exit() or crash "
                "Python?")

    def close(self):
        try:
            if self.process.poll() is None:
                self.connection.channel.send({"op": "bye", "n": 0, "a": None})
        except OSError:
            pass
        self.process.close()


def _seconds(value):
    """A duration the student process reported, as a float (0 for anything else)."""
    if type(value) not in (int, float) or not 0 <= value < 1e7:
        return 0.0
    return float(value)


def _first_line(text, limit=200):
    text = clean_message(str(text or "")).strip()
    line = text.splitlines()[0] if text else ""
    return line if len(line) <= limit else line[:limit] + "..."


# --- a batch ---------------------------------------------------------------------------------

def check_sandbox(sandbox_on):
    """Raise `SandboxUnavailable` (with how to install bubblewrap) when it is wanted and
    does not work here."""
    if not sandbox_on:
        return
    ok, reason = sandbox.available()
    if not ok:
        raise SandboxUnavailable(f"no working sandbox: {reason}. To grade safely, "
                                 f"{sandbox.INSTALL_HINT}")


def grade_many(paths, timeout=120.0, memory_mb=4096, sandbox=True, jobs=1, on_report=None,
               processes=64, disk_mb=256):
    """Grade every notebook in `paths`; the reports in order. ``on_report(index, report)``
    is called as soon as each is known. Never raises for a broken or hostile submission;
    raises `SandboxUnavailable` before anything runs when `sandbox` is asked for and does
    not work here."""
    paths = [Path(p) for p in paths]
    check_sandbox(sandbox)
    known_exercises()  # import the checks (and torch) once, before any worker is forked
    options = dict(timeout=timeout, memory_mb=memory_mb, sandbox_on=sandbox,
                   processes=processes, disk_mb=disk_mb)
    reports = [None] * len(paths)

    def deliver(index, report):
        reports[index] = report
        if on_report is not None:
            on_report(index, report)

    jobs = max(1, min(int(jobs), len(paths)))
    if jobs == 1:
        for index, path in enumerate(paths):
            deliver(index, grade_notebook(path, slot=0, **options))
    else:
        _parallel(paths, jobs, options, deliver)
    return reports


def _parallel(paths, jobs, options, deliver):
    context = multiprocessing.get_context("fork")
    tasks, results = context.SimpleQueue(), context.SimpleQueue()
    for index, path in enumerate(paths):
        tasks.put((index, str(path)))
    for _ in range(jobs):
        tasks.put(None)
    workers = [context.Process(target=_worker, args=(slot, tasks, results, options),
                               daemon=True) for slot in range(jobs)]
    for worker in workers:
        worker.start()
    try:
        done = 0
        while done < len(paths):
            index, report = results.get()
            done += 1
            deliver(index, report)
    finally:
        for worker in workers:
            if worker.is_alive():
                worker.kill()
        for worker in workers:
            worker.join(timeout=10)


def _worker(slot, tasks, results, options):
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the batch
    sandbox._zygotes.clear()  # the parent's, copied by fork: not ours to use or close
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    while True:
        task = tasks.get()
        if task is None:
            return
        index, path = task
        try:
            report = grade_notebook(Path(path), slot=slot + 1, **options)
        except Exception as error:  # noqa: BLE001  (a grader bug: report it, go on)
            report = new_report(path, options["sandbox_on"], None)
            report["error"] = f"the grader failed on this notebook: {type(error).__name__}: " \
                              f"{error}"
        results.put((index, report))

