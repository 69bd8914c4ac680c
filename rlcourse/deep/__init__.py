"""Deep reinforcement learning in PyTorch: small building blocks and one module per method.

    nets.py         mlp(), seed_everything(), checkpoints (atomic, with optimizer state)
    common.py       what the agents share: observation encoding, env-or-id, evaluation
    policy_heads.py the categorical policy network and the Gaussian log-probability
    episodes.py     one episode's record and episodes run side by side
    reinforce.py    REINFORCE (S&B 13.3) with the return variants and a baseline (13.4)
    dqn.py          DQN (Mnih et al. 2015), Double DQN
    actor_critic.py one-step actor-critic (S&B 13.5) and A2C
    elite.py        the elite-batch method on FetchSlide: imitate the best trajectories
    her.py          Hindsight Experience Replay (Andrychowicz et al. 2017): relabelling, buffer
    ddpg.py         DDPG (Lillicrap et al. 2016) + HER: HERConfig, networks, losses, HERAgent
    rollouts.py     acting from a numpy copy of the actor: exploration, collecting episodes
    point_goal_ddpg.py  DDPG with and without HER on PointGoal, small enough to run live
"""
