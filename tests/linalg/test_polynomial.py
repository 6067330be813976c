"""rational_response and filtered_response: values against SciPy, Jacobians against finite differences."""

from __future__ import annotations

import numpy as np
from scipy import signal

from plantwise.linalg.polynomial import filtered_response, rational_response

NUM = np.array([0.0, 0.5, -0.3, 0.1])
DENS = (np.array([1.0, -1.1, 0.3]), np.array([1.0, 0.4]))
OMEGA = np.linspace(0.0, np.pi, 17)


def _finite_differences(f, coefficients, h=1e-6):
    cols = []
    for k in range(coefficients.size):
        up, down = coefficients.copy(), coefficients.copy()
        up[k] += h
        down[k] -= h
        cols.append((f(up) - f(down)) / (2 * h))
    return np.stack(cols, axis=-1)


def test_rational_response_is_scipy_freqz_of_the_product_denominator():
    r = rational_response(np.exp(-1j * OMEGA), NUM, DENS)
    _, expected = signal.freqz(NUM, np.convolve(*DENS), worN=OMEGA)
    np.testing.assert_allclose(r.value, expected, rtol=1e-12, atol=1e-14)


def test_rational_response_jacobian_matches_finite_differences():
    x = np.exp(-1j * OMEGA)
    r = rational_response(x, NUM, DENS)
    np.testing.assert_allclose(r.numerator, _finite_differences(lambda c: rational_response(x, c, DENS).value, NUM),
                               rtol=1e-6, atol=1e-8)
    for k, den in enumerate(DENS):
        def value(c, k=k):
            return rational_response(x, NUM, [c if i == k else d for i, d in enumerate(DENS)]).value

        np.testing.assert_allclose(r.denominators[k], _finite_differences(value, den), rtol=1e-6, atol=1e-8)


def test_filtered_response_is_lfilter_and_its_jacobian_matches_finite_differences():
    u = np.random.default_rng(5).standard_normal(30)
    r = filtered_response(u, NUM, DENS)
    np.testing.assert_allclose(r.value, signal.lfilter(NUM, np.convolve(*DENS), u), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(r.numerator, _finite_differences(lambda c: filtered_response(u, c, DENS).value, NUM),
                               rtol=1e-6, atol=1e-8)
    for k, den in enumerate(DENS):
        def value(c, k=k):
            return filtered_response(u, NUM, [c if i == k else d for i, d in enumerate(DENS)]).value

        np.testing.assert_allclose(r.denominators[k], _finite_differences(value, den), rtol=1e-6, atol=1e-8)
