"""Tabular TD and Monte-Carlo control (S&B 2nd ed., sections 5.3, 5.4, 5.7, 6.4-6.7).

Each learner is one short function that follows its box of pseudo-code line by line: the
box's lines are the comments on the right. They share only the bookkeeping (`_Run`: the
initial table, the generator, the seeded first reset, the per-episode statistics).

* Actions are chosen epsilon-greedily with ties broken at random
  (`rlcourse.policies.epsilon_greedy`), so that a zero-initialised table does not always
  pick action 0. The policy read off a finished table (`greedy_policy`,
  `ControlResult.policy`) is deterministic instead: the lowest-numbered of the tied actions,
  the rule `rlcourse.dp.greedy_policy` follows, so the same table always gives the same
  policy.
* `alpha` and `epsilon` are numbers or schedules of the episode index
  (`rlcourse.policies.linear_schedule`, `harmonic_schedule`, ...).
* Same seed, same result, exactly: each learner draws from one
  ``numpy.random.default_rng(seed)`` and resets the environment with ``seed`` once, on its
  first episode.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rlcourse import validate
from rlcourse.policies import as_schedule, epsilon_greedy
from rlcourse.tabular.episodes import discrete_spaces, initial_table, run_episode

__all__ = ["q_learning_update", "sarsa_update", "expected_sarsa_update", "greedy_policy",
           "ControlResult", "q_learning", "sarsa", "expected_sarsa", "mc_control",
           "mc_exploring_starts", "off_policy_mc_control", "run_many",
           "double_q_learning_update", "double_q_learning"]


# --- one-step updates -------------------------------------------------------------------------

def _check_index(table, name, i, axis):
    """Refuse an index outside the table's `axis` (a negative one would count from the end).
    Cheap on the fast path: a plain int in range passes with two comparisons."""
    n = table.shape[axis]
    if type(i) not in validate.INDEX_TYPES or not 0 <= i < n:
        validate.index(name, i, n)


def _check_step(Q, state, action, next_state, terminated, alpha, gamma):
    """The checks of a one-step update, cheap enough to run on every step: Python floats in
    range and integer indices inside the table pass in one expression (nan fails every
    comparison); anything else goes through `validate`, which converts or names the fault."""
    n_states, n_actions = Q.shape
    ints = validate.INDEX_TYPES
    if type(alpha) is float and 0.0 < alpha <= 1.0 and type(gamma) is float \
            and 0.0 <= gamma <= 1.0 and type(state) in ints and 0 <= state < n_states \
            and type(action) in ints and 0 <= action < n_actions \
            and (terminated or type(next_state) in ints and 0 <= next_state < n_states):
        return
    validate.step_size("alpha", alpha)
    validate.discount("gamma", gamma)
    _check_index(Q, "state", state, 0)
    _check_index(Q, "action", action, 1)
    if not terminated:
        _check_index(Q, "next_state", next_state, 0)


def q_learning_update(Q, state, action, reward, next_state, terminated, alpha, gamma) -> float:
    """One Q-learning step (S&B eq. 6.8, box "Q-learning (off-policy TD control)", 6.5).

        Q(S,A) <- Q(S,A) + alpha [R + gamma max_a Q(S',a) - Q(S,A)],
        with the target R alone when S' is terminal.

    Updates `Q` in place and returns the TD error.
    """
    _check_step(Q, state, action, next_state, terminated, alpha, gamma)
    target = reward if terminated else reward + gamma * max(Q[next_state].tolist())
    delta = target - Q[state, action]
    Q[state, action] += alpha * delta
    return float(delta)


def sarsa_update(Q, state, action, reward, next_state, next_action, terminated, alpha,
                 gamma) -> float:
    """One SARSA step (S&B eq. 6.7, box "Sarsa (on-policy TD control)", section 6.4).

        Q(S,A) <- Q(S,A) + alpha [R + gamma Q(S',A') - Q(S,A)],
        with the target R alone when S' is terminal (then A' is not used).

    Updates `Q` in place and returns the TD error.
    """
    _check_step(Q, state, action, next_state, terminated, alpha, gamma)
    if not terminated:
        _check_index(Q, "next_action", next_action, 1)
    target = reward if terminated else reward + gamma * Q[next_state, next_action]
    delta = target - Q[state, action]
    Q[state, action] += alpha * delta
    return float(delta)


def expected_sarsa_update(Q, state, action, reward, next_state, terminated, alpha, gamma,
                          epsilon) -> float:
    """One expected SARSA step (S&B eq. 6.9, section 6.6), for the epsilon-greedy policy.

        Q(S,A) <- Q(S,A) + alpha [R + gamma sum_a pi(a|S') Q(S',a) - Q(S,A)],
        with the target R alone when S' is terminal.

    Updates `Q` in place and returns the TD error.
    """
    _check_step(Q, state, action, next_state, terminated, alpha, gamma)
    if type(epsilon) is not float or not 0.0 <= epsilon <= 1.0:
        validate.probability("epsilon", epsilon)
    if terminated:
        target = reward
    else:
        # sum_a pi(a|S') Q(S',a) for pi = policies.epsilon_greedy_probabilities: every
        # action has epsilon/|A|, and the greedy ones, all worth max Q(S',.), share
        # 1 - epsilon (written out: the same sum, fewer operations per step)
        values = Q[next_state].tolist()
        expected = epsilon * sum(values) / len(values) + (1.0 - epsilon) * max(values)
        target = reward + gamma * expected
    delta = target - Q[state, action]
    Q[state, action] += alpha * delta
    return float(delta)



# --- the learners -----------------------------------------------------------------------------

def greedy_policy(Q) -> np.ndarray:
    """The greedy policy of a table: one action per state, ``argmax_a Q[s, a]``.

    Deterministic: among tied actions the lowest-numbered one (`numpy.argmax`), so the same
    table always gives the same policy. (Acting while learning breaks ties at random, with
    `rlcourse.policies.greedy`, which also takes a whole table.)
    """
    Q = np.asarray(Q, dtype=float)
    if Q.ndim != 2:
        raise ValueError(f"Q must be a (states, actions) table, got shape {Q.shape}")
    return Q.argmax(axis=1)


@dataclass
class ControlResult:
    """What a control run learned and how its episodes went (behaviour policy, online)."""

    Q: np.ndarray
    returns: np.ndarray = field(repr=False)      # undiscounted return of each episode
    lengths: np.ndarray = field(repr=False)      # steps in each episode
    terminated: np.ndarray = field(repr=False)   # True where the episode ended in a terminal state

    @property
    def policy(self) -> np.ndarray:
        """The greedy policy of Q, `greedy_policy` (the lowest-numbered of tied actions)."""
        return greedy_policy(self.Q)


class _Run:
    """The bookkeeping every learner shares: the checked arguments, the table Q (a copy of
    `Q` or filled with `initial_value`), the generator, the seeded first reset, the steps
    of the current episode, the statistics of every episode and the callback."""

    def __init__(self, env, n_episodes, gamma, seed, Q, initial_value, max_steps, callback):
        n_episodes = validate.positive_int("n_episodes", n_episodes)
        gamma = validate.discount("gamma", gamma)
        validate.seed("seed", seed)
        if max_steps is not None:
            validate.positive_int("max_steps", max_steps)
        self.env, self.seed, self.max_steps, self.callback = env, seed, max_steps, callback
        self.Q = initial_table(discrete_spaces(env), initial_value, Q, "Q")
        self.returns, self.lengths = np.zeros(n_episodes), np.zeros(n_episodes, dtype=int)
        self.terminated = np.zeros(n_episodes, dtype=bool)

    def start(self, episode: int):
        """Reset the environment (with the seed on the first episode); return S."""
        self.episode, self.total, self.steps = episode, 0.0, 0
        state, _ = self.env.reset(seed=self.seed if episode == 0 else None)
        return state

    def over(self, reward, terminated, truncated) -> bool:
        """Count one step; True (and the episode recorded) once S' is terminal, the episode
        truncated, or `max_steps` steps taken."""
        self.total += reward
        self.steps += 1
        if terminated or truncated or self.steps == self.max_steps:
            self.record(self.episode, self.total, self.steps, terminated)
            return True
        return False

    def record(self, episode, total, steps, terminated):
        self.returns[episode], self.lengths[episode] = total, steps
        self.terminated[episode] = terminated
        if self.callback is not None:
            self.callback(episode, self.Q)

    def result(self) -> ControlResult:
        return ControlResult(self.Q, self.returns, self.lengths, self.terminated)


def _schedules(**values):
    """`alpha` (a step size) and `epsilon` (a probability) as schedules; a constant is
    checked here, once per call (a schedule's values are checked where they are used)."""
    checks = {"alpha": validate.step_size, "epsilon": validate.probability}
    return [as_schedule(value if callable(value) else checks[name](name, value), name)
            for name, value in values.items()]


def q_learning(env, n_episodes: int, alpha=0.1, gamma: float = 1.0, epsilon=0.1,
               seed: int = 0, Q=None, initial_value: float = 0.0,
               max_steps: int | None = None, callback=None) -> ControlResult:
    """Q-learning, off-policy TD control: S&B 2nd ed., section 6.5, box "Q-learning
    (off-policy TD control) for estimating pi = pi_*":

        Q(S,A) <- Q(S,A) + alpha [R + gamma max_a Q(S',a) - Q(S,A)]     (eq. 6.8)

    (`q_learning_update`; the target is R alone when S' is terminal).

    `alpha` and `epsilon` are numbers or schedules of the episode index (e.g.
    `rlcourse.policies.linear_schedule`). `Q` (copied) or `initial_value` gives the initial
    table. An episode also ends when it is truncated or after `max_steps` steps.
    `callback(episode, Q)` is called after each episode. Returns a `ControlResult`.
    """
    run = _Run(env, n_episodes, gamma, seed, Q, initial_value, max_steps, callback)
    alpha, epsilon = _schedules(alpha=alpha, epsilon=epsilon)
    Q, rng = run.Q, np.random.default_rng(seed)
    for episode in range(n_episodes):                   # Loop for each episode:
        step_size, eps = alpha(episode), epsilon(episode)
        state = run.start(episode)                      #   Initialize S
        while True:                                     #   Loop for each step of episode:
            action = epsilon_greedy(Q[state], eps, rng)  #     Choose A from S (eps-greedy in Q)
            next_state, reward, terminated, truncated, _ = env.step(action)  # Take A; R, S'
            q_learning_update(Q, state, action, reward, next_state, terminated, step_size, gamma)
            state = next_state                          #     S <- S'
            if run.over(reward, terminated, truncated):  #   until S is terminal
                break
    return run.result()


def sarsa(env, n_episodes: int, alpha=0.1, gamma: float = 1.0, epsilon=0.1, seed: int = 0,
          Q=None, initial_value: float = 0.0, max_steps: int | None = None,
          callback=None) -> ControlResult:
    """SARSA, on-policy TD control: S&B 2nd ed., section 6.4, box "Sarsa (on-policy TD
    control) for estimating Q = q_*":

        Q(S,A) <- Q(S,A) + alpha [R + gamma Q(S',A') - Q(S,A)]     (eq. 6.7)

    (`sarsa_update`; the target is R alone when S' is terminal, and then no A' is chosen).
    Arguments and result as `q_learning`.
    """
    run = _Run(env, n_episodes, gamma, seed, Q, initial_value, max_steps, callback)
    alpha, epsilon = _schedules(alpha=alpha, epsilon=epsilon)
    Q, rng = run.Q, np.random.default_rng(seed)
    for episode in range(n_episodes):                   # Loop for each episode:
        step_size, eps = alpha(episode), epsilon(episode)
        state = run.start(episode)                      #   Initialize S
        action = epsilon_greedy(Q[state], eps, rng)     #   Choose A from S (eps-greedy in Q)
        while True:                                     #   Loop for each step of episode:
            next_state, reward, terminated, truncated, _ = env.step(action)  # Take A; R, S'
            next_action = (None if terminated           #     Choose A' from S' (eps-greedy)
                           else epsilon_greedy(Q[next_state], eps, rng))
            sarsa_update(Q, state, action, reward, next_state, next_action, terminated,
                         step_size, gamma)
            state, action = next_state, next_action     #     S <- S'; A <- A'
            if run.over(reward, terminated, truncated):  #   until S is terminal
                break
    return run.result()


def expected_sarsa(env, n_episodes: int, alpha=0.1, gamma: float = 1.0, epsilon=0.1,
                   seed: int = 0, Q=None, initial_value: float = 0.0,
                   max_steps: int | None = None, callback=None) -> ControlResult:
    """Expected SARSA (S&B 2nd ed., section 6.6, eq. 6.9), with an epsilon-greedy policy.

    Q-learning's box with the target averaged over the epsilon-greedy policy's next action
    instead of its max (`expected_sarsa_update`):

        Q(S,A) <- Q(S,A) + alpha [R + gamma sum_a pi(a|S') Q(S',a) - Q(S,A)]

    Arguments and result as `q_learning`.
    """
    run = _Run(env, n_episodes, gamma, seed, Q, initial_value, max_steps, callback)
    alpha, epsilon = _schedules(alpha=alpha, epsilon=epsilon)
    Q, rng = run.Q, np.random.default_rng(seed)
    for episode in range(n_episodes):                   # Loop for each episode:
        step_size, eps = alpha(episode), epsilon(episode)
        state = run.start(episode)                      #   Initialize S
        while True:                                     #   Loop for each step of episode:
            action = epsilon_greedy(Q[state], eps, rng)  #     Choose A from S (eps-greedy in Q)
            next_state, reward, terminated, truncated, _ = env.step(action)  # Take A; R, S'
            expected_sarsa_update(Q, state, action, reward, next_state, terminated,
                                  step_size, gamma, eps)
            state = next_state                          #     S <- S'
            if run.over(reward, terminated, truncated):  #   until S is terminal
                break
    return run.result()


def mc_control(env, n_episodes: int, epsilon=0.1, gamma: float = 1.0, seed: int = 0,
               first_visit: bool = True, Q=None, initial_value: float = 0.0,
               max_steps: int | None = None, callback=None) -> ControlResult:
    """On-policy Monte-Carlo control for epsilon-soft policies: S&B 2nd ed., section 5.4,
    box "On-policy first-visit MC control (for epsilon-soft policies), estimates
    pi = pi_*".

    Returns(S_t, A_t) is averaged incrementally, ``Q <- Q + [G - Q] / N`` (eq. 2.3), at
    the first occurrence of (S_t, A_t) in the episode (every occurrence with
    ``first_visit=False``); the next episode acts epsilon-greedily on the new Q, which is
    the box's policy improvement. A GLIE schedule for `epsilon` (e.g.
    `rlcourse.policies.harmonic_schedule`) makes the policy greedy in the limit. A truncated
    episode's returns stop at its last step (MC does not bootstrap). Arguments and result
    otherwise as `q_learning`.
    """
    run = _Run(env, n_episodes, gamma, seed, Q, initial_value, max_steps, callback)
    Q, N = run.Q, np.zeros(run.Q.shape)
    (epsilon,), rng = _schedules(epsilon=epsilon), np.random.default_rng(seed)
    for episode in range(n_episodes):                   # Loop forever (for each episode):
        eps = epsilon(episode)                          #   Generate an episode following pi
        trajectory = run_episode(env, lambda s, r: epsilon_greedy(Q[s], eps, r), rng,
                                 seed=seed if episode == 0 else None, max_steps=max_steps)
        pairs = list(zip(trajectory.states[:-1], trajectory.actions))
        first = {}
        for t, pair in enumerate(pairs):
            first.setdefault(pair, t)
        G = 0.0                                         #   G <- 0
        for t in range(len(pairs) - 1, -1, -1):         #   Loop for each step t = T-1 ... 0:
            G = gamma * G + trajectory.rewards[t]       #     G <- gamma G + R_{t+1}
            if first_visit and first[pairs[t]] != t:    #     Unless (S_t, A_t) appears earlier:
                continue
            s, a = pairs[t]                             #       Append G to Returns(S_t, A_t)
            N[s, a] += 1                                #       Q(S_t, A_t) <- average(Returns)
            Q[s, a] += (G - Q[s, a]) / N[s, a]
        run.record(episode, trajectory.total_reward, len(trajectory), trajectory.terminated)
    return run.result()


def mc_exploring_starts(env, n_episodes: int, start_states, gamma: float = 1.0,
                        seed: int = 0, policy=None, Q=None, initial_value: float = 0.0,
                        max_steps: int | None = None, callback=None) -> ControlResult:
    """Monte Carlo control with exploring starts: S&B 2nd ed., section 5.3, box "Monte
    Carlo ES (Exploring Starts), for estimating pi = pi_*".

    Every episode starts from a pair (S_0, A_0) drawn uniformly, S_0 from `start_states`
    (the environment must accept ``reset(options={"state": S_0})``), and then follows the
    deterministic greedy policy pi. At the first occurrence of each pair, Q(S_t, A_t)
    becomes the average of its returns (eq. 2.3) and pi(S_t) <- argmax_a Q(S_t, a), the
    lowest-numbered of tied actions. `policy` is the initial pi (one action per state; all
    0 if None). Arguments and result otherwise as `q_learning`.
    """
    run = _Run(env, n_episodes, gamma, seed, Q, initial_value, max_steps, callback)
    Q, N, rng = run.Q, np.zeros(run.Q.shape), np.random.default_rng(seed)
    pi = np.zeros(len(Q), dtype=int) if policy is None else np.array(policy, dtype=int)
    starts = rng.choice(np.asarray(start_states, dtype=int), size=n_episodes)
    first_actions = rng.integers(Q.shape[1], size=n_episodes)
    for episode in range(n_episodes):                   # Loop forever (for each episode):
        state, _ = env.reset(seed=seed if episode == 0 else None,  # Choose S_0, A_0
                             options={"state": int(starts[episode])})  # randomly (all > 0)
        action, pairs, rewards = int(first_actions[episode]), [], []
        while True:                                     #   Generate an episode from S_0, A_0
            next_state, reward, terminated, truncated, _ = env.step(action)  # following pi
            pairs.append((state, action)); rewards.append(reward)
            if terminated or truncated or len(rewards) == max_steps:
                break
            state, action = next_state, int(pi[next_state])
        G, first = 0.0, {}                              #   G <- 0
        for t, pair in enumerate(pairs):
            first.setdefault(pair, t)
        for t in range(len(pairs) - 1, -1, -1):         #   Loop for each step t = T-1 ... 0:
            G = gamma * G + rewards[t]                  #     G <- gamma G + R_{t+1}
            if first[pairs[t]] != t:                    #     Unless (S_t, A_t) appears earlier:
                continue
            s, a = pairs[t]                             #       Append G to Returns(S_t, A_t)
            N[s, a] += 1                                #       Q(S_t, A_t) <- average(Returns)
            Q[s, a] += (G - Q[s, a]) / N[s, a]
            pi[s] = Q[s].argmax()                       #       pi(S_t) <- argmax_a Q(S_t, a)
        run.record(episode, sum(rewards), len(rewards), terminated)
    return run.result()


def off_policy_mc_control(env, n_episodes: int, epsilon: float = 1.0, gamma: float = 1.0,
                          seed: int = 0, Q=None, initial_value: float = 0.0,
                          max_steps: int | None = None, callback=None) -> ControlResult:
    """Off-policy Monte Carlo control: S&B 2nd ed., section 5.7, box "Off-policy MC
    control, for estimating pi = pi_*", with weighted importance sampling.

    The target policy pi is greedy in Q (the lowest-numbered of tied actions). Each episode
    is played by a soft behaviour policy b: pi's action with probability 1 - epsilon, a
    uniformly random action otherwise (``epsilon=1``: uniformly random), so that
    b(a|s) = epsilon / |A| + (1 - epsilon) [a = pi(s)]. Backwards through the episode:

        G <- gamma G + R_{t+1};  C(S_t,A_t) <- C(S_t,A_t) + W
        Q(S_t,A_t) <- Q(S_t,A_t) + W / C(S_t,A_t) [G - Q(S_t,A_t)];  pi(S_t) <- argmax_a Q
        if A_t != pi(S_t): the rest of the episode has weight 0, stop;  W <- W / b(A_t|S_t)

    (pi(A_t|S_t) = 1 for the greedy action). Arguments and result otherwise as `q_learning`;
    `returns` are the behaviour policy's.
    """
    run = _Run(env, n_episodes, gamma, seed, Q, initial_value, max_steps, callback)
    epsilon = validate.probability("epsilon", epsilon)
    Q, C, rng = run.Q, np.zeros(run.Q.shape), np.random.default_rng(seed)
    n_actions = Q.shape[1]
    pi = Q.argmax(axis=1).tolist()                      # pi(s) <- argmax_a Q(s, a)

    def behave(state, rng):                             # b: any soft policy
        return int(rng.integers(n_actions)) if rng.random() < epsilon else int(pi[state])

    for episode in range(n_episodes):                   # Loop forever (for each episode):
        trajectory = run_episode(env, behave, rng, seed=seed if episode == 0 else None,
                                 max_steps=max_steps)   #   Generate an episode using b
        b = [epsilon / n_actions + (1 - epsilon) * (a == pi[s])   # b(A_t|S_t) as played
             for s, a in zip(trajectory.states, trajectory.actions)]
        G, W = 0.0, 1.0                                 #   G <- 0; W <- 1
        for t in range(len(trajectory) - 1, -1, -1):    #   Loop for each step t = T-1 ... 0:
            s, a = trajectory.states[t], trajectory.actions[t]
            G = gamma * G + trajectory.rewards[t]       #     G <- gamma G + R_{t+1}
            C[s, a] += W                                #     C(S_t, A_t) <- C + W
            Q[s, a] += W / C[s, a] * (G - Q[s, a])      #     Q <- Q + W / C [G - Q]
            pi[s] = int(Q[s].argmax())                  #     pi(S_t) <- argmax_a Q(S_t, a)
            if a != pi[s]:                              #     If A_t != pi(S_t): exit loop
                break
            W /= b[t]                                   #     W <- W / b(A_t|S_t)
        run.record(episode, sum(trajectory.rewards), len(trajectory), trajectory.terminated)
    return run.result()


def run_many(method, make_env, n_runs: int, seed: int = 0, progress: bool = True,
             **kwargs) -> list:
    """`n_runs` independent runs of a control `method` (e.g. `sarsa`), seeds seed .. seed+n-1.

    `make_env()` builds a fresh environment per run; `kwargs` go to `method`. Returns the list
    of `ControlResult`; ``np.array([r.returns for r in results])`` is (runs, episodes).
    """
    from rlcourse.progress import progress as bar

    runs = range(seed, seed + n_runs)
    if progress:
        runs = bar(runs, desc=getattr(method, "__name__", "runs"))
    return [method(make_env(), seed=run_seed, **kwargs) for run_seed in runs]


# --- Double Q-learning (S&B 6.7) -----------------------------------------------------------------

def double_q_learning_update(Q_learn, Q_value, state, action, reward, next_state, terminated,
                             alpha, gamma) -> float:
    """One Double Q-learning step on `Q_learn` (S&B eq. 6.10, section 6.7).

        A* = argmax_a Q_learn(S', a)
        Q_learn(S,A) <- Q_learn(S,A) + alpha [R + gamma Q_value(S', A*) - Q_learn(S,A)],
        with the target R alone when S' is terminal.

    One table chooses the next action, the other values it. Updates `Q_learn` in place and
    returns the TD error.
    """
    _check_step(Q_learn, state, action, next_state, terminated, alpha, gamma)
    if terminated:
        target = reward
    else:
        best = int(np.argmax(Q_learn[next_state]))
        target = reward + gamma * Q_value[next_state, best]
    delta = target - Q_learn[state, action]
    Q_learn[state, action] += alpha * delta
    return float(delta)


def double_q_learning(env, n_episodes: int, alpha=0.1, gamma: float = 1.0, epsilon=0.1,
                      seed: int = 0, initial_value: float = 0.0, max_steps: int | None = None,
                      callback=None) -> ControlResult:
    """Double Q-learning: S&B 2nd ed., section 6.7, box "Double Q-learning, for estimating
    Q1 ~ Q2 ~ q_*":

        with probability 0.5: Q1(S,A) <- Q1(S,A) + alpha [R + gamma Q2(S', argmax_a Q1(S',a))
                                                           - Q1(S,A)]
        else:                 the same with Q1 and Q2 exchanged            (eq. 6.10)

    Q-learning's target max_a Q(S',a) uses the same noisy estimates to choose the best action
    and to value it, so it is biased upwards (the maximisation bias); here one table
    chooses and the other, independent of that choice, values. Actions are epsilon-greedy
    in Q1 + Q2. Arguments as `q_learning` (`callback(episode, Q1)`); the result's Q is
    (Q1 + Q2) / 2.
    """
    run = _Run(env, n_episodes, gamma, seed, None, initial_value, max_steps, callback)
    alpha, epsilon = _schedules(alpha=alpha, epsilon=epsilon)
    Q1, rng = run.Q, np.random.default_rng(seed)
    Q2 = Q1.copy()                                      # Initialize Q1(s, a) and Q2(s, a)
    for episode in range(n_episodes):                   # Loop for each episode:
        step_size, eps = alpha(episode), epsilon(episode)
        state = run.start(episode)                      #   Initialize S
        while True:                                     #   Loop for each step of episode:
            action = epsilon_greedy(Q1[state] + Q2[state], eps, rng)  # eps-greedy in Q1 + Q2
            next_state, reward, terminated, truncated, _ = env.step(action)  # Take A; R, S'
            if rng.random() < 0.5:                      #     With 0.5 probability:
                double_q_learning_update(Q1, Q2, state, action, reward, next_state,
                                         terminated, step_size, gamma)
            else:                                       #     else: the same, Q1 and Q2 swapped
                double_q_learning_update(Q2, Q1, state, action, reward, next_state,
                                         terminated, step_size, gamma)
            state = next_state                          #     S <- S'
            if run.over(reward, terminated, truncated):  #   until S is terminal
                break
    run.Q = (Q1 + Q2) / 2
    return run.result()
