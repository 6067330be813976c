"""Workflow settings in the plant description: how to identify, reduce and monitor the plant.

The topology file (:mod:`plantwise.plant.description`) may carry four more tables::

    [identification."h*_boiler*"]    # a unit name or a glob pattern; the exact name wins,
    method = "arx"                   # then the last matching pattern in file order
    na = 2
    nb = [2, 3]
    nk = [1, 0]

    [identification."h*_pipe"]
    method = "p4sid"                 # priors as tables with kind = a prior of plantwise.identify.priors
    order = 1
    horizon = 10
    priors = [{kind = "GainRatio", output = "F", numerator = "p_out", denominator = "p_in", ratio = -1.0}]

    [identification.main]
    method = "subspace"              # weighting = "moesp" (default), "n4sid" or "cva"
    order = 1
    horizon = 10
    stable = true

    [reduction]
    outputs = ["h*_header_p"]        # plant outputs the reduced models must reproduce (default: all)
    order = 2                        # states kept per group
    method = "truncate"              # or "spa"
    configurations = "all"           # every on/off configuration of each group, or "nominal"
    [reduction.groups]
    h1 = "h1_boiler*"                # group name -> pattern or list of unit names

    [detection]
    false_alarm_rate = 1e-3
    sensor_std = 0.01                # default sensor noise (fraction of each signal's std)
    calibration = "routine"          # experiment (data file stem) used to calibrate the detector

    [uncertainty]
    draws = 200                      # Monte Carlo draws of the identified units for the plant-wide bands

Units without an identification entry keep the model the description gives
them (``matrices = true``); a declared unit without one is an error.
"""

from __future__ import annotations

import fnmatch
import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from plantwise.errors import FileFormatError
from plantwise.identify import priors as prior_module
from plantwise.plant import Plant
from plantwise.plant.description import read_document

__all__ = ["UnitSettings", "ReductionSettings", "DetectionSettings", "WorkflowSettings", "read_settings",
           "METHODS"]

METHODS = ("arx", "subspace", "p4sid")
_UNIT_KEYS = {
    "arx": {"method", "na", "nb", "nk"},
    "subspace": {"method", "order", "horizon", "weighting", "stable"},
    "p4sid": {"method", "order", "horizon", "past", "priors"},
}
_PRIORS = {name: getattr(prior_module, name) for name in
           ("StaticGain", "ZeroGain", "GainRatio", "NoFeedthrough", "Smooth", "SettlingTime", "TimeConstant", "Stable")}


