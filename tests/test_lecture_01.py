"""Regression values of notebooks/01_bandits.ipynb: the numbers its prose states, recomputed
from the library with the lecture's seeds (the lecture asserts the claims, these the digits)."""

import numpy as np
import pytest

from rlcourse import bandits
from rlcourse.bandits import (UCB, EpsilonGreedy, GaussianTestbed, GradientBandit,
                              RandomWalkTestbed, simulate)


def last_100(result):
    return round(result.rewards[:, -100:].mean(), 3), round(result.optimal[:, -100:].mean(), 3)


def test_figure_2_2_numbers_and_the_best_possible_line():
    testbed = GaussianTestbed(k=10, runs=2000, seed=0)
    found = [last_100(simulate(EpsilonGreedy(epsilon=eps), testbed, 1000, seed=1 + i))
             for i, eps in enumerate([0.0, 0.01, 0.1])]
    assert found == [(1.037, 0.358), (1.316, 0.6), (1.363, 0.794)]
    assert round(testbed.q_star.max(axis=1).mean(), 3) == 1.535


def test_constant_step_size_on_the_random_walk_testbed():
    walking = RandomWalkTestbed(k=10, runs=200, walk_std=0.01, seed=0)
    averages = simulate(EpsilonGreedy(0.1), walking, 10_000, seed=11)
    constant = simulate(EpsilonGreedy(0.1, alpha=0.1), walking, 10_000, seed=12)
    late = [(round(r.rewards[:, -1000:].mean(), 3), round(r.optimal[:, -1000:].mean(), 3))
            for r in (averages, constant)]
    assert late == [(1.028, 0.464), (1.298, 0.762)]


def test_parameter_study_peaks():
    testbed = GaussianTestbed(k=10, runs=500, seed=0)
    study = {"epsilon": (2.0 ** np.arange(-7, -1), lambda x: EpsilonGreedy(epsilon=x)),
             "gradient": (2.0 ** np.arange(-5, 2), lambda x: GradientBandit(alpha=x)),
             "ucb": (2.0 ** np.arange(-4, 3), lambda x: UCB(c=x)),
             "optimistic": (2.0 ** np.arange(-2, 3),
                            lambda x: EpsilonGreedy(epsilon=0.0, alpha=0.1, initial=x))}
    best = {}
    for name, (settings, make) in study.items():
        scores = [simulate(make(x), testbed, 1000, seed=20).rewards.mean() for x in settings]
        best[name] = (settings[int(np.argmax(scores))], round(max(scores), 3))
    assert best == {"epsilon": (0.0625, 1.318), "gradient": (0.25, 1.4), "ucb": (0.5, 1.485),
                    "optimistic": (1.0, 1.46)}


def test_one_bandit_says_little_spread_of_twenty():
    averages, best_arms = [], []
    for s in range(20):
        bandit = bandits.MultiArmedBandit(10, seed=100 + s)
        averages.append(bandits.play(bandits.ThompsonSamplingAgent(10, seed=s), bandit, 1000).mean())
        best_arms.append(bandit.probs.max())
    assert (round(min(averages), 3), round(max(averages), 3)) == (0.793, 0.987)
    assert round(np.corrcoef(averages, best_arms)[0, 1], 3) == 0.985


@pytest.mark.parametrize("alpha, expected", [(0.5, 0.5625)])
def test_the_worked_constant_step_example(alpha, expected):
    Q = 0.0
    for reward in (1, 0, 0, 1):
        Q += alpha * (reward - Q)
    assert Q == expected
