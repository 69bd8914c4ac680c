"""Bad input gets a clear error before any work is done, and nothing it touches is lost.

Each row: a call that must be refused, the exception type it must raise, and the words the
one-line message must contain (the argument's name, the value, the allowed range or fix).
"""

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from rlcourse import validate
from rlcourse.errors import InvalidType, InvalidValue, UsageError

NAN, INF = float("nan"), float("inf")


def refused(call, kind, *words):
    """Run `call`; it must raise `kind` with a one-line message holding every word."""
    with pytest.raises(kind) as caught:
        call()
    message = str(caught.value)
    assert "\n" not in message, message
    for word in words:
        assert word in message, f"{word!r} missing from {message!r}"
    return message


# --- rlcourse.validate: numbers ----------------------------------------------------------

NUMBER_CASES = [
    # (check, args, exception, words in the message)
    (validate.probability, ("epsilon", -0.1), ValueError, ["epsilon", "-0.1", "[0, 1]"]),
    (validate.probability, ("epsilon", 1.5), ValueError, ["epsilon", "1.5", "[0, 1]"]),
    (validate.probability, ("epsilon", NAN), ValueError, ["epsilon", "nan"]),
    (validate.probability, ("epsilon", "0.1"), TypeError, ["epsilon", "'0.1'", "str"]),
    (validate.probability, ("epsilon", None), TypeError, ["epsilon", "None"]),
    (validate.probability, ("epsilon", True), TypeError, ["epsilon", "True", "bool"]),
    (validate.step_size, ("alpha", 0), ValueError, ["alpha", "0", "(0, 1]"]),
    (validate.step_size, ("alpha", -1), ValueError, ["alpha", "-1", "(0, 1]"]),
    (validate.step_size, ("alpha", 1.5), ValueError, ["alpha", "1.5", "(0, 1]"]),
    (validate.step_size, ("alpha", NAN), ValueError, ["alpha", "nan", "(0, 1]"]),
    (validate.step_size, ("--alpha", INF), ValueError, ["--alpha", "inf"]),
    (validate.step_size, ("alpha", 0.5j), TypeError, ["alpha"]),
    (validate.discount, ("gamma", 2), ValueError, ["gamma", "2", "[0, 1]"]),
    (validate.discount, ("gamma", -0.5), ValueError, ["gamma", "-0.5", "[0, 1]"]),
    (validate.discount, ("gamma", np.float64(1.01)), ValueError, ["gamma", "1.01"]),
    (validate.discount, ("gamma", np.array([0.9, 0.9])), TypeError, ["gamma"]),
    (validate.finite, ("x", NAN), ValueError, ["x", "nan", "finite"]),
    (validate.finite, ("x", -INF), ValueError, ["x", "-inf", "finite"]),
    (validate.positive, ("theta", 0), ValueError, ["theta", "0", "(0, inf)"]),
    (validate.positive, ("theta", -1e-9), ValueError, ["theta", "-1e-09"]),
    (validate.positive_int, ("episodes", 0), ValueError, ["episodes", "0", ">= 1"]),
    (validate.positive_int, ("episodes", -3), ValueError, ["episodes", "-3", ">= 1"]),
    (validate.positive_int, ("episodes", 1.5), TypeError, ["episodes", "1.5", "whole number"]),
    (validate.positive_int, ("episodes", 2.0), TypeError, ["episodes", "2.0"]),
    (validate.positive_int, ("episodes", True), TypeError, ["episodes", "True", "bool"]),
    (validate.positive_int, ("episodes", "10"), TypeError, ["episodes", "'10'"]),
    (validate.nonnegative_int, ("n", -1), ValueError, ["n", "-1", ">= 0"]),
    (validate.nonnegative_int, ("n", np.float32(1)), TypeError, ["n", "1.0"]),
    (validate.nonnegative_int, ("n", np.bool_(False)), TypeError, ["n", "False"]),
    (validate.seed, ("--seed", -1), ValueError, ["--seed", "-1", "4294967295"]),
    (validate.seed, ("--seed", 99999999999999999999), ValueError,
     ["--seed", "99999999999999999999", "2**32 - 1"]),
    (validate.seed, ("seed", 2**32), ValueError, ["seed", str(2**32)]),
    (validate.seed, ("seed", 0.5), TypeError, ["seed", "0.5"]),
    (validate.index, ("arm", -1, 3), ValueError, ["arm", "-1", "0 .. 2", "negative"]),
    (validate.index, ("arm", 3, 3), ValueError, ["arm", "3", "0 .. 2"]),
    (validate.index, ("arm", 1.0, 3), TypeError, ["arm", "1.0"]),
    (validate.index, ("arm", 0, 0), ValueError, ["arm", "no items"]),
    (validate.choice, ("MUJOCO_GL", "nonsense", ["egl", "osmesa", "glfw"]), ValueError,
     ["MUJOCO_GL", "'nonsense'", "'egl'", "'osmesa'", "'glfw'"]),
]


@pytest.mark.parametrize("check, args, kind, words", NUMBER_CASES,
                         ids=[f"{c.__name__}{a!r}" for c, a, _, _ in NUMBER_CASES])
def test_number_checks_refuse(check, args, kind, words):
    refused(lambda: check(*args), kind, *words)


def test_errors_are_both_library_and_usage_errors():
    """The library's callers catch ValueError/TypeError; the command line prints UsageError."""
    assert issubclass(InvalidValue, ValueError) and issubclass(InvalidValue, UsageError)
    assert issubclass(InvalidType, TypeError) and issubclass(InvalidType, UsageError)


@pytest.mark.parametrize("check, args, expected", [
    (validate.probability, ("p", 0), 0.0),
    (validate.probability, ("p", 1), 1.0),
    (validate.step_size, ("alpha", 1), 1.0),
    (validate.step_size, ("alpha", np.float32(0.5)), 0.5),
    (validate.step_size, ("alpha", np.array(0.25)), 0.25),
    (validate.discount, ("gamma", 0), 0.0),
    (validate.discount, ("gamma", 1), 1.0),
    (validate.positive_int, ("n", np.int64(3)), 3),
    (validate.positive_int, ("n", np.array(2)), 2),
    (validate.nonnegative_int, ("n", 0), 0),
    (validate.seed, ("seed", 0), 0),
    (validate.seed, ("seed", 2**32 - 1), 2**32 - 1),
    (validate.index, ("arm", np.int64(2), 3), 2),
    (validate.finite, ("x", -1e300), -1e300),
])
def test_number_checks_accept_and_convert(check, args, expected):
    value = check(*args)
    assert value == expected and type(value) is type(expected)


