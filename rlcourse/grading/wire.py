"""The grader's wire format: values that cross between the grader and a student process.

A message is a JSON header plus raw byte blobs (array and tensor data), framed as::

    8 bytes: header length   header (UTF-8 JSON)   for each blob: 8 bytes length, bytes

Nothing in it is code: decoding builds only the types listed below, so a student process
cannot make the grader run anything by what it sends (no pickle anywhere).

Values (see CONTRACT.md point 3): None, bool, int, float, str, bytes; tuple, list, dict,
set; numpy arrays (not of dtype object) and scalars; ``np.random.Generator`` (its bit
generator's state); torch tensors (values, dtype, requires_grad) and ``nn.Module``s built
from ``torch.nn`` layers (class, plain attributes, parameters, buffers, children);
Gymnasium environments (by ``env.spec``, grader to student only). Anything else is sent as
a *handle*: the receiver gets a `Remote` whose attribute reads and calls go back to the
sender. Callables are handles too, so a check's ``policy`` called by the student's code
runs in the grader.

In-place changes: mutable values (lists, dicts, sets, arrays, tensors, generators,
modules) decoded from a call's arguments are remembered in order; after the call the
receiver sends their final state back (`Codec.writeback`) and the sender copies it into
its own objects (`Codec.apply_writeback`).
"""

import json
import struct

MAX_MESSAGE = 256 << 20        # bytes a peer may send in one message
BIT_GENERATORS = ("PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64")


class WireError(Exception):
    """A message that breaks the protocol (too large, malformed, an unknown type)."""


# --- framing ---------------------------------------------------------------------------------

def pack(message: dict, blobs: list) -> bytes:
    header = json.dumps({"m": message, "b": [len(b) for b in blobs]},
                        separators=(",", ":")).encode("utf-8")
    return b"".join([struct.pack(">Q", len(header)), header, *map(bytes, blobs)])


class Channel:
    """Framed messages over a connected socket; `recv` waits at most until `deadline`."""

    def __init__(self, sock):
        self.sock = sock
        self.buffer = bytearray()
        self._timeout = "unset"

    def send(self, message, blobs=()):
        self.sock.sendall(pack(message, list(blobs)))

    def _read(self, n, deadline):
        import time

        while len(self.buffer) < n:
            timeout = None
            if deadline is not None:
                timeout = deadline - time.monotonic()
                if timeout <= 0:
                    raise TimeoutError("no answer in time")
            if timeout != self._timeout:
                self.sock.settimeout(timeout)
                self._timeout = timeout
            try:
                chunk = self.sock.recv(max(n - len(self.buffer), 1 << 16))
            except TimeoutError:
                raise TimeoutError("no answer in time") from None
            if not chunk:
                raise EOFError("the other process closed the connection")
            self.buffer += chunk
        out = bytes(self.buffer[:n])
        del self.buffer[:n]
        return out

    def recv(self, deadline=None):
        (size,) = struct.unpack(">Q", self._read(8, deadline))
        if size > MAX_MESSAGE:
            raise WireError(f"a message header of {size} bytes is too large")
        try:
            header = json.loads(self._read(size, deadline).decode("utf-8"))
            message, sizes = header["m"], header["b"]
        except (ValueError, KeyError, TypeError, RecursionError) as error:
            raise WireError(f"malformed message: {type(error).__name__}") from None
        if not isinstance(sizes, list) or sum(map(int, sizes)) > MAX_MESSAGE:
            raise WireError("the message's data is too large")
        blobs = [self._read(int(n), deadline) if n else b"" for n in sizes]
        return message, blobs


# --- values ----------------------------------------------------------------------------------

