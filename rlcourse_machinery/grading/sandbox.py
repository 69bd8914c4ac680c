"""The sandbox a student notebook runs in, and the limits that hold for the whole notebook.

`start` launches `rlcourse_machinery.grading.student` with a socket to the grader:

- under bubblewrap (``bwrap``): a new mount, PID, network, IPC and UTS namespace whose file
  system holds only what running the notebook needs, read-only: ``/usr``, ``/etc``, the
  Python installation, the `rlcourse` library and, of the course machinery
  (`rlcourse_machinery`), only the modules the student process runs (`STUDENT_SIDE`: no
  checks, no grader, no bench or train commands); and ``/tmp``, its own scratch
  folder, a tmpfs of ``disk_mb`` (the disk it may write), with ``/dev/shm`` another. The
  course checkout (``solutions/``), the instructor's home and the other submissions are not
  in it. A Python installed under ``/tmp`` is bound after the scratch tmpfs, so it is seen.
- as an unprivileged user (`mode`): as root, bwrap builds the mounts (the Python
  installation may live under a home that only root can enter, e.g. pyenv in /root), then
  runs ``setpriv`` inside the sandbox, which drops to a uid of its own (`slot_uid`; one per
  parallel job) with no capabilities, no supplementary groups and no-new-privs before
  Python starts. So ``/etc/shadow`` and anything not world-readable stay unreadable, and
  the process limit (RLIMIT_NPROC counts the processes of a uid) holds per notebook. As an
  ordinary user, bwrap runs the notebook in a user namespace of its own (``--unshare-user``,
  the grader's uid mapped to the job's uid inside, no capabilities, no further user
  namespaces); the Python installation must then be readable by that user.
- memory: every process is limited to ``memory_mb`` of address space, and the notebook's
  processes together are held to ``memory_mb`` by a memory cgroup of their own (cgroup v2,
  `CgroupV2`, or v1, `MemoryCgroup`), which counts what address space and resident sizes
  miss: memfd, tmpfs (``/tmp``, ``/dev/shm``) and SysV shared memory, kernel and socket
  memory. Without a memory cgroup the sandbox is refused (`available`). A watchdog thread
  that sums the resident memory of the notebook's processes stays as a second line (and
  the only one with ``--no-sandbox`` where no cgroup can be made).

Without a working sandbox `available` says why and the grader refuses, unless the
instructor asked for ``--no-sandbox``: then the notebook runs as the grader's user in a
scratch folder, with the same time and memory limits, and every report says so.
`leftovers` lists what a batch left behind (processes, files, cgroups), for tests.
"""

import atexit
import errno
import json
import os
import re
import resource
import shutil
import signal
import socket
import stat
import subprocess
import sys
import tempfile
import threading
import time
from functools import lru_cache
from pathlib import Path

OUTPUT_LIMIT = 64 * 2**20      # bytes per written file (stdout included)
MAX_JOBS = 1024                # parallel jobs one grader may run (--jobs)
SLOTS = MAX_JOBS + 2           # slot 0 (one job), 1..MAX_JOBS (workers), the probe's
PROBE_SLOT = SLOTS - 1
UID_BASE = 1_000_000           # sandbox uids: UID_BASE + SLOTS * block of the grader + slot
UID_BLOCKS = (2**32 - 1 - UID_BASE) // SLOTS   # the last uid is at most 2**32 - 2
_GRADER_PID = os.getpid()      # workers forked by the grader share its block of uids
MAX_USER_NAMESPACES = Path("/proc/sys/user/max_user_namespaces")
INSTALL_HINT = ("install bubblewrap (Debian/Ubuntu: `sudo apt-get install bubblewrap`, "
                "Fedora: `sudo dnf install bubblewrap`) and run the grader as root on a host "
                "with the memory cgroup controller, or as an ordinary user where unprivileged "
                "user namespaces are allowed, with the Python installation readable by that "
                "user and a delegated memory cgroup (`systemd-run --user --scope -p "
                "Delegate=yes rlcourse grade ...`), so that each notebook runs as an "
                "unprivileged user in its own sandbox. Only as an explicit, unsafe choice: "
                "--no-sandbox grades without a sandbox (the notebooks can then read and "
                "change whatever your user can; every report says so)")


def slot_uid(slot: int) -> int:
    """The uid of parallel job `slot` of this grader: distinct for every slot (0 to
    `SLOTS` - 1) and from other graders' (a block of `SLOTS` uids per grader pid), since
    each job kills every process of its uid."""
    if not 0 <= slot < SLOTS:
        raise ValueError(f"job slot {slot}: the sandbox has uids for at most {MAX_JOBS} "
                         f"parallel jobs (--jobs {MAX_JOBS})")
    return UID_BASE + SLOTS * (_GRADER_PID % UID_BLOCKS) + slot


def grader_uids():
    """Every uid this grader's sandboxes may use."""
    first = slot_uid(0)
    return set(range(first, first + SLOTS))


