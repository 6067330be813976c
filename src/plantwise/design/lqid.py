"""LQID: identification inputs from a relaxed LQ controller in closed loop (seed Sec. 2.8, [HPL4]).

Each sample: build the relaxed-LQ ellipsoid ``(U - U_lq)' H2 (U - U_lq) <= k`` around the LQ
trajectory of the current model, pick two plausible models from the parameter p.d.f., choose
the perturbation ``Delta`` that maximizes the squared difference of their predicted outputs
over the horizon (globally, :mod:`plantwise.design.qcqp`), apply the first input, update the
model by recursive least squares, move on.

Models are SISO :class:`~plantwise.models.ARX` models with delay 1, controlled in their
non-minimal state-space form (:meth:`~plantwise.models.ARX.to_nonminimal_statespace`,
``x_t = [y_t..y_{t-na+1}, u_{t-1}..u_{t-nb+1}]``), so state feedback needs no observer.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2

from plantwise.design.lq import RelaxedLQ, RelaxedLQConstraint
from plantwise.design.qcqp import maximize_norm_on_ellipsoid
from plantwise.design.recursive import PredictionMonitor, RecursiveARX
from plantwise.errors import ModelError, PlantwiseError, StabilityError
from plantwise.models import ARX
from plantwise.validation import as_signal, check_order, check_rng

__all__ = [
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


def _check_model(model: ARX, name: str, orders: tuple[int, int] | None = None) -> tuple[int, int]:
    """``(na, nb)`` of an LQID model: SISO ARX, delay 1, ``na >= 1``, ``nb >= 1``, orders as given."""
    if not isinstance(model, ARX) or model.n_inputs != 1 or model.nk != (1,) or model.na < 1 or model.nb[0] < 1:
        raise ModelError(
            f"{name} must be a single-input ARX model with delay nk = 1, na >= 1 and nb >= 1, e.g. "
            f"ARX(a=[1, a1, a2], b=[[b1, b2]], nk=1); got {model!r}."
        )
    if orders is not None and (model.na, model.nb[0]) != orders:
        raise ModelError(f"{name} has orders (na, nb) = {(model.na, model.nb[0])}; the plant has {orders}.")
    return model.na, model.nb[0]


def arx_steady_state(model: ARX, r: float) -> tuple[np.ndarray, float]:
    """Non-minimal state and input that hold the ARX model's output at ``r``.

    Parameters
    ----------
    model : ARX
        SISO ARX model with delay 1.
    r : float
        Output reference.

    Returns
    -------
    x_ss : ndarray, shape (na + nb - 1,)
        Steady state of :meth:`~plantwise.models.ARX.to_nonminimal_statespace`.
    u_ss : float
        Steady input ``r A(1) / B(1)``.

    Raises
    ------
    ModelError
        Not a SISO ARX model with delay 1, or (near) zero static gain, so no input holds a
        nonzero reference.
    """
    na, nb = _check_model(model, "model")
    u_ss = r * _inverse_static_gain(model)
    return np.concatenate([np.full(na, r), np.full(nb - 1, u_ss)]), u_ss


def _inverse_static_gain(model: ARX) -> float:
    """``A(1) / B(1)`` of a SISO ARX model; ModelError for a (near) zero static gain."""
    b = model.b[0]
    gain_den = float(np.sum(b))
    if abs(gain_den) < 1e-9 * max(1.0, float(np.sum(np.abs(b)))):
        raise ModelError("the model's static gain is zero; a constant reference cannot be tracked.")
    return float(np.sum(model.a)) / gain_den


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


def _regressor_map(na: int, nb: int) -> tuple[np.ndarray, np.ndarray]:
    """``(Sx, Su)`` with ``phi_t = Sx x_t + Su u_t`` the ARX regressor of ``y_{t+1}``.

    ``x_t`` is the non-minimal state, ``phi_t = [-y_t..-y_{t-na+1}, u_t..u_{t-nb+1}]``.
    """
    n, d = na + nb - 1, na + nb
    Sx = np.zeros((d, n))
    Sx[:na, :na] = -np.eye(na)
    Sx[na + 1:, na:] = np.eye(nb - 1)
    Su = np.zeros(d)
    Su[na] = 1.0
    return Sx, Su


def output_prediction(model: ARX, h: int) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free predicted outputs ``[y_{t+1}..y_{t+h}] = O x_t + G U`` of an ARX model.

    Parameters
    ----------
    model : ARX
        SISO ARX model with delay 1.
    h : int
        Horizon.

    Returns
    -------
    O : ndarray, shape (h, na + nb - 1)
        Free response from the non-minimal state ``x_t``.
    G : ndarray, shape (h, h)
        Response to ``U = [u_t..u_{t+h-1}]``.
    """
    _check_model(model, "model")
    ss = model.to_nonminimal_statespace()
    Phi, Gamma = _state_prediction(ss.A, ss.B, h)
    rows = np.arange(1, h + 1) * ss.n_states
    return Phi[rows], Gamma[rows]


