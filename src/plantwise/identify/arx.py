"""Least-squares estimation of ARX and FIR models with parameter covariance.

For each output, the MISO model ``A(q) y = sum_j B_j(q) u_j(t - nk_j) + e`` is
linear in theta, ``y(t) = phi(t)^T theta + e(t)``, so theta is the least-squares
solution and, for white Gaussian e, theta_hat ~ N(theta, s^2 (Phi^T Phi)^-1)
(Ljung 1999, Sec. 7.3 and 9.2; seed Sec. 2.2 for the normalized covariance P).
Both estimators return an :class:`plantwise.models.Estimate` per output, made by
:func:`plantwise.identify.make_estimate`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy import linalg

from plantwise.data import IOData, as_iodata
from plantwise.data.diagnose import rank_deficiency_causes
from plantwise.errors import DataError, ExcitationError, InsufficientDataError, StructureError
from plantwise.identify.estimate import make_estimate
from plantwise.identify.registry import register_estimator
from plantwise.models.estimate import Estimate, NoiseDescription
from plantwise.models.polynomial import ARX, FIR
from plantwise.validation import check_order, check_orders_per_input

__all__ = ["arx", "fir", "arx_regressor"]

_RCOND = 1e-10


def arx_regressor(
    y: np.ndarray, u: np.ndarray, na: int, nb: Sequence[int], nk: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Regressor matrix Phi and target vector of one experiment.

    Row t holds ``[-y(t-1) .. -y(t-na), u_j(t-nk_j) .. u_j(t-nk_j-nb_j+1) for each j]``
    for t from ``max(na, nk_j + nb_j - 1)`` on, so that every lag lies inside the
    experiment.

    Parameters
    ----------
    y : ndarray, shape (N,)
    u : ndarray, shape (N, m)
    na : int
    nb, nk : sequence of int, one per input

    Returns
    -------
    phi : ndarray, shape (N - t0, na + sum(nb))
    target : ndarray, shape (N - t0,)
    """
    lags = [na] + [k + b - 1 for k, b in zip(nk, nb) if b > 0]
    t0 = max(lags)
    n = y.shape[0]
    rows = n - t0
    if rows <= 0:
        raise InsufficientDataError(
            f"an experiment of {n} samples is too short for the largest lag {t0}; "
            "use more data or lower orders."
        )
    cols = [-y[t0 - i : n - i] for i in range(1, na + 1)]
    for j, (k, b) in enumerate(zip(nk, nb)):
        cols += [u[t0 - k - i : n - k - i, j] for i in range(b)]
    phi = np.column_stack(cols) if cols else np.zeros((rows, 0))
    return phi, y[t0:].copy()


def _arx_orders(orders: Any, m: int) -> tuple[int, tuple[int, ...], tuple[int, ...]]:
    """(na, nb, nk) from a tuple ``(na, nb[, nk])`` or a mapping ``{"na", "nb"[, "nk"]}``."""
    if isinstance(orders, Mapping):
        unknown = sorted(set(orders) - {"na", "nb", "nk"})
        if unknown or not {"na", "nb"} <= set(orders):
            raise StructureError(
                f"ARX orders need the keys 'na' and 'nb' (and optionally 'nk'); got {sorted(orders)}."
            )
        na, nb, nk = orders["na"], orders["nb"], orders.get("nk", 1)
    elif isinstance(orders, (tuple, list)) and len(orders) in (2, 3):
        na, nb, nk = (*orders, 1) if len(orders) == 2 else orders
    else:
        raise StructureError(
            f"ARX orders must be (na, nb, nk), (na, nb) or a mapping {{'na': .., 'nb': .., 'nk': ..}}; got {orders!r}."
        )
    return check_order(na, "na", 0), check_orders_per_input(nb, m, "nb", 0), check_orders_per_input(nk, m, "nk", 0)


