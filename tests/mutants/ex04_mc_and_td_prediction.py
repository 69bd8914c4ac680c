"""Wrong and right answers to exercise 04 (MC and TD prediction); see tests/mutants/__init__.py.

The loops (`predict`, `batch_predict`) are written with correct pieces, so each wrong one
carries exactly one mistake.
"""

import numpy as np


# --- discounted_returns ------------------------------------------------------------------------

def returns_right(rewards, gamma):  # vectorised: discount matrix, upper triangle
    r = np.asarray(rewards, dtype=float)
    T = len(r)
    k = np.arange(T)
    powers = np.where(k[None, :] >= k[:, None], gamma ** np.maximum(k[None, :] - k[:, None], 0), 0.0)
    return powers @ r


def returns_off_by_one(rewards, gamma):  # G_t starts with R_{t+2}: the first reward is lost
    out, G = np.zeros(len(rewards)), 0.0
    for t in reversed(range(len(rewards))):
        out[t] = G
        G = rewards[t] + gamma * G
    return out


def returns_forwards(rewards, gamma):  # sums forwards: G_t is the return *up to* t
    out, G = np.zeros(len(rewards)), 0.0
    for t in range(len(rewards)):
        G = G + gamma ** t * rewards[t]
        out[t] = G
    return out


def returns_discount_the_first_reward(rewards, gamma):  # G = gamma (R + G)
    out, G = np.zeros(len(rewards)), 0.0
    for t in reversed(range(len(rewards))):
        G = gamma * (rewards[t] + G)
        out[t] = G
    return out


def returns_absolute_powers(rewards, gamma):  # gamma^k with k counted from the episode start
    r = np.asarray(rewards, dtype=float)
    weighted = r * gamma ** np.arange(len(r))
    return np.cumsum(weighted[::-1])[::-1]


def returns_reverse_in_place(rewards, gamma):  # reverses the caller's list
    rewards.reverse()
    out, G = [], 0.0
    for r in rewards:
        G = r + gamma * G
        out.append(G)
    return np.array(out[::-1])


def returns_no_discount(rewards, gamma):
    return np.cumsum(np.asarray(rewards, dtype=float)[::-1])[::-1]


# --- td0_update --------------------------------------------------------------------------------

def td0_right(V, state, reward, next_state, terminated, alpha, gamma):  # written via (1 - alpha)
    bootstrap = 0.0 if terminated else gamma * V[next_state]
    old = V[state]
    V[state] = (1 - alpha) * old + alpha * (reward + bootstrap)
    return reward + bootstrap - old


def td0_bootstraps_from_terminal(V, state, reward, next_state, terminated, alpha, gamma):
    delta = reward + gamma * V[next_state] - V[state]
    V[state] += alpha * delta
    return delta


def td0_no_discount(V, state, reward, next_state, terminated, alpha, gamma):
    delta = (reward if terminated else reward + V[next_state]) - V[state]
    V[state] += alpha * delta
    return delta


def td0_wrong_sign(V, state, reward, next_state, terminated, alpha, gamma):
    delta = V[state] - (reward if terminated else reward + gamma * V[next_state])
    V[state] += alpha * delta
    return delta


def td0_on_a_copy(V, state, reward, next_state, terminated, alpha, gamma):
    V = V.copy()  # the caller's V never changes
    delta = (reward if terminated else reward + gamma * V[next_state]) - V[state]
    V[state] += alpha * delta
    return delta


def td0_forgets_return(V, state, reward, next_state, terminated, alpha, gamma):
    V[state] += alpha * ((reward if terminated else reward + gamma * V[next_state]) - V[state])


def td0_error_after_update(V, state, reward, next_state, terminated, alpha, gamma):
    target = reward if terminated else reward + gamma * V[next_state]
    V[state] += alpha * (target - V[state])
    return target - V[state]


def td0_no_alpha(V, state, reward, next_state, terminated, alpha, gamma):
    delta = (reward if terminated else reward + gamma * V[next_state]) - V[state]
    V[state] += delta
    return delta


# --- predict -----------------------------------------------------------------------------------

def _returns(rewards, gamma):
    G, out = 0.0, []
    for r in reversed(rewards):
        G = r + gamma * G
        out.append(G)
    return np.array(out[::-1])


