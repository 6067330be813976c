"""One function that every estimator ends with: :func:`make_estimate` fills the provenance.

The loss, fit and information criteria follow Ljung (1999), Sec. 16.4, and MATLAB's
System Identification Toolbox (``fpe``, ``aic``, ``Report.Fit``): for l outputs and
residuals E (N x l), ``V = det(E^T E / N)``, ``FPE = V (1 + d/N) / (1 - d/N)`` and
``AIC = N log V + 2 d + N l (log(2 pi) + 1)``; the fit is the mean over outputs of the
NRMSE fit ``100 (1 - ||y - y_hat|| / ||y - mean(y)||)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from plantwise.errors import ModelError
from plantwise.models.estimate import Estimate, NoiseDescription, ParameterCovariance
from plantwise.models.provenance import Provenance

__all__ = ["make_estimate", "information_criteria", "json_safe"]


def information_criteria(loss: float, n_samples: int, n_params: int, n_outputs: int = 1) -> tuple[float, float]:
    """Akaike's FPE and raw AIC (Ljung 1999, Sec. 16.4), as MATLAB's ``fpe`` and ``aic``.

    Parameters
    ----------
    loss : float
        ``V = det(E^T E / N)`` (for one output, the mean squared residual).
    n_samples : int
        Number N of residual rows.
    n_params : int
        Number d of estimated parameters.
    n_outputs : int, default 1
        Number l of outputs.

    Returns
    -------
    fpe, aic : float
        ``FPE = V (1 + d/N) / (1 - d/N)`` (inf when d >= N) and
        ``AIC = N log V + 2 d + N l (log(2 pi) + 1)``.

    Examples
    --------
    >>> fpe, aic = information_criteria(0.01, 1000, 2)
    >>> round(fpe, 6)
    0.01004
    """
    ratio = n_params / n_samples
    fpe = loss * (1 + ratio) / (1 - ratio) if ratio < 1 else float("inf")
    with np.errstate(divide="ignore"):
        aic = n_samples * np.log(loss) + 2 * n_params + n_samples * n_outputs * (np.log(2 * np.pi) + 1)
    return float(fpe), float(aic)


def json_safe(value: Any) -> Any:
    """``value`` with arrays, tuples and NumPy scalars turned into JSON-safe lists and numbers.

    Objects with a ``describe()`` method (priors) are replaced by its result; any other object
    by its ``repr``, so that provenance never holds a live object.
    """
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if hasattr(value, "describe"):
        return json_safe(value.describe())
    return repr(value)


def _fingerprint(data: Any) -> str | None:
    fingerprint = getattr(data, "fingerprint", None)
    return fingerprint() if callable(fingerprint) else None


def _loss_and_fit(residuals: Sequence[np.ndarray], targets: Sequence[np.ndarray]) -> tuple[int, int, float, float]:
    E = np.vstack([np.asarray(e, dtype=float).reshape(len(e), -1) for e in residuals])
    Y = np.vstack([np.asarray(y, dtype=float).reshape(len(y), -1) for y in targets])
    if E.shape != Y.shape:
        raise ModelError(f"residuals of shape {E.shape} do not match targets of shape {Y.shape}.")
    n, l = E.shape
    gram = E.T @ E / n
    loss = float(gram[0, 0]) if l == 1 else float(np.linalg.det(gram))
    centred = np.linalg.norm(Y - Y.mean(axis=0), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        fits = 100.0 * (1.0 - np.linalg.norm(E, axis=0) / centred)
    return n, l, loss, float(np.mean(fits))


def make_estimate(
    method: str,
    options: Mapping[str, Any],
    data: Any,
    model: Any,
    *,
    n_params: int,
    residuals: Sequence[np.ndarray] | None = None,
    targets: Sequence[np.ndarray] | None = None,
    n_samples: int | None = None,
    loss: float | None = None,
    fit_percent: float | None = None,
    n_outputs: int | None = None,
    covariance: ParameterCovariance | tuple[np.ndarray, Sequence[str]] | None = None,
    noise: NoiseDescription | None = None,
    diagnostics: Mapping[str, Any] | None = None,
    sources: Sequence[Mapping[str, Any]] = (),
    cls: type[Estimate] = Estimate,
    **fields: Any,
) -> Estimate:
    """Build the estimate of ``method``: fill its provenance and put it on the model.

    Parameters
    ----------
    method : str
        The estimator's registered name (``"arx"``, ``"moesp"``, ``"greyest"``, ...).
    options : mapping
        The estimator's structure and options, stored JSON-safe (:func:`json_safe`).
    data : IOData, chunk source or None
        The estimation data; its ``fingerprint()`` is recorded.
    model : model of :mod:`plantwise.models`
        The estimated model; it is returned with this provenance (``with_provenance``).
    n_params : int
        Number d of estimated parameters, for FPE and AIC.
    residuals, targets : sequence of ndarray (N_k, l), optional
        Per experiment, the residuals the method minimized (one-step prediction errors, or
        simulation errors for output-error methods) and the measured outputs they belong to.
        Give these, or ``n_samples``, ``loss`` and ``fit_percent`` directly (streaming methods
        that never hold the data).
    n_samples, loss, fit_percent : optional
        The figures directly, when ``residuals`` are not given.
    n_outputs : int, optional
        Number l of outputs, needed for the AIC with direct figures (default 1).
    covariance : ParameterCovariance or (matrix, names), optional
        Covariance of the estimated parameters.
    noise : NoiseDescription, optional
        Kalman gain and innovation covariance, or noise model.
    diagnostics : mapping, optional
        Method-specific findings (singular values, posterior, starts).
    sources : sequence of mapping
        For merged models, what went in.
    cls : type, default Estimate
        A documented subclass of :class:`Estimate` that takes ``**fields`` as well.

    Returns
    -------
    Estimate
        With ``provenance.method``, ``options``, ``data_fingerprint``, ``n_samples``,
        ``loss``, ``fit_percent``, ``fpe`` and ``aic`` filled.
    """
    if residuals is not None:
        if targets is None:
            raise ModelError("make_estimate needs the targets that the residuals belong to.")
        n, l, loss, fit_percent = _loss_and_fit(residuals, targets)
    else:
        if n_samples is None or loss is None or fit_percent is None:
            raise ModelError("make_estimate needs residuals and targets, or n_samples, loss and fit_percent.")
        n, l = int(n_samples), int(n_outputs or 1)
    fpe, aic = information_criteria(loss, n, n_params, l)
    provenance = Provenance(
        method=method, options=json_safe(dict(options)), data_fingerprint=_fingerprint(data), n_samples=n,
        loss=float(loss), fit_percent=float(fit_percent), fpe=fpe, aic=aic,
        sources=tuple(json_safe(dict(s)) for s in sources),
    )
    if isinstance(covariance, tuple):
        covariance = ParameterCovariance(*covariance)
    return cls(
        model=model.with_provenance(provenance), covariance=covariance,
        noise=NoiseDescription() if noise is None else noise, provenance=provenance,
        diagnostics={} if diagnostics is None else diagnostics, **fields,
    )
