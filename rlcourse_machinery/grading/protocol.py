"""The grader's protocol with a student process: data only, and one way.

The grader asks, the student process answers; the student process never asks anything of
the grader, and nothing it sends is ever run, imported, looked up or turned into a live
object in the grader. A message is a JSON header plus raw byte blobs (array and tensor
data), framed as::

    8 bytes: header length   header (UTF-8 JSON)   for each blob: 8 bytes length, bytes

What crosses (`encode`, `decode`):

* both ways: None, bool, int, float, str, bytes, tuples, lists, dicts and sets of them,
  numpy arrays (not of dtype object) and scalars, torch tensors by value;
* grader to student only, built there from an allow-list: environments (a registered
  Gymnasium id with its keyword arguments, `Env`), fixtures (`rlcourse_machinery.grading.fixtures`:
  a table policy, a seeded bandit, ...), ``np.random.Generator`` states and torch modules
  made of ``torch.nn`` layers (the student process rebuilds them);
* student to grader only: a *reference* to an object that stays in the student process
  (a function, a trained network, anything that is not data). The grader can only send
  the reference back in a later request (call it, read an attribute, an item, its length):
  the object itself never leaves the student process.

After a call, the student process sends the final state of the call's mutable arguments
as data (the grader copies it into its own arrays, lists, generators and fixtures, after
checking types and shapes), and for each scalar tensor it returns that requires grad, its
gradient with respect to the call's tensor arguments (and the parameters of its module
arguments), as arrays: `GradientOf` then gives the check an ordinary tensor whose
``backward()`` puts those gradients into the check's own tensors' ``.grad``.

Every limit is checked before the work it bounds: a message's size (`MAX_MESSAGE`) before
it is read, nesting (`MAX_DEPTH`) and the number of values (`MAX_VALUES`) while decoding,
each array's size against its blob. A message that breaks any rule raises
`ProtocolError`, which ends the notebook's grading with that error, never the grader.
"""

import builtins
import json
import struct
import time

MAX_MESSAGE = 32 << 20          # bytes in one message from the student process
MAX_HEADER = 8 << 20            # bytes of its JSON header
MAX_DEPTH = 48                  # nesting of a value
MAX_VALUES = 2_000_000          # values in one message
MAX_TEXT = 2000                 # characters kept of an error message
BIT_GENERATORS = ("PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64")


class ProtocolError(Exception):
    """A message that breaks the protocol: too large, malformed, or not what was asked."""


class StudentGone(Exception):
    """The student process closed the connection (it exited, crashed or was killed)."""


class StudentTimeout(Exception):
    """No answer before the deadline."""


class StudentError(Exception):
    """The student's code raised; `info` says what and where (type, message, cell, line).

    The class raised is a subclass of this and of the builtin exception the student's
    error derives from (``ValueError``, ``NotImplementedError``, ...), so a check that
    expects a ``ValueError`` from bad input still sees one.
    """

    info: dict = {}


_error_classes = {}


def student_error(info):
    """A `StudentError` of the builtin type named by ``info["bases"]``."""
    base = next((getattr(builtins, name) for name in info.get("bases", [])
                 if isinstance(getattr(builtins, name, None), type)
                 and issubclass(getattr(builtins, name), Exception)
                 and not issubclass(getattr(builtins, name), (OSError, Warning))), Exception)
    if base not in _error_classes:
        _error_classes[base] = type(f"Student{base.__name__}", (StudentError, base), {})
    error = _error_classes[base](info.get("message", ""))
    error.info = info
    return error


def builtin_bases(exc):
    """Names of the builtin exception classes `exc` derives from."""
    return [k.__name__ for k in type(exc).__mro__
            if k.__module__ == "builtins" and issubclass(k, Exception)]


# --- framing ---------------------------------------------------------------------------------

def pack(message, blobs):
    header = json.dumps({"m": message, "b": [len(b) for b in blobs]},
                        separators=(",", ":")).encode("utf-8")
    return b"".join([struct.pack(">Q", len(header)), header, *map(bytes, blobs)])


