"""Exercise 02: the value of a policy, by iteration, by a linear solve and by sampling.

An MDP reaches the student's functions as a dict of NumPy arrays (what can cross from the
grader to the student's process): ``mdp["P"][s, a, s']``, ``mdp["R"][s, a]`` and
``mdp["terminal"][s]``; a stochastic policy is an array ``pi[s, a]``. The student writes

- ``q_from_v(mdp, V, gamma)``: q(s, a) = R[s, a] + gamma sum_s' P[s, a, s'] V(s'), with the
  value of a terminal state taken as 0;
- ``iterative_policy_evaluation(mdp, pi, gamma, theta)``: S&B section 4.1, sweeps of the
  expectation backup until the largest change is below theta; terminal values stay 0;
- ``solve_bellman(mdp, pi, gamma)``: v_pi from the linear system (I - gamma P_pi) v = r_pi,
  the Bellman expectation equation in matrix form;
- ``average_return(mdp, pi, gamma, start, episodes, seed)``: the experiment: sample
  `episodes` episodes from `start` with ``np.random.default_rng(seed)`` and average their
  discounted returns, which must agree with v_pi(start) within a tolerance of 4.5 standard
  errors (the standard error is computed exactly here, from the second moment of the
  return, so a correct function fails with probability below 1e-5 on any seed).

Written answer ``02.stopping`` (not scored): how iterative evaluation knows when to stop.
"""

import numpy as np

from rlcourse import dp
from rlcourse.envs.gridworld import sutton_barto_4x4
from rlcourse.grading.checks._common import (expect_close_first, expect_stopped_by_theta,
                                            plain_number)
from rlcourse.grading.core import Exercise, expect
from rlcourse.mdp import TabularMDP

EXERCISE = Exercise("02_mdps_and_bellman", "MDPs and Bellman equations")

_num = plain_number
_close = expect_close_first
EXERCISE.library_equivalents("02.q_from_v", "rlcourse.dp.q_from_v")
EXERCISE.library_equivalents("02.iterative_policy_evaluation",
                             "rlcourse.dp.iterative_policy_evaluation",
                             "rlcourse.dp.policy_evaluation",
                             "rlcourse.dp.bellman_expectation_backup")
EXERCISE.library_equivalents("02.solve_bellman", "rlcourse.dp.exact_policy_evaluation",
                             "rlcourse.dp.policy_evaluation")


# --- inputs and messages ----------------------------------------------------------------------

def arrays(mdp):
    """A `TabularMDP` as the dict of arrays the student's functions take (fresh copies)."""
    return {"P": mdp.P.copy(), "R": mdp.R.copy(), "terminal": mdp.terminal.copy()}


def two_state():
    """The sheet's question 5: pi(s1) = a1, pi(s2) = a2, gamma = 0.9."""
    P = np.zeros((2, 2, 2))
    P[0, 0], P[0, 1], P[1, 0], P[1, 1] = [0.8, 0.2], [0, 1], [1, 0], [0.4, 0.6]
    mdp = TabularMDP(P, [[5.0, 0.0], [0.0, 10.0]], state_names=["s1", "s2"])
    return mdp, np.array([[1.0, 0.0], [0.0, 1.0]])


def random_mdp(seed, S=7, A=3, n_terminal=2):
    """A random MDP with `n_terminal` terminal states and a random policy.

    The terminal states' rows of P are as random as the others: a terminal state is worth 0
    because it is flagged ``terminal`` (v(terminal) = 0 by definition), whatever its row says.
    """
    rng = np.random.default_rng(seed)
    P = rng.random((S, A, S)) ** 3
    P /= P.sum(axis=2, keepdims=True)
    R = rng.normal(size=(S, A)).round(2)
    terminal = np.zeros(S, dtype=bool)
    terminal[rng.choice(S, n_terminal, replace=False)] = True
    pi = rng.random((S, A))
    pi /= pi.sum(axis=1, keepdims=True)
    return TabularMDP(P, R, terminal), pi


def _vector(result, S, what):
    try:
        V = np.asarray(result, dtype=float)
    except (TypeError, ValueError):
        expect(False, f"{what} should return an array of {S} numbers; got "
               f"{type(result).__name__}")
    expect(V.shape == (S,), f"{what} should return one value per state, shape ({S},); "
           f"got shape {tuple(V.shape)}")
    return V


# --- q_from_v ---------------------------------------------------------------------------------

