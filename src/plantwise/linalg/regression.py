"""B, D and the initial states for a fixed (A, C): one linear least-squares regression.

For fixed A and C the outputs of ``x(t+1) = A x + B u + K e``, ``y = C x + D u + e`` are
linear in the entries of B, D and in each experiment's initial state x0:

- output-error form (no K): ``y(t) = C A^t x0 + sum_{r,j} b_rj (C xi_rj)(t) + D u(t) + v(t)``,
  with xi_rj the state of (A, e_r) driven by u_j;
- predictor form (with K): the same with A replaced by ``A - K C``, the feedthrough columns
  reduced by the response of (A - K C, K) to them, and the target ``y - y_K`` with y_K the
  response of (A - K C, K, C) to y; its residuals are the white innovations e.

Every regressor column is a simulation of an n-state system, so the regression costs
O(N l p) memory for p = n m + l m + n E unknowns. Seed Sec. 2.5.1 step 5 (B, D by least
squares for subspace methods); Ljung (1999), Sec. 9.2, for the covariance of the two-step
generalized least squares; the cascade methods of seed Sec. 2.6 (criterion (8)) use the
same regression with some rows of B fixed at zero and weighted outputs.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import linalg

from plantwise.errors import DataError, PlantwiseWarning
from plantwise.linalg.kalman import simulate

__all__ = ["FixedPairRegression", "fixed_pair_regression"]


@dataclass(frozen=True)
class FixedPairRegression:
    """The solution of :func:`fixed_pair_regression`.

    Attributes
    ----------
    B : ndarray (n, m)
        Input matrix (zero in the rows that were not free).
    D : ndarray (l, m)
        Feedthrough (zero without ``feedthrough``).
    x0 : ndarray (E, n)
        Initial state of each experiment.
    residuals : tuple of ndarray (N_k, l)
        Per experiment, the unweighted residuals ``y - y_hat`` of the final fit (the
        innovations in the predictor form).
    criterion : ndarray
        The residual vector the final least squares minimized (weighted), flattened.
    covariance : ndarray (p_BD, p_BD) or None
        Covariance of the free entries of [vec(B); vec(D)] (columns stacked) from the
        two-step generalized least squares, conditional on A, C, K; None unless asked for.
    """

    B: np.ndarray
    D: np.ndarray
    x0: np.ndarray
    residuals: tuple[np.ndarray, ...]
    criterion: np.ndarray
    covariance: np.ndarray | None


def fixed_pair_regression(
    A: Any,
    C: Any,
    experiments: Sequence[tuple[np.ndarray, np.ndarray]],
    *,
    K: Any = None,
    feedthrough: bool = True,
    free_rows: Sequence[int] | None = None,
    output_weights: Any = None,
    covariance: bool = False,
) -> FixedPairRegression:
    """Least squares for B, D and every experiment's initial state, with A and C (and K) fixed.

    Parameters
    ----------
    A : array_like (n, n)
        State matrix.
    C : array_like (l, n)
        Output matrix.
    experiments : sequence of (u, y)
        Each experiment's inputs (N_k, m) and outputs (N_k, l).
    K : array_like (n, l), optional
        Kalman gain: regress in the predictor form (white residuals). Output-error form without.
    feedthrough : bool, default True
        Estimate D; False fixes D = 0.
    free_rows : sequence of int, optional
        The rows of B that are estimated (all by default); the others are fixed at zero.
    output_weights : array_like (l,), optional
        Weights w of the outputs: the criterion is ``sum_t ||diag(w) (y(t) - y_hat(t))||^2``.
    covariance : bool, default False
        Two-step generalized least squares: re-weight by the inverse covariance of the first
        step's residuals and return the covariance of the free entries of B and D (meaningful
        in the predictor form, whose residuals are white).

    Returns
    -------
    FixedPairRegression
        B, D, the initial states, the residuals and (optionally) the covariance.

    Raises
    ------
    DataError
        If an experiment's inputs or outputs do not have m and l columns.

    Notes
    -----
    Column order of the unknowns: B[:, 0] (free rows), B[:, 1], ..., D[:, 0], ...,
    then the n initial states of each experiment. The caller checks that A (or A - K C)
    is stable; otherwise the regressors grow without bound.
    """
    A, C = np.atleast_2d(np.asarray(A, dtype=float)), np.atleast_2d(np.asarray(C, dtype=float))
    n, l = A.shape[0], C.shape[0]
    rows = list(range(n)) if free_rows is None else [int(r) for r in free_rows]
    m = experiments[0][0].shape[1]
    for u, y in experiments:
        if u.shape[1] != m or y.shape[1] != l or u.shape[0] != y.shape[0]:
            raise DataError(f"every experiment needs inputs (N, {m}) and outputs (N, {l}); "
                            f"got {u.shape} and {y.shape}.")
    K = None if K is None else np.atleast_2d(np.asarray(K, dtype=float))
    A_bar = A if K is None else A - K @ C
    n_exp = len(experiments)

    def response(G: np.ndarray, v: np.ndarray) -> np.ndarray:
        return simulate(A_bar, G, C, np.zeros((l, G.shape[1])), v)[0]

    blocks, targets = [], []
    for e, (u, y) in enumerate(experiments):
        N = u.shape[0]
        cols = [response(np.eye(n)[:, [r]], u[:, j]) for j in range(m) for r in rows]
        if feedthrough:
            for j in range(m):
                for k in range(l):
                    col = np.zeros((N, l))
                    col[:, k] = u[:, j]
                    if K is not None:
                        col -= response(K[:, [k]], u[:, j])
                    cols.append(col)
        for r in range(n * n_exp):
            col = np.zeros((N, l))
            if r // n == e:
                col = simulate(A_bar, np.zeros((n, 1)), C, np.zeros((l, 1)), np.zeros((N, 1)),
                               x0=np.eye(n)[r % n])[0]
            cols.append(col)
        blocks.append(np.stack(cols, axis=2))
        known = np.zeros((N, l)) if K is None else simulate(A_bar, K, C, np.zeros((l, l)), y)[0]
        targets.append(y - known)
    phi = phi_raw = np.concatenate(blocks)  # (N, l, p)
    target = target_raw = np.concatenate(targets)
    if output_weights is not None:
        w = np.asarray(output_weights, dtype=float).reshape(l)
        phi = phi * w[None, :, None]
        target = target * w[None, :]
    p = phi.shape[2]
    theta = linalg.lstsq(phi.reshape(-1, p), target.reshape(-1))[0]
    criterion = target - phi @ theta
    cov = None
    if covariance:
        try:
            W = np.linalg.cholesky(np.linalg.inv(np.cov(criterion, rowvar=False).reshape(l, l))).T
            phi_w = np.einsum("kl,nlp->nkp", W, phi).reshape(-1, p)
            target_w = np.einsum("kl,nl->nk", W, target).reshape(-1)
            theta_w = linalg.lstsq(phi_w, target_w)[0]
            n_bd = len(rows) * m + (l * m if feedthrough else 0)
            cov = np.linalg.inv(phi_w.T @ phi_w)[:n_bd, :n_bd]
        except np.linalg.LinAlgError:
            warnings.warn(
                "the B, D regression has no covariance: its residuals are (nearly) singular across outputs or its "
                "regressor is rank deficient (a perfect fit, or outputs that repeat one another).",
                PlantwiseWarning, stacklevel=3,
            )
        else:
            theta, criterion = theta_w, target_w - phi_w @ theta_w
    B = np.zeros((n, m))
    B[rows, :] = theta[: len(rows) * m].reshape(m, len(rows)).T
    offset = len(rows) * m
    D = theta[offset : offset + l * m].reshape(m, l).T if feedthrough else np.zeros((l, m))
    offset += l * m if feedthrough else 0
    fitted = target_raw - phi_raw @ theta
    bounds = np.cumsum([0] + [u.shape[0] for u, _ in experiments])
    residuals = tuple(fitted[a:b] for a, b in zip(bounds[:-1], bounds[1:]))
    return FixedPairRegression(B, D, theta[offset:].reshape(n_exp, n), residuals, criterion.reshape(-1), cov)
