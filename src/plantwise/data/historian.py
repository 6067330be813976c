"""Historian exports: records at one sample time with gaps, turned into multi-experiment data.

A plant historian exports months of samples with a time column: rows go missing, values are
NaN while a sensor is off line, rows repeat or arrive out of order, and time stamps jitter
around the nominal grid. :func:`segment_record` puts the rows on the grid ``t0 + k Ts`` and
splits the record at every gap it is not told to fill, so that each stretch of complete
samples becomes one experiment of an :class:`~plantwise.data.IOData` that keeps its start
time; :func:`read_historian` does the same for a CSV or Parquet file. What was found on the
way (repeated, out-of-order and off-grid rows, gaps, filled samples, segments too short to
keep) is listed in :attr:`Segmentation.events`, with the file line where there is one.

This is the data handling behind seed Sec. 1 (task T3.1.2, identification from routine
operating data): routine data are what a plant has in quantity, and they come this way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from plantwise.data.iodata import IOData
from plantwise.errors import DataError, FileFormatError, InsufficientDataError
from plantwise.validation import check_order

__all__ = ["RecordEvent", "Segment", "Segmentation", "segment_record", "read_historian"]

# A time stamp farther than this (in sample periods) from the grid is off grid, not jitter.
_GRID_TOL = 0.25


@dataclass(frozen=True)
class RecordEvent:
    """One thing found while segmenting a record.

    Attributes
    ----------
    kind : str
        ``"duplicate"`` (a repeated time stamp; the first row is kept), ``"out_of_order"``
        (a row earlier than the one before it; rows are sorted), ``"off_grid"`` (a time stamp
        more than a quarter sample from the grid; dropped), ``"gap"`` (missing samples that
        split the record), ``"filled"`` (missing samples interpolated, as asked), ``"short"``
        (a segment shorter than ``min_samples``; dropped).
    time : float
        Time of the event in seconds (the first missing sample for gaps).
    samples : int
        Samples concerned (1 for a row event).
    line : int or None
        1-based line of the file (header = line 1) for row events of a file; None otherwise.
    """

    kind: str
    time: float
    samples: int = 1
    line: int | None = None


@dataclass(frozen=True)
class Segment:
    """One stretch of complete samples: an experiment of :attr:`Segmentation.data`.

    Attributes
    ----------
    tstart : float
        Time of the first sample, seconds.
    n_samples : int
        Its length.
    filled : tuple of (int, int)
        Sample ranges ``[start, stop)`` inside the segment that were interpolated.
    """

    tstart: float
    n_samples: int
    filled: tuple[tuple[int, int], ...] = ()


@dataclass(frozen=True)
class Segmentation:
    """The record as multi-experiment data, with its segments and what was found.

    Attributes
    ----------
    data : IOData
        One experiment per segment, named ``"<name>#<k>"`` (just ``name`` when there is one),
        each with its start time.
    segments : tuple of Segment
        The segments, in time order.
    events : tuple of RecordEvent
        Everything found, in time order.
    """

    data: IOData
    segments: tuple[Segment, ...]
    events: tuple[RecordEvent, ...] = field(default=())

    def count(self, kind: str) -> int:
        """Number of events of ``kind``."""
        return sum(e.kind == kind for e in self.events)

    def table(self) -> str:
        """Events per kind and the segments kept, as text."""
        kinds = ("duplicate", "out_of_order", "off_grid", "gap", "filled", "short")
        lines = [f"{'event':<13} {'count':>7} {'samples':>9}"]
        for kind in kinds:
            found = [e for e in self.events if e.kind == kind]
            lines.append(f"{kind:<13} {len(found):>7} {sum(e.samples for e in found):>9}")
        total = sum(s.n_samples for s in self.segments)
        lines.append(f"{len(self.segments)} segments, {total} samples kept")
        return "\n".join(lines)


def segment_record(
    time: Any,
    values: Any,
    names: list[str],
    inputs: list[str],
    outputs: list[str],
    Ts: float,
    *,
    fill_gaps: int = 0,
    min_samples: int = 2,
    name: str = "record",
    lines: Any = None,
) -> Segmentation:
    """Put a time-stamped record on its sample grid and split it at the gaps.

    Parameters
    ----------
    time : array_like, shape (R,)
        Time stamps in seconds, one per row, in any order.
    values : array_like, shape (R, C)
        The rows; NaN marks a missing value.
    names : list of str
        The C column names.
    inputs, outputs : list of str
        Columns that are inputs and outputs of the data.
    Ts : float
        The sample time, seconds.
    fill_gaps : int, default 0
        Longest run of missing samples (missing rows, or a NaN in any used column) that is filled
        by linear interpolation and marked; longer gaps split the record. 0 never fills.
    min_samples : int, default 2
        Segments shorter than this are dropped (and listed).
    name : str, default "record"
        Name of the data; the experiments are ``name#1``, ``name#2``, ...
    lines : array_like of int, optional
        File line of each row, for the events.

    Returns
    -------
    Segmentation
        The data, their segments and the events.

    Raises
    ------
    DataError
        Bad sample time, non-finite time stamps, unknown column names.
    InsufficientDataError
        No segment of ``min_samples`` samples is left.
    """
    if not (isinstance(Ts, (int, float)) and np.isfinite(Ts) and Ts > 0):
        raise DataError(f"Ts must be a positive finite number of seconds; got {Ts!r}.")
    fill_gaps = check_order(fill_gaps, "fill_gaps", 0, DataError)
    min_samples = check_order(min_samples, "min_samples", 2, DataError)
    t, x = _real(time, "time").ravel(), _real(values, "values")
    if x.ndim != 2 or x.shape[0] != t.size or x.shape[1] != len(names):
        raise DataError(f"values must have shape ({t.size}, {len(names)}) for {t.size} time stamps and "
                        f"{len(names)} names; got {x.shape}.")
    missing = [c for c in [*inputs, *outputs] if c not in names]
    if missing:
        raise DataError(f"columns {missing} are not in the record; it has {names}.")
    row_line = np.arange(2, t.size + 2) if lines is None else np.asarray(lines, dtype=int)
    has_lines = lines is not None
    if not np.all(np.isfinite(t)):
        bad = int(np.flatnonzero(~np.isfinite(t))[0])
        where = f"line {row_line[bad]}" if has_lines else f"row {bad}"
        raise DataError(f"{name}: the time stamp at {where} is not a finite number.")
    events: list[RecordEvent] = []

    def line_of(k: int) -> int | None:
        return int(row_line[k]) if has_lines else None

    later = np.flatnonzero(np.diff(t) < 0) + 1
    events += [RecordEvent("out_of_order", float(t[k]), 1, line_of(k)) for k in later]
    order = np.argsort(t, kind="stable")
    t, x, row_line = t[order], x[order], row_line[order]
    repeated = np.flatnonzero(np.diff(t) == 0) + 1
    events += [RecordEvent("duplicate", float(t[k]), 1, line_of(k)) for k in repeated]
    keep = np.ones(t.size, bool)
    keep[repeated] = False
    t, x, row_line = t[keep], x[keep], row_line[keep]
    if t.size == 0:
        raise InsufficientDataError(f"{name}: the record has no rows.")
    t0 = t[0]
    k = np.rint((t - t0) / Ts).astype(np.int64)
    off = np.abs(t - t0 - k * Ts) > _GRID_TOL * Ts
    if off.sum() > 0.2 * t.size:
        raise DataError(
            f"{name}: the time stamps are irregular: {int(off.sum())} of {t.size} rows lie more than "
            f"{_GRID_TOL} Ts from the grid of Ts = {Ts:g} s started at the first row. Give the record's own "
            "sample time, or resample it onto a grid first (e.g. pandas resample().mean())."
        )
    events += [RecordEvent("off_grid", float(t[j]), 1, line_of(j)) for j in np.flatnonzero(off)]
    k, x = k[~off], x[~off]
    k, first = np.unique(k, return_index=True)  # two stamps that round to one grid point: the first
    x = x[first]
    used = [names.index(c) for c in [*inputs, *outputs]]
    grid = np.full((int(k[-1]) + 1, len(used)), np.nan)
    grid[k] = x[:, used]
    complete = np.all(np.isfinite(grid), axis=1)
    segments, pieces = [], []
    runs = _runs(~complete)
    fill = np.zeros(grid.shape[0], bool)
    for start, stop in runs:
        inner = start > 0 and stop < grid.shape[0]
        if inner and stop - start <= fill_gaps:
            fill[start:stop] = True
            events.append(RecordEvent("filled", float(t0 + start * Ts), stop - start))
        else:
            events.append(RecordEvent("gap", float(t0 + start * Ts), stop - start))
    for start, stop in _runs(complete | fill):
        if stop - start < min_samples:
            events.append(RecordEvent("short", float(t0 + start * Ts), stop - start))
            continue
        block = grid[start:stop].copy()
        filled = tuple((a - start, b - start) for a, b in _runs(fill[start:stop]))
        for a, b in filled:  # linear between the neighbours, per column
            left, right = block[a - 1], block[b]
            w = (np.arange(1, b - a + 1) / (b - a + 1))[:, None]
            block[a:b] = np.where(np.isfinite(block[a:b]), block[a:b], left + w * (right - left))
        segments.append(Segment(float(t0 + start * Ts), stop - start, filled))
        pieces.append(IOData(block[:, len(inputs):], block[:, :len(inputs)] if inputs else None, Ts=Ts,
                             output_names=outputs, input_names=inputs or None, tstart=float(t0 + start * Ts),
                             name=f"{name}#{len(pieces) + 1}", allow_constant=True))
    if not pieces:
        raise InsufficientDataError(f"{name}: no stretch of {min_samples} complete samples is left after "
                                    f"splitting at {sum(e.kind == 'gap' for e in events)} gaps.")
    data = IOData.merge(*pieces, name=name)  # one segment: the data and it are named ``name``
    events.sort(key=lambda e: e.time)
    return Segmentation(data, tuple(segments), tuple(events))


def read_historian(
    path: str | Path,
    inputs: list[str],
    outputs: list[str],
    Ts: float,
    *,
    time_column: str = "time",
    fill_gaps: int = 0,
    min_samples: int = 2,
) -> Segmentation:
    """Read a historian export (CSV or Parquet with a time column) as segmented data.

    Parameters
    ----------
    path : str or Path
        A ``.csv`` or ``.parquet`` file. The time column holds seconds, or date-times (read as
        seconds since the epoch).
    inputs, outputs : list of str
        The columns to read.
    Ts : float
        The sample time, seconds.
    time_column : str, default "time"
        Name of the time column.
    fill_gaps, min_samples
        As in :func:`segment_record`.

    Returns
    -------
    Segmentation
        The data (named after the file's stem), segments and events; row events carry the
        file line for CSV files.

    Raises
    ------
    FileFormatError
        The file cannot be read, or has no such time column.
    DataError, InsufficientDataError
        As in :func:`segment_record`.
    """
    from plantwise.data.files import check_csv_header, require_file

    path = require_file(path)
    suffix = path.suffix.lower()
    try:
        if suffix == ".parquet":
            frame = pd.read_parquet(path)
        elif suffix == ".csv":
            check_csv_header(path)
            frame = pd.read_csv(path)
        else:
            raise FileFormatError(f"{path}: a historian export must be .csv or .parquet; got {suffix!r}.")
    except FileFormatError:
        raise
    except (ValueError, OSError, pd.errors.ParserError) as exc:
        raise FileFormatError(f"{path}: cannot read it: {exc}") from None
    if time_column not in frame.columns:
        raise FileFormatError(f"{path}: no time column {time_column!r}; the columns are {list(frame.columns)[:8]}.")
    stamps = frame[time_column]
    if pd.api.types.is_datetime64_any_dtype(stamps):
        seconds = (stamps - pd.Timestamp(0, tz=stamps.dt.tz)).dt.total_seconds().to_numpy()
    else:
        seconds = pd.to_numeric(stamps, errors="coerce").to_numpy(dtype=float)
    names = [c for c in [*inputs, *outputs]]
    missing = [c for c in names if c not in frame.columns]
    if missing:
        raise FileFormatError(f"{path}: missing columns {missing}.")
    values = frame[names].apply(pd.to_numeric, errors="coerce").to_numpy(dtype=float)
    lines = np.arange(2, len(frame) + 2) if suffix == ".csv" else None
    try:
        return segment_record(seconds, values, names, inputs, outputs, Ts, fill_gaps=fill_gaps,
                              min_samples=min_samples, name=path.stem, lines=lines)
    except DataError as exc:
        message = str(exc).removeprefix(f"{path.stem}: ")  # the file names the record
        raise type(exc)(f"{path}: {message}") from exc


def _real(value: Any, what: str) -> np.ndarray:
    try:
        if np.iscomplexobj(value):
            raise TypeError
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"{what} must be real numbers; got {type(value).__name__}.") from None


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The ``[start, stop)`` ranges where ``mask`` is True."""
    padded = np.r_[False, mask, False].astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))
