r"""System norms of a state-space model ``(A, B, C, D)``: H-infinity and H2 (seed Sec. 2.7).

- :func:`hinf_norm`: the H-infinity norm ``sup_w sigma_max(G(w))`` and its peak frequency by the
  level-set method of Boyd-Balakrishnan and Bruinsma-Steinbuch: eigenvalues of a Hamiltonian
  matrix (continuous time) or of a symplectic pencil (discrete time) locate the frequencies where
  a singular value of G equals a level gamma; the level rises to the largest gain at the midpoints
  of those frequencies, quadratically convergent;
- :func:`hinf_norm_grid`: the estimate from a dense frequency grid, a lower bound kept as a
  documented fallback and for comparison;
- :func:`hinf_norm_sweep`: for large sparse models, the largest gain over a frequency sweep refined
  at its peaks, each gain from one sparse LU and a block power iteration (a lower bound);
- :func:`h2_norm`: the H2 norm from a Gramian of :mod:`plantwise.linalg.lyapunov` (dense, or its
  low-rank ADI factor for a large sparse A).

Stability is decided by the one test of :mod:`plantwise.linalg.stability`: a model with a pole on
or beyond the stability boundary has no finite H-infinity norm (``inf``) and no H2 norm
(:class:`~plantwise.errors.StabilityError`).
"""

from __future__ import annotations

import numbers
import warnings
from typing import Any

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from plantwise.errors import ModelError, PlantwiseWarning
from plantwise.linalg.lyapunov import _DENSE_MAX_STATES, lyapunov_factor, solve_lyapunov
from plantwise.linalg.stability import is_stable
from plantwise.validation import as_matrix, check_order, check_sample_time

__all__ = ["hinf_norm", "hinf_norm_grid", "hinf_norm_sweep", "h2_norm"]

_EPS = np.finfo(float).eps
_MAX_ITER = 60
# Eigenvalues this close to the axis (relative to |lambda|, and to ||H||_1 in continuous time) or
# to the unit circle count as on it whatever their partners: a crossing of multiplicity k (k equal
# parallel units) is a cluster whose members rounding may pair with each other.
_NEAR_AXIS = 1e-8
# hinf_norm_grid: points of the refinement around the coarse grid's peak.
_REFINE_POINTS = 200
# hinf_norm's grid when its eigenvalue solver fails.
_FALLBACK_POINTS = 2000


