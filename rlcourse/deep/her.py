"""DDPG (or TD3) with Hindsight Experience Replay for goal-conditioned tasks such as FetchSlide.

The strong method of unit 11, after Andrychowicz et al. (2017), "Hindsight Experience
Replay", and the hyperparameters of OpenAI baselines' ``her`` (one worker):

* a deterministic actor ``pi(s, g)`` (28 -> 256 -> 256 -> 256 -> 4, tanh) and a critic
  ``Q(s, g, a)`` (32 -> 256 -> 256 -> 256 -> 1), inputs normalised by a running mean and
  standard deviation clipped at 5;
* exploration: with probability 0.3 a uniformly random action, otherwise ``pi + N(0, 0.2)``;
* the replay buffer stores whole episodes; a sampled transition has its goal replaced, with
  probability ``1 - 1 / (1 + k)`` (k = 4: 0.8), by the puck position reached at a random
  *later* step of the same episode (the 'future' strategy), and its reward recomputed by
  the environment's reward function on the whole batch at once;
* critic loss ``(Q(s, g, a) - y)^2`` with ``y = r + gamma * Q'(s', g, pi'(s', g))`` clipped
  to ``[-1 / (1 - gamma), 0]`` (the range of returns of a -1/0 reward); actor loss
  ``-Q(s, g, pi(s, g)) + lambda * |pi(s, g)|^2`` (action L2 penalty lambda = 1);
* target networks by Polyak averaging ``theta' <- polyak theta' + (1 - polyak) theta``
  (polyak = 0.95, the baselines' name and value) once per cycle of 40 updates; in the
  convention of DQN here and of Stable-Baselines3, ``tau`` is the weight of the online
  network, ``tau = 1 - polyak = 0.05``;
* TD3 (Fujimoto et al. 2018) as an option: twin critics and the smaller target, target-policy
  smoothing noise, and a delayed actor update.

Acting uses a numpy copy of the actor (`ActorWeights`), so that episodes can be collected in
a second process while the first one trains (`ProcessCollector`, ``--workers 1``; or in
this process, `InlineCollector`, ``--workers 0``; `make_collector` picks one); see
`rlcourse.train.fetchslide`.
"""

import os
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from rlcourse.deep.nets import mlp
from rlcourse.fetchslide import (ACTION_SIZE, EPISODE_STEPS, GOAL_SIZE, INPUT_SIZE, OBS_SIZE,
                                 Normalizer, flatten_obs, sparse_reward)


@dataclass
class HERConfig:
    """Hyperparameters (baselines' ``her`` defaults for the Fetch tasks, one worker)."""

    hidden: int = 256
    layers: int = 3
    gamma: float = 0.98
    polyak: float = 0.95
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    batch_size: int = 256
    updates_per_cycle: int = 40
    episodes_per_cycle: int = 2
    buffer_episodes: int = 20_000          # 1 million transitions
    replay_k: int = 4
    relabel: str = "future"                # or "futureactual" (Pitis et al. 2019, mrl)
    actual_fraction: float = 0.4           # futureactual: goals borrowed from other episodes
    future_warmup: int = 25_000            # futureactual: plain 'future' until so many steps
    random_eps: float = 0.3
    noise_eps: float = 0.2
    action_l2: float = 1.0
    norm_clip: float = 5.0
    obs_clip: float = 200.0
    td3: bool = False
    n_critics: int = 1                     # TD3 uses 2; more: a REDQ-style ensemble
    layer_norm: bool = False               # layer normalisation in the critics
    target_noise: float = 0.2
    target_noise_clip: float = 0.5
    policy_delay: int = 2

    def to_dict(self):
        return asdict(self)


# --- replay with hindsight --------------------------------------------------------------------

def her_future_indices(t, horizon, rng):
    """For steps `t` (array) of an episode of `horizon` steps, a random later index in
    ``t + 1 .. horizon`` of the achieved-goal array (which has ``horizon + 1`` entries)."""
    t = np.asarray(t)
    return t + 1 + (rng.random(t.shape) * (horizon - t)).astype(np.int64)


