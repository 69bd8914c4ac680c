"""Tests of the Monte Carlo and n-step pieces of rlcourse.tabular and of the blackjack
environment: Monte Carlo ES and off-policy MC control (S&B 5.3, 5.7), TD(0) with decreasing
step sizes, n-step TD (7.1), the random walk, and S&B Figure 5.2 as blackjack's exact optimum."""

from functools import lru_cache

import numpy as np
import pytest

from rlcourse import tabular as tb
from rlcourse.envs.blackjack import (GAME_OVER, HIT, N_STATES, STICK, BlackjackEnv,
                                     hand_value, state_index, state_of)
from rlcourse.tabular.control import mc_exploring_starts, off_policy_mc_control
from rlcourse.tabular.episodes import random_walk
from rlcourse.tabular.prediction import n_step_td_prediction


def figure_5_2_policy():
    policy = np.full(N_STATES + 1, STICK)
    for s in range(N_STATES):
        total, dealer, usable = state_of(s)
        if usable:
            stick = total >= 19 or (total == 18 and 2 <= dealer <= 8)
        else:
            stick = total >= 17 or (13 <= total <= 16 and 2 <= dealer <= 6) \
                or (total == 12 and 4 <= dealer <= 6)
        policy[s] = STICK if stick else HIT
    return policy


# --- blackjack's exact values, by dynamic programming over the cards (infinite deck) ------

CARD = {c: (4 / 13 if c == 10 else 1 / 13) for c in range(1, 11)}


@lru_cache(None)
def _dealer_final(total, usable):
    """Distribution of the dealer's final sum (22: over 21) from a hand worth `total`."""
    if total > 21:
        return _dealer_final(total - 10, False) if usable else {22: 1.0}
    if total >= 17:
        return {total: 1.0}
    out = {}
    for card, p in CARD.items():
        t, u = total + card, usable
        if card == 1 and t + 10 <= 21:
            t, u = t + 10, True
        for final, q in _dealer_final(t, u).items():
            out[final] = out.get(final, 0.0) + p * q
    return out


def stick_value(player, dealer_card):
    out = {}
    for card, p in CARD.items():
        for final, q in _dealer_final(*hand_value([dealer_card, card])).items():
            out[final] = out.get(final, 0.0) + p * q
    return sum(q * (1 if final == 22 or player > final else 0 if player == final else -1)
               for final, q in out.items())


@lru_cache(None)
def optimal_value(player, dealer_card, usable):
    return max(stick_value(player, dealer_card), hit_value(player, dealer_card, usable))


def hit_value(player, dealer_card, usable):
    value = 0.0
    for card, p in CARD.items():
        t, u = player + card, usable
        if t > 21 and u:
            t, u = t - 10, False
        value += p * (-1.0 if t > 21 else optimal_value(t, dealer_card, u))
    return value


def test_figure_5_2_is_the_exact_optimal_policy_of_the_environment():
    policy = figure_5_2_policy()
    for s in range(N_STATES):
        total, dealer, usable = state_of(s)
        best = STICK if stick_value(total, dealer) >= hit_value(total, dealer, usable) else HIT
        assert policy[s] == best, (total, dealer, usable)


def test_blackjack_sticking_pays_what_the_exact_model_says():
    env, s = BlackjackEnv(), state_index(18, 10, False)
    env.reset(seed=3)
    rewards = []
    for _ in range(20_000):
        state, _ = env.reset(options={"state": s})
        assert state == s
        rewards.append(env.step(STICK)[1])
    se = np.std(rewards) / np.sqrt(len(rewards))
    assert abs(np.mean(rewards) - stick_value(18, 10)) < 4 * se


# --- the environment -------------------------------------------------------------------------

def test_state_numbers_are_a_bijection():
    seen = {state_index(*state_of(s)) for s in range(N_STATES)}
    assert seen == set(range(N_STATES))
    assert state_of(state_index(21, 1, True)) == (21, 1, True)


def test_blackjack_episodes_and_seeds():
    env = BlackjackEnv()
    first = [env.reset(seed=7)[0]] + [env.reset()[0] for _ in range(50)]
    again = [env.reset(seed=7)[0]] + [env.reset()[0] for _ in range(50)]
    assert first == again and all(0 <= s < N_STATES for s in first)
    env.reset(seed=0, options={"state": state_index(21, 5, False)})
    state, reward, terminated, truncated, info = env.step(HIT)   # 21 + any card: over
    assert (state, reward, terminated, truncated) == (GAME_OVER, -1.0, True, False)
    assert hand_value(info["player"])[0] > 21
    with pytest.raises(ValueError, match="starting state"):
        env.reset(options={"state": N_STATES})
    with pytest.raises(ValueError, match="stick"):
        env.reset(seed=0)
        env.step(2)


def test_a_natural_wins_unless_the_dealer_has_one():
    env = BlackjackEnv()
    env.reset(seed=0)
    env.player, env.dealer = [1, 10], [10, 7]
    assert env.step(STICK)[1] == 1.0
    env.player, env.dealer = [1, 10], [1, 10]
    assert env.step(STICK)[1] == 0.0
    env.player, env.dealer = [10, 5, 6], [1, 10]       # 21 in three cards against a natural
    assert env.step(STICK)[1] == 0.0


# --- Monte Carlo control -------------------------------------------------------------------