# ---------------------------------------------------------------------- public API
def hinf_norm(
    A: Any, B: Any, C: Any, D: Any, *, discrete: bool, Ts: float | None = None, tol: float = 1e-10,
    frequencies: Any = (),
) -> tuple[float, float]:
    r"""H-infinity norm of ``G = C (sI - A)^{-1} B + D`` and its peak frequency, by level sets.

    Parameters
    ----------
    A : array_like or scipy.sparse matrix, shape (n, n)
        State matrix (a sparse one is converted to dense).
    B : array_like, shape (n, m)
        Input matrix.
    C : array_like, shape (p, n)
        Output matrix.
    D : array_like, shape (p, m)
        Feedthrough matrix.
    discrete : bool
        Discrete time (G on the unit circle ``z = exp(j w Ts)``) or continuous time
        (G on the imaginary axis ``s = j w``).
    Ts : float, optional
        Sample time of a discrete-time model in seconds; the peak frequency is returned in rad/s
        (default 1: rad/sample). Must be None for continuous time.
    tol : float, default 1e-10
        Relative accuracy: the norm lies in ``[value, (1 + 2 tol) value]`` (up to the rounding
        discussed in the Notes).
    frequencies : sequence of float, optional
        Extra frequencies (rad/s) whose gains join the initial lower bound, e.g. the peak of a
        similar model (another on/off configuration of the same plant): a bound near the norm
        saves level-set steps. The result does not depend on them beyond ``tol``.

    Returns
    -------
    norm : float
        ``sup_w sigma_max(G(w))``; ``inf`` if A is not strictly stable
        (:func:`plantwise.linalg.stability.is_stable`), ``||D||_2`` if n = 0.
    peak : float
        A frequency in rad/s where ``sigma_max(G) = norm``: in ``[0, pi / Ts]`` for discrete time,
        ``inf`` when a continuous-time gain peaks at infinite frequency (``norm = ||D||_2``),
        ``nan`` for an unstable model, 0 for n = 0.

    Raises
    ------
    ModelError
        Shapes that do not agree, NaN or inf entries, ``tol`` not in (0, 1), or ``Ts`` given for
        continuous time.
    DataError
        ``Ts`` not a positive number.

    Warns
    -----
    PlantwiseWarning
        If the eigenvalue solver fails (the result is then the best of the level-set lower bound
        and a 2000-point :func:`hinf_norm_grid`) or the iteration does not converge in 60 steps.

    Notes
    -----
    For a level ``gamma > sigma_max(D)`` let ``R = gamma^2 I - D^T D``,
    ``F = A + B R^{-1} D^T C``, ``W = B R^{-1} B^T`` and ``Q = C^T (I + D R^{-1} D^T) C``.
    Then gamma is a singular value of ``G(j w)`` exactly when ``j w`` is an eigenvalue of the
    Hamiltonian matrix ([1]_, [3]_)

    .. math::

        H(\gamma) = \begin{bmatrix} F & W \\ -Q & -F^T \end{bmatrix},

    and of ``G(e^{j theta})`` exactly when ``e^{j theta}`` is a generalized eigenvalue of the
    symplectic pencil ``M - lambda L`` with

    .. math::

        M = \begin{bmatrix} F & W \\ 0 & I \end{bmatrix}, \qquad
        L = \begin{bmatrix} I & 0 \\ Q & F^T \end{bmatrix},

    obtained by the same elimination as the Hamiltonian from ``z x = A x + B u``,
    ``z^{-1} p = A^T p + C^T y``, ``y = C x + D u``, ``gamma^2 u = B^T p + D^T y``. The pencil is
    solved directly by the QZ algorithm (``scipy.linalg.eigvals(M, L)``), with no bilinear
    transform and no inverse of a possibly singular A.

    The iteration of Bruinsma and Steinbuch [3]_ (quadratically convergent by the regularity
    result of Boyd and Balakrishnan [2]_): start from the lower bound ``gamma_lb``, the largest
    gain at frequency 0, at the pole frequencies (``|lambda|``, continuous; ``|angle lambda|``,
    discrete) and at infinity (``||D||``) or the Nyquist frequency; then repeat with
    ``gamma = (1 + 2 tol) gamma_lb``: the crossing frequencies ``w_1 < ... < w_k`` are the
    eigenvalues on the axis (circle), and ``gamma_lb`` becomes the largest gain at the midpoints
    ``(w_i + w_{i+1}) / 2``. When no eigenvalue lies on the axis, ``gamma`` exceeds the norm.
    Whether a computed eigenvalue lies on the axis is judged by the spectrum's symmetry, not by a
    tolerance: an eigenvalue off the axis has a partner at its mirror image (``-conj(lambda)``,
    or ``1 / conj(lambda)`` for the pencil), one on the axis does not, even when rounding has
    moved it off; and eigenvalues within 1e-8 (relative; plus ``1e-8 ||H||_1`` in continuous
    time) of the axis count as on it, since the members of a multiple crossing (equal parallel
    units) may pair up. A spurious crossing only adds a midpoint, and the iteration also stops
    when the midpoints do not raise the bound. The eigenvalues are computed without preserving the
    Hamiltonian structure (LAPACK ``geev``/``ggev``), so the crossings of a resonance narrower
    than their rounding (a badly conditioned A, poles within about 1e-7 of the boundary) can be
    lost; before it stops, the iteration therefore maximizes the gain locally (bounded Brent
    search over the width of the nearest pole) and goes on from there if that raises the bound.
    The result is always an attained gain, so never above the norm. The gains are evaluated from
    one complex Schur form of A ([4]_): O(n^2 min(m, p)) per frequency. Cost: O(n^3) per step
    (the eigenvalues of a 2n x 2n matrix or pencil), a handful of steps.

    References
    ----------
    .. [1] S. Boyd, V. Balakrishnan and P. Kabamba, "A bisection method for computing the
       H-infinity norm of a transfer matrix and related problems", Math. Control Signals
       Systems 2(3):207-219, 1989.
    .. [2] S. Boyd and V. Balakrishnan, "A regularity result for the singular values of a
       transfer matrix and a quadratically convergent algorithm for computing its
       L-infinity-norm", Systems & Control Letters 15(1):1-7, 1990.
    .. [3] N. A. Bruinsma and M. Steinbuch, "A fast algorithm to compute the H-infinity-norm of
       a transfer function matrix", Systems & Control Letters 14(4):287-293, 1990.
    .. [4] A. J. Laub, "Efficient multivariable frequency response computations", IEEE Trans.
       Automatic Control 26(2):407-408, 1981.

    Examples
    --------
    >>> norm, peak = hinf_norm([[-2.0]], [[1.0]], [[1.0]], [[0.0]], discrete=False)
    >>> round(norm, 12), peak
    (0.5, 0.0)
    >>> norm, peak = hinf_norm([[-0.5]], [[1.0]], [[1.0]], [[0.0]], discrete=True, Ts=0.1)
    >>> round(norm, 12), round(peak, 6)  # 1 / (z + 0.5) peaks at z = -1, the Nyquist frequency
    (2.0, 31.415927)
    """
    A, B, C, D = _check_system(A, B, C, D)
    Ts = _check_Ts(Ts, discrete)
    if not (isinstance(tol, numbers.Real) and 0 < tol < 1):
        raise ModelError(f"tol must be a number in (0, 1); got {tol!r}.")
    if A.shape[0] == 0:
        return _sigma_max(D), 0.0
    if not is_stable(A, discrete=discrete):
        return float("inf"), float("nan")
    gain = _Gain(A, B, C, D, discrete)
    lower, peak = _initial_bound(gain, discrete)
    hints = np.asarray(frequencies, dtype=float).ravel() * Ts
    hints = hints[np.isfinite(hints) & (hints >= 0) & ((hints <= np.pi) if discrete else True)]
    if hints.size:
        hinted = gain(hints)
        k = int(np.argmax(hinted))
        if hinted[k] > lower:
            lower, peak = float(hinted[k]), float(hints[k])
    if lower > 0:
        try:
            lower, peak = _level_set(gain, A, B, C, D, discrete, float(tol), lower, peak)
        except (la.LinAlgError, ValueError) as exc:
            warnings.warn(
                f"the level-set eigenvalue computation failed ({exc}); returning the best of its lower "
                f"bound and a {_FALLBACK_POINTS}-point frequency grid, which may underestimate the norm.",
                PlantwiseWarning, stacklevel=2,
            )
            grid, grid_peak = _grid(gain, discrete, _FALLBACK_POINTS)
            lower, peak = max((lower, peak), (grid, grid_peak))
    return lower, peak / Ts


