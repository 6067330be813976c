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

from collections.abc import Callable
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
        return _GLRVarianceState(self, dims, channel_group)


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

    def _group_rows(self, x: np.ndarray) -> np.ndarray:
        """Sums of the rows of ``x`` (channels, T) over each group (groups, T)."""
        if x.shape[0] == len(self.dims):
            return x
        return np.add.reduceat(x, self.starts, axis=0)

    def block(self, z: np.ndarray, statistics: bool = False) -> tuple[np.ndarray, ...]:
        """A block of samples at once, leaving the state as ``T`` calls of ``step`` would.

        Parameters
        ----------
        z : ndarray, shape (n_channels, T)
            Whitened residuals of the watched channels, channel-major.
        statistics : bool
            Whether to return the statistic of every sample.

        Returns
        -------
        sample : ndarray of int
            Block sample of each alarm, ascending (ties in statistic order).
        which : ndarray of int
            Statistic (channel or group position) of each alarm.
        value : ndarray
            The statistic at each alarm (it is reset afterwards).
        stats : ndarray, shape (n_statistics, T), or None
            The statistics, when asked for.
        """
        raise NotImplementedError  # pragma: no cover - every state overrides it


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

    def block(self, z: np.ndarray, statistics: bool = False) -> tuple[np.ndarray, ...]:
        from plantwise.detect import _kernels  # numba loads on first use (import time)

        e = np.ascontiguousarray(self._group_rows(z * z))
        stats = np.empty_like(e) if statistics else np.empty((0, 0))
        W = int(self.spec.window)
        events = _events(_kernels.chi_square, [self.q], e, W, self.count, self.q, self.h, stats, statistics)
        self.count = (self.count + e.shape[1]) % W
        return events + (stats if statistics else None,)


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

    def block(self, z: np.ndarray, statistics: bool = False) -> tuple[np.ndarray, ...]:
        from plantwise.detect import _kernels  # numba loads on first use (import time)

        z = np.ascontiguousarray(z, dtype=float)
        stats = np.empty_like(z) if statistics else np.empty((0, 0))
        events = _events(_kernels.cusum, [self.up, self.down], z, float(self.spec.shift), self.h, self.up,
                         self.down, stats, statistics)
        return events + (stats if statistics else None,)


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

    def _history(self) -> np.ndarray:
        """The ring buffer oldest first, shape (W, width)."""
        W = self.buffer.shape[0]
        return self.buffer[(self.pos - np.arange(W)[::-1]) % W]

    def _values(self, q: np.ndarray, k: np.ndarray, groups: np.ndarray) -> np.ndarray:
        """GLR mean terms for windows n = 1..W ending at extended sample ``k`` of ``groups``, shape (len(k), W)."""
        W = self.buffer.shape[0]
        n = np.arange(1, W + 1)
        out = np.empty((len(k), W))
        for i, (kk, g) in enumerate(zip(k, groups)):
            cc = np.arange(self.starts[g], self.starts[g] + self.dims[g])
            S = q[kk + 1][cc][None, :] - q[kk + 1 - n][:, cc]
            out[i] = np.sum(S * S, axis=1) / (2 * n)
        return out

    def block(self, z: np.ndarray, statistics: bool = False) -> tuple[np.ndarray, ...]:
        # The statistic without resets (every window of up to W samples) bounds the reset one from
        # above and equals it once W samples have passed since the last reset; only samples where it
        # exceeds the threshold are resolved one by one, with the window limited to the samples
        # since the last alarm.
        W = self.buffer.shape[0]
        T = z.shape[1]
        ext = np.vstack([self._history(), z.T])
        q = np.vstack([np.zeros((1, ext.shape[1])), np.cumsum(ext, axis=0)])
        G = len(self.dims)
        kk, gg = self._exceeding(q, T)
        # Index (block-relative) of the last reset: the window may reach back to the sample after it.
        last_alarm = -np.minimum(self.count, W) - 1
        order = np.lexsort((gg, kk))
        kk, gg = kk[order], gg[order]
        table = np.maximum.accumulate(self._values(q, kk + W, gg), axis=1) if kk.size else np.zeros((0, W))
        samples, whichs, stat_at = [], [], []
        for i, (k, g) in enumerate(zip(kk, gg)):
            cap = min(W, k - last_alarm[g])
            stat = table[i, cap - 1] if cap >= 1 else 0.0
            if stat > self.h[g]:
                stat_at.append(stat)
                samples.append(k)
                whichs.append(g)
                last_alarm[g] = k
        sample, which = np.array(samples, dtype=int), np.array(whichs, dtype=int)
        stats = None
        if statistics:
            stats = self._path(q, T).T.copy()
            starts = [(-int(min(self.count[g], W)) - 1, g) for g in range(G)] + list(zip(sample, which))
            pk, pg, pcap = [], [], []
            for a, g in starts:
                for k in range(a + 1, min(a + W, T)):
                    if k >= 0:
                        pk.append(k)
                        pg.append(g)
                        pcap.append(k - a)
            if pk:
                pk, pg, pcap = np.array(pk), np.array(pg), np.array(pcap)
                vals = np.maximum.accumulate(self._values(q, pk + W, pg), axis=1)
                restricted = vals[np.arange(pk.size), pcap - 1]
                # A later alarm's restriction wins over an earlier one: take the smallest cap per sample.
                best = {}
                for k, g, c, v in zip(pk, pg, pcap, restricted):
                    if (k, g) not in best or c < best[(k, g)][0]:
                        best[(k, g)] = (c, v)
                for (k, g), (c, v) in best.items():
                    stats[g, k] = v
        # The step method zeroes a reset group's buffer; its old values are masked by count either way.
        count = np.minimum(self.count + T, W)
        for g in range(G):
            hits = sample[which == g]
            if hits.size:
                count[g] = min(W, T - 1 - int(hits[-1]))
        self.count = count
        self.buffer = ext[-W:].copy()
        self.pos = W - 1
        return sample, which, np.array(stat_at, dtype=float), stats

    def _path(self, q: np.ndarray, T: int) -> np.ndarray:
        """The GLR mean statistic without resets (every window of up to W samples), shape (T, n_groups)."""
        W = self.buffer.shape[0]
        path = np.zeros((T, len(self.dims)))
        for n in range(1, W + 1):
            S = q[W + 1:] - q[W + 1 - n:q.shape[0] - n]
            np.maximum(path, self._group_sum(S * S) / (2 * n), out=path)
        return path

    def _exceeding(self, q: np.ndarray, T: int) -> tuple[np.ndarray, np.ndarray]:
        """(sample, group) where the statistic without resets exceeds the threshold."""
        return np.nonzero(self._path(q, T) > self.h[None, :])

