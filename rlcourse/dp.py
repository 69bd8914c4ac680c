"""Dynamic programming on a `TabularMDP` (S&B 2nd ed., chapter 4), vectorised over states.

Every function reads the arrays of `rlcourse.mdp.TabularMDP`: ``P[s, a, s']``, ``R[s, a]``
(expected reward), ``terminal[s]`` and ``valid[s, a]``. Terminal states have value 0 and
are never backed up; invalid actions are never chosen (their q-values are ``-inf``).

A policy is either deterministic, an integer array ``policy[s]`` (the action in s), or
stochastic, an array ``policy[s, a]`` of probabilities (rows sum to 1).

    policy_evaluation            v_pi by a linear solve (default) or by iteration
    iterative_policy_evaluation  S&B 4.1 box, synchronous (two arrays) or in place
    exact_policy_evaluation      v_pi = (I - gamma P_pi)^-1 r_pi restricted to live states
    q_from_v                     q(s, a) = r(s, a) + gamma sum_s' p(s' | s, a) v(s')
    greedy_policy                pi'(s) = argmax_a q(s, a) (S&B 4.2, policy improvement)
    policy_iteration             S&B 4.3 box
    value_iteration              S&B 4.4 box
    asynchronous_value_iteration S&B 4.5: one state at a time, in any order, in place
    finite_horizon_value_iteration   backward induction for a fixed number of steps

Bad input raises `ValueError` with the problem and the fix; a loop that does not converge
within `max_iterations` raises `ConvergenceError` instead of running forever. With
gamma = 1 a policy under which some state never reaches a terminal state has no finite
value: policy evaluation detects it (by graph search) and says which states.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rlcourse import validate
from rlcourse.mdp import TabularMDP

__all__ = [
    "ConvergenceError", "PolicyEvaluation", "PolicyIterationResult", "ValueIterationResult",
    "FiniteHorizonResult", "policy_matrix", "check_gamma", "check_terminates",
    "bellman_expectation_backup", "bellman_optimality_backup", "iterative_policy_evaluation",
    "exact_policy_evaluation", "policy_evaluation", "q_from_v", "greedy_policy",
    "policy_iteration", "value_iteration", "asynchronous_value_iteration",
    "finite_horizon_value_iteration",
]


class ConvergenceError(RuntimeError):
    """An iterative method did not converge within its `max_iterations`."""


# --- results --------------------------------------------------------------------------------

@dataclass
class PolicyEvaluation:
    """v_pi of one policy: `V` (S,), `Q` (S, A), sweeps used (0 for the linear solve)."""

    V: np.ndarray
    Q: np.ndarray
    iterations: int
    method: str
    history: list = field(default_factory=list)  # V after each sweep, when kept
    deltas: list = field(default_factory=list)   # max |change| per sweep


@dataclass
class PolicyIterationResult:
    """Policy iteration's answer and path: `policies[k]` is pi_k, `values[k]` is v_{pi_k}."""

    V: np.ndarray
    Q: np.ndarray
    policy: np.ndarray
    policies: list
    values: list
    improvements: int          # improvement steps that changed the policy
    iterations: int            # evaluations done (= len(policies))
    evaluation_sweeps: list    # sweeps per evaluation (0 for linear solves)


@dataclass
class ValueIterationResult:
    """Value iteration's answer and path: `history[k]` is V_k (history[0] = V_0)."""

    V: np.ndarray
    Q: np.ndarray
    policy: np.ndarray
    history: list
    policies: list             # greedy policy w.r.t. each V_k, k >= 1
    deltas: list               # max_s |V_k(s) - V_{k-1}(s)|
    iterations: int
    converged: bool


@dataclass
class FiniteHorizonResult:
    """Backward induction over `horizon` steps, indexed by time t = 0 .. horizon.

    `V[t, s]` is the best expected sum of the rewards of steps t .. horizon-1 from state s
    (so ``V[horizon] = 0`` and ``V[0]`` is the value of the whole episode); `policy[t, s]`
    is the action to take at time t, `Q[t, s, a]` its q-values.
    """

    V: np.ndarray
    Q: np.ndarray
    policy: np.ndarray
    horizon: int
    gamma: float


