"""Comparing models with measured data: residual tests, fits, and the book's relative error.

* :func:`resid`: the whiteness of the residuals and their independence of the inputs,
  with confidence bounds and a pass/fail per test at a stated level (Ljung 1999,
  Sec. 16.6; MATLAB's ``resid``).
* :func:`compare`: simulation and k-step-ahead prediction fits (NRMSE %) of several
  models side by side (MATLAB's ``compare``).
* :func:`relative_error`: the error measure of Van Overschee & De Moor.

The book's application chapter (Van Overschee & De Moor 1996, Sec. 6.1, eq. 6.5)
scores a model on one whole record by the relative error in percent of its
simulated outputs (from the inputs) or its one-step predictions (the Kalman
predictor, from the inputs and past outputs), per output, clipped at 100. The
initial state is fitted by least squares on the first 3n samples of the record,
and the identification and validation parts are scored against the power of the
whole record.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import linalg, stats

from plantwise.data import IOData
from plantwise.errors import DataError, ModelError
from plantwise.identify.subspace import _observability
from plantwise.linalg.kalman import predictor, simulate
from plantwise.models import PolynomialModel, StateSpace, nrmse_fit

__all__ = ["ResidualAnalysis", "compare", "predict_k_step", "relative_error", "resid"]


def relative_error(
    model: StateSpace,
    data: IOData,
    *,
    K: Any = None,
    scored: slice | tuple[int, int] | None = None,
    x0_samples: int | None = None,
) -> np.ndarray:
    """Relative error in percent of a model's simulation or one-step prediction, per output.

    Parameters
    ----------
    model : StateSpace or estimate
        Discrete-time model (A, B, C, D).
    data : IOData
        One experiment: the whole record (identification and validation parts).
    K : array_like (n, l), optional
        Kalman gain of the innovations form: score the one-step predictions of the
        predictor ``x+ = (A - K C) x + (B - K D) u + K y``. Without, the simulation.
    scored : slice or (start, stop), optional
        Samples scored (default all), e.g. the validation part.
    x0_samples : int, optional
        Samples of the record's start used to fit the initial state by least squares
        (default 3 n; 0 starts from zero).

    Returns
    -------
    ndarray (l,)
        ``min(100, 100 sqrt(sum_scored e^2) / sqrt(sum_all y^2))`` per output; the book
        reports their mean.

    Raises
    ------
    DataError
        Several experiments, channel counts that do not match the model, a scored
        part outside the record, or an output that is zero throughout.
    ModelError
        A continuous-time model, or K of the wrong shape.

    Notes
    -----
    Van Overschee & De Moor (1996), Sec. 6.1, eq. 6.5 (seed Sec. 2.5). The
    denominator is the power of the whole record, so the errors of its parts
    add up in squares to the error of the whole.
    """
    A, B, C, D = _matrices(model)
    n, l = A.shape[0], C.shape[0]
    data = _check_data(data, B.shape[1], l)
    u, y = data.u, data.y
    if K is None:
        F, G, H, J, v = A, B, C, D, u
    else:
        K = np.asarray(K, dtype=float)
        if K.shape != (n, l):
            raise ModelError(f"K must have shape {(n, l)}; got {K.shape}.")
        F, G, H, J = predictor(A, B, C, D, K)
        v = np.hstack([u, y])
    N = y.shape[0]
    start, stop = (0, N) if scored is None else (
        (scored.start or 0, N if scored.stop is None else scored.stop) if isinstance(scored, slice) else scored)
    if not 0 <= start < stop <= N:
        raise DataError(f"the scored part [{start}, {stop}) is not inside the record of {N} samples.")
    N0 = 3 * n if x0_samples is None else int(x0_samples)
    x0 = np.zeros(n)
    if N0 > 0 and n:
        N0 = min(N0, N)
        free = simulate(F, G, H, J, v[:N0])[0]
        x0 = linalg.lstsq(_observability(F, H, N0), (y[:N0] - free).reshape(-1))[0]
    y_hat = simulate(F, G, H, J, v, x0)[0]
    power = np.sum(y * y, axis=0)
    if np.any(power == 0):
        raise DataError("an output is zero throughout the record; its relative error is undefined.")
    error = np.sum((y[start:stop] - y_hat[start:stop]) ** 2, axis=0)
    return np.minimum(100.0, 100.0 * np.sqrt(error / power))


def _innovations_of(model: PolynomialModel) -> tuple[StateSpace, np.ndarray]:
    """A polynomial model as the innovations form (A, B, C, D) with its K (H = C/(A D) is monic)."""
    full = model.to_statespace(noise=True)
    m = model.n_inputs
    B, D = np.asarray(full.B), np.asarray(full.D)
    return StateSpace(full.A, B[:, :m], full.C, D[:, :m], Ts=model.Ts), B[:, m:]


def _matrices(model: Any) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of a StateSpace or polynomial model, or of the ``model`` of an estimate."""
    model = getattr(model, "model", model)
    if isinstance(model, PolynomialModel):
        model = _innovations_of(model)[0]
    if not isinstance(model, StateSpace) or model.Ts is None:
        raise ModelError("a discrete-time StateSpace model (or an estimate of one) is needed; "
                         f"got {type(model).__name__}.")
    return tuple(np.asarray(M.toarray() if hasattr(M, "toarray") else M, dtype=float)
                 for M in (model.A, model.B, model.C, model.D))


