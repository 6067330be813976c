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
from scipy.linalg import lapack

from plantwise.errors import ModelError
from plantwise.linalg import lyapunov
from plantwise.linalg.stability import require_stable, stable_poles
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
    "require_stable_model",
    "psd_factor",
    "balancing_projections",
    "balance_factors",
    "project",
    "residualize",
]


def _dense(M: object) -> np.ndarray:
    return M.toarray() if hasattr(M, "toarray") else np.asarray(M, dtype=float)


# What a user can do when balanced reduction meets an integrating or unstable mode.
_STABLE_ONLY = (
    "use stable_only=True to reduce only the stable part and keep the rest exactly, or stabilize the "
    "plant (e.g. a pressure-dependent consumer)"
)


def _statespace(model: object, what: str) -> StateSpace:
    if not isinstance(model, StateSpace):
        raise ModelError(f"{what} needs a plantwise StateSpace; got {type(model).__name__} "
                         "(convert a polynomial model with to_statespace()).")
    return model


def require_stable_model(model: StateSpace, what: str = "balanced reduction") -> None:
    """Raise StabilityError naming the offending pole unless ``model`` is strictly stable.

    Parameters
    ----------
    model : StateSpace
        The model to be reduced.
    what : str, default "balanced reduction"
        The operation, for the message.

    Returns
    -------
    None

    Raises
    ------
    StabilityError
        By :func:`plantwise.linalg.stability.require_stable`, with the advice to pass
        ``stable_only=True``.
    """
    model = _statespace(model, what)
    require_stable(model.A, discrete=model.is_discrete, what=what, remedy=_STABLE_ONLY)


def gramians(model: StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """Controllability and observability Gramians (P, Q) of a strictly stable model.

    Parameters
    ----------
    model : StateSpace
        Continuous or discrete time, strictly stable.

    Returns
    -------
    P, Q : ndarray, shape (n, n)
        Continuous time: A P + P A^T + B B^T = 0, A^T Q + Q A + C^T C = 0; discrete time:
        A P A^T - P + B B^T = 0, A^T Q A - Q + C^T C = 0 (Bartels-Stewart, dense;
        :func:`plantwise.linalg.lyapunov.gramians`).

    Raises
    ------
    StabilityError
        If the model is not strictly stable.
    """
    model = _statespace(model, "computing the Gramians")
    return lyapunov.gramians(model.A, model.B, model.C, discrete=model.is_discrete)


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


def _state_scaled(model: StateSpace) -> tuple[StateSpace, np.ndarray]:
    """The model in state coordinates x = D x' balanced by LAPACK's gebal (A' = D^-1 A D), and d = diag(D).

    Hankel singular values and the reduced model do not depend on the coordinates; the Gramians
    of a model whose entries span 200 orders of magnitude overflow in the original ones.
    """
    A = _dense(model.A)
    if A.shape[0] == 0:
        return model, np.ones(0)
    _, _, _, d, _ = lapack.dgebal(A, permute=0, scale=1)
    d = np.asarray(d, dtype=float)
    if np.all(d == 1.0):
        return model, d
    scaled = StateSpace(A * d[None, :] / d[:, None], _dense(model.B) / d[:, None], _dense(model.C) * d[None, :],
                        _dense(model.D), Ts=model.Ts, input_names=model.input_names, output_names=model.output_names,
                        name=model.name)
    return scaled, d


def hankel_singular_values(model: StateSpace) -> np.ndarray:
    """Hankel singular values sigma_i = sqrt(eig(P Q)) of a strictly stable model.

    Parameters
    ----------
    model : StateSpace
        Continuous or discrete time, strictly stable.

    Returns
    -------
    ndarray
        Descending; computed from the square-root factors of P and Q, not from P Q.

    Raises
    ------
    StabilityError
        If the model is not strictly stable.
    """
    model = _statespace(model, "computing the Hankel singular values")
    return balancing_projections(*gramians(_state_scaled(model)[0]))[0]


def project(model: StateSpace, T: np.ndarray, W: np.ndarray, name: str | None = None) -> StateSpace:
    """Petrov-Galerkin projection (W^T A T, W^T B, C T, D); dead times are kept as they are."""
    A, B, C = (_dense(M) for M in (model.A, model.B, model.C))
    return StateSpace(W.T @ A @ T, W.T @ B, C @ T, _dense(model.D), Ts=model.Ts, input_names=model.input_names,
                      output_names=model.output_names, name=name or model.name, input_delay=model.input_delay,
                      output_delay=model.output_delay)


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
                      input_names=model.input_names, output_names=model.output_names, name=model.name,
                      input_delay=model.input_delay, output_delay=model.output_delay)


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
    """The balanced-truncation bound 2 * (sum of the distinct singular values beyond the first r).

    Parameters
    ----------
    hsv : array_like
        Hankel singular values, descending.
    r : int
        Reduced order.
    rtol : float, default 1e-9
        Values this close (relatively) to the previous one count as repeated.

    Returns
    -------
    float
        A bound on ||G - G_r||_inf for balanced truncation and SPA of a stable model.

    Examples
    --------
    >>> error_bound([3.0, 1.0, 1.0, 0.5], 1)
    3.0
    """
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
    scale = float(np.linalg.norm(A, 1)) if A.size else 0.0
    T, Z, k = linalg.schur(
        A, output="real", sort=lambda re, im: stable_poles(re + 1j * im, scale, discrete=model.is_discrete)
    )
    X = linalg.solve_sylvester(T[:k, :k], -T[k:, k:], -T[:k, k:]) if k < A.shape[0] else np.zeros((k, 0))
    return T, Z[:, :k], Z[:, k:], X


