"""The student process: runs one notebook's cells, then answers the grader's calls.

Started by `rlcourse.grading.sandbox` as ``python -m rlcourse.grading.student FD`` inside
the sandbox, with FD a socket to the grader. It never sees the checks (they are not even
readable in the sandbox), never decides a verdict and never writes a result: it only runs
what the grader asks (``run_cell`` i, ``lookup`` name, then calls on what it handed out)
and sends back values (`rlcourse.grading.wire`). Whatever the notebook does to this
process can change only the answers it gives.

Library trip-wire: the job names the library functions that are each problem's declared
equivalents (CONTRACT point 5); they are wrapped before any cell runs, and a reply says
which of them ran during the call. The grader also reads the notebook's source for them.
"""

import functools
import importlib
import importlib.util
import os
import re
import signal
import socket
import sys
import time
import traceback

from rlcourse.grading import rpc, wire

CELL_NAME = re.compile(r"^<code cell (\d+)>$")


class Student:
    def __init__(self, sock):
        self.peer = rpc.Peer(wire.Channel(sock), "student",
                             handlers={"job": self.job, "run_cell": self.run_cell,
                                       "lookup": self.lookup, "stats": self.stats,
                                       "bye": self.bye},
                             describe=self.where)
        self.peer._extend_reply = self._extend_reply
        self.cells, self.shell, self.current = [], None, 0
        self.library_calls = set()

    # operations ---------------------------------------------------------------------------
    def job(self, cells, equivalents):
        self.cells = list(cells)
        self._trip_wire(equivalents)
        self._shell()
        return {"pid": os.getpid()}

    def run_cell(self, index):
        from rlcourse.grading.core import clean_message

        self.current = index
        start, cpu = time.perf_counter(), _cpu()
        error = None
        try:
            outcome = self.shell.run_cell(self.cells[index], store_history=False)
            error = outcome.error_in_exec or outcome.error_before_exec
        except BaseException as exc:  # noqa: BLE001  (the shell itself stopped)
            error = exc
        seconds, cpu = time.perf_counter() - start, _cpu() - cpu
        sys.stdout.flush()
        sys.stderr.flush()
        if error is None:
            return {"seconds": seconds, "cpu": cpu}
        info = {"type": type(error).__name__, "message": clean_message(str(error)),
                "bases": rpc._bases(error) if isinstance(error, Exception) else [],
                "not_implemented": isinstance(error, NotImplementedError)}
        info.update(self.where(error))
        if isinstance(error, OSError):
            info["errno"] = error.errno
        return {"seconds": seconds, "cpu": cpu, "error": info}

    def lookup(self, name):
        namespace = self.shell.user_ns
        if name not in namespace:
            return {"missing": True}
        value = namespace[name]
        library = getattr(value, "__rlcourse_library__", None)
        return {"value": value, "library": library if isinstance(library, str) else None}

    def stats(self):
        """CPU seconds this process and its children used, all told."""
        return {"cpu": _cpu()}

    def bye(self):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)

    # helpers ------------------------------------------------------------------------------
    def _shell(self):
        from IPython.core.interactiveshell import InteractiveShell
        from traitlets.config import Config

        config = Config()
        config.HistoryManager.enabled = False
        shell = InteractiveShell.instance(config=config)
        shell.compile.get_code_name = lambda raw, transformed, number: \
            f"<code cell {self.current + 1}>"
        import rlcourse.grading  # noqa: F401  (installs the notebook's exception hook)

        self.shell = shell

    def where(self, exc):
        """The innermost line of a notebook cell in `exc`'s traceback."""
        frames = traceback.extract_tb(exc.__traceback__)
        for frame in reversed(frames):
            match = CELL_NAME.match(frame.filename or "")
            if match:
                cell = int(match.group(1))
                source = self.cells[cell - 1] if 0 < cell <= len(self.cells) else ""
                first = next((line.strip() for line in source.splitlines() if line.strip()),
                             "")
                return {"cell": cell, "line": frame.lineno, "first_line": first[:80],
                        "function": frame.name}
        return {}

    def _trip_wire(self, equivalents):
        """Wrap each declared equivalent: now if its module is loaded, else when it is."""
        self.pending = {}
        for qualified in sorted({q for names in equivalents.values() for q in names}):
            module_name, _, attribute = qualified.rpartition(".")
            self.pending.setdefault(module_name, []).append((attribute, qualified))
        for module_name in list(self.pending):
            if module_name in sys.modules:
                self._patch(sys.modules[module_name])
        if self.pending:
            sys.meta_path.insert(0, _AfterImport(self))

    def _patch(self, module):
        for attribute, qualified in self.pending.pop(module.__name__, []):
            original = getattr(module, attribute, None)
            if callable(original) and not isinstance(original, type):
                setattr(module, attribute, self._wrap(original, qualified))

    def _wrap(self, original, qualified):
        calls = self.library_calls

        @functools.wraps(original)
        def tripped(*args, **kwargs):
            calls.add(qualified)
            return original(*args, **kwargs)

        tripped.__rlcourse_library__ = qualified
        return tripped

    def _extend_reply(self, reply):
        if self.library_calls:
            reply["lib"] = sorted(self.library_calls)
            self.library_calls.clear()


def _cpu():
    import resource

    own, children = (resource.getrusage(resource.RUSAGE_SELF),
                     resource.getrusage(resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


class _AfterImport:
    """A meta-path finder that patches a module right after it is first imported."""

    def __init__(self, student):
        self.student, self.busy = student, set()

    def find_spec(self, name, path=None, target=None):
        if name not in self.student.pending or name in self.busy:
            return None
        self.busy.add(name)
        try:
            spec = importlib.util.find_spec(name)
        finally:
            self.busy.discard(name)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        loader, student = spec.loader, self.student

        class Loader:
            def create_module(self, spec):
                return loader.create_module(spec)

            def exec_module(self, module):
                loader.exec_module(module)
                student._patch(module)

        spec.loader = Loader()
        return spec


def main():
    serve(int(sys.argv[1]))


def serve(fd):
    """Answer the grader on socket `fd` until it says bye or goes away; never returns."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a huge output fails a write, not us
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    sock = socket.socket(fileno=fd)
    os.set_inheritable(fd, False)
    os.environ["RLCOURSE_GRADING"] = "1"
    student = Student(sock)
    try:
        student.peer._wait([])  # serve until the grader says bye or goes away
    except rpc.PeerDied:
        pass
    os._exit(0)


if __name__ == "__main__":
    main()
