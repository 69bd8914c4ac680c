"""Stochastic policies pi(a|s, theta) for the policy-gradient methods: what turns a network's
output into a distribution over actions, and the log-probabilities the gradient needs.

    CategoricalPolicy                   discrete actions: observation -> logits -> Categorical
    gaussian_log_prob(a, mean, std)     continuous actions: log N(a; mean, std^2 I)

`rlcourse.deep.reinforce` (S&B 13.3) learns a `CategoricalPolicy`; `rlcourse.deep.elite`
(an elite-sample method for FetchSlide) uses the Gaussian with a fixed standard deviation.
"""

from __future__ import annotations

import math
from typing import Sequence

import torch
from gymnasium import spaces
from torch import nn

from rlcourse.deep.common import encode, feature_size
from rlcourse.deep.nets import mlp
from rlcourse.errors import UsageError

#: the hidden activations a policy can be built with, by name
ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}


class CategoricalPolicy(nn.Module):
    """pi(a|s, theta): an MLP from the encoded observation (`rlcourse.deep.common.encode`:
    one-hot for a Discrete space, as ``torch.eye(n_states)[state]``) to one logit per action.

    With ``hidden_sizes=()`` it is a single linear layer followed by a softmax (S&B eq. 13.2,
    soft-max in action preferences), the simplest ``PolicyNet`` for FrozenLake. Logits (not probabilities) are
    returned, and log-probabilities are taken with ``log_softmax``, which is exact where
    ``torch.log(torch.softmax(...))`` underflows to ``-inf``.
    """

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space,
                 hidden_sizes: Sequence[int] = (64,), activation=nn.Tanh):
        super().__init__()
        if not isinstance(action_space, spaces.Discrete):
            raise UsageError(f"CategoricalPolicy needs a Discrete action space, got "
                             f"{action_space}; REINFORCE here handles discrete actions only")
        self.observation_space = observation_space
        self.n_features = feature_size(observation_space)
        self.n_actions = int(action_space.n)
        self.action_start = int(action_space.start)
        self.net = mlp([self.n_features, *hidden_sizes, self.n_actions], activation=activation)

    def encode(self, observations) -> torch.Tensor:
        """A batch of observations as the network's float32 inputs."""
        return torch.from_numpy(encode(self.observation_space, observations))

    def forward(self, observations) -> torch.Tensor:
        """Logits, shape (batch, n_actions)."""
        if not isinstance(observations, torch.Tensor) or observations.dtype != torch.float32 \
                or observations.shape[-1] != self.n_features:
            observations = self.encode(observations)
        return self.net(observations)

    def distribution(self, observations) -> torch.distributions.Categorical:
        return torch.distributions.Categorical(logits=self(observations))

    def probabilities(self, observations) -> torch.Tensor:
        return torch.softmax(self(observations), dim=-1)


def gaussian_log_prob(actions, mean, std):
    """``log N(actions; mean, std^2 I)`` summed over the action dimensions."""
    var = std ** 2
    k = actions.shape[-1]
    return (-((actions - mean) ** 2).sum(-1) / (2 * var)
            - 0.5 * k * math.log(2 * math.pi * var))


__all__ = ["ACTIVATIONS", "CategoricalPolicy", "gaussian_log_prob"]
