"""Wrong and right answers to exercise 03 (dynamic programming); see tests/mutants/__init__.py."""

import numpy as np

from rlcourse.envs import car_rental


# --- bellman_optimality_backup -------------------------------------------------------------------

def _q(mdp, V, gamma, zero_terminal_next=True):
    V = np.asarray(V, dtype=float)
    if zero_terminal_next:
        V = np.where(mdp["terminal"], 0.0, V)
    return mdp["R"] + gamma * (mdp["P"] @ V)


def backup_right(mdp, V, gamma):  # a loop over states and valid actions
    S, A = mdp["R"].shape
    new = np.zeros(S)
    for s in range(S):
        if mdp["terminal"][s]:
            continue
        new[s] = max(mdp["R"][s, a] + gamma * sum(mdp["P"][s, a, t] * (0.0 if mdp["terminal"][t]
                                                                    else V[t]) for t in range(S))
                     for a in range(A) if mdp["valid"][s, a])
    return new


def backup_all_actions(mdp, V, gamma):
    return np.where(mdp["terminal"], 0.0, _q(mdp, V, gamma).max(axis=1))


def backup_terminal_next_values(mdp, V, gamma):
    Q = np.where(mdp["valid"], _q(mdp, V, gamma, zero_terminal_next=False), -np.inf)
    return np.where(mdp["terminal"], 0.0, Q.max(axis=1))


def backup_terminal_states(mdp, V, gamma):
    Q = np.where(mdp["valid"], _q(mdp, V, gamma), -np.inf)
    return Q.max(axis=1)


def backup_mean_not_max(mdp, V, gamma):
    Q = np.where(mdp["valid"], _q(mdp, V, gamma), np.nan)
    return np.where(mdp["terminal"], 0.0, np.nanmean(Q, axis=1))


def backup_wrong_axis(mdp, V, gamma):  # sums P over the current state, not the next one
    V = np.where(mdp["terminal"], 0.0, V)
    Q = np.where(mdp["valid"], mdp["R"] + gamma * (mdp["P"].transpose(2, 1, 0) @ V), -np.inf)
    return np.where(mdp["terminal"], 0.0, Q.max(axis=1))


def backup_no_discount(mdp, V, gamma):
    return backup_right(mdp, V, 1.0)


def backup_in_place(mdp, V, gamma):
    V = np.asarray(V)
    V[:] = np.where(mdp["terminal"], 0.0, V)  # changes the caller's array
    Q = np.where(mdp["valid"], mdp["R"] + gamma * (mdp["P"] @ V), -np.inf)
    V[:] = np.where(mdp["terminal"], 0.0, Q.max(axis=1))
    return V


# --- policy_improvement ------------------------------------------------------------------------

def improve_right(mdp, V, gamma):  # einsum, and a large negative number for invalid actions
    V = np.where(mdp["terminal"], 0.0, V)
    Q = mdp["R"] + gamma * np.einsum("sat,t->sa", mdp["P"], V)
    Q[~mdp["valid"]] = -1e300
    return np.argmax(Q, axis=1).astype(np.int32)


def improve_all_actions(mdp, V, gamma):
    return _q(mdp, V, gamma).argmax(axis=1)


def improve_argmin(mdp, V, gamma):
    return np.where(mdp["valid"], _q(mdp, V, gamma), np.inf).argmin(axis=1)


def improve_greedy_on_reward(mdp, V, gamma):
    return np.where(mdp["valid"], mdp["R"], -np.inf).argmax(axis=1)


def improve_float_policy(mdp, V, gamma):
    return np.where(mdp["valid"], _q(mdp, V, gamma), -np.inf).argmax(axis=1).astype(float)


def improve_terminal_values_kept(mdp, V, gamma):
    Q = np.where(mdp["valid"], _q(mdp, V, gamma, zero_terminal_next=False), -np.inf)
    return Q.argmax(axis=1)


def improve_returns_q(mdp, V, gamma):
    return np.where(mdp["valid"], _q(mdp, V, gamma), -np.inf)


# --- value_iteration ---------------------------------------------------------------------------

