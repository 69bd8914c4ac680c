"""The command line of ``rlcourse train fetchslide``: options, their checks, the recorded command."""

from pathlib import Path

from rlcourse import arguments
from rlcourse.errors import UsageError

# Hyperparameters a user may set; on --resume they must match the checkpoint.
HER_OPTIONS = {"td3": bool, "batch_size": int, "updates_per_cycle": int,
               "episodes_per_cycle": int, "buffer_episodes": int, "gamma": float,
               "polyak": float, "actor_lr": float, "critic_lr": float, "replay_k": int,
               "relabel": str, "actual_fraction": float, "future_warmup": int,
               "random_eps": float, "noise_eps": float, "action_l2": float,
               "n_critics": int, "layer_norm": bool}
ELITE_OPTIONS = {"trajectories": int, "elite_fraction": float, "random_iterations": int,
                 "noise_std": float, "lr": float, "epochs_per_iteration": int,
                 "sorted_buffer": bool, "max_episode_steps": int, "buffer_size": int}
# Run options that only one algorithm has.
HER_RUN_OPTIONS = ("workers", "threads")
ELITE_RUN_OPTIONS = ("iterations", "forget_on_resume", "keep_checkpoints")
DEFAULT_ITERATIONS = 400            # the student report's N
CHECKPOINT_MINUTES = 5.0
CHOICES = {"relabel": ("future", "futureactual")}
HELP = {"relabel": "HER's goal relabelling: future (default) or futureactual (also the "
                   "desired goals of other stored episodes)",
        "actual_fraction": "futureactual: the fraction of goals borrowed from other episodes "
                           "(default 0.4)",
        "future_warmup": "futureactual: relabel as 'future' until the buffer holds so many "
                         "steps (default 25000)"}
FLAGS = {"td3": "TD3: twin critics, target smoothing, delayed actor",
         "layer_norm": "layer normalisation in the critics",
         "sorted_buffer": "keep the elite buffer sorted by return, dropping the worst "
                          "(the report's proposed fix 4.3)"}


def add_arguments(parser):
    parser.add_argument("--algo", choices=["her", "elite"], required=True,
                        help="her: DDPG/TD3 + hindsight replay; elite: the student report's "
                        "method")
    parser.add_argument("--steps", type=int, default=None, metavar="N",
                        help="total environment steps of the run (resumed runs included); "
                        "required for her; elite: default --iterations")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="run folder (outside the package): checkpoint.pt, eval.csv, "
                        "policy.pt, best_policy.pt, snapshots/ (her), iterations.csv (elite)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run whose checkpoint is in DIR")
    parser.add_argument("--seed", type=int, default=None, metavar="S", action=arguments.SEED,
                        help="random seed of a fresh run (default 0)")
    parser.add_argument("--max-minutes", type=float, default=None, metavar="M",
                        help="stop when the run's total training time (resumed runs "
                        "included) reaches M minutes; --resume keeps the run's limit unless "
                        "given a new one")
    parser.add_argument("--eval-every", type=int, default=None, metavar="STEPS",
                        help="evaluate every STEPS environment steps (default: her 10000, "
                        "elite every 10 iterations)")
    parser.add_argument("--eval-episodes", type=int, default=None, metavar="E",
                        help="deterministic episodes per evaluation (default 50)")
    parser.add_argument("--checkpoint-minutes", type=float, default=None, metavar="M",
                        help="write checkpoint.pt every M minutes of training (default 5; "
                        "the first is written at the start)")
    h = parser.add_argument_group("her only")
    h.add_argument("--workers", type=int, default=None, choices=[0, 1],
                   help="1 (default): collect episodes in a second process while this one "
                   "trains; 0: everything in one process")
    h.add_argument("--threads", type=int, default=None, metavar="T",
                   help="torch threads of the training process (default 1)")
    for name, kind in HER_OPTIONS.items():
        _add_option(h, name, kind)
    e = parser.add_argument_group("elite only (defaults: the student report's)")
    e.add_argument("--iterations", type=int, default=None, metavar="K",
                   help=f"total iterations of the run (default {DEFAULT_ITERATIONS}), "
                   "K x D x T steps")
    e.add_argument("--forget-on-resume", action="store_true",
                   help="on --resume drop the optimizer state and the elite buffer, as the "
                   "report's restarts did (to reproduce them)")
    e.add_argument("--keep-checkpoints", type=int, default=None, metavar="K",
                   help="also keep a copy of the checkpoint every K iterations in "
                   "DIR/checkpoints/ (to branch other runs from)")
    for name, kind in ELITE_OPTIONS.items():
        _add_option(e, name, kind)


