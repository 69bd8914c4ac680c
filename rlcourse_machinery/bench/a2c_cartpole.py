"""``rlcourse bench a2c-cartpole``: how fast our A2C solves CartPole-v1, seed by seed.

One training run per seed with `rlcourse.deep.actor_critic.A2C`'s default hyperparameters
(8 environments x 5 steps per update, so evaluations fall exactly on multiples of 2,000
steps). Every 2,000 environment steps the greedy policy (the most probable action) plays 20
episodes (seeds 10,000 to 10,019); the run counts as solved at the first evaluation whose
mean return reaches 475. Target: solved within 200,000 steps for every seed.
"""

from rlcourse_machinery.bench import _cartpole


def add_arguments(parser):
    _cartpole.add_arguments(parser, steps=200_000)


def run(args):
    from rlcourse.deep.actor_critic import A2C
    from rlcourse.deep.common import Evaluator

    return _cartpole.run_seeds(args, lambda seed: A2C("CartPole-v1", seed=seed), Evaluator)
