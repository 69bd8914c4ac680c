"""Actor-critic methods: a policy (the actor) improved with a learned value (the critic).

Two algorithms, from the textbook to the standard baseline:

- `OneStepActorCritic`: S&B 2nd ed., section 13.5, "One-step Actor-Critic (episodic)",
  box for box. After every step the TD error

      delta = R + gamma * v(S', w) - v(S, w)          (v(terminal) = 0)

  moves the critic, w <- w + alpha_w delta grad v(S, w), and the actor,
  theta <- theta + alpha_theta I delta grad ln pi(A | S, theta), with I = gamma^t when
  ``discount_actor=True``. The default, ``discount_actor=False``, keeps I = 1, as A2C and
  most implementations do: with gamma = 0.99 the factor would all but stop the actor's
  learning late in a long episode (unit 10 computes it).
- `A2C`: advantage actor-critic (Mnih et al. 2016, the synchronous version of their
  Algorithm S3) on a Gymnasium vector environment: `n_envs` copies step together for
  `n_steps` = n steps, then each step t = 0, ..., n-1 of the rollout gets the longest return
  the rollout holds, n - t rewards and the critic's value of the state after them,
  G_t = r_t + gamma r_{t+1} + ... + gamma^(n-t-1) r_{n-1} + gamma^(n-t) V(s_n), so the first
  step gets an n-step return and the last a one-step one; the advantages A_t = G_t - V(s_t)
  and one gradient step on

      loss = -mean(A_t ln pi(a_t | s_t)) + vf_coef * mean((G_t - V(s_t))^2)
             - ent_coef * mean(entropy of pi(. | s_t))

`gae_advantages` gives generalised advantage estimation (Schulman et al. 2016) for the same
rollouts: lambda = 1 is the advantage above, lambda = 0 the one-step TD error.

A time limit's truncation is not a terminal state: the return bootstraps from the value of
the last real observation (``info["final_obs"]`` of the vector environment).
"""


import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from torch import nn

from rlcourse import validate
from rlcourse.deep.common import SpacesOnly, encode, feature_size, is_single, make_env, rebuild
from rlcourse.deep.nets import load_checkpoint, mlp, save_checkpoint, seed_everything
from rlcourse.progress import progress


# --- the pieces (also the exercises of unit 10) --------------------------------------------

def n_step_returns(rewards, values, last_values, terminated, truncated=None,
                   final_values=None, gamma=0.99):
    """The returns of a rollout of T steps in N environments (arrays T x N), each step's
    the longest the rollout holds (Mnih et al. 2016, Algorithm S3).

    G_t = r_t + gamma * G_{t+1}, starting from G_T = `last_values` (V of the observation
    after the rollout): step t gets T - t rewards and then the critic's value, so step 0's is
    the T-step return G_{0:T} and step T-1's the one-step return. A terminated step has G_t = r_t (nothing after a terminal state);
    a truncated step has G_t = r_t + gamma * `final_values`[t] (the value of the state the
    time limit cut off). `values` (V(s_t)) is not used for the returns; it is here so that
    `advantages` has the same signature.
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    terminated = np.asarray(terminated, dtype=bool)
    truncated = np.zeros_like(terminated) if truncated is None else np.asarray(truncated, bool)
    if final_values is None:
        final_values = np.zeros_like(rewards)
    returns = np.zeros_like(rewards)
    following = np.asarray(last_values, dtype=np.float64)
    for t in reversed(range(rewards.shape[0])):
        following = np.where(terminated[t], 0.0,
                             np.where(truncated[t], final_values[t], following))
        returns[t] = rewards[t] + gamma * following
        following = returns[t]
    return returns


def advantages(rewards, values, last_values, terminated, truncated=None, final_values=None,
               gamma=0.99):
    """A_t = G_t - V(s_t) with the n-step returns G_t of `n_step_returns`."""
    returns = n_step_returns(rewards, values, last_values, terminated, truncated,
                             final_values, gamma)
    return returns - np.asarray(values, dtype=np.float64)


def gae_advantages(rewards, values, last_values, terminated, truncated=None,
                   final_values=None, gamma=0.99, lam=0.95):
    """Generalised advantage estimates (Schulman et al. 2016, eq. 16) for a T x N rollout.

    With the TD errors delta_t = r_t + gamma V(s_{t+1}) - V(s_t) (V(s_{t+1}) = 0 after a
    termination, `final_values`[t] after a truncation, `last_values` after the last step),

        A_t = delta_t + (gamma lam) delta_{t+1} + (gamma lam)^2 delta_{t+2} + ...

    summed until the rollout or the episode ends. lam = 0 gives the one-step TD error
    (least variance, all the critic's bias); lam = 1 gives `advantages` (the longest
    returns of the rollout, least bias, most variance).
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    terminated = np.asarray(terminated, dtype=bool)
    truncated = np.zeros_like(terminated) if truncated is None else np.asarray(truncated, bool)
    if final_values is None:
        final_values = np.zeros_like(rewards)
    following_values = np.concatenate([values[1:], np.asarray(last_values, np.float64)[None]])
    next_values = np.where(terminated, 0.0, np.where(truncated, final_values,
                                                     following_values))
    deltas = rewards + gamma * next_values - values
    estimates = np.zeros_like(rewards)
    following = np.zeros_like(rewards[0])
    for t in reversed(range(rewards.shape[0])):
        following = np.where(terminated[t] | truncated[t], 0.0, following)
        estimates[t] = deltas[t] + gamma * lam * following
        following = estimates[t]
    return estimates


