"""Exercise 04: Monte Carlo and TD prediction.

The student writes

* ``discounted_returns(rewards, gamma)``: the returns G_0 .. G_{T-1} of an episode;
* ``td0_update(V, state, reward, next_state, terminated, alpha, gamma)``: one TD(0) step
  (S&B eq. 6.2) in place, returning the TD error; no bootstrap from a terminal next state;
* ``predict(env, policy, method, n_episodes, alpha, gamma, initial_value, seed)``: the whole
  prediction loop, TD(0) online or constant-alpha every-visit MC (S&B eq. 6.1) at the end of
  each episode, returning V after every episode; a truncated episode is not terminated (TD
  bootstraps, MC completes its returns with V of the last state);
* ``batch_predict(episodes, n_states, method, alpha, gamma, theta)``: batch updating
  (S&B section 6.3) until the values stop changing.

The experiments: S&B Example 6.2's RMS errors on the random walk (TD below MC after 100
episodes) and Example 6.4's batch answer (V(A) = 0.75 for TD, 0 for MC).

`predict` is also compared, after every episode, with the box run on the same seed
(`_check_path`) on small slippery lakes whose time limits end episodes both ways; every-visit
MC may update an episode's steps in order, in reverse or together. A mismatch is matched
against the usual mistakes (`PATH_HINTS`) to say which one it looks like.
"""

import gymnasium as gym
import numpy as np

from rlcourse_machinery.grading.checks._tabular import (as_array, check_random_steps, check_table,
                                              check_td_errors, expect_table,
                                              expect_table_brief, number, numbers,
                                              random_steps)
from rlcourse_machinery.grading.core import Exercise, expect

EXERCISE = Exercise("04_mc_and_td_prediction", "Monte Carlo and TD prediction")
EXERCISE.library_equivalents("04.discounted_returns", "rlcourse.tabular.discounted_returns",
                             "rlcourse.tabular.mc_errors")
EXERCISE.library_equivalents("04.td0_update", "rlcourse.tabular.td0_update")
EXERCISE.library_equivalents("04.predict", "rlcourse.tabular.td0_prediction",
                             "rlcourse.tabular.mc_prediction")


# --- references (the check's own; the student's process never sees them) --------------------

def _returns(rewards, gamma):
    G, out = 0.0, []
    for r in reversed(list(rewards)):
        G = r + gamma * G
        out.append(G)
    return np.array(out[::-1])


def _td0(V, state, reward, next_state, terminated, alpha, gamma):
    target = reward if terminated else reward + gamma * V[next_state]
    delta = target - V[state]
    V[state] += alpha * delta
    return delta


def _batch(episodes, n_states, method, alpha, gamma, theta):
    V = np.zeros(n_states)
    for _ in range(100_000):
        increment = np.zeros(n_states)
        for states, rewards in episodes:
            G = _returns(rewards, gamma)
            for t in range(len(rewards)):
                terminal = t == len(rewards) - 1
                if method == "td":
                    target = rewards[t] + (0.0 if terminal else gamma * V[states[t + 1]])
                else:
                    target = G[t]
                increment[states[t]] += target - V[states[t]]
        V += alpha * increment
        if np.max(np.abs(alpha * increment)) <= theta:
            return V
    raise RuntimeError("the reference batch update did not converge")


# --- discounted_returns ------------------------------------------------------------------------

def _check_returns(discounted_returns, rewards, gamma, what):
    given = list(rewards)
    got = discounted_returns(given, gamma)
    expect(given == list(rewards), f"{what}: your function changed the list of rewards it "
           f"was given (now {numbers(given)}); compute the returns in a new array")
    got = as_array(got, what)
    expect_table_brief(got, _returns(rewards, gamma), f"{what} (rewards {numbers(rewards)}, "
                       f"gamma {number(gamma)}): G_0 .. G_{len(rewards) - 1}",
                       "Hint: G_t = R_{t+1} + gamma G_{t+1}, backwards from G_T = 0")