#: The largest tables `finite_horizon_value_iteration` builds: 1 GiB, so a horizon such as
#: 10**9 is refused at once instead of filling the memory and looping for hours.
FINITE_HORIZON_BYTES = 2**30


# --- input checks ---------------------------------------------------------------------------

def _check_mdp(mdp):
    if not isinstance(mdp, TabularMDP):
        raise TypeError(f"expected a rlcourse.mdp.TabularMDP, got {type(mdp).__name__}: build "
                        "one with TabularMDP(P, R, terminal, valid) or mdp.from_gymnasium(env)")


def check_gamma(gamma) -> float:
    """gamma as a float; `InvalidValue` (a ValueError) unless 0 <= gamma <= 1, `InvalidType`
    (a TypeError) for a string, a bool or an array."""
    return validate.discount("gamma", gamma, fix="gamma is the discount rate (S&B eq. 3.8), "
                             "a number in [0, 1] such as 0.9")


def _check_positive(name, value):
    """A finite number > 0 (nan would never stop a loop, inf would stop it at once)."""
    return validate.positive(name, value, fix=f"{name} is a tolerance such as 1e-8")


def _check_count(name, value):
    return validate.positive_int(name, value)


def _start_values(mdp, V0):
    """V0 (default 0) as a new float array of shape (S,) with finite entries."""
    V = np.zeros(mdp.n_states) if V0 is None else np.array(V0, dtype=float)
    if V.shape != (mdp.n_states,):
        raise ValueError(f"V0 must have shape ({mdp.n_states},), got {V.shape}")
    if not np.all(np.isfinite(V)):
        s = int(np.flatnonzero(~np.isfinite(V))[0])
        raise ValueError(f"V0 must hold finite numbers, got {V[s]} in state "
                         f"{mdp.state_name(s)}")
    return V


def policy_matrix(mdp: TabularMDP, policy) -> np.ndarray:
    """`policy` as an (S, A) array of action probabilities, checked against the MDP.

    Accepts a deterministic policy (S,) of action indices or a stochastic one (S, A).
    Rows of terminal states are ignored; elsewhere the policy may only use valid actions.
    """
    _check_mdp(mdp)
    S, A = mdp.n_states, mdp.n_actions
    policy = np.asarray(policy)
    live = ~mdp.terminal
    if policy.shape == (S,):
        if not np.issubdtype(policy.dtype, np.integer):
            if not np.all(np.equal(np.mod(policy, 1), 0)):
                raise ValueError("a deterministic policy holds one action index per state; "
                                 f"got non-integer values {policy[:5]}...")
            policy = policy.astype(int)
        out_of_range = live & ((policy < 0) | (policy >= A))
        if np.any(out_of_range):
            s = int(np.flatnonzero(out_of_range)[0])
            raise ValueError(f"policy[{s}] = {policy[s]} is not an action index 0..{A - 1}")
        pi = np.zeros((S, A))
        pi[np.arange(S), np.clip(policy, 0, A - 1)] = 1.0
    elif policy.shape == (S, A):
        pi = policy.astype(float)
        if np.any(pi < 0):
            s, a = np.argwhere(pi < 0)[0]
            raise ValueError(f"policy[{s}, {a}] = {pi[s, a]} is a negative probability")
        sums = pi.sum(axis=1)
        bad = live & ~np.isclose(sums, 1.0, atol=1e-9)
        if np.any(bad):
            s = int(np.flatnonzero(bad)[0])
            raise ValueError(f"the action probabilities of state {mdp.state_name(s)} sum to "
                             f"{sums[s]:.6g}, not 1")
    else:
        raise ValueError(f"policy must have shape ({S},) (an action per state) or ({S}, {A}) "
                         f"(action probabilities); got shape {policy.shape}")
    uses_invalid = live[:, None] & ~mdp.valid & (pi > 0)
    if np.any(uses_invalid):
        s, a = np.argwhere(uses_invalid)[0]
        raise ValueError(f"the policy takes action {mdp.action_name(a)} in state "
                         f"{mdp.state_name(s)}, where it is not valid")
    pi[mdp.terminal] = 0.0
    return pi


