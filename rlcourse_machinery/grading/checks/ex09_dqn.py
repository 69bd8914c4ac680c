"""Exercise 09: DQN's pieces, and a DQN that finds v* of S&B's 4x4 gridworld.

The student writes ``dqn_targets(rewards, next_q, terminated, gamma)`` (the bootstrap
targets y = r + gamma (1 - terminated) max_a' Q_bar(s', a'), numpy),
``sample_batch(buffer, size, batch_size, rng)`` (a uniform mini-batch of the first `size`
rows of a replay buffer held as a dict of numpy arrays, with rows kept together),
``dqn_loss(q_net, target_net, batch, gamma)`` (torch: the squared error against targets
from the target network, held fixed) and ``train_dqn(total_steps, seed)``, the loop on the
gridworld with a 20-step time limit, which returns ``(q_net, buffer)``: the buffer must
hold the gridworld's transitions with terminated only at a corner (truncation is not
termination), and q_net must act optimally with max_a Q within 0.5 of v*.
"""

import numpy as np

from rlcourse_machinery.grading.checks._common import returned_network, returned_pair, rounded_number
from rlcourse_machinery.grading.core import Exercise, expect, expect_close

EXERCISE = Exercise("09_dqn", "DQN: targets, replay, the loss and the training loop")

_number = rounded_number
EXERCISE.library_equivalents("09.dqn_targets", "rlcourse.deep.dqn.dqn_targets")
EXERCISE.library_equivalents("09.sample_batch", "rlcourse.deep.dqn.ReplayBuffer.sample")
EXERCISE.library_equivalents("09.dqn_loss", "rlcourse.deep.dqn.dqn_targets",
                             "rlcourse.deep.dqn.DQN._train")
EXERCISE.library_equivalents("09.train_dqn", "rlcourse.deep.dqn.DQN",
                             "rlcourse.deep.dqn.DQN.learn", "rlcourse.deep.dqn.DQN._train",
                             "rlcourse.deep.dqn.dqn_targets",
                             "rlcourse.deep.dqn.ReplayBuffer.sample")


def _reference_targets(rewards, next_q, terminated, gamma):
    rewards, next_q = np.asarray(rewards, float), np.asarray(next_q, float)
    return rewards + gamma * (1.0 - np.asarray(terminated, float)) * next_q.max(axis=1)


def _check_targets(dqn_targets, rewards, next_q, terminated, gamma, what):
    got = dqn_targets(np.array(rewards, float), np.array(next_q, float),
                      np.array(terminated, bool), gamma)
    expect(got is not None, f"{what}: dqn_targets returned None; return the array of targets")
    expected = _reference_targets(rewards, next_q, terminated, gamma)
    got = np.asarray(got, dtype=float)
    if got.shape == expected.shape:
        wrong = np.flatnonzero(~np.isclose(got, expected))
        done = np.asarray(terminated, bool)
        if wrong.size and done[wrong].all():
            i = wrong[0]
            raise_terminal = (f"{what}: transition {i} ends in a terminal state, so its target "
                              f"should not bootstrap: expected {expected[i]:g} (the reward "
                              f"alone), got {got[i]:g}. Hint: multiply the bootstrap by "
                              "(1 - terminated)")
            expect(False, raise_terminal)
    expect_close(got, expected, f"{what} (hint: y = r + gamma * (1 - terminated) * "
                 "max over actions of next_q, row by row)")


@EXERCISE.check("09.dqn_targets", points=1)
def bootstraps_from_the_best_next_action(dqn_targets):
    """two non-terminal transitions: y = r + gamma max_a' Q(s', a')"""
    _check_targets(dqn_targets, [1.0, 0.0], [[0.5, 2.0], [3.0, -1.0]], [False, False], 0.9,
                   "two non-terminal transitions")


@EXERCISE.check("09.dqn_targets", points=1)
def a_terminal_next_state_does_not_bootstrap(dqn_targets):
    """a terminal transition's target is its reward alone (CartPole's pole has fallen)"""
    _check_targets(dqn_targets, [1.0, 1.0, 1.0], [[10.0, 20.0], [10.0, 20.0], [5.0, 4.0]],
                   [False, True, False], 0.99, "a batch with a terminal transition")