def _gain(model: Any, K: Any) -> np.ndarray | None:
    if K is not None:
        return np.asarray(K, dtype=float)
    inner = getattr(model, "model", model)
    if isinstance(inner, PolynomialModel):
        return _innovations_of(inner)[1]
    noise = getattr(model, "noise", None)
    return None if noise is None or noise.K is None else np.asarray(noise.K, dtype=float)


def _check_data(data: Any, m: int, l: int) -> IOData:
    if not isinstance(data, IOData) or data.n_experiments != 1:
        raise DataError("pass one experiment (IOData with one record); use data.experiments[k] for several.")
    if data.n_inputs != m or data.n_outputs != l:
        raise DataError(f"the data have {data.n_inputs} inputs and {data.n_outputs} outputs; the model {m} and {l}.")
    return data


def predict_k_step(model: Any, data: IOData, horizon: int | None, K: Any = None) -> np.ndarray:
    """Simulation (``horizon=None``) or ``horizon``-step-ahead prediction of a state-space model.

    Parameters
    ----------
    model : StateSpace or estimate
        The model; an estimate's Kalman gain is used unless ``K`` is given.
    data : IOData
        One experiment.
    horizon : int or None
        k >= 1: ``y_hat(t | t - k)``, the Kalman predictor's state at ``t - k + 1`` run k - 1
        steps on the inputs alone; None: simulation from the inputs (zero state).
    K : array_like (n, l), optional
        Kalman gain of the innovations form (needed for a finite horizon).

    Returns
    -------
    ndarray (N, l)
        Predicted outputs (zero initial state).
    """
    A, B, C, D = _matrices(model)
    data = _check_data(data, B.shape[1], C.shape[0])
    u, y = data.u, data.y
    if horizon is None:
        return simulate(A, B, C, D, u)[0]
    k = int(horizon)
    if k < 1:
        raise ModelError(f"the prediction horizon must be >= 1 (or None for simulation); got {horizon!r}.")
    K = _gain(model, K)
    if K is None:
        raise ModelError("a finite prediction horizon needs the Kalman gain K (an estimate with a noise model).")
    F, G, _, _ = predictor(A, B, C, D, K)
    n, N = A.shape[0], u.shape[0]
    # x_hat(t | t-1) for every t (zero at t = 0): the predictor's state, stacked as rows.
    X = simulate(F, G, np.eye(n), np.zeros((n, G.shape[1])), np.hstack([u, y]))[0] if n else np.zeros((N, 0))
    # Row t starts from x_hat(t-k+1 | t-k) (zero before the record) and runs k - 1 steps on the
    # inputs alone, u(t-k+1) .. u(t-1) (zero before the record).
    Z = np.zeros((N, n))
    Z[k - 1:] = X[:N - k + 1]
    for lag in range(k - 1, 0, -1):
        U = np.zeros_like(u)
        U[lag:] = u[:N - lag]
        Z = Z @ A.T + U @ B.T
    return Z @ C.T + u @ D.T


