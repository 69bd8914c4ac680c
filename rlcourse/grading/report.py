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
notebooks whose path and contents are already graded there (`graded`).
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


def text(report) -> str:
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
    return {"path": report["path"], "exercise": report["exercise"] or "",
            "score": report["score"], "max_score": report["max_score"],
            "checks_passed": sum(bool(c["passed"]) for c in report["checks"]),
            "checks_total": len(report["checks"]), "error": report["error"] or "",
            "sandboxed": report["sandboxed"], "student": report.get("student", ""),
            "sha256": report.get("sha256", "")}


def rows(reports):
    for report in reports:
        yield row(report)


def sha256(path) -> str:
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as file:
            for block in iter(lambda: file.read(1 << 20), b""):
                digest.update(block)
    except OSError:
        return ""
    return digest.hexdigest()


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
            self.file.write(json.dumps(report) + "\n")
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
                    out.append(item)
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
    """``{(path, sha256)}`` already graded in any of `results_files`."""
    done = set()
    for results in results_files:
        for item in results.earlier:
            if item.get("sha256"):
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
        exercise = report.get("exercise")
        if not exercise:
            continue
        student = report.get("student") or report["path"]
        latest[(student, exercise)] = report
        exercises.add(exercise)
    exercises = sorted(exercises)
    students = sorted({student for student, _ in latest})
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["student", *exercises, "total", "max_total"])
    maxima = {}
    for (_, exercise), report in latest.items():
        maxima[exercise] = max(maxima.get(exercise, 0), float(report["max_score"]))
    for student in students:
        scores = [latest.get((student, e)) for e in exercises]
        values = ["" if r is None else _plain(r["score"]) for r in scores]
        total = sum(float(r["score"]) for r in scores if r is not None)
        writer.writerow([student, *values, _plain(total),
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
    title = report.get("exercise") or "unknown exercise"
    lines = [f"# Feedback: {title}", "",
             f"Submission: `{report['path']}`", "",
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
            lines += [f"### {problem}", "", answer or "_(no answer)_", ""]
    if report.get("sandbox_note"):
        lines += [f"_Note: {report['sandbox_note']}_", ""]
    return "\n".join(lines)


def _cell(text):
    return str(text).replace("|", "\\|").replace("\n", " ")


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
