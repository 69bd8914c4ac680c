"""A Gymnasium toy-text environment stepped from its own transition table, the vectorised
evaluation of a fixed policy on it (thousands of episodes at once), and FrozenLake's two
standard maps with the best success any policy can reach on them."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rlcourse.tabular.episodes import Episode, discrete_spaces, run_episode

__all__ = ["ToyTextModel", "Evaluation", "evaluate", "evaluate_with_env", "greedy_path",
           "FROZENLAKE_MAPS", "make_frozenlake", "best_success_within_limit",
           "stationary_success"]


class ToyTextModel:
    """A Gymnasium toy-text environment stepped from its own transition table.

    ``ToyTextModel(gymnasium.make("FrozenLake-v1"))`` (or an id with keyword arguments,
    ``ToyTextModel("FrozenLake-v1", map_name="8x8")``) reads ``env.unwrapped.P``, the
    start distribution and the time limit, and offers the environment's ``reset``/``step``
    without wrappers: the same random draws in the same order as the environment, so for
    the same seed and actions the trajectories are identical, at a fraction of the cost per
    step. `evaluate` uses its arrays to run many
    episodes at once.

    Arrays, with K the largest number of outcomes of any (state, action):
    ``probabilities``, ``next_states``, ``rewards``, ``terminals`` of shape (S, A, K), in the
    order of ``P[s][a]`` (padded with probability 0), and ``initial`` (S,).
    """

    def __init__(self, env, **kwargs):
        import gymnasium

        if isinstance(env, str):
            env = gymnasium.make(env, **kwargs)
        elif kwargs:
            raise TypeError("keyword arguments are for gymnasium.make: pass an id with them")
        base = env.unwrapped
        if not hasattr(base, "P") or not hasattr(base, "initial_state_distrib"):
            raise TypeError(f"{type(base).__name__} has no transition table P and "
                            "initial_state_distrib: ToyTextModel needs a toy-text environment "
                            "(FrozenLake, CliffWalking, Taxi, or one built like them)")
        if getattr(base, "fickle_passenger", False):
            raise ValueError("Taxi with fickle_passenger=True changes the destination outside "
                             "its table P: ToyTextModel cannot reproduce it")
        self.observation_space, self.action_space = env.observation_space, env.action_space
        self.n_states, self.n_actions = discrete_spaces(env)
        spec = getattr(env, "spec", None)
        self.max_episode_steps = spec.max_episode_steps if spec is not None else None
        self.name = spec.id if spec is not None else type(base).__name__
        K = max(len(base.P[s][a]) for s in range(self.n_states) for a in range(self.n_actions))
        shape = (self.n_states, self.n_actions, K)
        self.probabilities = np.zeros(shape)
        self.next_states = np.zeros(shape, dtype=int)
        self.rewards = np.zeros(shape)
        self.terminals = np.zeros(shape, dtype=bool)
        for s in range(self.n_states):
            for a in range(self.n_actions):
                for k, (p, s2, r, done) in enumerate(base.P[s][a]):
                    self.probabilities[s, a, k] = p
                    self.next_states[s, a, k] = s2
                    self.rewards[s, a, k] = r
                    self.terminals[s, a, k] = done
        self.cumulative = np.cumsum(self.probabilities, axis=2)
        self.initial = np.asarray(base.initial_state_distrib, dtype=float)
        self._initial_cumulative = np.cumsum(self.initial)
        self._outcomes = [[list(zip(self.cumulative[s, a].tolist(),
                                    self.next_states[s, a].tolist(),
                                    self.rewards[s, a].tolist(),
                                    self.terminals[s, a].tolist(),
                                    self.probabilities[s, a].tolist()))
                           for a in range(self.n_actions)] for s in range(self.n_states)]
        self.np_random = np.random.default_rng()
        self.state, self.elapsed = None, 0

    def __repr__(self):
        return (f"ToyTextModel({self.name}: {self.n_states} states, {self.n_actions} actions, "
                f"time limit {self.max_episode_steps})")

    @property
    def goal_reward(self) -> float:
        """The largest reward of any transition: reaching it on termination is a success."""
        return float(self.rewards[self.probabilities > 0].max())

    def reset(self, *, seed: int | None = None, options=None):
        """Start an episode: as the toy-text ``reset`` (same draws for the same seed)."""
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        self.state = int(np.argmax(self._initial_cumulative > self.np_random.random()))
        self.elapsed = 0
        return self.state, {"prob": 1}

    def step(self, action):
        """One step: as the toy-text ``step`` plus the ``TimeLimit`` wrapper's truncation."""
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        u = self.np_random.random()
        outcomes = self._outcomes[self.state][action]
        chosen = outcomes[0]
        for outcome in outcomes:  # the first outcome whose cumulative probability exceeds u
            if outcome[0] > u:
                chosen = outcome
                break
        _, self.state, reward, terminated, p = chosen
        self.elapsed += 1
        truncated = self.max_episode_steps is not None and self.elapsed >= self.max_episode_steps
        return self.state, reward, terminated, truncated, {"prob": p}


