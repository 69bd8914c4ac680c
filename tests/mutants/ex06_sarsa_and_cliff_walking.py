"""Wrong and right answers to exercise 06 (SARSA and the cliff); see tests/mutants/__init__.py."""

import numpy as np

from rlcourse import policies, tabular


# --- expected_sarsa_update ---------------------------------------------------------------------

def expected_right(Q, state, action, reward, next_state, terminated, alpha, gamma, epsilon):
    """Another way: epsilon times the mean plus (1 - epsilon) times the max."""
    row = Q[next_state].tolist()
    value = 0.0 if terminated else epsilon * sum(row) / len(row) + (1 - epsilon) * max(row)
    old = Q[state, action]
    Q[state, action] = old + alpha * (reward + gamma * value - old)
    return reward + gamma * value - old


def _expected(Q, state, action, reward, next_state, terminated, alpha, gamma, epsilon, *,
              value=None, terminal_bootstrap=False):
    row = np.asarray(Q[next_state], dtype=float)
    if value is None:
        best = row == row.max()
        pi = epsilon / len(row) + (1 - epsilon) * best / best.sum()
        expected = pi @ row
    else:
        expected = value(row, epsilon)
    target = reward if (terminated and not terminal_bootstrap) else reward + gamma * expected
    delta = target - Q[state, action]
    Q[state, action] += alpha * delta
    return delta


def expected_max(*args):  # Q-learning's target
    return _expected(*args, value=lambda row, eps: row.max())


def expected_mean(*args):  # the uniform policy's expectation
    return _expected(*args, value=lambda row, eps: row.mean())


def expected_no_share_for_greedy(*args):  # greedy action gets 1 - epsilon only
    def value(row, eps):
        pi = np.full(len(row), eps / len(row))
        pi[np.argmax(row)] = 1 - eps
        return pi @ row
    return _expected(*args, value=value)


def expected_ties_each_full(*args):  # every tied action gets 1 - epsilon (sums above 1)
    def value(row, eps):
        best = row == row.max()
        return (eps / len(row) + (1 - eps) * best) @ row
    return _expected(*args, value=value)


def expected_bootstraps_from_terminal(Q, state, action, reward, next_state, terminated, alpha,
                                      gamma, epsilon):
    return _expected(Q, state, action, reward, next_state, terminated, alpha, gamma, epsilon,
                     terminal_bootstrap=True)


def expected_epsilon_swapped(*args):  # epsilon on the greedy action, 1 - epsilon spread
    def value(row, eps):
        return (1 - eps) * row.mean() + eps * row.max()
    return _expected(*args, value=value)


def expected_forgets_return(Q, state, action, reward, next_state, terminated, alpha, gamma,
                            epsilon):
    _expected(Q, state, action, reward, next_state, terminated, alpha, gamma, epsilon)


# --- td_control --------------------------------------------------------------------------------

def _control(env, method, n_episodes, alpha, gamma, epsilon, seed, initial_value=0.0, *,
             sarsa_max=False, resample=False, truncation_ends=False, terminal_action=False,
             rng=None, returns_discounted=False, skip_last_reward=False, q_uses_sarsa=False):
    rng = np.random.default_rng(seed) if rng is None else rng
    Q = np.full((env.observation_space.n, env.action_space.n), float(initial_value))
    returns = np.zeros(n_episodes)
    for episode in range(n_episodes):
        state, _ = env.reset(seed=seed if episode == 0 else None)
        action = policies.epsilon_greedy(Q[state], epsilon, rng)
        t = 0
        while True:
            if resample:  # chooses again instead of taking the action it bootstrapped from
                action = policies.epsilon_greedy(Q[state], epsilon, rng)
            next_state, reward, terminated, truncated, _ = env.step(action)
            end = terminated or (truncation_ends and truncated)
            if not (skip_last_reward and (terminated or truncated)):
                returns[episode] += reward * (gamma ** t if returns_discounted else 1.0)
            t += 1
            if terminal_action or not terminated:
                next_action = policies.epsilon_greedy(Q[next_state], epsilon, rng)
            else:
                next_action = None
            if method == "sarsa" or (method == "q_learning" and q_uses_sarsa):
                if sarsa_max:
                    bootstrap = np.max(Q[next_state])
                else:
                    bootstrap = Q[next_state, next_action] if next_action is not None else 0.0
                target = reward if (end and not terminal_action) else reward + gamma * bootstrap
                Q[state, action] += alpha * (target - Q[state, action])
            elif method == "q_learning":
                tabular.q_learning_update(Q, state, action, reward, next_state, end, alpha,
                                          gamma)
            else:
                _expected(Q, state, action, reward, next_state, end, alpha, gamma, epsilon)
            state, action = next_state, next_action
            if terminated or truncated:
                break
    return Q, returns


