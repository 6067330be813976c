r"""Lyapunov equations: the controllability and observability Gramians (seed Sec. 2.7).

The controllability Gramian P of ``(A, B)`` solves the Lyapunov equation

.. math::

    A P + P A^T + B B^T = 0 \quad \text{(continuous time)}, \qquad
    A P A^T - P + B B^T = 0 \quad \text{(discrete time)},

and exists (and is the Gramian) when A is strictly stable. The observability
Gramian of ``(A, C)`` is the controllability Gramian of ``(A^T, C^T)``.

- :func:`solve_lyapunov`: P by Bartels-Stewart (SciPy), O(n^3) flops and O(n^2)
  memory, for models of up to a few thousand states;
- :func:`gramians`: both Gramians (P, Q) of ``(A, B, C)`` with one stability check;
- :func:`lyapunov_factor`: a factor Z with P ~= Z Z^T, either from the dense
  solution or, for large sparse A, by the low-rank Cholesky-factor ADI method
  (LR-ADI) with sparse LU solves; balanced truncation needs only such factors.

Every solver first requires a strictly stable A, by the one test of
:mod:`plantwise.linalg.stability`: the equation also has solutions for unstable A, and
they are not Gramians. This is the only place plantwise solves Lyapunov equations.
"""

from __future__ import annotations

import itertools
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from plantwise.errors import ConvergenceError, ModelError, NumericalError, StabilityError
from plantwise.linalg.stability import pole_text, require_stable, stable_poles
from plantwise.validation import as_matrix, check_finite, check_order

__all__ = ["LyapunovFactor", "solve_lyapunov", "gramians", "lyapunov_factor", "lyapunov_factors", "adi_shifts"]

_EPS = np.finfo(float).eps
# method="auto" solves densely up to this many states (O(n^3) is then seconds).
_DENSE_MAX_STATES = 1500
# Penzl's heuristic: Arnoldi steps on A and on A^{-1}, and the number of shifts
# (the defaults of LYAPACK and M.E.S.S.).
_ARNOLDI_STEPS = 50
_INVERSE_ARNOLDI_STEPS = 25
_N_SHIFTS = 20
# A Ritz value whose Arnoldi residual is below this times the largest Ritz
# value is an eigenvalue of a matrix that close to the operator.
_RITZ_VERIFIED = 1e-8
# Shifts with |Im p| <= this * |p| are treated as real.
_REAL_SHIFT_TOL = 1e-10
_METHODS = ("auto", "dense", "adi")


@dataclass(frozen=True, eq=False)
class LyapunovFactor:
    """A factor Z of a Gramian, ``P ~= Z @ Z.T``, and how it was obtained.

    Attributes
    ----------
    Z : ndarray, shape (n, k)
        Real factor with orthogonal columns ordered by decreasing norm
        (``Z.T @ Z`` is diagonal and decreasing), so the leading columns span
        the dominant reachable subspace. ``k`` is the numerical rank.
    residual : float
        Relative residual ``||R||_2 / ||B B^T||_2`` of the Lyapunov equation,
        ``R = A Z Z^T + Z Z^T A^T + B B^T`` (continuous) or
        ``A Z Z^T A^T - Z Z^T + B B^T`` (discrete). For ``method="dense"`` it
        is computed from Z; for ``"adi"`` it is the residual of the ADI iterate
        before the final column compression, which changes R by at most
        ``2 ||A||_2 tol ||P||_2`` (continuous) or ``(||A||_2^2 + 1) tol ||P||_2``
        (discrete).
    iterations : int
        ADI steps (a complex-conjugate shift pair counts as two); 0 for dense.
    method : str
        ``"dense"`` or ``"adi"``, the method actually used.
    shifts : ndarray of complex
        The ADI shifts, used cyclically, with both members of each conjugate
        pair; for discrete-time models they belong to the Cayley-transformed
        equation (see :func:`lyapunov_factor`). Empty for dense.
    """

    Z: np.ndarray
    residual: float
    iterations: int
    method: str
    shifts: np.ndarray

    @property
    def rank(self) -> int:
        """Number of columns of Z."""
        return self.Z.shape[1]

    def gramian(self) -> np.ndarray:
        """Return the dense Gramian ``Z @ Z.T`` (n x n; for checks on small models)."""
        return self.Z @ self.Z.T


