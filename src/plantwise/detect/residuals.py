"""Residual generators from a Plant: per-submodel boundary predictors and plant-wide innovations.

A residual generator is a linear filter from the measured signals ``s`` to residuals
``r`` that are zero-mean white noise while the plant behaves as its models say
(Gertler 1998, Ch. 3; Basseville & Nikiforov 1993, Sec. 7.2).

* Per submodel (:func:`unit_residuals`): the unit's model is driven by the measured
  signals at its own boundary (its inputs, formed from measured sources through the
  interconnection L) and compared with its measured outputs. A fault inside a unit,
  or in a sensor the unit reads, shows only in the residuals of the units touching it.
* Plant-wide (:func:`plant_innovations`): a Kalman filter on the global model from
  the measured external inputs to every measured signal; the residuals are its
  innovations.

Sensor noise on a *measured input* is the errors-in-variables problem: with
``u_m = u + e_u`` and ``y_m = y + e_y`` the model ``x+ = A x + B u``, ``y = C x + D u``
becomes ``x+ = A x + B u_m - B e_u`` and ``y_m = C x + D u_m + (e_y - D e_u)``, so the
filter sees process noise ``-B e_u`` correlated with measurement noise
``e_y - D e_u``. Both are linear in the vector of sensor errors, whose standard
deviations the caller gives; the steady-state Kalman predictor (with the cross
covariance S) then follows from one discrete Riccati equation per unit.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.sparse import csgraph

from plantwise.errors import DataError, ModelError, StructureError
from plantwise.linalg.kalman import kalman_gain
from plantwise.models import StateSpace
from plantwise.plant import Plant

__all__ = ["BlockFilter", "ResidualGenerator", "unit_residuals", "plant_innovations"]


@dataclass(frozen=True)
class ResidualGenerator:
    """A bank of steady-state predictors: ``x+ = F x + G s``, ``r = H x + J s``.

    Attributes
    ----------
    F, G, H, J : scipy.sparse.csr_array
        Filter matrices (block diagonal over groups in F).
    signals : tuple of str
        Measured signals ``s`` in column order (external inputs ``w`` by name,
        submodel outputs as ``unit.signal``).
    residuals : tuple of str
        Residual names, ``group:signal``.
    groups : tuple of str
        Group (unit, or ``"plant"``) of each residual group, in order.
    group_index : ndarray of int
        Group number of each residual.
    covariance : ndarray, shape (n_r, n_r)
        Predicted residual covariance (block diagonal over groups) from the models
        and the sensor noise: the innovation covariance ``C P C^T + R``.
    sources : tuple of frozenset of str
        Measured signals each residual depends on (the fault signatures of sensors).
    """

    F: sp.csr_array
    G: sp.csr_array
    H: sp.csr_array
    J: sp.csr_array
    signals: tuple[str, ...]
    residuals: tuple[str, ...]
    groups: tuple[str, ...]
    group_index: np.ndarray
    covariance: np.ndarray
    sources: tuple[frozenset[str], ...]

    @property
    def n_states(self) -> int:
        """Number of filter states (all groups)."""
        return self.F.shape[0]

    @property
    def n_residuals(self) -> int:
        """Number of residual channels."""
        return len(self.residuals)

    def initial_state(self) -> np.ndarray:
        """The filter state at start-up: zero, shape (n_states,)."""
        return np.zeros(self.n_states)

    def step(self, x: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One sample: residual ``r = H x + J s`` and the next state.

        Parameters
        ----------
        x : ndarray, shape (n_states,)
            Filter state before the sample.
        s : ndarray, shape (n_signals,)
            Measured signals of the sample, in :attr:`signals` order.

        Returns
        -------
        x_next : ndarray, shape (n_states,)
            Filter state after the sample.
        r : ndarray, shape (n_residuals,)
            Residuals of the sample (not whitened).
        """
        r = self.H @ x + self.J @ s
        return self.F @ x + self.G @ s, r

    def run(self, s: np.ndarray, x0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Residuals of a whole record ``s`` (N, n_s), computed on blocks of samples; returns ``(r, x_end)``.

        Parameters
        ----------
        s : ndarray, shape (N, n_signals)
            Measured signals in :attr:`signals` order.
        x0 : ndarray, shape (n_states,), optional
            Initial filter state (default zero).

        Returns
        -------
        r : ndarray, shape (N, n_residuals)
            Residuals (not whitened); equal to repeated :meth:`step` up to rounding.
        x_end : ndarray, shape (n_states,)
            Filter state after the last sample.

        Notes
        -----
        Seed Sec. 1, subtask T3.1.4. The block recursion of :class:`BlockFilter`
        (compiled per unit, time-parallel for large filters); its cost is
        O(N nnz(F, G, H, J)).
        """
        x = self.initial_state() if x0 is None else np.asarray(x0, dtype=float)
        return BlockFilter(self).run(np.asarray(s, dtype=float), x)

    def stack(self, other: ResidualGenerator) -> ResidualGenerator:
        """Both banks side by side on the union of their measured signals.

        Parameters
        ----------
        other : ResidualGenerator
            Another bank, e.g. :func:`plant_innovations` next to :func:`unit_residuals`.

        Returns
        -------
        ResidualGenerator
            Signals of ``self`` then the new ones of ``other``; residuals, groups
            and covariance blocks of ``self`` then ``other``.
        """
        signals = self.signals + tuple(n for n in other.signals if n not in self.signals)
        index = {n: k for k, n in enumerate(signals)}

        def widen(M: sp.csr_array, names: tuple[str, ...]) -> sp.csr_array:
            P = sp.csr_array((np.ones(len(names)), ([index[n] for n in names], range(len(names)))),
                             shape=(len(signals), len(names)))
            return sp.csr_array(M @ P.T)

        cov = sla.block_diag(self.covariance, other.covariance)
        return ResidualGenerator(
            sp.block_diag([self.F, other.F], format="csr"),
            sp.vstack([widen(self.G, self.signals), widen(other.G, other.signals)], format="csr"),
            sp.block_diag([self.H, other.H], format="csr"),
            sp.vstack([widen(self.J, self.signals), widen(other.J, other.signals)], format="csr"),
            signals, self.residuals + other.residuals, self.groups + other.groups,
            np.concatenate([self.group_index, other.group_index + len(self.groups)]),
            cov, self.sources + other.sources,
        )


class BlockFilter:
    """The residual bank of a :class:`ResidualGenerator` run on blocks of samples.

    The bank's filter matrix is block diagonal: the predictors of different units
    share no state. Each block of at most ``small`` states (a unit's predictor)
    runs as its own dense recursion in a compiled loop over the samples, its state
    held in registers. The remaining large blocks (a plant-wide Kalman filter) run
    vectorized in time: a block of ``C * L`` samples is cut into C chunks of
    ``lag = L`` samples that run side by side as the columns of one matrix, ``L``
    sparse products ``F X`` give every chunk's response from a zero state, one
    short recursion ``x_{c+1} = F^L x_c + e_c`` over the chunks gives their true
    starting states, and ``r += (H F^j) x_c`` adds those in. Both are the
    arithmetic of :meth:`ResidualGenerator.step` reordered, equal to it up to
    rounding.

    Parameters
    ----------
    generator : ResidualGenerator
        The bank to run.
    lag : int
        Chunk length L of the large blocks (fewer when the powers ``H F^j`` would
        hold more than ``max_nonzeros`` entries, as for a dense plant-wide filter).
    block : int
        Samples per block (the working arrays stay in cache).
    max_nonzeros : int
        Budget for the stored powers ``H F^j``.
    small : int
        Largest number of states of a block run by the compiled recursion.

    Notes
    -----
    Seed Sec. 1, subtask T3.1.4 (fault detection at scale). The blocks are the
    connected components of the graph of ``F`` and ``H``. Cost per sample: the
    multiply-adds of the blocks' dense matrices for the small ones;
    ``2 nnz(F) + nnz(G) + nnz(J) + nnz(H F^j)`` in ``2 L + C`` sparse products per
    block of samples for the large ones.
    """

    def __init__(self, generator: ResidualGenerator, lag: int = 32, block: int = 4096,
                 max_nonzeros: int = 4_000_000, small: int = 64) -> None:
        F, G, H, J = (sp.csr_array(M) for M in (generator.F, generator.G, generator.H, generator.J))
        n, p = F.shape[0], H.shape[0]
        graph = sp.bmat([[abs(F), abs(H).T], [abs(H), None]], format="csr") if n else sp.csr_array((p, p))
        _, label = csgraph.connected_components(graph, directed=False)
        state_label, residual_label = label[:n], label[n:]
        sizes = np.bincount(state_label, minlength=label.max(initial=-1) + 1)
        little = sizes <= int(small)
        self._pack_small(F, G, H, J, state_label, residual_label, little)
        self._large_states = np.flatnonzero(~little[state_label])
        self._large_residuals = np.flatnonzero(~little[residual_label])
        Fl = sp.csr_array(F[self._large_states][:, self._large_states])
        self.G = sp.csr_array(G[self._large_states])
        self.H = sp.csr_array(H[self._large_residuals][:, self._large_states])
        self.J = sp.csr_array(J[self._large_residuals])
        self.F = Fl
        powers, P, total = [self.H], self.H, self.H.nnz
        FL = Fl
        while len(powers) < int(lag):
            P = sp.csr_array(P @ Fl)
            if total + P.nnz > max_nonzeros:
                break
            powers.append(P)
            total += P.nnz
            FL = sp.csr_array(FL @ Fl)
        self.powers = powers
        self.lag = len(powers)
        self.F_lag = FL if self.lag > 1 else Fl
        # Without large blocks, short blocks of samples keep the transposed signals in cache.
        self.block = max(int(block), self.lag) if self._large_states.size else min(int(block), 512)
        self.n_residuals = p

    def _pack_small(self, F: sp.csr_array, G: sp.csr_array, H: sp.csr_array, J: sp.csr_array,
                    state_label: np.ndarray, residual_label: np.ndarray, little: np.ndarray) -> None:
        """The small blocks' index lists and dense matrices, flattened for ``_kernels.filter_blocks``."""
        kept = np.flatnonzero(little)
        renumber = np.full(little.size, -1, dtype=np.int64)
        renumber[kept] = np.arange(kept.size)
        xs_label, rs_label = renumber[state_label], renumber[residual_label]
        states, x_local, n = _local(xs_label, kept.size)
        residuals, r_local, p = _local(rs_label, kept.size)
        # The signals a block reads: the columns of its rows of G and J.
        G, J = G.tocoo(), J.tocoo()
        width = max(G.shape[1], 1)
        keys = np.unique(np.concatenate([xs_label[G.row] * width + G.col, rs_label[J.row] * width + J.col]))
        keys = keys[keys >= 0]
        signals = keys % width
        m = np.bincount(keys // width, minlength=kept.size)
        m_start = np.concatenate([[0], np.cumsum(m)])

        def signal_local(block: np.ndarray, col: np.ndarray) -> np.ndarray:
            return np.searchsorted(keys, block * width + col) - m_start[block]

        sizes = np.column_stack([n * n, n * m, p * n, p * m])
        starts = np.vstack([np.zeros((1, 4), dtype=np.int64), np.cumsum(sizes, axis=0)])
        mats = [np.zeros(int(starts[-1, i])) for i in range(4)]
        F, H = F.tocoo(), H.tocoo()
        for i, (M, rows, row_local, cols_of) in enumerate([
            (F, xs_label[F.row], x_local[F.row], lambda b, M: (x_local[M.col], n[b])),
            (G, xs_label[G.row], x_local[G.row], lambda b, M: (signal_local(b, M.col), m[b])),
            (H, rs_label[H.row], r_local[H.row], lambda b, M: (x_local[M.col], n[b])),
            (J, rs_label[J.row], r_local[J.row], lambda b, M: (signal_local(b, M.col), m[b])),
        ]):
            inside = rows >= 0
            M = sp.coo_array((M.data[inside], (M.row[inside], M.col[inside])), shape=M.shape)
            b, local_row = rows[inside], row_local[inside]
            local_col, ncols = cols_of(b, M)
            np.add.at(mats[i], starts[b, i] + local_row * ncols + local_col, M.data)
        counts = np.column_stack([n, m, p])
        self._offsets = np.ascontiguousarray(np.hstack([
            np.vstack([np.zeros((1, 3), dtype=np.int64), np.cumsum(counts, axis=0)]), starts]), dtype=np.int64)
        self._small = (states, np.ascontiguousarray(signals, dtype=np.int64), residuals, *mats)

    def run(self, s: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals of the samples ``s`` (N, n_signals) from state ``x``; returns ``(r, x_end)``.

        Parameters
        ----------
        s : ndarray, shape (N, n_signals)
            Measured signals, generator order.
        x : ndarray, shape (n_states,)
            Filter state before the first sample.

        Returns
        -------
        r : ndarray, shape (N, n_residuals)
            Residuals, not whitened (a transposed view of a channel-major array).
        x_end : ndarray, shape (n_states,)
            Filter state after the last sample.
        """
        N = s.shape[0]
        out = np.empty((self.n_residuals, N))
        x = np.array(x, dtype=float)
        for start in range(0, N, self.block):
            stop = min(start + self.block, N)
            x = self.block_into(s[start:stop], x, out[:, start:stop])
        return out.T, x

    def block_into(self, seg: np.ndarray, x: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Residuals of one block ``seg`` (T, n_signals) into ``out`` (n_residuals, T); returns the end state.

        Parameters
        ----------
        seg : ndarray, shape (T, n_signals)
            Measured signals of the block.
        x : ndarray, shape (n_states,)
            Filter state before the block.
        out : ndarray, shape (n_residuals, T)
            Where the residuals go (channel-major).

        Returns
        -------
        ndarray, shape (n_states,)
            Filter state after the block.
        """
        from plantwise.detect import _kernels

        x = np.array(x, dtype=float)
        if self._offsets.shape[0] > 1:
            _kernels.filter_blocks(np.ascontiguousarray(seg.T), self._offsets, *self._small, x, out)
        if self._large_states.size or self._large_residuals.size:
            large = np.empty((self._large_residuals.size, seg.shape[0]))
            x[self._large_states] = self._time_parallel(seg, x[self._large_states], large)
            out[self._large_residuals] = large
        return x

    def _time_parallel(self, seg: np.ndarray, x: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The large blocks of one block of samples, vectorized in time; returns their end state."""
        T, L = seg.shape[0], self.lag
        C = T // L if T >= 2 * L else 0
        head = C * L
        if C:
            # Chunk c, step j is sample c L + j; store it at [:, j, c] so every step is contiguous.
            s_perm = np.ascontiguousarray(seg[:head].reshape(C, L, -1).transpose(2, 1, 0)).reshape(-1, head)
            V = (self.G @ s_perm).reshape(-1, L, C)
            R = (self.J @ s_perm).reshape(-1, L, C)
            X = np.zeros((V.shape[0], C))
            for j in range(L):
                R[:, j] += self.H @ X
                X = self.F @ X
                X += V[:, j]
            starts = np.empty_like(X)
            for c in range(C):
                starts[:, c] = x
                x = self.F_lag @ x + X[:, c]
            for j in range(L):
                R[:, j] += self.powers[j] @ starts
            out[:, :head].reshape(-1, C, L)[...] = R.transpose(0, 2, 1)
        for k in range(head, T):
            out[:, k] = self.H @ x + self.J @ seg[k]
            x = self.F @ x + self.G @ seg[k]
        return x


def _local(label: np.ndarray, n_labels: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices with a label >= 0 grouped by label, each index's rank in its label, and the label counts."""
    order = np.argsort(label, kind="stable")
    order = order[label[order] >= 0]
    count = np.bincount(label[order], minlength=n_labels)
    start = np.concatenate([[0], np.cumsum(count)])
    rank = np.full(label.size, -1, dtype=np.int64)
    rank[order] = np.arange(order.size) - start[label[order]]
    return order.astype(np.int64), rank, count


def _check_sensors(sensors: Mapping[str, float]) -> dict[str, float]:
    if not isinstance(sensors, Mapping) or not sensors:
        raise DataError("sensors must map each measured signal name to its noise standard deviation.")
    out = {}
    for name, std in sensors.items():
        value = float(std)
        if not np.isfinite(value) or value <= 0:
            raise DataError(
                f"the noise standard deviation of sensor {name!r} must be positive and finite; got {std!r}. "
                "Give a small positive value for a nearly exact sensor."
            )
        out[str(name)] = value
    return out


def _filter_block(
    model: StateSpace, Mu: np.ndarray, My: np.ndarray, sigma_e: np.ndarray, Q_extra: np.ndarray | None
) -> tuple[np.ndarray, ...]:
    """F, G, H, J and residual covariance of one errors-in-variables Kalman predictor."""
    A, B, C, D = (np.asarray(M.toarray() if sp.issparse(M) else M, dtype=float)
                  for M in (model.A, model.B, model.C, model.D))
    Sig = np.diag(sigma_e ** 2)
    Gw, Gv = -B @ Mu, My - D @ Mu
    Q = Gw @ Sig @ Gw.T + (0.0 if Q_extra is None else Q_extra)
    R = Gv @ Sig @ Gv.T
    S = Gw @ Sig @ Gv.T
    K, cov = kalman_gain(A, C, Q, R, S)
    F = A - K @ C
    G = B @ Mu + K @ (My - D @ Mu)
    return F, G, -C, My - D @ Mu, cov


def unit_residuals(
    plant: Plant,
    sensors: Mapping[str, float],
    units: Sequence[str] | None = None,
    process_noise: Mapping[str, np.ndarray] | None = None,
    predictors: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
) -> ResidualGenerator:
    """Per-submodel residual generators driven by the measured signals at each unit's boundary.

    Parameters
    ----------
    plant : Plant
        Discrete-time plant with identified submodels.
    sensors : mapping of str to float
        Measured signals and the standard deviation of their sensor noise: external
        inputs by name (``"FF"``), submodel outputs as ``"unit.signal"``.
    units : sequence of str, optional
        Units to monitor; by default every active unit whose inputs can be formed
        from measured signals and which has a measured output.
    process_noise : mapping of str to ndarray, optional
        Extra state noise covariance per unit (n_states x n_states), e.g. from an
        identified innovation model; it adds to the input-noise term.
    predictors : mapping of str to (K, Sigma), optional
        An identified innovations form per unit, x+ = A x + B u + K e, y = C x + D u + e
        with Cov(e) = Sigma (ARX: the observer-form K, subspace: its Kalman gain). The unit's
        residual is then that model's one-step prediction error, white under the model,
        instead of a Riccati solution from sensor and process noise (valid when the
        measured inputs are accurate; the unit must have all its outputs measured).

    Returns
    -------
    ResidualGenerator
        One group per unit; residual ``unit:signal`` per measured output.

    Raises
    ------
    StructureError
        A requested unit is switched off, reads an unmeasured signal or has no
        measured output; or no unit can be monitored.
    ModelError
        The plant is continuous-time, or a ``predictors`` entry has the wrong shapes.
    DataError
        A sensor's standard deviation is not positive and finite.
    NumericalError
        A unit's Riccati equation has no stabilizing solution.

    Notes
    -----
    Seed Sec. 2.1 (the interconnection L by signal names) and Sec. 1, subtask
    T3.1.4 (fault detection in large-scale systems). Gertler (1998), Sec. 3.2,
    residuals from input-output models; the unit's inputs
    are ``u_m = L_uw w_m + L_uy y_m`` with measured sources, so a fault outside the
    unit and its sensors cannot reach its residual. Noise covariances follow from the
    sensor noise as in the module notes.

    Examples
    --------
    >>> from plantwise.models import StateSpace
    >>> from plantwise.plant import Plant
    >>> tank = StateSpace([[0.9]], [[0.1]], [[1.0]], input_names=["inflow"], output_names=["level"])
    >>> plant = Plant("tanks", Ts=1.0)
    >>> plant.add_input("feed")
    >>> plant.add_submodel("tank1", tank)
    >>> plant.add_submodel("tank2", tank)
    >>> plant.connect("tank1.inflow", "feed")
    >>> plant.connect("tank2.inflow", "tank1.level")
    >>> generator = unit_residuals(plant, {"feed": 0.01, "tank1.level": 0.01, "tank2.level": 0.01})
    >>> generator.residuals, generator.signals
    (('tank1:level', 'tank2:level'), ('feed', 'tank1.level', 'tank2.level'))
    """
    if plant.Ts is None:
        raise ModelError("residual generation needs a discrete-time plant; build it with Ts (e.g. boiler_house(Ts=0.2)).")
    sensors = _check_sensors(sensors)
    conn = plant.interconnection()
    names = tuple(sensors)
    col = {n: k for k, n in enumerate(names)}
    sig = np.array([sensors[n] for n in names])
    L_uw, L_uy = conn.L_uw.tocsr(), conn.L_uy.tocsr()
    u_row = {n: k for k, n in enumerate(conn.u)}
    active = plant.active_submodels
    candidates = list(active if units is None else units)
    blocks, residuals, groups, group_index, sources, covs = [], [], [], [], [], []
    for name in candidates:
        unit = plant[name]
        if not unit.active:
            raise StructureError(f"unit {name!r} is switched off; switch it on or leave it out of units.")
        measured_out = [k for k, o in enumerate(unit.outputs) if unit.signal(o) in col]
        Mu = np.zeros((len(unit.inputs), len(names)))
        missing = []
        for i, local in enumerate(unit.inputs):
            r = u_row[unit.signal(local)]
            for L, labels in ((L_uw, conn.w), (L_uy, conn.y)):
                start, stop = L.indptr[r], L.indptr[r + 1]
                for c, v in zip(L.indices[start:stop], L.data[start:stop]):
                    src = labels[c]
                    if src in col:
                        Mu[i, col[src]] += v
                    else:
                        missing.append(src)
        if missing or not measured_out:
            if units is None:
                continue
            why = f"reads unmeasured signals {sorted(set(missing))}" if missing else "has no measured output"
            raise StructureError(f"unit {name!r} {why}; add them to sensors or leave the unit out.")
        model = unit.model.absorb_delay()  # dead times as states: the residual sees them exactly
        rows = np.array(measured_out)
        model = StateSpace(model.A, model.B, np.asarray(_dense(model.C))[rows], np.asarray(model.D)[rows],
                           Ts=model.Ts)
        My = np.zeros((len(rows), len(names)))
        for j, k in enumerate(rows):
            My[j, col[unit.signal(unit.outputs[k])]] = 1.0
        Q_extra = None if process_noise is None or name not in process_noise else np.asarray(process_noise[name])
        # Only the unit's own sensors enter its filter: work on those columns.
        used = np.flatnonzero(np.any(Mu != 0, axis=0) | np.any(My != 0, axis=0))
        if predictors is not None and name in predictors:
            F, G, H, J, cov = _innovations_block(model, Mu[:, used], My[:, used], predictors[name], name)
        else:
            F, G, H, J, cov = _filter_block(model, Mu[:, used], My[:, used], sig[used], Q_extra)
        blocks.append((F, _scatter(G, used, len(names)), H, _scatter(J, used, len(names))))
        covs.append(cov)
        reads = frozenset(names[c] for c in np.nonzero(np.any(Mu != 0, axis=0))[0])
        for k in rows:
            out = unit.signal(unit.outputs[k])
            residuals.append(f"{name}:{unit.outputs[k]}")
            group_index.append(len(groups))
            sources.append(reads | {out})
        groups.append(name)
    if not groups:
        raise StructureError("no unit can be monitored: none has all its inputs and an output measured.")
    return ResidualGenerator(
        sp.block_diag([b[0] for b in blocks], format="csr"),
        sp.vstack([b[1] for b in blocks], format="csr"),
        sp.block_diag([b[2] for b in blocks], format="csr"),
        sp.vstack([b[3] for b in blocks], format="csr"),
        names, tuple(residuals), tuple(groups), np.array(group_index, dtype=int),
        sla.block_diag(*covs), tuple(sources),
    )


def _innovations_block(model: StateSpace, Mu: np.ndarray, My: np.ndarray, predictor: tuple[np.ndarray, np.ndarray],
                       name: str) -> tuple[np.ndarray, ...]:
    """F, G, H, J and covariance of the one-step predictor of an identified innovations form."""
    A, B, C, D = (np.asarray(M.toarray() if sp.issparse(M) else M, dtype=float)
                  for M in (model.A, model.B, model.C, model.D))
    K = np.asarray(predictor[0], dtype=float).reshape(A.shape[0], -1)
    cov = np.atleast_2d(np.asarray(predictor[1], dtype=float))
    if K.shape[1] != C.shape[0] or cov.shape != (C.shape[0], C.shape[0]):
        raise ModelError(f"predictor of unit {name!r}: K must be (n_states, n_outputs) = {(A.shape[0], C.shape[0])} "
                         f"and Sigma (n_outputs, n_outputs); got {K.shape} and {cov.shape}.")
    F = A - K @ C
    G = B @ Mu + K @ (My - D @ Mu)
    return F, G, -C, My - D @ Mu, cov


def _scatter(M: np.ndarray, columns: np.ndarray, width: int) -> sp.csr_array:
    rows, cols = np.nonzero(M)
    return sp.csr_array((M[rows, cols], (rows, columns[cols])), shape=(M.shape[0], width))


def _dense(M: object) -> np.ndarray:
    return M.toarray() if sp.issparse(M) else np.asarray(M)


def plant_innovations(
    plant: Plant, sensors: Mapping[str, float], process_noise: np.ndarray | None = None
) -> ResidualGenerator:
    """Innovations of a Kalman filter on the plant-wide model (one residual group ``"plant"``).

    The global model is assembled from the external inputs to every measured
    submodel output (:meth:`Plant.global_model`); the measured external inputs drive
    it, with their sensor noise entering as errors in variables.

    Parameters
    ----------
    plant : Plant
        Discrete-time plant with identified submodels.
    sensors : mapping of str to float
        Measured signals and their sensor-noise standard deviations, as in
        :func:`unit_residuals`; every external input must be measured, and at
        least one submodel output (``"unit.signal"``).
    process_noise : ndarray, shape (n_states, n_states), optional
        Extra state noise covariance of the global model (states in
        :meth:`Plant.global_model` order).

    Returns
    -------
    ResidualGenerator
        One group ``"plant"`` with a residual ``plant:unit.signal`` per measured
        submodel output; every residual depends on every sensor.

    Raises
    ------
    StructureError
        An external input is not measured, a sensor is neither an external input
        nor a submodel output, or no submodel output is measured.
    NumericalError
        The filter's Riccati equation has no stabilizing solution (an unstable
        mode not observable from the measured outputs).

    Notes
    -----
    Seed Sec. 2.1 (the plant-wide model from submodels and L) and Sec. 1,
    subtask T3.1.4 (fault detection). Basseville & Nikiforov (1993), Sec. 3.2.4
    (innovations of the Kalman filter as the residual of a state-space model);
    Anderson & Moore (1979), Ch. 5. The filter is dense on the global model:
    its cost grows with the cube of the plant's states.

    Examples
    --------
    >>> from plantwise.models import StateSpace
    >>> from plantwise.plant import Plant
    >>> tank = StateSpace([[0.9]], [[0.1]], [[1.0]], input_names=["inflow"], output_names=["level"])
    >>> plant = Plant("tanks", Ts=1.0)
    >>> plant.add_input("feed")
    >>> plant.add_submodel("tank1", tank)
    >>> plant.add_submodel("tank2", tank)
    >>> plant.connect("tank1.inflow", "feed")
    >>> plant.connect("tank2.inflow", "tank1.level")
    >>> innovations = plant_innovations(plant, {"feed": 0.01, "tank1.level": 0.01, "tank2.level": 0.01})
    >>> innovations.residuals, innovations.covariance.shape
    (('plant:tank1.level', 'plant:tank2.level'), (2, 2))
    """
    sensors = _check_sensors(sensors)
    missing = [w for w in plant.inputs if w not in sensors]
    if missing:
        raise StructureError(f"external inputs {missing} are not measured; the plant-wide filter needs them all.")
    view = plant.copy()
    measured_y = [n for n in sensors if n not in plant.inputs]
    sources = set(plant.sources())
    unknown = [n for n in measured_y if n not in sources]
    if unknown:
        raise StructureError(f"sensors {unknown} are neither external inputs nor submodel outputs of the plant.")
    if not measured_y:
        raise StructureError("no submodel output is measured; the plant-wide filter has nothing to compare.")
    for name in list(view.outputs):
        view.remove_output(name)
    labels = [f"_m{k}" for k in range(len(measured_y))]
    for label, signal_name in zip(labels, measured_y):
        view.add_output(label, signal_name)
    model = view.global_model(sparse=False)
    names = tuple(plant.inputs) + tuple(measured_y)
    sig = np.array([sensors[n] for n in names])
    n_w = len(plant.inputs)
    Mu = np.hstack([np.eye(n_w), np.zeros((n_w, len(measured_y)))])
    My = np.hstack([np.zeros((len(measured_y), n_w)), np.eye(len(measured_y))])
    F, G, H, J, cov = _filter_block(model, Mu, My, sig, process_noise)
    everything = frozenset(names)
    return ResidualGenerator(
        sp.csr_array(F), sp.csr_array(G), sp.csr_array(H), sp.csr_array(J), names,
        tuple(f"plant:{n}" for n in measured_y), ("plant",), np.zeros(len(measured_y), dtype=int),
        cov, tuple(everything for _ in measured_y),
    )
