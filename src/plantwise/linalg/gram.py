"""The Gram of a block-Hankel data matrix from lagged correlations, in one pass (seed Sec. 2.5).

With z(t) = [u(t); y(t)] (q = m + l channels) and horizon i, the stacked
block-Hankel matrix H in time-block order has block row k = 0..2i-1 equal to
[z(k), z(k+1), ..., z(k+j-1)], j = N - 2i + 1 columns. Its Gram Phi = H H^T has
blocks

    Phi_ab = sum_{t=0}^{j-1} z(t+a) z(t+b)^T = sum_{s=b}^{b+j-1} z(s+d) z(s)^T,   d = a - b >= 0,

that is, the lagged correlation C_d = sum_{s=0}^{N-1-d} z(s+d) z(s)^T of the
whole record less b outer products at the head (s < b) and 2i-1-a at the
tail (s >= b + j). So Phi = T(C) - E: a symmetric block-Toeplitz matrix of the
2i correlations C_0..C_{2i-1}, less a correction E built from the first and
the last 2i-1 samples. The C_d take one pass over the data and
O(N q^2 i) flops, the Hankel matrix and its O(N q^2 i^2) product are never
formed, and the result equals H H^T up to rounding.

:func:`hankel_gram` runs this pass over any chunk source (:mod:`plantwise.linalg.chunks`;
user data become one with :func:`plantwise.data.as_chunk_source`),
serially or as Dask tasks, and sums the Grams of several experiments.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from plantwise.errors import DataError
from plantwise.linalg._passes import run_pass
from plantwise.linalg.execution import Execution, as_execution
from plantwise.linalg.chunks import ChunkSource, require_chunk_source
from plantwise.validation import as_matrix, as_signal, check_order

__all__ = ["GramResult", "hankel_gram", "lagged_correlations", "block_toeplitz", "hankel_edge_terms"]


@dataclass(frozen=True, eq=False)
class GramResult:
    """The Gram H H^T of the stacked block-Hankel data matrix and what it was made of.

    Attributes
    ----------
    gram : ndarray, shape (2iq, 2iq)
        H H^T in time-block order: rows ``k*q .. (k+1)*q - 1`` belong to block row k
        (time offset k = 0..2i-1), and within a block the m inputs come first, then
        the l outputs, i.e. the rows of H are u(k), y(k), u(k+1), y(k+1), ...
        Summed over the experiments.
    n_columns : int
        Total number of Hankel columns j = sum over experiments of N_e - 2i + 1.
    n_samples : int
        Total number of samples N = sum of N_e.
    n_inputs, n_outputs : int
        m and l.
    horizon : int
        i (the Hankel matrix has 2i block rows: i past, i future).
    experiments : int
        Number of experiments summed.
    input_names, output_names : tuple of str
        Channel names, in the order of the rows within a block.
    """

    gram: np.ndarray
    n_columns: int
    n_samples: int
    n_inputs: int
    n_outputs: int
    horizon: int
    experiments: int
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()


# ---------------------------------------------------------------------- kernel
#
# A chunk of n samples z(t) is written, after S*B samples of overlap, into a
# buffer of whole blocks of B samples, and the buffer is viewed without a copy
# as a matrix P whose row k is the block [z(kB), ..., z(kB+B-1)] (B*q columns).
# With A the rows of P that hold the chunk, the products M_s = A^T P_{shifted by s}
# (s = 0..S) hold every product z(t) z(t-d)^T of a chunk sample t with a sample d
# samples earlier: block (r1, r2) of M_s is the sum over k of z(kB+r1) z((k-s)B+r2)^T,
# lag d = s*B + r1 - r2. B = ceil(2i/2) and S = floor((2i-1)/B) + 1 make M_0..M_S
# cover the lags 0..2i-1 with few spare products, in S+1 large GEMMs (the first a
# SYRK) instead of 2i thin ones or one GEMM with a lagged copy of the chunk
# (measured 1.7x, 2.7x and 3.9x the time of one GEMM of the same flop count,
# m = l = 10, i = 20).


def _block_rows(lags: int) -> int:
    """Samples B per block row of P for lags 0..lags-1."""
    return max(1, -(-lags // 2))


def _lag_products(prefix: np.ndarray, u: np.ndarray, y: np.ndarray, lags: int, block: int) -> np.ndarray:
    """M_0..M_S of one chunk (u, y) preceded by ``prefix`` (at most lags-1 samples z)."""
    shifts = (lags - 1) // block + 1
    n, m = u.shape
    q = m + y.shape[1]
    blocks = -(-n // block)
    base = shifts * block
    # Zeros before the prefix and after the chunk add nothing to any product.
    buf = np.zeros(((shifts + blocks) * block, q))
    buf[base - prefix.shape[0] : base] = prefix
    buf[base : base + n, :m] = u
    buf[base : base + n, m:] = y
    P = buf.reshape(shifts + blocks, block * q)
    A = P[shifts:]
    out = np.empty((shifts + 1, block * q, block * q))
    np.matmul(A.T, A, out=out[0])
    for s in range(1, shifts + 1):
        np.matmul(A.T, P[shifts - s : shifts - s + blocks], out=out[s])
    return out


def _correlations(M: np.ndarray, lags: int, block: int, q: int) -> np.ndarray:
    """C_0..C_{lags-1} from the block products M_0..M_S."""
    Mb = M.reshape(M.shape[0], block, q, block, q)
    s, r1, r2 = np.meshgrid(np.arange(M.shape[0]), np.arange(block), np.arange(block), indexing="ij")
    lag = s * block + r1 - r2
    keep = (lag >= 0) & (lag < lags)
    C = np.zeros((lags, q, q))
    np.add.at(C, lag[keep], Mb[s[keep], r1[keep], :, r2[keep], :])
    return C


# ---------------------------------------------------------------------- building blocks


def lagged_correlations(z: Any, max_lag: int) -> np.ndarray:
    """Lagged correlations C_d = sum_{s=0}^{N-1-d} z(s+d) z(s)^T, d = 0..max_lag.

    Parameters
    ----------
    z : array_like, shape (N, q) or (N,)
        Samples in rows.
    max_lag : int
        Largest lag (>= 0); lags of N or more are zero.

    Returns
    -------
    ndarray, shape (max_lag + 1, q, q)
        ``C[d]`` (unnormalized; divide by N for the biased covariance estimate).

    Raises
    ------
    DataError
        If ``z`` is not 2-D numeric or holds NaN/inf.
    ModelError
        If ``max_lag`` is not an integer >= 0.

    Notes
    -----
    O(N q^2 max_lag) flops in a few large matrix products (see the kernel notes
    in the module source).

    Examples
    --------
    >>> import numpy as np
    >>> z = np.array([[1.0], [2.0], [3.0]])
    >>> lagged_correlations(z, 3).ravel().tolist()
    [14.0, 8.0, 3.0, 0.0]
    """
    arr = as_signal(z, "z")
    lags = check_order(max_lag, "max_lag", 0) + 1
    block = _block_rows(lags)
    M = _lag_products(np.empty((0, arr.shape[1])), arr, np.empty((arr.shape[0], 0)), lags, block)
    return _correlations(M, lags, block, arr.shape[1])


def block_toeplitz(correlations: Any) -> np.ndarray:
    """Symmetric block-Toeplitz matrix with block (a, b) = C_{a-b} for a >= b, C_{b-a}^T above.

    Parameters
    ----------
    correlations : array_like, shape (K, q, q)
        C_0..C_{K-1}; C_0 should be symmetric.

    Returns
    -------
    ndarray, shape (K q, K q)

    Examples
    --------
    >>> C = np.array([[[2.0]], [[1.0]]])
    >>> block_toeplitz(C).tolist()
    [[2.0, 1.0], [1.0, 2.0]]
    """
    C = np.asarray(correlations, dtype=float)
    if C.ndim != 3 or C.shape[1] != C.shape[2]:
        raise DataError(f"correlations must have shape (K, q, q); got {C.shape}.")
    K, q, _ = C.shape
    out = np.empty((K, q, K, q))
    for d in range(K):
        later = np.arange(d, K)
        out[later, :, later - d, :] = C[d]
        if d:
            out[later - d, :, later, :] = C[d].T
    return out.reshape(K * q, K * q)


def hankel_edge_terms(head: Any, tail: Any, horizon: int) -> np.ndarray:
    """E with H H^T = block_toeplitz(C_0..C_{2i-1}) - E for one experiment.

    Parameters
    ----------
    head : array_like, shape (2i-1, q)
        The first 2i - 1 samples z(0..2i-2).
    tail : array_like, shape (2i-1, q)
        The last 2i - 1 samples z(N-2i+1..N-1).
    horizon : int
        i.

    Returns
    -------
    ndarray, shape (2iq, 2iq)
        Block (a, b), a >= b, d = a - b, is the sum of z(s+d) z(s)^T over the head
        samples s = 0..b-1 and the tail samples s = N-2i+1+b..N-1-d: the products in
        C_d that block row pair (a, b) of the Hankel matrix does not see.

    Notes
    -----
    Every block has at most 2i - 1 terms. Partial sums over b make the cost
    O(i^2 q^2), independent of N.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.random.default_rng(0).standard_normal((9, 2))
    >>> H = np.vstack([z[k : k + 6].T for k in range(4)])
    >>> C = lagged_correlations(z, 3)
    >>> bool(np.allclose(block_toeplitz(C) - hankel_edge_terms(z[:3], z[-3:], 2), H @ H.T))
    True
    """
    i = check_order(horizon, "horizon", 1)
    K = 2 * i
    h = as_matrix(head, "head", (K - 1, None), error=DataError)
    w = as_matrix(tail, "tail", (K - 1, h.shape[1]), error=DataError)
    q = h.shape[1]
    out = np.empty((K, q, K, q))
    zero = np.zeros((1, q, q))
    for d in range(K):
        n = K - 1 - d
        head_terms = np.cumsum(np.einsum("ri,rj->rij", h[d : d + n], h[:n]), axis=0)
        tail_terms = np.cumsum(np.einsum("ri,rj->rij", w[d : d + n], w[:n])[::-1], axis=0)[::-1]
        # Index b = 0..n: head sums over s < b, tail sums over s >= b.
        blocks = np.concatenate([zero, head_terms]) + np.concatenate([tail_terms, zero])
        later = np.arange(d, K)
        out[later, :, later - d, :] = blocks
        if d:
            out[later - d, :, later, :] = blocks.transpose(0, 2, 1)
    return out.reshape(K * q, K * q)


# ---------------------------------------------------------------------- the pass


def hankel_gram(
    source: ChunkSource,
    horizon: int,
    *,
    execution: Execution | None = None,
) -> GramResult:
    """Gram H H^T of the stacked block-Hankel data matrix, exactly, in one pass (seed Sec. 2.5).

    Parameters
    ----------
    source : ChunkSource
        The data, as the chunk protocol of :mod:`plantwise.linalg.chunks`; convert IOData,
        arrays, memmaps, Parquet, HDF5, Zarr or streams with
        :func:`plantwise.data.as_chunk_source`. Experiments are never joined: the result is the sum of
        their Grams, with no Hankel column across a join.
    horizon : int
        i >= 1; H has 2i block rows.
    execution : Execution, optional
        Chunk size (samples per chunk and per Dask task; the source's setting by default),
        a Dask client (left open), a scheduler address (connect, compute, disconnect) or
        ``parallel=True`` (a local cluster of two worker processes for this call), and a
        progress bar. Serial by default.

    Returns
    -------
    GramResult
        ``gram`` in time-block order (block row k = [u(k); y(k)], k = 0..2i-1), and
        the total number of Hankel columns ``n_columns``.

    Raises
    ------
    ModelError
        If ``horizon`` is not a positive integer, or ``execution.client`` is not a
        ``dask.distributed.Client``.
    InsufficientDataError
        If an experiment has fewer than 2i samples (it would have no Hankel column);
        the message names it.
    DataError
        If ``source`` is not a ChunkSource, or the data hold NaN/inf (naming experiment, channel and sample) or the
        chunks' or experiments' channels differ.
    MissingDependencyError
        If a cluster is asked for and dask.distributed is not installed.

    Notes
    -----
    Phi = T(C) - E (see the module notes): per chunk a few matrix products give its
    share of all lags 0..2i-1 at once; each chunk is read with the 2i-1 samples
    before it, so chunk boundaries are exact. Cost: O(N q^2 i) flops, memory
    O(chunk_size q + (q i)^2); O(i^2 q^2) more per experiment for E. On a cluster
    each task reads its own rows (portable sources: files, memmaps) or is sent
    its chunk, and the partial products are summed in a tree on the workers.

    ``parallel=True`` starts worker processes, so a script that uses it needs the usual
    ``if __name__ == "__main__":`` guard. Chunks should hold well over 2iq samples
    (the default does): each chunk's share costs O((q i)^2) memory whatever its length.

    Summing squares squares the condition number; where the data are poorly
    excited use :func:`plantwise.linalg.tsqr.hankel_r_factor`, which gives the
    factor R with R^T R = H H^T stably.

    Examples
    --------
    >>> import numpy as np
    >>> from plantwise.data import IOData, as_chunk_source
    >>> from plantwise.linalg import Execution
    >>> rng = np.random.default_rng(1)
    >>> u, y = rng.standard_normal((50, 1)), rng.standard_normal((50, 1))
    >>> res = hankel_gram(as_chunk_source(IOData(y, u)), horizon=3, execution=Execution(chunk_size=7))
    >>> z = np.hstack([u, y])
    >>> H = np.vstack([z[k : k + res.n_columns].T for k in range(6)])
    >>> res.gram.shape, res.n_columns, bool(np.allclose(res.gram, H @ H.T, rtol=1e-13))
    ((12, 12), 45, True)
    """
    i = check_order(horizon, "horizon", 1)
    execution = as_execution(execution)
    src = require_chunk_source(source, "hankel_gram").with_options(
        execution.chunk_size, True if execution.progress else None)
    lags = 2 * i
    q = src.n_inputs + src.n_outputs
    block = _block_rows(lags)
    M, edges = run_pass(
        src, lags - 1, _lag_products, (lags, block), np.add, i,
        execution=execution,
    )
    C = _correlations(M, lags, block, q)
    C[0] = (C[0] + C[0].T) / 2
    gram = block_toeplitz(C)
    for exp in edges:
        gram -= hankel_edge_terms(exp.head, exp.tail, i)
    return GramResult(
        gram=gram,
        n_columns=sum(exp.n - lags + 1 for exp in edges),
        n_samples=sum(exp.n for exp in edges),
        n_inputs=src.n_inputs,
        n_outputs=src.n_outputs,
        horizon=i,
        experiments=len(edges),
        input_names=src.input_names,
        output_names=src.output_names,
    )