def _policy_model(mdp, pi):
    """P_pi[s, s'] and r_pi[s] of the Markov chain a policy induces (terminal rows 0)."""
    S = mdp.n_states
    action = pi.argmax(axis=1)
    if np.array_equal(pi[np.arange(S), action], (~mdp.terminal).astype(float)):
        # deterministic: pick one row per state instead of summing over actions
        P_pi = mdp.P[np.arange(S), action] * (~mdp.terminal)[:, None]
        r_pi = np.where(mdp.terminal, 0.0, mdp.R[np.arange(S), action])
        return P_pi, r_pi
    P_pi = np.einsum("sa,sat->st", pi, mdp.P)
    r_pi = np.einsum("sa,sa->s", pi, mdp.R)
    return P_pi, r_pi


def check_terminates(mdp: TabularMDP, policy) -> None:
    """ValueError unless every state reaches a terminal state under `policy` (gamma = 1).

    With gamma = 1 the value of a state is finite only when the episode ends with
    probability 1. In a finite chain that holds exactly when a terminal state can be
    reached from every state, which a backward graph search decides.
    """
    pi = policy_matrix(mdp, policy)
    P_pi, _ = _policy_model(mdp, pi)
    edges = P_pi > 0
    reaches = mdp.terminal.copy()
    while True:
        grown = reaches | (edges & reaches[None, :]).any(axis=1)
        if np.array_equal(grown, reaches):
            break
        reaches = grown
    never = np.flatnonzero(~reaches)
    if never.size:
        names = ", ".join(mdp.state_name(s) for s in never[:10])
        more = f" and {never.size - 10} more" if never.size > 10 else ""
        raise ValueError(
            f"with gamma = 1 this policy never terminates from states {names}{more}: their "
            "returns are infinite sums with no finite value. Use gamma < 1, or a policy that "
            "reaches a terminal state from every state")


# --- backups --------------------------------------------------------------------------------

def q_from_v(mdp: TabularMDP, V, gamma) -> np.ndarray:
    """q(s, a) = r(s, a) + gamma sum_s' p(s' | s, a) V(s') (S&B eq. 4.6), shape (S, A).

    Terminal states get q = 0 for every action; invalid actions get -inf.
    """
    _check_mdp(mdp)
    gamma = check_gamma(gamma)
    V = np.asarray(V, dtype=float)
    if V.shape != (mdp.n_states,):
        raise ValueError(f"V must have shape ({mdp.n_states},), got {V.shape}")
    V = np.where(mdp.terminal, 0.0, V)
    S, A = mdp.n_states, mdp.n_actions
    Q = mdp.R + gamma * (mdp.P.reshape(S * A, S) @ V).reshape(S, A)
    Q[~mdp.valid] = -np.inf
    Q[mdp.terminal] = 0.0
    return Q


def bellman_expectation_backup(mdp: TabularMDP, V, policy, gamma) -> np.ndarray:
    """One synchronous sweep of S&B eq. 4.5: V'(s) = sum_a pi(a|s) q_V(s, a)."""
    pi = policy_matrix(mdp, policy)  # zero on invalid actions, whose q is -inf
    Q = np.where(mdp.valid, q_from_v(mdp, V, gamma), 0.0)
    return (pi * Q).sum(axis=1)


def bellman_optimality_backup(mdp: TabularMDP, V, gamma) -> np.ndarray:
    """One synchronous sweep of S&B eq. 4.10: V'(s) = max_a q_V(s, a) (0 at terminals)."""
    return q_from_v(mdp, V, gamma).max(axis=1)


def greedy_policy(mdp: TabularMDP, Q, current=None, tol=1e-9) -> np.ndarray:
    """The greedy policy pi'(s) = argmax_a Q[s, a] among valid actions (S&B section 4.2).

    Ties (q-values within `tol` of the best) go to the lowest action index, except that an
    action of `current` whose q-value is within `tol` of the best is kept: policy iteration
    then stops instead of switching forever between equally good actions (S&B Exercise 4.4).
    Terminal states get action 0.
    """
    _check_mdp(mdp)
    Q = np.asarray(Q, dtype=float)
    if Q.shape != (mdp.n_states, mdp.n_actions):
        raise ValueError(f"Q must have shape ({mdp.n_states}, {mdp.n_actions}), got {Q.shape}")
    Q = np.where(mdp.valid, Q, -np.inf)
    # the first action within tol of the best: a tie stays a tie whatever the last bits of
    # the floating-point sums (which differ between CPUs and BLAS builds)
    best = (Q >= Q.max(axis=1, keepdims=True) - tol).argmax(axis=1)
    if current is not None:
        current = np.asarray(current, dtype=int)
        if current.shape != (mdp.n_states,):
            raise ValueError(f"current must be a deterministic policy of shape "
                             f"({mdp.n_states},), got {current.shape}")
        states = np.arange(mdp.n_states)
        keep = Q[states, current] >= Q[states, best] - tol
        best = np.where(keep, current, best)
    best[mdp.terminal] = 0
    return best