# ---------------------------------------------------------------------- public API
def solve_lyapunov(A: Any, B: Any, *, discrete: bool) -> np.ndarray:
    r"""Solve the Lyapunov equation of ``(A, B)`` densely: the controllability Gramian.

    Parameters
    ----------
    A : array_like or scipy.sparse matrix, shape (n, n)
        State matrix, strictly stable. A sparse A is converted to dense.
    B : array_like or scipy.sparse matrix, shape (n, m)
        Input matrix. For the observability Gramian pass ``(A.T, C.T)``.
    discrete : bool
        True for ``A P A^T - P + B B^T = 0`` (discrete time), False for
        ``A P + P A^T + B B^T = 0`` (continuous time).

    Returns
    -------
    ndarray, shape (n, n)
        The symmetric positive semidefinite Gramian P.

    Raises
    ------
    ModelError
        A is not square, B does not have n rows, or an entry is NaN or inf.
    StabilityError
        A is not strictly stable: a pole with ``Re(s) >= -tol ||A||_1``
        (continuous) or ``|z| >= 1 - tol max(1, ||A||_1)`` (discrete), with
        ``tol = 1000 eps`` (:mod:`plantwise.linalg.stability`); the message names the pole.
    NumericalError
        The solve returned NaN or inf (A nearly marginal or badly scaled).

    Notes
    -----
    The continuous equation is solved by the Bartels-Stewart algorithm [1]_
    (``scipy.linalg.solve_continuous_lyapunov``): a real Schur form of A and
    a triangular Sylvester solve, about 25 n^3 flops. The discrete one is
    first mapped to a continuous one by the bilinear transform
    (``scipy.linalg.solve_discrete_lyapunov``, ``method="bilinear"`` for
    n >= 10). The result is symmetrized, ``(P + P^T) / 2``. Stability is
    checked on all eigenvalues of A (another O(n^3)), since the equation also
    has solutions for unstable A that are not Gramians.

    References
    ----------
    .. [1] R. H. Bartels and G. W. Stewart, "Solution of the matrix equation
       AX + XB = C", Comm. ACM 15(9):820-826, 1972.

    Examples
    --------
    >>> import numpy as np
    >>> solve_lyapunov([[-2.0]], [[2.0]], discrete=False)
    array([[1.]])
    >>> solve_lyapunov(np.diag([0.5, 0.0]), np.eye(2), discrete=True).round(4)
    array([[1.3333, 0.    ],
           [0.    , 1.    ]])
    """
    A, B = _check_system(A, B)
    A = _dense(A)
    require_stable(A, discrete=bool(discrete))
    return _solve_dense(A, B, bool(discrete))


def gramians(A: Any, B: Any, C: Any, *, discrete: bool) -> tuple[np.ndarray, np.ndarray]:
    r"""Controllability and observability Gramians (P, Q) of ``(A, B, C)``, densely.

    Parameters
    ----------
    A : array_like or scipy.sparse matrix, shape (n, n)
        State matrix, strictly stable (a sparse A is converted to dense).
    B : array_like or scipy.sparse matrix, shape (n, m)
        Input matrix.
    C : array_like or scipy.sparse matrix, shape (p, n)
        Output matrix.
    discrete : bool
        Discrete time (``A P A^T - P + B B^T = 0``, ``A^T Q A - Q + C^T C = 0``) or
        continuous time (``A P + P A^T + B B^T = 0``, ``A^T Q + Q A + C^T C = 0``).

    Returns
    -------
    P, Q : ndarray, shape (n, n)
        The symmetric positive semidefinite Gramians.

    Raises
    ------
    ModelError, StabilityError, NumericalError
        As for :func:`solve_lyapunov`; stability is checked once for both.

    Notes
    -----
    Two calls of :func:`solve_lyapunov` (Q as the controllability Gramian of
    ``(A^T, C^T)``) sharing one eigenvalue computation for the stability test.

    Examples
    --------
    >>> P, Q = gramians([[-1.0]], [[1.0]], [[2.0]], discrete=False)
    >>> float(P[0, 0]), float(Q[0, 0])
    (0.5, 2.0)
    """
    A, B = _check_system(A, B)
    A = _dense(A)
    C = as_matrix(C.toarray() if sp.issparse(C) else C, "C", (None, A.shape[0]))
    require_stable(A, discrete=bool(discrete), what="computing the Gramians")
    return _solve_dense(A, B, bool(discrete)), _solve_dense(A.T, C.T, bool(discrete))


