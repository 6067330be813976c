"""Sampled input/output data of one or more experiments: the :class:`IOData` container.

``IOData`` plays the role of MATLAB's ``iddata``: it holds the output and input
samples of a plant together with their sample time, start time and channel
names, validates them once at the boundary, and is the argument every
estimator of plantwise accepts. Data of several experiments that must not be
concatenated (different days, gaps, different operating points) are kept apart
as *experiments* of one object, as MATLAB's ``merge(iddata)`` does.

Objects are immutable: arrays are copied in, stored read-only, and every
operation returns a new ``IOData`` (slices share memory with their parent,
which is safe because neither can change).

This module holds the container; reading and writing DataFrames, CSV and Parquet
happen in :mod:`plantwise.data.frames` and :mod:`plantwise.data.files` (the readers the
chunk sources share), and the channel names are a
:class:`~plantwise.linalg.chunks.SignalLayout`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal, overload

import numpy as np
import pandas as pd

from plantwise.data import files
from plantwise.data._digest import sample_digest
from plantwise.data.frames import frame_channels
from plantwise.errors import DataError, FileFormatError, InsufficientDataError
from plantwise.linalg.chunks import SignalLayout
from plantwise.validation import as_matrix, as_signal, check_sample_time

__all__ = ["IOData", "Trend", "merge_experiments", "as_iodata"]

PathLike = str | os.PathLike[str]
Names = str | Sequence[str]

# Instants closer than this (in sample periods, plus the float resolution of the
# times themselves) to a requested time count as at it, so that
# time_slice(data.time[i], data.time[j]) == data[i:j] despite the rounding of
# tstart + k * Ts, also for epoch-second start times.
_TIME_TOL = 1e-9


@dataclass(frozen=True)
class _Experiment:
    """Samples of one experiment: y (N, p), u (N, m), start time in seconds and a label."""

    y: np.ndarray
    u: np.ndarray
    tstart: float
    name: str | None


class IOData:
    """Uniformly sampled input/output data of one or more experiments.

    Parameters
    ----------
    y : array_like, shape (N,) or (N, p)
        Output samples; a 1-D array is one output. At least one output is required.
    u : array_like, shape (N,) or (N, m), optional
        Input samples. ``None`` means a time series (no inputs, ``u`` has shape (N, 0)).
    Ts : float, default 1.0
        Sample time in seconds; positive and finite.
    output_names, input_names : sequence of str, optional
        Unique channel names; default ``"y0", "y1", ...`` and ``"u0", "u1", ...``.
        An input and an output may not share a name.
    tstart : float, default 0.0
        Time of the first sample in seconds.
    name : str, optional
        A label of the data set (not part of :meth:`fingerprint`).
    allow_constant : bool, default False
        Accept channels whose samples are all identical.

    Raises
    ------
    DataError
        On unequal lengths of ``y`` and ``u``, NaN or inf (naming the channel and
        the first bad sample), a bad ``Ts`` or ``tstart``, duplicate names, or a
        constant channel without ``allow_constant=True``.
    InsufficientDataError
        If there is no sample or no output.

    See Also
    --------
    IOData.merge : combine data sets into one multi-experiment ``IOData``.
    IOData.from_pandas, IOData.from_csv, IOData.from_parquet : read data.

    Notes
    -----
    Sample ``k`` of an experiment is taken at ``tstart + k * Ts``. The constant-channel
    check is made only when data enter plantwise (this constructor and the
    ``from_*`` readers) with two or more samples: a stuck sensor or a mistyped
    column carries no information about the plant, and detrending would not help,
    only turn it into zeros. Derived data (slices, detrended data, merges) may hold
    constant channels.

    Examples
    --------
    >>> import numpy as np
    >>> from plantwise.data import IOData
    >>> u = np.array([0.0, 1.0, 1.0, 1.0, 0.0])
    >>> y = np.array([0.0, 0.0, 0.5, 0.8, 0.9])
    >>> data = IOData(y, u, Ts=0.5, output_names=["T"], input_names=["FF"])
    >>> data
    IOData(N=5, outputs=('T',), inputs=('FF',), Ts=0.5, tstart=0.0)
    >>> data.y.shape, data.u.shape, data.time.tolist()
    ((5, 1), (5, 1), [0.0, 0.5, 1.0, 1.5, 2.0])
    >>> data[1:3].tstart
    0.5
    """

    __slots__ = ("_experiments", "_Ts", "_layout", "_name")
    # Indexing selects samples, so the sequence protocol would mislead.
    __iter__ = None

    _experiments: tuple[_Experiment, ...]
    _Ts: float
    _layout: SignalLayout
    _name: str | None

    def __init__(
        self,
        y: Any,
        u: Any = None,
        Ts: float = 1.0,
        output_names: Sequence[str] | None = None,
        input_names: Sequence[str] | None = None,
        tstart: float = 0.0,
        name: str | None = None,
        allow_constant: bool = False,
    ) -> None:
        y_arr = as_signal(y, "y", finite=False)
        u_arr = np.empty((y_arr.shape[0], 0)) if u is None else as_signal(u, "u", finite=False)
        if u_arr.shape[0] != y_arr.shape[0]:
            hint = ""
            if y_arr.shape[0] < y_arr.shape[1] or u_arr.shape[0] < u_arr.shape[1]:
                hint = " Channels are columns: pass arrays of shape (N, channels), e.g. y.T."
            raise DataError(
                f"y has {y_arr.shape[0]} samples but u has {u_arr.shape[0]}; inputs and "
                f"outputs must be sampled at the same instants.{hint}"
            )
        self._init_checked(
            (_Experiment(y_arr, u_arr, _check_time(tstart, "tstart"), name),),
            Ts,
            output_names,
            input_names,
            name,
            allow_constant,
        )

    # ------------------------------------------------------------------ construction

    def _init_checked(
        self,
        experiments: tuple[_Experiment, ...],
        Ts: Any,
        output_names: Sequence[str] | None,
        input_names: Sequence[str] | None,
        name: str | None,
        allow_constant: bool,
    ) -> None:
        """Validate raw experiments entering plantwise and store them."""
        first = experiments[0]
        if first.y.shape[1] == 0:
            raise InsufficientDataError("IOData needs at least one output channel; y has none.")
        layout = SignalLayout.of(first.u.shape[1], first.y.shape[1], input_names, output_names)
        outputs, inputs = layout.output_names, layout.input_names
        Ts = check_sample_time(Ts)
        if sum(e.y.shape[0] for e in experiments) == 0:
            raise InsufficientDataError("IOData needs at least one sample; the data are empty.")
        multi = len(experiments) > 1
        for index, exp in enumerate(experiments):
            where = f" of experiment {index}" if multi else ""
            _check_channels_finite(exp.y, outputs, "output", where)
            _check_channels_finite(exp.u, inputs, "input", where)
        if not allow_constant:
            _check_not_constant(experiments, outputs, inputs)
        self._assign(experiments, Ts, layout, name)

    def _assign(
        self,
        experiments: tuple[_Experiment, ...],
        Ts: float,
        layout: SignalLayout,
        name: str | None,
    ) -> None:
        if len(experiments) == 1:
            # A single experiment and its data set are one thing with one label.
            experiments = (replace(experiments[0], name=name),)
        for exp in experiments:
            exp.y.flags.writeable = False
            exp.u.flags.writeable = False
        self._experiments = experiments
        self._Ts = Ts
        self._layout = layout
        self._name = name

    def _derive(
        self,
        experiments: tuple[_Experiment, ...],
        Ts: float | None = None,
        layout: SignalLayout | None = None,
    ) -> IOData:
        """A new IOData from already validated experiments, keeping what is not given."""
        new = object.__new__(type(self))
        name = experiments[0].name if len(experiments) == 1 else self._name
        new._assign(experiments, self._Ts if Ts is None else Ts, self._layout if layout is None else layout, name)
        return new

    @classmethod
    def merge(cls, *datasets: IOData, name: str | None = None) -> IOData:
        """Combine data sets into one multi-experiment ``IOData`` (MATLAB's ``merge``).

        The experiments are kept apart, never concatenated: estimators treat each as
        a separate record, so no spurious transient joins them.

        Parameters
        ----------
        *datasets : IOData
            Data sets with identical output names, input names (same order) and ``Ts``.
            Multi-experiment data sets contribute all their experiments.
        name : str, optional
            Label of the merged data set; each experiment keeps its own label.

        Returns
        -------
        IOData
            Data whose ``experiments`` are those of ``datasets`` in order.

        Raises
        ------
        DataError
            If no data set is given, an argument is not ``IOData``, or the channel
            names or sample times differ (the message says which and how).

        Examples
        --------
        >>> import numpy as np
        >>> from plantwise.data import IOData
        >>> a = IOData(np.arange(4.0), np.arange(4.0) ** 2, Ts=0.1, name="Monday")
        >>> b = IOData(np.arange(3.0), np.arange(3.0) ** 2, Ts=0.1, tstart=60.0, name="Friday")
        >>> both = IOData.merge(a, b)
        >>> both.n_experiments, both.samples_per_experiment, both.experiment_names
        (2, (4, 3), ('Monday', 'Friday'))
        >>> both.experiments[1].tstart
        60.0
        """
        if not datasets:
            raise DataError("merge needs at least one IOData.")
        for index, data in enumerate(datasets):
            if not isinstance(data, IOData):
                raise DataError(f"merge takes IOData objects; argument {index} is {type(data).__name__}.")
        first = datasets[0]
        for index, data in enumerate(datasets[1:], start=1):
            if data.Ts != first.Ts:
                raise DataError(
                    f"cannot merge data with different sample times: dataset 0 has Ts={first.Ts!r}, "
                    f"dataset {index} has Ts={data.Ts!r}; resample one of them first."
                )
            for what, ours, theirs in (
                ("output", first.output_names, data.output_names),
                ("input", first.input_names, data.input_names),
            ):
                if ours != theirs:
                    fix = (
                        f"reorder with .channels({what}s={list(ours)})"
                        if sorted(ours) == sorted(theirs)
                        else "select common channels with .channels() or rename them"
                    )
                    raise DataError(
                        f"cannot merge data with different {what} names: dataset 0 has {ours}, "
                        f"dataset {index} has {theirs}; {fix}."
                    )
        experiments = tuple(exp for data in datasets for exp in data._experiments)
        if len(experiments) == 1 and name is None:
            name = experiments[0].name
        merged = object.__new__(cls)
        merged._assign(experiments, first.Ts, first._layout, name)
        return merged

    # ------------------------------------------------------------------ properties

    @property
    def Ts(self) -> float:
        """Sample time in seconds."""
        return self._Ts

    @property
    def name(self) -> str | None:
        """Label of the data set (of the experiment, for single-experiment data)."""
        return self._name

    @property
    def layout(self) -> SignalLayout:
        """The input and output channels (names, counts, positions)."""
        return self._layout

    @property
    def output_names(self) -> tuple[str, ...]:
        """Names of the output channels."""
        return self._layout.output_names

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the input channels (empty for a time series)."""
        return self._layout.input_names

    @property
    def n_outputs(self) -> int:
        """Number of output channels p."""
        return self._layout.n_outputs

    @property
    def n_inputs(self) -> int:
        """Number of input channels m (0 for a time series)."""
        return self._layout.n_inputs

    @property
    def n_experiments(self) -> int:
        """Number of experiments."""
        return len(self._experiments)

    @property
    def n_samples(self) -> int:
        """Total number of samples over all experiments."""
        return sum(self.samples_per_experiment)

    @property
    def samples_per_experiment(self) -> tuple[int, ...]:
        """Number of samples of each experiment."""
        return tuple(exp.y.shape[0] for exp in self._experiments)

    @property
    def experiment_names(self) -> tuple[str | None, ...]:
        """Label of each experiment."""
        return tuple(exp.name for exp in self._experiments)

    @property
    def experiments(self) -> tuple[IOData, ...]:
        """The experiments, each as single-experiment ``IOData``."""
        if len(self._experiments) == 1:
            return (self,)
        return tuple(self._derive((exp,)) for exp in self._experiments)

    @property
    def y(self) -> np.ndarray:
        """Output samples, shape (N, p), read-only (single-experiment data only)."""
        return self._single("y").y

    @property
    def u(self) -> np.ndarray:
        """Input samples, shape (N, m), read-only (single-experiment data only)."""
        return self._single("u").u

    @property
    def tstart(self) -> float:
        """Time of the first sample in seconds (single-experiment data only)."""
        return self._single("tstart").tstart

    @property
    def time(self) -> np.ndarray:
        """Sampling instants ``tstart + k * Ts`` in seconds, shape (N,) (single-experiment data only)."""
        return _time_grid(self._single("time"), self._Ts)

    def _single(self, what: str) -> _Experiment:
        if len(self._experiments) != 1:
            raise DataError(
                f"{what} is defined for single-experiment data only; this IOData holds "
                f"{len(self._experiments)} experiments: iterate over data.experiments."
            )
        return self._experiments[0]

    def __len__(self) -> int:
        return self.n_samples

    def __repr__(self) -> str:
        parts = [f"N={self.n_samples}"]
        if self.n_experiments > 1:
            parts[0] += f" in {self.n_experiments} experiments {self.samples_per_experiment}"
        parts += [f"outputs={_short_names(self.output_names)}", f"inputs={_short_names(self.input_names)}"]
        parts.append(f"Ts={self._Ts!r}")
        if self.n_experiments == 1:
            parts.append(f"tstart={self._experiments[0].tstart!r}")
        if self._name is not None:
            parts.append(f"name={self._name!r}")
        return f"IOData({', '.join(parts)})"

    # ------------------------------------------------------------------ selection

    def __getitem__(self, index: slice) -> IOData:
        """Select samples with a slice, ``data[i:j]`` or ``data[i:j:step]`` (step multiplies ``Ts``)."""
        if not isinstance(index, slice):
            raise DataError(
                f"IOData is indexed by a slice of samples, e.g. data[10:20]; got {index!r}. "
                "Select channels with data.channels(outputs=..., inputs=...)."
            )
        exp = self._single("slicing")
        n = exp.y.shape[0]
        try:
            start, stop, step = index.indices(n)
        except TypeError:
            raise DataError(f"slice bounds must be integers (sample indices); got {index!r}.") from None
        if step < 0:
            raise DataError(f"a slice of IOData needs a positive step; got {index.step}.")
        if len(range(start, stop, step)) == 0:
            raise InsufficientDataError(
                f"data[{_slice_text(index)}] selects no samples of the {n} available."
            )
        sub = _Experiment(
            exp.y[start:stop:step], exp.u[start:stop:step], exp.tstart + start * self._Ts, exp.name
        )
        return self._derive((sub,), Ts=self._Ts * step)

    def samples(self, start: int = 0, stop: int | None = None) -> IOData:
        """Samples ``start <= k < stop`` by index, as ``data[start:stop]``.

        ``tstart`` of the result is the time of sample ``start``. Negative indices
        count from the end, as in Python slicing.

        Raises
        ------
        DataError
            On multi-experiment data.
        InsufficientDataError
            If no sample is selected.
        """
        return self[start:stop]

    def time_slice(self, t0: float | None = None, t1: float | None = None) -> IOData:
        """Samples taken at times ``t0 <= t < t1`` in seconds (``None``: open end).

        Raises
        ------
        DataError
            On multi-experiment data or a non-numeric/NaN bound.
        InsufficientDataError
            If no sample lies in ``[t0, t1)``.

        Examples
        --------
        >>> import numpy as np
        >>> from plantwise.data import IOData
        >>> data = IOData(np.sin(np.arange(10.0)), Ts=0.5, tstart=2.0)
        >>> data.time_slice(3.0, 4.0).time.tolist()
        [3.0, 3.5]
        """
        exp = self._single("time_slice")
        n = exp.y.shape[0]
        start = 0 if t0 is None else _first_sample_at(_check_time(t0, "t0", True), exp.tstart, self._Ts, n)
        stop = n if t1 is None else _first_sample_at(_check_time(t1, "t1", True), exp.tstart, self._Ts, n)
        if stop <= start:
            last = exp.tstart + (n - 1) * self._Ts
            raise InsufficientDataError(
                f"time_slice({t0}, {t1}) selects no samples; the data cover "
                f"[{exp.tstart!r}, {last!r}] s with Ts={self._Ts!r} s."
            )
        return self[start:stop]

    def channels(self, outputs: Names | None = None, inputs: Names | None = None) -> IOData:
        """Select and reorder channels by name; ``None`` keeps all of that kind.

        Works on multi-experiment data. ``inputs=()`` gives a time series.

        Raises
        ------
        DataError
            On an unknown or repeated name (the message lists the valid names).
        InsufficientDataError
            If no output is selected.

        Examples
        --------
        >>> import numpy as np
        >>> from plantwise.data import IOData
        >>> data = IOData(np.eye(3), np.ones((3, 1)), output_names=["a", "b", "c"], allow_constant=True)
        >>> data.channels(outputs=["c", "a"], inputs=()).output_names
        ('c', 'a')
        """
        out_idx = self._layout.indices(outputs, "output")
        in_idx = self._layout.indices(inputs, "input")
        if not out_idx:
            raise InsufficientDataError("select at least one output channel.")
        experiments = tuple(
            _Experiment(exp.y[:, out_idx], exp.u[:, in_idx], exp.tstart, exp.name)
            for exp in self._experiments
        )
        layout = SignalLayout(
            tuple(self.input_names[i] for i in in_idx), tuple(self.output_names[i] for i in out_idx)
        )
        return self._derive(experiments, layout=layout)

    def split(self, fraction: float = 0.7) -> tuple[IOData, IOData]:
        """Split into estimation and validation data by sample count.

        The first ``round(fraction * N)`` samples are the estimation data, the
        rest the validation data (``tstart`` continues).

        Raises
        ------
        DataError
            If ``fraction`` is not in (0, 1) or the data hold several experiments.
        InsufficientDataError
            If either part would have fewer than 2 samples.

        Examples
        --------
        >>> import numpy as np
        >>> from plantwise.data import IOData
        >>> est, val = IOData(np.arange(10.0)).split(0.7)
        >>> len(est), len(val), val.tstart
        (7, 3, 7.0)
        """
        exp = self._single("split")
        try:
            fraction = float(fraction)
        except (TypeError, ValueError):
            raise DataError(f"fraction must be a number in (0, 1); got {fraction!r}.") from None
        if not 0.0 < fraction < 1.0:
            raise DataError(f"fraction must be in (0, 1); got {fraction!r}.")
        n = exp.y.shape[0]
        n_est = round(fraction * n)
        if min(n_est, n - n_est) < 2:
            raise InsufficientDataError(
                f"split({fraction}) of {n} samples gives {n_est} estimation and {n - n_est} "
                "validation samples; each part needs at least 2. Use more data or another fraction."
            )
        return self[:n_est], self[n_est:]

    # ------------------------------------------------------------------ trends

    def trend(self, kind: Literal["constant", "linear"] = "constant") -> Trend:
        """Least-squares trend of every channel of every experiment (MATLAB's ``getTrend``).

        Parameters
        ----------
        kind : {"constant", "linear"}
            ``"constant"`` fits the mean, ``"linear"`` a straight line in time.

        Returns
        -------
        Trend
            Offsets and slopes; ``trend.remove(data)`` detrends, ``trend.restore(data)``
            adds the trend back, also to other data with the same channels (e.g. the
            validation data, or a model's simulated output).
        """
        if kind not in ("constant", "linear"):
            raise DataError(f"kind must be 'constant' or 'linear'; got {kind!r}.")
        fits = [
            [_fit_line(x, self._Ts, linear=kind == "linear") for x in (exp.y, exp.u)]
            for exp in self._experiments
        ]
        return Trend(
            kind=kind,
            output_names=self.output_names,
            input_names=self.input_names,
            tref=tuple(exp.tstart for exp in self._experiments),
            output_offset=np.array([f[0][0] for f in fits]),
            output_slope=np.array([f[0][1] for f in fits]),
            input_offset=np.array([f[1][0] for f in fits]),
            input_slope=np.array([f[1][1] for f in fits]),
        )

    @overload
    def detrend(
        self, kind: Literal["constant", "linear"] = ..., return_trend: Literal[False] = ...
    ) -> IOData: ...

    @overload
    def detrend(
        self, kind: Literal["constant", "linear"] = ..., *, return_trend: Literal[True]
    ) -> tuple[IOData, Trend]: ...

    def detrend(
        self, kind: Literal["constant", "linear"] = "constant", return_trend: bool = False
    ) -> IOData | tuple[IOData, Trend]:
        """Remove the mean (``"constant"``) or a straight line (``"linear"``) from each channel.

        Each experiment is detrended on its own, as ``scipy.signal.detrend`` does
        along the time axis.

        Parameters
        ----------
        kind : {"constant", "linear"}
            Trend to remove.
        return_trend : bool, default False
            Also return the removed :class:`Trend`, so that ``trend.restore(...)``
            can add it back.

        Returns
        -------
        IOData or (IOData, Trend)
            Detrended data (constant channels allowed), and the trend if requested.

        Examples
        --------
        >>> import numpy as np
        >>> from plantwise.data import IOData
        >>> data = IOData(np.array([1.0, 2.0, 4.0]), np.array([3.0, 5.0, 7.0]))
        >>> dt, trend = data.detrend("linear", return_trend=True)
        >>> np.round(dt.u.ravel(), 12).tolist(), trend.input_slope.tolist()
        ([0.0, 0.0, 0.0], [[2.0]])
        >>> np.allclose(trend.restore(dt).y, data.y)
        True
        """
        trend = self.trend(kind)
        detrended = trend.remove(self)
        return (detrended, trend) if return_trend else detrended

    # ------------------------------------------------------------------ fingerprint

    def fingerprint(self) -> str:
        """Stable SHA-256 hex digest of the data, for provenance of estimated models.

        The digest covers, per experiment, the float64 little-endian samples of y
        and u (row by row) and their shapes and start times, and the channel names
        and ``Ts``. It does not depend on memory layout, the dtype the data were
        given in, the Python process, or the ``name`` labels. ``-0.0`` counts as
        ``0.0``.

        Examples
        --------
        >>> import numpy as np
        >>> from plantwise.data import IOData
        >>> a = IOData(np.arange(6).reshape(3, 2), Ts=0.1)
        >>> b = IOData(np.asfortranarray(np.arange(6.0).reshape(3, 2)), Ts=0.1, name="copy")
        >>> a.fingerprint() == b.fingerprint()
        True
        >>> len(a.fingerprint())
        64
        """
        header = {
            "format": "plantwise.IOData.fingerprint",
            "version": 1,
            "Ts": self._Ts,
            "outputs": list(self.output_names),
            "inputs": list(self.input_names),
            "experiments": [
                {"y": list(exp.y.shape), "u": list(exp.u.shape), "tstart": exp.tstart + 0.0}
                for exp in self._experiments
            ],
        }
        return sample_digest(header, [arr for exp in self._experiments for arr in (exp.y, exp.u)])

    # ------------------------------------------------------------------ pandas

    @classmethod
    def from_pandas(
        cls,
        df: pd.DataFrame,
        *,
        outputs: Names,
        inputs: Names = (),
        Ts: float | None = None,
        name: str | None = None,
        allow_constant: bool = False,
    ) -> IOData:
        """Build ``IOData`` from columns of a DataFrame.

        Parameters
        ----------
        df : pandas.DataFrame
            One row per sample.
        outputs, inputs : str or sequence of str
            Column names of the outputs and inputs (keyword-only); they become the channel names.
        Ts : float, optional
            Sample time in seconds. If given, the index is not used (the data start at
            ``tstart=0``). If omitted, ``Ts`` and ``tstart`` come from the index, which
            must be uniformly sampled: numeric (seconds), ``DatetimeIndex`` (``tstart``
            in seconds since 1970-01-01 UTC; naive times are taken as UTC) or
            ``TimedeltaIndex``.
        name : str, optional
            Label of the data set.
        allow_constant : bool, default False
            Accept constant channels (see :class:`IOData`).

        Returns
        -------
        IOData
            One experiment.

        Raises
        ------
        DataError
            On missing columns (listing the available ones), non-numeric columns,
            NaN, a non-uniform index, or an index without times when ``Ts`` is omitted.

        Examples
        --------
        >>> import pandas as pd
        >>> from plantwise.data import IOData
        >>> df = pd.DataFrame({"FF": [0.0, 1.0, 1.0], "p": [5.0, 5.2, 5.3]},
        ...                   index=pd.Index([10.0, 10.5, 11.0], name="t"))
        >>> data = IOData.from_pandas(df, outputs="p", inputs="FF")
        >>> data.Ts, data.tstart
        (0.5, 10.0)
        >>> data.to_pandas().columns.tolist()
        ['FF', 'p']
        """
        got = frame_channels(df, outputs=outputs, inputs=inputs, Ts=Ts)
        data = object.__new__(cls)
        data._init_checked(
            (_Experiment(got.y, got.u, got.tstart, name),), got.Ts, got.output_names, got.input_names, name,
            allow_constant,
        )
        return data

    def to_pandas(self) -> pd.DataFrame:
        """A DataFrame with a float ``time`` index (seconds) and columns inputs then outputs.

        Single-experiment data only; ``IOData.from_pandas(df, outputs=..., inputs=...)``
        restores the data exactly.

        Returns
        -------
        pandas.DataFrame
        """
        return self._frame("to_pandas")

    def _frame(self, what: str) -> pd.DataFrame:
        exp = self._single(what)
        return pd.DataFrame(
            np.hstack([exp.u, exp.y]),
            index=pd.Index(_time_grid(exp, self._Ts), name="time"),
            columns=list(self.input_names + self.output_names),
        )

    # ------------------------------------------------------------------ files

    @classmethod
    def from_csv(
        cls,
        path: PathLike,
        *,
        outputs: Names,
        inputs: Names = (),
        Ts: float | None = None,
        time_column: str | None = None,
        name: str | None = None,
        allow_constant: bool = False,
    ) -> IOData:
        """Read ``IOData`` from a CSV file with a header row (:func:`plantwise.data.files.read_csv`).

        Parameters
        ----------
        path : str or path-like
            The CSV file.
        outputs, inputs : str or sequence of str
            Column names of the outputs and inputs (keyword-only).
        Ts : float, optional
            Sample time in seconds; if given, ``time_column`` is not used and the
            data start at ``tstart=0``.
        time_column : str, optional
            Column with the sampling instants, numeric seconds or ISO 8601
            timestamps; ``Ts`` and ``tstart`` are inferred from it as in
            :meth:`from_pandas`. One of ``Ts`` and ``time_column`` is needed.
        name : str, optional
            Label of the data set.
        allow_constant : bool, default False
            Accept constant channels (see :class:`IOData`).

        Returns
        -------
        IOData
            One experiment.

        Raises
        ------
        FileFormatError
            If the file is missing, empty or unparsable, or a column is missing,
            non-numeric, or holds NaN; the message starts with the path.
        """
        table = files.read_csv(path, outputs=outputs, inputs=inputs, Ts=Ts, time_column=time_column)
        return cls._from_file(table, name, allow_constant)

    def to_csv(self, path: PathLike, time_column: str = "time") -> None:
        """Write single-experiment data as CSV: a time column (seconds), inputs, outputs.

        ``IOData.from_csv(path, outputs=..., inputs=..., time_column=time_column)`` restores
        the data exactly (floats are written with round-trip precision).

        Parameters
        ----------
        path : str or path-like
            The file to write.
        time_column : str, default "time"
            Name of the time column.

        Returns
        -------
        None

        Raises
        ------
        DataError
            On multi-experiment data (write each experiment, or use :meth:`to_parquet`)
            or if a channel is named ``time_column``.
        """
        self._check_reserved((time_column,))
        frame = self._frame("to_csv")
        frame.index.name = time_column
        files.write_csv(path, frame)

    @classmethod
    def from_parquet(
        cls,
        path: PathLike,
        *,
        outputs: Names | None = None,
        inputs: Names = (),
        Ts: float | None = None,
        time_column: str | None = None,
        name: str | None = None,
        allow_constant: bool = False,
    ) -> IOData:
        """Read ``IOData`` from a Parquet file (:func:`plantwise.data.files.read_parquet`).

        A file written by :meth:`to_parquet` records ``Ts``, start times, experiments,
        names and the input/output roles, so ``IOData.from_parquet(path)`` restores
        the data exactly. Other files are read like :meth:`from_csv`.

        Parameters
        ----------
        path : str or path-like
            The Parquet file.
        outputs, inputs : str or sequence of str, optional
            Columns to use as outputs and inputs (keyword-only). Omit both to take the
            roles stored by :meth:`to_parquet`; given, they replace those roles.
        Ts, time_column : optional
            Timing as in :meth:`from_csv`. Given for a file written by
            :meth:`to_parquet`, they replace its stored timing and experiments.
        name : str, optional
            Label of the data set; defaults to the stored one.
        allow_constant : bool, default False
            Accept constant channels (see :class:`IOData`).

        Returns
        -------
        IOData
            The stored experiments, or one experiment for other files.

        Raises
        ------
        FileFormatError
            If the file is missing or not Parquet, its plantwise metadata are corrupt,
            or a column is missing, non-numeric or holds NaN; the message starts
            with the path.
        """
        table = files.read_parquet(path, outputs=outputs, inputs=inputs, Ts=Ts, time_column=time_column)
        return cls._from_file(table, name, allow_constant)

    def to_parquet(self, path: PathLike, time_column: str = "time") -> None:
        """Write the data (all experiments) as Parquet with their plantwise metadata.

        Columns: ``experiment`` (index of the experiment), ``time_column`` (seconds),
        the inputs, then the outputs, all readable by any Parquet tool. The schema
        metadata (key ``plantwise``, JSON) hold ``Ts``, start times, sample counts,
        names and roles, so ``IOData.from_parquet(path)`` restores the data exactly.

        Parameters
        ----------
        path : str or path-like
            The file to write.
        time_column : str, default "time"
            Name of the time column.

        Returns
        -------
        None

        Raises
        ------
        DataError
            If a channel is named ``experiment`` or ``time_column``.

        Examples
        --------
        >>> import numpy as np, tempfile, os
        >>> from plantwise.data import IOData
        >>> data = IOData(np.arange(5.0), np.arange(5.0) ** 2, Ts=0.2, name="step")
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     path = os.path.join(tmp, "step.parquet")
        ...     data.to_parquet(path)
        ...     IOData.from_parquet(path).fingerprint() == data.fingerprint()
        True
        """
        self._check_reserved((files.EXPERIMENT_COLUMN, time_column))
        columns = {
            files.EXPERIMENT_COLUMN: np.repeat(
                np.arange(self.n_experiments, dtype=np.int64), self.samples_per_experiment
            ),
            time_column: np.concatenate([_time_grid(exp, self._Ts) for exp in self._experiments]),
        }
        for what, names in (("u", self.input_names), ("y", self.output_names)):
            stacked = np.concatenate([getattr(exp, what) for exp in self._experiments])
            columns.update({channel: stacked[:, j] for j, channel in enumerate(names)})
        meta = {
            "format": files.PARQUET_FORMAT,
            "version": 1,
            "Ts": self._Ts,
            "output_names": list(self.output_names),
            "input_names": list(self.input_names),
            "tstart": [exp.tstart for exp in self._experiments],
            "samples_per_experiment": list(self.samples_per_experiment),
            "experiment_names": list(self.experiment_names),
            "name": self._name,
            "time_column": time_column,
        }
        files.write_parquet(path, columns, meta)

    def _check_reserved(self, reserved: Sequence[str]) -> None:
        clash = sorted(set(reserved) & set(self.input_names + self.output_names))
        if clash:
            raise DataError(
                f"channel names {clash} clash with the file's own columns {list(reserved)}; "
                "rename the channel (or pass another time_column=...)."
            )

    @classmethod
    def _from_file(cls, table: files.FileData, name: str | None, allow_constant: bool) -> IOData:
        """Validate samples read from a file; errors become FileFormatError naming it."""
        try:
            experiments = tuple(
                _Experiment(y, u, _check_time(t0, "tstart"), exp_name) for y, u, t0, exp_name in table.experiments
            )
            data = object.__new__(cls)
            data._init_checked(
                experiments, table.Ts, table.output_names, table.input_names,
                table.name if name is None else name, allow_constant,
            )
        except FileFormatError:
            raise
        except DataError as exc:
            raise FileFormatError(f"{table.path}: {exc}") from None
        return data


def as_iodata(data: Any) -> IOData:
    """Accept an ``IOData`` or a tuple ``(y, u)`` of arrays (constant channels allowed).

    Parameters
    ----------
    data : IOData or tuple (y, u)
        Outputs first, as ``IOData(y, u)`` takes them; ``u`` may be ``None``.

    Returns
    -------
    IOData
        ``data`` itself, or the arrays as single-experiment data with ``Ts = 1``.

    Raises
    ------
    DataError
        For anything else (the message names the readers).
    """
    if isinstance(data, IOData):
        return data
    if isinstance(data, tuple) and len(data) == 2:
        return IOData(data[0], data[1], allow_constant=True)
    raise DataError(
        "data must be an IOData or a tuple (y, u) of arrays; build an IOData from "
        "pandas/CSV/Parquet with IOData.from_pandas / from_csv / from_parquet."
    )


def merge_experiments(*datasets: IOData, name: str | None = None) -> IOData:
    """Combine data sets into one multi-experiment ``IOData``; see :meth:`IOData.merge`.

    Parameters
    ----------
    *datasets : IOData
        Data sets with the same channels and ``Ts``.
    name : str, optional
        Label of the merged data set.

    Returns
    -------
    IOData
    """
    return IOData.merge(*datasets, name=name)


@dataclass(frozen=True, eq=False)
class Trend:
    """Offsets and slopes removed from data, per experiment and channel (MATLAB's ``TrendInfo``).

    The trend of a channel in experiment ``e`` at time ``t`` (seconds) is
    ``offset[e] + slope[e] * (t - tref[e])``. It is evaluated at the sampling
    instants of the data it is applied to, so it also fits slices of the
    original data and other data sampled on the same clock.

    Parameters
    ----------
    kind : str
        ``"constant"`` or ``"linear"`` (informative; slopes of a constant trend are 0).
    output_names, input_names : tuple of str
        Channels the trend refers to.
    tref : tuple of float
        Reference time of each experiment (its ``tstart``) in seconds.
    output_offset, output_slope : ndarray, shape (n_experiments, p)
        Output trend values at ``tref`` and slopes in units per second.
    input_offset, input_slope : ndarray, shape (n_experiments, m)
        The same for the inputs.
    """

    kind: str
    output_names: tuple[str, ...]
    input_names: tuple[str, ...]
    tref: tuple[float, ...]
    output_offset: np.ndarray
    output_slope: np.ndarray
    input_offset: np.ndarray
    input_slope: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "output_names", tuple(str(n) for n in self.output_names))
        object.__setattr__(self, "input_names", tuple(str(n) for n in self.input_names))
        object.__setattr__(self, "tref", tuple(_check_time(t, "tref") for t in self.tref))
        for field, names in (
            ("output_offset", self.output_names),
            ("output_slope", self.output_names),
            ("input_offset", self.input_names),
            ("input_slope", self.input_names),
        ):
            arr = as_matrix(getattr(self, field), field, (len(self.tref), len(names)), error=DataError)
            arr.flags.writeable = False
            object.__setattr__(self, field, arr)

    def remove(self, data: IOData) -> IOData:
        """Subtract the trend from the matching channels of ``data``."""
        return self._apply(data, np.subtract)

    def restore(self, data: IOData) -> IOData:
        """Add the trend back to ``data`` (all or some of the trend's channels, same experiments)."""
        return self._apply(data, np.add)

    def _apply(self, data: IOData, combine: np.ufunc) -> IOData:
        if data.n_experiments != len(self.tref):
            raise DataError(
                f"the trend has {len(self.tref)} experiment(s) but the data have "
                f"{data.n_experiments}; apply it to data with the same experiments."
            )
        layout = SignalLayout(self.input_names, self.output_names)
        out_idx = layout.indices(data.output_names, "output", "trend output")
        in_idx = layout.indices(data.input_names, "input", "trend input")
        experiments = []
        for e, exp in enumerate(data._experiments):
            # Time since the trend's reference, formed before adding k * Ts so that
            # data starting at tref get exactly the fitted line.
            elapsed = (exp.tstart - self.tref[e]) + data.Ts * np.arange(exp.y.shape[0])
            channels = []
            for x, offset, slope, idx in (
                (exp.y, self.output_offset, self.output_slope, out_idx),
                (exp.u, self.input_offset, self.input_slope, in_idx),
            ):
                trend = np.multiply.outer(elapsed, slope[e, idx])
                trend += offset[e, idx]
                channels.append(combine(x, trend, out=trend))
            experiments.append(_Experiment(channels[0], channels[1], exp.tstart, exp.name))
        return data._derive(tuple(experiments))