class Remote:
    """An object that lives in the other process: attributes and calls go there."""

    __slots__ = ("_rl_codec", "_rl_id", "_rl_type", "_rl_callable", "__weakref__")

    def __init__(self, codec, ident, type_name, is_callable):
        object.__setattr__(self, "_rl_codec", codec)
        object.__setattr__(self, "_rl_id", ident)
        object.__setattr__(self, "_rl_type", type_name)
        object.__setattr__(self, "_rl_callable", is_callable)

    def __call__(self, *args, **kwargs):
        return self._rl_codec.peer.request("call", self._rl_id, args, kwargs)

    def __getattr__(self, name):
        if name.startswith("__") and name.endswith("__"):
            raise AttributeError(name)
        return self._rl_codec.peer.request("getattr", self._rl_id, (name,), {})

    def __setattr__(self, name, value):
        self._rl_codec.peer.request("setattr", self._rl_id, (name, value), {})

    def __getitem__(self, key):
        return self._rl_codec.peer.request("getitem", self._rl_id, (key,), {})

    def __setitem__(self, key, value):
        self._rl_codec.peer.request("setitem", self._rl_id, (key, value), {})

    def __len__(self):
        return self._rl_codec.peer.request("len", self._rl_id, (), {})

    def __iter__(self):
        return iter(self._rl_codec.peer.request("list", self._rl_id, (), {}))

    def __repr__(self):
        return f"<{self._rl_type} object>"


