"""LQID: identification inputs from a relaxed LQ controller in closed loop (seed Sec. 2.8, [HPL4]).

Each sample: build the relaxed-LQ ellipsoid ``(U - U_lq)' H2 (U - U_lq) <= k`` around the LQ
trajectory of the current model, pick two plausible models from the parameter p.d.f., choose
the perturbation ``Delta`` that maximizes the squared difference of their predicted outputs
over the horizon (globally, :mod:`plantwise.design.qcqp`), apply the first input, update the
model by recursive least squares, move on.

Models are SISO ARX with delay 1 written in the measured-state form
``x_t = [y_t..y_{t-na+1}, u_{t-1}..u_{t-nb+1}]``, so state feedback needs no observer.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2

from plantwise.design.lq import RelaxedLQ
from plantwise.design.qcqp import maximize_norm_on_ellipsoid
from plantwise.design.recursive import PredictionMonitor, RecursiveARX, arx_regressor_from_state
from plantwise.errors import ModelError, PlantwiseError, StabilityError
from plantwise.validation import as_signal, check_order, check_rng

__all__ = [
    "arx_state_space",
    "arx_steady_state",
    "output_prediction",
    "regressor_prediction",
    "model_pair",
    "discrimination_objective",
    "information_objective",
    "lqid_input",
    "LQIDResult",
    "simulate_lqid",
    "OBJECTIVES",
]

OBJECTIVES = ("discrimination", "information", "lq", "dither")
"""The ``objective`` values accepted by :func:`simulate_lqid`."""


def arx_state_space(theta: np.ndarray, na: int, nb: int) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of the ARX model in measured-state form; the output is the first state.

    ``x_{t+1} = A x_t + B u_t`` with ``x_t = [y_t..y_{t-na+1}, u_{t-1}..u_{t-nb+1}]`` (deterministic
    part of ``y_{t+1} = -sum a_i y_{t+1-i} + sum b_j u_{t+1-j}``).
    """
    theta = np.asarray(theta, dtype=float).reshape(-1)
    if theta.shape != (na + nb,):
        raise ModelError(f"theta must have na + nb = {na + nb} entries; got {theta.shape}.")
    a, b = theta[:na], theta[na:]
    n = na + nb - 1
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    A[0, :na] = -a
    A[0, na:] = b[1:]
    B[0, 0] = b[0]
    for i in range(1, na):
        A[i, i - 1] = 1.0
    if nb >= 2:
        B[na, 0] = 1.0
        for j in range(1, nb - 1):
            A[na + j, na + j - 1] = 1.0
    return A, B


def arx_steady_state(theta: np.ndarray, na: int, nb: int, r: float) -> tuple[np.ndarray, float]:
    """State and input that hold the ARX model's output at ``r``: ``(x_ss, u_ss)``.

    Raises
    ------
    ModelError
        The model has (near) zero static gain, so no input holds a nonzero reference.
    """
    a, b = theta[:na], theta[na:]
    gain_den = float(np.sum(b))
    if abs(gain_den) < 1e-9 * max(1.0, float(np.sum(np.abs(b)))):
        raise ModelError("the model's static gain is zero; a constant reference cannot be tracked.")
    u_ss = r * (1 + float(np.sum(a))) / gain_den
    return np.concatenate([np.full(na, r), np.full(nb - 1, u_ss)]), u_ss


def _powers(A: np.ndarray, h: int) -> list[np.ndarray]:
    out = [np.eye(A.shape[0])]
    for _ in range(h):
        out.append(A @ out[-1])
    return out


def _state_prediction(A: np.ndarray, B: np.ndarray, h: int) -> tuple[np.ndarray, np.ndarray]:
    """``X = Phi x_t + Gamma U`` for ``x_t..x_{t+h}`` (SISO)."""
    n = A.shape[0]
    Ak = _powers(A, h)
    Phi = np.vstack(Ak)
    Gamma = np.zeros(((h + 1) * n, h))
    for i in range(1, h + 1):
        for j in range(i):
            Gamma[i * n:(i + 1) * n, j] = (Ak[i - 1 - j] @ B)[:, 0]
    return Phi, Gamma


