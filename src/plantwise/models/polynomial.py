"""Polynomial input/output models with Gaussian parameters: ARX, FIR, OE, ARMAX.

A multi-input single-output (MISO) model in the general family of Ljung (1999),
Sec. 4.2,

    A(q) y(t) = sum_j B_j(q) / F_j(q) u_j(t - nk_j) + C(q) / D(q) e(t),

with polynomials in the backward shift ``q^-1`` (``A = 1 + a_1 q^-1 + ...``,
``B_j = b_j0 + b_j1 q^-1 + ...``) and white innovations ``e`` of variance
``s^2``. The free parameters, in the order of MATLAB's ``getpvec`` (A, B, C, D,
F), are Gaussian: ``theta ~ N(theta_hat, s^2 P)`` with normalized covariance
``P`` (seed Sec. 2.2). ARX, FIR, OE and ARMAX are the usual special cases.
Multi-output plants are described by one MISO model per output.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.polynomial import polynomial as npoly
from scipy import signal

from plantwise._optional import import_optional
from plantwise.errors import DataError, ModelError, StabilityError
from plantwise.linalg.polynomial import filtered_response, rational_response
from plantwise.models.lti import FrequencyResponse, TimeResponse, as_frequencies, check_n_samples, decay_samples
from plantwise.models.provenance import Provenance
from plantwise.models.statespace import StateSpace
from plantwise.validation import (
    as_signal,
    check_array_size,
    check_covariance,
    check_names,
    check_order,
    check_orders_per_input,
    check_rng,
    check_sample_time,
)

__all__ = [
    "PolynomialModel",
    "ARX",
    "FIR",
    "OE",
    "ARMAX",
    "nrmse_fit",
]


def nrmse_fit(y: np.ndarray, y_hat: np.ndarray) -> float:
    """Normalized root-mean-square fit in percent, as MATLAB's ``compare``.

    ``100 (1 - ||y - y_hat|| / ||y - mean(y)||)``; 100 is a perfect fit, and it
    is negative when the model is worse than the mean.

    Parameters
    ----------
    y : array_like, shape (N,)
        Measured output.
    y_hat : array_like, shape (N,)
        Simulated or predicted output.

    Returns
    -------
    float
        The fit in percent.
    """
    y = np.asarray(y, dtype=float).ravel()
    y_hat = np.asarray(y_hat, dtype=float).ravel()
    if y.shape != y_hat.shape:
        raise DataError(f"y and y_hat differ in length ({y.size} vs {y_hat.size}).")
    spread = np.linalg.norm(y - y.mean())
    if spread == 0:
        raise DataError("the measured output is constant; a normalized fit is undefined.")
    return float(100.0 * (1.0 - np.linalg.norm(y - y_hat) / spread))


def _numbers(values: Any, name: str) -> np.ndarray:
    try:
        return np.atleast_1d(np.asarray(values, dtype=float)).ravel()
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be an array of real coefficients; got {values!r}.") from None


def _monic(values: Any, name: str) -> np.ndarray:
    arr = _numbers(values, name)
    if arr.size == 0 or arr[0] != 1.0:
        raise ModelError(f"{name} must be monic: a coefficient array starting with 1; got {arr.tolist()}.")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{name} contains NaN or inf.")
    return arr


def _coefficients(values: Any, name: str) -> np.ndarray:
    arr = _numbers(values, name)
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{name} contains NaN or inf.")
    return arr


def _observer_form(den: np.ndarray, nums: Sequence[np.ndarray]) -> tuple[np.ndarray, ...]:
    """Observer canonical realization of y = sum_j nums_j(q^-1)/den(q^-1) u_j.

    ``den`` is monic; returns (A, B, C, D) with states x_i(t+1) = -den_i y(t) + x_{i+1}(t) + ...
    """
    n = max([den.size - 1] + [num.size - 1 for num in nums])
    a = np.zeros(n + 1)
    a[: den.size] = den
    bs = np.zeros((n + 1, len(nums)))
    for j, num in enumerate(nums):
        bs[: num.size, j] = num
    A = np.zeros((n, n))
    if n:
        A[:, 0] = -a[1:]
        A[: n - 1, 1:] += np.eye(n - 1)
    B = bs[1:] - np.outer(a[1:], bs[0])
    C = np.zeros((1, n))
    if n:
        C[0, 0] = 1.0
    return A, B, C, bs[:1].copy()


class PolynomialModel:
    """MISO polynomial model ``A y = sum_j B_j/F_j u_j(t-nk_j) + C/D e`` with Gaussian parameters.

    Parameters
    ----------
    a, c, d : array_like
        Monic coefficient arrays of A, C and D in powers of ``q^-1``.
    b : sequence of array_like
        One coefficient array per input; ``b[j][i]`` multiplies ``u_j(t - nk_j - i)``.
    f : sequence of array_like, optional
        Monic F_j per input (default 1).
    nk : int or sequence of int
        Input delays (samples); 0 means direct feedthrough.
    Ts : float
        Sample time in seconds.
    noise_variance : float
        Innovation variance s^2.
    covariance : array_like, optional
        Normalized covariance P of the free parameters (``theta ~ N(theta, s^2 P)``).
    input_names : sequence of str, optional
        One name per input (default ``u0, u1, ...``).
    output_names : sequence of one str, optional
        The name of the output (default ``("y0",)``), spelled as for every model of
        :mod:`plantwise.models`.
    provenance : Provenance, optional
        How the model was estimated.

    Notes
    -----
    Parameter order follows MATLAB's ``getpvec``: a_1..a_na, the b's of each input,
    c_1..c_nc, d_1..d_nd, then the f's of each input. See Ljung (1999), Sec. 4.2.
    Models are immutable; :meth:`with_parameters` returns a new one.
    """

    structure: ClassVar[str] = "polynomial"

    def __init__(
        self,
        a: Any = (1.0,),
        b: Sequence[Any] = (),
        c: Any = (1.0,),
        d: Any = (1.0,),
        f: Sequence[Any] | None = None,
        nk: int | Sequence[int] = 1,
        *,
        Ts: float = 1.0,
        noise_variance: float = 1.0,
        covariance: Any = None,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        provenance: Provenance | None = None,
    ) -> None:
        self._a = _monic(a, "A")
        if isinstance(b, np.ndarray) and b.ndim == 1:
            b = [b]
        self._b = tuple(_coefficients(bj, f"B[{j}]") for j, bj in enumerate(b))
        m = len(self._b)
        self._c = _monic(c, "C")
        self._d = _monic(d, "D")
        f = [(1.0,)] * m if f is None else list(f)
        if len(f) != m:
            raise ModelError(f"F needs one polynomial per input ({m}); got {len(f)}.")
        self._f = tuple(_monic(fj, f"F[{j}]") for j, fj in enumerate(f))
        self._nk = check_orders_per_input(nk, m, "nk", 0)
        self._Ts = check_sample_time(Ts)
        try:
            s2 = float(noise_variance)
        except (TypeError, ValueError):
            s2 = float("nan")
        if not np.isfinite(s2) or s2 < 0:
            raise ModelError(f"noise_variance must be a finite number >= 0; got {noise_variance!r}.")
        self._s2 = s2
        self._P = None if covariance is None else check_covariance(covariance, "covariance", self.n_params)
        self._input_names = check_names(input_names, m, "u", "model inputs")
        self._output_names = check_names(output_names, 1, "y", "model outputs")
        self._provenance = provenance
        for arr in (self._a, *self._b, self._c, self._d, *self._f, *( [] if self._P is None else [self._P])):
            arr.setflags(write=False)

    # ------------------------------------------------------------------ structure
    @property
    def a(self) -> np.ndarray:
        """A(q) coefficients, monic."""
        return self._a

    @property
    def b(self) -> tuple[np.ndarray, ...]:
        """B_j(q) coefficients per input (without the delay's leading zeros)."""
        return self._b

    @property
    def c(self) -> np.ndarray:
        """C(q) coefficients, monic."""
        return self._c

    @property
    def d(self) -> np.ndarray:
        """D(q) coefficients, monic."""
        return self._d

    @property
    def f(self) -> tuple[np.ndarray, ...]:
        """F_j(q) coefficients per input, monic."""
        return self._f

    @property
    def na(self) -> int:
        return self._a.size - 1

    @property
    def nb(self) -> tuple[int, ...]:
        return tuple(bj.size for bj in self._b)

    @property
    def nc(self) -> int:
        return self._c.size - 1

    @property
    def nd(self) -> int:
        return self._d.size - 1

    @property
    def nf(self) -> tuple[int, ...]:
        return tuple(fj.size - 1 for fj in self._f)

    @property
    def nk(self) -> tuple[int, ...]:
        return self._nk

    @property
    def Ts(self) -> float:
        """Sample time in seconds."""
        return self._Ts

    @property
    def n_inputs(self) -> int:
        """Number of inputs m."""
        return len(self._b)

    @property
    def n_outputs(self) -> int:
        """Number of outputs: 1 (a MISO model)."""
        return 1

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the inputs."""
        return self._input_names

    @property
    def output_names(self) -> tuple[str, ...]:
        """Name of the output, as a tuple of one."""
        return self._output_names

    @property
    def provenance(self) -> Provenance | None:
        """How the model was estimated, or None."""
        return self._provenance

    @property
    def n_params(self) -> int:
        return self.na + sum(self.nb) + self.nc + self.nd + sum(self.nf)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the free parameters, e.g. ``a1``, ``b[FF]1`` (coefficient of FF(t-1))."""
        names = [f"a{i}" for i in range(1, self.na + 1)]
        for name, nk, nb in zip(self._input_names, self._nk, self.nb):
            names += [f"b[{name}]{nk + i}" for i in range(nb)]
        names += [f"c{i}" for i in range(1, self.nc + 1)]
        names += [f"d{i}" for i in range(1, self.nd + 1)]
        for name, nf in zip(self._input_names, self.nf):
            names += [f"f[{name}]{i}" for i in range(1, nf + 1)]
        return tuple(names)

    # ------------------------------------------------------------- parameters
    @property
    def parameters(self) -> np.ndarray:
        """The parameter mean theta_hat in ``getpvec`` order."""
        return np.concatenate(
            [self._a[1:], *self._b, self._c[1:], self._d[1:], *(fj[1:] for fj in self._f)]
        )

    @property
    def noise_variance(self) -> float:
        """Innovation variance s^2."""
        return self._s2

    @property
    def normalized_covariance(self) -> np.ndarray:
        """P in ``theta ~ N(theta_hat, s^2 P)``."""
        if self._P is None:
            raise ModelError(
                f"this {self.structure} model carries no parameter covariance; "
                "estimate it from data (e.g. plantwise.identify.arx) or pass covariance=."
            )
        return self._P

    @property
    def has_covariance(self) -> bool:
        return self._P is not None

    @property
    def covariance(self) -> np.ndarray:
        """Parameter covariance s^2 P."""
        return self._s2 * self.normalized_covariance

    @property
    def std(self) -> np.ndarray:
        """Standard deviations of the parameters, sqrt(diag(s^2 P))."""
        return np.sqrt(np.diag(self.covariance))

    def _split(self, theta: np.ndarray) -> dict[str, Any]:
        theta = np.asarray(theta, dtype=float).ravel()
        if theta.size != self.n_params:
            raise ModelError(f"theta must have {self.n_params} entries ({self.structure} structure); got {theta.size}.")
        cuts = np.cumsum([0, self.na, *self.nb, self.nc, self.nd, *self.nf]).tolist()
        parts = [theta[lo:hi] for lo, hi in zip(cuts[:-1], cuts[1:])]
        one = np.ones(1)
        n_in = len(self.nb)
        a, b, c, d, f = parts[0], parts[1:1 + n_in], parts[1 + n_in], parts[2 + n_in], parts[3 + n_in:]
        return {"a": np.concatenate([one, a]), "b": b, "c": np.concatenate([one, c]),
                "d": np.concatenate([one, d]), "f": [np.concatenate([one, fj]) for fj in f]}

    def _init_kwargs(self) -> dict[str, Any]:
        """Keyword arguments that rebuild this model through its class constructor."""
        polys = self._split(self.parameters)
        return {
            "a": polys["a"], "b": polys["b"], "c": polys["c"], "d": polys["d"],
            "f": polys["f"], "nk": self._nk,
        }

    def _rebuild(self, **changes: Any) -> PolynomialModel:
        kwargs = {
            **self._init_kwargs(),
            "Ts": self._Ts,
            "noise_variance": self._s2,
            "covariance": self._P,
            "input_names": self._input_names,
            "output_names": self._output_names,
            "provenance": self._provenance,
        }
        kwargs.update(changes)
        return type(self)(**kwargs)

    def with_parameters(
        self,
        theta: Any,
        covariance: Any = None,
        noise_variance: float | None = None,
        provenance: Provenance | None = None,
    ) -> PolynomialModel:
        """Return a model of the same structure with parameters ``theta``.

        ``covariance`` (normalized P) and ``provenance`` are dropped unless given,
        since they described the old estimate.
        """
        theta = np.array(theta, dtype=float)  # a copy: the caller may go on changing theta
        if not np.all(np.isfinite(theta)):
            raise ModelError("theta contains NaN or inf.")
        s2 = self._s2 if noise_variance is None else float(noise_variance)
        if not np.isfinite(s2) or s2 < 0:
            raise ModelError(f"noise_variance must be a finite number >= 0; got {noise_variance!r}.")
        P = None if covariance is None else check_covariance(covariance, "covariance", self.n_params)
        return self._with_checked_parameters(theta, P, s2, provenance)

    def _with_checked_parameters(
        self, theta: np.ndarray, P: np.ndarray | None, s2: float, provenance: Provenance | None = None
    ) -> PolynomialModel:
        """:meth:`with_parameters` for arguments already checked (finite theta, PSD ``P``, ``s2 >= 0``).

        The structure, names and Ts are this validated model's, so they are copied instead of
        re-checked: recursive estimators and LQID make a model per sample.
        """
        polys = self._split(theta)
        new = object.__new__(type(self))
        new.__dict__.update({k: v for k, v in self.__dict__.items() if k != "_nonminimal"})
        new._a, new._b, new._c, new._d, new._f = (
            polys["a"], tuple(polys["b"]), polys["c"], polys["d"], tuple(polys["f"]))
        new._s2 = float(s2)
        new._P = P
        new._provenance = provenance
        for arr in (new._a, *new._b, new._c, new._d, *new._f, *([] if P is None else [P])):
            arr.setflags(write=False)
        return new

    def with_provenance(self, provenance: Provenance | None) -> PolynomialModel:
        """Return a copy that records ``provenance`` (how the model was estimated)."""
        return self._rebuild(provenance=provenance)

    def with_names(
        self, input_names: Sequence[str] | None = None, output_names: Sequence[str] | None = None
    ) -> PolynomialModel:
        """Return the model with new signal names; arguments left out keep their value."""
        return self._rebuild(
            input_names=self._input_names if input_names is None else input_names,
            output_names=self._output_names if output_names is None else output_names,
        )

    def sample(self, n: int, rng: np.random.Generator | int) -> np.ndarray:
        """Draw ``n`` parameter vectors from N(theta_hat, s^2 P); shape (n, n_params)."""
        n = check_order(n, "n", 1)
        gen = check_rng(rng)
        return gen.multivariate_normal(self.parameters, self.covariance, size=n, method="eigh")

    def sample_models(self, n: int, rng: np.random.Generator | int) -> list[PolynomialModel]:
        """Draw ``n`` models (without covariance) from the parameter distribution."""
        return [self.with_parameters(theta) for theta in self.sample(n, rng)]

    # ---------------------------------------------------------- polynomials
    def _b_delayed(self, j: int) -> np.ndarray:
        return np.r_[np.zeros(self._nk[j]), self._b[j]]

    def transfer_function(self, j: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator of G_j = q^-nk B_j / (A F_j), in powers of q^-1."""
        if not 0 <= j < self.n_inputs:
            raise ModelError(f"input index {j} out of range for a model with {self.n_inputs} inputs.")
        return self._b_delayed(j), np.convolve(self._a, self._f[j])

    def noise_transfer_function(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator of H = C / (A D), in powers of q^-1."""
        return self._c.copy(), np.convolve(self._a, self._d)

    # ------------------------------------------------------------ data access
    def _experiments(self, data: Any, need_output: bool) -> tuple[list[tuple[np.ndarray | None, np.ndarray]], bool]:
        """Return [(y, u), ...] per experiment and whether ``data`` held several."""
        from plantwise.data import IOData

        if isinstance(data, IOData):
            experiments = []
            for exp in data.experiments:
                experiments.append(self._pick_channels(exp, need_output))
            return experiments, data.n_experiments > 1
        if need_output:
            if not (isinstance(data, tuple) and len(data) == 2):
                raise DataError("data must be an IOData or a tuple (y, u) of arrays.")
            y = as_signal(data[0], "y")
            if y.shape[1] != 1:
                raise DataError(f"y must have one channel for a MISO model; got {y.shape[1]}.")
            u = self._check_u(data[1], y.shape[0])
            return [(y[:, 0], u)], False
        return [(None, self._check_u(data, None))], False

    def _check_u(self, u: Any, n_samples: int | None) -> np.ndarray:
        if u is None and self.n_inputs == 0 and n_samples is not None:
            return np.zeros((n_samples, 0))
        u = as_signal(u, "u", n_samples)
        if u.shape[1] != self.n_inputs:
            raise DataError(f"u has {u.shape[1]} channels; the model has {self.n_inputs} inputs {list(self._input_names)}.")
        return u

    def _pick_channels(self, exp: Any, need_output: bool) -> tuple[np.ndarray | None, np.ndarray]:
        if set(self._input_names) <= set(exp.input_names):
            idx = [exp.input_names.index(n) for n in self._input_names]
        elif exp.n_inputs == self.n_inputs:
            idx = list(range(self.n_inputs))
        else:
            raise DataError(
                f"data inputs {list(exp.input_names)} do not match the model inputs {list(self._input_names)}."
            )
        u = exp.u[:, idx]
        if not need_output:
            return None, u
        name = self._output_names[0]
        if name in exp.output_names:
            y = exp.y[:, exp.output_names.index(name)]
        elif exp.n_outputs == 1:
            y = exp.y[:, 0]
        else:
            raise DataError(
                f"data have outputs {list(exp.output_names)} but none is named {name!r}; "
                "select one with data.channels(outputs=[...])."
            )
        return y, u

    # -------------------------------------------------------------- behaviour
    def simulate(self, u: Any, e: Any = None) -> np.ndarray:
        """Simulate ``y = sum_j G_j u_j + H e`` from zero initial conditions.

        Parameters
        ----------
        u : array_like, shape (N, m) or (N,), or IOData
            Inputs.
        e : array_like, shape (N,), optional
            Innovations; omitted means the noise-free response.

        Returns
        -------
        ndarray, shape (N,)
        """
        experiments, multi = self._experiments(u, need_output=False)
        if multi:
            raise DataError("simulate one experiment at a time: iterate over data.experiments.")
        u_arr = experiments[0][1]
        y = np.zeros(u_arr.shape[0])
        if y.size == 0:
            return y
        for j in range(self.n_inputs):
            num, den = self.transfer_function(j)
            y += signal.lfilter(num, den, u_arr[:, j])
        if e is not None:
            e_arr = as_signal(e, "e", u_arr.shape[0])[:, 0]
            y += signal.lfilter(*self.noise_transfer_function(), e_arr)
        return y

    def predictor(self, horizon: int) -> tuple[list[tuple[np.ndarray, np.ndarray]], tuple[np.ndarray, np.ndarray]]:
        """Filters of the ``horizon``-step-ahead predictor (Ljung 1999, Sec. 3.2).

        ``y_hat(t|t-k) = sum_j Wu_j u_j + Wy y`` with ``Wu_j = Hbar_k D B_j/(C F_j)`` and
        ``Wy = (C - Hbar_k A D)/C``, where Hbar_k holds the first k impulse-response
        coefficients of H = C/(AD). Returns ([(num, den) per input], (num, den) for y).
        """
        k = check_order(horizon, "horizon", 1)
        h_num, h_den = self.noise_transfer_function()
        impulse = np.zeros(k)
        impulse[0] = 1.0
        h_bar = signal.lfilter(h_num, h_den, impulse)
        wu = [
            (np.convolve(h_bar, np.convolve(self._d, self._b_delayed(j))), np.convolve(self._c, self._f[j]))
            for j in range(self.n_inputs)
        ]
        ad = np.convolve(h_bar, h_den)
        wy_num = np.zeros(max(ad.size, self._c.size))
        wy_num[: self._c.size] += self._c
        wy_num[: ad.size] -= ad
        wy_num[:k] = 0.0  # zero in exact arithmetic: the predictor uses y up to t-k only
        return wu, (wy_num, self._c.copy())

    def predict(self, data: Any, horizon: int | None = 1) -> np.ndarray | tuple[np.ndarray, ...]:
        """``horizon``-step-ahead prediction of the output, zero initial conditions.

        Parameters
        ----------
        data : IOData or tuple (y, u)
            Measured output and inputs.
        horizon : int or None
            Prediction horizon k >= 1; ``None`` means pure simulation (k = inf).

        Returns
        -------
        ndarray, shape (N,), or a tuple of them for multi-experiment data.
        """
        experiments, multi = self._experiments(data, need_output=True)
        out = []
        for y, u in experiments:
            if horizon is None:
                out.append(self.simulate(u))
                continue
            wu, (wy_num, wy_den) = self.predictor(horizon)
            y_hat = signal.lfilter(wy_num, wy_den, y)
            for j, (num, den) in enumerate(wu):
                y_hat += signal.lfilter(num, den, u[:, j])
            out.append(y_hat)
        return tuple(out) if multi else out[0]

    def compare(self, data: Any, horizon: int | None = None) -> float:
        """NRMSE fit in % of the ``horizon``-step prediction (None: simulation), as MATLAB's ``compare``.

        Multi-experiment data are scored on all experiments together.
        """
        experiments, _ = self._experiments(data, need_output=True)
        preds = self.predict(data, horizon)
        preds = preds if isinstance(preds, tuple) else (preds,)
        y = np.concatenate([exp[0] for exp in experiments])
        return nrmse_fit(y, np.concatenate(preds))

    @property
    def fpe(self) -> float:
        """Akaike's final prediction error of the estimate."""
        return self._estimated().fpe

    @property
    def aic(self) -> float:
        """Raw Akaike information criterion of the estimate."""
        return self._estimated().aic

    def _estimated(self) -> Provenance:
        if self._provenance is None:
            raise ModelError("this model was not estimated from data, so it has no FPE/AIC.")
        return self._provenance

    def _input_response(self, j: int, evaluate: Any) -> tuple[np.ndarray, np.ndarray]:
        """G_j evaluated by ``evaluate(num, (A, F_j))`` and its Jacobian in theta (getpvec order)."""
        r = evaluate(self._b_delayed(j), (self._a, self._f[j]))
        jac = np.zeros((r.value.size, self.n_params), dtype=r.value.dtype)
        b_start = self.na + sum(self.nb[:j])
        f_start = self.na + sum(self.nb) + self.nc + self.nd + sum(self.nf[:j])
        jac[:, : self.na] = r.denominators[0][:, 1:]
        jac[:, b_start : b_start + self.nb[j]] = r.numerator[:, self._nk[j]:]
        jac[:, f_start : f_start + self.nf[j]] = r.denominators[1][:, 1:]
        return r.value, jac

    def freqresp(self, omega: Any) -> FrequencyResponse:
        """Frequency response of G_j at ``omega`` (rad/s) with its covariance.

        Parameters
        ----------
        omega : array_like, shape (n_w,)
            Frequencies in rad/s.

        Returns
        -------
        FrequencyResponse
            ``response`` (n_w, 1, m) = G_j(e^{i omega Ts}); ``covariance`` (n_w, 1, m, 2, 2) of
            (Re G, Im G) by first-order (Gauss) propagation of s^2 P with the exact Jacobian
            of G in theta (:func:`plantwise.linalg.polynomial.rational_response`; Ljung 1999,
            Sec. 9.4), or None without a parameter covariance.
        """
        w = as_frequencies(omega)
        x = np.exp(-1j * w * self._Ts)  # q^-1 on the unit circle
        resp = np.empty((w.size, 1, self.n_inputs), dtype=complex)
        jac = np.zeros((w.size, self.n_inputs, self.n_params), dtype=complex)
        for j in range(self.n_inputs):
            resp[:, 0, j], jac[:, j] = self._input_response(j, lambda num, dens: rational_response(x, num, dens))
        cov = None
        if self._P is not None:
            real_imag = np.stack([jac.real, jac.imag], axis=2)  # (n_w, m, 2, d)
            cov = np.einsum("wmid,de,wmje->wmij", real_imag, self.covariance, real_imag)[:, None]
        return FrequencyResponse(w, resp, cov)

    def step(self, n_samples: int | None = None) -> TimeResponse:
        """Unit step response from each input, with its first-order standard deviation.

        Parameters
        ----------
        n_samples : int, optional
            Number of samples N; default until the slowest pole has decayed to 1e-4
            (as :meth:`plantwise.models.StateSpace.step`).

        Returns
        -------
        TimeResponse
            ``t`` = k Ts, ``y`` (N, 1, m) with y[:, 0, j] the response to u_j = 1 from t = 0;
            ``std`` (N, 1, m) by first-order propagation of s^2 P (exact Jacobian,
            :func:`plantwise.linalg.polynomial.filtered_response`), None without a covariance.
        """
        return self._test_signal_response(n_samples, pulse=False)

    def impulse(self, n_samples: int | None = None) -> TimeResponse:
        """Unit-pulse response (the impulse-response coefficients of G_j), with its standard deviation.

        Parameters
        ----------
        n_samples : int, optional
            As in :meth:`step`.

        Returns
        -------
        TimeResponse
            ``y[k, 0, j]`` the k-th coefficient of G_j(q^-1), the Markov parameters of
            :meth:`to_statespace`; ``std`` as in :meth:`step`.
        """
        return self._test_signal_response(n_samples, pulse=True)

    def _test_signal_response(self, n_samples: int | None, pulse: bool) -> TimeResponse:
        n_samples = check_n_samples(n_samples)
        poles = self.poles()
        N = n_samples if n_samples is not None else decay_samples(poles, poles.size)
        check_array_size((N, 2 * self.n_params + 4, max(self.n_inputs, 1)),
                         f"the {'impulse' if pulse else 'step'} response of {N} samples")
        u = np.zeros(N) if pulse else np.ones(N)
        u[0] = 1.0
        y = np.empty((N, 1, self.n_inputs))
        var = np.empty((N, 1, self.n_inputs))
        for j in range(self.n_inputs):
            y[:, 0, j], jac = self._input_response(j, lambda num, dens: filtered_response(u, num, dens))
            if self._P is not None:
                var[:, 0, j] = np.einsum("ti,ij,tj->t", jac, self.covariance, jac)
        std = None if self._P is None else np.sqrt(np.maximum(var, 0.0))
        return TimeResponse(np.arange(N) * self._Ts, y, std)

    def dcgain(self) -> np.ndarray:
        """Steady-state gain G_j(1) = B_j(1) / (A(1) F_j(1)).

        Returns
        -------
        ndarray, shape (1, m)

        Raises
        ------
        StabilityError
            A(1) F_j(1) = 0: the model integrates, its gain is infinite.
        """
        gain = np.empty((1, self.n_inputs))
        for j in range(self.n_inputs):
            num, den = self.transfer_function(j)
            d1 = float(npoly.polyval(1.0, den))
            if d1 == 0:
                raise StabilityError(
                    f"A(1) F(1) = 0 for input {self._input_names[j]!r}: the model has a pole at z = 1 (an "
                    "integrator), so its steady-state gain is infinite; use freqresp at a small nonzero frequency."
                )
            gain[0, j] = float(npoly.polyval(1.0, num)) / d1
        return gain

    def poles(self) -> np.ndarray:
        """Poles in z: the roots of A F_j for each distinct F_j, with the poles at the origin.

        Returns
        -------
        ndarray of complex
            The eigenvalues of :meth:`to_statespace` (deterministic part): inputs sharing
            F_j share poles, and a numerator longer than A F_j (delays, FIR) adds poles at z = 0.
        """
        out = [np.zeros(0, dtype=complex)]
        for f_key, members in self._f_groups().items():
            den = np.convolve(self._a, np.asarray(f_key))
            n = max([den.size - 1] + [self._b_delayed(j).size - 1 for j in members])
            out.append(np.roots(np.r_[den, np.zeros(n + 1 - den.size)]).astype(complex))
        return np.concatenate(out)

    def _f_groups(self) -> dict[tuple[float, ...], list[int]]:
        groups: dict[tuple[float, ...], list[int]] = {}
        for j in range(self.n_inputs):
            groups.setdefault(tuple(self._f[j]), []).append(j)
        return groups

    def to_statespace(self, noise: bool = False) -> StateSpace:
        """Realize the model in state space (observer canonical form per common denominator).

        Inputs sharing F_j share states. With ``noise=True`` an extra input ``e``
        (the innovation, variance s^2) is appended; for ARX and ARMAX models it
        shares the states of the deterministic part, giving the innovations form
        ``x+ = A x + B u + K e``, ``y = C x + D u + e``.
        """
        blocks: list[tuple[np.ndarray, list[int | None], list[np.ndarray]]] = []
        for f_key, members in self._f_groups().items():
            den = np.convolve(self._a, np.asarray(f_key))
            blocks.append((den, list(members), [self._b_delayed(j) for j in members]))
        m_total = self.n_inputs + int(noise)
        if noise:
            noise_home = None if self.nd else next((blk for blk in blocks if np.array_equal(blk[0], self._a)), None)
            if noise_home is None:
                blocks.append((np.convolve(self._a, self._d), [None], [self._c]))
            else:
                noise_home[1].append(None)
                noise_home[2].append(self._c)
        mats = [(_observer_form(den, nums), cols) for den, cols, nums in blocks]
        n = sum(blk[0].shape[0] for blk, _ in mats)
        A = np.zeros((n, n))
        B = np.zeros((n, m_total))
        C = np.zeros((1, n))
        D = np.zeros((1, m_total))
        pos = 0
        for (Ab, Bb, Cb, Db), cols in mats:
            k = Ab.shape[0]
            idx = [self.n_inputs if col is None else col for col in cols]
            A[pos : pos + k, pos : pos + k] = Ab
            B[pos : pos + k, idx] = Bb
            C[:, pos : pos + k] = Cb
            D[:, idx] += Db
            pos += k
        names = list(self._input_names) + (["e"] if noise else [])
        return StateSpace(A, B, C, D, Ts=self._Ts, input_names=names, output_names=self._output_names)

    def to_control(self) -> Any:
        """Convert to python-control.

        Returns
        -------
        control.TransferFunction
            1 x m, discrete (dt = Ts), with the signal names.
        """
        control = import_optional("control", "control")
        nums, dens = [], []
        for j in range(self.n_inputs):
            num, den = self.transfer_function(j)
            size = max(num.size, den.size)
            nums.append(np.pad(num, (0, size - num.size)))
            dens.append(np.pad(den, (0, size - den.size)))
        return control.tf([nums], [dens], self._Ts, inputs=list(self._input_names), outputs=list(self._output_names))

    def to_scipy(self) -> signal.StateSpace:
        """Convert to SciPy (which has no multi-input transfer functions).

        Returns
        -------
        scipy.signal.StateSpace
            The realization :meth:`to_statespace` as a ``dlti`` with ``dt = Ts`` (no names).
        """
        return self.to_statespace().to_scipy()

    # ---------------------------------------------------------------- storage
    def to_dict(self) -> dict[str, Any]:
        """JSON-safe description (no pickle) that :meth:`from_dict` restores exactly."""
        return {
            "structure": self.structure,
            "a": self._a.tolist(),
            "b": [bj.tolist() for bj in self._b],
            "c": self._c.tolist(),
            "d": self._d.tolist(),
            "f": [fj.tolist() for fj in self._f],
            "nk": list(self._nk),
            "Ts": self._Ts,
            "noise_variance": self._s2,
            "covariance": None if self._P is None else self._P.tolist(),
            "input_names": list(self._input_names),
            "output_names": list(self._output_names),
            "provenance": None if self._provenance is None else self._provenance.to_dict(),
        }

    @staticmethod
    def from_dict(values: dict[str, Any]) -> PolynomialModel:
        """Rebuild a model written by :meth:`to_dict`."""
        kinds = {cls.structure: cls for cls in (PolynomialModel, ARX, FIR, OE, ARMAX)}
        try:
            cls = kinds[values["structure"]]
            general = PolynomialModel(
                a=values["a"], b=values["b"], c=values["c"], d=values["d"], f=values["f"], nk=values["nk"],
                Ts=values["Ts"], noise_variance=values["noise_variance"], covariance=values["covariance"],
                input_names=values["input_names"], output_names=values["output_names"],
                provenance=None if values["provenance"] is None else Provenance.from_dict(values["provenance"]),
            )
        except KeyError as exc:
            raise ModelError(f"model description lacks the field {exc.args[0]!r}.") from None
        if cls is PolynomialModel:
            return general
        return cls(
            **{k: v for k, v in general._init_kwargs().items() if k in cls._fields},
            Ts=general.Ts, noise_variance=general.noise_variance, covariance=general._P,
            input_names=general.input_names, output_names=general.output_names, provenance=general.provenance,
        )

    _fields: ClassVar[tuple[str, ...]] = ("a", "b", "c", "d", "f", "nk")

    def __repr__(self) -> str:
        orders = f"na={self.na}, nb={list(self.nb)}, nc={self.nc}, nd={self.nd}, nf={list(self.nf)}, nk={list(self.nk)}"
        cov = "with covariance" if self._P is not None else "no covariance"
        return f"{type(self).__name__}({orders}, Ts={self._Ts}, {cov})"


class ARX(PolynomialModel):
    """ARX model ``A(q) y(t) = sum_j B_j(q) u_j(t - nk_j) + e(t)``.

    Parameters
    ----------
    a : array_like
        Monic A(q) coefficients in powers of ``q^-1``.
    b : sequence of array_like
        B_j(q) coefficients per input.
    nk : int or sequence of int
        Input delays in samples.
    **kwargs
        ``Ts``, ``noise_variance``, ``covariance``, ``input_names``, ``output_names``,
        ``provenance`` as for :class:`PolynomialModel`.

    Examples
    --------
    >>> from plantwise.models import ARX
    >>> m = ARX(a=[1, -0.5], b=[[0.0, 1.0]], nk=0)
    >>> m.parameter_names
    ('a1', 'b[u0]0', 'b[u0]1')
    """

    structure = "arx"
    _fields = ("a", "b", "nk")

    def __init__(self, a: Any = (1.0,), b: Sequence[Any] = (), nk: int | Sequence[int] = 1, **kwargs: Any) -> None:
        _reject_extra(kwargs, "ARX", ("c", "d", "f"))
        super().__init__(a=a, b=b, nk=nk, **kwargs)

    def _init_kwargs(self) -> dict[str, Any]:
        return {"a": self._a, "b": self._b, "nk": self._nk}

    def to_nonminimal_statespace(self) -> StateSpace:
        """Realize the deterministic part in non-minimal state-space (NMSS) form: a measured state.

        The state holds the past outputs and inputs the next output depends on,
        ``x(t) = [y(t) .. y(t-n_y+1), u_1(t-1) .. u_1(t-nk_1-nb_1+2), u_2(t-1) .. ]`` with
        ``n_y = max(na, 1)``; ``x(t+1) = A x(t) + B u(t)`` reproduces
        ``y(t+1) = -sum_i a_i y(t+1-i) + sum_j sum_i b_ji u_j(t+1-nk_j-i)`` and ``y(t) = x_1(t)``,
        so state feedback needs no observer (Young, Behzadi, Wang & Chotai 1987; seed Sec. 2.8,
        LQID). The equation noise ``e(t+1)`` enters the first state through the measured output.

        Returns
        -------
        StateSpace
            ``(A, B, C = e_1', D = 0)`` with ``n_y + sum_j max(nk_j + nb_j - 2, 0)`` states named
            after the lagged signals, e.g. ``y0(t-1)``, ``u0(t-1)``.

        Raises
        ------
        ModelError
            An input has no delay (``nk_j = 0``): ``y(t+1)`` would depend on ``u(t+1)``.

        Examples
        --------
        >>> ARX(a=[1, -0.5], b=[[1.0, 0.3]], nk=1).to_nonminimal_statespace().A
        array([[0.5, 0.3],
               [0. , 0. ]])
        """
        # the model is immutable, and LQID realizes the current estimate several times per sample
        cached = self.__dict__.get("_nonminimal")
        if cached is None:
            cached = self._nonminimal = self._realize_nonminimal()
        return cached

    def _realize_nonminimal(self) -> StateSpace:
        if any(k < 1 for k in self._nk):
            raise ModelError(
                f"the NMSS realization needs a delay nk >= 1 on every input; got nk = {list(self._nk)}."
            )
        ny = max(self.na, 1)
        lags = [max(k + nb - 2, 0) if nb else 0 for k, nb in zip(self._nk, self.nb)]
        n = ny + sum(lags)
        A = np.zeros((n, n))
        B = np.zeros((n, self.n_inputs))
        A[0, : self.na] = -self._a[1:]
        for i in range(1, ny):
            A[i, i - 1] = 1.0
        offset = ny
        for j, (k, bj, lag) in enumerate(zip(self._nk, self._b, lags)):
            for i, coefficient in enumerate(bj):
                delay = k + i - 1  # b_ji multiplies u_j(t - delay) in y(t + 1)
                if delay == 0:
                    B[0, j] = coefficient
                else:
                    A[0, offset + delay - 1] = coefficient
            if lag:
                B[offset, j] = 1.0
                for i in range(1, lag):
                    A[offset + i, offset + i - 1] = 1.0
            offset += lag
        C = np.zeros((1, n))
        C[0, 0] = 1.0
        return StateSpace._trusted(A, B, C, np.zeros((1, self.n_inputs)), self._Ts, self._input_names,
                                   self._output_names, self._nonminimal_state_names(ny, lags))

    def _nonminimal_state_names(self, ny: int, lags: list[int]) -> tuple[str, ...]:
        # names depend on the structure only, which with_parameters copies: build them once
        names = self.__dict__.get("_nonminimal_names")
        if names is None:
            y_name = self._output_names[0]
            listed = [f"{y_name}(t)"] + [f"{y_name}(t-{i})" for i in range(1, ny)]
            for u_name, lag in zip(self._input_names, lags):
                listed += [f"{u_name}(t-{i})" for i in range(1, lag + 1)]
            names = self._nonminimal_names = tuple(listed)
        return names


class FIR(ARX):
    """Finite impulse response model ``y(t) = sum_j B_j(q) u_j(t - nk_j) + e(t)``.

    Parameters
    ----------
    b : sequence of array_like
        B_j(q) coefficients (the impulse-response coefficients) per input.
    nk : int or sequence of int
        Input delays in samples.
    **kwargs
        As for :class:`ARX` (``a`` may only be 1).
    """

    structure = "fir"
    _fields = ("b", "nk")

    def __init__(self, b: Sequence[Any] = (), nk: int | Sequence[int] = 1, **kwargs: Any) -> None:
        if "a" in kwargs and not np.array_equal(np.atleast_1d(kwargs.pop("a")), [1.0]):
            raise ModelError("an FIR model has A = 1; use ARX for a denominator.")
        super().__init__(a=(1.0,), b=b, nk=nk, **kwargs)

    def _init_kwargs(self) -> dict[str, Any]:
        return {"b": self._b, "nk": self._nk}


class OE(PolynomialModel):
    """Output-error model ``y(t) = sum_j B_j(q)/F_j(q) u_j(t - nk_j) + e(t)``.

    Parameters
    ----------
    b : sequence of array_like
        B_j(q) coefficients per input.
    f : sequence of array_like, optional
        Monic F_j(q) per input (default 1).
    nk : int or sequence of int
        Input delays in samples.
    **kwargs
        As for :class:`ARX`.
    """

    structure = "oe"
    _fields = ("b", "f", "nk")

    def __init__(self, b: Sequence[Any] = (), f: Sequence[Any] | None = None, nk: int | Sequence[int] = 1, **kwargs: Any) -> None:
        _reject_extra(kwargs, "OE", ("a", "c", "d"))
        super().__init__(b=b, f=f, nk=nk, **kwargs)

    def _init_kwargs(self) -> dict[str, Any]:
        return {"b": self._b, "f": self._f, "nk": self._nk}


class ARMAX(PolynomialModel):
    """ARMAX model ``A(q) y(t) = sum_j B_j(q) u_j(t - nk_j) + C(q) e(t)``.

    Parameters
    ----------
    a, c : array_like
        Monic A(q) and C(q) coefficients in powers of ``q^-1``.
    b : sequence of array_like
        B_j(q) coefficients per input.
    nk : int or sequence of int
        Input delays in samples.
    **kwargs
        As for :class:`ARX`.
    """

    structure = "armax"
    _fields = ("a", "b", "c", "nk")

    def __init__(self, a: Any = (1.0,), b: Sequence[Any] = (), c: Any = (1.0,), nk: int | Sequence[int] = 1, **kwargs: Any) -> None:
        _reject_extra(kwargs, "ARMAX", ("d", "f"))
        super().__init__(a=a, b=b, c=c, nk=nk, **kwargs)

    def _init_kwargs(self) -> dict[str, Any]:
        return {"a": self._a, "b": self._b, "c": self._c, "nk": self._nk}


def _reject_extra(kwargs: dict[str, Any], kind: str, names: tuple[str, ...]) -> None:
    """Allow a polynomial the structure fixes to 1 only if it is given as 1."""
    for name in names:
        if name in kwargs:
            value = kwargs.pop(name)
            trivial = (
                all(np.array_equal(np.atleast_1d(v), [1.0]) for v in value)
                if name == "f" and value is not None
                else value is None or np.array_equal(np.atleast_1d(value), [1.0])
            )
            if not trivial:
                raise ModelError(f"a {kind} model fixes {name.upper()} = 1; use PolynomialModel for a general structure.")
