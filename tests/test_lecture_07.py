"""Regression numbers of lecture 07 (neural networks from scratch), computed as the lecture does.

The lecture asserts each claim next to it; the exact values it prints are pinned here.
"""

import numpy as np

W = np.array([[0.2, 0.1, 0.3, 0.5], [0.3, 0.2, 0.1, 0.4],
              [0.4, 0.5, 0.3, 0.2], [0.5, 0.4, 0.2, 0.1]])
b = np.full(4, 0.1)
s = np.eye(4)[1]
a, R = 3, -1.0


def softmax(z):
    e = np.exp(z - z.max())
    return e / e.sum()


def test_forward_loss_and_gradient():
    pi = softmax(s @ W + b)
    np.testing.assert_allclose(pi, [0.2612, 0.2363, 0.2138, 0.2887], atol=5e-5)
    assert np.isclose(-R * np.log(pi[a]), -1.2425, atol=1e-4)
    np.testing.assert_allclose(R * (pi - np.eye(4)[a]), [-0.2612, -0.2363, -0.2138, 0.7113],
                               atol=5e-5)


def test_one_sgd_and_one_adam_step():
    pi = softmax(s @ W + b)
    g = np.outer(s, R * (pi - np.eye(4)[a]))
    np.testing.assert_allclose((W - 0.1 * g)[1], [0.3261, 0.2236, 0.1214, 0.3289], atol=5e-5)
    g_b = R * (pi - np.eye(4)[a])
    W_adam = W - 0.1 * g / (np.abs(g) + 1e-8)        # Adam's first step: lr * g / (|g| + eps)
    b_adam = b - 0.1 * g_b / (np.abs(g_b) + 1e-8)
    np.testing.assert_allclose(W_adam[1], [0.4, 0.3, 0.2, 0.3], atol=1e-6)
    assert np.isclose(softmax(s @ W_adam + b_adam)[a], 0.2138, atol=5e-5)


def test_adam_keeps_moving_after_one_gradient():
    theta, m, v = 0.0, 0.0, 0.0
    for t in range(1, 11):
        g = 0.2 if t == 1 else 0.0
        m, v = 0.9 * m + 0.1 * g, 0.999 * v + 0.001 * g**2
        theta -= 0.1 * (m / (1 - 0.9**t)) / (np.sqrt(v / (1 - 0.999**t)) + 1e-8)
    assert np.isclose(theta, -0.419, atol=5e-4)
