"""REINFORCE: returns, the loss and its gradient, the agent's verbs, save/load, the benchmark."""

import argparse

import gymnasium as gym
import numpy as np
import pytest
import torch

from rlcourse.deep.common import evaluate_policy
from rlcourse.deep.reinforce import (REINFORCE, CategoricalPolicy, Episode, episode_weights,
                                     normalize, reinforce_loss, reinforce_update,
                                     reinforce_with_baseline_update, returns_to_go)
from rlcourse.errors import UsageError


def test_returns_to_go_known_values():
    np.testing.assert_allclose(returns_to_go([1.0, 1.0, 1.0], 0.5), [1.75, 1.5, 1.0])
    np.testing.assert_allclose(returns_to_go([0, 0, 0, 1], 0.9), [0.729, 0.81, 0.9, 1.0])
    np.testing.assert_allclose(returns_to_go([2.0, -1.0], 1.0), [1.0, -1.0])
    assert returns_to_go([], 0.9).shape == (0,)


def test_returns_to_go_rejects_bad_input():
    with pytest.raises(ValueError, match="gamma"):
        returns_to_go([1.0], 1.5)
    with pytest.raises(ValueError, match="1-D"):
        returns_to_go([[1.0, 2.0]], 0.9)


def test_episode_weights_total_gives_every_step_g0():
    np.testing.assert_allclose(episode_weights([0, 0, 1], 1.0, "total"), [1, 1, 1])
    np.testing.assert_allclose(episode_weights([1, 0, 1], 0.5, "total"), [1.25] * 3)
    np.testing.assert_allclose(episode_weights([1, 0, 1], 0.5, "reward_to_go"), [1.25, 0.5, 1])
    with pytest.raises(ValueError, match="returns must be one of"):
        episode_weights([1.0], 1.0, "discounted")


def test_normalize_is_safe_for_one_value_and_works_on_tensors():
    np.testing.assert_allclose(normalize([5.0]), [0.0])
    x = normalize(np.array([1.0, 2.0, 3.0]))
    assert abs(x.mean()) < 1e-12 and abs(x.std() - 1) < 1e-6
    t = normalize(torch.tensor([1.0, 2.0, 3.0, 4.0]))
    assert isinstance(t, torch.Tensor) and abs(t.std(correction=0).item() - 1) < 1e-5


def test_reinforce_loss_value_and_gradient():
    log_probs = torch.tensor([-0.5, -1.0, -0.2], requires_grad=True)
    weights = torch.tensor([3.0, 2.0, 1.0], requires_grad=True)
    loss = reinforce_loss(log_probs, weights)
    assert loss.item() == pytest.approx(-(-1.5 - 2.0 - 0.2))
    loss.backward()
    np.testing.assert_allclose(log_probs.grad.numpy(), [-3.0, -2.0, -1.0])
    assert weights.grad is None  # the weights are constants
    with pytest.raises(ValueError, match="one weight per step"):
        reinforce_loss(log_probs, torch.ones(2))


def test_softmax_policy_gradient_matches_hand_formula():
    """Seed 000's example: dL/dz = R (pi - onehot(a)) for the linear policy."""
    space = gym.spaces.Discrete(4)
    policy = CategoricalPolicy(space, gym.spaces.Discrete(4), hidden_sizes=())
    W = torch.tensor([[0.2, 0.1, 0.3, 0.5], [0.3, 0.2, 0.1, 0.4],
                      [0.4, 0.5, 0.3, 0.2], [0.5, 0.4, 0.2, 0.1]])
    with torch.no_grad():
        policy.net[0].weight.copy_(W.T)
        policy.net[0].bias.fill_(0.1)
    log_prob = policy.distribution(np.array([1])).log_prob(torch.tensor([3]))
    reinforce_loss(log_prob, torch.tensor([-1.0])).backward()
    pi = torch.softmax(W[1] + 0.1, dim=0)
    expected = -1.0 * (pi - torch.eye(4)[3])
    torch.testing.assert_close(policy.net[0].bias.grad, expected)
    torch.testing.assert_close(policy.net[0].weight.grad.T[1], expected)


def test_the_policy_reads_encoded_observations():
    policy = CategoricalPolicy(gym.spaces.MultiDiscrete([2, 3], start=[1, 0]),
                               gym.spaces.Discrete(2), hidden_sizes=())
    assert policy.n_features == 5
    torch.testing.assert_close(policy.encode(np.array([[2, 1]])),
                               torch.tensor([[0.0, 1.0, 0.0, 1.0, 0.0]]))
    torch.testing.assert_close(policy(np.array([[2, 1]])), policy(policy.encode([[2, 1]])))
    with pytest.raises(TypeError, match="cannot feed"):
        CategoricalPolicy(gym.spaces.Text(5), gym.spaces.Discrete(2))


def test_bad_options_are_named():
    with pytest.raises(UsageError, match="unknown REINFORCE option.*'learning_rate'"):
        REINFORCE("CartPole-v1", alpha=0.1)
    with pytest.raises(UsageError, match="returns must be one of"):
        REINFORCE("CartPole-v1", returns="G")
    with pytest.raises(UsageError, match="Discrete action space"):
        REINFORCE("Pendulum-v1")
    with pytest.raises(UsageError, match="observation_space"):
        REINFORCE(None)
    agent = REINFORCE("CartPole-v1", seed=0)
    with pytest.raises(UsageError, match="exactly one"):
        agent.learn()


