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


def gradient_one_number_for_b(W, b, s, a, R):  # the conversation's claim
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
