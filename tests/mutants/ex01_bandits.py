"""Wrong and right answers to exercise 01 (bandits); see tests/mutants/__init__.py."""

import math

import numpy as np


# --- epsilon_greedy ----------------------------------------------------------------------------

def eg_right(Q, epsilon, rng):  # random ties by shuffling, exploration by rng.uniform
    if rng.uniform() < epsilon:
        return int(rng.choice(len(Q)))
    order = rng.permutation(len(Q))
    return int(order[np.argmax(Q[order])])


def eg_first_maximum(Q, epsilon, rng):
    return int(rng.integers(len(Q))) if rng.random() < epsilon else int(np.argmax(Q))


def eg_global_random(Q, epsilon, rng):
    if np.random.random() < epsilon:
        return int(np.random.randint(len(Q)))
    return int(np.random.choice(np.flatnonzero(Q == Q.max())))


def eg_explores_only_other_arms(Q, epsilon, rng):
    best = int(rng.choice(np.flatnonzero(Q == Q.max())))
    if rng.random() < epsilon:
        return int(rng.choice([a for a in range(len(Q)) if a != best]))
    return best


def eg_epsilon_the_wrong_way_round(Q, epsilon, rng):
    if rng.random() > epsilon:
        return int(rng.integers(len(Q)))
    return int(rng.choice(np.flatnonzero(Q == Q.max())))


def eg_off_by_one_arm(Q, epsilon, rng):  # never explores the last arm
    if rng.random() < epsilon:
        return int(rng.integers(len(Q) - 1))
    return int(rng.choice(np.flatnonzero(Q == Q.max())))


def eg_returns_float(Q, epsilon, rng):
    if rng.random() < epsilon:
        return float(rng.integers(len(Q)))
    return float(rng.choice(np.flatnonzero(Q == Q.max())))


def eg_sorts_q_in_place(Q, epsilon, rng):
    if rng.random() < epsilon:
        return int(rng.integers(len(Q)))
    best = int(rng.choice(np.flatnonzero(Q == Q.max())))
    Q.sort()
    return best


# --- update_estimate ---------------------------------------------------------------------------

def ue_right(Q, N, action, reward):  # the average from the old sum
    total = Q[action] * N[action] + reward
    N[action] = N[action] + 1
    Q[action] = total / N[action]


def ue_returns_copies(Q, N, action, reward):
    Q, N = Q.copy(), N.copy()
    N[action] += 1
    Q[action] += (reward - Q[action]) / N[action]
    return Q, N


def ue_step_before_count(Q, N, action, reward):
    Q[action] += (reward - Q[action]) / (N[action] + 2)
    N[action] += 1


def ue_constant_step(Q, N, action, reward):
    N[action] += 1
    Q[action] += 0.1 * (reward - Q[action])


def ue_forgets_the_count(Q, N, action, reward):
    Q[action] += (reward - Q[action]) / max(N[action], 1)


def ue_updates_every_arm(Q, N, action, reward):
    N[action] += 1
    Q += (reward - Q) / N[action]


def ue_wrong_sign(Q, N, action, reward):
    N[action] += 1
    Q[action] -= (reward - Q[action]) / N[action]


def ue_rebinds_instead_of_writing(Q, N, action, reward):
    N = N + np.eye(len(N))[action]
    Q = Q + np.eye(len(Q))[action] * (reward - Q[action]) / N[action]


# --- ucb_scores --------------------------------------------------------------------------------

def ucb_right(Q, N, t, c):  # errstate and np.where
    with np.errstate(divide="ignore", invalid="ignore"):
        bonus = c * np.sqrt(np.log(t) / N)
    return np.where(N == 0, np.inf, Q + bonus)


def ucb_nan_at_the_first_step(Q, N, t, c):
    with np.errstate(divide="ignore", invalid="ignore"):
        return Q + c * np.sqrt(np.log(t) / N)


def ucb_log10(Q, N, t, c):
    scores = np.full(len(Q), np.inf)
    tried = N > 0
    scores[tried] = Q[tried] + c * np.sqrt(math.log10(t) / N[tried])
    return scores


def ucb_no_square_root(Q, N, t, c):
    scores = np.full(len(Q), np.inf)
    tried = N > 0
    scores[tried] = Q[tried] + c * math.log(t) / N[tried]
    return scores


def ucb_untried_zero(Q, N, t, c):
    scores = np.zeros(len(Q))
    tried = N > 0
    scores[tried] = Q[tried] + c * np.sqrt(math.log(t) / N[tried])
    return scores


def ucb_n_plus_one(Q, N, t, c):  # avoids the division by zero and loses the infinity
    return Q + c * np.sqrt(math.log(t) / (N + 1))


def ucb_minus_bonus(Q, N, t, c):
    scores = np.full(len(Q), np.inf)
    tried = N > 0
    scores[tried] = Q[tried] - c * np.sqrt(math.log(t) / N[tried])
    return scores


def ucb_returns_the_arm(Q, N, t, c):
    scores = np.full(len(Q), np.inf)
    tried = N > 0
    scores[tried] = Q[tried] + c * np.sqrt(math.log(t) / N[tried])
    return int(np.argmax(scores))


