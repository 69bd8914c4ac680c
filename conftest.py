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


def pytest_collection_modifyitems(config, items):
    """Under `pytest -n N` (``--dist loadgroup``, pyproject.toml) each file's tests stay on one
    worker: a notebook's cells share a kernel and must run in order, and a module's
    fixtures are built once. The exception is tests/test_mutants.py, whose 500-odd wrong and
    right attempts stand alone: they are spread over the workers like any ungrouped test."""
    for item in items:
        if item.path.name != "test_mutants.py":
            item.add_marker(pytest.mark.xdist_group(str(item.path.relative_to(config.rootpath))))
