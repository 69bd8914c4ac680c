"""Exercise 00: the agent-environment loop.

The student writes

- ``run_episode(env, policy, seed)``: reset with the seed, then step with
  ``policy(observation)`` until the episode is terminated or truncated, and return
  ``(total_reward, steps, terminated)``;
- ``random_agent(env, episodes, seed)``: the experiment: a random agent (actions drawn from
  ``np.random.default_rng(seed)``) plays `episodes` episodes with the student's
  `run_episode` (episode i reset with seed + i) and reports the mean return, the mean
  length, and the fractions of episodes that terminated and that were truncated. The
  numbers are compared with their exact values, computed here by dynamic programming on
  the environment's model, within 4.5 standard errors.

Every environment is passed as ``gym.make(id, **kwargs)``, not yet reset, and a fresh one
for each call (what can cross from the grader to the student's process).
"""

import functools
import math

import gymnasium as gym
import numpy as np

from rlcourse_machinery.grading.core import Exercise, expect, number
from rlcourse_machinery.grading.fixtures import Fixture
from rlcourse.mdp import from_gymnasium

EXERCISE = Exercise("00_start_here", "The agent-environment loop")
EXERCISE.library_equivalents("00.run_episode", "rlcourse.tabular.run_episode")
EXERCISE.library_equivalents("00.random_agent", "rlcourse.tabular.run_episode")


# --- run_episode ------------------------------------------------------------------------------

def _policy(actions=None, mapping=None):
    """``policy(s) = actions[s % len(actions)]`` (or ``mapping[s]``), built in the student's
    process."""
    return Fixture("table_policy", actions=actions, mapping=mapping)


def _reference(env, policy, seed, *, stale=False):
    """The episode as the exercise defines it (`stale`: a policy shown only the first
    observation, to recognise that mistake)."""
    policy = policy.local()
    observation, _ = env.reset(seed=seed)
    first = observation
    total, steps = 0.0, 0
    while True:
        observation, reward, terminated, truncated, _ = env.step(
            policy(first if stale else observation))
        total += float(reward)
        steps += 1
        if terminated or truncated:
            return total, steps, bool(terminated), bool(truncated), float(reward)


def _episode(run_episode, env, policy, seed, what):
    result = run_episode(env, policy, seed)
    expect(isinstance(result, tuple) and len(result) == 3,
           f"{what}: return a tuple (total_reward, steps, terminated); got "
           f"{type(result).__name__}")
    return result


def _steps_hint(make, policy, seed, result, expected, calls):
    """Why the student's episode has another length, from what their code did."""
    total, steps, _ = result
    limit = make().spec.max_episode_steps
    length = expected[1]

    def same(other):
        return steps == other[1] and abs(float(total) - other[0]) < 1e-9

    if calls is not None and calls != steps and calls == length:
        return (f"your policy was asked {calls} times, once per step, but you returned steps "
                f"= {number(steps)}: count every env.step call")
    if same(_reference(make(), policy, seed, stale=True)):
        return ("the policy must see the newest observation, the one env.step returned, not "
                "the first")
    if seed != 0 and same(_reference(make(), policy, 0)):
        return f"that is the episode of seed 0: reset with env.reset(seed=seed), seed = {seed}"
    if steps == length + 1:
        return "you counted one step too many: count the env.step calls, not the reset"
    if steps == length - 1:
        return "one step too few: the step that ends the episode counts too"
    if limit is not None and isinstance(steps, (int, np.integer)) and steps > limit:
        return f"the time limit is {limit} steps: stop when truncated is True too"
    if calls is not None and calls != steps:
        return (f"your policy was asked {calls} times for {number(steps)} steps: call it once "
                "per step, on the observation env.step just returned")
    return "reset with the seed, then step until terminated or truncated"


def _compare(run_episode, make, policy, seed, what):
    total, steps, terminated = _episode(run_episode, make(), policy, seed, what)
    calls = policy.state.get("calls")
    expected = _reference(make(), policy, seed)
    expect(steps == expected[1],
           f"{what}: the episode should last {expected[1]} steps, you counted {number(steps)}; "
           + _steps_hint(make, policy, seed, (total, steps, terminated), expected, calls))
    hint = "add up the reward of every step"
    if abs(float(total) - (expected[0] - expected[4])) < 1e-9 and expected[4] != 0:
        hint = "the reward of the last step is missing"
    elif abs(float(total) - expected[4]) < 1e-9:
        hint = "you kept only the last reward: add them all up"
    expect(abs(float(total) - expected[0]) < 1e-9,
           f"{what}: the total reward should be {number(expected[0])}, you returned "
           f"{number(total)} ({hint})")
    if expected[2] and expected[3]:
        why = ("its last step hit a terminal state and the time limit at once (terminated=True, "
               "truncated=True): return terminated itself, not `not truncated`")
    elif expected[3]:
        why = "the time limit cut it off: truncation is not termination"
    else:
        why = "it reached a terminal state (env.step returned terminated=True)"
    expect(isinstance(terminated, (bool, np.bool_)) and bool(terminated) == expected[2],
           f"{what}: terminated should be {expected[2]}, you returned {number(terminated)}; "
           f"{why}")


