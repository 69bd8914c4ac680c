"""Exercise 09: wrong and right dqn_targets, sample_batch, dqn_loss, train_dqn."""

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F

import rlcourse.envs  # noqa: F401
from rlcourse.deep.nets import mlp


def t_no_mask(r, q, done, gamma):
    return np.asarray(r, float) + gamma * np.max(q, axis=1)


def t_inverted_mask(r, q, done, gamma):
    return np.asarray(r, float) + gamma * np.asarray(done, float) * np.max(q, axis=1)


def t_mean(r, q, done, gamma):
    return np.asarray(r, float) + gamma * (1 - np.asarray(done, float)) * np.mean(q, axis=1)


def t_axis0(r, q, done, gamma):
    return np.asarray(r, float) + gamma * (1 - np.asarray(done, float)) * np.max(q, axis=0)[:len(r)]


def t_min(r, q, done, gamma):
    return np.asarray(r, float) + gamma * (1 - np.asarray(done, float)) * np.min(q, axis=1)


def t_where(r, q, done, gamma):
    return np.where(done, r, np.asarray(r, float) + gamma * np.asarray(q).max(1))


def s_whole_capacity(buffer, size, batch_size, rng):
    i = rng.integers(0, len(buffer["rewards"]), batch_size)
    return {k: v[i] for k, v in buffer.items()}


def s_index_per_key(buffer, size, batch_size, rng):
    return {k: v[rng.integers(0, size, batch_size)] for k, v in buffer.items()}


def s_global_random(buffer, size, batch_size, rng):
    i = np.random.randint(0, size, batch_size)
    return {k: v[i] for k, v in buffer.items()}


def s_without_replacement(buffer, size, batch_size, rng):
    i = rng.choice(size, batch_size, replace=False)
    return {k: v[i] for k, v in buffer.items()}


def s_first_rows(buffer, size, batch_size, rng):
    i = np.arange(batch_size) % size
    return {k: v[i] for k, v in buffer.items()}


def s_own_generator(buffer, size, batch_size, rng):
    i = np.random.default_rng(0).integers(0, size, batch_size)
    return {k: v[i] for k, v in buffer.items()}


def s_choice(buffer, size, batch_size, rng):
    i = rng.choice(size, size=batch_size, replace=True)
    return {k: np.take(v, i, axis=0) for k, v in buffer.items()}


def _y(net, batch, gamma, mask=True):
    next_q = net(batch["next_obs"]).max(1).values
    return batch["rewards"] + gamma * ((1 - batch["terminated"]) if mask else 1.0) * next_q


def _q(q_net, batch):
    return q_net(batch["obs"]).gather(1, batch["actions"].long()[:, None]).squeeze(1)


def l_online_targets(q_net, target_net, batch, gamma):
    with torch.no_grad():
        y = _y(q_net, batch, gamma)
    return ((_q(q_net, batch) - y) ** 2).mean()


def l_no_mask(q_net, target_net, batch, gamma):
    with torch.no_grad():
        y = _y(target_net, batch, gamma, mask=False)
    return ((_q(q_net, batch) - y) ** 2).mean()


def l_broadcast(q_net, target_net, batch, gamma):
    with torch.no_grad():
        y = _y(target_net, batch, gamma)
    q = q_net(batch["obs"]).gather(1, batch["actions"].long()[:, None])
    return ((q - y) ** 2).mean()


def l_no_detach(q_net, target_net, batch, gamma):
    return ((_q(q_net, batch) - _y(target_net, batch, gamma)) ** 2).mean()


def l_max_not_taken(q_net, target_net, batch, gamma):
    with torch.no_grad():
        y = _y(target_net, batch, gamma)
    return ((q_net(batch["obs"]).max(1).values - y) ** 2).mean()


def l_item(q_net, target_net, batch, gamma):
    with torch.no_grad():
        y = _y(target_net, batch, gamma)
    return torch.tensor(((_q(q_net, batch) - y) ** 2).mean().item())


def l_mse(q_net, target_net, batch, gamma):
    q = q_net(batch["obs"])[torch.arange(len(batch["actions"])), batch["actions"].long()]
    y = _y(target_net, batch, gamma).detach()
    return F.mse_loss(q, y)


