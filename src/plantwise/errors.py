"""Exception and warning types of plantwise.

Every error a user can trigger with bad input is one of these, raised at the
boundary of a public function with a message that says what was wrong and what
to do about it. They subclass the matching built-in (``ValueError``,
``RuntimeError``, ...) so generic handlers keep working.
"""

from __future__ import annotations

__all__ = [
    "PlantwiseError",
    "DataError",
    "InsufficientDataError",
    "ExcitationError",
    "FileFormatError",
    "ModelError",
    "StabilityError",
    "StructureError",
    "AlgebraicLoopError",
    "NumericalError",
    "ConvergenceError",
    "MissingDependencyError",
    "PlantwiseWarning",
    "StoreError",
    "ClusterError",
    "located",
]


class PlantwiseError(Exception):
    """Base class of every exception raised by plantwise."""


class DataError(PlantwiseError, ValueError):
    """Input/output data are malformed: shapes, NaN/inf, sample time, names."""


class InsufficientDataError(DataError):
    """Too few samples for the requested orders, horizon or split."""


class ExcitationError(DataError):
    """The data do not excite the model: a rank-deficient regressor or Gram."""


class FileFormatError(DataError):
    """A file could not be read as the expected format."""


class ModelError(PlantwiseError, ValueError):
    """A model is malformed or does not support the requested operation."""


class StabilityError(ModelError):
    """A model is unstable where stability is required."""


class StructureError(PlantwiseError, ValueError):
    """A plant structure or model structure (orders, connections) is inconsistent."""


class AlgebraicLoopError(StructureError):
    """An interconnection has an algebraic loop (singular I - L_uy D_M)."""


class NumericalError(PlantwiseError, ArithmeticError):
    """A computation failed numerically: singular or non-PSD matrices, overflow."""


class ConvergenceError(PlantwiseError, RuntimeError):
    """An iterative method stopped without meeting its convergence criterion."""


class MissingDependencyError(PlantwiseError, ImportError):
    """An optional dependency needed for the requested feature is not installed."""


class PlantwiseWarning(UserWarning):
    """A result was computed but deserves the user's attention."""


class StoreError(PlantwiseError):
    """A model store cannot be opened, read or written, or has no such model or version."""


class ClusterError(PlantwiseError, ConnectionError):
    """A Dask scheduler cannot be reached or a cluster cannot be started."""


def located(exc: PlantwiseError, where: str) -> PlantwiseError:
    """The same kind of error with ``where`` (a unit, a signal, a file and line) in front of its message.

    At plant scale an error must say where it happened: ``raise located(exc, "unit 'h3_pipe'") from exc``.

    Parameters
    ----------
    exc : PlantwiseError
        The error raised deep down.
    where : str
        Where it happened, e.g. ``"unit 'h3_pipe', experiment 'step'"``.

    Returns
    -------
    PlantwiseError
        A new instance of ``type(exc)`` (so handlers keep matching) with the message
        ``"<where>: <message>"``; an error already located there is returned as it is.
    """
    message = str(exc)
    if message.startswith(f"{where}:"):
        return exc
    return type(exc)(f"{where}: {message}")
