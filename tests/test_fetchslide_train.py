"""``rlcourse train fetchslide``: runs, resumes, and the faults a careless user meets."""

import csv
import json
import os

import numpy as np
import pytest

from rlcourse_machinery.cli import main
from rlcourse.fetchslide import SHIPPED, load_file, load_policy
from rlcourse_machinery.train.fetchslide import export

pytestmark = pytest.mark.slow     # FetchSlide training runs: not in the fast tier

TINY_HER = ["--steps", 200, "--workers", 0, "--eval-every", 100, "--eval-episodes", 2,
            "--batch-size", 16, "--updates-per-cycle", 2, "--buffer-episodes", 10]
TINY_ELITE = ["--trajectories", 4, "--random-iterations", 1, "--max-episode-steps", 20,
              "--eval-every", 160, "--eval-episodes", 2]


def train(*words):
    return main(["train", "fetchslide", *map(str, words)])


def rows(path):
    with open(path) as file:
        return list(csv.DictReader(file))


@pytest.fixture(scope="module")
def her_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("her") / "run"
    assert train("--algo", "her", "--run-dir", out, "--seed", 3, *TINY_HER) == 0
    return out


def test_her_run_writes_checkpoint_eval_rows_and_one_snapshot_per_evaluation(her_run):
    state = load_file(her_run / "checkpoint.pt")
    assert state["steps"] == 200 and state["agent"]["buffer"]["size"] == 4
    assert [int(r["steps"]) for r in rows(her_run / "eval.csv")] == [100, 200]
    assert sorted(p.name for p in (her_run / "snapshots").iterdir()) == [
        "policy_000000100.pt", "policy_000000200.pt"]


def test_a_fresh_run_refuses_a_folder_with_a_checkpoint_and_overwrites_nothing(her_run, capsys):
    before = (her_run / "checkpoint.pt").read_bytes()
    assert train("--algo", "her", "--run-dir", her_run, *TINY_HER) == 2
    assert "--resume" in capsys.readouterr().err
    assert (her_run / "checkpoint.pt").read_bytes() == before


def test_a_fresh_run_refuses_a_folder_holding_another_runs_files(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "eval.csv").write_text("steps\n100\n")
    (out / "snapshots").mkdir()
    assert train("--algo", "her", "--run-dir", out, *TINY_HER) == 2
    err = capsys.readouterr().err
    assert "another run's files" in err and "eval.csv" in err and "snapshots" in err
    assert (out / "eval.csv").read_text() == "steps\n100\n"
    assert not (out / "checkpoint.pt").exists()


def test_resume_refuses_changed_options_and_the_other_algorithm(her_run, capsys):
    assert train("--algo", "her", "--run-dir", her_run, "--resume", "--steps", 300,
                 "--batch-size", 32) == 2
    assert "batch-size" in capsys.readouterr().err
    assert train("--algo", "elite", "--run-dir", her_run, "--resume", "--steps", 300) == 2
    assert "--algo her" in capsys.readouterr().err
    before = (her_run / "checkpoint.pt").read_bytes()
    assert train("--algo", "her", "--run-dir", her_run, "--resume", "--steps", 300,
                 "--seed", 4) == 2                        # the run was started with --seed 3
    err = capsys.readouterr().err
    assert "--seed 4" in err and "(3)" in err
    assert (her_run / "checkpoint.pt").read_bytes() == before


def test_resume_accepts_the_seed_the_run_was_started_with(tmp_path, capsys):
    out = tmp_path / "run"
    assert train("--algo", "her", "--run-dir", out, "--seed", 3, *TINY_HER) == 0
    capsys.readouterr()
    assert train("--algo", "her", "--run-dir", out, "--resume", "--seed", 3, "--steps", 300) == 0
    assert capsys.readouterr().err.startswith(f"resuming {out} at cycle 2 (200 steps")
    assert load_file(out / "checkpoint.pt")["steps"] == 300


def test_a_resumed_run_says_so_first_and_accumulates_steps_and_time(tmp_path, capsys):
    out = tmp_path / "run"
    assert train("--algo", "her", "--run-dir", out, *TINY_HER) == 0
    first = load_file(out / "checkpoint.pt")
    capsys.readouterr()
    assert train("--algo", "her", "--run-dir", out, "--resume", "--steps", 300) == 0
    err = capsys.readouterr().err
    assert err.splitlines()[0].startswith(f"resuming {out} at cycle 2 (200 steps")
    assert "100 steps left of 300" in err.splitlines()[0]
    state = load_file(out / "checkpoint.pt")
    assert state["steps"] == 300 and state["agent"]["buffer"]["size"] == 6
    assert state["train_seconds"] > first["train_seconds"]
    assert len(state["commands"]) == 2 and "--resume" in state["commands"][1]["argv"]
    assert [int(r["steps"]) for r in rows(out / "eval.csv")] == [100, 200, 300]
    assert load_policy(out).info["steps"] == 300
    assert load_policy(out / "checkpoint.pt").info["steps"] == 300


