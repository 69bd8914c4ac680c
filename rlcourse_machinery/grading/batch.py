"""``rlcourse grade``: the instructor's batch (arguments, files, progress, results files).

    rlcourse grade submissions/ --csv grades.csv --gradebook book.csv --feedback feedback/

takes notebooks and folders (``submissions/<student>/<exercise>.ipynb``, or flat folders of
``<student>_<exercise>.ipynb``), checks every output path before any notebook runs, grades
in parallel (``--jobs``, default: the number of cores) with a progress bar (quiet under CI
and when stderr is not a terminal), and appends each grade to ``--csv``/``--jsonl`` as
soon as it is known. A rerun skips notebooks already graded there (same path, same
contents) unless ``--regrade``; Ctrl-C stops with exit status 130 and keeps every finished
grade. ``--gradebook`` and ``--feedback`` are written from every grade in the results
files, earlier runs' included.
"""

import json
import os
import sys
from pathlib import Path

from rlcourse.errors import UsageError

SKIP_DIRS = {".ipynb_checkpoints", "__pycache__", ".git"}


def add_arguments(p):
    p.add_argument("paths", nargs="+", metavar="PATH",
                   help="student notebooks (.ipynb) or folders of them "
                   "(submissions/<student>/<exercise>.ipynb, or flat)")
    p.add_argument("--json", action="store_true", help="one JSON object per notebook per line")
    p.add_argument("--csv", metavar="FILE",
                   help="append one row per notebook to FILE as each grade is known")
    p.add_argument("--jsonl", metavar="FILE",
                   help="append each full report (checks, messages, answers) to FILE as one "
                   "JSON line")
    p.add_argument("--gradebook", metavar="FILE",
                   help="write one row per student, one column per exercise, and a total")
    p.add_argument("--feedback", metavar="DIR",
                   help="write one Markdown file per submission: every check, its points and "
                   "message, and the written answers")
    p.add_argument("--regrade", action="store_true",
                   help="grade again notebooks that --csv/--jsonl already hold (new rows are "
                   "appended; the latest counts)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, metavar="N",
                   help="notebooks graded at once (default: the number of cores, "
                   f"{os.cpu_count() or 1} here)")
    p.add_argument("--timeout", type=float, default=120.0, metavar="S",
                   help="seconds allowed per notebook, cells and checks (default 120)")
    p.add_argument("--check-timeout", type=float, default=60.0, metavar="S",
                   help="seconds allowed per check (default 60): a check that runs out fails "
                   "alone, and the notebook is started again for the next one")
    p.add_argument("--memory", type=int, default=4096, metavar="MB",
                   help="memory of all of a notebook's processes together, in MB (default 4096)")
    p.add_argument("--processes", type=int, default=64, metavar="N",
                   help="processes and threads a notebook may run (default 64)")
    p.add_argument("--disk", type=int, default=256, metavar="MB",
                   help="disk a notebook may write, in MB (default 256)")
    p.add_argument("--no-sandbox", action="store_true",
                   help="grade without bubblewrap (the notebooks can read and change what "
                   "your user can; every report says so)")


def find_notebooks(paths):
    """``[(notebook path, folder given or None)]`` for the files and folders given, in a
    stable order. Whatever is not a folder is listed, links and special files too: the
    grader reads only regular files and each other one gets a report saying why."""
    found, missing = [], []
    for given in paths:
        path = Path(given)
        if path.is_dir():
            inside = []
            for folder, dirs, files in os.walk(path):
                dirs[:] = sorted(d for d in dirs if d not in SKIP_DIRS and not d.startswith("."))
                for name in sorted(files):
                    if name.endswith(".ipynb"):
                        inside.append(Path(folder) / name)
            if not inside:
                raise UsageError(f"no notebooks (.ipynb) in the folder {given}")
            found.extend((p, path) for p in inside)
        elif os.path.lexists(path):  # a file, or a link, FIFO or device: its report says
            found.append((path, None))
        else:
            missing.append(str(given))
    if missing:
        raise UsageError("no such notebook or folder: " + ", ".join(missing))
    return found


def student_of(path, root):
    """``submissions/<student>/x.ipynb`` -> student; a flat ``alice_00_start_here.ipynb`` ->
    ``alice``."""
    from rlcourse_machinery.grading import exercises
    from rlcourse_machinery.grading.runner import display_path

    if root is not None:
        relative = path.relative_to(root)
        if len(relative.parts) > 1:
            return display_path(relative.parts[0])
    stem = display_path(path.stem)
    for exercise_id in sorted(exercises(), key=len, reverse=True):
        for suffix in (f"{exercise_id}_exercise", exercise_id):
            if suffix in stem:
                rest = stem.replace(suffix, "").strip("_- .")
                if rest:
                    return rest
                return display_path(path.parent.name) if root is None else stem
    return stem


