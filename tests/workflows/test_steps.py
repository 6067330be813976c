"""The workflow steps against independent computations: boundary signals, merging, validation, reduction,
plant uncertainty and fault detection."""

from __future__ import annotations

import importlib

import numpy as np
import pandas as pd
import pytest
from scipy import signal, stats

from plantwise.combine import propagate
from plantwise.data import IOData
from plantwise.errors import DataError, ExcitationError, ModelError
from plantwise.plant import read_plant
from plantwise.workflows.settings import UnitSettings
from plantwise.workflows.steps import (
    assemble,
    boundary_data,
    boundary_datasets,
    identify_unit,
    plant_uncertainty,
    read_experiment,
)

sn = importlib.import_module("plantwise.workflows.steam_network")  # the package exports a function of that name

BOILER_ARX = UnitSettings("arx", {"na": 2, "nb": [2, 3], "nk": [1, 0]})
FIRST_ORDER_ARX = UnitSettings("arx", {"na": 1, "nb": [1, 1], "nk": [1, 1]})


@pytest.fixture(scope="module")
def plant2(demo2):
    return read_plant(demo2["plant"])


@pytest.fixture(scope="module")
def experiments2(demo2, plant2):
    return [read_experiment(demo2[e], plant2) for e in ("step_test", "routine")]


