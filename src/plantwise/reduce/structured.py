"""Reduction of groups of submodels with respect to the plant-wide model (seed Sec. 2.7).

Sandberg & Murray, "Model reduction of interconnected linear systems", Optim. Control Appl.
Meth. 30(3), 2009; the seed's simplified algorithm for one group:

1. the Gramians P, Q of the global model (the plant's LFT);
2. their diagonal blocks P_G, Q_G on the states of the group G (e.g. the parallel boilers);
3. balancing and truncation (or singular perturbation) of G's own realization with P_G, Q_G;
4. re-insertion of the reduced G into the interconnection.

Every submodel outside the groups keeps its states, names and meaning. Several groups are
reduced at once, each with its own blocks. Plain structured truncation does not guarantee a
stable result (the block Lyapunov equations have an indefinite right-hand side);
``gramians="lmi"`` uses structured generalized Gramians instead: block-diagonal P, Q (one block
per group, one for the rest) satisfying the Lyapunov inequalities of the global model, found
by semidefinite programming, with which truncation is stable and
||G - G_r||_inf <= 2 sum of the discarded generalized singular values (Beck, Doyle & Glover,
IEEE TAC 41(10), 1996).

For a global model with an integrating mode (the seed's boiler house as printed),
``stable_only=True`` takes the Gramians of the stable part, expressed in the original state
coordinates, and adds the group's rows of the marginal modes' right and left eigenvector bases
to its projection, so the inventory mode stays exactly at s = 0 with its residue (the ramp rate).
Singular perturbation alone keeps each group's DC gains and so the pole at 0, but not the
residue: on the boiler house it turns the ramp rate 0.01875 into -8.6 (r = 1).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from plantwise.errors import ModelError, StructureError
from plantwise.linalg.lyapunov import lyapunov_factor
from plantwise.linalg.norms import h2_norm as linalg_h2_norm, hinf_norm as linalg_hinf_norm, hinf_norm_grid
from plantwise.models import StateSpace
from plantwise.plant.assembly import Block, assemble, stack_models
from plantwise.reduce.balanced import (
    _dense,
    balance_factors,
    balanced_truncation,
    error_bound,
    gramians as lyapunov_gramians,
    project,
    psd_factor,
    require_stable_model,
    residualize,
    stable_split,
)

__all__ = [
    "StructuredReduction",
    "structured_reduction",
    "structured_reduction_from_blocks",
    "reduced_group",
    "insert_group",
    "naive_reduction",
    "global_reduction",
    "reduce_configurations",
    "stable_gramians",
    "marginal_modes",
    "structured_gramians",
    "hinf_norm",
    "h2_norm",
]

_NORM_METHODS = ("levelset", "grid")


@dataclass(frozen=True)
class StructuredReduction:
    """The reduced plant-wide model and the reduced groups.

    Attributes
    ----------
    model : StateSpace
        Reduced global model; states outside the groups keep their names ``unit.state``, the
        reduced group states are named ``group.x1``, ...
    groups : dict
        Group name -> reduced group model (inputs ``unit.signal`` of its units, outputs likewise).
    hsv : dict
        Group name -> the (generalized) singular values from its Gramian blocks.
    error_bound : float
        2 * sum of the discarded values over all groups (a guaranteed bound only with
        ``gramians="lmi"``; NaN for naive reduction, where no bound applies).
    """

    model: StateSpace
    groups: dict[str, StateSpace]
    hsv: dict[str, np.ndarray]
    error_bound: float


def _groups(plant: Any, groups: Sequence[str] | Mapping[str, Sequence[str]],
            orders: int | Mapping[str, int]) -> tuple[dict[str, tuple[str, ...]], dict[str, int]]:
    if isinstance(groups, Mapping):
        named = {str(k): tuple(v) for k, v in groups.items()}
    else:
        named = {"group": tuple(groups)}
    active = set(plant.active_submodels)
    seen: set[str] = set()
    for name, units in named.items():
        if not units:
            raise StructureError(f"group {name!r} is empty.")
        for u in units:
            if u not in plant:
                raise StructureError(f"group {name!r} names {u!r}, which is not a submodel of the plant; "
                                     f"submodels are {sorted(plant.submodels)}.")
            if u not in active:
                raise StructureError(f"submodel {u!r} of group {name!r} is switched off.")
            if u in seen:
                raise StructureError(f"submodel {u!r} is in two groups.")
            seen.add(u)
    order_map = dict(orders) if isinstance(orders, Mapping) else {name: int(orders) for name in named}
    for name, units in named.items():
        n = sum(plant[u].model.n_states for u in units)
        r = order_map.get(name)
        if r is None or not 0 <= r <= n:
            raise ModelError(f"order {r!r} for group {name!r} must be between 0 and its {n} states.")
    return named, order_map


def _group_model(plant: Any, units: Sequence[str], name: str) -> StateSpace:
    A, B, C, D = (M.toarray() for M in stack_models([plant[u].model for u in units]))
    ins = [f"{u}.{s}" for u in units for s in plant[u].inputs]
    outs = [f"{u}.{s}" for u in units for s in plant[u].outputs]
    # The units' dead times ride on the group's channels, outside the dynamics that are reduced.
    return StateSpace(A, B, C, D, Ts=plant.Ts, input_names=ins, output_names=outs, name=name,
                      input_delay=[d for u in units for d in plant[u].model.input_delay],
                      output_delay=[d for u in units for d in plant[u].model.output_delay])


def _state_offsets(plant: Any) -> dict[str, int]:
    """Index of each active unit's first state in the global model."""
    offsets, pos = {}, 0
    for u in plant.active_submodels:
        offsets[u] = pos
        pos += plant[u].model.n_states
    return offsets


