"""Exercise 10: the advantage and the three losses of advantage actor-critic.

The student writes ``n_step_advantages(rewards, values, last_value, terminated, gamma)``
(one environment's rollout of T steps: A_t = G_t - V(s_t) with G_t = r_t + gamma G_{t+1},
G_T = last_value, no bootstrap across a terminal step) and
``actor_critic_losses(logits, actions, advantages, returns, values)`` (torch: the policy
loss with the advantage held constant, the value loss and the mean entropy), and ``train_a2c(total_steps, seed)``, the training loop on
CartPole-v1 (rollouts that stop at an episode's end, bootstrapping after a truncation and
not after a termination), which returns ``(actor, finished episodes' returns)``; its greedy
policy must last at least 100 steps on average over 10 test episodes.
"""

import numpy as np
import torch

from rlcourse_machinery.grading.checks._common import as_numbers, greedy_cartpole_returns, returned_network
from rlcourse_machinery.grading.core import Exercise, expect, expect_close

EXERCISE = Exercise("10_actor_critic", "Advantage actor-critic on CartPole")

_greedy_returns = greedy_cartpole_returns
EXERCISE.library_equivalents("10.n_step_advantages", "rlcourse.deep.actor_critic.advantages",
                             "rlcourse.deep.actor_critic.n_step_returns")
EXERCISE.library_equivalents("10.actor_critic_losses",
                             "rlcourse.deep.actor_critic.actor_critic_losses")
EXERCISE.library_equivalents("10.train_a2c", "rlcourse.deep.actor_critic.A2C",
                             "rlcourse.deep.actor_critic.A2C.learn",
                             "rlcourse.deep.actor_critic.OneStepActorCritic",
                             "rlcourse.deep.actor_critic.advantages",
                             "rlcourse.deep.actor_critic.n_step_returns",
                             "rlcourse.deep.actor_critic.actor_critic_losses")


def _reference_advantages(rewards, values, last_value, terminated, gamma):
    G, out = float(last_value), np.zeros(len(rewards))
    for t in reversed(range(len(rewards))):
        G = rewards[t] + gamma * (0.0 if terminated[t] else G)
        out[t] = G
    return out - np.asarray(values, float)


def _check_advantages(n_step_advantages, rewards, values, last_value, terminated, gamma, what):
    rewards, values = np.asarray(rewards, float), np.asarray(values, float)
    terminated = np.asarray(terminated, bool)
    got = n_step_advantages(rewards.copy(), values.copy(), float(last_value), terminated.copy(),
                            gamma)
    expect(got is not None, f"{what}: n_step_advantages returned None; return the array A_t")
    expected = _reference_advantages(rewards, values, last_value, terminated, gamma)
    returns = expected + values
    got = np.asarray(got, dtype=float)
    if got.shape == expected.shape and np.allclose(got, returns) \
            and not np.allclose(got, expected):
        expect(False, f"{what}: you returned the returns G_t {np.round(got, 4).tolist()}; the "
               "advantage subtracts the critic's values: A_t = G_t - V(s_t)")
    expect_close(got, expected, f"{what} (hint: go backwards from G = last_value; at a "
                 "terminal step G_t = r_t, otherwise G_t = r_t + gamma G_{t+1})")


@EXERCISE.check("10.n_step_advantages", points=1)
def bootstraps_from_the_last_value(n_step_advantages):
    """three steps, no terminal: G_2 = r_2 + gamma V(s_3)"""
    _check_advantages(n_step_advantages, [1.0, 1.0, 1.0], [2.0, 2.0, 2.0], 10.0,
                      [False, False, False], 0.5, "a 3-step rollout ending with V = 10")


@EXERCISE.check("10.n_step_advantages", points=1)
def does_not_bootstrap_across_a_terminal_step(n_step_advantages):
    """a terminal step cuts the return: the next episode's rewards do not count"""
    _check_advantages(n_step_advantages, [1.0, 1.0, 1.0, 1.0], [0.5, 0.5, 0.5, 0.5], 100.0,
                      [False, True, False, False], 0.9,
                      "a rollout where the episode ends at step 1 and a new one starts")