# ---------------------------------------------------------------------- helpers


def _check_channels_finite(x: np.ndarray, names: tuple[str, ...], what: str, where: str) -> None:
    bad = ~np.isfinite(x)
    if bad.any():
        sample, channel = np.argwhere(bad)[0]
        raise DataError(
            f"{what} {names[channel]!r} contains NaN or inf at sample {sample}{where} "
            f"({int(bad[:, channel].sum())} bad samples in that channel); remove or interpolate "
            "them, or cut the record at the gap and merge the pieces with IOData.merge."
        )


def _check_not_constant(
    experiments: tuple[_Experiment, ...], outputs: tuple[str, ...], inputs: tuple[str, ...]
) -> None:
    if sum(exp.y.shape[0] for exp in experiments) < 2:
        return
    constant = []
    for what, names, field in (("output", outputs, "y"), ("input", inputs, "u")):
        arrays = [getattr(exp, field) for exp in experiments]
        level = arrays[0][0]
        candidates = np.arange(level.size)
        for arr in arrays:
            # A short prefix rules out almost every varying channel at little cost.
            for block in (arr[:64], arr):
                candidates = candidates[(block[:, candidates] == level[candidates]).all(axis=0)]
        constant += [f"{what} {names[j]!r} (always {float(level[j])!r})" for j in candidates]
    if constant:
        raise DataError(
            f"constant channels: {', '.join(constant)}. A constant channel carries no "
            "information about the plant (this is not a detrending problem: detrending would "
            "only turn it into zeros). Leave it out, or pass allow_constant=True to keep it."
        )


