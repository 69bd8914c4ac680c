"""``rlcourse grade``: run student notebooks in a sandbox and mark them in this process.

For each submission, when its turn comes (never all at once in memory):

1. read and validate the notebook, find its exercise (``metadata.rlcourse.exercise``
   written by ``rlcourse exercises build``, else the ``NN_name`` in its file name);
2. read its source here (`rlcourse_machinery.grading.analysis`): declared library equivalents, and
   tampering with the grading;
3. start a student process in the sandbox (`rlcourse_machinery.grading.sandbox`) and have it run the
   code cells one by one (`rlcourse_machinery.grading.student`);
4. run every check, visible and hidden, HERE, with the student's object replaced by a
   proxy: calling it runs the student's code in the student process on the arguments the
   check chose, sent as data, and brings back data (`rlcourse_machinery.grading.protocol`,
   `rlcourse_machinery.grading.client`). Verdicts and points are decided only in this process,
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

from rlcourse_machinery.grading import analysis, sandbox
from rlcourse_machinery.grading import sandbox as sandbox_module   # `sandbox` is also an argument below
from rlcourse_machinery.grading import exercises as known_exercises
from rlcourse_machinery.grading.core import clean_message, first_line
from rlcourse_machinery.grading.protocol import (ProtocolError, StudentError, StudentGone,
                                                 StudentTimeout)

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


MAX_NOTEBOOK_BYTES = 16 * 2**20   # per submission; the largest solution is under 200 KB
MAX_CELLS = 10_000                 # the solutions have under 100


class Unreadable(Exception):
    """A submission the grader does not read; the message (for its report) says why."""


def read_submission(path, limit=None) -> bytes:
    """The bytes of `path`: a regular file, not a symbolic link, of at most `limit` bytes
    (default `MAX_NOTEBOOK_BYTES`); else raises `Unreadable`. A symbolic link (to
    solutions/, say) is not the student's own work, a FIFO or a device (/dev/zero) would
    block or never end, a huge file would cost the grader its memory: so lstat first, the
    size before any read, O_NOFOLLOW and O_NONBLOCK on open, the same file again on the
    open descriptor, and the read itself bounded (a file may grow meanwhile)."""
    limit = MAX_NOTEBOOK_BYTES if limit is None else limit
    try:
        before = os.lstat(path)
    except OSError as error:
        raise Unreadable(f"cannot read the file: {error.strerror}") from None
    _check_file(before, path, limit)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as error:
        raise Unreadable(f"cannot read the file: {error.strerror}") from None
    chunks, size = [], 0
    try:
        now = os.fstat(fd)
        if (now.st_dev, now.st_ino) != (before.st_dev, before.st_ino):
            raise Unreadable("not graded: the file was replaced while it was opened")
        _check_file(now, path, limit)
        while size <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as error:
        raise Unreadable(f"cannot read the file: {error.strerror}") from None
    finally:
        os.close(fd)
    if size > limit:
        raise Unreadable(_too_large(f"more than {limit:,}", limit))
    return b"".join(chunks)


def _check_file(info, path, limit):
    """Raise `Unreadable` unless `info` (an lstat or fstat) is a regular file within `limit`."""
    import stat

    if stat.S_ISLNK(info.st_mode):
        try:
            target = f" (to {display_path(os.readlink(path))[:200]})"
        except OSError:
            target = ""
        raise Unreadable(f"not graded: the file is a symbolic link{target}, not the "
                         "student's own file")
    if not stat.S_ISREG(info.st_mode):
        kinds = [(stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                 (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"),
                 (stat.S_ISDIR, "a folder")]
        kind = next((name for test, name in kinds if test(info.st_mode)), "something else")
        raise Unreadable(f"not graded: it is not a regular file but {kind}")
    if info.st_size > limit:
        raise Unreadable(_too_large(f"{info.st_size:,}", limit))


def _too_large(size, limit):
    cap = f"{limit // 2**20} MB ({limit:,} bytes)" if limit >= 2**20 else f"{limit:,} bytes"
    return (f"not graded: the file is {size} bytes; the grader reads notebooks of at most "
            f"{cap} (MAX_NOTEBOOK_BYTES): are large outputs or data saved in it?")


def load_submission(path: Path):
    """``(notebook, error)``: the parsed notebook, or why it cannot be graded. The file is
    read bounded (`read_submission`); its saved outputs are dropped before validation
    (the cells run afresh, so they are never graded, and validating a million of them
    would cost the grader seconds)."""
    try:
        raw = read_submission(path)
    except Unreadable as error:
        return None, str(error)
    try:
        text = raw.decode("utf-8")
        data = json.loads(text)
    except UnicodeDecodeError:
        return None, "not a notebook: the file is not UTF-8 text"
    except json.JSONDecodeError as error:
        return None, (f"not a notebook: the file is not valid JSON (line {error.lineno}, "
                      f"column {error.colno}: {error.msg}); was it saved from Jupyter?")
    except RecursionError:
        return None, "not a notebook: its JSON is nested too deeply; was it saved from Jupyter?"
    del raw, text
    if not isinstance(data, dict) or "cells" not in data and "worksheets" not in data:
        return None, "not a notebook: the JSON has no cells"
    version = data.get("nbformat")
    if version != 4:
        return None, (f"unsupported notebook format (nbformat {version!r}); open it in "
                      "JupyterLab and save it again, which writes nbformat 4")
    cells = data.get("cells")
    if isinstance(cells, list) and len(cells) > MAX_CELLS:
        return None, (f"not graded: the notebook has {len(cells):,} cells; the grader reads "
                      f"notebooks of at most {MAX_CELLS:,}")
    for cell in cells if isinstance(cells, list) else []:
        if isinstance(cell, dict) and cell.get("cell_type") == "code":
            cell["outputs"] = []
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


CHECK_TIMEOUT_S = 60.0   # one check's budget: a function that loops forever costs only its own


def grade_notebook(path, *, timeout=120.0, memory_mb=4096, sandbox_on=True, slot=0,
                   processes=64, disk_mb=256, check_timeout=CHECK_TIMEOUT_S):
    """The report of one submission (see `rlcourse_machinery.grading.report`). `timeout`
    bounds the whole notebook, `check_timeout` each check: a check that runs out of its
    budget fails, the student process is started again (its cells rerun) and the next
    check goes on."""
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
    static = analysis.analyse(notebook, exercise.library)  # bounded: see analysis.bounded
    checks = [(f"{c.problem}: {c.name}", c) for c in exercise.checks]
    report["checks"] = [{"name": name, "problem": c.problem, "points": c.points,
                         "hidden": c.hidden, "passed": False, "message": "not run"}
                        for name, c in checks]
    cells = [cell.source for cell in notebook.cells if cell.cell_type == "code"]
    del notebook
    if static["error"]:  # its source could not be analysed within the limits: not run
        report["error"] = static["error"]
        for item in report["checks"]:
            item["message"] = "not run (see the error)"
        return _done(report, start)
    report["answers"], library = static["answers"], static["library"]
    findings = static["findings"]
    grading_tampering = [f for f in findings if f["grading"]]
    report["warnings"] = [f"code cell {f['cell']}, line {f['line']}: {f['what']}"
                          for f in findings if not f["grading"]]

    session = _Session(cells, exercise.library, timeout=timeout, memory_mb=memory_mb,
                       sandboxed=sandbox_on, slot=slot, processes=processes, disk_mb=disk_mb)
    cpu = time.process_time()
    try:
        failure = session.run_cells()
        if failure is None:
            failure = _run_checks(session, checks, report, library, check_timeout)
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


def _run_checks(session, checks, report, library, check_timeout=CHECK_TIMEOUT_S):
    """Run every check, each within `check_timeout` seconds (and the notebook's own limit);
    return an error for the report when the student process failed."""
    items = {item["name"]: item for item in report["checks"]}
    objects, tripped = {}, {}
    for name, check in checks:
        session.connection.deadline = min(session.deadline, time.monotonic() + check_timeout)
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
                                   f"{first_line(error)}): does the notebook change numpy or " \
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
        except StudentTimeout as error:
            if time.monotonic() >= session.deadline - 1:      # the notebook's own limit
                return session.failure(error, f"the check {name}")
            item["message"] = (f"did not finish within this check's {check_timeout:g} s: an "
                               "endless loop, or far more work than the exercise asks? (the "
                               "other checks still ran)")
            objects.clear()                  # they lived in the stopped process
            restarted = session.restart()
            if restarted is not None:
                return restarted
            continue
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
        self.cells, self.timeout, self.memory_mb = cells, timeout, memory_mb
        self.disk_mb = disk_mb
        self.cell_errors, self.cell_seconds, self.cell_cpu, self.where = [], 0.0, 0.0, ""
        self.deadline = time.monotonic() + timeout       # the whole notebook's
        self.options = dict(memory_mb=memory_mb, processes=processes, disk_mb=disk_mb,
                            sandboxed=sandboxed, slot=slot)
        self._start(timeout)
        self.equivalents = {k: list(v) for k, v in equivalents.items()}

    def _start(self, timeout):
        """A student process limited to `timeout` seconds, and its connection."""
        from rlcourse_machinery.grading import client, protocol

        self.process = sandbox.start(timeout=timeout, **self.options)
        self.connection = client.Connection(protocol.Channel(self.process.sock),
                                            deadline=self.deadline)

    def restart(self):
        """A fresh student process with the notebook's cells run again (after a check ran
        out of its time), within what is left of the notebook's limit; None, or the error
        that stopped it."""
        self.process.kill()
        self.process.close()
        left = self.deadline - time.monotonic()
        if left <= 1:
            return f"timed out after {self.timeout:g} s while restarting after a check"
        self._start(left)
        first_errors, self.cell_errors = self.cell_errors, []
        failure = self.run_cells()
        self.cell_errors = first_errors      # the report names the first run's
        return failure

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
                    "message": first_line(error.get("message", "")),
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
        from rlcourse_machinery.grading.client import wrap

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
               processes=64, disk_mb=256, check_timeout=CHECK_TIMEOUT_S):
    """Grade every notebook in `paths`; the reports in order. ``on_report(index, report)``
    is called as soon as each is known. Never raises for a broken or hostile submission;
    raises `SandboxUnavailable` before anything runs when `sandbox` is asked for and does
    not work here."""
    paths = [Path(p) for p in paths]
    sandbox_module.check_jobs(jobs)   # before anything runs: one uid per job
    check_sandbox(sandbox)
    known_exercises()  # import the checks (and torch) once, before any worker is forked
    options = dict(timeout=timeout, memory_mb=memory_mb, sandbox_on=sandbox,
                   processes=processes, disk_mb=disk_mb, check_timeout=check_timeout)
    reports = [None] * len(paths)

    def deliver(index, report):
        reports[index] = report
        if on_report is not None:
            on_report(index, report)

    jobs = max(1, min(int(jobs), len(paths)))
    if jobs == 1:
        for index, path in enumerate(paths):
            deliver(index, _grade_one(path, 0, options))
    else:
        _parallel(paths, jobs, options, deliver)
    return reports


class WorkerDied(RuntimeError):
    """A grading worker process ended, or stopped answering, while it held a notebook."""


STUCK_GRACE_S = 900   # beyond --timeout: the sandbox's start, the analysis (at most 300 s)


def _grade_one(path, slot, options):
    """The report of one notebook whatever goes wrong in the grader: an exception while
    grading it (a grader bug, or a notebook that finds one) becomes that notebook's report
    and the batch goes on; a rerun grades it again (`rlcourse_machinery.grading.report.graded`)."""
    try:
        return grade_notebook(Path(path), slot=slot, **options)
    except (Exception, SystemExit) as error:  # noqa: BLE001  (reported, not raised)
        return _grader_failure(path, options, error)


def _grader_failure(path, options, error):
    from rlcourse_machinery.grading.report import GRADER_FAILURE

    try:
        message = str(error)[:500]
    except Exception:  # noqa: BLE001  (an exception that cannot even be printed)
        message = "?"
    report = new_report(path, options["sandbox_on"], None)
    report["error"] = f"{GRADER_FAILURE}: {type(error).__name__}: {message}"
    return report


def _parallel(paths, jobs, options, deliver):
    """Grade `paths` in `jobs` forked workers. Each worker is handed one notebook at a time
    on its own pipe, so this process knows which notebook each one holds: a worker that
    dies (killed, crashed, out of memory) or holds one notebook past its --timeout by
    `STUCK_GRACE_S` costs only that notebook, whose report says so, and a new worker takes
    its slot."""
    from multiprocessing.connection import wait

    context = multiprocessing.get_context("fork")
    queue = list(enumerate(paths))[::-1]       # popped from the end: in order
    workers, left = {}, len(paths)
    stuck_after = options["timeout"] + STUCK_GRACE_S
    try:
        for slot in range(jobs):
            workers[slot] = _start_worker(context, slot, options, queue)
        while left:
            busy = [w for w in workers.values() if w["index"] is not None]
            soonest = min(w["since"] for w in busy) + stuck_after - time.monotonic()
            ready = wait([w["pipe"] for w in busy] + [w["process"].sentinel for w in busy],
                         timeout=max(0.0, soonest))
            for slot, worker in list(workers.items()):
                index = worker["index"]
                stuck = index is not None and time.monotonic() - worker["since"] > stuck_after
                if index is None or not (stuck or worker["pipe"] in ready
                                         or worker["process"].sentinel in ready):
                    continue
                report = None if stuck and worker["pipe"] not in ready else \
                    _receive(worker, index)
                if report is None:  # it died: this notebook is a grader failure
                    report = _grader_failure(paths[index], options,
                                             WorkerDied(_ended(worker["process"])))
                    _stop(worker)
                    workers[slot] = worker = _start_worker(context, slot, options, [])
                left -= 1
                deliver(index, report)
                _hand_out(worker, queue)
    finally:
        for worker in workers.values():
            _stop(worker)


def _start_worker(context, slot, options, queue):
    mine, theirs = context.Pipe()
    process = context.Process(target=_worker, args=(slot, theirs, options), daemon=True)
    process.start()
    theirs.close()
    worker = {"process": process, "pipe": mine, "index": None}
    if queue:
        _hand_out(worker, queue)
    return worker


def _hand_out(worker, queue):
    """Give `worker` the next notebook, or tell it to stop when there is none."""
    task = queue.pop() if queue else None
    worker["index"] = None if task is None else task[0]
    worker["since"] = time.monotonic()
    try:
        worker["pipe"].send(None if task is None else (task[0], str(task[1])))
    except OSError:
        pass  # it died: the next wait sees it end, and its notebook is reported


def _receive(worker, index):
    """The report `worker` sends for notebook `index`, or None when it died instead."""
    try:
        got, report = worker["pipe"].recv()
    except Exception:  # noqa: BLE001  (EOF, a torn or unpicklable message: it is gone)
        return None
    return report if got == index and isinstance(report, dict) else None


def _ended(process):
    process.join(timeout=5)
    code = process.exitcode
    if code is None:
        return "its worker process stopped answering (it was stopped)"
    if code < 0:
        return f"its worker process was killed by signal {-code}"
    return f"its worker process ended with exit status {code}"


def _stop(worker):
    process = worker["process"]
    if process.is_alive():
        process.kill()
    process.join(timeout=10)
    worker["pipe"].close()


def _worker(slot, pipe, options):
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the batch
    sandbox._zygotes.clear()  # the parent's, copied by fork: not ours to use or close
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    while True:
        try:
            task = pipe.recv()
        except EOFError:  # the parent has gone
            return
        if task is None:
            return
        index, path = task
        report = _grade_one(path, slot + 1, options)
        try:
            pipe.send((index, report))
        except Exception as error:  # noqa: BLE001  (a report that cannot be pickled)
            pipe.send((index, _grader_failure(path, options, error)))

