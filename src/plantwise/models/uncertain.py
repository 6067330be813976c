"""A SISO transfer function with Gaussian coefficients: the plant-wide channel of seed Sec. 2.3.

:func:`plantwise.combine.propagate` returns one :class:`UncertainTransferFunction` per
(input, output) channel of a plant assembled from uncertain submodels: the mean and joint
covariance of the numerator and denominator coefficients [N; D] of G = N(q^-1) / D(q^-1).
It offers the interface of every model (:class:`plantwise.models.lti.LTIModel`), with the
uncertainty propagated to first order into the frequency, step and impulse responses.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal

from plantwise._optional import import_optional
from plantwise.errors import ModelError, PlantwiseWarning, StabilityError
from plantwise.linalg.polynomial import filtered_response, rational_response
from plantwise.models.lti import FrequencyResponse, TimeResponse, as_frequencies, check_n_samples, decay_samples
from plantwise.models.provenance import Provenance
from plantwise.validation import check_rng

__all__ = ["UncertainTransferFunction"]


@dataclass(frozen=True)
class UncertainTransferFunction:
    """G = N(q^-1) / D(q^-1) with the mean and joint covariance of the coefficients [N; D].

    Derived quantities treat the coefficients as Gaussian with these moments and propagate
    them to first order (frequency response, step and impulse responses, DC-gain variance);
    the DC-gain mean carries the second-order term.

    Attributes
    ----------
    num : ndarray, shape (n_N,)
        Mean numerator coefficients in powers of q^-1.
    den : ndarray, shape (n_D,)
        Mean denominator coefficients in powers of q^-1.
    covariance : ndarray, shape (n_N + n_D, n_N + n_D)
        Joint covariance of [num; den].
    Ts : float
        Sample time in seconds.
    input_names, output_names : tuple of one str
        The channel's input and output.
    at_one : (ndarray (2,), ndarray (2, 2)) or None
        Mean and covariance of (N(1), D(1)) computed as such (see :meth:`dcgain`).
    provenance : Provenance or None
        How the transfer function was obtained.
    """

    num: np.ndarray
    den: np.ndarray
    covariance: np.ndarray
    Ts: float
    input_names: tuple[str, ...] = ("u",)
    output_names: tuple[str, ...] = ("y",)
    at_one: tuple[np.ndarray, np.ndarray] | None = None
    provenance: Provenance | None = None

    def __post_init__(self) -> None:
        num = np.atleast_1d(np.asarray(self.num, dtype=float))
        den = np.atleast_1d(np.asarray(self.den, dtype=float))
        cov = np.asarray(self.covariance, dtype=float)
        size = num.size + den.size
        if num.ndim != 1 or den.ndim != 1 or cov.shape != (size, size):
            raise ModelError(
                f"num and den must be 1-D coefficient arrays and covariance ({size}, {size}), the covariance of "
                f"[num; den]; got shapes {num.shape}, {den.shape} and {cov.shape}."
            )
        object.__setattr__(self, "num", num)
        object.__setattr__(self, "den", den)
        object.__setattr__(self, "covariance", cov)
        for name in ("input_names", "output_names"):
            names = tuple(str(n) for n in getattr(self, name))
            if len(names) != 1:
                raise ModelError(f"an uncertain transfer function is SISO: {name} needs one name; got {list(names)}.")
            object.__setattr__(self, name, names)

    @property
    def n_inputs(self) -> int:
        """Number of inputs: 1."""
        return 1

    @property
    def n_outputs(self) -> int:
        """Number of outputs: 1."""
        return 1

    @property
    def num_std(self) -> np.ndarray:
        """Standard deviations of the numerator coefficients."""
        return np.sqrt(np.maximum(np.diag(self.covariance)[: self.num.size], 0.0))

    @property
    def den_std(self) -> np.ndarray:
        """Standard deviations of the denominator coefficients."""
        return np.sqrt(np.maximum(np.diag(self.covariance)[self.num.size:], 0.0))

    def with_provenance(self, provenance: Provenance | None) -> UncertainTransferFunction:
        """Return a copy that records ``provenance``.

        Parameters
        ----------
        provenance : Provenance or None

        Returns
        -------
        UncertainTransferFunction
        """
        return dataclasses.replace(self, provenance=provenance)

    def poles(self) -> np.ndarray:
        """Roots of the mean denominator, in z.

        Returns
        -------
        ndarray of complex
        """
        return _roots(self.den)

    def zeros(self) -> np.ndarray:
        """Roots of the mean numerator, in z.

        Returns
        -------
        ndarray of complex
        """
        return _roots(self.num)

    def sample(self, n: int, rng: np.random.Generator | int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Draws of (num, den) from the Gaussian with these moments.

        Parameters
        ----------
        n : int
            Number of draws.
        rng : Generator, int or None
            Source of randomness.

        Returns
        -------
        num, den : ndarray, shapes (n, n_N) and (n, n_D)
        """
        gen = check_rng(rng)
        draws = gen.multivariate_normal(np.r_[self.num, self.den], self.covariance, size=int(n), method="eigh")
        return draws[:, : self.num.size], draws[:, self.num.size:]

    def pole_samples(self, n: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """Poles of ``n`` draws (Gaussian approximation of the coefficients), flattened.

        Parameters
        ----------
        n : int
            Number of draws.
        rng : Generator, int or None
            Source of randomness.

        Returns
        -------
        ndarray of complex
        """
        _, den = self.sample(n, rng)
        return np.concatenate([_roots(d) for d in den])

    def freqresp(self, omega: Any) -> FrequencyResponse:
        """Frequency response with the first-order covariance of (Re G, Im G).

        Parameters
        ----------
        omega : array_like, shape (n_w,)
            Frequencies in rad/s.

        Returns
        -------
        FrequencyResponse
            ``response`` (n_w, 1, 1) and ``covariance`` (n_w, 1, 1, 2, 2), with the exact Jacobian
            of :func:`plantwise.linalg.polynomial.rational_response`.
        """
        w = as_frequencies(omega)
        r = rational_response(np.exp(-1j * w * self.Ts), self.num, [self.den])
        jac = np.hstack([r.numerator, r.denominators[0]])
        ri = np.stack([jac.real, jac.imag], axis=1)
        cov = np.einsum("wid,de,wje->wij", ri, self.covariance, ri)
        return FrequencyResponse(w, r.value[:, None, None], cov[:, None, None])

    def step(self, n_samples: int | None = None) -> TimeResponse:
        """Step response of the mean coefficients and its first-order standard deviation.

        Parameters
        ----------
        n_samples : int, optional
            Number of samples; default until the slowest mean pole has decayed to 1e-4.

        Returns
        -------
        TimeResponse
            ``y`` and ``std`` (N, 1, 1). With D s = N u: ds/dN_k = q^-k u / D and
            ds/dD_k = -q^-k s / D (exact Jacobian, :func:`plantwise.linalg.polynomial.filtered_response`).
        """
        return self._test_signal_response(n_samples, pulse=False)

    def impulse(self, n_samples: int | None = None) -> TimeResponse:
        """Unit-pulse response (impulse-response coefficients) and its first-order standard deviation.

        Parameters
        ----------
        n_samples : int, optional
            As in :meth:`step`.

        Returns
        -------
        TimeResponse
            ``y`` and ``std`` (N, 1, 1).
        """
        return self._test_signal_response(n_samples, pulse=True)

    def _test_signal_response(self, n_samples: int | None, pulse: bool) -> TimeResponse:
        n_samples = check_n_samples(n_samples)
        poles = self.poles()
        n = n_samples if n_samples is not None else decay_samples(poles, poles.size)
        u = np.zeros(n) if pulse else np.ones(n)
        u[0] = 1.0
        r = filtered_response(u, self.num, [self.den])
        jac = np.hstack([r.numerator, r.denominators[0]])
        var = np.einsum("ti,ij,tj->t", jac, self.covariance, jac)
        return TimeResponse(np.arange(n) * self.Ts, r.value[:, None, None], np.sqrt(np.maximum(var, 0.0))[:, None, None])

    def dcgain(self) -> np.ndarray:
        """Mean of N(1) / D(1) to second order.

        Returns
        -------
        ndarray, shape (1, 1)

        Raises
        ------
        StabilityError
            The mean denominator vanishes at z = 1 (an integrator).

        Notes
        -----
        From :func:`plantwise.combine.propagate` the moments of N(1) and D(1) are those of the
        polynomials evaluated at z = 1 before taking expectations (``at_one``), which keeps their
        digits when D(1) is small against the coefficients (slow poles of a high-order channel);
        sums of the coefficient moments would lose them to cancellation. Otherwise (a transfer
        function built by hand) the coefficient sums are used, with a warning when D(1) has lost
        its digits. See :meth:`dcgain_variance` for the first-order variance.
        """
        return np.array([[self._dcgain_moments()[0]]])

    def dcgain_variance(self) -> np.ndarray:
        """First-order variance of N(1) / D(1).

        Returns
        -------
        ndarray, shape (1, 1)
        """
        return np.array([[self._dcgain_moments()[1]]])

    def _dcgain_moments(self) -> tuple[float, float]:
        if self.at_one is not None:
            (mn, md), C = self.at_one
            var_n, var_d, cov_nd = C[0, 0], C[1, 1], C[0, 1]
        else:
            j = np.r_[np.ones(self.num.size), np.zeros(self.den.size)]
            k = np.r_[np.zeros(self.num.size), np.ones(self.den.size)]
            mn, md = float(self.num.sum()), float(self.den.sum())
            var_n, var_d, cov_nd = j @ self.covariance @ j, k @ self.covariance @ k, j @ self.covariance @ k
        if md == 0:
            raise StabilityError("the mean denominator vanishes at z = 1: the DC gain is infinite (integrator).")
        if self.at_one is None and abs(md) < 1e-8 * np.sum(np.abs(self.den)):
            warnings.warn(
                f"D(1) = {md:.3g} is the sum of coefficients up to {np.max(np.abs(self.den)):.3g}: the DC gain from "
                "the coefficients has lost most of its digits (high-order channel); use the plant's state-space "
                "model for the mean-model gain.", PlantwiseWarning, stacklevel=3)
        mean = mn / md - cov_nd / md**2 + mn * var_d / md**3
        grad = np.array([1 / md, -mn / md**2])
        var = grad @ np.array([[var_n, cov_nd], [cov_nd, var_d]]) @ grad
        return float(mean), float(var)

    def _z_coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator of the mean model in powers of z (equal lengths)."""
        size = max(self.num.size, self.den.size)
        return np.pad(self.num, (0, size - self.num.size)), np.pad(self.den, (0, size - self.den.size))

    def to_control(self) -> Any:
        """Convert the mean model to python-control.

        Returns
        -------
        control.TransferFunction
            SISO, discrete (dt = Ts), with the signal names.
        """
        control = import_optional("control", "control")
        num, den = self._z_coefficients()
        return control.tf(num, den, self.Ts, inputs=list(self.input_names), outputs=list(self.output_names))

    def to_scipy(self) -> signal.TransferFunction:
        """Convert the mean model to SciPy.

        Returns
        -------
        scipy.signal.TransferFunction
            A ``dlti`` with ``dt = Ts`` (no names).
        """
        num, den = self._z_coefficients()
        return signal.TransferFunction(num, den, dt=self.Ts)


def _roots(coefficients: np.ndarray) -> np.ndarray:
    """Roots in z of c_0 + c_1 z^-1 + ... (trailing zero coefficients are poles/zeros at the origin)."""
    c = np.trim_zeros(np.asarray(coefficients, dtype=float), "f")
    return np.roots(c) if c.size > 1 else np.zeros(0)
