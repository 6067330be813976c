"""The HTML report of a plant-wide run (one self-contained page, :class:`plantwise.report.Report`)."""

from __future__ import annotations

import json
import platform
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from plantwise.identify import ESTIMATORS
from plantwise.models.polynomial import PolynomialModel
from plantwise.report import Report, figures

if TYPE_CHECKING:
    from plantwise.workflows.run import RunResult

__all__ = ["write_report", "MAX_UNIT_FIGURES"]

# Bode/step figures per unit kind: a plant of 50 units gets a readable report, the tables list every unit.
MAX_UNIT_FIGURES = 6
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


def _summary(report: Report, run: RunResult) -> None:
    s = run.summary()
    report.section("Summary", f"Plant description {run.plant_file.name}; estimation experiments "
                              f"{', '.join(run.experiments)}.")
    report.table([{"figure": k, "value": v if not isinstance(v, list) else ", ".join(v)}
                  for k, v in s.items() if k != "report"], caption="Headline figures")
    report.preformatted(run.table())


def _structure(report: Report, run: RunResult) -> None:
    report.section("Plant", "Submodels (boxes) and their connections (arrows); the groups of parallel units "
                            "that are reduced are framed.")
    report.figure(figures.plant_diagram(run.identified, groups=run.settings.reduction.groups or None),
                  caption=f"{run.identified.name}: {len(run.plant.submodels)} submodels",
                  alt="plant diagram")


def _identification(report: Report, run: RunResult) -> None:
    report.section("Identification", "Each unit is identified from the signals at its boundary in every "
                                     "estimation experiment; ARX estimates of several experiments are merged "
                                     "(seed Sec. 2.2), subspace and P4SID estimates use all experiments at once.")
    rows = []
    for name, u in run.units.items():
        rows.append({"unit": name, "method": u.settings.method, "experiments": len(u.individual),
                     "states": u.n_states, "simulation fit %": next(iter(u.fit.values()), np.nan),
                     "one-step fit %": next(iter(u.fit_one_step.values()), np.nan),
                     "merge p-value": None if u.consistency is None else u.consistency["p_value"],
                     "innovation std": None if u.noise is None else float(np.sqrt(u.noise[1][0, 0])),
                     "store version": u.store_version, "reused": u.reused})
    report.table(rows, caption="Submodels: method, experiments, states, simulation and one-step-ahead fit on the "
                               "validation data's boundary signals")
    params = [r for name, u in run.units.items() if isinstance(u.model, PolynomialModel)
              for r in _parameter_rows(name, u.model)]
    if params:
        report.table(params, caption="Parameters of the polynomial models with their standard deviations")
    kinds: dict[tuple[str, tuple[str, ...], tuple[str, ...]], list[str]] = {}
    for name, u in run.units.items():
        sub = run.plant[name]
        kinds.setdefault((u.settings.method, tuple(sub.inputs), tuple(sub.outputs)), []).append(name)
    for (method, inputs, outputs), names in kinds.items():
        shown = names[:MAX_UNIT_FIGURES]
        models = {n: run.units[n].model for n in shown}
        what = f"{method} units ({', '.join(inputs)} -> {', '.join(outputs)})"
        report.figure(figures.bode(models), caption=f"Bode plots of the {what}: {', '.join(shown)} "
                                                    "(95 % bands from the parameter covariance where there is one)",
                      alt=f"Bode plots of the {what}")
        report.figure(figures.step_responses(models), caption=f"Step responses of the {what}",
                      alt=f"step responses of the {what}")
    for name, u in run.units.items():
        if u.singular_values is not None:
            report.figure(figures.singular_values(u.singular_values, order=u.n_states, title=name),
                          caption=f"{name}: subspace singular values, order {u.n_states} chosen",
                          alt=f"singular values of {name}")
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