def output_prediction(theta: np.ndarray, na: int, nb: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    """Predicted outputs ``[y_{t+1}..y_{t+h}] = O x_t + G U`` of an ARX model (noise-free)."""
    A, B = arx_state_space(theta, na, nb)
    Phi, Gamma = _state_prediction(A, B, h)
    n = A.shape[0]
    rows = np.arange(1, h + 1) * n
    return Phi[rows], Gamma[rows]


def regressor_prediction(theta: np.ndarray, na: int, nb: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    """Stacked regressors ``[phi_t; ..; phi_{t+h-1}] = F x_t + E U`` predicted by an ARX model.

    ``phi_s`` is the regressor of ``y_{s+1}``: ``[-y_s..-y_{s-na+1}, u_s..u_{s-nb+1}]``.
    """
    A, B = arx_state_space(theta, na, nb)
    Phi, Gamma = _state_prediction(A, B, h)
    n, d = A.shape[0], na + nb
    # phi_s = Sx x_s + Su u_s
    Sx = np.zeros((d, n))
    Sx[:na, :na] = -np.eye(na)
    Sx[na + 1:, na:] = np.eye(nb - 1)
    Su = np.zeros(d)
    Su[na] = 1.0
    F = np.zeros((h * d, n))
    E = np.zeros((h * d, h))
    for s in range(h):
        F[s * d:(s + 1) * d] = Sx @ Phi[s * n:(s + 1) * n]
        E[s * d:(s + 1) * d] = Sx @ Gamma[s * n:(s + 1) * n]
        E[s * d:(s + 1) * d, s] += Su
    return F, E


def model_pair(
    theta: np.ndarray, cov: np.ndarray, level: float = 0.95, weight: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Two models from the parameter p.d.f. ``N(theta, cov)`` along its most uncertain direction.

    Parameters
    ----------
    theta : ndarray, shape (d,)
        Parameter mean.
    cov : ndarray, shape (d, d)
        Parameter covariance.
    level : float
        Probability level in (0, 1): the pair lies on the boundary of the ``level`` confidence
        ellipsoid, ``theta +- c v`` with ``c^2 = chi2_d.ppf(level) * lambda_max``.
    weight : ndarray, shape (d, d), optional
        Control-oriented quality criterion ``W`` (PSD): the direction maximizes ``v'Wv`` on the
        confidence ellipsoid (leading eigenvector of ``cov^1/2 W cov^1/2``), e.g. ``W = J'J`` with
        ``J`` the sensitivity of the LQ gain to the parameters. ``None`` uses the direction of
        largest parameter variance (seed Sec. 2.8).

    Returns
    -------
    (theta_1, theta_2) : tuple of ndarray
    """
    if not (0 < level < 1):
        raise ModelError(f"level must be a probability in (0, 1); got {level!r}.")
    theta = np.asarray(theta, dtype=float).reshape(-1)
    cov = (np.asarray(cov, dtype=float) + np.asarray(cov, dtype=float).T) / 2
    c = np.sqrt(chi2.ppf(level, theta.size))
    if weight is None:
        lam, V = np.linalg.eigh(cov)
        step = c * np.sqrt(max(lam[-1], 0.0)) * V[:, -1]
    else:
        lam, V = np.linalg.eigh(cov)
        root = V @ np.diag(np.sqrt(np.clip(lam, 0, None))) @ V.T
        _, Vw = np.linalg.eigh(root @ np.asarray(weight, dtype=float) @ root)
        step = c * root @ Vw[:, -1]
    return theta + step, theta - step


def discrimination_objective(theta_1, theta_2, na: int, nb: int, x: np.ndarray, h: int):
    """``(M, m)`` with ``M U + m`` the difference of the two models' predicted outputs (seed Sec. 2.8)."""
    O1, G1 = output_prediction(theta_1, na, nb, h)
    O2, G2 = output_prediction(theta_2, na, nb, h)
    return G1 - G2, (O1 - O2) @ x


def information_objective(theta, P: np.ndarray, na: int, nb: int, x: np.ndarray, h: int):
    """``(M, m)`` with ``||M U + m||^2 = sum_s ||P phi_s||^2`` over the horizon.

    ``s2 phi'P^2 phi`` is the first-order decrease of the covariance trace ``tr(s2 P)`` by one
    measurement with regressor ``phi`` (A-optimal design, linearized along the horizon), so the
    LQID perturbation maximizes the predicted decrease of the covariance trace.
    """
    F, E = regressor_prediction(theta, na, nb, h)
    W = np.kron(np.eye(h), P)
    return W @ E, W @ F @ x


def lqid_input(lq: RelaxedLQ, x_dev: np.ndarray, h: int, k: float, M: np.ndarray, m_abs: np.ndarray,
               u_offset: float = 0.0):
    """LQID input sequence: the relaxed-LQ feasible ``U`` maximizing ``||M U + m||^2`` (global).

    ``x_dev`` is the state relative to the set point, the constraint acts on deviation inputs
    ``U - u_offset``, the objective on absolute inputs. Returns ``(U_abs, constraint)``; with
    ``k = 0`` this is exactly the LQ trajectory.
    """
    con = lq.constraint(x_dev, h, k)
    U_lq_abs = con.U_lq + u_offset
    if con.radius == 0.0:
        return U_lq_abs, con
    sol = maximize_norm_on_ellipsoid(M, M @ U_lq_abs + m_abs, con.H2, con.radius)
    return U_lq_abs + sol.delta, con


@dataclass
class LQIDResult:
    """Closed-loop record of :func:`simulate_lqid` (arrays indexed by sample t)."""

    y: np.ndarray
    u: np.ndarray
    r: np.ndarray
    k: np.ndarray
    theta: np.ndarray
    cov_trace: np.ndarray
    cost: float
    extra_input_energy: float
    max_constraint_violation: float
    alarms: list[int] = field(default_factory=list)
    final_cov: np.ndarray | None = None


def _schedule(value, n: int, name: str) -> np.ndarray:
    if callable(value):
        arr = np.array([float(value(t)) for t in range(n)])
    else:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy() if np.ndim(value) == 0 else as_signal(value, name, n)[:, 0]
    return arr


def simulate_lqid(
    theta_true: np.ndarray,
    na: int,
    nb: int,
    n_samples: int,
    *,
    objective: str = "discrimination",
    h: int = 5,
    k: float | np.ndarray | Callable[[int], float] = 0.0,
    q: float = 1.0,
    rho: float = 0.1,
    noise_std: float = 0.05,
    reference: float | np.ndarray = 0.0,
    estimator: RecursiveARX | None = None,
    models: tuple[np.ndarray, np.ndarray] | None = None,
    controller_theta: np.ndarray | None = None,
    level: float = 0.95,
    weight: Callable[[np.ndarray], np.ndarray] | None = None,
    dither_std: float = 0.0,
    monitor: PredictionMonitor | None = None,
    k_raise: float | None = None,
    theta_change: tuple[int, np.ndarray] | None = None,
    rng: np.random.Generator | int = 0,
) -> LQIDResult:
    """Run LQID (or plain LQ, or LQ plus white dither) in closed loop with an ARX plant.

    Parameters
    ----------
    theta_true : ndarray, shape (na + nb,)
        ARX parameters of the plant ``A(q) y = B(q) u + e`` (white ``e``).
    na, nb : int
        ARX orders of plant and model (delay 1).
    n_samples : int
        Length of the run.
    objective : {"discrimination", "information", "lq", "dither"}
        "discrimination": seed Sec. 2.8, the squared difference of two models' predicted outputs;
        "information": predicted decrease of the covariance trace (needs ``estimator``);
        "lq": plain LQ; "dither": LQ plus white noise of standard deviation ``dither_std``.
    h : int
        Horizon of the relaxed-LQ constraint.
    k : float, array or callable
        Extra-cost allowance per sample (constant, per-sample array, or function of t).
    q, rho : float
        LQ weights on the output error and on the input deviation (``Q = q e1 e1'``, ``R = rho``).
    noise_std : float
        Standard deviation of ``e``.
    reference : float or array
        Output reference (constant or per sample); the controller works in deviations from the
        model's steady state for it.
    estimator : RecursiveARX, optional
        Recursive model, updated every sample (modified in place). Without it the controller uses
        ``controller_theta`` and the pair ``models`` stays fixed.
    models : pair of ndarray, optional
        Fixed model pair for the discrimination objective (seed Figure 20).
    controller_theta : ndarray, optional
        Fixed controller model when there is no estimator (default ``theta_true``).
    level : float
        Probability level of the model pair, see :func:`model_pair`.
    weight : callable, optional
        ``theta -> W`` control-oriented weight for :func:`model_pair`.
    dither_std : float
        Dither standard deviation for ``objective="dither"``.
    monitor : PredictionMonitor, optional
        Model-quality monitor; on an alarm the allowance is raised to ``k_raise`` while the monitor
        holds, and the covariance is inflated 100 times (re-identification).
    k_raise : float, optional
        Allowance while the monitor holds (default: twice the largest scheduled ``k``).
    theta_change : (int, ndarray), optional
        The plant changes to these parameters at the given sample (to exercise the monitor).
    rng : Generator or int
        Randomness of noise and dither.

    Returns
    -------
    LQIDResult
        ``cost`` is the realized LQ cost ``sum q (y - r)^2 + rho (u - u_ss)^2`` of the true plant,
        ``max_constraint_violation`` the largest ``(U'H2U + f2'U + c2) / max(1, V_t + k)`` met.

    Raises
    ------
    ModelError
        Bad objective, orders, horizon, negative ``k``.
    """
    if objective not in OBJECTIVES:
        raise ModelError(f"objective must be one of {OBJECTIVES}; got {objective!r}.")
    na, nb, h = check_order(na, "na", 1), check_order(nb, "nb", 1), check_order(h, "h", 1)
    n_samples = check_order(n_samples, "n_samples", 1)
    rng = check_rng(rng)
    theta_true = np.asarray(theta_true, dtype=float).reshape(-1)
    ks = _schedule(k, n_samples, "k")
    if np.any(~np.isfinite(ks)) or np.any(ks < 0):
        raise ModelError("the extra-cost allowance k must be finite and >= 0 at every sample.")
    refs = _schedule(reference, n_samples, "reference")
    if objective == "information" and estimator is None:
        raise ModelError("the information objective needs an estimator (its covariance).")
    if objective == "discrimination" and estimator is None and models is None:
        raise ModelError("the discrimination objective needs a fixed model pair or an estimator.")
    if dither_std < 0:
        raise ModelError(f"dither_std must be >= 0; got {dither_std!r}.")
    k_raise = 2 * float(np.max(ks)) if k_raise is None else float(k_raise)
    n = na + nb - 1
    Q = np.zeros((n, n))
    Q[0, 0] = q
    R = np.array([[rho]])
    x = np.zeros(n)
    y_hist = np.zeros(n_samples + 1)
    u_hist = np.zeros(n_samples)
    theta_hist = np.zeros((n_samples + 1, na + nb))
    tr_hist = np.zeros(n_samples + 1)
    k_used = np.zeros(n_samples)
    noise = noise_std * rng.standard_normal(n_samples)
    dither = dither_std * rng.standard_normal(n_samples) if objective == "dither" else np.zeros(n_samples)
    plant = theta_true.copy()
    lq = None
    lq_theta = None
    violation = 0.0
    cost = 0.0
    extra = 0.0
    alarms: list[int] = []
    ctrl_fixed = theta_true if controller_theta is None else np.asarray(controller_theta, dtype=float)
    if estimator is not None:
        theta_hist[0], tr_hist[0] = estimator.theta, np.trace(estimator.covariance)
    for t in range(n_samples):
        if theta_change is not None and t == theta_change[0]:
            plant = np.asarray(theta_change[1], dtype=float)
        theta_c = estimator.theta if estimator is not None else ctrl_fixed
        try:
            x_ss, u_ss = arx_steady_state(theta_c, na, nb, refs[t])
            A, B = arx_state_space(theta_c, na, nb)
            lq = RelaxedLQ(A, B, Q, R)
            lq_theta = theta_c.copy()
        except PlantwiseError:
            if lq is None:
                raise
            x_ss, u_ss = arx_steady_state(lq_theta, na, nb, refs[t])
        kt = k_raise if (monitor is not None and monitor.active) else ks[t]
        if objective in ("lq", "dither"):
            kt = 0.0
        k_used[t] = kt
        x_dev = x - x_ss
        if kt > 0:
            if objective == "discrimination":
                pair = models if models is not None else model_pair(
                    estimator.theta, estimator.covariance, level, None if weight is None else weight(estimator.theta))
                M, m = discrimination_objective(pair[0], pair[1], na, nb, x, h)
            else:
                M, m = information_objective(estimator.theta, estimator.P, na, nb, x, h)
            U, con = lqid_input(lq, x_dev, h, kt, M, m, u_ss)
            scale = max(1.0, lq.bellman(x_dev) + kt)
            violation = max(violation, con.value(U - u_ss) / scale)
            u = float(U[0])
        else:
            u = float(lq.lq_input(x_dev)[0] + u_ss)
        u += dither[t]
        extra += float(lq.Rb[0, 0]) * (u - u_ss - float(lq.lq_input(x_dev)[0])) ** 2
        phi = arx_regressor_from_state(x, u, na, nb)
        y_new = float(phi @ plant) + noise[t]
        try:
            _, u_true = arx_steady_state(plant, na, nb, refs[t])
        except PlantwiseError:
            u_true = u_ss
        cost += q * (x[0] - refs[t]) ** 2 + rho * (u - u_true) ** 2
        if estimator is not None:
            z = estimator.update(phi, y_new)
            if monitor is not None and monitor.update(z):
                alarms.append(t)
                estimator.inflate(100.0)
            theta_hist[t + 1], tr_hist[t + 1] = estimator.theta, np.trace(estimator.covariance)
        u_hist[t] = u
        x = np.concatenate([[y_new], x[:na - 1], [u], x[na:na + nb - 2]])[:n]
        y_hist[t + 1] = y_new
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > 1e8:
            raise StabilityError(f"the closed loop diverged at sample {t}; lower k or check the model p.d.f.")
    return LQIDResult(
        y=y_hist, u=u_hist, r=refs, k=k_used, theta=theta_hist, cov_trace=tr_hist, cost=cost,
        extra_input_energy=extra, max_constraint_violation=violation, alarms=alarms,
        final_cov=None if estimator is None else estimator.covariance,
    )