def actor_critic_losses(logits, actions, advantages, returns, values):
    """The three terms of the A2C loss, as torch scalars: (policy, value, entropy).

    policy = -mean(A_t ln pi(a_t | s_t)) with A_t treated as a constant (no gradient
    flows into the critic through the actor's loss); value = mean((G_t - V(s_t))^2);
    entropy = mean of the policy's entropy. The total is
    ``policy + vf_coef * value - ent_coef * entropy``.
    """
    log_probs = torch.log_softmax(logits, dim=-1)
    chosen = log_probs.gather(-1, actions.long().unsqueeze(-1)).squeeze(-1)
    policy_loss = -(advantages.detach() * chosen).mean()
    value_loss = ((returns.detach() - values) ** 2).mean()
    entropy = -(log_probs.exp() * log_probs).sum(-1).mean()
    return policy_loss, value_loss, entropy


def _sample(logits: np.ndarray, rng) -> np.ndarray:
    """One action per row of `logits`, drawn from the softmax with `rng` (inverse CDF)."""
    probs = np.exp(logits - logits.max(axis=1, keepdims=True))
    cumulative = np.cumsum(probs, axis=1)
    draws = rng.random((logits.shape[0], 1)) * cumulative[:, -1:]
    return np.minimum((draws > cumulative).sum(axis=1), logits.shape[1] - 1)


class ActorCriticPolicy:
    """An actor pi(a | s) (logits from an MLP) and a critic V(s) (a second MLP)."""

    def __init__(self, observation_space, action_space, hidden_sizes=(64, 64),
                 activation=nn.Tanh):
        if not isinstance(action_space, spaces.Discrete):
            raise TypeError(f"this actor-critic needs a Discrete action space, got {action_space}")
        self.observation_space, self.action_space = observation_space, action_space
        size = feature_size(observation_space)
        self.actor = mlp([size, *hidden_sizes, int(action_space.n)], activation)
        self.critic = mlp([size, *hidden_sizes, 1], activation)

    def parameters(self):
        return [*self.actor.parameters(), *self.critic.parameters()]

    def features(self, obs) -> torch.Tensor:
        return torch.from_numpy(encode(self.observation_space, obs))

    def logits_and_values(self, obs):
        x = self.features(obs)
        return self.actor(x), self.critic(x).squeeze(-1)

    def value(self, obs) -> np.ndarray:
        with torch.no_grad():
            return self.critic(self.features(obs)).squeeze(-1).numpy().astype(np.float64)

    def probabilities(self, obs) -> np.ndarray:
        """pi(. | obs) for a batch of observations (batch x actions)."""
        with torch.no_grad():
            return torch.softmax(self.actor(self.features(obs)), -1).numpy()

    def act(self, obs, rng, deterministic=False) -> np.ndarray:
        with torch.no_grad():
            logits = self.actor(self.features(obs)).numpy()
        return logits.argmax(axis=1) if deterministic else _sample(logits, rng)

    def state_dict(self):
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict()}

    def load_state_dict(self, state):
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])


