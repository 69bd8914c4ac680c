"""``rlcourse train fetchslide``: train a FetchSlide policy with HER or the seed's elite method.

    rlcourse train fetchslide --algo her --steps 1000000 --out runs/her [--resume] [--seed S]

DIR receives ``checkpoint.pt`` (everything needed to continue: networks, optimizer state,
observation normaliser, replay or elite buffer, random-number states, counters and the
evaluation history), written atomically every few minutes, so a kill at any moment leaves
the last one intact; ``eval.csv`` (one row per periodic evaluation); ``policy.pt`` (the
latest actor and normaliser, what `rlcourse.load_policy` reads) and ``best_policy.pt`` (the
one with the best periodic evaluation); ``snapshots/policy_<steps>.pt`` (the HER actor at
every periodic evaluation, 0.6 MB each, from which `export` chooses). ``--resume`` continues the run in DIR: the total
steps and training time accumulate across sessions (the seed report's "training resets",
solved).
"""

import csv
import io
import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from rlcourse.errors import UsageError
from rlcourse.fetchslide import EPISODE_STEPS

NAME = "fetchslide"
HELP = "train a FetchSlide policy (HER or the seed report's elite-batch method)"
CHECKPOINT = "checkpoint.pt"
SNAPSHOTS = "snapshots"
COLLECTOR_DIED = "the collecting process died"
EVAL_CSV = "eval.csv"
EVAL_SEED_START = 1_000_000     # evaluation seeds, far from the benchmark's usual 0 .. 99
KIND = "rlcourse-fetchslide-checkpoint"
POLICY_KIND = "rlcourse-fetchslide-policy"
CSV_FIELDS = ["steps", "episodes", "updates", "train_seconds", "cpu_seconds", "success_rate",
              "mean_final_distance", "train_success", "loss", "actor_loss", "iterations",
              "buffer"]

# Hyperparameters a user may set; on --resume they must match the checkpoint.
HER_OPTIONS = {"td3": bool, "batch_size": int, "updates_per_cycle": int,
               "episodes_per_cycle": int, "buffer_episodes": int, "gamma": float,
               "polyak": float, "actor_lr": float, "critic_lr": float, "replay_k": int,
               "random_eps": float, "noise_eps": float, "action_l2": float}
ELITE_OPTIONS = {"trajectories": int, "elite_fraction": float, "random_iterations": int,
                 "noise_std": float, "lr": float, "epochs_per_iteration": int,
                 "sorted_buffer": bool, "max_episode_steps": int, "buffer_size": int}


def add_arguments(parser):
    parser.add_argument("--algo", choices=["her", "elite"], required=True,
                        help="her: DDPG/TD3 + hindsight replay; elite: seed 002's method")
    parser.add_argument("--steps", type=int, default=None, metavar="N",
                        help="total environment steps of the run (resumed runs included); "
                        "required for her; elite defaults to --iterations")
    parser.add_argument("--iterations", type=int, default=None, metavar="K",
                        help="elite only: total iterations of the run (default 400, the "
                        "student report's), K x D x T steps")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="run folder: checkpoint.pt, eval.csv, policy.pt, best_policy.pt, "
                        "snapshots/")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run whose checkpoint is in DIR")
    parser.add_argument("--seed", type=int, default=None, metavar="S",
                        help="random seed of a fresh run (default 0)")
    parser.add_argument("--max-minutes", type=float, default=None, metavar="M",
                        help="stop when the run's total training time reaches M minutes")
    parser.add_argument("--workers", type=int, default=None, choices=[0, 1],
                        help="1 (default for her): collect episodes in a second process "
                        "while this one trains; 0: everything in one process")
    parser.add_argument("--threads", type=int, default=1, metavar="T",
                        help="torch threads of the training process (default 1; with "
                        "--workers 1 the collector runs beside it)")
    parser.add_argument("--eval-every", type=int, default=None, metavar="STEPS",
                        help="evaluate every STEPS environment steps (default 10000)")
    parser.add_argument("--eval-episodes", type=int, default=None, metavar="E",
                        help="deterministic episodes per evaluation (default 50)")
    parser.add_argument("--forget-on-resume", action="store_true",
                        help="elite only: on --resume drop the optimizer state and the elite "
                        "buffer, as the seed report's restarts did (to reproduce them)")
    parser.add_argument("--keep-checkpoints", type=int, default=None, metavar="K",
                        help="elite only: also keep a copy of the checkpoint every K "
                        "iterations in DIR/checkpoints/ (to branch other runs from)")
    parser.add_argument("--checkpoint-minutes", type=float, default=5.0, metavar="M",
                        help="write checkpoint.pt every M minutes of training (default 5)")
    g = parser.add_argument_group("HER hyperparameters (defaults: baselines' her)")
    g.add_argument("--td3", action="store_const", const=True, default=None,
                   help="TD3: twin critics, target smoothing, delayed actor")
    for name, kind in HER_OPTIONS.items():
        if kind is not bool:
            g.add_argument("--" + name.replace("_", "-"), type=kind, default=None)
    e = parser.add_argument_group("elite hyperparameters (defaults: seed 002)")
    e.add_argument("--sorted-buffer", action="store_const", const=True, default=None,
                   help="keep the elite buffer sorted by return, dropping the worst "
                   "(the report's proposed fix 4.3)")
    for name, kind in ELITE_OPTIONS.items():
        if kind is not bool:
            e.add_argument("--" + name.replace("_", "-"), type=kind, default=None)


