"""Unit 05's numbers, kept here so the lecture can assert only what its prose claims."""

import numpy as np
import pytest

from rlcourse import data, policies, tabular
from rlcourse.tabular import toytext


def test_frozenlake_optima_are_the_course_numbers():
    optimum = {size: toytext.best_success_within_limit(toytext.make_frozenlake(size))
               for size in toytext.FROZENLAKE_MAPS}
    assert round(optimum["4x4"], 4) == 0.7442 and round(optimum["8x8"], 4) == 0.9132
    assert toytext.stationary_success(toytext.make_frozenlake("4x4"), 0.99) == 0.7365


def test_the_lectures_explicit_4x4_call_is_the_stored_table():
    # the call the lecture shows, hyperparameters written out, learns the stored table exactly
    n_episodes, decay = 20_000, 16_000
    result = tabular.q_learning(tabular.ToyTextModel(toytext.make_frozenlake("4x4")), n_episodes,
                                alpha=policies.linear_schedule(0.1, 0.01, decay), gamma=0.99,
                                epsilon=policies.linear_schedule(1.0, 0.0, decay), seed=0)
    tables = data.load("frozenlake", "frozenlake_tables.npz")
    assert np.array_equal(result.Q, tables["q_learning_4x4"])
    evaluation = tabular.evaluate(toytext.make_frozenlake("4x4"), result.policy, 10_000, seed=1)
    assert evaluation.success_rate == pytest.approx(0.7365, abs=1e-4)


def test_the_8x8_table_is_within_0021_of_the_optimum():
    tables = data.load("frozenlake", "frozenlake_tables.npz")
    lake = toytext.make_frozenlake("8x8")
    success = tabular.evaluate(lake, tabular.greedy_policy(tables["q_learning_8x8"]), 10_000,
                               seed=1).success_rate
    assert success == pytest.approx(0.8920, abs=1e-4)
    assert round(toytext.best_success_within_limit(lake) - success, 4) == 0.0212


def test_make_frozenlake_names_the_sizes():
    assert toytext.make_frozenlake("8x8").spec.max_episode_steps == 200
    with pytest.raises(ValueError, match="4x4"):
        toytext.make_frozenlake("5x5")


def _bench_call(method_name, monkeypatch):
    """The arguments `rlcourse bench frozenlake` trains its 8x8 table with (the training
    itself replaced by a recorder): tests/test_train_reproduce.py holds that training to
    the stored table, so a lecture call with the same arguments learns it too."""
    from rlcourse_machinery.bench import frozenlake as bench

    calls = {}
    monkeypatch.setattr(tabular, method_name,
                        lambda model, episodes, **kwargs: calls.update(episodes=episodes,
                                                                       **kwargs))
    bench.train(method_name, "8x8")
    return calls


def _same_call(got, episodes, alpha, gamma, epsilon):
    grid = range(0, episodes + 1, 250)
    assert (got["episodes"], got["gamma"], got["seed"]) == (episodes, gamma, 0)
    assert [got["alpha"](k) for k in grid] == [alpha(k) for k in grid]
    assert [got["epsilon"](k) for k in grid] == [epsilon(k) for k in grid]


def test_the_8x8_call_shown_in_the_lecture_is_the_stored_tables_call(monkeypatch):
    _same_call(_bench_call("q_learning", monkeypatch), 30_000,
               policies.linear_schedule(0.1, 0.01, 24_000), 0.995,
               policies.linear_schedule(1.0, 0.0, 24_000))


def test_the_sarsa_8x8_call_shown_in_unit_06_is_the_stored_tables_call(monkeypatch):
    _same_call(_bench_call("sarsa", monkeypatch), 30_000,
               policies.linear_schedule(0.1, 0.01, 30_000), 0.995,
               policies.harmonic_schedule(1000))
