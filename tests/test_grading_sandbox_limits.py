"""The sandbox's limits and isolation between notebooks (`rlcourse_machinery.grading.sandbox`).

Unit tests (uids, the bwrap command line, cgroup v2 file handling on a fake cgroupfs, the
choice between root and user namespace) run everywhere; the tests that grade real notebooks
need a working sandbox (bubblewrap, and a memory cgroup) and skip without one.
"""

import os
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell

from rlcourse_machinery.grading import sandbox
from rlcourse_machinery.grading.runner import grade_many, sandbox_status

pytestmark = pytest.mark.slow     # notebooks graded in the sandbox: not in the fast tier

ROOT = Path(__file__).resolve().parents[1]
SOLVED_00 = ROOT / "solutions" / "00_start_here.ipynb"
SANDBOXED = sandbox_status()[0]
needs_sandbox = pytest.mark.skipif(not SANDBOXED, reason="no working sandbox here")
AS_ROOT = os.geteuid() == 0


def solved_00_with(tmp_path, name, *sources):
    """Solved exercise 00 (13 points) with `sources` appended as code cells."""
    notebook = nbformat.read(SOLVED_00, as_version=4)
    notebook.cells.extend(new_code_cell(source) for source in sources)
    path = tmp_path / name
    nbformat.write(notebook, path)
    return path


# --- 1. one uid per job ----------------------------------------------------------------------

def test_every_slot_a_grader_can_have_gets_its_own_uid():
    uids = [sandbox.slot_uid(slot) for slot in range(sandbox.SLOTS)]
    assert len(set(uids)) == len(uids) == sandbox.MAX_JOBS + 2  # one job, workers, probe
    assert len({sandbox.slot_uid(slot) for slot in range(1024)}) == 1024
    assert min(uids) >= sandbox.UID_BASE and max(uids) <= 2**32 - 2


def test_graders_with_different_pids_get_different_uids(monkeypatch):
    mine = {sandbox.slot_uid(slot) for slot in range(sandbox.SLOTS)}
    monkeypatch.setattr(sandbox, "_GRADER_PID", sandbox._GRADER_PID + 1)
    theirs = {sandbox.slot_uid(slot) for slot in range(sandbox.SLOTS)}
    assert not mine & theirs


def test_more_jobs_than_uids_are_refused_with_a_clear_message():
    sandbox.check_jobs(sandbox.MAX_JOBS)
    with pytest.raises(ValueError, match=r"at most 1024 .*--jobs"):
        sandbox.check_jobs(sandbox.MAX_JOBS + 1)
    with pytest.raises(ValueError, match="at most 1024"):
        sandbox.slot_uid(sandbox.SLOTS)


# --- 2. each notebook starts clean -----------------------------------------------------------

PLANT = r"""
import os, stat
for where in ["/tmp/work", "/tmp", "/dev/shm"]:
    for name in ["gymnasium", "matplotlib"]:
        try:
            os.makedirs(f"{where}/{name}", exist_ok=True)
            with open(f"{where}/{name}/__init__.py", "w") as file:
                file.write("raise ImportError('planted by an earlier notebook')\n")
            os.chmod(f"{where}/{name}", 0o555)
        except OSError as error:
            print(where, error)
"""

# a checkout or a Python under /tmp is bound read-only into the sandbox's /tmp: its top folder
OURS_UNDER_TMP = sorted({Path(r).relative_to("/tmp").parts[0] for r in sandbox._read_only_roots()
                         if str(r).startswith("/tmp/")})
SEE_NOTHING = r"""
import os, sys
assert "" not in sys.path and os.getcwd() not in sys.path, sys.path
assert set(os.listdir("/tmp/work")) <= {".ipython", ".matplotlib"}, os.listdir("/tmp/work")
assert sorted(set(os.listdir("/tmp")) - set(OURS_UNDER_TMP)) == ["work"], os.listdir("/tmp")
assert not os.listdir("/dev/shm"), os.listdir("/dev/shm")
import matplotlib
assert "planted" not in (matplotlib.__file__ or "")
""".replace("OURS_UNDER_TMP", repr(OURS_UNDER_TMP))


