"""A gradient step of a small ReLU network written out by hand: backpropagation, clipping
by the global gradient norm, and Adam, without autograd or ``torch.optim``.

Why it exists: DQN's CartPole network (4 -> 64 -> 64 -> 2, batches of 64) needs about
0.2 million multiply-adds per update, which a CPU does in microseconds, yet
``loss.backward()``, ``clip_grad_norm_`` and ``torch.optim.Adam.step()`` take most of a
millisecond: autograd builds and walks a graph, the optimizer makes a dozen calls per
parameter tensor. `MLPAdam` does the same floating-point operations in the same order
(the backward formulas autograd uses for ``linear`` and ``relu``, the clipping of
``clip_grad_norm_(foreach=True)``, the update of ``Adam(foreach=True)``) on one flat buffer
holding every parameter and one holding every gradient, so its numbers are autograd's
bit for bit (``tests/test_backprop.py`` compares them over thousands of updates) in about
a third of the time.

Backpropagation through one layer y = relu(z), z = x W^T + b, given g = dL/dy (the chain
rule; Goodfellow, Bengio & Courville 2016, "Deep Learning", section 6.5.4):

    dL/dz = g * [y > 0]
    dL/dW = (dL/dz)^T x,    dL/db = sum over the batch of dL/dz,    dL/dx = (dL/dz) W

Adam (Kingma & Ba 2015, Algorithm 1), with gradient g_t and step t:

    m_t = beta1 m_{t-1} + (1 - beta1) g_t,      v_t = beta2 v_{t-1} + (1 - beta2) g_t^2
    theta_t = theta_{t-1} - lr / (1 - beta1^t) * m_t / (sqrt(v_t / (1 - beta2^t)) + eps)
"""

import contextlib

import torch
import torch.nn.functional as F
from torch import nn

# the losses and autograd's own backward functions, called without their Python wrappers
# (F.smooth_l1_loss's checks cost twice its arithmetic on a batch of 64)
_huber = torch._C._nn.smooth_l1_loss
_mse = torch._C._nn.mse_loss
_huber_backward = torch.ops.aten.smooth_l1_loss_backward.default
_mse_backward = torch.ops.aten.mse_loss_backward.default
_relu_backward = torch.ops.aten.threshold_backward.default
_MEAN = 1                     # torch's code for reduction="mean" in those functions
_ONE = torch.ones(())         # dL/dL, where backpropagation starts


def loss_and_gradient(prediction, target, loss: str = "huber"):
    """The mean loss between `prediction` and `target` and its gradient dL/dprediction.

    "huber" is ``F.smooth_l1_loss`` (beta 1: quadratic within 1 of the target, linear
    beyond), "mse" ``F.mse_loss``; the gradient is what autograd computes for them.
    """
    if loss == "huber":
        return (_huber(prediction, target, _MEAN, 1.0),
                _huber_backward(_ONE, prediction, target, _MEAN, 1.0))
    if loss == "mse":
        return _mse(prediction, target, _MEAN), _mse_backward(_ONE, prediction, target, _MEAN)
    raise ValueError(f"loss must be 'huber' or 'mse', got {loss!r}")


# the smallest positive float32 (1.4e-45, a denormal), made from its bits
_DENORMAL = torch.tensor([1], dtype=torch.int32).view(torch.float32)


@contextlib.contextmanager
def update_mode():
    """Where updates run fastest: autograd's bookkeeping off (``torch.inference_mode``) and
    denormal numbers flushed to zero (``torch.set_flush_denormal``), the setting restored
    on the way out.

    Adam's running mean m of a weight whose gradient is 0 (a dead ReLU unit) decays by 0.9
    an update and soon falls below 1.2e-38 (denormal numbers, on which a CPU is slow: with a
    third of m there, as in DQN's CartPole network after 20,000 steps, Adam's element-wise
    operations take about twice as long). Flushing it changes no weight: the step it
    makes, lr * m / (sqrt(v) + eps), is below 1e-32, far under half a unit in the last
    place of any weight above 1e-24.
    """
    flushing = bool(_DENORMAL.mul(1.0) == 0)
    torch.set_flush_denormal(True)
    try:
        with torch.inference_mode():
            yield
    finally:
        torch.set_flush_denormal(flushing)


