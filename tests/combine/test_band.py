"""Band-limited equivalent data: the steady-state oracle, the floor, OE sources, Steiglitz-McBride, bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from plantwise.combine import band_data, merge, merge_floor
from plantwise.combine.band import band_rows
from plantwise.data import IOData
from plantwise.data.spectrum import excitation_spectrum
from plantwise.errors import ModelError, NumericalError, PlantwiseWarning
from plantwise.identify import arx, oe
from plantwise.identify.arx import arx_regressor
from plantwise.models import ARX, OE

TS = 0.2
TRUE = ARX(a=[1.0, -1.2, 0.5], b=[[0.8, 0.3]], nk=1, Ts=TS)


def _band_experiment(lo: float, hi: float, seed: int, n: int = 400, noise: float = 0.05) -> IOData:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * TS
    u = sum(np.cos(w * t + rng.uniform(0, 2 * np.pi)) for w in np.linspace(lo, hi, 8))
    y = TRUE.simulate(u[:, None], e=noise * rng.standard_normal(n))
    return IOData(y, u, Ts=TS)


def test_band_rows_are_the_gram_of_a_steady_state_sinusoid_record():
    # one sinusoid on the DFT grid of a 400-sample window: the regressor Gram over whole periods
    # of the steady-state record is exactly what the two band rows give
    L, k, p = 400, 37, 2.5
    omega = 2 * np.pi * k / (L * TS)
    t = np.arange(3 * L)
    u = np.sqrt(p) * np.cos(omega * TS * t + 0.3)
    y = TRUE.simulate(u[:, None])
    phi, target = arx_regressor(y, u[:, None], 3, [2], [2])
    phi, target = phi[-L:], target[-L:]  # transient gone after 2 L samples
    G = TRUE.freqresp(np.array([omega])).response[0, 0, 0]
    Z, b = band_rows(np.array([omega]), np.array([0]), np.array([p]), np.array([G]), TS, 1, 3, [2], [2])
    np.testing.assert_allclose(L * Z.T @ Z, phi.T @ phi, rtol=1e-8, atol=1e-8 * L * p)
    np.testing.assert_allclose(L * Z.T @ b, phi.T @ target, rtol=1e-8, atol=1e-8 * L * p)


def test_the_floor_of_sources_in_the_class_is_the_system():
    sources = [arx(_band_experiment(lo, hi, s), (2, 2, 1)).model for s, (lo, hi) in enumerate([(0.3, 1.0), (2.0, 4.0)])]
    # records through the true system in its own structure: least squares returns it exactly
    spectra = [excitation_spectrum(_band_experiment(0.3, 1.0, 0).u, TS), excitation_spectrum(
        _band_experiment(2.0, 4.0, 1).u, TS)]
    floor = merge_floor([TRUE, TRUE], (2, [2], [1]), spectra=spectra, weights=[1.0, 1.0])
    np.testing.assert_allclose(floor.parameters, TRUE.parameters, atol=1e-9)
    result = merge(sources, structure=(3, [3], [1]))
    assert result.floor is not None and result.floor_gap < 0.2
    assert {s["construction"] for s in result.model.provenance.sources} == {"band"}
    assert {s["spectrum"] for s in result.model.provenance.sources} == {"recorded"}


def test_merged_covariance_matches_monte_carlo_over_the_sources_uncertainty():
    # merge 200 pairs of independent estimates (ARX(1, 2) into ARX(2, 2)): the spread of the merged
    # parameters against the propagated covariance (diagonal within 25 %: 200 runs give a relative
    # standard error of sqrt(2 / 200) = 10 % on a variance)
    merged, covs = [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlantwiseWarning)
        for seed in range(200):
            a = arx(_band_experiment(0.2, 1.5, 2 * seed, noise=0.2), (2, 2, 1)).model
            b = arx(_band_experiment(1.0, 3.0, 2 * seed + 1, noise=0.2), (3, 3, 1)).model
            r = merge([a, b], structure=(2, [2], [1]))
            merged.append(r.model.parameters)
            covs.append(np.diag(r.model.covariance))
    empirical = np.var(np.array(merged), axis=0, ddof=1)
    np.testing.assert_allclose(empirical, np.median(covs, axis=0), rtol=0.25)


def test_an_output_error_source_merges_into_arx_and_steiglitz_mcbride_keeps_an_exact_fit():
    data = _band_experiment(0.3, 2.5, 5, n=2000, noise=0.0)
    true_oe = OE(b=[[0.8, 0.3]], f=[[1.0, -1.2, 0.5]], nk=1, Ts=TS, noise_variance=1e-4)
    spectrum = excitation_spectrum(data.u, TS)
    result = merge([true_oe, true_oe], structure=(2, [2], [1]), spectra=[spectrum, spectrum],
                   steiglitz_mcbride=True)
    np.testing.assert_allclose(result.model.parameters, TRUE.parameters, atol=1e-8)
    assert 1 <= result.passes <= 10
    noisy = _band_experiment(0.3, 2.5, 6, n=2000, noise=0.05)
    fitted = oe(noisy, ([2], [2], [1])).model  # records its spectrum: merges with an ARX of other data
    other = arx(_band_experiment(0.5, 3.0, 7, n=2000, noise=0.05), (2, 2, 1)).model
    result = merge([fitted, other], structure=(2, [2], [1]))
    np.testing.assert_allclose(result.model.parameters, TRUE.parameters, atol=0.05)
    assert result.model.provenance.sources[0]["structure"] == "oe"


def test_sources_without_spectrum_warn_or_are_refused():
    model = arx(_band_experiment(0.3, 1.0, 7), (2, 2, 1)).model
    bare = model.with_parameters(model.parameters, covariance=model.normalized_covariance)
    with pytest.warns(PlantwiseWarning, match="no excitation spectrum"):
        data = band_data(bare)
    assert data.spectrum_source == "estimated"
    oe_model = OE(b=[[0.8]], f=[[1.0, -0.5]], nk=1, Ts=TS)
    with pytest.raises(ModelError, match="without an excitation spectrum"):
        band_data(oe_model)
    with pytest.raises(ModelError, match="inputs"):
        band_data(model, spectrum=excitation_spectrum(np.ones((50, 2)) + np.arange(100).reshape(50, 2), TS))


def test_zero_noise_variance_needs_weights_and_bands_that_miss_the_target_are_refused():
    model = arx(_band_experiment(0.3, 1.0, 8), (2, 2, 1)).model
    silent = model.with_parameters(model.parameters, covariance=model.normalized_covariance, noise_variance=0.0,
                                   provenance=model.provenance)
    with pytest.raises(ModelError, match="weights="):
        merge([silent, model], structure=(1, [2], [1]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlantwiseWarning)  # a first-order target of a second-order unit
        assert merge([silent, model], structure=(1, [2], [1]), weights=[1.0, 1.0]).model.n_params == 3
    with pytest.raises(NumericalError, match="bands cover"):
        merge([model, model], structure=(6, [6], [1]))
    with pytest.raises(ModelError, match="weights must be"):
        merge([model, model], weights=[1.0, -1.0])


def test_an_output_error_target_recovers_the_system_from_sources_in_its_class():
    true_oe = OE(b=[[0.8, 0.3]], f=[[1.0, -1.2, 0.5]], nk=1, Ts=TS, noise_variance=1e-4)
    low, high = (excitation_spectrum(_band_experiment(lo, hi, s, n=2000).u, TS)
                 for s, (lo, hi) in enumerate([(0.2, 1.0), (1.5, 4.0)]))
    cov = 1e-6 * np.eye(4)
    source = true_oe.with_parameters(true_oe.parameters, covariance=cov)
    result = merge([source, source], structure=([2], [2], [1]), spectra=[low, high], target="oe")
    assert isinstance(result.model, OE)
    np.testing.assert_allclose(result.model.parameters, true_oe.parameters, atol=1e-8)
    assert result.consistency.consistent and result.passes >= 1


def test_output_error_merge_covariance_matches_monte_carlo():
    # an OE(2, 2) estimate and an ARX(2, 2) estimate of one system from experiments in different
    # bands, merged into OE(2, 2), 100 times: the spread of the merged parameters against the
    # propagated covariance (variances within 30 %: 100 runs give a 14 % standard error)
    merged, variances = [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlantwiseWarning)
        for seed in range(100):
            a = oe(_band_experiment(0.2, 1.5, 2 * seed, n=600, noise=0.1), ([2], [2], [1])).model
            b = arx(_band_experiment(1.0, 3.5, 2 * seed + 1, n=600, noise=0.1), (2, 2, 1)).model
            r = merge([a, b], structure=([2], [2], [1]), target="oe")
            merged.append(r.model.parameters)
            variances.append(np.diag(r.model.covariance))
    np.testing.assert_allclose(np.var(np.array(merged), axis=0, ddof=1), np.median(variances, axis=0), rtol=0.3)


def test_bad_lengths_passes_and_singular_covariances_get_clear_errors():
    model = arx(_band_experiment(0.3, 1.0, 9), (2, 2, 1)).model
    with pytest.raises(ModelError, match="length must be an integer"):
        merge([model, model], length=None)
    with pytest.raises(ModelError, match="steiglitz_mcbride must be >= 0"):
        merge([model, model], steiglitz_mcbride=-1)
    singular = model.with_parameters(model.parameters, covariance=np.zeros((4, 4)))
    from plantwise.combine import merge_parameters

    with pytest.raises(NumericalError, match="singular"):
        merge_parameters([singular, model])