def test_monte_carlo_es_learns_most_of_figure_5_2_and_repeats_itself():
    start = np.array([STICK if state_of(s)[0] >= 20 else HIT for s in range(N_STATES)] + [0])
    a = mc_exploring_starts(BlackjackEnv(), 20_000, range(N_STATES), policy=start, seed=1)
    b = mc_exploring_starts(BlackjackEnv(), 20_000, range(N_STATES), policy=start, seed=1)
    np.testing.assert_array_equal(a.Q, b.Q)
    assert (a.policy[:N_STATES] == figure_5_2_policy()[:N_STATES]).sum() >= 170
    assert a.returns.shape == (20_000,) and a.terminated.all()


def test_off_policy_mc_control_learns_from_random_play():
    result = off_policy_mc_control(BlackjackEnv(), 30_000, epsilon=1.0, seed=2)
    agree = (result.policy[:N_STATES] == figure_5_2_policy()[:N_STATES]).sum()
    assert agree >= 150          # a policy of coin flips agrees in about 100
    with pytest.raises(ValueError, match="epsilon"):
        off_policy_mc_control(BlackjackEnv(), 10, epsilon=1.5)


def test_off_policy_mc_control_with_a_greedy_behaviour_is_monte_carlo_on_its_own_play():
    """With epsilon = 0, b = pi, every W stays 1: Q is then the plain average of returns."""
    result = off_policy_mc_control(BlackjackEnv(), 2000, epsilon=0.0, seed=0)
    assert np.all(np.abs(result.Q) <= 1.0)


# --- TD(0) step sizes and n-step TD ----------------------------------------------------------

def test_td0_with_one_over_n_and_with_a_function_of_n():
    episodes = random_walk(5, 30, np.random.default_rng(0))
    V, counts = np.full(7, 0.5), np.zeros(7)
    for e in episodes:
        for t in range(len(e)):
            counts[e.states[t]] += 1
            tb.td0_update(V, e.states[t], e.rewards[t], e.states[t + 1], t == len(e) - 1,
                          1.0 / counts[e.states[t]], 1.0)
    np.testing.assert_allclose(tb.td0_prediction(episodes, 7, None, initial_value=0.5), V)
    np.testing.assert_allclose(tb.td0_prediction(episodes, 7, lambda n: 1 / n,
                                                 initial_value=0.5), V)
    with pytest.raises((ValueError, TypeError)):
        tb.td0_prediction(episodes, 7, lambda n: 2.0)


def test_n_step_td_spans_td0_and_monte_carlo():
    episodes = random_walk(5, 40, np.random.default_rng(1))
    np.testing.assert_allclose(n_step_td_prediction(episodes, 7, 1, 0.1, initial_value=0.5),
                               tb.td0_prediction(episodes, 7, 0.1, initial_value=0.5))
    longest = max(len(e) for e in episodes)
    np.testing.assert_allclose(
        n_step_td_prediction(episodes, 7, longest, 0.1, initial_value=0.5),
        tb.mc_prediction(episodes, 7, alpha=0.1, first_visit=False, initial_value=0.5))


def test_n_step_td_by_hand_with_discounting_and_truncation():
    # S_0=0, S_1=1, S_2=2 (not terminal: truncated), rewards 1, 2; gamma 0.5, n 2
    episode = tb.Episode([0, 1, 2], [1.0, 2.0], terminated=False)
    V = n_step_td_prediction([episode], 3, 2, 1.0, gamma=0.5, V=[0.0, 0.0, 4.0])
    # G_{0:2} = 1 + 0.5*2 + 0.25*V(2) = 3; G_{1:2} = 2 + 0.5*V(2) = 4
    np.testing.assert_allclose(V, [3.0, 4.0, 4.0])
    terminal = tb.Episode([0, 1, 2], [1.0, 2.0])
    V = n_step_td_prediction([terminal], 3, 2, 1.0, gamma=0.5, V=[0.0, 0.0, 4.0])
    np.testing.assert_allclose(V, [2.0, 2.0, 4.0])             # no bootstrap from S_T


def test_random_walk_episodes():
    for e in random_walk(19, 20, np.random.default_rng(3), left_reward=-1.0):
        assert e.states[0] == 10 and e.states[-1] in (0, 20)
        assert all(0 < s < 20 for s in e.states[:-1])
        assert e.rewards[-1] == (1.0 if e.states[-1] == 20 else -1.0)
        assert not any(e.rewards[:-1]) and len(e.actions) == len(e)


def test_the_rules_are_gymnasiums_blackjack_with_sab():
    """The policy that sticks on 20 or 21 earns the same mean reward in both games."""
    import gymnasium as gym

    theirs, rng = gym.make("Blackjack-v1", sab=True), np.random.default_rng(0)
    rewards = {"gymnasium": [], "rlcourse": []}
    theirs.reset(seed=0)
    for _ in range(15_000):
        (total, _, _), _ = theirs.reset()
        while True:
            (total, _, _), reward, terminated, _, _ = theirs.step(STICK if total >= 20 else HIT)
            if terminated:
                break
        rewards["gymnasium"].append(reward)
    ours = BlackjackEnv()
    policy = [STICK if state_of(s)[0] >= 20 else HIT for s in range(N_STATES)] + [STICK]
    rewards["rlcourse"] = [tb.run_episode(ours, np.array(policy), rng, seed=1 if i == 0 else None)
                           .rewards[-1] for i in range(15_000)]
    means = {k: np.mean(v) for k, v in rewards.items()}
    se = np.sqrt(sum(np.var(v) / len(v) for v in rewards.values()))
    assert abs(means["gymnasium"] - means["rlcourse"]) < 4 * se, means
