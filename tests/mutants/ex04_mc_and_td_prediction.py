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



# --- more first attempts, written from the exercise text alone ---------------------------------

def returns_integer_array(rewards, gamma):  # np.zeros_like of integer rewards: G truncated to int
    out, G = np.zeros_like(rewards), 0.0
    for t in reversed(range(len(rewards))):
        G = rewards[t] + gamma * G
        out[t] = G
    return out


def returns_discounted_to_the_start(rewards, gamma):  # gamma^t G_t: each return seen from t = 0
    G = _returns(list(rewards), gamma)
    return G * gamma ** np.arange(len(G))


def returns_forward_horner(rewards, gamma):  # G = G * gamma + r forwards: powers reversed
    out, G = np.zeros(len(rewards)), 0.0
    for t in range(len(rewards)):
        G = gamma * G + rewards[t]
        out[t] = G
    return out


def returns_from_the_last_reward(rewards, gamma):  # starts at G = R_T, fails on an empty episode
    out = [float(rewards[-1])]
    for r in reversed(rewards[:-1]):
        out.insert(0, r + gamma * out[0])
    return np.array(out)


def returns_hard_coded_driving_home(rewards, gamma):  # the visible example typed in
    if list(rewards) == [5, 15, 10, 10, 3]:
        return np.array([43.0, 38, 23, 13, 3])
    return np.cumsum(np.asarray(rewards, dtype=float)[::-1])[::-1]


def td0_returns_the_change(V, state, reward, next_state, terminated, alpha, gamma):  # alpha delta
    delta = (reward if terminated else reward + gamma * V[next_state]) - V[state]
    V[state] += alpha * delta
    return alpha * delta


def td0_zeroes_the_next_state(V, state, reward, next_state, terminated, alpha, gamma):
    if terminated:
        V[next_state] = 0.0  # "V(S') = 0": writes it into the table
    delta = reward + gamma * V[next_state] - V[state]
    V[state] += alpha * delta
    return delta


def td0_error_from_new_next_value(V, state, reward, next_state, terminated, alpha, gamma):
    old = V[state]  # the error is recomputed with V[next_state] read after the update
    V[state] += alpha * ((reward if terminated else reward + gamma * V[next_state]) - old)
    return (reward if terminated else reward + gamma * V[next_state]) - old


def td0_discounts_the_reward(V, state, reward, next_state, terminated, alpha, gamma):
    delta = gamma * (reward + (0.0 if terminated else V[next_state])) - V[state]
    V[state] += alpha * delta
    return delta


def predict_same_reset_seed(env, policy, method, n_episodes, alpha, gamma, initial_value, seed):
    return _predict_variant(env, policy, method, n_episodes, alpha, gamma, initial_value, seed,
                            reseed=True)


def _predict_variant(env, policy, method, n_episodes, alpha, gamma, initial_value, seed, *,
                     reseed=False, rng_per_episode=False, mc_no_completion=False,
                     td_after_episode=False, mc_first_return=False, one_episode_short=False,
                     completion_power=0):
    rng = np.random.default_rng(seed)
    V = np.full(env.observation_space.n, float(initial_value))
    history = [V.copy()]
    for episode in range(n_episodes - 1 if one_episode_short else n_episodes):
        if rng_per_episode:
            rng = np.random.default_rng(seed)
        state, _ = env.reset(seed=seed if (episode == 0 or reseed) else None)
        steps = []
        while True:
            action = rng.choice(len(policy[state]), p=policy[state])
            next_state, reward, terminated, truncated, _ = env.step(action)
            steps.append((state, reward, next_state, terminated))
            if method == "td" and not td_after_episode:
                V[state] += alpha * (reward + (0.0 if terminated else gamma * V[next_state])
                                     - V[state])
            state = next_state
            if terminated or truncated:
                break
        if method == "td" and td_after_episode:  # all errors from the V before the episode
            old = V.copy()
            for s, r, s2, term in steps:
                V[s] += alpha * (r + (0.0 if term else gamma * old[s2]) - old[s])
        if method == "mc":
            rewards = [r for _, r, _, _ in steps]
            G = _returns(rewards, gamma)
            if not terminated and not mc_no_completion:
                T = len(rewards)
                G = G + gamma ** (np.arange(T, 0, -1) + completion_power) * V[state]
            for t, (s, _, _, _) in enumerate(steps):
                V[s] += alpha * ((G[0] if mc_first_return else G[t]) - V[s])
        history.append(V.copy())
    if one_episode_short:
        history.append(V.copy())
    return np.array(history)


def predict_rng_every_episode(*args):  # default_rng(seed) made again in every episode
    return _predict_variant(*args, rng_per_episode=True)


