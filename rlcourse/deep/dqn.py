"""Deep Q-networks (Mnih et al. 2015, "Human-level control through deep reinforcement learning").

DQN is Q-learning (S&B 2nd ed., section 6.5) with a neural network for Q, trained by the
semi-gradient of the squared TD error with the target held constant (S&B sections 9.3 and
11.1: no gradient flows through y), and two fixes that make it stable:

- an experience **replay buffer**: updates use random mini-batches of past transitions, not
  the latest, strongly correlated one;
- a **target network** Q_bar, a lagged copy of Q, in the bootstrap target

      y = r + gamma * (1 - terminated) * max_a' Q_bar(s', a')

  (Double DQN, van Hasselt et al. 2016, picks a' with Q and evaluates it with Q_bar).

The loss is the Huber loss between Q(s, a) and y, the gradient is clipped by its norm, and
exploration is epsilon-greedy with epsilon decayed linearly per *environment step*.
A time limit's truncation is not a terminal state: the target still bootstraps from s'.

The interface is Stable-Baselines3's: ``DQN(env, ...)`` with an environment or a registered
id, ``.learn(total_timesteps)``, ``.predict(obs, deterministic=False)`` returning
``(action, None)`` (epsilon-greedy unless ``deterministic=True``), ``.save(path)`` and
``DQN.load(path)``. Every hyperparameter is an explicit keyword argument with a default
(CleanRL style); with the defaults the greedy policy first reaches a mean of 475 on CartPole-v1
within 50,000 steps: at 22,000, 34,000, 42,000, 12,000 and 40,000 steps for seeds 0-4
(unit 09's curves, ``rlcourse.data.load("cartpole", "curves.csv")``, rows dqn/full), though,
as is usual for DQN on CartPole, it can fall back later.
"""

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces

from rlcourse import validate
from rlcourse.deep.common import encode, feature_size, is_single, make_env, rebuild
from rlcourse.deep.nets import load_checkpoint, mlp, save_checkpoint, seed_everything
from rlcourse.policies import epsilon_greedy, linear_schedule
from rlcourse.progress import progress


# --- replay buffer -----------------------------------------------------------------------------

