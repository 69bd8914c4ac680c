"""The CSV logs of a FetchSlide run and the versions a result records."""

import csv
import io
import os
import sys
from pathlib import Path

import numpy as np

EVAL_CSV = "eval.csv"              # one row per periodic evaluation
ITERATION_CSV = "iterations.csv"   # elite only: one row per iteration
HER_EVAL_FIELDS = ["steps", "episodes", "updates", "train_seconds", "cpu_seconds",
                   "success_rate", "mean_final_distance", "train_success", "loss",
                   "actor_loss"]
ELITE_EVAL_FIELDS = ["iteration", "steps", "episodes", "train_seconds", "cpu_seconds",
                     "reached_T", "success_T", "mean_final_distance_T", "success_rate",
                     "mean_final_distance", "train_reached", "buffer", "loss"]
ITERATION_FIELDS = ["iteration", "steps", "episodes", "train_reached", "train_success",
                    "mean_return", "elite", "buffer", "loss", "train_seconds", "cpu_seconds"]


def write_rows(path, rows, fields):
    """Write `rows` (dictionaries) as a CSV with columns `fields`, atomically."""
    path = Path(path)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: row.get(k, "") for k in fields})
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_text(buffer.getvalue())
    os.replace(temporary, path)


def versions():
    """The versions of the packages that shape a result."""
    import gymnasium
    import mujoco
    import torch

    import rlcourse
    from rlcourse_machinery.train._runs import cpu_kernels

    try:
        from importlib.metadata import version

        robotics = version("gymnasium-robotics")
    except Exception:  # pragma: no cover - metadata missing
        robotics = "unknown"
    return {"python": sys.version.split()[0], "numpy": np.__version__,
            "torch": str(torch.__version__), "gymnasium": gymnasium.__version__,
            "gymnasium-robotics": robotics, "mujoco": mujoco.__version__,
            "rlcourse": rlcourse.__version__, "cpu_kernels": cpu_kernels()}