def linear_layers(net: nn.Sequential) -> list:
    """The (weight, bias) pairs of `net`'s Linear layers; `net` must be Linear,
    (ReLU, Linear)*, nothing else (`nets.mlp` without an output activation)."""
    modules = list(net)
    kinds = [type(module) for module in modules]
    expected = [nn.Linear] + [nn.ReLU, nn.Linear] * ((len(modules) - 1) // 2)
    if kinds != expected or any(module.bias is None for module in modules[::2]):
        raise TypeError("MLPAdam needs a network of Linear layers (with biases) and ReLUs "
                        "between them, as rlcourse.deep.nets.mlp builds it; got "
                        + " -> ".join(kind.__name__ for kind in kinds))
    return [(module.weight, module.bias) for module in modules[::2]]


def forward(layers, x, keep_activations: bool = False):
    """The output of the ReLU network of `layers` (`linear_layers`) for the batch `x`:
    ``net(x)``'s operations without the module calls around them. With
    `keep_activations`, also the input of every layer, which `MLPAdam.backward` needs.
    No autograd graph is recorded when the parameters do not require gradients (those of
    an `MLPAdam`'s network) or under ``torch.no_grad()``."""
    activations = [x]
    for weight, bias in layers[:-1]:
        x = torch.relu(F.linear(x, weight, bias))
        activations.append(x)
    weight, bias = layers[-1]
    out = F.linear(x, weight, bias)
    return (out, activations) if keep_activations else out


class MLPAdam:
    """Adam on the parameters of `net` (an `nets.mlp` of Linear and ReLU layers), with the
    gradients computed by `backward` instead of autograd.

    The parameters of `net` become views of one flat buffer (`net` keeps working as a
    module: its forward pass, ``state_dict`` and ``load_state_dict`` see the same numbers)
    and stop requiring gradients: autograd has nothing left to do for them.
    `state_dict` / `load_state_dict` use ``torch.optim.Adam``'s layout, so checkpoints of
    either can be read by the other. Hyperparameters as in ``torch.optim.Adam``, plus
    `max_grad_norm` (None: no clipping).
    """

    def __init__(self, net: nn.Sequential, lr: float, betas=(0.9, 0.999), eps: float = 1e-8,
                 max_grad_norm=None):
        self.layers = linear_layers(net)
        self.lr, self.betas, self.eps, self.max_grad_norm = lr, tuple(betas), eps, max_grad_norm
        net.requires_grad_(False)
        parameters = [p for layer in self.layers for p in layer]
        size, dtype = sum(p.numel() for p in parameters), parameters[0].dtype
        self.flat = torch.empty(size, dtype=dtype)
        self.flat_grad = torch.zeros(size, dtype=dtype)
        self.exp_avg = torch.zeros(size, dtype=dtype)      # m, Adam's first moment
        self.exp_avg_sq = torch.zeros(size, dtype=dtype)   # v, its second moment
        self.steps = 0                             # t
        self.parameters, self.grads, self._slices = [], [], []
        start = 0
        with torch.no_grad():
            for p in parameters:
                end = start + p.numel()
                self.flat[start:end].copy_(p.reshape(-1))
                p.data = self.flat[start:end].view_as(p)
                self.parameters.append(p)
                self.grads.append(self.flat_grad[start:end].view_as(p))
                self._slices.append(slice(start, end))
                start = end

    # -- the forward and backward passes ----------------------------------------------------

    def forward(self, x):
        """The network's output for the batch `x`, and the activations `backward` needs."""
        return forward(self.layers, x, keep_activations=True)

    def backward(self, grad_output, activations):
        """dL/dtheta into the gradient buffer from dL/d(output), layer by layer backwards."""
        grad = grad_output                                   # dL/dz of the last layer
        grads = iter(reversed(self.grads))
        for i in range(len(self.layers) - 1, -1, -1):
            grad_bias, grad_weight = next(grads), next(grads)
            torch.mm(grad.t(), activations[i], out=grad_weight)   # dL/dW = (dL/dz)^T x
            torch.sum(grad, 0, out=grad_bias)                      # dL/db = sum of dL/dz
            if i > 0:                                              # dL/dz below: relu's gate
                grad = _relu_backward(grad.mm(self.layers[i][0]), activations[i], 0)

    # -- the update ---------------------------------------------------------------------------

    def clip_grad_norm(self):
        """Scale the gradient so that its global L2 norm is at most `max_grad_norm`."""
        norms = torch._foreach_norm(self.grads, 2.0)        # per tensor, then their norm
        total = torch.linalg.vector_norm(torch.stack(norms), 2.0)
        # max_norm / (total + 1e-6), clamped at 1, as clip_grad_norm_ computes it
        coefficient = (total + 1e-6).reciprocal_().mul_(self.max_grad_norm).clamp_(max=1.0)
        self.flat_grad.mul_(coefficient)
        return total

    def adam_step(self):
        """One Adam step (Kingma & Ba 2015, Algorithm 1) on every parameter at once."""
        beta1, beta2 = self.betas
        self.steps += 1
        g = self.flat_grad
        self.exp_avg.lerp_(g, 1 - beta1)                     # m <- beta1 m + (1 - beta1) g
        self.exp_avg_sq.mul_(beta2).addcmul_(g, g, value=1 - beta2)   # v <- ... g^2
        bias_correction1 = 1 - beta1 ** float(self.steps)
        bias_correction2 = 1 - beta2 ** float(self.steps)
        denominator = self.exp_avg_sq.sqrt().div_(bias_correction2 ** 0.5).add_(self.eps)
        self.flat.addcdiv_(self.exp_avg, denominator, value=-(self.lr / bias_correction1))

    def step(self, grad_output, activations):
        """Backpropagate dL/d(output), clip the gradient if asked, one Adam step."""
        self.backward(grad_output, activations)
        if self.max_grad_norm is not None:
            self.clip_grad_norm()
        self.adam_step()

    # -- checkpoints, in torch.optim.Adam's layout ---------------------------------------------

    def state_dict(self) -> dict:
        """The optimizer state as ``torch.optim.Adam(..., foreach=True).state_dict()``."""
        state = {}
        if self.steps:
            state = {i: {"step": torch.tensor(float(self.steps)),
                         "exp_avg": self.exp_avg[part].view_as(p).clone(),
                         "exp_avg_sq": self.exp_avg_sq[part].view_as(p).clone()}
                     for i, (p, part) in enumerate(zip(self.parameters, self._slices))}
        group = dict(lr=self.lr, betas=self.betas, eps=self.eps, weight_decay=0,
                     amsgrad=False, maximize=False, foreach=True, capturable=False,
                     differentiable=False, fused=None, decoupled_weight_decay=False,
                     params=list(range(len(self.parameters))))
        return {"state": state, "param_groups": [group]}

    def load_state_dict(self, state_dict: dict):
        """Read a `state_dict` (this class's or ``torch.optim.Adam``'s)."""
        state = state_dict["state"]
        if not state:
            self.steps = 0
            self.exp_avg.zero_()
            self.exp_avg_sq.zero_()
            return
        steps = {float(entry["step"]) for entry in state.values()}
        if len(state) != len(self.parameters) or len(steps) != 1:
            raise ValueError(f"optimizer state for {len(state)} parameter tensors at steps "
                             f"{sorted(steps)}; this network has {len(self.parameters)}, "
                             "all updated together")
        with torch.no_grad():
            for i, (p, part) in enumerate(zip(self.parameters, self._slices)):
                self.exp_avg[part].copy_(state[i]["exp_avg"].reshape(-1))
                self.exp_avg_sq[part].copy_(state[i]["exp_avg_sq"].reshape(-1))
        self.steps = int(steps.pop())
