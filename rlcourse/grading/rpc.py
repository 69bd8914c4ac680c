"""Calls between the grader and a student process, both ways, over one `wire.Channel`.

Either side sends a request (``call``, ``getattr``, ... on an object the other side handed
out) and then serves the other side's requests until its reply comes, so a student's
function that calls the check's ``policy`` runs the policy in the grader in the middle of
the grader's call. A reply carries the result, the final state of the call's mutable
arguments (written back into the caller's objects) and, from the student side, a gradient
record for each returned tensor that requires grad: the grader rebuilds such a tensor
with `_RemoteGrad`, whose backward asks the student process for the vector-Jacobian
product, so ``loss.backward()`` in a check fills the check's own tensors' ``.grad`` with
the student's first-order gradients.
"""

import builtins
import time

from rlcourse.grading import wire

MESSAGE_LIMIT = 2000


class StudentError(Exception):
    """The student's code raised; `info` says what and where (see `Peer.describe`).

    The class raised is a subclass of this and of the builtin exception the student's
    error derives from (``ValueError``, ``NotImplementedError``, ...), so a check that
    expects a ``ValueError`` from bad input still sees one.
    """

    info: dict = {}


class CallbackError(Exception):
    """The check's callable (a policy, an environment) raised when the other side called it."""


class PeerDied(Exception):
    """The other process closed the connection or broke the protocol."""


class PeerTimeout(Exception):
    """No answer before the deadline."""


_classes = {}


def student_error(info):
    """A `StudentError` of the builtin type named by ``info["bases"]``."""
    base = next((getattr(builtins, name) for name in info.get("bases", [])
                 if isinstance(getattr(builtins, name, None), type)
                 and issubclass(getattr(builtins, name), Exception)), Exception)
    if base not in _classes:
        _classes[base] = type(f"Student{base.__name__}", (StudentError, base), {})
    error = _classes[base](str(info.get("message", ""))[:MESSAGE_LIMIT])
    error.info = info
    return error


def _bases(exc):
    return [k.__name__ for k in type(exc).__mro__
            if k.__module__ == "builtins" and issubclass(k, Exception)]


