"""The one B/D/x0 regression for fixed (A, C): exact on noise-free data, structure and weights honoured."""

from __future__ import annotations

import numpy as np
import pytest

from plantwise.errors import DataError
from plantwise.linalg.regression import fixed_pair_regression

A = np.array([[0.8, 0.2], [-0.1, 0.5]])
C = np.array([[1.0, 0.0], [0.4, 1.0]])


def _simulate(A, B, C, D, u, x0):
    """The state recursion written out, independent of the compiled kernel."""
    x, y = np.array(x0, dtype=float), []
    for row in u:
        y.append(C @ x + D @ row)
        x = A @ x + B @ row
    return np.array(y)


def test_noise_free_experiments_give_b_d_and_every_initial_state_exactly():
    rng = np.random.default_rng(0)
    B, D = rng.standard_normal((2, 2)), rng.standard_normal((2, 2))
    x0 = rng.standard_normal((2, 2))
    experiments = []
    for e, n in enumerate((120, 80)):
        u = rng.standard_normal((n, 2))
        experiments.append((u, _simulate(A, B, C, D, u, x0[e])))
    fit = fixed_pair_regression(A, C, experiments)
    np.testing.assert_allclose(fit.B, B, atol=1e-10)
    np.testing.assert_allclose(fit.D, D, atol=1e-10)
    np.testing.assert_allclose(fit.x0, x0, atol=1e-10)
    assert [r.shape for r in fit.residuals] == [(120, 2), (80, 2)]
    assert max(np.abs(r).max() for r in fit.residuals) < 1e-10


def test_fixed_rows_stay_zero_and_the_weights_scale_the_criterion():
    rng = np.random.default_rng(1)
    B = np.array([[0.0], [1.5]])
    u = rng.standard_normal((200, 1))
    y = _simulate(A, B, C, np.zeros((2, 1)), u, [0.3, -0.2]) + 0.05 * rng.standard_normal((200, 2))
    w = np.array([2.0, 0.5])
    fit = fixed_pair_regression(A, C, [(u, y)], feedthrough=False, free_rows=[1], output_weights=w)
    assert fit.B[0, 0] == 0.0 and fit.B[1, 0] == pytest.approx(1.5, abs=0.05)
    np.testing.assert_array_equal(fit.D, np.zeros((2, 1)))
    np.testing.assert_allclose(fit.criterion.reshape(-1, 2), fit.residuals[0] * w, rtol=1e-10, atol=1e-13)
    # the weighted least-squares solution: no other B[1] lowers the weighted criterion
    for step in (-1e-3, 1e-3):
        other = fit.B.copy()
        other[1, 0] += step
        r = (y - _simulate(A, other, C, np.zeros((2, 1)), u, fit.x0[0])) * w
        assert np.sum(r**2) > np.sum(fit.criterion**2)


def test_predictor_form_gives_white_residuals_and_a_covariance_of_b_and_d():
    rng = np.random.default_rng(2)
    B, D, K = np.array([[1.0], [0.5]]), np.array([[0.2], [0.0]]), np.array([[0.3, 0.0], [0.1, 0.2]])
    N = 3000
    u, e = rng.standard_normal((N, 1)), 0.2 * rng.standard_normal((N, 2))
    y = _simulate(A, np.hstack([B, K]), C, np.hstack([D, np.eye(2)]), np.hstack([u, e]), [0.0, 0.0])
    fit = fixed_pair_regression(A, C, [(u, y)], K=K, covariance=True)
    assert fit.covariance.shape == (4, 4)
    std = np.sqrt(np.diag(fit.covariance))
    err = np.concatenate([(fit.B - B).T.ravel(), (fit.D - D).T.ravel()])
    assert np.all(np.abs(err) < 4 * std)
    np.testing.assert_allclose(np.cov(fit.residuals[0], rowvar=False), 0.04 * np.eye(2), atol=0.004)


def test_experiments_with_the_wrong_channels_are_rejected():
    with pytest.raises(DataError, match="every experiment needs inputs"):
        fixed_pair_regression(A, C, [(np.zeros((10, 1)), np.zeros((10, 2))), (np.zeros((10, 2)), np.zeros((10, 2)))])
