"""Every shipped result in rlcourse/data/ (FetchSlide's folder has its own records) has a
provenance sidecar ``FILE.provenance.json``: the exact command, the git commit, the package
versions, the seeds, the date, the wall and CPU time ("unknown" where nobody recorded it)."""

import csv
import json
from pathlib import Path

import pytest

from rlcourse_machinery.train import _runs

DATA = _runs.PACKAGE_DATA
SHIPPED = sorted(p for p in DATA.rglob("*") if p.is_file()
                 and not p.name.endswith(_runs.SUFFIX)
                 and not p.relative_to(DATA).parts[0] == "fetchslide"
                 and p.name != "__init__.py" and "__pycache__" not in p.parts)
# the key columns of the CSVs that merge several commands' rows (the last is the seed)
KEYS = {"curves.csv": ("algo", "variant", "seed"), "dqn_diagnostics.csv": ("variant", "seed"),
        "grids.csv": ("env", "method", "seed")}


# runs shipped before the commands recorded their commit (and some of their other fields);
# no file may gain one: every newer run records every field
LEGACY_RUNS = {"curves.csv": 8, "grids.csv": 4, "dqn_diagnostics.csv": 3,
               "moving_obstacles_a2c.pt": 1, "a2c.pt": 1, "dqn.pt": 1,
               "cartpole_variants.json": 1, "cartpole_curves.json": 1, "frozenlake.json": 1,
               "frozenlake_tables.npz": 1, "sarsa_schedules.json": 1}


def test_the_shipped_results_are_found():
    names = {p.name for p in SHIPPED}
    assert {"curves.csv", "dqn.pt", "grids.csv", "soccer.json", "frozenlake.json",
            "sarsa_schedules.json", "moving_obstacles.csv"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(DATA)))
def test_every_shipped_file_has_provenance(path):
    record = _runs.read_provenance(path)
    assert record["file"] == path.name and record["runs"]
    for run in record["runs"]:
        missing = [f for f in _runs.FIELDS if f not in run]
        assert not missing, f"{path.name}: provenance without {missing}"
        unknown = [f for f in _runs.FIELDS if run[f] == _runs.UNKNOWN]
        if run["commit"] != _runs.UNKNOWN:    # recorded by the command: every field known
            assert not unknown, f"{path.name}: a recorded run without {unknown}"
            assert run["command"].startswith("rlcourse ") and len(run["commit"]) == 40
            assert all(run[f] >= 0 for f in ("wall_seconds", "cpu_seconds"))
            assert run["seeds"] and all(isinstance(s, int) for s in run["seeds"])
            assert run["packages"]["torch"] and run["date"][:2] == "20"
        else:                                  # shipped before the commands recorded it
            assert run["shipped_in"] and all(len(s["commit"]) == 40 for s in run["shipped_in"])
    legacy = sum(run["commit"] == _runs.UNKNOWN for run in record["runs"])
    assert legacy <= LEGACY_RUNS.get(path.name, 0), \
        f"{path.name}: {legacy} runs without a recorded commit; publish with the command"


@pytest.mark.parametrize("name", sorted(KEYS))
def test_a_merged_csv_names_the_run_behind_every_row(name):
    path = next(p for p in SHIPPED if p.name == name)
    key = KEYS[name]
    with open(path, newline="") as file:
        in_file = {(*(r[k] for k in key[:-1]), int(r[key[-1]])) for r in csv.DictReader(file)}
    runs = _runs.read_provenance(path)["runs"]
    covered = [tuple(k) for run in runs for k in run["keys"]]
    assert len(covered) == len(set(covered)), "a row group claimed by two runs"
    assert set(covered) == in_file
    for run in runs:                           # a run's seeds are those of its keys
        assert run["seeds"] == sorted({k[-1] for k in run["keys"]})


def test_seeds_recorded_for_the_json_results_are_those_in_the_files():
    soccer = json.loads((DATA / "reinforce" / "soccer.json").read_text())
    assert _runs.read_provenance(DATA / "reinforce" / "soccer.json")["runs"][0]["seeds"] \
        == sorted(map(int, soccer["vs_random"]))
    lake = json.loads((DATA / "frozenlake" / "sarsa_schedules.json").read_text())
    record = _runs.read_provenance(DATA / "frozenlake" / "sarsa_schedules.json")["runs"][0]
    assert record["seeds"] == sorted({r["seed"] for r in lake["runs"]})
    assert record["wall_seconds"] == lake["seconds"]


def test_a_file_without_a_sidecar_is_named(tmp_path):
    (tmp_path / "x.csv").write_text("")
    with pytest.raises(Exception, match="x.csv has no provenance"):
        _runs.read_provenance(tmp_path / "x.csv")


def test_the_sidecar_of_a_new_run_records_this_checkout(tmp_path):
    import argparse

    parser = argparse.ArgumentParser()
    _runs.add_arguments(parser, "")
    parser.add_argument("--seeds", type=int, nargs="+")
    args = parser.parse_args(["--out", str(tmp_path), "--seeds", "3", "4"])
    run = _runs.Run("demo", args, args.seeds, ["r.json"])
    run.publish({"r.json": "{}"})
    entry = _runs.read_provenance(tmp_path / "r.json")["runs"][0]
    assert entry["command"] == f"rlcourse train demo --out {tmp_path} --seeds 3 4"
    assert entry["seeds"] == [3, 4] and set(entry["packages"]) >= {"python", "numpy", "torch"}
    commit, _ = _runs.git_commit()
    assert entry["commit"] == commit
    assert not run.folder.exists()             # the default run folder goes once published
    assert Path(tmp_path / "r.json").read_text() == "{}"


def test_a_run_records_the_code_it_started_with_and_a_change_during_it(tmp_path, monkeypatch):
    import argparse

    parser = argparse.ArgumentParser()
    _runs.add_arguments(parser, "")
    states = iter([("a" * 40, []), ("b" * 40, ["rlcourse/deep/dqn.py"])])
    monkeypatch.setattr(_runs, "git_commit", lambda: next(states))
    run = _runs.Run("demo", parser.parse_args(["--out", str(tmp_path)]), [0], ["r.json"])
    run.publish({"r.json": "{}"})                # a commit landed while the run trained
    entry = _runs.read_provenance(tmp_path / "r.json")["runs"][0]
    assert entry["commit"] == "a" * 40 and entry["uncommitted_changes"] == []
    assert entry["code_at_publish"] == {"commit": "b" * 40,
                                        "uncommitted_changes": ["rlcourse/deep/dqn.py"]}
    monkeypatch.setattr(_runs, "git_commit", lambda: ("c" * 40, []))
    run = _runs.Run("demo", parser.parse_args(["--out", str(tmp_path)]), [0], ["r.json"])
    run.publish({"r.json": "{}"})                # nothing changed: no second state
    assert "code_at_publish" not in _runs.read_provenance(tmp_path / "r.json")["runs"][-1]