class Peer:
    """One side of the connection. `side` is ``"grader"`` or ``"student"``.

    `handlers` maps extra operation names (``lookup``, ``run_cell``) to functions
    ``handler(args) -> value``. `describe(exc)` returns the dictionary that goes back when
    serving a request raised (the student side fills in the cell and line).
    """

    def __init__(self, channel, side, handlers=None, describe=None):
        self.channel, self.side = channel, side
        self.codec = wire.Codec(side, self)
        self.handlers = dict(handlers or {})
        self.describe = describe or (lambda exc: {})
        self.deadline = None          # time.monotonic() value; the grader sets it
        self.grads = {}               # student side: gid -> (tensor, inputs)
        self._next_grad = 1
        self.on_reply = None          # grader side: called with each reply's extras
        self.callback_errors = {}     # grader side: id -> exception raised by a check's callable
        self.requests = 0             # requests sent (a check's calls into the student process)

    # asking -------------------------------------------------------------------------------
    def request(self, op, target, args=(), kwargs=None, extra=None):
        blobs, originals = [], []
        payload = self.codec.encode((tuple(args), tuple((kwargs or {}).items())), blobs,
                                    originals)
        self.requests += 1
        message = {"op": op, "t": target, "a": payload}
        if extra:
            message["x"] = extra
        try:
            self.channel.send(message, blobs)
        except OSError as error:
            raise PeerDied(f"the connection broke: {error}") from None
        return self._wait(originals)

    def _wait(self, originals):
        while True:
            try:
                message, blobs = self.channel.recv(self.deadline)
            except TimeoutError:
                raise PeerTimeout("no answer before the time limit") from None
            except (EOFError, OSError, wire.WireError) as error:
                raise PeerDied(str(error)) from None
            if not isinstance(message, dict):
                raise PeerDied("a message that is not a dictionary")
            if message.get("op") == "reply":
                return self._reply(message, blobs, originals)
            self._serve(message, blobs)

    def _reply(self, message, blobs, originals):
        try:
            self.codec.apply_writeback(originals, message.get("wb") or [], blobs)
            if self.on_reply is not None:
                self.on_reply(message)
            if "error" in message:
                raise self._error(message["error"])
            try:
                return self.codec.decode(message.get("ok"), blobs,
                                         grad=lambda value, record: self._rebuild(
                                             value, record, originals))
            except RecursionError:
                raise student_error({"type": "ValueError", "bases": ["ValueError"],
                                     "message": "the value your code returned is nested too "
                                     "deeply to be checked"}) from None
        except (wire.WireError, KeyError, TypeError, ValueError, IndexError,
                AttributeError) as error:
            if isinstance(error, StudentError):
                raise
            raise PeerDied(f"a malformed reply ({type(error).__name__}: {error})") from None

    def _error(self, info):
        if not isinstance(info, dict):
            raise wire.WireError("malformed error")
        if self.side == "grader":
            return student_error(info)
        original = info.get("callback")
        # the check's own callable raised: the student's code sees an error of that type
        error = student_error(info)
        error.args = (f"{info.get('message', '')}",)
        if original is not None:
            error.callback = original
        return error

    def _rebuild(self, value, record, originals):
        torch = wire._torch()
        inputs = []
        for index, name in record.get("in", []):
            original = originals[int(index)]
            if name is not None:
                original = dict(original.named_parameters())[name]
            inputs.append(original)
        value = value.detach()
        if not any(t.requires_grad for t in inputs):
            return value.requires_grad_(True)
        return _remote_grad_class(torch).apply(self, int(record["id"]), value, *inputs)

    # serving ------------------------------------------------------------------------------
    def _serve(self, message, blobs):
        out_blobs, mutables, snapshots = [], [], []
        reply = {"op": "reply"}
        try:
            op, target = message.get("op"), message.get("t")
            args, kwitems = self.codec.decode(message.get("a"), blobs, mutables)
            snapshots = [wire.snapshot(m) for m in mutables]
            kwargs = dict(kwitems)
            result = self._dispatch(op, target, args, kwargs, message.get("x") or {})
            grad = self._grad_recorder(mutables) if self.side == "student" else None
            reply["ok"] = self.codec.encode(result, out_blobs, grad=grad)
        except (wire.WireError, PeerDied, PeerTimeout):
            raise
        except BaseException as exc:  # the served code raised: report it, keep serving
            if isinstance(exc, KeyboardInterrupt):
                raise
            out_blobs = []
            reply.pop("ok", None)
            reply["error"] = self._describe_error(exc)
        try:
            reply["wb"] = self.codec.writeback(mutables, out_blobs, snapshots)
        except Exception:  # noqa: BLE001  (an object the served code broke: no write-back)
            reply["wb"] = []
        self._extend_reply(reply)
        self.channel.send(reply, out_blobs)

    def _extend_reply(self, reply):
        """Hook for the student side (library trip-wire)."""

    def _describe_error(self, exc):
        info = {"type": type(exc).__name__, "bases": _bases(exc),
                "message": str(exc)[:MESSAGE_LIMIT],
                "not_implemented": isinstance(exc, NotImplementedError)}
        if isinstance(exc, SystemExit):
            info["bases"] = ["RuntimeError"]
            info["message"] = f"SystemExit({exc.code!r}): the code called sys.exit()"
        if self.side == "grader":
            ident = len(self.callback_errors) + 1
            self.callback_errors[ident] = exc
            info["callback"] = ident
        else:
            callback = getattr(exc, "callback", None)
            if callback is not None:
                info["callback"] = callback
            try:
                info.update(self.describe(exc))
            except Exception:  # noqa: BLE001
                pass
        return info

    def _dispatch(self, op, target, args, kwargs, extra):
        if op in self.handlers:
            return self.handlers[op](*args, **kwargs)
        if op == "vjp" and self.side == "student":
            return self._vjp(int(target), *args)
        obj = self.codec.exported(target)
        if op == "call":
            return obj(*args, **kwargs)
        if op == "getattr":
            return getattr(obj, str(args[0]))
        if op == "setattr":
            return setattr(obj, str(args[0]), args[1])
        if op == "getitem":
            return obj[args[0]]
        if op == "setitem":
            obj[args[0]] = args[1]
            return None
        if op == "len":
            return len(obj)
        if op == "list":
            return list(obj)
        raise wire.WireError(f"unknown operation {op!r}")

    # gradients (student side) -------------------------------------------------------------
    def _grad_recorder(self, mutables):
        torch = wire._torch()
        if torch is None:
            return None
        inputs, spec = [], []
        for index, value in enumerate(mutables):
            if isinstance(value, torch.Tensor) and value.requires_grad:
                inputs.append(value)
                spec.append([index, None])
            elif isinstance(value, torch.nn.Module):
                for name, parameter in value.named_parameters():
                    if parameter.requires_grad:
                        inputs.append(parameter)
                        spec.append([index, name])

        def record(tensor):
            if not spec:
                return {"id": 0, "in": []}
            gid = self._next_grad
            self._next_grad += 1
            self.grads[gid] = (tensor, inputs)
            return {"id": gid, "in": spec}

        return record

    def _vjp(self, gid, grad_output):
        torch = wire._torch()
        tensor, inputs = self.grads[gid]
        if not tensor.requires_grad:
            return [None] * len(inputs)
        if tensor.grad_fn is None:  # the student returned an input itself
            return [grad_output if t is tensor else None for t in inputs]
        grads = torch.autograd.grad([tensor], inputs, [grad_output.to(tensor.dtype)],
                                    retain_graph=True, allow_unused=True)
        return list(grads)


_GRAD_CLASS = None


def _remote_grad_class(torch):
    global _GRAD_CLASS
    if _GRAD_CLASS is None:
        class _RemoteGrad(torch.autograd.Function):
            """A tensor computed in the student process; backward asks it for the VJP."""

            @staticmethod
            def forward(ctx, peer, gid, value, *inputs):
                ctx.peer, ctx.gid = peer, gid
                ctx.shapes = [(t.dtype, t.shape) for t in inputs]
                return value.clone()

            @staticmethod
            def backward(ctx, grad_output):
                grads = ctx.peer.request("vjp", ctx.gid, (grad_output.detach(),))
                out = []
                for g, (dtype, shape) in zip(grads, ctx.shapes):
                    if g is None or not isinstance(g, torch.Tensor) or g.shape != shape:
                        out.append(None)
                    else:
                        out.append(g.to(dtype))
                return (None, None, None, *out)

        _GRAD_CLASS = _RemoteGrad
    return _GRAD_CLASS


def now():
    return time.monotonic()
