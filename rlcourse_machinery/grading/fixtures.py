"""Objects a check hands the student's code, described as data and built in the student
process from this allow-list.

A check cannot pass the student's code a function of its own (it would have to run in the
grader when the student's code calls it). Instead it passes a `Fixture`: a kind named
here and its data. The student process builds the object (`build`); after the call it
sends back the object's `state()` (for example the arms a bandit was pulled with, or its
generator's state), and the grader's `Fixture` takes it in (`Fixture.update`), so a check
can look at what the student's code did with it.

Environments go the same way: a check passes ``gym.make(id, **kwargs)`` (or `Env`), and the
student process calls ``gym.make`` with a registered id only.
"""

import json

import numpy as np


class Fixture:
    """Grader side: the kind of object and its data; `state` after a call."""

    def __init__(self, kind, **data):
        if kind not in BUILDERS:
            raise ValueError(f"unknown fixture {kind!r}; known: {', '.join(BUILDERS)}")
        self.kind, self.data, self.state = kind, data, {}

    def update(self, state):
        """Take in the state the student process sent back (checked by the builder)."""
        self.state = BUILDERS[self.kind].checked_state(state)
        carried = BUILDERS[self.kind].CARRIED
        for key in carried:
            if key in self.state:
                self.data[key] = self.state[key]

    def local(self):
        """A fresh object of this fixture, built here (for a check's reference solution)."""
        return build(self.kind, dict(self.data))

    def __repr__(self):
        return f"{self.kind}({', '.join(f'{k}={v!r}' for k, v in self.data.items())})"


class LocalObject:
    """The student's function called in this process (a visible check in the student's own
    notebook): fixtures are built here, as the student process builds them when grading,
    and their state is taken back after each call."""

    def __init__(self, function):
        self._function = function

    def __call__(self, *args, **kwargs):
        built = {}

        def local(value):
            if isinstance(value, Fixture):
                built[id(value)] = (value, value.local())
                return built[id(value)][1]
            return value

        result = self._function(*[local(a) for a in args],
                                **{k: local(v) for k, v in kwargs.items()})
        for fixture, instance in built.values():
            fixture.update(instance.state())
        return result

    def __getattr__(self, name):
        return getattr(self._function, name)


# --- builders (run in the student process) -----------------------------------------------------

class _Built:
    CARRIED = ()        # state keys that become the data of the next call (a generator's state)

    def state(self):
        return {}

    @staticmethod
    def checked_state(state):
        from rlcourse_machinery.grading.protocol import ProtocolError

        if type(state) is not dict:
            raise ProtocolError("a malformed fixture state")
        return state


class TablePolicy(_Built):
    """``policy(state)``: ``actions[int(state) % len(actions)]``, or ``mapping[int(state)]``.

    Counts its calls (`calls` in its state), so a check sees how often it was asked."""

    def __init__(self, actions=None, mapping=None):
        if mapping is not None:
            self.mapping = {int(k): int(v) for k, v in dict(mapping).items()}
            self.actions = None
        else:
            self.actions = [int(a) for a in actions]
            self.mapping = None
        self.calls = 0

    def __call__(self, observation):
        self.calls += 1
        s = int(observation)
        if self.mapping is not None:
            return self.mapping[s]
        return self.actions[s % len(self.actions)]

    def state(self):
        return {"calls": self.calls}


