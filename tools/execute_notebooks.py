"""Execute notebooks in place, as the test suite will, and store their outputs.

    python tools/execute_notebooks.py notebooks/01_bandits.ipynb solutions/01_bandits.ipynb

Progress bars are switched off (RLCOURSE_NO_PROGRESS=1), so the stored outputs are the ones
nbval reproduces. The notebook gets the course's `kernelspec` and `language_info` metadata
(rlcourse_machinery.exercises.set_kernel_metadata), so that opening it in JupyterLab does not mark it
modified. Prints each notebook's wall time and size: keep them under 60 s and 1 MB.
Then run `rlcourse exercises build` for changed solutions, and `python -m pytest PATH`.
"""

import os
import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient

from rlcourse_machinery.exercises import set_kernel_metadata


def execute(path: Path, timeout: int = 600) -> float:
    notebook = nbformat.read(path, as_version=4)
    os.environ["RLCOURSE_NO_PROGRESS"] = "1"
    start = time.perf_counter()
    NotebookClient(notebook, timeout=timeout, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    seconds = time.perf_counter() - start
    for cell in notebook.cells:  # execution timestamps only make diffs noisy
        cell.metadata.pop("execution", None)
    set_kernel_metadata(notebook)
    nbformat.write(notebook, path)
    return seconds


def main(paths):
    for name in paths:
        path = Path(name)
        seconds = execute(path)
        size = path.stat().st_size / 1e6
        flag = "  <-- over budget" if seconds > 60 or size > 1 else ""
        print(f"{path}: {seconds:.1f} s, {size:.2f} MB{flag}")


if __name__ == "__main__":
    main(sys.argv[1:])
