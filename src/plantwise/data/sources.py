"""Chunk sources: input/output data read in order, chunk by chunk, from memory or files.

The one-pass numerics of :mod:`plantwise.linalg` (Hankel Gram, streaming TSQR; seed
Sec. 2.5) never hold a whole record. They read each experiment as a sequence of
chunks ``(u, y)`` through an :class:`ExperimentSource`, and a :class:`ChunkSource`
bundles the experiments of one data set. A source with random access also
offers ``read(start, stop)``, so that a Dask task can read its own rows plus
the overlap it needs, on the worker.

Every chunk is validated before anything computes on it: finite values (a NaN
or inf names the experiment, the channel and the absolute sample index), the
same number (and names) of inputs and outputs in every chunk and every
experiment, and inputs and outputs of equal length.

Sources:

- :class:`ArraySource`: arrays or NumPy memmaps (a memmap opened from a file is
  re-opened on a Dask worker instead of being copied to it);
- :class:`ParquetSource`: columns of a Parquet file, read by record batches;
- :class:`HDF5Source`, :class:`ZarrSource`: a pair of datasets/arrays (``h5py``,
  ``zarr``, imported when used: ``pip install 'plantwise[scale]'``);
- :class:`StreamSource`: any iterable of tables (e.g. ``pandas.read_csv(..., chunksize=...)``).

:func:`as_chunk_source` turns an ``IOData``, a tuple ``(y, u)``, a source or a
list of these (one experiment each) into a :class:`ChunkSource`.
"""

from __future__ import annotations

import contextlib
import copy
import mmap
import os
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from plantwise._optional import import_optional
from plantwise.data.iodata import IOData
from plantwise.errors import DataError, FileFormatError
from plantwise.validation import check_names, check_order

__all__ = [
    "Chunk",
    "ExperimentSource",
    "ArraySource",
    "ParquetSource",
    "HDF5Source",
    "ZarrSource",
    "StreamSource",
    "ChunkSource",
    "as_chunk_source",
    "progress_bar",
    "DEFAULT_CHUNK_SIZE",
]

#: Rows per chunk when none is given: 2^16 rows of 20 channels are 10 MB.
DEFAULT_CHUNK_SIZE = 1 << 16

PathLike = str | os.PathLike[str]


class Chunk(NamedTuple):
    """Consecutive samples of one experiment: inputs ``u`` (n, m) and outputs ``y`` (n, l)."""

    u: np.ndarray
    y: np.ndarray


# ---------------------------------------------------------------------- experiments


