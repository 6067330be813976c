"""The one interface of every linear time-invariant model of plantwise, and its response types.

:class:`LTIModel` is what state-space models (:class:`~plantwise.models.StateSpace`),
polynomial models (:class:`~plantwise.models.ARX`, ``FIR``, ``OE``, ``ARMAX``) and uncertain
transfer functions (:class:`~plantwise.models.UncertainTransferFunction`) have in common, so
that merging, the plant, the store and the report read any of them the same way:

- ``freqresp(omega)`` returns a :class:`FrequencyResponse` (response (n_w, l, m) and, for a
  model with a parameter covariance, the covariance of (Re G, Im G));
- ``step(...)`` and ``impulse(...)`` return a :class:`TimeResponse` (``y`` (N, l, m) and,
  for a model with a parameter covariance where it is propagated, its standard deviation);
- ``dcgain()`` (l, m), ``poles()``, signal names, sizes, ``Ts``, ``with_provenance`` and the
  conversions ``to_control()`` / ``to_scipy()``.

The uncertainty bands follow first-order (Gauss) propagation of the parameter covariance
(Ljung 1999, Sec. 9.4; seed Sec. 2.2-2.3).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from scipy import stats

from plantwise.errors import DataError, ModelError
from plantwise.models.provenance import Provenance

__all__ = ["LTIModel", "FrequencyResponse", "TimeResponse"]


@dataclass(frozen=True)
class FrequencyResponse:
    """Frequency response of an l x m model with its linearized uncertainty.

    Attributes
    ----------
    omega : ndarray, shape (n_w,)
        Frequencies in rad/s.
    response : ndarray of complex, shape (n_w, l, m)
        ``response[k, i, j]`` is G_ij at ``omega[k]``: G(e^{i omega Ts}) in discrete time,
        G(i omega) in continuous time.
    covariance : ndarray, shape (n_w, l, m, 2, 2), or None
        Covariance of (Re G_ij, Im G_ij) by first-order propagation of the parameter
        covariance (Ljung 1999, Sec. 9.4); None for a model without one.
    """

    omega: np.ndarray
    response: np.ndarray
    covariance: np.ndarray | None = None

    @property
    def magnitude(self) -> np.ndarray:
        """|G|, shape (n_w, l, m)."""
        return np.abs(self.response)

    @property
    def phase(self) -> np.ndarray:
        """Phase in radians, unwrapped along frequency, shape (n_w, l, m)."""
        return np.unwrap(np.angle(self.response), axis=0)

    def _gradient_variance(self, grad: np.ndarray) -> np.ndarray:
        if self.covariance is None:
            raise ModelError("this response has no covariance; the model carries no parameter covariance.")
        return np.einsum("...i,...ij,...j->...", grad, self.covariance, grad)

    @property
    def std_magnitude(self) -> np.ndarray:
        """Standard deviation of |G| (delta method), shape (n_w, l, m)."""
        g = self.response
        mag = np.maximum(np.abs(g), np.finfo(float).tiny)
        grad = np.stack([g.real / mag, g.imag / mag], axis=-1)
        return np.sqrt(np.maximum(self._gradient_variance(grad), 0.0))

    @property
    def std_phase(self) -> np.ndarray:
        """Standard deviation of the phase in radians (delta method), shape (n_w, l, m)."""
        g = self.response
        mag2 = np.maximum(np.abs(g) ** 2, np.finfo(float).tiny)
        grad = np.stack([-g.imag / mag2, g.real / mag2], axis=-1)
        return np.sqrt(np.maximum(self._gradient_variance(grad), 0.0))

    def magnitude_band(self, level: float = 0.99) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper two-sided confidence bounds of |G| at probability ``level``.

        Parameters
        ----------
        level : float
            Probability in (0, 1) that the band holds |G| (Gaussian approximation).

        Returns
        -------
        lower, upper : ndarray, shape (n_w, l, m)
            ``|G| -+ z sigma_|G|`` with the lower bound clipped at 0.
        """
        if not 0 < level < 1:
            raise ModelError(f"level must be in (0, 1); got {level}.")
        z = stats.norm.ppf(0.5 + level / 2)
        half = z * self.std_magnitude
        return np.maximum(self.magnitude - half, 0.0), self.magnitude + half


