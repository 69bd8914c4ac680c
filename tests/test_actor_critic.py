"""Actor-critic: n-step returns, advantages, the losses, one-step AC and A2C."""

import gymnasium as gym
import numpy as np
import pytest
import torch

import rlcourse.envs  # noqa: F401
from rlcourse.deep.actor_critic import (A2C, OneStepActorCritic, actor_critic_losses,
                                        advantages, gae_advantages, make_vector_env,
                                        n_step_returns)
from rlcourse.deep.common import evaluate


def test_n_step_returns_stop_at_terminal_and_bootstrap_after_truncation():
    rewards = np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]])
    terminated = np.array([[False, False], [True, False], [False, False]])
    truncated = np.array([[False, True], [False, False], [False, False]])
    final_values = np.array([[0.0, 10.0], [0.0, 0.0], [0.0, 0.0]])
    last = np.array([4.0, 8.0])
    G = n_step_returns(rewards, None, last, terminated, truncated, final_values, gamma=0.5)
    # env 0: step 1 terminates, so G_1 = 1 and G_0 = 1 + 0.5; step 2 bootstraps from 4
    # env 1: step 0 is truncated, so G_0 = 1 + 0.5 * 10; steps 1, 2 run on to V = 8
    assert np.allclose(G[:, 0], [1.5, 1.0, 1.0 + 0.5 * 4.0])
    assert np.allclose(G[:, 1], [6.0, 1.0 + 0.5 * (1.0 + 0.5 * 8.0), 1.0 + 0.5 * 8.0])
    values = np.ones((3, 2))
    A = advantages(rewards, values, last, terminated, truncated, final_values, gamma=0.5)
    assert np.allclose(A, G - 1.0)


def test_gae_is_the_td_error_at_lambda_0_and_the_longest_return_at_lambda_1():
    rng = np.random.default_rng(0)
    T, N = 7, 4
    rewards, values = rng.normal(size=(T, N)), rng.normal(size=(T, N))
    last, final_values = rng.normal(size=N), rng.normal(size=(T, N))
    terminated = rng.random((T, N)) < 0.2
    truncated = (rng.random((T, N)) < 0.2) & ~terminated
    rollout = (rewards, values, last, terminated, truncated, final_values)
    assert np.allclose(gae_advantages(*rollout, gamma=0.9, lam=1.0),
                       advantages(*rollout, gamma=0.9))
    next_values = np.where(terminated, 0.0, np.where(truncated, final_values,
                                                     np.vstack([values[1:], last])))
    assert np.allclose(gae_advantages(*rollout, gamma=0.9, lam=0.0),
                       rewards + 0.9 * next_values - values)
    # in between: A_t = delta_t + gamma lam A_{t+1} within an episode (no end at step 0)
    plain = (rewards[:, :1], values[:, :1], last[:1], np.zeros((T, 1), bool))
    A = gae_advantages(*plain, gamma=0.9, lam=0.5)[:, 0]
    deltas = gae_advantages(*plain, gamma=0.9, lam=0.0)[:, 0]
    assert np.allclose(A[:-1], deltas[:-1] + 0.45 * A[1:]) and np.isclose(A[-1], deltas[-1])


def test_each_step_of_a_rollout_gets_the_longest_return_left():
    """Mnih et al. 2016, Algorithm S3: step t of an n-step rollout adds n - t rewards."""
    G = n_step_returns(np.ones((5, 1)), None, np.array([2.0]), np.zeros((5, 1), bool),
                       gamma=0.5)[:, 0]
    assert np.allclose(G, [sum(0.5 ** k for k in range(5 - t)) + 0.5 ** (5 - t) * 2.0
                           for t in range(5)])


def test_losses_match_their_formulas_and_keep_advantages_constant():
    logits = torch.tensor([[0.0, np.log(3.0)], [0.0, 0.0]], requires_grad=True)
    values = torch.tensor([1.0, 2.0], requires_grad=True)
    returns = torch.tensor([2.0, 0.0])
    adv = returns - values                           # carries a gradient into the critic...
    policy, value, entropy = actor_critic_losses(logits, torch.tensor([1, 0]), adv, returns,
                                                 values)
    expected_policy = -(1.0 * np.log(0.75) + (-2.0) * np.log(0.5)) / 2
    assert policy.item() == pytest.approx(expected_policy, rel=1e-6)
    assert value.item() == pytest.approx((1.0 + 4.0) / 2)
    h = lambda p: -(p * np.log(p) + (1 - p) * np.log(1 - p))  # noqa: E731
    assert entropy.item() == pytest.approx((h(0.75) + h(0.5)) / 2, rel=1e-6)
    policy.backward()
    assert values.grad is None or torch.all(values.grad == 0)   # ...but not through policy


