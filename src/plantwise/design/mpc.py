"""MPC-oriented input design: closed-loop MPC, application cost and scenarios (seed 2.11).

* :class:`MPC` -- a state-feedback tracking MPC on a :class:`~plantwise.models.StateSpace`
  model, solving one box-constrained QP per step (bounded least squares, exact active set);
* :func:`application_cost` -- ``V_app(theta) = sum_t ||y_ideal(t) - y_theta(t)||^2``
  (seed eq. (10)): the closed loop with the true plant, controlled by an MPC built on the
  model ``G(theta)``, against the loop whose MPC knows the plant;
* :func:`draw_scenarios` -- scenarios ``(delta_i, V_app(theta_0 + delta_i))`` for the scenario
  approach of seed 2.11.4, to be used as the constraints (18) of :func:`design_input`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import scipy.sparse as sp
from scipy.optimize import lsq_linear

from plantwise.errors import ModelError, NumericalError
from plantwise.models import StateSpace

__all__ = ["MPC", "application_cost", "closed_loop", "draw_scenarios", "application_hessian"]


def _state_matrices(model: StateSpace, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Dense ``(A, B)`` of a discrete-time state-space model."""
    if not isinstance(model, StateSpace) or not model.is_discrete:
        raise ModelError(f"{name} must be a discrete-time StateSpace model; discretize it first.")
    A, B = model.A, model.B
    return (A.toarray() if sp.issparse(A) else A), (B.toarray() if sp.issparse(B) else B)


@dataclass(frozen=True)
class MPC:
    """Tracking MPC ``min sum_k ||x_k - r||^2 + rho ||u_k - u_{k-1}||^2``, ``u_min <= u <= u_max``.

    Parameters
    ----------
    model : StateSpace
        Discrete-time prediction model ``x+ = A x + B u`` (full state measured, seed eq. (16)
        without noise; ``C`` and ``D`` are not used).
    horizon : int
        Prediction and control horizon ``H_p``.
    rho : float
        Weight on input moves.
    u_min, u_max : float or ndarray (m,)
        Input constraints.

    Raises
    ------
    ModelError
        A continuous-time model, ``horizon < 1`` or ``rho < 0``.
    """

    model: StateSpace
    horizon: int = 5
    rho: float = 0.1
    u_min: Any = -np.inf
    u_max: Any = np.inf

    def __post_init__(self) -> None:
        if self.horizon < 1 or self.rho < 0:
            raise ModelError("MPC needs horizon >= 1 and rho >= 0.")
        A, B = _state_matrices(self.model, "the MPC model")
        n, m, H = A.shape[0], B.shape[1], self.horizon
        powers = [np.eye(n)]
        for _ in range(H):
            powers.append(A @ powers[-1])
        Gamma = np.zeros((H * n, H * m))
        for k in range(H):
            for j in range(k + 1):
                Gamma[k * n:(k + 1) * n, j * m:(j + 1) * m] = powers[k - j] @ B
        D = np.eye(H * m) - np.eye(H * m, k=-m)
        object.__setattr__(self, "_phi", np.vstack(powers[1:]))
        object.__setattr__(self, "_lhs", np.vstack([Gamma, np.sqrt(self.rho) * D]))
        lo = np.broadcast_to(np.asarray(self.u_min, float), (m,))
        hi = np.broadcast_to(np.asarray(self.u_max, float), (m,))
        object.__setattr__(self, "_bounds", (np.tile(lo, H), np.tile(hi, H)))

    def control(self, x: np.ndarray, r: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """First move of the QP solution.

        Parameters
        ----------
        x : ndarray, shape (n,)
            Measured state.
        r : ndarray, shape (n,)
            State reference.
        u_prev : ndarray, shape (m,)
            Previous input.

        Returns
        -------
        ndarray, shape (m,)

        Raises
        ------
        NumericalError
            The QP solver failed.
        """
        m, H = self.model.n_inputs, self.horizon
        rhs_move = np.zeros(H * m)
        rhs_move[:m] = np.sqrt(self.rho) * u_prev
        rhs = np.concatenate([np.tile(r, H) - self._phi @ x, rhs_move])
        sol = lsq_linear(self._lhs, rhs, bounds=self._bounds, method="bvls")
        if sol.status < 0:
            raise NumericalError(f"MPC QP failed: {sol.message}")
        return sol.x[:m]


def closed_loop(plant: StateSpace, controller: MPC, reference: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
    """Noise-free closed loop ``x+ = A x + B u`` of the plant with ``u = MPC(x)``.

    Parameters
    ----------
    plant : StateSpace
        The true plant (discrete time, full state measured).
    controller : MPC
        The controller, possibly built on another model.
    reference : ndarray, shape (T, n)
        State reference per step.
    x0 : ndarray, shape (n,), optional
        Initial state (zero by default).

    Returns
    -------
    ndarray, shape (T + 1, n)
        The states.
    """
    A, B = _state_matrices(plant, "plant")
    T, n = reference.shape[0], A.shape[0]
    x = np.zeros(n) if x0 is None else np.asarray(x0, float)
    u = np.zeros(B.shape[1])
    out = [x]
    for t in range(T):
        u = controller.control(x, reference[t], u)
        x = A @ x + B @ u
        out.append(x)
    return np.array(out)


def application_cost(model: StateSpace, plant: StateSpace, reference: np.ndarray, ideal: np.ndarray | None = None,
                     **mpc: Any) -> float:
    """``V_app`` of seed eq. (10): the plant controlled by an MPC built on ``model``, against the ideal loop.

    Parameters
    ----------
    model : StateSpace
        The model the MPC is built on, e.g. ``G(theta_0 + delta)``.
    plant : StateSpace
        The true plant ``G(theta_0)``.
    reference : ndarray, shape (T, n)
        State reference of the run.
    ideal : ndarray, shape (T + 1, n), optional
        States of the loop whose MPC is built on the plant; pass it to avoid recomputing it.
    **mpc
        ``horizon``, ``rho``, ``u_min``, ``u_max`` of :class:`MPC`.

    Returns
    -------
    float
        ``sum_t ||x_ideal(t) - x(t)||^2``; 0 when ``model`` equals the plant.
    """
    if ideal is None:
        ideal = closed_loop(plant, MPC(plant, **mpc), reference)
    y = closed_loop(plant, MPC(model, **mpc), reference)
    return float(np.sum((ideal - y) ** 2))


def application_hessian(V: Callable[[np.ndarray], float], theta0: Any, step: float) -> np.ndarray:
    """Central-difference Hessian ``V_app''(theta_0)`` (``V(theta_0) = 0``).

    ``Q = V_app''/2`` is the ellipsoidal application set of seed 2.11.2.

    Parameters
    ----------
    V : callable theta -> float
        The application cost, e.g. ``lambda th: application_cost(G(th), plant, reference)``.
    theta0 : array_like, shape (n,)
        Where to differentiate.
    step : float
        Difference step.

    Returns
    -------
    ndarray, shape (n, n)
    """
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

    Parameters
    ----------
    V : callable theta -> float
        The application cost.
    theta0 : array_like, shape (n,)
        Nominal parameters.
    covariance : array_like, shape (n, n)
        Covariance of the perturbations (positive definite).
    count : int
        Number of scenarios.
    rng : Generator or int
        Randomness.

    Returns
    -------
    list of (ndarray, float)
    """
    rng = np.random.default_rng(rng)
    th = np.asarray(theta0, float)
    L = np.linalg.cholesky(np.asarray(covariance, float))
    deltas = rng.standard_normal((count, th.size)) @ L.T
    return [(d, V(th + d)) for d in deltas]
