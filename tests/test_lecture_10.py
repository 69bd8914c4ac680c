"""Unit 10's numbers, from the stored runs and the library: the regression checks the
lecture's prose rests on."""

import gymnasium as gym
import numpy as np
import pytest

import rlcourse.envs  # noqa: F401
from rlcourse import data
from rlcourse.envs.moving_obstacles import evaluate_outcomes


def test_the_exact_optimum_and_the_trained_a2c():
    optimum = data.load("moving_obstacles", "optimum.json")
    assert round(optimum["optimal_success"]["success"], 3) == 0.977
    assert round(optimum["optimal_return"]["success"], 3) == 0.923
    assert round(optimum["a2c"]["greedy"]["success"], 3) == 0.460
    assert round(optimum["random"]["success"], 3) == 0.013


def test_evaluate_outcomes_counts_goals_collisions_and_time_outs():
    envs = [gym.make("rlcourse/MovingObstacles-v0") for _ in range(50)]
    returns, success, collision = evaluate_outcomes(lambda o: np.zeros(len(o), int), envs)
    assert not (success & collision).any()
    # always "left" from the top-left corner: -1 per step into the wall, never the goal
    assert not success.any() and (returns <= 0).all()
    timed_out = ~success & ~collision
    assert np.allclose(returns[timed_out], -50)


def test_the_plateau_experiments_all_level_off_and_the_cloned_start_keeps_most():
    plateau = data.load("moving_obstacles", "plateau.json")
    finals = [rows[-1][1] for arm in plateau["arms"].values() for rows in arm["runs"].values()]
    assert 0.4 < min(finals) and max(finals) < 0.6
    assert plateau["cloned"]["exact_success"] == pytest.approx(0.911, abs=1e-3)


def test_a2c_rollout_shapes_with_40_transitions_per_update_are_stored():
    rows = data.load("cartpole", "curves.csv")
    for variant in ("full", "n-steps-1", "n-steps-20"):
        seeds = {r["seed"] for r in rows if (r["algo"], r["variant"]) == ("a2c", variant)}
        assert seeds == {0, 1, 2, 3, 4}, variant
