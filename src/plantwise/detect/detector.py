"""Streaming fault detector: residuals, whitening, change tests, isolation; online and batch.

:class:`Detector` runs a :class:`ResidualGenerator`, whitens its residuals (with the
model-predicted covariance, or with the mean and covariance estimated on fault-free
data by :meth:`Detector.calibrate`), feeds them to change tests whose thresholds
share a requested false-alarm rate, and after the first alarm of an episode scores
fault candidates over a diagnosis window (:mod:`plantwise.detect.isolation`).
``update(sample)`` processes one sample (streaming); ``update_block(samples)`` and
``run(data)`` process blocks of samples at once (each unit's predictor and each
test statistic in a compiled loop over the block's samples) and give the same
alarms, residuals to rounding, and diagnoses.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from plantwise.data import IOData
from plantwise.detect.changes import ChangeTest, check_rate
from plantwise.detect.isolation import Diagnosis, Isolator, inconsistent_groups
from plantwise.detect.residuals import BlockFilter, ResidualGenerator
from plantwise.errors import DataError, InsufficientDataError, ModelError, NumericalError

__all__ = ["Alarm", "DetectionResult", "Detector"]


@dataclass(frozen=True)
class Alarm:
    """One alarm: sample index and time, the test, and the residual channel or group that fired.

    Attributes
    ----------
    index : int
        Sample number in the record (0 at the first sample after a reset).
    time : float
        Timestamp of the sample, s.
    test : str
        Kind of the test that fired (``"chi2"``, ``"cusum"``, ``"glr_mean"``,
        ``"glr_variance"``).
    group : str
        Residual group (unit name, or ``"plant"``) of the statistic.
    signal : str
        The residual channel (``"unit:output"``) of a per-channel test (CUSUM);
        the group name for group tests.
    statistic : float
        Value of the statistic at the alarm (it is reset afterwards).
    threshold : float
        Threshold it exceeded.

    Notes
    -----
    Seed Sec. 1, subtask T3.1.4 (fault detection). Alarms are events of a
    reset statistic (Basseville & Nikiforov 1993, Sec. 4.4).
    """

    index: int
    time: float
    test: str
    group: str
    signal: str
    statistic: float
    threshold: float


@dataclass(frozen=True)
class DetectionResult:
    """Batch result: whitened residuals, statistics per test, alarms and diagnoses.

    Attributes
    ----------
    residuals : ndarray, shape (N, n_residuals)
        Whitened residuals (zero mean, identity covariance under no fault), in
        the generator's residual order.
    statistics : dict of str to ndarray
        Test kind to its statistics, shape (N, n_statistics): one column per
        channel for CUSUM, per watched group otherwise; zero during warm-up.
    alarms : list of Alarm
        Every alarm, in sample order.
    diagnoses : list of Diagnosis
        One isolation per alarm episode that ran ``diagnosis_window`` samples
        before the record ended.
    first_alarm : Alarm or None
        The first alarm, if any.

    Notes
    -----
    Seed Sec. 1, subtask T3.1.4 (fault detection and isolation).
    """

    residuals: np.ndarray
    statistics: dict[str, np.ndarray]
    alarms: list[Alarm]
    diagnoses: list[Diagnosis]

    @property
    def first_alarm(self) -> Alarm | None:
        """The first alarm of the record, or None."""
        return self.alarms[0] if self.alarms else None

    def alarm_indices(self) -> np.ndarray:
        """Distinct samples with at least one alarm.

        Returns
        -------
        ndarray of int
            Sorted sample indices.
        """
        return np.unique([a.index for a in self.alarms]).astype(int)


class Detector:
    """Fault detector over a residual generator.

    Parameters
    ----------
    generator : ResidualGenerator
        From :func:`unit_residuals`, :func:`plant_innovations` or their ``stack``.
    tests : sequence of ChangeTest
        Change tests; each watches all residual groups or its ``groups``.
    false_alarm_rate : float
        Requested false alarms per sample of the whole detector, in (0, 1); split
        equally (Bonferroni) over every statistic of every test.
    diagnosis_window : int
        Samples after the first alarm of an episode before it is diagnosed.
    lookback : int
        Samples before the first alarm included in the diagnosis window (a fault
        whose trace is a short transient, like a sensor bias seen through a unit
        with zero static gain, is often detected after its transient).
    warmup : int
        Samples at the start whose residuals are not tested (filter start-up).
    Ts : float
        Sample time of the data, used to check timestamps.

    Raises
    ------
    DataError
        ``false_alarm_rate`` outside (0, 1).
    ModelError
        No test, two tests of one kind, or a test naming a group the generator
        does not have.
    NumericalError
        The predicted residual covariance of a group is not positive definite.

    Notes
    -----
    Seed Sec. 1, subtask T3.1.4 (fault detection in large-scale systems; the
    seed reports no method). Alarms are events: an alarmed statistic is reset,
    so the rate is alarms per sample (the inverse of the mean time between
    false alarms, Basseville & Nikiforov 1993, Sec. 4.4). Isolation follows
    Gertler (1998), Ch. 4 (:mod:`plantwise.detect.isolation`).

    Examples
    --------
    Two tanks in series, every signal measured; the level sensor of the second
    tank gets a bias of 0.1 at sample 200:

    >>> import numpy as np
    >>> from plantwise.models import StateSpace
    >>> from plantwise.plant import Plant
    >>> from plantwise.detect import CusumTest, Detector, unit_residuals
    >>> tank = StateSpace([[0.9]], [[0.1]], [[1.0]], input_names=["inflow"], output_names=["level"])
    >>> plant = Plant("tanks", Ts=1.0)
    >>> plant.add_input("feed")
    >>> plant.add_submodel("tank1", tank)
    >>> plant.add_submodel("tank2", tank)
    >>> plant.connect("tank1.inflow", "feed")
    >>> plant.connect("tank2.inflow", "tank1.level")
    >>> plant.add_output("level1", "tank1.level")
    >>> plant.add_output("level2", "tank2.level")
    >>> rng = np.random.default_rng(0)
    >>> feed = rng.standard_normal(400)
    >>> levels = plant.global_model().simulate(feed[:, None])
    >>> levels[200:, 1] += 0.1
    >>> signals = np.column_stack([feed, levels]) + 0.01 * rng.standard_normal((400, 3))
    >>> generator = unit_residuals(plant, {"feed": 0.01, "tank1.level": 0.01, "tank2.level": 0.01})
    >>> result = Detector(generator, [CusumTest(shift=1.0)], false_alarm_rate=1e-3).run(signals)
    >>> result.first_alarm.index, result.first_alarm.signal
    (200, 'tank2:level')
    >>> result.diagnoses[0].ties
    ('unit:tank2', 'sensor:tank2.level')
    """

    def __init__(
        self,
        generator: ResidualGenerator,
        tests: Sequence[ChangeTest],
        false_alarm_rate: float = 1e-3,
        diagnosis_window: int = 40,
        lookback: int = 20,
        warmup: int = 0,
        Ts: float = 1.0,
    ) -> None:
        self.generator = generator
        self.false_alarm_rate = check_rate(false_alarm_rate)
        if not tests:
            raise ModelError("give at least one change test (ChiSquareTest, CusumTest, GLRMeanTest, ...).")
        self.tests = tuple(tests)
        names = [t.name for t in self.tests]
        if len(set(names)) != len(names):
            raise ModelError(
                f"tests {names} repeat a kind; give one test per kind and use its ``groups`` to split "
                "it over residual groups with different settings."
            )
        self.diagnosis_window = int(diagnosis_window)
        self.lookback = int(lookback)
        self.warmup = int(warmup)
        self.Ts = float(Ts)
        self._plan = [self._bind(t) for t in self.tests]
        # Residual rows of each test as a slice where they are contiguous (a view, not a copy, of a block).
        self._rows = [slice(int(c[0]), int(c[-1]) + 1) if c.size and np.array_equal(c, np.arange(c[0], c[-1] + 1))
                      else c for _, c in self._plan]
        n_stats = sum(len(cols) if t.per_channel else len(gs) for t, (gs, cols) in zip(self.tests, self._plan))
        self.alpha_per_statistic = self.false_alarm_rate / n_stats
        self._mean = np.zeros(generator.n_residuals)
        cov = generator.covariance
        self._white = self._whitener(lambda cols: cov[np.ix_(cols, cols)])
        self._model_white = self._white
        self._filter = BlockFilter(generator)
        self._isolator = Isolator(generator)
        self._candidates = {c.label: c for c in self._isolator.candidates}
        self.reset()

    # -------------------------------------------------------------- set-up
    def _bind(self, test: ChangeTest) -> tuple[list[int], np.ndarray]:
        gen = self.generator
        wanted = gen.groups if test.groups is None else tuple(test.groups)
        unknown = [g for g in wanted if g not in gen.groups]
        if unknown:
            raise ModelError(f"test {test.name} names groups {unknown}; the generator has {list(gen.groups)}.")
        groups = [gen.groups.index(g) for g in wanted]
        cols = np.concatenate([np.flatnonzero(gen.group_index == g) for g in groups])
        return groups, cols

    def _whitener(self, block_of: Callable[[np.ndarray], np.ndarray]) -> sp.csr_array:
        """Block-diagonal inverse Cholesky factors of the groups' covariances ``block_of(columns)``."""
        blocks = []
        for g in range(len(self.generator.groups)):
            cols = np.flatnonzero(self.generator.group_index == g)
            block = block_of(cols)
            try:
                L = np.linalg.cholesky((block + block.T) / 2)
            except np.linalg.LinAlgError:
                raise NumericalError(
                    f"the residual covariance of group {self.generator.groups[g]!r} is not positive definite; "
                    "give every measured signal a positive noise level, or calibrate on more data."
                ) from None
            blocks.append(sla.solve_triangular(L, np.eye(len(cols)), lower=True))
        return sp.csr_array(sp.block_diag(blocks, format="csr"))

    def calibrate(self, data: IOData | np.ndarray | Sequence[np.ndarray], skip: int | None = None) -> Detector:
        """Estimate the residual mean and covariance per group on fault-free data.

        Parameters
        ----------
        data : IOData, ndarray (N, n_signals), or a sequence of such arrays
            Fault-free records with every signal of the generator. Several records (a list, or
            the experiments of a multi-experiment IOData, e.g. the clean stretches of a screened
            historian export) are each filtered from a fresh start, their start-up skipped, and
            their residuals pooled.
        skip : int, optional
            Start-up samples left out of the estimates, in every record (default: ``warmup``).

        Returns
        -------
        Detector
            ``self``, whitening with the estimates; thresholds stay those of the
            requested rate, which now hold for the calibrated residuals.

        Raises
        ------
        DataError
            Missing channels, non-finite values, or another sample time.
        InsufficientDataError
            Fewer than ``10 m + 10`` samples after ``skip``, m the residuals of the largest group
            (the whitening is per group: only the groups' covariance blocks are estimated).
        NumericalError
            The estimated covariance of a group is singular.
        """
        skip = self.warmup if skip is None else int(skip)
        if isinstance(data, IOData) and data.n_experiments > 1:
            data = [self._signal_matrix(exp) for exp in data.experiments]
        records = [self._signal_matrix(d) for d in data] if isinstance(data, (list, tuple)) else \
            [self._signal_matrix(data)]
        pieces = [self.generator.run(s)[0][skip:] for s in records]
        r = np.vstack([p for p in pieces if p.shape[0]] or [np.empty((0, self.generator.n_residuals))])
        largest = int(np.bincount(self.generator.group_index).max(initial=0))
        if r.shape[0] < 10 * largest + 10:
            raise InsufficientDataError(
                f"calibration needs at least {10 * largest + 10} samples after start-up (10 per residual of the "
                f"largest group, {largest}, and 10); got {r.shape[0]}."
            )
        self._mean = r.mean(axis=0)
        centered = r - self._mean
        self._white = self._whitener(lambda cols: centered[:, cols].T @ centered[:, cols] / (centered.shape[0] - 1))
        self.reset()
        return self

    def reset(self) -> None:
        """Restart the filters, tests and episode (keeps the calibration)."""
        gen = self.generator
        self._x = gen.initial_state()
        self._k = 0
        self._t: float | None = None
        self._states = []
        for test, (groups, cols) in zip(self.tests, self._plan):
            dims = np.array([int(np.sum(gen.group_index == g)) for g in groups])
            channel_group = np.repeat(np.arange(len(groups)), dims)
            state = test.state(dims, channel_group)
            state.set_thresholds(self.alpha_per_statistic)
            self._states.append(state)
        span = self.lookback + self.diagnosis_window + 1
        self._history = np.zeros((span, gen.n_residuals))
        self._history_raw = np.zeros((span, gen.n_residuals))
        self._episode: int | None = None
        self.diagnoses: list[Diagnosis] = []

    # -------------------------------------------------------------- input
    def _signal_matrix(self, data: IOData | np.ndarray) -> np.ndarray:
        names = self.generator.signals
        if isinstance(data, IOData):
            if data.n_experiments != 1:
                raise DataError("pass one experiment at a time (data.experiments[i]); filters restart between them.")
            if abs(data.Ts - self.Ts) > 1e-9 * self.Ts:
                raise DataError(f"the data have Ts={data.Ts}, the detector Ts={self.Ts}.")
            available = {n: data.y[:, k] for k, n in enumerate(data.output_names)}
            available.update({n: data.u[:, k] for k, n in enumerate(data.input_names)})
            missing = [n for n in names if n not in available]
            if missing:
                raise DataError(f"the data have no channels {missing}; the detector needs {list(names)}.")
            s = np.column_stack([available[n] for n in names])
        else:
            s = np.array(data, dtype=float)
            if s.ndim != 2 or s.shape[1] != len(names):
                raise DataError(f"signals must have shape (N, {len(names)}) in the order {list(names)}; got {s.shape}.")
        bad = ~np.isfinite(s)
        if bad.any():
            k, c = np.argwhere(bad)[0]
            raise DataError(
                f"sample {k} has a missing or non-finite value in channel {names[c]!r}; fill the gap "
                "(e.g. hold the last value) or restart the detector after it."
            )
        return s

    def _sample_vector(self, sample: Mapping[str, float] | Sequence[float] | np.ndarray) -> np.ndarray:
        names = self.generator.signals
        if isinstance(sample, Mapping):
            missing = [n for n in names if n not in sample]
            if missing:
                raise DataError(f"the sample has no channels {missing}; it needs {list(names)}.")
            s = np.array([float(sample[n]) for n in names])
        else:
            s = np.asarray(sample, dtype=float).reshape(-1)
            if s.size != len(names):
                raise DataError(f"a sample has {len(names)} channels {list(names)}; got {s.size} values.")
        bad = np.flatnonzero(~np.isfinite(s))
        if bad.size:
            raise DataError(
                f"the sample has missing or non-finite channels {[names[i] for i in bad]}; "
                "fill them before update (e.g. hold the last value)."
            )
        return s

    # -------------------------------------------------------------- running
    def update(self, sample: Mapping[str, float] | Sequence[float] | np.ndarray, time: float | None = None) -> list[Alarm]:
        """Process one sample and return the alarms it raises.

        Parameters
        ----------
        sample : mapping or array
            Values of every signal of the generator (names or generator order).
        time : float, optional
            Timestamp, s; must increase from sample to sample (None: the
            previous one plus ``Ts``, starting at 0).

        Returns
        -------
        list of Alarm
            Alarms raised at this sample (empty during ``warmup``); a diagnosis
            completed at this sample is appended to ``self.diagnoses``.

        Raises
        ------
        DataError
            Missing (NaN) or unknown channels, a wrong number of values, or a
            timestamp not after the previous one.
        """
        s = self._sample_vector(sample)
        t = self._check_time(time)
        return self._step(s, t)

    def _check_time(self, time: float | None) -> float:
        if time is None:
            t = (self._t + self.Ts) if self._t is not None else 0.0
        else:
            t = float(time)
            if not np.isfinite(t):
                raise DataError(f"timestamp must be finite; got {time!r}.")
            if self._t is not None and t <= self._t:
                raise DataError(
                    f"timestamp {t} is not after the previous one {self._t}: samples must arrive in order. "
                    "Sort the data by time or drop the repeated sample."
                )
        self._t = t
        return t

    def _step(self, s: np.ndarray, t: float) -> list[Alarm]:
        gen = self.generator
        self._x, r = gen.step(self._x, s)
        z = self._white @ (r - self._mean)
        k = self._k
        self._k += 1
        self._history[k % self._history.shape[0]] = z
        self._history_raw[k % self._history.shape[0]] = self._model_white @ r
        self._last_stats = []
        alarms: list[Alarm] = []
        if k >= self.warmup:
            for test, state, (groups, cols) in zip(self.tests, self._states, self._plan):
                stat, fired = state.step(z[cols])
                self._last_stats.append(stat)
                for i in np.flatnonzero(fired):
                    if test.per_channel:
                        res = gen.residuals[cols[i]]
                        group = gen.groups[gen.group_index[cols[i]]]
                    else:
                        group = gen.groups[groups[i]]
                        res = group
                    alarms.append(Alarm(k, t, test.name, group, res, float(stat[i]), float(state.h[i])))
        else:
            self._last_stats = [np.zeros(len(cols) if te.per_channel else len(gs))
                                for te, (gs, cols) in zip(self.tests, self._plan)]
        if alarms and self._episode is None:
            self._episode = k
        if self._episode is not None and k - self._episode >= self.diagnosis_window:
            self.diagnoses.append(self._diagnose(k))
            self._episode = None
        return alarms

    def _diagnose(self, k: int) -> Diagnosis:
        span = self._history.shape[0]
        start = max(0, self._episode - self.lookback)
        idx = np.arange(start, k + 1) % span
        return self._diagnosis(k, start, self._history[idx], self._history_raw[idx])

    def _diagnosis(self, k: int, start: int, z: np.ndarray, raw: np.ndarray) -> Diagnosis:
        scores, evidence = self._isolator.scores(z)
        best = next(iter(scores))
        ties = tuple(c for c, v in scores.items() if abs(v - scores[best]) < 1e-12)
        chosen = self._candidates[best]
        names = self.generator.residuals
        inside = sorted(chosen.signature, key=lambda j: -evidence[names[j]])
        signal = names[inside[0]] if inside else ""
        invalid = ()
        if chosen.kind == "unit":
            bad = inconsistent_groups(raw, self.generator)
            invalid = tuple(g for g in bad if g == chosen.name)
        return Diagnosis(self._episode, (start, k + 1), scores, evidence, best, ties, signal, invalid)

    # -------------------------------------------------------------- blocks
    def update_block(self, samples: IOData | np.ndarray, time: Sequence[float] | None = None) -> list[Alarm]:
        """Process a block of samples at once and return its alarms; same as :meth:`update` per sample.

        The residual bank runs on the whole block (:class:`~plantwise.detect.BlockFilter`),
        and so does every change test (a compiled loop per statistic over the
        block's samples, resets exactly as in :meth:`update`), so interleaving
        blocks and single samples gives the alarms, diagnoses and (to rounding)
        residuals of the per-sample loop.

        Parameters
        ----------
        samples : IOData or ndarray (T, n_signals)
            The next samples, every signal of the generator (array columns in
            generator order).
        time : sequence of float, optional
            Timestamps of an array block, s, increasing and after the previous
            sample (None: continue with steps of ``Ts``).

        Returns
        -------
        list of Alarm
            Alarms of the block in sample order; completed diagnoses are
            appended to ``self.diagnoses``.

        Raises
        ------
        DataError
            Missing channels or non-finite values, another sample time, or
            timestamps of the wrong length, out of order or not after the
            previous sample.

        Notes
        -----
        Seed Sec. 1, subtask T3.1.4 (fault detection in large-scale systems).
        Cost O(T (nnz of the bank + statistics)) in a few compiled loops and
        array operations per block instead of a few dozen array operations per
        sample.
        """
        s = self._signal_matrix(samples)
        times = self._block_times(samples, time, s.shape[0])
        alarms: list[Alarm] = []
        for start in range(0, s.shape[0], self._filter.block):
            stop = min(start + self._filter.block, s.shape[0])
            z = np.empty((self.generator.n_residuals, stop - start))
            alarms += self._block(s[start:stop], times[start:stop], z, None)
        return alarms

    def _block_times(self, data: object, time: Sequence[float] | None, N: int) -> np.ndarray:
        if isinstance(data, IOData):
            times = np.asarray(data.time, dtype=float)
        elif time is not None:
            times = np.asarray(time, dtype=float).reshape(-1)
            if times.size != N:
                raise DataError(f"time has {times.size} entries for {N} samples.")
        else:
            first = (self._t + self.Ts) if self._t is not None else 0.0
            return first + np.arange(N) * self.Ts
        step = np.diff(times)
        if not np.all(np.isfinite(times)) or np.any(step <= 0):
            k = int(np.flatnonzero(~(step > 0))[0]) + 1 if np.any(~(step > 0)) else 0
            raise DataError(f"timestamps must be finite and increasing; sample {k} is out of order.")
        if N and self._t is not None and times[0] <= self._t:
            raise DataError(
                f"timestamp {times[0]} is not after the previous one {self._t}: samples must arrive in order."
            )
        return times

    def _block(self, s: np.ndarray, times: np.ndarray, z: np.ndarray,
               stats: list[np.ndarray] | None) -> list[Alarm]:
        """One block: residuals into ``z`` (n_residuals, T), statistics into ``stats`` (n_stat, T) each."""
        gen = self.generator
        T = s.shape[0]
        r = np.empty_like(z)
        self._x = self._filter.block_into(s, self._x, r)
        z[...] = self._white @ (r - self._mean[:, None])
        k0 = self._k
        tested = max(0, min(T, self.warmup - k0))
        events = []
        for t, (test, state, (groups, cols)) in enumerate(zip(self.tests, self._states, self._plan)):
            if stats is not None:
                stats[t][:, :tested] = 0.0
            if tested == T:
                continue
            sample, which, value, st = state.block(z[self._rows[t], tested:], stats is not None)
            if stats is not None:
                stats[t][:, tested:] = st
            for k, i, v in zip(sample + tested, which, value):
                if test.per_channel:
                    res, group = gen.residuals[cols[i]], gen.groups[gen.group_index[cols[i]]]
                else:
                    group = gen.groups[groups[i]]
                    res = group
                events.append((int(k), t, int(i), Alarm(k0 + int(k), float(times[k]), test.name, group, res,
                                                        float(v), float(state.h[i]))))
        events.sort(key=lambda e: e[:3])
        alarms = [e[3] for e in events]
        span = self._history.shape[0]

        def window(stop: int) -> None:
            start = max(0, self._episode - self.lookback)
            idx = np.arange(start, stop + 1)
            inside = idx >= k0
            zw = np.empty((idx.size, gen.n_residuals))
            rw = np.empty_like(zw)
            zw[~inside] = self._history[idx[~inside] % span]
            rw[~inside] = self._history_raw[idx[~inside] % span]
            zw[inside] = z[:, idx[inside] - k0].T
            rw[inside] = (self._model_white @ r[:, idx[inside] - k0]).T
            self.diagnoses.append(self._diagnosis(stop, start, zw, rw))
            self._episode = None

        dw = self.diagnosis_window
        for k in sorted({a.index for a in alarms}):
            if self._episode is not None and self._episode + dw < k:
                window(self._episode + dw)
            if self._episode is None:
                self._episode = k
            if k - self._episode >= dw:
                window(k)
        if self._episode is not None and self._episode + dw <= k0 + T - 1:
            window(self._episode + dw)
        keep = np.arange(max(0, T - span), T)
        self._history[(k0 + keep) % span] = z[:, keep].T
        self._history_raw[(k0 + keep) % span] = (self._model_white @ r[:, keep]).T
        self._k = k0 + T
        if T:
            self._t = float(times[-1])
        return alarms

    def run(self, data: IOData | np.ndarray, time: Sequence[float] | None = None,
            statistics: bool = True) -> DetectionResult:
        """Process a whole record from a fresh start on blocks of samples (:meth:`update_block`).

        Parameters
        ----------
        data : IOData or ndarray (N, n_signals)
            Record with every signal of the generator.
        time : sequence of float, optional
            Timestamps of an array record, s, increasing (IOData carries its
            own; default ``k * Ts``).
        statistics : bool
            Whether to keep every test statistic of every sample (an array of
            N x n_statistics per test; for GLR tests it costs a logarithm per
            window length and sample). Without, ``statistics`` is empty.

        Returns
        -------
        DetectionResult
            Whitened residuals, statistics, alarms and diagnoses of the record:
            the alarms and diagnoses of :meth:`update` sample by sample, the
            residuals and statistics to rounding.

        Raises
        ------
        DataError
            Missing channels or non-finite values, another sample time, several
            experiments in one IOData, or timestamps of the wrong length or order.

        Notes
        -----
        Seed Sec. 1, subtask T3.1.4 (fault detection in large-scale systems).
        """
        s = self._signal_matrix(data)
        self.reset()
        times = self._block_times(data, time, s.shape[0])
        N = s.shape[0]
        residuals = np.empty((self.generator.n_residuals, N))
        sizes = [len(cols) if t.per_channel else len(gs) for t, (gs, cols) in zip(self.tests, self._plan)]
        stats = [np.empty((m, N)) for m in sizes] if statistics else None
        alarms: list[Alarm] = []
        for start in range(0, N, self._filter.block):
            stop = min(start + self._filter.block, N)
            part = None if stats is None else [st[:, start:stop] for st in stats]
            alarms += self._block(s[start:stop], times[start:stop], residuals[:, start:stop], part)
        table = {} if stats is None else {t.name: st.T for t, st in zip(self.tests, stats)}
        return DetectionResult(residuals.T, table, alarms, list(self.diagnoses))

    @property
    def thresholds(self) -> dict[str, np.ndarray]:
        """Thresholds per test (per channel for CUSUM, per group otherwise)."""
        return {t.name: s.h.copy() for t, s in zip(self.tests, self._states)}

    def describe(self) -> dict[str, Any]:
        """The detector's settings, JSON-safe.

        Returns
        -------
        dict
            ``false_alarm_rate``, ``alpha_per_statistic``, ``groups``,
            ``residuals`` and ``thresholds`` (test kind to a list).
        """
        return {
            "false_alarm_rate": self.false_alarm_rate,
            "alpha_per_statistic": self.alpha_per_statistic,
            "groups": list(self.generator.groups),
            "residuals": list(self.generator.residuals),
            "thresholds": {k: v.tolist() for k, v in self.thresholds.items()},
        }