def _greedy(mdp, V, gamma):
    return np.where(mdp["valid"], _q(mdp, V, gamma), -np.inf).argmax(axis=1)


def _sweep(mdp, V, gamma):
    Q = np.where(mdp["valid"], _q(mdp, V, gamma), -np.inf)
    return np.where(mdp["terminal"], 0.0, Q.max(axis=1))


def vi_right(mdp, gamma, theta):  # in place, state by state (S&B's box as printed)
    S = len(mdp["terminal"])
    V = np.zeros(S)
    while True:
        delta = 0.0
        for s in np.flatnonzero(~mdp["terminal"]):
            q = mdp["R"][s] + gamma * mdp["P"][s] @ np.where(mdp["terminal"], 0.0, V)
            v = q[mdp["valid"][s]].max()
            delta = max(delta, abs(v - V[s]))
            V[s] = v
        if delta < theta:
            return V, _greedy(mdp, V, gamma)


def vi_ignores_theta(mdp, gamma, theta):
    V = np.zeros(len(mdp["terminal"]))
    for _ in range(2000):
        V = _sweep(mdp, V, gamma)
    return V, _greedy(mdp, V, gamma)


def vi_one_sweep(mdp, gamma, theta):
    V = _sweep(mdp, np.zeros(len(mdp["terminal"])), gamma)
    return V, _greedy(mdp, V, gamma)


def vi_change_without_abs(mdp, gamma, theta):
    V = np.zeros(len(mdp["terminal"]))
    while True:
        new = _sweep(mdp, V, gamma)
        if np.max(new - V) < theta:  # a value that falls is not counted as a change
            return new, _greedy(mdp, new, gamma)
        V = new


def vi_policy_of_the_previous_values(mdp, gamma, theta):
    V = np.zeros(len(mdp["terminal"]))
    while True:
        new = _sweep(mdp, V, gamma)
        if np.max(np.abs(new - V)) < theta:
            return new, _greedy(mdp, np.zeros_like(V), gamma)
        V = new


def vi_all_actions(mdp, gamma, theta):
    V = np.zeros(len(mdp["terminal"]))
    while True:
        new = np.where(mdp["terminal"], 0.0, _q(mdp, V, gamma).max(axis=1))
        if np.max(np.abs(new - V)) < theta:
            return new, _q(mdp, new, gamma).argmax(axis=1)
        V = new


def vi_returns_v_only(mdp, gamma, theta):
    return vi_right(mdp, gamma, theta)[0]


# --- policy_iteration --------------------------------------------------------------------------

def _evaluate(mdp, policy, gamma, zero_terminal=True):
    S = len(policy)
    states = np.arange(S)
    P_pi, r_pi = mdp["P"][states, policy].copy(), mdp["R"][states, policy].copy()
    if zero_terminal:
        P_pi[mdp["terminal"]] = 0.0
        r_pi[mdp["terminal"]] = 0.0
    return np.linalg.solve(np.eye(S) - gamma * P_pi, r_pi)


def _pi_loop(mdp, gamma, policy, evaluate=_evaluate, improve=_greedy, append_stable=False,
             max_rounds=100):
    policy = np.array(policy, dtype=int)
    policies = [policy.copy()]
    for _ in range(max_rounds):
        V = evaluate(mdp, policy, gamma)
        new = improve(mdp, V, gamma)
        q = _q(mdp, V, gamma)
        states = np.arange(len(policy))
        new = np.where(q[states, policy] >= q[states, new] - 1e-9, policy, new)
        if np.array_equal(new, policy):
            if append_stable:
                policies.append(new.copy())
            return policies, V
        policy = new
        policies.append(policy.copy())
    return policies, V


