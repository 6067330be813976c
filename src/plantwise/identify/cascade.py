"""Subspace identification of cascade systems (seed Sec. 2.9; Hägg, Wahlberg & Sandberg, CDC 2010).

One input u, two outputs::

    y1 = G1(q) u + e1,        y2 = G2(q) G1(q) u + e2,        G3 = G2 G1,

with e1, e2 white (variances lambda1, lambda2). The realization in *cascade form* (seed eq. (3)),
states ordered [x2; x1] and outputs ordered (y1, y2) as in the data::

    [x2+]   [A2  B2 C1] [x2]   [0 ]         [y1]   [0   C1] [x2]
    [x1+] = [0   A1   ] [x1] + [B1] u,      [y2] = [C2  0 ] [x1].

Methods (all start from PO-MOESP, :func:`plantwise.identify.moesp`):

- :func:`cascade_method1` (indirect, seed Sec. 2.9.4 Method 1): G1 from (u, y1), G3 from (u, y2);
  the similarity transform of seed Proposition 1 / parameterization (7) (ordered real Schur vectors
  of A3 for x2, the kernel of C3 for x1) brings G3 to cascade form; the output-error criterion (8)
  is minimized over it; B2 = A12 C1^+. Any orders n1, n2 >= 1.
- :func:`cascade_method2` (direct, Method 2 Steps 1-5): least squares on the SIMO extended
  observability matrix. The seed's method: n2 = 1 (see its Notes for what is solved).
- Baselines: :func:`cascade_two_step` (G2 from y1 or from G1-filtered u), :func:`cascade_simo`
  (SIMO subspace without structure), :func:`cascade_hinf` (H-infinity model matching, seed eq. (2),
  with balanced reduction of G2 to its expected order).
- :func:`cascade_criterion`: the validation criterion V of seed eq. (9);
  :func:`refine_cascade`: structured output-error / prediction-error refinement (seed Sec. 2.9.2).

Every method is registered (:data:`plantwise.identify.ESTIMATORS`), takes IOData or ``(y, u)``,
its orders as one structure argument and ``horizon`` (the PO-MOESP block rows) as an option, and
returns a :class:`CascadeEstimate` whose ``model`` is a :class:`CascadeModel`.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy import linalg, optimize, signal

from plantwise.data import IOData, as_iodata
from plantwise.errors import ConvergenceError, DataError, ModelError, NumericalError, PlantwiseWarning, StructureError
from plantwise.identify.estimate import make_estimate
from plantwise.identify.registry import register_estimator
from plantwise.identify.subspace import moesp
from plantwise.linalg.regression import fixed_pair_regression
from plantwise.linalg.stability import eigenvalues
from plantwise.models import Provenance, StateSpace
from plantwise.models.estimate import Estimate, NoiseDescription
from plantwise.validation import check_order

__all__ = [
    "CascadeModel",
    "CascadeEstimate",
    "cascade_realization",
    "cascade_form_residual",
    "is_cascade_form",
    "cascade_method1",
    "cascade_method2",
    "cascade_two_step",
    "cascade_simo",
    "cascade_hinf",
    "cascade_criterion",
    "refine_cascade",
]

_FORM_TOL = 1e-10
_FIT_TOL = 1e-6  # relative residual of noise-free-looking data above which "no cascade fits" is raised


@dataclass(frozen=True, eq=False)
class CascadeModel:
    """An identified cascade y1 = G1 u, y2 = G2 G1 u (seed Sec. 2.9).

    Attributes
    ----------
    g1 : StateSpace
        G1 (SISO, input ``input_names[0]``, output ``output_names[0]``).
    g2 : StateSpace or None
        G2 (SISO, input ``output_names[0]``, output ``output_names[1]``); None for the
        unstructured SIMO baseline (:func:`cascade_simo`), whose G2 exists only as the ratio of
        its two responses.
    system : StateSpace or None
        The realization from u to (y1, y2) when it is not the cascade form of (g1, g2) (the
        SIMO baseline); None otherwise.
    input_names : tuple of str
        The input u.
    output_names : tuple of str
        The outputs (y1, y2).
    provenance : Provenance or None
        How the cascade was estimated (also on ``g1`` and ``g2``).
    """

    g1: StateSpace
    g2: StateSpace | None
    system: StateSpace | None = field(default=None, repr=False)
    input_names: tuple[str, ...] = ("u",)
    output_names: tuple[str, ...] = ("y1", "y2")
    provenance: Provenance | None = None

    def __post_init__(self) -> None:
        for g, name in ((self.g1, "g1"), (self.g2, "g2")):
            if (g is not None or name == "g1") and not (
                    isinstance(g, StateSpace) and g.n_inputs == 1 and g.n_outputs == 1):
                raise ModelError(f"{name} must be a single-input single-output StateSpace.")
        if self.g2 is None and self.system is None:
            raise ModelError("a cascade model needs g2, or the realization system from u to (y1, y2).")
        if self.system is not None and (self.system.n_inputs, self.system.n_outputs) != (1, 2):
            raise ModelError("system must have one input and two outputs (y1, y2).")
        object.__setattr__(self, "input_names", tuple(str(n) for n in self.input_names))
        object.__setattr__(self, "output_names", tuple(str(n) for n in self.output_names))
        if len(self.input_names) != 1 or len(self.output_names) != 2 or len(set(self.output_names)) != 2:
            raise ModelError(f"a cascade has one input and two distinct outputs; got inputs {self.input_names} "
                             f"and outputs {self.output_names}.")

    @property
    def n1(self) -> int:
        """Order of G1."""
        return self.g1.n_states

    @property
    def n2(self) -> int | None:
        """Order of G2 (None for the SIMO baseline)."""
        return None if self.g2 is None else self.g2.n_states

    @property
    def n_states(self) -> int:
        """Order of the realization from u to (y1, y2)."""
        return self.realization().n_states

    @property
    def n_inputs(self) -> int:
        """One input."""
        return 1

    @property
    def n_outputs(self) -> int:
        """Two outputs (y1, y2)."""
        return 2

    @property
    def Ts(self) -> float | None:
        """Sample time in seconds."""
        return self.g1.Ts

    def realization(self) -> StateSpace:
        """The realization from u to (y1, y2): cascade form (seed eq. (3)) or the SIMO system.

        Returns
        -------
        StateSpace
            With the cascade's signal names and provenance.
        """
        system = cascade_realization(self.g1, self.g2) if self.system is None else self.system
        return system.with_names(input_names=self.input_names, output_names=self.output_names
                                 ).with_provenance(self.provenance)

    def simulate(self, u: Any) -> np.ndarray:
        """Noise-free outputs [y1, y2] from zero initial state.

        Parameters
        ----------
        u : array_like (N,) or (N, 1)
            The input.

        Returns
        -------
        ndarray, shape (N, 2)
        """
        return self.realization().simulate(u)

    def with_names(self, input_names: Sequence[str] | None = None,
                   output_names: Sequence[str] | None = None) -> CascadeModel:
        """The cascade with new signal names, passed on to G1 (u -> y1) and G2 (y1 -> y2).

        Parameters
        ----------
        input_names : sequence of one str, optional
            The input u; kept if left out.
        output_names : sequence of two str, optional
            The outputs (y1, y2); kept if left out.

        Returns
        -------
        CascadeModel
        """
        u = tuple(self.input_names if input_names is None else input_names)
        y = tuple(self.output_names if output_names is None else output_names)
        if len(u) != 1 or len(y) != 2:
            raise ModelError(f"a cascade has one input and two outputs; got {list(u)} and {list(y)}.")
        g1 = self.g1.with_names(input_names=u, output_names=y[:1])
        g2 = None if self.g2 is None else self.g2.with_names(input_names=y[:1], output_names=y[1:])
        return replace(self, g1=g1, g2=g2, input_names=u, output_names=y)

    def with_provenance(self, provenance: Provenance | None) -> CascadeModel:
        """A copy that records ``provenance``, on G1, G2 and the realization alike.

        Parameters
        ----------
        provenance : Provenance or None
            How the cascade was estimated.

        Returns
        -------
        CascadeModel
        """
        return replace(
            self, g1=self.g1.with_provenance(provenance),
            g2=None if self.g2 is None else self.g2.with_provenance(provenance),
            system=None if self.system is None else self.system.with_provenance(provenance), provenance=provenance,
        )


@dataclass(frozen=True, eq=False, repr=False, kw_only=True)
class CascadeEstimate(Estimate):
    """A cascade estimate (seed Sec. 2.9): the :class:`~plantwise.models.Estimate` of a :class:`CascadeModel`.

    ``model`` is the :class:`CascadeModel`; ``covariance`` is None (the subspace steps give no
    parameter covariance); ``noise.covariance`` is the sample covariance of the output errors
    (y1, y2) on the estimation data. The provenance's loss and fit are those of the output
    (simulation) errors from zero initial state, the errors of criterion V (seed eq. (9)) on
    the estimation data; FPE and AIC count ``2 (n1 + n2)`` transfer-function coefficients
    (``3 n3`` for the SIMO baseline).

    Attributes
    ----------
    criterion : float
        Weighted output-error criterion (seed eq. (8)) on the estimation data, divided by the
        number of samples; NaN where the method does not compute it.
    noise_variances : tuple of float
        The weights (lambda1, lambda2) of criterion (8).
    transform : ndarray or None
        Method 1: the similarity transform T of seed eq. (7) (x_G3 = T [x2; x1]).
    """

    criterion: float = float("nan")
    noise_variances: tuple[float, float] = (1.0, 1.0)
    transform: np.ndarray | None = None


# ------------------------------------------------------------------ cascade form
def cascade_realization(g1: StateSpace, g2: StateSpace) -> StateSpace:
    """Realization of y1 = G1 u, y2 = G2 G1 u in cascade form (seed eq. (3)).

    States [x2; x1], outputs (y1, y2). With D1 = D2 = 0 this is exactly eq. (3); a non-zero D2
    adds D2 C1 to the x1 columns of the y2 row (the form check then reports it).

    Parameters
    ----------
    g1, g2 : StateSpace
        The SISO subsystems (G2's input is G1's output), with one sample time.

    Returns
    -------
    StateSpace
        One input, outputs ``("y1", "y2")``, states ``x2_k`` then ``x1_k``.

    Raises
    ------
    ModelError
        A subsystem is not SISO or the sample times differ.
    """
    for g, name in ((g1, "g1"), (g2, "g2")):
        if not isinstance(g, StateSpace) or g.n_inputs != 1 or g.n_outputs != 1:
            raise ModelError(f"{name} must be a single-input single-output StateSpace.")
    if g1.Ts != g2.Ts:
        raise ModelError(f"g1 and g2 have different sample times ({g1.Ts} and {g2.Ts}).")
    A1, B1, C1, D1 = (np.asarray(M, dtype=float) for M in (g1.A, g1.B, g1.C, g1.D))
    A2, B2, C2, D2 = (np.asarray(M, dtype=float) for M in (g2.A, g2.B, g2.C, g2.D))
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.block([[A2, B2 @ C1], [np.zeros((n1, n2)), A1]])
    B = np.vstack([B2 @ D1, B1])
    C = np.block([[np.zeros((1, n2)), C1], [C2, D2 @ C1]])
    D = np.vstack([D1, D2 @ D1])
    states = [f"x2_{k}" for k in range(n2)] + [f"x1_{k}" for k in range(n1)]
    return StateSpace(A, B, C, D, Ts=g1.Ts, output_names=["y1", "y2"], state_names=states)


def cascade_form_residual(model: StateSpace, n1: int) -> dict[str, float]:
    """How far a realization (outputs (y1, y2), states [x2; x1]) is from cascade form (seed eq. (3)).

    Parameters
    ----------
    model : StateSpace
        One input, outputs (y1, y2), states ordered [x2; x1].
    n1 : int
        Order of G1 (the last n1 states).

    Returns
    -------
    dict of str to float
        The largest absolute entry of each block that must vanish (``A21`` = A[x1, x2],
        ``B2`` = B[x2], ``C12`` = C[y1, x2], ``C21`` = C[y2, x1]) and ``rank_A12``, the second
        singular value of the coupling block A[x2, x1] relative to the first (B2 C1 has rank one).
    """
    if not isinstance(model, StateSpace) or model.n_inputs != 1 or model.n_outputs != 2:
        raise ModelError("the model must be a StateSpace with one input and two outputs (y1, y2).")
    n1 = check_order(n1, "n1", 1)
    n = model.n_states
    n2 = n - n1
    if n2 < 1:
        raise StructureError(f"n1 = {n1} leaves no states for G2 in a model of order {n}.")
    A, B, C = (np.asarray(M, dtype=float) for M in (model.A, model.B, model.C))
    s = linalg.svdvals(A[:n2, n2:])
    return {
        "A21": float(np.max(np.abs(A[n2:, :n2]))),
        "B2": float(np.max(np.abs(B[:n2]))),
        "C12": float(np.max(np.abs(C[0, :n2]))),
        "C21": float(np.max(np.abs(C[1, n2:]))),
        "rank_A12": float(s[1] / s[0]) if s.size > 1 and s[0] > 0 else 0.0,
    }


def is_cascade_form(model: StateSpace, n1: int, tol: float = _FORM_TOL) -> bool:
    """True if every zero block of seed eq. (3) is below ``tol`` (see :func:`cascade_form_residual`).

    Parameters
    ----------
    model : StateSpace
        One input, outputs (y1, y2), states ordered [x2; x1].
    n1 : int
        Order of G1.
    tol : float, default 1e-10
        Largest admissible entry of the zero blocks (and rank-one residual).

    Returns
    -------
    bool
    """
    return max(cascade_form_residual(model, n1).values()) <= tol


# ------------------------------------------------------------------ helpers
def _check_data(data: Any) -> IOData:
    data = as_iodata(data)
    if data.n_inputs != 1 or data.n_outputs != 2:
        raise DataError(
            f"cascade identification needs one input and two outputs (y1, y2); got {data.n_inputs} "
            f"input(s) and {data.n_outputs} output(s). Order the outputs as (y1 = G1 u, y2 = G2 G1 u)."
        )
    if data.n_experiments != 1:
        raise DataError("cascade identification takes one experiment; merge or pick one with data.experiments.")
    return data


def _pair(orders: Any, names: str) -> tuple[Any, Any]:
    if not isinstance(orders, (tuple, list)) or len(orders) != 2:
        raise StructureError(f"orders must be a pair ({names}); got {orders!r}.")
    return orders[0], orders[1]


def _check_orders(orders: Any) -> tuple[int, int, int]:
    n1, n3 = _pair(orders, "n1, n3")
    n1 = check_order(n1, "n1", 1)
    n3 = check_order(n3, "n3", 2)
    if n3 <= n1:
        raise StructureError(
            f"the orders do not add up: n3 = n1 + n2 must exceed n1, got n1 = {n1}, n3 = {n3}; "
            "give the order of G3 = G2 G1 (or of the SIMO system), which is n1 + n2."
        )
    return n1, n3, n3 - n1


def _siso(data: IOData, k: int) -> IOData:
    return IOData(data.y[:, [k]], data.u, Ts=data.Ts, allow_constant=True)


def _fit(data: IOData, order: int, horizon: int) -> StateSpace:
    return moesp(data, order, horizon=horizon, method="hankel", feedthrough=False, stochastic=False).model


def _variances(data: IOData, g1: StateSpace, g3: StateSpace) -> tuple[float, float]:
    e1 = data.y[:, 0] - g1.simulate(data.u)[:, 0]
    e2 = data.y[:, 1] - g3.simulate(data.u)[:, 0]
    floor = 1e-12 * max(float(np.var(data.y)), 1e-300)
    return max(float(np.mean(e1**2)), floor), max(float(np.mean(e2**2)), floor)


def _weights(noise_variances: Any, default: tuple[float, float]) -> tuple[float, float]:
    if noise_variances is None:
        return default
    lam = np.asarray(noise_variances, dtype=float).reshape(-1)
    if lam.shape != (2,) or not np.all(np.isfinite(lam)) or np.any(lam <= 0):
        raise DataError(f"noise_variances must be two positive numbers (lambda1, lambda2); got {noise_variances!r}.")
    return float(lam[0]), float(lam[1])


def _linear_b1(A: np.ndarray, C: np.ndarray, n1: int, data: IOData, lam: tuple[float, float]
               ) -> tuple[np.ndarray, np.ndarray]:
    """B1 (and the initial state) minimizing criterion (8) for a cascade (A, C): linear least squares.

    The one B/D/x0 regression (:func:`plantwise.linalg.regression.fixed_pair_regression`) with
    the x2 rows of B fixed at zero, no feedthrough and the outputs weighted by 1/sqrt(lambda).
    Returns (B1, weighted residual vector).
    """
    n2 = A.shape[0] - n1
    fit = fixed_pair_regression(A, C, [(data.u, data.y)], feedthrough=False, free_rows=range(n2, A.shape[0]),
                                output_weights=1.0 / np.sqrt(np.asarray(lam)))
    return fit.B[n2:], fit.criterion


def _subsystems(A: np.ndarray, C: np.ndarray, B1: np.ndarray, n1: int, Ts: float) -> tuple[StateSpace, StateSpace]:
    n2 = A.shape[0] - n1
    c1 = C[0:1, n2:]
    b2 = A[:n2, n2:] @ linalg.pinv(c1)
    return StateSpace(A[n2:, n2:], B1, c1, Ts=Ts), StateSpace(A[:n2, :n2], b2, C[1:2, :n2], Ts=Ts)


def _estimate(method: str, options: dict[str, Any], data: IOData, model: CascadeModel, *, n_params: int,
              criterion: float = float("nan"), noise_variances: tuple[float, float] = (1.0, 1.0),
              transform: np.ndarray | None = None) -> CascadeEstimate:
    """The estimate of a cascade method: provenance from the output errors on the estimation data."""
    model = model.with_names(input_names=data.input_names, output_names=data.output_names)
    errors = data.y - model.simulate(data.u)
    return make_estimate(
        method, options, data, model, n_params=n_params, residuals=[errors], targets=[data.y],
        noise=NoiseDescription(covariance=errors.T @ errors / errors.shape[0]),
        diagnostics={"covariance": "none: the subspace steps of the cascade methods give no parameter covariance"},
        cls=CascadeEstimate, criterion=criterion, noise_variances=noise_variances, transform=transform,
    )


def _eigen_split(A3: np.ndarray, A1: np.ndarray) -> np.ndarray:
    """Boolean mask over eig(A3): True for the n1 eigenvalues assigned to G1 (nearest eig(A1))."""
    from scipy.optimize import linear_sum_assignment

    e3, e1 = eigenvalues(A3), eigenvalues(A1)
    rows, _ = linear_sum_assignment(np.abs(e3[:, None] - e1[None, :]))
    mask = np.zeros(e3.size, dtype=bool)
    mask[rows] = True
    for k in np.flatnonzero(mask & (np.abs(e3.imag) > 1e-12)):
        partner = np.argmin(np.abs(e3 - np.conj(e3[k])))
        if not mask[partner]:
            raise NumericalError(
                f"the eigenvalue {e3[k]:.4g} of A3 nearest to G1's is complex but its conjugate is nearer "
                "to G2's, so no real Schur form separates the subsystems; check the orders n1, n3."
            )
    return mask


# ------------------------------------------------------------------ Method 1
def _schur_kernel(A3: np.ndarray, C3: np.ndarray, A1: np.ndarray, n1: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Schur vectors U1 for G2's eigenvalues, and the kernel basis K with chart (M0, Mperp) of eq. (7)."""
    n3 = A3.shape[0]
    n2 = n3 - n1
    mask = _eigen_split(A3, A1)
    e3 = eigenvalues(A3)
    g1_eigs, g2_eigs = e3[mask], e3[~mask]

    def to_top(re: float, im: float) -> bool:
        x = complex(re, im)
        return bool(np.min(np.abs(x - g2_eigs)) < np.min(np.abs(x - g1_eigs)))

    _, U, sdim = linalg.schur(A3, output="real", sort=to_top)
    if sdim != n2:
        raise NumericalError(
            f"the ordered Schur form put {sdim} eigenvalues (not n2 = {n2}) in G2's block: G1's and G2's "
            "eigenvalues of A3 are not separable; check the orders."
        )
    U1 = U[:, :n2]
    K = linalg.null_space(C3)
    if K.shape[1] != n3 - 1:
        raise NumericalError("C3 is zero: G3's estimate has no output; check the data and the order n3.")
    # eq. (7) spans the x1 columns by the kernel of C3; the chart W = K (M0 + Mperp X) keeps only the
    # directions that change the transfer functions (rescaling x2 or recombining x1 does not).
    Vh = linalg.svd(K - U1 @ (U1.T @ K), full_matrices=True)[2]
    return U1, K, Vh[:n1].T, Vh[n1:].T


