"""DDPG with Hindsight Experience Replay for goal-conditioned tasks such as FetchSlide.

The strong method of unit 11: DDPG (Lillicrap et al. 2016, "Continuous control with deep
reinforcement learning") on the replay of `rlcourse.deep.her` (Andrychowicz et al. 2017,
"Hindsight Experience Replay"), with the hyperparameters of OpenAI baselines' ``her`` (one
worker):

* a deterministic actor ``pi(s, g)`` (28 -> 256 -> 256 -> 256 -> 4, tanh) and a critic
  ``Q(s, g, a)`` (32 -> 256 -> 256 -> 256 -> 1), inputs normalised by a running mean and
  standard deviation clipped at 5;
* exploration (`rlcourse.deep.rollouts.exploratory`): with probability 0.3 a uniformly random
  action, otherwise ``pi + N(0, 0.2)``;
* minibatches of HER-relabelled transitions (`rlcourse.deep.her.HERBuffer`);
* critic loss ``(Q(s, g, a) - y)^2`` with ``y = r + gamma * Q'(s', g, pi'(s', g))`` clipped
  to ``[-1 / (1 - gamma), 0]`` (the range of returns of a -1/0 reward); actor loss
  ``-Q(s, g, pi(s, g)) + lambda * |pi(s, g)|^2`` (action L2 penalty lambda = 1);
* target networks by Polyak averaging ``theta' <- polyak theta' + (1 - polyak) theta``
  (polyak = 0.95, the baselines' name and value) once per cycle of 40 updates; in the
  convention of DQN here and of Stable-Baselines3, ``tau`` is the weight of the online
  network, ``tau = 1 - polyak = 0.05``;
* optionally a delayed actor update, every `actor_delay` critic updates (TD3's delayed
  policy update, Fujimoto et al. 2018; 1, the default, is DDPG's every update).

`HERConfig` is the one list of the hyperparameters: each field carries its help text, and
the options of ``rlcourse train fetchslide`` are made from it (as CleanRL's ``Args``
dataclass makes its command line).
"""

from dataclasses import asdict, dataclass, field, fields

import numpy as np
import torch
from torch import nn

from rlcourse.deep.her import RELABEL_STRATEGIES, HERBuffer, relabel_future
from rlcourse.deep.nets import mlp
from rlcourse.deep.rollouts import (ActorWeights, collect_episodes, exploratory,
                                    make_collect_envs)
from rlcourse.fetchslide import ACTION_SIZE, EPISODE_STEPS, INPUT_SIZE, Normalizer, flatten_obs


def option(default, help, check=None, choices=None, metavar=None):
    """A `HERConfig` field: its default, the help text of its command-line option, the check
    of its value (``"positive"``, ``"non-negative"``, ``"fraction"``: in [0, 1]), its choices
    and the name of its value in the help (default N for a whole number, X for a real)."""
    return field(default=default, metadata={"help": help, "check": check, "choices": choices,
                                            "metavar": metavar})