def pi_right(mdp, gamma, policy):  # iterative evaluation warm-started, S&B's box
    P, R, terminal, valid = mdp["P"], mdp["R"], mdp["terminal"], mdp["valid"]
    S = len(terminal)
    policy = np.asarray(policy).copy()
    policies, V = [policy.copy()], np.zeros(S)
    while True:
        P_pi, r_pi = P[np.arange(S), policy], R[np.arange(S), policy]
        while True:
            new = np.where(terminal, 0.0, r_pi + gamma * P_pi @ V)
            done = np.abs(new - V).max() < 1e-12 * (1 + np.abs(V).max())
            V = new
            if done:
                break
        stable = True
        Q = np.where(valid, R + gamma * P @ V, -np.inf)
        for s in np.flatnonzero(~terminal):
            if Q[s].max() > Q[s, policy[s]] + 1e-9:
                policy[s] = int(np.argmax(Q[s]))
                stable = False
        if stable:
            return policies, V
        policies.append(policy.copy())


def pi_all_actions(mdp, gamma, policy):
    return _pi_loop(mdp, gamma, policy, improve=lambda m, V, g: _q(m, V, g).argmax(axis=1))


def pi_terminal_rows_kept(mdp, gamma, policy):
    return _pi_loop(mdp, gamma, policy,
                    evaluate=lambda m, p, g: _evaluate(m, p, g, zero_terminal=False))


def pi_appends_the_stable_policy(mdp, gamma, policy):
    return _pi_loop(mdp, gamma, policy, append_stable=True)


def pi_stops_after_one_improvement(mdp, gamma, policy):
    return _pi_loop(mdp, gamma, policy, max_rounds=1)


def pi_one_sweep_evaluation(mdp, gamma, policy):
    def one_sweep(m, p, g):
        states = np.arange(len(p))
        V = np.zeros(len(p))
        for _ in range(3):
            V = np.where(m["terminal"], 0.0, m["R"][states, p] + g * m["P"][states, p] @ V)
        return V
    return _pi_loop(mdp, gamma, policy, evaluate=one_sweep)


def pi_value_of_the_first_policy(mdp, gamma, policy):
    policies, _ = _pi_loop(mdp, gamma, policy)
    return policies, _evaluate(mdp, policies[0], gamma)


def pi_starts_from_greedy_on_zero(mdp, gamma, policy):
    return _pi_loop(mdp, gamma, _greedy(mdp, np.zeros(len(policy)), gamma))


def pi_no_discount_in_improvement(mdp, gamma, policy):
    return _pi_loop(mdp, gamma, policy, improve=lambda m, V, g: _greedy(m, V, 1.0))


# --- location_model ----------------------------------------------------------------------------

def _location(request_rate, return_rate, max_cars, drop_request_tail=False,
              drop_return_tail=False, returns_first=False, rentals_of_requests=False):
    N = max_cars + 1
    request = car_rental.poisson_pmf(request_rate, N + 30)
    returned = car_rental.poisson_pmf(return_rate, N + 30)
    T, rentals = np.zeros((N, N)), np.zeros(N)
    for n in range(N):
        for x, p_x in enumerate(request):
            if drop_request_tail and x > n:
                continue
            rented = min(x, n)
            rentals[n] += p_x * (x if rentals_of_requests else rented)
            for y, p_y in enumerate(returned):
                if drop_return_tail and n - rented + y > max_cars:
                    continue
                if returns_first:
                    end = max(min(max_cars, n + y) - x, 0)
                else:
                    end = min(max_cars, n - rented + y)
                T[n, end] += p_x * p_y
    return T, rentals


def location_right(request_rate, return_rate, max_cars):  # sums over 50 more outcomes
    return _location(request_rate, return_rate, max_cars)


def location_drops_request_tail(request_rate, return_rate, max_cars):
    return _location(request_rate, return_rate, max_cars, drop_request_tail=True)


def location_drops_return_tail(request_rate, return_rate, max_cars):
    return _location(request_rate, return_rate, max_cars, drop_return_tail=True)


def location_returns_before_rentals(request_rate, return_rate, max_cars):
    return _location(request_rate, return_rate, max_cars, returns_first=True)


def location_counts_requests_as_rentals(request_rate, return_rate, max_cars):
    return _location(request_rate, return_rate, max_cars, rentals_of_requests=True)


def location_swapped_rates(request_rate, return_rate, max_cars):
    return _location(return_rate, request_rate, max_cars)


def location_off_by_one_size(request_rate, return_rate, max_cars):
    T, rentals = _location(request_rate, return_rate, max_cars - 1)
    return T, rentals