def hinf_norm_grid(
    A: Any, B: Any, C: Any, D: Any, *, discrete: bool, Ts: float | None = None, n_points: int = 2000
) -> tuple[float, float]:
    """H-infinity norm estimated on a dense frequency grid refined around its peak.

    Parameters
    ----------
    A, B, C, D : array_like
        The model, as for :func:`hinf_norm`.
    discrete : bool
        Discrete or continuous time.
    Ts : float, optional
        Sample time of a discrete-time model (default 1); None for continuous time.
    n_points : int, default 2000
        Frequencies of the coarse grid: linear in ``[0, pi / Ts]`` (discrete) or 0 and
        logarithmic from a hundredth of the smallest to a hundred times the largest pole
        magnitude (continuous). 200 more between the peak's neighbours.

    Returns
    -------
    norm : float
        The largest gain on the grid, a lower bound of the norm up to the grid's resolution;
        ``inf`` if A is not strictly stable, ``||D||_2`` if n = 0.
    peak : float
        The grid frequency in rad/s where it was found (``nan`` if unstable, 0 if n = 0).

    Raises
    ------
    ModelError
        As for :func:`hinf_norm`, or ``n_points < 2``.
    DataError
        ``Ts`` not a positive number.

    Notes
    -----
    The behaviour of ``plantwise.reduce.hinf_norm`` before the level-set method: it can miss a
    narrow resonance between grid points. Cost O(n^3 + n_points n^2 min(m, p)).

    Examples
    --------
    >>> norm, peak = hinf_norm_grid([[-2.0]], [[1.0]], [[1.0]], [[0.0]], discrete=False)
    >>> round(norm, 12), peak
    (0.5, 0.0)
    """
    A, B, C, D = _check_system(A, B, C, D)
    Ts = _check_Ts(Ts, discrete)
    n_points = check_order(n_points, "n_points", 2)
    if A.shape[0] == 0:
        return _sigma_max(D), 0.0
    if not is_stable(A, discrete=discrete):
        return float("inf"), float("nan")
    norm, peak = _grid(_Gain(A, B, C, D, discrete), discrete, n_points)
    return norm, peak / Ts


