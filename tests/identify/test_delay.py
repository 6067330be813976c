"""Dead time of a first-order-plus-dead-time unit, found exactly in open and closed loop.

Monte Carlo with a stated bound: over 40 runs per case at 20 dB the delay must be exact in at
least 36 (90 %; the example's 100-run table asks 95 %).
"""

from __future__ import annotations

import numpy as np
import pytest

from plantwise.data import IOData
from plantwise.errors import DataError, ExcitationError, InsufficientDataError
from plantwise.identify.delay import delay_from_impulse, delay_search, estimate_delay


def fopdt(delay: int, snr_db: float, closed: bool, seed: int, n: int = 1000) -> IOData:
    """y(t) = 0.8 y(t-1) + 0.4 u(t-1-delay) + e(t); closed loop u = r - 0.3 y."""
    rng = np.random.default_rng(seed)
    r = np.repeat(rng.choice([-1.0, 1.0], n // 4 + 1), 4)[:n]
    x, y, u = np.zeros(n), np.zeros(n), np.zeros(n)
    for t in range(n):
        if t:
            x[t] = 0.8 * x[t - 1] + (0.4 * u[t - 1 - delay] if t - 1 - delay >= 0 else 0.0)
        u[t] = r[t] - (0.3 * y[t - 1] if closed and t else 0.0)
        y[t] = x[t]
    scale = np.std(x) / 10 ** (snr_db / 20)
    e = rng.standard_normal(n) * scale
    # The noise enters as ARX noise (1/A), so that ARX is consistent in closed loop too.
    v = np.zeros(n)
    for t in range(n):
        v[t] = (0.8 * v[t - 1] if t else 0.0) + e[t]
    y = x + v
    if closed:  # re-run the loop with the noisy output fed back
        x, y, u = np.zeros(n), np.zeros(n), np.zeros(n)
        for t in range(n):
            if t:
                x[t] = 0.8 * x[t - 1] + (0.4 * u[t - 1 - delay] if t - 1 - delay >= 0 else 0.0)
            y[t] = x[t] + v[t]
            u[t] = r[t] - 0.3 * y[t]
    return IOData(y, u, output_names=["T"], input_names=["Q"])


@pytest.mark.parametrize("closed", [False, True], ids=["open", "closed"])
@pytest.mark.parametrize("delay", [0, 7, 20])
def test_the_search_finds_the_delay_exactly_at_20_db(delay, closed):
    exact = sum(delay_search(fopdt(delay, 20, closed, seed), max_delay=25).delay == delay for seed in range(40))
    assert exact >= 36, f"{exact} of 40 exact"


def test_the_impulse_method_finds_the_open_loop_delay():
    exact = sum(delay_from_impulse(fopdt(7, 20, False, seed), max_delay=25).delay == 7 for seed in range(20))
    assert exact >= 18


def test_a_clear_delay_has_high_confidence_and_noise_alone_has_little():
    sure = delay_search(fopdt(5, 30, False, 0, n=3000), max_delay=20)
    assert sure.delay == 5 and sure.nk == 6 and sure.confidence > 0.999
    rng = np.random.default_rng(0)
    noise = IOData(rng.standard_normal(1000), rng.standard_normal(1000))
    assert delay_search(noise, max_delay=20).confidence < 0.9


def test_the_losses_are_those_of_arx_fits_on_the_common_equations():
    from plantwise.identify import arx

    data = fopdt(3, 20, False, 1)
    found = delay_search(data, max_delay=6)
    start = max(1, 6 + 1)  # equations every candidate can form
    for d in (0, 3, 6):
        model = arx(data, (1, [1], [1 + d])).model
        y, u = data.y[:, 0], data.u[:, 0]
        t = np.arange(start, len(y))
        resid = y[t] + model.a[1] * y[t - 1] - model.b[0][0] * u[t - 1 - d]
        # Same structure, fitted on a few more equations: the losses agree to the noise's 1 %.
        assert found.scores[d] == pytest.approx(np.mean(resid ** 2), rel=0.02)


def test_delays_longer_than_the_data_and_bad_settings_are_refused():
    data = fopdt(3, 20, False, 1, n=60)
    with pytest.raises(InsufficientDataError, match="delays up to 100"):
        delay_search(data, max_delay=100)
    with pytest.raises(DataError, match="max_delay"):
        delay_search(data, max_delay=-1)
    with pytest.raises(DataError, match="no input 'nosuch'"):
        delay_search(data, input="nosuch")
    with pytest.raises(DataError, match="method"):
        estimate_delay(data, method="guess")
    flat = IOData(np.random.default_rng(0).standard_normal(200), np.ones(200), allow_constant=True)
    with pytest.raises(ExcitationError, match="does not vary"):
        delay_search(flat, max_delay=5)
