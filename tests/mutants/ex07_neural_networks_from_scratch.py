"""Wrong and right answers to exercise 07 (a network from scratch); see tests/mutants/__init__.py."""

import numpy as np


# --- softmax -----------------------------------------------------------------------------------

def softmax_right(z):  # log-sum-exp, then exp
    z = np.asarray(z, dtype=float)
    m = z.max(axis=-1, keepdims=True)
    log_norm = m + np.log(np.exp(z - m).sum(axis=-1, keepdims=True))
    return np.exp(z - log_norm)


def softmax_naive(z):
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


def softmax_minus_min(z):  # overflows on a wide spread
    e = np.exp(z - np.min(z, axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def softmax_global_max(z):  # one max for the whole batch: small rows underflow to 0/0
    e = np.exp(z - np.max(z))
    return e / e.sum(axis=-1, keepdims=True)


def softmax_sum_over_everything(z):  # 1-D is right, a batch is divided by the total
    e = np.exp(z - np.max(z, axis=-1, keepdims=True))
    return e / e.sum()


def softmax_in_place(z):  # z -= max changes the caller's array
    z -= np.max(z, axis=-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


def softmax_no_keepdims(z):  # (N, k) / (N,) broadcasts wrongly (or fails) for a batch
    e = np.exp(z - np.max(z, axis=-1, keepdims=True))
    return e / e.sum(axis=-1)


def softmax_of_minus_z(z):
    e = np.exp(-z + np.max(z, axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


# --- reinforce_gradient ------------------------------------------------------------------------

def _sm(z):
    e = np.exp(z - z.max())
    return e / e.sum()


def gradient_right(W, b, s, a, R):  # d log pi / dz first, then the chain rule by broadcasting
    pi = _sm(s @ W + b)
    dlogpi = -pi
    dlogpi[a] += 1.0
    g = -R * dlogpi
    return s[:, None] * g[None, :], g


def gradient_sign(W, b, s, a, R):
    g = R * (np.eye(len(b))[a] - _sm(s @ W + b))
    return np.outer(s, g), g


def gradient_transposed(W, b, s, a, R):
    g = R * (_sm(s @ W + b) - np.eye(len(b))[a])
    return np.outer(g, s), g


def gradient_no_return(W, b, s, a, R):
    g = _sm(s @ W + b) - np.eye(len(b))[a]
    return np.outer(s, g), g


def gradient_one_number_for_b(W, b, s, a, R):  # a claim students make
    g = R * (_sm(s @ W + b) - np.eye(len(b))[a])
    return np.outer(s, g), np.full(len(b), g[a])


def gradient_forgets_pi(W, b, s, a, R):  # only the chosen logit
    g = -R * np.eye(len(b))[a]
    return np.outer(s, g), g


def gradient_without_bias_in_logits(W, b, s, a, R):
    g = R * (_sm(s @ W) - np.eye(len(b))[a])
    return np.outer(s, g), g


# --- adam_step ---------------------------------------------------------------------------------

def adam_right(theta, g, m, v, t, lr=0.1, beta1=0.9, beta2=0.999, eps=1e-8):  # torch's order
    m = m + (1 - beta1) * (g - m)
    v = v + (1 - beta2) * (g * g - v)
    step = lr / (1 - beta1**t)
    denom = np.sqrt(v) / np.sqrt(1 - beta2**t) + eps
    return theta - step * m / denom, m, v


def adam_no_bias_correction(theta, g, m, v, t, lr=0.1, beta1=0.9, beta2=0.999, eps=1e-8):
    m = beta1 * m + (1 - beta1) * g
    v = beta2 * v + (1 - beta2) * g**2
    return theta - lr * m / (np.sqrt(v) + eps), m, v


def adam_ascends(theta, g, m, v, t, lr=0.1, beta1=0.9, beta2=0.999, eps=1e-8):
    m = beta1 * m + (1 - beta1) * g
    v = beta2 * v + (1 - beta2) * g**2
    return theta + lr * (m / (1 - beta1**t)) / (np.sqrt(v / (1 - beta2**t)) + eps), m, v


def adam_v_not_squared(theta, g, m, v, t, lr=0.1, beta1=0.9, beta2=0.999, eps=1e-8):
    m = beta1 * m + (1 - beta1) * g
    v = beta2 * v + (1 - beta2) * np.abs(g)
    return theta - lr * (m / (1 - beta1**t)) / (np.sqrt(v / (1 - beta2**t)) + eps), m, v


def adam_betas_swapped(theta, g, m, v, t, lr=0.1, beta1=0.9, beta2=0.999, eps=1e-8):
    m = (1 - beta1) * m + beta1 * g
    v = (1 - beta2) * v + beta2 * g**2
    return theta - lr * (m / (1 - beta1**t)) / (np.sqrt(v / (1 - beta2**t)) + eps), m, v


def adam_returns_old_moments(theta, g, m, v, t, lr=0.1, beta1=0.9, beta2=0.999, eps=1e-8):
    m2 = beta1 * m + (1 - beta1) * g
    v2 = beta2 * v + (1 - beta2) * g**2
    return theta - lr * (m2 / (1 - beta1**t)) / (np.sqrt(v2 / (1 - beta2**t)) + eps), m, v


def adam_eps_inside_sqrt(theta, g, m, v, t, lr=0.1, beta1=0.9, beta2=0.999, eps=1e-8):
    m = beta1 * m + (1 - beta1) * g
    v = beta2 * v + (1 - beta2) * g**2
    return theta - lr * (m / (1 - beta1**t)) / np.sqrt(v / (1 - beta2**t) + 1e-3), m, v


# --- forward, backward, train ------------------------------------------------------------------

def _softmax(z):
    e = np.exp(z - z.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def forward_right(params, X):  # einsum
    h = np.tanh(np.einsum("ni,ih->nh", X, params["W1"]) + params["b1"])
    return _softmax(np.einsum("nh,ha->na", h, params["W2"]) + params["b2"]), h


def forward_no_tanh(params, X):
    h = X @ params["W1"] + params["b1"]
    return _softmax(h @ params["W2"] + params["b2"]), h


def forward_relu(params, X):
    h = np.maximum(X @ params["W1"] + params["b1"], 0.0)
    return _softmax(h @ params["W2"] + params["b2"]), h


def forward_softmax_over_batch(params, X):  # axis 0: each action sums to 1 over the batch
    h = np.tanh(X @ params["W1"] + params["b1"])
    z = h @ params["W2"] + params["b2"]
    e = np.exp(z - z.max(axis=0, keepdims=True))
    return e / e.sum(axis=0, keepdims=True), h


def forward_logits(params, X):  # returns the logits, not probabilities
    h = np.tanh(X @ params["W1"] + params["b1"])
    return h @ params["W2"] + params["b2"], h


def forward_forgets_b2(params, X):
    h = np.tanh(X @ params["W1"] + params["b1"])
    return _softmax(h @ params["W2"]), h


def forward_swapped_pair(params, X):
    h = np.tanh(X @ params["W1"] + params["b1"])
    return h, _softmax(h @ params["W2"] + params["b2"])


def _backward(params, X, h, pi, actions, weights, *, mean=True, tanh_grad=True, row_weights=True,
              sign=1.0, use_weights=True, one_minus_h=False):
    N = len(actions)
    dz = pi.copy()
    dz[np.arange(N), actions] -= 1.0
    if use_weights:
        dz = dz * (weights[:, None] if row_weights else weights)
    if mean:
        dz = dz / N
    dz = sign * dz
    dh = dz @ params["W2"].T
    if tanh_grad:
        da = dh * ((1.0 - h) if one_minus_h else (1.0 - h**2))
    else:
        da = dh
    return {"W2": h.T @ dz, "b2": dz.sum(axis=0), "W1": X.T @ da, "b1": da.sum(axis=0)}


def backward_right(params, X, h, pi, actions, weights):  # one-hot matrix and einsum
    onehot = np.eye(pi.shape[1])[actions]
    dz = (pi - onehot) * weights.reshape(-1, 1) / len(actions)
    da = (dz @ params["W2"].T) * (1 - np.tanh(np.arctanh(np.clip(h, -1 + 1e-15, 1 - 1e-15)))**2)
    return {"W1": np.einsum("ni,nh->ih", X, da), "b1": da.sum(0),
            "W2": np.einsum("nh,na->ha", h, dz), "b2": dz.sum(0)}


def backward_sum_not_mean(*args):
    return _backward(*args, mean=False)


def backward_no_tanh_derivative(*args):
    return _backward(*args, tanh_grad=False)


def backward_weights_broadcast_on_columns(*args):  # (N,) against (N, k)
    return _backward(*args, row_weights=False)


def backward_wrong_sign(*args):
    return _backward(*args, sign=-1.0)


def backward_ignores_weights(*args):
    return _backward(*args, use_weights=False)


def backward_one_minus_h(*args):
    return _backward(*args, one_minus_h=True)


def _init(n_in, hidden, n_out, seed):
    rng = np.random.default_rng(seed)
    return {"W1": rng.normal(0.0, 1.0 / np.sqrt(n_in), (n_in, hidden)), "b1": np.zeros(hidden),
            "W2": rng.normal(0.0, 1.0 / np.sqrt(hidden), (hidden, n_out)), "b2": np.zeros(n_out)}


def _adam(theta, g, m, v, t, lr):
    m = 0.9 * m + 0.1 * g
    v = 0.999 * v + 0.001 * g**2
    return theta - lr * (m / (1 - 0.9**t)) / (np.sqrt(v / (1 - 0.999**t)) + 1e-8), m, v


def _loss(pi, actions, weights):
    return -np.mean(weights * np.log(pi[np.arange(len(actions)), actions]))


def _train(X, actions, weights, n_actions, hidden, lr, n_steps, seed, *, sgd=False,
           t_from_zero_plus=1, shared_state=False, loss_after=False, init=None, fixed_t=False):
    params = (init or _init)(X.shape[1], hidden, n_actions, seed)
    m = {k: np.zeros_like(p) for k, p in params.items()}
    v = {k: np.zeros_like(p) for k, p in params.items()}
    losses = []
    for step in range(n_steps):
        t = 1 if fixed_t else step + t_from_zero_plus
        pi, h = _forward_ref(params, X)
        if not loss_after:
            losses.append(_loss(pi, actions, weights))
        grads = _backward(params, X, h, pi, actions, weights)
        for k in params:
            if sgd:
                params[k] = params[k] - lr * grads[k]
            elif shared_state:  # one m and v for every parameter: restarts each time
                params[k], _, _ = _adam(params[k], grads[k], 0 * grads[k], 0 * grads[k], t, lr)
            else:
                params[k], m[k], v[k] = _adam(params[k], grads[k], m[k], v[k], t, lr)
        if loss_after:
            losses.append(_loss(_forward_ref(params, X)[0], actions, weights))
    return params, np.array(losses)


def _forward_ref(params, X):
    h = np.tanh(X @ params["W1"] + params["b1"])
    return _softmax(h @ params["W2"] + params["b2"]), h


def train_right(X, actions, weights, n_actions, hidden, lr, n_steps, seed):
    """Another way: parameters, moments and gradients as lists in a fixed order."""
    p = _init(X.shape[1], hidden, n_actions, seed)
    keys = ["W1", "b1", "W2", "b2"]
    theta = [p[k] for k in keys]
    m = [np.zeros_like(x) for x in theta]
    v = [np.zeros_like(x) for x in theta]
    losses = np.zeros(n_steps)
    for t in range(1, n_steps + 1):
        current = dict(zip(keys, theta))
        pi, h = forward_right(current, X)
        losses[t - 1] = _loss(pi, actions, weights)
        g = backward_right(current, X, h, pi, actions, weights)
        for i, k in enumerate(keys):
            theta[i], m[i], v[i] = adam_right(theta[i], g[k], m[i], v[i], t, lr=lr)
    return dict(zip(keys, theta)), losses


def train_the_mutants_way(*args):
    return _train(*args)


def train_sgd(*args):
    return _train(*args, sgd=True)


def train_t_fixed_at_one(*args):
    return _train(*args, fixed_t=True)


def train_fresh_moments_every_step(*args):
    return _train(*args, shared_state=True)


def train_loss_after_the_step(*args):  # off by one: the losses are one step late
    return _train(*args, loss_after=True)


def train_global_rng_init(*args):
    def init(n_in, hidden, n_out, seed):
        return {"W1": np.random.normal(0, 1 / np.sqrt(n_in), (n_in, hidden)),
                "b1": np.zeros(hidden),
                "W2": np.random.normal(0, 1 / np.sqrt(hidden), (hidden, n_out)),
                "b2": np.zeros(n_out)}
    return _train(*args, init=init)


def train_w2_drawn_first(*args):
    def init(n_in, hidden, n_out, seed):
        rng = np.random.default_rng(seed)
        W2 = rng.normal(0.0, 1.0 / np.sqrt(hidden), (hidden, n_out))
        W1 = rng.normal(0.0, 1.0 / np.sqrt(n_in), (n_in, hidden))
        return {"W1": W1, "b1": np.zeros(hidden), "W2": W2, "b2": np.zeros(n_out)}
    return _train(*args, init=init)


WRONG = [
    ("07.softmax", "no max subtracted", softmax_naive),
    ("07.softmax", "subtracts the minimum", softmax_minus_min),
    ("07.softmax", "one max for the whole batch", softmax_global_max),
    ("07.softmax", "divides by the sum of the whole batch", softmax_sum_over_everything),
    ("07.softmax", "changes the logits in place", softmax_in_place),
    ("07.softmax", "sum without keepdims", softmax_no_keepdims),
    ("07.softmax", "softmax of -z", softmax_of_minus_z),
    ("07.reinforce_gradient", "wrong sign", gradient_sign),
    ("07.reinforce_gradient", "dW transposed", gradient_transposed),
    ("07.reinforce_gradient", "forgets R", gradient_no_return),
    ("07.reinforce_gradient", "one number for every entry of db", gradient_one_number_for_b),
    ("07.reinforce_gradient", "forgets the pi term", gradient_forgets_pi),
    ("07.reinforce_gradient", "logits without the bias", gradient_without_bias_in_logits),
    ("07.adam_step", "no bias correction", adam_no_bias_correction),
    ("07.adam_step", "steps uphill", adam_ascends),
    ("07.adam_step", "|g| instead of g**2", adam_v_not_squared),
    ("07.adam_step", "beta and 1 - beta swapped", adam_betas_swapped),
    ("07.adam_step", "returns the old moments", adam_returns_old_moments),
    ("07.adam_step", "a large eps inside the square root", adam_eps_inside_sqrt),
    ("07.forward", "no tanh", forward_no_tanh),
    ("07.forward", "relu instead of tanh", forward_relu),
    ("07.forward", "softmax over the batch axis", forward_softmax_over_batch),
    ("07.forward", "returns logits", forward_logits),
    ("07.forward", "forgets b2", forward_forgets_b2),
    ("07.forward", "returns (h, pi)", forward_swapped_pair),
    ("07.backward", "sum instead of mean", backward_sum_not_mean),
    ("07.backward", "no tanh derivative", backward_no_tanh_derivative),
    ("07.backward", "(N,) weights broadcast along the actions", backward_weights_broadcast_on_columns),
    ("07.backward", "wrong sign", backward_wrong_sign),
    ("07.backward", "ignores the weights", backward_ignores_weights),
    ("07.backward", "1 - h instead of 1 - h**2", backward_one_minus_h),
    ("07.train", "plain SGD", train_sgd),
    ("07.train", "Adam's t stuck at 1", train_t_fixed_at_one),
    ("07.train", "fresh moments every step", train_fresh_moments_every_step),
    ("07.train", "loss recorded after the step", train_loss_after_the_step),
    ("07.train", "np.random for the initial weights", train_global_rng_init),
    ("07.train", "W2 drawn before W1", train_w2_drawn_first),
]

RIGHT = [
    ("07.softmax", "log-sum-exp", softmax_right),
    ("07.reinforce_gradient", "d log pi first, broadcasting", gradient_right),
    ("07.adam_step", "torch's order of operations", adam_right),
    ("07.forward", "einsum", forward_right),
    ("07.backward", "one-hot matrix, einsum, reshape(-1, 1)", backward_right),
    ("07.train", "lists in a fixed order", train_right),
    ("07.train", "the mutants' own loop without mistakes", train_the_mutants_way),
]


# --- more first attempts, written from the exercise text alone ---------------------------------

def softmax_max_over_columns(z):  # axis=0: each column's max, fine for 1-D only
    z = np.asarray(z, dtype=float)
    e = np.exp(z - np.max(z, axis=0, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def softmax_minus_mean(z):  # the mean subtracted: [-1000, 0, 1000] still overflows
    z = np.asarray(z, dtype=float)
    e = np.exp(z - np.mean(z, axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def softmax_clipped_logits(z):  # clipping instead of shifting
    e = np.exp(np.clip(np.asarray(z, dtype=float), -50, 50))
    return e / e.sum(axis=-1, keepdims=True)


def softmax_unshifted_denominator(z):  # the shift only in the numerator
    z = np.asarray(z, dtype=float)
    return np.exp(z - np.max(z, axis=-1, keepdims=True)) / np.exp(z).sum(axis=-1, keepdims=True)


def softmax_divided_by_the_max(z):  # z / max instead of z - max
    z = np.asarray(z, dtype=float)
    e = np.exp(z / np.abs(z).max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def gradient_minus_one_everywhere(W, b, s, a, R):  # pi - 1 instead of pi - onehot(a)
    g = R * (_sm(s @ W + b) - 1.0)
    return np.outer(s, g), g


def gradient_of_pi_not_log_pi(W, b, s, a, R):  # d pi[a] / dz: forgets the log
    pi = _sm(s @ W + b)
    g = -R * pi[a] * (np.eye(len(b))[a] - pi)
    return np.outer(s, g), g


def gradient_onehot_of_the_greedy_action(W, b, s, a, R):
    pi = _sm(s @ W + b)
    g = R * (pi - np.eye(len(b))[np.argmax(pi)])
    return np.outer(s, g), g


def gradient_only_the_chosen_entry(W, b, s, a, R):  # R (pi[a] - 1) at a, 0 elsewhere
    pi = _sm(s @ W + b)
    g = np.zeros(len(b))
    g[a] = R * (pi[a] - 1.0)
    return np.outer(s, g), g


def gradient_dw_times_w(W, b, s, a, R):  # dW = W * dz (the weights, not the input)
    g = R * (_sm(s @ W + b) - np.eye(len(b))[a])
    return W * g[None, :], g


def adam_uses_g_not_m(theta, g, m, v, t, lr=0.1, beta1=0.9, beta2=0.999, eps=1e-8):
    m = beta1 * m + (1 - beta1) * g
    v = beta2 * v + (1 - beta2) * g**2
    return theta - lr * g / (np.sqrt(v / (1 - beta2**t)) + eps), m, v


def adam_returns_corrected_moments(theta, g, m, v, t, lr=0.1, beta1=0.9, beta2=0.999, eps=1e-8):
    m = (beta1 * m + (1 - beta1) * g) / (1 - beta1**t)  # m_hat kept as the new m
    v = (beta2 * v + (1 - beta2) * g**2) / (1 - beta2**t)
    return theta - lr * m / (np.sqrt(v) + eps), m, v


def adam_no_sqrt(theta, g, m, v, t, lr=0.1, beta1=0.9, beta2=0.999, eps=1e-8):
    m = beta1 * m + (1 - beta1) * g
    v = beta2 * v + (1 - beta2) * g**2
    return theta - lr * (m / (1 - beta1**t)) / (v / (1 - beta2**t) + eps), m, v


def adam_beta1_for_both(theta, g, m, v, t, lr=0.1, beta1=0.9, beta2=0.999, eps=1e-8):
    m = beta1 * m + (1 - beta1) * g
    v = beta1 * v + (1 - beta1) * g**2
    return theta - lr * (m / (1 - beta1**t)) / (np.sqrt(v / (1 - beta1**t)) + eps), m, v


def adam_corrections_swapped(theta, g, m, v, t, lr=0.1, beta1=0.9, beta2=0.999, eps=1e-8):
    m = beta1 * m + (1 - beta1) * g
    v = beta2 * v + (1 - beta2) * g**2
    return theta - lr * (m / (1 - beta2**t)) / (np.sqrt(v / (1 - beta1**t)) + eps), m, v


def forward_sigmoid(params, X):
    h = 1.0 / (1.0 + np.exp(-(X @ params["W1"] + params["b1"])))
    return _softmax(h @ params["W2"] + params["b2"]), h


def forward_tanh_on_the_logits_too(params, X):
    h = np.tanh(X @ params["W1"] + params["b1"])
    return _softmax(np.tanh(h @ params["W2"] + params["b2"])), h


def forward_forgets_b1(params, X):
    h = np.tanh(X @ params["W1"])
    return _softmax(h @ params["W2"] + params["b2"]), h


def forward_returns_the_preactivation(params, X):  # pi right, h before the tanh
    a = X @ params["W1"] + params["b1"]
    return _softmax(np.tanh(a) @ params["W2"] + params["b2"]), a


def backward_mean_for_the_biases(params, X, h, pi, actions, weights):  # db = dz.mean: 1/N twice
    grads = _backward(params, X, h, pi, actions, weights)
    N = len(actions)
    grads["b2"], grads["b1"] = grads["b2"] / N, grads["b1"] / N
    return grads


def backward_w2_not_transposed(params, X, h, pi, actions, weights):  # dh = dz @ W2
    N = len(actions)
    dz = pi.copy()
    dz[np.arange(N), actions] -= 1.0
    dz = dz * weights[:, None] / N
    da = (dz @ params["W2"]) * (1.0 - h**2)
    return {"W2": h.T @ dz, "b2": dz.sum(axis=0), "W1": X.T @ da, "b1": da.sum(axis=0)}


def backward_tanh_applied_again(params, X, h, pi, actions, weights):  # 1 - tanh(h)**2
    N = len(actions)
    dz = pi.copy()
    dz[np.arange(N), actions] -= 1.0
    dz = dz * weights[:, None] / N
    da = (dz @ params["W2"].T) * (1.0 - np.tanh(h)**2)
    return {"W2": h.T @ dz, "b2": dz.sum(axis=0), "W1": X.T @ da, "b1": da.sum(axis=0)}


def backward_db1_before_the_tanh_derivative(params, X, h, pi, actions, weights):
    grads = _backward(params, X, h, pi, actions, weights)
    N = len(actions)
    dz = pi.copy()
    dz[np.arange(N), actions] -= 1.0
    grads["b1"] = (dz * weights[:, None] / N @ params["W2"].T).sum(axis=0)
    return grads


def train_forgets_lr(X, actions, weights, n_actions, hidden, lr, n_steps, seed):
    """adam_step's default lr = 0.1 whatever lr is asked for."""
    return _train(X, actions, weights, n_actions, hidden, 0.1, n_steps, seed)


def train_t_from_zero(*args):  # t = 0, 1, ...: the first bias correction divides by zero
    with np.errstate(divide="ignore", invalid="ignore"):
        return _train(*args, t_from_zero_plus=0)


def train_unit_variance_init(*args):
    def init(n_in, hidden, n_out, seed):
        rng = np.random.default_rng(seed)
        return {"W1": rng.normal(0.0, 1.0, (n_in, hidden)), "b1": np.zeros(hidden),
                "W2": rng.normal(0.0, 1.0, (hidden, n_out)), "b2": np.zeros(n_out)}
    return _train(*args, init=init)


def train_one_step_short(X, actions, weights, n_actions, hidden, lr, n_steps, seed):
    """range(1, n_steps): one loss too few"""
    return _train(X, actions, weights, n_actions, hidden, lr, n_steps - 1, seed)


def train_generator_per_layer(*args):  # default_rng(seed) again for W2: the same draws
    def init(n_in, hidden, n_out, seed):
        W1 = np.random.default_rng(seed).normal(0.0, 1.0 / np.sqrt(n_in), (n_in, hidden))
        W2 = np.random.default_rng(seed).normal(0.0, 1.0 / np.sqrt(hidden), (hidden, n_out))
        return {"W1": W1, "b1": np.zeros(hidden), "W2": W2, "b2": np.zeros(n_out)}
    return _train(*args, init=init)


def train_ignores_weights(X, actions, weights, n_actions, hidden, lr, n_steps, seed):
    return _train(X, actions, np.ones(len(actions)), n_actions, hidden, lr, n_steps, seed)


WRONG += [
    ("07.softmax", "max over axis 0", softmax_max_over_columns),
    ("07.softmax", "subtracts the mean", softmax_minus_mean),
    ("07.softmax", "clips the logits to [-50, 50]", softmax_clipped_logits),
    ("07.softmax", "the shift in the numerator only", softmax_unshifted_denominator),
    ("07.softmax", "divides by the largest |z|", softmax_divided_by_the_max),
    ("07.reinforce_gradient", "pi - 1 instead of pi - onehot", gradient_minus_one_everywhere),
    ("07.reinforce_gradient", "the gradient of pi[a], not of log pi[a]", gradient_of_pi_not_log_pi),
    ("07.reinforce_gradient", "onehot of the greedy action", gradient_onehot_of_the_greedy_action),
    ("07.reinforce_gradient", "only the chosen action's entry", gradient_only_the_chosen_entry),
    ("07.reinforce_gradient", "dW = W * dz", gradient_dw_times_w),
    ("07.adam_step", "g in the step instead of m_hat", adam_uses_g_not_m),
    ("07.adam_step", "returns the bias-corrected moments", adam_returns_corrected_moments),
    ("07.adam_step", "no square root", adam_no_sqrt),
    ("07.adam_step", "beta1 for v too", adam_beta1_for_both),
    ("07.adam_step", "the two bias corrections swapped", adam_corrections_swapped),
    ("07.forward", "sigmoid instead of tanh", forward_sigmoid),
    ("07.forward", "tanh on the logits too", forward_tanh_on_the_logits_too),
    ("07.forward", "forgets b1", forward_forgets_b1),
    ("07.forward", "returns the hidden layer before the tanh", forward_returns_the_preactivation),
    ("07.backward", "the biases' gradients divided by N again", backward_mean_for_the_biases),
    ("07.backward", "dh = dz @ W2, not W2.T", backward_w2_not_transposed),
    ("07.backward", "1 - tanh(h)**2: the tanh applied twice", backward_tanh_applied_again),
    ("07.backward", "db1 before the tanh derivative", backward_db1_before_the_tanh_derivative),
    ("07.train", "adam_step's default lr", train_forgets_lr),
    ("07.train", "t counts from 0", train_t_from_zero),
    ("07.train", "unit-variance initial weights", train_unit_variance_init),
    ("07.train", "one step too few", train_one_step_short),
    ("07.train", "a new generator for each layer", train_generator_per_layer),
    ("07.train", "ignores the weights", train_ignores_weights),
]