def test_export_chooses_among_the_snapshots_on_held_out_seeds(her_run, tmp_path):
    snapshots = sorted(p.name for p in (her_run / "snapshots").iterdir())
    record = export(her_run, tmp_path / "shipped", episodes=2, select_seed_start=50, refine=2,
                    refine_episodes=2, command="test")
    assert set(record["selection"]) == {"policy.pt", "best_policy.pt",
                                        *("snapshots/" + n for n in snapshots)}
    assert record["exported_from"] in record["refined"] and len(record["refined"]) == 2
    assert record["refined_seeds"] == [50, 53] and record["export_command"] == "test"
    assert record["selection_seeds"] == [50, 51] and record["evaluation"]["seeds"] == [0, 1]
    assert load_policy(tmp_path / "shipped" / "policy.pt").info["steps"] == record["policy_steps"]
    from rlcourse_machinery.train._runs import git_commit
    (command,) = record["commands"]          # the code each training command ran from
    assert command["commit"] == git_commit()[0] and "uncommitted_changes" in command
    assert command["machine"]


def test_export_with_max_snapshots_chooses_among_that_many_snapshots(her_run, tmp_path):
    record = export(her_run, tmp_path / "top", episodes=2, select_seed_start=50, max_snapshots=1,
                    refine_episodes=2)
    assert len([n for n in record["selection"] if n.startswith("snapshots/")]) == 1


def test_resume_keeps_the_runs_time_limit_unless_given_a_new_one(tmp_path, capsys):
    out = tmp_path / "run"
    assert train("--algo", "her", "--run-dir", out, *TINY_HER, "--max-minutes", 0.0001) == 0
    first = load_file(out / "checkpoint.pt")
    assert first["steps"] < 200               # stopped by the limit after its first cycle
    capsys.readouterr()
    assert train("--algo", "her", "--run-dir", out, "--resume", "--steps", 200) == 0
    err = capsys.readouterr().err
    assert "or until 0:00:00 of training" in err.splitlines()[0]
    assert load_file(out / "checkpoint.pt")["steps"] == first["steps"]    # not one more
    assert train("--algo", "her", "--run-dir", out, "--resume", "--steps", 200,
                 "--max-minutes", 10) == 0      # a new limit is kept from then on
    assert load_file(out / "checkpoint.pt")["steps"] == 200
    assert load_file(out / "checkpoint.pt")["settings"]["max_minutes"] == 10


def test_the_first_checkpoint_is_written_before_the_first_round(tmp_path, monkeypatch, capsys):
    from rlcourse_machinery.train._fetchslide import loop

    def killed(self, clock):
        raise KeyboardInterrupt            # as if Ctrl-C came during the first round

    monkeypatch.setattr(loop.EliteRun, "round", killed)
    out = tmp_path / "run"
    assert train("--algo", "elite", "--run-dir", out, *TINY_ELITE, "--iterations", 3) == 130
    err = capsys.readouterr().err
    assert "stopped: interrupted at 0 steps" in err and "--resume" in err
    assert "Traceback" not in err
    assert load_file(out / "checkpoint.pt")["steps"] == 0
    monkeypatch.undo()
    assert train("--algo", "elite", "--run-dir", out, "--resume", "--iterations", 1) == 0
    assert load_file(out / "checkpoint.pt")["agent"]["iteration"] == 1


def test_ctrl_c_saves_and_exits_130_without_a_traceback(tmp_path, monkeypatch, capsys):
    from rlcourse_machinery.train._fetchslide import loop

    rounds = loop.EliteRun.round

    def interrupted_second(self, clock):
        if self.agent.iteration >= 1:
            raise KeyboardInterrupt
        return rounds(self, clock)

    monkeypatch.setattr(loop.EliteRun, "round", interrupted_second)
    out = tmp_path / "run"
    assert train("--algo", "elite", "--run-dir", out, *TINY_ELITE, "--iterations", 3) == 130
    err = capsys.readouterr().err
    assert "stopped: interrupted at 80 steps" in err and "Traceback" not in err
    assert load_file(out / "checkpoint.pt")["agent"]["iteration"] == 1


def test_the_collector_ignores_ctrl_c_so_only_the_trainer_reports_it():
    import inspect

    from rlcourse_machinery.train._fetchslide import collect

    # the collecting process is a child in the same process group: Ctrl-C reaches it too
    source = inspect.getsource(collect._collector_main)
    assert "signal.SIGINT, signal.SIG_IGN" in source


def test_leftover_temporary_files_are_removed_on_start(tmp_path, capsys):
    out = tmp_path / "run"
    assert train("--algo", "elite", "--run-dir", out, *TINY_ELITE, "--iterations", 1) == 0
    leftovers = [out / "checkpoint.pt.abc123.tmp", out / "policy.pt.x.tmp", out / "eval.csv.tmp"]
    for path in leftovers:
        path.write_bytes(b"half a file")
    capsys.readouterr()
    assert train("--algo", "elite", "--run-dir", out, "--resume", "--iterations", 2) == 0
    lines = capsys.readouterr().err.splitlines()
    assert lines[0].startswith("resuming") and "removed 3 unfinished temporary file(s)" in lines[1]
    assert not any(path.exists() for path in leftovers)


