"""pandas DataFrames as sampled data: channels and timing of the columns of a frame.

The conversions behind ``IOData.from_pandas`` / ``IOData.to_pandas`` and, through them,
the CSV and Parquet readers of :mod:`plantwise.data.files`: numeric columns become
float channels (nullable values become NaN, which the container then reports), and a
uniformly sampled index of times gives the sample time and the start time.
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from plantwise.errors import DataError, InsufficientDataError

__all__ = ["FrameChannels", "frame_channels", "column_list", "require_columns", "parse_time_column"]

# Relative deviation of one time step from the typical (median) step that still counts as
# uniform sampling (timestamp rounding, not logger jitter).
_UNIFORM_RTOL = 1e-6

Names = str | Sequence[str]


class FrameChannels(NamedTuple):
    """Output and input samples read from the columns of a frame, with their timing."""

    y: np.ndarray
    u: np.ndarray
    Ts: float
    tstart: float
    output_names: list[str]
    input_names: list[str]


def column_list(columns: Names, what: str) -> list[Any]:
    """``columns`` (one name or a sequence) as a list; DataError naming ``what`` otherwise."""
    if isinstance(columns, str):
        return [columns]
    try:
        return list(columns)
    except TypeError:
        raise DataError(f"{what} must be a column name or a sequence of names; got {columns!r}.") from None


def require_columns(available: Any, wanted: Sequence[Any], where: str, error: type[DataError]) -> None:
    """Raise ``error`` listing the available columns if one of ``wanted`` is missing."""
    missing = [c for c in wanted if c not in available]
    if missing:
        raise error(f"{where}: no column(s) {missing}; available columns are {list(available)}.")


def frame_channels(df: pd.DataFrame, *, outputs: Names, inputs: Names = (), Ts: float | None = None) -> FrameChannels:
    """The output and input columns of ``df`` as float arrays, and ``Ts`` and ``tstart``.

    With ``Ts`` given the index is not used (``tstart = 0``); otherwise both come from the
    index, which must be uniformly sampled (see ``IOData.from_pandas``).
    """
    if not isinstance(df, pd.DataFrame):
        raise DataError(f"from_pandas needs a pandas.DataFrame; got {type(df).__name__}.")
    out_cols = column_list(outputs, "outputs")
    in_cols = column_list(inputs, "inputs")
    require_columns(df.columns, out_cols + in_cols, "the DataFrame", DataError)
    if Ts is None:
        Ts, tstart = _index_timing(df.index)
    else:
        tstart = 0.0
    return FrameChannels(
        channel_array(df, out_cols), channel_array(df, in_cols), Ts, tstart,
        [str(c) for c in out_cols], [str(c) for c in in_cols],
    )


def channel_array(df: pd.DataFrame, columns: list[Any]) -> np.ndarray:
    """Columns of ``df`` as a fresh float array (N, len(columns)), refusing non-numeric data."""
    # Column-major, so that each column is written contiguously.
    out = np.empty((len(columns), len(df))).T
    for j, column in enumerate(columns):
        series = df[column]
        if isinstance(series, pd.DataFrame):
            raise DataError(f"the DataFrame has several columns named {column!r}.")
        if pd.api.types.is_numeric_dtype(series) and not pd.api.types.is_complex_dtype(series):
            # astype maps the missing values of nullable dtypes to NaN and, unlike
            # to_numpy(na_value=...), does not copy float columns first.
            out[:, j] = series.astype(float).to_numpy()
            continue
        if not (pd.api.types.is_object_dtype(series) or pd.api.types.is_string_dtype(series)):
            raise DataError(f"column {column!r} has dtype {series.dtype}; channels must be numeric.")
        numeric = pd.to_numeric(series, errors="coerce")
        bad = np.flatnonzero(numeric.isna().to_numpy() & series.notna().to_numpy())
        if bad.size:
            row = int(bad[0])
            raise DataError(
                f"column {column!r} is not numeric: row {row} (index {df.index[row]!r}) "
                f"holds {series.iloc[row]!r}."
            )
        out[:, j] = numeric.astype(float).to_numpy()
    return out


def parse_time_column(series: pd.Series, column: str) -> pd.Index:
    """A column of sampling instants (numeric seconds or ISO 8601 timestamps) as an index."""
    if pd.api.types.is_numeric_dtype(series) or pd.api.types.is_datetime64_any_dtype(series):
        return pd.Index(series, name=column)
    try:
        return pd.DatetimeIndex(pd.to_datetime(series, format="ISO8601"), name=column)
    except (ValueError, TypeError):
        raise DataError(
            f"time column {column!r} holds neither numbers (seconds) nor ISO 8601 timestamps "
            f"(first value {series.iloc[0]!r}); parse it yourself and use IOData.from_pandas."
        ) from None


def _index_timing(index: pd.Index) -> tuple[float, float]:
    """Sample time and start time in seconds of a uniformly sampled time index."""
    what = "the time index" if index.name is None else f"the time index {index.name!r}"
    # pandas' default row numbers are an unnamed RangeIndex; a named one holds times
    # (pandas turns integer times 0, 1, 2, ... into a RangeIndex of its own accord).
    default_rows = isinstance(index, pd.RangeIndex) and index.name is None
    if default_rows or not (
        isinstance(index, pd.DatetimeIndex | pd.TimedeltaIndex)
        or (pd.api.types.is_numeric_dtype(index) and not pd.api.types.is_bool_dtype(index))
    ):
        kind = "the default row numbers" if default_rows else f"an index of dtype {index.dtype}"
        raise DataError(
            f"cannot infer Ts from {kind} of the DataFrame; pass Ts=... or set an index of "
            "times (seconds, datetime or timedelta)."
        )
    n = len(index)
    if n < 2:
        raise InsufficientDataError(f"cannot infer Ts from {n} sample(s); pass Ts=....")
    if isinstance(index, pd.DatetimeIndex | pd.TimedeltaIndex):
        if index.hasnans:
            raise DataError(f"{what} contains missing times (NaT).")
        ticks = index.as_unit("ns").asi8
        _check_uniform(ticks - ticks[0], 1e-9, what)
        tstart = index[0].timestamp() if isinstance(index, pd.DatetimeIndex) else index[0].total_seconds()
        # Integer nanoseconds give the correctly rounded Ts, e.g. exactly 0.1 for 100 ms.
        return float(Fraction(int(ticks[-1] - ticks[0]), (n - 1) * 10**9)), float(tstart)
    t = index.to_numpy(dtype=float)
    if not np.all(np.isfinite(t)):
        raise DataError(f"{what} contains NaN or inf.")
    _check_uniform(t, 1.0, what)
    return _exact_step(t), float(t[0])


def _check_uniform(ticks: np.ndarray, seconds_per_tick: float, what: str) -> None:
    steps = np.diff(ticks)
    # The median locates a gap or a repeated time stamp where it is; the mean would not.
    typical = float(np.median(steps))
    # Float times (e.g. epoch seconds) are only as fine as their spacing.
    tolerance = _UNIFORM_RTOL * abs(typical) + 4 * float(np.spacing(np.max(np.abs(ticks))))
    bad = np.flatnonzero(np.abs(steps - typical) > tolerance)
    if typical <= 0 or bad.size:
        row = int(bad[0]) if bad.size else 0
        raise DataError(
            f"{what} is not uniformly sampled: from row {row} to {row + 1} the step is "
            f"{float(steps[row]) * seconds_per_tick!r} s, but the typical step is "
            f"{typical * seconds_per_tick!r} s. "
            "Resample to a uniform grid (e.g. DataFrame.resample), cut the record at gaps and "
            "merge the pieces with IOData.merge, or pass Ts=... to ignore the times."
        )


def _exact_step(t: np.ndarray) -> float:
    """The simplest sample time that regenerates the float times ``t`` to their resolution.

    The times are ``t[0] + Ts * k`` rounded to floats, so every step within about
    one float spacing of ``t`` divided by N fits them equally well. Of those, the
    one with the shortest decimal form is taken: 0.1 s read back from epoch-second
    time stamps is 0.1, and data written by plantwise read back bit-identical.
    """
    n = len(t)
    step = (t[-1] - t[0]) / (n - 1)
    k = np.arange(n)
    resolution = 2 * float(np.spacing(max(abs(t[0]), abs(t[-1]))))
    for digits in range(1, 18):
        candidate = float(f"{step:.{digits}g}")
        if abs(t[0] + candidate * (n - 1) - t[-1]) <= resolution and (
            np.max(np.abs(t[0] + candidate * k - t)) <= resolution
        ):
            return candidate
    return float(step)
