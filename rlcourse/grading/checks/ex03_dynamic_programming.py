"""Exercise 03: value iteration, policy iteration on Jack's car rental, and Jack's model.

An MDP reaches the student's functions as a dict of NumPy arrays (what can cross from the
grader to the student's process): ``mdp["P"][s, a, s']``, ``mdp["R"][s, a]`` (expected
reward), ``mdp["terminal"][s]`` and ``mdp["valid"][s, a]``. The student writes

- ``bellman_optimality_backup(mdp, V, gamma)``: one synchronous sweep
  V'(s) = max over valid a of R[s, a] + gamma sum_s' P[s, a, s'] V(s'); 0 at terminals;
- ``policy_improvement(mdp, V, gamma)``: the greedy policy (one valid action per state);
- ``value_iteration(mdp, gamma, theta)``: sweeps until the largest change is below
  theta; returns ``(V, policy)`` with the greedy policy;
- ``policy_iteration(mdp, gamma, policy)``: S&B section 4.3's box with the student's own
  evaluation (a linear solve for a deterministic policy) and improvement; returns
  ``(policies, V)``: pi_0 (the given policy) .. the stable policy, and its value. Run on
  the exact Jack's car rental model it must reach S&B Figure 4.2's policy in 4 improvements;
- ``location_model(request_rate, return_rate, max_cars)``: one location of Jack's car
  rental, ``(T, rentals)``, Poisson tails kept (every row of T sums to 1).

References are computed here with `rlcourse.dp` on the same arrays.
"""

import functools

import numpy as np

from rlcourse import dp
from rlcourse.envs import car_rental
from rlcourse.envs.gridworld import sheet_3x3, sutton_barto_4x4
from rlcourse.grading.checks._common import (expect_close_first, expect_stopped_by_theta,
                                            plain_number)
from rlcourse.grading.core import Exercise, expect
from rlcourse.mdp import TabularMDP

EXERCISE = Exercise("03_dynamic_programming", "Dynamic programming")

_num = plain_number
_close = expect_close_first
EXERCISE.library_equivalents("03.bellman_optimality_backup", "rlcourse.dp.bellman_optimality_backup",
                             "rlcourse.dp.value_iteration")
EXERCISE.library_equivalents("03.policy_improvement", "rlcourse.dp.greedy_policy",
                             "rlcourse.dp.policy_iteration", "rlcourse.dp.value_iteration")
EXERCISE.library_equivalents("03.value_iteration", "rlcourse.dp.value_iteration",
                             "rlcourse.dp.bellman_optimality_backup")
EXERCISE.library_equivalents("03.policy_iteration", "rlcourse.dp.policy_iteration",
                             "rlcourse.dp.exact_policy_evaluation",
                             "rlcourse.dp.iterative_policy_evaluation",
                             "rlcourse.dp.policy_evaluation", "rlcourse.dp.greedy_policy")
EXERCISE.library_equivalents("03.location_model", "rlcourse.envs.car_rental.location_model")


# --- inputs and messages ----------------------------------------------------------------------

def arrays(mdp):
    """A `TabularMDP` as the dict of arrays the student's functions take (fresh copies)."""
    return {"P": mdp.P.copy(), "R": mdp.R.copy(), "terminal": mdp.terminal.copy(),
            "valid": mdp.valid.copy()}


def random_mdp(seed, S=8, A=4):
    """A random MDP with 2 terminal states and some invalid actions with tempting rewards."""
    rng = np.random.default_rng(seed)
    P = rng.random((S, A, S)) ** 3
    P /= P.sum(axis=2, keepdims=True)
    R = rng.normal(size=(S, A)).round(2)
    terminal = np.zeros(S, dtype=bool)
    terminal[rng.choice(S, 2, replace=False)] = True
    valid = rng.random((S, A)) < 0.7
    valid[np.arange(S), rng.integers(0, A, S)] = True
    R[~valid] = 50.0  # an invalid action must never be chosen, however good it looks
    return TabularMDP(P, R, terminal, valid)


@functools.lru_cache(maxsize=1)
def _jack():
    """The exact model of Jack's car rental and the library's policy iteration on it."""
    mdp = car_rental.car_rental_mdp("exact")
    result = dp.policy_iteration(mdp, car_rental.GAMMA, policy=np.full(mdp.n_states, 5))
    return mdp, result


