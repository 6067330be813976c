"""Least-costly, application-oriented input design as an SDP (seed 2.10, 2.11.2-2.11.5; [19]).

Find the input spectrum of least power such that the identified model lies in the set of
acceptable models with probability ``p``. With the application set approximated by the
ellipsoid ``(theta - theta_0)^T Q (theta - theta_0) <= 1/gamma`` (``Q = V_app''/2``) and the
confidence ellipsoid ``(theta - theta_0)^T N I_F (theta - theta_0) <= kappa``
(``kappa = chi2_n(p)``), containment is the linear matrix inequality::

    min tr R_0   s.t.   (N / kappa) I_F(R) >= gamma Q,   Phi_u >= 0        (seed 2.10, (17)-(19))

with ``I_F`` affine in the spectrum parameters. Seed 2.10 writes it with ``kappa = 1``
(``probability=None``). Scenario constraints (seed eq. (18), 2.11.4)
``(N / kappa) delta_i^T I_F(R) delta_i >= gamma V_app(theta_0 + delta_i)`` are linear in the
spectrum and can be added or used instead of ``Q``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from scipy import stats

from plantwise._optional import import_optional
from plantwise.design.information import InformationModel, arx_information, oe_information
from plantwise.design.spectrum import FIRSpectrum, Spectrum, WhiteSpectrum
from plantwise.errors import ModelError, NumericalError, StructureError
from plantwise.models import ARX, OE

__all__ = ["InputDesign", "design_input", "scenario_count"]

_STATUS = {
    "optimal": "optimal",
    "optimal_inaccurate": "optimal_inaccurate",
    "infeasible": "infeasible",
    "infeasible_inaccurate": "infeasible",
    "unbounded": "unbounded",
    "unbounded_inaccurate": "unbounded",
}


@dataclass(frozen=True)
class InputDesign:
    """Result of :func:`design_input`.

    Attributes
    ----------
    status : str
        ``"optimal"``, ``"optimal_inaccurate"``, ``"infeasible"``, ``"unbounded"`` or the
        solver's own word; the other fields are None unless the status starts with "optimal".
    spectrum : Spectrum or None
    power : float or None
        ``tr R_0``.
    information : ndarray or None
        Per-sample information ``I_F`` at the designed spectrum.
    covariance : ndarray or None
        Predicted covariance ``(N I_F)^-1`` of the estimate (pseudo-inverse if singular).
    kappa : float
        Confidence-ellipsoid size used.
    solver : str
        The cvxpy solver used.
    details : dict
        Solver figures, e.g. ``least_power`` before the whitest tie-break.
    """

    status: str
    spectrum: Spectrum | None
    power: float | None
    information: np.ndarray | None
    covariance: np.ndarray | None
    kappa: float
    solver: str
    details: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when the status starts with "optimal"."""
        return self.status.startswith("optimal")

    def raise_for_status(self) -> InputDesign:
        """Return self if solved, else raise NumericalError naming the status.

        Returns
        -------
        InputDesign

        Raises
        ------
        NumericalError
            The design was not solved.
        """
        if not self.ok:
            raise NumericalError(f"Input design not solved: status {self.status!r} ({self.solver}). "
                                 "Relax gamma or max_power, or add samples N.")
        return self


def scenario_count(n_decision: int, epsilon: float, beta: float) -> int:
    """Scenarios for violation probability ``epsilon`` with confidence ``1 - beta``.

    Calafiore & Campi (2006) bound used in seed 2.11.4:
    ``N_s >= (2/eps) ln(1/beta) + 2 d + (2 d / eps) ln(2/eps)``.

    Parameters
    ----------
    n_decision : int
        Number of decision variables ``d`` (e.g. ``spectrum.n_decision_variables()``).
    epsilon : float
        Violation probability in (0, 1).
    beta : float
        Confidence parameter in (0, 1).

    Returns
    -------
    int

    Raises
    ------
    ModelError
        ``n_decision < 1`` or ``epsilon``, ``beta`` outside (0, 1).
    """
    if n_decision < 1 or not 0 < epsilon < 1 or not 0 < beta < 1:
        raise ModelError("scenario_count needs n_decision >= 1 and epsilon, beta in (0, 1).")
    d = n_decision
    return int(np.ceil(2 / epsilon * np.log(1 / beta) + 2 * d + 2 * d / epsilon * np.log(2 / epsilon)))


