"""Exercise 08: wrong and right returns_to_go, normalize_returns, reinforce_loss, train_reinforce."""

import warnings

import gymnasium as gym
import numpy as np
import torch

from rlcourse.deep.nets import mlp


# --- returns_to_go ----------------------------------------------------------------------------

def rtg_reversed(rewards, gamma):
    out, running = np.zeros(len(rewards)), 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[len(rewards) - 1 - t] = running
    return out


def rtg_total_for_every_step(rewards, gamma):
    g = sum(gamma ** k * r for k, r in enumerate(rewards))
    return np.full(len(rewards), g)


def rtg_off_by_one(rewards, gamma):
    out, running = np.zeros(len(rewards)), 0.0
    for t in range(len(rewards) - 1, -1, -1):
        out[t] = running                      # G_(t+1): the reward of step t left out
        running = rewards[t] + gamma * running
    return out


def rtg_in_place(rewards, gamma):
    for t in range(len(rewards) - 2, -1, -1):
        rewards[t] += gamma * rewards[t + 1]
    return rewards


def rtg_ignores_gamma(rewards, gamma):
    return np.cumsum(np.asarray(rewards, float)[::-1])[::-1].copy()


def rtg_forward_discount(rewards, gamma):
    rewards = np.asarray(rewards, float)
    return np.array([np.sum(gamma ** np.arange(t + 1) * rewards[:t + 1][::-1])
                     for t in range(len(rewards))])


def rtg_matrix(rewards, gamma):
    rewards = np.asarray(rewards, float)
    n = len(rewards)
    powers = np.triu(np.arange(n)[None, :] - np.arange(n)[:, None])
    return (np.triu(float(gamma) ** powers) * (powers >= 0)) @ rewards


# --- normalize_returns ------------------------------------------------------------------------

def norm_sample_std(x):
    x = np.asarray(x, float)
    return (x - x.mean()) / (x.std(ddof=1) + 1e-8)


def norm_no_epsilon(x):
    x = np.asarray(x, float)
    return (x - x.mean()) / x.std()


def norm_mean_only(x):
    x = np.asarray(x, float)
    return x - x.mean()


def norm_std_only(x):
    x = np.asarray(x, float)
    return x / (x.std() + 1e-8)


def norm_torch_std(x):
    t = torch.as_tensor(np.asarray(x, float))
    return ((t - t.mean()) / (t.std() + 1e-8)).numpy()


def norm_by_hand(x):
    x = np.asarray(x, float)
    centred = x - np.sum(x) / len(x)
    return centred / (np.sqrt(np.mean(centred ** 2)) + 1e-8)


# --- reinforce_loss ---------------------------------------------------------------------------

def loss_wrong_sign(log_probs, weights):
    return (log_probs * weights.detach()).sum()


def loss_mean(log_probs, weights):
    return -(log_probs * weights.detach()).mean()


def loss_no_detach(log_probs, weights):
    return -(log_probs * weights).sum()


def loss_item(log_probs, weights):
    return -(log_probs * weights.detach()).sum().item()


def loss_through_numpy(log_probs, weights):
    values = log_probs.detach().numpy() * weights.detach().numpy()
    return torch.tensor(-values.sum())


def loss_detaches_log_probs(log_probs, weights):
    return -(log_probs.detach() * weights.detach()).sum()


def loss_dot(log_probs, weights):
    return -torch.dot(log_probs, torch.as_tensor(weights, dtype=log_probs.dtype).detach())


# --- train_reinforce --------------------------------------------------------------------------

def _reference_rtg(rewards, gamma):
    out, running = np.zeros(len(rewards)), 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def _train(n_episodes=300, seed=0, sign=1.0, step=True, action_zero=False, last_batch=False,
           reward_weights=False, full_batches=False, discounted_record=False, no_reset=False,
           per_step_rewards=False, return_baseline=False):
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    env = gym.make("CartPole-v1")
    policy = mlp([4, 32, 2], activation=torch.nn.Tanh)
    baseline = mlp([4, 32, 1], activation=torch.nn.Tanh)
    popt = torch.optim.Adam(policy.parameters(), lr=0.01)
    bopt = torch.optim.Adam(baseline.parameters(), lr=0.01)
    returns = []
    obs, _ = env.reset(seed=seed)
    while len(returns) < n_episodes:
        observations, actions, targets, batch_returns = [], [], [], []
        for _ in range(5 if full_batches else min(5, n_episodes - len(returns))):
            rewards, done = [], False
            while not done:
                with torch.no_grad():
                    p = torch.softmax(policy(torch.as_tensor(obs, dtype=torch.float32)), -1)
                p = p.double().numpy()
                action = int(rng.choice(2, p=p / p.sum()))
                observations.append(obs)
                actions.append(action)
                obs, reward, terminated, truncated, _ = env.step(action)
                rewards.append(reward)
                done = terminated or truncated
            targets.append(np.array(rewards) if reward_weights
                           else _reference_rtg(np.array(rewards), 0.99))
            if per_step_rewards:
                returns.extend(rewards)
            else:
                returns.append(float(_reference_rtg(np.array(rewards), 0.99)[0])
                               if discounted_record else float(np.sum(rewards)))
            batch_returns.append(returns[-1])
            if not no_reset:
                obs, _ = env.reset()
        states = torch.as_tensor(np.array(observations), dtype=torch.float32)
        targets = torch.as_tensor(np.concatenate(targets), dtype=torch.float32)
        values = baseline(states).squeeze(-1)
        w = (targets - values).detach()
        w = (w - w.mean()) / (w.std(correction=0) + 1e-8)
        lp = torch.log_softmax(policy(states), -1)
        index = torch.zeros(len(actions), dtype=torch.long) if action_zero \
            else torch.as_tensor(actions)
        lp = lp[torch.arange(len(actions)), index]
        loss = -sign * (lp * w).sum() / 5
        popt.zero_grad()
        loss.backward()
        if step:
            popt.step()
        bl = ((targets - values) ** 2).mean()
        bopt.zero_grad()
        bl.backward()
        bopt.step()
    if return_baseline:
        return baseline, returns
    return policy, (batch_returns if last_batch else returns)


