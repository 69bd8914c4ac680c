"""Tests of rlcourse.tabular: the one-step updates, prediction, control, the toy-text model."""

import gymnasium as gym
import numpy as np
import pytest

from rlcourse import policies
from rlcourse import tabular as tb


# --- the greedy policy of a table ------------------------------------------------------------

def test_greedy_policy():
    Q = np.array([[0.0, 1.0], [2.0, 2.0], [-1.0, -3.0]])
    np.testing.assert_array_equal(tb.greedy_policy(Q), [1, 0, 0])  # ties: the lowest action
    result = tb.ControlResult(Q, np.zeros(1), np.zeros(1, dtype=int), np.zeros(1, dtype=bool))
    np.testing.assert_array_equal(result.policy, [1, 0, 0])
    with pytest.raises(ValueError, match="states, actions"):
        tb.greedy_policy(np.zeros(3))


def test_control_refuses_a_step_size_that_is_neither_a_number_nor_a_schedule():
    with pytest.raises(TypeError, match="alpha"):
        tb.q_learning(gym.make("FrozenLake-v1"), 1, alpha="fast")


# --- one-step updates -----------------------------------------------------------------------

def test_td0_update_bootstraps_except_from_terminal_states():
    V = np.array([0.0, 2.0, 5.0])
    delta = tb.td0_update(V, 0, -1.0, 2, False, alpha=0.5, gamma=0.9)
    assert delta == pytest.approx(-1 + 0.9 * 5.0) and V[0] == pytest.approx(0.5 * 3.5)
    V = np.array([0.0, 2.0, 5.0])
    tb.td0_update(V, 0, -1.0, 2, True, alpha=0.5, gamma=0.9)  # V[2] is ignored: terminal
    assert V[0] == pytest.approx(-0.5)


def test_q_learning_update_terminal_and_not():
    Q = np.zeros((3, 2))
    Q[2] = [4.0, 7.0]
    tb.q_learning_update(Q, 0, 1, 1.0, 2, False, 0.5, 0.9)
    assert Q[0, 1] == pytest.approx(0.5 * (1.0 + 0.9 * 7.0))
    tb.q_learning_update(Q, 1, 0, 1.0, 2, True, 0.5, 0.9)
    assert Q[1, 0] == pytest.approx(0.5)


def test_sarsa_and_expected_sarsa_updates():
    Q = np.zeros((3, 2))
    Q[2] = [4.0, 7.0]
    tb.sarsa_update(Q, 0, 0, -1.0, 2, 0, False, 0.5, 1.0)     # uses Q(S', A') = 4, not the max
    assert Q[0, 0] == pytest.approx(0.5 * 3.0)
    tb.sarsa_update(Q, 1, 1, -1.0, 2, None, True, 0.5, 1.0)
    assert Q[1, 1] == pytest.approx(-0.5)
    Q2 = np.zeros((3, 2)); Q2[2] = [4.0, 7.0]
    tb.expected_sarsa_update(Q2, 0, 0, 0.0, 2, False, 1.0, 1.0, epsilon=0.2)
    assert Q2[0, 0] == pytest.approx(0.1 * 4.0 + 0.9 * 7.0)
    Q5 = np.array([[0.0, 0.0, 0.0], [1.0, 3.0, 3.0]])  # tied greedy actions share 1 - epsilon
    tb.expected_sarsa_update(Q5, 0, 0, 0.0, 1, False, 1.0, 1.0, epsilon=0.3)
    pi = policies.epsilon_greedy_probabilities(Q5[1], 0.3)
    assert Q5[0, 0] == pytest.approx(pi @ Q5[1]) and Q5[0, 0] == pytest.approx(0.1 + 0.9 * 3)
    Q3 = Q2.copy(); Q4 = Q2.copy()  # epsilon = 0: expected SARSA is Q-learning
    tb.expected_sarsa_update(Q3, 1, 0, 1.0, 2, False, 0.5, 0.9, epsilon=0.0)
    tb.q_learning_update(Q4, 1, 0, 1.0, 2, False, 0.5, 0.9)
    np.testing.assert_allclose(Q3, Q4)