@EXERCISE.check("10.n_step_advantages", points=2, hidden=True)
def other_rollouts(n_step_advantages):
    """random rollouts of several lengths, discounts and episode ends"""
    rng = np.random.default_rng(1010)
    for length, gamma in [(1, 0.99), (5, 0.9), (16, 0.99), (8, 0.0)]:
        _check_advantages(n_step_advantages, np.round(rng.normal(size=length), 3),
                          np.round(rng.normal(size=length), 3), round(float(rng.normal()), 3),
                          rng.random(length) < 0.25, gamma, f"a {length}-step rollout")
    _check_advantages(n_step_advantages, [1.0, 2.0], [0.0, 0.0], 3.0, [True, True], 0.9,
                      "a rollout that terminates at every step")


def _inputs(seed, n, actions):
    g = torch.Generator().manual_seed(seed)
    logits = torch.randn(n, actions, generator=g).requires_grad_(True)
    values = torch.randn(n, generator=g).requires_grad_(True)
    returns = torch.randn(n, generator=g)
    chosen = torch.randint(0, actions, (n,), generator=g)
    return logits, chosen, returns, values


def _reference_losses(logits, actions, advantages, returns, values):
    log_probs = torch.log_softmax(logits.detach(), -1)
    chosen = log_probs[torch.arange(len(actions)), actions]
    policy = -(advantages.detach() * chosen).mean()
    value = ((returns - values.detach()) ** 2).mean()
    entropy = -(log_probs.exp() * log_probs).sum(-1).mean()
    return policy.item(), value.item(), entropy.item()


def _check_losses(actor_critic_losses, seed, n, actions, what):
    logits, chosen, returns, values = _inputs(seed, n, actions)
    advantages = returns - values           # carries a gradient into the critic
    got = actor_critic_losses(logits, chosen, advantages, returns, values)
    expect(isinstance(got, (tuple, list)) and len(got) == 3,
           f"{what}: return three scalars (policy_loss, value_loss, entropy), got {got!r}")
    expected = _reference_losses(logits, chosen, advantages, returns, values)
    names = ["policy_loss", "value_loss", "entropy"]
    hints = ["-(mean of A_t * log pi(a_t|s_t)); log pi from torch.log_softmax",
             "mean of (G_t - V(s_t))^2",
             "mean over states of -sum_a pi(a|s) log pi(a|s)"]
    for name, hint, value, reference in zip(names, hints, got, expected):
        expect(isinstance(value, torch.Tensor) and value.dim() == 0,
               f"{what}: {name} should be a torch scalar (0-dimensional tensor), got {value!r}")
        expect(np.isclose(value.item(), reference, rtol=1e-5, atol=1e-6),
               f"{what}: {name} expected {reference:.6f}, got {value.item():.6f} ({hint})")
    got[0].backward(retain_graph=True)
    expect(values.grad is None or torch.all(values.grad == 0),
           f"{what}: the policy loss sends a gradient into the critic's values; the advantage "
           "must be a constant for the actor. Hint: use advantages.detach()")
    expect(logits.grad is not None and logits.grad.abs().sum() > 0,
           f"{what}: the policy loss has no gradient with respect to the logits; compute it "
           "from the logits with torch operations (no .item() or numpy)")
    logits.grad = None
    got[1].backward()
    expect(values.grad is not None and values.grad.abs().sum() > 0,
           f"{what}: the value loss has no gradient with respect to the values: compute it "
           "from `values` with torch operations")


@EXERCISE.check("10.actor_critic_losses", points=1)
def losses_on_a_small_batch(actor_critic_losses):
    """a batch of 5 states with 2 actions (CartPole's)"""
    _check_losses(actor_critic_losses, 0, 5, 2, "a batch of 5 states, 2 actions")


@EXERCISE.check("10.actor_critic_losses", points=1)
def a_sure_policy_has_no_entropy(actor_critic_losses):
    """a policy that is certain of its action (logits +-200) has entropy 0 and log pi = 0;
    log(softmax) gives log 0 = -inf and a NaN entropy there, log_softmax does not"""
    logits = torch.tensor([[200.0, -200.0], [-200.0, 200.0]], requires_grad=True)
    values = torch.tensor([0.0, 0.0], requires_grad=True)
    returns = torch.tensor([1.0, 3.0])
    policy, value, entropy = actor_critic_losses(logits, torch.tensor([0, 1]), returns - values,
                                                 returns, values)
    expect(abs(entropy.item()) < 1e-6, f"a certain policy (logits 200 and -200) has entropy "
           f"0, got {entropy.item()}"
           + (". Hint: torch.log(torch.softmax(...)) is log 0 = -inf for the impossible "
              "action, and 0 * -inf is NaN; torch.log_softmax stays finite"
              if not np.isfinite(entropy.item()) else ""))
    expect(abs(policy.item()) < 1e-6, f"log pi(a|s) = 0 for the certain action, so the policy "
           f"loss is 0, got {policy.item()}")
    expect(np.isclose(value.item(), 5.0), f"value loss of returns [1, 3] with values [0, 0] "
           f"is (1 + 9) / 2 = 5, got {value.item()}")


