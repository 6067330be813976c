"""Uncertainty of a plant-wide model assembled from uncertain submodels (seed Sec. 2.3, [HPL2]).

Submodel i is a MISO polynomial model A_i y_i = sum_p B_ip u_ip with Gaussian parameters
theta_i (jointly Gaussian across submodels, block-diagonal or with given cross-covariances).
With the plant's interconnection u = L_uw w + L_uy y, z = L_zw w + L_zy y and the polynomial
matrices A = diag(A_i), B = blockdiag(B_i), M = A - B L_uy, the transfer function from w_k to
z_l is N_lk / det M with, by the Schur complement,

    N_lk = det [[M, B L_uw e_k], [-e_l^T L_zy, L_zw[l, k]]].

Every row of these matrices belongs to one submodel and is affine in its parameters, so each
Leibniz term of the determinants is a constant times a convolution of one affine factor per
submodel: the global coefficients are sums of convolutions of submodel coefficient vectors,
as the seed says. Their exact mean and covariance ("proper connection") follow term pair by
term pair: submodels in different correlation groups are independent, so the expectation of
a product factors over groups, each group's factor being a moment tensor by Isserlis'
theorem (:mod:`plantwise.combine.moments`). The "simple connection" evaluates the same
expansion at the parameter means; for independent submodels its coefficient means are then
exact (the expansion is multilinear), but with correlated submodels in one product they are
biased, and its first-order (delta-method) covariance misses the product terms.

Only the submodels on a path from w_k to z_l enter the channel: the others (and the strongly
connected parts they form) cancel exactly from numerator and denominator.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal

from plantwise.combine.moments import collapse_convolution, gaussian_moment
from plantwise.errors import ModelError, StructureError
from plantwise.models import PolynomialModel, UncertainTransferFunction
from plantwise.validation import check_covariance, check_order, check_rng

__all__ = [
    "Propagation",
    "MonteCarloResult",
    "propagate",
    "monte_carlo",
]

_MAX_TERMS = 20_000


# ----------------------------------------------------------------------------- the expansion
@dataclass(frozen=True)
class _Unit:
    """One submodel as affine maps of x = [1; theta] to its polynomials (powers of q^-1)."""

    name: str
    mean: np.ndarray
    A: np.ndarray  # (len_A, 1 + d)
    B: tuple[np.ndarray, ...]  # per input (len_Bp, 1 + d)
    inputs: tuple[str, ...]
    output: str


def _unit(name: str, model: PolynomialModel, inputs: Sequence[str], output: str) -> _Unit:
    if not isinstance(model, PolynomialModel):
        raise ModelError(f"submodel {name!r} is not a polynomial model; propagate needs ARX/FIR models with covariance.")
    if not model.has_covariance:
        raise ModelError(f"submodel {name!r} carries no parameter covariance (theta ~ N(theta, s^2 P)).")
    nf, na = sum(model.nf), model.na
    if nf and (model.n_inputs > 1 or na):
        raise ModelError(f"submodel {name!r}: only ARX/FIR/ARMAX (B/A) or SISO OE (B/F) models have coefficients "
                         "linear in their parameters; convert it first.")
    d = model.n_params
    theta = model.parameters
    offsets = np.cumsum([na, *model.nb])
    if nf:  # SISO OE: the denominator is F, its parameters last
        den_index = list(range(d - model.nf[0], d))
    else:
        den_index = list(range(na))
    A = np.zeros((len(den_index) + 1, d + 1))
    A[0, 0] = 1.0
    for i, k in enumerate(den_index, start=1):
        A[i, 1 + k] = 1.0
    B = []
    for j in range(model.n_inputs):
        T = np.zeros((model.nk[j] + model.nb[j], d + 1))
        for i in range(model.nb[j]):
            T[model.nk[j] + i, 1 + offsets[j] + i] = 1.0
        B.append(T)
    return _Unit(name, theta, A, tuple(B), tuple(inputs), output)


def _combine(maps: Sequence[tuple[float, np.ndarray]]) -> np.ndarray | None:
    """sum_k g_k T_k of affine maps of different lengths; None when every gain is zero."""
    maps = [(g, T) for g, T in maps if g != 0 and T.shape[0]]
    if not maps:
        return None
    out = np.zeros((max(T.shape[0] for _, T in maps), maps[0][1].shape[1]))
    for g, T in maps:
        out[: T.shape[0]] += g * T
    return out if np.any(out) else None


@dataclass(frozen=True)
class _Polynomial:
    """sum_t kappa_t conv_i (F_ti x_i): ``factors[t][i]`` indexes ``entries[i]``."""

    kappa: np.ndarray
    factors: np.ndarray  # (n_terms, n_units) int: column chosen in each unit's row
    entries: tuple[dict[int, np.ndarray], ...]  # per unit row: column -> affine map

    @property
    def length(self) -> int:
        if not self.kappa.size:
            return 1
        return int(max(sum(self.entries[i][c].shape[0] - 1 for i, c in enumerate(row)) + 1 for row in self.factors))


def _leibniz(entries: Sequence[Mapping[int, np.ndarray]], last: Mapping[int, float] | None,
             size: int) -> tuple[np.ndarray, np.ndarray]:
    """Terms of det of the matrix whose unit rows hold ``entries`` (col -> map) and constant last row."""
    kappa, choice = [], []
    used = [False] * size
    pick = [0] * len(entries)

    def walk(r: int, sign: float) -> None:
        if len(kappa) > _MAX_TERMS:
            raise StructureError(
                f"the interconnection's determinant has more than {_MAX_TERMS} terms (densely coupled loops); "
                "use monte_carlo() for this plant."
            )
        if r == len(entries):
            if last is None:
                kappa.append(sign), choice.append(pick.copy())
                return
            col = used.index(False)
            gain = last.get(col, 0.0)
            if gain:
                kappa.append(sign * (-1.0) ** sum(used[col + 1:]) * gain), choice.append(pick.copy())
            return
        for col in sorted(entries[r]):
            if used[col]:
                continue
            # sign of the permutation: count later-placed columns already used to the right
            inversions = sum(used[col + 1:])
            used[col] = True
            pick[r] = col
            walk(r + 1, sign * (-1.0) ** inversions)
            used[col] = False

    walk(0, 1.0)
    return np.asarray(kappa, dtype=float), np.asarray(choice, dtype=int).reshape(len(kappa), len(entries))


def _evaluate(poly: _Polynomial, x: Sequence[np.ndarray], n: int = 1) -> np.ndarray:
    """Coefficients of the polynomial at n parameter draws x[i] (n, 1 + d_i); returns (n, length)."""
    out = np.zeros((n, poly.length))
    for kappa, row in zip(poly.kappa, poly.factors):
        acc = np.ones((n, 1))
        for i, col in enumerate(row):
            acc = _batch_convolve(acc, x[i] @ poly.entries[i][col].T)
        out[:, : acc.shape[1]] += kappa * acc
    return out


def _batch_convolve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros((a.shape[0], a.shape[1] + b.shape[1] - 1))
    for k in range(b.shape[1]):
        out[:, k: k + a.shape[1]] += a * b[:, k: k + 1]
    return out


class _Joint:
    """Joint Gaussian of the channel's units, split into independent correlation groups."""

    def __init__(self, units: Sequence[_Unit], covariances: Mapping[tuple[str, str], np.ndarray]) -> None:
        self.units = list(units)
        index = {u.name: k for k, u in enumerate(units)}
        parent = list(range(len(units)))

        def find(k: int) -> int:
            while parent[k] != k:
                parent[k] = parent[parent[k]]
                k = parent[k]
            return k

        for (a, b), block in covariances.items():
            if a != b and a in index and b in index and np.any(block):
                parent[find(index[a])] = find(index[b])
        groups: dict[int, list[int]] = {}
        for k in range(len(units)):
            groups.setdefault(find(k), []).append(k)
        self.groups = list(groups.values())
        self.group_stats = []
        for members in self.groups:
            names = [units[k].name for k in members]
            mean = np.concatenate([units[k].mean for k in members])
            blocks = [[_block(covariances, a, b, units[index[a]].mean.size, units[index[b]].mean.size)
                       for b in names] for a in names]
            self.group_stats.append((mean, np.block(blocks)))

    def slots(self, g: int, poly: _Polynomial, row: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Affine slots (L, c) in the group's stacked parameters for the factors of one term."""
        members = self.groups[g]
        sizes = [self.units[k].mean.size for k in members]
        offsets = np.cumsum([0, *sizes])
        out = []
        for pos, k in enumerate(members):
            T = poly.entries[k][row[k]]
            L = np.zeros((T.shape[0], offsets[-1]))
            L[:, offsets[pos]: offsets[pos + 1]] = T[:, 1:]
            out.append((L, T[:, 0]))
        return out


def _block(covariances: Mapping[tuple[str, str], np.ndarray], a: str, b: str, na: int, nb: int) -> np.ndarray:
    if (a, b) in covariances:
        return covariances[(a, b)]
    if (b, a) in covariances:
        return covariances[(b, a)].T
    return np.zeros((na, nb))


def _mean(poly: _Polynomial, joint: _Joint) -> np.ndarray:
    out = np.zeros(poly.length)
    for kappa, row in zip(poly.kappa, poly.factors):
        acc = np.ones(1)
        for g, (mean, cov) in enumerate(joint.group_stats):
            slots = joint.slots(g, poly, row)
            acc = np.convolve(acc, collapse_convolution(gaussian_moment(slots, mean, cov), (len(slots),)))
        out[: acc.size] += kappa * acc
    return out


def _second_moment(p: _Polynomial, q: _Polynomial, joint: _Joint) -> np.ndarray:
    """E[p q^T] exactly: per term pair, the product over independent groups of their 2-D moments."""
    out = np.zeros((p.length, q.length))
    cache: dict[tuple[int, tuple[int, ...], tuple[int, ...]], np.ndarray] = {}
    keys_p = _group_keys(p, joint)
    keys_q = keys_p if q is p else _group_keys(q, joint)
    for kp, rp, key_p in zip(p.kappa, p.factors, keys_p):
        for kq, rq, key_q in zip(q.kappa, q.factors, keys_q):
            acc = None
            for g, key in enumerate(zip(key_p, key_q)):
                S = cache.get((g, *key))
                if S is None:
                    sp_, sq_ = joint.slots(g, p, rp), joint.slots(g, q, rq)
                    S = collapse_convolution(gaussian_moment(sp_ + sq_, joint.group_stats[g][0],
                                                             joint.group_stats[g][1]), (len(sp_), len(sq_)))
                    cache[(g, *key)] = S
                acc = S if acc is None else _convolve2d(acc, S)
            if acc is None:
                acc = np.ones((1, 1))
            out[: acc.shape[0], : acc.shape[1]] += kp * kq * acc
    return out


def _group_keys(poly: _Polynomial, joint: _Joint) -> list[tuple[tuple[int, ...], ...]]:
    """Per term, the factors it takes from each correlation group (the key of the group's moment)."""
    return [tuple(tuple(row[members].tolist()) for members in joint.groups) for row in poly.factors]


def _convolve2d(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """2-D full convolution; a 1 x 1 factor (every moment at z = 1, constant slots) is a product."""
    if a.size == 1:
        return a[0, 0] * b
    if b.size == 1:
        return a * b[0, 0]
    return signal.convolve2d(a, b)


def _jacobian(poly: _Polynomial, units: Sequence[_Unit]) -> np.ndarray:
    """d coefficients / d theta at the means, (length, sum d_i).

    Each term is multilinear in its factors, so its derivative with respect to theta_i is the
    convolution of the other factors at the means with the linear part of factor i: one pass over
    the terms with leave-one-out products, instead of one expansion per parameter.
    """
    x = [np.r_[1.0, u.mean] for u in units]
    sizes = [u.mean.size for u in units]
    edges = np.cumsum([0, *sizes])
    out = np.zeros((poly.length, edges[-1]))
    n = len(units)
    for kappa, row in zip(poly.kappa, poly.factors):
        maps = [poly.entries[i][col] for i, col in enumerate(row)]
        values = [T @ xi for T, xi in zip(maps, x)]
        prefix = [np.ones(1)]
        for v in values[:-1]:
            prefix.append(np.convolve(prefix[-1], v))
        suffix = np.ones(1)
        for i in range(n - 1, -1, -1):
            if sizes[i]:
                others = np.convolve(prefix[i], suffix)
                block = signal.convolve2d(others[:, None], maps[i][:, 1:])
                out[: block.shape[0], edges[i]: edges[i + 1]] += kappa * block
            suffix = np.convolve(values[i], suffix)
    return out


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class _Channel:
    input: str
    output: str
    units: tuple[_Unit, ...]
    num: _Polynomial
    den: _Polynomial
    scale: float  # D(0) when it is deterministic (strictly proper loops), else 1: both polynomials are divided by it


@dataclass(frozen=True)
class Propagation:
    """Global transfer functions of a plant of uncertain submodels, per (input, output) channel.

    Attributes
    ----------
    proper : dict (w, z) -> UncertainTransferFunction
        Exact coefficient mean and covariance ("proper connection", seed Sec. 2.3).
    simple : dict (w, z) -> UncertainTransferFunction
        Means-only coefficients with the first-order (delta-method) covariance.
    channels : tuple of (str, str)
        The (input, output) pairs, in order.
    """

    proper: dict[tuple[str, str], UncertainTransferFunction]
    simple: dict[tuple[str, str], UncertainTransferFunction]
    channels: tuple[tuple[str, str], ...]

    def __getitem__(self, channel: tuple[str, str]) -> UncertainTransferFunction:
        return self.proper[channel]


# ----------------------------------------------------------------------------- building
@dataclass(frozen=True)
class _Spec:
    channels: tuple[_Channel, ...]
    names: tuple[str, ...]  # unit names in the order of the joint vector
    mean: np.ndarray
    covariance: np.ndarray
    sizes: tuple[int, ...]
    covariances: dict[tuple[str, str], np.ndarray]
    Ts: float


def _spec(plant: Any, cross_covariances: Mapping[tuple[str, str], Any] | None) -> _Spec:
    from plantwise.plant import Plant

    if not isinstance(plant, Plant):
        raise StructureError(f"propagate needs a Plant; got {type(plant).__name__}.")
    plant.global_model()  # validates connections, identification and algebraic loops (named in the error)
    conn = plant.interconnection()
    active = [plant[n] for n in plant.active_submodels]
    units = []
    for sub in active:
        model = sub.polynomial
        if model is None:
            raise ModelError(f"submodel {sub.name!r} was added as a StateSpace; propagate needs its ARX/FIR model "
                             "with covariance (add the polynomial model to the plant).")
        if len(sub.outputs) != 1:
            raise ModelError(f"submodel {sub.name!r} has {len(sub.outputs)} outputs; polynomial submodels are MISO.")
        units.append(_unit(sub.name, model, [sub.signal(i) for i in sub.inputs], sub.signal(sub.outputs[0])))
    names = tuple(u.name for u in units)
    sizes = tuple(u.mean.size for u in units)
    covariances: dict[tuple[str, str], np.ndarray] = {(s.name, s.name): s.polynomial.covariance for s in active}
    for key, block in (cross_covariances or {}).items():
        a, b = key
        if a not in names or b not in names or a == b:
            raise StructureError(f"cross_covariances key {key!r} must name two different active submodels of {names}.")
        arr = np.asarray(block, dtype=float)
        shape = (sizes[names.index(a)], sizes[names.index(b)])
        if arr.shape != shape:
            raise ModelError(f"the cross-covariance of {a!r} and {b!r} must have shape {shape} (their parameters); "
                             f"got {arr.shape}.")
        covariances[(a, b)] = arr
    edges = np.cumsum([0, *sizes])
    joint = np.zeros((edges[-1], edges[-1]))
    for (a, b), block in covariances.items():
        ia, ib = names.index(a), names.index(b)
        joint[edges[ia]: edges[ia + 1], edges[ib]: edges[ib + 1]] = block
        joint[edges[ib]: edges[ib + 1], edges[ia]: edges[ia + 1]] = block.T
    joint = check_covariance(joint, "joint parameter covariance of the submodels")
    mean = np.concatenate([u.mean for u in units]) if units else np.zeros(0)

    y_index = {name: k for k, name in enumerate(conn.y)}
    u_index = {name: k for k, name in enumerate(conn.u)}
    L_uy, L_uw, L_zy, L_zw = (M.toarray() for M in (conn.L_uy, conn.L_uw, conn.L_zy, conn.L_zw))
    out_of = [y_index[u.output] for u in units]
    channels = []
    for k, w in enumerate(conn.w):
        for l_, z in enumerate(conn.z):
            chosen = _on_path(units, u_index, out_of, L_uy, L_uw[:, k], L_zy[l_])
            channels.append(_channel(w, z, [units[i] for i in chosen], u_index, out_of, chosen, L_uy,
                                     L_uw[:, k], L_zy[l_], L_zw[l_, k]))
    return _Spec(tuple(channels), names, mean, joint, sizes, covariances, float(plant.Ts or 1.0))


def _on_path(units: Sequence[_Unit], u_index: Mapping[str, int], out_of: Sequence[int], L_uy: np.ndarray,
             from_w: np.ndarray, to_z: np.ndarray) -> list[int]:
    """Units reachable from the input and reaching the output (the others cancel)."""
    n = len(units)
    feeds = np.zeros((n, n), dtype=bool)  # feeds[i, j]: unit j's output enters unit i
    driven = np.zeros(n, dtype=bool)
    for i, u in enumerate(units):
        rows = [u_index[s] for s in u.inputs]
        driven[i] = np.any(from_w[rows] != 0)
        for j in range(n):
            feeds[i, j] = np.any(L_uy[rows, out_of[j]] != 0)
    forward = _closure(driven, feeds)
    backward = _closure(to_z[list(out_of)] != 0, feeds.T)
    return [i for i in range(n) if forward[i] and backward[i]]


def _closure(start: np.ndarray, step: np.ndarray) -> np.ndarray:
    seen = start.copy()
    frontier = start.copy()
    while frontier.any():
        new = step[:, frontier].any(axis=1) & ~seen
        seen |= new
        frontier = new
    return seen


def _channel(w: str, z: str, units: list[_Unit], u_index: Mapping[str, int], out_of: Sequence[int],
             chosen: Sequence[int], L_uy: np.ndarray, from_w: np.ndarray, to_z: np.ndarray, direct: float) -> _Channel:
    n = len(units)
    entries: list[dict[int, np.ndarray]] = []
    for i, u in enumerate(units):
        rows = [u_index[s] for s in u.inputs]
        row: dict[int, np.ndarray] = {}
        for j, jj in enumerate(chosen):
            maps = [(-L_uy[r, out_of[jj]], T) for r, T in zip(rows, u.B)]
            if i == j:
                maps.append((1.0, u.A))
            T = _combine(maps)
            if T is not None:
                row[j] = T
        T = _combine([(from_w[r], T) for r, T in zip(rows, u.B)])
        if T is not None:
            row[n] = T
        entries.append(row)
    den_entries = tuple({c: T for c, T in row.items() if c < n} for row in entries)
    kd, fd = _leibniz(den_entries, None, n)
    last = {j: -to_z[out_of[jj]] for j, jj in enumerate(chosen) if to_z[out_of[jj]] != 0}
    if direct:
        last[n] = direct
    kn, fn = _leibniz(entries, last, n + 1)
    den = _Polynomial(kd, fd, den_entries)
    num = _Polynomial(kn, fn, tuple(entries))
    x = [np.r_[1.0, u.mean][None, :] for u in units]
    constant = float(_evaluate(den, x)[0, 0])
    # D(0) is a product of the factors' constant coefficients: deterministic when no factor's
    # constant coefficient depends on its submodel's parameters (strictly proper loops).
    deterministic = all(not np.any(den.entries[i][c][0, 1:]) for row in den.factors for i, c in enumerate(row))
    return _Channel(w, z, tuple(units), num, den, constant if deterministic and constant != 0 else 1.0)


def _tf(channel: _Channel, num: np.ndarray, den: np.ndarray, cov: np.ndarray, Ts: float,
        at_one: tuple[np.ndarray, np.ndarray]) -> UncertainTransferFunction:
    s = channel.scale
    return UncertainTransferFunction(num / s, den / s, cov / s**2, Ts, input_names=(channel.input,),
                                     output_names=(channel.output,), at_one=(at_one[0] / s, at_one[1] / s**2))


def _at_one(poly: _Polynomial) -> _Polynomial:
    """The polynomial evaluated at q^-1 = 1: every affine factor replaced by the sum of its coefficients."""
    entries = tuple({c: T.sum(axis=0, keepdims=True) for c, T in row.items()} for row in poly.entries)
    return _Polynomial(poly.kappa, poly.factors, entries)


def propagate(plant: Any, cross_covariances: Mapping[tuple[str, str], Any] | None = None) -> Propagation:
    """Exact mean and covariance of the plant-wide transfer-function coefficients.

    Parameters
    ----------
    plant : Plant
        Active submodels added as polynomial (ARX, FIR, ARMAX deterministic part, SISO OE)
        models with covariance s^2 P.
    cross_covariances : mapping (name_a, name_b) -> array, optional
        Cov(theta_a, theta_b) for correlated submodels (e.g. MISO parts of one MIMO estimate).

    Returns
    -------
    Propagation
        ``proper`` and ``simple`` transfer functions for every external (input, output) pair.

    Raises
    ------
    ModelError
        A submodel without a polynomial model or covariance, a wrongly shaped cross-covariance.
    NumericalError
        The joint covariance is not positive semidefinite.
    AlgebraicLoopError, StructureError
        From the plant's interconnection (loops of direct feedthrough, unconnected inputs).

    Notes
    -----
    Seed Sec. 2.3. The cost is quadratic in the number of determinant terms of a channel and
    exponential only in the size of a correlation group (its moments have order twice the
    group's size).
    """
    spec = _spec(plant, cross_covariances)
    proper, simple = {}, {}
    for ch in spec.channels:
        joint = _Joint(ch.units, spec.covariances)
        m_num, m_den = _mean(ch.num, joint), _mean(ch.den, joint)
        cross = _second_moment(ch.num, ch.den, joint)
        second = np.block([[_second_moment(ch.num, ch.num, joint), cross],
                           [cross.T, _second_moment(ch.den, ch.den, joint)]])
        mean = np.r_[m_num, m_den]
        cov = second - np.outer(mean, mean)
        n1, d1 = _at_one(ch.num), _at_one(ch.den)
        mean_1 = np.r_[_mean(n1, joint), _mean(d1, joint)]
        nd_1 = _second_moment(n1, d1, joint)[0, 0]
        second_1 = np.array([[_second_moment(n1, n1, joint)[0, 0], nd_1], [nd_1, _second_moment(d1, d1, joint)[0, 0]]])
        proper[(ch.input, ch.output)] = _tf(ch, m_num, m_den, (cov + cov.T) / 2, spec.Ts,
                                            (mean_1, second_1 - np.outer(mean_1, mean_1)))
        x = [np.r_[1.0, u.mean][None, :] for u in ch.units]
        s_num, s_den = _evaluate(ch.num, x)[0], _evaluate(ch.den, x)[0]
        J = np.vstack([_jacobian(ch.num, ch.units), _jacobian(ch.den, ch.units)])
        J1 = np.vstack([_jacobian(n1, ch.units), _jacobian(d1, ch.units)])
        units = ch.units
        sub = np.block([[_block(spec.covariances, a.name, b.name, a.mean.size, b.mean.size) for b in units]
                        for a in units]) if units else np.zeros((0, 0))
        lin = J @ sub @ J.T
        simple[(ch.input, ch.output)] = _tf(ch, s_num, s_den, (lin + lin.T) / 2, spec.Ts,
                                            (np.r_[_evaluate(n1, x)[0], _evaluate(d1, x)[0]], J1 @ sub @ J1.T))
    return Propagation(proper, simple, tuple((c.input, c.output) for c in spec.channels))


# ----------------------------------------------------------------------------- Monte Carlo
@dataclass(frozen=True)
class MonteCarloResult:
    """Empirical moments of the global coefficients [N; D] per channel over ``n`` draws.

    Attributes
    ----------
    n : int
        Number of draws.
    mean, covariance : dict (w, z) -> ndarray
        Sample mean and covariance of [N; D].
    se_mean, se_std : dict (w, z) -> ndarray
        Standard errors of ``mean`` and of the standard deviations (from the sample fourth
        central moment, valid for non-Gaussian products).
    samples : dict (w, z) -> ndarray
        The coefficients of the first draws (for pole clouds).
    sizes : dict (w, z) -> (int, int)
        Lengths of N and D.
    """

    n: int
    mean: dict[tuple[str, str], np.ndarray]
    covariance: dict[tuple[str, str], np.ndarray]
    se_mean: dict[tuple[str, str], np.ndarray]
    se_std: dict[tuple[str, str], np.ndarray]
    samples: dict[tuple[str, str], np.ndarray]
    sizes: dict[tuple[str, str], tuple[int, int]]

    def std(self, channel: tuple[str, str]) -> np.ndarray:
        """Sample standard deviations of [N; D] of ``channel`` (w, z)."""
        return np.sqrt(np.diag(self.covariance[channel]))


def _mc_batch(spec: _Spec, seed: Any, n: int, keep: int) -> list[tuple[np.ndarray, ...]]:
    gen = np.random.default_rng(seed)
    theta = gen.multivariate_normal(spec.mean, spec.covariance, size=n, method="eigh")
    edges = np.cumsum([0, *spec.sizes])
    x_all = {name: np.hstack([np.ones((n, 1)), theta[:, edges[k]: edges[k + 1]]]) for k, name in enumerate(spec.names)}
    out = []
    for ch in spec.channels:
        x = [x_all[u.name] for u in ch.units]
        c = np.hstack([_evaluate(ch.num, x, n), _evaluate(ch.den, x, n)]) / ch.scale
        mean = c.mean(axis=0)
        d = c - mean  # central sums within the batch (two passes): no cancellation for tiny spreads
        out.append(_Moments(n, mean, d.T @ d, (d**3).sum(axis=0), (d**4).sum(axis=0), c[:keep]))
    return out


@dataclass(frozen=True)
class _Moments:
    """Count, mean and central sums M2 (matrix), M3, M4 (per entry) of a batch, and kept draws."""

    n: int
    mean: np.ndarray
    M2: np.ndarray
    M3: np.ndarray
    M4: np.ndarray
    kept: np.ndarray

    def merge(self, other: _Moments) -> _Moments:
        """Pairwise update of central sums (Chan et al. 1979; Pebay 2008), exact in real arithmetic."""
        na, nb = self.n, other.n
        n = na + nb
        delta = other.mean - self.mean
        v_a, v_b = np.diag(self.M2), np.diag(other.M2)
        M2 = self.M2 + other.M2 + np.outer(delta, delta) * na * nb / n
        M3 = (self.M3 + other.M3 + delta**3 * na * nb * (na - nb) / n**2
              + 3 * delta * (na * v_b - nb * v_a) / n)
        M4 = (self.M4 + other.M4 + delta**4 * na * nb * (na**2 - na * nb + nb**2) / n**3
              + 6 * delta**2 * (na**2 * v_b + nb**2 * v_a) / n**2 + 4 * delta * (na * other.M3 - nb * self.M3) / n)
        return _Moments(n, self.mean + delta * nb / n, M2, M3, M4, np.vstack([self.kept, other.kept]))


def _batches(n: int, batch_size: int, rng: np.random.Generator) -> Iterator[tuple[Any, int]]:
    seeds = np.random.SeedSequence(int(rng.integers(2**63))).spawn(-(-n // batch_size))
    for k, seed in enumerate(seeds):
        yield seed, min(batch_size, n - k * batch_size)


def monte_carlo(plant: Any, n: int, rng: np.random.Generator | int | None = 0,
                cross_covariances: Mapping[tuple[str, str], Any] | None = None, client: Any = None,
                batch_size: int = 100_000, keep: int = 2000, progress: bool = False) -> MonteCarloResult:
    """Monte Carlo of the global coefficients: draws of all submodel parameters, the global
    transfer function of each draw, and the empirical moments.

    Parameters
    ----------
    plant : Plant
        As for :func:`propagate`.
    n : int
        Number of draws.
    rng : Generator, int or None
        Source of the draws (one spawned seed per batch).
    cross_covariances : mapping, optional
        As for :func:`propagate`.
    client : dask.distributed.Client, optional
        Run the batches on a Dask cluster; otherwise in this process.
    batch_size : int
        Draws per batch (memory and task granularity).
    keep : int
        Draws whose coefficients are kept in ``samples``.
    progress : bool
        Show a progress bar (tqdm).

    Returns
    -------
    MonteCarloResult
        Empirical moments per channel (seed Sec. 2.3: the reference for :func:`propagate`).
    """
    n = check_order(n, "n", 2)
    batch_size = check_order(batch_size, "batch_size", 1)
    spec = _spec(plant, cross_covariances)
    gen = check_rng(rng)
    jobs = list(_batches(n, batch_size, gen))
    keeps = [max(0, min(size, keep - k * batch_size)) for k, (_, size) in enumerate(jobs)]
    if client is not None:
        spec_future = client.scatter(spec, broadcast=True)
        futures = [client.submit(_mc_batch, spec_future, seed, size, kp, pure=False)
                   for (seed, size), kp in zip(jobs, keeps)]
        from dask.distributed import as_completed

        iterator = (f.result() for f in as_completed(futures))
    else:
        iterator = (_mc_batch(spec, seed, size, kp) for (seed, size), kp in zip(jobs, keeps))
    if progress:
        from tqdm.auto import tqdm

        iterator = tqdm(iterator, total=len(jobs), desc="monte carlo", unit="batch")
    totals: list[_Moments] | None = None
    for result in iterator:
        totals = result if totals is None else [acc.merge(batch) for acc, batch in zip(totals, result)]
    assert totals is not None
    means, covs, se_m, se_s, samples, sizes = {}, {}, {}, {}, {}, {}
    for ch, mom in zip(spec.channels, totals):
        key = (ch.input, ch.output)
        var = np.diag(mom.M2) / n
        m4 = mom.M4 / n
        cov = mom.M2 / (n - 1)
        std = np.sqrt(np.diag(cov))
        means[key], covs[key] = mom.mean, cov
        se_m[key] = np.sqrt(var / n)
        with np.errstate(divide="ignore", invalid="ignore"):
            se_s[key] = np.where(std > 0, np.sqrt(np.maximum(m4 - var**2, 0.0) / n) / (2 * std), 0.0)
        samples[key] = mom.kept
        sizes[key] = (ch.num.length, ch.den.length)
    return MonteCarloResult(n, means, covs, se_m, se_s, samples, sizes)