def _group_states(plant: Any, units: Sequence[str], offsets: Mapping[str, int]) -> np.ndarray:
    return np.concatenate([offsets[u] + np.arange(plant[u].model.n_states) for u in units]).astype(int)


def insert_group(plant: Any, units: Sequence[str], model: StateSpace, name: str = "group") -> StateSpace:
    """The global model with ``units`` replaced by one block ``model`` (seed Sec. 2.7, step 4).

    Parameters
    ----------
    plant : Plant
    units : sequence of str
        Active units.
    model : StateSpace
        Their replacement (e.g. from :func:`reduced_group`): inputs and outputs named
        ``unit.signal`` of those units.
    name : str
        The block's name; its states are ``name.x1``, ...

    Returns
    -------
    StateSpace
    """
    return _assemble(plant, {name: (tuple(units), model)})


def _assemble(plant: Any, replaced: Mapping[str, tuple[tuple[str, ...], StateSpace]]) -> StateSpace:
    """The global model with each group's units replaced by one (reduced) block."""
    in_group = {u: g for g, (units, _) in replaced.items() for u in units}
    blocks, done = [], set()
    for unit in plant.active_submodels:
        g = in_group.get(unit)
        if g is None:
            sub = plant[unit]
            blocks.append(Block(sub.model, [sub.signal(i) for i in sub.inputs], [sub.signal(o) for o in sub.outputs],
                                [f"{unit}.{s}" for s in sub.model.state_names], unit))
        elif g not in done:
            done.add(g)
            model = replaced[g][1]
            blocks.append(Block(model, model.input_names, model.output_names,
                                [f"{g}.x{k + 1}" for k in range(model.n_states)], g))
    return assemble(blocks, plant.interconnection(), plant.Ts, plant.name)


