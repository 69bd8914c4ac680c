"""``rlcourse train ...``: a run writes into its own run folder and publishes only at the end.

A run that fails half way (an exception injected into its evaluation or training) or is
killed leaves the destination byte-identical; the same command then runs and publishes.
Tiny budgets keep each case to a few seconds.
"""

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rlcourse_machinery.cli import main
from rlcourse.errors import UsageError
from rlcourse_machinery.train import _runs

DATA = _runs.PACKAGE_DATA

# command, arguments (--out added), shipped files copied to the destination first, the
# function (module, name) that fails on its `calls`-th call, the published files
CASES = {
    "sarsa-schedules": (["--seeds", "0", "--episodes-scale", "0.001"],
                        ["frozenlake/sarsa_schedules.json"], ("sarsa_schedules", "train"), 2),
    "reinforce-frozenlake": (["--lrs", "0.1", "--seeds", "0", "--episodes", "50"],
                             ["reinforce/frozenlake.json"], ("reinforce_frozenlake", "train_run"),
                             2),
    "reinforce-soccer": (["--seeds", "0", "--episodes", "20", "--eval-every", "10",
                          "--eval-episodes", "4"],
                         ["reinforce/soccer.json"], ("reinforce_soccer", "win_rates"), 3),
    "reinforce-cartpole-variants": (["--seeds", "0", "--episodes", "5"],
                                    ["reinforce/cartpole_variants.json"],
                                    ("reinforce_cartpole_variants", "REINFORCE"), 2),
    "dqn-grids": (["--env", "robot", "--methods", "q-learning", "--seeds", "0",
                   "--steps", "1000"],
                  ["dqn_grids/grids.csv"], ("dqn_grids", "greedy_score"), 2),
    "cartpole": (["--algo", "dqn", "--seeds", "0", "--steps", "600", "--eval-every", "200",
                  "--eval-episodes", "2", "--save-policy"],
                 ["cartpole/curves.csv", "cartpole/dqn_diagnostics.csv", "cartpole/dqn.pt"],
                 ("cartpole", "CurveLogger._diagnose"), 2),
    "moving-obstacles": (["--seeds", "0", "--steps", "200", "--eval-every", "40",
                          "--eval-episodes", "2", "--save-policy"],
                         ["moving_obstacles/moving_obstacles.csv",
                          "moving_obstacles/moving_obstacles_a2c.pt"],
                         ("moving_obstacles", "evaluate_outcomes"), 2),
}


def snapshot(folder):
    """Every file under `folder` (FetchSlide's shipped folder aside: another command's)."""
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and "fetchslide" not in p.relative_to(folder).parts}


def destination(tmp_path, name, shipped):
    """A copy of the shipped files (and their sidecars) as the destination folder."""
    folder = tmp_path / "destination"
    folder.mkdir()
    for relative in shipped:
        for path in (DATA / relative, Path(str(DATA / relative) + _runs.SUFFIX)):
            if path.exists():
                shutil.copy(path, folder / path.name)
    return folder, str(folder)


class Injected(RuntimeError):
    pass


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_failed_run_leaves_the_destination_untouched_and_a_rerun_publishes(
        name, tmp_path, monkeypatch, capsys):
    import importlib

    argv, shipped, (module_name, function), calls = CASES[name]
    folder, out = destination(tmp_path, name, shipped)
    before = snapshot(folder)
    owner = importlib.import_module(f"rlcourse_machinery.train.{module_name}")
    *path, function = function.split(".")
    for attribute in path:
        owner = getattr(owner, attribute)
    original = getattr(owner, function)
    count = 0

    def failing(*args, **kwargs):
        nonlocal count
        count += 1
        if count == calls:
            raise Injected(f"{function} fails on call {calls}")
        return original(*args, **kwargs)

    run_dir = tmp_path / "run"
    command = ["train", name, *argv, "--out", out, "--run-dir", str(run_dir)]
    monkeypatch.setattr(owner, function, failing)
    with pytest.raises(Injected):
        main(command)
    assert count == calls                                   # it did fail mid-run
    assert snapshot(folder) == before                       # byte-identical, nothing new
    assert "nothing was published" in capsys.readouterr().err
    if name in ("cartpole", "moving-obstacles"):            # the checkpoint stayed in the run
        assert any(p.suffix == ".pt" for p in run_dir.iterdir())

    monkeypatch.undo()
    assert main(command) == 0
    after = snapshot(folder)
    published = [Path(p).name for p in shipped]
    for file in published:
        assert after[Path(file)] != before[Path(file)]
        sidecar = json.loads(after[Path(file + _runs.SUFFIX)])
        entry = sidecar["runs"][-1]
        assert entry["command"].startswith(f"rlcourse train {name} ")
        assert f"--out {out}" in entry["command"]
        assert set(_runs.FIELDS) <= set(entry)
        assert entry["seeds"] == [0] and entry["date"].startswith("20")
        assert entry["wall_seconds"] >= 0 and entry["cpu_seconds"] >= 0
    assert not [p for p in after if p.name.endswith(".tmp")]