def regressor_prediction(model: ARX, h: int) -> tuple[np.ndarray, np.ndarray]:
    """Stacked regressors ``[phi_t; ..; phi_{t+h-1}] = F x_t + E U`` predicted by an ARX model.

    ``phi_s`` is the regressor of ``y_{s+1}``: ``[-y_s..-y_{s-na+1}, u_s..u_{s-nb+1}]``.

    Parameters
    ----------
    model : ARX
        SISO ARX model with delay 1.
    h : int
        Horizon.

    Returns
    -------
    F : ndarray, shape (h (na + nb), na + nb - 1)
    E : ndarray, shape (h (na + nb), h)
    """
    na, nb = _check_model(model, "model")
    ss = model.to_nonminimal_statespace()
    Phi, Gamma = _state_prediction(ss.A, ss.B, h)
    n, d = ss.n_states, na + nb
    Sx, Su = _regressor_map(na, nb)
    F = np.zeros((h * d, n))
    E = np.zeros((h * d, h))
    for s in range(h):
        F[s * d:(s + 1) * d] = Sx @ Phi[s * n:(s + 1) * n]
        E[s * d:(s + 1) * d] = Sx @ Gamma[s * n:(s + 1) * n]
        E[s * d:(s + 1) * d, s] += Su
    return F, E


def model_pair(model: ARX, level: float = 0.95, weight: np.ndarray | None = None) -> tuple[ARX, ARX]:
    """Two models from the parameter p.d.f. ``N(theta, cov)`` along its most uncertain direction.

    Parameters
    ----------
    model : ARX
        Model with covariance: its parameters are the mean, ``model.covariance`` the covariance.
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
    (model_1, model_2) : tuple of ARX
        ``theta + c v`` and ``theta - c v``, without covariance.

    Raises
    ------
    ModelError
        ``level`` outside (0, 1) or a model without covariance.
    """
    if not (0 < level < 1):
        raise ModelError(f"level must be a probability in (0, 1); got {level!r}.")
    theta = model.parameters
    cov = (model.covariance + model.covariance.T) / 2
    c = np.sqrt(chi2.ppf(level, theta.size))
    if weight is None:
        lam, V = np.linalg.eigh(cov)
        step = c * np.sqrt(max(lam[-1], 0.0)) * V[:, -1]
    else:
        lam, V = np.linalg.eigh(cov)
        root = V @ np.diag(np.sqrt(np.clip(lam, 0, None))) @ V.T
        _, Vw = np.linalg.eigh(root @ np.asarray(weight, dtype=float) @ root)
        step = c * root @ Vw[:, -1]
    return model.with_parameters(theta + step), model.with_parameters(theta - step)


def discrimination_objective(model_1: ARX, model_2: ARX, x: np.ndarray, h: int) -> tuple[np.ndarray, np.ndarray]:
    """``(M, m)`` with ``M U + m`` the difference of two models' predicted outputs (seed Sec. 2.8).

    Parameters
    ----------
    model_1, model_2 : ARX
        The model pair, of equal orders.
    x : ndarray, shape (na + nb - 1,)
        Current non-minimal state.
    h : int
        Horizon.

    Returns
    -------
    M : ndarray, shape (h, h)
    m : ndarray, shape (h,)
    """
    O1, G1 = output_prediction(model_1, h)
    O2, G2 = output_prediction(model_2, h)
    return G1 - G2, (O1 - O2) @ x


def information_objective(model: ARX, x: np.ndarray, h: int) -> tuple[np.ndarray, np.ndarray]:
    """``(M, m)`` with ``||M U + m||^2 = sum_s ||P phi_s||^2`` over the horizon.

    ``s2 phi'P^2 phi`` is the first-order decrease of the covariance trace ``tr(s2 P)`` by one
    measurement with regressor ``phi`` (A-optimal design, linearized along the horizon), so the
    LQID perturbation maximizes the predicted decrease of the covariance trace.

    Parameters
    ----------
    model : ARX
        Current model with its normalized covariance ``P``.
    x : ndarray, shape (na + nb - 1,)
        Current non-minimal state.
    h : int
        Horizon.

    Returns
    -------
    M : ndarray, shape (h (na + nb), h)
    m : ndarray, shape (h (na + nb),)
    """
    F, E = regressor_prediction(model, h)
    W = np.kron(np.eye(h), model.normalized_covariance)
    return W @ E, W @ F @ x