def _q(q_from_v, mdp, V, gamma):
    given = np.array(V, dtype=float)
    Q = q_from_v(arrays(mdp), given, gamma)
    expect(np.array_equal(given, V), "q_from_v changed the V it was given; only read it")
    try:
        Q = np.asarray(Q, dtype=float)
    except (TypeError, ValueError):
        expect(False, f"q_from_v should return an array; got {type(Q).__name__}")
    S, A = mdp.R.shape
    expect(Q.shape == (S, A), f"Q should have shape (S, A) = ({S}, {A}); got "
           f"{tuple(Q.shape)} (hint: P has shape (S, A, S), so P @ V has shape (S, A))")
    return Q


@EXERCISE.check("02.q_from_v", points=1)
def q_of_the_two_state_mdp(q_from_v):
    """q from v on the sheet's two-state MDP"""
    mdp, _ = two_state()
    Q = _q(q_from_v, mdp, np.array([64.0625, 71.875]), 0.9)
    _close(Q[0, 0], 64.0625, "q(s1, a1) = 5 + 0.9 (0.8 V(s1) + 0.2 V(s2)) should equal "
           "V(s1), since the policy takes a1 in s1")
    _close(Q, [[64.0625, 64.6875], [57.65625, 71.875]], "Q = R + gamma * (P @ V)",
           index_name="state, action")


@EXERCISE.check("02.q_from_v", points=1)
def q_of_sutton_barto_exercise_4_1(q_from_v):
    """S&B Exercise 4.1: q_pi(11, down) = -1 and q_pi(7, down) = -15"""
    mdp = sutton_barto_4x4().to_mdp()
    V = dp.exact_policy_evaluation(mdp, np.full((16, 4), 0.25), 1.0).V
    Q = _q(q_from_v, mdp, V, 1.0)
    _close(Q[11, 1], -1.0, "q_pi(11, down): one step of -1 into the terminal corner")
    _close(Q[7, 1], -15.0, "q_pi(7, down): -1 plus v_pi(11) = -14")


def _check_terminal_values(q_from_v, seed, gamma):
    mdp, _ = random_mdp(seed)
    V = np.random.default_rng(seed).normal(size=mdp.n_states) * 10
    Q = _q(q_from_v, mdp, V, gamma)
    live = ~mdp.terminal
    _close(Q[live], dp.q_from_v(mdp, V, gamma)[live],
           f"q of the non-terminal states of a random MDP whose terminal states "
           f"{np.flatnonzero(mdp.terminal).tolist()} hold nonzero values in V (they count "
           "as 0: hint: replace V by 0 at the terminal states before using it)", atol=1e-9,
           index_name="non-terminal state, action")


@EXERCISE.check("02.q_from_v", points=1)
def q_ignores_values_stored_at_terminal_states(q_from_v):
    """terminal states count as value 0 even when V holds something else there"""
    _check_terminal_values(q_from_v, 5, 0.8)


@EXERCISE.check("02.q_from_v", points=2, hidden=True)
def q_on_other_mdps(q_from_v):
    """other random MDPs and discounts"""
    _check_terminal_values(q_from_v, 6, 0.95)
    _check_terminal_values(q_from_v, 7, 0.3)


# --- iterative policy evaluation ---------------------------------------------------------------

def _ipe(iterative_policy_evaluation, mdp, pi, gamma, theta):
    return _vector(iterative_policy_evaluation(arrays(mdp), pi.copy(), gamma, theta),
                   mdp.n_states, "iterative_policy_evaluation")


@EXERCISE.check("02.iterative_policy_evaluation", points=1)
def evaluates_the_two_state_mdp(iterative_policy_evaluation):
    """question 5: V(s1) = 64.0625, V(s2) = 71.875"""
    mdp, pi = two_state()
    V = _ipe(iterative_policy_evaluation, mdp, pi, 0.9, 1e-10)
    _close(V, [64.0625, 71.875], "v_pi of the sheet's question 5 with theta = 1e-10",
           atol=1e-6)


@EXERCISE.check("02.iterative_policy_evaluation", points=1)
def evaluates_sutton_barto_figure_4_1(iterative_policy_evaluation):
    """S&B Fig 4.1: the random policy's values on the 4x4 grid, gamma = 1"""
    mdp = sutton_barto_4x4().to_mdp()
    V = _ipe(iterative_policy_evaluation, mdp, np.full((16, 4), 0.25), 1.0, 1e-8)
    expect(abs(V[0]) < 1e-12 and abs(V[15]) < 1e-12,
           f"the terminal corners 0 and 15 must keep the value 0; got {_num(V[0])} and "
           f"{_num(V[15])} (hint: never back up a terminal state)")
    _close(V.round(3), [0, -14, -20, -22, -14, -18, -20, -20, -20, -20, -18, -14, -22, -20,
                        -14, 0], "v_pi of the equiprobable random policy", atol=1e-3)