def test_zero_returns_give_zero_gradient():
    """Every FrozenLake failure has return 0, so the seed's loss has no gradient at all."""
    agent = REINFORCE(gym.make("FrozenLake-v1", is_slippery=False), returns="total", gamma=1.0,
                      hidden_sizes=(), seed=0)
    before = [p.detach().clone() for p in agent.policy.parameters()]
    failure = Episode(np.array([0, 0, 4]), np.array([0, 1, 1]), np.zeros(3))
    agent.update([failure])
    for old, new in zip(before, agent.policy.parameters()):
        torch.testing.assert_close(old, new)
        assert torch.all(new.grad == 0)


def test_same_seed_same_training_and_learning_happens():
    def train(seed):
        agent = REINFORCE("CartPole-v1", seed=seed, batch_episodes=5, normalize=True,
                          baseline=True)
        agent.learn(total_episodes=40, progress_bar=False)
        return agent

    a, b = train(3), train(3)
    assert [h["return"] for h in a.history] == [h["return"] for h in b.history]
    assert a.episodes_done == 40 and a.num_timesteps == sum(h["length"] for h in a.history)
    returns = [h["return"] for h in a.history]
    assert np.mean(returns[-10:]) > np.mean(returns[:10])


def test_total_timesteps_budget_and_callback_stop():
    agent = REINFORCE("CartPole-v1", seed=0, batch_episodes=2)
    agent.learn(total_timesteps=200, progress_bar=False)
    assert agent.num_timesteps >= 200
    calls = []
    agent.learn(total_episodes=100, callback=lambda ag: calls.append(1) or len(calls) < 3,
                progress_bar=False)
    assert len(calls) == 3


def test_predict_single_and_batch():
    agent = REINFORCE("CartPole-v1", seed=0)
    obs = np.zeros(4, dtype=np.float32)
    action, state = agent.predict(obs, deterministic=True)
    assert state is None and action in (0, 1) and np.ndim(action) == 0
    actions, _ = agent.predict(np.zeros((3, 4), dtype=np.float32), deterministic=True)
    assert actions.shape == (3,)
    sampled, _ = agent.predict(np.zeros((400, 4), dtype=np.float32))   # SB3's default: sample
    assert set(sampled.tolist()) == {0, 1}


def test_save_load_restores_networks_optimizer_and_counters(tmp_path):
    agent = REINFORCE("CartPole-v1", seed=1, baseline=True, batch_episodes=2)
    agent.learn(total_episodes=6, progress_bar=False)
    path = agent.save(tmp_path / "agent.pt")
    loaded = REINFORCE.load(path, env="CartPole-v1")
    assert loaded.episodes_done == 6 and loaded.history == agent.history
    for p, q in zip(agent.policy.parameters(), loaded.policy.parameters()):
        torch.testing.assert_close(p, q)
    a_state, l_state = agent.optimizer.state_dict(), loaded.optimizer.state_dict()
    torch.testing.assert_close(a_state["state"][0]["exp_avg"], l_state["state"][0]["exp_avg"])
    assert loaded.value is not None
    # both continue identically: same generator state, same optimizer moments
    episodes = agent.collect(1)
    agent.update(episodes)
    loaded.update(episodes)
    for p, q in zip(agent.policy.parameters(), loaded.policy.parameters()):
        torch.testing.assert_close(p, q)


