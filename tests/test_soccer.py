"""Grid soccer: the rules (possession, carrying, Littman's blocking rule, kicks, goals, the
step limit), the two-team interfaces, check_env, and independent REINFORCE learning."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlcourse.envs  # noqa: F401  (registers the ids)
from rlcourse.envs.soccer import DOWN, KICK, LEFT, RIGHT, STAY, TEAM_A, TEAM_B, UP, GridSoccerEnv


def place(env, a, b, ball=None, possession=TEAM_A):
    """Put the players (and the ball) where a test wants them."""
    env.reset(seed=0)
    env.positions = np.array([a, b])
    env.possession = possession
    env.ball = np.array(ball if ball is not None else (a if possession == TEAM_A else b))


@pytest.mark.parametrize("kwargs", [{}, {"opponent": "random"}, {"render_mode": "ansi"},
                                    {"render_mode": "rgb_array"}, {"width": 5, "height": 4,
                                                                   "goal_width": 2}])
def test_check_env(kwargs):
    # through gymnasium.make, so that the checker also tries the other render modes
    check_env(gym.make("rlcourse/GridSoccer-v0", **kwargs).unwrapped, skip_render_check=False)


def test_registered_id_and_spaces():
    env = gym.make("rlcourse/GridSoccer-v0")
    assert env.action_space == gym.spaces.MultiDiscrete([6, 6])
    assert env.observation_space == gym.spaces.MultiDiscrete([5, 7, 5, 7, 5, 7, 3])
    assert gym.make("rlcourse/GridSoccer-v0", opponent="random").action_space == gym.spaces.Discrete(6)


def test_carrying_the_ball_and_scoring_a_goal():
    env = GridSoccerEnv()
    place(env, (2, 5), (0, 0))
    obs, reward, terminated, _, info = env.step([RIGHT, STAY])
    assert tuple(env.positions[0]) == (2, 6) and tuple(env.ball) == (2, 6) and reward == 0
    obs, reward, terminated, truncated, info = env.step([RIGHT, STAY])
    assert terminated and not truncated and reward == 1.0 and info["scorer"] == "A"
    assert info["rewards"] == (1.0, -1.0)


def test_no_goal_outside_the_goal_mouth_and_no_own_goal():
    env = GridSoccerEnv()
    place(env, (0, 6), (4, 0))  # row 0 is outside the mouth (rows 1..3)
    _, reward, terminated, _, _ = env.step([RIGHT, STAY])
    assert not terminated and tuple(env.positions[0]) == (0, 6)
    place(env, (2, 0), (4, 6))
    _, reward, terminated, _, _ = env.step([LEFT, STAY])  # into its own goal: blocked
    assert not terminated and tuple(env.positions[0]) == (2, 0)


def test_littmans_rule_moving_into_the_other_player_hands_over_the_ball():
    env = GridSoccerEnv()
    place(env, (2, 3), (2, 4))
    env.step([RIGHT, STAY])
    assert env.possession == TEAM_B and tuple(env.positions[0]) == (2, 3)
    assert tuple(env.ball) == (2, 4)
    place(env, (2, 3), (2, 4), possession=TEAM_B)  # the defender bumps into the carrier
    env.step([RIGHT, STAY])
    assert env.possession == TEAM_B


def test_kick_flies_and_scores_or_is_caught_or_lies_loose():
    env = GridSoccerEnv()  # kick distance 3
    place(env, (2, 4), (0, 0))
    _, reward, terminated, _, _ = env.step([KICK, STAY])
    assert terminated and reward == 1.0
    place(env, (2, 1), (2, 3))
    env.step([KICK, STAY])
    assert env.possession == TEAM_B and tuple(env.ball) == (2, 3)
    place(env, (2, 1), (0, 0))
    env.step([KICK, STAY])
    assert env.possession == 0 and tuple(env.ball) == (2, 4)
    env.step([STAY, RIGHT])  # B walks away; nobody picks the ball up
    assert env.possession == 0
    env.positions[1] = (2, 5)
    env.step([STAY, LEFT])  # B steps onto the loose ball
    assert env.possession == TEAM_B and tuple(env.ball) == (2, 4)


def test_team_b_scores_on_the_left_and_gets_minus_one_for_a():
    env = GridSoccerEnv()
    place(env, (0, 6), (2, 0), possession=TEAM_B)
    _, reward, terminated, _, info = env.step([STAY, LEFT])
    assert terminated and reward == -1.0 and info["scorer"] == "B"


def test_step_limit_truncates():
    env = GridSoccerEnv(max_steps=3)
    env.reset(seed=0)
    flags = [env.step([STAY, STAY])[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]


def test_mirrored_views_and_actions():
    env = GridSoccerEnv()
    obs = np.array([2, 1, 3, 5, 3, 5, TEAM_B])
    view = env.observation_for(obs, 1)
    np.testing.assert_array_equal(view, [3, 1, 2, 5, 3, 1, TEAM_A])
    np.testing.assert_array_equal(env.observation_for(obs, 0), obs)
    assert GridSoccerEnv.action_for(RIGHT, 1) == LEFT and GridSoccerEnv.action_for(UP, 1) == UP
    assert GridSoccerEnv.action_for(KICK, 1) == KICK and GridSoccerEnv.action_for(DOWN, 0) == DOWN


def test_callable_opponent_sees_its_own_side():
    seen = []

    def opponent(view):
        seen.append(view.copy())
        return RIGHT  # in B's own frame: towards A's goal, i.e. LEFT on the field

    env = GridSoccerEnv(opponent=opponent)
    env.reset(seed=0)
    env.possession, env.ball = TEAM_A, env.positions[0].copy()
    env.step(STAY)
    assert tuple(env.positions[1]) == (2, 4)
    assert seen[0][0] == 2 and seen[0][1] == 1  # B sees itself at column 1 of its frame


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="goal_width"):
        GridSoccerEnv(height=5, goal_width=2)
    with pytest.raises(ValueError, match="opponent"):
        GridSoccerEnv(opponent="smart")
    env = GridSoccerEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="both teams"):
        env.step(3)


def test_same_seed_same_game():
    def game(seed):
        env = GridSoccerEnv(opponent="random")
        obs, _ = env.reset(seed=seed)
        trace = [obs]
        for action in np.random.default_rng(0).integers(6, size=50):
            obs, _, terminated, truncated, _ = env.step(int(action))
            trace.append(obs)
            if terminated or truncated:
                break
        return np.array(trace)

    np.testing.assert_array_equal(game(4), game(4))


def test_independent_reinforce_beats_the_random_team():
    from rlcourse_machinery.train.reinforce_soccer import RandomTeam, make_agent, train_independent, win_rates

    agent, _, log = train_independent(300, seed=0, eval_every=300, eval_episodes=100,
                                      against_random=True)
    assert [row["episode"] for row in log] == [0, 300]
    assert log[-1]["A_vs_random"]["win"] > log[0]["A_vs_random"]["win"]
    rates = win_rates(make_agent(0), RandomTeam(1), 20)
    assert sum(rates.values()) == pytest.approx(1.0)
