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

from plantwise.data import IOData
from plantwise.data.sources import as_chunk_source
from plantwise.errors import ModelError
from plantwise.linalg import as_execution
from plantwise.linalg.kalman import innovations
from plantwise.models.estimate import Estimate, NoiseDescription, ParameterCovariance
from plantwise.models.provenance import Provenance

__all__ = ["make_estimate", "information_criteria", "json_safe", "state_space_figures"]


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

    Parameters
    ----------
    value : object
        Options of an estimator (mappings, sequences, arrays, numbers, priors, ...).

    Returns
    -------
    object
        The same structure of dicts, lists, numbers, strings and None. Objects with a
        ``describe()`` method (priors) are replaced by its result; any other object by its
        ``repr``, so that provenance never holds a live object.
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


def state_space_figures(data: Any, model: Any, K: Any = None, execution: Any = None) -> dict[str, Any]:
    """The residual figures of a state-space estimate, as keywords for :func:`make_estimate`.

    The residuals are the one-step prediction errors of the Kalman predictor
    ``x+ = (A - K C) x + (B - K D) u + K y`` (Ljung 1999, Sec. 4.3), or the simulation errors
    ``y - G u`` without K, from a zero state at the start of every experiment.

    Parameters
    ----------
    data : IOData or chunk source
        The estimation data.
    model : StateSpace
        The estimated deterministic part (A, B, C, D).
    K : ndarray (n, l), optional
        Kalman gain; None gives the simulation errors.
    execution : Execution, optional
        Chunk size and progress bar for a chunk source.

    Returns
    -------
    dict
        In memory: ``residuals`` and ``targets`` per experiment. For a chunk source: ``n_samples``,
        ``loss``, ``fit_percent`` and ``n_outputs`` from one more serial pass over it, running the
        predictor chunk by chunk (its state carried over) and accumulating ``E^T E`` and the
        outputs' mean and centred sum of squares (the pairwise update of Chan, Golub & LeVeque
        1983), so the figures equal the in-memory ones up to rounding.
    """
    A, B, C, D = (np.asarray(M, dtype=float) for M in (model.A, model.B, model.C, model.D))
    K = np.zeros((A.shape[0], C.shape[0])) if K is None else np.asarray(K, dtype=float)
    if isinstance(data, IOData):
        experiments = data.experiments
        return {"residuals": [innovations(A, B, C, D, K, exp.u, exp.y)[0] for exp in experiments],
                "targets": [exp.y for exp in experiments]}
    execution = as_execution(execution)
    source = as_chunk_source(data, execution.chunk_size, progress=execution.progress)
    l = C.shape[0]
    gram = np.zeros((l, l))
    count, mean, m2 = 0, np.zeros(l), np.zeros(l)
    for exp in source.experiments:
        x = None
        for u, y in exp.chunks(source.chunk_size):
            e, x = innovations(A, B, C, D, K, u, y, x)
            gram += e.T @ e
            k, chunk_mean = y.shape[0], y.mean(axis=0)
            delta, total = chunk_mean - mean, count + k
            m2 += ((y - chunk_mean) ** 2).sum(axis=0) + delta**2 * count * k / total
            mean += delta * k / total
            count = total
    loss = float(gram[0, 0] / count) if l == 1 else float(np.linalg.det(gram / count))
    with np.errstate(divide="ignore", invalid="ignore"):
        fits = 100.0 * (1.0 - np.sqrt(np.diag(gram)) / np.sqrt(m2))
    return {"n_samples": count, "loss": loss, "fit_percent": float(np.mean(fits)), "n_outputs": l}


def _excitation(data: Any) -> dict[str, Any] | None:
    """The input spectrum of in-memory estimation data (none for time series and chunk sources)."""
    from plantwise.data import IOData
    from plantwise.data.spectrum import excitation_spectrum

    if not isinstance(data, IOData) or data.n_inputs == 0:
        return None
    return excitation_spectrum([exp.u for exp in data.experiments], data.Ts or 1.0).to_dict()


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
        sources=tuple(json_safe(dict(s)) for s in sources), excitation=_excitation(data),
    )
    if isinstance(covariance, tuple):
        covariance = ParameterCovariance(*covariance)
    return cls(
        model=model.with_provenance(provenance), covariance=covariance,
        noise=NoiseDescription() if noise is None else noise, provenance=provenance,
        diagnostics={} if diagnostics is None else diagnostics, **fields,
    )
