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


#: test files whose module-scoped fixtures (a trained run, a solved model) are built once
#: per worker: their tests stay together
SHARED_FIXTURES = {"test_bad_input.py", "test_browser.py", "test_car_rental.py",
                   "test_fetchslide_train.py", "test_grading_protocol_attacks.py",
                   "test_lecture_03.py"}


def pytest_collection_modifyitems(config, items):
    """Under `pytest -n N` (``--dist loadgroup``, pyproject.toml) a notebook's cells stay on
    one worker, in order (they share a kernel), and so do the tests of a file in
    `SHARED_FIXTURES`; every other test is spread over the workers on its own. The lectures'
    cells are marked slow (``-m "not slow"``, the fast tier, leaves them out)."""
    for item in items:
        if item.path.suffix == ".ipynb" or item.path.name in SHARED_FIXTURES:
            item.add_marker(pytest.mark.xdist_group(str(item.path.relative_to(config.rootpath))))
        if item.path.suffix == ".ipynb":      # a lecture, executed: not in the fast tier
            item.add_marker(pytest.mark.slow)