@EXERCISE.check("09.dqn_targets", points=2, hidden=True)
def other_batches(dqn_targets):
    """random batches with several actions, discounts and terminal masks"""
    rng = np.random.default_rng(909)
    for n, actions, gamma in [(1, 2, 0.5), (17, 3, 0.99), (64, 6, 0.0), (8, 4, 1.0)]:
        _check_targets(dqn_targets, np.round(rng.normal(size=n), 3),
                       np.round(rng.normal(size=(n, actions)) * 5, 3), rng.random(n) < 0.3,
                       gamma, f"a batch of {n} transitions with {actions} actions")


def _buffer(capacity, obs_size, rng):
    obs = np.round(rng.normal(size=(capacity, obs_size)), 3)
    return {"obs": obs, "actions": np.arange(capacity) % 3,
            "rewards": np.arange(capacity, dtype=float),
            "next_obs": obs + 100.0, "terminated": (np.arange(capacity) % 5 == 0)}


def _check_sample(sample_batch, capacity, size, batch_size, what):
    buffer = _buffer(capacity, 4, np.random.default_rng(capacity))
    rng = np.random.default_rng(1)
    before = rng.bit_generator.state["state"]["state"]
    batch = sample_batch(buffer, size, batch_size, rng)
    expect(size == 1 or rng.bit_generator.state["state"]["state"] != before,
           f"{what}: the generator `rng` you were given was not used; draw the indices with "
           "rng.integers (not np.random, not a generator of your own), so that a seed "
           "fixes the batch")
    expect(isinstance(batch, dict), f"{what}: return a dict with the same keys as the "
           f"buffer, got {type(batch).__name__}")
    expect(set(batch) == set(buffer), f"{what}: the batch needs the keys {sorted(buffer)}, "
           f"got {sorted(batch)}")
    for key, column in buffer.items():
        got = np.asarray(batch[key])
        expect(got.shape == (batch_size,) + column.shape[1:],
               f"{what}: batch['{key}'] should have shape {(batch_size,) + column.shape[1:]}, "
               f"got {got.shape}")
    rows = np.asarray(batch["rewards"]).astype(int)     # the reward is the row number
    expect(np.all((rows >= 0) & (rows < size)),
           f"{what}: only the first {size} rows are filled, but the batch holds row "
           f"{rows.max()}. Hint: draw indices with rng.integers(0, size, batch_size)")
    for key in ("obs", "actions", "next_obs", "terminated"):
        expect(np.array_equal(np.asarray(batch[key]), buffer[key][rows]),
               f"{what}: batch['{key}'] does not belong to the same transitions as "
               "batch['rewards']. Hint: draw one array of indices and use it for every key")
    return rows


@EXERCISE.check("09.sample_batch", points=1)
def samples_whole_transitions_from_the_filled_part(sample_batch):
    """a batch of 32 from a buffer of capacity 100 holding 40 transitions"""
    _check_sample(sample_batch, 100, 40, 32, "sampling 32 of 40 stored transitions")


@EXERCISE.check("09.sample_batch", points=1)
def samples_uniformly(sample_batch):
    """over many batches every stored transition turns up, about equally often"""
    buffer = _buffer(10, 2, np.random.default_rng(0))
    rng = np.random.default_rng(2)
    counts = np.zeros(10)
    for _ in range(200):
        rows = np.asarray(sample_batch(buffer, 10, 50, rng)["rewards"]).astype(int)
        counts += np.bincount(rows, minlength=10)
    expect(counts.min() > 700 and counts.max() < 1300,
           f"in 200 batches of 50 from 10 transitions each should appear about 1000 times; "
           f"the counts were {counts.astype(int).tolist()}. Hint: sample uniformly with "
           "replacement, with a new draw for every batch from the rng you are given")


@EXERCISE.check("09.sample_batch", points=2, hidden=True)
def other_buffers(sample_batch):
    """full and nearly empty buffers, batches larger than the buffer"""
    for capacity, size, batch_size in [(50, 50, 64), (1000, 3, 16), (7, 1, 5), (500, 250, 128)]:
        _check_sample(sample_batch, capacity, size, batch_size,
                      f"sampling {batch_size} from {size} stored transitions")


# --- dqn_loss ---------------------------------------------------------------------------------

