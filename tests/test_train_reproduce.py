"""A short prefix of each shipped result's command reproduces the result's first logged rows.

This is what makes a shipped curve evidence that the current code produces it. Tabular and
numpy code must match exactly. Torch runs are deterministic on one CPU type with one thread
(and match exactly on the course machine); across CPU types float32 round-off may differ, so
their continuous numbers (mean returns, losses, Q-values) are compared to a relative
tolerance of `TORCH_REL` = 1e-4 (integers and counts exactly). A learner whose schedule
depends on its total budget (DQN's epsilon) is given the shipped budget and stopped early.
"""

import json

import gymnasium as gym
import pytest
import torch

from rlcourse_machinery.train._runs import PACKAGE_DATA

pytestmark = pytest.mark.slow     # shipped results reproduced: not in the fast tier

TORCH_REL = 1e-4
# CPUs whose torch kernels were seen not to repeat the long shipped torch runs below bit for
# bit (rlcourse_machinery.train._runs.cpu_kernels(); 2026-12-22: four tests failed there, passed on CI
# and on the machines that trained the runs); the short prefixes above still match there
OTHER_ROUNDING = {"AVX2, AuthenticAMD AMD EPYC"}


def same_kernels_as_the_shipped_runs():
    from rlcourse_machinery.train._runs import cpu_kernels

    if cpu_kernels() in OTHER_ROUNDING:
        pytest.skip(f"{cpu_kernels()}: this CPU's torch kernels round differently from those "
                    "that trained the shipped run, and a long run repeats only on the same kernels")


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def close(got, shipped):
    return got == pytest.approx(shipped, rel=TORCH_REL)


# --- numpy / tabular: exact ---------------------------------------------------------------

@pytest.mark.parametrize("env, budget", [("robot", 2_100), ("taxi", 5_200)])
def test_dqn_grids_q_learning_rows_reproduce_exactly(env, budget):
    from rlcourse_machinery.train import dqn_grids

    shipped = dqn_grids.load_curves()
    for seed in (0, 1, 2):
        # rows up to `budget` minus one episode's step limit do not see the budget's end
        rows = dqn_grids.run_q_learning(dqn_grids.SETTINGS[env], seed, budget)
        logged = [(r["step"], r["mean_return"]) for r in shipped
                  if (r["env"], r["method"], r["seed"]) == (env, "q-learning", seed)]
        assert len(rows) >= 2
        assert [(s, round(float(m), 3)) for s, m in rows] == logged[:len(rows)]


# --- torch --------------------------------------------------------------------------------

def test_reinforce_frozenlake_first_blocks_reproduce():
    import numpy as np

    from rlcourse.deep.reinforce import REINFORCE
    from rlcourse_machinery.train import reinforce_frozenlake as lake

    shipped = json.loads((PACKAGE_DATA / "reinforce" / "frozenlake.json").read_text())
    runs = [r for r in shipped["lr_sweep"] if (r["lr"], r["seed"]) in
            {(0.1, 0), (0.1, 1), (1.0, 0), (1.0, 1)}]
    assert len(runs) == 4
    for run in runs:          # `train_run`'s training, its first 100 of 500 episodes
        agent = REINFORCE(lake.make_env(), learning_rate=run["lr"], seed=run["seed"],
                          **lake.SEED_ALGORITHM)
        agent.learn(total_episodes=2 * lake.BLOCK, progress_bar=False)
        returns = np.array([h["return"] for h in agent.history])
        blocks = returns.reshape(-1, lake.BLOCK).sum(axis=1).astype(int).tolist()
        assert blocks == run["train_successes"][:2], run


def test_reinforce_cartpole_variants_first_episodes_reproduce():
    from rlcourse_machinery.bench.reinforce_cartpole import ENV_ID
    from rlcourse.deep.reinforce import REINFORCE
    from rlcourse_machinery.train.reinforce_cartpole_variants import VARIANTS

    shipped = json.loads((PACKAGE_DATA / "reinforce" / "cartpole_variants.json").read_text())
    assert set(shipped["variants"]) == set(VARIANTS)
    for name, config in VARIANTS.items():
        recorded = shipped["variants"][name]["config"]
        assert recorded == {**config, "hidden_sizes": list(config["hidden_sizes"])}, name
        agent = REINFORCE(ENV_ID, seed=0, **recorded)
        agent.learn(total_episodes=10, progress_bar=False)          # two updates
        assert [h["return"] for h in agent.history] == \
            shipped["variants"][name]["returns"]["0"][:10], name