@pytest.mark.parametrize("algo, wrong", [
    ("her", ["--lr", 5]), ("her", ["--trajectories", 7]), ("her", ["--sorted-buffer"]),
    ("her", ["--iterations", 3]), ("her", ["--forget-on-resume"]),
    ("elite", ["--batch-size", 64]), ("elite", ["--actor-delay", 2]), ("elite", ["--workers", 1]),
    ("elite", ["--eval-in-collector"]), ("elite", ["--no-buffer-chunks"]),
    ("elite", ["--relabel", "futureactual"])])
def test_the_other_algorithms_options_are_refused(tmp_path, capsys, algo, wrong):
    assert train("--algo", algo, "--run-dir", tmp_path / "x", "--steps", 100, *wrong) == 2
    err = capsys.readouterr().err
    assert wrong[0] in err and f"not of --algo {algo}" in err
    assert not (tmp_path / "x").exists()


def test_training_into_the_package_data_is_refused(capsys):
    before = {p.name: p.stat().st_mtime_ns for p in SHIPPED.iterdir()}
    assert train("--algo", "her", "--run-dir", SHIPPED, "--steps", 100) == 2
    err = capsys.readouterr().err
    assert "inside the rlcourse package" in err and "fetchslide-export" in err
    assert train("--algo", "elite", "--run-dir", SHIPPED / "sub", "--iterations", 1) == 2
    assert {p.name: p.stat().st_mtime_ns for p in SHIPPED.iterdir()} == before


def test_a_checkpoint_that_is_a_folder_gets_the_same_answer_both_ways(tmp_path, capsys):
    out = tmp_path / "run"
    (out / "checkpoint.pt").mkdir(parents=True)
    assert train("--algo", "her", "--run-dir", out, *TINY_HER) == 2
    fresh = capsys.readouterr().err
    assert train("--algo", "her", "--run-dir", out, "--resume", "--steps", 100) == 2
    resumed = capsys.readouterr().err
    for err in (fresh, resumed):
        assert "checkpoint.pt is a folder" in err
        assert "--resume" not in err.split("error:")[1].replace("--resume:", "")
    assert (out / "checkpoint.pt").is_dir()


@pytest.mark.parametrize("words, message", [
    (["--algo", "her", "--steps", 0], "--steps must be positive"),
    (["--algo", "her", "--iterations", 10], "not of --algo her"),
    (["--algo", "her", "--steps", 10, "--resume"], "no checkpoint"),
    (["--algo", "her", "--steps", 10, "--gamma", 1.5], "gamma"),
    (["--algo", "her", "--steps", 10, "--threads", 0], "--threads must be positive"),
    (["--algo", "elite", "--steps", 10, "--iterations", 2], "not both"),
], ids=["steps-0", "her-iterations", "resume-nothing", "gamma-1.5", "threads-0",
        "steps-and-iterations"])
def test_a_bad_option_is_refused_with_a_message_naming_it(tmp_path, capsys, words, message):
    assert train(*words, "--run-dir", tmp_path / "run") == 2
    assert message in capsys.readouterr().err


def test_resuming_from_a_truncated_checkpoint_is_refused_and_leaves_it_as_it_was(tmp_path,
                                                                                  capsys):
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "checkpoint.pt").write_bytes(b"\x80\x04truncated")
    assert train("--algo", "her", "--run-dir", broken, "--steps", 10, "--resume") == 2
    assert "cannot read" in capsys.readouterr().err
    assert (broken / "checkpoint.pt").read_bytes() == b"\x80\x04truncated"


def test_an_out_that_is_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert train("--algo", "her", "--run-dir", tmp_path / "file", "--steps", 10) == 2
    assert "is a file" in capsys.readouterr().err


def test_the_collector_dying_saves_and_says_how_to_resume(tmp_path, capsys, monkeypatch):
    from rlcourse_machinery.train._fetchslide import collect

    class Dies(collect.InlineCollector):
        calls = 0

        def result(self):
            Dies.calls += 1
            if Dies.calls > 1:
                raise EOFError
            return super().result()

    monkeypatch.setattr(collect, "make_collector", lambda workers, n: Dies(n))
    out = tmp_path / "run"
    assert train("--algo", "her", "--run-dir", out, *TINY_HER) == 2
    assert "collecting process died at 100 steps" in capsys.readouterr().err
    assert load_file(out / "checkpoint.pt")["steps"] == 100
    monkeypatch.undo()
    assert train("--algo", "her", "--run-dir", out, "--resume", "--steps", 200) == 0
    assert load_file(out / "checkpoint.pt")["steps"] == 200