def run(args):
    from rlcourse_machinery.grading import report as reporting
    from rlcourse_machinery.grading import runner

    for name, minimum in (("timeout", 0), ("check_timeout", 0), ("memory", 0), ("jobs", 0),
                          ("processes", 1), ("disk", 0)):
        value = getattr(args, name)
        if not value > minimum:
            raise UsageError(f"--{name.replace('_', '-')} must be more than {minimum}, got "
                             f"{value}")
    try:
        runner.sandbox.check_jobs(args.jobs)
    except ValueError as error:
        raise UsageError(str(error)) from None
    check_distinct_outputs(args)
    notebooks = find_notebooks(args.paths)
    submissions = {p.resolve() for p, _ in notebooks}
    for option, what in (("csv", "--csv"), ("jsonl", "--jsonl"), ("gradebook", "--gradebook")):
        value = getattr(args, option)
        if value:
            problem = reporting.check_output_path(value, what, submissions)
            if problem:
                raise UsageError(problem)
    if args.feedback:
        folder = Path(args.feedback)
        if folder.exists() and not folder.is_dir():
            raise UsageError(f"--feedback {folder} is a file: give a folder")
        if folder.resolve() in submissions:
            raise UsageError(f"--feedback {folder} is a submission")
        if not folder.exists() and not os.access(folder.resolve().parent, os.W_OK):
            raise UsageError(f"--feedback {folder}: cannot create the folder there")
    try:
        runner.check_sandbox(not args.no_sandbox)
    except runner.SandboxUnavailable as error:
        raise UsageError(str(error)) from None

    results = []
    try:
        if args.csv:
            results.append(reporting.ResultsFile(args.csv, "csv"))
        if args.jsonl:
            results.append(reporting.ResultsFile(args.jsonl, "jsonl"))
    except OSError as error:
        raise UsageError(f"cannot open the results file: {error}") from None
    done = set() if args.regrade else reporting.graded(results)
    todo, skipped = [], 0
    for path, folder in notebooks:
        student = student_of(path, folder)
        digest = reporting.sha256(path)
        if (reporting.clean(runner.display_path(path)), digest) in done:
            skipped += 1
            continue
        todo.append((path, student, digest))
    if skipped:
        print(f"skipping {skipped} notebook(s) already graded in the results file(s); "
              "--regrade grades them again", file=sys.stderr)

    bar = _progress(len(todo))
    finished, names = [], set()

    def on_report(index, report):
        path, student, digest = todo[index]
        report["student"], report["sha256"] = student, digest
        for results_file in results:
            results_file.append(report)
        if args.feedback:
            report_name = reporting.feedback_name(report)
            while report_name in names:
                report_name = report_name[:-3] + "_2.md"
            names.add(report_name)
            folder = Path(args.feedback)
            folder.mkdir(parents=True, exist_ok=True)
            reporting._atomic_write(folder / report_name, reporting.feedback(report))
        finished.append(report)
        if bar is not None:
            bar.update(1)
            bar.clear()
        print(json.dumps(reporting.safe_report(report)) if args.json else reporting.text(report),
              flush=True)
        if bar is not None:
            bar.refresh()

    interrupted = False
    try:
        runner.grade_many([p for p, _, _ in todo], timeout=args.timeout,
                          check_timeout=args.check_timeout, memory_mb=args.memory,
                          sandbox=not args.no_sandbox, jobs=args.jobs, on_report=on_report,
                          processes=args.processes, disk_mb=args.disk)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bar is not None:
            bar.close()
        for results_file in results:
            results_file.close()
    if args.gradebook:
        earlier = []
        for results_file in results:
            earlier.extend(_as_report(item) for item in results_file.earlier)
        reporting.gradebook(earlier + finished, args.gradebook)
    if not args.json:
        written = [w for w in (args.csv, args.jsonl, args.gradebook) if w]
        if written:
            print(f"wrote {', '.join(written)}", file=sys.stderr)
    if interrupted:
        print(f"interrupted: {len(finished)} of {len(todo)} notebooks graded; their grades are "
              "kept and a rerun skips them", file=sys.stderr)
        return 130
    return 0


def check_distinct_outputs(args):
    """Refuse two outputs that name the same file, compared as resolved paths (``--csv X
    --gradebook X``, a link to the same folder): one would overwrite or garble the other.
    Also a ``.md`` file in the --feedback folder, which a feedback file could replace."""
    seen = {}
    for option in ("csv", "jsonl", "gradebook", "feedback"):
        value = getattr(args, option)
        if not value:
            continue
        resolved = Path(value).resolve()
        if resolved in seen:
            raise UsageError(f"{seen[resolved]} and --{option} name the same file "
                             f"({value}): give each output its own")
        seen[resolved] = f"--{option}"
    if args.feedback:
        folder = Path(args.feedback).resolve()
        for resolved, option in seen.items():
            if resolved.parent == folder and resolved.suffix == ".md":
                raise UsageError(f"{option} {resolved} is in the --feedback folder, where "
                                 "feedback files (.md) are written: choose another name")


def _as_report(item):
    """An earlier row (CSV dict or JSONL report) as a report for the gradebook."""
    def number(value):
        try:
            return float(value)
        except (TypeError, ValueError):
            return 0.0

    return {"path": item.get("path"), "student": item.get("student") or item.get("path"),
            "exercise": item.get("exercise") or None, "score": number(item.get("score")),
            "max_score": number(item.get("max_score"))}


def _progress(total):
    from rlcourse.progress import quiet

    if quiet() or not sys.stderr.isatty() or total < 2:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="notebook", file=sys.stderr, leave=False)
