"""The course's shipped results, one loader for all of them.

    from rlcourse import data
    rows = data.load("cartpole", "curves.csv")       # a list of dicts of numbers
    agent = data.load("cartpole", "dqn.pt")          # a DQN, ready to predict
    data.subjects()                                  # {"cartpole": ["a2c.pt", ...], ...}

Each file lives in ``rlcourse/data/SUBJECT/NAME`` and was written by a command of the
course machinery (``rlcourse train ...`` with ``--publish``, or ``rlcourse train
fetchslide-export``); `provenance` returns the record beside it (the command, the git
commit, the package versions, the seeds), where one was written.

`load` reads a file by its kind: ``.json`` a dict, ``.csv`` a list of dicts (a field
that reads as an integer or a number becomes one, an empty field None), ``.npz`` a dict of
arrays, ``.pt`` the trained agent it holds (`rlcourse.deep.dqn.DQN`,
`rlcourse.deep.actor_critic.A2C` or a FetchSlide policy, by the kind saved in the file).
"""

import csv
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent
SIDECAR = ".provenance.json"     # the record beside a shipped file


def subjects() -> dict:
    """Every shipped file, by subject: ``{subject: [name, ...]}`` (sidecars left out)."""
    return {folder.name: sorted(p.name for p in folder.iterdir()
                                if p.is_file() and not p.name.endswith(SIDECAR))
            for folder in sorted(ROOT.iterdir()) if folder.is_dir() and folder.name[0] != "_"}


def path(subject: str, name: str) -> Path:
    """The path of a shipped file; a clear error naming what is shipped if it is not."""
    shipped = subjects()
    if subject not in shipped:
        raise FileNotFoundError(f"no shipped results about {subject!r}: the subjects are "
                                f"{', '.join(shipped)}")
    if name not in shipped[subject]:
        raise FileNotFoundError(f"no shipped file {name!r} in {subject!r}: it has "
                                f"{', '.join(shipped[subject])}")
    return ROOT / subject / name


def _value(text):
    if text == "":
        return None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def read_csv(file) -> list:
    """Rows of a CSV file as dicts, numbers as numbers and empty fields as None."""
    with open(file, newline="") as handle:
        return [{key: _value(text) for key, text in row.items()}
                for row in csv.DictReader(handle)]


def load_agent(file):
    """The trained agent saved in a ``.pt`` file, by the kind recorded in it."""
    import torch

    kind = torch.load(file, map_location="cpu", weights_only=True).get("kind")
    if kind == "dqn":
        from rlcourse.deep.dqn import DQN
        return DQN.load(file)
    if kind == "a2c":
        from rlcourse.deep.actor_critic import A2C
        return A2C.load(file)
    if kind == "rlcourse-fetchslide-policy":
        from rlcourse.fetchslide import load_policy
        return load_policy(file)
    raise ValueError(f"{file} holds a {kind!r} file, which no loader reads (dqn, a2c, rlcourse-fetchslide-policy)")


def load(subject: str, name: str):
    """A shipped result, read by its kind (see the module's docstring)."""
    file = path(subject, name)
    if file.suffix == ".json":
        return json.loads(file.read_text())
    if file.suffix == ".csv":
        return read_csv(file)
    if file.suffix == ".npz":
        import numpy as np
        with np.load(file) as arrays:
            return {key: arrays[key] for key in arrays.files}
    if file.suffix == ".pt":
        return load_agent(file)
    raise ValueError(f"{file}: no reader for {file.suffix!r} files")


def provenance(subject: str, name: str):
    """The record of the command that wrote a shipped file, or None if none was kept."""
    sidecar = path(subject, name).with_name(name + SIDECAR)
    return json.loads(sidecar.read_text()) if sidecar.exists() else None