# --- prediction -------------------------------------------------------------------------------

DRIVING_HOME = tb.Episode(states=[0, 1, 2, 3, 4, 5], rewards=[5, 15, 10, 10, 3])
PREDICTED_TO_GO = np.array([30.0, 35.0, 15.0, 10.0, 3.0, 0.0])


def test_driving_home_changes_of_s_and_b_figure_6_1():
    np.testing.assert_allclose(tb.mc_errors(DRIVING_HOME, PREDICTED_TO_GO), [13, 3, 8, 3, 0])
    np.testing.assert_allclose(tb.td_errors(DRIVING_HOME, PREDICTED_TO_GO), [10, -5, 5, 3, 0])


def test_first_and_every_visit_mc():
    episode = tb.Episode(states=[0, 0, 1, 2], rewards=[1.0, 2.0, 3.0])  # G = 6, 5, 3
    first = tb.mc_prediction([episode], 3)
    every = tb.mc_prediction([episode], 3, first_visit=False)
    np.testing.assert_allclose(first, [6.0, 3.0, 0.0])
    np.testing.assert_allclose(every, [5.5, 3.0, 0.0])
    constant = tb.mc_prediction([episode, episode], 3, alpha=0.5)
    np.testing.assert_allclose(constant[0], 0.75 * 6.0)
    V, values = tb.mc_prediction([episode], 3, history=True)
    assert values.shape == (2, 3) and np.all(values[0] == 0)


def test_episode_must_have_one_more_state_than_rewards():
    with pytest.raises(ValueError, match="one more state"):
        tb.Episode(states=[0, 1], rewards=[1.0, 2.0])


def random_walk():
    """S&B Example 6.2 as a one-row frozen lake: H A B C D E G, start at C (state 3)."""
    env = gym.make("FrozenLake-v1", desc=["HFFSFFG"], is_slippery=False)
    policy = np.zeros((7, 4))
    policy[:, [0, 2]] = 0.5  # LEFT or RIGHT with equal probability
    return env, policy


def test_td0_and_mc_prediction_of_the_random_walk():
    env, policy = random_walk()
    env = tb.ToyTextModel(env)
    rng = np.random.default_rng(0)
    episodes = [tb.run_episode(env, policy, rng, seed=0 if i == 0 else None)
                for i in range(3000)]
    assert all(e.terminated for e in episodes)
    true = np.arange(1, 6) / 6
    V_td = tb.td0_prediction(episodes, 7, alpha=0.01, initial_value=0.5)
    V_mc = tb.mc_prediction(episodes, 7)
    np.testing.assert_allclose(V_td[1:6], true, atol=0.05)
    np.testing.assert_allclose(V_mc[1:6], true, atol=0.03)


# --- batch updating, certainty equivalence (S&B section 6.3) ---------------------------------

def you_are_the_predictor():
    """S&B Example 6.4: A,0,B,0 once; B,1 six times; B,0 once (state 2 is terminal)."""
    A, B, END = 0, 1, 2
    return ([tb.Episode([A, B, END], [0.0, 0.0])] + [tb.Episode([B, END], [1.0])] * 6
            + [tb.Episode([B, END], [0.0])])


def test_batch_mc_and_batch_td_on_you_are_the_predictor():
    episodes = you_are_the_predictor()
    mc = tb.batch_mc_prediction(episodes, 3)
    td = tb.batch_td0_prediction(episodes, 3)
    np.testing.assert_allclose(mc, [0.0, 0.75, 0.0], atol=1e-9)      # S&B: V(A) = 0 by MC
    np.testing.assert_allclose(td, [0.75, 0.75, 0.0], atol=1e-9)     # S&B: V(A) = 3/4 by TD
    np.testing.assert_allclose(td, tb.certainty_equivalence(episodes, 3), atol=1e-9)
    # a small constant alpha reaches the same limits, only more slowly
    np.testing.assert_allclose(tb.batch_td0_prediction(episodes, 3, alpha=0.01, theta=1e-12),
                               td, atol=1e-7)
    np.testing.assert_allclose(tb.batch_mc_prediction(episodes, 3, alpha=0.01, theta=1e-12),
                               mc, atol=1e-7)