def test_bench_reinforce_cartpole_first_evaluations_reproduce():
    from rlcourse_machinery.bench import reinforce_cartpole

    shipped = json.loads((PACKAGE_DATA / "reinforce" / "cartpole_curves.json").read_text())
    best = {**reinforce_cartpole.BEST,
            "hidden_sizes": list(reinforce_cartpole.BEST["hidden_sizes"])}
    assert shipped["config"] == best       # the recorded config is today's
    for seed in ("0", "1"):
        curve = reinforce_cartpole.train_one(int(seed), episodes=20)["curve"]
        logged = shipped["runs"][seed]["curve"][:2]
        assert [(p["episode"], p["timesteps"]) for p in curve] == \
            [(p["episode"], p["timesteps"]) for p in logged]
        assert close([p["mean"] for p in curve], [p["mean"] for p in logged])


def test_reinforce_soccer_first_evaluations_reproduce():
    from rlcourse_machinery.train import reinforce_soccer

    shipped = json.loads((PACKAGE_DATA / "reinforce" / "soccer.json").read_text())
    agent = reinforce_soccer.AGENT
    assert shipped["config"] == {**agent, "hidden_sizes": list(agent["hidden_sizes"])}
    _, _, log = reinforce_soccer.train_independent(
        250, 0, shipped["eval_every"], shipped["eval_episodes"], against_random=True)
    assert log == shipped["vs_random"]["0"][:2]      # rates of 200 games: k / 200 exactly


def _cartpole_prefix(algo, variant, seed, evaluations, budget):
    from rlcourse_machinery.train import cartpole

    logger = cartpole.CurveLogger(algo, variant, seed, 2_000, 20)
    model = cartpole._model(algo, variant, seed)

    def stop_early(model):
        logger(model)
        return len(logger.rows) < evaluations

    cartpole._learn(model, algo, budget, stop_early)
    return logger


@pytest.mark.parametrize("algo, variant, evaluations", [
    ("dqn", "full", 2), ("dqn", "no-target", 1), ("dqn", "no-target-small-lr", 1),
    ("dqn", "no-replay", 1), ("dqn", "neither", 1), ("a2c", "full", 1),
    ("reinforce", "full", 1), ("one-step-ac", "full", 1)])
def test_cartpole_curves_first_evaluations_reproduce(algo, variant, evaluations):
    from rlcourse_machinery.train import cartpole

    budget = cartpole.DEFAULT_STEPS[algo] if algo == "dqn" else 100_000   # as shipped
    logger = _cartpole_prefix(algo, variant, 0, evaluations, budget)
    logged = [r for r in cartpole.load_curves()
              if (r["algo"], r["variant"], r["seed"]) == (algo, variant, 0)][:evaluations]
    assert [r["step"] for r in logger.rows] == [r["step"] for r in logged]
    assert close([r["mean_return"] for r in logger.rows], [r["mean_return"] for r in logged])
    if algo == "dqn":
        shipped = [d for d in cartpole.load_diagnostics()
                   if (d["variant"], d["seed"]) == (variant, 0)][:evaluations]
        for got, row in zip(logger.diagnostics, shipped):
            assert got["step"] == row["step"]
            for key in ("mean_return", "q_start", "push_left"):
                assert close(got[key], row[key]), key
            for key in ("loss", "q_batch"):
                assert (got[key] == "" and row[key] is None) or close(got[key], row[key]), key


def test_moving_obstacles_first_evaluation_reproduces():
    from rlcourse.deep.actor_critic import A2C
    from rlcourse_machinery.train import moving_obstacles

    envs = [gym.make(moving_obstacles.ENV_ID) for _ in range(200)]
    rows = []

    def first_evaluation(model):
        if model.num_timesteps < 10_000:
            return True
        returns, success, collision = moving_obstacles.evaluate_outcomes(
            lambda obs: model.predict(obs, deterministic=True)[0], envs)
        rows.append({"seed": 0, "step": model.num_timesteps, "mean_return": float(returns.mean()),
                     "success": float(success.mean()), "collision": float(collision.mean())})
        return False

    A2C(moving_obstacles.ENV_ID, seed=0).learn(200_000, callback=first_evaluation,
                                               progress_bar=False)
    shipped = moving_obstacles.load_curves()[0]
    assert rows[0]["step"] == shipped["step"]
    for key in ("mean_return", "success", "collision"):          # k / 200 exactly
        assert round(rows[0][key], 4) == shipped[key], key


# --- whole short runs (no prefix to take): exact ------------------------------------------

