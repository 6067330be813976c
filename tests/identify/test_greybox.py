"""Grey-box identification (seed Sec. 2.6): Jacobian, predictors, recovery, coverage, bad input.

Oracles independent of the implementation: finite differences of the criterion (Jacobian),
explicit sample-by-sample Kalman-filter-then-simulate loops (one-step and k-step predictors),
the true parameters of data simulated from the structure (recovery), binomial bounds on the
coverage of 95 % intervals over Monte Carlo runs, and the ZOH formulas of a first-order lag.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from plantwise.data import IOData
from plantwise.errors import ConvergenceError, DataError, ExcitationError, ModelError
from plantwise.identify import moesp
from plantwise.identify.greybox import GreyBoxModel, _Criterion, greyest
from plantwise.models import StateSpace
from plantwise.workflows.demo import boiler_unit

TRUE = {"T": 4.0, "V": 250.0, "K": 90.0}
START = {"T": 6.0, "V": 400.0, "K": 60.0}
BOUNDS = {"T": (0.5, 50.0), "V": (10.0, 3000.0), "K": (1.0, 1000.0)}
NAMES = {"input_names": ["FF", "p"], "output_names": ["SF"]}


def boiler(T: float, V: float, K: float) -> StateSpace:
    return boiler_unit(T=T, V=V, K=K, Ks=10.0)


def _boiler_model(**options) -> GreyBoxModel:
    kwargs = {"bounds": BOUNDS, "continuous": True, "Ts": 1.0, **options}
    return GreyBoxModel(boiler, dict(START), **kwargs)


def _inputs(N: int, rng: np.random.Generator, hold: int = 5) -> np.ndarray:
    """Two random binary inputs held for ``hold`` samples; p has a tenth of FF's amplitude."""
    levels = rng.choice([-1.0, 1.0], size=(-(-N // hold), 2))
    return np.repeat(levels, hold, axis=0)[:N] * np.array([1.0, 0.1])


def _innovations_data(N: int, seed: int, K: np.ndarray, noise: float, x0=None) -> IOData:
    """Data of x+ = A x + B u + K e, y = C x + D u + e for the true boiler, white e."""
    rng = np.random.default_rng(seed)
    sys = boiler(**TRUE).discretize(1.0)
    u = _inputs(N, rng)
    e = noise * rng.standard_normal((N, 1))
    inn = StateSpace(sys.A, np.hstack([sys.B, K]), sys.C, np.hstack([sys.D, np.eye(1)]))
    return IOData(inn.simulate(np.hstack([u, e]), x0=x0), u, **NAMES)


def _naive_predictions(A, B, C, D, K, y, u, x0, k):
    """k-step predictions by an explicit loop: Kalman predictor up to t-k+1, then k-1 open-loop steps."""
    N = y.shape[0]
    filtered = [np.array(x0, dtype=float)]
    for t in range(N - 1):
        x = filtered[-1]
        filtered.append(A @ x + B @ u[t] + K @ (y[t] - C @ x - D @ u[t]))
    out = np.empty_like(y)
    for t in range(N):
        start = max(t - k + 1, 0)
        x = filtered[start] if t - k + 1 >= 0 else np.array(x0, dtype=float)
        for j in range(start, t):
            x = A @ x + B @ u[j]
        out[t] = C @ x + D @ u[t]
    return out


# ---------------------------------------------------------------------- Jacobian and predictors
CRITERIA = [(0.0, None), (0.5, None), (1.0, None), (0.3, 6), (1.0, 4)]


@pytest.mark.parametrize(
    "x0, mix, horizon",
    [(x0, w, k) for x0 in ("estimate", "zero", "kalman") for w, k in CRITERIA if x0 != "kalman" or w < 1 or k],
)
def test_sensitivity_jacobian_matches_finite_differences_of_the_criterion(x0, mix, horizon):
    rng = np.random.default_rng(3)
    K_true = np.array([[0.3], [0.002]])
    data = IOData.merge(_innovations_data(150, 1, K_true, 0.5), _innovations_data(120, 2, K_true, 0.5, x0=[2.0, 0.1]))
    model = _boiler_model(x0=x0)
    weights = {"sim": mix, "pred": 1 - mix, "kstep": 1.0 if horizon else 0.0}
    crit = _Criterion(model, [(np.array(e.y), np.array(e.u)) for e in data.experiments], weights, horizon,
                      mix < 1 or horizon is not None, 10 if x0 == "kalman" else 0, np.array([4.0]),
                      model.state_names, ["SF"])
    x = 0.1 * rng.standard_normal(crit.n_params)
    x[:3] = [4.5, 280.0, 95.0]
    if crit.n_K:
        x[3:5] = [0.2, 0.001]
    _, J = crit.evaluate(x, jac=True)

    def central(j: int, h: float) -> np.ndarray:
        up, down = x.copy(), x.copy()
        up[j] += h
        down[j] -= h
        return (crit.evaluate(up, False)[0] - crit.evaluate(down, False)[0]) / (2 * h)

    # Richardson extrapolation of central differences: O(h^4) truncation error.
    J_fd = np.column_stack([
        (4 * central(j, h / 2) - central(j, h)) / 3 for j, h in enumerate(1e-4 * np.maximum(np.abs(x), 1e-2))
    ])
    assert J.shape == (crit.evaluate(x, False)[0].size, crit.n_params)
    np.testing.assert_allclose(J, J_fd, rtol=0, atol=1e-6 * np.max(np.abs(J_fd)))
    column_error = np.linalg.norm(J - J_fd, axis=0) / np.linalg.norm(J_fd, axis=0)
    assert np.max(column_error) < 1e-6


@pytest.mark.parametrize("k", [1, 2, 7])
def test_kstep_prediction_equals_filter_then_open_loop_simulation(k):
    data = _innovations_data(80, 4, np.array([[0.3], [0.002]]), 0.5, x0=[1.0, 0.05])
    fit = greyest(_innovations_data(400, 5, np.array([[0.3], [0.002]]), 0.5), _boiler_model(), mix=0.5)
    x0 = np.array([0.7, -0.02])
    yhat = fit.predict(data, prediction_horizon=k, x0=x0)
    A, B, C, D = (np.asarray(M) for M in (fit.model.A, fit.model.B, fit.model.C, fit.model.D))
    expected = _naive_predictions(A, B, C, D, fit.K, data.y, data.u, x0, k)
    np.testing.assert_allclose(yhat, expected, rtol=1e-10, atol=1e-10)


def test_horizon_one_term_is_the_one_step_prediction():
    data = _innovations_data(600, 6, np.array([[0.3], [0.002]]), 0.5)
    fit = greyest(data, _boiler_model(), mix=0.5, prediction_horizon=1)
    pred_rms = np.sqrt(np.mean((data.y - fit.predict(data, 1, x0=fit.x0[0])) ** 2))
    assert fit.kstep_error[0] == pytest.approx(pred_rms, rel=1e-10)


def test_continuous_model_is_discretized_exactly_by_zero_order_hold():
    a, b, Ts = 5.0, 2.0, 0.5
    gb = GreyBoxModel(lambda a, b: ([[-1 / a]], [[b / a]], [[1.0]], [[0.0]]), {"a": a, "b": b},
                      continuous=True, Ts=Ts)
    A, B, C, D = gb.matrices()
    assert A[0, 0] == pytest.approx(math.exp(-Ts / a), rel=1e-13)
    assert B[0, 0] == pytest.approx(b * (1 - math.exp(-Ts / a)), rel=1e-13)


# ---------------------------------------------------------------------- recovery
def test_noise_free_data_recover_the_true_parameters_exactly():
    rng = np.random.default_rng(7)
    u = _inputs(400, rng)
    y = boiler(**TRUE).discretize(1.0).simulate(u, x0=[3.0, 0.1])
    fit = greyest(IOData(y, u, **NAMES), _boiler_model(noise="none"), mix=1.0)
    for key, value in TRUE.items():
        assert fit.parameters[key] == pytest.approx(value, rel=1e-7)
    np.testing.assert_allclose(fit.x0[0], [3.0, 0.1], rtol=1e-6)
    assert fit.fit_sim[0] > 99.9999
    assert fit.model.provenance.method == "greyest"
    assert fit.model.provenance.options["mix"] == 1.0
    assert fit.continuous_model.Ts is None


def test_parameter_that_does_not_enter_the_model_is_named_unidentifiable():
    def tank(a, unused):
        return [[a]], [[1.0]], [[1.0]], [[0.0]]

    u = np.random.default_rng(8).standard_normal(200)
    y = StateSpace([[0.8]], [[1.0]], [[1.0]]).simulate(u) + 0.1
    model = GreyBoxModel(tank, {"a": 0.5, "unused": 1.0}, bounds={"a": (-0.99, 0.99)}, noise="none", x0="zero")
    with pytest.raises(ExcitationError, match=r"\['unused'\] do not affect the criterion"):
        greyest(IOData(y, u), model, mix=1.0)


def test_armax_criterion_recovers_plant_and_innovation_gain():
    K_true = np.array([[0.3], [0.002]])
    fit = greyest(_innovations_data(3000, 9, K_true, 1.0), _boiler_model(x0="zero"), mix=0.0)
    truth = [*TRUE.values(), *K_true.ravel()]
    z = (fit.estimate - truth) / np.sqrt(np.diag(fit.covariance.matrix))
    assert np.all(np.abs(z) < 4.5), dict(zip(fit.parameter_names, z))
    assert fit.noise_covariance[0, 0] == pytest.approx(1.0, rel=0.1)


def test_kalman_initial_state_skips_the_unknown_transient():
    K_true = np.array([[0.3], [0.002]])
    data = _innovations_data(1500, 10, K_true, 0.5, x0=[30.0, 1.0])
    fit = greyest(data, _boiler_model(x0="kalman"), mix=0.5, burn_in=30)
    z = (fit.estimate[:3] - list(TRUE.values())) / np.sqrt(np.diag(fit.covariance.matrix)[:3])
    assert np.all(np.abs(z) < 4.5)
    assert fit.model.provenance.options["burn_in"] == 30
    assert fit.parameter_names == ("T", "V", "K", "K[x0,SF]", "K[x1,SF]")


def _coverage(runs: int, first_seed: int = 1000) -> np.ndarray:
    """Per-parameter fraction of 95 % intervals containing the truth (OE, white output noise)."""
    model = _boiler_model(noise="none", x0="zero")
    sys = boiler(**TRUE).discretize(1.0)
    hits = []
    for run in range(runs):
        rng = np.random.default_rng(first_seed + run)
        u = _inputs(500, rng)
        y = sys.simulate(u) + 2.0 * rng.standard_normal((500, 1))
        intervals = greyest(IOData(y, u, **NAMES), model, mix=1.0).intervals(0.95)
        hits.append([intervals[k][0] <= v <= intervals[k][1] for k, v in TRUE.items()])
    return np.mean(hits, axis=0)


@pytest.mark.slow
def test_95_percent_intervals_cover_the_truth_in_95_percent_of_100_runs():
    runs = 100
    lo, hi = stats.binom.ppf([0.0005, 0.9995], runs, 0.95) / runs  # 99.9 % two-sided per parameter: [0.87, 1]
    coverage = _coverage(runs)
    assert np.all((coverage >= lo) & (coverage <= hi)), coverage


def test_95_percent_intervals_cover_the_truth_in_30_runs():
    # Fast variant of the 100-run test (which takes 2-25 s, depending on BLAS threads and load):
    # 30 other runs, 99.9 % binomial bounds around 0.95 of [0.77, 1.00], wide.
    runs = 30
    lo, hi = stats.binom.ppf([0.0005, 0.9995], runs, 0.95) / runs
    coverage = _coverage(runs, first_seed=5000)
    assert np.all((coverage >= lo) & (coverage <= hi)), coverage


def test_multi_experiment_data_give_one_initial_state_per_experiment():
    rng = np.random.default_rng(11)
    sys = boiler(**TRUE).discretize(1.0)
    parts, states = [], [[2.0, 0.1], [-1.0, 0.3]]
    for x0 in states:
        u = _inputs(200, rng)
        parts.append(IOData(sys.simulate(u, x0=x0), u, **NAMES))
    fit = greyest(IOData.merge(*parts), _boiler_model(noise="none"), mix=1.0)
    for key, value in TRUE.items():
        assert fit.parameters[key] == pytest.approx(value, rel=1e-6)
    for got, want in zip(fit.x0, states):
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-8)
    assert "x0[x1]@1" in fit.parameter_names


def test_fixed_parameters_stay_at_their_value_and_leave_the_covariance():
    rng = np.random.default_rng(12)
    u = _inputs(400, rng)
    y = boiler(**TRUE).discretize(1.0).simulate(u) + 0.5 * rng.standard_normal((400, 1))
    model = GreyBoxModel(boiler, {**START, "T": 4.4}, bounds=BOUNDS, fixed=["T"], continuous=True,
                         noise="none", x0="zero")
    fit = greyest(IOData(y, u, **NAMES), model, mix=1.0)
    assert fit.parameters["T"] == 4.4
    assert fit.parameter_names == ("V", "K")
    assert fit.covariance.matrix.shape == (2, 2)


def test_estimates_respect_the_bounds():
    rng = np.random.default_rng(13)
    u = _inputs(400, rng)
    y = boiler(**TRUE).discretize(1.0).simulate(u)
    model = GreyBoxModel(boiler, {"T": 6.0, "V": 400.0, "K": 200.0}, bounds={**BOUNDS, "K": (150.0, 500.0)},
                         continuous=True, noise="none", x0="zero")
    fit = greyest(IOData(y, u, **NAMES), model, mix=1.0)
    assert 150.0 <= fit.parameters["K"] <= 150.0 * (1 + 1e-6)
    assert all(BOUNDS[k][0] <= fit.parameters[k] <= BOUNDS[k][1] for k in ("T", "V"))


def test_random_starts_find_the_global_minimum_from_a_bad_initial_value():
    rng = np.random.default_rng(14)
    u = _inputs(400, rng)
    y = boiler(**TRUE).discretize(1.0).simulate(u) + 0.2 * rng.standard_normal((400, 1))
    model = GreyBoxModel(boiler, {"T": 45.0, "V": 2500.0, "K": 2.0}, bounds=BOUNDS, continuous=True,
                         noise="none", x0="zero")
    single = greyest(IOData(y, u, **NAMES), model, mix=1.0, starts=[{"T": 5.0, "V": 300.0, "K": 100.0}])
    multi = greyest(IOData(y, u, **NAMES), model, mix=1.0, n_starts=4, rng=1)
    assert multi.diagnostics["n_starts"] == 5 and 1 <= multi.diagnostics["n_converged"] <= 5
    assert multi.diagnostics["cost"] == pytest.approx(single.diagnostics["cost"], rel=1e-6)
    assert multi.parameters["V"] == pytest.approx(TRUE["V"], rel=0.05)


def test_initialization_from_a_subspace_model_fits_its_frequency_response():
    data = _innovations_data(2000, 15, np.array([[0.3], [0.002]]), 0.3)
    sub = moesp(data, order=2, horizon=10).model
    model = GreyBoxModel(boiler, {"T": 45.0, "V": 2500.0, "K": 2.0}, bounds=BOUNDS, continuous=True, x0="zero")
    fit = greyest(data, model, mix=0.5, init=sub)
    for key, value in TRUE.items():
        assert fit.parameters[key] == pytest.approx(value, rel=0.05)


def test_validation_fit_with_estimated_initial_state_is_perfect_on_noise_free_data():
    rng = np.random.default_rng(16)
    sys = boiler(**TRUE).discretize(1.0)
    u = _inputs(300, rng)
    fit = greyest(IOData(sys.simulate(u), u, **NAMES), _boiler_model(noise="none", x0="zero"), mix=1.0)
    u_val = _inputs(200, rng)
    val = IOData(sys.simulate(u_val, x0=[5.0, -0.2]), u_val, **NAMES)
    assert fit.compare(val)[0] > 99.999
    assert fit.compare(val, x0="zero")[0] < 99.0
    with pytest.raises(DataError, match="x0 must be"):
        fit.predict(val, x0="kalman")
    with pytest.raises(DataError, match="single-experiment"):
        fit.predict(IOData.merge(val, val))


# ---------------------------------------------------------------------- bad input
def test_function_returning_wrong_shapes_is_a_model_error():
    with pytest.raises(ModelError, match=r"B with shape \(2, 1\).*expected \(2, 2\)"):
        GreyBoxModel(lambda a: (np.eye(2) * a, np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 2))), {"a": 0.5},
                     input_names=["u0", "u1"])
    with pytest.raises(ModelError, match=r"must return \(A, B, C, D\) or a StateSpace"):
        GreyBoxModel(lambda a: (np.eye(2) * a, np.ones((2, 1))), {"a": 0.5})


