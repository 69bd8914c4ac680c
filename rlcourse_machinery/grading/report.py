"""Grading reports: text for the terminal, CSV/JSONL rows appended as grades come in, a
gradebook (one row per student) and feedback files (one Markdown file per submission).

A report (one per notebook) is a dictionary with ``path``, ``exercise``, ``score``,
``max_score``, ``error`` (None or the reason the notebook could not be fully graded),
``checks`` (each ``name``, ``problem``, ``points``, ``hidden``, ``passed``, ``message``),
``answers`` (``{problem: the student's written answer}``, recorded, not scored),
``warnings`` (what the notebook tried that the sandbox held), ``sandboxed``,
``sandbox_note``, ``seconds`` (wall time of its grading) and ``cell_seconds`` (the time
its own cells took). The batch adds ``student`` and ``sha256`` (of the notebook file).

Results files are append-only: each grade is written (and flushed to disk) as soon as it
is known, so a batch that is killed keeps every finished grade, and a rerun skips the
notebooks whose path and contents are already graded there (`graded`), but not those the
grader itself failed on (`GRADER_FAILURE`).

Everything a report holds may come from a student (a file or folder name, an exception's
message, a written answer), so whatever is printed or written goes through `safe_report`
first: no ANSI escapes or control characters (which could clear the terminal and forge a
score line), no line breaks inside a field; and CSV text cells that a spreadsheet would run
as a formula are quoted (`csv_text`).
"""

import csv
import hashlib
import io
import json
import os
import re
import tempfile
from pathlib import Path

CSV_FIELDS = ["path", "exercise", "score", "max_score", "checks_passed", "checks_total",
              "error", "sandboxed", "student", "sha256"]
GRADER_FAILURE = "the grader could not grade this notebook"   # a report's error: not a grade


# --- what may be printed or written -----------------------------------------------------------

_ESCAPES = re.compile(r"\x1b\[[0-?]*[ -/]*[@-~]"             # CSI: colours, cursor, clear screen
                      r"|\x9b[0-?]*[ -/]*[@-~]"                # the same, 8-bit
                      r"|\x1b\][^\x07\x1b]*(?:\x07|\x1b\\)?")   # OSC: window titles, links
_SPACES = "\t\n\r\v\f\x85\u2028\u2029"
_INVISIBLE = [*range(0x00, 0x20), *range(0x7f, 0xa0), 0x200e, 0x200f, *range(0x202a, 0x202f),
              *range(0x2066, 0x206a)]              # controls, and bidirectional overrides
_ONE_LINE = {c: (" " if chr(c) in _SPACES else None) for c in _INVISIBLE} | {0x2028: " ",
                                                                             0x2029: " "}
_LINES = _ONE_LINE | {ord("\n"): "\n"}
FORMULA_START = ("=", "+", "-", "@", "\t", "\r", "\uff1d", "\uff0b", "\uff0d", "\uff20", "'")


def clean(text, newlines=False) -> str:
    """`text` without ANSI escape sequences and control characters: each line break or tab
    becomes a space (with `newlines`, line breaks stay, as ``\\n``), other controls go."""
    text = _ESCAPES.sub("", str(text))
    if newlines:
        text = text.replace("\r\n", "\n")
    return text.translate(_LINES if newlines else _ONE_LINE)


def safe_report(report):
    """A copy of `report` fit to print or write: every text `clean`, on one line, except the
    written answers, which keep their line breaks (JSON escapes them, the feedback quotes
    them)."""
    safe = _cleaned(report)
    answers = report.get("answers")
    if isinstance(answers, dict):
        safe["answers"] = {clean(k): clean(v, newlines=True) if isinstance(v, str)
                           else _cleaned(v) for k, v in answers.items()}
    return safe


