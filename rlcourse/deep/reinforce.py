"""REINFORCE: Monte Carlo policy gradient (S&B 2nd ed., section 13.3), with a baseline (13.4).

The pieces, each readable on its own:

    returns_to_go(rewards, gamma)         G_t = r_{t+1} + gamma r_{t+2} + ... for every t
    episode_weights(rewards, ...)         what multiplies grad log pi(a_t|s_t): G_0 or G_t
    normalize(x)                          (x - mean) / std, safe for one-step batches
    reinforce_loss(log_probs, weights)    -sum_t log pi(a_t|s_t) * weight_t
    reinforce_update(...)                 S&B's box of section 13.3 on one episode, gamma^t kept
    reinforce_with_baseline_update(...)   S&B's box of section 13.4 on one episode
    softmax_table_reinforce(env, ...)     REINFORCE with a table of preferences, in numpy
    REINFORCE                             the agent: learn / predict / save / load (SB3 verbs)

The policy pi(a|s, theta) is a `rlcourse.deep.policy_heads.CategoricalPolicy`, an episode an
`rlcourse.deep.episodes.Episode` (both importable from here too);
`rlcourse.deep.common.evaluate_policy` measures a trained agent.

S&B's box (REINFORCE: Monte-Carlo Policy-Gradient Control (episodic) for pi_*)::

    generate an episode S_0, A_0, R_1, ..., S_{T-1}, A_{T-1}, R_T following pi(.|., theta)
    loop for each step of the episode t = 0, 1, ..., T-1:
        G <- sum_{k=t+1}^{T} gamma^{k-t-1} R_k
        theta <- theta + alpha gamma^t G grad ln pi(A_t|S_t, theta)

and with a baseline (REINFORCE with Baseline, section 13.4), delta <- G - v(S_t, w),
w <- w + alpha_w delta grad v(S_t, w), theta <- theta + alpha_theta gamma^t delta grad ln pi.

`reinforce_update` and `reinforce_with_baseline_update` are the two boxes as written, one
episode per call (the box's per-step updates summed into one step).

What the agent `REINFORCE` does differently from the box, and why (all common practice, e.g.
in Spinning Up's "simplest policy gradient" and CleanRL): it minimises the *loss*
``-sum_t log pi(A_t|S_t) * weight_t`` with a torch optimizer (Adam by default) instead of a
hand-written gradient-ascent step, once per episode or per batch of episodes; it drops the
``gamma^t`` factor (which would make late steps count for almost nothing; without it the
direction is no longer the gradient of the discounted objective, Nota and Thomas 2020, "Is
the policy gradient a gradient?"); and it offers the weight variants as options:

* ``returns="total"``: every step gets the whole episode's return G_0 (the simplest
  FrozenLake code does this). Unbiased, but an action is credited with rewards that came
  before it.
* ``returns="reward_to_go"`` (default): step t gets G_t, the return that followed it.
* ``gamma``: the discount inside G (1.0 = undiscounted).
* ``normalize=True``: standardise the weights of a batch to mean 0 and std 1.
* ``baseline=True``: subtract a learned state value v(S_t, w) (a second network trained by
  mean squared error towards G_t), the box of section 13.4.
* ``ent_coef``: add ``ent_coef * H(pi(.|S_t))`` to the objective, which keeps the
  policy from collapsing onto one action too early.

The hyperparameters have DQN's and A2C's names (Stable-Baselines3's): ``learning_rate``,
``ent_coef``, ``seed``. A checkpoint saved before they were renamed (``lr``,
``entropy_coef``) still loads.
"""

from __future__ import annotations

import inspect
from typing import Sequence

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from rlcourse import validate
from rlcourse.deep.common import is_single, make_env
from rlcourse.deep.episodes import Episode, run_episodes
from rlcourse.deep.nets import load_checkpoint, mlp, save_checkpoint, seed_everything
from rlcourse.deep.policy_heads import ACTIVATIONS, CategoricalPolicy
from rlcourse.errors import UsageError
from rlcourse.progress import progress

RETURN_MODES = ("total", "reward_to_go")


# --- returns ----------------------------------------------------------------------------------

