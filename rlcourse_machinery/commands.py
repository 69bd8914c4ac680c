"""The ``rlcourse bench`` and ``rlcourse train`` commands: ``{NAME: (module, help)}``.

A table rather than a scan of the packages, so that ``rlcourse bench --help`` imports no
command (and so no torch): a command's module is imported only when it runs, and provides
``add_arguments(parser)`` and ``run(args)``, or, for the agents trained on any environment
(`GENERIC`), ``main(argv)``: their options are a dataclass that tyro turns into the command
line (rlcourse_machinery.train._agents). tests/test_cli.py checks that every module of
`rlcourse_machinery.bench` and `rlcourse_machinery.train` is here, and nothing else.
"""

BENCH = {
    "a2c-cartpole": ("rlcourse_machinery.bench.a2c_cartpole",
        "train A2C on CartPole-v1 per seed: steps to a mean evaluation return of 475, seconds"),
    "cliff": ("rlcourse_machinery.bench.cliff",
        "SARSA vs Q-learning on CliffWalking-v1 (S&B Fig 6.4): online and greedy returns"),
    "dqn-cartpole": ("rlcourse_machinery.bench.dqn_cartpole",
        "train DQN on CartPole-v1 per seed: steps to a mean evaluation return of 475, seconds"),
    "fetchslide": ("rlcourse_machinery.bench.fetchslide",
        "evaluate a FetchSlide policy (default: the shipped one) on seeded episodes"),
    "fetchslide-speed": ("rlcourse_machinery.bench.fetchslide_speed",
        "time the parts of a DDPG+HER training cycle, whole cycles in several layouts, and "
        "the speed levers"),
    "frozenlake": ("rlcourse_machinery.bench.frozenlake",
        "Q-learning and SARSA on slippery FrozenLake 4x4 and 8x8 vs the value-iteration "
        "optimum"),
    "grading": ("rlcourse_machinery.bench.grading",
        "the grader's overhead per notebook (wall minus the notebook's own cell time) and the "
        "speed-up of --jobs 2 over --jobs 1 on copies of a solved exercise"),
    "jack": ("rlcourse_machinery.bench.jack",
        "Jack's car rental (S&B Fig 4.2): build the MDP, run policy iteration, time both"),
    "reinforce-cartpole": ("rlcourse_machinery.bench.reinforce_cartpole",
        "REINFORCE on CartPole-v1: episodes until the 20-episode evaluation mean reaches 475"),
    "testbed": ("rlcourse_machinery.bench.testbed",
        "S&B's 10-armed testbed: greedy, epsilon 0.01/0.1, UCB c=2, gradient alpha=0.1; "
        "average reward, % optimal over the last 100 steps, and seconds per agent"),
}

TRAIN = {
    "a2c": ("rlcourse_machinery.train.a2c",
        "A2C on any Gymnasium id with discrete actions (--env ID); progress.csv per run"),
    "cartpole": ("rlcourse_machinery.train.cartpole",
        "train DQN, A2C, one-step actor-critic or REINFORCE on CartPole-v1; log curves"),
    "dqn": ("rlcourse_machinery.train.dqn",
        "DQN on any Gymnasium id with discrete actions (--env ID); progress.csv per run"),
    "dqn-grids": ("rlcourse_machinery.train.dqn_grids",
        "DQN vs tabular Q-learning on the 5x5 robot world and Taxi-v4; log learning curves"),
    "fetchslide": ("rlcourse_machinery.train.fetchslide",
        "train a FetchSlide policy (DDPG+HER, or the elite-batch method)"),
    "fetchslide-export": ("rlcourse_machinery.train.fetchslide_export",
        "publish a finished FetchSlide run (HER: choose and ship its policy; elite: its logs)"),
    "moving-obstacles": ("rlcourse_machinery.train.moving_obstacles",
        "train A2C on the moving-obstacles robot world; log curves"),
    "moving-obstacles-optimum": ("rlcourse_machinery.train.moving_obstacles_optimum",
        "exact optimum of the moving-obstacles world (backward induction) beside the random "
        "and the shipped A2C policies"),
    "moving-obstacles-plateau": ("rlcourse_machinery.train.moving_obstacles_plateau",
        "why A2C levels off among moving obstacles: its settings, the network's capacity, a "
        "warm start"),
    "reinforce": ("rlcourse_machinery.train.reinforce",
        "REINFORCE on any Gymnasium id with discrete actions (--env ID); progress.csv per run"),
    "reinforce-cartpole-variants": ("rlcourse_machinery.train.reinforce_cartpole_variants",
        "CartPole-v1: REINFORCE with the total return, reward-to-go, a baseline, "
        "normalisation"),
    "reinforce-frozenlake": ("rlcourse_machinery.train.reinforce_frozenlake",
        "FrozenLake (not slippery): REINFORCE by learning rate, and its variants"),
    "reinforce-soccer": ("rlcourse_machinery.train.reinforce_soccer",
        "grid soccer: REINFORCE vs a random team, and two independent REINFORCE teams"),
    "sarsa-schedules": ("rlcourse_machinery.train.sarsa_schedules",
        "SARSA on FrozenLake 8x8: epsilon falling linearly to 0 vs the GLIE 1000/(1000+k)"),
}

#: ``rlcourse train ALGO --env ID``: modules with ``CONFIG`` (a dataclass) and ``main(argv)``
GENERIC = ("a2c", "dqn", "reinforce")
