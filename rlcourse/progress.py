"""Progress bars for long loops that stay quiet under CI and nbval.

A bar is shown in a terminal or in JupyterLab. It is switched off when the environment
variable ``CI`` or ``RLCOURSE_NO_PROGRESS`` is set (CI sets the first, the test suite the
second), so that executed notebooks store and reproduce the same outputs everywhere.
"""

import os

from tqdm import std as _std


def quiet() -> bool:
    """True when progress bars are switched off."""
    return any(os.environ.get(name, "").lower() not in ("", "0", "false")
               for name in ("CI", "RLCOURSE_NO_PROGRESS"))


def progress(iterable=None, **kwargs):
    """`tqdm.auto.tqdm` that is disabled when `quiet()`; takes tqdm's arguments."""
    kwargs.setdefault("disable", quiet())
    kwargs.setdefault("leave", False)
    if kwargs["disable"]:  # plain tqdm: nothing is drawn, nothing is imported or warned
        return _std.tqdm(iterable, **kwargs)
    from tqdm.auto import tqdm  # a widget in JupyterLab (ipywidgets), text in a terminal

    return tqdm(iterable, **kwargs)