def check_jobs(jobs):
    """Raise ValueError (a message for the instructor) for more jobs than there are uids."""
    if int(jobs) > MAX_JOBS:
        raise ValueError(f"--jobs {jobs}: the sandbox runs at most {MAX_JOBS} notebooks at "
                         f"once (one uid each); use --jobs {MAX_JOBS} or fewer")


def python_flags():
    """Flags for every Python the sandbox starts: no user site, no bytecode written,
    unbuffered, and (3.11+) the working folder not on sys.path, so a module a notebook
    writes there shadows nothing (the zygote also removes it, for 3.10)."""
    return ["-s", "-B", "-u", *(["-P"] if sys.version_info >= (3, 11) else [])]


def _package_dir() -> Path:
    """The course machinery's package (``rlcourse_machinery/``)."""
    return Path(__file__).resolve().parents[1]


def _library_dir() -> Path:
    """The library's package (``rlcourse/``), which the notebooks import."""
    import rlcourse

    return Path(rlcourse.__file__).resolve().parent


def _python_roots():
    roots = {Path(sys.prefix).resolve(), Path(sys.base_prefix).resolve(),
             Path(sys.executable).resolve().parent.parent}
    return sorted(r for r in roots if str(r) not in ("/", "/usr"))


def _under(path, folder):
    return str(path) == folder or str(path).startswith(folder + "/")


def _read_only_roots():
    """The Python roots and the two packages, less those inside another of them."""
    roots = list(_python_roots())
    for package in (_library_dir(), _package_dir()):
        if not any(_under(package, str(root)) for root in roots):
            roots.append(package)
    return [r for r in roots if not any(r != o and _under(r, str(o)) for o in roots)]


def _binds(roots, made):
    """``--dir`` for each missing parent, then ``--ro-bind`` for each of `roots`."""
    args = []
    for root in roots:
        for parent in reversed(root.parents):
            text = str(parent)
            if text in ("/", "/tmp") or text in made or text.startswith("/usr"):
                continue
            made.add(text)
            args.extend(["--perms", "0755", "--dir", text])
        args += ["--ro-bind", str(root), str(root)]
    return args


def _mounts():
    """bwrap arguments for the read-only part of the sandbox's file system outside /tmp."""
    args = ["--ro-bind", "/usr", "/usr"]
    for name in ("bin", "sbin", "lib", "lib32", "lib64", "libx32"):
        path = Path("/") / name
        if path.is_symlink():
            args += ["--symlink", os.readlink(path), str(path)]
        elif path.is_dir():
            args += ["--ro-bind", str(path), str(path)]
    args += ["--ro-bind", "/etc", "/etc"]
    roots = [r for r in _read_only_roots() if not _under(r, "/tmp")]
    return args + _binds(roots, set())


def _scratch(disk_mb):
    """The writable part: /dev (its shm a tmpfs of its own), /tmp, /tmp/work; then the
    read-only roots under /tmp (bound after the tmpfs, which would hide them), and of the
    course machinery only what the student process runs (`STUDENT_SIDE`)."""
    size = str(int(disk_mb) * 2**20)
    args = ["--proc", "/proc", "--dev", "/dev",
            "--perms", "1777", "--size", size, "--tmpfs", "/dev/shm",
            "--mqueue", "/dev/mqueue",
            "--perms", "1777", "--size", size, "--tmpfs", "/tmp",
            "--perms", "1777", "--dir", "/tmp/work"]
    args += _binds([r for r in _read_only_roots() if _under(r, "/tmp")], set())
    return args + _student_side()


#: the course machinery's modules a student process runs (the rest of the machinery, the
#: checks among it, is not in the sandbox)
STUDENT_SIDE = ("__init__.py", "grading/__init__.py", "grading/core.py",
                "grading/fixtures.py", "grading/protocol.py", "grading/student.py",
                "grading/zygote.py")


def _student_side():
    """bwrap arguments that replace the machinery's folder (after the package's bind,
    wherever it is) by a read-only one holding only `STUDENT_SIDE` and an empty
    ``grading/checks``."""
    machinery = _package_dir()
    args = ["--tmpfs", str(machinery)]
    # grading/checks stays, empty: `exercises()` there finds none
    for folder in sorted({str(Path(name).parent) for name in STUDENT_SIDE} - {"."}
                         | {"grading/checks"}):
        args += ["--dir", str(machinery / folder)]
    for name in STUDENT_SIDE:
        args += ["--ro-bind", str(machinery / name), str(machinery / name)]
    return args + ["--remount-ro", str(machinery)]


def mode():
    """How the sandbox becomes unprivileged: "root" (bwrap as root, then setpriv to the
    job's uid) or "userns" (an ordinary user: bwrap's own user namespace)."""
    return "root" if os.geteuid() == 0 else "userns"