def _loss_inputs(seed, n, features, actions, terminal_share=0.3):
    import torch

    from rlcourse.deep.nets import mlp

    torch.manual_seed(seed)
    q_net, target_net = mlp([features, 8, actions]), mlp([features, 8, actions])
    g = torch.Generator().manual_seed(seed)
    batch = {"obs": torch.randn(n, features, generator=g),
             "actions": torch.randint(0, actions, (n,), generator=g),
             "rewards": torch.randn(n, generator=g).round(decimals=2),
             "next_obs": torch.randn(n, features, generator=g),
             "terminated": (torch.rand(n, generator=g) < terminal_share).float()}
    return q_net, target_net, batch


def _reference_loss(q_net, target_net, batch, gamma):
    import torch

    with torch.no_grad():
        y = batch["rewards"] + gamma * (1 - batch["terminated"]) * \
            target_net(batch["next_obs"]).max(1).values
    q = q_net(batch["obs"]).gather(1, batch["actions"].long()[:, None])[:, 0]
    return ((q - y) ** 2).mean()


def _check_dqn_loss(dqn_loss, seed, n, features, actions, gamma, what):
    import torch

    q_net, target_net, batch = _loss_inputs(seed, n, features, actions)
    given = {key: value.clone() for key, value in batch.items()}
    loss = dqn_loss(q_net, target_net, given, gamma)
    expect(isinstance(loss, torch.Tensor) and loss.numel() == 1,
           f"{what}: return the loss as a torch scalar (so that .backward() works), got "
           f"{type(loss).__name__}{tuple(getattr(loss, 'shape', ()))}")
    got = float(loss.detach())
    reference = _reference_loss(q_net, target_net, batch, gamma)
    want = float(reference.detach())
    if not np.isclose(got, want, rtol=1e-4, atol=1e-6):
        hints = []
        if np.isclose(got, float(_reference_loss(q_net, q_net, batch, gamma)), rtol=1e-4):
            hints.append("the targets come from q_net; use target_net for max_a' Q(s', a')")
        masked = dict(batch, terminated=torch.zeros(n))
        if np.isclose(got, float(_reference_loss(q_net, target_net, masked, gamma)), rtol=1e-4):
            hints.append("terminal transitions bootstrap; multiply by (1 - terminated)")
        with torch.no_grad():
            q = q_net(batch["obs"]).gather(1, batch["actions"].long()[:, None])
            y = batch["rewards"] + gamma * (1 - batch["terminated"]) * \
                target_net(batch["next_obs"]).max(1).values
            broadcast = float(((q - y) ** 2).mean())
        if n > 1 and np.isclose(got, broadcast, rtol=1e-4):
            hints.append("Q(s, a) has shape (batch, 1) and the targets (batch,): their "
                         "difference broadcasts to (batch, batch); .squeeze(1) the first")
        expect(False, f"{what}: expected loss {_number(want)}, got {_number(got)}"
               + (f" ({'; '.join(hints)})" if hints else " (hint: mean of (Q(s, a) - y)^2, "
                  "y = r + gamma (1 - terminated) max_a' Q_target(s', a'))"))
    expect(loss.requires_grad, f"{what}: the loss has no gradient with respect to q_net; "
           "compute Q(s, a) with q_net and torch operations (no .item() or numpy)")
    loss.backward()
    target_grads = [p.grad for p in target_net.parameters() if p.grad is not None]
    expect(all(float(g.abs().sum()) == 0.0 for g in target_grads),
           f"{what}: gradient flows into target_net; the targets are fixed labels (hint: "
           "compute them under torch.no_grad())")
    reference_net = type(q_net)(*[type(m)(m.in_features, m.out_features) if
                                  isinstance(m, torch.nn.Linear) else type(m)() for m in q_net])
    reference_net.load_state_dict(q_net.state_dict())
    _reference_loss(reference_net, target_net, batch, gamma).backward()
    for (name, p), p_ref in zip(q_net.named_parameters(), reference_net.parameters()):
        expect(p.grad is not None and np.allclose(p.grad.numpy(), p_ref.grad.numpy(),
                                                  rtol=1e-4, atol=1e-6),
               f"{what}: the gradient of your loss on q_net's {name} is not that of "
               "mean((Q(s, a) - y)^2) with y held fixed")


@EXERCISE.check("09.dqn_loss", points=1)
def loss_uses_the_target_network(dqn_loss):
    """a batch of 6 with two terminal transitions, gamma 0.9"""
    _check_dqn_loss(dqn_loss, 0, 6, 3, 2, 0.9, "a batch of 6 transitions")