@EXERCISE.check("04.discounted_returns", points=1)
def driving_home_returns(discounted_returns):
    """the Driving Home times to go, 43, 38, 23, 13, 3 minutes"""
    _check_returns(discounted_returns, [5, 15, 10, 10, 3], 1.0, "Driving Home")


@EXERCISE.check("04.discounted_returns", points=1)
def discounts_later_rewards(discounted_returns):
    """with gamma = 0.5 the rewards 1, 0, 2, 4 give the returns 2, 2, 4, 4"""
    _check_returns(discounted_returns, [1.0, 0.0, 2.0, 4.0], 0.5, "discounting")


@EXERCISE.check("04.discounted_returns", points=1)
def edge_cases(discounted_returns):
    """whole-number rewards with gamma 0.9, one step, gamma 0 and 1, an episode of no steps"""
    got = as_array(discounted_returns([0, 0, 1], 0.9), "rewards [0, 0, 1], gamma 0.9")
    if got.shape == (3,) and np.allclose(got, [0, 0, 1]):
        expect(False, "rewards [0, 0, 1] (whole numbers), gamma 0.9: you returned [0, 0, 1], "
               "expected [0.81, 0.9, 1]: your array holds whole numbers only, so the "
               "discounted returns were cut to integers; make it a float array")
    _check_returns(discounted_returns, [0, 0, 1], 0.9, "whole-number rewards")
    _check_returns(discounted_returns, [2.5], 0.9, "a one-step episode")
    _check_returns(discounted_returns, [1.0, 2.0, 3.0], 0.0, "gamma 0 (each G_t is R_{t+1})")
    _check_returns(discounted_returns, [-1, -1, -1, -1], 1.0, "gamma 1")
    got = as_array(discounted_returns([], 0.9), "an episode of no steps (rewards [])")
    expect(got.size == 0, f"an episode of no steps (rewards []) has no returns; you returned "
           f"{numbers(got)}")


@EXERCISE.check("04.discounted_returns", points=1, hidden=True)
def other_episodes(discounted_returns):
    """random episodes of 1 to 30 steps, gamma 0 to 1, whole-number and sparse rewards"""
    rng = np.random.default_rng(404)
    for length, gamma in [(1, 0.9), (7, 0.9), (20, 0.99), (12, 0.0), (6, 0.5), (30, 1.0)]:
        rewards = np.round(rng.normal(size=length), 3).tolist()
        _check_returns(discounted_returns, rewards, gamma, f"a {length}-step episode")
    sparse = [0] * 9 + [1]
    _check_returns(discounted_returns, sparse, 0.95, "a 10-step episode, reward 1 at the end")
    whole = rng.integers(-3, 4, 8).tolist()
    _check_returns(discounted_returns, whole, 0.7, "an 8-step episode of whole-number rewards")


# --- td0_update ----------------------------------------------------------------------------------

TD_STEP = ([0.0, 2.0, 5.0], (0, -1.0, 2, False, 0.5, 0.9))
TD_TERMINAL = ([0.0, 2.0, 5.0], (0, -1.0, 2, True, 0.5, 0.9))
TD_STAY = ([0.0, 2.0, 5.0], (1, -1.0, 1, False, 0.5, 0.9))  # bumps into a wall: S' = S


@EXERCISE.check("04.td0_update", points=1)
def bootstraps_from_the_next_state(td0_update):
    """V = [0, 2, 5], step 0 -> 2 with reward -1, alpha 0.5, gamma 0.9: V[0] becomes 1.75"""
    check_table(td0_update, _td0, *TD_STEP, "a step to a non-terminal state",
                "Hint: the target is R + gamma V(S'); only V[state] changes, in place")


@EXERCISE.check("04.td0_update", points=1)
def no_bootstrap_from_a_terminal_state(td0_update):
    """a terminal next state counts as 0, whatever V holds for it"""
    check_table(td0_update, _td0, *TD_TERMINAL, "a step into a terminal state",
                "Hint: a terminal state is worth 0 by definition, so when terminated is "
                "True the target is R alone, not R + gamma V[next_state]")


