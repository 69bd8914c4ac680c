"""Collecting (and optionally evaluating) for ``rlcourse train fetchslide --algo her``.

Two collectors with the same verbs, `make_collector` picks one:

* `InlineCollector` (``--workers 0``): everything in this process, when asked;
* `ProcessCollector` (``--workers 1``): a second process collects the next cycle's episodes
  (`rlcourse.deep.rollouts.collect_episodes`, numpy) while this one trains.

Verbs: ``submit(weights, seeds, rng_seed, random_eps, noise_eps)`` asks for one exploring
episode per seed, acting with `HERAgent.policy_weights()`; ``result()`` waits for those
episodes. ``submit_evaluation(tag, policy, seeds)`` asks for the deterministic evaluation of
`policy` (`policy_message`) on `seeds` (``--eval-in-collector``); ``evaluations(wait)``
returns the finished ones as ``(tag, {"success", "final_distance"})``, all of them when
`wait`.

The messages to the second process, each a tuple named by its first item, and its answers:

    ("collect", weights, seeds, rng_seed, random_eps, noise_eps) -> ("episodes", [episode])
    ("evaluate", tag, policy, seeds)                            -> ("evaluation", tag, result)
    None                                                        -> the process exits

The second process answers collection requests first: an evaluation runs
`EVALUATION_PIECE` episodes at a time, between requests, so the trainer never waits for
one longer than a piece.
"""

import os

import numpy as np

from rlcourse.deep.rollouts import collect_episodes, make_collect_envs

EVALUATION_ENVS = 10        # as the trainer's own evaluation: episodes in lockstep
EVALUATION_PIECE = 10       # episodes an evaluation runs between two collection requests


def policy_message(agent):
    """The agent's deterministic policy as plain numpy (sent through the pipe)."""
    c = agent.config
    return {"hidden": c.hidden, "layers": c.layers, "obs_clip": c.obs_clip,
            "actor": {k: v.numpy().copy() for k, v in agent.actor.state_dict().items()},
            "normalizer": agent.normalizer.state_dict()}


def torch_policy(message):
    """`rlcourse.fetchslide.Policy` from `policy_message`: the same torch actor and
    normaliser as the agent's own `act_flat`, so that its evaluation gives the same numbers."""
    import torch

    from rlcourse.deep.ddpg import make_actor
    from rlcourse.fetchslide import INPUT_SIZE, Normalizer, Policy

    actor = make_actor(message["hidden"], message["layers"])
    actor.load_state_dict({k: torch.from_numpy(v) for k, v in message["actor"].items()})
    normalizer = Normalizer(INPUT_SIZE)
    normalizer.load_state_dict(message["normalizer"])
    return Policy(actor, normalizer, message["obs_clip"])


def evaluation_pieces(policy, seeds, envs):
    """Evaluate `policy` (`policy_message`) on `seeds`, `EVALUATION_PIECE` episodes at a
    time: a generator that yields None after each piece and the result after the last."""
    from rlcourse.fetchslide import run_episodes

    act = torch_policy(policy).act_flat
    success, distance = [], []
    for first in range(0, len(seeds), EVALUATION_PIECE):
        result = run_episodes(act, seeds[first:first + EVALUATION_PIECE], envs)
        success.append(result["success"])
        distance.append(result["final_distance"])
        if first + EVALUATION_PIECE < len(seeds):
            yield None
    yield {"success": np.concatenate(success), "final_distance": np.concatenate(distance)}


class InlineCollector:
    """Collects (and evaluates) in this process, when asked (``--workers 0``)."""

    def __init__(self, n_envs):
        self.envs = make_collect_envs(n_envs)
        self.eval_envs = None
        self.request = None
        self.finished = []

    def submit(self, weights, seeds, rng_seed, random_eps, noise_eps):
        self.request = (weights, seeds, rng_seed, random_eps, noise_eps)

    def result(self):
        weights, seeds, rng_seed, random_eps, noise_eps = self.request
        rng = np.random.default_rng(rng_seed)
        return collect_episodes(self.envs, weights, seeds, rng, random_eps, noise_eps)

    def submit_evaluation(self, tag, policy, seeds):
        self.eval_envs = self.eval_envs or make_collect_envs(EVALUATION_ENVS)
        *_, result = evaluation_pieces(policy, seeds, self.eval_envs)
        self.finished.append((tag, result))

    def evaluations(self, wait=False):
        finished, self.finished = self.finished, []
        return finished

    def close(self):
        for env in self.envs + (self.eval_envs or []):
            env.close()


