"""Plant-wide DC gains and frequency-response bands by first-order propagation through the sparse
interconnection (seed Sec. 2.3-2.4), and the Monte Carlo that checks it.

The exact moments of :func:`plantwise.combine.propagate` expand det(I - L G) into Leibniz terms,
whose number grows combinatorially with the loops; sampling dense plant-wide models costs a dense
assembly per draw. Here every response is evaluated in the units' own signals, at one frequency
at a time, as one sparse linear system ``S(z) v = R w``:

* a state-space unit i (fixed: it carries no parameter covariance) contributes the rows
  ``(z I - A_i) x_i - B_i u_i = 0`` and ``y_i - C_i x_i - D_i u_i = 0``;
* a polynomial unit y = sum_j q^-nk_j B_j / (A F_j) u_j contributes the single row
  ``P(x) y - sum_j Q_j(x) u_j = 0`` at x = z^-1, with P = A prod_j F_j and
  Q_j = x^nk_j B_j prod_{h != j} F_h (a left matrix-fraction description, the unit rows of
  :func:`propagate`'s M = A - B L_uy): it stays finite where the unit integrates (A(1) = 0,
  the demo plant's headers), where G_i(1) and the textbook form L_zy (I - G L_uy)^-1 G L_uw do not;
* the interconnection contributes ``u - L_uy y = L_uw w``; the external outputs are
  z = L_zw w + L_zy y.

With V = S^-1 R (one forward solve, a column per external input) the plant-wide response is
T = L_zw + L_zy V_y. A parameter theta_i of unit i enters S only in the unit's row r_i, so

    dT / dtheta_i = -(L_zy E_y^T S^-1 e_{r_i}) h_i^T,    h_i = (d row_i / d theta_i) . v,

a rank-one product of a column c_i (which output sees row r_i) and a row h_i (how the row's
residual moves for each external input). The columns c_i of all units come from one more solve
with the same LU: the adjoint ``S^T Lambda = E_y L_zy^T`` (a column per output) or the forward
``S W = [e_{r_i}]`` (a column per uncertain unit), whichever has fewer columns. Per frequency the
cost is one sparse LU and n_w + min(n_z, n_units) triangular solves, independent of the number of
parameters; the gradients of every channel follow by small dense products. With independent units,
theta_i ~ N(theta_hat_i, s_i^2 P_i), the first-order (delta-method, Gauss) covariance of
(Re T_lk, Im T_lk) is sum_i [Re g; Im g] Sigma_i [Re g; Im g]^T with g = c_il h_ik (Ljung 1999,
Sec. 9.4; Pintelon & Schoukens 2012, Sec. 7.2 and 15.3), accumulated over units by three matrix
products. The DC gain is the response at omega = 0 (z = 1, or s = 0 in continuous time).

References
----------
L. Ljung, *System Identification: Theory for the User*, 2nd ed., Prentice Hall, 1999, Sec. 9.4.
R. Pintelon and J. Schoukens, *System Identification: A Frequency Domain Approach*, 2nd ed.,
Wiley-IEEE Press, 2012.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse import linalg as splinalg

from plantwise.errors import ModelError, NumericalError, StabilityError, StructureError
from plantwise.linalg.chunks import progress_bar
from plantwise.models import FrequencyResponse, PolynomialModel
from plantwise.models.lti import as_frequencies
from plantwise.validation import check_order, check_rng

__all__ = ["PlantResponseUncertainty", "delta_method", "monte_carlo_response", "plant_response"]

_PIVOT_RCOND = 1e-14


@dataclass(frozen=True)
class PlantResponseUncertainty:
    """Plant-wide DC gains and frequency responses with their uncertainty.

    Attributes
    ----------
    inputs, outputs : tuple of str
        External inputs w (columns) and outputs z (rows) of the channels.
    dcgain, dcgain_std : ndarray (outputs, inputs)
        DC gain and its standard deviation: the nominal gain and its first-order std
        (``method="delta"``), or the sample mean and std over the draws (``"monte carlo"``).
    omega : ndarray (n_omega,)
        Frequencies in rad/s.
    response : ndarray of complex (n_omega, outputs, inputs)
        T(e^{i omega Ts}) (or T(i omega)): nominal, or the sample mean.
    response_std : ndarray (n_omega, outputs, inputs)
        Standard deviation of |T|.
    response_covariance : ndarray (n_omega, outputs, inputs, 2, 2) or None
        Covariance of (Re T, Im T) (None from ``delta_method(covariance=False)``).
    uncertain_units : tuple of str
        Active polynomial units with a parameter covariance: those propagated (or drawn).
    fixed_units : tuple of str
        Active units held at their model: state-space units and polynomial units without covariance.
    method : {"delta", "monte carlo"}
    draws : int
        Monte Carlo draws (0 for the delta method).
    """

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    dcgain: np.ndarray
    dcgain_std: np.ndarray
    omega: np.ndarray
    response: np.ndarray
    response_std: np.ndarray
    response_covariance: np.ndarray | None
    uncertain_units: tuple[str, ...]
    fixed_units: tuple[str, ...]
    method: str
    draws: int = 0

    def frequency_response(self) -> FrequencyResponse:
        """The response with its (Re, Im) covariance, for bands and phase uncertainty.

        Returns
        -------
        FrequencyResponse
            ``magnitude_band(level)``, ``std_phase`` and the other derived quantities.
        """
        return FrequencyResponse(self.omega, self.response, self.response_covariance)


# ----------------------------------------------------------------------------- polynomial rows
def _row_values(model: PolynomialModel, theta: np.ndarray, x: np.ndarray) -> np.ndarray:
    """[P, -Q_1, ..., -Q_m] of the unit's row at points x for parameter rows theta: (n, len(x), 1 + m)."""
    parts = _parts(model, theta)
    powers = _powers(model, x)
    a_val = 1.0 + parts["a"] @ powers[1: model.na + 1]
    b_val = [b @ powers[k: k + b.shape[1]] for b, k in zip(parts["b"], model.nk)]
    f_val = [1.0 + f @ powers[1: f.shape[1] + 1] for f in parts["f"]]
    out = np.empty((theta.shape[0], x.size, 1 + model.n_inputs), dtype=np.result_type(x, float))
    out[:, :, 0] = a_val * _product(f_val, ())
    for j, b in enumerate(b_val):
        out[:, :, 1 + j] = -b * _product(f_val, (j,))
    return out


