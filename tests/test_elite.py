"""The elite-trajectory method on FetchSlide (rlcourse.deep.elite)."""

import math

import numpy as np
import pytest
import torch

from rlcourse.deep.elite import (EliteAgent, EliteBuffer, EliteConfig, elite_loss,
                                 gaussian_log_prob, make_policy, reinforce_loss,
                                 run_trajectories, select_elite)
from rlcourse.fetchslide import make_env


def trajectory(ret, T=5):
    return (np.full((T, 28), ret, np.float32), np.zeros((T, 4), np.float32), ret)


def test_network_is_the_reports():
    policy = make_policy()
    sizes = [(m.in_features, m.out_features) for m in policy if isinstance(m, torch.nn.Linear)]
    assert sizes == [(28, 256), (256, 256), (256, 256), (256, 4)]
    assert isinstance(policy[-1], torch.nn.Tanh)
    assert sum(isinstance(m, torch.nn.ReLU) for m in policy) == 3


def test_elite_is_the_top_30_percent_that_reached_the_goal():
    returns = [-50, -50, -30, -50, -10, -45, -50, -50, -50, -20]
    np.testing.assert_array_equal(select_elite(returns, 0.3), [4, 9, 2])
    # only two successes: the elite batch is smaller than 30%
    np.testing.assert_array_equal(select_elite([-50] * 8 + [-40, -49], 0.3), [8, 9])
    # no success: empty, as the report says
    assert len(select_elite([-50] * 10, 0.3)) == 0
    with pytest.raises(ValueError, match="fraction"):
        select_elite(returns, 0.0)


def test_fifo_buffer_drops_its_oldest_20_when_full():
    buffer = EliteBuffer(capacity=100, drop=20)
    for i in range(100):
        buffer.add(*trajectory(-float(i)))
    assert len(buffer) == 100
    buffer.add(*trajectory(-1000.0))
    assert len(buffer) == 81
    np.testing.assert_array_equal(buffer.returns()[:3], [-20.0, -21.0, -22.0])
    assert buffer.returns()[-1] == -1000.0


def test_sorted_buffer_keeps_the_best_and_turns_away_worse():
    buffer = EliteBuffer(capacity=10, drop=2, sorted_by_return=True)
    for r in [-5, -1, -9, -3, -7, -2, -8, -4, -6, -10]:
        buffer.add(*trajectory(float(r)))
    assert buffer.returns().tolist() == sorted(buffer.returns().tolist(), reverse=True)
    assert not buffer.add(*trajectory(-11.0))          # no better than the worst kept
    assert len(buffer) == 10
    assert buffer.add(*trajectory(0.0))
    assert buffer.returns().tolist() == [0, -1, -2, -3, -4, -5, -6, -7, -8]
    with pytest.raises(ValueError, match="drop"):
        EliteBuffer(capacity=5, drop=6)


def test_fixed_variance_gaussian_nll_is_scaled_squared_error():
    rng = np.random.default_rng(0)
    mean = torch.tensor(rng.standard_normal((50, 4)), dtype=torch.float32)
    actions = torch.tensor(rng.standard_normal((50, 4)), dtype=torch.float32)
    sigma = 0.3
    nll = elite_loss(mean, actions, sigma).item()
    mse = elite_loss(mean, actions).item()
    constant = 0.5 * 4 * math.log(2 * math.pi * sigma ** 2)
    assert nll == pytest.approx(mse / (2 * sigma ** 2) + constant, rel=1e-5)
    # log N(a; a, s^2) is the constant alone
    assert gaussian_log_prob(actions, actions, sigma)[0].item() == pytest.approx(-constant)


def test_reinforce_gradient_points_towards_high_return_actions():
    mean = torch.zeros(2, 1, requires_grad=True)
    actions = torch.tensor([[1.0], [-1.0]])
    returns = torch.tensor([1.0, 0.0])
    reinforce_loss(mean, actions, returns, std=1.0).backward()
    # d/dmu [-(log N(1; mu, 1) * 1)] / 2 = -(1 - mu) / 2
    np.testing.assert_allclose(mean.grad.numpy().ravel(), [-0.5, 0.0])