# --- helpers ----------------------------------------------------------------------------------

def versions():
    """The versions of the packages that shape a result."""
    import gymnasium
    import mujoco
    import torch

    import rlcourse

    try:
        from importlib.metadata import version

        robotics = version("gymnasium-robotics")
    except Exception:  # pragma: no cover - metadata missing
        robotics = "unknown"
    return {"python": sys.version.split()[0], "numpy": np.__version__,
            "torch": torch.__version__, "gymnasium": gymnasium.__version__,
            "gymnasium-robotics": robotics, "mujoco": mujoco.__version__,
            "rlcourse": rlcourse.__version__}


def write_csv(path, rows):
    """Write the evaluation history atomically (temporary file, then rename)."""
    path = Path(path)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_FIELDS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: row.get(k, "") for k in CSV_FIELDS})
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_text(buffer.getvalue())
    os.replace(temporary, path)


def _policy_state(actor, normalizer, algo, config, extra=None):
    state = {"kind": POLICY_KIND, "algo": algo, "hidden": config["hidden"],
             "layers": config["layers"], "actor": {k: v.clone() for k, v in
                                                  actor.state_dict().items()},
             "normalizer": None if normalizer is None else normalizer.state_dict(),
             "obs_clip": config.get("obs_clip", None)}
    state.update(extra or {})
    return state


def save_policy(path, actor, normalizer, algo, config, extra=None):
    """The small file `rlcourse.load_policy` reads: actor weights and normaliser only."""
    from rlcourse.fetchslide import save_file

    state = {"kind": POLICY_KIND, "algo": algo, "hidden": config["hidden"],
             "layers": config["layers"], "actor": {k: v.clone() for k, v in
                                                  actor.state_dict().items()},
             "normalizer": None if normalizer is None else normalizer.state_dict(),
             "obs_clip": config.get("obs_clip", None)}
    state.update(extra or {})
    return save_file(path, **state)


def evaluate(policy_fn, seeds, envs=None, steps=None):
    """Deterministic episodes from ``reset(seed=s)``, `len(envs)` at a time (lockstep).

    `policy_fn` maps a batch of 28 flat inputs (n, 28) to actions (n, 4). Each episode runs
    `steps` steps (default 50, the standard episode). Returns the per-episode success (0/1
    at the last step) and final puck-goal distance (m); with `steps` given, also whether the
    goal was reached at any step.
    """
    from rlcourse.fetchslide import flatten_obs, make_env

    envs = envs or [make_env().unwrapped for _ in range(10)]
    horizon = EPISODE_STEPS if steps is None else int(steps)
    successes, distances, reached = [], [], []
    for start in range(0, len(seeds), len(envs)):
        chunk = seeds[start:start + len(envs)]
        current = [env.reset(seed=int(s))[0] for env, s in zip(envs, chunk)]
        infos = [None] * len(chunk)
        ever = np.zeros(len(chunk), bool)
        for _ in range(horizon):
            x = np.stack([flatten_obs(o) for o in current])
            actions = np.asarray(policy_fn(x), dtype=np.float32)
            for i in range(len(chunk)):
                current[i], _, _, _, infos[i] = envs[i].step(actions[i])
                ever[i] |= bool(infos[i]["is_success"])
        for o, info in zip(current, infos):
            successes.append(float(info["is_success"]))
            distances.append(float(np.linalg.norm(o["achieved_goal"] - o["desired_goal"])))
        reached += ever.tolist()
    if steps is None:
        return np.array(successes), np.array(distances)
    return np.array(successes), np.array(distances), np.array(reached, float)