def _lake():
    return gym.make("FrozenLake-v1", is_slippery=False)


@EXERCISE.check("00.run_episode", points=1)
def reaches_the_goal_on_a_fixed_path(run_episode):
    """the path DOWN, DOWN, RIGHT, RIGHT, DOWN, RIGHT reaches the goal"""
    _compare(run_episode, _lake, _policy(mapping=PATH), 0, "FrozenLake 4x4, fixed path")


PATH = {0: 1, 4: 1, 8: 2, 9: 2, 10: 1, 14: 2}  # DOWN, DOWN, RIGHT, RIGHT, DOWN, RIGHT


@EXERCISE.check("00.run_episode", points=1)
def stops_at_the_time_limit(run_episode):
    """walking into the wall ends by truncation after 100 steps; a goal reached on the last
    allowed step is still terminated"""
    _compare(run_episode, _lake, _policy([0]), 0, "FrozenLake 4x4, always LEFT")
    _compare(run_episode, lambda: gym.make("FrozenLake-v1", is_slippery=False,
                                           max_episode_steps=1),
             _policy([1]), 0, "FrozenLake 4x4 with max_episode_steps=1")
    _compare(run_episode, lambda: gym.make("FrozenLake-v1", is_slippery=False,
                                           max_episode_steps=6),
             _policy(mapping=PATH), 0, "FrozenLake 4x4, the 6-step path to the goal with "
             "max_episode_steps=6")


@EXERCISE.check("00.run_episode", points=1)
def adds_up_every_reward(run_episode):
    """on the cliff every step costs 1 and a fall 100: the total counts them all"""
    def cliff():
        return gym.make("CliffWalking-v1", max_episode_steps=15)

    _compare(run_episode, cliff, _policy([0, 2, 2, 1]), 0,
             "CliffWalking with a 15-step limit")


@EXERCISE.check("00.run_episode", points=1)
def uses_the_seed(run_episode):
    """the seed is passed to reset, so the slippery lake gives the same episode"""
    def slippery():
        return gym.make("FrozenLake-v1", is_slippery=True)

    def first_steps(seed):
        return _episode(run_episode, slippery(), _policy([1]), seed, "slippery FrozenLake")[:2]

    seeds = range(3, 9)
    expect([first_steps(seed) for seed in seeds] == [first_steps(seed) for seed in seeds],
           "two runs with the same seeds (3 to 8) gave different episodes: call "
           "env.reset(seed=seed)")
    _compare(run_episode, slippery, _policy([2]), 7, "slippery FrozenLake, seed 7")


@EXERCISE.check("00.run_episode", points=2, hidden=True)
def works_on_other_environments(run_episode):
    """CliffWalking, a slippery 8x8 lake, and random policies, time limits and seeds"""
    def cliff():
        return gym.make("CliffWalking-v1", max_episode_steps=30)

    _compare(run_episode, cliff, _policy([0, 1, 1, 2]), 1, "CliffWalking")
    _compare(run_episode, lambda: gym.make("FrozenLake-v1", map_name="8x8"),
             _policy([0, 1, 2, 3]), 11, "FrozenLake 8x8, slippery")
    rng = np.random.default_rng(12)  # the same random cases on every run
    for case in range(4):
        limit, seed = int(rng.integers(1, 40)), int(rng.integers(1000))
        actions = rng.integers(4, size=int(rng.integers(1, 6))).tolist()
        env_id = ("FrozenLake-v1", "CliffWalking-v1")[case % 2]
        _compare(run_episode, lambda: gym.make(env_id, max_episode_steps=limit),
                 _policy(actions), seed, f"hidden: {env_id} with max_episode_steps={limit}, "
                 f"policy actions[s % {len(actions)}] for actions = {actions}, seed {seed}")
    # a hole reached on the last allowed step: terminated and truncated at once
    _compare(run_episode, lambda: gym.make("FrozenLake-v1", is_slippery=False,
                                           max_episode_steps=2),
             _policy(mapping={0: 1, 4: 2}), 0, "hidden: FrozenLake 4x4, DOWN, RIGHT into a hole, "
             "max_episode_steps=2")


