"""Checkpoints hold weights and numbers only: `save_checkpoint` stores Gymnasium spaces as
descriptions and numpy values as tensors and Python numbers, so `load_checkpoint` reads
them with ``torch.load(weights_only=True)`` and no file can make it run code."""

import numpy as np
import pytest
import torch
from gymnasium import spaces

from rlcourse.deep.nets import (describe_space, load_checkpoint, plain, save_checkpoint,
                                space_from)
from rlcourse.errors import UsageError
from rlcourse_machinery.train import _runs

SPACES = [spaces.Box(-1.0, 2.0, (3, 2)),
          spaces.Box(np.array([0.0, -np.inf]), np.array([0.5, np.inf]), dtype=np.float64),
          spaces.Box(0, 255, (2, 2), dtype=np.uint8),
          spaces.Discrete(5, start=-2),
          spaces.MultiDiscrete([3, 4], start=[1, 0]),
          spaces.MultiBinary(4)]


@pytest.mark.parametrize("space", SPACES, ids=repr)
def test_a_space_comes_back_as_it_was_saved(tmp_path, space):
    state = load_checkpoint(save_checkpoint(tmp_path / "ck.pt", observation_space=space,
                                            spaces=[space, {"inner": space}]))
    for loaded in (state["observation_space"], state["spaces"][0], state["spaces"][1]["inner"]):
        assert type(loaded) is type(space) and loaded == space and loaded.dtype == space.dtype
    if isinstance(space, spaces.Box):               # the bounds bit for bit, inf included
        assert loaded.low.tobytes() == space.low.tobytes()
        assert loaded.high.tobytes() == space.high.tobytes()


def test_a_space_that_cannot_be_described_is_named():
    with pytest.raises(TypeError, match="Dict"):
        describe_space(spaces.Dict({"a": spaces.Discrete(2)}))
    with pytest.raises(ValueError, match="Ellipse"):
        space_from({"gymnasium_space": "Ellipse"})


def test_numpy_values_are_stored_as_tensors_and_numbers(tmp_path):
    values = {"array": np.arange(6, dtype=np.int32).reshape(2, 3), "mean": np.float64(0.25),
              "count": np.int64(7), "sizes": (64, 64), "name": "dqn", "none": None}
    assert isinstance(plain(values)["array"], torch.Tensor)
    state = load_checkpoint(save_checkpoint(tmp_path / "ck.pt", **values))
    assert state["array"].dtype == torch.int32 and state["array"].tolist() == [[0, 1, 2],
                                                                             [3, 4, 5]]
    assert type(state["mean"]) is float and state["mean"] == 0.25
    assert type(state["count"]) is int and state["count"] == 7
    assert state["sizes"] == (64, 64) and state["name"] == "dqn" and state["none"] is None


def test_a_checkpoint_of_pickled_objects_is_refused(tmp_path):
    """What `save_checkpoint` wrote before (Gymnasium spaces pickled as objects) needs code
    to load: refused, naming the file, as any crafted pickle (tests/test_bad_input.py)."""
    path = tmp_path / "old.pt"
    torch.save({"kind": "dqn", "observation_space": spaces.Box(-1.0, 1.0, (4,))}, path)
    with pytest.raises(UsageError, match="refused") as caught:
        load_checkpoint(path)
    assert str(path) in str(caught.value) and "earlier rlcourse" in str(caught.value)
    state = torch.load(path, weights_only=False)     # the conversion the message names
    save_checkpoint(path, **state)
    assert load_checkpoint(path)["observation_space"] == spaces.Box(-1.0, 1.0, (4,))


@pytest.mark.parametrize("name", ["cartpole/dqn.pt", "cartpole/a2c.pt",
                                  "moving_obstacles/moving_obstacles_a2c.pt"])
def test_the_shipped_checkpoints_hold_weights_and_numbers_only(name):
    path = _runs.PACKAGE_DATA / name
    raw = torch.load(path, map_location="cpu", weights_only=True)   # no extra globals
    assert raw["observation_space"]["gymnasium_space"] == "Box"
    state = load_checkpoint(path)
    assert isinstance(state["observation_space"], spaces.Box)
    assert isinstance(state["action_space"], spaces.Discrete)
