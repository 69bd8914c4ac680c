"""Jack's car rental: the exact model, the simplified ones, the environment, the benchmark."""

import argparse
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlcourse  # noqa: F401  (registers the environments)
from rlcourse import dp
from rlcourse_machinery.bench import jack as bench
from rlcourse.envs import car_rental as cr


@pytest.fixture(scope="module")
def solved():
    out = {}
    for variant in cr.VARIANTS:
        mdp = cr.car_rental_mdp(variant)
        out[variant] = (mdp, dp.policy_iteration(mdp, 0.9, policy=np.full(mdp.n_states, 5)))
    return out


def brute_force_location(request_rate, return_rate, n, cutoff=60):
    """P(n' | n cars after the move) and E[rentals] by summing the Poisson sums directly."""
    pmf = lambda k, lam: math.exp(-lam) * lam ** k / math.factorial(k)  # noqa: E731
    T, rentals = np.zeros(21), 0.0
    for req in range(cutoff):
        rented = min(req, n)
        rentals += pmf(req, request_rate) * rented
        for ret in range(cutoff):
            T[min(20, n - rented + ret)] += pmf(req, request_rate) * pmf(ret, return_rate)
    return T, rentals


@pytest.mark.parametrize("rates", [(3.0, 3.0), (4.0, 2.0)])
def test_exact_location_model_against_brute_force(rates):
    T, rentals = cr.location_model(*rates)
    assert np.allclose(T.sum(axis=1), 1.0, atol=1e-14)
    for n in (0, 1, 7, 20):
        expected_T, expected_rentals = brute_force_location(*rates, n)
        assert np.allclose(T[n], expected_T, atol=1e-12)
        assert np.isclose(rentals[n], expected_rentals, atol=1e-12)


def test_exact_model_shape_mask_and_rows():
    mdp = cr.car_rental_mdp("exact")
    assert (mdp.n_states, mdp.n_actions) == (441, 11) and not mdp.terminal.any()
    counts = np.add.outer(np.minimum(np.arange(21), 5), np.minimum(np.arange(21), 5)) + 1
    assert mdp.valid.sum() == counts.sum()
    s = cr.state_index(2, 20)
    assert mdp.valid[s].tolist() == [True] * 8 + [False] * 3  # moves -5..2 only
    assert np.allclose(mdp.P.sum(axis=2)[mdp.valid], 1.0, atol=1e-12)
    assert mdp.R[cr.state_index(0, 0), 5] == 0.0
    assert mdp.R[cr.state_index(10, 10), 5 + 3] < mdp.R[cr.state_index(10, 10), 5]


@pytest.mark.parametrize("variant", ["truncated", "constant-returns"])
def test_simplified_models_equal_the_widely_copied_loop(variant, solved):
    mdp, result = solved[variant]
    assert mdp.n_states == 442 and mdp.terminal.tolist() == [False] * 441 + [True]
    lost = mdp.P[cr.state_index(10, 10), 5, 441]
    assert 0.002 < lost < 0.005  # the probability the truncation drops every day
    V = cr.value_grid(result.V)
    for n1, n2, move in [(10, 10, 0), (3, 17, -3), (20, 0, 5), (0, 0, 0)]:
        naive = cr.naive_expected_return(n1, n2, move, V,
                                         constant_returns=(variant == "constant-returns"))
        assert np.isclose(naive, result.Q[cr.state_index(n1, n2), move + 5], rtol=0,
                          atol=1e-9)


def test_policy_iteration_takes_four_improvements(solved):
    for variant in cr.VARIANTS:
        assert solved[variant][1].improvements == 4, variant
    mdp, result = solved["exact"]
    vi = dp.value_iteration(mdp, 0.9, theta=1e-9)
    assert np.array_equal(vi.policy, result.policy)
    policy = cr.policy_grid(result.policy)
    assert policy[20, 0] == 5 and policy[0, 20] == -4 and policy[10, 10] == 0
    assert np.all(np.diff(policy, axis=1) <= 0)  # more cars at 2: move fewer to 2
    assert policy.min() >= -5 and policy.max() <= 5


def test_exact_values_are_higher_than_the_simplified_ones(solved):
    exact = cr.value_grid(solved["exact"][1].V)
    truncated = cr.value_grid(solved["truncated"][1].V)
    constant = cr.value_grid(solved["constant-returns"][1].V)
    assert np.all(exact > constant) and np.all(constant > truncated)
    assert round(exact[10, 10], 2) == 574.95 and round(truncated[10, 10], 2) == 557.20


