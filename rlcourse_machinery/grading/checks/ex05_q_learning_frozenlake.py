"""Exercise 05: Q-learning on FrozenLake.

The student writes

* ``q_learning_update(Q, state, action, reward, next_state, terminated, alpha, gamma)``: one
  Q-learning step (S&B eq. 6.8) in place, returning the TD error; the reward alone when the
  next state is terminal;
* ``q_learning(env, n_episodes, alpha, gamma, epsilon, seed, initial_value,
  bootstrap_terminal)``: S&B's Q-learning box end to end with their update and the
  library's ``policies.epsilon_greedy`` (written in exercise 01); ``alpha`` and ``epsilon``
  are numbers or one value per episode; ``bootstrap_terminal=True`` is the common mistake's
  line (it passes ``terminated=False`` to the update);
* ``greedy_return(env, Q, gamma)``: the discounted return of one greedy episode, which
  answers the student's "is the reward Q[state, action]?" with a number.

Experiments: greedy success of at least 0.70 on slippery 4x4 FrozenLake (the best possible
within the 100-step limit is 0.744), and the hole-state experiment (bootstrapping from
terminal states changes nothing with Q0 = 0 and ruins learning with optimistic Q0 = 1).
Tables that differ from the box's are matched against the usual mistakes (`LOOP_HINTS`:
SARSA's target, schedules off by one, the reset seed in every episode, ...) for the hint.
"""

import functools

import gymnasium as gym
import numpy as np

from rlcourse import dp, mdp, policies, tabular
from rlcourse_machinery.grading.checks._tabular import (as_array, check_random_steps, check_table,
                                              check_td_errors, check_terminal_step, expect_table,
                                              number, random_steps)
from rlcourse_machinery.grading.core import Exercise, expect

EXERCISE = Exercise("05_q_learning_frozenlake", "Q-learning on FrozenLake")
EXERCISE.library_equivalents("05.q_learning_update", "rlcourse.tabular.q_learning_update")
EXERCISE.library_equivalents("05.q_learning", "rlcourse.tabular.q_learning")
EXERCISE.library_equivalents("05.greedy_return", "rlcourse.tabular.greedy_path",
                             "rlcourse.tabular.evaluate")

L, D, R, U = 0, 1, 2, 3  # Gymnasium's FrozenLake numbering


# --- references (the check's own) ----------------------------------------------------------------

def _update(Q, state, action, reward, next_state, terminated, alpha, gamma):
    target = reward if terminated else reward + gamma * np.max(Q[next_state])
    delta = target - Q[state, action]
    Q[state, action] += alpha * delta
    return delta


def _q_learning(env, n_episodes, alpha, gamma, epsilon, seed, initial_value=0.0,
                bootstrap_terminal=False, variant=None):
    """S&B's box as the exercise states it (and, for the hints, one mistake `variant`)."""
    rng = np.random.default_rng(seed)
    alphas, epsilons = np.full(n_episodes, alpha, float), np.full(n_episodes, epsilon, float)
    Q = np.full((env.observation_space.n, env.action_space.n), float(initial_value))
    last = n_episodes - 1
    shift = {"alpha late": (-1, 0), "alpha early": (1, 0), "epsilon late": (0, -1),
             "epsilon early": (0, 1)}.get(variant, (0, 0))
    for episode in range(n_episodes + (variant == "one more episode")
                         - (variant == "one episode less")):
        a_k = alphas[min(max(episode + shift[0], 0), last)]
        e_k = epsilons[0 if variant == "first epsilon" else min(max(episode + shift[1], 0), last)]
        first = episode == 0 or variant == "reset seed every episode"
        state, _ = env.reset(seed=seed if first else None)
        action = policies.epsilon_greedy(Q[state], e_k, rng) if variant == "sarsa" else None
        while True:
            if variant != "sarsa":
                action = policies.epsilon_greedy(Q[state], e_k, rng)
            next_state, reward, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
            end = terminated or (variant == "truncation ends" and truncated)
            if variant == "sarsa":
                following = None if done else policies.epsilon_greedy(Q[next_state], e_k, rng)
                target = reward if end and not bootstrap_terminal else reward + gamma * (
                    np.max(Q[next_state]) if following is None else Q[next_state, following])
                Q[state, action] += a_k * (target - Q[state, action])
                action = following
            else:
                _update(Q, state, action, reward, next_state,
                        False if bootstrap_terminal else end, a_k, gamma)
            state = next_state
            if done:
                break
    return Q