@EXERCISE.check("04.td0_update", points=1)
def returns_the_td_error(td0_update):
    """the returned value is the TD error R + gamma V(S') - V(S), also when S' = S"""
    check_td_errors(td0_update, _td0, [(*TD_STEP, "a step to a non-terminal state"),
                                       (*TD_TERMINAL, "a step into a terminal state"),
                                       (*TD_STAY, "a step from state 1 back to state 1 "
                                        "(a wall; read V(S') before you change V(S))")])
    check_table(td0_update, _td0, *TD_STAY, "a step from state 1 back to state 1 (a wall)")


@EXERCISE.check("04.td0_update", points=2, hidden=True)
def random_td0_steps(td0_update):
    """random tables and steps, terminal or not, several alphas and gammas"""
    check_random_steps(td0_update, _td0, random_steps(44, 6, 7))


# --- predict: the random walk ------------------------------------------------------------------

WALK = dict(desc=["HFFSFFG"], is_slippery=False)   # H A B C D E G, start C
LEFT, RIGHT = 0, 2
TRUE_VALUES = np.arange(1, 6) / 6


def _walk(**kwargs):
    return gym.make("FrozenLake-v1", **WALK, **kwargs)


def _coin():
    policy = np.zeros((7, 4))
    policy[:, [LEFT, RIGHT]] = 0.5
    return policy


def _history(predict, method, n_episodes, alpha, seed, env=None, initial_value=0.5,
             gamma=1.0):
    env = _walk() if env is None else env
    got = predict(env, _coin(), method, n_episodes, alpha, gamma, initial_value, seed)
    what = f"predict(method={method!r}, n_episodes={n_episodes})"
    expect(got is not None, f"{what} returned None; return the array of values after each "
           "episode, shape (n_episodes + 1, n_states)")
    history = as_array(got, what)
    expect(history.shape == (n_episodes + 1, 7),
           f"{what} returned shape {history.shape}; expected ({n_episodes + 1}, 7): row 0 "
           "holds the initial values, row k the values after k episodes")
    return history


@EXERCISE.check("04.predict", points=1)
def starts_from_the_initial_values(predict):
    """row 0 is the initial values; row k holds V after k episodes"""
    for method in ("td", "mc"):
        history = _history(predict, method, 5, 0.1, seed=0)
        expect_table(history[0], np.full(7, 0.5), f"method {method!r}: row 0 (before any "
                     "episode)", "Hint: store a copy of V before the first episode, then a "
                     "copy after each one (V.copy(), not V itself)")
        expect(not np.allclose(history[5], history[0]), f"method {method!r}: after 5 "
               "episodes of the random walk V has not changed at all")


@EXERCISE.check("04.predict", points=1)
def td_changes_one_state_in_the_first_episode(predict):
    """TD(0), first episode: only the state next to the end moves, by alpha * (R - 0.5)"""
    for seed in (0, 1, 2, 3):
        history = _history(predict, "td", 1, 0.1, seed)
        changed = np.flatnonzero(~np.isclose(history[1], history[0]))
        expect(len(changed) == 1 and changed[0] in (1, 5),
               f"seed {seed}: after the first TD(0) episode the states {changed.tolist()} "
               "changed; only the last state before the end (A or E) can have changed, "
               "since every other target R + V(S') equals 0 + 0.5. Hint: when terminated "
               "is True the target is the reward alone (the terminal state is worth 0, "
               "whatever V holds for it)")
        s = changed[0]
        want = 0.5 + 0.1 * ((1.0 if s == 5 else 0.0) - 0.5)
        expect(np.isclose(history[1, s], want), f"seed {seed}: V of state {s} after the "
               f"first episode is {number(history[1, s])}, expected {number(want)}. Hint: the "
               "last step's target is its reward alone (1 at the right end, 0 at the left): "
               "the terminal state is worth 0, whatever V holds for it")


