"""What the deep agents share: encoding observations, env-or-id, evaluation, the evaluator."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import rlcourse.envs  # noqa: F401
from rlcourse.deep.common import (Evaluator, SpacesOnly, encode, evaluate, evaluate_policy,
                                  feature_size, is_single, make_env)
from rlcourse.errors import UsageError


def test_encode_one_hot_and_flatten():
    assert encode(spaces.Discrete(4), 2).tolist() == [[0, 0, 1, 0]]
    assert encode(spaces.Discrete(3), np.array([0, 2])).tolist() == [[1, 0, 0], [0, 0, 1]]
    assert encode(spaces.MultiDiscrete([2, 3]), [1, 2]).tolist() == [[0, 1, 0, 0, 1]]
    box = spaces.Box(0, 1, (3, 2, 2))
    assert encode(box, np.ones((5, 3, 2, 2))).shape == (5, 12) == (5, feature_size(box))
    assert encode(spaces.MultiBinary(3), [1, 0, 1]).tolist() == [[1, 0, 1]]
    assert encode(box, np.ones((3, 2, 2))).dtype == np.float32


def test_encode_counts_from_the_spaces_start():
    # value `start` is the first slot of its one-hot, for Discrete and MultiDiscrete alike
    assert encode(spaces.Discrete(3, start=-1), [-1, 1]).tolist() == [[1, 0, 0], [0, 0, 1]]
    space = spaces.MultiDiscrete([2, 3], start=[1, -1])
    assert encode(space, [[1, -1], [2, 1]]).tolist() == [[1, 0, 1, 0, 0], [0, 1, 0, 0, 1]]
    samples = np.stack([space.sample() for _ in range(50)])
    encoded = encode(space, samples)
    assert np.all(encoded[:, :2].sum(axis=1) == 1) and np.all(encoded[:, 2:].sum(axis=1) == 1)


def test_spaces_a_network_cannot_read_are_named():
    with pytest.raises(TypeError, match="cannot feed a Text"):
        feature_size(spaces.Text(5))
    with pytest.raises(ValueError, match="1-D MultiDiscrete"):
        feature_size(spaces.MultiDiscrete([[2, 3], [2, 3]]))


def test_is_single_tells_one_observation_from_a_batch():
    assert is_single(spaces.Discrete(3), 2) and not is_single(spaces.Discrete(3), [2, 1])
    box = spaces.Box(0, 1, (4,))
    assert is_single(box, np.zeros(4)) and not is_single(box, np.zeros((1, 4)))


def test_make_env_takes_an_id_or_an_environment():
    env = gym.make("CartPole-v1")
    assert make_env(env) is env
    assert make_env("CartPole-v1").spec.id == "CartPole-v1"
    with pytest.raises(TypeError, match="registered id"):
        make_env(3)
    stand_in = SpacesOnly(env.observation_space, env.action_space)
    with pytest.raises(RuntimeError, match="loaded without an environment"):
        stand_in.reset(seed=0)


class _Walk(gym.Env):
    """Each step pays 1; the episode terminates after `length` steps with info["end"]."""

    observation_space = spaces.Discrete(10)
    action_space = spaces.Discrete(2)

    def __init__(self, length, limit=100):
        self.length, self.limit = length, limit

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return 0, {}

    def step(self, action):
        self.t += 1
        terminated = self.t >= self.length
        return self.t, 1.0, terminated, self.t >= self.limit and not terminated, \
            {"end": terminated}


def test_evaluate_runs_one_episode_per_env_side_by_side():
    calls = []

    def policy(obs):
        calls.append(len(obs))
        return np.zeros(len(obs), dtype=int)

    envs = [_Walk(3), _Walk(1), _Walk(5, limit=2)]
    assert evaluate(policy, envs).tolist() == [3.0, 1.0, 2.0]
    assert calls == [3, 2, 1]                   # one call per time step for those alive
    returns, terminated, infos = evaluate(policy, envs, outcomes=True)
    assert terminated.tolist() == [True, True, False]      # the third hit its time limit
    assert [info["end"] for info in infos] == [True, True, False]


def test_a_return_is_the_rewards_added_in_order():
    """As a loop adding each reward computes it (the shipped evaluations were made so):
    numpy's pairwise sum of 1,000 rewards of 0.1 differs from it in the last digit."""
    class Tenths(_Walk):
        def step(self, action):
            t, _, terminated, truncated, info = super().step(action)
            return t, 0.1, terminated, truncated, info

    running = 0.0
    for _ in range(1000):
        running += 0.1
    assert running != float(np.sum(np.full(1000, 0.1)))        # so the test can tell
    assert evaluate(lambda obs: np.zeros(len(obs), dtype=int),
                    [Tenths(1000, limit=2000)])[0] == running


def test_evaluate_policy_seeds_each_episode_and_checks_its_count():
    class Greedy:
        def predict(self, obs, deterministic=False):
            return (np.asarray(obs)[:, 2] > 0).astype(int), None   # push towards the lean

    side_by_side = evaluate_policy(Greedy(), "CartPole-v1", 3, seed=7)
    one_by_one = evaluate_policy(Greedy(), gym.make("CartPole-v1"), 3, seed=7)
    np.testing.assert_array_equal(side_by_side, one_by_one)
    assert np.all(side_by_side > 20)
    with pytest.raises(UsageError, match="n_episodes"):
        evaluate_policy(Greedy(), "CartPole-v1", 0)


class _Model:
    """A model whose greedy episode lasts `quality` steps, with a step counter and save."""

    def __init__(self):
        self.num_timesteps, self.quality, self.saved = 0, 1, []

    def predict(self, obs, deterministic=False):
        assert deterministic
        return np.zeros(len(obs), dtype=int), None

    def save(self, path):
        self.saved.append((path, self.num_timesteps))


def test_evaluator_evaluates_on_schedule_saves_the_best_and_stops():
    model = _Model()
    scores = iter([2.0, 5.0, 5.0, 3.0, 9.0])
    evaluator = Evaluator([_Walk(1)], every=10, save_to="best.pt",
                          policy=lambda obs: np.zeros(len(obs), dtype=int), stop_at=8.0)
    evaluator.evaluate = lambda m: next(scores)       # what a subclass would record
    go_on = []
    for steps in (5, 10, 25, 30, 40, 50, 55):         # updates of irregular size
        model.num_timesteps = steps
        go_on.append(evaluator(model))
    assert evaluator.steps == [10, 25, 30, 40, 50]     # the first call at or after 10, 20, ...
    assert evaluator.means == [2.0, 5.0, 5.0, 3.0, 9.0]
    assert model.saved == [("best.pt", 10), ("best.pt", 25), ("best.pt", 50)]  # first best
    assert go_on == [True, True, True, True, True, False, True]
    assert evaluator.solved_step(5.0) == 25 and evaluator.solved_step(10.0) is None


def test_evaluator_plays_the_models_deterministic_policy():
    model = _Model()
    model.num_timesteps = 100
    evaluator = Evaluator([_Walk(4), _Walk(2)], every=100)
    assert evaluator(model) is True
    assert evaluator.means == [3.0] and evaluator.seconds >= 0
