"""Learning from elite trajectories on FetchSlide: keep the best, fit the policy to them.

A first attempt at FetchSlide, often called a "policy gradient":

* the policy: an MLP with 28 inputs (the 25 observations and the 3 desired-goal numbers),
  three hidden layers of 256 ReLU units and a tanh output (the mean action);
* per iteration, D trajectories of T steps: uniformly random actions for the first 50
  iterations, afterwards the policy's action plus Gaussian noise of fixed standard
  deviation sigma;
* the elite batch: the top 30% of the iteration's trajectories by return, of those that
  reached the goal at least once (return above -T): with no success in a batch it is empty;
* an elite buffer of at most 100 trajectories; when it is full the oldest 20 are dropped;
* the update: Adam on the negative log-likelihood of the buffer's actions under the Gaussian
  ``N(mu_theta(s), sigma^2 I)``, which for a fixed sigma is ``|a - mu_theta(s)|^2 / (2
  sigma^2)`` plus a constant: a regression of the network onto the elite actions.

What that update estimates. On *fresh* samples of the current policy and with a *fixed*
threshold c, the average of ``1[R >= c] grad log pi(a | s)`` is an unbiased score-function
estimate of ``grad P(R >= c)``, the gradient of the probability of an elite trajectory (the
likelihood-ratio view of the cross-entropy method, Rubinstein 1997; with 0/1 weights it is
close to reward-weighted regression, Peters & Schaal 2007). Two choices break that: the
buffer replays elites of *earlier* policies without importance weights, and the threshold
is a quantile of each batch, so it moves with the data. A learned baseline alone does not
make it a policy gradient of the return either: that needs the weights ``R - b(s)`` on
on-policy samples (`reinforce_loss`, S&B 13.4).

Two variants are options: ``sorted_buffer`` keeps the buffer sorted by return and drops the
worst trajectories, and `EliteAgent.state_dict` holds the optimizer's moments and the buffer
so that a resumed run carries them across a restart; ``EliteAgent.forget()`` is a restart
that loses both.
"""

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from rlcourse.deep import reinforce
from rlcourse.deep.nets import mlp
from rlcourse.deep.policy_heads import gaussian_log_prob
from rlcourse.fetchslide import ACTION_SIZE, EPISODE_STEPS, INPUT_SIZE, flatten_obs


@dataclass
class EliteConfig:
    """The elite method's settings: T = 200 (long enough that a random agent reaches the goal
    in about 1% of the trajectories), D = 100, 50 random iterations, the top 30%, a buffer of
    100 successes that drops its oldest 20 when full."""

    hidden: int = 256
    layers: int = 3
    trajectories: int = 100          # D, per iteration
    elite_fraction: float = 0.3
    random_iterations: int = 50
    noise_std: float = 0.2           # sigma of the Gaussian exploration noise
    lr: float = 1e-3
    epochs_per_iteration: int = 1    # Adam steps on the whole buffer per iteration
    buffer_size: int = 100
    buffer_drop: int = 20
    sorted_buffer: bool = False
    max_episode_steps: int = 200     # T, steps per trajectory (a random agent then reaches
                                     # the goal about 1% of the time)

    def to_dict(self):
        return asdict(self)


def make_policy(hidden=256, layers=3):
    """28 -> 256 -> 256 -> 256 -> 4 with ReLU between, tanh at the end."""
    return mlp([INPUT_SIZE] + [hidden] * layers + [ACTION_SIZE], output_activation=nn.Tanh)


def reinforce_loss(mean, actions, returns, std):
    """The score-function (REINFORCE) estimator: ``-mean(log pi(a|s) * R)``, for the
    Gaussian policy ``N(mean, std^2 I)``: `rlcourse.deep.reinforce.reinforce_loss` of its
    log-probabilities, divided by the number of samples.

    Its gradient is an unbiased estimate of ``-grad J(theta)`` with
    ``J = E[R(tau)]`` and ``grad J = E[sum_t grad log pi(a_t | s_t) R(tau)]``.
    """
    log_probs = gaussian_log_prob(actions, mean, std)
    return reinforce.reinforce_loss(log_probs, returns) / log_probs.numel()


