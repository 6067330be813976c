"""The steps of the plant-wide workflow, each usable on its own (and from the command line).

1. :func:`read_experiment` — a CSV/Parquet file of measured signals, checked against the plant;
2. :func:`boundary_data` — a unit's inputs ``L_uw w + L_uy y`` and its outputs (seed Sec. 2.1);
3. :func:`identify_unit` — any registered estimator (:data:`plantwise.identify.ESTIMATORS`:
   ARX with covariance, subspace, P4SID, grey-box, cascade, ...) per experiment, merged
   (ARX) or pooled when the unit has several (seed Secs. 2.2-2.6, 2.9);
4. :func:`assemble` and :func:`plant_uncertainty` — the plant-wide model and the spread of its
   gains and frequency responses from the units' parameter covariances (seed Sec. 2.3);
5. :func:`reduce_groups` — structured reduction of each group of parallel units in every
   on/off configuration (seed Sec. 2.7);
6. :func:`validate` — plant-wide simulation against held-out data, fit per output;
7. :func:`detect_faults` — unit residuals and change tests on a monitoring segment (seed Sec. 1,
   subtask T3.1.4).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from plantwise.combine import delta_method, merge
from plantwise.data import DEFECT_KINDS, IOData
from plantwise.data.files import check_csv_header
from plantwise.detect import ChiSquareTest, CusumTest, Detector, unit_residuals
from plantwise.detect.detector import DetectionResult
from plantwise.errors import (
    DataError, FileFormatError, InsufficientDataError, ModelError, PlantwiseError, PlantwiseWarning, StabilityError,
    StructureError, located,
)
from plantwise.identify import (
    ESTIMATORS, CascadeModel, FeedbackTest, ResidualAnalysis, compare, delay_search, feedback_test, resid,
)
from plantwise.linalg.chunks import progress_bar
from plantwise.linalg.kalman import predict_one_step, prediction_error_gain
from plantwise.models import StateSpace
from plantwise.models.polynomial import PolynomialModel, nrmse_fit
from plantwise.plant import Plant
from plantwise.plant.assembly import Interconnection
from plantwise.linalg.norms import hinf_norm as peak_and_norm, hinf_norm_sweep
from plantwise.reduce import (
    ConfigurationGramians,
    PortResponses,
    group_model,
    hinf_norm,
    insert_group,
    reduced_group,
    structured_reduction,
    structured_reduction_from_blocks,
)
from plantwise.validation import check_rng
from plantwise.workflows.settings import DataSettings, DetectionSettings, ReductionSettings, UnitSettings

__all__ = ["read_experiment", "measured_signals", "boundary_data", "boundary_datasets", "UnitResult", "identify_unit", "merge_estimates", "assemble",
           "PlantUncertainty", "plant_uncertainty", "ConfigurationReduction", "reduce_configuration", "reduce_groups", "Validation",
           "validate", "Monitoring", "detect_faults", "TIME_COLUMN"]

TIME_COLUMN = "time"
_DETECTION_WARMUP = 50


# ----------------------------------------------------------------------------- data
def measured_signals(plant: Plant) -> list[str]:
    """The signals the workflow reads: external inputs, then every active unit's outputs ``unit.signal``.

    Parameters
    ----------
    plant : Plant
        The plant description.

    Returns
    -------
    list of str
        Column names of an experiment file.
    """
    outputs = [u.signal(o) for u in plant.submodels.values() if u.active for o in u.outputs]
    return [*plant.inputs, *outputs]


def read_experiment(path: str | Path, plant: Plant) -> IOData:
    """Read one experiment (CSV or Parquet) with a column per measured signal.

    Columns are the plant's external inputs and the outputs ``unit.signal`` of its
    active units; a ``time`` column, if present, sets the sample time (it must
    agree with the plant's). Other columns are ignored. The experiment is named
    after the file stem.

    Parameters
    ----------
    path : str or Path
        A ``.csv`` or ``.parquet`` file.
    plant : Plant
        The plant whose signals are read (:func:`measured_signals`).

    Returns
    -------
    IOData
        Outputs: the units' outputs ``unit.signal``; inputs: the plant's external inputs.

    Raises
    ------
    FileFormatError
        The file cannot be read or parsed.
    DataError
        Columns are missing, values are not finite, or the sample time differs.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".parquet", ".pq"):
        raise FileFormatError(f"{path}: data files must be .csv or .parquet; got {suffix or 'no suffix'!r}.")
    try:
        if suffix == ".csv":
            check_csv_header(path)
        frame = pd.read_csv(path) if suffix == ".csv" else pd.read_parquet(path)
    except FileFormatError:
        raise
    except FileNotFoundError:
        raise FileFormatError(f"{path}: no such data file.") from None
    except Exception as exc:  # pandas/pyarrow raise many types for a malformed file
        raise FileFormatError(f"{path}: cannot read it as {suffix[1:]}: {str(exc).splitlines()[0]}") from None
    if frame.empty:
        raise FileFormatError(f"{path}: the file has a header but no data rows.")
    needed = measured_signals(plant)
    missing = [c for c in needed if c not in frame.columns]
    if missing:
        raise DataError(f"{path}: missing columns {missing[:8]}{' ...' if len(missing) > 8 else ''} "
                        f"({len(missing)} of the {len(needed)} the plant needs: external inputs and unit outputs).")
    try:
        values = frame[needed].to_numpy(dtype=float)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{path}: non-numeric values in the signal columns ({exc}).") from None
    bad = [c for c, ok in zip(needed, np.all(np.isfinite(values), axis=0)) if not ok]
    if bad:
        raise DataError(f"{path}: columns {bad[:8]} contain NaN or inf; fill or cut those samples.")
    Ts = plant.Ts
    if TIME_COLUMN in frame.columns and len(frame) > 1:
        step = np.diff(frame[TIME_COLUMN].to_numpy(dtype=float))
        if Ts is not None and not np.allclose(step, Ts, rtol=1e-6, atol=1e-9):
            backwards = np.flatnonzero(step <= 0)  # out of order first: a swap also leaves a step of 2 Ts
            k = int(backwards[0] if backwards.size else np.flatnonzero(~np.isclose(step, Ts, rtol=1e-6, atol=1e-9))[0])
            times = frame[TIME_COLUMN].to_numpy(dtype=float)
            cause = "the rows are out of order" if step[k] <= 0 else "a gap or a different sample time"
            raise DataError(
                f"{path}, line {k + 3}: the time column goes from {times[k]:g} to {times[k + 1]:g} s (step "
                f"{step[k]:g} s) where the plant's Ts is {Ts:g} s: {cause}.")
    n_in = len(plant.inputs)
    return IOData(values[:, n_in:], values[:, :n_in], Ts=Ts if Ts is not None else 1.0,
                  output_names=needed[n_in:], input_names=needed[:n_in], name=path.stem)


