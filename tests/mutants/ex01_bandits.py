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


def eg_random_ties_only_at_the_start(Q, epsilon, rng):  # random only when all Q are equal
    if rng.random() < epsilon:
        return int(rng.integers(len(Q)))
    if np.all(Q == Q[0]):
        return int(rng.integers(len(Q)))
    return int(np.argmax(Q))


def eg_explores_without_arm_0(Q, epsilon, rng):  # rng.integers(1, k)
    if rng.random() < epsilon:
        return int(rng.integers(1, len(Q)))
    return int(rng.choice(np.flatnonzero(Q == Q.max())))


def eg_explores_a_value_not_an_arm(Q, epsilon, rng):  # rng.choice(Q) picks an estimate
    if rng.random() < epsilon:
        return int(rng.choice(Q))
    return int(rng.choice(np.flatnonzero(Q == Q.max())))


def eg_ties_by_jitter(Q, epsilon, rng):  # tiny noise breaks ties, and near-ties too
    if rng.random() < epsilon:
        return int(rng.integers(len(Q)))
    return int(np.argmax(Q + 1e-6 * rng.random(len(Q))))


def eg_ties_to_the_last_arm(Q, epsilon, rng):
    if rng.random() < epsilon:
        return int(rng.integers(len(Q)))
    return int(len(Q) - 1 - np.argmax(Q[::-1]))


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


def ue_forgets_the_old_average(Q, N, action, reward):  # Q = R / N
    N[action] += 1
    Q[action] = reward / N[action]


def ue_divides_before_counting(Q, N, action, reward):  # 1 / N with the old N
    with np.errstate(divide="ignore", invalid="ignore"):
        Q[action] += (reward - Q[action]) / N[action]
    N[action] += 1


def ue_halfway(Q, N, action, reward):  # the mean of the old estimate and the reward
    N[action] += 1
    Q[action] = (Q[action] + reward) / 2


def ue_divides_by_all_pulls(Q, N, action, reward):  # 1 / t instead of 1 / N(A)
    N[action] += 1
    Q[action] += (reward - Q[action]) / N.sum()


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


def ucb_log_t_plus_one(Q, N, t, c):  # counts t from 0
    scores = np.full(len(Q), np.inf)
    tried = N > 0
    scores[tried] = Q[tried] + c * np.sqrt(math.log(t + 1) / N[tried])
    return scores


def ucb_max_n_one(Q, N, t, c):  # avoids 1 / 0 with max(N, 1): untried arms finite
    return Q + c * np.sqrt(np.log(t) / np.maximum(N, 1))


def ucb_c_inside_the_root(Q, N, t, c):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(N == 0, np.inf, Q + np.sqrt(c * np.log(t) / N))


def ucb_patches_n_in_place(Q, N, t, c):  # writes into the caller's counts
    N[N == 0] = 1e-300
    with np.errstate(over="ignore"):
        return Q + c * np.sqrt(np.log(max(t, 2)) / N)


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


def ts_beta_counts_pulls(alpha, beta, pull, rng):  # beta += 1 on every pull
    arm = int(np.argmax(rng.beta(alpha, beta)))
    reward = pull(arm)
    alpha[arm] += reward
    beta[arm] += 1
    return arm, reward


def ts_returns_reward_first(alpha, beta, pull, rng):
    arm = int(np.argmax(rng.beta(alpha, beta)))
    reward = pull(arm)
    alpha[arm] += reward
    beta[arm] += 1 - reward
    return reward, arm


def ts_prior_added_again(alpha, beta, pull, rng):  # Beta(alpha + 1, beta + 1)
    arm = int(np.argmax(rng.beta(alpha + 1, beta + 1)))
    reward = pull(arm)
    alpha[arm] += reward
    beta[arm] += 1 - reward
    return arm, reward


def ts_simulates_the_reward(alpha, beta, pull, rng):  # never calls pull
    theta = rng.beta(alpha, beta)
    arm = int(np.argmax(theta))
    reward = int(rng.random() < theta[arm])
    alpha[arm] += reward
    beta[arm] += 1 - reward
    return arm, reward


def ts_rebinds_the_parameters(alpha, beta, pull, rng):
    arm = int(np.argmax(rng.beta(alpha, beta)))
    reward = pull(arm)
    alpha = alpha + np.eye(len(alpha))[arm] * reward
    beta = beta + np.eye(len(beta))[arm] * (1 - reward)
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


