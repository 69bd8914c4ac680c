"""Wrong and right answers to exercise 02 (the value of a policy); see tests/mutants/__init__.py."""

import numpy as np


def _v0(mdp, V):
    return np.where(mdp["terminal"], 0.0, np.asarray(V, dtype=float))


# --- q_from_v ----------------------------------------------------------------------------------

def q_right(mdp, V, gamma):  # einsum over the next state, terminal values masked by multiplying
    V = np.asarray(V, dtype=float) * ~mdp["terminal"]
    return mdp["R"] + gamma * np.einsum("sat,t->sa", mdp["P"], V)


def q_terminal_values_kept(mdp, V, gamma):
    return mdp["R"] + gamma * (mdp["P"] @ V)


def q_no_discount(mdp, V, gamma):
    return mdp["R"] + mdp["P"] @ _v0(mdp, V)


def q_wrong_axis(mdp, V, gamma):  # sums over the current state
    return mdp["R"] + gamma * (mdp["P"].transpose(2, 1, 0) @ _v0(mdp, V))


def q_zeroes_v_in_place(mdp, V, gamma):
    V[mdp["terminal"]] = 0.0  # changes the caller's array
    return mdp["R"] + gamma * (mdp["P"] @ V)


def q_minus_reward(mdp, V, gamma):
    return -mdp["R"] + gamma * (mdp["P"] @ _v0(mdp, V))


def q_v_broadcast_as_column(mdp, V, gamma):  # (S, 1) against (S, A): V(s) instead of V(s')
    return mdp["R"] + gamma * _v0(mdp, V)[:, None]


# --- iterative_policy_evaluation ---------------------------------------------------------------

def _backup(mdp, pi, V, gamma):
    return np.where(mdp["terminal"], 0.0, (pi * (mdp["R"] + gamma * (mdp["P"] @ V))).sum(axis=1))


def ipe_right(mdp, pi, gamma, theta):  # in place, state by state (S&B's box)
    S = len(mdp["terminal"])
    V = np.zeros(S)
    while True:
        delta = 0.0
        for s in range(S):
            if mdp["terminal"][s]:
                continue
            v = sum(pi[s, a] * (mdp["R"][s, a] + gamma * mdp["P"][s, a] @ V)
                    for a in range(pi.shape[1]))
            delta = max(delta, abs(v - V[s]))
            V[s] = v
        if delta < theta:
            return V


def ipe_ignores_theta(mdp, pi, gamma, theta):
    V = np.zeros(len(mdp["terminal"]))
    for _ in range(2000):
        V = _backup(mdp, pi, V, gamma)
    return V


def ipe_backs_up_terminal_states(mdp, pi, gamma, theta):
    V = np.zeros(len(mdp["terminal"]))
    while True:
        new = (pi * (mdp["R"] + gamma * (mdp["P"] @ V))).sum(axis=1)
        if np.max(np.abs(new - V)) < theta:
            return new
        V = new


def ipe_one_sweep(mdp, pi, gamma, theta):
    return _backup(mdp, pi, np.zeros(len(mdp["terminal"])), gamma)


def ipe_max_over_actions(mdp, pi, gamma, theta):  # value iteration, not evaluation
    V = np.zeros(len(mdp["terminal"]))
    while True:
        new = np.where(mdp["terminal"], 0.0, (mdp["R"] + gamma * (mdp["P"] @ V)).max(axis=1))
        if np.max(np.abs(new - V)) < theta:
            return new
        V = new


def ipe_stops_when_change_is_large(mdp, pi, gamma, theta):
    V = np.zeros(len(mdp["terminal"]))
    while True:
        new = _backup(mdp, pi, V, gamma)
        if np.max(np.abs(new - V)) > theta:  # the comparison the wrong way round
            return new
        V = new


def ipe_stops_at_theta_times_ten(mdp, pi, gamma, theta):
    V = np.zeros(len(mdp["terminal"]))
    while True:
        new = _backup(mdp, pi, V, gamma)
        if np.max(np.abs(new - V)) < 10 * theta:
            return new
        V = new


def ipe_pi_as_column(mdp, pi, gamma, theta):  # pi of the first action, the rest averaged
    V = np.zeros(len(mdp["terminal"]))
    while True:
        q = mdp["R"] + gamma * (mdp["P"] @ V)
        new = np.where(mdp["terminal"], 0.0, q[:, 0] * pi[:, 0] + q[:, 1:].mean(axis=1)
                       * (1 - pi[:, 0]))
        if np.max(np.abs(new - V)) < theta:
            return new
        V = new


# --- solve_bellman -----------------------------------------------------------------------------

