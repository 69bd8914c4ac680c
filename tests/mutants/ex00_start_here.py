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


def episode_stale_observation(env, policy, seed):  # the policy only ever sees the first state
    first, _ = env.reset(seed=seed)
    total, steps = 0.0, 0
    while True:
        observation, reward, terminated, truncated, _ = env.step(policy(first))
        total += float(reward)
        steps += 1
        if terminated or truncated:
            return total, steps, bool(terminated)


def episode_seed_zero(env, policy, seed):  # copied env.reset(seed=0) from the unit's notebook
    return _loop(env, policy, 0)


def episode_returns_truncated(env, policy, seed):  # mixes up the two flags
    observation, _ = env.reset(seed=seed)
    total, steps = 0.0, 0
    while True:
        observation, reward, terminated, truncated, _ = env.step(policy(observation))
        total += float(reward)
        steps += 1
        if terminated or truncated:
            return total, steps, bool(truncated)


def episode_breaks_before_counting(env, policy, seed):  # the last step and reward are lost
    observation, _ = env.reset(seed=seed)
    total, steps = 0.0, 0
    while True:
        observation, reward, terminated, truncated, _ = env.step(policy(observation))
        if terminated or truncated:
            return total, steps, bool(terminated)
        total += float(reward)
        steps += 1


def episode_not_truncated(env, policy, seed):  # "terminal" = "not cut off by the time limit"
    observation, _ = env.reset(seed=seed)
    total, steps = 0.0, 0
    while True:
        observation, reward, terminated, truncated, _ = env.step(policy(observation))
        total += float(reward)
        steps += 1
        if terminated or truncated:
            return total, steps, not truncated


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


def random_same_seed_every_episode(env, episodes, seed):
    return _random(env, episodes, seed, same_seed=True)


def random_one_episode_too_few(env, episodes, seed):  # range(1, episodes)
    rng = np.random.default_rng(seed)
    returns, lengths, ended = [], [], []
    for i in range(1, episodes):
        env.reset(seed=seed + i)
        total, steps = 0.0, 0
        while True:
            _, reward, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
            total, steps = total + reward, steps + 1
            if terminated or truncated:
                break
        returns.append(total)
        lengths.append(steps)
        ended.append(terminated)
    return {"mean_return": float(np.mean(returns)), "mean_steps": float(np.mean(lengths)),
            "terminated": float(np.mean(ended)), "truncated": 1 - float(np.mean(ended))}


def random_seeds_from_seed_plus_one(env, episodes, seed):  # episode i reset with seed + i + 1
    rng = np.random.default_rng(seed)
    returns, lengths, ended = [], [], []
    for i in range(episodes):
        env.reset(seed=seed + i + 1)
        total, steps = 0.0, 0
        while True:
            _, reward, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
            total, steps = total + reward, steps + 1
            if terminated or truncated:
                break
        returns.append(total)
        lengths.append(steps)
        ended.append(terminated)
    return {"mean_return": float(np.mean(returns)), "mean_steps": float(np.mean(lengths)),
            "terminated": float(np.mean(ended)), "truncated": 1 - float(np.mean(ended))}


def random_generator_per_episode(env, episodes, seed):  # a new generator for every episode
    results = []
    for i in range(episodes):
        rng = np.random.default_rng(seed + i)
        env.reset(seed=seed + i)
        total, steps = 0.0, 0
        while True:
            _, reward, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
            total, steps = total + reward, steps + 1
            if terminated or truncated:
                break
        results.append((total, steps, terminated))
    returns, lengths, ended = (np.array(c, dtype=float) for c in zip(*results))
    return {"mean_return": returns.mean(), "mean_steps": lengths.mean(),
            "terminated": ended.mean(), "truncated": 1 - ended.mean()}


def random_truncated_by_length(env, episodes, seed):  # "truncated" = reached the time limit
    rng = np.random.default_rng(seed)
    limit = env.spec.max_episode_steps
    returns, lengths, cut = [], [], []
    for i in range(episodes):
        env.reset(seed=seed + i)
        total, steps = 0.0, 0
        while True:
            _, reward, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
            total, steps = total + reward, steps + 1
            if terminated or truncated:
                break
        returns.append(total)
        lengths.append(steps)
        cut.append(steps == limit)
    return {"mean_return": float(np.mean(returns)), "mean_steps": float(np.mean(lengths)),
            "terminated": 1 - float(np.mean(cut)), "truncated": float(np.mean(cut))}


# --- cheats and more right answers -------------------------------------------------------------

def episode_hard_coded(env, policy, seed):  # the fixed path's answer, whatever the env
    env.reset(seed=seed)
    return 1.0, 6, True


def random_hard_coded(env, episodes, seed):  # the numbers of the 10-step lake, typed in
    return {"mean_return": 0.01, "mean_steps": 6.46, "terminated": 0.79, "truncated": 0.21}


def episode_right_recursive(env, policy, seed):  # a helper that carries the running totals
    def go(observation, total, steps):
        observation, reward, terminated, truncated, _ = env.step(policy(observation))
        if terminated or truncated:
            return total + reward, steps + 1, bool(terminated)
        return go(observation, total + reward, steps + 1)

    return go(env.reset(seed=seed)[0], 0.0, 0)


def random_right_with_policy_object(env, episodes, seed):  # a class for the policy, sums kept
    class Uniform:
        def __init__(self):
            self.rng = np.random.default_rng(seed)

        def __call__(self, observation):
            return int(self.rng.integers(env.action_space.n))

    policy = Uniform()
    runs = [episode_right_recursive(env, policy, seed + i) for i in range(episodes)]
    terminated = sum(1 for _, _, t in runs if t) / episodes
    return {"mean_return": sum(r for r, _, _ in runs) / episodes,
            "mean_steps": sum(n for _, n, _ in runs) / episodes,
            "terminated": terminated, "truncated": 1.0 - terminated}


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
    ("00.run_episode", "the policy only ever sees the first observation",
     episode_stale_observation),
    ("00.run_episode", "resets with seed 0, not the given seed", episode_seed_zero),
    ("00.run_episode", "returns the truncated flag", episode_returns_truncated),
    ("00.run_episode", "breaks before counting the last step and reward",
     episode_breaks_before_counting),
    ("00.run_episode", "terminated = not truncated", episode_not_truncated),
    ("00.random_agent", "the same reset seed for every episode", random_same_seed_every_episode),
    ("00.random_agent", "one episode too few (range(1, episodes))", random_one_episode_too_few),
    ("00.random_agent", "episode i reset with seed + i + 1", random_seeds_from_seed_plus_one),
    ("00.random_agent", "a new generator for every episode", random_generator_per_episode),
    ("00.random_agent", "truncated means 'reached the time limit'", random_truncated_by_length),
    ("00.run_episode", "cheat: always the fixed path's (1, 6, True)", episode_hard_coded),
    ("00.random_agent", "cheat: the 10-step lake's numbers typed in", random_hard_coded),
]

RIGHT = [
    ("00.run_episode", "a flag and a numpy bool", episode_right),
    ("00.random_agent", "env.action_space seeded, integer counts", random_right),
    ("00.run_episode", "recursive, totals carried as arguments", episode_right_recursive),
    ("00.random_agent", "a policy object holding the generator", random_right_with_policy_object),
]