class _Stop:
    """Turns SIGTERM into a clean stop (a last checkpoint), like Ctrl-C."""

    def __init__(self):
        self.requested = False

    def __enter__(self):
        try:
            self.previous = signal.signal(signal.SIGTERM, self._handler)
        except ValueError:          # not the main thread
            self.previous = None
        return self

    def _handler(self, signum, frame):
        self.requested = True

    def __exit__(self, *exc):
        if self.previous is not None:
            signal.signal(signal.SIGTERM, self.previous)


def command_line(args):
    """The command that `args` stand for, as a list (recorded in the checkpoint)."""
    words = ["rlcourse", "train", NAME, "--algo", args.algo]
    if args.steps is not None:
        words += ["--steps", str(args.steps)]
    if getattr(args, "iterations", None) is not None:
        words += ["--iterations", str(args.iterations)]
    words += ["--out", str(args.out)]
    if args.resume:
        words.append("--resume")
    for name in ("seed", "max_minutes", "workers", "eval_every", "eval_episodes",
                 *HER_OPTIONS, *ELITE_OPTIONS):
        value = getattr(args, name, None)
        if value is True:
            words.append("--" + name.replace("_", "-"))
        elif value is not None and value is not False:
            words += ["--" + name.replace("_", "-"), str(value)]
    if args.forget_on_resume:
        words.append("--forget-on-resume")
    if args.threads != 1:
        words += ["--threads", str(args.threads)]
    if getattr(args, "keep_checkpoints", None):
        words += ["--keep-checkpoints", str(args.keep_checkpoints)]
    if args.checkpoint_minutes != 5.0:
        words += ["--checkpoint-minutes", str(args.checkpoint_minutes)]
    return words


def time_left(steps, target, seconds_this_session, steps_this_session, train_seconds, limit):
    """Seconds left: until `target` steps at this session's rate, or until the time `limit`."""
    left = float("inf")
    if steps_this_session > 0:
        left = (target - steps) * seconds_this_session / steps_this_session
    if limit is not None:
        left = min(left, limit - train_seconds)
    return max(0.0, left)


def format_seconds(seconds):
    if seconds == float("inf"):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


# --- checkpoints ------------------------------------------------------------------------------

def _load_run(out, algo):
    from rlcourse.fetchslide import load_file

    path = out / CHECKPOINT
    if path.is_dir():
        raise UsageError(f"--resume: {path} is a folder, not a checkpoint file; move it "
                         "away (nothing in it was touched) and resume from a real checkpoint")
    if not path.is_file():
        raise UsageError(f"--resume: no checkpoint at {path}; start a fresh run without "
                         "--resume, or point --out at the run folder")
    state = load_file(path, required=("kind", "algo", "config", "agent", "steps"))
    if state["kind"] != KIND:
        raise UsageError(f"{path} is not a FetchSlide training checkpoint (kind "
                         f"{state['kind']!r})")
    if state["algo"] != algo:
        raise UsageError(f"{path} is a checkpoint of --algo {state['algo']}, not --algo "
                         f"{algo}: resume with --algo {state['algo']}")
    return state


def _hyperparameters(args, names, base):
    """The run's hyperparameters: `base` (a config dict) overridden by the command line."""
    config = dict(base)
    for name in names:
        value = getattr(args, name, None)
        if value is not None:
            config[name] = value
    return config


def _check_resume_options(args, names, stored):
    clashes = [f"--{n.replace('_', '-')} {getattr(args, n)} (checkpoint: {stored[n]})"
               for n in names if getattr(args, n, None) is not None
               and getattr(args, n) != stored[n]]
    if clashes:
        raise UsageError("these options differ from the checkpoint being resumed: "
                         + "; ".join(clashes) + ". Leave them out to continue the same run.")


def _validate(args):
    if args.steps is None and args.algo == "her":
        raise UsageError("--algo her needs --steps N (the run's total environment steps)")
    if args.steps is not None and args.iterations is not None:
        raise UsageError("give --steps or --iterations, not both")
    if args.steps is not None and args.steps <= 0:
        raise UsageError(f"--steps must be positive, got {args.steps}")
    if args.iterations is not None and args.iterations <= 0:
        raise UsageError(f"--iterations must be positive, got {args.iterations}")
    for name in ("eval_every", "eval_episodes", "batch_size", "updates_per_cycle",
                 "episodes_per_cycle", "buffer_episodes", "trajectories",
                 "epochs_per_iteration", "max_episode_steps", "buffer_size"):
        value = getattr(args, name, None)
        if value is not None and value <= 0:
            raise UsageError(f"--{name.replace('_', '-')} must be positive, got {value}")
    if args.threads <= 0:
        raise UsageError(f"--threads must be positive, got {args.threads}")
    if args.max_minutes is not None and args.max_minutes <= 0:
        raise UsageError(f"--max-minutes must be positive, got {args.max_minutes}")
    if args.checkpoint_minutes <= 0:
        raise UsageError(f"--checkpoint-minutes must be positive, got {args.checkpoint_minutes}")
    for name in ("gamma", "polyak", "random_eps", "elite_fraction"):
        value = getattr(args, name, None)
        if value is not None and not 0.0 <= value <= 1.0:
            raise UsageError(f"--{name.replace('_', '-')} must lie in [0, 1], got {value}")
    if args.resume and args.seed is not None:
        raise UsageError("--seed applies to a fresh run; a resumed run keeps its seed "
                         "(leave --seed out)")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file, not a folder")
    if not args.resume and (out / CHECKPOINT).exists():
        raise UsageError(f"{out / CHECKPOINT} exists: continue that run with --resume, or "
                         "choose a new --out folder (nothing was overwritten)")
    return out