def test_function_returning_nan_is_a_model_error():
    with pytest.raises(ModelError, match="A with NaN or inf at a=-1"):
        GreyBoxModel(lambda a: ([[math.sqrt(a) if a > 0 else math.nan]], [[1.0]], [[1.0]], [[0.0]]), {"a": -1.0})


def test_function_returning_nan_during_the_search_is_a_model_error():
    def tank(a):
        return [[a if a < 0.7 else math.nan]], [[1.0]], [[1.0]], [[0.0]]

    u = np.random.default_rng(17).standard_normal(200)
    y = StateSpace([[0.9]], [[1.0]], [[1.0]]).simulate(u)
    with pytest.raises(ModelError, match="NaN or inf at a=0.7"):
        greyest(IOData(y, u), GreyBoxModel(tank, {"a": 0.5}, bounds={"a": (0.0, 0.95)}, noise="none"), mix=1.0)


def test_initial_value_outside_the_bounds_is_a_model_error():
    with pytest.raises(ModelError, match="outside its bounds"):
        GreyBoxModel(boiler, START, bounds={**BOUNDS, "T": (10.0, 20.0)}, continuous=True)
    with pytest.raises(ModelError, match="outside its bounds"):
        greyest(_innovations_data(100, 0, np.zeros((2, 1)), 1.0), _boiler_model(), starts=[{"T": 99.0}])


