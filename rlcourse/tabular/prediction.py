"""Tabular prediction of v_pi: Monte Carlo, TD(0), n-step TD and the batch forms of MC and
TD(0) (S&B 2nd ed., sections 5.1, 6.1-6.3, 7.1). Terminal states do not bootstrap: V of a terminal state is 0,
whatever the table holds in its row; a truncated episode bootstraps from its last state."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from rlcourse import validate
from rlcourse.tabular.control import _check_index
from rlcourse.tabular.episodes import Episode, discounted_returns, initial_table

__all__ = ["td0_update", "mc_errors", "td_errors", "mc_prediction", "td0_prediction",
           "n_step_td_prediction", "certainty_equivalence", "batch_mc_prediction", "batch_td0_prediction"]


def td0_update(V, state, reward, next_state, terminated, alpha, gamma) -> float:
    """One TD(0) step (S&B eq. 6.2, box "Tabular TD(0) for estimating v_pi", section 6.1).

        V(S) <- V(S) + alpha [R + gamma V(S') - V(S)],   with V(S') = 0 when S' is terminal.

    Updates `V` in place and returns the TD error delta = target - V(S).
    """
    if type(alpha) is not float or not 0.0 < alpha <= 1.0:
        validate.step_size("alpha", alpha)
    if type(gamma) is not float or not 0.0 <= gamma <= 1.0:
        validate.discount("gamma", gamma)
    _check_index(V, "state", state, 0)
    if not terminated:
        _check_index(V, "next_state", next_state, 0)
    target = reward if terminated else reward + gamma * V[next_state]
    delta = target - V[state]
    V[state] += alpha * delta
    return float(delta)



def mc_errors(episode: Episode, V, gamma: float = 1.0) -> np.ndarray:
    """The Monte-Carlo errors G_t - V(S_t), t = 0 .. T-1 (S&B Fig 6.1, left).

    Constant-alpha MC moves V(S_t) by alpha times this error (S&B eq. 6.1). A truncated
    episode's returns bootstrap from V(S_T).
    """
    V = np.asarray(V, dtype=float)
    rewards = list(episode.rewards)
    tail = 0.0 if episode.terminated else V[episode.states[-1]]
    G = discounted_returns(rewards, gamma) + tail * gamma ** np.arange(len(rewards), 0, -1)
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
    n_states = validate.positive_int("n_states", n_states)
    gamma = validate.discount("gamma", gamma)
    if alpha is not None:
        alpha = validate.step_size("alpha", alpha)
    V = initial_table((n_states,), initial_value, V, "V")
    counts = np.zeros(n_states)
    values = [V.copy()] if history else None
    for episode in episodes:
        states = list(episode.states[:-1])
        G = discounted_returns(list(episode.rewards), gamma)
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


def td0_prediction(episodes: Sequence[Episode], n_states: int, alpha,
                   gamma: float = 1.0, initial_value: float = 0.0, V=None,
                   history: bool = False):
    """TD(0) prediction of v_pi, replaying `episodes` step by step.

    S&B 2nd ed., section 6.1, box "Tabular TD(0) for estimating v_pi": after every step

        V(S) <- V(S) + alpha [R + gamma V(S') - V(S)],   V(S') = 0 when S' is terminal

    (`td0_update`). `alpha` is a constant step size, or a function of n, the number of
    updates of S so far including this one (``alpha=lambda n: n ** -0.75``); ``None`` is
    1/n. Decreasing step sizes such as these meet S&B's conditions (2.7). Returns V, or
    ``(V, values)`` with ``history=True`` as `mc_prediction`.
    """
    n_states = validate.positive_int("n_states", n_states)
    gamma = validate.discount("gamma", gamma)
    if alpha is None:
        alpha = _one_over_n
    elif not callable(alpha):
        alpha = validate.step_size("alpha", alpha)
    V = initial_table((n_states,), initial_value, V, "V")
    counts = np.zeros(n_states, dtype=int)
    values = [V.copy()] if history else None
    for episode in episodes:
        states, rewards, T = episode.states, episode.rewards, len(episode.rewards)
        for t in range(T):
            terminal = episode.terminated and t == T - 1
            counts[states[t]] += 1
            step = float(alpha(int(counts[states[t]]))) if callable(alpha) else alpha
            td0_update(V, states[t], rewards[t], states[t + 1], terminal, step, gamma)
        if history:
            values.append(V.copy())
    return (V, np.array(values)) if history else V


def _one_over_n(n: int) -> float:
    return 1.0 / n


def n_step_td_prediction(episodes: Sequence[Episode], n_states: int, n: int, alpha: float,
                         gamma: float = 1.0, initial_value: float = 0.0, V=None,
                         history: bool = False):
    """n-step TD prediction of v_pi: S&B 2nd ed., section 7.1, box "n-step TD for
    estimating V = v_pi", replaying `episodes`. The n-step return (eq. 7.1)

        G_{t:t+n} = R_{t+1} + gamma R_{t+2} + ... + gamma^{n-1} R_{t+n} + gamma^n V(S_{t+n})

    (just the rewards to the end when t + n >= T) is the target of
    V(S_t) <- V(S_t) + alpha [G_{t:t+n} - V(S_t)] (eq. 7.2), made at time t + n, as soon as
    R_{t+n} is known. n = 1 is TD(0); n >= T is constant-alpha Monte Carlo. A truncated
    episode bootstraps from V(S_T). Returns V, or ``(V, values)`` with ``history=True``.
    """
    n_states = validate.positive_int("n_states", n_states)
    n = validate.positive_int("n", n)
    alpha, gamma = validate.step_size("alpha", alpha), validate.discount("gamma", gamma)
    V = initial_table((n_states,), initial_value, V, "V")
    values = [V.copy()] if history else None
    for episode in episodes:
        states, T = episode.states, len(episode.rewards)
        returns = discounted_returns(list(episode.rewards), gamma).tolist() + [0.0]  # G_t
        for tau in range(T):                      # the update of S_tau, made at time tau + n
            end = min(tau + n, T)
            # R_{tau+1} + ... + gamma^{n-1} R_{tau+n} = G_tau - gamma^n G_{tau+n}
            G = returns[tau] - gamma ** (end - tau) * returns[end]
            if end < T or not episode.terminated:  # bootstrap: + gamma^n V(S_{tau+n})
                G += gamma ** (end - tau) * V[states[end]]
            V[states[tau]] += alpha * (G - V[states[tau]])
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
            returns.extend(discounted_returns(list(episode.rewards), gamma))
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
    n_states = validate.positive_int("n_states", n_states)
    gamma = validate.discount("gamma", gamma)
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

    if alpha is not None:
        alpha = validate.step_size("alpha", alpha)
    theta = validate.positive("theta", theta)
    max_sweeps = validate.positive_int("max_sweeps", max_sweeps)
    V = initial_table((n_states,), initial_value, V, "V")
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
    n_states = validate.positive_int("n_states", n_states)
    gamma = validate.discount("gamma", gamma)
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
    n_states = validate.positive_int("n_states", n_states)
    gamma = validate.discount("gamma", gamma)
    S, R, S2, end, _ = _steps(episodes, gamma, with_returns=False)
    visits = np.bincount(S, minlength=n_states).astype(float)
    reward_sums = np.bincount(S, weights=R, minlength=n_states)
    moves = np.zeros((n_states, n_states))       # moves[s, s']: steps s -> s' (s' not terminal)
    np.add.at(moves, (S[~end], S2[~end]), 1.0)

    def increments(V):   # sum over the steps from s of [R + gamma V(S') - V(s)]
        return reward_sums + gamma * (moves @ V) - visits * V

    return _batch(increments, n_states, visits, alpha, initial_value, V, theta, max_sweeps,
                  "batch TD(0)")[0]