def test_elite_defaults_are_the_student_reports():
    import argparse

    from rlcourse.deep.elite import EliteConfig
    from rlcourse_machinery.train._fetchslide import loop, options

    c = EliteConfig()
    assert (c.max_episode_steps, c.trajectories, c.random_iterations, c.elite_fraction,
            c.buffer_size, c.buffer_drop) == (200, 100, 50, 0.3, 100, 20)
    parser = argparse.ArgumentParser()
    options.add_arguments(parser)
    args = parser.parse_args(["--algo", "elite", "--run-dir", "/tmp/x"])
    assert loop.EliteRun.__init__ is not None and options.DEFAULT_ITERATIONS == 400
    assert args.steps is None and args.iterations is None     # the budget: 400 x 100 x 200


def iteration_rows(out):
    return [{k: r[k] for k in ("iteration", "steps", "train_reached", "mean_return", "elite",
                               "buffer", "loss")} for r in rows(out / "iterations.csv")]


ELITE_WORDS = ["--algo", "elite", *TINY_ELITE, "--random-iterations", 0,
               "--elite-fraction", 0.5]


def _every_trajectory_elite(monkeypatch):
    """20-step random trajectories never reach the goal: count every one as elite here, so
    that the buffer and Adam have something to carry or to lose."""
    from rlcourse.deep import elite

    select = elite.select_elite
    monkeypatch.setattr(elite, "select_elite",
                        lambda returns, fraction, min_return: select(returns, fraction, -np.inf))


@pytest.fixture(scope="module")
def straight_elite_run(tmp_path_factory):
    """Four elite iterations in one go: what a resumed run is compared with."""
    straight = tmp_path_factory.mktemp("elite") / "straight"
    with pytest.MonkeyPatch.context() as monkeypatch:
        _every_trajectory_elite(monkeypatch)
        assert train(*ELITE_WORDS, "--run-dir", straight, "--iterations", 4) == 0
    return straight


def test_an_elite_run_resumed_halfway_is_the_same_run(straight_elite_run, tmp_path, monkeypatch):
    _every_trajectory_elite(monkeypatch)
    pieces = tmp_path / "pieces"
    assert train(*ELITE_WORDS, "--run-dir", pieces, "--iterations", 2) == 0
    assert train("--algo", "elite", "--run-dir", pieces, "--resume", "--iterations", 4) == 0
    assert iteration_rows(pieces) == iteration_rows(straight_elite_run)
    a = load_file(straight_elite_run / "checkpoint.pt")["agent"]
    b = load_file(pieces / "checkpoint.pt")["agent"]
    for name, value in a["policy"].items():
        np.testing.assert_array_equal(value.numpy(), b["policy"][name].numpy())


def test_forget_on_resume_drops_the_buffer_and_adam_and_is_recorded(straight_elite_run,
                                                                    tmp_path, monkeypatch):
    _every_trajectory_elite(monkeypatch)
    forgot = tmp_path / "forgot"
    assert train(*ELITE_WORDS, "--run-dir", forgot, "--iterations", 2) == 0
    kept_before = len(load_file(forgot / "checkpoint.pt")["agent"]["buffer"]["items"])
    assert train("--algo", "elite", "--run-dir", forgot, "--resume", "--forget-on-resume",
                 "--iterations", 3) == 0
    state = load_file(forgot / "checkpoint.pt")
    after = iteration_rows(forgot)[2]
    assert state["commands"][1]["forget_on_resume"]
    # the buffer restarted from empty: iteration 3 holds only what iteration 3 kept
    assert kept_before > int(after["elite"]) and int(after["buffer"]) == int(after["elite"])
    assert iteration_rows(forgot)[:2] == iteration_rows(straight_elite_run)[:2]
    assert iteration_rows(forgot)[2] != iteration_rows(straight_elite_run)[2]


def test_export_command_publishes_an_elite_runs_record_from_its_checkpoint(tmp_path, capsys):
    import json

    run = tmp_path / "elite"
    assert train("--algo", "elite", "--run-dir", run, *TINY_ELITE, "--iterations", 2) == 0
    dest = tmp_path / "data"
    assert main(["train", "fetchslide-export", str(run), "--out", str(dest), "--name",
                 "report"]) == 0
    record = json.loads((dest / "report.json").read_text())
    assert record["iterations"] == 2 and record["config"]["max_episode_steps"] == 20
    assert [r["iteration"] for r in rows(dest / "report_iterations.csv")] == ["1", "2"]
    assert [r["iteration"] for r in rows(dest / "report_eval.csv")] == ["2"]
    assert record["commands"][0]["argv"][:5] == ["rlcourse", "train", "fetchslide", "--algo",
                                                 "elite"]
    # a HER export refuses an elite run, naming the way out
    with pytest.raises(Exception, match="export_elite"):
        export(run, tmp_path / "x")


