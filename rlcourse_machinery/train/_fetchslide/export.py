"""Shipping a finished FetchSlide run into ``rlcourse/data/fetchslide`` (the only way data
gets there: ``rlcourse train fetchslide`` refuses to train into the package)."""

import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from rlcourse.errors import UsageError
from rlcourse_machinery.train._fetchslide.results import (ELITE_EVAL_FIELDS, EVAL_CSV, ITERATION_FIELDS,
                                                versions, write_rows)
from rlcourse_machinery.train._fetchslide.runfolder import CHECKPOINT, SNAPSHOTS


def _her_run_state(run_dir):
    """The checkpoint of the HER run in `run_dir` (refused for an elite run)."""
    from rlcourse.fetchslide import load_file

    state = load_file(run_dir / CHECKPOINT, required=("kind", "algo", "steps", "history"))
    if state["algo"] != "her":
        raise UsageError(f"{run_dir} is a run of --algo {state['algo']}: export ships a HER "
                         "policy; use export_elite (--name) for an elite run's record")
    return state


def choose_policy(run_dir, episodes=100, select_seed_start=2_000_000, max_snapshots=None,
                  refine=5, refine_episodes=400):
    """Choose the best policy of the HER run in `run_dir` on held-out seeds.

    The candidates are the run's latest ``policy.pt``, its ``best_policy.pt`` (best on the
    periodic evaluation) and the policies in ``snapshots/`` (the `max_snapshots` best by
    their periodic evaluation, when given). Each is scored on `episodes` episodes seeded from
    `select_seed_start`; the `refine` best are scored again on `refine_episodes` further
    seeds (one 100-episode score is uncertain by about +-0.05, too much to rank 40 policies
    by), and the one with the most successes in all its episodes is chosen. Returns
    ``(state, name, policy, choice)``: the run's checkpoint, the chosen file's name in the
    run folder, the policy, and the record of the choice (every candidate's score).
    """
    from rlcourse.fetchslide import evaluate_policy, load_policy

    run_dir = Path(run_dir)
    state = _her_run_state(run_dir)
    names = [n for n in ("policy.pt", "best_policy.pt") if (run_dir / n).is_file()]
    snapshots = sorted((run_dir / SNAPSHOTS).glob("*.pt"))
    if max_snapshots is not None:
        def periodic(path):
            return float(load_policy(path).info.get("eval_success", -1.0))
        snapshots = sorted(snapshots, key=periodic, reverse=True)[:max_snapshots]
    names += [f"{SNAPSHOTS}/{path.name}" for path in snapshots]
    candidates = {}
    for name in names:
        policy = load_policy(run_dir / name)
        chosen = evaluate_policy(policy, episodes, select_seed_start)
        candidates[name] = (float(chosen["success"].mean()), policy)
        print(f"{name}: steps {policy.info.get('steps')}, success "
              f"{candidates[name][0]:.2f} on seeds {select_seed_start}..", file=sys.stderr)
    ranked = sorted(candidates, key=lambda n: candidates[n][0], reverse=True)[:refine]
    refined = {}
    for n in ranked:
        more = evaluate_policy(candidates[n][1], refine_episodes, select_seed_start + episodes)
        refined[n] = (candidates[n][0] * episodes + float(more["success"].sum())) / (
            episodes + refine_episodes)
        print(f"{n}: success {refined[n]:.3f} on {episodes + refine_episodes} episodes",
              file=sys.stderr)
    name = max(refined, key=refined.get)
    choice = {
        "run_folder": str(run_dir), "exported_from": name, "max_snapshots": max_snapshots,
        "selection": {n: round(candidates[n][0], 4) for n in candidates},
        "selection_steps": {n: candidates[n][1].info.get("steps") for n in candidates},
        "selection_seeds": [select_seed_start, select_seed_start + episodes - 1],
        "refined": {n: round(refined[n], 4) for n in refined},
        "refined_seeds": [select_seed_start, select_seed_start + episodes + refine_episodes - 1],
    }
    return state, name, candidates[name][1], choice


def _recorded_choice(run_dir, dest, arm):
    """The choice that `export_arm` recorded in ``dest/ARM.json`` for the run in `run_dir`,
    checked against the run folder as it is now."""
    from rlcourse.fetchslide import load_file

    record_file = dest / f"{arm}.json"
    if not record_file.is_file():
        raise UsageError(f"no arm record {record_file}: record the run first with --name {arm}")
    record = json.loads(record_file.read_text())
    if not _same_folder(record.get("run_folder"), run_dir):
        raise UsageError(f"{record_file} records the run {record.get('run_folder')}, not "
                         f"{run_dir}: give that run folder or another --arm")
    state = _her_run_state(run_dir)
    name = record["exported_from"]
    steps = int(load_file(run_dir / name, required=("steps",))["steps"])
    if steps != record["policy_steps"]:
        raise UsageError(f"{run_dir / name} holds the policy after {steps} steps, the record "
                         f"chose it after {record['policy_steps']}: record the run again")
    keys = ("run_folder", "exported_from", "max_snapshots", "selection", "selection_steps",
            "selection_seeds", "refined", "refined_seeds")
    return state, name, {k: record.get(k) for k in keys}