class Codec:
    """Encodes values for the peer and decodes what it sends; one per side and process.

    `side` is ``"grader"`` or ``"student"``: only the grader sends environments by spec
    (the student's environments come back as handles), and only the student attaches
    gradient records to tensors (`grad_inputs`).
    """

    def __init__(self, side, peer=None):
        self.side, self.peer = side, peer
        self.exports, self._next = {}, 1
        self._remotes = {}

    # handles -----------------------------------------------------------------------------
    def export(self, obj):
        ident = self._next
        self._next += 1
        self.exports[ident] = obj
        return ident

    def exported(self, ident):
        try:
            return self.exports[int(ident)]
        except (KeyError, ValueError, TypeError):
            raise WireError(f"no object {ident!r} was handed out") from None

    # encoding ----------------------------------------------------------------------------
    def encode(self, value, blobs, mutables=None, grad=None):
        """JSON-able form of `value`; data goes into `blobs`. `mutables` (a list) collects
        the mutable objects in encoding order, for write-back; `grad` (a callable) is asked
        for a gradient record of each tensor that requires grad."""
        memo = {}
        return self._enc(value, blobs, memo, mutables, grad)

    def _enc(self, value, blobs, memo, mutables, grad):
        kind = type(value)
        if value is None or kind in (bool, int, float, str):
            return value
        if id(value) in memo:
            return {"$": "same", "i": memo[id(value)]}
        if kind is bytes:
            blobs.append(value)
            return {"$": "bytes", "b": len(blobs) - 1}
        if kind is tuple:
            return {"$": "tuple", "v": [self._enc(v, blobs, memo, mutables, grad) for v in value]}
        np = _numpy()
        if isinstance(value, np.generic) and value.dtype.kind in "biufcmM?":
            blobs.append(value.tobytes())
            return {"$": "npscalar", "d": value.dtype.str, "b": len(blobs) - 1}
        if kind in (list, dict, set) or (isinstance(value, np.ndarray) and value.dtype.kind
                                        in "biufcmMSUV?" and not value.dtype.hasobject):
            index = self._remember(value, memo, mutables)
            if kind is list:
                return {"$": "list", "i": index,
                        "v": [self._enc(v, blobs, memo, mutables, grad) for v in value]}
            if kind is set:
                return {"$": "set", "i": index,
                        "v": [self._enc(v, blobs, memo, mutables, grad) for v in value]}
            if kind is dict:
                return {"$": "dict", "i": index,
                        "k": [self._enc(k, blobs, memo, mutables, grad) for k in value],
                        "v": [self._enc(v, blobs, memo, mutables, grad) for v in value.values()]}
            blobs.append(np.ascontiguousarray(value).tobytes())
            return {"$": "nd", "i": index, "d": value.dtype.str, "s": list(value.shape),
                    "b": len(blobs) - 1, "ro": not value.flags.writeable}
        if kind is np.random.Generator and type(value.bit_generator).__name__ in BIT_GENERATORS:
            index = self._remember(value, memo, mutables)
            return {"$": "rng", "i": index, "s": self._rng_state(value, blobs)}
        torch = _torch()
        if torch is not None:
            if isinstance(value, torch.Tensor) and type(value) in (torch.Tensor,
                                                                     torch.nn.Parameter):
                index = self._remember(value, memo, mutables)
                out = _tensor_fields(value, blobs)
                out.update({"$": "tensor", "i": index,
                            "p": type(value) is torch.nn.Parameter})
                if grad is not None and value.requires_grad:
                    record = grad(value)
                    if record is not None:
                        out["g"] = record
                return out
            if isinstance(value, torch.nn.Module) and _standard_module(value):
                index = self._remember(value, memo, mutables)
                return self._enc_module(value, blobs, memo, grad, index)
        if self.side == "grader":
            spec = _env_spec(value)
            if spec is not None:
                return {"$": "env", "spec": spec}
        return {"$": "ref", "id": self.export(value), "t": _type_name(value),
                "c": callable(value)}

    def _rng_state(self, generator, blobs):
        state = generator.bit_generator.state
        if state.get("bit_generator") in ("PCG64", "PCG64DXSM"):  # plain ints: as they are
            return {"raw": state}
        return self._enc(state, blobs, {}, None, None)

    def _rng_decode(self, data, blobs):
        if isinstance(data, dict) and "raw" in data and "$" not in data:
            state = data["raw"]
            if not isinstance(state, dict) or not isinstance(state.get("state"), dict) or \
                    not all(type(v) is int for v in state["state"].values()):
                raise WireError("malformed generator state")
            return state
        return self._dec(data, blobs, [], None, None, None)

    def _remember(self, value, memo, mutables):
        memo[id(value)] = len(memo)
        if mutables is None:
            return -1
        mutables.append(value)
        return len(mutables) - 1

    def _enc_module(self, module, blobs, memo, grad, index):
        attributes = {k: v for k, v in vars(module).items() if k not in _module_internals()}
        return {"$": "module", "i": index, "c": type(module).__name__,
                "a": _plain(attributes), "tr": bool(module.training),
                "p": {k: None if p is None else self._param(p, blobs, grad)
                      for k, p in module._parameters.items()},
                "bf": {k: None if b is None else _tensor_fields(b, blobs)
                       for k, b in module._buffers.items()},
                "np": sorted(module._non_persistent_buffers_set),
                "m": {k: None if m is None else self._enc_module(m, blobs, memo, grad, -1)
                      for k, m in module._modules.items()}}

    def _param(self, parameter, blobs, grad):
        out = _tensor_fields(parameter, blobs)
        if parameter.grad is not None:
            out["grad"] = _tensor_fields(parameter.grad, blobs)
        return out

    # decoding ----------------------------------------------------------------------------
    def decode(self, data, blobs, mutables=None, originals=None, grad=None):
        """The value that `data` describes. Decoded mutables are appended to `mutables`;
        a ``{"$": "wb"}`` reference resolves to ``originals[i]``; `grad` turns a tensor's
        gradient record into a differentiable tensor (grader side)."""
        return self._dec(data, blobs, [], mutables, originals, grad)

    def _dec(self, data, blobs, memo, mutables, originals, grad):
        if data is None or type(data) in (bool, int, float, str):
            return data
        if not isinstance(data, dict) or not isinstance(data.get("$"), str):
            raise WireError(f"unexpected value {str(data)[:80]}")
        tag = data["$"]
        recurse = lambda d: self._dec(d, blobs, memo, mutables, originals, grad)  # noqa: E731
        if tag == "same":
            return memo[int(data["i"])]
        if tag == "wb":
            return originals[int(data["i"])]
        if tag == "bytes":
            return bytes(blobs[data["b"]])
        if tag == "tuple":
            return tuple(recurse(v) for v in data["v"])
        if tag in ("list", "set", "dict", "nd", "rng", "tensor", "module"):
            value = self._dec_mutable(tag, data, blobs, recurse)
            memo.append(value)
            if mutables is not None and data.get("i", -1) >= 0:
                mutables.append(value)
            if tag in ("list", "set", "dict"):
                self._fill(value, tag, data, recurse)
            if tag == "tensor" and "g" in data and grad is not None:
                return grad(value, data["g"])
            return value
        if tag == "npscalar":
            np = _numpy()
            return np.frombuffer(blobs[data["b"]], dtype=_dtype(data["d"]))[0]
        if tag == "env":
            return _make_env(data["spec"])
        if tag == "ref":
            ident = int(data["id"])
            return Remote(self, ident, str(data.get("t", "object"))[:100], bool(data.get("c")))
        raise WireError(f"unknown value type {tag!r}")

    def _dec_mutable(self, tag, data, blobs, recurse):
        if tag == "list":
            return []
        if tag == "set":
            return set()
        if tag == "dict":
            return {}
        np = _numpy()
        if tag == "nd":
            array = _array(data, blobs)
            if data.get("ro"):
                array.flags.writeable = False
            return array
        if tag == "rng":
            state = self._rng_decode(data["s"], blobs)
            name = state.get("bit_generator") if isinstance(state, dict) else None
            if name not in BIT_GENERATORS:
                raise WireError(f"unknown bit generator {name!r}")
            generator = np.random.Generator(getattr(np.random, name)())
            generator.bit_generator.state = state
            return generator
        if tag == "tensor":
            tensor = _tensor(data, blobs)
            if data.get("p"):
                tensor = _torch().nn.Parameter(tensor, requires_grad=bool(data.get("rg")))
            return tensor
        return _module(data, blobs)

    def _fill(self, value, tag, data, recurse):
        if tag == "list":
            value.extend(recurse(v) for v in data["v"])
        elif tag == "set":
            value.update(recurse(v) for v in data["v"])
        else:
            for k, v in zip(data["k"], data["v"]):
                value[recurse(k)] = recurse(v)

    # write-back ----------------------------------------------------------------------------
    def writeback(self, mutables, blobs, snapshots):
        """The final state of each decoded mutable (``None`` where unchanged)."""
        index_of = {id(m): i for i, m in enumerate(mutables)}
        out = []
        for i, value in enumerate(mutables):
            snapshot = snapshots[i] if i < len(snapshots) else None
            out.append(self._final(value, blobs, index_of, snapshot))
        return out

    def _final(self, value, blobs, index_of, snapshot):
        np, torch = _numpy(), _torch()
        if isinstance(value, np.ndarray):
            if snapshot is not None and value.tobytes() == snapshot:
                return None
            blobs.append(np.ascontiguousarray(value).tobytes())
            return {"$": "nd", "d": value.dtype.str, "s": list(value.shape),
                    "b": len(blobs) - 1}
        if isinstance(value, np.random.Generator):
            return {"$": "rng", "s": self._rng_state(value, blobs)}
        if torch is not None and isinstance(value, torch.Tensor):
            out = _tensor_fields(value, blobs)
            if value.grad is not None:
                out["grad"] = _tensor_fields(value.grad, blobs)
            out["$"] = "tensor"
            return out
        if torch is not None and isinstance(value, torch.nn.Module):
            return {"$": "module", "tr": bool(value.training),
                    "p": {k: self._param(p, blobs, None)
                          for k, p in value.named_parameters()},
                    "bf": {k: _tensor_fields(b, blobs) for k, b in value.named_buffers()}}

        def element(v):
            if id(v) in index_of:
                return {"$": "wb", "i": index_of[id(v)]}
            return self._enc(v, blobs, {}, None, None)

        if isinstance(value, list):
            return {"$": "list", "v": [element(v) for v in value]}
        if isinstance(value, set):
            return {"$": "set", "v": [element(v) for v in value]}
        if isinstance(value, dict):
            return {"$": "dict", "k": [element(k) for k in value],
                    "v": [element(v) for v in value.values()]}
        return None

    def apply_writeback(self, originals, states, blobs):
        """Copy the peer's final states into our own objects, in place."""
        np, torch = _numpy(), _torch()
        for original, state in zip(originals, states):
            if state is None:
                continue
            tag = state.get("$")
            if tag in ("list", "set", "dict"):
                continue  # after the leaves, so that their elements are up to date
            if tag == "nd" and isinstance(original, np.ndarray):
                new = _array(state, blobs)
                if new.shape == original.shape and original.flags.writeable:
                    np.copyto(original, new, casting="unsafe")
            elif tag == "rng" and isinstance(original, np.random.Generator):
                original.bit_generator.state = self._rng_decode(state["s"], blobs)
            elif tag == "tensor" and torch is not None and isinstance(original, torch.Tensor):
                new = _tensor(state, blobs)
                with torch.no_grad():
                    if new.shape == original.shape:
                        original.copy_(new.to(original.dtype))
                if "grad" in state:
                    original.grad = _tensor(state["grad"], blobs).to(original.dtype)
            elif tag == "module" and torch is not None and isinstance(original, torch.nn.Module):
                _load_module_state(original, state, blobs)
        for original, state in zip(originals, states):
            if state is None or state.get("$") not in ("list", "set", "dict"):
                continue
            new = self._dec(state, blobs, [], None, originals, None)
            if isinstance(original, list) and isinstance(new, list):
                original[:] = new
            elif isinstance(original, set) and isinstance(new, set):
                original.clear()
                original.update(new)
            elif isinstance(original, dict) and isinstance(new, dict):
                original.clear()
                original.update(new)


