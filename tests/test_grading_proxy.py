"""The proxy between a check (grader's process) and the student's code (sandboxed process).

Each test runs cells in a real student process (sandboxed when bubblewrap works here) and
calls the student's functions from this process, as a check does: arguments go as data,
environments and fixtures are built in the student process, results come back as data or
as references to objects that stay there.
"""

import gymnasium as gym
import numpy as np
import pytest
import torch

from rlcourse_machinery.grading.core import Check
from rlcourse_machinery.grading.client import StudentObject
from rlcourse_machinery.grading.fixtures import Fixture
from rlcourse_machinery.grading.protocol import StudentError
from rlcourse_machinery.grading.runner import _Session, sandbox_status

pytestmark = pytest.mark.slow     # student processes: not in the fast tier

SANDBOXED = sandbox_status()[0]


@pytest.fixture
def student():
    sessions = []

    def start(*cells, equivalents=None):
        session = _Session(list(cells), equivalents or {}, timeout=60, memory_mb=4096,
                           sandboxed=SANDBOXED, slot=5, processes=64, disk_mb=64)
        sessions.append(session)
        assert session.run_cells() is None
        return lambda name: session.lookup(name)[0], session

    yield start
    for session in sessions:
        session.close()


def test_values_round_trip_and_numpy_reprs_come_back_as_numbers(student):
    get, _ = student("import numpy as np\n"
                     "def echo(*a, **k):\n    return a, k\n"
                     "def scalars():\n    return np.int64(3), np.float32(0.5), np.bool_(True)")
    value = (None, True, 3, 2.5, "text", b"\x00\x01", [1, (2, 3)], {"a": {1, 2}},
             np.arange(6, dtype=np.int32).reshape(2, 3), np.float64(1.5))
    args, kwargs = get("echo")(*value, key=np.zeros(2))
    assert args[:8] == value[:8]
    assert args[8].dtype == np.int32 and np.array_equal(args[8], value[8])
    assert type(args[9]) is np.float64 and np.array_equal(kwargs["key"], np.zeros(2))
    i, f, b = get("scalars")()
    assert (type(i), type(f), type(b)) == (np.int64, np.float32, np.bool_)


def test_the_given_generator_comes_back_with_the_state_the_call_left(student):
    get, _ = student("import numpy as np\n"
                     "def uses_rng(rng):\n    return rng.random()\n"
                     "def uses_global(rng):\n    return np.random.random()")
    rng, twin = np.random.default_rng(7), np.random.default_rng(7)
    assert get("uses_rng")(rng) == twin.random()
    assert rng.random() == twin.random()       # the state advanced here too
    untouched = np.random.default_rng(8)
    get("uses_global")(untouched)
    assert untouched.random() == np.random.default_rng(8).random()  # global use shows


def test_in_place_changes_come_back(student):
    get, _ = student("def update(Q, N, table, items):\n"
                     "    N[1] += 1\n    Q[1] += 2.0\n    table['new'] = Q\n"
                     "    items.append(len(items))\n    return None")
    Q, N, table, items = np.zeros(3), np.zeros(3), {}, [7]
    assert get("update")(Q, N, table, items) is None
    assert Q.tolist() == [0, 2, 0] and N.tolist() == [0, 1, 0]
    # containers come back as data: the array in the dict is a copy, by value
    assert table["new"].tolist() == [0, 2, 0] and items == [7, 1]


def test_torch_gradients_flow_to_the_checks_tensors_and_modules(student):
    get, _ = student("import torch\n"
                     "def loss(lp, ret):\n    return -(lp * ret.detach()).sum()\n"
                     "def no_grad_loss(lp, ret):\n    return torch.tensor(-(lp * ret).sum().item())\n"
                     "def net_out(net, x):\n    return net(x).pow(2).mean(), net(x)\n"
                     "def step(net):\n"
                     "    opt = torch.optim.SGD(net.parameters(), lr=0.1)\n"
                     "    net(torch.ones(1, 2)).sum().backward()\n    opt.step()")
    lp = torch.tensor([-0.5, -1.0], dtype=torch.float64, requires_grad=True)
    ret = torch.tensor([3.0, 2.0], dtype=torch.float64, requires_grad=True)
    out = get("loss")(lp, ret)
    assert out.dtype == torch.float64 and out.requires_grad
    out.backward()
    assert lp.grad.tolist() == [-3.0, -2.0] and ret.grad is None
    assert not get("no_grad_loss")(lp, ret).requires_grad

    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(2, 3), torch.nn.Tanh(), torch.nn.Linear(3, 1))
    x = torch.randn(4, 2)
    remote_loss, remote_y = get("net_out")(net, x)
    remote_loss.backward()
    remote_grads = [p.grad.clone() for p in net.parameters()]
    net.zero_grad()
    net(x).pow(2).mean().backward()
    for mine, theirs in zip(net.parameters(), remote_grads):
        assert torch.allclose(mine.grad, theirs)
    assert torch.allclose(remote_y.detach(), net(x).detach())

    before = [p.detach().clone() for p in net.parameters()]
    get("step")(net)                                   # an optimizer step, in place
    assert all(not torch.equal(b, p.detach()) for b, p in zip(before, net.parameters()))