def _drop(uid, processes=None):
    """What runs the program inside the sandbox: as root, setpriv to `uid`; in a user
    namespace, prlimit, since only a process limit set inside counts the sandbox's own
    processes (one set before bwrap would count all of the grader user's)."""
    if mode() == "root":
        return ["setpriv", f"--reuid={uid}", f"--regid={uid}", "--clear-groups",
                "--inh-caps=-all", "--bounding-set=-all", "--no-new-privs", "--"]
    return ["prlimit", f"--nproc={processes}:{processes}", "--"] if processes else []


def _identity(uid):
    if mode() == "root":
        return []
    return ["--unshare-user", "--uid", str(uid), "--gid", str(uid), "--disable-userns"]


def bwrap_command(program, uid, disk_mb, processes=None):
    """The bwrap command line running `program` as `uid` (see the module's docstring);
    `processes` is the process limit where it must be set inside (user namespace)."""
    return ["bwrap", *_identity(uid), "--unshare-pid", "--unshare-net", "--unshare-ipc",
            "--unshare-uts", "--unshare-cgroup-try", "--die-with-parent", "--new-session",
            *_mounts(), *_scratch(disk_mb), "--chdir", "/tmp/work",
            *_drop(uid, processes), *program]


def _userns_problem():
    """None, or why an ordinary user cannot have bwrap make a user namespace here."""
    try:
        if int(MAX_USER_NAMESPACES.read_text().split()[0]) <= 0:
            return ("the grader is not running as root and this host allows no user "
                    f"namespaces ({MAX_USER_NAMESPACES} is 0)")
    except (OSError, ValueError, IndexError):
        return "the grader is not running as root and this kernel has no user namespaces"
    clone = Path("/proc/sys/kernel/unprivileged_userns_clone")
    if clone.exists() and clone.read_text().strip() == "0":
        return ("the grader is not running as root and this host forbids unprivileged user "
                f"namespaces ({clone} is 0)")
    bwrap = shutil.which("bwrap")
    if bwrap and os.stat(bwrap).st_mode & stat.S_ISUID:
        return ("the grader is not running as root and bwrap is setuid root here, which "
                "does not give an ordinary user its own user namespace")
    return None


_PROBE = ("import os, numpy, rlcourse, rlcourse_machinery.grading as g\n"
          "assert os.getuid() != 0\n"
          "try:\n    open('/etc/shadow').read(1)\nexcept OSError:\n    pass\n"
          "else:\n    raise SystemExit('/etc/shadow is readable')\n"
          "assert not g.exercises(), 'the checks are readable'\n"
          "import importlib.util as u\n"
          "assert u.find_spec('rlcourse_machinery.grading.runner') is None, "
          "'the grader is readable'\n")


@lru_cache(maxsize=1)
def available():
    """``(ok, reason)``: can this machine run a notebook in the sandbox described above,
    memory cgroup included? The reason names what is missing and how to fix it."""
    if shutil.which("bwrap") is None:
        return False, "bubblewrap (bwrap) is not installed"
    if mode() == "root" and shutil.which("setpriv") is None:
        return False, "setpriv (util-linux) is not installed"
    if mode() == "userns":
        problem = _userns_problem() or (None if shutil.which("prlimit") else
                                        "prlimit (util-linux) is not installed")
        if problem:
            return False, problem
    if any(str(root) in ("/tmp", "/dev") for root in _read_only_roots()):
        return False, ("the Python installation or the rlcourse package is /tmp itself, "
                       "which the sandbox replaces with the notebook's scratch folder: "
                       "install them in a folder of their own (under /tmp is fine)")
    problem = cgroup_problem()
    if problem:
        return False, problem
    probe = [sys.executable, *python_flags(), "-c", _PROBE]
    try:
        result = subprocess.run(bwrap_command(probe, slot_uid(PROBE_SLOT), 16, 64),
                                capture_output=True, text=True, timeout=60, env=environment(),
                                cwd="/", preexec_fn=_limits(60, 4096, 64))
    except (OSError, subprocess.TimeoutExpired) as error:
        return False, f"bubblewrap cannot start a sandbox here: {error}"
    if result.returncode != 0:
        detail = (result.stderr.strip().splitlines() or ["no message"])[-1][:200]
        readable = ("" if mode() == "root" else
                    f" (as an ordinary user the Python installation, {sys.prefix}, and the "
                    "rlcourse package must be readable by the grading user)")
        return False, f"bubblewrap cannot start a working sandbox here: {detail}{readable}"
    return True, ("bubblewrap: own uid, read-only Python, own scratch folder, no network, "
                  "checks and other files hidden, a memory cgroup per notebook")


def environment(home="/tmp/work"):
    env = {
        "PATH": "/usr/local/bin:/usr/bin:/bin",
        "HOME": home, "TMPDIR": "/tmp" if home == "/tmp/work" else home,
        "MPLBACKEND": "Agg", "MPLCONFIGDIR": str(Path(home) / ".matplotlib"),
        "PYTHONDONTWRITEBYTECODE": "1", "PYTHONNOUSERSITE": "1", "PYTHONSAFEPATH": "1",
        "RLCOURSE_NO_PROGRESS": "1", "RLCOURSE_GRADING": "1",
        "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
        "LANG": "C.UTF-8",
    }
    # the package's folder: in the sandbox it holds only the (read-only) package itself
    env["PYTHONPATH"] = str(_package_dir().parent)
    for name in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE"):
        if name in os.environ:
            env[name] = os.environ[name]
    return env