def _method1_transform(U1: np.ndarray, K: np.ndarray, M0: np.ndarray, Mperp: np.ndarray, X: np.ndarray
                       ) -> np.ndarray:
    return np.hstack([U1, K @ (M0 + Mperp @ X)])


def _method1_cascade(A3: np.ndarray, C3: np.ndarray, T: np.ndarray, n1: int, alpha: float = 1.0
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(A, C) of the cascade model from T: A12 replaced by its rank-one part B2 C1.

    C1 = alpha v^T with v the leading right singular vector of A12 (the row space of B2 C1 is that of
    C1) and B2 = A12 C1^+ (seed); alpha, the gain split between G1 and G2, is a free parameter.
    """
    n2 = T.shape[0] - n1
    At = linalg.solve(T, A3 @ T)
    A12 = At[:n2, n2:]
    _, s, Vh = linalg.svd(A12)
    c1 = Vh[:1] * (1.0 if s[0] > 0 else 0.0)
    A = At.copy()
    A[n2:, :n2] = 0.0
    A[:n2, n2:] = (A12 @ c1.T) @ c1
    C = np.zeros((2, T.shape[0]))
    C[0, n2:] = alpha * c1
    C[1, :n2] = (C3 @ T)[0, :n2]
    return A, C


@register_estimator("cascade_method1", structure="orders (n1, n3): the orders of G1 and of G3 = G2 G1")
def cascade_method1(
    data: IOData | tuple[Any, Any],
    orders: tuple[int, int],
    *,
    horizon: int = 10,
    noise_variances: Any = None,
    n_starts: int = 20,
    rng: np.random.Generator | int | None = 0,
    refine: bool = False,
) -> CascadeEstimate:
    """Indirect method (seed Sec. 2.9.4, Method 1): transform G3 to cascade form.

    Parameters
    ----------
    data : IOData or (y, u)
        One input u, outputs (y1, y2).
    orders : (int, int)
        ``(n1, n3)``: the orders of G1 and of G3 = G2 G1; n2 = n3 - n1 >= 1.
    horizon : int, default 10
        PO-MOESP horizon (block rows) for G1 and G3.
    noise_variances : (lambda1, lambda2), optional
        Weights of criterion (8); by default the residual variances of the two subspace fits.
    n_starts : int
        Starting points of the algebraic initialization (T^-1 B3 = [0; B1], rank(A12) = 1, no
        simulation needed; the first is the chart origin, the others random from ``rng``); the
        criterion (8) is then minimized from the best of them. Unused when n2 = 1.
    rng : Generator, int or None
        Randomness of the extra starts.
    refine : bool
        Refine the result with :func:`refine_cascade` (structured PEM).

    Returns
    -------
    CascadeEstimate
        Its ``model`` the :class:`CascadeModel`, its ``transform`` T of eq. (7)
        (x_G3 = T [x2; x1]), ``criterion`` the value of (8) per sample.

    Raises
    ------
    StructureError
        Orders that do not add up, or data that no cascade realization fits (noise-free data whose
        criterion stays far above the subspace fit's: the message gives the residual).
    NumericalError
        G1's and G2's eigenvalues are not separable in A3, or T is singular.

    Notes
    -----
    Step 1: G1 = (A1, B1, C1) from (u, y1), G3 = (A3, B3, C3) from (u, y2) by PO-MOESP (D = 0).
    Step 2 (Proposition 1, eq. (7)): the real Schur form A3 = U S U^T ordered with the n1 eigenvalues
    nearest eig(A1) in the lower right corner; T = [U_1:n2, W] with W (n3 x n1) in Ker(C3). Then
    T^-1 A3 T is block upper triangular and C3 T has zeros in its last n1 entries for *every* such W.
    W ranges over W = K (M0 + Mperp X), K a basis of Ker(C3): the k_i of eq. (7) that only rescale x2
    or recombine the x1 states leave G1 and G2 unchanged, so X ((n2 - 1) x n1) holds the remaining
    ones. For each X, A12 (upper right block) is replaced by its rank-one part B2 C1 with C1 its
    leading right singular vector (the row space of B2 C1 is that of C1) and B2 = A12 C1^+; then B1 and
    the initial state enter criterion (8) linearly and are eliminated by least squares (variable
    projection), so the nonlinear search is over X only. This replaces the seed's heuristic of
    matching the eigenvalues of A1 and of the lower right block: here G1's poles are those of A3's
    lower right block and its zeros come from the fitted B1.
    Step 3: A2, C2 from the blocks of T^-1 A3 T and C3 T.
    """
    data = _check_data(data)
    n1, n3, n2 = _check_orders(orders)
    n_starts = check_order(n_starts, "n_starts", 1)
    g1_hat = _fit(_siso(data, 0), n1, horizon)
    g3_hat = _fit(_siso(data, 1), n3, horizon)
    lam = _weights(noise_variances, _variances(data, g1_hat, g3_hat))
    A3, C3 = np.asarray(g3_hat.A), np.asarray(g3_hat.C)
    U1, K, M0, Mperp = _schur_kernel(A3, C3, np.asarray(g1_hat.A), n1)
    shape = (n2 - 1, n1)

    size = int(np.prod(shape))

    def residual(p: np.ndarray) -> np.ndarray:
        T = _method1_transform(U1, K, M0, Mperp, p[:size].reshape(shape))
        if np.linalg.cond(T) > 1e12:
            return np.full(2 * data.n_samples, 1e6)
        A, C = _method1_cascade(A3, C3, T, n1, p[size])
        return _linear_b1(A, C, n1, data, lam)[1]

    def gain_split(x: np.ndarray) -> float:
        # alpha from y2 alone (which does not depend on it), then from y1: the start of the search.
        A, C = _method1_cascade(A3, C3, _method1_transform(U1, K, M0, Mperp, x.reshape(shape)), n1)
        B1 = _linear_b1(A, C, n1, data, (1e12 * lam[0], lam[1]))[0]
        y1 = StateSpace(A, np.vstack([np.zeros((n2, 1)), B1]), C[:1], Ts=1.0).simulate(data.u)[:, 0]
        return float(y1 @ data.y[:, 0] / max(y1 @ y1, 1e-300))

    B3 = np.asarray(g3_hat.B)

    def algebraic(x: np.ndarray) -> np.ndarray:
        # the constraints of seed eq. (5) that need no simulation: T^-1 B3 = [0; B1] and rank(A12) = 1
        T = _method1_transform(U1, K, M0, Mperp, x.reshape(shape))
        if np.linalg.cond(T) > 1e12:
            return np.full(n2 + min(n1, n2) - 1, 1e3)
        z = linalg.solve(T, B3)[:, 0]
        s = linalg.svdvals(linalg.solve(T, A3 @ T)[:n2, n2:])
        return np.r_[z[:n2] / max(linalg.norm(z), 1e-300), s[1:] / max(s[0], 1e-300)]

    generator = np.random.default_rng(rng)
    candidates = [(np.inf, np.zeros(size))]
    if size:
        candidates = []
        for k in range(n_starts):
            x0 = np.zeros(size) if k == 0 else generator.standard_normal(size) * (1 + 2 * (k % 2))
            res = optimize.least_squares(algebraic, x0, method="lm")
            candidates.append((float(np.sum(res.fun**2)), res.x))
        candidates.sort(key=lambda c: c[0])
    # the algebraic constraints can have several solutions: search (8) from the best few distinct ones
    starts: list[np.ndarray] = []
    for _, x in candidates:
        if all(linalg.norm(x - other) > 1e-6 * (1 + linalg.norm(x)) for other in starts):
            starts.append(x)
        if len(starts) == 3:
            break
    scale = float(np.sum(np.var(data.y, axis=0) / np.asarray(lam)))
    best = None
    for x0 in starts:
        res = optimize.least_squares(residual, np.r_[x0, gain_split(x0)], method="lm",
                                     xtol=1e-12, ftol=1e-12, gtol=1e-12)
        if best is None or np.sum(res.fun**2) < np.sum(best.fun**2):
            best = res
        if np.sum(best.fun**2) <= 1e-20 * data.n_samples * scale:
            break  # an exact fit (noise-free data): no other start can improve on it
    T = _method1_transform(U1, K, M0, Mperp, best.x[:size].reshape(shape))
    A, C = _method1_cascade(A3, C3, T, n1, best.x[size])
    B1, r = _linear_b1(A, C, n1, data, lam)
    crit = float(np.sum(r**2) / data.n_samples)
    _check_fit(crit, data, g1_hat, g3_hat, lam)
    options = {"orders": [n1, n3], "horizon": horizon, "noise_variances": noise_variances, "n_starts": n_starts,
               "rng": rng, "refine": False}
    estimate = _estimate("cascade_method1", options, data, CascadeModel(*_subsystems(A, C, B1, n1, data.Ts)),
                         n_params=2 * n3, criterion=crit, noise_variances=lam, transform=T)
    return refine_cascade(estimate, data, noise_variances=lam) if refine else estimate


def _check_fit(crit: float, data: IOData, g1: StateSpace, g3: StateSpace, lam: tuple[float, float]) -> None:
    """Raise when the cascade criterion is far above the unstructured fits' (no cascade fits)."""
    free = (np.sum((data.y[:, 0] - g1.simulate(data.u)[:, 0]) ** 2) / lam[0]
            + np.sum((data.y[:, 1] - g3.simulate(data.u)[:, 0]) ** 2) / lam[1]) / data.n_samples
    scale = float(np.sum(np.var(data.y, axis=0) / np.asarray(lam)))
    if crit > 100.0 * max(free, _FIT_TOL * scale) and crit > _FIT_TOL * scale:
        raise StructureError(
            f"no cascade realization fits the data: the cascade criterion (8) is {crit:.3g} (relative "
            f"{crit / scale:.3g} of the output power), against {free:.3g} for the separate fits of G1 and G3. "
            "Is y2 really driven through y1 (y2 = G2 G1 u), are the outputs ordered (y1, y2), and do n1, n3 fit?"
        )


# ------------------------------------------------------------------ Method 2
def _simo_observability(data: IOData, order: int, horizon: int) -> np.ndarray:
    """PO-MOESP estimate of the extended observability matrix Gamma (rows: time blocks of (y1, y2))."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlantwiseWarning)  # an unstable SIMO A is judged by the caller
        result = moesp(data, order, horizon=horizon, method="hankel", stochastic=False, input_estimate="moesp")
    return result.observability


@register_estimator("cascade_method2", structure="orders (n1, n3): the orders of G1 and of G3 = G2 G1, n3 = n1 + 1")
def cascade_method2(
    data: IOData | tuple[Any, Any],
    orders: tuple[int, int],
    *,
    horizon: int = 10,
    noise_variances: Any = None,
    refine: bool = False,
) -> CascadeEstimate:
    """Direct method (seed Sec. 2.9.4, Method 2): least squares on the SIMO observability matrix.

    Applies to a first-order second subsystem, n2 = n3 - n1 = 1 (the seed's case n1 = n2 = 1, and
    n1 > 1 with the same equations); for n2 > 1 use :func:`cascade_method1`.

    Parameters
    ----------
    data : IOData or (y, u)
        One input u, outputs (y1, y2).
    orders : (int, int)
        ``(n1, n3)``: the orders of G1 and of the SIMO system; n3 - n1 must be 1 (the seed's
        case is ``(1, 2)``).
    horizon : int, default 10
        PO-MOESP horizon r (block rows) of the extended observability matrix.
    noise_variances : (lambda1, lambda2), optional
        Weights of the B1 regression; by default the SIMO fit's residual variances.
    refine : bool
        Refine with :func:`refine_cascade`.

    Returns
    -------
    CascadeEstimate
        Its ``model`` the :class:`CascadeModel`, ``criterion`` the value of (8) per sample.

    Raises
    ------
    StructureError
        n3 - n1 != 1 (the method does not apply), or orders that do not add up.

    Notes
    -----
    Step 2: Gamma = O_r T~ from PO-MOESP on (u, [y1, y2]); its y1 rows Xi (xi_i, i = 1..r) and y2
    rows Eta (eta_i). Xi = [0, O_r(A1, C1)] T~ has rank n1; with its right singular vectors V = [V1, V2]
    the columns Gamma V1 belong to x1 and Xi V2 = 0 (the seed's split of the columns, done in the
    basis where it is exact). Step 3: C1 = xi_1 V1, A1 from xi_{i+1,1} = xi_{i,1} A1 (least squares).
    Step 4: in these coordinates A = [[A1, 0], [chi, A2]], so eta_{i+1,1} - eta_{i,1} A1 = eta_{i,2} chi
    and eta_{i+1,2} = eta_{i,2} A2: one least-squares problem for (chi, A2), chi = B2 C1 up to the
    change x2 = w2 + M w1 that removes x1 from the y2 row: M = eta_{1,1} / eta_{1,2} (unique only for
    n2 = 1: this is where the method stops), chi' = chi + M A1 - A2 M.
    Step 5: B2 = chi' C1^+, C2 = eta_{1,2}; B1 (and the initial state) by linear regression.
    """
    data = _check_data(data)
    n1, n3, n2 = _check_orders(orders)
    if n2 != 1:
        raise StructureError(
            f"Method 2 (direct) applies only to a first-order second subsystem (n2 = n3 - n1 = 1, seed "
            f"Sec. 2.9.4); got n1 = {n1}, n3 = {n3}, so n2 = {n2}. Use cascade_method1 for higher orders."
        )
    Gamma = _simo_observability(data, n3, horizon)
    Xi, Eta = Gamma[0::2], Gamma[1::2]
    V = linalg.svd(Xi)[2].T
    xi1, eta1, eta2 = Xi @ V[:, :n1], Eta @ V[:, :n1], Eta @ V[:, n1:]
    c1 = xi1[:1]
    A1 = linalg.lstsq(xi1[:-1], xi1[1:])[0]
    sol = linalg.lstsq(eta2[:-1], np.hstack([eta1[1:] - eta1[:-1] @ A1, eta2[1:]]))[0]
    chi, A2 = sol[:, :n1], sol[:, n1:]
    if abs(eta2[0, 0]) <= 1e-12 * np.max(np.abs(Eta)):
        raise NumericalError("y2 does not see G2's state in the estimated observability matrix; check the orders.")
    M = eta1[:1] / eta2[0, 0]
    chi = chi + M @ A1 - A2 @ M
    b2 = chi @ linalg.pinv(c1)
    A = np.block([[A2, b2 @ c1], [np.zeros((n1, n2)), A1]])
    C = np.block([[np.zeros((1, n2)), c1], [eta2[:1], np.zeros((1, n1))]])
    simo = _fit(data, n3, horizon)
    e = data.y - simo.simulate(data.u)
    lam = _weights(noise_variances, tuple(float(v) for v in np.maximum(np.mean(e**2, axis=0), 1e-300)))
    B1, r = _linear_b1(A, C, n1, data, lam)
    options = {"orders": [n1, n3], "horizon": horizon, "noise_variances": noise_variances, "refine": False}
    estimate = _estimate("cascade_method2", options, data, CascadeModel(*_subsystems(A, C, B1, n1, data.Ts)),
                         n_params=2 * n3, criterion=float(np.sum(r**2) / data.n_samples), noise_variances=lam)
    return refine_cascade(estimate, data, noise_variances=lam) if refine else estimate


# ------------------------------------------------------------------ baselines
@register_estimator("cascade_two_step", structure="orders (n1, n2): the orders of G1 and of G2")
def cascade_two_step(
    data: IOData | tuple[Any, Any],
    orders: tuple[int, int],
    *,
    horizon: int = 10,
    u2: str = "filtered",
) -> CascadeEstimate:
    """Two-step baseline (seed Sec. 2.9.2): G1 from (u, y1), then G2 from (u2_hat, y2).

    Parameters
    ----------
    data : IOData or (y, u)
        One input u, outputs (y1, y2).
    orders : (int, int)
        ``(n1, n2)``: the orders of G1 and of G2.
    horizon : int, default 10
        PO-MOESP horizon (block rows) of both fits.
    u2 : {"filtered", "output"}, default "filtered"
        G2's input: ``"filtered"`` u2_hat = G1_hat u; ``"output"`` u2_hat = y1
        (errors-in-variables: biased when lambda1 is not small).

    Returns
    -------
    CascadeEstimate
        Its ``model`` the :class:`CascadeModel` (criterion (8) not computed).
    """
    data = _check_data(data)
    n1, n2 = _pair(orders, "n1, n2")
    n1, n2 = check_order(n1, "n1", 1), check_order(n2, "n2", 1)
    if u2 not in ("filtered", "output"):
        raise ModelError(f"u2 must be 'filtered' or 'output'; got {u2!r}.")
    g1 = _fit(_siso(data, 0), n1, horizon)
    x = g1.simulate(data.u) if u2 == "filtered" else data.y[:, [0]]
    g2 = _fit(IOData(data.y[:, [1]], x, Ts=data.Ts, allow_constant=True), n2, horizon)
    options = {"orders": [n1, n2], "horizon": horizon, "u2": u2}
    return _estimate("cascade_two_step", options, data, CascadeModel(g1, g2), n_params=2 * (n1 + n2))


@register_estimator("cascade_simo", structure="order n3 of the SIMO system from u to (y1, y2)")
def cascade_simo(data: IOData | tuple[Any, Any], n3: int, *, horizon: int = 10) -> CascadeEstimate:
    """SIMO PO-MOESP of order n3 from u to (y1, y2), without the cascade structure (baseline).

    Parameters
    ----------
    data : IOData or (y, u)
        One input u, outputs (y1, y2).
    n3 : int
        Order of the SIMO system.
    horizon : int, default 10
        PO-MOESP horizon (block rows).

    Returns
    -------
    CascadeEstimate
        Its ``model`` a :class:`CascadeModel` whose ``system`` is the SIMO model, ``g1`` its
        y1 row (order n3) and ``g2`` None (G2 is only the ratio of the two responses).
    """
    data = _check_data(data)
    n3 = check_order(n3, "n3", 1)
    simo = _fit(data, n3, horizon)
    A, B, C, D = (np.asarray(M) for M in (simo.A, simo.B, simo.C, simo.D))
    model = CascadeModel(StateSpace(A, B, C[:1], D[:1], Ts=data.Ts), None, system=simo)
    return _estimate("cascade_simo", {"n3": n3, "horizon": horizon}, data, model, n_params=3 * n3)


@register_estimator("cascade_hinf", structure="orders (n1, n3): the orders of G1 and of G3 = G2 G1")
def cascade_hinf(data: IOData | tuple[Any, Any], orders: tuple[int, int], *, horizon: int = 10) -> CascadeEstimate:
    """H-infinity model matching (seed eq. (2), ref. [34]) with balanced reduction of G2 to n3 - n1.

    G2_hat = arg inf_{Q in RH_inf} ||G3_hat - Q G1_hat||_inf. When G1_hat has all its (finite) zeros
    strictly inside the unit circle and G3_hat's relative degree is at least G1_hat's, Q = G3_hat
    G1_hat^-1 is stable and proper and attains the infimum 0; its order is n3 + (number of zeros of
    G1_hat) (the seed: "typically n1 + n3"). It is then reduced to n2 = n3 - n1 by balanced truncation.

    Parameters
    ----------
    data : IOData or (y, u)
        One input u, outputs (y1, y2).
    orders : (int, int)
        ``(n1, n3)``: the orders of G1 and of G3 = G2 G1.
    horizon : int, default 10
        PO-MOESP horizon (block rows) of the fits of G1 and G3.

    Returns
    -------
    CascadeEstimate
        Its ``model`` the :class:`CascadeModel` (criterion (8) not computed).

    Raises
    ------
    ModelError
        G1_hat is non-minimum-phase or G3_hat has lower relative degree: the general model-matching
        problem (Nehari) is not implemented here.
    """
    from plantwise.reduce import balanced_truncation

    data = _check_data(data)
    n1, n3, n2 = _check_orders(orders)
    g1 = _fit(_siso(data, 0), n1, horizon)
    g3 = _fit(_siso(data, 1), n3, horizon)
    with warnings.catch_warnings():
        # ss2tf flags the leading zero of a strictly proper numerator; it is trimmed below
        warnings.simplefilter("ignore", signal.BadCoefficients)
        num1, den1 = signal.ss2tf(*(np.asarray(M) for M in (g1.A, g1.B, g1.C, g1.D)))
        num3, den3 = signal.ss2tf(*(np.asarray(M) for M in (g3.A, g3.B, g3.C, g3.D)))
    num1, num3 = np.trim_zeros(num1[0], "f"), np.trim_zeros(num3[0], "f")
    zeros = np.roots(num1)
    if zeros.size and np.max(np.abs(zeros)) >= 1.0:
        raise ModelError(
            f"G1_hat has a zero at {zeros[np.argmax(np.abs(zeros))]:.4g} on or outside the unit circle: "
            "the model-matching problem then needs a Nehari solution, which is not implemented."
        )
    num_q, den_q = np.polymul(num3, den1), np.polymul(den3, num1)
    if num_q.size > den_q.size:
        raise ModelError("G3_hat / G1_hat is improper (G3_hat has lower relative degree than G1_hat).")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", signal.BadCoefficients)
        q = StateSpace(*signal.tf2ss(num_q, den_q), Ts=data.Ts)
    g2 = balanced_truncation(q, n2).model
    return _estimate("cascade_hinf", {"orders": [n1, n3], "horizon": horizon}, data, CascadeModel(g1, g2),
                     n_params=2 * n3)


# ------------------------------------------------------------------ validation and refinement
def cascade_criterion(model: CascadeEstimate | CascadeModel | StateSpace, data: Any) -> float:
    """Prediction error V of seed eq. (9) on (validation) data, from zero initial state.

    Parameters
    ----------
    model : CascadeEstimate, CascadeModel or StateSpace
        A cascade estimate or model, or any StateSpace with one input and outputs (y1, y2).
    data : IOData or (y, u)
        One input u, outputs (y1, y2).

    Returns
    -------
    float
        V = (1/N) sum_t (y1 - G1 u)^2 + (y2 - G2 G1 u)^2.
    """
    data = _check_data(data)
    if isinstance(model, CascadeEstimate):
        model = model.model
    if not (isinstance(model, CascadeModel)
            or (isinstance(model, StateSpace) and model.n_inputs == 1 and model.n_outputs == 2)):
        raise ModelError("model must be a cascade estimate or model, or a StateSpace with one input and two "
                         "outputs (y1, y2).")
    return float(np.sum((data.y - model.simulate(data.u)) ** 2) / data.n_samples)


def refine_cascade(estimate: CascadeEstimate, data: Any, *, noise_variances: Any = None, max_nfev: int = 200
                   ) -> CascadeEstimate:
    """Structured prediction-error refinement (seed Sec. 2.9.2), started from ``estimate``.

    Minimizes criterion (8), sum (y1 - G1 u)^2 / lambda1 + (y2 - G2 G1 u)^2 / lambda2, over A1, B1,
    A2, B2, C2 (C1 fixed, D = 0) by Levenberg-Marquardt. With white Gaussian e1, e2 of known
    variances this output-error criterion is the negative log-likelihood, so the minimizer is the
    (statistically optimal) structured ML/PEM estimate.

    Parameters
    ----------
    estimate : CascadeEstimate
        A structured start (any cascade method but the SIMO baseline).
    data : IOData or (y, u)
        The estimation data.
    noise_variances : (lambda1, lambda2), optional
        Weights of (8); by default the start's.
    max_nfev : int, default 200
        Evaluations per parameter of the Levenberg-Marquardt search.

    Returns
    -------
    CascadeEstimate
        The start's method, with ``refine=True`` and the weights in its options; the start is
        kept where the search does not improve it.

    Raises
    ------
    ModelError
        ``estimate`` is not a structured cascade estimate.
    ConvergenceError
        The optimizer fails.
    """
    if not isinstance(estimate, CascadeEstimate) or estimate.model.g2 is None:
        raise ModelError("refine_cascade takes a structured CascadeEstimate (from cascade_method1, cascade_method2, "
                         "cascade_two_step or cascade_hinf); the SIMO baseline has no G2 to refine.")
    data = _check_data(data)
    lam = _weights(noise_variances, estimate.noise_variances)
    g1, g2 = estimate.model.g1, estimate.model.g2
    A1, B1, C1 = (np.asarray(M, dtype=float) for M in (g1.A, g1.B, g1.C))
    A2, B2, C2 = (np.asarray(M, dtype=float) for M in (g2.A, g2.B, g2.C))
    n1, n2 = A1.shape[0], A2.shape[0]
    sizes = [n1 * n1, n1, n2 * n2, n2, n2]
    w = 1.0 / np.sqrt(np.asarray(lam))

    def unpack(p: np.ndarray) -> tuple[StateSpace, StateSpace]:
        a1, b1, a2, b2, c2 = np.split(p, np.cumsum(sizes)[:-1])
        return (StateSpace(a1.reshape(n1, n1), b1.reshape(n1, 1), C1, Ts=data.Ts),
                StateSpace(a2.reshape(n2, n2), b2.reshape(n2, 1), c2.reshape(1, n2), Ts=data.Ts))

    def residual(p: np.ndarray) -> np.ndarray:
        h1, h2 = unpack(p)
        if max(np.max(np.abs(eigenvalues(h.A))) for h in (h1, h2)) >= 1.0:
            return np.full(2 * data.n_samples, 1e3 * np.sqrt(np.sum(data.y**2) / data.n_samples))
        return ((data.y - cascade_realization(h1, h2).simulate(data.u)) * w).reshape(-1)

    p0 = np.concatenate([A1.ravel(), B1.ravel(), A2.ravel(), B2.ravel(), C2.ravel()])
    try:
        res = optimize.least_squares(residual, p0, method="lm", max_nfev=max_nfev * p0.size)
    except (ValueError, linalg.LinAlgError) as exc:
        raise ConvergenceError(f"the structured PEM refinement failed ({exc}); use the subspace estimate.") from exc
    p = res.x if np.sum(res.fun**2) <= np.sum(residual(p0) ** 2) else p0
    crit = float(np.sum(residual(p) ** 2) / data.n_samples)
    options = {**estimate.provenance.options, "refine": True, "noise_variances": list(lam),
               "refine_max_nfev": max_nfev}
    return _estimate(estimate.provenance.method, options, data, CascadeModel(*unpack(p)),
                     n_params=2 * (n1 + n2), criterion=crit,
                     noise_variances=lam, transform=estimate.transform)