def snapshot(value):
    """Bytes to compare an array against after a call (None for other types)."""
    np = _numpy()
    return value.tobytes() if isinstance(value, np.ndarray) else None


# --- helpers ---------------------------------------------------------------------------------

def _numpy():
    import numpy

    return numpy


def _torch():
    import sys

    return sys.modules.get("torch")  # only when someone has imported torch already


def _type_name(value):
    kind = type(value)
    module = getattr(kind, "__module__", "") or ""
    name = getattr(kind, "__qualname__", kind.__name__)
    return name if module in ("builtins", "__main__") else f"{module}.{name}"


def _dtype(text):
    np = _numpy()
    dtype = np.dtype(str(text))
    if dtype.hasobject:
        raise WireError("arrays of Python objects cannot be sent")
    return dtype


def _array(data, blobs):
    np = _numpy()
    dtype = _dtype(data["d"])
    shape = tuple(int(n) for n in data["s"])
    return np.frombuffer(blobs[data["b"]], dtype=dtype).reshape(shape).copy()


_TORCH_VIEW = {"torch.bfloat16": "torch.int16"}


def _tensor_fields(tensor, blobs):
    torch = _torch()
    t = tensor.detach().cpu().contiguous()
    name = str(t.dtype)
    if name in _TORCH_VIEW:
        t = t.view(getattr(torch, _TORCH_VIEW[name].split(".")[1]))
    blobs.append(t.numpy().tobytes() if t.numel() else b"")
    return {"d": name, "s": list(t.shape), "b": len(blobs) - 1,
            "rg": bool(tensor.requires_grad)}