def _limits(timeout, memory_mb, processes):
    def apply():
        if memory_mb:
            resource.setrlimit(resource.RLIMIT_AS, (memory_mb * 2**20, memory_mb * 2**20))
        resource.setrlimit(resource.RLIMIT_FSIZE, (OUTPUT_LIMIT, OUTPUT_LIMIT))
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
        cpu = int(timeout) + 5
        resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 5))
        if processes and mode() == "root":  # in a user namespace: prlimit, inside (_drop)
            resource.setrlimit(resource.RLIMIT_NPROC, (processes, processes))
        _die_with_parent()

    return apply


def _die_with_parent():
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class StudentProcess:
    """A started student process: `sock` to talk to it, `kill`, `memory_exceeded`."""

    def __init__(self, *, timeout, memory_mb, processes=64, disk_mb=256, sandboxed=True,
                 slot=0):
        self.memory_mb, self.sandboxed = memory_mb, sandboxed
        self.uid = slot_uid(slot) if sandboxed else None
        self.logs = _logs()
        self.cgroup = make_cgroup(memory_mb * 2**20)
        ours, theirs = socket.socketpair()
        self.sock = ours
        fd = theirs.fileno()
        program = [sys.executable, *python_flags(), "-m", "rlcourse_machinery.grading.student", str(fd)]
        if sandboxed:
            _kill_uid(self.uid)  # a leftover of an earlier grader with the same uid
            command = bwrap_command(program, self.uid, disk_mb, processes)
            cwd, env = "/", environment()
        else:
            work = self.logs / "work"
            work.mkdir()
            command, cwd, env = program, str(work), environment(str(work))
            processes = 0
        self.memory_exceeded = False
        limits = _limits(timeout, memory_mb, processes)

        def prepare():  # in the child, before bwrap or Python: into the cgroup first
            if self.cgroup is not None:
                self.cgroup.add(os.getpid())
            limits()

        with open(self.logs / "stdout", "wb") as out, open(self.logs / "stderr", "wb") as err:
            self.process = subprocess.Popen(command, cwd=cwd, env=env, stdin=subprocess.DEVNULL,
                                            stdout=out, stderr=err, pass_fds=[fd],
                                            preexec_fn=prepare, start_new_session=True)
        theirs.close()
        self._stop = threading.Event()
        self._watchdog = threading.Thread(target=self._watch, daemon=True)
        self._watchdog.start()

    def _pids(self):
        found = set(_descendants(self.process.pid))
        if self.cgroup is not None:
            found.update(self.cgroup.pids())
        if self.uid is not None and mode() == "root":
            found.update(_pids_of_uid(self.uid))
        return sorted(found)

    def _ended(self):
        """True once the process is gone for good (the watchdog then stops)."""
        return self.process.poll() is not None

    @property
    def memory_exceeded(self):
        """Killed for memory: by the watchdog, or by the kernel in the notebook's cgroup."""
        return self._over or (self.cgroup is not None and self.cgroup.killed_for_memory())

    @memory_exceeded.setter
    def memory_exceeded(self, value):
        self._over = value

    def _watch(self):
        """The watchdog: every 0.1 s, kill the student's processes once their memory (the
        sum of their resident sizes) exceeds the limit."""
        limit = self.memory_mb * 2**20
        while not self._stop.wait(0.1):
            if self._ended():
                return
            if sum(_rss(pid) for pid in self._pids()) > limit:
                self.memory_exceeded = True
                self.kill()
                return

    def kill(self):
        pids = self._pids()
        try:
            os.killpg(self.process.pid, signal.SIGKILL)
        except OSError:
            pass
        _sigkill(pids)
        if self.uid is not None and mode() == "root":
            _kill_uid(self.uid)
        if self.cgroup is not None:
            self.cgroup.kill_all()

    def stderr_tail(self, limit=4000):
        path = self.logs / "stderr"
        try:
            with open(path, "rb") as file:
                file.seek(max(0, path.stat().st_size - limit))
                return file.read().decode("utf-8", "replace")
        except OSError:
            return ""

    def close(self):
        """Stop the watchdog and the socket, give the process a moment to end by itself,
        kill what is left, and remove the logs and the cgroup."""
        self._stop.set()
        try:
            self.sock.close()
        except OSError:
            pass
        self._let_end(2)
        self.kill()
        self._reap()
        shutil.rmtree(self.logs, ignore_errors=True)

    def _let_end(self, seconds):
        if self.process.poll() is None:
            try:
                self.process.wait(timeout=seconds)
            except subprocess.TimeoutExpired:
                pass

    def _reap(self):
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass
        if self.cgroup is not None:
            self.cgroup.close()

    def poll(self):
        return self.process.poll()

    def status(self):
        code = self.process.poll()
        if code is None:
            return "still running"
        return f"killed by signal {-code}" if code < 0 else f"exit status {code}"


