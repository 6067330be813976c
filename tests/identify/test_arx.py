"""ARX/FIR least squares: estimates, covariance, multi-experiment data, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from plantwise.data import IOData
from plantwise.errors import DataError, ExcitationError, InsufficientDataError, ModelError, StructureError
from plantwise.identify import Estimate, arx, fir, information_criteria
from plantwise.models import ARX, FIR

TRUE = ARX(a=[1.0, -1.5, 0.7], b=[[1.0, 0.5]], nk=1)
SIGMA = 0.5


def _experiment(rng: np.random.Generator, n: int = 1000, model: ARX = TRUE) -> IOData:
    u = rng.standard_normal((n, model.n_inputs))
    y = model.simulate(u, e=SIGMA * rng.standard_normal(n))
    return IOData(y, u)


def _naive_regressor(y, u, na, nb, nk):
    """Row-by-row regressor, written independently of arx_regressor."""
    t0 = max([na] + [k + b - 1 for k, b in zip(nk, nb)])
    rows = []
    for t in range(t0, len(y)):
        row = [-y[t - i] for i in range(1, na + 1)]
        for j in range(u.shape[1]):
            row += [u[t - nk[j] - i, j] for i in range(nb[j])]
        rows.append(row)
    return np.array(rows), y[t0:]


@pytest.fixture(scope="module")
def monte_carlo():
    rng = np.random.default_rng(20261213)
    estimates, covariances = [], []
    for _ in range(200):
        model = arx(_experiment(rng), (2, 2, 1)).model
        estimates.append(model.parameters)
        covariances.append(model.covariance)
    return np.array(estimates), np.array(covariances)


def test_true_parameters_inside_99_percent_region_in_99_percent_of_runs(monte_carlo):
    estimates, covariances = monte_carlo
    d = TRUE.n_params
    err = estimates - TRUE.parameters
    distances = np.einsum("ri,rij,rj->r", err, np.linalg.inv(covariances), err)
    inside = int(np.sum(distances <= stats.chi2.ppf(0.99, d)))
    # Two-sided binomial acceptance region with total false-alarm probability 1e-3.
    lo = stats.binom.ppf(0.0005, 200, 0.99)
    hi = stats.binom.isf(0.0005, 200, 0.99)
    assert lo <= inside <= hi, f"coverage {inside}/200 outside [{lo}, {hi}]"


def test_reported_covariance_matches_monte_carlo_covariance(monte_carlo):
    estimates, covariances = monte_carlo
    runs, d = estimates.shape
    empirical = np.cov(estimates, rowvar=False)
    reported = covariances.mean(axis=0)
    whitened_ratio = np.trace(np.linalg.solve(reported, empirical)) / d
    assert abs(whitened_ratio - 1) < 0.15, whitened_ratio
    # Each parameter's variance ratio within its chi-square band (99.9 %, Bonferroni over d).
    ratios = np.diag(empirical) / np.diag(reported)
    lo, hi = stats.chi2.ppf([0.0005 / d, 1 - 0.0005 / d], runs - 1) / (runs - 1)
    assert np.all((ratios > lo) & (ratios < hi)), ratios


def test_noise_free_data_recover_true_parameters_exactly():
    rng = np.random.default_rng(1)
    true = ARX(a=[1.0, -0.9, 0.2], b=[[0.0, 2.0, -1.0], [0.3]], nk=[0, 2])
    u = rng.standard_normal((300, 2))
    model = arx(IOData(true.simulate(u), u), (2, [3, 1], [0, 2])).model
    np.testing.assert_allclose(model.parameters, true.parameters, atol=1e-10)


def test_estimate_equals_least_squares_on_naive_regressor():
    rng = np.random.default_rng(2)
    true = ARX(a=[1.0, -0.5], b=[[1.0, 0.2], [0.4, 0.1, 0.05]], nk=[1, 3])
    data = _experiment(rng, 400, true)
    model = arx(data, (1, [2, 3], [1, 3])).model
    phi, target = _naive_regressor(data.y[:, 0], data.u, 1, [2, 3], [1, 3])
    theta, *_ = np.linalg.lstsq(phi, target, rcond=None)
    np.testing.assert_allclose(model.parameters, theta, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(model.normalized_covariance, np.linalg.inv(phi.T @ phi), rtol=1e-8)
    res = target - phi @ theta
    assert model.noise_variance == pytest.approx(res @ res / (len(target) - phi.shape[1]), rel=1e-10)


def test_information_criteria_follow_ljung_definitions():
    rng = np.random.default_rng(3)
    estimate = arx(_experiment(rng, 500), (2, 2, 1))
    model, prov = estimate.model, estimate.provenance
    assert prov is model.provenance
    n, d, loss = prov.n_samples, model.n_params, prov.loss
    assert model.fpe == pytest.approx(loss * (1 + d / n) / (1 - d / n))
    assert model.aic == pytest.approx(n * np.log(loss) + 2 * d + n * (np.log(2 * np.pi) + 1))
    assert information_criteria(loss, n, d) == (model.fpe, model.aic)


def test_multi_experiment_regressors_do_not_cross_experiment_boundaries():
    rng = np.random.default_rng(4)
    exp1, exp2 = _experiment(rng, 300), _experiment(rng, 200)
    merged = arx(IOData.merge(exp1, exp2), (2, 2, 1)).model
    blocks = [_naive_regressor(e.y[:, 0], e.u, 2, [2], [1]) for e in (exp1, exp2)]
    phi = np.vstack([b[0] for b in blocks])
    target = np.concatenate([b[1] for b in blocks])
    theta, *_ = np.linalg.lstsq(phi, target, rcond=None)
    np.testing.assert_allclose(merged.parameters, theta, rtol=1e-9)
    assert merged.provenance.n_samples == 300 + 200 - 2 * 2


def test_multi_output_data_give_one_miso_model_per_output():
    rng = np.random.default_rng(5)
    u = rng.standard_normal((500, 2))
    m1 = ARX(a=[1, -0.5], b=[[1.0], [0.5]], nk=1)
    m2 = ARX(a=[1, 0.3], b=[[0.2], [-1.0]], nk=1)
    y = np.column_stack([m.simulate(u, e=0.1 * rng.standard_normal(500)) for m in (m1, m2)])
    data = IOData(y, u, output_names=["flow", "level"])
    estimates = arx(data, (1, 1, 1))
    assert isinstance(estimates, tuple) and all(isinstance(e, Estimate) for e in estimates)
    assert [e.model.output_names[0] for e in estimates] == ["flow", "level"]
    assert [e.provenance.options["output"] for e in estimates] == ["flow", "level"]
    single = arx(data, {"na": 1, "nb": 1, "nk": 1}, output="level")
    np.testing.assert_array_equal(single.model.parameters, estimates[1].model.parameters)


def test_fir_is_arx_without_denominator():
    rng = np.random.default_rng(6)
    true = FIR(b=[[0.5, 1.0, 0.25]], nk=2)
    data = _experiment(rng, 400, true)
    estimate = fir(data, (3, 2))
    model = estimate.model
    assert isinstance(model, FIR) and model.na == 0
    np.testing.assert_allclose(model.parameters, arx(data, (0, 3, 2)).model.parameters)
    assert estimate.provenance.method == model.provenance.method == "fir"
    assert estimate.covariance.names == model.parameter_names


def test_provenance_records_method_orders_and_data_fingerprint():
    rng = np.random.default_rng(7)
    data = _experiment(rng, 300)
    prov = arx(data, (2, 2, 1)).provenance
    assert prov.method == "arx"
    assert arx(data, {"na": 2, "nb": 2}).provenance.options == prov.options  # nk defaults to 1
    assert prov.options == {"na": 2, "nb": [2], "nk": [1], "output": "y0"}
    assert prov.data_fingerprint == data.fingerprint()


def test_estimation_does_not_modify_caller_arrays():
    rng = np.random.default_rng(8)
    u = rng.standard_normal(200)
    y = TRUE.simulate(u[:, None], e=rng.standard_normal(200))
    u0, y0 = u.copy(), y.copy()
    arx((y, u), (2, 2, 1))
    np.testing.assert_array_equal(u, u0)
    np.testing.assert_array_equal(y, y0)


# ---------------------------------------------------------------- bad input
def test_too_few_samples_for_the_orders_is_reported():
    rng = np.random.default_rng(9)
    with pytest.raises(InsufficientDataError, match="equations for .* parameters"):
        arx(_experiment(rng, 8), (3, 3, 1))


def test_experiment_shorter_than_largest_lag_is_reported():
    rng = np.random.default_rng(10)
    with pytest.raises(InsufficientDataError, match="too short for the largest lag"):
        arx(_experiment(rng, 5), (6, 1, 1))


def test_zero_input_is_reported_as_missing_excitation():
    rng = np.random.default_rng(11)
    u = np.column_stack([rng.standard_normal(300), np.zeros(300)])
    y = rng.standard_normal(300)
    with pytest.raises(ExcitationError, match=r"b\[u1\]"):
        arx(IOData(y, u, allow_constant=True), (1, [1, 1], 1))


def test_constant_input_with_two_lags_is_rank_deficient():
    rng = np.random.default_rng(12)
    u = np.column_stack([rng.standard_normal(300), np.ones(300)])
    y = rng.standard_normal(300)
    with pytest.raises(ExcitationError, match="rank deficient"):
        arx(IOData(y, u, allow_constant=True), (1, [1, 2], 1))


def test_wrong_number_of_orders_per_input_is_reported():
    rng = np.random.default_rng(13)
    with pytest.raises(StructureError, match="one value per input"):
        arx(_experiment(rng, 100), (1, [1, 2], 1))


def test_negative_order_is_rejected():
    rng = np.random.default_rng(14)
    with pytest.raises(ModelError, match="na must be >= 0"):
        arx(_experiment(rng, 100), (-1, 1))


def test_unknown_output_name_lists_the_available_outputs():
    rng = np.random.default_rng(15)
    with pytest.raises(DataError, match=r"\['y0'\]"):
        arx(_experiment(rng, 100), (1, 1), output="pressure")


def test_data_with_nan_are_rejected_before_estimation():
    y = np.ones(50)
    y[7] = np.nan
    with pytest.raises(DataError, match="NaN"):
        arx((y, np.arange(50.0)), (1, 1))


def test_plain_arrays_without_tuple_are_rejected_with_advice():
    with pytest.raises(DataError, match="IOData"):
        arx(np.ones((10, 2)), (1, 1))


def test_estimate_covariance_is_the_models_s2_p_with_its_parameter_names():
    rng = np.random.default_rng(16)
    estimate = arx(_experiment(rng, 400), (2, 2, 1))
    model = estimate.model
    assert estimate.covariance.names == model.parameter_names == ("a1", "a2", "b[u0]1", "b[u0]2")
    np.testing.assert_array_equal(estimate.covariance.matrix, model.noise_variance * model.normalized_covariance)
    np.testing.assert_array_equal(estimate.noise.covariance, [[model.noise_variance]])


@pytest.mark.parametrize("orders", [(1,), (1, 2, 3, 4), 3, {"na": 1}, {"na": 1, "nb": 1, "delay": 1}])
def test_malformed_orders_are_rejected_with_the_accepted_forms(orders):
    rng = np.random.default_rng(17)
    with pytest.raises(StructureError, match="na"):
        arx(_experiment(rng, 100), orders)
