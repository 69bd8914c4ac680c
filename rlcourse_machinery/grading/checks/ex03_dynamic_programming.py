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

References are computed here with `rlcourse.dp` on the same arrays. Besides the book's
examples the checks generate small MDPs from fixed seeds (`small_mdp`: one state, one
action, ties, gamma 0 and 1), compare value iteration's V with the sweep at which it must
stop (`_check_sweeps`, with a hand-built MDP whose greedy choice flips at the stop), and
check every step of policy iteration against the tie rule of S&B Exercise 4.4
(`_check_improvements`, `near_tie_mdp`).
"""

import functools

import numpy as np

from rlcourse import dp
from rlcourse.envs import car_rental
from rlcourse.envs.gridworld import goal_3x3, sutton_barto_4x4
from rlcourse_machinery.grading.checks._common import (expect_close_first, expect_stopped_by_theta,
                                            number)
from rlcourse_machinery.grading.core import CheckFailed, Exercise, expect
from rlcourse.mdp import TabularMDP

EXERCISE = Exercise("03_dynamic_programming", "Dynamic programming")

_num = number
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


def small_mdp(seed, S, A, ties=False, n_terminal=1, invalid=True):
    """A small random MDP of S states and A actions for the generated cases: with `ties`
    deterministic moves and whole-number rewards (many equally good actions); a state with
    one action when A = 1; no terminal state when S = 1 (it loops on itself)."""
    rng = np.random.default_rng(seed)
    if ties:
        P = np.zeros((S, A, S))
        P[np.arange(S)[:, None], np.arange(A)[None, :], rng.integers(0, S, (S, A))] = 1.0
        R = rng.integers(-2, 2, (S, A)).astype(float)
    else:
        P = rng.random((S, A, S)) ** 8 + 1e-3
        P /= P.sum(axis=2, keepdims=True)
        R = rng.normal(size=(S, A)).round(2)
    terminal = np.zeros(S, dtype=bool)
    if S > 1 and n_terminal:
        terminal[rng.choice(S, min(n_terminal, S - 1), replace=False)] = True
    valid = rng.random((S, A)) < (0.7 if invalid else 1.0)
    valid[np.arange(S), rng.integers(0, A, S)] = True
    R[~valid] = 50.0
    return TabularMDP(P, R, terminal, valid)


def _describe(mdp, gamma):
    S, A = mdp.n_states, mdp.n_actions
    terminal = np.flatnonzero(mdp.terminal).tolist()
    return (f"a random MDP ({S} state{'s' * (S > 1)}, {A} action{'s' * (A > 1)}"
            f"{', terminal ' + str(terminal) if terminal else ''}, gamma {_num(gamma)})")


# the generated cases (seed, S, A, ties, gamma): one state, one action, ties, gamma 0 and 1
IMPROVEMENT_CASES = [(301, 1, 3, False, 0.9), (302, 6, 3, False, 0.0), (303, 4, 1, False, 1.0),
                     (304, 5, 3, True, 0.5), (305, 6, 4, False, 0.9), (306, 4, 3, False, 1.0)]
HIDDEN_IMPROVEMENT_CASES = [(311, 7, 2, False, 0.3), (312, 7, 3, True, 0.9),
                            (313, 5, 5, False, 0.99), (314, 1, 1, False, 0.5)]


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
    mdp = arrays(goal_3x3().to_mdp())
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
           f"one backup, random 8-state MDP, V nonzero at its terminal states {terminal}, "
           "invalid actions paying 50 (max over valid actions only; terminal states count 0)")


@EXERCISE.check("03.bellman_optimality_backup", points=1)
def skips_invalid_actions_and_terminal_states(bellman_optimality_backup):
    """invalid actions are never maximised over; terminal states count as 0"""
    _check_backup(bellman_optimality_backup, 3, 0.9)


@EXERCISE.check("03.bellman_optimality_backup", points=2, hidden=True)
def backup_on_other_random_mdps(bellman_optimality_backup):
    """other random MDPs: 1 state, 1 action, ties, gamma 0 and 1, terminal states"""
    _check_backup(bellman_optimality_backup, 31, 0.8)
    _check_backup(bellman_optimality_backup, 32, 1.0)
    for seed, S, A, ties, gamma in HIDDEN_IMPROVEMENT_CASES + IMPROVEMENT_CASES[:3]:
        mdp = small_mdp(seed, S, A, ties)
        V = np.random.default_rng(seed).normal(size=S).round(2) * 4
        got = _vector(bellman_optimality_backup(arrays(mdp), V.copy(), gamma), S, "the backup")
        _close(got, dp.bellman_optimality_backup(mdp, V, gamma),
               f"one backup on {_describe(mdp, gamma)}, V = {_list(V)}")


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


def _improvement_hint(mdp, policy, V, gamma):
    """What the student's (non-greedy) policy is greedy for instead, if we can tell."""
    live = np.flatnonzero(~mdp.terminal)

    def greedy_for(Q):
        Q = np.where(mdp.valid, Q, -np.inf)[live]
        chosen = Q[np.arange(len(live)), np.clip(policy[live], 0, mdp.n_actions - 1)]
        return bool(np.all(chosen >= Q.max(axis=1) - 1e-9))

    Vz = np.where(mdp.terminal, 0.0, V)
    if gamma != 1 and greedy_for(mdp.R + (mdp.P @ Vz)):
        return " Your choices are greedy for gamma = 1: multiply the next values by gamma."
    if gamma != 0 and greedy_for(mdp.R):
        return " Your choices are greedy for the reward alone: add gamma * sum_s' P V(s')."
    if greedy_for(mdp.R + gamma * (mdp.P @ V)):
        return " Your choices use V stored at terminal next states: count those as 0."
    return ""


