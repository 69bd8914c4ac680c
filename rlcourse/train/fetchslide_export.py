"""``rlcourse train fetchslide-export``: publish a finished FetchSlide run.

    rlcourse train fetchslide-export RUN --to rlcourse/data/fetchslide
    rlcourse train fetchslide-export ELITE_RUN --to rlcourse/data/fetchslide --name elite_report

A HER run: choose its best policy on held-out seeds (`rlcourse.train.fetchslide.export`) and
write ``policy.pt``, ``policy.json`` (with this command in it) and ``her_eval.csv``. An elite
run: write ``NAME_eval.csv``, ``NAME_iterations.csv`` and ``NAME.json``.
"""

NAME = "fetchslide-export"
HELP = "publish a finished FetchSlide run (HER: choose and ship its policy; elite: its logs)"


def add_arguments(parser):
    parser.add_argument("run_dir", metavar="RUN", help="the run folder of `train fetchslide`")
    parser.add_argument("--to", required=True, metavar="DEST",
                        help="where to write (the shipped data: rlcourse/data/fetchslide)")
    parser.add_argument("--name", default="elite", metavar="NAME",
                        help="elite runs: the files' name (default elite)")
    parser.add_argument("--episodes", type=int, default=100, metavar="N",
                        help="HER: episodes of each selection score and of the report")
    parser.add_argument("--seed-start", type=int, default=0, metavar="S",
                        help="HER: the reported evaluation's first seed (default 0)")
    parser.add_argument("--select-seed-start", type=int, default=2_000_000, metavar="S",
                        help="HER: the first seed of the selection episodes")
    parser.add_argument("--max-snapshots", type=int, default=None, metavar="K",
                        help="HER: consider only the K snapshots best by periodic evaluation")


def run(args):
    import sys
    from pathlib import Path

    from rlcourse.errors import UsageError
    from rlcourse.fetchslide import load_file
    from rlcourse.train._fetchslide.export import export, export_elite
    from rlcourse.train._fetchslide.runfolder import CHECKPOINT

    if args.episodes <= 0:
        raise UsageError(f"--episodes must be positive, got {args.episodes}")
    state = load_file(Path(args.run_dir) / CHECKPOINT, required=("algo",))
    command = " ".join(["rlcourse", "train", NAME] + sys.argv[3:]) if sys.argv[1:3] == [
        "train", NAME] else None
    if state["algo"] == "elite":
        record = export_elite(args.run_dir, args.to, args.name, command=command)
        return {"elite": args.name, "iterations": record["iterations"], "to": args.to}
    record = export(args.run_dir, args.to, episodes=args.episodes, seed_start=args.seed_start,
                    select_seed_start=args.select_seed_start, max_snapshots=args.max_snapshots,
                    command=command)
    return {"exported_from": record["exported_from"], "policy_steps": record["policy_steps"],
            "success_rate": record["evaluation"]["success_rate"], "to": args.to}
