"""Train DQN (rlcourse.deep.dqn.DQN) on a Gymnasium environment with discrete actions.

    rlcourse train dqn --env CartPole-v1 --steps 50000
    rlcourse train dqn --env Acrobot-v1 --learning-rate 6.3e-4 --run-dir runs/acrobot

The hyperparameters and their defaults are DQN's own (tuned for CartPole-v1); see
`rlcourse_machinery.train._agents` for the run folder and its progress.csv.
"""

import dataclasses

from rlcourse_machinery.train import _agents


@dataclasses.dataclass
class DQNOptions(_agents.RunOptions):
    learning_rate: float = 2.3e-3
    """Adam's step size"""
    buffer_size: int = 50_000
    """replay buffer capacity, transitions"""
    learning_starts: int = 1_000
    """environment steps before the first update"""
    batch_size: int = 64
    """transitions per gradient step"""
    gamma: float = 0.99
    """discount"""
    train_freq: int = 4
    """environment steps between training phases"""
    gradient_steps: int = 2
    """gradient steps per training phase"""
    target_update_interval: int = 250
    """environment steps between target-network updates"""
    tau: float = 1.0
    """target update weight (1: copy)"""
    exploration_fraction: float = 0.16
    """share of the steps over which epsilon falls"""
    exploration_initial_eps: float = 1.0
    """epsilon at the start"""
    exploration_final_eps: float = 0.04
    """epsilon after the fall"""
    max_grad_norm: float = 10.0
    """gradient norm clip"""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """widths of the Q-network's hidden layers"""
    double_q: bool = True
    """Double DQN targets (van Hasselt et al. 2016)"""
    loss: str = "huber"
    """huber or mse"""


CONFIG = DQNOptions


def build(options, env):
    from rlcourse.deep.dqn import DQN

    return DQN(env, seed=options.seed, **_agents.hyperparameters(options))


def main(argv) -> int:
    return _agents.main("dqn", DQNOptions, build, argv)
