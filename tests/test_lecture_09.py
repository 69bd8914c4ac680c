"""Unit 09's numbers, from the stored runs: the regression checks the lecture's prose rests on."""

import numpy as np
import pytest

from rlcourse import data


def _runs(rows, variant, field="mean_return", algo="dqn"):
    seeds = sorted({r["seed"] for r in rows if (r.get("algo", algo), r["variant"]) == (algo, variant)})
    return np.array([[r[field] for r in rows if (r.get("algo", algo), r["variant"], r["seed"])
                      == (algo, variant, s) and r[field] is not None] for s in seeds])


def test_the_full_dqn_first_solves_cartpole_at_the_steps_the_lecture_prints():
    rows = data.load("cartpole", "curves.csv")
    runs = _runs(rows, "full")
    steps = np.array([r["step"] for r in rows if (r["algo"], r["variant"], r["seed"])
                      == ("dqn", "full", 0)])
    assert [int(steps[np.argmax(run >= 475)]) for run in runs] == [22000, 34000, 42000,
                                                                    12000, 40000]


def test_without_a_target_network_the_values_pass_1e8():
    diagnostics = data.load("cartpole", "dqn_diagnostics.csv")
    q = _runs(diagnostics, "no-target", "q_batch")
    assert q.shape[0] == 5 and (q[:, -1] > 1e8).all() and (q[:, 0] > 100).all()
    assert (_runs(diagnostics, "full", "q_batch").max(axis=1) < 120).all()


def test_the_max_target_and_double_dqns_diagnostics_are_stored_for_five_seeds():
    diagnostics = data.load("cartpole", "dqn_diagnostics.csv")
    for variant in ("full", "single-q"):
        assert sorted({r["seed"] for r in diagnostics if r["variant"] == variant}) == \
            [0, 1, 2, 3, 4], variant


def test_the_taxi_dqn_reaches_the_optimum_on_one_seed_of_five():
    rows = data.load("dqn_grids", "grids.csv")
    finals = {s: [r["mean_return"] for r in rows if (r["env"], r["method"], r["seed"])
                  == ("taxi", "dqn", s)][-1] for s in range(5)}
    assert sum(abs(v - 7.93) < 0.1 for v in finals.values()) == 1
    assert finals[0] == pytest.approx(7.914)


def test_the_taxi_optimum_is_unit_06s():
    import gymnasium as gym

    from rlcourse import dp, mdp

    taxi = gym.make("Taxi-v4")
    best = dp.value_iteration(mdp.from_gymnasium(taxi), 1.0, theta=1e-10, keep_history=False)
    assert float(best.V @ taxi.unwrapped.initial_state_distrib) == pytest.approx(7.93, abs=5e-3)