def location_transposed(request_rate, return_rate, max_cars):
    T, rentals = _location(request_rate, return_rate, max_cars)
    return T.T, rentals



# --- more first attempts, written from the exercise text alone ---------------------------------

def backup_keeps_terminal_values(mdp, V, gamma):  # "never backed up": leaves V(s) there as given
    V = np.asarray(V, dtype=float)
    Q = np.where(mdp["valid"], _q(mdp, V, gamma), -np.inf)
    return np.where(mdp["terminal"], V, Q.max(axis=1))


def backup_gamma_outside(mdp, V, gamma):  # gamma * (R + P V): the reward is discounted too
    V = np.where(mdp["terminal"], 0.0, np.asarray(V, dtype=float))
    Q = np.where(mdp["valid"], gamma * (mdp["R"] + mdp["P"] @ V), -np.inf)
    return np.where(mdp["terminal"], 0.0, Q.max(axis=1))


def backup_invalid_as_zero(mdp, V, gamma):  # 0 instead of -inf for invalid actions
    Q = np.where(mdp["valid"], _q(mdp, V, gamma), 0.0)
    return np.where(mdp["terminal"], 0.0, Q.max(axis=1))


def backup_gauss_seidel(mdp, V, gamma):  # a copy updated state by state: later states see new values
    new = np.where(mdp["terminal"], 0.0, np.asarray(V, dtype=float)).copy()
    for s in range(len(new)):
        if mdp["terminal"][s]:
            continue
        q = mdp["R"][s] + gamma * mdp["P"][s] @ np.where(mdp["terminal"], 0.0, new)
        new[s] = q[mdp["valid"][s]].max()
    return new


def backup_argmax_not_max(mdp, V, gamma):  # returns the best action, not its value
    Q = np.where(mdp["valid"], _q(mdp, V, gamma), -np.inf)
    return np.where(mdp["terminal"], 0.0, Q.argmax(axis=1))


def improve_invalid_as_zero(mdp, V, gamma):  # 0 where the action is invalid
    return np.where(mdp["valid"], _q(mdp, V, gamma), 0.0).argmax(axis=1)


def improve_no_discount(mdp, V, gamma):
    return np.where(mdp["valid"], _q(mdp, V, 1.0), -np.inf).argmax(axis=1)


def improve_own_state_value(mdp, V, gamma):  # R(s, a) + gamma V(s): looks at s, not at s'
    V = np.where(mdp["terminal"], 0.0, np.asarray(V, dtype=float))
    return np.where(mdp["valid"], mdp["R"] + gamma * V[:, None], -np.inf).argmax(axis=1)


def improve_wrong_axis(mdp, V, gamma):  # P summed over the current state
    V = np.where(mdp["terminal"], 0.0, np.asarray(V, dtype=float))
    Q = mdp["R"] + gamma * np.einsum("sat,s->ta", mdp["P"], V)
    return np.where(mdp["valid"], Q, -np.inf).argmax(axis=1)


def improve_one_hot(mdp, V, gamma):  # a (S, A) table of 0/1 instead of one action per state
    a = np.where(mdp["valid"], _q(mdp, V, gamma), -np.inf).argmax(axis=1)
    return np.eye(mdp["R"].shape[1], dtype=int)[a]


def vi_policy_of_the_previous_sweep(mdp, gamma, theta):  # greedy for V before the last sweep
    V = np.zeros(len(mdp["terminal"]))
    while True:
        new = _sweep(mdp, V, gamma)
        if np.max(np.abs(new - V)) < theta:
            return new, _greedy(mdp, V, gamma)
        V = new


def vi_last_state_change(mdp, gamma, theta):  # stops on the change of the last state only
    V = np.zeros(len(mdp["terminal"]))
    for _ in range(100000):
        new = _sweep(mdp, V, gamma)
        if abs(new[-1] - V[-1]) < theta:
            return new, _greedy(mdp, new, gamma)
        V = new
    return V, _greedy(mdp, V, gamma)


