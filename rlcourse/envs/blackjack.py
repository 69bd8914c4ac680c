"""Blackjack as in Sutton & Barto (S&B) 2nd ed., Example 5.1, with numbered states for
tabular methods and exploring starts (Example 5.3)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

STICK, HIT = 0, 1
N_STATES = 200           # 10 player sums x 10 dealer cards x usable ace or not
GAME_OVER = N_STATES     # the terminal state


def state_index(player_sum: int, dealer_card: int, usable_ace: bool) -> int:
    """The number of the state (player sum 12-21, dealer's card 1-10 with 1 the ace)."""
    return 100 * int(usable_ace) + 10 * (player_sum - 12) + (dealer_card - 1)


def state_of(index: int) -> tuple[int, int, bool]:
    """(player sum, dealer's card, usable ace) of a state number (the inverse of state_index)."""
    usable, rest = divmod(int(index), 100)
    return 12 + rest // 10, 1 + rest % 10, bool(usable)


def hand_value(cards) -> tuple[int, bool]:
    """(sum, usable ace): an ace counts 11 if that does not take the sum over 21."""
    total = sum(cards)
    if 1 in cards and total + 10 <= 21:
        return total + 10, True
    return total, False


class BlackjackEnv(gym.Env):
    """
    ## Description
    The card game of S&B Example 5.1 against a dealer, with an infinite deck (cards drawn
    with replacement). Face cards count 10, an ace 1 or 11. The player sees their sum, the
    dealer's face-up card and whether they hold a *usable* ace (one counted as 11 without
    going over 21). Below 12 the player always hits (no decision is needed there: no card
    can take the sum over 21), so the decisions are those of 200 states.

    The rules of Gymnasium's ``Blackjack-v1`` with ``sab=True``; here the states are
    numbered for tables and the player's draws below 12 are part of the dealing.

    ## Action Space
    `Discrete(2)`: 0 = stick (stop drawing), 1 = hit (draw a card).

    ## Observation Space
    `Discrete(201)`: `state_index(player_sum, dealer_card, usable_ace)` =
    100 usable + 10 (player_sum - 12) + (dealer_card - 1), player sum 12-21, dealer's card
    1 (ace) to 10; 200 is the terminal state, game over (`state_of` decodes a number).

    ## Starting State
    Two cards each; the player draws more while under 12. With
    ``reset(options={"state": s})`` the game starts in state `s` instead (an exploring
    start, S&B section 5.3): the player holds a hand of that sum and usable ace, the dealer
    shows that card, the dealer's hidden card is drawn.

    ## Rewards
    +1 for a win, -1 for a loss, 0 for a draw, on the last step; 0 before.

    ## Episode End
    The player goes over 21 (loses), or sticks: the dealer then hits until 17 or more and
    the larger sum wins, a dealer over 21 loses. A *natural* (an ace and a 10-card as the
    player's first two cards) wins unless the dealer also has one (then it is a draw).

    ## Information
    ``info`` holds the player's cards and the dealer's cards.

    ## Arguments
    None.

    ## Version History
    * v0: first version.
    """

    metadata = {"render_modes": []}

    def __init__(self):
        self.action_space = spaces.Discrete(2)
        self.observation_space = spaces.Discrete(N_STATES + 1)
        self.player, self.dealer, self._deck = [], [], []

    def _card(self) -> int:
        if not self._deck:    # draw cards 1..13 in bulk (faster), face cards count 10
            self._deck = np.minimum(self.np_random.integers(1, 14, size=1024), 10).tolist()
        return self._deck.pop()

    def _observation(self) -> int:
        total, usable = hand_value(self.player)
        return state_index(total, self.dealer[0], usable)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._deck = []
        start = None if options is None else options.get("state")
        if start is None:
            self.dealer = [self._card(), self._card()]
            self.player = [self._card(), self._card()]
            while hand_value(self.player)[0] < 12:
                self.player.append(self._card())
        else:
            if not 0 <= int(start) < N_STATES:
                raise ValueError(f"a starting state is a number from 0 to {N_STATES - 1}, "
                                 f"got {start!r}")
            total, dealer_card, usable = state_of(start)
            self.player = [1, total - 11] if usable else (
                [10, total - 10] if total <= 20 else [10, 9, 2])
            self.dealer = [dealer_card, self._card()]
        return self._observation(), self._info()

    def step(self, action):
        if action == HIT:
            self.player.append(self._card())
            if hand_value(self.player)[0] > 21:
                return GAME_OVER, -1.0, True, False, self._info()
            return self._observation(), 0.0, False, False, self._info()
        if action != STICK:
            raise ValueError(f"an action is 0 (stick) or 1 (hit), got {action!r}")
        while hand_value(self.dealer)[0] < 17:
            self.dealer.append(self._card())
        player, dealer = hand_value(self.player)[0], hand_value(self.dealer)[0]
        natural = len(self.player) == 2 and player == 21
        dealer_natural = len(self.dealer) == 2 and dealer == 21
        if natural and not dealer_natural:
            reward = 1.0
        elif dealer > 21:
            reward = 1.0
        else:
            reward = float(np.sign(player - dealer))
        return GAME_OVER, reward, True, False, self._info()

    def _info(self) -> dict:
        return {"player": list(self.player), "dealer": list(self.dealer)}