class ExperimentSource(ABC):
    """One experiment, read in order as chunks of consecutive samples.

    Subclasses say how raw rows are read and this class validates every chunk: a
    subclass calls ``super().__init__(n_inputs, n_outputs, n_samples, input_names,
    output_names, name)`` (``n_samples`` and the names may be ``None``), implements
    ``_iter_raw(chunk_size)`` yielding raw ``(u, y)`` pairs in order, and, with
    ``random_access = True``, ``_read_raw(start, stop)``.

    Attributes
    ----------
    random_access : bool
        :meth:`read` is available.
    portable : bool
        The source pickles to a few bytes (a path, keys) and reads its rows itself
        wherever it is unpickled, so a Dask worker reads its own chunk; the file must
        then be reachable from the workers under the same path.
    """

    random_access: bool = False
    portable: bool = False

    def __init__(
        self,
        n_inputs: int,
        n_outputs: int,
        n_samples: int | None,
        input_names: Sequence[str] | None,
        output_names: Sequence[str] | None,
        name: str | None,
    ) -> None:
        if n_inputs + n_outputs == 0:
            raise DataError("a source needs at least one input or output channel; it has none.")
        self._inputs = check_names(input_names, n_inputs, "u", "input_names")
        self._outputs = check_names(output_names, n_outputs, "y", "output_names")
        # Default names (u0, y0, ...) say nothing about the channels, as with bare arrays.
        self._named = (self._inputs, self._outputs) != (
            check_names(None, n_inputs, "u", ""),
            check_names(None, n_outputs, "y", ""),
        )
        self._n = n_samples
        self._name = name
        self._label = "experiment 0" + ("" if name is None else f" ({name!r})")

    # -- description

    @property
    def n_inputs(self) -> int:
        """Number of input channels m."""
        return len(self._inputs)

    @property
    def n_outputs(self) -> int:
        """Number of output channels l."""
        return len(self._outputs)

    @property
    def n_samples(self) -> int | None:
        """Number of samples, or ``None`` where only reading to the end tells."""
        return self._n

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the inputs (``u0, u1, ...`` unless the data or the caller named them)."""
        return self._inputs

    @property
    def output_names(self) -> tuple[str, ...]:
        """Names of the outputs (``y0, y1, ...`` unless the data or the caller named them)."""
        return self._outputs

    @property
    def name(self) -> str | None:
        """Label of the experiment."""
        return self._name

    @property
    def label(self) -> str:
        """How error messages name this experiment, e.g. ``experiment 2 ('day 3')``."""
        return self._label

    def _labelled(self, index: int) -> ExperimentSource:
        """A shallow copy that error messages call experiment ``index``."""
        new = copy.copy(self)
        new._label = f"experiment {index}" + ("" if self._name is None else f" ({self._name!r})")
        return new

    # -- reading

    def chunks(self, chunk_size: int = DEFAULT_CHUNK_SIZE) -> Iterator[Chunk]:
        """Yield validated chunks of at most ``chunk_size`` samples, in order.

        Raises
        ------
        DataError
            On NaN/inf (naming the channel and the absolute sample index), a chunk whose
            columns differ from the source's, or inputs and outputs of different lengths.
        """
        chunk_size = check_order(chunk_size, "chunk_size", 1)
        start = 0
        for u, y in self._iter_raw(chunk_size):
            chunk = self._check(u, y, start)
            if chunk.u.shape[0]:
                yield chunk
            start += chunk.u.shape[0]
        if self._n is not None and start != self._n:
            raise DataError(
                f"{self._label} announced {self._n} samples but yielded {start}; "
                "the data changed while being read."
            )

    def read(self, start: int, stop: int) -> Chunk:
        """Validated samples ``start <= k < stop`` (sources with random access only)."""
        if not self.random_access:
            raise DataError(
                f"{type(self).__name__} has no random access; read it in order with chunks()."
            )
        n = self._n if self._n is not None else stop
        if not 0 <= start <= stop <= n:
            raise DataError(f"read({start}, {stop}) is outside the {n} samples of {self._label}.")
        u, y = self._read_raw(start, stop)
        chunk = self._check(u, y, start)
        if chunk.u.shape[0] != stop - start:
            raise DataError(
                f"read({start}, {stop}) of {self._label} returned {chunk.u.shape[0]} samples."
            )
        return chunk

    @abstractmethod
    def _iter_raw(self, chunk_size: int) -> Iterator[tuple[Any, Any]]:
        """Yield raw ``(u, y)`` pairs of consecutive samples."""

    def _read_raw(self, start: int, stop: int) -> tuple[Any, Any]:
        raise NotImplementedError

    def _check(self, u: Any, y: Any, start: int) -> Chunk:
        u = self._block(u, "input", self._inputs, start)
        y = self._block(y, "output", self._outputs, start)
        if u.shape[0] != y.shape[0]:
            raise DataError(
                f"the chunk at sample {start} of {self._label} has {u.shape[0]} input rows but "
                f"{y.shape[0]} output rows; inputs and outputs must be sampled at the same instants."
            )
        return Chunk(u, y)

    def _block(self, x: Any, what: str, names: tuple[str, ...], start: int) -> np.ndarray:
        try:
            arr = np.asarray(x, dtype=float)
        except (TypeError, ValueError) as exc:
            raise DataError(
                f"the {what}s of the chunk at sample {start} of {self._label} are not numeric ({exc})."
            ) from None
        if arr.ndim == 1 and len(names) == 1:
            arr = arr[:, None]
        if arr.ndim != 2 or arr.shape[1] != len(names):
            raise DataError(
                f"the chunk at sample {start} of {self._label} has {what}s of shape {arr.shape}, "
                f"but the source has {len(names)} {what} channel(s) {list(names)}: the schema changed "
                "between chunks."
            )
        if not np.isfinite(arr).all():
            row, col = np.argwhere(~np.isfinite(arr))[0]
            raise DataError(
                f"{what} {names[col]!r} is NaN or inf at sample {start + int(row)} of {self._label}; "
                "remove or interpolate missing samples, or cut the record at the gap and pass the "
                "pieces as separate experiments."
            )
        return arr


def _as_2d(x: Any, what: str) -> Any:
    """``x`` (array-like or memmap, not copied) as 2-D, refusing other ranks."""
    arr = x if hasattr(x, "ndim") and hasattr(x, "shape") else np.asarray(x)
    if arr.ndim == 1:
        return arr.reshape(-1, 1)
    if arr.ndim != 2:
        raise DataError(f"{what} must have shape (N,) or (N, channels); got shape {arr.shape}.")
    return arr


def _check_lengths(n_u: int, n_y: int, where: str) -> int:
    if n_u != n_y:
        raise DataError(
            f"{where}: the inputs have {n_u} samples but the outputs have {n_y}; they must be "
            "sampled at the same instants."
        )
    return n_y


class _MemmapRef:
    """A memmap opened from a file, as the arguments that open it again."""

    def __init__(self, arr: np.memmap) -> None:
        self.filename = arr.filename
        self.dtype = arr.dtype
        self.shape = arr.shape
        self.offset = arr.offset
        self.order = "F" if arr.flags.f_contiguous and not arr.flags.c_contiguous else "C"

    @staticmethod
    def reopenable(arr: Any) -> bool:
        # A slice of a memmap keeps its parent's offset, so only the memmap that owns
        # the mapping (base is the mmap itself) can be opened again from its attributes.
        return (
            isinstance(arr, np.memmap)
            and arr.filename is not None
            and isinstance(arr.base, mmap.mmap)
            and (arr.flags.c_contiguous or arr.flags.f_contiguous)
        )

    def open(self) -> np.memmap:
        return np.memmap(
            self.filename, dtype=self.dtype, mode="r", offset=self.offset, shape=self.shape, order=self.order
        )


class ArraySource(ExperimentSource):
    """One experiment held in arrays or NumPy memmaps.

    Parameters
    ----------
    u : array_like or numpy.memmap, shape (N, m) or (N,), optional
        Inputs; ``None`` for a time series (m = 0).
    y : array_like or numpy.memmap, shape (N, l) or (N,)
        Outputs.
    input_names, output_names : sequence of str, optional
    name : str, optional
        Label of the experiment in messages.

    Notes
    -----
    Keyword-only, so inputs and outputs cannot be swapped by position. The arrays
    are not copied; chunks are views (memmaps are read chunk by chunk). A memmap
    opened from a file (``numpy.memmap(...)`` or ``numpy.load(..., mmap_mode="r")``)
    makes the source portable: a Dask worker opens the file and reads its own rows.

    Examples
    --------
    >>> import numpy as np
    >>> src = ArraySource(u=np.zeros((5, 2)), y=np.arange(5.0))
    >>> [c.u.shape for c in src.chunks(2)], src.read(3, 5).y.ravel().tolist()
    ([(2, 2), (2, 2), (1, 2)], [3.0, 4.0])
    """

    random_access = True

    def __init__(
        self,
        *,
        u: Any = None,
        y: Any,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        name: str | None = None,
    ) -> None:
        if np.iscomplexobj(y) or (u is not None and np.iscomplexobj(u)):
            raise DataError("inputs and outputs must be real-valued; got complex data.")
        y_arr = _as_2d(y, "y")
        u_arr = np.empty((y_arr.shape[0], 0)) if u is None else _as_2d(u, "u")
        n = _check_lengths(u_arr.shape[0], y_arr.shape[0], "ArraySource" if name is None else repr(name))
        self._u, self._y = u_arr, y_arr
        self.portable = all(a.shape[1] == 0 or _MemmapRef.reopenable(a) for a in (u_arr, y_arr))
        super().__init__(u_arr.shape[1], y_arr.shape[1], n, input_names, output_names, name)

    def _iter_raw(self, chunk_size: int) -> Iterator[tuple[Any, Any]]:
        for start in range(0, self._n, chunk_size):
            yield self._u[start : start + chunk_size], self._y[start : start + chunk_size]

    def _read_raw(self, start: int, stop: int) -> tuple[Any, Any]:
        return self._u[start:stop], self._y[start:stop]

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        if self.portable:
            for key in ("_u", "_y"):
                arr = state[key]
                state[key] = _MemmapRef(arr) if isinstance(arr, np.memmap) else arr
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        for key in ("_u", "_y"):
            if isinstance(state[key], _MemmapRef):
                state[key] = _as_2d(state[key].open(), key[1:])
        self.__dict__.update(state)


def _file(path: PathLike) -> Path:
    path = Path(path)
    if not path.exists():
        raise FileFormatError(f"{path}: the file does not exist.")
    return path


class ParquetSource(ExperimentSource):
    """One experiment in columns of a Parquet file, read by record batches (pyarrow).

    Parameters
    ----------
    path : str or path-like
    inputs, outputs : sequence of str
        Column names of the inputs and the outputs (they become the channel names).
    batch_size : int, optional
        Rows per chunk; defaults to the ``chunk_size`` of the reader.
    name : str, optional
        Label in messages; defaults to the file name.

    Raises
    ------
    FileFormatError
        If the file is missing or not Parquet, or a column is missing or not numeric.

    Notes
    -----
    Chunks are pyarrow record batches (``ParquetFile.iter_batches``), so at most one
    batch of the selected columns is in memory. ``read(start, stop)`` reads the row
    groups that hold those rows. Missing values (nulls) are reported like NaN.
    """

    random_access = True
    portable = True

    def __init__(
        self,
        path: PathLike,
        inputs: Sequence[str] = (),
        outputs: Sequence[str] = (),
        *,
        batch_size: int | None = None,
        name: str | None = None,
    ) -> None:
        self._path = _file(path)
        self._in_cols = [inputs] if isinstance(inputs, str) else list(inputs)
        self._out_cols = [outputs] if isinstance(outputs, str) else list(outputs)
        self._batch = None if batch_size is None else check_order(batch_size, "batch_size", 1)
        pf = self._open()
        schema = pf.schema_arrow
        columns = self._in_cols + self._out_cols
        missing = [c for c in columns if c not in schema.names]
        if missing:
            raise FileFormatError(
                f"{self._path}: no column(s) {missing}; available columns are {list(schema.names)}."
            )
        for c in columns:
            kind = schema.field(c).type
            if not (pa.types.is_integer(kind) or pa.types.is_floating(kind)):
                raise FileFormatError(f"{self._path}: column {c!r} has type {kind}; channels must be numeric.")
        groups = [pf.metadata.row_group(k).num_rows for k in range(pf.metadata.num_row_groups)]
        self._group_starts = np.cumsum([0, *groups])
        super().__init__(
            len(self._in_cols),
            len(self._out_cols),
            int(pf.metadata.num_rows),
            [str(c) for c in self._in_cols],
            [str(c) for c in self._out_cols],
            self._path.name if name is None else name,
        )

    def _open(self) -> pq.ParquetFile:
        try:
            return pq.ParquetFile(self._path)
        except (pa.ArrowException, OSError, ValueError) as exc:
            raise FileFormatError(f"{self._path}: not a readable Parquet file ({exc}).") from None

    def _columns(self, table: pa.RecordBatch | pa.Table) -> tuple[np.ndarray, np.ndarray]:
        def block(cols: list[str]) -> np.ndarray:
            out = np.empty((len(cols), table.num_rows)).T
            for k, c in enumerate(cols):
                # Casting to float64 first turns nulls into NaN, which validation reports.
                out[:, k] = table.column(c).cast(pa.float64()).to_numpy(zero_copy_only=False)
            return out

        return block(self._in_cols), block(self._out_cols)

    def _iter_raw(self, chunk_size: int) -> Iterator[tuple[Any, Any]]:
        pf = self._open()
        columns = self._in_cols + self._out_cols
        try:
            for batch in pf.iter_batches(batch_size=self._batch or chunk_size, columns=columns):
                yield self._columns(batch)
        except pa.ArrowException as exc:
            raise FileFormatError(f"{self._path}: could not read the Parquet data ({exc}).") from None

    def _read_raw(self, start: int, stop: int) -> tuple[Any, Any]:
        starts = self._group_starts
        first = int(np.searchsorted(starts, start, side="right")) - 1
        last = max(first, int(np.searchsorted(starts, stop, side="left")) - 1)
        groups = list(range(max(first, 0), min(last + 1, len(starts) - 1)))
        try:
            table = self._open().read_row_groups(groups, columns=self._in_cols + self._out_cols)
        except pa.ArrowException as exc:
            raise FileFormatError(f"{self._path}: could not read the Parquet data ({exc}).") from None
        offset = start - int(starts[groups[0]]) if groups else 0
        return self._columns(table.slice(offset, stop - start))


class _DatasetPair(ExperimentSource):
    """Shared reading of an input and an output array from a hierarchical file (HDF5, Zarr)."""

    random_access = True
    portable = True
    _kind = ""

    def __init__(
        self,
        path: PathLike,
        u_key: str | None,
        y_key: str,
        *,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        name: str | None = None,
    ) -> None:
        path = _file(path)
        self._path = path
        self._keys = (u_key, y_key)
        with self._opened() as group:
            y = self._dataset(group, y_key)
            u = None if u_key is None else self._dataset(group, u_key)
            n_u = y.shape[0] if u is None else u.shape[0]
            n = _check_lengths(n_u, y.shape[0], f"{path} ({u_key!r}, {y_key!r})")
            m = 0 if u is None else (1 if u.ndim == 1 else u.shape[1])
            l = 1 if y.ndim == 1 else y.shape[1]
        label = Path(path).name if name is None else name
        super().__init__(m, l, n, input_names, output_names, label)

    def _opened(self) -> Any:
        raise NotImplementedError

    def _dataset(self, group: Any, key: str) -> Any:
        try:
            ds = group[key]
        except KeyError:
            raise FileFormatError(
                f"{self._path}: no {self._kind} {key!r}; it holds {sorted(group.keys())}."
            ) from None
        if not hasattr(ds, "shape") or ds.ndim not in (1, 2) or ds.dtype.kind not in "iuf":
            raise FileFormatError(
                f"{self._path}: {key!r} must be a numeric array of shape (N,) or (N, channels); "
                f"got {getattr(ds, 'dtype', type(ds).__name__)} of shape {getattr(ds, 'shape', '?')}."
            )
        return ds

    def _slice(self, group: Any, start: int, stop: int) -> tuple[Any, Any]:
        u_key, y_key = self._keys
        y = group[y_key][start:stop]
        u = np.empty((y.shape[0], 0)) if u_key is None else group[u_key][start:stop]
        return u, y

    def _iter_raw(self, chunk_size: int) -> Iterator[tuple[Any, Any]]:
        with self._opened() as group:
            for start in range(0, self._n, chunk_size):
                yield self._slice(group, start, min(start + chunk_size, self._n))

    def _read_raw(self, start: int, stop: int) -> tuple[Any, Any]:
        with self._opened() as group:
            return self._slice(group, start, stop)


class HDF5Source(_DatasetPair):
    """One experiment in two datasets of an HDF5 file (h5py, opened read-only per pass).

    Parameters
    ----------
    path : str or path-like
    u_key, y_key : str
        Dataset paths of the inputs (``None``: no inputs) and the outputs, shape (N,) or (N, channels).
    input_names, output_names : sequence of str, optional
    name : str, optional
        Label in messages; defaults to the file name.

    Raises
    ------
    MissingDependencyError
        If h5py is not installed (``pip install 'plantwise[scale]'``).
    FileFormatError
        If the file cannot be opened or a dataset is missing or not a numeric array.
    DataError
        If the two datasets have different lengths.
    """

    _kind = "HDF5 dataset"

    def _opened(self) -> Any:
        h5py = import_optional("h5py", "scale")
        try:
            return h5py.File(self._path, "r")
        except OSError as exc:
            raise FileFormatError(f"{self._path}: not a readable HDF5 file ({exc}).") from None


class ZarrSource(_DatasetPair):
    """One experiment in two arrays of a Zarr group (zarr, opened read-only per pass).

    Parameters
    ----------
    path : str or path-like
        The Zarr group (a directory store).
    u_key, y_key : str
        Array paths in the group of the inputs (``None``: no inputs) and the outputs.
    input_names, output_names : sequence of str, optional
    name : str, optional
        Label in messages; defaults to the store's name.

    Raises
    ------
    MissingDependencyError
        If zarr is not installed (``pip install 'plantwise[scale]'``).
    FileFormatError
        If the store cannot be opened or an array is missing or not numeric.
    DataError
        If the two arrays have different lengths.
    """

    _kind = "Zarr array"

    def _opened(self) -> Any:
        zarr = import_optional("zarr", "scale")
        try:
            return contextlib.nullcontext(zarr.open_group(str(self._path), mode="r"))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise FileFormatError(f"{self._path}: not a readable Zarr group ({exc}).") from None


class StreamSource(ExperimentSource):
    """One experiment from an iterable of tables read in order (no random access).

    Parameters
    ----------
    chunks : iterable or callable returning an iterable
        Items are tables holding the named columns: pandas DataFrames (e.g. from
        ``pandas.read_csv(path, chunksize=...)``), pyarrow tables or record batches,
        or mappings of column name to 1-D array. A callable is called once per pass,
        so the data can be read more than once; a plain iterable allows one pass.
    inputs, outputs : sequence of str
        Column names of the inputs and outputs.
    name : str, optional

    Notes
    -----
    Every table must have the columns of the first one (same names, same order);
    a table whose columns differ raises :class:`~plantwise.errors.DataError`, since
    it means the stream is not one record.

    Examples
    --------
    >>> import numpy as np
    >>> tables = lambda: ({"FF": np.ones(3), "p": np.arange(3.0) + k} for k in range(2))
    >>> src = StreamSource(tables, inputs=["FF"], outputs=["p"])
    >>> [c.y.ravel().tolist() for c in src.chunks()]
    [[0.0, 1.0, 2.0], [1.0, 2.0, 3.0]]
    """

    def __init__(
        self,
        chunks: Iterable[Any] | Callable[[], Iterable[Any]],
        inputs: Sequence[str] = (),
        outputs: Sequence[str] = (),
        *,
        name: str | None = None,
    ) -> None:
        self._factory = chunks if callable(chunks) else None
        # A list, so that the labelled copies made by ChunkSource share the one pass.
        self._once: list[Iterable[Any]] = [] if callable(chunks) else [chunks]
        self._in_cols = [inputs] if isinstance(inputs, str) else list(inputs)
        self._out_cols = [outputs] if isinstance(outputs, str) else list(outputs)
        super().__init__(len(self._in_cols), len(self._out_cols), None, self._in_cols, self._out_cols, name)

    def _iter_raw(self, chunk_size: int) -> Iterator[tuple[Any, Any]]:
        if self._factory is not None:
            items = self._factory()
        elif self._once:
            items = self._once.pop()
        else:
            raise DataError(
                f"the stream of {self._label} was already read; pass a callable that returns a "
                "new iterable (e.g. lambda: pandas.read_csv(path, chunksize=...)) to read it again."
            )
        first: list[str] | None = None
        start = 0
        for table in items:
            columns = _table_columns(table, self._label, start)
            if first is None:
                first = columns
                missing = [c for c in self._in_cols + self._out_cols if c not in columns]
                if missing:
                    raise DataError(f"{self._label}: no column(s) {missing}; the data have columns {columns}.")
            elif columns != first:
                raise DataError(
                    f"the table at sample {start} of {self._label} has columns {columns}, but the first "
                    f"had {first}: the schema changed between chunks."
                )
            u = _stack(table, self._in_cols)
            y = _stack(table, self._out_cols)
            start += y.shape[0]
            yield u, y


def _table_columns(table: Any, label: str, start: int) -> list[str]:
    if isinstance(table, (pa.Table, pa.RecordBatch)):
        return [str(c) for c in table.schema.names]
    if hasattr(table, "columns") and hasattr(table, "__getitem__"):
        return [str(c) for c in table.columns]
    if isinstance(table, Mapping):
        return [str(c) for c in table]
    raise DataError(
        f"the item at sample {start} of {label} is a {type(table).__name__}; a stream yields tables "
        "(pandas DataFrames, pyarrow tables or record batches, or dicts of columns)."
    )


def _stack(table: Any, columns: list[str]) -> np.ndarray:
    if isinstance(table, (pa.Table, pa.RecordBatch)):
        cols = [table.column(c).cast(pa.float64()).to_numpy(zero_copy_only=False) for c in columns]
    else:
        cols = [np.asarray(table[c], dtype=float) for c in columns]
    if not cols:
        n = len(table) if not isinstance(table, Mapping) else len(next(iter(table.values()), ()))
        return np.empty((n, 0))
    return np.column_stack(cols)


# ---------------------------------------------------------------------- data sets


class ChunkSource:
    """The experiments of one data set, each an :class:`ExperimentSource`, and how to read them.

    Parameters
    ----------
    experiments : sequence of ExperimentSource
        One or more experiments with the same channels. They are never joined:
        consumers treat each as a record of its own.
    chunk_size : int, default DEFAULT_CHUNK_SIZE
        Samples per chunk.
    progress : bool, default False
        Show a progress bar (tqdm) in :meth:`iter_chunks`.

    Raises
    ------
    DataError
        If the experiments differ in the number or the names of their channels.
    """

    def __init__(
        self,
        experiments: Sequence[ExperimentSource],
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        progress: bool = False,
    ) -> None:
        experiments = list(experiments)
        if not experiments:
            raise DataError("a chunk source needs at least one experiment; got none.")
        for k, exp in enumerate(experiments):
            if not isinstance(exp, ExperimentSource):
                raise DataError(f"experiment {k} is a {type(exp).__name__}, not an ExperimentSource.")
        self._experiments = tuple(exp._labelled(k) for k, exp in enumerate(experiments))
        reference = next((e for e in self._experiments if e._named), self._experiments[0])
        for exp in self._experiments:
            if (exp.n_inputs, exp.n_outputs) != (reference.n_inputs, reference.n_outputs):
                raise DataError(
                    f"{exp.label} has {exp.n_inputs} inputs and {exp.n_outputs} outputs, but "
                    f"{reference.label} has {reference.n_inputs} and {reference.n_outputs}: every "
                    "experiment needs the same channels."
                )
            if exp._named and (exp.input_names, exp.output_names) != (
                reference.input_names,
                reference.output_names,
            ):
                raise DataError(
                    f"{exp.label} has inputs {list(exp.input_names)} and outputs {list(exp.output_names)}, "
                    f"but {reference.label} has {list(reference.input_names)} and "
                    f"{list(reference.output_names)}: every experiment needs the same channels."
                )
        self._inputs, self._outputs = reference.input_names, reference.output_names
        self.chunk_size = check_order(chunk_size, "chunk_size", 1)
        self.progress = bool(progress)

    @property
    def experiments(self) -> tuple[ExperimentSource, ...]:
        """The experiments, labelled ``experiment 0, 1, ...`` in messages."""
        return self._experiments

    @property
    def n_experiments(self) -> int:
        """Number of experiments."""
        return len(self._experiments)

    @property
    def n_inputs(self) -> int:
        """Number of input channels m."""
        return len(self._inputs)

    @property
    def n_outputs(self) -> int:
        """Number of output channels l."""
        return len(self._outputs)

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the inputs."""
        return self._inputs

    @property
    def output_names(self) -> tuple[str, ...]:
        """Names of the outputs."""
        return self._outputs

    @property
    def n_samples(self) -> int | None:
        """Total number of samples, or ``None`` if a stream has not told its length."""
        counts = [exp.n_samples for exp in self._experiments]
        return None if None in counts else sum(counts)  # type: ignore[arg-type]

    def with_options(self, chunk_size: int | None = None, progress: bool | None = None) -> ChunkSource:
        """The same experiments with another chunk size or progress setting."""
        new = copy.copy(self)
        if chunk_size is not None:
            new.chunk_size = check_order(chunk_size, "chunk_size", 1)
        if progress is not None:
            new.progress = bool(progress)
        return new

    def iter_chunks(self) -> Iterator[tuple[int, int, Chunk]]:
        """Yield ``(experiment, start, chunk)`` over all experiments in order, validated."""
        with progress_bar(self.n_samples, self.progress, "samples") as bar:
            for index, exp in enumerate(self._experiments):
                start = 0
                for chunk in exp.chunks(self.chunk_size):
                    yield index, start, chunk
                    start += chunk.u.shape[0]
                    bar.update(chunk.u.shape[0])

    def __repr__(self) -> str:
        n = self.n_samples
        return (
            f"ChunkSource(experiments={self.n_experiments}, N={'?' if n is None else n}, "
            f"inputs={self._inputs}, outputs={self._outputs}, chunk_size={self.chunk_size})"
        )