def vi_returns_the_previous_values(mdp, gamma, theta):  # breaks before V = new
    V = np.zeros(len(mdp["terminal"]))
    while True:
        new = _sweep(mdp, V, gamma)
        if np.max(np.abs(new - V)) < theta:
            return V, _greedy(mdp, V, gamma)
        V = new


def vi_stricter_stop(mdp, gamma, theta):  # "to be safe": stops at theta (1 - gamma) / gamma
    V = np.zeros(len(mdp["terminal"]))
    tol = theta * (1 - gamma) / gamma if 0 < gamma < 1 else theta
    while True:
        new = _sweep(mdp, V, gamma)
        if np.max(np.abs(new - V)) < tol:
            return new, _greedy(mdp, new, gamma)
        V = new


def vi_sum_of_changes(mdp, gamma, theta):  # the sum of the changes, not the largest
    V = np.zeros(len(mdp["terminal"]))
    while True:
        new = _sweep(mdp, V, gamma)
        if np.sum(np.abs(new - V)) < theta:
            return new, _greedy(mdp, new, gamma)
        V = new


def vi_mean_change(mdp, gamma, theta):  # the mean change, not the largest
    V = np.zeros(len(mdp["terminal"]))
    while True:
        new = _sweep(mdp, V, gamma)
        if np.mean(np.abs(new - V)) < theta:
            return new, _greedy(mdp, new, gamma)
        V = new


def pi_no_tie_keeping(mdp, gamma, policy):  # takes the greedy action even when tied (S&B Ex. 4.4)
    policy = np.array(policy, dtype=int)
    policies = [policy.copy()]
    for _ in range(100):
        V = _evaluate(mdp, policy, gamma)
        new = _greedy(mdp, V, gamma)
        new = np.where(mdp["terminal"], policy, new)
        if np.array_equal(new, policy):
            return policies, V
        policy = new
        policies.append(policy.copy())
    return policies, V


def pi_aliased_snapshots(mdp, gamma, policy):  # appends the same array, changed in place
    policy = np.array(policy, dtype=int)
    policies = [policy]
    states = np.arange(len(policy))
    for _ in range(100):
        V = _evaluate(mdp, policy, gamma)
        q = _q(mdp, V, gamma)
        greedy = _greedy(mdp, V, gamma)
        change = (q[states, greedy] > q[states, policy] + 1e-9) & ~mdp["terminal"]
        if not change.any():
            return policies, V
        policy[change] = greedy[change]
        policies.append(policy)
    return policies, V


def pi_without_the_first_policy(mdp, gamma, policy):  # the list starts at pi_1
    policies, V = _pi_loop(mdp, gamma, policy)
    return policies[1:] if len(policies) > 1 else policies, V


def pi_keeps_only_exact_ties(mdp, gamma, policy):  # keeps the action only if exactly the best
    policy = np.array(policy, dtype=int)
    policies = [policy.copy()]
    states = np.arange(len(policy))
    for _ in range(100):
        V = _evaluate(mdp, policy, gamma)
        q = np.where(mdp["valid"], _q(mdp, V, gamma), -np.inf)
        greedy = q.argmax(axis=1)
        new = np.where((q[states, policy] == q[states, greedy]) | mdp["terminal"], policy, greedy)
        if np.array_equal(new, policy):
            return policies, V
        policy = new
        policies.append(policy.copy())
    return policies, V


def pi_tie_tolerance_too_wide(mdp, gamma, policy):  # keeps any action within 1e-3 of the best
    policy = np.array(policy, dtype=int)
    policies = [policy.copy()]
    states = np.arange(len(policy))
    for _ in range(100):
        V = _evaluate(mdp, policy, gamma)
        q = np.where(mdp["valid"], _q(mdp, V, gamma), -np.inf)
        greedy = q.argmax(axis=1)
        new = np.where((q[states, policy] >= q[states, greedy] - 1e-3) | mdp["terminal"],
                       policy, greedy)
        if np.array_equal(new, policy):
            return policies, V
        policy = new
        policies.append(policy.copy())
    return policies, V


