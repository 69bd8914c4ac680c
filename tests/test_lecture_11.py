"""The numbers lecture 11 states, from the stored FetchSlide results and a live PointGoal run.

The lecture asserts each claim next to it; the exact values it rests on are pinned here, so
that a change of the stored results or of the learner shows up as a named failure.
"""

import numpy as np
import pytest

from rlcourse.data import load
from rlcourse.fetchslide import load_columns


def test_the_chosen_policy_held_out_rate_and_how_it_was_chosen():
    record = load("fetchslide", "policy.json")
    arm = load("fetchslide", "her_gamma095.json")
    assert [sum(e["success"]) for e in arm["evaluation"]] == [75, 64, 76]    # 215 of 300
    assert arm["evaluation"][0]["success"] == record["evaluation"]["success"]
    assert len(record["selection"]) == 32 and len(record["refined"]) == 5
    assert record["selection_seeds"] == [2_000_000, 2_000_099]
    assert record["refined_seeds"] == [2_000_000, 2_000_499]
    assert record["policy_steps"] == 1_725_000


def test_the_best_periodic_evaluation_overstates_the_held_out_rate():
    log = load_columns("her_eval.csv")
    assert len(log["steps"]) == 86 and log["success_rate"].max() == pytest.approx(0.80)
    assert log["steps"][np.argmax(log["success_rate"])] == 1_725_000


def test_the_elite_runs_numbers():
    it = load_columns("elite_report_iterations.csv")
    evals = load_columns("elite_report_eval.csv")
    sorted_it = load_columns("elite_sorted_iterations.csv")
    assert it["train_reached"][:50].mean() == pytest.approx(0.0092, abs=5e-4)
    assert it["train_reached"][-10:].mean() == pytest.approx(0.018, abs=5e-4)
    assert it["elite"].mean() == pytest.approx(1.48, abs=0.005)
    assert evals["success_rate"].max() == 0.0
    assert it["train_reached"][50:].mean() == pytest.approx(0.0155, abs=5e-4)
    assert sorted_it["train_reached"][50:].mean() == pytest.approx(0.0108, abs=5e-4)
    assert sorted_it["loss"][-1] == pytest.approx(0.30, abs=0.01)


def test_the_restarts_numbers():
    forget = load_columns("elite_forget5_iterations.csv")
    it = load_columns("elite_report_iterations.csv")
    branch = forget["iteration"] > 60
    assert int(round(forget["train_reached"][branch].sum() * 100)) == 24
    assert int(round(it["train_reached"][:79][branch].sum() * 100)) == 22
    assert it["buffer"][:79][branch].mean() == pytest.approx(65.6, abs=0.05)


def test_the_arms_numbers():
    chosen = {name: sum(sum(e["success"]) for e in load("fetchslide", f"{name}.json")["evaluation"])
              for name in ("her_gamma098", "her_gamma095", "her_batch1024", "her_futureactual",
                           "her_mrl_exploration")}
    assert chosen == {"her_gamma098": 207, "her_gamma095": 215, "her_batch1024": 210,
                      "her_futureactual": 206, "her_mrl_exploration": 185}
    steps = {name: load("fetchslide", f"{name}.json")["steps"]
             for name in ("her_gamma095", "her_batch1024")}
    assert steps == {"her_gamma095": 2_172_800, "her_batch1024": 1_382_000}


def test_the_same_ddpg_learns_point_goal_with_her_and_not_without():
    from rlcourse.deep.point_goal_ddpg import ddpg_her

    with_her, without = ddpg_her(60, 4, 0), ddpg_her(60, 0, 0)
    assert with_her["test_success"][-1] >= 0.5 and max(without["test_success"]) <= 0.1
    assert with_her["zero_reward_share"] > 0.25 and without["zero_reward_share"] < 0.01
