"""Exercise 08: REINFORCE with a baseline, from its pieces to a policy that balances CartPole.

The student writes ``returns_to_go(rewards, gamma)`` (numpy: G_t for every step),
``normalize_returns(returns)`` (numpy: mean 0, std 1, no NaN for one step),
``reinforce_loss(log_probs, weights)`` (torch: ``-sum(log_probs * weights)`` with the
weights treated as constants) and ``train_reinforce(n_episodes, seed)``, the training loop
with a learned baseline on CartPole-v1, which returns ``(policy, training returns)``; its
greedy policy must last at least 195 steps on average over 10 test episodes.
"""

import numpy as np

from rlcourse_machinery.grading.checks._common import (as_numbers, greedy_cartpole_returns, returned_network,
                                             rounded_number)
from rlcourse_machinery.grading.core import Exercise, expect, expect_close

EXERCISE = Exercise("08_reinforce", "REINFORCE with a baseline on CartPole")

_number = rounded_number
_greedy_returns = greedy_cartpole_returns
EXERCISE.library_equivalents("08.returns_to_go", "rlcourse.deep.reinforce.returns_to_go",
                             "rlcourse.deep.reinforce.episode_weights")
EXERCISE.library_equivalents("08.normalize_returns", "rlcourse.deep.reinforce.normalize")
EXERCISE.library_equivalents("08.reinforce_loss", "rlcourse.deep.reinforce.reinforce_loss")
EXERCISE.library_equivalents("08.train_reinforce", "rlcourse.deep.reinforce.REINFORCE",
                             "rlcourse.deep.reinforce.REINFORCE.learn",
                             "rlcourse.deep.reinforce.REINFORCE.update",
                             "rlcourse.deep.reinforce.reinforce_loss",
                             "rlcourse.deep.reinforce.returns_to_go")


def _rtg(rewards, gamma):
    out, running = np.zeros(len(rewards)), 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def _check_rtg(returns_to_go, rewards, gamma, what):
    rewards = np.array(rewards, float)
    original = rewards.copy()
    got = returns_to_go(rewards, gamma)
    expect(got is not None, f"{what}: returns_to_go returned None; return the array")
    expect(np.array_equal(rewards, original), f"{what}: your function changed the rewards "
           "array it was given; write the returns into a new array")
    got = np.asarray(got, dtype=float)
    expected = _rtg(rewards, gamma)
    if got.shape == expected.shape and len(got) > 1 and np.allclose(got, expected[::-1]):
        expect(False, f"{what}: your returns are in reverse order: {got.tolist()}. G_0 (the "
               "whole episode) comes first; compute backwards but store at index t")
    if (got.shape == expected.shape and not np.allclose(expected, expected[0])
            and np.allclose(got, np.full_like(expected, expected[0]))):
        expect(False, f"{what}: every step got the total return G_0 = {expected[0]:g}; the "
               "return *to go* of step t counts only the rewards from step t on")
    expect_close(got, expected, f"{what} (hint: G_t = r_t + gamma * G_(t+1), G_T = 0)")


@EXERCISE.check("08.returns_to_go", points=1)
def returns_to_go_small_episodes(returns_to_go):
    """three rewards of 1, with gamma 1 and gamma 0.5"""
    _check_rtg(returns_to_go, [1, 1, 1], 1.0, "rewards [1, 1, 1], gamma 1")
    _check_rtg(returns_to_go, [1, 1, 1], 0.5, "rewards [1, 1, 1], gamma 0.5")


@EXERCISE.check("08.returns_to_go", points=1)
def returns_to_go_frozenlake_success(returns_to_go):
    """a FrozenLake success: 0, 0, 0, 0, 0, 1 with gamma 0.9"""
    _check_rtg(returns_to_go, [0, 0, 0, 0, 0, 1], 0.9, "rewards [0, 0, 0, 0, 0, 1], gamma 0.9")


@EXERCISE.check("08.returns_to_go", points=2, hidden=True)
def returns_to_go_other_episodes(returns_to_go):
    """random rewards, gamma 0 and 0.99, a one-step episode"""
    rng = np.random.default_rng(5)
    _check_rtg(returns_to_go, rng.normal(size=20), 0.99, "20 random rewards, gamma 0.99")
    _check_rtg(returns_to_go, rng.normal(size=7), 0.0, "7 random rewards, gamma 0")
    _check_rtg(returns_to_go, [2.5], 0.9, "one reward of 2.5")