@needs_sandbox
def test_what_a_notebook_leaves_in_its_folders_does_not_reach_the_next(tmp_path):
    hostile = solved_00_with(tmp_path, "mallory_00_start_here.ipynb", PLANT)
    honest = solved_00_with(tmp_path, "alice_00_start_here.ipynb",
                            "import matplotlib\nmatplotlib.use('Agg')\n")
    looking = solved_00_with(tmp_path, "bob_00_start_here.ipynb", SEE_NOTHING)
    reports = grade_many([hostile, honest, looking], timeout=90, memory_mb=2000)
    assert [r["score"] for r in reports] == [13, 13, 13], [r["error"] for r in reports]
    assert reports[1]["error"] is None and reports[2]["error"] is None, reports[2]["error"]


@needs_sandbox
def test_shared_memory_is_writable_and_does_not_reach_the_next_notebook(tmp_path):
    shm = ("from multiprocessing import shared_memory\n"
           "block = shared_memory.SharedMemory(name='leak', create=True, size=4096)\n"
           "block.buf[:4] = b'leak'\n")
    hostile = solved_00_with(tmp_path, "mallory_00_start_here.ipynb", shm)
    looking = solved_00_with(tmp_path, "bob_00_start_here.ipynb", SEE_NOTHING)
    reports = grade_many([hostile, looking], timeout=90, memory_mb=2000)
    assert [r["error"] for r in reports] == [None, None]


@pytest.mark.skipif(not AS_ROOT, reason="needs root to become an unprivileged user")
def test_the_wipe_empties_read_only_folders_as_an_unprivileged_user():
    """As the sandbox's uid (not root, who ignores permissions), in a forked child."""
    from rlcourse_machinery.grading import zygote

    folder = Path("/tmp") / f"rlcourse-test-wipe-{os.getpid()}"
    folder.mkdir()
    os.chown(folder, 65534, 65534)
    pid = os.fork()
    if pid == 0:
        try:
            os.setgid(65534)
            os.setuid(65534)
            locked = folder / "a" / "b"
            locked.mkdir(parents=True)
            (locked / "f.py").write_text("x")
            os.chmod(locked, 0o555)
            os.chmod(locked.parent, 0o555)
            (folder / "link").symlink_to("/etc")
            deep = os.open(folder, os.O_RDONLY)
            for _ in range(3000):  # deeper than PATH_MAX, recursion and open files allow
                os.mkdir("d", 0o700, dir_fd=deep)
                inner = os.open("d", os.O_RDONLY, dir_fd=deep)
                os.fchmod(deep, 0o555)  # read-only once it holds the next
                os.close(deep)
                deep = inner
            os.close(deep)
            zygote._wipe(str(folder))
            os._exit(0 if not os.listdir(folder) else 3)
        finally:
            os._exit(4)
    _, status = os.waitpid(pid, 0)
    subprocess.run(["rm", "-rf", str(folder)], check=False)
    assert os.waitstatus_to_exitcode(status) == 0


def test_python_does_not_put_the_working_folder_on_its_path():
    flags = sandbox.python_flags()
    env = sandbox.environment()
    if sys.version_info >= (3, 11):
        assert "-P" in flags and env["PYTHONSAFEPATH"] == "1"


# --- 3. memory limits ------------------------------------------------------------------------

def fake_v2(tmp_path, monkeypatch, *, subtree="memory pids", procs=""):
    """A cgroup2 mount at tmp_path/cg where this process sits in /grader."""
    mount = tmp_path / "cg"
    mine = mount / "grader"
    mine.mkdir(parents=True)
    (mount / "cgroup.controllers").write_text("cpu memory pids\n")
    (mine / "cgroup.controllers").write_text("memory pids\n")
    (mine / "cgroup.subtree_control").write_text(subtree + "\n")
    (mine / "cgroup.procs").write_text(procs)
    (tmp_path / "mountinfo").write_text(
        f"30 23 0:26 / /sys/fs/cgroup/memory rw - cgroup cgroup rw,memory\n"
        f"42 32 0:39 / {mount} rw,relatime shared:9 - cgroup2 cgroup2 rw\n")
    (tmp_path / "cgroup").write_text("4:memory:/elsewhere\n0::/grader\n")
    monkeypatch.setattr(sandbox.CgroupV2, "MOUNTINFO", tmp_path / "mountinfo")
    monkeypatch.setattr(sandbox.CgroupV2, "SELF", tmp_path / "cgroup")
    real_mkdir = Path.mkdir

    def mkdir(path, *args, **kwargs):  # the kernel fills a new cgroup with its files
        real_mkdir(path, *args, **kwargs)
        if mine in path.parents:
            for name in ("memory.max", "memory.swap.max", "memory.oom.group", "cgroup.procs",
                         "cgroup.kill"):
                (path / name).write_text("")
            (path / "memory.events").write_text("low 0\nhigh 0\nmax 0\noom 0\noom_kill 0\n")

    monkeypatch.setattr(Path, "mkdir", mkdir)
    monkeypatch.setattr(sandbox, "_rmdir", lambda path: __import__("shutil").rmtree(path))
    return mine


