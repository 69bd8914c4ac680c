"""Dynamic programming against S&B's numbers and the course's worked examples, and its errors."""

import numpy as np
import pytest

from rlcourse import dp
from rlcourse.mdp import TabularMDP

SB_V_RANDOM = [[0, -14, -20, -22], [-14, -18, -20, -20], [-20, -20, -18, -14], [-22, -20, -14, 0]]


def sutton_barto_4x4():
    """S&B Example 4.1, built by hand (independent of rlcourse.envs.gridworld).

    Actions 0 up, 1 right, 2 down, 3 left; reward -1 on every step; corners terminal.
    """
    P, R = np.zeros((16, 4, 16)), -np.ones((16, 4))
    for s in range(16):
        row, col = divmod(s, 4)
        for a, (dr, dc) in enumerate([(-1, 0), (0, 1), (1, 0), (0, -1)]):
            r2, c2 = row + dr, col + dc
            P[s, a, r2 * 4 + c2 if 0 <= r2 < 4 and 0 <= c2 < 4 else s] = 1.0
    terminal = np.zeros(16, dtype=bool)
    terminal[[0, 15]] = True
    return TabularMDP(P, R, terminal)


def two_state():
    P = np.zeros((2, 2, 2))
    P[0, 0], P[0, 1], P[1, 0], P[1, 1] = [0.8, 0.2], [0, 1], [1, 0], [0.4, 0.6]
    return TabularMDP(P, [[5.0, 0.0], [0.0, 10.0]])


RANDOM = np.full((16, 4), 0.25)


def test_sheet_question_5_exact_and_iterative():
    mdp = two_state()
    exact = dp.policy_evaluation(mdp, [0, 1], 0.9)
    assert np.allclose(exact.V, [64.0625, 71.875], rtol=0, atol=1e-10)
    assert exact.method == "linear solve" and exact.iterations == 0
    for in_place in (False, True):
        it = dp.iterative_policy_evaluation(mdp, [0, 1], 0.9, theta=1e-12, in_place=in_place)
        assert np.allclose(it.V, [64.0625, 71.875], atol=1e-9)
    sync = dp.iterative_policy_evaluation(mdp, [0, 1], 0.9, theta=1e-12)
    inplace = dp.iterative_policy_evaluation(mdp, [0, 1], 0.9, theta=1e-12, in_place=True)
    assert inplace.iterations < sync.iterations


def test_sutton_barto_figure_4_1_and_exercise_4_1():
    mdp = sutton_barto_4x4()
    exact = dp.policy_evaluation(mdp, RANDOM, 1.0)
    assert np.allclose(exact.V.reshape(4, 4), SB_V_RANDOM, atol=1e-9)
    assert np.isclose(exact.Q[11, 2], -1.0) and np.isclose(exact.Q[7, 2], -15.0)
    it = dp.iterative_policy_evaluation(mdp, RANDOM, 1.0, theta=1e-9, keep_history=True)
    assert np.allclose(it.V, exact.V, atol=1e-6)
    # Fig 4.1, k = 1 and k = 2 (the left column of the figure)
    assert np.allclose(it.history[1].reshape(4, 4)[0], [0, -1, -1, -1])
    assert np.allclose(it.history[2].reshape(4, 4)[0], [0, -1.75, -2, -2])
    assert len(it.history) == it.iterations + 1 == len(it.deltas) + 1


def test_q_from_v_and_greedy_policy():
    mdp = sutton_barto_4x4()
    V = dp.policy_evaluation(mdp, RANDOM, 1.0).V
    Q = dp.q_from_v(mdp, V, 1.0)
    assert np.all(Q[[0, 15]] == 0)
    greedy = dp.greedy_policy(mdp, Q)
    assert greedy[1] == 3 and greedy[4] == 0 and greedy[14] == 1 and greedy[11] == 2
    # ties keep the current action
    assert dp.greedy_policy(mdp, np.zeros((16, 4)), current=np.full(16, 2))[5] == 2