def test_her_arms_are_options_that_a_resume_keeps(tmp_path, capsys):
    out = tmp_path / "arm"
    words = ["--algo", "her", "--run-dir", out, "--workers", 0, "--eval-every", 100,
             "--eval-episodes", 1, "--batch-size", 8, "--updates-per-cycle", 1,
             "--buffer-episodes", 4]
    assert train(*words, "--steps", 100, "--actor-delay", 2, "--relabel", "futureactual",
                 "--gamma", 0.95) == 0
    state = load_file(out / "checkpoint.pt")
    assert (state["config"]["actor_delay"], state["config"]["relabel"],
            state["config"]["gamma"]) == (2, "futureactual", 0.95)
    argv = state["commands"][0]["argv"]
    assert {(argv[i], argv[i + 1]) for i in range(len(argv) - 1)} >= {
        ("--actor-delay", "2"), ("--relabel", "futureactual"), ("--gamma", "0.95")}
    assert train("--algo", "her", "--run-dir", out, "--resume", "--steps", 200,
                 "--actor-delay", 3) == 2
    assert "--actor-delay 3 (checkpoint: 2)" in capsys.readouterr().err
    assert train("--algo", "her", "--run-dir", out, "--resume", "--steps", 200) == 0
    assert load_file(out / "checkpoint.pt")["steps"] == 200


def test_an_arm_is_recorded_beside_the_shipped_policy_without_replacing_it(her_run, tmp_path):
    import json
    import shutil

    from rlcourse_machinery.train.fetchslide import export_arm

    dest = tmp_path / "data"
    dest.mkdir()
    shutil.copyfile(SHIPPED / "policy.pt", dest / "policy.pt")
    shutil.copyfile(SHIPPED / "policy.json", dest / "policy.json")
    before = (dest / "policy.pt").read_bytes()
    record = export_arm(her_run, dest, "arm", episodes=2, ranges=3, seed_start=10,
                        select_seed_start=50, refine=2, refine_episodes=2, command="test")
    assert (dest / "policy.pt").read_bytes() == before
    assert sorted(p.name for p in dest.iterdir()) == ["arm.json", "arm_eval.csv", "policy.json",
                                                      "policy.pt"]
    shipped_record = json.loads((SHIPPED / "policy.json").read_text())
    assert record["shipped_policy"]["exported_from"] == shipped_record["exported_from"]
    assert rows(dest / "arm_eval.csv") == rows(her_run / "eval.csv")
    assert record == json.loads((dest / "arm.json").read_text())
    # the same three disjoint ranges for the arm and for the shipped policy
    assert record["ranges"] == [[10, 11], [12, 13], [14, 15]]
    for scores in (record["evaluation"], record["shipped_policy_evaluation"]):
        assert [e["seeds"] for e in scores] == [[10, 11], [12, 13], [14, 15]]
    arm = sum(sum(e["success"]) for e in record["evaluation"])
    shipped = sum(sum(e["success"]) for e in record["shipped_policy_evaluation"])
    assert shipped >= 3 and record["beats_shipped_policy"] is (arm > shipped)
    assert record["exported_from"] in record["refined"] and record["selection_seeds"] == [50, 51]
    assert record["steps"] == 200 and record["policy_steps"] in (100, 200)
    import torch
    assert record["export_versions"]["cpu_kernels"].startswith(
        torch.backends.cpu.get_cpu_capability() + ", ")      # the machine that scored them
    # re-recording the same run replaces its own record
    export_arm(her_run, dest, "arm", episodes=1, ranges=1, select_seed_start=50, refine=1,
               refine_episodes=1)
    assert json.loads((dest / "arm.json").read_text())["ranges"] == [[0, 0]]


@pytest.mark.parametrize("name, message", [("her", "belong to another result"),
                                           ("other", "record of another run"),
                                           ("../x", "plain file name")])
def test_an_arm_never_takes_another_records_name(her_run, tmp_path, capsys, name, message):
    dest = tmp_path / "data"
    dest.mkdir()
    (dest / "her_eval.csv").write_text("the shipped run's log\n")
    (dest / "other.json").write_text('{"run_folder": "/work/runs/other"}\n')
    (dest / "other_eval.csv").write_text("another arm's log\n")
    assert main(["train", "fetchslide-export", str(her_run), "--out", str(dest), "--name",
                 name]) == 2
    assert message in capsys.readouterr().err
    assert (dest / "her_eval.csv").read_text() == "the shipped run's log\n"
    assert (dest / "other_eval.csv").read_text() == "another arm's log\n"
    assert sorted(p.name for p in dest.iterdir()) == ["her_eval.csv", "other.json",
                                                      "other_eval.csv"]


def test_the_export_command_ships_a_her_runs_policy_and_errors_name_the_command(her_run, tmp_path,
                                                                               capsys):
    dest = tmp_path / "data"
    assert main(["train", "fetchslide-export", str(her_run), "--out", str(dest), "--episodes",
                 "1", "--select-seed", "50", "--refine", "2", "--refine-episodes", "2",
                 "--json"]) == 0
    assert sorted(p.name for p in dest.iterdir()) == ["her_eval.csv", "policy.json", "policy.pt"]
    record = json.loads((dest / "policy.json").read_text())
    assert len(record["refined"]) == 2          # the two best, scored again on 2 episodes
    capsys.readouterr()
    assert main(["train", "fetchslide-export", str(tmp_path / "nothing"), "--out", str(dest),
                 "--name", "arm"]) == 2
    assert capsys.readouterr().err.startswith("rlcourse train fetchslide-export: error:")