def _train(total_steps=3000, seed=0, store_done=False, stale_obs=False, no_mask=False,
           late_action=False, pair=False, never_sync=False, row_late=False, reseed=False,
           reset_on_terminated_only=False, one_hot_store=False):
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    env = gym.make("rlcourse/GridWorld-v0", max_episode_steps=20)
    eye = np.eye(16, dtype=np.float32)
    q_net, target_net = mlp([16, 32, 4]), mlp([16, 32, 4])
    target_net.load_state_dict(q_net.state_dict())
    opt = torch.optim.Adam(q_net.parameters(), lr=1e-3)
    B = {"obs": np.zeros(total_steps, np.int64), "actions": np.zeros(total_steps, np.int64),
         "rewards": np.zeros(total_steps), "next_obs": np.zeros(total_steps, np.int64),
         "terminated": np.zeros(total_steps, bool)}
    obs, _ = env.reset(seed=seed)
    previous = 0
    for t in range(total_steps):
        eps = max(0.05, 1.0 - 0.95 * t / (total_steps // 2))
        if rng.random() < eps:
            a = int(rng.integers(4))
        else:
            with torch.no_grad():
                a = int(q_net(torch.from_numpy(eye[obs])).argmax())
        nobs, r, term, trunc, _ = env.step(a)
        stored = previous if late_action else a
        previous = a
        row = min(t + 1, total_steps - 1) if row_late else t
        for k, v in zip(B, (obs, stored, r, nobs, (term or trunc) if store_done else term)):
            B[k][row] = v
        if term or (trunc and not reset_on_terminated_only):
            obs = env.reset(seed=seed if reseed else None)[0]
        elif not stale_obs:
            obs = nobs
        if t >= 200:
            i = rng.integers(0, t + 1, 32)
            o, no = torch.from_numpy(eye[B["obs"][i]]), torch.from_numpy(eye[B["next_obs"][i]])
            with torch.no_grad():
                mask = 1.0 if no_mask else (1 - torch.as_tensor(B["terminated"][i], dtype=torch.float32))
                y = torch.as_tensor(B["rewards"][i], dtype=torch.float32) + mask * target_net(no).max(1).values
            q = q_net(o).gather(1, torch.from_numpy(B["actions"][i])[:, None]).squeeze(1)
            loss = ((q - y) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        if t % 100 == 0 and not never_sync:
            target_net.load_state_dict(q_net.state_dict())
    if one_hot_store:
        B = dict(B, obs=eye[B["obs"]], next_obs=eye[B["next_obs"]])
    return (q_net, target_net) if pair else (q_net, B)


def _variant(**flags):
    def train_dqn(total_steps=3000, seed=0):
        return _train(total_steps, seed, **flags)
    return train_dqn


WRONG = [
    ("09.dqn_targets", "no terminal mask", t_no_mask),
    ("09.dqn_targets", "mask inverted", t_inverted_mask),
    ("09.dqn_targets", "mean over actions", t_mean),
    ("09.dqn_targets", "max over the batch axis", t_axis0),
    ("09.dqn_targets", "min instead of max", t_min),
    ("09.sample_batch", "draws from the whole capacity", s_whole_capacity),
    ("09.sample_batch", "new indices for every key", s_index_per_key),
    ("09.sample_batch", "global np.random", s_global_random),
    ("09.sample_batch", "without replacement", s_without_replacement),
    ("09.sample_batch", "the first rows, no randomness", s_first_rows),
    ("09.sample_batch", "its own generator, seeded inside", s_own_generator),
    ("09.dqn_loss", "targets from q_net (target network not used)", l_online_targets),
    ("09.dqn_loss", "terminal masking forgotten", l_no_mask),
    ("09.dqn_loss", "(N, 1) against (N,) broadcasting", l_broadcast),
    ("09.dqn_loss", "targets not detached", l_no_detach),
    ("09.dqn_loss", "max_a Q(s, a) instead of the action taken", l_max_not_taken),
    ("09.dqn_loss", "a float through .item()", l_item),
    ("09.train_dqn", "truncation stored as terminal", _variant(store_done=True)),
    ("09.train_dqn", "obs never advanced to next_obs", _variant(stale_obs=True)),
    ("09.train_dqn", "terminal masking forgotten in the update", _variant(no_mask=True)),
    ("09.train_dqn", "stores the previous step's action", _variant(late_action=True)),
    ("09.train_dqn", "returns the two networks instead of the buffer", _variant(pair=True)),
]

RIGHT = [
    ("09.dqn_targets", "np.where", t_where),
    ("09.sample_batch", "rng.choice with replacement, np.take", s_choice),
    ("09.dqn_loss", "fancy indexing and F.mse_loss", l_mse),
    ("09.train_dqn", "the loop written with flags off", _variant()),
]


# --- more first attempts, written from the exercise text alone ---------------------------------

def t_no_gamma(r, q, done, gamma):
    return np.asarray(r, float) + (1 - np.asarray(done, float)) * np.max(q, axis=1)


def t_mask_on_the_reward_too(r, q, done, gamma):  # a terminal target of 0
    return (1 - np.asarray(done, float)) * (np.asarray(r, float) + gamma * np.max(q, axis=1))


def t_bool_minus(r, q, done, gamma):  # right: 1 - a bool array is an int array
    return r + gamma * (1 - done) * q.max(axis=1)


def t_keepdims(r, q, done, gamma):  # (N,) + (N, 1): an N x N table of targets
    return np.asarray(r, float) + gamma * (1 - np.asarray(done, float)) * \
        np.max(q, axis=1, keepdims=True)


def t_global_max(r, q, done, gamma):
    return np.asarray(r, float) + gamma * (1 - np.asarray(done, float)) * np.max(q)


def t_argmax(r, q, done, gamma):  # the index of the best action, not its value
    return np.asarray(r, float) + gamma * (1 - np.asarray(done, float)) * np.argmax(q, axis=1)


def s_last_row_never(buffer, size, batch_size, rng):  # integers(0, size - 1): high is exclusive
    i = rng.integers(0, max(size - 1, 1), batch_size)
    return {k: v[i] for k, v in buffer.items()}


def s_one_to_size(buffer, size, batch_size, rng):  # rows 1 .. size
    i = rng.integers(1, size + 1, batch_size)
    return {k: v[i] for k, v in buffer.items()}


def s_float_indices(buffer, size, batch_size, rng):  # floor of rng.random() * size
    i = (rng.random(batch_size) * (size - 1)).round().astype(int)
    return {k: v[i] for k, v in buffer.items()}


def s_forgets_terminated(buffer, size, batch_size, rng):
    i = rng.integers(0, size, batch_size)
    return {k: buffer[k][i] for k in ("obs", "actions", "rewards", "next_obs")}


def s_size_rows(buffer, size, batch_size, rng):  # size where batch_size belongs
    i = rng.integers(0, size, size)
    return {k: v[i] for k, v in buffer.items()}


def l_huber(q_net, target_net, batch, gamma):  # the Nature paper's clipped error
    with torch.no_grad():
        y = _y(target_net, batch, gamma)
    return F.smooth_l1_loss(_q(q_net, batch), y)


def l_sum(q_net, target_net, batch, gamma):
    with torch.no_grad():
        y = _y(target_net, batch, gamma)
    return ((_q(q_net, batch) - y) ** 2).sum()


def l_targets_of_obs(q_net, target_net, batch, gamma):  # target_net(obs), not next_obs
    with torch.no_grad():
        y = batch["rewards"] + gamma * (1 - batch["terminated"]) * \
            target_net(batch["obs"]).max(1).values
    return ((_q(q_net, batch) - y) ** 2).mean()


def l_double_dqn(q_net, target_net, batch, gamma):  # argmax from q_net
    with torch.no_grad():
        best = q_net(batch["next_obs"]).argmax(1, keepdim=True)
        next_q = target_net(batch["next_obs"]).gather(1, best).squeeze(1)
        y = batch["rewards"] + gamma * (1 - batch["terminated"]) * next_q
    return ((_q(q_net, batch) - y) ** 2).mean()


def l_no_gamma(q_net, target_net, batch, gamma):
    with torch.no_grad():
        y = _y(target_net, batch, 1.0)
    return ((_q(q_net, batch) - y) ** 2).mean()


WRONG += [
    ("09.dqn_targets", "no gamma", t_no_gamma),
    ("09.dqn_targets", "the mask on the reward too", t_mask_on_the_reward_too),
    ("09.dqn_targets", "max with keepdims: (N, 1) broadcast against (N,)", t_keepdims),
    ("09.dqn_targets", "one max over the whole batch", t_global_max),
    ("09.dqn_targets", "argmax: the index of the best action", t_argmax),
    ("09.sample_batch", "rng.integers(0, size - 1): the last row never drawn", s_last_row_never),
    ("09.sample_batch", "rows 1 to size", s_one_to_size),
    ("09.sample_batch", "rounded rng.random() * (size - 1)", s_float_indices),
    ("09.sample_batch", "forgets the terminated key", s_forgets_terminated),
    ("09.sample_batch", "size rows instead of batch_size", s_size_rows),
    ("09.dqn_loss", "Huber loss instead of the squared error", l_huber),
    ("09.dqn_loss", "sum instead of mean", l_sum),
    ("09.dqn_loss", "targets from target_net(obs)", l_targets_of_obs),
    ("09.dqn_loss", "double DQN's target", l_double_dqn),
    ("09.dqn_loss", "gamma ignored", l_no_gamma),
    ("09.train_dqn", "each transition stored one row late", _variant(row_late=True)),
    ("09.train_dqn", "resets with the seed every episode", _variant(reseed=True)),
    ("09.train_dqn", "resets only after terminated", _variant(reset_on_terminated_only=True)),
    ("09.train_dqn", "one-hot vectors stored in obs", _variant(one_hot_store=True)),
    ("09.train_dqn", "the target network is never updated", _variant(never_sync=True)),
]

RIGHT += [
    ("09.dqn_targets", "1 - terminated on the bool array itself", t_bool_minus),
]
