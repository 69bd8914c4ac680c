"""FetchSlide helpers: make the environment, flatten its goal-conditioned observation, load
a trained policy.

``FetchSlide-v4`` comes from Gymnasium-Robotics. Its 1.4.2 release fails to build the
environment with mujoco >= 3.12 (AssertionError in ``set_joint_qpos``), so the course pins
mujoco to 3.3-3.11.

Rendering without a screen: MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when it is
first imported. Importing ``rlcourse`` (which this module does) selects EGL on a Linux
machine with no display, unless you chose a backend yourself (`rlcourse.headless`);
`rendering_backend()` tells which one is in force.

The observation is a dictionary: ``observation`` (25 numbers: gripper, puck, velocities),
``achieved_goal`` (3: where the puck is) and ``desired_goal`` (3: where it should go). The
policies of this unit see ``flatten_obs(obs)``: the 25 observations followed by the desired
goal, 28 numbers, normalised by a running `Normalizer`.

Stored training logs (`rlcourse.data`, subject ``fetchslide``) read as columns with
`load_columns`.
"""

import contextlib
import io
import os
from pathlib import Path

import numpy as np
import gymnasium as gym

import rlcourse  # noqa: F401  (chooses the headless backend before MuJoCo is imported)

ENV_ID = "FetchSlide-v4"
OBS_SIZE = 25
GOAL_SIZE = 3
INPUT_SIZE = OBS_SIZE + GOAL_SIZE
ACTION_SIZE = 4
EPISODE_STEPS = 50
DISTANCE_THRESHOLD = 0.05
# What the 25 entries of obs["observation"] are (gymnasium_robotics fetch_env._get_obs).
OBSERVATION_NAMES = (
    [f"gripper position {c}" for c in "xyz"]
    + [f"puck position {c}" for c in "xyz"]
    + [f"puck position relative to the gripper {c}" for c in "xyz"]
    + ["right finger joint position", "left finger joint position"]
    + [f"puck rotation (Euler angle) {c}" for c in "xyz"]
    + [f"puck velocity relative to the gripper {c} (m per step)" for c in "xyz"]
    + [f"puck angular velocity {c} (per step)" for c in "xyz"]
    + [f"gripper velocity {c} (m per step)" for c in "xyz"]
    + ["right finger joint velocity", "left finger joint velocity"])
ACTION_NAMES = [f"gripper displacement {c} (x 5 cm per step)" for c in "xyz"] + [
    "finger opening (ignored: the gripper is blocked closed)"]
SHIPPED = Path(__file__).resolve().parent / "data" / "fetchslide"
SHIPPED_POLICY = SHIPPED / "policy.pt"


def load_columns(name):
    """A stored FetchSlide log, ``rlcourse.data.load("fetchslide", name)``, as columns: a dict
    of float arrays, one per field (an empty field becomes nan)."""
    from rlcourse.data import load

    rows = load("fetchslide", name)
    return {key: np.array([np.nan if row[key] is None else row[key] for row in rows], float)
            for key in rows[0]}


def register_robotics():
    """Register Gymnasium-Robotics' environments, without its import-time notice.

    gymnasium-robotics 1.4.2 prints a notice about the Adroit environments to stderr when it
    is imported; it does not concern FetchSlide, and it would make notebook outputs differ.
    """
    with contextlib.redirect_stderr(io.StringIO()):
        import gymnasium_robotics
    gym.register_envs(gymnasium_robotics)


def make_env(render_mode=None, **kwargs):
    """``gymnasium.make("FetchSlide-v4")`` (50 steps per episode, sparse reward)."""
    register_robotics()
    return gym.make(ENV_ID, render_mode=render_mode, **kwargs)


def rendering_backend():
    """The MuJoCo OpenGL backend in force (``"egl"`` headless), or None for MuJoCo's default."""
    return os.environ.get("MUJOCO_GL")