@EXERCISE.check("09.dqn_loss", points=1)
def loss_gradient_reaches_only_the_online_network(dqn_loss):
    """the gradient reaches q_net only, as if the targets were constants"""
    _check_dqn_loss(dqn_loss, 1, 16, 4, 3, 0.99, "a batch of 16 transitions")


@EXERCISE.check("09.dqn_loss", points=2, hidden=True)
def loss_of_other_batches(dqn_loss):
    """other batch sizes, numbers of actions and discounts"""
    for seed, n, features, actions, gamma in [(2, 1, 2, 2, 0.5), (3, 64, 5, 4, 1.0),
                                              (4, 9, 3, 6, 0.0)]:
        _check_dqn_loss(dqn_loss, seed, n, features, actions, gamma,
                        f"a batch of {n} transitions with {actions} actions")


# --- the training loop ------------------------------------------------------------------------

TRAIN_STEPS = 3000
TIME_LIMIT = 20
CORNERS = (0, 15)


def _optimal_values():
    """v*(s) of S&B's 4x4 gridworld with gamma = 1: minus the moves to the nearer corner."""
    rows, cols = np.divmod(np.arange(16), 4)
    return -np.minimum(rows + cols, (3 - rows) + (3 - cols)).astype(float)


def _optimal_q():
    import gymnasium as gym

    import rlcourse.envs  # noqa: F401

    model = gym.make("rlcourse/GridWorld-v0").unwrapped.P
    v = _optimal_values()
    return np.array([[sum(p * (r + (0.0 if done else v[s2])) for p, s2, r, done in model[s][a])
                      for a in range(4)] for s in range(16)]), model


def _check_buffer(buffer, what, steps=None):
    steps = TRAIN_STEPS if steps is None else steps
    _, model = _optimal_q()
    expect(isinstance(buffer, dict), f"{what}: the second thing returned should be the "
           f"replay buffer (a dict of numpy arrays), got {type(buffer).__name__}")
    keys = ("obs", "actions", "rewards", "next_obs", "terminated")
    missing = [k for k in keys if k not in buffer]
    expect(not missing, f"{what}: the buffer lacks {missing}; it needs the keys {list(keys)}")
    columns = {k: np.asarray(buffer[k]).reshape(-1) for k in keys}
    for key, column in columns.items():
        expect(len(column) == steps, f"{what}: buffer['{key}'] has {len(column)} rows; "
               f"with total_steps={steps} it should keep all {steps} transitions, one row "
               "each (obs and next_obs hold cell numbers, not one-hot vectors)")
    obs, actions = columns["obs"].astype(int), columns["actions"].astype(int)
    next_obs, rewards = columns["next_obs"].astype(int), columns["rewards"].astype(float)
    terminated = columns["terminated"].astype(bool)
    expect(np.all((obs >= 0) & (obs < 16) & (next_obs >= 0) & (next_obs < 16)
                  & (actions >= 0) & (actions < 4)),
           f"{what}: buffer['obs'] and buffer['next_obs'] should hold cell numbers 0 to 15 "
           "and buffer['actions'] actions 0 to 3")
    length, starts, cut, carried_on = 0, {int(obs[0])}, 0, 0
    for t in range(steps):
        [(_, s2, r, done)] = model[obs[t]][actions[t]]
        expect(next_obs[t] == s2 and np.isclose(rewards[t], r),
               f"{what}: transition {t} (cell {obs[t]}, action {actions[t]}) is stored with "
               f"next cell {next_obs[t]} and reward {_number(rewards[t])}, but that move leads "
               f"to cell {s2} with reward {_number(r)}. Hint: store (obs, action, reward, "
               "next_obs) of the same step, then move on with obs = next_obs")
        if terminated[t] != done:
            if not done:
                expect(False, f"{what}: transition {t} ends in cell {next_obs[t]}, which is not "
                       "a corner, yet it is stored as terminated. An episode cut by the time "
                       "limit is truncated, not terminated: store `terminated` only, so that "
                       "its target still bootstraps")
            expect(False, f"{what}: transition {t} enters the corner {next_obs[t]} but is "
                   "stored with terminated False; store the `terminated` that env.step returns")
        length += 1
        if t + 1 < steps:
            continues = obs[t + 1] == next_obs[t]
            if done or (length == TIME_LIMIT):
                starts.add(int(obs[t + 1]))
                if not done:
                    cut, carried_on = cut + 1, carried_on + int(continues)
                length = 0
                continue
            expect(continues, f"{what}: transition {t + 1} starts in cell {obs[t + 1]}, but "
                   f"the one before ended in cell {next_obs[t]} and its episode had not ended "
                   f"(step {length} of at most {TIME_LIMIT}). Hint: obs = next_obs after each "
                   "step; reset only after terminated or truncated")
    expect(cut < 3 or carried_on < cut, f"{what}: after each of the {cut} episodes cut by "
           "the time limit the next transition starts in the cell where the cut episode "
           "stopped: start a new episode (env.reset()) after truncated as well as after "
           "terminated")
    expect(len(starts) > 1, f"{what}: every episode starts in cell {obs[0]}; the gridworld "
           "starts in a random cell. Hint: env.reset(seed=seed) for the first episode only, "
           "env.reset() after, so that the starts go on from one episode to the next")
    return obs


