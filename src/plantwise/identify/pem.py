"""Prediction-error estimation of polynomial models: OE, ARMAX, Box-Jenkins and the general family.

The model ``A(q) y(t) = sum_j B_j(q)/F_j(q) u_j(t - nk_j) + C(q)/D(q) e(t)`` has the one-step
prediction error ``eps = (D/C) [A y - sum_j (B_j/F_j) u_j]`` (Ljung 1999, Sec. 4.2), and
the estimate minimizes ``sum eps^2`` over the free coefficients by Levenberg-Marquardt steps
on the analytic gradient (Ljung 1999, Sec. 10.2, eqs. 10.46-10.57), all filters run by
:func:`scipy.signal.lfilter`:

* ``d eps / d a_k = (D/C) y(t-k)``,
* ``d eps / d b_jk = -(D/(C F_j)) u_j(t - nk_j - k)``,
* ``d eps / d f_jk = (D/(C F_j)) w_j(t-k)`` with ``w_j = (B_j/F_j) u_j``,
* ``d eps / d c_k = -(1/C) eps(t-k)``,
* ``d eps / d d_k = (1/C) v(t-k)`` with ``v = A y - sum_j w_j``.

A step that would make C or an F_j unstable (the predictor would diverge) is refused and
the damping raised, so every iterate has a stable predictor. Experiments are filtered
separately from zero initial conditions and stacked. At the optimum the parameter
covariance is ``s^2 (J^T J)^-1`` with ``s^2 = sum eps^2 / (N - d)`` (Ljung 1999, eq. 9.17).
Starts: ARX for A and B (its A as F for OE and BJ), C = D = 1; ``starts`` adds
perturbed ones (multi-start), keeping the best.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import linalg, signal

from plantwise.data import IOData, as_iodata
from plantwise.errors import (
    ConvergenceError,
    ExcitationError,
    InsufficientDataError,
    ModelError,
    NumericalError,
    StructureError,
)
from plantwise.identify.arx import _output_index, arx
from plantwise.identify.estimate import make_estimate, state_space_figures
from plantwise.identify.greybox import _responses
from plantwise.identify.registry import register_estimator
from plantwise.linalg.kalman import predict_one_step
from plantwise.models import ARMAX, OE, PolynomialModel, StateSpace
from plantwise.models.estimate import Estimate, NoiseDescription
from plantwise.validation import check_order, check_orders_per_input, check_rng

__all__ = ["armax", "bj", "oe", "pem", "ssest"]


def _shift(x: np.ndarray, k: int) -> np.ndarray:
    out = np.zeros_like(x)
    if k < x.size:
        out[k:] = x[:x.size - k]
    return out


def _stable(poly: np.ndarray) -> bool:
    return poly.size <= 1 or bool(np.all(np.abs(np.roots(poly)) < 1.0))


def _reflected(poly: np.ndarray) -> np.ndarray:
    """The monic polynomial with its roots outside the unit circle reflected inside (same spectrum)."""
    if poly.size <= 1:
        return poly
    roots = np.roots(poly)
    outside = np.abs(roots) >= 1.0
    roots[outside] = 1.0 / np.conj(roots[outside]) * 0.999
    return np.real(np.poly(roots))


class _Structure:
    """Which polynomials are free, their sizes, and the map between theta and the polynomials."""

    def __init__(self, model: PolynomialModel) -> None:
        self.template = model
        self.nk = model.nk
        self.sizes = (model.na, model.nb, model.nc, model.nd, model.nf)

    def polys(self, theta: np.ndarray) -> dict[str, Any]:
        return self.template._split(theta)

    def errors(self, theta: np.ndarray, experiments: Sequence[tuple[np.ndarray, np.ndarray]],
               jacobian: bool) -> tuple[np.ndarray, np.ndarray | None]:
        p = self.polys(theta)
        a, b, c, d, f = p["a"], p["b"], p["c"], p["d"], p["f"]
        eps_all, jac_all = [], []
        for y, u in experiments:
            w = [signal.lfilter(np.r_[np.zeros(nk), bj], fj, u[:, j])
                 for j, (bj, fj, nk) in enumerate(zip(b, f, self.nk))]
            v = signal.lfilter(a, [1.0], y) - (np.sum(w, axis=0) if w else 0.0)
            eps = signal.lfilter(d, c, v)
            eps_all.append(eps)
            if not jacobian:
                continue
            cols = []
            yf = signal.lfilter(d, c, y)
            cols += [_shift(yf, k) for k in range(1, a.size)]
            for j, (bj, fj, nk) in enumerate(zip(b, f, self.nk)):
                uf = signal.lfilter(d, np.convolve(c, fj), u[:, j])
                cols += [-_shift(uf, nk + i) for i in range(bj.size)]
            ef = signal.lfilter([1.0], c, eps)
            cols += [-_shift(ef, k) for k in range(1, c.size)]
            vf = signal.lfilter([1.0], c, v)
            cols += [_shift(vf, k) for k in range(1, d.size)]
            for j, fj in enumerate(f):
                wf = signal.lfilter(d, np.convolve(c, fj), w[j])
                cols += [_shift(wf, k) for k in range(1, fj.size)]
            jac_all.append(np.column_stack(cols) if cols else np.zeros((y.size, 0)))
        return np.concatenate(eps_all), (np.vstack(jac_all) if jacobian else None)

    def admissible(self, theta: np.ndarray) -> bool:
        p = self.polys(theta)
        return _stable(p["c"]) and all(_stable(fj) for fj in p["f"])


def _levenberg_marquardt(structure: _Structure, theta: np.ndarray, experiments: list[tuple[np.ndarray, np.ndarray]],
                         max_iterations: int, tolerance: float) -> tuple[Any, ...]:
    """Minimize the sum of squared prediction errors from ``theta``.

    Returns ``(theta, loss, iterations, converged, eps, J)``, the errors and their Jacobian
    at the returned ``theta``.
    """
    eps, J = structure.errors(theta, experiments, jacobian=True)
    loss = float(eps @ eps)
    damping = 1e-3
    for iteration in range(1, max_iterations + 1):
        g = J.T @ eps
        H = J.T @ J
        if not (np.isfinite(loss) and np.all(np.isfinite(H)) and np.all(np.isfinite(g))):
            raise NumericalError(
                "the prediction errors or their gradient overflow double precision (samples of magnitude above "
                "about 1e150, or a start far from the data); scale the signals or remove the outliers."
            )
        scale = np.maximum(np.diag(H), np.finfo(float).tiny)
        improved = False
        while damping < 1e12:
            step = linalg.solve(H + damping * np.diag(scale), -g, assume_a="pos")
            trial = theta + step
            if structure.admissible(trial):
                e_trial, _ = structure.errors(trial, experiments, jacobian=False)
                trial_loss = float(e_trial @ e_trial)
                if np.isfinite(trial_loss) and trial_loss < loss:
                    improved = True
                    break
            damping *= 10.0
        if not improved:
            return theta, loss, iteration, True, eps, J  # no descent direction left: a (local) minimum
        relative = (loss - trial_loss) / max(loss, np.finfo(float).tiny)
        small_step = np.linalg.norm(step) <= tolerance * (1.0 + np.linalg.norm(theta))
        theta, loss = trial, trial_loss
        damping = max(damping / 10.0, 1e-9)
        eps, J = structure.errors(theta, experiments, jacobian=True)
        if relative < tolerance or small_step:
            return theta, loss, iteration, True, eps, J
    return theta, loss, max_iterations, False, eps, J


def pem(
    data: IOData | tuple[Any, Any],
    initial: PolynomialModel,
    *,
    output: str | int | None = None,
    max_iterations: int = 100,
    tolerance: float = 1e-8,
    starts: int = 0,
    seed: int | None = 0,
    method: str = "pem",
) -> Estimate:
    """Refine a polynomial model by minimizing its one-step prediction errors (Ljung 1999, Ch. 7, 10).

    Parameters
    ----------
    data : IOData or tuple (y, u)
        Estimation data; experiments are filtered separately and stacked.
    initial : PolynomialModel
        Starting model; its structure (orders, delays, which polynomials are free) is kept.
    output : str or int, optional
        Output modelled (the first by default).
    max_iterations : int
        Levenberg-Marquardt iterations per start.
    tolerance : float
        Stop when the relative decrease of the loss, or the relative step, falls below it.
    starts : int
        Extra starts from ``initial`` with its parameters perturbed by 10 % (multi-start);
        the best converged one is returned.
    seed : int, optional
        Seed of the perturbations.
    method : str
        Name recorded in the provenance (``"oe"``, ``"armax"``, ``"bj"`` through those estimators).

    Returns
    -------
    Estimate
        ``model`` of the initial model's class with the parameter covariance ``s^2 (J^T J)^-1``
        (normalized P and s^2 on the model), ``covariance`` with its parameter names,
        ``noise.covariance`` = s^2, the loss and fit of the prediction errors, and
        ``diagnostics`` (iterations, starts, converged).

    Raises
    ------
    ConvergenceError
        No start converged within ``max_iterations``; the exception's ``best`` holds the
        estimate at the best iterate.
    InsufficientDataError
        Not more samples than parameters.
    ExcitationError
        ``J^T J`` singular at the optimum (parameters the data cannot tell apart).
    DataError, ModelError
        Bad data, or an initial model that does not fit the data's inputs.

    Notes
    -----
    Seed Sec. 2.5 (identification of the submodels, with the noise coloured and the
    units not in the ARX class). Cost per iteration O(N d) filtering and O(N d^2) for
    J^T J, d the number of free parameters.
    """
    data = as_iodata(data)
    if not isinstance(initial, PolynomialModel):
        raise ModelError("initial must be a polynomial model (OE, ARMAX, PolynomialModel); "
                         f"got {type(initial).__name__}.")
    if initial.n_inputs != data.n_inputs:
        raise ModelError(f"the initial model has {initial.n_inputs} inputs; the data {data.n_inputs}.")
    k = 0 if output is None else _output_index(data, output)
    max_iterations = check_order(max_iterations, "max_iterations", 1)
    experiments = [(exp.y[:, k], exp.u) for exp in data.experiments]
    N = sum(y.size for y, _ in experiments)
    d = initial.n_params
    if N <= d:
        raise InsufficientDataError(f"{N} samples for {d} parameters: a prediction-error estimate needs more samples.")
    structure = _Structure(initial)
    theta0 = np.array(initial.parameters, dtype=float)
    p0 = structure.polys(theta0)
    theta0 = np.concatenate([p0["a"][1:], *p0["b"], _reflected(p0["c"])[1:], p0["d"][1:],
                             *(_reflected(fj)[1:] for fj in p0["f"])])
    rng = check_rng(seed)
    candidates = [theta0] + [theta0 * (1 + 0.1 * rng.standard_normal(theta0.size)) for _ in range(int(starts))]
    results = []
    for start in candidates:
        if not structure.admissible(start):
            continue
        results.append(_levenberg_marquardt(structure, start, experiments, max_iterations, tolerance))
    if not results:
        raise ModelError("no admissible start: the initial C or F polynomials are unstable.")
    converged = [r for r in results if r[3]]
    theta, loss, iterations, ok, eps, J = min(converged or results, key=lambda r: r[1])
    s2 = loss / (N - d)
    H = J.T @ J
    sv = linalg.svdvals(H) if d else np.ones(1)
    if d and sv[-1] <= 1e-12 * sv[0]:
        raise ExcitationError(
            f"J^T J is singular at the optimum (condition {sv[0] / max(sv[-1], 1e-300):.2e}): the parameters "
            f"{list(initial.parameter_names)} cannot all be told apart from these data; lower the orders."
        )
    P = linalg.inv(H) if d else np.zeros((0, 0))
    model = initial.with_parameters(theta, covariance=(P + P.T) / 2, noise_variance=s2)
    model = model.with_names(input_names=data.input_names, output_names=[data.output_names[k]])
    options = {"orders": {"na": initial.na, "nb": list(initial.nb), "nc": initial.nc, "nd": initial.nd,
                          "nf": list(initial.nf), "nk": list(initial.nk)},
               "output": data.output_names[k], "max_iterations": max_iterations, "tolerance": tolerance,
               "starts": int(starts)}
    estimate = make_estimate(
        method, options, data, model, n_params=d, residuals=[eps],
        targets=[np.concatenate([y for y, _ in experiments])],
        covariance=(model.covariance, model.parameter_names), noise=NoiseDescription(covariance=[[s2]]),
        diagnostics={"iterations": iterations, "starts": len(candidates), "converged": ok},
    )
    if not ok:
        error = ConvergenceError(
            f"{method}: no start converged in {max_iterations} iterations (best loss {loss:.6g}); raise "
            "max_iterations, loosen tolerance or give a better initial model. The best iterate is in .best."
        )
        error.best = estimate
        raise error
    return estimate


def _orders(orders: Any, names: Sequence[str], what: str) -> tuple[Any, ...]:
    if isinstance(orders, dict):
        missing = [n for n in names if n not in orders and n != "nk"]
        if missing:
            raise StructureError(f"{what} orders need {list(names)}; missing {missing}.")
        return tuple(orders.get(n, 1) for n in names)
    if not isinstance(orders, (tuple, list)):
        raise StructureError(f"{what} orders are a tuple ({', '.join(names)}) or a mapping of those; got {orders!r}.")
    orders = tuple(orders)
    if len(orders) not in (len(names) - 1, len(names)):
        raise StructureError(f"{what} orders are ({', '.join(names)}); got {orders!r}.")
    return orders if len(orders) == len(names) else (*orders, 1)


def _orders_fit(data: IOData, what: str, n_params: int, lag: int) -> None:
    """InsufficientDataError when the orders outgrow the data (before anything of that size is built)."""
    shortest = min(exp.n_samples for exp in data.experiments)
    if n_params >= data.n_samples or lag >= shortest:
        raise InsufficientDataError(
            f"the {what} orders ({n_params} parameters, lags up to {lag}) do not fit {data.n_samples} samples "
            f"(shortest experiment {shortest}); use lower orders or more data."
        )


def _arx_start(data: IOData, output: str | int | None, na: int, nb: tuple[int, ...],
               nk: tuple[int, ...]) -> PolynomialModel:
    fit = arx(data, (na, list(nb), list(nk)), output=output if output is not None else 0)
    return fit.model


@register_estimator("oe", structure="orders (nb, nf, nk) or {'nb', 'nf', 'nk'}")
def oe(data: IOData | tuple[Any, Any], orders: Any, *, output: str | int | None = None, **options: Any) -> Estimate:
    """Output-error model ``y = sum_j B_j/F_j u_j(t - nk_j) + e`` by prediction error (MATLAB's ``oe``).

    Parameters
    ----------
    data : IOData or tuple (y, u)
        Estimation data (multi-experiment allowed).
    orders : tuple (nb, nf, nk) or (nb, nf), or mapping
        Coefficients of each B_j, order of each F_j, delay of each input (ints or one per input).
    output : str or int, optional
        Output modelled (the first by default).
    **options
        ``max_iterations``, ``tolerance``, ``starts``, ``seed`` of :func:`pem`.

    Returns
    -------
    Estimate
        With an :class:`plantwise.models.OE` model and its parameter covariance.

    Raises
    ------
    StructureError, ConvergenceError, InsufficientDataError, ExcitationError
        As for :func:`pem`.
    """
    data = as_iodata(data)
    nb, nf, nk = _orders(orders, ("nb", "nf", "nk"), "OE")
    m = data.n_inputs
    nb, nf = check_orders_per_input(nb, m, "nb", 1), check_orders_per_input(nf, m, "nf", 0)
    nk = check_orders_per_input(nk, m, "nk", 0)
    _orders_fit(data, "OE", sum(nb) + sum(nf), max([0, *nf, *[b + k for b, k in zip(nb, nk)]]))
    f_start, b_start = [], []
    for j in range(m):  # each input's F from an ARX fit of its own order on the full data
        start = _arx_start(data, output, nf[j], nb, nk)
        f_start.append(_reflected(np.asarray(start.a)))
        b_start.append(np.asarray(start.b[j]))
    initial = OE(b=b_start, f=f_start, nk=nk, Ts=data.Ts, input_names=data.input_names)
    return pem(data, initial, output=output, method="oe", **options)


@register_estimator("armax", structure="orders (na, nb, nc, nk) or {'na', 'nb', 'nc', 'nk'}")
def armax(data: IOData | tuple[Any, Any], orders: Any, *, output: str | int | None = None,
          **options: Any) -> Estimate:
    """ARMAX model ``A y = sum_j B_j u_j(t - nk_j) + C e`` by prediction error (MATLAB's ``armax``).

    Parameters
    ----------
    data : IOData or tuple (y, u)
        Estimation data.
    orders : tuple (na, nb, nc, nk) or (na, nb, nc), or mapping
        As MATLAB's ``armax(data, [na nb nc nk])``.
    output : str or int, optional
        Output modelled.
    **options
        As for :func:`oe`.

    Returns
    -------
    Estimate
        With an :class:`plantwise.models.ARMAX` model and its parameter covariance.

    Raises
    ------
    StructureError, ConvergenceError, InsufficientDataError, ExcitationError
        As for :func:`pem`.
    """
    data = as_iodata(data)
    na, nb, nc, nk = _orders(orders, ("na", "nb", "nc", "nk"), "ARMAX")
    m = data.n_inputs
    na, nc = check_order(na, "na", 0), check_order(nc, "nc", 0)
    nb, nk = check_orders_per_input(nb, m, "nb", 1), check_orders_per_input(nk, m, "nk", 0)
    _orders_fit(data, "ARMAX", na + nc + sum(nb), max([na, nc, *[b + k for b, k in zip(nb, nk)]]))
    start = _arx_start(data, output, na, nb, nk)
    initial = ARMAX(a=start.a, b=start.b, c=np.r_[1.0, np.zeros(nc)], nk=nk, Ts=data.Ts,
                    input_names=data.input_names)
    return pem(data, initial, output=output, method="armax", **options)


@register_estimator("bj", structure="orders (nb, nc, nd, nf, nk) or {'nb', 'nc', 'nd', 'nf', 'nk'}")
def bj(data: IOData | tuple[Any, Any], orders: Any, *, output: str | int | None = None, **options: Any) -> Estimate:
    """Box-Jenkins model ``y = sum_j B_j/F_j u_j(t - nk_j) + C/D e`` by prediction error (MATLAB's ``bj``).

    Parameters
    ----------
    data : IOData or tuple (y, u)
        Estimation data.
    orders : tuple (nb, nc, nd, nf, nk) or (nb, nc, nd, nf), or mapping
        As MATLAB's ``bj(data, [nb nc nd nf nk])``.
    output : str or int, optional
        Output modelled.
    **options
        As for :func:`oe`.

    Returns
    -------
    Estimate
        With a :class:`plantwise.models.PolynomialModel` (A = 1) and its parameter covariance.

    Raises
    ------
    StructureError, ConvergenceError, InsufficientDataError, ExcitationError
        As for :func:`pem`.
    """
    data = as_iodata(data)
    nb, nc, nd, nf, nk = _orders(orders, ("nb", "nc", "nd", "nf", "nk"), "BJ")
    nc, nd = check_order(nc, "nc", 0), check_order(nd, "nd", 0)
    _orders_fit(data, "BJ", nc + nd, max(nc, nd))
    start = oe(data, (nb, nf, nk), output=output, **{k: v for k, v in options.items() if k != "starts"}).model
    initial = PolynomialModel(b=start.b, f=start.f, c=np.r_[1.0, np.zeros(nc)], d=np.r_[1.0, np.zeros(nd)],
                              nk=start.nk, Ts=data.Ts, input_names=data.input_names)
    return pem(data, initial, output=output, method="bj", **options)


class _StateSpaceStructure:
    """An innovations form (A, B, C, D, K) in data-driven local coordinates around a start.

    The entries of (A, B, C, D, K) move only in the orthogonal complement of the tangent of the
    similarity orbit at the start, ``dA = T A - A T, dB = T B, dC = -C T, dK = T K``
    (McKelvey, Helmersson & Ribarits 2004), so the ``n (m + 2 l) + l m`` coordinates are locally
    identifiable and ``J^T J`` is regular. The criterion is the sum of squared one-step
    prediction errors, whitened by the start's innovation covariance.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, K: np.ndarray,
                 feedthrough: bool, weight: np.ndarray) -> None:
        self.shapes = [A.shape, B.shape, C.shape, D.shape, K.shape]
        self.p0 = np.concatenate([M.ravel() for M in (A, B, C, D, K)])
        n, l = A.shape[0], C.shape[0]
        tangent = []
        for i in range(n):
            for j in range(n):
                T = np.zeros((n, n))
                T[i, j] = 1.0
                tangent.append(np.concatenate([(T @ A - A @ T).ravel(), (T @ B).ravel(), (-C @ T).ravel(),
                                               np.zeros(D.size), (T @ K).ravel()]))
        free = np.ones(self.p0.size, dtype=bool)
        if not feedthrough:
            start = A.size + B.size + C.size
            free[start:start + D.size] = False
        Q = np.array(tangent).T[free] if tangent else np.zeros((int(free.sum()), 0))
        U, s, _ = linalg.svd(Q, full_matrices=True)
        rank = int(np.sum(s > 1e-10 * max(s.max(initial=0.0), 1.0)))
        basis = np.zeros((self.p0.size, U.shape[0] - rank))
        basis[free] = U[:, rank:]
        self.basis = basis
        self.weight = weight
        self.l = l

    def matrices(self, theta: np.ndarray) -> list[np.ndarray]:
        p = self.p0 + self.basis @ theta
        out, at = [], 0
        for shape in self.shapes:
            size = int(np.prod(shape))
            out.append(p[at:at + size].reshape(shape))
            at += size
        return out

    def _derivatives(self) -> tuple[np.ndarray, ...]:
        P = self.basis.shape[1]
        parts, at = [], 0
        for shape in self.shapes:
            size = int(np.prod(shape))
            parts.append(self.basis[at:at + size].T.reshape(P, *shape))
            at += size
        return (*parts, np.zeros((P, self.shapes[0][0])))

    def errors(self, theta: np.ndarray, experiments: Sequence[tuple[np.ndarray, np.ndarray]],
               jacobian: bool) -> tuple[np.ndarray, np.ndarray | None]:
        A, B, C, D, K = self.matrices(theta)
        derivs = self._derivatives() if jacobian else None
        eps_all, jac_all = [], []
        for y, u in experiments:
            pred, dpred = _responses(A, B, C, D, K, y, u, np.zeros(A.shape[0]), False, 0, ("pred",), None,
                                          derivs)["pred"]
            eps_all.append(((y - pred) @ self.weight.T).ravel())
            if jacobian:
                jac_all.append(-(dpred @ self.weight.T).transpose(0, 2, 1).reshape(-1, dpred.shape[1]))
        return np.concatenate(eps_all), (np.vstack(jac_all) if jacobian else None)

    def admissible(self, theta: np.ndarray) -> bool:
        A, _, C, _, K = self.matrices(theta)
        return bool(np.max(np.abs(np.linalg.eigvals(A - K @ C)), initial=0.0) < 1.0)


@register_estimator("ssest", structure="order n (None: from the subspace start)",
                    data_forms=("iodata", "arrays"))
def ssest(
    data: IOData | tuple[Any, Any],
    order: int | None = None,
    *,
    initial: Any = None,
    horizon: int = 10,
    feedthrough: bool = False,
    max_iterations: int = 50,
    tolerance: float = 1e-8,
) -> Any:
    """A state-space innovations form by prediction error, started from a subspace estimate (MATLAB's ``ssest``).

    Parameters
    ----------
    data : IOData or tuple (y, u)
        Estimation data (multi-experiment allowed; each starts from a zero state).
    order : int, optional
        Model order for the subspace start (chosen by it when omitted).
    initial : SubspaceEstimate, optional
        The start; default :func:`plantwise.identify.subid` of ``order`` and ``horizon``
        (robust on ill-conditioned data). It needs a Kalman gain.
    horizon : int
        Horizon of the default subspace start.
    feedthrough : bool
        Estimate D (False keeps it zero, MATLAB's default for ``ssest``).
    max_iterations, tolerance
        Of the Levenberg-Marquardt iterations (as for :func:`pem`).

    Returns
    -------
    SubspaceEstimate
        ``model`` (A, B, C, D), ``noise`` (K and the innovation covariance), ``covariance`` of
        every entry of A, B, C, D, K (``A[i,j]`` ...; rank n (m + 2 l) + l m, the data-driven
        local coordinates mapped back), ``diagnostics`` with the iterations, the start's and the
        final loss. The prediction error never exceeds the start's: a step is taken only when
        it lowers it, and every iterate has a stable predictor (A - K C).

    Raises
    ------
    ConvergenceError
        No convergence within ``max_iterations`` (``.best`` holds the best iterate).
    ModelError
        A start without a Kalman gain, or with an unstable predictor.

    Notes
    -----
    Seed Sec. 2.5. Free parameterization in data-driven local coordinates (McKelvey,
    Helmersson & Ribarits, Automatica 40(9), 2004; MATLAB's ``ssest`` default), the
    predictor's sensitivities from :mod:`plantwise.identify.greybox`, covariance
    ``s^2 (J^T J)^-1`` (Ljung 1999, eq. 9.17).
    """
    from plantwise.identify.subspace import SubspaceEstimate, subid

    data = as_iodata(data)
    start = initial if initial is not None else subid(data, order, horizon=horizon, feedthrough=feedthrough)
    K0 = getattr(getattr(start, "noise", None), "K", None)
    if K0 is None:
        raise ModelError("ssest needs a start with a Kalman gain (a subspace estimate with stochastic=True).")
    mats = [np.asarray(M.toarray() if hasattr(M, "toarray") else M, dtype=float)
            for M in (start.model.A, start.model.B, start.model.C, start.model.D)]
    A, B, C, D = mats
    if not feedthrough:
        D = np.zeros_like(D)
    K = np.asarray(K0, dtype=float)
    experiments = [(exp.y, exp.u) for exp in data.experiments]
    innovations = np.vstack([y - predict_one_step(A, B, C, D, K, u, y) for y, u in experiments])
    weight = linalg.inv(linalg.sqrtm((innovations.T @ innovations) / innovations.shape[0]).real)
    structure = _StateSpaceStructure(A, B, C, D, K, feedthrough, weight)
    theta0 = np.zeros(structure.basis.shape[1])
    if not structure.admissible(theta0):
        raise ModelError("the start's predictor A - K C is unstable; give another start (initial=).")
    start_loss = float(np.sum(structure.errors(theta0, experiments, jacobian=False)[0] ** 2))
    theta, loss, iterations, ok, _, J = _levenberg_marquardt(
        structure, theta0, experiments, check_order(max_iterations, "max_iterations", 1), tolerance)
    A, B, C, D, K = structure.matrices(theta)
    N, l = sum(y.shape[0] for y, _ in experiments), C.shape[0]
    d = theta.size
    raw = np.vstack([y - predict_one_step(A, B, C, D, K, u, y) for y, u in experiments])
    sigma = raw.T @ raw / max(N - d / l, 1.0)
    s2 = loss / max(N * l - d, 1)
    cov_theta = s2 * linalg.pinv(J.T @ J)
    cov = structure.basis @ cov_theta @ structure.basis.T
    names = ([f"A[{i},{j}]" for i in range(A.shape[0]) for j in range(A.shape[1])]
             + [f"B[{i},{j}]" for i in range(B.shape[0]) for j in range(B.shape[1])]
             + [f"C[{i},{j}]" for i in range(C.shape[0]) for j in range(C.shape[1])]
             + [f"D[{i},{j}]" for i in range(D.shape[0]) for j in range(D.shape[1])]
             + [f"K[{i},{j}]" for i in range(K.shape[0]) for j in range(K.shape[1])])
    model = StateSpace(A, B, C, D, Ts=data.Ts, input_names=data.input_names, output_names=data.output_names)
    options = {"order": A.shape[0], "horizon": horizon, "feedthrough": feedthrough, "max_iterations": max_iterations,
               "tolerance": tolerance, "initial": None if initial is None else getattr(start, "method", "given")}
    figures = state_space_figures(data, model, K)
    estimate = make_estimate(
        "ssest", options, data, model, n_params=d, **figures,
        covariance=((cov + cov.T) / 2, names), noise=NoiseDescription(K=K, covariance=(sigma + sigma.T) / 2),
        diagnostics={"iterations": iterations, "converged": ok, "start_loss": start_loss, "loss": loss,
                     "order": A.shape[0], "horizon": horizon, "singular_values": start.diagnostics.get(
                         "singular_values"), "weighting": "ssest", "compression": "pem",
                     "observability": None, "n_columns": N},
        cls=SubspaceEstimate,
    )
    if not ok:
        error = ConvergenceError(f"ssest: no convergence in {max_iterations} iterations (loss {loss:.6g} from "
                                 f"{start_loss:.6g}); the best iterate is in .best.")
        error.best = estimate
        raise error
    return estimate