def test_every_accepted_seed_seeds_numpy_and_torch_and_the_first_refused_one_would_not():
    torch = pytest.importorskip("torch")
    for s in (0, validate.SEED_MAX):
        draws = []
        for _ in range(2):                     # the same seed, the same draws
            np.random.seed(validate.seed("seed", s))
            torch.manual_seed(s)
            draws.append((np.random.rand(), np.random.default_rng(s).random(),
                          float(torch.rand(1))))
        assert draws[0] == draws[1]
    with pytest.raises(ValueError):            # SEED_MAX is numpy's own bound
        np.random.seed(validate.SEED_MAX + 1)
    with pytest.raises(ValueError, match="seed"):
        validate.seed("seed", validate.SEED_MAX + 1)


# --- rlcourse.validate: output paths ------------------------------------------------------

def _is_root():
    return hasattr(os, "geteuid") and os.geteuid() == 0


def listing(folder):
    return sorted(p.relative_to(folder).as_posix() for p in Path(folder).rglob("*"))


@pytest.fixture
def place(tmp_path):
    (tmp_path / "afile").write_text("keep me")
    (tmp_path / "adir").mkdir()
    (tmp_path / "adir" / "inside.txt").write_text("keep me too")
    return tmp_path


PATH_CASES = [
    # (check, path relative to the place, words)
    (validate.output_folder, "afile", ["--out", "afile", "is a file, not a folder"]),
    (validate.output_folder, "afile/sub", ["--out", "afile/sub", "is a file"]),
    (validate.output_folder, "afile/sub/deeper", ["--out", "is a file"]),
    (validate.output_folder, "/proc/x", ["--out", "/proc/x", "system folder"]),
    (validate.output_folder, "/sys/x/y", ["--out", "/sys/x/y", "system folder"]),
    (validate.output_file, "adir", ["--out", "adir", "is a folder, not a file"]),
    (validate.output_file, "afile/x.json", ["--out", "afile/x.json", "is a file"]),
    (validate.output_file, "/proc/x.json", ["--out", "/proc/x.json", "system folder"]),
    (validate.output_file, "/dev/x.json", ["--out", "/dev/x.json", "system folder"]),
    (validate.output_file, "", ["--out", "empty"]),
]


@pytest.mark.parametrize("check, relative, words", PATH_CASES,
                         ids=[f"{c.__name__}({r!r})" for c, r, _ in PATH_CASES])
def test_path_checks_refuse_and_touch_nothing(place, monkeypatch, check, relative, words):
    monkeypatch.chdir(place)
    before = listing(place)
    refused(lambda: check("--out", relative), ValueError, *words)
    assert listing(place) == before, "a refused path check left a file behind or removed one"
    assert (place / "afile").read_text() == "keep me"


def test_output_file_refuses_an_existing_file_when_asked(place):
    refused(lambda: validate.output_file("--save", place / "afile", exist_ok=False),
            ValueError, "--save", "afile", "exists")
    assert validate.output_file("--save", place / "afile") == place / "afile"


def test_path_checks_refuse_non_paths():
    refused(lambda: validate.output_folder("--out", 3), TypeError, "--out", "path")
    refused(lambda: validate.output_file("--out", b"x.json"), TypeError, "--out", "path")


def test_path_checks_accept_and_create_nothing(place):
    before = listing(place)
    assert validate.output_folder("--out", place / "new" / "run") == place / "new" / "run"
    assert validate.output_folder("--out", place / "adir") == place / "adir"
    assert validate.output_file("--out", place / "new" / "r.json") == place / "new" / "r.json"
    assert validate.output_file("--out", place / "adir" / "r.json") == place / "adir" / "r.json"
    assert listing(place) == before, "an accepting path check created or removed something"


@pytest.mark.skipif(_is_root(), reason="root writes into a read-only folder anyway")
def test_path_checks_refuse_a_read_only_folder(place):
    folder = place / "adir"
    folder.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        refused(lambda: validate.output_folder("--out", folder / "run"), ValueError,
                "--out", "cannot write")
        refused(lambda: validate.output_file("--out", folder / "r.json"), ValueError,
                "--out", "cannot write")
    finally:
        folder.chmod(stat.S_IRWXU)


def test_path_checks_report_a_folder_that_refuses_writing(place, monkeypatch):
    """What a read-only mount answers (as root, permission bits alone do not stop writing)."""
    def refuse(*args, **kwargs):
        raise PermissionError(13, "Read-only file system")

    monkeypatch.setattr(validate.tempfile, "mkstemp", refuse)
    refused(lambda: validate.output_folder("--out", place / "adir" / "run"), ValueError,
            "--out", "cannot write in", "Read-only file system")
    refused(lambda: validate.output_file("--out", place / "r.json"), ValueError,
            "--out", "cannot write in", "Read-only file system")


# --- environments, MDPs and dynamic programming ------------------------------------------

def _car_rental():
    from rlcourse.envs.car_rental import JacksCarRentalEnv

    env = JacksCarRentalEnv()
    env.reset(seed=0)
    return env


def _soccer(**kwargs):
    from rlcourse.envs.soccer import GridSoccerEnv

    env = GridSoccerEnv(**kwargs)
    env.reset(seed=0)
    return env


def _four_by_four():
    from rlcourse.envs.gridworld import sutton_barto_4x4
    from rlcourse.mdp import from_gymnasium

    return from_gymnasium(sutton_barto_4x4())


def _dp(name, *args, **kwargs):
    from rlcourse import dp

    return lambda: getattr(dp, name)(_four_by_four(), *args, **kwargs)