def test_a_rerun_of_one_seed_keeps_the_other_rows_and_their_provenance(tmp_path):
    from rlcourse_machinery.train import dqn_grids

    folder, out = destination(tmp_path, "dqn-grids", ["dqn_grids/grids.csv"])
    shipped = dqn_grids.load_curves(folder / "grids.csv")
    assert main(["train", "dqn-grids", "--env", "robot", "--methods", "q-learning", "--seeds",
                 "0", "--steps", "1000", "--out", out]) == 0
    rows = dqn_grids.load_curves(folder / "grids.csv")
    ours = [(r["step"], r["mean_return"]) for r in rows
            if (r["env"], r["method"], r["seed"]) == ("robot", "q-learning", 0)]
    assert [s for s, _ in ours] == [500, 1000]
    others = [r for r in shipped if (r["env"], r["method"], r["seed"]) != ("robot", "q-learning", 0)]
    assert [r for r in rows if (r["env"], r["method"], r["seed"])
            != ("robot", "q-learning", 0)] == others
    runs = _runs.read_provenance(folder / "grids.csv")["runs"]
    assert runs[-1]["keys"] == [["robot", "q-learning", 0]]
    assert all(["robot", "q-learning", 0] not in r.get("keys", []) for r in runs[:-1])


def test_the_shipped_data_needs_publish_and_out_is_required(tmp_path, capsys):
    before = snapshot(DATA)
    assert main(["train", "sarsa-schedules", "--seeds", "0", "--out",
                 str(DATA / "frozenlake")]) == 2
    assert "add --publish" in capsys.readouterr().err
    relative = os.path.relpath(DATA / "cartpole", tmp_path)      # a relative --out too
    os.chdir(tmp_path)
    try:
        assert main(["train", "cartpole", "--algo", "dqn", "--out", relative]) == 2
        assert "inside the course's shipped data" in capsys.readouterr().err
        assert main(["train", "sarsa-schedules", "--out", str(tmp_path / "x"),
                     "--run-dir", str(DATA / "runs")]) == 2
        assert "--run-dir" in capsys.readouterr().err
    finally:
        os.chdir(Path(__file__).parent.parent)
    for command in (["train", "reinforce-soccer"], ["train", "reinforce-frozenlake"],
                    ["train", "reinforce-cartpole-variants"], ["train", "sarsa-schedules"],
                    ["train", "moving-obstacles"], ["train", "dqn-grids", "--env", "taxi"]):
        assert main([*command, "--seeds", "1"]) == 2
        assert "--out" in capsys.readouterr().err
    assert snapshot(DATA) == before


def test_out_is_a_folder_where_no_folder_takes_the_place_of_a_file(tmp_path):
    parser = argparse.ArgumentParser()
    _runs.add_arguments(parser, "")
    (tmp_path / "r.json").mkdir()
    with pytest.raises(UsageError, match="is a folder, where this command publishes a file"):
        _runs.Run("x", parser.parse_args(["--out", str(tmp_path)]), [0], ["r.json"])
    (tmp_path / "file").write_text("")
    args = parser.parse_args(["--out", str(tmp_path)])
    args.out = str(tmp_path / "file")             # made a file after the arguments were read
    with pytest.raises(UsageError, match="is a file"):
        _runs.Run("x", args, [0])
    with pytest.raises(UsageError, match="repeated"):
        _runs.Run("x", parser.parse_args(["--out", str(tmp_path)]), [1, 1])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "r.json"]


def test_write_atomic_keeps_the_old_file_when_the_write_fails(tmp_path, monkeypatch):
    path = tmp_path / "log.json"
    path.write_text("old")

    def broken(source, target):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OSError):
        _runs.write_atomic(path, "new")
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["log.json"]
    monkeypatch.undo()
    _runs.write_atomic(path, "new")
    assert path.read_text() == "new"


def test_bench_reinforce_cartpole_writes_its_log_atomically(tmp_path, monkeypatch):
    from rlcourse_machinery.bench import reinforce_cartpole

    log = tmp_path / "curves.json"
    log.write_text("old log")
    original, count = reinforce_cartpole.train_one, 0

    def failing(*args, **kwargs):
        nonlocal count
        count += 1
        if count == 2:
            raise Injected("second seed fails")
        return original(*args, **kwargs)

    argv = ["bench", "reinforce-cartpole", "--seeds", "0", "1", "--episodes", "10",
            "--eval-every", "10", "--eval-episodes", "2", "--save", str(log)]
    monkeypatch.setattr(reinforce_cartpole, "train_one", failing)
    with pytest.raises(Injected):
        main(argv)
    assert log.read_text() == "old log"
    monkeypatch.undo()
    assert main(argv) == 0
    written = json.loads(log.read_text())
    assert sorted(written["runs"]) == ["0", "1"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curves.json",
                                                          "curves.json" + _runs.SUFFIX]
    entry = _runs.read_provenance(log)["runs"][0]
    assert entry["command"] == ("rlcourse bench reinforce-cartpole --seeds 0 1 --episodes 10 "
                                f"--eval-every 10 --eval-episodes 2 --save {log}")
    assert entry["seeds"] == [0, 1] and set(_runs.FIELDS) <= set(entry)


@pytest.mark.slow
def test_a_killed_training_process_leaves_the_destination_untouched(tmp_path):
    folder, out = destination(tmp_path, "cartpole", ["cartpole/curves.csv", "cartpole/dqn.pt"])
    before = snapshot(folder)
    run_dir = tmp_path / "run"
    code = ("from rlcourse_machinery.cli import main; main(['train', 'cartpole', '--algo', 'dqn', "
            f"'--steps', '200000', '--eval-every', '100', '--eval-episodes', '1', "
            f"'--save-policy', '--out', {out!r}, '--run-dir', {str(run_dir)!r}])")
    process = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not (run_dir / "dqn.pt").exists():
            assert process.poll() is None, "the run ended before its first checkpoint"
            assert time.monotonic() < deadline, "no checkpoint within 120 s"
            time.sleep(0.1)
        time.sleep(0.5)                      # a few more evaluations and checkpoints
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    assert process.returncode == -signal.SIGKILL
    assert snapshot(folder) == before