def _evaluation(result):
    return {"episodes": len(result["seeds"]), "seeds": result["seeds"].tolist(),
            "success_rate": float(result["success"].mean()),
            "mean_final_distance": round(float(result["final_distance"].mean()), 4),
            "success": result["success"].astype(int).tolist(),
            "final_distance": np.round(result["final_distance"], 4).tolist(),
            "puck_moved": np.round(np.linalg.norm(result["final"] - result["start"],
                                                  axis=1), 4).tolist()}


def _run_record(state):
    return {"algo": state["algo"], "config": state["config"], "commands": state["commands"]}


def export(run_dir, dest, episodes=100, seed_start=0, select_seed_start=2_000_000,
           elite_run=None, max_snapshots=None, refine=5, refine_episodes=400, command=None,
           arm=None):
    """Ship the best policy of the HER run in `run_dir` into `dest` (rlcourse/data/fetchslide).

    `choose_policy` chooses it on held-out seeds, or, with `arm`, the choice recorded in
    ``dest/ARM.json`` by `export_arm` for this run is taken as it is (the same procedure,
    not repeated). The policy is then evaluated on the reported seeds ``seed_start ..
    seed_start + episodes - 1`` (seeds not used to choose it, so the reported number carries
    no selection bias). Writes ``policy.pt`` (actor and normaliser only), ``policy.json``
    (the training and export commands, steps, time, versions, the evaluation and its seeds)
    and ``her_eval.csv``; with `elite_run`, also `export_elite`'s files for it.
    """
    from rlcourse.fetchslide import evaluate_policy, load_file, load_policy, save_file

    run_dir, dest = Path(run_dir), Path(dest)
    if arm is None:
        state, name, policy, choice = choose_policy(run_dir, episodes, select_seed_start,
                                                    max_snapshots, refine, refine_episodes)
    else:
        state, name, choice = _recorded_choice(run_dir, dest, arm)
        policy = load_policy(run_dir / name)
    result = evaluate_policy(policy, episodes, seed_start)
    dest.mkdir(parents=True, exist_ok=True)
    shipped = load_file(run_dir / name)
    save_file(dest / "policy.pt", **shipped)
    record = {
        "policy": "policy.pt", **_run_record(state), "export_command": command,
        "run_folder": choice["run_folder"], "exported_from": name,
        "chosen_by": f"the arm record {arm}.json" if arm else "this export",
        "policy_steps": int(shipped["steps"]),
        "policy_train_seconds": round(float(shipped["train_seconds"]), 1),
        "run_steps_at_export": int(state["steps"]),
        "run_train_seconds_at_export": round(float(state["train_seconds"]), 1),
        "run_cpu_seconds_at_export": round(float(state.get("cpu_seconds", 0.0)), 1),
        **{k: choice[k] for k in ("selection", "selection_steps", "selection_seeds", "refined",
                                  "refined_seeds")},
        "evaluation": _evaluation(result),
        "versions": versions(),
        "exported": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    (dest / "policy.json").write_text(json.dumps(record, indent=1) + "\n")
    shutil.copyfile(run_dir / EVAL_CSV, dest / "her_eval.csv")
    if elite_run is not None:
        export_elite(elite_run, dest)
    return record


def _same_folder(recorded, run_dir):
    return recorded is not None and Path(recorded).resolve() == Path(run_dir).resolve()


def _refuse_another_records_name(dest, name, run_dir):
    """A record is ``NAME.json`` with its ``NAME_*.csv``: publishing under a name replaces
    only the same run's earlier record, never another result's files (``her_eval.csv``
    belongs to ``policy.json``)."""
    if not name or any(c in name for c in "/\\") or name.startswith("."):
        raise UsageError(f"--name {name!r}: give a plain file name such as her_gamma095")
    record_file = dest / f"{name}.json"
    if record_file.is_file():
        try:
            folder = json.loads(record_file.read_text()).get("run_folder")
        except (ValueError, AttributeError):
            folder = None
        if not _same_folder(folder, run_dir):
            raise UsageError(f"{record_file} is the record of another run ({folder}): "
                             "choose another --name")
    elif any(dest.glob(f"{name}_*.csv")):
        raise UsageError(f"{dest} already has files named {name}_*.csv that belong to another "
                         "result: choose another --name")


def export_arm(run_dir, dest, name, episodes=100, ranges=3, seed_start=0,
               select_seed_start=2_000_000, max_snapshots=None, refine=5, refine_episodes=400,
               command=None):
    """Record an experiment ("arm") of a HER run in `dest` without shipping its policy.

    Chooses the run's best policy as `export` would (`choose_policy`, among the
    `max_snapshots` best snapshots), then scores it and the policy shipped in `dest` (when
    there is one) on the same `ranges` disjoint ranges of `episodes` seeds from
    `seed_start`: the course's target is judged per range. Writes ``NAME_eval.csv`` (the
    run's periodic evaluations) and ``NAME.json`` (commands, configuration, steps, training
    and CPU time, the choice, both scores per range, ``beats_shipped_policy``: more successes
    over all the ranges, the versions of the training and of the export); ``policy.pt`` is
    left as it is: ship the arm with ``export(..., arm=NAME)`` if it is the better one.
    """
    from rlcourse.fetchslide import evaluate_policy, load_file, load_policy

    run_dir, dest = Path(run_dir), Path(dest)
    _refuse_another_records_name(dest, name, run_dir)
    state, chosen, policy, choice = choose_policy(run_dir, episodes, select_seed_start,
                                                  max_snapshots, refine, refine_episodes)
    starts = [seed_start + k * episodes for k in range(ranges)]

    def by_range(p):
        return [_evaluation(evaluate_policy(p, episodes, s)) for s in starts]

    arm = by_range(policy)
    shipped = by_range(load_policy(dest / "policy.pt")) if (dest / "policy.pt").is_file() else None
    shipped_from = None
    if shipped is not None and (dest / "policy.json").is_file():
        shipped_record = json.loads((dest / "policy.json").read_text())
        shipped_from = {k: shipped_record.get(k) for k in ("run_folder", "exported_from",
                                                           "policy_steps", "exported")}
    record = {
        **_run_record(state), "export_command": command, **choice,
        "policy_steps": int(load_file(run_dir / chosen)["steps"]),
        "steps": int(state["steps"]),
        "train_seconds": round(float(state["train_seconds"]), 1),
        "cpu_seconds": round(float(state.get("cpu_seconds", 0.0)), 1),
        "ranges": [[s, s + episodes - 1] for s in starts],
        "evaluation": arm,
        "shipped_policy": shipped_from,
        "shipped_policy_evaluation": shipped,
        "beats_shipped_policy": None if shipped is None else bool(
            sum(sum(e["success"]) for e in arm) > sum(sum(e["success"]) for e in shipped)),
        "versions": state.get("versions"),
        "export_versions": versions(),      # the machine that scored the policies
        "exported": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(run_dir / EVAL_CSV, dest / f"{name}_eval.csv")
    (dest / f"{name}.json").write_text(json.dumps(record, indent=1) + "\n")
    return record


def export_elite(run_dir, dest, name="elite", command=None):
    """Ship the record of the elite run in `run_dir`: ``NAME_eval.csv`` (the periodic
    evaluations), ``NAME_iterations.csv`` (every iteration) and ``NAME.json`` (commands,
    configuration, steps, iterations, training and CPU time, versions), all from its
    checkpoint, so that the three agree even while the run goes on."""
    from rlcourse.fetchslide import load_file

    run_dir, dest = Path(run_dir), Path(dest)
    _refuse_another_records_name(dest, name, run_dir)
    state = load_file(run_dir / CHECKPOINT, required=("kind", "algo", "steps", "agent"))
    if state["algo"] != "elite":
        raise UsageError(f"{run_dir} is a run of --algo {state['algo']}, not an elite run")
    dest.mkdir(parents=True, exist_ok=True)
    write_rows(dest / f"{name}_eval.csv", state["history"], ELITE_EVAL_FIELDS)
    write_rows(dest / f"{name}_iterations.csv", state.get("iterations", []), ITERATION_FIELDS)
    record = {"algo": "elite", "config": state["config"], "commands": state["commands"],
              "export_command": command, "run_folder": str(run_dir),
              "steps": int(state["steps"]), "iterations": int(state["agent"]["iteration"]),
              "train_seconds": round(float(state["train_seconds"]), 1),
              "cpu_seconds": round(float(state.get("cpu_seconds", 0.0)), 1),
              "versions": state.get("versions"),
              "exported": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    (dest / f"{name}.json").write_text(json.dumps(record, indent=1) + "\n")
    return record