def _restore(args, out, kind, options, config_class, agent_class, what):
    """Rebuild a run from its checkpoint: ``(state, config, agent, rng)``, with clear errors."""
    import torch

    state = _load_run(out, kind)
    if kind == "elite":      # runs from before T was an option ran 50-step trajectories
        state["config"].setdefault("max_episode_steps", EPISODE_STEPS)
    _check_resume_options(args, options, state["config"])
    try:
        config = config_class(**state["config"])
    except TypeError as error:
        raise UsageError(f"{out / CHECKPOINT} was written by another version of the "
                         f"trainer ({error})") from None
    agent = agent_class(config, seed=state["seed"])
    try:
        agent.load_state_dict(state["agent"])
    except (KeyError, ValueError, RuntimeError) as error:
        raise UsageError(f"{out / CHECKPOINT} does not match {what} "
                         f"({type(error).__name__}: {error})") from None
    rng = np.random.default_rng()
    rng.bit_generator.state = state["rng"]
    torch.set_rng_state(state["torch_rng"])
    return state, config, agent, rng


# --- HER --------------------------------------------------------------------------------------

def _her(args, out, stop):
    import torch

    from rlcourse.deep.her import HERAgent, HERConfig
    from rlcourse.fetchslide import save_file
    from rlcourse.progress import progress
    from rlcourse.deep.her import make_collector

    torch.set_num_threads(args.threads)
    if args.resume:
        state, config, agent, rng = _restore(args, out, "her", HER_OPTIONS, HERConfig, HERAgent,
                                             "the HER networks")
        run = {k: state[k] for k in ("seed", "steps", "episodes", "cycles", "train_seconds",
                                     "cpu_seconds", "history", "commands", "best_success",
                                     "settings")}
    else:
        seed = 0 if args.seed is None else args.seed
        config = HERConfig(**_hyperparameters(args, HER_OPTIONS, HERConfig().to_dict()))
        agent = HERAgent(config, seed=seed)
        rng = np.random.default_rng(seed)
        run = {"seed": seed, "steps": 0, "episodes": 0, "cycles": 0, "train_seconds": 0.0,
               "cpu_seconds": 0.0, "history": [], "commands": [], "best_success": -1.0,
               "settings": {"eval_every": args.eval_every or 10_000,
                            "eval_episodes": args.eval_episodes or 50,
                            "workers": 1 if args.workers is None else args.workers}}
    settings = run["settings"]
    for name in ("eval_every", "eval_episodes", "workers"):
        if getattr(args, name) is not None:
            settings[name] = getattr(args, name)
    run["commands"].append({"argv": command_line(args),
                            "started_steps": run["steps"],
                            "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
    out.mkdir(parents=True, exist_ok=True)

    def checkpoint():
        save_file(out / CHECKPOINT, kind=KIND, algo="her", config=config.to_dict(),
                  agent=agent.state_dict(), rng=rng.bit_generator.state,
                  torch_rng=torch.get_rng_state(), versions=versions(), **run)
        save_policy(out / "policy.pt", agent.actor, agent.normalizer, "her", config.to_dict(),
                    {"steps": run["steps"], "train_seconds": run["train_seconds"]})

    from rlcourse.fetchslide import make_env
    eval_envs = [make_env().unwrapped for _ in range(10)]
    eval_seeds = list(range(EVAL_SEED_START, EVAL_SEED_START + settings["eval_episodes"]))
    collector = make_collector(settings["workers"], config.episodes_per_cycle)
    steps_per_cycle = config.episodes_per_cycle * 50
    recent = []
    losses = [np.nan, np.nan]

    def request():
        seeds = rng.integers(0, 2**31 - 1, config.episodes_per_cycle)
        collector.submit(agent.policy_weights(), seeds, int(rng.integers(2**63 - 1)),
                         config.random_eps, config.noise_eps)

    last_checkpoint = time.monotonic()
    started = time.monotonic()
    base_seconds = run["train_seconds"]
    base_cpu, cpu_started = run["cpu_seconds"], time.process_time()
    limit = None if args.max_minutes is None else args.max_minutes * 60.0
    session_steps = run["steps"]
    bar = progress(total=args.steps, initial=min(run["steps"], args.steps), unit="step",
                   desc="her", dynamic_ncols=True, file=sys.stderr,
                   mininterval=2.0 if sys.stderr.isatty() else 30.0)
    reason = "steps reached"
    try:
        request()
        while run["steps"] < args.steps:
            if stop.requested:
                reason = "stopped by a signal"
                break
            if limit is not None and run["train_seconds"] >= limit:
                reason = f"--max-minutes {args.max_minutes} reached"
                break
            try:
                episodes = collector.result()
                request()                 # the collector works while this process trains
            except (EOFError, OSError):   # the collecting process died (killed, out of memory)
                reason = COLLECTOR_DIED
                break
            for episode in episodes:
                agent.buffer.store(episode)
                recent.append(episode["success"])
            recent = recent[-100:]
            agent.update_normalizer(episodes, rng)
            for _ in range(config.updates_per_cycle):
                lq, lpi = agent.update(rng)
                losses = [lq, losses[1] if lpi is None else lpi]
            agent.update_targets()
            run["steps"] += steps_per_cycle
            run["episodes"] += len(episodes)
            run["cycles"] += 1
            run["train_seconds"] = base_seconds + time.monotonic() - started
            run["cpu_seconds"] = base_cpu + time.process_time() - cpu_started
            bar.update(steps_per_cycle)
            left = time_left(run["steps"], args.steps, time.monotonic() - started,
                             run["steps"] - session_steps, run["train_seconds"], limit)
            bar.set_postfix(success=f"{np.mean(recent):.2f}", left=format_seconds(left),
                            refresh=False)
            if run["steps"] % settings["eval_every"] < steps_per_cycle:
                succ, dist = evaluate(agent.act_flat, eval_seeds, eval_envs)
                row = {"steps": run["steps"], "episodes": run["episodes"],
                       "updates": agent.updates,
                       "train_seconds": round(run["train_seconds"], 1),
                       "cpu_seconds": round(run["cpu_seconds"], 1),
                       "success_rate": round(float(succ.mean()), 4),
                       "mean_final_distance": round(float(dist.mean()), 4),
                       "train_success": round(float(np.mean(recent)), 4),
                       "loss": round(losses[0], 6), "actor_loss": round(losses[1], 6)}
                run["history"].append(row)
                write_csv(out / EVAL_CSV, run["history"])
                bar.write(json.dumps(row), file=sys.stderr)
                snapshot = {"steps": run["steps"], "train_seconds": row["train_seconds"],
                            "eval_success": row["success_rate"]}
                save_policy(out / SNAPSHOTS / f"policy_{run['steps']:09d}.pt", agent.actor,
                            agent.normalizer, "her", config.to_dict(), snapshot)
                if row["success_rate"] >= run["best_success"]:
                    run["best_success"] = row["success_rate"]
                    save_policy(out / "best_policy.pt", agent.actor, agent.normalizer, "her",
                                config.to_dict(), snapshot)
            if time.monotonic() - last_checkpoint >= args.checkpoint_minutes * 60:
                checkpoint()
                last_checkpoint = time.monotonic()
    except KeyboardInterrupt:
        reason = "interrupted"
    finally:
        bar.close()
        collector.close()
    run["train_seconds"] = base_seconds + time.monotonic() - started
    run["cpu_seconds"] = base_cpu + time.process_time() - cpu_started
    checkpoint()
    write_csv(out / EVAL_CSV, run["history"])
    if reason == COLLECTOR_DIED:
        raise UsageError(f"the episode-collecting process died at {run['steps']} steps; "
                         f"everything up to then is saved in {out / CHECKPOINT}: continue "
                         "with --resume (add --workers 0 to collect in this process)")
    return {"algo": "her", "out": str(out), "steps": run["steps"],
            "episodes": run["episodes"], "train_seconds": round(run["train_seconds"], 1),
            "cpu_seconds": round(run["cpu_seconds"], 1),
            "last_success_rate": run["history"][-1]["success_rate"] if run["history"] else None,
            "best_success_rate": run["best_success"] if run["history"] else None,
            "stopped": reason}


# --- the seed report's elite method -----------------------------------------------------------

ITERATION_CSV = "iterations.csv"
ITERATION_FIELDS = ["iteration", "steps", "episodes", "train_reached", "train_success",
                    "mean_return", "elite", "buffer", "loss", "train_seconds", "cpu_seconds"]
ELITE_EVAL_FIELDS = ["iteration", "steps", "episodes", "train_seconds", "cpu_seconds",
                     "reached_T", "success_T", "mean_final_distance_T", "success_rate",
                     "mean_final_distance", "train_reached", "buffer", "loss"]


def _write_rows(path, rows, fields):
    path = Path(path)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: row.get(k, "") for k in fields})
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_text(buffer.getvalue())
    os.replace(temporary, path)