def _cleaned(value):
    if isinstance(value, str):
        return clean(value)
    if isinstance(value, dict):
        return {clean(k) if isinstance(k, str) else k: _cleaned(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_cleaned(v) for v in value]
    return value


def csv_text(value):
    """A CSV text cell that a spreadsheet shows as text: one that starts like a formula
    (``=``, ``+``, ``-``, ``@``, tab, carriage return: OWASP's list, and their full-width
    forms) gets a leading single quote, and so does one that starts with a quote, so that
    `from_csv` removes exactly one. Numbers are not text: they stay numbers."""
    if isinstance(value, str) and value.startswith(FORMULA_START):
        return "'" + value
    return value


def from_csv(value):
    """A CSV text cell as it was before `csv_text`."""
    return value[1:] if isinstance(value, str) and value.startswith("'") else value


# --- the terminal -----------------------------------------------------------------------------

def text(report) -> str:
    report = safe_report(report)
    lines = [f"{report['path']}: {report['exercise'] or 'unknown exercise'}, "
             f"score {report['score']:g} / {report['max_score']:g}"]
    if report["error"]:
        lines.append(f"  error: {report['error']}")
    for check in report["checks"]:
        mark = "pass" if check["passed"] else "FAIL"
        detail = "" if check["passed"] else f": {check['message']}"
        lines.append(f"  [{mark}] {check['name']} ({check['points']:g}){detail}")
    for problem in report.get("answers") or {}:
        lines.append(f"  written answer {problem}: recorded (not scored)")
    for warning in report.get("warnings") or []:
        lines.append(f"  note: {warning}")
    if report.get("sandbox_note"):
        lines.append(f"  warning: {report['sandbox_note']}")
    return "\n".join(lines)


def row(report):
    report = safe_report(report)
    values = {"path": report["path"], "exercise": report["exercise"] or "",
              "score": report["score"], "max_score": report["max_score"],
              "checks_passed": sum(bool(c["passed"]) for c in report["checks"]),
              "checks_total": len(report["checks"]), "error": report["error"] or "",
              "sandboxed": report["sandboxed"], "student": report.get("student", ""),
              "sha256": report.get("sha256", "")}
    return {name: csv_text(value) for name, value in values.items()}


def rows(reports):
    for report in reports:
        yield row(report)


def sha256(path) -> str:
    """The SHA-256 of a submission as the grader reads it (`runner.read_submission`: a
    regular file, not a symbolic link, bounded), or "" for anything else, which is then
    never taken as already graded."""
    from rlcourse_machinery.grading.runner import Unreadable, read_submission

    try:
        return hashlib.sha256(read_submission(path)).hexdigest()
    except Unreadable:
        return ""


# --- results files, appended as grades come in -----------------------------------------------

class ResultsFile:
    """A CSV or JSONL file that each grade is appended to as soon as it is known."""

    def __init__(self, path, kind):
        self.path, self.kind = Path(path), kind
        self.earlier = _read_results(self.path, kind)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self.file = open(self.path, "a", encoding="utf-8", newline="")
        if kind == "csv":
            self.writer = csv.DictWriter(self.file, fieldnames=CSV_FIELDS)
            if new:
                self.writer.writeheader()
                self._sync()

    def append(self, report):
        if self.kind == "csv":
            self.writer.writerow(row(report))
        else:
            self.file.write(json.dumps(safe_report(report)) + "\n")
        self._sync()

    def _sync(self):
        self.file.flush()
        os.fsync(self.file.fileno())

    def close(self):
        self.file.close()


def _read_results(path, kind):
    """The rows (CSV) or reports (JSONL) already in `path`; a torn last line is skipped."""
    if not path.is_file():
        return []
    out = []
    with open(path, encoding="utf-8", errors="replace", newline="") as file:
        if kind == "csv":
            for item in csv.DictReader(file):
                if item.get("path") and item.get("sha256") is not None:
                    out.append({key: from_csv(value) for key, value in item.items()})
        else:
            for line in file:
                try:
                    item = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if isinstance(item, dict) and "path" in item:
                    out.append(item)
    return out


def graded(results_files):
    """``{(path, sha256)}`` already graded in any of `results_files`, each path as written
    there (`clean`). A grader failure is not a grade: a rerun grades that notebook again."""
    done = set()
    for results in results_files:
        for item in results.earlier:
            failed = str(item.get("error") or "").startswith(GRADER_FAILURE)
            if item.get("sha256") and not failed:
                done.add((str(item["path"]), str(item["sha256"])))
    return done


def check_output_path(path, what, submissions=()):
    """An error message when `path` cannot take the output `what` (a folder, a submission,
    an unwritable place), else None. Checked before any notebook runs."""
    path = Path(path)
    if path.is_dir():
        return f"{what} {path} is a folder: give a file name, e.g. {path / 'grades.csv'}"
    try:
        resolved = path.resolve()
    except OSError as error:
        return f"{what} {path}: {error.strerror}"
    if resolved in submissions:
        return f"{what} {path} would overwrite a submission: choose another file"
    if path.suffix == ".ipynb":
        return f"{what} {path} is a notebook name: choose a .csv or .jsonl file"
    parent = resolved.parent
    if not parent.is_dir():
        return f"{what} {path}: the folder {parent} does not exist"
    if path.exists() and not os.access(path, os.W_OK) or not os.access(parent, os.W_OK):
        return f"{what} {path}: cannot write there (permission denied)"
    return None


# --- the gradebook and feedback ----------------------------------------------------------------

def gradebook(reports, path):
    """One row per student, one column per exercise (the latest grade of each), a total;
    written atomically."""
    latest, exercises = {}, set()
    for report in reports:
        exercise = clean(report.get("exercise") or "")
        if not exercise:
            continue
        student = clean(report.get("student") or report["path"])
        latest[(student, exercise)] = report
        exercises.add(exercise)
    exercises = sorted(exercises)
    students = sorted({student for student, _ in latest})
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["student", *map(csv_text, exercises), "total", "max_total"])
    maxima = {}
    for (_, exercise), report in latest.items():
        maxima[exercise] = max(maxima.get(exercise, 0), float(report["max_score"]))
    for student in students:
        scores = [latest.get((student, e)) for e in exercises]
        values = ["" if r is None else _plain(r["score"]) for r in scores]
        total = sum(float(r["score"]) for r in scores if r is not None)
        writer.writerow([csv_text(student), *values, _plain(total),
                         _plain(sum(maxima[e] for e in exercises))])
    _atomic_write(Path(path), buffer.getvalue())