def lyapunov_factor(
    A: Any,
    B: Any,
    *,
    discrete: bool,
    method: str = "auto",
    tol: float = 1e-10,
    max_iter: int = 500,
    shifts: Any = None,
) -> LyapunovFactor:
    r"""Low-rank factor Z of the controllability Gramian of ``(A, B)``, ``P ~= Z Z^T``.

    Parameters
    ----------
    A : array_like or scipy.sparse matrix, shape (n, n)
        State matrix, strictly stable.
    B : array_like or scipy.sparse matrix, shape (n, m)
        Input matrix (stored dense; m is small). For the observability
        Gramian pass ``(A.T, C.T)``.
    discrete : bool
        True for discrete time (``A P A^T - P + B B^T = 0``), False for
        continuous time (``A P + P A^T + B B^T = 0``).
    method : {"auto", "dense", "adi"}, default "auto"
        ``"dense"``: factor of :func:`solve_lyapunov`. ``"adi"``: LR-ADI with
        sparse LU solves (a dense A is converted to sparse, which pays only
        if it has few nonzeros). ``"auto"``: dense for a dense A or at most
        1500 states, ADI for a larger sparse A.
    tol : float, default 1e-10
        ADI stops when the relative residual ``||R||_2 / ||B B^T||_2`` is
        below ``tol``; both methods drop the directions whose Gramian
        eigenvalue is at most ``tol`` times the largest.
    max_iter : int, default 500
        Largest number of ADI steps.
    shifts : array_like of complex, optional
        ADI shifts with negative real parts, complex ones with their
        conjugates, used cyclically. Default: Penzl's heuristic (Notes). For
        discrete time they are shifts of the Cayley-transformed equation. Used
        only when ADI runs.

    Returns
    -------
    LyapunovFactor
        Z, the residual, the iteration count, the method and the shifts.

    Raises
    ------
    ModelError
        Wrong shapes, NaN or inf, an invalid ``method``, ``tol``,
        ``max_iter`` or ``shifts``, or shifts with ``method="dense"``.
    StabilityError
        A is not strictly stable. The dense path checks all eigenvalues. The
        ADI path checks the eigenvalues the shift computation finds (those of
        largest and smallest magnitude, accepted only when their Arnoldi
        residual shows they are eigenvalues) and the singularity of the LU
        factorizations; other unstable poles show as a ConvergenceError.
    ConvergenceError
        ADI did not reach ``tol`` within ``max_iter`` steps.
    NumericalError
        A shifted solve produced NaN or inf, or no stable Ritz value was found
        to build shifts from.

    Notes
    -----
    **ADI** follows the low-rank Cholesky-factor ADI of Penzl [1]_ and Li and
    White [2]_ in the residual-factor form of Benner, Kürschner and Saak [3]_
    (their real formulation for complex shifts, Sec. 3-4; Algorithm 4.3 of
    [4]_). For ``A P + P A^T = -B B^T`` and shifts p_j with Re p_j < 0, with
    ``W_0 = B``::

        V_j = (A + p_j I)^{-1} W_{j-1}
        real p_j:    W_j = W_{j-1} - 2 p_j V_j,      Z += sqrt(-2 p_j) V_j
        complex p_j (with p_{j+1} = conj(p_j)), g = 2 sqrt(-Re p_j),
        d = Re p_j / Im p_j, X = Re V_j + d Im V_j:
                     W_{j+1} = W_{j-1} + g^2 X,      Z += [g X, g sqrt(d^2 + 1) Im V_j]

    so Z stays real and one complex LU serves a conjugate pair. The residual
    of the iterate is exactly ``R = W_j W_j^T``, so
    ``||R||_2 = ||W_j^T W_j||_2`` costs O(n m^2); the iteration stops when it
    is below ``tol ||B^T B||_2``. One sparse LU of ``A + p I`` per distinct
    shift is computed once and reused over the cycles. At the end Z is
    compressed: ``Z = Q R`` (QR), ``R = U S V^T`` (SVD),
    ``Z <- Q U_r S_r`` keeping ``s_i^2 > tol s_1^2``.

    **Shifts** by Penzl's heuristic ([1]_, Sec. 5, Algorithm 5.1): the Ritz
    values of 50 Arnoldi steps on A and the inverses of those of 25 steps on
    A^{-1} (started from a fixed random vector) approximate the outer and inner
    spectrum; unstable Ritz values are discarded. From this set R, 20 shifts
    P are chosen greedily to make the ADI error factor
    ``max_{t in R} prod_{p in P} |t - p| / |t + p|`` small: first the value
    that minimizes it alone, then repeatedly the Ritz value where it is
    largest (a complex value with its conjugate). A plain Arnoldi is used
    rather than ``scipy.sparse.linalg.eigs``: the heuristic needs the Ritz
    values of a few steps, not converged eigenpairs.

    **Discrete time** (Stein equation) is mapped to a continuous-time
    equation with the same solution by the Cayley transform
    ``A_c = (A - I)(A + I)^{-1}``, ``B_c = sqrt(2) (A + I)^{-1} B``:
    with ``M = (A + I)^{-1}``, which commutes with A,
    ``A_c P + P A_c^T + B_c B_c^T = 2 M (A P A^T - P + B B^T) M^T``, and
    |z| < 1 maps to Re s < 0. A_c is never formed: ``(A_c + p I)^{-1} W =
    (A + I) ((1 + p) A + (p - 1) I)^{-1} W`` needs one sparse LU per shift,
    and the residual reported and tested is that of the discrete equation,
    ``R = (A + I) W W^T (A + I)^T / 2`` with ``||R||_2 = ||(A + I) W||_2^2 / 2``.

    Cost of ADI: per distinct shift one sparse LU; per step two triangular
    solves with m right-hand sides; O(n k^2) for the compression. The
    dense factor costs O(n^3) and O(n^2) memory.

    References
    ----------
    .. [1] T. Penzl, "A cyclic low-rank Smith method for large sparse Lyapunov
       equations", SIAM J. Sci. Comput. 21(4):1401-1418, 2000.
    .. [2] J.-R. Li and J. White, "Low rank solution of Lyapunov equations",
       SIAM J. Matrix Anal. Appl. 24(1):260-280, 2002.
    .. [3] P. Benner, P. Kürschner and J. Saak, "Efficient handling of complex
       shift parameters in the low-rank ADI method", Numer. Algorithms
       62(2):225-251, 2013.
    .. [4] P. Kürschner, "Efficient low-rank solution of large-scale matrix
       equations", PhD thesis, Otto-von-Guericke-Universität Magdeburg, 2016.

    Examples
    --------
    >>> import numpy as np
    >>> import scipy.sparse as sp
    >>> n = 2000
    >>> A = sp.diags_array([np.ones(n - 1), -2.0 * np.ones(n), np.ones(n - 1)],
    ...                    offsets=[-1, 0, 1], format="csr") * n**2
    >>> B = np.zeros((n, 1)); B[0] = n
    >>> fac = lyapunov_factor(A, B, discrete=False)
    >>> fac.method, fac.rank < 40, fac.residual < 1e-10
    ('adi', True, True)
    """
    A, B = _check_system(A, B)
    discrete = bool(discrete)
    if method not in _METHODS:
        raise ModelError(f"method must be one of {_METHODS}; got {method!r}.")
    if not (isinstance(tol, numbers.Real) and 0 < tol < 1):
        raise ModelError(f"tol must be a number in (0, 1); got {tol!r}.")
    max_iter = check_order(max_iter, "max_iter", 1)
    if shifts is not None and method == "dense":
        raise ModelError("shifts are ADI parameters; pass method='adi' or 'auto', or drop shifts.")
    user_shifts = None if shifts is None else _check_shifts(shifts)
    n = A.shape[0]
    small_or_dense = not sp.issparse(A) or n <= _DENSE_MAX_STATES
    if method == "dense" or (method == "auto" and small_or_dense) or n == 0:
        return _dense_factor(_dense(A), B, discrete, float(tol))
    return _adi_factor(sp.csc_array(A), B, discrete, float(tol), max_iter, user_shifts)