# --- random_agent: the experiment --------------------------------------------------------------

KEYS = ("mean_return", "mean_steps", "terminated", "truncated")


@functools.lru_cache(maxsize=8)
def _exact(env_id, limit, kwargs=()):
    """A uniformly random agent's statistics over episodes of at most `limit` steps.

    The state distribution is pushed forward through the environment's own model
    (`env.unwrapped.P`, via rlcourse.mdp.from_gymnasium) step by step. Returns the
    probability of termination within the limit, the mean and standard deviation of the
    episode length, and the mean and standard deviation of the return (the latter by
    backward recursion over the remaining steps, from the outcomes (p, s', r) of the
    model).
    """
    mdp = from_gymnasium(gym.make(env_id, **dict(kwargs)))
    S, A = mdp.R.shape
    P_pi = mdp.P.mean(axis=1)
    live = ~mdp.terminal
    d = mdp.initial.copy()
    alive = []
    for _ in range(limit):
        alive.append(float(d[live].sum()))
        d = np.where(live, d, 0.0) @ P_pi + np.where(live, 0.0, d)
    alive = np.array(alive)  # P(the episode lasts at least t steps), t = 1 .. limit
    mean_steps = alive.sum()
    second_steps = ((2 * np.arange(1, limit + 1) - 1) * alive).sum()
    # E[G] and E[G^2] with k steps left, over the model's outcomes (p, s', r) of each (s, a)
    model = gym.make(env_id, **dict(kwargs)).unwrapped.P
    outcomes = [(s, a, p, s2, float(r)) for s in range(S) for a in range(A)
                for p, s2, r, _ in model[s][a]]
    s_, a_, p_, s2_, r_ = (np.array(column) for column in zip(*outcomes))
    V, M = np.zeros(S), np.zeros(S)
    for _ in range(limit):
        nextV, nextM = np.where(live, V, 0.0)[s2_], np.where(live, M, 0.0)[s2_]
        V_new, M_new = np.zeros(S), np.zeros(S)
        np.add.at(V_new, s_, p_ * (r_ + nextV) / A)
        np.add.at(M_new, s_, p_ * (r_ ** 2 + 2 * r_ * nextV + nextM) / A)
        V, M = np.where(live, V_new, 0.0), np.where(live, M_new, 0.0)
    mean_return = float(mdp.initial @ V)
    second_return = float(mdp.initial @ M)
    return {"terminated": 1.0 - float(d[live].sum()),
            "mean_steps": float(mean_steps),
            "sd_steps": math.sqrt(max(second_steps - mean_steps ** 2, 0.0)),
            "mean_return": mean_return,
            "sd_return": math.sqrt(max(second_return - mean_return ** 2, 0.0))}


def _statistics(random_agent, env_id, limit, episodes, seed, kwargs=()):
    env = gym.make(env_id, max_episode_steps=limit, **dict(kwargs))
    what = f"{env_id} with max_episode_steps={limit}, {episodes} episodes, seed {seed}"
    result = random_agent(env, episodes, seed)
    expect(isinstance(result, dict), f"{what}: return a dict with the keys "
           f"{', '.join(KEYS)}; got {type(result).__name__}")
    missing = [key for key in KEYS if key not in result]
    expect(not missing, f"{what}: your dict lacks the key(s) {', '.join(missing)}")
    values = {}
    for key in KEYS:
        try:
            values[key] = float(result[key])
        except (TypeError, ValueError):
            expect(False, f"{what}: result[{key!r}] should be a number; got "
                   f"{type(result[key]).__name__}")
        expect(np.isfinite(values[key]), f"{what}: result[{key!r}] is {values[key]}")
    return values, what


def _within(got, mean, sd, episodes, what, name, hint):
    tolerance = 4.5 * sd / math.sqrt(episodes)
    expect(abs(got - mean) <= tolerance + 1e-12,
           f"{what}: the {name} of a random agent should be {mean:.4g} give or take "
           f"{tolerance:.2g} (4.5 standard errors), yours is {number(got)}; {hint}")