@dataclass(frozen=True)
class DataQuality:
    """What reading one historian export found and cut out (the ``[data]`` table).

    Attributes
    ----------
    file : str
        The data file.
    samples : int
        Samples on the record's grid between its first and last row.
    segmentation : Segmentation
        The segments and the row events (:func:`plantwise.data.read_historian`).
    screening : Screening
        The defects found in the segments (:func:`plantwise.data.screen`).
    excluded : tuple of str
        The defect kinds cut out.
    kept : int
        Samples left for estimation, in ``experiments`` stretches.
    experiments : int
        Experiments left.
    """

    file: str
    samples: int
    segmentation: Any
    screening: Any
    excluded: tuple[str, ...]
    kept: int
    experiments: int

    def rows(self) -> list[tuple[str, int, int]]:
        """(what, count, samples) per gap kind and defect kind, for tables."""
        out = [(kind, self.segmentation.count(kind), sum(e.samples for e in self.segmentation.events if e.kind == kind))
               for kind in ("gap", "filled", "duplicate", "out_of_order", "off_grid", "short")]
        out += [(kind, len(found), sum(d.samples for d in found))
                for kind in DEFECT_KINDS for found in [self.screening.of_kind(kind)]]
        return out


def read_historian_experiment(path: str | Path, plant: Plant, settings: DataSettings) -> tuple[IOData, DataQuality]:
    """Read a historian export as estimation data: segmented at its gaps, screened, defects cut out.

    Parameters
    ----------
    path : str or Path
        A CSV or Parquet file with a ``time`` column (seconds or date-times) and a column per
        measured signal (:func:`measured_signals`).
    plant : Plant
        The plant; its ``Ts`` is the record's sample time.
    settings : DataSettings
        The ``[data]`` table.

    Returns
    -------
    data : IOData
        The clean stretches as experiments (named ``<file stem>#<segment>/<stretch>``) with their
        start times; the whole is named after the file stem.
    quality : DataQuality
        What was found and cut out.

    Raises
    ------
    FileFormatError, DataError, InsufficientDataError
        The file cannot be read, lacks columns, or nothing is left (naming the file).
    """
    from plantwise.data import read_historian, screen

    path = Path(path)
    needed = measured_signals(plant)
    n_in = len(plant.inputs)
    seg = read_historian(path, needed[:n_in], needed[n_in:], plant.Ts if plant.Ts is not None else 1.0,
                         fill_gaps=settings.fill_gaps, min_samples=settings.min_samples)
    try:
        found = screen(seg.data, **settings.screening)
        data = found.exclude(seg.data, margin=settings.margin, min_samples=settings.min_samples,
                             kinds=settings.exclude) if settings.exclude else seg.data
    except PlantwiseError as exc:
        raise located(exc, str(path)) from exc
    span = int(round((seg.segments[-1].tstart - seg.segments[0].tstart) / seg.data.Ts)) + seg.segments[-1].n_samples
    quality = DataQuality(str(path), span, seg, found, tuple(settings.exclude), data.n_samples, data.n_experiments)
    return data, quality


def _signals(data: IOData) -> dict[str, np.ndarray]:
    out = {n: data.u[:, k] for k, n in enumerate(data.input_names)}
    out.update({n: data.y[:, k] for k, n in enumerate(data.output_names)})
    return out


def boundary_data(plant: Plant, data: IOData, unit: str) -> IOData:
    """The signals at the boundary of ``unit``: its inputs formed by the connections, its measured outputs.

    Each input is ``L_uw w + L_uy y`` of the measured external inputs and unit outputs
    (:meth:`Plant.interconnection`), so a unit is identified from what it sees,
    whatever drives it (seed Sec. 2.1). For many units use :func:`boundary_datasets`,
    which forms the interconnection once.

    Parameters
    ----------
    plant : Plant
        The plant.
    data : IOData
        An experiment with the measured signals (:func:`read_experiment`).
    unit : str
        The submodel.

    Returns
    -------
    IOData
        The unit's inputs and outputs under the unit's own signal names.

    Raises
    ------
    DataError
        The experiment lacks a signal the unit's inputs or outputs are formed from.
    """
    return boundary_datasets(plant, data, [unit])[unit]


def boundary_datasets(plant: Plant, data: IOData, units: Sequence[str] | None = None) -> dict[str, IOData]:
    """:func:`boundary_data` of several units (all submodels by default) from one interconnection.

    Each unit reads only the columns its rows of ``L`` touch, so the cost is linear in the
    plant size (the rows of a unit's inputs are sparse).

    Parameters
    ----------
    plant : Plant
        The plant.
    data : IOData
        An experiment with the measured signals.
    units : sequence of str, optional
        The submodels; default every submodel of the plant.

    Returns
    -------
    dict of str to IOData
        Unit name to its boundary data, in the order of ``units``.

    Raises
    ------
    DataError
        The experiment lacks a signal a unit's inputs or outputs are formed from (named with the unit).
    StructureError
        A unit's input is connected to nothing (and no column of its name is in the experiment).
    """
    conn = plant.interconnection(unconnected="external")
    u_row = {name: k for k, name in enumerate(conn.u)}
    available = {*data.input_names, *data.output_names}
    experiments = data.experiments  # several for the stretches of a historian export: each keeps its start
    signals = [_signals(exp) for exp in experiments]
    out = {}
    for unit in (list(plant.submodels) if units is None else units):
        sub = plant[unit]
        rows = [u_row[sub.signal(i)] for i in sub.inputs]
        terms = []  # (signals read, their weights into the unit's inputs)
        for L, names in ((conn.L_uw, conn.w), (conn.L_uy, conn.y)):
            block = L[rows]
            used = np.unique(block.indices)  # the columns (signals) these CSR rows touch
            needed = [names[k] for k in used]
            missing = [name for name in needed if name not in available]
            loose = [name for name in missing if name in {sub.signal(i) for i in sub.inputs}]
            if loose:  # an input connected to nothing reads as an external signal of its own name
                raise StructureError(
                    f"unit {unit!r}: its input {loose[0].split('.', 1)[1]!r} is connected to nothing in the plant "
                    f"description's [connections] (and experiment {data.name!r} has no column {loose[0]!r}); "
                    f'connect it, e.g. "{loose[0]}" = "<external input or unit.signal>".')
            if missing:
                raise DataError(f"unit {unit!r}: experiment {data.name!r} lacks signals {missing[:8]} "
                                "that its inputs are formed from.")
            if used.size:
                terms.append((needed, block[:, used].toarray().T))
        missing = [sub.signal(o) for o in sub.outputs if sub.signal(o) not in available]
        if missing:
            raise DataError(f"unit {unit!r}: experiment {data.name!r} lacks its measured outputs {missing}.")
        pieces = []
        for exp, values in zip(experiments, signals):
            u = np.zeros((exp.n_samples, len(rows)))
            for needed, weights in terms:
                u += np.column_stack([values[name] for name in needed]) @ weights
            y = np.column_stack([values[sub.signal(o)] for o in sub.outputs])
            pieces.append(IOData(y, u, Ts=data.Ts, output_names=list(sub.outputs), input_names=list(sub.inputs),
                                 tstart=exp.tstart, name=exp.name))
        out[unit] = IOData.merge(*pieces, name=data.name)
    return out


