"""What every deep agent shares: observations as network inputs, the environment it is given,
and its evaluation.

    feature_size(space), encode(space, obs)   observations -> float32 network inputs
    is_single(space, obs)                      one observation, or a batch of them?
    make_env(env)                              a registered id or an environment -> an environment
    SpacesOnly, rebuild                        a saved model rebuilt, with or without its env
    evaluate(policy, envs, seed)               one episode per environment, side by side
    evaluate_policy(model, env, n_episodes)    the returns of n episodes (SB3's evaluate_policy)
    Evaluator                                  a `learn` callback: evaluate every n steps,
                                               save the model at its best evaluation

The agents (`rlcourse.deep.dqn.DQN`, `rlcourse.deep.reinforce.REINFORCE`,
`rlcourse.deep.actor_critic.A2C` and `OneStepActorCritic`) follow Stable-Baselines3's
conventions: the constructor takes an environment or a registered id, the hyperparameters are
keyword arguments with defaults, ``predict(obs, deterministic=False)`` samples from the
behaviour policy unless asked for the deterministic one, ``model.num_timesteps`` counts the
environment steps trained.
"""

from __future__ import annotations

import math
import time

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rlcourse.deep.episodes import run_episodes
from rlcourse.errors import UsageError


# --- observations as network inputs ---------------------------------------------------------

def feature_size(space) -> int:
    """The length of the vector `encode(space, obs)` gives for one observation of `space`."""
    if isinstance(space, spaces.Discrete):
        return int(space.n)
    if isinstance(space, spaces.MultiDiscrete):
        if space.nvec.ndim != 1:
            raise ValueError("only 1-D MultiDiscrete observation spaces are supported; flatten "
                             "the observation with gymnasium.wrappers.FlattenObservation")
        return int(np.sum(space.nvec))
    if isinstance(space, (spaces.Box, spaces.MultiBinary)):
        return math.prod(space.shape)           # a Python int, without numpy's overhead
    raise TypeError(f"cannot feed a {type(space).__name__} observation to a network: use a "
                    "Box, Discrete, MultiDiscrete or MultiBinary observation space (or wrap "
                    "the environment)")


def encode(space, obs) -> np.ndarray:
    """Observations as float32 network inputs, shape (batch, feature_size(space)).

    A Box (or MultiBinary) observation is flattened; a Discrete one becomes a one-hot vector
    (``torch.eye(n_states)[state]``: a linear layer on it is a table, one weight row per
    state, while a hidden layer shares its weights across states); a MultiDiscrete one becomes the concatenated one-hot vectors of its
    components. Both count from the space's ``start``: value ``start`` is the first slot. A
    single observation gives batch 1.
    """
    size = feature_size(space)
    if isinstance(space, spaces.Discrete):
        index = np.asarray(obs, dtype=np.int64).reshape(-1) - int(space.start)
        out = np.zeros((index.size, size), dtype=np.float32)
        out[np.arange(index.size), index] = 1.0
        return out
    if isinstance(space, spaces.MultiDiscrete):
        nvec = np.asarray(space.nvec).reshape(-1)
        values = np.asarray(obs, dtype=np.int64).reshape(-1, nvec.size) - space.start
        offsets = np.concatenate([[0], np.cumsum(nvec)[:-1]])
        out = np.zeros((values.shape[0], size), dtype=np.float32)
        out[np.arange(values.shape[0])[:, None], offsets + values] = 1.0
        return out
    return np.asarray(obs, dtype=np.float32).reshape(-1, size)


def is_single(space, obs) -> bool:
    """True when `obs` is one observation of `space`, False when it is a batch of them."""
    return np.ndim(obs) == len(space.shape)


# --- the environment an agent is given --------------------------------------------------------

def make_env(env):
    """`env` itself, or ``gym.make(env)`` for a registered id such as ``"CartPole-v1"``."""
    if isinstance(env, str):
        return gym.make(env)
    if not hasattr(env, "observation_space") or not hasattr(env, "action_space"):
        raise TypeError(f"expected a Gymnasium environment or a registered id such as "
                        f"'CartPole-v1', got {env!r}")
    return env


class SpacesOnly:
    """Stands in for the environment of a model loaded without one: it can predict, not learn."""

    def __init__(self, observation_space, action_space):
        self.observation_space = observation_space
        self.action_space = action_space

    def reset(self, **kwargs):
        raise RuntimeError("this model was loaded without an environment: load it with "
                           "load(path, env=...) to continue training")

    step = reset