@EXERCISE.check("00.random_agent", points=1)
def reports_the_four_numbers(random_agent):
    """a dict of four numbers; every episode is terminated or truncated, not both"""
    values, what = _statistics(random_agent, "FrozenLake-v1", 10, 20, 0)
    for key in ("terminated", "truncated"):
        expect(0 <= values[key] <= 1 and abs(values[key] * 20 - round(values[key] * 20)) < 1e-9,
               f"{what}: result[{key!r}] is the fraction of the 20 episodes that ended that "
               f"way, a multiple of 1/20 between 0 and 1; got {number(values[key])}")
    expect(abs(values["terminated"] + values["truncated"] - 1) < 1e-9,
           f"{what}: every episode ends either terminated or truncated, so the two fractions "
           f"add up to 1; yours are {number(values['terminated'])} and "
           f"{number(values['truncated'])}")
    expect(1 <= values["mean_steps"] <= 10, f"{what}: episodes last 1 to 10 steps here, but "
           f"your mean_steps is {number(values['mean_steps'])}")


def _seeded_run(env_id, limit, episodes, seed, kwargs=(), *, seeds=None, rng_per_episode=False,
                truncated_at_limit=False):
    """The random agent exactly as the exercise states it: one generator default_rng(seed),
    episode i reset with seed + i (`seeds` and the flags: the mistakes it is compared with)."""
    env = gym.make(env_id, max_episode_steps=limit, **dict(kwargs))
    n = env.action_space.n
    rng = np.random.default_rng(seed)
    seeds = [seed + i for i in range(episodes)] if seeds is None else seeds
    returns, lengths, ended = [], [], []
    for reset_seed in seeds:
        if rng_per_episode:
            rng = np.random.default_rng(reset_seed)
        env.reset(seed=reset_seed)
        total, steps = 0.0, 0
        while True:
            _, reward, terminated, truncated, _ = env.step(int(rng.integers(n)))
            total, steps = total + float(reward), steps + 1
            if terminated or truncated:
                break
        returns.append(total)
        lengths.append(steps)
        ended.append(steps < limit if truncated_at_limit else bool(terminated))
    p = float(np.mean(ended))
    return {"mean_return": float(np.mean(returns)), "mean_steps": float(np.mean(lengths)),
            "terminated": p, "truncated": 1.0 - p}


def _same(values, other):
    return all(abs(values[key] - other[key]) < 1e-9 for key in KEYS)


def _check_exact(random_agent, env_id, limit, episodes, seed, kwargs=(), label=""):
    """The four numbers equal those of the stated seeds exactly; a hint names the rule the
    student's numbers follow instead."""
    values, what = _statistics(random_agent, env_id, limit, episodes, seed, kwargs)
    exact = _seeded_run(env_id, limit, episodes, seed, kwargs)
    if _same(values, exact):
        return
    n = episodes
    variants = [
        (dict(seeds=[seed] * n), f"every episode was reset with seed {seed}: reset episode i "
         f"with seed + i"),
        (dict(seeds=[seed + i + 1 for i in range(n)]), "your resets fit seeds seed + 1 .. seed "
         "+ episodes: episode i (from 0) is reset with seed + i"),
        (dict(seeds=[seed + i for i in range(1, n)]), f"those are {n - 1} episodes, i = 1 .. "
         f"{n - 1}: play i = 0 .. {n - 1}"),
        (dict(seeds=[seed + i for i in range(n + 1)]), f"those are {n + 1} episodes: play "
         f"exactly {n}"),
        (dict(rng_per_episode=True), "you made a new generator per episode: make one, "
         "default_rng(seed), before the loop"),
        (dict(truncated_at_limit=True), "an episode that reaches a terminal state on its last "
         "allowed step is terminated, not truncated: use run_episode's flag")]
    differ = [key for key in KEYS if abs(values[key] - exact[key]) >= 1e-9]
    if "terminated" in differ and "truncated" in differ:  # one of the two says it
        differ.remove("truncated")
    scaled = [key for key in differ if abs(values[key] - n * exact[key]) < 1e-9]
    if differ == ["mean_steps"] and abs(values["mean_steps"] - exact["mean_steps"] - 1) < 1e-9:
        hint = "every episode is one step longer: count the env.step calls only"
    elif scaled == differ:
        hint = f"yours are {n} times too large: average over the episodes (fractions, means)"
    else:
        hint = next((text for kwargs_, text in variants if _same(
            values, _seeded_run(env_id, limit, episodes, seed, kwargs, **kwargs_))),
            "one generator default_rng(seed), actions int(rng.integers(env.action_space.n)), "
            "episode i reset with seed + i")
    shown = ", ".join(f"{key} {number(exact[key])} (yours {number(values[key])})" for key in differ)
    expect(False, f"{label}{what}: the stated seeds give exactly {shown}; {hint}")