class ActorCriticAgent:
    """What the two actor-critic algorithms share: predict, save, load."""

    kind = None

    def predict(self, obs, deterministic: bool = False):
        """The action for `obs` (or a batch) and ``None``, as in Stable-Baselines3.

        Deterministic: the most probable action; otherwise (the default, as in SB3) a
        sample from pi(. | obs).
        """
        single = is_single(self.observation_space, obs)
        actions = self.policy.act(obs, self.rng, deterministic)
        return (int(actions[0]) if single else actions), None

    def save(self, path):
        """Save the networks, the optimizer state(s), counters and hyperparameters."""
        return save_checkpoint(
            path, kind=self.kind, hyperparameters=self.hyperparameters,
            observation_space=self.observation_space, action_space=self.action_space,
            policy=self.policy.state_dict(),
            optimizers=[o.state_dict() for o in self.optimizers],
            num_timesteps=self.num_timesteps, episode_returns=self.episode_returns,
            episode_ends=self.episode_ends)

    @classmethod
    def load(cls, path, env=None):
        """A model from `save`; without `env` it can `predict` only (`common.rebuild`)."""
        state = load_checkpoint(path, required=("kind", "policy", "optimizers"))
        if state["kind"] != cls.kind:
            raise ValueError(f"{path} holds a {state['kind']!r} checkpoint, not {cls.kind!r}: "
                             f"load it with the class that saved it")
        model = rebuild(cls, state, path, env)
        model.policy.load_state_dict(state["policy"])
        for optimizer, saved in zip(model.optimizers, state["optimizers"]):
            optimizer.load_state_dict(saved)
        model.num_timesteps = state["num_timesteps"]
        model.episode_returns = list(state["episode_returns"])
        model.episode_ends = list(state["episode_ends"])
        return model


class OneStepActorCritic(ActorCriticAgent):
    """One-step actor-critic, S&B 2nd ed., section 13.5 (episodic), on one environment.

    Per step, with delta = R + gamma v(S') - v(S) (v(S') = 0 if S' is terminal, but not
    after a truncation): the critic descends (delta)^2 / 2 with v(S') held fixed (the
    semi-gradient), the actor descends -I delta ln pi(A|S), and I <- gamma I (I = 1 at the
    start of each episode; ``discount_actor=False`` keeps I = 1, as most code does).
    Each network has its own Adam optimizer (alpha_theta, alpha_w in the book). `env` is
    an environment or a registered id.
    """

    kind = "one_step_actor_critic"

    def __init__(self, env, *, actor_lr: float = 1e-3, critic_lr: float = 5e-3,
                 gamma: float = 0.99, hidden_sizes=(64, 64), discount_actor: bool = False,
                 ent_coef: float = 0.0, seed: int = 0):
        for name, value in (("actor_lr", actor_lr), ("critic_lr", critic_lr)):
            validate.positive(name, value, fix="a learning rate is > 0, e.g. 1e-3")
        validate.discount("gamma", gamma)
        validate.number("ent_coef", ent_coef, low=0, fix="an entropy weight is >= 0, e.g. 0.01")
        validate.seed("seed", seed)
        self.env = env = make_env(env)
        self.observation_space, self.action_space = env.observation_space, env.action_space
        self.hyperparameters = dict(actor_lr=actor_lr, critic_lr=critic_lr, gamma=gamma,
                                    hidden_sizes=tuple(hidden_sizes),
                                    discount_actor=discount_actor, ent_coef=ent_coef, seed=seed)
        for key, value in self.hyperparameters.items():
            setattr(self, key, value)
        self.rng = seed_everything(seed)
        self.policy = ActorCriticPolicy(self.observation_space, self.action_space, hidden_sizes)
        self.optimizers = [torch.optim.Adam(self.policy.actor.parameters(), lr=actor_lr),
                           torch.optim.Adam(self.policy.critic.parameters(), lr=critic_lr)]
        self.num_timesteps = 0
        self.episode_returns, self.episode_ends = [], []
        self._obs = None

    def learn(self, total_timesteps: int, callback=None, progress_bar: bool = True):
        """Run the box for `total_timesteps` environment steps; returns self."""
        if int(total_timesteps) < 1:
            raise ValueError(f"total_timesteps must be a positive integer, got {total_timesteps}")
        actor_opt, critic_opt = self.optimizers
        if self._obs is None:
            self._obs, _ = self.env.reset(seed=self.seed)
            self._I, self._return = 1.0, 0.0
        bar = {} if progress_bar else {"disable": True}
        for _ in progress(range(int(total_timesteps)), desc="actor-critic", **bar):
            x = self.policy.features(self._obs)
            logits = self.policy.actor(x)[0]
            action = int(_sample(logits.detach().numpy()[None], self.rng)[0])
            next_obs, reward, terminated, truncated, _ = self.env.step(action)
            value = self.policy.critic(x)[0, 0]
            with torch.no_grad():
                next_value = 0.0 if terminated else \
                    float(self.policy.critic(self.policy.features(next_obs))[0, 0])
            delta = float(reward) + self.gamma * next_value - value
            log_probs = torch.log_softmax(logits, -1)
            entropy = -(log_probs.exp() * log_probs).sum()
            actor_loss = -self._I * delta.detach() * log_probs[action] - self.ent_coef * entropy
            critic_loss = 0.5 * delta ** 2
            actor_opt.zero_grad()
            critic_opt.zero_grad()
            (actor_loss + critic_loss).backward()
            actor_opt.step()
            critic_opt.step()
            if self.discount_actor:
                self._I *= self.gamma
            self._return += float(reward)
            self.num_timesteps += 1
            if terminated or truncated:
                self.episode_returns.append(self._return)
                self.episode_ends.append(self.num_timesteps)
                next_obs, _ = self.env.reset()
                self._I, self._return = 1.0, 0.0
            self._obs = next_obs
            if callback is not None and callback(self) is False:
                break
        return self


