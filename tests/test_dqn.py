"""DQN: the target, the replay buffer, the schedule, learning, saving and loading."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

import rlcourse.envs  # noqa: F401
from rlcourse.deep.common import evaluate
from rlcourse.deep.dqn import DQN, ReplayBuffer, dqn_targets
from rlcourse.policies import epsilon_greedy
from rlcourse.errors import UsageError


def test_targets_mask_terminal_states_and_double_q_picks_with_the_online_net():
    rewards = torch.tensor([1.0, 1.0, -1.0])
    next_q_target = torch.tensor([[2.0, 5.0], [3.0, 1.0], [4.0, 4.0]])
    terminated = torch.tensor([0.0, 1.0, 0.0])
    y = dqn_targets(rewards, next_q_target, terminated, gamma=0.5)
    assert torch.allclose(y, torch.tensor([1.0 + 0.5 * 5.0, 1.0, -1.0 + 0.5 * 4.0]))
    next_q_online = torch.tensor([[9.0, 0.0], [0.0, 9.0], [0.0, 9.0]])
    y = dqn_targets(rewards, next_q_target, terminated, 0.5, next_q_online)
    assert torch.allclose(y, torch.tensor([1.0 + 0.5 * 2.0, 1.0, -1.0 + 0.5 * 4.0]))


def test_replay_buffer_is_a_ring_and_samples_what_it_holds():
    buffer = ReplayBuffer(3, 2, rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="empty"):
        buffer.sample(1)
    for i in range(5):
        buffer.add([i, i], i % 2, float(i), [i + 1, i + 1], i == 4)
    assert len(buffer) == 3 and buffer.position == 2
    assert sorted(buffer.rewards.tolist()) == [2.0, 3.0, 4.0]     # 0 and 1 were overwritten
    batch = buffer.sample(64)
    assert batch["obs"].shape == (64, 2) and batch["obs"].dtype == np.float32
    assert set(batch["rewards"].tolist()) <= {2.0, 3.0, 4.0}
    assert np.array_equal(batch["next_obs"], batch["obs"] + 1)    # rows stay together
    assert np.array_equal(batch["terminated"], (batch["rewards"] == 4.0).astype(np.float32))


def test_dqns_epsilon_greedy_takes_the_first_of_tied_maxima_and_explores_at_rate_epsilon():
    # what DQN calls: policies.epsilon_greedy(..., ties="first")
    rng, twin = np.random.default_rng(0), np.random.default_rng(0)
    assert epsilon_greedy(np.array([1.0, 3.0, 3.0], dtype=np.float32), 0.0, rng,
                          ties="first") == 1
    twin.random()                                   # one uniform for the epsilon test...
    assert rng.random() == twin.random()            # ...and nothing for the tie
    actions = epsilon_greedy(np.tile([0.0, 2.0, 2.0], (4000, 1)), 0.3, np.random.default_rng(1),
                             ties="first")
    counts = np.bincount(actions, minlength=3) / 4000
    assert counts == pytest.approx([0.1, 0.8, 0.1], abs=0.02)   # 1 - 0.3 + 0.3 / 3 greedy


def test_epsilon_decays_per_environment_step():
    # epsilon (a rlcourse.policies.linear_schedule) follows the environment steps, whether or
    # not any training happens
    seen = []
    model = DQN(gym.make("CartPole-v1"), exploration_fraction=0.5, learning_starts=10 ** 6)
    model.learn(1000, callback=lambda m: seen.append(m.exploration_rate), progress_bar=False)
    assert model.num_updates == 0
    final = model.exploration_final_eps
    assert seen[0] == 1.0 and seen[250] == pytest.approx(1.0 - (1.0 - final) * 0.5)
    assert seen[499] > final and seen[500:] == [pytest.approx(final)] * 500


def test_truncation_is_not_stored_as_terminal():
    env = gym.make("rlcourse/RobotCollect-v0", max_steps=5)
    model = DQN(env, learning_starts=10 ** 6, exploration_initial_eps=0.0,
                exploration_final_eps=0.0)
    # the greedy policy of an untrained net rarely collects all three objects in 5 steps
    model.learn(50, progress_bar=False)
    assert len(model.episode_returns) >= 9
    assert model.replay.terminated[:50].sum() == 0


@pytest.mark.slow
def test_learns_the_robot_world_and_is_reproducible():
    def train(seed):
        env = gym.make("rlcourse/RobotCollect-v0")
        return DQN(env, seed=seed, learning_starts=500, exploration_fraction=0.5,
                   target_update_interval=200).learn(6000, progress_bar=False)

    model = train(0)
    env = gym.make("rlcourse/RobotCollect-v0")
    returns = evaluate(lambda obs: model.predict(obs, deterministic=True)[0], [env])
    assert returns[0] == pytest.approx(21.0)        # the optimal tour (value iteration)
    again = train(0)
    assert np.allclose(model.q_values(np.arange(5)), again.q_values(np.arange(5)), atol=1e-4)


def test_save_and_load_keep_networks_optimizer_and_counters(tmp_path):
    env = gym.make("CartPole-v1")
    model = DQN(env, learning_starts=100, seed=3).learn(400, progress_bar=False)
    path = model.save(tmp_path / "dqn.pt")
    loaded = DQN.load(path)
    obs = np.random.default_rng(0).normal(size=(8, 4)).astype(np.float32)
    assert np.array_equal(model.predict(obs, deterministic=True)[0],
                          loaded.predict(obs, deterministic=True)[0])
    assert loaded.num_timesteps == 400 and loaded.num_updates == model.num_updates
    saved = model.optimizer.state_dict()["state"][0]["exp_avg"]
    assert torch.equal(loaded.optimizer.state_dict()["state"][0]["exp_avg"], saved)
    action, state = loaded.predict(obs[0])
    assert isinstance(action, int) and state is None
    with pytest.raises(RuntimeError, match="loaded without an environment"):
        loaded.learn(10)
    continued = DQN.load(path, env=gym.make("CartPole-v1")).learn(50, progress_bar=False)
    assert continued.num_timesteps == 450
    with pytest.raises(ValueError, match="trained on observation space"):
        DQN.load(path, env=gym.make("rlcourse/RobotCollect-v0"))
    with pytest.raises(UsageError, match="no checkpoint"):
        DQN.load(tmp_path / "missing.pt")


def test_takes_an_id_like_an_environment_and_hyperparameters_by_keyword():
    model = DQN("CartPole-v1", seed=0)
    assert model.env.spec.id == "CartPole-v1" and model.obs_size == 4
    with pytest.raises(TypeError):
        DQN("CartPole-v1", 1e-3)                    # hyperparameters are keyword-only
    with pytest.raises(TypeError, match="registered id"):
        DQN(42)


def test_predict_explores_unless_asked_for_the_greedy_action():
    model = DQN("CartPole-v1", seed=0)
    obs = np.zeros((200, 4), dtype=np.float32)
    greedy = model.predict(obs, deterministic=True)[0]
    assert len(set(greedy.tolist())) == 1               # the same state: one argmax
    model.exploration_rate = 1.0                        # SB3's default: deterministic=False
    assert len(set(model.predict(obs)[0].tolist())) == 2
    model.exploration_rate = 0.0
    assert np.array_equal(model.predict(obs)[0], greedy)


def test_tau_is_the_online_networks_weight_in_the_soft_update():
    # SB3's meaning: Q_bar <- tau Q + (1 - tau) Q_bar; tau = 1 copies Q
    model = DQN("CartPole-v1", tau=0.25, seed=0)
    with torch.no_grad():
        for p in model.q_net.parameters():
            p.fill_(1.0)
        for p in model.q_target.parameters():
            p.fill_(0.0)
    model._update_target()
    assert all(torch.allclose(p, torch.full_like(p, 0.25)) for p in model.q_target.parameters())
    hard = DQN("CartPole-v1", tau=1.0, seed=0)
    with torch.no_grad():
        for p in hard.q_net.parameters():
            p.add_(1.0)
    hard._update_target()
    assert all(torch.equal(a, b) for a, b in zip(hard.q_net.parameters(),
                                                 hard.q_target.parameters()))


def test_bad_arguments_are_named():
    with pytest.raises(TypeError, match="Discrete action space"):
        DQN(gym.make("Pendulum-v1"))
    with pytest.raises(ValueError, match="tau"):
        DQN(gym.make("CartPole-v1"), tau=0.0)
    with pytest.raises(ValueError, match="batch_size"):
        DQN(gym.make("CartPole-v1"), batch_size=0)
    with pytest.raises(ValueError, match="total_timesteps"):
        DQN(gym.make("CartPole-v1")).learn(0)


def test_benchmark_output_format():
    import argparse

    from rlcourse_machinery.bench import dqn_cartpole

    parser = argparse.ArgumentParser()
    dqn_cartpole.add_arguments(parser)
    args = parser.parse_args(["--seeds", "0", "--steps", "600", "--eval-every", "300",
                              "--eval-episodes", "2"])
    result = dqn_cartpole.run(args)
    assert list(result) == ["0"]
    assert set(result["0"]) >= {"solved_step", "final_eval", "steps", "seconds"}
    assert result["0"]["steps"] == 600 and result["0"]["solved_step"] is None
    with pytest.raises(UsageError, match="repeated"):
        dqn_cartpole.run(parser.parse_args(["--seeds", "1", "1"]))


def test_shipped_cartpole_policies_are_small_and_balance():
    from rlcourse_machinery.train.cartpole import DATA, load_policy

    envs = [gym.make("CartPole-v1") for _ in range(5)]
    for algo in ("dqn", "a2c"):
        assert (DATA / f"{algo}.pt").stat().st_size < 1_000_000
        policy = load_policy(algo)
        returns = evaluate(lambda obs: policy.predict(obs, deterministic=True)[0], envs, seed=123)
        assert returns.mean() > 400
    with pytest.raises(UsageError, match="shipped CartPole policies"):
        load_policy("ppo")


class _OneStepBandit(gym.Env):
    """Every action ends the episode with reward 1: Q(s, a) = 1 for both actions."""

    observation_space = spaces.Discrete(1)
    action_space = spaces.Discrete(2)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        return 0, {}

    def step(self, action):
        return 0, 1.0, True, False, {}


def test_loss_and_q_value_logs_follow_the_values_being_learned():
    model = DQN(_OneStepBandit(), learning_starts=10, train_freq=1, gradient_steps=1,
                learning_rate=1e-2, seed=0).learn(1_000, progress_bar=False)
    # training starts once a batch (64) is stored: 937 phases, one entry per 100 of them,
    # the last for the remaining 37
    assert len(model.losses) == len(model.q_means) == len(model.loss_steps) == 10
    assert model.loss_steps == [163 + 100 * i for i in range(9)] + [1_000]
    assert model.q_means[-1] == pytest.approx(1.0, abs=0.02)       # Q(s, a) -> r = 1
    assert abs(model.q_means[0] - 1.0) > 5 * abs(model.q_means[-1] - 1.0)
    assert model.losses[-1] < 1e-3 < model.losses[0]


def test_cartpole_training_writes_dqn_diagnostics(tmp_path):
    import argparse

    from rlcourse_machinery.train import cartpole

    parser = argparse.ArgumentParser()
    cartpole.add_arguments(parser)
    args = parser.parse_args(["--algo", "dqn", "--variant", "no-target", "--seeds", "3",
                              "--steps", "1500", "--eval-every", "500",
                              "--eval-episodes", "3", "--out", str(tmp_path)])
    cartpole.run(args)
    rows = cartpole.load_diagnostics(tmp_path / "dqn_diagnostics.csv")
    assert [r["step"] for r in rows] == [500, 1000, 1500]
    assert rows[0]["loss"] is None and rows[-1]["loss"] > 0     # training starts at 1,000
    assert all(r["variant"] == "no-target" and r["seed"] == 3 for r in rows)
    assert all(0.0 <= r["push_left"] <= 1.0 for r in rows)
    curves = [r for r in cartpole.load_curves(tmp_path / "curves.csv")]
    assert [r["mean_return"] for r in curves] == [r["mean_return"] for r in rows]
    with pytest.raises(UsageError, match="no DQN diagnostics"):
        cartpole.load_diagnostics(tmp_path / "missing.csv")


def test_bench_compare_sb3_names_the_missing_package_before_any_work(monkeypatch):
    import argparse
    import sys

    from rlcourse_machinery.bench import dqn_cartpole

    monkeypatch.setitem(sys.modules, "stable_baselines3", None)     # as if not installed
    parser = argparse.ArgumentParser()
    dqn_cartpole.add_arguments(parser)
    trained = []
    monkeypatch.setattr(dqn_cartpole._cartpole, "run_seeds", lambda *a: trained.append(a))
    with pytest.raises(UsageError, match="pip install stable-baselines3"):
        dqn_cartpole.run(parser.parse_args(["--compare-sb3", "--steps", "10"]))
    assert trained == []


def test_bench_gives_sb3_our_hyperparameters():
    pytest.importorskip("stable_baselines3")
    from rlcourse_machinery.bench import dqn_cartpole

    ours = DQN("CartPole-v1", seed=3).hyperparameters
    theirs = dqn_cartpole.sb3_dqn(ours)
    for name in ("learning_rate", "buffer_size", "learning_starts", "batch_size", "gamma",
                 "target_update_interval", "tau", "exploration_fraction",
                 "exploration_initial_eps", "exploration_final_eps", "max_grad_norm",
                 "gradient_steps"):
        assert getattr(theirs, name) == ours[name], name
    assert theirs.train_freq.frequency == ours["train_freq"] and theirs.seed == 3
    assert theirs.policy_kwargs["net_arch"] == list(ours["hidden_sizes"])