# ----------------------------------------------------------------------------- identification
@dataclass
class UnitResult:
    """What the workflow identified for one unit.

    Attributes
    ----------
    name : str
    settings : UnitSettings
    model : ARX or StateSpace
        The unit's model in the plant: the merge of the per-experiment ARX models, or the
        subspace/P4SID model of all experiments together.
    individual : dict
        Experiment name -> model identified on that experiment alone.
    singular_values : ndarray or None
        Subspace singular values (order choice) of the final estimate.
    consistency : dict or None
        Merging's chi-square test (statistic, dof, p_value, consistent).
    fit : dict
        Output -> simulation fit in % on the validation data's boundary signals (filled by validate).
    fit_one_step : dict
        Output -> one-step-ahead prediction fit in % there, with the noise model (filled by validate;
        the telling figure for near-integrating units, whose simulation drifts).
    noise : (K, Sigma) or None
        Innovations form x+ = A x + B u + K e, y = C x + D u + e, Cov(e) = Sigma, in the
        coordinates of the model's realization in the plant (for fault detection).
    residual_tests : dict
        Experiment -> :func:`plantwise.identify.resid` of the model's one-step prediction errors
        on that estimation experiment's boundary signals: whiteness and independence of the
        inputs (from lag 1) at 99 % overall (Bonferroni over the experiments and the tests;
        validation data may be noise-free, where residuals are model errors only). Empty
        without a noise model.
    comparison : dict
        Model label (``"plant model"``, ``"@ experiment"`` for each per-experiment estimate) ->
        ``"simulation"`` / ``"one-step"`` -> output -> fit in % on the validation data's boundary
        signals (:func:`plantwise.identify.compare`; one-step only for models with a noise
        model; filled by validate).
    reused : bool
        Taken from the model store: same data and settings as a stored version.
    store_version : int or None
    feedback : FeedbackTest or None
        The feedback test of the unit's data (:func:`unit_feedback`); None for a unit without
        inputs or with too little data for it. With ``method = "auto"`` it chose the estimator
        (``settings`` is then the resolved one).
    """

    name: str
    settings: UnitSettings
    model: Any
    individual: dict[str, Any]
    singular_values: np.ndarray | None = None
    consistency: dict[str, Any] | None = None
    fit: dict[str, float] = field(default_factory=dict)
    fit_one_step: dict[str, float] = field(default_factory=dict)
    noise: tuple[np.ndarray, np.ndarray] | None = None
    reused: bool = False
    store_version: int | None = None
    residual_tests: dict[str, ResidualAnalysis] = field(default_factory=dict)
    comparison: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    feedback: FeedbackTest | None = None

    @property
    def residual_failures(self) -> tuple[str, ...] | None:
        """The residual tests failed on some experiment (``"whiteness"``, ``"independence"``); None without tests."""
        if not self.residual_tests:
            return None
        failed = {what for t in self.residual_tests.values() for what in t.failed}
        return tuple(what for what in ("whiteness", "independence") if what in failed)

    @property
    def residual_verdict(self) -> str:
        """``"pass"``, ``"fail: whiteness"``, ``"fail: independence"`` (or both), or ``""`` without a test."""
        failed = self.residual_failures
        return "" if failed is None else "fail: " + ", ".join(failed) if failed else "pass"

    @property
    def n_states(self) -> int:
        model = self.model.to_statespace() if isinstance(self.model, PolynomialModel) else self.model
        return int(model.n_states)


def _one(settings: UnitSettings, data: IOData) -> tuple[Any, np.ndarray | None, tuple[np.ndarray, np.ndarray] | None]:
    """The unit's model from one data set, its singular values, and the estimator's own (K, Sigma) if any."""
    estimate = ESTIMATORS[settings.estimator](data, settings.structure(), **settings.estimator_options())
    # a cascade enters the plant as its realization from u to (y1, y2), with the unit's names
    model = estimate.model.realization() if isinstance(estimate.model, CascadeModel) else estimate.model
    noise = estimate.noise
    own = None if noise.K is None or noise.covariance is None or model is not estimate.model else (
        np.asarray(noise.K), np.asarray(noise.covariance))
    return model, estimate.diagnostics.get("singular_values"), own


def identify_unit(name: str, settings: UnitSettings, experiments: Sequence[IOData]) -> UnitResult:
    """Identify one unit on each experiment's boundary data and combine the estimates.

    ARX: the per-experiment estimates are merged by equivalent data
    (:func:`plantwise.combine.merge`; the exact inverse-covariance weighted mean for
    equal structures, seed Sec. 2.2), the noise variance is the experiments' pooled
    one. Every other method (subspace, P4SID, any registered estimator): one estimate
    from all experiments together (multi-experiment data, no Hankel rows or initial
    states across experiment boundaries; the cascade methods take a single experiment).
    A cascade estimate enters the plant as its realization from u to (y1, y2).

    Parameters
    ----------
    name : str
        The unit.
    settings : UnitSettings
        Its method and options.
    experiments : sequence of IOData
        The unit's boundary data (:func:`boundary_data`), one per experiment.

    Returns
    -------
    UnitResult
        The unit's model in the plant, the per-experiment models and the noise model.
    """
    if not experiments:
        raise DataError(f"unit {name!r}: no experiment to identify it from.")
    feedback = unit_feedback(experiments)
    delays = None
    if "delay" in settings.options:
        try:
            delays = _unit_input_delays(name, settings, experiments)
        except PlantwiseError as exc:
            raise located(exc, f"unit {name!r} ({settings.method}), delay estimate") from exc
    original = experiments
    if delays is not None and any(delays):
        experiments = [shift_inputs(data, delays) for data in experiments]
    if settings.method == "auto":
        settings = settings.resolved(feedback is not None and feedback.feedback)
    individual, svs, own = {}, None, None
    for k, data in enumerate(experiments):
        label = data.name or f"experiment{k + 1}"
        try:
            individual[label], svs, own = _one(settings, data)
        except PlantwiseError as exc:
            raise located(exc, f"unit {name!r} ({settings.method}), experiment {label!r}") from exc
    models = list(individual.values())
    consistency = None
    try:
        if len(models) == 1:
            model = models[0]
        elif settings.method == "arx":
            model, consistency = merge_estimates(models)
        else:
            model, svs, own = _one(settings, IOData.merge(*experiments, name="+".join(individual)))
        if delays is not None and any(delays):  # the dynamics from the shifted inputs; the delays on the model
            model = model.with_delays(input_delay=delays)
            individual = {k: m.with_delays(input_delay=delays) for k, m in individual.items()}
            experiments = original
        noise = noise_model(model, experiments, own)
    except PlantwiseError as exc:
        raise located(exc, f"unit {name!r} ({settings.method}), experiments {'+'.join(individual)}") from exc
    return UnitResult(name, settings, model, individual, svs, consistency, noise=noise,
                      residual_tests=residual_tests(model, noise, experiments, list(individual)), feedback=feedback)


