"""``rlcourse bench dqn-cartpole``: how fast our DQN solves CartPole-v1, seed by seed.

One training run per seed with `rlcourse.deep.dqn.DQN`'s default hyperparameters. Every
2,000 environment steps the greedy policy plays 20 episodes (seeds 10,000 to 10,019); the
run counts as solved at the first evaluation whose mean return reaches 475. Target: solved
within 50,000 steps for every seed, and 50,000 steps in at most about 36 s of wall time on
a quiet course machine with one torch thread. The 36 s is the course's own speed target,
not a measured comparison: no timing of another library is recorded in this repository.

Per seed: ``solved_step`` (None if never), ``final_eval`` (the last evaluation's mean),
``steps`` trained, ``seconds`` (the whole run's wall time, evaluations included),
``cpu_seconds`` (this process's CPU time, less sensitive to other load on the machine)
and ``eval_seconds`` (the part of ``seconds`` spent in evaluations); see `_cartpole`.
"""

from rlcourse.bench import _cartpole

NAME = "dqn-cartpole"
HELP = "train DQN on CartPole-v1 per seed: steps to a mean evaluation return of 475, seconds"


def add_arguments(parser):
    _cartpole.add_arguments(parser, steps=50_000)


def run(args):
    from rlcourse.deep.common import Evaluator
    from rlcourse.deep.dqn import DQN

    return _cartpole.run_seeds(args, lambda seed: DQN("CartPole-v1", seed=seed), Evaluator)