def _add_option(group, name, kind):
    flag = "--" + name.replace("_", "-")
    if kind is bool:
        group.add_argument(flag, action="store_const", const=True, default=None,
                           help=FLAGS.get(name))
    else:
        group.add_argument(flag, type=kind, default=None, choices=CHOICES.get(name),
                           help=HELP.get(name))


def flag(name):
    return "--" + name.replace("_", "-")


def given(args, name):
    value = getattr(args, name, None)
    return value is not None and value is not False


def validate(args):
    """Check the command line; returns the run folder. Raises `UsageError` naming the fix."""
    own, foreign = ((HER_OPTIONS, ELITE_OPTIONS) if args.algo == "her"
                    else (ELITE_OPTIONS, HER_OPTIONS))
    foreign_run = ELITE_RUN_OPTIONS if args.algo == "her" else HER_RUN_OPTIONS
    wrong = [flag(n) for n in (*foreign, *foreign_run) if given(args, n)]
    if wrong:
        other = "elite" if args.algo == "her" else "her"
        raise UsageError(f"{', '.join(wrong)} {'is an option' if len(wrong) == 1 else 'are options'}"
                         f" of --algo {other}, not of --algo {args.algo}: leave "
                         f"{'it' if len(wrong) == 1 else 'them'} out")
    if args.steps is None and args.algo == "her":
        raise UsageError("--algo her needs --steps N (the run's total environment steps)")
    if args.steps is not None and getattr(args, "iterations", None) is not None:
        raise UsageError("give --steps or --iterations, not both")
    for name in ("steps", "iterations", "eval_every", "eval_episodes", "threads",
                 "keep_checkpoints", "batch_size", "updates_per_cycle", "episodes_per_cycle",
                 "buffer_episodes", "n_critics", "trajectories", "epochs_per_iteration",
                 "max_episode_steps", "buffer_size"):
        value = getattr(args, name, None)
        if value is not None and value <= 0:
            raise UsageError(f"{flag(name)} must be positive, got {value}")
    if getattr(args, "future_warmup", None) is not None and args.future_warmup < 0:
        raise UsageError(f"--future-warmup must be 0 or more steps, got {args.future_warmup}")
    for name in ("max_minutes", "checkpoint_minutes"):
        value = getattr(args, name, None)
        if value is not None and value <= 0:
            raise UsageError(f"{flag(name)} must be positive, got {value}")
    for name in ("gamma", "polyak", "random_eps", "actual_fraction", "elite_fraction"):
        value = getattr(args, name, None)
        if value is not None and not 0.0 <= value <= 1.0:
            raise UsageError(f"{flag(name)} must lie in [0, 1], got {value}")
    if getattr(args, "forget_on_resume", False) and not args.resume:
        raise UsageError("--forget-on-resume only applies with --resume")
    out = Path(args.out)
    check_not_package(out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file, not a folder")
    return out


def check_not_package(out):
    """Refuse a run folder inside the installed package (its data is what students load)."""
    import rlcourse

    package = Path(rlcourse.__file__).resolve().parent
    target = Path(out).resolve()
    if target == package or package in target.parents:
        raise UsageError(f"--out {out} lies inside the rlcourse package ({package}); train "
                         "into a folder outside it (say /work/runs/NAME), then publish the "
                         "result with `rlcourse train fetchslide-export RUN --out "
                         "rlcourse/data/fetchslide`")


def command_line(args):
    """The command that `args` stand for, as a list (recorded in the checkpoint)."""
    words = ["rlcourse", "train", "fetchslide", "--algo", args.algo]
    if args.steps is not None:
        words += ["--steps", str(args.steps)]
    words += ["--out", str(args.out)]
    if args.resume:
        words.append("--resume")
    for name in ("iterations", "seed", "max_minutes", "workers", "threads", "eval_every",
                 "eval_episodes", "checkpoint_minutes", "keep_checkpoints", "forget_on_resume",
                 *HER_OPTIONS, *ELITE_OPTIONS):
        value = getattr(args, name, None)
        if value is True:
            words.append(flag(name))
        elif value is not None and value is not False:
            words += [flag(name), str(value)]
    return words


def hyperparameters(args, names, base):
    """The run's hyperparameters: `base` (a config dict) overridden by the command line."""
    config = dict(base)
    for name in names:
        value = getattr(args, name, None)
        if value is not None:
            config[name] = value
    return config


def check_resume_options(args, names, stored):
    clashes = [f"{flag(n)} {getattr(args, n)} (checkpoint: {stored.get(n)})"
               for n in names if getattr(args, n, None) is not None
               and getattr(args, n) != stored.get(n)]
    if clashes:
        raise UsageError("these options differ from the checkpoint being resumed: "
                         + "; ".join(clashes) + ". Leave them out to continue the same run.")
