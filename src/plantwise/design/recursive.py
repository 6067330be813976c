"""Recursive ARX estimation with covariance, and prediction-quality monitoring (seed Sec. 2.8).

LQID updates the model p.d.f. from each new input/output pair; the seed also proposes model
quality monitoring (prediction monitoring) that initiates re-identification.
"""

from __future__ import annotations

import numpy as np

from plantwise.errors import DataError, ModelError
from plantwise.validation import as_matrix, check_order

__all__ = ["RecursiveARX", "PredictionMonitor", "arx_regressor_from_state"]


def arx_regressor_from_state(x: np.ndarray, u: float, na: int, nb: int) -> np.ndarray:
    """Regressor of ``y_{t+1}`` from the ARX state ``x_t = [y_t..y_{t-na+1}, u_{t-1}..u_{t-nb+1}]`` and ``u_t``."""
    return np.concatenate([-x[:na], [u], x[na:na + nb - 1]])


class RecursiveARX:
    """Recursive least squares for the SISO ARX model ``A(q) y = B(q) u + e`` (delay 1).

    ``y_{t+1} = -a_1 y_t - .. - a_na y_{t-na+1} + b_1 u_t + .. + b_nb u_{t-nb+1} + e_{t+1}``,
    parameters ``theta = [a_1..a_na, b_1..b_nb]`` with Gaussian p.d.f. ``N(theta, s2 P)``.

    Parameters
    ----------
    na, nb : int
        Orders, ``na >= 1``, ``nb >= 1``.
    theta0 : array_like, shape (na + nb,)
        Prior mean.
    P0 : array_like, shape (na + nb, na + nb)
        Prior normalized covariance (SPD).
    s2 : float
        Noise variance ``s^2`` (known, or a prior guess; see ``estimate_noise``).
    forgetting : float
        Forgetting factor in (0, 1]; 1 is plain RLS.
    estimate_noise : bool
        Update ``s2`` from the a-priori prediction errors.
    """

    def __init__(self, na: int, nb: int, theta0, P0, s2: float = 1.0, forgetting: float = 1.0,
                 estimate_noise: bool = False) -> None:
        self.na = check_order(na, "na", 1)
        self.nb = check_order(nb, "nb", 1)
        d = self.na + self.nb
        self.theta = np.asarray(theta0, dtype=float).reshape(-1).copy()
        if self.theta.shape != (d,):
            raise ModelError(f"theta0 must have na + nb = {d} entries; got {self.theta.shape}.")
        self.P = as_matrix(P0, "P0", (d, d))
        if np.linalg.eigvalsh((self.P + self.P.T) / 2)[0] <= 0:
            raise ModelError("P0 must be symmetric positive definite.")
        if not (0 < forgetting <= 1):
            raise ModelError(f"forgetting must be in (0, 1]; got {forgetting!r}.")
        if not (np.isfinite(s2) and s2 > 0):
            raise ModelError(f"s2 must be a positive noise variance; got {s2!r}.")
        self.s2 = float(s2)
        self.forgetting = float(forgetting)
        self.estimate_noise = bool(estimate_noise)
        self._n = 0

    @property
    def covariance(self) -> np.ndarray:
        """Parameter covariance ``s2 P``."""
        return self.s2 * self.P

    def update(self, phi: np.ndarray, y: float) -> float:
        """Update with regressor ``phi`` and new output ``y``; return the normalized prediction error.

        The normalized error ``(y - phi'theta) / sqrt(s2 (1 + phi'P phi))`` is N(0, 1) when the
        model p.d.f. is right; :class:`PredictionMonitor` watches it.
        """
        phi = np.asarray(phi, dtype=float).reshape(-1)
        if not np.isfinite(y) or not np.all(np.isfinite(phi)):
            raise DataError("the regressor and the output must be finite.")
        err = float(y - phi @ self.theta)
        Pphi = self.P @ phi
        denom = self.forgetting + float(phi @ Pphi)
        z = err / np.sqrt(self.s2 * (1 + float(phi @ Pphi)))
        gain = Pphi / denom
        self.theta = self.theta + gain * err
        self.P = (self.P - np.outer(gain, Pphi)) / self.forgetting
        self.P = (self.P + self.P.T) / 2
        if self.estimate_noise:
            self._n += 1
            self.s2 += (err**2 / (1 + float(phi @ Pphi)) - self.s2) / max(self._n, 10)
        return z

    def inflate(self, factor: float) -> None:
        """Multiply the covariance by ``factor`` (re-identification after a detected change)."""
        self.P = self.P * float(factor)


class PredictionMonitor:
    """Model-quality monitor on normalized prediction errors (seed Sec. 2.8).

    An exponentially weighted mean of squared normalized errors ``z_t^2`` is 1 on average
    for a correct model. When it exceeds ``threshold`` the monitor fires: the loop raises the
    extra-cost allowance to ``k_raise`` for ``hold`` samples and inflates the covariance, so the
    model is re-identified.

    Parameters
    ----------
    memory : float
        Forgetting of the weighted mean, in (0, 1).
    threshold : float
        Alarm level of the mean of ``z^2`` (> 1).
    hold : int
        Samples the raised allowance lasts after the last alarm.
    """

    def __init__(self, memory: float = 0.95, threshold: float = 3.0, hold: int = 40) -> None:
        if not (0 < memory < 1):
            raise ModelError(f"memory must be in (0, 1); got {memory!r}.")
        if not threshold > 1:
            raise ModelError(f"threshold must be > 1 (the mean of z^2 for a correct model); got {threshold!r}.")
        self.memory, self.threshold, self.hold = float(memory), float(threshold), check_order(hold, "hold", 1)
        self.level = 1.0
        self._left = 0

    def update(self, z: float) -> bool:
        """Feed one normalized prediction error; return True on a new alarm."""
        self.level = self.memory * self.level + (1 - self.memory) * z * z
        self._left = max(self._left - 1, 0)
        if self.level > self.threshold:
            fresh = self._left == 0
            self._left = self.hold
            self.level = 1.0
            return fresh
        return False

    @property
    def active(self) -> bool:
        """True while the raised allowance holds."""
        return self._left > 0
