"""The robust combined deterministic-stochastic subspace algorithm (Van Overschee & De Moor 1996, Fig. 4.8).

Seed Sec. 2.5. The book's algorithm ``subid`` differs from the MOESP/N4SID/CVA path
of :func:`plantwise.identify.subspace_id` after the SVD of the weighted oblique
projection ``O_i Pi_perp(U_f)``:

* A and C come from the least-squares fit of the state sequences (not from the
  shift invariance of Gamma), with the future inputs as extra regressors:
  ``[Gamma_{i-1}^+ Z_{i+1}; Y_{i|i}] = [A; C] Gamma_i^+ Z_i + K U_f + rho``, where
  ``Z_i = Y_f / [W_p; U_f]`` and ``Z_{i+1} = Y_f^- / [W_p^+; U_f^-]`` are orthogonal
  projections (book eq. 4.56 ff.);
* Gamma is then recomputed from A and C, and B, D follow from the structure of K
  (linear in B and D, book Sec. 4.3.2, eqs. 4.60-4.62);
* the covariances Q, S, R are those of the residuals rho of the first fit, and the
  Kalman gain comes from the Riccati equation.

Every projection and inverse is rank revealing: bases of row spaces by SVD with
a relative tolerance, pseudo-inverses for Gamma, least squares by ``lstsq``. So
ill-conditioned but informative data (collinear outputs, a short record for the
horizon) give a model, with a warning naming what was truncated, where the
MOESP path would refuse them. Everything works on the small factor L of the
one-pass Gram (``L L^T = H H^T / j``): projections of coefficient rows are
projections of the Hankel rows they represent, because H = L Q^T with Q
orthonormal.

References
----------
P. Van Overschee and B. De Moor, *Subspace Identification for Linear Systems:
Theory - Implementation - Applications*, Kluwer, 1996, Sec. 4.3 and Fig. 4.8.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy import linalg

from plantwise.errors import ExcitationError, NumericalError, PlantwiseWarning
from plantwise.identify.subspace import _RANK_TOL, _inv_sqrt_psd, _observability
from plantwise.linalg.kalman import kalman_gain

__all__ = ["canonical_correlations", "oblique_perp", "robust_combined"]


def _row_basis(X: np.ndarray, what: str | None = None) -> np.ndarray:
    """Orthonormal rows spanning the row space of X, by SVD; warns (naming ``what``) when X is rank deficient.

    Projections onto spaces that include outputs pass no ``what``: without noise their
    rows are dependent by construction, and the projection is well defined anyway.
    """
    if X.shape[0] == 0:
        return np.zeros((0, X.shape[1]))
    _, s, Vt = linalg.svd(X, full_matrices=False)
    rank = int(np.sum(s > _RANK_TOL * max(s[0], np.finfo(float).tiny)))
    if rank < X.shape[0] and what is not None:
        warnings.warn(
            f"the {what} rows have numerical rank {rank} of {X.shape[0]} (relative tolerance {_RANK_TOL:g}); "
            "their row space is truncated to it (collinear or poorly exciting signals for this horizon).",
            PlantwiseWarning,
            stacklevel=4,
        )
    return Vt[:rank]


def _project(X: np.ndarray, basis: np.ndarray) -> np.ndarray:
    return (X @ basis.T) @ basis


def _pinv(M: np.ndarray) -> np.ndarray:
    return linalg.pinv(M, rtol=_RANK_TOL)


def _require_finite(horizon: int, *arrays: np.ndarray) -> None:
    """ExcitationError when the state-sequence steps overflowed (states the data do not determine)."""
    if not all(np.all(np.isfinite(a)) for a in arrays):
        raise ExcitationError(
            f"the state-sequence regression overflows (an A whose powers up to {horizon} or a pseudo-inverse of "
            "Gamma beyond double precision): the states are not determined by these data (outputs that vanish "
            "or do not respond to the inputs); scale the signals, excite the inputs, or lower the order."
        )


def oblique_perp(Yf: np.ndarray, Wp: np.ndarray, Uf: np.ndarray) -> np.ndarray:
    """``O_i Pi_perp(U_f)`` with ``O_i = Y_f /_{U_f} W_p``, by rank-revealing pseudo-inverses.

    Parameters
    ----------
    Yf, Wp, Uf : ndarray
        Coefficient rows (of the factor L) of the future outputs, the past and the future inputs.

    Returns
    -------
    ndarray
        ``(Y_f Pi_perp) (W_p Pi_perp)^+ (W_p Pi_perp)``, the matrix whose SVD gives Gamma_i
        (book Fig. 4.8, steps 1-2).
    """
    basis = _row_basis(Uf, "future input")
    Wp_perp = Wp - _project(Wp, basis)
    Yf_perp = Yf - _project(Yf, basis)
    return (Yf_perp @ _pinv(Wp_perp)) @ Wp_perp


def canonical_correlations(Yf: np.ndarray, Uf: np.ndarray, weighted: np.ndarray) -> np.ndarray:
    """Singular values of ``(Y_f Pi_perp Y_f^T)^(-1/2) O_i Pi_perp`` (the CVA weight by a truncated inverse).

    The canonical correlations between the future outputs and the past given the
    future inputs (book Sec. 3.3.5), the order evidence of :func:`plantwise.identify.select_order`.
    """
    basis = _row_basis(Uf, "future input")
    Yf_perp = Yf - _project(Yf, basis)
    W1, _ = _inv_sqrt_psd(Yf_perp @ Yf_perp.T, None)
    return np.minimum(linalg.svd(W1 @ weighted, compute_uv=False), 1.0)


def robust_combined(rows: object, Gamma: np.ndarray, feedthrough: bool, stochastic: bool) -> tuple[np.ndarray, ...]:
    """A, B, C, D, K and the innovation covariance from Gamma_i (book Fig. 4.8, steps 4-7).

    Parameters
    ----------
    rows : plantwise.identify.subspace._Rows
        Coefficient rows of the Hankel data by time block (``take(kind, first, last)``).
    Gamma : ndarray (l i, n)
        ``U_1 S_1^(1/2)`` from the SVD of :func:`oblique_perp`.
    feedthrough : bool
        Estimate D (False fixes D = 0).
    stochastic : bool
        Also return K and the innovation covariance (else None, None).

    Returns
    -------
    A, B, C, D : ndarray
        The deterministic part.
    K, Sigma : ndarray or None
        Kalman gain and innovation covariance; None when not asked for or when the
        residual covariances admit no stabilizing Riccati solution (with a warning).
    R : ndarray (l, l)
        Mean square of the output residuals of the state-sequence fit (the R of Q, S, R).

    Raises
    ------
    ExcitationError
        The input rows carry no excitation at all (rank zero).
    """
    i, m, l = rows.horizon, rows.m, rows.l
    n = Gamma.shape[1]
    Up, Uf, Yp = rows.take("u", 0, i), rows.take("u", i, 2 * i), rows.take("y", 0, i)
    Yf, y_i = rows.take("y", i, 2 * i), rows.take("y", i, i + 1)
    inputs = _row_basis(np.vstack([Up, Uf]), "input")
    if inputs.shape[0] == 0:
        raise ExcitationError("the inputs are zero (after detrending): there is nothing to identify B and D from.")
    Z_i = _project(Yf, _row_basis(np.vstack([Up, Yp, Uf])))
    Z_next = _project(rows.take("y", i + 1, 2 * i),
                      _row_basis(np.vstack([Up, Uf, Yp, y_i])))

    def regression(Gam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        G_inv, Gm_inv = _pinv(Gam), _pinv(Gam[:-l])
        lhs = np.vstack([Gm_inv @ Z_next, y_i])
        rhs = np.vstack([G_inv @ Z_i, Uf])
        return lhs, rhs, G_inv, Gm_inv

    lhs, rhs, _, _ = regression(Gamma)
    sol = linalg.lstsq(rhs.T, lhs.T)[0].T
    A, C = sol[:n, :n], sol[n:, :n]
    residuals = lhs - sol @ rhs
    # Gamma from A and C, then B and D from the part of the fit explained by U_f (book eq. 4.62).
    with np.errstate(over="ignore", invalid="ignore"):
        Gamma = _observability(A, C, i)
    _require_finite(i, sol, Gamma)
    lhs, rhs, G_inv, Gm_inv = regression(Gamma)
    P = (lhs - np.vstack([A, C]) @ rhs[:n]) @ inputs.T
    Q = Uf @ inputs.T
    L1, L2 = A @ G_inv, C @ G_inv
    M = np.hstack([np.zeros((n, l)), Gm_inv])
    X = linalg.block_diag(np.eye(l), Gamma[:-l])
    design = np.zeros((P.size, (n + l) * m))
    for k in range(i):
        shift = k * l
        N = np.vstack([np.hstack([M[:, shift:] - L1[:, shift:], np.zeros((n, shift))]),
                       np.hstack([-L2[:, shift:], np.zeros((l, shift))])])
        if k == 0:
            N[n:, :l] += np.eye(l)
        design += np.kron(Q[k * m:(k + 1) * m].T, N @ X)
    free = np.ones((n + l, m), dtype=bool)
    if not feedthrough:
        free[:l] = False
    theta = np.zeros((n + l) * m)
    mask = free.reshape(-1, order="F")
    _require_finite(i, design, P)
    theta[mask] = linalg.lstsq(design[:, mask], P.reshape(-1, order="F"))[0]
    DB = theta.reshape((n + l, m), order="F")
    D, B = DB[:l], DB[l:]
    K = Sigma = None
    cov = residuals @ residuals.T
    if stochastic:
        try:
            K, Sigma = kalman_gain(A, C, cov[:n, :n], cov[n:, n:], cov[:n, n:])
        except NumericalError as exc:
            warnings.warn(f"no Kalman gain: {exc}", PlantwiseWarning, stacklevel=3)
    return A, B, C, D, K, Sigma, cov[n:, n:]
