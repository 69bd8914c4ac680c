"""Hindsight experience replay (rlcourse.deep.her), DDPG+HER (rlcourse.deep.ddpg) and acting
from a numpy actor (rlcourse.deep.rollouts)."""

import numpy as np
import pytest
import torch

from rlcourse.deep.ddpg import HERAgent, HERConfig, actor_loss, critic_loss, critic_targets
from rlcourse.deep.her import HERBuffer, her_future_indices, relabel_future
from rlcourse.deep.rollouts import ActorWeights, NumpyPolicy, collect_episodes
from rlcourse.errors import UsageError
from rlcourse.fetchslide import EPISODE_STEPS, Normalizer, make_env, sparse_reward


def fake_episode(rng, T=EPISODE_STEPS):
    """An episode whose puck moves along x, one centimetre per step."""
    ag = np.zeros((T + 1, 3), np.float32)
    ag[:, 0] = np.arange(T + 1) * 0.01
    return {"obs": rng.standard_normal((T + 1, 25)).astype(np.float32), "ag": ag,
            "g": np.tile(np.array([[5.0, 0.0, 0.0]], np.float32), (T, 1)),
            "actions": rng.uniform(-1, 1, (T, 4)).astype(np.float32)}


def test_future_indices_lie_strictly_after_t_and_cover_the_end():
    rng = np.random.default_rng(0)
    t = np.repeat(np.arange(EPISODE_STEPS), 2000)
    future = her_future_indices(t, EPISODE_STEPS, rng)
    assert np.all(future > t) and np.all(future <= EPISODE_STEPS)
    # t = T - 1 can only use the final achieved goal; t = 0 reaches every later index
    assert set(future[t == EPISODE_STEPS - 1]) == {EPISODE_STEPS}
    assert set(future[t == 0]) == set(range(1, EPISODE_STEPS + 1))


def test_relabel_future_keeps_one_in_five_goals_and_recomputes_rewards():
    rng = np.random.default_rng(1)
    episode = fake_episode(rng)
    t = rng.integers(0, EPISODE_STEPS, 20_000)
    goals, rewards = relabel_future(episode["ag"], episode["g"], t, rng, replay_k=4)
    kept = np.all(goals == episode["g"][t], axis=1)
    assert kept.mean() == pytest.approx(0.2, abs=0.01)
    # a relabelled goal is the puck position of a later step: x = index / 100 > t / 100
    index = np.round(goals[~kept, 0] * 100).astype(int)
    assert np.all(index > t[~kept]) and np.all(index <= EPISODE_STEPS)
    np.testing.assert_array_equal(rewards, sparse_reward(episode["ag"][t + 1], goals))
    # the original goal (5 m away) is never reached; relabelled goals one step ahead are
    assert np.all(rewards[kept] == -1.0)
    assert np.all(rewards[~kept][index == t[~kept] + 1] == 0.0)


def test_replay_k_zero_never_relabels():
    rng = np.random.default_rng(2)
    episode = fake_episode(rng)
    t = np.arange(EPISODE_STEPS)
    goals, rewards = relabel_future(episode["ag"], episode["g"], t, rng, replay_k=0)
    np.testing.assert_array_equal(goals, episode["g"])
    assert np.all(rewards == -1.0)


def test_buffer_sample_matches_stored_transitions():
    rng = np.random.default_rng(3)
    buffer = HERBuffer(capacity=3)
    episodes = [fake_episode(rng) for _ in range(4)]
    for e in episodes:
        buffer.store(e)
    assert len(buffer) == 3 and buffer.next == 1          # the first episode was overwritten
    np.testing.assert_array_equal(buffer.obs[0], episodes[3]["obs"])
    batch = buffer.sample(512, rng)
    assert batch["obs"].shape == (512, 25) and batch["g"].shape == (512, 3)
    assert batch["actions"].shape == (512, 4) and batch["rewards"].shape == (512,)
    assert set(np.unique(batch["rewards"])) <= {-1.0, 0.0}
    # each next_obs is the row after obs in one of the stored episodes
    rows = {tuple(r) for e in episodes[1:] for r in np.concatenate(
        [e["obs"][:-1], e["obs"][1:]], axis=1)}
    assert all(tuple(r) in rows for r in np.concatenate([batch["obs"], batch["next_obs"]], 1))
    state = buffer.state_dict()
    copy = HERBuffer(capacity=3)
    copy.load_state_dict(state)
    np.testing.assert_array_equal(copy.ag, buffer.ag)
    with pytest.raises(ValueError, match="capacity"):
        HERBuffer(capacity=4).load_state_dict(state)
    with pytest.raises(ValueError, match="empty"):
        HERBuffer(capacity=2).sample(4, rng)