def _fir_orders(orders: Any, m: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(nb, nk) from ``nb`` or ``(nb, nk)``; nb may itself be one value per input."""
    if isinstance(orders, tuple) and len(orders) == 2:
        nb, nk = orders
    else:
        nb, nk = orders, 1
    return check_orders_per_input(nb, m, "nb", 0), check_orders_per_input(nk, m, "nk", 0)


@register_estimator("arx", structure="orders (na, nb, nk) or {'na', 'nb', 'nk'}")
def arx(
    data: IOData | tuple[Any, Any],
    orders: tuple[Any, ...] | Mapping[str, Any],
    *,
    output: str | int | None = None,
) -> Estimate | tuple[Estimate, ...]:
    """Estimate an ARX model by least squares, with the parameter covariance.

    Parameters
    ----------
    data : IOData or tuple (y, u)
        Estimation data; multi-experiment data are used together without
        regressors crossing experiment boundaries.
    orders : tuple (na, nb, nk) or (na, nb), or mapping {"na", "nb", "nk"}
        As MATLAB's ``arx(data, [na nb nk])``: the order na of A(q), the number of
        B coefficients per input (an int or one per input) and the delay per input in
        samples (default 1; 0 is direct feedthrough).
    output : str or int, optional
        Output to model. By default every output gets its own MISO model.

    Returns
    -------
    Estimate or tuple of Estimate
        One estimate per output (a single one when the data have one output or
        ``output`` is given). ``model`` is the :class:`plantwise.models.ARX`, carrying
        the normalized covariance P and the noise variance s^2 = ||e||^2 / (N - d);
        ``covariance`` is s^2 P with the model's ``parameter_names``; ``noise.covariance``
        is s^2 (the noise model 1/A(q) is the model's own); ``provenance`` has the loss,
        fit, FPE and AIC of the one-step residuals.

    Raises
    ------
    StructureError
        If ``orders`` is not of one of the forms above, or nb/nk have the wrong length.
    InsufficientDataError
        If there are not more equations than parameters.
    ExcitationError
        If the regressor is rank deficient (an input that does not vary, or
        orders larger than the excitation supports); the message names the
        parameters that cannot be told apart.

    Notes
    -----
    The normal equations are never formed: theta = R^-1 Q^T y from the QR
    factorization of the stacked regressor, and P = R^-1 R^-T. Cost
    O(N d^2) with d = na + sum(nb). See Ljung (1999), Sec. 7.3 and 9.2;
    seed Sec. 2.2 for the normalized covariance P that merging uses.

    Examples
    --------
    >>> import numpy as np
    >>> from plantwise.data import IOData
    >>> from plantwise.identify import arx
    >>> from plantwise.models import ARX
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(2000)
    >>> true = ARX(a=[1, -0.8], b=[[0.5]], nk=1)
    >>> y = true.simulate(u[:, None], e=0.1 * rng.standard_normal(2000))
    >>> fit = arx(IOData(y, u), (1, 1, 1))
    >>> np.round(fit.model.parameters, 2)
    array([-0.8,  0.5])
    >>> fit.covariance.names
    ('a1', 'b[u0]1')
    """
    data = as_iodata(data)
    na, nb, nk = _arx_orders(orders, data.n_inputs)
    return _estimates("arx", data, na, nb, nk, output)


@register_estimator("fir", structure="orders nb or (nb, nk)")
def fir(
    data: IOData | tuple[Any, Any],
    orders: int | Sequence[int] | tuple[Any, Any],
    *,
    output: str | int | None = None,
) -> Estimate | tuple[Estimate, ...]:
    """Estimate an FIR model by least squares: :func:`arx` with ``na = 0``.

    Parameters
    ----------
    data : IOData or tuple (y, u)
        Estimation data.
    orders : int, list of int, or tuple (nb, nk)
        Number of impulse-response coefficients (an int, or a list with one per input),
        or a pair ``(nb, nk)`` with the delays as well (default 1). A tuple of two is
        always ``(nb, nk)``; give per-input coefficient counts as a list.
    output : str or int, optional
        Output to model; every output by default.

    Returns
    -------
    Estimate or tuple of Estimate
        As for :func:`arx`, with a :class:`plantwise.models.FIR` model and method ``"fir"``.

    Raises
    ------
    StructureError, InsufficientDataError, ExcitationError
        As for :func:`arx`.

    Examples
    --------
    >>> import numpy as np
    >>> u = np.random.default_rng(1).standard_normal(500)
    >>> y = np.r_[0.0, 0.5 * u[:-1]] + np.r_[0.0, 0.0, 0.2 * u[:-2]]
    >>> np.round(fir((y, u), (2, 1)).model.parameters, 6)
    array([0.5, 0.2])
    """
    data = as_iodata(data)
    nb, nk = _fir_orders(orders, data.n_inputs)
    return _estimates("fir", data, 0, nb, nk, output)


def _estimates(method: str, data: IOData, na: int, nb: tuple[int, ...], nk: tuple[int, ...],
               output: str | int | None) -> Estimate | tuple[Estimate, ...]:
    outputs = list(range(data.n_outputs)) if output is None else [_output_index(data, output)]
    estimates = tuple(_arx_miso(method, data, k, na, nb, nk) for k in outputs)
    return estimates[0] if len(estimates) == 1 else estimates


def _output_index(data: IOData, output: str | int) -> int:
    if isinstance(output, str):
        if output not in data.output_names:
            raise DataError(f"unknown output {output!r}; the data have {list(data.output_names)}.")
        return data.output_names.index(output)
    index = check_order(output, "output", 0)
    if index >= data.n_outputs:
        raise DataError(f"output index {index} out of range: the data have {data.n_outputs} outputs.")
    return index


def _arx_miso(
    method: str, data: IOData, k: int, na: int, nb: tuple[int, ...], nk: tuple[int, ...]
) -> Estimate:
    blocks = [arx_regressor(exp.y[:, k], exp.u, na, nb, nk) for exp in data.experiments]
    phi = np.vstack([b[0] for b in blocks])
    target = np.concatenate([b[1] for b in blocks])
    n_rows, d = phi.shape
    if d == 0:
        advice = "give some nb >= 1 (a FIR model needs an input)" if method == "fir" else (
            "a time series (no inputs) needs na >= 1" if not nb else "give na >= 1 or some nb >= 1")
        raise StructureError(f"the {method.upper()} structure has no parameters (na={na}, nb={list(nb)}): {advice}.")
    if n_rows <= d:
        raise InsufficientDataError(
            f"{n_rows} equations for {d} parameters (na={na}, nb={list(nb)}, nk={list(nk)}); "
            "an ARX estimate needs more samples than parameters, and many more for a useful covariance."
        )
    names = ARX(a=np.r_[1.0, np.zeros(na)], b=[np.zeros(b) for b in nb], nk=nk,
                input_names=data.input_names).parameter_names
    q, r = linalg.qr(phi, mode="economic")
    _check_excitation(phi, r, names, data)
    theta = linalg.solve_triangular(r, q.T @ target)
    r_inv = linalg.solve_triangular(r, np.eye(d))
    p_norm = r_inv @ r_inv.T
    residual = target - phi @ theta
    s2 = float(residual @ residual) / (n_rows - d)
    splits = np.cumsum([na, *nb])
    polys_b = [theta[splits[j] : splits[j + 1]] for j in range(len(nb))]
    common = {"nk": nk, "Ts": data.Ts, "noise_variance": s2, "covariance": (p_norm + p_norm.T) / 2,
              "input_names": data.input_names, "output_names": [data.output_names[k]]}
    model = FIR(b=polys_b, **common) if method == "fir" else ARX(a=np.r_[1.0, theta[:na]], b=polys_b, **common)
    options = {"na": na, "nb": list(nb), "nk": list(nk), "output": data.output_names[k]}
    return make_estimate(
        method, options, data, model, n_params=d, residuals=[residual], targets=[target],
        covariance=(model.covariance, model.parameter_names), noise=NoiseDescription(covariance=[[s2]]),
    )


def _check_excitation(phi: np.ndarray, r: np.ndarray, names: Sequence[str], data: IOData) -> None:
    """Raise ExcitationError naming the parameters a rank-deficient regressor cannot separate,
    and the likely cause in ``data`` (an outlier, an input fed by the unit's own output).

    ``r`` is the triangular factor of ``phi``; column scaling commutes with QR, so
    the conditioning of the column-normalized regressor is that of ``r / scale``.
    """
    scale = np.linalg.norm(phi, axis=0)
    dead = [names[i] for i in np.flatnonzero(scale == 0)]
    if dead:
        raise ExcitationError(
            f"the regressor columns of {dead} are identically zero: the data do not excite "
            "those parameters (an input that is zero, or too short a record); excite the input "
            "or remove it from the model."
        )
    _, sv, vt = np.linalg.svd(r / scale)
    if sv[-1] < _RCOND * sv[0]:
        involved = np.abs(vt[-1]) > 0.1
        raise ExcitationError(
            f"the regressor is rank deficient (condition number {sv[0] / max(sv[-1], 1e-300):.2e}): "
            f"the parameters {[n for n, i in zip(names, involved) if i]} cannot be told apart "
            "from these data." + (rank_deficiency_causes(data) or " Excite the inputs more richly (e.g. a PRBS), "
                                  "use lower orders, or detrend a constant input.")
        )
