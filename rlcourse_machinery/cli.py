"""rlcourse: the course's commands (set-up check, JupyterLab, exercises, grading, training).

    rlcourse doctor                       check the installation (exit 1 with a fix hint)
    rlcourse lab                          open the course in JupyterLab
    rlcourse exercises start              copy the exercises into my-work/ (never overwriting)
    rlcourse exercises build|check        write exercises/ from solutions/, or check it is current
    rlcourse grade PATH... [--json]       grade student notebooks
    rlcourse bench NAME ... [--json]      run a named benchmark (see rlcourse bench --help)
    rlcourse train NAME ... [--json]      run a training command (see rlcourse train --help)

Exit status: 0 on success, 1 when a check fails, 2 for usage errors (one line, before any
work, naming the option, its value and the fix).
"""

import argparse
import importlib
import importlib.util
import json
import sys
from pathlib import Path

from rlcourse.errors import UsageError
from rlcourse_machinery import commands


def course_root() -> Path:
    """The course checkout: the folder holding ``notebooks/`` and ``solutions/``.

    The current directory or one of its parents, else the checkout this package was
    installed from in editable mode.
    """
    for folder in [Path.cwd(), *Path.cwd().parents, Path(__file__).resolve().parent.parent]:
        if (folder / "solutions").is_dir() and (folder / "notebooks").is_dir():
            return folder
    raise UsageError("cannot find the course folder (one with notebooks/ and solutions/): "
                     "run this command inside your clone of the course")


def _plugins(command):
    """The commands of ``rlcourse COMMAND`` (bench or train): ``{NAME: (module, help)}``,
    from the static table in `rlcourse_machinery.commands` (nothing is imported)."""
    from rlcourse_machinery import commands

    return {"bench": commands.BENCH, "train": commands.TRAIN}[command]


# --- doctor, lab -----------------------------------------------------------------------------

def cmd_doctor(args):
    from rlcourse_machinery.doctor import doctor

    report = doctor(render=not args.no_render)
    print(report.text())
    return 0 if report.ok else 1


def cmd_lab(args):
    from rlcourse_machinery import lab

    if importlib.util.find_spec("jupyterlab") is None:
        raise UsageError("JupyterLab is not installed: run `python3 tools/setup.py` in the "
                         "course folder (or `pip install -e \".[dev]\"`)")
    return lab.run(args.jupyter_args, course_root())


# --- exercises --------------------------------------------------------------------------------

def _existing_folder(option, path, what):
    if not path.is_dir():
        state = "is a file" if path.exists() else "does not exist"
        raise UsageError(f"{option} {path} {state}: give {what}")


def cmd_exercises(args):
    from rlcourse import validate
    from rlcourse_machinery import exercises

    root = course_root()
    solutions = Path(args.solutions) if args.solutions else root / "solutions"
    out = Path(args.out) if args.out else root / "exercises"
    if args.action != "start":
        _existing_folder("--solutions", solutions, "the folder of solution notebooks")
        if not any(exercises.solution_paths(solutions)):
            raise UsageError(f"--solutions {solutions} holds no solution notebook "
                             f"(NN_name.ipynb): give the folder of solution notebooks")
    if args.action == "build":
        validate.output_folder("--out", out)
    else:
        _existing_folder("--out", out, "the folder of exercise notebooks")
    if args.action == "start":
        work = root / exercises.WORK_FOLDER
        copied, kept = exercises.start(out, work)
        for path in copied:
            print(f"copied {path.relative_to(root)}")
        if kept:
            print(f"kept your {len(kept)} notebook(s) already in {work.relative_to(root)}/ "
                  "(never overwritten)")
        print(f"Your exercises are in {work.relative_to(root)}/: work there, git ignores it.")
        return 0
    if args.action == "build":
        for path in exercises.build_all(solutions, out):
            print(f"wrote {path}")
        return 0
    problems = exercises.check_all(solutions, out)
    for problem in problems:
        print(problem, file=sys.stderr)
    if problems:
        print("exercises/ is out of date: run `rlcourse exercises build` and commit the result",
              file=sys.stderr)
        return 1
    print(f"exercises/ is up to date with {solutions}")
    return 0


