"""Command line for plant descriptions: ``plantwise plant show FILE``.

The group is attached to the main ``plantwise`` command in :mod:`plantwise.cli`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse import csgraph

from plantwise.errors import PlantwiseError
from plantwise.linalg.stability import eigenvalues
from plantwise.models import StateSpace
from plantwise.plant.description import read_plant
from plantwise.plant.expressions import format_terms
from plantwise.plant.plant import Plant

__all__ = ["plant", "show", "describe_plant", "stability_text"]

# Largest coupled block of A whose poles are computed densely (O(n^3)); above
# it a discrete model's spectral radius is estimated with ARPACK.
_DENSE_POLES_MAX = 2000
# ARPACK restarts before giving up: a bounded wait for badly non-normal blocks.
_ARPACK_RESTARTS = 300


@click.group("plant")
def plant() -> None:
    """Plant descriptions: topology (.toml/.yaml) plus matrices (.npz)."""


@plant.command("show")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--limit", type=click.IntRange(min=1), default=None,
              help="List at most N submodels, connections and outputs (default: all).")
@click.option("--unconnected", type=click.Choice(["error", "external"]), default="error", show_default=True,
              help="Assemble with unconnected submodel inputs as an error or as extra external inputs.")
@click.pass_context
def show(ctx: click.Context, file: Path, limit: int | None, unconnected: str) -> None:
    """Print the plant in FILE: submodels, signals, connections and the global model."""
    try:
        loaded = read_plant(file)
    except PlantwiseError as exc:
        click.echo(f"error: {exc}", err=True)
        ctx.exit(2)
    for line in describe_plant(loaded, limit=limit, unconnected=unconnected):
        click.echo(line)


def stability_text(model: StateSpace) -> str:
    """'stable'/'NOT stable' with the spectral radius or the largest real part of the poles.

    The poles of a block-triangular A are those of its diagonal blocks, so A is
    split into the strongly connected components of its sparsity graph (a chain
    of units gives one small block per unit) and each block gets a dense
    eigenvalue solve. Only a block above 2000 states falls back to ARPACK
    (discrete time) or is reported as not computed (continuous time).
    """
    if model.n_states == 0:
        return "static gain"
    measure = "spectral radius" if model.is_discrete else "max Re(pole)"
    values, how = [], ""
    for block in _diagonal_blocks(model.A):
        if block.shape[0] <= _DENSE_POLES_MAX:
            poles = eigenvalues(block.toarray() if sp.issparse(block) else block)
            values.append(np.max(np.abs(poles)) if model.is_discrete else np.max(poles.real))
        elif model.is_discrete:
            radius = _arpack_radius(block)
            if radius is None:
                return f"stability not computed (ARPACK did not converge on a {block.shape[0]}-state block)"
            values.append(radius)
            how = ", ARPACK"
        else:
            return f"stability not computed (continuous, coupled block of {block.shape[0]} states > {_DENSE_POLES_MAX})"
    value = float(max(values))
    stable = value < 1.0 if model.is_discrete else value < 0.0
    return f"{'stable' if stable else 'NOT stable'} ({measure} {value:.4g}{how})"


def _diagonal_blocks(A: Any) -> list[Any]:
    if A.shape[0] <= _DENSE_POLES_MAX:
        return [A]
    A = sp.csr_array(A, copy=True)
    A.eliminate_zeros()
    n_blocks, labels = csgraph.connected_components(A, directed=True, connection="strong")
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(n_blocks + 1))
    return [A[idx][:, idx] for idx in (order[a:b] for a, b in zip(bounds[:-1], bounds[1:]))]


def _arpack_radius(A: Any) -> float | None:
    try:
        largest = spla.eigs(A, k=1, which="LM", ncv=min(A.shape[0] - 1, 60), tol=1e-10,
                            return_eigenvectors=False, maxiter=_ARPACK_RESTARTS)
    except (spla.ArpackNoConvergence, ValueError, RuntimeError):
        return None
    return float(np.max(np.abs(largest)))


def _table(rows: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return ["  " + "  ".join(cell.ljust(w) for cell, w in zip(r, widths)).rstrip() for r in rows]


def _limited(items: list[str], limit: int | None) -> list[str]:
    if limit is None or len(items) <= limit:
        return items
    return items[:limit] + [f"  ... and {len(items) - limit} more (--limit)"]


def describe_plant(p: Plant, limit: int | None = None, unconnected: str = "error") -> list[str]:
    """The lines ``plantwise plant show`` prints."""
    units = p.submodels
    n_on = len(p.active_submodels)
    n_missing = sum(1 for u in units.values() if u.model is None)
    time = "continuous time" if p.Ts is None else f"Ts = {p.Ts:g} s"
    lines = [
        f"plant {p.name!r}: {len(units)} submodels ({n_on} on, {len(units) - n_on} off, "
        f"{n_missing} not identified), {time}",
        f"external inputs ({len(p.inputs)}): {', '.join(p.inputs) or '-'}",
        f"external outputs ({len(p.outputs)}):",
    ]
    lines += _limited([f"  {z} = {format_terms(t) if t else '0'}" for z, t in p.outputs.items()], limit)
    lines.append(f"submodels ({len(units)}):")
    if units:
        rows = [["", "name", "order", "inputs", "outputs", "stability"]]
        for u in units.values():
            order = "-" if u.model is None else str(u.model.n_states)
            stability = "not identified" if u.model is None else stability_text(u.model)
            rows.append(["on" if u.active else "off", u.name, order, ", ".join(u.inputs) or "-",
                         ", ".join(u.outputs) or "-", stability])
        table = _table(rows)
        lines += [table[0]] + _limited(table[1:], limit)
    n_u = sum(len(u.inputs) for u in units.values())
    n_y = sum(len(u.outputs) for u in units.values())
    loose = p.unconnected_inputs()
    lines.append(
        f"signals: {len(p.inputs)} external inputs, {len(p.outputs)} external outputs, "
        f"{n_u} submodel inputs ({len(p.connections)} connected), {n_y} submodel outputs"
    )
    if loose:
        lines.append(f"unconnected inputs of active submodels ({len(loose)}): "
                     + ", ".join(loose[: limit or len(loose)]) + (" ..." if limit and len(loose) > limit else ""))
    lines.append(f"connections ({len(p.connections)}):")
    lines += _limited([f"  {t} = {format_terms(v)}" for t, v in p.connections.items()], limit)
    lines.append(_global_text(p, unconnected))
    return lines


def _global_text(p: Plant, unconnected: str) -> str:
    try:
        model = p.global_model(unconnected=unconnected)
    except PlantwiseError as exc:
        return f"global model: cannot be assembled: {exc}"
    return (
        f"global model: {model.n_states} states, {model.n_inputs} inputs, {model.n_outputs} outputs; "
        f"{stability_text(model)}"
    )