def flatten_obs(obs):
    """The 28 policy inputs: ``observation`` (25) then ``desired_goal`` (3).

    Works on one observation dictionary (returns shape (28,)) or on a dictionary of batches
    (arrays of shape (n, 25) and (n, 3); returns (n, 28)).
    """
    try:
        observation, goal = obs["observation"], obs["desired_goal"]
    except (TypeError, KeyError, IndexError):
        raise ValueError("expected FetchSlide's observation dictionary with keys "
                         "'observation' and 'desired_goal', got "
                         f"{type(obs).__name__}") from None
    observation = np.asarray(observation, dtype=np.float32)
    goal = np.asarray(goal, dtype=np.float32)
    if observation.shape[-1] != OBS_SIZE or goal.shape[-1] != GOAL_SIZE:
        raise ValueError(f"expected observation (..., {OBS_SIZE}) and desired_goal "
                         f"(..., {GOAL_SIZE}), got {observation.shape} and {goal.shape}")
    return np.concatenate([observation, goal], axis=-1)


class Normalizer:
    """Running mean and standard deviation of the inputs; ``normalize`` clips at `clip`.

    ``(x - mean) / max(std, eps)``, clipped to ``[-clip, clip]`` (5 in HER's baselines code,
    with eps = 0.01): the puck's coordinates (about 1 m) and its velocities (near 0) then
    reach the network on the same scale. Sums are kept in float64 so that a long run does not
    lose precision.
    """

    def __init__(self, size, eps=0.01, clip=5.0):
        self.size, self.eps, self.clip = int(size), float(eps), float(clip)
        self.sum = np.zeros(self.size)
        self.sumsq = np.zeros(self.size)
        self.count = 0
        self.mean = np.zeros(self.size, dtype=np.float32)
        self.std = np.ones(self.size, dtype=np.float32)

    def update(self, x):
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.size)
        self.sum += x.sum(axis=0)
        self.sumsq += np.square(x).sum(axis=0)
        self.count += len(x)
        mean = self.sum / self.count
        var = np.maximum(self.eps ** 2, self.sumsq / self.count - np.square(mean))
        self.mean = mean.astype(np.float32)
        self.std = np.sqrt(var).astype(np.float32)

    def normalize(self, x):
        return np.clip((np.asarray(x, dtype=np.float32) - self.mean) / self.std,
                       -self.clip, self.clip)

    def state_dict(self):
        return {"size": self.size, "eps": self.eps, "clip": self.clip, "sum": self.sum.copy(),
                "sumsq": self.sumsq.copy(), "count": self.count, "mean": self.mean.copy(),
                "std": self.std.copy()}

    def load_state_dict(self, state):
        if int(state["size"]) != self.size:
            raise ValueError(f"normaliser of size {state['size']} cannot load into {self.size}")
        self.eps, self.clip = float(state["eps"]), float(state["clip"])
        self.sum = _numpy(state["sum"], np.float64)
        self.sumsq = _numpy(state["sumsq"], np.float64)
        self.count = int(state["count"])
        self.mean = _numpy(state["mean"], np.float32)
        self.std = _numpy(state["std"], np.float32)


def _numpy(value, dtype) -> np.ndarray:
    """A copy of `value` (an array, a list, or a tensor of a loaded checkpoint) as `dtype`."""
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    return np.array(value, dtype=dtype)


def success(achieved_goal, desired_goal, threshold=DISTANCE_THRESHOLD):
    """1.0 where the puck is within `threshold` metres (5 cm) of the goal, else 0.0."""
    distance = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
    return (distance < threshold).astype(np.float32)


def sparse_reward(achieved_goal, desired_goal, threshold=DISTANCE_THRESHOLD):
    """FetchSlide's reward, batched: 0 within 5 cm of the goal, -1 farther away.

    The same as ``env.unwrapped.compute_reward`` (``-(distance > threshold)``; at exactly
    5 cm the reward is already 0 while ``is_success``, ``distance < threshold``, is not).
    """
    distance = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
    return -(distance > threshold).astype(np.float32)


# --- files that hold weights, never code ------------------------------------------------------

def save_file(path, **state):
    """Save `state` atomically (`rlcourse.deep.nets.save_checkpoint`) in a form that
    `load_file` reads without unpickling arbitrary objects: tensors, numbers, strings and
    containers only (`rlcourse.deep.nets.plain`)."""
    from rlcourse.deep.nets import save_checkpoint

    return save_checkpoint(path, **state)


