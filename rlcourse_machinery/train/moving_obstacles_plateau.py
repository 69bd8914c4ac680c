"""Why A2C levels off at half of what is possible among moving obstacles (unit 10).

    rlcourse train moving-obstacles-plateau --out rlcourse/data/moving_obstacles --publish

``rlcourse train moving-obstacles`` shows A2C reaching the goal in about half of the
episodes from 20,000 steps on, where the exact optimum (``moving-obstacles-optimum``)
reaches 92% with the return-optimal policy. Three experiments separate the usual suspects:

* **Settings** (`ARMS`): A2C with its defaults and with one setting changed at a time: a
  five times larger entropy bonus (more exploration), a 256 x 256 network (more capacity),
  20-step rollouts (a longer n-step return), a three times smaller learning rate; each on
  ``--seeds`` for ``--steps`` steps, and the defaults once for ``--long-steps`` on the first
  seed. Every 20,000 steps the greedy policy plays 200 episodes (reset seeds 20,000 and up,
  as the training command scores it), and the mean policy entropy of the last 200 updates
  is logged.
* **Capacity**: the same actor network (75 -> 64 -> 64 -> 4, tanh), trained by supervised
  learning (cross-entropy, Adam, ``--bc-epochs`` epochs of mini-batches of 2,048) to
  imitate the return-optimal action at every state (behaviour cloning of the backward
  induction's policy at time 0), is scored exactly (`moving_obstacles_dp.evaluate_policy`).
* **Keeping a good policy**: A2C started from that cloned actor (its critic new) trains for
  ``--steps`` steps on each seed, scored as above.

The result goes to ``OUT/plateau.json`` at the end of the run (``OUT`` inside
``rlcourse/data/`` needs ``--publish``).
"""

import json
import sys
import time

import gymnasium as gym
import numpy as np
import torch

from rlcourse_machinery import arguments
from rlcourse import moving_obstacles_dp as dp
from rlcourse_machinery.train import _runs
from rlcourse_machinery.train.moving_obstacles import DATA, ENV_ID, OutcomeLogger
from rlcourse.errors import InvalidValue, UsageError

NAME = "moving-obstacles-plateau"

FILE = "plateau.json"
EVAL_EVERY = 20_000
EVAL_EPISODES = 200
#: one A2C setting changed at a time from its defaults (`rlcourse.deep.actor_critic.A2C`)
ARMS = {
    "defaults": {},
    "entropy bonus 0.05": {"ent_coef": 0.05},
    "network 256 x 256": {"hidden_sizes": (256, 256)},
    "20-step rollouts": {"n_steps": 20},
    "learning rate 3e-4": {"learning_rate": 3e-4},
}


def add_arguments(parser):
    parser.add_argument("--seeds", type=int, action=arguments.SEED, nargs="+", default=[0, 1, 2],
                        help="one run per seed and experiment (default: 0 1 2)")
    parser.add_argument("--steps", type=int, action=arguments.COUNT, default=200_000,
                        help="environment steps per run (default: 200000)")
    parser.add_argument("--long-steps", type=int, action=arguments.COUNT, default=1_000_000,
                        help="steps of the one long run with the defaults (default: 1000000)")
    parser.add_argument("--bc-epochs", type=int, action=arguments.COUNT, default=30,
                        help="epochs of behaviour cloning (default: 30)")
    _runs.add_arguments(parser, f"folder that receives {FILE} at the end of the run")


class EntropyLogger(OutcomeLogger):
    """The training command's evaluation (`OutcomeLogger`: greedy episodes from seeds 20,000
    up) with the mean policy entropy of the last 200 updates beside it."""

    def evaluate(self, model):
        mean = super().evaluate(model)
        entropy = np.mean([losses[2] for losses in model.losses[-200:]])
        self.rows[-1]["entropy"] = round(float(entropy), 4)
        return mean


def train_a2c(seed, steps, settings=None, actor_state=None):
    """A2C on the world for `steps` steps; its evaluations ``[(step, success, entropy)]``.

    `actor_state` (a state dict) replaces the new actor's weights before training.
    """
    from rlcourse.deep.actor_critic import A2C

    model = A2C(ENV_ID, seed=seed, **(settings or {}))
    if actor_state is not None:
        model.policy.actor.load_state_dict(actor_state)
    logger = EntropyLogger(seed, [gym.make(ENV_ID) for _ in range(EVAL_EPISODES)], EVAL_EVERY)
    model.learn(steps, callback=logger, progress_bar=False)
    return [[row["step"], row["success"], row["entropy"]] for row in logger.rows], model