@EXERCISE.check("10.actor_critic_losses", points=2, hidden=True)
def other_batches(actor_critic_losses):
    """other batch sizes and numbers of actions"""
    for seed, n, actions in [(1, 1, 2), (2, 40, 4), (3, 7, 9)]:
        _check_losses(actor_critic_losses, seed, n, actions, f"a batch of {n} states, "
                      f"{actions} actions")


# --- the training loop ------------------------------------------------------------------------

TRAIN_STEPS = 25_000
TEST_EPISODES = 10
LEARNED = 100.0


def _check_training(train_a2c, seed, test_seeds, what):
    actor, returns = returned_network(train_a2c(total_steps=TRAIN_STEPS, seed=seed), what,
                                      "train_a2c", "actor", "returns",
                                      "the actor network (an mlp)")
    returns = _expect_episode_returns(returns, TRAIN_STEPS, what)
    scores = _greedy_returns(actor, test_seeds)
    expect(scores.mean() >= LEARNED,
           f"{what}: your trained actor, acting greedily, kept the pole up for "
           f"{scores.mean():.1f} steps on average over {len(scores)} test episodes "
           f"(the last 20 training episodes: {returns[-20:].mean():.1f}); it should "
           f"manage at least {LEARNED:g}. Hints: minimise policy + 0.5 value - 0.01 "
           "entropy (the minus on the entropy, not on the policy loss); zero_grad, "
           "backward, step after every rollout; the advantages of the steps in the order "
           "you took them")


SHORT_STEPS = 300
SHORTEST_EPISODE = 5   # pushing one way every step, the pole takes about 8 steps to fall


@EXERCISE.check("10.train_a2c", points=1)
def a_short_run_returns_its_episodes(train_a2c):
    """total_steps=300, seed 0: the returns of the finished episodes, at most 300 steps in
    all, and an actor with two outputs"""
    what = f"total_steps={SHORT_STEPS}, seed 0"
    actor, returns = returned_network(train_a2c(total_steps=SHORT_STEPS, seed=0), what,
                                      "train_a2c", "actor", "returns",
                                      "the actor network (an mlp)")
    returns = _expect_episode_returns(returns, SHORT_STEPS, what)
    with torch.no_grad():
        out = np.asarray(actor(torch.zeros((1, 4))).detach(), dtype=float)
    expect(out.size == 2, f"{what}: the network returned maps a CartPole observation to "
           f"{out.size} numbers; it should be the actor, with the 2 logits of the actions")


def _expect_episode_returns(returns, total_steps, what):
    returns = as_numbers(returns)
    expect(returns is not None and len(returns) > 0,
           f"{what}: the second thing returned should be the list of the returns of the "
           "episodes that finished during training")
    expect(returns.sum() <= total_steps + 1e-6 and np.all(returns >= 1),
           f"{what}: your {len(returns)} training returns add up to {returns.sum():.0f} "
           f"steps, more than the {total_steps} you were asked to take (or include returns "
           "under 1); count each environment step once, start each episode's total at 0, "
           "and reset the environment after every episode")
    expect(np.all(returns >= SHORTEST_EPISODE),
           f"{what}: your training returns include {returns.min():g}, but no CartPole "
           f"episode ends in under {SHORTEST_EPISODE} steps (pushing one way every step, the "
           "pole takes about 8 to fall): record one return per finished episode, the sum "
           "of all its rewards, not one per step or per rollout piece")
    return returns


@EXERCISE.check("10.train_a2c", points=3)
def learns_cartpole(train_a2c):
    """25,000 steps with seed 0; the greedy actor lasts at least 100 steps on average"""
    _check_training(train_a2c, 0, range(1000, 1000 + TEST_EPISODES), "seed 0")


@EXERCISE.check("10.train_a2c", points=3, hidden=True)
def learns_cartpole_with_another_seed(train_a2c):
    """the same with another seed and other test episodes"""
    _check_training(train_a2c, 3, range(5000, 5000 + TEST_EPISODES), "seed 3")