def control_right(env, method, n_episodes, alpha, gamma, epsilon, seed, initial_value=0.0):
    """Another way: one target function per method, a done flag, a running total."""
    rng = np.random.default_rng(seed)
    Q = np.ones((env.observation_space.n, env.action_space.n)) * initial_value
    targets = {
        "sarsa": lambda r, s2, a2: r + gamma * Q[s2, a2],
        "q_learning": None,
        "expected_sarsa": lambda r, s2, a2: r + gamma * (
            epsilon * Q[s2].mean() + (1 - epsilon) * Q[s2].max()),
    }
    totals = []
    for k in range(n_episodes):
        s = env.reset(seed=seed if k == 0 else None)[0]
        a = policies.epsilon_greedy(Q[s], epsilon, rng)
        total, done = 0.0, False
        while not done:
            s2, r, term, trunc, _ = env.step(a)
            total += r
            a2 = policies.epsilon_greedy(Q[s2], epsilon, rng) if not term else None
            if method == "q_learning":
                tabular.q_learning_update(Q, s, a, r, s2, term, alpha, gamma)
            else:
                target = r if term else targets[method](r, s2, a2)
                Q[s, a] += alpha * (target - Q[s, a])
            s, a, done = s2, a2, term or trunc
        totals.append(total)
    return Q, np.array(totals)


def control_the_mutants_way(*args):
    return _control(*args)


def control_sarsa_uses_max(*args):
    return _control(*args, sarsa_max=True)


def control_resamples_the_action(*args):
    return _control(*args, resample=True)


def control_truncation_is_termination(*args):
    return _control(*args, truncation_ends=True)


def control_next_action_at_terminal(*args):  # draws A' in a hole and bootstraps from it
    return _control(*args, terminal_action=True)


def control_global_rng(env, method, n_episodes, alpha, gamma, epsilon, seed, initial_value=0.0):
    return _control(env, method, n_episodes, alpha, gamma, epsilon, seed, initial_value,
                    rng=np.random.default_rng())  # unseeded


def control_discounted_returns(*args):
    return _control(*args, returns_discounted=True)


def control_loses_the_last_reward(*args):
    return _control(*args, skip_last_reward=True)


def control_q_learning_is_sarsa(*args):
    return _control(*args, q_uses_sarsa=True)


WRONG = [
    ("06.expected_sarsa_update", "the max (Q-learning)", expected_max),
    ("06.expected_sarsa_update", "the plain mean", expected_mean),
    ("06.expected_sarsa_update", "greedy action gets 1 - epsilon only", expected_no_share_for_greedy),
    ("06.expected_sarsa_update", "every tied action gets 1 - epsilon", expected_ties_each_full),
    ("06.expected_sarsa_update", "bootstraps from a terminal state", expected_bootstraps_from_terminal),
    ("06.expected_sarsa_update", "epsilon and 1 - epsilon swapped", expected_epsilon_swapped),
    ("06.expected_sarsa_update", "forgets to return the TD error", expected_forgets_return),
    ("06.td_control", "SARSA bootstraps from the max", control_sarsa_uses_max),
    ("06.td_control", "takes a freshly drawn action, not A'", control_resamples_the_action),
    ("06.td_control", "truncation treated as termination", control_truncation_is_termination),
    ("06.td_control", "draws a next action in a terminal state", control_next_action_at_terminal),
    ("06.td_control", "an unseeded generator", control_global_rng),
    ("06.td_control", "discounted returns", control_discounted_returns),
    ("06.td_control", "loses the last reward of each episode", control_loses_the_last_reward),
    ("06.td_control", "SARSA's target for Q-learning too", control_q_learning_is_sarsa),
]

RIGHT = [
    ("06.expected_sarsa_update", "epsilon * mean + (1 - epsilon) * max", expected_right),
    ("06.td_control", "a target function per method", control_right),
    ("06.td_control", "the mutants' own loop without mistakes", control_the_mutants_way),
]


# --- more first attempts, written from the exercise text alone ---------------------------------

def expected_argmax_gets_the_share(*args):  # right: tied actions have the same value
    def value(row, eps):
        pi = np.full(len(row), eps / len(row))
        pi[np.argmax(row)] += 1 - eps
        return pi @ row
    return _expected(*args, value=value)


def expected_epsilon_over_the_others(*args):  # eps / (n - 1) to the others, 1 - eps to greedy
    def value(row, eps):
        pi = np.full(len(row), eps / (len(row) - 1))
        pi[np.argmax(row)] = 1 - eps
        return pi @ row
    return _expected(*args, value=value)