def hinf_norm_sweep(
    A: Any, B: Any, C: Any, D: Any, *, discrete: bool, Ts: float | None = None, n_points: int = 80,
    peaks: int = 3, block: int = 8, power_steps: int = 2,
) -> tuple[float, float]:
    """Largest gain of a large sparse model over a frequency sweep refined at its peaks.

    Parameters
    ----------
    A : scipy.sparse matrix or array_like, shape (n, n)
        Strictly stable state matrix (kept sparse).
    B, C, D : array_like or scipy.sparse matrix
        Input, output and feedthrough matrices.
    discrete : bool
        Discrete or continuous time.
    Ts : float, optional
        Sample time of a discrete-time model (default 1); None for continuous time.
    n_points : int, default 80
        Frequencies of the sweep: 0 and log-spaced from 1e-4 to pi rad/sample (discrete), or 0
        and log-spaced over six decades around the spread of the diagonal of A (continuous).
    peaks : int, default 3
        Local maxima of the sweep refined by a bounded scalar search.
    block : int, default 8
        Columns of the block power iteration that gives sigma_max at one frequency; exact in
        one step when G has rank at most ``block`` (as the error of replacing one group).
    power_steps : int, default 2
        Power steps after the first.

    Returns
    -------
    norm : float
        The largest gain found: a lower bound of the H-infinity norm, equal to it when the
        peak is among the refined local maxima (``inf`` if A is not strictly stable).
    peak : float
        Its frequency in rad/s.

    Raises
    ------
    ModelError
        Shapes that do not agree, ``n_points < 2``.

    Notes
    -----
    For models beyond the size at which the O(n^3) level-set method of :func:`hinf_norm` pays
    (thousands of states). Each gain costs one sparse LU of ``zI - A`` and ``2 (power_steps + 1)``
    block solves (Halko, Martinsson & Tropp, SIAM Rev. 53(2), 2011, for the range finder).
    """
    from scipy.optimize import minimize_scalar  # imported here: see _polish

    A = sp.csc_array(A) if sp.issparse(A) else sp.csc_array(np.asarray(A, dtype=float))
    B, C, D = (_dense(M) if sp.issparse(M) else np.asarray(M, dtype=float) for M in (B, C, D))
    n = A.shape[0]
    if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n or D.shape != (C.shape[0], B.shape[1]):
        raise ModelError(f"shapes do not agree: A {A.shape}, B {B.shape}, C {C.shape}, D {D.shape}.")
    unit = _check_Ts(Ts, discrete)
    n_points = check_order(n_points, "n_points", 2)
    if n == 0:
        return _sigma_max(D), 0.0
    if not is_stable(A, discrete=discrete):
        return float("inf"), float("nan")
    rng = np.random.default_rng(0)
    k = min(block, B.shape[1], C.shape[0])
    start = rng.standard_normal((B.shape[1], k)).astype(complex)
    eye = sp.identity(n, format="csc")
    # complex copies once: the products below would convert the real matrices at every call
    Bc, Ct, Dc = B.astype(complex), np.ascontiguousarray(C.T).astype(complex), D.astype(complex)

    def gain(w: float) -> float:
        z = np.exp(1j * w) if discrete else 1j * w
        lu = spla.splu((z * eye - A).tocsc())
        X = start
        for step in range(power_steps + 1):
            Q, _ = np.linalg.qr(Ct.T @ lu.solve(Bc @ X) + Dc @ X)
            # G^H Q = B^T (zI - A)^{-H} C^H Q + D^H Q, with real B, C, D
            Gh = Bc.T @ lu.solve(Ct @ Q, trans="H") + Dc.T @ Q
            if step == power_steps:
                return float(np.linalg.svd(Gh, compute_uv=False)[0])
            X, _ = np.linalg.qr(Gh)

    if discrete:
        w = np.r_[0.0, np.logspace(-4, np.log10(np.pi), n_points - 1)]
    else:
        scale = np.abs(A.diagonal())
        scale = scale[scale > 0]
        low = np.log10(scale.min()) - 2 if scale.size else -3.0
        w = np.r_[0.0, np.logspace(low, low + 6, n_points - 1)]
    gains = np.array([gain(wk) for wk in w])
    best, at = float(gains.max()), float(w[int(np.argmax(gains))])
    interior = [j for j in range(w.size) if gains[j] >= gains[max(j - 1, 0)] and gains[j] >= gains[min(j + 1, w.size - 1)]]
    for j in sorted(interior, key=lambda j: -gains[j])[:peaks]:
        lo, hi = w[max(j - 1, 0)], w[min(j + 1, w.size - 1)]
        if hi <= lo:
            continue
        found = minimize_scalar(lambda x: -gain(x), bounds=(lo, hi), method="bounded",
                                options={"xatol": 1e-8 * max(hi, 1e-3)})
        if -found.fun > best:
            best, at = float(-found.fun), float(found.x)
    return best, at / unit