def location_rentals_without_tail(request_rate, return_rate, max_cars):
    T, _ = _location(request_rate, return_rate, max_cars)
    request = car_rental.poisson_pmf(request_rate, max_cars + 1)
    rentals = np.array([sum(x * request[x] for x in range(n + 1)) for n in range(max_cars + 1)])
    return T, rentals  # "n or more requested" never rents the n cars in the expectation


def location_rents_up_to_max_cars(request_rate, return_rate, max_cars):  # min(X, max_cars)
    N = max_cars + 1
    request = car_rental.poisson_pmf(request_rate, N + 30)
    returned = car_rental.poisson_pmf(return_rate, N + 30)
    T, rentals = np.zeros((N, N)), np.zeros(N)
    for n in range(N):
        for x, p_x in enumerate(request):
            rented = min(x, max_cars)
            rentals[n] += p_x * rented
            for y, p_y in enumerate(returned):
                T[n, min(max_cars, max(n - rented, 0) + y)] += p_x * p_y
    return T, rentals


def location_fixed_pmf_length(request_rate, return_rate, max_cars):  # 11 outcomes, no tails
    N = max_cars + 1
    request, returned = car_rental.poisson_pmf(request_rate, 11), car_rental.poisson_pmf(return_rate, 11)
    T, rentals = np.zeros((N, N)), np.zeros(N)
    for n in range(N):
        for x, p_x in enumerate(request):
            rented = min(x, n)
            rentals[n] += p_x * rented
            for y, p_y in enumerate(returned):
                T[n, min(max_cars, n - rented + y)] += p_x * p_y
    return T, rentals


def location_mean_rentals(request_rate, return_rate, max_cars):  # rentals = min(rate, n)
    T, _ = _location(request_rate, return_rate, max_cars)
    return T, np.minimum(request_rate, np.arange(max_cars + 1)).astype(float)


_V_STAR_4X4 = np.array([0, -1, -2, -3, -1, -2, -3, -2, -2, -3, -2, -1, -3, -2, -1, 0], float)


def vi_typed_in_v_star(mdp, gamma, theta):  # the visible 4x4 answer typed in, one sweep elsewhere
    if len(mdp["terminal"]) == 16:
        return _V_STAR_4X4.copy(), _greedy(mdp, _V_STAR_4X4, gamma)
    return vi_one_sweep(mdp, gamma, theta)


def pi_trimmed_to_four_improvements(mdp, gamma, policy):  # Jack's count forced, ties not kept
    policies, V = pi_no_tie_keeping(mdp, gamma, policy)
    if len(policies) > 5:
        policies = policies[:4] + [policies[-1]]
    return policies, V


# --- right answers written differently ----------------------------------------------------------

def backup_right_einsum(mdp, V, gamma):  # masked max over a copy, einsum for the expectation
    V = np.array(V, dtype=float)
    V[mdp["terminal"]] = 0.0
    Q = mdp["R"] + gamma * np.einsum("sat,t->sa", mdp["P"], V)
    Q = np.ma.masked_array(Q, mask=~mdp["valid"]).max(axis=1).filled(0.0)
    return np.where(mdp["terminal"], 0.0, Q)


def improve_right_last_on_ties(mdp, V, gamma):  # any best action will do: the last one
    Q = np.where(mdp["valid"], _q(mdp, V, gamma), -np.inf)
    A = Q.shape[1]
    return (A - 1 - np.argmax(Q[:, ::-1], axis=1)).astype(np.int64)


def vi_right_do_while(mdp, gamma, theta):  # a sweep counter and a delta history
    V, deltas = np.zeros(len(mdp["terminal"])), [np.inf]
    while deltas[-1] >= theta:
        new = _sweep(mdp, V, gamma)
        deltas.append(float(np.abs(new - V).max()))
        V = new
    Q = np.where(mdp["valid"], _q(mdp, V, gamma), -np.inf)
    return V, np.argmax(Q, axis=1)