def _logs():
    """A folder of this grader's for a notebook's output (named so `leftovers` finds it)."""
    return Path(tempfile.mkdtemp(prefix=f"rlcourse-logs-{_GRADER_PID}-"))


# --- memory cgroups: one per notebook --------------------------------------------------------

def _rmdir(path):
    path.rmdir()


def _read(path, default=""):
    try:
        return Path(path).read_text()
    except OSError:
        return default


class _Cgroup:
    """What both cgroup versions share: the notebook's processes, killing them, removal."""

    _count = 0

    def __init__(self, path, limit):
        self.path, self.limit = path, limit

    @classmethod
    def _name(cls):
        _Cgroup._count += 1
        return f"rlcourse-grade-{_GRADER_PID}-{os.getpid()}-{_Cgroup._count}"

    def add(self, pid):
        try:
            (self.path / "cgroup.procs").write_text(str(pid))
            return True
        except OSError:
            return False

    def pids(self):
        return [int(p) for p in _read(self.path / "cgroup.procs").split() if p.isdigit()]

    def kill_all(self):
        _sigkill(self.pids())

    def close(self):
        """Kill what is left in the cgroup and remove it (retried while processes die)."""
        for _ in range(100):
            self.kill_all()
            try:
                _rmdir(self.path)
                return True
            except FileNotFoundError:
                return True
            except OSError:
                time.sleep(0.02)
        return False


class CgroupV2(_Cgroup):
    """A cgroup v2 child of the grader's own cgroup (``0::`` in /proc/self/cgroup) with
    memory.max = the limit, no swap, and the whole group killed on OOM. The parent must
    offer the memory controller (root, or a delegated subtree: ``systemd-run --user --scope
    -p Delegate=yes``); when the grader's cgroup holds only the grader, the grader moves to
    a leaf of its own (``rlcourse-grader-PID``) so that the controller can be enabled."""

    MOUNTINFO = Path("/proc/self/mountinfo")
    SELF = Path("/proc/self/cgroup")

    @classmethod
    def _mount(cls):
        for line in _read(cls.MOUNTINFO).splitlines():
            left, _, right = line.partition(" - ")
            if right.split()[:1] == ["cgroup2"]:
                return Path(left.split()[4].replace("\\040", " "))
        return None

    @classmethod
    def _parent(cls):
        """``(folder, None)`` where notebook cgroups can be made, or ``(None, why not)``."""
        mount = cls._mount()
        own = next((line[3:].strip() for line in _read(cls.SELF).splitlines()
                    if line.startswith("0::")), None)
        if mount is None or own is None:
            return None, "no cgroup v2 hierarchy is mounted"
        parent = mount / own.lstrip("/")
        if parent.name.startswith("rlcourse-grader-"):
            parent = parent.parent  # the grader's own leaf: notebooks go beside it
        if "memory" not in _read(parent / "cgroup.controllers").split():
            return None, f"cgroup v2 offers no memory controller in {parent}"
        if not os.access(parent, os.W_OK):
            return None, f"cgroup v2: {parent} is not writable by the grader"
        if not cls._enabled(parent) and not cls._enable(parent):
            return None, (f"cgroup v2: cannot enable the memory controller for the children "
                          f"of {parent} (it holds other processes than the grader)")
        return parent, None

    @staticmethod
    def _enabled(parent):
        words = _read(parent / "cgroup.subtree_control").split()
        return "memory" in (word.lstrip("+") for word in words)

    @classmethod
    def _enable(cls, parent):
        control = parent / "cgroup.subtree_control"
        try:
            control.write_text("+memory")
            return True
        except OSError as error:
            if error.errno != errno.EBUSY:
                return False
        # "no internal processes": move the grader to a leaf when it is alone here
        if set(_read(parent / "cgroup.procs").split()) - {str(os.getpid())}:
            return False
        leaf = parent / f"rlcourse-grader-{os.getpid()}"
        try:
            leaf.mkdir(exist_ok=True)
            (leaf / "cgroup.procs").write_text(str(os.getpid()))
            control.write_text("+memory")
        except OSError:
            return False
        atexit.register(_leave_leaf, parent, leaf, os.getpid())
        return True

    @classmethod
    def problem(cls):
        return cls._parent()[1]

    @classmethod
    def make(cls, limit_bytes):
        parent, _ = cls._parent()
        if parent is None:
            return None
        path = parent / cls._name()
        try:
            path.mkdir()
            (path / "memory.max").write_text(str(int(limit_bytes)))
            for name, value in (("memory.swap.max", "0"), ("memory.oom.group", "1")):
                if (path / name).exists():
                    (path / name).write_text(value)
        except OSError:
            try:
                _rmdir(path)
            except OSError:
                pass
            return None
        return cls(path, limit_bytes)

    def killed_for_memory(self):
        for line in _read(self.path / "memory.events").splitlines():
            name, _, count = line.partition(" ")
            if name in ("oom_kill", "oom_group_kill") and count.strip() not in ("", "0"):
                return True
        return False

    def kill_all(self):
        kill = self.path / "cgroup.kill"  # Linux 5.14: every process at once, forks too
        if kill.exists():
            try:
                kill.write_text("1")
            except OSError:
                pass
        super().kill_all()


