"""Grey-box identification with a mixed output-error / ARMAX criterion (seed Sec. 2.6; [HPL3], [HPL6]).

A physically parameterized state-space model ``theta -> (A, B, C, D)`` is the deterministic
part of two models that share it (Řehoř and Havlena 2010 [HPL3]):

- the *output-error* model, whose prediction is the open-loop simulation
  ``x+ = A x + B u``, ``y_sim = C x + D u``;
- the *ARMAX-type innovations* model ``x+ = A x + B u + K e``, ``y = C x + D u + e``, with
  its own noise filter ``H(z) = I + C (zI - A)^{-1} K`` (the poles of the plant, as the
  C/A noise filter of ARMAX), whose one-step predictor is
  ``x^+ = (A - K C) x^ + (B - K D) u + K y``, ``y_pred1 = C x^ + D u``.

Both errors are mixed in one nonlinear least-squares criterion,

    V(theta, K, x0) = w sum ||y - y_sim||^2 + (1 - w) sum ||y - y_pred1||^2
                      [+ v sum ||y - y_predk||^2],

optionally with the k-step prediction error (the MPC-relevant case): the predictor state at
``t - k + 1`` (which has seen the outputs up to ``t - k``) simulated k - 1 steps open loop,
``y_predk(t) = y_sim(t) + C A^(k-1) (x^(t-k+1) - x_sim(t-k+1))``. The OE term pulls the
deterministic part towards good long-range (simulation) behaviour, the prediction terms
towards a good fit at short range where the noise model can explain the rest; a mix gives the
deterministic part an MPC needs (seed Sec. 2.6).

The criterion is minimized by :func:`scipy.optimize.least_squares` (trust-region reflective,
bounds) with the Jacobian from sensitivity equations (see :func:`greyest`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy import optimize

from plantwise.data import IOData
from plantwise.errors import (
    ConvergenceError,
    DataError,
    ExcitationError,
    InsufficientDataError,
    ModelError,
    PlantwiseError,
)
from plantwise.identify.estimate import make_estimate
from plantwise.identify.registry import register_estimator
from plantwise.models import StateSpace, nrmse_fit
from plantwise.models.estimate import Estimate, NoiseDescription, ParameterCovariance
from plantwise.validation import check_names, check_order, check_rng, check_sample_time

__all__ = ["GreyBoxModel", "GreyBoxEstimate", "greyest"]

_NOISE_MODELS = ("kalman", "none")
_INITIAL_STATES = ("estimate", "zero", "kalman")
# Central differences of the parameter function: step eps^(1/3) |theta| balances the
# O(h^2) truncation error against the O(eps/h) rounding error (both ~1e-11 relative).
_FD_STEP = np.finfo(float).eps ** (1.0 / 3.0)
# A column-scaled Jacobian whose smallest singular value is below this fraction of the
# largest has a singular information matrix J^T J (condition number above 1e16): the finite
# differences of the matrices alone leave about 1e-10, so exact dependence sits well below.
_RANK_TOL = 1e-8
# Components of a null vector above this size name the parameters that cannot be told apart.
_NULL_COMPONENT = 0.1
_FREQUENCY_POINTS = 60


def _model_error(func: Callable[..., Any], *args: Any) -> Any:
    try:
        return func(*args)
    except DataError as exc:
        raise ModelError(str(exc)) from None


def _describe(values: Mapping[str, float]) -> str:
    return ", ".join(f"{k}={v:.6g}" for k, v in values.items())


class GreyBoxModel:
    """A physically parameterized state-space model for :func:`greyest`.

    Parameters
    ----------
    function : callable
        Called with the physical parameters as keyword arguments, ``function(**values)``;
        returns ``(A, B, C, D)`` (arrays of shapes (n, n), (n, m), (l, n), (l, m)) or a
        :class:`~plantwise.models.StateSpace`. Continuous-time (``continuous=True``) or
        discrete-time with sample time ``Ts``.
    parameters : mapping of str to float
        Names and initial values of the physical parameters (every argument of ``function``).
    bounds : mapping of str to (float, float), optional
        Lower and upper bound of a parameter (``-inf``/``inf`` for none); default unbounded.
    fixed : iterable of str, optional
        Parameters held at their initial value.
    Ts : float, default 1.0
        Sample time in seconds; the data must have it. A continuous model is discretized
        exactly with a zero-order hold (:meth:`StateSpace.discretize`).
    continuous : bool, default False
        Whether ``function`` returns a continuous-time model.
    input_names, output_names, state_names : sequence of str, optional
        Signal names; inputs and outputs default to those of the estimation data.
    noise : {"kalman", "none"}, default "kalman"
        ``"kalman"`` adds the innovation gain K (n x l entries, named ``K[state,output]``)
        as free parameters of the ARMAX-type predictor; ``"none"`` makes the predictor the
        simulation (K = 0).
    x0 : {"estimate", "zero", "kalman"}, default "estimate"
        Initial state of each experiment: free parameters (``x0[state]``, with ``@e`` for
        experiment e of multi-experiment data), zero, or taken from the one-step predictor
        (a Kalman filter started at zero) after ``burn_in`` samples, from which on all errors
        are counted (needs ``noise="kalman"`` and a prediction term in the criterion).
    name : str, optional
        Name of the estimated model.

    Raises
    ------
    ModelError
        The function returns something other than four matrices or a StateSpace, matrices of
        inconsistent shapes, NaN or inf; an initial value is outside its bounds; a bound or a
        fixed name is not a parameter; names do not match the sizes.

    Examples
    --------
    >>> import numpy as np
    >>> def tank(a, b):
    ...     return [[-1.0 / a]], [[b / a]], [[1.0]], [[0.0]]
    >>> gb = GreyBoxModel(tank, {"a": 5.0, "b": 2.0}, bounds={"a": (0.1, 100.0)},
    ...                   continuous=True, Ts=1.0)
    >>> gb.free, gb.n_states
    (('a', 'b'), 1)
    >>> np.round(gb.matrices()[0], 4)
    array([[0.8187]])
    """

    __slots__ = (
        "_function", "_initial", "_bounds", "_fixed", "_Ts", "_continuous", "_input_names",
        "_output_names", "_state_names", "_noise", "_x0", "_name", "_shapes",
    )

    def __init__(
        self,
        function: Callable[..., Any],
        parameters: Mapping[str, float],
        bounds: Mapping[str, tuple[float, float]] | None = None,
        fixed: Iterable[str] = (),
        *,
        Ts: float = 1.0,
        continuous: bool = False,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        state_names: Sequence[str] | None = None,
        noise: str = "kalman",
        x0: str = "estimate",
        name: str | None = None,
    ) -> None:
        if not callable(function):
            raise ModelError(f"function must be callable, theta -> (A, B, C, D); got {type(function).__name__}.")
        if not isinstance(parameters, Mapping) or not parameters:
            raise ModelError("parameters must be a non-empty mapping of parameter names to initial values.")
        initial: dict[str, float] = {}
        for key, value in parameters.items():
            try:
                number = float(value)
            except (TypeError, ValueError):
                raise ModelError(f"initial value of parameter {key!r} must be a number; got {value!r}.") from None
            if not math.isfinite(number):
                raise ModelError(f"initial value of parameter {key!r} must be finite; got {value!r}.")
            initial[str(key)] = number
        limits = {key: (-math.inf, math.inf) for key in initial}
        for key, pair in dict(bounds or {}).items():
            if key not in initial:
                raise ModelError(f"bounds name {key!r}, which is not a parameter; parameters are {list(initial)}.")
            try:
                lo, hi = (float(v) for v in pair)
            except (TypeError, ValueError):
                raise ModelError(f"bounds of {key!r} must be a pair (lower, upper); got {pair!r}.") from None
            if math.isnan(lo) or math.isnan(hi) or not lo < hi:
                raise ModelError(f"bounds of {key!r} must satisfy lower < upper; got ({lo}, {hi}).")
            if not lo <= initial[key] <= hi:
                raise ModelError(
                    f"initial value of {key!r} = {initial[key]:g} is outside its bounds ({lo:g}, {hi:g}); "
                    "give an initial value inside the bounds."
                )
            limits[key] = (lo, hi)
        fixed_names = (fixed,) if isinstance(fixed, str) else tuple(fixed)
        unknown = [f for f in fixed_names if f not in initial]
        if unknown:
            raise ModelError(f"fixed names {unknown}, which are not parameters; parameters are {list(initial)}.")
        if noise not in _NOISE_MODELS:
            raise ModelError(f"noise must be one of {_NOISE_MODELS}; got {noise!r}.")
        if x0 not in _INITIAL_STATES:
            raise ModelError(f"x0 must be one of {_INITIAL_STATES}; got {x0!r}.")
        if x0 == "kalman" and noise != "kalman":
            raise ModelError("x0='kalman' takes the initial state from the Kalman predictor; it needs noise='kalman'.")
        self._function = function
        self._initial = initial
        self._bounds = limits
        self._fixed = tuple(dict.fromkeys(fixed_names))
        self._Ts = _model_error(check_sample_time, Ts)
        self._continuous = bool(continuous)
        self._noise = noise
        self._x0 = x0
        self._name = name
        # Declared names fix m and l before the first call, so that the function's shapes are checked.
        self._shapes: tuple[int | None, int | None, int | None] = (
            None, None if input_names is None else len(input_names), None if output_names is None else len(output_names)
        )
        A, B, C, D = self._evaluate(initial)
        self._shapes = (A.shape[0], B.shape[1] if self._shapes[1] is None else self._shapes[1],
                        C.shape[0] if self._shapes[2] is None else self._shapes[2])
        n, m, l = self._shapes
        if n == 0:
            raise ModelError("a grey-box model needs at least one state; the function returned an empty A.")
        self._input_names = (
            None if input_names is None else _model_error(check_names, input_names, m, "u", "input_names")
        )
        self._output_names = (
            None if output_names is None else _model_error(check_names, output_names, l, "y", "output_names")
        )
        self._state_names = _model_error(check_names, state_names, n, "x", "state_names")

    # ------------------------------------------------------------------ attributes
    parameter_names = property(lambda self: tuple(self._initial), doc="Names of all physical parameters.")
    initial = property(lambda self: dict(self._initial), doc="Initial values of the physical parameters.")
    bounds = property(lambda self: dict(self._bounds), doc="Bounds (lower, upper) of every physical parameter.")
    fixed = property(lambda self: self._fixed, doc="Names of the fixed parameters.")
    free = property(
        lambda self: tuple(k for k in self._initial if k not in self._fixed), doc="Names of the free parameters."
    )
    Ts = property(lambda self: self._Ts, doc="Sample time in seconds.")
    continuous = property(lambda self: self._continuous, doc="True if the function returns a continuous-time model.")
    noise = property(lambda self: self._noise, doc="Noise model: 'kalman' or 'none'.")
    x0 = property(lambda self: self._x0, doc="Initial-state treatment: 'estimate', 'zero' or 'kalman'.")
    input_names = property(lambda self: self._input_names, doc="Input names, or None (take the data's).")
    output_names = property(lambda self: self._output_names, doc="Output names, or None (take the data's).")
    state_names = property(lambda self: self._state_names, doc="State names.")
    name = property(lambda self: self._name, doc="Name given to the estimated model.")
    n_states = property(lambda self: self._shapes[0], doc="Number of states n.")
    n_inputs = property(lambda self: self._shapes[1], doc="Number of inputs m.")
    n_outputs = property(lambda self: self._shapes[2], doc="Number of outputs l.")

    def __repr__(self) -> str:
        return (
            f"GreyBoxModel(parameters={list(self._initial)}, fixed={list(self._fixed)}, "
            f"n_states={self.n_states}, n_inputs={self.n_inputs}, n_outputs={self.n_outputs}, "
            f"Ts={self._Ts}, continuous={self._continuous}, noise={self._noise!r}, x0={self._x0!r})"
        )

    def _values(self, values: Mapping[str, float] | None) -> dict[str, float]:
        out = dict(self._initial)
        if values is not None:
            unknown = [k for k in values if k not in out]
            if unknown:
                raise ModelError(f"unknown parameters {unknown}; parameters are {list(out)}.")
            out.update({k: float(v) for k, v in values.items()})
        return out

    def matrices(self, values: Mapping[str, float] | None = None) -> tuple[np.ndarray, ...]:
        """Discrete-time ``(A, B, C, D)`` at ``values`` (missing parameters at their initial values).

        Parameters
        ----------
        values : mapping of str to float, optional
            Values of (some of) the physical parameters.

        Returns
        -------
        tuple of ndarray
            ``(A, B, C, D)``, ZOH-discretized for a continuous model.
        """
        return self._evaluate(self._values(values))

    def statespace(self, values: Mapping[str, float] | None = None, continuous: bool = False) -> StateSpace:
        """The model at ``values`` as a StateSpace: discrete (``Ts``), or as the function returns it.

        Parameters
        ----------
        values : mapping of str to float, optional
            Values of (some of) the physical parameters (the others at their initial values).
        continuous : bool, default False
            Return the function's continuous-time model (for a continuous grey-box model).

        Returns
        -------
        StateSpace
        """
        values = self._values(values)
        A, B, C, D = self._raw(values) if continuous else self._evaluate(values)
        return StateSpace(
            A, B, C, D, Ts=None if continuous and self._continuous else self._Ts,
            input_names=self._input_names, output_names=self._output_names,
            state_names=self._state_names, name=self._name,
        )

    # ------------------------------------------------------------------ evaluation
    def _raw(self, values: dict[str, float]) -> tuple[np.ndarray, ...]:
        """The function's matrices, checked: four finite 2-D arrays of the model's shapes."""
        out = self._function(**values)
        if isinstance(out, StateSpace):
            if (out.Ts is None) != self._continuous:
                kind = "continuous" if out.Ts is None else "discrete"
                raise ModelError(
                    f"the parameter function returned a {kind}-time StateSpace, but the GreyBoxModel was "
                    f"declared continuous={self._continuous}; set continuous={out.Ts is None}."
                )
            if out.Ts is not None and not math.isclose(out.Ts, self._Ts, rel_tol=1e-9):
                raise ModelError(f"the parameter function returned Ts={out.Ts}, but the model has Ts={self._Ts}.")
            out = tuple(np.array(M.toarray() if sp.issparse(M) else M) for M in (out.A, out.B, out.C, out.D))
        if not isinstance(out, (tuple, list)) or len(out) != 4:
            raise ModelError(
                "the parameter function must return (A, B, C, D) or a StateSpace; "
                f"got {type(out).__name__} at {_describe(values)}."
            )
        mats = []
        for label, M in zip("ABCD", out):
            try:
                arr = np.array(M, dtype=float)
            except (TypeError, ValueError):
                raise ModelError(
                    f"the parameter function returned a non-numeric {label} at {_describe(values)}."
                ) from None
            if arr.ndim == 0:
                arr = arr.reshape(1, 1)
            if arr.ndim != 2:
                raise ModelError(
                    f"the parameter function returned {label} with shape {arr.shape} at {_describe(values)}; "
                    "every matrix must be 2-D."
                )
            if not np.all(np.isfinite(arr)):
                raise ModelError(
                    f"the parameter function returned {label} with NaN or inf at {_describe(values)}; "
                    "check the function, or bound the parameters to where it is defined."
                )
            mats.append(arr)
        A, B, C, D = mats
        n, m, l = (given if given is not None else inferred
                   for given, inferred in zip(self._shapes, (A.shape[0], B.shape[1], C.shape[0])))
        expected = {"A": (n, n), "B": (n, m), "C": (l, n), "D": (l, m)}
        for label, arr in zip("ABCD", mats):
            if arr.shape != expected[label]:
                raise ModelError(
                    f"the parameter function returned {label} with shape {arr.shape} at {_describe(values)}; "
                    f"expected {expected[label]} for n={n} states, m={m} inputs, l={l} outputs."
                )
        return A, B, C, D

    def _evaluate(self, values: dict[str, float]) -> tuple[np.ndarray, ...]:
        A, B, C, D = self._raw(values)
        if not self._continuous:
            return A, B, C, D
        sysd = StateSpace(A, B, C, D, Ts=None).discretize(self._Ts)
        return tuple(np.array(M) for M in (sysd.A, sysd.B, sysd.C, sysd.D))

    def _derivatives(self, values: dict[str, float], names: Sequence[str]) -> tuple[np.ndarray, ...]:
        """d(A, B, C, D)/d theta_i of the discrete matrices, stacked (P, ., .), by differences.

        Central differences with step eps^(1/3) max(|theta|, |theta_init|); next to a bound,
        the second-order one-sided formula into the feasible side.
        """
        n, m, l = self._shapes
        out = [np.zeros((len(names),) + shape) for shape in ((n, n), (n, m), (l, n), (l, m))]
        base = None
        for i, key in enumerate(names):
            t = values[key]
            lo, hi = self._bounds[key]
            h = _FD_STEP * (max(abs(t), abs(self._initial[key])) or 1.0)

            def at(step: float) -> tuple[np.ndarray, ...]:
                return self._evaluate({**values, key: t + step})

            if t - h >= lo and t + h <= hi:
                plus, minus = at(h), at(-h)
                parts = [(p - q) / (2 * h) for p, q in zip(plus, minus)]
            else:
                base = self._evaluate(values) if base is None else base
                s = h if t + 2 * h <= hi else -h
                one, two = at(s), at(2 * s)
                parts = [(-3 * b + 4 * p - q) / (2 * s) for b, p, q in zip(base, one, two)]
            for stack, part in zip(out, parts):
                stack[i] = part
        return tuple(out)


# ---------------------------------------------------------------------- responses
def _simulate(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, w: np.ndarray, x0: np.ndarray,
              derivs: tuple[np.ndarray, ...] | None) -> tuple[np.ndarray, ...]:
    """Simulate ``x+ = A x + B w``, ``y = C x + D w`` and, with ``derivs``, the sensitivities.

    ``derivs = (dA, dB, dC, dD, dx0)`` stacked over P parameters. The sensitivity
    ``S_i = dx/dtheta_i`` obeys ``S_i+ = A S_i + (dA_i x + dB_i w)``, ``S_i(0) = dx0_i``, and
    ``dy_i = C S_i + dC_i x + dD_i w``: P copies of the LTI system (A, I, C) driven by the
    nominal states, simulated at once as the block-diagonal CSR system ``I_P (x) A`` by the
    compiled simulator (cost O(N P nnz(A))). Parameters without any effect are skipped.
    Returns ``y (N, l)``, ``x (N, n)`` and, with ``derivs``, ``dy (N, P, l)``, ``dx (N, P, n)``.
    """
    y, X = StateSpace(A, B, C, D, Ts=1.0).simulate(w, x0, return_states=True)
    if derivs is None:
        return y, X, None, None
    dA, dB, dC, dD, dx0 = derivs
    N, P, n, l = w.shape[0], dA.shape[0], A.shape[0], C.shape[0]
    active = [i for i in range(P) if any(np.any(M[i]) for M in derivs)]
    if not active:
        return y, X, np.zeros((N, P, l)), np.zeros((N, P, n))
    q = len(active)

    def stacked(M: np.ndarray) -> np.ndarray:
        # (q, rows, cols) -> (cols, q * rows): Z @ stacked(M) = [Z M_1^T, ..., Z M_q^T] in one product.
        return M[active].transpose(2, 0, 1).reshape(M.shape[2], -1)

    eye = sp.identity(q, format="csr")
    block = StateSpace(
        sp.kron(eye, A, format="csr"), sp.identity(q * n, format="csr"), sp.kron(eye, C, format="csr"),
        np.zeros((q * l, q * n)), Ts=1.0,
    )
    ys, S = block.simulate(X @ stacked(dA) + w @ stacked(dB), dx0[active].ravel(), return_states=True)
    ys += X @ stacked(dC) + w @ stacked(dD)
    if q == P:
        return y, X, ys.reshape(N, P, l), S.reshape(N, P, n)
    dY = np.zeros((N, P, l))
    dX = np.zeros((N, P, n))
    dY[:, active] = ys.reshape(N, q, l)
    dX[:, active] = S.reshape(N, q, n)
    return y, X, dY, dX


def _kstep(k: int, A: np.ndarray, C: np.ndarray, sim: tuple, pred: tuple,
           dA: np.ndarray | None, dC: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """k-step predictions ``y_sim(t) + C A^(k-1) (x^(t-k+1) - x_sim(t-k+1))`` and their derivatives.

    Before the first k - 1 samples nothing has been measured and the prediction is the
    simulation.
    """
    ys, Xs, dYs, dXs = sim
    yp, Xp, dYp, dXp = pred
    N, lag = ys.shape[0], k - 1
    M = C @ np.linalg.matrix_power(A, lag)
    yk = ys.copy()
    gap = Xp - Xs
    if lag < N:
        yk[lag:] += gap[: N - lag] @ M.T
    if dYs is None:
        return yk, None
    Mj, dM = C, dC.copy()
    for _ in range(lag):
        dM = dM @ A + Mj @ dA
        Mj = Mj @ A
    dyk = dYs.copy()
    if lag < N:
        dgap = dXp[: N - lag] - dXs[: N - lag]
        dyk[lag:] += dgap @ M.T + (gap[: N - lag] @ dM.transpose(0, 2, 1)).transpose(1, 0, 2)
    return yk, dyk


def _responses(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, K: np.ndarray,
               y: np.ndarray, u: np.ndarray, x0: np.ndarray, from_filter: bool, t0: int,
               terms: Sequence[str], horizon: int | None,
               derivs: tuple[np.ndarray, ...] | None) -> dict[str, tuple[np.ndarray, np.ndarray | None]]:
    """Simulation ("sim"), one-step ("pred") and k-step ("kstep") predictions of one experiment.

    ``derivs = (dA, dB, dC, dD, dK, dx0)`` stacked over the parameters. With ``from_filter``
    the predictor starts at zero and the simulation at the predictor's state at ``t0``;
    otherwise both start at ``x0`` and ``t0`` is 0. Returned arrays start at ``t0``.
    """
    need_pred = "pred" in terms or "kstep" in terms or from_filter
    need_sim = "sim" in terms or "kstep" in terms
    out: dict[str, tuple[np.ndarray, np.ndarray | None]] = {}
    l = C.shape[0]
    pred = None
    if need_pred:
        Ap, Bp, Dp = A - K @ C, np.hstack([B - K @ D, K]), np.hstack([D, np.zeros((l, l))])
        dp = None
        if derivs is not None:
            dA, dB, dC, dD, dK, dx0 = derivs
            P = dA.shape[0]
            dp = (
                dA - dK @ C - K @ dC,
                np.concatenate([dB - dK @ D - K @ dD, dK], axis=2),
                dC,
                np.concatenate([dD, np.zeros((P, l, l))], axis=2),
                np.zeros_like(dx0) if from_filter else dx0,
            )
        start = np.zeros_like(x0) if from_filter else x0
        full = _simulate(Ap, Bp, C, Dp, np.hstack([u, y]), start, dp)
        pred = tuple(None if a is None else a[t0:] for a in full)
        out["pred"] = (pred[0], pred[2])
        if from_filter:
            out["x0"] = (full[1][t0], None)
    if need_sim:
        ds = None
        if derivs is not None:
            dA, dB, dC, dD, _, dx0 = derivs
            ds = (dA, dB, dC, dD, full[3][t0] if from_filter else dx0)
        start = full[1][t0] if from_filter else x0
        sim = _simulate(A, B, C, D, u[t0:], start, ds)
        out["sim"] = (sim[0], sim[2])
        if "kstep" in terms:
            dA_, dC_ = (None, None) if derivs is None else (derivs[0], derivs[2])
            out["kstep"] = _kstep(horizon, A, C, sim, pred, dA_, dC_)
    return out


# ---------------------------------------------------------------------- criterion
class _Criterion:
    """The stacked residual of :func:`greyest` and its Jacobian as functions of the free vector.

    Free vector: free physical parameters, then K row by row (if estimated), then the initial
    state of each experiment (x0="estimate").
    """

    def __init__(self, model: GreyBoxModel, experiments: list[tuple[np.ndarray, np.ndarray]],
                 weights: dict[str, float], horizon: int | None, estimate_K: bool, t0: int,
                 scale: np.ndarray, state_names: Sequence[str], output_names: Sequence[str]) -> None:
        self.model = model
        self.experiments = experiments
        self.weights = {k: v for k, v in weights.items() if v > 0}
        self.horizon = horizon
        self.estimate_K = estimate_K
        self.t0 = t0
        self.scale = scale
        n, l = model.n_states, model.n_outputs
        self.phys = model.free
        self.n_phys = len(self.phys)
        self.n_K = n * l if estimate_K else 0
        self.n_x0 = n if model.x0 == "estimate" else 0
        multi = len(experiments) > 1
        names = list(self.phys)
        names += [f"K[{s},{o}]" for s in state_names for o in output_names][: self.n_K]
        for e in range(len(experiments) if self.n_x0 else 0):
            names += [f"x0[{s}]" + (f"@{e}" if multi else "") for s in state_names]
        self.names = tuple(names)
        self.n_params = len(names)

    def unpack(self, x: np.ndarray) -> tuple[dict[str, float], np.ndarray, list[np.ndarray]]:
        n, l = self.model.n_states, self.model.n_outputs
        values = self.model._values(dict(zip(self.phys, x[: self.n_phys].tolist())))
        K = np.zeros((n, l))
        if self.n_K:
            K = x[self.n_phys: self.n_phys + self.n_K].reshape(n, l).copy()
        base = self.n_phys + self.n_K
        x0 = [
            x[base + e * n: base + (e + 1) * n].copy() if self.n_x0 else np.zeros(n)
            for e in range(len(self.experiments))
        ]
        return values, K, x0

    def responses(self, x: np.ndarray, terms: Sequence[str], jac: bool = False) -> tuple[Any, ...]:
        """Predictions (and derivatives) of every experiment at the free vector ``x``."""
        values, K, x0s = self.unpack(np.asarray(x, dtype=float))
        A, B, C, D = self.model._evaluate(values)
        n, m, l = self.model._shapes
        nf = self.n_phys + self.n_K
        P = nf + self.n_x0
        derivs = None
        if jac:
            pad = ((0, P - self.n_phys), (0, 0), (0, 0))
            derivs = tuple(np.pad(M, pad) for M in self.model._derivatives(values, self.phys))
            dK = np.zeros((P, n, l))
            for j in range(self.n_K):
                dK[self.n_phys + j].flat[j] = 1.0
            dx0 = np.zeros((P, n))
            dx0[nf:, :] = np.eye(self.n_x0, n)
            derivs = derivs + (dK, dx0)
        return [
            _responses(A, B, C, D, K, y, u, x0s[e], self.model.x0 == "kalman", self.t0, terms, self.horizon, derivs)
            for e, (y, u) in enumerate(self.experiments)
        ]

    def evaluate(self, x: np.ndarray, jac: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """Residual r of the criterion and, with ``jac``, its Jacobian J."""
        n, l = self.model.n_states, self.model.n_outputs
        nf = self.n_phys + self.n_K
        responses = self.responses(x, tuple(self.weights), jac)
        rows = sum(len(self.weights) * (y.shape[0] - self.t0) * l for y, _ in self.experiments)
        r = np.empty(rows)
        J = np.zeros((rows, self.n_params)) if jac else None
        start = 0
        for e, resp in enumerate(responses):
            ya = self.experiments[e][0][self.t0:]
            N = ya.shape[0]
            for term, weight in self.weights.items():
                root = math.sqrt(weight)
                yhat, dy = resp[term]
                stop = start + N * l
                r[start:stop] = (root * (ya - yhat) / self.scale).ravel()
                if jac:
                    # Rows (t, output), columns: shared parameters, then this experiment's x0.
                    view = J[start:stop].reshape(N, l, self.n_params)
                    factor = (-root / self.scale)[None, :, None]
                    view[:, :, :nf] = dy[:, :nf, :].transpose(0, 2, 1) * factor
                    if self.n_x0:
                        view[:, :, nf + e * n: nf + (e + 1) * n] = dy[:, nf:, :].transpose(0, 2, 1) * factor
                start = stop
        return r, J

    def residual(self, x: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            r = self.evaluate(x, jac=False)[0]
        # Overflowing trial points (an unstable predictor) are rejected by the trust region.
        return np.where(np.isfinite(r), r, 1e150)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            return self.evaluate(x, jac=True)[1]


# ---------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False, repr=False, kw_only=True)
class GreyBoxEstimate(Estimate):
    """A grey-box estimate from :func:`greyest` (seed Sec. 2.6).

    The :class:`~plantwise.models.Estimate` fields hold the discrete-time deterministic part
    (``model``), the covariance of the estimated quantities with their names (``covariance``:
    free physical parameters, ``K[state,output]``, ``x0[state]`` with ``@e`` per experiment),
    the innovation gain K and the covariance of the one-step prediction errors (``noise``) and
    the provenance; ``diagnostics`` holds ``cost`` (criterion at the optimum,
    ``0.5 ||r||^2`` of the scaled outputs), ``optimizer`` (the
    :func:`scipy.optimize.least_squares` report of the best start), ``n_starts`` and
    ``n_converged``.

    Attributes
    ----------
    continuous_model : StateSpace or None
        The function's continuous-time model at the estimate (continuous grey-box models).
    parameters : dict
        All physical parameters (fixed ones at their given values).
    estimate : ndarray
        The estimated free vector, in the order of ``covariance.names``.
    x0 : tuple of ndarray
        Initial state of each experiment (for x0="kalman", the state where the simulation starts).
    fit_sim, fit_pred1 : ndarray (l,)
        NRMSE fit in % of simulation and one-step prediction on the estimation data.
    kstep_error : ndarray (l,) or None
        RMS of the ``prediction_horizon``-step prediction error on the estimation data, output units.
    mix, prediction_horizon, horizon_weight : float, int or None, float
        The criterion's weights w and v and the prediction horizon k.
    output_scale : ndarray (l,)
        The fixed output scale the errors were divided by.
    greybox : GreyBoxModel
        The structure that was estimated.
    """

    continuous_model: StateSpace | None
    parameters: dict[str, float]
    estimate: np.ndarray
    x0: tuple[np.ndarray, ...]
    fit_sim: np.ndarray
    fit_pred1: np.ndarray
    kstep_error: np.ndarray | None
    mix: float
    prediction_horizon: int | None
    horizon_weight: float
    output_scale: np.ndarray
    greybox: GreyBoxModel

    @property
    def std(self) -> dict[str, float]:
        """Standard deviation of every estimated quantity, by name."""
        return self.covariance.std()

    def intervals(self, level: float = 0.95) -> dict[str, tuple[float, float]]:
        """Two-sided normal confidence intervals of the estimated quantities.

        Parameters
        ----------
        level : float in (0, 1), default 0.95
            Confidence level.

        Returns
        -------
        dict of str to (float, float)
            ``estimate -+ z std`` by name, ``z`` the normal quantile of ``0.5 + level / 2``.
        """
        from scipy.stats import norm

        if not 0 < level < 1:
            raise ModelError(f"level must be in (0, 1); got {level!r}.")
        z = float(norm.ppf(0.5 + level / 2))
        std = np.sqrt(np.diag(self.covariance.matrix))
        return {k: (float(v - z * s), float(v + z * s))
                for k, v, s in zip(self.covariance.names, self.estimate, std)}

    def predict(self, data: Any, prediction_horizon: int | None = None, x0: Any = "estimate") -> np.ndarray:
        """Simulation (``prediction_horizon=None``), one-step (1) or k-step prediction on ``data``.

        Parameters
        ----------
        data : IOData or (y, u)
            Single-experiment data with the model's inputs and outputs.
        prediction_horizon : int or None
            Prediction horizon k >= 1; None for the open-loop simulation.
        x0 : "estimate", "zero" or array (n,)
            Initial state; "estimate" fits it to this prediction's errors by linear least
            squares (every prediction is affine in x0), as MATLAB's ``compare``.

        Returns
        -------
        ndarray, shape (N, l)
        """
        experiments = _check_data(data, self.model)
        if len(experiments) != 1:
            raise DataError("predict takes single-experiment data; iterate over data.experiments.")
        y, u = experiments[0]
        k = None if prediction_horizon is None else check_order(prediction_horizon, "prediction_horizon", 1)
        term = "sim" if k is None else ("pred" if k == 1 else "kstep")
        A, B, C, D = (np.asarray(M) for M in (self.model.A, self.model.B, self.model.C, self.model.D))
        n, l = A.shape[0], C.shape[0]
        problem = f"x0 must be 'estimate', 'zero' or {n} finite numbers; got {x0!r}."
        if isinstance(x0, str):
            if x0 not in ("estimate", "zero"):
                raise DataError(problem)
            start = np.zeros(n)
        else:
            try:
                start = np.array(x0, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                raise DataError(problem) from None
            if start.shape != (n,) or not np.all(np.isfinite(start)):
                raise DataError(problem)
        derivs = None
        if isinstance(x0, str) and x0 == "estimate":
            P = n
            derivs = (np.zeros((P, n, n)), np.zeros((P, n, u.shape[1])), np.zeros((P, l, n)),
                      np.zeros((P, l, u.shape[1])), np.zeros((P, n, l)), np.eye(n))
        yhat, free = _responses(A, B, C, D, self.K, y, u, start, False, 0, (term,), k, derivs)[term]
        if free is not None:
            s = self.output_scale
            G = (free / s[None, None, :]).transpose(0, 2, 1).reshape(-1, n)
            x_ls = np.linalg.lstsq(G, ((y - yhat) / s).ravel(), rcond=None)[0]
            yhat = yhat + np.einsum("tpl,p->tl", free, x_ls)
        return yhat

    def compare(self, data: Any, prediction_horizon: int | None = None, x0: Any = "estimate") -> np.ndarray:
        """NRMSE fit in % per output of :meth:`predict` on single-experiment ``data``.

        Parameters
        ----------
        data : IOData or (y, u)
            Single-experiment validation data.
        prediction_horizon : int or None
            As in :meth:`predict`.
        x0 : "estimate", "zero" or array (n,)
            As in :meth:`predict`.

        Returns
        -------
        ndarray, shape (l,)
        """
        yhat = self.predict(data, prediction_horizon, x0)
        y = _check_data(data, self.model)[0][0]
        return np.array([nrmse_fit(y[:, i], yhat[:, i]) for i in range(yhat.shape[1])])


# ---------------------------------------------------------------------- estimation
def _as_data(data: Any, model: Any) -> IOData:
    """``data`` as IOData; arrays ``(y, u)`` are taken at the model's sample time."""
    if isinstance(data, tuple) and len(data) == 2:
        return IOData(data[0], data[1], Ts=model.Ts if model.Ts is not None else 1.0, allow_constant=True)
    if not isinstance(data, IOData):
        raise DataError(f"data must be an IOData or a tuple (y, u) of arrays; got {type(data).__name__}.")
    return data