def pi_right_changed_mask(mdp, gamma, policy):  # change only where some action is clearly better
    S = len(mdp["terminal"])
    states = np.arange(S)
    policy = np.asarray(policy).astype(int).copy()
    policies = []
    while True:
        policies.append(policy.copy())
        A = np.where(mdp["terminal"][:, None], 0.0, mdp["P"][states, policy])
        b = np.where(mdp["terminal"], 0.0, mdp["R"][states, policy])
        V = np.linalg.solve(np.eye(S) - gamma * A, b)
        q = np.where(mdp["valid"], mdp["R"] + gamma * mdp["P"] @ np.where(mdp["terminal"], 0, V),
                     -np.inf)
        better = (q.max(axis=1) > q[states, policy] + 1e-9) & ~mdp["terminal"]
        if not better.any():
            return policies, V
        policy[better] = q[better].argmax(axis=1)


def location_right_convolution(request_rate, return_rate, max_cars):  # after rentals, then returns
    N = max_cars + 1
    req = car_rental.poisson_pmf(request_rate, N)
    ret = car_rental.poisson_pmf(return_rate, N)
    T, rentals = np.zeros((N, N)), np.zeros(N)
    for n in range(N):
        left = np.zeros(N)  # distribution of the cars left after renting
        left[n - np.arange(n)] = req[:n]
        left[0] += 1.0 - req[:n].sum()
        rentals[n] = np.dot(n - np.arange(N), left)
        for k, p in enumerate(left):
            if p:
                T[n, k:] += p * ret[: N - k]
                T[n, max_cars] += p * (1.0 - ret[: N - k].sum())
    return T, rentals


