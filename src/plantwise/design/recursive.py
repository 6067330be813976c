"""Recursive ARX estimation with covariance, and prediction-quality monitoring (seed Sec. 2.8).

LQID updates the model p.d.f. from each new input/output pair; the seed also proposes model
quality monitoring (prediction monitoring) that initiates re-identification.
"""

from __future__ import annotations

import numpy as np

from plantwise.errors import DataError, ModelError
from plantwise.models import ARX
from plantwise.validation import check_order

__all__ = ["RecursiveARX", "PredictionMonitor"]


class RecursiveARX:
    """Recursive least squares for an ARX model with Gaussian parameter p.d.f. (seed Sec. 2.8).

    ``y(t) = phi(t)' theta + e(t)`` with the ARX regressor ``phi`` and parameters ``theta`` in
    the model's ``getpvec`` order; the p.d.f. is ``N(theta, s2 P)`` (Ljung 1999, Sec. 11.2).

    Parameters
    ----------
    prior : ARX
        Prior model: its parameters are the prior mean, its normalized covariance the prior
        ``P0`` (symmetric positive definite), its noise variance ``s2`` (known, or a prior guess;
        see ``estimate_noise``).
    forgetting : float
        Forgetting factor in (0, 1]; 1 is plain RLS.
    estimate_noise : bool
        Update ``s2`` from the a-priori prediction errors.

    Attributes
    ----------
    parameters : ndarray, shape (d,)
        Current parameter mean.
    normalized_covariance : ndarray, shape (d, d)
        Current ``P``.
    noise_variance : float
        Current ``s2``.

    Raises
    ------
    ModelError
        The prior is not an ARX model, carries no covariance, ``P0`` is not positive definite,
        ``s2 <= 0`` or the forgetting factor is outside (0, 1].
    """

    def __init__(self, prior: ARX, forgetting: float = 1.0, estimate_noise: bool = False) -> None:
        if not isinstance(prior, ARX):
            raise ModelError(f"the prior must be an ARX model; got {type(prior).__name__}.")
        P = np.array(prior.normalized_covariance, dtype=float)
        if np.linalg.eigvalsh((P + P.T) / 2)[0] <= 0:
            raise ModelError("the prior's normalized covariance P0 must be symmetric positive definite.")
        if not (0 < forgetting <= 1):
            raise ModelError(f"forgetting must be in (0, 1]; got {forgetting!r}.")
        s2 = prior.noise_variance
        if not (np.isfinite(s2) and s2 > 0):
            raise ModelError(f"the prior's noise_variance must be positive; got {s2!r}.")
        self._prior = prior
        self.parameters = np.array(prior.parameters, dtype=float)
        self.normalized_covariance = P
        self.noise_variance = float(s2)
        self.forgetting = float(forgetting)
        self.estimate_noise = bool(estimate_noise)
        self._n = 0

    @property
    def covariance(self) -> np.ndarray:
        """Parameter covariance ``s2 P``."""
        return self.noise_variance * self.normalized_covariance

    @property
    def model(self) -> ARX:
        """The current estimate: the prior's structure and names with the current mean, ``P`` and ``s2``."""
        # update() keeps theta finite, P symmetric PSD and s2 > 0: no re-validation per sample
        return self._prior._with_checked_parameters(
            self.parameters.copy(), self.normalized_covariance.copy(), self.noise_variance
        )

    def update(self, phi: np.ndarray, y: float) -> float:
        """Update with regressor ``phi`` and new output ``y``.

        Parameters
        ----------
        phi : array_like, shape (d,)
            Regressor of ``y`` in the model's parameter order.
        y : float
            The new output.

        Returns
        -------
        float
            The normalized a-priori prediction error ``(y - phi'theta) / sqrt(s2 (1 + phi'P phi))``,
            N(0, 1) when the model p.d.f. is right; :class:`PredictionMonitor` watches it.

        Raises
        ------
        DataError
            The regressor or the output is not finite.
        """
        phi = np.asarray(phi, dtype=float).reshape(-1)
        if not np.isfinite(y) or not np.all(np.isfinite(phi)):
            raise DataError("the regressor and the output must be finite.")
        err = float(y - phi @ self.parameters)
        Pphi = self.normalized_covariance @ phi
        denom = self.forgetting + float(phi @ Pphi)
        z = err / np.sqrt(self.noise_variance * (1 + float(phi @ Pphi)))
        gain = Pphi / denom
        self.parameters = self.parameters + gain * err
        P = (self.normalized_covariance - np.outer(gain, Pphi)) / self.forgetting
        self.normalized_covariance = (P + P.T) / 2
        if self.estimate_noise:
            self._n += 1
            self.noise_variance += (err**2 / (1 + float(phi @ Pphi)) - self.noise_variance) / max(self._n, 10)
        return z

    def inflate(self, factor: float) -> None:
        """Multiply the covariance by ``factor`` (re-identification after a detected change).

        Parameters
        ----------
        factor : float
            Inflation factor (> 1 forgets).
        """
        self.normalized_covariance = self.normalized_covariance * float(factor)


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
        """Feed one normalized prediction error.

        Parameters
        ----------
        z : float
            Normalized prediction error, e.g. from :meth:`RecursiveARX.update`.

        Returns
        -------
        bool
            True on a new alarm.
        """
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
