r"""Norms and stability of every on/off configuration of a group from the plant's port responses (seed Sec. 2.7).

A configuration of a group switches some of its units off and reduces those that stay on;
the rest of the plant is unchanged. With the group's ports opened
(:meth:`plantwise.plant.Plant.port_model`: ``d`` added to the group's outputs, ``v`` its
inputs measured), the all-on plant is one model ``P`` from ``[w; d]`` to ``[z; v]``, and a
configuration whose group has the transfer function ``Delta`` (off units zero, reduced units
by their reduced model) is the feedback ``d = delta v`` with ``delta = Delta - Delta_0``
around it (a linear fractional transformation):

.. math::

    G(z) = P_{zw} + P_{zd}\, T(z)\, P_{vw}, \qquad T = \delta (I - P_{vd}\, \delta)^{-1}.

The full configuration and its reduction differ only in T, so their error is
``P_zd (T_full - T_red) P_vw`` and, with the QR factors ``P_zd = Q_1 R_1`` and
``P_vw^H = Q_2 R_2``, its largest singular value is that of the small ``R_1 (T_full - T_red)
R_2^H`` (group outputs x group inputs). One sparse LU of ``zI - A`` per frequency serves every
group; each configuration then costs small dense matrices only, whatever the plant's size.

Stability comes from the same responses by the argument principle: with ``P`` and ``Delta_0``
strictly stable, the number of poles of the configuration on or outside the unit circle is
``N(Delta) - W``, where N counts the unstable poles of the (small) ``Delta`` and W is the
winding number about 0 of ``det(I - P_vd(e^{j theta}) delta(e^{j theta}))`` as theta goes once
round the circle (Nyquist's criterion for the loop ``d = delta v``; the modes of ``Delta_0``
that ``delta`` cancels are the group's own, stable ones). The phase is followed on the
frequency grid, refined wherever it moves by more than pi/4 between neighbours.

Norms here are sweeps: the error's largest gain over the grid refined at its peak, and the
full model's at the all-on plant's peak frequency and at 0 and pi (its largest singular value
by subspace iteration started from the all-on plant's leading directions) — lower bounds
equal to the H-infinity norms when the peaks are where the refinement looks, checked against
the exact level-set norm (:func:`plantwise.linalg.norms.hinf_norm`) in the tests. Discrete
time only (the plants the workflow identifies).

References
----------
Sandberg & Murray, "Model reduction of interconnected linear systems", Optim. Control Appl.
Meth. 30(3), 2009 (the reduction of a subsystem within its interconnection); Zhou, Doyle &
Glover, *Robust and Optimal Control*, Prentice Hall, 1996, Sec. 10 (LFTs) and Thm. 5.7 (the
generalized Nyquist criterion).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import minimize_scalar

from plantwise.errors import ModelError, NumericalError, StabilityError, StructureError
from plantwise.linalg.norms import hinf_norm_sweep
from plantwise.linalg.stability import is_stable
from plantwise.models import StateSpace
from plantwise.plant.assembly import stack_models

__all__ = ["PortResponses", "ConfigurationNorms"]

# Largest phase step of det(I - P_vd delta) between neighbouring frequencies before refining.
_PHASE_STEP = np.pi / 4
_MAX_BISECTIONS = 40
# |det| below this (relative to its largest value on the grid) counts as a pole on the circle.
_ON_CIRCLE = 1e-12
# An error below this times the full model's norm is rounding (the group kept all its states).
_EXACT = 1e-10
# Frequencies of the full models' norms around the all-on plant's peak (from a quarter to four times it).
_AROUND_PEAK = 9


@dataclass(frozen=True)
class ConfigurationNorms:
    """Error, full-model norm and stability of one configuration of a group.

    Attributes
    ----------
    hinf_error : float
        Largest gain of full minus reduced found (inf if the reduction is unstable).
    hinf_full : float
        Largest gain of the configuration's full plant-wide model found.
    peak : float
        Frequency of ``hinf_error``, rad/s (nan if unstable).
    unstable_poles : int
        Poles of the reduced plant-wide model on or outside the unit circle (argument principle).
    """

    hinf_error: float
    hinf_full: float
    peak: float
    unstable_poles: int

    @property
    def stable(self) -> bool:
        """Whether the reduced plant-wide model is strictly stable."""
        return self.unstable_poles == 0


@dataclass(frozen=True)
class _Group:
    outputs: tuple[str, ...]  # the d ports: unit.output
    inputs: tuple[str, ...]  # the v ports: unit.input
    d: np.ndarray  # their columns of the port model's B
    v: np.ndarray  # their rows of the port model's C
    delta0: StateSpace  # the group, all on, from its v ports to its d ports
    delta0_grid: np.ndarray  # its response on the grid, (n_grid, outputs, inputs)
    delta0_full: np.ndarray  # and at the full models' frequencies
    R1: np.ndarray  # (n_grid, ., outputs): P_zd = Q1 R1
    R2: np.ndarray  # (n_grid, ., inputs): P_vw^H = Q2 R2
    Pvd: np.ndarray  # (n_grid, inputs, outputs)


class PortResponses:
    """The all-on plant's responses at the ports of each group, on a frequency grid.

    Parameters
    ----------
    plant : Plant
        Discrete time, every unit of the groups on, strictly stable global model.
    groups : mapping of str to sequence of str
        Group name to its units.
    n_points : int, default 128
        Frequencies of the grid: 0, pi and log-spaced from 1e-4 to pi rad/sample.
    subspace : int, default 4
        Leading right singular vectors of the all-on plant at its peak that start the subspace
        iterations of the full models' largest singular values.

    Attributes
    ----------
    theta : ndarray
        The grid, rad/sample.
    peak : float
        The all-on plant's peak frequency (rad/sample).
    full_theta : ndarray
        Frequencies (rad/sample) of the full models' norms: 0, pi and nine from a quarter to four
        times the all-on peak.
    allon_norm : float
        The all-on plant's largest gain (refined sweep).

    Raises
    ------
    ModelError
        A continuous-time plant, ``n_points < 8``.
    StructureError
        A unit of a group that is not an active unit; a unit in two groups.
    StabilityError
        The all-on global model is not strictly stable.

    Notes
    -----
    Cost: one sparse LU of ``zI - A`` per grid frequency, shared by all groups, and solves
    with as many right-hand sides as the groups have ports; then O(ports^3) per group and
    frequency. Memory: O(groups x frequencies x ports^2), the plant's response at the
    candidate frequencies, and each group's port blocks there.
    """

    def __init__(self, plant: Any, groups: Mapping[str, Sequence[str]], *, n_points: int = 128,
                 subspace: int = 4) -> None:
        if plant.Ts is None:
            raise ModelError("the port responses are for discrete-time plants; this plant is continuous.")
        if not isinstance(n_points, (int, np.integer)) or n_points < 8:
            raise ModelError(f"n_points must be an integer >= 8; got {n_points!r}.")
        units = [u for members in groups.values() for u in members]
        if len(set(units)) != len(units):
            raise StructureError("a unit belongs to two groups; each unit may be in one group only.")
        model = plant.port_model(units, sparse=True)
        self.Ts = float(plant.Ts)
        self.n_w, self.n_z = len(plant.inputs), len(plant.outputs)
        self._A = sp.csc_array(model.A)
        if not is_stable(self._A, discrete=True):
            raise StabilityError("the all-on plant is not strictly stable; the norms of its configurations need it.")
        w, z = np.arange(self.n_w), np.arange(self.n_z)
        B, C = sp.csr_array(model.B), sp.csr_array(model.C)
        self._Bw, self._Cz = sp.csr_array(B[:, w]), sp.csr_array(C[z])
        self._Bd, self._Cv = B[:, self.n_w:].toarray(), C[self.n_z:].toarray()
        D = np.asarray(model.D, dtype=float)
        self._Dzw, self._Dzd, self._Dvw, self._Dvd = D[:self.n_z, :self.n_w], D[:self.n_z, self.n_w:], \
            D[self.n_z:, :self.n_w], D[self.n_z:, self.n_w:]
        self._eye = sp.identity(self._A.shape[0], format="csc")
        self.theta = np.unique(np.concatenate([[0.0, np.pi], np.logspace(-4, np.log10(np.pi), n_points - 2)]))
        self.allon_norm, peak = hinf_norm_sweep(self._A, self._Bw, self._Cz, self._Dzw, discrete=True, Ts=self.Ts,
                                                n_points=48, peaks=2)
        self.peak = float(peak) * self.Ts
        # The full models' norms: at 0, pi and around the all-on peak, where the all-on response and
        # its leading right singular vectors (the start of each subspace iteration) are kept.
        around = self.peak * 4.0 ** np.linspace(-1.0, 1.0, _AROUND_PEAK) if 0 < self.peak < np.pi else []
        self.full_theta = np.unique(np.clip(np.concatenate([[0.0, np.pi], around]), 0.0, np.pi))
        self._allon = []
        Bw = self._Bw.toarray().astype(complex)
        for k, th in enumerate(self.full_theta):
            G = self._Cz @ self._full_lu(k).solve(Bw) + self._Dzw
            _, sv, Vh = np.linalg.svd(G, full_matrices=False)
            self._allon.append((G, np.ascontiguousarray(G.conj().T), Vh[:subspace].conj().T, float(sv[0])))
        col = {n: k - self.n_w for k, n in enumerate(model.input_names)}
        row = {n: k - self.n_z for k, n in enumerate(model.output_names)}
        specs = {}
        for name, members in groups.items():
            delta0 = group_model(plant, members)
            specs[name] = (delta0, np.array([col[s] for s in delta0.output_names]),
                           np.array([row[s] for s in delta0.input_names]))
        grid: dict[str, list[list[np.ndarray]]] = {name: [[], [], []] for name in groups}
        for th in self.theta:  # one LU per frequency for every group
            lu = self._lu(th)
            for name, (_, d, v) in specs.items():
                Pzd, Pvw, Pvd = self._port_blocks(lu, d, v)
                for store, value in zip(grid[name], (np.linalg.qr(Pzd, mode="r"),
                                                     np.linalg.qr(Pvw.conj().T, mode="r"), Pvd)):
                    store.append(value)
        self._groups = {
            name: _Group(delta0.output_names, delta0.input_names, d, v, delta0,
                         self._response(delta0, self.theta), self._response(delta0, self.full_theta),
                         *(np.array(values) for values in grid[name]))
            for name, (delta0, d, v) in specs.items()}

    # -------------------------------------------------------------- responses
    def _lu(self, theta: float) -> Any:
        return spla.splu(sp.csc_array(np.exp(1j * theta) * self._eye - self._A))

    def _full_lu(self, k: int) -> Any:
        """The LU at ``full_theta[k]``, kept (but not pickled: SuperLU objects are not)."""
        cache = self.__dict__.setdefault("_full_lus", {})
        if k not in cache:
            cache[k] = self._lu(self.full_theta[k])
        return cache[k]

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "_full_lus"}

    def _port_blocks(self, lu: Any, d: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``P_zd``, ``P_vw`` and ``P_vd`` of one group at the frequency of ``lu``."""
        X = lu.solve(self._Bd[:, d].astype(complex))
        Pzd = self._Cz @ X + self._Dzd[:, d]
        Pvd = self._Cv[v] @ X + self._Dvd[np.ix_(v, d)]
        Pvw = (self._Bw.T @ lu.solve(np.ascontiguousarray(self._Cv[v].T).astype(complex), trans="T")).T + self._Dvw[v]
        return Pzd, Pvw, Pvd

    def _response(self, model: StateSpace, theta: np.ndarray) -> np.ndarray:
        return model.freqresp(np.asarray(theta, dtype=float) / self.Ts).response

    # -------------------------------------------------------------- configurations
    def configuration(self, group: str, full: StateSpace, reduced: StateSpace) -> ConfigurationNorms:
        """Norms and stability of one configuration of ``group``.

        Parameters
        ----------
        group : str
            A group given at construction.
        full : StateSpace
            The group's units that are on (:func:`group_model`), inputs and outputs named
            ``unit.signal``; the others are off.
        reduced : StateSpace
            Their reduction, with the same input and output names.

        Returns
        -------
        ConfigurationNorms

        Raises
        ------
        StructureError
            An unknown group, or a signal that is not one of the group's ports.
        NumericalError
            The phase of the loop determinant could not be followed (a pole on the circle).
        """
        if group not in self._groups:
            raise StructureError(f"{group!r} is not a group of these port responses; known: {list(self._groups)[:5]}.")
        g = self._groups[group]
        full_p, red_p = _embed(full, g), _embed(reduced, g)
        n_unstable = _poles_outside(red_p)
        delta_red = self._response(red_p, self.theta) - g.delta0_grid
        unstable = self._unstable_poles(g, red_p, delta_red, n_unstable)
        hinf_full = self._full_norm(g, full_p)
        if unstable:
            return ConfigurationNorms(float("inf"), hinf_full, float("nan"), unstable)
        delta_full = self._response(full_p, self.theta) - g.delta0_grid
        M = _lft_gain(delta_full, g.Pvd) - _lft_gain(delta_red, g.Pvd)
        grid = np.linalg.svd(g.R1 @ M @ np.swapaxes(g.R2.conj(), 1, 2), compute_uv=False)[:, 0]
        if grid.max() <= _EXACT * hinf_full:  # an exact reduction: only rounding to refine
            k = int(np.argmax(grid))
            return ConfigurationNorms(float(grid[k]), hinf_full, self.theta[k] / self.Ts, 0)
        error, peak = self._refine(g, full_p, red_p, grid)
        return ConfigurationNorms(error, hinf_full, peak / self.Ts, 0)

    def _error_at(self, g: _Group, full_p: StateSpace, red_p: StateSpace, theta: float) -> float:
        Pzd, Pvw, Pvd = self._port_blocks(self._lu(theta), g.d, g.v)
        d0, df, dr = (self._response(m, [theta]) for m in (g.delta0, full_p, red_p))
        M = _lft_gain(df - d0, Pvd[None])[0] - _lft_gain(dr - d0, Pvd[None])[0]
        return float(np.linalg.svd(Pzd @ M @ Pvw, compute_uv=False)[0])

    def _refine(self, g: _Group, full_p: StateSpace, red_p: StateSpace, grid: np.ndarray) -> tuple[float, float]:
        """The grid's largest error, refined by a bounded scalar search between its neighbours."""
        k = int(np.argmax(grid))
        best, where = float(grid[k]), float(self.theta[k])
        if 0 < k < self.theta.size - 1:
            res = minimize_scalar(lambda th: -self._error_at(g, full_p, red_p, th),
                                  bounds=(self.theta[k - 1], self.theta[k + 1]), method="bounded",
                                  options={"xatol": 1e-5 * self.theta[k]})
            if -res.fun > best:
                best, where = float(-res.fun), float(res.x)
        return best, where

    def _full_norm(self, g: _Group, full_p: StateSpace) -> float:
        """The full configuration's largest singular value at :attr:`full_theta`, by subspace
        iteration from the all-on plant's leading directions and the change's row space."""
        best = 0.0
        d0, df = g.delta0_full, self._response(full_p, self.full_theta)
        # largest all-on gain first; a frequency whose bound sigma_1(G0) + ||Pzd|| ||T Pvw|| cannot
        # beat the best found is skipped
        for k in sorted(range(len(self._allon)), key=lambda k: -self._allon[k][3]):
            G0, G0h, V, s0 = self._allon[k]
            Pzd, Pvw, Pvd = self._port_blocks(self._full_lu(k), g.d, g.v)
            TPvw = _lft_gain((df - d0)[k : k + 1], Pvd[None])[0] @ Pvw  # G = G0 + Pzd TPvw
            if s0 + np.linalg.norm(Pzd, 2) * np.linalg.norm(TPvw, 2) <= best:
                continue
            TPvw_h, Pzd_h = TPvw.conj().T, Pzd.conj().T
            S = np.linalg.qr(np.hstack([V, Pvw.conj().T]))[0]
            for _ in range(2):
                GS = G0 @ S + Pzd @ (TPvw @ S)
                S = np.linalg.qr(G0h @ GS + TPvw_h @ (Pzd_h @ GS))[0]
            best = max(best, float(np.linalg.svd(G0 @ S + Pzd @ (TPvw @ S), compute_uv=False)[0]))
        return best

    def _unstable_poles(self, g: _Group, red_p: StateSpace, delta: np.ndarray, n_unstable: int) -> int:
        """Poles on or outside the circle of the plant with the group replaced by ``red_p``:
        ``N(red_p) - W``, W the winding number of ``det(I - P_vd delta)`` (see the module notes)."""
        eye = np.eye(len(g.inputs))
        d0 = g.delta0

        def phi(theta: float) -> complex:
            _, _, Pvd = self._port_blocks(self._lu(theta), g.d, g.v)
            dl = self._response(red_p, [theta])[0] - self._response(d0, [theta])[0]
            return complex(np.linalg.det(eye - Pvd @ dl))

        values = np.linalg.det(eye - g.Pvd @ delta)
        scale = float(np.max(np.abs(values)))
        if not np.all(np.isfinite(values)) or np.min(np.abs(values)) <= _ON_CIRCLE * scale:
            return max(n_unstable, 1)  # a pole on the circle: not strictly stable

        def change(a: float, b: float, fa: complex, fb: complex, depth: int) -> float:
            step = float(np.angle(fb / fa))
            if abs(step) <= _PHASE_STEP:
                return step
            if depth >= _MAX_BISECTIONS:
                raise NumericalError("the phase of det(I - P_vd delta) changes too fast to follow: a pole of the "
                                     "configuration lies (nearly) on the unit circle.")
            m = 0.5 * (a + b)
            fm = phi(m)
            if abs(fm) <= _ON_CIRCLE * scale:
                raise NumericalError("det(I - P_vd delta) vanishes on the unit circle: a pole of the configuration "
                                     "lies on it.")
            return change(a, m, fa, fm, depth + 1) + change(m, b, fm, fb, depth + 1)

        total = sum(change(self.theta[k], self.theta[k + 1], values[k], values[k + 1], 0)
                    for k in range(self.theta.size - 1))
        winding = total / np.pi  # the circle is twice the upper half (real systems)
        if abs(winding - round(winding)) > 0.25:
            raise NumericalError(f"the winding number of det(I - P_vd delta) came out as {winding:.3f}, "
                                 "not an integer.")
        return n_unstable - int(round(winding))