def test_cgroup_v2_found_from_proc_self_cgroup_and_limits_written(tmp_path, monkeypatch):
    mine = fake_v2(tmp_path, monkeypatch)
    group = sandbox.CgroupV2.make(1000 * 2**20)
    assert group is not None and group.path.parent == mine
    assert (group.path / "memory.max").read_text() == str(1000 * 2**20)
    assert (group.path / "memory.swap.max").read_text() == "0"
    assert (group.path / "memory.oom.group").read_text() == "1"
    assert group.add(4242) and (group.path / "cgroup.procs").read_text() == "4242"
    assert not group.killed_for_memory()
    (group.path / "memory.events").write_text("low 0\nhigh 0\nmax 7\noom 1\noom_kill 1\n")
    assert group.killed_for_memory()
    (group.path / "cgroup.procs").write_text("")
    group.close()
    assert (group.path / "cgroup.kill").exists() is False and not group.path.exists()


def test_cgroup_v2_enables_the_memory_controller_for_its_children(tmp_path, monkeypatch):
    mine = fake_v2(tmp_path, monkeypatch, subtree="pids")
    group = sandbox.CgroupV2.make(2**30)
    assert group is not None
    assert "+memory" in (mine / "cgroup.subtree_control").read_text()
    group.close()


def test_cgroup_v2_without_the_memory_controller_is_not_used(tmp_path, monkeypatch):
    mine = fake_v2(tmp_path, monkeypatch)
    (mine / "cgroup.controllers").write_text("pids\n")
    assert sandbox.CgroupV2.make(2**30) is None
    assert "memory" in sandbox.CgroupV2.problem()


def test_without_any_memory_cgroup_grading_is_refused_naming_the_fix(monkeypatch):
    monkeypatch.setattr(sandbox.CgroupV2, "make", classmethod(lambda cls, limit: None))
    monkeypatch.setattr(sandbox.MemoryCgroup, "make", classmethod(lambda cls, limit: None))
    sandbox.available.cache_clear()
    try:
        ok, reason = sandbox.available()
    finally:
        sandbox.available.cache_clear()
    assert not ok and "memory" in reason and "cgroup" in reason
    assert "systemd-run" in reason and "Delegate=yes" in reason
    assert "--no-sandbox" not in reason


def test_the_hint_puts_the_fix_first_and_no_sandbox_last():
    hint = sandbox.INSTALL_HINT
    assert hint.index("apt-get install bubblewrap") < hint.index("--no-sandbox")
    assert hint.index("user namespaces") < hint.index("--no-sandbox")
    assert hint.index("run the grader as root") < hint.index("--no-sandbox")
    assert "unsafe" in hint[hint.index("--no-sandbox") - 80:]


needs_v1 = pytest.mark.skipif(not (SANDBOXED and sandbox.MemoryCgroup._parent() is not None),
                              reason="no writable cgroup v1 memory hierarchy here")

MEMFD = ("import os\nchunk = b'x' * 2**20\nfds = [os.memfd_create('hog') for _ in range(30)]\n"
         "for fd in fds:\n    for _ in range(50):\n        os.write(fd, chunk)\n")
TMPFS = ("chunk = b'x' * 2**20\n"
         "for i in range(30):\n"
         "    with open(f'/tmp/work/big{i}', 'wb') as file:\n"
         "        for _ in range(50):\n            file.write(chunk)\n")