def load_file(path, required=()):
    """Load a file of `save_file` with ``weights_only=True`` (`rlcourse.deep.nets.load_checkpoint`):
    a file that would need to run code to load (a crafted pickle) is refused with a
    `UsageError`, never executed.

    Files written before this format (numpy arrays inside) load too: numpy's array
    reconstruction is the only extra type allowed.
    """
    from rlcourse.deep.nets import load_checkpoint

    try:
        from numpy._core.multiarray import _reconstruct
    except ImportError:  # pragma: no cover - numpy 1
        from numpy.core.multiarray import _reconstruct
    allowed = [np.ndarray, np.dtype, _reconstruct]
    allowed += [type(np.dtype(t)) for t in ("float32", "float64", "int64", "int32", "bool")]
    return load_checkpoint(path, required, allowed_globals=allowed, what="file")


# --- trained policies -------------------------------------------------------------------------

class Policy:
    """A trained FetchSlide policy: observation dictionary -> action, on the CPU.

    Call it on one observation (returns an array of 4 actions in [-1, 1]) or on a dictionary
    of batches (``observation`` (n, 25), ``desired_goal`` (n, 3); returns (n, 4)).
    ``act_flat`` takes the 28 flat inputs of `flatten_obs` directly. ``info`` holds what the
    file records (algorithm, steps, training time).
    """

    def __init__(self, actor, normalizer=None, obs_clip=None, info=None):
        self.actor, self.normalizer, self.obs_clip = actor.eval(), normalizer, obs_clip
        self.info = dict(info or {})

    def act_flat(self, x):
        import torch

        x = np.asarray(x, dtype=np.float32)
        if self.obs_clip is not None:
            x = np.clip(x, -self.obs_clip, self.obs_clip)
        if self.normalizer is not None:
            x = self.normalizer.normalize(x)
        with torch.no_grad():
            return self.actor(torch.as_tensor(x, dtype=torch.float32)).numpy()

    def __call__(self, obs):
        return self.act_flat(flatten_obs(obs))

    def __repr__(self):
        keys = ("algo", "steps", "train_seconds")
        return "Policy(" + ", ".join(f"{k}={self.info[k]!r}" for k in keys if k in self.info) + ")"


def load_policy(name_or_path, device="cpu"):
    """Load a trained policy: ``"fetchslide"`` (the shipped one) or a ``policy.pt`` path.

    A run folder of ``rlcourse train fetchslide`` also works (its ``policy.pt``), and so
    does its ``checkpoint.pt``, of either algorithm (DDPG+HER or the elite method). Files
    are read with `load_file`, which never runs code from a file. Everything runs on the
    CPU; `device` must be ``"cpu"``.
    """
    from rlcourse.errors import UsageError

    if str(device) != "cpu":
        raise ValueError(f"FetchSlide policies run on the CPU only; got device={device!r}")
    if str(name_or_path) == "fetchslide":
        path = SHIPPED_POLICY
        if not path.is_file():
            raise UsageError(f"the shipped policy is missing ({path}): reinstall rlcourse")
    else:
        path = Path(name_or_path)
        if path.is_dir():
            path = path / "policy.pt"
    from rlcourse.deep.nets import mlp
    from torch import nn

    state = load_file(path, required=("kind",))
    if state["kind"] == "rlcourse-fetchslide-checkpoint":
        state = _policy_from_checkpoint(state)
    if state["kind"] != "rlcourse-fetchslide-policy":
        raise UsageError(f"{path} is not a FetchSlide policy (kind {state['kind']!r})")
    actor = mlp([INPUT_SIZE] + [int(state["hidden"])] * int(state["layers"]) + [ACTION_SIZE],
                output_activation=nn.Tanh)
    try:
        actor.load_state_dict(state["actor"])
    except RuntimeError as error:
        raise UsageError(f"{path}: the actor's weights do not fit a {state['layers']} x "
                         f"{state['hidden']} network ({error})") from None
    normalizer = None
    if state.get("normalizer") is not None:
        normalizer = Normalizer(INPUT_SIZE)
        normalizer.load_state_dict(state["normalizer"])
    info = {k: v for k, v in state.items() if k not in ("actor", "normalizer", "kind")}
    info["path"] = str(path)
    return Policy(actor, normalizer, state.get("obs_clip"), info)