def h2_norm(A: Any, B: Any, C: Any, D: Any, *, discrete: bool) -> float:
    r"""H2 norm of ``G = C (sI - A)^{-1} B + D`` from a Gramian.

    Parameters
    ----------
    A : array_like or scipy.sparse matrix, shape (n, n)
        State matrix, strictly stable. A sparse A with more than 1500 states takes the
        low-rank ADI path.
    B : array_like or scipy.sparse matrix, shape (n, m)
        Input matrix.
    C : array_like or scipy.sparse matrix, shape (p, n)
        Output matrix.
    D : array_like, shape (p, m)
        Feedthrough matrix.
    discrete : bool
        Discrete or continuous time.

    Returns
    -------
    float
        ``sqrt(trace(C P C^T) + trace(D D^T))`` (discrete) or ``sqrt(trace(C P C^T))``
        (continuous), ``inf`` for continuous time with a nonzero D; ``||D||_F`` (discrete) or 0
        (continuous, D = 0) for n = 0.

    Raises
    ------
    ModelError
        Shapes that do not agree, NaN or inf entries.
    StabilityError
        A is not strictly stable (the H2 norm is not defined).
    ConvergenceError, NumericalError
        From the Lyapunov solver (:mod:`plantwise.linalg.lyapunov`).

    Notes
    -----
    With the controllability Gramian P of ``(A, B)`` the squared norm is ``trace(C P C^T)``
    (plus ``trace(D D^T)`` in discrete time, the impulse response's term at k = 0); when
    p < m the observability Gramian is used instead, ``trace(B^T Q B)``, which needs the factor
    of a Lyapunov equation with fewer right-hand sides. Dense: Bartels-Stewart
    (:func:`plantwise.linalg.lyapunov.solve_lyapunov`, O(n^3)). Large sparse A: the LR-ADI
    factor ``P ~= Z Z^T`` (:func:`plantwise.linalg.lyapunov.lyapunov_factor`, relative residual
    1e-10) and ``||C Z||_F^2``. See e.g. Sec. 4.6 of [1]_.

    References
    ----------
    .. [1] A. C. Antoulas, "Approximation of Large-Scale Dynamical Systems", SIAM, 2005.

    Examples
    --------
    >>> round(h2_norm([[-2.0]], [[1.0]], [[1.0]], [[0.0]], discrete=False), 12)  # 1/sqrt(2a)
    0.5
    >>> round(h2_norm([[0.5]], [[1.0]], [[1.0]], [[1.0]], discrete=True) ** 2, 12)  # 1 + 1/(1-a^2)
    2.333333333333
    """
    sparse = sp.issparse(A)
    A = sp.csr_array(A, dtype=float) if sparse else as_matrix(A, "A")
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ModelError(f"A must be square (n, n); got shape {tuple(A.shape)}.")
    n = A.shape[0]
    B = as_matrix(_dense(B), "B", (n, None))
    C = as_matrix(_dense(C), "C", (None, n))
    D = as_matrix(_dense(D), "D", (C.shape[0], B.shape[1]))
    feedthrough = float(np.sum(D * D))
    if not discrete and feedthrough > 0:
        return float("inf")
    if n == 0:
        return float(np.sqrt(feedthrough)) if discrete else 0.0
    if C.shape[0] < B.shape[1]:  # the observability Gramian: fewer right-hand sides
        A, B, C = A.T, C.T, B.T
    if sparse and n > _DENSE_MAX_STATES:
        Z = lyapunov_factor(A, B, discrete=discrete, method="adi").Z
        value = float(np.sum((C @ Z) ** 2))
    else:
        P = solve_lyapunov(A, B, discrete=discrete)
        value = float(np.trace(C @ P @ C.T))
    return float(np.sqrt(max(value, 0.0) + (feedthrough if discrete else 0.0)))


