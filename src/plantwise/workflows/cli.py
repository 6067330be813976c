"""Command line of the plant-wide workflow: run, demo, identify, merge, assemble, reduce, design, detect, report.

Each command reads a plant description (topology plus the workflow tables of
:mod:`plantwise.workflows.settings`) and CSV/Parquet data files with a column
per measured signal, writes models to a model store, and prints a table and,
as its last line, one JSON object with its headline figures. Errors of the
package print as one line (``error: ...``) with exit status 2; Ctrl-C stops
with status 130 and leaves the store and the run record consistent.
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import click
import numpy as np

from plantwise.errors import ClusterError, DataError, ModelError, PlantwiseError, StoreError, StructureError, located
from plantwise.models.polynomial import PolynomialModel

__all__ = ["COMMANDS", "run", "demo", "identify", "merge_models", "assemble_plant", "reduce", "design", "detect",
           "report"]


def _json(doc: dict[str, Any]) -> str:
    def default(value: Any) -> Any:
        if isinstance(value, np.generic):
            return value.item()
        if isinstance(value, np.ndarray):
            return value.tolist()
        return str(value)

    return json.dumps(doc, default=default)


@contextlib.contextmanager
def _dask(parallel: bool, scheduler: str | None) -> Iterator[Any]:
    """A Dask client for --parallel (a local cluster of processes) or --scheduler ADDRESS, else None."""
    if not parallel and scheduler is None:
        yield None
        return
    from plantwise._optional import import_optional

    distributed = import_optional("dask.distributed", "scale")
    try:
        if scheduler is not None:
            client = distributed.Client(scheduler, timeout="20s")
        else:
            cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                               dashboard_address=":0")
            client = distributed.Client(cluster)
    except (OSError, TimeoutError) as exc:
        where = f"the Dask scheduler at {scheduler}" if scheduler else "a local Dask cluster"
        raise ClusterError(f"cannot reach {where}: {str(exc).splitlines()[0]}") from None
    try:
        yield client
    finally:
        client.close()
        if scheduler is None:
            cluster.close()


def _check_store(store: str | None) -> None:
    """Refuse a store file whose folder cannot be written, before anything else is written."""
    if store is None or "://" in store:
        return
    from plantwise.workflows.run import check_writable

    check_writable(Path(store).resolve().parent, f"the model store {store}")


_DATA = click.argument("data", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path))
_PLANT = click.argument("plant_file", metavar="PLANT", type=click.Path(dir_okay=False, path_type=Path))
_STORE = click.option("--store", default="models.db", show_default=True,
                      help="Model store: an SQLite file or an SQLAlchemy URL.")
_PARALLEL = click.option("--parallel", is_flag=True, help="Run the heavy steps on a local Dask cluster.")
_SCHEDULER = click.option("--scheduler", default=None, metavar="ADDRESS",
                          help="Run the heavy steps on the Dask scheduler at ADDRESS (tcp://host:8786).")


def _workflow(plant_file: Path, data: Sequence[Path], validation: Path | None, monitor: Path | None, store: str,
              output: Path, parallel: bool, scheduler: str | None, progress: bool, write_report: bool) -> Any:
    from plantwise.workflows.run import run_workflow

    _check_store(store)
    with _dask(parallel, scheduler) as client:
        return run_workflow(plant_file, data, validation=validation, monitoring=monitor, store=store,
                            output_dir=output, client=client, progress=progress and sys.stderr.isatty(),
                            report=write_report,
                            echo=lambda line: click.echo(f"- {line}", err=True))


def _finish(result: Any, keys: Sequence[str] | None = None) -> None:
    click.echo(result.table())
    summary = result.summary()
    click.echo(_json({k: summary[k] for k in keys} if keys else summary))


_RUN_KEYS = ("submodels", "states_full", "configurations", "report", "median_fit", "min_fit", "alarms",
             "alarmed_units", "reused", "seconds")


@click.command("run")
@_PLANT
@_DATA
@click.option("--validation", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Held-out experiment for the plant-wide validation.")
@click.option("--monitor", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Later data segment for fault detection.")
@_STORE
@click.option("--output", type=click.Path(file_okay=False, path_type=Path), default=Path("plantwise-output"),
              show_default=True, help="Folder for report.html, summary.json and the run record.")
@_PARALLEL
@_SCHEDULER
@click.option("--progress/--no-progress", default=True, show_default=True,
              help="Progress bars (shown only when standard error is a terminal).")
@click.option("--no-report", is_flag=True, help="Skip the HTML report.")
def run(plant_file: Path, data: tuple[Path, ...], validation: Path | None, monitor: Path | None, store: str,
        output: Path, parallel: bool, scheduler: str | None, progress: bool, no_report: bool) -> None:
    """Identify, merge, assemble, reduce, validate and monitor the plant in PLANT from DATA files.

    \b
    Example:
      plantwise run plant.toml step_test.csv routine.csv \\
          --validation validation.csv --monitor monitoring.csv --store models.db --output out
    """
    _finish(_workflow(plant_file, data, validation, monitor, store, output, parallel, scheduler, progress,
                      not no_report), _RUN_KEYS)


@click.command("demo")
@click.option("--output", "output_dir", default=Path("demo-output"), show_default=True,
              type=click.Path(file_okay=False, path_type=Path), help="Folder for the data, store and report.")
@click.option("--houses", default=5, show_default=True, type=click.IntRange(1),
              help="Boiler houses (each: 3 boilers, a header and a pipe; 5 houses = 26 submodels).")
@click.option("--samples", default=3000, show_default=True, type=click.IntRange(min=300),
              help="Samples per estimation experiment.")
@click.option("--seed", default=0, show_default=True, type=int, help="Random seed of the plant and its data.")
@click.option("--quick", is_flag=True, help="A reduced run: 2 houses, 1500 samples.")
@click.option("--closed-loop", is_flag=True,
              help="Estimate from one record under pressure control (10 x samples), every unit by SSARX.")
@click.option("--historian", is_flag=True,
              help="Estimate from a historian export of routine closed-loop operation (10 x samples, at least "
                   "20000) with gaps, frozen sensors, outliers and quiet stretches, read through a [data] table.")
@_PARALLEL
@click.option("--progress/--no-progress", default=True, show_default=True,
              help="Progress bars (shown only when standard error is a terminal).")
def demo(output_dir: Path, houses: int, samples: int, seed: int, quick: bool, closed_loop: bool, historian: bool,
         parallel: bool, progress: bool) -> None:
    """Simulate the bundled steam network, then run the whole workflow on it and write the report.

    \b
    Example:
      plantwise demo --output demo-output
      plantwise demo --quick --output /tmp/demo
      plantwise demo --closed-loop --output demo-closed-loop
      plantwise demo --historian --houses 1 --output demo-historian
    """
    from plantwise.workflows.steam_network import write_demo

    if quick:
        houses, samples = min(houses, 2), min(samples, 1500)
    data_dir = output_dir / "data"
    click.echo(f"plantwise demo: {houses} boiler houses feeding a main header (seed Sec. 2.7), Ts = 1 s; "
               f"data in {data_dir}", err=True)
    paths = write_demo(data_dir, houses=houses, seed=seed, n_samples=samples, closed_loop=closed_loop,
                       historian=historian)
    estimation = ([paths["historian"]] if historian else [paths["closed_loop"]] if closed_loop
                  else [paths["step_test"], paths["routine"]])
    result = _workflow(paths["plant"], estimation, paths["validation"],
                       paths["monitoring"], str(output_dir / "models.db"), output_dir, parallel, None, progress, True)
    _finish(result, _RUN_KEYS)


@click.command("identify")
@_PLANT
@_DATA
@click.option("--unit", "units", multiple=True, help="Identify only this unit (repeatable); default: all.")
@click.option("--method", "methods", multiple=True,
              help="Identify only the units whose [identification] method is this (repeatable): a registered "
                   "estimator of plantwise.identify.ESTIMATORS, or subspace.")
@_STORE
@_PARALLEL
@_SCHEDULER
def identify(plant_file: Path, data: tuple[Path, ...], units: tuple[str, ...], methods: tuple[str, ...], store: str,
             parallel: bool, scheduler: str | None) -> None:
    """Identify units from their boundary signals in each DATA file and store the models.

    Each unit is identified per experiment as its [identification] entry says (any
    estimator of plantwise.identify.ESTIMATORS); the estimates are merged (ARX) or
    pooled (every other method) into the unit's model.

    \b
    Example:
      plantwise identify plant.toml step_test.csv routine.csv --store models.db
      plantwise identify plant.toml step_test.csv --unit h1_boiler1 --unit h1_boiler2
      plantwise identify plant.toml step_test.csv --method p4sid
    """
    from plantwise.plant import read_plant
    from plantwise.store import ModelStore
    from plantwise.workflows.run import store_unit, stored_versions, unit_key
    from plantwise.workflows.settings import methods as known_methods
    from plantwise.workflows.settings import read_settings
    from plantwise.workflows.steps import boundary_datasets, identify_unit, read_experiment, read_historian_experiment

    unknown_methods = [m for m in methods if m not in known_methods()]
    if unknown_methods:
        raise DataError(f"--method {unknown_methods} are not estimators; choose from {known_methods()}.")
    plant = read_plant(plant_file)
    settings = read_settings(plant_file, plant)
    unknown = [u for u in units if u not in settings.identification]
    if unknown:
        raise DataError(f"--unit {unknown} are not submodels to identify; they are {list(settings.identification)}.")
    experiments = [read_experiment(p, plant) if settings.data is None else
                   read_historian_experiment(p, plant, settings.data)[0] for p in data]
    _check_store(store)
    # Opened for writing once the units are identified: a failing identification writes nothing.
    is_file = "://" not in store
    models = ModelStore(store, read_only=True) if not is_file or Path(store).exists() else None
    chosen = [n for n in (list(units) or list(settings.identification))
              if not methods or settings.identification[n].method in methods]
    try:
        boundary = [boundary_datasets(plant, d, chosen) for d in experiments]
    except StructureError as exc:  # the description's fault: say which file
        raise located(exc, str(plant_file)) from exc
    local = {n: [per_unit[n] for per_unit in boundary] for n in chosen}
    keys = {n: unit_key(n, settings.identification[n], local[n]) for n in chosen}
    # As run does: a unit stored under the same key (settings and data fingerprints) is not identified again.
    reused = {} if models is None else {
        n: found[0] for n in chosen if (found := stored_versions(models, n, keys[n], [d.name for d in local[n]]))}
    todo = {n: data for n, data in local.items() if n not in reused}
    with _dask(parallel, scheduler) as client:
        if client is None:
            results = {n: identify_unit(n, settings.identification[n], local) for n, local in todo.items()}
        else:
            futures = {n: client.submit(identify_unit, n, settings.identification[n], local, pure=False)
                       for n, local in todo.items()}
            results = {n: f.result() for n, f in futures.items()}
    if models is not None:
        models.close()
    models = ModelStore(store)
    rows = {}
    click.echo(f"{'unit':<16} {'method':<9} {'experiments':>11} {'states':>6} {'merge p':>8}  stored")
    for name, version in reused.items():
        click.echo(f"{name:<16} {settings.identification[name].method:<9} {len(local[name]):>11} {'':>6} {'':>8}  "
                   f"v{version} (reused)")
        rows[name] = {"method": settings.identification[name].method, "version": version, "merge_p_value": None,
                      "reused": True}
    for name, result in results.items():
        store_unit(models, result, keys[name])
        p = None if result.consistency is None else result.consistency["p_value"]
        click.echo(f"{name:<16} {result.settings.method:<9} {len(result.individual):>11} {result.n_states:>6} "
                   f"{'' if p is None else f'{p:.3f}':>8}  v{result.store_version}")
        rows[name] = {"method": result.settings.method, "version": result.store_version, "merge_p_value": p,
                      "reused": False}
    click.echo(_json({"units": len(results) + len(reused), "reused": len(reused), "store": models.url,
                      "models": rows}))


@click.command("merge")
@click.argument("names", nargs=-1, required=True)
@click.option("--into", "target", required=True, help="Store the merged model under this name.")
@_STORE
@click.option("--strict", is_flag=True, help="Fail when the models disagree beyond their uncertainty.")
def merge_models(names: tuple[str, ...], target: str, store: str, strict: bool) -> None:
    """Merge stored ARX models of one unit (NAME or NAME:VERSION) into one, by equivalent data (seed Sec. 2.2).

    \b
    Example:
      plantwise merge h2_boiler1@step_test h2_boiler1@routine --into h2_boiler1 --store models.db
    """
    from plantwise.store import ModelStore
    from plantwise.workflows.steps import merge_estimates

    models = ModelStore(store, create=False)
    sources = []
    for item in names:
        name, _, version = item.partition(":")
        if version and not version.isdigit():
            raise DataError(f"{item!r}: give NAME or NAME:VERSION with an integer version.")
        sources.append(models.get(name, int(version) if version else None))
    merged, c = merge_estimates(sources)
    verdict = "consistent" if c["consistent"] else "NOT consistent: the merged covariance understates the error"
    if strict and not c["consistent"]:
        raise ModelError(f"the models disagree beyond their uncertainty (p = {c['p_value']:.3g}); nothing stored.")
    version = models.put(target, merged, note=f"merged from {', '.join(names)}")
    click.echo(f"merged {len(sources)} models into {target} v{version}: chi-square {c['statistic']:.4g} on "
               f"{c['dof']} degrees of freedom, p = {c['p_value']:.3g} ({verdict}); noise variance "
               f"{merged.noise_variance:.4g}")
    click.echo(_json({"name": target, "version": version, **c, "noise_variance": merged.noise_variance}))


def _stored_plant(plant_file: Path, store: str) -> tuple[Any, Any, dict[str, Any]]:
    """The plant with every unit to identify taken from the store (active, else latest version)."""
    from plantwise.plant import read_plant
    from plantwise.store import ModelStore
    from plantwise.workflows.settings import read_settings

    plant = read_plant(plant_file)
    settings = read_settings(plant_file, plant)
    models = ModelStore(store, read_only=True)
    missing = [n for n in settings.identification if n not in models.names()]
    if missing:
        raise StoreError(f"the store {models.url} has no model for {missing[:6]}; run plantwise identify first.")
    units = {n: models.get(n) for n in settings.identification}
    identified = plant.copy()
    for name, model in units.items():
        identified.replace_submodel(name, model)
    return identified, settings, units


@click.command("assemble")
@_PLANT
@_STORE
@click.option("--draws", default=200, show_default=True, type=click.IntRange(min=0),
              help="Monte Carlo draws of the uncertain units (0: none).")
@click.option("--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the assembled plant as a description (TOML + NPZ) here.")
def assemble_plant(plant_file: Path, store: str, draws: int, output: Path | None) -> None:
    """Assemble the plant-wide model from the stored unit models, with its uncertainty.

    \b
    Example:
      plantwise assemble plant.toml --store models.db --draws 200 --output identified.toml
    """
    from plantwise.plant import write_plant
    from plantwise.plant.cli import stability_text
    from plantwise.store import ModelStore
    from plantwise.workflows.steps import plant_uncertainty

    identified, _, _ = _stored_plant(plant_file, store)
    model = identified.global_model(sparse=False)
    click.echo(f"{identified.name}: {len(identified.submodels)} submodels, {model.n_states} states, "
               f"{model.n_inputs} inputs, {model.n_outputs} outputs; {stability_text(model)}")
    summary: dict[str, Any] = {"submodels": len(identified.submodels), "states_full": model.n_states}
    if draws > 1:
        unc = plant_uncertainty(identified, draws)
        k = np.unravel_index(np.argmax(np.abs(unc.dcgain_mean)), unc.dcgain_mean.shape)
        click.echo(f"{draws} draws of {len(unc.uncertain_units)} uncertain units: {100 * unc.stable_fraction:.1f} % "
                   f"stable; largest DC gain {unc.inputs[k[1]]} -> {unc.outputs[k[0]]}: "
                   f"{unc.dcgain_mean[k]:.5g} +- {unc.dcgain_std[k]:.2g}")
        summary.update(stable_fraction=unc.stable_fraction, dcgain_mean=unc.dcgain_mean, dcgain_std=unc.dcgain_std,
                       inputs=unc.inputs, outputs=unc.outputs)
    version = ModelStore(store).put(identified.name or plant_file.stem, identified, note="plantwise assemble")
    summary["store_version"] = version
    if output is not None:
        summary["files"] = [str(p) for p in write_plant(identified, output)]
    click.echo(_json(summary))


@click.command("reduce")
@_PLANT
@_STORE
@click.option("--order", type=click.IntRange(min=0), default=None, help="States per group (default: [reduction]).")
@click.option("--nominal", is_flag=True, help="Only the configuration with every unit on.")
def reduce(plant_file: Path, store: str, order: int | None, nominal: bool) -> None:
    """Reduce each [reduction] group of the stored plant in every on/off configuration (seed Sec. 2.7).

    \b
    Example:
      plantwise reduce plant.toml --store models.db --order 2
    """
    import dataclasses

    from plantwise.store import ModelStore
    from plantwise.workflows.run import store_reduction
    from plantwise.workflows.steps import reduce_groups

    identified, settings, _ = _stored_plant(plant_file, store)
    red = settings.reduction
    if not red.groups:
        raise DataError(f"{plant_file} has no [reduction.groups]; name the groups of parallel units to reduce.")
    red = dataclasses.replace(red, order=red.order if order is None else order,
                              configurations="nominal" if nominal else red.configurations)
    results = reduce_groups(identified, red)
    models = ModelStore(store)
    click.echo(f"{'group':<8} {'units on':<44} {'states':>11} {'Hinf error':>11} {'relative':>9}  stored")
    rows = []
    for r in results:
        version = store_reduction(models, r)
        click.echo(f"{r.group:<8} {', '.join(r.units_on):<44} {r.states_full:>4} -> {r.states_reduced:<4} "
                   f"{r.hinf_error:11.4g} {r.relative_error:9.4f}  v{version}")
        rows.append({"group": r.group, "units_on": r.units_on, "states_full": r.states_full,
                     "states_reduced": r.states_reduced, "hinf_error": r.hinf_error, "relative_error": r.relative_error})
    click.echo(_json({"configurations": len(results), "reductions": rows}))


@click.command("design")
@click.option("--unit", required=True, help="Stored ARX unit model to design an input for.")
@click.option("--input", "input_name", required=True, help="The input channel to excite.")
@_STORE
@click.option("--samples", default=2000, show_default=True, type=click.IntRange(min=10), help="Experiment length N.")
@click.option("--gamma", default=100.0, show_default=True, type=float,
              help="Accuracy gamma of the application set delta^T Q delta <= 1/gamma (seed eq. (11)); "
                   "a larger gamma needs more input power.")
@click.option("--lags", default=10, show_default=True, type=click.IntRange(min=0), help="FIR spectrum lags M.")
@click.option("--weight", "weight_scale", default=None, type=click.FloatRange(min=0, min_open=True),
              help="Application set delta^T (w I) delta <= 1/gamma on the parameters (default w = 1).")
@click.option("--seed", default=0, show_default=True, type=int)
@click.option("--output", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="CSV file for the designed input signal.")
def design(unit: str, input_name: str, store: str, samples: int, gamma: float, lags: int,
           weight_scale: float | None, seed: int, output: Path) -> None:
    """Least-power identification input for one input of a stored ARX unit (seed Sec. 2.10).

    \b
    Example:
      plantwise design --unit h2_boiler1 --input FF --store models.db --samples 2000 --output ff_input.csv
    """
    import pandas as pd

    from plantwise.design import FIRSpectrum, arx_information, design_input
    from plantwise.store import ModelStore
    from plantwise.workflows.run import check_writable

    check_writable(output.resolve().parent, f"the designed input {output}")
    model = ModelStore(store, read_only=True).get(unit)
    if not isinstance(model, PolynomialModel) or model.structure not in ("arx", "fir"):
        raise DataError(f"{unit} is a {type(model).__name__}; input design needs an ARX model.")
    if input_name not in model.input_names:
        raise DataError(f"{unit} has inputs {list(model.input_names)}; got --input {input_name!r}.")
    try:
        info = arx_information(model, input=input_name)
        weight = np.eye(info.n_params) if weight_scale is None else weight_scale * np.eye(info.n_params)
        result = design_input(info, FIRSpectrum(1, lags), samples, gamma, weight=weight).raise_for_status()
    except PlantwiseError as exc:
        raise located(exc, f"unit {unit!r}, input {input_name!r}") from exc
    u = result.spectrum.realize(samples, seed)
    output.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame({input_name: np.asarray(u).reshape(samples, -1)[:, 0]}).to_csv(output, index_label="sample")
    click.echo(f"{unit}.{input_name}: least input power {result.power:.5g} ({result.status}, {result.solver}); "
               f"{samples} samples written to {output}")
    click.echo(_json({"unit": unit, "input": input_name, "power": result.power, "status": result.status,
                      "output": str(output)}))


@click.command("detect")
@_PLANT
@click.argument("calibration", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("monitoring", type=click.Path(dir_okay=False, path_type=Path))
@_STORE
def detect(plant_file: Path, calibration: Path, monitoring: Path, store: str) -> None:
    """Fault detection on MONITORING with the stored models, calibrated on fault-free CALIBRATION data.

    \b
    Example:
      plantwise detect plant.toml routine.csv monitoring.csv --store models.db
    """
    from plantwise.workflows.steps import boundary_datasets, detect_faults, noise_model, read_experiment

    identified, settings, units = _stored_plant(plant_file, store)
    cal = read_experiment(calibration, identified)
    mon = read_experiment(monitoring, identified)
    local = boundary_datasets(identified, cal, list(units))
    noise = {n: noise_model(m, [local[n]]) for n, m in units.items()}
    result = detect_faults(identified, cal, mon, settings.detection, noise)
    alarms = result.result.alarms
    for d in result.result.diagnoses[:20]:
        click.echo(f"t = {mon.time[d.alarm_index]:8.1f} s  diagnosis {d.best}")
    click.echo(f"{len(alarms)} alarms on {mon.name!r}; units alarmed: {', '.join(result.alarmed_units()) or 'none'}")
    first = result.result.first_alarm
    click.echo(_json({"alarms": len(alarms), "alarmed_units": result.alarmed_units(),
                      "first_alarm_time": None if first is None else first.time,
                      "diagnoses": [d.best for d in result.result.diagnoses]}))


@click.command("report")
@_PLANT
@_DATA
@click.option("--validation", type=click.Path(dir_okay=False, path_type=Path), default=None)
@click.option("--monitor", type=click.Path(dir_okay=False, path_type=Path), default=None)
@_STORE
@click.option("--output", type=click.Path(file_okay=False, path_type=Path), default=Path("plantwise-output"),
              show_default=True)
@click.option("--screenshot", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Open the report in headless Chromium, check every figure loads, save a screenshot here.")
def report(plant_file: Path, data: tuple[Path, ...], validation: Path | None, monitor: Path | None, store: str,
           output: Path, screenshot: Path | None) -> None:
    """Write the HTML report of a run (stored unit models are reused when data and settings are unchanged).

    \b
    Example:
      plantwise report plant.toml step_test.csv routine.csv --validation validation.csv \\
          --monitor monitoring.csv --store models.db --output out --screenshot out/report.png
    """
    result = _workflow(plant_file, data, validation, monitor, store, output, False, None, False, True)
    summary = {"report": str(result.report), "reused": result.summary()["reused"]}
    if screenshot is not None:
        from plantwise.report.browser import render_check

        check = render_check(result.report, screenshot=screenshot)
        click.echo(f"{result.report}: {check.n_images} figures, {len(check.broken_images)} broken, "
                   f"{len(check.console_errors)} console errors; screenshot {check.screenshot}")
        summary.update(figures=check.n_images, broken=check.broken_images, console_errors=check.console_errors,
                       screenshot=str(check.screenshot))
        if not check.ok:
            raise click.ClickException("the report does not render cleanly.")
    else:
        click.echo(f"report written to {result.report}")
    click.echo(_json(summary))


COMMANDS = (run, demo, identify, merge_models, assemble_plant, reduce, design, detect, report)
