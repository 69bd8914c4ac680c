"""Exercise 11: hindsight relabelling and the DDPG losses behind the FetchSlide policy.

The student writes

* ``her_future(achieved_goals, desired_goals, t, u_relabel, u_future, replay_k,
  threshold)``: HER's 'future' relabelling of the transitions at steps `t` of one stored
  episode, with the uniform random numbers passed in (so the answer is exact): a transition
  is relabelled when ``u_relabel < 1 - 1 / (1 + replay_k)``, with the achieved goal at index
  ``t + 1 + floor(u_future * (T - t))``; returns the goals and the rewards
  ``-(|achieved_goals[t + 1] - goal| > threshold)``;
* ``critic_loss(q, rewards, next_q, gamma)``: the mean squared error between ``q`` and the
  fixed target ``clip(r + gamma next_q, -1 / (1 - gamma), 0)``;
* ``actor_loss(q_pi, pi, action_l2)``: ``-mean(q_pi) + action_l2 * mean(pi ** 2)``, with
  gradients through both terms;
* ``train_her(n_episodes, seed)``: DDPG+HER on ``rlcourse/PointGoal-v0`` with the pieces
  above, returning ``(actor, training successes)``; the actor without noise must reach at
  least 40% of 50 test goals.
"""

import numpy as np

from rlcourse_machinery.grading.core import Exercise, expect, expect_close
from rlcourse_machinery.grading.checks._common import as_numbers, lockstep_episodes, returned_network

EXERCISE = Exercise("11_fetchslide", "Hindsight relabelling, the DDPG losses, DDPG+HER")
EXERCISE.library_equivalents("11.her_future", "rlcourse.deep.her.relabel_future",
                             "rlcourse.deep.her.her_future_indices",
                             "rlcourse.deep.her.HERBuffer.sample")
EXERCISE.library_equivalents("11.critic_loss", "rlcourse.deep.ddpg.critic_loss",
                             "rlcourse.deep.ddpg.critic_targets")
EXERCISE.library_equivalents("11.actor_loss", "rlcourse.deep.ddpg.actor_loss")
EXERCISE.library_equivalents("11.train_her", "rlcourse.deep.ddpg.HERAgent",
                             "rlcourse.deep.ddpg.HERAgent.update",
                             "rlcourse.deep.her.relabel_future",
                             "rlcourse.deep.ddpg.critic_loss", "rlcourse.deep.ddpg.actor_loss",
                             "rlcourse.deep.point_goal_ddpg.ddpg_her")


# --- her_future -------------------------------------------------------------------------------

def _reference_her(achieved_goals, desired_goals, t, u_relabel, u_future, replay_k=4,
                   threshold=0.05):
    achieved_goals = np.asarray(achieved_goals, float)
    desired_goals = np.asarray(desired_goals, float)
    t = np.asarray(t)
    T = len(desired_goals)
    goals = desired_goals[t].copy()
    relabel = np.asarray(u_relabel) < 1.0 - 1.0 / (1.0 + replay_k)
    future = t + 1 + np.floor(np.asarray(u_future) * (T - t)).astype(int)
    goals[relabel] = achieved_goals[future[relabel]]
    distance = np.linalg.norm(achieved_goals[t + 1] - goals, axis=-1)
    return goals, -(distance > threshold).astype(float)


def _episode(rng, T):
    """A stored episode: the puck drifts in x and y, the goal stays far away."""
    steps = rng.uniform(0.0, 0.03, (T, 3)) * [1, 1, 0]
    ag = np.zeros((T + 1, 3))
    ag[0] = [1.3, 0.7, 0.41]
    ag[1:] = ag[0] + np.cumsum(steps, axis=0)
    g = np.tile([[1.8, 0.9, 0.41]], (T, 1))
    return ag.round(4), g