# ---------------------------------------------------------------------- validation
def _dense(M: Any) -> Any:
    return M.toarray() if sp.issparse(M) else M


def _check_system(A: Any, B: Any, C: Any, D: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return (A, B, C, D) as finite dense float arrays of agreeing shapes."""
    A = as_matrix(_dense(A), "A")
    if A.shape[0] != A.shape[1]:
        raise ModelError(f"A must be square (n, n); got shape {A.shape}.")
    n = A.shape[0]
    B = as_matrix(_dense(B), "B", (n, None))
    C = as_matrix(_dense(C), "C", (None, n))
    D = as_matrix(_dense(D), "D", (C.shape[0], B.shape[1]))
    return A, B, C, D


def _check_Ts(Ts: Any, discrete: bool) -> float:
    """The unit of the returned frequencies: Ts (discrete, default 1) or 1 (continuous)."""
    if not discrete:
        if Ts is not None:
            raise ModelError(
                f"Ts={Ts!r} was given for a continuous-time model; pass Ts=None, or discrete=True "
                "for a sampled model."
            )
        return 1.0
    return 1.0 if Ts is None else float(check_sample_time(Ts))


# ---------------------------------------------------------------------- gains
def _sigma_max(G: np.ndarray) -> float:
    return float(np.linalg.svd(G, compute_uv=False)[0]) if G.size else 0.0


class _Gain:
    """sigma_max of G at frequencies w (rad/sample in discrete time), from a Schur form of A.

    ``A = Z T Z^H`` once; then ``G = (C Z)(zI - T)^{-1}(Z^H B) + D`` is one triangular solve
    per frequency (Laub 1981), from the right or the left, whichever has fewer columns.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, discrete: bool) -> None:
        T, Z = la.schur(A, output="complex")
        self.T, self.ZB, self.CZ, self.D = T, Z.conj().T @ B, C @ Z, D
        self.discrete = discrete
        self.left = C.shape[0] < B.shape[1]

    def __call__(self, w: np.ndarray) -> np.ndarray:
        out = np.empty(len(w))
        n = self.T.shape[0]
        for k, wk in enumerate(w):
            if np.isinf(wk):
                out[k] = _sigma_max(self.D)
                continue
            shifted = (np.exp(1j * wk) if self.discrete else 1j * wk) * np.eye(n) - self.T
            if self.left:  # G^T = (Z^H B)^T (zI - T)^{-T} (C Z)^T
                G = la.solve_triangular(shifted, self.CZ.T, trans="T", check_finite=False).T @ self.ZB
            else:
                G = self.CZ @ la.solve_triangular(shifted, self.ZB, check_finite=False)
            out[k] = _sigma_max(G + self.D)
        return out


