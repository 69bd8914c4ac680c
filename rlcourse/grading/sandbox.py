"""The sandbox a student notebook runs in, and the limits that hold for the whole notebook.

`start` launches `rlcourse.grading.student` with a socket to the grader:

- under bubblewrap (``bwrap``): a new mount, PID, network, IPC and UTS namespace whose file
  system holds only what running the notebook needs, read-only: ``/usr``, ``/etc``, the
  Python installation and the installed `rlcourse` package, with
  ``rlcourse/grading/checks`` replaced by an empty folder; and ``/tmp``, its own scratch
  folder, a tmpfs of ``disk_mb`` (the disk it may write). The course checkout
  (``solutions/``), the instructor's home and the other submissions are not in it.
- as an unprivileged user: bwrap builds the mounts as root (the Python installation may
  live under a home that only root can enter, e.g. pyenv in /root), then runs ``setpriv``
  inside the sandbox, which drops to a uid of its own (`slot_uid`; one per parallel job)
  with no capabilities, no supplementary groups and no-new-privs before Python starts. So
  ``/etc/shadow`` and anything not world-readable stay unreadable, and the process limit
  (RLIMIT_NPROC counts the processes of a uid) holds per notebook.
- memory: every process is limited to ``memory_mb`` of address space; the notebook's
  processes together are held to ``memory_mb`` by a memory cgroup where the grader can
  make one (cgroup v1, `MemoryCgroup`), and in any case by a watchdog thread that sums the
  resident memory of all of them (those of its uid, or the process tree without a sandbox)
  and kills them all when the sum passes ``memory_mb``.

Without a working bubblewrap `available` says why and the grader refuses, unless the
instructor asked for ``--no-sandbox``: then the notebook runs as the grader's user in a
scratch folder, with the same time and memory limits, and every report says so.
"""

import atexit
import json
import os
import resource
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from functools import lru_cache
from pathlib import Path

OUTPUT_LIMIT = 64 * 2**20      # bytes per written file (stdout included)
UID_BASE = 1_000_000           # sandbox uids: UID_BASE + 64 * grader's pid + slot
INSTALL_HINT = ("install bubblewrap (Debian/Ubuntu: `sudo apt-get install bubblewrap`, "
                "Fedora: `sudo dnf install bubblewrap`) and run the grader as root, so that "
                "each notebook runs as an unprivileged user in its own sandbox; or pass "
                "--no-sandbox to grade unsandboxed (every report then says so)")


def slot_uid(slot: int) -> int:
    """A uid for parallel job `slot` of this grader, distinct from other graders'."""
    return UID_BASE + 64 * (os.getpid() % 4194304) + slot % 64  # pids are < 2**22


def _package_dir() -> Path:
    return Path(__file__).resolve().parents[1]


def _python_roots():
    roots = {Path(sys.prefix).resolve(), Path(sys.base_prefix).resolve(),
             Path(sys.executable).resolve().parent.parent}
    return sorted(r for r in roots if str(r) not in ("/", "/usr"))


def _mounts():
    """bwrap arguments for the read-only part of the sandbox's file system."""
    args, made = [], set()

    def parents(path: Path):
        for parent in reversed(path.parents):
            text = str(parent)
            if text == "/" or text in made or text.startswith("/usr"):
                continue
            made.add(text)
            args.extend(["--perms", "0755", "--dir", text])

    args += ["--ro-bind", "/usr", "/usr"]
    for name in ("bin", "sbin", "lib", "lib32", "lib64", "libx32"):
        path = Path("/") / name
        if path.is_symlink():
            args += ["--symlink", os.readlink(path), str(path)]
        elif path.is_dir():
            args += ["--ro-bind", str(path), str(path)]
    args += ["--ro-bind", "/etc", "/etc"]
    for root in _python_roots():
        if not any(str(root).startswith(str(other) + "/") for other in _python_roots()):
            parents(root)
            args += ["--ro-bind", str(root), str(root)]
    package = _package_dir()
    if not any(str(package).startswith(str(root) + "/") for root in _python_roots()):
        parents(package)
        args += ["--ro-bind", str(package), str(package)]
    checks = package / "grading" / "checks"
    args += ["--tmpfs", str(checks), "--remount-ro", str(checks)]
    return args


def _drop(uid):
    return ["setpriv", f"--reuid={uid}", f"--regid={uid}", "--clear-groups",
            "--inh-caps=-all", "--bounding-set=-all", "--no-new-privs", "--"]


def bwrap_command(program, uid, disk_mb):
    return ["bwrap", "--unshare-pid", "--unshare-net", "--unshare-ipc", "--unshare-uts",
            "--unshare-cgroup-try", "--die-with-parent", "--new-session",
            *_mounts(), "--proc", "/proc", "--dev", "/dev",
            "--perms", "1777", "--size", str(int(disk_mb) * 2**20), "--tmpfs", "/tmp",
            "--perms", "1777", "--dir", "/tmp/work", "--chdir", "/tmp/work", *_drop(uid), *program]