def compare(models: Mapping[str, Any] | Any, data: IOData, horizon: int | None = None) -> dict[str, np.ndarray]:
    """NRMSE fits in percent per output of one or several models on one record (MATLAB's ``compare``).

    Parameters
    ----------
    models : mapping label -> StateSpace or estimate, or one of them
        The models side by side; estimates bring their Kalman gain for ``horizon``.
    data : IOData
        One experiment (validation data).
    horizon : int or None
        None: simulation from the inputs; k: k-step-ahead prediction (:func:`predict_k_step`).

    Returns
    -------
    dict label -> ndarray (l,)
        ``100 (1 - ||y - y_hat|| / ||y - mean(y)||)`` per output (zero initial state).
    """
    if not isinstance(models, Mapping):
        models = {"model": models}
    if not models:
        raise ModelError("give at least one model to compare.")
    out = {}
    for label, model in models.items():
        y_hat = predict_k_step(model, data, horizon)
        out[str(label)] = np.array([nrmse_fit(data.y[:, k], y_hat[:, k]) for k in range(data.n_outputs)])
    return out


@dataclass(frozen=True)
class ResidualAnalysis:
    """Result of :func:`resid`: correlations, confidence bounds and the tests at ``level``.

    Attributes
    ----------
    lags : ndarray (M + 1,)
        0..M.
    autocorrelation : ndarray (M + 1, l)
        Normalized autocorrelation of each output's residual (1 at lag 0).
    cross_correlation : ndarray (2 M + 1, l, m)
        Normalized cross-correlation of residual i and input j, ``E e_i(t) u_j(t - tau)`` for
        tau = -M..M (negative lags: future inputs, correlated under feedback).
    bound : float
        Half-width of the confidence band of one autocorrelation at ``level``, ``z / sqrt(N)``.
    cross_bound : ndarray (l, m)
        The same for the cross-correlations, ``z sqrt(sum_k rho_e(k) rho_u(k)) / sqrt(N)``.
    whiteness_statistic, whiteness_p : ndarray (l,)
        ``N sum_{tau=1}^{M} rho_e(tau)^2`` (chi-square with M degrees of freedom when white)
        and its p-value.
    independence_statistic, independence_p : ndarray (l, m)
        ``N r^T P^-1 r`` over tau = first_lag..M, with P the Toeplitz matrix of the input's
        autocorrelation (chi-square with M + 1 - first_lag degrees of freedom when e is white
        and independent of past u), and its p-value.
    level : float
        Confidence level of the bounds and the tests.
    n_samples : int
        Residual samples used.
    """

    lags: np.ndarray
    autocorrelation: np.ndarray
    cross_correlation: np.ndarray
    bound: float
    cross_bound: np.ndarray
    whiteness_statistic: np.ndarray
    whiteness_p: np.ndarray
    independence_statistic: np.ndarray
    independence_p: np.ndarray
    level: float
    n_samples: int

    @property
    def white(self) -> np.ndarray:
        """Per output: whether the whiteness test passes (p above ``1 - level``)."""
        return self.whiteness_p > 1.0 - self.level

    @property
    def independent(self) -> np.ndarray:
        """Per (output, input): whether the independence test passes."""
        return self.independence_p > 1.0 - self.level

    @property
    def failed(self) -> tuple[str, ...]:
        """``"whiteness"`` and/or ``"independence"`` where a test fails at the family-wise level.

        Family-wise: each of the k tests (l whiteness, l m independence) at
        ``1 - (1 - level) / k`` (Bonferroni), so a correct model fails with probability at
        most ``1 - level``.
        """
        k = self.whiteness_p.size + self.independence_p.size
        alpha = (1.0 - self.level) / k
        return tuple(what for what, p in (("whiteness", self.whiteness_p), ("independence", self.independence_p))
                     if np.any(p <= alpha))

    @property
    def passed(self) -> bool:
        """Every test passes at the family-wise level (see :attr:`failed`)."""
        return not self.failed


def _correlation(a: np.ndarray, b: np.ndarray, lags: int) -> np.ndarray:
    """``sum_t a(t) b(t - tau) / N`` for tau = -lags..lags (a, b zero-mean, same length); O(lags N)."""
    N = a.size
    out = np.empty(2 * lags + 1)
    for tau in range(-lags, lags + 1):
        out[tau + lags] = a[tau:] @ b[:N - tau] if tau >= 0 else a[:N + tau] @ b[-tau:]
    return out / N