def adi_shifts(A: Any, *, discrete: bool, count: int = _N_SHIFTS) -> np.ndarray:
    """ADI shifts of a sparse strictly stable A by Penzl's heuristic (see :func:`lyapunov_factor`).

    The same shifts serve ``A^T`` (same eigenvalues) and matrices close to A, e.g. a plant's
    global model in other on/off configurations: pass them as ``shifts=``.

    Parameters
    ----------
    A : array_like or scipy.sparse matrix, shape (n, n)
    discrete : bool
        For discrete time, shifts of the Cayley-transformed equation.
    count : int, default 20

    Returns
    -------
    ndarray of complex
        Shifts with negative real parts, closed under conjugation.

    Raises
    ------
    ModelError
        A is not a finite square matrix.
    StabilityError
        An eigenvalue of A found by the Arnoldi steps is on or outside the stability boundary.
    """
    A, _ = _check_system(A, np.zeros((np.shape(A)[0], 0)))
    pencils = _Pencils(sp.csc_array(A), bool(discrete))
    form = pencils.form(np.zeros((pencils.n, 0)))
    return _penzl_shifts(_stable_ritz_values(form, pencils.n, pencils.discrete), check_order(count, "count", 1))


def lyapunov_factors(
    A: Any,
    B: Sequence[Any],
    C: Sequence[Any] = (),
    *,
    discrete: bool,
    tol: float = 1e-10,
    max_iter: int = 500,
    shifts: Any = None,
) -> tuple[list[LyapunovFactor], list[LyapunovFactor]]:
    r"""LR-ADI factors for several right-hand sides of A and of A^T, with one set of sparse LUs.

    Factor ``Z_i`` of the solution of the Lyapunov equation of ``(A, B_i)`` for each B_i, and
    ``Y_j`` of that of ``(A^T, C_j^T)`` for each C_j (``C_j`` with n columns, as an output
    matrix). The sparse LUs of the shifted matrices are computed once and used for all: the
    equations of A^T solve with the transposed factors. For the update of many Gramians of
    one A (:class:`plantwise.reduce.gramian_update.ConfigurationGramians`) this divides the
    factorizations by the number of right-hand sides.

    Parameters
    ----------
    A : array_like or scipy.sparse matrix, shape (n, n)
        Strictly stable.
    B : sequence of array_like, each shape (n, m_i)
    C : sequence of array_like, each shape (p_j, n)
    discrete : bool
    tol, max_iter : see :func:`lyapunov_factor`
    shifts : array_like of complex, optional
        Default :func:`adi_shifts` ``(A)``.

    Returns
    -------
    factors_B, factors_C : list of LyapunovFactor
        ``Z Z^T`` approximates the solution for ``B_i``, and for ``C_j`` the observability-type
        solution ``A^T Q A - Q + C_j^T C_j = 0`` (continuous: ``A^T Q + Q A + C_j^T C_j = 0``).

    Raises
    ------
    ModelError, StabilityError, ConvergenceError, NumericalError
        As :func:`lyapunov_factor` with ``method="adi"``.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.diag([0.5, -0.2, 0.9])
    >>> (fb,), (fc,) = lyapunov_factors(A, [np.ones((3, 1))], [np.ones((1, 3))], discrete=True)
    >>> bool(np.allclose(fb.Z @ fb.Z.T, solve_lyapunov(A, np.ones((3, 1)), discrete=True)))
    True
    """
    A, _ = _check_system(A, np.zeros((np.shape(A)[0], 0)))
    if not (isinstance(tol, numbers.Real) and 0 < tol < 1):
        raise ModelError(f"tol must be a number in (0, 1); got {tol!r}.")
    max_iter = check_order(max_iter, "max_iter", 1)
    n = A.shape[0]
    rhs_B = [_check_system(A, b)[1] for b in B]
    rhs_C = [as_matrix(c.toarray() if sp.issparse(c) else c, "C", (None, n)).T.copy() for c in C]
    pencils = _Pencils(sp.csc_array(A), bool(discrete))
    if shifts is None:
        shifts = _penzl_shifts(_stable_ritz_values(pencils.form(np.zeros((n, 0))), n, pencils.discrete), _N_SHIFTS)
    else:
        shifts = _check_shifts(shifts)
    return ([_adi_with(pencils, b, False, float(tol), max_iter, shifts) for b in rhs_B],
            [_adi_with(pencils, c, True, float(tol), max_iter, shifts) for c in rhs_C])


