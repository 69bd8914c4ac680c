"""rlcourse train sarsa-schedules: SARSA on FrozenLake 8x8, linear vs GLIE epsilon."""

import argparse
import json

import numpy as np
import pytest

from rlcourse.errors import UsageError
from rlcourse_machinery.train import sarsa_schedules


def _args(*argv):
    parser = argparse.ArgumentParser()
    sarsa_schedules.add_arguments(parser)
    return parser.parse_args(list(argv))


def test_schedules_end_as_described():
    linear = sarsa_schedules.SCHEDULES["linear"](1000)
    harmonic = sarsa_schedules.SCHEDULES["harmonic"](1000)
    assert linear(0) == 1.0 and linear(400) == pytest.approx(0.5) and linear(800) == 0.0
    assert linear(999) == 0.0                                   # no exploration at the end
    assert harmonic(0) == 1.0 and harmonic(1000) == pytest.approx(0.5)
    assert harmonic(29_999) == pytest.approx(1000 / 30_999)   # still exploring


@pytest.mark.slow
def test_writes_one_run_per_schedule_and_seed_and_is_reproducible(tmp_path):
    out = tmp_path
    sarsa_schedules.run(_args("--seeds", "0", "1", "--episodes-scale", "0.01", "--out", str(out)))
    result = json.loads((out / "sarsa_schedules.json").read_text())
    assert result["env_id"] == "FrozenLake8x8-v1" and result["episodes"] == 300
    assert [(r["schedule"], r["seed"]) for r in result["runs"]] == [
        ("linear", 0), ("linear", 1), ("harmonic", 0), ("harmonic", 1)]
    assert all(0.0 <= r["success"] <= 1.0 for r in result["runs"])
    assert result["optimum"] == pytest.approx(0.913, abs=5e-4) and result["target"] == 0.88
    # 3,000 episodes: enough to reach the goal and learn something (with Q all 0 both
    # schedules act uniformly at random)
    first = sarsa_schedules.train("harmonic", 3, episodes_scale=0.1)
    again = sarsa_schedules.train("harmonic", 3, episodes_scale=0.1)
    other = sarsa_schedules.train("linear", 3, episodes_scale=0.1)
    assert first.Q.any() and np.array_equal(first.Q, again.Q)
    assert not np.array_equal(first.Q, other.Q)                 # the schedule matters


def test_bad_arguments_are_named(tmp_path):
    with pytest.raises(UsageError, match="repeated"):
        sarsa_schedules.run(_args("--seeds", "1", "1", "--out", str(tmp_path / "x.json")))
    with pytest.raises(UsageError, match="episodes-scale"):
        sarsa_schedules.run(_args("--episodes-scale", "0", "--out", str(tmp_path / "x.json")))
    with pytest.raises(UsageError, match="unknown schedule"):
        sarsa_schedules.train("cosine", 0)
    assert not (tmp_path / "x.json").exists()


def test_shipped_result_matches_the_command():
    from importlib.resources import files

    shipped = json.loads((files("rlcourse") / "data" / "frozenlake" /
                          "sarsa_schedules.json").read_text())
    assert shipped["episodes"] == 30_000 and len(shipped["runs"]) == 10
    assert sorted({r["seed"] for r in shipped["runs"]}) == [0, 1, 2, 3, 4]
