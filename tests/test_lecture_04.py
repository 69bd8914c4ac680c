"""The numbers lecture 04 states, recomputed with the library (the lecture asserts only the
claims: orderings and agreements; its exact values are checked here)."""

import gymnasium as gym
import numpy as np
from rlcourse import tabular
from rlcourse.envs.blackjack import HIT, N_STATES, STICK, BlackjackEnv, state_of
from rlcourse.tabular.control import mc_exploring_starts, off_policy_mc_control
from rlcourse.tabular.episodes import random_walk
from rlcourse.tabular.prediction import n_step_td_prediction
from tests.test_tabular_mc import figure_5_2_policy


def ten_long_runs():
    walk = gym.make("FrozenLake-v1", desc=["HFFSFFG"], is_slippery=False)
    coin = np.zeros((7, 4))
    coin[:, [0, 2]] = 0.5
    model = tabular.ToyTextModel(walk)
    runs = []
    for run in range(10):
        rng = np.random.default_rng(100 + run)
        runs.append([tabular.run_episode(model, coin, rng, seed=100 + run if i == 0 else None)
                     for i in range(1000)])
    return runs


def _mean_rms(runs, fit):
    truth = np.arange(1, 6) / 6
    return np.mean([np.sqrt(np.mean((fit(b)[:, 1:6] - truth) ** 2, axis=1)) for b in runs],
                   axis=0)


def test_constant_and_decreasing_step_sizes():
    long_runs = ten_long_runs()
    def td(alpha):
        return lambda b: tabular.td0_prediction(b, 7, alpha, initial_value=0.5, history=True)[1]

    mc = _mean_rms(long_runs, lambda b: tabular.mc_prediction(
        b, 7, first_visit=False, initial_value=0.5, history=True)[1])
    curves = {"0.1": _mean_rms(long_runs, td(0.1)), "0.05": _mean_rms(long_runs, td(0.05)),
              "1/n": _mean_rms(long_runs, td(None)),
              "n^-0.75": _mean_rms(long_runs, td(lambda n: n ** -0.75)), "mc": mc}
    after_100 = {k: round(float(v[100]), 3) for k, v in curves.items()}
    after_1000 = {k: round(float(v[1000]), 3) for k, v in curves.items()}
    assert after_100 == {"0.1": 0.063, "0.05": 0.040, "1/n": 0.050, "n^-0.75": 0.040,
                         "mc": 0.057}
    assert after_1000 == {"0.1": 0.057, "0.05": 0.038, "1/n": 0.032, "n^-0.75": 0.009,
                          "mc": 0.020}


def test_blackjack_control_agreements_with_figure_5_2():
    start = np.array([STICK if state_of(s)[0] >= 20 else HIT for s in range(N_STATES)] + [0])
    es = mc_exploring_starts(BlackjackEnv(), 100_000, range(N_STATES), policy=start, seed=0)
    off = off_policy_mc_control(BlackjackEnv(), 100_000, epsilon=1.0, seed=0)
    optimal = figure_5_2_policy()[:N_STATES]
    assert (es.policy[:N_STATES] == optimal).sum() == 193
    assert (off.policy[:N_STATES] == optimal).sum() == 186


def test_n_step_td_figure_7_2_minimum_errors():
    truth = np.arange(-9, 10) / 10
    rng = np.random.default_rng(0)
    walks = [random_walk(19, 10, rng, left_reward=-1.0) for _ in range(20)]
    best = {}
    for n in (1, 2, 4, 8, 16):
        best[n] = round(min(np.mean([np.sqrt(np.mean((n_step_td_prediction(
            run, 21, n, alpha, history=True)[1][1:, 1:20] - truth) ** 2, axis=1)).mean()
            for run in walks]) for alpha in (0.1, 0.2, 0.4, 0.6, 0.8, 1.0)), 3)
    assert best == {1: 0.349, 2: 0.284, 4: 0.274, 8: 0.285, 16: 0.329}
