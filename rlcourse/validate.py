"""Check an argument before any work is done; raise an error naming it, its value and the fix.

Every check takes the argument's name as the caller spells it (``"alpha"`` in the library,
``"--alpha"`` on the command line) and the value, and returns the value converted
(``float`` or ``int``) so that a caller writes ``alpha = validate.step_size("alpha", alpha)``.
A wrong type raises `rlcourse.errors.InvalidType` (a `TypeError`), a value outside the
allowed range `rlcourse.errors.InvalidValue` (a `ValueError`); both are `UsageError`s, so the
``rlcourse`` command prints the one-line message and exits with status 2.

    probability(name, p)       p in [0, 1]
    step_size(name, alpha)     alpha in (0, 1]
    discount(name, gamma)      gamma in [0, 1]
    finite(name, x)            a real number, not nan or infinity
    positive(name, x)          a finite real number > 0 (a tolerance, a temperature)
    positive_int(name, n)      an integer >= 1 (not a bool, not 1.5 or 2.0)
    nonnegative_int(name, n)   an integer >= 0
    seed(name, s)              an integer in 0 .. 2**32 - 1
    index(name, i, n)          an integer in 0 .. n - 1 (no wrap-around from the end)
    choice(name, x, allowed)   one of the allowed values
    output_folder(name, path)  a folder that exists and is writable, or can be created
    output_file(name, path)    a file that can be written (not a folder; its folder writable)
                               (both: not in /proc, /sys, /dev, nor in `not_inside` folders)

Seeds: ``numpy.random.default_rng`` takes any integer >= 0, ``torch.manual_seed`` any in
-2**63 .. 2**64 - 1, but ``numpy.random.seed`` (and ``RandomState``) only 0 .. 2**32 - 1,
so that range is the one every seeding path in the course accepts.
"""

import math
import numbers
import operator
import os
import tempfile
from pathlib import Path

import numpy as np

from rlcourse.errors import InvalidType, InvalidValue

SEED_MAX = 2**32 - 1
#: The integer types a hot loop may pass without calling `index` (``type(i) in INDEX_TYPES
#: and 0 <= i < n``); any other value goes through `index`, which accepts every integer
#: type and refuses the rest with its message.
INDEX_TYPES = frozenset({int, np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16,
                         np.uint32, np.uint64, np.intp})
#: Folders of the running system's kernel and devices: never a place for course output.
SYSTEM_FOLDERS = ("/proc", "/sys", "/dev")


def _show(value) -> str:
    """The value as the message shows it: ``'0.1' (a str)`` for a string, ``-1`` for a number."""
    if isinstance(value, (str, bytes, bool, np.bool_)) or value is None:
        return f"{value!r} (a {type(value).__name__})"
    if isinstance(value, (numbers.Number, np.ndarray)):
        single = isinstance(value, (np.generic, np.ndarray)) and np.size(value) == 1
        return repr(value.item() if single else value)
    return f"a {type(value).__name__}"