def _tensor(data, blobs):
    torch = _torch()
    if torch is None:
        import torch
    name = str(data["d"])
    if not name.startswith("torch.") or not isinstance(getattr(torch, name[6:], None),
                                                        torch.dtype):
        raise WireError(f"unknown tensor type {name!r}")
    dtype = getattr(torch, name[6:])
    carrier = getattr(torch, _TORCH_VIEW.get(name, name)[6:])
    shape = [int(n) for n in data["s"]]
    empty = torch.empty(shape, dtype=carrier)
    raw = blobs[data["b"]]
    if empty.numel():
        np_dtype = empty.numpy().dtype
        flat = _numpy().frombuffer(raw, dtype=np_dtype).copy()
        empty = torch.from_numpy(flat).reshape(shape)
    if carrier is not dtype:
        empty = empty.view(dtype)
    if data.get("rg"):
        empty.requires_grad_(True)
    return empty


_INTERNALS = None


def _module_internals():
    global _INTERNALS
    if _INTERNALS is None:
        torch = _torch()
        _INTERNALS = frozenset(vars(torch.nn.Module())) | {"training"}
    return _INTERNALS


def _standard_module(module):
    """Built only from torch.nn layers whose attributes are plain data."""
    torch = _torch()
    kind = type(module)
    if not kind.__module__.startswith("torch.nn.modules.") \
            or getattr(torch.nn, kind.__name__, None) is not kind:
        return False
    extra = {k: v for k, v in vars(module).items() if k not in _module_internals()}
    if _plain(extra) is None or module._forward_hooks or module._forward_pre_hooks:
        return False
    return all(m is None or _standard_module(m) for m in module._modules.values())


