"""Exercise 06: SARSA, Q-learning and expected SARSA on the cliff.

The student writes

* ``expected_sarsa_update(Q, state, action, reward, next_state, terminated, alpha, gamma,
  epsilon)``: one expected SARSA step (S&B eq. 6.9) for the epsilon-greedy policy, in
  place, returning the TD error;
* ``td_control(env, method, n_episodes, alpha, gamma, epsilon, seed, initial_value)``:
  SARSA's loop (S&B section 6.4: the next action is chosen before the update) for
  ``method`` "sarsa" (the target R + gamma Q(S', A'), written in the loop), "q_learning"
  (``tabular.q_learning_update``, written in exercise 05) or "expected_sarsa" (their
  update); returns ``(Q, returns)``.

The experiment: S&B Example 6.6, SARSA's online return above Q-learning's (about -25
against -50 per episode), Q-learning's greedy path worth the optimal -13, and expected
SARSA above Q-learning too.
"""

import gymnasium as gym
import numpy as np

from rlcourse import policies, tabular
from rlcourse_machinery.grading.checks._tabular import (as_array, check_table, check_td_error,
                                              check_td_errors, check_terminal_step, expect_table,
                                              number, random_steps)
from rlcourse_machinery.grading.core import Exercise, expect

EXERCISE = Exercise("06_sarsa_and_cliff_walking", "SARSA and cliff walking")
EXERCISE.library_equivalents("06.expected_sarsa_update", "rlcourse.tabular.expected_sarsa_update")
EXERCISE.library_equivalents("06.td_control", "rlcourse.tabular.sarsa",
                             "rlcourse.tabular.q_learning", "rlcourse.tabular.expected_sarsa",
                             "rlcourse.tabular.sarsa_update", "rlcourse.tabular.run_many")

METHODS = ("sarsa", "q_learning", "expected_sarsa")


# --- references (the check's own) ----------------------------------------------------------------

def _expected_update(Q, state, action, reward, next_state, terminated, alpha, gamma, epsilon):
    if terminated:
        target = reward
    else:
        row = np.asarray(Q[next_state], dtype=float)
        best = row == row.max()
        pi = np.full(len(row), epsilon / len(row)) + (1 - epsilon) * best / best.sum()
        target = reward + gamma * float(pi @ row)
    delta = target - Q[state, action]
    Q[state, action] += alpha * delta
    return delta


def _td_control(env, method, n_episodes, alpha, gamma, epsilon, seed, initial_value=0.0):
    rng = np.random.default_rng(seed)
    Q = np.full((env.observation_space.n, env.action_space.n), float(initial_value))
    returns = np.zeros(n_episodes)
    for episode in range(n_episodes):
        state, _ = env.reset(seed=seed if episode == 0 else None)
        action = policies.epsilon_greedy(Q[state], epsilon, rng)
        while True:
            next_state, reward, terminated, truncated, _ = env.step(action)
            returns[episode] += reward
            next_action = None if terminated else policies.epsilon_greedy(Q[next_state],
                                                                         epsilon, rng)
            if method == "sarsa":
                target = reward if terminated else reward + gamma * Q[next_state, next_action]
                Q[state, action] += alpha * (target - Q[state, action])
            elif method == "q_learning":
                tabular.q_learning_update(Q, state, action, reward, next_state, terminated,
                                          alpha, gamma)
            else:
                _expected_update(Q, state, action, reward, next_state, terminated, alpha,
                                 gamma, epsilon)
            state, action = next_state, next_action
            if terminated or truncated:
                break
    return Q, returns


# --- expected_sarsa_update -----------------------------------------------------------------------

def _table():
    Q = np.zeros((4, 3))
    Q[2] = [1.0, 4.0, 4.0]   # two greedy actions
    Q[3] = [9.0, 9.0, 9.0]
    return Q


STEP = (0, 1, -1.0, 2, False, 0.5, 0.9, 0.3)
INTO_TERMINAL = (1, 0, 1.0, 3, True, 0.5, 0.9, 0.3)


@EXERCISE.check("06.expected_sarsa_update", points=1)
def bootstraps_from_the_expected_next_value(expected_sarsa_update):
    """step 0 -> 2, Q[2] = [1, 4, 4], epsilon 0.3: the target uses 0.1*1 + 0.45*4 + 0.45*4"""
    check_table(expected_sarsa_update, _expected_update, _table(), STEP,
                "a step to a non-terminal state, Q[2] = [1, 4, 4], epsilon 0.3",
                "Hint: under epsilon-greedy every action has probability epsilon / n_actions "
                "and the greedy actions (here two, tied) share the other 1 - epsilon; the "
                "target is R + gamma * sum_a pi(a|S') Q(S', a), neither the max nor the mean")