@dataclass
class Evaluation:
    """The outcome of `evaluate`: statistics over ``n_episodes`` seeded episodes."""

    mean_return: float
    std_error: float        # of the mean return
    success_rate: float     # fraction that terminated with the largest reward (the goal)
    mean_length: float
    n_episodes: int
    returns: np.ndarray = field(repr=False)


def _as_model(env):
    return env if isinstance(env, ToyTextModel) else ToyTextModel(env)


def evaluate(env, policy, n_episodes: int = 10_000, seed: int = 0, gamma: float = 1.0,
             max_steps: int | None = None) -> Evaluation:
    """Run `n_episodes` episodes of a fixed policy at once and summarise them.

    `env` is a toy-text environment or a `ToyTextModel`; `policy` an array of actions per
    state (the greedy policy of a table) or of probabilities (states x actions). Episodes
    end on termination or at the environment's time limit (`max_steps` overrides it; with
    neither, 10,000 steps). Returns are discounted by `gamma` (1: the plain sum). A success
    is an episode that terminates with the environment's largest reward: FrozenLake's goal,
    Taxi's drop-off, CliffWalking's goal. Deterministic for a given `seed`.
    """
    model = _as_model(env)
    policy = np.asarray(policy)
    if policy.shape not in [(model.n_states,), (model.n_states, model.n_actions)]:
        raise ValueError(f"the policy has shape {policy.shape}; for {model.name} it must be "
                         f"({model.n_states},) actions or ({model.n_states}, "
                         f"{model.n_actions}) probabilities")
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be at least 1, got {n_episodes}")
    limit = max_steps or model.max_episode_steps or 10_000
    rng = np.random.default_rng(seed)
    N = int(n_episodes)
    state = np.argmax(model._initial_cumulative[None, :] > rng.random(N)[:, None], axis=1)
    returns, lengths = np.zeros(N), np.zeros(N, dtype=int)
    success, active = np.zeros(N, dtype=bool), np.ones(N, dtype=bool)
    discount = np.ones(N)
    goal = model.goal_reward
    if policy.ndim == 2:
        policy_cumulative = np.cumsum(policy, axis=1)
    for _ in range(limit):
        index = np.flatnonzero(active)
        if len(index) == 0:
            break
        s = state[index]
        if policy.ndim == 1:
            a = policy[s]
        else:
            a = np.argmax(policy_cumulative[s] > rng.random(len(index))[:, None], axis=1)
        k = np.argmax(model.cumulative[s, a] > rng.random(len(index))[:, None], axis=1)
        reward = model.rewards[s, a, k]
        done = model.terminals[s, a, k]
        returns[index] += discount[index] * reward
        discount[index] *= gamma
        lengths[index] += 1
        state[index] = model.next_states[s, a, k]
        success[index[done & (reward == goal)]] = True
        active[index[done]] = False
    return Evaluation(float(returns.mean()), float(returns.std(ddof=1) / np.sqrt(N))
                      if N > 1 else 0.0, float(success.mean()), float(lengths.mean()), N,
                      returns)


