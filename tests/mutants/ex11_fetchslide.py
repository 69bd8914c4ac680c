"""Exercise 11: wrong and right her_future, critic_loss, actor_loss, train_her."""

import numpy as np
import torch
import torch.nn.functional as F


def _her(ag, g, t, u1, u2, replay_k=4, threshold=0.05, index=None, reward_at=1,
         reward_goal="new", relabel_if=None, in_place=False):
    T = len(g)
    goals = g[t] if in_place else g[t].copy()
    relabel = (u1 < 1 - 1 / (1 + replay_k)) if relabel_if is None else relabel_if(u1, replay_k)
    future = t + 1 + np.floor(u2 * (T - t)).astype(int) if index is None else index(t, u2, T)
    goals[relabel] = ag[future[relabel]]
    if in_place:
        g[t] = goals
    target = goals if reward_goal == "new" else g[t]
    d = np.linalg.norm(ag[t + reward_at] - target, axis=-1)
    return goals, -(d > threshold).astype(float)


def h_past(ag, g, t, u1, u2, replay_k=4, threshold=0.05):
    return _her(ag, g, t, u1, u2, replay_k, threshold,
                index=lambda t, u, T: np.floor(u * (t + 1)).astype(int))


def h_includes_t(ag, g, t, u1, u2, replay_k=4, threshold=0.05):
    return _her(ag, g, t, u1, u2, replay_k, threshold,
                index=lambda t, u, T: t + np.floor(u * (T - t)).astype(int))


def h_never_last(ag, g, t, u1, u2, replay_k=4, threshold=0.05):
    return _her(ag, g, t, u1, u2, replay_k, threshold,
                index=lambda t, u, T: t + 1 + np.floor(u * (T - t - 1)).astype(int))


def h_reward_before_step(ag, g, t, u1, u2, replay_k=4, threshold=0.05):
    return _her(ag, g, t, u1, u2, replay_k, threshold, reward_at=0)


def h_reward_old_goal(ag, g, t, u1, u2, replay_k=4, threshold=0.05):
    return _her(ag, g, t, u1, u2, replay_k, threshold, reward_goal="old")


def h_inverted(ag, g, t, u1, u2, replay_k=4, threshold=0.05):
    return _her(ag, g, t, u1, u2, replay_k, threshold,
                relabel_if=lambda u, k: u >= 1 - 1 / (1 + k))


def h_in_place(ag, g, t, u1, u2, replay_k=4, threshold=0.05):
    return _her(ag, g, t, u1, u2, replay_k, threshold, in_place=True)


def h_loop(ag, g, t, u1, u2, replay_k=4, threshold=0.05):
    T = len(g)
    goals, rewards = [], []
    for step, a, b in zip(np.asarray(t).tolist(), u1, u2):
        goal = ag[step + 1 + int(b * (T - step))] if a < replay_k / (1 + replay_k) else g[step]
        goals.append(np.array(goal, float))
        rewards.append(0.0 if np.linalg.norm(ag[step + 1] - goal) <= threshold else -1.0)
    return np.array(goals).reshape(len(goals), -1), np.array(rewards)


def _y(r, next_q, gamma):
    return torch.clamp(r + gamma * next_q, -1.0 / (1.0 - gamma), 0.0)


def q_no_clip(q, r, next_q, gamma):
    return ((q - (r + gamma * next_q).detach()) ** 2).mean()


def q_no_detach(q, r, next_q, gamma):
    return ((q - _y(r, next_q, gamma)) ** 2).mean()


def q_upper_clip_only(q, r, next_q, gamma):
    return ((q - torch.clamp(r + gamma * next_q, max=0.0).detach()) ** 2).mean()


def q_abs(q, r, next_q, gamma):
    return (q - _y(r, next_q, gamma).detach()).abs().mean()


def q_sum(q, r, next_q, gamma):
    return ((q - _y(r, next_q, gamma).detach()) ** 2).sum()


def q_broadcast(q, r, next_q, gamma):
    return ((q - _y(r, next_q, gamma).detach().squeeze(-1)) ** 2).mean()


def q_mse(q, r, next_q, gamma):
    with torch.no_grad():
        y = (r + gamma * next_q).clamp(min=-1.0 / (1.0 - gamma), max=0.0)
    return F.mse_loss(q, y)


def p_item(q_pi, pi, action_l2=1.0):
    return -q_pi.mean() + action_l2 * float((pi ** 2).mean().item())