def _row_jacobian(model: PolynomialModel, x: np.ndarray) -> np.ndarray:
    """d [P, -Q_1, ..., -Q_m] / d theta at the model's parameters: (len(x), 1 + m, n_params).

    The row is multilinear in the factors A, B_j, F_j, so each derivative replaces one factor by
    the power x^k of the coefficient (C and D do not enter the deterministic part: zero columns).
    """
    theta = model.parameters[None, :]
    parts = _parts(model, theta)
    powers = _powers(model, x)
    a_val = (1.0 + parts["a"] @ powers[1: model.na + 1])[0]
    b_val = [(b @ powers[k: k + b.shape[1]])[0] for b, k in zip(parts["b"], model.nk)]
    f_val = [(1.0 + f @ powers[1: f.shape[1] + 1])[0] for f in parts["f"]]
    m = model.n_inputs
    jac = np.zeros((x.size, 1 + m, model.n_params), dtype=np.result_type(x, float))
    offsets = _offsets(model)
    jac[:, 0, : model.na] = (powers[1: model.na + 1] * _product(f_val, ())).T
    for j in range(m):
        lo = offsets["b"][j]
        nb = model.nb[j]
        jac[:, 1 + j, lo: lo + nb] = -(powers[model.nk[j]: model.nk[j] + nb] * _product(f_val, (j,))).T
        lo_f = offsets["f"][j]
        nf = model.nf[j]
        if nf:
            fk = powers[1: nf + 1]
            jac[:, 0, lo_f: lo_f + nf] = (fk * (a_val * _product(f_val, (j,)))).T
            for i in range(m):
                if i != j:
                    jac[:, 1 + i, lo_f: lo_f + nf] = -(fk * (b_val[i] * _product(f_val, (i, j)))).T
    return jac


def _offsets(model: PolynomialModel) -> dict[str, list[int]]:
    """Start of each input's b and f coefficients in theta (``getpvec`` order: a, b_j, c, d, f_j)."""
    b = np.cumsum([model.na, *model.nb]).tolist()
    f = np.cumsum([model.na + sum(model.nb) + model.nc + model.nd, *model.nf]).tolist()
    return {"b": b[:-1], "f": f[:-1]}


