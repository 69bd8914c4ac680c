"""Hindsight Experience Replay (Andrychowicz et al. 2017): relabelling and the replay buffer.

A goal-conditioned transition ``(s, g, a, s')`` that missed its goal `g` is still a success
for the goal it did reach. HER stores whole episodes and, when it replays a transition,
replaces its goal with probability ``1 - 1 / (1 + replay_k)`` (k = 4: 0.8) by the goal
achieved at a random *later* step of the same episode (the 'future' strategy), then
recomputes the reward with the environment's reward function, for the whole batch at once.

* `her_future_indices`, `relabel_future`: 'future' relabelling of one stored episode;
* `HERBuffer`: whole episodes in preallocated arrays; `HERBuffer.sample` draws relabelled
  minibatches, with the 'future' strategy or 'futureactual' (Pitis et al. 2019, spitis/mrl).

The agent that learns from these batches is DDPG+HER, `rlcourse.deep.ddpg`.
"""

import numpy as np

from rlcourse.fetchslide import ACTION_SIZE, EPISODE_STEPS, GOAL_SIZE, OBS_SIZE, sparse_reward


def her_future_indices(t, horizon, rng):
    """For steps `t` (array) of an episode of `horizon` steps, a random later index in
    ``t + 1 .. horizon`` of the achieved-goal array (which has ``horizon + 1`` entries)."""
    t = np.asarray(t)
    return t + 1 + (rng.random(t.shape) * (horizon - t)).astype(np.int64)


def relabel_future(achieved_goals, desired_goals, t, rng, replay_k=4, reward_fn=sparse_reward):
    """HER 'future' relabelling of transitions at steps `t` of ONE stored episode.

    `achieved_goals` has shape (T + 1, 3) (after reset and after each step), `desired_goals`
    (T, 3). Each transition keeps its goal with probability ``1 / (1 + replay_k)``; otherwise
    its goal becomes the achieved goal at a uniformly random later index ``t + 1 .. T``.
    Returns ``(goals, rewards)``, the reward of reaching ``achieved_goals[t + 1]`` for the goal.
    """
    achieved_goals, desired_goals = np.asarray(achieved_goals), np.asarray(desired_goals)
    t = np.asarray(t, dtype=np.int64)
    horizon = len(desired_goals)
    goals = desired_goals[t].copy()
    relabel = rng.random(t.shape) < 1.0 - 1.0 / (1.0 + replay_k)
    future = her_future_indices(t, horizon, rng)
    goals[relabel] = achieved_goals[future[relabel]]
    return goals, reward_fn(achieved_goals[t + 1], goals).astype(np.float32)


RELABEL_STRATEGIES = ("future", "futureactual")


