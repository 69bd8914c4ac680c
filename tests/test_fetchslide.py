"""FetchSlide helpers, load_policy, and the `train fetchslide` / `bench fetchslide` commands."""

import csv
import json
import os

import numpy as np
import pytest
import torch

import rlcourse
from rlcourse.cli import main
from rlcourse.deep.nets import load_checkpoint
from rlcourse.fetchslide import (ENV_ID, SHIPPED, Normalizer, evaluate_policy, flatten_obs,
                                 load_policy, make_env, rendering_backend, sparse_reward,
                                 success)
from rlcourse.train.fetchslide import export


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

    with pytest.raises(UsageError, match="no checkpoint"):
        load_policy(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(UsageError, match="cannot read"):
        load_policy(tmp_path / "junk.pt")
    torch.save({"kind": "something-else"}, tmp_path / "other.pt")
    with pytest.raises(UsageError, match="not a FetchSlide policy"):
        load_policy(tmp_path / "other.pt")
    with pytest.raises(ValueError, match="CPU"):
        load_policy("fetchslide", device="cuda")


def train(*words):
    return main(["train", "fetchslide", *map(str, words)])


TINY = ["--steps", 200, "--workers", 0, "--eval-every", 100, "--eval-episodes", 2,
        "--batch-size", 16, "--updates-per-cycle", 2, "--buffer-episodes", 10]


def test_train_her_resumes_accumulating_steps_and_time(tmp_path, capsys):
    out = tmp_path / "run"
    assert train("--algo", "her", "--out", out, "--seed", 3, *TINY) == 0
    state = load_checkpoint(out / "checkpoint.pt")
    assert state["steps"] == 200 and state["agent"]["buffer"]["size"] == 4
    rows = list(csv.DictReader((out / "eval.csv").open()))
    assert [int(r["steps"]) for r in rows] == [100, 200]
    first_seconds = state["train_seconds"]
    # a fresh run into the same folder is refused, and nothing is overwritten
    before = (out / "checkpoint.pt").read_bytes()
    assert train("--algo", "her", "--out", out, *TINY) == 2
    assert "--resume" in capsys.readouterr().err
    assert (out / "checkpoint.pt").read_bytes() == before
    # options that differ from the checkpoint are refused
    assert train("--algo", "her", "--out", out, "--resume", "--steps", 300,
                 "--batch-size", 32) == 2
    assert "batch-size" in capsys.readouterr().err
    assert train("--algo", "elite", "--out", out, "--resume", "--steps", 300) == 2
    assert "--algo her" in capsys.readouterr().err
    # resuming continues the same run
    assert train("--algo", "her", "--out", out, "--resume", "--steps", 300) == 0
    state = load_checkpoint(out / "checkpoint.pt")
    assert state["steps"] == 300 and state["agent"]["buffer"]["size"] == 6
    assert state["train_seconds"] > first_seconds
    assert len(state["commands"]) == 2 and "--resume" in state["commands"][1]["argv"]
    assert [int(r["steps"]) for r in csv.DictReader((out / "eval.csv").open())] == [
        100, 200, 300]
    policy = load_policy(out)
    assert policy.info["steps"] == 300
    assert load_policy(out / "checkpoint.pt").info["steps"] == 300
    # one snapshot per periodic evaluation, which export chooses from on other seeds
    snapshots = sorted(p.name for p in (out / "snapshots").iterdir())
    assert snapshots == ["policy_000000100.pt", "policy_000000200.pt", "policy_000000300.pt"]
    record = export(out, tmp_path / "shipped", episodes=2, select_seed_start=50, refine=2,
                    refine_episodes=2)
    assert set(record["selection"]) == {"policy.pt", "best_policy.pt",
                                        *("snapshots/" + n for n in snapshots)}
    assert record["exported_from"] in record["refined"] and len(record["refined"]) == 2
    assert record["refined_seeds"] == [50, 53]
    assert record["selection_seeds"] == [50, 51] and record["evaluation"]["seeds"] == [0, 1]
    assert load_policy(tmp_path / "shipped" / "policy.pt").info["steps"] == record["policy_steps"]
    record = export(out, tmp_path / "top", episodes=2, select_seed_start=50, max_snapshots=1,
                    refine_episodes=2)
    assert len([n for n in record["selection"] if n.startswith("snapshots/")]) == 1


def test_train_saves_and_explains_when_the_collector_dies(tmp_path, capsys, monkeypatch):
    from rlcourse.deep import her

    class Dies(her.InlineCollector):
        calls = 0

        def result(self):
            Dies.calls += 1
            if Dies.calls > 1:
                raise EOFError
            return super().result()

    monkeypatch.setattr(her, "make_collector", lambda workers, n: Dies(n))
    out = tmp_path / "run"
    assert train("--algo", "her", "--out", out, *TINY) == 2
    assert "collecting process died at 100 steps" in capsys.readouterr().err
    assert load_checkpoint(out / "checkpoint.pt")["steps"] == 100
    monkeypatch.undo()
    assert train("--algo", "her", "--out", out, "--resume", "--steps", 200) == 0
    assert load_checkpoint(out / "checkpoint.pt")["steps"] == 200


def test_train_refuses_bad_arguments_and_bad_checkpoints(tmp_path, capsys):
    assert train("--algo", "her", "--out", tmp_path / "a", "--steps", 0) == 2
    assert "--steps must be positive" in capsys.readouterr().err
    assert train("--algo", "her", "--out", tmp_path / "b", "--steps", 10, "--resume") == 2
    assert "no checkpoint" in capsys.readouterr().err
    assert train("--algo", "her", "--out", tmp_path / "c", "--steps", 10,
                 "--gamma", 1.5) == 2
    assert "gamma" in capsys.readouterr().err
    assert train("--algo", "her", "--out", tmp_path / "d", "--steps", 10, "--threads", 0) == 2
    assert "--threads must be positive" in capsys.readouterr().err
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "checkpoint.pt").write_bytes(b"\x80\x04truncated")
    assert train("--algo", "her", "--out", broken, "--steps", 10, "--resume") == 2
    assert "cannot read" in capsys.readouterr().err
    assert (broken / "checkpoint.pt").read_bytes() == b"\x80\x04truncated"
    (tmp_path / "file").write_text("x")
    assert train("--algo", "her", "--out", tmp_path / "file", "--steps", 10) == 2
    assert "is a file" in capsys.readouterr().err