def stable_part(model: StateSpace) -> tuple[StateSpace, StateSpace | None]:
    """Additive split G = G_s + G_u into a strictly stable part and the rest (marginal and unstable poles).

    Parameters
    ----------
    model : StateSpace
        Any model.

    Returns
    -------
    G_s : StateSpace
        The strictly stable part (by :func:`plantwise.linalg.stability.stable_poles`), D = 0.
    G_u : StateSpace or None
        The marginal and unstable part with D; None when every pole is stable.

    Notes
    -----
    From the ordered real Schur form and a Sylvester equation (:func:`stable_split`).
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

    A model with dead times has its rational part reduced and keeps its delays: the Hankel
    singular values and the error bound are those of the delay-free dynamics, and the bound holds
    for the delayed models too (a delay does not change the H-infinity norm of a channel's error).

    Returns
    -------
    ReductionResult
        The reduced model, the Hankel singular values, the error bound and the projection bases.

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
    model = _statespace(model, "balanced truncation")
    # Dead times stay outside the reduced dynamics: the rational part is reduced, the delays kept.
    delays, model = (model.input_delay, model.output_delay), model.delay_free()
    if method not in ("truncate", "spa"):
        raise ModelError(f"method must be 'truncate' or 'spa'; got {method!r}.")
    if (order is None) == (tol is None):
        raise ModelError("give exactly one of order and tol.")
    if tol is not None and (isinstance(tol, bool) or not isinstance(tol, (int, float, np.floating))
                            or not np.isfinite(tol) or tol < 0):
        raise ModelError(f"tol must be a finite number >= 0 (a bound on the H-infinity error); got {tol!r}.")
    rest = None
    work = model
    if stable_only:
        work, rest = stable_part(model)
    n_rest = 0 if rest is None else rest.n_states
    require_stable_model(work)
    work, d = _state_scaled(work)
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
    if any(delays[0]) or any(delays[1]):
        reduced = reduced.with_delays(*delays)
    # the bases in the original state coordinates: x = D x', so T = D T' and W = D^-1 W'
    return ReductionResult(reduced, hsv, error_bound(hsv, r), d[:, None] * T[:, :r], W[:, :r] / d[:, None])
