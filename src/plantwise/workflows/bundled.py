"""Plant descriptions shipped with plantwise, and the function that writes them.

``data/boiler_house.toml`` (+ ``.npz``) is :func:`plantwise.workflows.boiler_house`
in continuous time with the pressure-dependent consumer k_L = 100 (strictly
stable; seed Sec. 2.7, DESIGN.md). Regenerate it after changing the boiler
house with ``python -c "from plantwise.workflows import write_boiler_house_description as w; w()"``.
"""

from __future__ import annotations

from pathlib import Path

from plantwise.plant import Plant, read_plant, write_plant
from plantwise.workflows.boiler_house import boiler_house

__all__ = ["DATA_DIR", "BOILER_HOUSE_FILE", "bundled_boiler_house", "write_boiler_house_description"]

DATA_DIR = Path(__file__).resolve().parent / "data"
BOILER_HOUSE_FILE = DATA_DIR / "boiler_house.toml"
BOILER_HOUSE_CONSUMER_GAIN = 100.0


def write_boiler_house_description(path: str | Path = BOILER_HOUSE_FILE) -> tuple[Path, Path]:
    """Write the continuous boiler house (k_L = 100) as a description; returns both file paths.

    Parameters
    ----------
    path : str or Path
        Topology file (``.toml``, ``.yaml`` or ``.yml``); default the bundled
        :data:`BOILER_HOUSE_FILE`, which this regenerates.

    Returns
    -------
    (Path, Path)
        The topology file and the ``.npz`` of matrices next to it.

    Raises
    ------
    FileFormatError
        Unknown suffix, or the files cannot be written.

    Notes
    -----
    Seed Sec. 2.7 boiler house (:func:`boiler_house`, ``Ts=None``,
    ``consumer_gain=100``), written by :func:`plantwise.plant.write_plant`.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     topology, matrices = write_boiler_house_description(Path(tmp) / "house.toml")
    ...     print(topology.name, matrices.name)
    house.toml house.npz
    """
    return write_plant(boiler_house(Ts=None, consumer_gain=BOILER_HOUSE_CONSUMER_GAIN), path)


def bundled_boiler_house() -> Plant:
    """The bundled boiler house, read from ``data/boiler_house.toml``.

    Returns
    -------
    Plant
        The continuous-time boiler house of :func:`boiler_house` with k_L = 100
        (strictly stable), as :func:`plantwise.plant.read_plant` reads it.

    Raises
    ------
    FileFormatError
        The bundled files are missing or damaged (reinstall plantwise, or
        regenerate them with :func:`write_boiler_house_description`).

    Notes
    -----
    Seed Sec. 2.7 boiler house; DESIGN.md for T and k_L.

    Examples
    --------
    >>> bundled_boiler_house().global_model().n_states
    7
    """
    return read_plant(BOILER_HOUSE_FILE)