def make_vector_env(env_id: str, n_envs: int, seed: int = 0, **kwargs) -> SyncVectorEnv:
    """`n_envs` copies of `env_id` in a SyncVectorEnv that autoresets in the same step.

    With ``AutoresetMode.SAME_STEP`` the observation after an episode's end is already the
    next episode's first one, and ``info["final_obs"]`` keeps the last observation of the
    finished episode (needed to bootstrap after a truncation).
    """
    if n_envs < 1:
        raise ValueError(f"n_envs must be at least 1, got {n_envs}")
    vec = SyncVectorEnv([lambda: gym.make(env_id, **kwargs) for _ in range(n_envs)],
                        autoreset_mode=AutoresetMode.SAME_STEP)
    vec.reset(seed=seed)
    return vec


class A2C(ActorCriticAgent):
    """Advantage actor-critic (A2C, Mnih et al. 2016) on a Gymnasium vector environment.

    Algorithm (one iteration, n = `n_steps`, N = `n_envs`):
      1. every copy acts n steps with pi(. | s) (`_collect`): N x n transitions;
      2. returns G_t from the critic's value of the state after the rollout, each step's the
         longest the rollout holds (`n_step_returns`), and advantages A_t = G_t - V(s_t);
      3. one Adam step on ``policy + vf_coef * value - ent_coef * entropy``
         (`actor_critic_losses`), the gradient norm clipped to `max_grad_norm`.

    `env` is either a Gymnasium id (``"CartPole-v1"``: `n_envs` copies are made) or a
    `SyncVectorEnv` built with ``autoreset_mode=AutoresetMode.SAME_STEP`` (see
    `make_vector_env`). Each iteration collects `n_steps` steps in every copy, computes the
    n-step returns and advantages, and takes one Adam step on
    ``policy + vf_coef * value - ent_coef * entropy`` with the gradient norm clipped to
    `max_grad_norm`. ``n_envs=1, n_steps=1`` is the one-step actor-critic (without S&B's
    I = gamma^t factor).
    """

    kind = "a2c"

    def __init__(self, env, *, n_envs: int = 8, n_steps: int = 5, learning_rate: float = 1e-3,
                 gamma: float = 0.99, ent_coef: float = 0.01, vf_coef: float = 0.5,
                 max_grad_norm: float = 0.5, hidden_sizes=(64, 64),
                 normalize_advantage: bool = False, seed: int = 0, env_kwargs=None):
        validate.positive_int("n_envs", n_envs)
        validate.positive_int("n_steps", n_steps)
        validate.positive("learning_rate", learning_rate, fix="a learning rate is > 0, e.g. 1e-3")
        validate.discount("gamma", gamma)
        validate.number("ent_coef", ent_coef, low=0, fix="an entropy weight is >= 0, e.g. 0.01")
        validate.number("vf_coef", vf_coef, low=0, fix="the value loss's weight is >= 0, e.g. 0.5")
        validate.positive("max_grad_norm", max_grad_norm)
        validate.seed("seed", seed)
        if isinstance(env, str):
            env = make_vector_env(env, n_envs, seed, **(env_kwargs or {}))
        self.env = env
        if isinstance(env, SpacesOnly):
            self.observation_space, self.action_space = env.observation_space, env.action_space
        else:
            if env.metadata.get("autoreset_mode") != AutoresetMode.SAME_STEP:
                raise ValueError("A2C needs a vector environment that autoresets in the same "
                                 "step: build it with make_vector_env(env_id, n_envs) or "
                                 "SyncVectorEnv(..., autoreset_mode=AutoresetMode.SAME_STEP)")
            self.observation_space = env.single_observation_space
            self.action_space = env.single_action_space
            n_envs = env.num_envs
        self.hyperparameters = dict(n_envs=n_envs, n_steps=n_steps, learning_rate=learning_rate,
                                    gamma=gamma, ent_coef=ent_coef, vf_coef=vf_coef,
                                    max_grad_norm=max_grad_norm, hidden_sizes=tuple(hidden_sizes),
                                    normalize_advantage=normalize_advantage, seed=seed)
        for key, value in self.hyperparameters.items():
            setattr(self, key, value)
        self.rng = seed_everything(seed)
        self.policy = ActorCriticPolicy(self.observation_space, self.action_space, hidden_sizes)
        self.optimizers = [torch.optim.Adam(self.policy.parameters(), lr=learning_rate)]
        self.num_timesteps = 0
        self.episode_returns, self.episode_ends = [], []
        self.losses = []            # (policy, value, entropy) per update
        self._obs = None

    def _collect(self):
        """One rollout: `n_steps` steps of every environment, as numpy arrays (T x N ...)."""
        T, N = self.n_steps, self.n_envs
        obs = np.zeros((T, N) + np.shape(self._obs)[1:], dtype=np.asarray(self._obs).dtype)
        actions = np.zeros((T, N), dtype=np.int64)
        rewards = np.zeros((T, N))
        terminated = np.zeros((T, N), dtype=bool)
        truncated = np.zeros((T, N), dtype=bool)
        final_values = np.zeros((T, N))
        for t in range(T):
            obs[t] = self._obs
            actions[t] = self.policy.act(self._obs, self.rng)
            self._obs, rewards[t], terminated[t], truncated[t], info = self.env.step(actions[t])
            self._returns += rewards[t]
            self.num_timesteps += N
            done = terminated[t] | truncated[t]
            if truncated[t].any():
                cut = np.flatnonzero(truncated[t] & ~terminated[t])
                if cut.size:
                    final = np.stack([info["final_obs"][i] for i in cut])
                    final_values[t, cut] = self.policy.value(final)
            for i in np.flatnonzero(done):
                self.episode_returns.append(float(self._returns[i]))
                self.episode_ends.append(self.num_timesteps)
                self._returns[i] = 0.0
        return obs, actions, rewards, terminated, truncated, final_values

    def learn(self, total_timesteps: int, callback=None, progress_bar: bool = True):
        """Train for at least `total_timesteps` environment steps (all copies together).

        `callback(model)` runs after each update; returning False stops training.
        """
        if int(total_timesteps) < 1:
            raise ValueError(f"total_timesteps must be a positive integer, got {total_timesteps}")
        if isinstance(self.env, SpacesOnly):
            self.env.reset()
        (optimizer,) = self.optimizers
        if self._obs is None:
            self._obs, _ = self.env.reset(seed=self.seed)
            self.env.action_space.seed(self.seed)
            self._returns = np.zeros(self.n_envs)
        per_update = self.n_steps * self.n_envs
        updates = -(-int(total_timesteps) // per_update)
        bar = {} if progress_bar else {"disable": True}
        for _ in progress(range(updates), desc="A2C", **bar):
            obs, actions, rewards, terminated, truncated, final_values = self._collect()
            T, N = rewards.shape
            flat_obs = obs.reshape((T * N,) + obs.shape[2:])
            logits, values = self.policy.logits_and_values(flat_obs)
            returns = n_step_returns(rewards, None, self.policy.value(self._obs), terminated,
                                     truncated, final_values, self.gamma).reshape(-1)
            returns = torch.as_tensor(returns, dtype=torch.float32)
            advantage = returns - values.detach()
            if self.normalize_advantage and advantage.numel() > 1:
                advantage = (advantage - advantage.mean()) / (advantage.std() + 1e-8)
            policy_loss, value_loss, entropy = actor_critic_losses(
                logits, torch.from_numpy(actions.reshape(-1)), advantage, returns, values)
            loss = policy_loss + self.vf_coef * value_loss - self.ent_coef * entropy
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            optimizer.step()
            self.losses.append((policy_loss.item(), value_loss.item(), entropy.item()))
            if callback is not None and callback(self) is False:
                break
        return self
