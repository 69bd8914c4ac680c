"""Action selection from value estimates, and the schedules that anneal it.

The single home of the ideas every value-based method shares (Sutton & Barto (S&B), 2nd
edition): greedy and epsilon-greedy selection with ties broken at random (section 2.2), the
epsilon-greedy policy's probabilities (section 5.4, used by expected SARSA, section 6.6),
upper-confidence-bound scores (section 2.7, eq. 2.10), and schedules for epsilon or a step
size.

Every selection function works on one row of values, shape ``(actions,)``, and returns an
``int``, or on a batch, shape ``(n, actions)``, and returns ``n`` actions: the bandit
testbed acts in 2000 problems at once, a tabular learner in one state. The random numbers
come from the `numpy.random.Generator` passed in, so the same seed gives the same actions.
How many numbers a call draws (a documented detail, fixed so that results repeat exactly):

* `greedy` of one row draws one integer, and only when the row has a tie; of a batch, one
  uniform per entry, and only when some row has a tie; with ``ties="first"``, nothing.
* `epsilon_greedy` of one row draws one uniform, then either one integer (explore) or what
  `greedy` draws; of a batch, what `greedy` draws, then (when epsilon > 0) ``n`` uniforms
  and ``n`` integers.

A schedule is a function of a counter (the episode for tabular methods, the environment
step for DQN) that returns a number: ``epsilon = linear_schedule(1.0, 0.05, 10_000)``, then
``epsilon(t)``. Learners accept one wherever they accept a constant.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

__all__ = [
    "greedy", "epsilon_greedy", "epsilon_greedy_probabilities", "ucb",
    "constant_schedule", "linear_schedule", "exponential_schedule", "harmonic_schedule",
    "as_schedule",
]


# --- action selection -----------------------------------------------------------------------

def _row_max(values):
    """``values.max(axis=-1, keepdims=True)``, faster for a (runs, k) array.

    numpy reduces many short rows slowly; a contiguous copy of the transpose reduced along
    its long axis gives the same numbers about five times faster.
    """
    if values.ndim != 2:
        return values.max(axis=-1, keepdims=True)
    return np.ascontiguousarray(values.T).max(axis=0)[:, None]


def greedy(q_values, rng: np.random.Generator, ties: str = "random"):
    """``argmax_a Q(a)`` with ties broken uniformly at random (S&B section 2.2, eq. 2.2).

    S&B's boxes say "argmax_a Q(a) (breaking ties randomly)": `numpy.argmax` alone returns
    the first of equal values, so a zero-initialised table would always choose action 0.

    One row ``(actions,)`` gives an ``int``: with a tie, one integer drawn from `rng` picks
    among the tied actions. A batch ``(n, actions)`` gives ``n`` actions: with a tie in any
    row, ``q_values.size`` uniforms are drawn and added to the indicator of each row's
    maxima, which puts every maximum in [1, 2) and every other entry in [0, 1), so the
    argmax of the sum is a maximum chosen uniformly at random. Without a tie nothing is
    drawn.

    ``ties="first"`` takes the first of tied maxima and never draws: what DQN does (Mnih et
    al. 2015, and SB3), where a network's Q-values are rarely exactly equal but can be, and
    a draw would change the rest of the run.
    """
    if ties not in ("random", "first"):
        raise ValueError(f"ties must be 'random' or 'first', got {ties!r}")
    values = np.asarray(q_values)
    if values.ndim not in (1, 2):
        raise ValueError(f"q_values must be one row (actions,) or a batch (n, actions), "
                         f"got shape {values.shape}")
    if ties == "first":
        return int(values.argmax()) if values.ndim == 1 else values.argmax(axis=-1)
    if values.ndim == 1:
        row = values.astype(float).tolist()   # plain floats: fast for short rows
        best_value = max(row)
        if row.count(best_value) == 1:
            return row.index(best_value)
        best = [a for a, value in enumerate(row) if value == best_value]
        return best[int(rng.integers(len(best)))]
    is_max = values == _row_max(values)
    if np.count_nonzero(is_max) == values.shape[0]:  # one maximum per row
        return np.argmax(is_max, axis=-1)
    return np.argmax(rng.random(values.shape) + is_max, axis=-1)


def epsilon_greedy(q_values, epsilon: float, rng: np.random.Generator, ties: str = "random"):
    """An epsilon-greedy action (S&B section 2.2; the bandit box of section 2.4).

    With probability `epsilon` an action uniformly at random among all actions (it may be
    the greedy one, so the greedy action has probability 1 - epsilon + epsilon / |A|),
    otherwise `greedy` (ties at random, or the first of them with ``ties="first"``).
    epsilon = 0 is greedy. One row or a batch, as `greedy`.
    """
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must lie in [0, 1], got {epsilon}")
    values = np.asarray(q_values)
    n_actions = values.shape[-1]
    if values.ndim == 1:
        if rng.random() < epsilon:
            return int(rng.integers(n_actions))
        return greedy(values, rng, ties)
    actions = greedy(values, rng, ties)
    if epsilon > 0:
        explore = rng.random(len(actions)) < epsilon
        random_actions = rng.integers(n_actions, size=len(actions))
        actions = np.where(explore, random_actions, actions)
    return actions


def epsilon_greedy_probabilities(q_values, epsilon: float) -> np.ndarray:
    """pi(a|s) of the epsilon-greedy policy of `epsilon_greedy` (S&B section 5.4).

    Every action has probability epsilon / |A|, and the greedy actions (all the tied
    maxima) share the remaining 1 - epsilon equally. Expected SARSA's target (S&B eq. 6.9)
    averages over this distribution. One row or a batch (probabilities per row).
    """
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must lie in [0, 1], got {epsilon}")
    values = np.asarray(q_values, dtype=float)
    n_actions = values.shape[-1]
    best = values == values.max(axis=-1, keepdims=True)
    return (np.full(values.shape, epsilon / n_actions)
            + best * ((1.0 - epsilon) / best.sum(axis=-1, keepdims=True)))


def ucb(q_values, counts, t, c: float = 2.0) -> np.ndarray:
    """Upper-confidence-bound scores, S&B section 2.7, eq. 2.10::

        Q_t(a) + c sqrt( ln t / N_t(a) ),   +inf where N_t(a) = 0

    UCB selection plays ``greedy(ucb(Q, N, t, c), rng)``: an untried arm counts as
    maximising (untried arms first, in random order, also at t = 1 where ln 1 = 0). S&B's
    t = 1, 2, ... is the current step (Figure 2.4 uses c = 2); UCB1 (Auer, Cesa-Bianchi and
    Fischer, 2002) is c = sqrt(2) with t the number of plays so far. Any shape: `q_values`
    and `counts` alike, `t` a number.
    """
    if not c >= 0:
        raise ValueError(f"c must be >= 0 (the exploration weight), got {c!r}")
    if not t >= 1:
        raise ValueError(f"t must be at least 1 (ln t is the bonus's numerator), got {t!r}")
    q_values = np.asarray(q_values, dtype=float)
    counts = np.asarray(counts, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        bonus = c * np.sqrt(math.log(t) / counts)
    bonus = np.where(counts == 0, np.inf, bonus)
    return q_values + bonus


# --- schedules ------------------------------------------------------------------------------

def constant_schedule(value: float) -> Callable[[int], float]:
    """A schedule that returns `value` at every step."""
    value = float(value)
    return lambda step: value


def linear_schedule(start: float, end: float, duration: int) -> Callable[[int], float]:
    """The schedule ``step -> start + (end - start) min(1, step / duration)``.

    `start` at step 0, moving linearly to `end` at step `duration`, then `end` for ever
    (a "step" is whatever the learner counts: episodes for the tabular methods, environment
    steps for DQN). ``duration=0`` is `end` from the start.
    """
    if not duration >= 0:
        raise ValueError(f"linear_schedule needs duration >= 0, got {duration}")
    start, end = float(start), float(end)
    if duration == 0:
        return lambda step: end

    def schedule(step):
        return start + (end - start) * min(step / duration, 1.0)

    return schedule


def exponential_schedule(start: float, end: float, decay: float) -> Callable[[int], float]:
    """``step -> max(end, start * decay**step)``: geometric decay towards a floor."""
    if not 0 < decay <= 1:
        raise ValueError(f"exponential_schedule needs 0 < decay <= 1, got {decay}")
    return lambda step: max(end, start * decay ** step)


def harmonic_schedule(scale: float, start: float = 1.0) -> Callable[[int], float]:
    """``step -> start * scale / (scale + step)``: decays like 1/step, never reaching 0.

    A GLIE schedule for epsilon (greedy in the limit with infinite exploration, S&B section
    5.4): every action keeps being tried, ever more rarely, which on-policy methods such as
    SARSA need for their values to converge to the optimal ones (Singh et al., 2000). As a
    step size it meets the Robbins-Monro conditions (S&B eq. 2.7). `scale` is the step at
    which the value has halved.
    """
    if scale <= 0:
        raise ValueError(f"harmonic_schedule needs scale > 0, got {scale}")
    return lambda step: start * scale / (scale + step)


def as_schedule(value, name: str) -> Callable[[int], float]:
    """A number becomes a `constant_schedule`; a schedule (a callable) is kept."""
    if callable(value):
        return value
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number or a schedule (a function of the step, "
                        f"e.g. policies.linear_schedule), got {value!r}") from None
    return constant_schedule(value)