def test_batch_td_is_certainty_equivalence_and_batch_mc_the_mean_return_on_the_walk():
    env, policy = random_walk()
    env = tb.ToyTextModel(env)
    rng = np.random.default_rng(3)
    episodes = [tb.run_episode(env, policy, rng, seed=3 if i == 0 else None) for i in range(30)]
    td = tb.batch_td0_prediction(episodes, 7, initial_value=0.5, theta=1e-13)
    np.testing.assert_allclose(td[1:6], tb.certainty_equivalence(episodes, 7)[1:6], atol=1e-9)
    assert td[0] == td[6] == 0.5        # terminal states are never updated
    mc = tb.batch_mc_prediction(episodes, 7)
    every_visit = tb.mc_prediction(episodes, 7, first_visit=False)   # sample averages
    np.testing.assert_allclose(mc, every_visit, atol=1e-12)


def test_batch_prediction_that_cannot_settle_says_how_to_fix_it():
    from rlcourse.dp import ConvergenceError

    with pytest.raises(ConvergenceError, match="smaller alpha"):
        tb.batch_td0_prediction(you_are_the_predictor(), 3, alpha=1.0, max_sweeps=50)


# --- off-policy prediction by importance sampling (S&B section 5.5) ----------------------------

def test_importance_sampling_ratio_of_one_episode():
    target = np.array([[0.9, 0.1], [0.5, 0.5], [1.0, 0.0]])
    behaviour = np.full((3, 2), 0.5)
    episode = tb.Episode(states=[0, 1, 0, 2], rewards=[0.0, 0.0, 1.0], actions=[0, 1, 1])
    assert tb.importance_sampling_ratio(episode, target, behaviour) == pytest.approx(
        (0.9 / 0.5) * (0.5 / 0.5) * (0.1 / 0.5))
    assert tb.importance_sampling_ratio(episode, target, behaviour, start=2) == pytest.approx(0.2)
    with pytest.raises(ValueError, match="actions"):
        tb.importance_sampling_ratio(tb.Episode([0, 2], [1.0]), target, behaviour)


def test_ordinary_and_weighted_importance_sampling_by_hand():
    # two episodes from b, one state 0 then terminal 1; pi(0|0) = 1, b(.|0) = 1/2
    target, behaviour = np.array([[1.0, 0.0], [1.0, 0.0]]), np.full((2, 2), 0.5)
    episodes = [tb.Episode([0, 1], [2.0], [0]), tb.Episode([0, 1], [5.0], [1])]
    ordinary = tb.off_policy_mc_prediction(episodes, 2, target, behaviour)
    weighted = tb.off_policy_mc_prediction(episodes, 2, target, behaviour, weighted=True)
    assert ordinary[0] == pytest.approx((2 * 2.0 + 0 * 5.0) / 2)       # eq. 5.5
    assert weighted[0] == pytest.approx((2 * 2.0 + 0 * 5.0) / (2 + 0))  # eq. 5.6


def test_importance_sampling_estimates_the_target_policy_on_the_walk():
    from rlcourse import dp, mdp

    env, behaviour = random_walk()
    target = np.zeros((7, 4))
    target[:, 0], target[:, 2] = 0.3, 0.7                # right more often than b
    true = dp.exact_policy_evaluation(mdp.from_gymnasium(env), target, 1.0).V
    model, rng = tb.ToyTextModel(env), np.random.default_rng(4)
    episodes = [tb.run_episode(model, behaviour, rng, seed=4 if i == 0 else None)
                for i in range(2000)]
    for weighted, tolerance in ((False, 0.1), (True, 0.04)):
        V = tb.off_policy_mc_prediction(episodes, 7, target, behaviour, weighted=weighted)
        np.testing.assert_allclose(V[1:6], true[1:6], atol=tolerance)


