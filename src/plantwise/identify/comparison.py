"""Comparing a model with measured data: the relative error of Van Overschee & De Moor.

The book's application chapter (Van Overschee & De Moor 1996, Sec. 6.1, eq. 6.5)
scores a model on one whole record by the relative error in percent of its
simulated outputs (from the inputs) or its one-step predictions (the Kalman
predictor, from the inputs and past outputs), per output, clipped at 100. The
initial state is fitted by least squares on the first 3n samples of the record,
and the identification and validation parts are scored against the power of the
whole record.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import linalg

from plantwise.data import IOData
from plantwise.errors import DataError, ModelError
from plantwise.linalg.kalman import predictor, simulate
from plantwise.models import StateSpace

__all__ = ["relative_error"]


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
    model : StateSpace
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
    if not isinstance(model, StateSpace) or model.Ts is None:
        raise ModelError("relative_error needs a discrete-time StateSpace model.")
    if not isinstance(data, IOData) or data.n_experiments != 1:
        raise DataError("relative_error needs one experiment (IOData with one record).")
    A, B, C, D = (np.asarray(M.toarray() if hasattr(M, "toarray") else M, dtype=float)
                  for M in (model.A, model.B, model.C, model.D))
    n, l = A.shape[0], C.shape[0]
    if data.n_inputs != B.shape[1] or data.n_outputs != l:
        raise DataError(f"the data have {data.n_inputs} inputs and {data.n_outputs} outputs; "
                        f"the model {B.shape[1]} and {l}.")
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
        O = [H]
        for _ in range(N0 - 1):
            O.append(O[-1] @ F)
        x0 = linalg.lstsq(np.vstack(O), (y[:N0] - free).reshape(-1))[0]
    y_hat = simulate(F, G, H, J, v, x0)[0]
    power = np.sum(y * y, axis=0)
    if np.any(power == 0):
        raise DataError("an output is zero throughout the record; its relative error is undefined.")
    error = np.sum((y[start:stop] - y_hat[start:stop]) ** 2, axis=0)
    return np.minimum(100.0, 100.0 * np.sqrt(error / power))