def _testbed_general(q_star, agent, param, steps, seed, *, percent=False, short=False,
                     t_from_zero=False, rng_per_run=False, expected_reward=False,
                     reset_every_step=False):
    rng = np.random.default_rng(seed)
    runs, k = q_star.shape
    rewards, optimal = np.zeros((runs, steps)), np.zeros((runs, steps))
    for run in range(runs):
        if rng_per_run:
            rng = np.random.default_rng(seed)
        Q, N = np.zeros(k), np.zeros(k)
        for t in range(1, steps if short else steps + 1):
            if reset_every_step:
                Q, N = np.zeros(k), np.zeros(k)
            arm = _choose(agent, param, Q, N, t, rng, ucb_t=(t - 1) if t_from_zero else None)
            reward = rng.normal(q_star[run, arm], 1.0)
            N[arm] += 1
            Q[arm] += (reward - Q[arm]) / N[arm]
            rewards[run, t - 1] = q_star[run, arm] if expected_reward else reward
            optimal[run, t - 1] = arm == np.argmax(q_star[run])
    scale = 100.0 if percent else 1.0
    return rewards.mean(axis=0), scale * optimal.mean(axis=0)


def testbed_percent_optimal(q_star, agent, param, steps, seed):
    return _testbed_general(q_star, agent, param, steps, seed, percent=True)


def testbed_last_step_never_played(q_star, agent, param, steps, seed):  # range(1, steps)
    return _testbed_general(q_star, agent, param, steps, seed, short=True)


def testbed_ucb_t_from_zero(q_star, agent, param, steps, seed):  # for t in range(steps)
    return _testbed_general(q_star, agent, param, steps, seed, t_from_zero=True)


def testbed_generator_per_run(q_star, agent, param, steps, seed):  # every run the same draws
    return _testbed_general(q_star, agent, param, steps, seed, rng_per_run=True)


def testbed_records_q_star(q_star, agent, param, steps, seed):  # the mean, not the reward paid
    return _testbed_general(q_star, agent, param, steps, seed, expected_reward=True)


def testbed_resets_every_step(q_star, agent, param, steps, seed):  # Q = N = 0 one line too deep
    return _testbed_general(q_star, agent, param, steps, seed, reset_every_step=True)


# --- cheats and more right answers -------------------------------------------------------------

def eg_hard_coded(Q, epsilon, rng):  # the visible example's arm
    rng.random()
    return 1


def ucb_hard_coded(Q, N, t, c):  # the first visible example's scores
    return np.array([2.25217, 3.23485, 2.25723])


def ts_hard_coded(alpha, beta, pull, rng):  # arm 1, as the sure posterior of the example
    rng.beta(alpha, beta)
    reward = pull(1)
    alpha[1] += reward
    beta[1] += 1 - reward
    return 1, reward


def testbed_hard_coded(q_star, agent, param, steps, seed):  # smooth curves of the figure
    t = np.arange(1, steps + 1)
    level = {"ucb": 1.4, "epsilon-greedy": 1.2 if param > 0 else 1.0}[agent]
    return level * (1 - np.exp(-t / 30)), 0.8 * (1 - np.exp(-t / 60))


def eg_right_by_sorting(Q, epsilon, rng):  # the maxima collected by a loop, one rng.choice
    explore = rng.random() < epsilon
    if explore:
        return int(rng.choice(len(Q)))
    best = [a for a in range(len(Q)) if Q[a] == max(Q)]
    return int(best[rng.integers(len(best))])


def ue_right_two_lines(Q, N, action, reward):  # np.add.at, the step from the new count
    np.add.at(N, action, 1)
    np.add.at(Q, action, (reward - Q[action]) / N[action])


def ucb_right_loop(Q, N, t, c):  # a plain loop over the arms
    scores = np.empty(len(Q))
    for a in range(len(Q)):
        scores[a] = math.inf if N[a] == 0 else Q[a] + c * math.sqrt(math.log(t) / N[a])
    return scores


def ts_right_size(alpha, beta, pull, rng):  # size= given, reward counted with if / else
    theta = rng.beta(alpha, beta, size=len(alpha))
    arm = int(theta.argmax())
    reward = pull(arm)
    (alpha if reward == 1 else beta)[arm] += 1
    return arm, reward