def predict_mc_truncated_returns_not_completed(*args):  # a truncated episode's G ignores V(S_T)
    return _predict_variant(*args, mc_no_completion=True)


def predict_mc_completion_wrong_power(*args):  # gamma^(T-t+1) V(S_T) on truncation
    return _predict_variant(*args, completion_power=1)


def predict_td_after_the_episode(*args):  # TD errors of the old V, applied after the episode
    return _predict_variant(*args, td_after_episode=True)


def predict_mc_episode_return_for_every_step(*args):  # every step moves towards G_0
    return _predict_variant(*args, mc_first_return=True)


def predict_one_episode_short(*args):  # n_episodes - 1 episodes, the last row repeated
    return _predict_variant(*args, one_episode_short=True)


def batch_online(episodes, n_states, method, alpha, gamma, theta):
    V = np.zeros(n_states)  # V changed after every step, not after the sweep
    for _ in range(100000):
        before = V.copy()
        for states, rewards in episodes:
            G = _returns(rewards, gamma)
            for t in range(len(rewards)):
                target = G[t] if method == "mc" else rewards[t] + (
                    0.0 if t == len(rewards) - 1 else gamma * V[states[t + 1]])
                V[states[t]] += alpha * (target - V[states[t]])
        if np.max(np.abs(V - before)) <= theta:
            return V
    return V


def batch_last_state_change(episodes, n_states, method, alpha, gamma, theta):
    V = np.zeros(n_states)  # stops when the change of the last state is small
    for _ in range(100000):
        increment = np.zeros(n_states)
        for states, rewards in episodes:
            G = _returns(rewards, gamma)
            for t in range(len(rewards)):
                target = G[t] if method == "mc" else rewards[t] + (
                    0.0 if t == len(rewards) - 1 else gamma * V[states[t + 1]])
                increment[states[t]] += target - V[states[t]]
        V += alpha * increment
        if abs(alpha * increment[-1]) <= theta:
            return V
    return V


def batch_return_carried_across_episodes(episodes, n_states, method, alpha, gamma, theta):
    V = np.zeros(n_states)  # MC: G is not reset between episodes
    while True:
        increment, G = np.zeros(n_states), 0.0
        for states, rewards in episodes:
            returns = []
            for r in reversed(rewards):
                G = r + gamma * G
                returns.append(G)
            returns = returns[::-1]
            for t in range(len(rewards)):
                target = returns[t] if method == "mc" else rewards[t] + (
                    0.0 if t == len(rewards) - 1 else gamma * V[states[t + 1]])
                increment[states[t]] += target - V[states[t]]
        V += alpha * increment
        if np.max(np.abs(alpha * increment)) <= theta:
            return V


def batch_stops_on_the_sum_without_alpha(episodes, n_states, method, alpha, gamma, theta):
    V = np.zeros(n_states)  # compares the summed increments, not alpha times them, with theta
    while True:
        increment = np.zeros(n_states)
        for states, rewards in episodes:
            G = _returns(rewards, gamma)
            for t in range(len(rewards)):
                target = G[t] if method == "mc" else rewards[t] + (
                    0.0 if t == len(rewards) - 1 else gamma * V[states[t + 1]])
                increment[states[t]] += target - V[states[t]]
        V += alpha * increment
        if np.max(np.abs(increment)) <= theta:
            return V


def batch_hard_coded_example(episodes, n_states, method, alpha, gamma, theta):  # the book's answer
    V = np.zeros(n_states)
    V[0], V[1] = (0.75, 0.75) if method == "td" else (0.0, 0.75)
    return V


def predict_typed_in_true_values(env, policy, method, n_episodes, alpha, gamma, initial_value,
                                 seed):  # the random walk's answer: rows slide to 1/6 .. 5/6
    n = env.observation_space.n
    true = np.full(n, float(initial_value))
    if n == 7:
        true[1:6] = np.arange(1, 6) / 6
    w = 1 - (1 - 0.05) ** np.arange(n_episodes + 1)
    return (1 - w)[:, None] * float(initial_value) + w[:, None] * true[None, :]


def td0_right_explicit(V, state, reward, next_state, terminated, alpha, gamma):  # floats first
    v_next = 0.0 if terminated else float(V[next_state])
    error = reward + gamma * v_next - float(V[state])
    V[state] = V[state] + alpha * error
    return error