def _list(values):
    return "[" + ", ".join(_num(v) for v in np.ravel(values)) + "]"


def _vector(V, S, what):
    try:
        V = np.asarray(V, dtype=float)
    except (TypeError, ValueError):
        expect(False, f"{what} should be an array of {S} numbers; got {type(V).__name__}")
    expect(V.shape == (S,), f"{what} should have one value per state, shape ({S},); got "
           f"shape {tuple(V.shape)}")
    return V


def _policy(policy, mdp, what):
    policy = np.asarray(policy)
    S = mdp.n_states
    expect(policy.shape == (S,), f"{what}: the policy should hold one action per state, "
           f"shape ({S},); got shape {tuple(policy.shape)}")
    expect(np.issubdtype(policy.dtype, np.integer), f"{what}: the policy should hold integer "
           f"action numbers; got dtype {policy.dtype} (hint: np.argmax returns integers)")
    live = np.flatnonzero(~mdp.terminal)
    out = [int(s) for s in live if not 0 <= policy[s] < mdp.n_actions]
    expect(not out, f"{what}: in state {out[0] if out else ''} your policy takes action "
           f"{int(policy[out[0]]) if out else ''}, which does not exist (actions are 0 .. "
           f"{mdp.n_actions - 1})")
    bad = [int(s) for s in live if not mdp.valid[s, policy[s]]]
    expect(not bad, f"{what}: in state {bad[0] if bad else ''} your policy takes action "
           f"{int(policy[bad[0]]) if bad else ''}, which is not valid there (hint: set the "
           "q-values of invalid actions to -inf before taking the argmax)")
    return policy


def _check_greedy(mdp, policy, V, gamma, what):
    policy = _policy(policy, mdp, what)
    live = np.flatnonzero(~mdp.terminal)
    Q = dp.q_from_v(mdp, V, gamma)
    chosen, best = Q[live, policy[live]], Q[live].max(axis=1)
    worse = np.flatnonzero(chosen < best - 1e-6 * (1 + np.abs(best)))
    if worse.size:
        s = int(live[worse[0]])
        expect(False, f"{what}: in state {s} you chose action {int(policy[s])} with q = "
               f"{_num(Q[s, policy[s]])}, but action {int(np.argmax(Q[s]))} has q = "
               f"{_num(Q[s].max())}: the greedy policy takes the largest q")
    return policy


# --- Bellman optimality backup -------------------------------------------------------------------

@EXERCISE.check("03.bellman_optimality_backup", points=1)
def first_two_sweeps_of_the_sheets_3x3_world(bellman_optimality_backup):
    """question 4: V1 and V2 of the 3x3 world, V2(top-left) = -1.9"""
    mdp = arrays(sheet_3x3().to_mdp())
    V1 = _vector(bellman_optimality_backup(mdp, np.zeros(9), 0.9), 9, "the backup")
    _close(V1, [-1, -1, -1, -1, -1, 10, -1, 10, 0],
           "V1 from V0 = 0 (the goal, state 8, is terminal: its value stays 0)")
    V2 = _vector(bellman_optimality_backup(mdp, V1, 0.9), 9, "the backup")
    _close(V2, [-1.9, -1.9, 8, -1.9, 8, 10, 8, 10, 0], "V2 from V1")


def _check_backup(backup, seed, gamma):
    mdp = random_mdp(seed)
    V = np.random.default_rng(seed + 100).normal(size=mdp.n_states) * 3
    given = V.copy()
    got = _vector(backup(arrays(mdp), V, gamma), mdp.n_states, "the backup")
    expect(np.array_equal(V, given), "the backup changed the V it was given; compute the new "
           "values in a new array")
    terminal = np.flatnonzero(mdp.terminal).tolist()
    _close(got, dp.bellman_optimality_backup(mdp, V, gamma),
           f"one backup on a random 8-state MDP whose terminal states {terminal} hold nonzero "
           "values in V and whose invalid actions pay 50 (hint: max over valid actions only; "
           "terminal states and terminal next states count as value 0)")


@EXERCISE.check("03.bellman_optimality_backup", points=1)
def skips_invalid_actions_and_terminal_states(bellman_optimality_backup):
    """invalid actions are never maximised over; terminal states count as 0"""
    _check_backup(bellman_optimality_backup, 3, 0.9)


