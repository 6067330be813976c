"""Balanced reduction: Gramians, Hankel singular values, balanced truncation and singular
perturbation approximation (seed Sec. 2.7; Moore 1981, Laub et al. 1987, Liu & Anderson 1989).

Square-root method: with P = L_c L_c^T and Q = L_o L_o^T, the SVD L_o^T L_c = U S V^T gives the
Hankel singular values S and the balancing projections T = L_c V S^-1/2, W = L_o U S^-1/2
(W^T T = I, W^T P W = T^T Q T = S). Truncation keeps the r leading balanced states; the
singular perturbation approximation (SPA) residualizes the others, which keeps the DC gain.
Both are stable for a strictly stable full model and satisfy

    ||G - G_r||_inf <= 2 (sigma_{r+1} + ... + sigma_n)

(each distinct singular value counted once; counting repeated ones again only loosens it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from plantwise.errors import ModelError, StabilityError
from plantwise.models import StateSpace
from plantwise.validation import check_order

__all__ = [
    "gramians",
    "hankel_singular_values",
    "balanced_truncation",
    "ReductionResult",
    "stable_part",
    "stable_split",
    "error_bound",
    "require_stable",
    "psd_factor",
    "balancing_projections",
    "balance_factors",
    "project",
    "residualize",
]


def _dense(M: object) -> np.ndarray:
    return M.toarray() if hasattr(M, "toarray") else np.asarray(M, dtype=float)


def require_stable(model: StateSpace, what: str = "balanced reduction") -> None:
    """Raise StabilityError naming the offending pole if ``model`` is not strictly stable."""
    poles = np.linalg.eigvals(_dense(model.A)) if model.n_states else np.zeros(0)
    if not poles.size:
        return
    if model.is_discrete:
        worst = poles[np.argmax(np.abs(poles))]
        bad = abs(worst) >= 1 - 1e-10
        where = f"|z| = {abs(worst):.6g}"
    else:
        worst = poles[np.argmax(poles.real)]
        bad = worst.real >= -1e-10 * max(1.0, np.max(np.abs(poles)))
        where = f"Re s = {worst.real:.3g}"
    if bad:
        raise StabilityError(
            f"{what} needs a strictly stable model; pole {worst:.6g} ({where}) is not. An integrating or unstable "
            "mode has no finite Gramian: use stable_only=True to reduce only the stable part and keep the rest "
            "exactly, or stabilize the plant (e.g. a pressure-dependent consumer)."
        )


def gramians(model: StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """Controllability and observability Gramians (P, Q) of a strictly stable model.

    Continuous time: A P + P A^T + B B^T = 0, A^T Q + Q A + C^T C = 0; discrete time:
    A P A^T - P + B B^T = 0, A^T Q A - Q + C^T C = 0 (Bartels-Stewart, dense).
    """
    require_stable(model, "the Gramians")
    A, B, C = (_dense(M) for M in (model.A, model.B, model.C))
    if model.is_discrete:
        P = linalg.solve_discrete_lyapunov(A, B @ B.T)
        Q = linalg.solve_discrete_lyapunov(A.T, C.T @ C)
    else:
        P = linalg.solve_continuous_lyapunov(A, -B @ B.T)
        Q = linalg.solve_continuous_lyapunov(A.T, -C.T @ C)
    return (P + P.T) / 2, (Q + Q.T) / 2


def psd_factor(M: np.ndarray) -> np.ndarray:
    """L with L L^T = M for a symmetric positive semidefinite M (eigenvalues below rounding dropped)."""
    w, V = linalg.eigh((M + M.T) / 2)
    keep = w > max(w.max(initial=0.0), 0.0) * M.shape[0] * np.finfo(float).eps
    return V[:, keep] * np.sqrt(w[keep])


def balancing_projections(P: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hankel singular values and the full balancing pair (T, W) with W^T T = I, from P and Q."""
    return balance_factors(psd_factor(P), psd_factor(Q))