def _check_time(value: Any, name: str, allow_inf: bool = False) -> float:
    try:
        t = float(value)
    except (TypeError, ValueError):
        raise DataError(f"{name} must be a time in seconds; got {value!r}.") from None
    if np.isnan(t) or (np.isinf(t) and not allow_inf):
        raise DataError(f"{name} must be a finite time in seconds; got {value!r}.")
    return t


def _time_grid(exp: _Experiment, Ts: float) -> np.ndarray:
    return exp.tstart + Ts * np.arange(exp.y.shape[0])


def _first_sample_at(t: float, tstart: float, Ts: float, n: int) -> int:
    """Index of the first sample taken at or after ``t``, clipped to [0, n]."""
    t = min(max(t, tstart - Ts), tstart + n * Ts)
    slack = _TIME_TOL + 4 * float(np.spacing(max(abs(t), abs(tstart)))) / Ts
    return int(np.clip(np.ceil((t - tstart) / Ts - slack), 0, n))


def _fit_line(x: np.ndarray, Ts: float, linear: bool) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares value at the first sample and slope per second of each column of ``x``."""
    n = x.shape[0]
    mean = x.mean(axis=0)
    if not linear or n < 2:
        return mean, np.zeros_like(mean)
    k = np.arange(n) - (n - 1) / 2
    # k sums to zero, so k @ x equals k @ (x - mean) without the copy.
    slope_per_sample = (k @ x) / (n * (n * n - 1) / 12)
    return mean - slope_per_sample * (n - 1) / 2, slope_per_sample / Ts


def _short_names(names: tuple[str, ...], limit: int = 6) -> str:
    if len(names) <= limit:
        return repr(names)
    shown = ", ".join(repr(n) for n in names[: limit - 2])
    return f"({len(names)} channels: {shown}, ..., {names[-1]!r})"


def _slice_text(index: slice) -> str:
    text = ":".join("" if v is None else str(v) for v in (index.start, index.stop, index.step))
    return text.removesuffix(":")