LOOP_HINTS = {
    "reset seed every episode": "your table matches a loop that resets with the seed in every "
    "episode: env.reset(seed=seed) for episode 0 only, env.reset() after",
    "truncation ends": "your table matches a loop that passes terminated or truncated to the "
    "update: a truncated episode stopped in an ordinary state, so pass `terminated` only",
    "sarsa": "your table matches SARSA: the target of Q-learning is the max over the next "
    "actions, not the action the behaviour policy takes next",
    "alpha late": "your table matches alpha of the previous episode: episode k uses alpha[k]",
    "alpha early": "your table matches alpha of the next episode: episode k uses alpha[k]",
    "epsilon late": "your table matches epsilon of the previous episode: episode k uses "
    "epsilon[k]",
    "epsilon early": "your table matches epsilon of the next episode: episode k uses epsilon[k]",
    "first epsilon": "your table matches epsilon[0] in every episode: episode k uses epsilon[k]",
    "one more episode": "your table matches one episode too many: run exactly n_episodes",
    "one episode less": "your table matches one episode too few: run exactly n_episodes",
}


# --- q_learning_update ---------------------------------------------------------------------------

def _table():
    Q = np.zeros((4, 3))
    Q[2] = [1.0, 4.0, 2.0]
    Q[3] = [9.0, 9.0, 9.0]
    return Q


STEP = (0, 0, -1.0, 2, False, 0.5, 0.9)
INTO_TERMINAL = (1, 0, 1.0, 3, True, 0.5, 0.9)


@EXERCISE.check("05.q_learning_update", points=1)
def bootstraps_from_the_best_next_action(q_learning_update):
    """step 0 -> 2 with action 0, reward -1: the target is -1 + gamma * max Q[2] = -1 + 0.9 * 4"""
    check_table(q_learning_update, _update, _table(), STEP, "a step to a non-terminal state",
                "Hint: the target is reward + gamma * the LARGEST Q-value of next_state; "
                "only Q[state, action] changes, in place")


@EXERCISE.check("05.q_learning_update", points=1)
def no_bootstrap_from_a_terminal_state(q_learning_update):
    """a terminal next state is worth 0: the target is the reward alone"""
    check_terminal_step(q_learning_update, _update, _table(), INTO_TERMINAL)


@EXERCISE.check("05.q_learning_update", points=1)
def returns_the_td_error(q_learning_update):
    """the returned value is the TD error, target - Q[state, action]"""
    check_td_errors(q_learning_update, _update, [
        (_table(), STEP, "a step to a non-terminal state"),
        (_table(), INTO_TERMINAL, "a step into a terminal state")])


@EXERCISE.check("05.q_learning_update", points=2, hidden=True)
def random_q_steps(q_learning_update):
    """random tables and steps, terminal or not"""
    check_random_steps(q_learning_update, _update, random_steps(55, 6, 6, 4))


# --- q_learning: the loop ------------------------------------------------------------------------

def _lake(**kwargs):
    return gym.make("FrozenLake-v1", **kwargs)


def _run(q_learning, env, n_episodes, alpha, gamma, epsilon, seed, initial_value=0.0,
         bootstrap_terminal=False):
    got = q_learning(env, n_episodes, alpha, gamma, epsilon, seed, initial_value,
                     bootstrap_terminal)
    n_states, n_actions = env.observation_space.n, env.action_space.n
    return as_array(got, f"q_learning(n_episodes={n_episodes}, seed={seed}) must return the "
                    "table Q", (n_states, n_actions))


def _same_table(q_learning, env_kwargs, n_episodes, alpha, gamma, epsilon, seed, what):
    args = (n_episodes, alpha, gamma, epsilon, seed)
    got = _run(q_learning, _lake(**env_kwargs), *args)
    want = _q_learning(_lake(**env_kwargs), *args)
    if np.allclose(got, want, atol=1e-9):
        return
    again = _run(q_learning, _lake(**env_kwargs), *args)
    expect(np.array_equal(got, again), f"{what}: two calls with seed {seed} gave different "
           "tables: draw every random number from rng = np.random.default_rng(seed), never "
           "from np.random")
    hint = next((text for variant, text in LOOP_HINTS.items()
                 if np.allclose(got, _q_learning(_lake(**env_kwargs), *args, variant=variant),
                                atol=1e-9)),
                "With the same seed your loop must make the same draws as S&B's box: "
                "rng = default_rng(seed) once; in every step ONE call "
                "policies.epsilon_greedy(Q[state], epsilon, rng), then env.step, then your "
                "update with `terminated`")
    wrong = np.argwhere(~np.isclose(got, want, atol=1e-9))
    s, a = (int(i) for i in wrong[0])
    expect(False, f"{what}: Q after {n_episodes} episodes, seed {seed}: {len(wrong)} of "
           f"{got.size} entries differ, first Q[{s}, {a}] = {number(got[s, a])}, expected "
           f"{number(want[s, a])}. {hint[0].upper() + hint[1:]}")