class Pull(_Built):
    """A bandit's ``pull(arm) -> reward``.

    With `reward`: always that reward. With `probs` and `seed` (or a carried generator
    `rng`): a Bernoulli reward ``int(rng.random() < probs[arm])``. It logs the arms pulled
    (`log` in its state) and carries its generator's state to the next call."""

    CARRIED = ("rng",)

    def __init__(self, reward=None, probs=None, seed=None, rng=None):
        from rlcourse_machinery.grading.protocol import generator_from

        self.reward, self.probs = reward, None if probs is None else [float(p) for p in probs]
        self.rng = None
        if self.probs is not None:
            self.rng = (generator_from(json.loads(rng)) if rng is not None
                        else np.random.default_rng(seed))
        self.log = []

    def __call__(self, arm):
        arm = int(arm)
        self.log.append(arm)
        if self.probs is None:
            return self.reward
        return int(self.rng.random() < self.probs[arm])

    def state(self):
        from rlcourse_machinery.grading.protocol import generator_state

        out = {"log": self.log[:100_000]}
        if self.rng is not None:
            out["rng"] = json.dumps(generator_state(self.rng))   # 128-bit ints: as text
        return out

    @staticmethod
    def checked_state(state):
        from rlcourse_machinery.grading.protocol import ProtocolError

        state = _Built.checked_state(state)
        log = state.get("log", [])
        if type(log) is not list or not all(type(a) is int for a in log):
            raise ProtocolError("a malformed pull log")
        return state


BUILDERS = {"table_policy": TablePolicy, "pull": Pull}


def build(kind, data):
    """The object of fixture `kind` from its `data` (student side)."""
    if kind not in BUILDERS or type(data) is not dict:
        raise ValueError(f"unknown fixture {kind!r}")
    return BUILDERS[kind](**{str(k): v for k, v in data.items()})


def make_env(env_id, kwargs, max_episode_steps=None):
    """``gym.make`` of a registered id (student side): the course's environments are
    registered by importing `rlcourse.envs`; an id that names a module to import is refused."""
    import gymnasium as gym

    import rlcourse.envs  # noqa: F401  (registers rlcourse/... ids)

    if ":" in env_id or env_id not in gym.registry:
        raise ValueError(f"{env_id!r} is not a registered environment id")
    extra = {} if max_episode_steps is None else {"max_episode_steps": int(max_episode_steps)}
    return gym.make(env_id, **dict(kwargs), **extra)


# --- torch modules the grader sends by value ----------------------------------------------------

def module_spec(module):
    """A ``torch.nn`` module (only standard layers) as plain data: class, plain attributes,
    parameters, buffers, children."""
    import torch

    kind = type(module)
    if not kind.__module__.startswith("torch.nn.modules.") or \
            getattr(torch.nn, kind.__name__, None) is not kind:
        raise TypeError(f"a check can send only torch.nn layers, not {kind.__name__}")
    internal = set(vars(torch.nn.Module())) | {"training"}
    attrs = {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(module).items()
             if k not in internal}
    return {"class": kind.__name__, "attrs": attrs,
            "tuples": [k for k, v in vars(module).items() if isinstance(v, tuple)],
            "training": bool(module.training),
            "params": {k: p for k, p in module._parameters.items()},
            "buffers": {k: b for k, b in module._buffers.items()},
            "children": {k: module_spec(m) for k, m in module._modules.items()}}


def build_module(spec):
    """The module `module_spec` describes (student side)."""
    import torch

    kind = getattr(torch.nn, str(spec["class"]), None)
    if not (isinstance(kind, type) and issubclass(kind, torch.nn.Module)
            and kind.__module__.startswith("torch.nn.modules.")):
        raise ValueError(f"{spec['class']!r} is not a torch.nn layer")
    module = kind.__new__(kind)
    torch.nn.Module.__init__(module)
    tuples = set(spec.get("tuples", []))
    for key, value in dict(spec["attrs"]).items():
        if key.startswith("__") or callable(getattr(kind, key, None)):
            raise ValueError(f"a {kind.__name__} layer cannot have the attribute {key!r}")
        object.__setattr__(module, key, tuple(value) if key in tuples else value)
    module.training = bool(spec.get("training", True))
    for key, p in dict(spec["params"]).items():
        module._parameters[str(key)] = None if p is None else torch.nn.Parameter(
            p.detach(), requires_grad=bool(p.requires_grad))
    for key, b in dict(spec["buffers"]).items():
        module._buffers[str(key)] = b
    for key, child in dict(spec["children"]).items():
        module._modules[str(key)] = build_module(child)
    return module