def test_boundary_inputs_are_the_connections_applied_to_the_recorded_columns(demo2, plant2, experiments2):
    frame = pd.read_csv(demo2["step_test"])
    data = experiments2[0]
    header = boundary_data(plant2, data, "h1_header")
    assert header.input_names == ("SF", "F") and header.output_names == ("p",)
    np.testing.assert_array_equal(header.u[:, 0], frame[[f"h1_boiler{b}.SF" for b in (1, 2, 3)]].sum(axis=1))
    np.testing.assert_array_equal(header.u[:, 1], frame["h1_pipe.F"])
    np.testing.assert_array_equal(header.y[:, 0], frame["h1_header.p"])
    main = boundary_data(plant2, data, "main")
    np.testing.assert_allclose(main.u[:, 0], frame["h1_pipe.F"] + frame["h2_pipe.F"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(main.u[:, 1], frame["SD"] + 300.0 * frame["main.p"], rtol=0, atol=1e-12)
    boiler = boundary_data(plant2, data, "h2_boiler3")
    np.testing.assert_array_equal(boiler.u, frame[["FF_h2b3", "h2_header.p"]].to_numpy())
    pipe = boundary_data(plant2, data, "h2_pipe")
    np.testing.assert_array_equal(pipe.u, frame[["h2_header.p", "main.p"]].to_numpy())


def test_boundary_data_of_all_units_at_once_equal_those_of_each_unit(plant2, experiments2):
    data = experiments2[1]
    every = boundary_datasets(plant2, data)
    assert list(every) == list(plant2.submodels)
    for name, local in every.items():
        one = boundary_data(plant2, data, name)
        assert (local.input_names, local.output_names) == (one.input_names, one.output_names)
        np.testing.assert_array_equal(local.u, one.u)
        np.testing.assert_array_equal(local.y, one.y)


def test_a_missing_signal_names_the_unit_that_needs_it(plant2, experiments2):
    data = experiments2[0]
    keep = [k for k, n in enumerate(data.output_names) if n != "h2_header.p"]
    cut = IOData(data.y[:, keep], data.u, Ts=data.Ts, input_names=data.input_names,
                 output_names=[data.output_names[k] for k in keep], name="cut")
    with pytest.raises(DataError, match=r"unit 'h2_boiler1': experiment 'cut' lacks signals \['h2_header.p'\]"):
        boundary_datasets(plant2, cut, ["h1_boiler1", "h2_boiler1"])


def test_an_estimation_error_names_the_unit_and_the_experiment(plant2, experiments2):
    local = boundary_data(plant2, experiments2[0], "h1_header")
    flat = IOData(local.y, np.column_stack([local.u[:, 0], local.u[:, 0]]), Ts=local.Ts,
                  input_names=local.input_names, output_names=local.output_names, name="step_test")
    with pytest.raises(ExcitationError, match=r"^unit 'h1_header' \(arx\), experiment 'step_test': the regressor"):
        identify_unit("h1_header", FIRST_ORDER_ARX, [flat])


@pytest.mark.parametrize(("unit", "settings"), [("h2_boiler1", BOILER_ARX), ("h1_header", FIRST_ORDER_ARX),
                                                ("main", FIRST_ORDER_ARX)])
def test_merged_arx_is_the_inverse_covariance_weighted_mean(plant2, experiments2, unit, settings):
    local = [boundary_data(plant2, d, unit) for d in experiments2]
    result = identify_unit(unit, settings, local)
    assert list(result.individual) == ["step_test", "routine"]
    P = [m.covariance for m in result.individual.values()]
    info = [np.linalg.inv(p) for p in P]
    cov = np.linalg.inv(sum(info))
    theta = cov @ sum(i @ m.parameters for i, m in zip(info, result.individual.values()))
    scale = np.abs(theta).max()
    np.testing.assert_allclose(result.model.parameters, theta, rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose(result.model.covariance, cov, rtol=1e-6, atol=1e-12 * np.abs(cov).max())
    true = sn._units(sn.network_spec(2, 0))[unit]
    assert (true.na, true.nb, true.nk) == (result.model.na, result.model.nb, result.model.nk)
    z = (result.model.parameters - true.parameters) / result.model.std
    assert np.all(np.abs(z) < 4.0), z
    assert 0 <= result.consistency["p_value"] <= 1


def test_validation_fits_equal_an_independent_simulation(run2, demo2):
    model = run2.identified.global_model(sparse=False)
    frame = pd.read_csv(demo2["validation"])
    w = frame[list(model.input_names)].to_numpy()
    _, z, _ = signal.dlsim((np.asarray(model.A), np.asarray(model.B), np.asarray(model.C), np.asarray(model.D),
                            1.0), w)
    assert set(run2.validation.fit) == set(run2.plant.outputs)
    for k, name in enumerate(model.output_names):
        (source,) = [c.source for c in run2.plant.outputs[name]]
        y = frame[source].to_numpy()
        nrmse = 100 * (1 - np.linalg.norm(y - z[:, k]) / np.linalg.norm(y - y.mean()))
        assert run2.validation.fit[name] == pytest.approx(nrmse, abs=1e-8), name
    assert run2.validation.median_fit == pytest.approx(np.median(list(run2.validation.fit.values())))


def test_one_step_fits_of_arx_units_equal_their_own_predictor(run2, demo2):
    # The unit fit uses the innovations form (A - K C) in the plant's realization; ARX.compare(horizon=1)
    # predicts with the difference equation directly, an independent implementation.
    plant = run2.plant
    validation = read_experiment(demo2["validation"], plant)
    arx_units = [n for n, u in run2.units.items() if u.settings.method == "arx"]
    assert arx_units
    for name in arx_units:
        local = boundary_data(plant, validation, name)
        expected = run2.units[name].model.compare(local, horizon=1)
        (got,) = run2.units[name].fit_one_step.values()
        assert got == pytest.approx(expected, abs=1e-6), name


def _peak_sigma(sys, omega) -> float:
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    z = np.exp(1j * omega)[:, None, None]
    H = C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, np.broadcast_to(B, (omega.size, *B.shape))) + D
    return float(np.linalg.svd(H, compute_uv=False)[:, 0].max())


def test_reduction_errors_are_the_peak_gain_of_the_error_system(run2):
    reductions = run2.reductions
    assert len(reductions) == 2 * 7  # two groups of three boilers: 7 on/off configurations each
    omega = np.unique(np.r_[0.0, np.logspace(-5, np.log10(np.pi), 3000), np.linspace(0, np.pi, 3000)])
    for r in reductions:
        assert r.states_full == r.full.n_states and r.states_reduced == r.reduced.n_states
        assert r.reduced.n_states == r.full.n_states - r.states_group + r.order
        error = r.full - r.reduced
        peak = _peak_sigma(error, omega)
        # the grid peak cannot exceed the H-infinity norm and, on 6000 points, misses it by < 2 %
        assert peak <= r.hinf_error * (1 + 1e-6) + 1e-12, (r.units_on, peak, r.hinf_error)
        if len(r.units_on) == 1:  # one boiler of 2 states kept at order 2: nothing is truncated
            assert r.order == r.states_group == 2
            assert r.hinf_error < 1e-8 * r.hinf_full
        else:
            assert peak >= 0.98 * r.hinf_error, (r.units_on, peak, r.hinf_error)
        assert r.hinf_full == pytest.approx(_peak_sigma(r.full, omega), rel=0.02)


@pytest.fixture(scope="module")
def arx_plant1(demo1):
    """The one-house plant with every unit identified as ARX of its true structure (so propagate applies)."""
    plant = read_plant(demo1["plant"])
    data = [read_experiment(demo1[e], plant) for e in ("step_test", "routine")]
    units = {name: identify_unit(name, BOILER_ARX if "boiler" in name else FIRST_ORDER_ARX,
                                 [boundary_data(plant, d, name) for d in data]) for name in plant.submodels}
    return assemble(plant, units)


@pytest.fixture(scope="module")
def spread1(arx_plant1):
    draws = 600
    return plant_uncertainty(arx_plant1, draws=draws, rng=1), propagate(arx_plant1)


CHANNELS = [("FF_h1b1", "h1_boiler1_SF"), ("FF_h1b2", "main_p"), ("SD", "h1_pipe_F")]


def _ratio_moments(tf, z: float) -> tuple[float, float]:
    """First-order mean and std of N(z)/D(z) from the exact coefficient mean and covariance (real z)."""
    j = np.r_[z ** -np.arange(tf.num.size), np.zeros(tf.den.size)]
    k = np.r_[np.zeros(tf.num.size), z ** -np.arange(tf.den.size)]
    n, d = j @ np.r_[tf.num, tf.den], k @ np.r_[tf.num, tf.den]
    grad = j / d - k * n / d**2
    return n / d, float(np.sqrt(grad @ tf.covariance @ grad))


def test_monte_carlo_spread_matches_exact_propagation_at_the_nyquist_frequency(spread1):
    mc, exact = spread1
    assert mc.stable_fraction == 1.0 and len(mc.uncertain_units) == 6
    assert mc.omega[-1] == pytest.approx(np.pi)
    for w, z in CHANNELS:
        i, j = mc.outputs.index(z), mc.inputs.index(w)
        h = mc.response[:, -1, i, j]  # H(e^{i pi}) = H(-1), real
        assert np.max(np.abs(h.imag)) < 1e-9 * np.max(np.abs(h.real))
        mean, std = _ratio_moments(exact.proper[(w, z)], -1.0)
        draws = h.size
        # sample std of n near-Gaussian draws: standard error std / sqrt(2 (n - 1)); 4 of them (two-sided 6e-5
        # per channel) plus 2 % for the first-order (delta-method) variance of the ratio
        assert abs(np.std(h.real, ddof=1) - std) < 4 * std / np.sqrt(2 * (draws - 1)) + 0.02 * std, (w, z)
        assert abs(np.mean(h.real) - mean) < 4 * std / np.sqrt(draws) + 0.01 * abs(mean), (w, z)


def test_monte_carlo_dc_gain_spread_matches_exact_propagation(spread1):
    # D(1) ~ 1.6e-7 against coefficients up to 53 on FF_h1b1 -> h1_boiler1_SF: the moments of N(1), D(1)
    # must be taken of the polynomials evaluated at z = 1 (summing the coefficient covariance gave a std
    # of ~130 against the Monte Carlo 0.46). PlantwiseWarning is an error here: no "lost digits" warning.
    mc, exact = spread1
    for w, z in CHANNELS:
        i, j = mc.outputs.index(z), mc.inputs.index(w)
        tf = exact.proper[(w, z)]
        mean, std = tf.dcgain().item(), np.sqrt(tf.dcgain_variance().item())
        assert abs(mc.dcgain_std[i, j] - std) < 4 * std / np.sqrt(2 * (mc.draws - 1)) + 0.02 * std, (w, z)
        assert abs(mc.dcgain_mean[i, j] - mean) < 4 * std / np.sqrt(mc.draws) + 0.01 * abs(mean), (w, z)


def test_first_order_dc_gain_spread_matches_the_first_order_of_exact_propagation(arx_plant1, spread1):
    # the delta method is first order: its variance is the first-order term of propagate's (exact
    # moments of the same Gaussian parameters), up to the second-order terms, small at these stds
    _, exact = spread1
    delta = plant_uncertainty(arx_plant1, method="delta")
    assert delta.method == "delta" and delta.response.shape[0] == 1
    nominal = arx_plant1.global_model(sparse=False)
    np.testing.assert_allclose(delta.dcgain_mean, nominal.dcgain(), rtol=1e-8, atol=1e-10)
    for w, z in CHANNELS:
        i, j = delta.outputs.index(z), delta.inputs.index(w)
        std = np.sqrt(exact.proper[(w, z)].dcgain_variance().item())
        assert delta.dcgain_std[i, j] == pytest.approx(std, rel=0.05), (w, z)


def test_an_unknown_uncertainty_method_is_refused(arx_plant1):
    with pytest.raises(ModelError, match="method must be"):
        plant_uncertainty(arx_plant1, method="bootstrap")


def test_fault_is_detected_quickly_in_the_leaking_boiler_with_few_false_alarms(run2, demo2):
    monitoring = run2.monitoring
    n = monitoring.time.size
    start = n // 2
    alarms = monitoring.result.alarms
    late = [a for a in alarms if a.index >= start]
    assert late and late[0].index - start <= 100, late[:1]
    assert late[0].group == sn.FAULT_UNIT
    diagnoses = [d for d in monitoring.result.diagnoses if d.alarm_index >= start]
    assert diagnoses and diagnoses[0].best == f"unit:{sn.FAULT_UNIT}"
    # false alarms: distinct alarm samples before the fault among the monitored samples after the warm-up are
    # at most Binomial(m, rate) if the detector keeps its rate; P(X > k) < 1e-4 (confidence 99.99 %)
    early = np.unique([a.index for a in alarms if a.index < start])
    m = start - 50
    k = stats.binom.isf(1e-4, m, monitoring.false_alarm_rate)
    assert early.size <= k, (early.size, k, m)


def test_parquet_and_csv_files_of_one_experiment_read_the_same(demo1, tmp_path):
    from plantwise.workflows import write_demo

    parquet = write_demo(tmp_path, houses=1, seed=0, n_samples=1200, fmt="parquet")
    plant = read_plant(demo1["plant"])
    for role in ("step_test", "monitoring"):
        a, b = read_experiment(demo1[role], plant), read_experiment(parquet[role], plant)
        assert parquet[role].suffix == ".parquet"
        assert (a.input_names, a.output_names, a.Ts) == (b.input_names, b.output_names, b.Ts)
        # CSV keeps 17 significant digits, so the two agree to the last bit of float64
        np.testing.assert_array_equal(a.u, b.u)
        np.testing.assert_array_equal(a.y, b.y)


def test_noise_model_of_an_integrating_unit_keeps_the_estimators_innovations_form():
    # p+ = 1.0003 p + u + e: simulated over 20,000 samples its output error grows by e^6, so K
    # cannot be fitted to it; the estimator's own (K, Sigma) is kept. A stable model gets the fit.
    from plantwise.models import StateSpace
    from plantwise.workflows.steps import noise_model

    rng = np.random.default_rng(0)
    u = rng.standard_normal((20_000, 1))
    drifting = StateSpace([[1.0003]], [[1.0]], [[1.0]], [[0.0]], Ts=1.0)
    y = drifting.simulate(u) + 0.1 * rng.standard_normal((20_000, 1))
    own = (np.array([[0.9]]), np.array([[0.01]]))
    K, Sigma = noise_model(drifting, [IOData(y, u)], own)
    assert K is own[0] and Sigma is own[1]
    stable = StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], Ts=1.0)
    K, Sigma = noise_model(stable, [IOData(stable.simulate(u) + 0.1 * rng.standard_normal((20_000, 1)), u)], own)
    assert abs(K[0, 0]) < 0.05 and Sigma[0, 0] == pytest.approx(0.01, rel=0.05)


