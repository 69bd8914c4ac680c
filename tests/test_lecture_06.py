"""Unit 06's numbers, kept here so the lecture can assert only what its prose claims."""

import numpy as np
import pytest

from rlcourse import data, tabular


def test_sarsa_schedules_welch_test_is_not_significant_at_five_percent():
    from scipy import stats

    schedules = data.load("frozenlake", "sarsa_schedules.json")
    success = {name: np.array([r["success"] for r in schedules["runs"] if r["schedule"] == name])
               for name in ("linear", "harmonic")}
    welch = stats.ttest_ind(success["harmonic"], success["linear"], equal_var=False)
    assert welch.statistic == pytest.approx(2.08, abs=0.005)
    assert welch.pvalue == pytest.approx(0.0735, abs=0.0005)
    assert success["harmonic"].mean() - success["linear"].mean() == pytest.approx(0.01538)


def test_cliff_online_returns_of_ten_runs_keep_their_order():
    # the lecture runs 50; ten already show SARSA between Q-learning and expected SARSA
    model = tabular.ToyTextModel("CliffWalking-v1")
    late = {}
    for name, method in [("sarsa", tabular.sarsa), ("q_learning", tabular.q_learning),
                         ("expected_sarsa", tabular.expected_sarsa)]:
        runs = tabular.run_many(method, lambda: model, 10, seed=0, progress=False,
                                n_episodes=500, alpha=0.5, gamma=1.0, epsilon=0.1)
        late[name] = np.mean([r.returns[100:].mean() for r in runs])
    assert late["q_learning"] < late["sarsa"] < late["expected_sarsa"]
    assert -60 < late["q_learning"] < -40 and -32 < late["sarsa"] < -22