# (each 8x8 table and sarsa-schedules run takes 6-8 s of CPU: one of each kind is run)
@pytest.mark.parametrize("method, size", [("q_learning", "4x4"), ("sarsa", "4x4"),
                                          ("q_learning", "8x8"), ("sarsa", "8x8")])
def test_bench_frozenlake_tables_reproduce_exactly_with_seed_0(method, size):
    import numpy as np

    from rlcourse_machinery.bench import frozenlake

    tables = np.load(PACKAGE_DATA / "frozenlake" / "frozenlake_tables.npz")
    result, _ = frozenlake.train(method, size, seed=0)
    assert np.array_equal(result.Q, tables[f"{method}_{size}"])


def test_sarsa_schedules_shipped_run_reproduces_exactly():
    # one of the ten shipped runs (30,000 episodes of SARSA on FrozenLake 8x8, then 10,000
    # evaluation episodes): the same success rate to the last digit
    from rlcourse import tabular
    from rlcourse_machinery.bench import frozenlake as lake
    from rlcourse_machinery.train import sarsa_schedules

    shipped = json.loads((PACKAGE_DATA / "frozenlake" / sarsa_schedules.FILE).read_text())
    run = next(r for r in shipped["runs"] if r["schedule"] == "linear" and r["seed"] == 1)
    result = sarsa_schedules.train("linear", 1)
    evaluation = tabular.evaluate(lake.make(sarsa_schedules.SIZE), result.policy,
                                  shipped["evaluation_episodes"], seed=2)
    assert evaluation.success_rate == run["success"]


@pytest.mark.parametrize("env", ["robot", "taxi"])
def test_dqn_grids_dqn_first_evaluations_reproduce(env):
    import numpy as np

    from rlcourse.deep.dqn import DQN
    from rlcourse.tabular import ToyTextModel
    from rlcourse_machinery.train import dqn_grids

    settings = dqn_grids.SETTINGS[env]
    model = ToyTextModel(gym.make(settings["id"]))
    states, rows = np.arange(model.n_states), []

    def first_two(dqn):                       # `run_dqn`'s callback, stopped after two
        if dqn.num_timesteps % settings["every"] == 0:
            policy = dqn.q_values(states).argmax(axis=1)
            rows.append((dqn.num_timesteps,
                         round(float(dqn_grids.greedy_score(model, policy, settings)), 3)))
        return len(rows) < 2

    DQN(gym.make(settings["id"]), seed=0, gamma=settings["gamma"], **settings["dqn"]).learn(
        settings["steps"], callback=first_two, progress_bar=False)
    logged = [(r["step"], r["mean_return"]) for r in dqn_grids.load_curves()
              if (r["env"], r["method"], r["seed"]) == (env, "dqn", 0)][:2]
    assert [s for s, _ in rows] == [s for s, _ in logged]
    assert close([m for _, m in rows], [m for _, m in logged])


def test_reinforce_cartpole_stopping_rule_reproduces_a_shipped_seed():
    same_kernels_as_the_shipped_runs()
    import json

    from rlcourse_machinery.bench import reinforce_cartpole as bench

    shipped = json.loads((PACKAGE_DATA / "reinforce" / "cartpole_stopping.json").read_text())
    logged = shipped["runs"]["202"]
    again = bench.train_one(202, stop_when_solved=True)
    assert (again["solved_episode"], again["stopped_episode"]) == (
        logged["solved_episode"], logged["stopped_episode"])
    assert close([again["final_eval"]], [logged["final_eval"]])


# --- the shipped policies: the command's checkpoint at its best evaluation ------------------

def _assert_same_weights(got, shipped, path=""):
    for key, value in shipped.items():
        if isinstance(value, dict):
            _assert_same_weights(got[key], value, f"{path}{key}.")
        else:
            torch.testing.assert_close(got[key], value, rtol=TORCH_REL, atol=1e-6,
                                       msg=f"{path}{key}")


@pytest.mark.parametrize("algo, weights", [("a2c", "policy"), ("dqn", "q_net")])
def test_shipped_cartpole_policies_are_the_commands_best_checkpoints(algo, weights, tmp_path):
    same_kernels_as_the_shipped_runs()
    # `rlcourse train cartpole --algo ALGO --seeds 0 --save-policy` saves seed 0's model at
    # its best evaluation; train up to that step and compare the checkpoints
    from rlcourse_machinery.train import cartpole

    shipped = torch.load(cartpole.DATA / f"{algo}.pt", weights_only=True)
    logger = cartpole.CurveLogger(algo, "full", 0, 2_000, 20, save_to=tmp_path / "policy.pt")
    model = cartpole._model(algo, "full", 0)

    def until_the_shipped_step(model):
        logger(model)
        return model.num_timesteps < shipped["num_timesteps"]

    cartpole._learn(model, algo, cartpole.DEFAULT_STEPS[algo], until_the_shipped_step)
    saved = torch.load(tmp_path / "policy.pt", weights_only=True)
    assert saved["num_timesteps"] == shipped["num_timesteps"]
    _assert_same_weights(saved[weights], shipped[weights])


