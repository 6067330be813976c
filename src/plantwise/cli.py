"""Command line: ``plantwise demo``, ``plantwise plant show``, ``plantwise store ls|show|diff|export``."""

from __future__ import annotations

import json
import sys

import click

from plantwise.errors import PlantwiseError
from plantwise.plant.cli import plant
from plantwise.store.cli import store


@click.group()
@click.version_option(package_name="plantwise")
def cli() -> None:
    """plantwise: identification and model management of large interconnected plants."""


@cli.command()
@click.option("--output", "output_dir", default="demo-output", show_default=True,
              type=click.Path(file_okay=False), help="Folder for the report files.")
@click.option("--samples", default=4000, show_default=True, type=click.IntRange(min=100),
              help="Number of simulated samples.")
@click.option("--seed", default=0, show_default=True, type=int, help="Random seed.")
def demo(output_dir: str, samples: int, seed: int) -> None:
    """Simulate the demo boiler, identify an ARX model, report its fit and parameters."""
    from plantwise.workflows import run_unit_demo

    result = run_unit_demo(output_dir, n_samples=samples, seed=seed)
    model = result.model
    click.echo("plantwise demo: boiler 1 of the seed's boiler house (Sec. 2.7), ZOH Ts = 1 s")
    click.echo(f"identified {model!r} from {model.provenance.n_samples} equations")
    click.echo(result.table())
    click.echo(f"noise variance s^2 = {model.noise_variance:.4f} (true {result.true_model.noise_variance})")
    click.echo(f"FPE = {model.fpe:.4f}   AIC = {model.aic:.1f}")
    click.echo(f"validation fit: simulation {result.validation_fit_simulation:.2f} %, "
               f"one-step prediction {result.validation_fit_one_step:.2f} %")
    click.echo(f"report written to {output_dir}/unit_demo.json and unit_demo.txt")
    click.echo(json.dumps(result.summary()))


cli.add_command(plant)
cli.add_command(store)


def main() -> None:
    """Entry point: plantwise errors print as one clear line and exit with status 2."""
    try:
        cli(standalone_mode=True)
    except PlantwiseError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
