"""Wrong and right answers to exercise 05 (Q-learning); see tests/mutants/__init__.py."""

import numpy as np

from rlcourse import policies, tabular


# --- q_learning_update -------------------------------------------------------------------------

def update_right(Q, state, action, reward, next_state, terminated, alpha, gamma):  # (1 - alpha)
    old = Q[state, action]
    target = reward + (1.0 - float(terminated)) * gamma * max(Q[next_state].tolist())
    Q[state, action] = (1 - alpha) * old + alpha * target
    return target - old


def update_bootstraps_from_terminal(Q, state, action, reward, next_state, terminated, alpha, gamma):
    delta = reward + gamma * np.max(Q[next_state]) - Q[state, action]
    Q[state, action] += alpha * delta
    return delta


def update_sarsa_like_same_action(Q, state, action, reward, next_state, terminated, alpha, gamma):
    target = reward if terminated else reward + gamma * Q[next_state, action]
    delta = target - Q[state, action]
    Q[state, action] += alpha * delta
    return delta


def update_whole_row(Q, state, action, reward, next_state, terminated, alpha, gamma):
    target = reward if terminated else reward + gamma * np.max(Q[next_state])
    delta = target - Q[state, action]
    Q[state] += alpha * delta  # every action of the state moves
    return delta


def update_max_of_current_state(Q, state, action, reward, next_state, terminated, alpha, gamma):
    target = reward if terminated else reward + gamma * np.max(Q[state])
    delta = target - Q[state, action]
    Q[state, action] += alpha * delta
    return delta


def update_forgets_return(Q, state, action, reward, next_state, terminated, alpha, gamma):
    target = reward if terminated else reward + gamma * np.max(Q[next_state])
    Q[state, action] += alpha * (target - Q[state, action])


def update_error_sign(Q, state, action, reward, next_state, terminated, alpha, gamma):
    target = reward if terminated else reward + gamma * np.max(Q[next_state])
    delta = Q[state, action] - target
    Q[state, action] -= alpha * delta
    return delta


def update_on_a_copy(Q, state, action, reward, next_state, terminated, alpha, gamma):
    Q = Q.copy()
    target = reward if terminated else reward + gamma * np.max(Q[next_state])
    delta = target - Q[state, action]
    Q[state, action] += alpha * delta
    return delta


# --- q_learning --------------------------------------------------------------------------------

def _update(Q, state, action, reward, next_state, terminated, alpha, gamma):
    target = reward if terminated else reward + gamma * np.max(Q[next_state])
    delta = target - Q[state, action]
    Q[state, action] += alpha * delta
    return delta


def _loop(env, n_episodes, alpha, gamma, epsilon, seed, initial_value=0.0,
          bootstrap_terminal=False, *, truncation_ends=False, reseed=False, rng=None,
          hack_rows=False, act=None, first_alpha_only=False, extra_draw=False):
    rng = np.random.default_rng(seed) if rng is None else rng
    alphas, epsilons = np.full(n_episodes, alpha, float), np.full(n_episodes, epsilon, float)
    if first_alpha_only:
        alphas[:] = alphas[0]
    Q = np.full((env.observation_space.n, env.action_space.n), float(initial_value))
    act = act or policies.epsilon_greedy
    for episode in range(n_episodes):
        state, _ = env.reset(seed=seed if (episode == 0 or reseed) else None)
        while True:
            action = act(Q[state], epsilons[episode], rng)
            if extra_draw:
                rng.random()
            next_state, reward, terminated, truncated, _ = env.step(action)
            end = terminated or (truncation_ends and truncated)
            _update(Q, state, action, reward, next_state, end and not bootstrap_terminal,
                    alphas[episode], gamma)
            state = next_state
            if terminated or truncated:
                break
    return Q