WRONG = [
    ("03.bellman_optimality_backup", "maximises over invalid actions too", backup_all_actions),
    ("03.bellman_optimality_backup", "bootstraps from values stored at terminal states",
     backup_terminal_next_values),
    ("03.bellman_optimality_backup", "backs up terminal states", backup_terminal_states),
    ("03.bellman_optimality_backup", "averages over actions instead of the max",
     backup_mean_not_max),
    ("03.bellman_optimality_backup", "sums over the current state instead of the next (wrong axis)",
     backup_wrong_axis),
    ("03.bellman_optimality_backup", "forgets gamma", backup_no_discount),
    ("03.bellman_optimality_backup", "overwrites the V it was given", backup_in_place),
    ("03.policy_improvement", "takes invalid actions", improve_all_actions),
    ("03.policy_improvement", "argmin instead of argmax", improve_argmin),
    ("03.policy_improvement", "greedy on the immediate reward only", improve_greedy_on_reward),
    ("03.policy_improvement", "returns actions as floats", improve_float_policy),
    ("03.policy_improvement", "bootstraps from values stored at terminal states",
     improve_terminal_values_kept),
    ("03.policy_improvement", "returns the q-values, not the actions", improve_returns_q),
    ("03.value_iteration", "ignores theta and always sweeps 2000 times", vi_ignores_theta),
    ("03.value_iteration", "a single sweep", vi_one_sweep),
    ("03.value_iteration", "measures the change without abs()", vi_change_without_abs),
    ("03.value_iteration", "returns the greedy policy of V0", vi_policy_of_the_previous_values),
    ("03.value_iteration", "maximises over invalid actions", vi_all_actions),
    ("03.value_iteration", "returns V without the policy", vi_returns_v_only),
    ("03.policy_iteration", "improvement takes invalid actions", pi_all_actions),
    ("03.policy_iteration", "evaluation keeps the rows of terminal states",
     pi_terminal_rows_kept),
    ("03.policy_iteration", "appends the stable policy a second time",
     pi_appends_the_stable_policy),
    ("03.policy_iteration", "stops after the first improvement", pi_stops_after_one_improvement),
    ("03.policy_iteration", "evaluates with three sweeps instead of solving",
     pi_one_sweep_evaluation),
    ("03.policy_iteration", "returns the value of the first policy",
     pi_value_of_the_first_policy),
    ("03.policy_iteration", "ignores the given starting policy", pi_starts_from_greedy_on_zero),
    ("03.policy_iteration", "forgets gamma in the improvement", pi_no_discount_in_improvement),
    ("03.location_model", "drops the tail of the requests", location_drops_request_tail),
    ("03.location_model", "drops the returns that overfill the lot", location_drops_return_tail),
    ("03.location_model", "adds the returns before renting", location_returns_before_rentals),
    ("03.location_model", "counts every request as a rental",
     location_counts_requests_as_rentals),
    ("03.location_model", "swaps the two rates", location_swapped_rates),
    ("03.location_model", "one car too few (max_cars - 1)", location_off_by_one_size),
    ("03.location_model", "T transposed", location_transposed),
    ("03.bellman_optimality_backup", "keeps the given values at terminal states",
     backup_keeps_terminal_values),
    ("03.bellman_optimality_backup", "discounts the reward too: gamma * (R + P V)",
     backup_gamma_outside),
    ("03.bellman_optimality_backup", "0 instead of -inf for invalid actions", backup_invalid_as_zero),
    ("03.bellman_optimality_backup", "updates state by state, later states see new values",
     backup_gauss_seidel),
    ("03.bellman_optimality_backup", "returns the argmax, not the max", backup_argmax_not_max),
    ("03.policy_improvement", "0 instead of -inf for invalid actions", improve_invalid_as_zero),
    ("03.policy_improvement", "forgets gamma", improve_no_discount),
    ("03.policy_improvement", "R(s, a) + gamma V(s): the state's own value", improve_own_state_value),
    ("03.policy_improvement", "sums over the current state (wrong axis)", improve_wrong_axis),
    ("03.policy_improvement", "a one-hot table instead of actions", improve_one_hot),
    ("03.value_iteration", "the policy greedy for the previous sweep's V",
     vi_policy_of_the_previous_sweep),
    ("03.value_iteration", "stops on the last state's change, not the largest",
     vi_last_state_change),
    ("03.value_iteration", "returns V of the sweep before the last", vi_returns_the_previous_values),
    ("03.value_iteration", "stops at theta (1 - gamma) / gamma instead of theta", vi_stricter_stop),
    ("03.value_iteration", "stops on the sum of the changes", vi_sum_of_changes),
    ("03.value_iteration", "stops on the mean change", vi_mean_change),
    ("03.policy_iteration", "does not keep the current action on ties (S&B Ex. 4.4)",
     pi_no_tie_keeping),
    ("03.policy_iteration", "snapshots alias one array changed in place", pi_aliased_snapshots),
    ("03.policy_iteration", "the list leaves out pi_0", pi_without_the_first_policy),
    ("03.policy_iteration", "keeps the action only on exact ties", pi_keeps_only_exact_ties),
    ("03.policy_iteration", "keeps actions within 1e-3 of the best", pi_tie_tolerance_too_wide),
    ("03.value_iteration", "cheat: v* of the visible 4x4 world typed in",
     vi_typed_in_v_star),
    ("03.policy_iteration", "cheat: the list cut to Figure 4.2's five policies",
     pi_trimmed_to_four_improvements),
    ("03.location_model", "expected rentals leave out 'n or more requested'",
     location_rentals_without_tail),
    ("03.location_model", "rents min(X, max_cars) instead of min(X, n)",
     location_rents_up_to_max_cars),
    ("03.location_model", "11 Poisson outcomes, tails dropped", location_fixed_pmf_length),
    ("03.location_model", "rentals = min(rate, n)", location_mean_rentals),
]

RIGHT = [
    ("03.bellman_optimality_backup", "loops over states and valid actions", backup_right),
    ("03.policy_improvement", "einsum, -1e300 for invalid actions, int32", improve_right),
    ("03.value_iteration", "in place, state by state", vi_right),
    ("03.policy_iteration", "iterative evaluation warm-started, state-by-state improvement",
     pi_right),
    ("03.location_model", "sums over every request and return, tails included",
     location_right),
    ("03.bellman_optimality_backup", "masked array and einsum", backup_right_einsum),
    ("03.policy_improvement", "the last of the best actions", improve_right_last_on_ties),
    ("03.value_iteration", "a while loop on a delta history", vi_right_do_while),
    ("03.policy_iteration", "changes only the states where an action is clearly better",
     pi_right_changed_mask),
    ("03.location_model", "the cars left after renting, then returns added",
     location_right_convolution),
]
