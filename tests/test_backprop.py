"""MLPAdam (deep/backprop.py) against its oracle: autograd's loss.backward(), torch's
foreach clip_grad_norm_ and foreach Adam, bit for bit (DQN's shipped results depend on it)."""

import copy

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from rlcourse.deep import backprop
from rlcourse.deep.backprop import MLPAdam, forward, linear_layers, loss_and_gradient
from rlcourse.deep.nets import mlp


def _batches(sizes, batch, count, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (torch.from_numpy(rng.normal(size=(batch, sizes[0])).astype(np.float32)),
               torch.from_numpy(rng.integers(0, sizes[-1], size=(batch, 1))),
               torch.from_numpy((3 * rng.normal(size=batch)).astype(np.float32)))


def _autograd_run(net, sizes, batch, count, loss, max_grad_norm, lr=2.3e-3):
    """The textbook version: DQN's update as it was written with autograd and torch.optim."""
    optimizer = torch.optim.Adam(net.parameters(), lr=lr, foreach=True)
    losses = []
    for x, actions, targets in _batches(sizes, batch, count):
        q = net(x).gather(1, actions).squeeze(1)
        value = F.smooth_l1_loss(q, targets) if loss == "huber" else F.mse_loss(q, targets)
        optimizer.zero_grad()
        value.backward()
        if max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(net.parameters(), max_grad_norm, foreach=True)
        optimizer.step()
        losses.append(value.item())
    return losses, optimizer


def _by_hand_run(net, sizes, batch, count, loss, max_grad_norm, lr=2.3e-3, optimizer=None):
    optimizer = optimizer or MLPAdam(net, lr=lr, max_grad_norm=max_grad_norm)
    losses = []
    for x, actions, targets in _batches(sizes, batch, count):
        out, activations = optimizer.forward(x)
        q = out.gather(1, actions).squeeze(1)
        value, dloss_dq = loss_and_gradient(q, targets, loss)
        optimizer.step(torch.zeros_like(out).scatter_add_(1, actions, dloss_dq.unsqueeze(1)),
                       activations)
        losses.append(value.item())
    return losses, optimizer


@pytest.mark.parametrize("sizes, batch, loss, max_grad_norm", [
    ([4, 64, 64, 2], 64, "huber", 10.0),        # DQN's CartPole defaults
    ([4, 64, 64, 2], 1, "huber", 10.0),         # the no-replay ablation: batches of one
    ([16, 32, 4], 32, "mse", None),             # one hidden layer, no clipping
    ([25, 64, 64, 4], 64, "huber", 0.05),       # clipping active at every step
    ([7, 5], 8, "mse", 1.0),                    # no hidden layer
])
def test_mlp_adam_repeats_autograd_and_torch_adam_bit_for_bit(sizes, batch, loss, max_grad_norm):
    torch.manual_seed(0)
    reference = mlp(sizes)
    by_hand = copy.deepcopy(reference)
    expected, _ = _autograd_run(reference, sizes, batch, 300, loss, max_grad_norm)
    got, _ = _by_hand_run(by_hand, sizes, batch, 300, loss, max_grad_norm)
    assert got == expected
    for a, b in zip(reference.parameters(), by_hand.parameters()):
        assert torch.equal(a.detach(), b)


def test_clipping_is_active_in_the_clipped_case():
    """The 0.05 case above really clips (else it would not test the clipping)."""
    torch.manual_seed(0)
    net = mlp([25, 64, 64, 4])
    optimizer = MLPAdam(net, lr=1e-3, max_grad_norm=0.05)
    x, actions, targets = next(_batches([25, 64, 64, 4], 64, 1))
    out, activations = optimizer.forward(x)
    q = out.gather(1, actions).squeeze(1)
    _, dloss_dq = loss_and_gradient(q, targets)
    optimizer.backward(torch.zeros_like(out).scatter_add_(1, actions, dloss_dq.unsqueeze(1)),
                       activations)
    assert float(optimizer.clip_grad_norm()) > 0.05
    assert float(torch.linalg.vector_norm(optimizer.flat_grad)) == pytest.approx(0.05, rel=1e-5)


def test_the_network_still_works_as_a_module_and_sees_the_trained_numbers():
    torch.manual_seed(1)
    net = mlp([4, 8, 2])
    optimizer = MLPAdam(net, lr=1e-2)
    _by_hand_run(net, [4, 8, 2], 16, 5, "huber", None, optimizer=optimizer)
    x = torch.randn(3, 4)
    with torch.no_grad():
        assert torch.equal(net(x), forward(linear_layers(net), x))
    assert torch.equal(torch.cat([p.reshape(-1) for p in net.parameters()]), optimizer.flat)
    other = mlp([4, 8, 2])
    net.load_state_dict(other.state_dict())        # writes into the flat buffer
    assert torch.equal(optimizer.flat, torch.cat([p.detach().reshape(-1)
                                                  for p in other.parameters()]))


def test_state_dict_is_torch_adams_both_ways():
    """Continuing after a checkpoint gives the same numbers whichever optimizer wrote it."""
    sizes = [4, 16, 2]
    torch.manual_seed(2)
    start = mlp(sizes)
    reference = copy.deepcopy(start)
    _, torch_adam = _autograd_run(reference, sizes, 8, 20, "huber", 10.0)
    by_hand = copy.deepcopy(start)
    _, optimizer = _by_hand_run(by_hand, sizes, 8, 20, "huber", 10.0)
    assert optimizer.state_dict()["param_groups"] == torch_adam.state_dict()["param_groups"]
    for entry, theirs in zip(optimizer.state_dict()["state"].values(),
                             torch_adam.state_dict()["state"].values()):
        assert entry.keys() == theirs.keys()
        assert all(torch.equal(entry[key], theirs[key]) for key in entry)
    # torch's state read by MLPAdam, and MLPAdam's by torch: the next steps agree
    resumed = copy.deepcopy(reference)
    hand_optimizer = MLPAdam(resumed, lr=2.3e-3, max_grad_norm=10.0)
    hand_optimizer.load_state_dict(torch_adam.state_dict())
    assert hand_optimizer.steps == 20
    _by_hand_run(resumed, sizes, 8, 5, "huber", 10.0, optimizer=hand_optimizer)
    torch_again = torch.optim.Adam(reference.parameters(), lr=2.3e-3, foreach=True)
    torch_again.load_state_dict(optimizer.state_dict())
    for x, actions, targets in _batches(sizes, 8, 5):
        torch_again.zero_grad()
        F.smooth_l1_loss(reference(x).gather(1, actions).squeeze(1), targets).backward()
        torch.nn.utils.clip_grad_norm_(reference.parameters(), 10.0, foreach=True)
        torch_again.step()
    assert all(torch.equal(a.detach(), b) for a, b in zip(reference.parameters(),
                                                          resumed.parameters()))


def test_a_fresh_state_loads_as_zero_moments():
    net = mlp([3, 4, 2])
    optimizer = MLPAdam(net, lr=1e-3)
    optimizer.load_state_dict(torch.optim.Adam(mlp([3, 4, 2]).parameters()).state_dict())
    assert optimizer.steps == 0 and not optimizer.exp_avg.any()


def test_a_state_of_another_network_is_refused():
    optimizer = MLPAdam(mlp([3, 4, 2]), lr=1e-3)
    other = mlp([3, 4, 4, 2])
    adam = torch.optim.Adam(other.parameters())
    other(torch.randn(2, 3)).sum().backward()
    adam.step()
    with pytest.raises(ValueError, match="6 parameter tensors.*this network has 4"):
        optimizer.load_state_dict(adam.state_dict())


@pytest.mark.parametrize("net", [
    nn.Sequential(nn.Linear(3, 4), nn.Tanh(), nn.Linear(4, 2)),
    mlp([3, 4, 2], output_activation=nn.Tanh),
    nn.Sequential(nn.Linear(3, 4, bias=False), nn.ReLU(), nn.Linear(4, 2)),
])
def test_networks_it_cannot_differentiate_are_refused(net):
    with pytest.raises(TypeError, match="Linear layers .with biases. and ReLUs"):
        MLPAdam(net, lr=1e-3)


def test_an_unknown_loss_is_refused():
    with pytest.raises(ValueError, match="'huber' or 'mse'"):
        loss_and_gradient(torch.zeros(2), torch.zeros(2), "l1")


def test_the_gradient_of_each_loss_is_autograds():
    prediction = torch.tensor([0.3, -2.0, 1.5, 0.0], requires_grad=True)
    target = torch.tensor([0.0, 0.0, 0.2, 0.9])
    for name, loss in [("huber", F.smooth_l1_loss), ("mse", F.mse_loss)]:
        value, gradient = loss_and_gradient(prediction.detach(), target, name)
        (expected,) = torch.autograd.grad(loss(prediction, target), prediction)
        assert torch.equal(value, loss(prediction, target).detach())
        assert torch.equal(gradient, expected)


def test_wrong_updates_are_told_apart():
    """Mistakes a hand-written backward or Adam can make change the numbers: the first test
    would catch them (each variant here runs with the mistake patched in)."""
    sizes = [4, 16, 16, 2]
    torch.manual_seed(3)
    start = mlp(sizes)
    reference = copy.deepcopy(start)
    _autograd_run(reference, sizes, 16, 200, "huber", 1.0)

    class NoReluGate(MLPAdam):            # forgets relu's gate on the way down
        def backward(self, grad_output, activations):
            saved = backprop._relu_backward
            backprop._relu_backward = lambda grad, output, threshold: grad
            try:
                super().backward(grad_output, activations)
            finally:
                backprop._relu_backward = saved

    class NoBiasCorrection(MLPAdam):      # Adam without 1 - beta^t
        def adam_step(self):
            beta1, beta2 = self.betas
            self.steps += 1
            g = self.flat_grad
            self.exp_avg.lerp_(g, 1 - beta1)
            self.exp_avg_sq.mul_(beta2).addcmul_(g, g, value=1 - beta2)
            self.flat.addcdiv_(self.exp_avg, self.exp_avg_sq.sqrt().add_(self.eps),
                               value=-self.lr)

    class FusedAdam(MLPAdam):             # torch's fused kernel: close, not the same floats
        def adam_step(self):
            self.steps += 1
            torch._fused_adam_([self.flat], [self.flat_grad], [self.exp_avg],
                               [self.exp_avg_sq], [], [torch.tensor(float(self.steps))],
                               lr=self.lr, beta1=self.betas[0], beta2=self.betas[1],
                               weight_decay=0.0, eps=self.eps, amsgrad=False,
                               maximize=False)

    for wrong in (NoReluGate, NoBiasCorrection, FusedAdam):
        net = copy.deepcopy(start)
        _by_hand_run(net, sizes, 16, 200, "huber", 1.0,
                     optimizer=wrong(net, lr=2.3e-3, max_grad_norm=1.0))
        assert not all(torch.equal(a.detach(), b) for a, b in zip(reference.parameters(),
                                                                  net.parameters())), wrong
    net = copy.deepcopy(start)                # and the right one, on the same terms, agrees
    _by_hand_run(net, sizes, 16, 200, "huber", 1.0)
    assert all(torch.equal(a.detach(), b) for a, b in zip(reference.parameters(),
                                                          net.parameters()))


def _flushing():
    return bool(backprop._DENORMAL.mul(1.0) == 0)


@pytest.mark.parametrize("before", [False, True])
def test_update_mode_flushes_denormals_and_restores_the_setting(before):
    torch.set_flush_denormal(before)
    try:
        with backprop.update_mode():
            assert _flushing() and torch.is_inference_mode_enabled()
            assert float(torch.tensor([2e-38]).mul(0.5)) == 0.0    # 1e-38 is a denormal
        assert _flushing() == before and not torch.is_inference_mode_enabled()
    finally:
        torch.set_flush_denormal(False)
    assert float(torch.tensor([2e-38]).mul(0.5)) > 0.0


def test_dqn_learning_leaves_denormals_as_they_were():
    import gymnasium as gym

    from rlcourse.deep.dqn import DQN

    DQN(gym.make("CartPole-v1"), seed=0, learning_starts=64).learn(200, progress_bar=False)
    assert not _flushing()
