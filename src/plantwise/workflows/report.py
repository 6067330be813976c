"""The HTML report of a plant-wide run: one self-contained main page and a small page per unit beside it.

The main page (``report.html``) holds what concerns the plant: headline
figures, the opening plant map (:func:`plantwise.report.plant_map.plant_map`),
one sortable, filterable row per unit, and figures of a bounded number of
units, groups and configurations. Everything of one unit (parameters with
their standard deviations, fits per output, frequency responses of each
experiment's estimate and of the merged model, order evidence, connections,
settings) is on its own page ``units/<unit>.html``, opened from the table or
the map. So the main page grows by a table row and a few diagram boxes per
unit: :data:`MAX_REPORT_BYTES` bounds it at 1,000 units.
"""

from __future__ import annotations

import hashlib
import json
import platform
import re
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from plantwise.combine import merge_floor
from plantwise.errors import PlantwiseError
from plantwise.identify import ESTIMATORS
from plantwise.models import StateSpace
from plantwise.models.polynomial import PolynomialModel
from plantwise.report import Link, Report, figures
from plantwise.report.diagram import signal_edges
from plantwise.report.plant_map import unit_paths
from plantwise.report.svgchart import line_chart
from plantwise.workflows.steps import ConfigurationReduction, configuration_models

if TYPE_CHECKING:
    from plantwise.workflows.run import RunResult

__all__ = ["write_report", "MAX_UNIT_FIGURES", "MAX_KINDS", "MAX_REPORT_BYTES", "UNITS_DIR"]

# Bode/step figures per unit kind, for at most MAX_KINDS kinds; reduction figures for at most
# MAX_UNIT_FIGURES groups and configurations. The tables list every unit, group and configuration.
MAX_UNIT_FIGURES = 6
MAX_KINDS = 6
MAX_REPORT_BYTES = 5_000_000
"""The main page of a 1,000-unit run stays below this many bytes (tests/report/test_large_report.py)."""
UNITS_DIR = "units"
"""Folder beside the main page with one page per unit."""
_BODE_POINTS = 120
_PACKAGES = ("plantwise", "numpy", "scipy", "matplotlib", "pandas", "cvxpy", "dask")


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def _parameter_rows(name: str, model: PolynomialModel) -> list[dict[str, Any]]:
    std = model.std if model.has_covariance else np.full(model.n_params, np.nan)
    return [{"unit": name, "parameter": p, "estimate": v, "std": s, "|estimate|/std": abs(v) / s if s > 0 else np.nan}
            for p, v, s in zip(model.parameter_names, model.parameters, std)]


@dataclass(frozen=True)
class UnitPages:
    """Where each unit sits in the plant's hierarchy and where its page is.

    Attributes
    ----------
    paths : dict of str to tuple of str
        Unit -> the boxes of the plant map holding it (:func:`plantwise.report.plant_map.unit_paths`).
    href : dict of str to str
        Unit -> its page, relative to the main page (``units/<file>.html``).
    separator : str or None
        The name separator the boxes come from.
    """

    paths: dict[str, tuple[str, ...]]
    href: dict[str, str]
    separator: str | None


def _file_names(names: list[str]) -> dict[str, str]:
    """A file name per unit: the name where it is safe, else made safe and told apart by a hash.

    Names that differ only in case get the hash too, for case-insensitive file systems.
    """
    folded: dict[str, int] = {}
    for name in names:
        folded[name.lower()] = folded.get(name.lower(), 0) + 1
    out = {}
    for name in names:
        safe = re.sub(r"[^A-Za-z0-9_.-]", "-", name)[:80].lstrip(".") or "unit"
        if safe != name or folded[name.lower()] > 1:
            safe += "-" + hashlib.sha1(name.encode("utf-8")).hexdigest()[:8]
        out[name] = f"{safe}.html"
    return out


def _alarms(run: RunResult) -> dict[str, int]:
    counts: dict[str, int] = {}
    for a in (run.monitoring.result.alarms if run.monitoring is not None else []):
        counts[a.group] = counts.get(a.group, 0) + 1
    return counts