def _unit_input_delays(name: str, settings: UnitSettings, experiments: Sequence[IOData]) -> list[int]:
    value = settings.options["delay"]
    inputs = experiments[0].input_names
    if value != "estimate":
        if len(value) != len(inputs):
            raise StructureError(f"unit {name!r}: delay lists {len(value)} delays for its {len(inputs)} inputs "
                                 f"{list(inputs)}; give one per input.")
        return [int(d) for d in value]
    return list(input_delays(experiments, settings.options.get("max_delay", 10),
                             na=int(settings.options.get("order", 1))).values())


def input_delays(experiments: Sequence[IOData], max_delay: int = 10, na: int = 1) -> dict[str, int]:
    """Dead time of each input of a unit, by :func:`plantwise.identify.delay_search` on its boundary data.

    Two sweeps of a coordinate search: each input's delay is searched with the others held at
    their current estimates (from zero), ARX(na, 1) candidates, all experiments together. One B
    coefficient per input: with two, the candidates d and d + 1 both hold a response that starts
    at lag d + 2 and the search cannot tell them apart.

    Parameters
    ----------
    experiments : sequence of IOData
        The unit's boundary data.
    max_delay : int, default 10
        Largest delay searched, samples.
    na : int, default 1
        ARX order of A(q) of the candidates.

    Returns
    -------
    dict of str to int
        Input name to its delay (samples; ``nk - 1``).
    """
    pieces = [e for data in experiments for e in data.experiments]
    data = IOData.merge(*pieces)
    delays = dict.fromkeys(data.input_names, 0)
    for _ in range(2):
        for name in data.input_names:
            known = {other: d for other, d in delays.items() if other != name}
            delays[name] = delay_search(data, input=name, max_delay=max_delay, na=na, nb=1, known=known).delay
    return delays


def shift_inputs(data: IOData, delays: Sequence[int]) -> IOData:
    """The data as the delay-free dynamics see them: input j taken ``delays[j]`` samples earlier.

    Each experiment loses its first ``max(delays)`` samples (their delayed inputs are unknown), and
    its start time moves by as much.

    Parameters
    ----------
    data : IOData
        Data with one column per input.
    delays : sequence of int
        Dead time of each input, samples.

    Returns
    -------
    IOData
        Same names; ``y[t]`` beside ``u_j[t - delays[j]]``.
    """
    d = max(delays)
    pieces = []
    for exp in data.experiments:
        n = exp.n_samples - d
        if n < 2:
            raise InsufficientDataError(f"experiment {exp.name!r} has {exp.n_samples} samples, fewer than the "
                                        f"longest input delay {d} + 2.")
        u = np.column_stack([exp.u[d - dj:d - dj + n, j] for j, dj in enumerate(delays)])
        pieces.append(IOData(exp.y[d:], u, Ts=exp.Ts, output_names=exp.output_names, input_names=exp.input_names,
                             tstart=exp.tstart + d * exp.Ts, name=exp.name, allow_constant=True))
    return IOData.merge(*pieces, name=data.name)


FEEDBACK_SAMPLES = 5000
"""Samples of a unit's data the workflow's feedback test reads (from the start of its experiments)."""


def unit_feedback(experiments: Sequence[IOData], alpha: float = 0.01) -> FeedbackTest | None:
    """:func:`plantwise.identify.feedback_test` of a unit's boundary data, at level ``alpha``.

    The test reads the first :data:`FEEDBACK_SAMPLES` samples of the experiments taken in order
    (its power needs no more; the cost stays flat in the record's length) with its default lags.

    Parameters
    ----------
    experiments : sequence of IOData
        The unit's boundary data.
    alpha : float, default 0.01
        Level of the test.

    Returns
    -------
    FeedbackTest or None
        None for a unit without inputs, or when no experiment is long enough for the test.
    """
    if not experiments or experiments[0].n_inputs == 0:
        return None
    pieces, left = [], FEEDBACK_SAMPLES
    for data in experiments:
        for exp in data.experiments:
            if left <= 0:
                break
            if exp.n_samples > 100:
                pieces.append(exp[:left])
                left -= min(left, exp.n_samples)
    if not pieces:
        return None
    try:
        return feedback_test(IOData.merge(*pieces), alpha=alpha)
    except InsufficientDataError:
        return None


def residual_tests(model: Any, noise: tuple[np.ndarray, np.ndarray], experiments: Sequence[IOData],
                   names: Sequence[str], level: float = 0.99) -> dict[str, ResidualAnalysis]:
    """:func:`plantwise.identify.resid` of a unit's one-step prediction errors on each estimation experiment.

    Each experiment is tested at ``1 - (1 - level) / k`` (k experiments, Bonferroni), so the
    unit's verdict has the stated level; experiments too short for the lags, or with a
    constant boundary signal, are left out.
    """
    sys = model.to_statespace() if isinstance(model, PolynomialModel) else model.absorb_delay()
    each = 1.0 - (1.0 - level) / max(len(experiments), 1)
    out = {}
    for name, data in zip(names, experiments):
        try:
            # lag 0 left out: a unit's inputs are other units' outputs, which may respond to its
            # output within the sample (feedback without delay through the interconnection)
            out[name] = resid(sys, data, K=noise[0], level=each, first_lag=1)
        except (DataError, ModelError):
            continue
    return out