def _leave_leaf(parent, leaf, pid):
    """At the grader's exit: back from its leaf to its cgroup, the leaf removed."""
    if os.getpid() != pid:
        return
    try:
        (parent / "cgroup.subtree_control").write_text("-memory")
        (parent / "cgroup.procs").write_text(str(pid))
        _rmdir(leaf)
    except OSError:
        pass


class MemoryCgroup(_Cgroup):
    """A cgroup (v1 memory controller) holding one notebook's processes, when this machine
    lets the grader make one: the kernel then holds the memory limit across all of them,
    page cache, tmpfs and kernel memory included (TCP buffers too, with their own limit).
    `make` returns None where none can be made."""

    ROOT = Path("/sys/fs/cgroup/memory")

    @classmethod
    def make(cls, limit_bytes):
        parent = cls._parent()
        if parent is None:
            return None
        path = parent / cls._name()
        try:
            path.mkdir()
            (path / "memory.limit_in_bytes").write_text(str(int(limit_bytes)))
        except OSError:
            try:
                _rmdir(path)
            except OSError:
                pass
            return None
        for name in ("memory.memsw.limit_in_bytes", "memory.kmem.tcp.limit_in_bytes"):
            try:
                (path / name).write_text(str(int(limit_bytes)))
            except OSError:
                pass
        return cls(path, limit_bytes)

    @classmethod
    def _parent(cls):
        for line in _read("/proc/self/cgroup").splitlines():
            _, controllers, where = line.split(":", 2)
            if "memory" in controllers.split(","):
                parent = cls.ROOT / where.lstrip("/")
                if parent.is_dir() and os.access(parent, os.W_OK):
                    return parent
        return cls.ROOT if cls.ROOT.is_dir() and os.access(cls.ROOT, os.W_OK) else None

    @classmethod
    def problem(cls):
        if not cls.ROOT.is_dir():
            return f"no cgroup v1 memory hierarchy ({cls.ROOT})"
        return None if cls._parent() else f"cgroup v1: {cls.ROOT} is not writable by the grader"

    def killed_for_memory(self):
        for line in _read(self.path / "memory.oom_control").splitlines():
            if line.startswith("oom_kill ") and line.split()[1] != "0":
                return True
        try:
            return int(_read(self.path / "memory.max_usage_in_bytes", "0")) >= self.limit
        except ValueError:
            return False


def make_cgroup(limit_bytes):
    """A memory cgroup of `limit_bytes` for one notebook (v2, else v1), or None."""
    return CgroupV2.make(limit_bytes) or MemoryCgroup.make(limit_bytes)


def cgroup_problem():
    """None when a notebook's memory cgroup can be made here; else what is missing and the
    fix (the sandbox refuses without one: address space and resident sizes miss memfd,
    tmpfs and socket buffers)."""
    trial = make_cgroup(64 * 2**20)
    if trial is not None:
        trial.close()
        return None
    return (f"no memory cgroup can be made for the notebooks ({CgroupV2.problem()}; "
            f"{MemoryCgroup.problem() or 'cgroup v1: the memory controller is unusable'}), "
            "so the memory of all a notebook's processes together, shared memory included, "
            "could not be limited. Run the grader as root on a host with the memory cgroup "
            "controller, or as a user in a delegated cgroup: `systemd-run --user --scope -p "
            "Delegate=yes rlcourse grade ...`")


# --- processes ------------------------------------------------------------------------------

def _proc_entries():
    try:
        return [int(name) for name in os.listdir("/proc") if name.isdigit()]
    except OSError:
        return []


def _pids_of_uid(uid):
    found = []
    for pid in _proc_entries():
        try:
            if os.stat(f"/proc/{pid}").st_uid == uid:
                found.append(pid)
        except OSError:
            continue
    return found


def _status(pid, field):
    """The numbers of a /proc/PID/status line (``Uid``, ``NSpid``, ``PPid``), or []."""
    try:
        with open(f"/proc/{pid}/status", "rb") as file:
            for line in file:
                if line.startswith(field.encode() + b":"):
                    return [int(word) for word in line.split()[1:]]
    except (OSError, ValueError):
        pass
    return []


def _descendants(root):
    parents = {}
    for pid in _proc_entries():
        try:
            with open(f"/proc/{pid}/stat", "rb") as file:
                fields = file.read().rsplit(b")", 1)[1].split()
            parents.setdefault(int(fields[1]), []).append(pid)
        except (OSError, IndexError, ValueError):
            continue
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo.extend(parents.get(pid, []))
    return out