def _predict(env, policy, method, n_episodes, alpha, gamma, initial_value, seed, *,
             bootstrap_terminal=False, truncation_ends=False, keep_initial=True, rng=None,
             mc_target="return", td_on_mc=False, history_by_reference=False):
    rng = np.random.default_rng(seed) if rng is None else rng
    V = np.full(env.observation_space.n, float(initial_value))
    history = [V if history_by_reference else V.copy()] if keep_initial else []
    for episode in range(n_episodes):
        state, _ = env.reset(seed=seed if episode == 0 else None)
        states, rewards = [state], []
        while True:
            action = rng.choice(len(policy[state]), p=policy[state])
            next_state, reward, terminated, truncated, _ = env.step(action)
            end = terminated or (truncated and truncation_ends)
            if method == "td" or td_on_mc:
                target = reward if (end and not bootstrap_terminal) else \
                    reward + gamma * V[next_state]
                V[state] += alpha * (target - V[state])
            states.append(next_state)
            rewards.append(reward)
            state = next_state
            if terminated or truncated:
                break
        if method == "mc" and not td_on_mc:
            G = _returns(rewards, gamma)
            if not end:
                G = G + gamma ** np.arange(len(rewards), 0, -1) * V[state]
            for t in range(len(rewards)):
                target = G[t] if mc_target == "return" else rewards[t]
                V[states[t]] += alpha * (target - V[states[t]])
        history.append(V if history_by_reference else V.copy())
    return np.array(history)


def predict_right(env, policy, method, n_episodes, alpha, gamma, initial_value, seed):
    """Another way: episodes recorded first, then replayed; MC returns by a running sum."""
    rng = np.random.default_rng(seed)
    n = env.observation_space.n
    V = np.full(n, float(initial_value))
    history = np.empty((n_episodes + 1, n))
    history[0] = V
    for k in range(n_episodes):
        s, _ = env.reset(seed=seed if k == 0 else None)
        steps, done = [], False
        while not done:
            a = rng.choice(policy.shape[1], p=policy[s])
            s2, r, term, trunc, _ = env.step(a)
            steps.append((s, r, s2, term))
            if method == "td":
                V[s] += alpha * (r + (0.0 if term else gamma * V[s2]) - V[s])
            s, done = s2, term or trunc
        if method == "mc":
            G = 0.0 if steps[-1][3] else V[steps[-1][2]]
            for s_t, r_t, _, _ in reversed(steps):
                G = r_t + gamma * G
                V[s_t] += alpha * (G - V[s_t])  # every visit, latest first
        history[k + 1] = V
    return history


def predict_mc_backwards_check(env, policy, method, n_episodes, alpha, gamma, initial_value, seed):
    return _predict(env, policy, method, n_episodes, alpha, gamma, initial_value, seed)


def predict_bootstraps_from_terminal(*args):
    return _predict(*args, bootstrap_terminal=True)


def predict_truncation_is_termination(*args):
    return _predict(*args, truncation_ends=True)


def predict_no_initial_row(*args):
    return _predict(*args, keep_initial=False)


def predict_global_rng(env, policy, method, n_episodes, alpha, gamma, initial_value, seed):
    class Global:  # draws from np.random, never seeded
        @staticmethod
        def choice(n, p):
            return np.random.choice(n, p=p)
    return _predict(env, policy, method, n_episodes, alpha, gamma, initial_value, seed,
                    rng=Global())


def predict_mc_with_rewards(*args):  # MC's target is the reward, not the return
    return _predict(*args, mc_target="reward")


def predict_history_by_reference(*args):  # appends V itself: every row is the final V
    return _predict(*args, history_by_reference=True)


def predict_always_td(*args):  # method ignored
    return _predict(*args, td_on_mc=True)


# --- batch_predict -----------------------------------------------------------------------------

def _batch(episodes, n_states, method, alpha, gamma, theta, *, sweeps=None, td_terminal=False,
           first_visit=False, mc_rewards=False, swap=False, pop_terminal=False, online=False,
           no_gamma=False, ignore_theta=False):
    if swap:
        method = {"td": "mc", "mc": "td"}[method]
    g = 1.0 if no_gamma else gamma
    V = np.zeros(n_states)
    for sweep in range(10**6):
        increment = np.zeros(n_states)
        for states, rewards in episodes:
            if pop_terminal:
                states.pop()
                states.append(states[-1])
            G = _returns(rewards, g)
            seen = set()
            for t in range(len(rewards)):
                s = states[t]
                if method == "td":
                    last = t == len(rewards) - 1 and not td_terminal
                    target = rewards[t] + (0.0 if last else g * V[states[t + 1]])
                else:
                    if first_visit and s in seen:
                        continue
                    seen.add(s)
                    target = rewards[t] if mc_rewards else G[t]
                if online:
                    V[s] += alpha * (target - V[s])
                else:
                    increment[s] += target - V[s]
        V += alpha * increment
        if sweeps is not None and sweep + 1 >= sweeps:
            return V
        if ignore_theta and sweep + 1 < 3000:
            continue
        if np.max(np.abs(alpha * increment)) <= theta and not online:
            return V
        if online and sweep > 20000:
            return V
    return V


