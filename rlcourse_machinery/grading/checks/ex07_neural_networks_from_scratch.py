"""Exercise 07: a softmax policy's forward pass, its REINFORCE gradient, and one Adam step.

The student writes, in numpy:

* ``softmax(z)``: probabilities from a 1-D array of logits, safe for large logits;
* ``reinforce_gradient(W, b, s, a, R)``: the gradients ``(dW, db)`` of the loss
  ``L = -R log softmax(s @ W + b)[a]``, by hand: ``dL/dz = R (pi - onehot(a))``,
  ``dW = outer(s, dL/dz)``, ``db = dL/dz``;
* ``adam_step(theta, g, m, v, t, lr, beta1, beta2, eps)``: one Adam update, returning
  ``(theta, m, v)``;
* ``forward(params, X)``, ``backward(params, X, h, pi, actions, weights)`` and
  ``train(X, actions, weights, n_actions, hidden, lr, n_steps, seed)``: a two-layer tanh
  policy network, the gradients of ``L = -mean(weights * log pi[i, a_i])`` by hand, and
  Adam training with their own pieces, checked against PyTorch's autograd and
  ``torch.optim.Adam`` step by step, then trained to imitate the optimal policy of the
  slippery 4x4 lake (its greedy policy must reach the goal 70% of the time).

No function of the course library computes these; torch's and scipy's softmax are declared
as library equivalents of ``07.softmax``.
"""

import numpy as np

from rlcourse_machinery.grading.checks._tabular import as_array, expect_table, number, numbers
from rlcourse_machinery.grading.core import Exercise, expect

EXERCISE = Exercise("07_neural_networks_from_scratch", "Neural networks from scratch")
EXERCISE.library_equivalents("07.softmax", "scipy.special.softmax", "torch.softmax",
                             "torch.nn.functional.softmax")

SEED_W = np.array([[0.2, 0.1, 0.3, 0.5], [0.3, 0.2, 0.1, 0.4],
                   [0.4, 0.5, 0.3, 0.2], [0.5, 0.4, 0.2, 0.1]])
SEED_B = np.full(4, 0.1)
SEED_S = np.array([0.0, 1.0, 0.0, 0.0])


