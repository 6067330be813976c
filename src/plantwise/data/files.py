"""Sampled data in files: the one CSV and the one Parquet reader, and the writers.

``IOData.from_csv`` / ``from_parquet`` / ``to_csv`` / ``to_parquet`` and the chunk source
:class:`~plantwise.data.sources.ParquetSource` all read through this module, so a file
is opened, checked and reported on (missing file, unreadable format, missing or
non-numeric column; every message starts with the path) in one way.

- :class:`ParquetReader`: schema, row groups and the selected columns of one Parquet file,
  read whole (to pandas), by record batches or by row range;
- :func:`read_csv`, :func:`read_parquet`: the samples, timing and names of a file, as
  :class:`FileData` for the ``IOData`` constructor;
- :func:`write_csv`, :func:`write_parquet`: the columns and, for Parquet, the plantwise
  metadata that let ``IOData.from_parquet(path)`` restore the data exactly.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from plantwise.data.frames import channel_array, column_list, frame_channels, parse_time_column, require_columns
from plantwise.errors import DataError, FileFormatError

__all__ = [
    "FileData",
    "ParquetReader",
    "read_csv",
    "check_csv_header",
    "read_parquet",
    "write_csv",
    "write_parquet",
    "require_file",
    "PARQUET_FORMAT",
    "EXPERIMENT_COLUMN",
]

PathLike = str | os.PathLike[str]
Names = str | Sequence[str]

_PARQUET_KEY = b"plantwise"
PARQUET_FORMAT = "plantwise.IOData"
#: Column of the experiment index in files written by ``IOData.to_parquet``.
EXPERIMENT_COLUMN = "experiment"


class FileData(NamedTuple):
    """Samples read from a file, not yet validated as ``IOData``.

    Attributes
    ----------
    path : pathlib.Path
        The file, for messages.
    experiments : list of (y, u, tstart, name)
        Output and input samples, start time (not yet checked) and label of each experiment.
    Ts : float
        Sample time in seconds (not yet checked).
    output_names, input_names : list of str
        Channel names.
    name : str or None
        Label of the data set stored in the file, if any.
    """

    path: Path
    experiments: list[tuple[np.ndarray, np.ndarray, Any, str | None]]
    Ts: Any
    output_names: list[str]
    input_names: list[str]
    name: str | None


def require_file(path: PathLike) -> Path:
    """``path`` as a Path if it names an existing file; FileFormatError saying why not otherwise."""
    path = Path(path)
    if not path.is_file():
        reason = "is a directory, not a file" if path.is_dir() else "does not exist"
        raise FileFormatError(f"{path}: the file {reason}.")
    return path


# ---------------------------------------------------------------------- Parquet


class ParquetReader:
    """One Parquet file: its schema and row groups, and reading of selected columns.

    Parameters
    ----------
    path : str or path-like
        The Parquet file.

    Attributes
    ----------
    path : pathlib.Path
    schema : pyarrow.Schema
    n_rows : int

    Raises
    ------
    FileFormatError
        If the file is missing or not Parquet.

    Notes
    -----
    The file is opened anew for every read, so the reader pickles to its path and
    schema and reads where it is unpickled (a Dask worker).
    """

    def __init__(self, path: PathLike) -> None:
        self.path = require_file(path)
        pf = self._open()
        self.schema = pf.schema_arrow
        self.n_rows = int(pf.metadata.num_rows)
        groups = [pf.metadata.row_group(k).num_rows for k in range(pf.metadata.num_row_groups)]
        self._group_starts = np.cumsum([0, *groups])

    @property
    def columns(self) -> list[str]:
        """Names of the columns."""
        return list(self.schema.names)

    def _open(self) -> pq.ParquetFile:
        try:
            return pq.ParquetFile(self.path)
        except (pa.ArrowException, OSError, ValueError) as exc:
            raise FileFormatError(f"{self.path}: not a readable Parquet file ({exc}).") from None

    def _failed(self, exc: Exception) -> FileFormatError:
        return FileFormatError(f"{self.path}: could not read the Parquet data ({exc}).")

    def require(self, columns: Sequence[Any], *, numeric: bool = False) -> None:
        """Raise FileFormatError if a column is missing (or, with ``numeric``, not int/float)."""
        require_columns(self.schema.names, columns, str(self.path), FileFormatError)
        if numeric:
            for c in columns:
                kind = self.schema.field(c).type
                if not (pa.types.is_integer(kind) or pa.types.is_floating(kind)):
                    raise FileFormatError(f"{self.path}: column {c!r} has type {kind}; channels must be numeric.")

    def plantwise_metadata(self) -> dict[str, Any] | None:
        """The metadata written by ``IOData.to_parquet``, or None for other Parquet files."""
        raw = (self.schema.metadata or {}).get(_PARQUET_KEY)
        if raw is None:
            return None
        try:
            meta = json.loads(raw)
            counts = [int(c) for c in meta["samples_per_experiment"]]
            if (
                meta["format"] != PARQUET_FORMAT
                or not counts
                or min(counts) < 1
                or not len(counts) == len(meta["tstart"]) == len(meta["experiment_names"])
            ):
                raise ValueError("inconsistent fields")
            return {
                "Ts": meta["Ts"],
                "output_names": [str(n) for n in meta["output_names"]],
                "input_names": [str(n) for n in meta["input_names"]],
                "tstart": meta["tstart"],
                "samples_per_experiment": counts,
                "experiment_names": meta["experiment_names"],
                "name": meta["name"],
            }
        except (ValueError, KeyError, TypeError) as exc:
            raise FileFormatError(
                f"{self.path}: the plantwise metadata are corrupt ({exc}); pass outputs=, inputs= and "
                "Ts= or time_column= to read the columns without them."
            ) from None

    def frame(self, columns: Sequence[Any]) -> pd.DataFrame:
        """The columns as one DataFrame."""
        try:
            # split_blocks avoids consolidating the columns into one block: 10x faster.
            return pq.read_table(self.path, columns=list(columns)).to_pandas(split_blocks=True)
        except (pa.ArrowException, OSError, ValueError) as exc:
            raise self._failed(exc) from None

    def batches(self, columns: Sequence[Any], size: int) -> Iterator[pa.RecordBatch]:
        """The columns as record batches of ``size`` rows, in order."""
        try:
            yield from self._open().iter_batches(batch_size=size, columns=list(columns))
        except pa.ArrowException as exc:
            raise self._failed(exc) from None

    def rows(self, columns: Sequence[Any], start: int, stop: int) -> pa.Table:
        """Rows ``start <= k < stop`` of the columns, reading only the row groups that hold them."""
        starts = self._group_starts
        first = int(np.searchsorted(starts, start, side="right")) - 1
        last = max(first, int(np.searchsorted(starts, stop, side="left")) - 1)
        groups = list(range(max(first, 0), min(last + 1, len(starts) - 1)))
        try:
            table = self._open().read_row_groups(groups, columns=list(columns))
        except pa.ArrowException as exc:
            raise self._failed(exc) from None
        offset = start - int(starts[groups[0]]) if groups else 0
        return table.slice(offset, stop - start)

    @staticmethod
    def channels(table: pa.RecordBatch | pa.Table, columns: Sequence[Any]) -> np.ndarray:
        """Columns of a batch or table as a float array (rows, len(columns)); nulls become NaN."""
        out = np.empty((len(columns), table.num_rows)).T
        for k, c in enumerate(columns):
            # Casting to float64 first turns nulls into NaN, which validation reports.
            out[:, k] = table.column(c).cast(pa.float64()).to_numpy(zero_copy_only=False)
        return out


def check_csv_header(path: Path) -> None:
    """FileFormatError for a header that pandas would read wrongly or silently rename.

    Duplicate names (pandas renames the second ``U`` to ``U.1`` and the data under it would be
    ignored), names with spaces around them, and a header that is one field holding ``;`` or tabs
    (another delimiter).
    """
    import csv

    with open(path, newline="", encoding="utf-8", errors="replace") as handle:
        first = handle.readline()
    names = next(csv.reader([first]), [])
    positions: dict[str, list[int]] = {}
    for k, name in enumerate(names, start=1):
        positions.setdefault(name.strip(), []).append(k)
    repeated = {name: where for name, where in positions.items() if len(where) > 1}
    if repeated:
        name, where = next(iter(repeated.items()))
        raise FileFormatError(
            f"{path}, line 1: column {name!r} appears twice, at columns {where[0]} and {where[1]}; "
            "give every column its own name."
        )
    if len(names) == 1 and any(sep in first for sep in (";", "\t")):
        sep = ";" if ";" in first else "tab"
        raise FileFormatError(
            f"{path}, line 1: the header is one field {names[0]!r}: the file seems to be separated by {sep}, "
            "but plantwise reads comma-separated files; save it with commas."
        )
    padded = [name for name in names if name != name.strip()]
    if padded:
        raise FileFormatError(
            f"{path}, line 1: column names with spaces around them ({padded[:3]}): the header probably has "
            "spaces after its commas; remove them."
        )


def _wanted_columns(
    path: Path, available: Sequence[Any], outputs: Names, inputs: Names, Ts: float | None, time_column: str | None
) -> list[Any]:
    """The columns to read from a file, after checking that they exist."""
    if Ts is None and time_column is None:
        raise DataError(
            f"{path}: pass Ts=... (sample time in seconds) or time_column=... (the column "
            f"holding the sampling instants); the file has columns {list(available)}."
        )
    wanted = column_list(outputs, "outputs") + column_list(inputs, "inputs")
    if Ts is None:
        wanted.append(time_column)
    require_columns(available, wanted, str(path), FileFormatError)
    return wanted


def _from_frame(
    frame: pd.DataFrame, path: Path, outputs: Names, inputs: Names, Ts: float | None, time_column: str | None
) -> FileData:
    """The channels of columns read from ``path``; errors become FileFormatError naming it.

    An explicit ``Ts`` wins over ``time_column``, as documented in ``IOData.from_csv``.
    """
    if frame.empty:
        raise FileFormatError(f"{path}: the file has columns but no data rows.")
    try:
        if Ts is None:
            frame = frame.set_index(parse_time_column(frame[time_column], time_column))
        got = frame_channels(frame, outputs=outputs, inputs=inputs, Ts=Ts)
    except FileFormatError:
        raise
    except DataError as exc:
        raise FileFormatError(f"{path}: {exc}") from None
    return FileData(path, [(got.y, got.u, got.tstart, None)], got.Ts, got.output_names, got.input_names, None)


def read_parquet(
    path: PathLike,
    *,
    outputs: Names | None = None,
    inputs: Names = (),
    Ts: float | None = None,
    time_column: str | None = None,
) -> FileData:
    """Samples of a Parquet file; the arguments are those of ``IOData.from_parquet``.

    Parameters
    ----------
    path : str or path-like
        The Parquet file.
    outputs, inputs : str or sequence of str, optional
        Columns to use as outputs and inputs; omit both for a file written by
        :func:`write_parquet` to take its stored roles.
    Ts, time_column : optional
        Timing as in ``IOData.from_csv``; given, they replace the stored timing.

    Returns
    -------
    FileData

    Raises
    ------
    FileFormatError
        If the file is missing or not Parquet, its plantwise metadata are corrupt, or a
        column is missing or not numeric.
    """
    reader = ParquetReader(path)
    meta = reader.plantwise_metadata()
    if meta is None or Ts is not None or time_column is not None:
        if outputs is None:
            raise FileFormatError(
                f"{reader.path}: pass outputs=... (and inputs=...) to say which columns are which; "
                f"the file holds columns {reader.columns}"
                + (" and was not written by IOData.to_parquet." if meta is None else ".")
            )
        wanted = _wanted_columns(reader.path, reader.columns, outputs, inputs, Ts, time_column)
        return _from_frame(reader.frame(wanted), reader.path, outputs, inputs, Ts, time_column)
    if outputs is None:
        if column_list(inputs, "inputs"):
            raise DataError("from_parquet: give outputs=... together with inputs=....")
        outputs, inputs = meta["output_names"], meta["input_names"]
    out_cols = column_list(outputs, "outputs")
    in_cols = column_list(inputs, "inputs")
    reader.require(out_cols + in_cols)
    frame = reader.frame(out_cols + in_cols)
    counts = meta["samples_per_experiment"]
    if sum(counts) != len(frame):
        raise FileFormatError(
            f"{reader.path}: the plantwise metadata record {sum(counts)} samples but the file has "
            f"{len(frame)} rows; the file was altered after IOData.to_parquet wrote it."
        )
    edges = np.cumsum([0, *counts])
    try:
        y = channel_array(frame, out_cols)
        u = channel_array(frame, in_cols)
    except DataError as exc:
        raise FileFormatError(f"{reader.path}: {exc}") from None
    experiments = [
        (y[a:b], u[a:b], t0, exp_name)
        for a, b, t0, exp_name in zip(edges[:-1], edges[1:], meta["tstart"], meta["experiment_names"], strict=True)
    ]
    return FileData(
        reader.path, experiments, meta["Ts"], [str(c) for c in out_cols], [str(c) for c in in_cols], meta["name"]
    )


def write_parquet(
    path: PathLike, columns: Mapping[str, np.ndarray], meta: Mapping[str, Any]
) -> None:
    """Write the columns as Parquet with the plantwise metadata (JSON under the key ``plantwise``).

    Parameters
    ----------
    path : str or path-like
        The file to write.
    columns : mapping of str to 1-D ndarray
        The columns, in order.
    meta : mapping
        The metadata ``IOData.to_parquet`` records (``format`` is :data:`PARQUET_FORMAT`).

    Returns
    -------
    None
    """
    table = pa.table(dict(columns)).replace_schema_metadata(
        {_PARQUET_KEY: json.dumps(dict(meta), allow_nan=False).encode()}
    )
    pq.write_table(table, path)


# ---------------------------------------------------------------------- CSV


def read_csv(
    path: PathLike,
    *,
    outputs: Names,
    inputs: Names = (),
    Ts: float | None = None,
    time_column: str | None = None,
) -> FileData:
    """Samples of a CSV file with a header row; the arguments are those of ``IOData.from_csv``.

    Parameters
    ----------
    path : str or path-like
        The CSV file.
    outputs, inputs : str or sequence of str
        Column names of the outputs and inputs.
    Ts, time_column : optional
        Sample time in seconds, or the column of the sampling instants.

    Returns
    -------
    FileData

    Raises
    ------
    FileFormatError
        If the file is missing, empty or unparsable, or a column is missing or not numeric.
    """
    path = require_file(path)
    try:
        header = pd.read_csv(path, nrows=0).columns
    except pd.errors.EmptyDataError:
        raise FileFormatError(f"{path}: the file is empty; expected a CSV header row.") from None
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError, OSError) as exc:
        raise FileFormatError(f"{path}: not a readable CSV file ({exc}).") from None
    check_csv_header(path)
    wanted = _wanted_columns(path, header, outputs, inputs, Ts, time_column)
    try:
        # The pyarrow parser, unlike pandas' C parser with usecols, refuses rows
        # with a wrong number of fields instead of silently reading part of them.
        frame = pd.read_csv(path, usecols=wanted, engine="pyarrow")
    except (pd.errors.ParserError, pa.ArrowException, UnicodeDecodeError, ValueError, OSError) as exc:
        raise FileFormatError(f"{path}: could not parse the CSV data ({exc}).") from None
    return _from_frame(frame, path, outputs, inputs, Ts, time_column)


def write_csv(path: PathLike, frame: pd.DataFrame) -> None:
    """Write a frame (time index, then the channels) as CSV with round-trip float precision.

    Parameters
    ----------
    path : str or path-like
        The file to write.
    frame : pandas.DataFrame
        As ``IOData.to_pandas`` makes it, its index named after the time column.

    Returns
    -------
    None
    """
    frame.to_csv(path)