# --- policy evaluation ----------------------------------------------------------------------

def iterative_policy_evaluation(mdp: TabularMDP, policy, gamma, theta=1e-10, in_place=False,
                                V0=None, max_iterations=100_000,
                                keep_history=False) -> PolicyEvaluation:
    """Iterative policy evaluation, S&B 2nd ed., section 4.1 (boxed algorithm).

    Repeats the expectation backup V(s) <- sum_a pi(a|s) [r(s, a) + gamma sum_s' p(s'|s, a)
    V(s')] until the largest change in a sweep is below `theta`. Synchronous
    (``in_place=False``) computes the new V from the old one for all states at once, as a
    matrix product; in place (the box's version) overwrites V(s) state by state, so later
    states in the sweep already see the new values (it usually needs fewer sweeps).
    """
    _check_mdp(mdp)
    gamma = check_gamma(gamma)
    theta = _check_positive("theta", theta)
    max_iterations = _check_count("max_iterations", max_iterations)
    pi = policy_matrix(mdp, pi_input := policy)
    if gamma == 1.0:
        check_terminates(mdp, pi_input)
    P_pi, r_pi = _policy_model(mdp, pi)
    live = ~mdp.terminal
    V = _start_values(mdp, V0)
    V[~live] = 0.0
    history = [V.copy()] if keep_history else []
    deltas = []
    live_states = np.flatnonzero(live)
    for sweep in range(1, max_iterations + 1):
        if in_place:
            delta = 0.0
            for s in live_states:
                v = r_pi[s] + gamma * P_pi[s] @ V
                delta = max(delta, abs(v - V[s]))
                V[s] = v
        else:
            new = np.where(live, r_pi + gamma * (P_pi @ V), 0.0)
            delta = float(np.max(np.abs(new - V))) if new.size else 0.0
            V = new
        deltas.append(float(delta))
        if keep_history:
            history.append(V.copy())
        if delta < theta:
            return PolicyEvaluation(V, q_from_v(mdp, V, gamma), sweep,
                                    "in place" if in_place else "synchronous", history, deltas)
    raise ConvergenceError(f"iterative policy evaluation did not reach theta = {theta} in "
                           f"{max_iterations} sweeps (last change {deltas[-1]:.3g}): raise "
                           "max_iterations or theta, or use the exact linear solve")


def exact_policy_evaluation(mdp: TabularMDP, policy, gamma) -> PolicyEvaluation:
    """v_pi from the Bellman equation as a linear system (S&B eq. 4.4 for every state).

    Solves (I - gamma P_pi) v = r_pi over the non-terminal states (terminal values are 0).
    With gamma = 1 the system is singular unless the policy terminates from every state,
    which is checked first.
    """
    _check_mdp(mdp)
    gamma = check_gamma(gamma)
    pi = policy_matrix(mdp, policy)
    if gamma == 1.0:
        check_terminates(mdp, policy)
    P_pi, r_pi = _policy_model(mdp, pi)
    live = np.flatnonzero(~mdp.terminal)
    V = np.zeros(mdp.n_states)
    if live.size:
        system = np.eye(live.size) - gamma * P_pi[np.ix_(live, live)]
        V[live] = np.linalg.solve(system, r_pi[live])
    return PolicyEvaluation(V, q_from_v(mdp, V, gamma), 0, "linear solve")