@lru_cache(maxsize=1)
def available():
    """``(ok, reason)``: can this machine run a notebook in the sandbox described above?"""
    if shutil.which("bwrap") is None:
        return False, "bubblewrap (bwrap) is not installed"
    if shutil.which("setpriv") is None:
        return False, "setpriv (util-linux) is not installed"
    if os.geteuid() != 0:
        return False, ("the grader is not running as root, so it cannot run notebooks as "
                       "another, unprivileged user")
    probe = [sys.executable, "-s", "-B", "-c",
             "import os, numpy, rlcourse.grading as g\n"
             "assert os.getuid() != 0\n"
             "try:\n    open('/etc/shadow').read(1)\nexcept OSError:\n    pass\n"
             "else:\n    raise SystemExit('/etc/shadow is readable')\n"
             "assert not g.exercises(), 'the checks are readable'\n"]
    try:
        result = subprocess.run(bwrap_command(probe, slot_uid(63), 16), capture_output=True,
                                text=True, timeout=60, env=environment(), cwd="/",
                                preexec_fn=_limits(60, 4096, 64))
    except (OSError, subprocess.TimeoutExpired) as error:
        return False, f"bubblewrap cannot start a sandbox here: {error}"
    if result.returncode != 0:
        detail = (result.stderr.strip().splitlines() or ["no message"])[-1][:200]
        return False, f"bubblewrap cannot start a working sandbox here: {detail}"
    return True, ("bubblewrap: own uid, read-only Python, own scratch folder, no network, "
                  "checks and other files hidden")