def lqid_input(lq: RelaxedLQ, x_dev: np.ndarray, h: int, k: float, M: np.ndarray, m_abs: np.ndarray,
               u_offset: float = 0.0) -> tuple[np.ndarray, RelaxedLQConstraint]:
    """LQID input sequence: the relaxed-LQ feasible ``U`` maximizing ``||M U + m||^2`` (global).

    Parameters
    ----------
    lq : RelaxedLQ
        Controller of the current model.
    x_dev : ndarray
        State relative to the set point; the constraint acts on deviation inputs ``U - u_offset``.
    h : int
        Horizon.
    k : float
        Extra-cost allowance, >= 0.
    M, m_abs : ndarray
        Objective ``||M U + m_abs||^2`` on absolute inputs ``U``.
    u_offset : float
        Steady input of the set point.

    Returns
    -------
    U_abs : ndarray, shape (h,)
        The absolute input sequence; with ``k = 0`` exactly the LQ trajectory.
    constraint : RelaxedLQConstraint
    """
    con = lq.constraint(x_dev, h, k)
    U_lq_abs = con.U_lq + u_offset
    if con.radius == 0.0:
        return U_lq_abs, con
    sol = maximize_norm_on_ellipsoid(M, M @ U_lq_abs + m_abs, con.H2, con.radius)
    return U_lq_abs + sol.delta, con


@dataclass
class LQIDResult:
    """Closed-loop record of :func:`simulate_lqid` (arrays indexed by sample t).

    Attributes
    ----------
    y : ndarray, shape (N + 1,)
        Outputs ``y_0..y_N``.
    u : ndarray, shape (N,)
        Applied inputs.
    r : ndarray, shape (N,)
        References.
    k : ndarray, shape (N,)
        Extra-cost allowance used at each sample.
    theta : ndarray, shape (N + 1, na + nb)
        Estimated parameters before the first and after every sample (zeros without estimator).
    cov_trace : ndarray, shape (N + 1,)
        Trace of the parameter covariance along the run.
    cost : float
        Realized LQ cost of the true plant.
    extra_input_energy : float
        ``sum (R + B'PB) (u - u_LQ)^2`` of the controller's model.
    max_constraint_violation : float
        Largest relative violation of the relaxed-LQ constraint.
    alarms : list of int
        Samples at which the monitor fired.
    estimate : ARX or None
        The final recursive estimate with its covariance.
    """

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
    estimate: ARX | None = None


def _plant_ratio(plant: ARX) -> float | None:
    """Steady input per unit reference of the true plant (None: zero gain, cost uses the model's)."""
    try:
        return _inverse_static_gain(plant)
    except ModelError:
        return None


def _schedule(value, n: int, name: str) -> np.ndarray:
    if callable(value):
        arr = np.array([float(value(t)) for t in range(n)])
    else:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy() if np.ndim(value) == 0 else as_signal(value, name, n)[:, 0]
    return arr


