"""Readers of the data sets of the DaISy database (De Moor et al., KU Leuven).

The files are the plain-text (and one MATLAB) copies described in the shared data
README: one sample a row, whitespace separated. Several files start with a time or
sample-index column, which is why the MATLAB snippets in the original DaISy
descriptions are off by one column for some of them; the column maps below are
1-based, as in the README, and skip that column.

References
----------
B. De Moor, P. De Gersem, B. De Schutter, W. Favoreel, "DAISY: A database for
identification of systems", Journal A, 38(3):4-5, 1997.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plantwise.data.iodata import IOData
from plantwise.errors import DataError, FileFormatError

__all__ = ["BOOK_RESULTS", "DAISY_SETS", "BookResult", "load_daisy", "default_data_root"]


@dataclass(frozen=True)
class _DaisySet:
    """Where a DaISy set lives and which 1-based columns hold the inputs and outputs."""

    file: str
    inputs: tuple[int, ...]
    outputs: tuple[int, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    Ts: float = 1.0
    mat_variable: str | None = None


def _span(first: int, last: int) -> tuple[int, ...]:
    return tuple(range(first, last + 1))


DAISY_SETS: dict[str, _DaisySet] = {
    "powerplant": _DaisySet(
        "powerplant.dat", _span(2, 6), _span(7, 9),
        ("gas_flow", "turbine_valves", "superheater_spray", "gas_dampers", "air_flow"),
        ("steam_pressure", "main_steam_temp", "reheat_steam_temp"),
        Ts=1228.8,
    ),
    "glassfurnace": _DaisySet(
        "glassfurnace.dat", _span(2, 4), _span(5, 10),
        ("heating_1", "cooling", "heating_2"),
        tuple(f"temperature_{k}" for k in range(1, 7)),
    ),
    "evaporator": _DaisySet(
        "evaporator.dat", _span(1, 3), _span(4, 6),
        ("feed_flow", "vapour_flow", "cooling_water"),
        ("dry_matter", "flow", "temperature"),
    ),
    "steamgen": _DaisySet(
        "steamgen.dat", _span(2, 5), _span(6, 9),
        ("fuel", "air", "level_reference", "disturbance"),
        ("drum_pressure", "excess_O2", "level", "steam_flow"),
        Ts=3.0,
    ),
    "winding": _DaisySet(
        "winding.dat", _span(1, 5), _span(6, 7),
        ("S1", "S2", "S3", "I1_ref", "I3_ref"),
        ("T1", "T3"),
        Ts=0.1,
    ),
    "CD_player_arm": _DaisySet(
        "CD_player_arm.dat", _span(1, 2), _span(3, 4),
        ("u1", "u2"),
        ("y1", "y2"),
    ),
    "flexible_structure": _DaisySet(
        "flexible_structure.mat", _span(1, 2), _span(3, 30),
        ("force_1", "force_2"),
        tuple(f"acceleration_{k}" for k in range(1, 29)),
        Ts=1.0 / 1024.0,
        mat_variable="flexible_structure_dat",
    ),
    # Destillation column (simulated, 90 samples): the 10 % noise level of the four in the file.
    "destill": _DaisySet(
        "destill.dat", _span(7, 11), _span(25, 27),
        tuple(f"u{k}" for k in range(1, 6)), ("y1", "y2", "y3"), Ts=900.0,
    ),
    "dryer2": _DaisySet(
        "dryer2.dat", _span(2, 4), _span(5, 7),
        ("fuel_flow", "fan_speed", "raw_material_flow"), ("y1", "y2", "y3"), Ts=10.0,
    ),
    "cstr": _DaisySet("cstr.dat", (2,), (3, 4), ("coolant_flow",), ("concentration", "temperature"), Ts=6.0),
    "pHdata": _DaisySet("pHdata.dat", (2, 3), (4,), ("acid_flow", "base_flow"), ("pH",), Ts=10.0),
    "thermic_res_wall": _DaisySet(
        "thermic_res_wall.dat", (1, 2), (3,), ("inside_temperature", "outside_temperature"), ("heat_flux",),
    ),
    "dryer": _DaisySet("dryer.dat", (1,), (2,), ("u",), ("y",)),
    "ballbeam": _DaisySet("ballbeam.dat", (1,), (2,), ("beam_angle",), ("ball_position",), Ts=0.1),
    "robot_arm": _DaisySet("robot_arm.dat", (1,), (2,), ("u",), ("y",)),
    "flutter": _DaisySet("flutter.dat", (1,), (2,), ("u",), ("y",)),
    "exchanger": _DaisySet("exchanger.dat", (2,), (3,), ("liquid_flow",), ("outlet_temperature",), Ts=1.0),
    "heating_system": _DaisySet("heating_system.dat", (2,), (3,), ("lamp_voltage",), ("temperature",), Ts=2.0),
}
"""The DaISy sets of the shared data folder: 1-based input and output columns, names, sample times."""


@dataclass(frozen=True)
class BookResult:
    """A published result of the robust combined algorithm (Van Overschee & De Moor 1996, Table 6.1).

    Attributes
    ----------
    order, horizon : int
        The book's n and i.
    identification : int
        Samples 1..identification identify the model; the rest of the record validates it.
    detrend : bool
        Whether the means of the whole record are removed first.
    errors : tuple of float
        Relative errors in % (eq. 6.5; :func:`plantwise.identify.relative_error`): one-step
        prediction on the identification and validation parts, then simulation on both.
    """

    order: int
    horizon: int
    identification: int
    detrend: bool
    errors: tuple[float, float, float, float]


BOOK_RESULTS: dict[str, BookResult] = {
    "dryer": BookResult(4, 15, 500, True, (3.3, 3.2, 8.2, 7.5)),
    "glassfurnace": BookResult(5, 10, 900, True, (10.3, 7.7, 39.6, 32.9)),
    "robot_arm": BookResult(4, 20, 800, True, (1.2, 0.7, 4.5, 2.4)),
    "evaporator": BookResult(4, 10, 3300, False, (20.4, 15.9, 37.6, 37.1)),
    "thermic_res_wall": BookResult(3, 20, 1200, True, (11.8, 7.3, 11.8, 7.4)),
}
"""The book's application results on DaISy sets (Van Overschee & De Moor 1996, Ch. 6, Table 6.1)."""