def test_a_recorded_arm_is_shipped_as_it_was_chosen(her_run, tmp_path, capsys):
    import json

    from rlcourse_machinery.train.fetchslide import export_arm

    dest = tmp_path / "data"
    arm = export_arm(her_run, dest, "arm", episodes=2, ranges=1, select_seed_start=50, refine=2,
                     refine_episodes=2)
    shipped = export(her_run, dest, episodes=2, seed_start=7, arm="arm", command="test")
    assert shipped["exported_from"] == arm["exported_from"]
    assert shipped["refined"] == arm["refined"] and shipped["selection"] == arm["selection"]
    assert shipped["chosen_by"] == "the arm record arm.json"
    assert shipped["evaluation"]["seeds"] == [7, 8]
    assert load_policy(dest / "policy.pt").info["steps"] == arm["policy_steps"]
    assert json.loads((dest / "policy.json").read_text()) == shipped
    # refused: no such record, another run's record, both --arm and --name
    record = json.loads((dest / "arm.json").read_text())
    (dest / "other.json").write_text(json.dumps({**record, "run_folder": "/work/runs/x"}))
    before = (dest / "policy.pt").read_bytes()
    for words, message in [(["--arm", "none"], "record the run first with --name none"),
                           (["--arm", "other"], "records the run /work/runs/x"),
                           (["--arm", "arm", "--name", "arm"], "give one of them")]:
        assert main(["train", "fetchslide-export", str(her_run), "--out", str(dest),
                     *words]) == 2
        assert message in capsys.readouterr().err
    assert (dest / "policy.pt").read_bytes() == before


def test_an_arm_record_knows_its_run_folder_however_it_is_spelled(her_run, tmp_path, monkeypatch):
    from rlcourse_machinery.train.fetchslide import export_arm

    dest = tmp_path / "data"
    arm = export_arm(her_run, dest, "arm", episodes=1, ranges=1, select_seed_start=50, refine=1,
                     refine_episodes=1)
    monkeypatch.chdir(her_run.parent)
    spelled = os.path.join("..", her_run.parent.name, her_run.name)
    assert export(spelled, dest, episodes=1, arm="arm")["exported_from"] == arm["exported_from"]
    export_arm(spelled, dest, "arm", episodes=1, ranges=1, select_seed_start=50, refine=1,
               refine_episodes=1)


@pytest.mark.parametrize("run, words, message", [
    ("elite", ["--episodes", "5"], "--episodes would be ignored"),
    ("elite", ["--arm", "arm", "--max-snapshots", "3"], "--arm, --max-snapshots would be"),
    ("her", ["--ranges", "2"], "add --name NAME"),
    ("her", ["--arm", "arm", "--select-seed", "9"], "--select-seed would be ignored"),
    ("her", ["--arm", "arm", "--max-snapshots", "3"], "record the run again with --name"),
])
def test_an_export_refuses_the_options_it_would_ignore(her_run, straight_elite_run, tmp_path,
                                                        capsys, run, words, message):
    from rlcourse_machinery.train.fetchslide import export_arm

    dest = tmp_path / "data"
    export_arm(her_run, dest, "arm", episodes=1, ranges=1, select_seed_start=50, refine=1,
               refine_episodes=1)
    before = {p.name: p.read_bytes() for p in dest.iterdir()}
    folder = {"her": her_run, "elite": straight_elite_run}[run]
    assert main(["train", "fetchslide-export", str(folder), "--out", str(dest), *words]) == 2
    err = capsys.readouterr().err
    assert message in err and "leave it out" in err
    assert {p.name: p.read_bytes() for p in dest.iterdir()} == before
    # the options a mode reads are taken: the same words minus the ignored one work
    if run == "her" and words[0] == "--arm":
        assert main(["train", "fetchslide-export", str(folder), "--out", str(dest),
                     "--arm", "arm", "--episodes", "1", "--seed", "4"]) == 0
        assert load_policy(dest / "policy.pt").info["steps"] == json.loads(
            (dest / "arm.json").read_text())["policy_steps"]


# --- the HER options come from HERConfig ------------------------------------------------------

def her_hyperparameter_actions():
    import argparse

    from rlcourse_machinery.train._fetchslide import options

    parser = argparse.ArgumentParser()
    options.add_arguments(parser)
    group = next(g for g in parser._action_groups if g.title.startswith("her hyperparameters"))
    return {a.dest: a for a in group._group_actions}


def test_every_herconfig_field_is_an_option_and_every_her_option_a_field():
    from dataclasses import fields

    from rlcourse.deep.ddpg import HERConfig
    from rlcourse_machinery.train._fetchslide import options

    actions = her_hyperparameter_actions()
    assert list(actions) == [f.name for f in fields(HERConfig)] == list(options.her_options())
    for f in fields(HERConfig):
        action = actions[f.name]
        assert action.option_strings == ["--" + f.name.replace("_", "-")]
        assert action.type is f.type and action.default is None
        assert action.help.replace("%%", "%") == f"{f.metadata['help']} (default {f.default})"
    assert actions["relabel"].choices == ("future", "futureactual")
    # the removed options are gone from the command line
    assert not {"td3", "n_critics", "layer_norm", "policy_delay"} & set(actions)


