"""The command line of ``rlcourse train fetchslide``: options, their checks, the recorded command.

The HER hyperparameters are not listed here: each field of `rlcourse.deep.ddpg.HERConfig`
is one option (``--batch-size`` for ``batch_size``), with the field's type, help text,
choices and check (`her_options`).
"""

import argparse
from dataclasses import MISSING, fields
from functools import cache
from pathlib import Path

from rlcourse_machinery import arguments
from rlcourse.errors import UsageError

# Hyperparameters of the elite method a user may set; on --resume they must match the
# checkpoint (the HER ones: `her_options`).
ELITE_OPTIONS = {"trajectories": int, "elite_fraction": float, "random_iterations": int,
                 "noise_std": float, "lr": float, "epochs_per_iteration": int,
                 "sorted_buffer": bool, "max_episode_steps": int, "buffer_size": int}
# Run options that only one algorithm has (a resumed run may change them).
HER_RUN_OPTIONS = ("workers", "threads", "eval_in_collector", "buffer_chunks")
ELITE_RUN_OPTIONS = ("iterations", "forget_on_resume", "keep_checkpoints")
DEFAULT_ITERATIONS = 400            # the student report's N
CHECKPOINT_MINUTES = 5.0
FLAGS = {"sorted_buffer": "keep the elite buffer sorted by return, dropping the worst "
                          "(the report's proposed fix 4.3)"}
CHECKS = {"positive": ("must be positive", lambda v: v > 0),
          "non-negative": ("must be 0 or more", lambda v: v >= 0),
          "fraction": ("must lie in [0, 1]", lambda v: 0.0 <= v <= 1.0)}


@cache
def her_fields():
    """The fields of `HERConfig`: one command-line option each."""
    from rlcourse.deep.ddpg import HERConfig

    return fields(HERConfig)


def her_options():
    """The names of the HER hyperparameters (on --resume they must match the checkpoint)."""
    return tuple(f.name for f in her_fields())


def add_her_options(group):
    """One option per `HERConfig` field: ``--NAME`` of the field's type, its help text (and
    default), its choices. Each defaults to None: not given, the config's default."""
    for f in her_fields():
        if f.type not in (int, float, str) or f.default is MISSING:
            raise TypeError(f"HERConfig.{f.name}: only int, float and str fields with a "
                            "default become options")
        choices, metavar = f.metadata["choices"], f.metadata["metavar"]
        if not choices:
            metavar = metavar or {int: "N", float: "X", str: "S"}[f.type]
        text = f"{f.metadata['help']} (default {f.default})"
        group.add_argument(flag(f.name), type=f.type, default=None, choices=choices,
                           metavar=metavar, help=text.replace("%", "%%"))   # argparse's %


