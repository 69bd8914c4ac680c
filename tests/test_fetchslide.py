"""FetchSlide helpers, the shipped policy, and the `bench fetchslide` commands.

The trainer is tested in test_fetchslide_train.py, the file formats in test_fetchslide_files.py.
"""

import json
import os

import numpy as np
import pytest
import torch

import rlcourse
from rlcourse_machinery.cli import main
from rlcourse.fetchslide import (ENV_ID, SHIPPED, Normalizer, evaluate_policy, flatten_obs,
                                 load_policy, make_env, rendering_backend, sparse_reward,
                                 success)


def test_env_matches_the_course_facts():
    env = make_env()
    assert env.spec.id == ENV_ID and env.spec.max_episode_steps == 50
    obs, _ = env.reset(seed=0)
    assert {k: v.shape for k, v in obs.items()} == {
        "observation": (25,), "achieved_goal": (3,), "desired_goal": (3,)}
    assert env.action_space.shape == (4,)
    np.testing.assert_array_equal(env.action_space.low, -1.0)
    _, reward, terminated, truncated, info = env.step(np.zeros(4, np.float32))
    assert reward == -1.0 and not terminated and not truncated and info["is_success"] == 0.0
    u = env.unwrapped
    a, b = np.zeros((4, 3)), np.array([[0.049, 0, 0], [0.051, 0, 0], [0, 0.03, 0.03], [1, 1, 1]])
    np.testing.assert_array_equal(sparse_reward(a, b), u.compute_reward(a, b, None))
    np.testing.assert_array_equal(success(a, b), [1, 0, 1, 0])


def test_headless_backend_is_chosen_without_a_display():
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        assert rendering_backend() == "egl"
    frame = make_env(render_mode="rgb_array")
    frame.reset(seed=0)
    image = frame.render()
    assert image.ndim == 3 and image.shape[2] == 3 and image.std() > 0


def test_flatten_obs_puts_the_desired_goal_last():
    obs, _ = make_env().reset(seed=1)
    x = flatten_obs(obs)
    assert x.shape == (28,) and x.dtype == np.float32
    np.testing.assert_array_equal(x[25:], obs["desired_goal"].astype(np.float32))
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    assert flatten_obs(batch).shape == (2, 28)
    with pytest.raises(ValueError, match="desired_goal"):
        flatten_obs(np.zeros(28))
    with pytest.raises(ValueError, match="25"):
        flatten_obs({"observation": np.zeros(10), "desired_goal": np.zeros(3)})


def test_normalizer_round_trips_and_refuses_the_wrong_size():
    rng = np.random.default_rng(0)
    n = Normalizer(3)
    data = rng.normal([1.0, -2.0, 0.0], [2.0, 0.5, 0.001], (5000, 3))
    n.update(data[:2500])
    n.update(data[2500:])
    np.testing.assert_allclose(n.mean, data.mean(0), atol=1e-4)
    np.testing.assert_allclose(n.std[:2], data.std(0)[:2], rtol=1e-3)
    assert n.std[2] == pytest.approx(0.01)                 # floored at eps
    assert np.abs(n.normalize(data)).max() <= 5.0
    copy = Normalizer(3)
    copy.load_state_dict(n.state_dict())
    np.testing.assert_array_equal(copy.normalize(data[:3]), n.normalize(data[:3]))
    with pytest.raises(ValueError, match="size"):
        Normalizer(4).load_state_dict(n.state_dict())


def test_shipped_policy_loads_and_acts_on_one_or_many_observations():
    assert (SHIPPED / "policy.pt").is_file(), "the shipped policy is missing"
    policy = rlcourse.load_policy("fetchslide")
    obs, _ = make_env().reset(seed=0)
    action = policy(obs)
    assert action.shape == (4,) and np.all(np.abs(action) <= 1.0)
    batch = {k: np.stack([v] * 3) for k, v in obs.items()}
    np.testing.assert_allclose(policy(batch), np.stack([action] * 3), atol=1e-6)
    assert policy.info["algo"] == "her"
    record = json.loads((SHIPPED / "policy.json").read_text())
    assert record["evaluation"]["episodes"] == 100
    assert len(record["evaluation"]["seeds"]) == 100
    assert sum(p.stat().st_size for p in SHIPPED.iterdir()) < 5 * 2**20