_RUNS = {}


def _run(train_dqn, seed):
    """train_dqn's result for `seed`, trained once and shared by the checks of that seed."""
    key = (id(train_dqn), seed)
    if key not in _RUNS or _RUNS[key][0] is not train_dqn:
        _RUNS.clear()
        _RUNS[key] = (train_dqn, train_dqn(total_steps=TRAIN_STEPS, seed=seed))
    return _RUNS[key][1]


def _check_training(train_dqn, seed, what):
    import torch

    q_net, buffer = returned_network(_run(train_dqn, seed), what, "train_dqn", "q_net",
                                     "buffer", "q_net (an mlp)")
    _check_buffer(buffer, what)
    with torch.no_grad():
        q = np.asarray(q_net(torch.eye(16)).detach(), dtype=float)
    expect(q.shape == (16, 4), f"{what}: q_net(one-hot cells) should give 16 x 4 values, got "
           f"shape {q.shape}")
    q_star, _ = _optimal_q()
    v_star = _optimal_values()
    inner = [s for s in range(16) if s not in CORNERS]
    wrong = [s for s in inner if q_star[s, int(np.argmax(q[s]))] < v_star[s] - 1e-9]
    error = np.abs(q.max(axis=1) - v_star)[inner]
    worst = inner[int(np.argmax(error))]
    expect(not wrong and error.max() < 0.5,
           f"{what}: after {TRAIN_STEPS} steps your q_net "
           + (f"acts suboptimally in cell(s) {wrong} and " if wrong else "")
           + f"has max_a Q(s, a) = {_number(q[worst].max())} in cell {worst}, where "
           f"v* = {_number(v_star[worst])} (largest error {error.max():.2f}; it should be "
           "under 0.5 in every inner cell). Hints: targets from target_net, copied from "
           "q_net every 100 steps; one update per step from step 200 on; gamma = 1; "
           "epsilon falling from 1 to 0.05 over the first half")


SHORT_STEPS = 300


@EXERCISE.check("09.train_dqn", points=1)
def a_short_run_stores_every_step(train_dqn):
    """total_steps=300 (100 updates): the buffer holds the gridworld's 300 transitions"""
    what = f"total_steps={SHORT_STEPS}, seed 0"
    _, buffer = returned_pair(train_dqn(total_steps=SHORT_STEPS, seed=0), what, "train_dqn",
                              "q_net", "buffer")
    _check_buffer(buffer, what, SHORT_STEPS)


@EXERCISE.check("09.train_dqn", points=1)
def stores_what_the_gridworld_did(train_dqn):
    """seed 0: every stored transition is the gridworld's, terminated only at a corner"""
    _, buffer = returned_pair(_run(train_dqn, 0), "seed 0", "train_dqn", "q_net", "buffer")
    _check_buffer(buffer, "seed 0")


@EXERCISE.check("09.train_dqn", points=3)
def learns_the_optimal_values(train_dqn):
    """seed 0: greedy in every cell is optimal, max_a Q within 0.5 of v*"""
    _check_training(train_dqn, 0, "seed 0")


@EXERCISE.check("09.train_dqn", points=3, hidden=True)
def learns_the_optimal_values_with_another_seed(train_dqn):
    """the same with another seed"""
    _check_training(train_dqn, 5, "seed 5")