def _variant(**flags):
    def train_reinforce(n_episodes=300, seed=0):
        with warnings.catch_warnings():  # no_reset steps a finished CartPole: gymnasium warns
            warnings.simplefilter("ignore", UserWarning)
            return _train(n_episodes, seed, **flags)
    return train_reinforce


def train_other_way(n_episodes=300, seed=0):
    """Right: Categorical log-probs, F.mse_loss, returns to go by a reversed cumsum."""
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    env = gym.make("CartPole-v1")
    policy = mlp([4, 32, 2], activation=torch.nn.Tanh)
    baseline = mlp([4, 32, 1], activation=torch.nn.Tanh)
    popt = torch.optim.Adam(policy.parameters(), lr=0.01)
    bopt = torch.optim.Adam(baseline.parameters(), lr=0.01)
    history = []
    first = True
    for start in range(0, n_episodes, 5):
        episodes = []
        for _ in range(min(5, n_episodes - start)):
            obs, _ = env.reset(seed=seed) if first else env.reset()
            first = False
            states, acts, rews = [], [], []
            while True:
                with torch.no_grad():
                    p = torch.softmax(policy(torch.as_tensor(obs, dtype=torch.float32)), -1)
                p = p.double().numpy()
                a = int(rng.choice(2, p=p / p.sum()))
                states.append(obs)
                acts.append(a)
                obs, r, term, trunc, _ = env.step(a)
                rews.append(r)
                if term or trunc:
                    break
            discounts = 0.99 ** np.arange(len(rews))
            g = np.cumsum((np.array(rews) * discounts)[::-1])[::-1] / discounts
            episodes.append((states, acts, g))
            history.append(float(len(rews)))
        s = torch.as_tensor(np.concatenate([e[0] for e in episodes]), dtype=torch.float32)
        a = torch.as_tensor(np.concatenate([e[1] for e in episodes]))
        g = torch.as_tensor(np.concatenate([e[2] for e in episodes]), dtype=torch.float32)
        v = baseline(s).squeeze(1)
        adv = (g - v).detach()
        adv = (adv - adv.mean()) / (adv.std(unbiased=False) + 1e-8)
        log_probs = torch.distributions.Categorical(logits=policy(s)).log_prob(a)
        popt.zero_grad()
        (-(log_probs * adv).sum() / len(episodes)).backward()
        popt.step()
        bopt.zero_grad()
        torch.nn.functional.mse_loss(v, g).backward()
        bopt.step()
    return policy, history


WRONG = [
    ("08.returns_to_go", "returns stored in reverse order", rtg_reversed),
    ("08.returns_to_go", "the total return G_0 for every step", rtg_total_for_every_step),
    ("08.returns_to_go", "off by one: G_(t+1) instead of G_t", rtg_off_by_one),
    ("08.returns_to_go", "accumulates in the rewards array itself", rtg_in_place),
    ("08.returns_to_go", "ignores gamma", rtg_ignores_gamma),
    ("08.returns_to_go", "discounts the past rewards instead of the future",
     rtg_forward_discount),
    ("08.normalize_returns", "sample std (ddof=1): NaN for one step", norm_sample_std),
    ("08.normalize_returns", "no 1e-8: NaN when all returns are equal", norm_no_epsilon),
    ("08.normalize_returns", "subtracts the mean only", norm_mean_only),
    ("08.normalize_returns", "divides by the std only", norm_std_only),
    ("08.normalize_returns", "torch.std (n - 1)", norm_torch_std),
    ("08.reinforce_loss", "wrong sign", loss_wrong_sign),
    ("08.reinforce_loss", "mean over steps instead of the sum", loss_mean),
    ("08.reinforce_loss", "no detach on the weights", loss_no_detach),
    ("08.reinforce_loss", "returns a float (.item())", loss_item),
    ("08.reinforce_loss", "computed in numpy", loss_through_numpy),
    ("08.reinforce_loss", "detaches the log-probabilities", loss_detaches_log_probs),
    ("08.train_reinforce", "ascends the loss (sign flipped)", _variant(sign=-1.0)),
    ("08.train_reinforce", "never calls optimizer.step()", _variant(step=False)),
    ("08.train_reinforce", "log-probabilities of action 0, not of the action taken",
     _variant(action_zero=True)),
    ("08.train_reinforce", "returns only the last batch's returns", _variant(last_batch=True)),
    ("08.train_reinforce", "weights from the rewards, not the returns to go",
     _variant(reward_weights=True)),
]

