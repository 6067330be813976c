"""MPC-oriented input design: closed-loop MPC, application cost and scenarios (seed 2.11).

* :class:`MPC` -- a state-feedback tracking MPC solving one box-constrained QP per step
  (bounded least squares, exact active set);
* :func:`application_cost` -- ``V_app(theta) = sum_t ||y_ideal(t) - y_theta(t)||^2``
  (seed eq. (10)): the closed loop with the true plant, controlled by an MPC built on
  ``A(theta)``, against the loop whose MPC knows the true ``A(theta_0)``;
* :func:`draw_scenarios` -- scenarios ``(delta_i, V_app(theta_0 + delta_i))`` for the scenario
  approach of seed 2.11.4, to be used as the constraints (18) of :func:`design_input`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from scipy.optimize import lsq_linear

from plantwise.errors import ModelError, NumericalError

__all__ = ["MPC", "application_cost", "closed_loop", "draw_scenarios", "application_hessian"]


@dataclass(frozen=True)
class MPC:
    """Tracking MPC ``min sum_k ||x_k - r||^2 + rho ||u_k - u_{k-1}||^2``, ``u_min <= u <= u_max``.

    Parameters
    ----------
    A, B : ndarray
        Prediction model ``x+ = A x + B u`` (full state measured, seed eq. (16) without noise).
    horizon : int
        Prediction and control horizon ``H_p``.
    rho : float
        Weight on input moves.
    u_min, u_max : float or ndarray (m,)
        Input constraints.
    """

    A: np.ndarray
    B: np.ndarray
    horizon: int = 5
    rho: float = 0.1
    u_min: Any = -np.inf
    u_max: Any = np.inf

    def __post_init__(self) -> None:
        if self.horizon < 1 or self.rho < 0:
            raise ModelError("MPC needs horizon >= 1 and rho >= 0.")
        n, m, H = self.A.shape[0], self.B.shape[1], self.horizon
        powers = [np.eye(n)]
        for _ in range(H):
            powers.append(self.A @ powers[-1])
        Gamma = np.zeros((H * n, H * m))
        for k in range(H):
            for j in range(k + 1):
                Gamma[k * n:(k + 1) * n, j * m:(j + 1) * m] = powers[k - j] @ self.B
        D = np.eye(H * m) - np.eye(H * m, k=-m)
        object.__setattr__(self, "_phi", np.vstack(powers[1:]))
        object.__setattr__(self, "_lhs", np.vstack([Gamma, np.sqrt(self.rho) * D]))
        lo = np.broadcast_to(np.asarray(self.u_min, float), (m,))
        hi = np.broadcast_to(np.asarray(self.u_max, float), (m,))
        object.__setattr__(self, "_bounds", (np.tile(lo, H), np.tile(hi, H)))

    def control(self, x: np.ndarray, r: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """First move of the QP solution at state ``x``, reference ``r``, previous input."""
        m, H = self.B.shape[1], self.horizon
        rhs_move = np.zeros(H * m)
        rhs_move[:m] = np.sqrt(self.rho) * u_prev
        rhs = np.concatenate([np.tile(r, H) - self._phi @ x, rhs_move])
        sol = lsq_linear(self._lhs, rhs, bounds=self._bounds, method="bvls")
        if sol.status < 0:
            raise NumericalError(f"MPC QP failed: {sol.message}")
        return sol.x[:m]


def closed_loop(plant_A: np.ndarray, B: np.ndarray, controller: MPC, reference: np.ndarray,
                x0: np.ndarray | None = None) -> np.ndarray:
    """Noise-free closed loop ``x+ = A_plant x + B u``, ``u = MPC(x)``; returns states (T+1, n)."""
    T, n = reference.shape[0], plant_A.shape[0]
    x = np.zeros(n) if x0 is None else np.asarray(x0, float)
    u = np.zeros(B.shape[1])
    out = [x]
    for t in range(T):
        u = controller.control(x, reference[t], u)
        x = plant_A @ x + B @ u
        out.append(x)
    return np.array(out)


def application_cost(theta: Any, A_of: Callable[[np.ndarray], np.ndarray], theta0: Any, B: np.ndarray,
                     reference: np.ndarray, ideal: np.ndarray | None = None, **mpc: Any) -> float:
    """``V_app(theta)`` of seed eq. (10) for a reference trajectory (T, n).

    ``ideal`` (the loop with the MPC built on ``A(theta_0)``) may be passed to avoid recomputing it.
    """
    A0 = A_of(np.asarray(theta0, float))
    if ideal is None:
        ideal = closed_loop(A0, B, MPC(A0, B, **mpc), reference)
    y = closed_loop(A0, B, MPC(A_of(np.asarray(theta, float)), B, **mpc), reference)
    return float(np.sum((ideal - y) ** 2))


def application_hessian(V: Callable[[np.ndarray], float], theta0: Any, step: float) -> np.ndarray:
    """Central-difference Hessian ``V_app''(theta_0)`` (``V(theta_0) = 0``)."""
    th = np.asarray(theta0, float)
    n = th.size
    E = np.eye(n) * step
    H = np.zeros((n, n))
    for i in range(n):
        H[i, i] = (V(th + E[i]) + V(th - E[i]) - 2 * V(th)) / step**2
        for j in range(i):
            H[i, j] = H[j, i] = (V(th + E[i] + E[j]) - V(th + E[i] - E[j]) - V(th - E[i] + E[j])
                                 + V(th - E[i] - E[j])) / (4 * step**2)
    return H


def draw_scenarios(V: Callable[[np.ndarray], float], theta0: Any, covariance: Any, count: int,
                   rng: np.random.Generator | int) -> list[tuple[np.ndarray, float]]:
    """``count`` scenarios ``(delta_i, V(theta_0 + delta_i))``, ``delta_i ~ N(0, covariance)``.

    The scenario approach (seed 2.11.4, Calafiore & Campi 2006) replaces "for all theta" in
    constraint (18) by these samples; :func:`scenario_count` gives ``count``.
    """
    rng = np.random.default_rng(rng)
    th = np.asarray(theta0, float)
    L = np.linalg.cholesky(np.asarray(covariance, float))
    deltas = rng.standard_normal((count, th.size)) @ L.T
    return [(d, V(th + d)) for d in deltas]
