"""Train REINFORCE (rlcourse.deep.reinforce.REINFORCE) on a Gymnasium environment with
discrete actions.

    rlcourse train reinforce --env CartPole-v1 --steps 100000 --baseline

The hyperparameters and their defaults are REINFORCE's own; see
`rlcourse_machinery.train._agents` for the run folder and its progress.csv.
"""

import dataclasses

from rlcourse_machinery.train import _agents


@dataclasses.dataclass
class REINFORCEOptions(_agents.RunOptions):
    steps: int = 100_000
    """environment steps to train for (whole batches of episodes)"""
    learning_rate: float = 0.01
    """Adam's step size"""
    gamma: float = 0.99
    """discount"""
    returns: str = "reward_to_go"
    """reward_to_go or total"""
    normalize: bool = False
    """normalise each batch's returns"""
    baseline: bool = False
    """subtract a learned state-value baseline"""
    baseline_lr: float = 0.01
    """the baseline's step size"""
    ent_coef: float = 0.0
    """weight of the entropy bonus"""
    batch_episodes: int = 1
    """episodes per update"""
    hidden_sizes: tuple[int, ...] = (64,)
    """widths of the policy's hidden layers"""
    activation: str = "tanh"
    """tanh or relu"""
    optimizer: str = "adam"
    """adam or sgd"""


CONFIG = REINFORCEOptions


def build(options, env):
    from rlcourse.deep.reinforce import REINFORCE

    return REINFORCE(env, seed=options.seed, **_agents.hyperparameters(options))


def learn(model, steps, callback):
    model.learn(total_timesteps=steps, callback=callback, progress_bar=False)


def main(argv) -> int:
    return _agents.main("reinforce", REINFORCEOptions, build, argv, learn=learn)