def test_the_generated_options_are_checked_and_recorded(tmp_path, capsys):
    for words, message in [(["--actor-delay", 0], "--actor-delay must be positive, got 0"),
                           (["--random-eps", 2], "--random-eps must lie in [0, 1]"),
                           (["--future-warmup", -1], "--future-warmup must be 0 or more"),
                           (["--relabel", "final"], "invalid choice: 'final'"),
                           (["--td3"], "unrecognized arguments: --td3")]:
        assert train("--algo", "her", "--run-dir", tmp_path / "x", "--steps", 100, *words) == 2
        assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    from rlcourse_machinery.cli import build_parser
    from rlcourse_machinery.train._fetchslide import options

    words = ["train", "fetchslide", "--algo", "her", "--steps", "100", "--run-dir", "/tmp/r",
             "--workers", "0", "--eval-in-collector", "--no-buffer-chunks", "--hidden", "64",
             "--actor-delay", "2", "--noise-eps", "0.1"]
    args = build_parser(words).parse_args(words)
    recorded = options.command_line(args)
    assert recorded[:3] == ["rlcourse", "train", "fetchslide"]
    again = build_parser(["train", *recorded[2:]]).parse_args(["train", *recorded[2:]])
    assert vars(again) == vars(args)


def old_checkpoint(folder, **config):
    """Make the checkpoint in `folder` look as the earlier code wrote it: the removed
    options in its config dicts (`config` overriding their defaults)."""
    import torch

    from rlcourse.fetchslide import save_file

    state = torch.load(folder / "checkpoint.pt", weights_only=True)
    old = {"td3": False, "n_critics": 1, "layer_norm": False, "target_noise": 0.2,
           "target_noise_clip": 0.5, "policy_delay": 2, **config}
    state["config"] = {**state["config"], **old}
    state["agent"]["config"] = {**state["agent"]["config"], **old}
    del state["agent"]["buffer"]["stored"]
    save_file(folder / "checkpoint.pt", **state)


def test_a_checkpoint_of_the_earlier_trainer_resumes_unless_it_used_a_removed_option(
        her_run, tmp_path, capsys):
    import shutil

    old = tmp_path / "old"
    shutil.copytree(her_run, old)
    old_checkpoint(old)
    assert train("--algo", "her", "--run-dir", old, "--resume", "--steps", 300) == 0
    state = load_file(old / "checkpoint.pt")
    assert state["steps"] == 300 and "td3" not in state["config"]
    assert state["agent"]["buffer"]["stored"] == 6
    td3 = tmp_path / "td3"
    shutil.copytree(her_run, td3)
    old_checkpoint(td3, td3=True)
    before = (td3 / "checkpoint.pt").read_bytes()
    capsys.readouterr()
    assert train("--algo", "her", "--run-dir", td3, "--resume", "--steps", 300) == 2
    err = capsys.readouterr().err
    assert "was trained with td3=True" in err and "removed" in err
    assert (td3 / "checkpoint.pt").read_bytes() == before


# --- speed levers -----------------------------------------------------------------------------

def eval_rows(out, without=("train_seconds", "cpu_seconds")):
    return [{k: v for k, v in r.items() if k not in without} for r in rows(out / "eval.csv")]


def test_evaluating_in_the_collector_logs_the_same_rows_as_evaluating_inline(tmp_path):
    import torch

    words = ["--algo", "her", "--seed", 2, "--steps", 300, "--workers", 1, "--eval-every", 100,
             "--eval-episodes", 12, "--batch-size", 16, "--updates-per-cycle", 2,
             "--buffer-episodes", 10]
    inline, collector = tmp_path / "inline", tmp_path / "collector"
    assert train(*words, "--run-dir", inline) == 0
    assert train(*words, "--run-dir", collector, "--eval-in-collector") == 0
    assert [r["steps"] for r in eval_rows(inline)] == ["100", "200", "300"]
    assert eval_rows(collector) == eval_rows(inline)
    # the snapshots hold the weights each evaluation was asked for
    for name in ("policy_000000100.pt", "policy_000000300.pt"):
        a = torch.load(inline / "snapshots" / name, weights_only=True)
        b = torch.load(collector / "snapshots" / name, weights_only=True)
        assert a["eval_success"] == b["eval_success"] and a["steps"] == b["steps"]
        for key, value in a["actor"].items():
            assert torch.equal(value, b["actor"][key])
    state = load_file(collector / "checkpoint.pt")
    assert state["settings"]["eval_in_collector"] is True
    assert state["commands"][0]["argv"][-1] == "--eval-in-collector"


CHUNKED = ["--algo", "her", "--seed", 1, "--workers", 0, "--eval-every", 200,
           "--eval-episodes", 1, "--batch-size", 8, "--updates-per-cycle", 1,
           "--buffer-episodes", 3, "--checkpoint-minutes", 1e-9]     # a checkpoint each cycle