def noise_model(model: Any, experiments: Sequence[IOData],
                own: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Innovations form (K, Sigma) of a unit model, in the coordinates of its realization in a plant.

    ARX: its own, exactly (A(q) y = B(q) u + e has K from the observer form and
    Sigma = s^2). A state-space model from subspace or P4SID: with A, B, C, D fixed,
    K minimizes the one-step prediction errors of the output error on the estimation
    experiments (a prediction-error estimate of the noise model, Ljung 1999, Sec. 7.2),
    Sigma their sample covariance. A model with a pole on or outside the unit circle (an
    estimated integrator, say at 1.0003) has output errors that grow without bound: it keeps
    the estimator's own innovations form ``own`` (SSARX, N4SID: K and Sigma of the estimate).

    Parameters
    ----------
    model : PolynomialModel or StateSpace
        The unit's model in the plant.
    experiments : sequence of IOData
        The unit's boundary data.
    own : (K, Sigma), optional
        The estimator's innovations form, used when the model is not asymptotically stable.

    Returns
    -------
    K : ndarray (n, l)
    Sigma : ndarray (l, l)
    """
    if isinstance(model, PolynomialModel):
        K = np.asarray(model.to_statespace(noise=True).B)[:, -1:]
        return K, np.array([[model.noise_variance]])
    model = model.absorb_delay()  # (K, Sigma) of the realization with its dead times as states
    if own is not None and model.n_states and np.max(np.abs(model.poles())) >= 1.0:
        K, Sigma = own
        if K.shape[0] < model.n_states:  # the input delays' registers (behind the states) take no innovation
            K = np.vstack([K, np.zeros((model.n_states - K.shape[0], K.shape[1]))])
        return K, Sigma
    return prediction_error_gain(model.A, model.C, [e.y - model.simulate(e.u) for data in experiments
                                                    for e in data.experiments])


def merge_estimates(models: Sequence[PolynomialModel]) -> tuple[PolynomialModel, dict[str, Any]]:
    """Merge ARX estimates of one unit from several experiments (seed Sec. 2.2).

    The merged parameters and their covariance are those of :func:`plantwise.combine.merge`;
    the noise variance is the experiments' pooled one (weighted by their equations), so the
    model keeps a usable innovation variance for prediction and fault detection. The
    consistency test is returned as a dict (statistic, dof, p_value, consistent) instead of
    a warning, for the report.

    Parameters
    ----------
    models : sequence of PolynomialModel
        The per-experiment ARX estimates of one unit (one structure).

    Returns
    -------
    model : PolynomialModel
        The merged model.
    consistency : dict
        ``statistic``, ``dof``, ``p_value``, ``consistent`` of the chi-square test, and
        ``floor_gap`` (:attr:`plantwise.combine.MergeResult.floor_gap`; None without spectra).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlantwiseWarning)  # the test result is kept and reported
        merged = merge(models)
    n = np.array([m.provenance.n_samples if m.provenance is not None else 1 for m in models], dtype=float)
    s2 = float(np.sum(n * [m.noise_variance for m in models]) / n.sum())
    model = merged.model.with_parameters(merged.model.parameters, covariance=merged.model.covariance / s2,
                                         noise_variance=s2, provenance=merged.model.provenance)
    c = merged.consistency
    return model, {"statistic": c.statistic, "dof": c.dof, "p_value": c.p_value, "consistent": c.consistent,
                   "floor_gap": merged.floor_gap}


def assemble(plant: Plant, units: Mapping[str, UnitResult]) -> Plant:
    """A copy of ``plant`` with every identified unit replaced by its model.

    Parameters
    ----------
    plant : Plant
        The plant description.
    units : mapping of str to UnitResult
        The identified units.

    Returns
    -------
    Plant
    """
    out = plant.copy()
    for name, result in units.items():
        out.replace_submodel(name, result.model)
    return out


# ----------------------------------------------------------------------------- uncertainty
@dataclass(frozen=True)
class PlantUncertainty:
    """Monte Carlo spread of the plant-wide model from the units' parameter covariances.

    ``dcgain_mean``/``dcgain_std``: (outputs x inputs); ``omega`` and ``response`` (stable draws,
    n_omega, outputs, inputs) of every channel, for confidence bands;
    ``stable_fraction``: draws whose plant-wide model is stable; ``uncertain_units``: the
    units drawn (the others have no covariance and stay at their estimate).

    Attributes
    ----------
    inputs, outputs : tuple of str
        The plant-wide model's signals.
    dcgain_mean, dcgain_std : ndarray (outputs, inputs)
        Mean and standard deviation of the DC gains over the stable draws.
    omega : ndarray
        Frequencies (rad/s) of ``response``.
    response : ndarray (stable draws, n_omega, outputs, inputs)
        Frequency responses of the stable draws.
    stable_fraction : float
    draws : int
    uncertain_units : tuple of str
    method : str
        ``"monte_carlo"`` or ``"delta"`` (first order; ``response`` is then the nominal
        response, shape (1, n_omega, outputs, inputs), and ``stable_fraction`` 1).
    response_std : ndarray (n_omega, outputs, inputs) or None
        Standard deviation of the response magnitude (delta method).
    """

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    dcgain_mean: np.ndarray
    dcgain_std: np.ndarray
    omega: np.ndarray
    response: np.ndarray
    stable_fraction: float
    draws: int
    uncertain_units: tuple[str, ...]
    method: str = "monte_carlo"
    response_std: np.ndarray | None = None


# Above this many states of the plant-wide model, plant_uncertainty(method="auto") propagates to
# first order through the sparse interconnection instead of drawing dense plant-wide models.
MONTE_CARLO_STATES = 100