def test_critic_targets_bootstrap_and_clip_to_the_return_range():
    r = torch.tensor([[-1.0], [0.0], [-1.0], [0.0]])
    next_q = torch.tensor([[-10.0], [-2.0], [-60.0], [3.0]])
    y = critic_targets(r, next_q, gamma=0.98)
    np.testing.assert_allclose(y.numpy().ravel(), [-10.8, -1.96, -50.0, 0.0], rtol=1e-6)


def test_losses_match_their_formulas():
    q = torch.tensor([[-3.0], [-1.0]])
    a = torch.tensor([[0.5, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0]])
    assert actor_loss(q, a, action_l2=1.0).item() == pytest.approx(2.0 + (0.25 + 2.0) / 8)
    assert actor_loss(q, a, action_l2=0.0).item() == pytest.approx(2.0)
    q = q.clone().requires_grad_(True)
    y = torch.tensor([[-2.0], [0.0]], requires_grad=True)
    loss = critic_loss(q, y)
    assert loss.item() == pytest.approx((1.0 + 1.0) / 2)
    loss.backward()
    assert y.grad is None                                   # targets are held fixed
    np.testing.assert_allclose(q.grad.numpy().ravel(), [-1.0, -1.0])   # 2 (q - y) / n


def test_numpy_actor_matches_torch_and_normalizer_clips():
    torch.manual_seed(0)
    agent = HERAgent(HERConfig(buffer_episodes=2))
    x = np.random.default_rng(0).standard_normal((7, 28)).astype(np.float32)
    expected = agent.actor(torch.from_numpy(x)).detach().numpy()
    np.testing.assert_allclose(ActorWeights.of(agent.actor)(x), expected, atol=1e-5)
    normalizer = Normalizer(2, clip=5.0)
    normalizer.update(np.array([[0.0, 1.0], [2.0, 1.0]]))
    np.testing.assert_allclose(normalizer.mean, [1.0, 1.0])
    np.testing.assert_allclose(normalizer.std, [1.0, 0.01])           # eps floors the std
    np.testing.assert_allclose(normalizer.normalize([[3.0, 2.0]]), [[2.0, 5.0]])


def test_updates_reduce_the_critic_loss_and_polyak_moves_targets():
    rng = np.random.default_rng(4)
    agent = HERAgent(HERConfig(buffer_episodes=10, batch_size=64), seed=0)
    episodes = [fake_episode(rng) for _ in range(5)]
    for e in episodes:
        agent.buffer.store(e)
    agent.update_normalizer(episodes, rng)
    before = [p.clone() for p in agent.critic_target.parameters()]
    losses = [agent.update(rng)[0] for _ in range(60)]
    assert np.mean(losses[-10:]) < np.mean(losses[:10])
    agent.update_targets()
    for b, p, t in zip(before, agent.critic.parameters(), agent.critic_target.parameters()):
        torch.testing.assert_close(t, 0.95 * b + 0.05 * p)


def test_collect_episodes_on_fetchslide_is_seeded():
    envs = [make_env().unwrapped for _ in range(2)]
    agent = HERAgent(HERConfig(buffer_episodes=2), seed=0)
    first = collect_episodes(envs, agent.policy_weights(), [3, 4], np.random.default_rng(0))
    again = collect_episodes(envs, agent.policy_weights(), [3, 4], np.random.default_rng(0))
    assert first[0]["obs"].shape == (EPISODE_STEPS + 1, 25)
    assert first[0]["actions"].shape == (EPISODE_STEPS, 4)
    np.testing.assert_array_equal(first[1]["ag"], again[1]["ag"])
    assert np.all(np.abs(first[0]["actions"]) <= 1.0)
    # the stored achieved goal is the puck position: the first 3 of 'observation' 3..5
    np.testing.assert_allclose(first[0]["ag"], first[0]["obs"][:, 3:6])
    policy = NumpyPolicy(agent.policy_weights())
    greedy = collect_episodes(envs, agent.policy_weights(), [3], np.random.default_rng(0),
                              explore=False)
    x = np.concatenate([greedy[0]["obs"][:-1], greedy[0]["g"]], axis=1)
    np.testing.assert_allclose(greedy[0]["actions"], policy.act_flat(x), atol=1e-6)