def _model(mdp, pi):
    return np.einsum("sa,sat->st", pi, mdp["P"]), (pi * mdp["R"]).sum(axis=1)


def solve_right(mdp, pi, gamma):  # solve for the live states only
    P_pi, r_pi = _model(mdp, pi)
    live = np.flatnonzero(~mdp["terminal"])
    V = np.zeros(len(r_pi))
    V[live] = np.linalg.solve(np.eye(live.size) - gamma * P_pi[np.ix_(live, live)], r_pi[live])
    return V


def solve_terminal_rows_kept(mdp, pi, gamma):
    P_pi, r_pi = _model(mdp, pi)
    return np.linalg.lstsq(np.eye(len(r_pi)) - gamma * P_pi, r_pi, rcond=None)[0]


def solve_transposed(mdp, pi, gamma):
    P_pi, r_pi = _model(mdp, pi)
    P_pi[mdp["terminal"]] = 0.0
    r_pi[mdp["terminal"]] = 0.0
    return np.linalg.solve(np.eye(len(r_pi)) - gamma * P_pi.T, r_pi)


def solve_plus_sign(mdp, pi, gamma):
    P_pi, r_pi = _model(mdp, pi)
    P_pi[mdp["terminal"]] = 0.0
    r_pi[mdp["terminal"]] = 0.0
    return np.linalg.solve(np.eye(len(r_pi)) + gamma * P_pi, r_pi)


def solve_uniform_policy(mdp, pi, gamma):
    return solve_right(mdp, np.full_like(pi, 1.0 / pi.shape[1]), gamma)


def solve_forgets_gamma(mdp, pi, gamma):
    P_pi, r_pi = _model(mdp, pi)
    P_pi[mdp["terminal"]] = 0.0
    r_pi[mdp["terminal"]] = 0.0
    return np.linalg.solve(np.eye(len(r_pi)) - 0.9 * P_pi, r_pi)


def solve_zeroes_terminal_columns(mdp, pi, gamma):  # zeroes columns, leaves the rows
    P_pi, r_pi = _model(mdp, pi)
    P_pi[:, mdp["terminal"]] = 0.0
    return np.linalg.solve(np.eye(len(r_pi)) - gamma * P_pi, r_pi)


def solve_policy_axis_wrong(mdp, pi, gamma):  # r_pi summed over states, broadcast back
    P_pi, _ = _model(mdp, pi)
    r_pi = np.resize((pi * mdp["R"]).sum(axis=0), len(P_pi))
    P_pi[mdp["terminal"]] = 0.0
    r_pi[mdp["terminal"]] = 0.0
    return np.linalg.solve(np.eye(len(r_pi)) - gamma * P_pi, r_pi)


# --- average_return ----------------------------------------------------------------------------

def _episodes(mdp, pi, gamma, start, episodes, rng, *, first_discount=1.0, stop=True,
              action=None, reward_after_move=False, uniform_next=False):
    P, R, terminal = mdp["P"], mdp["R"], mdp["terminal"]
    S, A = R.shape
    returns = []
    for _ in range(episodes):
        s, discount, G, steps = start, first_discount, 0.0, 0
        while not terminal[s] and steps < 300:  # a mutant may never reach a terminal state
            a = action(s) if action else rng.choice(A, p=pi[s])
            s_next = rng.integers(S) if uniform_next else rng.choice(S, p=P[s, a])
            G += discount * (R[s_next, a] if reward_after_move else R[s, a])
            discount *= gamma
            s, steps = s_next, steps + 1
        returns.append(G)
    return float(np.mean(returns))


def average_right(mdp, pi, gamma, start, episodes, seed):  # inverse-CDF sampling, backwards sum
    rng = np.random.default_rng(seed)
    P, R, terminal = mdp["P"], mdp["R"], mdp["terminal"]
    total = 0.0
    for _ in range(episodes):
        rewards, s = [], start
        while not terminal[s]:
            a = int(np.searchsorted(np.cumsum(pi[s]), rng.random(), side="right"))
            a = min(a, pi.shape[1] - 1)
            rewards.append(R[s, a])
            s = min(int(np.searchsorted(np.cumsum(P[s, a]), rng.random(), side="right")),
                    len(terminal) - 1)
        G = 0.0
        for r in reversed(rewards):
            G = r + gamma * G
        total += G
    return total / episodes


def average_no_discount(mdp, pi, gamma, start, episodes, seed):
    return _episodes(mdp, pi, 1.0, start, episodes, np.random.default_rng(seed))


def average_discount_off_by_one(mdp, pi, gamma, start, episodes, seed):
    return _episodes(mdp, pi, gamma, start, episodes, np.random.default_rng(seed),
                     first_discount=gamma)


