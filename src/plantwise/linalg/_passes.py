"""One pass over a chunk source, serial or as Dask tasks, giving each chunk the samples before it.

A Hankel window of 2i samples that ends in a chunk starts at most 2i - 1 samples
earlier, so every chunk is handed to a kernel together with the ``overlap`` =
2i - 1 samples that precede it in its experiment (fewer at the experiment's
start; never samples of another experiment). Kernels are functions
``kernel(prefix, u, y, *args) -> partial`` whose partial results are reduced with
``combine(a, b)``: in order when serial, as a tree of tasks on a cluster.

On a cluster, an experiment whose source is portable (a file the workers can
open) is split into row ranges that the workers read themselves, overlap
included; other data are read here and each chunk is shipped with its overlap.
At most a few chunks per worker are in flight, so memory stays bounded.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from plantwise._optional import import_optional
from plantwise.errors import InsufficientDataError, ModelError, PlantwiseError
from plantwise.linalg.execution import Execution
from plantwise.linalg.chunks import ChunkSource, ExperimentSource, progress_bar

__all__ = ["Edges", "feed", "run_pass", "dask_client", "check_lengths"]

Kernel = Callable[..., Any]

# Chunks submitted per worker before waiting for results: enough to keep the
# workers busy, few enough that shipped in-memory chunks do not pile up.
_IN_FLIGHT_PER_WORKER = 2


@dataclass
class Edges:
    """Length and the first and last ``overlap`` samples z = [u, y] of one experiment."""

    n: int = 0
    head: np.ndarray = field(default_factory=lambda: np.empty((0, 0)))
    tail: np.ndarray = field(default_factory=lambda: np.empty((0, 0)))


def _z(u: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.hstack([u, y])


def feed(
    exp: ExperimentSource, chunk_size: int, overlap: int, edges: Edges | None = None
) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Yield ``(prefix, u, y)`` per chunk: prefix = z of up to ``overlap`` samples before it.

    ``edges``, if given, receives the length and the first and last ``overlap``
    samples of the experiment once the generator is exhausted.
    """
    q = exp.n_inputs + exp.n_outputs
    carry = np.empty((0, q))
    head = np.empty((0, q))
    n = 0
    for u, y in exp.chunks(chunk_size):
        yield carry, u, y
        rows = u.shape[0]
        recent = _z(u[-overlap:], y[-overlap:])
        carry = np.concatenate([carry, recent])[-overlap:] if rows < overlap else recent
        if head.shape[0] < overlap:
            head = np.concatenate([head, _z(u[: overlap - head.shape[0]], y[: overlap - head.shape[0]])])
        n += rows
    if edges is not None:
        edges.n, edges.head, edges.tail = n, head, carry


def check_lengths(lengths: list[int | None], source: ChunkSource, horizon: int) -> None:
    """Raise InsufficientDataError for the first experiment shorter than 2 * horizon samples."""
    for exp, n in zip(source.experiments, lengths, strict=True):
        if n is not None and n < 2 * horizon:
            raise InsufficientDataError(
                f"{exp.label} has {n} samples, but a horizon of {horizon} needs at least "
                f"2 * horizon = {2 * horizon} samples in every experiment (one Hankel column); "
                "use a shorter horizon or leave the experiment out."
            )


@contextlib.contextmanager
def dask_client(execution: Execution) -> Iterator[Any]:
    """The Dask client to compute on, or ``None`` for the serial path.

    ``execution.client`` is used as given and left open; a ``scheduler`` address gets a
    client that is closed afterwards; ``parallel=True`` starts a LocalCluster of
    two single-threaded worker processes and closes it afterwards.
    """
    client, scheduler = execution.client, execution.scheduler
    if not execution.distributed:
        yield None
        return
    distributed = import_optional("distributed", "scale")
    if client is not None:
        if not isinstance(client, distributed.Client):
            raise ModelError(f"client must be a dask.distributed.Client; got {type(client).__name__}.")
        yield client
        return
    if scheduler is not None:
        try:
            # The connect timeout is Dask's setting distributed.comm.timeouts.connect.
            own = distributed.Client(scheduler)
        except (OSError, TimeoutError) as exc:
            raise PlantwiseError(
                f"cannot reach the Dask scheduler at {scheduler!r} ({exc}); start one with "
                "`dask scheduler` and workers with `dask worker ADDRESS`, or check the address."
            ) from None
        with own:
            yield own
        return
    with (
        # Loopback only, and a free port for the dashboard (8787 may belong to another cluster).
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0"
        ) as cluster,
        distributed.Client(cluster) as own,
    ):
        yield own


