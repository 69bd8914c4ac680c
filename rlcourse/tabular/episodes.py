"""Episodes of a tabular environment: the record S_0, A_0, R_1, ..., S_T, playing one, its
returns, and the tables the tabular methods start from (Sutton & Barto (S&B), 2nd ed.)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["Episode", "run_episode", "random_walk", "discounted_returns", "learning_curve",
           "initial_table", "discrete_spaces"]


@dataclass
class Episode:
    """One episode: S_0, A_0, R_1, S_1, ..., S_T.

    ``states`` has T + 1 entries (the last is where the episode ended), ``actions`` and
    ``rewards`` T each (``rewards[t]`` is R_{t+1}). ``terminated`` says whether S_T is
    terminal; when it is not (a truncated episode), prediction bootstraps from V(S_T).
    """

    states: Sequence[int]
    rewards: Sequence[float]
    actions: Sequence[int] = ()
    terminated: bool = True

    def __post_init__(self):
        if len(self.states) != len(self.rewards) + 1:
            raise ValueError(f"an episode has one more state than rewards (S_0 ... S_T and "
                             f"R_1 ... R_T): got {len(self.states)} states and "
                             f"{len(self.rewards)} rewards")

    def __len__(self):
        return len(self.rewards)

    @property
    def total_reward(self) -> float:
        return float(np.sum(self.rewards))


def run_episode(env, policy, rng: np.random.Generator, seed: int | None = None,
                max_steps: int | None = None) -> Episode:
    """Play one episode of `policy` in `env`.

    `policy` is an array of actions (one per state), an array of probabilities
    (states x actions), or a function ``policy(state, rng) -> action``. The episode ends on
    termination or truncation, or after `max_steps` steps (then it counts as truncated).
    """
    act = _as_policy_function(policy)
    state, _ = env.reset(seed=seed)
    states, actions, rewards, terminated = [int(state)], [], [], False
    while max_steps is None or len(rewards) < max_steps:
        action = act(state, rng)
        state, reward, terminated, truncated, _ = env.step(action)
        states.append(int(state)); actions.append(int(action)); rewards.append(float(reward))
        if terminated or truncated:
            break
    return Episode(states, rewards, actions, bool(terminated))


def random_walk(n_states: int, n_episodes: int, rng: np.random.Generator,
                left_reward: float = 0.0) -> list:
    """`n_episodes` episodes of S&B's random walk (Example 6.2, 5 states; section 7.1, 19).

    States 1 .. n_states lie in a row between two terminal states, 0 on the left and
    n_states + 1 on the right. Every episode starts in the middle and steps left or right
    with probability 1/2 each; leaving on the right pays +1, on the left `left_reward`
    (0 in Example 6.2, -1 in section 7.1), every other step 0. Actions: 0 left, 1 right.
    """
    episodes = []
    for _ in range(n_episodes):
        state, states, actions = (n_states + 1) // 2, [(n_states + 1) // 2], []
        while 0 < state <= n_states:
            action = int(rng.random() < 0.5)
            state += 1 if action else -1
            states.append(state); actions.append(action)
        last = 1.0 if state > n_states else float(left_reward)
        episodes.append(Episode(states, [0.0] * (len(actions) - 1) + [last], actions))
    return episodes


def _as_policy_function(policy):
    if callable(policy):
        return policy
    table = np.asarray(policy)
    if table.ndim == 1:
        return lambda state, rng: int(table[state])
    if table.ndim == 2:
        return lambda state, rng: int(rng.choice(table.shape[1], p=table[state]))
    raise ValueError("a policy is an array of actions (states,), an array of probabilities "
                     f"(states, actions) or a function (state, rng) -> action; got shape "
                     f"{table.shape}")



def discounted_returns(rewards, gamma: float) -> np.ndarray:
    """G_t = R_{t+1} + gamma G_{t+1} for every t, computed backwards (G_T = 0; S&B eq. 3.9)."""
    returns = np.zeros(len(rewards))
    G = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        G = rewards[t] + gamma * G
        returns[t] = G
    return returns


def initial_table(shape, initial_value, table, name) -> np.ndarray:
    """A new table: `table` copied (the caller's is not changed) or filled with `initial_value`."""
    if table is None:
        return np.full(shape, float(initial_value))
    table = np.array(table, dtype=float)
    if table.shape != tuple(shape):
        raise ValueError(f"{name} has shape {table.shape}, expected {tuple(shape)}")
    return table


def discrete_spaces(env) -> tuple[int, int]:
    """(number of states, number of actions) of an environment with discrete spaces."""
    try:
        n_states, n_actions = int(env.observation_space.n), int(env.action_space.n)
    except AttributeError:
        raise TypeError("tabular methods need discrete observation and action spaces "
                        f"(gymnasium.spaces.Discrete); got {env.observation_space} and "
                        f"{env.action_space}") from None
    return n_states, n_actions


def learning_curve(returns, window: int = 1) -> np.ndarray:
    """Moving average of per-episode returns over the last axis (``window`` episodes).

    Returns ``len - window + 1`` points (the valid part); entry i averages episodes
    i .. i + window - 1. Works on one run (episodes,) or many (runs, episodes).
    """
    returns = np.asarray(returns, dtype=float)
    if window < 1 or window > returns.shape[-1]:
        raise ValueError(f"window must be between 1 and the number of episodes "
                         f"({returns.shape[-1]}), got {window}")
    cumulative = np.cumsum(np.concatenate([np.zeros(returns.shape[:-1] + (1,)), returns],
                                          axis=-1), axis=-1)
    return (cumulative[..., window:] - cumulative[..., :-window]) / window