def buffer_of(out):
    """The replay buffer the checkpoint in `out` restores, whichever way it is stored."""
    from rlcourse.deep.her import HERBuffer
    from rlcourse_machinery.train._fetchslide import bufferfiles

    agent = load_file(out / "checkpoint.pt")["agent"]
    buffer = HERBuffer(3)
    if "buffer_chunks" in agent:
        assert "buffer" not in agent
        bufferfiles.load_chunks(out, buffer, agent["buffer_chunks"])
    else:
        buffer.load_state_dict(agent["buffer"])
    return buffer


def assert_same_runs(a, b):
    x, y = buffer_of(a), buffer_of(b)
    assert (x.size, x.next, x.stored) == (y.size, y.next, y.stored)
    for key in x.ARRAYS:
        np.testing.assert_array_equal(getattr(x, key), getattr(y, key))
    actor_a = load_file(a / "checkpoint.pt")["agent"]["actor"]
    actor_b = load_file(b / "checkpoint.pt")["agent"]["actor"]
    for key, value in actor_a.items():
        np.testing.assert_array_equal(value.numpy(), actor_b[key].numpy())
    assert eval_rows(a) == eval_rows(b)


def test_chunked_checkpoints_restore_the_same_buffer_as_whole_ones(tmp_path):
    import shutil

    full, chunked = tmp_path / "full", tmp_path / "chunked"
    assert train(*CHUNKED, "--steps", 400, "--run-dir", full) == 0
    assert train(*CHUNKED, "--steps", 400, "--run-dir", chunked, "--buffer-chunks") == 0
    # 8 episodes through a ring of 3: the chunk files still needed, and only those
    manifest = load_file(chunked / "checkpoint.pt")["agent"]["buffer_chunks"]
    assert (manifest["stored"], manifest["size"], manifest["next"]) == (8, 3, 2)
    assert [(c["first"], c["count"]) for c in manifest["chunks"]] == [(4, 2), (6, 2)]
    assert sorted(p.name for p in (chunked / "buffer").iterdir()) == [
        "episodes_0000000004.pt", "episodes_0000000006.pt"]
    assert "buffer" not in load_file(chunked / "checkpoint.pt")["agent"]
    assert_same_runs(full, chunked)
    # the old format (the whole buffer in checkpoint.pt) resumes, also into chunks
    converted = tmp_path / "converted"
    shutil.copytree(full, converted)
    assert train("--algo", "her", "--run-dir", full, "--resume", "--steps", 600) == 0
    assert train("--algo", "her", "--run-dir", converted, "--resume", "--steps", 600,
                 "--buffer-chunks") == 0
    # a kill after a chunk was written but before the checkpoint naming it: the chunk is
    # not read (a half-written one is never there: chunks are renamed into place complete)
    (chunked / "buffer" / "episodes_0000000008.pt").write_bytes(b"not the checkpoint's")
    (chunked / "buffer" / "episodes_0000000008.pt.x1.tmp").write_bytes(b"half a chunk")
    assert train("--algo", "her", "--run-dir", chunked, "--resume", "--steps", 600) == 0
    assert load_file(chunked / "checkpoint.pt")["settings"]["buffer_chunks"] is True
    assert_same_runs(full, chunked)
    assert_same_runs(full, converted)
    assert not list((chunked / "buffer").glob("*.tmp"))
    # and back: --no-buffer-chunks puts the whole buffer into the checkpoint again
    assert train("--algo", "her", "--run-dir", converted, "--resume", "--steps", 700,
                 "--no-buffer-chunks") == 0
    assert "buffer" in load_file(converted / "checkpoint.pt")["agent"]
    assert not list((converted / "buffer").iterdir())


def test_a_missing_chunk_is_named_when_resuming(tmp_path, capsys):
    out = tmp_path / "run"
    assert train(*CHUNKED, "--steps", 200, "--run-dir", out, "--buffer-chunks") == 0
    (out / "buffer" / "episodes_0000000002.pt").unlink()
    capsys.readouterr()
    assert train("--algo", "her", "--run-dir", out, "--resume", "--steps", 300) == 2
    assert "episodes_0000000002.pt is missing" in capsys.readouterr().err


@pytest.mark.slow      # five training processes, each starting torch and MuJoCo
def test_the_speed_bench_measures_each_lever_at_a_tiny_size(capsys):
    assert main(["bench", "fetchslide-speed", "--tiny", "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(result["levers"]) == {"today", "actor_delay 2", "eval in collector",
                                     "chunked checkpoints"}
    for lever in result["levers"].values():
        assert lever["steps"] == 200 and lever["cpu_ms_per_step_training_process"] > 0
    assert result["levers"]["actor_delay 2"]["actor_updates"] * 2 == result["levers"][
        "actor_delay 2"]["updates"]
    assert set(result["parts"]) >= {"ddpg_update_ms_1_threads", "collect_ms_per_episode",
                                    "checkpoint_whole_buffer_ms", "checkpoint_chunk_ms"}