def test_parameters_entering_only_as_a_product_are_named_as_unidentifiable():
    def tank(a, b, c):
        return [[a]], [[b * c]], [[1.0]], [[0.0]]

    rng = np.random.default_rng(18)
    u = rng.standard_normal(300)
    y = StateSpace([[0.8]], [[2.0]], [[1.0]]).simulate(u) + 0.1 * rng.standard_normal((300, 1))
    model = GreyBoxModel(tank, {"a": 0.5, "b": 1.0, "c": 1.5}, bounds={"a": (-0.99, 0.99)}, noise="none", x0="zero")
    with pytest.raises(ExcitationError, match=r"\['b', 'c'\] cannot be told apart"):
        greyest(IOData(y, u), model, mix=1.0)


def test_too_few_function_evaluations_is_a_convergence_error():
    with pytest.raises(ConvergenceError, match="maximum number of function evaluations"):
        greyest(_innovations_data(300, 19, np.zeros((2, 1)), 1.0), _boiler_model(), max_nfev=2)


@pytest.mark.parametrize(
    "call, error, message",
    [
        (lambda d, m: greyest(d, m, mix=1.5), ModelError, r"mix must be in \[0, 1\]"),
        (lambda d, m: greyest(d.channels(inputs=["FF"]), m), DataError, "1 inputs"),
        (lambda d, m: greyest(d, m, prediction_horizon=0), ModelError, "prediction_horizon must be >= 1"),
        (lambda d, m: greyest(d, _boiler_model(x0="kalman"), mix=1.0), ModelError, "x0='kalman'"),
        (lambda d, m: greyest(d, m, init="moesp"), ModelError, "init must be a StateSpace"),
        (lambda d, m: GreyBoxModel(boiler, START, fixed=["Q"], continuous=True), ModelError, "not parameters"),
        (lambda d, m: GreyBoxModel(boiler, START, continuous=False), ModelError, "continuous=True"),
        (lambda d, m: GreyBoxModel(boiler, START, continuous=True, noise="arx"), ModelError, "noise must be"),
    ],
)
def test_bad_arguments_raise_plantwise_errors(call, error, message):
    data = _innovations_data(100, 20, np.zeros((2, 1)), 1.0)
    with pytest.raises(error, match=message):
        call(data, _boiler_model())