def test_a_tie_left_by_rounding_goes_to_the_lowest_action_on_every_cpu():
    # two equal values that rounding left 2e-15 apart (which one is larger depends on the
    # order of the sums, so on the CPU and BLAS build): the tie goes to action 0, as it
    # would for exactly equal values; a real difference above tol still wins
    mdp = sutton_barto_4x4()
    Q = np.zeros((16, 4))
    Q[5] = [-10.000000000000012, -10.00000000000001, -12.0, -10.00000000000001]
    Q[6] = [-10.0, -9.99, -10.0, -10.0]
    greedy = dp.greedy_policy(mdp, Q)
    assert greedy[5] == 0 and greedy[6] == 1
    # with tol=0 the last bits decide, as numpy's argmax alone would
    assert dp.greedy_policy(mdp, Q, tol=0.0)[5] == 1


def test_invalid_actions_are_never_chosen():
    mdp = two_state()
    mdp = TabularMDP(mdp.P, [[5.0, 100.0], [0.0, 10.0]], valid=[[True, False], [True, True]])
    Q = dp.q_from_v(mdp, np.zeros(2), 0.9)
    assert Q[0, 1] == -np.inf
    result = dp.value_iteration(mdp, 0.9)
    assert result.policy[0] == 0
    with pytest.raises(ValueError, match="not valid"):
        dp.policy_evaluation(mdp, [1, 1], 0.9)


def test_policy_iteration_and_value_iteration_agree():
    mdp = sutton_barto_4x4()
    # start from a proper policy (gamma = 1 needs one): go towards the nearest corner
    start = np.array([0, 3, 3, 2, 0, 0, 0, 2, 0, 0, 1, 2, 0, 1, 1, 0])
    pi_result = dp.policy_iteration(mdp, 1.0, policy=start)
    vi = dp.value_iteration(mdp, 1.0)
    assert np.allclose(pi_result.V, vi.V)
    assert np.allclose(vi.V.reshape(4, 4), [[0, -1, -2, -3], [-1, -2, -3, -2],
                                            [-2, -3, -2, -1], [-3, -2, -1, 0]])
    assert len(pi_result.policies) == pi_result.iterations == pi_result.improvements + 1
    assert vi.converged and len(vi.history) == vi.iterations + 1
    assert len(vi.policies) == vi.iterations
    iterative = dp.policy_iteration(mdp, 1.0, policy=start, evaluation="iterative")
    assert np.array_equal(iterative.policy, pi_result.policy)


def test_policy_iteration_matches_value_iteration_with_discounting():
    mdp = two_state()
    result = dp.policy_iteration(mdp, 0.9)
    vi = dp.value_iteration(mdp, 0.9, theta=1e-12)
    assert np.array_equal(result.policy, vi.policy) and np.allclose(result.V, vi.V, atol=1e-8)


def test_policy_iteration_ignores_actions_of_terminal_states():
    mdp = sutton_barto_4x4()
    optimal = dp.value_iteration(mdp, 1.0).policy.copy()
    optimal[[0, 15]] = 3  # what a terminal state "does" cannot count as an improvement
    result = dp.policy_iteration(mdp, 1.0, policy=optimal)
    assert result.improvements == 0 and result.policy[0] == 0


def test_value_iteration_fixed_sweeps():
    mdp = sutton_barto_4x4()
    two = dp.value_iteration(mdp, 1.0, sweeps=2)
    assert two.iterations == 2 and not two.converged
    assert np.allclose(two.V.reshape(4, 4)[0], [0, -1, -2, -2])


def test_finite_horizon_value_iteration():
    mdp = sutton_barto_4x4()
    result = dp.finite_horizon_value_iteration(mdp, 2)
    assert result.V.shape == (3, 16) and result.policy.shape == (2, 16)
    assert np.all(result.V[2] == 0)
    assert np.allclose(result.V[0].reshape(4, 4)[0], [0, -1, -2, -2])
    assert np.allclose(result.V[1].reshape(4, 4)[0], [0, -1, -1, -1])
    with pytest.raises(ValueError, match="horizon"):
        dp.finite_horizon_value_iteration(mdp, -1)


