"""Linear time-invariant state-space models.

A :class:`StateSpace` model is

.. math::

    x[k+1] = A x[k] + B u[k], \\quad y[k] = C x[k] + D u[k]

in discrete time (sample time ``Ts`` seconds, the default) or
``dx/dt = A x + B u, y = C x + D u`` in continuous time (``Ts=None``). Models are
immutable and carry the names of their inputs, outputs and states. Large plants
may store ``A``, ``B`` and ``C`` as ``scipy.sparse`` CSR arrays.

The module also provides the block-diagram algebra of python-control with the
same argument order and semantics: :func:`series`, :func:`parallel`,
:func:`feedback` and the operators ``*``, ``+``, ``-``.
"""

from __future__ import annotations

import math
import numbers
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

import numpy as np
import scipy.linalg as la
import scipy.signal as signal
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from plantwise._optional import import_optional
from plantwise.errors import (
    AlgebraicLoopError,
    DataError,
    ModelError,
    NumericalError,
    StabilityError,
)
from plantwise.linalg import stability as _stability
from plantwise.linalg.markov import markov_parameters
from plantwise.linalg.stability import eigenvalues
from plantwise.models.lti import FrequencyResponse, TimeResponse, as_frequencies, check_n_samples, decay_samples
from plantwise.models.provenance import Provenance
from plantwise.validation import as_matrix, as_signal, check_array_size, check_names, check_sample_time

__all__ = ["StateSpace", "series", "parallel", "feedback"]

_EPS = np.finfo(float).eps
# Sparse models above this size are evaluated with one sparse LU per
# frequency; below it a dense Schur form is cheaper and more accurate.
_SPARSE_FREQRESP_MIN_STATES = 300
# A pencil eigenvalue with |beta| <= this * |alpha| is taken as infinite.
_INFINITE_EIG_RATIO = 100 * _EPS
_DICT_FORMAT_VERSION = 1
_CONTROL_DEFAULT_NAME = re.compile(r"sys\[\d+\]$")

_T = TypeVar("_T")


class _Keep:
    """Marker for "leave this attribute unchanged" in :meth:`StateSpace.with_names`."""

    def __repr__(self) -> str:
        return "<keep>"


_KEEP: Any = _Keep()


def _as_model_error(func: Callable[..., _T], *args: Any) -> _T:
    """Call a shared validator and report its ``DataError`` as a ``ModelError``.

    The validators in :mod:`plantwise.validation` speak about data; for a
    model's own names and sample time the error belongs to the model.
    """
    try:
        return func(*args)
    except DataError as exc:
        raise ModelError(str(exc)) from None


def _read_only(arr: Any) -> Any:
    if sp.issparse(arr):
        for part in (arr.data, arr.indices, arr.indptr):
            part.flags.writeable = False
    else:
        arr.flags.writeable = False
    return arr


def _as_csr(x: Any, name: str) -> sp.csr_array:
    """Return ``x`` as a finite float64 CSR array (a copy)."""
    if sp.issparse(x):
        arr = sp.csr_array(x, dtype=float, copy=True)
    else:
        arr = sp.csr_array(as_matrix(_empty_as_2d(x), name))
    if arr.ndim != 2:
        raise ModelError(f"{name} must be 2-D; got shape {arr.shape}.")
    arr.sum_duplicates()
    if not np.all(np.isfinite(arr.data)):
        raise ModelError(
            f"{name} contains NaN or inf; every entry of a model matrix must be finite."
        )
    return arr


def _empty_as_2d(x: Any) -> Any:
    """Let ``[]`` and other size-0 inputs stand for a (0, 0) matrix."""
    if x is None:
        return np.zeros((0, 0))
    if sp.issparse(x):
        return x
    arr = np.asarray(x)
    if arr.size == 0 and arr.ndim < 2:
        return np.zeros((0, 0))
    return x


def _fit_empty(arr: Any, shape: tuple[int, int]) -> Any:
    """Give a size-0 matrix the shape it must have (e.g. B of a static gain)."""
    if arr.shape[0] * arr.shape[1] == 0 and arr.shape != shape and 0 in shape:
        return sp.csr_array(shape) if sp.issparse(arr) else np.zeros(shape)
    return arr


def _check_shape(arr: Any, name: str, rows: int, cols: int, meaning: str) -> None:
    if arr.shape != (rows, cols):
        raise ModelError(
            f"{name} has shape {tuple(arr.shape)}, expected {meaning} = ({rows}, {cols})."
        )


def _dense(M: Any) -> np.ndarray:
    return M.toarray() if sp.issparse(M) else np.array(M)


def _matrix_to_json(M: Any) -> dict[str, Any]:
    if sp.issparse(M):
        return {
            "format": "csr",
            "shape": list(M.shape),
            "data": M.data.tolist(),
            "indices": M.indices.tolist(),
            "indptr": M.indptr.tolist(),
        }
    return {"format": "dense", "shape": list(M.shape), "data": M.tolist()}


def _matrix_from_json(entry: Any, name: str) -> Any:
    if not isinstance(entry, Mapping) or "shape" not in entry or "data" not in entry:
        raise ModelError(f"{name}: expected a mapping with 'format', 'shape' and 'data'.")
    shape = tuple(int(s) for s in entry["shape"])
    fmt = entry.get("format", "dense")
    if fmt == "csr":
        return sp.csr_array(
            (
                np.asarray(entry["data"], dtype=float),
                np.asarray(entry["indices"], dtype=np.int64),
                np.asarray(entry["indptr"], dtype=np.int64),
            ),
            shape=shape,
        )
    if fmt == "dense":
        return np.asarray(entry["data"], dtype=float).reshape(shape)
    raise ModelError(f"{name}: unknown matrix format {fmt!r}; expected 'dense' or 'csr'.")