# --- grade ------------------------------------------------------------------------------------

def cmd_grade(args):
    from rlcourse_machinery.grading import batch

    return batch.run(args)


# --- bench, train -----------------------------------------------------------------------------

def cmd_plugin(args):
    result = args.plugin.run(args)
    if getattr(args, "json", False):
        print(json.dumps(result, default=str))      # a Path in a summary prints as its text
    elif result is not None:
        from rlcourse_machinery.bench._table import format_result

        print(format_result(result))
    return 0


def _requested(argv, command):
    """The NAME of ``rlcourse COMMAND NAME ...`` in `argv`, or None: the first two words that
    are not options (no option before NAME takes a value), so that an option's value that
    happens to be a plugin's name (``--out fetchslide``) is never taken for one."""
    words = [word for word in argv if not word.startswith("-")]
    return words[1] if len(words) >= 2 and words[0] == command else None


def _add_plugins(subparsers, command, requested, parsers):
    for name, (module_name, help_text) in _plugins(command).items():
        text = help_text.replace("%", "%%")  # argparse formats help strings with %
        parser = subparsers.add_parser(name, help=text, description=text)
        parsers[(command, name)] = parser
        if command == "train" and name in commands.GENERIC:
            continue           # parsed by tyro (main), not argparse
        if name == requested:  # only the command being run (or asked for help) is imported
            module = importlib.import_module(module_name)
            module.add_arguments(parser)
            parser.add_argument("--json", action="store_true",
                                help="print the result as one JSON object on the last line")
            parser.set_defaults(func=cmd_plugin, plugin=module)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line: the command, the problem, the help."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def build_parser(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = _Parser(prog="rlcourse", description=__doc__.split("\n\n")[0],
                     formatter_class=argparse.RawDescriptionHelpFormatter,
                     epilog="\n".join(__doc__.split("\n")[2:]))
    parser.add_argument("--version", action="version", version=_version())
    # COMMAND and NAME are checked after parsing (`parse`): argparse would report a missing
    # COMMAND before an unknown option (`rlcourse --bogus`)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    parser.commands = parsers = {(): parser}

    p = sub.add_parser("doctor", help="check the installation and headless rendering",
                       description="Print the versions of the course's packages, check that "
                       "FetchSlide-v4 builds and that a frame renders without a display. "
                       "Exits 1, with a hint, when something is wrong.")
    parsers[("doctor",)] = p
    p.add_argument("--no-render", action="store_true", help="skip the rendering check")
    p.set_defaults(func=cmd_doctor)

    p = sub.add_parser("lab", help="open the course in JupyterLab",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       usage="rlcourse lab [JUPYTERLAB OPTIONS AND PATHS ...]",
                       description="Start JupyterLab in the course folder on\n"
                       "notebooks/00_start_here.ipynb (or the notebook you name) and print its link.\n\n"
                       "Every option goes to JupyterLab unchanged, before or after a path\n"
                       "(jupyter lab --help-all lists them); --allow-root is added when you are\n"
                       "root, --no-browser when there is no display.\n\n"
                       "The first time, the exercises are copied into my-work/ (git ignores it);\n"
                       "a file of yours there is never overwritten. The course's own notebooks\n"
                       "open read-only: they run, and File > Save Notebook As... keeps a copy.\n\n"
                       "Under CI (CI set) it only reports that the course is installed.",
                       epilog="examples:\n  rlcourse lab\n  rlcourse lab --port 8890 "
                       "--no-browser\n  rlcourse lab my-work/01_bandits_exercise.ipynb")
    parsers[("lab",)] = p
    p.add_argument("jupyter_args", nargs=argparse.REMAINDER, metavar="ARGS",
                   help="options and paths for jupyter lab")
    p.set_defaults(func=cmd_lab)

    p = sub.add_parser("exercises", help="copy the exercises to my-work/; build or check them",
                       description="start: copy exercises/NN_name_exercise.ipynb into my-work/ "
                       "(git ignores it), never overwriting a notebook already there. "
                       "build: write exercises/NN_name_exercise.ipynb from "
                       "solutions/NN_name.ipynb, replacing each ### BEGIN SOLUTION ... "
                       "### END SOLUTION block with a blank. check: exit 1 when exercises/ "
                       "differs from what build would write.")
    parsers[("exercises",)] = p
    p.add_argument("action", choices=["start", "build", "check"])
    p.add_argument("--solutions", help="folder of solution notebooks (default: solutions/)")
    p.add_argument("--out", help="folder of exercise notebooks (default: exercises/)")
    p.set_defaults(func=cmd_exercises)

    p = sub.add_parser("grade", help="grade student notebooks",
                       description="Run each notebook in its own sandboxed process; run the "
                       "exercise's visible and hidden checks in this process on the "
                       "notebook's functions. Prints a report per notebook. Exit status 0 "
                       "whatever the scores, 130 when interrupted (finished grades are kept).")
    parsers[("grade",)] = p
    from rlcourse_machinery.grading import batch

    batch.add_arguments(p)
    p.set_defaults(func=cmd_grade)

    p = sub.add_parser("bench", help="run a named benchmark",
                       description="Named speed and quality benchmarks; each prints one JSON "
                       "object on its last line with --json.")
    parsers[("bench",)] = p
    _add_plugins(p.add_subparsers(dest="name", metavar="NAME"), "bench",
                 _requested(argv, "bench"), parsers)

    p = sub.add_parser("train", help="run a training command",
                       description="Long training runs with checkpoints and logs.")
    parsers[("train",)] = p
    _add_plugins(p.add_subparsers(dest="name", metavar="NAME"), "train",
                 _requested(argv, "train"), parsers)
    return parser