def plant_uncertainty(plant: Plant, draws: int = 200, rng: np.random.Generator | int = 0,
                      n_omega: int = 60, method: str = "auto") -> PlantUncertainty:
    """Draw every unit with a covariance from its parameter distribution and reassemble the plant.

    The seed's exact moments (:func:`plantwise.combine.propagate`) grow with the
    number of loop terms of det(I - L G); for a plant of tens of coupled units this
    sampling gives the same first two moments to a stated Monte Carlo error
    (std / sqrt(draws)) at a cost linear in the plant size.

    Parameters
    ----------
    plant : Plant
        The identified plant (:func:`assemble`).
    draws : int, default 200
        Monte Carlo draws.
    rng : Generator or int, default 0
        Random source.
    n_omega : int, default 60
        Log-spaced frequencies up to Nyquist.

    method : {"auto", "monte_carlo", "delta"}, default "auto"
        "monte_carlo": the draws above; "delta": first-order propagation of the units'
        covariances through the sparse interconnection (:func:`plantwise.combine.delta_method`,
        one sparse LU per frequency; ``response`` then holds the nominal response and
        ``response_std`` its standard deviation); "auto": Monte Carlo up to
        :data:`MONTE_CARLO_STATES` plant-wide states, the delta method above.

    Returns
    -------
    PlantUncertainty

    Raises
    ------
    StabilityError
        No draw is stable (Monte Carlo), or the nominal plant is not (delta method).
    ModelError
        An unknown method.
    """
    if method not in ("auto", "monte_carlo", "delta"):
        raise ModelError(f"method must be 'auto', 'monte_carlo' or 'delta'; got {method!r}.")
    if method == "auto":
        method = "monte_carlo" if plant.n_states <= MONTE_CARLO_STATES else "delta"
    if method == "delta":
        return _delta_uncertainty(plant, n_omega)
    gen = check_rng(rng)
    nominal = plant.global_model(sparse=False)
    uncertain = tuple(n for n, s in plant.submodels.items()
                      if s.active and isinstance(s.polynomial, PolynomialModel) and s.polynomial.has_covariance)
    Ts = nominal.Ts or 1.0
    omega = np.logspace(-3, np.log10(np.pi / Ts), n_omega)
    gains, responses, stable = [], [], 0
    samples = {n: plant[n].polynomial.sample_models(draws, gen) for n in uncertain}
    for k in range(draws):
        variant = plant.copy()
        for n in uncertain:
            variant.replace_submodel(n, samples[n][k])
        model = variant.global_model(sparse=False)
        if not model.is_stable():
            continue
        stable += 1
        gains.append(model.dcgain())
        responses.append(model.freqresp(omega).response)
    if not gains:
        raise StabilityError("no Monte Carlo draw of the plant-wide model is stable; the units' uncertainty "
                             "is too large to say anything about the plant.")
    gains_a = np.asarray(gains)
    return PlantUncertainty(nominal.input_names, nominal.output_names, gains_a.mean(axis=0),
                            gains_a.std(axis=0, ddof=1) if len(gains) > 1 else np.zeros_like(gains_a[0]),
                            omega, np.asarray(responses), stable / max(draws, 1), draws, uncertain)


def _delta_uncertainty(plant: Plant, n_omega: int) -> PlantUncertainty:
    Ts = plant.Ts or 1.0
    omega = np.logspace(-3, np.log10(np.pi / Ts), n_omega)
    result = delta_method(plant, omega=omega, covariance=False)
    return PlantUncertainty(result.inputs, result.outputs, result.dcgain, result.dcgain_std, omega,
                            result.response[None], 1.0, 0, result.uncertain_units, "delta", result.response_std)


# ----------------------------------------------------------------------------- reduction
@dataclass(frozen=True)
class ConfigurationReduction:
    """Structured reduction of one group in one on/off configuration.

    Attributes
    ----------
    group : str
    units_on : tuple of str
        The group's units switched on.
    states_group, order : int
        States of those units, and states kept.
    states_full, states_reduced : int
        States of the plant-wide model before and after.
    hinf_error, hinf_full : float
        H-infinity norm of the error and of the full model.
    stable : bool
        Whether the reduced model is stable (else ``hinf_error`` is inf).
    full, reduced : StateSpace or None
        The configuration's plant-wide models; None above :data:`PORT_NORM_STATES` states,
        where :func:`configuration_models` rebuilds them on demand.
    hinf_method : str
        How the norms were computed: ``"levelset"`` (exact), ``"sweep"`` (refined sparse sweep,
        a lower bound), ``"ports"`` (from the plant's port responses, refined sweeps:
        :class:`plantwise.reduce.ports.PortResponses`) or ``"unstable"``.
    group_model : StateSpace or None
        The reduced group (inputs and outputs ``unit.signal`` of the units on).
    """

    group: str
    units_on: tuple[str, ...]
    states_group: int
    order: int
    states_full: int
    states_reduced: int
    hinf_error: float
    hinf_full: float
    stable: bool
    full: StateSpace | None
    reduced: StateSpace | None
    hinf_method: str = "levelset"
    group_model: StateSpace | None = None

    @property
    def relative_error(self) -> float:
        return self.hinf_error / self.hinf_full if self.hinf_full > 0 else float("nan")


# Above this many states of the plant-wide model, each configuration's Gramian blocks come from
# low-rank updates of the all-on Gramians (ConfigurationGramians) instead of a dense solve.
GRAMIAN_UPDATE_STATES = 120
# Above this many states of the plant-wide model (discrete time, with the Gramian update), the
# configurations' norms and stability come from the all-on plant's port responses (reduce.ports)
# and their plant-wide models are not assembled (20 houses: 0.02 s per configuration instead of
# about 1 s for the exact norms of the assembled models).
PORT_NORM_STATES = 120
# Above this many states of the error system, its H-infinity norm is the refined sparse sweep
# (linalg.norms.hinf_norm_sweep, a lower bound) instead of the exact level-set method, O(n^3).
# (0.3 s at 160 states on this 2-core machine, 13 s at 400).
EXACT_NORM_STATES = 200


def _norm(model: StateSpace, low_rank: bool = False, hint: Sequence[float] = ()) -> tuple[float, str]:
    """H-inf norm, exact or swept; ``low_rank``: G has rank <= 8 (a group's error), one power step;
    ``hint``: frequencies to start the level sets from."""
    if model.n_states <= EXACT_NORM_STATES:
        return hinf_norm(model, frequencies=hint), "levelset"
    return hinf_norm_sweep(model.A, model.B, model.C, model.D, discrete=model.is_discrete,
                           Ts=model.Ts if model.is_discrete else None, n_points=48, peaks=2,
                           block=8 if low_rank else 16, power_steps=1 if low_rank else 2)[0], "sweep"