@EXERCISE.check("06.expected_sarsa_update", points=1)
def no_bootstrap_from_a_terminal_state(expected_sarsa_update):
    """a terminal next state is worth 0: the target is the reward alone"""
    check_terminal_step(expected_sarsa_update, _expected_update, _table(), INTO_TERMINAL)


@EXERCISE.check("06.expected_sarsa_update", points=1)
def returns_the_td_error(expected_sarsa_update):
    """the returned value is the TD error, target - Q[state, action]"""
    check_td_errors(expected_sarsa_update, _expected_update, [
        (_table(), STEP, "a step to a non-terminal state"),
        (_table(), INTO_TERMINAL, "a step into a terminal state")])


@EXERCISE.check("06.expected_sarsa_update", points=2, hidden=True)
def random_expected_steps(expected_sarsa_update):
    """random tables, steps and epsilons, terminal or not, with and without ties"""
    for k, (Q, args) in enumerate(random_steps(66, 6, 6, 4)):
        if k == 2:
            Q[args[3]] = [0.5, 0.5, -1.0, 0.5]  # a three-way tie in the next state
        args = args + ([0.1, 0.0, 0.5, 1.0, 0.2, 0.05][k],)
        check_table(expected_sarsa_update, _expected_update, Q, args, f"random step {k + 1}")
        check_td_error(expected_sarsa_update, _expected_update, Q, args, f"random step {k + 1}")


# --- td_control ------------------------------------------------------------------------------------

def _run(td_control, env, method, n_episodes, alpha, gamma, epsilon, seed, initial_value=0.0):
    got = td_control(env, method, n_episodes, alpha, gamma, epsilon, seed, initial_value)
    what = f"td_control(method={method!r}, n_episodes={n_episodes}, seed={seed})"
    expect(isinstance(got, (tuple, list)) and len(got) == 2, f"{what} must return the pair "
           f"(Q, returns); got {type(got).__name__}")
    Q = as_array(got[0], f"{what}: Q", (env.observation_space.n, env.action_space.n))
    returns = as_array(got[1], f"{what}: returns (one total reward per episode)",
                       (n_episodes,))
    return Q, returns


PROTOCOL = ("With the same seed your loop must make the same random draws as S&B's SARSA box: "
            "rng = np.random.default_rng(seed); env.reset(seed=seed) for the first episode "
            "only; policies.epsilon_greedy(Q[state], epsilon, rng) once before the first step, "
            "then after each env.step once for the next action (None, and no draw, when "
            "terminated), BEFORE the update; then state, action = next_state, next_action")


def _same_as_the_box(td_control, method, env_kwargs, n_episodes, alpha, gamma, epsilon, seed,
                     initial_value, what, hint=""):
    def make():
        return gym.make(env_kwargs.get("id", "CliffWalking-v1"),
                        **{k: v for k, v in env_kwargs.items() if k != "id"})
    Q, returns = _run(td_control, make(), method, n_episodes, alpha, gamma, epsilon, seed,
                      initial_value)
    want_Q, want_returns = _td_control(make(), method, n_episodes, alpha, gamma, epsilon, seed,
                                       initial_value)
    expect_table(returns, want_returns, f"{what}, method {method!r}: the total reward of each "
                 "episode", "Add up every reward of the episode, the last one included. "
                 + (hint or PROTOCOL))
    expect_table(Q, want_Q, f"{what}, method {method!r}: Q after {n_episodes} episodes",
                 hint or PROTOCOL, atol=1e-9)


CLIFF_SHORT = dict(n_episodes=20, alpha=0.5, gamma=1.0, epsilon=0.1, seed=1, initial_value=0.0)


@EXERCISE.check("06.td_control", points=1)
def sarsa_matches_the_box(td_control):
    """SARSA, 20 cliff episodes, then 30 on the slippery lake (whose slips come from the
    environment's generator, seeded once): the same table and returns as S&B's box"""
    _same_as_the_box(td_control, "sarsa", {}, **CLIFF_SHORT, what="the cliff",
                     hint="SARSA's target is R + gamma Q[next_state, next_action], with the "
                     "next action that the agent then really takes (not the max). " + PROTOCOL)
    _same_as_the_box(td_control, "sarsa", dict(id="FrozenLake-v1"), 30, 0.5, 0.9, 0.2, 3, 0.0,
                     "the slippery lake (its slips are random)", "Seed the environment once: "
                     "env.reset(seed=seed) for the first episode, env.reset() after, so the "
                     "slips go on from one episode to the next. " + PROTOCOL)


@EXERCISE.check("06.td_control", points=1)
def q_learning_matches_the_box(td_control):
    """Q-learning in the same loop, 20 cliff episodes: the same table and returns"""
    _same_as_the_box(td_control, "q_learning", {}, **CLIFF_SHORT, what="the cliff",
                     hint="use tabular.q_learning_update(Q, state, action, reward, "
                     "next_state, terminated, alpha, gamma) for this method. " + PROTOCOL)


