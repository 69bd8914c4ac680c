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


def q_zeroes_terminal_rows(mdp, V, gamma):  # q(s, .) = 0 at terminal s, V(s') unmasked
    q = mdp["R"] + gamma * (mdp["P"] @ V)
    q[mdp["terminal"]] = 0.0
    return q


def q_discounts_the_reward(mdp, V, gamma):
    return gamma * (mdp["R"] + mdp["P"] @ _v0(mdp, V))


def q_mask_inverted(mdp, V, gamma):  # forgot the ~: keeps only the terminal values
    return mdp["R"] + gamma * (mdp["P"] @ (np.asarray(V, dtype=float) * mdp["terminal"]))


def q_transposed(mdp, V, gamma):  # (A, S)
    return (mdp["R"] + gamma * (mdp["P"] @ _v0(mdp, V))).T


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


def ipe_last_state_change(mdp, pi, gamma, theta):  # delta = the change of the last state swept
    S = len(mdp["terminal"])
    V = np.zeros(S)
    while True:
        delta = 0.0
        for s in range(S):
            if mdp["terminal"][s]:
                continue
            v = float(pi[s] @ (mdp["R"][s] + gamma * mdp["P"][s] @ V))
            delta = abs(v - V[s])
            V[s] = v
        if delta < theta:
            return V


def ipe_mean_change(mdp, pi, gamma, theta):
    V = np.zeros(len(mdp["terminal"]))
    while True:
        new = _backup(mdp, pi, V, gamma)
        if np.mean(np.abs(new - V)) < theta:
            return new
        V = new


def ipe_returns_the_previous_sweep(mdp, pi, gamma, theta):
    V = np.zeros(len(mdp["terminal"]))
    while True:
        new = _backup(mdp, pi, V, gamma)
        if np.max(np.abs(new - V)) < theta:
            return V
        V = new


def ipe_value_iteration_stopping_rule(mdp, pi, gamma, theta):  # theta (1 - gamma) / gamma
    V = np.zeros(len(mdp["terminal"]))
    while True:
        new = _backup(mdp, pi, V, gamma)
        if np.max(np.abs(new - V)) < (theta * (1 - gamma) / gamma if 0 < gamma < 1 else theta):
            return new
        V = new


def ipe_caps_at_100_sweeps(mdp, pi, gamma, theta):
    V = np.zeros(len(mdp["terminal"]))
    for _ in range(100):
        new = _backup(mdp, pi, V, gamma)
        if np.max(np.abs(new - V)) < theta:
            return new
        V = new
    return V


def ipe_forgets_abs(mdp, pi, gamma, theta):  # the largest increase, not the largest change
    V = np.zeros(len(mdp["terminal"]))
    while True:
        new = _backup(mdp, pi, V, gamma)
        if np.max(new - V) < theta:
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


def solve_sums_rewards_over_actions(mdp, pi, gamma):  # r_pi = sum_a R(s, a)
    P_pi, _ = _model(mdp, pi)
    r_pi = mdp["R"].sum(axis=1)
    P_pi[mdp["terminal"]] = 0.0
    r_pi[mdp["terminal"]] = 0.0
    return np.linalg.solve(np.eye(len(r_pi)) - gamma * P_pi, r_pi)


def solve_zeroes_the_matrix_rows(mdp, pi, gamma):  # zeroes rows of I - gamma P_pi: singular
    P_pi, r_pi = _model(mdp, pi)
    A = np.eye(len(r_pi)) - gamma * P_pi
    A[mdp["terminal"]] = 0.0
    r_pi[mdp["terminal"]] = 0.0
    return np.linalg.lstsq(A, r_pi, rcond=None)[0]


def solve_keeps_terminal_rewards(mdp, pi, gamma):  # zeroes P_pi's rows, not r_pi's
    P_pi, r_pi = _model(mdp, pi)
    P_pi[mdp["terminal"]] = 0.0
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


def average_steps_from_a_terminal_start(mdp, pi, gamma, start, episodes, seed):  # do-while
    rng = np.random.default_rng(seed)
    P, R, terminal = mdp["P"], mdp["R"], mdp["terminal"]
    S, A = R.shape
    returns = []
    for _ in range(episodes):
        s, G, discount = start, 0.0, 1.0
        while True:
            a = rng.choice(A, p=pi[s])
            G += discount * R[s, a]
            discount *= gamma
            s = rng.choice(S, p=P[s, a])
            if terminal[s]:
                break
        returns.append(G)
    return float(np.mean(returns))


def average_generator_per_episode(mdp, pi, gamma, start, episodes, seed):  # all episodes alike
    returns = [_episodes(mdp, pi, gamma, start, 1, np.random.default_rng(seed))
               for _ in range(episodes)]
    return float(np.mean(returns))


def average_caps_episodes_at_100_steps(mdp, pi, gamma, start, episodes, seed):
    rng = np.random.default_rng(seed)
    P, R, terminal = mdp["P"], mdp["R"], mdp["terminal"]
    S, A = R.shape
    total = 0.0
    for _ in range(episodes):
        s, G, discount = start, 0.0, 1.0
        for _ in range(100):
            if terminal[s]:
                break
            a = rng.choice(A, p=pi[s])
            G += discount * R[s, a]
            discount *= gamma
            s = rng.choice(S, p=P[s, a])
        total += G
    return total / episodes