def p_plus(q_pi, pi, action_l2=1.0):
    return q_pi.mean() + action_l2 * (pi ** 2).mean()


def p_sum_penalty(q_pi, pi, action_l2=1.0):
    return -q_pi.mean() + action_l2 * (pi ** 2).sum()


def p_detached_q(q_pi, pi, action_l2=1.0):
    return -q_pi.detach().mean() + action_l2 * (pi ** 2).mean()


def p_row_sum(q_pi, pi, action_l2=1.0):
    return -q_pi.mean() + action_l2 * (pi ** 2).sum(-1).mean()


def p_abs(q_pi, pi, action_l2=1.0):
    return -q_pi.mean() + action_l2 * pi.abs().mean()


def p_mean_of_squares(q_pi, pi, action_l2=1.0):
    return torch.mean(-q_pi) + action_l2 * torch.mean(pi * pi)


def _train_her(n_episodes=100, seed=0, replay_k=4, actor_sign=1.0, actor_step=True,
               successes_as_rewards=False, give_critic=False, per_step=False, episodes=None,
               goal_first=False, frozen_targets=False, critic_step=True):
    import gymnasium as gym

    import rlcourse.envs  # noqa: F401
    from rlcourse.deep.nets import mlp

    torch.set_num_threads(1)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    env = gym.make("rlcourse/PointGoal-v0")
    T = 20
    actor = mlp([4, 64, 64, 2], output_activation=torch.nn.Tanh)
    critic = mlp([6, 64, 64, 1])
    at = mlp([4, 64, 64, 2], output_activation=torch.nn.Tanh)
    ct = mlp([6, 64, 64, 1])
    at.load_state_dict(actor.state_dict())
    ct.load_state_dict(critic.state_dict())
    ao = torch.optim.Adam(actor.parameters(), lr=1e-3)
    co = torch.optim.Adam(critic.parameters(), lr=1e-3)
    X, G, A, R, X2 = [], [], [], [], []
    out = []
    cat = (lambda p, g: np.concatenate([g, p], -1)) if goal_first else \
        (lambda p, g: np.concatenate([p, g], -1))
    for ep in range(n_episodes if episodes is None else episodes(n_episodes)):
        o, _ = env.reset(seed=seed * 10_000 + ep)
        pos, goal, act = [o["achieved_goal"]], [], []
        rewards = []
        for _ in range(T):
            goal.append(o["desired_goal"])
            with torch.no_grad():
                a = actor(torch.as_tensor(cat(pos[-1], goal[-1]))).numpy()
            a = np.clip(a + 0.2 * rng.standard_normal(2), -1, 1)
            if rng.random() < 0.3:
                a = rng.uniform(-1, 1, 2)
            act.append(a)
            o, r, _, _, info = env.step(a.astype(np.float32))
            pos.append(o["achieved_goal"])
            rewards.append(r)
            if per_step:
                out.append(float(info["is_success"]))
        if not per_step:
            out.append(float(np.sum(rewards)) if successes_as_rewards
                       else float(info["is_success"]))
        pos, goal, act = np.array(pos), np.array(goal), np.array(act, np.float32)
        t = np.tile(np.arange(T), 4)
        ng, nr = h_loop(pos, goal, t, rng.random(len(t)), rng.random(len(t)), replay_k, 0.1)
        X.append(pos[t]); G.append(ng); A.append(act[t]); R.append(nr); X2.append(pos[t + 1])
        x_all = np.concatenate(X).astype(np.float32)
        g_all = np.concatenate(G).astype(np.float32)
        a_all = np.concatenate(A)
        r_all = np.concatenate(R).astype(np.float32)
        x2_all = np.concatenate(X2).astype(np.float32)
        for _ in range(10):
            i = rng.integers(0, len(r_all), 128)
            x = torch.from_numpy(cat(x_all[i], g_all[i]))
            x2 = torch.from_numpy(cat(x2_all[i], g_all[i]))
            with torch.no_grad():
                nq = ct(torch.cat([x2, at(x2)], 1))
            lq = q_mse(critic(torch.cat([x, torch.from_numpy(a_all[i])], 1)),
                       torch.from_numpy(r_all[i])[:, None], nq, 0.9)
            co.zero_grad()
            lq.backward()
            if critic_step:
                co.step()
            pi = actor(x)
            lp = actor_sign * p_mean_of_squares(critic(torch.cat([x, pi], 1)), pi, 1.0)
            ao.zero_grad()
            lp.backward()
            if actor_step:
                ao.step()
        with torch.no_grad():
            for net, tn in () if frozen_targets else ((actor, at), (critic, ct)):
                for p, q in zip(net.parameters(), tn.parameters()):
                    q.lerp_(p, 0.05)
    return (critic if give_critic else actor), out