def group_model(plant: Any, units: Sequence[str]) -> StateSpace:
    """The units stacked into one model from their inputs to their outputs, named ``unit.signal``.

    Parameters
    ----------
    plant : Plant
    units : sequence of str
        Units with models.

    Returns
    -------
    StateSpace
        Block-diagonal (dense), in the order of ``units``.
    """
    A, B, C, D = (M.toarray() for M in stack_models([plant[u].model for u in units]))
    ins = [plant[u].signal(s) for u in units for s in plant[u].inputs]
    outs = [plant[u].signal(s) for u in units for s in plant[u].outputs]
    return StateSpace(A, B, C, D, Ts=plant.Ts, input_names=ins, output_names=outs)


def _embed(model: StateSpace, g: _Group) -> StateSpace:
    """``model`` from all the group's input ports to all its output ports (zero where it has none)."""
    i_index = {n: k for k, n in enumerate(g.inputs)}
    o_index = {n: k for k, n in enumerate(g.outputs)}
    unknown = [n for n in (*model.input_names, *model.output_names) if n not in i_index and n not in o_index]
    if unknown:
        raise StructureError(f"signals {unknown[:5]} are not ports of this group.")
    cols = [i_index[n] for n in model.input_names]
    rows = [o_index[n] for n in model.output_names]
    A = _dense(model.A)
    B = np.zeros((A.shape[0], len(g.inputs)))
    C = np.zeros((len(g.outputs), A.shape[0]))
    D = np.zeros((len(g.outputs), len(g.inputs)))
    B[:, cols] = _dense(model.B)
    C[rows] = _dense(model.C)
    D[np.ix_(rows, cols)] = _dense(model.D)
    return StateSpace(A, B, C, D, Ts=model.Ts, input_names=g.inputs, output_names=g.outputs)


def _dense(M: Any) -> np.ndarray:
    return M.toarray() if sp.issparse(M) else np.asarray(M, dtype=float)


def _poles_outside(model: StateSpace) -> int:
    """Poles on or outside the unit circle (a small dense model)."""
    if model.n_states == 0:
        return 0
    return int(np.sum(np.abs(np.linalg.eigvals(_dense(model.A))) >= 1.0 - 1e-12))


def _lft_gain(delta: np.ndarray, Pvd: np.ndarray) -> np.ndarray:
    """``delta (I - P_vd delta)^{-1}`` for stacks of matrices, shape (F, outputs, inputs)."""
    eye = np.eye(delta.shape[2])
    # X (I - P delta) = delta  <=>  (I - P delta)^T X^T = delta^T
    return np.swapaxes(np.linalg.solve(np.swapaxes(eye - Pvd @ delta, 1, 2), np.swapaxes(delta, 1, 2)), 1, 2)