def test_a_module_returned_by_the_student_stays_there_with_its_state_sent(student):
    get, _ = student("import torch\nfrom rlcourse.deep.nets import mlp\n"
                     "def build():\n    torch.manual_seed(1)\n    return mlp([4, 8, 2])")
    net = get("build")()
    assert isinstance(net, StudentObject) and net.is_module
    assert net(torch.zeros(3, 4)).shape == (3, 2)             # computed in the student process
    torch.manual_seed(1)
    mine = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.ReLU(), torch.nn.Linear(8, 2))
    for key, value in mine.state_dict().items():
        assert torch.equal(net.state_dict()[key], value)     # its weights, by value


def test_environments_and_fixtures_are_built_in_the_student_process(student):
    get, _ = student("def run(env, policy, seed):\n"
                     "    obs, _ = env.reset(seed=seed)\n    steps = 0\n"
                     "    while True:\n"
                     "        obs, r, term, trunc, _ = env.step(policy(obs))\n        steps += 1\n"
                     "        if term or trunc:\n            return steps, type(env).__name__")
    policy = Fixture("table_policy", actions=[0])
    steps, kind = get("run")(gym.make("FrozenLake-v1", max_episode_steps=7), policy, 0)
    assert steps == 7 and kind == "TimeLimit" and policy.state == {"calls": 7}


def test_a_check_cannot_hand_the_student_a_function_of_its_own(student):
    get, _ = student("def run(policy):\n    return policy(0)")
    with pytest.raises(TypeError, match="only data, environments and fixtures"):
        get("run")(lambda s: 0)


def test_a_fixture_carries_its_generator_from_call_to_call(student):
    get, _ = student("def pulls(pull, n):\n    return [pull(0) for _ in range(n)]")
    remote = Fixture("pull", probs=[0.5], seed=3)
    got = get("pulls")(remote, 5) + get("pulls")(remote, 5)
    rng = np.random.default_rng(3)
    assert got == [int(rng.random() < 0.5) for _ in range(10)]
    assert remote.state["log"] == [0] * 5


def test_other_objects_are_references_to_the_student_process(student):
    get, _ = student("class Agent:\n    def __init__(self, n):\n        self.n = n\n"
                     "    def act(self, x):\n        return x + self.n\n"
                     "def make(n):\n    return Agent(n)")
    agent = get("make")(3)
    assert agent.n == 3 and agent.act(4) == 7 and "Agent" in repr(agent)


def test_errors_keep_type_message_and_the_line_of_the_cell(student):
    get, _ = student("x = 1", "def f(values):\n    total = 0\n    return values[10]",
                     "def blank():\n    raise NotImplementedError()")
    with pytest.raises(IndexError) as caught:
        get("f")([1, 2])
    assert isinstance(caught.value, StudentError)
    assert caught.value.info["line"] == 3 and caught.value.info["cell"] == 2
    assert caught.value.info["first_line"] == "def f(values):"
    with pytest.raises(NotImplementedError):
        get("blank")()


def _check(function, problem="00.run_episode"):
    return Check(problem, function.__name__, function, 1, False, "")


def test_check_outcomes_blame_the_student_or_the_check(student):
    get, _ = student("def f(x):\n    return x[5]", "def g(x):\n    return 1.0")

    def calls_f(fn):
        fn([1])

    def own_bug(fn):
        value = fn(0)
        value.backward()                          # a float has no backward: the check's bug

    student_outcome = _check(calls_f).outcome(get("f"))
    assert student_outcome["blame"] == "student"
    assert "your code raised IndexError" in student_outcome["message"]
    assert "line 2 of code cell 1 `def f(x):`" in student_outcome["message"]
    check_outcome = _check(own_bug).outcome(get("g"))
    assert check_outcome["blame"] == "check" and "not an error in your code" in \
        check_outcome["message"]


def test_library_trip_wire_reports_calls_of_declared_equivalents(student):
    get, session = student("import rlcourse.tabular as t\nf = getattr(t, 'q_learning' + '_update')",
                           equivalents={"05.q_learning_update":
                                        ["rlcourse.tabular.q_learning_update"]})
    value, library = session.lookup("f")
    assert library == "rlcourse.tabular.q_learning_update"