def test_environment_passes_check_env_and_is_seeded():
    env = gym.make("rlcourse/JacksCarRental-v0", max_episode_steps=50)
    check_env(env.unwrapped)
    first, _ = env.reset(seed=3)
    second, _ = env.reset(seed=3)
    assert np.array_equal(first, second)
    steps = [env.step(2)[:2] for _ in range(3)]
    env.reset(seed=3)
    again = [env.step(2)[:2] for _ in range(3)]
    assert all(np.array_equal(a[0], b[0]) and a[1] == b[1] for a, b in zip(steps, again))


def test_environment_renders_text():
    env = gym.make("rlcourse/JacksCarRental-v0", render_mode="ansi")
    check_env(env.unwrapped)
    env.reset(seed=1, options={"cars": (4, 7)})
    assert env.render() == "cars at location 1:  4, at location 2:  7\n"
    env.step(-2)
    assert env.render().startswith("moved -2, requests")


def test_environment_order_of_events():
    env = cr.JacksCarRentalEnv(variant="constant-returns")
    env.reset(seed=0, options={"cars": (20, 1)})
    obs, reward, terminated, truncated, info = env.step(5)
    assert info["moved"] == 5
    available = np.array([15, 6])
    assert np.array_equal(info["rented"], np.minimum(info["requests"], available))
    assert np.array_equal(obs, np.minimum(available - info["rented"] + [3, 2], 20))
    assert reward == 10 * info["rented"].sum() - 10
    assert not terminated and not truncated
    env.reset(options={"cars": (1, 0)})
    _, reward, _, _, info = env.step(4)  # only one car to move: clipped
    assert info["moved"] == 1 and info["action_mask"].dtype == np.int8


def test_truncated_environment_ends_where_the_model_loses_mass():
    env = cr.JacksCarRentalEnv(variant="truncated")
    env.reset(seed=0, options={"cars": (10, 10)})
    ends = 0
    for _ in range(3000):
        _, reward, terminated, _, info = env.step(0)
        if terminated:
            ends += 1
            assert reward == 0.0
            env.reset(options={"cars": (10, 10)})
    assert 1 <= ends <= 25  # about 0.34% of 3000 days


def test_monte_carlo_agrees_with_the_dp_value(solved):
    mdp, result = solved["exact"]
    returns = cr.monte_carlo_return(result.policy, (10, 10), episodes=60, days=60, seed=0)
    error = returns.std(ddof=1) / np.sqrt(len(returns))
    assert abs(returns.mean() - result.V[cr.state_index(10, 10)]) < 4 * error + 1.0


def test_bad_input():
    with pytest.raises(ValueError, match="variant"):
        cr.car_rental_mdp("approximate")
    with pytest.raises(ValueError, match="variant"):
        cr.JacksCarRentalEnv(variant="approximate")
    env = cr.JacksCarRentalEnv()
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"cars": (21, 0)})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="net move"):
        env.step(6)


def test_benchmark_output_format():
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    result = bench.run(parser.parse_args(["--variant", "constant-returns", "--repeat", "1"]))
    assert result["improvements"] == 4
    assert np.array(result["policy"]).shape == (21, 21)
    assert np.array(result["value"]).shape == (21, 21)
    assert result["seconds"] > 0


def test_jack_plots(solved):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rlcourse.plotting.grids import plot_jack_policy, plot_value_surface

    _, result = solved["exact"]
    fig = plt.figure()
    flat = fig.add_subplot(1, 2, 1)
    image = plot_jack_policy(flat, cr.policy_grid(result.policy), title="pi*")
    assert image.get_array().shape == (21, 21) and "location 2" in flat.get_xlabel()
    with pytest.raises(ValueError, match="3-D axis"):
        plot_value_surface(flat, cr.value_grid(result.V))
    plot_value_surface(fig.add_subplot(1, 2, 2, projection="3d"), cr.value_grid(result.V))
    plt.close(fig)


def test_solve_is_policy_iteration_from_never_moving():
    result = cr.solve("constant-returns")
    assert result.improvements == 4
    assert np.all(result.policies[0][:441] == 5)                 # pi_0: move 0 everywhere
    assert np.array_equal(bench.solve("constant-returns").policy, result.policy)