# ---------------------------------------------------------------------- validation
def _check_system(A: Any, B: Any) -> tuple[Any, np.ndarray]:
    """Return A (finite float ndarray or CSR array, square) and B (ndarray, n rows)."""
    if sp.issparse(A):
        A = sp.csr_array(A, dtype=float, copy=True)
        if A.ndim != 2 or not np.all(np.isfinite(A.data)):
            raise ModelError("A must be a 2-D sparse matrix with finite entries.")
    elif isinstance(A, np.ndarray) and A.dtype == np.float64 and A.ndim == 2:
        # The solvers never write to A: validate a model's (possibly large) A without copying it.
        check_finite(A, "A", ModelError)
    else:
        A = as_matrix(A, "A")
    if A.shape[0] != A.shape[1]:
        raise ModelError(f"A must be square (n, n); got shape {tuple(A.shape)}.")
    B = as_matrix(B.toarray() if sp.issparse(B) else B, "B", (A.shape[0], None))
    return A, B


def _check_shifts(shifts: Any) -> np.ndarray:
    """Return user shifts as a complex vector, closed under conjugation, in C^-."""
    try:
        p = np.asarray(shifts, dtype=complex).ravel()
    except (TypeError, ValueError):
        raise ModelError(f"shifts must be a sequence of complex numbers; got {shifts!r}.") from None
    if p.size == 0 or not np.all(np.isfinite(p)) or np.any(p.real >= 0):
        raise ModelError(
            "shifts must be a non-empty sequence of finite numbers with negative real "
            f"parts (ADI converges only for shifts in the open left half plane); got {shifts!r}."
        )
    p = _snap_real(p)
    if not np.allclose(np.sort_complex(p), np.sort_complex(p.conj()), rtol=1e-12, atol=0):
        raise ModelError(
            "shifts must contain the conjugate of every complex shift so that the "
            "factor stays real; add the missing conjugates."
        )
    return p


def _snap_real(p: np.ndarray) -> np.ndarray:
    return np.where(np.abs(p.imag) <= _REAL_SHIFT_TOL * np.abs(p), p.real + 0j, p)


# ---------------------------------------------------------------------- dense path
def _dense(A: Any) -> np.ndarray:
    return A.toarray() if sp.issparse(A) else A


def _format_pole(value: complex) -> str:
    return f"{value.real:.6g}" if value.imag == 0 else f"{value.real:.6g}{value.imag:+.6g}j"