def reduce_configuration(plant: Plant, group: str, units: Sequence[str], on: Sequence[str],
                         settings: ReductionSettings, gramians: ConfigurationGramians | None = None,
                         peak_hint: Sequence[float] = (), ports: PortResponses | None = None,
                         interconnection: Interconnection | None = None) -> ConfigurationReduction:
    """Structured reduction of ``group`` with only the units ``on`` switched on (the rest of the plant as it is).

    Parameters
    ----------
    plant : Plant
        The identified plant.
    group : str
        The group's name.
    units : sequence of str
        The group's units.
    on : sequence of str
        Those switched on.
    settings : ReductionSettings
        Order and method.
    gramians : ConfigurationGramians, optional
        The all-on Gramians: the configuration's Gramian blocks by low-rank update (exact to
        the update's tolerance) instead of a dense solve of the configuration's global model.
    peak_hint : sequence of float, optional
        Frequencies (rad/s) near the full model's peak (the all-on plant's), where the exact
        norm's level sets start: fewer steps, the same norm.
    ports : PortResponses, optional
        The all-on plant's port responses (with ``gramians``): the norms and the stability of
        the configuration from them, without its plant-wide models.
    interconnection : Interconnection, optional
        The all-on plant's interconnection, restricted to the units on (with ``gramians``).

    Returns
    -------
    ConfigurationReduction
        With ``hinf_method``: ``"ports"`` with ``ports``; else ``"levelset"`` (exact) up to
        :data:`EXACT_NORM_STATES` states of the error system, ``"sweep"`` (a refined lower
        bound) above.
    """
    variant = plant.copy()
    off = [u for u in units if u not in on]
    if off:
        variant.switch_off(*off)
    n_group = sum(variant[u].model.n_states for u in on)
    r = min(settings.order, n_group)
    if gramians is None:
        full = variant.global_model(sparse=False)
        result = structured_reduction(variant, list(on), r, method=settings.method)
        reduced, small = result.model, result.groups["group"]
    else:
        full = variant.global_model(sparse=True, interconnection=interconnection)
        states = [f"{u}.{s}" for u in on for s in variant[u].model.state_names]
        blocks = gramians.blocks(full, states)
        if ports is not None:
            small = reduced_group(variant, list(on), blocks, r, method=settings.method, name=group)[0]
            norms = ports.configuration(group, group_model(variant, list(on)), small)
            return ConfigurationReduction(group, tuple(on), n_group, r, full.n_states,
                                          full.n_states - n_group + small.n_states, norms.hinf_error,
                                          norms.hinf_full, norms.stable, None, None,
                                          "ports" if norms.stable else "unstable", small)
        result = structured_reduction_from_blocks(variant, list(on), blocks, r, method=settings.method, name=group)
        reduced, small = result.model, result.groups[group]
    stable = reduced.is_stable()
    err, how = _norm(full - reduced, low_rank=True) if stable else (float("inf"), "unstable")
    norm_full, _ = _norm(full, hint=peak_hint)
    return ConfigurationReduction(group, tuple(on), n_group, r, full.n_states, reduced.n_states, err,
                                  norm_full, stable, full, reduced, how, small)


def configuration_models(plant: Plant, reduction: ConfigurationReduction, units: Sequence[str],
                         outputs: Sequence[str] | None = None) -> tuple[StateSpace, StateSpace]:
    """The full and the reduced plant-wide model of one configuration.

    Parameters
    ----------
    plant : Plant
        The identified plant (all units on).
    reduction : ConfigurationReduction
        One result of :func:`reduce_groups`.
    units : sequence of str
        The group's units (``ReductionSettings.groups[reduction.group]``).
    outputs : sequence of str, optional
        The plant outputs the reduction was made for (``ReductionSettings.outputs``).

    Returns
    -------
    full, reduced : StateSpace
        ``reduction.full`` and ``reduction.reduced`` when it carries them; else assembled
        from the plant with the group's units off or replaced by ``reduction.group_model``
        (seed Sec. 2.7, step 4).
    """
    if reduction.full is not None and reduction.reduced is not None:
        return reduction.full, reduction.reduced
    variant = _reduction_plant(plant, outputs)
    off = [u for u in units if u not in reduction.units_on]
    if off:
        variant.switch_off(*off)
    return variant.global_model(), insert_group(variant, reduction.units_on, reduction.group_model, reduction.group)


def _reduction_plant(plant: Plant, outputs: Sequence[str] | None) -> Plant:
    plant = plant.copy()
    if outputs is not None:
        for name in [o for o in plant.outputs if o not in outputs]:
            plant.remove_output(name)
    return plant


def reduce_groups(plant: Plant, settings: ReductionSettings, client: Any = None, progress: bool = False
                  ) -> list[ConfigurationReduction]:
    """Reduce each group of parallel units with respect to the plant, in every configuration.

    For each group and each of its configurations
    (:meth:`~plantwise.workflows.settings.ReductionSettings.configurations_of`: every subset with at
    least one unit on, only all on for ``configurations = "nominal"``, or all on and the named
    configurations for groups of more than ``all_up_to`` units) the units that are on
    are balanced with the diagonal blocks of the plant-wide Gramians and truncated to
    ``order`` states (seed Sec. 2.7, :func:`plantwise.reduce.structured_reduction`);
    every other unit keeps its physical states. With ``settings.outputs`` the plant is
    reduced for those outputs only (the others are dropped from the models compared).
    With a Dask ``client`` the configurations are reduced as tasks (same results);
    ``progress`` shows a bar over the configurations.

    Parameters
    ----------
    plant : Plant
        The identified plant.
    settings : ReductionSettings
        Groups, outputs, order, method and configurations.
    client : dask.distributed.Client, optional
        Reduce the configurations as tasks.
    progress : bool, default False
        Show a progress bar.

    Returns
    -------
    list of ConfigurationReduction
    """
    plant = _reduction_plant(plant, settings.outputs)
    jobs = []
    for group, units in settings.groups.items():
        jobs += [(group, units, on) for on in settings.configurations_of(group)]
    n_states = plant.n_states
    gramians = ConfigurationGramians(plant) if jobs and n_states > GRAMIAN_UPDATE_STATES else None
    ports = (PortResponses(plant, settings.groups)
             if gramians is not None and n_states > PORT_NORM_STATES and plant.Ts is not None else None)
    conn = plant.interconnection() if gramians is not None else None
    hint: tuple[float, ...] = ()
    if jobs and n_states <= EXACT_NORM_STATES:
        full = plant.global_model(sparse=False)
        hint = (peak_and_norm(full.A, full.B, full.C, full.D, discrete=full.is_discrete,
                              Ts=full.Ts if full.is_discrete else None)[1],)
    with progress_bar(len(jobs), progress, unit="configurations") as bar:
        if client is None:
            out = []
            for group, units, on in jobs:
                out.append(reduce_configuration(plant, group, units, on, settings, gramians, hint, ports, conn))
                bar.update(1)
            return out
        from dask.distributed import as_completed

        shared = client.scatter(plant, broadcast=True)
        shared_gramians = client.scatter(gramians, broadcast=True) if gramians is not None else None
        shared_ports = client.scatter(ports, broadcast=True) if ports is not None else None
        shared_conn = client.scatter(conn, broadcast=True) if conn is not None else None
        futures = [client.submit(reduce_configuration, shared, group, units, on, settings, shared_gramians,
                                 hint, shared_ports, shared_conn, pure=False)
                   for group, units, on in jobs]
        for _ in as_completed(futures):
            bar.update(1)
        return client.gather(futures)