def _check_her(her_future, ag, g, t, u1, u2, replay_k, threshold, what):
    result = her_future(ag.copy(), g.copy(), np.array(t), np.array(u1), np.array(u2),
                        replay_k, threshold)
    expect(isinstance(result, tuple) and len(result) == 2,
           f"{what}: her_future should return a pair (goals, rewards), got {type(result)}")
    goals, rewards = result
    want_goals, want_rewards = _reference_her(ag, g, t, u1, u2, replay_k, threshold)
    expect_close(goals, want_goals, f"{what}: the goals (hint: relabel where u_relabel < "
                 f"1 - 1/(1 + replay_k) = {1 - 1 / (1 + replay_k):.2f}, with "
                 "achieved_goals[t + 1 + floor(u_future * (T - t))])", atol=1e-9)
    expect_close(rewards, want_rewards, f"{what}: the rewards (hint: they depend on where "
                 "the puck got to after the step, achieved_goals[t + 1], and on the NEW goal; "
                 "0 within the threshold, -1 farther)", atol=1e-9)


@EXERCISE.check("11.her_future", points=1)
def relabels_with_later_achieved_goals(her_future):
    """a 5-step episode: which goals change and what they become"""
    ag = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.05, 0, 0], [0.1, 0, 0], [0.2, 0, 0],
                   [0.3, 0, 0]])
    g = np.tile([[1.0, 0.0, 0.0]], (5, 1))
    _check_her(her_future, ag, g, [0, 1, 2, 4, 3, 1], [0.1, 0.9, 0.5, 0.0, 0.79, 0.2],
               [0.0, 0.5, 0.99, 0.3, 0.5, 0.4], 4, 0.05, "a 5-step episode")


@EXERCISE.check("11.her_future", points=1)
def keeps_goals_with_replay_k_zero(her_future):
    """replay_k = 0 keeps every original goal, and the rewards stay -1"""
    rng = np.random.default_rng(11)
    ag, g = _episode(rng, 10)
    t = np.arange(10)
    _check_her(her_future, ag, g, t, rng.random(10), rng.random(10), 0, 0.05,
               "replay_k = 0 (nothing is relabelled)")


@EXERCISE.check("11.her_future", points=1)
def does_not_change_its_inputs(her_future):
    """the stored episode is left unchanged"""
    ag = np.array([[0.0, 0, 0], [0.02, 0, 0], [0.04, 0, 0]])
    g = np.tile([[1.0, 0.0, 0.0]], (2, 1))
    before = g.copy()
    her_future(ag, g, np.array([0, 1]), np.array([0.0, 0.0]), np.array([0.5, 0.5]), 4, 0.05)
    expect(np.array_equal(g, before), "her_future changed desired_goals in place; copy the "
           "goals before relabelling (hint: desired_goals[t].copy())")


@EXERCISE.check("11.her_future", points=3, hidden=True)
def other_episodes(her_future):
    """random 50-step episodes, all steps, several replay_k and thresholds"""
    rng = np.random.default_rng(1111)
    for T, replay_k, threshold in [(50, 4, 0.05), (50, 8, 0.02), (7, 1, 0.05), (1, 4, 0.05)]:
        ag, g = _episode(rng, T)
        t = rng.integers(0, T, 40)
        _check_her(her_future, ag, g, t, rng.random(40), rng.random(40), replay_k, threshold,
                   f"a {T}-step episode with replay_k = {replay_k}")


# --- the DDPG losses --------------------------------------------------------------------------

def _torch():
    import torch

    return torch


def _as_float(value, what):
    torch = _torch()
    expect(isinstance(value, torch.Tensor) and value.numel() == 1,
           f"{what} should return a scalar torch tensor (so that .backward() works), got "
           f"{type(value).__name__}{'' if not hasattr(value, 'shape') else tuple(value.shape)}")
    return float(value.detach())


def _reference_critic(q, r, next_q, gamma):
    clip = 1.0 / (1.0 - gamma)
    y = np.clip(r + gamma * next_q, -clip, 0.0)
    return float(np.mean((q - y) ** 2))


def _check_critic(critic_loss, q, r, next_q, gamma, what):
    torch = _torch()
    q_t = torch.tensor(q, dtype=torch.float32, requires_grad=True)
    next_t = torch.tensor(next_q, dtype=torch.float32, requires_grad=True)
    loss = critic_loss(q_t, torch.tensor(r, dtype=torch.float32), next_t, gamma)
    got = _as_float(loss, "critic_loss")
    want = _reference_critic(np.asarray(q), np.asarray(r), np.asarray(next_q), gamma)
    expect_close(got, want, f"{what}: the critic loss (hint: y = clip(r + gamma * next_q, "
                 f"-1/(1-gamma), 0), then mean((q - y)^2))", rtol=1e-5, atol=1e-6)
    loss.backward()
    expect(next_t.grad is None or float(next_t.grad.abs().sum()) == 0.0,
           f"{what}: the gradient flows into next_q; the target must be held fixed "
           "(hint: compute it under torch.no_grad() or .detach() it)")
    expect(q_t.grad is not None, f"{what}: no gradient reaches q")