class Channel:
    """Framed messages over a connected socket; `recv` waits at most until `deadline` and
    reads at most `limit` bytes in all."""

    def __init__(self, sock):
        self.sock = sock
        self.buffer = bytearray()
        self._timeout = "unset"

    def send(self, message, blobs=()):
        self.sock.sendall(pack(message, list(blobs)))

    def _read(self, n, deadline):
        while len(self.buffer) < n:
            timeout = None
            if deadline is not None:
                timeout = deadline - time.monotonic()
                if timeout <= 0:
                    raise StudentTimeout("no answer in time")
            if timeout != self._timeout:
                self.sock.settimeout(timeout)
                self._timeout = timeout
            try:
                chunk = self.sock.recv(min(max(n - len(self.buffer), 1), 1 << 20))
            except TimeoutError:
                raise StudentTimeout("no answer in time") from None
            except OSError as error:
                raise StudentGone(f"the connection broke: {error}") from None
            if not chunk:
                raise StudentGone("the other process closed the connection")
            self.buffer += chunk
        out = bytes(self.buffer[:n])
        del self.buffer[:n]
        return out

    def recv(self, deadline=None, limit=MAX_MESSAGE):
        """``(message, blobs)``; `ProtocolError` for anything malformed or over `limit`."""
        (size,) = struct.unpack(">Q", self._read(8, deadline))
        if size > min(limit, MAX_HEADER):
            raise ProtocolError(f"a message too large: its header alone is {size:,} bytes, "
                                f"larger than the limit of {min(limit, MAX_HEADER):,}")
        header = parse_json(self._read(size, deadline))
        if not isinstance(header, dict) or not isinstance(header.get("b"), list) \
                or "m" not in header:
            raise ProtocolError("a message without the header fields m and b")
        sizes = header["b"]
        if not all(type(n) is int and n >= 0 for n in sizes) or \
                size + 8 * len(sizes) + sum(sizes) > limit:
            raise ProtocolError(f"a message too large (larger than the limit of {limit:,} "
                                "bytes) or with malformed sizes")
        blobs = [self._read(n, deadline) for n in sizes]
        return header["m"], blobs


def parse_json(raw):
    """JSON text to plain data, or `ProtocolError` (never RecursionError or MemoryError)."""
    try:
        return json.loads(raw.decode("utf-8"))
    except (ValueError, UnicodeDecodeError, RecursionError, MemoryError) as error:
        raise ProtocolError(f"a header that is not valid JSON ({type(error).__name__})") from None


# --- values ----------------------------------------------------------------------------------

class Ref:
    """A reference to an object that stays in the student process (grader side: what the
    student's function returned, or the function itself). `StudentObject` in the runner
    wraps it with calls."""

    __slots__ = ("id", "type_name", "is_callable", "state")

    def __init__(self, ident, type_name, is_callable, state=None):
        self.id, self.type_name, self.is_callable, self.state = ident, type_name, \
            is_callable, state

    def __repr__(self):
        return f"<{self.type_name} in the student's process>"


class Env:
    """An environment the student process makes: ``gym.make(id, **kwargs)``."""

    def __init__(self, env_id, kwargs=None, max_episode_steps=None):
        self.id, self.kwargs, self.max_episode_steps = str(env_id), dict(kwargs or {}), \
            max_episode_steps

    @classmethod
    def of(cls, env):
        """The `Env` that rebuilds a ``gym.make`` environment of the grader's, or None."""
        spec = getattr(env, "spec", None)
        if spec is None:
            return None
        return cls(spec.id, spec.kwargs, spec.max_episode_steps)