class StateSpace:
    r"""Linear time-invariant state-space model with named signals.

    Discrete time (the default, sample time ``Ts`` seconds, as MATLAB's
    ``idss``)::

        x[k+1] = A x[k] + B u[k]
        y[k]   = C x[k] + D u[k]

    or continuous time (``Ts=None``): ``dx/dt = A x + B u``, ``y = C x + D u``.

    Parameters
    ----------
    A : array_like or scipy.sparse matrix, shape (n, n)
        State matrix. ``[]`` or ``None`` for a static gain (n = 0).
    B : array_like or scipy.sparse matrix, shape (n, m)
        Input matrix.
    C : array_like or scipy.sparse matrix, shape (p, n)
        Output matrix.
    D : array_like, shape (p, m), optional
        Feedthrough; ``None`` means zeros and a scalar is broadcast. Always
        stored dense.
    Ts : float or None, default 1.0
        Sample time in seconds (> 0), or ``None`` for continuous time.
    input_names, output_names, state_names : sequence of str, optional
        Unique signal names; default ``u0, u1, ...``, ``y0, ...``, ``x0, ...``.
    name : str, optional
        Name of the model (used to label states in interconnections).
    input_delay, output_delay : int or sequence of int, optional
        Dead times in samples (discrete time only), one per input / output or one for all:
        ``y_i[k] = yhat_i[k - output_delay[i]]`` with ``yhat`` the output of (A, B, C, D) driven by
        ``u_j[k - input_delay[j]]``. ``A``, ``B``, ``C``, ``D`` are those of the delay-free
        dynamics; :meth:`simulate`, :meth:`freqresp` (an exact ``e^{-j w Ts d}`` per channel) and
        every interconnection take the delays into account, :meth:`absorb_delay` turns them into
        states, and :meth:`poles` are those of the dynamics (as MATLAB's ``pole``).

    Raises
    ------
    ModelError
        A matrix has the wrong shape (the message names the matrix and the
        expected shape), contains NaN or inf, ``Ts`` is not positive, or names
        are missing or duplicated; a delay is negative, fractional, or given to a
        continuous-time model.

    Notes
    -----
    Instances are immutable: matrices are read-only and a changed model is a
    new one (:meth:`with_names`, :meth:`discretize`, ...). If any of ``A``,
    ``B``, ``C`` is a ``scipy.sparse`` matrix, all three are stored as CSR
    arrays and :attr:`is_sparse` is True; the operations below keep them sparse
    where that is cheap (simulation, interconnection) and say so where they
    do not (poles, zeros, discretization).

    Examples
    --------
    >>> import numpy as np
    >>> from plantwise.models import StateSpace
    >>> tank = StateSpace([[0.9]], [[0.1]], [[1.0]], Ts=0.5,
    ...                   input_names=["flow"], output_names=["level"], name="tank")
    >>> tank
    StateSpace(name='tank', n_states=1, n_inputs=1, n_outputs=1, Ts=0.5, inputs=('flow',), outputs=('level',))
    >>> tank.dcgain()
    array([[1.]])
    >>> y = tank.simulate(np.ones(3))
    >>> y.ravel().round(3)
    array([0.  , 0.1 , 0.19])
    """

    __slots__ = (
        "_A", "_B", "_C", "_D", "_Ts",
        "_input_names", "_output_names", "_state_names", "_name", "_provenance",
        "_input_delay", "_output_delay",
    )
    # Makes ``ndarray * model`` call StateSpace.__rmul__ instead of broadcasting.
    __array_ufunc__ = None

    def __init__(
        self,
        A: Any,
        B: Any,
        C: Any,
        D: Any = None,
        Ts: float | None = 1.0,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        state_names: Sequence[str] | None = None,
        name: str | None = None,
        *,
        provenance: Provenance | None = None,
        input_delay: Any = None,
        output_delay: Any = None,
    ) -> None:
        A, B, C = (_empty_as_2d(M) for M in (A, B, C))
        sparse = any(sp.issparse(M) for M in (A, B, C))
        if sparse:
            A, B, C = _as_csr(A, "A"), _as_csr(B, "B"), _as_csr(C, "C")
        else:
            A, B, C = as_matrix(A, "A"), as_matrix(B, "B"), as_matrix(C, "C")
        n = A.shape[0]
        if A.shape[1] != n:
            raise ModelError(f"A must be square (n_states x n_states); got shape {A.shape}.")
        D_arr = None
        if D is not None and not (np.ndim(D) == 0 and not sp.issparse(D)):
            D_arr = as_matrix(_dense(D) if sp.issparse(D) else D, "D")
        if n == 0 and D_arr is not None:
            B = _fit_empty(B, (0, D_arr.shape[1]))
            C = _fit_empty(C, (D_arr.shape[0], 0))
        m, p = B.shape[1], C.shape[0]
        _check_shape(B, "B", n, m, "(n_states, n_inputs)")
        _check_shape(C, "C", p, n, "(n_outputs, n_states)")
        if D_arr is None:
            try:
                value = 0.0 if D is None else float(D)
            except (TypeError, ValueError):
                raise ModelError(f"D must be a numeric matrix; got {D!r}.") from None
            if not math.isfinite(value):
                raise ModelError("D contains NaN or inf; every entry must be finite.")
            D_arr = np.full((p, m), value)
        _check_shape(D_arr, "D", p, m, "(n_outputs, n_inputs)")

        self._A, self._B, self._C = _read_only(A), _read_only(B), _read_only(C)
        self._D = _read_only(D_arr)
        self._Ts = _as_model_error(check_sample_time, Ts, True)
        self._input_names = _as_model_error(check_names, input_names, m, "u", "input_names")
        self._output_names = _as_model_error(check_names, output_names, p, "y", "output_names")
        self._state_names = _as_model_error(check_names, state_names, n, "x", "state_names")
        if name is not None and not isinstance(name, str):
            raise ModelError(f"name must be a string or None; got {name!r}.")
        if provenance is not None and not isinstance(provenance, Provenance):
            raise ModelError(f"provenance must be a plantwise Provenance or None; got {type(provenance).__name__}.")
        self._provenance = provenance
        self._input_delay = _delays(input_delay, m, "input_delay", self._input_names)
        self._output_delay = _delays(output_delay, p, "output_delay", self._output_names)
        if self._Ts is None and any(self._input_delay + self._output_delay):
            raise ModelError("delays are whole sample periods of a discrete-time model; this model is continuous "
                             "(Ts=None): discretize it first, then give the delays in samples.")
        self._name = name

    @classmethod
    def _trusted(
        cls, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, Ts: float | None,
        input_names: tuple[str, ...], output_names: tuple[str, ...], state_names: tuple[str, ...],
    ) -> StateSpace:
        """A model from matrices and names that plantwise built itself and knows to be consistent.

        Skips the checks of ``__init__`` (a realization made per sample, as in LQID, spent most of
        its time there); the arrays must be dense float arrays of matching shapes, not shared.
        """
        model = object.__new__(cls)
        values = {"_A": A, "_B": B, "_C": C, "_D": D, "_Ts": Ts, "_input_names": input_names,
                  "_output_names": output_names, "_state_names": state_names, "_provenance": None,
                  "_input_delay": (0,) * B.shape[1], "_output_delay": (0,) * C.shape[0]}
        for key, value in values.items():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            object.__setattr__(model, key, value)
        object.__setattr__(model, "_name", None)
        return model

    def __setattr__(self, key: str, value: Any) -> None:
        if hasattr(self, "_name"):
            raise AttributeError(
                "StateSpace models are immutable; build a new one "
                "(e.g. model.with_names(...)) instead of setting attributes."
            )
        object.__setattr__(self, key, value)

    def __getstate__(self) -> dict[str, Any]:
        return {slot: getattr(self, slot) for slot in self.__slots__}

    def __setstate__(self, state: dict[str, Any]) -> None:
        # Pickling (Dask workers, multiprocessing) must not trip the immutability guard,
        # and the matrices come back read-only as the constructor leaves them.
        state = {"_input_delay": (0,) * len(state["_input_names"]),
                 "_output_delay": (0,) * len(state["_output_names"]), **state}
        for slot in self.__slots__:
            value = state[slot]
            object.__setattr__(self, slot, _read_only(value) if slot in ("_A", "_B", "_C", "_D") else value)

    # ------------------------------------------------------------------ attributes
    @classmethod
    def static(
        cls,
        D: Any,
        Ts: float | None = 1.0,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        name: str | None = None,
    ) -> StateSpace:
        """Return a static gain ``y = D u`` (a model without states).

        Examples
        --------
        >>> StateSpace.static([[2.0, 0.0]]).n_inputs
        2
        """
        D = as_matrix(D, "D")
        return cls(
            None, np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0)), D, Ts,
            input_names, output_names, None, name,
        )

    A = property(lambda self: self._A, doc="State matrix (n, n), read-only.")
    B = property(lambda self: self._B, doc="Input matrix (n, m), read-only.")
    C = property(lambda self: self._C, doc="Output matrix (p, n), read-only.")
    D = property(lambda self: self._D, doc="Feedthrough matrix (p, m), dense, read-only.")
    Ts = property(lambda self: self._Ts, doc="Sample time in seconds; None for continuous.")
    input_names = property(lambda self: self._input_names, doc="Names of the inputs.")
    output_names = property(lambda self: self._output_names, doc="Names of the outputs.")
    state_names = property(lambda self: self._state_names, doc="Names of the states.")
    name = property(lambda self: self._name, doc="Name of the model, or None.")
    provenance = property(
        lambda self: self._provenance,
        doc="How an estimated model was obtained (method, options, data fingerprint), or None.",
    )

    @property
    def n_states(self) -> int:
        """Number of states n."""
        return self._A.shape[0]

    @property
    def n_inputs(self) -> int:
        """Number of inputs m."""
        return self._B.shape[1]

    @property
    def n_outputs(self) -> int:
        """Number of outputs p."""
        return self._C.shape[0]

    @property
    def is_discrete(self) -> bool:
        """True for a discrete-time model (``Ts`` is a number)."""
        return self._Ts is not None

    @property
    def is_sparse(self) -> bool:
        """True if ``A``, ``B``, ``C`` are stored as scipy.sparse CSR arrays."""
        return sp.issparse(self._A)

    def with_names(
        self,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        state_names: Sequence[str] | None = None,
        name: str | None = _KEEP,
    ) -> StateSpace:
        """Return a copy with new signal names; arguments left out keep their value.

        Examples
        --------
        >>> g = StateSpace([[0.5]], [[1.0]], [[1.0]]).with_names(input_names=["valve"])
        >>> g.input_names, g.output_names
        (('valve',), ('y0',))
        """
        return self._replace(
            input_names=self._input_names if input_names is None else input_names,
            output_names=self._output_names if output_names is None else output_names,
            state_names=self._state_names if state_names is None else state_names,
            name=self._name if name is _KEEP else name,
        )

    def with_provenance(self, provenance: Provenance | None) -> StateSpace:
        """Return a copy that records ``provenance`` (how the model was estimated)."""
        return self._replace(provenance=provenance)

    def _replace(self, **changes: Any) -> StateSpace:
        kwargs: dict[str, Any] = {
            "A": self._A, "B": self._B, "C": self._C, "D": self._D, "Ts": self._Ts,
            "input_names": self._input_names, "output_names": self._output_names,
            "state_names": self._state_names, "name": self._name, "provenance": self._provenance,
            "input_delay": self._input_delay, "output_delay": self._output_delay,
        }
        kwargs.update(changes)
        return StateSpace(**kwargs)

    def __repr__(self) -> str:
        def names(seq: tuple[str, ...]) -> str:
            if len(seq) > 6:
                return "(" + ", ".join(repr(s) for s in seq[:5]) + f", ... {len(seq)} names)"
            return repr(seq)

        sparse = ", sparse=True" if self.is_sparse else ""
        return (
            f"StateSpace(name={self._name!r}, n_states={self.n_states}, "
            f"n_inputs={self.n_inputs}, n_outputs={self.n_outputs}, Ts={self._Ts!r}{sparse}, "
            f"inputs={names(self._input_names)}, outputs={names(self._output_names)}{self._delay_text()})"
        )

    def _delay_text(self) -> str:
        text = ""
        if any(self._input_delay):
            text += f", input_delay={list(self._input_delay)}"
        if any(self._output_delay):
            text += f", output_delay={list(self._output_delay)}"
        return text

    # ------------------------------------------------------------------ delays
    @property
    def input_delay(self) -> np.ndarray:
        """Dead time of each input in samples (int array, shape (m,)); zeros without delays."""
        return np.array(self._input_delay, dtype=int)

    @property
    def output_delay(self) -> np.ndarray:
        """Dead time of each output in samples (int array, shape (p,)); zeros without delays."""
        return np.array(self._output_delay, dtype=int)

    @property
    def has_delay(self) -> bool:
        """Whether some input or output has a dead time."""
        return any(self._input_delay) or any(self._output_delay)

    def with_delays(self, input_delay: Any = None, output_delay: Any = None) -> StateSpace:
        """A copy with these dead times (samples; an int for all channels, or one per channel; None: none)."""
        return self._replace(input_delay=input_delay, output_delay=output_delay)

    def delay_free(self) -> StateSpace:
        """The rational part: the same A, B, C, D without the dead times."""
        return self if not self.has_delay else self._replace(input_delay=None, output_delay=None)

    def absorb_delay(self) -> StateSpace:
        """The exact delay-free realization: every dead time becomes a shift register of states.

        With the states ``[x; z; w]`` (``z``: a register of ``d_j`` states per delayed input,
        ``w``: one of ``d_i`` states per delayed output, named ``<signal>.delay1 ...``), the model's
        input-output map is unchanged sample for sample, and its poles gain a pole at 0 per
        delay sample. Sparse models stay sparse.

        Returns
        -------
        StateSpace
            The model itself when it has no delay.

        Examples
        --------
        >>> g = StateSpace([[0.5]], [[1.0]], [[1.0]], input_delay=2)
        >>> g.absorb_delay().n_states, g.absorb_delay().simulate([1.0, 0, 0, 0, 0]).ravel().tolist()
        (3, [0.0, 0.0, 0.0, 1.0, 0.5])
        """
        if not self.has_delay:
            return self
        A_aug, B_aug, C_aug, D_aug, extra = absorb_delays(
            self._A, self._B, self._C, self._D, self._input_delay, self._output_delay,
            self._input_names, self._output_names, self.is_sparse)
        return StateSpace(A_aug, B_aug, C_aug, _dense(D_aug), Ts=self._Ts, input_names=self._input_names,
                          output_names=self._output_names, state_names=[*self._state_names, *extra],
                          name=self._name, provenance=self._provenance)

    def _require_discrete(self, what: str) -> float:
        if self._Ts is None:
            raise ModelError(
                f"{what} needs a discrete-time model, but this model is continuous "
                "(Ts=None); call model.discretize(Ts) first."
            )
        return self._Ts

    def _dense_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return _dense(self._A), _dense(self._B), _dense(self._C), np.array(self._D)

    # ------------------------------------------------------------------ time domain
    def simulate(
        self, u: Any, x0: Any = None, return_states: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Simulate the discrete-time model from the input sequence ``u``.

        Parameters
        ----------
        u : array_like, shape (N, m), or (N,) when m = 1
            Input samples u[0..N-1].
        x0 : array_like, shape (n,), optional
            Initial state x[0]; zeros by default.
        return_states : bool, default False
            Also return the states.

        Returns
        -------
        y : ndarray, shape (N, p)
            Outputs y[0..N-1].
        x : ndarray, shape (N, n)
            Only if ``return_states``: the states x[0..N-1], the convention of
            ``scipy.signal.dlsim`` and ``control.forced_response``. To continue
            a simulation in chunks, start the next chunk from
            ``A @ x[-1] + B @ u[-1]``.

        Raises
        ------
        ModelError
            The model is continuous-time.
        DataError
            ``u`` or ``x0`` has the wrong shape or contains NaN/inf.

        Notes
        -----
        The recursion runs in a compiled numba kernel (a dense one, and a CSR
        one for sparse models), costing O(N (n + p)(n + m)) flops, or
        O(N nnz) for sparse models, without Python overhead per sample. The
        first call in a fresh environment compiles the kernel (about a
        second); the compiled code is cached on disk.

        Examples
        --------
        >>> g = StateSpace([[0.5]], [[1.0]], [[1.0]])
        >>> g.simulate([1.0, 0.0, 0.0]).ravel()
        array([0. , 1. , 0.5])
        """
        self._require_discrete("simulate")
        if self.has_delay:
            return self._simulate_delayed(u, x0, return_states)
        n, m = self.n_states, self.n_inputs
        u_arr = np.ascontiguousarray(as_signal(u, "u"))
        if u_arr.shape[1] != m:
            raise DataError(
                f"u has {u_arr.shape[1]} channels, but the model has {m} inputs "
                f"{list(self._input_names)}; pass an array of shape (N, {m})."
            )
        y, x = _run_kernel(
            self._A, self._B, self._C, self._D, u_arr, _initial_state(x0, n), return_states
        )
        return (y, x) if return_states else y

    def _simulate_delayed(self, u: Any, x0: Any, return_states: bool) -> Any:
        """Simulate :meth:`absorb_delay`, starting the registers at zero (the past inputs were 0)."""
        full = self.absorb_delay()
        if x0 is not None:
            x0 = np.r_[_initial_state(x0, self.n_states), np.zeros(full.n_states - self.n_states)]
        result = full.simulate(u, x0=x0, return_states=return_states)
        if return_states:
            return result[0], result[1][:, :self.n_states]
        return result

    def step(self, n_samples: int | None = None, t: Any = None) -> TimeResponse:
        """Unit step response from each input, the convention of ``control.step_response``.

        Parameters
        ----------
        n_samples : int, optional
            Number of samples N. Default: until the slowest mode has decayed
            to 1e-4 of its initial size (between 10 and 10 000 samples; 100 for
            a model that is not stable).
        t : array_like, optional
            Continuous-time models only: time grid starting at 0 with equal
            spacing. Default: ``n_samples`` (default 1000) points spanning
            the same decay horizon.

        Returns
        -------
        TimeResponse
            ``t`` (N,) and ``y`` (N, p, m), where ``y[:, i, j]`` is output
            ``i`` for ``u_j = 1`` from time 0 on (y[0] = D in discrete time).

        Notes
        -----
        A continuous-time model is sampled exactly (zero-order hold is exact
        for a step) on the grid ``t``, so ``y`` equals ``y(t_k)`` to rounding.

        Examples
        --------
        >>> g = StateSpace([[0.5]], [[1.0]], [[1.0]])
        >>> g.step(4).y[:, 0, 0]
        array([0.  , 1.  , 1.5 , 1.75])
        """
        return self._test_signal_response("step", n_samples, t, unit_area=False)

    def impulse(
        self, n_samples: int | None = None, t: Any = None, unit_area: bool = False
    ) -> TimeResponse:
        """Impulse response: Markov parameters in discrete time, C e^{At} B in continuous time.

        Parameters
        ----------
        n_samples, t
            As in :meth:`step`.
        unit_area : bool, default False
            Discrete time only. False gives the unit *pulse* response
            ``h[0] = D, h[k] = C A^{k-1} B`` (the Markov parameters, the FIR
            coefficients of system identification). True divides it by
            ``Ts``: the response to a pulse of unit area, which is what
            ``control.impulse_response`` and MATLAB's ``impulse`` return.

        Returns
        -------
        TimeResponse
            ``t`` (N,) and ``y`` (N, p, m).

        Notes
        -----
        Both are :func:`plantwise.linalg.markov.markov_parameters`: of the model
        in discrete time, and in continuous time ``y(t_k) = C e^{A t_k} B = C A_d^k B``
        (t >= 0) of the exactly sampled state matrix ``A_d``. The Dirac part ``D delta(t)``
        cannot be represented and is left out, as in ``control.impulse_response``.

        Examples
        --------
        >>> g = StateSpace([[0.5]], [[1.0]], [[1.0]], [[2.0]])
        >>> g.impulse(4).y[:, 0, 0]
        array([2.  , 1.  , 0.5 , 0.25])
        """
        return self._test_signal_response("impulse", n_samples, t, unit_area)

    def _test_signal_response(
        self, kind: str, n_samples: int | None, t: Any, unit_area: bool
    ) -> TimeResponse:
        n_samples = check_n_samples(n_samples)
        if n_samples is not None:
            check_array_size((n_samples, self.n_outputs, max(self.n_inputs, 1)),
                             f"the {kind} response of {n_samples} samples")
        if self.is_discrete:
            if t is not None:
                raise ModelError(
                    "t is for continuous-time models; a discrete model's response "
                    "is on its own sample grid, set its length with n_samples."
                )
            Ts = self._Ts
            N = n_samples if n_samples is not None else self._default_n_samples()
            times = np.arange(N) * Ts
            A, B, C, D = self._A, self._B, self._C, self._D
            scale = 1.0 / Ts if unit_area else 1.0
        else:
            if unit_area:
                raise ModelError("unit_area applies to discrete-time models only.")
            times = self._time_grid(t, n_samples)
            N = times.size
            dt = times[1] if N > 1 else 1.0
            sampled = self.discretize(dt)
            A, B, C, D = sampled._A, sampled._B, sampled._C, sampled._D
        n, m, p = self.n_states, self.n_inputs, self.n_outputs
        if kind == "impulse":
            if self.is_discrete:
                return TimeResponse(times, markov_parameters(A, B, C, D, N) * scale)
            # y(t_k) = C e^{A t_k} B = C A_d^k B: the Markov parameters h_1, h_2, ... of (A_d, B, C)
            return TimeResponse(times, markov_parameters(A, self._B, C, np.zeros((p, m)), N + 1)[1:])
        y = np.empty((N, p, m))
        u = np.ones((N, 1))
        for j in range(m):
            y_j, _ = _run_kernel(A, B[:, [j]], C, D[:, [j]], u, np.zeros(n), False)
            y[:, :, j] = y_j
        return TimeResponse(times, y)

    def _default_n_samples(self) -> int:
        return decay_samples(self.poles(), self.n_states)

    def _time_grid(self, t: Any, n_samples: int | None) -> np.ndarray:
        if t is not None:
            try:
                times = np.array(t, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                raise DataError(
                    f"t must be a 1-D array of times; got {type(t).__name__}."
                ) from None
            if times.size == 0 or not np.all(np.isfinite(times)):
                raise DataError("t must be a non-empty array of finite times.")
            if times[0] != 0.0:
                raise DataError(f"t must start at 0; got t[0] = {times[0]!r}.")
            if times.size > 1:
                steps = np.diff(times)
                dt = steps[0]
                if dt <= 0 or np.max(np.abs(steps - dt)) > 1e-9 * dt:
                    raise DataError(
                        "t must be increasing with equal spacing (e.g. np.arange(N) * dt)."
                    )
                times = np.arange(times.size) * dt
            return times
        N = n_samples if n_samples is not None else 1000
        poles = self.poles()
        if poles.size and np.max(poles.real) < 0:
            horizon = math.log(1e4) / float(np.min(-poles.real))
        else:
            nonzero = np.abs(poles[poles != 0])
            horizon = 10.0 / float(np.min(nonzero)) if nonzero.size else 10.0
        return np.linspace(0.0, horizon, N) if N > 1 else np.zeros(1)

    # ------------------------------------------------------------------ frequency domain
    def freqresp(self, omega: Any) -> FrequencyResponse:
        """Frequency response G(j omega) or G(exp(j omega Ts)).

        Parameters
        ----------
        omega : array_like, shape (F,)
            Angular frequencies in rad/s (a scalar is one frequency).

        Returns
        -------
        FrequencyResponse
            ``omega`` and ``response`` of complex, shape (F, p, m); ``covariance`` is None
            (a state-space model carries no parameter covariance).

        Raises
        ------
        NumericalError
            A frequency falls exactly on a pole (e.g. omega = 0 for an integrator).
        DataError
            ``omega`` is not a finite real 1-D array.

        Notes
        -----
        ``A`` is reduced once to complex Schur form ``A = Z T Z^H`` (unitary
        ``Z``, upper-triangular ``T``), then for every frequency
        ``G = (C Z)(zI - T)^{-1}(Z^H B) + D`` is a triangular back substitution,
        done for all frequencies at once: O(n^3 + F n^2 m) flops. This is
        Laub's Hessenberg method [1]_ with the Schur instead of the
        Hessenberg form; both use only unitary transformations, so the result
        is as accurate as solving ``(zI - A) X = B`` for each frequency, while
        an eigendecomposition of a non-normal ``A`` would not be. Sparse models
        with more than 300 states use one sparse LU of ``zI - A`` per frequency.

        References
        ----------
        .. [1] A. J. Laub, "Efficient multivariable frequency response
           computations", IEEE Trans. Automatic Control 26(2), 1981.

        Examples
        --------
        >>> g = StateSpace([[0.5]], [[0.5]], [[1.0]])
        >>> g.freqresp([0.0]).response[:, 0, 0]
        array([1.+0.j])
        """
        w = as_frequencies(omega)
        points = 1j * w if self._Ts is None else np.exp(1j * w * self._Ts)
        response = self._evaluate(points, w)
        if self.has_delay:  # exactly e^{-j w Ts (d_out + d_in)} per channel
            total = np.add.outer(self.output_delay, self.input_delay)
            response = response * np.exp(-1j * np.multiply.outer(w * self._Ts, total))
        return FrequencyResponse(w, response)

    def _evaluate(self, points: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """Transfer matrix at complex ``points`` (F,) -> (F, p, m)."""
        n, m, p = self.n_states, self.n_inputs, self.n_outputs
        F = points.size
        D = np.broadcast_to(self._D, (F, p, m)).astype(complex)
        if n == 0:
            return D
        if self.is_sparse and n > _SPARSE_FREQRESP_MIN_STATES:
            out = np.empty((F, p, m), dtype=complex)
            A = sp.csc_array(self._A, dtype=complex)
            B = _dense(self._B).astype(complex)
            I = sp.eye_array(n, dtype=complex, format="csc")
            for f, z in enumerate(points):
                try:
                    X = spla.splu(z * I - A).solve(B)
                except RuntimeError:
                    raise NumericalError(
                        f"frequency omega = {float(omega[f])!r} rad/s is a pole of the model; "
                        "leave that frequency out."
                    ) from None
                out[f] = self._C @ X
            return out + D
        A, B, C, _ = self._dense_matrices()
        T, Z = la.schur(A, output="complex")
        ZB = Z.conj().T @ B
        CZ = C @ Z
        pivots = points[:, None] - np.diag(T)[None, :]
        singular = np.argwhere(pivots == 0)
        if singular.size:
            raise NumericalError(
                f"frequency omega = {float(omega[singular[0, 0]])!r} rad/s is a pole of the model "
                "(e.g. omega = 0 for an integrator); leave that frequency out."
            )
        # Row i of (zI - T) X = Z^H B: (z - T_ii) X_i - sum_{j>i} T_ij X_j = (Z^H B)_i. X is kept
        # state-major, (n, F, m), so each row's sum over j is one matrix-vector product over all
        # frequencies and inputs at once.
        X = np.empty((n, F, m), dtype=complex)
        for i in range(n - 1, -1, -1):
            rhs = ZB[i][None, :] + np.tensordot(T[i, i + 1 :], X[i + 1 :], axes=1)
            X[i] = rhs / pivots[:, i, None]
        return (CZ @ X.reshape(n, F * m)).reshape(p, F, m).transpose(1, 0, 2) + D

    # ------------------------------------------------------------------ structure
    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A`` (complex, in LAPACK order).

        A sparse ``A`` is converted to dense (O(n^3)); for the few dominant
        poles of a very large model use ``scipy.sparse.linalg.eigs``.

        Examples
        --------
        >>> StateSpace([[0.5, 1.0], [0.0, 0.2]], [[0.0], [1.0]], [[1.0, 0.0]]).poles()
        array([0.5+0.j, 0.2+0.j])
        """
        if self.n_states == 0:
            return np.zeros(0, dtype=complex)
        return eigenvalues(_dense(self._A))

    def zeros(self, tol: float | None = None) -> np.ndarray:
        """Invariant zeros: finite values where the system matrix loses rank.

        The system matrix (Rosenbrock pencil) is
        ``S(lambda) = [[A - lambda I, B], [C, D]]``; the zeros are the finite
        ``lambda`` where the rank of ``S`` drops below its normal rank. They
        include the transmission zeros and, for non-minimal models, the
        decoupling zeros.

        Parameters
        ----------
        tol : float, optional
            Absolute rank-decision tolerance for the compressions. Default
            ``(n + p) (n + m) eps ||S||_F`` as in SLICOT ``AB08ND``.

        Returns
        -------
        ndarray of complex

        Notes
        -----
        Follows Emami-Naeini and Van Dooren [1]_, for square and non-square
        models alike. A row compression of ``D`` and a column compression of
        the remaining rows of ``C`` (both by SVD, i.e. orthogonal) show which
        state directions the zero directions cannot use; removing them gives a
        smaller system with the same zeros (the rank of ``S`` drops exactly
        where the rank of the reduced pencil does). Repeating until ``D`` has
        full row rank, and then on the dual system until it has full column
        rank, leaves an invertible ``D_f``. One more orthogonal column
        compression of ``[C_f D_f]`` gives a regular pencil ``A_f - lambda E_f``
        whose generalized eigenvalues (QZ) are the zeros. All steps are
        orthogonal transformations, so it is backward stable, and unlike the
        QZ of the full pencil (python-control without slycot) no infinite
        eigenvalue has to be told apart from a large finite zero.
        python-control 0.10.2 without slycot only handles square models.

        References
        ----------
        .. [1] A. Emami-Naeini and P. Van Dooren, "Computation of zeros of
           linear multivariable systems", Automatica 18(4):415-430, 1982.

        Examples
        --------
        >>> # G(z) = (z - 0.5) / ((z - 0.9)(z - 0.2)) in observable form
        >>> g = StateSpace([[1.1, 1.0], [-0.18, 0.0]], [[1.0], [-0.5]], [[1.0, 0.0]])
        >>> g.zeros().round(12)
        array([0.5+0.j])
        """
        if self.n_states == 0:
            return np.zeros(0, dtype=complex)
        A, B, C, D = self._dense_matrices()
        if tol is None:
            # SLICOT AB08ND's default, relative to the whole system matrix
            # (as its SVLMAX): entries that are zero in exact arithmetic come
            # out at rounding level after the orthogonal compressions.
            S = np.block([[A, B], [C, D]])
            tol = S.shape[0] * S.shape[1] * _EPS * float(np.linalg.norm(S))
        elif not (isinstance(tol, numbers.Real) and tol >= 0):
            raise ModelError(f"tol must be a non-negative number; got {tol!r}.")
        A, B, C, D = _reduce_to_full_row_rank_d(A, B, C, D, tol)
        At, Ct, Bt, Dt = _reduce_to_full_row_rank_d(A.T, C.T, B.T, D.T, tol)
        A, B, C, D = At.T, Bt.T, Ct.T, Dt.T
        n = A.shape[0]
        if n == 0:
            return np.zeros(0, dtype=complex)
        if D.shape[0] == 0:
            return eigenvalues(A)
        # Orthogonal W with [C D] W = [0, D_f]: null space of [C D] first.
        _, _, Vh = la.svd(np.hstack([C, D]))
        r = D.shape[0]
        W = np.hstack([Vh[r:].T, Vh[:r].T])
        A_f = (np.hstack([A, B]) @ W)[:, :n]
        E_f = W[:n, :n]
        alpha, beta = la.eigvals(A_f, E_f, homogeneous_eigvals=True)
        finite = np.abs(beta) > _INFINITE_EIG_RATIO * np.abs(alpha)
        return (alpha[finite] / beta[finite]).astype(complex)

    def is_stable(self, margin: float = 0.0) -> bool:
        """True if every pole is inside the stability region, with a margin.

        Parameters
        ----------
        margin : float, default 0.0
            Discrete time: require spectral radius ``< 1 - margin``
            (0 <= margin < 1). Continuous time: require every
            ``Re(pole) < -margin`` (margin >= 0).

        Returns
        -------
        bool
            By :func:`plantwise.linalg.stability.is_stable`: a pole within rounding
            (``1000 eps ||A||_1``) of the boundary counts as on it.

        Examples
        --------
        >>> g = StateSpace([[0.95]], [[1.0]], [[1.0]])
        >>> g.is_stable(), g.is_stable(margin=0.1)
        (True, False)
        """
        return _stability.is_stable(self._A, discrete=self.is_discrete, margin=margin)

    def dcgain(self) -> np.ndarray:
        """Steady-state gain: ``C (I - A)^{-1} B + D`` or ``-C A^{-1} B + D``.

        Returns
        -------
        ndarray, shape (p, m)

        Raises
        ------
        StabilityError
            The model has a pole at z = 1 (discrete) or s = 0 (continuous),
            e.g. an integrator, so the gain is infinite.

        Examples
        --------
        >>> StateSpace([[-2.0]], [[1.0]], [[4.0]], Ts=None).dcgain()
        array([[2.]])
        """
        if self.n_states == 0:
            return np.array(self._D)
        where = "z = 1" if self.is_discrete else "s = 0"
        message = (
            f"the model has a pole at {where} (an integrator), so its steady-state gain "
            "is infinite; stabilize it (e.g. close a level/pressure loop) or use "
            "freqresp at a small nonzero frequency."
        )
        n = self.n_states
        if self.is_sparse:
            M = (sp.eye_array(n, format="csc") - self._A) if self.is_discrete else -self._A
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("error", spla.MatrixRankWarning)
                    X = spla.splu(sp.csc_array(M)).solve(_dense(self._B))
            except (RuntimeError, spla.MatrixRankWarning):
                raise StabilityError(message) from None
            return self._C @ X + self._D
        A, B, C, D = self._dense_matrices()
        M = np.eye(n) - A if self.is_discrete else -A
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", la.LinAlgWarning)
                X = la.solve(M, B)
        except (la.LinAlgError, la.LinAlgWarning):
            raise StabilityError(message) from None
        return C @ X + D

    # ------------------------------------------------------------------ transformations
    def discretize(self, Ts: float, method: str = "zoh") -> StateSpace:
        """Sample a continuous-time model with sample time ``Ts``.

        Parameters
        ----------
        Ts : float
            Sample time in seconds (> 0).
        method : {"zoh", "foh", "tustin"}, default "zoh"
            Zero-order hold (exact for piecewise-constant inputs), first-order
            hold (exact for piecewise-linear inputs), or the bilinear (Tustin)
            approximation.

        Returns
        -------
        StateSpace
            Discrete-time model with the same names.

        Notes
        -----
        ZOH: ``expm([[A, B], [0, 0]] Ts) = [[A_d, B_d], [0, I]]``, one matrix
        exponential (scaling and squaring with Pade approximation), the same
        as ``scipy.signal.cont2discrete`` and ``control.sample_system``.
        "foh" and "tustin" call ``scipy.signal.cont2discrete`` ("foh",
        "bilinear"). A sparse model is discretized densely (``A_d`` is dense
        in general) and the result is dense.

        Examples
        --------
        >>> g = StateSpace([[-1.0]], [[1.0]], [[1.0]], Ts=None).discretize(0.1)
        >>> g.A.round(6), g.B.round(6)
        (array([[0.904837]]), array([[0.095163]]))
        """
        if self._Ts is not None:
            raise ModelError(
                f"discretize needs a continuous-time model; this one is already discrete "
                f"(Ts={self._Ts})."
            )
        Ts = _as_model_error(check_sample_time, Ts)
        A, B, C, D = self._dense_matrices()
        n, m = self.n_states, self.n_inputs
        if method == "zoh":
            M = np.zeros((n + m, n + m))
            M[:n, :n] = A * Ts
            M[:n, n:] = B * Ts
            E = la.expm(M)
            Ad, Bd, Cd, Dd = E[:n, :n], E[:n, n:], C, D
        elif method in ("foh", "tustin"):
            scipy_method = "bilinear" if method == "tustin" else "foh"
            Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, D), Ts, method=scipy_method)
        else:
            raise ModelError(f"method must be 'zoh', 'foh' or 'tustin'; got {method!r}.")
        return self._replace(A=Ad, B=Bd, C=Cd, D=Dd, Ts=Ts)

    def similarity_transform(
        self,
        T: Any,
        timescale: float = 1.0,
        inverse: bool = False,
        state_names: Sequence[str] | None = None,
    ) -> StateSpace:
        """Change state coordinates, as ``control.similarity_transform``.

        Parameters
        ----------
        T : array_like, shape (n, n)
            Invertible matrix. With ``inverse=False`` (default, python-control's
            convention) the new state is ``z = T x``:
            ``A_z = T A T^{-1}``, ``B_z = T B``, ``C_z = C T^{-1}``.
            With ``inverse=True`` the old state is ``x = T z``:
            ``A_z = T^{-1} A T``, ``B_z = T^{-1} B``, ``C_z = C T``.
        timescale : float, default 1.0
            Continuous time only: new time unit ``tau = timescale * t``, which
            divides ``A_z`` and ``B_z`` by ``timescale``.
        inverse : bool, default False
            See ``T``.
        state_names : sequence of str, optional
            Names of the new states; default ``x0, x1, ...`` (the old names
            describe the old coordinates).

        Raises
        ------
        NumericalError
            ``T`` is singular or too ill-conditioned to invert.
        ModelError
            ``T`` has the wrong shape, or ``timescale`` is given for a discrete model.

        Notes
        -----
        ``D`` and the transfer function are unchanged. The result is dense.

        Examples
        --------
        >>> g = StateSpace([[0.5, 0.0], [0.0, 0.2]], [[1.0], [1.0]], [[1.0, 1.0]])
        >>> h = g.similarity_transform([[0.0, 1.0], [1.0, 0.0]])
        >>> np.diag(h.A)
        array([0.2, 0.5])
        """
        n = self.n_states
        T_arr = as_matrix(T, "T", (n, n))
        if not isinstance(timescale, numbers.Real) or not (
            math.isfinite(timescale) and timescale > 0
        ):
            raise ModelError(f"timescale must be a positive number; got {timescale!r}.")
        if self.is_discrete and timescale != 1.0:
            raise ModelError(
                "timescale rescales continuous time only; a discrete-time model keeps "
                "its sample grid (resample the data instead)."
            )
        if n and np.linalg.cond(T_arr) * _EPS * n > 1.0:
            raise NumericalError(
                "T is singular or numerically singular (condition number "
                f"{np.linalg.cond(T_arr):.3g}); a similarity transform needs an invertible T."
            )
        A, B, C, D = self._dense_matrices()
        if n == 0:
            return self._replace(state_names=state_names)
        lu = la.lu_factor(T_arr)
        if inverse:
            A_z = la.lu_solve(lu, A @ T_arr) / timescale
            B_z = la.lu_solve(lu, B) / timescale
            C_z = C @ T_arr
        else:
            # X T^{-1} = (T^{-T} X^T)^T
            A_z = la.lu_solve(lu, (T_arr @ A).T, trans=1).T / timescale
            B_z = T_arr @ B / timescale
            C_z = la.lu_solve(lu, C.T, trans=1).T
        return self._replace(A=A_z, B=B_z, C=C_z, D=D, state_names=state_names)

    # ------------------------------------------------------------------ interconnection
    def series(self, other: StateSpace) -> StateSpace:
        """``self`` followed by ``other``: ``series(self, other) = other * self``."""
        return series(self, other)

    def parallel(self, other: StateSpace) -> StateSpace:
        """Sum of the outputs of ``self`` and ``other`` for a shared input."""
        return parallel(self, other)

    def feedback(self, other: Any = None, sign: float = -1) -> StateSpace:
        """Feedback loop of ``self`` with ``other`` in the return path; see :func:`feedback`."""
        return feedback(self, other, sign)

    def __mul__(self, other: Any) -> StateSpace:
        if isinstance(other, StateSpace):
            return series(other, self)
        gain = _gain_model(other, self, side="input")
        if gain is None:
            return NotImplemented
        return series(gain, self)

    def __rmul__(self, other: Any) -> StateSpace:
        if isinstance(other, numbers.Number) and not isinstance(other, bool):
            # A scalar commutes; scaling B and D (not C) is python-control's realization.
            return self * other
        gain = _gain_model(other, self, side="output")
        if gain is None:
            return NotImplemented
        return series(self, gain)

    def __add__(self, other: Any) -> StateSpace:
        if isinstance(other, StateSpace):
            return parallel(self, other)
        gain = _gain_model(other, self, side="sum")
        if gain is None:
            return NotImplemented
        return parallel(self, gain)

    def __radd__(self, other: Any) -> StateSpace:
        gain = _gain_model(other, self, side="sum")
        if gain is None:
            return NotImplemented
        return parallel(gain, self)

    def __neg__(self) -> StateSpace:
        return self._replace(C=-self._C, D=-self._D)

    def __sub__(self, other: Any) -> StateSpace:
        if isinstance(other, StateSpace):
            return parallel(self, -other)
        gain = _gain_model(other, self, side="sum")
        if gain is None:
            return NotImplemented
        return parallel(self, -gain)

    def __rsub__(self, other: Any) -> StateSpace:
        gain = _gain_model(other, self, side="sum")
        if gain is None:
            return NotImplemented
        return parallel(gain, -self)

    # ------------------------------------------------------------------ interoperability
    def to_control(self) -> Any:
        """Return a ``control.StateSpace`` (dt = Ts, or 0 for continuous) with the same names.

        Raises
        ------
        MissingDependencyError
            python-control is not installed (``pip install 'plantwise[control]'``).

        Examples
        --------
        >>> sys = StateSpace([[0.5]], [[1.0]], [[1.0]], Ts=0.1, name="g").to_control()
        >>> sys.dt, sys.input_labels, sys.name
        (0.1, ['u0'], 'g')
        """
        control = import_optional("control", "control")
        if self.has_delay:  # python-control has no discrete delays: they become states
            return self.absorb_delay().to_control()
        A, B, C, D = self._dense_matrices()
        kwargs: dict[str, Any] = {
            "inputs": list(self._input_names),
            "outputs": list(self._output_names),
            "states": list(self._state_names),
        }
        if self._name is not None:
            kwargs["name"] = self._name
        return control.ss(A, B, C, D, 0 if self._Ts is None else self._Ts, **kwargs)

    @classmethod
    def from_control(cls, sys: Any) -> StateSpace:
        """Build from a python-control LTI system (state space or transfer function).

        Names are taken from the system's labels; python-control's generated
        system names (``sys[3]``) are dropped. ``dt = 0`` means continuous time.

        Raises
        ------
        ModelError
            ``sys`` is not a python-control LTI system, or its time base is
            unspecified (``dt=True`` or ``None``).
        MissingDependencyError
            python-control is not installed.

        Examples
        --------
        >>> import control
        >>> g = StateSpace.from_control(control.ss([[0.5]], [[1]], [[1]], [[0]], 0.1))
        >>> g.Ts, g.state_names
        (0.1, ('x[0]',))
        """
        control = import_optional("control", "control")
        if not isinstance(sys, control.StateSpace):
            if not isinstance(sys, control.LTI):
                raise ModelError(
                    f"from_control expects a python-control LTI system; got {type(sys).__name__}."
                )
            sys = control.ss(sys)
        dt = sys.dt
        if dt is None or dt is True:
            raise ModelError(
                f"the python-control system has an unspecified time base (dt={dt!r}); "
                "set sys.dt to the sample time, or 0 for continuous time."
            )
        name = sys.name if sys.name and not _CONTROL_DEFAULT_NAME.match(sys.name) else None
        return cls(
            sys.A, sys.B, sys.C, sys.D, None if dt == 0 else float(dt),
            input_names=sys.input_labels, output_names=sys.output_labels,
            state_names=sys.state_labels, name=name,
        )

    def to_scipy(self) -> signal.StateSpace:
        """Return a ``scipy.signal.StateSpace`` (``dlti`` with ``dt=Ts`` if discrete).

        SciPy objects carry no names.

        Examples
        --------
        >>> StateSpace([[0.5]], [[1.0]], [[1.0]], Ts=0.1).to_scipy().dt
        0.1
        """
        if self.has_delay:  # SciPy has no delays: they become states
            return self.absorb_delay().to_scipy()
        A, B, C, D = self._dense_matrices()
        if self._Ts is None:
            return signal.StateSpace(A, B, C, D)
        return signal.StateSpace(A, B, C, D, dt=self._Ts)

    @classmethod
    def from_scipy(
        cls,
        sys: Any,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        state_names: Sequence[str] | None = None,
        name: str | None = None,
    ) -> StateSpace:
        """Build from a ``scipy.signal`` ``lti``/``dlti`` (any representation).

        Raises
        ------
        ModelError
            ``sys`` is not a scipy LTI system, or it is a ``dlti`` with
            unspecified sample time (``dt=True``).

        Examples
        --------
        >>> import scipy.signal as signal
        >>> StateSpace.from_scipy(signal.dlti([1.0], [1.0, -0.5], dt=0.2)).poles()
        array([0.5+0.j])
        """
        if not isinstance(sys, (signal.lti, signal.dlti)):
            raise ModelError(
                f"from_scipy expects a scipy.signal lti or dlti system; got {type(sys).__name__}."
            )
        ss = sys if isinstance(sys, signal.StateSpace) else sys.to_ss()
        dt = getattr(ss, "dt", None)
        if dt is True:
            raise ModelError(
                "the scipy dlti has an unspecified sample time (dt=True); "
                "create it with dt=<sample time in seconds>."
            )
        return cls(
            ss.A, ss.B, ss.C, ss.D, None if dt is None else float(dt),
            input_names, output_names, state_names, name,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe description (lists, floats, strings); see :meth:`from_dict`.

        Sparse matrices are stored as CSR triplets. Floats survive a
        ``json.dumps``/``json.loads`` round trip exactly.

        Examples
        --------
        >>> import json
        >>> g = StateSpace([[0.5]], [[1.0]], [[1.0]], name="g")
        >>> StateSpace.from_dict(json.loads(json.dumps(g.to_dict()))).name
        'g'
        """
        return {
            "kind": "StateSpace",
            "format_version": _DICT_FORMAT_VERSION,
            "A": _matrix_to_json(self._A),
            "B": _matrix_to_json(self._B),
            "C": _matrix_to_json(self._C),
            "D": _matrix_to_json(self._D),
            "Ts": self._Ts,
            "input_names": list(self._input_names),
            "output_names": list(self._output_names),
            "state_names": list(self._state_names),
            "name": self._name,
            "provenance": None if self._provenance is None else self._provenance.to_dict(),
            **({"input_delay": list(self._input_delay), "output_delay": list(self._output_delay)}
               if self.has_delay else {}),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StateSpace:
        """Rebuild a model written by :meth:`to_dict`.

        Raises
        ------
        ModelError
            The mapping is not a StateSpace description or a field is missing.
        """
        if not isinstance(data, Mapping) or data.get("kind") != "StateSpace":
            raise ModelError(
                "from_dict expects the output of StateSpace.to_dict() (kind='StateSpace')."
            )
        if data.get("format_version") != _DICT_FORMAT_VERSION:
            raise ModelError(
                f"unsupported StateSpace format_version {data.get('format_version')!r}; "
                f"this plantwise reads version {_DICT_FORMAT_VERSION}."
            )
        missing = [k for k in ("A", "B", "C", "D", "Ts") if k not in data]
        if missing:
            raise ModelError(f"StateSpace description lacks the fields {missing}.")
        return cls(
            *(_matrix_from_json(data[k], k) for k in ("A", "B", "C", "D")),
            Ts=data["Ts"],
            input_names=data.get("input_names"),
            output_names=data.get("output_names"),
            state_names=data.get("state_names"),
            name=data.get("name"),
            provenance=None if data.get("provenance") is None else Provenance.from_dict(data["provenance"]),
            input_delay=data.get("input_delay"),
            output_delay=data.get("output_delay"),
        )


def _initial_state(x0: Any, n: int) -> np.ndarray:
    """``x0`` as n finite reals (zeros for None); DataError otherwise."""
    if x0 is None:
        return np.zeros(n)
    try:
        if np.iscomplexobj(x0):
            raise TypeError
        x_init = np.array(x0, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise DataError(f"x0 must be {n} real numbers (the initial state); got {x0!r}.") from None
    if x_init.shape != (n,):
        raise DataError(f"x0 has {x_init.size} entries, but the model has {n} states.")
    if not np.all(np.isfinite(x_init)):
        raise DataError("x0 contains NaN or inf.")
    return x_init


def _delays(value: Any, count: int, what: str, names: tuple[str, ...]) -> tuple[int, ...]:
    """Dead times per channel as a tuple of ints >= 0 (a scalar for all; None for none)."""
    if value is None:
        return (0,) * count
    arr = np.asarray(value)
    if arr.ndim == 0:
        arr = np.full(count, arr)
    if arr.shape != (count,) or arr.dtype.kind not in "iuf" or arr.dtype == bool:
        raise ModelError(f"{what} must be one integer or {count} (one per channel {list(names)}); got {value!r}.")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr != np.round(arr)):
        raise ModelError(f"{what} must be whole numbers of samples >= 0; got {value!r}.")
    if np.any(arr > 10**6):
        raise ModelError(f"{what} of {int(arr.max())} samples: a delay of more than 10^6 samples would become "
                         "as many states; resample the data at a longer sample time.")
    return tuple(int(v) for v in arr)


def _delay_line(delays: Sequence[int], names: Sequence[str]
                ) -> tuple[sp.csr_array, sp.csr_array, sp.csr_array, sp.csr_array, list[str]]:
    """Shift registers delaying each channel k by delays[k] samples, as sparse matrices.

    Returns (A, B, S, T, names): register states r(t+1) = A r + B v; the delayed channels are
    S r + T v (S picks each register's last state, T passes the undelayed channels).
    """
    count, total = len(delays), int(sum(delays))
    a_rows, a_cols, b_rows, b_cols, s_rows, s_cols, state_names, pos = [], [], [], [], [], [], [], 0
    for k, d in enumerate(delays):
        if d == 0:
            continue
        b_rows.append(pos)
        b_cols.append(k)
        a_rows += list(range(pos + 1, pos + d))
        a_cols += list(range(pos, pos + d - 1))
        s_rows.append(k)
        s_cols.append(pos + d - 1)
        state_names += [f"{names[k]}.delay{i + 1}" for i in range(d)]
        pos += d

    def ones(rows: list[int], cols: list[int], shape: tuple[int, int]) -> sp.csr_array:
        return sp.csr_array((np.ones(len(rows)), (rows, cols)), shape=shape)

    passed = [k for k, d in enumerate(delays) if d == 0]
    return (ones(a_rows, a_cols, (total, total)), ones(b_rows, b_cols, (total, count)),
            ones(s_rows, s_cols, (count, total)), ones(passed, passed, (count, count)), state_names)


def absorb_delays(A: Any, B: Any, C: Any, D: Any, input_delay: Sequence[int], output_delay: Sequence[int],
                  input_names: Sequence[str], output_names: Sequence[str], sparse: bool
                  ) -> tuple[Any, Any, Any, Any, list[str]]:
    """Matrices of the delay-free realization of (A, B, C, D) with per-channel dead times.

    The states are ``[x; z; w]``: ``x`` the model's own, ``z`` a shift register per delayed input
    (``z_1(t+1) = u_j(t)``, the delayed input is its last state), ``w`` one per delayed output fed
    by the undelayed output ``C x + D u_delayed``. With ``S_z``/``S_u`` (and ``T_w``/``T_o``) the
    selections of the delayed and passed channels::

        A_aug = [[A, B S_z, 0], [0, A_z, 0], [B_w C, B_w D S_z, A_w]]
        B_aug = [[B S_u], [B_z], [B_w D S_u]]
        C_aug = [T_o C, T_o D S_z, T_w]        D_aug = T_o D S_u

    Returns (A, B, C, D, names of the added states); sparse (CSR) when ``sparse``, else dense.
    Used by :meth:`StateSpace.absorb_delay` and by the plant assembly, which absorbs the dead
    times of all its submodels at once behind their own states.
    """
    n = A.shape[0]
    Az, Bz, Sz, Su, z_names = _delay_line(input_delay, input_names)
    Aw, Bw, Tw, To, w_names = _delay_line(output_delay, output_names)
    nz, nw = Az.shape[0], Aw.shape[0]
    B_, C_, D_ = (sp.csr_array(M) for M in (B, C, D))
    DSz, DSu = D_ @ Sz, D_ @ Su
    zeros = sp.csr_array
    A_aug = _block([[A, B_ @ Sz, zeros((n, nw))], [zeros((nz, n)), Az, zeros((nz, nw))],
                    [Bw @ C_, Bw @ DSz, Aw]], sparse)
    B_aug = _block([[B_ @ Su], [Bz], [Bw @ DSu]], sparse)
    C_aug = _block([[To @ C_, To @ DSz, Tw]], sparse)
    D_aug = To @ DSu
    return A_aug, B_aug, C_aug, (sp.csr_array(D_aug) if sparse else D_aug.toarray()), z_names + w_names


# ---------------------------------------------------------------------- kernels glue
def _run_kernel(
    A: Any, B: Any, C: Any, D: np.ndarray, u: np.ndarray, x0: np.ndarray, store: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Run the compiled simulation; returns (y (N, p), states (N, n) or (0, n))."""
    # numba is imported on first simulation only: it adds ~0.5 s to import time.
    from plantwise.linalg import _simkernels

    n = x0.shape[0]
    x_out = np.empty((u.shape[0] if store else 0, n))
    D = np.ascontiguousarray(D, dtype=float)
    if sp.issparse(A):
        A, B, C = (sp.csr_array(M) for M in (A, B, C))
        parts = []
        for M in (A, B, C):
            parts += [M.data, M.indices.astype(np.int64), M.indptr.astype(np.int64)]
        y, _ = _simkernels.simulate_csr(*parts, D, u, x0, x_out)
    else:
        At, Bt, Ct, Dt = (np.ascontiguousarray(np.asarray(M, dtype=float).T) for M in (A, B, C, D))
        y, _ = _simkernels.simulate_dense(At, Bt, Ct, Dt, u, x0, x_out)
    return y, x_out


# ---------------------------------------------------------------------- zeros
def _reduce_to_full_row_rank_d(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Emami-Naeini/Van Dooren reduction: same zeros, ``D`` of full row rank.

    Row-compress D by U (SVD): U^T [C D] = [[C1, D1], [C2, 0]] with D1 of
    full row rank. Column-compress C2 by V: C2 V = [0, C22], C22 of full
    column rank mu. In a zero direction C22 x2 = 0 forces x2 = 0, so the
    rows of x2's equation, A21 x1 + B2 u = 0, join the outputs and x2 leaves:
    (A11, B1, [C11; A21], [D1; B2]). The kernel dimension of the system
    matrix is unchanged for every lambda, hence so are the zeros.
    """
    while True:
        n, p = A.shape[0], C.shape[0]
        if p == 0:
            return A, B, C, D
        if D.size:
            U, s, _ = la.svd(D)
            rho = int(np.sum(s > tol))
        else:
            U, rho = np.eye(p), 0
        if rho == p:
            return A, B, C, D
        Cu, Du = U.T @ C, U.T @ D
        C1, C2, D1 = Cu[:rho], Cu[rho:], Du[:rho]
        if n == 0:
            return A, B, C1, D1
        _, s2, V2h = la.svd(C2)
        mu = int(np.sum(s2 > tol))
        if mu == 0:
            # Rows [0 0] of the pencil carry no information.
            return A, B, C1, D1
        V = np.hstack([V2h[mu:].T, V2h[:mu].T])
        Av, Bv, C1v = V.T @ A @ V, V.T @ B, C1 @ V
        k = n - mu
        A, B, C, D = (
            Av[:k, :k],
            Bv[:k],
            np.vstack([C1v[:, :k], Av[k:, :k]]),
            np.vstack([D1, Bv[k:]]),
        )


# ---------------------------------------------------------------------- interconnection
def _check_model(sys: Any, what: str) -> StateSpace:
    """``sys`` as a delay-free StateSpace: an interconnection carries dead times as states."""
    if not isinstance(sys, StateSpace):
        raise ModelError(f"{what} must be a plantwise StateSpace; got {type(sys).__name__}.")
    return sys.absorb_delay()


def _common_ts(sys1: StateSpace, sys2: StateSpace) -> float | None:
    """Sample time of an interconnection; a static gain fits any time base."""
    Ts1, Ts2 = sys1.Ts, sys2.Ts
    if Ts1 == Ts2 or sys2.n_states == 0:
        return Ts1
    if sys1.n_states == 0:
        return Ts2
    if Ts1 is not None and Ts2 is not None and math.isclose(Ts1, Ts2, rel_tol=1e-9):
        return Ts1
    if Ts1 is None or Ts2 is None:
        Ts = Ts1 if Ts2 is None else Ts2
        raise ModelError(
            "cannot connect a continuous-time model with a discrete-time one "
            f"(Ts={Ts}); discretize the continuous one first with .discretize({Ts})."
        )
    raise ModelError(
        f"cannot connect models with different sample times Ts={Ts1} and Ts={Ts2}; "
        "resample one of them to a common Ts."
    )


def _merged_state_names(*systems: StateSpace) -> tuple[str, ...] | None:
    """Concatenate state names; prefix with model names where they collide."""
    names = [s for sys in systems for s in sys.state_names]
    if len(set(names)) == len(names):
        return tuple(names)
    labels = [sys.name or f"sys{i + 1}" for i, sys in enumerate(systems)]
    prefixed = [f"{label}.{s}" for sys, label in zip(systems, labels) for s in sys.state_names]
    if len(set(prefixed)) == len(prefixed):
        return tuple(prefixed)
    return None


def _block(rows: list[list[Any]], sparse: bool) -> Any:
    if sparse:
        return sp.csr_array(sp.block_array(
            [[sp.csr_array(M) for M in row] for row in rows], format="csr"
        ))
    return np.block([[_dense(M) for M in row] for row in rows])


def _mul(X: Any, Y: Any, sparse: bool) -> Any:
    """Matrix product that stays sparse for sparse models (dense @ sparse is dense)."""
    if sparse:
        return sp.csr_array(X) @ sp.csr_array(Y)
    return _dense(X) @ _dense(Y)


def _zeros(shape: tuple[int, int], sparse: bool) -> Any:
    return sp.csr_array(shape) if sparse else np.zeros(shape)


def _gain_model(value: Any, sys: StateSpace, side: str) -> StateSpace | None:
    """Static gain for ``model * k``, ``k * model``, ``model + k``; None if not a gain."""
    if isinstance(value, numbers.Number) and not isinstance(value, bool):
        k = float(value)
        size = {"input": sys.n_inputs, "output": sys.n_outputs}.get(side)
        K = k * np.eye(size) if size is not None else np.full((sys.n_outputs, sys.n_inputs), k)
    elif isinstance(value, (np.ndarray, list, tuple)):
        K = as_matrix(value, "gain")
    else:
        return None
    return StateSpace.static(K, Ts=sys.Ts)


def series(sys1: StateSpace, sys2: StateSpace) -> StateSpace:
    """Series connection: ``u -> sys1 -> sys2 -> y``, i.e. ``sys2 * sys1``.

    The argument order and the state order ``[x1; x2]`` are those of
    ``control.series``:
    ``A = [[A1, 0], [B2 C1, A2]]``, ``B = [B1; B2 D1]``,
    ``C = [D2 C1, C2]``, ``D = D2 D1``.

    Parameters
    ----------
    sys1, sys2 : StateSpace
        ``sys1.n_outputs`` must equal ``sys2.n_inputs``.

    Returns
    -------
    StateSpace
        Inputs of ``sys1``, outputs of ``sys2``, states of both (prefixed
        with the model names, or ``sys1.``/``sys2.``, where names collide).
        Sparse if either model is sparse.

    Raises
    ------
    ModelError
        Sizes do not match, or sample times differ (a static gain fits any).

    Examples
    --------
    >>> from plantwise.models import StateSpace, series
    >>> g = StateSpace([[0.5]], [[1.0]], [[1.0]])
    >>> series(g, 2.0 * g).dcgain()
    array([[8.]])
    """
    sys1, sys2 = _check_model(sys1, "sys1"), _check_model(sys2, "sys2")
    if sys1.n_outputs != sys2.n_inputs:
        raise ModelError(
            f"series: sys1 has {sys1.n_outputs} outputs but sys2 has {sys2.n_inputs} inputs; "
            "they must match."
        )
    Ts = _common_ts(sys1, sys2)
    sparse = sys1.is_sparse or sys2.is_sparse
    n1, n2 = sys1.n_states, sys2.n_states
    A = _block(
        [[sys1.A, _zeros((n1, n2), sparse)], [_mul(sys2.B, sys1.C, sparse), sys2.A]], sparse
    )
    B = _block([[sys1.B], [_mul(sys2.B, sys1.D, sparse)]], sparse)
    C = _block([[_mul(sys2.D, sys1.C, sparse), sys2.C]], sparse)
    D = sys2.D @ sys1.D
    return StateSpace(
        A, B, C, D, Ts, sys1.input_names, sys2.output_names, _merged_state_names(sys1, sys2)
    )


def parallel(sys1: StateSpace, sys2: StateSpace) -> StateSpace:
    """Parallel connection: shared input, summed outputs (``sys1 + sys2``).

    States ``[x1; x2]``: ``A = diag(A1, A2)``, ``B = [B1; B2]``,
    ``C = [C1, C2]``, ``D = D1 + D2``, as ``control.parallel``.

    Parameters
    ----------
    sys1, sys2 : StateSpace
        Models with the same numbers of inputs and outputs.

    Returns
    -------
    StateSpace
        Input and output names of ``sys1``; sparse if either model is sparse.

    Raises
    ------
    ModelError
        Input or output counts differ, or sample times differ.

    Examples
    --------
    >>> from plantwise.models import StateSpace, parallel
    >>> g = StateSpace([[0.5]], [[1.0]], [[1.0]])
    >>> parallel(g, g).dcgain()
    array([[4.]])
    """
    sys1, sys2 = _check_model(sys1, "sys1"), _check_model(sys2, "sys2")
    if (sys1.n_inputs, sys1.n_outputs) != (sys2.n_inputs, sys2.n_outputs):
        raise ModelError(
            f"parallel: sys1 has {sys1.n_inputs} inputs/{sys1.n_outputs} outputs, sys2 has "
            f"{sys2.n_inputs}/{sys2.n_outputs}; they must match."
        )
    Ts = _common_ts(sys1, sys2)
    sparse = sys1.is_sparse or sys2.is_sparse
    n1, n2 = sys1.n_states, sys2.n_states
    A = _block([[sys1.A, _zeros((n1, n2), sparse)], [_zeros((n2, n1), sparse), sys2.A]], sparse)
    B = _block([[sys1.B], [sys2.B]], sparse)
    C = _block([[sys1.C, sys2.C]], sparse)
    D = sys1.D + sys2.D
    return StateSpace(
        A, B, C, D, Ts, sys1.input_names, sys1.output_names, _merged_state_names(sys1, sys2)
    )


def feedback(sys1: StateSpace, sys2: Any = None, sign: float = -1) -> StateSpace:
    """Feedback loop: ``y = sys1(u + sign * sys2(y))``, as ``control.feedback``.

    Parameters
    ----------
    sys1 : StateSpace
        Forward path, m inputs and p outputs.
    sys2 : StateSpace, number, array or None
        Return path (p inputs, m outputs). ``None`` is unity feedback (the
        identity, needs m = p); a number k means ``k I``; an array is a static gain.
    sign : float, default -1
        Gain of the return path; -1 is negative feedback.

    Returns
    -------
    StateSpace
        Inputs and outputs of ``sys1``; states ``[x1; x2]``. With
        ``E = (I - sign D2 D1)^{-1}`` and ``e = E (u + sign (D2 C1 x1 + C2 x2))``
        the input to ``sys1``, the loop is
        ``x1+ = A1 x1 + B1 e``, ``x2+ = A2 x2 + B2 (C1 x1 + D1 e)``,
        ``y = C1 x1 + D1 e``.

    Raises
    ------
    AlgebraicLoopError
        ``I - sign D2 D1`` is singular: the loop has no unique solution.
    ModelError
        Sizes or sample times do not match.

    Examples
    --------
    >>> from plantwise.models import StateSpace, feedback
    >>> g = StateSpace([[0.5]], [[1.0]], [[1.0]])
    >>> feedback(g).poles()
    array([-0.5+0.j])
    """
    sys1 = _check_model(sys1, "sys1")
    if sys2 is None:
        if sys1.n_inputs != sys1.n_outputs:
            raise ModelError(
                f"unity feedback needs as many outputs as inputs; sys1 has {sys1.n_outputs} "
                f"outputs and {sys1.n_inputs} inputs. Pass a return path sys2."
            )
        sys2 = StateSpace.static(np.eye(sys1.n_inputs), Ts=sys1.Ts)
    elif not isinstance(sys2, StateSpace):
        if isinstance(sys2, numbers.Number) and not isinstance(sys2, bool):
            if sys1.n_inputs != sys1.n_outputs:
                raise ModelError(
                    "a scalar return path k means k*I and needs as many outputs as inputs; "
                    "pass an (m, p) gain array instead."
                )
            sys2 = StateSpace.static(float(sys2) * np.eye(sys1.n_inputs), Ts=sys1.Ts)
        else:
            sys2 = StateSpace.static(as_matrix(sys2, "sys2"), Ts=sys1.Ts)
    if not isinstance(sign, numbers.Real) or not math.isfinite(sign):
        raise ModelError(f"sign must be a finite real number; got {sign!r}.")
    if sys2.n_inputs != sys1.n_outputs or sys2.n_outputs != sys1.n_inputs:
        raise ModelError(
            f"feedback: sys1 is {sys1.n_outputs}x{sys1.n_inputs} (outputs x inputs), so sys2 "
            f"must be {sys1.n_inputs}x{sys1.n_outputs}; got {sys2.n_outputs}x{sys2.n_inputs}."
        )
    Ts = _common_ts(sys1, sys2)
    sparse = sys1.is_sparse or sys2.is_sparse
    m = sys1.n_inputs
    D1, D2 = sys1.D, sys2.D
    F = np.eye(m) - sign * D2 @ D1
    if m and np.linalg.cond(F) * _EPS > 1.0:
        raise AlgebraicLoopError(
            "feedback: I - sign * D2 @ D1 is singular, so the loop through the "
            "feedthrough terms (an algebraic loop) has no unique solution; add a delay "
            "or change the direct feedthrough."
        )
    # e = Eu u + Ex1 x1 + Ex2 x2, with E = F^{-1} applied by solves.
    Eu = la.solve(F, np.eye(m)) if m else np.zeros((0, 0))
    C1, C2, B1, B2 = sys1.C, sys2.C, sys1.B, sys2.B
    Ex1 = _mul(sign * (Eu @ D2), C1, sparse)  # (m, n1)
    Ex2 = _mul(sign * Eu, C2, sparse)  # (m, n2)
    Cy1 = C1 + _mul(D1, Ex1, sparse)  # y = Cy1 x1 + Cy2 x2 + Dy u
    Cy2 = _mul(D1, Ex2, sparse)
    A = _block(
        [
            [sys1.A + _mul(B1, Ex1, sparse), _mul(B1, Ex2, sparse)],
            [_mul(B2, Cy1, sparse), sys2.A + _mul(B2, Cy2, sparse)],
        ],
        sparse,
    )
    D = D1 @ Eu
    B = _block([[_mul(B1, Eu, sparse)], [_mul(B2, D, sparse)]], sparse)
    C = _block([[Cy1, Cy2]], sparse)
    return StateSpace(
        A, B, C, D, Ts, sys1.input_names, sys1.output_names, _merged_state_names(sys1, sys2)
    )