def test_load_rejects_other_files(tmp_path):
    with pytest.raises(UsageError, match="no checkpoint"):
        REINFORCE.load(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(UsageError, match="cannot read"):
        REINFORCE.load(bad)


def test_evaluate_policy_side_by_side_is_seeded():
    agent = REINFORCE("CartPole-v1", seed=0)
    a = evaluate_policy(agent, "CartPole-v1", 4, deterministic=True, seed=5)
    b = evaluate_policy(agent, "CartPole-v1", 4, deterministic=True, seed=5)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (4,) and np.all(a >= 1)
    one_by_one = evaluate_policy(agent, gym.make("CartPole-v1"), 4, deterministic=True, seed=5)
    np.testing.assert_array_equal(one_by_one, a)


def test_benchmark_output_format():
    from rlcourse_machinery.bench import reinforce_cartpole as bench

    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args(["--seeds", "0", "--episodes", "10", "--eval-every", "5",
                              "--eval-episodes", "2"])
    result = bench.run(args)
    assert set(result) == {"0"}
    assert set(result["0"]) == {"solved_episode", "solved_step", "final_eval", "seconds"}
    assert result["0"]["final_eval"] > 0
    bad = parser.parse_args(["--eval-every", "3"])
    with pytest.raises(UsageError, match="multiple of the batch"):
        bench.run(bad)


def test_the_stopping_rule_keeps_the_policy_that_solved_and_scores_it_on_held_out_episodes(
        monkeypatch):
    from rlcourse_machinery.bench import reinforce_cartpole as bench

    monkeypatch.setattr(bench, "THRESHOLD", 0.0)        # the first evaluation "solves"
    monkeypatch.setattr(bench, "HELD_OUT_EPISODES", 3)
    seen = []
    real = bench.evaluate
    monkeypatch.setattr(bench, "evaluate",
                        lambda policy, envs, seed: seen.append((len(envs), seed))
                        or real(policy, envs, seed))
    stopped = bench.train_one(0, episodes=40, eval_every=5, eval_episodes=2,
                              stop_when_solved=True)
    assert stopped["solved_episode"] == 5 and len(stopped["curve"]) == bench.SOLVED_STREAK
    assert stopped["stopped_episode"] == 5 * bench.SOLVED_STREAK       # three in a row
    assert seen == [(2, bench.EVAL_SEED)] * bench.SOLVED_STREAK + [(3, bench.HELD_OUT_SEED)]
    assert stopped["final_eval"] > 0
    kept_on = bench.train_one(0, episodes=40, eval_every=5, eval_episodes=2)
    assert kept_on["solved_episode"] == 5 and len(kept_on["curve"]) == 8   # trains on
    assert "stopped_episode" not in kept_on


def test_hyperparameters_have_dqn_and_a2c_names_and_seed_0_by_default():
    agent = REINFORCE("CartPole-v1", learning_rate=0.05, ent_coef=0.1)
    assert agent.hyperparameters["learning_rate"] == 0.05
    assert agent.hyperparameters["ent_coef"] == 0.1 and agent.seed == 0
    assert agent.optimizer.param_groups[0]["lr"] == 0.05
    default, zero = REINFORCE("CartPole-v1"), REINFORCE("CartPole-v1", seed=0)
    default.learn(total_episodes=3, progress_bar=False)
    zero.learn(total_episodes=3, progress_bar=False)
    assert default.history == zero.history


def test_an_unknown_keyword_is_refused_listing_the_options():
    with pytest.raises(UsageError, match=r"unknown REINFORCE option\(s\) \['lr'\].*learning_rate"):
        REINFORCE("CartPole-v1", lr=0.05)


def test_load_reads_a_checkpoint_saved_with_the_old_names(tmp_path):
    from rlcourse.deep.nets import load_checkpoint, save_checkpoint

    agent = REINFORCE("CartPole-v1", seed=1, learning_rate=0.02, ent_coef=0.05)
    agent.learn(total_episodes=2, progress_bar=False)
    state = load_checkpoint(agent.save(tmp_path / "new.pt"))
    config = state["config"]
    config["lr"], config["entropy_coef"] = config.pop("learning_rate"), config.pop("ent_coef")
    config["seed"] = None                            # what an older default recorded
    save_checkpoint(tmp_path / "old.pt", **state)
    loaded = REINFORCE.load(tmp_path / "old.pt", env="CartPole-v1")
    assert loaded.hyperparameters == {**agent.hyperparameters, "seed": 0}
    assert loaded.history == agent.history


def _box_episode():
    space, actions_space = gym.spaces.Discrete(3), gym.spaces.Discrete(2)
    torch.manual_seed(0)
    policy = CategoricalPolicy(space, actions_space, hidden_sizes=())
    observations, actions, rewards = np.array([0, 1, 2]), np.array([1, 0, 1]), [0.0, 1.0, 2.0]
    return policy, observations, actions, rewards


def test_reinforce_update_is_the_box_with_gamma_to_the_t():
    """One SGD call = theta + alpha sum_t gamma^t G_t grad ln pi(A_t|S_t), by hand."""
    policy, observations, actions, rewards = _box_episode()
    alpha, gamma = 0.1, 0.9
    weight = policy.net[0].weight.detach().clone()
    probs = torch.softmax(policy(observations), dim=-1).detach().numpy()
    G = returns_to_go(rewards, gamma)
    expected = weight.numpy().copy()
    for t, (s, a) in enumerate(zip(observations, actions)):
        grad_logits = np.eye(2)[a] - probs[t]                 # grad of ln pi wrt the logits
        expected[:, s] += alpha * gamma**t * G[t] * grad_logits   # one-hot input s
    reinforce_update(policy, torch.optim.SGD(policy.parameters(), lr=alpha), observations,
                     actions, rewards, gamma)
    np.testing.assert_allclose(policy.net[0].weight.detach().numpy(), expected, atol=1e-6)


def test_reinforce_with_baseline_update_moves_v_towards_g():
    policy, observations, actions, rewards = _box_episode()
    value = torch.nn.Linear(3, 1)
    torch.nn.init.zeros_(value.weight), torch.nn.init.zeros_(value.bias)
    reinforce_with_baseline_update(
        policy, value, torch.optim.SGD(policy.parameters(), lr=0.1),
        torch.optim.SGD(value.parameters(), lr=0.1), observations, actions, rewards, 1.0)
    v = value(policy.encode(observations)).squeeze(-1).detach().numpy()
    G = returns_to_go(rewards, 1.0)
    assert np.all(np.abs(G - v) < np.abs(G))        # each v(S_t) moved from 0 towards G_t
