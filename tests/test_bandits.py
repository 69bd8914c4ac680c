"""Tests of rlcourse.bandits (unit 01) and `rlcourse bench testbed`."""

import json

import numpy as np
import pytest

from rlcourse import bandits
from rlcourse.bandits import (UCB, UCB1, BernoulliTestbed, BernoulliThompson, EpsilonGreedy,
                              EpsilonGreedyAgent, GaussianTestbed, GaussianThompson,
                              GradientBandit, MultiArmedBandit, RandomWalkTestbed,
                              ThompsonSamplingAgent, UCB1Agent, play, simulate)


# --- testbeds and simulate ----------------------------------------------------------------

def test_gaussian_testbed_values_and_rewards_follow_section_2_3():
    testbed = GaussianTestbed(k=10, runs=4000, seed=0)
    assert testbed.q_star.shape == (4000, 10)
    assert abs(testbed.q_star.mean()) < 0.02 and abs(testbed.q_star.std() - 1) < 0.02
    rng = np.random.default_rng(1)
    actions = np.full(4000, 3)
    noise = np.concatenate([testbed.pull(actions, rng) - testbed.q_star[:, 3]
                            for _ in range(5)])
    assert abs(noise.mean()) < 0.03 and abs(noise.std() - 1) < 0.03
    shifted = GaussianTestbed(runs=4000, mean=4.0, seed=0)
    assert np.allclose(shifted.q_star, testbed.q_star + 4.0)


def test_bernoulli_testbed_pays_zero_or_one_with_its_probabilities():
    testbed = BernoulliTestbed(k=5, runs=20000, seed=3)
    assert ((testbed.q_star >= 0) & (testbed.q_star < 1)).all()
    rewards = testbed.pull(np.zeros(20000, dtype=int), np.random.default_rng(0))
    assert set(np.unique(rewards)) <= {0.0, 1.0}
    assert abs(rewards.mean() - testbed.q_star[:, 0].mean()) < 0.01


def test_random_walk_testbed_starts_equal_and_walks_with_the_given_std():
    """S&B Exercise 2.5: q*(a) = 0 for all a, then N(0, 0.01^2) increments every step."""
    testbed = RandomWalkTestbed(k=10, runs=5000, seed=0)
    assert np.array_equal(testbed.q_star, np.zeros((5000, 10)))
    testbed.drift()
    assert abs(testbed.q_star.std() - 0.01) < 0.0005
    for _ in range(99):
        testbed.drift()
    assert abs(testbed.q_star.std() - 0.1) < 0.005          # sqrt(100) x 0.01
    testbed.reset()
    assert np.array_equal(testbed.q_star, np.zeros((5000, 10)))


def test_simulate_resets_a_drifting_testbed_and_scores_against_the_current_values():
    testbed = RandomWalkTestbed(k=5, runs=300, walk_std=0.1, seed=1)
    first = simulate(EpsilonGreedy(0.1), testbed, steps=50, seed=2)
    after = testbed.q_star.copy()
    again = simulate(EpsilonGreedy(0.1), testbed, steps=50, seed=2)
    assert np.array_equal(first.rewards, again.rewards)     # the same walk, from the start
    assert np.array_equal(after, testbed.q_star)
    assert first.optimal[:, 0].all() and (first.regret[:, 0] == 0).all()  # all equal at t = 1
    assert not first.optimal[:, -1].all() and (first.regret >= 0).all()
    still = RandomWalkTestbed(k=5, runs=300, walk_std=0.0, seed=1)
    assert (simulate(EpsilonGreedy(0.1), still, 20, seed=2).regret == 0).all()


def test_constant_step_size_tracks_a_nonstationary_problem_better_exercise_2_5():
    testbed = RandomWalkTestbed(runs=300, seed=0)
    averages = simulate(EpsilonGreedy(0.1), testbed, 3000, seed=1)
    constant = simulate(EpsilonGreedy(0.1, alpha=0.1), testbed, 3000, seed=1)
    assert constant.rewards[:, -1000:].mean() > averages.rewards[:, -1000:].mean() + 0.1
    assert constant.optimal[:, -1000:].mean() > averages.optimal[:, -1000:].mean() + 0.1


