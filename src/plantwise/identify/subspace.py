"""Subspace identification: PO-MOESP, N4SID and CVA from one core (seed Sec. 2.5).

The three methods differ only in the weights W1, W2 of the unifying theorem of
Van Overschee & De Moor (1996, Sec. 4.3): the SVD of W1 O_i W2, with the oblique
projection O_i = Y_f /_{U_f} W_p of the future outputs along the future inputs
onto the past data W_p = [U_p; Y_p].

Every projection needs only inner products of data rows. The stacked
block-Hankel matrix H (block rows z(k) = [u(k); y(k)], k = 0..2i-1) factors as
H / sqrt(j) = L Q with Q orthonormal, so a data row is a row of L in the
coordinates Q, and inner products of data rows are inner products of rows of
L. Three ways to get L, one algorithm after it:

- ``method="hankel"``: the explicit Hankel matrix and its LQ factorization, the
  seed's "standard MOESP" (memory O((m+l) i N)); the reference for tests.
- ``method="gram"``: the parsimonious path of seed Sec. 2.5: the Gram H H^T
  from lagged correlations in one pass (:func:`plantwise.linalg.hankel_gram`),
  then its Cholesky factor (memory O(((m+l) i)^2), independent of N). If the
  Gram is not numerically positive definite it falls back to TSQR, with a warning.
- ``method="tsqr"``: a streaming TSQR of Hankel chunks (:func:`plantwise.linalg.hankel_r_factor`),
  which does not square the condition number.

After L: the weighted SVD, the order, A and C by shift invariance of the
extended observability matrix, B and D by least squares on the small factors
(Verhaegen 1994: U_2^T T = U_2^T H_i, T the U_f part of the regression of Y_f on
[U_f; W_p]), and the Kalman gain from the residuals of the state sequences X_i, X_{i+1}
(Van Overschee & De Moor 1996, Sec. 4.3.4, "robust" algorithm; the Riccati step is
:func:`plantwise.linalg.kalman.kalman_gain`), all on matrices of size O((m+l) i).
For in-memory data, B and D are then refined by the regression of
:func:`plantwise.linalg.regression.fixed_pair_regression` (``input_estimate``).

References
----------
P. Van Overschee and B. De Moor, *Subspace Identification for Linear Systems*, Kluwer, 1996.
M. Verhaegen, "Identification of the deterministic part of MIMO state space models
given in innovations form from input-output data", Automatica 30(1), 1994.
J. M. Maciejowski, "Guaranteed stability with subspace methods", Systems & Control
Letters 26, 1995 (the ``stable=True`` option).
D. Bauer, "Order estimation for subspace methods", Automatica 37(10), 2001 (SVC).
"""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import linalg

from plantwise.data import IOData, as_iodata
from plantwise.data.diagnose import largest_sample
from plantwise.errors import (
    DataError,
    ExcitationError,
    InsufficientDataError,
    ModelError,
    NumericalError,
    PlantwiseWarning,
    StabilityError,
)
from plantwise.identify.estimate import make_estimate, state_space_figures
from plantwise.identify.registry import register_estimator
from plantwise.linalg import Execution, as_execution
from plantwise.linalg.kalman import kalman_gain, predict_one_step
from plantwise.linalg.regression import fixed_pair_regression
from plantwise.linalg.stability import eigenvalues
from plantwise.models import StateSpace
from plantwise.models.estimate import Estimate, NoiseDescription, ParameterCovariance
from plantwise.validation import check_order

__all__ = ["SubspaceEstimate", "InputEstimate", "subspace_id", "moesp", "n4sid", "cva", "subid", "select_order",
           "input_regression"]

_WEIGHTINGS = ("moesp", "n4sid", "cva", "subid")
_METHODS = ("gram", "tsqr", "hankel")
_RANK_TOL = 1e-10
_REGRESSION_LIMIT = 5e7