def environment(home="/tmp/work"):
    env = {
        "PATH": "/usr/local/bin:/usr/bin:/bin",
        "HOME": home, "TMPDIR": "/tmp" if home == "/tmp/work" else home,
        "MPLBACKEND": "Agg", "MPLCONFIGDIR": str(Path(home) / ".matplotlib"),
        "PYTHONDONTWRITEBYTECODE": "1", "PYTHONNOUSERSITE": "1",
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
        if processes:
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
        self.logs = Path(tempfile.mkdtemp(prefix="rlcourse-grade-"))
        ours, theirs = socket.socketpair()
        self.sock = ours
        fd = theirs.fileno()
        program = [sys.executable, "-s", "-B", "-u", "-m", "rlcourse.grading.student", str(fd)]
        if sandboxed:
            _kill_uid(self.uid)  # a leftover of an earlier grader with the same uid
            command, cwd, env = bwrap_command(program, self.uid, disk_mb), "/", environment()
        else:
            work = self.logs / "work"
            work.mkdir()
            command, cwd, env = program, str(work), environment(str(work))
            processes = 0
        self.memory_exceeded = False
        with open(self.logs / "stdout", "wb") as out, open(self.logs / "stderr", "wb") as err:
            self.process = subprocess.Popen(command, cwd=cwd, env=env, stdin=subprocess.DEVNULL,
                                            stdout=out, stderr=err, pass_fds=[fd],
                                            preexec_fn=_limits(timeout, memory_mb, processes),
                                            start_new_session=True)
        theirs.close()
        self._stop = threading.Event()
        self._watchdog = threading.Thread(target=self._watch, daemon=True)
        self._watchdog.start()

    def _pids(self):
        if self.uid is not None:
            return _pids_of_uid(self.uid)
        return _descendants(self.process.pid)

    def _ended(self):
        """True once the process is gone for good (the watchdog then stops)."""
        return self.process.poll() is not None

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
        if self.uid is not None:
            _kill_uid(self.uid)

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
        kill what is left, and remove the logs."""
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

    def poll(self):
        return self.process.poll()

    def status(self):
        code = self.process.poll()
        if code is None:
            return "still running"
        return f"killed by signal {-code}" if code < 0 else f"exit status {code}"


class MemoryCgroup:
    """A cgroup (v1 memory controller) holding one notebook's processes, when this machine
    lets the grader make one: the kernel then holds the memory limit across all of them
    (the watchdog stays as a second line). `make` returns None where none can be made."""

    ROOT = Path("/sys/fs/cgroup/memory")
    _count = 0

    def __init__(self, path, limit):
        self.path, self.limit = path, limit

    @classmethod
    def make(cls, limit_bytes):
        parent = cls._parent()
        if parent is None:
            return None
        cls._count += 1
        path = parent / f"rlcourse-grade-{os.getpid()}-{cls._count}"
        try:
            path.mkdir()
            (path / "memory.limit_in_bytes").write_text(str(int(limit_bytes)))
            swap = path / "memory.memsw.limit_in_bytes"
            if swap.exists():
                try:
                    swap.write_text(str(int(limit_bytes)))
                except OSError:
                    pass
        except OSError:
            try:
                path.rmdir()
            except OSError:
                pass
            return None
        return cls(path, limit_bytes)

    @classmethod
    def _parent(cls):
        try:
            for line in Path("/proc/self/cgroup").read_text().splitlines():
                _, controllers, where = line.split(":", 2)
                if "memory" in controllers.split(","):
                    parent = cls.ROOT / where.lstrip("/")
                    if parent.is_dir() and os.access(parent, os.W_OK):
                        return parent
        except OSError:
            pass
        return cls.ROOT if cls.ROOT.is_dir() and os.access(cls.ROOT, os.W_OK) else None

    def add(self, pid):
        try:
            (self.path / "cgroup.procs").write_text(str(pid))
            return True
        except OSError:
            return False

    def killed_for_memory(self):
        try:
            for line in (self.path / "memory.oom_control").read_text().splitlines():
                if line.startswith("oom_kill ") and int(line.split()[1]) > 0:
                    return True
            return int((self.path / "memory.max_usage_in_bytes").read_text()) >= self.limit
        except (OSError, ValueError):
            return False

    def close(self):
        for _ in range(50):
            try:
                self.path.rmdir()
                return
            except OSError:
                try:
                    for pid in (self.path / "cgroup.procs").read_text().split():
                        os.kill(int(pid), signal.SIGKILL)
                except (OSError, ValueError):
                    pass
                time.sleep(0.02)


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
    """`rlcourse.grading.zygote` running in the sandbox of job `slot`."""

    def __init__(self, slot, processes, disk_mb):
        self.slot, self.uid, self.key = slot, slot_uid(slot), (processes, disk_mb)
        ours, theirs = socket.socketpair()
        self.control = ours
        fd = theirs.fileno()
        program = [sys.executable, "-s", "-B", "-u", "-m", "rlcourse.grading.zygote", str(fd)]
        _kill_uid(self.uid)
        self.process = subprocess.Popen(
            bwrap_command(program, self.uid, disk_mb), cwd="/", env=environment(),
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            pass_fds=[fd], preexec_fn=_limits(10**7, None, processes + 1),
            start_new_session=True)
        theirs.close()
        self.control.settimeout(120)
        self.reader = self.control.makefile("rb")
        try:
            ready = self.reader.readline()
        except OSError:
            ready = b""
        self.control.settimeout(30)
        if not ready:
            self.close()
            raise OSError("the sandbox's Python did not start")
        pids = _pids_of_uid(self.uid)
        self.pid = min(pids) if pids else None  # the only process of the uid so far

    def alive(self):
        return self.process.poll() is None and self.pid is not None

    def fork(self, sock_fd, out_fd, err_fd, limits):
        socket.send_fds(self.control, [json.dumps(limits).encode("utf-8")],
                        [sock_fd, out_fd, err_fd])
        line = self.reader.readline()
        if not line:
            raise OSError("the sandbox's Python stopped")
        return json.loads(line)["pid"]

    def clear(self):
        """Kill every process of the job's uid except the zygote. When some keep coming
        back (a fork loop racing the kills), the whole sandbox goes: the kernel kills every
        process of its PID namespace, and the next notebook gets a new zygote."""
        if _kill_uid(self.uid, rounds=20, spare=self.pid):
            return True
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
        _kill_uid(self.uid)
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass


_zygotes = {}


def zygote(slot, processes, disk_mb):
    """This process's zygote for `slot`, started (or restarted) when needed."""
    current = _zygotes.get(slot)
    if current is not None and (not current.alive() or current.key != (processes, disk_mb)):
        current.close()
        current = None
    if current is None:
        current = _zygotes[slot] = Zygote(slot, processes, disk_mb)
    return current


@atexit.register
def _close_zygotes():
    for current in list(_zygotes.values()):
        current.close()
    _zygotes.clear()


class ForkedStudent(StudentProcess):
    """A student process forked by the job's zygote (same interface as StudentProcess)."""

    def __init__(self, *, timeout, memory_mb, processes=64, disk_mb=256, sandboxed=True,
                 slot=0):
        self.memory_mb, self.sandboxed = memory_mb, True
        self.zygote = zygote(slot, processes, disk_mb)
        if not self.zygote.clear():
            self.zygote = zygote(slot, processes, disk_mb)
        self.uid = self.zygote.uid
        self.logs = Path(tempfile.mkdtemp(prefix="rlcourse-grade-"))
        ours, theirs = socket.socketpair()
        self.sock = ours
        self.memory_exceeded = False
        self.exited = False
        with open(self.logs / "stdout", "wb") as out, open(self.logs / "stderr", "wb") as err:
            try:
                self.zygote.fork(theirs.fileno(), out.fileno(), err.fileno(),
                                 {"timeout": timeout, "memory_mb": memory_mb})
            finally:
                theirs.close()
        self.process = None
        self.cgroup = MemoryCgroup.make(memory_mb * 2**20)
        if self.cgroup is not None:
            for pid in self._pids():  # the child waits for its job: nothing ran yet
                self.cgroup.add(pid)
        self._stop = threading.Event()
        self._watchdog = threading.Thread(target=self._watch, daemon=True)
        self._watchdog.start()

    def _pids(self):
        return [p for p in _pids_of_uid(self.uid) if p != self.zygote.pid]

    def _ended(self):
        return False          # the zygote's child: watched until close()

    def kill(self):
        self.zygote.clear()

    @property
    def memory_exceeded(self):
        return self._over or (self.cgroup is not None and self.cgroup.killed_for_memory())

    @memory_exceeded.setter
    def memory_exceeded(self, value):
        self._over = value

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
