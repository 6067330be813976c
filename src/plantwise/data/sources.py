"""Chunk sources: input/output data read in order, chunk by chunk, from memory or files.

The sources implement the chunk protocol of :mod:`plantwise.linalg.chunks`
(:class:`~plantwise.linalg.chunks.ExperimentSource`, bundled in a
:class:`~plantwise.linalg.chunks.ChunkSource`), which the one-pass numerics of
:mod:`plantwise.linalg` (Hankel Gram, streaming TSQR; seed Sec. 2.5) read:

- :class:`ArraySource`: arrays or NumPy memmaps (a memmap opened from a file is
  re-opened on a Dask worker instead of being copied to it);
- :class:`ParquetSource`: columns of a Parquet file, read by record batches through the
  one Parquet reader of :mod:`plantwise.data.files`;
- :class:`HDF5Source`, :class:`ZarrSource`: a pair of datasets/arrays (``h5py``,
  ``zarr``, imported when used: ``pip install 'plantwise[scale]'``);
- :class:`StreamSource`: any iterable of tables (e.g. ``pandas.read_csv(..., chunksize=...)``).

:func:`as_chunk_source` turns an ``IOData``, a tuple ``(y, u)``, a source or a
list of these (one experiment each) into a :class:`~plantwise.linalg.chunks.ChunkSource`;
callers of the passes convert their data with it.

Every source has a ``fingerprint()`` for the provenance of estimated models: in-memory
arrays hash their samples (as ``IOData.fingerprint`` does); files hash what identifies
their content cheaply, without reading it: the resolved path, size and modification time
(nanoseconds), the columns or keys read, and the row range. Rewriting a file therefore
changes the fingerprint (unless the rewrite keeps the size and falls within one tick of the
file system's clock); a copy of a file elsewhere has another one. A stream cannot be
fingerprinted without consuming it: its fingerprint is ``None``.
"""

from __future__ import annotations

import contextlib
import mmap
import os
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from plantwise._optional import import_optional
from plantwise.data._digest import file_state, sample_digest
from plantwise.data.files import ParquetReader
from plantwise.data.frames import column_list
from plantwise.data.iodata import IOData
from plantwise.errors import DataError, FileFormatError
from plantwise.linalg.chunks import DEFAULT_CHUNK_SIZE, ChunkSource, ExperimentSource, SignalLayout
from plantwise.validation import check_order

__all__ = [
    "ArraySource",
    "ParquetSource",
    "HDF5Source",
    "ZarrSource",
    "StreamSource",
    "as_chunk_source",
]

PathLike = str | os.PathLike[str]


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
    >>> src.fingerprint() == ArraySource(u=np.zeros((5, 2)), y=np.arange(5)).fingerprint()
    True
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
        super().__init__(SignalLayout.of(u_arr.shape[1], y_arr.shape[1], input_names, output_names), n, name)

    def fingerprint(self) -> str:
        """SHA-256 hex digest of the channel names and the samples (float64, row by row).

        Returns
        -------
        str
            As ``IOData.fingerprint`` digests its samples: independent of memory layout,
            dtype and the ``name`` label; ``-0.0`` counts as ``0.0``. A memmap is read
            through once.
        """
        header = {"format": "plantwise.ArraySource.fingerprint", "version": 1,
                  "inputs": list(self.input_names), "outputs": list(self.output_names), "n": self._n}
        return sample_digest(header, [self._y, self._u])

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


def _existing(path: PathLike) -> Path:
    path = Path(path)
    if not path.exists():
        raise FileFormatError(f"{path}: the file does not exist.")
    return path


