"""Multi-armed bandits: the k-armed testbed and its agents (Sutton & Barto, chapter 2).

    testbed.py   GaussianTestbed (S&B section 2.3), BernoulliTestbed, `simulate`: many
                 independent runs at once, as S&B's figures average them
    agents.py    the vectorised agents `simulate` plays: EpsilonGreedy, UCB, UCB1,
                 GradientBandit, BernoulliThompson, GaussianThompson
    sheet.py     the tutorial sheet's single-run agents (question 1), fixed, and `play`

Both kinds of agent choose their actions with `rlcourse.policies` (epsilon-greedy, UCB
scores, ties broken at random). Everything is importable from here::

    from rlcourse.bandits import EpsilonGreedy, GaussianTestbed, simulate
"""

from rlcourse.bandits.agents import (UCB, UCB1, BernoulliThompson, EpsilonGreedy,
                                     GaussianThompson, GradientBandit)
from rlcourse.bandits.sheet import (EpsilonGreedyAgent, MultiArmedBandit, ThompsonSamplingAgent,
                                    UCB1Agent, play)
from rlcourse.bandits.testbed import BernoulliTestbed, GaussianTestbed, Simulation, simulate

__all__ = [
    "GaussianTestbed", "BernoulliTestbed", "Simulation", "simulate",
    "EpsilonGreedy", "UCB", "UCB1", "GradientBandit", "BernoulliThompson", "GaussianThompson",
    "MultiArmedBandit", "EpsilonGreedyAgent", "UCB1Agent", "ThompsonSamplingAgent", "play",
]