@EXERCISE.check("03.bellman_optimality_backup", points=2, hidden=True)
def backup_on_other_random_mdps(bellman_optimality_backup):
    """other random MDPs with invalid actions and terminal states"""
    _check_backup(bellman_optimality_backup, 31, 0.8)
    _check_backup(bellman_optimality_backup, 32, 1.0)


# --- policy improvement --------------------------------------------------------------------------

@EXERCISE.check("03.policy_improvement", points=1)
def greedy_on_the_random_policys_values(policy_improvement):
    """S&B Fig 4.1: greedy w.r.t. v_random is already optimal on the 4x4 world"""
    grid = sutton_barto_4x4().to_mdp()
    V = dp.exact_policy_evaluation(grid, np.full((16, 4), 0.25), 1.0).V
    policy = _check_greedy(grid, policy_improvement(arrays(grid), V, 1.0), V, 1.0,
                           "policy improvement on v_random")
    value = dp.exact_policy_evaluation(grid, policy, 1.0).V
    _close(value, [0, -1, -2, -3, -1, -2, -3, -2, -2, -3, -2, -1, -3, -2, -1, 0],
           "the value of your improved policy")


@EXERCISE.check("03.policy_improvement", points=1)
def never_takes_an_invalid_action(policy_improvement):
    """invalid actions (with the largest rewards) are never chosen; terminal values count as 0"""
    mdp = random_mdp(17)
    V = np.random.default_rng(2).normal(size=mdp.n_states) * 3
    V[mdp.terminal] = 40.0
    _check_greedy(mdp, policy_improvement(arrays(mdp), V, 0.9), V, 0.9,
                  "policy improvement on a random MDP with invalid actions (reward 50) and "
                  "V = 40 stored at its terminal states (which count as 0)")


@EXERCISE.check("03.policy_improvement", points=2, hidden=True)
def greedy_on_other_mdps(policy_improvement):
    """other random MDPs, and Jack's car rental under the do-nothing policy"""
    for seed, gamma in ((18, 0.5), (19, 0.95)):
        mdp = random_mdp(seed)
        V = np.random.default_rng(seed).normal(size=mdp.n_states) * 5
        _check_greedy(mdp, policy_improvement(arrays(mdp), V, gamma), V, gamma,
                      "policy improvement on a random MDP")
    jack, result = _jack()
    _check_greedy(jack, policy_improvement(arrays(jack), result.values[0], 0.9),
                  result.values[0], 0.9, "policy improvement on Jack's car rental")


# --- value iteration -----------------------------------------------------------------------------

def _run_value_iteration(value_iteration, mdp, gamma, theta):
    result = value_iteration(arrays(mdp), gamma, theta)
    expect(isinstance(result, tuple) and len(result) == 2,
           f"return the pair (V, policy); got {type(result).__name__}")
    return _vector(result[0], mdp.n_states, "V"), result[1]


@EXERCISE.check("03.value_iteration", points=1)
def solves_sutton_barto_4x4(value_iteration):
    """S&B 4x4 world, gamma = 1: v* is minus the number of steps to the nearest corner"""
    mdp = sutton_barto_4x4().to_mdp()
    V, policy = _run_value_iteration(value_iteration, mdp, 1.0, 1e-9)
    _close(V, [0, -1, -2, -3, -1, -2, -3, -2, -2, -3, -2, -1, -3, -2, -1, 0], "v* of the 4x4 "
           "world")
    _check_greedy(mdp, policy, V, 1.0, "value iteration's policy")


@EXERCISE.check("03.value_iteration", points=1)
def solves_an_mdp_with_invalid_actions(value_iteration):
    """a random MDP with invalid actions and terminal states, gamma = 0.9"""
    mdp = random_mdp(8)
    V, policy = _run_value_iteration(value_iteration, mdp, 0.9, 1e-10)
    _close(V, dp.value_iteration(mdp, 0.9, theta=1e-12).V, "v* of a random MDP with invalid "
           "actions (reward 50, never to be taken) and terminal states", atol=1e-6)
    _check_greedy(mdp, policy, V, 0.9, "value iteration's policy")


def _check_stops(value_iteration, seed, gamma, theta):
    mdp = random_mdp(seed)
    optimal = dp.value_iteration(mdp, gamma, theta=1e-12).V
    V, _ = _run_value_iteration(value_iteration, mdp, gamma, theta)
    expect_stopped_by_theta(V, optimal, "v*", gamma, theta)


