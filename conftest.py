"""Settings for the whole suite, notebooks included.

nbval starts each notebook's kernel with this process's environment, so what is set here
reaches the kernels: no progress bars, one thread per torch/BLAS process (the suite runs two
notebooks at a time on two cores), a non-interactive matplotlib backend outside Jupyter.
"""

import os

import pytest

os.environ["RLCOURSE_NO_PROGRESS"] = "1"
for _name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_name, "1")
os.environ.setdefault("PYDEVD_DISABLE_FILE_VALIDATION", "1")

collect_ignore = ["exercises", "tools", "build", "my-work"]


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """Under `pytest -n N`, keep each file on one worker: a notebook's cells share a kernel
    and must run in order (xdist's default scheduling would scatter them)."""
    from xdist.scheduler import LoadFileScheduling

    return LoadFileScheduling(config, log)