def _host_pid(ns_pid, among):
    """The pid, here, of the process among `among` that is `ns_pid` in its PID namespace."""
    for pid in among:
        inner = _status(pid, "NSpid")
        if len(inner) > 1 and inner[-1] == ns_pid:
            return pid
    return None


def _rss(pid):
    try:
        with open(f"/proc/{pid}/statm", "rb") as file:
            return int(file.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, IndexError, ValueError):
        return 0


def _sigkill(pids):
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass


def _kill_uid(uid, rounds=3, spare=None) -> bool:
    """SIGKILL every process of `uid` but `spare`, again while some remain (a fork racing
    the kills), at most `rounds` times; True when none is left."""
    for _ in range(rounds):
        pids = [p for p in _pids_of_uid(uid) if p != spare]
        if not pids:
            return True
        _sigkill(pids)
        time.sleep(0.01)
    return False


# --- the zygote: one pre-started Python per parallel job -------------------------------------

class Zygote:
    """`rlcourse_machinery.grading.zygote` running in the sandbox of job `slot`."""

    def __init__(self, slot, processes, disk_mb):
        self.slot, self.uid, self.key = slot, slot_uid(slot), (processes, disk_mb)
        ours, theirs = socket.socketpair()
        self.control = ours
        fd = theirs.fileno()
        program = [sys.executable, *python_flags(), "-m", "rlcourse_machinery.grading.zygote",
                   str(fd)]
        _kill_uid(self.uid)
        self.process = subprocess.Popen(
            bwrap_command(program, self.uid, disk_mb, processes + 1), cwd="/",
            env=environment(), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, pass_fds=[fd],
            preexec_fn=_limits(10**7, None, processes + 1), start_new_session=True)
        theirs.close()
        self.control.settimeout(120)
        self.reader = self.control.makefile("rb")
        try:
            ready = json.loads(self.reader.readline() or b"{}")
        except (OSError, ValueError):
            ready = {}
        self.control.settimeout(30)
        self.pid = _host_pid(ready.get("pid"), _descendants(self.process.pid))
        if self.pid is None:
            self.close()
            raise OSError("the sandbox's Python did not start")

    def alive(self):
        return self.process.poll() is None and self.pid is not None

    def fork(self, sock_fd, out_fd, err_fd, limits):
        """Fork a student process; its pid here."""
        socket.send_fds(self.control, [json.dumps(limits).encode("utf-8")],
                        [sock_fd, out_fd, err_fd])
        line = self.reader.readline()
        if not line:
            raise OSError("the sandbox's Python stopped")
        child = _host_pid(json.loads(line)["pid"], _descendants(self.pid)[1:])
        if child is None:
            raise OSError("the sandbox's Python forked no student process")
        return child

    def notebook_pids(self):
        """Every process of the sandbox but bwrap's and the zygote: what notebooks left
        (in the sandbox's PID namespace an orphan goes to bwrap's init, so it stays in
        this tree); in root mode, every other process of the job's uid too."""
        tree = _descendants(self.process.pid)
        keep, pid = {self.pid}, self.pid
        while pid and pid != self.process.pid:
            pid = (_status(pid, "PPid") or [0])[0]
            keep.add(pid)
        found = {p for p in tree if p not in keep}
        if mode() == "root":
            found.update(p for p in _pids_of_uid(self.uid) if p != self.pid)
        return sorted(found)

    def clear(self):
        """Kill every process of the sandbox except the zygote. When some keep coming
        back (a fork loop racing the kills), the whole sandbox goes: the kernel kills every
        process of its PID namespace, and the next notebook gets a new zygote."""
        for _ in range(20):
            pids = self.notebook_pids()
            if not pids:
                return True
            _sigkill(pids)
            time.sleep(0.01)
        self.close()
        self.pid = None
        return False

    def close(self):
        try:
            self.control.close()
        except OSError:
            pass
        try:
            os.killpg(self.process.pid, signal.SIGKILL)
        except OSError:
            pass
        _sigkill(_descendants(self.process.pid))
        if mode() == "root":
            _kill_uid(self.uid)
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass


_zygotes = {}
_closing_at_exit = set()   # pids of the processes that close their zygotes when they end


def zygote(slot, processes, disk_mb):
    """This process's zygote for `slot`, started (or restarted) when needed."""
    if os.getpid() not in _closing_at_exit:
        # a worker of multiprocessing ends with os._exit (no atexit): its finalizers run
        import multiprocessing.util

        multiprocessing.util.Finalize(None, close_zygotes, exitpriority=100)
        _closing_at_exit.add(os.getpid())
    current = _zygotes.get(slot)
    if current is not None and (not current.alive() or current.key != (processes, disk_mb)):
        current.close()
        current = None
    if current is None:
        current = _zygotes[slot] = Zygote(slot, processes, disk_mb)
    return current


@atexit.register
def close_zygotes():
    """End this process's pre-started sandboxes (they are kept between batches of one
    process, and end with it)."""
    for current in list(_zygotes.values()):
        current.close()
    _zygotes.clear()



