"""Assembly of the plant-wide model from block-diagonal submodels and the interconnection L.

Seed Sec. 2.1: the submodels form M = diag(M_i) with stacked inputs u and
outputs y; the static interconnection is [z; u] = L [w; y]. With
H = (I - L_uy D_M)^-1 and G = (I - D_M L_uy)^-1 the plant-wide model is

    A = A_M + B_M H L_uy C_M        B = B_M H L_uw
    C = L_zy G C_M                  D = L_zw + L_zy G D_M L_uw

(the seed prints D without the factor G). Only one solve is needed: with
X_1 = H L_uy C_M and X_2 = H L_uw, the push-through identity
G = I + D_M H L_uy gives C = L_zy (C_M + D_M X_1) and D = L_zw + L_zy D_M X_2.
Rows of I - L_uy D_M that carry no feedthrough are rows of the identity, so
only the rows R touched by feedthrough are factorized (sparse LU of size |R|).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph
from scipy.sparse import linalg as splinalg

from plantwise.errors import AlgebraicLoopError
from plantwise.models import StateSpace
from plantwise.models.statespace import absorb_delays

__all__ = ["Interconnection", "Block", "block_diagonal", "stack_models", "lft_matrices", "assemble"]

DENSE_LIMIT = 400  # plant-wide models with more states keep sparse A, B, C

_LOOP_RCOND = 1e-12
_SOLVE_BLOCK = 512


@dataclass(frozen=True)
class Interconnection:
    """The static interconnection ``[z; u] = L [w; y]`` with its signal names.

    Attributes
    ----------
    L_zw, L_zy, L_uw, L_uy : scipy.sparse.csr_array
        Blocks of L.
    w, z, u, y : tuple of str
        Names of external inputs, external outputs, submodel inputs
        (``unit.signal``) and submodel outputs, in the order of L's rows and columns.
    """

    L_zw: sp.csr_array
    L_zy: sp.csr_array
    L_uw: sp.csr_array
    L_uy: sp.csr_array
    w: tuple[str, ...]
    z: tuple[str, ...]
    u: tuple[str, ...]
    y: tuple[str, ...]

    @property
    def L(self) -> sp.csr_array:
        """The whole matrix ``[[L_zw, L_zy], [L_uw, L_uy]]``."""
        return sp.block_array([[self.L_zw, self.L_zy], [self.L_uw, self.L_uy]], format="csr")

    @property
    def row_names(self) -> tuple[str, ...]:
        """Names of the rows of L: external outputs z, then submodel inputs u."""
        return self.z + self.u

    @property
    def column_names(self) -> tuple[str, ...]:
        """Names of the columns of L: external inputs w, then submodel outputs y."""
        return self.w + self.y

    def restricted(self, u: Sequence[str], y: Sequence[str]) -> Interconnection:
        """The interconnection of a subset of the submodels' inputs and outputs (others switched off).

        Switching units off removes their inputs (rows) and their outputs (columns, so they drop
        out of every sum); computed from this one, it saves resolving the connections again for
        each on/off configuration.

        Parameters
        ----------
        u, y : sequence of str
            Names of ``self.u`` and ``self.y`` to keep, in their order here.

        Returns
        -------
        Interconnection
        """
        keep_u, keep_y = set(u), set(y)
        rows = [k for k, n in enumerate(self.u) if n in keep_u]
        cols = [k for k, n in enumerate(self.y) if n in keep_y]
        return Interconnection(self.L_zw, sp.csr_array(self.L_zy[:, cols]), sp.csr_array(self.L_uw[rows]),
                               sp.csr_array(self.L_uy[rows][:, cols]), self.w, self.z,
                               tuple(self.u[k] for k in rows), tuple(self.y[k] for k in cols))


def block_diagonal(blocks: Sequence[np.ndarray | sp.sparray], shape: tuple[int, int]) -> sp.csr_array:
    """Sparse block-diagonal matrix of dense or sparse blocks.

    Dense blocks of equal shape are stacked and scanned for non-zeros in one
    vectorized pass, so 10,000 small blocks cost a few array operations.
    """
    sizes = np.array([b.shape for b in blocks], dtype=np.int64).reshape(-1, 2)
    if tuple(sizes.sum(axis=0)) != tuple(shape):
        raise ValueError(f"blocks fill {tuple(sizes.sum(axis=0))}, expected {shape}")
    offsets = np.vstack([np.zeros((1, 2), dtype=np.int64), np.cumsum(sizes, axis=0)[:-1]])
    groups: dict[tuple[int, int], list[int]] = {}
    rows, cols, vals = [], [], []
    for k, block in enumerate(blocks):
        if sp.issparse(block):
            coo = sp.coo_array(block)
            rows.append(coo.row + offsets[k, 0])
            cols.append(coo.col + offsets[k, 1])
            vals.append(coo.data)
        elif block.size:
            groups.setdefault(block.shape, []).append(k)
    for members in groups.values():
        stack = np.stack([np.asarray(blocks[k], dtype=float) for k in members])
        which, i, j = np.nonzero(stack)
        index = np.asarray(members)[which]
        rows.append(i + offsets[index, 0])
        cols.append(j + offsets[index, 1])
        vals.append(stack[which, i, j])
    if not rows:
        return sp.csr_array(shape)
    return sp.csr_array(
        (np.concatenate(vals).astype(float), (np.concatenate(rows), np.concatenate(cols))), shape=shape
    )


def _loop_members(K: sp.csr_array, rows: np.ndarray, owners: Sequence[str]) -> list[list[str]]:
    """Submodels on each feedthrough cycle whose loop matrix is (nearly) singular."""
    n_comp, labels = csgraph.connected_components(K, directed=True, connection="strong")
    loops = []
    for comp in range(n_comp):
        members = np.flatnonzero(labels == comp)
        sub = K[members][:, members].toarray()
        if members.size == 1 and sub[0, 0] == 0.0:
            continue
        loop = np.eye(members.size) - sub
        sv = np.linalg.svd(loop, compute_uv=False)
        if sv[-1] <= _LOOP_RCOND * max(sv[0], 1.0):
            loops.append(sorted({owners[rows[i]] for i in members}))
    return loops


def _solve_feedthrough(K: sp.csr_array, rhs: sp.csr_array, owners: Sequence[str]) -> sp.csr_array:
    """Solve ``(I - K) X = rhs`` exploiting that rows without feedthrough are identity rows."""
    R = np.unique(K.tocoo().row)
    if R.size == 0:
        return rhs
    Rc = np.setdiff1d(np.arange(K.shape[0]), R)
    K_R = K[R]
    M_RR = (sp.eye_array(R.size) - K_R[:, R]).tocsc()
    try:
        lu = splinalg.splu(M_RR)
        rcond_ok = np.all(np.abs(lu.U.diagonal()) > _LOOP_RCOND * max(1.0, float(np.abs(M_RR).max())))
    except RuntimeError:
        rcond_ok = False
    if not rcond_ok:
        loops = _loop_members(K[R][:, R], R, owners)
        if loops:
            described = "; ".join(" -> ".join(loop) for loop in loops)
            raise AlgebraicLoopError(
                f"algebraic loop through direct feedthrough: {described}. I - L_uy D_M is singular, "
                "so the loop has no unique solution; break it with a submodel without feedthrough "
                "(D = 0) or change a gain on the loop."
            )
        lu = splinalg.splu(M_RR)
    b_R = (rhs[R] + K_R[:, Rc] @ rhs[Rc]).tocsc()
    nonzero_cols = np.flatnonzero(np.diff(b_R.indptr))
    rows, cols, vals = [], [], []
    for start in range(0, nonzero_cols.size, _SOLVE_BLOCK):
        block = nonzero_cols[start : start + _SOLVE_BLOCK]
        x = lu.solve(b_R[:, block].toarray())
        r, c = np.nonzero(x)
        rows.append(R[r])
        cols.append(block[c])
        vals.append(x[r, c])
    x_R = sp.csr_array(
        (np.concatenate(vals) if vals else np.zeros(0),
         (np.concatenate(rows) if rows else np.zeros(0, int), np.concatenate(cols) if cols else np.zeros(0, int))),
        shape=rhs.shape,
    )
    keep = sp.diags_array(np.isin(np.arange(K.shape[0]), Rc).astype(float))
    return (keep @ rhs + x_R).tocsr()


def lft_matrices(
    A_M: sp.csr_array,
    B_M: sp.csr_array,
    C_M: sp.csr_array,
    D_M: sp.csr_array,
    conn: Interconnection,
    input_owner: Sequence[str],
) -> tuple[sp.csr_array, sp.csr_array, sp.csr_array, sp.csr_array]:
    """Plant-wide (A, B, C, D) of seed Sec. 2.1, all sparse.

    ``input_owner[k]`` names the submodel of stacked input k (for loop messages).
    """
    K = (conn.L_uy @ D_M).tocsr()
    K.eliminate_zeros()
    rhs = sp.hstack([conn.L_uy @ C_M, conn.L_uw], format="csr")
    X = _solve_feedthrough(K, rhs, input_owner)
    n_x = A_M.shape[0]
    X1, X2 = X[:, :n_x], X[:, n_x:]
    A = (A_M + B_M @ X1).tocsr()
    B = (B_M @ X2).tocsr()
    C = (conn.L_zy @ (C_M + D_M @ X1)).tocsr()
    D = (conn.L_zw + conn.L_zy @ (D_M @ X2)).tocsr()
    return A, B, C, D


def stack_models(models: Sequence[StateSpace]) -> tuple[sp.csr_array, sp.csr_array, sp.csr_array, sp.csr_array]:
    """Block-diagonal (A_M, B_M, C_M, D_M) of the models, in their order."""
    n_x = sum(m.n_states for m in models)
    n_u = sum(m.n_inputs for m in models)
    n_y = sum(m.n_outputs for m in models)
    return (block_diagonal([m.A for m in models], (n_x, n_x)), block_diagonal([m.B for m in models], (n_x, n_u)),
            block_diagonal([m.C for m in models], (n_y, n_x)), block_diagonal([m.D for m in models], (n_y, n_u)))


@dataclass(frozen=True)
class Block:
    """One block of M: a model standing for the plant signals ``inputs``/``outputs`` (names of
    ``Interconnection.u``/``y``), its state names in the global model, and its owner for messages."""

    model: StateSpace
    inputs: Sequence[str]
    outputs: Sequence[str]
    states: Sequence[str]
    owner: str


def assemble(blocks: Sequence[Block], conn: Interconnection, Ts: float | None, name: str | None = None,
             sparse: bool | None = None) -> StateSpace:
    """The plant-wide StateSpace of ``blocks`` connected by ``conn`` (seed Sec. 2.1).

    A block may stand for several submodels (a reduced group); the interconnection's rows and
    columns are permuted to the blocks' signal order where it differs. ``sparse`` None keeps
    A, B, C sparse above DENSE_LIMIT states.
    """
    ins = [s for b in blocks for s in b.inputs]
    outs = [s for b in blocks for s in b.outputs]
    if tuple(ins) != conn.u or tuple(outs) != conn.y:
        u_index = {n: k for k, n in enumerate(conn.u)}
        y_index = {n: k for k, n in enumerate(conn.y)}
        u_perm = [u_index[s] for s in ins]
        y_perm = [y_index[s] for s in outs]
        conn = Interconnection(
            conn.L_zw, sp.csr_array(conn.L_zy[:, y_perm]), sp.csr_array(conn.L_uw[u_perm]),
            sp.csr_array(conn.L_uy[u_perm][:, y_perm]), conn.w, conn.z, tuple(ins), tuple(outs),
        )
    A_M, B_M, C_M, D_M = stack_models([b.model for b in blocks])
    states = [s for b in blocks for s in b.states]
    if any(b.model.has_delay for b in blocks):
        # Dead times become shift-register states behind all the units' own states, so that
        # every unit's states keep their place (and a delay in a loop breaks its algebraic loop).
        A_M, B_M, C_M, D_M, extra = absorb_delays(
            A_M, B_M, C_M, D_M, [d for b in blocks for d in b.model.input_delay],
            [d for b in blocks for d in b.model.output_delay], ins, outs, sparse=True)
        states += extra
    owners = [b.owner for b in blocks for _ in b.inputs]
    A, B, C, D = lft_matrices(A_M, B_M, C_M, D_M, conn, owners)
    if not (A.shape[0] > DENSE_LIMIT if sparse is None else sparse):
        A, B, C = A.toarray(), B.toarray(), C.toarray()
    return StateSpace(A, B, C, D.toarray(), Ts=Ts, input_names=conn.w, output_names=conn.z,
                      state_names=states, name=name)