@EXERCISE.check("03.value_iteration", points=1)
def stops_according_to_theta(value_iteration):
    """a coarse theta stops early: close to v*, not equal"""
    _check_stops(value_iteration, 8, 0.9, 0.5)


@EXERCISE.check("03.value_iteration", points=2, hidden=True)
def solves_other_mdps(value_iteration):
    """other random MDPs and thetas, and the sheet's 3x3 world"""
    mdp = random_mdp(9)
    V, policy = _run_value_iteration(value_iteration, mdp, 0.95, 1e-10)
    _close(V, dp.value_iteration(mdp, 0.95, theta=1e-12).V, "v* of a random MDP", atol=1e-6)
    _check_greedy(mdp, policy, V, 0.95, "value iteration's policy")
    _check_stops(value_iteration, 10, 0.8, 0.3)
    grid = sheet_3x3().to_mdp()
    V, policy = _run_value_iteration(value_iteration, grid, 0.9, 1e-10)
    _close(V, dp.value_iteration(grid, 0.9, theta=1e-12).V, "v* of the 3x3 world", atol=1e-6)


# --- policy iteration ----------------------------------------------------------------------------

def _run_policy_iteration(policy_iteration, mdp, gamma, start):
    given = np.array(start)
    result = policy_iteration(arrays(mdp), gamma, given.copy())
    expect(isinstance(result, tuple) and len(result) == 2,
           f"return the pair (policies, V); got {type(result).__name__}")
    policies, V = result
    expect(isinstance(policies, (list, tuple)) and len(policies) >= 1,
           "policies should be the list [pi_0, pi_1, ...] of every policy you evaluated, "
           f"starting with the one you were given; got {type(policies).__name__}")
    policies = [_policy(p, mdp, f"policy pi_{k}") for k, p in enumerate(policies)]
    first = np.flatnonzero((policies[0] != given) & ~mdp.terminal)
    expect(first.size == 0, f"policies[0] should be the policy you were given; in state "
           f"{int(first[0]) if first.size else ''} it differs")
    return policies, _vector(V, mdp.n_states, "V")


def _check_improvements(policies, mdp, gamma):
    for k in range(len(policies) - 1):
        value = dp.exact_policy_evaluation(mdp, policies[k], gamma).V
        _check_greedy(mdp, policies[k + 1], value, gamma,
                      f"pi_{k + 1} should be greedy with respect to v of pi_{k}")


def _check_solution(policies, V, mdp, gamma, what, optimal=None):
    final = policies[-1]
    value = dp.exact_policy_evaluation(mdp, final, gamma).V
    _close(V, value, f"{what}: V should be the value of your last policy (hint: evaluate it "
           "exactly, (I - gamma P_pi) v = r_pi with the rows of terminal states zero)",
           atol=1e-6)
    _check_greedy(mdp, final, value, gamma, f"{what}: your last policy should be stable "
                  "(greedy with respect to its own value)")
    if optimal is None:
        optimal = dp.value_iteration(mdp, gamma, theta=1e-12).V
    _close(value, optimal, f"{what}: the value of your last policy should be v*", atol=1e-6)


def _jack_run(policy_iteration):
    """The student's policy iteration on Jack's problem from 'never move'."""
    jack, result = _jack()
    policies, V = _run_policy_iteration(policy_iteration, jack, 0.9, np.full(jack.n_states, 5))
    return jack, result, policies, V


@EXERCISE.check("03.policy_iteration", points=1)
def each_improvement_is_greedy_on_jacks_problem(policy_iteration):
    """Jack's car rental from 'never move': each pi_k+1 is greedy w.r.t. v of pi_k"""
    jack, _, policies, _ = _jack_run(policy_iteration)
    expect(len(policies) >= 2, "from the policy that never moves a car, policy iteration "
           "should improve at least once; your list of policies holds only pi_0")
    _check_improvements(policies, jack, 0.9)