_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _collector_main(connection, n_envs):
    """The second process: answer the messages of the module docstring until None."""
    import signal

    # Ctrl-C reaches the whole process group: the training process saves and stops the
    # collector itself, so the collector ignores it (no second traceback).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    envs = make_collect_envs(n_envs)
    eval_envs = None
    evaluations = []            # [tag, generator] of the evaluations under way, oldest first
    connection.send("ready")
    while True:
        if evaluations and not connection.poll():
            tag, pieces = evaluations[0]
            result = next(pieces)
            if result is not None:
                evaluations.pop(0)
                connection.send(("evaluation", tag, result))
            continue
        message = connection.recv()
        if message is None:
            break
        if message[0] == "collect":
            weights, seeds, rng_seed, random_eps, noise_eps = message[1:]
            rng = np.random.default_rng(rng_seed)
            connection.send(("episodes", collect_episodes(envs, weights, seeds, rng,
                                                          random_eps, noise_eps)))
        elif message[0] == "evaluate":
            if eval_envs is None:
                import torch

                torch.set_num_threads(1)
                eval_envs = make_collect_envs(EVALUATION_ENVS)
            tag, policy, seeds = message[1:]
            evaluations.append((tag, evaluation_pieces(policy, seeds, eval_envs)))
    connection.close()


class ProcessCollector:
    """Collects episodes in a second process, while this one trains (``--workers 1``).

    `submit` sends the current actor weights and returns at once; `result` waits for the
    episodes. The data is therefore one cycle (40 updates) behind the newest actor, which an
    off-policy method does not mind; in exchange collection and training run on two cores.
    Evaluations (`submit_evaluation`) run there too, between collection requests.
    """

    def __init__(self, n_envs):
        import multiprocessing

        context = multiprocessing.get_context("spawn")
        self.connection, child = context.Pipe()
        self.process = context.Process(target=_collector_main, args=(child, n_envs),
                                       daemon=True)
        self.episodes, self.finished, self.pending = [], [], 0
        # One BLAS thread in the worker, set before it imports numpy: OpenBLAS's idle
        # threads spin, and on two cores they took the CPU from the training process (its
        # updates ran four times slower, measured).
        saved = {name: os.environ.get(name) for name in _THREAD_VARIABLES}
        os.environ.update({name: "1" for name in _THREAD_VARIABLES})
        try:
            self.process.start()
        finally:
            for name, value in saved.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value
        child.close()
        # Wait until the worker has imported everything and built its environments, so
        # that start-up time is not counted as training time and a broken worker fails here.
        try:
            ready = self.connection.recv()
        except EOFError:
            ready = None
        if ready != "ready":
            self.process.join(timeout=5)
            raise RuntimeError("the episode-collecting process did not start (exit code "
                               f"{self.process.exitcode}); run with --workers 0 to collect "
                               "in this process")

    def submit(self, weights, seeds, rng_seed, random_eps, noise_eps):
        self.connection.send(("collect", weights, seeds, rng_seed, random_eps, noise_eps))

    def _receive(self):
        answer = self.connection.recv()
        if answer[0] == "episodes":
            self.episodes.append(answer[1])
        else:
            self.finished.append(answer[1:])
            self.pending -= 1

    def result(self):
        while not self.episodes:
            self._receive()
        return self.episodes.pop(0)

    def submit_evaluation(self, tag, policy, seeds):
        self.connection.send(("evaluate", tag, policy, seeds))
        self.pending += 1

    def evaluations(self, wait=False):
        while self.pending and (wait or self.connection.poll()):
            self._receive()
        finished, self.finished = self.finished, []
        return finished

    def close(self):
        try:
            self.connection.send(None)
        except (BrokenPipeError, OSError):
            pass
        self.process.join(timeout=10)
        if self.process.is_alive():
            self.process.terminate()


def make_collector(workers, n_envs):
    """`ProcessCollector` for ``workers=1``, `InlineCollector` for 0."""
    return ProcessCollector(n_envs) if workers else InlineCollector(n_envs)
