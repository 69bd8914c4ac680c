"""``rlcourse bench fetchslide-speed``: where the time of a DDPG+HER training cycle goes.

    rlcourse bench fetchslide-speed [--steps 8000] [--save FILE] --json

Two measurements, on an otherwise idle machine:

* the parts of one cycle, timed alone: one gradient update (batch 256) of DDPG and of TD3
  with one and two torch threads, and collecting one 50-step episode;
* short training runs of ``rlcourse train fetchslide --algo her`` (each a fresh process,
  evaluation off) in the layouts a 2-core machine allows: everything in one process
  (``--workers 0``), a collecting process beside the training one (``--workers 1``), two
  torch threads (``--threads 2``), and 4 episodes per cycle instead of 2.

The last line with ``--json`` holds, per layout, environment steps and gradient updates per
second of training time, and beside them what the layouts differ in: gradient updates per
environment step and replayed (sampled) transitions per environment step. Throughput alone
does not rank layouts: 4 episodes per cycle collects twice the data of 2 at the same
updates per second, so it replays each transition half as often; which learns faster is a
question for learning curves at equal training time, not for this benchmark.
"""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rlcourse.errors import UsageError

NAME = "fetchslide-speed"
HELP = "time the parts of a DDPG+HER training cycle and whole cycles in several layouts"

LAYOUTS = [  # (workers, threads, episodes per cycle)
    (0, 1, 2), (1, 1, 2), (1, 2, 2), (1, 1, 4), (1, 2, 4)]


def add_arguments(parser):
    from rlcourse import arguments

    parser.add_argument("--steps", type=int, default=8000, metavar="N", action=arguments.COUNT,
                        help="environment steps of each training run (default 8000)")
    parser.add_argument("--save", metavar="FILE", action=arguments.output_file(".json"),
                        help="also write the result as JSON to FILE (written atomically)")


def time_parts(repeats=200):
    """Milliseconds per update (DDPG, TD3; 1 and 2 threads) and per collected episode."""
    import numpy as np
    import torch

    from rlcourse.deep.her import HERAgent, HERConfig, _make_collect_envs, collect_episodes

    parts = {}
    envs = _make_collect_envs(2)
    for td3 in (False, True):
        agent = HERAgent(HERConfig(td3=td3), seed=0)
        rng = np.random.default_rng(0)
        for _ in range(5):
            episodes = collect_episodes(envs, agent.policy_weights(), [1, 2], rng)
            for episode in episodes:
                agent.buffer.store(episode)
            agent.update_normalizer(episodes, rng)
        for threads in (1, 2):
            torch.set_num_threads(threads)
            for _ in range(20):
                agent.update(rng)
            start = time.perf_counter()
            for _ in range(repeats):
                agent.update(rng)
            name = f"{'td3' if td3 else 'ddpg'}_update_ms_{threads}_threads"
            parts[name] = round(1000 * (time.perf_counter() - start) / repeats, 2)
    torch.set_num_threads(1)
    weights = agent.policy_weights()
    start = time.perf_counter()
    for i in range(10):
        collect_episodes(envs, weights, [i, i + 100], rng)
    parts["collect_ms_per_episode"] = round(1000 * (time.perf_counter() - start) / 20, 2)
    return parts


def time_layout(steps, workers, threads, episodes_per_cycle, folder):
    """One fresh training run; its training time (wall and CPU) from its checkpoint."""
    from rlcourse.deep.her import HERConfig
    from rlcourse.fetchslide import load_file

    out = Path(folder) / f"w{workers}-t{threads}-e{episodes_per_cycle}"
    command = [sys.executable, "-c", "from rlcourse.cli import main; raise SystemExit(main())",
               "train", "fetchslide", "--algo", "her", "--steps", str(steps), "--out", str(out),
               "--workers", str(workers), "--threads", str(threads),
               "--episodes-per-cycle", str(episodes_per_cycle), "--eval-every", str(10 * steps)]
    environment = dict(os.environ, RLCOURSE_NO_PROGRESS="1")
    finished = subprocess.run(command, env=environment, capture_output=True, text=True)
    if finished.returncode != 0:
        raise RuntimeError(f"training run {' '.join(command[3:])} failed:\n{finished.stderr}")
    state = load_file(out / "checkpoint.pt", required=("steps", "train_seconds"))
    seconds = float(state["train_seconds"])
    batch = int(state["config"].get("batch_size", HERConfig().batch_size))
    updates = int(state["agent"]["updates"])
    return {"workers": workers, "threads": threads, "episodes_per_cycle": episodes_per_cycle,
            "steps": int(state["steps"]), "updates": int(state["agent"]["updates"]),
            "train_seconds": round(seconds, 1),
            "cpu_seconds_training_process": round(float(state["cpu_seconds"]), 1),
            "steps_per_second": round(state["steps"] / seconds, 1),
            "updates_per_second": round(updates / seconds, 1),
            "updates_per_step": round(updates / state["steps"], 4),
            "replayed_samples_per_step": round(updates * batch / state["steps"], 1)}


def run(args):
    if args.steps < 1000:
        raise UsageError(f"--steps must be at least 1000 (20 cycles), got {args.steps}")
    if args.save and not args.save.endswith(".json"):
        raise UsageError(f"--save {args.save}: the file name must end in .json")
    load = os.getloadavg()[0]
    print("timing the parts of a cycle", file=sys.stderr)
    result = {"command": f"rlcourse bench {NAME} --steps {args.steps}",
              "load_average_1min_before": round(load, 2), "parts": time_parts(), "layouts": {}}
    with tempfile.TemporaryDirectory(prefix="rlcourse-speed-") as folder:
        for workers, threads, episodes in LAYOUTS:
            print(f"training {args.steps} steps: --workers {workers} --threads {threads} "
                  f"--episodes-per-cycle {episodes}", file=sys.stderr)
            label = f"workers {workers}, threads {threads}, {episodes} episodes per cycle"
            result["layouts"][label] = time_layout(args.steps, workers, threads, episodes,
                                                   folder)
    result["load_average_1min_after"] = round(os.getloadavg()[0], 2)
    if args.save:
        path = Path(args.save)
        partial = path.with_name(path.name + ".tmp")
        partial.write_text(json.dumps(result, indent=1) + "\n")
        os.replace(partial, path)
    return result