@EXERCISE.check("00.random_agent", points=1)
def uses_the_seed_it_is_given(random_agent):
    """the same seed, the same numbers: exactly those of the stated seeds (episode i: seed + i)"""
    first, what = _statistics(random_agent, "FrozenLake-v1", 10, 60, 5)
    again, _ = _statistics(random_agent, "FrozenLake-v1", 10, 60, 5)
    others = [_statistics(random_agent, "FrozenLake-v1", 10, 60, seed)[0] for seed in (6, 7)]
    expect(first == again, f"{what}: two calls with seed 5 gave different numbers: draw the "
           "actions from rng = np.random.default_rng(seed), never from np.random or an "
           "unseeded env.action_space.sample(), and reset episode i with seed + i")
    # two other seeds can tie with seed 5 by chance (the numbers are averages of counts),
    # both of them almost never
    expect(not all(other == first for other in others), f"{what}: seeds 5, 6 and 7 gave "
           "exactly the same numbers: use the seed you are given for the agent and for the "
           "resets")
    _check_exact(random_agent, "FrozenLake-v1", 10, 60, 5)


def _check_split(random_agent, env_id, limit, episodes, seed, kwargs=()):
    values, what = _statistics(random_agent, env_id, limit, episodes, seed, kwargs)
    exact = _exact(env_id, limit, kwargs)
    p = exact["terminated"]
    _within(values["terminated"], p, math.sqrt(p * (1 - p)), episodes, what,
            "fraction of terminated episodes",
            "count an episode as terminated only when run_episode says so; one cut off by "
            "the time limit is truncated")
    expect(abs(values["terminated"] + values["truncated"] - 1) < 1e-9,
           f"{what}: terminated and truncated should add up to 1; yours are "
           f"{number(values['terminated'])} and {number(values['truncated'])}")


def _check_mean(random_agent, env_id, limit, episodes, seed, kwargs, key, what_mean, hint):
    values, what = _statistics(random_agent, env_id, limit, episodes, seed, kwargs)
    exact = _exact(env_id, limit, kwargs)
    sd = exact["sd_" + key.split("_")[1]]
    _within(values[key], exact[key], sd, episodes, what, what_mean, hint)


def _check_lengths(random_agent, env_id, limit, episodes, seed, kwargs=()):
    _check_mean(random_agent, env_id, limit, episodes, seed, kwargs, "mean_steps",
                "mean episode length", "hint: average the steps run_episode counted, over "
                "all episodes, each reset with its own seed (seed + i)")


def _check_returns(random_agent, env_id, limit, episodes, seed, kwargs=()):
    _check_mean(random_agent, env_id, limit, episodes, seed, kwargs, "mean_return",
                "mean return", "hint: average the total rewards of all episodes, with "
                "actions drawn uniformly from all of the environment's actions")


@EXERCISE.check("00.random_agent", points=1)
def terminated_or_truncated_on_the_slippery_lake(random_agent):
    """FrozenLake, 10 steps at most: about 77% of random episodes terminate, the rest are cut off"""
    _check_split(random_agent, "FrozenLake-v1", 10, 400, 1)


@EXERCISE.check("00.random_agent", points=1)
def episode_lengths_on_the_slippery_lake(random_agent):
    """FrozenLake, 10 steps at most: random episodes last 6.3 steps on average"""
    _check_lengths(random_agent, "FrozenLake-v1", 10, 400, 2)


@EXERCISE.check("00.random_agent", points=1)
def returns_on_the_cliff(random_agent):
    """CliffWalking, 25 steps: the random agent's mean return, falls (-100) included"""
    _check_returns(random_agent, "CliffWalking-v1", 25, 200, 3)


@EXERCISE.check("00.random_agent", points=2, hidden=True)
def other_lakes_limits_and_seeds(random_agent):
    """the 8x8 lake (30 steps), the cliff (10, 15 steps); the stated seeds' exact numbers"""
    eight = (("map_name", "8x8"),)
    _check_split(random_agent, "FrozenLake-v1", 30, 200, 4, eight)
    _check_lengths(random_agent, "FrozenLake-v1", 30, 200, 5, eight)
    _check_returns(random_agent, "CliffWalking-v1", 15, 200, 6)
    _check_returns(random_agent, "CliffWalking-v1", 10, 200, 7)
    _check_exact(random_agent, "FrozenLake-v1", 6, 80, 40, (),
                 "hidden, the stated seeds and generator: ")
    _check_exact(random_agent, "CliffWalking-v1", 12, 40, 41, (),
                 "hidden, the stated seeds and generator: ")