@EXERCISE.check("11.critic_loss", points=1)
def bootstraps_and_squares(critic_loss):
    """targets r + gamma * next_q inside the return range"""
    _check_critic(critic_loss, [[-3.0], [-1.0], [0.0]], [[-1.0], [0.0], [-1.0]],
                  [[-2.0], [-1.5], [-0.5]], 0.98, "three transitions")


@EXERCISE.check("11.critic_loss", points=1)
def clips_targets_to_the_return_range(critic_loss):
    """targets below -1/(1-gamma) or above 0 are clipped, the target r + gamma next_q (not
    next_q alone), with gamma 0.98 and 0.9"""
    _check_critic(critic_loss, [[-40.0], [1.0]], [[-1.0], [0.0]], [[-80.0], [5.0]], 0.98,
                  "targets outside [-50, 0]")
    _check_critic(critic_loss, [[-5.0], [-2.0]], [[0.0], [-1.0]], [[-30.0], [-2.0]], 0.9,
                  "gamma = 0.9 (the range is [-10, 0]), a target of 0 + 0.9 * -30 = -27")


@EXERCISE.check("11.critic_loss", points=2, hidden=True)
def other_batches(critic_loss):
    """random batches and discounts"""
    rng = np.random.default_rng(1112)
    for gamma in (0.9, 0.98, 0.5):
        q = rng.uniform(-30, 2, (64, 1))
        r = -rng.integers(0, 2, (64, 1)).astype(float)
        next_q = rng.uniform(-60, 5, (64, 1))
        _check_critic(critic_loss, q, r, next_q, gamma, f"64 transitions, gamma = {gamma}")


def _check_actor(actor_loss, q_pi, pi, l2, what):
    torch = _torch()
    pi_t = torch.tensor(pi, dtype=torch.float32, requires_grad=True)
    q_t = torch.tensor(q_pi, dtype=torch.float32, requires_grad=True)
    loss = actor_loss(q_t, pi_t, l2)
    got = _as_float(loss, "actor_loss")
    want = -float(np.mean(q_pi)) + l2 * float(np.mean(np.square(pi)))
    expect_close(got, want, f"{what}: the actor loss (hint: -mean(Q) + action_l2 * "
                 "mean(pi ** 2), the mean over every action component)", rtol=1e-5,
                 atol=1e-6)
    loss.backward()
    expect(q_t.grad is not None and float(q_t.grad.abs().sum()) > 0,
           f"{what}: no gradient flows through Q to the actor; do not detach q_pi")
    want_grad = 2.0 * l2 * np.asarray(pi, float) / np.asarray(pi).size
    got_grad = None if pi_t.grad is None else pi_t.grad.numpy()
    if l2 != 0.0:
        expect(got_grad is not None and float(np.abs(got_grad).sum()) > 0,
               f"{what}: the action penalty sends no gradient to the actions; it must be a "
               "torch expression of pi (no .item(), float() or numpy), or it cannot keep "
               "the actions small")
    expect(got_grad is None or np.allclose(got_grad, want_grad, rtol=1e-4, atol=1e-7),
           f"{what}: the gradient of your loss with respect to pi is not that of "
           "action_l2 * mean(pi ** 2) (the mean over every component)")


@EXERCISE.check("11.actor_loss", points=1)
def maximises_q_with_an_action_penalty(actor_loss):
    """two actions, penalty 1"""
    _check_actor(actor_loss, [[-3.0], [-1.0]], [[0.5, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0]],
                 1.0, "two actions")


@EXERCISE.check("11.actor_loss", points=1)
def no_penalty_is_minus_mean_q(actor_loss):
    """with action_l2 = 0 the loss is -mean(Q)"""
    _check_actor(actor_loss, [[-10.0], [-2.0], [-3.0]], np.full((3, 4), 0.9), 0.0,
                 "action_l2 = 0")


