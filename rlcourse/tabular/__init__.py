"""Tabular prediction and control: Sutton & Barto (S&B), 2nd edition, chapters 5 and 6.

Every method here learns a table: V[s] (prediction) or Q[s, a] (control). One module per
idea, all importable from here (``from rlcourse import tabular; tabular.q_learning(...)``):

    episodes.py     Episode, run_episode, random_walk, discounted_returns, learning_curve
    prediction.py   MC, TD(0) and n-step TD prediction, their batch forms, certainty
                    equivalence
    importance.py   off-policy MC prediction by importance sampling
    control.py      Monte Carlo ES, on- and off-policy MC control, Q-learning, SARSA,
                    expected SARSA, Double Q-learning
    toytext.py      ToyTextModel (a toy-text environment stepped from its table P) and
                    `evaluate`, thousands of episodes of a fixed policy at once; the
                    FrozenLake maps (`FROZENLAKE_MAPS`, `make_frozenlake`) and their optima

Action selection (epsilon-greedy, ties at random) and the schedules of alpha and epsilon
live in `rlcourse.policies`. The conventions:

* **Terminal states do not bootstrap.** When a transition *terminates* the episode (the
  5-tuple's ``terminated``), the target is the reward alone: the value of a terminal state is
  0 by definition, whatever the table holds in its row. When an episode is only *truncated*
  (a time limit), the last state is not terminal and the target bootstraps as usual.
* **Ties are broken at random while acting** (`rlcourse.policies.greedy`), so that a
  zero-initialised table does not always pick action 0; the policy read off a finished
  table (`greedy_policy`, `ControlResult.policy`) takes the lowest-numbered tied action.
* **Same seed, same result, exactly.** Each learner draws from one
  ``numpy.random.default_rng(seed)`` and resets the environment with ``seed`` once, on its
  first episode.

Control functions accept any environment with Gymnasium's ``reset``/``step`` and discrete
spaces: a ``gymnasium.make`` environment, or a `ToyTextModel` (same trajectories for the
same seed, about three times faster).
"""

from rlcourse.tabular.control import (ControlResult, double_q_learning,
                                      double_q_learning_update, expected_sarsa,
                                      expected_sarsa_update, greedy_policy, mc_control,
                                      mc_exploring_starts, off_policy_mc_control, q_learning,
                                      q_learning_update, run_many, sarsa, sarsa_update)
from rlcourse.tabular.episodes import (Episode, discounted_returns, learning_curve,
                                       random_walk, run_episode)
from rlcourse.tabular.importance import importance_sampling_ratio, off_policy_mc_prediction
from rlcourse.tabular.prediction import (batch_mc_prediction, batch_td0_prediction,
                                         certainty_equivalence, mc_errors, mc_prediction,
                                         n_step_td_prediction, td0_prediction, td0_update,
                                         td_errors)
from rlcourse.tabular.toytext import (FROZENLAKE_MAPS, Evaluation, ToyTextModel,
                                      best_success_within_limit, evaluate, evaluate_with_env,
                                      greedy_path, make_frozenlake, stationary_success)

__all__ = [
    "Episode", "run_episode", "random_walk", "discounted_returns", "learning_curve",
    "td0_update", "mc_errors", "td_errors", "mc_prediction", "td0_prediction",
    "n_step_td_prediction", "certainty_equivalence", "batch_mc_prediction",
    "batch_td0_prediction", "importance_sampling_ratio", "off_policy_mc_prediction",
    "q_learning_update", "sarsa_update", "expected_sarsa_update", "greedy_policy",
    "ControlResult", "q_learning", "sarsa", "expected_sarsa", "mc_control",
    "mc_exploring_starts", "off_policy_mc_control", "double_q_learning_update",
    "double_q_learning", "run_many",
    "ToyTextModel", "Evaluation", "evaluate", "evaluate_with_env", "greedy_path",
    "FROZENLAKE_MAPS", "make_frozenlake", "best_success_within_limit", "stationary_success",
]
