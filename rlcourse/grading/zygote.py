"""A pre-started Python in a job's sandbox that forks one student process per notebook.

Starting Python and importing numpy and IPython costs about a second of CPU per notebook;
the zygote pays it once per parallel job. It runs inside that job's sandbox, as that job's
unprivileged uid, with nothing imported but public packages (no checks, no grader state),
and is not dumpable (a notebook cannot ptrace it or read its memory). For each notebook
the grader sends it, over the control socket, the notebook's own socket and its output
files (SCM_RIGHTS) and the limits; the zygote forks, and the child:

- empties the sandbox's scratch tmpfs (``/tmp``: what an earlier notebook left there) and
  works in a fresh ``/tmp/work``;
- lowers its limits to the notebook's (address space, CPU time), reseeds ``random`` and
  numpy's global generator (as a fresh Python would be), and
- serves the grader as `rlcourse.grading.student` does.

Between notebooks the grader kills every process of the job's uid except the zygote, so
nothing of one notebook is left running when the next starts.
"""

import ctypes
import json
import os
import resource
import shutil
import signal
import socket
import sys

PR_SET_DUMPABLE = 4


def _prctl(option, value):
    try:
        ctypes.CDLL(None, use_errno=True).prctl(option, value, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def _wipe(folder="/tmp"):
    for name in os.listdir(folder):
        path = os.path.join(folder, name)
        try:
            if os.path.isdir(path) and not os.path.islink(path):
                shutil.rmtree(path, ignore_errors=True)
            else:
                os.unlink(path)
        except OSError:
            pass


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
    _wipe("/tmp")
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
    from rlcourse.grading import student

    student.serve(sock_fd)


def main():
    control = socket.socket(fileno=int(sys.argv[1]))
    os.set_inheritable(control.fileno(), False)
    # what every notebook needs, imported once
    import numpy  # noqa: F401
    from IPython.core.interactiveshell import InteractiveShell  # noqa: F401

    from rlcourse.grading import core, fixtures, protocol, student  # noqa: F401

    _prctl(PR_SET_DUMPABLE, 0)
    signal.signal(signal.SIGCHLD, signal.SIG_IGN)  # children are reaped at once
    control.sendall(b'{"ready": true}\n')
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