class Encoder:
    """Turns values into JSON-able data and blobs.

    `side` is ``"grader"`` (may send environments, fixtures, generators and modules, and
    refuses anything else that is not data: a check passes no callables) or ``"student"``
    (sends references for what is not data, via `refer`)."""

    def __init__(self, side, refer=None, tensor_extra=None):
        self.side, self.refer, self.tensor_extra = side, refer, tensor_extra

    def encode(self, value, blobs):
        return self._enc(value, blobs, 0)

    def _enc(self, value, blobs, depth):
        if depth > MAX_DEPTH:
            raise ProtocolError(f"a value nested more than {MAX_DEPTH} deep")
        kind = type(value)
        if value is None or kind in (bool, int, float, str):
            return value
        if kind is bytes:
            blobs.append(value)
            return {"$": "bytes", "b": len(blobs) - 1}
        rec = lambda v: self._enc(v, blobs, depth + 1)  # noqa: E731
        if kind in (tuple, list, set, frozenset):
            tag = {tuple: "tuple", list: "list"}.get(kind, "set")
            return {"$": tag, "v": [rec(v) for v in value]}
        if kind is dict:
            return {"$": "dict", "k": [rec(k) for k in value], "v": [rec(v) for v in value.values()]}
        np = _numpy()
        if isinstance(value, np.ndarray) and not value.dtype.hasobject and kind is np.ndarray:
            blobs.append(np.ascontiguousarray(value).tobytes())
            return {"$": "nd", "d": value.dtype.str, "s": list(value.shape), "b": len(blobs) - 1}
        if isinstance(value, np.generic) and value.dtype.kind in "biufcmM?":
            blobs.append(value.tobytes())
            return {"$": "npscalar", "d": value.dtype.str, "b": len(blobs) - 1}
        torch = _torch()
        if torch is not None and isinstance(value, torch.Tensor) and \
                type(value) in (torch.Tensor, torch.nn.Parameter):
            out = dict(tensor_fields(value, blobs), **{"$": "tensor"})
            if self.tensor_extra is not None:
                out.update(self.tensor_extra(value, blobs) or {})
            return out
        if self.side == "grader":
            return self._grader_only(value, blobs, depth)
        if self.refer is None:
            raise ProtocolError(f"cannot send a {type_name(value)}")
        return self.refer(value, blobs)

    def _grader_only(self, value, blobs, depth):
        from rlcourse_machinery.grading.fixtures import Fixture

        np, torch = _numpy(), _torch()
        if isinstance(value, Fixture):
            return {"$": "fixture", "kind": value.kind, "data": self._enc(value.data, blobs, depth + 1)}
        if isinstance(value, np.random.Generator):
            return {"$": "rng", "s": generator_state(value)}
        if isinstance(value, Env):
            return {"$": "env", "id": value.id, "kw": self._enc(value.kwargs, blobs, depth + 1),
                    "max": value.max_episode_steps}
        env = _gym_env(value)
        if env is not None:
            return self._grader_only(env, blobs, depth)
        if torch is not None and isinstance(value, torch.nn.Module):
            return self._module(value, blobs, depth)
        raise TypeError(f"a check can pass the student's code only data, environments and "
                        f"fixtures, not a {type_name(value)}")

    def _module(self, module, blobs, depth):
        from rlcourse_machinery.grading.fixtures import module_spec

        return {"$": "module", "m": self._enc(module_spec(module), blobs, depth + 1)}


class Decoder:
    """Builds values from data. On the grader's side only plain data, tensors and
    references come out (`ProtocolError` for anything else); the student's side also
    builds environments, fixtures, generators and modules (`rlcourse_machinery.grading.fixtures`)
    and resolves references to its own objects with `resolve`."""

    def __init__(self, side, resolve=None, grad_inputs=None):
        self.side, self.resolve, self.grad_inputs = side, resolve, grad_inputs
        self.count = 0

    def decode(self, data, blobs):
        self.count = 0
        try:
            return self._dec(data, blobs, 0)
        except ProtocolError:
            raise
        except (KeyError, IndexError, TypeError, ValueError, AttributeError, OverflowError,
                RecursionError, MemoryError) as error:
            raise ProtocolError(f"a malformed value ({type(error).__name__}: "
                                f"{str(error)[:100]})") from None

    def _dec(self, data, blobs, depth):
        self.count += 1
        if self.count > MAX_VALUES:
            raise ProtocolError(f"more than {MAX_VALUES:,} values in one message")
        if depth > MAX_DEPTH:
            raise ProtocolError(f"a value nested more than {MAX_DEPTH} deep")
        if data is None or type(data) in (bool, int, float, str):
            return data
        if type(data) is not dict or type(data.get("$")) is not str:
            raise ProtocolError(f"unexpected value {str(data)[:80]}")
        tag = data["$"]
        rec = lambda v: self._dec(v, blobs, depth + 1)  # noqa: E731
        if tag in ("tuple", "list", "set"):
            items = _list(data["v"])
            values = [rec(v) for v in items]
            if tag == "set":
                return set(_hashable(v) for v in values)
            return tuple(values) if tag == "tuple" else values
        if tag == "dict":
            keys, values = _list(data["k"]), _list(data["v"])
            if len(keys) != len(values):
                raise ProtocolError("a dict with unequal keys and values")
            return {_hashable(rec(k)): rec(v) for k, v in zip(keys, values)}
        if tag == "bytes":
            return bytes(_blob(blobs, data["b"]))
        if tag == "nd":
            return array_from(data, blobs)
        if tag == "npscalar":
            np = _numpy()
            raw = _blob(blobs, data["b"])
            dtype = _dtype(data["d"])
            if len(raw) != dtype.itemsize:
                raise ProtocolError("a numpy scalar of the wrong size")
            return np.frombuffer(raw, dtype=dtype)[0]
        if tag == "tensor":
            tensor = tensor_from(data, blobs)
            if "grads" in data and self.side == "grader" and self.grad_inputs is not None:
                grads = [None if g is None else tensor_from(g, blobs)
                         for g in _list(data["grads"])]
                if len(grads) != len(self.grad_inputs):
                    raise ProtocolError("gradients for the wrong number of inputs")
                return gradient_of(tensor, self.grad_inputs, grads)
            return tensor
        if tag == "ref":
            if self.side == "grader":
                state = data.get("state")
                return Ref(_int(data["id"]), _text(data.get("t", "object"), 100),
                           bool(data.get("c")), None if state is None else rec(state))
            return self.resolve(_int(data["id"]))
        if self.side == "grader":
            raise ProtocolError(f"a value of type {tag[:40]!r}, which the student's process "
                                "may not send")
        from rlcourse_machinery.grading import fixtures

        if tag == "fixture":
            return fixtures.build(str(data["kind"]), rec(data["data"]))
        if tag == "env":
            return fixtures.make_env(str(data["id"]), rec(data["kw"]), data.get("max"))
        if tag == "rng":
            return generator_from(data["s"])
        if tag == "module":
            return fixtures.build_module(rec(data["m"]))
        raise ProtocolError(f"unknown value type {tag[:40]!r}")