def _check_theta(iterative_policy_evaluation, mdp, pi, gamma, theta):
    exact = dp.exact_policy_evaluation(mdp, pi, gamma).V
    V = _ipe(iterative_policy_evaluation, mdp, pi, gamma, theta)
    expect_stopped_by_theta(V, exact, "v_pi", gamma, theta)


@EXERCISE.check("02.iterative_policy_evaluation", points=1)
def stops_according_to_theta(iterative_policy_evaluation):
    """a coarse theta stops early: the answer is close to v_pi, not equal"""
    mdp, pi = two_state()
    _check_theta(iterative_policy_evaluation, mdp, pi, 0.9, 1.0)


@EXERCISE.check("02.iterative_policy_evaluation", points=1)
def evaluates_a_random_mdp_with_terminal_states(iterative_policy_evaluation):
    """a random MDP whose terminal states have rewards and transitions that must be ignored"""
    mdp, pi = random_mdp(11)
    V = _ipe(iterative_policy_evaluation, mdp, pi, 0.8, 1e-10)
    _close(V, dp.exact_policy_evaluation(mdp, pi, 0.8).V,
           f"v_pi of a random 7-state MDP whose terminal states "
           f"{np.flatnonzero(mdp.terminal).tolist()} keep the value 0 (hint: never back up a "
           "terminal state)", atol=1e-6)


@EXERCISE.check("02.iterative_policy_evaluation", points=2, hidden=True)
def evaluates_other_mdps_and_thetas(iterative_policy_evaluation):
    """other random MDPs with terminal states and stochastic policies; other thetas"""
    mdp, pi = random_mdp(13, S=5, A=4)
    V = _ipe(iterative_policy_evaluation, mdp, pi, 0.9, 1e-10)
    _close(V, dp.exact_policy_evaluation(mdp, pi, 0.9).V, "v_pi of a random 5-state MDP",
           atol=1e-6)
    mdp, pi = random_mdp(12, S=9)
    _check_theta(iterative_policy_evaluation, mdp, pi, 0.95, 0.05)


# --- exact solve ------------------------------------------------------------------------------

@EXERCISE.check("02.solve_bellman", points=1)
def solves_the_two_state_mdp(solve_bellman):
    """question 5 by a linear solve: exactly 64.0625 and 71.875"""
    mdp, pi = two_state()
    V = _vector(solve_bellman(arrays(mdp), pi, 0.9), 2, "solve_bellman")
    _close(V, [64.0625, 71.875], "v_pi of the sheet's question 5", atol=1e-10)


def _check_solve(solve_bellman, mdp, pi, gamma, what):
    V = _vector(solve_bellman(arrays(mdp), pi.copy(), gamma), mdp.n_states, "solve_bellman")
    _close(V, dp.exact_policy_evaluation(mdp, pi, gamma).V,
           f"{what} (hint: P_pi[s, s'] = sum over a of pi[s, a] P[s, a, s'], r_pi[s] = sum "
           "over a of pi[s, a] R[s, a]; zero the rows of P_pi and r_pi of terminal states "
           "before solving)", atol=1e-8)


@EXERCISE.check("02.solve_bellman", points=1)
def solves_with_terminal_states(solve_bellman):
    """a random MDP with terminal states (their values are 0) and a stochastic policy"""
    mdp, pi = random_mdp(23, S=9)
    _check_solve(solve_bellman, mdp, pi, 0.95, "v_pi of a random 9-state MDP with terminal "
                 f"states {np.flatnonzero(mdp.terminal).tolist()}")


@EXERCISE.check("02.solve_bellman", points=2, hidden=True)
def solves_other_mdps(solve_bellman):
    """S&B's 4x4 world with gamma = 1, and another random MDP"""
    grid = sutton_barto_4x4().to_mdp()
    _check_solve(solve_bellman, grid, np.full((16, 4), 0.25), 1.0,
                 "v_pi of the random policy on S&B's 4x4 world")
    mdp, pi = random_mdp(24, S=6, A=4)
    _check_solve(solve_bellman, mdp, pi, 0.5, "v_pi of a random 6-state MDP")


# --- the experiment: sampled returns ----------------------------------------------------------

def _moments(mdp, pi, gamma):
    """v_pi and the second moment E[G^2 | s] of the return, both by linear solves.

    G = R(s, A) + gamma G' with R deterministic given (s, a), so
    E[G^2 | s] = sum_a pi sum_s' P [R^2 + 2 gamma R v(s') + gamma^2 E[G'^2 | s']].
    """
    v = dp.exact_policy_evaluation(mdp, pi, gamma).V
    live = np.flatnonzero(~mdp.terminal)
    P_pi = np.einsum("sa,sat->st", pi, mdp.P)[np.ix_(live, live)]
    v0 = np.where(mdp.terminal, 0.0, v)
    r2 = np.einsum("sa,sa->s", pi, mdp.R ** 2 + 2 * gamma * mdp.R * (mdp.P @ v0))[live]
    second = np.zeros(mdp.n_states)
    second[live] = np.linalg.solve(np.eye(live.size) - gamma ** 2 * P_pi, r2)
    return v, second