LIBRARY_CASES = [
    # (id, call, exception, words in the message)
    ("car rental step(1.5)", lambda: _car_rental().step(1.5), TypeError,
     ["action", "1.5", "-5 .. 5", "net move"]),
    ("car rental step(True)", lambda: _car_rental().step(True), TypeError, ["action", "True"]),
    ("car rental step(6)", lambda: _car_rental().step(6), ValueError, ["action", "6", "-5 .. 5"]),
    ("car rental step('1')", lambda: _car_rental().step("1"), TypeError, ["action", "'1'"]),
    ("soccer step((1.5, 0))", lambda: _soccer().step((1.5, 0)), TypeError,
     ["team A's action", "1.5", "0 .. 5", "KICK"]),
    ("soccer step((0, 6))", lambda: _soccer().step((0, 6)), ValueError,
     ["team B's action", "6", "0 .. 5"]),
    ("soccer step((True, 0))", lambda: _soccer().step((True, 0)), TypeError,
     ["team A's action", "True"]),
    ("soccer step([0, -1])", lambda: _soccer().step(np.array([0, -1])), ValueError,
     ["team B's action", "-1"]),
    ("soccer vs random step(2.0)", lambda: _soccer(opponent="random").step(2.0), TypeError,
     ["action", "2.0", "0 .. 5"]),
    ("soccer opponent answers 7", lambda: _soccer(opponent=lambda obs: 7).step(0), ValueError,
     ["opponent's action", "7", "0 .. 5"]),
    ("finite horizon 10**9", _dp("finite_horizon_value_iteration", 10**9), ValueError,
     ["horizon", "1000000000", "FINITE_HORIZON_BYTES", "value_iteration"]),
    ("finite horizon 2.5", _dp("finite_horizon_value_iteration", 2.5), TypeError,
     ["horizon", "2.5"]),
    ("finite horizon -1", _dp("finite_horizon_value_iteration", -1), ValueError,
     ["horizon", "-1"]),
    ("finite horizon gamma 2", _dp("finite_horizon_value_iteration", 3, gamma=2), ValueError,
     ["gamma", "2", "[0, 1]"]),
    ("value iteration gamma 1.5", _dp("value_iteration", 1.5), ValueError,
     ["gamma", "1.5", "[0, 1]"]),
    ("value iteration gamma '0.9'", _dp("value_iteration", "0.9"), TypeError,
     ["gamma", "'0.9'"]),
    ("value iteration theta nan", _dp("value_iteration", 0.9, theta=NAN), ValueError,
     ["theta", "nan"]),
    ("value iteration theta inf", _dp("value_iteration", 0.9, theta=INF), ValueError,
     ["theta", "inf"]),
    ("value iteration theta 0", _dp("value_iteration", 0.9, theta=0), ValueError,
     ["theta", "0"]),
    ("value iteration sweeps 1.5", _dp("value_iteration", 0.9, sweeps=1.5), TypeError,
     ["sweeps", "1.5"]),
    ("value iteration max_iterations 0", _dp("value_iteration", 0.9, max_iterations=0),
     ValueError, ["max_iterations", "0"]),
    ("value iteration V0 nan", _dp("value_iteration", 0.9, V0=np.full(16, NAN)), ValueError,
     ["V0", "nan"]),
    ("policy evaluation theta -1",
     _dp("iterative_policy_evaluation", np.zeros(16, int), 0.9, theta=-1), ValueError,
     ["theta", "-1"]),
    ("policy iteration from a float policy",
     _dp("policy_iteration", 0.9, policy=np.full(16, 0.5)), ValueError, ["non-integer", "0.5"]),
    ("policy iteration theta nan",
     _dp("policy_iteration", 0.9, evaluation="iterative", theta=NAN), ValueError,
     ["theta", "nan"]),
    ("q_from_v gamma -1", _dp("q_from_v", np.zeros(16), -1), ValueError, ["gamma", "-1"]),
]


def _gridworld():
    from rlcourse.envs.gridworld import sutton_barto_4x4

    env = sutton_barto_4x4()
    env.reset(seed=0)
    return env


def _point_goal():
    from rlcourse.envs.point_goal import PointGoalEnv

    env = PointGoalEnv()
    env.reset(seed=0)
    return env


LIBRARY_CASES += [
    ("gridworld step(True)", lambda: _gridworld().step(True), ValueError, ["action", "True"]),
    ("gridworld step(1.5)", lambda: _gridworld().step(1.5), ValueError, ["action", "1.5"]),
    ("gridworld step(-1)", lambda: _gridworld().step(-1), ValueError, ["action", "-1"]),
    ("point goal step(['0.5', '0.5'])", lambda: _point_goal().step(["0.5", "0.5"]), ValueError,
     ["action", "'0.5'", "two finite numbers"]),
    ("point goal step([nan, 0])", lambda: _point_goal().step([NAN, 0]), ValueError,
     ["action", "nan", "two finite numbers"]),
    ("point goal step([1, 2, 3])", lambda: _point_goal().step([1, 2, 3]), ValueError,
     ["action", "[1, 2, 3]", "two"]),
]


def _rental(name, *args, **kwargs):
    def call():
        from rlcourse.envs import car_rental

        return getattr(car_rental, name)(*args, **kwargs)
    return call


_STAY = np.full(441, 5)  # the action index of "move no car" in every state

LIBRARY_CASES += [
    ("car rental Problem(max_move=30)", _rental("Problem", max_move=30), ValueError,
     ["max_move", "30", "0 .. 20"]),
    ("car rental Problem(max_cars=2.5)", _rental("Problem", max_cars=2.5), TypeError,
     ["max_cars", "2.5"]),
    ("car rental Problem(request_rates=(3, nan))", _rental("Problem", request_rates=(3, NAN)),
     ValueError, ["request_rates", "nan"]),
    ("car rental Problem(return_rates=3)", _rental("Problem", return_rates=3), ValueError,
     ["return_rates", "two Poisson rates"]),
    ("poisson_pmf(nan)", _rental("poisson_pmf", NAN, 5), ValueError, ["rate", "nan"]),
    ("poisson_pmf(3, 0)", _rental("poisson_pmf", 3, 0), ValueError, ["n", "0"]),
    ("monte_carlo_return episodes=0",
     _rental("monte_carlo_return", _STAY, (5, 5), episodes=0), ValueError, ["episodes", "0"]),
    ("monte_carlo_return gamma=2",
     _rental("monte_carlo_return", _STAY, (5, 5), gamma=2), ValueError, ["gamma", "2"]),
    ("monte_carlo_return seed=-1",
     _rental("monte_carlo_return", _STAY, (5, 5), seed=-1), ValueError, ["seed", "-1"]),
    ("monte_carlo_return days=1.5",
     _rental("monte_carlo_return", _STAY, (5, 5), days=1.5), TypeError, ["days", "1.5"]),
]