def test_importance_sampling_needs_coverage():
    target, behaviour = np.array([[0.5, 0.5]]), np.array([[1.0, 0.0]])
    with pytest.raises(ValueError, match="coverage"):
        tb.off_policy_mc_prediction([], 1, target, behaviour)


# --- Monte-Carlo control (S&B section 5.4) ------------------------------------------------------

def test_mc_control_finds_the_optimal_policy_of_a_slippery_3x3_world():
    from rlcourse import dp
    from rlcourse.envs.gridworld import goal_3x3

    env = goal_3x3(slip=0.2)
    model = env.to_mdp()
    result = tb.mc_control(env, 3000, epsilon=0.2, gamma=0.9, seed=0)
    optimal = dp.value_iteration(model, 0.9, theta=1e-12)
    states = np.arange(model.n_states)
    live = ~model.terminal
    assert np.all(np.isclose(optimal.Q[states, result.policy], optimal.V)[live])
    # it learns the values of the epsilon-soft policy it follows, not q*
    soft = np.array([policies.epsilon_greedy_probabilities(q, 0.2) for q in result.Q])
    q_soft = dp.exact_policy_evaluation(model, soft, 0.9).Q
    start = int(np.flatnonzero(model.initial)[0])
    best = result.policy[start]
    assert abs(result.Q[start, best] - q_soft[start, best]) < 0.1
    assert result.Q[start, best] < optimal.V[start] - 0.5


def test_mc_control_is_reproducible_and_checks_its_arguments():
    env = gym.make("FrozenLake-v1", is_slippery=False)
    one = tb.mc_control(env, 50, epsilon=0.3, gamma=0.9, seed=2)
    two = tb.mc_control(env, 50, epsilon=0.3, gamma=0.9, seed=2)
    np.testing.assert_array_equal(one.Q, two.Q)
    with pytest.raises(ValueError, match="gamma"):
        tb.mc_control(env, 5, gamma=1.5)


# --- the toy-text model and evaluation --------------------------------------------------------

@pytest.mark.parametrize("make", [
    lambda: gym.make("FrozenLake-v1"),
    lambda: gym.make("FrozenLake8x8-v1"),
    lambda: gym.make("Taxi-v4"),
    lambda: gym.make("CliffWalking-v1", max_episode_steps=300),
])
def test_model_reproduces_the_environment_step_for_step(make):
    env, model = make(), tb.ToyTextModel(make())
    actions = np.random.default_rng(5).integers(env.action_space.n, size=3000)
    assert env.reset(seed=11)[0] == model.reset(seed=11)[0]
    for action in actions:
        expected, got = env.step(int(action)), model.step(int(action))
        assert expected[:4] == got[:4]
        if expected[2] or expected[3]:
            assert env.reset()[0] == model.reset()[0]


def test_model_needs_a_toy_text_environment():
    with pytest.raises(TypeError, match="toy-text"):
        tb.ToyTextModel("CartPole-v1")
    with pytest.raises(TypeError, match="discrete"):
        tb.q_learning(gym.make("CartPole-v1"), 1)


def exact_success_within_limit(env, policy, horizon):
    """P(reach the goal within `horizon` steps) of a deterministic policy, by matrix powers."""
    P = env.unwrapped.P
    n = env.observation_space.n
    M = np.zeros((n, n))
    goal = np.zeros(n, dtype=bool)
    for s in range(n):
        for p, s2, r, done in P[s][int(policy[s])]:
            M[s, s2] += 0.0 if done and s2 == s else p  # absorbed terminal states stay put
            goal[s2] |= done and r > 0
    M[goal] = 0.0
    dist = np.asarray(env.unwrapped.initial_state_distrib, dtype=float)
    reached = 0.0
    for _ in range(horizon):
        dist = dist @ M
        reached += dist[goal].sum()
        dist[goal] = 0.0
        dist[[s for s in range(n) if all(t[3] and t[1] == s for t in P[s][0])]] = 0.0
    return reached


