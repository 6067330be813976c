"""Is there feedback in the data? A test of whether the inputs depend on past outputs.

Routine plant data are mostly closed-loop, and an estimator that is consistent only in open
loop (output-error, MOESP, N4SID, CVA) is biased on them. :func:`feedback_test` asks, per
input, whether the outputs' past helps to predict the input beyond the inputs' own past (a
Granger test, the question MATLAB's ``feedback`` answers from the impulse response of y to u):
the least-squares regression of ``u_j(t)`` on ``u(t-1..t-3n)`` and a constant is compared with
the one that adds ``y(t-1..t-n)``, by the F statistic

    F = ((RSS_0 - RSS_1) / q) / (RSS_1 / (N - k)),   q = n * p,

which under "no feedback" (u independent of the output noise's past) and Gaussian residuals is
F(q, N - k) distributed; asymptotically the level holds for any noise. A unit has feedback
when some input's p-value is below ``alpha / m`` (Bonferroni over its m inputs, so that the
unit-level false-alarm rate is at most ``alpha``).

The test is the one the seed's Sec. 2.4-2.5 need before choosing an estimator: under feedback
the closed-loop-consistent ones (SSARX, PARSIM-K, ARX/PEM with a right noise model).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg, stats

from plantwise.data import IOData, as_iodata
from plantwise.errors import DataError, InsufficientDataError
from plantwise.validation import check_order

__all__ = ["FeedbackTest", "feedback_test"]


@dataclass(frozen=True)
class FeedbackTest:
    """The result of :func:`feedback_test`.

    Attributes
    ----------
    feedback : bool
        Whether some input depends on past outputs at level ``alpha`` (Bonferroni over inputs).
    p_values : dict of str to float
        Per input, the p-value of "no dependence on past outputs".
    statistics : dict of str to float
        Per input, the F statistic.
    dof : tuple of int
        The F distribution's degrees of freedom (q, N - k).
    alpha : float
        The level of the unit-level test.
    lags : int
        The lags n.
    """

    feedback: bool
    p_values: dict[str, float]
    statistics: dict[str, float]
    dof: tuple[int, int]
    alpha: float
    lags: int

    @property
    def p_value(self) -> float:
        """The unit-level p-value: the smallest input p-value times the number of inputs (at most 1)."""
        return min(1.0, min(self.p_values.values()) * len(self.p_values))


def feedback_test(data: IOData, lags: int = 10, alpha: float = 0.01, input_lags: int | None = None) -> FeedbackTest:
    """Test whether the inputs of ``data`` depend on past outputs (feedback).

    Parameters
    ----------
    data : IOData or (y, u)
        Input/output data of one unit (several experiments allowed).
    lags : int, default 10
        Past output samples n in the larger regression.
    alpha : float, default 0.01
        Level of the unit-level test.
    input_lags : int, optional
        Past input samples in both regressions; default ``3 * lags``. They must be more than the
        output lags: an input that is not a finite autoregression (a random-level signal, a PRBS)
        is predicted a little better by past outputs, which carry its older past through the
        unit's memory, and the test would find feedback that is not there.

    Returns
    -------
    FeedbackTest
        The verdict, the per-input p-values and statistics.

    Raises
    ------
    DataError
        No inputs, bad ``lags`` or ``alpha``.
    InsufficientDataError
        Fewer than 4 equations per parameter of the larger regression.

    Examples
    --------
    >>> import numpy as np
    >>> from plantwise.data import IOData
    >>> rng = np.random.default_rng(1)
    >>> r, e = rng.standard_normal(3000), 0.3 * rng.standard_normal(3000)
    >>> y, u = np.zeros(3000), np.zeros(3000)
    >>> for t in range(1, 3000):
    ...     y[t] = 0.9 * y[t - 1] + 0.5 * u[t - 1] + e[t]
    ...     u[t] = r[t] - 0.8 * y[t]          # a proportional controller
    >>> feedback_test(IOData(y, u)).feedback
    True
    >>> feedback_test(IOData(y, r)).feedback   # the reference is not fed back
    False
    """
    data = as_iodata(data)
    if data.n_inputs == 0:
        raise DataError("feedback needs inputs; these data are a time series.")
    lags = check_order(lags, "lags", 1, DataError)
    input_lags = check_order(3 * lags if input_lags is None else input_lags, "input_lags", 1, DataError)
    if not (isinstance(alpha, (int, float)) and 0 < alpha < 1):
        raise DataError(f"alpha must be in (0, 1); got {alpha!r}.")
    longest = max(data.samples_per_experiment)
    if max(lags, input_lags) >= longest:
        raise InsufficientDataError(f"{max(lags, input_lags)} lags need more than that many samples in an experiment; "
                                    f"the longest has {longest}: use fewer lags or more data.")
    return _test(data, lags, input_lags, float(alpha))


def _lagged_from(x: np.ndarray, lags: int, start: int) -> np.ndarray:
    n = x.shape[0]
    return np.hstack([x[start - i:n - i] for i in range(1, lags + 1)])


def _regressions(data: IOData, lags: int, input_lags: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows of [1, past u], of past y, and the targets u(t), over every experiment."""
    start = max(lags, input_lags)
    own, past_y, targets = [np.empty((0, 1 + input_lags * data.n_inputs))], \
        [np.empty((0, lags * data.n_outputs))], [np.empty((0, data.n_inputs))]
    for exp in data.experiments:
        if exp.n_samples > start:
            own.append(np.hstack([np.ones((exp.n_samples - start, 1)), _lagged_from(exp.u, input_lags, start)]))
            past_y.append(_lagged_from(exp.y, lags, start))
            targets.append(exp.u[start:])
    return np.vstack(own), np.vstack(past_y), np.vstack(targets)


def _test(data: IOData, lags: int, input_lags: int, alpha: float) -> FeedbackTest:
    m, p = data.n_inputs, data.n_outputs
    z0, z1, target = _regressions(data, lags, input_lags)
    k = 1 + input_lags * m + lags * p
    n_rows = target.shape[0]
    if n_rows < 4 * k:
        raise InsufficientDataError(f"{n_rows} equations for {k} parameters with {lags} lags; the feedback test "
                                    f"needs at least {4 * k}: use fewer lags or more data.")
    # RSS of the small model, then of the large one from the part of past y that past u does not explain.
    q0, _ = linalg.qr(z0, mode="economic")
    res0 = target - q0 @ (q0.T @ target)
    z1 = z1 - q0 @ (q0.T @ z1)
    q1, r1 = linalg.qr(z1, mode="economic")
    rank = int(np.sum(np.abs(np.diag(r1)) > 1e-10 * max(np.abs(np.diag(r1)).max(), 1e-300)))
    res1 = res0 - q1[:, :rank] @ (q1[:, :rank].T @ res0)
    q, dof2 = rank, n_rows - (z0.shape[1] + rank)
    rss0, rss1 = np.sum(res0 ** 2, axis=0), np.sum(res1 ** 2, axis=0)
    p_values, statistics = {}, {}
    for j, name in enumerate(data.input_names):
        if rss1[j] <= 1e-300 * max(rss0[j], 1e-300) or q == 0:
            statistic, pv = (np.inf, 0.0) if rss0[j] > rss1[j] else (0.0, 1.0)
        else:
            statistic = float(((rss0[j] - rss1[j]) / q) / (rss1[j] / dof2))
            pv = float(stats.f.sf(statistic, q, dof2))
        statistics[name], p_values[name] = float(statistic), pv
    feedback = min(p_values.values()) < alpha / m
    return FeedbackTest(bool(feedback), p_values, statistics, (q, dof2), float(alpha), int(lags))