def _plain(value):
    value = float(value)
    return str(int(value)) if value == int(value) else f"{value:g}"


def feedback_name(report):
    stem = f"{report.get('student') or 'submission'}_{report.get('exercise') or 'unknown'}"
    return re.sub(r"[^A-Za-z0-9._-]+", "_", stem)[:150] + ".md"


def feedback(report) -> str:
    """The Markdown feedback for one submission: each check, its points, its message, and
    the written answers."""
    report = safe_report(report)
    title = report.get("exercise") or "unknown exercise"
    lines = [f"# Feedback: {title}", "",
             f"Submission: `{report['path'].replace('`', chr(39))}`", "",
             f"**Score: {report['score']:g} / {report['max_score']:g}**", ""]
    if report.get("error"):
        lines += [f"**Problem with the notebook:** {report['error']}", ""]
    if report.get("checks"):
        lines += ["| Check | Points | Result |", "|---|---|---|"]
        for check in report["checks"]:
            earned = check["points"] if check["passed"] else 0
            kind = " (hidden)" if check.get("hidden") else ""
            result = "passed" if check["passed"] else _cell(check["message"])
            lines.append(f"| {_cell(check['name'])}{kind} | {earned:g} / {check['points']:g} "
                         f"| {result} |")
        lines.append("")
    answers = report.get("answers") or {}
    if answers:
        lines += ["## Written answers (recorded, not scored)", ""]
        for problem, answer in answers.items():
            lines += [f"### {problem}", "", _quoted(answer) if answer else "_(no answer)_", ""]
    if report.get("sandbox_note"):
        lines += [f"_Note: {report['sandbox_note']}_", ""]
    return "\n".join(lines)


def _cell(text):
    return str(text).replace("|", "\\|").replace("\n", " ")


def _quoted(text):
    """A written answer as a Markdown quote: its lines stay, inside the quote."""
    return "\n".join(f"> {line}" if line.strip() else ">" for line in str(text).split("\n"))


def write_feedback(report, folder):
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / feedback_name(report)
    _atomic_write(path, feedback(report))
    return path


def write_csv(reports, path: Path):
    """Write one row per notebook to `path`, atomically."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_FIELDS)
    writer.writeheader()
    writer.writerows(rows(reports))
    _atomic_write(Path(path), buffer.getvalue())


def _atomic_write(path, content):
    handle, temporary = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".",
                                         prefix=path.name + ".", suffix=".tmp")
    with os.fdopen(handle, "w", encoding="utf-8", newline="") as file:
        file.write(content)
    os.replace(temporary, path)