@dataclass(frozen=True, eq=False, repr=False)
class SubspaceEstimate(Estimate):
    """A subspace estimate: the model, its stochastic part and the order evidence.

    An :class:`plantwise.models.Estimate` whose ``model`` is the deterministic part
    (A, B, C, D), ``noise`` the Kalman gain K and innovation covariance of the innovations
    form ``x+ = A x + B u + K e, y = C x + D u + e`` (empty with ``stochastic=False``), and
    ``covariance`` that of [vec(B); vec(D)] (names ``B[x1,u]``, ``D[y,u]``) conditional on
    A, C and K when B and D come from the predictor-form regression
    (:func:`input_regression`), None otherwise. The uncertainty of A and C is not included:
    the asymptotic covariance of subspace estimates of A, C is not computed here.

    Attributes
    ----------
    singular_values : ndarray
        Singular values of the weighted projection (order evidence).
    order, horizon : int
        Model order n and number i of block rows.
    weighting : str
        ``"moesp"``, ``"n4sid"`` or ``"cva"``.
    compression : str
        How the data were compressed: ``"gram"``, ``"tsqr"`` or ``"hankel"``.
    observability : ndarray (l i, n)
        The estimated extended observability matrix Gamma_i.

    All of them live in :attr:`diagnostics` (with ``canonical_correlations`` where computed).
    """

    @property
    def singular_values(self) -> np.ndarray:
        """Singular values of the weighted projection."""
        return self.diagnostics["singular_values"]

    @property
    def order(self) -> int:
        """Model order n."""
        return self.diagnostics["order"]

    @property
    def horizon(self) -> int:
        """Number i of block rows of the past and of the future."""
        return self.diagnostics["horizon"]

    @property
    def weighting(self) -> str:
        """``"moesp"``, ``"n4sid"`` or ``"cva"``."""
        return self.diagnostics["weighting"]

    @property
    def compression(self) -> str:
        """``"gram"``, ``"tsqr"`` or ``"hankel"``."""
        return self.diagnostics["compression"]

    @property
    def observability(self) -> np.ndarray:
        """The extended observability matrix Gamma_i (l i, n)."""
        return self.diagnostics["observability"]

    def innovations_form(self) -> StateSpace:
        """The model with the innovations as extra inputs ``e@<output>`` (B_e = K, D_e = I).

        Returns
        -------
        StateSpace
            Inputs ``[u, e]``, the same outputs, states and provenance.
        """
        if self.K is None:
            raise ModelError("this estimate has no Kalman gain; run with stochastic=True.")
        m = self.model
        l = m.n_outputs
        return StateSpace(
            m.A, np.hstack([np.asarray(m.B), self.K]), m.C, np.hstack([m.D, np.eye(l)]), Ts=m.Ts,
            input_names=list(m.input_names) + [f"e@{y}" for y in m.output_names],
            output_names=m.output_names, state_names=m.state_names, provenance=m.provenance,
        )

    def predict(self, data: IOData, horizon: int | None = 1) -> np.ndarray:
        """One-step-ahead prediction with the Kalman predictor, or simulation.

        Parameters
        ----------
        data : IOData
            Inputs and outputs (one experiment).
        horizon : 1 or None
            1: the one-step prediction from a zero state; None: simulation from the inputs.

        Returns
        -------
        ndarray (N, l)
            The predicted outputs.
        """
        u, y = data.u, data.y
        if horizon is None:
            return self.model.simulate(u)
        if horizon != 1:
            raise ModelError("only one-step prediction (horizon=1) or simulation (None) is available here.")
        if self.K is None:
            raise ModelError("one-step prediction needs the Kalman gain; run with stochastic=True.")
        m = self.model
        return predict_one_step(m.A, m.B, m.C, m.D, self.K, u, y)

    def plot_singular_values(self, ax: Any = None) -> Any:
        """Bar plot of the singular values (log scale) with the chosen order marked.

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Where to draw; the current axes by default.

        Returns
        -------
        matplotlib Axes
        """
        import matplotlib.pyplot as plt

        ax = plt.gca() if ax is None else ax
        k = np.arange(1, self.singular_values.size + 1)
        ax.semilogy(k, self.singular_values, "o-")
        ax.axvline(self.order + 0.5, color="tab:red", ls="--", label=f"order {self.order}")
        ax.set_xlabel("index")
        ax.set_ylabel("singular value")
        ax.set_title(f"{self.weighting.upper()} singular values, horizon {self.horizon}")
        ax.legend()
        return ax