def batch_right(episodes, n_states, method, alpha, gamma, theta):
    """Another way: the increments as arrays of (state, target) pairs."""
    V = np.zeros(n_states)
    while True:
        idx, targets = [], []
        for states, rewards in episodes:
            T = len(rewards)
            if method == "mc":
                G, g = np.zeros(T), 0.0
                for t in range(T - 1, -1, -1):
                    g = rewards[t] + gamma * g
                    G[t] = g
                targets.append(G)
            else:
                nxt = np.array([V[s] for s in states[1:]])
                nxt[-1] = 0.0
                targets.append(np.asarray(rewards, float) + gamma * nxt)
            idx.append(np.asarray(states[:-1]))
        idx, targets = np.concatenate(idx), np.concatenate(targets)
        change = alpha * np.bincount(idx, weights=targets - V[idx], minlength=n_states)
        V = V + change
        if np.abs(change).max() <= theta:
            return V


def batch_one_sweep(*args):
    return _batch(*args, sweeps=1)


def batch_methods_swapped(*args):
    return _batch(*args, swap=True)


def batch_first_visit(*args):
    return _batch(*args, first_visit=True)


def batch_mc_rewards(*args):
    return _batch(*args, mc_rewards=True)


def batch_changes_the_episodes(*args):
    return _batch(*args, pop_terminal=True)


def batch_no_discount(*args):
    return _batch(*args, no_gamma=True)


def batch_ignores_theta(*args):  # always 3000 sweeps
    return _batch(*args, ignore_theta=True)


WRONG = [
    ("04.discounted_returns", "off by one: G_t starts at R_{t+2}", returns_off_by_one),
    ("04.discounted_returns", "sums forwards", returns_forwards),
    ("04.discounted_returns", "discounts the first reward too", returns_discount_the_first_reward),
    ("04.discounted_returns", "powers of gamma from the episode start", returns_absolute_powers),
    ("04.discounted_returns", "reverses the caller's list in place", returns_reverse_in_place),
    ("04.discounted_returns", "no discount", returns_no_discount),
    ("04.td0_update", "bootstraps from a terminal state", td0_bootstraps_from_terminal),
    ("04.td0_update", "no gamma", td0_no_discount),
    ("04.td0_update", "wrong sign", td0_wrong_sign),
    ("04.td0_update", "updates a copy, not V", td0_on_a_copy),
    ("04.td0_update", "forgets to return the TD error", td0_forgets_return),
    ("04.td0_update", "TD error computed after the update", td0_error_after_update),
    ("04.td0_update", "no step size", td0_no_alpha),
    ("04.predict", "bootstraps from the terminal state's 0.5", predict_bootstraps_from_terminal),
    ("04.predict", "truncation treated as termination", predict_truncation_is_termination),
    ("04.predict", "no row for the initial values (off by one)", predict_no_initial_row),
    ("04.predict", "global np.random instead of the seeded generator", predict_global_rng),
    ("04.predict", "MC moves towards the reward, not the return", predict_mc_with_rewards),
    ("04.predict", "history holds V itself, not copies", predict_history_by_reference),
    ("04.predict", "runs TD whatever the method", predict_always_td),
    ("04.batch_predict", "one sweep, not until convergence", batch_one_sweep),
    ("04.batch_predict", "TD and MC swapped", batch_methods_swapped),
    ("04.batch_predict", "first-visit MC", batch_first_visit),
    ("04.batch_predict", "MC with rewards instead of returns", batch_mc_rewards),
    ("04.batch_predict", "changes the caller's episodes", batch_changes_the_episodes),
    ("04.batch_predict", "no discount", batch_no_discount),
    ("04.batch_predict", "ignores theta, sweeps 3000 times", batch_ignores_theta),
]

RIGHT = [
    ("04.discounted_returns", "a discount matrix", returns_right),
    ("04.td0_update", "(1 - alpha) V + alpha target", td0_right),
    ("04.predict", "episodes recorded, MC returns by a running sum", predict_right),
    ("04.predict", "the mutants' own loop without mistakes", predict_mc_backwards_check),
    ("04.batch_predict", "bincount over (state, target) pairs", batch_right),
]
