"""The k-armed testbed of Sutton & Barto (S&B), chapter 2, vectorised over runs.

A testbed holds ``runs`` independent k-armed bandit problems at once (arrays of shape
``(runs, k)``); a vectorised agent (`rlcourse.bandits.agents`) keeps its estimates for all
of them in arrays of the same shape and acts in all of them with one call, so one loop
iteration of `simulate` is one time step of every run::

    testbed = GaussianTestbed(k=10, runs=2000, seed=0)    # S&B section 2.3
    result = simulate(EpsilonGreedy(epsilon=0.1), testbed, steps=1000, seed=1)
    result.rewards.mean(axis=0)                            # S&B Figure 2.2, top
    result.optimal.mean(axis=0)                            # S&B Figure 2.2, bottom

Same seed, same numbers: every random draw comes from generators created from the seeds
you pass, in a fixed order.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rlcourse import validate

__all__ = ["GaussianTestbed", "RandomWalkTestbed", "BernoulliTestbed", "Simulation", "simulate"]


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
        self.k = validate.positive_int("k", k)
        self.runs = validate.positive_int("runs", runs)
        self.q_star = np.random.default_rng(seed).normal(mean, 1.0, size=(self.runs, self.k))

    def pull(self, actions, rng) -> np.ndarray:
        """Rewards ``R ~ N(q*(A), 1)`` for one action per run (`actions`, shape (runs,))."""
        return self.q_star[np.arange(self.runs), actions] + rng.standard_normal(self.runs)

    def __repr__(self):
        return f"GaussianTestbed(k={self.k}, runs={self.runs})"


class RandomWalkTestbed(GaussianTestbed):
    """A nonstationary testbed, S&B section 2.5 (Exercise 2.5): the true values move.

    All q*(a) start equal, at 0, and take independent random walks: after every step each
    q*(a) of each run gains an increment ~ N(0, walk_std^2) (walk_std = 0.01 in the book).
    Rewards are ``R ~ N(q*(A), 1)`` as in `GaussianTestbed`. `simulate` calls `reset`
    before the first step and `drift` after every step; the walk comes from the testbed's
    own seed, so agents compared on one testbed face the same walks.

    Arguments:
        k: number of arms (10 in the book).
        runs: number of independent problems.
        walk_std: standard deviation of each step's increment (0.01).
        seed: seed of the random walks.
    """

    def __init__(self, k: int = 10, runs: int = 2000, walk_std: float = 0.01, seed=None):
        self.k = validate.positive_int("k", k)
        self.runs = validate.positive_int("runs", runs)
        self.walk_std = validate.number("walk_std", walk_std, low=0,
                                        fix="the walk's step is a standard deviation >= 0, "
                                            "e.g. 0.01")
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        """Back to the start: every q*(a) = 0, the walk's generator seeded afresh."""
        self.walk_rng = np.random.default_rng(self.seed)
        self.q_star = np.zeros((self.runs, self.k))

    def drift(self) -> None:
        """One step of the random walk: q*(a) += N(0, walk_std^2) for every arm and run."""
        self.q_star += self.walk_std * self.walk_rng.standard_normal(self.q_star.shape)

    def __repr__(self):
        return f"RandomWalkTestbed(k={self.k}, runs={self.runs}, walk_std={self.walk_std})"


class BernoulliTestbed:
    """`runs` independent k-armed Bernoulli bandits (the `MultiArmedBandit` of each run).

    Arm ``a`` pays 1 with probability ``p(a)`` and 0 otherwise; the probabilities are drawn
    once per run, ``p(a) ~ Uniform(0, 1)``. Its true values ``q_star`` are these
    probabilities.
    """

    def __init__(self, k: int = 10, runs: int = 2000, seed=None):
        self.k = validate.positive_int("k", k)
        self.runs = validate.positive_int("runs", runs)
        self.q_star = np.random.default_rng(seed).random((self.runs, self.k))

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
    problems, as in S&B's figures. A nonstationary testbed (one with ``drift()``, such as
    `RandomWalkTestbed`) is reset first and drifts after every step; `optimal` and `regret`
    are then measured against the true values of that step.
    """
    steps = validate.positive_int("steps", steps)
    for verb in ("reset", "act", "update"):
        if not callable(getattr(agent, verb, None)):
            raise TypeError(f"{agent!r} is not a vectorised bandit agent: it needs "
                            f"reset(runs, k, rng), act() and update(actions, rewards) "
                            f"(the single-run agents go with `play` instead)")
    agent_rng, reward_rng = np.random.default_rng(seed).spawn(2)
    drifts = callable(getattr(testbed, "drift", None))
    if drifts:
        testbed.reset()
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
        if drifts:
            testbed.drift()
            q_star = testbed.q_star
            best_value = q_star.max(axis=1)
            is_best = q_star == best_value[:, None]
    return Simulation(rewards.T, optimal.T, regret.T)