def test_simulate_shapes_and_the_same_seed_gives_the_same_numbers():
    testbed = GaussianTestbed(runs=50, seed=0)
    first = simulate(EpsilonGreedy(0.1), testbed, steps=30, seed=7)
    again = simulate(EpsilonGreedy(0.1), testbed, steps=30, seed=7)
    other = simulate(EpsilonGreedy(0.1), testbed, steps=30, seed=8)
    for name in ("rewards", "optimal", "regret"):
        assert getattr(first, name).shape == (50, 30)
        assert np.array_equal(getattr(first, name), getattr(again, name))
    assert first.optimal.dtype == bool
    assert not np.array_equal(first.rewards, other.rewards)
    assert (first.regret >= 0).all()
    assert np.array_equal(first.regret == 0, first.optimal)


@pytest.mark.parametrize("agent", [EpsilonGreedy(0.1), UCB(2), GradientBandit(0.1),
                                   GaussianThompson()])
def test_every_vectorised_agent_is_reproducible(agent):
    testbed = GaussianTestbed(runs=20, seed=4)
    a = simulate(agent, testbed, 40, seed=1)
    b = simulate(agent, testbed, 40, seed=1)
    assert np.array_equal(a.rewards, b.rewards)


# --- the numbers of S&B Figures 2.2-2.4 --------------------------------------------------

def _last_100(agent, runs=1000, steps=1000, mean=0.0):
    result = simulate(agent, GaussianTestbed(runs=runs, mean=mean, seed=0), steps, seed=1)
    return result.rewards[:, -100:].mean(), result.optimal[:, -100:].mean()


def test_figure_2_2_epsilon_greedy_numbers():
    """S&B Fig 2.2 at step 1000: greedy ~1.05 / 37 %, eps 0.01 ~1.3 / 60 %, eps 0.1 ~1.4 / 80 %."""
    reward, optimal = _last_100(EpsilonGreedy(0.0))
    assert 0.95 < reward < 1.15 and 0.30 < optimal < 0.44
    reward, optimal = _last_100(EpsilonGreedy(0.01))
    assert 1.2 < reward < 1.4 and 0.52 < optimal < 0.68
    reward, optimal = _last_100(EpsilonGreedy(0.1))
    assert 1.3 < reward < 1.45 and 0.74 < optimal < 0.85


def test_figure_2_3_optimistic_greedy_beats_realistic_epsilon_greedy():
    optimistic = _last_100(EpsilonGreedy(0.0, alpha=0.1, initial=5.0), runs=500)
    realistic = _last_100(EpsilonGreedy(0.1, alpha=0.1), runs=500)
    assert optimistic[1] > realistic[1] + 0.04
    assert 0.78 < optimistic[1] < 0.92 and 0.70 < realistic[1] < 0.82


def test_figure_2_4_ucb_beats_epsilon_greedy():
    reward, optimal = _last_100(UCB(2.0), runs=500)
    assert 1.42 < reward < 1.58
    assert reward > _last_100(EpsilonGreedy(0.1), runs=500)[0] + 0.05


def test_figure_2_5_gradient_bandit_with_baseline_on_the_mean_4_testbed():
    with_baseline = _last_100(GradientBandit(0.1), runs=300, mean=4.0)
    without = _last_100(GradientBandit(0.1, baseline=False), runs=300, mean=4.0)
    assert 0.75 < with_baseline[1] < 0.9
    assert without[1] < with_baseline[1] - 0.2


# --- agents' update rules --------------------------------------------------------------------

def test_sample_average_estimates_are_the_means_of_the_rewards_seen():
    agent = EpsilonGreedy(0.5)
    agent.reset(runs=3, k=4, rng=np.random.default_rng(0))
    rng = np.random.default_rng(1)
    seen = [[[] for _ in range(4)] for _ in range(3)]
    for _ in range(50):
        actions = agent.act()
        rewards = rng.normal(size=3)
        agent.update(actions, rewards)
        for run, (a, r) in enumerate(zip(actions, rewards)):
            seen[run][a].append(r)
    for run in range(3):
        for a in range(4):
            expected = np.mean(seen[run][a]) if seen[run][a] else 0.0
            assert agent.Q[run, a] == pytest.approx(expected, abs=1e-12)
            assert agent.N[run, a] == len(seen[run][a])