def returns_to_go(rewards, gamma: float = 1.0) -> np.ndarray:
    """The return that follows each step: ``G_t = sum_{k >= t} gamma^(k-t) rewards[k]``.

    `rewards[t]` is the reward received after the action at step t (S&B's R_{t+1}).
    Computed backwards in one pass, ``G_t = rewards[t] + gamma * G_{t+1}``.

    >>> returns_to_go([1.0, 1.0, 1.0], gamma=0.5)
    array([1.75, 1.5 , 1.  ])
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    if rewards.ndim != 1:
        raise ValueError(f"rewards must be one episode's 1-D sequence, got shape {rewards.shape}")
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma}")
    out = np.zeros_like(rewards)
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def episode_weights(rewards, gamma: float = 1.0, returns: str = "reward_to_go") -> np.ndarray:
    """The weight of each step's ``grad log pi``: G_0 for every step, or G_t (see module doc)."""
    if returns not in RETURN_MODES:
        raise ValueError(f"returns must be one of {RETURN_MODES}, got {returns!r}")
    g = returns_to_go(rewards, gamma)
    if returns == "total":
        return np.full_like(g, g[0] if len(g) else 0.0)
    return g


def normalize(values, eps: float = 1e-8):
    """``(values - mean) / (std + eps)`` with the population std (a one-element batch gives 0).

    Works on numpy arrays and torch tensors. (``torch.std`` defaults to the n - 1 estimate,
    which is NaN for one value: a one-step episode would divide by it.)
    """
    if isinstance(values, torch.Tensor):
        return (values - values.mean()) / (values.std(correction=0) + eps)
    values = np.asarray(values, dtype=np.float64)
    return (values - values.mean()) / (values.std() + eps)


def reinforce_loss(log_probs: torch.Tensor, weights) -> torch.Tensor:
    """The REINFORCE loss ``-sum_t log_probs[t] * weights[t]``; its gradient is minus the
    policy-gradient estimate ``sum_t weight_t grad log pi(a_t|s_t)``.

    `weights` (returns or advantages) are constants: they are detached, so no gradient flows
    into a baseline through them.
    """
    weights = torch.as_tensor(weights, dtype=log_probs.dtype)
    if weights.shape != log_probs.shape:
        raise ValueError(f"log_probs has shape {tuple(log_probs.shape)} but weights has shape "
                         f"{tuple(weights.shape)}: give one weight per step")
    return -(log_probs * weights.detach()).sum()


def reinforce_update(policy, optimizer, observations, actions, rewards, gamma: float) -> None:
    """S&B 2nd ed., section 13.3, REINFORCE: Monte-Carlo Policy-Gradient Control (episodic),
    for one episode: ``theta <- theta + alpha sum_t gamma^t G_t grad ln pi(A_t|S_t, theta)``.

    `policy` maps observations to a `torch.distributions` object (`CategoricalPolicy`);
    with ``torch.optim.SGD(lr=alpha)`` as `optimizer` this is the box's step, summed over t.
    """
    G = returns_to_go(rewards, gamma)                        # G_t for t = 0, ..., T-1
    discount = gamma ** np.arange(len(G))                    # the box's gamma^t
    log_probs = policy.distribution(observations).log_prob(torch.as_tensor(actions))
    loss = reinforce_loss(log_probs, discount * G)           # minus the ascent direction
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()


def reinforce_with_baseline_update(policy, value, optimizer, value_optimizer, observations,
                                   actions, rewards, gamma: float) -> None:
    """S&B 2nd ed., section 13.4, REINFORCE with Baseline (episodic), for one episode:
    ``delta = G_t - v(S_t, w)``, ``w <- w + alpha_w delta grad v(S_t, w)``,
    ``theta <- theta + alpha_theta gamma^t delta grad ln pi(A_t|S_t, theta)``.

    `value` maps the encoded observations to v(s, w), shape (T, 1).
    """
    G = torch.as_tensor(returns_to_go(rewards, gamma), dtype=torch.float32)
    discount = torch.as_tensor(gamma ** np.arange(len(G)), dtype=torch.float32)
    v = value(policy.encode(observations)).squeeze(-1)
    delta = (G - v).detach()
    value_loss = -(delta * v).sum()                          # its gradient: -delta grad v
    value_optimizer.zero_grad()
    value_loss.backward()
    value_optimizer.step()
    log_probs = policy.distribution(observations).log_prob(torch.as_tensor(actions))
    loss = reinforce_loss(log_probs, discount * delta)
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()


