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
from rlcourse_machinery.grading.checks._common import (expect_close_first, expect_stopped_by_theta,
                                            number)
from rlcourse_machinery.grading.core import Exercise, expect
from rlcourse.mdp import TabularMDP

EXERCISE = Exercise("02_mdps_and_bellman", "MDPs and Bellman equations")

_num = number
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


def _check_terminal_values(q_from_v, seed, gamma, S=7, A=3, n_terminal=2):
    mdp, _ = random_mdp(seed, S=S, A=A, n_terminal=n_terminal)
    V = np.random.default_rng(seed).normal(size=mdp.n_states) * 10
    Q = _q(q_from_v, mdp, V, gamma)
    live = ~mdp.terminal
    expected = dp.q_from_v(mdp, V, gamma)
    kept = mdp.R + gamma * (mdp.P @ V)
    hint = ("V at terminal next states counts as 0" if np.allclose(Q[live], kept[live])
            else "q = R + gamma * (P @ V), V zero at terminal states")
    _close(Q[live], expected[live],
           f"q of a random MDP (gamma {_num(gamma)}) whose terminal states "
           f"{np.flatnonzero(mdp.terminal).tolist()} hold nonzero V ({hint})", atol=1e-9,
           index_name="live (s, a) number")


@EXERCISE.check("02.q_from_v", points=1)
def q_ignores_values_stored_at_terminal_states(q_from_v):
    """terminal states count as value 0 even when V holds something else there"""
    _check_terminal_values(q_from_v, 5, 0.8)


@EXERCISE.check("02.q_from_v", points=2, hidden=True)
def q_on_other_mdps(q_from_v):
    """other random MDPs and discounts; one state, one action, gamma 0 and 1"""
    _check_terminal_values(q_from_v, 6, 0.95)
    _check_terminal_values(q_from_v, 7, 0.3)
    _check_terminal_values(q_from_v, 8, 0.0, S=1, A=1, n_terminal=0)   # one state, gamma 0
    _check_terminal_values(q_from_v, 9, 1.0, S=3, A=1, n_terminal=1)   # one action, gamma 1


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


def _sweeps(mdp, pi, gamma, theta, in_place, order=None):
    """Every sweep's values from V = 0 until the largest change is below theta (S&B 4.1):
    synchronous, or in place state by state (in `order`)."""
    S = mdp.n_states
    live = ~mdp.terminal
    order = range(S) if order is None else order
    V, path, changes = np.zeros(S), [], []
    while len(path) < 100_000:
        if in_place:
            old = V.copy()
            for s in order:
                if live[s]:
                    V[s] = pi[s] @ (mdp.R[s] + gamma * (mdp.P[s] @ np.where(live, V, 0.0)))
        else:
            old = V
            V = np.where(live, (pi * (mdp.R + gamma * (mdp.P @ np.where(live, V, 0.0)))).sum(1),
                         0.0)
        path.append(V.copy())
        changes.append(float(np.max(np.abs(V - old))))
        if changes[-1] < theta:
            return path, changes
    return path, changes


def _check_path(iterative_policy_evaluation, mdp, pi, gamma, theta, what):
    """The values are those of the first sweep whose largest change is below theta, for the
    synchronous backup or S&B's in-place sweep (either order)."""
    V = _ipe(iterative_policy_evaluation, mdp, pi, gamma, theta)
    S = mdp.n_states
    paths = {"synchronous": _sweeps(mdp, pi, gamma, theta, False),
             "in place": _sweeps(mdp, pi, gamma, theta, True),
             "in place, last state first": _sweeps(mdp, pi, gamma, theta, True,
                                                   range(S - 1, -1, -1))}
    if any(np.allclose(V, path[-1], rtol=0, atol=1e-9) for path, _ in paths.values()):
        return
    path, changes = paths["synchronous"]
    for kind, (path, changes) in paths.items():
        hit = [k for k, values in enumerate(path) if np.allclose(V, values, rtol=0, atol=1e-9)]
        if hit:
            k, K = hit[0] + 1, len(path)
            if k < K - 1:
                hint = (f"the largest change of sweep {k} was {_num(changes[k - 1])}, not below "
                        "theta: compare the LARGEST change over all states of a sweep")
            elif k == K - 1:
                hint = (f"sweep {k} still changed a value by {_num(changes[k - 1])}: stop on "
                        "the largest change, and return the values after the last sweep")
            else:
                hint = (f"sweep {K}'s largest change was {_num(changes[K - 1])}, below theta "
                        "already: stop there")
            expect(False, f"{what}: your values are those of sweep {k} ({kind}), but the "
                   f"first sweep whose largest change is below theta is sweep {K}; {hint}")
    s = int(np.argmax(np.abs(V - path[-1])))
    expect(False, f"{what}: your values are on no path of sweeps from V = 0 (synchronous or "
           f"in place): after the {len(path)} sweeps to the stop V({s}) = {_num(path[-1][s])}, "
           f"yours is {_num(V[s])}; start from V = 0, back up only non-terminal states with "
           "sum_a pi q, and stop at the first sweep whose largest change is below theta")


