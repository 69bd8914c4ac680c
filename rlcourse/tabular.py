"""Tabular prediction and control: Sutton & Barto (S&B), 2nd edition, chapters 5 and 6.

Every method here learns a table: V[s] (prediction) or Q[s, a] (control). Each function
cites the box of pseudo-code it follows and states its update. The conventions:

* **Terminal states do not bootstrap.** When a transition *terminates* the episode (the
  5-tuple's ``terminated``), the target is the reward alone: the value of a terminal state is
  0 by definition, whatever the table holds in its row. When an episode is only *truncated*
  (a time limit), the last state is not terminal and the target bootstraps as usual.
* **Ties are broken at random** (`greedy_action`), so that a zero-initialised table does not
  always pick action 0.
* **Same seed, same result, exactly.** Each learner draws from one
  ``numpy.random.default_rng(seed)`` and resets the environment with ``seed`` once, on its
  first episode.

Control functions accept any environment with Gymnasium's ``reset``/``step`` and discrete
spaces: a ``gymnasium.make`` environment, or a `ToyTextModel`, which steps a toy-text
environment's own transition table ``env.unwrapped.P`` without wrappers (same trajectories
for the same seed, about three times faster). `evaluate` runs thousands of episodes of a
fixed policy at once on that table.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

__all__ = [
    "constant_schedule", "linear_schedule", "exponential_schedule", "harmonic_schedule",
    "greedy_action", "epsilon_greedy", "epsilon_greedy_probabilities", "greedy_policy",
    "td0_update", "q_learning_update", "sarsa_update", "expected_sarsa_update",
    "Episode", "run_episode", "mc_errors", "td_errors", "mc_prediction", "td0_prediction",
    "certainty_equivalence", "batch_mc_prediction", "batch_td0_prediction",
    "importance_sampling_ratio", "off_policy_mc_prediction",
    "ControlResult", "q_learning", "sarsa", "expected_sarsa", "mc_control",
    "ToyTextModel", "Evaluation", "evaluate", "evaluate_with_env", "greedy_path",
    "learning_curve", "run_many",
]


# --- schedules --------------------------------------------------------------------------------

def constant_schedule(value: float) -> Callable[[int], float]:
    """A schedule that returns `value` for every episode."""
    value = float(value)
    return lambda episode: value


def linear_schedule(start: float, end: float, n_episodes: int) -> Callable[[int], float]:
    """From `start` at episode 0 down (or up) to `end` at episode `n_episodes`, then `end`."""
    if n_episodes <= 0:
        raise ValueError(f"linear_schedule needs n_episodes > 0, got {n_episodes}")

    def schedule(episode):
        fraction = min(episode / n_episodes, 1.0)
        return start + fraction * (end - start)

    return schedule


def exponential_schedule(start: float, end: float, decay: float) -> Callable[[int], float]:
    """``max(end, start * decay**episode)``: geometric decay towards a floor."""
    if not 0 < decay <= 1:
        raise ValueError(f"exponential_schedule needs 0 < decay <= 1, got {decay}")
    return lambda episode: max(end, start * decay ** episode)


def harmonic_schedule(scale: float, start: float = 1.0) -> Callable[[int], float]:
    """``start * scale / (scale + episode)``: decays like 1/episode, never reaching 0.

    A GLIE schedule (greedy in the limit with infinite exploration, S&B section 5.4): every
    action keeps being tried, ever more rarely, which on-policy methods such as SARSA need
    for their values to converge to the optimal ones (Singh et al., 2000). `scale` is the
    episode at which epsilon has halved.
    """
    if scale <= 0:
        raise ValueError(f"harmonic_schedule needs scale > 0, got {scale}")
    return lambda episode: start * scale / (scale + episode)


def _schedule(value, name) -> Callable[[int], float]:
    """A float becomes a constant schedule; a callable of the episode index is kept."""
    if callable(value):
        return value
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number or a function of the episode index, "
                        f"got {value!r}") from None
    return constant_schedule(value)


# --- acting ---------------------------------------------------------------------------------------

def greedy_action(q_values, rng: np.random.Generator) -> int:
    """``argmax_a Q(s, a)`` with ties broken uniformly at random (S&B section 2.2).

    `np.argmax` alone returns the first maximum, so a zero-initialised table would always
    choose action 0; drawing among the tied actions avoids that bias.
    """
    values = np.asarray(q_values, dtype=float).tolist()  # plain floats: fast for short rows
    best_value = max(values)
    if values.count(best_value) == 1:
        return values.index(best_value)
    best = [a for a, value in enumerate(values) if value == best_value]
    return best[int(rng.integers(len(best)))]


def epsilon_greedy(q_values, epsilon: float, rng: np.random.Generator) -> int:
    """An epsilon-greedy action (S&B section 2.2): with probability `epsilon` an action
    uniformly at random (possibly the greedy one), otherwise `greedy_action` (ties at random).
    """
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must lie in [0, 1], got {epsilon}")
    if rng.random() < epsilon:
        return int(rng.integers(len(q_values)))
    return greedy_action(q_values, rng)


def epsilon_greedy_probabilities(q_values, epsilon: float) -> np.ndarray:
    """pi(a|s) of the epsilon-greedy policy whose ties are broken at random.

    Each action has probability epsilon / |A|; the greedy actions share the remaining
    1 - epsilon equally. `expected_sarsa` averages over this distribution.
    """
    q_values = np.asarray(q_values, dtype=float)
    probabilities = np.full(len(q_values), epsilon / len(q_values))
    best = q_values == q_values.max()
    probabilities[best] += (1.0 - epsilon) / best.sum()
    return probabilities


def greedy_policy(Q, rng: np.random.Generator | None = None) -> np.ndarray:
    """The greedy policy of a table: one action per state, ``argmax_a Q[s, a]``.

    With `rng` ties are broken at random; without it the lowest-numbered tied action is
    taken, so the same table always gives the same policy.
    """
    Q = np.asarray(Q, dtype=float)
    if Q.ndim != 2:
        raise ValueError(f"Q must be a (states, actions) table, got shape {Q.shape}")
    if rng is None:
        return Q.argmax(axis=1)
    return np.array([greedy_action(row, rng) for row in Q])


# --- one-step updates -------------------------------------------------------------------------

def td0_update(V, state, reward, next_state, terminated, alpha, gamma) -> float:
    """One TD(0) step (S&B eq. 6.2, box "Tabular TD(0) for estimating v_pi", section 6.1).

        V(S) <- V(S) + alpha [R + gamma V(S') - V(S)],   with V(S') = 0 when S' is terminal.

    Updates `V` in place and returns the TD error delta = target - V(S).
    """
    target = reward if terminated else reward + gamma * V[next_state]
    delta = target - V[state]
    V[state] += alpha * delta
    return float(delta)


def q_learning_update(Q, state, action, reward, next_state, terminated, alpha, gamma) -> float:
    """One Q-learning step (S&B eq. 6.8, box "Q-learning (off-policy TD control)", 6.5).

        Q(S,A) <- Q(S,A) + alpha [R + gamma max_a Q(S',a) - Q(S,A)],
        with the target R alone when S' is terminal.

    Updates `Q` in place and returns the TD error.
    """
    target = reward if terminated else reward + gamma * max(Q[next_state].tolist())
    delta = target - Q[state, action]
    Q[state, action] += alpha * delta
    return float(delta)


def sarsa_update(Q, state, action, reward, next_state, next_action, terminated, alpha,
                 gamma) -> float:
    """One SARSA step (S&B eq. 6.7, box "Sarsa (on-policy TD control)", section 6.4).

        Q(S,A) <- Q(S,A) + alpha [R + gamma Q(S',A') - Q(S,A)],
        with the target R alone when S' is terminal (then A' is not used).

    Updates `Q` in place and returns the TD error.
    """
    target = reward if terminated else reward + gamma * Q[next_state, next_action]
    delta = target - Q[state, action]
    Q[state, action] += alpha * delta
    return float(delta)


def expected_sarsa_update(Q, state, action, reward, next_state, terminated, alpha, gamma,
                          epsilon) -> float:
    """One expected SARSA step (S&B eq. 6.9, section 6.6), for the epsilon-greedy policy.

        Q(S,A) <- Q(S,A) + alpha [R + gamma sum_a pi(a|S') Q(S',a) - Q(S,A)],
        with the target R alone when S' is terminal.

    Updates `Q` in place and returns the TD error.
    """
    if terminated:
        target = reward
    else:
        # sum_a pi(a|S') Q(S',a) for epsilon-greedy pi with random ties: every action has
        # epsilon/|A|, and the greedy ones, all worth max Q(S',.), share 1 - epsilon
        values = Q[next_state].tolist()
        expected = epsilon * sum(values) / len(values) + (1.0 - epsilon) * max(values)
        target = reward + gamma * expected
    delta = target - Q[state, action]
    Q[state, action] += alpha * delta
    return float(delta)


# --- episodes and prediction ------------------------------------------------------------------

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


def _returns(rewards, gamma):
    """G_t = R_{t+1} + gamma G_{t+1} for every t, computed backwards (G_T = 0)."""
    returns = np.zeros(len(rewards))
    G = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        G = rewards[t] + gamma * G
        returns[t] = G
    return returns


def mc_errors(episode: Episode, V, gamma: float = 1.0) -> np.ndarray:
    """The Monte-Carlo errors G_t - V(S_t), t = 0 .. T-1 (S&B Fig 6.1, left).

    Constant-alpha MC moves V(S_t) by alpha times this error (S&B eq. 6.1). A truncated
    episode's returns bootstrap from V(S_T).
    """
    V = np.asarray(V, dtype=float)
    rewards = list(episode.rewards)
    tail = 0.0 if episode.terminated else V[episode.states[-1]]
    G = _returns(rewards, gamma) + tail * gamma ** np.arange(len(rewards), 0, -1)
    return G - V[np.asarray(episode.states[:-1], dtype=int)]


def td_errors(episode: Episode, V, gamma: float = 1.0) -> np.ndarray:
    """The TD errors delta_t = R_{t+1} + gamma V(S_{t+1}) - V(S_t) of a fixed V
    (S&B eq. 6.5 and Fig 6.1, right); V of the terminal state counts as 0."""
    V = np.asarray(V, dtype=float)
    states = np.asarray(episode.states, dtype=int)
    next_values = V[states[1:]].copy()
    if episode.terminated:
        next_values[-1] = 0.0
    return np.asarray(episode.rewards, dtype=float) + gamma * next_values - V[states[:-1]]


def _initial_table(shape, initial_value, table, name):
    if table is None:
        return np.full(shape, float(initial_value))
    table = np.array(table, dtype=float)  # a copy: the caller's table is not changed
    if table.shape != tuple(shape):
        raise ValueError(f"{name} has shape {table.shape}, expected {tuple(shape)}")
    return table


def mc_prediction(episodes: Sequence[Episode], n_states: int, gamma: float = 1.0,
                  first_visit: bool = True, alpha: float | None = None,
                  initial_value: float = 0.0, V=None, history: bool = False):
    """Monte-Carlo prediction of v_pi from complete episodes.

    S&B 2nd ed., section 5.1, box "First-visit MC prediction, for estimating V = v_pi":
    for each episode, G is accumulated backwards, G <- gamma G + R_{t+1}, and at the first
    visit of S_t (every visit with ``first_visit=False``)

        alpha None:   V(S_t) <- average(Returns(S_t))        (sample average, the box)
        alpha given:  V(S_t) <- V(S_t) + alpha [G_t - V(S_t)]  (constant-alpha MC, eq. 6.1)

    Returns V (a new array), or ``(V, values)`` with ``history=True``, where ``values[k]``
    is V after k episodes (shape: episodes + 1, states). States never visited keep
    `initial_value` (or their entry of `V`).
    """
    V = _initial_table((n_states,), initial_value, V, "V")
    counts = np.zeros(n_states)
    values = [V.copy()] if history else None
    for episode in episodes:
        states = list(episode.states[:-1])
        G = _returns(list(episode.rewards), gamma)
        if not episode.terminated:  # a truncated episode: bootstrap from its last state
            G = G + V[episode.states[-1]] * gamma ** np.arange(len(states), 0, -1)
        first = {}
        for t, s in enumerate(states):
            first.setdefault(s, t)
        for t, s in enumerate(states):
            if first_visit and first[s] != t:
                continue
            counts[s] += 1
            step = 1.0 / counts[s] if alpha is None else alpha
            V[s] += step * (G[t] - V[s])
        if history:
            values.append(V.copy())
    return (V, np.array(values)) if history else V


def td0_prediction(episodes: Sequence[Episode], n_states: int, alpha: float,
                   gamma: float = 1.0, initial_value: float = 0.0, V=None,
                   history: bool = False):
    """TD(0) prediction of v_pi, replaying `episodes` step by step.

    S&B 2nd ed., section 6.1, box "Tabular TD(0) for estimating v_pi": after every step

        V(S) <- V(S) + alpha [R + gamma V(S') - V(S)],   V(S') = 0 when S' is terminal

    (`td0_update`). Returns V, or ``(V, values)`` with ``history=True`` as `mc_prediction`.
    """
    V = _initial_table((n_states,), initial_value, V, "V")
    values = [V.copy()] if history else None
    for episode in episodes:
        states, rewards, T = episode.states, episode.rewards, len(episode.rewards)
        for t in range(T):
            terminal = episode.terminated and t == T - 1
            td0_update(V, states[t], rewards[t], states[t + 1], terminal, alpha, gamma)
        if history:
            values.append(V.copy())
    return (V, np.array(values)) if history else V


# --- batch updating (S&B section 6.3) ---------------------------------------------------------

def _steps(episodes, gamma, with_returns=True):
    """Every step of `episodes` as flat arrays: S_t, R_{t+1}, S_{t+1}, whether S_{t+1} is
    terminal, and the return G_t (a truncated episode's returns stop at its last step)."""
    states, rewards, nexts, ends, returns = [], [], [], [], []
    for episode in episodes:
        T = len(episode)
        states.extend(episode.states[:-1])
        nexts.extend(episode.states[1:])
        rewards.extend(episode.rewards)
        ends.extend([False] * (T - 1) + [bool(episode.terminated)] if T else [])
        if with_returns:
            returns.extend(_returns(list(episode.rewards), gamma))
    return (np.asarray(states, dtype=int), np.asarray(rewards, dtype=float),
            np.asarray(nexts, dtype=int), np.asarray(ends, dtype=bool),
            np.asarray(returns, dtype=float))


def certainty_equivalence(episodes: Sequence[Episode], n_states: int,
                          gamma: float = 1.0) -> np.ndarray:
    """The certainty-equivalence estimate of v_pi (S&B section 6.3, Example 6.4).

    Build the maximum-likelihood model of the data, p(s'|s) = n(s -> s') / n(s) and
    r(s) = the mean reward of the steps taken from s (a step into a terminal state goes
    nowhere), and return that model's exact value, V = (I - gamma P)^-1 r. This is the
    value batch TD(0) converges to. States never left in the data get 0.
    """
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
    S, R, S2, end, _ = _steps(episodes, gamma, with_returns=False)
    counts = np.bincount(S, minlength=n_states).astype(float)
    P = np.zeros((n_states, n_states))
    np.add.at(P, (S[~end], S2[~end]), 1.0)
    r = np.bincount(S, weights=R, minlength=n_states)
    seen = counts > 0
    P[seen] /= counts[seen, None]
    r[seen] /= counts[seen]
    V = np.zeros(n_states)
    live = np.flatnonzero(seen)
    system = np.eye(live.size) - gamma * P[np.ix_(live, live)]
    try:
        V[live] = np.linalg.solve(system, r[live])
    except np.linalg.LinAlgError:
        raise ValueError("the model of these episodes has states that never reach a terminal "
                         "state, so with gamma = 1 their values are not finite: use gamma < 1 "
                         "or episodes that terminate") from None
    return V


def _batch(increments, n_states, visits, alpha, initial_value, V, theta, max_sweeps, name):
    from rlcourse.dp import ConvergenceError

    V = _initial_table((n_states,), initial_value, V, "V")
    step = np.divide(1.0, visits, out=np.zeros(n_states), where=visits > 0) \
        if alpha is None else np.full(n_states, float(alpha))
    for sweep in range(1, max_sweeps + 1):
        change = step * increments(V)
        V += change
        if np.abs(change).max(initial=0.0) < theta:
            return V, sweep
    raise ConvergenceError(f"{name} did not settle within {max_sweeps} sweeps of the batch "
                           f"(last change {np.max(np.abs(change)):.3g}): use a smaller alpha "
                           "(or alpha=None) or raise max_sweeps")


def batch_mc_prediction(episodes: Sequence[Episode], n_states: int, gamma: float = 1.0,
                        alpha: float | None = None, initial_value: float = 0.0, V=None,
                        theta: float = 1e-10, max_sweeps: int = 100_000) -> np.ndarray:
    """Batch constant-alpha Monte Carlo (S&B section 6.3, eq. 6.1 under batch updating).

    With V held fixed, the increments alpha [G_t - V(S_t)] of every visit in all `episodes`
    are summed, and V changes once, by that sum; the batch is presented again and again
    until V stops changing (by less than `theta`). ``alpha=None`` scales each state's sum
    by 1 / (its number of visits), the fastest choice; any small enough alpha converges to
    the same V: the average of the returns observed after each state (every visit).
    """
    S, _, _, _, G = _steps(episodes, gamma)
    visits = np.bincount(S, minlength=n_states).astype(float)
    return_sums = np.bincount(S, weights=G, minlength=n_states)

    def increments(V):   # sum over the visits of s of [G_t - V(s)]
        return return_sums - visits * V

    return _batch(increments, n_states, visits, alpha, initial_value, V, theta, max_sweeps,
                  "batch MC")[0]


def batch_td0_prediction(episodes: Sequence[Episode], n_states: int, gamma: float = 1.0,
                         alpha: float | None = None, initial_value: float = 0.0, V=None,
                         theta: float = 1e-10, max_sweeps: int = 100_000) -> np.ndarray:
    """Batch TD(0) (S&B section 6.3, eq. 6.2 under batch updating, Example 6.4, Fig 6.2).

    With V held fixed, the TD(0) increments alpha [R_{t+1} + gamma V(S_{t+1}) - V(S_t)] of
    every step in all `episodes` are summed (V of a terminal state is 0), and V changes once,
    by that sum; repeated until V changes by less than `theta`. ``alpha=None`` scales each
    state's sum by 1 / (its number of visits). The limit does not depend on alpha: it is the
    certainty-equivalence estimate (`certainty_equivalence`).
    """
    S, R, S2, end, _ = _steps(episodes, gamma, with_returns=False)
    visits = np.bincount(S, minlength=n_states).astype(float)
    reward_sums = np.bincount(S, weights=R, minlength=n_states)
    moves = np.zeros((n_states, n_states))       # moves[s, s']: steps s -> s' (s' not terminal)
    np.add.at(moves, (S[~end], S2[~end]), 1.0)

    def increments(V):   # sum over the steps from s of [R + gamma V(S') - V(s)]
        return reward_sums + gamma * (moves @ V) - visits * V

    return _batch(increments, n_states, visits, alpha, initial_value, V, theta, max_sweeps,
                  "batch TD(0)")[0]


# --- off-policy prediction by importance sampling (S&B section 5.5) ----------------------------

def _probability_table(policy, n_states, name):
    table = np.asarray(policy, dtype=float)
    if table.ndim != 2 or table.shape[0] != n_states:
        raise ValueError(f"{name} must be a table of action probabilities (states, actions) "
                         f"with {n_states} rows, got shape {table.shape}")
    return table


def importance_sampling_ratio(episode: Episode, target, behaviour, start: int = 0) -> float:
    """rho_{t:T-1} = prod_{k=t}^{T-1} pi(A_k|S_k) / b(A_k|S_k) (S&B eq. 5.3), t = `start`.

    `target` (pi) and `behaviour` (b) are (states, actions) probability tables; the episode
    must have been generated by b (b(A_k|S_k) > 0 for every step).
    """
    if len(episode.actions) != len(episode):
        raise ValueError("importance sampling needs the episode's actions: record them "
                         "(run_episode does)")
    ratio = 1.0
    for s, a in zip(episode.states[start:-1], episode.actions[start:]):
        if behaviour[s][a] <= 0:
            raise ValueError(f"the behaviour policy gives action {a} in state {s} probability "
                             "0, so it cannot have produced this episode")
        ratio *= target[s][a] / behaviour[s][a]
    return float(ratio)


def off_policy_mc_prediction(episodes: Sequence[Episode], n_states: int, target, behaviour,
                             gamma: float = 1.0, weighted: bool = False,
                             first_visit: bool = True, history: bool = False):
    """Off-policy Monte-Carlo prediction of v_pi from episodes of a behaviour policy b.

    S&B 2nd ed., section 5.5: with rho_{t:T-1} = prod pi(A_k|S_k) / b(A_k|S_k) (eq. 5.3),
    ordinary importance sampling (eq. 5.5) and weighted importance sampling (eq. 5.6),

        ordinary:  V(s) = sum_{t in T(s)} rho_{t:T-1} G_t / |T(s)|
        weighted:  V(s) = sum_{t in T(s)} rho_{t:T-1} G_t / sum_{t in T(s)} rho_{t:T-1}

    computed incrementally backwards through each episode as in the box of section 5.6
    ("Off-policy MC prediction", W <- W pi/b, C <- C + W, V <- V + W/C [G - V]), for V
    instead of Q. T(s) holds the first visit of s in each episode (every visit with
    ``first_visit=False``). Weighted IS with no weight yet for a state leaves it at 0.
    Coverage is checked: b(a|s) > 0 wherever pi(a|s) > 0. Returns V, or ``(V, values)``
    with ``history=True`` (``values[k]``: V after k episodes).
    """
    pi = _probability_table(target, n_states, "target")
    b = _probability_table(behaviour, n_states, "behaviour")
    if pi.shape != b.shape:
        raise ValueError(f"target and behaviour tables differ in shape: {pi.shape}, {b.shape}")
    uncovered = np.argwhere((pi > 0) & (b <= 0))
    if len(uncovered):
        s, a = uncovered[0]
        raise ValueError(f"the behaviour policy never takes action {a} in state {s}, which the "
                         "target policy takes: importance sampling needs coverage "
                         "(b(a|s) > 0 wherever pi(a|s) > 0, S&B section 5.5)")
    V, weight = np.zeros(n_states), np.zeros(n_states)   # weight: C(s), or |T(s)|
    values = [V.copy()] if history else None
    for episode in episodes:
        if len(episode.actions) != len(episode):
            raise ValueError("importance sampling needs the episodes' actions: record them "
                             "(run_episode does)")
        states, actions, rewards = episode.states, episode.actions, episode.rewards
        first = {}
        for t, s in enumerate(states[:-1]):
            first.setdefault(s, t)
        G, W = 0.0, 1.0
        for t in range(len(rewards) - 1, -1, -1):
            s, a = states[t], actions[t]
            G = gamma * G + rewards[t]
            W *= pi[s, a] / b[s, a]
            if first_visit and first[s] != t:
                continue
            if weighted:
                if W > 0:
                    weight[s] += W
                    V[s] += W / weight[s] * (G - V[s])
            else:
                weight[s] += 1
                V[s] += (W * G - V[s]) / weight[s]
        if history:
            values.append(V.copy())
    return (V, np.array(values)) if history else V


# --- control ----------------------------------------------------------------------------------

@dataclass
class ControlResult:
    """What a control run learned and how its episodes went (behaviour policy, online)."""

    Q: np.ndarray
    returns: np.ndarray = field(repr=False)      # undiscounted return of each episode
    lengths: np.ndarray = field(repr=False)      # steps in each episode
    terminated: np.ndarray = field(repr=False)   # True where the episode ended in a terminal state

    @property
    def policy(self) -> np.ndarray:
        """The greedy policy of Q (lowest action among ties)."""
        return greedy_policy(self.Q)


def _spaces(env):
    try:
        n_states, n_actions = int(env.observation_space.n), int(env.action_space.n)
    except AttributeError:
        raise TypeError("tabular methods need discrete observation and action spaces "
                        f"(gymnasium.spaces.Discrete); got {env.observation_space} and "
                        f"{env.action_space}") from None
    return n_states, n_actions


def _check_control_arguments(n_episodes, gamma):
    if int(n_episodes) != n_episodes or n_episodes < 0:
        raise ValueError(f"n_episodes must be a non-negative integer, got {n_episodes}")
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must lie in [0, 1], got {gamma}")


def _control(env, n_episodes, alpha, gamma, epsilon, seed, Q, initial_value, max_steps,
             callback, method):
    _check_control_arguments(n_episodes, gamma)
    n_states, n_actions = _spaces(env)
    Q = _initial_table((n_states, n_actions), initial_value, Q, "Q")
    alpha_of, epsilon_of = _schedule(alpha, "alpha"), _schedule(epsilon, "epsilon")
    rng = np.random.default_rng(seed)
    returns, lengths = np.zeros(n_episodes), np.zeros(n_episodes, dtype=int)
    ended = np.zeros(n_episodes, dtype=bool)
    for episode in range(n_episodes):
        a, eps = alpha_of(episode), epsilon_of(episode)
        state, _ = env.reset(seed=seed if episode == 0 else None)
        total, steps, terminated = method(env, Q, state, a, gamma, eps, rng, max_steps)
        returns[episode], lengths[episode], ended[episode] = total, steps, terminated
        if callback is not None:
            callback(episode, Q)
    return ControlResult(Q, returns, lengths, ended)


def _q_learning_episode(env, Q, state, alpha, gamma, epsilon, rng, max_steps):
    total, steps = 0.0, 0
    while True:
        action = epsilon_greedy(Q[state], epsilon, rng)
        next_state, reward, terminated, truncated, _ = env.step(action)
        q_learning_update(Q, state, action, reward, next_state, terminated, alpha, gamma)
        total += reward; steps += 1
        state = next_state
        if terminated or truncated or steps == max_steps:
            return total, steps, terminated


def _sarsa_episode(env, Q, state, alpha, gamma, epsilon, rng, max_steps):
    total, steps = 0.0, 0
    action = epsilon_greedy(Q[state], epsilon, rng)
    while True:
        next_state, reward, terminated, truncated, _ = env.step(action)
        next_action = None if terminated else epsilon_greedy(Q[next_state], epsilon, rng)
        sarsa_update(Q, state, action, reward, next_state, next_action, terminated, alpha, gamma)
        total += reward; steps += 1
        state, action = next_state, next_action
        if terminated or truncated or steps == max_steps:
            return total, steps, terminated


def _expected_sarsa_episode(env, Q, state, alpha, gamma, epsilon, rng, max_steps):
    total, steps = 0.0, 0
    while True:
        action = epsilon_greedy(Q[state], epsilon, rng)
        next_state, reward, terminated, truncated, _ = env.step(action)
        expected_sarsa_update(Q, state, action, reward, next_state, terminated, alpha, gamma,
                              epsilon)
        total += reward; steps += 1
        state = next_state
        if terminated or truncated or steps == max_steps:
            return total, steps, terminated


def q_learning(env, n_episodes: int, alpha=0.1, gamma: float = 1.0, epsilon=0.1,
               seed: int = 0, Q=None, initial_value: float = 0.0,
               max_steps: int | None = None, callback=None) -> ControlResult:
    """Q-learning, off-policy TD control.

    S&B 2nd ed., section 6.5, box "Q-learning (off-policy TD control) for estimating
    pi = pi_*": in every episode, from S, choose A epsilon-greedily from Q, take it, observe
    R, S' and update

        Q(S,A) <- Q(S,A) + alpha [R + gamma max_a Q(S',a) - Q(S,A)]

    (`q_learning_update`; no bootstrap from a terminal S'), until S is terminal (or the
    episode is truncated, or `max_steps` steps have been taken).

    `alpha` and `epsilon` are numbers or schedules (functions of the episode index, e.g.
    `linear_schedule`). `Q` (copied) or `initial_value` gives the initial table.
    `callback(episode, Q)` is called after each episode. Returns a `ControlResult`.
    """
    return _control(env, n_episodes, alpha, gamma, epsilon, seed, Q, initial_value, max_steps,
                    callback, _q_learning_episode)


def sarsa(env, n_episodes: int, alpha=0.1, gamma: float = 1.0, epsilon=0.1, seed: int = 0,
          Q=None, initial_value: float = 0.0, max_steps: int | None = None,
          callback=None) -> ControlResult:
    """SARSA, on-policy TD control.

    S&B 2nd ed., section 6.4, box "Sarsa (on-policy TD control) for estimating Q = q_*":
    choose A from S epsilon-greedily; then repeatedly take A, observe R, S', choose A' from
    S' epsilon-greedily and update

        Q(S,A) <- Q(S,A) + alpha [R + gamma Q(S',A') - Q(S,A)]

    (`sarsa_update`; the target is R alone when S' is terminal), S <- S', A <- A'.
    Arguments and result as `q_learning`.
    """
    return _control(env, n_episodes, alpha, gamma, epsilon, seed, Q, initial_value, max_steps,
                    callback, _sarsa_episode)


def expected_sarsa(env, n_episodes: int, alpha=0.1, gamma: float = 1.0, epsilon=0.1,
                   seed: int = 0, Q=None, initial_value: float = 0.0,
                   max_steps: int | None = None, callback=None) -> ControlResult:
    """Expected SARSA (S&B 2nd ed., section 6.6, eq. 6.9), with an epsilon-greedy policy.

    As Q-learning, but the target averages over the epsilon-greedy policy's next action
    instead of taking the max:

        Q(S,A) <- Q(S,A) + alpha [R + gamma sum_a pi(a|S') Q(S',a) - Q(S,A)]

    (`expected_sarsa_update`). Arguments and result as `q_learning`.
    """
    return _control(env, n_episodes, alpha, gamma, epsilon, seed, Q, initial_value, max_steps,
                    callback, _expected_sarsa_episode)


def mc_control(env, n_episodes: int, epsilon=0.1, gamma: float = 1.0, seed: int = 0,
               first_visit: bool = True, Q=None, initial_value: float = 0.0,
               max_steps: int | None = None, callback=None) -> ControlResult:
    """On-policy Monte-Carlo control for epsilon-soft policies.

    S&B 2nd ed., section 5.4, box "On-policy first-visit MC control (for epsilon-soft
    policies), estimates pi = pi_*": generate an episode with the epsilon-greedy policy of Q;
    then, with G <- 0 and t = T-1, ..., 0: G <- gamma G + R_{t+1} and, unless (S_t, A_t)
    occurs earlier in the episode (every occurrence with ``first_visit=False``),

        N(S_t, A_t) <- N(S_t, A_t) + 1,   Q(S_t, A_t) <- Q(S_t, A_t) + [G - Q(S_t, A_t)] / N

    (the average of Returns(S_t, A_t), kept incrementally). The next episode acts
    epsilon-greedily on the new Q. `epsilon` is a number or a schedule of the episode index
    (a GLIE schedule such as `harmonic_schedule` makes the policy greedy in the limit). A
    truncated episode's returns stop at its last step (MC does not bootstrap). Arguments and
    result otherwise as `q_learning`.
    """
    _check_control_arguments(n_episodes, gamma)
    n_states, n_actions = _spaces(env)
    Q = _initial_table((n_states, n_actions), initial_value, Q, "Q")
    counts = np.zeros((n_states, n_actions))
    epsilon_of = _schedule(epsilon, "epsilon")
    rng = np.random.default_rng(seed)
    returns, lengths = np.zeros(n_episodes), np.zeros(n_episodes, dtype=int)
    ended = np.zeros(n_episodes, dtype=bool)
    for episode in range(n_episodes):
        eps = epsilon_of(episode)
        trajectory = run_episode(env, lambda s, r: epsilon_greedy(Q[s], eps, r), rng,
                                 seed=seed if episode == 0 else None, max_steps=max_steps)
        pairs = list(zip(trajectory.states[:-1], trajectory.actions))
        first = {}
        for t, pair in enumerate(pairs):
            first.setdefault(pair, t)
        G = 0.0
        for t in range(len(pairs) - 1, -1, -1):
            G = gamma * G + trajectory.rewards[t]
            if first_visit and first[pairs[t]] != t:
                continue
            s, a = pairs[t]
            counts[s, a] += 1
            Q[s, a] += (G - Q[s, a]) / counts[s, a]
        returns[episode], lengths[episode] = trajectory.total_reward, len(trajectory)
        ended[episode] = trajectory.terminated
        if callback is not None:
            callback(episode, Q)
    return ControlResult(Q, returns, lengths, ended)


# --- the toy-text model: fast stepping and vectorised evaluation --------------------------------

class ToyTextModel:
    """A Gymnasium toy-text environment stepped from its own transition table.

    ``ToyTextModel(gymnasium.make("FrozenLake-v1"))`` (or an id with keyword arguments,
    ``ToyTextModel("FrozenLake-v1", map_name="8x8")``) reads ``env.unwrapped.P``, the
    start distribution and the time limit, and offers the environment's ``reset``/``step``
    without wrappers: the same random draws in the same order as the environment, so for
    the same seed and actions the trajectories are identical (tests/test_tabular.py checks
    this), at a fraction of the cost per step. `evaluate` uses its arrays to run many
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
        self.n_states, self.n_actions = _spaces(env)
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


# --- learning curves --------------------------------------------------------------------------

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


def run_many(method, make_env, n_runs: int, seed: int = 0, progress: bool = True,
             **kwargs) -> list:
    """`n_runs` independent runs of a control `method` (e.g. `sarsa`), seeds seed .. seed+n-1.

    `make_env()` builds a fresh environment per run; `kwargs` go to `method`. Returns the list
    of `ControlResult`; ``np.array([r.returns for r in results])`` is (runs, episodes).
    """
    from rlcourse.progress import progress as bar

    runs = range(seed, seed + n_runs)
    if progress:
        runs = bar(runs, desc=getattr(method, "__name__", "runs"))
    return [method(make_env(), seed=run_seed, **kwargs) for run_seed in runs]