def _plain(attributes):
    """Attributes of plain data (numbers, strings, tuples of them), or None."""
    def ok(v):
        return v is None or type(v) in (bool, int, float, str) or \
            (type(v) in (tuple, list) and all(ok(x) for x in v))

    if not all(ok(v) for v in attributes.values()):
        return None
    return {k: list(v) if isinstance(v, tuple) else v for k, v in attributes.items()} | \
        {"__tuples__": [k for k, v in attributes.items() if isinstance(v, tuple)]}


def _module(data, blobs):
    torch = _torch()
    if torch is None:
        import torch
    name = str(data["c"])
    kind = getattr(torch.nn, name, None)
    if not (isinstance(kind, type) and issubclass(kind, torch.nn.Module)
            and kind.__module__.startswith("torch.nn.modules.")):
        raise WireError(f"{name!r} is not a torch.nn layer")
    module = kind.__new__(kind)
    torch.nn.Module.__init__(module)
    attributes = dict(data.get("a") or {})
    tuples = set(attributes.pop("__tuples__", []))
    for key, value in attributes.items():
        if key.startswith("__") or callable(getattr(kind, key, None)) \
                or key in _module_internals():
            raise WireError(f"a {name} layer cannot have the attribute {key!r}")
        object.__setattr__(module, key, tuple(value) if key in tuples else value)
    module.training = bool(data.get("tr", True))
    for key, p in (data.get("p") or {}).items():
        parameter = None if p is None else torch.nn.Parameter(_tensor(p, blobs),
                                                              requires_grad=bool(p["rg"]))
        if parameter is not None and "grad" in p:
            parameter.grad = _tensor(p["grad"], blobs)
        module._parameters[str(key)] = parameter
    for key, b in (data.get("bf") or {}).items():
        module._buffers[str(key)] = None if b is None else _tensor(b, blobs)
    module._non_persistent_buffers_set.update(map(str, data.get("np") or []))
    for key, child in (data.get("m") or {}).items():
        module._modules[str(key)] = None if child is None else _module(child, blobs)
    return module


def _load_module_state(module, state, blobs):
    torch = _torch()
    module.train(bool(state.get("tr", module.training)))
    parameters = dict(module.named_parameters())
    buffers = dict(module.named_buffers())
    with torch.no_grad():
        for key, p in (state.get("p") or {}).items():
            if key in parameters:
                target, new = parameters[key], _tensor(p, blobs)
                if new.shape == target.shape:
                    target.copy_(new)
                target.grad = _tensor(p["grad"], blobs) if "grad" in p else None
        for key, b in (state.get("bf") or {}).items():
            if key in buffers and buffers[key] is not None:
                new = _tensor(b, blobs)
                if new.shape == buffers[key].shape:
                    buffers[key].copy_(new)


def _env_spec(value):
    """``env.spec`` as JSON when `value` is a Gymnasium environment made by gym.make."""
    import sys

    gym = sys.modules.get("gymnasium")
    if gym is None or not isinstance(value, gym.Env) or getattr(value, "spec", None) is None:
        return None
    try:
        return value.spec.to_json()
    except Exception:  # kwargs that are not JSON (a callable): send a handle instead
        return None


def _make_env(spec_json):
    import gymnasium as gym
    from gymnasium.envs.registration import EnvSpec

    return gym.make(EnvSpec.from_json(str(spec_json)))