def relabel_future(achieved_goals, desired_goals, t, rng, replay_k=4, reward_fn=sparse_reward):
    """HER 'future' relabelling of transitions at steps `t` of ONE stored episode.

    `achieved_goals` has shape (T + 1, 3) (after reset and after each step), `desired_goals`
    (T, 3). Each transition keeps its goal with probability ``1 / (1 + replay_k)``; otherwise
    its goal becomes the achieved goal at a uniformly random later index ``t + 1 .. T``.
    Returns ``(goals, rewards)``, the reward of reaching ``achieved_goals[t + 1]`` for the goal.
    """
    achieved_goals, desired_goals = np.asarray(achieved_goals), np.asarray(desired_goals)
    t = np.asarray(t, dtype=np.int64)
    horizon = len(desired_goals)
    goals = desired_goals[t].copy()
    relabel = rng.random(t.shape) < 1.0 - 1.0 / (1.0 + replay_k)
    future = her_future_indices(t, horizon, rng)
    goals[relabel] = achieved_goals[future[relabel]]
    return goals, reward_fn(achieved_goals[t + 1], goals).astype(np.float32)


RELABEL_STRATEGIES = ("future", "futureactual")


class HERBuffer:
    """Whole episodes in preallocated arrays; `sample` draws relabelled transitions.

    Relabelling (`relabel`): ``"future"`` (Andrychowicz et al. 2017) keeps a transition's
    goal with probability ``1 / (1 + replay_k)`` and otherwise replaces it by the goal
    achieved at a random later step of the same episode. ``"futureactual"`` (Pitis et al.
    2019, "Maximum entropy gain exploration", spitis/mrl) replaces a further
    `actual_fraction` of the goals by the *desired* goals of randomly chosen stored episodes:
    with ``replay_k = 4`` and 0.4, 20% own goals, 40% future achieved goals, 40% borrowed
    desired goals (mrl's ``futureactual_2_2``). In FetchSlide the desired goal is drawn
    independently of the puck's start, so borrowed goals follow the test distribution. Until
    the buffer holds `future_warmup` steps, ``"futureactual"`` relabels as ``"future"``.

    Per episode: ``obs`` (T + 1, 25), ``ag`` (T + 1, 3), ``g`` (T, 3), ``actions`` (T, 4).
    When full, the oldest episode is overwritten.
    """

    def __init__(self, capacity, horizon=EPISODE_STEPS, replay_k=4, reward_fn=sparse_reward,
                 relabel="future", actual_fraction=0.4, future_warmup=25_000):
        if relabel not in RELABEL_STRATEGIES:
            raise ValueError(f"relabel={relabel!r}: choose one of {', '.join(RELABEL_STRATEGIES)}")
        own = 1.0 / (1.0 + replay_k)
        if relabel == "futureactual" and not 0.0 <= actual_fraction <= 1.0 - own:
            raise ValueError(f"actual_fraction={actual_fraction} must lie in [0, {1.0 - own:g}]"
                             f" (replay_k={replay_k} keeps {own:g} of the goals)")
        self.capacity, self.horizon, self.replay_k = int(capacity), int(horizon), int(replay_k)
        self.reward_fn = reward_fn
        self.relabel, self.actual_fraction = relabel, float(actual_fraction)
        self.future_warmup = int(future_warmup)
        T = self.horizon
        self.obs = np.zeros((self.capacity, T + 1, OBS_SIZE), np.float32)
        self.ag = np.zeros((self.capacity, T + 1, GOAL_SIZE), np.float32)
        self.g = np.zeros((self.capacity, T, GOAL_SIZE), np.float32)
        self.actions = np.zeros((self.capacity, T, ACTION_SIZE), np.float32)
        self.size = 0
        self.next = 0

    def __len__(self):
        return self.size

    def store(self, episode):
        """Store one episode: a dict with ``obs``, ``ag``, ``g``, ``actions`` arrays."""
        i = self.next
        self.obs[i], self.ag[i] = episode["obs"], episode["ag"]
        self.g[i], self.actions[i] = episode["g"], episode["actions"]
        self.next = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size, rng):
        """A batch of transitions with 'future' relabelling, all in numpy at once."""
        if self.size == 0:
            raise ValueError("the replay buffer is empty: store an episode first")
        ep = rng.integers(0, self.size, batch_size)
        t = rng.integers(0, self.horizon, batch_size)
        goals = self.g[ep, t].copy()
        u = rng.random(batch_size)
        relabel = u < 1.0 - 1.0 / (1.0 + self.replay_k)
        future = her_future_indices(t, self.horizon, rng)
        if self.relabel == "futureactual" and self.size * self.horizon >= self.future_warmup:
            # the last `actual_fraction` of the relabelled ones: another episode's desired goal
            actual = u < self.actual_fraction
            other_ep = rng.integers(0, self.size, batch_size)
            other_t = rng.integers(0, self.horizon, batch_size)
            goals[relabel & ~actual] = self.ag[ep[relabel & ~actual], future[relabel & ~actual]]
            goals[actual] = self.g[other_ep[actual], other_t[actual]]
        else:
            goals[relabel] = self.ag[ep[relabel], future[relabel]]
        next_ag = self.ag[ep, t + 1]
        return {"obs": self.obs[ep, t], "next_obs": self.obs[ep, t + 1], "g": goals,
                "actions": self.actions[ep, t],
                "rewards": self.reward_fn(next_ag, goals).astype(np.float32)}

    def state_dict(self):
        n = self.size
        return {"capacity": self.capacity, "horizon": self.horizon, "replay_k": self.replay_k,
                "size": n, "next": self.next, "obs": self.obs[:n].copy(),
                "ag": self.ag[:n].copy(), "g": self.g[:n].copy(),
                "actions": self.actions[:n].copy()}

    def load_state_dict(self, state):
        if int(state["horizon"]) != self.horizon or int(state["capacity"]) != self.capacity:
            raise ValueError(f"replay buffer of capacity {state['capacity']} x "
                             f"{state['horizon']} steps does not match {self.capacity} x "
                             f"{self.horizon}")
        n = int(state["size"])
        self.size, self.next = n, int(state["next"])
        self.obs[:n], self.ag[:n] = state["obs"], state["ag"]
        self.g[:n], self.actions[:n] = state["g"], state["actions"]