def test_process_collector_matches_inline_collection():
    from rlcourse_machinery.train._fetchslide.collect import make_collector

    agent = HERAgent(HERConfig(buffer_episodes=2), seed=0)
    weights = agent.policy_weights()
    inline = make_collector(0, 2)
    inline.submit(weights, [8, 9], 123, 0.3, 0.2)
    expected = inline.result()
    inline.close()
    worker = make_collector(1, 2)
    try:
        worker.submit(weights, [8, 9], 123, 0.3, 0.2)
        got = worker.result()
    finally:
        worker.close()
    assert not worker.process.is_alive()
    for a, b in zip(got, expected):
        np.testing.assert_allclose(a["obs"], b["obs"], atol=1e-6)
        np.testing.assert_array_equal(a["actions"], b["actions"])


def test_agent_learns_predicts_saves_and_loads(tmp_path):
    config = HERConfig(buffer_episodes=8, batch_size=16, updates_per_cycle=2,
                       episodes_per_cycle=2)
    agent = HERAgent(config, seed=0)
    seen = []
    assert agent.learn(200, callback=lambda a: seen.append(a.num_timesteps)) is agent
    assert seen == [100, 200] and agent.updates == 4 and len(agent.buffer) == 4
    obs, _ = make_env().reset(seed=0)
    action, state = agent.predict(obs)
    assert action.shape == (4,) and state is None
    np.testing.assert_allclose(action, agent.act_flat(np.concatenate(
        [obs["observation"], obs["desired_goal"]])[None])[0], atol=1e-6)
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    assert agent.predict(batch)[0].shape == (2, 4)
    noisy, _ = agent.predict(obs, deterministic=False, rng=np.random.default_rng(0))
    assert np.all(np.abs(noisy) <= 1) and not np.allclose(noisy, action)
    path = agent.save(tmp_path / "agent.pt")
    clone = HERAgent.load(path)
    np.testing.assert_allclose(clone.predict(obs)[0], action, atol=1e-6)
    assert clone.updates == 4 and clone.num_timesteps == 200 and len(clone.buffer) == 0
    clone.learn(100)                       # a loaded agent learns on
    assert clone.num_timesteps == 300
    with pytest.raises(ValueError, match="positive"):
        agent.learn(0)


def test_cycle_stores_updates_and_moves_the_targets_once():
    rng = np.random.default_rng(6)
    agent = HERAgent(HERConfig(buffer_episodes=4, batch_size=8, updates_per_cycle=3), seed=0)
    before = [p.clone() for p in agent.actor_target.parameters()]
    lq, lpi = agent.cycle([fake_episode(rng), fake_episode(rng)], rng)
    assert len(agent.buffer) == 2 and agent.updates == 3 and np.isfinite(lq)
    assert agent.num_timesteps == 2 * EPISODE_STEPS and agent.normalizer.count == 100
    after = list(agent.actor_target.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(before, after))


def episode_with_goal(rng, start, goal, T=EPISODE_STEPS):
    """An episode whose puck moves along x from `start` cm, with desired goal (goal, 1, 0)."""
    ag = np.zeros((T + 1, 3), np.float32)
    ag[:, 0] = (start + np.arange(T + 1)) * 0.01
    return {"obs": rng.standard_normal((T + 1, 25)).astype(np.float32), "ag": ag,
            "g": np.tile(np.array([[goal, 1.0, 0.0]], np.float32), (T, 1)),
            "actions": rng.uniform(-1, 1, (T, 4)).astype(np.float32)}


def futureactual_batch(n_episodes=6, batch_size=40_000, warmup=0, seed=4):
    rng = np.random.default_rng(seed)
    buffer = HERBuffer(capacity=10, relabel="futureactual", actual_fraction=0.4,
                       future_warmup=warmup)
    # episode i: the puck runs from 1000 * i cm (so every achieved goal names its episode),
    # the desired goal is (100 + i, 1, 0) (y = 1 tells desired from achieved goals)
    for i in range(n_episodes):
        buffer.store(episode_with_goal(rng, 1000 * i, 100.0 + i))
    # which episode and step each sampled transition came from, from its observation
    where = {tuple(buffer.obs[e, t]): (e, t) for e in range(n_episodes)
             for t in range(EPISODE_STEPS)}
    batch = buffer.sample(batch_size, rng)
    ep, t = np.array([where[tuple(o)] for o in batch["obs"]]).T
    return buffer, batch, ep, t


