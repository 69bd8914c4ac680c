"""The one training loop of ``rlcourse train fetchslide`` and the two algorithms it drives.

`train_loop` owns what both methods share: the clock (training and CPU time accumulate
across resumed sessions), the stops (--steps or --iterations reached, --max-minutes, SIGTERM,
Ctrl-C), the periodic evaluation on fixed seeds, the checkpoints (at the start, then every
few minutes, and at the end) and the progress bar. An algorithm (`HerRun`, `EliteRun`) says
what one round is (a DDPG+HER cycle; an elite iteration), how it evaluates and what it saves.

An evaluation is asked for (`evaluate`) after the round that reaches its step, and its row
is logged when it is finished (`evaluations`): at once, or, for a HER run with
``--eval-in-collector``, a few cycles later, when the collecting process has run it (the
row still holds the step, counters, times and losses of the moment its weights were taken).
"""

import json
import shutil
import signal
import sys
import time

import numpy as np

from rlcourse.errors import UsageError
from rlcourse.fetchslide import EPISODE_STEPS, run_episodes
from rlcourse_machinery.train._fetchslide import bufferfiles, collect
from rlcourse_machinery.train._fetchslide import options as opts
from rlcourse_machinery.train._fetchslide.results import (ELITE_EVAL_FIELDS, EVAL_CSV, HER_EVAL_FIELDS,
                                                ITERATION_CSV, ITERATION_FIELDS, versions,
                                                write_rows)
from rlcourse_machinery.train._fetchslide.runfolder import (CHECKPOINT, KEPT, KIND, SNAPSHOTS,
                                                  policy_state, restore)
from rlcourse_machinery.train._runs import cpu_kernels, git_commit

EVAL_SEED_START = 1_000_000     # evaluation seeds, far from the benchmark's usual 0 .. 99
COLLECTOR_DIED = "the collecting process died"


class CollectorDied(Exception):
    """The episode-collecting process is gone (killed, out of memory)."""


class Stop:
    """Turns SIGTERM into a clean stop (a last checkpoint), like Ctrl-C."""

    def __init__(self):
        self.requested = False
        self.previous = None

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


def evaluate(policy_fn, seeds, envs, steps=EPISODE_STEPS):
    """Success (0/1 at the last step), final puck-goal distance (m) and whether the goal was
    reached at any step, per episode: `rlcourse.fetchslide.run_episodes`."""
    result = run_episodes(policy_fn, seeds, envs, steps)
    return result["success"], result["final_distance"], result["reached"]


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


def _new_run(seed, settings):
    return {"seed": seed, "steps": 0, "episodes": 0, "train_seconds": 0.0, "cpu_seconds": 0.0,
            "history": [], "commands": [], "best_success": -1.0, "settings": settings}


def _resumed_run(state, keys):
    return {k: state[k] for k in ("seed", "steps", "episodes", "train_seconds", "cpu_seconds",
                                  "history", "commands", "best_success", "settings", *keys)
            if k in state}


def start(args, out, algo, options, config_class, agent_class, what):
    """``(config, agent, rng, state, seed)`` of a run: restored from its checkpoint with
    ``--resume`` (`state` is the checkpoint's), or fresh from the command line (`state`
    None; the seed is ``--seed``, default 0)."""
    if args.resume:
        state, config, agent, rng = restore(args, out, algo, options, config_class,
                                            agent_class, what)
        return config, agent, rng, state, state["seed"]
    seed = 0 if args.seed is None else args.seed
    config = config_class(**opts.hyperparameters(args, options, config_class().to_dict()))
    return config, agent_class(config, seed=seed), np.random.default_rng(seed), None, seed


