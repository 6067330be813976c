"""The chunk protocol: input/output data read in order, chunk by chunk (seed Sec. 2.5).

The one-pass numerics of :mod:`plantwise.linalg` (Hankel Gram, streaming TSQR) never hold
a whole record. They read each experiment as a sequence of chunks ``(u, y)`` through an
:class:`ExperimentSource`, and a :class:`ChunkSource` bundles the experiments of one data
set. This module defines that protocol and nothing that reads a particular format: the
sources of arrays, memmaps, Parquet, HDF5, Zarr and streams, and the conversion of user
data (``plantwise.data.as_chunk_source``), live in :mod:`plantwise.data.sources`.

An :class:`ExperimentSource` subclass says how raw rows are read, and this class validates
every chunk before anything computes on it: finite values (a NaN or inf names the
experiment, the channel and the absolute sample index), the channels of the
:class:`SignalLayout` in every chunk, and inputs and outputs of equal length. A source with
random access also offers ``read(start, stop)``, so that a Dask task can read its own rows
plus the overlap it needs, on the worker.
"""

from __future__ import annotations

import copy
import hashlib
import json
from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from plantwise._optional import import_optional
from plantwise.errors import DataError
from plantwise.validation import check_names, check_order

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "SignalLayout",
    "Chunk",
    "ExperimentSource",
    "ChunkSource",
    "require_chunk_source",
    "progress_bar",
]

#: Rows per chunk when none is given: 2^16 rows of 20 channels are 10 MB.
DEFAULT_CHUNK_SIZE = 1 << 16


# ---------------------------------------------------------------------- layout


@dataclass(frozen=True)
class SignalLayout:
    """The input and output channels of a data set: their names, counts and positions.

    Parameters
    ----------
    input_names : tuple of str
        Names of the m inputs, unique.
    output_names : tuple of str
        Names of the l outputs, unique and different from the input names.

    Raises
    ------
    DataError
        On a repeated name, or a name used for an input and an output.

    Notes
    -----
    Build one with :meth:`of`, which also generates the default names ``u0, u1, ...`` and
    ``y0, y1, ...``. ``IOData`` and every chunk source hold their channels as a layout.

    Examples
    --------
    >>> layout = SignalLayout.of(2, 1, output_names=["p"])
    >>> layout.input_names, layout.n_outputs, layout.indices(["u1"], "input")
    (('u0', 'u1'), 1, [1])
    """

    input_names: tuple[str, ...]
    output_names: tuple[str, ...]

    def __post_init__(self) -> None:
        inputs = check_names(self.input_names, len(self.input_names), "u", "input_names")
        outputs = check_names(self.output_names, len(self.output_names), "y", "output_names")
        shared = sorted(set(outputs) & set(inputs))
        if shared:
            raise DataError(
                f"names {shared} are used for both an input and an output; every channel needs a unique name."
            )
        object.__setattr__(self, "input_names", inputs)
        object.__setattr__(self, "output_names", outputs)

    @classmethod
    def of(
        cls,
        n_inputs: int,
        n_outputs: int,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
    ) -> SignalLayout:
        """The layout of ``n_inputs`` inputs and ``n_outputs`` outputs, named or by default.

        Parameters
        ----------
        n_inputs, n_outputs : int
            Numbers of channels.
        input_names, output_names : sequence of str, optional
            Their names; default ``u0, u1, ...`` and ``y0, y1, ...``.

        Returns
        -------
        SignalLayout

        Raises
        ------
        DataError
            If a list of names has the wrong length or repeats a name.
        """
        return cls(
            check_names(input_names, n_inputs, "u", "input_names"),
            check_names(output_names, n_outputs, "y", "output_names"),
        )

    @property
    def n_inputs(self) -> int:
        """Number of input channels m."""
        return len(self.input_names)

    @property
    def n_outputs(self) -> int:
        """Number of output channels l."""
        return len(self.output_names)

    @property
    def named(self) -> bool:
        """False if every name is a default one (``u0, ..., y0, ...``), which says nothing."""
        return self != SignalLayout.of(self.n_inputs, self.n_outputs)

    def indices(self, names: str | Sequence[str] | None, kind: str, what: str | None = None) -> list[int]:
        """Positions of the named channels of one kind, in the order given.

        Parameters
        ----------
        names : str, sequence of str, or None
            Channel names; ``None`` selects every channel of that kind.
        kind : {"input", "output"}
            Which channels.
        what : str, optional
            How messages call these channels; default ``kind``.

        Returns
        -------
        list of int

        Raises
        ------
        DataError
            On an unknown or repeated name (the message lists the valid names).
        """
        if kind not in ("input", "output"):
            raise DataError(f"kind must be 'input' or 'output'; got {kind!r}.")
        return _select(names, self.output_names if kind == "output" else self.input_names, what or kind)


