"""Explicit block-Hankel matrices: the reference ("standard MOESP") data matrices.

Used only by the reference implementation and the tests; the production path
(:mod:`plantwise.linalg.gram`, :mod:`plantwise.linalg.tsqr`) never forms them.
"""

from __future__ import annotations

import numpy as np
from scipy import linalg

__all__ = ["block_hankel", "hankel_lq_factor"]


def block_hankel(x: np.ndarray, block_rows: int, columns: int | None = None) -> np.ndarray:
    """Block-Hankel matrix with block row k = [x(k), x(k+1), ..., x(k+columns-1)].

    Parameters
    ----------
    x : ndarray, shape (N, d)
    block_rows : int
    columns : int, optional
        Defaults to N - block_rows + 1.

    Returns
    -------
    ndarray, shape (block_rows * d, columns)
    """
    n, d = x.shape
    columns = n - block_rows + 1 if columns is None else columns
    out = np.empty((block_rows * d, columns))
    for k in range(block_rows):
        out[k * d : (k + 1) * d] = x[k : k + columns].T
    return out


def hankel_lq_factor(experiments: list[tuple[np.ndarray, np.ndarray]], horizon: int) -> tuple[np.ndarray, int]:
    """Lower-triangular L of H = L Q for the stacked Hankel matrix of all experiments.

    H has block rows z(k) = [u(k); y(k)], k = 0..2i-1 (time-block order); the
    columns of the experiments are concatenated. Returns (L, total columns j).
    Memory O((m + l) i N): this is the cost the parsimonious path avoids.
    """
    blocks = [block_hankel(np.hstack([u, y]), 2 * horizon) for u, y in experiments]
    H = np.hstack(blocks)
    r = linalg.qr(H.T, mode="r", check_finite=False)[0]
    return r.T, H.shape[1]