def _real(name, value, what, fix) -> float:
    """`value` as a float, refusing bools, strings, complex numbers and other objects."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
        value = value.item()
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InvalidType(f"{name} must be {what}, got {_show(value)}: {fix}")
    return float(value)


def number(name, value, *, low=None, high=None, low_open=False, high_open=False,
           fix=None) -> float:
    """`value` as a finite float in [low, high] (``low_open``/``high_open``: an open end)."""
    left = "(" if low_open or low is None else "["
    right = ")" if high_open or high is None else "]"
    if low is None and high is None:
        what = "a finite number"
    else:
        what = f"a number in {left}{'-inf' if low is None else _fmt(low)}, " \
               f"{'inf' if high is None else _fmt(high)}{right}"
    fix = fix or ("a number such as " + _fmt(high if high is not None and not high_open else
                                             low if low is not None and not low_open else 1))
    x = _real(name, value, what, fix)
    if not math.isfinite(x):
        raise InvalidValue(f"{name} must be {what}, got {_show(value)}: {fix}")
    if low is not None and (x < low or (low_open and x == low)) \
            or high is not None and (x > high or (high_open and x == high)):
        raise InvalidValue(f"{name} must be {what}, got {_show(value)}: {fix}")
    return x


def _fmt(x) -> str:
    return str(int(x)) if float(x).is_integer() else str(x)


def probability(name, p, fix=None) -> float:
    """`p` as a float in [0, 1]."""
    return number(name, p, low=0, high=1, fix=fix or "a probability lies in [0, 1], e.g. 0.1")


def step_size(name, alpha, fix=None) -> float:
    """`alpha` as a float in (0, 1]: the fraction of the error an update applies."""
    return number(name, alpha, low=0, high=1, low_open=True,
                  fix=fix or "a step size lies in (0, 1], e.g. 0.1")


def discount(name, gamma, fix=None) -> float:
    """`gamma` as a float in [0, 1] (S&B eq. 3.8)."""
    return number(name, gamma, low=0, high=1, fix=fix or "a discount lies in [0, 1], e.g. 0.9")


def finite(name, x, fix=None) -> float:
    """`x` as a float that is neither nan nor infinite."""
    return number(name, x, fix=fix)


def positive(name, x, fix=None) -> float:
    """`x` as a finite float > 0."""
    return number(name, x, low=0, low_open=True, fix=fix)


def _integer(name, value, what, fix) -> int:
    """`value` as an int: Python and numpy integers only (no bools, no floats, not even 2.0)."""
    if isinstance(value, (bool, np.bool_)):
        raise InvalidType(f"{name} must be {what}, got {_show(value)}: {fix}")
    try:
        return operator.index(value)
    except TypeError:
        raise InvalidType(f"{name} must be {what}, got {_show(value)}: {fix}") from None


def integer(name, value, *, low=None, high=None, fix=None) -> int:
    """`value` as an int in [low, high] (either end may be None)."""
    if low is not None and high is not None:
        what = f"an integer in {low} .. {high}"
    elif low is not None:
        what = f"an integer >= {low}"
    elif high is not None:
        what = f"an integer <= {high}"
    else:
        what = "an integer"
    example = low if low is not None else high if high is not None else 0
    n = _integer(name, value, what, fix or f"write a whole number such as {example} (an "
                 "int, not a float or a bool)")
    if low is not None and n < low or high is not None and n > high:
        raise InvalidValue(f"{name} must be {what}, got {_show(value)}: "
                           f"{fix or f'for example {example}'}")
    return n


def positive_int(name, n, fix=None) -> int:
    """`n` as an int >= 1."""
    return integer(name, n, low=1, fix=fix)


def nonnegative_int(name, n, fix=None) -> int:
    """`n` as an int >= 0."""
    return integer(name, n, low=0, fix=fix)


def seed(name, s, fix=None) -> int:
    """`s` as an int in 0 .. 2**32 - 1, the range numpy's legacy seeding, numpy's
    ``default_rng``, torch and Gymnasium all accept."""
    return integer(name, s, low=0, high=SEED_MAX,
                   fix=fix or f"a seed is an integer from 0 to {SEED_MAX} (2**32 - 1), e.g. 0")


def index(name, i, n, fix=None) -> int:
    """`i` as an int in 0 .. n - 1; a negative index is refused, never counted from the end."""
    if n < 1:
        raise InvalidValue(f"{name} cannot be chosen: there are no items to index")
    return integer(name, i, low=0, high=n - 1,
                   fix=fix or f"choose 0 .. {n - 1} (a negative index is not counted from the end)")


def choice(name, value, allowed, fix=None):
    """`value` if it is one of `allowed`."""
    allowed = list(allowed)
    if value not in allowed:
        spelled = ", ".join(repr(a) for a in allowed)
        raise InvalidValue(f"{name} must be one of {spelled}, got {_show(value)}"
                           + (f": {fix}" if fix else ""))
    return value


# --- output paths --------------------------------------------------------------------------

def _system(path: Path) -> bool:
    return any(path == Path(s) or Path(s) in path.parents for s in SYSTEM_FOLDERS)


def _nearest_existing(path: Path) -> Path:
    for folder in [path, *path.parents]:
        if os.path.lexists(folder):
            return folder
    return Path(path.anchor or ".")  # pragma: no cover: the root always exists


def _probe(name, path: Path, folder: Path, fix: str):
    """Refuse unless a file can really be created in `folder` (root ignores permission bits,
    a read-only mount does not: so try, and remove the probe at once)."""
    try:
        fd, probe = tempfile.mkstemp(prefix=".rlcourse-probe-", dir=folder)
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise InvalidValue(f"{name} {path}: cannot write in {folder} ({reason}): {fix}") from None
    os.close(fd)
    os.unlink(probe)


def _as_path(name, path) -> Path:
    if isinstance(path, bytes) or not isinstance(path, (str, os.PathLike)):
        raise InvalidType(f"{name} must be a path (a str or pathlib.Path), got {_show(path)}")
    if str(path) == "":
        raise InvalidValue(f"{name} must be a path, got an empty string: name a file or folder")
    return Path(path).expanduser()


def _not_inside(name, path: Path, resolved: Path, not_inside, fix):
    for folder, what in (not_inside or {}).items():
        folder = Path(folder).resolve()
        if resolved == folder or folder in resolved.parents:
            raise InvalidValue(f"{name} {path} lies inside {folder} ({what}): {fix}")


def output_folder(name, path, fix="choose a folder you can write to, e.g. under your home",
                  *, not_inside=None) -> Path:
    """`path` as a Path to a folder that exists and is writable, or that can be created
    (its nearest existing parent is a writable folder). Creates nothing; checks before the
    work so that no result is lost at the end. `not_inside` maps folders the output must
    stay out of to what they hold, e.g. ``{PACKAGE: "the course's shipped files"}``."""
    path = _as_path(name, path)
    resolved = path.resolve()
    if _system(resolved):
        raise InvalidValue(f"{name} {path} lies in a system folder ({resolved}): {fix}")
    _not_inside(name, path, resolved, not_inside, fix)
    if path.exists() and not path.is_dir():
        raise InvalidValue(f"{name} {path} is a file, not a folder: name a folder "
                           f"(it is created if missing), or move the file away")
    existing = _nearest_existing(resolved)
    if not existing.is_dir():
        raise InvalidValue(f"{name} {path}: {existing} is a file, so no folder can be made "
                           f"inside it: {fix}")
    _probe(name, path, existing, fix)
    return path


def output_file(name, path, *, exist_ok=True,
                fix="choose a file name in a folder you can write to", not_inside=None) -> Path:
    """`path` as a Path to a file that can be written: not a folder, not in a system folder
    nor in a folder of `not_inside` (as in `output_folder`), its folder writable or
    creatable; an existing file is refused unless `exist_ok`."""
    path = _as_path(name, path)
    resolved = path.resolve()
    if _system(resolved):
        raise InvalidValue(f"{name} {path} lies in a system folder ({resolved}): {fix}")
    _not_inside(name, path, resolved, not_inside, fix)
    if path.is_dir():
        raise InvalidValue(f"{name} {path} is a folder, not a file: name a file, "
                           f"e.g. {path / 'result.json'}")
    if path.exists() and not exist_ok:
        raise InvalidValue(f"{name} {path} exists and would be overwritten: choose another "
                           f"name, or move the file away")
    existing = _nearest_existing(resolved.parent)
    if not existing.is_dir():
        raise InvalidValue(f"{name} {path}: {existing} is a file, so nothing can be written "
                           f"inside it: {fix}")
    _probe(name, path, existing, fix)
    return path
