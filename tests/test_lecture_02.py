"""Numbers lecture 02 (MDPs and Bellman equations) states, recomputed from the library.

The lecture asserts each claim next to it; the exact values it prints are pinned here, so a
change in the library that moves them is seen at once.
"""

import itertools

import numpy as np

from rlcourse import dp
from rlcourse.envs.gridworld import jumps_5x5, sutton_barto_4x4
from rlcourse.mdp import TabularMDP, from_outcomes


def two_state():
    P = np.zeros((2, 2, 2))
    P[0, 0], P[0, 1], P[1, 0], P[1, 1] = [0.8, 0.2], [0, 1], [1, 0], [0.4, 0.6]
    return TabularMDP(P, [[5.0, 0.0], [0.0, 10.0]])


def test_the_two_state_mdp_values_of_its_four_policies():
    mdp = two_state()
    values = {pi: dp.policy_evaluation(mdp, np.array(pi), 0.9).V
              for pi in itertools.product(range(2), repeat=2)}
    assert np.allclose(values[(0, 0)], [42.3729, 38.1356], atol=1e-4)
    assert np.allclose(values[(0, 1)], [64.0625, 71.875], rtol=0, atol=1e-12)
    assert np.allclose(values[(1, 0)], [0, 0])
    assert np.allclose(values[(1, 1)], [66.1765, 73.5294], atol=1e-4)


def test_a2_becomes_optimal_in_s1_above_gamma_0_833():
    mdp = two_state()

    def prefers_a2(g):
        return (dp.policy_evaluation(mdp, [1, 1], g).V[0]
                > dp.policy_evaluation(mdp, [0, 1], g).V[0])

    low, high = 0.5, 0.9
    for _ in range(40):
        middle = (low + high) / 2
        low, high = (low, middle) if prefers_a2(middle) else (middle, high)
    assert round(high, 4) == 0.8333


def test_sampled_returns_and_spectral_radius():
    grid = sutton_barto_4x4().to_mdp()
    pi = dp.policy_matrix(grid, np.full((16, 4), 0.25))
    live = ~grid.terminal
    P = np.einsum("sa,sat->st", pi, grid.P)[np.ix_(live, live)]
    assert round(float(np.max(np.abs(np.linalg.eigvals(P)))), 4) == 0.9468
    sweeps = dp.iterative_policy_evaluation(grid, np.full((16, 4), 0.25), 1.0, theta=1e-10)
    assert sweeps.iterations == 426
    mdp = two_state()
    sync = dp.iterative_policy_evaluation(mdp, [0, 1], 0.9, theta=1e-10)
    inplace = dp.iterative_policy_evaluation(mdp, [0, 1], 0.9, theta=1e-10, in_place=True)
    assert (sync.iterations, inplace.iterations) == (238, 209)


def test_examples_3_5_and_3_8():
    mdp = jumps_5x5()
    random_values = dp.policy_evaluation(mdp, np.full((25, 4), 0.25), 0.9).V
    assert np.allclose(random_values.reshape(5, 5).round(1)[0], [3.3, 8.8, 4.4, 5.3, 1.5])
    optimal = dp.value_iteration(mdp, 0.9, theta=1e-12).V.reshape(5, 5)
    assert np.allclose(optimal.round(1)[0], [22.0, 24.4, 22.0, 19.4, 17.5])
    assert np.allclose(optimal.round(1)[4], [14.4, 16.0, 14.4, 13.0, 11.7])


def test_the_short_corridor_with_the_state_hidden():
    def outcomes(cell, action):
        if cell == 3:
            return []
        step = (1 if action == "right" else -1) * (-1 if cell == 1 else 1)
        nxt = min(max(cell + step, 0), 3)
        return [(1.0, nxt, -1.0, nxt == 3)]

    corridor = from_outcomes([0, 1, 2, 3], ["left", "right"], outcomes)
    p = 2 - np.sqrt(2)
    value = dp.policy_evaluation(corridor, np.tile([1 - p, p], (4, 1)), 1.0).V[0]
    assert np.isclose(value, -(6 + 4 * np.sqrt(2)))
