"""A training command's run folder, its publication, and the provenance of what it publishes.

Every ``rlcourse train NAME`` command (FetchSlide's has its own, `_fetchslide.runfolder`)
works like this:

* ``--out`` (required) is the destination folder; each command publishes fixed file names
  into it. It is checked before any work (a folder, or a path where one can be made and
  written: `rlcourse.validate.output_folder`; none of the command's file names an
  existing folder there). A destination inside the course's shipped data (``rlcourse/data/``) is
  refused unless ``--publish`` is given, so that a trial run cannot replace what the
  notebooks load.
* While it runs, the command writes only into its run folder (``--run-dir``, by default a
  new folder in the system's temporary directory): checkpoints, partial logs.
* At the end of a successful run, `Run.publish` writes each result file and its
  provenance sidecar ``FILE.provenance.json`` as a temporary file in the destination
  folder and moves it over the old one with `os.replace` (a reader sees the whole old file
  or the whole new one). A run that fails or is killed publishes nothing; its partial files
  stay in the run folder, which the error names.

The sidecar lists the runs behind the file (a CSV that merges rows of several commands has
one entry per command): the exact command, the git commit (and whether the working tree
had uncommitted changes), the package versions, the seeds, the date, the wall and CPU time.
"""

import json
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

from rlcourse import data
from rlcourse.errors import UsageError
from rlcourse_machinery import arguments

PACKAGE = Path(data.__file__).resolve().parents[1]      # the library, rlcourse/
MACHINERY = Path(__file__).resolve().parents[1]          # rlcourse_machinery/
PACKAGE_DATA = data.ROOT
SUFFIX = data.SIDECAR
#: the fields every provenance entry has ("unknown" where nobody recorded it)
FIELDS = ("command", "commit", "packages", "seeds", "date", "wall_seconds", "cpu_seconds")
PACKAGES = ("rlcourse", "numpy", "torch", "gymnasium")
UNKNOWN = "unknown"


def add_arguments(parser, out_help):
    """``--out`` (required), ``--run-dir`` and ``--publish``."""
    parser.add_argument("--out", required=True, action=arguments.OUTPUT_FOLDER, metavar="DIR",
                        help=out_help)
    parser.add_argument("--run-dir", default=None, action=arguments.OUTPUT_FOLDER, metavar="DIR",
                        help="folder for this run's checkpoints and partial logs (default: a "
                             "new folder in the temporary directory); the destination --out "
                             "is written only at the end of a successful run")
    parser.add_argument("--publish", action="store_true",
                        help="allow --out inside the course's shipped data (rlcourse/data/), "
                             "replaced at the end of a successful run")


def inside_package_data(path) -> bool:
    return Path(path).resolve().is_relative_to(PACKAGE_DATA)


def command_line(name, args):
    """The ``rlcourse train NAME ...`` line that repeats `args`, every option spelled out."""
    words = ["rlcourse", "train", name]
    for key, value in vars(args).items():
        if key in ("func", "plugin", "command", "name") or value is None or value is False:
            continue
        option = "--" + key.replace("_", "-")
        if value is True:
            words.append(option)
        elif isinstance(value, (list, tuple)):
            words += [option, *map(str, value)]
        else:
            words += [option, str(value)]
    return shlex.join(words)


def git_commit():
    """``(commit, changed)``: HEAD of the checkout the packages run from, and the paths under
    rlcourse/ (shipped data aside) and rlcourse_machinery/ with uncommitted changes;
    ("unknown", None) outside git."""
    try:
        head = subprocess.run(["git", "-C", str(PACKAGE), "rev-parse", "HEAD"], check=True,
                              capture_output=True, text=True, timeout=20).stdout.strip()
        status = subprocess.run(["git", "-C", str(PACKAGE), "status", "--porcelain", "--",
                                 ".", ":(exclude)data", str(MACHINERY)], check=True,
                                capture_output=True, text=True, timeout=20).stdout
    except (OSError, subprocess.SubprocessError):
        return UNKNOWN, None
    return head, sorted(line[3:] for line in status.splitlines())