@EXERCISE.check("04.predict", points=1)
def mc_moves_every_visited_state_towards_the_return(predict):
    """constant-alpha MC, first episode: every visited state moves towards the same return"""
    for seed in (0, 1, 2, 3):
        change = np.diff(_history(predict, "mc", 1, 0.1, seed)[:2], axis=0)[0]
        moved = change[1:6][~np.isclose(change[1:6], 0)]
        expect(not np.isclose(change[3], 0), f"seed {seed}: after the first MC episode "
               "V(C), the start, has not changed; MC updates every state visited, "
               "at the end of the episode")
        expect(np.all(moved > 0) or np.all(moved < 0), f"seed {seed}: after the first MC "
               f"episode the changes of A..E are {numbers(change[1:6])}; with gamma = 1 and "
               "a reward only at the end, every visited state has the same return (1 or 0), "
               "so all must move the same way. Hint: the target is the return G_t, not the "
               "reward R_{t+1}")


def _rms(predict, method, alpha, seeds, n_episodes=100):
    return np.mean([np.sqrt(np.mean((_history(predict, method, n_episodes, alpha, s)[:, 1:6]
                                     - TRUE_VALUES) ** 2, axis=1)) for s in seeds], axis=0)


def _check_ordering(predict, seeds, td_alpha, mc_alpha, td_range, mc_range):
    td, mc = _rms(predict, "td", td_alpha, seeds), _rms(predict, "mc", mc_alpha, seeds)
    where = f"over {len(seeds)} runs (seeds {seeds[0]}..{seeds[-1]}) of 100 episodes"
    expect(td_range[0] <= td[-1] <= td_range[1], f"TD(0) with alpha = {td_alpha}: RMS error "
           f"after 100 episodes {number(td[-1])} {where}; a right TD(0) gives between "
           f"{td_range[0]} and {td_range[1]}")
    expect(mc_range[0] <= mc[-1] <= mc_range[1], f"MC with alpha = {mc_alpha}: RMS error "
           f"after 100 episodes {number(mc[-1])} {where}; a right constant-alpha MC gives "
           f"between {mc_range[0]} and {mc_range[1]}")
    expect(td[-1] < mc[-1] - 0.01, f"TD(0) should end clearly below MC (S&B Example 6.2): "
           f"TD {number(td[-1])}, MC {number(mc[-1])}")


@EXERCISE.check("04.predict", points=2)
def td_beats_mc_on_the_random_walk(predict):
    """S&B Example 6.2: after 100 episodes TD(0) (alpha 0.1) is below MC (alpha 0.02)"""
    _check_ordering(predict, list(range(20)), 0.1, 0.02, (0.035, 0.08), (0.06, 0.11))


def _check_one_step_time_limit(predict, method, episodes, alpha, seed):
    """With a time limit of one step every episode is truncated after a reward of 0 and
    every target is 0 + 0.5: V stays at 0.5."""
    history = _history(predict, method, episodes, alpha, seed=seed,
                       env=_walk(max_episode_steps=1))
    expect_table_brief(history[-1], np.full(7, 0.5), f"method {method!r}, alpha {alpha}, "
                       "a one-step time limit (every episode truncated, reward 0): V after "
                       f"{episodes} episodes", "Truncation is not termination: TD bootstraps "
                       "from V(S'), MC adds gamma^(T-t) V(S_T), so every target is 0 + 0.5")


@EXERCISE.check("04.predict", points=1)
def truncation_is_not_termination(predict):
    """with a one-step time limit every episode is truncated and nothing changes"""
    for method in ("td", "mc"):
        _check_one_step_time_limit(predict, method, 20, 0.5, seed=0)


