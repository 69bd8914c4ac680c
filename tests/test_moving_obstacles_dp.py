"""The exact optimum of the moving-obstacles world (`rlcourse.moving_obstacles_dp`).

Three independent checks of the model: an exhaustive search that steps the environment's
own code through every random choice of its obstacles (tiny worlds, every state), Monte
Carlo episodes in ``gym.make("rlcourse/MovingObstacles-v0")`` with the DP's optimal policy,
and two plausible wrong models of the obstacles' motion that both checks reject.
"""

import functools
import hashlib
import itertools
import json
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

from rlcourse import moving_obstacles_dp as dp
from rlcourse.envs.moving_obstacles import OBSTACLE_MOVES, MovingObstaclesEnv
from rlcourse_machinery.train._runs import PACKAGE_DATA


# --- an exhaustive search through the environment's own step ---------------------------

class _Branch(Exception):
    def __init__(self, n):
        self.n = n


class _Script:
    """Stands in for ``env.np_random``: returns the scripted choices, then asks to branch."""

    def __init__(self, choices):
        self.choices = list(choices)

    def integers(self, n):
        if not self.choices:
            raise _Branch(int(n))
        return self.choices.pop(0)


def _outcomes(env, state, action):
    """Every outcome of ``env.step(action)`` from `state` (robot, obstacles, steps):
    ``[(probability, reward, info, ended, next state)]``, one per sequence of the
    obstacles' random choices."""
    found = []

    def explore(prefix, probability):
        env.robot, env.obstacles, env.steps = state[0], list(state[1]), state[2]
        env.collision = False
        env._np_random = _Script(prefix)
        try:
            _, reward, terminated, truncated, info = env.step(action)
        except _Branch as branch:
            for choice in range(branch.n):
                explore(prefix + [choice], probability / branch.n)
            return
        found.append((probability, reward, info, terminated or truncated,
                      (env.robot, tuple(env.obstacles), env.steps), terminated))

    explore([], 1.0)
    return found


_OUTCOMES = {}      # (world, state, action) -> outcomes, shared by the searches of a world


@functools.lru_cache(maxsize=None)
def _search(size, n_obstacles, max_steps, score, policy="best"):
    """V(state) at time 0 by expectimax over the environment's step (``policy="random"``:
    the uniform policy's value); `score(reward, info, terminated)` is the step's reward."""
    env = MovingObstaclesEnv(size=size, n_obstacles=n_obstacles, max_steps=max_steps)
    outcomes = _OUTCOMES.setdefault((size, n_obstacles, max_steps), {})

    @functools.lru_cache(maxsize=None)
    def value(state):
        totals = []
        for action in range(4):
            if (state, action) not in outcomes:
                outcomes[state, action] = _outcomes(env, state, action)
            total = 0.0
            for p, reward, info, ended, following, terminated in outcomes[state, action]:
                total += p * (score(reward, info, terminated)
                              + (0.0 if ended else value(following)))
            totals.append(total)
        return max(totals) if policy == "best" else float(np.mean(totals))

    return value


def _env_return(reward, info, terminated):
    return reward


def _success(reward, info, terminated):
    return float(terminated and not info["collision"])


def _cell(model, index):
    return divmod(int(index), model.size)


def _live_states(model):
    """(robot cell, tuple index) of every state an episode can be in."""
    return [(r, o) for r in range(model.n_cells) for o in range(len(model.tuples))
            if r != model.goal and not model.occupied[o, r]]


@pytest.mark.parametrize("size, n_obstacles, max_steps", [(3, 1, 6), (3, 2, 5)])
@pytest.mark.parametrize("rewards, score", [(dp.ENV_REWARDS, _env_return),
                                            (dp.SUCCESS, _success)])
def test_backward_induction_equals_an_exhaustive_search_of_the_environment(
        size, n_obstacles, max_steps, rewards, score):
    model = dp.obstacle_model(size, n_obstacles, max_steps)
    V0, policy = dp.backward_induction(model, rewards)
    value = _search(size, n_obstacles, max_steps, score)
    for r, o in _live_states(model):
        state = (_cell(model, r), tuple(_cell(model, c) for c in model.tuples[o]), 0)
        assert V0[r, o] == pytest.approx(value(state), abs=1e-12), state
    # the optimal policy's own value is the optimum
    assert np.allclose(dp.evaluate_policy(model, policy, rewards)[model.start, model.starts],
                       V0[model.start, model.starts], atol=1e-12)


def test_policy_evaluation_equals_an_exhaustive_search_for_the_random_policy():
    model = dp.obstacle_model(3, 2, 5)
    V0 = dp.evaluate_policy(model, np.full(4, 0.25))
    value = _search(3, 2, 5, _env_return, policy="random")
    for r, o in _live_states(model):
        state = (_cell(model, r), tuple(_cell(model, c) for c in model.tuples[o]), 0)
        assert V0[r, o] == pytest.approx(value(state), abs=1e-12), state


