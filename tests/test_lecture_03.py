"""Numbers lecture 03 (dynamic programming) states, recomputed from the library.

The lecture asserts each claim next to it; the exact values it prints are pinned here.
"""

import gymnasium as gym
import numpy as np
import pytest

from rlcourse import dp
from rlcourse.envs import car_rental
from rlcourse.envs.gridworld import goal_3x3, sutton_barto_4x4
from rlcourse.mdp import from_gymnasium


@pytest.fixture(scope="module")
def lake():
    return from_gymnasium(gym.make("FrozenLake-v1", map_name="8x8"))


def improvement(mdp, pi, gamma):
    old = dp.policy_evaluation(mdp, pi, gamma)
    greedy = dp.greedy_policy(mdp, old.Q)
    new = dp.policy_evaluation(mdp, greedy, gamma)
    live = ~mdp.terminal
    gain = old.Q[np.arange(mdp.n_states), greedy] - old.V
    return (gain[live].round(2) + 0.0).tolist(), ((new.V - old.V)[live].round(2) + 0.0).tolist()


def test_the_improvement_of_the_random_policy_on_the_4x4_grid():
    gain, whole = improvement(sutton_barto_4x4().to_mdp(), np.full((16, 4), 0.25), 1.0)
    assert gain == [13, 5, 1, 13, 3, 1, 5, 5, 1, 3, 13, 1, 5, 13]
    assert whole == [13, 18, 19, 13, 16, 17, 18, 18, 17, 16, 13, 19, 18, 13]


def test_the_improvement_of_always_left_on_the_slippery_3x3_world():
    gain, whole = improvement(goal_3x3(slip=0.2).to_mdp(), np.zeros(9, dtype=int), 0.9)
    assert gain == [0.0, 0.14, 1.27, 0.0, 1.45, 14.16, 0.0, 16.0]
    assert whole == [0.0, 14.9, 16.51, 0.0, 16.94, 17.24, 0.0, 19.26]


def test_sweep_counts():
    assert dp.value_iteration(goal_3x3().to_mdp(), 0.9, theta=1e-10).iterations == 5
    assert dp.value_iteration(sutton_barto_4x4().to_mdp(), 1.0, theta=1e-10).iterations == 4
    assert dp.value_iteration(goal_3x3(slip=0.2).to_mdp(), 0.9, theta=1e-10).iterations == 34
    grid = sutton_barto_4x4().to_mdp()
    up_then_left = np.where(np.arange(16) < 4, 0, 3)
    assert dp.policy_iteration(grid, 1.0, policy=up_then_left).improvements == 2


def test_policy_and_value_iteration_on_the_8x8_lake(lake):
    pi = dp.policy_iteration(lake, 0.99)
    assert (pi.iterations, pi.improvements) == (11, 10)
    assert dp.value_iteration(lake, 0.99, theta=1e-10).iterations == 662


def test_asynchronous_orders_on_the_8x8_lake(lake):
    optimum = dp.policy_iteration(lake, 0.99).V
    orders = [None, lambda rng: np.arange(64), lambda rng: np.arange(64)[::-1],
              lambda rng: rng.integers(0, 64, size=64)]
    first = []
    for order in orders:
        rng, V = np.random.default_rng(0), np.zeros(64)
        for sweep in range(1, 301):
            V = (dp.bellman_optimality_backup(lake, V, 0.99) if order is None
                 else dp.asynchronous_value_iteration(lake, 0.99, order(rng), V0=V))
            if np.abs(V - optimum).max() < 1e-3:
                break
        first.append(sweep)
    assert first == [259, 173, 167, 267]


def test_jacks_models():
    rows = {}
    for name, mdp in (("exact", car_rental.car_rental_mdp("exact")),
                      ("truncated", car_rental.car_rental_mdp("truncated")),
                      ("constant-returns", car_rental.car_rental_mdp("constant-returns")),
                      ("tails kept", car_rental.car_rental_mdp(constant_returns=True))):
        result = dp.policy_iteration(mdp, 0.9, policy=np.full(mdp.n_states, 5))
        rows[name] = (result.improvements, round(car_rental.value_grid(result.V)[10, 10], 2),
                      car_rental.policy_grid(result.policy))
    best = rows["exact"][2]
    assert {k: v[:2] for k, v in rows.items()} == {
        "exact": (4, 574.95), "truncated": (4, 557.20), "constant-returns": (4, 566.59),
        "tails kept": (4, 582.88)}
    assert [(v[2] != best).sum() for v in rows.values()] == [0, 11, 44, 38]
    assert (best > 0).sum() == 128 and (best < 0).sum() == 43
    assert np.abs(best).sum() == 442 and np.abs(rows["constant-returns"][2]).sum() == 420