def as_chunk_source(
    data: Any, chunk_size: int | None = None, *, progress: bool | None = None
) -> ChunkSource:
    """Return ``data`` as a :class:`ChunkSource`.

    Parameters
    ----------
    data : IOData, tuple (y, u), ExperimentSource, ChunkSource, or a list of these
        ``IOData`` (every experiment of it), a tuple ``(y, u)`` of arrays or memmaps
        (outputs first, as ``IOData(y, u)`` and every estimator of plantwise take
        them; ``u`` may be ``None``), a source such as :class:`ParquetSource`,
        :class:`HDF5Source` or :class:`ZarrSource`, or a list of any of these, one or
        more experiments each.
    chunk_size : int, optional
        Samples per chunk; defaults to the given ChunkSource's, else ``DEFAULT_CHUNK_SIZE``.
    progress : bool, optional
        Show a progress bar while reading (tqdm).

    Raises
    ------
    DataError
        If ``data`` is none of the above, or the experiments' channels differ.

    Examples
    --------
    >>> import numpy as np
    >>> from plantwise.data import IOData
    >>> rng = np.random.default_rng(0)
    >>> a = IOData(rng.standard_normal(7), rng.standard_normal(7))
    >>> src = as_chunk_source([a, (rng.standard_normal(4), rng.standard_normal(4))], chunk_size=3)
    >>> src.n_experiments, src.n_samples, src.input_names, src.output_names
    (2, 11, ('u0',), ('y0',))
    >>> [(e, start, chunk.u.shape[0]) for e, start, chunk in src.iter_chunks()]
    [(0, 0, 3), (0, 3, 3), (0, 6, 1), (1, 0, 3), (1, 3, 1)]
    """
    if isinstance(data, ChunkSource):
        return data.with_options(chunk_size, progress)
    experiments = _experiments(data)
    return ChunkSource(
        experiments,
        chunk_size=DEFAULT_CHUNK_SIZE if chunk_size is None else chunk_size,
        progress=bool(progress),
    )