@dataclass(frozen=True)
class UnitSettings:
    """How one unit is identified: the method and its options (JSON-safe)."""

    method: str
    options: dict[str, Any]

    def key(self) -> str:
        """Digest of the settings, part of the key under which results are reused."""
        text = json.dumps({"method": self.method, "options": self.options}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def priors(self) -> list[Any]:
        """The P4SID priors as :mod:`plantwise.identify.priors` objects."""
        return [_PRIORS[p["kind"]](**{k: v for k, v in p.items() if k != "kind"})
                for p in self.options.get("priors", [])]


@dataclass(frozen=True)
class ReductionSettings:
    """Groups of parallel units reduced with respect to the plant (seed Sec. 2.7)."""

    groups: dict[str, tuple[str, ...]] = field(default_factory=dict)
    outputs: tuple[str, ...] | None = None
    order: int = 2
    method: str = "truncate"
    configurations: str = "all"


@dataclass(frozen=True)
class DetectionSettings:
    """Fault detection on a monitoring segment (seed Sec. 1, subtask T3.1.4)."""

    false_alarm_rate: float = 1e-3
    sensor_std: float = 0.01
    calibration: str | None = None


@dataclass(frozen=True)
class WorkflowSettings:
    """Everything the workflow needs beyond the topology."""

    identification: dict[str, UnitSettings]
    reduction: ReductionSettings
    detection: DetectionSettings
    draws: int = 200


def _fail(path: Path, message: str) -> FileFormatError:
    return FileFormatError(f"{path}: {message}")


def _table(doc: Mapping[str, Any], key: str, path: Path) -> Mapping[str, Any]:
    value = doc.get(key, {})
    if not isinstance(value, Mapping):
        raise _fail(path, f"[{key}] must be a table; got {type(value).__name__}.")
    return value


def _unit_settings(spec: Any, where: str, path: Path) -> UnitSettings:
    if not isinstance(spec, Mapping):
        raise _fail(path, f"[{where}] must be a table; got {type(spec).__name__}.")
    method = spec.get("method")
    if method not in METHODS:
        raise _fail(path, f"[{where}] method must be one of {list(METHODS)}; got {method!r}.")
    extra = sorted(set(spec) - _UNIT_KEYS[method])
    if extra:
        raise _fail(path, f"unknown keys {extra} in [{where}]; {method} takes {sorted(_UNIT_KEYS[method])}.")
    required = {"arx": ("na", "nb"), "subspace": ("order",), "p4sid": ("order",)}[method]
    missing = [k for k in required if k not in spec]
    if missing:
        raise _fail(path, f"[{where}] lacks {missing} for method {method!r}.")
    options = {k: v for k, v in spec.items() if k != "method"}
    _check_options(method, options, where, path)
    settings = UnitSettings(method, options)
    if method == "p4sid":
        for p in options.get("priors", []):
            if not isinstance(p, Mapping) or p.get("kind") not in _PRIORS:
                raise _fail(path, f"[{where}] priors: each prior is a table with kind one of {sorted(_PRIORS)}; "
                                  f"got {p!r}.")
        try:
            settings.priors()
        except TypeError as exc:
            raise _fail(path, f"[{where}] priors: {exc}.") from None
    return settings


def _is_int(value: Any, low: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= low


def _check_options(method: str, options: Mapping[str, Any], where: str, path: Path) -> None:
    """Types and ranges of the orders (the lengths per input are checked per unit, in _resolve)."""
    if method == "arx":
        if not _is_int(options["na"], 0):
            raise _fail(path, f"[{where}] na must be a non-negative integer; got {options['na']!r}.")
        for key, low in (("nb", 0), ("nk", 0)):
            value = options.get(key, 1)
            values = value if isinstance(value, list) else [value]
            if not values or not all(_is_int(v, low) for v in values):
                raise _fail(path, f"[{where}] {key} must be a non-negative integer or a list of them, one per "
                                  f"input; got {value!r}.")
        return
    for key in ("order", "horizon", "past"):
        if key in options and not _is_int(options[key], 1):
            raise _fail(path, f"[{where}] {key} must be a positive integer; got {options[key]!r}.")
    if "weighting" in options and options["weighting"] not in ("moesp", "n4sid", "cva"):
        raise _fail(path, f"[{where}] weighting must be 'moesp', 'n4sid' or 'cva'; got {options['weighting']!r}.")
    if "stable" in options and not isinstance(options["stable"], bool):
        raise _fail(path, f"[{where}] stable must be true or false; got {options['stable']!r}.")
    if "priors" in options and not isinstance(options["priors"], list):
        raise _fail(path, f"[{where}] priors must be a list of tables; got {options['priors']!r}.")


def _check_lengths(unit: str, settings: UnitSettings, plant: Plant, path: Path) -> None:
    if settings.method != "arx":
        return
    m = len(plant[unit].inputs)
    for key in ("nb", "nk"):
        value = settings.options.get(key)
        if isinstance(value, list) and len(value) != m:
            raise _fail(path, f"[identification] {key} = {value!r} for {unit!r}: give one value per input "
                              f"({m}: {list(plant[unit].inputs)}).")


def _resolve(patterns: Mapping[str, UnitSettings], units: list[str], plant: Plant, path: Path
             ) -> dict[str, UnitSettings]:
    out = {}
    for unit in units:
        if unit in patterns:
            out[unit] = patterns[unit]
            continue
        match = next((s for p, s in reversed(patterns.items()) if fnmatch.fnmatchcase(unit, p)), None)
        if match is not None:
            out[unit] = match
        elif plant[unit].model is None:
            raise _fail(path, f"submodel {unit!r} has no model and no [identification] entry; add one, e.g. "
                              f'[identification.{unit}] method = "arx", na = 2, nb = [2], nk = [1].')
    for unit, settings in out.items():
        _check_lengths(unit, settings, plant, path)
    unused = [p for p in patterns if not any(fnmatch.fnmatchcase(u, p) for u in units)]
    if unused:
        raise _fail(path, f"[identification] entries {unused} match no submodel; the submodels are "
                          f"{units[:8]}{' ...' if len(units) > 8 else ''}.")
    return out


def _groups(spec: Any, units: list[str], path: Path) -> dict[str, tuple[str, ...]]:
    if not isinstance(spec, Mapping):
        raise _fail(path, "[reduction.groups] must be a table: group name -> pattern or list of units.")
    groups = {}
    for name, members in spec.items():
        pats = [members] if isinstance(members, str) else members
        if not isinstance(pats, list) or not all(isinstance(p, str) for p in pats):
            raise _fail(path, f"[reduction.groups] {name}: give a pattern or a list of unit names; got {members!r}.")
        found = tuple(u for u in units if any(fnmatch.fnmatchcase(u, p) for p in pats))
        if not found:
            raise _fail(path, f"[reduction.groups] {name} = {members!r} matches no submodel.")
        groups[str(name)] = found
    return groups


def _outputs(red: Mapping[str, Any], plant: Plant, path: Path) -> tuple[str, ...] | None:
    if "outputs" not in red:
        return None
    pats = red["outputs"]
    if not isinstance(pats, list) or not all(isinstance(p, str) for p in pats):
        raise _fail(path, f"reduction.outputs must be a list of plant output names or patterns; got {pats!r}.")
    found = tuple(o for o in plant.outputs if any(fnmatch.fnmatchcase(o, p) for p in pats))
    if not found:
        raise _fail(path, f"reduction.outputs {pats} match none of the plant outputs {list(plant.outputs)[:8]}.")
    return found


def read_settings(path: str | Path, plant: Plant) -> WorkflowSettings:
    """Read the workflow tables of the description at ``path`` for ``plant`` (read from the same file).

    Raises
    ------
    FileFormatError
        A table is malformed, names an unknown method, prior or key, matches no
        submodel, or a declared submodel has no identification entry.
    """
    path = Path(path)
    doc = read_document(path)
    units = list(plant.submodels)
    entries = {str(k): _unit_settings(v, f"identification.{k}", path)
               for k, v in _table(doc, "identification", path).items()}
    identification = _resolve(entries, units, plant, path)
    red = _table(doc, "reduction", path)
    extra = sorted(set(red) - {"groups", "outputs", "order", "method", "configurations"})
    if extra:
        raise _fail(path, f"unknown keys {extra} in [reduction].")
    order = red.get("order", 2)
    if isinstance(order, bool) or not isinstance(order, int) or order < 0:
        raise _fail(path, f"reduction.order must be a non-negative integer; got {order!r}.")
    if red.get("method", "truncate") not in ("truncate", "spa"):
        raise _fail(path, f"reduction.method must be 'truncate' or 'spa'; got {red.get('method')!r}.")
    if red.get("configurations", "all") not in ("all", "nominal"):
        raise _fail(path, f"reduction.configurations must be 'all' or 'nominal'; got {red.get('configurations')!r}.")
    reduction = ReductionSettings(_groups(red.get("groups", {}), units, path), _outputs(red, plant, path), order,
                                  red.get("method", "truncate"), red.get("configurations", "all"))
    det = _table(doc, "detection", path)
    extra = sorted(set(det) - {"false_alarm_rate", "sensor_std", "calibration"})
    if extra:
        raise _fail(path, f"unknown keys {extra} in [detection].")
    rate, std = det.get("false_alarm_rate", 1e-3), det.get("sensor_std", 0.01)
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not 0 < rate < 1:
        raise _fail(path, f"detection.false_alarm_rate must be in (0, 1); got {rate!r}.")
    if isinstance(std, bool) or not isinstance(std, (int, float)) or not std > 0:
        raise _fail(path, f"detection.sensor_std must be positive; got {std!r}.")
    detection = DetectionSettings(float(rate), float(std), det.get("calibration"))
    unc = _table(doc, "uncertainty", path)
    draws = unc.get("draws", 200)
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 0:
        raise _fail(path, f"uncertainty.draws must be a non-negative integer; got {draws!r}.")
    return WorkflowSettings(identification, reduction, detection, draws)