def test_an_experiment_file_with_swapped_rows_or_a_repeated_column_is_refused_where_it_happens(demo1, tmp_path):
    from plantwise.errors import FileFormatError

    plant = read_plant(demo1["plant"])
    frame = pd.read_csv(demo1["step_test"])
    swapped = frame.copy()
    swapped.iloc[[10, 11]] = swapped.iloc[[11, 10]].to_numpy()
    swapped.to_csv(tmp_path / "swapped.csv", index=False)
    with pytest.raises(DataError, match=r"swapped.csv, line 13: the time column goes from 11 to 10 s .* out of order"):
        read_experiment(tmp_path / "swapped.csv", plant)
    text = (tmp_path / "swapped.csv").read_text().splitlines()
    first = text[0].split(",")
    text[0] = ",".join(first[:-1] + [first[1]])  # the last column renamed after the second
    (tmp_path / "repeated.csv").write_text("\n".join(text) + "\n")
    with pytest.raises(FileFormatError, match=f"column '{first[1]}' appears twice, at columns 2 and {len(first)}"):
        read_experiment(tmp_path / "repeated.csv", plant)


def test_an_experiment_file_with_a_header_only_is_refused_naming_it(demo1, tmp_path):
    from plantwise.errors import FileFormatError

    head = demo1["step_test"].read_text().splitlines()[0]
    (tmp_path / "header.csv").write_text(head + "\n")
    with pytest.raises(FileFormatError, match="header.csv: the file has a header but no data rows"):
        read_experiment(tmp_path / "header.csv", read_plant(demo1["plant"]))


def test_a_unit_input_left_out_of_the_connections_is_blamed_on_the_description_not_the_data(demo1, tmp_path):
    from plantwise.errors import StructureError
    from support.workflow_demo import copy_demo

    paths = copy_demo(demo1, tmp_path / "data")
    text = paths["plant"].read_text(encoding="utf-8")
    edited = text.replace('"h1_boiler1.FF" = "FF_h1b1"\n', "")
    assert edited != text
    paths["plant"].write_text(edited, encoding="utf-8")
    plant = read_plant(paths["plant"])
    with pytest.raises(StructureError, match="unit 'h1_boiler1': its input 'FF' is connected to nothing"):
        boundary_datasets(plant, read_experiment(paths["step_test"], plant))
