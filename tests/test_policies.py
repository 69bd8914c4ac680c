"""Tests of rlcourse.policies: greedy and epsilon-greedy selection, UCB scores, schedules."""

import math

import numpy as np
import pytest

from rlcourse import policies
from rlcourse.policies import (as_schedule, constant_schedule, epsilon_greedy,
                               epsilon_greedy_probabilities, exponential_schedule, greedy,
                               harmonic_schedule, linear_schedule, ucb)


# --- greedy ---------------------------------------------------------------------------------

def test_greedy_breaks_ties_uniformly_and_only_among_maxima():
    rng = np.random.default_rng(0)
    picks = [greedy(np.array([1.0, 3.0, 0.0, 3.0, 3.0]), rng) for _ in range(3000)]
    counts = np.bincount(picks, minlength=5)
    assert counts[0] == counts[2] == 0
    assert np.allclose(counts[[1, 3, 4]] / 3000, 1 / 3, atol=0.03)
    assert isinstance(picks[0], int)


def test_greedy_of_a_row_without_a_tie_is_exact_and_draws_nothing():
    rng = np.random.default_rng(1)
    before = rng.bit_generator.state
    assert all(greedy(np.array([0.0, 0.5, 2.0, 1.0]), rng) == 2 for _ in range(50))
    assert rng.bit_generator.state == before


def test_greedy_of_a_batch_matches_numpy_without_ties_and_spreads_ties():
    rng = np.random.default_rng(1)
    values = rng.normal(size=(500, 7))
    assert np.array_equal(greedy(values, rng), values.argmax(axis=1))
    counts = np.bincount(greedy(np.zeros((4000, 4)), rng), minlength=4)
    assert np.allclose(counts / 4000, 0.25, atol=0.03)


def test_greedy_treats_infinities_as_tied_maxima():
    rng = np.random.default_rng(2)
    assert {greedy(np.array([np.inf, 5.0, np.inf]), rng) for _ in range(200)} == {0, 2}
    assert set(greedy(np.array([[np.inf, 5.0, np.inf]] * 200), rng)) == {0, 2}


def test_greedy_refuses_other_shapes():
    with pytest.raises(ValueError, match="one row"):
        greedy(np.zeros((2, 2, 2)), np.random.default_rng(0))


# --- epsilon-greedy -------------------------------------------------------------------------

def test_epsilon_greedy_frequencies_match_its_probabilities():
    rng = np.random.default_rng(1)
    q = np.array([0.0, 1.0, 0.5, 0.2])
    assert all(epsilon_greedy(q, 0.0, rng) == 1 for _ in range(100))
    counts = np.bincount([epsilon_greedy(q, 0.4, rng) for _ in range(20_000)], minlength=4)
    expected = epsilon_greedy_probabilities(q, 0.4)
    np.testing.assert_allclose(expected, [0.1, 0.7, 0.1, 0.1])
    np.testing.assert_allclose(counts / counts.sum(), expected, atol=0.015)
    with pytest.raises(ValueError, match="epsilon"):
        epsilon_greedy(q, 1.5, rng)


def test_epsilon_greedy_of_a_batch_explores_in_each_row():
    rng = np.random.default_rng(3)
    q = np.tile([0.0, 1.0, 0.5, 0.2], (20_000, 1))
    counts = np.bincount(epsilon_greedy(q, 0.4, rng), minlength=4)
    np.testing.assert_allclose(counts / counts.sum(), [0.1, 0.7, 0.1, 0.1], atol=0.015)
    assert np.all(epsilon_greedy(q, 0.0, rng) == 1)


def test_epsilon_greedy_probabilities_share_the_greedy_mass_among_ties():
    np.testing.assert_allclose(epsilon_greedy_probabilities([2.0, 2.0, 0.0], 0.3),
                               [0.1 + 0.35, 0.1 + 0.35, 0.1])
    batch = epsilon_greedy_probabilities([[2.0, 2.0, 0.0], [0.0, 1.0, 0.0]], 0.3)
    np.testing.assert_allclose(batch, [[0.45, 0.45, 0.1], [0.1, 0.8, 0.1]])


# --- UCB ------------------------------------------------------------------------------------

def test_ucb_is_eq_2_10_with_untried_arms_infinite():
    scores = ucb([0.5, 1.0, 0.0], [4, 1, 0], t=10, c=2.0)
    np.testing.assert_allclose(scores[:2], [0.5 + 2 * math.sqrt(math.log(10) / 4),
                                            1.0 + 2 * math.sqrt(math.log(10) / 1)])
    assert scores[2] == np.inf
    np.testing.assert_array_equal(ucb([0.5, 1.0], [3, 3], t=1, c=2.0), [0.5, 1.0])  # ln 1 = 0
    with pytest.raises(ValueError, match="c must be"):
        ucb([0.0], [1], t=2, c=-1)
    with pytest.raises(ValueError, match="t must be"):
        ucb([0.0], [1], t=0)


# --- schedules ------------------------------------------------------------------------------

def test_schedules():
    lin = linear_schedule(1.0, 0.1, 10)
    assert lin(0) == 1.0 and lin(5) == pytest.approx(0.55)
    assert lin(10) == lin(99) == pytest.approx(0.1)
    assert linear_schedule(1.0, 0.1, 0)(0) == 0.1
    with pytest.raises(ValueError, match="duration"):
        linear_schedule(1, 0, -1)
    exp = exponential_schedule(1.0, 0.05, 0.5)
    assert exp(1) == 0.5 and exp(10) == 0.05
    assert constant_schedule(0.3)(7) == 0.3
    harmonic = harmonic_schedule(100)
    assert harmonic(0) == 1.0 and harmonic(100) == 0.5 and harmonic(10**6) > 0


def test_as_schedule_keeps_schedules_and_wraps_numbers():
    assert as_schedule(0.2, "epsilon")(5) == 0.2
    lin = linear_schedule(1.0, 0.0, 4)
    assert as_schedule(lin, "epsilon") is lin
    with pytest.raises(TypeError, match="epsilon must be a number or a schedule"):
        as_schedule("fast", "epsilon")


def test_the_module_documents_every_public_name():
    for name in policies.__all__:
        assert getattr(policies, name).__doc__, name


def test_first_tie_rule_takes_the_first_maximum_and_draws_nothing():
    # DQN's rule (Mnih et al., SB3): a random tie-break would draw and change the run
    rng, twin = np.random.default_rng(3), np.random.default_rng(3)
    assert greedy(np.array([1.0, 4.0, 4.0, 4.0]), rng, ties="first") == 1
    batch = np.array([[2.0, 2.0], [0.0, 5.0], [7.0, 7.0]])
    assert greedy(batch, rng, ties="first").tolist() == [0, 1, 0]
    assert epsilon_greedy(batch, 0.0, rng, ties="first").tolist() == [0, 1, 0]
    assert rng.random() == twin.random()                      # nothing was drawn
    with pytest.raises(ValueError, match="ties must be 'random' or 'first'"):
        greedy(batch, rng, ties="last")