def _parts(model: PolynomialModel, theta: np.ndarray) -> dict[str, Any]:
    off = _offsets(model)
    return {"a": theta[:, : model.na],
            "b": [theta[:, lo: lo + nb] for lo, nb in zip(off["b"], model.nb)],
            "f": [theta[:, lo: lo + nf] for lo, nf in zip(off["f"], model.nf)]}


def _powers(model: PolynomialModel, x: np.ndarray) -> np.ndarray:
    size = max([model.na, *(k + n for k, n in zip(model.nk, model.nb)), *model.nf]) + 1
    return x[None, :] ** np.arange(size)[:, None]


def _product(values: Sequence[np.ndarray], skip: tuple[int, ...]) -> np.ndarray | float:
    out: np.ndarray | float = 1.0
    for j, v in enumerate(values):
        if j not in skip:
            out = out * v
    return out


# ----------------------------------------------------------------------------- the sparse form
@dataclass(frozen=True)
class _Unit:
    """A polynomial unit's row: its position, signals and slots in the matrix data."""

    name: str
    model: PolynomialModel
    row: int
    signals: np.ndarray  # (1 + m,) unknowns: y, u_1, ..., u_m
    slots: np.ndarray  # (1 + m,) positions of its row's entries in the CSC data


@dataclass(frozen=True)
class _SparseForm:
    """S(z) = const + z * zcoef with the polynomial units' rows, in CSC order; R, L_zy, L_zw."""

    size: int
    indices: np.ndarray
    indptr: np.ndarray
    const: np.ndarray
    zcoef: np.ndarray
    units: tuple[_Unit, ...]
    R: np.ndarray  # (size, n_w) dense
    y_rows: np.ndarray  # unknowns of the unit outputs y, in conn.y order
    L_zy: sp.csr_array  # (n_z, n_y) of the selected outputs
    L_zw: np.ndarray  # (n_z, n_w)
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    fixed: tuple[str, ...]
    Ts: float | None

    @property
    def uncertain(self) -> tuple[_Unit, ...]:
        return tuple(u for u in self.units if u.model.has_covariance)

    def points(self, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(z, x): z = e^{i omega Ts} (s = i omega) for state rows, x = z^-1 (1 in continuous time)."""
        if self.Ts is None:
            z = 1j * omega
            return np.where(omega == 0, 0.0, z), np.ones(omega.size)
        z = np.exp(1j * omega * self.Ts)
        z = np.where(omega == 0, 1.0 + 0j, z)
        return z, np.conj(z)

    def data(self, z: complex, rows: Sequence[np.ndarray]) -> np.ndarray:
        """Matrix data at one point with the polynomial rows ``rows[i]`` (1 + m_i values each)."""
        values = self.const + z * self.zcoef
        for unit, row in zip(self.units, rows):
            values[unit.slots] = row
        return values

    def factor(self, values: np.ndarray, omega: float) -> Any:
        """Sparse LU of S; a singular S is a pole of the plant on the unit circle, or a loop."""
        real = not np.any(values.imag)
        matrix = sp.csc_array((values.real.copy() if real else values, self.indices, self.indptr),
                              shape=(self.size, self.size))
        where = "z = 1 (the DC gain)" if omega == 0 else f"omega = {omega:.6g} rad/s"
        message = (f"the plant-wide response is singular at {where}: the plant has a pole there (at omega = 0: "
                   "it integrates; close a level or pressure loop, or leave omega = 0 out), or a loop of "
                   "direct feedthrough has no unique solution (plant.global_model() names its units).")
        try:
            lu = splinalg.splu(matrix)
        except RuntimeError:
            raise StabilityError(message) from None
        pivots = np.abs(lu.U.diagonal())
        if not np.all(np.isfinite(pivots)) or pivots.min() <= _PIVOT_RCOND * max(pivots.max(), 1.0):
            raise StabilityError(message)
        return lu

    def response(self, V: np.ndarray) -> np.ndarray:
        return self.L_zw + self.L_zy @ V[self.y_rows]


def _select(names: Sequence[str] | None, available: tuple[str, ...], what: str) -> list[int]:
    if names is None:
        return list(range(len(available)))
    if isinstance(names, str):
        names = [names]
    index = {n: k for k, n in enumerate(available)}
    unknown = [n for n in names if n not in index]
    if unknown or not len(names):
        raise StructureError(f"{what} {unknown or list(names)} are not external {what} of the plant; "
                             f"choose from {list(available)}.")
    return [index[n] for n in names]


def _sparse_form(plant: Any, outputs: Sequence[str] | None, inputs: Sequence[str] | None) -> _SparseForm:
    """The unknowns [x (state-space units); u; y] and the rows that determine them (module notes)."""
    from plantwise.plant import Plant

    if not isinstance(plant, Plant):
        raise StructureError(f"needs a Plant; got {type(plant).__name__}.")
    missing = [n for n, s in plant.submodels.items() if s.active and s.model is None]
    if missing:
        raise StructureError(f"submodels {missing} have no model yet; identify them (replace_submodel) "
                             "or switch them off.")
    conn = plant.interconnection()
    active = [plant[n] for n in plant.active_submodels]
    poly = [s for s in active if isinstance(s.polynomial, PolynomialModel)]
    n_x = sum(s.model.n_states for s in active if s not in poly)
    n_u, n_y = len(conn.u), len(conn.y)
    size = n_x + n_u + n_y
    u_of = {name: n_x + k for k, name in enumerate(conn.u)}
    y_of = {name: n_x + n_u + k for k, name in enumerate(conn.y)}
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    const: list[np.ndarray] = []
    zcoef: list[np.ndarray] = []

    def add(r: Any, c: Any, v: Any, zc: Any = 0.0) -> None:
        r, c = np.atleast_1d(np.asarray(r, dtype=np.int64)), np.atleast_1d(np.asarray(c, dtype=np.int64))
        rows.append(r), cols.append(c)
        const.append(np.broadcast_to(np.asarray(v, dtype=float), r.shape).astype(float))
        zcoef.append(np.broadcast_to(np.asarray(zc, dtype=float), r.shape).astype(float))

    def block(row0: Sequence[int], col0: Sequence[int], M: Any, sign: float) -> None:
        M = M.toarray() if sp.issparse(M) else np.asarray(M, dtype=float)
        i, j = np.nonzero(M)
        add(np.asarray(row0)[i], np.asarray(col0)[j], sign * M[i, j])

    poly_specs = []
    x0 = 0
    for s in active:
        u = [u_of[s.signal(i)] for i in s.inputs]
        y = [y_of[s.signal(o)] for o in s.outputs]
        if s in poly:
            if len(y) != 1:
                raise ModelError(f"submodel {s.name!r}: a polynomial unit has one output; got {len(y)}.")
            start = sum(c.size for c in cols)
            add([y[0]] * (1 + len(u)), [y[0], *u], 0.0)
            poly_specs.append((s, y[0], np.asarray([y[0], *u]), np.arange(start, start + 1 + len(u))))
            continue
        m = s.model
        x = list(range(x0, x0 + m.n_states))
        x0 += m.n_states
        A = m.A.toarray() if sp.issparse(m.A) else np.asarray(m.A, dtype=float)
        off = A - np.diag(np.diag(A))
        block(x, x, off, -1.0)
        add(x, x, -np.diag(A), 1.0)  # the whole diagonal z - a_kk, also where a_kk = 0
        block(x, u, m.B, -1.0)
        add(y, y, 1.0)
        block(y, x, m.C, -1.0)
        block(y, u, m.D, -1.0)
    u_rows = np.arange(n_x, n_x + n_u)
    add(u_rows, u_rows, 1.0)
    L_uy = sp.coo_array(conn.L_uy)
    add(n_x + L_uy.row, n_x + n_u + L_uy.col, -L_uy.data)

    r_all, c_all = np.concatenate(rows), np.concatenate(cols)
    order = np.lexsort((r_all, c_all))  # CSC: by column, then row
    if np.any((np.diff(c_all[order]) == 0) & (np.diff(r_all[order]) == 0)):
        raise NumericalError("internal: repeated entries in the sparse plant form.")
    position = np.empty_like(order)
    position[order] = np.arange(order.size)
    indptr = np.zeros(size + 1, dtype=np.int64)
    np.add.at(indptr, c_all + 1, 1)
    units = tuple(_Unit(s.name, s.polynomial, row, signals, position[slots]) for s, row, signals, slots in poly_specs)

    keep_z = _select(outputs, conn.z, "outputs")
    keep_w = _select(inputs, conn.w, "inputs")
    R = np.zeros((size, len(keep_w)))
    L_uw = conn.L_uw.toarray()[:, keep_w]
    R[n_x: n_x + n_u] = L_uw
    fixed = tuple(s.name for s in active if s not in poly) + tuple(u.name for u in units if not u.model.has_covariance)
    return _SparseForm(size, r_all[order], np.cumsum(indptr), np.concatenate(const)[order],
                       np.concatenate(zcoef)[order], units, R, np.arange(n_x + n_u, size),
                       sp.csr_array(conn.L_zy[keep_z]), conn.L_zw.toarray()[np.ix_(keep_z, keep_w)],
                       inputs=tuple(conn.w[k] for k in keep_w), outputs=tuple(conn.z[k] for k in keep_z),
                       fixed=fixed, Ts=plant.Ts)


def _grid(form: _SparseForm, omega: Any, n_omega: int = 60) -> np.ndarray:
    if omega is None:
        top = np.pi / form.Ts if form.Ts else 100.0
        return np.logspace(-3, np.log10(top), n_omega)
    w = as_frequencies(omega)
    if np.any(w < 0):
        raise ModelError("omega must be >= 0 rad/s.")
    return w


def _nominal_rows(form: _SparseForm, x: np.ndarray) -> list[np.ndarray]:
    return [_row_values(u.model, u.model.parameters[None, :], x)[0] for u in form.units]


def _finish(form: _SparseForm, omega: np.ndarray, response: np.ndarray, dc_variance: np.ndarray,
            cov: np.ndarray | None, std_mag: np.ndarray, method: str, draws: int) -> PlantResponseUncertainty:
    """Split the DC point (first) from the frequency grid."""
    return PlantResponseUncertainty(
        form.inputs, form.outputs, response[0].real.copy(), np.sqrt(np.maximum(dc_variance, 0.0)),
        omega, response[1:], std_mag[1:], None if cov is None else cov[1:], tuple(u.name for u in form.uncertain),
        form.fixed, method, draws)


# ----------------------------------------------------------------------------- public functions
def plant_response(plant: Any, omega: Any = None, outputs: Sequence[str] | None = None,
                   inputs: Sequence[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """DC gains and frequency response of the plant by one sparse solve per frequency.

    Parameters
    ----------
    plant : Plant
        Every active unit identified; inputs connected.
    omega : array_like, optional
        Frequencies in rad/s (>= 0); default 60 log-spaced up to Nyquist.
    outputs, inputs : sequence of str, optional
        External outputs and inputs of the channels (default all).

    Returns
    -------
    dcgain : ndarray (outputs, inputs)
    response : ndarray of complex (n_omega, outputs, inputs)

    Raises
    ------
    StabilityError
        The response is singular at a frequency (a pole of the plant there, e.g. an integrating
        plant at omega = 0).
    StructureError
        Unidentified or unconnected units, unknown output or input names.

    Notes
    -----
    The sparse form of the module notes; no plant-wide state-space model is assembled. Equals
    ``plant.global_model().freqresp(omega)`` and ``.dcgain()`` up to rounding.
    """
    form = _sparse_form(plant, outputs, inputs)
    w = np.r_[0.0, _grid(form, omega)]
    z, x = form.points(w)
    rows = _nominal_rows(form, x)
    out = np.empty((w.size, len(form.outputs), len(form.inputs)), dtype=complex)
    for f in range(w.size):
        lu = form.factor(form.data(z[f], [r[f] for r in rows]), w[f])
        out[f] = form.response(lu.solve(form.R.astype(lu.U.dtype)))
    return out[0].real.copy(), out[1:]


def delta_method(plant: Any, omega: Any = None, outputs: Sequence[str] | None = None,
                 inputs: Sequence[str] | None = None, progress: bool = False,
                 covariance: bool = True) -> PlantResponseUncertainty:
    """First-order (delta-method) uncertainty of the plant-wide DC gains and frequency responses.

    Parameters
    ----------
    plant : Plant
        Active units identified and connected. Polynomial units with a parameter covariance
        s^2 P are uncertain (independent of each other); state-space units and polynomial
        units without covariance are held fixed.
    omega : array_like, optional
        Frequencies in rad/s (>= 0); default 60 log-spaced from 1e-3 to Nyquist (pi / Ts).
        An empty sequence gives the DC gains only.
    outputs, inputs : sequence of str, optional
        External outputs and inputs of the channels (default all).
    progress : bool, default False
        Show a progress bar over the frequencies (tqdm).
    covariance : bool, default True
        Keep the (Re, Im) covariance of every channel at every frequency; without, only the
        standard deviations of |T| (``response_covariance`` None): a quarter of the memory, for
        plants of many channels.

    Returns
    -------
    PlantResponseUncertainty
        Nominal DC gains and responses with first-order standard deviations (``method="delta"``).

    Raises
    ------
    StabilityError
        The response is singular at a frequency (a pole there; at omega = 0 an integrating plant).
    StructureError
        Unidentified or unconnected units, unknown output or input names.

    Notes
    -----
    Seed Sec. 2.3-2.4; the algorithm is the module's: per frequency one sparse LU of the plant's
    signal equations S(z), reused for the forward solve (n_w columns) and for the gradients'
    output weights, by the adjoint (n_z columns) when there are fewer outputs than uncertain
    units and by forward solves from the units' rows otherwise. Cost: per frequency one LU, n_w +
    min(n_z, n_units) solves and O(n_units (n_z + n_w) d + n_units n_z n_w) dense work (d the
    largest parameter count of a unit); no plant-wide model and no Leibniz expansion. The mean is
    the nominal response (first order): the bias of the exact moments is second order
    (:func:`plantwise.combine.propagate`).

    References
    ----------
    L. Ljung, *System Identification*, 2nd ed., 1999, Sec. 9.4 (Gauss approximation formula).
    R. Pintelon and J. Schoukens, *System Identification: A Frequency Domain Approach*, 2nd ed.,
    2012, Sec. 7.2 (uncertainty of the estimated transfer function).

    Examples
    --------
    >>> from plantwise.models import ARX
    >>> from plantwise.plant import Plant
    >>> p = Plant(Ts=1.0)
    >>> p.add_input("w")
    >>> p.add_submodel("G", ARX(a=[1, -0.5], b=[[1.0]], covariance=[[1e-4, 0], [0, 1e-4]],
    ...                         input_names=["u"], output_names=["y"]))
    >>> p.connect("G.u", "w")
    >>> p.add_output("z", "G.y")
    >>> r = delta_method(p, omega=[])
    >>> r.dcgain.round(6), r.dcgain_std.round(6)
    (array([[2.]]), array([[0.044721]]))
    """
    form = _sparse_form(plant, outputs, inputs)
    w = np.r_[0.0, _grid(form, omega)]
    z, x = form.points(w)
    rows = _nominal_rows(form, x)
    n_z, n_w = len(form.outputs), len(form.inputs)
    response = np.empty((w.size, n_z, n_w), dtype=complex)
    cov = np.zeros((w.size if covariance else 1, n_z, n_w, 2, 2))
    std = np.zeros((w.size, n_z, n_w))
    dc_variance = np.zeros((n_z, n_w))
    uncertain = form.uncertain
    if uncertain:
        d_max = max(u.model.n_params for u in uncertain)
        m_max = max(u.signals.size for u in uncertain)
        # units padded to a common signal and parameter count: a dummy zero unknown, zero covariance
        signals = np.full((len(uncertain), m_max), form.size)
        jac = np.zeros((len(uncertain), w.size, m_max, d_max), dtype=complex)
        sigma = np.zeros((len(uncertain), d_max, d_max))
        for k, u in enumerate(uncertain):
            signals[k, : u.signals.size] = u.signals
            jac[k, :, : u.signals.size, : u.model.n_params] = _row_jacobian(u.model, x)
            sigma[k, : u.model.n_params, : u.model.n_params] = u.model.covariance
        unit_rows = np.array([u.row for u in uncertain])
        adjoint = n_z <= len(uncertain)
        if adjoint:
            weights = np.zeros((form.size, n_z))
            weights[form.y_rows] = form.L_zy.T.toarray()
        else:
            weights = np.zeros((form.size, len(uncertain)))
            weights[unit_rows, np.arange(len(uncertain))] = 1.0
    with progress_bar(w.size, progress, "frequencies") as bar:
        for f in range(w.size):
            lu = form.factor(form.data(z[f], [r[f] for r in rows]), w[f])
            dtype = lu.U.dtype
            V = lu.solve(form.R.astype(dtype))
            response[f] = form.response(V)
            cov_f = cov[f if covariance else 0]
            if uncertain:
                if adjoint:
                    c = -lu.solve(weights.astype(dtype), trans="T")[unit_rows]  # (U, n_z)
                else:
                    W = lu.solve(weights.astype(dtype))
                    c = -(form.L_zy @ W[form.y_rows]).T
                v = np.vstack([V, np.zeros((1, n_w), dtype=V.dtype)])[signals]  # (U, m, n_w)
                h = np.einsum("umd,umk->ukd", jac[:, f], v)  # (U, n_w, d)
                hr, hi = h.real, h.imag
                a = np.einsum("ukd,ude,uke->uk", hr, sigma, hr)
                b = np.einsum("ukd,ude,uke->uk", hr, sigma, hi)
                e = np.einsum("ukd,ude,uke->uk", hi, sigma, hi)
                cr, ci = c.real, c.imag
                K = np.vstack([cr * cr, cr * ci, ci * ci]).T  # (n_z, 3U)
                cov_f[..., 0, 0] = K @ np.vstack([a, -2 * b, e])
                cov_f[..., 1, 1] = K @ np.vstack([e, 2 * b, a])
                cov_f[..., 0, 1] = cov_f[..., 1, 0] = K @ np.vstack([b, a - e, -b])
            std[f] = _magnitude_std(response[f], cov_f)
            if f == 0:
                dc_variance = cov_f[..., 0, 0].copy()
            bar.update(1)
    return _finish(form, w[1:], response, dc_variance, cov if covariance else None, std, "delta", 0)


def _magnitude_std(response: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """First-order std of |T| from the (Re, Im) covariance."""
    mag = np.maximum(np.abs(response), np.finfo(float).tiny)
    gr, gi = response.real / mag, response.imag / mag
    var = gr**2 * cov[..., 0, 0] + 2 * gr * gi * cov[..., 0, 1] + gi**2 * cov[..., 1, 1]
    return np.sqrt(np.maximum(var, 0.0))


# ----------------------------------------------------------------------------- Monte Carlo
@dataclass(frozen=True)
class _Moments:
    """Count, means of (Re, Im, |.|) and their central sums (per entry), central cross sum of Re, Im."""

    n: int
    mean: np.ndarray  # (..., 3)
    M2: np.ndarray  # (..., 3)
    C: np.ndarray  # (...)

    @staticmethod
    def of(samples: Iterator[np.ndarray], shape: tuple[int, ...]) -> _Moments:
        """Welford's one-pass update over complex samples of ``shape`` (Welford 1962)."""
        n, mean, M2, C = 0, np.zeros((*shape, 3)), np.zeros((*shape, 3)), np.zeros(shape)
        for value in samples:
            x = np.stack([value.real, value.imag, np.abs(value)], axis=-1)
            n += 1
            delta = x - mean
            mean += delta / n
            after = x - mean
            M2 += delta * after
            C += delta[..., 0] * after[..., 1]
        return _Moments(n, mean, M2, C)

    def merge(self, other: _Moments) -> _Moments:
        """Pairwise update of the central sums (Chan, Golub & LeVeque 1979)."""
        if self.n == 0:
            return other
        n = self.n + other.n
        delta = other.mean - self.mean
        w = self.n * other.n / n
        return _Moments(n, self.mean + delta * other.n / n, self.M2 + other.M2 + delta**2 * w,
                        self.C + other.C + delta[..., 0] * delta[..., 1] * w)


def _mc_batch(form: _SparseForm, omega: np.ndarray, seed: Any, size: int) -> _Moments:
    """``size`` draws of every uncertain unit (PolynomialModel.sample) and the response of each draw."""
    gen = np.random.default_rng(seed)
    z, x = form.points(omega)
    nominal = _nominal_rows(form, x)
    drawn = {u.name: _row_values(u.model, u.model.sample(size, gen), x) for u in form.uncertain}
    shape = (omega.size, len(form.outputs), len(form.inputs))

    def responses() -> Iterator[np.ndarray]:
        for k in range(size):
            rows = [drawn[u.name][k] if u.name in drawn else r for u, r in zip(form.units, nominal)]
            out = np.empty(shape, dtype=complex)
            for f in range(omega.size):
                lu = form.factor(form.data(z[f], [r[f] for r in rows]), omega[f])
                out[f] = form.response(lu.solve(form.R.astype(lu.U.dtype)))
            yield out

    return _Moments.of(responses(), shape)


def monte_carlo_response(plant: Any, draws: int, omega: Any = None, outputs: Sequence[str] | None = None,
                         inputs: Sequence[str] | None = None, rng: np.random.Generator | int = 0,
                         client: Any = None, batch_size: int = 250, progress: bool = False) -> PlantResponseUncertainty:
    """Monte Carlo of the plant-wide DC gains and frequency responses on the sparse form.

    Parameters
    ----------
    plant : Plant
        As for :func:`delta_method`.
    draws : int
        Number of draws (>= 2).
    omega : array_like, optional
        As for :func:`delta_method` (empty: DC gains only).
    outputs, inputs : sequence of str, optional
        External outputs and inputs of the channels (default all).
    rng : Generator or int, default 0
        Source of one spawned seed per batch; the result does not depend on ``client``.
    client : dask.distributed.Client, optional
        Run the batches as Dask tasks (the sparse form is scattered once); otherwise here.
    batch_size : int, default 250
        Draws per batch (task).
    progress : bool, default False
        Show a progress bar over the batches (tqdm).

    Returns
    -------
    PlantResponseUncertainty
        Sample means and standard deviations (``method="monte carlo"``, ``draws``): DC gain,
        response (complex mean), std of |T|, covariance of (Re T, Im T). The relative standard
        error of a std is about 1 / sqrt(2 (draws - 1)) for Gaussian spreads.

    Raises
    ------
    StabilityError
        A draw's response is singular at a frequency (a drawn pole on the unit circle).
    StructureError
        As for :func:`delta_method`.

    Notes
    -----
    Each draw takes every uncertain unit's parameters from N(theta_hat, s^2 P) by
    :meth:`PolynomialModel.sample` (the parameters :meth:`~PolynomialModel.sample_models` builds
    its models from) and evaluates the response through the same sparse LU as
    :func:`delta_method`: no plant-wide model per draw. Draws are not screened for stability:
    their transfer functions are evaluated as they are; with uncertainty small enough for the
    first-order results to matter, a stable nominal plant stays stable. Moments are accumulated
    in one pass per batch (Welford) and merged across batches (Chan et al. 1979).
    """
    draws = check_order(draws, "draws", 2)
    batch_size = check_order(batch_size, "batch_size", 1)
    form = _sparse_form(plant, outputs, inputs)
    w = np.r_[0.0, _grid(form, omega)]
    gen = check_rng(rng)
    seeds = np.random.SeedSequence(int(gen.integers(2**63))).spawn(-(-draws // batch_size))
    sizes = [min(batch_size, draws - k * batch_size) for k in range(len(seeds))]
    if client is not None:
        form_future = client.scatter(form, broadcast=True)
        futures = [client.submit(_mc_batch, form_future, w, seed, size, pure=False) for seed, size in zip(seeds, sizes)]
        from dask.distributed import as_completed

        iterator: Iterator[_Moments] = (f.result() for f in as_completed(futures))
    else:
        iterator = (_mc_batch(form, w, seed, size) for seed, size in zip(seeds, sizes))
    shape = (w.size, len(form.outputs), len(form.inputs))
    total = _Moments(0, np.zeros((*shape, 3)), np.zeros((*shape, 3)), np.zeros(shape))
    with progress_bar(len(seeds), progress, "batches") as bar:
        for result in iterator:
            total = total.merge(result)
            bar.update(1)
    var = total.M2 / (total.n - 1)
    cov = np.empty((*shape, 2, 2))
    cov[..., 0, 0], cov[..., 1, 1] = var[..., 0], var[..., 1]
    cov[..., 0, 1] = cov[..., 1, 0] = total.C / (total.n - 1)
    response = total.mean[..., 0] + 1j * total.mean[..., 1]
    return _finish(form, w[1:], response, cov[0, ..., 0, 0], cov, np.sqrt(var[..., 2]), "monte carlo", total.n)