def _elite(args, out, stop):
    import torch

    from rlcourse.deep.elite import EliteAgent, EliteConfig, run_trajectories
    from rlcourse.fetchslide import make_env, save_file
    from rlcourse.progress import progress

    torch.set_num_threads(1)
    if args.resume:
        state, config, agent, rng = _restore(args, out, "elite", ELITE_OPTIONS, EliteConfig,
                                             EliteAgent, "the elite policy")
        if args.forget_on_resume:
            agent.forget()
        run = {k: state[k] for k in ("seed", "steps", "episodes", "train_seconds",
                                     "cpu_seconds", "history", "commands", "best_success",
                                     "settings")}
        run["iterations"] = list(state.get("iterations", []))
    else:
        if args.forget_on_resume:
            raise UsageError("--forget-on-resume only applies with --resume")
        seed = 0 if args.seed is None else args.seed
        config = EliteConfig(**_hyperparameters(args, ELITE_OPTIONS, EliteConfig().to_dict()))
        agent = EliteAgent(config, seed=seed)
        rng = np.random.default_rng(seed)
        run = {"seed": seed, "steps": 0, "episodes": 0, "train_seconds": 0.0,
               "cpu_seconds": 0.0, "history": [], "iterations": [], "commands": [],
               "best_success": -1.0,
               "settings": {"eval_every": args.eval_every
                            or 10 * config.trajectories * config.max_episode_steps,
                            "eval_episodes": args.eval_episodes or 50}}
    settings = run["settings"]
    for name in ("eval_every", "eval_episodes"):
        if getattr(args, name) is not None:
            settings[name] = getattr(args, name)
    T = config.max_episode_steps
    steps_per_iteration = config.trajectories * T
    target = args.steps if args.steps is not None else (
        (args.iterations or 400) * steps_per_iteration)
    run["commands"].append({"argv": command_line(args),
                            "started_steps": run["steps"],
                            "forget_on_resume": bool(args.forget_on_resume),
                            "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
    out.mkdir(parents=True, exist_ok=True)
    policy_config = {"hidden": config.hidden, "layers": config.layers, "obs_clip": None}
    if args.resume:
        print(f"resuming {out} at iteration {agent.iteration} ({run['steps']} steps, "
              f"{format_seconds(run['train_seconds'])} trained); "
              f"{max(0, target - run['steps'])} steps left of {target}"
              + ("; optimizer state and elite buffer dropped (--forget-on-resume)"
                 if args.forget_on_resume else ""), file=sys.stderr, flush=True)

    def checkpoint():
        save_file(out / CHECKPOINT, kind=KIND, algo="elite", config=config.to_dict(),
                  agent=agent.state_dict(), rng=rng.bit_generator.state,
                  torch_rng=torch.get_rng_state(), versions=versions(), **run)
        save_file(out / "policy.pt", **_policy_state(agent.policy, None, "elite",
                                                     policy_config,
                                                     {"steps": run["steps"],
                                                      "train_seconds": run["train_seconds"]}))

    envs = [make_env().unwrapped for _ in range(10)]
    eval_seeds = list(range(EVAL_SEED_START, EVAL_SEED_START + settings["eval_episodes"]))
    last_checkpoint, started = time.monotonic(), time.monotonic()
    base_seconds = run["train_seconds"]
    base_cpu, cpu_started = run["cpu_seconds"], time.process_time()
    limit = None if args.max_minutes is None else args.max_minutes * 60.0
    session_steps = run["steps"]
    bar = progress(total=target, initial=min(run["steps"], target), unit="step",
                   desc="elite", dynamic_ncols=True, file=sys.stderr,
                   mininterval=2.0 if sys.stderr.isatty() else 30.0)
    reason = "steps reached"
    next_eval = (run["steps"] // settings["eval_every"] + 1) * settings["eval_every"]
    first = True
    try:
        while run["steps"] < target:
            if stop.requested:
                reason = "stopped by a signal"
                break
            if limit is not None and run["train_seconds"] >= limit:
                reason = f"--max-minutes {args.max_minutes} reached"
                break
            seeds = rng.integers(0, 2**31 - 1, config.trajectories)
            reached = []
            trajectories, successes = run_trajectories(envs, agent, seeds, rng,
                                                       reached=reached)
            kept = agent.observe(trajectories)
            loss = agent.train()
            run["steps"] += steps_per_iteration
            run["episodes"] += len(trajectories)
            run["train_seconds"] = base_seconds + time.monotonic() - started
            run["cpu_seconds"] = base_cpu + time.process_time() - cpu_started
            run["iterations"].append({
                "iteration": agent.iteration, "steps": run["steps"],
                "episodes": run["episodes"], "train_reached": round(float(np.mean(reached)), 4),
                "train_success": round(float(successes.mean()), 4),
                "mean_return": round(float(np.mean([t[2] for t in trajectories])), 3),
                "elite": kept, "buffer": len(agent.buffer),
                "loss": "" if np.isnan(loss) else round(loss, 6),
                "train_seconds": round(run["train_seconds"], 1),
                "cpu_seconds": round(run["cpu_seconds"], 1)})
            _write_rows(out / ITERATION_CSV, run["iterations"], ITERATION_FIELDS)
            bar.update(steps_per_iteration)
            left = time_left(run["steps"], target, time.monotonic() - started,
                             run["steps"] - session_steps, run["train_seconds"], limit)
            bar.set_postfix(reached=f"{np.mean(reached):.2f}", elite=kept,
                            left=format_seconds(left), refresh=False)
            if run["steps"] >= next_eval:
                next_eval += settings["eval_every"]
                greedy = lambda x: agent.act(x, rng, explore=False)  # noqa: E731
                succ_t, dist_t, reach_t = evaluate(greedy, eval_seeds, envs, steps=T)
                succ, dist, _ = evaluate(greedy, eval_seeds, envs, steps=EPISODE_STEPS)
                row = {"iteration": agent.iteration, "steps": run["steps"],
                       "episodes": run["episodes"],
                       "train_seconds": round(run["train_seconds"], 1),
                       "cpu_seconds": round(run["cpu_seconds"], 1),
                       "reached_T": round(float(reach_t.mean()), 4),
                       "success_T": round(float(succ_t.mean()), 4),
                       "mean_final_distance_T": round(float(dist_t.mean()), 4),
                       "success_rate": round(float(succ.mean()), 4),
                       "mean_final_distance": round(float(dist.mean()), 4),
                       "train_reached": round(float(np.mean(reached)), 4),
                       "buffer": len(agent.buffer),
                       "loss": "" if np.isnan(loss) else round(loss, 6)}
                run["history"].append(row)
                _write_rows(out / EVAL_CSV, run["history"], ELITE_EVAL_FIELDS)
                bar.write(json.dumps(row), file=sys.stderr)
                if row["success_rate"] >= run["best_success"]:
                    run["best_success"] = row["success_rate"]
                    save_file(out / "best_policy.pt", **_policy_state(
                        agent.policy, None, "elite", policy_config,
                        {"steps": run["steps"], "train_seconds": row["train_seconds"],
                         "eval_success": row["success_rate"]}))
            keep = args.keep_checkpoints and agent.iteration % args.keep_checkpoints == 0
            if (first or keep
                    or time.monotonic() - last_checkpoint >= args.checkpoint_minutes * 60):
                checkpoint()               # the first right after the first iteration
                last_checkpoint, first = time.monotonic(), False
                if keep:
                    import shutil

                    (out / "checkpoints").mkdir(exist_ok=True)
                    shutil.copyfile(out / CHECKPOINT, out / "checkpoints"
                                    / f"iteration_{agent.iteration:04d}.pt")
    except KeyboardInterrupt:
        reason = "interrupted"
    finally:
        bar.close()
    run["train_seconds"] = base_seconds + time.monotonic() - started
    run["cpu_seconds"] = base_cpu + time.process_time() - cpu_started
    checkpoint()
    if run["history"]:
        _write_rows(out / EVAL_CSV, run["history"], ELITE_EVAL_FIELDS)
    return {"algo": "elite", "out": str(out), "steps": run["steps"],
            "iterations": agent.iteration, "episodes": run["episodes"],
            "train_seconds": round(run["train_seconds"], 1),
            "cpu_seconds": round(run["cpu_seconds"], 1),
            "last_success_rate": run["history"][-1]["success_rate"] if run["history"] else None,
            "best_success_rate": run["best_success"] if run["history"] else None,
            "stopped": reason}


def run(args):
    out = _validate(args)
    with _Stop() as stop:
        if args.algo == "her":
            return _her(args, out, stop)
        return _elite(args, out, stop)


# --- shipping a result ------------------------------------------------------------------------

def export(run_dir, dest, episodes=100, seed_start=0, select_seed_start=2_000_000,
           elite_run=None, max_snapshots=None, refine=5, refine_episodes=400):
    """Ship the best policy of the HER run in `run_dir` into `dest` (rlcourse/data/fetchslide).

    The candidates are the run's latest ``policy.pt``, its ``best_policy.pt`` (best on the
    periodic evaluation) and the policies in ``snapshots/`` (the `max_snapshots` best by
    their periodic evaluation, when given). Each is scored on `episodes` episodes seeded from
    `select_seed_start`; the `refine` best are scored again on `refine_episodes` further
    seeds (one 100-episode score is uncertain by about +-0.05, too much to rank 40 policies
    by), and the one with the most successes in all its episodes is shipped, and then evaluated on the reported
    seeds ``seed_start .. seed_start + episodes - 1`` (seeds not used to choose it, so the
    reported number carries no selection bias). Writes ``policy.pt`` (actor
    and normaliser only), ``policy.json`` (command lines, steps, time, versions, the
    evaluation and its seeds), ``her_eval.csv`` and, when `elite_run` is given,
    ``elite_eval.csv`` and the elite run's record in ``elite.json``.
    """
    import shutil

    import torch

    from rlcourse.deep.nets import load_checkpoint
    from rlcourse.fetchslide import evaluate_policy, load_policy

    run_dir, dest = Path(run_dir), Path(dest)
    state = load_checkpoint(run_dir / CHECKPOINT, required=("kind", "steps", "history"))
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
    policy = candidates[name][1]
    result = evaluate_policy(policy, episodes, seed_start)
    dest.mkdir(parents=True, exist_ok=True)
    shipped = torch.load(run_dir / name, map_location="cpu", weights_only=False)
    from rlcourse.deep.nets import save_checkpoint

    save_checkpoint(dest / "policy.pt", **shipped)
    record = {
        "policy": "policy.pt", "algo": state["algo"], "config": state["config"],
        "commands": state["commands"], "run_folder": str(run_dir), "exported_from": name,
        "policy_steps": int(shipped["steps"]),
        "policy_train_seconds": round(float(shipped["train_seconds"]), 1),
        "run_steps_at_export": int(state["steps"]),
        "run_train_seconds_at_export": round(float(state["train_seconds"]), 1),
        "run_cpu_seconds_at_export": round(float(state.get("cpu_seconds", 0.0)), 1),
        "selection": {name: round(candidates[name][0], 4) for name in candidates},
        "selection_steps": {name: candidates[name][1].info.get("steps") for name in candidates},
        "selection_seeds": [select_seed_start, select_seed_start + episodes - 1],
        "refined": {n: round(refined[n], 4) for n in refined},
        "refined_seeds": [select_seed_start, select_seed_start + episodes + refine_episodes - 1],
        "evaluation": {"episodes": episodes, "seeds": result["seeds"].tolist(),
                       "success_rate": float(result["success"].mean()),
                       "mean_final_distance": round(float(result["final_distance"].mean()), 4),
                       "success": result["success"].astype(int).tolist(),
                       "final_distance": np.round(result["final_distance"], 4).tolist(),
                       "puck_moved": np.round(np.linalg.norm(result["final"] - result["start"],
                                                             axis=1), 4).tolist()},
        "versions": versions(),
        "exported": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    (dest / "policy.json").write_text(json.dumps(record, indent=1) + "\n")
    shutil.copyfile(run_dir / EVAL_CSV, dest / "her_eval.csv")
    if elite_run is not None:
        elite_run = Path(elite_run)
        elite = load_checkpoint(elite_run / CHECKPOINT, required=("kind", "steps"))
        shutil.copyfile(elite_run / EVAL_CSV, dest / "elite_eval.csv")
        (dest / "elite.json").write_text(json.dumps({
            "algo": "elite", "config": elite["config"], "commands": elite["commands"],
            "steps": int(elite["steps"]), "iterations": int(elite["agent"]["iteration"]),
            "train_seconds": round(float(elite["train_seconds"]), 1),
            "cpu_seconds": round(float(elite.get("cpu_seconds", 0.0)), 1),
            "versions": elite.get("versions")}, indent=1) + "\n")
    return record
