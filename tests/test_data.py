"""`rlcourse.data`: one loader for every shipped result, clear errors for a wrong name."""

import numpy as np
import pytest

from rlcourse import data
from rlcourse.deep.actor_critic import A2C
from rlcourse.deep.dqn import DQN


def test_every_shipped_table_and_record_loads():
    shipped = data.subjects()
    assert {"cartpole", "fetchslide", "frozenlake", "reinforce"} <= set(shipped)
    for subject, names in shipped.items():
        assert names and not any(name.endswith(data.SIDECAR) for name in names)
        for name in names:     # the agents (.pt): test_agents_load_by_the_kind_saved_...
            if not name.endswith(".pt"):
                assert data.load(subject, name), (subject, name)


def test_csv_rows_hold_numbers_and_none_for_empty_fields():
    rows = data.load("cartpole", "curves.csv")
    assert rows and type(rows[0]["seed"]) is int and type(rows[0]["step"]) is int
    assert type(rows[0]["mean_return"]) is float and type(rows[0]["algo"]) is str
    iterations = data.load("fetchslide", "elite_forget5_iterations.csv")
    empty = [key for row in iterations for key, text in row.items() if text is None]
    assert empty and all(type(row["iteration"]) is int for row in iterations)


def test_agents_load_by_the_kind_saved_in_the_file():
    assert isinstance(data.load("cartpole", "dqn.pt"), DQN)
    assert isinstance(data.load("cartpole", "a2c.pt"), A2C)
    policy = data.load("fetchslide", "policy.pt")
    assert policy.info["steps"] > 0
    tables = data.load("frozenlake", "frozenlake_tables.npz")
    assert all(isinstance(v, np.ndarray) for v in tables.values())


def test_provenance_is_the_record_beside_a_file():
    record = data.provenance("cartpole", "dqn.pt")
    assert record and "command" in str(record)
    assert data.provenance("fetchslide", "policy.json") is None     # the record is the file


@pytest.mark.parametrize("subject, name, says", [
    ("cartpol", "curves.csv", "the subjects are cartpole"),
    ("cartpole", "curve.csv", "it has a2c.pt"),
    ("cartpole", "curves.csv.provenance.json", "it has a2c.pt"),
    ("../cartpole", "curves.csv", "no shipped results about '../cartpole'"),
    ("cartpole", "../fetchslide/policy.pt", "no shipped file")])
def test_a_wrong_name_is_refused_with_what_is_shipped(subject, name, says):
    with pytest.raises(FileNotFoundError) as error:
        data.load(subject, name)
    assert says in str(error.value)
