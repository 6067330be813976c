"""Command line: ``plantwise run|demo|identify|merge|assemble|reduce|design|detect|report``, ``plant``, ``store``.

The workflow commands are in :mod:`plantwise.workflows.cli`, ``plant show`` in
:mod:`plantwise.plant.cli`, the store commands in :mod:`plantwise.store.cli`.
"""

from __future__ import annotations

import sys

import click

from plantwise.errors import PlantwiseError
from plantwise.plant.cli import plant
from plantwise.store.cli import store
from plantwise.workflows.cli import COMMANDS


@click.group()
@click.version_option(package_name="plantwise")
def cli() -> None:
    """plantwise: identification and model management of large interconnected plants."""


for _command in COMMANDS:
    cli.add_command(_command)
cli.add_command(plant)
cli.add_command(store)


def main() -> None:
    """Entry point: plantwise errors print as one clear line and exit with status 2."""
    try:
        status = cli(standalone_mode=False)
    except PlantwiseError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    except OSError as exc:  # a folder that cannot be written, a disk that is full: the file, not a traceback
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        click.echo(f"error: {where}{exc.strerror or exc}", err=True)
        sys.exit(2)
    except (KeyboardInterrupt, click.exceptions.Abort):
        click.echo("interrupted: what was stored is complete; rerun to continue from there.", err=True)
        sys.exit(130)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    sys.exit(status if isinstance(status, int) else 0)