@pytest.mark.parametrize("gamma, kind", [(-0.1, ValueError), (1.5, ValueError),
                                         (float("nan"), ValueError), ("high", TypeError),
                                         (True, TypeError)])
def test_gamma_outside_zero_one(gamma, kind):
    with pytest.raises(kind, match="gamma"):
        dp.policy_evaluation(two_state(), [0, 1], gamma)
    with pytest.raises(kind, match="gamma"):
        dp.value_iteration(two_state(), gamma)


def test_gamma_one_with_a_policy_that_never_terminates():
    mdp = sutton_barto_4x4()
    always_up = np.zeros(16, dtype=int)
    for method in ("exact", "iterative"):
        with pytest.raises(ValueError, match="never terminates from states 1, 2, 3"):
            dp.policy_evaluation(mdp, always_up, 1.0, method=method)
    with pytest.raises(ValueError, match="never terminates"):
        dp.policy_iteration(mdp, 1.0, policy=always_up)
    with pytest.raises(ValueError, match="never terminates"):
        dp.policy_evaluation(two_state(), [0, 1], 1.0)  # no terminal state at all
    # with gamma < 1 the same policy has a finite value
    assert dp.policy_evaluation(mdp, always_up, 0.9).V[1] == pytest.approx(-10.0)


def test_value_iteration_that_cannot_converge_raises():
    mdp = TabularMDP(np.ones((1, 1, 1)), [[1.0]])
    with pytest.raises(dp.ConvergenceError, match="did not reach theta"):
        dp.value_iteration(mdp, 1.0, max_iterations=50)
    with pytest.raises(dp.ConvergenceError, match="max_iterations"):
        dp.iterative_policy_evaluation(two_state(), [0, 1], 0.99, max_iterations=3)


@pytest.mark.parametrize("policy, message", [
    ([0, 2], "not an action index"),
    ([0.5, 1], "non-integer"),
    ([[0.5, 0.6], [0, 1]], "sum to"),
    ([[1.5, -0.5], [0, 1]], "negative"),
    ([0, 1, 1], "shape"),
])
def test_bad_policies(policy, message):
    with pytest.raises(ValueError, match=message):
        dp.policy_evaluation(two_state(), policy, 0.9)


def test_wrong_arguments():
    with pytest.raises(TypeError, match="TabularMDP"):
        dp.value_iteration(np.zeros((2, 2, 2)), 0.9)
    with pytest.raises(ValueError, match="theta"):
        dp.value_iteration(two_state(), 0.9, theta=0)
    with pytest.raises(ValueError, match="V must have shape"):
        dp.q_from_v(two_state(), np.zeros(3), 0.9)
    with pytest.raises(ValueError, match="method"):
        dp.policy_evaluation(two_state(), [0, 1], 0.9, method="magic")


def test_asynchronous_value_iteration_reaches_v_star_in_any_order():
    mdp = sutton_barto_4x4()
    optimum = dp.value_iteration(mdp, 1.0).V
    rng = np.random.default_rng(0)
    for order in (np.tile(np.arange(16), 5), np.tile(np.arange(16)[::-1], 5),
                  rng.integers(0, 16, size=400)):
        V = dp.asynchronous_value_iteration(mdp, 1.0, order)
        assert np.allclose(V, optimum) and V[0] == V[15] == 0
    # from below (V0 = -10, under v*) one in-place sweep in state order finishes every cell
    # whose shortest path runs to corner 0 through cells backed up before it
    V = dp.asynchronous_value_iteration(mdp, 1.0, np.arange(16), V0=np.full(16, -10.0))
    assert np.allclose(V[[1, 2, 4, 5, 8]], optimum[[1, 2, 4, 5, 8]])
    start = np.full(16, 7.0)
    dp.asynchronous_value_iteration(mdp, 1.0, [1], V0=start)
    assert np.all(start == 7.0)                       # V0 is not changed
    with pytest.raises(ValueError, match="not a state number"):
        dp.asynchronous_value_iteration(mdp, 1.0, [16])