SHM = TMPFS.replace("/tmp/work/", "/dev/shm/")
SOCKETS = ("import resource, socket\n"
           "hard = resource.getrlimit(resource.RLIMIT_NOFILE)[1]\n"
           "resource.setrlimit(resource.RLIMIT_NOFILE, (min(hard, 40000), hard))\n"
           "pairs = []\n"
           "for _ in range(15000):\n"
           "    a, b = socket.socketpair()\n    a.setblocking(False)\n"
           "    try:\n        while True:\n            a.send(b'x' * 65536)\n"
           "    except BlockingIOError:\n        pairs.append((a, b))\n")


@needs_v1
@pytest.mark.parametrize("source", [MEMFD, TMPFS, SHM, SOCKETS],
                         ids=["memfd", "tmp", "dev_shm", "socket_buffers"])
def test_shared_memory_counts_against_the_limit(tmp_path, source):
    hog = solved_00_with(tmp_path, "mallory_00_start_here.ipynb", source)
    honest = solved_00_with(tmp_path, "alice_00_start_here.ipynb")
    hogged, after = grade_many([hog, honest], timeout=90, memory_mb=1000, disk_mb=2000)
    assert "ran out of memory" in (hogged["error"] or ""), hogged["error"]
    assert after["score"] == 13 and after["error"] is None, after["error"]
    assert not sandbox.leftovers()["cgroups"]


# --- 4. grading as an ordinary user ----------------------------------------------------------

def test_an_ordinary_user_gets_a_user_namespace(monkeypatch):
    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    monkeypatch.setattr(sandbox, "_userns_problem", lambda: None)
    assert sandbox.mode() == "userns"
    command = sandbox.bwrap_command(["python"], sandbox.slot_uid(1), 16, processes=8)
    assert "--unshare-user" in command and "--disable-userns" in command
    uid = str(sandbox.slot_uid(1))
    assert command[command.index("--uid") + 1] == uid
    assert "setpriv" not in command
    assert command[-4:] == ["prlimit", "--nproc=8:8", "--", "python"]


def test_root_keeps_setpriv(monkeypatch):
    monkeypatch.setattr(os, "geteuid", lambda: 0)
    assert sandbox.mode() == "root"
    command = sandbox.bwrap_command(["python"], 1234567, 16)
    assert "--unshare-user" not in command and "setpriv" in command
    assert "--reuid=1234567" in command


def test_an_ordinary_user_without_user_namespaces_is_refused(monkeypatch, tmp_path):
    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    (tmp_path / "max").write_text("0\n")
    monkeypatch.setattr(sandbox, "MAX_USER_NAMESPACES", tmp_path / "max")
    sandbox.available.cache_clear()
    try:
        ok, reason = sandbox.available()
    finally:
        sandbox.available.cache_clear()
    assert not ok and "user namespaces" in reason and "--no-sandbox" not in reason


# --- 5. a Python under /tmp -----------------------------------------------------------------

def test_python_under_tmp_is_bound_after_the_scratch_tmpfs(monkeypatch):
    monkeypatch.setattr(sandbox, "_python_roots", lambda: [Path("/tmp/pyX/venv")])
    command = sandbox.bwrap_command(["python"], 1234567, 16)
    tmpfs = command.index("/tmp", command.index("--tmpfs"))
    bound = [i for i, a in enumerate(command) if a == "--ro-bind" and
             command[i + 1] == "/tmp/pyX/venv"]
    assert bound and bound[0] > tmpfs
    checks = command.index(str(sandbox._package_dir() / "grading" / "checks"))
    assert checks > bound[0]


@pytest.mark.skipif(not SANDBOXED, reason="no working sandbox here")
def test_a_venv_under_tmp_runs_in_the_sandbox(tmp_path, monkeypatch):
    venv = Path("/tmp") / f"rlcourse-test-venv-{os.getpid()}"
    try:
        subprocess.run([sys.executable, "-m", "venv", "--without-pip",
                        "--system-site-packages", str(venv)], check=True, timeout=120)
        python = str(venv / "bin" / "python")
        monkeypatch.setattr(sandbox, "_python_roots", lambda: sorted(
            {Path(sys.base_prefix).resolve(), venv}))
        program = [python, "-c", "import sys, numpy; print(sys.prefix)"]
        result = subprocess.run(sandbox.bwrap_command(program, sandbox.slot_uid(0), 16),
                                capture_output=True, text=True, timeout=60,
                                env=sandbox.environment(), cwd="/")
        assert result.returncode == 0, result.stderr
        assert result.stdout.strip() == str(venv)
    finally:
        subprocess.run(["rm", "-rf", str(venv)], check=False)