def test_evaluate_agrees_with_the_exact_success_probability_and_with_gymnasium():
    env = gym.make("FrozenLake-v1")
    policy = np.array([0, 3, 3, 3, 0, 0, 0, 0, 3, 1, 0, 0, 0, 2, 1, 0])  # optimal, gamma = 1
    exact = exact_success_within_limit(env, policy, 100)
    assert exact == pytest.approx(0.7395, abs=0.001)
    fast = tb.evaluate(env, policy, 20_000, seed=0)
    slow = tb.evaluate_with_env(env, policy, 1_000, seed=0)
    assert abs(fast.success_rate - exact) < 4 * np.sqrt(exact * (1 - exact) / 20_000)
    assert abs(slow.success_rate - exact) < 4 * np.sqrt(exact * (1 - exact) / 1_000)
    assert fast.mean_return == fast.success_rate
    assert tb.evaluate(env, policy, 500, seed=3).returns.tolist() == \
        tb.evaluate(env, policy, 500, seed=3).returns.tolist()
    with pytest.raises(ValueError, match="shape"):
        tb.evaluate(env, np.zeros(5, dtype=int))


def test_evaluate_taxi_random_and_cliff_paths():
    taxi = tb.ToyTextModel("Taxi-v4")
    uniform = np.full((500, 6), 1 / 6)
    result = tb.evaluate(taxi, uniform, 2000, seed=0)
    assert -800 < result.mean_return < -700 and result.mean_length > 190  # mostly truncated
    cliff = gym.make("CliffWalking-v1")
    along_the_edge = np.zeros(48, dtype=int)       # UP from the start, RIGHT x 11, DOWN
    along_the_edge[36], along_the_edge[24:35] = 0, 1
    along_the_edge[35] = 2
    path = tb.greedy_path(cliff, along_the_edge)
    assert path.terminated and path.total_reward == -13 and len(path) == 13
    assert tb.evaluate(cliff, along_the_edge, 10, seed=0).mean_return == -13


# --- control ----------------------------------------------------------------------------------

@pytest.mark.parametrize("method", [tb.q_learning, tb.sarsa, tb.expected_sarsa])
def test_same_seed_same_result_and_the_model_equals_the_environment(method):
    a = method(gym.make("FrozenLake-v1"), 300, alpha=0.2, gamma=0.95, epsilon=0.2, seed=4)
    b = method(tb.ToyTextModel("FrozenLake-v1"), 300, alpha=0.2, gamma=0.95, epsilon=0.2,
               seed=4)
    c = method(gym.make("FrozenLake-v1"), 300, alpha=0.2, gamma=0.95, epsilon=0.2, seed=5)
    np.testing.assert_array_equal(a.Q, b.Q)
    np.testing.assert_array_equal(a.returns, b.returns)
    assert not np.array_equal(a.Q, c.Q)


def reference_q_learning(env, n_episodes, alpha, gamma, epsilon, seed):
    """S&B's box written out with the library's one-step pieces, for comparison."""
    Q = np.zeros((env.observation_space.n, env.action_space.n))
    rng = np.random.default_rng(seed)
    for episode in range(n_episodes):
        state, _ = env.reset(seed=seed if episode == 0 else None)
        while True:
            action = policies.epsilon_greedy(Q[state], epsilon, rng)
            next_state, reward, terminated, truncated, _ = env.step(action)
            target = reward if terminated else reward + gamma * Q[next_state].max()
            Q[state, action] += alpha * (target - Q[state, action])
            state = next_state
            if terminated or truncated:
                break
    return Q


def test_q_learning_follows_the_box():
    env = tb.ToyTextModel("FrozenLake-v1")
    expected = reference_q_learning(env, 200, 0.3, 0.9, 0.3, seed=2)
    got = tb.q_learning(env, 200, alpha=0.3, gamma=0.9, epsilon=0.3, seed=2).Q
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


