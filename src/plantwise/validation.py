"""Input checks shared by every public function (one place, as in scikit-learn).

Public functions call these at their boundary; nothing downstream re-checks.
All checks return new arrays and never modify the caller's data.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from plantwise.errors import DataError, ModelError, NumericalError, StructureError

__all__ = [
    "as_signal",
    "as_matrix",
    "check_finite",
    "check_names",
    "check_sample_time",
    "check_order",
    "check_orders_per_input",
    "check_rng",
    "check_covariance",
]


def check_finite(x: np.ndarray, name: str, error: type[Exception] = DataError) -> None:
    """Raise ``error`` naming ``name`` and the first bad index if ``x`` has NaN or inf."""
    if not np.all(np.isfinite(x)):
        bad = np.argwhere(~np.isfinite(x))[0]
        where = ", ".join(str(int(i)) for i in bad)
        raise error(
            f"{name} contains NaN or inf (first at index [{where}]); "
            "remove or interpolate missing samples before passing the data."
        )


def as_signal(x: Any, name: str, n_samples: int | None = None, finite: bool = True) -> np.ndarray:
    """Return ``x`` as a real float array of shape (N, channels), copied.

    A 1-D array is one channel. ``n_samples`` checks the number of rows.
    ``finite=False`` leaves the NaN/inf check to a caller that can name channels.
    """
    if np.iscomplexobj(x):
        raise DataError(f"{name} must be real-valued; got complex data.")
    try:
        arr = np.array(x, dtype=float, copy=True)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{name} must be numeric array-like; got {type(x).__name__}: {exc}") from None
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise DataError(
            f"{name} must have shape (N,) or (N, channels); got an array with shape {arr.shape}."
        )
    if n_samples is not None and arr.shape[0] != n_samples:
        raise DataError(f"{name} has {arr.shape[0]} samples, expected {n_samples}.")
    if finite:
        check_finite(arr, name)
    return arr


def as_matrix(
    x: Any,
    name: str,
    shape: tuple[int | None, int | None] | None = None,
    error: type[Exception] = ModelError,
) -> np.ndarray:
    """Return ``x`` as a finite 2-D float array; ``None`` entries of ``shape`` are free."""
    if np.iscomplexobj(x):
        raise error(f"{name} must be real-valued; got complex entries.")
    try:
        arr = np.array(x, dtype=float, copy=True)
    except (TypeError, ValueError) as exc:
        raise error(f"{name} must be a numeric matrix; got {type(x).__name__}: {exc}") from None
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    if arr.ndim != 2:
        raise error(f"{name} must be 2-D; got shape {arr.shape}.")
    if shape is not None:
        for axis, want in enumerate(shape):
            if want is not None and arr.shape[axis] != want:
                raise error(
                    f"{name} has shape {arr.shape}, but dimension {axis} must be {want} "
                    f"(expected shape {tuple('*' if s is None else s for s in shape)})."
                )
    check_finite(arr, name, error)
    return arr


def check_names(
    names: Sequence[str] | None, count: int, default_prefix: str, what: str
) -> tuple[str, ...]:
    """Return ``count`` unique channel names, generating ``prefix0..`` when ``names`` is None."""
    if names is None:
        return tuple(f"{default_prefix}{i}" for i in range(count))
    if isinstance(names, str):
        names = [names]
    names = tuple(str(n) for n in names)
    if len(names) != count:
        raise DataError(f"{what}: got {len(names)} names for {count} channels.")
    seen: set[str] = set()
    dup = sorted({n for n in names if n in seen or seen.add(n)})
    if dup:
        raise DataError(f"{what}: duplicate names {dup}; every channel needs a unique name.")
    return names


def check_sample_time(Ts: Any, allow_continuous: bool = False) -> float | None:
    """Return a validated sample time; ``None`` means continuous time where allowed."""
    if Ts is None:
        if allow_continuous:
            return None
        raise DataError("Ts must be a positive sample time in seconds; got None.")
    try:
        value = float(Ts)
    except (TypeError, ValueError):
        raise DataError(f"Ts must be a positive number of seconds; got {Ts!r}.") from None
    if not np.isfinite(value) or value <= 0:
        raise DataError(f"Ts must be a positive, finite sample time in seconds; got {Ts!r}.")
    return value


def check_order(value: Any, name: str, minimum: int = 0, error: type[Exception] = ModelError) -> int:
    """Return ``value`` as an int >= ``minimum`` (orders, delays, horizons, lags, lengths); else ``error``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise error(f"{name} must be an integer >= {minimum}; got {value!r}.")
    if value < minimum:
        raise error(f"{name} must be >= {minimum}; got {value}.")
    return int(value)


def check_orders_per_input(value: Any, n_inputs: int, name: str, minimum: int = 0) -> tuple[int, ...]:
    """Return one order or delay per input from a scalar (broadcast) or a sequence."""
    if np.isscalar(value):
        values = [value] * n_inputs
    else:
        try:
            values = list(value)
        except TypeError:
            raise ModelError(f"{name} must be an integer or one integer per input; got {value!r}.") from None
    if len(values) != n_inputs:
        raise StructureError(f"{name} needs one value per input ({n_inputs} inputs); got {len(values)}.")
    return tuple(check_order(v, f"{name}[{j}]", minimum) for j, v in enumerate(values))


def check_rng(rng: Any) -> np.random.Generator:
    """Return a Generator from a Generator or an int seed; refuse global state."""
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    raise DataError(
        "rng must be a numpy.random.Generator or an int seed "
        f"(e.g. numpy.random.default_rng(0)); got {rng!r}."
    )


def check_covariance(cov: Any, name: str, size: int | None = None, tol: float = 1e-10) -> np.ndarray:
    """Return a symmetric positive semidefinite covariance matrix or raise ``NumericalError``.

    Asymmetry and negative eigenvalues are judged relative to the largest
    eigenvalue with tolerance ``tol``.
    """
    arr = as_matrix(cov, name, (size, size), error=DataError)
    if arr.shape[0] != arr.shape[1]:
        raise DataError(f"{name} must be square; got shape {arr.shape}.")
    scale = max(float(np.max(np.abs(arr), initial=0.0)), np.finfo(float).tiny)
    if np.max(np.abs(arr - arr.T), initial=0.0) > tol * scale:
        raise NumericalError(f"{name} is not symmetric; pass (C + C.T) / 2 if that is intended.")
    sym = (arr + arr.T) / 2
    eig_min = float(np.linalg.eigvalsh(sym)[0]) if sym.size else 0.0
    if eig_min < -tol * scale:
        raise NumericalError(
            f"{name} is not positive semidefinite (smallest eigenvalue {eig_min:.3g}); "
            "a covariance must be PSD."
        )
    return sym


def physical_memory() -> int:
    """Bytes of physical memory of this machine (0 where the platform does not say)."""
    import os

    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return 0


def check_array_size(shape: tuple[int, ...], what: str, itemsize: int = 8, copies: int = 4) -> None:
    """ModelError when ``copies`` arrays of ``shape`` (a computation's working set) would not fit in memory."""
    need = float(np.prod([float(x) for x in shape])) * itemsize * copies
    have = physical_memory()
    if have and need > have:
        raise ModelError(
            f"{what} would need arrays of shape {tuple(int(x) for x in shape)}, about {need / 2**30:.3g} GiB, more "
            f"than this machine's {have / 2**30:.3g} GiB of memory; ask for fewer samples."
        )
