"""Shared numerics: the structured Gram and TSQR of block-Hankel data matrices (seed Sec. 2.5).

- :func:`hankel_gram`: H H^T exactly from lagged correlations in one pass, O(N q^2 i) flops;
- :func:`hankel_r_factor`: R with R^T R = H H^T by streaming TSQR, stable on poorly excited data;
- :func:`lagged_correlations`, :func:`block_toeplitz`, :func:`hankel_edge_terms`: the pieces
  of H H^T = T(C) - E.

Both passes read any chunk source of :mod:`plantwise.data.sources` and run serially or
on a Dask cluster (``client=``, ``scheduler=``, ``parallel=True``).
"""

from plantwise.linalg.execution import Execution, as_execution
from plantwise.linalg.gram import GramResult, block_toeplitz, hankel_edge_terms, hankel_gram, lagged_correlations
from plantwise.linalg.tsqr import hankel_r_factor

__all__ = [
    "Execution",
    "as_execution",
    "GramResult",
    "hankel_gram",
    "hankel_r_factor",
    "lagged_correlations",
    "block_toeplitz",
    "hankel_edge_terms",
]
