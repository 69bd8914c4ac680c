"""The tabular MDP type of units 02-03, and converters from Gymnasium's toy-text models.

A finite MDP (S&B 2nd ed., section 3.1) with ``S`` states and ``A`` actions is stored as
arrays, so that the dynamic-programming functions in `rlcourse.dp` work on every state at
once:

    P[s, a, s']   probability of the next state s' after action a in state s
    R[s, a]       expected reward of that step, r(s, a) = sum_{s', r} p(s', r | s, a) r
    terminal[s]   True for terminal states: an episode ends on entering one, and its value
                  is 0 by definition (nothing more is ever received)
    valid[s, a]   False for actions that are not allowed in s (Jack cannot move cars he
                  does not have); DP never chooses them

Only the rows that matter are checked and used: those of non-terminal states and valid
actions. Each of those rows must be a probability distribution (non-negative, summing to 1).
The rows of terminal states and invalid actions are ignored; converters store self-loops
with reward 0 there, so that every row of P is a distribution.

``from_gymnasium(env)`` reads the ``P`` dictionary that FrozenLake-v1, CliffWalking-v1 and
Taxi-v4 expose (``env.unwrapped.P[s][a]`` is a list of ``(probability, next_state, reward,
terminated)`` tuples).

    >>> import gymnasium as gym
    >>> mdp = from_gymnasium(gym.make("FrozenLake-v1"))
    >>> mdp.n_states, mdp.n_actions, int(mdp.terminal.sum())
    (16, 4, 5)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["MDPError", "TabularMDP", "from_gymnasium", "from_outcomes"]

ROW_SUM_ATOL = 1e-9


class MDPError(ValueError):
    """An MDP whose arrays are inconsistent; the message names the problem and the fix."""


@dataclass
class TabularMDP:
    """A finite MDP as arrays: ``P[s, a, s']``, ``R[s, a]``, ``terminal[s]``, ``valid[s, a]``.

    `terminal` defaults to no terminal state and `valid` to every action valid. Optional
    `state_names` and `action_names` label tables and plots; optional `initial` is the
    start-state distribution (S,), for the expected return of a whole episode. The arrays are converted to
    float (P, R) and bool (terminal, valid) and checked on construction; an inconsistent
    MDP raises `MDPError` saying which state and action is wrong.
    """

    P: np.ndarray
    R: np.ndarray
    terminal: np.ndarray | None = None
    valid: np.ndarray | None = None
    state_names: list | None = None
    action_names: list | None = None
    initial: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        self.P = np.asarray(self.P, dtype=float)
        self.R = np.asarray(self.R, dtype=float)
        if self.P.ndim != 3 or self.P.shape[0] != self.P.shape[2]:
            raise MDPError(f"P must have shape (S, A, S) with P[s, a, s'] the probability of "
                           f"s' after a in s; got shape {self.P.shape}")
        S, A = self.P.shape[:2]
        if self.R.shape != (S, A):
            raise MDPError(f"R must have shape (S, A) = ({S}, {A}) to match P of shape "
                           f"{self.P.shape}; got shape {self.R.shape}")
        self.terminal = (np.zeros(S, dtype=bool) if self.terminal is None
                         else np.asarray(self.terminal))
        if self.terminal.shape != (S,):
            raise MDPError(f"terminal must have one flag per state, shape ({S},); got shape "
                           f"{self.terminal.shape}")
        self.terminal = self.terminal.astype(bool)
        self.valid = (np.ones((S, A), dtype=bool) if self.valid is None
                      else np.asarray(self.valid))
        if self.valid.shape != (S, A):
            raise MDPError(f"valid must have one flag per state-action pair, shape ({S}, {A}); "
                           f"got shape {self.valid.shape}")
        self.valid = self.valid.astype(bool)
        for name, size in (("state_names", S), ("action_names", A)):
            names = getattr(self, name)
            if names is not None:
                names = list(names)
                if len(names) != size:
                    raise MDPError(f"{name} has {len(names)} entries but the MDP has {size}")
                setattr(self, name, names)
        if self.initial is not None:
            self.initial = np.asarray(self.initial, dtype=float)
            if self.initial.shape != (S,):
                raise MDPError(f"initial must be a distribution over the {S} states, shape "
                               f"({S},); got shape {self.initial.shape}")
            if np.any(self.initial < 0) or not np.isclose(self.initial.sum(), 1.0):
                raise MDPError(f"initial must be non-negative and sum to 1, got sum "
                               f"{self.initial.sum():.6g}")
        self.validate()

    # --- sizes and names ---------------------------------------------------------------------

    @property
    def n_states(self) -> int:
        return self.P.shape[0]

    @property
    def n_actions(self) -> int:
        return self.P.shape[1]

    @property
    def active(self) -> np.ndarray:
        """``valid[s, a]`` and s is not terminal: the rows of P and R that DP uses."""
        return self.valid & ~self.terminal[:, None]

    def state_name(self, s) -> str:
        return str(self.state_names[s]) if self.state_names is not None else str(int(s))

    def action_name(self, a) -> str:
        return str(self.action_names[a]) if self.action_names is not None else str(int(a))

    def __repr__(self):
        return (f"TabularMDP(states={self.n_states}, actions={self.n_actions}, "
                f"terminal={int(self.terminal.sum())}, "
                f"invalid pairs={int((~self.valid).sum())})")

    # --- checks ------------------------------------------------------------------------------

    def validate(self) -> "TabularMDP":
        """Raise `MDPError` unless every used row of P is a distribution; return self."""
        P, R = self.P, self.R
        sums = P.sum(axis=2)  # NaN or inf anywhere in a row makes its sum non-finite
        if not np.all(np.isfinite(sums)):
            s, a, s2 = np.argwhere(~np.isfinite(P))[0]
            raise MDPError(f"P[{s}, {a}, {s2}] = {P[s, a, s2]} is not a finite number")
        if not np.all(np.isfinite(R)):
            s, a = np.argwhere(~np.isfinite(R))[0]
            raise MDPError(f"R[{s}, {a}] = {R[s, a]} is not a finite number")
        if P.size and P.min() < 0:
            s, a, s2 = np.argwhere(P < 0)[0]
            raise MDPError(f"P[{s}, {a}, {s2}] = {P[s, a, s2]:.6g} is negative: probabilities "
                           "must be >= 0")
        active = self.active
        bad = active & ~np.isclose(sums, 1.0, rtol=0.0, atol=ROW_SUM_ATOL)
        if np.any(bad):
            s, a = np.argwhere(bad)[0]
            raise MDPError(
                f"P[{s}, {a}, :] sums to {sums[s, a]:.12g}, not 1 ({int(bad.sum())} such rows): "
                f"each row of a non-terminal state's valid action must be a probability "
                "distribution over next states. Keep the tail mass (for example P(X >= n) of "
                "a Poisson), mark the action invalid, or the state terminal")
        stuck = ~self.terminal & ~self.valid.any(axis=1)
        if np.any(stuck):
            s = int(np.flatnonzero(stuck)[0])
            raise MDPError(f"state {self.state_name(s)} is not terminal but has no valid "
                           "action: allow one action or mark the state terminal")
        return self


# --- Gymnasium toy-text models --------------------------------------------------------------

def from_gymnasium(env_or_P, n_states=None, n_actions=None, initial=None) -> TabularMDP:
    """The TabularMDP of a Gymnasium toy-text environment (FrozenLake, CliffWalking, Taxi).

    `env_or_P` is an environment (wrapped or not) whose unwrapped form has ``P``, or the
    dictionary ``P`` itself: ``P[s][a]`` is a list of ``(probability, next_state, reward,
    terminated)``. Outcomes with the same next state are added up; rewards become expected
    rewards ``R[s, a] = sum p * r``.

    A state is terminal when some step enters it with ``terminated=True`` (FrozenLake's
    holes and goal, CliffWalking's goal, Taxi's states with the passenger delivered).
    Gymnasium still lists moves out of terminal states; they are replaced by self-loops
    with reward 0, since an episode never continues from there. The start distribution
    `initial` (default: the environment's ``initial_state_distrib``) is kept in
    ``mdp.initial``. Raises `MDPError` when, in a state reachable from the start,
    ``terminated`` is not a property of the next state alone (then no Markov terminal set
    exists). Taxi lists states that no episode reaches (the passenger already at the
    destination, the taxi elsewhere); steps from those are not checked.

    The time limit of ``gym.make`` (100 or 200 steps for FrozenLake, 200 for Taxi) is not
    part of the MDP: use `rlcourse.dp.finite_horizon_value_iteration` for it.
    """
    P_dict = env_or_P
    name = None
    if not isinstance(env_or_P, dict):
        unwrapped = getattr(env_or_P, "unwrapped", env_or_P)
        P_dict = getattr(unwrapped, "P", None)
        if not isinstance(P_dict, dict):
            raise MDPError(f"{type(unwrapped).__name__} has no transition dictionary P: "
                           "from_gymnasium reads toy-text environments such as FrozenLake-v1, "
                           "CliffWalking-v1 and Taxi-v4")
        spec = getattr(env_or_P, "spec", None)
        name = spec.id if spec is not None else type(unwrapped).__name__
        if initial is None:
            initial = getattr(unwrapped, "initial_state_distrib", None)
    S = n_states if n_states is not None else len(P_dict)
    if S == 0:
        raise MDPError("the transition dictionary P is empty")
    A = n_actions if n_actions is not None else max(len(P_dict[s]) for s in P_dict)
    P = np.zeros((S, A, S))
    R = np.zeros((S, A))
    valid = np.zeros((S, A), dtype=bool)
    outcomes = []  # (s, next_state, terminated) for the terminal-set check
    for s, actions in P_dict.items():
        if not 0 <= s < S:
            raise MDPError(f"state {s} in P is outside 0..{S - 1}")
        for a, transitions in actions.items():
            if not 0 <= a < A:
                raise MDPError(f"action {a} of state {s} is outside 0..{A - 1}")
            for item in transitions:
                if len(item) != 4:
                    raise MDPError(f"P[{s}][{a}] holds {item!r}; expected (probability, "
                                   "next_state, reward, terminated)")
                p, s2, r, done = item
                if isinstance(s2, (bool, np.bool_)) or not isinstance(s2, (int, np.integer)) \
                        or not 0 <= s2 < S:
                    raise MDPError(f"P[{s}][{a}] leads to next state {s2!r}, which is not a "
                                   f"state index 0..{S - 1} (a negative index would silently "
                                   "count from the end)")
                P[s, a, s2] += p
                R[s, a] += p * r
                valid[s, a] = True
                if p > 0:
                    outcomes.append((s, int(s2), bool(done)))
    outcomes = np.array(outcomes, dtype=int).reshape(-1, 3)
    terminal = np.zeros(S, dtype=bool)
    terminal[outcomes[outcomes[:, 2] == 1, 1]] = True
    # Check the steps of live states an episode can reach (terminal states do not move).
    reachable = np.ones(S, dtype=bool)
    if initial is not None:
        initial = np.asarray(initial, dtype=float)
        reachable = initial > 0
        edges = outcomes[~terminal[outcomes[:, 0]]]
        while True:
            grown = reachable.copy()
            grown[edges[reachable[edges[:, 0]], 1]] = True
            if np.array_equal(grown, reachable):
                break
            reachable = grown
    source_live = ~terminal[outcomes[:, 0]] & reachable[outcomes[:, 0]]
    mismatch = source_live & (outcomes[:, 2].astype(bool) != terminal[outcomes[:, 1]])
    if np.any(mismatch):
        s, s2, done = outcomes[np.flatnonzero(mismatch)[0]]
        raise MDPError(f"entering state {s2} from state {s} has terminated={bool(done)}, but "
                       f"other steps into {s2} disagree: termination must depend on the next "
                       "state alone for a tabular MDP with terminal states")
    P[terminal] = 0.0
    P[terminal, :, terminal.nonzero()[0]] = 1.0  # self-loops (rows are ignored by DP)
    R[terminal] = 0.0
    valid[terminal] = True
    return TabularMDP(P, R, terminal, valid, initial=initial,
                      info={"source": name} if name else {})


def from_outcomes(states, actions, outcomes, initial=None) -> TabularMDP:
    """A TabularMDP from a function listing what can happen, the way one designs an MDP.

    `states` and `actions` are lists of any labels (tuples, strings, numbers);
    ``outcomes(state, action)`` returns a list of ``(probability, next_state, reward,
    terminated)`` with labels for next states, as in Gymnasium's ``P`` dictionaries. An
    empty list marks the action invalid in that state. `initial` is a start state (label)
    or None. Terminal states are found as in `from_gymnasium`: the states entered with
    ``terminated=True``. `outcomes` is called for every state, terminal ones too; what it
    returns for a terminal state is ignored (the episode has ended there; an empty list is
    simplest).

        >>> coin = from_outcomes(["start", "done"], ["flip"],
        ...                      lambda s, a: [(0.5, "done", 1.0, True), (0.5, "start", 0.0, False)])
    """
    states, actions = list(states), list(actions)
    index = {state: i for i, state in enumerate(states)}
    if len(index) != len(states):
        raise MDPError("the list of states holds the same state twice")
    P_dict = {}
    entered_terminal = set()
    for i, state in enumerate(states):
        P_dict[i] = {}
        for a, action in enumerate(actions):
            listed = []
            for item in outcomes(state, action) or []:
                if len(item) != 4:
                    raise MDPError(f"outcomes({state!r}, {action!r}) gave {item!r}; expected "
                                   "(probability, next_state, reward, terminated)")
                p, nxt, r, done = item
                if nxt not in index:
                    raise MDPError(f"outcomes({state!r}, {action!r}) leads to {nxt!r}, which "
                                   "is not in the list of states")
                listed.append((float(p), index[nxt], float(r), bool(done)))
                if done:
                    entered_terminal.add(index[nxt])
            if listed:
                P_dict[i][a] = listed
    for i in entered_terminal:  # the episode ends there: what follows is never used
        P_dict[i] = {a: [(1.0, i, 0.0, True)] for a in range(len(actions))}
    start = None
    if initial is not None:
        if initial not in index:
            raise MDPError(f"initial state {initial!r} is not in the list of states")
        start = np.zeros(len(states))
        start[index[initial]] = 1.0
    mdp = from_gymnasium(P_dict, n_states=len(states), n_actions=len(actions), initial=start)
    mdp.state_names = [str(state) for state in states]
    mdp.action_names = [str(action) for action in actions]
    mdp.info["labels"] = states
    return mdp