def _video(name, *args, **kwargs):
    def call():
        from rlcourse import video

        return getattr(video, name)(*args, **kwargs)
    return call


_FRAMES = [np.zeros((8, 8, 3), np.uint8)]

LIBRARY_CASES += [
    ("gif_bytes fps=0", _video("gif_bytes", _FRAMES, fps=0), ValueError, ["fps", "0"]),
    ("gif_bytes width=0", _video("gif_bytes", _FRAMES, width=0), ValueError, ["width", "0"]),
]


def _grid(**settings):
    def call():
        from rlcourse.envs.gridworld import GridWorldEnv

        return GridWorldEnv(**settings)
    return call


LIBRARY_CASES += [
    ("gridworld shape (4.5, 4)", _grid(shape=(4.5, 4)), TypeError, ["shape", "4.5"]),
    ("gridworld step_reward nan", _grid(step_reward=NAN), ValueError, ["step_reward", "nan"]),
    ("gridworld slip 1.5", _grid(slip=1.5), ValueError, ["slip", "1.5", "[0, 1]"]),
    ("gridworld terminal (0, 1.5)", _grid(terminals={(0, 1.5): 0.0}), TypeError,
     ["terminal", "1.5"]),
    ("gridworld terminal reward inf", _grid(terminals={(0, 0): INF}), ValueError,
     ["terminal", "inf"]),
]


def _from_gymnasium(next_state):
    from rlcourse.mdp import from_gymnasium

    return lambda: from_gymnasium({0: {0: [(1.0, next_state, 0.0, False)]},
                                   1: {0: [(1.0, 1, 0.0, True)]}})


LIBRARY_CASES += [
    ("from_gymnasium next state -1", _from_gymnasium(-1), ValueError,
     ["P[0][0]", "next state -1", "0..1"]),
    ("from_gymnasium next state 2", _from_gymnasium(2), ValueError, ["next state 2", "0..1"]),
    ("from_gymnasium next state 1.0", _from_gymnasium(1.0), ValueError,
     ["next state 1.0", "0..1"]),
]



# --- tabular learners and one-step updates, bandits, deep agents --------------------------

class _CountingEnv:
    """FrozenLake that counts its resets and steps: a refused call must take none."""

    def __init__(self):
        import gymnasium as gym

        self.env = gym.make("FrozenLake-v1")
        self.observation_space, self.action_space = self.env.observation_space, \
            self.env.action_space
        self.calls = 0

    def reset(self, **kwargs):
        self.calls += 1
        return self.env.reset(**kwargs)

    def step(self, action):
        self.calls += 1
        return self.env.step(action)


def _tabular(name, *args, **kwargs):
    def call():
        from rlcourse import tabular

        return getattr(tabular, name)(*args, **kwargs)
    return call


def _learner(name, *args, **kwargs):
    def call():
        from rlcourse import tabular

        return getattr(tabular, name)(_CountingEnv(), *args, **kwargs)
    return call


_Q, _V = np.zeros((16, 4)), np.zeros(16)
_EPISODES = []  # prediction checks its arguments before looking at the episodes