def _predict_ref(env, policy, method, n_episodes, alpha, gamma, initial_value, seed,
                 variant=None, mc_order="forward"):
    """The box of the exercise text (and, for the hints, one mistake `variant`). Every-visit
    MC may update the steps of an episode in order, in reverse, or all from the V before
    the updates (`mc_order`): the text allows each reading."""
    rng = np.random.default_rng(seed)
    V = np.full(env.observation_space.n, float(initial_value))
    history = [V.copy()]
    for episode in range(n_episodes):
        if variant == "rng per episode":
            rng = np.random.default_rng(seed)
        first = episode == 0 or variant == "reset seed every episode"
        state, _ = env.reset(seed=seed if first else None)
        states, rewards, terminated = [state], [], False
        while True:
            action = rng.choice(len(policy[state]), p=policy[state])
            next_state, reward, terminated, truncated, _ = env.step(action)
            if variant == "truncation ends":
                terminated = terminated or truncated
            if method == "td" and variant != "td after episode":
                _td0(V, state, reward, next_state,
                     terminated and variant != "bootstraps from terminal", alpha, gamma)
            states.append(next_state)
            rewards.append(reward)
            state = next_state
            if terminated or truncated:
                break
        if method == "td" and variant == "td after episode":
            old = V.copy()
            for t in range(len(rewards)):
                last = terminated and t == len(rewards) - 1
                V[states[t]] += alpha * (rewards[t] + (0.0 if last else gamma * old[states[t + 1]])
                                         - old[states[t]])
        if method == "mc":
            G = _returns(rewards, gamma)
            if not terminated and variant != "no completion":
                power = np.arange(len(rewards), 0, -1) + (variant == "completion power")
                G = G + gamma ** power * V[state]
            steps = range(len(rewards))
            if mc_order == "together":
                old = V.copy()
                for t in steps:
                    V[states[t]] += alpha * (G[t] - old[states[t]])
            else:
                for t in (reversed(steps) if mc_order == "reverse" else steps):
                    target = {"G_0": G[0], "reward": rewards[t]}.get(variant, G[t])
                    V[states[t]] += alpha * (target - V[states[t]])
        history.append(V.copy())
    return np.array(history)


PATH_HINTS = {
    "bootstraps from terminal": "your TD values match targets R + gamma V(S') also when "
    "S' is terminal: then the target is R alone (a terminal state is worth 0)",
    "reward": "your MC values match targets R_{t+1}: MC moves V(S_t) towards the return G_t",
    "no completion": "your MC values match returns that are not completed after a "
    "truncation: add gamma^(T-t) V(S_T) to each G_t of a truncated episode",
    "reset seed every episode": "your values match a reset with the seed in every episode: "
    "env.reset(seed=seed) for the first episode only, env.reset() after",
    "rng per episode": "your values match default_rng(seed) made again in every episode: "
    "create rng once, before the first episode",
    "truncation ends": "your values match a loop that treats the time limit as termination: "
    "a truncated episode ended in an ordinary state (TD bootstraps from it, MC completes "
    "the returns with gamma^(T-t) V(S_T))",
    "completion power": "your MC completion uses one power of gamma too many: G_t + "
    "gamma^(T-t) V(S_T), T - t steps after S_t",
    "td after episode": "your TD values match errors computed from the V before the "
    "episode: TD(0) updates V after every step, and the next step sees the new values",
    "G_0": "your MC values match every state moved towards G_0: each step t has its own "
    "return G_t",
}


def _lake(desc, limit, **kwargs):
    return gym.make("FrozenLake-v1", desc=desc, max_episode_steps=limit, **kwargs)


def _random_policy(seed, n_states, n_actions=4):
    rng = np.random.default_rng(seed)
    policy = rng.random((n_states, n_actions)) + 0.2
    return policy / policy.sum(axis=1, keepdims=True)


