"""Numbers that docstrings and comments quote from shipped results match those files."""

import csv
import json
import re
from pathlib import Path

import rlcourse
import rlcourse_machinery
from rlcourse_machinery.train._runs import PACKAGE_DATA

SOURCE = Path(rlcourse.__file__).parent
MACHINERY = Path(rlcourse_machinery.__file__).parent


def _first_solved(rows, threshold=475.0):
    return next((int(r["step"]) for r in rows if float(r["mean_return"]) >= threshold), None)


def test_dqn_docstring_solve_steps_are_the_shipped_curves():
    text = re.sub(r"\s+", " ", (SOURCE / "deep" / "dqn.py").read_text())
    quoted = re.search(r"at ([\d,]+), ([\d,]+), ([\d,]+), ([\d,]+) and ([\d,]+) steps for "
                       r"seeds 0-4", text)
    assert quoted, "dqn.py's docstring no longer quotes the five seeds' solve steps"
    with open(PACKAGE_DATA / "cartpole" / "curves.csv", newline="") as file:
        rows = [r for r in csv.DictReader(file) if (r["algo"], r["variant"]) == ("dqn", "full")]
    shipped = [_first_solved([r for r in rows if r["seed"] == str(s)]) for s in range(5)]
    assert [int(q.replace(",", "")) for q in quoted.groups()] == shipped
    assert max(shipped) <= 50_000


def test_frozenlake_comment_on_sarsa_schedules_is_the_shipped_result():
    text = re.sub(r"\s*#\s*", " ", (MACHINERY / "bench" / "frozenlake.py").read_text())
    quoted = re.search(r"succeeds in ([\d.]+)-([\d.]+) of 10,000 episodes with the linear "
                       r"schedule and in ([\d.]+)-([\d.]+) with the harmonic one \(higher on "
                       r"(\d) of the 5 seeds\)", text)
    assert quoted, "bench/frozenlake.py no longer quotes the shipped SARSA schedules"
    result = json.loads((PACKAGE_DATA / "frozenlake" / "sarsa_schedules.json").read_text())
    assert result["evaluation_episodes"] == 10_000
    success = {(r["schedule"], r["seed"]): r["success"] for r in result["runs"]}
    linear = [success["linear", s] for s in range(5)]
    harmonic = [success["harmonic", s] for s in range(5)]
    assert [float(q) for q in quoted.groups()[:4]] == [
        round(min(linear), 3), round(max(linear), 3), round(min(harmonic), 3),
        round(max(harmonic), 3)]
    assert int(quoted.group(5)) == sum(h > l for h, l in zip(harmonic, linear))

