"""Least-squares estimation of ARX and FIR models with parameter covariance.

For each output, the MISO model ``A(q) y = sum_j B_j(q) u_j(t - nk_j) + e`` is
linear in theta, ``y(t) = phi(t)^T theta + e(t)``, so theta is the least-squares
solution and, for white Gaussian e, theta_hat ~ N(theta, s^2 (Phi^T Phi)^-1)
(Ljung 1999, Sec. 7.3 and 9.2; seed Sec. 2.2 for the normalized covariance P).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import linalg

from plantwise.data import IOData, as_iodata
from plantwise.errors import DataError, ExcitationError, InsufficientDataError
from plantwise.models.polynomial import ARX, FIR, nrmse_fit
from plantwise.models.provenance import Provenance
from plantwise.validation import check_order, check_orders_per_input

__all__ = ["arx", "fir", "arx_regressor", "information_criteria"]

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


def information_criteria(loss: float, n_samples: int, n_params: int) -> tuple[float, float]:
    """Akaike's FPE and raw AIC for a scalar output (Ljung 1999, Sec. 16.4).

    ``FPE = V (1 + d/N) / (1 - d/N)`` and
    ``AIC = N log V + 2 d + N (log(2 pi) + 1)``, as MATLAB's ``fpe`` and ``aic``.
    """
    ratio = n_params / n_samples
    fpe = loss * (1 + ratio) / (1 - ratio) if ratio < 1 else float("inf")
    aic = n_samples * np.log(loss) + 2 * n_params + n_samples * (np.log(2 * np.pi) + 1)
    return float(fpe), float(aic)


def arx(
    data: IOData | tuple[Any, Any],
    na: int,
    nb: int | Sequence[int],
    nk: int | Sequence[int] = 1,
    output: str | int | None = None,
) -> ARX | tuple[ARX, ...]:
    """Estimate an ARX model by least squares, with the parameter covariance.

    Parameters
    ----------
    data : IOData or tuple (y, u)
        Estimation data; multi-experiment data are used together without
        regressors crossing experiment boundaries.
    na : int
        Order of A(q).
    nb : int or sequence of int
        Number of B coefficients per input.
    nk : int or sequence of int, default 1
        Delay per input in samples (0: direct feedthrough).
    output : str or int, optional
        Output to model. By default every output gets its own MISO model.

    Returns
    -------
    ARX or tuple of ARX
        One model per output (a single model when the data have one output or
        ``output`` is given), carrying ``normalized_covariance`` P, the noise
        variance s^2 = ||e||^2 / (N - d) and a :class:`Provenance`.

    Raises
    ------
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
    O(N d^2) with d = na + sum(nb). See Ljung (1999), Sec. 7.3 and 9.2.

    Examples
    --------
    >>> import numpy as np
    >>> from plantwise.data import IOData, as_iodata
    >>> from plantwise.identify import arx
    >>> from plantwise.models import ARX
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(2000)
    >>> true = ARX(a=[1, -0.8], b=[[0.5]], nk=1)
    >>> y = true.simulate(u[:, None], e=0.1 * rng.standard_normal(2000))
    >>> model = arx(IOData(y, u), na=1, nb=1, nk=1)
    >>> np.round(model.parameters, 2)
    array([-0.8,  0.5])
    """
    data = as_iodata(data)
    m = data.n_inputs
    na = check_order(na, "na", 0)
    nb_t = check_orders_per_input(nb, m, "nb", 0)
    nk_t = check_orders_per_input(nk, m, "nk", 0)
    if output is None:
        outputs = list(range(data.n_outputs))
    else:
        outputs = [_output_index(data, output)]
    models = tuple(_arx_miso(data, k, na, nb_t, nk_t) for k in outputs)
    return models[0] if len(models) == 1 else models


def fir(
    data: IOData | tuple[Any, Any],
    nb: int | Sequence[int],
    nk: int | Sequence[int] = 1,
    output: str | int | None = None,
) -> FIR | tuple[FIR, ...]:
    """Estimate an FIR model by least squares; :func:`arx` with ``na = 0``."""
    models = arx(data, 0, nb, nk, output)
    if isinstance(models, tuple):
        return tuple(_as_fir(m) for m in models)
    return _as_fir(models)


def _as_fir(model: ARX) -> FIR:
    prov = model.provenance
    return FIR(
        b=model.b, nk=model.nk, Ts=model.Ts, noise_variance=model.noise_variance,
        covariance=model.normalized_covariance, input_names=model.input_names,
        output_name=model.output_name,
        provenance=Provenance(**{**prov.to_dict(), "method": "fir", "sources": ()}),
    )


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
    data: IOData, k: int, na: int, nb: tuple[int, ...], nk: tuple[int, ...]
) -> ARX:
    blocks = [arx_regressor(exp.y[:, k], exp.u, na, nb, nk) for exp in data.experiments]
    phi = np.vstack([b[0] for b in blocks])
    target = np.concatenate([b[1] for b in blocks])
    n_rows, d = phi.shape
    if n_rows <= d:
        raise InsufficientDataError(
            f"{n_rows} equations for {d} parameters (na={na}, nb={list(nb)}, nk={list(nk)}); "
            "an ARX estimate needs more samples than parameters, and many more for a useful covariance."
        )
    names = ARX(a=np.r_[1.0, np.zeros(na)], b=[np.zeros(b) for b in nb], nk=nk,
                input_names=data.input_names).parameter_names
    q, r = linalg.qr(phi, mode="economic")
    _check_excitation(phi, r, names)
    theta = linalg.solve_triangular(r, q.T @ target)
    r_inv = linalg.solve_triangular(r, np.eye(d))
    p_norm = r_inv @ r_inv.T
    residual = target - phi @ theta
    ssr = float(residual @ residual)
    loss = ssr / n_rows
    fpe, aic = information_criteria(loss, n_rows, d)
    provenance = Provenance(
        method="arx",
        options={"na": na, "nb": list(nb), "nk": list(nk), "output": data.output_names[k]},
        data_fingerprint=data.fingerprint(),
        n_samples=n_rows,
        loss=loss,
        fit_percent=nrmse_fit(target, phi @ theta),
        fpe=fpe,
        aic=aic,
    )
    polys_a = np.r_[1.0, theta[:na]]
    splits = np.cumsum([na, *nb])
    polys_b = [theta[splits[j] : splits[j + 1]] for j in range(len(nb))]
    return ARX(
        a=polys_a, b=polys_b, nk=nk, Ts=data.Ts, noise_variance=ssr / (n_rows - d),
        covariance=(p_norm + p_norm.T) / 2, input_names=data.input_names,
        output_name=data.output_names[k], provenance=provenance,
    )


def _check_excitation(phi: np.ndarray, r: np.ndarray, names: Sequence[str]) -> None:
    """Raise ExcitationError naming the parameters a rank-deficient regressor cannot separate.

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
            "from these data. Excite the inputs more richly (e.g. a PRBS), use lower orders, "
            "or detrend a constant input."
        )