def _check_path(predict, desc, limit, method, n_episodes, alpha, gamma, seed, what,
                initial_value=0.5, reward_schedule=(1, -1, -0.05)):
    """The student's V after every episode against the box, on a slippery lake `desc`
    with a `limit`-step time limit (episodes end both ways), the same seed and draws."""
    make = lambda: _lake(desc, limit, reward_schedule=reward_schedule)  # noqa: E731
    n_states = len(desc) * len(desc[0])
    policy = _random_policy(seed, n_states)
    args = (method, n_episodes, alpha, gamma, initial_value, seed)
    label = (f"{what}; {method!r}, {n_episodes} episodes, alpha {number(alpha)}, gamma "
             f"{number(gamma)}, seed {seed}")
    got = predict(make(), policy, *args)
    expect(got is not None, f"{label}: predict returned None; return the array of V after "
           "each episode")
    got = as_array(got, label, (n_episodes + 1, n_states))
    orders = ("forward", "reverse", "together") if method == "mc" else ("forward",)
    wants = [_predict_ref(make(), policy, *args, mc_order=order) for order in orders]
    if any(np.allclose(got, want, atol=1e-9) for want in wants):
        return
    want = wants[0]
    again = as_array(predict(make(), policy, *args), label)
    expect(np.array_equal(got, again), f"{label}: two calls with the same seed gave different "
           "values: draw every action from rng = np.random.default_rng(seed), never from "
           "np.random")
    if np.allclose(got, got[-1], atol=0) and n_episodes > 1:
        expect(False, f"{label}: every row of your history is the final V: append V.copy() "
               "after each episode, not V itself")
    rows = [k for k in range(n_episodes + 1)
            if not min(np.max(np.abs(got[k] - w[k])) for w in wants) <= 1e-9]
    k = rows[0]
    s = int(np.argmax(np.abs(got[k] - want[k])))
    hint = next((text for variant, text in PATH_HINTS.items()
                 if np.allclose(got, _predict_ref(make(), policy, *args, variant=variant),
                                atol=1e-9)),
                "draw each action with rng.choice(len(policy[state]), p=policy[state]), one "
                "draw per step, and update as the text says")
    expect(False, f"{label}: after episode {k} V[{s}] is {number(got[k, s])}, expected "
           f"{number(want[k, s])}. {hint[0].upper() + hint[1:]}")


SMALL_LAKE = ["SFF", "FHF", "FFG"]


@EXERCISE.check("04.predict", points=2)
def same_values_as_the_box_after_every_episode(predict):
    """a slippery 3x3 lake, a 6-step time limit, a random policy: V after every episode"""
    for method in ("td", "mc"):
        _check_path(predict, SMALL_LAKE, 6, method, 12, 0.3, 0.9, 3,
                    "slippery 3x3 lake, 6-step limit, -0.05 a step")


@EXERCISE.check("04.predict", points=2, hidden=True)
def ordering_on_other_runs(predict):
    """Example 6.2 on other runs and step sizes; other lakes, time limits, gammas (0.5, 1)"""
    for method in ("td", "mc"):
        _check_path(predict, ["SFFH", "FFFF", "HFGF"], 9, method, 15, 0.5, 1.0, 21,
                    "slippery 3x4 lake, goal at row 2, column 2, 9-step limit")
        _check_path(predict, ["FFS", "GHF"], 3, method, 10, 0.2, 0.5, 22, "slippery 2x3 "
                    "lake, start top right, 3-step limit, V0 = 0", initial_value=0.0)
    _check_ordering(predict, list(range(100, 120)), 0.05, 0.03, (0.02, 0.06), (0.07, 0.125))
    for seed in (40, 41, 42):
        history = _history(predict, "td", 1, 0.2, seed)
        changed = np.flatnonzero(~np.isclose(history[1], history[0]))
        expect(len(changed) == 1, f"seed {seed}: the first TD(0) episode changed the states "
               f"{changed.tolist()}")
    _check_one_step_time_limit(predict, "mc", 30, 0.3, seed=7)


# --- batch_predict: You are the predictor (S&B Example 6.4) --------------------------------------

A, B, END = 0, 1, 2
EXAMPLE_6_4 = [([A, B, END], [0.0, 0.0])] + [([B, END], [1.0])] * 6 + [([B, END], [0.0])]
# a batch with rewards along the way and a state visited twice in one episode
OTHER_BATCH = [([0, 1, 0, 2, 3], [1.0, -1.0, 2.0, 0.0]), ([1, 2, 3], [0.5, 1.0]),
               ([2, 0, 3], [0.0, 3.0])]


def _copy(episodes):
    return [(list(states), list(rewards)) for states, rewards in episodes]