def _uncertainty(report: Report, run: RunResult) -> None:
    unc = run.uncertainty
    if unc is None:
        return
    report.section("Plant-wide model and its uncertainty",
                   f"The units with a parameter covariance ({len(unc.uncertain_units)}) are drawn {unc.draws} times "
                   f"and the plant reassembled; {100 * unc.stable_fraction:.1f} % of the draws are stable.")
    rows = []
    for i, z in enumerate(unc.outputs):
        for j, w in enumerate(unc.inputs):
            if unc.dcgain_std[i, j] > 0 or abs(unc.dcgain_mean[i, j]) > 1e-12:
                rows.append({"input": w, "output": z, "DC gain": unc.dcgain_mean[i, j], "std": unc.dcgain_std[i, j]})
    rows.sort(key=lambda r: -abs(r["DC gain"]))
    report.table(rows[:40], caption="Largest plant-wide DC gains (Monte Carlo mean and standard deviation)")


def _reduction(report: Report, run: RunResult) -> None:
    if not run.reductions:
        return
    report.section("Reduction of the parallel units",
                   "Each group is balanced with the diagonal blocks of the plant-wide Gramians and truncated "
                   "(seed Sec. 2.7); the other units keep their physical states.")
    report.table([{"group": r.group, "units on": ", ".join(r.units_on), "group states": r.states_group,
                   "order": r.order, "states full": r.states_full, "states reduced": r.states_reduced,
                   "Hinf error": r.hinf_error, "relative": r.relative_error, "stable": r.stable}
                  for r in run.reductions], caption="Every configuration of every group")
    for group in run.settings.reduction.groups:
        configs = [r for r in run.reductions if r.group == group]
        full = configs[0]
        report.figure(figures.reduced_vs_full(full.full, {f"{group} all on, order {full.order}": full.reduced}),
                      caption=f"{group}: full and reduced plant, all units on", alt=f"reduction of {group}")
    first = next(iter(run.settings.reduction.groups))
    for r in [r for r in run.reductions if r.group == first][1:]:
        report.figure(figures.reduced_vs_full(r.full, {f"on: {', '.join(r.units_on)}": r.reduced}),
                      caption=f"{first}: configuration with {', '.join(r.units_on)} on",
                      alt=f"reduction of {first} with {', '.join(r.units_on)}")


def _validation(report: Report, run: RunResult) -> None:
    v = run.validation
    if v is None:
        return
    report.section("Validation", f"The identified plant simulated from the external inputs of {v.name!r} "
                                 f"(held out); median fit {v.median_fit:.2f} %.")
    report.table([{"output": k, "fit %": f} for k, f in v.fit.items()], caption="Fit per plant output (NRMSE)")
    report.figure(figures.validation(v.time, v.measured, v.simulated, fits=v.fit), caption="Measured and simulated",
                  alt="validation")


def _monitoring(report: Report, run: RunResult) -> None:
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


def _provenance(report: Report, run: RunResult) -> None:
    report.section("Provenance", "Where every number on this page comes from.")
    report.table([{"experiment": n, "samples": d.n_samples, "fingerprint": d.fingerprint()[:16]}
                  for n, d in run.experiments.items()], caption="Estimation data")
    report.table([{"unit": n, "method": u.settings.method, "settings": json.dumps(u.settings.options),
                   "store version": u.store_version} for n, u in run.units.items()], caption="Settings per unit")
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


def write_report(run: RunResult, path: str | Path, figures_dir: str | Path | None = None) -> Path:
    """Write the run's report page to ``path`` (atomically) and return the path.

    With ``figures_dir`` every figure of the page is also written there as a PNG file.
    """
    report = Report(f"plantwise run: {run.identified.name}", subtitle=str(run.plant_file))
    for part in (_summary, _structure, _identification, _uncertainty, _reduction, _validation, _monitoring,
                 _provenance):
        part(report, run)
    written = report.write(path)
    if figures_dir is not None:
        report.write_figures(figures_dir)
    return written