@dataclass(frozen=True)
class TimeResponse:
    """Step or impulse response of an l x m model, with its standard deviation where known.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Times in seconds.
    y : ndarray, shape (N, l, m)
        ``y[k, i, j]`` is output ``i`` at time ``t[k]`` for the test signal on input ``j``.
    std : ndarray, shape (N, l, m), or None
        First-order standard deviation of ``y`` from the parameter covariance; None for a
        model without one.
    """

    t: np.ndarray
    y: np.ndarray
    std: np.ndarray | None = None


@runtime_checkable
class LTIModel(Protocol):
    """What every linear time-invariant model of plantwise offers.

    Attributes
    ----------
    input_names : tuple of str
        Names of the m inputs.
    output_names : tuple of str
        Names of the l outputs (a MISO polynomial model has one).
    n_inputs, n_outputs : int
        m and l.
    Ts : float or None
        Sample time in seconds; None for a continuous-time model.
    provenance : Provenance or None
        How an estimated model was obtained.

    Notes
    -----
    Implemented by :class:`~plantwise.models.StateSpace`,
    :class:`~plantwise.models.PolynomialModel` (ARX, FIR, OE, ARMAX) and
    :class:`~plantwise.models.UncertainTransferFunction`. Methods:

    - ``freqresp(omega) -> FrequencyResponse``
    - ``step(n_samples=None) -> TimeResponse`` and ``impulse(n_samples=None) -> TimeResponse``
      (discrete time: ``impulse`` is the unit-pulse response, the Markov parameters
      h_0 = D, h_k = C A^(k-1) B)
    - ``dcgain() -> ndarray (l, m)``, ``poles() -> ndarray``
    - ``with_provenance(provenance)`` (a new model), ``to_control()``, ``to_scipy()``
    """

    @property
    def input_names(self) -> tuple[str, ...]: ...

    @property
    def output_names(self) -> tuple[str, ...]: ...

    @property
    def n_inputs(self) -> int: ...

    @property
    def n_outputs(self) -> int: ...

    @property
    def Ts(self) -> float | None: ...

    @property
    def provenance(self) -> Provenance | None: ...

    def freqresp(self, omega: Any) -> FrequencyResponse: ...

    def step(self, n_samples: int | None = None) -> TimeResponse: ...

    def impulse(self, n_samples: int | None = None) -> TimeResponse: ...

    def dcgain(self) -> np.ndarray: ...

    def poles(self) -> np.ndarray: ...

    def with_provenance(self, provenance: Provenance | None) -> Any: ...

    def to_control(self) -> Any: ...

    def to_scipy(self) -> Any: ...


def decay_samples(poles: Sequence[complex] | np.ndarray, n_states: int) -> int:
    """Samples until the slowest discrete-time mode has decayed to 1e-4 of its initial size.

    Parameters
    ----------
    poles : array_like of complex
        Poles in z.
    n_states : int
        Model order (a model with all poles at the origin needs n_states + 1 samples).

    Returns
    -------
    int
        Between 10 and 10 000; 100 for a model that is not stable, 10 without states.
    """
    poles = np.asarray(poles)
    if n_states == 0 or poles.size == 0:
        return 10
    rho = float(np.max(np.abs(poles)))
    if rho >= 1.0:
        return 100
    if rho < 1e-12:
        return max(10, n_states + 1)
    return int(min(10_000, max(10, math.ceil(math.log(1e-4) / math.log(rho)) + 1)))


def check_n_samples(n_samples: Any) -> int | None:
    """Validate a response length: None or an integer >= 1.

    Parameters
    ----------
    n_samples : int or None

    Returns
    -------
    int or None
    """
    if n_samples is None:
        return None
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)):
        raise ModelError(f"n_samples must be a positive integer; got {n_samples!r}.")
    if n_samples < 1:
        raise ModelError(f"n_samples must be >= 1; got {n_samples}.")
    return int(n_samples)


def as_frequencies(omega: Any) -> np.ndarray:
    """Validate frequencies in rad/s: a real scalar or 1-D array of finite values.

    Parameters
    ----------
    omega : array_like

    Returns
    -------
    ndarray, shape (n_w,)
    """
    try:
        w = None if np.iscomplexobj(omega) else np.array(omega, dtype=float)
    except (TypeError, ValueError):
        w = None
    if w is None or w.ndim > 1:
        raise DataError(f"omega must be a real scalar or 1-D array of frequencies in rad/s; got {omega!r}.")
    w = w.reshape(-1)
    if not np.all(np.isfinite(w)):
        raise DataError("omega contains NaN or inf.")
    return w
