"""Streaming TSQR of the block-Hankel data matrix: R with R^T R = H H^T, stably (seed Sec. 2.5).

The Gram H H^T of :mod:`plantwise.linalg.gram` squares the condition number of
the data; on poorly excited or nearly collinear data its Cholesky factor loses
the small singular values, or does not exist. A QR factorization of H^T does
not square anything. H^T is never formed whole: row t of H^T is the window
[z(t)^T, z(t+1)^T, ..., z(t+2i-1)^T] of 2i consecutive samples, so each chunk
gives the rows of the windows that end in it (it is read with the 2i-1 samples
before it), and the R factors of the chunks are combined by QR of stacked
factors (Demmel et al. 2012, "TSQR"): serially by folding each block of window
rows into the running R, on a Dask cluster as a reduction tree.

References
----------
J. Demmel, L. Grigori, M. Hoemmen, J. Langou, "Communication-optimal parallel and
sequential QR and LU factorizations", SIAM J. Sci. Comput. 34(1), 2012.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy import linalg
from scipy.linalg import lapack

from plantwise.errors import NumericalError
from plantwise.linalg._passes import run_pass
from plantwise.linalg.execution import Execution, as_execution
from plantwise.linalg.chunks import ChunkSource, require_chunk_source
from plantwise.validation import check_order

__all__ = ["hankel_r_factor"]


def _qr_rows(width: int) -> int:
    """Window rows folded into the running R at a time: a few times its width, a few MB."""
    return max(1024, 4 * width)


def _r(a: np.ndarray) -> np.ndarray:
    """The R factor (min(rows, cols) x cols) of ``a``, which is overwritten."""
    # mode="raw" returns the economic R without the (rows x cols) triangle that mode="r" builds.
    return linalg.qr(a, mode="raw", overwrite_a=True, check_finite=False)[1]


def _triangle_qr(R: np.ndarray, B: np.ndarray, triangular: bool) -> np.ndarray:
    """R factor of [R; B] for a square upper-triangular R, by LAPACK's triangular-pentagonal QR.

    dtpqrt never touches the zeros of R (nor, for an upper-triangular B, those of B): for
    a block of m rows it costs 2 m n^2 flops instead of 2 (m + n) n^2 for the QR of the stack.
    """
    n = R.shape[1]
    out, _, _, info = lapack.dtpqrt(
        n if triangular else 0, min(64, n), np.asfortranarray(R), np.asfortranarray(B),
        overwrite_a=1, overwrite_b=1,
    )
    if info != 0:
        raise NumericalError(f"LAPACK dtpqrt failed (info={info}) on the stacked R factors.")
    return np.triu(out)


def _fold(R: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """R factor of [R; rows] for a running R and a block of new rows."""
    if R.shape[0] < R.shape[1]:  # R not yet square (fewer rows so far than columns)
        stacked = np.vstack([R, rows])
        return stacked if stacked.shape[0] == 0 else _r(stacked)
    return _triangle_qr(R, rows, triangular=False)


def _stack_r(r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """R of [r1; r2]: the TSQR combination step."""
    if r1.shape[0] < r2.shape[0]:
        r1, r2 = r2, r1
    if r1.shape[0] == r2.shape[0] == r1.shape[1]:
        return _triangle_qr(r1, r2, triangular=True)
    return _fold(r1, r2)


def _chunk_r(prefix: np.ndarray, u: np.ndarray, y: np.ndarray, lags: int) -> np.ndarray:
    """R of the Hankel rows (windows of ``lags`` samples) that end in the chunk (u, y)."""
    z = np.concatenate([prefix, np.hstack([u, y])])
    q = z.shape[1]
    width = lags * q
    count = z.shape[0] - lags + 1
    R = np.zeros((0, width))
    if count <= 0:
        return R
    # Row t of the view is z(t..t+lags-1) flattened: consecutive in memory, no copy.
    windows = sliding_window_view(z.ravel(), width)[::q]
    step = _qr_rows(width)
    for start in range(0, count, step):
        R = _fold(R, windows[start : start + step])
    return R


def hankel_r_factor(
    source: ChunkSource,
    horizon: int,
    *,
    execution: Execution | None = None,
) -> tuple[np.ndarray, int]:
    """Upper-triangular R with R^T R = H H^T for the stacked block-Hankel matrix, by streaming TSQR.

    Parameters
    ----------
    source : ChunkSource
        As for :func:`plantwise.linalg.gram.hankel_gram`; experiments are never joined.
    horizon : int
        i >= 1.
    execution : Execution, optional
        As for :func:`plantwise.linalg.gram.hankel_gram`: on a cluster the chunk QRs run as
        Dask tasks and their R factors are combined in a tree on the workers.

    Returns
    -------
    R : ndarray, shape (2iq, 2iq)
        Upper triangular with diag(R) >= 0, rows and columns in time-block order
        (block k = [u(k); y(k)], k = 0..2i-1, inputs first), so that R^T R = H H^T and
        R^T is the L of H = L Q. Where H H^T is positive definite, R is its Cholesky
        factor. With fewer Hankel columns than rows, the trailing rows are zero.
    n_columns : int
        Total number of Hankel columns j = sum of N_e - 2i + 1.

    Raises
    ------
    ModelError, InsufficientDataError, DataError, MissingDependencyError
        As for :func:`plantwise.linalg.gram.hankel_gram`.

    Notes
    -----
    Blocks of 4 * 2iq window rows are folded into the running R by LAPACK's
    triangular-pentagonal QR (dtpqrt), which leaves the zeros of R alone:
    2 j (2iq)^2 flops in all, as many as the QR of H^T in one piece, and about i
    times those of the Gram pass, but without squaring the condition number.
    Memory O(chunk_size q + (q i)^2). On a cluster each task factors its chunk
    the same way and pairs of R factors are combined by the triangular-triangular
    variant of dtpqrt.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(2)
    >>> y, u = rng.standard_normal((40, 1)), rng.standard_normal((40, 1))
    >>> from plantwise.data import as_chunk_source
    >>> from plantwise.linalg import Execution
    >>> R, j = hankel_r_factor(as_chunk_source((y, u)), horizon=2, execution=Execution(chunk_size=9))
    >>> z = np.hstack([u, y])
    >>> H = np.vstack([z[k : k + j].T for k in range(4)])
    >>> R.shape, j, bool(np.allclose(R.T @ R, H @ H.T, rtol=1e-13))
    ((8, 8), 37, True)
    """
    i = check_order(horizon, "horizon", 1)
    execution = as_execution(execution)
    src = require_chunk_source(source, "hankel_r_factor").with_options(
        execution.chunk_size, True if execution.progress else None)
    lags = 2 * i
    width = lags * (src.n_inputs + src.n_outputs)
    R, edges = run_pass(
        src, lags - 1, _chunk_r, (lags,), _stack_r, i,
        execution=execution,
    )
    full = np.zeros((width, width))
    full[: R.shape[0]] = R
    signs = np.where(np.diagonal(full) < 0, -1.0, 1.0)
    full *= signs[:, None]
    return full, sum(exp.n - lags + 1 for exp in edges)
