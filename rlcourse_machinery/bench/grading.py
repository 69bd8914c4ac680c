"""``rlcourse bench grading``: what the grader itself costs, and what --jobs buys.

Grades ``--copies`` copies of a solved exercise (default: 10 of ``solutions/00_start_here``)
with ``--jobs 1`` and then with ``--jobs 2`` (the same batch, each in a fresh grader state:
its zygotes are started inside the timing, as in a real batch), and reports for each

- ``wall_s``: the batch's wall time; ``per_notebook_s``: that divided by the copies;
- ``cells_s``: the notebooks' own cell time (summed over the notebooks);
- ``overhead_per_notebook_s``: (``wall_s`` x jobs - ``cells_s``) / copies for jobs = 1,
  i.e. the sandbox, the process start, the checks and the proxy's calls per notebook;
- ``overhead_cpu_per_notebook_s``: CPU seconds per notebook of the grader's process and
  the student process (as it reports them), minus the CPU time of the notebook's own cells:
  the overhead in CPU time, which other load on the machine changes much less than wall
  time; ``grader_cpu_s``: the grader's own CPU time for the batch.

and ``speedup``: wall time with one job over wall time with two. Targets: overhead at most
1 s per notebook, speed-up at least 1.8 on 2 cores. ``startup_s`` is the one-off import of
the checks (torch among them) before a batch starts, ``zygote_start_s`` the start of one
job's sandboxed Python (once per job and batch). With ``--each-exercise`` it also
grades every solution notebook once and projects the time a class of 300 students takes
per exercise with the default ``--jobs``: from its wall time, and from its CPU time
(grader and student process), which a loaded machine inflates less.
"""

import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

from rlcourse_machinery import arguments

TARGET_OVERHEAD_S = 1.0
TARGET_SPEEDUP = 1.8


def add_arguments(parser):
    parser.add_argument("--copies", type=int, action=arguments.COUNT, default=10,
                        help="copies of the solved notebook in the batch (default 10)")
    parser.add_argument("--notebook", default=None,
                        help="the solved notebook to copy (default solutions/00_start_here.ipynb)")
    parser.add_argument("--no-sandbox", action="store_true",
                        help="measure the unsandboxed grader instead")
    parser.add_argument("--each-exercise", action="store_true",
                        help="also grade every solution notebook once and project a class of "
                        "300 students per exercise")


def _cpu():
    own, children = resource.getrusage(resource.RUSAGE_SELF), \
        resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _batch(paths, jobs, sandbox):
    from rlcourse_machinery.grading import runner, sandbox as sandboxing

    sandboxing.close_zygotes()  # a fresh grader: zygotes start inside the timing
    cpu, start = _cpu(), time.perf_counter()
    reports = runner.grade_many(paths, timeout=300, sandbox=sandbox, jobs=jobs)
    wall = time.perf_counter() - start
    cpu = _cpu() - cpu
    sandboxing.close_zygotes()
    bad = [r for r in reports if r["error"] or r["score"] != r["max_score"]]
    if bad:
        print(f"warning: {len(bad)} copies did not get full marks ({bad[0]['score']:g} / "
              f"{bad[0]['max_score']:g}, error {bad[0]['error']}): the notebook is not fully "
              "solved for the current checks", file=sys.stderr)
    cells = sum(r["cell_seconds"] for r in reports)
    overhead_cpu = [r["grader_cpu_s"] + (r.get("student_cpu_s") or 0.0) - r["cell_cpu_s"]
                    for r in reports]
    return {"wall_s": round(wall, 3), "per_notebook_s": round(wall / len(paths), 3),
            "full_marks": not bad,
            "cells_s": round(cells, 3),
            "overhead_per_notebook_s": round((wall * jobs - cells) / len(paths), 3),
            "grader_cpu_s": round(cpu, 3),
            "overhead_cpu_per_notebook_s": round(sum(overhead_cpu) / len(reports), 3),
            "calls_per_notebook": sum(c.get("calls", 0) for r in reports
                                      for c in r["checks"]) / len(reports)}


def run(args) -> dict:
    from rlcourse_machinery.cli import course_root
    from rlcourse.errors import UsageError
    from rlcourse_machinery.grading import exercises, runner

    if args.copies < 2:
        raise UsageError(f"--copies must be at least 2, got {args.copies}")
    root = course_root()
    notebook = Path(args.notebook) if args.notebook else root / "solutions" / "00_start_here.ipynb"
    if not notebook.is_file():
        raise UsageError(f"no such notebook: {notebook}")
    sandbox = not args.no_sandbox
    if sandbox:
        try:
            runner.check_sandbox(True)
        except runner.SandboxUnavailable as error:
            raise UsageError(str(error)) from None
    start = time.perf_counter()
    exercises()
    startup = time.perf_counter() - start
    result = {"notebook": notebook.name, "copies": args.copies, "sandboxed": sandbox,
              "cores": os.cpu_count(), "startup_s": round(startup, 3),
              "load_average": [round(x, 2) for x in os.getloadavg()]}
    if sandbox:
        from rlcourse_machinery.grading import sandbox as sandboxing

        start = time.perf_counter()
        sandboxing.zygote(0, 64, 256)
        result["zygote_start_s"] = round(time.perf_counter() - start, 3)
        sandboxing.close_zygotes()
    folder = Path(tempfile.mkdtemp(prefix="rlcourse-bench-grading-"))
    try:
        paths = []
        for i in range(args.copies):
            path = folder / f"copy{i:03d}_{notebook.name}"
            shutil.copyfile(notebook, path)
            paths.append(path)
        for jobs in (1, 2):
            print(f"grading {args.copies} copies with --jobs {jobs} ...", file=sys.stderr)
            result[f"jobs_{jobs}"] = _batch(paths, jobs, sandbox)
            print(f"  {result[f'jobs_{jobs}']}", file=sys.stderr)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    one, two = result["jobs_1"], result["jobs_2"]
    result["speedup"] = round(one["wall_s"] / two["wall_s"], 3)
    result["overhead_per_notebook_s"] = one["overhead_per_notebook_s"]
    result["meets_overhead_target"] = one["overhead_per_notebook_s"] <= TARGET_OVERHEAD_S
    result["meets_speedup_target"] = result["speedup"] >= TARGET_SPEEDUP
    result["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    if args.each_exercise:
        result["each_exercise"] = _each_exercise(root, sandbox)
    return result


def _each_exercise(root, sandbox):
    """Seconds to grade each solution once, and a class of 300 with the default jobs."""
    from rlcourse_machinery.grading import runner

    jobs = os.cpu_count() or 1
    out = {}
    for path in sorted((root / "solutions").glob("[0-9][0-9]_*.ipynb")):
        print(f"grading {path.name} ...", file=sys.stderr)
        [report] = runner.grade_many([path], timeout=600, sandbox=sandbox)
        seconds = report["seconds"]
        cpu = report.get("grader_cpu_s", 0.0) + (report.get("student_cpu_s") or 0.0)
        out[path.stem] = {"seconds": round(seconds, 2), "cells_s": report["cell_seconds"],
                          "cpu_s": round(cpu, 2),
                          "calls": sum(c.get("calls", 0) for c in report["checks"]),
                          "full_marks": report["score"] == report["max_score"]
                          and report["error"] is None,
                          "class_of_300_min": round(300 * seconds / jobs / 60, 1),
                          "class_of_300_min_by_cpu": round(300 * cpu / jobs / 60, 1)}
    return out