def exact_success(model, act):
    """The exact probability that the greedy policy `act(observations) -> actions` reaches
    the goal in time, averaged over the starts `reset` draws."""
    table = dp.policy_table(model, act)
    return round(dp.start_value(model, dp.evaluate_policy(model, table, dp.SUCCESS)), 4)


def clone_optimal_policy(world, epochs, seed=0):
    """The A2C actor network trained to imitate the return-optimal action at time 0 in every
    state the robot can be in; ``(state dict, accuracy, exact success)``."""
    from rlcourse.deep.actor_critic import A2C

    _, optimal = dp.backward_induction(world, dp.ENV_REWARDS)
    possible = ~world.occupied.T.astype(bool)            # [robot cell, obstacle tuple]
    possible[world.goal, :] = False
    X = torch.from_numpy(dp.observations(world).reshape(possible.size, -1))[possible.ravel()]
    y = torch.from_numpy(optimal[0].astype(np.int64).ravel())[possible.ravel()]
    actor = A2C(ENV_ID, seed=seed).policy.actor
    torch.manual_seed(seed)
    optimizer = torch.optim.Adam(actor.parameters(), lr=1e-3)
    generator = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        order = torch.randperm(len(X), generator=generator)
        for i in range(0, len(X), 2048):
            batch = order[i:i + 2048]
            loss = torch.nn.functional.cross_entropy(actor(X[batch]), y[batch])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()

    def act(obs):
        with torch.no_grad():
            return actor(torch.from_numpy(obs.reshape(len(obs), -1))).argmax(1).numpy()

    with torch.no_grad():
        accuracy = float((actor(X).argmax(1) == y).float().mean())
    return actor.state_dict(), round(accuracy, 4), exact_success(world, act)


def run(args):
    for option in ("steps", "long_steps"):
        if getattr(args, option) < EVAL_EVERY:
            raise InvalidValue(f"--{option.replace('_', '-')} {getattr(args, option)}: a run "
                               f"needs at least {EVAL_EVERY} steps, the interval between "
                               f"evaluations; give {EVAL_EVERY} or more")
    torch.set_num_threads(1)
    with _runs.Run(NAME, args, args.seeds, [FILE]) as run:
        start = time.perf_counter()
        world = dp.obstacle_model()
        result = {"eval_every": EVAL_EVERY, "eval_episodes": EVAL_EPISODES, "steps": args.steps,
                  "arms": {}, "columns": ["step", "success", "entropy"]}
        for arm, settings in ARMS.items():
            result["arms"][arm] = {"settings": {k: list(v) if isinstance(v, tuple) else v
                                                for k, v in settings.items()}, "runs": {}}
            for seed in args.seeds:
                rows, _ = train_a2c(seed, args.steps, settings)
                result["arms"][arm]["runs"][str(seed)] = rows
                print(f"{arm}, seed {seed}: success {rows[-1][1]}", file=sys.stderr, flush=True)
        rows, _ = train_a2c(args.seeds[0], args.long_steps)
        result["long"] = {"seed": args.seeds[0], "steps": args.long_steps, "rows": rows}
        print(f"defaults, {args.long_steps} steps: success {rows[-1][1]}", file=sys.stderr,
              flush=True)
        actor, accuracy, success = clone_optimal_policy(world, args.bc_epochs)
        result["cloned"] = {"epochs": args.bc_epochs, "accuracy": accuracy,
                            "exact_success": success}
        print(f"cloned actor: accuracy {accuracy}, exact success {success}", file=sys.stderr,
              flush=True)
        result["warm_start"] = {"runs": {}}
        for seed in args.seeds:
            rows, model = train_a2c(seed, args.steps, actor_state=actor)
            result["warm_start"]["runs"][str(seed)] = rows
            print(f"A2C from the cloned actor, seed {seed}: success {rows[-1][1]}",
                  file=sys.stderr, flush=True)
        result["seconds"] = round(time.perf_counter() - start, 1)
        text = json.dumps(result, indent=1) + "\n"
        run.path(FILE).write_text(text)
        run.publish({FILE: text})
    return {"out": str(run.out / FILE), "cloned_success": success, "seconds": result["seconds"]}


def load(path=None) -> dict:
    """The shipped ``plateau.json`` (or the one at `path`)."""
    path = DATA / FILE if path is None else path
    if not path.exists():
        raise UsageError(f"no plateau experiment at {path}: run `rlcourse train "
                         f"moving-obstacles-plateau --out {path.parent} --publish`")
    return json.loads(path.read_text())