# --- helpers for values ------------------------------------------------------------------------

def _numpy():
    import numpy

    return numpy


def _torch():
    import sys

    return sys.modules.get("torch")  # only when someone has imported torch already


def _list(value):
    if type(value) is not list:
        raise ProtocolError("a malformed container")
    return value


def _int(value):
    if type(value) is not int:
        raise ProtocolError("a malformed reference")
    return value


def _text(value, limit):
    return str(value)[:limit] if type(value) is str else "object"


def _hashable(value):
    try:
        hash(value)
    except TypeError:
        raise ProtocolError("an unhashable dict key or set element") from None
    return value


def _blob(blobs, index):
    if type(index) is not int or not 0 <= index < len(blobs):
        raise ProtocolError("a reference to a missing blob")
    return blobs[index]


def type_name(value):
    kind = type(value)
    module = getattr(kind, "__module__", "") or ""
    name = getattr(kind, "__qualname__", kind.__name__)
    return name if module in ("builtins", "__main__") else f"{module}.{name}"


def _dtype(text):
    np = _numpy()
    if type(text) is not str or len(text) > 8:
        raise ProtocolError("a malformed dtype")
    try:
        dtype = np.dtype(text)
    except TypeError:
        raise ProtocolError(f"unknown dtype {text!r}") from None
    if dtype.hasobject or dtype.kind not in "biufcmMSUV?" or dtype.fields is not None:
        raise ProtocolError("arrays of Python objects or records cannot be sent")
    return dtype


def _shape(value):
    shape = _list(value)
    if len(shape) > 32 or not all(type(n) is int and 0 <= n < 2**40 for n in shape):
        raise ProtocolError("a malformed shape")
    return tuple(shape)


def array_from(data, blobs):
    np = _numpy()
    dtype, shape = _dtype(data["d"]), _shape(data["s"])
    raw = _blob(blobs, data["b"])
    if len(raw) != int(np.prod(shape, dtype=np.int64)) * dtype.itemsize:
        raise ProtocolError("an array whose data does not fit its shape")
    return np.frombuffer(raw, dtype=dtype).reshape(shape).copy()


_TORCH_VIEW = {"torch.bfloat16": "torch.int16"}
_TORCH_DTYPES = ("float64", "float32", "float16", "bfloat16", "int64", "int32", "int16",
                 "int8", "uint8", "bool", "complex64", "complex128")


def tensor_fields(tensor, blobs):
    torch = _torch()
    t = tensor.detach().cpu().contiguous()
    name = str(t.dtype)
    if name in _TORCH_VIEW:
        t = t.view(getattr(torch, _TORCH_VIEW[name].split(".")[1]))
    blobs.append(t.numpy().tobytes() if t.numel() else b"")
    return {"d": name, "s": list(t.shape), "b": len(blobs) - 1,
            "rg": bool(tensor.requires_grad)}