class ReplayBuffer:
    """A ring buffer of transitions (s, a, r, s', terminated), sampled uniformly.

    Storage is one preallocated numpy array per field, so `sample` is a single fancy-index
    per field (no Python loop over the batch). Only `terminated` is stored as "done": a
    truncated transition keeps bootstrapping from s'.
    """

    def __init__(self, capacity: int, obs_size: int, rng=None):
        if capacity < 1:
            raise ValueError(f"capacity must be at least 1, got {capacity}")
        self.capacity = int(capacity)
        self.obs = np.zeros((capacity, obs_size), dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_size), dtype=np.float32)
        self.actions = np.zeros(capacity, dtype=np.int64)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        self.position = 0          # where the next transition goes
        self.size = 0              # how many are stored
        self.rng = rng if rng is not None else np.random.default_rng()

    def __len__(self):
        return self.size

    def add(self, obs, action, reward, next_obs, terminated):
        """Store one transition (`obs`, `next_obs` already encoded as float vectors)."""
        i = self.position
        self.obs[i] = obs
        self.actions[i] = action
        self.rewards[i] = reward
        self.next_obs[i] = next_obs
        self.terminated[i] = float(terminated)
        self.position = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int) -> dict:
        """`batch_size` transitions drawn uniformly with replacement, as numpy arrays."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer: add transitions first")
        index = self.rng.integers(0, self.size, size=batch_size)
        return {"obs": self.obs[index], "actions": self.actions[index],
                "rewards": self.rewards[index], "next_obs": self.next_obs[index],
                "terminated": self.terminated[index]}


# --- the update ----------------------------------------------------------------------------------

def dqn_targets(rewards, next_q_target, terminated, gamma, next_q_online=None):
    """The bootstrap targets y = r + gamma * (1 - terminated) * Q_bar(s', a*).

    `next_q_target` holds Q_bar(s', .) for the batch (batch x actions). With
    `next_q_online` (Q(s', .)) given, a* = argmax_a Q(s', a) (Double DQN); otherwise
    a* = argmax_a Q_bar(s', a) (the max of the target network, as in Mnih et al. 2015).
    A terminal s' has no future, so its target is just r.
    """
    if next_q_online is None:
        next_value = next_q_target.max(dim=1).values
    else:
        best = next_q_online.argmax(dim=1, keepdim=True)
        next_value = next_q_target.gather(1, best).squeeze(1)
    return rewards + gamma * (1.0 - terminated) * next_value


#: How each of DQN's numeric hyperparameters is checked (before any work is done).
_CHECKS = dict(learning_rate=validate.positive, gamma=validate.discount, tau=validate.step_size,
               buffer_size=validate.positive_int, learning_starts=validate.nonnegative_int,
               batch_size=validate.positive_int, train_freq=validate.positive_int,
               gradient_steps=validate.positive_int,
               target_update_interval=validate.positive_int,
               exploration_fraction=validate.probability,
               exploration_initial_eps=validate.probability,
               exploration_final_eps=validate.probability, max_grad_norm=validate.positive,
               seed=validate.seed)


def _check_hyperparameters(**values):
    for name, value in values.items():
        _CHECKS[name](name, value)


class DQN:
    """Deep Q-network agent for a discrete action space (Mnih et al. 2015).

    Algorithm (per environment step t):
      1. a = random with probability epsilon(t), else argmax_a Q(s, a)
         (`rlcourse.policies.epsilon_greedy` with ``ties="first"``, as Mnih et al. and SB3:
         the first of tied maxima, no draw: an exact tie does happen in a 50,000-step CartPole
         run, and a random tie-break would change the rest of that run);
         epsilon(t) is a `rlcourse.policies.linear_schedule` of the step
      2. step the environment, store (s, a, r, s', terminated) in the replay buffer
      3. every `train_freq` steps after `learning_starts`: `gradient_steps` times, sample a
         batch, regress Q(s, a) on y = r + gamma (1 - terminated) max_a' Q_bar(s', a')
         with the Huber loss, clip the gradient norm to `max_grad_norm`, one Adam step
      4. every `target_update_interval` steps: Q_bar <- tau Q + (1 - tau) Q_bar
         (tau = 1 is the hard copy of the paper; tau < 1 a Polyak average)

    Ablations: ``buffer_size=1, batch_size=1`` trains on the latest transition only (no
    replay); ``target_update_interval=1, tau=1.0`` bootstraps from Q itself (no target).

    Logs for diagnosis: every 100 training phases, ``losses`` gets the mean loss,
    ``q_means`` the mean Q(s, a) of the replayed batches, and ``loss_steps`` the environment
    step. With rewards in [0, 1] and discount gamma no return exceeds 1 / (1 - gamma), so
    Q-values far above it mean the bootstrapped values diverge.

    Hyperparameters (all explicit, with defaults tuned for CartPole-v1 on a CPU):
      learning_rate (Adam), buffer_size, learning_starts (random-free warm-up steps before
      the first update), batch_size, gamma, train_freq and gradient_steps (updates per
      environment step = gradient_steps / train_freq = 0.5 by default), target_update_interval
      (environment steps) and tau, exploration_fraction (of this call's steps over which
      epsilon falls) with exploration_initial_eps and exploration_final_eps, max_grad_norm,
      hidden_sizes (of the MLP), double_q (Double DQN targets, on by default), loss
      ("huber" or "mse"), seed. The learning rate, exploration and target settings follow
      RL-Zoo's tuned DQN for CartPole-v1; the network is 64 x 64 instead of 256 x 256 and
      updates come every 4 steps (Mnih et al.'s update frequency) instead of in bursts.
    """

    def __init__(self, env, *, learning_rate: float = 2.3e-3, buffer_size: int = 50_000,
                 learning_starts: int = 1_000, batch_size: int = 64, gamma: float = 0.99,
                 train_freq: int = 4, gradient_steps: int = 2,
                 target_update_interval: int = 250, tau: float = 1.0,
                 exploration_fraction: float = 0.16, exploration_initial_eps: float = 1.0,
                 exploration_final_eps: float = 0.04, max_grad_norm: float = 10.0,
                 hidden_sizes=(64, 64), double_q: bool = True, loss: str = "huber",
                 seed: int = 0, verbose: int = 0):
        _check_hyperparameters(learning_rate=learning_rate, gamma=gamma, tau=tau,
                               buffer_size=buffer_size, learning_starts=learning_starts,
                               batch_size=batch_size, train_freq=train_freq,
                               gradient_steps=gradient_steps,
                               target_update_interval=target_update_interval,
                               exploration_fraction=exploration_fraction,
                               exploration_initial_eps=exploration_initial_eps,
                               exploration_final_eps=exploration_final_eps,
                               max_grad_norm=max_grad_norm, seed=seed)
        env = make_env(env)
        if not isinstance(env.action_space, spaces.Discrete):
            raise TypeError(f"DQN needs a Discrete action space, got {env.action_space}; "
                            "for continuous actions use an actor-critic method")
        if loss not in ("huber", "mse"):
            raise ValueError(f"loss must be 'huber' or 'mse', got {loss!r}")
        self.env = env
        self.observation_space = env.observation_space
        self.action_space = env.action_space
        self.hyperparameters = dict(
            learning_rate=learning_rate, buffer_size=buffer_size,
            learning_starts=learning_starts, batch_size=batch_size, gamma=gamma,
            train_freq=train_freq, gradient_steps=gradient_steps,
            target_update_interval=target_update_interval, tau=tau,
            exploration_fraction=exploration_fraction,
            exploration_initial_eps=exploration_initial_eps,
            exploration_final_eps=exploration_final_eps, max_grad_norm=max_grad_norm,
            hidden_sizes=tuple(hidden_sizes), double_q=double_q, loss=loss, seed=seed)
        for key, value in self.hyperparameters.items():
            setattr(self, key, value)
        self.verbose = verbose
        self.rng = seed_everything(seed)
        self.obs_size = feature_size(self.observation_space)
        sizes = [self.obs_size, *hidden_sizes, int(self.action_space.n)]
        self.q_net = mlp(sizes)
        self.q_target = mlp(sizes)
        self.q_target.load_state_dict(self.q_net.state_dict())
        self.q_target.requires_grad_(False)
        # foreach: one fused update for all parameter tensors instead of a loop over them
        self.optimizer = torch.optim.Adam(self.q_net.parameters(), lr=learning_rate,
                                          foreach=True)
        self.replay = ReplayBuffer(buffer_size, self.obs_size, rng=self.rng)
        self.num_timesteps = 0       # environment steps taken in all calls to learn
        self.num_updates = 0         # gradient steps taken
        self.episode_returns = []    # return of every finished training episode
        self.episode_ends = []       # num_timesteps at which each of them ended
        self.losses = []             # mean loss of every 100 training phases, for plotting
        self.q_means = []            # mean Q(s, a) of the same replayed batches
        self.loss_steps = []         # num_timesteps when each of these entries was recorded
        self.exploration_rate = exploration_initial_eps
        self._obs = None             # the current observation between calls to learn

    # -- acting -------------------------------------------------------------------------

    def q_values(self, obs) -> np.ndarray:
        """Q(obs, .) as a numpy array (batch x actions) for one or several observations."""
        with torch.no_grad():
            return self.q_net(torch.from_numpy(encode(self.observation_space, obs))).numpy()

    def predict(self, obs, deterministic: bool = False):
        """The action for `obs` (or actions for a batch) and ``None`` (SB3's signature).

        Deterministic: argmax_a Q(obs, a). Otherwise (the default, as in SB3)
        epsilon-greedy with the current exploration rate (ties to the first maximum).
        """
        single = is_single(self.observation_space, obs)
        q = self.q_values(obs)
        if deterministic:          # draws nothing: evaluations leave training's generator alone
            actions = q.argmax(axis=1)
        else:
            actions = epsilon_greedy(q, self.exploration_rate, self.rng, ties="first")
        return (int(actions[0]) if single else actions), None

    # -- learning -----------------------------------------------------------------------

    def _train(self):
        """`gradient_steps` updates of Q on replayed mini-batches (step 3 of the class
        docstring), in CleanRL's shape: the targets from Q_bar (and Q for Double DQN) at s'
        without gradients, the Huber loss between Q(s, a) and them, ``loss.backward()``,
        the gradient's norm clipped, one Adam step.

        Returns the mean loss and the mean Q(s, a) of the batches before their updates
        (what the network predicts for the replayed pairs: the diagnosis of diverging
        values in unit 09 watches it).
        """
        total, q_total = 0.0, 0.0
        for _ in range(self.gradient_steps):
            batch = self.replay.sample(self.batch_size)
            obs = torch.from_numpy(batch["obs"])
            next_obs = torch.from_numpy(batch["next_obs"])
            actions = torch.from_numpy(batch["actions"]).unsqueeze(1)
            rewards = torch.from_numpy(batch["rewards"])
            terminated = torch.from_numpy(batch["terminated"])
            with torch.no_grad():
                next_q_target = self.q_target(next_obs)
                next_online = self.q_net(next_obs) if self.double_q else None
                targets = dqn_targets(rewards, next_q_target, terminated, self.gamma,
                                      next_online)
            q = self.q_net(obs).gather(1, actions).squeeze(1)            # Q(s, a)
            if self.loss == "huber":
                loss = F.smooth_l1_loss(q, targets)
            else:
                loss = F.mse_loss(q, targets)
            self.optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self.q_net.parameters(), self.max_grad_norm,
                                           foreach=True)
            self.optimizer.step()
            self.num_updates += 1
            total += loss.item()
            q_total += q.mean().item()
        return total / self.gradient_steps, q_total / self.gradient_steps

    def _update_target(self):
        if self.tau >= 1.0:
            self.q_target.load_state_dict(self.q_net.state_dict())
        else:
            with torch.no_grad():
                for target, online in zip(self.q_target.parameters(), self.q_net.parameters()):
                    target.lerp_(online, self.tau)

    def learn(self, total_timesteps: int, callback=None, progress_bar: bool = True,
              reset_num_timesteps: bool = False):
        """Train for `total_timesteps` environment steps; returns self.

        `callback(model)`, if given, is called after every environment step; returning
        False stops training. Epsilon decays linearly from `exploration_initial_eps` to
        `exploration_final_eps` over the first `exploration_fraction` of the
        `total_timesteps` of this call, once per environment step. Calling learn again
        continues from the same environment state, buffer and optimizer.
        """
        if int(total_timesteps) < 1:
            raise ValueError(f"total_timesteps must be a positive integer, got {total_timesteps}")
        env = self.env
        if reset_num_timesteps:
            self.num_timesteps = 0
        if self._obs is None:
            self._obs, _ = env.reset(seed=self.seed)
            env.action_space.seed(self.seed)
            self._episode_return = 0.0
        start = self.num_timesteps
        epsilon = linear_schedule(self.exploration_initial_eps, self.exploration_final_eps,
                                  int(self.exploration_fraction * total_timesteps))
        obs_features = encode(self.observation_space, self._obs)[0]
        losses, q_means = [], []
        bar = {} if progress_bar else {"disable": True}
        for _ in progress(range(int(total_timesteps)), desc="DQN", **bar):
            step = self.num_timesteps - start
            self.exploration_rate = epsilon(step)
            with torch.no_grad():
                q = self.q_net(torch.from_numpy(obs_features[None]))[0].numpy()
            action = epsilon_greedy(q, self.exploration_rate, self.rng, ties="first")
            next_obs, reward, terminated, truncated, _ = env.step(action)
            next_features = encode(self.observation_space, next_obs)[0]
            # Only a real terminal state stops the bootstrap; a timeout does not.
            self.replay.add(obs_features, action, reward, next_features, terminated)
            self._episode_return += float(reward)
            self.num_timesteps += 1
            if terminated or truncated:
                self.episode_returns.append(self._episode_return)
                self.episode_ends.append(self.num_timesteps)
                self._episode_return = 0.0
                next_obs, _ = env.reset()
                next_features = encode(self.observation_space, next_obs)[0]
            self._obs, obs_features = next_obs, next_features
            if self.num_timesteps > self.learning_starts and len(self.replay) >= self.batch_size:
                if self.num_timesteps % self.train_freq == 0:
                    loss, q_mean = self._train()
                    losses.append(loss)
                    q_means.append(q_mean)
                if self.num_timesteps % self.target_update_interval == 0:
                    self._update_target()
            if len(losses) >= 100:
                self._log_losses(losses, q_means)
                losses, q_means = [], []
            if callback is not None and callback(self) is False:
                break
        if losses:
            self._log_losses(losses, q_means)
        return self

    def _log_losses(self, losses, q_means):
        self.losses.append(float(np.mean(losses)))
        self.q_means.append(float(np.mean(q_means)))
        self.loss_steps.append(self.num_timesteps)

    # -- saving ---------------------------------------------------------------------------

    def save(self, path):
        """Save networks, optimizer state, counters and hyperparameters (not the buffer)."""
        return save_checkpoint(
            path, kind="dqn", hyperparameters=self.hyperparameters,
            observation_space=self.observation_space, action_space=self.action_space,
            q_net=self.q_net.state_dict(), q_target=self.q_target.state_dict(),
            optimizer=self.optimizer.state_dict(), num_timesteps=self.num_timesteps,
            num_updates=self.num_updates, episode_returns=self.episode_returns,
            episode_ends=self.episode_ends)

    @classmethod
    def load(cls, path, env=None):
        """A DQN from `save`. Without `env` it can `predict`; give one to `learn` more."""
        state = load_checkpoint(path, required=("kind", "q_net", "optimizer"))
        if state["kind"] != "dqn":
            raise ValueError(f"{path} holds a {state['kind']!r} checkpoint, not a DQN one")
        model = rebuild(cls, state, path, env)
        model.q_net.load_state_dict(state["q_net"])
        model.q_target.load_state_dict(state["q_target"])
        model.optimizer.load_state_dict(state["optimizer"])
        model.num_timesteps = state["num_timesteps"]
        model.num_updates = state["num_updates"]
        model.episode_returns = list(state["episode_returns"])
        model.episode_ends = list(state["episode_ends"])
        model.exploration_rate = model.exploration_final_eps
        return model
