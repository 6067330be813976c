"""The plant-wide job: ``plantwise run PLANT.toml DATA...`` and ``make demo``.

:func:`run_workflow` reads the plant description and its settings
(:mod:`plantwise.workflows.settings`), identifies every unit from its boundary
signals in each estimation experiment and merges the estimates, assembles the
plant-wide model and samples its uncertainty, reduces each group of parallel
units in every configuration, validates against held-out data, runs fault
detection on a monitoring segment, stores every model with provenance in a
:class:`plantwise.store.ModelStore`, and writes the HTML report.

Reruns reuse a unit's stored models when its boundary data (fingerprints) and
settings are unchanged: the store's version notes carry that key, and the run
record ``run.json`` in the output folder keeps, per unit and key, the figures
that are not models (merge test, noise model, singular values). The record is
rewritten atomically after each unit, and every store write is a transaction,
so an interrupted run (Ctrl-C) leaves both consistent and the next run
continues where it stopped.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import platform
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from plantwise._files import atomic_write
from plantwise.data import IOData
from plantwise.errors import DataError, PlantwiseError, PlantwiseWarning, StoreError, StructureError, located
from plantwise.linalg.chunks import progress_bar
from plantwise.plant import Plant, read_plant
from plantwise.store import ModelStore
from plantwise.workflows.settings import WorkflowSettings, read_settings
from plantwise.workflows.steps import (
    ConfigurationReduction,
    DataQuality,
    Monitoring,
    PlantUncertainty,
    UnitResult,
    Validation,
    assemble,
    boundary_datasets,
    detect_faults,
    identify_unit,
    merge_estimates,
    noise_model,
    plant_uncertainty,
    read_experiment,
    read_historian_experiment,
    reduce_groups,
    residual_tests,
    unit_feedback,
    validate,
)

__all__ = ["RunResult", "run_workflow", "unit_key", "store_unit", "store_reduction", "check_writable", "RECORD_FILE",
           "REPORT_FILE", "SUMMARY_FILE"]

RECORD_FILE = "run.json"
REPORT_FILE = "report.html"
FIGURES_DIR = "figures"
SUMMARY_FILE = "summary.json"
_RECORD_VERSION = 2


@dataclass
class RunResult:
    """Everything one run produced (the report is built from it).

    Attributes
    ----------
    plant_file : Path
        The plant description the run read.
    plant : Plant
        The plant as described (declared units without models).
    identified : Plant
        The plant with every unit's identified (merged) model.
    settings : WorkflowSettings
        The workflow tables of the description.
    experiments : dict of str to IOData
        Estimation experiments by file stem.
    units : dict of str to UnitResult
        Identification result per unit, in settings order.
    uncertainty : PlantUncertainty or None
        Monte Carlo bands of the plant-wide model (None with ``draws <= 1``).
    reductions : list of ConfigurationReduction
        One structured reduction per group and on/off configuration.
    validation : Validation or None
        Plant-wide simulation fit on the held-out experiment.
    monitoring : Monitoring or None
        Fault detection on the monitoring segment.
    store_url : str or None
        URL of the model store (password hidden), None without a store.
    output_dir : Path
        Folder of the summary, run record and report.
    timings : dict of str to float
        Seconds per step (``read``, ``identify``, ``assemble``, ``reduce``,
        ``validate``, ``detect``, ``report``).
    report : Path or None
        The HTML report, if written.
    states_full : int
        States of the identified plant-wide model.

    Notes
    -----
    The seed's chain end to end: identification and merging (Sec. 2.2, 2.4,
    2.5), assembly with uncertainty (Sec. 2.1, 2.3), structured reduction of
    parallel units (Sec. 2.7) and fault detection (Sec. 1, T3.1.4).
    """

    plant_file: Path
    plant: Plant
    identified: Plant
    settings: WorkflowSettings
    experiments: dict[str, IOData]
    units: dict[str, UnitResult]
    uncertainty: PlantUncertainty | None
    reductions: list[ConfigurationReduction]
    validation: Validation | None
    monitoring: Monitoring | None
    store_url: str | None
    output_dir: Path
    timings: dict[str, float] = field(default_factory=dict)
    report: Path | None = None
    data_quality: dict[str, DataQuality] = field(default_factory=dict)

    @property
    def states_full(self) -> int:
        """States of the identified plant-wide model."""
        return self.identified.n_states

    def summary(self) -> dict[str, Any]:
        """Headline figures (JSON-safe); the last line ``make demo`` prints.

        Returns
        -------
        dict
            Counts of submodels, identified and reused units, full and reduced
            states (nominal configuration), configurations, the largest relative
            reduction error, median and minimum validation fit (%), alarms and
            alarmed units, the report path, the store URL and the total seconds.
        """
        fits = self.validation.fit if self.validation is not None else {}
        alarms = self.monitoring.result.alarms if self.monitoring is not None else []
        nominal = [r for r in self.reductions if len(r.units_on) == len(self.settings.reduction.groups[r.group])]
        return {
            "submodels": len(self.plant.submodels),
            "identified": len(self.units),
            "reused": sum(u.reused for u in self.units.values()),
            "states_full": self.states_full,
            "states_reduced": nominal[0].states_reduced if nominal else None,
            "configurations": len(self.reductions),
            "max_relative_reduction_error": max((r.relative_error for r in self.reductions), default=None),
            "median_fit": float(np.median(list(fits.values()))) if fits else None,
            "min_fit": float(min(fits.values())) if fits else None,
            "alarms": len(alarms),
            "alarmed_units": self.monitoring.alarmed_units() if self.monitoring is not None else [],
            "feedback_units": sorted(n for n, u in self.units.items() if u.feedback is not None and u.feedback.feedback),
            "report": None if self.report is None else str(self.report),
            "store": self.store_url,
            "seconds": round(sum(self.timings.values()), 2),
        }

    def table(self) -> str:
        """The summary table: one line per unit (method, experiments, fit, states, alarms), then the groups.

        Returns
        -------
        str
            Fixed-width text: units, then reductions per configuration, then the
            validation and detection lines.
        """
        alarms: dict[str, int] = {}
        for a in (self.monitoring.result.alarms if self.monitoring is not None else []):
            alarms[a.group] = alarms.get(a.group, 0) + 1
        lines = [f"{'submodel':<14} {'method':<9} {'exp':>3} {'states':>6} {'sim fit %':>9} {'1-step %':>8} "
                 f"{'merge p':>8} {'feedback':>8} {'alarms':>6} {'residuals':<10} stored"]
        for name, u in self.units.items():
            fit = next(iter(u.fit.values()), float("nan"))
            one = next(iter(u.fit_one_step.values()), float("nan"))
            p = "" if u.consistency is None else f"{u.consistency['p_value']:.3f}"
            stored = "" if u.store_version is None else f"v{u.store_version}" + (" (reused)" if u.reused else "")
            failed = u.residual_failures
            verdict = ("" if failed is None else "white" if not failed else
                       "not white" if "whiteness" in failed else "correlated")
            fb = "" if u.feedback is None else ("yes" if u.feedback.feedback else "no")
            lines.append(f"{name:<14} {u.settings.method:<9} {len(u.individual):>3} {u.n_states:>6} {fit:9.2f} "
                         f"{one:8.2f} {p:>8} {fb:>8} {alarms.get(name, 0):>6} {verdict:<10} {stored}")
        if self.reductions:
            lines.append("")
            lines.append(f"{'group':<8} {'units on':<44} {'states':>11} {'Hinf error':>11} {'relative':>9}")
            for r in self.reductions:
                lines.append(f"{r.group:<8} {', '.join(r.units_on):<44} {r.states_full:>4} -> {r.states_reduced:<4} "
                             f"{r.hinf_error:11.4g} {r.relative_error:9.4f}")
        for name, q in self.data_quality.items():
            lines.append("")
            lines.append(f"data {name!r}: {q.kept} of {q.samples} samples kept in {q.experiments} stretches; "
                         + ", ".join(f"{k} {c} ({n} samples)" for k, c, n in q.rows() if c))
        if self.validation is not None:
            lines.append("")
            lines.append(f"validation on {self.validation.name!r}: median fit {self.validation.median_fit:.2f} % over "
                         f"{len(self.validation.fit)} plant outputs (min {min(self.validation.fit.values()):.2f} %)")
        if self.monitoring is not None:
            first = self.monitoring.result.first_alarm
            lines.append(f"fault detection on {self.monitoring.name!r}: {len(self.monitoring.result.alarms)} alarms"
                         + ("" if first is None else f", first at t = {first.time:g} s in {first.group}"))
        return "\n".join(lines)


# ----------------------------------------------------------------------------- the run record
def unit_key(name: str, result_settings: Any, experiments: Sequence[IOData]) -> str:
    """The reuse key of a unit: its name, settings and the fingerprints of its boundary data.

    Parameters
    ----------
    name : str
        Unit name.
    result_settings : UnitSettings
        The unit's identification settings (their :meth:`key` enters).
    experiments : sequence of IOData
        The unit's boundary data, one per estimation experiment.

    Returns
    -------
    str
        20 hexadecimal digits of a SHA-256 digest.
    """
    text = json.dumps({"unit": name, "settings": result_settings.key(),
                       "data": [d.fingerprint() for d in experiments]}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def check_writable(folder: Path, what: str) -> None:
    """Raise DataError unless files can be created in ``folder`` (or in the nearest existing parent).

    Parameters
    ----------
    folder : Path
        The folder to write into; it need not exist yet.
    what : str
        What is to be written there, for the message.

    Raises
    ------
    DataError
        A temporary file cannot be created there.
    """
    probe_dir = folder
    while not probe_dir.exists() and probe_dir != probe_dir.parent:
        probe_dir = probe_dir.parent
    try:
        if not probe_dir.is_dir():
            raise NotADirectoryError(f"{probe_dir} is not a folder")
        with tempfile.NamedTemporaryFile(dir=probe_dir, prefix=".plantwise-write-test-"):
            pass
    except OSError as exc:
        raise DataError(f"cannot write {what}: {folder} is not writable ({exc.strerror or exc}).") from None


def _write_json(path: Path, doc: Any) -> None:
    """Write JSON atomically (temporary file in the same folder, then rename)."""
    atomic_write(path, json.dumps(doc, indent=1))


class _Record:
    """The run record: per unit and reuse key, the figures the store does not keep.

    The models themselves are found in the store by the key in their version notes
    (:func:`store_unit`); the record spares recomputing the merge test and the noise model
    and keeps the subspace singular values. A missing or unreadable record costs only that.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.units: dict[str, Any] = {}
        if path.exists():
            try:
                doc = json.loads(path.read_text(encoding="utf-8"))
                if doc.get("version") == _RECORD_VERSION:
                    self.units = dict(doc.get("units", {}))
            except (OSError, ValueError, AttributeError):
                self.units = {}

    def figures(self, name: str, key: str) -> dict[str, Any] | None:
        entry = self.units.get(name)
        return entry if entry is not None and entry.get("key") == key else None

    def keep(self, name: str, key: str, result: UnitResult) -> None:
        self.units[name] = {
            "key": key,
            "consistency": result.consistency,
            "noise": None if result.noise is None else [result.noise[0].tolist(), result.noise[1].tolist()],
            "singular_values": None if result.singular_values is None else result.singular_values.tolist(),
        }

    def save(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        _write_json(self.path, {"version": _RECORD_VERSION, "units": self.units})


def stored_versions(store: ModelStore, name: str, key: str, experiments: Sequence[str]
                    ) -> tuple[int, dict[str, int]] | None:
    """Latest versions of ``name`` and of every ``name@experiment`` stored under ``key`` (:func:`unit_key`), or None.

    What ``run`` and ``identify`` reuse instead of identifying the unit again.
    """
    prefix = f"plantwise run {key}: "
    names = set(store.names())
    wanted = {exp: f"{prefix}experiment {exp}" for exp in experiments}
    found = {exp: [v.version for v in store.versions(f"{name}@{exp}") if v.note == note]
             for exp, note in wanted.items() if f"{name}@{exp}" in names}
    mine = [v.version for v in store.versions(name) if v.note.startswith(prefix)] if name in names else []
    if not mine or len(found) < len(wanted) or not all(found.values()):
        return None
    return mine[-1], {exp: v[-1] for exp, v in found.items()}


def _reuse(store: ModelStore | None, record: _Record, name: str, key: str, settings: Any,
           local: Sequence[IOData]) -> UnitResult | None:
    """The unit as stored under ``key`` (by a run or by ``plantwise identify``), or None.

    Figures missing from the record are recomputed: the merge test of ARX units
    (:func:`plantwise.combine.merge` is deterministic) and the noise model; subspace
    singular values are then lost.
    """
    if store is None:
        return None
    try:
        versions = stored_versions(store, name, key, [d.name for d in local])
        if versions is None:
            return None
        model = store.get(name, versions[0])
        individual = {exp: store.get(f"{name}@{exp}", v) for exp, v in versions[1].items()}
    except StoreError as exc:
        warnings.warn(f"unit {name!r}: its stored models could not be read back ({exc}); identifying it again "
                      "and storing new versions.", PlantwiseWarning, stacklevel=2)
        return None
    cached = record.figures(name, key)
    if cached is not None:
        noise = None if cached["noise"] is None else (np.array(cached["noise"][0]), np.array(cached["noise"][1]))
        sv = None if cached["singular_values"] is None else np.array(cached["singular_values"])
        consistency = cached["consistency"]
    else:
        noise, sv = noise_model(model, local), None
        consistency = merge_estimates(list(individual.values()))[1] \
            if settings.method == "arx" and len(individual) > 1 else None
    tests = {} if noise is None else residual_tests(model, noise, local, [d.name for d in local])
    feedback = unit_feedback(local)
    settings = settings.resolved(feedback is not None and feedback.feedback)
    result = UnitResult(name, settings, model, individual, sv, consistency, noise=noise, reused=True,
                        store_version=versions[0], residual_tests=tests, feedback=feedback)
    if cached is None:
        record.keep(name, key, result)
    return result


def store_unit(store: ModelStore, result: UnitResult, key: str) -> None:
    """Store a unit's per-experiment models as ``unit@experiment`` and its plant model as ``unit``.

    The notes carry the reuse key (:func:`unit_key`), by which a later run finds them.

    Parameters
    ----------
    store : ModelStore
        The model store.
    result : UnitResult
        The unit's identification; its ``store_version`` is set to the version
        of the plant model.
    key : str
        The reuse key.

    Raises
    ------
    StoreError
        The store refuses a write.
    """
    for exp, model in result.individual.items():
        store.put(f"{result.name}@{exp}", model, note=f"plantwise run {key}: experiment {exp}")
    how = "merged" if len(result.individual) > 1 else "identified"
    result.store_version = store.put(result.name, result.model,
                                     note=f"plantwise run {key}: {how} from {', '.join(result.individual)}")


def store_reduction(store: ModelStore, reduction: ConfigurationReduction) -> int:
    """Store a configuration's reduction as ``group[unit+unit] order r``; returns its version.

    The reduced plant-wide model when the reduction carries it; at plant scale (its models
    not assembled, :data:`plantwise.workflows.steps.PORT_NORM_STATES`) the reduced group,
    which with the plant gives the plant-wide model
    (:func:`plantwise.workflows.steps.configuration_models`).

    Parameters
    ----------
    store : ModelStore
        The model store.
    reduction : ConfigurationReduction
        One configuration's structured reduction (seed Sec. 2.7).

    Returns
    -------
    int
        The stored version.

    Raises
    ------
    StoreError
        The store refuses the write.
    """
    name = f"{reduction.group}[{'+'.join(reduction.units_on)}] order {reduction.order}"
    model, what = ((reduction.reduced, "plant-wide model") if reduction.reduced is not None
                   else (reduction.group_model, "reduced group"))
    return store.put(name, model, note=f"structured reduction of {reduction.group} ({what}), units on "
                                       f"{', '.join(reduction.units_on)}; H-inf error {reduction.hinf_error:.4g}")


# ----------------------------------------------------------------------------- the job
def run_workflow(
    plant_file: str | Path,
    data_files: Sequence[str | Path],
    *,
    validation: str | Path | None = None,
    monitoring: str | Path | None = None,
    store: str | Path | None = "models.db",
    output_dir: str | Path = "plantwise-output",
    client: Any = None,
    progress: bool = False,
    report: bool = True,
    echo: Callable[[str], None] | None = None,
) -> RunResult:
    """Run the plant-wide workflow and write the run record, the summary and the report.

    Parameters
    ----------
    plant_file : path
        Plant description (TOML/YAML) with the workflow tables.
    data_files : sequence of path
        Estimation experiments (CSV/Parquet), one per file.
    validation : path, optional
        Held-out experiment: plant-wide simulation fit per output.
    monitoring : path, optional
        Later segment on which fault detection runs (calibrated on the experiment the
        settings name in ``detection.calibration``, else the last estimation experiment).
    store : path or URL, optional
        Model store (SQLite file or SQLAlchemy URL); None stores nothing and reuses nothing.
    output_dir : path
        Folder for ``run.json``, ``summary.json``, ``report.html`` and its figures as PNG
        files in ``figures/``.
    client : dask.distributed.Client, optional
        Identify the units and reduce the configurations as Dask tasks (same models as the
        serial run).
    progress : bool
        Show progress bars.
    report : bool
        Write ``report.html`` and its figures (needs the ``plot`` extra).
    echo : callable, optional
        Receives one line per step.

    Returns
    -------
    RunResult
        Every model and figure of the run; ``summary.json`` in ``output_dir``
        holds :meth:`RunResult.summary`. With a store, ``run.json`` keeps the
        per-unit figures that let a rerun reuse the stored models.

    Raises
    ------
    FileFormatError, DataError, StructureError, StoreError
        Bad description, data or store; raised before anything is written.

    Notes
    -----
    Units are identified from their boundary signals (seed Sec. 2.4, 2.5 and
    ARX), merged over experiments (Sec. 2.2), assembled (Sec. 2.1) with Monte
    Carlo uncertainty (Sec. 2.3), every group of parallel units is reduced in
    each configuration by structured balanced reduction (Sec. 2.7, Sandberg &
    Murray 2009), and faults are detected and isolated (Sec. 1, T3.1.4;
    Basseville & Nikiforov 1993, Gertler 1998).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from plantwise.workflows import write_demo
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     paths = write_demo(tmp, houses=1, n_samples=600)
    ...     result = run_workflow(paths["plant"], [paths["step_test"], paths["routine"]],
    ...                           validation=paths["validation"], monitoring=paths["monitoring"],
    ...                           store=None, output_dir=Path(tmp) / "out", report=False)
    ...     summary = result.summary()
    >>> summary["identified"], summary["states_full"], summary["configurations"]
    (6, 9, 7)
    >>> summary["alarmed_units"]
    ['h1_boiler3']
    """
    say = echo or (lambda line: None)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    plant_file = Path(plant_file)
    plant = read_plant(plant_file)
    settings = read_settings(plant_file, plant)
    if not data_files:
        raise DataError("give at least one estimation data file.")
    experiments, quality = {}, {}
    for path in data_files:
        if settings.data is not None:
            data, quality[Path(path).stem] = read_historian_experiment(path, plant, settings.data)
        else:
            data = read_experiment(path, plant)
        if data.name in experiments:
            raise DataError(f"two data files are named {data.name!r}; experiments are named by file stem.")
        experiments[data.name] = data
    held_out = read_experiment(validation, plant) if validation is not None else None
    later = read_experiment(monitoring, plant) if monitoring is not None else None
    calibration_name = settings.detection.calibration
    if later is not None and calibration_name is not None and calibration_name not in experiments:
        raise DataError(f"detection.calibration = {calibration_name!r} is not one of the experiments "
                        f"{list(experiments)}.")
    out = Path(output_dir)
    check_writable(out, "the output folder")
    store_file = Path(store).resolve() if store is not None and "://" not in str(store) else None
    if store_file is not None:
        check_writable(store_file.parent, f"the model store {store}")
    # Read-only until the units are identified: a run that stops on an error writes nothing.
    model_store = None if store is None or (store_file is not None and not store_file.exists()) \
        else ModelStore(store, read_only=store_file is not None)
    timings["read"] = time.perf_counter() - t0
    say(f"read {plant_file.name}: {len(plant.submodels)} submodels; {len(experiments)} experiments "
        f"({', '.join(f'{n}: {d.n_samples} samples' for n, d in experiments.items())})")
    for name, q in quality.items():
        say(f"{name}: {len(q.segmentation.segments)} segments, {len(q.screening.defects)} defects found "
            f"({', '.join(f'{k} {c}' for k, c, _ in q.rows() if c)}), {q.kept} of {q.samples} samples kept "
            f"in {q.experiments} stretches")

    # identification
    t = time.perf_counter()
    record = _Record(out / RECORD_FILE)
    units: dict[str, UnitResult] = {}
    todo = {}
    try:
        boundary = [boundary_datasets(plant, d, list(settings.identification)) for d in experiments.values()]
    except StructureError as exc:  # the description's fault: say which file
        raise located(exc, str(plant_file)) from exc
    for name, unit_settings in settings.identification.items():
        local = [per_unit[name] for per_unit in boundary]
        key = unit_key(name, unit_settings, local)
        reused = _reuse(model_store, record, name, key, unit_settings, local)
        if reused is not None:
            units[name] = reused
        else:
            todo[name] = (unit_settings, local, key)
    identified_now: list[str] = []

    def keep_identified() -> ModelStore | None:
        """Store what was identified and write the record; the first write of the run."""
        out.mkdir(parents=True, exist_ok=True)
        writer = model_store
        if store_file is not None:  # reopened for writing
            if writer is not None:
                writer.close()
            store_file.parent.mkdir(parents=True, exist_ok=True)
            writer = ModelStore(store)
        if writer is not None:
            for done in identified_now:
                store_unit(writer, units[done], todo[done][2])
                record.keep(done, todo[done][2], units[done])
            record.save()
        return writer

    try:
        with progress_bar(len(todo), progress, unit="units") as bar:
            for name, result in _identify(todo, client, bar):
                units[name] = result
                identified_now.append(name)
    except PlantwiseError:
        raise  # bad data or settings: nothing of this run is written
    except BaseException:
        keep_identified()  # interrupted: keep the units done, for the rerun to reuse
        raise
    model_store = keep_identified()
    units = {name: units[name] for name in settings.identification}
    timings["identify"] = time.perf_counter() - t
    say(f"identified {len(todo)} units, reused {len(units) - len(todo)} from the store "
        f"({timings['identify']:.1f} s)")

    t = time.perf_counter()
    identified = assemble(plant, units)
    if model_store is not None:
        model_store.put(identified.name or plant_file.stem, identified, note="plantwise run: assembled plant")
    uncertainty = (plant_uncertainty(identified, settings.draws, method=settings.uncertainty_method)
                   if settings.draws > 1 else None)
    timings["assemble"] = time.perf_counter() - t
    say(f"assembled the plant-wide model: {identified.n_states} states" + _uncertainty_text(uncertainty))

    t = time.perf_counter()
    reductions = (reduce_groups(identified, settings.reduction, client, progress)
                  if settings.reduction.groups else [])
    if model_store is not None:
        for r in reductions:
            store_reduction(model_store, r)
    timings["reduce"] = time.perf_counter() - t
    say(f"reduced {len(settings.reduction.groups)} groups in {len(reductions)} configurations "
        f"({timings['reduce']:.1f} s)")

    t = time.perf_counter()
    checked = validate(identified, held_out, units) if held_out is not None else None
    timings["validate"] = time.perf_counter() - t
    if checked is not None:
        say(f"validated on {checked.name!r}: median fit {checked.median_fit:.2f} %")

    t = time.perf_counter()
    watched = None
    if later is not None:
        calibration = (experiments[calibration_name] if calibration_name is not None
                       else list(experiments.values())[-1])
        watched = detect_faults(identified, calibration, later, settings.detection,
                                {n: u.noise for n, u in units.items() if u.noise is not None})
        say(f"fault detection on {later.name!r}: {len(watched.result.alarms)} alarms")
    timings["detect"] = time.perf_counter() - t

    result = RunResult(plant_file, plant, identified, settings, experiments, units, uncertainty, reductions,
                       checked, watched, None if model_store is None else model_store.url, out, timings,
                       data_quality=quality)
    if report:
        from plantwise.workflows.report import write_report

        t = time.perf_counter()
        result.report = write_report(result, out / REPORT_FILE, figures_dir=out / FIGURES_DIR)
        timings["report"] = time.perf_counter() - t
        say(f"report written to {result.report}")
    _write_json(out / SUMMARY_FILE, {**result.summary(), "python": platform.python_version()})
    return result


def _uncertainty_text(uncertainty: PlantUncertainty | None) -> str:
    if uncertainty is None:
        return ""
    units = len(uncertainty.uncertain_units)
    if uncertainty.method == "delta":
        return f", first-order propagation of {units} uncertain units through the sparse interconnection"
    return f", {uncertainty.draws} Monte Carlo draws of {units} uncertain units"


# Units per Dask task (fewer, larger tasks: the scheduler's overhead per task is about a
# millisecond, a unit's identification a few tens), and batches in flight per worker (the data
# of the others wait on the client, so a worker holds a bounded amount).
UNITS_PER_TASK = 16
TASKS_IN_FLIGHT_PER_WORKER = 2


def _identify_batch(jobs: Sequence[tuple[str, Any, list[IOData]]]) -> list[tuple[str, UnitResult]]:
    return [(name, identify_unit(name, unit_settings, local)) for name, unit_settings, local in jobs]


def _identify(todo: Mapping[str, tuple[Any, list[IOData], str]], client: Any, bar: Any
              ) -> Iterator[tuple[str, UnitResult]]:
    """Identify the units serially or as Dask tasks of :data:`UNITS_PER_TASK` units, yielding each unit
    as its task is done (to be stored at once); at most :data:`TASKS_IN_FLIGHT_PER_WORKER` tasks per
    worker hold data at a time."""
    if client is None:
        for name, (unit_settings, local, _) in todo.items():
            yield name, identify_unit(name, unit_settings, local)
            bar.update(1)
        return
    from dask.distributed import as_completed

    jobs = [(name, s, local) for name, (s, local, _) in todo.items()]
    batches = iter([jobs[k:k + UNITS_PER_TASK] for k in range(0, len(jobs), UNITS_PER_TASK)])
    limit = TASKS_IN_FLIGHT_PER_WORKER * max(1, len(client.scheduler_info().get("workers", {})))
    running, submitted = as_completed(), []

    def submit(batch: Sequence[tuple[str, Any, list[IOData]]]) -> None:
        submitted.append(client.submit(_identify_batch, batch, pure=False))
        running.add(submitted[-1])

    for batch in itertools.islice(batches, limit):
        submit(batch)
    try:
        for future in running:
            for name, result in future.result():
                yield name, result
                bar.update(1)
            following = next(batches, None)
            if following is not None:
                submit(following)
    finally:
        client.cancel(submitted)