def tensor_from(data, blobs):
    import torch

    name = data["d"]
    if type(name) is not str or name[6:] not in _TORCH_DTYPES or not name.startswith("torch."):
        raise ProtocolError(f"unknown tensor type {str(name)[:40]!r}")
    dtype = getattr(torch, name[6:])
    carrier = getattr(torch, _TORCH_VIEW.get(name, name)[6:])
    shape = _shape(data["s"])
    empty = torch.empty(0, dtype=carrier)
    raw = _blob(blobs, data["b"])
    itemsize = empty.element_size()
    count = 1
    for n in shape:
        count *= n
    if len(raw) != count * itemsize:
        raise ProtocolError("a tensor whose data does not fit its shape")
    np_dtype = empty.numpy().dtype
    tensor = torch.from_numpy(_numpy().frombuffer(raw, dtype=np_dtype).copy()).reshape(shape)
    if carrier is not dtype:
        tensor = tensor.view(dtype)
    if data.get("rg") is True and tensor.is_floating_point():
        tensor.requires_grad_(True)
    return tensor


def generator_state(generator):
    """A generator's bit-generator state as plain data (ints as decimal strings)."""
    state = generator.bit_generator.state
    return json.loads(json.dumps(state, default=lambda v: v.tolist()))


def generator_from(state):
    np = _numpy()
    if type(state) is not dict or state.get("bit_generator") not in BIT_GENERATORS:
        raise ProtocolError("a malformed generator state")
    name = state["bit_generator"]
    generator = np.random.Generator(getattr(np.random, name)())
    set_generator_state(generator, state)
    return generator


def set_generator_state(generator, state):
    """Give `generator` the data `state` (checked: same bit generator, plain numbers)."""
    np = _numpy()

    def plain(v, depth=0):
        if depth > 4:
            return False
        if type(v) in (int, str, float, bool):
            return True
        if type(v) is list:
            return len(v) <= 1000 and all(plain(x, depth + 1) for x in v)
        if type(v) is dict:
            return len(v) <= 20 and all(type(k) is str and plain(x, depth + 1)
                                        for k, x in v.items())
        return False

    if type(state) is not dict or not plain(state) or \
            state.get("bit_generator") != type(generator.bit_generator).__name__:
        raise ProtocolError("a malformed generator state")
    if state["bit_generator"] == "MT19937":
        state = dict(state, state=dict(state["state"],
                                       key=np.array(state["state"]["key"], dtype=np.uint32)))
    try:
        generator.bit_generator.state = state
    except (TypeError, ValueError, KeyError) as error:
        raise ProtocolError(f"a malformed generator state ({error})") from None


def _gym_env(value):
    import sys

    gym = sys.modules.get("gymnasium")
    if gym is None or not isinstance(value, gym.Env):
        return None
    env = Env.of(value)
    if env is None:
        raise TypeError("a check can pass only environments made by gym.make (with a spec)")
    return env


# --- gradients ---------------------------------------------------------------------------------

_GRADIENT_CLASS = None


def gradient_of(value, inputs, grads):
    """`value` (a scalar the student process computed) as a tensor whose backward gives
    each of `inputs` (the grader's own tensors) its gradient from `grads` (arrays that the
    student process computed, None where none flows)."""
    global _GRADIENT_CLASS
    import torch

    if _GRADIENT_CLASS is None:
        class GradientOf(torch.autograd.Function):
            """A scalar from the student process with its gradients precomputed there."""

            @staticmethod
            def forward(ctx, value, grads, *inputs):
                ctx.grads = grads
                return value.clone()

            @staticmethod
            def backward(ctx, grad_output):
                return (None, None, *[None if g is None else grad_output * g
                                      for g in ctx.grads])

        _GRADIENT_CLASS = GradientOf
    pairs = [(t, g) for t, g in zip(inputs, grads)]
    usable = []
    for t, g in pairs:
        if g is not None and isinstance(g, torch.Tensor) and g.shape == t.shape:
            usable.append(g.to(t.dtype))
        else:
            usable.append(None)
    if not any(t.requires_grad for t in inputs):
        return value.detach().requires_grad_(value.is_floating_point())
    return _GRADIENT_CLASS.apply(value.detach(), usable, *inputs)


def grad_inputs(args):
    """The tensors a call's gradients are taken with respect to: every top-level tensor
    argument that requires grad, then every parameter of each top-level module argument,
    in order (the same on both sides)."""
    torch = _torch()
    if torch is None:
        return []
    out = []
    for value in args:
        if isinstance(value, torch.Tensor) and value.requires_grad:
            out.append(value)
        elif isinstance(value, torch.nn.Module):
            out.extend(p for p in value.parameters() if p.requires_grad)
    return out
