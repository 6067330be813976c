"""Strict stability of a state matrix, with one tolerance for the whole package.

A pole counts as strictly stable when it lies inside the stability region by more than
rounding can move it. The eigenvalues of a computed matrix are those of a matrix within
about ``eps ||A||`` of it, so a pole is taken as *on* the boundary when

- continuous time: ``Re s >= -margin - STABILITY_TOL * ||A||_1``;
- discrete time: ``|z| >= 1 - margin - STABILITY_TOL * max(1, ||A||_1)``;

with ``STABILITY_TOL = 1000 eps`` (about 2.2e-13). The continuous test scales with A, so it
does not depend on the time unit; the discrete one with ``max(1, ||A||_1)``, since |z| is
compared with 1. An integrating mode computed as ``s = 1e-17`` or ``z = 1 - 1e-16`` is
therefore not stable, whatever the sign of its rounding, while the slowest genuine modes of
the plants plantwise handles lie many orders of magnitude inside.

Every stability decision of plantwise goes through :func:`is_stable`,
:func:`require_stable` or :func:`stable_poles`: the Gramians and balanced reduction
(seed Sec. 2.7), ``StateSpace.is_stable`` and the stable/unstable split.
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np
import scipy.sparse as sp

from plantwise.errors import ModelError, StabilityError

__all__ = ["STABILITY_TOL", "is_stable", "require_stable", "stable_poles", "pole_text"]

#: Relative distance from the stability boundary below which a pole counts as on it.
STABILITY_TOL = 1000 * np.finfo(float).eps


def _dense(A: Any) -> np.ndarray:
    return A.toarray() if sp.issparse(A) else np.asarray(A, dtype=float)


def _check_margin(margin: Any, discrete: bool) -> float:
    if isinstance(margin, bool) or not isinstance(margin, numbers.Real) or not np.isfinite(margin) or margin < 0:
        raise ModelError(f"margin must be a finite number >= 0; got {margin!r}.")
    if discrete and margin >= 1:
        raise ModelError(f"margin must be < 1 for a discrete-time model; got {margin!r}.")
    return float(margin)


def stable_poles(poles: Any, scale: float, *, discrete: bool, margin: float = 0.0) -> np.ndarray:
    """Which of the given poles are strictly stable, by the tolerance of this module.

    Parameters
    ----------
    poles : array_like of complex
        Eigenvalues of a state matrix A.
    scale : float
        ``||A||_1`` of that matrix (the scale of the rounding in its eigenvalues).
    discrete : bool
        Discrete time (poles z, region |z| < 1) or continuous time (poles s, region Re s < 0).
    margin : float, default 0.0
        Extra distance from the boundary to require (see :func:`is_stable`).

    Returns
    -------
    ndarray of bool
        True for each pole inside the region by more than ``margin`` plus the tolerance.

    Examples
    --------
    >>> stable_poles([0.5, 1 - 1e-16, 1.2], 1.2, discrete=True).tolist()
    [True, False, False]
    """
    p = np.asarray(poles, dtype=complex)
    if discrete:
        return np.abs(p) < 1.0 - margin - STABILITY_TOL * max(1.0, scale)
    return p.real < -margin - STABILITY_TOL * scale


def eigenvalues(A: Any) -> np.ndarray:
    """Eigenvalues of a dense square matrix (complex), by ``numpy.linalg.eigvals``.

    Not ``scipy.linalg.eigvals``: SciPy 1.17.1 returns wrong eigenvalues once entries exceed
    about 1e138 (``[[1e140]]`` gives 1.49e138; a stable triangular matrix with a 1e200
    off-diagonal entry gets eigenvalues near 1e-62 instead of its diagonal), while NumPy's
    LAPACK driver balances and scales the matrix first.
    """
    return np.linalg.eigvals(np.asarray(A, dtype=float)).astype(complex)


def _poles_and_scale(A: Any) -> tuple[np.ndarray, float]:
    A = _dense(A)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ModelError(f"A must be a square matrix; got shape {A.shape}.")
    if A.shape[0] == 0:
        return np.zeros(0, dtype=complex), 0.0
    if not np.all(np.isfinite(A)):
        raise ModelError("A has NaN or inf entries; its stability is undefined.")
    # The scale of the rounding: the norm of the balanced matrix that the QR iteration sees
    # (LAPACK's gebal: eigenvalues isolated by permutation are its diagonal entries, the rest a
    # scaled block), not that of A: a 1e200 entry above the diagonal of a triangular matrix
    # leaves its eigenvalues exact. The largest diagonal entry counts too: a pole next to a much
    # faster one is within rounding of the boundary.
    from scipy.linalg import lapack

    balanced, lo, hi, _, _ = lapack.dgebal(A, permute=1, scale=1)
    block = float(np.linalg.norm(balanced[lo:hi + 1, lo:hi + 1], 1)) if hi >= lo else 0.0
    return eigenvalues(A), max(block, float(np.max(np.abs(np.diag(balanced)))))


def is_stable(A: Any, *, discrete: bool, margin: float = 0.0) -> bool:
    """True if every eigenvalue of ``A`` lies strictly inside the stability region.

    Parameters
    ----------
    A : array_like or scipy.sparse matrix, shape (n, n)
        State matrix (a sparse one is converted to dense; the test costs O(n^3)).
    discrete : bool
        Discrete time (``|z| < 1``) or continuous time (``Re s < 0``).
    margin : float, default 0.0
        Require in addition ``|z| < 1 - margin`` (discrete, ``0 <= margin < 1``) or
        ``Re s < -margin`` (continuous, ``margin >= 0``).

    Returns
    -------
    bool
        True for an empty A (no poles).

    Raises
    ------
    ModelError
        If A is not square or holds NaN/inf, or ``margin`` is out of range.

    Notes
    -----
    A pole closer to the boundary than the rounding of the eigenvalue computation
    (``STABILITY_TOL * ||A||_1``; see the module notes) counts as on it.

    Examples
    --------
    >>> is_stable([[0.95]], discrete=True), is_stable([[0.95]], discrete=True, margin=0.1)
    (True, False)
    >>> is_stable([[0.0]], discrete=False)
    False
    """
    margin = _check_margin(margin, discrete)
    poles, scale = _poles_and_scale(A)
    return bool(np.all(stable_poles(poles, scale, discrete=discrete, margin=margin)))


def pole_text(value: complex, discrete: bool) -> str:
    """How messages name a pole: ``z = 0.5+0.1j (|z| = 0.509902)`` or ``s = -2``.

    Parameters
    ----------
    value : complex
        The pole.
    discrete : bool
        Discrete time (adds the modulus) or continuous time.

    Returns
    -------
    str
    """
    value = complex(value)
    text = f"{value.real:.6g}" if value.imag == 0 else f"{value.real:.6g}{value.imag:+.6g}j"
    return f"z = {text} (|z| = {abs(value):.6g})" if discrete else f"s = {text}"


def require_stable(
    A: Any,
    *,
    discrete: bool,
    what: str = "the Gramian",
    remedy: str = "stabilize the model (e.g. close the level or pressure loops, or add a "
    "pressure-dependent consumer), or reduce only its stable part",
) -> None:
    """Raise :class:`~plantwise.errors.StabilityError` naming the worst pole unless ``A`` is strictly stable.

    Parameters
    ----------
    A : array_like or scipy.sparse matrix, shape (n, n)
        State matrix.
    discrete : bool
        Discrete or continuous time.
    what : str, default "the Gramian"
        What needs stability, for the message (e.g. ``"balanced reduction"``).
    remedy : str, optional
        What the user can do, for the message.

    Returns
    -------
    None

    Raises
    ------
    StabilityError
        If a pole is on or outside the stability boundary by the test of :func:`is_stable`;
        the message names the pole farthest out.
    ModelError
        If A is not square or holds NaN/inf.

    Examples
    --------
    >>> require_stable([[-1.0, 0.0], [0.0, 0.0]], discrete=False, what="balanced reduction")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    plantwise.errors.StabilityError: balanced reduction needs a strictly stable model; A has a pole at s = 0, ...
    """
    poles, scale = _poles_and_scale(A)
    if np.all(stable_poles(poles, scale, discrete=discrete)):
        return
    worst = poles[np.argmax(np.abs(poles))] if discrete else poles[np.argmax(poles.real)]
    raise StabilityError(
        f"{what} needs a strictly stable model; A has a pole at {pole_text(worst, discrete)}, on or outside "
        f"the stability boundary. An integrating or unstable mode has no finite Gramian: {remedy}."
    )