def policy_evaluation(mdp: TabularMDP, policy, gamma, method="exact", **kwargs):
    """v_pi of `policy`: ``method="exact"`` (linear solve) or ``"iterative"``.

    Returns a `PolicyEvaluation` (fields ``V``, ``Q``, ``iterations``, ...); `kwargs` go to
    `iterative_policy_evaluation` (theta, in_place, V0, max_iterations, keep_history).
    """
    if method == "exact":
        if kwargs:
            raise ValueError(f"the exact solve takes no options, got {sorted(kwargs)}")
        return exact_policy_evaluation(mdp, policy, gamma)
    if method == "iterative":
        return iterative_policy_evaluation(mdp, policy, gamma, **kwargs)
    raise ValueError(f"method must be 'exact' or 'iterative', got {method!r}")


# --- control --------------------------------------------------------------------------------

def _first_valid_policy(mdp):
    policy = np.argmax(mdp.valid, axis=1)
    policy[mdp.terminal] = 0
    return policy


def policy_iteration(mdp: TabularMDP, gamma, policy=None, evaluation="exact", theta=1e-10,
                     in_place=False, max_iterations=1000, tol=1e-9) -> PolicyIterationResult:
    """Policy iteration, S&B 2nd ed., section 4.3 (boxed algorithm).

    From `policy` (default: the first valid action in every state) alternate
    1. policy evaluation: v_pi by a linear solve (``evaluation="exact"``) or by
       iterative evaluation to `theta`, started from the previous value function;
    2. policy improvement: pi'(s) = argmax_a q_pi(s, a), keeping pi(s) where it is within
       `tol` of the best (so ties cannot make it cycle);
    until the policy is stable. Returns every pi_k and v_{pi_k} for plots.
    """
    _check_mdp(mdp)
    gamma = check_gamma(gamma)
    max_iterations = _check_count("max_iterations", max_iterations)
    if evaluation == "iterative":
        theta = _check_positive("theta", theta)
    if evaluation not in ("exact", "iterative"):
        raise ValueError(f"evaluation must be 'exact' or 'iterative', got {evaluation!r}")
    policy = _first_valid_policy(mdp) if policy is None else np.asarray(policy)
    if policy.shape != (mdp.n_states,):
        raise ValueError(f"policy iteration starts from a deterministic policy of shape "
                         f"({mdp.n_states},), got shape {policy.shape}")
    policy_matrix(mdp, policy)  # checks integers, range and validity (before any cast)
    policy = policy.astype(int)
    policy[mdp.terminal] = 0  # irrelevant there; as greedy_policy writes it
    policies, values, sweeps = [], [], []
    V = None
    for _ in range(max_iterations):
        if evaluation == "exact":
            result = exact_policy_evaluation(mdp, policy, gamma)
        else:
            result = iterative_policy_evaluation(mdp, policy, gamma, theta=theta,
                                                 in_place=in_place, V0=V)
        V, Q = result.V, result.Q
        policies.append(policy.copy())
        values.append(V.copy())
        sweeps.append(result.iterations)
        new_policy = greedy_policy(mdp, Q, current=policy, tol=tol)
        if np.array_equal(new_policy, policy):
            return PolicyIterationResult(V, Q, policy, policies, values, len(policies) - 1,
                                         len(policies), sweeps)
        policy = new_policy
    raise ConvergenceError(f"policy iteration did not find a stable policy in "
                           f"{max_iterations} improvements: raise max_iterations")