def _unstable_message(where: str) -> str:
    return (
        f"the Gramian needs a strictly stable model; A has a pole at {where}, on or outside the "
        "stability boundary. An integrating or unstable mode has no finite Gramian: stabilize the "
        "model (e.g. close the level or pressure loops), or reduce only its stable part."
    )


def _solve_dense(A: np.ndarray, B: np.ndarray, discrete: bool) -> np.ndarray:
    """P of the Lyapunov equation for an A already known to be strictly stable."""
    # One n x n right-hand side, not two: for thousands of states the memory counts.
    with np.errstate(over="ignore", invalid="ignore"):
        BBt = B @ B.T
        try:
            P = la.solve_discrete_lyapunov(A, BBt) if discrete else la.solve_continuous_lyapunov(A, -BBt)
        except ValueError:  # SciPy refuses the inf or NaN that an overflow left in an intermediate
            P = np.full_like(BBt, np.nan)
    if not np.all(np.isfinite(P)):
        raise NumericalError(
            "the dense Lyapunov solve returned NaN or inf: A is too close to instability, or the Gramian's "
            "entries exceed double precision (entries of A, B, C spanning some 150 orders of magnitude; "
            "balance the state coordinates, as plantwise.reduce.balanced_truncation does)."
        )
    return (P + P.T) / 2


def _lyapunov_residual(A: np.ndarray, Z: np.ndarray, B: np.ndarray, discrete: bool) -> float:
    """Relative 2-norm residual of the Lyapunov equation for P = Z Z^T."""
    AZ = A @ Z
    BBt = B @ B.T
    if discrete:
        R = AZ @ AZ.T - Z @ Z.T + BBt
    else:
        R = AZ @ Z.T + Z @ AZ.T + BBt
    reference = float(np.max(np.abs(la.eigvalsh(BBt)), initial=0.0))
    if reference == 0.0:
        return 0.0
    return float(np.max(np.abs(la.eigvalsh(R)))) / reference


def _dense_factor(A: np.ndarray, B: np.ndarray, discrete: bool, tol: float) -> LyapunovFactor:
    require_stable(A, discrete=discrete)
    P = _solve_dense(A, B, discrete)
    lam, U = la.eigh(P)
    lam, U = lam[::-1], U[:, ::-1]
    keep = lam > tol * np.max(lam, initial=0.0)
    Z = U[:, keep] * np.sqrt(lam[keep])
    return LyapunovFactor(
        Z=Z,
        residual=_lyapunov_residual(A, Z, B, discrete),
        iterations=0,
        method="dense",
        shifts=np.zeros(0, dtype=complex),
    )


# ---------------------------------------------------------------------- ADI: operators
@dataclass(frozen=True, eq=False)
class _ContinuousForm:
    """The continuous-time equation ``A_c P + P A_c^T + B_c B_c^T = 0`` ADI solves.

    For continuous time ``A_c = A``; for discrete time the Cayley transform
    (see :func:`lyapunov_factor`). Operations with A_c go through sparse LUs
    of matrices ``alpha A + beta I`` so A_c is never formed.
    """

    matvec: Callable[[np.ndarray], np.ndarray]  # x -> A_c x
    inverse: Callable[[np.ndarray], np.ndarray]  # x -> A_c^{-1} x
    shifted_solve: Callable[[complex, np.ndarray], np.ndarray]  # (p, W) -> (A_c + p I)^{-1} W
    rhs: np.ndarray  # B_c
    residual_factor: Callable[[np.ndarray], np.ndarray]  # ADI W -> factor of the original residual


def _splu(M: sp.csc_array, singular: str) -> Any:
    try:
        return spla.splu(M)
    except RuntimeError:
        raise StabilityError(singular) from None