def _version():
    from rlcourse import __version__

    return f"rlcourse {__version__}"


def parse(argv):
    """The arguments of `argv`; a usage error exits 2 with one line from the parser of the
    command it belongs to (``rlcourse doctor --bogus`` is the doctor's unknown option)."""
    parser = build_parser(argv)
    try:
        args, unknown = parser.parse_known_args(argv)
    except UsageError as error:             # a value refused by its check (rlcourse_machinery.arguments)
        words = [word for word in argv if not word.startswith("-")][:2]
        key = tuple(words if words[:1] in (["bench"], ["train"]) else words[:1])
        parser.commands.get(key, parser).error(str(error))
    words = (args.command,) + ((args.name,) if args.command in ("bench", "train") else ())
    owner = parser.commands.get(tuple(w for w in words if w is not None), parser)
    if unknown:
        owner.error(f"unrecognized arguments: {' '.join(unknown)}")
    if args.command is None:
        commands = sorted(words[0] for words in parser.commands if len(words) == 1)
        parser.error(f"give a COMMAND: {', '.join(commands)}")
    if args.command in ("bench", "train") and args.name is None:
        names = sorted(words[1] for words in parser.commands
                       if len(words) == 2 and words[0] == args.command)
        owner.error(f"give the NAME of a {args.command} command: {', '.join(names)}")
    return args


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["train"] and argv[1:2] and argv[1] in commands.GENERIC:
        # `rlcourse train dqn --env ID ...`: the options are a dataclass, parsed by tyro
        return importlib.import_module(commands.TRAIN[argv[1]][0]).main(argv[2:])
    if argv[:1] == ["lab"] and not {"-h", "--help"} & set(argv[1:]):
        # everything after `lab` belongs to JupyterLab: argparse would reject or reorder
        # options it does not know (`rlcourse lab --port 8890 notebooks/x.ipynb`)
        args = argparse.Namespace(command="lab", func=cmd_lab, jupyter_args=argv[1:])
    else:
        try:
            args = parse(argv)
        except SystemExit as stop:      # argparse's exit: 2 for a usage error, 0 for --help
            return stop.code
    prog = " ".join(["rlcourse", args.command, *([args.name] if args.command in ("bench", "train")
                                                   else [])])
    try:
        return args.func(args)
    except UsageError as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
