"""Regression numbers of lecture 08 (REINFORCE), computed as the lecture does.

`softmax_table_reinforce` runs in numpy, so these runs are the same on every computer.
"""

import gymnasium as gym
import numpy as np

from rlcourse import data
from rlcourse.deep.reinforce import returns_to_go, softmax_table_reinforce


def _greedy_walk(theta, env):
    state, _ = env.reset(seed=0)
    states, done, reward = [int(state)], False, 0.0
    while not done:
        state, reward, terminated, truncated, _ = env.step(int(np.argmax(theta[state])))
        done = terminated or truncated
        states.append(int(state))
    return states, reward


def test_seed_19_is_stuck_at_the_start_and_cycles_at_a_larger_learning_rate():
    lake = gym.make("FrozenLake-v1", is_slippery=False)
    theta, record = softmax_table_reinforce(lake, 500, 0.01, 1.0, "total", seed=19)
    states, reward = _greedy_walk(theta, lake)
    assert set(states) == {0} and reward == 0
    assert sum(sum(r) for *_, r in record) == 55
    theta, record = softmax_table_reinforce(lake, 500, 0.1, 1.0, "total", seed=19)
    states, reward = _greedy_walk(theta, lake)
    assert set(states[-10:]) == {9, 10} and reward == 0
    assert sum(sum(r) for *_, r in record) == 394


def test_reward_to_go_with_gamma_one_is_the_total_return_on_frozenlake():
    lake = gym.make("FrozenLake-v1", is_slippery=False)
    total, _ = softmax_table_reinforce(lake, 100, 0.01, 1.0, "total", seed=3)
    to_go, _ = softmax_table_reinforce(lake, 100, 0.01, 1.0, "reward_to_go", seed=3)
    np.testing.assert_array_equal(total, to_go)
    np.testing.assert_allclose(0.9 ** np.arange(6) * returns_to_go([0] * 5 + [1], 0.9), 0.9**5)


def test_the_stored_cartpole_variants_give_the_lectures_numbers():
    cv = data.load("reinforce", "cartpole_variants.json")
    runs = {name: np.array(list(v["returns"].values())) for name, v in cv["variants"].items()}
    last50 = {name: r[:, -50:].mean() for name, r in runs.items()}
    area = {name: r.mean() for name, r in runs.items()}
    assert np.isclose(last50["reward-to-go + baseline"], 395.9, atol=0.05)
    assert np.isclose(last50["reward-to-go + baseline + normalisation"], 336.7, atol=0.05)
    assert np.isclose(area["reward-to-go + baseline"], 196.2, atol=0.05)
    assert np.isclose(area["reward-to-go + baseline + normalisation"], 211.6, atol=0.05)
