"""Relaxed LQ control: the LQ criterion, its Bellman function and the relaxed-LQ constraint.

Seed Sec. 2.8 ([HPL4]): with stage cost ``l(x, u) = x'Qx + x'Su + u'Ru`` and the Riccati
solution ``P`` (Bellman function ``V_t = x_t' P x_t``), any input sequence over a horizon h
satisfies ``J(u_t..u_{t+h-1}) + V_{t+h} >= V_t`` with equality exactly at the LQ inputs. The
relaxed LQ controller admits the inputs with ``J + V_{t+h} <= V_t + k``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from plantwise.errors import ModelError, NumericalError, StabilityError
from plantwise.models import StateSpace
from plantwise.validation import as_matrix, check_order

__all__ = ["RelaxedLQ", "RelaxedLQConstraint", "is_stabilizable"]


def is_stabilizable(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> bool:
    """PBH test: ``rank [A - lam I, B] = n`` for every eigenvalue ``|lam| >= 1``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        Discrete-time state matrix.
    B : ndarray, shape (n, m)
        Input matrix.
    tol : float
        Relative rank and unit-circle tolerance.

    Returns
    -------
    bool
    """
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if abs(lam) >= 1 - tol:
            M = np.hstack([A - lam * np.eye(n), B])
            s = np.linalg.svd(M, compute_uv=False)
            if s[-1] <= tol * max(1.0, s[0]):
                return False
    return True


@dataclass(frozen=True)
class RelaxedLQConstraint:
    """The relaxed-LQ constraint ``U' H2 U + f2' U + c2 <= 0`` over a horizon (seed Sec. 2.8).

    Attributes
    ----------
    H2, f2, c2 : ndarray, ndarray, float
        Quadratic, linear and constant terms (``c2`` includes ``-k``).
    U_lq : ndarray, shape (h*m,)
        The LQ input trajectory ``-(1/2) H2^-1 f2``, the centre of the ellipsoid.
    radius : float
        ``r`` in the equivalent form ``(U - U_lq)' H2 (U - U_lq) <= r``; ``r = k`` up to rounding
        (Bellman's principle), and exactly 0 when ``k = 0``.
    k : float
        The extra-cost allowance.
    """

    H2: np.ndarray
    f2: np.ndarray
    c2: float
    U_lq: np.ndarray
    radius: float
    k: float

    def value(self, U: np.ndarray) -> float:
        """``U' H2 U + f2' U + c2`` (<= 0 when feasible)."""
        U = np.asarray(U, dtype=float).reshape(-1)
        return float(U @ self.H2 @ U + self.f2 @ U + self.c2)


class RelaxedLQ:
    """Infinite-horizon LQ control with cross term and its relaxed-LQ constraint (seed Sec. 2.8).

    Parameters
    ----------
    model : StateSpace
        Discrete-time model ``x_{t+1} = A x_t + B u_t`` (n states, m inputs) whose state is
        measured, e.g. :meth:`plantwise.models.ARX.to_nonminimal_statespace`.
    Q : array_like, shape (n, n)
        State weight, symmetric PSD.
    R : array_like, shape (m, m)
        Input weight, symmetric positive definite.
    S : array_like, shape (n, m), optional
        Cross weight as in the seed's stage cost ``x'Qx + x'Su + u'Ru`` (note: no factor 2).

    Attributes
    ----------
    A, B : ndarray
        The model's state and input matrices.
    P : ndarray
        Stabilizing solution of the discrete algebraic Riccati equation.
    K : ndarray
        LQ gain, ``u = -K x``.

    Raises
    ------
    ModelError
        A continuous-time model, shapes mismatch, Q not PSD, R not PD, or the stage cost is not
        jointly PSD.
    StabilityError
        ``(A, B)`` is not stabilizable.
    NumericalError
        The Riccati equation has no stabilizing solution.
    """

    def __init__(self, model: StateSpace, Q, R, S=None) -> None:
        if not isinstance(model, StateSpace) or not model.is_discrete:
            raise ModelError("RelaxedLQ needs a discrete-time StateSpace model; discretize it first.")
        A = as_matrix(model.A.toarray() if model.is_sparse else model.A, "A")
        n = A.shape[0]
        B = as_matrix(model.B.toarray() if model.is_sparse else model.B, "B", (n, None))
        m = B.shape[1]
        Q = as_matrix(Q, "Q", (n, n))
        R = as_matrix(R, "R", (m, m))
        S = np.zeros((n, m)) if S is None else as_matrix(S, "S", (n, m))
        for name, M in (("Q", Q), ("R", R)):
            if np.max(np.abs(M - M.T), initial=0.0) > 1e-10 * max(1.0, np.max(np.abs(M))):
                raise ModelError(f"{name} must be symmetric; pass ({name} + {name}.T) / 2.")
        Q, R = (Q + Q.T) / 2, (R + R.T) / 2
        scale = max(1.0, float(np.max(np.abs(Q), initial=0.0)))
        if np.linalg.eigvalsh(Q)[0] < -1e-12 * scale:
            raise ModelError("Q must be positive semidefinite (it weights the state in the LQ cost).")
        if np.linalg.eigvalsh(R)[0] <= 1e-12 * max(1.0, float(np.max(np.abs(R)))):
            raise ModelError("R must be positive definite: the relaxed-LQ ellipsoid needs a strictly convex input cost.")
        N = S / 2
        joint = np.block([[Q, N], [N.T, R]])
        if np.linalg.eigvalsh(joint)[0] < -1e-10 * max(1.0, float(np.max(np.abs(joint)))):
            raise ModelError("the stage cost [[Q, S/2], [S'/2, R]] must be PSD; reduce the cross weight S.")
        if not is_stabilizable(A, B):
            raise StabilityError("(A, B) is not stabilizable: an unstable mode cannot be reached by the input.")
        try:
            P = solve_discrete_are(A, B, Q, R, s=N)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise NumericalError(
                f"the Riccati equation has no stabilizing solution ({exc}); check that (A, Q) is detectable."
            ) from None
        P = (P + P.T) / 2
        self.A, self.B, self.Q, self.R, self.S = A, B, Q, R, S
        self.P = P
        self.Rb = R + B.T @ P @ B
        self.K = np.linalg.solve(self.Rb, B.T @ P @ A + N.T)
        self.n, self.m = n, m

    def lq_input(self, x: np.ndarray) -> np.ndarray:
        """LQ-optimal input ``-K x``.

        Parameters
        ----------
        x : array_like, shape (n,)
            State.

        Returns
        -------
        ndarray, shape (m,)
        """
        return -self.K @ np.asarray(x, dtype=float).reshape(-1)

    def bellman(self, x: np.ndarray) -> float:
        """Bellman function ``V = x' P x``.

        Parameters
        ----------
        x : array_like, shape (n,)
            State.

        Returns
        -------
        float
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        return float(x @ self.P @ x)

    def stage_cost(self, x: np.ndarray, u: np.ndarray) -> float:
        """Stage cost ``x'Qx + x'Su + u'Ru``.

        Parameters
        ----------
        x : array_like, shape (n,)
            State.
        u : array_like, shape (m,)
            Input.

        Returns
        -------
        float
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        u = np.asarray(u, dtype=float).reshape(-1)
        return float(x @ self.Q @ x + x @ self.S @ u + u @ self.R @ u)

    def prediction(self, h: int) -> tuple[np.ndarray, np.ndarray]:
        """Stacked states ``X = Phi x_t + Gamma U`` for ``x_t .. x_{t+h}``.

        Parameters
        ----------
        h : int
            Horizon.

        Returns
        -------
        Phi : ndarray, shape ((h + 1) n, n)
        Gamma : ndarray, shape ((h + 1) n, h m)
        """
        n, m = self.n, self.m
        Phi = np.zeros(((h + 1) * n, n))
        Gamma = np.zeros(((h + 1) * n, h * m))
        Ak = np.eye(n)
        for i in range(h + 1):
            Phi[i * n:(i + 1) * n] = Ak
            Ak = self.A @ Ak
        for i in range(1, h + 1):
            for j in range(i):
                Gamma[i * n:(i + 1) * n, j * m:(j + 1) * m] = np.linalg.matrix_power(self.A, i - 1 - j) @ self.B
        return Phi, Gamma

    def constraint(self, x: np.ndarray, h: int, k: float) -> RelaxedLQConstraint:
        """The relaxed-LQ constraint ``J(U) + V_{t+h} - V_t - k <= 0`` as a quadratic in ``U``.

        Parameters
        ----------
        x : array_like, shape (n,)
            Current state ``x_t``.
        h : int
            Horizon length, >= 1.
        k : float
            Extra-cost allowance, >= 0; ``k = 0`` leaves only the LQ trajectory.

        Returns
        -------
        RelaxedLQConstraint

        Notes
        -----
        With ``X = Phi x + Gamma U`` (``N = Gamma``, ``M = Phi`` in the seed),
        ``Qb = diag(Q, .., Q, P)``, ``Rb = diag(R, .., R)`` and ``Sb = [diag(S, .., S); 0]``:
        ``H2 = Gamma' Qb Gamma + sym(Gamma' Sb) + Rb``, ``f2 = 2 Gamma' Qb Phi x + Sb' Phi x`` and
        ``c2 = x' Phi' Qb Phi x - x'Px - k``. The seed prints ``N' Sb`` unsymmetrized; only its
        symmetric part enters ``U' H2 U``. Since ``min_U (J + V_{t+h}) = V_t``, the minimum of the
        left side is ``-k``, attained at ``U_lq = -(1/2) H2^-1 f2``, the LQ inputs.
        """
        h = check_order(h, "h", 1)
        k = float(k)
        if not np.isfinite(k) or k < 0:
            raise ModelError(f"the extra-cost allowance k must be finite and >= 0; got {k!r}.")
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (self.n,):
            raise ModelError(f"x must have {self.n} entries; got {x.shape}.")
        n, m = self.n, self.m
        Phi, Gamma = self.prediction(h)
        Qb = np.zeros(((h + 1) * n, (h + 1) * n))
        Sb = np.zeros(((h + 1) * n, h * m))
        for i in range(h):
            Qb[i * n:(i + 1) * n, i * n:(i + 1) * n] = self.Q
            Sb[i * n:(i + 1) * n, i * m:(i + 1) * m] = self.S
        Qb[h * n:, h * n:] = self.P
        Rb = np.kron(np.eye(h), self.R)
        GS = Gamma.T @ Sb
        H2 = Gamma.T @ Qb @ Gamma + (GS + GS.T) / 2 + Rb
        H2 = (H2 + H2.T) / 2
        px = Phi @ x
        f2 = 2 * Gamma.T @ (Qb @ px) + Sb.T @ px
        c2 = float(px @ Qb @ px - x @ self.P @ x - k)
        U_lq = self._lq_trajectory(x, h)
        # exact radius r = -(min of the quadratic) = k by Bellman; rounding kept out for k = 0
        radius = k
        return RelaxedLQConstraint(H2, f2, c2, U_lq, radius, k)

    def _lq_trajectory(self, x: np.ndarray, h: int) -> np.ndarray:
        U = np.zeros(h * self.m)
        xi = x.copy()
        for i in range(h):
            u = -self.K @ xi
            U[i * self.m:(i + 1) * self.m] = u
            xi = self.A @ xi + self.B @ u
        return U