def train_loop(algorithm, args, out, stop, removed=()):
    """Run `algorithm` until its budget, a time limit or a stop; returns the run's summary.

    `removed`: the leftover temporary files cleaned from `out`, reported after the first
    line (which, for a resumed run, says where it resumes)."""
    from rlcourse.fetchslide import save_file
    from rlcourse.progress import progress

    run, target = algorithm.run, algorithm.target
    settings = run["settings"]
    for name in ("eval_every", "eval_episodes", "max_minutes"):   # kept by --resume
        if getattr(args, name) is not None:
            settings[name] = getattr(args, name)
    max_minutes = settings.get("max_minutes")
    commit, changed = git_commit()
    run["commands"].append({"argv": opts.command_line(args), "started_steps": run["steps"],
                            "forget_on_resume": bool(getattr(args, "forget_on_resume", False)),
                            "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                            "commit": commit, "uncommitted_changes": changed,
                            "machine": cpu_kernels()})
    out.mkdir(parents=True, exist_ok=True)
    if args.resume:
        print(f"resuming {out} at {algorithm.position()} ({run['steps']} steps, "
              f"{format_seconds(run['train_seconds'])} of training); "
              f"{max(0, target - run['steps'])} steps left of {target}"
              + ("" if max_minutes is None else
                 f", or until {format_seconds(max_minutes * 60)} of training")
              + algorithm.resume_note(args), file=sys.stderr, flush=True)
    if removed:
        print(f"removed {len(removed)} unfinished temporary file(s) in {out} "
              f"({', '.join(sorted(removed)[:3])}{', ...' if len(removed) > 3 else ''})",
              file=sys.stderr)
    every = args.checkpoint_minutes or opts.CHECKPOINT_MINUTES
    eval_seeds = list(range(EVAL_SEED_START, EVAL_SEED_START + settings["eval_episodes"]))

    def checkpoint():
        save_file(out / CHECKPOINT, kind=KIND, algo=algorithm.name,
                  config=algorithm.config.to_dict(), agent=algorithm.agent_state(out),
                  rng=algorithm.rng.bit_generator.state, torch_rng=algorithm.torch_rng(),
                  versions=versions(), **run)
        algorithm.checkpoint_written(out)
        save_file(out / "policy.pt", **algorithm.policy({"steps": run["steps"],
                                                         "train_seconds": run["train_seconds"]}))

    def record(row, policy):
        """Log a finished evaluation; `policy` is the one evaluated (`algorithm.policy`)."""
        run["history"].append(row)
        write_rows(out / EVAL_CSV, run["history"], algorithm.eval_fields)
        bar.write(json.dumps(row), file=sys.stderr)
        extra = {"steps": row["steps"], "train_seconds": row["train_seconds"],
                 "eval_success": row["success_rate"]}
        if algorithm.snapshots:
            save_file(out / SNAPSHOTS / f"policy_{row['steps']:09d}.pt", **policy, **extra)
        if row["success_rate"] >= run["best_success"]:
            run["best_success"] = row["success_rate"]
            save_file(out / "best_policy.pt", **policy, **extra)

    started, cpu_started = time.monotonic(), time.process_time()
    base_seconds, base_cpu = run["train_seconds"], run["cpu_seconds"]
    limit = None if max_minutes is None else max_minutes * 60.0
    session_steps = run["steps"]

    def clock():
        run["train_seconds"] = base_seconds + time.monotonic() - started
        run["cpu_seconds"] = base_cpu + time.process_time() - cpu_started

    if not args.resume:
        checkpoint()                  # a run killed at any moment from now on can resume
    last_checkpoint = time.monotonic()
    bar = progress(total=target, initial=min(run["steps"], target), unit="step",
                   desc=algorithm.name, dynamic_ncols=True, file=sys.stderr,
                   mininterval=2.0 if sys.stderr.isatty() else 30.0)
    reason = "steps reached"
    next_eval = (run["steps"] // settings["eval_every"] + 1) * settings["eval_every"]
    first = True
    try:
        algorithm.start()
        while run["steps"] < target:
            if stop.requested:
                reason = "stopped by a signal"
                break
            if limit is not None and run["train_seconds"] >= limit:
                reason = f"--max-minutes {max_minutes:g} reached"
                break
            try:
                done, postfix = algorithm.round(clock)
            except CollectorDied:
                reason = COLLECTOR_DIED
                break
            bar.update(done)
            left = time_left(run["steps"], target, time.monotonic() - started,
                             run["steps"] - session_steps, run["train_seconds"], limit)
            bar.set_postfix(left=format_seconds(left), refresh=False, **postfix)
            if run["steps"] >= next_eval:
                next_eval = (run["steps"] // settings["eval_every"] + 1) * settings["eval_every"]
                algorithm.evaluate(eval_seeds)
            for row, policy in algorithm.evaluations():
                record(row, policy)
            keep = algorithm.keep_now(args)
            if first or keep or time.monotonic() - last_checkpoint >= every * 60:
                checkpoint()             # also right after the first round
                last_checkpoint, first = time.monotonic(), False
                if keep:
                    (out / KEPT).mkdir(exist_ok=True)
                    shutil.copyfile(out / CHECKPOINT, out / KEPT / keep)
        if reason != COLLECTOR_DIED:
            for row, policy in algorithm.evaluations(wait=True):    # those still running
                record(row, policy)
    except KeyboardInterrupt:
        reason = "interrupted"
    finally:
        bar.close()
        algorithm.close()
    clock()
    checkpoint()
    if run["history"]:
        write_rows(out / EVAL_CSV, run["history"], algorithm.eval_fields)
    if reason == COLLECTOR_DIED:
        raise UsageError(f"the episode-collecting process died at {run['steps']} steps; "
                         f"everything up to then is saved in {out / CHECKPOINT}: continue "
                         "with --resume (add --workers 0 to collect in this process)")
    summary = {"algo": algorithm.name, "out": str(out), "steps": run["steps"],
               **algorithm.summary(), "episodes": run["episodes"],
               "train_seconds": round(run["train_seconds"], 1),
               "cpu_seconds": round(run["cpu_seconds"], 1),
               "last_success_rate": run["history"][-1]["success_rate"] if run["history"]
               else None,
               "best_success_rate": run["best_success"] if run["history"] else None,
               "stopped": reason}
    if reason == "interrupted":
        print(f"stopped: interrupted at {run['steps']} steps; saved in {out / CHECKPOINT}: "
              "continue with --resume", file=sys.stderr)
        raise KeyboardInterrupt     # `rlcourse` exits with status 130, without a traceback
    return summary


# --- the two algorithms -----------------------------------------------------------------------

class HerRun:
    """DDPG+HER: one round is one cycle, `HERAgent.cycle` on newly collected episodes,
    collected by a second process while this one trains (``--workers 1``).

    With ``--eval-in-collector`` the periodic evaluations run in the collector
    (`collect.ProcessCollector`) instead of on the training core: each row is logged when
    the collector has finished it, a few cycles after the step it was asked at, with that
    step's counters, times and losses and the same success rate and distance as an
    evaluation in this process (the same torch actor, seeds and environments). A row still
    being evaluated when the run is killed (not stopped) is lost. With ``--buffer-chunks``
    checkpoints write the replay buffer as chunk files (`bufferfiles`).
    """

    name = "her"
    eval_fields = HER_EVAL_FIELDS
    snapshots = True

    def __init__(self, args, out):
        import torch

        from rlcourse.deep.ddpg import HERAgent, HERConfig

        torch.set_num_threads(args.threads or 1)
        self.config, self.agent, self.rng, state, seed = start(
            args, out, "her", opts.her_options(), HERConfig, HERAgent, "the HER networks")
        if state is not None:
            self.run = _resumed_run(state, ("cycles",))
        else:
            self.run = _new_run(seed, {"eval_every": args.eval_every or 10_000,
                                       "eval_episodes": args.eval_episodes or 50,
                                       "workers": 1 if args.workers is None else args.workers})
            self.run["cycles"] = 0
        for name in ("workers", "eval_in_collector", "buffer_chunks"):   # kept by --resume
            if getattr(args, name) is not None:
                self.run["settings"][name] = getattr(args, name)
        self.chunks = state["agent"].get("buffer_chunks") if state is not None else None
        self.target = args.steps
        self.recent, self.losses, self.collector = [], [np.nan, np.nan], None
        self.pending, self.finished = {}, []

    def position(self):
        return f"cycle {self.run.get('cycles', 0)}"

    def resume_note(self, args):
        return ""

    def torch_rng(self):
        import torch

        return torch.get_rng_state()

    def agent_state(self, out):
        """The agent as a checkpoint holds it: with its replay buffer, or, with
        ``--buffer-chunks``, with the manifest of the chunk files written for it."""
        if not self.run["settings"].get("buffer_chunks"):
            self.chunks = None
            return self.agent.state_dict()
        self.chunks = bufferfiles.write_chunk(out, self.agent.buffer, self.chunks)
        return {**self.agent.state_dict(with_buffer=False), "buffer_chunks": self.chunks}

    def checkpoint_written(self, out):
        bufferfiles.remove_unreferenced(out, self.chunks)

    def start(self):
        from rlcourse.fetchslide import make_env

        self.eval_envs = (None if self.run["settings"].get("eval_in_collector") else
                          [make_env().unwrapped for _ in range(collect.EVALUATION_ENVS)])
        self.collector = collect.make_collector(self.run["settings"]["workers"],
                                                self.config.episodes_per_cycle)
        self._request()

    def _request(self):
        seeds = self.rng.integers(0, 2**31 - 1, self.config.episodes_per_cycle)
        self.collector.submit(self.agent.policy_weights(), seeds,
                              int(self.rng.integers(2**63 - 1)), self.config.random_eps,
                              self.config.noise_eps)

    def round(self, clock):
        try:
            episodes = self.collector.result()
            self._request()                 # the collector works while this process trains
        except (EOFError, OSError):         # the collecting process died
            raise CollectorDied from None
        self.recent = (self.recent + [e["success"] for e in episodes])[-100:]
        lq, lpi = self.agent.cycle(episodes, self.rng)
        self.losses = [lq, self.losses[1] if lpi is None else lpi]
        done = len(episodes) * EPISODE_STEPS
        self.run["steps"] += done
        self.run["episodes"] += len(episodes)
        self.run["cycles"] += 1
        clock()
        return done, {"success": f"{np.mean(self.recent):.2f}"}

    def evaluate(self, seeds):
        """Evaluate the current actor on `seeds`: here, or sent to the collector."""
        run = self.run
        row = {"steps": run["steps"], "episodes": run["episodes"],
               "updates": self.agent.updates, "train_seconds": round(run["train_seconds"], 1),
               "cpu_seconds": round(run["cpu_seconds"], 1), "success_rate": None,
               "mean_final_distance": None,
               "train_success": round(float(np.mean(self.recent)), 4),
               "loss": round(self.losses[0], 6), "actor_loss": round(self.losses[1], 6)}
        if self.run["settings"].get("eval_in_collector"):
            self.pending[run["steps"]] = (row, self.policy({}))
            self.collector.submit_evaluation(run["steps"], collect.policy_message(self.agent),
                                             seeds)
        else:
            if self.eval_envs is None:
                from rlcourse.fetchslide import make_env

                self.eval_envs = [make_env().unwrapped for _ in range(collect.EVALUATION_ENVS)]
            succ, dist, _ = evaluate(self.agent.act_flat, seeds, self.eval_envs)
            self._finish(row, succ, dist, self.policy({}))

    def _finish(self, row, success, distance, policy):
        row.update(success_rate=round(float(np.mean(success)), 4),
                   mean_final_distance=round(float(np.mean(distance)), 4))
        self.finished.append((row, policy))

    def evaluations(self, wait=False):
        """The finished evaluations ``(row, policy evaluated)``, oldest first; all with
        `wait` (a collector that died takes its unfinished ones with it)."""
        try:
            for tag, result in self.collector.evaluations(wait):
                row, policy = self.pending.pop(tag)
                self._finish(row, result["success"], result["final_distance"], policy)
        except (EOFError, OSError):
            self.pending.clear()
        finished, self.finished = self.finished, []
        return finished

    def policy(self, extra):
        return policy_state(self.agent.actor, self.agent.normalizer, "her",
                            self.config.to_dict(), extra)

    def keep_now(self, args):
        return None

    def close(self):
        if self.collector is not None:
            self.collector.close()

    def summary(self):
        return {"cycles": self.run["cycles"], "updates": self.agent.updates}


class EliteRun:
    """The student report's method: one round is one iteration (Algorithm 1): D trajectories
    of T steps, the elite of them into the buffer, an Adam step on the buffer."""

    name = "elite"
    eval_fields = ELITE_EVAL_FIELDS
    snapshots = False

    def __init__(self, args, out):
        import torch

        from rlcourse.deep.elite import EliteAgent, EliteConfig

        torch.set_num_threads(1)
        self.config, self.agent, self.rng, state, seed = start(
            args, out, "elite", opts.ELITE_OPTIONS, EliteConfig, EliteAgent, "the elite policy")
        if state is not None:
            if args.forget_on_resume:
                self.agent.forget()
            self.run = _resumed_run(state, ("iterations",))
        else:
            per_iteration = self.config.trajectories * self.config.max_episode_steps
            self.run = _new_run(seed, {"eval_every": args.eval_every or 10 * per_iteration,
                                       "eval_episodes": args.eval_episodes or 50})
        self.run.setdefault("iterations", [])
        self.per_iteration = self.config.trajectories * self.config.max_episode_steps
        self.finished = []
        self.target = args.steps if args.steps is not None else (
            (args.iterations or opts.DEFAULT_ITERATIONS) * self.per_iteration)
        self.out = out

    def position(self):
        return f"iteration {self.agent.iteration}"

    def resume_note(self, args):
        return ("; optimizer state and elite buffer dropped (--forget-on-resume)"
                if args.forget_on_resume else "; optimizer state and elite buffer kept")

    def torch_rng(self):
        import torch

        return torch.get_rng_state()

    def agent_state(self, out):
        return self.agent.state_dict()

    def checkpoint_written(self, out):
        pass

    def start(self):
        from rlcourse.fetchslide import make_env

        self.envs = [make_env().unwrapped for _ in range(10)]

    def round(self, clock):
        from rlcourse.deep.elite import run_trajectories

        seeds = self.rng.integers(0, 2**31 - 1, self.config.trajectories)
        reached = []
        trajectories, successes = run_trajectories(self.envs, self.agent, seeds, self.rng,
                                                   reached=reached)
        kept = self.agent.observe(trajectories)
        loss = self.agent.train()
        self.loss, self.reached = loss, float(np.mean(reached))
        run = self.run
        run["steps"] += self.per_iteration
        run["episodes"] += len(trajectories)
        clock()
        run["iterations"].append({
            "iteration": self.agent.iteration, "steps": run["steps"],
            "episodes": run["episodes"], "train_reached": round(self.reached, 4),
            "train_success": round(float(successes.mean()), 4),
            "mean_return": round(float(np.mean([t[2] for t in trajectories])), 3),
            "elite": kept, "buffer": len(self.agent.buffer),
            "loss": "" if np.isnan(loss) else round(loss, 6),
            "train_seconds": round(run["train_seconds"], 1),
            "cpu_seconds": round(run["cpu_seconds"], 1)})
        write_rows(self.out / ITERATION_CSV, run["iterations"], ITERATION_FIELDS)
        return self.per_iteration, {"reached": f"{self.reached:.2f}", "elite": kept}

    def evaluate(self, seeds):
        def greedy(x):
            return self.agent.act(x, self.rng, explore=False)

        T = self.config.max_episode_steps
        succ_t, dist_t, reach_t = evaluate(greedy, seeds, self.envs, steps=T)
        succ, dist, _ = evaluate(greedy, seeds, self.envs, steps=EPISODE_STEPS)
        run = self.run
        row = {"iteration": self.agent.iteration, "steps": run["steps"],
               "episodes": run["episodes"], "train_seconds": round(run["train_seconds"], 1),
               "cpu_seconds": round(run["cpu_seconds"], 1),
               "reached_T": round(float(reach_t.mean()), 4),
               "success_T": round(float(succ_t.mean()), 4),
               "mean_final_distance_T": round(float(dist_t.mean()), 4),
               "success_rate": round(float(succ.mean()), 4),
               "mean_final_distance": round(float(dist.mean()), 4),
               "train_reached": round(self.reached, 4), "buffer": len(self.agent.buffer),
               "loss": "" if np.isnan(self.loss) else round(self.loss, 6)}
        self.finished.append((row, self.policy({})))

    def evaluations(self, wait=False):
        finished, self.finished = self.finished, []
        return finished

    def policy(self, extra):
        config = {"hidden": self.config.hidden, "layers": self.config.layers, "obs_clip": None}
        return policy_state(self.agent.policy, None, "elite", config, extra)

    def keep_now(self, args):
        k = args.keep_checkpoints
        if k and self.agent.iteration % k == 0:
            return f"iteration_{self.agent.iteration:04d}.pt"
        return None

    def close(self):
        pass

    def summary(self):
        return {"iterations": self.agent.iteration}


def run(args):
    """``rlcourse train fetchslide``: check the command line and the folder, then train."""
    from rlcourse_machinery.train._fetchslide.runfolder import check_fresh, clean_temporaries

    out = opts.validate(args)
    removed = []
    if out.is_dir():
        removed = clean_temporaries(out, quiet=True)
        if not args.resume:
            check_fresh(out)
    with Stop() as stop:
        algorithm = (HerRun if args.algo == "her" else EliteRun)(args, out)
        return train_loop(algorithm, args, out, stop, removed)