class ParquetSource(ExperimentSource):
    """One experiment in columns of a Parquet file, read by record batches (pyarrow).

    Parameters
    ----------
    path : str or path-like
        The Parquet file.
    inputs, outputs : str or sequence of str
        Column names of the inputs and the outputs (they become the channel names);
        keyword-only, as everywhere in plantwise.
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
    Reading goes through :class:`plantwise.data.files.ParquetReader`, the reader
    ``IOData.from_parquet`` uses too. Chunks are pyarrow record batches
    (``ParquetFile.iter_batches``), so at most one batch of the selected columns is in
    memory. ``read(start, stop)`` reads the row groups that hold those rows. Missing
    values (nulls) are reported like NaN. :meth:`fingerprint` hashes the file's path,
    size and modification time, the columns and the row range, not the data.
    """

    random_access = True
    portable = True

    def __init__(
        self,
        path: PathLike,
        *,
        inputs: str | Sequence[str] = (),
        outputs: str | Sequence[str] = (),
        batch_size: int | None = None,
        name: str | None = None,
    ) -> None:
        self._reader = ParquetReader(path)
        self._in_cols = column_list(inputs, "inputs")
        self._out_cols = column_list(outputs, "outputs")
        self._batch = None if batch_size is None else check_order(batch_size, "batch_size", 1)
        self._reader.require(self._in_cols + self._out_cols, numeric=True)
        layout = SignalLayout.of(
            len(self._in_cols), len(self._out_cols), [str(c) for c in self._in_cols], [str(c) for c in self._out_cols]
        )
        super().__init__(layout, self._reader.n_rows, self._reader.path.name if name is None else name)

    def fingerprint(self) -> str:
        """SHA-256 hex digest of the file's path, size, modification time, the columns and the rows.

        Returns
        -------
        str
            Changes when the file is rewritten; not computed from the samples.
        """
        return sample_digest({
            "format": "plantwise.ParquetSource.fingerprint", "version": 1, "file": file_state(self._reader.path),
            "inputs": self._in_cols, "outputs": self._out_cols, "rows": [0, self._n],
        }, [])

    def _split(self, table: pa.RecordBatch | pa.Table) -> tuple[np.ndarray, np.ndarray]:
        return self._reader.channels(table, self._in_cols), self._reader.channels(table, self._out_cols)

    def _iter_raw(self, chunk_size: int) -> Iterator[tuple[Any, Any]]:
        for batch in self._reader.batches(self._in_cols + self._out_cols, self._batch or chunk_size):
            yield self._split(batch)

    def _read_raw(self, start: int, stop: int) -> tuple[Any, Any]:
        return self._split(self._reader.rows(self._in_cols + self._out_cols, start, stop))


class _DatasetPair(ExperimentSource):
    """Shared reading of an input and an output array from a hierarchical file (HDF5, Zarr)."""

    random_access = True
    portable = True
    _kind = ""

    def __init__(
        self,
        path: PathLike,
        *,
        u_key: str | None = None,
        y_key: str,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        name: str | None = None,
    ) -> None:
        path = _existing(path)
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
        super().__init__(SignalLayout.of(m, l, input_names, output_names), n, label)

    def _opened(self) -> Any:
        raise NotImplementedError

    def fingerprint(self) -> str:
        """SHA-256 hex digest of the file's path, size, modification time, the keys and the rows.

        Returns
        -------
        str
            Changes when the file (for Zarr: any file of the store) is rewritten; not
            computed from the samples.
        """
        return sample_digest({
            "format": f"plantwise.{type(self).__name__}.fingerprint", "version": 1, "file": file_state(self._path),
            "keys": list(self._keys), "inputs": list(self.input_names), "outputs": list(self.output_names),
            "rows": [0, self._n],
        }, [])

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
        Dataset paths of the inputs (``None``: no inputs) and the outputs, shape (N,) or (N, channels);
        keyword-only.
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
        Array paths in the group of the inputs (``None``: no inputs) and the outputs; keyword-only.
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
    inputs, outputs : str or sequence of str
        Column names of the inputs and outputs; keyword-only.
    name : str, optional
        Label in messages.

    Notes
    -----
    Every table must have the columns of the first one (same names, same order);
    a table whose columns differ raises :class:`~plantwise.errors.DataError`, since
    it means the stream is not one record. A stream has no :meth:`fingerprint`
    (``None``): knowing its content would mean reading it.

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
        *,
        inputs: str | Sequence[str] = (),
        outputs: str | Sequence[str] = (),
        name: str | None = None,
    ) -> None:
        self._factory = chunks if callable(chunks) else None
        # A list, so that the labelled copies made by ChunkSource share the one pass.
        self._once: list[Iterable[Any]] = [] if callable(chunks) else [chunks]
        self._in_cols = column_list(inputs, "inputs")
        self._out_cols = column_list(outputs, "outputs")
        layout = SignalLayout.of(
            len(self._in_cols), len(self._out_cols), [str(c) for c in self._in_cols], [str(c) for c in self._out_cols]
        )
        super().__init__(layout, None, name)

    def fingerprint(self) -> None:
        """No fingerprint: the content of a stream is known only by reading it.

        Returns
        -------
        None
        """
        return None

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

    Returns
    -------
    ChunkSource
        The chunk protocol of :mod:`plantwise.linalg.chunks`, which the passes of
        :mod:`plantwise.linalg` read.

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
            "ParquetSource(path, inputs=[...], outputs=[...]), HDF5Source(path, u_key=..., y_key=...) "
            "or ZarrSource(store, u_key=..., y_key=...)."
        )
    raise DataError(
        f"cannot read data from a {type(data).__name__}; pass an IOData, a tuple (y, u) of arrays, "
        "a source (ArraySource, ParquetSource, HDF5Source, ZarrSource, StreamSource) or a list of these."
    )