# ----------------------------------------------------------------- data -> L
def _experiments(data: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    if not isinstance(data, IOData):
        raise DataError("method='hankel' needs in-memory data (IOData or (y, u)); use 'gram' or 'tsqr' for sources.")
    if data.n_inputs == 0:
        raise DataError("subspace identification here needs inputs; the data are a time series.")
    return [(exp.u, exp.y) for exp in data.experiments]


def _coefficients(data: Any, horizon: int, method: str, execution: Execution) -> tuple[Any, ...]:
    """Return (L, j, m, l, input names, output names): L L^T = H H^T / j in time-block row order."""
    if method == "hankel":
        from plantwise.linalg.hankel import hankel_lq_factor

        experiments = _experiments(data)
        m, l = experiments[0][0].shape[1], experiments[0][1].shape[1]
        _check_lengths([u.shape[0] for u, _ in experiments], horizon, m + l)
        L, j = hankel_lq_factor(experiments, horizon)
        return L / np.sqrt(j), j, m, l, data.input_names, data.output_names
    from plantwise.data.sources import as_chunk_source
    from plantwise.linalg import hankel_gram, hankel_r_factor

    source = as_chunk_source(data)
    m, l = source.n_inputs, source.n_outputs
    if m == 0:
        raise DataError("subspace identification here needs inputs; the data are a time series.")
    names = (source.input_names, source.output_names)
    if method == "gram":
        res = hankel_gram(source, horizon, execution=execution)
        j = res.n_columns
        _check_columns(j, horizon, m + l)
        check_finite_gram(res.gram, data)
        try:
            return linalg.cholesky(res.gram / j, lower=True), j, m, l, *names
        except linalg.LinAlgError:
            warnings.warn(
                "the Gram of the Hankel data is not numerically positive definite (poorly excited or "
                "collinear data); falling back to the streaming TSQR, which is stable but reads the data again.",
                PlantwiseWarning,
                stacklevel=3,
            )
    R, j = hankel_r_factor(source, horizon, execution=execution)
    _check_columns(j, horizon, m + l)
    check_finite_gram(R, data)
    return R.T / np.sqrt(j), j, m, l, *names


def check_finite_gram(factor: np.ndarray, data: Any) -> None:
    """NumericalError when the Gram or R factor overflowed, naming the channel and sample if the data are in memory."""
    if np.all(np.isfinite(factor)):
        return
    peak = largest_sample(data) if isinstance(data, IOData) else ""
    where = f" The largest sample is {peak}." if peak else ""
    raise NumericalError(
        "the products of the data overflow double precision (the Hankel Gram holds inf or NaN): a sample of "
        f"magnitude above about 1e150, such as an outlier.{where} Remove or clip it, or scale the signal."
    )


def _check_lengths(lengths: list[int], horizon: int, q: int) -> None:
    short = [k for k, n in enumerate(lengths) if n < 2 * horizon]
    if short:
        raise InsufficientDataError(
            f"experiments {short} are shorter than 2 * horizon = {2 * horizon} samples; "
            "use a shorter horizon or longer records."
        )
    _check_columns(sum(n - 2 * horizon + 1 for n in lengths), horizon, q)


def _check_columns(j: int, horizon: int, q: int) -> None:
    if j < 2 * horizon * q:
        raise InsufficientDataError(
            f"{j} Hankel columns for {2 * horizon * q} rows (horizon {horizon}, {q} channels): the data "
            f"must have at least {2 * horizon * q + 2 * horizon - 1} samples; shorten the horizon or use more data."
        )


# ---------------------------------------------------------- row-space algebra
def _orth_rows(X: np.ndarray, what: str) -> np.ndarray:
    """Orthonormal basis (as rows) of the row space of X; ExcitationError if X is rank deficient."""
    q, r = linalg.qr(X.T, mode="economic")
    d = np.abs(np.diag(r))
    if d.size and d.min() <= _RANK_TOL * max(d.max(), np.finfo(float).tiny):
        raise ExcitationError(
            f"the {what} rows are rank deficient: the input is not persistently exciting of order "
            "2 * horizon (constant or collinear inputs, or too little excitation). Excite every input "
            "(e.g. a PRBS), remove redundant inputs or shorten the horizon."
        )
    return q.T


def _perp(X: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Rows of X with their components in the row space spanned by ``basis`` removed."""
    return X - (X @ basis.T) @ basis


def _oblique(Y: np.ndarray, W: np.ndarray, u_basis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Y /_U W and F with Y /_U W = F W, where ``u_basis`` spans U (Van Overschee & De Moor, Sec. 1.4)."""
    Yp, Wp = _perp(Y, u_basis), _perp(W, u_basis)
    F = linalg.lstsq(Wp @ Wp.T, Wp @ Yp.T)[0].T
    return F @ W, F


def _inv_sqrt_psd(M: np.ndarray, collinear: str | None) -> tuple[np.ndarray, np.ndarray]:
    """``M^(-1/2)`` and ``M^(1/2)`` on the eigenvalues above the rank tolerance (pseudo-inverse weights).

    ``collinear`` opens the warning given when eigenvalues are dropped (None: none is given, for
    weights that only order the evidence).
    """
    w, V = linalg.eigh((M + M.T) / 2)
    keep = w > _RANK_TOL * max(w.max(initial=0.0), np.finfo(float).tiny)
    if not keep.all() and collinear is not None:
        warnings.warn(
            f"{collinear} ({int(keep.sum())} of {w.size} directions above the relative tolerance {_RANK_TOL:g}); "
            "the weight is a pseudo-inverse on those directions (as in Van Overschee & De Moor's robust algorithm).",
            PlantwiseWarning,
            stacklevel=3,
        )
    V = V[:, keep]
    return (V / np.sqrt(w[keep])) @ V.T, (V * np.sqrt(w[keep])) @ V.T


@dataclass
class _Rows:
    """Coefficient rows of the Hankel data, by time block and signal."""

    L: np.ndarray
    m: int
    l: int
    horizon: int
    n_columns: int

    def take(self, kind: str, first: int, last: int) -> np.ndarray:
        q = self.m + self.l
        offset, width = (0, self.m) if kind == "u" else (self.m, self.l)
        idx = [k * q + offset + c for k in range(first, last) for c in range(width)]
        return self.L[idx]


def select_order(singular_values: np.ndarray, n_columns: int, n_inputs: int, n_outputs: int, max_order: int,
                 criterion: str = "svc") -> int:
    """Choose the model order from singular values (seed Sec. 2.5; Bauer 2001).

    Parameters
    ----------
    singular_values : array_like
        ``"svc"``: the canonical correlations between the future outputs and the past (the
        CVA singular values, in [0, 1]); ``"gap"``: any singular values, largest first.
    n_columns : int
        Number N of Hankel columns (the sample size of the penalty).
    n_inputs, n_outputs : int
        m and l.
    max_order : int
        Largest admissible order.
    criterion : {"svc", "gap"}
        ``"svc"`` (default): Bauer's (2001) criterion s_{n+1}^2 + d(n) log(N) / N with
        d(n) = n (2 l + m); ``"gap"``: the largest drop log(s_k / s_{k+1}).

    Returns
    -------
    int
        The order, 1 <= n <= max_order.

    Raises
    ------
    ModelError
        An unknown criterion.
    """
    s = np.asarray(singular_values, dtype=float)
    if criterion == "gap":
        s = s[: max_order + 1]
        ratios = np.log(np.maximum(s[:-1], 1e-300)) - np.log(np.maximum(s[1:], 1e-300))
        return int(np.argmax(ratios[:max_order]) + 1)
    if criterion == "svc":
        n = np.arange(1, max_order + 1)
        s_next = np.r_[s, np.zeros(max_order + 1)][1 : max_order + 1]
        cost = s_next**2 + n * (2 * n_outputs + n_inputs) * np.log(n_columns) / n_columns
        return int(n[np.argmin(cost)])
    raise ModelError(f"order criterion must be 'svc' or 'gap'; got {criterion!r}.")


# ------------------------------------------------------------------- the core
def subspace_id(
    data: Any,
    order: int | None = None,
    *,
    horizon: int = 20,
    weighting: str = "moesp",
    method: str = "gram",
    stable: bool = False,
    feedthrough: bool = True,
    stochastic: bool = True,
    order_criterion: str | None = None,
    input_estimate: str = "auto",
    execution: Execution | None = None,
) -> SubspaceEstimate:
    """Identify a state-space model by a subspace method (seed Sec. 2.5).

    Parameters
    ----------
    data : IOData, tuple (y, u), or a chunk source
        Input/output data; multi-experiment data are combined without false
        samples across the joins. Chunk sources (:func:`plantwise.data.as_chunk_source`:
        memmaps, Parquet, HDF5, Zarr) work with ``method="gram"`` and ``"tsqr"``.
    order : int, optional
        Model order n (1 <= n < l * horizon); chosen from the singular values if omitted.
    horizon : int, default 20
        Number i of block rows of the past and of the future.
    weighting : {"moesp", "n4sid", "cva", "subid"}
        W1 = I, W2 = Pi_perp(U_f) (PO-MOESP); W1 = W2 = I (N4SID);
        W1 = (Y_f Pi_perp Y_f^T)^-1/2, W2 = Pi_perp (CVA); "subid": the book's robust
        combined algorithm (Van Overschee & De Moor 1996, Fig. 4.8; :mod:`plantwise.identify.robust`):
        the MOESP weights, A and C from the state sequences, B and D from the structure of
        their regression on U_f, every inverse rank revealing (no ExcitationError on
        ill-conditioned data, a warning where a row space is truncated).
    method : {"gram", "tsqr", "hankel"}
        How the data are compressed to L (see the module notes).
    stable : bool
        Enforce a stable A (Maciejowski 1995: shift equation padded with zeros); off by default,
        and an unstable estimate raises a warning.
    feedthrough : bool
        Estimate D; False fixes D = 0.
    stochastic : bool
        Also estimate the Kalman gain K and the innovation covariance.
    order_criterion : {"svc", "gap"}, optional
        How to choose the order when it is not given (:func:`select_order`); "svc"
        (default) uses the canonical correlations whatever the weighting, and falls back to
        "gap" when none of them drops below 0.99 within the admissible orders.
    input_estimate : {"auto", "moesp", "regression"}
        How B and D are found once A and C are known. "moesp": least squares on the small
        factors, U_2^T T = U_2^T H_i (no further pass over the data); "regression": least
        squares of the measured outputs on the simulated responses to each entry of B, D
        and the initial state of every experiment (seed Sec. 2.5.1 step 5; robust to
        colored inputs and orders below the truth, costs O(N l n (m + 1)) memory).
        "auto" uses the regression for in-memory data of moderate size (below 5e7
        regressor entries) when it is well posed, the small factors otherwise. With
        ``weighting="subid"``, "auto" and "moesp" keep the book's B and D (eq. 4.62). With the
        Kalman gain (``stochastic=True``) the regression is on the predictor form and gives
        the covariance of B and D.
    execution : Execution, optional
        Chunk size, Dask client/scheduler/local cluster and progress bar of the Gram/TSQR
        pass (:class:`plantwise.linalg.Execution`).

    Returns
    -------
    SubspaceEstimate
        ``model`` (StateSpace), ``noise`` (K, innovation covariance), ``covariance`` of
        [vec(B); vec(D)] or None, ``diagnostics`` (singular values, order, horizon,
        weighting, compression, observability, canonical correlations) and ``provenance``.
        The loss and fit are those of the one-step Kalman predictor's residuals (of the
        simulation errors without K) from a zero initial state on in-memory data. A chunk
        source is read once only, so there they come from the pass itself: the residuals of
        block row i of the state-sequence model, Y_i - C X_i - D U_i (the Kalman-filter states
        X_i from the past, Van Overschee & De Moor 1996, Sec. 4.3.4), over the j Hankel columns
        (``n_samples = j``), the fit relative to the outputs' uncentred mean square. The
        parameter count for FPE/AIC is
        n (m + 2 l) + l m with K (n (m + l) + l m without; no l m without feedthrough).

    Raises
    ------
    InsufficientDataError
        Too few samples for the horizon.
    ExcitationError
        The inputs are not persistently exciting of order 2 * horizon.
    ModelError
        The order is not below l * horizon, or an unknown option.
    DataError
        NaN or inf in the data, or a time series without inputs.

    Notes
    -----
    Cost for ``method="gram"``: one pass of O(N (m+l)^2 i) flops and
    O(((m+l) i)^2) memory, then O(((m+l) i)^3) for everything after.
    See Van Overschee & De Moor (1996), Sec. 4.3 (the unifying theorem) and seed Sec. 2.5.

    Examples
    --------
    >>> import numpy as np
    >>> from plantwise.data import IOData
    >>> from plantwise.identify import moesp
    >>> from plantwise.models import StateSpace
    >>> true = StateSpace([[0.9, 0.2], [0.0, 0.7]], [[0.0], [1.0]], [[1.0, 0.0]])
    >>> u = np.random.default_rng(0).standard_normal((2000, 1))
    >>> fit = moesp(IOData(true.simulate(u), u), order=2, horizon=5, method="hankel")
    >>> np.round(np.sort(fit.model.poles().real), 6)
    array([0.7, 0.9])
    """
    if weighting not in _WEIGHTINGS:
        raise ModelError(f"weighting must be one of {_WEIGHTINGS}; got {weighting!r}.")
    if method not in _METHODS:
        raise ModelError(f"method must be one of {_METHODS}; got {method!r}.")
    if input_estimate not in ("auto", "moesp", "regression"):
        raise ModelError(f"input_estimate must be 'auto', 'moesp' or 'regression'; got {input_estimate!r}.")
    execution = as_execution(execution)
    i = check_order(horizon, "horizon", 1)
    if isinstance(data, tuple):
        data = as_iodata(data)
    L, j, m, l, input_names, output_names = _coefficients(data, i, method, execution)
    options = {"order": order, "horizon": i, "weighting": weighting, "method": method, "stable": stable,
               "feedthrough": feedthrough, "stochastic": stochastic, "order_criterion": order_criterion,
               "input_estimate": input_estimate}
    if order is not None:
        order = check_order(order, "order", 1)
        if order >= l * i:
            raise ModelError(
                f"order {order} must be below l * horizon = {l * i} (outputs x horizon); "
                f"use a horizon of at least {order // l + 1}."
            )
    rows = _Rows(L, m, l, i, j)
    if weighting == "subid":
        if stable:
            raise ModelError("stable=True is not available with weighting='subid'; use 'moesp' or 'n4sid'.")
        return _subid(data, rows, order, order_criterion, feedthrough, stochastic, input_estimate, options,
                      (input_names, output_names))
    Uf, Up, Yp, Yf = rows.take("u", i, 2 * i), rows.take("u", 0, i), rows.take("y", 0, i), rows.take("y", i, 2 * i)
    Wp = np.vstack([Up, Yp])
    uf_basis = _orth_rows(Uf, "future input")
    _orth_rows(np.vstack([Uf, Up]), "input")
    O, F = _oblique(Yf, Wp, uf_basis)
    W1_inv = None
    orthogonal = F @ _perp(Wp, uf_basis)  # O_i Pi_perp(U_f)
    canonical = None
    if weighting == "cva" or (order is None and order_criterion != "gap"):
        Yf_perp = _perp(Yf, uf_basis)
        W1, W1_inv = _inv_sqrt_psd(Yf_perp @ Yf_perp.T, None if weighting != "cva" else (
            "the future outputs are (nearly) collinear once the future inputs are removed, so is the CVA weight "
            "(Y_f Pi_perp Y_f^T)^-1/2 (noise-free or nearly noise-free outputs do this)"))
        canonical = np.minimum(linalg.svd(W1 @ orthogonal, compute_uv=False), 1.0)
    weighted = {"n4sid": O, "moesp": orthogonal, "cva": None if W1_inv is None else W1 @ orthogonal}[weighting]
    if weighting != "cva":
        W1_inv = None
    U, s, _ = linalg.svd(weighted, full_matrices=False)
    _require_dynamics(s, Yf)
    n = _order(order, order_criterion, s, canonical, j, m, l, i)
    Gamma = U[:, :n] * np.sqrt(s[:n])
    if W1_inv is not None:
        Gamma = W1_inv @ Gamma
    if stochastic and i < 2:
        raise ModelError("the Kalman gain needs horizon >= 2; use a longer horizon or stochastic=False.")
    if weighting != "moesp" and not stable and i >= 2:
        # N4SID and CVA as their authors define them: A, C, B, D and K from the state sequences
        # (Van Overschee & De Moor 1994; Larimore 1990), here by the robust combined steps.
        from plantwise.identify import robust

        A, B, C, D, K, noise, _ = robust.robust_combined(rows, Gamma, feedthrough, stochastic)
    else:
        A, C = _shift_invariance(Gamma, l, stable)
        # PO-MOESP (Verhaegen 1994): the U_f part of the regression of Y_f on [U_f; W_p]; with W_p in
        # the regressors the states X_f (a function of the past) do not leak into T through colored inputs.
        joint = np.vstack([Uf, Wp])
        T = linalg.lstsq(joint @ joint.T, joint @ Yf.T)[0].T[:, : Uf.shape[0]]
        B, D = _input_matrices(A, C, Gamma, T, m, l, i, feedthrough)
        K = noise = None
        if stochastic:
            K, noise = _kalman_gain(rows, A, B, C, D, Gamma, O, i)
    options.update(order=n, order_criterion=order_criterion)
    return _estimate(data, rows, (A, B, C, D), K, noise, input_estimate, options, (input_names, output_names),
                     {"singular_values": s, "observability": Gamma, "canonical_correlations": canonical}, O)


def _require_dynamics(s: np.ndarray, Yf: np.ndarray) -> None:
    """ExcitationError when the weighted projection is zero next to the future outputs (nothing to identify)."""
    if not s.size or not np.all(np.isfinite(s)) or s[0] <= _RANK_TOL * max(float(np.linalg.norm(Yf)),
                                                                           np.finfo(float).tiny):
        raise ExcitationError(
            "the past explains nothing of the future outputs beyond the future inputs: there are no dynamics to "
            "identify in these data (constant, static or vanishingly small signals, or inputs without excitation); "
            "detrend, scale and excite the inputs."
        )


def _order(order: int | None, criterion: str | None, s: np.ndarray, canonical: np.ndarray | None, j: int, m: int,
           l: int, i: int) -> int:
    """The given order, or the one chosen from the singular values (see :func:`select_order`)."""
    if order is not None:
        return order
    max_order = min(l * i - 1, s.size - 1)
    if max_order < 1:
        raise ModelError(
            f"the order cannot be chosen with horizon {i} and {l} output(s): l * horizon - 1 = {l * i - 1} leaves no "
            "order to choose from; use a horizon of at least 2, or give the order."
        )
    criterion = criterion or ("svc" if canonical is not None else "gap")
    if criterion == "svc" and canonical[min(max_order, canonical.size - 1)] > 0.99:
        # No canonical correlation falls off within the admissible orders (horizon short for the
        # dynamics): SVC would be decided by its penalty alone, so take the largest gap instead.
        criterion = "gap"
    return select_order(s if criterion == "gap" else canonical, j, m, l, max_order, criterion)


def _subid(data: Any, rows: _Rows, order: int | None, order_criterion: str | None, feedthrough: bool,
           stochastic: bool, input_estimate: str, options: dict[str, Any],
           names: tuple[Any, Any]) -> SubspaceEstimate:
    """The robust combined algorithm (Van Overschee & De Moor 1996, Fig. 4.8; :mod:`plantwise.identify.robust`)."""
    from plantwise.identify import robust

    i, l = rows.horizon, rows.l
    if i < 2:
        raise ModelError("weighting='subid' needs horizon >= 2 (Gamma_{i-1} must have rows).")
    Yf = rows.take("y", i, 2 * i)
    weighted = robust.oblique_perp(Yf, np.vstack([rows.take("u", 0, i), rows.take("y", 0, i)]),
                                   rows.take("u", i, 2 * i))
    U, s, _ = linalg.svd(weighted, full_matrices=False)
    _require_dynamics(s, Yf)
    canonical = None
    if order is None and order_criterion != "gap":
        canonical = robust.canonical_correlations(Yf, rows.take("u", i, 2 * i), weighted)
    n = _order(order, order_criterion, s, canonical, rows.n_columns, rows.m, l, i)
    Gamma = U[:, :n] * np.sqrt(s[:n])
    A, B, C, D, K, noise, output_residuals = robust.robust_combined(rows, Gamma, feedthrough, stochastic)
    options.update(order=n, order_criterion=order_criterion)
    return _estimate(data, rows, (A, B, C, D), K, noise, input_estimate if input_estimate == "regression" else "book",
                     options, names, {"singular_values": s, "observability": Gamma,
                                      "canonical_correlations": canonical}, _residual_figures(rows, output_residuals))


def _estimate(data: Any, rows: _Rows, matrices: tuple[np.ndarray, ...], K: np.ndarray | None,
              noise: np.ndarray | None, input_estimate: str, options: dict[str, Any], names: tuple[Any, Any],
              evidence: dict[str, Any], pass_figures: np.ndarray | dict[str, Any]) -> SubspaceEstimate:
    """The SubspaceEstimate of (A, B, C, D, K): B and D refitted by regression where asked, fit figures.

    ``pass_figures``: for a chunk source (read once), the figures from the pass, or the oblique
    projection O_i they are computed from (:func:`_pass_figures`).
    """
    A, B, C, D = matrices
    m, l, i, j = rows.m, rows.l, rows.horizon, rows.n_columns
    n, feedthrough, weighting = A.shape[0], options["feedthrough"], options["weighting"]
    input_cov = None
    if input_estimate in ("auto", "regression") and isinstance(data, IOData):
        size = data.n_samples * l * (n * (m + l + data.n_experiments) + l * m)
        if input_estimate == "regression" or size <= _REGRESSION_LIMIT:
            try:
                est = input_regression(data, A, C, K=K, feedthrough=feedthrough)
                B, D, input_cov = est.B, est.D, est.covariance
            except StabilityError:
                if input_estimate == "regression":
                    raise
    radius = float(np.max(np.abs(eigenvalues(A)))) if n else 0.0
    if not options["stable"] and radius >= 1.0:
        warnings.warn(
            f"the estimated A is unstable (spectral radius {radius:.4g}); "
            "check the order and horizon, or pass stable=True to enforce stability.",
            PlantwiseWarning,
            stacklevel=3,
        )
    Ts = data.Ts if isinstance(data, IOData) else 1.0
    model = StateSpace(A, B, C, D, Ts=Ts, input_names=names[0], output_names=names[1])
    covariance = None
    if input_cov is not None:
        labels = [f"B[{x},{u}]" for u in model.input_names for x in model.state_names]
        if feedthrough:
            labels += [f"D[{y},{u}]" for u in model.input_names for y in model.output_names]
        covariance = ParameterCovariance((input_cov + input_cov.T) / 2, labels)
    diagnostics = {"singular_values": evidence["singular_values"], "order": n, "horizon": i, "weighting": weighting,
                   "compression": options["method"], "observability": evidence["observability"], "n_columns": j}
    if evidence["canonical_correlations"] is not None:
        diagnostics["canonical_correlations"] = evidence["canonical_correlations"]
    n_params = n * (m + l + (l if K is not None else 0)) + (l * m if feedthrough else 0)
    if isinstance(data, IOData):
        figures = state_space_figures(data, model, K)
    elif isinstance(pass_figures, dict):
        figures = pass_figures
    else:
        figures = _pass_figures(rows, np.asarray(model.D), C, evidence["observability"], pass_figures, i)
    return make_estimate(
        weighting, options, data, model, n_params=n_params, **figures,
        covariance=covariance, noise=NoiseDescription(K=K, covariance=noise), diagnostics=diagnostics,
        cls=SubspaceEstimate,
    )


def _shift_invariance(Gamma: np.ndarray, l: int, stable: bool) -> tuple[np.ndarray, np.ndarray]:
    C = Gamma[:l]
    if stable:
        # Maciejowski (1995): Gamma A = [Gamma_down; 0] gives |eig(A)| < 1.
        target = np.vstack([Gamma[l:], np.zeros((l, Gamma.shape[1]))])
        A = linalg.lstsq(Gamma, target)[0]
    else:
        A = linalg.lstsq(Gamma[:-l], Gamma[l:])[0]
    return A, C


def _observability(A: np.ndarray, C: np.ndarray, blocks: int) -> np.ndarray:
    out = [C]
    for _ in range(blocks - 1):
        out.append(out[-1] @ A)
    return np.vstack(out) if out else np.zeros((0, A.shape[0]))


def _input_matrices(A: np.ndarray, C: np.ndarray, Gamma: np.ndarray, T: np.ndarray, m: int, l: int, i: int,
                    feedthrough: bool) -> tuple[np.ndarray, np.ndarray]:
    """B, D from U_2^T T = U_2^T H_i, with H_i the block Toeplitz matrix of D, CB, CAB, ...

    Column block c: U_2^T T_c = M_c D + (sum_{r>c} M_r C A^{r-c-1}) B, with M = U_2^T.
    """
    n = A.shape[0]
    U_full = linalg.svd(Gamma, full_matrices=True)[0]
    M = U_full[:, n:].T
    obs = _observability(A, C, i)
    rows, rhs = [], []
    for c in range(i):
        Mc = M[:, c * l : (c + 1) * l]
        Nc = M[:, (c + 1) * l :] @ obs[: (i - c - 1) * l] if c < i - 1 else np.zeros((M.shape[0], n))
        rows.append(np.hstack([Mc, Nc]) if feedthrough else Nc)
        rhs.append(M @ T[:, c * m : (c + 1) * m])
    sol = linalg.lstsq(np.vstack(rows), np.vstack(rhs))[0]
    if feedthrough:
        return sol[l:], sol[:l]
    return sol, np.zeros((l, m))


@dataclass(frozen=True)
class InputEstimate:
    """B, D and the initial states found by :func:`input_regression`.

    Attributes
    ----------
    B : ndarray (n, m)
        Input matrix.
    D : ndarray (l, m)
        Feedthrough (zero without feedthrough).
    x0 : ndarray (E, n)
        Initial state of each experiment.
    covariance : ndarray or None
        Covariance of [vec(B); vec(D)] (columns stacked: B[:, 0], B[:, 1], ..., D[:, 0], ...)
        conditional on A, C and K, or None without a Kalman gain (output-error residuals are
        colored, so least squares would misstate it).
    """

    B: np.ndarray
    D: np.ndarray
    x0: np.ndarray
    covariance: np.ndarray | None


def input_regression(
    data: IOData, A: Any, C: Any, *, K: Any = None, feedthrough: bool = True
) -> InputEstimate:
    """Estimate B, D and each experiment's initial state by linear least squares, given A, C (and K).

    Seed Sec. 2.5.1 step 5, through :func:`plantwise.linalg.regression.fixed_pair_regression`.
    Without K: the output-error form y(t) = C A^t x0 + sum_{r,j} b_rj (C xi_rj)(t) + D u(t), with
    xi_rj the state of (A, e_r) driven by u_j. With K: the Kalman predictor
    x(t+1) = (A - K C) x + (B - K D) u + K y, y = C x + D u + e, whose residuals are the white
    innovations e, so the two-step generalized least squares (innovation covariance from the first
    step's residuals) gives the covariance of B and D conditional on A, C, K (Ljung 1999, Sec. 9.2).
    All regressors are simulations of n-state systems: O(N l n (m + l + 1)) memory.

    Parameters
    ----------
    data : IOData
        Estimation data (every experiment gets its own initial state).
    A : array_like (n, n)
        State matrix.
    C : array_like (l, n)
        Output matrix.
    K : array_like (n, l), optional
        Kalman gain: regress in the predictor form and return the covariance.
    feedthrough : bool, default True
        Estimate D; False fixes D = 0.

    Returns
    -------
    InputEstimate
        B, D, the initial states and (with K) the covariance of [vec(B); vec(D)].

    Raises
    ------
    StabilityError
        If A (without K) or A - K C (with K) is not stable: the regressors would grow without bound.
    """
    A, C = np.asarray(A, dtype=float), np.asarray(C, dtype=float)
    A_bar = A if K is None else A - np.asarray(K) @ C
    if np.max(np.abs(eigenvalues(A_bar)), initial=0.0) >= 1.0:
        what = "A" if K is None else "A - K C"
        raise StabilityError(
            f"{what} is unstable, so the regression on its simulated responses is ill-posed; "
            "pass stable=True, another order, or input_estimate='moesp'."
        )
    fit = fixed_pair_regression(A, C, [(exp.u, exp.y) for exp in data.experiments], K=K,
                                feedthrough=feedthrough, covariance=K is not None)
    return InputEstimate(fit.B, fit.D, fit.x0, fit.covariance)


def _pass_figures(rows: _Rows, D: np.ndarray, C: np.ndarray, Gamma: np.ndarray, O_i: np.ndarray,
                  i: int) -> dict[str, Any]:
    """Loss and fit of a chunk-source estimate from the pass alone (no second reading of the data).

    The residuals are those of block row i of the state-sequence model, E = Y_i - C X_i - D U_i with
    X_i = Gamma^+ O_i the Kalman-filter states from the past (Van Overschee & De Moor 1996,
    Sec. 4.3.4; the R block of the Kalman-gain step). L being the data over sqrt(j), E E^T is their
    mean square over the j Hankel columns and Y_i Y_i^T that of the outputs; the fit is relative to
    the latter, which is not centred (the Gram does not hold the outputs' mean).
    """
    X_i = linalg.lstsq(Gamma, O_i)[0]
    Y_i = rows.take("y", i, i + 1)
    E = Y_i - C @ X_i - D @ rows.take("u", i, i + 1)
    return _residual_figures(rows, E @ E.T)


def _residual_figures(rows: _Rows, covariance: np.ndarray) -> dict[str, Any]:
    """Loss and fit from the mean square ``covariance`` of residuals of block row i over the Hankel columns."""
    Y_i = rows.take("y", rows.horizon, rows.horizon + 1)
    power = np.einsum("ij,ij->i", Y_i, Y_i)
    l = rows.l
    loss = float(covariance[0, 0]) if l == 1 else float(np.linalg.det(covariance))
    with np.errstate(divide="ignore", invalid="ignore"):
        fits = 100.0 * (1.0 - np.sqrt(np.diag(covariance) / power))
    return {"n_samples": int(rows.n_columns), "loss": loss, "fit_percent": float(np.mean(fits)), "n_outputs": l}


def _kalman_gain(rows: _Rows, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, Gamma: np.ndarray,
                 O_i: np.ndarray, i: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """K and the innovation covariance from the residuals of the state sequences X_i = Gamma^+ O_i, X_{i+1}.

    Van Overschee & De Moor (1996), Sec. 4.3.4: the residual covariance gives Q, S, R, and
    :func:`plantwise.linalg.kalman.kalman_gain` the steady-state gain.
    """
    l = C.shape[0]
    Uf_minus = rows.take("u", i + 1, 2 * i)
    Wp_plus = np.vstack([rows.take("u", 0, i + 1), rows.take("y", 0, i + 1)])
    basis_minus = _orth_rows(Uf_minus, "future input") if Uf_minus.size else np.zeros((0, rows.L.shape[1]))
    O_next = _oblique(rows.take("y", i + 1, 2 * i), Wp_plus, basis_minus)[0]
    X_i = linalg.lstsq(Gamma, O_i)[0]
    X_next = linalg.lstsq(Gamma[:-l], O_next)[0]
    U_i, Y_i = rows.take("u", i, i + 1), rows.take("y", i, i + 1)
    resid = np.vstack([X_next - A @ X_i - B @ U_i, Y_i - C @ X_i - D @ U_i])
    cov = resid @ resid.T
    n = A.shape[0]
    try:
        return kalman_gain(A, C, cov[:n, :n], cov[n:, n:], cov[:n, n:])
    except NumericalError as exc:
        warnings.warn(f"no Kalman gain: {exc}", PlantwiseWarning, stacklevel=3)
        return None, None


_VARIANT_DOC = """{title}: :func:`subspace_id` with ``weighting="{weighting}"``.

    Parameters
    ----------
    data : IOData, tuple (y, u), or a chunk source
        As for :func:`subspace_id`.
    order : int, optional
        Model order; chosen from the singular values if omitted.
    horizon, method, stable, feedthrough, stochastic, order_criterion, input_estimate, execution
        As for :func:`subspace_id`.

    Returns
    -------
    SubspaceEstimate
        With ``provenance.method == "{weighting}"``.

    References
    ----------
    {reference}
    """


def _variant(weighting: str, title: str, reference: str) -> Callable[..., SubspaceEstimate]:
    def estimator(data: Any, order: int | None = None, **options: Any) -> SubspaceEstimate:
        return subspace_id(data, order, weighting=weighting, **options)

    signature = inspect.signature(subspace_id)
    estimator.__signature__ = signature.replace(  # type: ignore[attr-defined]
        parameters=[p for p in signature.parameters.values() if p.name != "weighting"])
    estimator.__name__ = estimator.__qualname__ = weighting
    estimator.__doc__ = _VARIANT_DOC.format(title=title, weighting=weighting, reference=reference)
    return register_estimator(weighting, structure="order n (None: from the singular values)",
                              data_forms=("iodata", "arrays", "chunks"))(estimator)


moesp = _variant("moesp", "PO-MOESP", "M. Verhaegen, Automatica 30(1), 1994.")
n4sid = _variant("n4sid", "N4SID", "P. Van Overschee and B. De Moor, Automatica 30(1), 1994.")
cva = _variant("cva", "CVA", "W. E. Larimore, Proc. 29th IEEE CDC, 1990.")
subid = _variant("subid", "The robust combined algorithm",
                 "P. Van Overschee and B. De Moor, Subspace Identification for Linear Systems, Kluwer, 1996, "
                 "Fig. 4.8 (:mod:`plantwise.identify.robust`).")
