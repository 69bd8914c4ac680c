"""rlcourse/PointGoal-v0: Gymnasium's checker, the goal-environment interface, the dynamics."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlcourse.envs  # noqa: F401  (registers rlcourse/PointGoal-v0)
from rlcourse.envs.point_goal import PointGoalEnv


def test_passes_gymnasiums_environment_checker():
    check_env(gym.make("rlcourse/PointGoal-v0", render_mode="rgb_array").unwrapped,
              skip_render_check=False)


def test_registration_has_a_20_step_time_limit_and_never_terminates():
    env = gym.make("rlcourse/PointGoal-v0")
    env.reset(seed=0)
    ends = []
    for _ in range(20):
        _, _, terminated, truncated, _ = env.step(np.zeros(2, np.float32))
        ends.append((terminated, truncated))
    assert ends[:-1] == [(False, False)] * 19 and ends[-1] == (False, True)


def test_same_seed_same_start_and_goal():
    a, b = PointGoalEnv(), PointGoalEnv()
    obs_a, _ = a.reset(seed=3)
    obs_b, _ = b.reset(seed=3)
    for key in obs_a:
        assert np.array_equal(obs_a[key], obs_b[key])
    assert np.linalg.norm(obs_a["observation"] - obs_a["desired_goal"]) >= 0.2


def test_moves_by_max_speed_times_the_action_and_stops_at_the_edge():
    env = PointGoalEnv(max_speed=0.2)
    env.reset(seed=0)
    env.position = np.array([0.0, 0.95], np.float32)
    obs, *_ = env.step(np.array([0.5, 1.0], np.float32))
    assert np.allclose(obs["observation"], [0.1, 1.0])
    obs, *_ = env.step(np.array([3.0, 0.0], np.float32))           # clipped to 1
    assert np.allclose(obs["observation"], [0.3, 1.0])
    assert np.array_equal(obs["achieved_goal"], obs["observation"])


def test_reward_and_success_within_the_threshold_only():
    env = PointGoalEnv(distance_threshold=0.1)
    env.reset(seed=0)
    env.goal = np.array([0.5, 0.5], np.float32)
    env.position = np.array([0.5, 0.32], np.float32)
    _, reward, terminated, _, info = env.step(np.array([0.0, 0.5], np.float32))   # to 0.42
    assert reward == 0.0 and info["is_success"] == 1.0 and not terminated
    _, reward, _, _, info = env.step(np.array([0.0, 1.0], np.float32))            # to 0.62
    assert reward == -1.0 and info["is_success"] == 0.0
    assert np.isclose(info["distance"], 0.12, atol=1e-6)


def test_compute_reward_takes_batches_of_goals():
    env = PointGoalEnv(distance_threshold=0.1)
    achieved = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    desired = np.array([[0.05, 0.0], [0.2, 0.0], [1.0, 1.0]])
    assert env.compute_reward(achieved, desired, {}).tolist() == [0.0, -1.0, 0.0]
    assert env.compute_reward(achieved[None], desired[None], {}).shape == (1, 3)


def test_renders_text_and_pictures():
    env = PointGoalEnv(render_mode="ansi")
    env.reset(seed=1)
    text = env.render()
    assert text.count("P") == 1 and text.count("G") <= 1
    picture = PointGoalEnv(render_mode="rgb_array")
    picture.reset(seed=1)
    assert picture.render().shape == (64, 64, 3)


@pytest.mark.parametrize("kwargs, message", [
    (dict(max_speed=0.0), "max_speed"), (dict(distance_threshold=0.7), "distance_threshold"),
    (dict(render_mode="human"), "render_mode")])
def test_bad_arguments_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PointGoalEnv(**kwargs)


def test_a_bad_action_is_named():
    env = PointGoalEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="two finite numbers"):
        env.step(np.array([np.nan, 0.0]))


def test_ddpg_her_relabels_only_with_replay_k_and_repeats_itself():
    from rlcourse.deep.point_goal_ddpg import ddpg_her

    a = ddpg_her(episodes=4, replay_k=4, seed=1, updates=2, eval_every=2, eval_episodes=5)
    b = ddpg_her(episodes=4, replay_k=4, seed=1, updates=2, eval_every=2, eval_episodes=5)
    plain = ddpg_her(episodes=4, replay_k=0, seed=1, updates=2, eval_every=2, eval_episodes=5)
    assert a == b and a["episodes"] == [2, 4] and len(a["train_success"]) == 4
    # relabelled goals are goals the point reached: many rewards of 0; without, almost none
    assert a["zero_reward_share"] > 0.2 and plain["zero_reward_share"] < 0.05