# --- wrong models of the obstacles' motion (for the tests to reject) --------------------

def _cells_allowed(model, obstacles, j):
    """The cells obstacle j may move to (the environment's rule), in OBSTACLE_MOVES order;
    None for a move it may not take."""
    others = set(obstacles[:j] + obstacles[j + 1:])
    result = []
    for dr, dc in OBSTACLE_MOVES:
        r, c = divmod(obstacles[j], model.size)
        r, c = r + dr, c + dc
        cell = r * model.size + c
        inside = 0 <= r < model.size and 0 <= c < model.size
        result.append(cell if inside and cell != model.goal and cell not in others else None)
    return result


def blocked_moves_stay(model):
    """Wrong: each obstacle draws one of the 5 moves uniformly, a forbidden one means stay
    (the environment draws among the allowed moves only)."""
    stages = []
    for j in range(model.n_obstacles):
        successors = np.zeros((len(model.tuples), 5), dtype=np.int64)
        for i, obstacles in enumerate(model.tuples.tolist()):
            for b, cell in enumerate(_cells_allowed(model, obstacles, j)):
                moved = list(obstacles)
                moved[j] = obstacles[j] if cell is None else cell
                successors[i, b] = model.index[tuple(moved)]
        stages.append((successors, np.full((len(model.tuples), 5), 0.2)))
    return replace(model, stages=tuple(stages))


def simultaneous_moves(model):
    """Wrong: every obstacle picks its move from the positions before anyone moved, all move
    at once, and joint moves that put two obstacles on one cell are drawn again."""
    width = 5 ** model.n_obstacles
    successors = np.zeros((len(model.tuples), width), dtype=np.int64)
    probabilities = np.zeros((len(model.tuples), width))
    for i, obstacles in enumerate(model.tuples.tolist()):
        options = [[c for c in _cells_allowed(model, obstacles, j) if c is not None]
                   for j in range(model.n_obstacles)]
        joint = [(cells, np.prod([1 / len(o) for o in options]))
                 for cells in itertools.product(*options) if len(set(cells)) == len(cells)]
        total = sum(p for _, p in joint)
        for b, (cells, p) in enumerate(joint):
            successors[i, b], probabilities[i, b] = model.index[cells], p / total
    return replace(model, stages=((successors, probabilities),))


def test_the_exhaustive_search_rejects_simultaneous_moves():
    model = dp.obstacle_model(3, 2, 5)
    wrong, _ = dp.backward_induction(simultaneous_moves(model))
    value = _search(3, 2, 5, _env_return)
    gaps = [abs(wrong[r, o] - value((_cell(model, r),
                                     tuple(_cell(model, c) for c in model.tuples[o]), 0)))
            for r, o in _live_states(model)]
    assert max(gaps) > 0.01


# --- Monte Carlo in the real environment --------------------------------------------------

def test_the_optimal_policy_earns_its_value_in_the_environment_and_wrong_models_do_not():
    """3,000 episodes of gym.make(...) with the DP's return-optimal policy: the mean return
    and the success rate lie within 3.29 standard errors (a 99.9% normal interval) of the
    DP's values; the optimum of either wrong model lies outside the return's interval."""
    model = dp.obstacle_model(3, 3, 10)     # crowded: the obstacles often block each other
    V0, policy = dp.backward_induction(model)
    optimum = dp.start_value(model, V0)
    success = dp.start_value(model, dp.evaluate_policy(model, policy, dp.SUCCESS))
    runs = dp.simulate(model, dp.table_policy(model, policy), 3000, seed=0)
    mean, half = runs.interval(runs.returns)
    assert abs(mean - optimum) < half and half < 0.06
    rate, rate_half = runs.interval(runs.success)
    assert abs(rate - success) < rate_half
    for wrong in (blocked_moves_stay(model), simultaneous_moves(model)):
        assert abs(dp.start_value(model, dp.backward_induction(wrong)[0]) - mean) > half


def test_the_start_states_are_those_reset_draws():
    model = dp.obstacle_model(4, 2, 10)
    env = gym.make(dp.ENV_ID, size=4, n_obstacles=2, max_steps=10)
    drawn = {tuple(r * 4 + c for r, c in env.reset(seed=s)[1]["obstacles"]) for s in range(3000)}
    assert drawn == {tuple(t) for t in model.tuples[model.starts].tolist()}


def test_the_observation_of_every_state_is_the_one_the_environment_shows():
    model = dp.obstacle_model(4, 2, 10)
    table = dp.observations(model)
    env = gym.make(dp.ENV_ID, size=4, n_obstacles=2, max_steps=10)
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        for action in [1, 2, 1, 2]:
            _, r, o = dp.state_of(model, env)
            assert np.array_equal(table[r * len(model.tuples) + o], obs)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break