def test_constant_step_size_is_the_exponential_recency_weighted_average_eq_2_6():
    agent = EpsilonGreedy(0.0, alpha=0.1, initial=5.0)
    agent.reset(runs=1, k=1, rng=np.random.default_rng(0))
    rewards = np.random.default_rng(2).normal(size=20)
    for r in rewards:
        agent.update(agent.act(), np.array([r]))
    n = len(rewards)
    expected = 0.9 ** n * 5.0 + sum(0.1 * 0.9 ** (n - i) * r for i, r in enumerate(rewards, 1))
    assert agent.Q[0, 0] == pytest.approx(expected, abs=1e-12)


def test_greedy_with_zero_estimates_does_not_always_pick_arm_0():
    agent = EpsilonGreedy(0.0)
    agent.reset(runs=4000, k=10, rng=np.random.default_rng(0))
    counts = np.bincount(agent.act(), minlength=10)
    assert np.allclose(counts / 4000, 0.1, atol=0.02)


def test_ucb_tries_every_arm_once_first_and_uses_eq_2_10():
    agent = UCB(c=2.0)
    agent.reset(runs=200, k=5, rng=np.random.default_rng(0))
    rng = np.random.default_rng(1)
    chosen = []
    for _ in range(5):
        actions = agent.act()
        chosen.append(actions)
        agent.update(actions, rng.normal(size=200))
    assert (np.sort(np.stack(chosen, axis=1), axis=1) == np.arange(5)).all()
    expected_scores = agent.Q + 2.0 * np.sqrt(np.log(6) / agent.N)  # t = 6 now
    assert np.array_equal(agent.act(), expected_scores.argmax(axis=1))


def test_ucb1_uses_the_number_of_plays_so_far_and_c_sqrt_2():
    agent = UCB1()
    agent.reset(runs=100, k=3, rng=np.random.default_rng(0))
    rng = np.random.default_rng(1)
    for _ in range(3):
        actions = agent.act()
        agent.update(actions, rng.random(100))  # rewards in [0, 1), no ties
    assert (agent.N == 1).all()
    expected_scores = agent.Q + np.sqrt(2 * np.log(3) / agent.N)  # n = 3 plays so far
    assert np.array_equal(agent.act(), expected_scores.argmax(axis=1))
    assert repr(agent) == "UCB1()"


def test_gradient_bandit_update_is_eq_2_12_and_the_first_step_has_zero_advantage():
    agent = GradientBandit(alpha=0.5)
    agent.reset(runs=1, k=3, rng=np.random.default_rng(0))
    agent.act()
    agent.update(np.array([1]), np.array([2.0]))  # Rbar_1 = R_1: nothing to learn
    assert np.array_equal(agent.H, np.zeros((1, 3)))
    agent.act()
    agent.update(np.array([2]), np.array([4.0]))  # baseline Rbar_2 = R_1 = 2
    pi = np.full(3, 1 / 3)
    expected = 0.5 * (4.0 - 2.0) * (np.array([0, 0, 1]) - pi)
    assert np.allclose(agent.H[0], expected)
    assert agent.mean_reward[0] == pytest.approx(3.0)  # Rbar_3, the mean of R_1 and R_2
    assert agent.policy().sum() == pytest.approx(1.0)


def test_gradient_bandit_samples_from_its_softmax_policy():
    agent = GradientBandit()
    agent.reset(runs=20000, k=3, rng=np.random.default_rng(0))
    agent.H[:] = np.log([0.2, 0.5, 0.3])
    counts = np.bincount(agent.act(), minlength=3) / 20000
    assert np.allclose(counts, [0.2, 0.5, 0.3], atol=0.015)


def test_bernoulli_thompson_counts_successes_and_failures():
    agent = BernoulliThompson()
    agent.reset(runs=2, k=3, rng=np.random.default_rng(0))
    agent.update(np.array([0, 2]), np.array([1.0, 0.0]))
    assert np.array_equal(agent.a, [[2, 1, 1], [1, 1, 1]])
    assert np.array_equal(agent.b, [[1, 1, 1], [1, 1, 2]])
    with pytest.raises(ValueError, match="rewards 0 or 1"):
        agent.update(np.array([0, 0]), np.array([0.5, 1.0]))