def _check_normalize(normalize_returns, values, what):
    values = np.array(values, float)
    with np.errstate(all="ignore"):
        got = normalize_returns(values.copy())
    expect(got is not None, f"{what}: normalize_returns returned None")
    got = np.asarray(got, dtype=float)
    expect(np.all(np.isfinite(got)), f"{what}: got {got.tolist()}, which has NaN or inf. "
           "Hint: divide by (std + 1e-8), with the population std (np.std's default)")
    expected = (values - values.mean()) / (values.std() + 1e-8)
    expect_close(got, expected, f"{what} (hint: (x - mean) / (std + 1e-8))", atol=1e-6)


@EXERCISE.check("08.normalize_returns", points=1)
def normalize_three_returns(normalize_returns):
    """returns [3, 2, 1] and [4, 1, 1] become mean 0, std 1"""
    _check_normalize(normalize_returns, [3.0, 2.0, 1.0], "returns [3, 2, 1]")
    _check_normalize(normalize_returns, [4.0, 1.0, 1.0], "returns [4, 1, 1] (mean 2)")


@EXERCISE.check("08.normalize_returns", points=1)
def normalize_one_step(normalize_returns):
    """a one-step episode gives 0, not NaN (the tutorial sheet's bug)"""
    _check_normalize(normalize_returns, [5.0], "a single return [5]")


@EXERCISE.check("08.normalize_returns", points=1, hidden=True)
def normalize_other_returns(normalize_returns):
    """many returns, and all-equal returns"""
    rng = np.random.default_rng(9)
    _check_normalize(normalize_returns, rng.normal(10, 4, size=50), "50 random returns")
    _check_normalize(normalize_returns, [0.0] * 6, "six returns of 0 (a FrozenLake failure)")


def _check_loss(reinforce_loss, log_probs, weights, what, weights_need_grad=False):
    import torch

    lp = torch.tensor(log_probs, dtype=torch.float64, requires_grad=True)
    w = torch.tensor(weights, dtype=torch.float64, requires_grad=weights_need_grad)
    loss = reinforce_loss(lp, w)
    expect(isinstance(loss, torch.Tensor), f"{what}: return a torch tensor (so that "
           f"loss.backward() works), got {type(loss).__name__}")
    expect(loss.dim() == 0, f"{what}: the loss must be one number (shape ()), got shape "
           f"{tuple(loss.shape)}. Hint: .sum()")
    expected = -float(np.sum(np.array(log_probs) * np.array(weights)))
    got = float(loss.detach())
    if np.isclose(got, -expected) and not np.isclose(expected, 0.0):
        expect(False, f"{what}: your loss is {_number(got)}, the negative of the right "
               f"{_number(expected)}. Optimizers minimise: the loss is "
               "-sum(log_prob * weight)")
    mean = expected / len(log_probs)
    if np.isclose(got, mean) and len(log_probs) > 1:
        expect(False, f"{what}: your loss is {_number(got)}, the mean over steps; the "
               f"REINFORCE loss is the sum, {_number(expected)}")
    expect(np.isclose(got, expected), f"{what}: expected loss {_number(expected)}, got "
           f"{_number(got)} (hint: minus the sum over steps of log_prob times weight)")
    expect(loss.requires_grad, f"{what}: the loss has no gradient; do not convert log_probs "
           "to numpy or call .item() or .detach() on them")
    loss.backward()
    expect(lp.grad is not None, f"{what}: no gradient reaches log_probs")
    expect_close(lp.grad.numpy(), -np.array(weights), f"{what}: gradient of the loss with "
                 "respect to log_probs (it should be minus the weights)")
    if weights_need_grad:
        expect(w.grad is None or bool(torch.all(w.grad == 0)),
               f"{what}: gradient flowed into the weights; they are constants in REINFORCE "
               "(a baseline's output, for instance). Hint: weights.detach()")


@EXERCISE.check("08.reinforce_loss", points=1)
def loss_of_a_short_episode(reinforce_loss):
    """three steps with log-probabilities and returns"""
    _check_loss(reinforce_loss, [-0.5, -1.0, -0.2], [3.0, 2.0, 1.0], "three steps")


@EXERCISE.check("08.reinforce_loss", points=1)
def loss_treats_weights_as_constants(reinforce_loss):
    """weights that carry a gradient (G_t minus a baseline) get none from the loss"""
    _check_loss(reinforce_loss, [-0.7, -0.1, -2.0, -0.4], [1.5, -0.5, 0.25, -1.25],
                "four steps whose weights come from a baseline network",
                weights_need_grad=True)