def _average(average_return, mdp, pi, gamma, start, episodes, seed):
    result = average_return(arrays(mdp), pi.copy(), gamma, start, episodes, seed)
    try:
        value = float(result)
    except (TypeError, ValueError):
        expect(False, f"average_return should return one number, the average return; got "
               f"{type(result).__name__}")
    expect(np.isfinite(value), f"average_return returned {value}, not a finite number")
    return value


def _check_average(average_return, mdp, pi, gamma, start, episodes, seed, what):
    v, second = _moments(mdp, pi, gamma)
    se = float(np.sqrt(max(second[start] - v[start] ** 2, 0.0) / episodes))
    got = _average(average_return, mdp, pi, gamma, start, episodes, seed)
    tolerance = 4.5 * se
    expect(abs(got - v[start]) <= tolerance,
           f"{what}: the average of {episodes} sampled returns from state {start} should be "
           f"v_pi({start}) = {_num(v[start])} give or take {_num(tolerance)} (4.5 standard "
           f"errors), but yours is {_num(got)}. Hint: G = R_1 + gamma R_2 + gamma^2 R_3 + "
           "... (the first reward undiscounted), each action drawn from pi[s] and each next "
           "state from P[s, a], the episode ending when it enters a terminal state")


@EXERCISE.check("02.average_return", points=1)
def sampled_returns_match_figure_4_1(average_return):
    """S&B's 4x4 world, random policy, gamma = 1: from state 1 the returns average -14"""
    grid = sutton_barto_4x4().to_mdp()
    _check_average(average_return, grid, np.full((16, 4), 0.25), 1.0, 1, 1000, 0,
                   "S&B's 4x4 world, random policy, gamma = 1")


@EXERCISE.check("02.average_return", points=1)
def sampled_returns_are_discounted(average_return):
    """the same world with gamma = 0.9, from state 6: the discounted returns average v_pi(6)"""
    grid = sutton_barto_4x4().to_mdp()
    _check_average(average_return, grid, np.full((16, 4), 0.25), 0.9, 6, 1000, 1,
                   "S&B's 4x4 world, random policy, gamma = 0.9")


@EXERCISE.check("02.average_return", points=1)
def uses_the_seed_it_is_given(average_return):
    """all randomness comes from np.random.default_rng(seed): the same seed, the same answer"""
    grid = sutton_barto_4x4().to_mdp()
    pi = np.full((16, 4), 0.25)
    first = [_average(average_return, grid, pi, 0.9, 9, 30, seed) for seed in (5, 5, 6, 7)]
    expect(first[0] == first[1], f"two calls with seed 5 gave different averages "
           f"({_num(first[0])} and {_num(first[1])}): draw every random number from "
           "rng = np.random.default_rng(seed), not from np.random or the random module")
    # another seed can tie with seed 5 by chance (returns take few values), two almost never
    expect(not first[0] == first[2] == first[3], f"seeds 5, 6 and 7 gave the same average "
           f"{_num(first[0])} over 30 episodes: create the generator from the seed you are "
           "given")


@EXERCISE.check("02.average_return", points=1)
def sampled_returns_of_a_random_mdp(average_return):
    """a random MDP whose rewards depend on the state and the action, gamma = 0.8"""
    mdp, pi = random_mdp(30)
    start = int(np.flatnonzero(~mdp.terminal)[-1])
    _check_average(average_return, mdp, pi, 0.8, start, 1500, 3,
                   "a random MDP with rewards R[s, a] (the reward of the state you act in)")


@EXERCISE.check("02.average_return", points=2, hidden=True)
def sampled_returns_of_random_mdps(average_return):
    """random MDPs with terminal states and stochastic policies, other starts and seeds"""
    mdp, pi = random_mdp(31)
    start = int(np.flatnonzero(~mdp.terminal)[0])
    _check_average(average_return, mdp, pi, 0.8, start, 1500, 7, "a random MDP")
    grid = sutton_barto_4x4().to_mdp()
    pi = np.tile([0.1, 0.4, 0.4, 0.1], (16, 1))  # mostly down and right
    _check_average(average_return, grid, pi, 1.0, 4, 1000, 8,
                   "S&B's 4x4 world, a policy that mostly goes down and right")