def _initial_bound(gain: _Gain, discrete: bool) -> tuple[float, float]:
    """Largest gain at 0, at the pole frequencies and at infinity or Nyquist (Bruinsma-Steinbuch)."""
    poles = np.diag(gain.T)
    if discrete:
        w = np.unique(np.r_[0.0, np.pi, np.abs(np.angle(poles))])
    else:
        w = np.unique(np.r_[0.0, np.abs(poles), np.inf])
    gains = gain(w)
    k = int(np.argmax(gains))
    # ||D|| bounds the norm from below in discrete time too (maximum modulus principle at z = inf),
    # and the level-set matrices need gamma > ||D||.
    return max(float(gains[k]), _sigma_max(gain.D)), float(w[k])


def _level_set(
    gain: _Gain, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, discrete: bool,
    tol: float, lower: float, peak: float,
) -> tuple[float, float]:
    """Bruinsma-Steinbuch iteration from the lower bound (lower, peak), polished; see hinf_norm's Notes."""
    for _ in range(_MAX_ITER):
        w = _crossings(A, B, C, D, (1 + 2 * tol) * lower, discrete)
        mid = (w[:-1] + w[1:]) / 2
        gains = gain(mid)
        if mid.size and gains.max() > lower:
            k = int(np.argmax(gains))
            lower, peak = float(gains[k]), float(mid[k])
            continue
        # No crossing (or only rounding): gamma is above the norm, unless rounding in the
        # unstructured eigenvalues hid the crossings of a resonance sharper than they resolve.
        polished, at = _polish(gain, discrete, peak)
        if polished <= (1 + 2 * tol) * lower:
            return (polished, at) if polished > lower else (lower, peak)
        lower, peak = polished, at
    warnings.warn(
        f"the level-set iteration did not converge in {_MAX_ITER} steps; the H-infinity norm "
        f"{lower:.12g} is a lower bound.", PlantwiseWarning, stacklevel=3,
    )
    return lower, peak


def _polish(gain: _Gain, discrete: bool, peak: float) -> tuple[float, float]:
    """Local maximum of the gain near ``peak``, within the width of the nearest resonance."""
    from scipy.optimize import minimize_scalar  # imported here: it doubles the import time of plantwise.linalg

    if np.isinf(peak):
        return gain([peak])[0], peak
    poles = np.diag(gain.T)
    if discrete:
        frequency, width = np.abs(np.angle(poles)), 1 - np.abs(poles)
    else:
        frequency, width = np.abs(poles.imag), -poles.real
    k = int(np.argmin(np.abs(frequency - peak)))
    reach = 2 * width[k] + abs(frequency[k] - peak)
    lo, hi = max(peak - reach, 0.0), (min(peak + reach, np.pi) if discrete else peak + reach)
    found = minimize_scalar(lambda w: -gain([w])[0], bounds=(lo, hi), method="bounded",
                            options={"xatol": _EPS * max(hi, 1.0)})
    return float(-found.fun), float(found.x)


