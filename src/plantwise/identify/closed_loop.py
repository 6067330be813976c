"""Closed-loop subspace identification: SSARX (Jansson 2003) on the one-pass Gram factor.

Routine plant data are closed loop: the input depends on past outputs, so the
future inputs are correlated with the past noise, and the projections of
MOESP/N4SID/CVA (which treat U_f as exogenous) are biased. SSARX avoids that
by working with the Kalman *predictor* ``x+ = Abar x + Bbar u + K y``,
``y = C x + D u + e`` (``Abar = A - K C``, ``Bbar = B - K D``), whose inputs
``z = [u; y]`` are known and whose output error e is white and uncorrelated with
every past z, in open or closed loop:

1. a VARX regression of y(t) on the past window z(t-1..t-p) (and u(t) with
   feedthrough) gives the predictor's Markov parameters ``C Abar^(k-1) [Bbar, K]``
   and D;
2. the future outputs, with the effect of the future z inside the window removed
   through those parameters, are ``y~(t+j) = C Abar^j x(t) + e(t+j)``;
3. the canonical correlation analysis of ``Y~_f`` and the past gives the state
   sequence (and the order, from the canonical correlations);
4. C, D and the innovations e from ``y(t) = C x(t) + D u(t) + e(t)``, then A, B, K
   from ``x(t+1) = A x(t) + B u(t) + K e(t)``, by least squares.

Every product above is an inner product of rows of the block-Hankel data, so it
is computed from the factor L of the one-pass Gram (``L L^T = H H^T / j``), as
for MOESP: streaming, chunk sources and Dask alike (seed Sec. 2.5). Consistency
needs ``Abar^p`` negligible (a long enough past ``p = horizon``) and, when the
controller has no delay (u(t) depends on y(t)), ``feedthrough=False``.

References
----------
M. Jansson, "Subspace identification and ARX modeling", Proc. 13th IFAC SYSID, 2003.
A. Chiuso, "The role of vector autoregressive modeling in predictor-based subspace
identification", Automatica 43(6), 2007.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import linalg

from plantwise.data import as_iodata
from plantwise.errors import ModelError
from plantwise.identify.registry import register_estimator
from plantwise.identify.subspace import (
    _METHODS,
    _RANK_TOL,
    SubspaceEstimate,
    _coefficients,
    _estimate,
    _inv_sqrt_psd,
    _order,
    _residual_figures,
    _Rows,
)
from plantwise.linalg import Execution, as_execution
from plantwise.validation import check_order

__all__ = ["ssarx"]

def _lstsq_rows(target: np.ndarray, regressors: np.ndarray) -> np.ndarray:
    """Theta with ``target ~ Theta regressors`` (rows are signals, columns the L coordinates)."""
    return linalg.lstsq(regressors.T, target.T, cond=_RANK_TOL)[0].T


def _varx(y_i: np.ndarray, past: np.ndarray, u_i: np.ndarray | None, i: int, q: int, n_samples: int
          ) -> tuple[int, np.ndarray]:
    """The VARX of y(t) on z(t-1..t-p) (and u(t)) for the p in 1..i of least AIC; its lag p and coefficients.

    Coefficients are ordered as the window: z(t-p) .. z(t-1), then u(t). AIC rather than BIC, as
    Chiuso (2007) advises for the predictor's order: the truncation bias of a short VARX costs more
    than the variance of a long one (on the PI loop of ``examples/closed_loop.py``, 30 runs, median
    pole errors 0.129 / 0.027 at N = 10^3 / 10^4 with AIC, 0.132 / 0.034 with BIC, 0.138 / 0.029
    with the full window).
    """
    l = y_i.shape[0]
    best = None
    for p in range(1, i + 1):
        window = past[(i - p) * q:]
        regressors = window if u_i is None else np.vstack([window, u_i])
        theta = _lstsq_rows(y_i, regressors)
        resid = y_i - theta @ regressors
        sign, logdet = np.linalg.slogdet((resid @ resid.T) / n_samples)
        aic = n_samples * (logdet if sign > 0 else -np.inf) + 2.0 * l * regressors.shape[0]
        if best is None or aic < best[0]:
            best = (aic, p, theta)
    return best[1], best[2]


@register_estimator("ssarx", structure="order n (None: from the canonical correlations)",
                    data_forms=("iodata", "arrays", "chunks"))
def ssarx(
    data: Any,
    order: int | None = None,
    *,
    horizon: int = 20,
    method: str = "gram",
    feedthrough: bool = True,
    order_criterion: str | None = None,
    input_estimate: str = "auto",
    execution: Execution | None = None,
) -> SubspaceEstimate:
    """Identify an innovations-form state-space model from open- or closed-loop data by SSARX.

    Parameters
    ----------
    data : IOData, tuple (y, u), or a chunk source
        Input/output data, in open or closed loop; multi-experiment data are combined
        without false samples across the joins.
    order : int, optional
        Model order n (1 <= n < l * horizon); chosen from the canonical correlations if omitted.
    horizon : int, default 20
        Past window p and future horizon f (both ``horizon``); the past must be long enough for
        ``(A - K C)^p`` to be negligible.
    method : {"gram", "tsqr", "hankel"}
        How the data are compressed to L (as for :func:`plantwise.identify.subspace_id`).
    feedthrough : bool
        Estimate D. Pass False when the controller has no delay (u(t) depends on y(t)):
        then u(t) is correlated with e(t) and D = 0 is needed for consistency.
    order_criterion : {"svc", "gap"}, optional
        How to choose the order when it is not given (default "svc" on the canonical
        correlations).
    input_estimate : {"auto", "states", "regression"}
        B and D from the state regression ("states"), or refitted by the predictor-form
        regression given A, C, K (``"regression"``: consistent in closed loop, gives their
        covariance); "auto" refits for in-memory data of moderate size.
    execution : Execution, optional
        Chunk size, Dask client and progress bar of the pass over the data.

    Returns
    -------
    SubspaceEstimate
        ``model`` (A, B, C, D), ``noise`` (K and the innovation covariance), diagnostics with
        the canonical correlations between the corrected future outputs and the past.

    Raises
    ------
    InsufficientDataError
        Too few samples for the horizon.
    ModelError
        An order not below l * horizon, a horizon below 2, or an unknown option.
    DataError
        NaN or inf in the data, or a time series without inputs.

    Notes
    -----
    Seed Sec. 2.5 (subspace identification at scale; closed-loop data are the routine
    case). Jansson (2003); Chiuso (2007) for the predictor (VARX) view and the
    consistency under feedback. Cost: the MOESP pass plus O(((m + l) i)^3).

    The order criterion can over-estimate by one in closed loop with slowly varying set
    points: the VARX errors times the (predictable) future inputs leave a correlation of
    the corrected future with the past (on the PI loop of ``examples/closed_loop.py`` at
    N = 5 10^4 the third canonical correlation is 0.07-0.09, against 0.031 in open loop);
    give the order, or ``order_criterion="gap"``. The VARX's lag is chosen by AIC up to the
    horizon: on units whose noise is small beside their inputs' variation (the demo's
    controlled headers) the full-window VARX is ill-determined along the unit's own equation,
    and its Markov parameters' errors, times the future inputs, biased the integrating pole
    of a house header to 0.98 at 3 10^4 samples (1.0003 with the chosen lag).

    Examples
    --------
    A first-order plant under proportional feedback with a one-sample delay:

    >>> import numpy as np
    >>> from plantwise.data import IOData
    >>> from plantwise.identify import ssarx
    >>> rng = np.random.default_rng(0)
    >>> N = 20000
    >>> r, e = rng.standard_normal(N), 0.5 * rng.standard_normal(N)
    >>> x, y, u = 0.0, np.zeros(N), np.zeros(N)
    >>> for t in range(N):
    ...     y[t] = x + e[t]
    ...     u[t] = r[t] - 0.5 * (y[t - 1] if t else 0.0)
    ...     x = 0.9 * x + 0.5 * u[t] + 0.3 * e[t]
    >>> fit = ssarx(IOData(y, u), 1, horizon=10, feedthrough=False)
    >>> round(float(fit.model.poles()[0].real), 2)
    0.9
    """
    if method not in _METHODS:
        raise ModelError(f"method must be one of {_METHODS}; got {method!r}.")
    if input_estimate not in ("auto", "states", "regression"):
        raise ModelError(f"input_estimate must be 'auto', 'states' or 'regression'; got {input_estimate!r}.")
    i = check_order(horizon, "horizon", 1)
    if i < 2:
        raise ModelError("ssarx needs horizon >= 2 (a past window and a future horizon of at least 2 samples).")
    if isinstance(data, tuple):
        data = as_iodata(data)
    L, j, m, l, input_names, output_names = _coefficients(data, i, method, as_execution(execution))
    if order is not None:
        order = check_order(order, "order", 1)
        if order >= l * i:
            raise ModelError(f"order {order} must be below l * horizon = {l * i}; use a longer horizon.")
    rows = _Rows(L, m, l, i, j)
    q = m + l
    past = L[: i * q]  # z(t-i .. t-1) for the sample t of block row i
    u_i, y_i = rows.take("u", i, i + 1), rows.take("y", i, i + 1)
    # 1. VARX: y(t) on the past window (and u(t)): the predictor's Markov parameters, up to the lag
    # that Akaike's criterion chooses (lags beyond it are zero): with small noise,
    # long VARX fits are ill-determined along the unit's own equation, and their Markov parameters'
    # errors, times the future inputs, would swamp the corrected future.
    lags, theta = _varx(y_i, past, u_i if feedthrough else None, i, q, j)
    D_varx = theta[:, lags * q:] if feedthrough else np.zeros((l, m))
    markov = [theta[:, (lags - k) * q:(lags - k + 1) * q] if k <= lags else np.zeros((l, q))
              for k in range(1, i + 1)]  # lag k: C Abar^(k-1) [Bbar K]
    # 2. Future outputs with the future z inside the window removed.
    corrected = []
    for h in range(i):
        yh = rows.take("y", i + h, i + h + 1) - D_varx @ rows.take("u", i + h, i + h + 1)
        for k in range(1, h + 1):
            yh = yh - markov[k - 1] @ L[(i + h - k) * q:(i + h - k + 1) * q]
        corrected.append(yh)
    Yf = np.vstack(corrected)
    # 3. Canonical correlations of the corrected future and the past: the state sequence.
    Wy = _inv_sqrt_psd(Yf @ Yf.T, "the corrected future outputs are (nearly) collinear")[0]
    Wp = _inv_sqrt_psd(past @ past.T, "the past inputs and outputs are (nearly) collinear")[0]
    _, s, Vt = linalg.svd(Wy @ (Yf @ past.T) @ Wp)
    s = np.minimum(s, 1.0)
    n = _order(order, order_criterion, s, s, j, m, l, i)
    state_map = Vt[:n] @ Wp
    X_i, X_next = state_map @ past, state_map @ L[q:(i + 1) * q]
    # 4. C, D and the innovations; then A, B, K.
    CD = _lstsq_rows(y_i, np.vstack([X_i, u_i]) if feedthrough else X_i)
    C = CD[:, :n]
    D = CD[:, n:] if feedthrough else np.zeros((l, m))
    e = y_i - C @ X_i - D @ u_i
    ABK = _lstsq_rows(X_next, np.vstack([X_i, u_i, e]))
    A, B, K = ABK[:, :n], ABK[:, n:n + m], ABK[:, n + m:]
    noise = e @ e.T
    options = {"order": n, "horizon": i, "weighting": "ssarx", "method": method, "stable": False,
               "feedthrough": feedthrough, "stochastic": True, "order_criterion": order_criterion,
               "input_estimate": input_estimate}
    return _estimate(data, rows, (A, B, C, D), K, (noise + noise.T) / 2,
                     "moesp" if input_estimate == "states" else input_estimate, options,
                     (input_names, output_names),
                     {"singular_values": s, "observability": None, "canonical_correlations": s},
                     _residual_figures(rows, noise))