def _batch_values(batch_predict, episodes, n_states, method, alpha=0.1, gamma=1.0,
                  theta=1e-10):
    given = _copy(episodes)
    got = batch_predict(given, n_states, method, alpha, gamma, theta)
    expect(given == _copy(episodes), "batch_predict changed the episodes it was given; "
           "only read them")
    return as_array(got, f"batch_predict(method={method!r})", (n_states,))


@EXERCISE.check("04.batch_predict", points=2)
def you_are_the_predictor(batch_predict):
    """S&B Example 6.4: batch TD says V(A) = 0.75, batch MC says V(A) = 0; V(B) = 0.75"""
    td = _batch_values(batch_predict, EXAMPLE_6_4, 3, "td")
    mc = _batch_values(batch_predict, EXAMPLE_6_4, 3, "mc")
    for name, V in (("td", td), ("mc", mc)):
        expect(np.isclose(V[B], 0.75, atol=1e-6), f"method {name!r}: V(B) = {number(V[B])}; "
               "six of the eight visits of B were followed by 1, so both methods give 0.75")
    expect(np.isclose(mc[A], 0.0, atol=1e-6), f"batch MC: V(A) = {number(mc[A])}; the one "
           "return observed from A is 0, and MC averages the returns observed")
    expect(np.isclose(td[A], 0.75, atol=1e-6), f"batch TD: V(A) = {number(td[A])}; A always "
           "moved to B with reward 0, so TD's answer is 0 + V(B) = 0.75. Hint: sweep the "
           "whole batch, add up the increments, apply them, and repeat until no value "
           "changes by more than theta")


@EXERCISE.check("04.batch_predict", points=1)
def rewards_along_the_way_and_revisits(batch_predict):
    """a batch with rewards on the way, a revisited state and gamma = 0.9"""
    for method in ("td", "mc"):
        got = _batch_values(batch_predict, OTHER_BATCH, 4, method, alpha=0.1, gamma=0.9)
        expect_table_brief(got, _batch(OTHER_BATCH, 4, method, 0.1, 0.9, 1e-12),
                           f"method {method!r}, episodes {OTHER_BATCH}, gamma 0.9", atol=1e-5,
                           hint="MC: the return G_t of every visit; TD: R + gamma V(S'), 0 "
                           "after the last step")


@EXERCISE.check("04.batch_predict", points=1)
def stops_when_the_values_stop_changing(batch_predict):
    """with theta = 0.01 it stops after the first sweep that changes no value by more"""
    for method in ("td", "mc"):
        got = _batch_values(batch_predict, EXAMPLE_6_4, 3, method, alpha=0.1, theta=0.01)
        expect_table(got, _batch(EXAMPLE_6_4, 3, method, 0.1, 1.0, 0.01), f"method "
                     f"{method!r}, Example 6.4's batch, alpha 0.1, theta 0.01", atol=1e-9,
                     hint="Stop after the first sweep in which no value changed by more "
                     "than theta (the largest |alpha * increment|); do not sweep a fixed "
                     "number of times")


@EXERCISE.check("04.batch_predict", points=2, hidden=True)
def random_batches(batch_predict):
    """random batches of random-walk episodes, several discounts"""
    rng = np.random.default_rng(64)
    for k, gamma in enumerate([1.0, 0.8, 0.95]):
        episodes = []
        for _ in range(int(rng.integers(3, 7))):
            s, states, rewards = 3, [3], []
            while 0 < s < 6:
                s += int(rng.choice([-1, 1]))
                states.append(s)
                rewards.append(float(s == 6))
            episodes.append((states, rewards))
        visits = np.bincount([s for states, _ in episodes for s in states[:-1]], minlength=7)
        alpha = float(np.round(0.5 / visits.max(), 4))   # small enough to converge
        for method in ("td", "mc"):
            got = _batch_values(batch_predict, episodes, 7, method, alpha=alpha, gamma=gamma)
            expect_table(got, _batch(episodes, 7, method, alpha, gamma, 1e-12),
                         f"random batch {k + 1}, method {method!r}", atol=1e-5)
