"""Jack's car rental (S&B 2nd ed., Example 4.2): the exact MDP, its common simplifications,
and a Gymnasium environment that samples days.

The order of events in one time step (one night and the following day):

1. Evening: the state is (cars at location 1, cars at location 2), each 0..20, counted at
   the end of the day.
2. Night: Jack moves `move` cars, -5..5 (positive: from location 1 to location 2), at
   $2 per car. He can only move cars he has (move <= cars at 1, -move <= cars at 2); a
   location that ends up with more than 20 cars sends the extra ones back to the
   nationwide company (they leave the problem).
3. Day: customers ask for Poisson(3) cars at location 1 and Poisson(4) at location 2;
   each request is served while cars last, at $10 per rental; requests beyond the cars
   available are lost business.
4. Cars are returned, Poisson(3) at location 1 and Poisson(2) at location 2. They were
   not available for today's rentals ("cars become available for renting the day after
   they are returned"): they count towards tonight's state.
5. End of day: cars above 20 at a location go back to the company; the new state is
   min(20, cars after move - rented + returned) at each location.

The reward of the step is 10 * (cars rented) - 2 * |move|, and gamma = 0.9.

Three models of this story, as `TabularMDP`s (441 states s = 21 * n1 + n2, 11 actions
a = move + 5):

- ``"exact"``: Poisson requests and returns with their tails kept. "At least n cars
  requested" rents all n; "at least 20 - left returned" fills the lot. Every row of P sums
  to 1 and R is the exact expected reward.
- ``"truncated"``: what Shangtong Zhang's Python solution computes
  (github.com/ShangtongZhang/reinforcement-learning-an-introduction, file
  ``chapter04/car_rental.py``, ``expected_return``): requests and returns are summed over
  0..10 only, with the Poisson probabilities left unnormalised, so about
  0.34% of the probability of every day (and its rentals) is missing. A missing
  probability is a return of 0 from then on, so the model is a valid MDP with a 442nd,
  terminal state "lost tail" that receives the missing mass.
- ``"constant-returns"``: the same code's faster option: requests truncated at 10 as
  above, returns fixed at their means (3 and 2), i.e. not random at all.

Build with `car_rental_mdp(variant)`; it is vectorised (numpy broadcasting over states and
actions; no Python loop over the 441 x 11 x 441 entries).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rlcourse import validate
from rlcourse.envs._render import checked_render_mode, without_render_mode
from rlcourse.errors import InvalidValue
from rlcourse.mdp import TabularMDP

MAX_CARS = 20
MAX_MOVE = 5
RENTAL_CREDIT = 10.0
MOVE_COST = 2.0
REQUEST_RATES = (3.0, 4.0)
RETURN_RATES = (3.0, 2.0)
GAMMA = 0.9
TRUNCATION = 11  # that code's POISSON_UPPER_BOUND: it sums Poisson outcomes 0..10
VARIANTS = ("exact", "truncated", "constant-returns")
N_STATES = (MAX_CARS + 1) ** 2
MOVES = np.arange(-MAX_MOVE, MAX_MOVE + 1)

__all__ = ["car_rental_mdp", "solve", "location_model", "poisson_pmf", "state_index", "state_cars",
           "policy_grid", "value_grid", "naive_expected_return", "JacksCarRentalEnv",
           "Problem", "VARIANTS", "MOVES", "GAMMA"]


@dataclass(frozen=True)
class Problem:
    """The constants of the problem, S&B's by default."""

    max_cars: int = MAX_CARS
    max_move: int = MAX_MOVE
    rental_credit: float = RENTAL_CREDIT
    move_cost: float = MOVE_COST
    request_rates: tuple = REQUEST_RATES
    return_rates: tuple = RETURN_RATES

    def __post_init__(self):
        validate.positive_int("max_cars", self.max_cars)
        validate.integer("max_move", self.max_move, low=0, high=self.max_cars,
                         fix="the most cars moved overnight, at most max_cars")
        validate.finite("rental_credit", self.rental_credit)
        validate.finite("move_cost", self.move_cost)
        for name in ("request_rates", "return_rates"):
            rates = getattr(self, name)
            if isinstance(rates, (str, bytes)) or np.shape(rates) != (2,):
                raise InvalidValue(f"{name} must be two Poisson rates (location 1, "
                                   f"location 2), got {rates!r}")
            for rate in rates:
                validate.number(f"each of {name}", rate, low=0,
                                fix="a Poisson rate is a mean number of cars per day")