def _unit_row(u: Any) -> dict[str, Any]:
    return {"method": u.settings.method, "experiments": len(u.individual), "states": u.n_states,
            "simulation fit %": next(iter(u.fit.values()), np.nan),
            "one-step fit %": next(iter(u.fit_one_step.values()), np.nan),
            "merge p-value": None if u.consistency is None else u.consistency["p_value"],
            "feedback p-value": None if u.feedback is None else u.feedback.p_value,
            "residual tests (99 %)": u.residual_verdict or None,
            "innovation std": None if u.noise is None else float(np.sqrt(u.noise[1][0, 0])),
            "store version": u.store_version, "reused": u.reused}


def _summary(report: Report, run: RunResult, pages: UnitPages) -> None:
    s = run.summary()
    report.section("Summary", f"Plant description {run.plant_file.name}; estimation experiments "
                              f"{', '.join(run.experiments)}.")
    report.table([{"figure": k, "value": v if not isinstance(v, list) else ", ".join(v)}
                  for k, v in s.items() if k != "report"], caption="Headline figures")


def _data_quality(report: Report, run: RunResult, pages: UnitPages) -> None:
    if not run.data_quality:
        return
    report.section("Data", "Estimation files read as historian exports ([data] table): split at their gaps into "
                           "segments, screened for frozen sensors, saturation, outliers and stretches without "
                           "excitation, and the defects of the kinds excluded cut out with a margin.")
    report.table([{"file": Path(q.file).name, "samples": q.samples, "segments": len(q.segmentation.segments),
                   "defects": len(q.screening.defects), "excluded kinds": ", ".join(q.excluded) or None,
                   "samples kept": q.kept, "kept %": 100.0 * q.kept / max(q.samples, 1), "stretches": q.experiments}
                  for q in run.data_quality.values()], caption="What was read and kept")
    report.table([{"file": Path(q.file).name, "found": kind, "count": count, "samples": samples}
                  for q in run.data_quality.values() for kind, count, samples in q.rows() if count],
                 caption="Gaps, row events and defects per kind", interactive=True)
    rows = []
    for q in run.data_quality.values():
        starts = [s.tstart for s in q.segmentation.segments]
        for d in q.screening.defects[:200]:
            rows.append({"file": Path(q.file).name, "kind": d.kind, "signal": d.channel or "(inputs)",
                         "from t (s)": starts[d.experiment] + d.start * run.plant.Ts, "samples": d.samples,
                         "excluded": d.kind in q.excluded, "detail": d.detail})
    report.table(rows, caption="Defects (the first 200 per file)", interactive=True)


def _structure(report: Report, run: RunResult, pages: UnitPages) -> None:
    report.section("Plant", "Houses and groups are boxes: click one to open it, and the trail above the diagram to "
                            "go back up. Units link to their own pages; dashed boxes are neighbours outside the level "
                            "shown; arrows are thicker the more signals they carry (hover for their names), orange "
                            "ones run backwards (feedback).")
    report.plant_map(run.identified, groups=run.settings.reduction.groups or None, separator=pages.separator,
                     unit_href=pages.href)