class HERBuffer:
    """Whole episodes in preallocated arrays; `sample` draws relabelled transitions.

    Relabelling (`relabel`): ``"future"`` (Andrychowicz et al. 2017) keeps a transition's
    goal with probability ``1 / (1 + replay_k)`` and otherwise replaces it by the goal
    achieved at a random later step of the same episode. ``"futureactual"`` (Pitis et al.
    2019, "Maximum entropy gain exploration", spitis/mrl) replaces a further
    `actual_fraction` of the goals by the *desired* goals of randomly chosen stored episodes:
    with ``replay_k = 4`` and 0.4, 20% own goals, 40% future achieved goals, 40% borrowed
    desired goals (mrl's ``futureactual_2_2``). In FetchSlide the desired goal is drawn
    independently of the puck's start, so borrowed goals follow the test distribution. Until
    the buffer holds `future_warmup` steps, ``"futureactual"`` relabels as ``"future"``.

    Per episode: ``obs`` (T + 1, 25), ``ag`` (T + 1, 3), ``g`` (T, 3), ``actions`` (T, 4).
    When full, the oldest episode is overwritten: the episode stored ``stored``-th (counting
    from 0) lies in row ``stored % capacity``.
    """

    ARRAYS = ("obs", "ag", "g", "actions")

    def __init__(self, capacity, horizon=EPISODE_STEPS, replay_k=4, reward_fn=sparse_reward,
                 relabel="future", actual_fraction=0.4, future_warmup=25_000):
        if relabel not in RELABEL_STRATEGIES:
            raise ValueError(f"relabel={relabel!r}: choose one of {', '.join(RELABEL_STRATEGIES)}")
        own = 1.0 / (1.0 + replay_k)
        if relabel == "futureactual" and not 0.0 <= actual_fraction <= 1.0 - own:
            raise ValueError(f"actual_fraction={actual_fraction} must lie in [0, {1.0 - own:g}]"
                             f" (replay_k={replay_k} keeps {own:g} of the goals)")
        self.capacity, self.horizon, self.replay_k = int(capacity), int(horizon), int(replay_k)
        self.reward_fn = reward_fn
        self.relabel, self.actual_fraction = relabel, float(actual_fraction)
        self.future_warmup = int(future_warmup)
        T = self.horizon
        self.obs = np.zeros((self.capacity, T + 1, OBS_SIZE), np.float32)
        self.ag = np.zeros((self.capacity, T + 1, GOAL_SIZE), np.float32)
        self.g = np.zeros((self.capacity, T, GOAL_SIZE), np.float32)
        self.actions = np.zeros((self.capacity, T, ACTION_SIZE), np.float32)
        self.size = 0
        self.next = 0
        self.stored = 0             # episodes stored so far, overwritten ones included

    def __len__(self):
        return self.size

    def store(self, episode):
        """Store one episode: a dict with ``obs``, ``ag``, ``g``, ``actions`` arrays."""
        i = self.next
        self.obs[i], self.ag[i] = episode["obs"], episode["ag"]
        self.g[i], self.actions[i] = episode["g"], episode["actions"]
        self.next = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        self.stored += 1

    def sample(self, batch_size, rng):
        """A batch of `batch_size` transitions drawn uniformly, relabelled by the buffer's
        strategy (`relabel`), with rewards recomputed: all in numpy at once."""
        if self.size == 0:
            raise ValueError("the replay buffer is empty: store an episode first")
        ep = rng.integers(0, self.size, batch_size)
        t = rng.integers(0, self.horizon, batch_size)
        goals = self.g[ep, t].copy()
        u = rng.random(batch_size)
        relabel = u < 1.0 - 1.0 / (1.0 + self.replay_k)
        future = her_future_indices(t, self.horizon, rng)
        if self.relabel == "futureactual" and self.size * self.horizon >= self.future_warmup:
            # the last `actual_fraction` of the relabelled ones: another episode's desired goal
            actual = u < self.actual_fraction
            other_ep = rng.integers(0, self.size, batch_size)
            other_t = rng.integers(0, self.horizon, batch_size)
            goals[relabel & ~actual] = self.ag[ep[relabel & ~actual], future[relabel & ~actual]]
            goals[actual] = self.g[other_ep[actual], other_t[actual]]
        else:
            goals[relabel] = self.ag[ep[relabel], future[relabel]]
        next_ag = self.ag[ep, t + 1]
        return {"obs": self.obs[ep, t], "next_obs": self.obs[ep, t + 1], "g": goals,
                "actions": self.actions[ep, t],
                "rewards": self.reward_fn(next_ag, goals).astype(np.float32)}

    def state_dict(self):
        n = self.size
        return {"capacity": self.capacity, "horizon": self.horizon, "replay_k": self.replay_k,
                "size": n, "next": self.next, "stored": self.stored, "obs": self.obs[:n].copy(),
                "ag": self.ag[:n].copy(), "g": self.g[:n].copy(),
                "actions": self.actions[:n].copy()}

    def load_state_dict(self, state):
        if int(state["horizon"]) != self.horizon or int(state["capacity"]) != self.capacity:
            raise ValueError(f"replay buffer of capacity {state['capacity']} x "
                             f"{state['horizon']} steps does not match {self.capacity} x "
                             f"{self.horizon}")
        n = int(state["size"])
        self.size, self.next = n, int(state["next"])
        # files from before the count was kept: a count that puts the rows where they are
        self.stored = int(state.get("stored", n + (self.next if n == self.capacity else 0)))
        self.obs[:n], self.ag[:n] = state["obs"], state["ag"]
        self.g[:n], self.actions[:n] = state["g"], state["actions"]