@EXERCISE.check("03.policy_improvement", points=1)
def greedy_on_small_random_mdps(policy_improvement):
    """random MDPs of 1 to 6 states, 1 to 4 actions, ties, gamma 0, 0.5, 0.9 and 1"""
    for seed, S, A, ties, gamma in IMPROVEMENT_CASES:
        mdp = small_mdp(seed, S, A, ties)
        V = np.random.default_rng(seed).normal(size=S).round(1) * 10
        policy = _policy(policy_improvement(arrays(mdp), V.copy(), gamma), mdp,
                         f"policy improvement on {_describe(mdp, gamma)}")
        try:
            _check_greedy(mdp, policy, V, gamma, f"{_describe(mdp, gamma)}, V = {_list(V)}")
        except CheckFailed as failure:
            raise CheckFailed(str(failure) + _improvement_hint(mdp, policy, V, gamma)) from None


@EXERCISE.check("03.policy_improvement", points=1, hidden=True)
def greedy_on_other_mdps(policy_improvement):
    """other random MDPs (2-7 states, gamma 0 to 0.99), and Jack's car rental under 'never move'"""
    for seed, S, A, ties, gamma in HIDDEN_IMPROVEMENT_CASES:
        mdp = small_mdp(seed, S, A, ties)
        V = np.random.default_rng(seed).normal(size=S).round(1) * 10
        _check_greedy(mdp, policy_improvement(arrays(mdp), V.copy(), gamma), V, gamma,
                      f"policy improvement on {_describe(mdp, gamma)}")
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


def _sweeps(mdp, gamma, theta, in_place=False, limit=10_000):
    """V_0 = 0, V_1, ... up to the first sweep whose largest change is below theta, and the
    largest change of each sweep (synchronous, or in place state by state: S&B's box)."""
    V, path, deltas = np.zeros(mdp.n_states), [np.zeros(mdp.n_states)], []
    for _ in range(limit):
        if in_place:
            new = V.copy()
            for s in np.flatnonzero(~mdp.terminal):
                new[s] = dp.q_from_v(mdp, new, gamma)[s].max()
        else:
            new = dp.bellman_optimality_backup(mdp, V, gamma)
        deltas.append(float(np.max(np.abs(new - V))))
        path.append(new)
        V = new
        if deltas[-1] < theta:
            break
    return path, deltas


def _coarse_theta(deltas, theta):
    """`theta`, moved away from every sweep's largest change (no stop decided by rounding)."""
    while any(abs(d - theta) < 1e-6 * (1 + theta) for d in deltas):
        theta *= 1.07
    return theta


def take_or_wait():
    """State 0: take 1 and end (action 0), or move to state 1 (action 1), which pays 0.12 a
    step for ever. With gamma 0.9 waiting is worth 0.9 * 1.2 = 1.08, but value iteration
    sees it pass 1 only at sweep 26: with theta 0.01 the greedy choice flips at the stop."""
    P = np.zeros((3, 2, 3))
    P[0, 0, 2] = P[0, 1, 1] = P[1, :, 1] = P[2, :, 2] = 1.0
    R = np.array([[1.0, 0.0], [0.12, 0.12], [0.0, 0.0]])
    valid = np.array([[True, True], [True, False], [True, True]])
    return TabularMDP(P, R, np.array([False, False, True]), valid)


# (seed, S, A, gamma, theta): coarse thetas, where stopping one sweep early or late shows
STOP_CASES = [(321, 5, 3, 0.9, 0.4), (322, 3, 2, 0.5, 0.05), (323, 6, 4, 0.95, 1.0),
              (324, 1, 2, 0.8, 0.3)]
HIDDEN_STOP_CASES = [(331, 7, 3, 0.9, 0.2), (332, 4, 4, 0.7, 0.02), (333, 2, 1, 0.99, 0.5)]