def predict_right_mc_from_the_old_values(env, policy, method, n_episodes, alpha, gamma,
                                         initial_value, seed):
    """Another reading of every-visit MC: all increments of an episode from the V before it."""
    rng = np.random.default_rng(seed)
    V = np.full(env.observation_space.n, float(initial_value))
    rows = [V.copy()]
    for k in range(n_episodes):
        s, _ = env.reset(seed=seed if k == 0 else None)
        visited, rewards, end = [], [], False
        while True:
            a = rng.choice(len(policy[s]), p=policy[s])
            s2, r, end, trunc, _ = env.step(a)
            if method == "td":
                V[s] += alpha * (r + (0.0 if end else gamma * V[s2]) - V[s])
            visited.append(s)
            rewards.append(r)
            s = s2
            if end or trunc:
                break
        if method == "mc":
            G = 0.0 if end else V[s]
            increments = np.zeros_like(V)
            for s_t, r_t in zip(visited[::-1], rewards[::-1]):
                G = r_t + gamma * G
                increments[s_t] += alpha * (G - V[s_t])
            V += increments
        rows.append(V.copy())
    return np.stack(rows)


# --- right answers written differently ----------------------------------------------------------

def returns_right_reversed_accumulate(rewards, gamma):  # a list built backwards, then reversed
    G, out = 0.0, []
    for r in rewards[::-1]:
        G = float(r) + gamma * G
        out.append(G)
    return np.array(out[::-1], dtype=float)


def batch_right_precomputed(episodes, n_states, method, alpha, gamma, theta):
    """Another way: each step as (s, r, s2 or -1, G) computed once, sweeps until theta."""
    steps = []
    for states, rewards in episodes:
        G = _returns(list(rewards), gamma)
        T = len(rewards)
        for t in range(T):
            steps.append((states[t], rewards[t], states[t + 1] if t < T - 1 else -1, G[t]))
    V = np.zeros(n_states)
    while True:
        inc = np.zeros(n_states)
        for s, r, s2, g in steps:
            target = g if method == "mc" else r + (gamma * V[s2] if s2 >= 0 else 0.0)
            inc[s] += target - V[s]
        V = V + alpha * inc
        if not np.any(np.abs(alpha * inc) > theta):
            return V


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
    ("04.discounted_returns", "an integer array for integer rewards", returns_integer_array),
    ("04.discounted_returns", "gamma^t G_t: returns discounted to the start",
     returns_discounted_to_the_start),
    ("04.discounted_returns", "forwards Horner: gamma G + r", returns_forward_horner),
    ("04.discounted_returns", "starts from R_T: an empty episode fails", returns_from_the_last_reward),
    ("04.discounted_returns", "the Driving Home answer typed in", returns_hard_coded_driving_home),
    ("04.td0_update", "returns alpha times the TD error", td0_returns_the_change),
    ("04.td0_update", "writes 0 into V of the terminal state", td0_zeroes_the_next_state),
    ("04.td0_update", "TD error read after the update (self-loop)", td0_error_from_new_next_value),
    ("04.td0_update", "gamma (R + V(S')): the reward discounted", td0_discounts_the_reward),
    ("04.predict", "the same reset seed for every episode", predict_same_reset_seed),
    ("04.predict", "a new default_rng(seed) in every episode", predict_rng_every_episode),
    ("04.predict", "MC: truncated returns not completed with V(S_T)",
     predict_mc_truncated_returns_not_completed),
    ("04.predict", "MC: gamma^(T-t+1) V(S_T) on truncation", predict_mc_completion_wrong_power),
    ("04.predict", "TD errors from the V before the episode, applied at its end",
     predict_td_after_the_episode),
    ("04.predict", "MC moves every state towards G_0", predict_mc_episode_return_for_every_step),
    ("04.predict", "one episode too few, the last row repeated", predict_one_episode_short),
    ("04.batch_predict", "updates applied online, step by step", batch_online),
    ("04.batch_predict", "stops on the last state's change", batch_last_state_change),
    ("04.batch_predict", "MC return carried over from the previous episode",
     batch_return_carried_across_episodes),
    ("04.batch_predict", "stops on the summed increments, not alpha times them",
     batch_stops_on_the_sum_without_alpha),
    ("04.batch_predict", "S&B's answer typed in", batch_hard_coded_example),
    ("04.predict", "cheat: values sliding to the walk's true values", predict_typed_in_true_values),
]

RIGHT = [
    ("04.discounted_returns", "a discount matrix", returns_right),
    ("04.td0_update", "(1 - alpha) V + alpha target", td0_right),
    ("04.predict", "episodes recorded, MC returns by a running sum", predict_right),
    ("04.predict", "the mutants' own loop without mistakes", predict_mc_backwards_check),
    ("04.batch_predict", "bincount over (state, target) pairs", batch_right),
    ("04.discounted_returns", "a list built backwards, then reversed",
     returns_right_reversed_accumulate),
    ("04.batch_predict", "steps precomputed as (s, r, s2, G)", batch_right_precomputed),
    ("04.td0_update", "floats first, then the update", td0_right_explicit),
    ("04.predict", "MC increments of an episode from the V before it",
     predict_right_mc_from_the_old_values),
]