def softmax_table_reinforce(env, episodes: int, learning_rate: float = 0.01, gamma: float = 1.0,
                            returns: str = "total", seed: int = 0):
    """REINFORCE (S&B 13.3) for a Discrete-state environment with a table of action
    preferences ``theta[s, a]``, ``pi(a|s) = softmax(theta[s])`` (eq. 13.2 with one-hot
    features), in numpy: fast, and the same on every computer for the same seed.

    After each episode, one Adam step (Kingma and Ba 2015, unit 07) on the loss
    ``-sum_t weight_t log pi(A_t|S_t)``, whose gradient for row S_t is
    ``-weight_t (onehot(A_t) - pi(.|S_t))``; ``weight_t`` is G_0 (``returns="total"``) or G_t
    (``"reward_to_go"``), without the box's gamma^t, as the agent `REINFORCE`. It is
    ``REINFORCE(env, hidden_sizes=(), optimizer="adam", ...)`` without the layer's bias.

    Returns ``(theta, history)``: the final table and, per episode, ``(states, actions,
    rewards)`` as lists.
    """
    rng = np.random.default_rng(seed)
    n_states, n_actions = env.observation_space.n, env.action_space.n
    theta = np.zeros((n_states, n_actions))
    m, v = np.zeros_like(theta), np.zeros_like(theta)
    history = []
    for episode in range(1, episodes + 1):
        state, _ = env.reset(seed=seed if episode == 1 else None)
        states, actions, rewards, done = [], [], [], False
        while not done:
            pi = np.exp(theta[state] - theta[state].max())
            action = min(int(np.searchsorted(np.cumsum(pi / pi.sum()), rng.random())), n_actions - 1)
            next_state, reward, terminated, truncated, _ = env.step(action)
            states.append(int(state)), actions.append(action), rewards.append(float(reward))
            state, done = next_state, terminated or truncated
        history.append((states, actions, rewards))
        weights = episode_weights(rewards, gamma, returns)
        grad = np.zeros_like(theta)
        for s, a, w in zip(states, actions, weights):
            if w != 0:                                            # a zero weight adds nothing
                pi = np.exp(theta[s] - theta[s].max())
                grad[s] += w * pi / pi.sum()
                grad[s, a] -= w
        m = 0.9 * m + 0.1 * grad                                  # Adam, beta1 = 0.9
        v = 0.999 * v + 0.001 * grad**2                           # beta2 = 0.999
        m_hat, v_hat = m / (1 - 0.9**episode), v / (1 - 0.999**episode)
        theta = theta - learning_rate * m_hat / (np.sqrt(v_hat) + 1e-8)
    return theta, history


# --- the agent --------------------------------------------------------------------------------

#: checkpoints saved before REINFORCE took DQN's and A2C's names still load (`REINFORCE.load`)
_SAVED_NAMES = {"lr": "learning_rate", "entropy_coef": "ent_coef"}


def _make_envs(env, n):
    """A list of environments to run episodes side by side: n copies of an id, else [env]."""
    if env is None:
        return []
    if isinstance(env, str):
        return [gym.make(env) for _ in range(n)]
    if isinstance(env, (list, tuple)):
        return list(env)
    return [make_env(env)]


def _optimizer(name, parameters, learning_rate):
    if name == "sgd":
        return torch.optim.SGD(parameters, lr=learning_rate)
    return torch.optim.Adam(parameters, lr=learning_rate)


def _refuse_unknown(given: dict):
    """A UsageError for keywords REINFORCE does not take, listing those it does."""
    options = [name for name in inspect.signature(REINFORCE).parameters
               if name not in ("env", "unknown")]
    raise UsageError(f"unknown REINFORCE option(s) {sorted(given)}; the options are "
                     f"{sorted(options)}")


