"""DDPG with and without hindsight relabelling on ``rlcourse/PointGoal-v0``, in one function.

The same learner twice: `ddpg_her` with ``replay_k = 4`` is DDPG+HER (Andrychowicz et al.
2017, the 'future' strategy), with ``replay_k = 0`` it is plain DDPG (Lillicrap et al. 2016)
on the very same transitions with their original goals. Comparing the two isolates what
hindsight relabelling adds; comparing DDPG+HER with another learner would not.

The pieces are the library's: `rlcourse.deep.her.relabel_future` (the relabelling, with the
environment's own `compute_reward`) and the losses of `rlcourse.deep.ddpg`. The task is small
enough (a point, a goal, 20 steps) that a run of 60 episodes takes a second or two.
"""

import gymnasium as gym
import numpy as np
import torch

import rlcourse.envs  # noqa: F401  (registers rlcourse/PointGoal-v0)
from rlcourse.deep.ddpg import actor_loss, critic_loss, critic_targets
from rlcourse.deep.her import relabel_future
from rlcourse.deep.nets import mlp


def ddpg_her(episodes=60, replay_k=4, seed=0, updates=10, batch_size=128, gamma=0.9,
             polyak=0.95, noise=0.2, random_eps=0.3, lr=3e-3, hidden=64, copies=4,
             eval_every=10, eval_episodes=50):
    """DDPG(+HER) on PointGoal-v0; returns a dict of what happened.

    Per episode: 20 exploring steps (with probability `random_eps` a uniform action, else
    ``pi(s, g) + N(0, noise^2)``, clipped); the episode's 20 transitions stored `copies`
    times, each copy relabelled by `relabel_future` with `replay_k` (0: never, so no HER);
    then `updates` steps of the critic on ``(Q(s, g, a) - y)^2`` with
    ``y = clip(r + gamma Q'(s', g, pi'(s', g)), -1/(1 - gamma), 0)`` and of the actor on
    ``-Q(s, g, pi(s, g)) + |pi|^2``; then Polyak targets ``theta' <- polyak theta' + (1 -
    polyak) theta``. Every `eval_every` episodes the actor, without noise, plays
    `eval_episodes` test episodes (seeds 10**6 ..).

    Returns ``{"episodes": [...], "test_success": [...], "train_success": [...],
    "zero_reward_share": float}``: the episode counts at the evaluations, the test success
    rates there, each training episode's final success, and the share of stored rewards
    that are 0 (the transitions that carry the signal of reaching a goal).
    """
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    env = gym.make("rlcourse/PointGoal-v0")
    reward_fn = env.unwrapped.compute_reward
    T = env.spec.max_episode_steps
    actor, actor_target = (mlp([4, hidden, hidden, 2], output_activation=torch.nn.Tanh)
                           for _ in range(2))
    critic, critic_target = (mlp([6, hidden, hidden, 1]) for _ in range(2))
    actor_target.load_state_dict(actor.state_dict())
    critic_target.load_state_dict(critic.state_dict())
    actor_optimizer = torch.optim.Adam(actor.parameters(), lr=lr)
    critic_optimizer = torch.optim.Adam(critic.parameters(), lr=lr)
    size = episodes * T * copies
    x, x2 = np.zeros((size, 4), np.float32), np.zeros((size, 4), np.float32)
    a_store, r_store = np.zeros((size, 2), np.float32), np.zeros((size, 1), np.float32)
    filled, train_success, evaluated, test_success = 0, [], [], []
    test_envs = [gym.make("rlcourse/PointGoal-v0") for _ in range(eval_episodes)]
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed * 10_000 + episode)
        positions, goals, actions = [obs["achieved_goal"]], [], []
        for _ in range(T):
            goals.append(obs["desired_goal"])
            with torch.no_grad():
                a = actor(torch.as_tensor(np.concatenate([positions[-1], goals[-1]]))).numpy()
            a = np.clip(a + noise * rng.standard_normal(2), -1.0, 1.0)
            if rng.random() < random_eps:
                a = rng.uniform(-1.0, 1.0, 2)
            actions.append(a)
            obs, _, _, _, info = env.step(a.astype(np.float32))
            positions.append(obs["achieved_goal"])
        train_success.append(float(info["is_success"]))
        positions, goals, actions = np.array(positions), np.array(goals), np.array(actions)
        t = np.tile(np.arange(T), copies)
        new_goals, rewards = relabel_future(positions, goals, t, rng, replay_k, reward_fn)
        rows = slice(filled, filled + len(t))
        x[rows] = np.concatenate([positions[t], new_goals], axis=1)
        x2[rows] = np.concatenate([positions[t + 1], new_goals], axis=1)
        a_store[rows], r_store[rows, 0] = actions[t], rewards
        filled += len(t)
        for _ in range(updates):
            i = rng.integers(0, filled, batch_size)
            s, s2, a, r = (torch.from_numpy(v[i]) for v in (x, x2, a_store, r_store))
            with torch.no_grad():
                y = critic_targets(r, critic_target(torch.cat([s2, actor_target(s2)], 1)), gamma)
            loss = critic_loss(critic(torch.cat([s, a], 1)), y)
            critic_optimizer.zero_grad()
            loss.backward()
            critic_optimizer.step()
            pi = actor(s)
            loss = actor_loss(critic(torch.cat([s, pi], 1)), pi)
            actor_optimizer.zero_grad()
            loss.backward()
            actor_optimizer.step()
        with torch.no_grad():
            for net, target in ((actor, actor_target), (critic, critic_target)):
                for p, p_target in zip(net.parameters(), target.parameters()):
                    p_target.mul_(polyak).add_(p, alpha=1.0 - polyak)
        if (episode + 1) % eval_every == 0:
            evaluated.append(episode + 1)
            test_success.append(test(actor, test_envs))
    return {"episodes": evaluated, "test_success": test_success,
            "train_success": train_success,
            "zero_reward_share": float(np.mean(r_store[:filled] == 0.0))}


def test(actor, envs, first_seed=10**6):
    """Success rate of `actor` without noise on one PointGoal-v0 episode per environment of
    `envs`, seeded from `first_seed`, all in lockstep (one forward pass per step for all)."""
    obs = [env.reset(seed=first_seed + i)[0] for i, env in enumerate(envs)]
    for _ in range(envs[0].spec.max_episode_steps):
        inputs = np.stack([np.concatenate([o["observation"], o["desired_goal"]]) for o in obs])
        with torch.no_grad():
            actions = actor(torch.as_tensor(inputs)).numpy()
        steps = [env.step(a) for env, a in zip(envs, actions)]
        obs, infos = [s[0] for s in steps], [s[4] for s in steps]
    return float(np.mean([info["is_success"] for info in infos]))
