"""A rational function of q^-1 with its Jacobian in the coefficients, on the unit circle or on a signal.

The one evaluation behind the frequency responses and the step/impulse responses (and their
first-order covariances) of polynomial models and of uncertain transfer functions (seed
Sec. 2.2-2.3; Ljung 1999, Sec. 9.4): G = N / (D_1 D_2 ...) with polynomials in x = q^-1.
:func:`rational_response` evaluates it at x = e^{-i omega Ts},

    dG/dN_k = x^k / (D_1 D_2 ...),      dG/d(D_r)_k = -x^k G / D_r;

:func:`filtered_response` applies it to a signal u, with the same derivatives as filters.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.polynomial import polynomial as npoly
from scipy import signal

__all__ = ["RationalResponse", "rational_response", "filtered_response"]


@dataclass(frozen=True)
class RationalResponse:
    """Value and coefficient Jacobian of G = N / (D_1 D_2 ...) at K points (frequencies or samples).

    Attributes
    ----------
    value : ndarray, shape (K,)
        G(x) at K frequency points (complex), or the filtered signal (real).
    numerator : ndarray, shape (K, len(N))
        Derivatives with respect to N_k.
    denominators : tuple of ndarray, shape (K, len(D_r)) each
        Derivatives with respect to (D_r)_k, per denominator factor.
    """

    value: np.ndarray
    numerator: np.ndarray
    denominators: tuple[np.ndarray, ...]


def rational_response(x: Any, numerator: Any, denominators: Sequence[Any]) -> RationalResponse:
    """Evaluate N(x) / prod_r D_r(x) and its derivatives with respect to every coefficient.

    Parameters
    ----------
    x : array_like of complex, shape (K,)
        Evaluation points, e.g. ``exp(-1j * omega * Ts)`` (q^-1 on the unit circle).
    numerator : array_like, shape (n_N,)
        Coefficients of N in increasing powers of x.
    denominators : sequence of array_like
        Coefficients of each factor D_r in increasing powers of x.

    Returns
    -------
    RationalResponse
        G(x), dG/dN and dG/dD_r (exact, not finite differences).

    Examples
    --------
    >>> r = rational_response([1.0], [0.0, 1.0], [[1.0, -0.5]])
    >>> r.value, r.numerator, r.denominators[0]
    (array([2.+0.j]), array([[2.+0.j, 2.+0.j]]), array([[-4.-0.j, -4.-0.j]]))
    """
    x = np.atleast_1d(np.asarray(x, dtype=complex)).ravel()
    num = np.atleast_1d(np.asarray(numerator, dtype=float)).ravel()
    dens = [np.atleast_1d(np.asarray(d, dtype=float)).ravel() for d in denominators]
    values = [npoly.polyval(x, d) for d in dens]
    product = values[0]
    for v in values[1:]:
        product = product * v
    g = npoly.polyval(x, num) / product
    d_num = x[:, None] ** np.arange(num.size)[None, :] / product[:, None]
    d_dens = tuple(-(x[:, None] ** np.arange(d.size)[None, :]) * (g / v)[:, None] for d, v in zip(dens, values))
    return RationalResponse(g, d_num, d_dens)


def filtered_response(u: Any, numerator: Any, denominators: Sequence[Any]) -> RationalResponse:
    """Filter ``u`` through N(q^-1) / prod_r D_r(q^-1) and differentiate with respect to every coefficient.

    Parameters
    ----------
    u : array_like, shape (N,)
        Input signal from zero initial conditions (a step, a unit pulse, ...).
    numerator : array_like, shape (n_N,)
        Coefficients of N in powers of q^-1.
    denominators : sequence of array_like
        Coefficients of each factor D_r in powers of q^-1.

    Returns
    -------
    RationalResponse
        ``value`` the output y (N,); ``numerator`` dy/dN_k = q^-k u / D (N, n_N);
        ``denominators`` dy/d(D_r)_k = -q^-k y / D_r per factor (exact: D y = N u
        differentiated, Ljung 1999, Sec. 10.3).

    Examples
    --------
    >>> r = filtered_response([1.0, 0.0, 0.0], [1.0], [[1.0, -0.5]])
    >>> r.value, r.denominators[0][:, 1]
    (array([1.  , 0.5 , 0.25]), array([ 0., -1., -1.]))
    """
    u = np.atleast_1d(np.asarray(u, dtype=float)).ravel()
    num = np.atleast_1d(np.asarray(numerator, dtype=float)).ravel()
    dens = [np.atleast_1d(np.asarray(d, dtype=float)).ravel() for d in denominators]
    den = dens[0]
    for d in dens[1:]:
        den = np.convolve(den, d)
    n = u.size
    y = signal.lfilter(num, den, u)
    base_u = signal.lfilter([1.0], den, u)
    d_num = np.zeros((n, num.size))
    for k in range(min(num.size, n)):
        d_num[k:, k] = base_u[: n - k]
    d_dens = []
    for d in dens:
        base_y = signal.lfilter([1.0], d, y)
        jac = np.zeros((n, d.size))
        for k in range(min(d.size, n)):
            jac[k:, k] = -base_y[: n - k]
        d_dens.append(jac)
    return RationalResponse(y, d_num, tuple(d_dens))