class REINFORCE:
    """REINFORCE (S&B 13.3) and REINFORCE with baseline (13.4) for discrete actions.

    Stable-Baselines3's verbs::

        agent = REINFORCE("CartPole-v1", returns="reward_to_go", baseline=True, seed=0)
        agent.learn(total_episodes=500)
        action, _ = agent.predict(obs, deterministic=True)    # the most probable action
        agent.save("cartpole.pt"); agent = REINFORCE.load("cartpole.pt", env="CartPole-v1")

    `env` is a Gymnasium id (then `batch_episodes` copies run side by side, one network
    call per time step for all of them), an environment (episodes of a batch then run one
    after the other), a list of environments, or None for an agent that is fed episodes
    from outside (`act` and `update`, e.g. two teams of a two-player game); then give
    `observation_space` and `action_space`.

    The hyperparameters are keyword arguments with defaults, as DQN's and A2C's: the weight
    options of the module's docstring (``returns``, ``gamma``, ``normalize``, ``baseline``,
    ``ent_coef``), ``learning_rate`` (S&B's alpha_theta), ``baseline_lr`` (alpha_w),
    ``batch_episodes`` (episodes per gradient step), ``hidden_sizes`` (of the policy and of
    the baseline), ``activation`` ("tanh" or "relu"), ``optimizer`` ("adam" or "sgd") and
    ``seed`` (torch's initialisation and sampling, numpy, and the environments' first resets).

    After each gradient step, ``history`` holds one row per episode: ``episode``,
    ``timesteps`` (cumulative), ``return`` and ``length``; ``episodes_done`` and
    ``num_timesteps`` count the episodes and environment steps trained.
    """

    def __init__(self, env=None, *, learning_rate: float = 0.01, gamma: float = 0.99,
                 returns: str = "reward_to_go", normalize: bool = False, baseline: bool = False,
                 baseline_lr: float = 0.01, ent_coef: float = 0.0, batch_episodes: int = 1,
                 hidden_sizes: Sequence[int] = (64,), activation: str = "tanh",
                 optimizer: str = "adam", seed: int = 0, observation_space=None,
                 action_space=None, **unknown):
        if unknown:
            _refuse_unknown(unknown)
        validate.choice("returns", returns, RETURN_MODES)
        validate.discount("gamma", gamma)
        validate.positive("learning_rate", learning_rate, fix="a learning rate is > 0, e.g. 0.01")
        validate.positive("baseline_lr", baseline_lr, fix="a learning rate is > 0, e.g. 0.01")
        validate.number("ent_coef", ent_coef, low=0, fix="an entropy weight is >= 0, e.g. 0.01")
        validate.positive_int("batch_episodes", batch_episodes)
        validate.choice("activation", activation, ACTIVATIONS)
        validate.choice("optimizer", optimizer, ("adam", "sgd"))
        validate.seed("seed", seed)
        self.hyperparameters = dict(
            learning_rate=learning_rate, gamma=gamma, returns=returns, normalize=normalize,
            baseline=baseline, baseline_lr=baseline_lr, ent_coef=ent_coef,
            batch_episodes=batch_episodes, hidden_sizes=tuple(hidden_sizes),
            activation=activation, optimizer=optimizer, seed=seed)
        self.learning_rate, self.gamma, self.returns = learning_rate, gamma, returns
        self.normalize, self.ent_coef, self.seed = normalize, ent_coef, seed
        self.batch_episodes = batch_episodes
        self.envs = _make_envs(env, batch_episodes)
        if self.envs:
            observation_space = observation_space or self.envs[0].observation_space
            action_space = action_space or self.envs[0].action_space
        if observation_space is None or action_space is None:
            raise UsageError("REINFORCE without an environment needs observation_space= and "
                             "action_space=")
        self.observation_space, self.action_space = observation_space, action_space
        self.rng = seed_everything(seed)
        self.generator = torch.Generator()
        self.generator.manual_seed(seed)
        self.policy = CategoricalPolicy(observation_space, action_space, hidden_sizes,
                                        ACTIVATIONS[activation])
        self.optimizer = _optimizer(optimizer, self.policy.parameters(), learning_rate)
        self.value = None
        if baseline:
            self.value = mlp([self.policy.n_features, *hidden_sizes, 1],
                             activation=ACTIVATIONS[activation])
            self.value_optimizer = _optimizer(optimizer, self.value.parameters(), baseline_lr)
        self.episodes_done = 0
        self.num_timesteps = 0
        self.updates_done = 0
        self.history: list[dict] = []
        self._seeded_envs = False

    # acting ----------------------------------------------------------------------------

    @torch.no_grad()
    def act(self, observations, deterministic: bool = False) -> np.ndarray:
        """Actions for a batch of observations: sampled from pi, or its most probable one."""
        logits = self.policy(observations)
        if deterministic:
            index = logits.argmax(dim=-1)
        else:
            probs = torch.softmax(logits, dim=-1)
            index = torch.multinomial(probs, 1, generator=self.generator).squeeze(-1)
        return index.numpy() + self.policy.action_start

    def predict(self, observation, deterministic: bool = False):
        """SB3's ``predict``: ``(action, None)`` for one observation (or a batch of them).

        A sample from pi (the default, as in SB3), or its most probable action.
        """
        observation = np.asarray(observation)
        single = is_single(self.observation_space, observation)
        actions = self.act(observation[None] if single else observation, deterministic)
        return (actions[0] if single else actions), None

    def collect(self, n_episodes: int) -> list[Episode]:
        """Run `n_episodes` with the current policy, side by side over ``self.envs``."""
        if not self.envs:
            raise UsageError("this REINFORCE agent has no environment: give env= to collect "
                             "episodes, or feed episodes to update()")
        episodes = []
        while len(episodes) < n_episodes:
            envs = self.envs[: n_episodes - len(episodes)]
            episodes += self._run_side_by_side(envs)
        return episodes

    def _run_side_by_side(self, envs) -> list[Episode]:
        """One episode per env; the first batch resets env i with seed + i (then unseeded)."""
        seeds = None if self._seeded_envs else [self.seed + i for i in range(len(envs))]
        self._seeded_envs = True
        return run_episodes(envs, self.act, seeds)

    # learning --------------------------------------------------------------------------

    def weights(self, episodes: Sequence[Episode]):
        """The per-step targets G (total or to-go) and the policy-gradient weights.

        Returns ``(targets, weights)`` as float tensors over all steps of the batch, where
        ``weights = targets - v(s)`` with a baseline, then normalised if asked.
        """
        targets = torch.as_tensor(np.concatenate(
            [episode_weights(e.rewards, self.gamma, self.returns) for e in episodes]),
            dtype=torch.float32)
        weights = targets
        if self.value is not None:
            observations = np.concatenate([e.observations for e in episodes])
            with torch.no_grad():
                weights = targets - self.value(self.policy.encode(observations)).squeeze(-1)
        if self.normalize:
            weights = normalize(weights)
        return targets, weights

    def update(self, episodes: Sequence[Episode]) -> dict:
        """One gradient step on a batch of episodes; returns the losses and mean entropy.

        The policy loss is `reinforce_loss` summed over each episode's steps and averaged
        over the episodes of the batch, minus ``ent_coef`` times the mean entropy.
        """
        episodes = [e for e in episodes if len(e)]
        if not episodes:
            raise UsageError("update() needs at least one episode with a step")
        observations = np.concatenate([e.observations for e in episodes])
        actions = torch.as_tensor(np.concatenate([e.actions for e in episodes])
                                  - self.policy.action_start, dtype=torch.long)
        targets, weights = self.weights(episodes)
        encoded = self.policy.encode(observations)
        distribution = self.policy.distribution(encoded)
        log_probs = distribution.log_prob(actions)
        entropy = distribution.entropy().mean()
        loss = reinforce_loss(log_probs, weights) / len(episodes) - self.ent_coef * entropy
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        stats = {"policy_loss": loss.item(), "entropy": entropy.item()}
        if self.value is not None:
            value_loss = nn.functional.mse_loss(self.value(encoded).squeeze(-1), targets)
            self.value_optimizer.zero_grad()
            value_loss.backward()
            self.value_optimizer.step()
            stats["value_loss"] = value_loss.item()
        self.updates_done += 1
        for e in episodes:
            self.episodes_done += 1
            self.num_timesteps += len(e)
            self.history.append({"episode": self.episodes_done, "timesteps": self.num_timesteps,
                                 "return": e.total_return, "length": len(e)})
        return stats

    def learn(self, total_episodes: int | None = None, total_timesteps: int | None = None,
              callback=None, progress_bar: bool = True) -> "REINFORCE":
        """Train for `total_episodes` more episodes, or until `total_timesteps` more steps.

        Each iteration collects ``batch_episodes`` episodes and makes one `update`. After it,
        ``callback(agent)`` is called if given; returning False stops training early.
        """
        if (total_episodes is None) == (total_timesteps is None):
            raise UsageError("give exactly one of total_episodes= or total_timesteps=")
        budget = total_episodes if total_episodes is not None else total_timesteps
        if budget < 1:
            raise UsageError(f"the training budget must be at least 1, got {budget}")
        start_episodes, start_steps = self.episodes_done, self.num_timesteps
        bar = progress(total=budget, desc="REINFORCE", unit="ep" if total_episodes else "step",
                       **({} if progress_bar else {"disable": True}))
        while True:
            done_e = self.episodes_done - start_episodes
            done_s = self.num_timesteps - start_steps
            if (total_episodes is not None and done_e >= total_episodes) or \
                    (total_timesteps is not None and done_s >= total_timesteps):
                break
            n = self.batch_episodes
            if total_episodes is not None:
                n = min(n, total_episodes - done_e)
            self.update(self.collect(n))
            now = (self.episodes_done - start_episodes) if total_episodes is not None \
                else (self.num_timesteps - start_steps)
            bar.update(min(now, budget) - bar.n)
            if callback is not None and callback(self) is False:
                break
        bar.close()
        return self

    # saving ----------------------------------------------------------------------------

    def save(self, path):
        """Save networks, optimizers (Adam's moments included), counters and history."""
        state = {"kind": "rlcourse.REINFORCE", "config": self.hyperparameters,
                 "observation_space": self.observation_space, "action_space": self.action_space,
                 "policy": self.policy.state_dict(), "optimizer": self.optimizer.state_dict(),
                 "counters": {"episodes": self.episodes_done, "timesteps": self.num_timesteps,
                              "updates": self.updates_done},
                 "history": self.history, "generator": self.generator.get_state()}
        if self.value is not None:
            state["value"] = self.value.state_dict()
            state["value_optimizer"] = self.value_optimizer.state_dict()
        return save_checkpoint(path, **state)

    @classmethod
    def load(cls, path, env=None) -> "REINFORCE":
        """Rebuild an agent saved by `save`; training continues where it stopped."""
        state = load_checkpoint(path, required=("kind", "config", "policy", "optimizer"))
        if state["kind"] != "rlcourse.REINFORCE":
            raise UsageError(f"{path} holds a {state['kind']!r} checkpoint, not REINFORCE")
        config = {_SAVED_NAMES.get(key, key): value for key, value in state["config"].items()}
        if config.get("seed", 0) is None:          # an older default
            config["seed"] = 0
        agent = cls(env, observation_space=state["observation_space"],
                    action_space=state["action_space"], **config)
        agent._seeded_envs = True          # the generator's state is restored below
        agent.policy.load_state_dict(state["policy"])
        agent.optimizer.load_state_dict(state["optimizer"])
        if agent.value is not None:
            agent.value.load_state_dict(state["value"])
            agent.value_optimizer.load_state_dict(state["value_optimizer"])
        counters = state["counters"]
        agent.episodes_done, agent.num_timesteps = counters["episodes"], counters["timesteps"]
        agent.updates_done = counters["updates"]
        agent.history = list(state["history"])
        agent.generator.set_state(state["generator"])
        return agent


__all__ = ["returns_to_go", "episode_weights", "normalize", "reinforce_loss",
           "reinforce_update", "reinforce_with_baseline_update", "softmax_table_reinforce",
           "CategoricalPolicy", "Episode", "REINFORCE", "RETURN_MODES"]
