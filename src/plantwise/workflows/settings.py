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
    future = 10
    priors = [{kind = "GainRatio", output = "F", numerator = "p_out", denominator = "p_in", ratio = -1.0}]

    [identification.main]
    method = "subspace"              # weighting = "moesp" (default), "n4sid", "cva" or "subid"
    order = 1
    horizon = 10
    stable = true

    [identification.h1_drum]         # any estimator of plantwise.identify.ESTIMATORS:
    method = "greyest"               # the structure, then the estimator's own keyword options
    structure = "mypackage.drums:drum_model"   # "module:factory", called with no arguments
    mix = 0.5
    prediction_horizon = 10

    [identification.tanks]
    method = "cascade_method1"
    structure = [1, 2]               # orders (n1, n3)

    [reduction]
    outputs = ["h*_header_p"]        # plant outputs the reduced models must reproduce (default: all)
    order = 2                        # states kept per group
    method = "truncate"              # or "spa"
    configurations = "all"           # every on/off configuration of each group, or "nominal"
    all_up_to = 8                    # larger groups: all on and the configurations named below
    [reduction.groups]
    h1 = "h1_boiler*"                # group name -> pattern or list of unit names
    [reduction.named_configurations]
    h1 = [["h1_boiler1", "h1_boiler2"], ["h1_boiler3"]]   # the units on in each

    [detection]
    false_alarm_rate = 1e-3
    sensor_std = 0.01                # default sensor noise (fraction of each signal's std)
    calibration = "routine"          # experiment (data file stem) used to calibrate the detector

    [uncertainty]
    draws = 200                      # Monte Carlo draws of the identified units for the plant-wide bands
    method = "auto"                  # "monte_carlo", "delta" (first order, sparse) or "auto" (by size)

    [data]                           # estimation files are historian exports (plantwise.data.read_historian):
    fill_gaps = 0                    # gaps split them into experiments (fill runs up to this many samples)
    min_samples = 200                # shortest segment kept
    exclude = ["frozen", "saturation", "outlier", "quiet"]   # defects cut out (plantwise.data.screen)
    margin = 20                      # samples dropped on each side of a defect
    quiet_window = 500               # and the other options of screen; limits = {"FF_h1b1" = [-2, 2]}

A unit table may also say ``method = "auto"`` with ``order`` (and ``horizon``, ``feedthrough``):
the feedback test of the unit's data (:func:`plantwise.identify.feedback_test`) chooses SSARX
when its inputs depend on past outputs, MOESP when they do not. ``auto`` and ``subspace`` tables
take ``delay = "estimate"`` (each input's dead time found by
:func:`plantwise.identify.delay_search`, up to ``max_delay``, 10 by default) or ``delay = [d1, ...]``
(samples per input): the dynamics are identified from the inputs shifted by their delays, and the
unit's StateSpace carries them as ``input_delay``.

The methods are those registered in :data:`plantwise.identify.ESTIMATORS`. Three keep the
tables of the demo's plant descriptions, shorthands for a structure and options of the registered
estimator (``arx``: ``na``, ``nb``, ``nk``; ``p4sid``: ``order``, ``future``, ``past``, ``priors``;
``subspace``, the workflow's name for ``moesp``, ``n4sid``, ``cva`` and ``subid`` chosen by ``weighting``:
``order``, ``horizon``, ``weighting``, ``stable``); every unit, whatever its method, is identified
by the same call ``ESTIMATORS[estimator](data, structure, **options)``. Every other
method takes ``structure`` (the estimator's second argument: a number, a list, or a
``"module:factory"`` string whose factory is called with no arguments, e.g. to build a
:class:`~plantwise.identify.GreyBoxModel`) and exactly the keyword options of its registered
schema (:attr:`plantwise.identify.registry.EstimatorSpec.options`), checked here by name, by
presence and by the types of their annotations (or defaults).

Units without an identification entry keep the model the description gives
them (``matrices = true``); a declared unit without one is an error.
"""

from __future__ import annotations

import fnmatch
import hashlib
import importlib
import itertools
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from plantwise.data import DEFECT_KINDS
from plantwise.errors import FileFormatError
from plantwise.identify import ESTIMATORS
from plantwise.identify import priors as prior_module
from plantwise.plant import Plant
from plantwise.plant.description import read_document

__all__ = ["UnitSettings", "ReductionSettings", "DetectionSettings", "DataSettings", "WorkflowSettings",
           "read_settings", "methods"]

# The tables of the demo's plant descriptions: their keys, as before the registry.
_UNIT_KEYS = {
    "arx": {"method", "na", "nb", "nk"},
    "subspace": {"method", "order", "horizon", "weighting", "stable", "delay", "max_delay"},
    "p4sid": {"method", "order", "future", "past", "priors"},
    "auto": {"method", "order", "horizon", "feedthrough", "delay", "max_delay"},
}
AUTO_OPEN_LOOP, AUTO_CLOSED_LOOP = "moesp", "ssarx"
"""The estimators ``method = "auto"`` chooses between, by the feedback test of the unit's data."""
_PRIORS = {name: getattr(prior_module, name) for name in
           ("StaticGain", "ZeroGain", "GainRatio", "NoFeedthrough", "Smooth", "SettlingTime", "TimeConstant", "Stable")}


