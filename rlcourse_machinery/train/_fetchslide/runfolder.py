"""The run folder of ``rlcourse train fetchslide`` and its checkpoints.

A run folder holds ``checkpoint.pt`` (everything needed to continue: networks, optimizer
state, normaliser, replay or elite buffer, random-number states, counters, the evaluation
history), ``eval.csv``, ``policy.pt`` (the latest actor), ``best_policy.pt`` and, for HER,
``snapshots/`` and, with ``--buffer-chunks``, ``buffer/`` (the replay buffer in chunks,
`bufferfiles`); for the elite method ``iterations.csv`` and, when asked, ``checkpoints/``.
Files are written atomically (a temporary file renamed over the old one), so a kill leaves
the previous version intact, and at worst a ``*.tmp`` file that the next start removes.
"""

import sys
from pathlib import Path

import numpy as np

from rlcourse.errors import UsageError
from rlcourse_machinery.train._fetchslide import bufferfiles
from rlcourse_machinery.train._fetchslide.options import check_resume_options
from rlcourse_machinery.train._fetchslide.results import EVAL_CSV, ITERATION_CSV

CHECKPOINT = "checkpoint.pt"
SNAPSHOTS = "snapshots"
KEPT = "checkpoints"
KIND = "rlcourse-fetchslide-checkpoint"
POLICY_KIND = "rlcourse-fetchslide-policy"
RUN_FILES = (CHECKPOINT, EVAL_CSV, ITERATION_CSV, "policy.pt", "best_policy.pt", SNAPSHOTS,
             KEPT, bufferfiles.FOLDER)


def clean_temporaries(out, quiet=False):
    """Remove the ``*.tmp`` files an interrupted write left in `out` (and its snapshot and
    checkpoint folders); returns their names (and says so on stderr unless `quiet`)."""
    out = Path(out)
    removed = []
    for folder in (out, out / SNAPSHOTS, out / KEPT, out / bufferfiles.FOLDER):
        if folder.is_dir():
            for path in folder.glob("*.tmp"):
                if path.is_file():
                    path.unlink()
                    removed.append(str(path.relative_to(out)))
    if removed and not quiet:
        print(f"removed {len(removed)} unfinished temporary file(s) in {out} "
              f"({', '.join(sorted(removed)[:3])}{', ...' if len(removed) > 3 else ''})",
              file=sys.stderr)
    return removed


def check_fresh(out):
    """A fresh run starts in an empty folder (or one without another run's files)."""
    out = Path(out)
    checkpoint = out / CHECKPOINT
    if checkpoint.is_dir():
        raise UsageError(f"{checkpoint} is a folder, not a checkpoint: this is not a run "
                         "folder to train into; choose a new --run-dir folder (nothing was "
                         "touched)")
    found = [name for name in RUN_FILES if (out / name).exists()]
    if checkpoint.is_file():
        raise UsageError(f"{checkpoint} exists: continue that run with --resume, or choose "
                         "a new --run-dir folder (nothing was overwritten)")
    if found:
        raise UsageError(f"{out} holds another run's files ({', '.join(found)}) but no "
                         "checkpoint to resume: choose a new --run-dir folder, or move those "
                         "files away first (nothing was overwritten)")


def load_run(out, algo):
    """The checkpoint of the run in `out`, checked to be a FetchSlide run of `algo`."""
    from rlcourse.fetchslide import load_file

    path = Path(out) / CHECKPOINT
    if path.is_dir():
        raise UsageError(f"--resume: {path} is a folder, not a checkpoint file; there is no "
                         "run to resume here (nothing in it was touched)")
    if not path.is_file():
        raise UsageError(f"--resume: no checkpoint at {path}; start a fresh run without "
                         "--resume, or point --run-dir at the run folder")
    state = load_file(path, required=("kind", "algo", "config", "agent", "steps"))
    if state["kind"] != KIND:
        raise UsageError(f"{path} is not a FetchSlide training checkpoint (kind "
                         f"{state['kind']!r})")
    if state["algo"] != algo:
        raise UsageError(f"{path} is a checkpoint of --algo {state['algo']}, not --algo "
                         f"{algo}: resume with --algo {state['algo']}")
    return state


def restore(args, out, algo, options, config_class, agent_class, what):
    """Rebuild a run from its checkpoint: ``(state, config, agent, rng)``, with clear errors."""
    import torch

    from rlcourse.fetchslide import EPISODE_STEPS

    state = load_run(out, algo)
    path = Path(out) / CHECKPOINT
    if algo == "elite":     # runs from before T was an option ran 50-step trajectories
        state["config"].setdefault("max_episode_steps", EPISODE_STEPS)
    if hasattr(config_class, "from_dict"):     # HERConfig: also the files of earlier versions
        config = config_class.from_dict(state["config"], what=str(path))
    else:
        try:
            config = config_class(**state["config"])
        except TypeError as error:
            raise UsageError(f"{path} was written by another version of the trainer "
                             f"({error})") from None
    check_resume_options(args, options, config.to_dict())
    if getattr(args, "seed", None) is not None and args.seed != state["seed"]:
        raise UsageError(f"--seed {args.seed} differs from the seed of the run being resumed "
                         f"({state['seed']}): leave --seed out, or give the same one")
    agent = agent_class(config, seed=state["seed"])
    try:
        agent.load_state_dict(state["agent"])
        if "buffer_chunks" in state["agent"]:
            bufferfiles.load_chunks(out, agent.buffer, state["agent"]["buffer_chunks"])
    except (KeyError, ValueError, RuntimeError) as error:
        raise UsageError(f"{path} does not match {what} "
                         f"({type(error).__name__}: {error})") from None
    rng = np.random.default_rng()
    rng.bit_generator.state = state["rng"]
    torch.set_rng_state(state["torch_rng"])
    return state, config, agent, rng


def policy_state(actor, normalizer, algo, config, extra=None):
    """What `rlcourse.load_policy` reads: the actor's weights and the normaliser only."""
    state = {"kind": POLICY_KIND, "algo": algo, "hidden": config["hidden"],
             "layers": config["layers"],
             "actor": {k: v.clone() for k, v in actor.state_dict().items()},
             "normalizer": None if normalizer is None else normalizer.state_dict(),
             "obs_clip": config.get("obs_clip", None)}
    state.update(extra or {})
    return state


def save_policy(path, actor, normalizer, algo, config, extra=None):
    from rlcourse.fetchslide import save_file

    return save_file(path, **policy_state(actor, normalizer, algo, config, extra))
