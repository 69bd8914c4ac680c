"""The course's Gymnasium environments, registered under the ``rlcourse/`` namespace.

Each environment lives in its own module and follows Gymnasium's toy-text environments
(docstring sections: Description, Action Space, Observation Space, Starting State, Rewards,
Episode End, Information, Arguments, Version History). Registration is lazy: a module is
imported only when ``gymnasium.make`` asks for its id.
"""

from gymnasium.envs.registration import register, registry

# id -> (entry point, max_episode_steps). None: no TimeLimit wrapper; RobotCollect,
# MovingObstacles and GridSoccer count their own `max_steps` (see their docstrings).
ENVIRONMENTS = {
    "rlcourse/GridWorld-v0": ("rlcourse.envs.gridworld:GridWorldEnv", None),
    "rlcourse/JacksCarRental-v0": ("rlcourse.envs.car_rental:JacksCarRentalEnv", None),
    "rlcourse/GridSoccer-v0": ("rlcourse.envs.soccer:GridSoccerEnv", None),
    "rlcourse/RobotCollect-v0": ("rlcourse.envs.robot:RobotCollectEnv", None),
    "rlcourse/MovingObstacles-v0": ("rlcourse.envs.moving_obstacles:MovingObstaclesEnv", None),
    "rlcourse/PointGoal-v0": ("rlcourse.envs.point_goal:PointGoalEnv", 20),
}

for _id, (_entry, _steps) in ENVIRONMENTS.items():
    if _id not in registry:  # importlib.reload(rlcourse.envs) registers nothing twice
        register(id=_id, entry_point=_entry, max_episode_steps=_steps)