# ----------------------------------------------------------------------------- validation
@dataclass(frozen=True)
class Validation:
    """Plant-wide simulation against held-out data: fit per plant output (NRMSE, %).

    Attributes
    ----------
    name : str or None
        The experiment.
    time : ndarray
    measured, simulated : dict of str to ndarray
        Plant output to its measured and simulated signal.
    fit : dict of str to float
        Plant output to its NRMSE fit in %.
    """

    name: str | None
    time: np.ndarray
    measured: dict[str, np.ndarray]
    simulated: dict[str, np.ndarray]
    fit: dict[str, float]

    @property
    def median_fit(self) -> float:
        return float(np.median(list(self.fit.values())))


def _outputs_of(plant: Plant, data: IOData) -> dict[str, np.ndarray]:
    conn = plant.interconnection(unconnected="external")
    signals = _signals(data)
    w = np.column_stack([signals[s] for s in conn.w]) if conn.w else np.zeros((data.n_samples, 0))
    y = np.column_stack([signals[s] for s in conn.y])
    z = (conn.L_zw @ w.T).T + (conn.L_zy @ y.T).T
    return {name: z[:, k] for k, name in enumerate(conn.z)}


def validate(plant: Plant, data: IOData, units: Mapping[str, UnitResult] | None = None) -> Validation:
    """Simulate the identified plant from the data's external inputs; fit of each plant output.

    With ``units``, each unit's own simulation fit from its measured boundary inputs is
    stored in its ``fit``.

    Parameters
    ----------
    plant : Plant
        The identified plant.
    data : IOData
        Held-out experiment.
    units : mapping of str to UnitResult, optional
        Units whose ``fit`` and ``fit_one_step`` are filled.

    Returns
    -------
    Validation
    """
    model = plant.global_model()  # sparse above 400 states: the CSR simulation kernel
    signals = _signals(data)
    w = np.column_stack([signals[s] for s in model.input_names])
    z = model.simulate(w)
    measured = _outputs_of(plant, data)
    simulated = {name: z[:, k] for k, name in enumerate(model.output_names)}
    fit = {name: nrmse_fit(measured[name], simulated[name]) for name in simulated}
    local_data = boundary_datasets(plant, data, list(units or {}))
    for name, result in (units or {}).items():
        local = local_data[name]
        sys = result.model.to_statespace() if isinstance(result.model, PolynomialModel) else result.model
        y_hat = sys.simulate(local.u)
        result.fit = {o: nrmse_fit(local.y[:, k], y_hat[:, k]) for k, o in enumerate(local.output_names)}
        if result.noise is not None:
            A, B, C, D = (M.toarray() if hasattr(M, "toarray") else M for M in (sys.A, sys.B, sys.C, sys.D))
            y_one = predict_one_step(A, B, C, D, result.noise[0], local.u, local.y)
            result.fit_one_step = {o: nrmse_fit(local.y[:, k], y_one[:, k]) for k, o in enumerate(local.output_names)}
        result.comparison = _comparison(result, local)
    return Validation(data.name, data.time, measured, simulated, fit)


def _comparison(result: UnitResult, local: IOData) -> dict[str, dict[str, dict[str, float]]]:
    """Fits of the unit's plant model and of each per-experiment estimate side by side (``compare``)."""
    outputs = local.output_names
    out = {"plant model": {"simulation": dict(result.fit)}}
    if result.fit_one_step:
        out["plant model"]["one-step"] = dict(result.fit_one_step)
    if len(result.individual) < 2:
        return out
    for experiment, model in result.individual.items():
        label = f"@ {experiment}"
        try:
            entry = {"simulation": dict(zip(outputs, compare(model, local)["model"].tolist()))}
        except (DataError, ModelError):
            continue
        if isinstance(model, PolynomialModel):  # its own noise model gives the one-step predictor
            entry["one-step"] = dict(zip(outputs, compare(model, local, horizon=1)["model"].tolist()))
        out[label] = entry
    return out


# ----------------------------------------------------------------------------- detection
@dataclass(frozen=True)
class Monitoring:
    """Fault detection on a monitoring segment: the detector's result and what it watched.

    Attributes
    ----------
    name : str or None
        The monitoring experiment.
    time : ndarray
    result : DetectionResult
    units : tuple of str
        The units watched.
    false_alarm_rate : float
    """

    name: str | None
    time: np.ndarray
    result: DetectionResult
    units: tuple[str, ...]
    false_alarm_rate: float

    def alarmed_units(self) -> list[str]:
        """Units with at least one alarm, in order of their first alarm.

        Returns
        -------
        list of str
        """
        seen: list[str] = []
        for alarm in self.result.alarms:
            if alarm.group not in seen:
                seen.append(alarm.group)
        return seen


def detect_faults(plant: Plant, calibration: IOData, monitoring: IOData, settings: DetectionSettings,
                  noise_models: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None) -> Monitoring:
    """Per-unit residuals from the boundary signals, CUSUM and chi-square tests, calibrated on fault-free data.

    A unit with a noise model (``noise_models``: unit -> (K, Sigma), see
    :func:`noise_model`) is watched through its one-step prediction errors; the
    others through a Kalman predictor from sensor noise alone, each measured signal
    getting ``sensor_std`` times its standard deviation on the calibration data. The
    residual mean and covariance are calibrated on
    ``calibration``, then ``monitoring`` is run (seed Sec. 1, subtask T3.1.4).

    Parameters
    ----------
    plant : Plant
        The identified plant.
    calibration, monitoring : IOData
        Fault-free calibration data and the segment to watch.
    settings : DetectionSettings
        False-alarm rate and sensor noise.
    noise_models : mapping of str to (K, Sigma), optional
        Units' innovations forms (:func:`noise_model`).

    Returns
    -------
    Monitoring
    """
    pieces = [_signals(e) for e in calibration.experiments]
    signals = {s: np.concatenate([p[s] for p in pieces]) for s in pieces[0]}
    sensors = {s: max(settings.sensor_std * float(np.std(v)), 1e-9) for s, v in signals.items()}
    predictors = {name: noise for name, noise in (noise_models or {}).items() if plant[name].active}
    generator = unit_residuals(plant, sensors, predictors=predictors)
    tests = [CusumTest(shift=1.0), ChiSquareTest(window=10)]
    detector = Detector(generator, tests, false_alarm_rate=settings.false_alarm_rate, warmup=_DETECTION_WARMUP,
                        Ts=monitoring.Ts)

    def stack(data: IOData) -> np.ndarray:
        values = _signals(data)
        return np.column_stack([values[s] for s in generator.signals])

    # Several stretches (a screened historian export): each filtered from a fresh start, residuals pooled.
    detector.calibrate([stack(e) for e in calibration.experiments if e.n_samples > 2 * _DETECTION_WARMUP],
                       skip=_DETECTION_WARMUP)
    result = detector.run(stack(monitoring), time=monitoring.time)
    return Monitoring(monitoring.name, monitoring.time, result, generator.groups, settings.false_alarm_rate)
