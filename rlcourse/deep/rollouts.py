"""Acting on FetchSlide from a numpy copy of the actor: DDPG's exploration and collecting
episodes for the replay buffer.

numpy, not torch, on purpose: a second process that only collects episodes
(`rlcourse_machinery.train._fetchslide.collect`) needs no torch, and one actor call on a few
observations is faster in numpy than through torch's dispatch.

* `ActorWeights`: the actor ``pi(s, g)`` as a list of numpy ``(weight, bias)`` layers;
* `NumpyPolicy`: normalise the inputs, then `ActorWeights` (deterministic);
* `exploratory`: DDPG+HER's exploration (Andrychowicz et al. 2017, baselines' ``her``): with
  probability `random_eps` a uniformly random action, otherwise ``pi + N(0, noise_eps)``;
* `collect_episodes`: one episode in each of several environments, in lockstep.
"""

import numpy as np

from rlcourse.fetchslide import ACTION_SIZE, EPISODE_STEPS, GOAL_SIZE, OBS_SIZE, flatten_obs


class ActorWeights:
    """A numpy copy of an actor `mlp` (ReLU hidden layers, tanh output) for fast acting on
    one or a few observations. `layers` is a list of ``(weight (in, out), bias)`` arrays."""

    def __init__(self, layers):
        self.layers = layers

    @classmethod
    def of(cls, actor):
        """The layers of a torch actor (an ``nn.Sequential`` of ``nn.Linear`` and
        activations), copied."""
        return cls([(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy())
                    for m in actor if hasattr(m, "weight")])

    def __call__(self, x):
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            x = np.maximum(x, 0.0) if i < len(self.layers) - 1 else np.tanh(x)
        return x


class NumpyPolicy:
    """Deterministic action from `HERAgent.policy_weights()`: numpy actor layers and the
    normaliser's statistics (inputs clipped at ``obs_clip``, normalised, clipped at ``clip``)."""

    def __init__(self, weights):
        self.actor = ActorWeights(weights["layers"])
        self.mean, self.std = weights["mean"], weights["std"]
        self.clip, self.obs_clip = weights["clip"], weights["obs_clip"]

    def act_flat(self, x):
        x = np.clip(np.asarray(x, np.float32), -self.obs_clip, self.obs_clip)
        x = np.clip((x - self.mean) / self.std, -self.clip, self.clip)
        return self.actor(x).astype(np.float32)

    def __call__(self, obs):
        return self.act_flat(flatten_obs(obs))


def exploratory(actions, rng, random_eps=0.3, noise_eps=0.2):
    """Exploration of DDPG+HER: Gaussian noise on the actor's actions, clipped to [-1, 1],
    and with probability `random_eps` a uniformly random action instead."""
    u = np.clip(actions + noise_eps * rng.standard_normal(actions.shape), -1.0, 1.0)
    random = rng.random(len(u)) < random_eps
    u[random] = rng.uniform(-1.0, 1.0, (int(random.sum()), actions.shape[-1]))
    return u.astype(np.float32)


def make_collect_envs(n):
    """`n` FetchSlide environments for collecting: unwrapped, since the wrappers' per-step
    checks cost time and episodes are cut at exactly 50 steps here anyway (FetchSlide never
    terminates early)."""
    from rlcourse.fetchslide import make_env

    return [make_env().unwrapped for _ in range(n)]


def collect_episodes(envs, weights, seeds, rng, random_eps=0.3, noise_eps=0.2,
                     explore=True):
    """Run one episode in each of `envs` in lockstep (one batched actor call per step).

    `weights` is `HERAgent.policy_weights()` or None for uniformly random actions. Episodes
    start from ``env.reset(seed=seeds[i])``. Returns a list of episode dicts (``obs``, ``ag``,
    ``g``, ``actions``, plus ``success``: the last step's ``info["is_success"]`` and
    ``final_distance`` in metres).
    """
    policy = None if weights is None else NumpyPolicy(weights)
    if len(seeds) > len(envs):
        raise ValueError(f"{len(seeds)} seeds for {len(envs)} environments: one each")
    envs = envs[:len(seeds)]
    n = len(envs)
    T = EPISODE_STEPS
    obs = np.zeros((n, T + 1, OBS_SIZE), np.float32)
    ag = np.zeros((n, T + 1, GOAL_SIZE), np.float32)
    g = np.zeros((n, T, GOAL_SIZE), np.float32)
    actions = np.zeros((n, T, ACTION_SIZE), np.float32)
    current = [env.reset(seed=int(seed))[0] for env, seed in zip(envs, seeds)]
    success = np.zeros(n, np.float32)
    for t in range(T):
        o_batch = np.stack([c["observation"] for c in current])
        g_batch = np.stack([c["desired_goal"] for c in current])
        obs[:, t] = o_batch
        ag[:, t] = np.stack([c["achieved_goal"] for c in current])
        g[:, t] = g_batch
        if policy is None:
            u = rng.uniform(-1.0, 1.0, (n, ACTION_SIZE))
        else:
            u = policy.act_flat(np.concatenate([o_batch, g_batch], axis=1))
            if explore:
                u = exploratory(u, rng, random_eps, noise_eps)
        actions[:, t] = u
        for i, env in enumerate(envs):
            current[i], _, _, _, info = env.step(actions[i, t])
            if t == T - 1:
                success[i] = float(info["is_success"])
    obs[:, T] = np.stack([c["observation"] for c in current])
    ag[:, T] = np.stack([c["achieved_goal"] for c in current])
    distance = np.linalg.norm(ag[:, T] - g[:, T - 1], axis=1)
    return [{"obs": obs[i], "ag": ag[i], "g": g[i], "actions": actions[i],
             "success": float(success[i]), "final_distance": float(distance[i])}
            for i in range(n)]
