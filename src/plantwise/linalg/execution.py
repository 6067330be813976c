"""How a computation runs: chunk size, serial or Dask, progress. One object for every method that streams."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from plantwise.errors import ModelError

__all__ = ["Execution", "as_execution"]


@dataclass(frozen=True)
class Execution:
    """Execution options shared by every streaming or distributable method.

    Parameters
    ----------
    chunk_size : int, optional
        Samples read per chunk from a chunk source; the source's own default if omitted.
    client : dask.distributed.Client, optional
        Run the passes as tasks on this client's cluster.
    scheduler : str, optional
        Address of a Dask scheduler, e.g. ``"tcp://host:8786"``: connect, compute, disconnect.
    parallel : bool, default False
        Start a local Dask cluster of worker processes for the duration of the call.
    progress : bool, default False
        Show a progress bar (tqdm).

    At most one of ``client``, ``scheduler`` and ``parallel`` may be given, and ``chunk_size`` must
    be a positive integer; otherwise a ModelError is raised, as by the chunk sources.

    Examples
    --------
    >>> from plantwise.linalg import Execution
    >>> Execution(chunk_size=100_000, progress=True).distributed
    False
    """

    chunk_size: int | None = None
    client: Any = None
    scheduler: str | None = None
    parallel: bool = False
    progress: bool = False

    def __post_init__(self) -> None:
        if self.chunk_size is not None:
            if isinstance(self.chunk_size, bool) or not isinstance(self.chunk_size, int) or self.chunk_size < 1:
                raise ModelError(f"chunk_size must be >= 1 (a positive integer); got {self.chunk_size!r}.")
        chosen = [name for name, value in (("client", self.client is not None),
                                           ("scheduler", self.scheduler is not None),
                                           ("parallel", bool(self.parallel))) if value]
        if len(chosen) > 1:
            raise ModelError(f"give at most one of client, scheduler and parallel; got {', '.join(chosen)}.")
        if self.scheduler is not None and not isinstance(self.scheduler, str):
            raise ModelError(f"scheduler must be an address such as 'tcp://host:8786'; got {self.scheduler!r}.")

    @property
    def distributed(self) -> bool:
        """True if the work runs as Dask tasks."""
        return self.client is not None or self.scheduler is not None or bool(self.parallel)


def as_execution(execution: Execution | None) -> Execution:
    """The execution options to use.

    Parameters
    ----------
    execution : Execution or None
        What the caller passed.

    Returns
    -------
    Execution
        ``execution``, or the default (serial, the source's chunk size, no progress) for None.

    Raises
    ------
    ModelError
        If ``execution`` is something else.
    """
    if execution is None:
        return Execution()
    if not isinstance(execution, Execution):
        raise ModelError(f"execution must be a plantwise.linalg.Execution; got {type(execution).__name__}.")
    return execution