class _GLRVarianceState(_GLRState):
    """The variance GLR; its blocks run in a compiled loop that skips, without logarithms, every
    sample whose window sums of squares stay inside the bounds of the threshold."""

    def __init__(self, spec: ChangeTest, dims: np.ndarray, channel_group: np.ndarray) -> None:
        super().__init__(spec, dims, channel_group, "variance")
        self._bounds: tuple | None = None

    def set_thresholds(self, alpha: float) -> None:
        super().set_thresholds(alpha)
        self._bounds = None

    def block(self, z: np.ndarray, statistics: bool = False) -> tuple[np.ndarray, ...]:
        from plantwise.detect import _kernels  # numba loads on first use (import time)

        W = self.buffer.shape[0]
        if self._bounds is None:
            self._bounds = self._variance_bounds(W)
        ext = np.ascontiguousarray(np.hstack([self._history().T, self._group_rows(z * z)]))
        stats = np.empty((ext.shape[0], ext.shape[1] - W)) if statistics else np.empty((0, 0))
        count = np.ascontiguousarray(self.count, dtype=np.int64)
        events = _events(_kernels.glr_variance, [count], ext, W, count, self.dims.astype(float), self.h,
                         *self._bounds, stats, statistics)
        self.count = count
        self.buffer = ext[:, -W:].T.copy()
        self.pos = W - 1
        return events + (stats if statistics else None,)

    def _variance_bounds(self, W: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Window lengths ``ends`` and, per length and group, the bounds ``lo``, ``hi`` of the sum of squares.

        ``(n m / 2)(v - 1 - ln v) > h`` holds exactly when the window's sum of squares
        Q_n lies outside ``[lo_n, hi_n]``; Q_n and both bounds grow with n, so over
        window lengths a <= n <= b it can only hold if ``Q_a < lo_b`` or ``Q_b > hi_a``
        (the compiled screen uses ``Q_W > hi_2`` for the upper side of all lengths).
        The bounds are widened by 1e-9 so rounding cannot hide an exceedance.
        """
        ends = np.array(sorted({n for n in (2, 3, 5, 8, 13, 21, 34, 55, 89) if n < W} | {W}), dtype=np.int64)
        pairs, which = np.unique(np.column_stack([self.dims, self.h]), axis=0, return_inverse=True)
        roots = np.array([[_variance_roots(n * m, h) for m, h in pairs] for n in ends])
        which = which.reshape(-1)
        return ends, np.ascontiguousarray(roots[:, which, 0]), np.ascontiguousarray(roots[:, which, 1])




def _events(kernel: Callable[..., int], state: list[np.ndarray], *args: object) -> tuple[np.ndarray, ...]:
    """Run a compiled test ``kernel(*args, sample, which, value)``; its events sorted by sample, then statistic.

    ``state`` lists the arrays the kernel updates in place: they are restored for
    a second run when the event buffers were too small.
    """
    capacity = 256
    saved = [a.copy() for a in state]
    while True:
        sample, which = np.empty(capacity, dtype=np.int64), np.empty(capacity, dtype=np.int64)
        value = np.empty(capacity)
        size = kernel(*args, sample, which, value)
        if size <= capacity:
            break
        for a, s in zip(state, saved):
            a[...] = s
        capacity = size
    order = np.lexsort((which[:size], sample[:size]))
    return sample[order].astype(int), which[order].astype(int), value[order]


def _variance_roots(c: float, h: float) -> tuple[float, float]:
    """Sums of squares Q below and above c where ``(c / 2)(Q / c - 1 - ln(Q / c)) = h``, widened by 1e-9."""
    target = 2 * h / c

    def f(v: float) -> float:
        return v - 1 - np.log(v) - target

    # Below v = 1e-300 the statistic is clamped (as in the per-sample step): no low root, no low alarm.
    lo = 0.0 if f(1e-300) <= 0 else c * optimize.brentq(f, 1e-300, 1.0, xtol=1e-300, rtol=1e-15) * (1 + 1e-9)
    hi = c * optimize.brentq(f, 1.0, 2 * target + 10 * np.log(target + 2) + 10, rtol=1e-15) * (1 - 1e-9)
    return lo, hi
