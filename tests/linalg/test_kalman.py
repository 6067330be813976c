"""The one Kalman predictor: gain from the Riccati equation, predictions, prediction-error gain."""

from __future__ import annotations

import numpy as np
import pytest

from plantwise.errors import NumericalError
from plantwise.linalg.kalman import innovations, kalman_gain, predict_one_step, prediction_error_gain


def _riccati_by_iteration(A, C, Q, R, S, steps=5000):
    """The time-varying Kalman filter run until its gain stops changing (Anderson & Moore 1979, Sec. 5.5)."""
    P = np.eye(A.shape[0])
    for _ in range(steps):
        sigma = C @ P @ C.T + R
        K = (A @ P @ C.T + S) @ np.linalg.inv(sigma)
        P = A @ P @ A.T + Q - K @ sigma @ K.T
    sigma = C @ P @ C.T + R
    return (A @ P @ C.T + S) @ np.linalg.inv(sigma), sigma


def test_gain_equals_the_converged_time_varying_filter_with_correlated_noise():
    rng = np.random.default_rng(0)
    A = np.array([[0.8, 0.3, 0.0], [-0.2, 0.6, 0.1], [0.0, 0.0, 0.5]])
    C = rng.standard_normal((2, 3))
    G = rng.standard_normal((5, 5))
    W = G @ G.T
    Q, S, R = W[:3, :3], W[:3, 3:], W[3:, 3:]
    K, sigma = kalman_gain(A, C, Q, R, S)
    K_ref, sigma_ref = _riccati_by_iteration(A, C, Q, R, S)
    np.testing.assert_allclose(K, K_ref, rtol=1e-9)
    np.testing.assert_allclose(sigma, sigma_ref, rtol=1e-9)
    assert np.max(np.abs(np.linalg.eigvals(A - K @ C))) < 1


def test_an_unobservable_unstable_mode_is_reported():
    A = np.diag([1.2, 0.5])
    C = np.array([[0.0, 1.0]])
    with pytest.raises(NumericalError, match="observable"):
        kalman_gain(A, C, np.zeros((2, 2)), np.eye(1))


def test_one_step_predictions_follow_the_predictor_recursion_and_chunks_continue_it():
    rng = np.random.default_rng(1)
    A, B, C, D = np.array([[0.7, 0.1], [0.0, 0.4]]), rng.standard_normal((2, 2)), rng.standard_normal((1, 2)), \
        rng.standard_normal((1, 2))
    K = np.array([[0.3], [0.1]])
    u, y = rng.standard_normal((50, 2)), rng.standard_normal((50, 1))
    x, expected = np.zeros(2), []
    for t in range(50):
        y_hat = C @ x + D @ u[t]
        expected.append(y_hat)
        x = A @ x + B @ u[t] + K @ (y[t] - y_hat)
    np.testing.assert_allclose(predict_one_step(A, B, C, D, K, u, y), np.array(expected), rtol=1e-12, atol=1e-14)
    e1, x1 = innovations(A, B, C, D, K, u[:20], y[:20])
    e2, x2 = innovations(A, B, C, D, K, u[20:], y[20:], x1)
    np.testing.assert_allclose(np.vstack([e1, e2]), y - np.array(expected), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(x2, x, rtol=1e-12, atol=1e-14)


def test_prediction_error_gain_recovers_the_noise_model_of_an_innovations_form():
    rng = np.random.default_rng(2)
    A, C, K_true = np.array([[0.9]]), np.array([[1.0]]), np.array([[0.6]])
    e = 0.5 * rng.standard_normal((20000, 1))
    x, v = 0.0, np.empty((20000, 1))
    for t in range(20000):  # output error v = C x_e + e with x_e+ = A x_e + K e
        v[t] = C[0, 0] * x + e[t]
        x = A[0, 0] * x + K_true[0, 0] * e[t, 0]
    K, sigma = prediction_error_gain(A, C, [v])
    assert K[0, 0] == pytest.approx(0.6, abs=0.02)
    assert sigma[0, 0] == pytest.approx(0.25, rel=0.03)
