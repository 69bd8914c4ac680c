"""Exercise 10: wrong and right n_step_advantages, actor_critic_losses, train_a2c."""

import warnings

import gymnasium as gym
import numpy as np
import torch

from rlcourse.deep.nets import mlp


def _returns(rewards, last_value, terminated, gamma, cross=False, no_last=False, late=False):
    out, G = np.zeros(len(rewards)), (0.0 if no_last else last_value)
    for t in reversed(range(len(rewards))):
        if late:
            G = rewards[t] + gamma * G
            if terminated[t]:
                G = 0.0
        else:
            if terminated[t] and not cross:
                G = 0.0
            G = rewards[t] + gamma * G
        out[t] = G
    return out


def a_returns_only(r, v, last, term, gamma):
    return _returns(r, last, term, gamma)


def a_crosses_terminal(r, v, last, term, gamma):
    return _returns(r, last, term, gamma, cross=True) - np.asarray(v)


def a_ignores_last_value(r, v, last, term, gamma):
    return _returns(r, last, term, gamma, no_last=True) - np.asarray(v)


def a_zeroes_after_adding(r, v, last, term, gamma):
    return _returns(r, last, term, gamma, late=True) - np.asarray(v)


def a_forward(r, v, last, term, gamma):
    out, G = np.zeros(len(r)), 0.0
    for t in range(len(r)):
        G = r[t] + gamma * G
        out[t] = G
    return out - np.asarray(v)


def a_td_errors(r, v, last, term, gamma):
    v = np.asarray(v, float)
    nxt = np.append(v[1:], last) * (1 - np.asarray(term, float))
    return np.asarray(r) + gamma * nxt - v


def a_other_way(r, v, last, term, gamma):
    G, out = float(last), []
    for reward, done in zip(r[::-1], term[::-1]):
        G = reward + gamma * G * (not done)
        out.append(G)
    return np.array(out[::-1]) - np.asarray(v, float)


def _lp(logits, actions):
    log_probs = torch.log_softmax(logits, -1)
    return log_probs, log_probs[torch.arange(len(actions)), actions.long()]


def c_no_detach(logits, actions, adv, ret, values):
    lp, ch = _lp(logits, actions)
    return -(adv * ch).mean(), ((ret - values) ** 2).mean(), -(lp.exp() * lp).sum(-1).mean()


def c_wrong_sign(logits, actions, adv, ret, values):
    lp, ch = _lp(logits, actions)
    return (adv.detach() * ch).mean(), ((ret - values) ** 2).mean(), \
        -(lp.exp() * lp).sum(-1).mean()


def c_abs_value(logits, actions, adv, ret, values):
    lp, ch = _lp(logits, actions)
    return -(adv.detach() * ch).mean(), (ret - values).abs().mean(), \
        -(lp.exp() * lp).sum(-1).mean()


def c_entropy_sum(logits, actions, adv, ret, values):
    lp, ch = _lp(logits, actions)
    return -(adv.detach() * ch).mean(), ((ret - values) ** 2).mean(), -(lp.exp() * lp).sum()


def c_probs_not_logs(logits, actions, adv, ret, values):
    lp, _ = _lp(logits, actions)
    p = torch.softmax(logits, -1)[torch.arange(len(actions)), actions.long()]
    return -(adv.detach() * p).mean(), ((ret - values) ** 2).mean(), \
        -(lp.exp() * lp).sum(-1).mean()


def c_value_detached(logits, actions, adv, ret, values):
    lp, ch = _lp(logits, actions)
    return -(adv.detach() * ch).mean(), ((ret - values.detach()) ** 2).mean(), \
        -(lp.exp() * lp).sum(-1).mean()


def c_categorical(logits, actions, adv, ret, values):
    d = torch.distributions.Categorical(logits=logits)
    return (-(adv.detach() * d.log_prob(actions)).mean(),
            torch.nn.functional.mse_loss(values, ret.detach()), d.entropy().mean())