def test_futureactual_mixes_own_future_and_borrowed_desired_goals():
    buffer, batch, ep, t = futureactual_batch()
    g = batch["g"]
    own = (g[:, 1] == 1.0) & (g[:, 0] == 100.0 + ep)
    borrowed = (g[:, 1] == 1.0) & ~own
    achieved = g[:, 1] == 0.0
    assert np.all(own | borrowed | achieved)
    # the mixture of mrl's futureactual_2_2: 20% own, 40% future, 40% other episodes' goals
    # (a borrowed goal can come from the same episode: 1 in 6 here, counted as own)
    assert own.mean() == pytest.approx(0.2 + 0.4 / 6, abs=0.01)
    assert borrowed.mean() == pytest.approx(0.4 * 5 / 6, abs=0.01)
    assert achieved.mean() == pytest.approx(0.4, abs=0.01)
    # every borrowed goal is some stored episode's desired goal ...
    assert set(np.round(g[borrowed, 0] - 100).astype(int)) == set(range(6))
    # ... and every achieved goal comes from the future of the transition's own episode:
    # no achieved goal of another episode leaks in
    cm = np.round(g[achieved, 0] * 100).astype(int)
    assert np.all(cm - 1000 * ep[achieved] > t[achieved])
    assert np.all(cm - 1000 * ep[achieved] <= EPISODE_STEPS)
    np.testing.assert_array_equal(batch["rewards"],
                                  sparse_reward(buffer.ag[ep, t + 1], g))


def test_futureactual_relabels_as_future_during_its_warmup():
    # 6 episodes are 300 steps, below a warm-up of 1000: no borrowed goals yet
    _, batch, ep, t = futureactual_batch(warmup=1000)
    g = batch["g"]
    own = (g[:, 1] == 1.0) & (g[:, 0] == 100.0 + ep)
    assert np.all(own | (g[:, 1] == 0.0))
    assert own.mean() == pytest.approx(0.2, abs=0.01)


def test_future_strategy_draws_are_unchanged_by_the_new_option():
    # the default strategy must give the same batch as before the option existed (the
    # shipped FetchSlide runs were trained with it)
    rng = np.random.default_rng(5)
    a, b = HERBuffer(capacity=4), HERBuffer(capacity=4, relabel="future", future_warmup=0)
    for _ in range(3):
        e = fake_episode(rng)
        a.store(e)
        b.store(e)
    x, y = a.sample(256, np.random.default_rng(9)), b.sample(256, np.random.default_rng(9))
    for key in x:
        np.testing.assert_array_equal(x[key], y[key])
    rng = np.random.default_rng(9)
    ep, t = rng.integers(0, 3, 256), rng.integers(0, EPISODE_STEPS, 256)
    relabel = rng.random(256) < 0.8
    future = her_future_indices(t, EPISODE_STEPS, rng)
    expected = a.g[ep, t].copy()
    expected[relabel] = a.ag[ep[relabel], future[relabel]]
    np.testing.assert_array_equal(x["g"], expected)


def test_relabel_options_are_checked():
    with pytest.raises(ValueError, match="relabel='final'"):
        HERBuffer(capacity=2, relabel="final")
    with pytest.raises(ValueError, match="actual_fraction=0.9"):
        HERBuffer(capacity=2, relabel="futureactual", actual_fraction=0.9)


def filled_agent(actor_delay, seed=5):
    agent = HERAgent(HERConfig(buffer_episodes=4, batch_size=8, actor_delay=actor_delay),
                     seed=0)
    rng = np.random.default_rng(seed)
    episodes = [fake_episode(rng), fake_episode(rng)]
    for e in episodes:
        agent.buffer.store(e)
    agent.update_normalizer(episodes, rng)
    return agent, rng


def test_a_delayed_actor_changes_only_at_every_kth_update():
    agent, rng = filled_agent(actor_delay=3)
    changed, critic_changed = [], []
    for _ in range(7):
        actor = [p.clone() for p in agent.actor.parameters()]
        critic = [p.clone() for p in agent.critic.parameters()]
        _, actor_loss_value = agent.update(rng)
        changed.append(any(not torch.equal(a, p) for a, p in zip(actor, agent.actor.parameters())))
        critic_changed.append(any(not torch.equal(a, p)
                                  for a, p in zip(critic, agent.critic.parameters())))
        assert (actor_loss_value is not None) == changed[-1]
    assert changed == [False, False, True, False, False, True, False]    # updates 3 and 6
    assert all(critic_changed)                                          # the critic: each one


