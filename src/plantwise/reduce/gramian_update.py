r"""Gramian blocks of every on/off configuration from the all-on Gramians (seed Sec. 2.7).

The structured reduction of a group needs only the diagonal blocks P_gg, Q_gg of the
plant-wide Gramians on the group's states, in every configuration the group can be in. A
configuration switches units off: their states leave the global model and a few rows of A
and B change (the units they fed). With the all-on Gramian P (solved once) restricted to the
states that stay, ``X = P[k, k]``, the configuration's Gramian is ``X + dP`` where

.. math::

    A_c\, dP\, A_c^T - dP + R = 0, \qquad R = A_c X A_c^T - X + B_c B_c^T

(discrete time; ``A_c dP + dP A_c^T + R = 0`` with ``R = A_c X + X A_c^T + B_c B_c^T`` in
continuous time), and R vanishes outside the rows and columns S of the states whose rows of
A or B changed or that were fed by a unit switched off: ``R = U W^T + W U^T`` with
``U = I[:, S]``, ``W = R[:, S] - U R[S, S] / 2``. The eigenvectors of ``[U W] J [U W]^T``
(``J = [[0, I], [I, 0]]``, through a QR of ``[U W]``) split it as
``R = Y_+ Y_+^T - Y_- Y_-^T`` without cancellation, and
``dP = Z_+ Z_+^T - Z_- Z_-^T``, two Lyapunov equations with |S| columns on the right, solved
by low-rank ADI on the sparse A_c (:func:`plantwise.linalg.lyapunov.lyapunov_factor`). The
cost per configuration is a few sparse solves with |S| right-hand sides instead of a dense
O(n^3) solve; the result is exact up to the ADI tolerance.

The same holds for Q with ``(A_c^T, C_c^T)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp

from plantwise.errors import StructureError
from plantwise.linalg.lyapunov import adi_shifts, gramians, lyapunov_factor, lyapunov_factors
from plantwise.models import StateSpace

__all__ = ["ConfigurationGramians"]

# Entries of A or B that differ by less than this (relative to the largest) count as equal:
# the all-on and the configuration's models are assembled separately and may differ by rounding.
_SAME = 1e-13


def _sparse(M: Any) -> sp.csr_array:
    return sp.csr_array(M)


def _changed_rows(M_new: sp.csr_array, M_old: sp.csr_array, scale: float) -> np.ndarray:
    diff = (M_new - M_old).tocoo()
    return np.unique(diff.row[np.abs(diff.data) > _SAME * scale])


class ConfigurationGramians:
    """The all-on plant's Gramians, and the group blocks of each configuration's Gramians.

    Parameters
    ----------
    plant : Plant
        The plant with every unit of the groups switched on; its global model must be strictly
        stable (and so must every configuration's).
    tol : float, default 1e-12
        Relative residual of the low-rank updates.
    method : {"adi", "dense", "auto"}, default "adi"
        How the updates' Lyapunov equations are solved
        (:func:`plantwise.linalg.lyapunov.lyapunov_factor`); ADI costs a few sparse solves
        with |S| right-hand sides.

    Attributes
    ----------
    P, Q : ndarray
        The all-on controllability and observability Gramians (dense).
    state_names : tuple of str
        The all-on global model's states (``unit.state``).

    Raises
    ------
    StabilityError
        The all-on global model is not strictly stable.

    Notes
    -----
    Seed Sec. 2.7 (structured reduction with the plant-wide Gramians); the update is the
    low-rank right-hand side form of Benner, Li & Penzl, "Numerical solution of large-scale
    Lyapunov equations, Riccati equations, and linear-quadratic optimal control problems",
    Numer. Linear Algebra Appl. 15 (2008).
    """

    def __init__(self, plant: Any, *, tol: float = 1e-12, method: str = "adi") -> None:
        full = plant.global_model(sparse=True)
        self._discrete = full.is_discrete
        self._A, self._B, self._C = (_sparse(M) for M in (full.A, full.B, full.C))
        self.P, self.Q = gramians(full.A, full.B, full.C, discrete=self._discrete)
        self.state_names = tuple(full.state_names)
        self._index = {name: k for k, name in enumerate(self.state_names)}
        self._BBt = (self._B @ self._B.T).tocsr()
        self._CtC = (self._C.T @ self._C).tocsr()
        self._scale = {name: float(np.max(np.abs(M.data), initial=1.0))
                       for name, M in (("A", self._A), ("BBt", self._BBt), ("CtC", self._CtC))}
        self._tol = tol
        self._method = method
        # The configurations' A differ from the all-on A in a few rows: its ADI shifts serve them all.
        self._shifts = adi_shifts(self._A, discrete=self._discrete) if method == "adi" else None

    def blocks(self, model: StateSpace, states: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """Diagonal blocks on ``states`` of the Gramians of a configuration's global model.

        Parameters
        ----------
        model : StateSpace
            The configuration's global model (the plant with some units switched off), whose
            states are a subset of the all-on states, by name.
        states : sequence of str
            The states of the block (e.g. a group's units that are on), names of ``model``.

        Returns
        -------
        P_block, Q_block : ndarray, shape (len(states), len(states))

        Raises
        ------
        StructureError
            ``model`` has a state the all-on plant does not have, or ``states`` names a state
            ``model`` does not have.
        StabilityError, ConvergenceError
            The configuration's global model is not strictly stable (a shifted matrix is
            singular, or the update's ADI does not converge).
        """
        unknown = [s for s in model.state_names if s not in self._index]
        if unknown:
            raise StructureError(f"states {unknown[:5]} are not states of the all-on plant.")
        position = {name: k for k, name in enumerate(model.state_names)}
        missing = [s for s in states if s not in position]
        if missing:
            raise StructureError(f"states {missing[:5]} are not states of this configuration.")
        keep = np.array([self._index[s] for s in model.state_names], dtype=int)
        block = np.array([position[s] for s in states], dtype=int)
        removed = np.setdiff1d(np.arange(len(self.state_names)), keep)
        A_c, B_c, C_c = (_sparse(M) for M in (model.A, model.B, model.C))
        rows = self._A[keep]
        A_k = rows[:, keep]
        touched = np.union1d(_changed_rows(A_c, A_k, self._scale["A"]), rows[:, removed].tocoo().row)
        BBt_c = (B_c @ B_c.T).tocsr()
        support_p = np.union1d(touched, _changed_rows(BBt_c, self._BBt[keep][:, keep], self._scale["BBt"]))
        parts_p = self._update_rhs(A_c, self.P, keep, BBt_c, support_p)
        At_c, At_k = A_c.T.tocsr(), A_k.T.tocsr()
        touched_t = np.union1d(_changed_rows(At_c, At_k, self._scale["A"]), self._A[removed][:, keep].tocoo().col)
        CtC_c = (C_c.T @ C_c).tocsr()
        support_q = np.union1d(touched_t, _changed_rows(CtC_c, self._CtC[keep][:, keep], self._scale["CtC"]))
        parts_q = self._update_rhs(At_c, self.Q, keep, CtC_c, support_q)
        P = self.P[np.ix_(keep[block], keep[block])].copy()
        Q = self.Q[np.ix_(keep[block], keep[block])].copy()
        if not (parts_p or parts_q):
            return P, Q
        if self._method == "adi":
            zp, zq = lyapunov_factors(A_c, [Y for _, Y in parts_p], [Y.T for _, Y in parts_q],
                                      discrete=self._discrete, tol=self._tol, shifts=self._shifts)
        else:
            zp = [lyapunov_factor(A_c, Y, discrete=self._discrete, method=self._method, tol=self._tol)
                  for _, Y in parts_p]
            zq = [lyapunov_factor(At_c, Y, discrete=self._discrete, method=self._method, tol=self._tol)
                  for _, Y in parts_q]
        for X, parts, factors in ((P, parts_p, zp), (Q, parts_q, zq)):
            for (sign, _), f in zip(parts, factors):
                Z = f.Z[block]
                X += sign * (Z @ Z.T)
        return P, Q

    def _update_rhs(self, A: sp.csr_array, X_all: np.ndarray, keep: np.ndarray, BBt: sp.csr_array,
                    support: np.ndarray) -> list[tuple[float, np.ndarray]]:
        """``R = Y+ Y+^T - Y- Y-^T`` of the update's Lyapunov equation for ``(A, BBt)`` with
        ``X = X_all[keep, keep]`` (see the module notes)."""
        if support.size == 0:
            return []
        n = A.shape[0]

        def columns(J: np.ndarray) -> np.ndarray:  # X[:, J] without copying X
            return X_all[np.ix_(keep, keep[J])]

        # R[:, S] without forming R; X A_S^T = X[:, N] A_S^T[N] with N the columns A[S] touches
        A_St = sp.csc_array(A[support].T)
        touched = np.flatnonzero(np.diff(sp.csr_array(A_St).indptr))
        XA = columns(touched) @ A_St[touched].toarray()
        X_S = columns(support)
        if self._discrete:
            RS = A @ XA - X_S + BBt[:, support].toarray()
        else:
            RS = A @ X_S + XA + BBt[:, support].toarray()
        U = np.zeros((n, support.size))
        U[support, np.arange(support.size)] = 1.0
        W = RS - 0.5 * (U @ RS[support])
        # R = [U W] J [U W]^T, J = [[0, I], [I, 0]]: its eigenvectors give R = Y+ Y+^T - Y- Y-^T
        # without the cancellation of (U +- W) / sqrt(2)
        basis, T = np.linalg.qr(np.hstack([U, W]))
        k = support.size
        J = np.block([[np.zeros((k, k)), np.eye(k)], [np.eye(k), np.zeros((k, k))]])
        lam, V = np.linalg.eigh(T @ J @ T.T)
        big = np.abs(lam) > 1e-14 * max(np.abs(lam).max(initial=0.0), np.finfo(float).tiny)
        parts = []
        for sign in (1.0, -1.0):
            part = big & (sign * lam > 0)
            if part.any():
                parts.append((sign, basis @ (V[:, part] * np.sqrt(sign * lam[part]))))
        return parts