def _softmax(z):
    z = np.asarray(z, dtype=float)
    e = np.exp(z - np.max(z, axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def _gradient(W, b, s, a, R):
    g = R * (_softmax(s @ W + b) - np.eye(len(b))[a])
    return np.outer(s, g), g


def _adam(theta, g, m, v, t, lr, beta1, beta2, eps):
    m = beta1 * m + (1 - beta1) * g
    v = beta2 * v + (1 - beta2) * g**2
    return theta - lr * (m / (1 - beta1**t)) / (np.sqrt(v / (1 - beta2**t)) + eps), m, v


# --- softmax ----------------------------------------------------------------------------------

def _call_softmax(softmax, z, what):
    given = np.array(z, dtype=float)
    with np.errstate(all="ignore"):
        got = softmax(given)
    expect(np.array_equal(given, np.asarray(z, dtype=float)), f"{what}: your softmax changed "
           "the array of logits it was given (z -= ... works in place); compute a new array")
    got = as_array(got, what, np.shape(z))
    return got


@EXERCISE.check("07.softmax", points=1)
def softmax_of_the_seeds_logits(softmax):
    """softmax of the seed's logits [0.4, 0.3, 0.2, 0.5]"""
    got = _call_softmax(softmax, [0.4, 0.3, 0.2, 0.5], "softmax([0.4, 0.3, 0.2, 0.5])")
    expect_table(got, _softmax([0.4, 0.3, 0.2, 0.5]), "softmax([0.4, 0.3, 0.2, 0.5])",
                 "Hint: exp(z) / sum(exp(z))")


@EXERCISE.check("07.softmax", points=1)
def softmax_handles_large_and_spread_logits(softmax):
    """[1000, 1001, 1002] and [-1000, 0, 1000]: no overflow, no nan"""
    for z, want in (([1000.0, 1001.0, 1002.0], _softmax([0.0, 1.0, 2.0])),
                    ([-1000.0, 0.0, 1000.0], np.array([0.0, 0.0, 1.0]))):
        got = _call_softmax(softmax, z, f"softmax({numbers(z)})")
        expect(np.all(np.isfinite(got)), f"softmax({numbers(z)}) gave {numbers(got)}: exp "
               "overflows to inf for logits above about 709. Hint: subtract the LARGEST "
               "logit before exp (then every exponent is at most 0); the softmax does not "
               "change when every logit moves by the same amount")
        expect_table(got, want, f"softmax({numbers(z)})", atol=1e-12)


@EXERCISE.check("07.softmax", points=1)
def softmax_of_each_row(softmax):
    """a 2-D array: the softmax of each row, rows of very different sizes"""
    z = np.array([[0.0, 1.0, 2.0], [1000.0, 1001.0, 1002.0], [-5.0, -5.0, 3.0]])
    got = _call_softmax(softmax, z, "softmax of a (3, 3) array")
    want = np.array([_softmax(row) for row in z])
    expect(np.all(np.isfinite(got)), f"softmax of the rows {z.tolist()}: got inf or nan. "
           "Hint: subtract each row's own max, np.max(z, axis=-1, keepdims=True)")
    expect_table(got, want, f"softmax of the rows {z.tolist()}", "Each row must sum to 1: "
                 "take max and sum over the last axis with keepdims=True, so that (N, k) "
                 "minus (N, 1) broadcasts row by row")


@EXERCISE.check("07.softmax", points=1, hidden=True)
def softmax_other_logits(softmax):
    """softmax of other logits, negative, wide, of other lengths and batches"""
    rng = np.random.default_rng(7)
    for n in (2, 5, 9):
        z = rng.normal(0, 3, n) - 50
        expect_table(_call_softmax(softmax, z, f"softmax of {n} logits"), _softmax(z),
                     f"softmax of {numbers(z)}")
    z = np.array([[-800.0, 0.0, 800.0, 10.0], [3.0, 2.0, 1.0, 0.0]])
    expect_table(_call_softmax(softmax, z, "a (2, 4) batch"), [_softmax(r) for r in z],
                 "softmax of a (2, 4) batch", atol=1e-12)


# --- the REINFORCE gradient -------------------------------------------------------------------

def _check_gradient(reinforce_gradient, W, b, s, a, R, what):
    result = reinforce_gradient(W.copy(), b.copy(), s.copy(), a, R)
    expect(isinstance(result, tuple) and len(result) == 2,
           f"{what}: return the pair (dW, db), got {type(result).__name__}")
    dW, db = _gradient(W, b, s, a, R)
    got_dW, got_db = (np.asarray(x, dtype=float) for x in result)
    if got_db.shape == db.shape and np.allclose(got_db, -db):
        expect(False, f"{what}: your db is the negative of the right one: "
               f"{numbers(np.round(got_db, 4))}. Hint: L = -R log pi(a|s), so "
               "dL/dz = R * (pi - onehot(a)): not R * (onehot(a) - pi), and do not forget "
               "the factor R (here R = -1)")
    expect_table(got_db, db, f"{what}: db (hint: dL/dz = R * (softmax(s @ W + b) - onehot(a)))")
    if got_dW.shape == dW.T.shape and got_dW.shape != dW.shape:
        expect(False, f"{what}: dW has shape {got_dW.shape} but W has shape {W.shape}: "
               "dW[i, j] = s[i] * dL/dz[j], which is np.outer(s, dL_dz)")
    expect_table(got_dW, dW, f"{what}: dW (hint: np.outer(s, dL_dz))")


@EXERCISE.check("07.reinforce_gradient", points=2)
def gradient_of_the_seeds_example(reinforce_gradient):
    """the seed's example: state 1, action UP (3), R = -1"""
    _check_gradient(reinforce_gradient, SEED_W, SEED_B, SEED_S, 3, -1.0,
                    "seed example (W, b of the seed, s = [0, 1, 0, 0], a = 3, R = -1)")


@EXERCISE.check("07.reinforce_gradient", points=1)
def gradient_of_a_general_layer(reinforce_gradient):
    """an input that is not one-hot, a bias that differs by action, R = 2"""
    W = np.array([[0.5, -0.2, 0.1], [0.3, 0.8, -0.4]])
    _check_gradient(reinforce_gradient, W, np.array([0.2, -0.1, 0.4]), np.array([1.0, -2.0]),
                    1, 2.0, "W of shape (2, 3), b = [0.2, -0.1, 0.4], s = [1, -2], a = 1, R = 2")


@EXERCISE.check("07.reinforce_gradient", points=2, hidden=True)
def gradient_of_other_networks(reinforce_gradient):
    """other shapes, a non-one-hot input, positive returns"""
    rng = np.random.default_rng(11)
    for n_in, n_out, a, R in ((3, 5, 0, 2.0), (6, 2, 1, 0.5), (4, 4, 2, -3.0)):
        W, b, s = rng.normal(size=(n_in, n_out)), rng.normal(size=n_out), rng.normal(size=n_in)
        _check_gradient(reinforce_gradient, W, b, s, a, R,
                        f"a {n_in}x{n_out} layer, input {np.round(s, 3).tolist()}, a = {a}, R = {R}")


# --- Adam -------------------------------------------------------------------------------------

def _check_adam(adam_step, theta, gs, what, lr=0.1, beta1=0.9, beta2=0.999, eps=1e-8):
    got_theta, m, v = np.array(theta, float), np.zeros_like(theta), np.zeros_like(theta)
    ref_theta, rm, rv = got_theta.copy(), m.copy(), v.copy()
    for t, g in enumerate(gs, start=1):
        result = adam_step(got_theta.copy(), np.array(g, float), m.copy(), v.copy(), t,
                           lr=lr, beta1=beta1, beta2=beta2, eps=eps)
        expect(isinstance(result, tuple) and len(result) == 3,
               f"{what}: return the triple (theta, m, v), got {type(result).__name__}")
        got_theta, m, v = (np.asarray(x, dtype=float) for x in result)
        ref_theta, rm, rv = _adam(ref_theta, np.array(g, float), rm, rv, t, lr, beta1, beta2, eps)
        expect_table(m, rm, f"{what}, step {t}: m (hint: m = beta1 m + (1 - beta1) g)")
        expect_table(v, rv, f"{what}, step {t}: v (hint: v = beta2 v + (1 - beta2) g**2)")
        if t == 1 and np.allclose(got_theta, theta - lr * rm / (np.sqrt(rv) + eps)):
            expect(np.allclose(got_theta, ref_theta), f"{what}: step 1 has no bias correction: "
                   "divide m by (1 - beta1**t) and v by (1 - beta2**t) before the update")
        expect_table(got_theta, ref_theta, f"{what}, step {t}: theta "
                     "(hint: theta - lr * m_hat / (sqrt(v_hat) + eps))")


@EXERCISE.check("07.adam_step", points=1)
def first_adam_step_moves_by_lr(adam_step):
    """the first step moves each parameter by lr against the sign of its gradient; the
    second, with another gradient, steps by the moments m_hat / sqrt(v_hat)"""
    _check_adam(adam_step, np.array([0.3, 0.2, 0.1, 0.4]),
                [np.array([-0.2612, -0.2363, -0.2138, 0.7113]),
                 np.array([0.1, -0.3, 0.05, 0.2])], "two steps from the seed's row")


@EXERCISE.check("07.adam_step", points=2, hidden=True)
def several_adam_steps(adam_step):
    """five steps with changing gradients and other hyperparameters"""
    rng = np.random.default_rng(3)
    gs = [rng.normal(size=6) for _ in range(5)]
    _check_adam(adam_step, rng.normal(size=6), gs, "five steps", lr=0.03, beta1=0.8, beta2=0.99)


# --- a two-layer policy network: forward, backward, train ---------------------------------------

KEYS = ("W1", "b1", "W2", "b2")


def _params(rng, n_in, hidden, n_out, scale=1.0):
    return {"W1": rng.normal(0, scale, (n_in, hidden)), "b1": rng.normal(0, scale, hidden),
            "W2": rng.normal(0, scale, (hidden, n_out)), "b2": rng.normal(0, scale, n_out)}


def _initial(n_in, hidden, n_out, seed):
    rng = np.random.default_rng(seed)
    W1 = rng.normal(0.0, 1.0 / np.sqrt(n_in), (n_in, hidden))
    W2 = rng.normal(0.0, 1.0 / np.sqrt(hidden), (hidden, n_out))
    return {"W1": W1, "b1": np.zeros(hidden), "W2": W2, "b2": np.zeros(n_out)}


def _forward(params, X):
    h = np.tanh(X @ params["W1"] + params["b1"])
    return _softmax(h @ params["W2"] + params["b2"]), h


def _torch_loss(params, X, actions, weights):
    """The loss and its gradients by autograd (float64), the reference for backward."""
    import torch

    tensors = {k: torch.tensor(v, dtype=torch.float64, requires_grad=True)
               for k, v in params.items()}
    h = torch.tanh(torch.tensor(np.asarray(X, dtype=float)) @ tensors["W1"] + tensors["b1"])
    log_pi = torch.log_softmax(h @ tensors["W2"] + tensors["b2"], dim=-1)
    chosen = log_pi[torch.arange(len(actions)), torch.tensor(actions)]
    loss = -(torch.tensor(np.asarray(weights, dtype=float)) * chosen).mean()
    loss.backward()
    return loss.item(), {k: t.grad.numpy() for k, t in tensors.items()}


def _copy(params):
    return {k: np.array(v, dtype=float) for k, v in params.items()}


def _call_forward(forward, params, X, what):
    given = _copy(params)
    result = forward(given, np.array(X, dtype=float))
    expect(isinstance(result, (tuple, list)) and len(result) == 2, f"{what}: return the pair "
           f"(pi, h), got {type(result).__name__}")
    pi, h = result
    return (as_array(pi, f"{what}: pi", (len(X), params["b2"].shape[0])),
            as_array(h, f"{what}: h", (len(X), params["b1"].shape[0])))


def _check_forward(forward, params, X, what):
    pi, h = _call_forward(forward, params, X, what)
    want_pi, want_h = _forward(params, np.asarray(X, dtype=float))
    expect_table(h, want_h, f"{what}: the hidden layer h", "Hint: h = np.tanh(X @ W1 + b1)")
    expect_table(pi, want_pi, f"{what}: the probabilities pi", "Hint: pi = softmax(h @ W2 + "
                 "b2), one row per input; each row sums to 1")


@EXERCISE.check("07.forward", points=1)
def forward_of_a_small_network(forward):
    """3 inputs, 5 hidden units, 4 actions, a batch of 2"""
    rng = np.random.default_rng(70)
    params = _params(rng, 3, 5, 4)
    _check_forward(forward, params, rng.normal(size=(2, 3)), "a 3-5-4 network, 2 inputs")


@EXERCISE.check("07.forward", points=1)
def forward_of_one_hot_states(forward):
    """one-hot states pick rows of W1; a batch as large as the number of actions"""
    rng = np.random.default_rng(71)
    params = _params(rng, 4, 3, 4)
    _check_forward(forward, params, np.eye(4), "one-hot states, a 4-3-4 network")


@EXERCISE.check("07.forward", points=1, hidden=True)
def forward_of_other_networks(forward):
    """other sizes and large weights"""
    rng = np.random.default_rng(72)
    for n_in, hidden, n_out, N, scale in ((6, 2, 3, 7, 1.0), (2, 8, 2, 1, 30.0)):
        _check_forward(forward, _params(rng, n_in, hidden, n_out, scale),
                       rng.normal(size=(N, n_in)), f"a {n_in}-{hidden}-{n_out} network")


def _check_backward(backward, params, X, actions, weights, what):
    X = np.asarray(X, dtype=float)
    pi, h = _forward(params, X)
    given = _copy(params)
    grads = backward(given, X, h.copy(), pi.copy(), np.array(actions), np.array(weights,
                                                                                  dtype=float))
    expect(isinstance(grads, dict) and set(KEYS) <= set(grads), f"{what}: return a dict with "
           f"the gradients of {', '.join(KEYS)}, got "
           f"{sorted(grads) if isinstance(grads, dict) else type(grads).__name__}")
    _, want = _torch_loss(params, X, actions, weights)
    hints = {"b2": "dL/dz = weights[:, None] * (pi - onehot(actions)) / N, then sum over the "
                   "batch (weights[:, None] is (N, 1): a plain (N,) array would broadcast "
                   "along the actions instead)",
             "W2": "dL/dW2 = h.T @ dL/dz",
             "b1": "dL/dh = dL/dz @ W2.T, and tanh' = 1 - h**2",
             "W1": "dL/dW1 = X.T @ (dL/dh * (1 - h**2))"}
    for key in ("b2", "W2", "b1", "W1"):
        got = as_array(grads[key], f"{what}: d{key}", params[key].shape)
        if np.allclose(got, -want[key], atol=1e-9) and not np.allclose(want[key], 0):
            expect(False, f"{what}: d{key} has the wrong sign. L = -mean(weights * log "
                   "pi[i, a_i]): its gradient with respect to the logits is weights * (pi - "
                   "onehot(a)) / N")
        expect_table(got, want[key], f"{what}: d{key} against autograd", "Hint: "
                     + hints[key], atol=1e-9)


@EXERCISE.check("07.backward", points=2)
def backward_matches_autograd(backward):
    """the gradients of the mean loss match PyTorch's autograd (4 inputs, 4 actions)"""
    rng = np.random.default_rng(73)
    _check_backward(backward, _params(rng, 4, 3, 4), np.eye(4), [3, 0, 1, 3], np.ones(4),
                    "one-hot states, weights 1")


@EXERCISE.check("07.backward", points=1)
def backward_with_weights(backward):
    """weights (the returns R of REINFORCE) scale each example's gradient, negative ones too"""
    rng = np.random.default_rng(74)
    _check_backward(backward, _params(rng, 3, 5, 2), rng.normal(size=(3, 3)), [0, 1, 1],
                    [-1.0, 2.0, 0.5], "weights [-1, 2, 0.5]")


@EXERCISE.check("07.backward", points=2, hidden=True)
def backward_of_other_networks(backward):
    """other sizes, batches and weights"""
    rng = np.random.default_rng(75)
    for n_in, hidden, n_out, N in ((6, 2, 3, 7), (2, 8, 5, 1), (5, 5, 5, 5)):
        _check_backward(backward, _params(rng, n_in, hidden, n_out), rng.normal(size=(N, n_in)),
                        rng.integers(n_out, size=N).tolist(), rng.normal(size=N).tolist(),
                        f"a {n_in}-{hidden}-{n_out} network, batch {N}")


def _torch_train(X, actions, weights, n_actions, hidden, lr, n_steps, seed):
    import torch

    start = _initial(X.shape[1], hidden, n_actions, seed)
    tensors = {k: torch.tensor(v, dtype=torch.float64, requires_grad=True)
               for k, v in start.items()}
    adam = torch.optim.Adam(list(tensors.values()), lr=lr)
    losses = []
    Xt, at, wt = torch.tensor(X), torch.tensor(actions), torch.tensor(weights, dtype=torch.float64)
    for _ in range(n_steps):
        h = torch.tanh(Xt @ tensors["W1"] + tensors["b1"])
        log_pi = torch.log_softmax(h @ tensors["W2"] + tensors["b2"], dim=-1)
        loss = -(wt * log_pi[torch.arange(len(at)), at]).mean()
        adam.zero_grad()
        loss.backward()
        adam.step()
        losses.append(loss.item())
    return {k: t.detach().numpy() for k, t in tensors.items()}, np.array(losses)


def _call_train(train, X, actions, weights, n_actions, hidden, lr, n_steps, seed, what):
    result = train(np.array(X, float), np.array(actions), np.array(weights, float), n_actions,
                   hidden, lr, n_steps, seed)
    expect(isinstance(result, (tuple, list)) and len(result) == 2, f"{what}: return the pair "
           f"(params, losses), got {type(result).__name__}")
    params, losses = result
    expect(isinstance(params, dict) and set(KEYS) <= set(params), f"{what}: params must be a "
           f"dict with {', '.join(KEYS)}")
    return params, as_array(losses, f"{what}: losses (one per step)", (n_steps,))


def _check_train_against_torch(train, X, actions, weights, n_actions, hidden, lr, n_steps, seed,
                               what):
    params, losses = _call_train(train, X, actions, weights, n_actions, hidden, lr, n_steps,
                                 seed, what)
    start = _initial(np.shape(X)[1], hidden, n_actions, seed)
    want_params, want_losses = _torch_train(np.asarray(X, float), np.asarray(actions),
                                            np.asarray(weights, float), n_actions, hidden, lr,
                                            n_steps, seed)
    start_loss = _torch_loss(start, np.asarray(X, float), actions, weights)[0]
    expect(np.isclose(losses[0], start_loss, rtol=1e-6), f"{what}: your first loss is "
           f"{number(losses[0])}, but the network initialised as described has loss "
           f"{number(start_loss)}. Hint: rng = np.random.default_rng(seed); W1 = rng.normal(0, "
           "1 / sqrt(n_inputs), (n_inputs, hidden)) first, then W2 = rng.normal(0, 1 / "
           "sqrt(hidden), (hidden, n_actions)); biases 0; record each loss BEFORE the step")
    expect_table(losses, want_losses, f"{what}: the loss at each step against torch.optim.Adam "
                 "on the same network", "Hint: one Adam state (m, v, zeros at first) per "
                 "parameter, and t counts the steps from 1", rtol=1e-6, atol=1e-9)
    for key in KEYS:
        expect_table(params[key], want_params[key], f"{what}: the trained {key} against "
                     "torch.optim.Adam", rtol=1e-5, atol=1e-8)


TOY = dict(X=np.eye(4)[[0, 1, 2, 3, 1]], actions=[1, 3, 0, 2, 3], weights=[1.0, 0.5, 2.0, 1.0, 1.5],
           n_actions=4, hidden=3, lr=0.05, n_steps=20, seed=0)


@EXERCISE.check("07.train", points=2)
def train_matches_torch(train):
    """20 Adam steps (lr 0.05) on a toy batch with weights: the same losses and weights as
    torch.optim.Adam"""
    _check_train_against_torch(train, **TOY, what="a 4-3-4 network, weights [1, 0.5, 2, 1, "
                               "1.5], lr 0.05, 20 steps")


def _frozenlake_task():
    import gymnasium as gym

    from rlcourse import dp, mdp

    lake = gym.make("FrozenLake-v1")
    model = mdp.from_gymnasium(lake)
    policy = dp.value_iteration(model, 0.99, theta=1e-12).policy
    states = np.flatnonzero(~model.terminal)
    return lake, states, policy[states]


@EXERCISE.check("07.train", points=2)
def imitates_the_optimal_policy_of_the_slippery_lake(train):
    """trained on the lake's optimal actions, the network's greedy policy succeeds 70%+"""
    from rlcourse import tabular

    lake, states, best = _frozenlake_task()
    X = np.eye(16)[states]
    params, losses = _call_train(train, X, best, np.ones(len(states)), 4, 16, 0.05, 150, 0,
                                 "the lake's 11 states and optimal actions")
    pi, _ = _forward({k: np.asarray(v, float) for k, v in params.items()}, X)
    wrong = states[pi.argmax(axis=1) != best]
    expect(len(wrong) == 0 and losses[-1] < 0.1, f"after 150 steps the loss is "
           f"{number(losses[-1])} and the network disagrees with the optimal action in states "
           f"{wrong.tolist()}; a right network learns all 11 (loss below 0.1)")
    policy = np.zeros(16, dtype=int)
    policy[states] = pi.argmax(axis=1)
    rate = tabular.evaluate(lake, policy, 10_000, seed=7).success_rate
    expect(rate >= 0.70, f"the network's greedy policy reaches the goal in {rate:.1%} of "
           "10,000 episodes, expected at least 70%")


@EXERCISE.check("07.train", points=2, hidden=True)
def train_other_batches(train):
    """other data, REINFORCE weights, sizes and seeds, against torch"""
    rng = np.random.default_rng(76)
    X = rng.normal(size=(6, 3))
    _check_train_against_torch(train, X, rng.integers(2, size=6).tolist(),
                               rng.normal(size=6).tolist(), 2, 5, 0.03, 15, 9,
                               "a 3-5-2 network with REINFORCE weights")
