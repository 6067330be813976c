"""Merging by equivalent data: exactness, the weighted-mean oracle, consistency, bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from plantwise.combine import equivalent_data, merge, merge_frequency, merge_parameters
from plantwise.data import IOData
from plantwise.errors import InsufficientDataError, ModelError, NumericalError, PlantwiseWarning
from plantwise.identify import arx, fir
from plantwise.models import ARX, FIR

TRUE = ARX(a=[1.0, -1.2, 0.5], b=[[0.8, 0.3]], nk=1)


def _estimate(seed: int, n: int = 400, na: int = 2, nb: int = 2, system: ARX = TRUE, noise: float = 0.2) -> ARX:
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    y = system.simulate(u[:, None], e=noise * rng.standard_normal(n))
    return arx(IOData(y, u), (na, nb, 1)).model


@pytest.mark.parametrize("length", [4, 5, 50])
def test_equivalent_data_reproduce_the_information_matrix_and_the_model(length):
    model = _estimate(0)
    eq = equivalent_data(model, length=length, rng=1)
    np.testing.assert_allclose(eq.Z.T @ eq.Z, np.linalg.inv(model.normalized_covariance), rtol=1e-10)
    np.testing.assert_allclose(eq.Z @ model.parameters, eq.b, rtol=1e-12, atol=1e-12)
    assert eq.gram_error < 1e-12 and eq.consistency_error < 1e-12
    # Each segment is data of the model: re-estimating from them returns the model exactly.
    theta = np.linalg.lstsq(eq.Z, eq.b, rcond=None)[0]
    np.testing.assert_allclose(theta, model.parameters, rtol=1e-10)


def test_merge_of_same_structures_equals_the_inverse_covariance_weighted_mean():
    models = [_estimate(seed, n) for seed, n in ((1, 300), (2, 800), (3, 500))]
    merged = merge(models, length=20)
    theta, cov = merge_parameters(models)
    np.testing.assert_allclose(merged.model.parameters, theta, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(merged.model.covariance, cov, rtol=1e-8, atol=1e-14)
    assert [s["weight"] for s in merged.model.provenance.sources] == [1 / m.noise_variance for m in models]


def test_consistency_statistic_is_the_weighted_parameter_distance_for_same_structures():
    models = [_estimate(4), _estimate(5)]
    result = merge(models)
    theta = result.model.parameters
    expected = sum((theta - m.parameters) @ np.linalg.solve(m.covariance, theta - m.parameters) for m in models)
    assert result.consistency.statistic == pytest.approx(expected, rel=1e-8)
    assert result.consistency.dof == pytest.approx(models[0].n_params, rel=1e-9)


def test_models_of_one_system_pass_the_consistency_test_at_the_expected_rate():
    passed = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlantwiseWarning)
        for k in range(100):
            passed += merge([_estimate(10 + 2 * k), _estimate(11 + 2 * k)]).consistency.consistent
    assert passed >= 95  # level 0.01: P(at most 94 of 100 pass) < 4e-4 for a valid test


def test_disagreeing_models_fire_the_chi_square_test():
    other = ARX(a=[1.0, -0.5], b=[[2.0, 0.0]], nk=1)
    models = [_estimate(20), _estimate(21, system=other)]
    with pytest.warns(PlantwiseWarning, match="disagree beyond their uncertainty"):
        result = merge(models)
    assert result.consistency.scale > 10
    np.testing.assert_allclose(result.scaled_model().covariance, result.consistency.scale * result.model.covariance)
    with pytest.raises(ModelError, match="disagree"):
        merge(models, strict=True)


def test_short_fir_model_informs_only_its_own_coefficients_in_a_longer_target():
    true = FIR(b=[[1.0, 0.5, 0.25, 0.125]], nk=1)
    rng = np.random.default_rng(30)
    u = rng.standard_normal(2000)
    data = IOData(true.simulate(u[:, None], e=0.1 * rng.standard_normal(2000)), u)
    long = fir(data.samples(0, 600), (4, 1)).model
    short = fir(data.samples(600, 2000), (2, 1)).model
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlantwiseWarning)  # the short model is under-modelled
        result = merge([long, short], structure=(0, 4, 1))
    var = np.diag(result.model.covariance)
    assert isinstance(result.model, FIR)
    assert np.all(var[:2] < np.diag(long.covariance)[:2])


def test_frequency_domain_merge_weights_by_inverse_variance():
    a, b = _estimate(40, 300), _estimate(41, 3000)
    omega = np.array([0.1, 1.0])
    merged = merge_frequency([a, b], omega)
    ra, rb = a.freqresp(omega), b.freqresp(omega)
    va = np.trace(ra.covariance, axis1=-2, axis2=-1)
    vb = np.trace(rb.covariance, axis1=-2, axis2=-1)
    np.testing.assert_allclose(merged.response, (ra.response / va + rb.response / vb) / (1 / va + 1 / vb))


# ---------------------------------------------------------------- bad input
def test_models_of_different_sample_times_are_refused():
    a = _estimate(50)
    b = a.with_parameters(a.parameters, covariance=a.normalized_covariance)
    b = ARX(a=b.a, b=b.b, nk=b.nk, Ts=0.5, covariance=a.normalized_covariance)
    with pytest.raises(ModelError, match="different sample times"):
        merge([a, b])


def test_singular_covariance_is_refused():
    a = _estimate(51)
    singular = a.with_parameters(a.parameters, covariance=np.diag([1.0, 1.0, 1.0, 0.0]))
    with pytest.raises(NumericalError, match="singular"):
        equivalent_data(singular)


def test_equivalent_data_shorter_than_the_parameters_are_refused():
    with pytest.raises(InsufficientDataError, match="at least 4 rows"):
        equivalent_data(_estimate(52), length=3)


def test_models_without_covariance_or_of_other_types_are_refused():
    with pytest.raises(ModelError, match="covariance"):
        merge([TRUE, _estimate(53)])
    with pytest.raises(ModelError, match="ARX and FIR"):
        merge([_estimate(54).to_statespace(), _estimate(55)], method="segments")
    with pytest.raises(ModelError, match="give the target structure"):
        merge([_estimate(54).to_statespace(), _estimate(55)])


def test_spectral_record_carries_information_and_stays_consistent_with_the_model():
    model = _estimate(60)
    exact = equivalent_data(model, length=200, rng=2)
    approx = equivalent_data(model, length=200, rng=2, exact=False)
    assert exact.record_share > 0.1 and exact.gram_error < 1e-10
    assert approx.record_share == 1.0 and approx.Z.shape[0] == 200 and approx.gram_error < 1.0
    np.testing.assert_allclose(approx.Z @ model.parameters, approx.b, atol=1e-10)


def test_merging_under_modelled_sources_into_a_new_structure_beats_them_in_most_runs():
    # Seed Sec. 2.2 example (examples/merge_three_models.py), 10 repetitions.
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "examples" / "merge_three_models.py"
    spec = importlib.util.spec_from_file_location("merge_example", path)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    omega = np.linspace(0.01, np.pi / example.TS, 200)
    runs = [example.one_run(seed, example.BANDS["wide"], "equation", omega, length=300) for seed in range(10)]
    better = [r["merged"] < min(r["sources"]) for r in runs]
    assert sum(better) >= 8, better
    assert np.median([r["merged"] / r["pooled"] for r in runs]) < 8


def test_mimo_units_are_merged_output_by_output():
    from plantwise.combine import merge_outputs

    m1 = ARX(a=[1.0, -0.5], b=[[1.0], [0.3]], nk=1)
    m2 = ARX(a=[1.0, 0.2], b=[[0.4], [-1.0]], nk=1)
    experiments = []
    for seed in (70, 71):
        rng = np.random.default_rng(seed)
        u = rng.standard_normal((500, 2))
        y = np.column_stack([m.simulate(u, e=0.1 * rng.standard_normal(500)) for m in (m1, m2)])
        experiments.append(tuple(e.model for e in arx(IOData(y, u, output_names=["flow", "level"]), (1, 1, 1))))
    results = merge_outputs(experiments)
    assert [r.model.output_names[0] for r in results] == ["flow", "level"]
    for k, result in enumerate(results):
        theta, _ = merge_parameters([experiments[0][k], experiments[1][k]])
        np.testing.assert_allclose(result.model.parameters, theta, rtol=1e-8)


def test_statespace_estimate_converts_to_fir_with_the_mapped_covariance():
    from plantwise.combine import fir_from_statespace
    from plantwise.models import StateSpace

    rng = np.random.default_rng(80)
    sys = StateSpace([[0.7, 0.2], [0.0, 0.4]], rng.standard_normal((2, 2)), rng.standard_normal((2, 2)),
                     rng.standard_normal((2, 2)))
    n, m, l = 2, 2, 2
    root = rng.standard_normal((n * m + l * m,) * 2)
    cov = root @ root.T * 1e-3
    out, nb = 1, 3
    model = fir_from_statespace(sys, cov, nb, output=out)
    pulse = sys.impulse(nb).y[:, out, :]  # (nb, m): h_0 = D, h_k = C A^(k-1) B
    np.testing.assert_allclose(model.parameters, pulse.T.ravel(), atol=1e-12)
    # Oracle: the Jacobian from the impulse responses of unit perturbations of vec(B), vec(D).
    J = np.zeros((m * nb, n * m + l * m))
    for p in range(n * m + l * m):
        dB = np.zeros(n * m)
        dD = np.zeros(l * m)
        (dB if p < n * m else dD)[p if p < n * m else p - n * m] = 1.0
        pert = StateSpace(sys.A, dB.reshape(m, n).T, sys.C, dD.reshape(m, l).T)
        J[:, p] = pert.impulse(nb).y[:, out, :].T.ravel()
    np.testing.assert_allclose(model.covariance, J @ cov @ J.T, rtol=1e-10, atol=1e-15)


def test_fir_from_a_continuous_time_model_is_refused_with_the_fix():
    from plantwise.combine import fir_from_statespace
    from plantwise.models import StateSpace

    sys = StateSpace([[-1.0]], [[1.0]], [[1.0]], Ts=None)
    with pytest.raises(ModelError, match=r"discretize"):
        fir_from_statespace(sys, np.eye(2), 3)
    discrete = fir_from_statespace(sys.discretize(0.2), np.eye(2), 3)
    assert discrete.Ts == 0.2