@EXERCISE.check("05.q_learning", points=2)
def same_table_as_the_box(q_learning):
    """30 short episodes, alpha and epsilon one value per episode: the box's Q, same seed"""
    _same_table(q_learning, dict(is_slippery=False, reward_schedule=(1, 0, -0.01),
                                 max_episode_steps=3), 30, np.linspace(0.9, 0.3, 30), 0.9,
                np.linspace(0.5, 0.1, 30), 3, "the hand-built lake, 3-step limit, alpha "
                "0.9 to 0.3, epsilon 0.5 to 0.1")
    _same_table(q_learning, dict(reward_schedule=(1, -1, -0.05), max_episode_steps=12), 15,
                0.5, 0.9, 0.3, 5, "the slippery lake, -1 in a hole, a 12-step time limit")


@EXERCISE.check("05.q_learning", points=1)
def finds_the_six_step_path(q_learning):
    """500 episodes on the deterministic lake: the greedy path reaches the goal in 6 steps"""
    env = _lake(is_slippery=False)
    Q = _run(q_learning, env, 500, 0.5, 0.95, 0.1, 0)
    path = tabular.greedy_path(env, Q.argmax(axis=1), max_steps=30)
    expect(path.terminated and path.states[-1] == 15 and len(path) == 6,
           f"after 500 episodes (alpha 0.5, gamma 0.95, epsilon 0.1, seed 0) the greedy "
           f"path of your Q visits {path.states[:12]}; it should reach the goal 15 in 6 steps")


@EXERCISE.check("05.q_learning", points=1)
def truncation_is_not_termination(q_learning):
    """with a one-step time limit every episode is truncated: targets still look ahead"""
    env = _lake(is_slippery=False, reward_schedule=(1, 0, -1), max_episode_steps=1)
    Q = _run(q_learning, env, 200, 1.0, 0.9, 1.0, 0)
    expect_table(Q[0], [-1.9, -1.0, -1.0, -1.9], "one-step time limit, -1 per step, gamma "
                 "0.9, alpha 1, epsilon 1: Q[0] (LEFT, DOWN, RIGHT, UP) after 200 episodes",
                 "Every episode is truncated after one step, never terminated: LEFT and UP "
                 "bump into the wall and stay in state 0, so their target is -1 + 0.9 * "
                 "max Q[0] = -1.9. Pass `terminated`, not `terminated or truncated`, to the "
                 "update, and end the episode on either")


@EXERCISE.check("05.q_learning", points=1)
def uses_the_seed(q_learning):
    """the same seed gives the same table; another seed another table"""
    env = dict(is_slippery=False, reward_schedule=(1, 0, -0.01))
    a = _run(q_learning, _lake(**env), 20, 0.5, 0.9, 0.5, 7)
    b = _run(q_learning, _lake(**env), 20, 0.5, 0.9, 0.5, 7)
    expect(np.array_equal(a, b), "two calls with seed 7 gave different tables: draw every "
           "random number from rng = np.random.default_rng(seed), never from np.random")
    c = _run(q_learning, _lake(**env), 20, 0.5, 0.9, 0.5, 8)
    expect(not np.array_equal(a, c), "seeds 7 and 8 gave the same table: create the "
           "generator from the seed you are given")


SEED_LAKE = dict(is_slippery=False, reward_schedule=(1, 0, -0.01))  # the hand-built lake
V_START = -0.01 * sum(0.95 ** k for k in range(5)) + 0.95 ** 5      # 0.72854...


def _walk_end(env, Q):
    path = tabular.greedy_path(env, np.asarray(Q).argmax(axis=1), max_steps=30)
    return path.states[-1] if path.terminated else None


