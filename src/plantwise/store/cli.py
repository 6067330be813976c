"""The ``plantwise store`` command group: list, show, diff and export stored models.

Every command opens the store read-only (``read_only=True``): a mistyped file
name is an error, not a new empty store, and a store without write access can be read. Store errors are
:class:`~plantwise.errors.StoreError`, which ``plantwise``'s entry point prints
as one line.
"""

from __future__ import annotations

from typing import Any

import click

from plantwise.store.modelstore import ModelStore, VersionInfo
from plantwise.store.serialize import from_document

__all__ = ["store"]


@click.group()
def store() -> None:
    """Versioned model store: list, show, compare and export stored models."""


@store.command("ls")
@click.argument("db", default="models.db", required=False)
@click.option("--name", default=None, help="List the versions of this model instead of all names.")
def ls(db: str, name: str | None) -> None:
    """List model names with their latest and active versions (or the versions of --name)."""
    models = ModelStore(db, read_only=True)
    if name is not None:
        click.echo(f"{'version':>7}  {'created (UTC)':<19}  {'kind':<10}  {'method':<8}  {'fit %':>7}  note")
        for v in models.versions(name):
            click.echo(_version_line(v))
        return
    click.echo(f"{'name':<24}  {'kind':<10}  {'latest':>6}  {'active':>6}")
    for model_name in models.names():
        versions = models.versions(model_name)
        tagged = next((v.version for v in versions if v.active), None)
        click.echo(
            f"{model_name:<24}  {versions[-1].kind:<10}  {versions[-1].version:>6}  "
            f"{'-' if tagged is None else tagged:>6}"
        )


@store.command()
@click.argument("db")
@click.argument("name")
@click.option("--version", "version", type=int, default=None, help="Version to show (default: active, else latest).")
def show(db: str, name: str, version: int | None) -> None:
    """Summarize one stored version: kind, provenance, note and parameters."""
    models = ModelStore(db, read_only=True)
    info = models.info(name, version)
    doc = models.document(name, info.version)
    click.echo(f"{name} v{info.version}{' (active)' if info.active else ''}, stored {info.created}")
    click.echo(f"kind:        {info.kind}")
    click.echo(f"method:      {info.method or '-'}")
    click.echo(f"fit:         {_percent(info.fit)}")
    click.echo(f"fingerprint: {info.fingerprint or '-'}")
    click.echo(f"note:        {info.note or '-'}")
    for line in _details(info.kind, doc):
        click.echo(line)


@store.command()
@click.argument("db")
@click.argument("name")
@click.argument("v1", type=int)
@click.argument("v2", type=int)
def diff(db: str, name: str, v1: int, v2: int) -> None:
    """List the changes from version V1 to version V2 of NAME, one per line."""
    click.echo(str(ModelStore(db, read_only=True).diff(name, v1, v2)))


@store.command()
@click.argument("db")
@click.argument("name")
@click.argument("out", type=click.Path(dir_okay=False, writable=True))
@click.option("--version", "version", type=int, default=None, help="Version to export (default: active, else latest).")
def export(db: str, name: str, out: str, version: int | None) -> None:
    """Write the JSON document of one version of NAME to OUT."""
    models = ModelStore(db, read_only=True)
    version = models.info(name, version).version
    path = models.export(name, version, out)
    click.echo(f"wrote {name} v{version} to {path}")


def _version_line(v: VersionInfo) -> str:
    marker = "*" if v.active else " "
    return (
        f"{v.version:>6}{marker}  {v.created[:19]:<19}  {v.kind:<10}  {v.method or '-':<8}  "
        f"{_percent(v.fit):>7}  {v.note}"
    )


def _percent(fit: float | None) -> str:
    return "-" if fit is None else f"{fit:.2f}"


def _details(kind: str, doc: dict[str, Any]) -> list[str]:
    """Kind-specific lines: the state-space sizes, the plant's submodels or a parameter table."""
    if kind == "statespace":
        n, m = doc["B"]["shape"]
        p = doc["C"]["shape"][0]
        Ts = "continuous" if doc["Ts"] is None else f"Ts = {doc['Ts']} s"
        return [
            f"state space: {n} states, {m} inputs {doc['input_names']}, {p} outputs {doc['output_names']}, {Ts}",
            f"matrices:    {doc['A']['format']}",
        ]
    if kind == "plant":
        submodels = doc["submodels"]
        lines = [f"plant:       {len(submodels)} submodels, {len(doc['connections'])} connections"]
        return lines + [f"  [{'on ' if s['active'] else 'off'}] {n}" for n, s in submodels.items()]
    model = from_document(doc)
    std = model.std if model.has_covariance else [None] * model.n_params
    lines = [
        f"parameters ({model.n_params}), noise variance {model.noise_variance:.6g}:",
        f"  {'name':<16} {'value':>14} {'std':>12}",
    ]
    return lines + [
        f"  {p:<16} {value:>14.6g} {'-' if s is None else format(s, '.4g'):>12}"
        for p, value, s in zip(model.parameter_names, model.parameters, std)
    ]