LIBRARY_CASES += [
    ("q_learning alpha -1", _learner("q_learning", 20, alpha=-1), ValueError,
     ["alpha", "-1", "(0, 1]"]),
    ("q_learning alpha 1.5", _learner("q_learning", 20, alpha=1.5), ValueError,
     ["alpha", "1.5", "(0, 1]"]),
    ("q_learning alpha nan", _learner("q_learning", 20, alpha=NAN), ValueError,
     ["alpha", "nan", "(0, 1]"]),
    ("q_learning alpha '0.1'", _learner("q_learning", 20, alpha="0.1"), TypeError,
     ["alpha", "'0.1'"]),
    ("q_learning gamma 2", _learner("q_learning", 20, gamma=2), ValueError,
     ["gamma", "2", "[0, 1]"]),
    ("q_learning epsilon 1.5", _learner("q_learning", 20, epsilon=1.5), ValueError,
     ["epsilon", "1.5", "[0, 1]"]),
    ("q_learning n_episodes 0", _learner("q_learning", 0), ValueError,
     ["n_episodes", "0", ">= 1"]),
    ("q_learning n_episodes 2.5", _learner("q_learning", 2.5), TypeError,
     ["n_episodes", "2.5"]),
    ("q_learning seed -1", _learner("q_learning", 20, seed=-1), ValueError, ["seed", "-1"]),
    ("q_learning max_steps 0", _learner("q_learning", 20, max_steps=0), ValueError,
     ["max_steps", "0"]),
    ("sarsa alpha 0", _learner("sarsa", 20, alpha=0), ValueError, ["alpha", "0", "(0, 1]"]),
    ("sarsa gamma -0.1", _learner("sarsa", 20, gamma=-0.1), ValueError, ["gamma", "-0.1"]),
    ("sarsa epsilon nan", _learner("sarsa", 20, epsilon=NAN), ValueError, ["epsilon", "nan"]),
    ("expected_sarsa alpha inf", _learner("expected_sarsa", 20, alpha=INF), ValueError,
     ["alpha", "inf"]),
    ("expected_sarsa epsilon -1", _learner("expected_sarsa", 20, epsilon=-1), ValueError,
     ["epsilon", "-1"]),
    ("mc_control gamma 1.5", _learner("mc_control", 20, gamma=1.5), ValueError,
     ["gamma", "1.5"]),
    ("mc_control n_episodes -3", _learner("mc_control", -3), ValueError,
     ["n_episodes", "-3"]),
    ("mc_control epsilon 2", _learner("mc_control", 20, epsilon=2), ValueError,
     ["epsilon", "2"]),
    ("td0_prediction alpha -1", _tabular("td0_prediction", _EPISODES, 16, alpha=-1),
     ValueError, ["alpha", "-1", "(0, 1]"]),
    ("td0_prediction gamma 2", _tabular("td0_prediction", _EPISODES, 16, 0.1, gamma=2),
     ValueError, ["gamma", "2"]),
    ("td0_prediction n_states 0", _tabular("td0_prediction", _EPISODES, 0, 0.1), ValueError,
     ["n_states", "0"]),
    ("mc_prediction alpha nan", _tabular("mc_prediction", _EPISODES, 16, alpha=NAN),
     ValueError, ["alpha", "nan"]),
    ("mc_prediction gamma 2", _tabular("mc_prediction", _EPISODES, 16, gamma=2), ValueError,
     ["gamma", "2"]),
    ("batch_td0_prediction alpha 1.5",
     _tabular("batch_td0_prediction", _EPISODES, 16, alpha=1.5), ValueError, ["alpha", "1.5"]),
    ("batch_mc_prediction theta 0", _tabular("batch_mc_prediction", _EPISODES, 16, theta=0),
     ValueError, ["theta", "0"]),
    ("certainty_equivalence gamma nan",
     _tabular("certainty_equivalence", _EPISODES, 16, gamma=NAN), ValueError, ["gamma", "nan"]),
    ("q_learning_update gamma 2",
     _tabular("q_learning_update", _Q, 0, 0, 1.0, 1, False, 0.1, 2), ValueError,
     ["gamma", "2", "[0, 1]"]),
    ("q_learning_update alpha nan",
     _tabular("q_learning_update", _Q, 0, 0, 1.0, 1, False, NAN, 0.9), ValueError,
     ["alpha", "nan", "(0, 1]"]),
    ("q_learning_update action -1",
     _tabular("q_learning_update", _Q, 0, -1, 1.0, 1, False, 0.1, 0.9), ValueError,
     ["action", "-1", "0 .. 3", "negative"]),
    ("q_learning_update action 4",
     _tabular("q_learning_update", _Q, 0, 4, 1.0, 1, False, 0.1, 0.9), ValueError,
     ["action", "4", "0 .. 3"]),
    ("q_learning_update state -1",
     _tabular("q_learning_update", _Q, -1, 0, 1.0, 1, False, 0.1, 0.9), ValueError,
     ["state", "-1", "0 .. 15"]),
    ("q_learning_update next_state 16",
     _tabular("q_learning_update", _Q, 0, 0, 1.0, 16, False, 0.1, 0.9), ValueError,
     ["next_state", "16", "0 .. 15"]),
    ("q_learning_update state 1.0",
     _tabular("q_learning_update", _Q, 1.0, 0, 1.0, 2, False, 0.1, 0.9), TypeError,
     ["state", "1.0"]),
    ("sarsa_update next_action -1",
     _tabular("sarsa_update", _Q, 0, 0, 1.0, 1, -1, False, 0.1, 0.9), ValueError,
     ["next_action", "-1"]),
    ("sarsa_update alpha 0", _tabular("sarsa_update", _Q, 0, 0, 1.0, 1, 0, False, 0, 0.9),
     ValueError, ["alpha", "0"]),
    ("expected_sarsa_update epsilon 1.5",
     _tabular("expected_sarsa_update", _Q, 0, 0, 1.0, 1, False, 0.1, 0.9, 1.5), ValueError,
     ["epsilon", "1.5"]),
    ("expected_sarsa_update gamma -1",
     _tabular("expected_sarsa_update", _Q, 0, 0, 1.0, 1, False, 0.1, -1, 0.1), ValueError,
     ["gamma", "-1"]),
    ("td0_update state -1", _tabular("td0_update", _V, -1, 0.0, 1, False, 0.1, 0.9),
     ValueError, ["state", "-1", "0 .. 15"]),
    ("td0_update alpha 2", _tabular("td0_update", _V, 0, 0.0, 1, False, 2, 0.9), ValueError,
     ["alpha", "2", "(0, 1]"]),
]


def _sheet(make):
    def call():
        from rlcourse.bandits import single_run

        return make(single_run)
    return call


def _agents(make):
    def call():
        from rlcourse.bandits import agents

        return make(agents)
    return call


LIBRARY_CASES += [
    ("bandit pull(-1)", _sheet(lambda m: m.MultiArmedBandit(5, seed=0).pull(-1)), ValueError,
     ["arm", "-1", "0 .. 4", "negative"]),
    ("bandit pull(5)", _sheet(lambda m: m.MultiArmedBandit(5, seed=0).pull(5)), ValueError,
     ["arm", "5", "0 .. 4"]),
    ("bandit pull(1.5)", _sheet(lambda m: m.MultiArmedBandit(5, seed=0).pull(1.5)), TypeError,
     ["arm", "1.5", "0 .. 4"]),
    ("epsilon-greedy agent update(arm=-1)",
     _sheet(lambda m: m.EpsilonGreedyAgent(3, 0.1, seed=0).update(-1, 1)), ValueError,
     ["arm", "-1", "0 .. 2"]),
    ("UCB1 agent update(arm=3)", _sheet(lambda m: m.UCB1Agent(3, seed=0).update(3, 1)),
     ValueError, ["arm", "3", "0 .. 2"]),
    ("Thompson agent update(arm=-1)",
     _sheet(lambda m: m.ThompsonSamplingAgent(3, seed=0).update(-1, 1)), ValueError,
     ["arm", "-1", "0 .. 2"]),
    ("agent update(reward=nan)",
     _sheet(lambda m: m.EpsilonGreedyAgent(3, 0.1, seed=0).update(0, NAN)), ValueError,
     ["reward", "nan"]),
    ("play 3-armed agent on a 5-armed bandit",
     _sheet(lambda m: m.play(m.EpsilonGreedyAgent(3, 0.1, seed=0),
                             m.MultiArmedBandit(5, seed=0), 10)), ValueError,
     ["3 arms", "5", "k=5"]),
    ("EpsilonGreedy alpha nan", _agents(lambda m: m.EpsilonGreedy(alpha=NAN)), ValueError,
     ["alpha", "nan", "(0, 1]"]),
    ("UCB c nan", _agents(lambda m: m.UCB(c=NAN)), ValueError, ["c", "nan"]),
    ("GradientBandit alpha inf", _agents(lambda m: m.GradientBandit(alpha=INF)), ValueError,
     ["alpha", "inf"]),
    ("GaussianThompson reward_std nan", _agents(lambda m: m.GaussianThompson(reward_std=NAN)),
     ValueError, ["reward_std", "nan"]),
]