def test_agent_acts_randomly_first_then_trains_towards_the_elite():
    config = EliteConfig(random_iterations=1, epochs_per_iteration=50, lr=1e-3)
    agent = EliteAgent(config, seed=0)
    rng = np.random.default_rng(0)
    x = rng.standard_normal((6, 28)).astype(np.float32)
    a = agent.act(x, rng)
    assert a.shape == (6, 4) and np.all(np.abs(a) <= 1)
    target = np.full((5, 4), 0.5, np.float32)
    kept = agent.observe([(x[:5], target, -10.0), (x[:5], -target, -50.0)])
    assert kept == 1
    first = agent.train()
    assert agent.iteration == 1
    last = agent.train()
    assert last < first / 10
    greedy = agent.act(x[:5], rng, explore=False)
    np.testing.assert_allclose(greedy, target, atol=0.1)
    noisy = agent.act(x[:5], rng)
    assert 0.05 < np.std(noisy - greedy) < 0.5          # sigma 0.2


def test_state_dict_carries_optimizer_and_buffer_and_forget_drops_them():
    config = EliteConfig(random_iterations=0)
    agent = EliteAgent(config, seed=0)
    agent.observe([trajectory(-3.0)])
    agent.train()
    clone = EliteAgent(config, seed=1)
    clone.load_state_dict(agent.state_dict())
    assert len(clone.buffer) == 1 and clone.iteration == 1
    assert clone.optimizer.state_dict()["state"]            # Adam's moments came along
    clone.forget()
    assert len(clone.buffer) == 0 and not clone.optimizer.state_dict()["state"]


def test_run_trajectories_is_seeded():
    envs = [make_env().unwrapped for _ in range(2)]
    agent = EliteAgent(EliteConfig(random_iterations=0), seed=0)
    first, s1 = run_trajectories(envs, agent, [1, 2, 3], np.random.default_rng(0), steps=50)
    again, s2 = run_trajectories(envs, agent, [1, 2, 3], np.random.default_rng(0), steps=50)
    assert len(first) == 3 and first[0][0].shape == (50, 28) and first[0][1].shape == (50, 4)
    np.testing.assert_array_equal(first[2][0], again[2][0])
    assert all(-50 <= t[2] <= 0 for t in first)
    np.testing.assert_array_equal(s1, s2)


def test_trajectories_last_T_steps_and_elite_means_reached_within_T():
    envs = [make_env().unwrapped for _ in range(2)]
    agent = EliteAgent(EliteConfig(max_episode_steps=120), seed=0)
    reached = []
    trajectories, successes = run_trajectories(envs, agent, [1, 2], np.random.default_rng(0),
                                               reached=reached)
    assert trajectories[0][0].shape == (120, 28)                   # no 50-step time limit
    assert reached == [t[2] > -120 for t in trajectories]
    # the elite threshold follows T: a return of -150 reached the goal within T = 200
    agent = EliteAgent(EliteConfig(), seed=0)
    assert agent.config.max_episode_steps == 200
    assert agent.observe([trajectory(-150.0, T=200), trajectory(-200.0, T=200)]) == 1


def test_the_gaussian_reinforce_loss_is_reinforces_loss_per_sample():
    """One estimator, one home: elite.reinforce_loss is `rlcourse.deep.reinforce`'s loss of
    the Gaussian log-probabilities over the number of samples, value and gradient bit for
    bit the ``-mean(log pi * R)`` of the report's section 2.2."""
    from rlcourse.deep import reinforce

    rng = np.random.default_rng(3)
    for dtype in (torch.float32, torch.float64):
        mean = torch.tensor(rng.standard_normal((300, 4)), dtype=dtype, requires_grad=True)
        actions = torch.tensor(rng.standard_normal((300, 4)), dtype=dtype)
        returns = torch.tensor(rng.standard_normal(300) * 50, dtype=dtype)
        loss = reinforce_loss(mean, actions, returns, std=0.2)
        grad, = torch.autograd.grad(loss, mean)
        direct = -(gaussian_log_prob(actions, mean, 0.2) * returns).mean()
        direct_grad, = torch.autograd.grad(direct, mean)
        assert torch.equal(loss, direct) and torch.equal(grad, direct_grad)
        log_probs = gaussian_log_prob(actions, mean, 0.2)
        assert torch.equal(loss, reinforce.reinforce_loss(log_probs, returns) / 300)