def test_terminal_rows_never_change_and_truncation_bootstraps():
    env = tb.ToyTextModel("FrozenLake-v1")
    start = np.zeros((16, 4))
    holes_and_goal = [5, 7, 11, 12, 15]
    start[holes_and_goal] = 123.0  # garbage in terminal rows must be ignored
    result = tb.q_learning(env, 500, alpha=0.5, gamma=0.9, epsilon=0.5, Q=start, seed=0)
    assert np.all(result.Q[holes_and_goal] == 123.0)
    assert result.Q[[0, 1, 2, 3]].max() <= 1.0  # no value leaked in from the garbage
    assert np.all(start[0] == 0)  # the caller's table is not modified
    # a 1-step limit truncates every episode: Q still bootstraps, so values spread backwards
    one_step = gym.make("FrozenLake-v1", is_slippery=False, max_episode_steps=1)
    Q = np.zeros((16, 4))
    Q[1] = 1.0
    learned = tb.q_learning(one_step, 1, alpha=1.0, gamma=0.5, epsilon=0.0, Q=Q, seed=0)
    assert learned.lengths[0] == 1 and not learned.terminated[0]
    assert learned.Q[0].max() == pytest.approx(0.5)  # 0 + 0.5 * max Q[1] if it moved right


def test_q_learning_and_sarsa_learn_the_deterministic_lake():
    env = tb.ToyTextModel("FrozenLake-v1", is_slippery=False)
    for method in (tb.q_learning, tb.sarsa, tb.expected_sarsa):
        result = method(env, 2000, alpha=0.5, gamma=0.9, epsilon=0.2, seed=0)
        assert tb.evaluate(env, result.policy, 10, seed=0).success_rate == 1.0


def test_sarsa_is_safer_than_q_learning_on_the_cliff():
    cliff = tb.ToyTextModel("CliffWalking-v1")
    q = tb.q_learning(cliff, 300, alpha=0.5, epsilon=0.1, seed=0)
    s = tb.sarsa(cliff, 300, alpha=0.5, epsilon=0.1, seed=0)
    assert tb.greedy_path(cliff, q.policy).total_reward == -13
    assert s.returns[100:].mean() > q.returns[100:].mean()


def test_learning_curve_and_run_many():
    np.testing.assert_allclose(tb.learning_curve([1, 2, 3, 4], 2), [1.5, 2.5, 3.5])
    np.testing.assert_allclose(tb.learning_curve([[1, 1], [0, 2]], 1), [[1, 1], [0, 2]])
    with pytest.raises(ValueError, match="window"):
        tb.learning_curve([1, 2], 3)
    runs = tb.run_many(tb.sarsa, lambda: tb.ToyTextModel("CliffWalking-v1"), 2, seed=0,
                       progress=False, n_episodes=5, alpha=0.5)
    assert len(runs) == 2 and runs[0].returns.shape == (5,)
    assert not np.array_equal(runs[0].returns, runs[1].returns)


# --- benchmarks and plots (format only, tiny settings; no timing) ------------------------------

def test_cliff_benchmark_output_format():
    import argparse

    from rlcourse_machinery.bench import cliff

    parser = argparse.ArgumentParser()
    cliff.add_arguments(parser)
    out = cliff.run(parser.parse_args(["--runs", "2", "--episodes", "30"]))
    for name in ("sarsa", "q_learning"):
        assert {"online_return", "greedy_return"} <= set(out[name])
        assert isinstance(out[name]["online_return"], float)
    assert set(out["targets_met"]) and out["settings"]["runs"] == 2
    from rlcourse.errors import UsageError
    with pytest.raises(UsageError):
        cliff.run(parser.parse_args(["--runs", "0"]))