# --- thompson_step -----------------------------------------------------------------------------

def ts_right(alpha, beta, pull, rng):  # one draw per arm in a loop; ties impossible
    theta = [rng.beta(a, b) for a, b in zip(alpha, beta)]
    arm = max(range(len(theta)), key=theta.__getitem__)
    reward = pull(arm)
    if reward:
        alpha[arm] += 1
    else:
        beta[arm] += 1
    return arm, reward


def ts_global_random(alpha, beta, pull, rng):
    arm = int(np.argmax(np.random.beta(alpha, beta)))
    reward = pull(arm)
    alpha[arm] += reward
    beta[arm] += 1 - reward
    return arm, reward


def ts_greedy_means(alpha, beta, pull, rng):
    arm = int(np.argmax(alpha / (alpha + beta)))
    reward = pull(arm)
    alpha[arm] += reward
    beta[arm] += 1 - reward
    return arm, reward


def ts_beta_arguments_swapped(alpha, beta, pull, rng):
    arm = int(np.argmax(rng.beta(beta, alpha)))
    reward = pull(arm)
    alpha[arm] += reward
    beta[arm] += 1 - reward
    return arm, reward


def ts_updates_every_arm(alpha, beta, pull, rng):
    arm = int(np.argmax(rng.beta(alpha, beta)))
    reward = pull(arm)
    alpha += reward
    beta += 1 - reward
    return arm, reward


def ts_reward_to_beta(alpha, beta, pull, rng):
    arm = int(np.argmax(rng.beta(alpha, beta)))
    reward = pull(arm)
    alpha[arm] += 1 - reward
    beta[arm] += reward
    return arm, reward


def ts_pulls_twice(alpha, beta, pull, rng):
    arm = int(np.argmax(rng.beta(alpha, beta)))
    reward = pull(arm)
    alpha[arm] += reward
    beta[arm] += 1 - reward
    return arm, pull(arm)


def ts_argmin(alpha, beta, pull, rng):
    arm = int(np.argmin(rng.beta(alpha, beta)))
    reward = pull(arm)
    alpha[arm] += reward
    beta[arm] += 1 - reward
    return arm, reward


# --- run_testbed -------------------------------------------------------------------------------

def _choose(agent, param, Q, N, t, rng, ucb_t=None):
    if agent == "ucb":
        with np.errstate(divide="ignore", invalid="ignore"):
            scores = np.where(N == 0, np.inf, Q + param * np.sqrt(np.log(ucb_t or t) / N))
        return int(rng.choice(np.flatnonzero(scores == scores.max())))
    if rng.random() < param:
        return int(rng.integers(len(Q)))
    return int(rng.choice(np.flatnonzero(Q == Q.max())))


def _testbed(q_star, agent, param, steps, seed, *, reset=True, noise=True, optimal_by_q=False,
             global_noise=False, one_bandit=False, epsilon=None, per_run=False):
    rng = np.random.default_rng(seed)
    runs, k = q_star.shape
    rewards, optimal = np.zeros((runs, steps)), np.zeros((runs, steps))
    Q, N = np.zeros(k), np.zeros(k)
    for run in range(runs):
        values = q_star[0] if one_bandit else q_star[run]
        if reset:
            Q, N = np.zeros(k), np.zeros(k)
        for t in range(1, steps + 1):
            arm = _choose(agent, param if epsilon is None else epsilon, Q, N, t, rng)
            if not noise:
                reward = values[arm]
            elif global_noise:
                reward = values[arm] + np.random.standard_normal()
            else:
                reward = rng.normal(values[arm], 1.0)
            N[arm] += 1
            Q[arm] += (reward - Q[arm]) / N[arm]
            rewards[run, t - 1] = reward
            optimal[run, t - 1] = arm == (np.argmax(Q) if optimal_by_q else np.argmax(values))
    if per_run:
        return rewards.mean(axis=1), optimal.mean(axis=1)
    return rewards.mean(axis=0), optimal.mean(axis=0)


def testbed_right(q_star, agent, param, steps, seed):  # steps outside, all bandits at once
    rng = np.random.default_rng(seed)
    runs, k = q_star.shape
    Q, N = np.zeros((runs, k)), np.zeros((runs, k))
    best = q_star.argmax(axis=1)
    rows = np.arange(runs)
    average, fraction = np.zeros(steps), np.zeros(steps)
    for t in range(1, steps + 1):
        if agent == "ucb":
            with np.errstate(divide="ignore", invalid="ignore"):
                scores = np.where(N == 0, np.inf, Q + param * np.sqrt(np.log(t) / N))
        else:
            scores = Q
        ties = scores == scores.max(axis=1, keepdims=True)
        arms = np.argmax(ties + rng.random((runs, k)), axis=1)  # a maximum, at random
        if agent != "ucb":
            explore = rng.random(runs) < param
            arms = np.where(explore, rng.integers(k, size=runs), arms)
        reward = rng.normal(q_star[rows, arms], 1.0)
        N[rows, arms] += 1
        Q[rows, arms] += (reward - Q[rows, arms]) / N[rows, arms]
        average[t - 1] = reward.mean()
        fraction[t - 1] = np.mean(arms == best)
    return average, fraction


