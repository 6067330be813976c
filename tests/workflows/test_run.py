"""run_workflow: its summary, reuse of stored units, what a change re-identifies, Ctrl-C safety, Dask."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest

import plantwise.workflows.run as run_module
from plantwise.models import StateSpace
from plantwise.store import ModelStore
from plantwise.workflows.run import run_workflow
from plantwise.workflows.steam_network import write_demo
from support.workflow_demo import copy_demo


def _run(paths, folder, **options):
    return run_workflow(paths["plant"], [paths["step_test"], paths["routine"]], validation=paths["validation"],
                        monitoring=paths["monitoring"], store=folder / "models.db", output_dir=folder / "out",
                        report=False, **options)


def _assert_same_model(a, b, exact=True):
    if isinstance(a, StateSpace):
        assert isinstance(b, StateSpace)
        for m in ("A", "B", "C", "D"):
            x, y = np.asarray(getattr(a, m)), np.asarray(getattr(b, m))
            if exact:
                np.testing.assert_array_equal(x, y)
            else:
                np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * max(1.0, np.abs(x).max()))
    else:
        assert type(a) is type(b)
        if exact:
            np.testing.assert_array_equal(a.parameters, b.parameters)
            np.testing.assert_array_equal(a.covariance, b.covariance)
        else:
            np.testing.assert_allclose(a.parameters, b.parameters, rtol=0, atol=1e-12 * np.abs(a.parameters).max())


@pytest.fixture
def fast_demo(demo2, tmp_path):
    """A private copy of the two-house demo without Monte Carlo draws and with nominal reduction only."""
    paths = copy_demo(demo2, tmp_path / "data")
    text = paths["plant"].read_text(encoding="utf-8")
    text = text.replace("draws = 200", "draws = 0").replace('configurations = "all"', 'configurations = "nominal"')
    paths["plant"].write_text(text, encoding="utf-8")
    return paths


def test_summary_agrees_with_the_parts(run2):
    s = run2.summary()
    assert s["submodels"] == 11 and s["identified"] == 11 and s["reused"] == 0
    assert s["states_full"] == run2.identified.global_model().n_states == 17
    assert s["configurations"] == len(run2.reductions) == 14
    assert s["median_fit"] == pytest.approx(float(np.median(list(run2.validation.fit.values()))), abs=1e-12)
    assert s["min_fit"] == min(run2.validation.fit.values())
    assert s["alarms"] == len(run2.monitoring.result.alarms)
    assert s["alarmed_units"][0] == "h2_boiler3"
    nominal = [r for r in run2.reductions if len(r.units_on) == 3]
    assert s["states_reduced"] == nominal[0].states_reduced == 17 - 6 + 2
    assert s["max_relative_reduction_error"] == max(r.relative_error for r in run2.reductions)
    assert s["report"] is None and not (run2.output_dir / "report.html").exists()
    written = json.loads((run2.output_dir / "summary.json").read_text())
    assert {k: written[k] for k in s} == json.loads(json.dumps(s))
    assert len(run2.table().splitlines()) == 1 + 11 + 2 + 14 + 2 + 1


def test_every_unit_is_tested_on_each_estimation_experiment_and_the_exact_structures_pass(run2):
    # The demo's units are ARX with white equation noise: the ARX units are in their model class,
    # so their one-step errors on the estimation experiments are white and independent of past
    # inputs. Each experiment is tested at 99.5 % (two experiments), the unit at 99 %. (The
    # subspace and P4SID units carry a noise model fitted to their output error, which need not
    # whiten it: two of the five fail here, at p = 0.004 and 0.0006.)
    for name, u in run2.units.items():
        assert set(u.residual_tests) == set(u.individual), name
        assert all(t.level == pytest.approx(0.995) for t in u.residual_tests.values())
    verdicts = [u.residual_verdict for u in run2.units.values()]
    assert all(u.residual_verdict == "pass" for u in run2.units.values() if u.settings.method == "arx"), verdicts
    table = run2.table().splitlines()
    failed = sum(("not white" in line) or ("correlated" in line) for line in table[1:12])
    assert "residuals" in table[0] and failed == 11 - verdicts.count("pass")


def test_each_units_page_compares_its_plant_model_with_each_experiments_estimate(run2, demo2):
    from plantwise.identify import compare
    from plantwise.workflows.steps import boundary_datasets, read_experiment

    validation = read_experiment(demo2["validation"], run2.identified)
    local = boundary_datasets(run2.identified, validation, list(run2.units))
    for name, u in run2.units.items():
        assert u.comparison["plant model"]["simulation"] == u.fit
        assert set(u.comparison) == {"plant model", *(f"@ {e}" for e in u.individual)}
        for experiment, model in u.individual.items():
            expected = compare(model, local[name])["model"]
            got = [u.comparison[f"@ {experiment}"]["simulation"][o] for o in local[name].output_names]
            np.testing.assert_allclose(got, expected, rtol=1e-12)


def test_an_under_modelled_unit_fails_its_residual_tests():
    from plantwise.data import IOData
    from plantwise.models import ARX
    from plantwise.workflows.steps import noise_model, residual_tests

    rng = np.random.default_rng(0)
    true = ARX(a=[1.0, -1.5, 0.7], b=[[0.0, 1.0, 0.5]], Ts=1.0, noise_variance=0.01)
    u = rng.standard_normal((3000, 1))
    data = IOData(true.simulate(u, e=0.1 * rng.standard_normal(3000)), u, name="step_test")
    from plantwise.identify import arx

    low = arx(data, (1, [1], [1])).model
    tests = residual_tests(low, noise_model(low, [data]), [data], ["step_test"])
    assert not tests["step_test"].white[0]


def test_every_reduced_configuration_is_stored_with_its_error(run2):
    store = ModelStore(run2.output_dir.parent / "models.db", create=False)
    for r in run2.reductions:
        name = f"{r.group}[{'+'.join(r.units_on)}] order {r.order}"
        _assert_same_model(store.get(name), r.reduced, exact=False)
        assert f"H-inf error {r.hinf_error:.4g}" in store.versions(name)[-1].note


def test_rerun_reuses_every_stored_unit_with_identical_parameters(run2, demo2):
    folder = run2.output_dir.parent
    again = _run(demo2, folder)
    assert again.summary()["reused"] == again.summary()["identified"] == 11
    for name, unit in again.units.items():
        assert unit.reused and unit.store_version == run2.units[name].store_version
        _assert_same_model(unit.model, run2.units[name].model)
        assert list(unit.individual) == list(run2.units[name].individual)
        assert unit.consistency == run2.units[name].consistency
        np.testing.assert_array_equal(unit.noise[0], run2.units[name].noise[0])
    assert again.validation.fit == run2.validation.fit


def test_changing_one_units_settings_reidentifies_only_that_unit(fast_demo, tmp_path):
    first = _run(fast_demo, tmp_path)
    text = fast_demo["plant"].read_text(encoding="utf-8")
    main = '[identification.main]\nmethod = "arx"\n'
    edited = text.replace(main + "na = 1", main + "na = 2")
    assert edited != text
    fast_demo["plant"].write_text(edited, encoding="utf-8")
    second = _run(fast_demo, tmp_path)
    assert [n for n, u in second.units.items() if not u.reused] == ["main"]
    assert second.units["main"].model.na == 2 and second.units["main"].store_version == 2
    for name, unit in second.units.items():
        if name != "main":
            _assert_same_model(unit.model, first.units[name].model)


def test_changing_one_data_file_reidentifies_every_unit(fast_demo, tmp_path):
    _run(fast_demo, tmp_path)
    other = write_demo(tmp_path / "seed1", houses=2, seed=1, n_samples=1500)
    shutil.copy(other["routine"], fast_demo["routine"])  # another routine segment, same name
    second = _run(fast_demo, tmp_path)
    assert second.summary()["reused"] == 0
    assert {u.store_version for u in second.units.values()} == {2}


def test_a_change_in_one_signal_reidentifies_only_the_units_that_see_it(fast_demo, tmp_path):
    _run(fast_demo, tmp_path)
    frame = pd.read_csv(fast_demo["routine"])
    frame.loc[10, "SD"] += 1e-3  # one sample of the demand, an input of main alone (main.SD = SD + 300 main.p)
    frame.to_csv(fast_demo["routine"], index=False)
    second = _run(fast_demo, tmp_path)
    assert [n for n, u in second.units.items() if not u.reused] == ["main"]


def test_interrupted_run_keeps_exactly_the_finished_units_and_the_next_run_reuses_them(fast_demo, tmp_path,
                                                                                       monkeypatch):
    finished = 4
    calls = []
    real = run_module.identify_unit

    def interrupting(name, *args, **kwargs):
        calls.append(name)
        if len(calls) == finished + 1:
            raise KeyboardInterrupt
        return real(name, *args, **kwargs)

    monkeypatch.setattr(run_module, "identify_unit", interrupting)
    with pytest.raises(KeyboardInterrupt):
        run_workflow(fast_demo["plant"], [fast_demo["step_test"], fast_demo["routine"]],
                     validation=fast_demo["validation"], monitoring=fast_demo["monitoring"],
                     store=tmp_path / "models.db", output_dir=tmp_path / "out", report=True)
    done = calls[:finished]
    store = ModelStore(tmp_path / "models.db", create=False)
    assert sorted(store.names()) == sorted([*done, *(f"{u}@{e}" for u in done for e in ("step_test", "routine"))])
    for name in store.names():
        store.get(name)
    record = json.loads((tmp_path / "out" / "run.json").read_text())
    assert record["version"] == 2 and list(record["units"]) == done
    assert not (tmp_path / "out" / "report.html").exists() and not (tmp_path / "out" / "summary.json").exists()
    assert not list((tmp_path / "out").glob(".*tmp"))

    monkeypatch.setattr(run_module, "identify_unit", real)
    again = _run(fast_demo, tmp_path)
    assert [n for n, u in again.units.items() if u.reused] == done
    assert again.summary()["reused"] == finished


def test_dask_workers_identify_and_reduce_the_same_as_the_serial_run(run2, demo2, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        parallel = run_workflow(demo2["plant"], [demo2["step_test"], demo2["routine"]], store=None,
                                output_dir=tmp_path / "out", client=client, report=False)
    assert list(parallel.units) == list(run2.units)
    for name, unit in parallel.units.items():
        assert not unit.reused
        _assert_same_model(unit.model, run2.units[name].model, exact=False)
        for exp, model in unit.individual.items():
            _assert_same_model(model, run2.units[name].individual[exp], exact=False)
    assert [(r.group, r.units_on) for r in parallel.reductions] == [(r.group, r.units_on) for r in run2.reductions]
    for mine, serial in zip(parallel.reductions, run2.reductions):
        _assert_same_model(mine.reduced, serial.reduced, exact=False)
        assert mine.hinf_error == pytest.approx(serial.hinf_error, rel=1e-9, abs=1e-12)


def test_run_after_identify_reuses_its_stored_units_and_recomputes_their_figures(fast_demo, tmp_path):
    from plantwise.plant import read_plant
    from plantwise.workflows.run import store_unit, unit_key
    from plantwise.workflows.settings import read_settings
    from plantwise.workflows.steps import boundary_data, identify_unit, read_experiment

    plant = read_plant(fast_demo["plant"])
    settings = read_settings(fast_demo["plant"], plant)
    data = [read_experiment(fast_demo[e], plant) for e in ("step_test", "routine")]
    store = ModelStore(tmp_path / "models.db")
    direct = {}
    for name, s in settings.identification.items():  # what `plantwise identify` does
        local = [boundary_data(plant, d, name) for d in data]
        direct[name] = identify_unit(name, s, local)
        store_unit(store, direct[name], unit_key(name, s, local))
    result = _run(fast_demo, tmp_path)
    assert result.summary()["reused"] == 11
    for name, unit in result.units.items():
        assert unit.store_version == 1
        _assert_same_model(unit.model, direct[name].model)
        assert unit.consistency == direct[name].consistency
        np.testing.assert_allclose(unit.noise[1], direct[name].noise[1], rtol=1e-12)
    record = json.loads((tmp_path / "out" / "run.json").read_text())
    assert set(record["units"]) == set(result.units)  # the next run takes them from the record
    assert sorted(ModelStore(tmp_path / "models.db").names()).count("main") == 1
    assert [v.version for v in ModelStore(tmp_path / "models.db").versions("main")] == [1]


def test_unknown_calibration_experiment_is_refused_before_anything_is_written(fast_demo, tmp_path):
    from plantwise.errors import DataError

    text = fast_demo["plant"].read_text(encoding="utf-8")
    fast_demo["plant"].write_text(text.replace('calibration = "routine"', 'calibration = "quiet_night"'),
                                  encoding="utf-8")
    with pytest.raises(DataError, match="detection.calibration = 'quiet_night'"):
        _run(fast_demo, tmp_path)
    assert not (tmp_path / "models.db").exists() and not (tmp_path / "out").exists()


def test_a_damaged_stored_model_is_reported_and_its_unit_identified_again(fast_demo, tmp_path):
    import sqlite3

    from plantwise.errors import PlantwiseWarning

    first = _run(fast_demo, tmp_path)
    version = first.units["main"].store_version
    with sqlite3.connect(tmp_path / "models.db") as conn:
        conn.execute("UPDATE plantwise_models SET document = '{\"structure\": ' WHERE name = 'main' AND version = ?",
                     (version,))
    conn.close()
    with pytest.warns(PlantwiseWarning, match="unit 'main': its stored models could not be read back .* damaged"):
        second = _run(fast_demo, tmp_path)
    assert [n for n, u in second.units.items() if not u.reused] == ["main"]
    assert second.units["main"].store_version == version + 1
