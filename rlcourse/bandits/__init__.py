"""Multi-armed bandits: the k-armed testbed and its agents (Sutton & Barto, chapter 2).

    testbed.py     GaussianTestbed (S&B section 2.3), RandomWalkTestbed (section 2.5),
                   BernoulliTestbed, `simulate`: many independent runs at once, as S&B's
                   figures average them
    agents.py      the vectorised agents `simulate` plays: EpsilonGreedy, UCB, UCB1,
                   GradientBandit, BernoulliThompson, GaussianThompson
    single_run.py  one agent on one Bernoulli bandit: MultiArmedBandit, EpsilonGreedyAgent,
                   UCB1Agent, ThompsonSamplingAgent, and `play`, the choose-pull-learn loop

Both kinds of agent choose their actions with `rlcourse.policies` (epsilon-greedy, UCB
scores, ties broken at random). Everything is importable from here::

    from rlcourse.bandits import EpsilonGreedy, GaussianTestbed, simulate
"""

from rlcourse.bandits.agents import (UCB, UCB1, BernoulliThompson, EpsilonGreedy,
                                     GaussianThompson, GradientBandit)
from rlcourse.bandits.single_run import (EpsilonGreedyAgent, MultiArmedBandit, ThompsonSamplingAgent,
                                    UCB1Agent, play)
from rlcourse.bandits.testbed import (BernoulliTestbed, GaussianTestbed, RandomWalkTestbed,
                                      Simulation, simulate)

__all__ = [
    "GaussianTestbed", "RandomWalkTestbed", "BernoulliTestbed", "Simulation", "simulate",
    "EpsilonGreedy", "UCB", "UCB1", "GradientBandit", "BernoulliThompson", "GaussianThompson",
    "MultiArmedBandit", "EpsilonGreedyAgent", "UCB1Agent", "ThompsonSamplingAgent", "play",
]
