"""Shared numerics: the structured Gram and TSQR of block-Hankel data matrices (seed Sec. 2.5).

- :func:`hankel_gram`: H H^T exactly from lagged correlations in one pass, O(N q^2 i) flops;
- :func:`hankel_r_factor`: R with R^T R = H H^T by streaming TSQR, stable on poorly excited data;
- :func:`lagged_correlations`, :func:`block_toeplitz`, :func:`hankel_edge_terms`: the pieces
  of H H^T = T(C) - E.

Both passes read the chunk protocol of :mod:`plantwise.linalg.chunks` (:class:`ChunkSource`,
implemented by the sources of :mod:`plantwise.data.sources`; convert user data with
:func:`plantwise.data.as_chunk_source`) and run serially or on a Dask cluster
(``client=``, ``scheduler=``, ``parallel=True``).

The other shared kernels:

- :func:`solve_lyapunov`, :func:`gramians`, :func:`lyapunov_factor`: the one Lyapunov solver
  (dense Bartels-Stewart, low-rank ADI) of the package (seed Sec. 2.7);
- :func:`is_stable`, :func:`require_stable`: the one stability test, with one documented
  tolerance (:data:`plantwise.linalg.stability.STABILITY_TOL`);
- :func:`hinf_norm`, :func:`h2_norm`: the system norms of :mod:`plantwise.linalg.norms`, the
  H-infinity norm and its peak frequency by the level-set method of Boyd-Balakrishnan and
  Bruinsma-Steinbuch (Hamiltonian matrix, or symplectic pencil in discrete time), the H2 norm
  from a Gramian; :func:`hinf_norm_grid`, the frequency-grid estimate, as a fallback.

This layer imports nothing from the layers above it (``plantwise.data`` and up).
"""

from plantwise.linalg.chunks import Chunk, ChunkSource, ExperimentSource, SignalLayout
from plantwise.linalg.execution import Execution, as_execution
from plantwise.linalg.gram import GramResult, block_toeplitz, hankel_edge_terms, hankel_gram, lagged_correlations
from plantwise.linalg.lyapunov import LyapunovFactor, gramians, lyapunov_factor, solve_lyapunov
from plantwise.linalg.norms import h2_norm, hinf_norm, hinf_norm_grid
from plantwise.linalg.stability import is_stable, require_stable
from plantwise.linalg.tsqr import hankel_r_factor

__all__ = [
    "Execution",
    "as_execution",
    "ChunkSource",
    "ExperimentSource",
    "Chunk",
    "SignalLayout",
    "solve_lyapunov",
    "gramians",
    "lyapunov_factor",
    "LyapunovFactor",
    "is_stable",
    "require_stable",
    "hinf_norm",
    "hinf_norm_grid",
    "h2_norm",
    "GramResult",
    "hankel_gram",
    "hankel_r_factor",
    "lagged_correlations",
    "block_toeplitz",
    "hankel_edge_terms",
]
