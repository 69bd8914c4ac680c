"""Single-run bandit agents: one agent, one bandit, one pull at a time.

`MultiArmedBandit` (Bernoulli arms), `EpsilonGreedyAgent`, `UCB1Agent` and
`ThompsonSamplingAgent`, each with ``select_arm()`` / ``update(arm, reward)``, and `play`,
the agent-bandit loop (choose, pull, learn). Ties in argmax are broken at random
(`rlcourse.policies.greedy`; a bare ``np.argmax`` always picks the first of equal arms, S&B
section 2.2), and every random number comes from a seeded `numpy.random.Generator`, so a
run can be repeated exactly. The vectorised agents of the testbed
(`rlcourse.bandits.agents`) are the same methods for 2000 runs at once.
"""

from __future__ import annotations

import math

import numpy as np

from rlcourse import validate
from rlcourse.errors import InvalidValue
from rlcourse.policies import epsilon_greedy, greedy, ucb

__all__ = ["MultiArmedBandit", "EpsilonGreedyAgent", "UCB1Agent", "ThompsonSamplingAgent",
           "play"]


def _check_update(k, arm, reward):
    """An agent's ``update(arm, reward)``: the arm one of its k, the reward a finite number
    (two comparisons on the fast path)."""
    if type(arm) not in validate.INDEX_TYPES or not 0 <= arm < k:
        validate.index("arm", arm, k)
    if type(reward) not in (int, float, bool, np.bool_) or not -math.inf < reward < math.inf:
        validate.finite("reward", reward)


class MultiArmedBandit:
    """A Bernoulli bandit: k arms paying 1 with probability probs[a] ~ Uniform(0, 1), else 0."""

    def __init__(self, k: int, seed=None):
        self.k = validate.positive_int("k", k)
        self.rng = np.random.default_rng(seed)
        self.probs = self.rng.random(self.k)

    def pull(self, arm: int) -> int:
        if type(arm) not in validate.INDEX_TYPES or not 0 <= arm < self.k:
            validate.index("arm", arm, self.k)
        return int(self.rng.random() < self.probs[arm])


class EpsilonGreedyAgent:
    """Epsilon-greedy with sample averages (S&B section 2.4, "A simple bandit algorithm").

    With probability eps a random arm, otherwise argmax Q (ties at random); after reward R
    for arm A: N(A) += 1, Q(A) += (R - Q(A)) / N(A) (eq. 2.3).
    """

    def __init__(self, k: int, eps: float, seed=None):
        self.k, self.eps = validate.positive_int("k", k), validate.probability("eps", eps)
        self.rng = np.random.default_rng(seed)
        self.counts = np.zeros(k)   # N(a)
        self.values = np.zeros(k)   # Q(a)

    def select_arm(self) -> int:
        return epsilon_greedy(self.values, self.eps, self.rng)

    def update(self, arm: int, reward: float) -> None:
        _check_update(self.k, arm, reward)
        self.counts[arm] += 1
        self.values[arm] += (reward - self.values[arm]) / self.counts[arm]   # eq. 2.3


class UCB1Agent:
    """UCB1 (Auer, Cesa-Bianchi and Fischer 2002, Figure 1): try each arm once, then play
    ``argmax_a Q(a) + sqrt(2 ln n / N(a))`` with n the number of plays so far.

    ``self.t`` counts updates, which is Auer's n as long as every ``select_arm`` is
    followed by its ``update`` (S&B's eq. 2.10 uses the step number t = n + 1). The untried
    arms are tried in random order, and ties are broken at random.
    """

    def __init__(self, k: int, seed=None):
        self.k = validate.positive_int("k", k)
        self.rng = np.random.default_rng(seed)
        self.counts = np.zeros(k)
        self.values = np.zeros(k)
        self.t = 0  # plays so far

    def select_arm(self) -> int:
        # an untried arm scores +inf, so the untried arms come first, in random order
        return greedy(ucb(self.values, self.counts, max(self.t, 1), c=math.sqrt(2)), self.rng)

    def update(self, arm: int, reward: float) -> None:
        _check_update(self.k, arm, reward)
        self.counts[arm] += 1
        self.t += 1
        self.values[arm] += (reward - self.values[arm]) / self.counts[arm]


class ThompsonSamplingAgent:
    """Beta-Bernoulli Thompson sampling (Thompson 1933), uniform Beta(1, 1) priors.

    ``select_arm`` draws theta(a) ~ Beta(successes + 1, failures + 1) per arm and plays the
    largest; ``update`` counts the reward (0 or 1) as a success or a failure.
    """

    def __init__(self, k: int, seed=None):
        self.k = validate.positive_int("k", k)
        self.rng = np.random.default_rng(seed)
        self.alpha = np.ones(k)   # 1 + successes
        self.beta = np.ones(k)    # 1 + failures

    def select_arm(self) -> int:
        return greedy(self.rng.beta(self.alpha, self.beta), self.rng)

    def update(self, arm: int, reward: float) -> None:
        _check_update(self.k, arm, reward)
        if reward not in (0, 1):
            raise ValueError(f"Beta-Bernoulli Thompson sampling needs rewards 0 or 1, "
                             f"got {reward!r}")
        self.alpha[arm] += reward
        self.beta[arm] += 1 - reward


def _check_arms(agent, bandit):
    """Refuse an agent and a bandit with different numbers of arms (where both say)."""
    agent_k, bandit_k = getattr(agent, "k", None), getattr(bandit, "k", None)
    if agent_k is not None and bandit_k is not None and agent_k != bandit_k:
        raise InvalidValue(f"the agent has {agent_k} arms but the bandit has {bandit_k}: "
                           f"make the agent with k={bandit_k}, the bandit's number of arms")


def play(agent, bandit, steps: int) -> np.ndarray:
    """Run one single-run agent on one bandit for `steps` pulls; return the rewards.

    Each step, in order: choose an arm, pull it, learn from the reward.
    """
    rewards = np.zeros(validate.positive_int("steps", steps))
    _check_arms(agent, bandit)
    for t in range(steps):
        arm = agent.select_arm()
        reward = bandit.pull(arm)
        agent.update(arm, reward)
        rewards[t] = reward
    return rewards