def cpu_kernels():
    """The CPU and the instruction set torch's kernels use on it, e.g. "AVX2, AuthenticAMD
    AMD EPYC": a trained network repeats bit for bit only where the kernels, and so the
    rounding, are the same (MKL also takes other paths on AMD than on Intel)."""
    import torch

    cpu = platform.processor() or platform.machine()
    try:
        info = dict((part.strip() for part in line.split(":", 1))
                    for line in Path("/proc/cpuinfo").read_text().splitlines() if ":" in line)
        cpu = " ".join(info[k] for k in ("vendor_id", "model name") if k in info) or cpu
    except OSError:
        pass
    return f"{torch.backends.cpu.get_cpu_capability()}, {cpu}"


def package_versions():
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = UNKNOWN
    versions["cpu_kernels"] = cpu_kernels()
    return versions


def write_atomic(path, data):
    """Write `data` (str or bytes) to `path` through a temporary file in the same folder and
    `os.replace`: the old file or the new one, never half of one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = _temporary(path)
    try:
        temporary.write_bytes(data.encode() if isinstance(data, str) else data)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def _temporary(path):
    handle, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(handle)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(name, 0o666 & ~umask)          # mkstemp's 0600 would make a private result
    return Path(name)


def code_state(started_with):
    """The provenance fields that say which code ran: ``commit`` and ``uncommitted_changes``
    as `git_commit` gave them when the run started (`started_with`), and, if the checkout
    has changed since (a long run that spans commits), ``code_at_publish`` with the state at
    the end: modules imported after the start may come from either."""
    commit, changed = started_with
    fields = {"commit": commit, "uncommitted_changes": changed}
    now = git_commit()
    if now != tuple(started_with):
        fields["code_at_publish"] = {"commit": now[0], "uncommitted_changes": now[1]}
    return fields


def write_with_provenance(path, data, command, seeds, started, wall_start, cpu_start,
                          started_with):
    """Write `data` to `path` and its provenance sidecar (one run: `command`, `seeds`, the
    `started` datetime, the wall and CPU time since `wall_start` / `cpu_start`, taken with
    `time.perf_counter` / `time.process_time`, and the code: `started_with` is what
    `git_commit` returned at the start), each atomically. For the commands outside this
    package that write a shipped file (``rlcourse bench reinforce-cartpole --save``)."""
    path = Path(path)
    entry = {"command": command, **code_state(started_with),
             "packages": package_versions(), "seeds": [int(s) for s in seeds],
             "date": started.isoformat(timespec="seconds"),
             "wall_seconds": round(time.perf_counter() - wall_start, 2),
             "cpu_seconds": round(time.process_time() - cpu_start, 2)}
    write_atomic(path, data)
    write_atomic(Path(str(path) + SUFFIX),
                 json.dumps({"file": path.name, "runs": [entry]}, indent=1) + "\n")
    return entry


def read_provenance(path):
    """The provenance sidecar of the file at `path` (a dict with "file" and "runs")."""
    sidecar = Path(str(path) + SUFFIX)
    if not sidecar.exists():
        raise UsageError(f"{path} has no provenance: {sidecar} is missing")
    return json.loads(sidecar.read_text())


class Run:
    """One training command's run: its run folder, its clocks, what it will publish.

    ``run = Run(NAME, args, seeds, files)`` checks the destination (`files`: the names the
    command may publish there) and makes the run folder; the command writes its files as
    ``run.path(NAME)``; ``run.publish({...})`` ends it.
    """

    def __init__(self, name, args, seeds, files=()):
        self.name, self.seeds = name, [int(s) for s in seeds]
        self.command = command_line(name, args)
        self.out = self.destination = Path(args.out)
        if len(set(self.seeds)) != len(self.seeds):
            raise UsageError(f"--seeds {' '.join(map(str, self.seeds))}: a seed is repeated; "
                             f"give each seed once")
        if self.out.exists() and not self.out.is_dir():
            raise UsageError(f"--out {args.out} is a file: give the folder to write into")
        for file in files:
            for target in (self.out / file, self.out / (file + SUFFIX)):
                if target.is_dir():
                    raise UsageError(f"--out {args.out}: {target} is a folder, where this "
                                     f"command publishes a file: move it away or give "
                                     f"another --out")
        if inside_package_data(self.out) and not args.publish:
            raise UsageError(
                f"--out {args.out} is inside the course's shipped data ({PACKAGE_DATA}), which "
                f"the notebooks load; add --publish to replace it at the end of a successful "
                f"run, or give a destination outside the package to try the command")
        if args.run_dir is not None:
            if inside_package_data(args.run_dir):
                raise UsageError(f"--run-dir {args.run_dir} is inside the course's shipped "
                                 f"data ({PACKAGE_DATA}); give a folder outside the package")
            self.folder = Path(args.run_dir)
            self.folder.mkdir(parents=True, exist_ok=True)
        else:
            self.folder = Path(tempfile.mkdtemp(prefix=f"rlcourse-{name}-"))
        self.temporary_folder = args.run_dir is None
        self.started = datetime.now(timezone.utc)
        self.wall, self.cpu = time.perf_counter(), time.process_time()
        self.code = git_commit()            # the code this run starts with
        print(f"run folder: {self.folder} (published to {self.out} only at the end)",
              file=sys.stderr, flush=True)

    def path(self, name):
        """Where the command writes `name` while it runs (in the run folder)."""
        return self.folder / name

    def provenance(self, **extra):
        return {"command": self.command, **code_state(self.code),
                "packages": package_versions(),
                "seeds": self.seeds, "date": self.started.isoformat(timespec="seconds"),
                "wall_seconds": round(time.perf_counter() - self.wall, 2),
                "cpu_seconds": round(time.process_time() - self.cpu, 2), **extra}

    def publish(self, files):
        """Publish `files`, ``{destination name: content}``, with their provenance.

        A content is bytes or str (the whole new file), the Path of a file in the run
        folder, or a callable ``old -> (new, replaced)`` for a file that merges this run's
        rows into the old ones (``old`` the destination's bytes or None; ``replaced``: the
        keys of the rows this run replaced, so that the sidecar drops them from earlier
        entries). Every file and sidecar is first written next to its destination, then all
        are moved into place.
        """
        entry = self.provenance()
        staged = []
        try:
            for name, content in files.items():
                target = self.destination / name
                keys = None
                if callable(content):
                    old = target.read_bytes() if target.exists() else None
                    content, keys = content(old)
                elif isinstance(content, Path):
                    content = content.read_bytes()
                sidecar = self._sidecar(target, {**entry, **({"keys": keys} if keys else {})})
                for path, payload in ((target, content), (Path(str(target) + SUFFIX), sidecar)):
                    path.parent.mkdir(parents=True, exist_ok=True)
                    temporary = _temporary(path)
                    temporary.write_bytes(payload.encode() if isinstance(payload, str)
                                          else payload)
                    staged.append((temporary, path))
            for temporary, path in staged:
                os.replace(temporary, path)
        finally:
            for temporary, _ in staged:
                temporary.unlink(missing_ok=True)
        for name in files:
            print(f"published {self.destination / name}", file=sys.stderr)
        if self.temporary_folder:
            shutil.rmtree(self.folder, ignore_errors=True)
        return entry

    def __enter__(self):
        return self

    def __exit__(self, kind, error, traceback):
        if kind is not None:
            print(f"the run stopped before the end: nothing was published to {self.out}; "
                  f"its partial files are in {self.folder}", file=sys.stderr, flush=True)
        return False

    @staticmethod
    def _sidecar(target, entry):
        """The new sidecar of `target`: `entry` replaces the earlier runs it covers."""
        runs = []
        sidecar = Path(str(target) + SUFFIX)
        if "keys" in entry and target.exists() and sidecar.exists():
            replaced = {json.dumps(k) for k in entry["keys"]}
            for old in json.loads(sidecar.read_text())["runs"]:
                if isinstance(old.get("keys"), list):
                    old = {**old, "keys": [k for k in old["keys"] if json.dumps(k) not in replaced]}
                    if not old["keys"]:
                        continue
                runs.append(old)
        return json.dumps({"file": target.name, "runs": runs + [entry]}, indent=1) + "\n"
