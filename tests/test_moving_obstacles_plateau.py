"""``rlcourse train moving-obstacles-plateau``: what it writes, what it refuses, and that the
shipped experiment is what the command produces."""

import argparse
import json

import pytest

from rlcourse.errors import UsageError
from rlcourse_machinery.train import moving_obstacles_plateau as plateau


def _args(*words):
    parser = argparse.ArgumentParser()
    plateau.add_arguments(parser)
    return parser.parse_args(list(words))


@pytest.mark.slow
def test_a_short_run_publishes_every_experiment(tmp_path, monkeypatch):
    monkeypatch.setattr(plateau, "EVAL_EVERY", 400)       # 10 A2C updates between evaluations
    monkeypatch.setattr(plateau, "EVAL_EPISODES", 5)
    monkeypatch.setattr(plateau, "ARMS", {"defaults": {},
                                          "entropy bonus 0.05": {"ent_coef": 0.05}})
    summary = plateau.run(_args("--seeds", "0", "1", "--steps", "800", "--long-steps", "1200",
                                "--bc-epochs", "1", "--out", str(tmp_path)))
    result = json.loads((tmp_path / plateau.FILE).read_text())
    assert set(result["arms"]) == {"defaults", "entropy bonus 0.05"}
    assert result["arms"]["entropy bonus 0.05"]["settings"] == {"ent_coef": 0.05}
    for arm in result["arms"].values():
        assert set(arm["runs"]) == {"0", "1"}
        assert [row[0] for row in arm["runs"]["0"]] == [400, 800]
        assert all(0 <= success <= 1 and entropy > 0 for _, success, entropy in arm["runs"]["0"])
    assert [row[0] for row in result["long"]["rows"]] == [400, 800, 1200]
    assert 0 <= result["cloned"]["exact_success"] <= 1 and 0 <= result["cloned"]["accuracy"] <= 1
    assert set(result["warm_start"]["runs"]) == {"0", "1"}
    assert summary["cloned_success"] == result["cloned"]["exact_success"]
    assert (tmp_path / (plateau.FILE + ".provenance.json")).exists()


def test_runs_shorter_than_one_evaluation_are_refused_before_any_work(tmp_path):
    with pytest.raises(UsageError, match="--steps 100: a run needs at least 20000 steps"):
        plateau.run(_args("--steps", "100", "--out", str(tmp_path)))
    with pytest.raises(UsageError, match="--long-steps 5: a run needs at least 20000"):
        plateau.run(_args("--long-steps", "5", "--out", str(tmp_path)))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_the_shipped_experiment_reproduces_its_first_evaluations():
    # a prefix of the shipped command: one arm's first evaluation (20,000 A2C steps)
    shipped = plateau.load()
    arm = "entropy bonus 0.05"
    rows, _ = plateau.train_a2c(0, plateau.EVAL_EVERY, plateau.ARMS[arm])
    step, success, entropy = shipped["arms"][arm]["runs"]["0"][0]
    assert rows[0][:2] == [step, success]           # k / 200 episodes: exact
    assert rows[0][2] == pytest.approx(entropy, rel=1e-3)