def evaluate_with_env(env, policy, n_episodes: int = 1000, seed: int = 0) -> Evaluation:
    """`evaluate`'s statistics measured the slow way, one ``env.step`` at a time.

    The reference `evaluate` is checked against: any Gymnasium environment with discrete
    spaces; success means terminating with the largest reward seen in these episodes.
    """
    rng = np.random.default_rng(seed)
    episodes = [run_episode(env, policy, rng, seed=seed if i == 0 else None)
                for i in range(n_episodes)]
    returns = np.array([e.total_reward for e in episodes])
    goal = max(max(e.rewards) for e in episodes if len(e))
    success = np.array([e.terminated and len(e) > 0 and e.rewards[-1] == goal
                        for e in episodes])
    return Evaluation(float(returns.mean()), float(returns.std(ddof=1) / np.sqrt(n_episodes))
                      if n_episodes > 1 else 0.0, float(success.mean()),
                      float(np.mean([len(e) for e in episodes])), n_episodes, returns)


def greedy_path(env, policy, max_steps: int = 1000) -> Episode:
    """The path of a deterministic policy in a deterministic environment, from its start.

    Follows the most likely outcome of each step (for a deterministic environment, the only
    one) until termination or `max_steps`. Used to draw the greedy paths on a map.
    """
    model = _as_model(env)
    policy = np.asarray(policy)
    state = int(np.argmax(model.initial))
    states, rewards, actions = [state], [], []
    for _ in range(max_steps):
        action = int(policy[state])
        k = int(np.argmax(model.probabilities[state, action]))
        reward = float(model.rewards[state, action, k])
        terminated = bool(model.terminals[state, action, k])
        state = int(model.next_states[state, action, k])
        states.append(state); rewards.append(reward); actions.append(action)
        if terminated:
            return Episode(states, rewards, actions, True)
    return Episode(states, rewards, actions, False)


# --- FrozenLake's standard maps, and how well any policy can do on them ------------------------

#: map size -> (Gymnasium id, its time limit in steps). ``FrozenLake8x8-v1`` has 200 steps;
#: ``gymnasium.make("FrozenLake-v1", map_name="8x8")`` keeps the 4x4 id's 100.
FROZENLAKE_MAPS = {"4x4": ("FrozenLake-v1", 100), "8x8": ("FrozenLake8x8-v1", 200)}


def make_frozenlake(size: str, **kwargs):
    """``gymnasium.make`` of the standard slippery lake of `size` ("4x4" or "8x8")."""
    import gymnasium

    if size not in FROZENLAKE_MAPS:
        raise ValueError(f"size must be one of {sorted(FROZENLAKE_MAPS)}, got {size!r}")
    return gymnasium.make(FROZENLAKE_MAPS[size][0], **kwargs)


def best_success_within_limit(env) -> float:
    """The best probability of reaching the goal before the time limit, over all policies.

    Finite-horizon value iteration (`rlcourse.dp.finite_horizon_value_iteration`) on the
    environment's own table ``env.unwrapped.P``, with the horizon of its time limit: with a
    reward of 1 for the goal and 0 otherwise, V[0, s] is the largest probability of reaching
    the goal from s within the limit. The optimal policy may depend on the time left.
    """
    from rlcourse import dp, mdp

    horizon = env.spec.max_episode_steps
    if horizon is None:
        raise ValueError(f"{env.spec.id} has no time limit: use rlcourse.dp.value_iteration")
    result = dp.finite_horizon_value_iteration(mdp.from_gymnasium(env), horizon)
    return float(result.V[0] @ env.unwrapped.initial_state_distrib)


def stationary_success(env, gamma: float, n_episodes: int = 10_000, seed: int = 1) -> float:
    """Success rate within the time limit of value iteration's policy for discount `gamma`.

    The policy a perfect tabular learner with this `gamma` converges to (the same action in a
    state whatever the time), measured on `n_episodes` seeded episodes with `evaluate`.
    """
    from rlcourse import dp, mdp

    best = dp.value_iteration(mdp.from_gymnasium(env), gamma, theta=1e-12, keep_history=False)
    return evaluate(env, best.policy, n_episodes, seed=seed).success_rate