def rebuild(cls, state, path, env=None):
    """``cls(env, **hyperparameters)`` for a model saved in `state` (a checkpoint at `path`).

    Without `env` the model gets a `SpacesOnly` stand-in: it can predict, not learn. With
    one (an environment or an id), its spaces must be those the model was trained on.
    """
    if env is None:
        env = SpacesOnly(state["observation_space"], state["action_space"])
    model = cls(env, **state["hyperparameters"])
    if model.observation_space != state["observation_space"] or \
            model.action_space != state["action_space"]:
        raise ValueError(f"{path} was trained on observation space "
                         f"{state['observation_space']} and action space "
                         f"{state['action_space']}; the env given has "
                         f"{model.observation_space} and {model.action_space}")
    return model


# --- evaluation --------------------------------------------------------------------------------

def evaluate(policy, envs, seed: int | None = 0, outcomes: bool = False):
    """Run one episode in each of `envs` (a list) with `policy`; return their returns.

    `policy(obs_batch) -> actions` acts on a batch of observations (for a model:
    ``lambda obs: model.predict(obs, deterministic=True)[0]``); the episodes run side by
    side, so the policy is called once per time step for all of them (`run_episodes`).
    Episode i starts from ``reset(seed=seed + i)`` (unseeded when `seed` is None); a
    return is its rewards added in order.

    With ``outcomes=True`` it returns ``(returns, terminated, infos)``: whether each episode
    ended in a terminal state (rather than at a time limit) and the ``info`` of its last step.
    """
    seeds = None if seed is None else [seed + i for i in range(len(envs))]
    episodes = run_episodes(envs, policy, seeds)
    returns = np.array([episode.running_return for episode in episodes])
    terminal = np.array([episode.terminated for episode in episodes])
    infos = [episode.info for episode in episodes]
    return (returns, terminal, infos) if outcomes else returns


def evaluate_policy(model, env, n_episodes: int = 20, deterministic: bool = True,
                    seed: int | None = None) -> np.ndarray:
    """The returns of `n_episodes` episodes of `model` (SB3's ``evaluate_policy``).

    `model` has ``predict(obs, deterministic)``; `env` is a registered id (then
    `n_episodes` copies run side by side) or an environment (episodes one after another).
    Episode i is reset with ``seed + i`` when `seed` is given.
    """
    if n_episodes < 1:
        raise UsageError(f"n_episodes must be at least 1, got {n_episodes}")

    def policy(obs):
        return model.predict(obs, deterministic=deterministic)[0]

    if isinstance(env, str):
        envs = [gym.make(env) for _ in range(n_episodes)]
        try:
            return evaluate(policy, envs, seed)
        finally:
            for e in envs:
                e.close()
    return np.concatenate([evaluate(policy, [make_env(env)], None if seed is None else seed + i)
                           for i in range(n_episodes)])


class Evaluator:
    """A `learn` callback: evaluate the model every `every` environment steps, keep the best.

    At the first call at or after each multiple of `every` (DQN calls back after every step,
    A2C and REINFORCE after every update of many steps) the deterministic policy (or
    `policy(obs_batch)`, if given) plays one episode in each of `envs`, seeds `seed`,
    `seed` + 1, ...; ``steps`` gets the model's true step count and ``means`` the mean
    return. With `save_to` the model is saved there at its best evaluation (the first one to
    reach the best mean), so the saved model is the one whose score was recorded. Training
    stops once the mean reaches `stop_at`, if given. ``seconds`` is the wall time spent
    evaluating, not training. A subclass that records more overrides `evaluate`.
    """

    def __init__(self, envs, every: int = 2_000, seed: int = 10_000, stop_at=None,
                 policy=None, save_to=None):
        self.envs, self.every, self.seed, self.stop_at = envs, every, seed, stop_at
        self.policy, self.save_to = policy, save_to
        self.steps, self.means = [], []
        self.best = float("-inf")
        self.next_at = every
        self.start = time.perf_counter()
        self.seconds = 0.0

    def evaluate(self, model) -> float:
        """The mean return of one evaluation of `model`."""
        policy = self.policy or (lambda obs: model.predict(obs, deterministic=True)[0])
        return float(evaluate(policy, self.envs, self.seed).mean())

    def __call__(self, model):
        if model.num_timesteps < self.next_at:
            return True
        start = time.perf_counter()
        while self.next_at <= model.num_timesteps:
            self.next_at += self.every
        self.steps.append(model.num_timesteps)
        self.means.append(self.evaluate(model))
        if self.save_to is not None and self.means[-1] > self.best:
            self.best = self.means[-1]
            model.save(self.save_to)
        self.seconds += time.perf_counter() - start
        return not (self.stop_at is not None and self.means[-1] >= self.stop_at)

    def solved_step(self, threshold: float):
        """The first evaluated step whose mean reached `threshold`, or None."""
        return next((s for s, m in zip(self.steps, self.means) if m >= threshold), None)