def _train(total_steps=25000, seed=0, sign=1.0, step=True, action_zero=False,
           give_critic=False, no_returns=False, keep_total=False, count_rollouts=False,
           no_reset=False, per_step=False, per_rollout=False):
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    env = gym.make("CartPole-v1")
    actor = mlp([4, 32, 2], activation=torch.nn.Tanh)
    critic = mlp([4, 32, 1], activation=torch.nn.Tanh)
    params = [*actor.parameters(), *critic.parameters()]
    opt = torch.optim.Adam(params, lr=3e-3)
    obs, _ = env.reset(seed=seed)
    steps, ep, history = 0, 0.0, []
    while steps < total_steps:
        O, A, R, D = [], [], [], []
        term = trunc = False
        while len(A) < 32 and steps < total_steps:
            with torch.no_grad():
                p = torch.softmax(actor(torch.as_tensor(obs, dtype=torch.float32)), -1)
            p = p.double().numpy()
            a = int(rng.choice(2, p=p / p.sum()))
            O.append(obs)
            A.append(a)
            obs, r, term, trunc, _ = env.step(a)
            R.append(r)
            D.append(term)
            steps += 0 if count_rollouts else 1
            ep += r
            if term or trunc:
                break
        steps += 1 if count_rollouts else 0
        with torch.no_grad():
            last = 0.0 if term else float(critic(torch.as_tensor(obs, dtype=torch.float32))[0])
        if per_step:
            history.extend(R)
        if per_rollout:
            history.append(float(sum(R)))
        if term or trunc:
            if not (no_returns or per_step or per_rollout):
                history.append(ep)
            if not keep_total:
                ep = 0.0
            if not no_reset:
                obs, _ = env.reset()
        s = torch.as_tensor(np.array(O), dtype=torch.float32)
        logits, values = actor(s), critic(s).squeeze(-1)
        adv = torch.as_tensor(a_other_way(R, values.detach().numpy(), last, D, 0.99),
                              dtype=torch.float32)
        ret = adv + values.detach()
        index = torch.zeros(len(A), dtype=torch.long) if action_zero else torch.as_tensor(A)
        lp = torch.log_softmax(logits, -1)
        ch = lp[torch.arange(len(A)), index]
        loss = -sign * (adv * ch).mean() + 0.5 * ((ret - values) ** 2).mean() \
            + 0.01 * (lp.exp() * lp).sum(-1).mean()
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 0.5)
        if step:
            opt.step()
    return (critic if give_critic else actor), history


def _variant(**flags):
    def train_a2c(total_steps=25000, seed=0):
        with warnings.catch_warnings():  # no_reset steps a finished CartPole: gymnasium warns
            warnings.simplefilter("ignore", UserWarning)
            return _train(total_steps, seed, **flags)
    return train_a2c


WRONG = [
    ("10.n_step_advantages", "returns G_t, not G_t - V(s_t)", a_returns_only),
    ("10.n_step_advantages", "bootstraps across a terminal step", a_crosses_terminal),
    ("10.n_step_advantages", "ignores last_value", a_ignores_last_value),
    ("10.n_step_advantages", "zeroes the return after the terminal reward",
     a_zeroes_after_adding),
    ("10.n_step_advantages", "accumulates forwards", a_forward),
    ("10.n_step_advantages", "one-step TD errors instead of n-step", a_td_errors),
    ("10.actor_critic_losses", "advantage not detached", c_no_detach),
    ("10.actor_critic_losses", "policy loss with the wrong sign", c_wrong_sign),
    ("10.actor_critic_losses", "absolute error for the critic", c_abs_value),
    ("10.actor_critic_losses", "entropy summed over states", c_entropy_sum),
    ("10.actor_critic_losses", "probabilities instead of log-probabilities", c_probs_not_logs),
    ("10.actor_critic_losses", "value loss detached from the critic", c_value_detached),
    ("10.train_a2c", "ascends the policy loss", _variant(sign=-1.0)),
    ("10.train_a2c", "never calls optimizer.step()", _variant(step=False)),
    ("10.train_a2c", "log-probabilities of action 0", _variant(action_zero=True)),
    ("10.train_a2c", "returns the critic instead of the actor", _variant(give_critic=True)),
    ("10.train_a2c", "never records the episodes' returns", _variant(no_returns=True)),
]

RIGHT = [
    ("10.n_step_advantages", "a loop over reversed pairs", a_other_way),
    ("10.actor_critic_losses", "torch.distributions.Categorical and F.mse_loss", c_categorical),
    ("10.train_a2c", "the loop written with flags off", _variant()),
]


# --- more first attempts, written from the exercise text alone ---------------------------------