def testbed_right_per_run(q_star, agent, param, steps, seed):  # run by run, sums then means
    rng = np.random.default_rng(seed)
    runs, k = q_star.shape
    total_reward, total_optimal = np.zeros(steps), np.zeros(steps)
    for run in range(runs):
        Q, N = np.zeros(k), np.zeros(k)
        best = int(np.argmax(q_star[run]))
        for step in range(steps):
            t = step + 1
            if agent == "ucb":
                scores = ucb_right_loop(Q, N, t, param)
                arm = eg_right_by_sorting(scores, 0.0, rng)
            else:
                arm = eg_right_by_sorting(Q, param, rng)
            reward = rng.normal(q_star[run, arm], 1.0)
            ue_right(Q, N, arm, reward)
            total_reward[step] += reward
            total_optimal[step] += arm == best
    return total_reward / runs, total_optimal / runs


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
    ("01.epsilon_greedy", "random ties only when all estimates are equal",
     eg_random_ties_only_at_the_start),
    ("01.epsilon_greedy", "explores arms 1 .. k-1 only", eg_explores_without_arm_0),
    ("01.epsilon_greedy", "explores rng.choice(Q), an estimate not an arm",
     eg_explores_a_value_not_an_arm),
    ("01.epsilon_greedy", "breaks ties by adding 1e-6 noise", eg_ties_by_jitter),
    ("01.epsilon_greedy", "ties go to the last arm", eg_ties_to_the_last_arm),
    ("01.update_estimate", "Q = R / N, forgets the old average", ue_forgets_the_old_average),
    ("01.update_estimate", "divides by N before counting the pull", ue_divides_before_counting),
    ("01.update_estimate", "the mean of the old estimate and the reward", ue_halfway),
    ("01.update_estimate", "divides by all pulls, not the arm's", ue_divides_by_all_pulls),
    ("01.ucb_scores", "ln(t + 1): t counted from 0", ucb_log_t_plus_one),
    ("01.ucb_scores", "max(N, 1): untried arms get a finite score", ucb_max_n_one),
    ("01.ucb_scores", "c inside the square root", ucb_c_inside_the_root),
    ("01.ucb_scores", "patches N = 0 in the caller's array", ucb_patches_n_in_place),
    ("01.thompson_step", "beta counts every pull", ts_beta_counts_pulls),
    ("01.thompson_step", "returns (reward, arm)", ts_returns_reward_first),
    ("01.thompson_step", "adds the Beta(1, 1) prior again", ts_prior_added_again),
    ("01.thompson_step", "simulates the reward instead of calling pull",
     ts_simulates_the_reward),
    ("01.thompson_step", "rebinds alpha and beta instead of writing into them",
     ts_rebinds_the_parameters),
    ("01.run_testbed", "optimal fraction in percent", testbed_percent_optimal),
    ("01.run_testbed", "plays steps - 1 steps, the last left at 0",
     testbed_last_step_never_played),
    ("01.run_testbed", "UCB's t counted from 0", testbed_ucb_t_from_zero),
    ("01.run_testbed", "a new generator (same seed) for every run", testbed_generator_per_run),
    ("01.run_testbed", "records q*(arm), not the reward paid", testbed_records_q_star),
    ("01.run_testbed", "resets Q and N at every step", testbed_resets_every_step),
    ("01.epsilon_greedy", "cheat: always the visible example's arm 1", eg_hard_coded),
    ("01.ucb_scores", "cheat: the visible example's scores", ucb_hard_coded),
    ("01.thompson_step", "cheat: always arm 1", ts_hard_coded),
    ("01.run_testbed", "cheat: smooth curves shaped like the figure", testbed_hard_coded),
]

RIGHT = [
    ("01.epsilon_greedy", "random ties by a permutation, rng.uniform", eg_right),
    ("01.update_estimate", "the average from the old sum", ue_right),
    ("01.ucb_scores", "errstate and np.where", ucb_right),
    ("01.thompson_step", "one draw per arm in a loop", ts_right),
    ("01.run_testbed", "all bandits at once, vectorised over the runs", testbed_right),
    ("01.epsilon_greedy", "maxima by a loop, one rng.integers among them", eg_right_by_sorting),
    ("01.update_estimate", "np.add.at, step from the new count", ue_right_two_lines),
    ("01.ucb_scores", "a plain loop with math.inf", ucb_right_loop),
    ("01.thompson_step", "rng.beta with size=, if / else update", ts_right_size),
    ("01.run_testbed", "run by run, sums divided at the end", testbed_right_per_run),
]
