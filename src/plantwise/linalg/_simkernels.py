"""Compiled inner loops of discrete-time state-space simulation.

Private module: :meth:`plantwise.models.StateSpace.simulate` and the regressions of
:mod:`plantwise.linalg.regression` validate every argument and call these kernels with
C-contiguous float64 arrays only.

The dense kernel takes the *transposed* matrices (``At = A.T`` etc., each
C-contiguous). Then ``x_next = A x`` is accumulated as a sum of columns of
``A``, ``x_next += A[:, j] * x[j]``, whose inner loop runs over contiguous
memory with independent accumulators. LLVM vectorizes that loop without
``fastmath`` (no reassociation of a reduction is needed), so results are
deterministic and differ from ``numpy.dot`` only by rounding order.

The sparse kernel takes CSR triplets ``(data, indices, indptr)`` of ``A``,
``B`` and ``C`` and a dense ``D``; its cost per sample is proportional to the
number of stored entries.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["simulate_dense", "simulate_csr"]


@njit(cache=True)
def simulate_dense(At, Bt, Ct, Dt, u, x0, x_out):  # pragma: no cover - compiled
    """Simulate ``x[k+1] = A x[k] + B u[k]``, ``y[k] = C x[k] + D u[k]``.

    ``At`` (n, n), ``Bt`` (m, n), ``Ct`` (n, p), ``Dt`` (m, p) are the
    transposes; ``u`` (N, m); ``x0`` (n,). ``x_out`` is (N, n) to receive the
    states x[0..N-1], or (0, n) to skip storing them. Returns ``(y, x_N)``.
    """
    n_samples = u.shape[0]
    n = At.shape[0]
    m = Bt.shape[0]
    p = Ct.shape[1]
    store = x_out.shape[0] == n_samples
    y = np.empty((n_samples, p))
    x = x0.copy()
    x_next = np.empty(n)
    acc_y = np.empty(p)
    for k in range(n_samples):
        for i in range(p):
            acc_y[i] = 0.0
        for j in range(n):
            xj = x[j]
            for i in range(p):
                acc_y[i] += Ct[j, i] * xj
        for j in range(m):
            uj = u[k, j]
            for i in range(p):
                acc_y[i] += Dt[j, i] * uj
        for i in range(p):
            y[k, i] = acc_y[i]
        if store:
            for i in range(n):
                x_out[k, i] = x[i]
        for i in range(n):
            x_next[i] = 0.0
        for j in range(n):
            xj = x[j]
            for i in range(n):
                x_next[i] += At[j, i] * xj
        for j in range(m):
            uj = u[k, j]
            for i in range(n):
                x_next[i] += Bt[j, i] * uj
        x, x_next = x_next, x
    return y, x


@njit(cache=True)
def simulate_csr(
    a_data, a_indices, a_indptr,
    b_data, b_indices, b_indptr,
    c_data, c_indices, c_indptr,
    D, u, x0, x_out,
):  # pragma: no cover - compiled
    """Sparse counterpart of :func:`simulate_dense` with CSR ``A``, ``B``, ``C``.

    ``D`` is dense (p, m) and used as is (not transposed). Returns ``(y, x_N)``.
    """
    n_samples = u.shape[0]
    n = x0.shape[0]
    m = u.shape[1]
    p = D.shape[0]
    store = x_out.shape[0] == n_samples
    y = np.empty((n_samples, p))
    x = x0.copy()
    x_next = np.empty(n)
    for k in range(n_samples):
        for i in range(p):
            acc = 0.0
            for q in range(c_indptr[i], c_indptr[i + 1]):
                acc += c_data[q] * x[c_indices[q]]
            for j in range(m):
                acc += D[i, j] * u[k, j]
            y[k, i] = acc
        if store:
            for i in range(n):
                x_out[k, i] = x[i]
        for i in range(n):
            acc = 0.0
            for q in range(a_indptr[i], a_indptr[i + 1]):
                acc += a_data[q] * x[a_indices[q]]
            for q in range(b_indptr[i], b_indptr[i + 1]):
                acc += b_data[q] * u[k, b_indices[q]]
            x_next[i] = acc
        x, x_next = x_next, x
    return y, x