def stable_gramians(model: StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """Gramians of the stable part of ``model``, in its own state coordinates.

    With Z^T A Z = [[A11, A12], [0, A22]] (stable poles first) and A11 X - X A22 + A12 = 0, the
    stable part has x_s = L_s x, L_s = Z_1^T - X Z_2^T, and x = Z_1 x_s on its subspace, so
    P = Z_1 P_s Z_1^T and Q = L_s^T Q_s L_s (equal to the ordinary Gramians when all is stable).

    Parameters
    ----------
    model : StateSpace
        Any model; its marginal and unstable poles are left out.

    Returns
    -------
    P, Q : ndarray, shape (n, n)
        Positive semidefinite, of rank at most the number of strictly stable poles.
    """
    T, Z1, Z2, X = stable_split(model)
    k = Z1.shape[1]
    L = Z1.T - X @ Z2.T
    part = StateSpace(T[:k, :k], L @ _dense(model.B), _dense(model.C) @ Z1, Ts=model.Ts)
    Ps, Qs = lyapunov_gramians(part)
    return Z1 @ Ps @ Z1.T, L.T @ Qs @ L


def marginal_modes(model: StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """Right and left bases (V_u, W_u), W_u^T V_u = I, of the invariant subspace of the poles that are
    not strictly stable: x = Z_1 X x_u + Z_2 x_u on it and x_u = Z_2^T x."""
    _, Z1, Z2, X = stable_split(model)
    return Z1 @ X + Z2, Z2


def structured_gramians(model: StateSpace, blocks: Sequence[np.ndarray], solver: str | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Block-diagonal generalized Gramians by semidefinite programming (Beck, Doyle & Glover 1996).

    Minimizes trace(P) subject to P = diag(P_1, ..., P_k) > 0 on the state ``blocks`` and
    A P + P A^T + B B^T <= 0 (discrete: A P A^T - P + B B^T <= 0), and likewise Q with (A^T, C^T).
    Needs cvxpy (``pip install plantwise[convex]``).

    Parameters
    ----------
    model : StateSpace
        Strictly stable global model.
    blocks : sequence of int arrays
        State indices of each diagonal block; together all states.
    solver : str, optional
        cvxpy solver name; cvxpy's choice by default.

    Returns
    -------
    P, Q : ndarray, shape (n, n)
        Block-diagonal generalized Gramians.

    Raises
    ------
    StabilityError
        If the model is not strictly stable.
    ModelError
        If the semidefinite program has no solution.
    MissingDependencyError
        If cvxpy is not installed.
    """
    from plantwise._optional import import_optional

    cp = import_optional("cvxpy", "convex")
    require_stable_model(model, "structured generalized Gramians")
    A, B, C = (_dense(M) for M in (model.A, model.B, model.C))
    n = A.shape[0]

    def solve(M: np.ndarray, N: np.ndarray) -> np.ndarray:
        scale = max(float(np.max(np.abs(N @ N.T))), 1e-300)
        parts = [cp.Variable((len(b), len(b)), symmetric=True) for b in blocks]
        Pm = 0
        for b, V in zip(blocks, parts):
            S = np.zeros((n, len(b)))
            S[b, np.arange(len(b))] = 1.0
            Pm = Pm + S @ V @ S.T
        G = N @ N.T / scale
        eps = 1e-9
        if model.is_discrete:
            lmi = cp.bmat([[Pm - G, M @ Pm], [Pm @ M.T, Pm]])
            constraints = [(lmi + lmi.T) / 2 >> eps * np.eye(2 * n)]
        else:
            lyap = M @ Pm + Pm @ M.T + G
            constraints = [-(lyap + lyap.T) / 2 >> eps * np.eye(n)]
        constraints += [(V + V.T) / 2 >> eps * np.eye(V.shape[0]) for V in parts]
        problem = cp.Problem(cp.Minimize(cp.trace(Pm)), constraints)
        problem.solve(solver=solver or ("CLARABEL" if "CLARABEL" in cp.installed_solvers() else "SCS"))
        if problem.status not in ("optimal", "optimal_inaccurate"):
            raise ModelError(f"no structured generalized Gramian found (solver status {problem.status}).")
        out = np.zeros((n, n))
        for b, V in zip(blocks, parts):
            out[np.ix_(b, b)] = (V.value + V.value.T) / 2
        return out * scale

    return solve(A, B), solve(A.T, C.T)


def structured_reduction(
    plant: Any,
    groups: Sequence[str] | Mapping[str, Sequence[str]],
    orders: int | Mapping[str, int],
    *,
    method: str = "truncate",
    gramians: str = "global",
    stable_only: bool = False,
) -> StructuredReduction:
    """Reduce groups of submodels with respect to the plant-wide model (seed Sec. 2.7).

    Parameters
    ----------
    plant : Plant
        The plant whose global model is reduced.
    groups : sequence of submodel names, or mapping group name -> names
        One group (e.g. the parallel boilers), or several reduced at once (Sandberg & Murray).
    orders : int or mapping group name -> int
        Reduced state dimension of each group.
    method : {"truncate", "spa"}
        Truncation or singular perturbation of each balanced group (SPA keeps its DC gains).
    gramians : {"global", "lowrank", "lmi"}
        "global": diagonal blocks of the global Gramians, dense (the seed's algorithm);
        "lowrank": the same from low-rank factors P ~ Z_P Z_P^T, Q ~ Z_Q Z_Q^T of the sparse global
        model (:func:`plantwise.linalg.lyapunov.lyapunov_factor`; plants of thousands of states);
        "lmi": structured generalized Gramians (stability-preserving, a-priori error bound).
    stable_only : bool
        For a global model with marginal or unstable poles (an integrating plant): balance with
        the Gramians of its stable part, and add to each group's projection bases the group's
        rows of those poles' right and left eigenvector bases, so the poles and their residues
        stay exact in the reduced plant (the integrating boiler house keeps its pole at s = 0 and
        its ramp rate). Truncation only; the order then counts these kept modes.

    Returns
    -------
    StructuredReduction
        The reduced plant-wide model, the reduced groups, their singular values and the error bound.

    Raises
    ------
    StructureError
        A group names a submodel that does not exist, is off, or is in two groups.
    ModelError
        An order outside 0..(the group's states).
    StabilityError
        The global model is not strictly stable and ``stable_only`` is False.
    """
    if method not in ("truncate", "spa"):
        raise ModelError(f"method must be 'truncate' or 'spa'; got {method!r}.")
    if gramians not in ("global", "lowrank", "lmi"):
        raise ModelError(f"gramians must be 'global', 'lowrank' or 'lmi'; got {gramians!r}.")
    named, order_map = _groups(plant, groups, orders)
    full = plant.global_model(sparse=None if gramians == "lowrank" else False)
    offsets = _state_offsets(plant)
    idx = {g: _group_states(plant, units, offsets) for g, units in named.items()}
    if gramians == "lowrank":
        if stable_only:
            raise ModelError("stable_only needs the dense Gramians (gramians='global').")
        Zp = lyapunov_factor(full.A, full.B, discrete=full.is_discrete).Z
        Zq = lyapunov_factor(full.A.T, full.C.T, discrete=full.is_discrete).Z
        factors = {g: (Zp[i], Zq[i]) for g, i in idx.items()}
    else:
        if gramians == "lmi":
            rest = np.setdiff1d(np.arange(full.n_states), np.concatenate(list(idx.values())))
            P, Q = structured_gramians(full, list(idx.values()) + ([rest] if rest.size else []))
        elif stable_only:
            if method != "truncate":
                raise ModelError("stable_only keeps the marginal modes by projection: use method='truncate'.")
            P, Q = stable_gramians(full)
            V_u, W_u = marginal_modes(full)
        else:
            require_stable_model(full, "structured reduction")
            P, Q = lyapunov_gramians(full)
        factors = {g: (psd_factor(P[np.ix_(i, i)]), psd_factor(Q[np.ix_(i, i)])) for g, i in idx.items()}
    modes = {g: (V_u[idx[g]], W_u[idx[g]]) for g in named} if stable_only else None
    return _reduce_with_factors(plant, named, factors, order_map, method, modes)


def structured_reduction_from_blocks(
    plant: Any, group: Sequence[str], blocks: tuple[np.ndarray, np.ndarray], order: int, *,
    method: str = "truncate", name: str = "group",
) -> StructuredReduction:
    """Reduce one group with given diagonal blocks of the plant-wide Gramians (seed Sec. 2.7, steps 3-4).

    Steps 1-2 of :func:`structured_reduction` done elsewhere, e.g. for every on/off
    configuration from the all-on Gramians by
    :class:`plantwise.reduce.gramian_update.ConfigurationGramians`.

    Parameters
    ----------
    plant : Plant
        The plant (in the configuration the blocks belong to).
    group : sequence of str
        The group's units, all on.
    blocks : (P_gg, Q_gg)
        The blocks of the global Gramians on the group's states, in the order of the units'
        states in the global model.
    order : int
        States kept.
    method : {"truncate", "spa"}
        Truncation or singular perturbation of the balanced group.
    name : str
        The group's name (its reduced states are ``name.x1``, ...).

    Returns
    -------
    StructuredReduction

    Raises
    ------
    StructureError
        A unit that does not exist, is off, or repeats.
    ModelError
        An unknown method, an order outside 0..(the group's states), blocks of the wrong size.
    """
    model, s = reduced_group(plant, group, blocks, order, method=method, name=name)
    return StructuredReduction(_assemble(plant, {name: (tuple(group), model)}), {name: model}, {name: s},
                               error_bound(s, model.n_states))


def reduced_group(
    plant: Any, group: Sequence[str], blocks: tuple[np.ndarray, np.ndarray], order: int, *,
    method: str = "truncate", name: str = "group",
) -> tuple[StateSpace, np.ndarray]:
    """The reduced group alone: steps 3 of :func:`structured_reduction_from_blocks`, without re-assembling the plant.

    For plants whose global model is too large to assemble once per configuration; the error
    of the reduction then comes from :class:`plantwise.reduce.ports.PortResponses`.

    Parameters
    ----------
    plant, group, blocks, order, method, name
        As :func:`structured_reduction_from_blocks`.

    Returns
    -------
    model : StateSpace
        The reduced group, inputs and outputs named ``unit.signal``.
    hsv : ndarray
        The group's singular values with respect to the plant.

    Raises
    ------
    StructureError, ModelError
        As :func:`structured_reduction_from_blocks`.
    """
    if method not in ("truncate", "spa"):
        raise ModelError(f"method must be 'truncate' or 'spa'; got {method!r}.")
    named, order_map = _groups(plant, {name: list(group)}, order)
    units = named[name]
    n_group = sum(plant[u].model.n_states for u in units)
    P, Q = (np.asarray(M, dtype=float) for M in blocks)
    if P.shape != (n_group, n_group) or Q.shape != (n_group, n_group):
        raise ModelError(f"the Gramian blocks must be {n_group} x {n_group} (the group's states); "
                         f"got {P.shape} and {Q.shape}.")
    return _balanced_reduction(_group_model(plant, units, name), (psd_factor(P), psd_factor(Q)), order_map[name],
                               method, None)


def _reduce_with_factors(plant: Any, named: Mapping[str, tuple[str, ...]],
                         factors: Mapping[str, tuple[np.ndarray, np.ndarray]], order_map: Mapping[str, int],
                         method: str, modes: Mapping[str, tuple[np.ndarray, np.ndarray]] | None
                         ) -> StructuredReduction:
    """Balance each group with its Gramian factors, truncate or residualize, re-assemble the plant."""
    replaced, hsvs, bound = {}, {}, 0.0
    for g, units in named.items():
        reduced, s = _balanced_reduction(_group_model(plant, units, g), factors[g], order_map[g], method,
                                         None if modes is None else modes[g])
        replaced[g] = (units, reduced)
        hsvs[g] = s
        bound += error_bound(s, reduced.n_states)
    return StructuredReduction(_assemble(plant, replaced), {g: m for g, (_, m) in replaced.items()}, hsvs, bound)


def _balanced_reduction(G: StateSpace, factors: tuple[np.ndarray, np.ndarray], order: int, method: str,
                        modes: tuple[np.ndarray, np.ndarray] | None) -> tuple[StateSpace, np.ndarray]:
    """Balance ``G`` with the Gramian factors and truncate or residualize it to ``order`` states
    (the marginal ``modes`` kept exactly when given); returns it with the singular values."""
    s, T, W = balance_factors(*factors)
    if modes is not None:
        T, W, r = _with_modes(T, W, *modes, order)
    else:
        r = min(order, s.size)
    return (project(G, T[:, :r], W[:, :r]) if method == "truncate" else residualize(project(G, T, W), r)), s


def _with_modes(T: np.ndarray, W: np.ndarray, V_g: np.ndarray, W_g: np.ndarray, order: int
                ) -> tuple[np.ndarray, np.ndarray, int]:
    """Bases [modes, leading balanced directions] of ``order`` columns, re-biorthogonalized (W^T T = I)."""
    keep = np.linalg.norm(V_g, axis=0) > 1e-12 * max(1.0, np.linalg.norm(V_g))
    V_g, W_g = V_g[:, keep], W_g[:, keep]
    k = V_g.shape[1]
    if order < k:
        raise ModelError(f"order {order} is below the {k} marginal modes the group carries, which are kept exactly.")
    Tr = np.hstack([V_g, T[:, : order - k]])
    Wr = np.hstack([W_g, W[:, : order - k]])
    M = Wr.T @ Tr
    if np.linalg.cond(M) > 1e12:
        raise ModelError("the marginal modes and the balanced directions are nearly dependent; lower the order.")
    return Tr, Wr @ np.linalg.inv(M).T, order


def naive_reduction(plant: Any, groups: Sequence[str] | Mapping[str, Sequence[str]],
                    orders: int | Mapping[str, int], *, method: str = "truncate") -> StructuredReduction:
    """Each group balanced and reduced on its own (its own Gramians, blind to the plant), then inserted.

    The comparison the seed (Sec. 2.7) makes for :func:`structured_reduction`: the group's own
    Gramians ignore how the plant drives and observes it.

    Parameters
    ----------
    plant : Plant
        The plant.
    groups : sequence of submodel names, or mapping group name -> names
        As for :func:`structured_reduction`.
    orders : int or mapping group name -> int
        Reduced state dimension of each group.
    method : {"truncate", "spa"}
        Truncation or singular perturbation.

    Returns
    -------
    StructuredReduction
        With ``error_bound`` NaN: no bound on the plant-wide error applies.

    Raises
    ------
    StabilityError
        If a group's own model is not strictly stable.
    """
    named, order_map = _groups(plant, groups, orders)
    replaced, hsvs = {}, {}
    for g, units in named.items():
        result = balanced_truncation(_group_model(plant, units, g), order_map[g], method=method)
        replaced[g] = (units, result.model)
        hsvs[g] = result.hsv
    return StructuredReduction(_assemble(plant, replaced), {g: m for g, (_, m) in replaced.items()}, hsvs,
                               float("nan"))


def global_reduction(plant: Any, order: int, *, method: str = "truncate") -> StructuredReduction:
    """Balanced reduction of the whole global model, blind to the structure (states lose their meaning).

    Parameters
    ----------
    plant : Plant
        The plant.
    order : int
        Reduced order of the global model.
    method : {"truncate", "spa"}
        Truncation or singular perturbation.

    Returns
    -------
    StructuredReduction
        The reduced global model (no groups), its Hankel singular values under ``"global"``
        and the balanced-truncation error bound.

    Raises
    ------
    StabilityError
        If the global model is not strictly stable.
    """
    result = balanced_truncation(plant.global_model(sparse=False), order, method=method)
    return StructuredReduction(result.model, {}, {"global": result.hsv}, result.error_bound)


def reduce_configurations(plant: Any, group: Sequence[str], order: int, **options: Any
                          ) -> dict[tuple[str, ...], StructuredReduction]:
    """Structured reduction of every on/off configuration of ``group`` (the units on form the group).

    Parameters
    ----------
    plant : Plant
        The plant.
    group : sequence of str
        The switchable units (e.g. the parallel boilers).
    order : int
        Reduced order of the group, capped by the states of the units that are on.
    **options
        Passed to :func:`structured_reduction` (``method``, ``gramians``, ``stable_only``).

    Returns
    -------
    dict
        Tuple of the units on -> their :class:`StructuredReduction`.
    """
    out = {}
    for on, _ in plant.configurations(group):
        variant = plant.copy()
        variant.switch_on(*on)
        off = [u for u in group if u not in on]
        if off:
            variant.switch_off(*off)
        n = sum(variant[u].model.n_states for u in on)
        out[tuple(on)] = structured_reduction(variant, list(on), min(order, n), **options)
    return out


def hinf_norm(model: StateSpace, n_points: int = 2000, *, method: str = "levelset", tol: float = 1e-10,
              frequencies: Sequence[float] = ()) -> float:
    """H-infinity norm of a model: exact by level sets, or a frequency-grid estimate.

    Parameters
    ----------
    model : StateSpace
        Continuous or discrete time (a sparse model is converted to dense).
    n_points : int, default 2000
        Frequencies of the coarse grid of ``method="grid"`` (200 more around its peak).
    method : {"levelset", "grid"}, default "levelset"
        ``"levelset"``: :func:`plantwise.linalg.norms.hinf_norm` (Bruinsma-Steinbuch, relative
        accuracy ``tol``). ``"grid"``: :func:`plantwise.linalg.norms.hinf_norm_grid`, the
        estimate used before, a lower bound up to the grid's resolution.
    tol : float, default 1e-10
        Relative accuracy of the level-set method.
    frequencies : sequence of float, optional
        Frequencies (rad/s) to start the level-set method from, e.g. a similar model's peak.

    Returns
    -------
    float
        The norm; ``inf`` for a model with poles on or beyond the imaginary axis or the unit
        circle, which is not in H-infinity.

    Raises
    ------
    ModelError
        An unknown ``method``, or ``tol`` / ``n_points`` out of range.
    """
    if method not in _NORM_METHODS:
        raise ModelError(f"method must be one of {_NORM_METHODS}; got {method!r}.")
    A, B, C, D = (_dense(M) for M in (model.A, model.B, model.C, model.D))
    Ts = model.Ts if model.is_discrete else None
    if method == "grid":
        return hinf_norm_grid(A, B, C, D, discrete=model.is_discrete, Ts=Ts, n_points=n_points)[0]
    return linalg_hinf_norm(A, B, C, D, discrete=model.is_discrete, Ts=Ts, tol=tol, frequencies=frequencies)[0]


def h2_norm(model: StateSpace) -> float:
    """H2 norm from a Gramian: sqrt(trace(C P C^T) (+ trace(D D^T) in discrete time)).

    Parameters
    ----------
    model : StateSpace
        Strictly stable; a sparse model of more than 1500 states takes the low-rank ADI path of
        :func:`plantwise.linalg.norms.h2_norm`.

    Returns
    -------
    float
        ``inf`` for continuous time with a nonzero D.

    Raises
    ------
    StabilityError
        If the model is not strictly stable.
    """
    return linalg_h2_norm(model.A, model.B, model.C, model.D, discrete=model.is_discrete)