def _crossings(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, gamma: float, discrete: bool
               ) -> np.ndarray:
    """Sorted frequencies w >= 0 (rad/sample in discrete time) where gamma is a singular value of G."""
    n, m = B.shape
    factor = la.cho_factor(gamma**2 * np.eye(m) - D.T @ D)
    RDC = la.cho_solve(factor, D.T @ C)
    F = A + B @ RDC
    W = B @ la.cho_solve(factor, B.T)
    Q = C.T @ C + (D.T @ C).T @ RDC
    if discrete:
        M = np.block([[F, W], [np.zeros((n, n)), np.eye(n)]])
        L = np.block([[np.eye(n), np.zeros((n, n))], [Q, F.T]])
        alpha, beta = la.eigvals(M, L, homogeneous_eigvals=True, overwrite_a=True, check_finite=False)
        finite = (np.abs(beta) > _EPS * np.abs(alpha)) & (np.abs(alpha) > _EPS * np.abs(beta))
        lam = alpha[finite] / beta[finite]
        on = _unpaired(lam, 1 / lam.conj()) | (np.abs(np.abs(lam) - 1) <= _NEAR_AXIS)
        w = np.abs(np.angle(lam[on]))
    else:
        H = np.block([[F, W], [-Q, -F.T]])
        near = _NEAR_AXIS * np.linalg.norm(H, 1)
        lam = la.eigvals(H, overwrite_a=True, check_finite=False)
        on = _unpaired(lam, -lam.conj()) | (np.abs(lam.real) <= _NEAR_AXIS * np.abs(lam) + near)
        w = np.abs(lam[on].imag)
    return np.unique(w[np.isfinite(w)])


def _unpaired(lam: np.ndarray, mirror: np.ndarray) -> np.ndarray:
    """Which eigenvalues lie on the axis (circle): those without a partner at their mirror image.

    The spectrum of a Hamiltonian matrix is symmetric about the imaginary axis (``lambda`` and
    ``-conj(lambda)``), that of a symplectic pencil about the unit circle (``1 / conj(lambda)``).
    A computed eigenvalue off the axis has its computed partner at its mirror image, up to
    rounding; one on the axis is its own mirror, and rounding (amplified by its condition number,
    e.g. for close crossings) moves it off the axis *without* a partner. So an eigenvalue counts
    as on the axis when no other eigenvalue is nearer its mirror than it is itself (ties, as for
    exactly repeated eigenvalues, count as on). A spurious crossing only adds a midpoint to test.
    """
    if lam.size == 0:
        return np.zeros(0, dtype=bool)
    distance = np.abs(mirror[:, None] - lam[None, :])
    own = distance[np.arange(lam.size), np.arange(lam.size)].copy()
    np.fill_diagonal(distance, np.inf)
    return distance.min(axis=1) >= own


def _grid(gain: _Gain, discrete: bool, n_points: int) -> tuple[float, float]:
    """Largest gain on a coarse grid and on a fine one between the peak's neighbours."""
    if discrete:
        w = np.linspace(0.0, np.pi, n_points)
    else:
        scale = np.abs(np.diag(gain.T))
        w = np.r_[0.0, np.logspace(np.log10(max(scale.min(), 1e-6)) - 2, np.log10(scale.max()) + 2, n_points)]
    gains = gain(w)
    k = int(np.argmax(gains))
    fine = np.linspace(w[max(k - 1, 0)], w[min(k + 1, w.size - 1)], _REFINE_POINTS)
    fine_gains = gain(fine)
    j = int(np.argmax(fine_gains))
    return max((float(gains[k]), float(w[k])), (float(fine_gains[j]), float(fine[j])))
