"""The grader's side of the protocol (`rlcourse_machinery.grading.protocol`): it asks, it reads data.

`Connection` sends one request at a time and reads exactly its reply: a message that is
not the reply to the request just sent, or not of the reply's shape, ends the notebook
with `ProtocolError`. `StudentObject` stands for an object that stays in the student
process (a function of the notebook, or what it returned): calling it sends the arguments
as data and returns data; its attributes, items and length are asked for the same way.
"""

import numpy as np

from rlcourse_machinery.grading import protocol
from rlcourse_machinery.grading.fixtures import Fixture
from rlcourse_machinery.grading.protocol import ProtocolError, StudentError, student_error

REPLY_KEYS = frozenset({"re", "ok", "error", "wb", "lib"})
ERROR_FIELDS = {"type": (str, 60), "message": (str, protocol.MAX_TEXT), "first_line": (str, 80),
                "function": (str, 80), "cell": (int, None), "line": (int, None),
                "errno": (int, None), "not_implemented": (bool, None)}


class Connection:
    """One student process, seen from the grader."""

    def __init__(self, channel, deadline=None, limit=protocol.MAX_MESSAGE):
        self.channel, self.deadline, self.limit = channel, deadline, limit
        self.requests = 0
        self.library_calls = set()

    def request(self, op, value=None, target=None, originals=(), grad_inputs=None):
        """Send one request and return its decoded result (`StudentError` if the student's
        code raised). `originals`: the grader's objects whose final state comes back."""
        self.requests += 1
        blobs = []
        encoded = protocol.Encoder("grader").encode(value, blobs)
        message = {"op": op, "n": self.requests, "a": encoded}
        if target is not None:
            message["t"] = target
        try:
            self.channel.send(message, blobs)
        except OSError as error:
            raise protocol.StudentGone(f"the connection broke: {error}") from None
        reply, blobs = self.channel.recv(self.deadline, self.limit)
        return self._read(reply, blobs, originals, grad_inputs)

    def _read(self, reply, blobs, originals, grad_inputs):
        if type(reply) is not dict or not set(reply) <= REPLY_KEYS:
            raise ProtocolError("a reply with unexpected fields")
        if reply.get("re") != self.requests:
            raise ProtocolError("a message that is not the reply to the grader's request")
        lib = reply.get("lib", [])
        if type(lib) is not list or len(lib) > 50 or not all(type(n) is str for n in lib):
            raise ProtocolError("a malformed list of library calls")
        self.library_calls.update(n[:200] for n in lib)
        if "error" in reply:
            raise student_error(_error_info(reply["error"]))
        if "ok" not in reply:
            raise ProtocolError("a reply without a result")
        decoder = protocol.Decoder("grader", grad_inputs=grad_inputs)
        result = decoder.decode(reply["ok"], blobs)
        states = reply.get("wb", [])
        if originals and (type(states) is not list or len(states) != len(originals)):
            raise ProtocolError("a reply with the wrong number of argument states")
        for original, state in zip(originals, states or []):
            if state is not None:
                _apply(original, state, blobs)
        return result

    def call(self, target, args, kwargs):
        """``target(*args, **kwargs)`` in the student process (`target` a reference id)."""
        originals = list(args) + list(kwargs.values())
        value = self.request("call", (tuple(args), kwargs), target=target, originals=originals,
                             grad_inputs=protocol.grad_inputs(originals))
        return wrap(self, value)


def wrap(connection, value):
    """Data as it is; references (also inside containers) as `StudentObject`s."""
    if isinstance(value, protocol.Ref):
        return StudentObject(connection, value)
    if type(value) in (list, tuple):
        items = [wrap(connection, v) for v in value]
        return items if type(value) is list else tuple(items)
    if type(value) is dict:
        return {k: wrap(connection, v) for k, v in value.items()}
    return value