@EXERCISE.check("06.td_control", points=1)
def expected_sarsa_matches_the_box(td_control):
    """expected SARSA in the same loop, 20 cliff episodes: the same table and returns"""
    _same_as_the_box(td_control, "expected_sarsa", {}, **CLIFF_SHORT, what="the cliff",
                     hint="use your expected_sarsa_update with the same epsilon. " + PROTOCOL)


SEED_LAKE = dict(id="FrozenLake-v1", is_slippery=False, reward_schedule=(1, 0, -0.01))
TRUNCATING = dict(id="FrozenLake-v1", is_slippery=False, reward_schedule=(1, 0, -1),
                  max_episode_steps=1)


@EXERCISE.check("06.td_control", points=1)
def terminal_and_truncated_episodes(td_control):
    """holes are terminal (no bootstrap, no next action); a time limit is not"""
    for method in METHODS:
        _same_as_the_box(td_control, method, SEED_LAKE, 300, 0.5, 0.95, 0.2, 2, 1.0,
                         "the hand-built lake from Q0 = 1 (the holes keep 1)",
                         "When terminated is True there is no next action and the target is "
                         "the reward alone: the holes' 1s must never be used. " + PROTOCOL)
        _same_as_the_box(td_control, method, TRUNCATING, 100, 1.0, 0.9, 1.0, 0, 0.0,
                         "a one-step time limit (every episode truncated, never terminated)",
                         "A truncated episode stopped in an ordinary state: choose the next "
                         "action there and bootstrap as usual; pass `terminated`, not "
                         "`terminated or truncated`, and end the episode on either. "
                         + PROTOCOL)


def _example_6_6(td_control, seeds, methods=METHODS):
    late, greedy = {}, []
    for method in methods:
        runs = []
        for seed in seeds:
            env = gym.make("CliffWalking-v1")
            Q, returns = _run(td_control, env, method, 500, 0.5, 1.0, 0.1, seed)
            runs.append(returns[100:].mean())
            if method == "q_learning":
                path = tabular.greedy_path(env, Q.argmax(axis=1), max_steps=100)
                greedy.append(path.total_reward if path.terminated else None)
        late[method] = float(np.mean(runs))
    return late, greedy


def _check_example_6_6(td_control, seeds, methods=METHODS):
    late, greedy = _example_6_6(td_control, seeds, methods)
    where = f"mean online return of episodes 101-500 over seeds {seeds}"
    expect(-40 <= late["sarsa"] <= -17, f"SARSA: {where} is {number(late['sarsa'])}; S&B "
           "Example 6.6 (and a right SARSA) give about -25, between -40 and -17")
    expect(-62 <= late["q_learning"] <= -40, f"Q-learning: {where} is "
           f"{number(late['q_learning'])}; a right Q-learning gives about -50")
    expect(late["sarsa"] > late["q_learning"] + 10, "SARSA's online return should be well "
           f"above Q-learning's: SARSA {number(late['sarsa'])}, Q-learning "
           f"{number(late['q_learning'])}")
    expect(all(g == -13 for g in greedy), "the greedy path of Q-learning's table should walk "
           f"along the cliff's edge, the optimal -13; yours gave "
           f"{', '.join(number(g) for g in greedy)} (None: it never "
           "reached the goal)")
    return late


@EXERCISE.check("06.td_control", points=2)
def sarsa_beats_q_learning_online(td_control):
    """S&B Example 6.6: online SARSA about -25, Q-learning about -50; Q-learning's greedy -13"""
    _check_example_6_6(td_control, [0, 1, 2], ["sarsa", "q_learning"])


@EXERCISE.check("06.td_control", points=1)
def expected_sarsa_is_safe_too(td_control):
    """expected SARSA's online return is well above Q-learning's as well"""
    late, _ = _example_6_6(td_control, [0, 1, 2], ["expected_sarsa"])
    expect(-30 <= late["expected_sarsa"] <= -15, "expected SARSA: mean online return of "
           f"episodes 101-500 over seeds [0, 1, 2] is {number(late['expected_sarsa'])}; a "
           "right expected SARSA gives about -21, well above Q-learning's -50")


@EXERCISE.check("06.td_control", points=3, hidden=True)
def example_6_6_on_other_seeds(td_control):
    """Example 6.6 on other seeds; the box on the slippery lake"""
    late = _check_example_6_6(td_control, [10, 11, 12])
    expect(late["expected_sarsa"] > late["q_learning"] + 10, "expected SARSA, seeds 10-12: "
           f"{number(late['expected_sarsa'])}")
    for method in METHODS:
        _same_as_the_box(td_control, method, dict(id="FrozenLake-v1"), 50, 0.3, 0.99, 0.3, 5,
                         0.5, "the slippery lake from Q0 = 0.5")