def simulate_lqid(
    plant: ARX,
    n_samples: int,
    *,
    objective: str = "discrimination",
    h: int = 5,
    k: float | np.ndarray | Callable[[int], float] = 0.0,
    q: float = 1.0,
    rho: float = 0.1,
    reference: float | np.ndarray = 0.0,
    estimator: RecursiveARX | None = None,
    models: tuple[ARX, ARX] | None = None,
    controller: ARX | None = None,
    level: float = 0.95,
    weight: Callable[[ARX], np.ndarray] | None = None,
    dither_std: float = 0.0,
    monitor: PredictionMonitor | None = None,
    k_raise: float | None = None,
    plant_change: tuple[int, ARX] | None = None,
    rng: np.random.Generator | int = 0,
) -> LQIDResult:
    """Run LQID (or plain LQ, or LQ plus white dither) in closed loop with an ARX plant.

    Parameters
    ----------
    plant : ARX
        The plant ``A(q) y = B(q) u + e``: SISO, delay 1, white ``e`` of variance
        ``plant.noise_variance``. Estimator, controller and model pair have its orders.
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
    reference : float or array
        Output reference (constant or per sample); the controller works in deviations from the
        model's steady state for it.
    estimator : RecursiveARX, optional
        Recursive model, updated every sample (modified in place). Without it the controller uses
        ``controller`` and the pair ``models`` stays fixed.
    models : pair of ARX, optional
        Fixed model pair for the discrimination objective (seed Figure 20).
    controller : ARX, optional
        Fixed controller model when there is no estimator (default ``plant``).
    level : float
        Probability level of the model pair, see :func:`model_pair`.
    weight : callable, optional
        ``model -> W`` control-oriented weight for :func:`model_pair`.
    dither_std : float
        Dither standard deviation for ``objective="dither"``.
    monitor : PredictionMonitor, optional
        Model-quality monitor; on an alarm the allowance is raised to ``k_raise`` while the monitor
        holds, and the covariance is inflated 100 times (re-identification).
    k_raise : float, optional
        Allowance while the monitor holds (default: twice the largest scheduled ``k``).
    plant_change : (int, ARX), optional
        The plant changes to this model at the given sample (to exercise the monitor); the
        noise keeps the variance of ``plant``.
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
        Bad objective, a model that is not a SISO ARX with delay 1 or whose orders differ from
        the plant's, a bad horizon, negative ``k``.
    StabilityError
        The closed loop diverges.
    """
    if objective not in OBJECTIVES:
        raise ModelError(f"objective must be one of {OBJECTIVES}; got {objective!r}.")
    na, nb = _check_model(plant, "plant")
    h = check_order(h, "h", 1)
    n_samples = check_order(n_samples, "n_samples", 1)
    rng = check_rng(rng)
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
    controller = plant if controller is None else controller
    _check_model(controller, "controller", (na, nb))
    for i, m in enumerate(models or ()):
        _check_model(m, f"models[{i}]", (na, nb))
    if estimator is not None:
        _check_model(estimator.model, "the estimator's model", (na, nb))
    if plant_change is not None:
        _check_model(plant_change[1], "plant_change", (na, nb))
    k_raise = 2 * float(np.max(ks)) if k_raise is None else float(k_raise)
    n = na + nb - 1
    Q = np.zeros((n, n))
    Q[0, 0] = q
    R = np.array([[rho]])
    Sx, Su = _regressor_map(na, nb)
    x = np.zeros(n)
    y_hist = np.zeros(n_samples + 1)
    u_hist = np.zeros(n_samples)
    theta_hist = np.zeros((n_samples + 1, na + nb))
    tr_hist = np.zeros(n_samples + 1)
    k_used = np.zeros(n_samples)
    noise = np.sqrt(plant.noise_variance) * rng.standard_normal(n_samples)
    dither = dither_std * rng.standard_normal(n_samples) if objective == "dither" else np.zeros(n_samples)
    true_theta = plant.parameters
    plant_ratio = _plant_ratio(plant)
    lq = None
    lq_model = None
    violation = 0.0
    cost = 0.0
    extra = 0.0
    alarms: list[int] = []
    if estimator is not None:
        theta_hist[0], tr_hist[0] = estimator.parameters, np.trace(estimator.covariance)
    for t in range(n_samples):
        if plant_change is not None and t == plant_change[0]:
            plant = plant_change[1]
            true_theta = plant.parameters
            plant_ratio = _plant_ratio(plant)
        current = estimator.model if estimator is not None else controller
        try:
            x_ss, u_ss = arx_steady_state(current, refs[t])
            lq = RelaxedLQ(current.to_nonminimal_statespace(), Q, R)
            lq_model = current
        except PlantwiseError:
            if lq is None:
                raise
            x_ss, u_ss = arx_steady_state(lq_model, refs[t])
        kt = k_raise if (monitor is not None and monitor.active) else ks[t]
        if objective in ("lq", "dither"):
            kt = 0.0
        k_used[t] = kt
        x_dev = x - x_ss
        if kt > 0:
            if objective == "discrimination":
                pair = models if models is not None else model_pair(
                    current, level, None if weight is None else weight(current))
                M, m = discrimination_objective(pair[0], pair[1], x, h)
            else:
                M, m = information_objective(current, x, h)
            U, con = lqid_input(lq, x_dev, h, kt, M, m, u_ss)
            scale = max(1.0, lq.bellman(x_dev) + kt)
            violation = max(violation, con.value(U - u_ss) / scale)
            u = float(U[0])
        else:
            u = float(lq.lq_input(x_dev)[0] + u_ss)
        u += dither[t]
        extra += float(lq.Rb[0, 0]) * (u - u_ss - float(lq.lq_input(x_dev)[0])) ** 2
        phi = Sx @ x + Su * u
        y_new = float(phi @ true_theta) + noise[t]
        u_true = u_ss if plant_ratio is None else refs[t] * plant_ratio
        cost += q * (x[0] - refs[t]) ** 2 + rho * (u - u_true) ** 2
        if estimator is not None:
            z = estimator.update(phi, y_new)
            if monitor is not None and monitor.update(z):
                alarms.append(t)
                estimator.inflate(100.0)
            theta_hist[t + 1], tr_hist[t + 1] = estimator.parameters, np.trace(estimator.covariance)
        u_hist[t] = u
        x = np.concatenate([[y_new], x[:na - 1], [u], x[na:na + nb - 2]])[:n]
        y_hist[t + 1] = y_new
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > 1e8:
            raise StabilityError(f"the closed loop diverged at sample {t}; lower k or check the model p.d.f.")
    return LQIDResult(
        y=y_hist, u=u_hist, r=refs, k=k_used, theta=theta_hist, cov_trace=tr_hist, cost=cost,
        extra_input_energy=extra, max_constraint_violation=violation, alarms=alarms,
        estimate=None if estimator is None else estimator.model,
    )