@EXERCISE.check("11.actor_loss", points=2, hidden=True)
def other_batches_and_penalties(actor_loss):
    """random batches and penalties"""
    rng = np.random.default_rng(1113)
    for l2 in (1.0, 0.1, 5.0):
        _check_actor(actor_loss, rng.uniform(-50, 0, (32, 1)), rng.uniform(-1, 1, (32, 4)), l2,
                     f"32 actions, action_l2 = {l2}")



# --- the training loop ------------------------------------------------------------------------

TRAIN_EPISODES = 100
TEST_GOALS = 50
REACHED = 0.4


def _success_rate(actor, seeds):
    import gymnasium as gym

    import rlcourse.envs  # noqa: F401

    torch = _torch()

    def act(observations):
        x = np.stack([np.concatenate([o["observation"], o["desired_goal"]])
                      for o in observations]).astype(np.float32)
        with torch.no_grad():
            a = np.asarray(actor(torch.as_tensor(x)).detach(), np.float32)
        return list(a.reshape(len(observations), -1))

    _, infos = lockstep_episodes(lambda: gym.make("rlcourse/PointGoal-v0"), seeds, act)
    return float(np.mean([info["is_success"] for info in infos]))


def _check_training(train_her, seed, test_seeds, what):
    actor, successes = returned_network(train_her(n_episodes=TRAIN_EPISODES, seed=seed), what,
                                        "train_her", "actor", "successes",
                                        "the actor network (an mlp)")
    successes = _expect_successes(successes, TRAIN_EPISODES, what)
    rate = _success_rate(actor, test_seeds)
    expect(rate >= REACHED,
           f"{what}: your actor reached {rate:.0%} of {len(test_seeds)} test goals (the "
           f"training episodes' last 20: {successes[-20:].mean():.0%}); it should reach at "
           f"least {REACHED:.0%}. Hints: relabel every episode with her_future before "
           "storing it; targets from the target networks; the actor's loss minimised with "
           "the actor's optimizer, the critic's with the critic's, zero_grad before each; "
           "target networks moved 5% towards the networks after each episode's updates")


SHORT_EPISODES = 3


@EXERCISE.check("11.train_her", points=1)
def three_episodes_three_successes(train_her):
    """n_episodes=3, seed 0: three final is_success values (0 or 1), an actor from (position,
    goal) to a 2-D action"""
    torch = _torch()
    what = f"n_episodes={SHORT_EPISODES}, seed 0"
    actor, successes = returned_network(train_her(n_episodes=SHORT_EPISODES, seed=0), what,
                                        "train_her", "actor", "successes",
                                        "the actor network (an mlp)")
    _expect_successes(successes, SHORT_EPISODES, what)
    try:
        with torch.no_grad():
            out = np.asarray(actor(torch.zeros((1, 4))).detach(), dtype=float)
    except Exception as error:  # a network with another input size
        expect(False, f"{what}: the network returned cannot take a (position, goal) input of "
               f"4 numbers ({type(error).__name__}); return the actor, mlp([4, 64, 64, 2])")
    expect(out.size == 2, f"{what}: the network returned maps (position, goal) to "
           f"{out.size} numbers; the actor gives a 2-D action")


def _expect_successes(successes, n_episodes, what):
    successes = as_numbers(successes)
    expect(successes is not None and len(successes) == n_episodes
           and np.all((successes == 0) | (successes == 1)),
           f"{what}: the second thing returned should be the {n_episodes} training "
           "episodes' final info['is_success'] (each 0.0 or 1.0), one per episode"
           + ("" if successes is None else f"; you returned {len(successes)} numbers"))
    return successes


@EXERCISE.check("11.train_her", points=3)
def reaches_goals(train_her):
    """100 episodes with seed 0; the actor reaches at least 40% of 50 test goals"""
    _check_training(train_her, 0, range(90_000, 90_000 + TEST_GOALS), "seed 0")


@EXERCISE.check("11.train_her", points=3, hidden=True)
def reaches_goals_with_another_seed(train_her):
    """the same with another seed and other test goals"""
    _check_training(train_her, 4, range(95_000, 95_000 + TEST_GOALS), "seed 4")
