"""Change detection on whitened residuals: chi-square windows, CUSUM, GLR for mean and variance.

Every test watches a set of *statistics*: one per residual channel (CUSUM) or one
per residual group (chi-square, GLR). A statistic raises an alarm when it exceeds
its threshold, and is then reset, so alarms are events and a false-alarm *rate*
(alarms per sample under no fault, 1 / mean time between false alarms) is
well defined. Thresholds come from the requested rate per statistic:

* chi-square on consecutive windows of W samples: exact,
  ``h = chi2.isf(alpha W, m W)`` (one test per window).
* CUSUM: Siegmund's approximation of the mean time between false alarms
  (Basseville & Nikiforov 1993, Eq. 5.2.44), solved for h.
* GLR on a sliding window: no closed form; h is calibrated by Monte Carlo on white
  Gaussian noise (cached per test, dimension and rate).

Residuals must be whitened first (zero mean, identity covariance under no fault):
:class:`plantwise.detect.Detector` does that from the model's predicted covariance
or from fault-free calibration data.

References
----------
Basseville, M. & Nikiforov, I. V. (1993). *Detection of Abrupt Changes: Theory and
Application*. Prentice Hall. Sec. 2.2 (CUSUM), 2.4 (GLR), 5.2 (ARL approximations).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy import optimize, stats

from plantwise.errors import DataError, ModelError

__all__ = [
    "ChiSquareTest",
    "CusumTest",
    "GLRMeanTest",
    "GLRVarianceTest",
    "ChangeTest",
    "check_rate",
    "cusum_threshold",
    "glr_threshold",
]


def check_rate(alpha: float, what: str = "false_alarm_rate") -> float:
    """Validate a false-alarm rate (alarms per sample) in the open interval (0, 1).

    Parameters
    ----------
    alpha : float
        Requested false alarms per sample under no fault (the inverse of the
        mean time between false alarms in samples), e.g. ``1e-3``.
    what : str
        Name of the argument, used in the error message.

    Returns
    -------
    float
        ``alpha`` as a float.

    Raises
    ------
    DataError
        ``alpha`` is not a number, or not strictly between 0 and 1.

    Notes
    -----
    Fault detection is subtask T3.1.4 of the seed (Sec. 1, summary only). A
    rate per sample is well defined because every test resets its statistic
    after an alarm (Basseville & Nikiforov 1993, Sec. 4.4).

    Examples
    --------
    >>> check_rate(1e-3)
    0.001
    """
    try:
        value = float(alpha)
    except (TypeError, ValueError):
        raise DataError(f"{what} must be a number in (0, 1); got {alpha!r}.") from None
    if not (0.0 < value < 1.0):
        raise DataError(
            f"{what} must lie strictly between 0 and 1 (alarms per sample); got {alpha!r}. "
            "E.g. 1e-3 for one false alarm per 1000 samples."
        )
    return value


def cusum_threshold(shift: float, alpha: float) -> float:
    """Threshold h of a one-sided Gaussian CUSUM with false-alarm rate ``alpha``.

    The CUSUM ``g_k = max(0, g_{k-1} + nu z_k - nu^2 / 2)`` on unit-variance ``z``
    has, by Siegmund's approximation (Basseville & Nikiforov 1993, Eq. 5.2.44), the
    mean time between false alarms ``(exp(h + 1.166 nu) - h - 1.166 nu - 1) / (nu^2 / 2)``;
    h solves ``ARL0 = 1 / alpha``.

    Parameters
    ----------
    shift : float
        Mean change ``nu`` the CUSUM is tuned for, in standard deviations of the
        whitened residual.
    alpha : float
        False alarms per sample of this one-sided statistic, in (0, 1).

    Returns
    -------
    float
        Threshold ``h >= 0``; 0 when even ``h = 0`` gives a mean time between
        false alarms of at least ``1 / alpha``.

    Raises
    ------
    DataError
        ``alpha`` outside (0, 1).

    Notes
    -----
    Seed Sec. 1, subtask T3.1.4 (fault detection; the seed gives no method).
    Page (1954); Basseville & Nikiforov (1993), Sec. 2.2 and Eq. 5.2.44. The
    equation in h is solved by Brent's method on ``log ARL0``.

    Examples
    --------
    >>> round(cusum_threshold(1.0, 1e-3), 3)
    5.063
    """
    alpha = check_rate(alpha)
    nu = float(shift)

    def arl(h: float) -> float:
        a = h + 1.166 * nu
        return (np.expm1(a) - a) / (nu * nu / 2)

    target = 1.0 / alpha
    if arl(0.0) >= target:
        return 0.0
    return float(optimize.brentq(lambda h: np.log(arl(h)) - np.log(target), 0.0, 50.0 + np.log(target)))


def _glr_path(kind: str, z: np.ndarray, window: int) -> np.ndarray:
    """The (un-reset) windowed GLR statistic of white data ``z`` (N, m), vectorized."""
    N, m = z.shape
    best = np.zeros(N)
    if kind == "mean":
        C = np.vstack([np.zeros((1, m)), np.cumsum(z, axis=0)])
        for n in range(1, window + 1):
            S = C[n:] - C[:-n]
            g = np.einsum("ij,ij->i", S, S) / (2 * n)
            np.maximum(best[n - 1:], g, out=best[n - 1:])
    else:
        q = np.concatenate([[0.0], np.cumsum(np.einsum("ij,ij->i", z, z))])
        for n in range(2, window + 1):
            v = (q[n:] - q[:-n]) / (n * m)
            g = n * m / 2 * (v - 1 - np.log(np.maximum(v, 1e-300)))
            np.maximum(best[n - 1:], g, out=best[n - 1:])
    return best


def _event_rate(path: np.ndarray, h: float, dead: int) -> float:
    idx = np.flatnonzero(path > h)
    count, last = 0, -dead - 1
    for k in idx:
        if k - last > dead:
            count, last = count + 1, k
    return count / path.size


def _bisect_rate(path: np.ndarray, rate: float, dead: int) -> float:
    lo, hi = 0.0, float(path.max()) + 1.0
    for _ in range(50):
        mid = (lo + hi) / 2
        if _event_rate(path, mid, dead) > rate:
            lo = mid
        else:
            hi = mid
    return hi


_MAX_CALIBRATION = 2_000_000


@lru_cache(maxsize=256)
def glr_threshold(kind: str, window: int, dim: int, alpha: float, seed: int = 0) -> float:
    """Threshold of the windowed GLR (``kind`` ``"mean"`` or ``"variance"``) for rate ``alpha``.

    Calibrated on white Gaussian noise: the threshold whose alarm events (a statistic
    above it, with no second alarm within one window, which a reset enforces) occur
    at rate ``alpha``, from about 400 / alpha samples. Rates too small for that
    (below 2e-4) are reached by extrapolating the exponential tail of the event rate,
    ``log rate`` linear in h (Basseville & Nikiforov 1993, Sec. 5.2: GLR false-alarm
    rates decay exponentially in the threshold), from the thresholds at 1000 and 100
    events in 2 x 10^6 samples.

    Parameters
    ----------
    kind : {"mean", "variance"}
        Which GLR statistic (:class:`GLRMeanTest` or :class:`GLRVarianceTest`).
    window : int
        Longest change age W considered, in samples.
    dim : int
        Number of whitened residual channels the statistic sums over.
    alpha : float
        False alarms per sample of this statistic, in (0, 1).
    seed : int
        Seed of the calibration noise; results are cached per argument tuple.

    Returns
    -------
    float
        Threshold h of the statistic.

    Raises
    ------
    DataError
        ``alpha`` outside (0, 1).

    Notes
    -----
    Seed Sec. 1, subtask T3.1.4 (fault detection; the seed gives no method).
    Basseville & Nikiforov (1993), Sec. 2.4 (GLR) and 5.2 (false-alarm rates).
    The calibration costs O(n W dim) with n up to 2 x 10^6 samples.

    Examples
    --------
    >>> round(glr_threshold("mean", 10, 2, 1e-2), 1)
    5.6
    """
    alpha = check_rate(alpha)
    rng = np.random.default_rng(seed)
    n = int(min(max(400 / alpha, 20 * window), _MAX_CALIBRATION))
    path = _glr_path(kind, rng.standard_normal((n, dim)), window)
    if alpha * n >= 400:
        return _bisect_rate(path, alpha, window)
    r_a, r_b = 1000 / n, 100 / n
    h_a, h_b = _bisect_rate(path, r_a, window), _bisect_rate(path, r_b, window)
    slope = (h_b - h_a) / (np.log(r_a) - np.log(r_b))
    return float(h_b + slope * (np.log(r_b) - np.log(alpha)))


# ------------------------------------------------------------------------ tests
@dataclass(frozen=True)
class ChangeTest:
    """Base of the test specifications; ``groups`` limits a test to some residual groups.

    A specification is immutable; :class:`plantwise.detect.Detector` turns it
    into running statistics, one per residual channel (``per_channel``) or one
    per residual group.

    Parameters
    ----------
    groups : tuple of str, optional
        Residual groups (unit names, or ``"plant"``) the test watches; None
        watches every group of the generator. Keyword only.

    Attributes
    ----------
    name : str
        Kind of the test, the key of its statistics and alarms (one test per
        kind in a detector).
    per_channel : bool
        Whether the test has one statistic per residual channel (else one per group).

    Notes
    -----
    Seed Sec. 1, subtask T3.1.4 (fault detection; the seed gives no method).
    Basseville & Nikiforov (1993), Ch. 2 and 4.
    """

    groups: tuple[str, ...] | None = field(default=None, kw_only=True)

    per_channel = False
    name = "test"

    def threshold(self, dim: int, alpha: float) -> float:  # pragma: no cover - abstract
        """Threshold of one statistic over ``dim`` whitened channels for ``alpha`` false alarms per sample.

        Parameters
        ----------
        dim : int
            Number of whitened residual channels of the statistic (1 per channel).
        alpha : float
            False alarms per sample of that statistic, in (0, 1).

        Returns
        -------
        float
            Threshold h; the statistic alarms when it exceeds h.
        """
        raise NotImplementedError

    def state(self, dims: np.ndarray, channel_group: np.ndarray) -> _State:  # pragma: no cover
        """Running statistics over groups of ``dims`` channels (used by :class:`~plantwise.detect.Detector`).

        Parameters
        ----------
        dims : ndarray of int, shape (n_groups,)
            Number of residual channels in each watched group.
        channel_group : ndarray of int, shape (sum(dims),)
            Position of each channel's group in ``dims``.

        Returns
        -------
        _State
            Object whose ``step(z)`` returns ``(statistic, alarm)`` per statistic.
        """
        raise NotImplementedError


@dataclass(frozen=True)
class ChiSquareTest(ChangeTest):
    """Chi-square test of ``sum ||z||^2`` over consecutive windows of ``window`` samples.

    Under no fault the sum is chi-square with ``m * window`` degrees of freedom
    (Basseville & Nikiforov 1993, Sec. 4.2); one test per window, so the rate per
    sample is exactly ``alpha`` with ``h = chi2.isf(alpha * window, m * window)``.

    Parameters
    ----------
    window : int
        Samples per window; the statistic is tested once at the end of each.
    groups : tuple of str, optional
        Residual groups watched (default all); keyword only.

    Raises
    ------
    ModelError
        ``window`` is less than 1.

    Notes
    -----
    Seed Sec. 1, subtask T3.1.4 (fault detection; the seed gives no method).
    One statistic per residual group. :meth:`threshold` raises
    :class:`~plantwise.errors.DataError` when ``alpha * window >= 1`` (a window
    that long cannot reach the rate).

    Examples
    --------
    >>> round(ChiSquareTest(window=20).threshold(2, 1e-3), 2)
    60.44
    """

    window: int = 20
    name = "chi2"

    def __post_init__(self) -> None:
        if int(self.window) < 1:
            raise ModelError(f"window must be a positive number of samples; got {self.window!r}.")

    def threshold(self, dim: int, alpha: float) -> float:
        """``chi2.isf(alpha * window, dim * window)``; see :meth:`ChangeTest.threshold`.

        Parameters
        ----------
        dim : int
            Residual channels of the group.
        alpha : float
            False alarms per sample of the group's statistic.

        Returns
        -------
        float
            Threshold of the window sum of squares.

        Raises
        ------
        DataError
            ``alpha * window >= 1``.
        """
        p = alpha * self.window
        if p >= 1:
            raise DataError(
                f"a chi-square window of {self.window} samples cannot reach a false-alarm rate of {alpha:g} "
                f"per sample (one test per window); use a window shorter than {int(1 / alpha)}."
            )
        return float(stats.chi2.isf(p, dim * self.window))

    def state(self, dims: np.ndarray, channel_group: np.ndarray) -> _State:
        return _ChiSquareState(self, dims, channel_group)


@dataclass(frozen=True)
class CusumTest(ChangeTest):
    """Two-sided CUSUM per residual channel for a mean change of ``shift`` standard deviations.

    ``g+ = max(0, g+ + nu z - nu^2/2)``, ``g- = max(0, g- - nu z - nu^2/2)``; the
    statistic is ``max(g+, g-)`` (Page 1954; Basseville & Nikiforov 1993, Sec. 2.2.2).
    Each side gets half the rate.

    Parameters
    ----------
    shift : float
        Mean change ``nu`` to detect, in standard deviations of the whitened residual.
    groups : tuple of str, optional
        Residual groups watched (default all); keyword only.

    Raises
    ------
    ModelError
        ``shift`` is not a positive finite number.

    Notes
    -----
    Seed Sec. 1, subtask T3.1.4 (fault detection; the seed gives no method).
    One statistic per residual channel; thresholds by :func:`cusum_threshold`.

    Examples
    --------
    >>> round(CusumTest(shift=1.0).threshold(1, 1e-3), 3)
    5.75
    """

    shift: float = 1.0
    name = "cusum"
    per_channel = True

    def __post_init__(self) -> None:
        if not (np.isfinite(self.shift) and self.shift > 0):
            raise ModelError(f"shift must be a positive number of standard deviations; got {self.shift!r}.")

    def threshold(self, dim: int, alpha: float) -> float:
        """:func:`cusum_threshold` ``(shift, alpha / 2)``: each side of the channel gets half the rate.

        Parameters
        ----------
        dim : int
            Unused (one channel per statistic); kept for the common signature.
        alpha : float
            False alarms per sample of the channel's two-sided statistic.

        Returns
        -------
        float
            Threshold of ``max(g+, g-)``.
        """
        return cusum_threshold(self.shift, alpha / 2)

    def state(self, dims: np.ndarray, channel_group: np.ndarray) -> _State:
        return _CusumState(self, dims, channel_group)


@dataclass(frozen=True)
class GLRMeanTest(ChangeTest):
    """GLR for a change of unknown size in the mean, change time within the last ``window`` samples.

    ``g_k = max_{1<=n<=W} (n / 2) ||mean(z_{k-n+1..k})||^2`` (Basseville & Nikiforov
    1993, Sec. 2.4.3, Eq. 2.4.40 with a window limit).

    Parameters
    ----------
    window : int
        Longest change age W considered, in samples.
    groups : tuple of str, optional
        Residual groups watched (default all); keyword only.

    Notes
    -----
    Seed Sec. 1, subtask T3.1.4 (fault detection; the seed gives no method).
    One statistic per residual group; thresholds by Monte Carlo
    (:func:`glr_threshold`), cached per window, dimension and rate.

    Examples
    --------
    >>> round(GLRMeanTest(window=10).threshold(2, 1e-2), 1)
    5.6
    """

    window: int = 30
    name = "glr_mean"

    def threshold(self, dim: int, alpha: float) -> float:
        """:func:`glr_threshold` ``("mean", window, dim, alpha)``.

        Parameters
        ----------
        dim : int
            Residual channels of the group.
        alpha : float
            False alarms per sample of the group's statistic.

        Returns
        -------
        float
            Threshold of the windowed GLR statistic.
        """
        return glr_threshold("mean", int(self.window), int(dim), float(alpha))

    def state(self, dims: np.ndarray, channel_group: np.ndarray) -> _State:
        return _GLRState(self, dims, channel_group, "mean")


@dataclass(frozen=True)
class GLRVarianceTest(ChangeTest):
    """GLR for a change of the residual variance (up or down), change time within ``window`` samples.

    With ``v = sum ||z||^2 / (n m)`` over the last n samples,
    ``g_k = max_{2<=n<=W} (n m / 2)(v - 1 - ln v)`` (Basseville & Nikiforov 1993, Sec. 2.4).

    Parameters
    ----------
    window : int
        Longest change age W considered, in samples.
    groups : tuple of str, optional
        Residual groups watched (default all); keyword only.

    Notes
    -----
    Seed Sec. 1, subtask T3.1.4 (fault detection; the seed gives no method).
    One statistic per residual group; thresholds by Monte Carlo
    (:func:`glr_threshold`).

    Examples
    --------
    >>> round(GLRVarianceTest(window=10).threshold(2, 1e-2), 1)
    4.1
    """

    window: int = 30
    name = "glr_variance"

    def threshold(self, dim: int, alpha: float) -> float:
        """:func:`glr_threshold` ``("variance", window, dim, alpha)``.

        Parameters
        ----------
        dim : int
            Residual channels of the group.
        alpha : float
            False alarms per sample of the group's statistic.

        Returns
        -------
        float
            Threshold of the windowed GLR statistic.
        """
        return glr_threshold("variance", int(self.window), int(dim), float(alpha))

    def state(self, dims: np.ndarray, channel_group: np.ndarray) -> _State:
        return _GLRState(self, dims, channel_group, "variance")


# ------------------------------------------------------------------ running state
class _State:
    """Running statistics of one test over its channels; ``step`` returns (statistic, alarm)."""

    def __init__(self, spec: ChangeTest, dims: np.ndarray, channel_group: np.ndarray) -> None:
        self.spec = spec
        self.dims = np.asarray(dims, dtype=int)
        self.channel_group = np.asarray(channel_group, dtype=int)
        self.starts = np.concatenate([[0], np.cumsum(self.dims)[:-1]]).astype(int)
        self.h = np.zeros(len(self.dims))

    def set_thresholds(self, alpha: float) -> None:
        hs = {int(m): self.spec.threshold(int(m), alpha) for m in np.unique(self.dims)}
        per_group = np.array([hs[int(m)] for m in self.dims])
        self.h = per_group[self.channel_group] if self.spec.per_channel else per_group

    def _group_sum(self, x: np.ndarray) -> np.ndarray:
        return np.add.reduceat(x, self.starts, axis=-1)


class _ChiSquareState(_State):
    def __init__(self, spec: ChiSquareTest, dims: np.ndarray, channel_group: np.ndarray) -> None:
        super().__init__(spec, dims, channel_group)
        self.q = np.zeros(len(dims))
        self.count = 0

    def step(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.q += self._group_sum(z * z)
        self.count += 1
        stat = self.q.copy()
        if self.count < self.spec.window:
            return stat, np.zeros(stat.size, dtype=bool)
        alarm = stat > self.h
        self.q[:] = 0.0
        self.count = 0
        return stat, alarm


class _CusumState(_State):
    def __init__(self, spec: CusumTest, dims: np.ndarray, channel_group: np.ndarray) -> None:
        super().__init__(spec, dims, channel_group)
        n = int(self.dims.sum())
        self.up, self.down = np.zeros(n), np.zeros(n)

    def step(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nu = self.spec.shift
        drift = nu * nu / 2
        self.up = np.maximum(0.0, self.up + nu * z - drift)
        self.down = np.maximum(0.0, self.down - nu * z - drift)
        stat = np.maximum(self.up, self.down)
        alarm = stat > self.h
        self.up[alarm] = 0.0
        self.down[alarm] = 0.0
        return stat, alarm


class _GLRState(_State):
    def __init__(self, spec: ChangeTest, dims: np.ndarray, channel_group: np.ndarray, kind: str) -> None:
        super().__init__(spec, dims, channel_group)
        self.kind = kind
        W = int(spec.window)
        width = int(self.dims.sum()) if kind == "mean" else len(self.dims)
        self.buffer = np.zeros((W, width))
        self.count = np.zeros(len(self.dims), dtype=int)
        self.pos = -1
        self.n = np.arange(1, W + 1, dtype=float)[:, None]

    def step(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        W = self.buffer.shape[0]
        self.pos = (self.pos + 1) % W
        self.buffer[self.pos] = z if self.kind == "mean" else self._group_sum(z * z)
        self.count = np.minimum(self.count + 1, W)
        order = (self.pos - np.arange(W)) % W
        sums = np.cumsum(self.buffer[order], axis=0)
        if self.kind == "mean":
            g = self._group_sum(sums * sums) / (2 * self.n)
        else:
            m = self.dims[None, :]
            v = sums / (self.n * m)
            g = self.n * m / 2 * (v - 1 - np.log(np.maximum(v, 1e-300)))
            g[0] = 0.0
        valid = self.n <= self.count[None, :]
        stat = np.where(valid, g, 0.0).max(axis=0)
        alarm = stat > self.h
        if np.any(alarm):
            self.count[alarm] = 0
            if self.kind == "mean":
                self.buffer[:, np.repeat(alarm, self.dims)] = 0.0
            else:
                self.buffer[:, alarm] = 0.0
        return stat, alarm