def test_train_elite_runs_and_resumes(tmp_path):
    out = tmp_path / "elite"
    words = ["--algo", "elite", "--out", out, "--trajectories", 4, "--random-iterations", 1,
             "--max-episode-steps", 50, "--eval-every", 200, "--eval-episodes", 2]
    assert train(*words, "--steps", 400) == 0
    state = load_checkpoint(out / "checkpoint.pt")
    assert state["steps"] == 400 and state["agent"]["iteration"] == 2
    assert train("--algo", "elite", "--out", out, "--resume", "--steps", 600,
                 "--forget-on-resume") == 0
    state = load_checkpoint(out / "checkpoint.pt")
    assert state["agent"]["iteration"] == 3 and state["commands"][1]["forget_on_resume"]
    assert load_policy(out).info["algo"] == "elite"


def test_bench_prints_one_json_line(tmp_path, capsys):
    assert main(["bench", "fetchslide", "--episodes", "2", "--seed-start", "7", "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(result) >= {"success_rate", "mean_final_distance", "seconds"}
    assert result["episodes"] == 2 and 0.0 <= result["success_rate"] <= 1.0
    assert main(["bench", "fetchslide", "--episodes", "0", "--json"]) == 2


def test_speed_bench_times_the_parts_and_a_layout(tmp_path, capsys):
    from rlcourse.bench import fetchslide_speed

    parts = fetchslide_speed.time_parts(repeats=2)
    assert set(parts) == {"ddpg_update_ms_1_threads", "ddpg_update_ms_2_threads",
                          "td3_update_ms_1_threads", "td3_update_ms_2_threads",
                          "collect_ms_per_episode"}
    assert all(value > 0 for value in parts.values())
    row = fetchslide_speed.time_layout(400, 1, 1, 4, tmp_path)
    assert row["steps"] == 400 and row["updates"] == 2 * 40 and row["steps_per_second"] > 0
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