def design_input(
    model: InformationModel | ARX | OE,
    spectrum: WhiteSpectrum | FIRSpectrum,
    n_samples: int,
    gamma: float,
    weight: Any = None,
    probability: float | None = None,
    scenarios: Sequence[tuple[Any, float]] | None = None,
    max_power: float | None = None,
    whitest: bool = True,
    solver: str | None = None,
) -> InputDesign:
    """Least input power such that the model is accurate enough (seed 2.10, (17)-(19); [19]).

    Parameters
    ----------
    model : InformationModel, ARX, FIR or OE
        Gradient description at ``theta_0`` (e.g. :func:`cascade_fir_information`), or a
        polynomial model, described at its own parameters by :func:`arx_information` or
        :func:`oe_information` (all inputs, one spectrum channel each).
    spectrum : WhiteSpectrum or FIRSpectrum
        Parameterization; its ``n_inputs`` must match the model.
    n_samples : int
        Experiment length ``N``.
    gamma : float
        Desired accuracy ``gamma > 0`` (seed eq. (11)).
    weight : array_like (n, n), optional
        ``Q`` of the ellipsoidal application set ``delta^T Q delta <= 1/gamma`` (``V_app''/2``).
    probability : float, optional
        ``p`` of seed eq. (12); ``kappa = chi2.ppf(p, n)``. None: ``kappa = 1`` as in seed 2.10.
    scenarios : sequence of (delta_i, V_app_i), optional
        Scenario constraints of seed eq. (18).
    max_power : float, optional
        Upper bound on ``tr R_0``; makes infeasible specifications possible (reported).
    whitest : bool
        Among spectra within ``1e-8`` relative of the least power, return the one with the
        smallest ``sum_{tau >= 1} ||R_tau||_F^2`` (the least-power set is not always a point:
        e.g. seed 2.10 with ``lambda_2 -> inf``, where any ``|r_1| <= r_0`` is optimal).
    solver : str, optional
        cvxpy solver name; default CLARABEL if installed, else SCS.

    Returns
    -------
    InputDesign

    Raises
    ------
    ModelError
        ``gamma <= 0``, bad shapes, neither ``weight`` nor ``scenarios``, a model that is
        neither an ``InformationModel`` nor an ARX, FIR or OE model.
    StructureError
        The information matrix is singular for every input in a direction the application
        weights: no experiment can meet the specification.
    """
    cp = import_optional("cvxpy", "convex")
    if isinstance(model, OE):
        model = oe_information(model)
    elif isinstance(model, ARX):
        model = arx_information(model)
    if not isinstance(model, InformationModel):
        raise ModelError("model must be an ARX, FIR or OE model, or an InformationModel "
                         "(see plantwise.design.information).")
    if spectrum.n_inputs != model.n_inputs:
        raise ModelError(f"spectrum has {spectrum.n_inputs} inputs, the model {model.n_inputs}.")
    if not np.isfinite(gamma) or gamma <= 0:
        raise ModelError(f"gamma must be a finite positive accuracy, got {gamma!r}.")
    if not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        raise ModelError(f"n_samples must be a positive integer, got {n_samples!r}.")
    if weight is None and not scenarios:
        raise ModelError("Give the application set: weight (V_app''/2) and/or scenarios.")
    n = model.n_params
    Q = None
    if weight is not None:
        Q = np.atleast_2d(np.asarray(weight, dtype=float))
        if Q.shape != (n, n) or not np.all(np.isfinite(Q)):
            raise ModelError(f"weight must be a finite ({n}, {n}) matrix, got shape {Q.shape}.")
        Q = (Q + Q.T) / 2
        if np.linalg.eigvalsh(Q).min() < -1e-10 * max(1.0, np.abs(Q).max()):
            raise ModelError("weight must be positive semidefinite.")
    if probability is None:
        kappa = 1.0
    elif 0 < probability < 1:
        kappa = float(stats.chi2.ppf(probability, n))
    else:
        raise ModelError(f"probability must lie in (0, 1), got {probability!r}.")
    null = model.unidentifiable_directions()
    if null.shape[1] and Q is not None and np.linalg.norm(null.T @ Q @ null) > 1e-9 * max(1.0, np.abs(Q).max()):
        raise StructureError(
            f"The information matrix is singular for every input along {null.shape[1]} direction(s) "
            f"the application weights (parameters {model.parameter_names}); change the model "
            "structure, the measured outputs or the weight."
        )
    M = spectrum.order
    C = model.terms(M)
    Ie = model.noise_information()
    R, constraints, gram = spectrum.variables(cp)
    m = model.n_inputs
    info = Ie + sum(R[t][a, b] * C[t, a, b] for t in range(M + 1) for a in range(m) for b in range(m)
                    if np.any(C[t, a, b]))
    scale = n_samples / kappa
    if Q is not None and np.abs(Q).max() > 0:
        # divided by the size of gamma Q: the same LMI, better scaled for the interior-point solver
        lmi = (scale * info - gamma * Q) / (gamma * max(np.abs(Q).max(), np.finfo(float).tiny))
        constraints.append((lmi + lmi.T) / 2 >> 0)
    if scenarios:
        deltas = np.array([np.asarray(d, dtype=float).reshape(n) for d, _ in scenarios])
        v_app = np.array([float(v) for _, v in scenarios])
        # delta_i^T I_F(R) delta_i is linear in the entries of R: one dense row per scenario
        coef = np.einsum("si,tabij,sj->stab", deltas, C, deltas).reshape(len(deltas), -1)
        r_vec = cp.hstack([cp.vec(R[t][a:a + 1, :].T, order="F") for t in range(M + 1) for a in range(m)])
        base = np.einsum("si,ij,sj->s", deltas, Ie, deltas)
        # each row divided by its size: the same constraints, better conditioned for the solver
        size = np.maximum(np.abs(coef).max(axis=1) * scale, np.finfo(float).tiny)
        constraints.append((scale * (base + coef @ r_vec) - gamma * v_app) / size >= 0)
    power = cp.trace(R[0])
    if max_power is not None:
        constraints.append(power <= float(max_power))
    solver = solver or ("CLARABEL" if "CLARABEL" in cp.installed_solvers() else "SCS")
    problem = cp.Problem(cp.Minimize(power), constraints)
    try:
        with warnings.catch_warnings():
            # an inaccurate solution is reported through the status, not as a warning
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=solver)
    except cp.error.SolverError as exc:
        return InputDesign(f"solver_error: {exc}", None, None, None, None, kappa, solver)
    status = _STATUS.get(problem.status, problem.status)
    if not status.startswith("optimal"):
        return InputDesign(status, None, None, None, None, kappa, solver)
    best = float(problem.value)
    if whitest and M > 0:
        colour = sum(cp.sum_squares(R[t]) for t in range(1, M + 1))
        second = cp.Problem(cp.Minimize(colour), constraints + [power <= best * (1 + 1e-8) + 1e-14])
        with warnings.catch_warnings():
            # an inaccurate or failed tie-break is discarded, so cvxpy's warning about it is noise
            warnings.simplefilter("ignore", UserWarning)
            try:
                second.solve(solver=solver)
                tie_broken = second.status == "optimal"
            except cp.error.SolverError:
                tie_broken = False
            if not tie_broken:
                problem.solve(solver=solver)
    Rv = np.stack([np.asarray(r.value, dtype=float).reshape(m, m) for r in R])
    Rv[0] = (Rv[0] + Rv[0].T) / 2
    kind = "white" if isinstance(spectrum, WhiteSpectrum) else (
        "fir" if spectrum.positivity == "kyp" else "partial")
    designed = Spectrum(Rv, kind, None if gram is None else np.asarray(gram.value, dtype=float))
    info_v = model.information(Rv)
    cov = np.linalg.pinv(n_samples * info_v)
    return InputDesign(status, designed, designed.power, info_v, cov, kappa, solver,
                       {"least_power": best})