def elite_loss(mean, actions, std=None):
    """The elite update: the negative log-likelihood of elite actions.

    With a fixed standard deviation this is, up to the factor ``1 / (2 sigma^2)`` and a
    constant, the mean squared error ``|a - mu(s)|^2``; `std=None` returns the plain squared
    error summed over action dimensions and averaged over samples.
    """
    if std is None:
        return ((actions - mean) ** 2).sum(-1).mean()
    return -gaussian_log_prob(actions, mean, std).mean()


def select_elite(returns, fraction=0.3, min_return=-EPISODE_STEPS):
    """Indices of the elite batch: the top `fraction` by return, best first, of those above
    `min_return` (trajectories that never reached the goal are not elite)."""
    returns = np.asarray(returns, dtype=float)
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction must lie in (0, 1], got {fraction}")
    n = math.ceil(fraction * len(returns))
    order = np.argsort(-returns, kind="stable")[:n]
    return order[returns[order] > min_return]


class EliteBuffer:
    """At most `capacity` trajectories; when full, drop `drop` at once.

    FIFO (the default): drop the oldest. ``sorted_by_return``: keep the buffer sorted, drop
    the worst, and turn away a new trajectory that is no better than the worst one kept.
    Each trajectory is ``(inputs (T, 28), actions (T, 4), return)``.
    """

    def __init__(self, capacity=100, drop=20, sorted_by_return=False):
        if not 0 < drop <= capacity:
            raise ValueError(f"need 0 < drop <= capacity, got drop={drop}, capacity={capacity}")
        self.capacity, self.drop, self.sorted = int(capacity), int(drop), bool(sorted_by_return)
        self.items = []

    def __len__(self):
        return len(self.items)

    def add(self, inputs, actions, ret):
        """Add one trajectory; returns True when it was kept."""
        item = (np.asarray(inputs, np.float32), np.asarray(actions, np.float32), float(ret))
        if self.sorted:
            if len(self.items) >= self.capacity and ret <= self.items[-1][2]:
                return False
            if len(self.items) >= self.capacity:
                del self.items[-self.drop:]
            self.items.append(item)
            self.items.sort(key=lambda it: -it[2])
            return True
        if len(self.items) >= self.capacity:
            del self.items[:self.drop]
        self.items.append(item)
        return True

    def returns(self):
        return np.array([it[2] for it in self.items])

    def arrays(self):
        """All stored (input, action) pairs, stacked."""
        if not self.items:
            return (np.zeros((0, INPUT_SIZE), np.float32), np.zeros((0, ACTION_SIZE), np.float32))
        return (np.concatenate([it[0] for it in self.items]),
                np.concatenate([it[1] for it in self.items]))

    def state_dict(self):
        return {"capacity": self.capacity, "drop": self.drop, "sorted": self.sorted,
                "items": [(a.copy(), b.copy(), r) for a, b, r in self.items]}

    def load_state_dict(self, state):
        self.capacity, self.drop = int(state["capacity"]), int(state["drop"])
        self.sorted = bool(state["sorted"])
        self.items = [(np.asarray(a, np.float32), np.asarray(b, np.float32), float(r))
                      for a, b, r in state["items"]]


