"""Wrong and right answers to exercise 00 (the agent-environment loop); see
tests/mutants/__init__.py."""

import numpy as np


# --- run_episode -------------------------------------------------------------------------------

def episode_right(env, policy, seed):  # a for loop with a flag, numpy bool returned
    observation, _ = env.reset(seed=seed)
    total, steps, done = 0, 0, False
    terminated = np.bool_(False)
    while not done:
        observation, reward, terminated, truncated, _ = env.step(policy(observation))
        total, steps = total + reward, steps + 1
        done = terminated or truncated
    return float(total), steps, np.bool_(terminated)


def _loop(env, policy, seed, *, stop_on_truncation=True, reset_seed=True, count_reset=False,
          report_done=False, last_reward_only=False, skip_first_reward=False):
    observation, _ = env.reset(seed=seed) if reset_seed else env.reset()
    total, steps = 0.0, 1 if count_reset else 0
    for _ in range(1000):
        observation, reward, terminated, truncated, _ = env.step(policy(observation))
        if last_reward_only:
            total = float(reward)
        elif not (skip_first_reward and steps == 0):
            total += float(reward)
        steps += 1
        if terminated or (truncated and stop_on_truncation):
            break
    return total, steps, bool(terminated or truncated) if report_done else bool(terminated)


def episode_ignores_truncation(env, policy, seed):
    return _loop(env, policy, seed, stop_on_truncation=False)


def episode_unseeded_reset(env, policy, seed):
    return _loop(env, policy, seed, reset_seed=False)


def episode_counts_the_reset(env, policy, seed):
    return _loop(env, policy, seed, count_reset=True)


def episode_reports_done_as_terminated(env, policy, seed):
    return _loop(env, policy, seed, report_done=True)


def episode_last_reward_only(env, policy, seed):
    return _loop(env, policy, seed, last_reward_only=True)


def episode_returns_a_list(env, policy, seed):
    return list(_loop(env, policy, seed))


def episode_off_by_one_stop(env, policy, seed):  # checks the flags before stepping
    observation, _ = env.reset(seed=seed)
    total, steps, terminated, truncated = 0.0, 0, False, False
    while not (terminated or truncated) and steps < 99:
        observation, reward, terminated, truncated, _ = env.step(policy(observation))
        total += float(reward)
        steps += 1
    return total, steps, bool(terminated)


# --- random_agent ------------------------------------------------------------------------------

def _random(env, episodes, seed, *, rng=None, same_seed=False, done_is_terminated=False,
            steps_plus_one=False, sum_returns=False, actions=None, no_reset_seed=False):
    rng = np.random.default_rng(seed) if rng is None else rng
    n = env.action_space.n if actions is None else actions
    results = []
    for i in range(episodes):
        observation, _ = env.reset() if no_reset_seed else env.reset(
            seed=seed if same_seed else seed + i)
        total, steps = 0.0, 0
        while True:
            observation, reward, terminated, truncated, _ = env.step(int(rng.integers(n)))
            total += float(reward)
            steps += 1
            if terminated or truncated:
                break
        results.append((total, steps + steps_plus_one,
                        bool(terminated or truncated) if done_is_terminated else bool(terminated)))
    returns, lengths, ended = (np.array(column, dtype=float) for column in zip(*results))
    return {"mean_return": returns.sum() if sum_returns else returns.mean(),
            "mean_steps": lengths.mean(), "terminated": ended.mean(),
            "truncated": 1 - ended.mean()}


def random_right(env, episodes, seed):  # env.action_space seeded, counts kept as integers
    env.action_space.seed(seed)
    returns, steps, ended = [], [], 0
    for i in range(episodes):
        env.reset(seed=seed + i)
        total, n = 0.0, 0
        while True:
            _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            total, n = total + reward, n + 1
            if terminated or truncated:
                break
        returns.append(total)
        steps.append(n)
        ended += int(terminated)
    return {"mean_return": float(np.mean(returns)), "mean_steps": float(np.mean(steps)),
            "terminated": ended / episodes, "truncated": (episodes - ended) / episodes}


def random_global_generator(env, episodes, seed):
    return _random(env, episodes, seed, rng=np.random.default_rng())


def random_done_counts_as_terminated(env, episodes, seed):
    return _random(env, episodes, seed, done_is_terminated=True)


def random_counts_the_reset_as_a_step(env, episodes, seed):
    return _random(env, episodes, seed, steps_plus_one=True)


def random_sums_the_returns(env, episodes, seed):
    return _random(env, episodes, seed, sum_returns=True)


def random_never_takes_the_last_action(env, episodes, seed):
    return _random(env, episodes, seed, actions=env.action_space.n - 1)


def random_unseeded_resets(env, episodes, seed):
    return _random(env, episodes, seed, no_reset_seed=True)


def random_truncated_not_reported(env, episodes, seed):
    result = _random(env, episodes, seed)
    result["truncated"] = 0.0
    return result


def random_counts_instead_of_fractions(env, episodes, seed):
    result = _random(env, episodes, seed)
    result["terminated"] *= episodes
    result["truncated"] *= episodes
    return result


WRONG = [
    ("00.run_episode", "ignores truncation (runs past the time limit)",
     episode_ignores_truncation),
    ("00.run_episode", "resets without the seed", episode_unseeded_reset),
    ("00.run_episode", "counts the reset as a step", episode_counts_the_reset),
    ("00.run_episode", "reports terminated or truncated as terminated",
     episode_reports_done_as_terminated),
    ("00.run_episode", "keeps only the last reward", episode_last_reward_only),
    ("00.run_episode", "returns a list, not a tuple", episode_returns_a_list),
    ("00.run_episode", "stops after 99 steps (off by one)", episode_off_by_one_stop),
    ("00.random_agent", "actions from an unseeded generator", random_global_generator),
    ("00.random_agent", "counts truncated episodes as terminated",
     random_done_counts_as_terminated),
    ("00.random_agent", "counts the reset as a step", random_counts_the_reset_as_a_step),
    ("00.random_agent", "sums the returns instead of averaging", random_sums_the_returns),
    ("00.random_agent", "never takes the last action (off by one)",
     random_never_takes_the_last_action),
    ("00.random_agent", "resets without a seed", random_unseeded_resets),
    ("00.random_agent", "reports no truncated episodes", random_truncated_not_reported),
    ("00.random_agent", "counts instead of fractions", random_counts_instead_of_fractions),
]

RIGHT = [
    ("00.run_episode", "a flag and a numpy bool", episode_right),
    ("00.random_agent", "env.action_space seeded, integer counts", random_right),
]