def test_the_model_of_the_default_world():
    model = dp.obstacle_model()
    assert model.tuples.shape == (24 * 23 * 22, 3) and len(model.starts) == 20 * 19 * 18
    for successors, probabilities in model.stages:
        assert np.allclose(probabilities.sum(axis=1), 1.0) and (successors >= 0).all()
    assert (model.index[tuple(model.tuples.T)] == np.arange(len(model.tuples))).all()


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="size must be at least 3"):
        dp.obstacle_model(size=2)
    model = dp.obstacle_model(3, 1, 4)
    with pytest.raises(ValueError, match="gamma"):
        dp.backward_induction(model, gamma=1.5)
    with pytest.raises(ValueError, match="action table has shape"):
        dp.evaluate_policy(model, np.zeros((2, 2), dtype=int))
    with pytest.raises(ValueError, match="sum to 1"):
        dp.evaluate_policy(model, np.full(4, 0.3))
    with pytest.raises(TypeError, match="ObstacleModel"):
        dp.backward_induction("5x5")


# --- the command -------------------------------------------------------------------------

def test_the_command_solves_a_small_world_and_publishes_with_provenance(tmp_path, capsys):
    from rlcourse_machinery.cli import main

    assert main(["train", "moving-obstacles-optimum", "--size", "3", "--obstacles", "2",
                 "--max-steps", "5", "--episodes", "200", "--out", str(tmp_path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    result = json.loads((tmp_path / "optimum.json").read_text())
    model = dp.obstacle_model(3, 2, 5)
    assert result["optimal_success"]["success"] == summary["optimal_success"] == round(
        dp.start_value(model, dp.backward_induction(model, dp.SUCCESS)[0]), 6)
    best = result["optimal_return"]
    assert best["success"] + best["collision"] <= 1 and result["a2c"] is None
    assert best["return"] > result["random"]["return"]
    assert best["success"] <= result["optimal_success"]["success"]
    for name in ("success", "collision", "return"):
        checked = best["monte_carlo"][name]
        assert abs(checked["mean"] - best[name]) < checked["half_width"]
    record = json.loads((tmp_path / "optimum.json.provenance.json").read_text())["runs"][0]
    assert record["command"].startswith("rlcourse train moving-obstacles-optimum")
    assert record["seeds"] == [0]


def test_the_command_names_a_world_that_cannot_exist(tmp_path, capsys):
    from rlcourse_machinery.cli import main

    assert main(["train", "moving-obstacles-optimum", "--size", "2",
                 "--out", str(tmp_path)]) == 2
    assert "--size 2" in capsys.readouterr().err and not any(tmp_path.iterdir())


# --- the shipped result -------------------------------------------------------------------

OPTIMUM = PACKAGE_DATA / "moving_obstacles" / "optimum.json"


def test_the_shipped_optimum_reproduces_and_matches_the_shipped_policy():
    shipped = json.loads(OPTIMUM.read_text())
    model = dp.obstacle_model(shipped["size"], shipped["n_obstacles"], shipped["max_steps"])
    V0, _ = dp.backward_induction(model, dp.SUCCESS)
    assert round(dp.start_value(model, V0), 6) == shipped["optimal_success"]["success"]
    policy = PACKAGE_DATA / "moving_obstacles" / shipped["a2c"]["file"]
    assert hashlib.sha256(policy.read_bytes()).hexdigest() == shipped["a2c"]["sha256"], (
        f"{policy.name} changed since {OPTIMUM.name} evaluated it: run `rlcourse train "
        f"moving-obstacles-optimum --out rlcourse/data/moving_obstacles --publish`")


def test_the_shipped_monte_carlo_checks_contain_the_exact_values():
    shipped = json.loads(OPTIMUM.read_text())
    checks = [(shipped["optimal_success"], ["success"]),
              (shipped["optimal_return"], ["success", "collision", "return"]),
              (shipped["a2c"]["greedy"], ["success", "collision", "return"])]
    for result, names in checks:
        for name in names:
            checked = result["monte_carlo"][name]
            assert abs(checked["mean"] - result[name]) < checked["half_width"], (result, name)
    best, a2c = shipped["optimal_success"]["success"], shipped["a2c"]["greedy"]["success"]
    assert shipped["optimal_return"]["success"] <= best and a2c < best


def test_load_reads_the_shipped_optimum_and_names_the_command_when_missing(tmp_path):
    from rlcourse.errors import UsageError
    from rlcourse_machinery.train import moving_obstacles_optimum

    assert moving_obstacles_optimum.load() == json.loads(OPTIMUM.read_text())
    with pytest.raises(UsageError, match="rlcourse train moving-obstacles-optimum"):
        moving_obstacles_optimum.load(tmp_path / "optimum.json")
