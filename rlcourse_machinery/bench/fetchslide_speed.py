"""``rlcourse bench fetchslide-speed``: where the time of a DDPG+HER training cycle goes.

    rlcourse bench fetchslide-speed [--steps 8000] [--save FILE] --json
    rlcourse bench fetchslide-speed --tiny --json    (a smoke test: about a minute when quiet)

Three measurements, on an otherwise idle machine:

* the parts of one cycle, timed alone: one gradient update (batch 256) with one and two
  torch threads, and with the actor updated every second one (``--actor-delay 2``);
  collecting one 50-step episode; writing a checkpoint that holds a full replay buffer
  (20,000 episodes, one million transitions) beside one that writes only a chunk of the
  1,000 episodes stored since the last one (``--buffer-chunks``; about five minutes of
  training);
* short training runs of ``rlcourse train fetchslide --algo her`` (each a fresh process,
  evaluation off) in the layouts a 2-core machine allows: everything in one process
  (``--workers 0``), a collecting process beside the training one (``--workers 1``), two
  torch threads (``--threads 2``), and 4 episodes per cycle instead of 2;
* the speed levers, each a short run of the shipped recipe's layout (``--workers 1``, 4
  episodes per cycle) with evaluations (50 episodes, four per run) and a checkpoint every
  15 seconds: today's options, ``--actor-delay 2``, ``--eval-in-collector`` and
  ``--buffer-chunks``, each reported as the training process's CPU milliseconds per
  environment step (the core that limits a run; the evaluations and checkpoints come far
  more often per step here than in a real run, where they are every 25,000 steps and 5
  minutes, so the differences here are upper bounds of a lever's saving; the parts say
  what one checkpoint costs at full size).

The last line with ``--json`` holds, per layout, environment steps and gradient updates per
second of training time, and beside them what the layouts differ in: gradient updates per
environment step and replayed (sampled) transitions per environment step. Throughput alone
does not rank layouts: 4 episodes per cycle collects twice the data of 2 at the same
updates per second, so it replays each transition half as often; which learns faster is a
question for learning curves at equal training time, not for this benchmark. Likewise a
delayed actor makes fewer actor updates: faster per step, and a different recipe.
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

LAYOUTS = [  # (workers, threads, episodes per cycle)
    (0, 1, 2), (1, 1, 2), (1, 2, 2), (1, 1, 4), (1, 2, 4)]
LEVERS = {"today": [], "actor_delay 2": ["--actor-delay", "2"],
          "eval in collector": ["--eval-in-collector"], "chunked checkpoints": ["--buffer-chunks"]}
TINY_STEPS = 200
# --tiny: small networks' work, so that every run takes seconds
TINY_WORDS = ["--batch-size", "16", "--updates-per-cycle", "2", "--buffer-episodes", "10"]


def add_arguments(parser):
    from rlcourse_machinery import arguments

    parser.add_argument("--steps", type=int, default=None, metavar="N", action=arguments.COUNT,
                        help="environment steps of each training run (default 8000)")
    parser.add_argument("--tiny", action="store_true",
                        help=f"a smoke test: {TINY_STEPS} steps per run, small batches and "
                        "buffers, few repeats, one layout (the numbers mean nothing)")
    parser.add_argument("--save", metavar="FILE", action=arguments.output_file(".json"),
                        help="also write the result as JSON to FILE (written atomically)")


def _filled_agent(config, episodes, rng):
    """An agent whose buffer holds `episodes` collected episodes (random actions)."""
    from rlcourse.deep.ddpg import HERAgent
    from rlcourse.deep.rollouts import collect_episodes, make_collect_envs

    agent = HERAgent(config, seed=0)
    envs = make_collect_envs(2)
    for i in range(0, episodes, 2):
        batch = collect_episodes(envs, agent.policy_weights(), [i, i + 1], rng)
        for episode in batch:
            agent.buffer.store(episode)
        agent.update_normalizer(batch, rng)
    return agent


def _ms_per_update(agent, rng, repeats):
    for _ in range(min(20, repeats)):         # warm-up
        agent.update(rng)
    start = time.perf_counter()
    for _ in range(repeats):
        agent.update(rng)
    return round(1000 * (time.perf_counter() - start) / repeats, 2)


def time_parts(repeats=200, tiny=False):
    """Milliseconds per update (1 and 2 threads; actor every second update), per collected
    episode, and per checkpoint (whole buffer; chunks)."""
    import numpy as np
    import torch

    from rlcourse.deep.ddpg import HERConfig
    from rlcourse.deep.rollouts import collect_episodes, make_collect_envs

    parts = {}
    rng = np.random.default_rng(0)
    size = {"buffer_episodes": 20} if tiny else {}
    agent = _filled_agent(HERConfig(**size), 10, rng)
    for threads in (1, 2):
        torch.set_num_threads(threads)
        parts[f"ddpg_update_ms_{threads}_threads"] = _ms_per_update(agent, rng, repeats)
    torch.set_num_threads(1)
    delayed = _filled_agent(HERConfig(**size, actor_delay=2), 10, rng)
    parts["ddpg_actor_delay_2_update_ms_1_threads"] = _ms_per_update(delayed, rng, repeats)
    envs = make_collect_envs(2)
    weights = agent.policy_weights()
    start = time.perf_counter()
    for i in range(2 if tiny else 10):
        collect_episodes(envs, weights, [i, i + 100], rng)
    parts["collect_ms_per_episode"] = round(
        1000 * (time.perf_counter() - start) / (4 if tiny else 20), 2)
    parts.update(time_checkpoints(*((20, 2) if tiny else (20_000, 1000))))
    return parts


def time_checkpoints(buffer_episodes, new_episodes):
    """Milliseconds to write a checkpoint's agent with a full buffer of `buffer_episodes`,
    and with ``--buffer-chunks`` the chunk of `new_episodes` newly stored episodes."""
    import numpy as np

    from rlcourse.deep.ddpg import HERAgent, HERConfig
    from rlcourse.fetchslide import save_file
    from rlcourse_machinery.train._fetchslide import bufferfiles

    agent = HERAgent(HERConfig(buffer_episodes=buffer_episodes), seed=0)
    rng = np.random.default_rng(0)
    buffer = agent.buffer
    for key in buffer.ARRAYS:
        getattr(buffer, key)[:] = rng.standard_normal(getattr(buffer, key).shape)
    buffer.size = buffer.stored = buffer_episodes - new_episodes
    with tempfile.TemporaryDirectory(prefix="rlcourse-checkpoint-") as folder:
        manifest = bufferfiles.write_chunk(folder, buffer)
        buffer.size = buffer.stored = buffer_episodes
        start = time.perf_counter()
        save_file(Path(folder) / "whole.pt", agent=agent.state_dict())
        whole = time.perf_counter() - start
        start = time.perf_counter()
        manifest = bufferfiles.write_chunk(folder, buffer, manifest)
        save_file(Path(folder) / "chunked.pt",
                  agent={**agent.state_dict(with_buffer=False), "buffer_chunks": manifest})
        chunked = time.perf_counter() - start
    return {"checkpoint_buffer_episodes": buffer_episodes,
            "checkpoint_new_episodes": new_episodes,
            "checkpoint_whole_buffer_ms": round(1000 * whole, 1),
            "checkpoint_chunk_ms": round(1000 * chunked, 1)}


def time_layout(steps, workers, threads, episodes_per_cycle, folder, words=None, label=None):
    """One fresh training run; its training time (wall and CPU) from its checkpoint.

    `words`: further options of the run (default: evaluation off)."""
    from rlcourse.deep.ddpg import HERConfig
    from rlcourse.fetchslide import load_file

    out = Path(folder) / (label or f"w{workers}-t{threads}-e{episodes_per_cycle}")
    words = ["--eval-every", str(10 * steps)] if words is None else list(words)
    command = [sys.executable, "-c",
               "from rlcourse_machinery.cli import main; raise SystemExit(main())",
               "train", "fetchslide", "--algo", "her", "--steps", str(steps),
               "--run-dir", str(out),
               "--workers", str(workers), "--threads", str(threads),
               "--episodes-per-cycle", str(episodes_per_cycle), *words]
    environment = dict(os.environ, RLCOURSE_NO_PROGRESS="1")
    finished = subprocess.run(command, env=environment, capture_output=True, text=True)
    if finished.returncode != 0:
        raise RuntimeError(f"training run {' '.join(command[3:])} failed:\n{finished.stderr}")
    state = load_file(out / "checkpoint.pt", required=("steps", "train_seconds"))
    seconds = float(state["train_seconds"])
    config = HERConfig.from_dict(state["config"])
    updates = int(state["agent"]["updates"])
    return {"workers": workers, "threads": threads, "episodes_per_cycle": episodes_per_cycle,
            "steps": int(state["steps"]), "updates": updates,
            "actor_updates": updates // config.actor_delay,
            "train_seconds": round(seconds, 1),
            "cpu_seconds_training_process": round(float(state["cpu_seconds"]), 1),
            "cpu_ms_per_step_training_process": round(
                1000 * float(state["cpu_seconds"]) / state["steps"], 3),
            "steps_per_second": round(state["steps"] / seconds, 1),
            "updates_per_second": round(updates / seconds, 1),
            "updates_per_step": round(updates / state["steps"], 4),
            "replayed_samples_per_step": round(updates * config.batch_size / state["steps"], 1)}


def lever_words(steps, tiny):
    """The options every lever's run shares: four evaluations, a checkpoint every 15 s."""
    words = ["--eval-every", str(steps // 4), "--checkpoint-minutes", "0.25"]
    return words + (["--eval-episodes", "2", *TINY_WORDS] if tiny else ["--eval-episodes", "50"])


def run(args):
    if args.tiny and args.steps is not None:
        raise UsageError(f"--tiny runs {TINY_STEPS} steps per run: leave --steps out")
    steps = TINY_STEPS if args.tiny else (8000 if args.steps is None else args.steps)
    if steps < 1000 and not args.tiny:
        raise UsageError(f"--steps must be at least 1000 (20 cycles), got {args.steps}")
    if args.save and not args.save.endswith(".json"):
        raise UsageError(f"--save {args.save}: the file name must end in .json")
    load = os.getloadavg()[0]
    print("timing the parts of a cycle", file=sys.stderr)
    command = f"rlcourse bench {NAME} " + ("--tiny" if args.tiny else f"--steps {steps}")
    result = {"command": command, "load_average_1min_before": round(load, 2),
              "parts": time_parts(*((2, True) if args.tiny else ())), "layouts": {},
              "lever_options": lever_words(steps, args.tiny), "levers": {}}
    extra = TINY_WORDS if args.tiny else []
    with tempfile.TemporaryDirectory(prefix="rlcourse-speed-") as folder:
        for workers, threads, episodes in LAYOUTS[1:2] if args.tiny else LAYOUTS:
            print(f"training {steps} steps: --workers {workers} --threads {threads} "
                  f"--episodes-per-cycle {episodes}", file=sys.stderr)
            label = f"workers {workers}, threads {threads}, {episodes} episodes per cycle"
            result["layouts"][label] = time_layout(
                steps, workers, threads, episodes, folder,
                ["--eval-every", str(10 * steps), *extra])
        for i, (lever, words) in enumerate(LEVERS.items()):
            print(f"training {steps} steps, lever {lever!r}: {' '.join(words) or '(none)'}",
                  file=sys.stderr)
            result["levers"][lever] = time_layout(steps, 1, 1, 4, folder,
                                                  lever_words(steps, args.tiny) + words,
                                                  label=f"lever{i}")
    result["load_average_1min_after"] = round(os.getloadavg()[0], 2)
    if args.save:
        path = Path(args.save)
        partial = path.with_name(path.name + ".tmp")
        partial.write_text(json.dumps(result, indent=1) + "\n")
        os.replace(partial, path)
    return result
