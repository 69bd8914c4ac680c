"""The student process: runs one notebook's cells, then answers the grader's requests.

Started by `rlcourse_machinery.grading.sandbox` inside the sandbox with a socket to the grader. It
never sees the checks (they are not even readable in the sandbox), never decides a verdict
and never writes a result: it answers the grader's requests (``run_cell`` i, ``lookup``
name, ``call`` a function with arguments, ...) with data (`rlcourse_machinery.grading.protocol`),
and never sends the grader anything it did not ask for. Whatever the notebook does to this
process can change only the answers it gives.

Library trip-wire: the job names the library functions that are each problem's declared
equivalents; they are wrapped before any cell runs, and a reply says which of them ran
during the call. The grader also reads the notebook's source for them.
"""

import importlib
import importlib.util
import os
import re
import signal
import socket
import sys
import time
import traceback

from rlcourse_machinery.grading import protocol
from rlcourse_machinery.grading.protocol import ProtocolError

CELL_NAME = re.compile(r"^<code cell (\d+)>$")
MAX_ITEMS = 100_000      # elements `list` sends of an iterable


class Student:
    def __init__(self, sock):
        self.channel = protocol.Channel(sock)
        self.cells, self.shell, self.current = [], None, 0
        self.library_calls = set()
        self.objects, self.next_id = {}, 1
        self.encoder = protocol.Encoder("student", refer=self._refer)
        self.decoder = protocol.Decoder("student", resolve=self._resolve)
        self.ops = {"job": self.job, "run_cell": self.run_cell, "lookup": self.lookup,
                    "call": self.call, "getattr": self.get_attribute, "getitem": self.get_item,
                    "len": self.length, "list": self.items, "stats": self.stats,
                    "bye": self.bye}

    # the loop -------------------------------------------------------------------------------
    def serve(self):
        """Answer requests until the grader says bye or goes away."""
        while True:
            message, blobs = self.channel.recv(limit=1 << 40)
            if type(message) is not dict or message.get("op") not in self.ops:
                raise ProtocolError("an unknown request")
            out_blobs = []
            reply = {"re": message.get("n")}
            try:
                result = self.ops[message["op"]](message, blobs, out_blobs)
                if "ok" in result:     # a plain result, encoded here; "encoded" already is
                    result["ok"] = self.encoder.encode(result["ok"], out_blobs)
                else:
                    result["ok"] = result.pop("encoded")
                reply.update(result)
            except BaseException as exc:  # noqa: BLE001  (the notebook's code raised)
                if isinstance(exc, KeyboardInterrupt):
                    raise
                out_blobs = []
                reply = {"re": message.get("n"), "error": self.describe(exc)}
            if self.library_calls:
                reply["lib"] = sorted(self.library_calls)
                self.library_calls.clear()
            self.channel.send(reply, out_blobs)

    def _refer(self, value, blobs):
        ident = self.next_id
        self.next_id += 1
        self.objects[ident] = value
        out = {"$": "ref", "id": ident, "t": protocol.type_name(value), "c": callable(value)}
        torch = sys.modules.get("torch")
        if torch is not None and isinstance(value, torch.nn.Module):
            try:
                state = {k: v for k, v in value.state_dict().items()
                         if isinstance(v, torch.Tensor)}
                out["state"] = self.encoder.encode(state, blobs)
            except Exception:  # noqa: BLE001  (a module whose state cannot be read)
                pass
        return out

    def _resolve(self, ident):
        if ident not in self.objects:
            raise ProtocolError(f"no object {ident} was handed out")
        return self.objects[ident]

    def _value(self, message, blobs, key="a"):
        return self.decoder.decode(message.get(key), blobs)

    # requests -------------------------------------------------------------------------------
    def job(self, message, blobs, out):
        cells, equivalents = self._value(message, blobs)
        self.cells = [str(c) for c in cells]
        self._trip_wire(equivalents)
        self._shell()
        return {"ok": {"pid": os.getpid()}}

    def run_cell(self, message, blobs, out):
        from rlcourse_machinery.grading.core import clean_message

        index = self._value(message, blobs)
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
        result = {"seconds": seconds, "cpu": cpu}
        if error is not None:
            info = {"type": type(error).__name__, "message": clean_message(str(error)),
                    "bases": protocol.builtin_bases(error) if isinstance(error, Exception)
                    else [], "not_implemented": isinstance(error, NotImplementedError)}
            info.update(self.where(error))
            if isinstance(error, OSError) and isinstance(error.errno, int):
                info["errno"] = error.errno
            result["error"] = info
        return {"ok": result}

    def lookup(self, message, blobs, out):
        name = self._value(message, blobs)
        namespace = self.shell.user_ns
        if name not in namespace:
            return {"ok": {"missing": True}}
        value = namespace[name]
        library = getattr(value, "__rlcourse_library__", None)
        return {"encoded": {"$": "dict", "k": ["value", "library"],
                            "v": [self.encoder.encode(value, out),
                                  library if isinstance(library, str) else None]}}

    def call(self, message, blobs, out):
        """Call an object with data arguments; reply with the result, the final state of
        the mutable arguments and the gradients of scalar tensors in the result."""
        target = self._resolve(message.get("t"))
        args, kwargs = self._value(message, blobs)
        args, kwargs = list(args), dict(kwargs)
        values = args + list(kwargs.values())
        snapshots = [_snapshot(v) for v in values]
        inputs = protocol.grad_inputs(values)
        result = target(*args, **kwargs)
        encoder = protocol.Encoder("student", refer=self._refer,
                                   tensor_extra=lambda t, b: self._gradients(t, inputs, b))
        reply = {"encoded": encoder.encode(result, out)}
        reply["wb"] = [self._final(v, s, out) for v, s in zip(values, snapshots)]
        return reply

    def get_attribute(self, message, blobs, out):
        target = self._resolve(message.get("t"))
        return {"ok": getattr(target, str(self._value(message, blobs)))}

    def get_item(self, message, blobs, out):
        target = self._resolve(message.get("t"))
        return {"ok": target[self._value(message, blobs)]}

    def length(self, message, blobs, out):
        return {"ok": len(self._resolve(message.get("t")))}

    def items(self, message, blobs, out):
        target = self._resolve(message.get("t"))
        values = []
        for value in target:
            values.append(value)
            if len(values) > MAX_ITEMS:
                raise ValueError(f"more than {MAX_ITEMS} items")
        return {"ok": values}

    def stats(self, message, blobs, out):
        """CPU seconds this process and its children used, all told."""
        return {"ok": {"cpu": _cpu()}}

    def bye(self, message, blobs, out):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)

    # the final state of arguments, gradients ------------------------------------------------
    def _gradients(self, tensor, inputs, blobs):
        torch = sys.modules["torch"]
        if not inputs or tensor.numel() != 1 or not tensor.requires_grad:
            return None
        try:
            grads = torch.autograd.grad([tensor.reshape(())], inputs, retain_graph=True,
                                        allow_unused=True)
        except RuntimeError:
            return None
        return {"grads": [None if g is None else
                          dict(protocol.tensor_fields(g, blobs), **{"$": "tensor"})
                          for g in grads]}

    def _final(self, value, snapshot, blobs):
        """What the grader copies into its own argument after the call (None: nothing)."""
        import numpy as np

        from rlcourse_machinery.grading.fixtures import _Built

        torch = sys.modules.get("torch")
        if isinstance(value, np.ndarray):
            if snapshot == value.tobytes():
                return None
            return self.encoder.encode(value, blobs)
        if isinstance(value, (list, dict, set)):
            try:
                return self.encoder.encode(value, blobs)
            except ProtocolError:
                return None
        if isinstance(value, np.random.Generator):
            return {"$": "rngstate", "s": protocol.generator_state(value)}
        if isinstance(value, _Built):
            return {"$": "fixstate", "s": self.encoder.encode(value.state(), blobs)}
        if torch is not None and isinstance(value, torch.Tensor):
            grad = None if value.grad is None else self.encoder.encode(value.grad, blobs)
            return {"$": "tensorstate", "v": self.encoder.encode(value, blobs), "g": grad}
        if torch is not None and isinstance(value, torch.nn.Module):
            params = dict(value.named_parameters())
            return {"$": "modstate", "tr": bool(value.training),
                    "p": self.encoder.encode({k: p for k, p in params.items()}, blobs),
                    "g": self.encoder.encode({k: p.grad for k, p in params.items()
                                              if p.grad is not None}, blobs)}
        return None

    # helpers --------------------------------------------------------------------------------
    def describe(self, exc):
        info = {"type": type(exc).__name__, "bases": protocol.builtin_bases(exc),
                "message": str(exc)[:protocol.MAX_TEXT],
                "not_implemented": isinstance(exc, NotImplementedError)}
        if isinstance(exc, SystemExit):
            info["bases"] = ["RuntimeError"]
            info["message"] = f"SystemExit({exc.code!r}): the code called sys.exit()"
        try:
            info.update(self.where(exc))
        except Exception:  # noqa: BLE001
            pass
        return info

    def _shell(self):
        from IPython.core.interactiveshell import InteractiveShell
        from traitlets.config import Config

        config = Config()
        config.HistoryManager.enabled = False
        shell = InteractiveShell.instance(config=config)
        shell.compile.get_code_name = lambda raw, transformed, number: \
            f"<code cell {self.current + 1}>"
        import rlcourse_machinery.grading  # noqa: F401  (installs the notebook's exception hook)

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
        """Wrap each declared equivalent, under every name the library gives it (its
        package's re-export and its defining module alike): now for the modules that are
        loaded, and for the others when they are imported."""
        self.pending, self.wrapped = {}, {}
        for qualified in sorted({q for names in equivalents.values() for q in names}):
            module_name, _, attribute = qualified.rpartition(".")
            self.pending.setdefault(module_name, []).append((attribute, qualified))
        for module_name in list(self.pending):
            if module_name in sys.modules:
                self._patch(sys.modules[module_name])
        if self.pending or self.wrapped:
            sys.meta_path.insert(0, _AfterImport(self))

    def _patch(self, module):
        for attribute, qualified in self.pending.pop(module.__name__, []):
            original = getattr(module, attribute, None)
            if callable(original) and not isinstance(original, type):
                self.wrapped[id(original)] = (original, self._wrap(original, qualified))
                home = sys.modules.get(getattr(original, "__module__", None) or "")
                if home is not None and home is not module:
                    self._replace_in(home)
        for name, loaded in list(sys.modules.items()):
            if name.startswith("rlcourse") and loaded is not None:
                self._replace_in(loaded)

    def _replace_in(self, module):
        """Put the wrappers in place of the originals among `module`'s attributes."""
        for key, value in list(vars(module).items()):
            found = self.wrapped.get(id(value))
            if found is not None and found[0] is value:
                setattr(module, key, found[1])

    def _wrap(self, original, qualified):
        calls = self.library_calls

        def tripped(*args, **kwargs):
            calls.add(qualified)
            return original(*args, **kwargs)

        # the name and docstring, but no __wrapped__ that leads back to the original
        for name in ("__name__", "__qualname__", "__doc__", "__module__"):
            setattr(tripped, name, getattr(original, name, None))
        tripped.__rlcourse_library__ = qualified
        return tripped


def _snapshot(value):
    import numpy as np

    return value.tobytes() if isinstance(value, np.ndarray) else None


def _cpu():
    import resource

    own, children = (resource.getrusage(resource.RUSAGE_SELF),
                     resource.getrusage(resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


class _AfterImport:
    """A meta-path finder that patches a library module right after it is first imported."""

    def __init__(self, student):
        self.student, self.busy = student, set()

    def find_spec(self, name, path=None, target=None):
        if not name.startswith("rlcourse") or name in self.busy:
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
                student._replace_in(module)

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
        student.serve()  # until the grader says bye or goes away
    except (protocol.StudentGone, ProtocolError, OSError):
        pass
    os._exit(0)


if __name__ == "__main__":
    main()