@EXERCISE.check("02.iterative_policy_evaluation", points=1)
def stops_according_to_theta(iterative_policy_evaluation):
    """a coarse theta stops early, at the first sweep whose largest change is below theta"""
    mdp, pi = two_state()
    _check_theta(iterative_policy_evaluation, mdp, pi, 0.9, 1.0)
    mdp, pi = random_mdp(116, S=6, A=2, n_terminal=1)  # no sweep's change within 0.04 of theta
    _check_path(iterative_policy_evaluation, mdp, pi, 0.9, 0.5,
                "a random 6-state MDP, gamma = 0.9, theta = 0.5")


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
    """other random MDPs and thetas; one state, gamma 0 and 1: the sweep where it stops"""
    mdp, pi = random_mdp(13, S=5, A=4)
    V = _ipe(iterative_policy_evaluation, mdp, pi, 0.9, 1e-10)
    _close(V, dp.exact_policy_evaluation(mdp, pi, 0.9).V, "v_pi of a random 5-state MDP",
           atol=1e-6)
    mdp, pi = random_mdp(12, S=9)
    _check_theta(iterative_policy_evaluation, mdp, pi, 0.95, 0.05)
    for seed, S, gamma, theta in ((15, 1, 0.5, 0.01), (16, 8, 1.0, 0.3), (17, 5, 0.0, 0.1),
                                  (18, 10, 0.8, 0.2)):
        mdp, pi = random_mdp(seed, S=S, A=1 + seed % 3, n_terminal=1 if S > 1 else 0)
        if gamma == 1.0:  # every state must reach a terminal one: make it likely
            mdp.P[:] = 0.7 * mdp.P + 0.3 * np.eye(S)[np.flatnonzero(mdp.terminal)[0]]
        _check_path(iterative_policy_evaluation, mdp, pi, gamma, theta,
                    f"hidden: a random {S}-state MDP, gamma = {_num(gamma)}, theta = "
                    f"{_num(theta)} (the stopping sweep)")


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
           f"{what} (hint: P_pi = sum_a pi P, r_pi = sum_a pi R, both with the rows of "
           "terminal states zeroed)", atol=1e-8)


@EXERCISE.check("02.solve_bellman", points=1)
def solves_with_terminal_states(solve_bellman):
    """a random MDP with terminal states (their values are 0) and a stochastic policy"""
    mdp, pi = random_mdp(23, S=9)
    _check_solve(solve_bellman, mdp, pi, 0.95, "v_pi of a random 9-state MDP with terminal "
                 f"states {np.flatnonzero(mdp.terminal).tolist()}")


@EXERCISE.check("02.solve_bellman", points=2, hidden=True)
def solves_other_mdps(solve_bellman):
    """S&B's 4x4 world with gamma = 1, another random MDP, one state with gamma 0"""
    grid = sutton_barto_4x4().to_mdp()
    _check_solve(solve_bellman, grid, np.full((16, 4), 0.25), 1.0,
                 "v_pi of the random policy on S&B's 4x4 world")
    mdp, pi = random_mdp(24, S=6, A=4)
    _check_solve(solve_bellman, mdp, pi, 0.5, "v_pi of a random 6-state MDP")
    mdp, pi = random_mdp(25, S=1, A=2, n_terminal=0)
    _check_solve(solve_bellman, mdp, pi, 0.0, "hidden: v_pi of a 1-state MDP with gamma = 0 "
                 "(r_pi itself)")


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
    if abs(got - v[start]) <= tolerance + 1e-9:
        return
    hint = ("G = R_1 + gamma R_2 + ..., actions from pi[s], next states from P[s, a], until "
            "a terminal state")
    if abs(got - episodes * v[start]) <= episodes * tolerance:
        hint = "that is near episodes times v_pi: average the returns, do not sum them"
    elif gamma < 1 and abs(got - gamma * v[start]) <= tolerance:
        hint = "that is near gamma v_pi: the first reward is not discounted"
    elif gamma < 1:
        try:
            undiscounted = dp.exact_policy_evaluation(mdp, pi, 1.0).V[start]
        except np.linalg.LinAlgError:
            undiscounted = np.nan
        if abs(got - undiscounted) <= 3 * tolerance:
            hint = f"that is near the undiscounted {_num(undiscounted)}: discount by gamma"
    expect(False, f"{what}: the average of {episodes} returns from state {start} should be "
           f"v_pi({start}) = {_num(v[start])} give or take {_num(tolerance)} (4.5 standard "
           f"errors), yours is {_num(got)}; {hint}")