@dataclass
class HERConfig:
    """Hyperparameters of DDPG+HER (baselines' ``her`` defaults for the Fetch tasks, one
    worker), each with the help text of its option of ``rlcourse train fetchslide``."""

    hidden: int = option(256, "units in each hidden layer of the actor and the critic",
                         "positive")
    layers: int = option(3, "hidden layers of the actor and the critic", "positive")
    batch_size: int = option(256, "transitions per gradient update", "positive")
    updates_per_cycle: int = option(40, "gradient updates per cycle", "positive")
    episodes_per_cycle: int = option(2, "exploring episodes collected per cycle", "positive")
    actor_delay: int = option(1, "update the actor every K critic updates (1: every update, "
                              "DDPG; TD3 delays it to 2)", "positive", metavar="K")
    buffer_episodes: int = option(20_000, "replay buffer capacity in episodes (20000: one "
                                  "million transitions)", "positive")
    gamma: float = option(0.98, "discount factor", "fraction")
    polyak: float = option(0.95, "target networks move as theta' <- polyak theta' + "
                           "(1 - polyak) theta, once per cycle", "fraction")
    actor_lr: float = option(1e-3, "Adam step size of the actor", "positive")
    critic_lr: float = option(1e-3, "Adam step size of the critic", "positive")
    replay_k: int = option(4, "HER: relabel 1 - 1 / (1 + K) of the replayed goals (4: four "
                           "in five)", "non-negative", metavar="K")
    relabel: str = option("future", "HER's goal relabelling: future (Andrychowicz et al. "
                          "2017) or futureactual (also the desired goals of other stored "
                          "episodes, Pitis et al. 2019)", choices=RELABEL_STRATEGIES)
    actual_fraction: float = option(0.4, "futureactual: the fraction of goals borrowed from "
                                    "other episodes", "fraction")
    future_warmup: int = option(25_000, "futureactual: relabel as future until the buffer "
                                "holds so many steps", "non-negative")
    random_eps: float = option(0.3, "exploration: probability of a uniformly random action",
                               "fraction")
    noise_eps: float = option(0.2, "exploration: standard deviation of the Gaussian noise "
                              "on the actor's actions", "non-negative")
    action_l2: float = option(1.0, "weight of the actor's action penalty mean(pi^2)",
                              "non-negative")
    norm_clip: float = option(5.0, "normalised inputs are clipped to [-C, C]", "positive",
                              metavar="C")
    obs_clip: float = option(200.0, "raw inputs are clipped to [-C, C] before normalising",
                             "positive", metavar="C")

    def to_dict(self):
        return asdict(self)

    @classmethod
    def from_dict(cls, config, what="this file"):
        """The config saved in an agent, checkpoint or record (`to_dict`).

        Files of earlier versions also name TD3 (``td3``, ``target_noise``,
        ``target_noise_clip``, ``policy_delay``), a critic ensemble (``n_critics``) and
        layer normalisation (``layer_norm``): options no recorded run used, since removed.
        Left at their defaults they changed nothing and are dropped; a file trained with one
        of them is refused (`UsageError`), as its networks are not this agent's.
        """
        from rlcourse.errors import UsageError

        config = dict(config)
        used = [f"{k}={config[k]!r}" for k in ("td3", "n_critics", "layer_norm")
                if k in config and config[k] != REMOVED_OPTIONS[k]]
        if used:
            raise UsageError(f"{what} was trained with {', '.join(used)}: TD3, the critic "
                             "ensemble and layer normalisation were removed from rlcourse "
                             "(no recorded run used them); load it with the rlcourse it was "
                             "trained with")
        for name in REMOVED_OPTIONS:
            config.pop(name, None)
        unknown = sorted(set(config) - {f.name for f in fields(cls)})
        if unknown:
            raise UsageError(f"{what} was written by another version of rlcourse (unknown "
                             f"hyperparameters: {', '.join(unknown)})")
        return cls(**config)


# Options of earlier versions and the values that left them off (`HERConfig.from_dict`).
REMOVED_OPTIONS = {"td3": False, "n_critics": 1, "layer_norm": False, "target_noise": 0.2,
                   "target_noise_clip": 0.5, "policy_delay": 2}


# --- networks and losses ----------------------------------------------------------------------

def make_actor(hidden=256, layers=3):
    """The deterministic actor ``pi(s, g)``: 28 inputs, `layers` hidden layers of `hidden` ReLU
    units, a tanh output (4 actions in [-1, 1])."""
    return mlp([INPUT_SIZE] + [hidden] * layers + [ACTION_SIZE], output_activation=nn.Tanh)


def make_critic(hidden=256, layers=3):
    """``Q(s, g, a)``: 28 normalised inputs and the 4 actions in, one value out."""
    return mlp([INPUT_SIZE + ACTION_SIZE] + [hidden] * layers + [1])


