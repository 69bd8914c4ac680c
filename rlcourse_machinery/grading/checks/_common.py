"""Helpers that several exercises' checks share: numbers and arrays in the student's terms,
the stopping rule of sweeps (exercises 02 and 03), what a training function returns (the
pair "network, list" of exercises 08-11) and the greedy CartPole evaluation that exercises
08 and 10 score a trained policy by."""

import numpy as np

from rlcourse_machinery.grading.core import expect, number


def rounded_number(x):
    """A number for a message, rounded to 4 decimals (`number` writes it)."""
    return number(round(float(x), 4))


def expect_close_first(actual, expected, what, atol=1e-8, rtol=1e-6, index_name="state"):
    """CheckFailed unless `actual` matches `expected`; names the first mismatches only."""
    try:
        actual = np.asarray(actual, dtype=float)
    except (TypeError, ValueError):
        expect(False, f"{what}: expected numbers, got something of type "
               f"{type(actual).__name__}")
    expected = np.asarray(expected, dtype=float)
    expect(actual.shape == expected.shape,
           f"{what}: expected shape {tuple(expected.shape)}, got shape {tuple(actual.shape)}")
    bad = ~np.isclose(actual, expected, atol=atol, rtol=rtol)
    if bad.any():
        where = np.argwhere(bad)[:3]
        shown = "; ".join(f"{index_name} {', '.join(str(int(i)) for i in w)}: expected "
                          f"{number(expected[tuple(w)])}, got "
                          f"{number(actual[tuple(w)])}" for w in where)
        more = f" (and {int(bad.sum()) - len(where)} more)" if bad.sum() > len(where) else ""
        expect(False, f"{what}: {shown}{more}")


def expect_stopped_by_theta(values, target, name, gamma, theta):
    """CheckFailed unless sweeps stopped by `theta` left `values` near `target` (v_pi or
    v*, called `name`) but not on it: within gamma theta / (1 - gamma), not to 1e-6."""
    error = float(np.max(np.abs(np.asarray(values, dtype=float) - target)))
    bound = gamma * theta / (1 - gamma)
    theta_, gamma_ = number(theta), number(gamma)
    expect(error > 1e-6, f"with theta = {theta_} and gamma = {gamma_} the sweeps should stop "
           f"as soon as no value changes by {theta_} or more, still some distance from "
           f"{name}; your values equal {name} to {number(error)}: does your loop stop "
           "when the largest change of a sweep is below theta?")
    expect(error <= bound + 1e-9, f"with theta = {theta_} and gamma = {gamma_} the values at "
           f"the stop are within gamma theta / (1 - gamma) = {number(bound)} of {name}, "
           f"but yours are {number(error)} away: keep sweeping until the largest change "
           "of a sweep is below theta")


def lockstep_episodes(make_env, seeds, act):
    """Run one episode from each reset seed, all in lockstep: ``act(observations)`` gets
    the observations of the episodes still running (a list) and returns their actions,
    so a network in the student's process is asked once per step, not once per episode
    and step. Returns each episode's total reward and last ``info``."""
    envs = [make_env() for _ in seeds]
    observations = [env.reset(seed=int(seed))[0] for env, seed in zip(envs, seeds)]
    totals, infos = [0.0] * len(envs), [{}] * len(envs)
    running = list(range(len(envs)))
    while running:
        actions = act([observations[i] for i in running])
        still = []
        for i, action in zip(running, actions):
            observations[i], reward, terminated, truncated, infos[i] = envs[i].step(action)
            totals[i] += float(reward)
            if not (terminated or truncated):
                still.append(i)
        running = still
    return np.array(totals), infos


def greedy_cartpole_returns(policy, seeds):
    """Returns of the policy's most probable actions on CartPole-v1 from each reset seed."""
    import gymnasium as gym
    import torch

    def act(observations):
        x = torch.as_tensor(np.asarray(observations, np.float32))
        with torch.no_grad():
            logits = policy(x)
        logits = np.asarray(logits.detach(), dtype=float).reshape(len(observations), -1)
        return [int(row.argmax()) for row in logits]

    return lockstep_episodes(lambda: gym.make("CartPole-v1"), seeds, act)[0]


def returned_pair(result, what, function, first, second):
    """`result` as the pair ``(first, second)`` that `function` should return."""
    expect(isinstance(result, (tuple, list)) and len(result) == 2,
           f"{what}: {function} should return the pair ({first}, {second}), got "
           f"{type(result).__name__}")
    return result


def returned_network(result, what, function, first, second, network):
    """`result` as the pair ``(first, second)`` whose first element is a torch network
    (`network` says which, in the exercise's words)."""
    import torch

    from rlcourse_machinery.grading.client import StudentObject

    net, values = returned_pair(result, what, function, first, second)
    is_module = isinstance(net, torch.nn.Module) or \
        (isinstance(net, StudentObject) and net.is_module)
    kind = net.type_name if isinstance(net, StudentObject) else type(net).__name__
    expect(is_module, f"{what}: the first thing returned should be {network}, got {kind}")
    return net, values


def as_numbers(values):
    """`values` as a 1-D float array, or None when they are not numbers."""
    try:
        return np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return None