class ForkedStudent(StudentProcess):
    """A student process forked by the job's zygote (same interface as StudentProcess),
    in a memory cgroup of its own from before the notebook's first line."""

    def __init__(self, *, timeout, memory_mb, processes=64, disk_mb=256, sandboxed=True,
                 slot=0):
        self.memory_mb, self.sandboxed = memory_mb, True
        self.zygote = zygote(slot, processes, disk_mb)
        if not self.zygote.clear():
            self.zygote = zygote(slot, processes, disk_mb)
        self.uid = self.zygote.uid
        self.logs = _logs()
        ours, theirs = socket.socketpair()
        self.sock = ours
        self.memory_exceeded = False
        self.exited = False
        self.cgroup = make_cgroup(memory_mb * 2**20)
        with open(self.logs / "stdout", "wb") as out, open(self.logs / "stderr", "wb") as err:
            try:
                child = self.zygote.fork(theirs.fileno(), out.fileno(), err.fileno(),
                                         {"timeout": timeout, "memory_mb": memory_mb})
            except OSError:
                if self.cgroup is not None:
                    self.cgroup.close()
                raise
            finally:
                theirs.close()
        self.process = None
        if self.cgroup is not None:
            self.cgroup.add(child)  # the child waits for its job: nothing of it ran yet
        self._stop = threading.Event()
        self._watchdog = threading.Thread(target=self._watch, daemon=True)
        self._watchdog.start()

    def _pids(self):
        found = set(self.zygote.notebook_pids())
        if self.cgroup is not None:
            found.update(self.cgroup.pids())
        found.discard(self.zygote.pid)
        return sorted(found)

    def _ended(self):
        return False          # the zygote's child: watched until close()

    def kill(self):
        if self.cgroup is not None:
            self.cgroup.kill_all()
        self.zygote.clear()

    def _let_end(self, seconds):
        deadline = time.monotonic() + seconds
        while self._pids() and time.monotonic() < deadline:
            time.sleep(0.02)

    def _reap(self):
        if self.cgroup is not None:
            self.cgroup.close()

    def status(self):
        return "the process ended" if not self._pids() else "still running"

    def poll(self):
        return None if self._pids() else 0


def start(*, timeout, memory_mb, processes=64, disk_mb=256, sandboxed=True, slot=0):
    """A student process: forked by the job's zygote in the sandbox, or (without a
    sandbox) a fresh Python."""
    if sandboxed:
        try:
            return ForkedStudent(timeout=timeout, memory_mb=memory_mb, processes=processes,
                                 disk_mb=disk_mb, slot=slot)
        except OSError:
            current = _zygotes.pop(slot, None)
            if current is not None:
                current.close()
    return StudentProcess(timeout=timeout, memory_mb=memory_mb, processes=processes,
                          disk_mb=disk_mb, sandboxed=sandboxed, slot=slot)


# --- what a batch left behind ----------------------------------------------------------------

def leftovers(uids=None, wait=0.0):
    """What this grader's sandboxes left: ``{"processes": [pid], "files": [path],
    "cgroups": [path]}``, each empty after a clean batch. Processes of `uids` (default:
    all of this grader's), files in /tmp and /dev/shm owned by them or this grader's log
    folders, and this grader's notebook cgroups; asked again for up to `wait` seconds
    while something is left (a sandbox whose grader just ended is killed by the kernel,
    a moment later)."""
    uids = grader_uids() if uids is None else set(uids)
    deadline = time.monotonic() + wait
    while True:
        processes = [pid for pid in _proc_entries() if set(_status(pid, "Uid")) & uids]
        found = {"processes": processes, "files": _files_left(uids),
                 "cgroups": _cgroups_left()}
        if not any(found.values()) or time.monotonic() >= deadline:
            return found
        time.sleep(0.05)


def _files_left(uids, limit=100_000):
    prefix, found, seen = f"rlcourse-logs-{_GRADER_PID}-", [], 0
    todo = [Path(tempfile.gettempdir()), Path("/tmp"), Path("/dev/shm")]
    done = set()
    while todo and seen < limit:
        folder = todo.pop()
        if str(folder) in done:
            continue
        done.add(str(folder))
        try:
            entries = list(os.scandir(folder))
        except OSError:
            continue
        for entry in entries:
            seen += 1
            try:
                info = entry.stat(follow_symlinks=False)
            except OSError:
                continue
            if info.st_uid in uids or entry.name.startswith(prefix):
                found.append(entry.path)
            elif entry.is_dir(follow_symlinks=False):
                todo.append(Path(entry.path))
    return sorted(found)


def _cgroups_left():
    pattern = re.compile(rf"rlcourse-grade-{_GRADER_PID}-\d+-\d+$")
    roots = {MemoryCgroup.ROOT, CgroupV2._mount() or MemoryCgroup.ROOT}
    found = []
    for root in roots:
        for folder, names, _ in os.walk(root):
            found.extend(os.path.join(folder, n) for n in names if pattern.match(n))
    return sorted(found)