def test_the_shipped_optimum_of_the_moving_obstacles_world_reproduces_exactly():
    # the exact success rates of `rlcourse train moving-obstacles-optimum` (numpy: the same
    # digits): the best policy, the return-optimal one and the shipped A2C network
    from rlcourse import moving_obstacles_dp as dp
    from rlcourse_machinery.train import moving_obstacles, moving_obstacles_optimum as optimum

    shipped = optimum.load()
    world = dp.obstacle_model()
    _, best = dp.backward_induction(world, dp.SUCCESS)
    _, best_return = dp.backward_induction(world, dp.ENV_REWARDS)
    agent = moving_obstacles.load_policy()
    greedy = dp.policy_table(world, lambda obs: agent.predict(obs, deterministic=True)[0])
    for recorded, policy in [(shipped["optimal_success"], best),
                             (shipped["optimal_return"], best_return),
                             (shipped["a2c"]["greedy"], greedy)]:
        success = dp.start_value(world, dp.evaluate_policy(world, policy, dp.SUCCESS))
        assert optimum._round(success) == recorded["success"]


def test_the_shipped_elite_runs_first_iteration_reproduces(tmp_path):
    # `rlcourse train fetchslide --algo elite` with the report's defaults, as shipped
    # (elite_report; elite_sorted and elite_forget5 share it until their buffers differ):
    # its first iteration, 100 trajectories of 200 steps with random actions (20,000 MuJoCo
    # steps, about 25 s of CPU)
    import csv

    from rlcourse_machinery.cli import main

    assert main(["train", "fetchslide", "--algo", "elite", "--iterations", "1",
                 "--run-dir", str(tmp_path / "run")]) == 0
    with open(tmp_path / "run" / "iterations.csv") as file:
        got = next(csv.DictReader(file))
    for name in ("elite_report", "elite_sorted"):
        with open(PACKAGE_DATA / "fetchslide" / f"{name}_iterations.csv") as file:
            shipped = next(csv.DictReader(file))
        for key in ("iteration", "steps", "episodes", "train_reached", "train_success",
                    "mean_return", "elite", "buffer"):
            assert got[key] == shipped[key], (name, key)
        assert close(float(got["loss"]), float(shipped["loss"])), name


def test_the_shipped_her_runs_first_evaluation_reproduces(tmp_path):
    same_kernels_as_the_shipped_runs()
    # the shipped DDPG+HER run's own first command (policy.json), cut at its first
    # evaluation (25,000 steps, 5,000 updates: about a minute of CPU); the policy was chosen
    # from that run's snapshots, its log is her_eval.csv
    import csv
    import json

    from rlcourse_machinery.cli import main

    record = json.loads((PACKAGE_DATA / "fetchslide" / "policy.json").read_text())
    argv = record["commands"][0]["argv"]
    assert argv[:5] == ["rlcourse", "train", "fetchslide", "--algo", "her"]
    words = {argv[i]: argv[i + 1] for i in range(3, len(argv) - 1, 2)}
    assert set(words) - {"--algo", "--steps", "--out", "--max-minutes"} <= {
        "--eval-every", "--episodes-per-cycle", "--gamma", "--batch-size", "--updates-per-cycle"}
    assert words["--eval-every"] == "25000"
    words.pop("--out")              # the run folder's option before it was named --run-dir
    words.update({"--steps": "25000", "--run-dir": str(tmp_path / "run")})
    words.pop("--max-minutes", None)
    assert main(["train", "fetchslide", *[w for pair in words.items() for w in pair]]) == 0
    with open(tmp_path / "run" / "eval.csv") as file:
        got = next(csv.DictReader(file))
    with open(PACKAGE_DATA / "fetchslide" / "her_eval.csv") as file:
        shipped = next(csv.DictReader(file))
    for key in ("steps", "episodes", "updates", "success_rate", "mean_final_distance",
                "train_success"):
        assert got[key] == shipped[key], key
    for key in ("loss", "actor_loss"):
        assert close(float(got[key]), float(shipped[key])), key