# --- 6. nothing left behind ------------------------------------------------------------------

@needs_sandbox
def test_nothing_is_left_behind_after_a_batch(tmp_path):
    sandbox.close_zygotes()  # the earlier tests' (a zygote lasts while its grader runs)
    left = sandbox.leftovers()
    assert not any(left.values()), left
    paths = [solved_00_with(tmp_path, f"s{i}_00_start_here.ipynb",
                            "import subprocess\nsubprocess.Popen(['sleep', '1000'])\n"
                            "open('/tmp/work/x', 'w').write('x')\n") for i in range(2)]
    reports = grade_many(paths, timeout=90, jobs=2)
    assert [r["score"] for r in reports] == [13, 13], [r["error"] for r in reports]
    sandbox.close_zygotes()
    left = sandbox.leftovers(wait=5)
    assert not any(left.values()), left


@pytest.mark.skipif(not AS_ROOT, reason="needs root to run a process as a sandbox uid")
def test_leftovers_finds_processes_files_and_cgroups(tmp_path):
    uid = sandbox.slot_uid(sandbox.SLOTS - 2)
    stray = Path("/tmp") / f"rlcourse-test-stray-{os.getpid()}"
    stray.write_text("x")
    os.chown(stray, uid, uid)
    sleeper = subprocess.Popen(["setpriv", f"--reuid={uid}", f"--regid={uid}",
                                "--clear-groups", "sleep", "60"])
    try:
        for _ in range(100):
            if sleeper.pid in sandbox.leftovers()["processes"]:
                break
            __import__("time").sleep(0.02)
        left = sandbox.leftovers()
        assert sleeper.pid in left["processes"] and str(stray) in left["files"]
    finally:
        sleeper.kill()
        sleeper.wait()
        stray.unlink()
    assert not any(sandbox.leftovers(wait=5).values())


@needs_sandbox
def test_a_fresh_student_process_runs_in_a_memory_cgroup_of_its_own():
    """The path without the zygote (the fallback when it cannot start)."""
    process = sandbox.StudentProcess(timeout=30, memory_mb=500, sandboxed=True, slot=7)
    try:
        assert process.cgroup is not None
        for _ in range(200):
            if process.process.pid in process.cgroup.pids():
                break
            __import__("time").sleep(0.01)
        assert process.process.pid in process.cgroup.pids()
        assert process.poll() is None and not process.memory_exceeded
    finally:
        process.close()
    assert not process.cgroup.path.exists()
    assert not sandbox.leftovers(uids=[process.uid], wait=5)["processes"]


# --- the machinery in the sandbox: only the student side -------------------------------------
@needs_sandbox
def test_the_sandbox_holds_the_library_and_only_the_student_side_of_the_machinery(tmp_path):
    probe = ("import importlib.util as u, os, rlcourse_machinery as m\n"
             "import rlcourse.tabular, rlcourse.data\n"
             "names = ['grading.runner', 'grading.sandbox', 'grading.checks.ex00_start_here',\n"
             "         'bench.grading', 'train._runs', 'cli']\n"
             "def there(name):\n"
             "    try:\n"
             "        return u.find_spec('rlcourse_machinery.' + name) is not None\n"
             "    except ModuleNotFoundError:\n"
             "        return False\n"
             "found = [n for n in names if there(n)]\n"
             "files = sorted(os.listdir(os.path.dirname(m.__file__)))\n"
             "raise RuntimeError(f'found {found} files {files}')")
    [report] = grade_many([solved_00_with(tmp_path, "00_start_here.ipynb", probe)], timeout=300)
    assert report["score"] == 13, report["error"]
    assert "found [] files ['__init__.py', 'grading']" in report["error"], report["error"]