def test_frozenlake_benchmark_output_format(tmp_path):
    import argparse

    from rlcourse_machinery.bench import frozenlake

    parser = argparse.ArgumentParser()
    frozenlake.add_arguments(parser)
    path = tmp_path / "tables.npz"
    out = frozenlake.run(parser.parse_args(["--episodes-scale", "0.002", "--save", str(path)]))
    assert set(out) == {"q_learning_4x4", "q_learning_8x8", "sarsa_4x4", "sarsa_8x8"}
    for entry in out.values():
        assert {"episodes", "success", "optimum", "seconds"} <= set(entry)
        assert 0.0 <= entry["success"] <= 1.0
    assert round(out["q_learning_4x4"]["optimum"], 3) == 0.744
    assert round(out["sarsa_8x8"]["optimum"], 3) == 0.913
    assert np.load(path)["q_learning_8x8"].shape == (64, 4)
    from rlcourse.errors import UsageError
    with pytest.raises(UsageError, match="npz"):
        frozenlake.save_tables(tmp_path / "tables.txt", {})


def test_grid_plots_draw_and_check_their_input():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rlcourse.plotting import tabular as grid_plots
    from rlcourse.plotting.grids import plot_policy

    env = gym.make("FrozenLake-v1")
    fig, axes = plt.subplots(1, 3)
    plot_policy(axes[0], np.zeros(16, dtype=int), (4, 4), desc=env.unwrapped.desc)
    heat = grid_plots.plot_q_heatmap(axes[1], ["SFFF", "FHFH", "FFFH", "HFFG"],
                                     np.random.default_rng(0).random((16, 4)))
    assert heat.get_array().shape == (64,)
    grid_plots.draw_map(axes[2], grid_plots.cliff_map())
    grid_plots.plot_path(axes[2], [36, 24, 25], 12, label="path")
    with pytest.raises(ValueError, match="does not fit"):
        plot_policy(axes[0], np.zeros(5, dtype=int), (4, 4), desc=env.unwrapped.desc)
    with pytest.raises(ValueError, match="give the map's shape"):
        plot_policy(axes[0], np.zeros(16, dtype=int), (2, 8), desc=env.unwrapped.desc)
    with pytest.raises(ValueError, match="actions must name"):
        grid_plots.plot_q_heatmap(axes[1], env.unwrapped.desc, np.zeros((16, 4)),
                                  actions=("left", "down", "right"))
    with pytest.raises(ValueError, match="same length"):
        grid_plots.lake_map(["SF", "F"])
    plt.close(fig)


# --- Double Q-learning (S&B 6.7) ---------------------------------------------------------------

def test_double_q_learning_update_chooses_with_one_table_and_values_with_the_other():
    from rlcourse.tabular.control import double_q_learning_update

    Q1 = np.array([[0.0, 0.0], [1.0, 5.0]])
    Q2 = np.array([[0.0, 0.0], [3.0, -2.0]])
    # Q1 picks action 1 in state 1 (5.0); Q2 values it: -2.0
    delta = double_q_learning_update(Q1, Q2, 0, 0, 1.0, 1, False, 0.5, 0.9)
    assert delta == pytest.approx(1.0 + 0.9 * -2.0) and Q1[0, 0] == pytest.approx(0.5 * delta)
    assert Q2[0, 0] == 0.0                                  # the other table is not touched
    delta = double_q_learning_update(Q1, Q2, 0, 1, 2.0, 1, True, 0.5, 0.9)
    assert delta == 2.0 and Q1[0, 1] == 1.0                 # terminal: the reward alone
    with pytest.raises(ValueError):
        double_q_learning_update(Q1, Q2, 0, 0, 1.0, 1, False, 0.0, 0.9)


def test_double_q_learning_learns_the_cliff_and_is_reproducible():
    from rlcourse.tabular.control import double_q_learning

    model = tb.ToyTextModel("CliffWalking-v1")
    first = double_q_learning(model, 300, alpha=0.5, gamma=1.0, epsilon=0.1, seed=3)
    again = double_q_learning(model, 300, alpha=0.5, gamma=1.0, epsilon=0.1, seed=3)
    assert np.array_equal(first.Q, again.Q) and np.array_equal(first.returns, again.returns)
    assert first.returns.shape == (300,) and first.terminated.all()
    path = tb.greedy_path(model, first.policy, max_steps=100)
    assert path.terminated and path.total_reward > -20          # reaches G, never falls