def value_iteration(mdp: TabularMDP, gamma, theta=1e-8, V0=None, max_iterations=100_000,
                    sweeps=None, keep_history=True) -> ValueIterationResult:
    """Value iteration, S&B 2nd ed., section 4.4 (boxed algorithm), synchronous.

    V_{k+1}(s) = max_a [r(s, a) + gamma sum_s' p(s' | s, a) V_k(s')] for all s at once,
    from `V0` (default 0), until max_s |V_{k+1}(s) - V_k(s)| < `theta`; the policy is
    greedy with respect to the last V. With ``sweeps=n`` it does exactly n sweeps and
    stops (to show V_1, V_2, ... by hand-computation size), converged or not.
    `history` holds V_0 .. V_k and `policies` the greedy policy of each V_k (k >= 1) when
    `keep_history` is set.
    """
    _check_mdp(mdp)
    gamma = check_gamma(gamma)
    theta = _check_positive("theta", theta)
    max_iterations = _check_count("max_iterations", max_iterations)
    if sweeps is not None:
        sweeps = _check_count("sweeps", sweeps)
    V = _start_values(mdp, V0)
    V[mdp.terminal] = 0.0
    history = [V.copy()] if keep_history else []
    policies, deltas = [], []
    limit = sweeps if sweeps is not None else max_iterations
    converged = False
    for _ in range(limit):
        Q = q_from_v(mdp, V, gamma)
        new = Q.max(axis=1)
        deltas.append(float(np.max(np.abs(new - V))))
        V = new
        if keep_history:
            history.append(V.copy())
            policies.append(greedy_policy(mdp, Q))
        if deltas[-1] < theta:
            converged = True
            if sweeps is None:
                break
    else:
        if sweeps is None:
            raise ConvergenceError(
                f"value iteration did not reach theta = {theta} in {max_iterations} sweeps "
                f"(last change {deltas[-1]:.3g}). With gamma = 1 values can grow without "
                "bound when some policy never terminates: use gamma < 1, or raise "
                "max_iterations")
    Q = q_from_v(mdp, V, gamma)
    return ValueIterationResult(V, Q, greedy_policy(mdp, Q), history, policies, deltas,
                                len(deltas), converged)


def asynchronous_value_iteration(mdp: TabularMDP, gamma, states, V0=None) -> np.ndarray:
    """Asynchronous value iteration, S&B 2nd ed., section 4.5: back up states one at a time.

    For each s in `states` (any sequence of state numbers, in any order, repeats allowed),
    in place:  V(s) <- max_a [r(s, a) + gamma sum_s' p(s' | s, a) V(s')],
    so every backup already uses the newest values of the other states. Terminal states
    keep the value 0. With gamma < 1 (or when every policy terminates) V converges to v*
    as long as every state keeps being backed up. Returns V after the last backup.
    """
    _check_mdp(mdp)
    gamma = check_gamma(gamma)
    V = _start_values(mdp, V0)
    V[mdp.terminal] = 0.0
    for s in np.asarray(states, dtype=int).ravel():
        if not 0 <= s < mdp.n_states:
            raise ValueError(f"state {s} is not a state number 0..{mdp.n_states - 1}")
        if mdp.terminal[s]:
            continue
        q = mdp.R[s] + gamma * (mdp.P[s] @ V)
        V[s] = q[mdp.valid[s]].max()
    return V


def finite_horizon_value_iteration(mdp: TabularMDP, horizon, gamma=1.0) -> FiniteHorizonResult:
    """Backward induction: the best policy for exactly `horizon` steps (or fewer if it ends).

    With V[horizon] = 0 and, for t = horizon-1 down to 0,
        Q[t, s, a] = r(s, a) + gamma sum_s' p(s' | s, a) V[t+1, s'],   V[t, s] = max_a Q[t, s, a]
    The optimal policy is time-dependent: near the horizon it may act differently from the
    stationary optimum. This is the right model of an environment with a time limit, such
    as FrozenLake-v1 under ``gym.make`` (truncated after 100 steps): ``V[0, start]`` is the
    best success probability reachable within the limit.
    """
    _check_mdp(mdp)
    gamma = check_gamma(gamma)
    S, A = mdp.n_states, mdp.n_actions
    per_step = 8 * S * (A + 1) + 8 * S  # Q[t], V[t] (float64) and policy[t] (int64)
    longest = max(1, FINITE_HORIZON_BYTES // per_step)
    horizon = validate.integer(
        "horizon", horizon, low=0, high=longest,
        fix=f"the tables V, Q and policy of {S} states x {A} actions stay under "
            f"{FINITE_HORIZON_BYTES // 2**20} MiB (dp.FINITE_HORIZON_BYTES) up to {longest} "
            f"steps; past the steps value iteration needs to converge the first steps' "
            f"policy no longer changes: use value_iteration for the stationary optimum")
    V = np.zeros((horizon + 1, S))
    Q = np.zeros((horizon, S, A))
    policy = np.zeros((horizon, S), dtype=int)
    for t in range(horizon - 1, -1, -1):
        Q[t] = q_from_v(mdp, V[t + 1], gamma)
        V[t] = Q[t].max(axis=1)
        policy[t] = greedy_policy(mdp, Q[t])
    return FiniteHorizonResult(V, Q, policy, horizon, gamma)