# --- networks ---------------------------------------------------------------------------------

def make_actor(hidden=256, layers=3):
    """The student report's network: 28 inputs, `layers` hidden layers of `hidden` ReLU units, tanh."""
    return mlp([INPUT_SIZE] + [hidden] * layers + [ACTION_SIZE], output_activation=nn.Tanh)


def make_critic(hidden=256, layers=3):
    """``Q(s, g, a)``: 28 normalised inputs and the 4 actions in, one value out."""
    return mlp([INPUT_SIZE + ACTION_SIZE] + [hidden] * layers + [1])


class ActorWeights:
    """A numpy copy of an actor `mlp` for fast acting on one or a few observations."""

    def __init__(self, actor):
        linears = [m for m in actor if isinstance(m, nn.Linear)]
        self.layers = [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy())
                       for m in linears]

    @classmethod
    def from_layers(cls, layers):
        self = cls.__new__(cls)
        self.layers = layers
        return self

    def __call__(self, x):
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            x = np.maximum(x, 0.0) if i < len(self.layers) - 1 else np.tanh(x)
        return x


def actor_loss(q_values, actions, action_l2=1.0):
    """DDPG's actor loss: ``-mean(Q(s, g, pi(s, g))) + action_l2 * mean(pi(s, g)^2)``.

    `q_values` are the critic's values of the actor's own `actions` (gradients flow through
    them into the actor); the penalty keeps the tanh outputs away from saturation.
    """
    return -q_values.mean() + action_l2 * actions.pow(2).mean()


def critic_targets(rewards, next_q, gamma=0.98, clip_return=None):
    """``y = r + gamma * Q'(s', g, pi'(s', g))``, clipped to ``[-clip_return, 0]``.

    FetchSlide's episodes end by time limit only, so every transition bootstraps. With
    rewards in {-1, 0} every return lies in ``[-1 / (1 - gamma), 0]``; clipping the target to
    that range (the default `clip_return` is ``1 / (1 - gamma)``) stops overestimation early.
    """
    clip_return = 1.0 / (1.0 - gamma) if clip_return is None else clip_return
    return torch.clamp(rewards + gamma * next_q, -clip_return, 0.0)


def ensemble_min(values, rng):
    """The target critics' value of the next state: `values` (n critics, batch, 1).

    One critic: its value (DDPG). Two: their minimum (TD3's clipped double Q). More: the
    minimum over a pair drawn at random for this update (REDQ, Chen et al. 2021), which is
    less pessimistic than the minimum over all of them.
    """
    if len(values) > 2:
        values = values[torch.as_tensor(rng.choice(len(values), 2, replace=False))]
    return values.min(dim=0).values


def critic_loss(q_values, targets):
    """Mean squared TD error ``mean((Q(s, g, a) - y)^2)`` with `targets` held fixed."""
    return (q_values - targets.detach()).pow(2).mean()