RIGHT = [
    ("08.returns_to_go", "a discount matrix", rtg_matrix),
    ("08.normalize_returns", "mean and std by hand", norm_by_hand),
    ("08.reinforce_loss", "a dot product", loss_dot),
    ("08.train_reinforce", "Categorical, F.mse_loss, cumsum returns", train_other_way),
]


# --- more first attempts, written from the exercise text alone ---------------------------------

def rtg_discounts_its_own_reward(rewards, gamma):  # G_t = gamma (r_t + G_(t+1))
    out, running = np.zeros(len(rewards)), 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = gamma * (rewards[t] + running)
        out[t] = running
    return out


def rtg_discount_from_the_episode_start(rewards, gamma):  # sum_k>=t gamma^k r_k, not gamma^(k-t)
    rewards = np.asarray(rewards, float)
    discounted = rewards * gamma ** np.arange(len(rewards))
    return np.cumsum(discounted[::-1])[::-1].copy()


def rtg_loop_stops_before_step_zero(rewards, gamma):  # range(len - 1, 0, -1): G_0 stays 0
    out, running = np.zeros(len(rewards)), 0.0
    for t in range(len(rewards) - 1, 0, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def rtg_forgets_return(rewards, gamma):
    out, running = np.zeros(len(rewards)), 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running


def norm_by_variance(x):
    x = np.asarray(x, float)
    return (x - x.mean()) / (x.var() + 1e-8)


def norm_epsilon_outside(x):  # (x - mean) / std + 1e-8: NaN for one step
    x = np.asarray(x, float)
    with np.errstate(all="ignore"):
        return (x - x.mean()) / x.std() + 1e-8


def norm_min_max(x):
    x = np.asarray(x, float)
    return (x - x.min()) / (x.max() - x.min() + 1e-8)


def norm_in_place_no_return(x):
    x -= x.mean()
    x /= x.std() + 1e-8


def norm_median(x):  # the median for the centre
    x = np.asarray(x, float)
    return (x - np.median(x)) / (x.std() + 1e-8)


def loss_of_probabilities(log_probs, weights):  # exp: the probabilities, not their logs
    return -(torch.exp(log_probs) * weights.detach()).sum()


def loss_product_of_sums(log_probs, weights):
    return -log_probs.sum() * weights.detach().sum()


def loss_keepdim(log_probs, weights):  # shape (1,), not a scalar
    return -(log_probs * weights.detach()).sum(dim=0, keepdim=True)


def loss_under_no_grad(log_probs, weights):  # "the weights are constants": no_grad for all
    with torch.no_grad():
        return -(log_probs * weights).sum()


WRONG += [
    ("08.returns_to_go", "gamma times its own reward too", rtg_discounts_its_own_reward),
    ("08.returns_to_go", "discounted from the episode's start",
     rtg_discount_from_the_episode_start),
    ("08.returns_to_go", "the loop stops before step 0", rtg_loop_stops_before_step_zero),
    ("08.returns_to_go", "forgets to return the array", rtg_forgets_return),
    ("08.normalize_returns", "divides by the variance", norm_by_variance),
    ("08.normalize_returns", "1e-8 added after the division", norm_epsilon_outside),
    ("08.normalize_returns", "min-max scaling", norm_min_max),
    ("08.normalize_returns", "in place, returns None", norm_in_place_no_return),
    ("08.normalize_returns", "the median for the centre", norm_median),
    ("08.reinforce_loss", "exp(log_probs): probabilities times weights", loss_of_probabilities),
    ("08.reinforce_loss", "sum of log-probs times sum of weights", loss_product_of_sums),
    ("08.reinforce_loss", "shape (1,) from keepdim", loss_keepdim),
    ("08.reinforce_loss", "the whole loss under torch.no_grad()", loss_under_no_grad),
    ("08.train_reinforce", "always full batches of 5 (7 episodes asked, 10 run)",
     _variant(full_batches=True)),
    ("08.train_reinforce", "records the discounted return G_0", _variant(discounted_record=True)),
    ("08.train_reinforce", "no reset between episodes", _variant(no_reset=True)),
    ("08.train_reinforce", "returns every step's reward", _variant(per_step_rewards=True)),
    ("08.train_reinforce", "returns the baseline network", _variant(return_baseline=True)),
]
