"""Global maximization of a quadratic over an ellipsoid (one quadratic constraint).

The LQID perturbation (seed Sec. 2.8) maximizes a convex quadratic -- the squared difference
of two models' predicted outputs, or an information measure -- subject to the relaxed-LQ
constraint, which is an ellipsoid around the LQ input trajectory. With a single quadratic
constraint the S-lemma makes the Lagrangian dual exact, so the problem is a trust-region
subproblem with a global solution characterized by the secular equation (Moré & Sorensen 1983);
no local NLP solver is needed and none is used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from plantwise.errors import ModelError, NumericalError
from plantwise.validation import as_matrix

__all__ = ["EllipsoidMaximum", "maximize_quadratic_on_ellipsoid", "maximize_norm_on_ellipsoid"]


@dataclass(frozen=True)
class EllipsoidMaximum:
    """Solution of ``max d'Wd + 2 w'd  s.t.  d'Hd <= r``.

    Attributes
    ----------
    delta : ndarray, shape (n,)
        Global maximizer.
    value : float
        Objective ``delta' W delta + 2 w' delta`` at the maximizer.
    multiplier : float
        Lagrange multiplier ``lam >= 0`` of the constraint in the ``H``-whitened problem.
    hard_case : bool
        True when the linear term has no component on the leading eigenspace (the trust-region
        "hard case"); the maximizer then is not unique (``-delta`` direction on that eigenspace
        gives the same value).
    """

    delta: np.ndarray
    value: float
    multiplier: float
    hard_case: bool


def maximize_quadratic_on_ellipsoid(
    W: np.ndarray, w: np.ndarray, H: np.ndarray, r: float, rtol: float = 1e-12
) -> EllipsoidMaximum:
    """Globally maximize ``d'Wd + 2 w'd`` over the ellipsoid ``d'Hd <= r``.

    Parameters
    ----------
    W : ndarray, shape (n, n)
        Symmetric objective matrix (any inertia; PSD for the LQID objectives).
    w : ndarray, shape (n,)
        Linear term.
    H : ndarray, shape (n, n)
        Symmetric positive definite constraint matrix (``H2`` of seed Sec. 2.8).
    r : float
        Radius, ``r >= 0``; ``r = 0`` returns ``d = 0``.
    rtol : float
        Relative tolerance of the secular-equation root and of the hard-case test.

    Returns
    -------
    EllipsoidMaximum

    Raises
    ------
    ModelError
        Shapes do not match or ``r < 0``.
    NumericalError
        ``H`` is not positive definite.

    Notes
    -----
    With ``H = L L'`` and ``d = L^-T z`` the problem is ``max z'Az + 2b'z, ||z|| <= rho`` with
    ``A = L^-1 W L^-T``, ``b = L^-1 w``, ``rho = sqrt(r)``. Global optimality (trust-region
    theorem, exact by the S-lemma): ``(lam I - A) z = b``, ``lam I - A`` PSD, ``lam >= 0`` and
    ``lam (rho - ||z||) = 0``. In the eigenbasis ``A = V diag(a) V'`` with ``beta = V'b``,
    ``z_i = beta_i / (lam - a_i)``; ``lam > max(a_max, 0)`` is the root of the secular equation
    ``1/||z(lam)|| = 1/rho`` (monotone, nearly linear, bracketed by ``a_max + ||b||/rho``). In the
    hard case (``beta`` vanishes on the top eigenspace and ``||z(a_max)|| <= rho``) ``lam = a_max``
    and the top eigenvector fills up the norm. Cost: one Cholesky and one symmetric eigen-
    decomposition, O(n^3), plus a scalar root search.
    """
    H = as_matrix(H, "H")
    n = H.shape[0]
    W = as_matrix(W, "W", (n, n))
    w = np.asarray(w, dtype=float).reshape(-1)
    if H.shape != (n, n) or w.shape != (n,):
        raise ModelError(f"H must be square and w of length {n}; got H {H.shape}, w {w.shape}.")
    if not np.isfinite(r) or r < 0:
        raise ModelError(f"the ellipsoid radius r must be finite and >= 0; got {r!r}.")
    try:
        L = np.linalg.cholesky((H + H.T) / 2)
    except np.linalg.LinAlgError:
        raise NumericalError("H is not positive definite; the relaxed-LQ constraint needs R > 0.") from None
    if r == 0.0:
        return EllipsoidMaximum(np.zeros(n), 0.0, np.inf, False)
    rho = np.sqrt(r)
    Li_W = np.linalg.solve(L, (W + W.T) / 2)
    A = np.linalg.solve(L, Li_W.T).T
    A = (A + A.T) / 2
    b = np.linalg.solve(L, w)
    a, V = np.linalg.eigh(A)
    beta = V.T @ b
    a_max = float(a[-1])
    scale = max(abs(a_max), float(np.max(np.abs(a))), np.linalg.norm(b) / rho, np.finfo(float).tiny)
    top = a >= a_max - 1e-10 * scale
    hard = False
    if a_max < 0 and np.linalg.norm(beta / a) <= rho:
        lam = 0.0
        z = V @ (beta / (-a))
    else:
        base = max(a_max, 0.0)
        beta_top = np.linalg.norm(beta[top])
        rest = ~top
        z_rest_norm = np.linalg.norm(beta[rest] / (base - a[rest])) if np.any(rest) else 0.0
        if beta_top <= rtol * max(np.linalg.norm(beta), scale * rho) and base == a_max and z_rest_norm <= rho:
            hard = True
            lam = a_max
            coef = np.zeros(n)
            coef[rest] = beta[rest] / (a_max - a[rest])
            k = int(np.flatnonzero(top)[-1])
            coef[k] = np.sqrt(max(rho**2 - z_rest_norm**2, 0.0))
            z = V @ coef
        else:

            def secular(lam_: float) -> float:
                return 1.0 / np.linalg.norm(beta / (lam_ - a)) - 1.0 / rho

            # ||z(lam)|| <= ||b|| / (lam - a_max) gives the upper end of the bracket
            hi = base + (1 + 1e-6) * np.linalg.norm(b) / rho
            lo = np.nextafter(a_max, np.inf) if base == a_max else 0.0
            if secular(lo) >= 0:
                lam = lo
            else:
                lam = brentq(secular, lo, hi, xtol=4 * np.finfo(float).eps * max(1.0, abs(hi)),
                             rtol=4 * np.finfo(float).eps, maxiter=500)
            z = V @ (beta / (lam - a))
    norm_z = np.linalg.norm(z)
    if norm_z > rho:
        z *= rho / norm_z
    delta = np.linalg.solve(L.T, z)
    q = float(delta @ H @ delta)
    if q > r:
        delta *= np.sqrt(r / q)
    value = float(delta @ W @ delta + 2 * w @ delta)
    return EllipsoidMaximum(delta, value, float(lam), hard)


def maximize_norm_on_ellipsoid(M: np.ndarray, m: np.ndarray, H: np.ndarray, r: float) -> EllipsoidMaximum:
    """Globally maximize ``||M d + m||^2`` over ``d'Hd <= r`` (the LQID objective, seed Sec. 2.8).

    The returned ``value`` is ``||M d + m||^2``. See :func:`maximize_quadratic_on_ellipsoid`.

    Parameters
    ----------
    M : ndarray, shape (p, h)
        Linear map of the objective.
    m : ndarray, shape (p,)
        Offset of the objective.
    H : ndarray, shape (h, h)
        Symmetric positive definite shape of the ellipsoid.
    r : float
        Radius ``r >= 0`` of ``d'Hd <= r``.

    Returns
    -------
    EllipsoidMaximum

    Raises
    ------
    ModelError
        ``M`` and ``m`` do not fit together.
    """
    M = np.atleast_2d(np.asarray(M, dtype=float))
    m = np.asarray(m, dtype=float).reshape(-1)
    if M.shape[0] != m.shape[0]:
        raise ModelError(f"M has {M.shape[0]} rows but m has {m.shape[0]} entries.")
    sol = maximize_quadratic_on_ellipsoid(M.T @ M, M.T @ m, H, r)
    resid = M @ sol.delta + m
    return EllipsoidMaximum(sol.delta, float(resid @ resid), sol.multiplier, sol.hard_case)