def _chain(stay):
    """State 0 stays with probability `stay` (reward 0), else moves to state 1, which pays 1
    and ends the episode in the terminal state 2: every return is exactly 1 (gamma = 1),
    and the episodes last 1 + 1 / (1 - stay) steps on average."""
    P = np.zeros((3, 1, 3))
    P[0, 0] = [stay, 1 - stay, 0.0]
    P[1, 0, 2] = P[2, 0, 2] = 1.0
    return TabularMDP(P, [[0.0], [1.0], [0.0]], [False, False, True]), np.ones((3, 1))


def _check_episode_ends(average_return, stay, episodes, seed, what):
    mdp, pi = _chain(stay)
    got = _average(average_return, mdp, pi, 1.0, 0, episodes, seed)
    length = 1 + 1 / (1 - stay)
    expect(abs(got - 1.0) < 1e-9, f"{what}: every episode from state 0 returns exactly 1 (the "
           f"reward of state 1, gamma = 1), but your average is {_num(got)}"
           + (f": episodes here last {_num(length)} steps on average, some many more; do "
              "not cut them off, run each until it enters a terminal state"
              if got < 1 else ": count the reward of each step once"))


@EXERCISE.check("02.average_return", points=1)
def sampled_returns_match_figure_4_1(average_return):
    """S&B's 4x4 world, random policy, gamma = 1: from state 1 they average -14; terminal: 0"""
    grid = sutton_barto_4x4().to_mdp()
    _check_average(average_return, grid, np.full((16, 4), 0.25), 1.0, 1, 1000, 0,
                   "S&B's 4x4 world, random policy, gamma = 1")
    mdp, pi = random_mdp(33)  # its terminal states have rewards and transitions: never used
    end = int(np.flatnonzero(mdp.terminal)[0])
    got = _average(average_return, mdp, pi, 0.9, end, 20, 0)
    expect(got == 0.0, f"a random MDP: state {end} is terminal, so an episode from it has no "
           f"step and returns 0 (v_pi({end}) = 0), but your average is {_num(got)}: test for a "
           "terminal state before every step, the first included")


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
    """a random MDP whose rewards depend on the state and the action; episodes of any length"""
    mdp, pi = random_mdp(30)
    start = int(np.flatnonzero(~mdp.terminal)[-1])
    _check_average(average_return, mdp, pi, 0.8, start, 1500, 3,
                   "a random MDP with rewards R[s, a] (the reward of the state you act in)")
    _check_episode_ends(average_return, 1 - 1 / 120, 20, 4, "a chain whose episodes last "
                        "121 steps on average")


@EXERCISE.check("02.average_return", points=2, hidden=True)
def sampled_returns_of_random_mdps(average_return):
    """random MDPs, other starts and seeds, one action, gamma 0, very long episodes"""
    mdp, pi = random_mdp(31)
    start = int(np.flatnonzero(~mdp.terminal)[0])
    _check_average(average_return, mdp, pi, 0.8, start, 1500, 7, "a random MDP")
    grid = sutton_barto_4x4().to_mdp()
    pi = np.tile([0.1, 0.4, 0.4, 0.1], (16, 1))  # mostly down and right
    _check_average(average_return, grid, pi, 1.0, 4, 1000, 8,
                   "S&B's 4x4 world, a policy that mostly goes down and right")
    _check_episode_ends(average_return, 1 - 1 / 300, 8, 9, "hidden: a chain whose episodes "
                        "last 301 steps on average (no cut-off)")
    mdp, pi = random_mdp(32, S=4, A=1, n_terminal=1)  # one action
    start = int(np.flatnonzero(~mdp.terminal)[0])
    _check_average(average_return, mdp, pi, 0.0, start, 200, 10, "hidden: a random MDP with "
                   "one action and gamma = 0 (the return is the first reward)")