class StudentObject:
    """An object in the student process: a notebook function, or what one returned."""

    __slots__ = ("_connection", "_ref")

    def __init__(self, connection, ref):
        self._connection, self._ref = connection, ref

    def __call__(self, *args, **kwargs):
        return self._connection.call(self._ref.id, args, kwargs)

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        if name == "state_dict" and self._ref.state is not None:
            return lambda: dict(self._ref.state)
        value = self._connection.request("getattr", name, target=self._ref.id)
        return wrap(self._connection, value)

    def __getitem__(self, key):
        return wrap(self._connection, self._connection.request("getitem", key,
                                                               target=self._ref.id))

    def __len__(self):
        n = self._connection.request("len", None, target=self._ref.id)
        if type(n) is not int or n < 0:
            raise ProtocolError("a length that is not a non-negative integer")
        return n

    def __iter__(self):
        values = self._connection.request("list", None, target=self._ref.id)
        if type(values) is not list:
            raise ProtocolError("a list that is not a list")
        return iter(wrap(self._connection, values))

    def parameters(self):
        """The module's parameters (by value, from its state) where it is a torch module."""
        if self._ref.state is None:
            return self.__getattr__("parameters")()
        return iter(v for v in self._ref.state.values() if v.is_floating_point())

    @property
    def is_module(self):
        """A torch module (its state came with it)."""
        return self._ref.state is not None

    @property
    def type_name(self):
        return self._ref.type_name

    @property
    def is_callable(self):
        return self._ref.is_callable

    def __repr__(self):
        return repr(self._ref)


def _error_info(info):
    """The student's error description, every field checked and bounded."""
    if type(info) is not dict:
        raise ProtocolError("a malformed error")
    out = {}
    for key, (kind, limit) in ERROR_FIELDS.items():
        value = info.get(key)
        if type(value) is kind:
            out[key] = value[:limit] if limit else value
    bases = info.get("bases")
    out["bases"] = [b[:40] for b in bases[:20] if type(b) is str] if type(bases) is list else []
    out.setdefault("type", "Exception")
    out.setdefault("message", "")
    return out


def _apply(original, state, blobs):
    """Copy a final argument state from the student process into the grader's `original`
    (in place, only where the type and shape agree)."""
    if type(state) is not dict:
        raise ProtocolError("a malformed argument state")
    tag = state.get("$")
    decode = protocol.Decoder("grader").decode
    if tag == "rngstate":
        if isinstance(original, np.random.Generator):
            protocol.set_generator_state(original, state.get("s"))
        return
    if tag == "fixstate":
        if isinstance(original, Fixture):
            original.update(decode(state.get("s"), blobs))
        return
    if tag == "tensorstate":
        _apply_tensor(original, decode(state.get("v"), blobs), decode(state.get("g"), blobs))
        return
    if tag == "modstate":
        _apply_module(original, state, decode, blobs)
        return
    new = decode(state, blobs)
    if isinstance(original, np.ndarray) and isinstance(new, np.ndarray):
        if new.shape == original.shape and original.flags.writeable:
            np.copyto(original, new, casting="unsafe")
    elif type(original) is list and type(new) is list:
        original[:] = new
    elif type(original) is dict and type(new) is dict:
        original.clear()
        original.update(new)
    elif type(original) is set and type(new) is set:
        original.clear()
        original.update(new)


def _apply_tensor(original, value, grad):
    import torch

    if not isinstance(original, torch.Tensor) or not isinstance(value, torch.Tensor):
        return
    with torch.no_grad():
        if value.shape == original.shape:
            original.copy_(value.to(original.dtype))
    if isinstance(grad, torch.Tensor) and grad.shape == original.shape:
        original.grad = grad.to(original.dtype)


def _apply_module(original, state, decode, blobs):
    import torch

    if not isinstance(original, torch.nn.Module):
        return
    params, grads = decode(state.get("p"), blobs), decode(state.get("g"), blobs)
    if type(params) is not dict or type(grads) is not dict:
        raise ProtocolError("a malformed module state")
    if type(state.get("tr")) is bool:
        original.train(state["tr"])
    for name, parameter in original.named_parameters():
        new = params.get(name)
        if isinstance(new, torch.Tensor) and new.shape == parameter.shape:
            with torch.no_grad():
                parameter.copy_(new.to(parameter.dtype))
        grad = grads.get(name)
        parameter.grad = grad.to(parameter.dtype) if isinstance(grad, torch.Tensor) and \
            grad.shape == parameter.shape else None