def _deep(module, cls, env, **kwargs):
    def call():
        import importlib

        pytest.importorskip("torch")
        agent = getattr(importlib.import_module(f"rlcourse.deep.{module}"), cls)
        return agent(_CountingEnv() if env is None else env, **kwargs)
    return call


LIBRARY_CASES += [
    ("DQN gamma 2", _deep("dqn", "DQN", None, gamma=2), ValueError, ["gamma", "2", "[0, 1]"]),
    ("DQN learning_rate 0", _deep("dqn", "DQN", None, learning_rate=0), ValueError,
     ["learning_rate", "0"]),
    ("DQN learning_rate nan", _deep("dqn", "DQN", None, learning_rate=NAN), ValueError,
     ["learning_rate", "nan"]),
    ("DQN batch_size 2.5", _deep("dqn", "DQN", None, batch_size=2.5), TypeError,
     ["batch_size", "2.5"]),
    ("DQN exploration_final_eps 1.5", _deep("dqn", "DQN", None, exploration_final_eps=1.5),
     ValueError, ["exploration_final_eps", "1.5"]),
    ("DQN seed -1", _deep("dqn", "DQN", None, seed=-1), ValueError, ["seed", "-1"]),
    ("A2C gamma -1", _deep("actor_critic", "A2C", "CartPole-v1", gamma=-1), ValueError,
     ["gamma", "-1", "[0, 1]"]),
    ("A2C learning_rate -1e-3", _deep("actor_critic", "A2C", "CartPole-v1",
                                      learning_rate=-1e-3), ValueError, ["learning_rate"]),
    ("A2C learning_rate nan", _deep("actor_critic", "A2C", "CartPole-v1", learning_rate=NAN),
     ValueError, ["learning_rate", "nan"]),
    ("A2C n_steps 0", _deep("actor_critic", "A2C", "CartPole-v1", n_steps=0), ValueError,
     ["n_steps", "0"]),
    ("A2C n_envs 0", _deep("actor_critic", "A2C", "CartPole-v1", n_envs=0), ValueError,
     ["n_envs", "0"]),
    ("OneStepActorCritic gamma 2", _deep("actor_critic", "OneStepActorCritic", None, gamma=2),
     ValueError, ["gamma", "2"]),
    ("OneStepActorCritic actor_lr 0",
     _deep("actor_critic", "OneStepActorCritic", None, actor_lr=0), ValueError,
     ["actor_lr", "0"]),
    ("OneStepActorCritic critic_lr nan",
     _deep("actor_critic", "OneStepActorCritic", None, critic_lr=NAN), ValueError,
     ["critic_lr", "nan"]),
    ("REINFORCE gamma 2", _deep("reinforce", "REINFORCE", "CartPole-v1", gamma=2), ValueError,
     ["gamma", "2", "[0, 1]"]),
    ("REINFORCE learning_rate nan", _deep("reinforce", "REINFORCE", "CartPole-v1",
                                          learning_rate=NAN), ValueError, ["learning_rate", "nan"]),
    ("REINFORCE ent_coef -0.1", _deep("reinforce", "REINFORCE", "CartPole-v1", ent_coef=-0.1),
     ValueError, ["ent_coef", "-0.1"]),
    ("REINFORCE baseline_lr 0", _deep("reinforce", "REINFORCE", "CartPole-v1", baseline_lr=0),
     ValueError, ["baseline_lr", "0"]),
    ("REINFORCE batch_episodes 1.5",
     _deep("reinforce", "REINFORCE", "CartPole-v1", batch_episodes=1.5), TypeError,
     ["batch_episodes", "1.5"]),
]

@pytest.mark.parametrize("call, kind, words", [case[1:] for case in LIBRARY_CASES],
                         ids=[case[0] for case in LIBRARY_CASES])
def test_library_refuses(call, kind, words):
    refused(call, kind, *words)


def test_refused_learners_take_no_step_and_updates_change_no_table():
    """Checked before any work: the environment is never reset or stepped, Q keeps its
    values, a refused pull draws no random number."""
    from rlcourse import tabular
    from rlcourse.bandits.single_run import MultiArmedBandit

    env = _CountingEnv()
    for kwargs in (dict(alpha=-1), dict(gamma=2), dict(epsilon=NAN)):
        with pytest.raises(ValueError):
            tabular.q_learning(env, 20, **kwargs)
    assert env.calls == 0
    Q = np.arange(64, dtype=float).reshape(16, 4)
    for args in ((0, -1, 1.0, 1, False, 0.1, 0.9), (0, 0, 1.0, 1, False, 0.1, 2)):
        with pytest.raises(ValueError):
            tabular.q_learning_update(Q, *args)
    assert np.array_equal(Q, np.arange(64, dtype=float).reshape(16, 4))
    bandit, fresh = MultiArmedBandit(5, seed=0), MultiArmedBandit(5, seed=0)
    with pytest.raises(ValueError):
        bandit.pull(-1)
    assert [bandit.pull(a) for a in range(5)] == [fresh.pull(a) for a in range(5)]


def test_valid_updates_accept_numpy_and_python_numbers_alike():
    from rlcourse import tabular

    results = []
    for cast in (int, np.int64, np.int32):
        Q = np.zeros((16, 4))
        results.append(tabular.q_learning_update(Q, cast(0), cast(1), 1.0, cast(2), False,
                                                 np.float64(0.5), 1))
        results.append(Q.copy())
    assert results[0::2] == [1.0] * 3
    assert all(np.array_equal(results[1], table) for table in results[1::2])


def test_refused_steps_change_nothing():
    """A refused action leaves the environment as it was (no car moved, no player moved)."""
    env = _car_rental()
    cars = env.cars.copy()
    with pytest.raises(TypeError):
        env.step(1.5)
    assert np.array_equal(env.cars, cars)
    env = _soccer()
    positions, ball, steps = env.positions.copy(), env.ball.copy(), env.steps
    with pytest.raises(TypeError):
        env.step((1.5, 0))
    assert np.array_equal(env.positions, positions) and np.array_equal(env.ball, ball)
    assert env.steps == steps


