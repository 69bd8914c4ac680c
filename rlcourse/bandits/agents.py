"""Vectorised bandit agents for the testbed (S&B 2nd ed., chapter 2; `simulate`).

Each agent acts in ``runs`` problems at once: ``reset(runs, k, rng)``, then per step
``act()`` (one action per run) and ``update(actions, rewards)``. `EpsilonGreedy` (sample
averages, eq. 2.3/2.4, or a constant step size, eq. 2.5, and optimistic initial values,
section 2.6), `UCB` (eq. 2.10), `UCB1` (Auer et al.'s, c = sqrt 2 with ln n),
`GradientBandit` (eqs. 2.11-2.12), `BernoulliThompson` (Beta-Bernoulli) and
`GaussianThompson` (normal prior, known reward variance). Action selection comes from
`rlcourse.policies` (ties broken at random).
"""

from __future__ import annotations

import math

import numpy as np

from rlcourse import validate
from rlcourse.policies import epsilon_greedy, greedy, ucb

__all__ = ["EpsilonGreedy", "UCB", "UCB1", "GradientBandit", "BernoulliThompson",
           "GaussianThompson"]


def _row_sum(values):
    """``values.sum(axis=1, keepdims=True)`` of a (runs, k) array, faster: numpy reduces
    many short rows slowly, so the contiguous transpose is summed along its long axis.

    Each row is summed left to right, so the last bit may differ from `numpy.sum`'s
    pairwise order; the result is the same on every run.
    """
    return np.ascontiguousarray(values.T).sum(axis=0)[:, None]


class _Agent:
    """Shared state: ``runs`` x ``k`` arrays, the generator, and the step counter t."""

    def reset(self, runs: int, k: int, rng) -> None:
        """Start afresh in `runs` problems with `k` arms, drawing random numbers from `rng`."""
        self.runs, self.k, self.rng = runs, k, np.random.default_rng(rng)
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
        self.epsilon = validate.probability("epsilon", epsilon)
        if alpha is not None:
            validate.step_size("alpha", alpha, fix="a step size lies in (0, 1], e.g. 0.1; "
                               "or None for sample averages")
        validate.finite("initial", initial)
        self.alpha, self.initial = alpha, float(initial)

    def reset(self, runs, k, rng):
        super().reset(runs, k, rng)
        self.Q = np.full((runs, k), self.initial)
        self.N = np.zeros((runs, k))

    def act(self):
        return epsilon_greedy(self.Q, self.epsilon, self.rng)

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
        validate.number("c", c, low=0, fix="c is the exploration weight, >= 0, e.g. 2")
        self.c = float(c)

    def reset(self, runs, k, rng):
        super().reset(runs, k, rng)
        self.Q = np.zeros((runs, k))
        self.N = np.zeros((runs, k))

    def time(self) -> int:
        """t = 1, 2, ... the current time step."""
        return self.t + 1

    def act(self):
        return greedy(ucb(self.Q, self.N, self.time(), self.c), self.rng)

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
    vectorised form of `UCB1Agent`.
    """

    _params = ()

    def __init__(self):
        super().__init__(c=math.sqrt(2))

    def time(self) -> int:
        """n = t - 1, the plays so far (at least 1: ln 1 = 0 while arms are untried)."""
        return max(self.t, 1)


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
        validate.positive("alpha", alpha, fix="the preferences' step size is > 0, e.g. 0.1")
        self.alpha, self.baseline = float(alpha), bool(baseline)

    def reset(self, runs, k, rng):
        super().reset(runs, k, rng)
        self.H = np.zeros((runs, k))
        self.mean_reward = np.zeros(runs)

    def policy(self) -> np.ndarray:
        """pi_t(a), eq. 2.11, shape (runs, k) (shifted by max H for numerical safety)."""
        z = np.exp(self.H - self.H.max(axis=1, keepdims=True))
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
        for name, value in (("prior_a", prior_a), ("prior_b", prior_b)):
            validate.positive(name, value, fix="a Beta prior's counts are > 0, e.g. 1")
        self.prior_a, self.prior_b = float(prior_a), float(prior_b)

    def reset(self, runs, k, rng):
        super().reset(runs, k, rng)
        self.a = np.full((runs, k), self.prior_a)
        self.b = np.full((runs, k), self.prior_b)

    def act(self):
        return greedy(self.rng.beta(self.a, self.b), self.rng)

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
        validate.finite("prior_mean", prior_mean)
        for name, value in (("prior_std", prior_std), ("reward_std", reward_std)):
            validate.positive(name, value, fix="a standard deviation is > 0, e.g. 1")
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
        return greedy(mean + std * self.rng.standard_normal(mean.shape), self.rng)

    def update(self, actions, rewards):
        self.t += 1
        self.N[self.rows, actions] += 1
        self.S[self.rows, actions] += rewards