@EXERCISE.check("05.q_learning", points=2)
def the_hole_state_experiment(q_learning):
    """bootstrapping from holes changes nothing from Q0 = 0, and ruins learning from Q0 = 1"""
    args = (2000, 0.8, 0.95, 0.1, 0)
    env = _lake(**SEED_LAKE)
    plain = _run(q_learning, env, *args, initial_value=0.0)
    seeds_line = _run(q_learning, _lake(**SEED_LAKE), *args, initial_value=0.0,
                      bootstrap_terminal=True)
    expect(np.array_equal(plain, seeds_line), "from Q0 = 0, bootstrap_terminal=True should "
           "give exactly the table of the right rule (the holes' rows are never updated, so "
           "they stay 0), but yours differ: with bootstrap_terminal=True pass terminated=False "
           "to your update and change nothing else")
    optimistic = _run(q_learning, _lake(**SEED_LAKE), *args, initial_value=1.0)
    expect(_walk_end(env, optimistic) == 15, "from Q0 = 1 with the right rule the greedy "
           f"path should reach the goal; yours ends in {_walk_end(env, optimistic)}")
    expect(np.isclose(optimistic[0].max(), V_START, atol=1e-6), "from Q0 = 1 the value of "
           f"the start should converge to the optimum {number(V_START)}; yours is "
           f"{number(optimistic[0].max())}")
    broken = _run(q_learning, _lake(**SEED_LAKE), *args, initial_value=1.0,
                  bootstrap_terminal=True)
    end = _walk_end(env, broken)
    expect(end in (5, 7, 11, 12), "from Q0 = 1 with bootstrap_terminal=True the holes keep "
           "their value 1, so jumping in looks good and the greedy path should end in a hole "
           f"(5, 7, 11 or 12); yours ends in {end}")


def _success(q_learning, seed):
    n = 2000
    k = int(0.8 * n)
    alpha = np.concatenate([np.linspace(0.2, 0.01, k), np.full(n - k, 0.01)])
    env = _lake()
    Q = _run(q_learning, env, n, alpha, 0.99, 0.2, seed, initial_value=1.0)
    rate = tabular.evaluate(env, Q.argmax(axis=1), 10_000, seed=1000 + seed).success_rate
    expect(rate >= 0.70, f"slippery 4x4 lake, 2,000 episodes, seed {seed}: the greedy policy "
           f"of your Q reaches the goal in {rate:.1%} of 10,000 test episodes; at least 70% "
           "is expected (the best possible within 100 steps is 74.4%). A right Q-learning "
           "gets 73% here on every seed we tried")


@EXERCISE.check("05.q_learning", points=2)
def learns_the_slippery_lake(q_learning):
    """slippery 4x4: greedy success of at least 0.70 after 2,000 episodes (seed 0)"""
    _success(q_learning, 0)


@EXERCISE.check("05.q_learning", points=3, hidden=True)
def other_seeds_and_schedules(q_learning):
    """the slippery lake on other seeds; the same table as the box with schedules"""
    for seed in (1, 2):
        _success(q_learning, seed)
    _same_table(q_learning, {}, 40, np.linspace(0.5, 0.1, 40), 0.95, np.linspace(1, 0, 40),
                11, "the slippery lake, alpha and epsilon one value per episode")
    _same_table(q_learning, dict(desc=["FFFH", "SHFF", "FFFG", "HFFF"][::-1],
                                 reward_schedule=(1, -1, -0.02), max_episode_steps=20), 25,
                np.linspace(1.0, 0.2, 25), 0.99, 0.25, 12, "a slippery lake with its goal at "
                "row 1, column 3, 20-step limit, alpha 1 to 0.2")
    env = _lake(is_slippery=False, reward_schedule=(1, 0, -1), max_episode_steps=1)
    Q = _run(q_learning, env, 200, 1.0, 0.5, 1.0, 4)
    expect_table(Q[0], [-1.5, -1.0, -1.0, -1.5], "one-step time limit, gamma 0.5: Q[0]")


# --- greedy_return: "is the reward Q[state, action]?" --------------------------------------------

def _optimal_Q():
    return dp.value_iteration(mdp.from_gymnasium(_lake(**SEED_LAKE)), 0.95, theta=1e-12).Q


def _greedy_return(env, Q, gamma):
    state, _ = env.reset(seed=0)
    G, discount = 0.0, 1.0
    while True:
        state, reward, terminated, truncated, _ = env.step(int(np.argmax(Q[state])))
        G += discount * reward
        discount *= gamma
        if terminated or truncated:
            return G


def _check_return(greedy_return, env_kwargs, Q, gamma, what, hint):
    got = greedy_return(_lake(**env_kwargs), np.array(Q), gamma)
    expect(got is not None, f"{what}: greedy_return returned None; return the number G")
    want = _greedy_return(_lake(**env_kwargs), Q, gamma)
    try:
        value = float(np.asarray(got, dtype=float))
    except (TypeError, ValueError):
        expect(False, f"{what}: return one number, got {type(got).__name__}")
    expect(np.isclose(value, want, atol=1e-9), f"{what}: you returned {number(value)}, "
           f"expected {number(want)}. {hint}")


