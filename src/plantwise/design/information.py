"""Asymptotic information matrix of PEM estimates, affine in the input spectrum (seed 2.10-2.11).

For a prediction-error estimate with whitened gradient ``psi(t) = sum_k Psi_u[k] u(t - k) +
sum_k Psi_e[k] w(t - k)`` (``w`` unit-variance white noise), the per-sample information
matrix is (Ljung 1999, Sec. 9.4; Jansson & Hjalmarsson 2005, reference [19])::

    I_F = sum_{k,l} Psi_u[k] R_{l-k} Psi_u[l]^T + sum_k Psi_e[k] Psi_e[k]^T

and ``N I_F`` is the inverse asymptotic covariance of the estimate from ``N`` samples. It is
affine in the autocovariances ``R_0..R_M`` of the input: :meth:`InformationModel.terms` gives
the coefficient matrices. Impulse responses of IIR gradients are truncated once the tail is
below ``1e-12`` of the peak.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np
from scipy import signal

from plantwise.errors import ModelError, StabilityError

__all__ = [
    "InformationModel",
    "fir_information",
    "arx_information",
    "oe_information",
    "state_space_information",
    "cascade_fir_information",
]

_TAIL = 1e-12
_MAX_LENGTH = 20000


@dataclass(frozen=True)
class InformationModel:
    """Whitened gradient impulse responses of a model structure at ``theta_0``.

    Attributes
    ----------
    psi_u : ndarray, shape (L, n, p, m)
        ``Psi_u[k][i, j, a]``: response of the whitened gradient of output ``j`` w.r.t.
        ``theta_i`` to a unit impulse on input ``a`` at lag ``k``.
    psi_e : ndarray, shape (L_e, n, p, p)
        Same for the unit-variance whitened noise (zero length for output-error structures).
    parameter_names : tuple of str
    theta0 : ndarray, shape (n,)
    """

    psi_u: np.ndarray
    psi_e: np.ndarray
    parameter_names: tuple[str, ...]
    theta0: np.ndarray

    @property
    def n_params(self) -> int:
        return self.psi_u.shape[1]

    @property
    def n_inputs(self) -> int:
        return self.psi_u.shape[3]

    def noise_information(self) -> np.ndarray:
        """Input-independent part ``sum_k Psi_e[k] Psi_e[k]^T`` (non-zero for ARX)."""
        n = self.n_params
        if self.psi_e.shape[0] == 0:
            return np.zeros((n, n))
        return np.einsum("kipa,kjpa->ij", self.psi_e, self.psi_e)

    def terms(self, order: int) -> np.ndarray:
        """Coefficients ``C[tau, a, b]`` (n x n) with ``I_F = I_e + sum C[tau,a,b] R_tau[a, b]``.

        ``C[0] = sum_k Psi[k][:, :, a] Psi[k][:, :, b]^T`` and, for ``tau >= 1``, the lag ``tau``
        and its mirror ``-tau`` combined, ``S_tau + S_tau^T`` with
        ``S_tau[a, b] = sum_k Psi[k][:, :, a] Psi[k + tau][:, :, b]^T``.
        """
        P = self.psi_u
        L = P.shape[0]
        out = np.zeros((order + 1, self.n_inputs, self.n_inputs, self.n_params, self.n_params))
        for tau in range(min(order, L - 1) + 1):
            S = np.einsum("kipa,kjpb->abij", P[: L - tau], P[tau:])
            out[tau] = S if tau == 0 else S + np.transpose(S, (0, 1, 3, 2))
        return out

    def information(self, autocovariance: Any) -> np.ndarray:
        """Per-sample information ``I_F`` for autocovariances ``R_0..R_M`` (shape (M+1, m, m))."""
        R = np.asarray(autocovariance, dtype=float)
        if R.ndim == 1:
            R = R[:, None, None]
        if R.ndim != 3 or R.shape[1:] != (self.n_inputs, self.n_inputs):
            raise ModelError(f"autocovariance must have shape (M+1, {self.n_inputs}, {self.n_inputs}), got {R.shape}.")
        C = self.terms(R.shape[0] - 1)
        return self.noise_information() + np.einsum("tabij,tab->ij", C, R)

    def white_information(self) -> np.ndarray:
        """``I_F`` for unit white input on every channel; its null space is the set of
        directions no bounded input spectrum can make informative."""
        return self.information(np.eye(self.n_inputs)[None])

    def unidentifiable_directions(self, rtol: float = 1e-9) -> np.ndarray:
        """Orthonormal basis (n x k) of the null space of the white-input information."""
        info = self.white_information()
        vals, vecs = np.linalg.eigh((info + info.T) / 2)
        return vecs[:, vals <= rtol * max(vals.max(), np.finfo(float).tiny)]


def _impulse(num: np.ndarray, den: np.ndarray, length: int | None = None) -> np.ndarray:
    """Impulse response of ``num(q^-1)/den(q^-1)``, truncated where the tail is negligible."""
    num, den = np.atleast_1d(np.asarray(num, float)), np.atleast_1d(np.asarray(den, float))
    if length is None:
        poles = np.roots(den) if den.size > 1 else np.zeros(0)
        rho = float(np.max(np.abs(poles))) if poles.size else 0.0
        if rho >= 1.0:
            raise StabilityError(f"Gradient filter has a pole of modulus {rho:.4g} >= 1; the model must be stable.")
        length = num.size + den.size
        if rho > 0:
            length += int(np.ceil(np.log(_TAIL) / np.log(rho))) + 20
        if length > _MAX_LENGTH:
            raise StabilityError(f"Poles too close to the unit circle (modulus {rho:.6g}) for the information matrix.")
    x = np.zeros(length)
    x[0] = 1.0
    return signal.lfilter(num, den, x)


def _delay(h: np.ndarray, k: int) -> np.ndarray:
    return np.concatenate([np.zeros(k), h])


def _stack(responses: Sequence[np.ndarray]) -> np.ndarray:
    L = max(r.size for r in responses)
    return np.stack([np.pad(r, (0, L - r.size)) for r in responses])


def _coefficients(values: Any, name: str) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if arr.ndim != 1 or not np.all(np.isfinite(arr)):
        raise ModelError(f"{name} must be a finite 1-D coefficient vector, got {values!r}.")
    return arr


def _check_variance(value: Any, name: str) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise ModelError(f"{name} must be a finite positive noise variance, got {value!r}.")
    return v


def _siso(gradients_u: Sequence[np.ndarray], gradients_e: Sequence[np.ndarray], lam: float,
          names: tuple[str, ...], theta0: np.ndarray) -> InformationModel:
    s = 1.0 / np.sqrt(lam)
    psi_u = (_stack(gradients_u).T * s)[:, :, None, None]
    psi_e = (_stack(gradients_e).T)[:, :, None, None] if gradients_e else np.zeros((0, len(names), 1, 1))
    return InformationModel(psi_u, psi_e, names, theta0)


def fir_information(b: Any, noise_variance: float, nk: int = 1) -> InformationModel:
    """FIR ``y = sum_k b_k u(t - nk - k) + e`` (SISO): gradients ``q^{-(nk+k)}``.

    Parameters
    ----------
    b : array_like
        ``b_0..b_{nb-1}`` (only their number matters: the FIR information does not depend on them).
    noise_variance : float
        ``lambda``.
    nk : int
        Input delay.
    """
    b = _coefficients(b, "b")
    lam = _check_variance(noise_variance, "noise_variance")
    grads = [_delay(np.ones(1), nk + k) for k in range(b.size)]
    return _siso(grads, [], lam, tuple(f"b{k}" for k in range(b.size)), b)


def arx_information(a: Any, b: Any, noise_variance: float, nk: int = 1) -> InformationModel:
    """ARX ``A y = B u + e`` with ``A = 1 + a_1 q^-1 + ...`` (SISO), parameters ``(a, b)``.

    Gradients ``-q^{-k} B/A`` (input part), ``-q^{-k} / A`` (noise part: ARX information is
    positive definite even without input when ``na > 0``) and ``q^{-(nk+k)}``.
    """
    a, b = _coefficients(a, "a"), _coefficients(b, "b")
    lam = _check_variance(noise_variance, "noise_variance")
    A = np.concatenate([[1.0], a])
    Bq = _delay(b, nk)
    gu = [-_impulse(_delay(Bq, k + 1), A) for k in range(a.size)]
    gu += [_delay(np.ones(1), nk + k) for k in range(b.size)]
    ge = [-_impulse(_delay(np.ones(1), k + 1), A) for k in range(a.size)] + [np.zeros(1)] * b.size
    names = tuple(f"a{k + 1}" for k in range(a.size)) + tuple(f"b{k}" for k in range(b.size))
    return _siso(gu, ge, lam, names, np.concatenate([a, b]))


def oe_information(b: Any, f: Any, noise_variance: float, nk: int = 1) -> InformationModel:
    """Output-error ``y = B/F u + e`` (SISO), parameters ``(b, f)``.

    Gradients ``q^{-(nk+k)} / F`` and ``-q^{-k} B / F^2``.
    """
    b, f = _coefficients(b, "b"), _coefficients(f, "f")
    lam = _check_variance(noise_variance, "noise_variance")
    F = np.concatenate([[1.0], f])
    Bq = _delay(b, nk)
    gu = [_impulse(_delay(np.ones(1), nk + k), F) for k in range(b.size)]
    gu += [-_impulse(_delay(Bq, k + 1), np.convolve(F, F)) for k in range(f.size)]
    names = tuple(f"b{k}" for k in range(b.size)) + tuple(f"f{k + 1}" for k in range(f.size))
    return _siso(gu, [], lam, names, np.concatenate([b, f]))


def cascade_fir_information(b1: Any, b2: Any, lambda1: float, lambda2: float) -> InformationModel:
    """The cascade of seed 2.10: ``y1 = G1 u + e1``, ``y2 = G2 G1 u + e2``.

    ``G_i = 1 + b_i1 q^-1 + ...`` (monic FIR), ``theta = (b1, b2)``, both outputs measured with
    noise variances ``lambda1`` and ``lambda2``; the PEM criterion weights them by ``1/lambda_i``
    as in seed 2.10. For first-order subsystems the information is (seed 2.10, with the two
    off-diagonal/diagonal labels of the printed matrix put in place)::

        I_11 = r0/l1 + ((1 + b2^2) r0 + 2 b2 r1)/l2
        I_22 = ((1 + b1^2) r0 + 2 b1 r1)/l2
        I_12 = ((1 + b1 b2) r0 + (b1 + b2) r1)/l2
    """
    b1, b2 = _coefficients(b1, "b1"), _coefficients(b2, "b2")
    l1, l2 = _check_variance(lambda1, "lambda1"), _check_variance(lambda2, "lambda2")
    G1, G2 = np.concatenate([[1.0], b1]), np.concatenate([[1.0], b2])
    out1 = [_delay(np.ones(1), k + 1) / np.sqrt(l1) for k in range(b1.size)] + [np.zeros(1)] * b2.size
    out2 = [_delay(G2, k + 1) / np.sqrt(l2) for k in range(b1.size)]
    out2 += [_delay(G1, k + 1) / np.sqrt(l2) for k in range(b2.size)]
    psi = np.stack([_stack(out1 + out2)[: len(out1)], _stack(out1 + out2)[len(out1):]], axis=-1)
    psi_u = np.transpose(psi, (1, 0, 2))[:, :, :, None]
    names = tuple(f"b1_{k + 1}" for k in range(b1.size)) + tuple(f"b2_{k + 1}" for k in range(b2.size))
    return InformationModel(psi_u, np.zeros((0, len(names), 2, 2)), names, np.concatenate([b1, b2]))


def state_space_information(
    A: Callable[[np.ndarray], np.ndarray] | np.ndarray,
    dA: Sequence[np.ndarray] | None,
    B: Any,
    noise_covariance: Any,
    theta0: Any,
    C: Any = None,
    length: int | None = None,
) -> InformationModel:
    """State space with parameterized ``A`` (seed eqs. (15)-(16)): ``x+ = A(theta) x + B u``,
    ``y = C x + e``, ``cov e = Lambda``; output-error predictor, parameters ``theta``.

    The gradient ``dx/dtheta_i`` obeys ``d+ = A d + (dA/dtheta_i) x``, so its impulse response
    at lag ``k`` is ``C sum_j A^j dA_i A^{k-2-j} B``.

    Parameters
    ----------
    A : ndarray (n_x, n_x) or callable theta -> ndarray
        ``A(theta_0)``, or the map (then ``dA`` may be None: central differences, step 1e-6).
    dA : sequence of ndarray or None
        ``dA/dtheta_i`` at ``theta_0``; exact for ``A`` affine in ``theta`` (railcar).
    B : ndarray (n_x, m)
    noise_covariance : ndarray (p, p) or float
    theta0 : array_like (n,)
    C : ndarray (p, n_x), optional
        Identity (seed eq. (16)) by default.
    length : int, optional
        Impulse-response length; by default until ``rho(A)^k < 1e-12``.
    """
    theta0 = _coefficients(theta0, "theta0")
    if callable(A):
        A0 = np.asarray(A(theta0), float)
        if dA is None:
            h = 1e-6
            dA = [(np.asarray(A(theta0 + h * e), float) - np.asarray(A(theta0 - h * e), float)) / (2 * h)
                  for e in np.eye(theta0.size)]
    else:
        A0 = np.asarray(A, float)
        if dA is None:
            raise ModelError("dA (the derivatives of A) is needed when A is given as a matrix.")
    dA = [np.asarray(d, float) for d in dA]
    nx = A0.shape[0]
    B = np.asarray(B, float).reshape(nx, -1)
    C = np.eye(nx) if C is None else np.asarray(C, float)
    if len(dA) != theta0.size or any(d.shape != A0.shape for d in dA):
        raise ModelError(f"dA must hold {theta0.size} matrices of shape {A0.shape}.")
    Lam = np.atleast_2d(np.asarray(noise_covariance, float))
    if Lam.shape == (1, 1):
        Lam = Lam[0, 0] * np.eye(C.shape[0])
    if Lam.shape != (C.shape[0], C.shape[0]):
        raise ModelError(f"noise_covariance must be ({C.shape[0]}, {C.shape[0]}) or a scalar.")
    try:
        W = np.linalg.inv(np.linalg.cholesky((Lam + Lam.T) / 2))
    except np.linalg.LinAlgError:
        raise ModelError("noise_covariance must be positive definite.") from None
    rho = float(np.max(np.abs(np.linalg.eigvals(A0))))
    if rho >= 1.0:
        raise StabilityError(f"A(theta0) has spectral radius {rho:.4g} >= 1; the model must be stable.")
    if length is None:
        length = 2 if rho == 0 else int(np.ceil(np.log(_TAIL) / np.log(rho))) + 2
        length = min(length, _MAX_LENGTH)
    WC = W @ C
    psi = np.zeros((length, theta0.size, C.shape[0], B.shape[1]))
    X = B.copy()  # A^(k-1) B at lag k
    D = [np.zeros_like(B) for _ in dA]
    for k in range(1, length):
        for i, d in enumerate(dA):
            psi[k, i] = WC @ D[i]
            D[i] = A0 @ D[i] + d @ X
        X = A0 @ X
    names = tuple(f"theta{i}" for i in range(theta0.size))
    return InformationModel(psi, np.zeros((0, theta0.size, C.shape[0], C.shape[0])), names, theta0)