@EXERCISE.check("03.policy_iteration", points=1)
def reaches_figure_4_2_in_four_improvements(policy_iteration):
    """Jack's car rental: 4 improvements, then the stable policy of S&B Figure 4.2"""
    jack, result, policies, V = _jack_run(policy_iteration)
    improvements = len(policies) - 1
    expect(improvements == 4, f"from 'never move' policy iteration changes the policy 4 times "
           f"and then finds it stable, so policies should hold pi_0 .. pi_4 (5 policies); "
           f"yours holds {len(policies)}"
           + (" (hint: do not append the stable policy a second time)" if improvements == 5
              else ""))
    moves = car_rental.policy_grid(policies[-1])
    expected = car_rental.policy_grid(result.policy)
    bad = np.argwhere(moves != expected)
    if bad.size:
        n1, n2 = (int(n) for n in bad[0])
        expect(False, f"pi_4 should be Figure 4.2's last policy; with {n1} cars at location 1 "
               f"and {n2} at location 2 it moves {int(expected[n1, n2]):+d} cars, yours "
               f"{int(moves[n1, n2]):+d} ({len(bad)} states differ)")
    _check_solution(policies, V, jack, 0.9, "Jack's car rental", optimal=result.V)


@EXERCISE.check("03.policy_iteration", points=1)
def handles_terminal_states_and_invalid_actions(policy_iteration):
    """a random MDP with terminal states and invalid actions (reward 50)"""
    mdp = random_mdp(40)
    start = np.argmax(mdp.valid, axis=1)
    policies, V = _run_policy_iteration(policy_iteration, mdp, 0.9, start)
    _check_improvements(policies, mdp, 0.9)
    _check_solution(policies, V, mdp, 0.9, "a random MDP with terminal states")


@EXERCISE.check("03.policy_iteration", points=2, hidden=True)
def solves_other_mdps_by_policy_iteration(policy_iteration):
    """other random MDPs and discounts, and the sheet's 3x3 world"""
    for seed, gamma in ((41, 0.95), (42, 0.7)):
        mdp = random_mdp(seed, S=10)
        start = mdp.valid.shape[1] - 1 - np.argmax(mdp.valid[:, ::-1], axis=1)
        policies, V = _run_policy_iteration(policy_iteration, mdp, gamma, start)
        _check_improvements(policies, mdp, gamma)
        _check_solution(policies, V, mdp, gamma, "a random MDP")
    grid = sheet_3x3().to_mdp()
    policies, V = _run_policy_iteration(policy_iteration, grid, 0.9, np.zeros(9, dtype=int))
    _check_improvements(policies, grid, 0.9)
    _check_solution(policies, V, grid, 0.9, "the 3x3 world")


# --- Jack's one-location model ------------------------------------------------------------------

def _check_location(location_model, request_rate, return_rate, max_cars):
    result = location_model(request_rate, return_rate, max_cars)
    expect(isinstance(result, tuple) and len(result) == 2,
           f"return the pair (T, rentals); got {type(result).__name__}")
    T, rentals = (np.asarray(x, dtype=float) for x in result)
    N = max_cars + 1
    expect(T.shape == (N, N), f"T should have shape ({N}, {N}); got {tuple(T.shape)}")
    expect(rentals.shape == (N,), f"rentals should have shape ({N},); got "
           f"{tuple(rentals.shape)}")
    sums = T.sum(axis=1)
    worst = int(np.argmax(np.abs(sums - 1)))
    expect(np.allclose(sums, 1.0, atol=1e-9),
           f"every row of T should sum to 1; row {worst} sums to {sums[worst]:.6f} (hint: "
           f"requests of n or more rent all n cars; returns that would pass {max_cars} leave "
           f"exactly {max_cars})")
    T_ref, rentals_ref = car_rental.location_model(request_rate, return_rate, max_cars)
    rates = f"rates ({_num(request_rate)}, {_num(return_rate)})"
    _close(rentals, rentals_ref, f"expected rentals for {rates} (hint: E[min(requests, n)])",
           atol=1e-9, index_name="cars")
    _close(T, T_ref, f"T for {rates} (hint: rent first, then add the returns, then cap)",
           atol=1e-9, index_name="row, column")


@EXERCISE.check("03.location_model", points=1)
def location_two_of_jacks_problem(location_model):
    """location 2: requests Poisson(4), returns Poisson(2), 20 cars at most"""
    _check_location(location_model, 4.0, 2.0, 20)


@EXERCISE.check("03.location_model", points=2, hidden=True)
def location_one_and_a_smaller_lot(location_model):
    """location 1's rates, and a 6-car lot with rates 1.5 and 2.5"""
    _check_location(location_model, 3.0, 3.0, 20)
    _check_location(location_model, 1.5, 2.5, 6)