@EXERCISE.check("05.greedy_return", points=1)
def return_of_the_optimal_path(greedy_return):
    """the optimal Q of the hand-built lake: its path is worth 0.7285, and so is Q[0].max()"""
    _check_return(greedy_return, SEED_LAKE, _optimal_Q(), 0.95, "the hand-built lake with "
                  "the optimal Q, gamma 0.95", "Follow argmax Q[state] from env.reset(seed=0) "
                  "and add up gamma^t R_{t+1}: six steps of -0.01, -0.01, ..., +1")


@EXERCISE.check("05.greedy_return", points=1)
def a_table_is_not_the_rewards(greedy_return):
    """a made-up table whose greedy policy walks into the wall: the time limit ends it"""
    Q = np.zeros((16, 4))
    Q[0, L] = 5.0   # a value that no reward sequence supports
    _check_return(greedy_return, SEED_LAKE, Q, 0.95, "Q = 0 except Q[0, LEFT] = 5, gamma 0.95",
                  "LEFT bumps into the wall (-0.01) until the 100-step limit: G = -0.01 (1 + "
                  "0.95 + ... + 0.95^99). The rewards come from env.step, not from Q")


@functools.lru_cache(maxsize=1)
def _slippery_Q():
    """q* of the slippery 4x4 lake with -0.01 a step: long episodes of varied length."""
    return dp.value_iteration(mdp.from_gymnasium(_lake(reward_schedule=(1, 0, -0.01))), 0.99,
                              theta=1e-10).Q


def _ties_table():
    """Ties everywhere but state 0: RIGHT = DOWN there (ties go to DOWN, the lower), and
    all zeros elsewhere (ties go to LEFT, which bumps into the wall at 4 for ever)."""
    Q = np.zeros((16, 4))
    Q[0, [D, R]] = 1.0
    return Q


@EXERCISE.check("05.greedy_return", points=1)
def ties_time_limits_and_the_reset_seed(greedy_return):
    """ties go to the lowest action; a 150-step limit; the slippery lake from reset(seed=0)"""
    _check_return(greedy_return, dict(SEED_LAKE, max_episode_steps=150), _ties_table(), 0.97,
                  "Q = 0 except Q[0, DOWN] = Q[0, RIGHT] = 1, a 150-step time limit, gamma "
                  "0.97", "Ties go to the lowest action: DOWN from 0, then LEFT into the wall "
                  "at state 4 until the time limit (150 steps here, not 100) truncates it")
    for gamma, limit in ((0.99, 100), (0.9, 60), (1.0, 250)):
        _check_return(greedy_return, dict(reward_schedule=(1, 0, -0.01),
                                          max_episode_steps=limit), _slippery_Q(), gamma,
                      f"the slippery lake, q* as Q, gamma {number(gamma)}, a {limit}-step "
                      "limit", "On slippery ice the path depends on the reset seed: "
                      "env.reset(seed=0), then follow argmax Q[state] from the state each "
                      "step returns")


@EXERCISE.check("05.greedy_return", points=1, hidden=True)
def other_tables_and_discounts(greedy_return):
    """other tables, discounts (0.5, 1), lakes and time limits"""
    Q = _optimal_Q()
    _check_return(greedy_return, SEED_LAKE, Q, 0.5, "q* of the hand-built lake, gamma 0.5",
                  "add gamma^t R_{t+1} with t counted from 0")
    _check_return(greedy_return, dict(is_slippery=False), Q, 1.0, "the same path with "
                  "Gymnasium's rewards (1 at the goal, 0 else), gamma 1", "")
    bad = np.zeros((16, 4))
    bad[:, D] = 1.0
    _check_return(greedy_return, SEED_LAKE, bad, 0.9, "always DOWN: into the hole at 12 after "
                  "3 steps, gamma 0.9", "a hole ends the episode (terminated)")
    _check_return(greedy_return, dict(is_slippery=False, reward_schedule=(1, 0, -1),
                                      max_episode_steps=7), np.zeros((16, 4)), 0.9,
                  "a 7-step time limit where Q is all ties (all zeros), -1 a step",
                  "ties go to the lowest action, LEFT, which stays at the wall until the "
                  "limit truncates the episode")
    _check_return(greedy_return, dict(is_slippery=True, map_name="8x8",
                                      reward_schedule=(1, -1, -0.01), max_episode_steps=80),
                  np.random.default_rng(58).normal(size=(64, 4)), 0.95,
                  "the slippery 8x8 lake, a random Q, -1 in a hole, an 80-step limit",
                  "reset with env.reset(seed=0)")