def add_arguments(parser):
    parser.add_argument("--algo", choices=["her", "elite"], required=True,
                        help="her: DDPG + hindsight replay; elite: the student report's "
                        "method")
    parser.add_argument("--steps", type=int, default=None, metavar="N",
                        help="total environment steps of the run (resumed runs included); "
                        "required for her; elite: default --iterations")
    parser.add_argument("--run-dir", required=True, metavar="DIR",
                        help="the run's folder (outside the package): checkpoint.pt, eval.csv, "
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
    h = parser.add_argument_group("her only: how the run uses the machine (--resume may "
                                  "change these)")
    h.add_argument("--workers", type=int, default=None, choices=[0, 1],
                   help="1 (default): collect episodes in a second process while this one "
                   "trains; 0: everything in one process")
    h.add_argument("--threads", type=int, default=None, metavar="T",
                   help="torch threads of the training process (default 1)")
    h.add_argument("--eval-in-collector", action=argparse.BooleanOptionalAction,
                   default=None,
                   help="run the periodic evaluations in the collecting process, off the "
                   "training core (useful with --workers 1; the rows are the same, written "
                   "a few cycles later); default off, kept by --resume")
    h.add_argument("--buffer-chunks", action=argparse.BooleanOptionalAction, default=None,
                   help="checkpoints write only the episodes stored since the last one, "
                   "into DIR/buffer/, instead of the whole replay buffer into "
                   "checkpoint.pt; default off, kept by --resume")
    add_her_options(parser.add_argument_group(
        "her hyperparameters (rlcourse.deep.ddpg.HERConfig; --resume keeps the run's)"))
    e = parser.add_argument_group("elite only (defaults: the student report's)")
    e.add_argument("--iterations", type=int, default=None, metavar="K",
                   help=f"total iterations of the run (default {DEFAULT_ITERATIONS}), "
                   "K x D x T steps")
    e.add_argument("--forget-on-resume", action="store_true", default=None,
                   help="on --resume drop the optimizer state and the elite buffer, as the "
                   "report's restarts did (to reproduce them)")
    e.add_argument("--keep-checkpoints", type=int, default=None, metavar="K",
                   help="also keep a copy of the checkpoint every K iterations in "
                   "DIR/checkpoints/ (to branch other runs from)")
    for name, kind in ELITE_OPTIONS.items():
        _add_option(e, name, kind)


def _add_option(group, name, kind):
    if kind is bool:
        group.add_argument(flag(name), action="store_const", const=True, default=None,
                           help=FLAGS.get(name))
    else:
        group.add_argument(flag(name), type=kind, default=None)


def flag(name):
    return "--" + name.replace("_", "-")


def given(args, name):
    return getattr(args, name, None) is not None


def validate(args):
    """Check the command line; returns the run folder. Raises `UsageError` naming the fix."""
    foreign = ((*ELITE_OPTIONS, *ELITE_RUN_OPTIONS) if args.algo == "her"
               else (*her_options(), *HER_RUN_OPTIONS))
    wrong = [flag(n) if getattr(args, n) is not False else "--no-" + flag(n)[2:]
             for n in foreign if given(args, n)]
    if wrong:
        other = "elite" if args.algo == "her" else "her"
        raise UsageError(f"{', '.join(wrong)} {'is an option' if len(wrong) == 1 else 'are options'}"
                         f" of --algo {other}, not of --algo {args.algo}: leave "
                         f"{'it' if len(wrong) == 1 else 'them'} out")
    if args.steps is None and args.algo == "her":
        raise UsageError("--algo her needs --steps N (the run's total environment steps)")
    if args.steps is not None and getattr(args, "iterations", None) is not None:
        raise UsageError("give --steps or --iterations, not both")
    checks = [(name, "positive") for name in (
        "steps", "iterations", "eval_every", "eval_episodes", "threads", "keep_checkpoints",
        "max_minutes", "checkpoint_minutes", "trajectories", "epochs_per_iteration",
        "max_episode_steps", "buffer_size")] + [("elite_fraction", "fraction")]
    if args.algo == "her":
        checks += [(f.name, f.metadata["check"]) for f in her_fields() if f.metadata["check"]]
    for name, check in checks:
        value = getattr(args, name, None)
        message, holds = CHECKS[check]
        if value is not None and not holds(value):
            raise UsageError(f"{flag(name)} {message}, got {value}")
    if getattr(args, "forget_on_resume", False) and not args.resume:
        raise UsageError("--forget-on-resume only applies with --resume")
    out = Path(args.run_dir)
    check_not_package(out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--run-dir {out} is a file, not a folder")
    return out


def check_not_package(out):
    """Refuse a run folder inside the installed package (its data is what students load)."""
    import rlcourse

    package = Path(rlcourse.__file__).resolve().parent
    target = Path(out).resolve()
    if target == package or package in target.parents:
        raise UsageError(f"--run-dir {out} lies inside the rlcourse package ({package}); train "
                         "into a folder outside it (say runs/NAME), then publish the "
                         "result with `rlcourse train fetchslide-export RUN --out "
                         "rlcourse/data/fetchslide`")


def command_line(args):
    """The command that `args` stand for, as a list (recorded in the checkpoint)."""
    words = ["rlcourse", "train", "fetchslide", "--algo", args.algo]
    if args.steps is not None:
        words += ["--steps", str(args.steps)]
    words += ["--run-dir", str(args.run_dir)]
    if args.resume:
        words.append("--resume")
    her = her_options() if args.algo == "her" else ()
    for name in ("iterations", "seed", "max_minutes", "workers", "threads", "eval_every",
                 "eval_episodes", "checkpoint_minutes", "keep_checkpoints", "forget_on_resume",
                 *her, *ELITE_OPTIONS):
        value = getattr(args, name, None)
        if value is True:
            words.append(flag(name))
        elif value is not None and value is not False:
            words += [flag(name), str(value)]
    for name in ("eval_in_collector", "buffer_chunks"):     # --NAME / --no-NAME
        value = getattr(args, name, None)
        if value is not None:
            words.append(flag(name) if value else "--no-" + flag(name)[2:])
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
