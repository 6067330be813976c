"""The feedback test: its level on open-loop data (binomial bounds) and its power under control."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from plantwise.data import IOData
from plantwise.errors import DataError, InsufficientDataError
from plantwise.identify.feedback import feedback_test


def loop(seed: int, gain: float, n: int = 1000) -> IOData:
    """y(t) = 0.7 y(t-1) + 0.5 u(t-1) + coloured noise; u = r - gain * y, r a random-level signal."""
    rng = np.random.default_rng(seed)
    r = np.repeat(rng.standard_normal(n // 3 + 1), 3)[:n]
    e = 0.3 * rng.standard_normal(n)
    y, u = np.zeros(n), np.zeros(n)
    for t in range(n):
        y[t] = (0.7 * y[t - 1] + 0.5 * u[t - 1] if t else 0.0) + e[t] + (0.5 * e[t - 1] if t else 0.0)
        u[t] = r[t] - gain * y[t]
    return IOData(y, u)


def test_the_false_alarm_rate_on_open_loop_data_is_the_level():
    alpha, runs = 0.05, 400
    alarms = sum(feedback_test(loop(seed, 0.0), alpha=alpha).feedback for seed in range(runs))
    low, high = stats.binom.ppf([0.0005, 0.9995], runs, alpha)  # 99.9 % two-sided bounds
    assert low <= alarms <= high, f"{alarms} alarms in {runs} runs at level {alpha}"


def test_feedback_through_a_controller_is_found():
    power = np.mean([feedback_test(loop(seed, 0.5)).feedback for seed in range(50)])
    assert power >= 0.9


def test_the_p_values_follow_the_f_distribution_of_the_statistic():
    result = feedback_test(loop(1, 0.3), lags=4)
    q, dof = result.dof
    assert q == 4
    assert result.p_values["u0"] == pytest.approx(stats.f.sf(result.statistics["u0"], q, dof))
    assert result.p_value == pytest.approx(result.p_values["u0"])


def test_bad_input_is_refused():
    with pytest.raises(DataError, match="time series"):
        feedback_test(IOData(np.random.default_rng(0).standard_normal(100)))
    with pytest.raises(DataError, match="lags"):
        feedback_test(loop(0, 0.0), lags=0)
    with pytest.raises(DataError, match="alpha"):
        feedback_test(loop(0, 0.0), alpha=1.5)
    with pytest.raises(InsufficientDataError, match="fewer lags or more data"):
        feedback_test(loop(0, 0.0, n=30), lags=10)


def test_more_lags_than_samples_are_refused_before_any_array_is_built():
    with pytest.raises(InsufficientDataError, match="lags need more than that many samples"):
        feedback_test(loop(0, 0.0, n=100), lags=2**62)