UNCERTAINTY_METHODS = ("auto", "monte_carlo", "delta")
"""The values of ``[uncertainty] method``."""


def methods() -> list[str]:
    """The identification methods a unit table may name: the registered estimators and ``subspace``.

    Returns
    -------
    list of str
        Sorted names (:data:`plantwise.identify.ESTIMATORS` plus the workflow's ``subspace``).
    """
    return sorted({*ESTIMATORS, *_UNIT_KEYS})


def _load(reference: str) -> Any:
    """Call the factory ``"package.module:name"`` (no arguments) and return what it returns."""
    module_name, _, attribute = reference.partition(":")
    module = importlib.import_module(module_name)
    return getattr(module, attribute)()


@dataclass(frozen=True)
class UnitSettings:
    """How one unit is identified: the method and its options (JSON-safe).

    Attributes
    ----------
    method : str
        A name of :func:`methods`.
    options : dict
        The unit table without ``method``, as written (for a registered estimator outside the
        demo's three: ``structure`` and its keyword options).
    """

    method: str
    options: dict[str, Any]

    @property
    def estimator(self) -> str:
        """The registered estimator that identifies the unit (``subspace``: its ``weighting``)."""
        return self.options.get("weighting", "moesp") if self.method == "subspace" else self.method

    def resolved(self, feedback: bool) -> UnitSettings:
        """For ``method = "auto"``: SSARX when the unit's data show feedback, else MOESP (the same
        ``order``, ``horizon`` and ``feedthrough``); any other method as it is."""
        if self.method != "auto":
            return self
        o = self.options
        if feedback:
            return UnitSettings(AUTO_CLOSED_LOOP, {"structure": o["order"],
                                                   **{k: o[k] for k in ("horizon", "feedthrough") if k in o}})
        return UnitSettings(AUTO_OPEN_LOOP, {"structure": o["order"], **{k: o[k] for k in ("horizon",) if k in o}})

    def structure(self) -> Any:
        """The estimator's structure argument: ``"module:factory"`` called, a list as a tuple.

        For the demo's shorthand tables: ``(na, nb, nk)`` for ``arx``, ``order`` for ``subspace``
        and ``p4sid``.

        Returns
        -------
        object
            What the registered estimator takes as its second argument.
        """
        o = self.options
        if self.method == "arx":
            return o["na"], o["nb"], o.get("nk", 1)
        if self.method in _UNIT_KEYS:
            return o["order"]
        value = o["structure"]
        if isinstance(value, str) and ":" in value:
            return _load(value)
        return tuple(value) if isinstance(value, list) else value

    def estimator_options(self) -> dict[str, Any]:
        """The keyword options for the registered estimator (the table without its structure).

        Returns
        -------
        dict
            For ``p4sid`` the priors as :mod:`plantwise.identify.priors` objects (``prior``).
        """
        o = self.options
        if self.method == "arx":
            return {}
        if self.method == "subspace":
            return {k: o[k] for k in ("horizon", "stable") if k in o}
        if self.method == "p4sid":
            return {**{k: o[k] for k in ("future", "past") if k in o}, "prior": self.priors()}
        return {k: v for k, v in o.items() if k != "structure"}

    def key(self) -> str:
        """Digest of the settings, part of the key under which results are reused.

        Returns
        -------
        str
            16 hexadecimal digits.
        """
        text = json.dumps({"method": self.method, "options": self.options}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def priors(self) -> list[Any]:
        """The P4SID priors as :mod:`plantwise.identify.priors` objects.

        Returns
        -------
        list of Prior
        """
        return [_PRIORS[p["kind"]](**{k: v for k, v in p.items() if k != "kind"})
                for p in self.options.get("priors", [])]


@dataclass(frozen=True)
class ReductionSettings:
    """Groups of parallel units reduced with respect to the plant (seed Sec. 2.7).

    Attributes
    ----------
    groups : dict of str to tuple of str
        Group name to its units.
    outputs : tuple of str or None
        Plant outputs the reduced models must reproduce (None: all).
    order : int
        States kept per group.
    method : {"truncate", "spa"}
        Balanced truncation or singular perturbation.
    configurations : {"all", "nominal"}
        Every on/off configuration of each group (2^k - 1 for k units), or all units on only.
    all_up_to : int
        Groups of more units than this reduce, with ``"all"``, only all units on and their
        ``named`` configurations (the number of subsets doubles with every unit).
    named : dict of str to tuple of tuple of str
        Group name to configurations (the units on in each), reduced in addition to all on
        when the group has more than ``all_up_to`` units.
    """

    groups: dict[str, tuple[str, ...]] = field(default_factory=dict)
    outputs: tuple[str, ...] | None = None
    order: int = 2
    method: str = "truncate"
    configurations: str = "all"
    all_up_to: int = 8
    named: dict[str, tuple[tuple[str, ...], ...]] = field(default_factory=dict)

    def configurations_of(self, group: str) -> list[tuple[str, ...]]:
        """The configurations (units on) reduced for ``group``, all units on first.

        Parameters
        ----------
        group : str
            A name of :attr:`groups`.

        Returns
        -------
        list of tuple of str
            Every non-empty subset, largest first, for ``configurations = "all"`` and at most
            :attr:`all_up_to` units; else all on followed by the group's named configurations.
        """
        units = self.groups[group]
        if self.configurations == "nominal":
            return [units]
        if len(units) <= self.all_up_to:
            return [on for size in range(len(units), 0, -1) for on in itertools.combinations(units, size)]
        out = [units]
        for on in self.named.get(group, ()):
            on = tuple(u for u in units if u in on)
            if on not in out:
                out.append(on)
        return out


@dataclass(frozen=True)
class DetectionSettings:
    """Fault detection on a monitoring segment (seed Sec. 1, subtask T3.1.4).

    Attributes
    ----------
    false_alarm_rate : float
        Design false-alarm rate per sample of the tests.
    sensor_std : float
        Default sensor noise, a fraction of each signal's standard deviation.
    calibration : str or None
        Experiment (data file stem) used to calibrate the detector.
    """

    false_alarm_rate: float = 1e-3
    sensor_std: float = 0.01
    calibration: str | None = None


@dataclass(frozen=True)
class DataSettings:
    """How estimation data files are read: as historian exports, segmented and screened.

    Attributes
    ----------
    fill_gaps : int
        Longest run of missing samples interpolated (:func:`plantwise.data.segment_record`); longer
        gaps split the record into experiments.
    min_samples : int
        Shortest segment (and clean stretch after exclusion) kept.
    exclude : tuple of str
        Defect kinds cut out of the data (:data:`plantwise.data.DEFECT_KINDS`); empty: screen and
        report only.
    margin : int
        Samples also dropped on each side of an excluded defect.
    screening : dict
        Options of :func:`plantwise.data.screen` (``frozen_samples``, ``outlier_threshold``,
        ``quiet_window``, ``quiet_fraction``, ``quiet_lags``, ``limits``).
    """

    fill_gaps: int = 0
    min_samples: int = 200
    exclude: tuple[str, ...] = ("frozen", "saturation", "outlier", "quiet")
    margin: int = 20
    screening: dict[str, Any] = field(default_factory=dict)


_SCREEN_KEYS = {"frozen_samples": int, "outlier_threshold": float, "quiet_window": int,
                "quiet_fraction": float, "quiet_lags": int}


def _data_settings(doc: Mapping[str, Any], plant: Plant, path: Path) -> DataSettings | None:
    if "data" not in doc:
        return None
    table = _table(doc, "data", path)
    extra = sorted(set(table) - {"fill_gaps", "min_samples", "exclude", "margin", "limits", *_SCREEN_KEYS})
    if extra:
        raise _fail(path, f"unknown keys {extra} in [data].")
    for key, low in (("fill_gaps", 0), ("min_samples", 2), ("margin", 0)):
        if key in table and not _is_int(table[key], low):
            raise _fail(path, f"data.{key} must be an integer >= {low}; got {table[key]!r}.")
    exclude = table.get("exclude", list(DataSettings.exclude))
    if not isinstance(exclude, list) or any(k not in DEFECT_KINDS for k in exclude):
        raise _fail(path, f"data.exclude must be a list of {list(DEFECT_KINDS)}; got {exclude!r}.")
    screening: dict[str, Any] = {}
    for key, kind in _SCREEN_KEYS.items():
        if key in table:
            value = table[key]
            ok = _is_int(value, 0) if kind is int else (isinstance(value, (int, float)) and not isinstance(value, bool)
                                                        and value > 0)
            if not ok:
                raise _fail(path, f"data.{key} must be a positive {'integer' if kind is int else 'number'}; "
                                  f"got {value!r}.")
            screening[key] = value
    limits = table.get("limits", {})
    signals = set(plant.inputs) | {f"{n}.{o}" for n, u in plant.submodels.items() for o in u.outputs}
    if not isinstance(limits, Mapping) or any(
            k not in signals or not isinstance(v, list) or len(v) != 2 for k, v in limits.items()):
        raise _fail(path, "data.limits must map measured signals (external inputs, unit.output) to "
                          f"[low, high]; got {limits!r}.")
    if limits:
        screening["limits"] = {k: (float(v[0]), float(v[1])) for k, v in limits.items()}
    return DataSettings(table.get("fill_gaps", 0), table.get("min_samples", 200), tuple(exclude),
                        table.get("margin", 20), screening)


@dataclass(frozen=True)
class WorkflowSettings:
    """Everything the workflow needs beyond the topology.

    Attributes
    ----------
    identification : dict of str to UnitSettings
        Unit name to how it is identified (exact names and patterns resolved).
    reduction : ReductionSettings
    detection : DetectionSettings
    draws : int
        Monte Carlo draws of the identified units for the plant-wide uncertainty bands.
    uncertainty_method : {"auto", "monte_carlo", "delta"}
        How the plant-wide uncertainty is computed (:func:`plantwise.workflows.steps.plant_uncertainty`).
    data : DataSettings or None
        The ``[data]`` table: estimation files read as historian exports; None reads them as
        complete experiments.
    """

    identification: dict[str, UnitSettings]
    reduction: ReductionSettings
    detection: DetectionSettings
    draws: int = 200
    uncertainty_method: str = "auto"
    data: DataSettings | None = None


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
    if method not in methods():
        raise _fail(path, f"[{where}] method must be one of {methods()}; got {method!r}.")
    if method not in _UNIT_KEYS:
        return _registered_settings(method, spec, where, path)
    extra = sorted(set(spec) - _UNIT_KEYS[method])
    if extra:
        raise _fail(path, f"unknown keys {extra} in [{where}]; {method} takes {sorted(_UNIT_KEYS[method])}.")
    required = {"arx": ("na", "nb"), "subspace": ("order",), "p4sid": ("order",), "auto": ("order",)}[method]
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


_SCALARS = {"bool": (bool,), "int": (int,), "float": (int, float), "str": (str,)}


def _kinds(option: Any) -> tuple[type, ...]:
    """The TOML types an option takes, from its annotation (``int | None``) or its default; () if any."""
    names = [n.strip() for n in option.annotation.split("|") if n.strip() != "None"]
    if names and all(n in _SCALARS for n in names):
        return tuple(dict.fromkeys(k for n in names for k in _SCALARS[n]))
    default = option.default
    return _SCALARS.get(type(default).__name__, ()) if default is not None and not option.required else ()


def _registered_settings(method: str, spec: Mapping[str, Any], where: str, path: Path) -> UnitSettings:
    """A unit table of a registered estimator: ``structure`` and the options of its schema."""
    schema = {k: o for k, o in ESTIMATORS[method].options.items() if k != "execution"}
    allowed = sorted({"method", "structure", *schema})
    extra = sorted(set(spec) - set(allowed))
    if extra:
        raise _fail(path, f"unknown keys {extra} in [{where}]; {method} takes {allowed}.")
    missing = ["structure"] * ("structure" not in spec) + [k for k, o in schema.items() if o.required and k not in spec]
    if missing:
        raise _fail(path, f"[{where}] lacks {missing} for method {method!r} (structure: "
                          f"{ESTIMATORS[method].structure}).")
    for key, value in spec.items():
        if key not in schema:
            continue
        kinds = _kinds(schema[key])
        if kinds and not any(isinstance(value, k) and not (isinstance(value, bool) and k is not bool) for k in kinds):
            raise _fail(path, f"[{where}] {key} must be {' or '.join(k.__name__ for k in kinds)} (its default is "
                              f"{schema[key].default!r}); got {value!r}.")
    settings = UnitSettings(method, {k: v for k, v in spec.items() if k != "method"})
    try:
        settings.structure()
    except Exception as exc:  # the factory is the user's code: whatever it raises, name the table
        raise _fail(path, f"[{where}] structure = {spec['structure']!r} cannot be loaded: give "
                          f"\"package.module:factory\" of an importable function without arguments ({exc}).") from None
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
    for key in ("order", "horizon", "future", "past"):
        if key in options and not _is_int(options[key], 1):
            raise _fail(path, f"[{where}] {key} must be a positive integer; got {options[key]!r}.")
    if "weighting" in options and options["weighting"] not in ("moesp", "n4sid", "cva", "subid"):
        raise _fail(path, f"[{where}] weighting must be 'moesp', 'n4sid', 'cva' or 'subid'; "
                          f"got {options['weighting']!r}.")
    for key in ("stable", "feedthrough"):
        if key in options and not isinstance(options[key], bool):
            raise _fail(path, f"[{where}] {key} must be true or false; got {options[key]!r}.")
    if "delay" in options:
        value = options["delay"]
        if value != "estimate" and not (isinstance(value, list) and value and all(_is_int(v, 0) for v in value)):
            raise _fail(path, f'[{where}] delay must be "estimate" or a list of delays in samples (integers >= 0, '
                              f"one per input); got {value!r}.")
    if "max_delay" in options and not _is_int(options["max_delay"], 1):
        raise _fail(path, f"[{where}] max_delay must be a positive integer; got {options['max_delay']!r}.")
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


def _named_configurations(spec: Any, groups: Mapping[str, tuple[str, ...]], path: Path
                          ) -> dict[str, tuple[tuple[str, ...], ...]]:
    where = "[reduction.named_configurations]"
    if not isinstance(spec, Mapping):
        raise _fail(path, f"{where} must be a table: group name -> list of configurations (lists of units on).")
    out = {}
    for name, configs in spec.items():
        if name not in groups:
            raise _fail(path, f"{where} {name}: not a group of [reduction.groups] ({list(groups)[:8]}).")
        if not isinstance(configs, list) or not all(isinstance(c, list) and c for c in configs):
            raise _fail(path, f"{where} {name}: give a list of non-empty lists of unit names or patterns; "
                              f"got {configs!r}.")
        named = []
        for c in configs:
            if not all(isinstance(p, str) for p in c):
                raise _fail(path, f"{where} {name}: {c!r} is not a list of unit names or patterns.")
            on = tuple(u for u in groups[name] if any(fnmatch.fnmatchcase(u, p) for p in c))
            if not on:
                raise _fail(path, f"{where} {name}: {c!r} matches no unit of the group {list(groups[name])[:8]}.")
            named.append(on)
        out[str(name)] = tuple(named)
    return out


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

    Parameters
    ----------
    path : str or Path
        The plant description (TOML or YAML) with the workflow tables.
    plant : Plant
        The plant read from the same file (:func:`plantwise.plant.read_plant`).

    Returns
    -------
    WorkflowSettings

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
    extra = sorted(set(red) - {"groups", "outputs", "order", "method", "configurations", "all_up_to",
                               "named_configurations"})
    if extra:
        raise _fail(path, f"unknown keys {extra} in [reduction].")
    order = red.get("order", 2)
    if isinstance(order, bool) or not isinstance(order, int) or order < 0:
        raise _fail(path, f"reduction.order must be a non-negative integer; got {order!r}.")
    if red.get("method", "truncate") not in ("truncate", "spa"):
        raise _fail(path, f"reduction.method must be 'truncate' or 'spa'; got {red.get('method')!r}.")
    if red.get("configurations", "all") not in ("all", "nominal"):
        raise _fail(path, f"reduction.configurations must be 'all' or 'nominal'; got {red.get('configurations')!r}.")
    all_up_to = red.get("all_up_to", 8)
    if isinstance(all_up_to, bool) or not isinstance(all_up_to, int) or all_up_to < 1:
        raise _fail(path, f"reduction.all_up_to must be a positive integer; got {all_up_to!r}.")
    groups = _groups(red.get("groups", {}), units, path)
    reduction = ReductionSettings(groups, _outputs(red, plant, path), order, red.get("method", "truncate"),
                                  red.get("configurations", "all"), all_up_to,
                                  _named_configurations(red.get("named_configurations", {}), groups, path))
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
    method = unc.get("method", "auto")
    if method not in UNCERTAINTY_METHODS:
        raise _fail(path, f"uncertainty.method must be one of {list(UNCERTAINTY_METHODS)}; got {method!r}.")
    extra = sorted(set(unc) - {"draws", "method"})
    if extra:
        raise _fail(path, f"unknown keys {extra} in [uncertainty].")
    return WorkflowSettings(identification, reduction, detection, draws, method, _data_settings(doc, plant, path))
