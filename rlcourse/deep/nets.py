"""Building blocks shared by every deep unit: networks, seeding, checkpoints that hold
weights and numbers only (no code).

Everything runs on the CPU; nothing in the course needs a GPU.
"""

import os
import random
import tempfile
import warnings
from pathlib import Path

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from rlcourse.errors import UsageError


def mlp(sizes, activation=nn.ReLU, output_activation=None) -> nn.Sequential:
    """A fully connected network: ``mlp([4, 64, 64, 2])`` is 4 -> 64 -> 64 -> 2.

    `activation` follows every hidden layer; `output_activation` (say ``nn.Tanh``), if
    given, follows the last one.
    """
    if len(sizes) < 2:
        raise ValueError(f"mlp needs at least an input and an output size, got {sizes}")
    layers = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(n_in, n_out))
        last = i == len(sizes) - 2
        if not last:
            layers.append(activation())
        elif output_activation is not None:
            layers.append(output_activation())
    return nn.Sequential(*layers)


def seed_everything(seed: int, env=None) -> np.random.Generator:
    """Seed Python's `random`, numpy's global generator, torch, and `env` if given.

    Returns a fresh ``numpy.random.Generator`` seeded with `seed`, for the caller's own
    sampling. The environment is seeded through ``env.reset(seed=seed)`` and its action
    space through ``action_space.seed(seed)``, as Gymnasium recommends.
    """
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    if env is not None:
        env.reset(seed=seed)
        env.action_space.seed(seed)
    return np.random.default_rng(seed)


def plain(obj):
    """`obj` as data that ``torch.load(weights_only=True)`` reads back, which no file can
    turn into code: numpy arrays become tensors, numpy scalars Python numbers, Gymnasium
    spaces their descriptions (`describe_space`); tensors, numbers, strings, None and
    dicts, lists and tuples of them stay as they are."""
    if isinstance(obj, spaces.Space):
        return describe_space(obj)
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.array(obj))
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, str):
        return str(obj)              # str subclasses such as torch.__version__ too
    if isinstance(obj, dict):
        return {k: plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(plain(v) for v in obj)
    return obj


_SPACE = "gymnasium_space"      # the key that marks a space's description in a checkpoint


def describe_space(space) -> dict:
    """A Box, Discrete, MultiDiscrete or MultiBinary space as plain data (`space_from`
    rebuilds it): its bounds, sizes, shape and dtype, not its random generator."""
    if isinstance(space, spaces.Box):
        return {_SPACE: "Box", "low": torch.from_numpy(np.array(space.low)),
                "high": torch.from_numpy(np.array(space.high)), "shape": list(space.shape),
                "dtype": space.dtype.name}
    if isinstance(space, spaces.Discrete):
        return {_SPACE: "Discrete", "n": int(space.n), "start": int(space.start),
                "dtype": space.dtype.name}
    if isinstance(space, spaces.MultiDiscrete):
        return {_SPACE: "MultiDiscrete", "nvec": torch.from_numpy(np.array(space.nvec)),
                "start": torch.from_numpy(np.array(space.start)), "dtype": space.dtype.name}
    if isinstance(space, spaces.MultiBinary):
        return {_SPACE: "MultiBinary", "n": np.asarray(space.n).tolist()}
    raise TypeError(f"cannot save a {type(space).__name__} space in a checkpoint: only Box, "
                    "Discrete, MultiDiscrete and MultiBinary spaces")


def space_from(description: dict):
    """The space `describe_space` described."""
    kind = description[_SPACE]
    if kind == "Box":
        dtype = np.dtype(description["dtype"])
        return spaces.Box(low=description["low"].numpy(), high=description["high"].numpy(),
                          shape=tuple(description["shape"]), dtype=dtype)
    if kind == "Discrete":
        return spaces.Discrete(description["n"], start=description["start"],
                               dtype=description["dtype"])
    if kind == "MultiDiscrete":
        return spaces.MultiDiscrete(description["nvec"].numpy(), dtype=description["dtype"],
                                    start=description["start"].numpy())
    if kind == "MultiBinary":
        return spaces.MultiBinary(description["n"])
    raise ValueError(f"unknown space {kind!r} in a checkpoint")


def _with_spaces(obj):
    """`obj` loaded, with every space description rebuilt as the space."""
    if isinstance(obj, dict):
        if _SPACE in obj:
            return space_from(obj)
        return {k: _with_spaces(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_with_spaces(v) for v in obj)
    return obj


def save_checkpoint(path, **state) -> Path:
    """Save `state` (models' and optimizers' ``state_dict()``, spaces, counters) atomically.

    Stored as `plain` data, so `load_checkpoint` reads it without unpickling objects. The
    file is written beside `path` and renamed over it only when complete, so a kill at any
    moment leaves the previous checkpoint intact.
    """
    state = plain(state)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as file:
            torch.save(state, file)
            file.flush()
            os.fsync(file.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)  # mkstemp makes it private; a checkpoint is not
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.unlink(temporary)
        raise
    return path


def load_checkpoint(path, required=(), allowed_globals=(), what="checkpoint") -> dict:
    """Load a checkpoint written by `save_checkpoint`; check it holds the `required` keys.

    It is read with ``weights_only=True``: a file that would need to run code to load (a
    crafted pickle, or a checkpoint of an rlcourse that pickled Gymnasium spaces) is refused
    with a `UsageError`, never executed. Other problems (missing, unreadable, not this kind
    of checkpoint) are `UsageError`s naming them too. Spaces come back as spaces.
    `allowed_globals` are further types the file may hold (torch's ``safe_globals``; the
    FetchSlide files allow numpy arrays), and `what` names the file in the messages.
    """
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{path} is a folder, not a {what}: point at the file inside it")
    if not path.is_file():
        raise UsageError(f"no {what} at {path}")
    try:
        with torch.serialization.safe_globals(list(allowed_globals)), \
                warnings.catch_warnings():
            # a damaged file can look like pickle protocol 4; the error below names it
            warnings.simplefilter("ignore", UserWarning)
            state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:
        text = str(error)
        if "Unsupported global" in text or "GLOBAL" in text:
            earlier = ("; if it is your own checkpoint from an earlier rlcourse (which "
                       "pickled Gymnasium spaces), convert it once, trusting it: state = "
                       "torch.load(path, weights_only=False), then "
                       "rlcourse.deep.nets.save_checkpoint(path, **state)"
                       if "gymnasium.spaces" in text else "")
            raise UsageError(f"{path} holds objects other than weights and numbers (loading "
                             "it would run code it contains); refused. Only load "
                             f"{what}s written by this rlcourse, from a source you "
                             f"trust{earlier}") from None
        raise UsageError(f"cannot read {what} {path} ({type(error).__name__}: "
                         f"{text[:200]}); it may be truncated or not a {what}") from None
    if not isinstance(state, dict):
        raise UsageError(f"{path} is not an rlcourse {what} (it holds {type(state).__name__})")
    missing = [key for key in required if key not in state]
    if missing:
        raise UsageError(f"{path} is not the right kind of {what}: it lacks {missing}")
    return _with_spaces(state)