def _variant(**flags):
    def train_her(n_episodes=100, seed=0):
        return _train_her(n_episodes, seed, **flags)
    return train_her


WRONG = [
    ("11.her_future", "'future' index drawn from the past", h_past),
    ("11.her_future", "'future' range includes t itself", h_includes_t),
    ("11.her_future", "'future' range never reaches T", h_never_last),
    ("11.her_future", "reward from the position before the step", h_reward_before_step),
    ("11.her_future", "reward for the original goal", h_reward_old_goal),
    ("11.her_future", "relabels the wrong share", h_inverted),
    ("11.her_future", "relabels desired_goals in place", h_in_place),
    ("11.critic_loss", "target not clipped", q_no_clip),
    ("11.critic_loss", "target not detached", q_no_detach),
    ("11.critic_loss", "clipped at 0 only", q_upper_clip_only),
    ("11.critic_loss", "absolute error", q_abs),
    ("11.critic_loss", "sum instead of mean", q_sum),
    ("11.critic_loss", "(N, 1) against (N,) broadcasting", q_broadcast),
    ("11.actor_loss", "action penalty through .item()", p_item),
    ("11.actor_loss", "+mean(Q)", p_plus),
    ("11.actor_loss", "penalty summed", p_sum_penalty),
    ("11.actor_loss", "q_pi detached", p_detached_q),
    ("11.actor_loss", "penalty summed over components", p_row_sum),
    ("11.actor_loss", "L1 penalty", p_abs),
    ("11.train_her", "no relabelling (replay_k = 0)", _variant(replay_k=0)),
    ("11.train_her", "ascends the actor's loss", _variant(actor_sign=-1.0)),
    ("11.train_her", "never steps the actor", _variant(actor_step=False)),
    ("11.train_her", "returns episode returns instead of successes",
     _variant(successes_as_rewards=True)),
    ("11.train_her", "returns the critic instead of the actor", _variant(give_critic=True)),
]

RIGHT = [
    ("11.her_future", "a loop over transitions", h_loop),
    ("11.critic_loss", "F.mse_loss under no_grad", q_mse),
    ("11.actor_loss", "torch.mean of -Q and of pi * pi", p_mean_of_squares),
    ("11.train_her", "lists, a loop relabelling, lerp_ targets", _variant()),
]


# --- more first attempts, written from the exercise text alone ---------------------------------

def h_original_share(ag, g, t, u1, u2, replay_k=4, threshold=0.05):  # u < 1 / (1 + k)
    return _her(ag, g, t, u1, u2, replay_k, threshold,
                relabel_if=lambda u, k: u < 1 / (1 + k))


def h_desired_goal_of_the_future(ag, g, t, u1, u2, replay_k=4, threshold=0.05):
    T = len(g)
    goals = g[t].copy()
    relabel = u1 < 1 - 1 / (1 + replay_k)
    future = t + 1 + np.floor(u2 * (T - t)).astype(int)
    goals[relabel] = g[np.minimum(future, T - 1)[relabel]]  # the goal, not where the puck got
    d = np.linalg.norm(ag[t + 1] - goals, axis=-1)
    return goals, -(d > threshold).astype(float)


def h_rounded_index(ag, g, t, u1, u2, replay_k=4, threshold=0.05):  # round, clipped to T
    return _her(ag, g, t, u1, u2, replay_k, threshold,
                index=lambda t, u, T: np.minimum(t + 1 + np.round(u * (T - t)).astype(int), T))


def h_one_norm_for_all(ag, g, t, u1, u2, replay_k=4, threshold=0.05):  # norm without axis
    T = len(g)
    goals = g[t].copy()
    relabel = u1 < 1 - 1 / (1 + replay_k)
    goals[relabel] = ag[(t + 1 + np.floor(u2 * (T - t)).astype(int))[relabel]]
    d = np.linalg.norm(ag[t + 1] - goals)
    return goals, np.full(len(t), -float(d > threshold))


def h_rewards_one_and_zero(ag, g, t, u1, u2, replay_k=4, threshold=0.05):
    goals, rewards = _her(ag, g, t, u1, u2, replay_k, threshold)
    return goals, rewards + 1.0