def balance_factors(Lc: np.ndarray, Lo: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """As :func:`balancing_projections` from factors P = Lc Lc^T, Q = Lo Lo^T (e.g. low-rank ones)."""
    U, s, Vt = linalg.svd(Lo.T @ Lc, full_matrices=False)
    keep = s > s.max(initial=0.0) * 1e-14 if s.size else np.zeros(0, dtype=bool)
    U, s, Vt = U[:, keep], s[keep], Vt[keep]
    scale = 1.0 / np.sqrt(s)
    return s, Lc @ Vt.T * scale, Lo @ U * scale


def hankel_singular_values(model: StateSpace) -> np.ndarray:
    """sigma_i = sqrt(eig(P Q)), descending (from the square-root factors, not from P Q)."""
    return balancing_projections(*gramians(model))[0]


def project(model: StateSpace, T: np.ndarray, W: np.ndarray, name: str | None = None) -> StateSpace:
    """Petrov-Galerkin projection (W^T A T, W^T B, C T, D)."""
    A, B, C = (_dense(M) for M in (model.A, model.B, model.C))
    return StateSpace(W.T @ A @ T, W.T @ B, C @ T, _dense(model.D), Ts=model.Ts, input_names=model.input_names,
                      output_names=model.output_names, name=name or model.name)


def residualize(model: StateSpace, r: int) -> StateSpace:
    """Singular perturbation approximation keeping the first r states of a (balanced) realization.

    Continuous: the fast states satisfy 0 = A21 x1 + A22 x2 + B2 u; discrete: x2 = A21 x1 + A22 x2 + B2 u.
    The DC gain is kept exactly.
    """
    A, B, C, D = (_dense(M) for M in (model.A, model.B, model.C, model.D))
    A11, A12, A21, A22 = A[:r, :r], A[:r, r:], A[r:, :r], A[r:, r:]
    B1, B2, C1, C2 = B[:r], B[r:], C[:, :r], C[:, r:]
    M = (np.eye(A22.shape[0]) - A22) if model.is_discrete else -A22
    try:
        X = linalg.solve(M, np.hstack([A21, B2]))
    except linalg.LinAlgError:
        raise ModelError("the residualized block is singular; singular perturbation is not defined here.") from None
    XA, XB = X[:, :r], X[:, r:]
    return StateSpace(A11 + A12 @ XA, B1 + A12 @ XB, C1 + C2 @ XA, D + C2 @ XB, Ts=model.Ts,
                      input_names=model.input_names, output_names=model.output_names, name=model.name)


@dataclass(frozen=True)
class ReductionResult:
    """A reduced model with what it came from.

    Attributes
    ----------
    model : StateSpace
        The reduced model.
    hsv : ndarray
        Hankel singular values of the reduced system (or of the subsystem, for structured methods).
    error_bound : float
        2 * sum of the discarded distinct singular values (a bound on ||G - G_r||_inf for
        balanced truncation and SPA of a stable model; NaN where no bound applies).
    T, W : ndarray or None
        Projection bases (reduced states x_r = W^T x).
    """

    model: StateSpace
    hsv: np.ndarray
    error_bound: float
    T: np.ndarray | None = None
    W: np.ndarray | None = None


def error_bound(hsv: np.ndarray, r: int, rtol: float = 1e-9) -> float:
    """2 * sum of the distinct singular values beyond the first r."""
    tail = np.asarray(hsv[r:], dtype=float)
    distinct: list[float] = []
    for s in tail:
        if not distinct or abs(s - distinct[-1]) > rtol * max(abs(s), 1e-300):
            distinct.append(float(s))
    return 2.0 * float(np.sum(distinct))


def stable_split(model: StateSpace) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ordered real Schur form Z^T A Z = [[A11, A12], [0, A22]] (strictly stable poles in A11) and
    the X with A11 X - X A22 + A12 = 0 that decouples the blocks: returns (T, Z1, Z2, X).

    Golub & Van Loan, Matrix Computations, Sec. 7.6: x = Z1 x_s + (Z1 X + Z2) x_u with
    x_s = (Z1^T - X Z2^T) x and x_u = Z2^T x.
    """
    A = _dense(model.A)
    if model.is_discrete:
        T, Z, k = linalg.schur(A, output="real", sort=lambda re, im: np.hypot(re, im) < 1 - 1e-9)
    else:
        T, Z, k = linalg.schur(A, output="real", sort=lambda re, im: re < -1e-9 * max(1.0, np.max(np.abs(A))))
    X = linalg.solve_sylvester(T[:k, :k], -T[k:, k:], -T[:k, k:]) if k < A.shape[0] else np.zeros((k, 0))
    return T, Z[:, :k], Z[:, k:], X


def stable_part(model: StateSpace) -> tuple[StateSpace, StateSpace | None]:
    """Additive split G = G_s + G_u into a strictly stable part and the rest (marginal and unstable poles).

    Returns (G_s, G_u) from :func:`stable_split`; G_u is None when every pole is stable, and it
    carries D.
    """
    T, Z1, Z2, X = stable_split(model)
    k = Z1.shape[1]
    if k == model.n_states:
        return model, None
    B, C, D = (_dense(M) for M in (model.B, model.C, model.D))
    kwargs = dict(Ts=model.Ts, input_names=model.input_names, output_names=model.output_names, name=model.name)
    stable = StateSpace(T[:k, :k], (Z1.T - X @ Z2.T) @ B, C @ Z1, np.zeros_like(D), **kwargs)
    rest = StateSpace(T[k:, k:], Z2.T @ B, C @ (Z1 @ X + Z2), D, **kwargs)
    return stable, rest


def balanced_truncation(
    model: StateSpace,
    order: int | None = None,
    *,
    tol: float | None = None,
    method: str = "truncate",
    stable_only: bool = False,
) -> ReductionResult:
    """Balanced truncation or singular perturbation approximation (square-root method).

    Parameters
    ----------
    model : StateSpace
        Continuous or discrete time, strictly stable (unless ``stable_only``).
    order : int, optional
        Reduced order r; or give ``tol`` to keep the states whose bound 2 sum sigma_tail stays below it.
    method : {"truncate", "spa"}
        Truncation (exact at infinite frequency) or singular perturbation (exact at DC).
    stable_only : bool
        Reduce only the stable part and keep the marginal and unstable poles exactly (the reduced
        order then counts the kept poles too); the error bound is that of the stable part.

    Raises
    ------
    StabilityError
        A pole on or outside the stability boundary and ``stable_only`` False.
    ModelError
        An order outside 0..n, or neither/both of ``order`` and ``tol``.

    Examples
    --------
    >>> import numpy as np
    >>> g = StateSpace(np.diag([-1.0, -10.0]), [[1.0], [1.0]], [[1.0, 1.0]], Ts=None)
    >>> round(balanced_truncation(g, 1).error_bound, 6)
    0.064657
    """
    if method not in ("truncate", "spa"):
        raise ModelError(f"method must be 'truncate' or 'spa'; got {method!r}.")
    if (order is None) == (tol is None):
        raise ModelError("give exactly one of order and tol.")
    rest = None
    work = model
    if stable_only:
        work, rest = stable_part(model)
    n_rest = 0 if rest is None else rest.n_states
    require_stable(work)
    hsv, T, W = balancing_projections(*gramians(work))
    if order is not None:
        order = check_order(order, "order", 0)
        if order > model.n_states:
            raise ModelError(f"order {order} exceeds the model's {model.n_states} states.")
        if order < n_rest:
            raise ModelError(f"order {order} is below the {n_rest} marginal/unstable poles that are kept exactly.")
        r = min(order - n_rest, hsv.size)
    else:
        r = next((k for k in range(hsv.size + 1) if error_bound(hsv, k) <= tol), hsv.size)
    if method == "truncate":
        reduced = project(work, T[:, :r], W[:, :r])
    else:
        reduced = residualize(project(work, T, W), r)
    if rest is not None:
        reduced = reduced.parallel(rest) if reduced.n_states else rest
        reduced = StateSpace(*(_dense(M) for M in (reduced.A, reduced.B, reduced.C, reduced.D)), Ts=model.Ts,
                             input_names=model.input_names, output_names=model.output_names, name=model.name)
    return ReductionResult(reduced, hsv, error_bound(hsv, r), T[:, :r], W[:, :r])