# --- commands: rlcourse exercises build / check ------------------------------------------

import subprocess  # noqa: E402
import sys  # noqa: E402

import nbformat  # noqa: E402
from nbformat.v4 import new_code_cell, new_notebook  # noqa: E402

SOLVED = "def f():\n    ### BEGIN SOLUTION\n    return 1\n    ### END SOLUTION"


class Result:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def rlcourse(*args, cwd, capsys=None, monkeypatch=None):
    """`rlcourse ARGS` in `cwd`: in this process (`rlcourse_machinery.cli.main`, fast) when given
    pytest's capsys and monkeypatch, else as a real command."""
    args = [str(arg) for arg in args]
    if capsys is None:
        done = subprocess.run([sys.executable, "-m", "rlcourse_machinery.cli", *args], cwd=cwd,
                              capture_output=True, text=True, timeout=300,
                              env={k: v for k, v in os.environ.items() if k != "CI"})
        return Result(done.returncode, done.stdout, done.stderr)
    from rlcourse_machinery.cli import main

    monkeypatch.chdir(cwd)
    capsys.readouterr()
    try:
        status = main(args)
    except SystemExit as stop:  # argparse's own usage errors
        status = stop.code
    captured = capsys.readouterr()
    return Result(status, captured.out, captured.err)


def _course(root: Path):
    """A folder with a good solution, and one folder per kind of broken solution."""
    def solutions(name, notebook_name="07_demo.ipynb", source=SOLVED, raw=None):
        folder = root / name
        folder.mkdir()
        path = folder / os.fsdecode(notebook_name) if isinstance(notebook_name, bytes) \
            else folder / notebook_name
        if raw is not None:
            path.write_bytes(raw)
        else:
            nbformat.write(new_notebook(cells=[new_code_cell(source)]), path)
        return folder

    solutions("solutions")
    solutions("bad-json", raw=b'{"cells": [ this is not JSON')
    solutions("unclosed", source="### BEGIN SOLUTION\nx = 1")
    solutions("no-marker", source="x = 1")
    solutions("bad-name", notebook_name=b"07_d\xffmo.ipynb")
    solutions("not-utf8", raw=b'{"cells": [], "metadata": {"x": "\xff"}, "nbformat": 4}')
    (root / "empty").mkdir()
    (root / "README.md").write_text("# not a folder\n")
    (root / "exercises").mkdir()
    return root


COMMAND_CASES = [
    # (id, arguments, exit status, words on the one error line)
    ("build --solutions /nonexistent",
     ["build", "--solutions", "/nonexistent", "--out", "exercises"], 2,
     ["--solutions", "/nonexistent", "does not exist"]),
    ("build --solutions a folder without notebooks",
     ["build", "--solutions", "empty", "--out", "exercises"], 2,
     ["--solutions", "empty", "no solution notebook"]),
    ("build --solutions a file", ["build", "--solutions", "README.md", "--out", "exercises"], 2,
     ["--solutions", "README.md", "is a file"]),
    ("build --out README.md", ["build", "--solutions", "solutions", "--out", "README.md"], 2,
     ["--out", "README.md", "is a file, not a folder"]),
    ("build --out README.md/sub",
     ["build", "--solutions", "solutions", "--out", "README.md/sub"], 2,
     ["--out", "README.md/sub", "is a file"]),
    ("build --out /proc/x", ["build", "--solutions", "solutions", "--out", "/proc/x"], 2,
     ["--out", "/proc/x", "system folder"]),
    ("build --out the solutions folder",
     ["build", "--solutions", "solutions", "--out", "solutions"], 2,
     ["--out", "solutions", "is the solutions folder"]),
    ("build invalid JSON", ["build", "--solutions", "bad-json", "--out", "exercises"], 2,
     ["bad-json/07_demo.ipynb", "JSON"]),
    ("build unclosed marker", ["build", "--solutions", "unclosed", "--out", "exercises"], 2,
     ["unclosed/07_demo.ipynb", "never closed"]),
    ("build no marker", ["build", "--solutions", "no-marker", "--out", "exercises"], 2,
     ["no-marker/07_demo.ipynb", "nothing to ask"]),
    ("build non-UTF-8 name", ["build", "--solutions", "bad-name", "--out", "exercises"], 2,
     ["bad-name/07_d\\xffmo.ipynb", "NN_name"]),
    ("build non-UTF-8 content", ["build", "--solutions", "not-utf8", "--out", "exercises"], 2,
     ["not-utf8/07_demo.ipynb", "not UTF-8"]),
    ("check --out /nonexistent", ["check", "--solutions", "solutions", "--out", "/nonexistent"],
     2, ["--out", "/nonexistent", "does not exist"]),
    ("check --out README.md", ["check", "--solutions", "solutions", "--out", "README.md"], 2,
     ["--out", "README.md", "is a file"]),
    ("check --solutions /nonexistent",
     ["check", "--solutions", "/nonexistent", "--out", "exercises"], 2,
     ["--solutions", "/nonexistent", "does not exist"]),
]


@pytest.fixture(scope="module")
def course(tmp_path_factory):
    return _course(tmp_path_factory.mktemp("course"))


@pytest.mark.parametrize("args, status, words", [case[1:] for case in COMMAND_CASES],
                         ids=[case[0] for case in COMMAND_CASES])
def test_exercises_command_refuses(course, capsys, monkeypatch, args, status, words):
    before = {p: p.read_bytes() for p in course.rglob("*") if p.is_file()}
    result = rlcourse("exercises", *args, cwd=course, capsys=capsys, monkeypatch=monkeypatch)
    assert result.returncode == status, result.stdout + result.stderr
    assert "Traceback" not in result.stderr, result.stderr
    [line] = result.stderr.strip().splitlines()
    assert line.startswith("rlcourse exercises: error: "), line
    for word in words:
        assert word in line, f"{word!r} missing from {line!r}"
    after = {p: p.read_bytes() for p in course.rglob("*") if p.is_file()}
    assert after == before, "a refused command wrote, removed or left a file"