def h_squared_distance(ag, g, t, u1, u2, replay_k=4, threshold=0.05):
    T = len(g)
    goals = g[t].copy()
    relabel = u1 < 1 - 1 / (1 + replay_k)
    goals[relabel] = ag[(t + 1 + np.floor(u2 * (T - t)).astype(int))[relabel]]
    d2 = ((ag[t + 1] - goals) ** 2).sum(-1)  # against the threshold, not its square
    return goals, -(d2 > threshold).astype(float)


def q_lower_clip_only(q, r, next_q, gamma):
    return ((q - torch.clamp(r + gamma * next_q, min=-1.0 / (1.0 - gamma)).detach()) ** 2).mean()


def q_clips_q(q, r, next_q, gamma):  # the prediction clipped instead of the target
    return ((torch.clamp(q, -1.0 / (1.0 - gamma), 0.0) - (r + gamma * next_q).detach()) ** 2).mean()


def q_fifty_typed_in(q, r, next_q, gamma):  # FetchSlide's gamma 0.98: the range [-50, 0]
    return ((q - torch.clamp(r + gamma * next_q, -50.0, 0.0).detach()) ** 2).mean()


def q_clips_next_q(q, r, next_q, gamma):  # r + gamma clip(next_q)
    y = r + gamma * torch.clamp(next_q, -1.0 / (1.0 - gamma), 0.0)
    return ((q - y.detach()) ** 2).mean()


def q_detaches_q(q, r, next_q, gamma):
    return ((q.detach() - _y(r, next_q, gamma).detach()) ** 2).mean()


def q_rmse(q, r, next_q, gamma):
    return torch.sqrt(((q - _y(r, next_q, gamma).detach()) ** 2).mean())


def p_norm_not_squared(q_pi, pi, action_l2=1.0):
    return -q_pi.mean() + action_l2 * pi.norm(dim=-1).mean()


def p_l2_ignored(q_pi, pi, action_l2=1.0):
    return -q_pi.mean() + (pi ** 2).mean()


def p_q_sum(q_pi, pi, action_l2=1.0):
    return -q_pi.sum() + action_l2 * (pi ** 2).mean()


def p_square_of_the_mean(q_pi, pi, action_l2=1.0):
    return -q_pi.mean() + action_l2 * pi.mean() ** 2


def p_detached_pi(q_pi, pi, action_l2=1.0):
    return -q_pi.mean() + action_l2 * (pi.detach() ** 2).mean()


def p_one_mean_broadcast(q_pi, pi, action_l2=1.0):  # (N, 1) + (N, 4): the same two means
    return (-q_pi + action_l2 * pi ** 2).mean()


WRONG += [
    ("11.her_future", "relabels where u < 1 / (1 + replay_k)", h_original_share),
    ("11.her_future", "the future step's desired goal", h_desired_goal_of_the_future),
    ("11.her_future", "np.round for the future index", h_rounded_index),
    ("11.her_future", "one norm over the whole batch", h_one_norm_for_all),
    ("11.her_future", "rewards 1 and 0", h_rewards_one_and_zero),
    ("11.her_future", "squared distance against the threshold", h_squared_distance),
    ("11.critic_loss", "clipped below only", q_lower_clip_only),
    ("11.critic_loss", "q clipped instead of the target", q_clips_q),
    ("11.critic_loss", "the range [-50, 0] typed in", q_fifty_typed_in),
    ("11.critic_loss", "next_q clipped, not the target", q_clips_next_q),
    ("11.critic_loss", "q detached", q_detaches_q),
    ("11.critic_loss", "root mean square", q_rmse),
    ("11.actor_loss", "the action norm, not its square", p_norm_not_squared),
    ("11.actor_loss", "action_l2 ignored", p_l2_ignored),
    ("11.actor_loss", "-sum(Q)", p_q_sum),
    ("11.actor_loss", "the square of the mean action", p_square_of_the_mean),
    ("11.actor_loss", "pi detached in the penalty", p_detached_pi),
    ("11.train_her", "is_success of every step", _variant(per_step=True)),
    ("11.train_her", "one episode too few", _variant(episodes=lambda n: n - 1)),
    ("11.train_her", "never steps the critic", _variant(critic_step=False)),
    ("11.train_her", "(goal, position) as the actor's input", _variant(goal_first=True)),
    ("11.train_her", "target networks never updated", _variant(frozen_targets=True)),
]

RIGHT += [
    ("11.actor_loss", "one mean of -Q + action_l2 pi**2, broadcast", p_one_mean_broadcast),
]