def average_global_random(mdp, pi, gamma, start, episodes, seed):
    rng = np.random.default_rng(seed)
    S, A = mdp["R"].shape
    return _episodes(mdp, pi, gamma, start, episodes, rng,
                     action=lambda s: np.random.choice(A, p=pi[s]))


def average_greedy_action(mdp, pi, gamma, start, episodes, seed):
    return _episodes(mdp, pi, gamma, start, episodes, np.random.default_rng(seed),
                     action=lambda s: int(np.argmax(pi[s])))


def average_uniform_next_state(mdp, pi, gamma, start, episodes, seed):
    return _episodes(mdp, pi, gamma, start, episodes, np.random.default_rng(seed),
                     uniform_next=True)


def average_reward_of_next_state(mdp, pi, gamma, start, episodes, seed):
    return _episodes(mdp, pi, gamma, start, episodes, np.random.default_rng(seed),
                     reward_after_move=True)


def average_starts_in_state_0(mdp, pi, gamma, start, episodes, seed):
    live = int(np.flatnonzero(~mdp["terminal"])[0])
    return _episodes(mdp, pi, gamma, live, episodes, np.random.default_rng(seed))


def average_unseeded(mdp, pi, gamma, start, episodes, seed):
    return _episodes(mdp, pi, gamma, start, episodes, np.random.default_rng())


def average_sum_not_mean(mdp, pi, gamma, start, episodes, seed):
    return episodes * _episodes(mdp, pi, gamma, start, episodes, np.random.default_rng(seed))


WRONG = [
    ("02.q_from_v", "bootstraps from values stored at terminal states", q_terminal_values_kept),
    ("02.q_from_v", "forgets gamma", q_no_discount),
    ("02.q_from_v", "sums over the current state instead of the next (wrong axis)",
     q_wrong_axis),
    ("02.q_from_v", "zeroes the caller's V in place", q_zeroes_v_in_place),
    ("02.q_from_v", "subtracts the reward", q_minus_reward),
    ("02.q_from_v", "V as an (S, 1) column instead of P @ V", q_v_broadcast_as_column),
    ("02.iterative_policy_evaluation", "ignores theta and always sweeps 2000 times",
     ipe_ignores_theta),
    ("02.iterative_policy_evaluation", "backs up terminal states",
     ipe_backs_up_terminal_states),
    ("02.iterative_policy_evaluation", "a single sweep", ipe_one_sweep),
    ("02.iterative_policy_evaluation", "max over actions (value iteration)",
     ipe_max_over_actions),
    ("02.iterative_policy_evaluation", "stops when the change is above theta",
     ipe_stops_when_change_is_large),
    ("02.iterative_policy_evaluation", "stops at 10 theta", ipe_stops_at_theta_times_ten),
    ("02.iterative_policy_evaluation", "weights the other actions equally, not by pi",
     ipe_pi_as_column),
    ("02.solve_bellman", "keeps the rows of terminal states", solve_terminal_rows_kept),
    ("02.solve_bellman", "solves with P_pi transposed", solve_transposed),
    ("02.solve_bellman", "I + gamma P_pi", solve_plus_sign),
    ("02.solve_bellman", "ignores pi (uniform policy)", solve_uniform_policy),
    ("02.solve_bellman", "gamma fixed at 0.9", solve_forgets_gamma),
    ("02.solve_bellman", "zeroes the columns of terminal states, not the rows",
     solve_zeroes_terminal_columns),
    ("02.solve_bellman", "r_pi summed over the wrong axis", solve_policy_axis_wrong),
    ("02.average_return", "forgets to discount", average_no_discount),
    ("02.average_return", "discounts the first reward too", average_discount_off_by_one),
    ("02.average_return", "draws actions from np.random", average_global_random),
    ("02.average_return", "always takes the most likely action", average_greedy_action),
    ("02.average_return", "draws the next state uniformly", average_uniform_next_state),
    ("02.average_return", "takes the reward of the next state", average_reward_of_next_state),
    ("02.average_return", "ignores start", average_starts_in_state_0),
    ("02.average_return", "ignores the seed", average_unseeded),
    ("02.average_return", "returns the sum of the returns", average_sum_not_mean),
]

RIGHT = [
    ("02.q_from_v", "einsum, terminal values masked by multiplying", q_right),
    ("02.iterative_policy_evaluation", "in place, state by state", ipe_right),
    ("02.solve_bellman", "solves for the live states only", solve_right),
    ("02.average_return", "inverse-CDF sampling, returns summed backwards", average_right),
]