def _read_and_run(
    exp: ExperimentSource, start: int, stop: int, n_prefix: int, kernel: Kernel, args: tuple[Any, ...]
) -> Any:
    """On a worker: read samples [start, stop) (the first ``n_prefix`` are the overlap) and run."""
    chunk = exp.read(start, stop)
    prefix = _z(chunk.u[:n_prefix], chunk.y[:n_prefix])
    return kernel(prefix, chunk.u[n_prefix:], chunk.y[n_prefix:], *args)


def run_pass(
    source: ChunkSource,
    overlap: int,
    kernel: Kernel,
    args: tuple[Any, ...],
    combine: Callable[[Any, Any], Any],
    horizon: int,
    execution: Execution,
) -> tuple[Any, list[Edges]]:
    """Reduce ``kernel`` over all chunks of all experiments; also return each experiment's edges.

    Raises
    ------
    InsufficientDataError
        If an experiment has fewer than 2 * horizon samples (checked before reading
        where the length is known, otherwise after).
    """
    check_lengths([exp.n_samples for exp in source.experiments], source, horizon)
    edges = [Edges() for _ in source.experiments]
    with dask_client(execution) as cluster:
        if cluster is None:
            result = _serial(source, overlap, kernel, args, combine, edges)
        else:
            result = _distributed(cluster, source, overlap, kernel, args, combine, edges)
    check_lengths([e.n for e in edges], source, horizon)
    return result, edges


def _serial(
    source: ChunkSource,
    overlap: int,
    kernel: Kernel,
    args: tuple[Any, ...],
    combine: Callable[[Any, Any], Any],
    edges: list[Edges],
) -> Any:
    result = None
    with progress_bar(source.n_samples, source.progress) as bar:
        for exp, exp_edges in zip(source.experiments, edges, strict=True):
            for prefix, u, y in feed(exp, source.chunk_size, overlap, exp_edges):
                part = kernel(prefix, u, y, *args)
                result = part if result is None else combine(result, part)
                bar.update(u.shape[0])
    return result


def _tasks(
    source: ChunkSource, overlap: int, kernel: Kernel, args: tuple[Any, ...], edges: list[Edges]
) -> Iterator[tuple[Callable[..., Any], tuple[np.ndarray, ...], tuple[Any, ...], int]]:
    """Yield ``(function, arrays, arguments, samples)`` per chunk task, experiment by experiment.

    The task is ``function(*arrays, *arguments)``; ``arrays`` are data read here, to be
    sent to the cluster.
    """
    size = source.chunk_size
    for exp, exp_edges in zip(source.experiments, edges, strict=True):
        n = exp.n_samples
        if exp.portable and exp.random_access and n is not None:
            for start in range(0, n, size):
                first, stop = max(0, start - overlap), min(n, start + size)
                yield _read_and_run, (), (exp, first, stop, start - first, kernel, args), stop - start
            head, tail = exp.read(0, min(overlap, n)), exp.read(max(0, n - overlap), n)
            exp_edges.n, exp_edges.head, exp_edges.tail = n, _z(*head), _z(*tail)
        else:
            for prefix, u, y in feed(exp, size, overlap, exp_edges):
                yield kernel, (prefix, u, y), args, u.shape[0]


def _distributed(
    client: Any,
    source: ChunkSource,
    overlap: int,
    kernel: Kernel,
    args: tuple[Any, ...],
    combine: Callable[[Any, Any], Any],
    edges: list[Edges],
) -> Any:
    """Submit the chunk tasks a few at a time and combine finished results pairwise on the workers."""
    distributed = import_optional("distributed", "scale")
    workers = max(1, len(client.scheduler_info().get("workers", {})))
    limit = _IN_FLIGHT_PER_WORKER * workers + 1
    tasks = _tasks(source, overlap, kernel, args, edges)
    pending = distributed.as_completed()
    samples: dict[str, int] = {}
    live: set[Any] = set()  # futures not yet combined; dropping a reference frees it on the worker

    def submit_next() -> bool:
        task = next(tasks, None)
        if task is None:
            return False
        function, arrays, arguments, rows = task
        # Scattered rather than embedded in the task, as Dask recommends for data.
        shipped = client.scatter(list(arrays), hash=False) if arrays else []
        future = client.submit(function, *shipped, *arguments, pure=False)
        samples[future.key] = rows
        live.add(future)
        pending.add(future)
        return True

    held = None
    try:
        with progress_bar(source.n_samples, source.progress) as bar:
            while len(samples) < limit and submit_next():
                pass
            for future in pending:
                if future.status == "error":
                    future.result()
                if future.key in samples:
                    bar.update(samples.pop(future.key))
                    submit_next()
                if held is None:
                    held = future
                else:
                    combined = client.submit(combine, held, future, pure=False)
                    live.add(combined)
                    live.difference_update((held, future))
                    pending.add(combined)
                    held = None
        return None if held is None else held.result()
    except BaseException:
        client.cancel([f for f in live if not f.done()])
        raise