def test_actor_delay_one_is_ddpg_updating_the_actor_every_time():
    agent, rng = filled_agent(actor_delay=1)
    assert all(agent.update(rng)[1] is not None for _ in range(4))
    assert HERConfig().actor_delay == 1


OLD_DEFAULTS = {"td3": False, "n_critics": 1, "layer_norm": False, "target_noise": 0.2,
                "target_noise_clip": 0.5, "policy_delay": 2}


def test_configs_of_earlier_versions_load_without_their_removed_options():
    import json

    from rlcourse.fetchslide import SHIPPED

    shipped = json.loads((SHIPPED / "policy.json").read_text())["config"]
    assert {k: shipped[k] for k in OLD_DEFAULTS} == OLD_DEFAULTS     # as today's code saved
    config = HERConfig.from_dict(shipped)
    assert config.gamma == 0.95 and config.episodes_per_cycle == 4 and config.actor_delay == 1
    assert HERConfig.from_dict(HERConfig().to_dict()) == HERConfig()


@pytest.mark.parametrize("used", [{"td3": True}, {"n_critics": 3}, {"layer_norm": True},
                                  {"td3": True, "n_critics": 2}])
def test_a_config_that_used_a_removed_option_is_refused(used):
    old = {**HERConfig().to_dict(), **OLD_DEFAULTS, **used}
    with pytest.raises(UsageError, match="no recorded run used them") as error:
        HERConfig.from_dict(old, what="agent.pt")
    assert str(error.value).startswith("agent.pt was trained with ")
    assert all(f"{k}={v!r}" in str(error.value) for k, v in used.items())
    with pytest.raises(UsageError, match="unknown hyperparameters: wings"):
        HERConfig.from_dict({**HERConfig().to_dict(), "wings": 2})


def test_an_agent_saved_by_an_earlier_version_loads_and_one_that_used_td3_is_refused(tmp_path):
    from rlcourse.fetchslide import save_file

    agent = HERAgent(HERConfig(buffer_episodes=2), seed=3)
    state = agent.state_dict(with_buffer=False)
    # as the earlier code saved it: the removed options in its config, at their defaults
    save_file(tmp_path / "old.pt", kind=HERAgent.KIND, seed=3,
              agent={**state, "config": {**state["config"], **OLD_DEFAULTS}})
    loaded = HERAgent.load(tmp_path / "old.pt")
    x = np.random.default_rng(0).standard_normal((3, 28)).astype(np.float32)
    np.testing.assert_array_equal(loaded.act_flat(x), agent.act_flat(x))
    save_file(tmp_path / "td3.pt", kind=HERAgent.KIND, seed=3,
              agent={**state, "config": {**state["config"], **OLD_DEFAULTS, "td3": True}})
    with pytest.raises(UsageError, match="td3=True"):
        HERAgent.load(tmp_path / "td3.pt")


def test_buffer_counts_every_episode_stored_and_old_states_get_a_consistent_count():
    rng = np.random.default_rng(8)
    buffer = HERBuffer(capacity=3)
    for _ in range(7):
        buffer.store(fake_episode(rng))
    assert (buffer.stored, buffer.size, buffer.next) == (7, 3, 1)
    state = buffer.state_dict()
    del state["stored"]                              # a file of the earlier buffer
    copy = HERBuffer(capacity=3)
    copy.load_state_dict(state)
    assert copy.stored % 3 == copy.next and copy.stored >= copy.size


def test_an_evaluation_in_the_collector_gives_the_agents_own_numbers():
    from rlcourse_machinery.train._fetchslide import collect
    from rlcourse_machinery.train._fetchslide.loop import evaluate

    agent, rng = filled_agent(actor_delay=1)
    for _ in range(3):
        agent.update(rng)
    seeds = list(range(1000, 1012))                 # a piece of 10, then one of 2
    envs = [make_env().unwrapped for _ in range(collect.EVALUATION_ENVS)]
    success, distance, _ = evaluate(agent.act_flat, seeds, envs)
    *pieces, result = collect.evaluation_pieces(collect.policy_message(agent), seeds, envs)
    assert pieces == [None]
    np.testing.assert_array_equal(result["success"], success)
    np.testing.assert_array_equal(result["final_distance"], distance)