def _check_sweeps(value_iteration, seed, S, A, gamma, theta, mdp=None, what=None):
    mdp = small_mdp(seed, S, A) if mdp is None else mdp
    theta = _coarse_theta(_sweeps(mdp, gamma, theta)[1], theta)
    path, deltas = _sweeps(mdp, gamma, theta)
    what = f"{what or _describe(mdp, gamma)}, theta {_num(theta)}"
    V, policy = _run_value_iteration(value_iteration, mdp, gamma, theta)
    in_place = _sweeps(mdp, gamma, theta, in_place=True)[0][-1]
    if not (np.allclose(V, path[-1], atol=1e-9, rtol=1e-9)
            or np.allclose(V, in_place, atol=1e-9, rtol=1e-9)):
        stop = len(deltas)
        changes = ("..., " if stop > 3 else "") + ", ".join(_num(round(d, 4)) for d in deltas[-3:])
        match = [k for k, Vk in enumerate(path) if np.allclose(V, Vk, atol=1e-9, rtol=1e-9)]
        more = dp.value_iteration(mdp, gamma, theta=theta / 1e4, keep_history=True).history
        later = [k for k, Vk in enumerate(more) if k > stop and np.allclose(V, Vk, atol=1e-9)]
        if match and match[0] == stop - 1:
            hint = ("your V is V_%d, from before the last sweep: return the new V" % (stop - 1))
        elif match:
            hint = (f"your V is V_{match[0]}: too early; stop when the LARGEST change over "
                    "all states, max |V_new - V|, is below theta")
        elif later:
            hint = (f"your V is V_{later[0]}: too late; stop at the first sweep whose "
                    "largest change is below theta itself")
        else:
            hint = ("your V is none of V_0, V_1, ...: start from V = 0 and back up every "
                    "state in each sweep")
        expect(False, f"{what}: the sweeps' largest changes from V = 0 are {changes}: stop "
               f"after sweep {stop}; {hint}")
    try:
        _check_greedy(mdp, policy, V, gamma, f"{what}: the policy")
    except CheckFailed as failure:
        previous = path[-2] if len(path) > 1 else path[-1]
        live = ~mdp.terminal
        chosen = np.asarray(policy)
        q_old = dp.q_from_v(mdp, previous, gamma)
        if np.all(q_old[live, chosen[live]] >= q_old[live].max(axis=1) - 1e-9):
            raise CheckFailed(f"{what}: your policy is greedy for the V before the last sweep, "
                              "not for the V you return: compute the greedy policy after the "
                              "loop, from the final V") from None
        raise


@EXERCISE.check("03.value_iteration", points=2)
def stops_according_to_theta(value_iteration):
    """coarse thetas on small random MDPs: V of the first sweep whose largest change < theta"""
    _check_stops(value_iteration, 8, 0.9, 0.5)
    _check_sweeps(value_iteration, None, 3, 2, 0.9, 0.01, take_or_wait(), "state 0: take 1 "
                  "and end, or go to state 1, which pays 0.12 a step; gamma 0.9")
    for case in STOP_CASES:
        _check_sweeps(value_iteration, *case)


@EXERCISE.check("03.value_iteration", points=1, hidden=True)
def solves_other_mdps(value_iteration):
    """other random MDPs and thetas (1 action, gamma 0.99), and the sheet's 3x3 world"""
    mdp = random_mdp(9)
    V, policy = _run_value_iteration(value_iteration, mdp, 0.95, 1e-10)
    _close(V, dp.value_iteration(mdp, 0.95, theta=1e-12).V, "v* of a random MDP", atol=1e-6)
    _check_greedy(mdp, policy, V, 0.95, "value iteration's policy")
    _check_stops(value_iteration, 10, 0.8, 0.3)
    for case in HIDDEN_STOP_CASES:
        _check_sweeps(value_iteration, *case)
    grid = goal_3x3().to_mdp()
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


TIE, BETTER = 1e-10, 1e-7  # q-gaps judged: a tie (keep the action), clearly better (change)