def _experiments(data: Any) -> list[ExperimentSource]:
    if isinstance(data, ExperimentSource):
        return [data]
    if isinstance(data, IOData):
        return [
            ArraySource(
                u=exp.u,
                y=exp.y,
                input_names=data.input_names,
                output_names=data.output_names,
                name=exp_name,
            )
            for exp, exp_name in zip(data.experiments, data.experiment_names, strict=True)
        ]
    if isinstance(data, ChunkSource):
        return list(data.experiments)
    if isinstance(data, tuple) and len(data) == 2:
        y, u = data
        return [ArraySource(u=u, y=y)]
    if isinstance(data, list):
        if not data:
            raise DataError("an empty list holds no experiment; pass at least one data set.")
        return [exp for item in data for exp in _experiments(item)]
    if isinstance(data, (str, os.PathLike)):
        raise DataError(
            f"got the path {str(data)!r}; say which columns or datasets are inputs and outputs: "
            "ParquetSource(path, inputs=[...], outputs=[...]), HDF5Source(path, u_key, y_key) "
            "or ZarrSource(store, u_key, y_key)."
        )
    raise DataError(
        f"cannot read data from a {type(data).__name__}; pass an IOData, a tuple (y, u) of arrays, "
        "a source (ArraySource, ParquetSource, HDF5Source, ZarrSource, StreamSource) or a list of these."
    )


# ---------------------------------------------------------------------- progress


class _NoBar:
    def update(self, n: int) -> None:
        return None

    def __enter__(self) -> _NoBar:
        return self

    def __exit__(self, *exc: object) -> None:
        return None


def progress_bar(total: int | None, enabled: bool, unit: str = "samples") -> Any:
    """A tqdm progress bar (a context manager with ``update(n)``), or a silent stand-in."""
    if not enabled:
        return _NoBar()
    tqdm = import_optional("tqdm.auto", "all").tqdm
    return tqdm(total=total, unit=f" {unit}", unit_scale=True, dynamic_ncols=True)