def average_last_return_only(mdp, pi, gamma, start, episodes, seed):  # G overwritten
    rng = np.random.default_rng(seed)
    G = 0.0
    for _ in range(episodes):
        G = _episodes(mdp, pi, gamma, start, 1, rng)
    return G


# --- cheats and more right answers -------------------------------------------------------------

def q_hard_coded(mdp, V, gamma):  # the two-state example's table
    return np.array([[64.0625, 64.6875], [57.65625, 71.875]])


def ipe_hard_coded(mdp, pi, gamma, theta):  # the sheet's answer
    return np.array([64.0625, 71.875])


def solve_hard_coded(mdp, pi, gamma):
    return np.array([64.0625, 71.875])


def average_hard_coded(mdp, pi, gamma, start, episodes, seed):  # v_pi(1) of Figure 4.1
    return -14.0


def q_right_loops(mdp, V, gamma):  # loops over s, a and s'
    P, R, terminal = mdp["P"], mdp["R"], mdp["terminal"]
    S, A = R.shape
    Q = np.zeros((S, A))
    for s in range(S):
        for a in range(A):
            Q[s, a] = R[s, a] + gamma * sum(P[s, a, t] * (0.0 if terminal[t] else V[t])
                                            for t in range(S))
    return Q


def ipe_right_synchronous(mdp, pi, gamma, theta):  # with q_from_v, a do-while on delta
    V = np.zeros(len(mdp["terminal"]))
    delta = np.inf
    while delta >= theta:
        new = np.where(mdp["terminal"], 0.0, np.sum(pi * q_right_loops(mdp, V, gamma), axis=1))
        delta = np.abs(new - V).max()
        V = new
    return V


def solve_right_inverse(mdp, pi, gamma):  # the inverse matrix, terminal rows masked
    live = ~mdp["terminal"]
    P_pi = np.einsum("sa,sat->st", pi, mdp["P"]) * live[:, None]
    r_pi = np.einsum("sa,sa->s", pi, mdp["R"]) * live
    return np.linalg.inv(np.eye(len(r_pi)) - gamma * P_pi) @ r_pi


def average_right_choice(mdp, pi, gamma, start, episodes, seed):  # rng.choice, running discount
    rng = np.random.default_rng(seed)
    S, A = mdp["R"].shape
    returns = np.empty(episodes)
    for e in range(episodes):
        s, G, discount = start, 0.0, 1.0
        while not mdp["terminal"][s]:
            a = rng.choice(A, p=pi[s])
            G += discount * mdp["R"][s, a]
            discount *= gamma
            s = rng.choice(S, p=mdp["P"][s, a])
        returns[e] = G
    return returns.mean()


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
    ("02.q_from_v", "zeroes q at terminal states instead of V at terminal next states",
     q_zeroes_terminal_rows),
    ("02.q_from_v", "discounts the reward too", q_discounts_the_reward),
    ("02.q_from_v", "terminal mask inverted", q_mask_inverted),
    ("02.q_from_v", "returns q transposed, (A, S)", q_transposed),
    ("02.iterative_policy_evaluation", "stops on the last state's change, not the largest",
     ipe_last_state_change),
    ("02.iterative_policy_evaluation", "stops on the mean change", ipe_mean_change),
    ("02.iterative_policy_evaluation", "returns the sweep before the last",
     ipe_returns_the_previous_sweep),
    ("02.iterative_policy_evaluation", "stops at theta (1 - gamma) / gamma, a stricter rule",
     ipe_value_iteration_stopping_rule),
    ("02.iterative_policy_evaluation", "stops after at most 100 sweeps", ipe_caps_at_100_sweeps),
    ("02.iterative_policy_evaluation", "the largest increase, no abs", ipe_forgets_abs),
    ("02.solve_bellman", "r_pi sums R over the actions, unweighted",
     solve_sums_rewards_over_actions),
    ("02.solve_bellman", "zeroes the terminal rows of I - gamma P_pi (singular)",
     solve_zeroes_the_matrix_rows),
    ("02.solve_bellman", "zeroes P_pi's terminal rows but not r_pi's",
     solve_keeps_terminal_rewards),
    ("02.average_return", "steps once from a terminal start (do-while)",
     average_steps_from_a_terminal_start),
    ("02.average_return", "a new generator for every episode", average_generator_per_episode),
    ("02.average_return", "cuts every episode off after 100 steps",
     average_caps_episodes_at_100_steps),
    ("02.average_return", "returns the last episode's return", average_last_return_only),
    ("02.q_from_v", "cheat: the two-state example's table", q_hard_coded),
    ("02.iterative_policy_evaluation", "cheat: the sheet's answer", ipe_hard_coded),
    ("02.solve_bellman", "cheat: the sheet's answer", solve_hard_coded),
    ("02.average_return", "cheat: v_pi(1) = -14 of Figure 4.1", average_hard_coded),
]

RIGHT = [
    ("02.q_from_v", "einsum, terminal values masked by multiplying", q_right),
    ("02.iterative_policy_evaluation", "in place, state by state", ipe_right),
    ("02.solve_bellman", "solves for the live states only", solve_right),
    ("02.average_return", "inverse-CDF sampling, returns summed backwards", average_right),
    ("02.q_from_v", "loops over s, a and s'", q_right_loops),
    ("02.iterative_policy_evaluation", "synchronous, a do-while on delta", ipe_right_synchronous),
    ("02.solve_bellman", "the inverse matrix, terminal rows masked", solve_right_inverse),
    ("02.average_return", "rng.choice and a running discount", average_right_choice),
]