def resid(model: Any, data: IOData, *, K: Any = None, max_lag: int = 25, level: float = 0.99,
          skip: int | None = None, first_lag: int = 0) -> ResidualAnalysis:
    """Residual tests of a model on one record: whiteness and independence of the inputs.

    Parameters
    ----------
    model : StateSpace or estimate
        With a Kalman gain (from the estimate, or ``K``) the residuals are the one-step
        prediction errors (innovations); without, the simulation errors (output-error
        models: only the independence test is meaningful then).
    data : IOData
        One experiment, ideally not the estimation data.
    K : array_like (n, l), optional
        Kalman gain, overriding the estimate's.
    max_lag : int
        M, the largest lag tested (MATLAB's default 25).
    level : float
        Confidence level in (0, 1) of the bounds and tests (MATLAB's default 0.99).
    skip : int, optional
        Start-up samples left out (default 3 n, the predictor's transient from a zero state).
    first_lag : {0, 1}
        Smallest lag of the independence test. 1 leaves out ``E e(t) u(t)``, which is not zero
        when u(t) responds to y(t) within the sample (feedback without delay, as between the
        units of a plant) even for a correct model.

    Returns
    -------
    ResidualAnalysis
        Correlations, bounds, statistics, p-values, the per-test verdicts ``white`` and
        ``independent`` at ``level``, and the family-wise ``failed`` and ``passed``.

    Raises
    ------
    DataError
        Several experiments, channel counts that do not match, fewer than ``4 max_lag``
        samples after ``skip``, or a residual or input that is constant.
    ModelError
        ``level`` or ``max_lag`` out of range, or a model that is not a discrete StateSpace.

    Notes
    -----
    Ljung (1999), Sec. 16.6, eqs. 16.60-16.65: for N samples of a white residual the
    normalized autocorrelations are asymptotically independent N(0, 1/N), so
    ``N sum rho_e^2`` is chi-square; when e is also independent of the input, the vector of
    cross-correlations at lags 0..M has covariance ``P / N`` with P the input's
    autocorrelation Toeplitz matrix. Seed Sec. 2.5 (validation of identified submodels).
    """
    if not 0.0 < float(level) < 1.0:
        raise ModelError(f"level must be in (0, 1); got {level!r}.")
    M = int(max_lag)
    if M < 1:
        raise ModelError(f"max_lag must be >= 1; got {max_lag!r}.")
    if first_lag not in (0, 1):
        raise ModelError(f"first_lag must be 0 or 1; got {first_lag!r}.")
    A, B, C, D = _matrices(model)
    data = _check_data(data, B.shape[1], C.shape[0])
    gain = _gain(model, K)
    y_hat = predict_k_step(model, data, None if gain is None else 1, K=gain)
    start = 3 * A.shape[0] if skip is None else int(skip)
    e = (data.y - y_hat)[start:]
    u = data.u[start:]
    N = e.shape[0]
    if N < 4 * M:
        raise DataError(f"{N} residual samples after the start-up for max_lag {M}; give at least {4 * M}.")
    e = e - e.mean(axis=0)
    u = u - u.mean(axis=0)
    se, su = e.std(axis=0), u.std(axis=0)
    if np.any(se == 0) or np.any(su == 0):
        raise DataError("a residual or an input is constant: its correlations are undefined.")
    l, m = e.shape[1], u.shape[1]
    auto = np.column_stack([_correlation(e[:, i], e[:, i], M)[M:] / se[i] ** 2 for i in range(l)])
    input_auto = np.column_stack([_correlation(u[:, j], u[:, j], M)[M:] / su[j] ** 2 for j in range(m)])
    cross = np.empty((2 * M + 1, l, m))
    for i in range(l):
        for j in range(m):
            cross[:, i, j] = _correlation(e[:, i], u[:, j], M) / (se[i] * su[j])
    z = stats.norm.ppf(0.5 + level / 2)
    white_stat = N * np.sum(auto[1:] ** 2, axis=0)
    cross_bound = np.empty((l, m))
    indep_stat = np.empty((l, m))
    for i in range(l):
        for j in range(m):
            spread = 1.0 + 2.0 * np.sum(auto[1:, i] * input_auto[1:, j])
            cross_bound[i, j] = z * np.sqrt(max(spread, 0.0) / N)
            P = linalg.toeplitz(input_auto[:M + 1 - first_lag, j])
            r = cross[M + first_lag:, i, j]
            indep_stat[i, j] = N * float(r @ linalg.lstsq(P, r)[0])
    return ResidualAnalysis(
        lags=np.arange(M + 1), autocorrelation=auto, cross_correlation=cross, bound=float(z / np.sqrt(N)),
        cross_bound=cross_bound, whiteness_statistic=white_stat, whiteness_p=stats.chi2.sf(white_stat, M),
        independence_statistic=indep_stat, independence_p=stats.chi2.sf(indep_stat, M + 1 - first_lag),
        level=float(level), n_samples=int(N),
    )