class _Pencils:
    """Sparse LUs for ADI on A and on A^T: one set, the transposed solves reuse them.

    Continuous time needs ``A`` and ``A + p I``; discrete time (the Cayley transform)
    ``A + I``, ``A - I`` and ``(1 + p) A + (p - 1) I``. Each LU is computed once, on first use.
    """

    def __init__(self, A: sp.csc_array, discrete: bool) -> None:
        self.A, self.discrete = A, discrete
        self.n = A.shape[0]
        I = sp.eye_array(self.n, format="csc")
        self._I = I
        if discrete:
            self.A_plus, self.A_minus = sp.csc_array(A + I), sp.csc_array(A - I)
            self.lu_plus = _splu(self.A_plus, _unstable_message("z = -1 (A + I is singular)"))
            self.lu_minus = _splu(self.A_minus, _unstable_message("z = 1 (A - I is singular)"))
        else:
            self.lu_A = _splu(A, _unstable_message("s = 0 (A is singular)"))
        self._shifted: dict[complex, Any] = {}

    def shifted_lu(self, p: complex) -> Any:
        """LU of the pencil whose solve gives ``(A_c + p I)^{-1}`` (A_c = A, or its Cayley transform)."""
        if p not in self._shifted:
            q = p if p.imag else p.real
            if self.discrete:
                # A_c + p I = ((1 + p) A + (p - 1) I)(A + I)^{-1} is singular exactly when A has
                # the pole z = (1 - p) / (1 + p), the Cayley preimage of s = -p.
                pencil, pole = sp.csc_array((1 + q) * self.A + (q - 1) * self._I), pole_text((1 - p) / (1 + p), True)
            else:
                pencil, pole = sp.csc_array(self.A + q * self._I), pole_text(-p, False)
            self._shifted[p] = _splu(pencil, _unstable_message(pole))
        return self._shifted[p]

    def form(self, B: np.ndarray, transpose: bool = False) -> _ContinuousForm:
        """The ADI form of ``(A, B)``, or of ``(A^T, B)`` with ``transpose``."""
        t = "T" if transpose else "N"

        def op(M: sp.csc_array) -> sp.csc_array:
            return M.T if transpose else M

        def shifted(p: complex, W: np.ndarray, after: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
            V = after(self.shifted_lu(p).solve(W.astype(complex) if p.imag else W, trans=t))
            if not np.all(np.isfinite(V)):
                raise NumericalError(
                    f"the ADI solve with shift {_format_pole(p)} returned NaN or inf: the shifted "
                    "matrix is numerically singular; pass other shifts."
                )
            return V

        if not self.discrete:
            A = op(self.A)
            return _ContinuousForm(
                matvec=lambda x: A @ x,
                inverse=lambda x: self.lu_A.solve(x, trans=t),
                shifted_solve=lambda p, W: shifted(p, W, lambda V: V),
                rhs=B,
                residual_factor=lambda W: W,
            )
        A_plus, A_minus = op(self.A_plus), op(self.A_minus)
        return _ContinuousForm(
            matvec=lambda x: A_minus @ self.lu_plus.solve(x, trans=t),
            inverse=lambda x: A_plus @ self.lu_minus.solve(x, trans=t),
            shifted_solve=lambda p, W: shifted(p, W, lambda V: A_plus @ V),
            rhs=np.sqrt(2.0) * self.lu_plus.solve(B, trans=t),
            residual_factor=lambda W: (A_plus @ W) / np.sqrt(2.0),
        )


# ---------------------------------------------------------------------- ADI: shifts
def _ritz_values(
    apply: Callable[[np.ndarray], np.ndarray], n: int, steps: int
) -> tuple[np.ndarray, np.ndarray]:
    """Ritz values of ``steps`` Arnoldi steps and their residual norms.

    The residual of Ritz pair (theta, V y) is ``|h_{k+1,k}| |e_k^T y|``.
    Classical Gram-Schmidt with one reorthogonalization keeps V orthonormal.
    """
    k = min(steps, n)
    V = np.zeros((n, k + 1))
    H = np.zeros((k + 1, k))
    v0 = np.random.default_rng(0).standard_normal(n)
    V[:, 0] = v0 / np.linalg.norm(v0)
    for j in range(k):
        w = apply(V[:, j])
        for _ in range(2):
            h = V[:, : j + 1].T @ w
            w = w - V[:, : j + 1] @ h
            H[: j + 1, j] += h
        H[j + 1, j] = np.linalg.norm(w)
        if H[j + 1, j] <= n * _EPS * np.linalg.norm(H[: j + 2, j]):
            k = j + 1  # invariant subspace: the Ritz values are eigenvalues
            break
        V[:, j + 1] = w / H[j + 1, j]
    theta, Y = la.eig(H[:k, :k])
    return theta, np.abs(H[k, k - 1]) * np.abs(Y[k - 1, :])


def _stable_ritz_values(form: _ContinuousForm, n: int, discrete: bool) -> np.ndarray:
    """Ritz values of A_c (outer) and of A_c^{-1} (inner), screened for instability.

    A Ritz value in the closed right half plane whose residual shows it is an
    eigenvalue is an unstable pole: raise. Other unstable Ritz values (the field
    of values of a non-normal A may reach into C^+) are dropped.
    """
    outer, outer_res = _ritz_values(form.matvec, n, _ARNOLDI_STEPS)
    inner, inner_res = _ritz_values(form.inverse, n, _INVERSE_ARNOLDI_STEPS)
    scale = float(np.max(np.abs(outer)))
    verified = np.concatenate([
        outer_res <= _RITZ_VERIFIED * scale,
        inner_res <= _RITZ_VERIFIED * np.max(np.abs(inner)),
    ])
    values = np.concatenate([outer, 1.0 / inner])
    unstable = ~stable_poles(values, scale, discrete=False)
    if np.any(unstable & verified):
        s = values[unstable & verified][0]
        pole = (1 + s) / (1 - s) if discrete else s  # undo the Cayley transform
        raise StabilityError(_unstable_message(pole_text(pole, discrete)))
    if not np.any(~unstable):
        raise NumericalError(
            "no stable Ritz value of A was found to compute ADI shifts from; pass shifts=... "
            "(negative real parts, e.g. minus the estimated pole magnitudes)."
        )
    return _snap_real(values[~unstable])


def _penzl_shifts(ritz: np.ndarray, count: int) -> np.ndarray:
    """Pick about ``count`` shifts from stable Ritz values (Penzl 2000, Algorithm 5.1)."""

    def with_conjugate(p: complex) -> np.ndarray:
        return np.array([p, np.conj(p)]) if p.imag else np.array([p])

    def error_factor(P: np.ndarray) -> np.ndarray:
        return np.prod(np.abs((ritz[:, None] - P) / (ritz[:, None] + P)), axis=1)

    first = min(ritz, key=lambda p: float(np.max(error_factor(with_conjugate(p)))))
    P = with_conjugate(first)
    while P.size < count:
        factor = error_factor(P)
        worst = int(np.argmax(factor))
        if factor[worst] == 0:
            break  # every Ritz value is a shift already
        P = np.concatenate([P, with_conjugate(ritz[worst])])
    return P


def _pair_representatives(shifts: np.ndarray) -> list[complex]:
    """Real shifts and one member (Im > 0) of each conjugate pair, in order."""
    return [complex(p) for p in shifts if p.imag >= 0]


# ---------------------------------------------------------------------- ADI: iteration
def _gram_norm(W: np.ndarray) -> float:
    """||W^T W||_2 = ||W W^T||_2 in O(n m^2)."""
    return float(la.eigvalsh(W.T @ W)[-1]) if W.shape[1] else 0.0


def _lr_adi(
    form: _ContinuousForm, shifts: list[complex], reference: float, tol: float, max_iter: int
) -> tuple[np.ndarray, float, int]:
    """LR-ADI iterations until ||R||_2 < tol * reference; returns (Z, relative residual, steps)."""
    W = form.rhs
    blocks: list[np.ndarray] = []
    iterations = 0
    residual = 1.0
    for p in itertools.cycle(shifts):
        if residual < tol:
            break
        if iterations >= max_iter:
            raise ConvergenceError(
                f"LR-ADI stopped after {iterations} steps at relative residual "
                f"{residual:.3g} > tol={tol:g}; raise max_iter, pass better shifts, or check "
                "that A is strictly stable (ADI stagnates for poles near the stability boundary)."
            )
        V = form.shifted_solve(p, W)
        if p.imag == 0:
            W = W - 2 * p.real * V
            blocks.append(np.sqrt(-2 * p.real) * V)
            iterations += 1
        else:
            g = 2 * np.sqrt(-p.real)
            d = p.real / p.imag
            X = V.real + d * V.imag
            W = W + g**2 * X
            blocks += [g * X, g * np.sqrt(d**2 + 1) * V.imag]
            iterations += 2
        residual = _gram_norm(form.residual_factor(W)) / reference
    return np.hstack(blocks), residual, iterations


def _compress(Z: np.ndarray, tol: float) -> np.ndarray:
    """Z' with Z' Z'^T = Z Z^T up to eigenvalues <= tol * max, orthogonal columns."""
    Q, R = la.qr(Z, mode="economic")
    U, s, _ = la.svd(R)
    keep = s**2 > tol * s[0] ** 2
    return Q @ (U[:, keep] * s[keep])


def _adi_factor(
    A: sp.csc_array, B: np.ndarray, discrete: bool, tol: float, max_iter: int, shifts: np.ndarray | None
) -> LyapunovFactor:
    return _adi_with(_Pencils(A, discrete), B, False, tol, max_iter, shifts)


def _adi_with(pencils: _Pencils, B: np.ndarray, transpose: bool, tol: float, max_iter: int,
              shifts: np.ndarray | None) -> LyapunovFactor:
    """LR-ADI for ``(A, B)`` (or ``(A^T, B)``) with the LUs of ``pencils``."""
    n = pencils.n
    form = pencils.form(B, transpose)
    if shifts is None:
        shifts = _penzl_shifts(_stable_ritz_values(form, n, pencils.discrete), _N_SHIFTS)
    reference = _gram_norm(B)
    if reference == 0.0:
        return LyapunovFactor(np.zeros((n, 0)), 0.0, 0, "adi", shifts)
    Z, residual, iterations = _lr_adi(form, _pair_representatives(shifts), reference, tol, max_iter)
    return LyapunovFactor(_compress(Z, tol), residual, iterations, "adi", shifts)