def poisson_pmf(rate, n) -> np.ndarray:
    """P(X = k) for k = 0 .. n-1, X ~ Poisson(rate), by the recursion p_k = p_{k-1} rate / k."""
    rate = validate.number("rate", rate, low=0, fix="a Poisson rate is a mean number of "
                           "cars per day, >= 0")
    n = validate.positive_int("n", n)
    k = np.arange(1, n)
    return math.exp(-rate) * np.concatenate([[1.0], np.cumprod(rate / k)])[:n]


def _settings(variant, truncate, constant_returns):
    """(truncate, constant_returns) of a named variant, unless given explicitly."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {', '.join(VARIANTS)}; got {variant!r}")
    named = {"exact": (None, False), "truncated": (TRUNCATION, False),
             "constant-returns": (TRUNCATION, True)}[variant]
    truncate = named[0] if truncate is False else truncate
    constant_returns = named[1] if constant_returns is None else bool(constant_returns)
    if truncate is not None and (int(truncate) != truncate or truncate < 1):
        raise ValueError(f"truncate must be a positive number of outcomes or None, "
                         f"got {truncate!r}")
    return truncate, constant_returns


def location_model(request_rate, return_rate, max_cars=MAX_CARS, variant="exact", *,
                   truncate=False, constant_returns=None):
    """One location's day: ``T[n, n']`` and ``rentals[n]`` for n cars after the night's move.

    ``T[n, n']`` is the probability of n' cars at the end of the day, ``rentals[n]`` the
    expected number of cars rented. For the simplified variants both leave out the
    truncated tails: rows of T then sum to less than 1, and rentals are summed over the
    kept outcomes only (requests and returns 0..10), as Zhang's ``chapter04/car_rental.py``
    does.
    `truncate` (None: keep the tails; k: outcomes 0..k-1 only) and `constant_returns`
    override the variant's settings, to separate the two simplifications.

    Computed as a matrix product: the distribution of the cars left after renting, times
    the distribution of the count after the returns.
    """
    truncate, constant_returns = _settings(variant, truncate, constant_returns)
    N = max_cars + 1
    n = np.arange(N)
    if truncate is None:
        req = poisson_pmf(request_rate, N)
        tail = 1.0 - np.concatenate([[0.0], np.cumsum(req)[:-1]])  # P(X >= k), k = 0..N-1
        # rented[n, k] = P(k cars rented | n available): pmf below n, the tail at k = n
        rented = np.where(n[None, :] < n[:, None], req[None, :], 0.0)
        rented[n, n] = tail
    else:
        req = poisson_pmf(request_rate, int(truncate))
        rented = np.zeros((N, N))
        for k, p in enumerate(req):  # each request count, vectorised over n
            rented[n, np.minimum(k, n)] += p
    expected_rentals = rented @ n
    # left[n, l] = P(l cars left after renting | n available) = rented[n, n - l]
    left = rented[n[:, None], n[:, None] - n[None, :]] * (n[None, :] <= n[:, None])
    after = np.zeros((N, N))  # after[l, n'] = P(min(20, l + returns) = n')
    if constant_returns:
        after[n, np.minimum(n + int(round(return_rate)), max_cars)] = 1.0
    else:
        ret = poisson_pmf(return_rate, N if truncate is None else int(truncate))
        for k, p in enumerate(ret):
            after[n, np.minimum(n + k, max_cars)] += p
        if truncate is None:
            after[:, max_cars] += 1.0 - after.sum(axis=1)  # returns filling the lot: the tail
    T = left @ after
    # count the rentals only on the outcomes the model keeps (the returns' kept mass)
    return T, expected_rentals * after.sum(axis=1)[0]


def state_index(n1, n2, max_cars=MAX_CARS):
    """The state number of (n1, n2) cars: ``(max_cars + 1) * n1 + n2``."""
    return (max_cars + 1) * np.asarray(n1) + np.asarray(n2)


def state_cars(s, max_cars=MAX_CARS):
    """The (n1, n2) car counts of state number s."""
    return divmod(int(s), max_cars + 1)


def car_rental_mdp(variant="exact", problem: Problem = Problem(), *, truncate=False,
                   constant_returns=None) -> TabularMDP:
    """Jack's car rental as a `TabularMDP` (see the module docstring for the three variants).

    States s = 21 * n1 + n2 (cars at locations 1 and 2 at the end of the day), actions
    a = move + 5 for a net move of -5..5 cars from location 1 to 2; invalid moves (more
    cars than the location has) are masked in ``mdp.valid``. Models that truncate the
    Poisson sums add a terminal state 441, "lost tail", that collects the probability
    they leave out. `truncate` (None or a number of outcomes) and `constant_returns`
    override the variant's settings: ``car_rental_mdp(constant_returns=True)`` keeps the
    request tails but fixes the returns, isolating that one simplification.
    """
    truncate, constant_returns = _settings(variant, truncate, constant_returns)
    N = problem.max_cars + 1
    moves = np.arange(-problem.max_move, problem.max_move + 1)
    T1, rent1 = location_model(problem.request_rates[0], problem.return_rates[0],
                               problem.max_cars, truncate=truncate,
                               constant_returns=constant_returns)
    T2, rent2 = location_model(problem.request_rates[1], problem.return_rates[1],
                               problem.max_cars, truncate=truncate,
                               constant_returns=constant_returns)
    m1, m2 = T1.sum(axis=1), T2.sum(axis=1)  # kept probability: 1 for the exact model
    n1 = np.arange(N)[:, None, None] - moves[None, None, :]  # (N, 1, A) cars at 1 after move
    n2 = np.arange(N)[None, :, None] + moves[None, None, :]  # (1, N, A)
    valid = (n1 >= 0) & (n2 >= 0)                             # (N, N, A)
    n1 = np.clip(n1, 0, problem.max_cars)
    n2 = np.clip(n2, 0, problem.max_cars)
    S, A = N * N, len(moves)
    extra = 0 if truncate is None else 1  # the "lost tail" state of truncated models
    P_full = np.zeros((S + extra, A, S + extra))
    P = P_full[:S, :, :S]
    np.multiply(T1[n1][:, :, :, :, None], T2[n2][:, :, :, None, :],
                out=P.reshape(N, N, A, N, N))  # P[(n1, n2), a, (n1', n2')] = T1 T2
    # rentals at one location count on the outcomes kept at the other (all, when exact)
    R = (problem.rental_credit * (rent1[n1] * m2[n2] + rent2[n2] * m1[n1])
         - problem.move_cost * np.abs(moves)[None, None, :])
    R = R.reshape(S, A)
    valid = valid.reshape(S, A)
    P[~valid] = 0.0
    P[~valid, 0] = 1.0  # rows of invalid moves are ignored; kept as distributions
    R[~valid] = 0.0
    names = [f"({i},{j})" for i in range(N) for j in range(N)]
    terminal = np.zeros(S, dtype=bool)
    if extra:
        P_full[:S, :, S] = np.clip(1.0 - P.sum(axis=2), 0.0, None)  # the left-out mass
        P_full[S, :, S] = 1.0
        R = np.concatenate([R, np.zeros((1, A))], axis=0)
        valid = np.concatenate([valid, np.ones((1, A), dtype=bool)], axis=0)
        terminal = np.append(terminal, True)
        names.append("lost tail")
    return TabularMDP(P_full, R, terminal, valid, state_names=names,
                      action_names=[f"{m:+d}" for m in moves],
                      info={"variant": variant, "truncate": truncate,
                            "constant_returns": constant_returns, "problem": problem,
                            "moves": moves})


def solve(variant="exact", problem: Problem = Problem(), gamma=GAMMA):
    """Jack's problem solved as S&B Example 4.2 does: build the model, then policy iteration
    (`rlcourse.dp.policy_iteration`, exact evaluation) from the policy that never moves a car.

    Returns the `PolicyIterationResult` (``policy``, ``V``, ``policies``, ``improvements``).
    """
    from rlcourse import dp

    mdp = car_rental_mdp(variant, problem)
    never_move = np.full(mdp.n_states, problem.max_move)      # action a = move + max_move
    return dp.policy_iteration(mdp, gamma, policy=never_move)


def policy_grid(policy, max_cars=MAX_CARS, max_move=MAX_MOVE) -> np.ndarray:
    """A policy over actions a (S,) as the 21 x 21 grid of net moves (row n1, column n2)."""
    N = max_cars + 1
    return np.asarray(policy)[: N * N].reshape(N, N) - max_move


def value_grid(V, max_cars=MAX_CARS) -> np.ndarray:
    """A value function (S,) as the 21 x 21 grid (row n1 = cars at 1, column n2 = at 2)."""
    N = max_cars + 1
    return np.asarray(V)[: N * N].reshape(N, N)


# --- the pure-Python loop of Zhang's chapter04/car_rental.py, for comparison -----------------

def naive_expected_return(n1, n2, move, V, gamma=GAMMA, constant_returns=True):
    """The expected return of one (state, move) as ``expected_return`` of
    ShangtongZhang/reinforcement-learning-an-introduction, ``chapter04/car_rental.py``,
    computes it.

    Four nested Python loops over requests and returns 0..10 (or the mean returns), with
    unnormalised Poisson probabilities; `V` is the 21 x 21 value grid. Kept to compare
    speed and numbers with `car_rental_mdp("truncated" / "constant-returns")`.
    """
    pmf = {rate: poisson_pmf(rate, TRUNCATION) for rate in (2.0, 3.0, 4.0)}
    total = -MOVE_COST * abs(move)
    cars1 = min(n1 - move, MAX_CARS)
    cars2 = min(n2 + move, MAX_CARS)
    for req1 in range(TRUNCATION):
        for req2 in range(TRUNCATION):
            prob = pmf[REQUEST_RATES[0]][req1] * pmf[REQUEST_RATES[1]][req2]
            rent1, rent2 = min(cars1, req1), min(cars2, req2)
            reward = (rent1 + rent2) * RENTAL_CREDIT
            left1, left2 = cars1 - rent1, cars2 - rent2
            if constant_returns:
                end1 = min(left1 + int(RETURN_RATES[0]), MAX_CARS)
                end2 = min(left2 + int(RETURN_RATES[1]), MAX_CARS)
                total += prob * (reward + gamma * V[end1, end2])
                continue
            for ret1 in range(TRUNCATION):
                for ret2 in range(TRUNCATION):
                    p = prob * pmf[RETURN_RATES[0]][ret1] * pmf[RETURN_RATES[1]][ret2]
                    end1 = min(left1 + ret1, MAX_CARS)
                    end2 = min(left2 + ret2, MAX_CARS)
                    total += p * (reward + gamma * V[end1, end2])
    return total


# --- the environment ------------------------------------------------------------------------

class JacksCarRentalEnv(gym.Env):
    """
    Jack manages two car-rental locations and moves cars between them overnight.

    ## Description
    S&B 2nd ed., Example 4.2. Each day customers request cars at both locations
    (Poisson(3) and Poisson(4)); each rental earns $10 while cars last. Cars are returned
    (Poisson(3) and Poisson(2)) after the day's rentals and can be rented the next day.
    Overnight Jack may move up to 5 cars between the locations at $2 per car. No location
    holds more than 20 cars: extra cars go back to the nationwide company.

    One step is one night and the following day, in this order: move cars (cap at 20),
    serve the requests, add the returns, cap at 20. See `rlcourse.envs.car_rental` for the
    same model as a `TabularMDP`; this environment samples it, so that a DP value can be
    checked against Monte-Carlo returns.

    ## Action Space
    `Discrete(11, start=-5)`: the net number of cars moved from location 1 to location 2,
    -5 .. 5 (negative: from 2 to 1). A move of more cars than a location has is clipped
    to the cars there (``info["moved"]`` says what was moved; ``info["action_mask"]``
    marks the moves that are valid in the current state, as in the MDP).

    ## Observation Space
    `MultiDiscrete([21, 21])`: the cars at location 1 and at location 2 at the end of the
    day. `state_index(n1, n2) = 21 * n1 + n2` is the MDP's state number.

    ## Starting State
    Uniformly random car counts at both locations, or ``options={"cars": (n1, n2)}``.

    ## Rewards
    $10 per car rented minus $2 per car moved.

    ## Episode End
    The task is continuing: the episode never terminates (variants "exact" and
    "constant-returns"). Limit its length with ``gym.make(..., max_episode_steps=N)``;
    with gamma = 0.9, 100 days leave out less than 0.003% of the return.
    With ``variant="truncated"`` a day on which some request or return is 11 or more
    ends the episode (terminated, with only the move's cost as reward): this samples the
    truncated MDP exactly, where that probability goes to the terminal "lost tail" state.

    ## Information
    `step()` returns ``moved``, ``requests`` (2,), ``rented`` (2,), ``returns`` (2,),
    ``lost_cars`` (2,, cars sent back to the company at the night's and the day's cap),
    ``state`` (the MDP's state number) and ``action_mask`` (11 bools for the next state);
    `reset()` returns ``state`` and ``action_mask``.

    ## Arguments
    ```python
    gym.make("rlcourse/JacksCarRental-v0", variant="exact", render_mode=None)
    ```
    * `variant`: "exact" (Poisson returns), "constant-returns" (returns fixed at 3 and 2)
      or "truncated" (as above).
    * `render_mode`: None or "ansi" (one line of text per day).

    ## Version History
    * v0: initial version
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 1}

    def __init__(self, variant="exact", render_mode=None, problem: Problem = Problem()):
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {', '.join(VARIANTS)}; got {variant!r}")
        checked_render_mode(render_mode, self.metadata)
        self.variant = variant
        self.render_mode = render_mode
        self.problem = problem
        N = problem.max_cars + 1
        self.observation_space = spaces.MultiDiscrete([N, N])
        self.action_space = spaces.Discrete(2 * problem.max_move + 1, start=-problem.max_move)
        self.cars = np.zeros(2, dtype=np.int64)
        self._last = None

    def action_mask(self) -> np.ndarray:
        """The valid moves -5..5 in the current state, as 11 bools (int8, like Taxi)."""
        moves = np.arange(-self.problem.max_move, self.problem.max_move + 1)
        return ((moves <= self.cars[0]) & (-moves <= self.cars[1])).astype(np.int8)

    def _info(self):
        return {"state": int(state_index(*self.cars, self.problem.max_cars)),
                "action_mask": self.action_mask()}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        cap = self.problem.max_cars
        if options is not None and "cars" in options:
            cars = np.asarray(options["cars"], dtype=np.int64)
            if cars.shape != (2,) or np.any(cars < 0) or np.any(cars > cap):
                raise ValueError(f"options['cars'] must be two counts in 0..{cap}, "
                                 f"got {options['cars']!r}")
            self.cars = cars.copy()
        else:
            self.cars = self.np_random.integers(0, cap + 1, size=2).astype(np.int64)
        self._last = None
        return self.cars.copy(), self._info()

    def step(self, action):
        p = self.problem
        move = validate.integer("action", action, low=-p.max_move, high=p.max_move,
                                fix=f"the action is the net move, the cars moved overnight "
                                f"from location 1 to 2 (negative: from 2 to 1)")
        moved = min(move, int(self.cars[0])) if move >= 0 else -min(-move, int(self.cars[1]))
        after_move = self.cars + np.array([-moved, moved])
        lost = np.maximum(after_move - p.max_cars, 0)
        available = after_move - lost
        requests = self.np_random.poisson(p.request_rates).astype(np.int64)
        if self.variant == "constant-returns":
            returns = np.array(p.return_rates, dtype=np.int64)
        else:
            returns = self.np_random.poisson(p.return_rates).astype(np.int64)
        rented = np.minimum(requests, available)
        end = available - rented + returns
        lost = lost + np.maximum(end - p.max_cars, 0)
        self.cars = np.minimum(end, p.max_cars)
        reward = p.rental_credit * float(rented.sum()) - p.move_cost * abs(moved)
        terminated = False
        if self.variant == "truncated":
            counted = np.concatenate([requests, returns])
            if np.any(counted >= TRUNCATION):  # the mass the truncated model leaves out
                terminated = True
                reward = -p.move_cost * abs(moved)
        info = {"moved": moved, "requests": requests, "rented": rented, "returns": returns,
                "lost_cars": lost, **self._info()}
        self._last = info
        return self.cars.copy(), reward, terminated, False, info

    def render(self):
        if without_render_mode(self):
            return None
        text = f"cars at location 1: {self.cars[0]:2d}, at location 2: {self.cars[1]:2d}"
        if self._last is not None:
            info = self._last
            text = (f"moved {info['moved']:+d}, requests {info['requests'].tolist()}, "
                    f"rented {info['rented'].tolist()}, returned {info['returns'].tolist()}"
                    f" -> {text}")
        return text + "\n"


def monte_carlo_return(policy, cars, episodes=200, days=100, gamma=GAMMA, variant="exact",
                       seed=0):
    """Discounted returns of `policy` from `cars`, sampled with `JacksCarRentalEnv`.

    `policy` is the MDP's policy (S,) of action indices or a 21 x 21 grid of net moves.
    Returns an array of `episodes` returns of `days` days each (the first `days` terms of
    the infinite discounted sum; gamma**days of the rest is left out).
    """
    episodes = validate.positive_int("episodes", episodes)
    days = validate.positive_int("days", days)
    gamma = validate.discount("gamma", gamma)
    validate.seed("seed", seed)
    validate.seed("seed + episodes - 1", seed + episodes - 1,
                  fix="the episodes are seeded seed, seed + 1, ...: choose a smaller seed")
    grid = np.asarray(policy)
    if grid.shape != (MAX_CARS + 1, MAX_CARS + 1):
        grid = policy_grid(grid)
    env = JacksCarRentalEnv(variant=variant)
    returns = np.zeros(episodes)
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode, options={"cars": cars})
        discount = 1.0
        for _ in range(days):
            obs, reward, terminated, _, _ = env.step(int(grid[obs[0], obs[1]]))
            returns[episode] += discount * reward
            discount *= gamma
            if terminated:
                break
    return returns
