"""FetchSlide's files: policies and checkpoints of both algorithms load, and nothing loads
by running code (rlcourse.fetchslide.save_file / load_file)."""

import json
import pickle

import numpy as np
import pytest
import torch

from rlcourse_machinery.cli import main
from rlcourse.errors import UsageError
from rlcourse.fetchslide import SHIPPED, load_file, load_policy, make_env, save_file


def train(*words):
    return main(["train", "fetchslide", *map(str, words)])


class Payload:
    """Unpickling this runs `open(...)`: what a crafted policy.pt would do."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_a_crafted_pickle_is_refused_and_its_code_never_runs(tmp_path):
    marker = tmp_path / "ran"
    crafted = tmp_path / "policy.pt"
    with open(crafted, "wb") as file:
        torch.save({"kind": "rlcourse-fetchslide-policy", "x": Payload(str(marker))}, file)
    assert not marker.exists()
    with pytest.raises(UsageError, match="objects other than weights"):
        load_policy(crafted)
    assert not marker.exists()
    raw = tmp_path / "raw.pt"
    raw.write_bytes(pickle.dumps(Payload(str(marker))))
    with pytest.raises(UsageError):
        load_file(raw)
    assert not marker.exists()


def test_save_file_round_trips_numpy_as_tensors(tmp_path):
    state = {"a": np.arange(3, dtype=np.float32), "b": np.float64(2.5), "c": [np.int64(4)],
             "d": (np.zeros((2, 2)), 1.0), "e": "text"}
    save_file(tmp_path / "f.pt", kind="test", **state)
    back = load_file(tmp_path / "f.pt", required=("kind",))
    np.testing.assert_array_equal(np.asarray(back["a"]), state["a"])
    assert back["b"] == 2.5 and back["c"] == [4] and back["e"] == "text"
    assert isinstance(back["d"], tuple)
    with pytest.raises(UsageError, match="lacks"):
        load_file(tmp_path / "f.pt", required=("missing",))
    with pytest.raises(UsageError, match="is a folder"):
        load_file(tmp_path)


def test_an_older_file_with_numpy_arrays_inside_loads_and_other_files_are_named(tmp_path):
    """load_file is nets.load_checkpoint with numpy's array reconstruction allowed: the
    format before save_file stored tensors held numpy arrays."""
    from rlcourse.deep.nets import load_checkpoint

    older = tmp_path / "older.pt"
    torch.save({"kind": "rlcourse-fetchslide-policy", "mean": np.arange(3.0),
                "counts": np.array([1, 2], dtype=np.int64)}, older)
    back = load_file(older, required=("kind",))
    np.testing.assert_array_equal(back["mean"], np.arange(3.0))
    assert back["counts"].dtype == np.int64
    with pytest.raises(UsageError, match="objects other than weights"):
        load_checkpoint(older)                  # the deep agents' checkpoints allow no numpy
    with pytest.raises(UsageError, match="no file at"):
        load_file(tmp_path / "missing.pt")
    with pytest.raises(UsageError, match="not an rlcourse file"):
        torch.save([1, 2], tmp_path / "list.pt")
        load_file(tmp_path / "list.pt")


def test_the_shipped_policy_loads_weights_only():
    policy = load_policy("fetchslide")
    obs, _ = make_env().reset(seed=0)
    assert policy(obs).shape == (4,)
    record = json.loads((SHIPPED / "policy.json").read_text())
    assert policy.info["steps"] == record["policy_steps"]


def test_both_algorithms_policies_and_checkpoints_load_and_bench(tmp_path, capsys):
    elite = tmp_path / "elite"
    assert train("--algo", "elite", "--run-dir", elite, "--trajectories", 2, "--iterations", 1,
                 "--max-episode-steps", 10, "--eval-episodes", 1) == 0
    her = tmp_path / "her"
    assert train("--algo", "her", "--run-dir", her, "--steps", 100, "--workers", 0,
                 "--eval-every", 100, "--eval-episodes", 1, "--batch-size", 8,
                 "--updates-per-cycle", 1, "--buffer-episodes", 4) == 0
    capsys.readouterr()
    for run, algo in ((elite, "elite"), (her, "her")):
        for path in (run, run / "policy.pt", run / "checkpoint.pt"):
            assert load_policy(path).info["algo"] == algo
        assert main(["bench", "fetchslide", "--checkpoint", str(run / "checkpoint.pt"),
                     "--episodes", "1", "--json"]) == 0
        result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert result["algo"] == algo and result["episodes"] == 1
    obs, _ = make_env().reset(seed=0)
    np.testing.assert_allclose(load_policy(elite / "checkpoint.pt")(obs),
                               load_policy(elite / "policy.pt")(obs), atol=1e-6)