def test_caller_arrays_are_not_modified():
    rng = np.random.default_rng(21)
    u = _inputs(200, rng)
    y = boiler(**TRUE).discretize(1.0).simulate(u) + 0.3 * rng.standard_normal((200, 1))
    y_copy, u_copy = y.copy(), u.copy()
    start = {"T": 5.0}
    greyest(IOData(y, u, **NAMES), _boiler_model(x0="zero"), mix=0.5, prediction_horizon=3, starts=[start])
    np.testing.assert_array_equal(y, y_copy)
    np.testing.assert_array_equal(u, u_copy)
    assert start == {"T": 5.0}


# ---------------------------------------------------------------------- estimate protocol
def test_greyest_is_an_estimate_with_one_step_provenance_and_takes_arrays():
    data = _innovations_data(400, 5, np.array([[0.3], [0.002]]), 0.5)
    fit = greyest(data, _boiler_model(), mix=0.5)
    A, B, C, D = (np.asarray(M) for M in (fit.model.A, fit.model.B, fit.model.C, fit.model.D))
    errors = data.y - _naive_predictions(A, B, C, D, fit.K, data.y, data.u, fit.x0[0], 1)
    p = fit.provenance
    assert (p.method, p.data_fingerprint, p.n_samples) == ("greyest", data.fingerprint(), 400)
    assert p.loss == pytest.approx(np.mean(errors**2), rel=1e-9)
    assert p.fit_percent == pytest.approx(fit.fit_pred1[0], rel=1e-12)
    assert fit.model.provenance is p
    assert fit.covariance.names == ("T", "V", "K", "K[x0,SF]", "K[x1,SF]", "x0[x0]", "x0[x1]")
    assert fit.noise.K.shape == (2, 1)
    assert fit.noise.covariance[0, 0] == pytest.approx(np.mean(errors**2), rel=1e-9)
    from_arrays = greyest((data.y, data.u), _boiler_model(), mix=0.5)
    np.testing.assert_allclose(from_arrays.estimate, fit.estimate, rtol=1e-10)
    from plantwise.identify.registry import ESTIMATORS

    via_registry = ESTIMATORS["greyest"](data, _boiler_model(), mix=0.5)
    np.testing.assert_allclose(via_registry.estimate, fit.estimate, rtol=1e-12)