def test_gaussian_thompson_posterior_is_the_conjugate_normal_one():
    agent = GaussianThompson(prior_mean=1.0, prior_std=2.0, reward_std=0.5)
    agent.reset(runs=1, k=2, rng=np.random.default_rng(0))
    agent.update(np.array([0]), np.array([3.0]))
    agent.update(np.array([0]), np.array([2.0]))
    mean, std = agent.posterior()
    precision = 1 / 4 + 2 / 0.25
    assert mean[0, 0] == pytest.approx((1.0 / 4 + 5.0 / 0.25) / precision)
    assert std[0, 0] == pytest.approx(precision ** -0.5)
    assert (mean[0, 1], std[0, 1]) == (pytest.approx(1.0), pytest.approx(2.0))


def test_thompson_has_lower_regret_than_epsilon_greedy_on_bernoulli_arms():
    testbed = BernoulliTestbed(k=10, runs=200, seed=0)
    thompson = simulate(BernoulliThompson(), testbed, 500, seed=1).regret.sum(axis=1).mean()
    greedy = simulate(EpsilonGreedy(0.1), testbed, 500, seed=1).regret.sum(axis=1).mean()
    assert thompson < 0.6 * greedy


# --- the single-run agents -----------------------------------------------------------------

def test_single_run_agents_play_and_learn_the_best_arm():
    for make in (lambda: EpsilonGreedyAgent(5, 0.1, seed=1), lambda: UCB1Agent(5, seed=1),
                 lambda: ThompsonSamplingAgent(5, seed=1)):
        bandit = MultiArmedBandit(5, seed=0)
        agent = make()
        rewards = play(agent, bandit, 2000)
        assert rewards.shape == (2000,) and set(np.unique(rewards)) <= {0.0, 1.0}
        counts = (agent.alpha + agent.beta - 2 if isinstance(agent, ThompsonSamplingAgent)
                  else agent.counts)
        assert np.argmax(counts) == np.argmax(bandit.probs), type(agent).__name__
        again = play(make(), MultiArmedBandit(5, seed=0), 2000)
        assert np.array_equal(rewards, again)


def test_single_run_epsilon_greedy_breaks_the_first_tie_at_random():
    firsts = {EpsilonGreedyAgent(4, 0.0, seed=s).select_arm() for s in range(40)}
    assert firsts == {0, 1, 2, 3}


def test_ucb1_agent_tries_each_arm_once_then_uses_the_bound():
    agent, bandit = UCB1Agent(4, seed=0), MultiArmedBandit(4, seed=1)
    play(agent, bandit, 4)
    assert (agent.counts == 1).all() and agent.t == 4
    scores = agent.values + np.sqrt(2 * np.log(4) / agent.counts)
    assert scores[agent.select_arm()] == scores.max()


# --- bad input --------------------------------------------------------------------------------

