"""The maths of the normalised RBF network and ABA-F (the chapter's eqs. 2-5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.rl.rbf import ABAFParams, RBFNetwork


def net_with(centres: list[list[float]], weights: list[list[float]], **kw: float) -> RBFNetwork:
    net = RBFNetwork(len(centres[0]), len(weights), ABAFParams(**kw))
    net.load_state(np.array(centres), np.array(weights))
    return net


def test_gaussian_is_the_chapters_with_m_equal_identity_over_sigma() -> None:
    net = net_with([[0.0, 0.0]], [[0.0]])
    # at distance σ = 0.5 the response is e^{-1/2}; at 2σ it is e^{-2}
    assert net.activations(np.array([0.5, 0.0]))[0] == pytest.approx(math.exp(-0.5))
    assert net.activations(np.array([0.0, 1.0]))[0] == pytest.approx(math.exp(-2.0))


def test_normalised_basis_sums_to_one_and_weights_the_nearer_centre() -> None:
    net = net_with([[0.0], [1.0]], [[0.0, 0.0]])
    b = net.basis(np.array([0.25]))
    phi0, phi1 = math.exp(-0.5 * 0.25**2 / 0.25), math.exp(-0.5 * 0.75**2 / 0.25)
    assert b.sum() == pytest.approx(1.0)
    assert b[0] == pytest.approx(phi0 / (phi0 + phi1))
    # far from both centres Φ is tiny but normalisation still gives a lookup-table-like answer
    assert net.basis(np.array([10.0])).sum() == pytest.approx(1.0)


def test_q_is_weighted_basis_and_greedy_is_the_minimal_cost() -> None:
    net = net_with([[0.0], [1.0]], [[0.3, 0.3], [0.9, -0.2], [0.1, 0.1]])
    x = np.array([0.9])
    b = net.basis(x)
    q = net.q(x)
    assert q[1] == pytest.approx(0.9 * b[0] - 0.2 * b[1])
    assert net.greedy(x) == 1  # the lowest cost, not the highest value
    assert net.greedy(np.array([0.0])) == 2


def test_allocation_when_error_large_and_nothing_responds() -> None:
    net = RBFNetwork(2, 3)
    upd = net.learn(np.array([0.2, 0.2]), 1, 1.0, np.array([5.0, 5.0]))
    assert upd.allocated and net.size == 1
    assert upd.td_error == pytest.approx(1.0)
    # far away (Φ = e^{-0.5·(2.0/0.5)²} ≈ 3e-4 < θ_a) with a large error: a second Gaussian
    upd = net.learn(np.array([2.2, 0.2]), 0, 1.0, np.array([5.0, 5.0]))
    assert upd.allocated and net.size == 2
    np.testing.assert_allclose(net.centres[1], [2.2, 0.2])


def test_no_allocation_when_error_small_even_if_nothing_responds() -> None:
    net = RBFNetwork(2, 3)
    upd = net.learn(np.array([0.0, 0.0]), 1, 0.015, np.array([0.0, 0.0]))  # |TD| < θ_e = 0.02
    assert not upd.allocated and net.size == 0


def test_no_allocation_when_a_basis_responds_even_if_error_large() -> None:
    net = net_with([[0.0, 0.0]], [[0.0], [0.0], [0.0]])
    # 0.3 from the centre: Φ = e^{-0.5·0.36/0.25} ≈ 0.49 > θ_a; TD = 1 ≫ θ_e
    upd = net.learn(np.array([0.3, 0.0]), 2, 1.0, np.array([0.3, 0.0]))
    assert not upd.allocated and net.size == 1


def test_td_update_is_eta_times_error_times_basis() -> None:
    eta, gamma = 0.3, 0.85
    net = net_with([[0.0], [1.0]], [[0.2, 0.4], [0.5, 0.6], [1.0, 1.0]], eta=eta, gamma=gamma)
    x, x_next, cost, a = np.array([0.4]), np.array([1.0]), 0.1, 1
    b = net.basis(x)
    before = net.weights.copy()
    target = cost + gamma * net.q(x_next).min()
    td = target - net.q(x)[a]
    upd = net.learn(x, a, cost, x_next)
    assert not upd.allocated
    assert upd.td_error == pytest.approx(td)
    np.testing.assert_allclose(net.weights[a], before[a] + eta * td * b)
    np.testing.assert_allclose(net.weights[[0, 2]], before[[0, 2]])  # other actions untouched


def test_learning_converges_to_discounted_cost() -> None:
    # a state that loops on itself with cost 0.1: Q → 0.1 / (1 − γ) = 0.667
    net = RBFNetwork(1, 1)
    x = np.array([0.0])
    for _ in range(300):
        net.learn(x, 0, 0.1, x)
    assert net.size == 1
    assert net.q(x)[0] == pytest.approx(0.1 / (1 - 0.85), rel=1e-3)


def test_arrays_grow_by_doubling_and_keep_their_contents() -> None:
    net = RBFNetwork(1, 3, capacity=2)
    for i in range(9):
        net.learn(np.array([float(i) * 3.0]), i % 3, float(i + 1), np.array([-100.0]))
    assert net.size == 9
    np.testing.assert_allclose(net.centres[:, 0], np.arange(9) * 3.0)
    assert net.weights.shape == (3, 9)


def test_bad_input_is_a_clear_error() -> None:
    net = RBFNetwork(8, 3)
    with pytest.raises(ValueError, match="shape"):
        net.q(np.zeros(7))
    with pytest.raises(ValueError, match="non-finite"):
        net.q(np.full(8, np.nan))
    with pytest.raises(ValueError, match="action"):
        net.learn(np.zeros(8), 3, 0.0, np.zeros(8))
    with pytest.raises(ValueError, match="sigma"):
        ABAFParams(sigma=0)
