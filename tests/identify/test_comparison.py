"""Residual tests (resid), fits side by side (compare) and k-step prediction."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from plantwise.data import IOData
from plantwise.errors import DataError, ModelError
from plantwise.identify import compare, moesp, predict_k_step, resid
from plantwise.linalg.kalman import predict_one_step
from plantwise.models import StateSpace, nrmse_fit

A = np.array([[1.5, -0.7], [1.0, 0.0]])
B = np.array([[1.0], [0.0]])
C = np.array([[0.5, 0.3]])
K = np.array([[0.6], [0.2]])
PLANT = StateSpace(A, B, C, np.zeros((1, 1)), Ts=1.0)


def _record(N: int, rng: np.random.Generator, noise: float = 0.5) -> IOData:
    u, e = rng.standard_normal((N, 1)), noise * rng.standard_normal((N, 1))
    y = StateSpace(A, np.hstack([B, K]), C, np.array([[0.0, 1.0]])).simulate(np.hstack([u, e]))
    return IOData(y, u)


def test_one_step_prediction_equals_the_kalman_predictor():
    data = _record(300, np.random.default_rng(0))
    np.testing.assert_allclose(predict_k_step(PLANT, data, 1, K=K),
                               predict_one_step(A, B, C, np.zeros((1, 1)), K, data.u, data.y), atol=1e-12)


@pytest.mark.parametrize("k", [2, 5])
def test_k_step_prediction_equals_the_filter_run_open_loop_sample_by_sample(k):
    data = _record(120, np.random.default_rng(1))
    u, y = data.u[:, 0], data.y[:, 0]
    x, states = np.zeros(2), []  # x_hat(t | t-1)
    for t in range(120):
        states.append(x.copy())
        x = (A - K @ C) @ x + B[:, 0] * u[t] + K[:, 0] * y[t]
    expected = np.empty(120)
    for t in range(120):
        start = t - k + 1
        z = states[start] if start >= 0 else np.zeros(2)
        for s in range(max(start, 0), t):
            z = A @ z + B[:, 0] * u[s]
        expected[t] = C[0] @ z
    np.testing.assert_allclose(predict_k_step(PLANT, data, k, K=K)[:, 0], expected, atol=1e-10)


def test_compare_gives_the_nrmse_fit_of_each_model_side_by_side():
    data = _record(400, np.random.default_rng(2))
    slower = StateSpace(0.98 * A, B, C, np.zeros((1, 1)), Ts=1.0)
    fits = compare({"true": PLANT, "slower": slower}, data)
    assert set(fits) == {"true", "slower"}
    assert fits["true"][0] == pytest.approx(nrmse_fit(data.y[:, 0], PLANT.simulate(data.u)[:, 0]))
    assert fits["true"][0] > fits["slower"][0]
    est = moesp(data, 2, horizon=6)  # an estimate brings its Kalman gain for predictions
    one_step = compare({"moesp": est}, data, horizon=1)["moesp"][0]
    assert one_step == pytest.approx(nrmse_fit(data.y[:, 0], est.predict(data)[:, 0]))


def test_resid_rejects_the_true_model_at_its_nominal_rate():
    # 300 records of the true innovations model: the whiteness test at 95 % must reject in about
    # 5 % of them; the binomial 99.9 % range for 300 trials at p = 0.05 is [4, 29].
    rng = np.random.default_rng(3)
    model = StateSpace(A, B, C, np.zeros((1, 1)), Ts=1.0)
    rejections = {"white": 0, "independent": 0}
    for _ in range(300):
        check = resid(model, _record(1500, rng), K=K, max_lag=20, level=0.95)
        rejections["white"] += int(not check.white[0])
        rejections["independent"] += int(not check.independent[0, 0])
    low, high = stats.binom.ppf([0.0005, 0.9995], 300, 0.05)
    assert low <= rejections["white"] <= high, rejections
    assert low <= rejections["independent"] <= high, rejections


def test_resid_fails_an_under_modelled_estimate_and_passes_the_right_order():
    rng = np.random.default_rng(4)
    estimation, validation = _record(4000, rng), _record(4000, rng)
    right = resid(moesp(estimation, 2, horizon=8), validation)
    wrong = resid(moesp(estimation, 1, horizon=8), validation)
    assert right.passed, (right.whiteness_p, right.independence_p)
    assert not wrong.passed
    assert wrong.whiteness_p[0] < 1e-6
    assert right.autocorrelation[0, 0] == pytest.approx(1.0)
    assert np.all(np.abs(right.autocorrelation[1:]) < 4 * right.bound)


def test_resid_and_predictions_reject_bad_arguments():
    data = _record(200, np.random.default_rng(5))
    with pytest.raises(ModelError, match="level"):
        resid(PLANT, data, K=K, level=1.5)
    with pytest.raises(DataError, match="max_lag"):
        resid(PLANT, data, K=K, max_lag=60)
    with pytest.raises(ModelError, match="Kalman gain"):
        predict_k_step(PLANT, data, 3)
    with pytest.raises(ModelError, match="horizon must be >= 1"):
        predict_k_step(PLANT, data, 0, K=K)
    with pytest.raises(DataError, match="inputs"):
        compare(PLANT, IOData(data.y, np.hstack([data.u, data.u[::-1]])))
