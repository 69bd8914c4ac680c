"""The grid world: one definition, a Gymnasium environment and its tabular MDP."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlcourse  # noqa: F401  (registers the environments)
from rlcourse import dp
from rlcourse.envs.gridworld import (DOWN, LEFT, RIGHT, UP, GridWorldEnv, goal_3x3,
                                     sutton_barto_4x4)
from rlcourse.mdp import from_gymnasium


@pytest.mark.parametrize("kwargs", [
    dict(), dict(preset="goal_3x3"), dict(walls=[(1, 1)], slip=0.2),
    dict(shape=(2, 5), terminals={(1, 4): 1.0, (0, 4): -1.0}, step_reward=0.0, start=(0, 0)),
])
@pytest.mark.parametrize("render_mode", [None, "ansi", "rgb_array"])
def test_check_env(kwargs, render_mode):
    env = gym.make("rlcourse/GridWorld-v0", render_mode=render_mode, **kwargs)
    check_env(env.unwrapped, skip_render_check=render_mode is None)
    env.reset(seed=0)
    frame = env.render() if render_mode else None
    if render_mode == "ansi":
        assert isinstance(frame, str) and "[" in frame
    elif render_mode == "rgb_array":
        assert frame.dtype == np.uint8 and frame.shape[2] == 3


def test_sutton_barto_example_4_1_values():
    mdp = sutton_barto_4x4().to_mdp()
    result = dp.policy_evaluation(mdp, np.full((16, 4), 0.25), 1.0)
    assert np.allclose(result.V.reshape(4, 4), [[0, -14, -20, -22], [-14, -18, -20, -20],
                                                [-20, -20, -18, -14], [-22, -20, -14, 0]])
    assert np.isclose(result.Q[11, DOWN], -1.0) and np.isclose(result.Q[7, DOWN], -15.0)


def test_goal_3x3_value_iteration_tables():
    mdp = goal_3x3().to_mdp()
    result = dp.value_iteration(mdp, 0.9, sweeps=2)
    assert np.allclose(result.history[1].reshape(3, 3), [[-1, -1, -1], [-1, -1, 10], [-1, 10, 0]])
    assert np.allclose(result.history[2].reshape(3, 3), [[-1.9, -1.9, 8], [-1.9, 8, 10],
                                                         [8, 10, 0]])


def test_env_and_mdp_agree():
    env = GridWorldEnv(walls=[(1, 1)], slip=0.2, rewards={(2, 1): -5.0})
    mdp = env.to_mdp()
    same = from_gymnasium(env)
    live = ~mdp.terminal
    assert np.allclose(same.P[live], mdp.P[live]) and np.allclose(same.R[live], mdp.R[live])
    # sample one (state, action) often: the frequencies approach P
    env.reset(seed=0)
    counts = np.zeros(16)
    for _ in range(4000):
        env.unwrapped.s = 6
        s2, *_ = env.step(LEFT)
        counts[s2] += 1
    assert np.allclose(counts / 4000, mdp.P[6, LEFT], atol=0.03)


def test_moves_walls_and_rewards():
    env = GridWorldEnv(shape=(3, 3), terminals={(2, 2): 10.0}, walls=[(0, 1)], start=(0, 0),
                       bump_reward=-2.0)
    env.reset(seed=0)
    assert env.step(RIGHT)[:3] == (0, -2.0, False)   # wall: stay, bump reward
    assert env.step(UP)[:3] == (0, -2.0, False)      # edge
    assert env.step(DOWN)[:3] == (3, -1.0, False)
    env.unwrapped.s = 5
    assert env.step(DOWN)[:3] == (8, 10.0, True)


def test_seeds_are_honoured():
    env = GridWorldEnv(slip=0.5)
    def rollout(seed):
        obs, _ = env.reset(seed=seed)
        path = [obs]
        for a in [0, 1, 2, 3, 1, 1]:
            path.append(env.step(a)[0])
        return path
    assert rollout(4) == rollout(4)
    assert len({tuple(rollout(seed)) for seed in range(10)}) > 1


def test_bad_settings():
    with pytest.raises(ValueError, match="preset"):
        GridWorldEnv(preset="5x5")
    with pytest.raises(ValueError, match="outside"):
        GridWorldEnv(terminals={(4, 0): 0.0})
    with pytest.raises(ValueError, match="terminal cell"):
        GridWorldEnv(terminals={})
    with pytest.raises(ValueError, match="two roles"):
        GridWorldEnv(walls=[(0, 0)])
    with pytest.raises(ValueError, match="slip"):
        GridWorldEnv(slip=1.5)
    with pytest.raises(TypeError, match="unknown settings"):
        GridWorldEnv(size=4)
    with pytest.raises(ValueError, match="action"):
        env = GridWorldEnv()
        env.reset(seed=0)
        env.step(4)


def test_default_terminals_outside_a_small_grid_say_so():
    with pytest.raises(ValueError, match="default terminals"):
        GridWorldEnv(shape=(2, 2))


def test_grid_plots_draw_values_and_arrows():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rlcourse.plotting.grids import plot_policy, plot_values

    mdp = goal_3x3().to_mdp()
    result = dp.value_iteration(mdp, 0.9)
    fig, (left, right) = plt.subplots(1, 2)
    plot_values(left, result.V, (3, 3), title="v*")
    plot_policy(right, result.policy, (3, 3), mask=mdp.terminal, values=result.V)
    assert left.get_title() == "v*" and len(left.texts) == 9
    assert len([t for t in right.texts if t.get_text() == ""]) == 8  # one arrow per live cell
    with pytest.raises(ValueError, match="do not fill"):
        plot_values(left, np.zeros(8), (3, 3))
    plt.close(fig)


def test_jumps_5x5_is_sutton_bartos_example_3_5():
    from rlcourse.envs.gridworld import jumps_5x5

    mdp = jumps_5x5()
    assert mdp.n_states == 25 and not mdp.terminal.any()
    for a in range(4):                                   # A -> A' (+10), B -> B' (+5)
        assert mdp.P[1, a, 21] == 1 and mdp.R[1, a] == 10
        assert mdp.P[3, a, 13] == 1 and mdp.R[3, a] == 5
    assert mdp.R[0, LEFT] == -1 and mdp.P[0, LEFT, 0] == 1    # off the grid: stay, -1
    assert mdp.R[6, DOWN] == 0 and mdp.P[6, DOWN, 11] == 1