def test_a2c_learns_cartpole_quickly_and_reproducibly():
    model = A2C("CartPole-v1", seed=1).learn(8_000, progress_bar=False)
    envs = [gym.make("CartPole-v1") for _ in range(5)]
    score = evaluate(lambda obs: model.predict(obs, deterministic=True)[0], envs).mean()
    assert score > 150                       # from about 10 for the untrained policy
    first, again = (A2C("CartPole-v1", seed=2).learn(400, progress_bar=False)
                    for _ in range(2))
    obs = np.random.default_rng(0).normal(size=(6, 4)).astype(np.float32)
    assert np.allclose(first.policy.probabilities(obs), again.policy.probabilities(obs),
                       atol=1e-5)
    assert first.episode_returns == again.episode_returns


def test_one_step_actor_critic_learns_to_walk_to_the_goal():
    # 3 x 3, no obstacles: the greedy path (4 steps) earns +1; an untrained policy dithers
    def small():
        return gym.make("rlcourse/MovingObstacles-v0", size=3, n_obstacles=0, max_steps=10)

    def greedy(obs):
        return model.predict(obs, deterministic=True)[0]

    model = OneStepActorCritic(small(), seed=0)
    assert evaluate(greedy, [small()])[0] < 1.0
    model.learn(600, progress_bar=False)
    assert evaluate(greedy, [small()])[0] == 1.0
    assert model.num_timesteps == 600 and len(model.episode_returns) > 10


def test_constructors_take_an_id_or_an_environment_and_predict_samples_by_default():
    one_step = OneStepActorCritic("CartPole-v1", seed=0)
    assert one_step.env.spec.id == "CartPole-v1"
    a2c = A2C(make_vector_env("CartPole-v1", 2), seed=0)
    assert a2c.n_envs == 2
    with pytest.raises(TypeError):
        A2C("CartPole-v1", 4)                       # hyperparameters are keyword-only
    obs = np.zeros((400, 4), dtype=np.float32)
    probabilities = one_step.policy.probabilities(obs[:1])[0]
    assert 0.2 < probabilities[0] < 0.8             # an untrained policy: far from greedy
    greedy = one_step.predict(obs, deterministic=True)[0]
    assert set(greedy.tolist()) == {int(probabilities.argmax())}
    sampled = one_step.predict(obs)[0]              # SB3's default: deterministic=False
    assert abs(sampled.mean() - probabilities[1]) < 0.1


def test_save_load_and_errors(tmp_path):
    model = A2C("CartPole-v1", n_envs=2, n_steps=4).learn(80, progress_bar=False)
    loaded = A2C.load(model.save(tmp_path / "a2c.pt"))
    obs = np.zeros((3, 4), dtype=np.float32)
    assert np.allclose(model.policy.probabilities(obs), loaded.policy.probabilities(obs))
    assert loaded.num_timesteps == 80 and isinstance(loaded.predict(obs[0])[0], int)
    with pytest.raises(RuntimeError, match="loaded without an environment"):
        loaded.learn(8)
    continued = A2C.load(tmp_path / "a2c.pt", env="CartPole-v1").learn(8, progress_bar=False)
    assert continued.num_timesteps == 88 and continued.n_envs == 2
    with pytest.raises(ValueError, match="trained on observation space"):
        A2C.load(tmp_path / "a2c.pt", env="rlcourse/MovingObstacles-v0")
    with pytest.raises(ValueError, match="not 'one_step_actor_critic'"):
        OneStepActorCritic.load(tmp_path / "a2c.pt")
    plain = gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1")])
    with pytest.raises(ValueError, match="autoresets in the same step"):
        A2C(plain)
    with pytest.raises(ValueError, match="n_envs"):
        make_vector_env("CartPole-v1", 0)


def test_benchmark_output_format():
    import argparse

    from rlcourse_machinery.bench import a2c_cartpole

    parser = argparse.ArgumentParser()
    a2c_cartpole.add_arguments(parser)
    result = a2c_cartpole.run(parser.parse_args(
        ["--seeds", "4", "--steps", "400", "--eval-every", "200",
         "--eval-episodes", "2"]))
    assert set(result["4"]) >= {"solved_step", "final_eval", "steps", "seconds"}
    assert result["4"]["steps"] == 400