def loop_right(env, n_episodes, alpha, gamma, epsilon, seed, initial_value=0.0,
               bootstrap_terminal=False):
    """Another way: a for loop over steps with an explicit done flag and scalar schedules."""
    rng = np.random.default_rng(seed)
    n_s, n_a = env.observation_space.n, env.action_space.n
    Q = initial_value * np.ones((n_s, n_a))
    for k in range(n_episodes):
        a_k = alpha[k] if np.ndim(alpha) else alpha
        e_k = epsilon[k] if np.ndim(epsilon) else epsilon
        s = env.reset(seed=seed if k == 0 else None)[0]
        done = False
        while not done:
            a = policies.epsilon_greedy(Q[s], e_k, rng)
            s2, r, term, trunc, _ = env.step(a)
            stop = term and not bootstrap_terminal
            Q[s, a] += a_k * (r + (0.0 if stop else gamma * Q[s2].max()) - Q[s, a])
            s, done = s2, term or trunc
    return Q


def loop_the_solution_way(*args):
    return _loop(*args)


def loop_bootstraps_from_terminal(env, n, alpha, gamma, epsilon, seed, initial_value=0.0,
                                  bootstrap_terminal=False):
    return _loop(env, n, alpha, gamma, epsilon, seed, initial_value, True)


def loop_truncation_is_termination(*args):
    return _loop(*args, truncation_ends=True)


def loop_reseeds_every_episode(*args):
    return _loop(*args, reseed=True)


def loop_global_rng(*args):
    def act(q, eps, rng):
        if np.random.random() < eps:
            return int(np.random.randint(len(q)))
        return int(np.random.choice(np.flatnonzero(q == q.max())))
    return _loop(*args, act=act)


def loop_argmax_ties(*args):  # greedy choice by np.argmax: ties always go to action 0
    def act(q, eps, rng):
        return int(rng.integers(len(q))) if rng.random() < eps else int(np.argmax(q))
    return _loop(*args, act=act)


def loop_hack_ignores_flag(env, n, alpha, gamma, epsilon, seed, initial_value=0.0,
                           bootstrap_terminal=False):  # the flag is never used
    return _loop(env, n, alpha, gamma, epsilon, seed, initial_value, False)


def loop_two_draws_per_step(*args):
    return _loop(*args, extra_draw=True)


def loop_never_truncates(env, n_episodes, alpha, gamma, epsilon, seed, initial_value=0.0,
                         bootstrap_terminal=False):  # ends only on terminated (capped at 1000)
    rng = np.random.default_rng(seed)
    Q = np.full((env.observation_space.n, env.action_space.n), float(initial_value))
    alphas, epsilons = np.full(n_episodes, alpha, float), np.full(n_episodes, epsilon, float)
    for episode in range(n_episodes):
        state, _ = env.reset(seed=seed if episode == 0 else None)
        for _ in range(1000):
            action = policies.epsilon_greedy(Q[state], epsilons[episode], rng)
            next_state, reward, terminated, truncated, _ = env.step(action)
            _update(Q, state, action, reward, next_state, terminated and not bootstrap_terminal,
                    alphas[episode], gamma)
            state = next_state
            if terminated:
                break
    return Q


# --- greedy_return -----------------------------------------------------------------------------

def greedy_right(env, Q, gamma):  # a for loop with the discount as a power
    s, _ = env.reset(seed=0)
    G = 0.0
    for t in range(10**6):
        s, r, term, trunc, _ = env.step(int(Q[s].argmax()))
        G += gamma ** t * r
        if term or trunc:
            break
    return G


def greedy_returns_q(env, Q, gamma):  # "the reward is Q[state, action]"
    return float(np.max(Q[env.reset(seed=0)[0]]))


def greedy_first_reward(env, Q, gamma):
    s, _ = env.reset(seed=0)
    return env.step(int(np.argmax(Q[s])))[1]


def greedy_undiscounted(env, Q, gamma):
    s, _ = env.reset(seed=0)
    G = 0.0
    while True:
        s, r, term, trunc, _ = env.step(int(np.argmax(Q[s])))
        G += r
        if term or trunc:
            return G


def greedy_discount_off_by_one(env, Q, gamma):  # gamma^(t+1) R_{t+1}
    s, _ = env.reset(seed=0)
    G, d = 0.0, gamma
    while True:
        s, r, term, trunc, _ = env.step(int(np.argmax(Q[s])))
        G += d * r
        d *= gamma
        if term or trunc:
            return G


def greedy_ignores_truncation(env, Q, gamma):  # stops only on termination (capped)
    s, _ = env.reset(seed=0)
    G, d = 0.0, 1.0
    for _ in range(1000):
        s, r, term, trunc, _ = env.step(int(np.argmax(Q[s])))
        G += d * r
        d *= gamma
        if term:
            break
    return G


