"""Linearly parameterized input spectra for input design (seed Sec. 2.10-2.11, [19]).

A spectrum is described by its autocovariances ``R_tau = E[u(t + tau) u(t)^T]``,
``tau = 0..M`` (``R_{-tau} = R_tau^T``), in which the information matrix of a
prediction-error estimate is affine (Jansson & Hjalmarsson 2005, reference [19]).
Three parameterizations:

* :class:`WhiteSpectrum` -- ``Phi_u(w) = sigma^2 I`` (one parameter);
* :class:`FIRSpectrum` with ``positivity="kyp"`` -- the finite-dimensional spectrum
  ``Phi_u(w) = sum_{|tau|<=M} R_tau e^{-j w tau}`` (Hermitian matrix function for several
  inputs), ``Phi_u(w) >= 0`` for all ``w`` imposed exactly by the positive-real (KYP)
  lemma in its trace form: ``R_tau = sum_i Q_{i+tau, i}`` for a Gram matrix ``Q >= 0``
  (matrix Fejer-Riesz theorem);
* :class:`FIRSpectrum` with ``positivity="toeplitz"`` -- the partial-correlation
  parameterization: ``R_0..R_M`` are the first lags of *some* spectrum iff their block
  Toeplitz matrix is positive semidefinite; exact whenever the information matrix depends on
  these lags only (FIR-type gradients, e.g. the cascade of seed 2.10, where it reads
  ``|r_1| <= r_0``). The realization uses the maximum-entropy (autoregressive) extension.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from plantwise.errors import ModelError, NumericalError

__all__ = ["WhiteSpectrum", "FIRSpectrum", "Spectrum", "POSITIVITY", "sample_autocovariance"]

POSITIVITY = ("kyp", "toeplitz")
"""The ``positivity`` values accepted by :class:`FIRSpectrum`."""


def _check_inputs(n_inputs: Any) -> int:
    if not isinstance(n_inputs, (int, np.integer)) or isinstance(n_inputs, bool) or n_inputs < 1:
        raise ModelError(f"n_inputs must be a positive integer, got {n_inputs!r}.")
    return int(n_inputs)


class WhiteSpectrum:
    """White input with equal, independent channels: ``Phi_u = sigma^2 I`` (seed Table 1).

    Parameters
    ----------
    n_inputs : int
        Number of input channels ``m``.
    """

    kind = "white"

    def __init__(self, n_inputs: int = 1) -> None:
        self.n_inputs = _check_inputs(n_inputs)
        self.order = 0

    def variables(self, cp: Any) -> tuple[list[Any], list[Any], Any]:
        """cvxpy expressions ``[R_0]``, constraints and the variable holding a Gram factor."""
        s = cp.Variable(nonneg=True, name="sigma2")
        return [s * np.eye(self.n_inputs)], [], None

    def n_decision_variables(self) -> int:
        """Number of free real parameters (``d`` of the scenario bound)."""
        return 1


class FIRSpectrum:
    """FIR-type (finite autocorrelation) spectrum with lags ``0..M`` (seed 2.10, 2.11.6; [19]).

    Parameters
    ----------
    n_inputs : int
        Number of input channels ``m``; ``m > 1`` gives the Hermitian matrix spectrum used for
        MIMO plants (spatial and temporal colouring).
    order : int
        ``M >= 0``, the largest lag (seed Table 1: "the maximum time delay in the filter").
    positivity : {"kyp", "toeplitz"}
        How ``Phi_u >= 0`` is imposed (see the module docstring).

    Raises
    ------
    ModelError
        ``order < 0``, a non-integer order or an unknown ``positivity``.
    """

    kind = "fir"

    def __init__(self, n_inputs: int = 1, order: int = 1, positivity: str = "kyp") -> None:
        self.n_inputs = _check_inputs(n_inputs)
        if not isinstance(order, (int, np.integer)) or isinstance(order, bool) or order < 0:
            raise ModelError(f"order M must be an integer >= 0, got {order!r}.")
        if positivity not in POSITIVITY:
            raise ModelError(f"positivity must be one of {POSITIVITY}, got {positivity!r}.")
        self.order = int(order)
        self.positivity = positivity

    def n_decision_variables(self) -> int:
        """Number of free real parameters: ``m(m+1)/2 + M m^2``."""
        m = self.n_inputs
        return m * (m + 1) // 2 + self.order * m * m

    def variables(self, cp: Any) -> tuple[list[Any], list[Any], Any]:
        """cvxpy expressions ``[R_0..R_M]``, their positivity constraints and the Gram variable."""
        m, M = self.n_inputs, self.order
        if self.positivity == "kyp":
            Q = cp.Variable((m * (M + 1), m * (M + 1)), PSD=True, name="gram")
            R = [
                sum(Q[(i + tau) * m:(i + tau + 1) * m, i * m:(i + 1) * m] for i in range(M + 1 - tau))
                for tau in range(M + 1)
            ]
            return R, [], Q
        R = [cp.Variable((m, m), symmetric=True, name="R0")]
        R += [cp.Variable((m, m), name=f"R{tau}") for tau in range(1, M + 1)]

        def lag(k: int) -> Any:
            return R[k] if k >= 0 else R[-k].T

        T = cp.bmat([[lag(i - j) for j in range(M + 1)] for i in range(M + 1)])
        return R, [(T + T.T) / 2 >> 0], None


@dataclass(frozen=True)
class Spectrum:
    """A designed input spectrum, given by its autocovariances (seed eq. (17)-(19)).

    Attributes
    ----------
    autocovariance : ndarray, shape (M + 1, m, m)
        ``R_tau = E[u(t + tau) u(t)^T]``.
    kind : str
        ``"white"``, ``"fir"`` (finite-dimensional, ``R_tau = 0`` beyond ``M``) or
        ``"partial"`` (Toeplitz parameterization: lags beyond ``M`` follow the
        maximum-entropy extension).
    gram : ndarray or None
        Gram matrix ``Q >= 0`` of the KYP parameterization; ``u(t) = sum_k V_k w(t - k)`` with
        ``Q = V V^T`` realizes the spectrum.
    """

    autocovariance: np.ndarray
    kind: str
    gram: np.ndarray | None = None

    @property
    def order(self) -> int:
        return self.autocovariance.shape[0] - 1

    @property
    def n_inputs(self) -> int:
        return self.autocovariance.shape[1]

    @property
    def power(self) -> float:
        """Total input power ``tr R_0 = tr (1/2pi) int Phi_u`` (seed eq. (17))."""
        return float(np.trace(self.autocovariance[0]))

    def ar_extension(self) -> tuple[np.ndarray, np.ndarray]:
        """AR coefficients ``A_1..A_M`` and innovation covariance of the max-entropy extension.

        ``u(t) = sum_k A_k u(t - k) + w(t)``, ``cov w = Sigma``, solves the block Yule-Walker
        equations ``R_j = sum_k A_k R_{j-k}``, ``j = 1..M``.
        """
        R, M, m = self.autocovariance, self.order, self.n_inputs
        if M == 0:
            return np.zeros((0, m, m)), R[0].copy()

        def lag(k: int) -> np.ndarray:
            return R[k] if k >= 0 else R[-k].T

        T = np.block([[lag(j - k) for j in range(1, M + 1)] for k in range(1, M + 1)])
        rhs = np.hstack([R[j] for j in range(1, M + 1)])
        # A boundary solution (|r_1| = r_0: a sinusoid) has a singular Toeplitz matrix; a relative
        # ridge of 1e-9 keeps the extension defined without visibly changing the lags.
        ridge = 1e-9 * max(np.trace(R[0]) / m, np.finfo(float).tiny)
        coef = np.linalg.solve((T + ridge * np.eye(M * m)).T, rhs.T).T
        A = np.stack([coef[:, k * m:(k + 1) * m] for k in range(M)])
        sigma = R[0] - sum(A[k] @ R[k + 1].T for k in range(M))
        return A, (sigma + sigma.T) / 2

    def lags(self, n_lags: int) -> np.ndarray:
        """Autocovariances ``R_0..R_{n_lags}`` of the spectrum (zeros or AR extension beyond M)."""
        m, M = self.n_inputs, self.order
        out = np.zeros((n_lags + 1, m, m))
        out[: min(M, n_lags) + 1] = self.autocovariance[: n_lags + 1]
        if self.kind == "partial" and n_lags > M:
            A, _ = self.ar_extension()
            full = [self.autocovariance[k] for k in range(M + 1)]
            for j in range(M + 1, n_lags + 1):
                full.append(sum(A[k] @ full[j - k - 1] for k in range(M)))
            out = np.stack(full)
        return out

    def evaluate(self, omega: Any) -> np.ndarray:
        """``Phi_u(omega)``, shape (len(omega), m, m), Hermitian (the FIR or AR spectrum)."""
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        R = self.autocovariance
        if self.kind == "partial" and self.order > 0:
            A, sigma = self.ar_extension()
            z = np.exp(-1j * np.outer(w, np.arange(1, self.order + 1)))
            Aw = np.eye(self.n_inputs)[None] - np.einsum("wk,kab->wab", z, A)
            Ainv = np.linalg.inv(Aw)
            return Ainv @ sigma[None] @ np.conj(np.transpose(Ainv, (0, 2, 1)))
        phi = np.repeat(R[0][None].astype(complex), w.size, axis=0)
        for tau in range(1, self.order + 1):
            e = np.exp(-1j * w * tau)[:, None, None]
            phi += R[tau][None] * e + R[tau].T[None] * np.conj(e)
        return phi

    def realize(self, n_samples: int, rng: np.random.Generator | int, burn_in: int | None = None) -> np.ndarray:
        """A Gaussian input realization with this spectrum (filtered white noise).

        FIR spectra with a Gram matrix are realized as the moving average
        ``u(t) = sum_k V_k w(t - k)`` with ``Q = V V^T`` (exact lags 0..M, zero beyond); the
        partial-correlation spectrum as its AR extension (after ``burn_in`` samples, default
        ``50 M + 100``, to forget the initial state).

        Returns
        -------
        ndarray, shape (n_samples, m)
        """
        if not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
            raise ModelError(f"n_samples must be a positive integer, got {n_samples!r}.")
        rng = np.random.default_rng(rng)
        m, M = self.n_inputs, self.order
        if self.kind == "partial" and M > 0:
            A, sigma = self.ar_extension()
            L = _psd_factor(sigma)
            burn = 50 * M + 100 if burn_in is None else int(burn_in)
            w = rng.standard_normal((n_samples + burn, L.shape[1])) @ L.T
            u = np.zeros((n_samples + burn, m))
            for t in range(n_samples + burn):
                acc = w[t].copy()
                for k in range(min(M, t)):
                    acc += A[k] @ u[t - k - 1]
                u[t] = acc
            return u[burn:]
        gram = self.gram
        if gram is None:
            if M > 0:
                raise NumericalError("This FIR spectrum carries no Gram matrix; design it with design_input.")
            gram = self.autocovariance[0]
        V = _psd_factor(gram)
        w = rng.standard_normal((n_samples + M, V.shape[1]))
        u = np.zeros((n_samples, m))
        for k in range(M + 1):
            u += w[M - k: M - k + n_samples] @ V[k * m:(k + 1) * m].T
        return u


def _psd_factor(S: np.ndarray) -> np.ndarray:
    """``V`` with ``V V^T = S`` for a (numerically) positive semidefinite ``S``."""
    S = (S + S.T) / 2
    vals, vecs = np.linalg.eigh(S)
    scale = max(float(np.max(np.abs(vals))), np.finfo(float).tiny)
    if vals.min() < -1e-6 * scale:
        raise NumericalError(f"Spectrum matrix is not positive semidefinite (eigenvalue {vals.min():.3g}).")
    return vecs * np.sqrt(np.clip(vals, 0.0, None))


def sample_autocovariance(u: np.ndarray, n_lags: int) -> np.ndarray:
    """Biased sample autocovariances ``(1/N) sum_t u(t + tau) u(t)^T``, ``tau = 0..n_lags``.

    Parameters
    ----------
    u : ndarray, shape (N, m) or (N,)
        Input signal.
    n_lags : int
        Largest lag.

    Returns
    -------
    ndarray, shape (n_lags + 1, m, m)
    """
    u = np.asarray(u, dtype=float)
    if u.ndim == 1:
        u = u[:, None]
    N = u.shape[0]
    return np.stack([u[tau:].T @ u[: N - tau] / N for tau in range(n_lags + 1)])
