"""Multi-armed bandits: the k-armed testbed and its agents (Sutton & Barto, chapter 2).

Two halves:

* **The vectorised testbed** that the figures use. A testbed holds ``runs`` independent
  k-armed bandit problems at once (arrays of shape ``(runs, k)``); an agent keeps its
  estimates for all of them in arrays of the same shape and acts in all of them with one
  call, so one loop iteration is one time step of every run. `simulate` plays an agent on
  a testbed and returns, per run and step, the reward, whether the action was optimal, and
  the regret of the action (shape ``(runs, steps)`` each)::

      testbed = GaussianTestbed(k=10, runs=2000, seed=0)    # S&B section 2.3
      result = simulate(EpsilonGreedy(epsilon=0.1), testbed, steps=1000, seed=1)
      result.rewards.mean(axis=0)                            # S&B Figure 2.2, top
      result.optimal.mean(axis=0)                            # S&B Figure 2.2, bottom

  Agents: `EpsilonGreedy` (sample averages, eq. 2.3/2.4, or a constant step size, eq. 2.5,
  and optimistic initial values, section 2.6), `UCB` (eq. 2.10), `UCB1` (Auer et al.'s,
  c = sqrt 2 with ln n), `GradientBandit` (eqs. 2.11-2.12), `BernoulliThompson`
  (Beta-Bernoulli) and `GaussianThompson` (normal prior, known reward variance).

* **Single-run agents** that read like the tutorial sheet's (question 1):
  `MultiArmedBandit`, `EpsilonGreedyAgent`, `UCB1Agent`, `ThompsonSamplingAgent` with
  ``select_arm()`` / ``update(arm, reward)``, and `play`, the readable agent-bandit loop.
  They fix the sheet's bugs: ties in argmax are broken at random (the sheet's
  ``np.argmax`` always picks the first of equal arms), and every random number comes
  from a seeded `numpy.random.Generator`, so a run can be repeated exactly.

Same seed, same numbers: every random draw comes from generators created from the seeds
you pass, in a fixed order.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = [
    "argmax_random_ties", "GaussianTestbed", "BernoulliTestbed", "Simulation", "simulate",
    "EpsilonGreedy", "UCB", "UCB1", "GradientBandit", "BernoulliThompson", "GaussianThompson",
    "MultiArmedBandit", "EpsilonGreedyAgent", "UCB1Agent", "ThompsonSamplingAgent", "play",
]


def _rng(seed_or_rng) -> np.random.Generator:
    if isinstance(seed_or_rng, np.random.Generator):
        return seed_or_rng
    return np.random.default_rng(seed_or_rng)


def _positive_int(value, name):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive whole number, got {value!r}")
    return int(value)


def _probability(value, name):
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
    return float(value)


def _row_max(values):
    """``values.max(axis=-1, keepdims=True)``, faster for a (runs, k) array.

    numpy reduces many short rows slowly; a contiguous copy of the transpose reduced along
    its long axis gives the same numbers about five times faster.
    """
    if values.ndim != 2:
        return values.max(axis=-1, keepdims=True)
    return np.ascontiguousarray(values.T).max(axis=0)[:, None]


def _row_sum(values):
    """``values.sum(axis=1, keepdims=True)`` of a (runs, k) array, computed like `_row_max`.

    Each row is summed left to right, so the last bit may differ from `numpy.sum`'s
    pairwise order; the result is the same on every run.
    """
    return np.ascontiguousarray(values.T).sum(axis=0)[:, None]


def argmax_random_ties(values, rng) -> np.ndarray | int:
    """The index of the largest value along the last axis, ties broken uniformly at random.

    S&B's bandit box says "argmax_a Q(a) (breaking ties randomly)": `numpy.argmax` alone
    returns the first of equal values, which biases an agent towards low-numbered arms
    (with all estimates 0 at the start, a greedy agent would always try arm 0 first).

    Works on one row (returns an ``int``) or on a ``(runs, k)`` array (returns ``runs``
    indices). Where some row has a tie, the call draws ``values.size`` uniform numbers
    from `rng`: adding them to the indicator of the maxima puts every maximum in [1, 2)
    and every other entry in [0, 1), so the argmax of the sum is a maximum chosen
    uniformly at random. Where no row has a tie (most steps, once estimates differ) it
    draws nothing and returns the position of each row's single maximum.
    """
    values = np.asarray(values)
    is_max = values == _row_max(values)
    if np.count_nonzero(is_max) == is_max.size // is_max.shape[-1]:  # one maximum per row
        choice = np.argmax(is_max, axis=-1)
    else:
        choice = np.argmax(rng.random(values.shape) + is_max, axis=-1)
    return int(choice) if values.ndim == 1 else choice


# --- testbeds -------------------------------------------------------------------------------

class GaussianTestbed:
    """S&B section 2.3, the 10-armed testbed: `runs` independent k-armed problems.

    For each run the true values are drawn once, ``q*(a) ~ N(mean, 1)`` (mean 0 in the
    book; Figure 2.5 uses 4), and pulling arm ``a`` gives a reward ``R ~ N(q*(a), 1)``.

    Arguments:
        k: number of arms (10 in the book).
        runs: number of independent problems (2000 in the book).
        mean: mean of the true values q* (0; Figure 2.5 uses 4).
        seed: seed (or Generator) for drawing the true values.
    """

    def __init__(self, k: int = 10, runs: int = 2000, mean: float = 0.0, seed=None):
        self.k = _positive_int(k, "k")
        self.runs = _positive_int(runs, "runs")
        self.q_star = _rng(seed).normal(mean, 1.0, size=(self.runs, self.k))

    def pull(self, actions, rng) -> np.ndarray:
        """Rewards ``R ~ N(q*(A), 1)`` for one action per run (`actions`, shape (runs,))."""
        return self.q_star[np.arange(self.runs), actions] + rng.standard_normal(self.runs)

    def __repr__(self):
        return f"GaussianTestbed(k={self.k}, runs={self.runs})"


class BernoulliTestbed:
    """`runs` independent k-armed Bernoulli bandits, as in the tutorial sheet (question 1).

    Arm ``a`` pays 1 with probability ``p(a)`` and 0 otherwise; the probabilities are drawn
    once per run, ``p(a) ~ Uniform(0, 1)`` (the sheet's ``np.random.rand(k)``). Its true
    values ``q_star`` are these probabilities.
    """

    def __init__(self, k: int = 10, runs: int = 2000, seed=None):
        self.k = _positive_int(k, "k")
        self.runs = _positive_int(runs, "runs")
        self.q_star = _rng(seed).random((self.runs, self.k))

    def pull(self, actions, rng) -> np.ndarray:
        """Rewards in {0., 1.}: 1 with probability ``p(A)``, one action per run."""
        p = self.q_star[np.arange(self.runs), actions]
        return (rng.random(self.runs) < p).astype(float)

    def __repr__(self):
        return f"BernoulliTestbed(k={self.k}, runs={self.runs})"


class Simulation(NamedTuple):
    """What `simulate` returns; each field has shape ``(runs, steps)``.

    rewards: the reward R_t received at step t of each run.
    optimal: True where the action taken was an optimal arm (argmax of q*).
    regret: ``max_a q*(a) - q*(A_t)``, the expected reward lost by the action (its cumsum
        over steps is the cumulative (pseudo-)regret).
    """

    rewards: np.ndarray
    optimal: np.ndarray
    regret: np.ndarray


def simulate(agent, testbed, steps: int, seed=None) -> Simulation:
    """Play `agent` for `steps` steps in every run of `testbed`, all runs at once.

    One loop iteration is one time step t = 1..steps: the agent chooses one action per run
    (``agent.act()``), the testbed pays the rewards, the agent learns
    (``agent.update(actions, rewards)``). `seed` seeds both the agent's random choices and
    the reward noise (two independent streams spawned from it); the true values come from
    the testbed's own seed, so agents compared with the same testbed face the same
    problems, as in S&B's figures.
    """
    steps = _positive_int(steps, "steps")
    for verb in ("reset", "act", "update"):
        if not callable(getattr(agent, verb, None)):
            raise TypeError(f"{agent!r} is not a vectorised bandit agent: it needs "
                            f"reset(runs, k, rng), act() and update(actions, rewards) "
                            f"(the single-run agents go with `play` instead)")
    agent_rng, reward_rng = _rng(seed).spawn(2)
    runs, q_star = testbed.runs, testbed.q_star
    rows = np.arange(runs)
    best_value = q_star.max(axis=1)
    is_best = q_star == best_value[:, None]
    rewards = np.empty((steps, runs))
    optimal = np.empty((steps, runs), dtype=bool)
    regret = np.empty((steps, runs))
    agent.reset(runs, testbed.k, agent_rng)
    for t in range(steps):
        actions = agent.act()
        reward = testbed.pull(actions, reward_rng)
        agent.update(actions, reward)
        rewards[t] = reward
        optimal[t] = is_best[rows, actions]
        regret[t] = best_value - q_star[rows, actions]
    return Simulation(rewards.T, optimal.T, regret.T)


# --- vectorised agents ------------------------------------------------------------------------

class _Agent:
    """Shared state: ``runs`` x ``k`` arrays, the generator, and the step counter t."""

    def reset(self, runs: int, k: int, rng) -> None:
        """Start afresh in `runs` problems with `k` arms, drawing random numbers from `rng`."""
        self.runs, self.k, self.rng = runs, k, _rng(rng)
        self.rows = np.arange(runs)
        self.t = 0  # number of steps taken so far

    def __repr__(self):
        params = ", ".join(f"{name}={getattr(self, name)!r}" for name in self._params)
        return f"{type(self).__name__}({params})"


class EpsilonGreedy(_Agent):
    """Epsilon-greedy action-value method, S&B section 2.4, "A simple bandit algorithm".

    With probability epsilon an action is chosen uniformly at random (it may be the greedy
    one), otherwise ``argmax_a Q(a)`` with ties broken at random (eq. 2.2). After reward R
    for action A (S&B's box)::

        N(A) <- N(A) + 1
        Q(A) <- Q(A) + alpha_n (R - Q(A))

    with ``alpha_n = 1 / N(A)`` (sample averages, the incremental form eq. 2.3 / 2.4 of
    eq. 2.1) when `alpha` is None, or a constant ``alpha`` (eq. 2.5, a recency-weighted
    average). ``initial`` is Q_1(a) for every arm: 0 in section 2.3, 5 for the optimistic
    greedy agent of section 2.6 (Figure 2.3, with alpha = 0.1). epsilon = 0 is greedy.
    """

    _params = ("epsilon", "alpha", "initial")

    def __init__(self, epsilon: float = 0.1, alpha: float | None = None,
                 initial: float = 0.0):
        self.epsilon = _probability(epsilon, "epsilon")
        if alpha is not None and not 0.0 < alpha <= 1.0:
            raise ValueError(f"alpha must be in (0, 1] or None for sample averages, "
                             f"got {alpha!r}")
        self.alpha, self.initial = alpha, float(initial)

    def reset(self, runs, k, rng):
        super().reset(runs, k, rng)
        self.Q = np.full((runs, k), self.initial)
        self.N = np.zeros((runs, k))

    def act(self):
        actions = argmax_random_ties(self.Q, self.rng)
        if self.epsilon > 0:
            explore = self.rng.random(self.runs) < self.epsilon
            random_actions = self.rng.integers(self.k, size=self.runs)
            actions = np.where(explore, random_actions, actions)
        return actions

    def update(self, actions, rewards):
        self.t += 1
        self.N[self.rows, actions] += 1
        step = 1.0 / self.N[self.rows, actions] if self.alpha is None else self.alpha
        self.Q[self.rows, actions] += step * (rewards - self.Q[self.rows, actions])


class UCB(_Agent):
    """Upper-confidence-bound action selection, S&B section 2.7, eq. 2.10::

        A_t = argmax_a [ Q_t(a) + c sqrt( ln t / N_t(a) ) ]

    where t = 1, 2, ... is the current time step and N_t(a) the number of times a was
    chosen before t; an arm with N_t(a) = 0 counts as maximising (untried arms first, ties
    at random). Q is a sample average (eq. 2.3). c = 2 is Figure 2.4's setting.

    UCB1 (Auer, Cesa-Bianchi and Fischer, 2002) is c = sqrt(2) with ln n, n = t - 1 the
    number of plays so far: that is `UCB1`.
    """

    _params = ("c",)

    def __init__(self, c: float = 2.0):
        if not c >= 0:
            raise ValueError(f"c must be >= 0 (the exploration weight), got {c!r}")
        self.c = float(c)

    def reset(self, runs, k, rng):
        super().reset(runs, k, rng)
        self.Q = np.zeros((runs, k))
        self.N = np.zeros((runs, k))

    def log_time(self) -> float:
        """ln t, t = 1, 2, ... the current time step."""
        return math.log(self.t + 1)

    def act(self):
        untried = self.N == 0
        with np.errstate(divide="ignore", invalid="ignore"):
            bonus = self.c * np.sqrt(self.log_time() / self.N)
        bonus[untried] = np.inf  # N_t(a) = 0: a maximising action (also at t = 1, ln 1 = 0)
        return argmax_random_ties(self.Q + bonus, self.rng)

    def update(self, actions, rewards):
        self.t += 1
        self.N[self.rows, actions] += 1
        self.Q[self.rows, actions] += ((rewards - self.Q[self.rows, actions])
                                       / self.N[self.rows, actions])


class UCB1(UCB):
    """UCB1 (Auer, Cesa-Bianchi and Fischer, 2002, Figure 1), for rewards in [0, 1]::

        play each arm once; then A = argmax_a [ Q(a) + sqrt( 2 ln n / N(a) ) ]

    with n the number of plays so far (n = t - 1 at step t), i.e. `UCB` with c = sqrt 2 and
    ln n in place of S&B's ln t. Untried arms are played first, in random order. The
    vectorised form of the sheet's `UCB1Agent`.
    """

    _params = ()

    def __init__(self):
        super().__init__(c=math.sqrt(2))

    def log_time(self) -> float:
        """ln n, n = t - 1 the plays so far (n >= k >= 1 once no arm is untried)."""
        return math.log(max(self.t, 1))


class GradientBandit(_Agent):
    """Gradient bandit algorithm, S&B section 2.8.

    Preferences H(a), H_1(a) = 0, choose by the soft-max distribution (eq. 2.11)
    ``pi_t(a) = exp H_t(a) / sum_b exp H_t(b)``, and after reward R_t for action A_t
    (eq. 2.12)::

        H_{t+1}(a) = H_t(a) + alpha (R_t - Rbar_t) (1{a = A_t} - pi_t(a))   for all a

    The baseline Rbar_t is the average of the rewards before time t, with Rbar_1 = R_1 (the
    wording of the 2018 edition; ``baseline=False`` uses Rbar_t = 0, the lower curves of
    Figure 2.5). Early drafts of the book averaged "up through and including time t"; the
    two differ only in the first steps.
    """

    _params = ("alpha", "baseline")

    def __init__(self, alpha: float = 0.1, baseline: bool = True):
        if not alpha > 0:
            raise ValueError(f"alpha must be positive, got {alpha!r}")
        self.alpha, self.baseline = float(alpha), bool(baseline)

    def reset(self, runs, k, rng):
        super().reset(runs, k, rng)
        self.H = np.zeros((runs, k))
        self.mean_reward = np.zeros(runs)

    def policy(self) -> np.ndarray:
        """pi_t(a), eq. 2.11, shape (runs, k) (shifted by max H for numerical safety)."""
        z = np.exp(self.H - _row_max(self.H))
        return z / _row_sum(z)

    def act(self):
        self.pi = self.policy()
        # inverse-CDF sampling: the first arm whose cumulative probability exceeds u ~ U[0, 1)
        cdf = self.pi.cumsum(axis=1)
        cdf[:, -1] = 1.0  # the total, exactly (rounding may leave it just below 1)
        u = self.rng.random((self.runs, 1))
        return np.argmax(cdf > u, axis=1)

    def update(self, actions, rewards):
        self.t += 1
        if self.baseline:
            if self.t == 1:
                self.mean_reward = rewards.astype(float).copy()  # Rbar_1 = R_1
            baseline = self.mean_reward
        else:
            baseline = 0.0
        advantage = (rewards - baseline)[:, None]
        one_hot = np.zeros_like(self.H)
        one_hot[self.rows, actions] = 1.0
        self.H += self.alpha * advantage * (one_hot - self.pi)
        if self.baseline and self.t > 1:
            self.mean_reward += (rewards - self.mean_reward) / self.t  # eq. 2.3, over t


class BernoulliThompson(_Agent):
    """Thompson sampling for Bernoulli rewards (Thompson 1933; Russo et al. 2018, ch. 3).

    Each arm's success probability has a Beta(a, b) posterior, Beta(prior_a, prior_b) at the
    start (uniform for 1, 1). Each step: draw theta(a) ~ Beta(a, b) for every arm, play the
    arm with the largest draw (ties at random); after reward r in {0, 1}:
    a(A) += r, b(A) += 1 - r. S&B mention it in section 2.10 ("posterior sampling").
    """

    _params = ("prior_a", "prior_b")

    def __init__(self, prior_a: float = 1.0, prior_b: float = 1.0):
        if not (prior_a > 0 and prior_b > 0):
            raise ValueError(f"the Beta prior needs prior_a > 0 and prior_b > 0, "
                             f"got {prior_a!r}, {prior_b!r}")
        self.prior_a, self.prior_b = float(prior_a), float(prior_b)

    def reset(self, runs, k, rng):
        super().reset(runs, k, rng)
        self.a = np.full((runs, k), self.prior_a)
        self.b = np.full((runs, k), self.prior_b)

    def act(self):
        return argmax_random_ties(self.rng.beta(self.a, self.b), self.rng)

    def update(self, actions, rewards):
        if np.any((rewards != 0) & (rewards != 1)):
            raise ValueError("BernoulliThompson needs rewards 0 or 1 (a BernoulliTestbed); "
                             "for Gaussian rewards use GaussianThompson")
        self.t += 1
        self.a[self.rows, actions] += rewards
        self.b[self.rows, actions] += 1.0 - rewards


class GaussianThompson(_Agent):
    """Thompson sampling for Gaussian rewards with known standard deviation.

    Prior q*(a) ~ N(prior_mean, prior_std^2), rewards R ~ N(q*(a), reward_std^2) (the
    testbed's N(0, 1) and 1 by default, so the prior is exactly right there). After n
    rewards with sum S for an arm the posterior is normal with precision
    ``1/prior_std^2 + n/reward_std^2`` and mean
    ``(prior_mean/prior_std^2 + S/reward_std^2) / precision``. Each step draws one value
    from every arm's posterior and plays the largest.
    """

    _params = ("prior_mean", "prior_std", "reward_std")

    def __init__(self, prior_mean: float = 0.0, prior_std: float = 1.0,
                 reward_std: float = 1.0):
        if not (prior_std > 0 and reward_std > 0):
            raise ValueError(f"prior_std and reward_std must be positive, got "
                             f"{prior_std!r}, {reward_std!r}")
        self.prior_mean, self.prior_std = float(prior_mean), float(prior_std)
        self.reward_std = float(reward_std)

    def reset(self, runs, k, rng):
        super().reset(runs, k, rng)
        self.N = np.zeros((runs, k))
        self.S = np.zeros((runs, k))

    def posterior(self):
        """(mean, std) of every arm's posterior, arrays of shape (runs, k)."""
        precision = self.prior_std ** -2 + self.N / self.reward_std ** 2
        mean = (self.prior_mean / self.prior_std ** 2 + self.S / self.reward_std ** 2) / precision
        return mean, precision ** -0.5

    def act(self):
        mean, std = self.posterior()
        return argmax_random_ties(mean + std * self.rng.standard_normal(mean.shape), self.rng)

    def update(self, actions, rewards):
        self.t += 1
        self.N[self.rows, actions] += 1
        self.S[self.rows, actions] += rewards


# --- single-run agents (the tutorial sheet's, fixed) ------------------------------------------

class MultiArmedBandit:
    """The sheet's bandit: k arms paying 1 with probability probs[a] ~ Uniform(0, 1), else 0."""

    def __init__(self, k: int, seed=None):
        self.k = _positive_int(k, "k")
        self.rng = _rng(seed)
        self.probs = self.rng.random(self.k)

    def pull(self, arm: int) -> int:
        return int(self.rng.random() < self.probs[arm])


class EpsilonGreedyAgent:
    """The sheet's epsilon-greedy agent with sample averages (S&B section 2.4's box).

    Fixed: ties in argmax broken at random, random numbers from a seeded generator.
    """

    def __init__(self, k: int, eps: float, seed=None):
        self.k, self.eps = _positive_int(k, "k"), _probability(eps, "eps")
        self.rng = _rng(seed)
        self.counts = np.zeros(k)   # N(a), the sheet's self.c
        self.values = np.zeros(k)   # Q(a), the sheet's self.v

    def select_arm(self) -> int:
        if self.rng.random() < self.eps:
            return int(self.rng.integers(self.k))
        return argmax_random_ties(self.values, self.rng)

    def update(self, arm: int, reward: float) -> None:
        self.counts[arm] += 1
        self.values[arm] += (reward - self.values[arm]) / self.counts[arm]   # eq. 2.3


class UCB1Agent:
    """The sheet's UCB1 agent (Auer et al. 2002): try each arm once, then play
    ``argmax_a Q(a) + sqrt(2 ln n / N(a))`` with n the number of plays so far.

    The sheet's ``self.t`` counts updates, which is exactly Auer's n as long as every
    ``select_arm`` is followed by its ``update`` (S&B's eq. 2.10 uses the step number
    t = n + 1). Fixed: the untried arms are tried in random order rather than 0, 1, 2, ...,
    and ties are broken at random.
    """

    def __init__(self, k: int, seed=None):
        self.k = _positive_int(k, "k")
        self.rng = _rng(seed)
        self.counts = np.zeros(k)
        self.values = np.zeros(k)
        self.t = 0  # plays so far

    def select_arm(self) -> int:
        untried = np.flatnonzero(self.counts == 0)
        if untried.size:
            return int(self.rng.choice(untried))
        scores = self.values + np.sqrt(2 * np.log(self.t) / self.counts)
        return argmax_random_ties(scores, self.rng)

    def update(self, arm: int, reward: float) -> None:
        self.counts[arm] += 1
        self.t += 1
        self.values[arm] += (reward - self.values[arm]) / self.counts[arm]


class ThompsonSamplingAgent:
    """The sheet's Beta-Bernoulli Thompson sampling agent (uniform Beta(1, 1) priors).

    ``select_arm`` draws theta(a) ~ Beta(successes + 1, failures + 1) per arm and plays the
    largest; ``update`` counts the reward (0 or 1) as a success or a failure. The sheet's
    version is right; here it draws from a seeded generator.
    """

    def __init__(self, k: int, seed=None):
        self.k = _positive_int(k, "k")
        self.rng = _rng(seed)
        self.alpha = np.ones(k)   # 1 + successes, the sheet's self.s
        self.beta = np.ones(k)    # 1 + failures, the sheet's self.f

    def select_arm(self) -> int:
        return argmax_random_ties(self.rng.beta(self.alpha, self.beta), self.rng)

    def update(self, arm: int, reward: float) -> None:
        if reward not in (0, 1):
            raise ValueError(f"Beta-Bernoulli Thompson sampling needs rewards 0 or 1, "
                             f"got {reward!r}")
        self.alpha[arm] += reward
        self.beta[arm] += 1 - reward


def play(agent, bandit, steps: int) -> np.ndarray:
    """Run one single-run agent on one bandit for `steps` pulls; return the rewards.

    The readable form of the sheet's one-liner
    ``rewards = [agent.update(a := agent.select_arm(), r := bandit.pull(a)) or r ...]``.
    """
    rewards = np.zeros(_positive_int(steps, "steps"))
    for t in range(steps):
        arm = agent.select_arm()
        reward = bandit.pull(arm)
        agent.update(arm, reward)
        rewards[t] = reward
    return rewards