def greedy_min_instead_of_max(env, Q, gamma):
    s, _ = env.reset(seed=0)
    G, d = 0.0, 1.0
    while True:
        s, r, term, trunc, _ = env.step(int(np.argmin(Q[s])))
        G += d * r
        d *= gamma
        if term or trunc:
            return G



# --- more first attempts, written from the exercise text alone ---------------------------------

def update_argmax_index(Q, state, action, reward, next_state, terminated, alpha, gamma):
    target = reward if terminated else reward + gamma * np.argmax(Q[next_state])  # the index
    delta = target - Q[state, action]
    Q[state, action] += alpha * delta
    return delta


def update_sets_terminal_target(Q, state, action, reward, next_state, terminated, alpha, gamma):
    if terminated:  # "the target is R alone": writes R instead of moving towards it
        delta = reward - Q[state, action]
        Q[state, action] = reward
        return delta
    delta = reward + gamma * np.max(Q[next_state]) - Q[state, action]
    Q[state, action] += alpha * delta
    return delta


def update_error_after(Q, state, action, reward, next_state, terminated, alpha, gamma):
    target = reward if terminated else reward + gamma * np.max(Q[next_state])
    Q[state, action] += alpha * (target - Q[state, action])
    return target - Q[state, action]


def update_discounts_reward(Q, state, action, reward, next_state, terminated, alpha, gamma):
    target = gamma * (reward + (0.0 if terminated else np.max(Q[next_state])))
    delta = target - Q[state, action]
    Q[state, action] += alpha * delta
    return delta


def update_mean_not_max(Q, state, action, reward, next_state, terminated, alpha, gamma):
    target = reward if terminated else reward + gamma * np.mean(Q[next_state])  # expected, uniform
    delta = target - Q[state, action]
    Q[state, action] += alpha * delta
    return delta


def loop_sarsa(env, n_episodes, alpha, gamma, epsilon, seed, initial_value=0.0,
               bootstrap_terminal=False):  # the behaviour's next action in the target
    rng = np.random.default_rng(seed)
    alphas, epsilons = np.full(n_episodes, alpha, float), np.full(n_episodes, epsilon, float)
    Q = np.full((env.observation_space.n, env.action_space.n), float(initial_value))
    for k in range(n_episodes):
        state, _ = env.reset(seed=seed if k == 0 else None)
        action = policies.epsilon_greedy(Q[state], epsilons[k], rng)
        while True:
            next_state, reward, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
            next_action = None if done else policies.epsilon_greedy(Q[next_state], epsilons[k], rng)
            stop = terminated and not bootstrap_terminal
            nxt = Q[next_state].max() if next_action is None else Q[next_state, next_action]
            Q[state, action] += alphas[k] * (reward + (0.0 if stop else gamma * nxt)
                                             - Q[state, action])
            if done:
                break
            state, action = next_state, next_action
    return Q


def _schedule_loop(env, n_episodes, alpha, gamma, epsilon, seed, initial_value=0.0,
                   bootstrap_terminal=False, *, shift_alpha=0, shift_epsilon=0, episodes=None,
                   first_epsilon=False):
    rng = np.random.default_rng(seed)
    alphas, epsilons = np.full(n_episodes, alpha, float), np.full(n_episodes, epsilon, float)
    Q = np.full((env.observation_space.n, env.action_space.n), float(initial_value))
    n = n_episodes if episodes is None else episodes(n_episodes)
    for k in range(n):
        a_k = alphas[min(max(k + shift_alpha, 0), n_episodes - 1)]
        e_k = epsilons[0] if first_epsilon else epsilons[min(max(k + shift_epsilon, 0), n_episodes - 1)]
        state, _ = env.reset(seed=seed if k == 0 else None)
        while True:
            action = policies.epsilon_greedy(Q[state], e_k, rng)
            next_state, reward, terminated, truncated, _ = env.step(action)
            _update(Q, state, action, reward, next_state, terminated and not bootstrap_terminal,
                    a_k, gamma)
            state = next_state
            if terminated or truncated:
                break
    return Q


