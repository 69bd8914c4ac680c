"""``rlcourse train fetchslide-export``: publish a finished FetchSlide run.

    rlcourse train fetchslide-export RUN --out rlcourse/data/fetchslide
    rlcourse train fetchslide-export ELITE_RUN --out rlcourse/data/fetchslide --name elite_report

A HER run: choose its best policy on held-out seeds (`rlcourse.train.fetchslide.export`) and
write ``policy.pt``, ``policy.json`` (with this command in it) and ``her_eval.csv``. An elite
run: write ``NAME_eval.csv``, ``NAME_iterations.csv`` and ``NAME.json``.
"""

NAME = "fetchslide-export"
HELP = "publish a finished FetchSlide run (HER: choose and ship its policy; elite: its logs)"


def add_arguments(parser):
    from rlcourse import arguments

    parser.add_argument("run_dir", metavar="RUN", help="the run folder of `train fetchslide`")
    parser.add_argument("--out", required=True, metavar="DIR", action=arguments.OUTPUT_FOLDER,
                        help="the folder to publish into (the shipped data: "
                        "rlcourse/data/fetchslide)")
    parser.add_argument("--name", default="elite", metavar="NAME",
                        help="elite runs: the files' name (default elite)")
    parser.add_argument("--episodes", type=int, default=100, metavar="N", action=arguments.COUNT,
                        help="HER: episodes of each selection score and of the report")
    parser.add_argument("--seed", type=int, default=0, metavar="S", action=arguments.SEED,
                        help="HER: the reported evaluation's episodes use seeds S .. S+N-1 "
                        "(default 0)")
    parser.add_argument("--select-seed", type=int, default=2_000_000, metavar="S",
                        action=arguments.SEED,
                        help="HER: the selection episodes use seeds from S (default 2000000)")
    parser.add_argument("--max-snapshots", type=int, default=None, metavar="K",
                        action=arguments.COUNT,
                        help="HER: consider only the K snapshots best by periodic evaluation")


def run(args):
    import sys
    from pathlib import Path

    from rlcourse.errors import UsageError
    from rlcourse.fetchslide import load_file
    from rlcourse.train._fetchslide.export import export, export_elite
    from rlcourse.train._fetchslide.runfolder import CHECKPOINT

    state = load_file(Path(args.run_dir) / CHECKPOINT, required=("algo",))
    command = " ".join(["rlcourse", "train", NAME] + sys.argv[3:]) if sys.argv[1:3] == [
        "train", NAME] else None
    if state["algo"] == "elite":
        record = export_elite(args.run_dir, args.out, args.name, command=command)
        return {"elite": args.name, "iterations": record["iterations"], "out": args.out}
    record = export(args.run_dir, args.out, episodes=args.episodes, seed_start=args.seed,
                    select_seed_start=args.select_seed, max_snapshots=args.max_snapshots,
                    command=command)
    return {"exported_from": record["exported_from"], "policy_steps": record["policy_steps"],
            "success_rate": record["evaluation"]["success_rate"], "out": args.out}
