"""``rlcourse train fetchslide-export``: publish a finished FetchSlide run.

    rlcourse train fetchslide-export RUN --out rlcourse/data/fetchslide
    rlcourse train fetchslide-export ELITE_RUN --out rlcourse/data/fetchslide --name elite_report
    rlcourse train fetchslide-export HER_RUN --out rlcourse/data/fetchslide --name her_gamma095

A HER run: choose its best policy on held-out seeds
(`rlcourse_machinery.train.fetchslide.export`) and write ``policy.pt``, ``policy.json`` (with
this command in it) and ``her_eval.csv``. An elite
run: write ``NAME_eval.csv``, ``NAME_iterations.csv`` and ``NAME.json``. A HER run with
``--name``: record it as an arm (`export_arm`: its chosen policy and the shipped one scored
on the same disjoint seed ranges) without replacing the shipped policy.
"""

NAME = "fetchslide-export"


DEFAULTS = {"episodes": 100, "seed": 0, "select_seed": 2_000_000, "ranges": 3, "refine": 5,
            "refine_episodes": 400}
# the HER options each kind of export reads; any other one given would be ignored: refused
USES = {
    "elite": (),
    "her": ("episodes", "seed", "select_seed", "max_snapshots", "refine", "refine_episodes"),
    "her --arm": ("arm", "episodes", "seed"),            # the choice itself is recorded
    "her --name": ("episodes", "seed", "select_seed", "ranges", "max_snapshots", "refine",
                   "refine_episodes"),
}
WHY_NOT = {
    "elite": "an elite run's export copies its record and logs; these choose and score a "
             "HER policy",
    "her": "--ranges scores an arm record: add --name NAME",
    "her --arm": "--arm ships the choice its record made, on the selection seeds and "
                 "snapshots recorded there; record the run again with --name to change them",
}


def _refuse_ignored_options(args, mode):
    ignored = [k for k in ("arm", "episodes", "seed", "select_seed", "ranges", "max_snapshots",
                           "refine", "refine_episodes")
               if getattr(args, k) is not None and k not in USES[mode]]
    if ignored:
        from rlcourse.errors import UsageError

        given = ", ".join("--" + k.replace("_", "-") for k in ignored)
        raise UsageError(f"{given} would be ignored for {args.run_dir} ({WHY_NOT[mode]}): "
                         "leave it out")


def add_arguments(parser):
    from rlcourse_machinery import arguments

    parser.add_argument("run_dir", metavar="RUN", help="the run folder of `train fetchslide`")
    parser.add_argument("--out", required=True, metavar="DIR", action=arguments.OUTPUT_FOLDER,
                        help="the folder to publish into (the shipped data: "
                        "rlcourse/data/fetchslide)")
    # dest: `args.name` is the train command's own name (rlcourse_machinery.cli)
    parser.add_argument("--name", dest="record_name", default=None, metavar="NAME",
                        help="publish the run's record as NAME.json and NAME_eval.csv (elite "
                        "runs: always, default elite; HER runs: an arm compared with the "
                        "shipped policy, whose policy.pt is left as it is)")
    # the HER options default to None so that `run` can refuse those a mode would ignore
    parser.add_argument("--episodes", type=int, default=None, metavar="N",
                        action=arguments.COUNT,
                        help="HER: episodes of each selection score and of the report "
                        f"(default {DEFAULTS['episodes']})")
    parser.add_argument("--seed", type=int, default=None, metavar="S", action=arguments.SEED,
                        help="HER: the reported evaluation's episodes use seeds S .. S+N-1 "
                        f"(default {DEFAULTS['seed']})")
    parser.add_argument("--select-seed", type=int, default=None, metavar="S",
                        action=arguments.SEED,
                        help="HER: the selection episodes use seeds from S (default "
                        f"{DEFAULTS['select_seed']})")
    parser.add_argument("--ranges", type=int, default=None, metavar="K", action=arguments.COUNT,
                        help="HER with --name: score the arm and the shipped policy on K "
                        f"disjoint ranges of N seeds from S (default {DEFAULTS['ranges']})")
    parser.add_argument("--arm", default=None, metavar="NAME",
                        help="HER: ship the policy that the arm record NAME.json in --out "
                        "chose for this run (--name NAME), without choosing again")
    parser.add_argument("--max-snapshots", type=int, default=None, metavar="K",
                        action=arguments.COUNT,
                        help="HER: consider only the K snapshots best by periodic evaluation")
    parser.add_argument("--refine", type=int, default=None, metavar="K", action=arguments.COUNT,
                        help="HER: score the K best candidates again on more episodes "
                        f"(default {DEFAULTS['refine']})")
    parser.add_argument("--refine-episodes", type=int, default=None, metavar="N",
                        action=arguments.COUNT,
                        help="HER: the episodes of that second score (default "
                        f"{DEFAULTS['refine_episodes']})")


def run(args):
    import sys
    from pathlib import Path

    from rlcourse.errors import UsageError
    from rlcourse.fetchslide import load_file
    from rlcourse_machinery.train._fetchslide.export import export, export_arm, export_elite
    from rlcourse_machinery.train._fetchslide.runfolder import CHECKPOINT

    if args.arm is not None and args.record_name is not None:
        raise UsageError(f"--arm {args.arm} ships a recorded arm's policy and --name "
                         f"{args.record_name} records an arm: give one of them")
    state = load_file(Path(args.run_dir) / CHECKPOINT, required=("algo",))
    command = " ".join(["rlcourse", "train", NAME] + sys.argv[3:]) if sys.argv[1:3] == [
        "train", NAME] else None
    mode = "elite" if state["algo"] == "elite" else (
        "her --name" if args.record_name is not None else
        "her --arm" if args.arm is not None else "her")
    _refuse_ignored_options(args, mode)
    for key, value in DEFAULTS.items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    if mode == "elite":
        name = args.record_name or "elite"
        record = export_elite(args.run_dir, args.out, name, command=command)
        return {"elite": name, "iterations": record["iterations"], "out": args.out}
    if mode == "her --name":
        record = export_arm(args.run_dir, args.out, args.record_name, episodes=args.episodes,
                            ranges=args.ranges, seed_start=args.seed,
                            select_seed_start=args.select_seed,
                            max_snapshots=args.max_snapshots, refine=args.refine,
                            refine_episodes=args.refine_episodes, command=command)
        return {"arm": args.record_name, "policy_steps": record["policy_steps"],
                "success_rates": [e["success_rate"] for e in record["evaluation"]],
                "shipped_success_rates": None if record["shipped_policy_evaluation"] is None
                else [e["success_rate"] for e in record["shipped_policy_evaluation"]],
                "beats_shipped_policy": record["beats_shipped_policy"], "out": args.out}
    record = export(args.run_dir, args.out, episodes=args.episodes, seed_start=args.seed,
                    select_seed_start=args.select_seed, max_snapshots=args.max_snapshots,
                    refine=args.refine, refine_episodes=args.refine_episodes,
                    command=command, arm=args.arm)
    return {"exported_from": record["exported_from"], "policy_steps": record["policy_steps"],
            "success_rate": record["evaluation"]["success_rate"], "out": args.out}