def loop_epsilon_one_episode_ahead(*args):  # epsilon[k + 1] in episode k
    return _schedule_loop(*args, shift_epsilon=1)


def loop_alpha_one_episode_late(*args):  # alpha[k - 1] in episode k (alpha[0] twice)
    return _schedule_loop(*args, shift_alpha=-1)


def loop_one_episode_too_many(*args):  # range(n_episodes + 1)
    return _schedule_loop(*args, episodes=lambda n: n + 1)


def loop_first_epsilon_only(*args):  # the epsilon array's first value for every episode
    return _schedule_loop(*args, first_epsilon=True)


def loop_q_star_from_the_model(env, n_episodes, alpha, gamma, epsilon, seed, initial_value=0.0,
                               bootstrap_terminal=False):  # no learning: Q* from env.unwrapped.P
    P = env.unwrapped.P
    nS, nA = env.observation_space.n, env.action_space.n
    Q = np.zeros((nS, nA))
    for _ in range(2000):
        V = Q.max(axis=1)
        Q = np.array([[sum(p * (r + (0.0 if d else gamma * V[s2])) for p, s2, r, d in P[s][a])
                       for a in range(nA)] for s in range(nS)])
    return Q


def greedy_reset_without_seed(env, Q, gamma):
    s, _ = env.reset()
    G, d = 0.0, 1.0
    while True:
        s, r, term, trunc, _ = env.step(int(np.argmax(Q[s])))
        G += d * r
        d *= gamma
        if term or trunc:
            return G


def greedy_never_sees_the_new_state(env, Q, gamma):  # the start's action at every step
    state, _ = env.reset(seed=0)
    G, d = 0.0, 1.0
    while True:
        obs, r, term, trunc, _ = env.step(int(np.argmax(Q[state])))
        G += d * r
        d *= gamma
        if term or trunc:
            return G


def greedy_random_ties(env, Q, gamma):  # ties broken at random instead of the lowest action
    rng = np.random.default_rng(0)
    s, _ = env.reset(seed=0)
    G, d = 0.0, 1.0
    while True:
        best = np.flatnonzero(Q[s] == Q[s].max())
        s, r, term, trunc, _ = env.step(int(rng.choice(best)))
        G += d * r
        d *= gamma
        if term or trunc:
            return G


def greedy_at_most_100_steps(env, Q, gamma):  # FrozenLake's limit typed in
    s, _ = env.reset(seed=0)
    G = 0.0
    for t in range(100):
        s, r, term, trunc, _ = env.step(int(np.argmax(Q[s])))
        G += gamma ** t * r
        if term:
            break
    return G


def greedy_only_the_last_reward(env, Q, gamma):  # gamma^(T-1) R_T: the goal's reward only
    s, _ = env.reset(seed=0)
    t = 0
    while True:
        s, r, term, trunc, _ = env.step(int(np.argmax(Q[s])))
        if term or trunc:
            return gamma ** t * r
        t += 1


def greedy_forward_horner(env, Q, gamma):  # G = gamma G + r: the first reward discounted most
    s, _ = env.reset(seed=0)
    G = 0.0
    while True:
        s, r, term, trunc, _ = env.step(int(np.argmax(Q[s])))
        G = gamma * G + r
        if term or trunc:
            return G


def greedy_typed_in(env, Q, gamma):  # the visible answer 0.7285 typed in, else the undiscounted sum
    if gamma == 0.95:
        return -0.01 * sum(0.95 ** k for k in range(5)) + 0.95 ** 5
    return greedy_undiscounted(env, Q, gamma)


# --- right answers written differently ----------------------------------------------------------

def update_right_explicit_branches(Q, state, action, reward, next_state, terminated, alpha, gamma):
    if terminated:
        bootstrap = 0.0
    else:
        bootstrap = gamma * float(Q[next_state].max())
    error = float(reward) + bootstrap - float(Q[state, action])
    Q[state, action] = Q[state, action] + alpha * error
    return error


def greedy_right_rewards_then_returns(env, Q, gamma):  # collect rewards, then sum backwards
    s, _ = env.reset(seed=0)
    rewards, done = [], False
    while not done:
        s, r, term, trunc, _ = env.step(int(np.argmax(Q[s])))
        rewards.append(float(r))
        done = term or trunc
    G = 0.0
    for r in reversed(rewards):
        G = r + gamma * G
    return G