@pytest.mark.parametrize("folder, words", [
    ("bad-json", ["bad-json/07_demo.ipynb", "JSON"]),
    ("unclosed", ["unclosed/07_demo.ipynb", "never closed"]),
    ("bad-name", ["bad-name/07_d\\xffmo.ipynb", "NN_name"]),
])
def test_exercises_check_names_the_broken_solution(course, capsys, monkeypatch, folder, words):
    """check reports a broken solution as a problem line (exit 1), not a traceback."""
    result = rlcourse("exercises", "check", "--solutions", folder, "--out", "exercises",
                      cwd=course, capsys=capsys, monkeypatch=monkeypatch)
    assert result.returncode == 1, result.stdout + result.stderr
    assert "Traceback" not in result.stderr
    first = result.stderr.splitlines()[0]
    assert all(word in first for word in words), first


def test_exercises_build_then_check_leave_no_temporary_file(course, tmp_path, capsys,
                                                           monkeypatch):
    out = tmp_path / "exercises"
    for action in ("build", "check"):
        result = rlcourse("exercises", action, "--solutions", course / "solutions", "--out",
                          out, cwd=course, capsys=capsys, monkeypatch=monkeypatch)
        assert result.returncode == 0, result.stderr
    assert listing(tmp_path) == ["exercises", "exercises/07_demo_exercise.ipynb"]


def test_the_real_command_exits_2_with_one_line(course):
    result = rlcourse("exercises", "build", "--solutions", "unclosed", "--out", "exercises",
                      cwd=course)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert result.stderr.count("\n") == 1 and "never closed" in result.stderr


# --- loading a checkpoint or policy file runs no code from it -----------------------------

class _Payload:
    """Unpickling this object writes `marker`: what a crafted checkpoint could do instead."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('code from the file ran')",))


def _crafted(path: Path, marker: Path):
    """A file that looks like every kind of rlcourse checkpoint (all the keys the loaders
    require) and runs code when it is unpickled."""
    torch = pytest.importorskip("torch")
    evil = _Payload(marker)
    state = {key: evil for key in ("kind", "algo", "config", "agent", "steps", "history",
                                   "q_net", "q_target", "optimizer", "optimizers", "policy",
                                   "hyperparameters", "observation_space", "action_space")}
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(state, path)
    return path


def _nets(path):
    from rlcourse.deep.nets import load_checkpoint

    return load_checkpoint(path)


def _agent(module, name):
    def load(path):
        import importlib

        return getattr(importlib.import_module(module), name).load(path)
    return load


def _fetchslide(name):
    def load(path):
        import rlcourse.fetchslide

        return getattr(rlcourse.fetchslide, name)(path)
    return load


def _top_level_load_policy(path):
    import rlcourse

    return rlcourse.load_policy(path)


def _fetchslide_run(path):
    from rlcourse_machinery.train._fetchslide.runfolder import load_run

    return load_run(path.parent, "her")


def _cartpole_policy(path):
    from rlcourse_machinery.train.cartpole import load_policy

    return load_policy("dqn", path)


def _moving_obstacles_policy(path):
    from rlcourse_machinery.train.moving_obstacles import load_policy

    return load_policy(path)


LOADERS = [
    # (id, loader, file name, marks)
    ("fetchslide.load_file", _fetchslide("load_file"), "policy.pt", ()),
    ("fetchslide.load_policy", _fetchslide("load_policy"), "policy.pt", ()),
    ("rlcourse.load_policy", _top_level_load_policy, "policy.pt", ()),
    ("train fetchslide load_run", _fetchslide_run, "checkpoint.pt", ()),
    ("HERAgent.load", _agent("rlcourse.deep.ddpg", "HERAgent"), "her.pt", ()),
    ("deep.nets.load_checkpoint", _nets, "checkpoint.pt", ()),
    ("DQN.load", _agent("rlcourse.deep.dqn", "DQN"), "dqn.pt", ()),
    ("A2C.load", _agent("rlcourse.deep.actor_critic", "A2C"), "a2c.pt", ()),
    ("OneStepActorCritic.load", _agent("rlcourse.deep.actor_critic", "OneStepActorCritic"),
     "osac.pt", ()),
    ("REINFORCE.load", _agent("rlcourse.deep.reinforce", "REINFORCE"), "reinforce.pt",
     ()),
    ("train cartpole load_policy", _cartpole_policy, "dqn.pt", ()),
    ("train moving-obstacles load_policy", _moving_obstacles_policy, "a2c.pt", ()),
]


@pytest.mark.parametrize("load, name", [pytest.param(load, name, marks=marks, id=case)
                                        for case, load, name, marks in LOADERS])
def test_a_crafted_pickle_is_refused_and_runs_nothing(tmp_path, load, name):
    marker = tmp_path / "marker.txt"
    path = _crafted(tmp_path / "run" / name, marker)
    try:
        load(path)
    except Exception as error:  # noqa: BLE001  (first: did the code run? then: which error)
        caught = error
    else:
        caught = None
    assert not marker.exists(), "loading the file ran the code it holds"
    assert isinstance(caught, UsageError), f"not refused with a UsageError: {caught!r}"
    message = str(caught)
    assert str(path) in message and "refused" in message, message


def test_the_payload_really_runs_when_unpickled(tmp_path):
    """The test above can fail: an unrestricted load runs the file's code."""
    torch = pytest.importorskip("torch")
    marker = tmp_path / "marker.txt"
    path = _crafted(tmp_path / "x.pt", marker)
    torch.load(path, weights_only=False)
    assert marker.read_text() == "code from the file ran"


def test_path_checks_keep_out_of_protected_folders(place):
    shipped = {place / "adir": "the course's shipped files"}
    refused(lambda: validate.output_folder("--out", place / "adir" / "run", not_inside=shipped),
            ValueError, "--out", "lies inside", "shipped files")
    refused(lambda: validate.output_file("--save", place / "adir" / "x.json",
                                         not_inside=shipped),
            ValueError, "--save", "lies inside", "shipped files")
    refused(lambda: validate.output_folder("--out", place / "adir", not_inside=shipped),
            ValueError, "--out", "lies inside")
    assert validate.output_folder("--out", place / "other", not_inside=shipped) == place / "other"