@pytest.mark.parametrize("make, match", [
    (lambda: EpsilonGreedy(epsilon=1.5), r"epsilon must be a number in \[0, 1\]"),
    (lambda: EpsilonGreedy(alpha=0.0), r"alpha must be a number in \(0, 1\]"),
    (lambda: UCB(c=-1), r"c must be a number in \[0, inf\)"),
    (lambda: GradientBandit(alpha=0), r"alpha must be a number in \(0, inf\)"),
    (lambda: BernoulliThompson(prior_a=0), r"prior_a must be a number in \(0, inf\)"),
    (lambda: GaussianThompson(prior_std=0), r"prior_std must be a number in \(0, inf\)"),
    (lambda: GaussianTestbed(k=0), "k must be an integer >= 1"),
    (lambda: BernoulliTestbed(runs=0), "runs must be an integer >= 1"),
    (lambda: simulate(UCB(), GaussianTestbed(runs=2), steps=0), "steps must be"),
    (lambda: EpsilonGreedyAgent(3, eps=-0.1), r"eps must be a number in \[0, 1\]"),
])
def test_bad_arguments_raise_clear_errors(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_a_fractional_count_is_refused_as_the_wrong_type():
    with pytest.raises(TypeError, match="runs must be an integer"):
        BernoulliTestbed(runs=2.5)


def test_simulate_refuses_a_single_run_agent_and_says_what_to_use():
    with pytest.raises(TypeError, match="single-run agents go with `play`"):
        simulate(EpsilonGreedyAgent(10, 0.1), GaussianTestbed(runs=2), steps=3)


# --- the benchmark ----------------------------------------------------------------------------

def test_bench_testbed_prints_one_json_object_with_the_five_agents(capsys):
    from rlcourse_machinery.cli import main

    assert main(["bench", "testbed", "--runs", "20", "--steps", "30", "--seed", "3",
                 "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert list(result) == ["greedy", "epsilon_0.01", "epsilon_0.1", "ucb_2", "gradient_0.1"]
    for entry in result.values():
        assert set(entry) == {"avg_reward", "optimal_fraction", "seconds", "cpu_seconds"}
        assert 0 <= entry["optimal_fraction"] <= 1 and entry["seconds"] >= 0
    assert main(["bench", "testbed", "--runs", "20", "--steps", "30", "--seed", "3",
                 "--json"]) == 0
    again = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [e["avg_reward"] for e in again.values()] == [e["avg_reward"]
                                                        for e in result.values()]


def test_bench_testbed_rejects_zero_runs(capsys):
    from rlcourse_machinery.cli import main

    assert main(["bench", "testbed", "--runs", "0", "--json"]) == 2
    assert "--runs must be an integer >= 1" in capsys.readouterr().err


def test_module_exports_exist():
    for name in bandits.__all__:
        assert hasattr(bandits, name)


# --- the exercise's checks catch the usual mistakes ------------------------------------------

def _failed(problem, function):
    from rlcourse_machinery.grading.checks.ex01_bandits import EXERCISE

    return {c.name: c.run(function)[1] for c in EXERCISE.checks_of(problem)
            if not c.run(function)[0]}


def test_checks_catch_argmax_without_random_ties_and_unseeded_exploration():
    first_max = _failed("01.epsilon_greedy", lambda Q, eps, rng: int(
        rng.integers(len(Q)) if rng.random() < eps else np.argmax(Q)))
    assert set(first_max) == {"breaks_ties_at_random", "other_arms_ties_and_epsilons"}
    assert "np.argmax always returns the first maximum" in first_max["breaks_ties_at_random"]
    unseeded = _failed("01.epsilon_greedy", lambda Q, eps, rng: int(
        np.random.randint(len(Q)) if np.random.rand() < eps
        else rng.choice(np.flatnonzero(Q == Q.max()))))
    assert "uses_the_generator_it_is_given" in unseeded


def test_checks_catch_a_copy_instead_of_an_in_place_update():
    def returns_copies(Q, N, action, reward):
        Q, N = Q.copy(), N.copy()
        N[action] += 1
        Q[action] += (reward - Q[action]) / N[action]
        return Q, N

    failed = _failed("01.update_estimate", returns_copies)
    assert len(failed) == 3 and "in place" in failed["first_reward_becomes_the_estimate"]


def test_checks_catch_nan_for_untried_arms_at_the_first_step():
    failed = _failed("01.ucb_scores", lambda Q, N, t, c: Q + c * np.sqrt(np.log(t) / N))
    # UCB at t = 1 is a visible check now, and the hidden one covers it on other inputs
    assert list(failed) == ["first_step_scores_are_all_infinite", "other_values_and_the_first_step"]
    assert "0 / 0 is nan" in failed["first_step_scores_are_all_infinite"]


def test_checks_catch_greedy_posterior_means_instead_of_sampling():
    def greedy_means(alpha, beta, pull, rng):
        arm = int(np.argmax(alpha / (alpha + beta)))
        reward = pull(arm)
        alpha[arm] += reward
        beta[arm] += 1 - reward
        return arm, reward

    failed = _failed("01.thompson_step", greedy_means)
    assert "samples_instead_of_taking_the_mean" in failed
    assert "largest mean alpha / (alpha + beta), which is greedy" in failed[
        "samples_instead_of_taking_the_mean"]