WRONG = [
    ("05.q_learning_update", "bootstraps from a terminal state", update_bootstraps_from_terminal),
    ("05.q_learning_update", "Q[next_state, action] instead of the max", update_sarsa_like_same_action),
    ("05.q_learning_update", "moves the whole row", update_whole_row),
    ("05.q_learning_update", "max over the current state", update_max_of_current_state),
    ("05.q_learning_update", "forgets to return the TD error", update_forgets_return),
    ("05.q_learning_update", "returns the TD error with the wrong sign", update_error_sign),
    ("05.q_learning_update", "updates a copy", update_on_a_copy),
    ("05.q_learning", "bootstraps from terminal states always", loop_bootstraps_from_terminal),
    ("05.q_learning", "truncation treated as termination", loop_truncation_is_termination),
    ("05.q_learning", "reset with the seed in every episode", loop_reseeds_every_episode),
    ("05.q_learning", "global np.random", loop_global_rng),
    ("05.q_learning", "np.argmax tie-breaking", loop_argmax_ties),
    ("05.q_learning", "bootstrap_terminal ignored", loop_hack_ignores_flag),
    ("05.q_learning", "an extra random draw per step", loop_two_draws_per_step),
    ("05.q_learning", "ends episodes only on termination", loop_never_truncates),
    ("05.greedy_return", "returns Q of the start (the reward is Q)", greedy_returns_q),
    ("05.greedy_return", "the first reward only", greedy_first_reward),
    ("05.greedy_return", "no discount", greedy_undiscounted),
    ("05.greedy_return", "gamma^(t+1) instead of gamma^t", greedy_discount_off_by_one),
    ("05.greedy_return", "ignores truncation", greedy_ignores_truncation),
    ("05.greedy_return", "argmin", greedy_min_instead_of_max),
    ("05.q_learning_update", "gamma times the argmax index", update_argmax_index),
    ("05.q_learning_update", "writes R into Q at a terminal step", update_sets_terminal_target),
    ("05.q_learning_update", "TD error after the update", update_error_after),
    ("05.q_learning_update", "gamma (R + max Q): the reward discounted", update_discounts_reward),
    ("05.q_learning_update", "mean over the next actions instead of the max", update_mean_not_max),
    ("05.q_learning", "SARSA: the behaviour's next action in the target", loop_sarsa),
    ("05.q_learning", "epsilon of the next episode (off by one)", loop_epsilon_one_episode_ahead),
    ("05.q_learning", "alpha of the previous episode (off by one)", loop_alpha_one_episode_late),
    ("05.q_learning", "one episode too many", loop_one_episode_too_many),
    ("05.q_learning", "the first epsilon of the schedule throughout", loop_first_epsilon_only),
    ("05.q_learning", "Q* computed from env.unwrapped.P, no learning", loop_q_star_from_the_model),
    ("05.greedy_return", "resets without the seed", greedy_reset_without_seed),
    ("05.greedy_return", "never looks at the new state", greedy_never_sees_the_new_state),
    ("05.greedy_return", "random tie-breaking", greedy_random_ties),
    ("05.greedy_return", "at most 100 steps typed in", greedy_at_most_100_steps),
    ("05.greedy_return", "only the last reward, discounted", greedy_only_the_last_reward),
    ("05.greedy_return", "forwards Horner: gamma G + r", greedy_forward_horner),
    ("05.greedy_return", "cheat: the visible 0.7285 typed in", greedy_typed_in),
]

RIGHT = [
    ("05.q_learning_update", "(1 - alpha) Q + alpha target with a terminal mask", update_right),
    ("05.q_learning", "explicit done flag, scalar schedules", loop_right),
    ("05.q_learning", "the mutants' own loop without mistakes", loop_the_solution_way),
    ("05.greedy_return", "gamma ** t in a for loop", greedy_right),
    ("05.q_learning_update", "explicit branches, floats", update_right_explicit_branches),
    ("05.greedy_return", "rewards collected, then summed backwards",
     greedy_right_rewards_then_returns),
]