class EliteAgent:
    """The elite method's agent: policy, Adam, elite buffer, iteration counter."""

    def __init__(self, config=None, seed=0):
        self.config = config or EliteConfig()
        c = self.config
        torch.manual_seed(seed)
        self.policy = make_policy(c.hidden, c.layers)
        self.optimizer = torch.optim.Adam(self.policy.parameters(), lr=c.lr)
        self.buffer = EliteBuffer(c.buffer_size, c.buffer_drop, c.sorted_buffer)
        self.iteration = 0

    def act(self, inputs, rng, explore=True):
        """Actions for a batch of 28-number inputs: random while ``iteration <
        random_iterations`` (when exploring), else the mean plus noise, clipped to [-1, 1]."""
        inputs = np.asarray(inputs, np.float32)
        n = len(inputs)
        if explore and self.iteration < self.config.random_iterations:
            return rng.uniform(-1.0, 1.0, (n, ACTION_SIZE)).astype(np.float32)
        with torch.no_grad():
            mean = self.policy(torch.from_numpy(inputs)).numpy()
        if not explore:
            return mean
        noise = self.config.noise_std * rng.standard_normal(mean.shape)
        return np.clip(mean + noise, -1.0, 1.0).astype(np.float32)

    def observe(self, trajectories):
        """Select the elite of one iteration's trajectories and add them to the buffer.

        `trajectories`: a list of ``(inputs, actions, return)``. Returns the number kept.
        """
        returns = [t[2] for t in trajectories]
        kept = 0
        for i in select_elite(returns, self.config.elite_fraction,
                              min_return=-self.config.max_episode_steps):
            kept += self.buffer.add(*trajectories[i])
        return kept

    def train(self):
        """`epochs_per_iteration` Adam steps of the elite loss on the whole buffer."""
        inputs, actions = self.buffer.arrays()
        loss = float("nan")
        if len(inputs):
            x, a = torch.from_numpy(inputs), torch.from_numpy(actions)
            for _ in range(self.config.epochs_per_iteration):
                value = elite_loss(self.policy(x), a)
                self.optimizer.zero_grad(set_to_none=True)
                value.backward()
                self.optimizer.step()
                loss = value.item()
        self.iteration += 1
        return loss

    def forget(self):
        """A restart that keeps only the weights: a fresh Adam (moments lost), an empty buffer."""
        self.optimizer = torch.optim.Adam(self.policy.parameters(), lr=self.config.lr)
        self.buffer = EliteBuffer(self.config.buffer_size, self.config.buffer_drop,
                                  self.config.sorted_buffer)

    def state_dict(self):
        return {"config": self.config.to_dict(), "policy": self.policy.state_dict(),
                "optimizer": self.optimizer.state_dict(), "buffer": self.buffer.state_dict(),
                "iteration": self.iteration}

    def load_state_dict(self, state):
        self.policy.load_state_dict(state["policy"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.buffer.load_state_dict(state["buffer"])
        self.iteration = int(state["iteration"])


def run_trajectories(envs, agent, seeds, rng, explore=True, steps=None, reached=None):
    """One trajectory per seed, `len(envs)` environments in lockstep.

    Each runs `steps` steps (default: the agent's ``max_episode_steps``, T) on unwrapped
    environments, so no 50-step time limit cuts it short. Returns ``(trajectories,
    successes)``: ``(inputs (T, 28), actions (T, 4), return)`` per trajectory and whether its
    last step succeeded. When `reached` is a list, it receives, per trajectory, whether the
    puck was within 5 cm of the goal at any step (reward 0 once: what makes it elite).
    """
    T = int(steps or agent.config.max_episode_steps)
    trajectories, successes = [], []
    for start in range(0, len(seeds), len(envs)):
        chunk = seeds[start:start + len(envs)]
        n = len(chunk)
        current = [env.reset(seed=int(s))[0] for env, s in zip(envs, chunk)]
        inputs = np.zeros((n, T, INPUT_SIZE), np.float32)
        actions = np.zeros((n, T, ACTION_SIZE), np.float32)
        returns = np.zeros(n)
        last = np.zeros(n)
        for t in range(T):
            inputs[:, t] = np.stack([flatten_obs(o) for o in current])
            actions[:, t] = agent.act(inputs[:, t], rng, explore)
            for i in range(n):
                current[i], reward, _, _, info = envs[i].step(actions[i, t])
                returns[i] += reward
                last[i] = info["is_success"]
        trajectories += [(inputs[i], actions[i], returns[i]) for i in range(n)]
        successes += list(last)
        if reached is not None:
            reached += [bool(r > -T) for r in returns]
    return trajectories, np.array(successes)
