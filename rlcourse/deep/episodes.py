"""Episodes for the Monte Carlo policy-gradient methods: the record of one episode and
playing several side by side.

    Episode                          one episode's observations, actions and rewards
    run_episodes(envs, act, seeds)   one episode in each environment, side by side

`rlcourse.deep.reinforce.REINFORCE` collects its batches with `run_episodes`; a learner fed
from outside (the two teams of `rlcourse_machinery.train.reinforce_soccer`) builds `Episode`s itself.
(The tabular units' `rlcourse.tabular.Episode` is another record: integer states S_0..S_T
and whether S_T is terminal, what prediction needs to bootstrap.)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np


@dataclass
class Episode:
    """One episode's observations o_0..o_{T-1}, actions a_0..a_{T-1} and rewards r_1..r_T;
    from `run_episodes` also whether it ended in a terminal state (not at a time limit)
    and the ``info`` of its last step."""

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminated: bool = False
    info: dict = field(default_factory=dict)

    @property
    def total_return(self) -> float:
        return float(np.sum(self.rewards))

    @property
    def running_return(self) -> float:
        """r_1 + r_2 + ... + r_T added in order, as a loop that adds each reward does
        (`total_return`'s pairwise sum can differ from it in the last digit)."""
        return float(np.add.accumulate(self.rewards)[-1]) if len(self.rewards) else 0.0

    def __len__(self):
        return len(self.actions)


def run_episodes(envs, act: Callable[[np.ndarray], np.ndarray],
                 seeds: Sequence[int] | None = None) -> list[Episode]:
    """Play one episode in each of `envs` (a list), side by side, with `act`.

    ``act(observations) -> actions`` acts on the stacked observations of the environments
    still running, so the policy is called once per time step for all of them (discrete
    actions: each is passed to ``step`` as a Python int). With `seeds`, environment i is
    reset with ``seeds[i]`` and its action space seeded with it; otherwise each continues
    its own random stream. Rewards are kept as float64.
    """
    observations = []
    for i, env in enumerate(envs):
        seed = None if seeds is None else int(seeds[i])
        if seed is not None:
            env.action_space.seed(seed)
        observations.append(env.reset(seed=seed)[0])
    traces = [([], [], []) for _ in envs]
    ends = [(False, {}) for _ in envs]
    active = list(range(len(envs)))
    while active:
        actions = np.asarray(act(np.stack([observations[i] for i in active])))
        still = []
        for i, action in zip(active, actions):
            obs, reward, term, trunc, info = envs[i].step(action.item())
            traces[i][0].append(observations[i])
            traces[i][1].append(action)
            traces[i][2].append(reward)
            observations[i] = obs
            if term or trunc:
                ends[i] = (bool(term), info)
            else:
                still.append(i)
        active = still
    return [Episode(np.array(o), np.array(a), np.array(r, dtype=np.float64), term, info)
            for (o, a, r), (term, info) in zip(traces, ends)]


__all__ = ["Episode", "run_episodes"]