def _check_improvements(policies, mdp, gamma, what=""):
    """Each pi_k+1 is greedy for v of pi_k, keeps pi_k's action wherever it is within 1e-9
    of the best (S&B Exercise 4.4), and differs from pi_k (the stable policy once)."""
    where = f"{what}: " if what else ""
    live = ~mdp.terminal
    for k in range(len(policies) - 1):
        old, new = policies[k], policies[k + 1]
        expect(not np.array_equal(old, new), f"{where}pi_{k + 1} equals pi_{k}: the list "
               "should hold each policy once, ending with the stable one (do not append "
               "the stable policy a second time)")
        value = dp.exact_policy_evaluation(mdp, old, gamma).V
        Q = dp.q_from_v(mdp, value, gamma)
        states = np.arange(mdp.n_states)
        gap = Q.max(axis=1) - Q[states, old]
        switched = np.flatnonzero(live & (gap <= TIE) & (new != old))
        if switched.size:
            s = int(switched[0])
            tied = "as good as" if gap[s] <= 0 else f"within {gap[s]:.0e} of"
            expect(False, f"{where}in state {s} pi_{k}'s action {int(old[s])} is {tied} the "
                   f"best, yet pi_{k + 1} switches to {int(new[s])}: keep "
                   "the current action where its q is within 1e-9 of the best (S&B Ex. 4.4)")
        _check_greedy(mdp, new, value, gamma,
                      f"{where}pi_{k + 1} should be greedy with respect to v of pi_{k}")
    final = policies[-1]
    value = dp.exact_policy_evaluation(mdp, final, gamma).V
    Q = dp.q_from_v(mdp, value, gamma)
    gap = Q.max(axis=1) - Q[np.arange(mdp.n_states), final]
    better = np.flatnonzero(live & (gap > BETTER))
    if better.size:
        s = int(better[0])
        expect(False, f"{where}your last policy pi_{len(policies) - 1} is not stable: in state "
               f"{s} action {int(np.argmax(Q[s]))} is better than its {int(final[s])} by "
               f"{_num(gap[s])}; stop only when no action beats the current one by more "
               "than 1e-9")


def near_tie_mdp(seed, S=6):
    """Actions 0, 1 of a random MDP, and their copies: action 2 = action 0 with 1e-12 more
    reward (a tie, within 1e-9: keep), action 3 = action 1 with 1e-4 more (better: switch)."""
    base = small_mdp(seed, S, 2, invalid=False)
    P = np.concatenate([base.P, base.P], axis=1)
    R = np.concatenate([base.R, base.R + [1e-12, 1e-4]], axis=1)
    return TabularMDP(P, R, base.terminal, np.ones((S, 4), dtype=bool))


def _check_solution(policies, V, mdp, gamma, what, optimal=None):
    final = policies[-1]
    value = dp.exact_policy_evaluation(mdp, final, gamma).V
    _close(V, value, f"{what}: V should be the value of your last policy (solve "
           "(I - gamma P_pi) v = r_pi, terminal rows zero)", atol=1e-6)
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


def _check_near_ties(policy_iteration, seed, gamma, S=6):
    mdp = near_tie_mdp(seed, S)
    start = np.random.default_rng(seed).integers(0, 2, S)  # actions 0 and 1: ties ahead
    what = (f"{S}-state MDP, gamma {_num(gamma)}, action 2 = 0 + 1e-12 reward, 3 = 1 + 1e-4, "
            f"pi_0 = {''.join(map(str, start))}")
    policies, V = _run_policy_iteration(policy_iteration, mdp, gamma, start)
    _check_improvements(policies, mdp, gamma, what)
    _check_solution(policies, V, mdp, gamma, what)


@EXERCISE.check("03.policy_iteration", points=1)
def keeps_the_current_action_on_ties(policy_iteration):
    """S&B Exercise 4.4: an action within 1e-9 of the best is kept; one 1e-4 better is taken"""
    for seed, gamma in ((341, 0.9), (342, 0.5)):
        _check_near_ties(policy_iteration, seed, gamma, S=8)


@EXERCISE.check("03.policy_iteration", points=1, hidden=True)
def solves_other_mdps_by_policy_iteration(policy_iteration):
    """other random MDPs (1 state, 1 action, ties, near ties) and discounts, the 3x3 world"""
    _check_near_ties(policy_iteration, 343, 0.95, S=8)
    for seed, S, A, ties, gamma in ((351, 1, 3, False, 0.9), (352, 5, 1, False, 0.8),
                                    (353, 6, 3, True, 0.5)):
        mdp = small_mdp(seed, S, A, ties)
        start = np.argmax(mdp.valid, axis=1)
        what = _describe(mdp, gamma)
        policies, V = _run_policy_iteration(policy_iteration, mdp, gamma, start)
        _check_improvements(policies, mdp, gamma, what)
        _check_solution(policies, V, mdp, gamma, what)
    for seed, gamma in ((41, 0.95), (42, 0.7)):
        mdp = random_mdp(seed, S=10)
        start = mdp.valid.shape[1] - 1 - np.argmax(mdp.valid[:, ::-1], axis=1)
        policies, V = _run_policy_iteration(policy_iteration, mdp, gamma, start)
        _check_improvements(policies, mdp, gamma)
        _check_solution(policies, V, mdp, gamma, "a random MDP")
    grid = goal_3x3().to_mdp()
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
