"""A pre-started Python in a job's sandbox that forks one student process per notebook.

Starting Python and importing numpy and IPython costs about a second of CPU per notebook;
the zygote pays it once per parallel job. It runs inside that job's sandbox, as that job's
unprivileged uid, with nothing imported but public packages (no checks, no grader state),
and is not dumpable (a notebook cannot ptrace it or read its memory). For each notebook
the grader sends it, over the control socket, the notebook's own socket and its output
files (SCM_RIGHTS) and the limits; the zygote forks, and the child:

- empties what an earlier notebook could leave for it: the sandbox's scratch tmpfs
  (``/tmp``, folders made writable first: the child runs as the job's uid, which cannot
  delete inside a folder a notebook made read-only), ``/dev/shm``, ``/dev/mqueue`` and
  the SysV shared memory, semaphores and message queues of the sandbox's IPC namespace;
  then works in a fresh ``/tmp/work``, which is not on ``sys.path`` (`_safe_path`: a module
  a notebook writes there never shadows one another notebook imports);
- lowers its limits to the notebook's (address space, CPU time), reseeds ``random`` and
  numpy's global generator (as a fresh Python would be), and
- serves the grader as `rlcourse_machinery.grading.student` does.

Between notebooks the grader kills every process of the job's uid except the zygote, so
nothing of one notebook is left running when the next starts.
"""

import os
import sys


def _safe_path():
    """Drop the working folder ('' and the cwd, which ``-m`` puts first) from sys.path
    before anything else is imported; ``-P`` does it on Python 3.11+, this for 3.10."""
    here = os.getcwd()
    sys.path[:] = [p for p in sys.path if p not in ("", ".", here)
                   and not p.startswith("/tmp/work")]


_safe_path()

import ctypes  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import signal  # noqa: E402
import socket  # noqa: E402
import stat  # noqa: E402

PR_SET_DUMPABLE = 4
IPC_RMID = 0


def _prctl(option, value):
    try:
        ctypes.CDLL(None, use_errno=True).prctl(option, value, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def _mount_points(folder):
    """The mount points below `folder` (the Python installation, when under /tmp)."""
    found = []
    try:
        with open("/proc/self/mountinfo") as file:
            for line in file:
                where = line.split()[4].replace("\\040", " ")
                if where.startswith(folder.rstrip("/") + "/"):
                    found.append(where)
    except (OSError, IndexError):
        pass
    return found


def _is_dir(path):
    try:
        return stat.S_ISDIR(os.lstat(path).st_mode)
    except OSError:
        return False


def _remove(path):
    """Remove `path`, a folder with all it holds: each folder is made writable (a notebook
    may have made it read-only) and its sub-folders moved up beside `path` before its
    files go, so that no depth of nesting (recursion, PATH_MAX, open files) keeps any."""
    parent, todo = os.path.dirname(path), [path]
    while todo:
        here = todo.pop()
        if not _is_dir(here):
            try:
                os.unlink(here)
            except OSError:
                pass
            continue
        try:
            os.chmod(here, 0o700)
        except OSError:
            pass
        try:
            names = os.listdir(here)
        except OSError:
            names = []
        for name in names:
            child = os.path.join(here, name)
            if _is_dir(child):
                todo.append(_hoist(child, parent))
            else:
                try:
                    os.unlink(child)
                except OSError:
                    pass
        try:
            os.rmdir(here)
        except OSError:
            pass


def _hoist(folder, parent):
    """Move `folder` into `parent` under a fresh name (where it is one level deep); the
    folder itself where it cannot be moved."""
    try:
        os.chmod(folder, 0o700)  # moving a folder writes its '..'
    except OSError:
        pass
    for _ in range(3):
        target = os.path.join(parent, f".wipe-{os.urandom(8).hex()}")
        try:
            os.rename(folder, target)
            return target
        except OSError:
            continue
    return folder


def _wipe(folder="/tmp", mounts=None):
    """Empty `folder`, keeping the mount points in it (read-only binds) and their parents."""
    mounts = _mount_points(folder) if mounts is None else mounts
    try:
        os.chmod(folder, stat.S_IMODE(os.lstat(folder).st_mode) | 0o700)  # where ours
    except OSError:
        pass
    try:
        names = os.listdir(folder)
    except OSError:
        return
    for name in names:
        path = os.path.join(folder, name)
        if path in mounts:
            continue
        if any(m.startswith(path + "/") for m in mounts):
            _wipe(path, mounts)
        else:
            _remove(path)


def _wipe_sysv_ipc():
    """Remove the SysV shared memory, semaphores and message queues an earlier notebook
    left in the sandbox's IPC namespace (they outlive their processes)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
    except OSError:
        return
    remove = {"shm": lambda i: libc.shmctl(i, IPC_RMID, None),
              "sem": lambda i: libc.semctl(i, 0, IPC_RMID),
              "msg": lambda i: libc.msgctl(i, IPC_RMID, None)}
    for kind, rm in remove.items():
        try:
            with open(f"/proc/sysvipc/{kind}") as file:
                rows = file.read().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            try:
                rm(int(row.split()[1]))
            except (IndexError, ValueError):
                pass


def _clean():
    """What a notebook finds: nothing an earlier one left (in a user namespace the
    sandbox's uid owns /tmp and /dev/shm, so a notebook could even have locked those)."""
    for folder in ("/tmp", "/dev/shm"):
        try:
            os.chmod(folder, 0o1777)
        except OSError:
            pass
    _wipe("/tmp")
    _wipe("/dev/shm")
    _wipe("/dev/mqueue")
    _wipe_sysv_ipc()


def _child(control, fds, limits):
    control.close()
    sock_fd, out_fd, err_fd = fds
    os.setsid()
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    os.dup2(out_fd, 1)
    os.dup2(err_fd, 2)
    os.close(out_fd)
    os.close(err_fd)
    _prctl(PR_SET_DUMPABLE, 1)
    _clean()
    os.makedirs("/tmp/work", exist_ok=True)
    os.chdir("/tmp/work")
    memory = int(limits["memory_mb"]) * 2**20
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    cpu = int(limits["timeout"]) + 5
    resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 5))
    import random

    import numpy

    random.seed()
    numpy.random.seed()
    from rlcourse_machinery.grading import student

    student.serve(sock_fd)


def main():
    control = socket.socket(fileno=int(sys.argv[1]))
    os.set_inheritable(control.fileno(), False)
    # what every notebook needs, imported once
    import numpy  # noqa: F401
    from IPython.core.interactiveshell import InteractiveShell  # noqa: F401

    from rlcourse_machinery.grading import core, fixtures, protocol, student  # noqa: F401

    _prctl(PR_SET_DUMPABLE, 0)
    signal.signal(signal.SIGCHLD, signal.SIG_IGN)  # children are reaped at once
    control.sendall(json.dumps({"ready": True, "pid": os.getpid()}).encode() + b"\n")
    while True:
        try:
            message, fds, _, _ = socket.recv_fds(control, 4096, 3)
        except OSError:
            break
        if not message:
            break
        if len(fds) != 3:
            for fd in fds:
                os.close(fd)
            continue
        limits = json.loads(message.decode("utf-8"))
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            try:
                _child(control, fds, limits)
            finally:
                os._exit(1)
        for fd in fds:
            os.close(fd)
        control.sendall(json.dumps({"pid": pid}).encode("utf-8") + b"\n")
    os._exit(0)


if __name__ == "__main__":
    main()