def test_load_policy_errors_name_the_problem(tmp_path):
    from rlcourse.errors import UsageError

    with pytest.raises(UsageError, match="no file"):
        load_policy(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(UsageError, match="cannot read"):
        load_policy(tmp_path / "junk.pt")
    torch.save({"kind": "something-else"}, tmp_path / "other.pt")
    with pytest.raises(UsageError, match="not a FetchSlide policy"):
        load_policy(tmp_path / "other.pt")
    with pytest.raises(ValueError, match="CPU"):
        load_policy("fetchslide", device="cuda")


def test_bench_prints_one_json_line(tmp_path, capsys):
    assert main(["bench", "fetchslide", "--episodes", "2", "--seed", "7", "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(result) >= {"success_rate", "mean_final_distance", "seconds"}
    assert result["episodes"] == 2 and result["seed"] == 7 and 0.0 <= result["success_rate"] <= 1.0
    assert main(["bench", "fetchslide", "--episodes", "0", "--json"]) == 2


@pytest.mark.slow
def test_speed_bench_times_each_part_of_a_training_cycle():
    from rlcourse_machinery.bench import fetchslide_speed

    parts = fetchslide_speed.time_parts(repeats=2, tiny=True)
    assert set(parts) == {"ddpg_update_ms_1_threads", "ddpg_update_ms_2_threads",
                          "ddpg_actor_delay_2_update_ms_1_threads", "collect_ms_per_episode",
                          "checkpoint_buffer_episodes", "checkpoint_new_episodes",
                          "checkpoint_whole_buffer_ms", "checkpoint_chunk_ms"}
    assert all(value > 0 for value in parts.values())


@pytest.mark.slow
def test_speed_bench_layout_row_counts_updates_and_replayed_samples(tmp_path):
    from rlcourse_machinery.bench import fetchslide_speed

    row = fetchslide_speed.time_layout(400, 1, 1, 4, tmp_path)
    assert row["steps"] == 400 and row["updates"] == 2 * 40 and row["steps_per_second"] > 0
    # what the layouts differ in: 80 updates of 256 samples for 400 steps
    assert row["updates_per_step"] == 0.2 and row["replayed_samples_per_step"] == 51.2


def test_speed_bench_refuses_too_few_steps_and_a_save_path_that_is_not_json(capsys):
    assert main(["bench", "fetchslide-speed", "--steps", "10", "--json"]) == 2
    assert "at least 1000" in capsys.readouterr().err
    assert main(["bench", "fetchslide-speed", "--save", "x.csv", "--json"]) == 2
    assert "must end in .json" in capsys.readouterr().err


def test_evaluate_policy_is_seeded_and_accepts_plain_callables():
    def still(obs):
        return np.zeros(4, np.float32)

    first = evaluate_policy(still, episodes=3, seed_start=5, n_envs=2)
    again = evaluate_policy(still, episodes=3, seed_start=5, n_envs=3)
    np.testing.assert_array_equal(first["seeds"], [5, 6, 7])
    np.testing.assert_allclose(first["final_distance"], again["final_distance"])
    assert np.all(first["success"] == 0.0) and np.all(first["final_distance"] > 0.05)


def test_load_columns_reads_a_stored_log_as_float_arrays():
    from rlcourse.fetchslide import load_columns

    log = load_columns("her_eval.csv")
    assert log["steps"].dtype == float and len(log["steps"]) == len(log["success_rate"])
    assert np.all(np.diff(log["steps"]) > 0) and 0 <= log["success_rate"].min()