def default_data_root() -> Path:
    """The shared data folder: ``$PLANTWISE_DATA``, else ``<repository>/../shared/data``."""
    env = os.environ.get("PLANTWISE_DATA")
    if env:
        return Path(env)
    repository = Path(__file__).resolve().parents[3]
    return (repository / ".." / "shared" / "data").resolve()


def load_daisy(name: str, root: str | os.PathLike[str] | None = None) -> IOData:
    """Load a DaISy data set as :class:`IOData` with its channel names and sample time.

    Parameters
    ----------
    name : str
        One of ``DAISY_SETS``: the MIMO "powerplant", "glassfurnace", "evaporator",
        "steamgen", "winding", "CD_player_arm", "flexible_structure", "destill",
        "dryer2", "cstr", "pHdata", and "thermic_res_wall", "dryer", "ballbeam",
        "robot_arm", "flutter", "exchanger", "heating_system".
    root : path-like, optional
        The data folder holding ``daisy/<file>`` (or the DaISy folder itself).
        Defaults to :func:`default_data_root`.

    Returns
    -------
    IOData
        The raw samples (not detrended), ``Ts`` in seconds where DaISy gives one,
        otherwise 1.0; the data set's name as ``name``.

    Raises
    ------
    DataError
        If ``name`` is not a known set.
    FileFormatError
        If the file is missing (the message lists where it looked) or has fewer
        columns than the set needs.

    Examples
    --------
    >>> from plantwise.data.daisy import DAISY_SETS
    >>> DAISY_SETS["steamgen"].Ts, len(DAISY_SETS["steamgen"].inputs)
    (3.0, 4)
    """
    spec = DAISY_SETS.get(name)
    if spec is None:
        raise DataError(f"unknown DaISy set {name!r}; choose one of {sorted(DAISY_SETS)}.")
    base = default_data_root() if root is None else Path(root)
    candidates = (base / "daisy" / spec.file, base / spec.file)
    path = next((p for p in candidates if p.is_file()), None)
    if path is None:
        looked = ", ".join(str(p) for p in candidates)
        raise FileFormatError(
            f"DaISy file {spec.file} not found; looked in {looked}. Pass root= or set PLANTWISE_DATA "
            "to the folder that holds daisy/."
        )
    table = _read_table(path, spec)
    need = max(spec.inputs + spec.outputs)
    if table.ndim != 2 or table.shape[1] < need:
        raise FileFormatError(
            f"{path}: expected at least {need} columns for {name}, found "
            f"{table.shape[1] if table.ndim == 2 else 1}."
        )
    u = table[:, [c - 1 for c in spec.inputs]]
    y = table[:, [c - 1 for c in spec.outputs]]
    return IOData(y, u, Ts=spec.Ts, input_names=spec.input_names, output_names=spec.output_names, name=name)


def _read_table(path: Path, spec: _DaisySet) -> np.ndarray:
    if spec.mat_variable is not None:
        from scipy.io import loadmat

        try:
            contents = loadmat(path, variable_names=[spec.mat_variable])
        except (ValueError, OSError, NotImplementedError) as exc:
            raise FileFormatError(f"{path}: not a readable MATLAB file ({exc}).") from None
        if spec.mat_variable not in contents:
            raise FileFormatError(f"{path}: no variable {spec.mat_variable!r}.")
        return np.asarray(contents[spec.mat_variable], dtype=float)
    try:
        return np.loadtxt(path, dtype=float, ndmin=2)
    except ValueError as exc:
        raise FileFormatError(f"{path}: not a whitespace-separated numeric table ({exc}).") from None