def _policy_from_checkpoint(state):
    """The policy inside a training checkpoint: the HER actor or the elite policy network."""
    from rlcourse.errors import UsageError

    agent = state["agent"]
    actor = agent.get("actor", agent.get("policy"))
    if actor is None:
        raise UsageError(f"this {state.get('algo')!r} checkpoint holds no policy network "
                         f"(keys {sorted(agent)})")
    return {"kind": "rlcourse-fetchslide-policy", "algo": state["algo"],
            "hidden": state["config"]["hidden"], "layers": state["config"]["layers"],
            "actor": actor, "normalizer": agent.get("normalizer"),
            "obs_clip": state["config"].get("obs_clip"), "steps": state["steps"],
            "train_seconds": state["train_seconds"]}


def run_episodes(act_flat, seeds, envs, steps=EPISODE_STEPS):
    """Deterministic episodes from ``reset(seed=s)`` for each of `seeds`, `len(envs)` at a time.

    The environments run in lockstep, so that `act_flat` (a batch of 28 flat inputs (n, 28)
    -> actions (n, 4)) runs once per step for all of them. Each episode runs `steps` steps
    (the standard episode: 50). Returns a dictionary of arrays: ``seeds``, ``success``
    (0/1 at the last step), ``final_distance`` (puck to goal, m), ``reached`` (whether the
    puck was within 5 cm of the goal at any step), and the positions ``start`` (puck after
    reset), ``final`` (puck at the end) and ``goal``, each (episodes, 3).
    """
    seeds = np.asarray(seeds)
    n = len(seeds)
    success, distance, reached = np.zeros(n), np.zeros(n), np.zeros(n)
    start_pos, final_pos, goal_pos = (np.zeros((n, 3)) for _ in range(3))
    for first in range(0, n, len(envs)):
        chunk = seeds[first:first + len(envs)]
        rows = slice(first, first + len(chunk))
        current = [env.reset(seed=int(s))[0] for env, s in zip(envs, chunk)]
        start_pos[rows] = [o["achieved_goal"] for o in current]
        infos = [None] * len(chunk)
        for _ in range(int(steps)):
            actions = np.asarray(act_flat(np.stack([flatten_obs(o) for o in current])),
                                 np.float32)
            for i in range(len(chunk)):
                current[i], _, _, _, infos[i] = envs[i].step(actions[i])
                reached[first + i] = max(reached[first + i], float(infos[i]["is_success"]))
        success[rows] = [float(info["is_success"]) for info in infos]
        distance[rows] = [float(np.linalg.norm(o["achieved_goal"] - o["desired_goal"]))
                          for o in current]
        final_pos[rows] = [o["achieved_goal"] for o in current]
        goal_pos[rows] = [o["desired_goal"] for o in current]
    return {"seeds": seeds, "success": success, "final_distance": distance,
            "reached": reached, "start": start_pos, "final": final_pos, "goal": goal_pos}


def evaluate_policy(policy, episodes=100, seed_start=0, n_envs=10):
    """Run `policy` deterministically on episodes seeded ``seed_start .. seed_start + n - 1``.

    `policy` is a `Policy` (or any callable on one observation dictionary). Runs `n_envs`
    environments in lockstep (`run_episodes`) and returns its dictionary of arrays.
    """
    if episodes <= 0:
        raise ValueError(f"episodes must be positive, got {episodes}")
    act = getattr(policy, "act_flat", None)
    if act is None:
        def act(x):
            return np.stack([np.asarray(policy({"observation": row[:OBS_SIZE],
                                                "desired_goal": row[OBS_SIZE:]}))
                             for row in x])
    envs = [make_env().unwrapped for _ in range(min(n_envs, episodes))]
    try:
        return run_episodes(act, np.arange(seed_start, seed_start + episodes), envs)
    finally:
        for env in envs:
            env.close()