def _select(requested: str | Sequence[str] | None, available: tuple[str, ...], what: str) -> list[int]:
    if requested is None:
        return list(range(len(available)))
    names = [requested] if isinstance(requested, str) else [str(n) for n in requested]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise DataError(f"{what} names {repeated} are selected more than once.")
    unknown = [n for n in names if n not in available]
    if unknown:
        raise DataError(f"unknown {what} names {unknown}; valid {what} names are {list(available)}.")
    return [available.index(n) for n in names]


# ---------------------------------------------------------------------- experiments


class Chunk(NamedTuple):
    """Consecutive samples of one experiment.

    Attributes
    ----------
    u : ndarray, shape (n, m)
        Inputs.
    y : ndarray, shape (n, l)
        Outputs.
    """

    u: np.ndarray
    y: np.ndarray


class ExperimentSource(ABC):
    """One experiment, read in order as chunks of consecutive samples.

    Parameters
    ----------
    layout : SignalLayout
        The channels.
    n_samples : int or None
        Number of samples, ``None`` where only reading to the end tells (a stream).
    name : str or None
        Label of the experiment in messages.

    Attributes
    ----------
    random_access : bool
        :meth:`read` is available.
    portable : bool
        The source pickles to a few bytes (a path, keys) and reads its rows itself
        wherever it is unpickled, so a Dask worker reads its own chunk; the file must
        then be reachable from the workers under the same path.

    Notes
    -----
    A subclass calls ``super().__init__(layout, n_samples, name)``, implements
    ``_iter_raw(chunk_size)`` yielding raw ``(u, y)`` pairs in order, :meth:`fingerprint`,
    and, with ``random_access = True``, ``_read_raw(start, stop)``. This class validates
    what they return.
    """

    random_access: bool = False
    portable: bool = False

    def __init__(self, layout: SignalLayout, n_samples: int | None, name: str | None) -> None:
        if layout.n_inputs + layout.n_outputs == 0:
            raise DataError("a source needs at least one input or output channel; it has none.")
        self._layout = layout
        self._n = n_samples
        self._name = name
        self._label = "experiment 0" + ("" if name is None else f" ({name!r})")

    # -- description

    @property
    def layout(self) -> SignalLayout:
        """The input and output channels."""
        return self._layout

    @property
    def n_inputs(self) -> int:
        """Number of input channels m."""
        return self._layout.n_inputs

    @property
    def n_outputs(self) -> int:
        """Number of output channels l."""
        return self._layout.n_outputs

    @property
    def n_samples(self) -> int | None:
        """Number of samples, or ``None`` where only reading to the end tells."""
        return self._n

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the inputs (``u0, u1, ...`` unless the data or the caller named them)."""
        return self._layout.input_names

    @property
    def output_names(self) -> tuple[str, ...]:
        """Names of the outputs (``y0, y1, ...`` unless the data or the caller named them)."""
        return self._layout.output_names

    @property
    def name(self) -> str | None:
        """Label of the experiment."""
        return self._name

    @property
    def label(self) -> str:
        """How error messages name this experiment, e.g. ``experiment 2 ('day 3')``."""
        return self._label

    def labelled(self, index: int) -> ExperimentSource:
        """A shallow copy that error messages call experiment ``index``.

        Parameters
        ----------
        index : int
            Position of the experiment in its data set.

        Returns
        -------
        ExperimentSource
        """
        new = copy.copy(self)
        new._label = f"experiment {index}" + ("" if self._name is None else f" ({self._name!r})")
        return new

    @abstractmethod
    def fingerprint(self) -> str | None:
        """SHA-256 hex digest identifying the data, for provenance; ``None`` if it cannot be known.

        Returns
        -------
        str or None
            What the digest covers depends on the source: the samples for data in memory,
            path, size, modification time and the columns for files (see each source).
        """

    # -- reading

    def chunks(self, chunk_size: int = DEFAULT_CHUNK_SIZE) -> Iterator[Chunk]:
        """Yield validated chunks of at most ``chunk_size`` samples, in order.

        Parameters
        ----------
        chunk_size : int, default DEFAULT_CHUNK_SIZE
            Largest number of samples per chunk.

        Yields
        ------
        Chunk
            Inputs and outputs of consecutive samples.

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
        """Validated samples ``start <= k < stop`` (sources with random access only).

        Parameters
        ----------
        start, stop : int
            Row range, ``0 <= start <= stop <= n_samples``.

        Returns
        -------
        Chunk

        Raises
        ------
        DataError
            Without random access, for a range outside the data, or on invalid samples.
        """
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
        u = self._block(u, "input", self.input_names, start)
        y = self._block(y, "output", self.output_names, start)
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
        Show a progress bar (tqdm) in :meth:`iter_chunks` and the passes.

    Raises
    ------
    DataError
        If the experiments differ in the number or the names of their channels (default
        names ``u0, y0, ...`` match any names).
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
        self._experiments = tuple(exp.labelled(k) for k, exp in enumerate(experiments))
        reference = next((e for e in self._experiments if e.layout.named), self._experiments[0])
        for exp in self._experiments:
            if (exp.n_inputs, exp.n_outputs) != (reference.n_inputs, reference.n_outputs):
                raise DataError(
                    f"{exp.label} has {exp.n_inputs} inputs and {exp.n_outputs} outputs, but "
                    f"{reference.label} has {reference.n_inputs} and {reference.n_outputs}: every "
                    "experiment needs the same channels."
                )
            if exp.layout.named and exp.layout != reference.layout:
                raise DataError(
                    f"{exp.label} has inputs {list(exp.input_names)} and outputs {list(exp.output_names)}, "
                    f"but {reference.label} has {list(reference.input_names)} and "
                    f"{list(reference.output_names)}: every experiment needs the same channels."
                )
        self._layout = reference.layout
        self.chunk_size = check_order(chunk_size, "chunk_size", 1)
        self.progress = bool(progress)

    @property
    def experiments(self) -> tuple[ExperimentSource, ...]:
        """The experiments, labelled ``experiment 0, 1, ...`` in messages."""
        return self._experiments

    @property
    def layout(self) -> SignalLayout:
        """The input and output channels."""
        return self._layout

    @property
    def n_experiments(self) -> int:
        """Number of experiments."""
        return len(self._experiments)

    @property
    def n_inputs(self) -> int:
        """Number of input channels m."""
        return self._layout.n_inputs

    @property
    def n_outputs(self) -> int:
        """Number of output channels l."""
        return self._layout.n_outputs

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the inputs."""
        return self._layout.input_names

    @property
    def output_names(self) -> tuple[str, ...]:
        """Names of the outputs."""
        return self._layout.output_names

    @property
    def n_samples(self) -> int | None:
        """Total number of samples, or ``None`` if a stream has not told its length."""
        counts = [exp.n_samples for exp in self._experiments]
        return None if None in counts else sum(counts)  # type: ignore[arg-type]

    def with_options(self, chunk_size: int | None = None, progress: bool | None = None) -> ChunkSource:
        """The same experiments with another chunk size or progress setting.

        Parameters
        ----------
        chunk_size : int, optional
            Samples per chunk; unchanged if omitted.
        progress : bool, optional
            Show a progress bar; unchanged if omitted.

        Returns
        -------
        ChunkSource
        """
        new = copy.copy(self)
        if chunk_size is not None:
            new.chunk_size = check_order(chunk_size, "chunk_size", 1)
        if progress is not None:
            new.progress = bool(progress)
        return new

    def iter_chunks(self) -> Iterator[tuple[int, int, Chunk]]:
        """Yield ``(experiment, start, chunk)`` over all experiments in order, validated.

        Yields
        ------
        experiment : int
            Index of the experiment.
        start : int
            Index of the chunk's first sample in its experiment.
        chunk : Chunk
            The samples.
        """
        with progress_bar(self.n_samples, self.progress, "samples") as bar:
            for index, exp in enumerate(self._experiments):
                start = 0
                for chunk in exp.chunks(self.chunk_size):
                    yield index, start, chunk
                    start += chunk.u.shape[0]
                    bar.update(chunk.u.shape[0])

    def fingerprint(self) -> str | None:
        """SHA-256 hex digest of the channels and of every experiment's fingerprint.

        Returns
        -------
        str or None
            Changes when the data of any experiment change (as each source defines it),
            not with ``chunk_size`` or ``progress``; ``None`` if an experiment cannot be
            fingerprinted (a stream).
        """
        parts = [exp.fingerprint() for exp in self._experiments]
        if None in parts:
            return None
        header = {
            "format": "plantwise.ChunkSource.fingerprint",
            "version": 1,
            "inputs": list(self.input_names),
            "outputs": list(self.output_names),
            "experiments": parts,
        }
        return hashlib.sha256(json.dumps(header, sort_keys=True, separators=(",", ":")).encode()).hexdigest()

    def __repr__(self) -> str:
        n = self.n_samples
        return (
            f"ChunkSource(experiments={self.n_experiments}, N={'?' if n is None else n}, "
            f"inputs={self.input_names}, outputs={self.output_names}, chunk_size={self.chunk_size})"
        )


def require_chunk_source(source: Any, what: str) -> ChunkSource:
    """Return ``source`` if it is a :class:`ChunkSource`, else raise a DataError that says how to make one.

    Parameters
    ----------
    source : object
        What a pass was given.
    what : str
        The function, for the message.

    Returns
    -------
    ChunkSource

    Raises
    ------
    DataError
        If ``source`` is not a ChunkSource.
    """
    if not isinstance(source, ChunkSource):
        raise DataError(
            f"{what} reads a plantwise ChunkSource; got a {type(source).__name__}. Convert data with "
            "plantwise.data.as_chunk_source(data) (IOData, (y, u) arrays, memmaps, Parquet/HDF5/Zarr sources)."
        )
    return source


# ---------------------------------------------------------------------- progress


class _NoBar:
    def update(self, n: int) -> None:
        return None

    def __enter__(self) -> _NoBar:
        return self

    def __exit__(self, *exc: object) -> None:
        return None


def progress_bar(total: int | None, enabled: bool, unit: str = "samples") -> Any:
    """A tqdm progress bar (a context manager with ``update(n)``), or a silent stand-in.

    Parameters
    ----------
    total : int or None
        Expected count, ``None`` if unknown.
    enabled : bool
        Show the bar; if False, a stand-in that does nothing.
    unit : str, default "samples"
        What is counted.

    Returns
    -------
    context manager
        With ``update(n)``.

    Raises
    ------
    MissingDependencyError
        If ``enabled`` and tqdm is not installed.
    """
    if not enabled:
        return _NoBar()
    tqdm = import_optional("tqdm.auto", "all").tqdm
    return tqdm(total=total, unit=f" {unit}", unit_scale=True, dynamic_ncols=True)