def testbed_no_reset(q_star, agent, param, steps, seed):
    return _testbed(q_star, agent, param, steps, seed, reset=False)


def testbed_no_noise(q_star, agent, param, steps, seed):
    return _testbed(q_star, agent, param, steps, seed, noise=False)


def testbed_optimal_by_estimate(q_star, agent, param, steps, seed):
    return _testbed(q_star, agent, param, steps, seed, optimal_by_q=True)


def testbed_global_noise(q_star, agent, param, steps, seed):
    return _testbed(q_star, agent, param, steps, seed, global_noise=True)


def testbed_first_bandit_only(q_star, agent, param, steps, seed):
    return _testbed(q_star, agent, param, steps, seed, one_bandit=True)


def testbed_epsilon_fixed(q_star, agent, param, steps, seed):
    return _testbed(q_star, agent, param, steps, seed, epsilon=0.1)


def testbed_ucb_is_epsilon_greedy(q_star, agent, param, steps, seed):
    return _testbed(q_star, "epsilon-greedy", 0.0 if agent == "ucb" else param, steps, seed)


def testbed_averages_over_steps(q_star, agent, param, steps, seed):
    return _testbed(q_star, agent, param, steps, seed, per_run=True)


WRONG = [
    ("01.epsilon_greedy", "np.argmax: ties go to the first arm", eg_first_maximum),
    ("01.epsilon_greedy", "draws from np.random, not rng", eg_global_random),
    ("01.epsilon_greedy", "explores only the non-greedy arms", eg_explores_only_other_arms),
    ("01.epsilon_greedy", "explores with probability 1 - epsilon", eg_epsilon_the_wrong_way_round),
    ("01.epsilon_greedy", "never explores the last arm (off by one)", eg_off_by_one_arm),
    ("01.epsilon_greedy", "returns the arm as a float", eg_returns_float),
    ("01.epsilon_greedy", "sorts Q in place", eg_sorts_q_in_place),
    ("01.update_estimate", "returns copies instead of updating in place", ue_returns_copies),
    ("01.update_estimate", "step size 1 / (N + 2)", ue_step_before_count),
    ("01.update_estimate", "constant step size 0.1", ue_constant_step),
    ("01.update_estimate", "forgets to count the pull", ue_forgets_the_count),
    ("01.update_estimate", "moves every arm's estimate", ue_updates_every_arm),
    ("01.update_estimate", "wrong sign", ue_wrong_sign),
    ("01.update_estimate", "rebinds Q and N instead of writing into them",
     ue_rebinds_instead_of_writing),
    ("01.ucb_scores", "nan for untried arms at t = 1", ucb_nan_at_the_first_step),
    ("01.ucb_scores", "log10 instead of the natural log", ucb_log10),
    ("01.ucb_scores", "no square root", ucb_no_square_root),
    ("01.ucb_scores", "untried arms score 0", ucb_untried_zero),
    ("01.ucb_scores", "N + 1 in the bonus", ucb_n_plus_one),
    ("01.ucb_scores", "subtracts the bonus", ucb_minus_bonus),
    ("01.ucb_scores", "returns the arm, not the scores", ucb_returns_the_arm),
    ("01.thompson_step", "draws from np.random.beta, not rng", ts_global_random),
    ("01.thompson_step", "greedy on the posterior means", ts_greedy_means),
    ("01.thompson_step", "Beta(beta, alpha)", ts_beta_arguments_swapped),
    ("01.thompson_step", "updates every arm", ts_updates_every_arm),
    ("01.thompson_step", "counts a success in beta", ts_reward_to_beta),
    ("01.thompson_step", "pulls twice", ts_pulls_twice),
    ("01.thompson_step", "argmin of the draws", ts_argmin),
    ("01.run_testbed", "keeps Q and N from the previous run", testbed_no_reset),
    ("01.run_testbed", "rewards without noise (q* itself)", testbed_no_noise),
    ("01.run_testbed", "optimal means argmax Q, not argmax q*", testbed_optimal_by_estimate),
    ("01.run_testbed", "reward noise from np.random", testbed_global_noise),
    ("01.run_testbed", "plays the first bandit in every run", testbed_first_bandit_only),
    ("01.run_testbed", "epsilon fixed at 0.1", testbed_epsilon_fixed),
    ("01.run_testbed", "'ucb' plays greedy", testbed_ucb_is_epsilon_greedy),
    ("01.run_testbed", "averages over the steps instead of the runs",
     testbed_averages_over_steps),
]

RIGHT = [
    ("01.epsilon_greedy", "random ties by a permutation, rng.uniform", eg_right),
    ("01.update_estimate", "the average from the old sum", ue_right),
    ("01.ucb_scores", "errstate and np.where", ucb_right),
    ("01.thompson_step", "one draw per arm in a loop", ts_right),
    ("01.run_testbed", "all bandits at once, vectorised over the runs", testbed_right),
]
