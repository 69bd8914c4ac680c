"""Regression values of notebooks/00_start_here.ipynb: the numbers its prose states,
recomputed with the lecture's seeds (the lecture asserts the claims, these the digits)."""

import gymnasium as gym
import numpy as np

from rlcourse import dp, tabular
from rlcourse.mdp import from_gymnasium


def test_random_agent_on_the_slippery_lake():
    env = gym.make("FrozenLake-v1")
    env.action_space.seed(0)
    returns, lengths = [], []
    for episode in range(2000):
        env.reset(seed=episode)
        total, steps, done = 0.0, 0, False
        while not done:
            _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            total, steps, done = total + reward, steps + 1, terminated or truncated
        returns.append(total)
        lengths.append(steps)
    assert sum(returns) == 29 and sum(lengths) == 15_711 and max(lengths) < 100
    assert round(np.mean(returns), 4) == 0.0145 and round(np.mean(lengths), 2) == 7.86


def test_the_four_answers_of_prediction_and_control():
    mdp = from_gymnasium(gym.make("FrozenLake-v1"))
    v_random = dp.exact_policy_evaluation(mdp, np.full((16, 4), 0.25), gamma=1.0).V
    assert round(v_random[0], 4) == 0.0139 and v_random.argmax() == 14
    assert round(v_random[14], 3) == 0.439
    assert round(dp.value_iteration(mdp, gamma=1.0).V[0], 3) == 0.824
    assert round(dp.finite_horizon_value_iteration(mdp, horizon=100).V[0, 0], 3) == 0.744
    learned = tabular.q_learning(gym.make("FrozenLake-v1"), 2000, alpha=0.1, gamma=0.99,
                                 epsilon=0.1, seed=0)
    assert round(dp.exact_policy_evaluation(mdp, learned.policy, gamma=1.0).V[0], 3) == 0.780


def test_row_observation_is_not_markov():
    P = gym.make("FrozenLake-v1").unwrapped.P
    falls = [sum(p for p, _, r, t in P[cell][1] if t and r == 0) for cell in range(4)]
    assert np.allclose(falls, [0, 1 / 3, 0, 1 / 3])