def make_critic_ln(hidden=256, layers=3):
    """A critic with layer normalisation after each hidden linear layer (Ba et al. 2016),
    which keeps an ensemble's value estimates stable at many updates per step (DroQ,
    Hiraoka et al. 2022)."""
    modules, size = [], INPUT_SIZE + ACTION_SIZE
    for _ in range(layers):
        modules += [nn.Linear(size, hidden), nn.LayerNorm(hidden), nn.ReLU()]
        size = hidden
    modules.append(nn.Linear(size, 1))
    return nn.Sequential(*modules)


def _critic_name(i):
    return "critic" if i == 0 else f"critic{i + 1}"


class HERAgent:
    """DDPG+HER (or TD3+HER with ``config.td3``): networks, optimizers, normaliser, buffer.

    The verbs of the course's other agents: `learn` (train for some environment steps),
    `predict` (an action for an observation), `save` and `load`. One training cycle is
    `cycle`; `rlcourse train fetchslide` runs the same `cycle` with its collector, clock and
    checkpoints around it.

    ``config.n_critics`` critics (TD3: at least 2): the target is the minimum over all of
    them (TD3) or, for more than two, over a random pair (REDQ, Chen et al. 2021); the actor
    climbs their mean. ``config.layer_norm`` puts layer normalisation into the critics.
    """

    KIND = "rlcourse-her-agent"

    def __init__(self, config=None, seed=0):
        self.config = config or HERConfig()
        c = self.config
        self.seed = int(seed)
        torch.manual_seed(seed)
        n = max(int(c.n_critics), 2 if c.td3 else 1)
        make_q = make_critic_ln if c.layer_norm else make_critic
        self.actor = make_actor(c.hidden, c.layers)
        self.critics = [make_q(c.hidden, c.layers) for _ in range(n)]
        self.actor_target = make_actor(c.hidden, c.layers)
        self.critic_targets = [make_q(c.hidden, c.layers) for _ in range(n)]
        self.actor_target.load_state_dict(self.actor.state_dict())
        for q, q_target in zip(self.critics, self.critic_targets):
            q_target.load_state_dict(q.state_dict())
            q_target.requires_grad_(False)
        self.actor_target.requires_grad_(False)
        # foreach: one fused kernel per step instead of a loop over tensors (faster on CPU).
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=c.actor_lr,
                                                foreach=True)
        self.critic_optimizer = torch.optim.Adam(
            [p for q in self.critics for p in q.parameters()], lr=c.critic_lr, foreach=True)
        self.normalizer = Normalizer(INPUT_SIZE, clip=c.norm_clip)
        self.buffer = HERBuffer(c.buffer_episodes, EPISODE_STEPS, c.replay_k,
                                relabel=c.relabel, actual_fraction=c.actual_fraction,
                                future_warmup=c.future_warmup)
        self.updates = 0
        self.num_timesteps = 0
        self.episodes = 0

    # the first critic (and the second, TD3's twin) under their usual names
    @property
    def critic(self):
        return self.critics[0]

    @property
    def critic_target(self):
        return self.critic_targets[0]

    @property
    def critic2(self):
        return self.critics[1] if len(self.critics) > 1 else None

    @property
    def critic2_target(self):
        return self.critic_targets[1] if len(self.critics) > 1 else None

    def _pairs(self):
        return [(self.actor, self.actor_target)] + list(zip(self.critics, self.critic_targets))

    # inputs
    def preprocess(self, obs, goals):
        """Clip raw inputs at ``obs_clip`` and normalise (clipped at ``norm_clip``)."""
        x = np.concatenate([obs, goals], axis=-1)
        x = np.clip(x, -self.config.obs_clip, self.config.obs_clip)
        return self.normalizer.normalize(x)

    def update_normalizer(self, episodes, rng):
        """Update the normaliser with HER-relabelled transitions of new episodes (baselines)."""
        rows = []
        for episode in episodes:
            t = np.arange(EPISODE_STEPS)
            goals, _ = relabel_future(episode["ag"], episode["g"], t, rng, self.config.replay_k)
            rows.append(np.concatenate([episode["obs"][:-1], goals], axis=-1))
        x = np.clip(np.concatenate(rows), -self.config.obs_clip, self.config.obs_clip)
        self.normalizer.update(x)

    @torch.no_grad()
    def act_flat(self, x):
        """Deterministic actions for flat 28-number inputs (n, 28), with torch (1 thread)."""
        x = np.asarray(x, np.float32)
        x = torch.from_numpy(self.normalizer.normalize(np.clip(x, -self.config.obs_clip,
                                                               self.config.obs_clip)))
        return self.actor(x).numpy()

    def predict(self, obs, deterministic=True, rng=None):
        """The action for one observation dictionary (or a dictionary of batches) and
        ``None`` (the signature of the course's other agents).

        Deterministic: the actor's ``pi(s, g)``. Otherwise the exploration of training:
        with probability ``random_eps`` a uniform action, else ``pi + N(0, noise_eps)``.
        """
        x = flatten_obs(obs)
        single = x.ndim == 1
        actions = self.act_flat(x[None] if single else x)
        if not deterministic:
            rng = np.random.default_rng() if rng is None else rng
            actions = exploratory(actions, rng, self.config.random_eps,
                                  self.config.noise_eps)
        return (actions[0] if single else actions), None

    def policy_weights(self):
        """What a collector needs to act: numpy actor layers and normaliser statistics."""
        return {"layers": ActorWeights(self.actor).layers, "mean": self.normalizer.mean.copy(),
                "std": self.normalizer.std.copy(), "clip": self.normalizer.clip,
                "obs_clip": self.config.obs_clip}

    # learning
    def update(self, rng):
        """One gradient step of the critic(s) and (unless delayed) the actor."""
        c = self.config
        batch = self.buffer.sample(c.batch_size, rng)
        x = torch.from_numpy(self.preprocess(batch["obs"], batch["g"]))
        x2 = torch.from_numpy(self.preprocess(batch["next_obs"], batch["g"]))
        a = torch.from_numpy(batch["actions"])
        r = torch.from_numpy(batch["rewards"]).unsqueeze(1)
        with torch.no_grad():
            a2 = self.actor_target(x2)
            if c.td3:
                noise = (torch.randn_like(a2) * c.target_noise).clamp(-c.target_noise_clip,
                                                                       c.target_noise_clip)
                a2 = (a2 + noise).clamp(-1.0, 1.0)
            xa2 = torch.cat([x2, a2], dim=1)
            next_q = ensemble_min(torch.stack([q(xa2) for q in self.critic_targets]), rng)
            y = critic_targets(r, next_q, c.gamma)
        xa = torch.cat([x, a], dim=1)
        loss_q = sum(critic_loss(q(xa), y) for q in self.critics)
        self.critic_optimizer.zero_grad(set_to_none=True)
        loss_q.backward()
        self.critic_optimizer.step()
        self.updates += 1
        loss_pi = None
        if not c.td3 or self.updates % c.policy_delay == 0:
            pi = self.actor(x)
            xpi = torch.cat([x, pi], dim=1)
            for q in self.critics:
                q.requires_grad_(False)
            q_pi = (self.critic(xpi) if len(self.critics) == 1 or c.td3
                    else torch.stack([q(xpi) for q in self.critics]).mean(0))
            loss_pi = actor_loss(q_pi, pi, c.action_l2)
            self.actor_optimizer.zero_grad(set_to_none=True)
            loss_pi.backward()
            self.actor_optimizer.step()
            for q in self.critics:
                q.requires_grad_(True)
        return loss_q.item(), (None if loss_pi is None else loss_pi.item())

    @torch.no_grad()
    def update_targets(self):
        """Polyak averaging ``theta' <- polyak * theta' + (1 - polyak) * theta``."""
        polyak = self.config.polyak
        for net, target in self._pairs():
            for p, p_target in zip(net.parameters(), target.parameters()):
                p_target.mul_(polyak).add_(p, alpha=1.0 - polyak)

    def cycle(self, episodes, rng):
        """One cycle of DDPG+HER on newly collected `episodes` (lines 5-12 of unit 11's box):
        store them, update the normaliser, `updates_per_cycle` gradient steps on relabelled
        minibatches, then move the target networks. Returns the last ``(critic loss, actor
        loss)`` (the actor's None when TD3 delayed it)."""
        for episode in episodes:
            self.buffer.store(episode)
        self.update_normalizer(episodes, rng)
        losses = (float("nan"), None)
        for _ in range(self.config.updates_per_cycle):
            losses = self.update(rng)
        self.update_targets()
        self.num_timesteps += len(episodes) * EPISODE_STEPS
        self.episodes += len(episodes)
        return losses

    def learn(self, total_timesteps, callback=None, progress_bar=False, envs=None):
        """Train for `total_timesteps` more environment steps in this process; returns self.

        Each cycle collects ``episodes_per_cycle`` exploring episodes with the current actor
        (`collect_episodes`, seeded from the agent's seed and its episode count) and runs
        `cycle` on them. `callback(agent)`, if given, runs after every cycle; returning
        False stops. For long runs with checkpoints use ``rlcourse train fetchslide``.
        """
        if int(total_timesteps) < 1:
            raise ValueError(f"total_timesteps must be a positive integer, got {total_timesteps}")
        from rlcourse.progress import progress

        c = self.config
        envs = envs or _make_collect_envs(c.episodes_per_cycle)
        rng = np.random.default_rng([self.seed, self.episodes])
        end = self.num_timesteps + int(total_timesteps)
        bar = progress(total=int(total_timesteps), desc="DDPG+HER", disable=not progress_bar)
        while self.num_timesteps < end:
            seeds = rng.integers(0, 2**31 - 1, c.episodes_per_cycle)
            episodes = collect_episodes(envs, self.policy_weights(), seeds, rng,
                                        c.random_eps, c.noise_eps)
            self.cycle(episodes, rng)
            bar.update(len(episodes) * EPISODE_STEPS)
            if callback is not None and callback(self) is False:
                break
        bar.close()
        return self

    # saving
    def state_dict(self, with_buffer=True):
        state = {"config": self.config.to_dict(), "actor": self.actor.state_dict(),
                 "actor_target": self.actor_target.state_dict(),
                 "actor_optimizer": self.actor_optimizer.state_dict(),
                 "critic_optimizer": self.critic_optimizer.state_dict(),
                 "normalizer": self.normalizer.state_dict(), "updates": self.updates,
                 "num_timesteps": self.num_timesteps, "episodes": self.episodes}
        for i, (q, q_target) in enumerate(zip(self.critics, self.critic_targets)):
            state[_critic_name(i)] = q.state_dict()
            state[_critic_name(i) + "_target"] = q_target.state_dict()
        if with_buffer:
            state["buffer"] = self.buffer.state_dict()
        return state

    def load_state_dict(self, state):
        self.actor.load_state_dict(state["actor"])
        self.actor_target.load_state_dict(state["actor_target"])
        for i, (q, q_target) in enumerate(zip(self.critics, self.critic_targets)):
            q.load_state_dict(state[_critic_name(i)])
            q_target.load_state_dict(state[_critic_name(i) + "_target"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.normalizer.load_state_dict(state["normalizer"])
        self.updates = int(state["updates"])
        self.num_timesteps = int(state.get("num_timesteps", 0))
        self.episodes = int(state.get("episodes", 0))
        if "buffer" in state:
            self.buffer.load_state_dict(state["buffer"])

    def save(self, path, with_buffer=False):
        """Save the agent (networks, optimizers, normaliser, counters; the replay buffer
        only with `with_buffer`) to a file that `load` reads without running code."""
        from rlcourse.fetchslide import save_file

        return save_file(path, kind=self.KIND, seed=self.seed,
                         agent=self.state_dict(with_buffer=with_buffer))

    @classmethod
    def load(cls, path):
        """An agent from `save`: it can `predict` at once and `learn` on."""
        from rlcourse.errors import UsageError
        from rlcourse.fetchslide import load_file

        state = load_file(path, required=("kind", "agent"))
        if state["kind"] != cls.KIND:
            raise UsageError(f"{path} holds a {state['kind']!r} file, not a saved HERAgent")
        agent = cls(HERConfig(**state["agent"]["config"]), seed=int(state["seed"]))
        agent.load_state_dict(state["agent"])
        return agent


def exploratory(actions, rng, random_eps=0.3, noise_eps=0.2):
    """Exploration of DDPG+HER: Gaussian noise on the actor's actions, clipped to [-1, 1],
    and with probability `random_eps` a uniformly random action instead."""
    u = np.clip(actions + noise_eps * rng.standard_normal(actions.shape), -1.0, 1.0)
    random = rng.random(len(u)) < random_eps
    u[random] = rng.uniform(-1.0, 1.0, (int(random.sum()), actions.shape[-1]))
    return u.astype(np.float32)


# --- acting -----------------------------------------------------------------------------------

class NumpyPolicy:
    """Deterministic action from numpy actor weights and normaliser statistics."""

    def __init__(self, weights):
        self.actor = ActorWeights.from_layers(weights["layers"])
        self.mean, self.std = weights["mean"], weights["std"]
        self.clip, self.obs_clip = weights["clip"], weights["obs_clip"]

    def act_flat(self, x):
        x = np.clip(np.asarray(x, np.float32), -self.obs_clip, self.obs_clip)
        x = np.clip((x - self.mean) / self.std, -self.clip, self.clip)
        return self.actor(x).astype(np.float32)

    def __call__(self, obs):
        return self.act_flat(flatten_obs(obs))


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
    current = []
    for i, env in enumerate(envs):
        o, _ = env.reset(seed=int(seeds[i]))
        current.append(o)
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


# --- collecting in a second process -----------------------------------------------------------

def _make_collect_envs(n):
    from rlcourse.fetchslide import make_env

    # The unwrapped environment: the wrappers' per-step checks cost time, and episodes are
    # cut at exactly 50 steps here anyway (FetchSlide never terminates early).
    return [make_env().unwrapped for _ in range(n)]


class InlineCollector:
    """Collects episodes in this process when `result` is called (``--workers 0``)."""

    def __init__(self, n_envs):
        self.envs = _make_collect_envs(n_envs)
        self.request = None

    def submit(self, weights, seeds, rng_seed, random_eps, noise_eps):
        self.request = (weights, seeds, rng_seed, random_eps, noise_eps)

    def result(self):
        weights, seeds, rng_seed, random_eps, noise_eps = self.request
        rng = np.random.default_rng(rng_seed)
        return collect_episodes(self.envs, weights, seeds, rng, random_eps, noise_eps)

    def close(self):
        for env in self.envs:
            env.close()


_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _collector_main(connection, n_envs):
    import signal

    # Ctrl-C reaches the whole process group: the training process saves and stops the
    # collector itself, so the collector ignores it (no second traceback).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    envs = _make_collect_envs(n_envs)
    connection.send("ready")
    while True:
        message = connection.recv()
        if message is None:
            break
        weights, seeds, rng_seed, random_eps, noise_eps = message
        rng = np.random.default_rng(rng_seed)
        connection.send(collect_episodes(envs, weights, seeds, rng, random_eps, noise_eps))
    connection.close()


class ProcessCollector:
    """Collects episodes in a second process, while this one trains (``--workers 1``).

    `submit` sends the current actor weights and returns at once; `result` waits for the
    episodes. The data is therefore one cycle (40 updates) behind the newest actor, which an
    off-policy method does not mind; in exchange collection and training run on two cores.
    """

    def __init__(self, n_envs):
        import multiprocessing

        context = multiprocessing.get_context("spawn")
        self.connection, child = context.Pipe()
        self.process = context.Process(target=_collector_main, args=(child, n_envs),
                                       daemon=True)
        # One BLAS thread in the worker, set before it imports numpy: OpenBLAS's idle
        # threads spin, and on two cores they took the CPU from the training process (its
        # updates ran four times slower, measured).
        saved = {name: os.environ.get(name) for name in _THREAD_VARIABLES}
        os.environ.update({name: "1" for name in _THREAD_VARIABLES})
        try:
            self.process.start()
        finally:
            for name, value in saved.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value
        child.close()
        # Wait until the worker has imported everything and built its environments, so
        # that start-up time is not counted as training time and a broken worker fails here.
        try:
            ready = self.connection.recv()
        except EOFError:
            ready = None
        if ready != "ready":
            self.process.join(timeout=5)
            raise RuntimeError("the episode-collecting process did not start (exit code "
                               f"{self.process.exitcode}); run with --workers 0 to collect "
                               "in this process")

    def submit(self, weights, seeds, rng_seed, random_eps, noise_eps):
        self.connection.send((weights, seeds, rng_seed, random_eps, noise_eps))

    def result(self):
        return self.connection.recv()

    def close(self):
        try:
            self.connection.send(None)
        except (BrokenPipeError, OSError):
            pass
        self.process.join(timeout=10)
        if self.process.is_alive():
            self.process.terminate()


def make_collector(workers, n_envs):
    """`ProcessCollector` for ``workers=1``, `InlineCollector` for 0."""
    return ProcessCollector(n_envs) if workers else InlineCollector(n_envs)