def a_mask_of_the_next_step(r, v, last, term, gamma):  # terminated[t + 1] cuts G_t
    out, G = np.zeros(len(r)), float(last)
    for t in reversed(range(len(r))):
        cut = term[t + 1] if t + 1 < len(r) else False
        G = r[t] + gamma * (0.0 if cut else G)
        out[t] = G
    return out - np.asarray(v, float)


def a_minus_the_next_value(r, v, last, term, gamma):  # G_t - V(s_(t+1))
    v = np.asarray(v, float)
    return _returns(r, last, term, gamma) - np.append(v[1:], last)


def a_stored_reversed(r, v, last, term, gamma):
    G, out = float(last), []
    for t in reversed(range(len(r))):
        G = r[t] + gamma * (0.0 if term[t] else G)
        out.append(G)
    return np.array(out) - np.asarray(v, float)


def a_normalised(r, v, last, term, gamma):  # PPO's advantage normalisation
    a = _returns(r, last, term, gamma) - np.asarray(v, float)
    return (a - a.mean()) / (a.std() + 1e-8)


def a_terminal_restarts_from_last_value(r, v, last, term, gamma):  # G = last_value at an end
    out, G = np.zeros(len(r)), float(last)
    for t in reversed(range(len(r))):
        if term[t]:
            G = float(last)
        G = r[t] + gamma * G
        out[t] = G
    return out - np.asarray(v, float)


def c_log_of_softmax(logits, actions, adv, ret, values):  # log(0) = -inf at large logits
    p = torch.softmax(logits, -1)
    lp = torch.log(p)
    ch = lp[torch.arange(len(actions)), actions.long()]
    return -(adv.detach() * ch).mean(), ((ret - values) ** 2).mean(), -(p * lp).sum(-1).mean()


def c_entropy_sign(logits, actions, adv, ret, values):  # sum p log p: minus the entropy
    lp, ch = _lp(logits, actions)
    return -(adv.detach() * ch).mean(), ((ret - values) ** 2).mean(), (lp.exp() * lp).sum(-1).mean()


def c_entropy_of_the_chosen_actions(logits, actions, adv, ret, values):
    lp, ch = _lp(logits, actions)
    return -(adv.detach() * ch).mean(), ((ret - values) ** 2).mean(), -ch.mean()


def c_policy_sum(logits, actions, adv, ret, values):
    lp, ch = _lp(logits, actions)
    return -(adv.detach() * ch).sum(), ((ret - values) ** 2).mean(), \
        -(lp.exp() * lp).sum(-1).mean()


def c_half_value(logits, actions, adv, ret, values):  # 0.5 (G - V)^2, the 0.5 of vf_coef twice
    lp, ch = _lp(logits, actions)
    return -(adv.detach() * ch).mean(), 0.5 * ((ret - values) ** 2).mean(), \
        -(lp.exp() * lp).sum(-1).mean()


WRONG += [
    ("10.n_step_advantages", "the next step's terminated flag", a_mask_of_the_next_step),
    ("10.n_step_advantages", "G_t - V(s_(t+1))", a_minus_the_next_value),
    ("10.n_step_advantages", "stored in reverse order", a_stored_reversed),
    ("10.n_step_advantages", "advantages normalised", a_normalised),
    ("10.n_step_advantages", "restarts from last_value at a terminal step",
     a_terminal_restarts_from_last_value),
    ("10.actor_critic_losses", "log(softmax): NaN at large logits", c_log_of_softmax),
    ("10.actor_critic_losses", "entropy with the wrong sign", c_entropy_sign),
    ("10.actor_critic_losses", "entropy of the chosen actions only",
     c_entropy_of_the_chosen_actions),
    ("10.actor_critic_losses", "policy loss summed over the batch", c_policy_sum),
    ("10.actor_critic_losses", "0.5 in the value loss", c_half_value),
    ("10.train_a2c", "the episode's total is never reset", _variant(keep_total=True)),
    ("10.train_a2c", "counts rollouts, not steps", _variant(count_rollouts=True)),
    ("10.train_a2c", "no reset after an episode ends", _variant(no_reset=True)),
    ("10.train_a2c", "records every step's reward", _variant(per_step=True)),
    ("10.train_a2c", "records each rollout's rewards, pieces of episodes",
     _variant(per_rollout=True)),
]