def _identification(report: Report, run: RunResult, pages: UnitPages) -> None:
    report.section("Units", "Each unit is identified from the signals at its boundary in every estimation experiment; "
                            "ARX estimates of several experiments are merged (seed Sec. 2.2), subspace and P4SID "
                            "estimates use all experiments at once. Click a column header to sort, type to filter; "
                            "each unit's page has its parameters, frequency responses, order evidence and settings.")
    alarms = _alarms(run)
    report.table([{"unit": Link(name, pages.href[name]), "group": "/".join(pages.paths[name]), **_unit_row(u),
                   "alarms": alarms.get(name, 0)} for name, u in run.units.items()],
                 caption="Submodels: method, experiments, states, simulation and one-step-ahead fit on the "
                         "validation data's boundary signals", interactive=True)
    kinds: dict[tuple[str, tuple[str, ...], tuple[str, ...]], list[str]] = {}
    for name, u in run.units.items():
        sub = run.plant[name]
        kinds.setdefault((u.settings.method, tuple(sub.inputs), tuple(sub.outputs)), []).append(name)
    for (method, inputs, outputs), names in list(kinds.items())[:MAX_KINDS]:
        shown = names[:MAX_UNIT_FIGURES]
        models = {n: run.units[n].model for n in shown}
        what = f"{method} units ({', '.join(inputs)} -> {', '.join(outputs)})"
        report.figure(figures.bode(models), caption=f"Bode plots of the {what}: {', '.join(shown)} "
                                                    "(95 % bands from the parameter covariance where there is one)",
                      alt=f"Bode plots of the {what}")
        report.figure(figures.step_responses(models), caption=f"Step responses of the {what}",
                      alt=f"step responses of the {what}")
    if len(kinds) > MAX_KINDS:
        report.paragraph(f"Figures for the first {MAX_KINDS} of {len(kinds)} kinds of unit; every unit's page has "
                         "its own frequency responses.")
    # merges proper (ARX, with a consistency test) first, then pooled subspace/P4SID estimates
    merged = sorted((n for n, u in run.units.items() if len(u.individual) > 1),
                    key=lambda n: run.units[n].consistency is None)[:MAX_UNIT_FIGURES // 2]
    if merged:
        report.section("Merged and individual models", "Each experiment's estimate and the model used in the plant.")
        for name in merged:
            u = run.units[name]
            report.figure(figures.bode({**{f"{name} @ {e}": m for e, m in u.individual.items()},
                                        f"{name} (plant model)": u.model}),
                          caption=f"{name}: per-experiment estimates and the combined model", alt=f"merge of {name}")


def _uncertainty(report: Report, run: RunResult, pages: UnitPages) -> None:
    unc = run.uncertainty
    if unc is None:
        return
    if unc.method == "delta":
        how = (f"The parameter covariances of the {len(unc.uncertain_units)} uncertain units are propagated to "
               "first order (delta method: one sparse solve of the plant's signal equations per frequency).")
        what = "nominal gain and first-order standard deviation"
    else:
        how = (f"The units with a parameter covariance ({len(unc.uncertain_units)}) are drawn {unc.draws} times "
               f"and the plant reassembled; {100 * unc.stable_fraction:.1f} % of the draws are stable.")
        what = "Monte Carlo mean and standard deviation"
    report.section("Plant-wide model and its uncertainty", how)
    gain, std = np.asarray(unc.dcgain_mean), np.asarray(unc.dcgain_std)
    shown = np.flatnonzero(((std > 0) | (np.abs(gain) > 1e-12)).ravel())
    # the 40 largest |gain|, ties in channel order (a stable sort)
    top = shown[np.argsort(-np.abs(gain.ravel()[shown]), kind="stable")[:40]]
    rows = [{"input": unc.inputs[j], "output": unc.outputs[i], "DC gain": gain[i, j], "std": std[i, j]}
            for i, j in zip(*np.unravel_index(top, gain.shape))]
    report.table(rows, caption=f"Largest plant-wide DC gains ({what})")


def _reduction(report: Report, run: RunResult, pages: UnitPages) -> None:
    if not run.reductions:
        return
    report.section("Reduction of the parallel units",
                   "Each group is balanced with the diagonal blocks of the plant-wide Gramians and truncated "
                   "(seed Sec. 2.7); the other units keep their physical states.")
    report.table([{"group": r.group, "units on": ", ".join(r.units_on), "group states": r.states_group,
                   "order": r.order, "states full": r.states_full, "states reduced": r.states_reduced,
                   "Hinf error": r.hinf_error, "relative": r.relative_error, "stable": r.stable}
                  for r in run.reductions], caption="Every configuration of every group", interactive=True)
    settings = run.settings.reduction
    # A sigma plot costs an SVD of the plant-wide response per frequency (0.17 s at 400 x 600
    # channels): plants reduced through their port responses get two figures on a coarser grid.
    large = run.reductions[0].full is None
    groups_drawn, others_drawn = (1, 1) if large else (MAX_UNIT_FIGURES, MAX_UNIT_FIGURES)
    omega = np.logspace(-3, np.log10(np.pi / (run.identified.Ts or 1.0)), 30) if large else None

    def models(r: ConfigurationReduction) -> tuple[StateSpace, StateSpace]:
        return configuration_models(run.identified, r, settings.groups[r.group], settings.outputs)

    for group in list(settings.groups)[:groups_drawn]:
        configs = [r for r in run.reductions if r.group == group]
        full, reduced = models(configs[0])
        report.figure(figures.reduced_vs_full(full, {f"{group} all on, order {configs[0].order}": reduced}, omega),
                      caption=f"{group}: full and reduced plant, all units on", alt=f"reduction of {group}")
    first = next(iter(settings.groups))
    for r in [r for r in run.reductions if r.group == first][1 : 1 + others_drawn]:
        full, reduced = models(r)
        report.figure(figures.reduced_vs_full(full, {f"on: {', '.join(r.units_on)}": reduced}, omega),
                      caption=f"{first}: configuration with {', '.join(r.units_on)} on",
                      alt=f"reduction of {first} with {', '.join(r.units_on)}")


def _validation(report: Report, run: RunResult, pages: UnitPages) -> None:
    v = run.validation
    if v is None:
        return
    report.section("Validation", f"The identified plant simulated from the external inputs of {v.name!r} "
                                 f"(held out); median fit {v.median_fit:.2f} %.")
    report.table([{"output": k, "fit %": f} for k, f in v.fit.items()], caption="Fit per plant output (NRMSE)",
                 interactive=True)
    report.figure(figures.validation(v.time, v.measured, v.simulated, fits=v.fit), caption="Measured and simulated",
                  alt="validation")


def _monitoring(report: Report, run: RunResult, pages: UnitPages) -> None:
    m = run.monitoring
    if m is None:
        return
    alarms = m.result.alarms
    report.section("Fault detection", f"Per-unit residuals on {m.name!r}, requested false-alarm rate "
                                      f"{m.false_alarm_rate:g} per sample; {len(alarms)} alarms.")
    report.figure(figures.alarm_timeline(alarms, (float(m.time[0]), float(m.time[-1]))),
                  caption="Alarms by unit", alt="alarm timeline")
    report.table([{"time": float(m.time[d.alarm_index]), "diagnosis": d.best}
                  for d in m.result.diagnoses[:30]], caption="Diagnoses (first 30)")


def _provenance(report: Report, run: RunResult, pages: UnitPages) -> None:
    report.section("Provenance", "Where every number on this page comes from.")
    report.table([{"experiment": n, "samples": d.n_samples, "fingerprint": d.fingerprint()[:16]}
                  for n, d in run.experiments.items()], caption="Estimation data")
    used = sorted({u.settings.estimator for u in run.units.values()})
    report.table([{"estimator": name, "structure": ESTIMATORS[name].structure,
                   "options": ", ".join(f"{o.name}={o.default!r}" for o in ESTIMATORS[name].options.values()
                                        if not o.required)} for name in used],
                 caption="Estimators used (plantwise.identify.ESTIMATORS): structure and default options")
    report.table([{"package": p, "version": _version(p)} for p in _PACKAGES]
                 + [{"package": "python", "version": platform.python_version()}], caption="Software")
    report.table([{"step": k, "seconds": v} for k, v in run.timings.items()], caption="Timings")
    if run.store_url:
        report.paragraph(f"Models are stored in {run.store_url} (plantwise store ls --store ...).")


def _connections(run: RunResult, pages: UnitPages) -> dict[str, list[dict[str, Any]]]:
    """Per unit, one row per connected signal: its own signal, the other end, and a link when that is a unit."""
    rows: dict[str, list[dict[str, Any]]] = {n: [] for n in run.units}

    def other(node: str, signal: str) -> Any:
        unit = node[5:] if node.startswith("unit:") else None
        return Link(signal, Path(pages.href[unit]).name) if unit in pages.href else signal

    for a, b, src, dst in signal_edges(run.identified):
        if b[5:] in rows and b.startswith("unit:"):
            rows[b[5:]].append({"signal": dst, "direction": "in from", "other end": other(a, src)})
        if a[5:] in rows and a.startswith("unit:"):
            rows[a[5:]].append({"signal": src, "direction": "out to", "other end": other(b, dst)})
    return rows


def _merge_floor(u: Any) -> Any:
    """The floor of a merged unit (plantwise.combine.merge_floor), or None."""
    if u.consistency is None or len(u.individual) < 2 or not isinstance(u.model, PolynomialModel):
        return None
    try:
        return merge_floor(list(u.individual.values()), (u.model.na, list(u.model.nb), list(u.model.nk)))
    except PlantwiseError:
        return None


def _frequency_charts(page: Report, name: str, u: Any) -> None:
    models = {f"{name} (plant model)": u.model}
    if len(u.individual) > 1:
        models.update({f"@ {e}": m for e, m in u.individual.items()})
    floor = _merge_floor(u)
    if floor is not None:
        models["floor of the merge"] = floor
    w = figures.frequency_grid(list(models.values()), _BODE_POINTS)
    responses = {label: (m, m.freqresp(w)) for label, m in models.items()}
    for j, inp in enumerate(u.model.input_names):
        for i, out in enumerate(u.model.output_names):
            series = {}
            for label, (m, r) in responses.items():
                if inp not in m.input_names or out not in m.output_names:
                    continue
                io = (slice(None), m.output_names.index(out), m.input_names.index(inp))
                series[label] = (w, np.abs(r.response[io]))
                if r.covariance is not None and label != "floor of the merge":
                    lo, hi = r.magnitude_band(0.95)
                    series[f"{label}, 95 % upper"] = (w, hi[io])
                    series[f"{label}, 95 % lower"] = (w, np.maximum(lo[io], 1e-300))
            page.chart(line_chart(series, title=f"{inp} \u2192 {out}", xlabel="\u03c9 [rad/s]", ylabel="|G|",
                                  xlog=True, ylog=True),
                       caption=f"Magnitude of the frequency response {inp} -> {out}"
                               + (" with 95 % bands; the floor is what the experiments' models can give at best "
                                  "(the merge at their recorded spectra, infinitely long)" if floor is not None
                                  else " with 95 % bands where the model has a covariance"))


def _residual_section(page: Report, name: str, u: Any) -> None:
    """Residual tests of one unit (plantwise.identify.resid): verdicts, then the correlations with their bands."""
    outputs, inputs = u.model.output_names, u.model.input_names
    first = next(iter(u.residual_tests.values()))
    page.section("Residual tests", "Whiteness of the one-step prediction errors on each estimation experiment's "
                                   "boundary signals and their independence of the inputs (Ljung 1999, Sec. 16.6; "
                                   f"lags up to {first.lags[-1]}), each experiment at {100 * first.level:.4g} % so "
                                   "that the unit's verdict holds at 99 %.")
    rows = []
    for experiment, test in u.residual_tests.items():
        rows += [{"experiment": experiment, "test": f"whiteness of {y}",
                  "statistic": float(test.whiteness_statistic[i]), "p-value": float(test.whiteness_p[i]),
                  "passes": bool(test.white[i])}
                 for i, y in enumerate(outputs)]
        rows += [{"experiment": experiment, "test": f"{y} independent of {v}",
                  "statistic": float(test.independence_statistic[i, j]), "p-value": float(test.independence_p[i, j]),
                  "passes": bool(test.independent[i, j])}
                 for i, y in enumerate(outputs) for j, v in enumerate(inputs)]
    page.table(rows, caption=f"{name}: residual tests ({u.residual_verdict})")
    for experiment, test in u.residual_tests.items():
        lags = test.lags[1:].astype(float)
        band = np.full(lags.size, test.bound)
        for i, y in enumerate(outputs):
            page.chart(line_chart({"autocorrelation": (lags, test.autocorrelation[1:, i]), "upper bound": (lags, band),
                                   "lower bound": (lags, -band)},
                                  title=f"residual of {y}, {experiment}", xlabel="lag", ylabel="correlation"),
                       caption=f"Autocorrelation of the residual of {y} on {experiment} with its "
                               f"{100 * test.level:.4g} % band")


def _unit_page(run: RunResult, name: str, pages: UnitPages, connections: list[dict[str, Any]], alarms: int,
               back: str) -> Report:
    """The page of one unit: the figures of its table row and everything behind them."""
    u = run.units[name]
    where = "/".join(pages.paths[name]) or "top level"
    page = Report(f"{name}", subtitle=f"unit of {run.identified.name} ({where})")
    page.links([Link("back to the run report", back)])
    page.section("Identification")
    page.table([{"figure": k, "value": v} for k, v in {**_unit_row(u), "estimator": u.settings.estimator,
                                                       "alarms": alarms}.items()], caption="The unit at a glance")
    if len(u.comparison) > 1:
        page.table([{"model": label, "output": y, "simulation fit %": fits.get("simulation", {}).get(y),
                     "one-step fit %": fits.get("one-step", {}).get(y)}
                    for label, fits in u.comparison.items() for y in u.model.output_names],
                   caption="The plant model and each experiment's own estimate side by side: fit per output on "
                           "the validation data's boundary signals (plantwise.identify.compare)")
    else:
        page.table([{"output": y, "simulation fit %": u.fit.get(y), "one-step fit %": u.fit_one_step.get(y)}
                    for y in u.model.output_names], caption="Fit per output on the validation data's boundary signals")
    if u.consistency is not None:
        page.table([u.consistency], caption="Merging: chi-square test of the experiments' consistency")
    if u.residual_tests:
        _residual_section(page, name, u)
    page.section("Connections")
    page.table(connections, caption="Signals at the unit's boundary and the other end of each", interactive=True)
    page.section("Frequency response", "The plant model and, when several experiments were combined, "
                                       "each experiment's own estimate.")
    _frequency_charts(page, name, u)
    if u.singular_values is not None:
        sv = np.asarray(u.singular_values, dtype=float)
        page.section("Order")
        page.chart(line_chart({"singular values": (np.arange(1, sv.size + 1), sv)}, title=name, xlabel="index",
                              ylabel="singular value", ylog=True, marker=u.n_states + 0.5),
                   caption=f"Subspace singular values; order {u.n_states} chosen (dashed line)")
    if isinstance(u.model, PolynomialModel):
        page.section("Parameters")
        page.table(_parameter_rows(name, u.model), caption="Estimates with their standard deviations",
                   interactive=True)
    page.section("Settings")
    page.preformatted(json.dumps({"method": u.settings.method, **u.settings.options}, indent=2))
    return page


def _write_unit_pages(run: RunResult, folder: Path, pages: UnitPages, back: str) -> None:
    """One page per unit into ``folder``; pages of units no longer in the run are removed."""
    folder.mkdir(parents=True, exist_ok=True)
    connections = _connections(run, pages)
    alarms = _alarms(run)
    written = set()
    for name in run.units:
        path = folder / Path(pages.href[name]).name
        _unit_page(run, name, pages, connections[name], alarms.get(name, 0), back).write(path)
        written.add(path.name)
    for stale in folder.glob("*.html"):
        if stale.name not in written:
            stale.unlink()


def write_report(run: RunResult, path: str | Path, figures_dir: str | Path | None = None,
                 separator: str | None = "_") -> Path:
    """Write the run's report: the main page at ``path`` (atomically) and a page per unit beside it.

    Parameters
    ----------
    run : RunResult
        What the run produced.
    path : str or Path
        The main page; its folder must exist. The unit pages go into
        :data:`UNITS_DIR` beside it (pages of units no longer in the run are removed).
    figures_dir : str or Path, optional
        Also write every figure of the main page there as a PNG file.
    separator : str or None
        Units in no reduction group are boxed in the plant map by the part of
        their name before it (``h3_boiler2`` in ``h3``); None: only groups
        (:func:`plantwise.report.plant_map.unit_paths`).

    Returns
    -------
    Path
        ``path``.
    """
    target = Path(path)
    files = _file_names(list(run.units))
    pages = UnitPages(unit_paths(list(run.plant.submodels), run.settings.reduction.groups or None, separator),
                      {n: f"{UNITS_DIR}/{f}" for n, f in files.items()}, separator)
    report = Report(f"plantwise run: {run.identified.name}", subtitle=str(run.plant_file))
    for part in (_summary, _data_quality, _structure, _identification, _uncertainty, _reduction, _validation,
                 _monitoring, _provenance):
        part(report, run, pages)
    if target.parent.is_dir():
        _write_unit_pages(run, target.parent / UNITS_DIR, pages, f"../{target.name}")
    written = report.write(target)
    if figures_dir is not None:
        report.write_figures(figures_dir)
    return written