def _check_data(data: Any, model: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    data = _as_data(data, model)
    m, l = model.n_inputs, model.n_outputs
    if data.n_inputs != m or data.n_outputs != l:
        raise DataError(
            f"the data have {data.n_inputs} inputs and {data.n_outputs} outputs, the model "
            f"{m} and {l}; select the model's channels with data.channels(...)."
        )
    for what, ours in (("input", model.input_names), ("output", model.output_names)):
        theirs = data.input_names if what == "input" else data.output_names
        if ours is not None and tuple(ours) != tuple(theirs):
            raise DataError(
                f"the model's {what} names {list(ours)} differ from the data's {list(theirs)}; "
                "reorder or rename the data channels."
            )
    if model.Ts is not None and not math.isclose(data.Ts, model.Ts, rel_tol=1e-9):
        raise DataError(f"the data have Ts={data.Ts}, the model Ts={model.Ts}; resample the data or set Ts.")
    return [(np.array(e.y), np.array(e.u)) for e in data.experiments]


def _random_starts(model: GreyBoxModel, count: int, rng: np.random.Generator) -> list[dict[str, float]]:
    """Starts drawn within the bounds: log-uniform for positive spans over a decade, else uniform;
    for unbounded parameters the initial value times a log-uniform factor in [1/3, 3]."""
    starts = []
    for _ in range(count):
        start = {}
        for key in model.free:
            lo, hi = model.bounds[key]
            t = model.initial[key]
            if math.isfinite(lo) and math.isfinite(hi):
                if lo > 0 and hi / lo > 10:
                    value = math.exp(rng.uniform(math.log(lo), math.log(hi)))
                else:
                    value = rng.uniform(lo, hi)
            else:
                value = (t if t != 0 else 1.0) * math.exp(rng.uniform(-math.log(3), math.log(3)))
                value = min(max(value, lo), hi)
            start[key] = value
        starts.append(start)
    return starts


def _frequency_start(model: GreyBoxModel, init: StateSpace) -> dict[str, float]:
    """Free physical parameters whose frequency response is closest to ``init``'s.

    Least squares on a log-spaced grid of 60 frequencies up to Nyquist, each (output, input)
    channel divided by its largest |G_init| so that channels count alike.
    """
    if not isinstance(init, StateSpace):
        raise ModelError(f"init must be a StateSpace (e.g. moesp(data, order).model); got {type(init).__name__}.")
    if (init.n_inputs, init.n_outputs) != (model.n_inputs, model.n_outputs):
        raise ModelError(
            f"init has {init.n_inputs} inputs and {init.n_outputs} outputs, the grey-box model "
            f"{model.n_inputs} and {model.n_outputs}."
        )
    nyquist = math.pi / model.Ts
    omega = np.logspace(math.log10(nyquist) - 3, math.log10(0.98 * nyquist), _FREQUENCY_POINTS)
    G0 = init.freqresp(omega).response
    weight = np.maximum(np.max(np.abs(G0), axis=0), np.finfo(float).tiny)
    free = model.free
    lo = np.array([model.bounds[k][0] for k in free])
    hi = np.array([model.bounds[k][1] for k in free])

    def residual(x: np.ndarray) -> np.ndarray:
        G = model.statespace(dict(zip(free, x.tolist()))).freqresp(omega).response
        diff = ((G - G0) / weight).ravel()
        return np.concatenate([diff.real, diff.imag])

    x_start = np.array([model.initial[k] for k in free])
    with np.errstate(all="ignore"):
        fit = optimize.least_squares(residual, x_start, bounds=(lo, hi), x_scale="jac")
    return dict(zip(free, fit.x.tolist()))


def _covariance(J: np.ndarray, rss: float, names: Sequence[str]) -> np.ndarray:
    """sigma^2 (J^T J)^{-1}; an (almost) singular information matrix names the culprits."""
    rows, p = J.shape
    norms = np.linalg.norm(J, axis=0)
    dead = [names[j] for j in range(p) if norms[j] == 0]
    if dead:
        raise ExcitationError(
            f"the information matrix J^T J is singular: the parameters {dead} do not affect the "
            "criterion on these data (zero Jacobian columns); fix them (fixed=[...]), or drop the "
            "noise model (noise='none') if they are noise parameters of noise-free data."
        )
    _, s, Vt = np.linalg.svd(J / norms, full_matrices=False)
    if s[-1] < _RANK_TOL * s[0]:
        null = Vt[s < _RANK_TOL * s[0]]
        involved = [names[j] for j in range(p) if np.max(np.abs(null[:, j])) > _NULL_COMPONENT]
        raise ExcitationError(
            f"the information matrix J^T J is singular (condition number {(s[0] / max(s[-1], 1e-300)) ** 2:.2g}): "
            f"the parameters {involved} cannot be told apart from these data (they enter the model only "
            "through a combination); fix all but one of them (fixed=[...]), reparameterize, or excite the "
            "plant so that they act differently."
        )
    sigma2 = rss / max(rows - p, 1)
    inv = (Vt.T / s**2) @ Vt
    return sigma2 * inv / np.outer(norms, norms)


@register_estimator("greyest", structure="a GreyBoxModel (the physical parameterization theta -> (A, B, C, D))")
def greyest(
    data: IOData | tuple[Any, Any],
    model: GreyBoxModel,
    *,
    mix: float = 0.5,
    prediction_horizon: int | None = None,
    horizon_weight: float = 1.0,
    starts: Sequence[Mapping[str, float]] = (),
    n_starts: int = 0,
    init: StateSpace | None = None,
    rng: np.random.Generator | int = 0,
    burn_in: int | None = None,
    max_nfev: int | None = None,
    tol: float = 1e-8,
) -> GreyBoxEstimate:
    """Estimate a grey-box model by the mixed output-error / ARMAX criterion (seed Sec. 2.6).

    Minimizes, over the free physical parameters, the innovation gain K and the initial
    states,

        w sum ||(y - y_sim)/s||^2 + (1 - w) sum ||(y - y_pred1)/s||^2 [+ v sum ||(y - y_predk)/s||^2]

    summed over samples, outputs and experiments, with ``s`` a fixed output scale (the
    standard deviation of each measured output) so that channels in different units count
    alike ([HPL3], [HPL6]).

    Parameters
    ----------
    data : IOData or (y, u)
        Estimation data; the experiments of multi-experiment data are fitted jointly (one
        initial state each). Arrays are taken at the model's sample time.
    model : GreyBoxModel
        Structure, initial values, bounds and fixed parameters.
    mix : float in [0, 1], default 0.5
        Weight w of the simulation (output-error) term; 1 is pure OE, 0 pure ARMAX.
    prediction_horizon : int, optional
        Adds the k-step prediction error with k = ``prediction_horizon`` (weight
        ``horizon_weight``; the MPC-relevant horizon, not the block rows of the subspace methods).
    horizon_weight : float, default 1.0
        Weight v of the k-step term.
    starts : sequence of mappings
        Further starting values of (some of) the free parameters.
    n_starts : int, default 0
        Further random starts within the bounds (seeded by ``rng``).
    init : StateSpace, optional
        A model of the plant (e.g. ``moesp(data, order).model``) whose frequency response the
        first start's physical parameters are fitted to; replaces the model's initial values.
    rng : Generator or int, default 0
        Random source of the random starts.
    burn_in : int, optional
        For x0="kalman": samples the predictor runs before the errors are counted (default
        max(20, 10 n)).
    max_nfev : int, optional
        Bound on residual evaluations per start (scipy's default otherwise).
    tol : float, default 1e-8
        ``ftol``, ``xtol`` and ``gtol`` of :func:`scipy.optimize.least_squares`.

    Returns
    -------
    GreyBoxEstimate
        The best (lowest cost) converged start. Its provenance's loss and fit are those of the
        one-step prediction errors ``y - y_pred1`` on the estimation data (for w = 1 without a
        horizon, K = 0 and these are the simulation errors), over the samples counted (after
        ``burn_in`` for x0="kalman"); FPE and AIC count every estimated quantity.

    Raises
    ------
    ConvergenceError
        No start converged (``least_squares`` status <= 0, e.g. ``max_nfev`` reached); the
        optimizer's messages are quoted.
    ExcitationError
        The information matrix at the optimum is singular; the message names the parameters
        that cannot be told apart.
    ModelError
        The parameter function returns bad matrices during the search; a start lies outside
        the bounds; bad options.
    DataError, InsufficientDataError
        Data do not match the model, or have fewer rows than parameters.

    Notes
    -----
    *Jacobian by sensitivities.* The derivatives of the discretized matrices with respect to
    each physical parameter come from central differences of the (small, cheap) parameter
    function, including the exact ZOH discretization; their error (~1e-11 relative) is far
    below the statistical one. The output sensitivities then follow exactly from the
    sensitivity equations, which are LTI systems driven by the nominal states, simulated for
    all parameters at once by the compiled simulator (:func:`_simulate`): for the simulation
    with input u, for the predictor (A - K C, [B - K D, K]) with input [u; y], including the
    entries of K and the initial states. The k-step predictions and their derivatives follow
    from the stored states and ``d(C A^(k-1))``. No finite differences of the criterion.

    *Covariance.* ``sigma^2 (J^T J)^{-1}`` with ``sigma^2 = RSS / (rows - p)``. For w = 1 (pure
    OE, white output noise) and for w = 0 (the innovations model holds) this is the classical
    asymptotic covariance of the prediction-error estimate; for a mix, the stacked errors are
    correlated and the figure is a scale-free indication only. K is estimated only when the
    criterion has a prediction term (w < 1 or a prediction horizon); for w = 1 it is zero, and the k-step
    predictor of the OE model is its simulation.

    *Starts.* The first start is the model's initial values (or the frequency-response fit to
    ``init``), then ``starts``, then ``n_starts`` random ones. K starts at zero (predictor =
    simulation), initial states at zero.

    References
    ----------
    [HPL3] J. Řehoř and V. Havlena, "Grey-box model identification control relevant approach",
    IFAC ALCOSP, 2010. [HPL6] J. Řehoř, "MACE grey box modeling based ID tool", HPL, 2009.

    Examples
    --------
    >>> import numpy as np
    >>> from plantwise.data import IOData
    >>> def tank(a, b):
    ...     return [[-1.0 / a]], [[b / a]], [[1.0]], [[0.0]]
    >>> gb = GreyBoxModel(tank, {"a": 3.0, "b": 1.0}, bounds={"a": (0.5, 50.0)},
    ...                   continuous=True, noise="none", x0="zero")
    >>> u = np.random.default_rng(0).standard_normal(300)
    >>> y = gb.statespace({"a": 5.0, "b": 2.0}).simulate(u)
    >>> fit = greyest(IOData(y, u), gb, mix=1.0)
    >>> round(fit.parameters["a"], 6), round(fit.parameters["b"], 6)
    (5.0, 2.0)
    """
    if not isinstance(model, GreyBoxModel):
        raise ModelError(f"model must be a GreyBoxModel; got {type(model).__name__}.")
    data = _as_data(data, model)
    experiments = _check_data(data, model)
    try:
        w = float(mix)
    except (TypeError, ValueError):
        raise ModelError(f"mix must be a number in [0, 1]; got {mix!r}.") from None
    if not 0.0 <= w <= 1.0:
        raise ModelError(f"mix must be in [0, 1] (1: output error, 0: ARMAX); got {mix!r}.")
    k = None if prediction_horizon is None else check_order(prediction_horizon, "prediction_horizon", 1)
    v = float(horizon_weight)
    if not (math.isfinite(v) and v >= 0):
        raise ModelError(f"horizon_weight must be a finite number >= 0; got {horizon_weight!r}.")
    weights = {"sim": w, "pred": 1.0 - w, "kstep": v if k is not None else 0.0}
    has_prediction = weights["pred"] > 0 or weights["kstep"] > 0
    if model.x0 == "kalman" and not has_prediction:
        raise ModelError(
            "x0='kalman' starts the simulation from the Kalman predictor, whose gain is estimated only "
            "with a prediction term; use mix < 1, a prediction_horizon, or x0='estimate' for a pure OE fit."
        )
    n = model.n_states
    t0 = 0
    if model.x0 == "kalman":
        t0 = max(20, 10 * n) if burn_in is None else check_order(burn_in, "burn_in", 0)
    short = [i for i, (y, _) in enumerate(experiments) if y.shape[0] <= t0 + 1]
    if short:
        raise InsufficientDataError(f"experiments {short} are not longer than burn_in={t0} samples.")
    stacked = np.vstack([y[t0:] for y, _ in experiments])
    scale = stacked.std(axis=0)
    if np.any(scale == 0):
        raise DataError("an output is constant over the estimation data; it carries no information.")
    if not (math.isfinite(tol) and tol > 0):
        raise ModelError(f"tol must be a positive number; got {tol!r}.")
    if max_nfev is not None:
        max_nfev = check_order(max_nfev, "max_nfev", 1)
    output_names = model.output_names or data.output_names
    input_names = model.input_names or data.input_names
    crit = _Criterion(model, experiments, weights, k, model.noise == "kalman" and has_prediction, t0, scale,
                      model.state_names, output_names)
    rows = sum(len(crit.weights) * (y.shape[0] - t0) * model.n_outputs for y, _ in experiments)
    if crit.n_params == 0:
        raise ModelError("nothing to estimate: every parameter is fixed, with no noise model and zero x0.")
    if rows <= crit.n_params:
        raise InsufficientDataError(
            f"the criterion has {rows} error terms for {crit.n_params} parameters; more samples are needed."
        )

    first = model.initial if init is None else {**model.initial, **_frequency_start(model, init)}
    candidates = [first]
    for i, start in enumerate(starts):
        if not isinstance(start, Mapping):
            raise ModelError(f"starts[{i}] must be a mapping of parameter names to values; got {start!r}.")
        bad = [key for key in start if key not in model.free]
        if bad:
            raise ModelError(f"starts[{i}] names {bad}, which are not free parameters {list(model.free)}.")
        for key, value in start.items():
            lo, hi = model.bounds[key]
            if not lo <= float(value) <= hi:
                raise ModelError(f"starts[{i}]: {key}={value} is outside its bounds ({lo:g}, {hi:g}).")
        candidates.append({**model.initial, **{key: float(val) for key, val in start.items()}})
    count = check_order(n_starts, "n_starts", 0)
    if count:
        candidates += [{**model.initial, **s} for s in _random_starts(model, count, check_rng(rng))]

    lower = np.full(crit.n_params, -np.inf)
    upper = np.full(crit.n_params, np.inf)
    for j, key in enumerate(model.free):
        lower[j], upper[j] = model.bounds[key]
    best, failures = None, []
    for index, start in enumerate(candidates):
        x_start = np.zeros(crit.n_params)
        x_start[: crit.n_phys] = [start[key] for key in model.free]
        try:
            report = optimize.least_squares(
                crit.residual, x_start, jac=crit.jacobian, bounds=(lower, upper), method="trf",
                x_scale="jac", ftol=tol, xtol=tol, gtol=tol, max_nfev=max_nfev,
            )
        except PlantwiseError:
            raise
        except ValueError as exc:  # scipy's refusal of a start (e.g. residuals not finite there)
            failures.append(f"start {index}: {exc}")
            continue
        if report.status <= 0:
            failures.append(f"start {index}: {report.message} (nfev={report.nfev})")
            continue
        if best is None or report.cost < best.cost:
            best = report
    if best is None:
        raise ConvergenceError(
            f"least_squares did not converge from any of {len(candidates)} starting points: "
            + "; ".join(failures)
            + ". Raise max_nfev, give better starting values (starts=, init=) or loosen tol."
        )

    x = best.x
    with np.errstate(all="ignore"):
        r, J = crit.evaluate(x, jac=True)
    cov = _covariance(J, float(r @ r), crit.names)
    values, K, x0s = crit.unpack(x)
    responses = crit.responses(x, ("sim", "pred") + (("kstep",) if k is not None else ()))
    if model.x0 == "kalman":
        x0s = [resp["x0"][0] for resp in responses]
    y_all = np.vstack([y[t0:] for y, _ in experiments])

    def stacked_term(term: str) -> np.ndarray:
        return np.vstack([resp[term][0] for resp in responses])

    def fits(term: str) -> np.ndarray:
        yhat = stacked_term(term)
        return np.array([nrmse_fit(y_all[:, i], yhat[:, i]) for i in range(y_all.shape[1])])

    innovations = y_all - stacked_term("pred")
    kstep_error = None
    if k is not None:
        kstep_error = np.sqrt(np.mean((y_all - stacked_term("kstep")) ** 2, axis=0))
    A, B, C, D = model._evaluate(values)
    estimated = StateSpace(A, B, C, D, Ts=data.Ts, input_names=input_names, output_names=output_names,
                           state_names=model.state_names, name=model.name)
    continuous_model = None
    if model.continuous:
        continuous_model = StateSpace(*model._raw(values), Ts=None, input_names=input_names,
                                      output_names=output_names, state_names=model.state_names, name=model.name)
    options = {
        "mix": w, "prediction_horizon": k, "horizon_weight": v if k is not None else None, "noise": model.noise,
        "x0": model.x0, "burn_in": t0 if model.x0 == "kalman" else None, "continuous": model.continuous,
        "free": list(model.free), "fixed": list(model.fixed), "initial": model.initial, "parameters": values,
        "output_scale": scale.tolist(), "n_starts": len(candidates), "init": init is not None,
        "max_nfev": max_nfev, "tol": tol,
    }
    return make_estimate(
        "greyest", options, data, estimated, n_params=crit.n_params,
        residuals=[innovations], targets=[y_all],
        covariance=ParameterCovariance(cov, crit.names),
        noise=NoiseDescription(K=K, covariance=innovations.T @ innovations / innovations.shape[0]),
        diagnostics={"cost": float(best.cost), "optimizer": best, "n_starts": len(candidates),
                     "n_converged": len(candidates) - len(failures)},
        cls=GreyBoxEstimate,
        continuous_model=continuous_model,
        parameters=values,
        estimate=x.copy(),
        x0=tuple(x0s),
        fit_sim=fits("sim"),
        fit_pred1=fits("pred"),
        kstep_error=kstep_error,
        mix=w,
        prediction_horizon=k,
        horizon_weight=v,
        output_scale=scale,
        greybox=model,
    )
