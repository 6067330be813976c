"""Markov parameters of a state-space model: h_0 = D, h_k = C A^(k-1) B.

The one routine behind every impulse response of plantwise (discrete-time
:meth:`plantwise.models.StateSpace.impulse`, the FIR description of a state-space estimate,
the realization step of P4SID). The Markov parameters are the coefficients of
G(z) = D + sum_k C A^(k-1) B z^-k (seed Sec. 2.5; Ljung 1999, Sec. 4.3).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from plantwise.errors import ModelError

__all__ = ["markov_parameters"]


def markov_parameters(A: Any, B: Any, C: Any, D: Any, n: int) -> np.ndarray:
    """The first ``n`` Markov parameters h_0 = D, h_k = C A^(k-1) B.

    Parameters
    ----------
    A : ndarray or scipy.sparse matrix, shape (n_x, n_x)
        State matrix; a sparse A stays sparse (one sparse product per step).
    B : ndarray or scipy.sparse matrix, shape (n_x, m)
        Input matrix.
    C : ndarray or scipy.sparse matrix, shape (l, n_x)
        Output matrix.
    D : ndarray, shape (l, m)
        Feedthrough.
    n : int
        Number of parameters (>= 1).

    Returns
    -------
    ndarray, shape (n, l, m)
        ``h[k]``; ``h[:, i, j]`` is the unit-pulse response from input j to output i.

    Raises
    ------
    ModelError
        The matrices do not fit together or ``n`` < 1.

    Notes
    -----
    X_1 = B, X_(k+1) = A X_k and h_k = C X_k: n - 1 products of A with an (n_x, m) block,
    O(n nnz(A) m) flops for a sparse A, never a matrix power.

    Examples
    --------
    >>> markov_parameters([[0.5]], [[1.0]], [[2.0]], [[1.0]], 4)[:, 0, 0]
    array([1. , 2. , 1. , 0.5])
    """
    A = A if sp.issparse(A) else np.atleast_2d(np.asarray(A, dtype=float))
    X = B.toarray() if sp.issparse(B) else np.atleast_2d(np.asarray(B, dtype=float))
    C = C if sp.issparse(C) else np.atleast_2d(np.asarray(C, dtype=float))
    D = np.atleast_2d(np.asarray(D.toarray() if sp.issparse(D) else D, dtype=float))
    n_x, m = X.shape
    l = C.shape[0]
    if A.shape != (n_x, n_x) or C.shape[1] != n_x or D.shape != (l, m):
        raise ModelError(
            f"markov_parameters: A {A.shape}, B {X.shape}, C {C.shape}, D {D.shape} do not form a state-space "
            "model (A (n, n), B (n, m), C (l, n), D (l, m))."
        )
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ModelError(f"n must be an integer >= 1; got {n!r}.")
    out = np.empty((int(n), l, m))
    out[0] = D
    for k in range(1, int(n)):
        out[k] = C @ X
        X = A @ X
    return out
