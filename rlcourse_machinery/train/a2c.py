"""Train A2C (rlcourse.deep.actor_critic.A2C) on a Gymnasium environment with discrete actions.

    rlcourse train a2c --env Acrobot-v1 --steps 200000
    rlcourse train a2c --env CartPole-v1 --n-envs 8 --rollout-steps 5

The hyperparameters and their defaults are A2C's own; see `rlcourse_machinery.train._agents`
for the run folder and its progress.csv.
"""

import dataclasses
from typing import Annotated

import tyro

from rlcourse_machinery.train import _agents


@dataclasses.dataclass
class A2COptions(_agents.RunOptions):
    steps: int = 200_000
    """environment steps to train for, all copies together"""
    n_envs: int = 8
    """copies of the environment stepped side by side"""
    n_steps: Annotated[int, tyro.conf.arg(name="rollout-steps")] = 5
    """steps per copy per update (the n of the n-step return; A2C's n_steps)"""
    learning_rate: float = 1e-3
    """Adam's step size"""
    gamma: float = 0.99
    """discount"""
    ent_coef: float = 0.01
    """weight of the entropy bonus"""
    vf_coef: float = 0.5
    """weight of the value loss"""
    max_grad_norm: float = 0.5
    """gradient norm clip"""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """widths of the shared hidden layers"""
    normalize_advantage: bool = False
    """normalise each batch's advantages"""


CONFIG = A2COptions


def build(options, env):
    from rlcourse.deep.actor_critic import A2C

    env.close()       # A2C makes its own vector of copies from the id
    return A2C(options.env, seed=options.seed, **_agents.hyperparameters(options))


def main(argv) -> int:
    return _agents.main("a2c", A2COptions, build, argv)