def actor_loss(q_values, actions, action_l2=1.0):
    """DDPG's actor loss: ``-mean(Q(s, g, pi(s, g))) + action_l2 * mean(pi(s, g)^2)``.

    `q_values` are the critic's values of the actor's own `actions` (gradients flow through
    them into the actor): autograd then gives the deterministic policy gradient (Silver et
    al. 2014) ``grad_theta pi(s, g) . grad_a Q(s, g, a)`` at ``a = pi(s, g)``, averaged over
    replayed states. The penalty keeps the tanh outputs away from saturation.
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


def critic_loss(q_values, targets):
    """Mean squared TD error ``mean((Q(s, g, a) - y)^2)`` with `targets` held fixed."""
    return (q_values - targets.detach()).pow(2).mean()


# --- the agent --------------------------------------------------------------------------------

class HERAgent:
    """DDPG+HER: networks, optimizers, normaliser, replay buffer.

    The verbs of the course's other agents: `learn` (train for some environment steps),
    `predict` (an action for an observation), `save` and `load`. One training cycle is
    `cycle`; `rlcourse train fetchslide` runs the same `cycle` with its collector, clock and
    checkpoints around it.
    """

    KIND = "rlcourse-her-agent"

    def __init__(self, config=None, seed=0):
        self.config = config or HERConfig()
        c = self.config
        self.seed = int(seed)
        torch.manual_seed(seed)
        self.actor = make_actor(c.hidden, c.layers)
        self.critic = make_critic(c.hidden, c.layers)
        self.actor_target = make_actor(c.hidden, c.layers)
        self.critic_target = make_critic(c.hidden, c.layers)
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.actor_target.requires_grad_(False)
        self.critic_target.requires_grad_(False)
        # foreach: one fused kernel per step instead of a loop over tensors (faster on CPU).
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=c.actor_lr,
                                                foreach=True)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=c.critic_lr,
                                                 foreach=True)
        self.normalizer = Normalizer(INPUT_SIZE, clip=c.norm_clip)
        self.buffer = HERBuffer(c.buffer_episodes, EPISODE_STEPS, c.replay_k,
                                relabel=c.relabel, actual_fraction=c.actual_fraction,
                                future_warmup=c.future_warmup)
        self.updates = 0
        self.num_timesteps = 0
        self.episodes = 0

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
        """What a collector needs to act (`rlcourse.deep.rollouts.NumpyPolicy`): numpy actor
        layers and normaliser statistics."""
        return {"layers": ActorWeights.of(self.actor).layers,
                "mean": self.normalizer.mean.copy(), "std": self.normalizer.std.copy(),
                "clip": self.normalizer.clip, "obs_clip": self.config.obs_clip}

    # learning
    def update(self, rng):
        """One gradient step of the critic and, every ``actor_delay``-th update, of the
        actor. Returns ``(critic loss, actor loss)``, the actor's None when it waited."""
        c = self.config
        batch = self.buffer.sample(c.batch_size, rng)
        x = torch.from_numpy(self.preprocess(batch["obs"], batch["g"]))
        x2 = torch.from_numpy(self.preprocess(batch["next_obs"], batch["g"]))
        a = torch.from_numpy(batch["actions"])
        r = torch.from_numpy(batch["rewards"]).unsqueeze(1)
        with torch.no_grad():
            next_q = self.critic_target(torch.cat([x2, self.actor_target(x2)], dim=1))
            y = critic_targets(r, next_q, c.gamma)
        loss_q = critic_loss(self.critic(torch.cat([x, a], dim=1)), y)
        self.critic_optimizer.zero_grad(set_to_none=True)
        loss_q.backward()
        self.critic_optimizer.step()
        self.updates += 1
        if self.updates % c.actor_delay != 0:
            return loss_q.item(), None
        pi = self.actor(x)
        self.critic.requires_grad_(False)       # the actor's step leaves the critic as it is
        loss_pi = actor_loss(self.critic(torch.cat([x, pi], dim=1)), pi, c.action_l2)
        self.actor_optimizer.zero_grad(set_to_none=True)
        loss_pi.backward()
        self.actor_optimizer.step()
        self.critic.requires_grad_(True)
        return loss_q.item(), loss_pi.item()

    @torch.no_grad()
    def update_targets(self):
        """Polyak averaging ``theta' <- polyak * theta' + (1 - polyak) * theta``."""
        polyak = self.config.polyak
        for net, target in ((self.actor, self.actor_target), (self.critic, self.critic_target)):
            for p, p_target in zip(net.parameters(), target.parameters()):
                p_target.mul_(polyak).add_(p, alpha=1.0 - polyak)

    def cycle(self, episodes, rng):
        """One cycle of DDPG+HER on newly collected `episodes` (the loop of unit 11's box):
        store them, update the normaliser, `updates_per_cycle` gradient steps on relabelled
        minibatches, then move the target networks. Returns the last ``(critic loss, actor
        loss)`` (the actor's None when its last update waited, ``actor_delay``)."""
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
        envs = envs or make_collect_envs(c.episodes_per_cycle)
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
                 "num_timesteps": self.num_timesteps, "episodes": self.episodes,
                 "critic": self.critic.state_dict(),
                 "critic_target": self.critic_target.state_dict()}
        if with_buffer:
            state["buffer"] = self.buffer.state_dict()
        return state

    def load_state_dict(self, state):
        self.actor.load_state_dict(state["actor"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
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
        agent = cls(HERConfig.from_dict(state["agent"]["config"], what=str(path)),
                    seed=int(state["seed"]))
        agent.load_state_dict(state["agent"])
        return agent