def expected_row_of_the_current_state(Q, state, action, reward, next_state, terminated, alpha,
                                      gamma, epsilon):  # Q[state] where Q[next_state] belongs
    return _expected(Q, state, action, reward, state, terminated, alpha, gamma, epsilon)


def expected_no_alpha(Q, state, action, reward, next_state, terminated, alpha, gamma, epsilon):
    row = Q[next_state]
    best = row == row.max()
    pi = epsilon / len(row) + (1 - epsilon) * best / best.sum()
    target = reward if terminated else reward + gamma * float(pi @ row)
    delta = target - Q[state, action]
    Q[state, action] = target  # the target written in, as if alpha were 1
    return delta


def expected_error_after_the_update(Q, state, action, reward, next_state, terminated, alpha,
                                    gamma, epsilon):
    row = Q[next_state]
    best = row == row.max()
    pi = epsilon / len(row) + (1 - epsilon) * best / best.sum()
    target = reward if terminated else reward + gamma * float(pi @ row)
    Q[state, action] += alpha * (target - Q[state, action])
    return target - Q[state, action]


def _control2(env, method, n_episodes, alpha, gamma, epsilon, seed, initial_value=0.0, *,
              draw_after=False, reseed_env=False, rng_per_episode=False, keep_total=False,
              zeros=False):
    rng = np.random.default_rng(seed)
    Q = np.full((env.observation_space.n, env.action_space.n),
                0.0 if zeros else float(initial_value))
    returns, total = np.zeros(n_episodes), 0.0
    for episode in range(n_episodes):
        if rng_per_episode:
            rng = np.random.default_rng(seed)
        state, _ = env.reset(seed=seed if (episode == 0 or reseed_env) else None)
        action = policies.epsilon_greedy(Q[state], epsilon, rng)
        if not keep_total:
            total = 0.0
        while True:
            next_state, reward, terminated, truncated, _ = env.step(action)
            total += reward
            draw = None if terminated else (lambda s=next_state: policies.epsilon_greedy(
                Q[s], epsilon, rng))
            next_action = draw() if (draw is not None and not draw_after) else None
            if method == "sarsa":
                if draw_after and draw is not None:
                    next_action = draw()
                bootstrap = 0.0 if terminated else Q[next_state, next_action]
                Q[state, action] += alpha * (reward + gamma * bootstrap - Q[state, action])
            elif method == "q_learning":
                tabular.q_learning_update(Q, state, action, reward, next_state, terminated,
                                          alpha, gamma)
            else:
                _expected(Q, state, action, reward, next_state, terminated, alpha, gamma,
                          epsilon)
            if draw_after and draw is not None and next_action is None:
                next_action = draw()  # after the update: Q has changed
            state, action = next_state, next_action
            if terminated or truncated:
                break
        returns[episode] = total
    return Q, returns


def control_draws_the_next_action_after_the_update(*args):
    return _control2(*args, draw_after=True)


def control_resets_with_the_seed_every_episode(*args):
    return _control2(*args, reseed_env=True)


def control_new_generator_every_episode(*args):
    return _control2(*args, rng_per_episode=True)


def control_running_total_never_reset(*args):  # returns[k] is the total up to episode k
    return _control2(*args, keep_total=True)


def control_ignores_initial_value(*args):
    return _control2(*args, zeros=True)


def expected_greedy_gets_its_share_twice(*args):  # eps / n + (1 - eps) + eps / n again
    def value(row, eps):
        pi = np.full(len(row), eps / len(row))
        best = row == row.max()
        pi = pi + best * ((1 - eps) / best.sum() + eps / len(row))
        return pi @ row
    return _expected(*args, value=value)


WRONG += [
    ("06.expected_sarsa_update", "eps / (n - 1) to the others, 1 - eps to the greedy one",
     expected_epsilon_over_the_others),
    ("06.expected_sarsa_update", "the expectation over Q[state]",
     expected_row_of_the_current_state),
    ("06.expected_sarsa_update", "no alpha: the target written in", expected_no_alpha),
    ("06.expected_sarsa_update", "the greedy actions get epsilon / n twice",
     expected_greedy_gets_its_share_twice),
    ("06.expected_sarsa_update", "TD error after the update", expected_error_after_the_update),
    ("06.td_control", "draws A' after the update",
     control_draws_the_next_action_after_the_update),
    ("06.td_control", "resets with the seed every episode",
     control_resets_with_the_seed_every_episode),
    ("06.td_control", "a new generator every episode", control_new_generator_every_episode),
    ("06.td_control", "the running total is never reset", control_running_total_never_reset),
    ("06.td_control", "initial_value ignored", control_ignores_initial_value),
]

RIGHT += [
    ("06.expected_sarsa_update", "np.argmax gives one tied action the greedy share (tied "
     "values are equal, so the expectation is the same)", expected_argmax_gets_the_share),
]