@EXERCISE.check("08.reinforce_loss", points=2, hidden=True)
def loss_of_other_episodes(reinforce_loss):
    """random episodes, with and without a gradient on the weights"""
    rng = np.random.default_rng(13)
    _check_loss(reinforce_loss, -rng.exponential(size=12), rng.normal(size=12),
                "12 steps whose weights carry a gradient", weights_need_grad=True)
    _check_loss(reinforce_loss, -rng.exponential(size=30), rng.normal(size=30),
                "30 steps")
    _check_loss(reinforce_loss, [-0.3], [2.0], "one step", weights_need_grad=True)


# --- the training loop ------------------------------------------------------------------------

TRAIN_EPISODES = 300
TEST_EPISODES = 10
BALANCED = 195.0


def _check_training(train_reinforce, seed, test_seeds, what):
    policy, returns = returned_network(train_reinforce(n_episodes=TRAIN_EPISODES, seed=seed),
                                       what, "train_reinforce", "policy", "returns",
                                       "the policy network (an mlp)")
    returns = as_numbers(returns)
    expect(returns is not None, f"{what}: the second thing returned should be the list of "
           "training returns (numbers)")
    expect(len(returns) == TRAIN_EPISODES,
           f"{what}: with n_episodes={TRAIN_EPISODES} you returned {len(returns)} training "
           f"returns; give one per episode, {TRAIN_EPISODES} in all")
    _expect_step_counts(returns, what)
    scores = _greedy_returns(policy, test_seeds)
    expect(scores.mean() >= BALANCED,
           f"{what}: your trained policy, acting greedily, kept the pole up for "
           f"{scores.mean():.1f} steps on average over {len(scores)} test episodes "
           f"(training returns: {returns[:20].mean():.1f} in the first 20 episodes, "
           f"{returns[-20:].mean():.1f} in the last 20); a policy that balances lasts at "
           f"least {BALANCED:g}. Hints: minimise reinforce_loss (do not negate it); "
           "zero_grad, backward, step after every batch; log-probabilities of the actions "
           "you took, in the order you took them; weights from the returns to go minus the "
           "baseline, normalised over the batch")


SHORT_EPISODES = 7


@EXERCISE.check("08.train_reinforce", points=1)
def one_return_per_episode(train_reinforce):
    """7 episodes (a batch of 5, then one of 2): 7 returns, each a number of steps, and a
    policy with two outputs"""
    import torch

    what = f"n_episodes={SHORT_EPISODES}, seed 0"
    policy, returns = returned_network(train_reinforce(n_episodes=SHORT_EPISODES, seed=0),
                                       what, "train_reinforce", "policy", "returns",
                                       "the policy network (an mlp)")
    returns = as_numbers(returns)
    expect(returns is not None, f"{what}: the second thing returned should be the list of "
           "training returns (numbers)")
    expect(len(returns) == SHORT_EPISODES, f"{what}: you returned {len(returns)} training "
           f"returns; give one per episode, {SHORT_EPISODES} in all (the last batch has "
           "only the 2 episodes that are left)")
    _expect_step_counts(returns, what)
    with torch.no_grad():
        out = np.asarray(policy(torch.zeros((1, 4))).detach(), dtype=float)
    expect(out.size == 2, f"{what}: the policy returned maps a CartPole observation to "
           f"{out.size} numbers; it should give the 2 logits of the actions (the policy "
           "network, not the baseline)")


def _expect_step_counts(returns, what):
    outside = returns[(returns < 1) | (returns > 500) | (returns != np.round(returns))]
    expect(outside.size == 0, f"{what}: a CartPole return is the number of steps the "
           f"episode lasted (the sum of its rewards of 1, undiscounted), 1 to 500; yours "
           f"include {_number(outside[0]) if outside.size else ''}. Hint: reset the "
           "environment after every episode, terminated or truncated")


@EXERCISE.check("08.train_reinforce", points=3)
def balances_cartpole(train_reinforce):
    """300 episodes with seed 0; the greedy policy lasts at least 195 steps on average"""
    _check_training(train_reinforce, 0, range(1000, 1000 + TEST_EPISODES), "seed 0")


@EXERCISE.check("08.train_reinforce", points=3, hidden=True)
def balances_cartpole_with_another_seed(train_reinforce):
    """the same with another seed and other test episodes"""
    _check_training(train_reinforce, 7, range(5000, 5000 + TEST_EPISODES), "seed 7")
