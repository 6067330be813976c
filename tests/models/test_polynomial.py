"""Polynomial models: prediction, realization, frequency response, uncertainty, storage."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import signal

from plantwise.data import IOData
from plantwise.errors import DataError, ModelError, NumericalError
from plantwise.models import ARMAX, ARX, FIR, OE, PolynomialModel

ARX2 = ARX(a=[1.0, -1.2, 0.5], b=[[0.5, 0.3], [1.0]], nk=[1, 0], input_names=["FF", "p"], output_names=["SF"])
ARMAX2 = ARMAX(a=[1.0, -0.7], b=[[1.0, 0.4]], c=[1.0, 0.5, 0.2], nk=2)
OE2 = OE(b=[[1.0], [0.5, 0.5]], f=[[1.0, -0.8], [1.0, -0.3, 0.1]], nk=[1, 1])
BJ = PolynomialModel(a=[1.0], b=[[0.7, 0.2]], c=[1.0, 0.3], d=[1.0, -0.6], f=[[1.0, -0.5]], nk=1)
MODELS = [ARX2, ARMAX2, OE2, BJ, FIR(b=[[1.0, 0.5, 0.25]], nk=0)]


def _data(model, n=300, seed=0):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((n, model.n_inputs))
    y = model.simulate(u, e=0.3 * rng.standard_normal(n))
    return y, u


def _naive_arx_prediction(model: ARX, y, u, k):
    """Iterate the ARX recursion k steps with e = 0 from measured outputs up to t - k."""
    n = len(y)
    a = model.a
    out = np.zeros(n)
    for t in range(n):
        known = {s: y[s] for s in range(max(0, t - k + 1))}
        for s in range(max(0, t - k + 1), t + 1):
            val = 0.0
            for i in range(1, a.size):
                if s - i >= 0:
                    val -= a[i] * known[s - i]
            for j, bj in enumerate(model.b):
                for i, coef in enumerate(bj):
                    lag = s - model.nk[j] - i
                    if lag >= 0:
                        val += coef * u[lag, j]
            known[s] = val
        out[t] = known[t]
    return out


@pytest.mark.parametrize("k", [1, 2, 5])
def test_arx_k_step_prediction_matches_iterated_recursion(k):
    y, u = _data(ARX2, 80)
    np.testing.assert_allclose(ARX2.predict((y, u), horizon=k), _naive_arx_prediction(ARX2, y, u, k), atol=1e-10)


@pytest.mark.parametrize("model", [ARMAX2, OE2, BJ], ids=["armax", "oe", "bj"])
@pytest.mark.parametrize("k", [1, 3])
def test_k_step_prediction_error_is_sum_of_last_k_innovations(model, k):
    rng = np.random.default_rng(1)
    u = rng.standard_normal((400, model.n_inputs))
    e = rng.standard_normal(400)
    y = model.simulate(u, e=e)
    h_num, h_den = model.noise_transfer_function()
    impulse = np.zeros(k)
    impulse[0] = 1
    h_bar = signal.lfilter(h_num, h_den, impulse)
    expected = y - np.convolve(h_bar, e)[:400]
    np.testing.assert_allclose(model.predict((y, u), horizon=k), expected, atol=1e-9)


def test_prediction_without_horizon_is_simulation():
    y, u = _data(ARX2)
    np.testing.assert_allclose(ARX2.predict((y, u), horizon=None), ARX2.simulate(u))


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.structure)
def test_statespace_realization_simulates_like_the_polynomial_model(model):
    rng = np.random.default_rng(2)
    u = rng.standard_normal((200, model.n_inputs))
    e = rng.standard_normal(200)
    ss = model.to_statespace()
    np.testing.assert_allclose(ss.simulate(u)[:, 0], model.simulate(u), atol=1e-10)
    ss_noise = model.to_statespace(noise=True)
    assert ss_noise.input_names[-1] == "e"
    np.testing.assert_allclose(ss_noise.simulate(np.column_stack([u, e]))[:, 0], model.simulate(u, e=e), atol=1e-10)


def test_arx_realization_shares_states_between_inputs_and_noise():
    ss = ARX2.to_statespace(noise=True)
    assert ss.n_states == 2
    np.testing.assert_allclose(np.sort(np.abs(ss.poles())), np.sort(np.abs(np.roots(ARX2.a))))


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.structure)
def test_frequency_response_agrees_with_python_control(model):
    omega = np.linspace(0.01, np.pi, 50)
    ours = model.freqresp(omega).response
    theirs = model.to_control().frequency_response(omega)
    theirs = np.moveaxis(np.asarray(theirs.complex).reshape(1, model.n_inputs, -1), -1, 0)
    np.testing.assert_allclose(ours, theirs, rtol=1e-10, atol=1e-12)
    ss = model.to_statespace().freqresp(omega).response
    np.testing.assert_allclose(ours, ss, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("model", [ARX2, OE2, BJ], ids=["arx", "oe", "bj"])
def test_frequency_response_covariance_matches_finite_difference_jacobian(model):
    rng = np.random.default_rng(3)
    d = model.n_params
    root = rng.standard_normal((d, d)) * 0.01
    uncertain = model.with_parameters(model.parameters, covariance=root @ root.T + 1e-6 * np.eye(d),
                                      noise_variance=2.0)
    omega = np.array([0.1, 0.7, 2.0])
    h = 1e-7
    jac = np.zeros((omega.size, model.n_inputs, 2, d))
    for i in range(d):
        step = np.zeros(d)
        step[i] = h
        plus = model.with_parameters(model.parameters + step).freqresp(omega).response[:, 0]
        minus = model.with_parameters(model.parameters - step).freqresp(omega).response[:, 0]
        diff = (plus - minus) / (2 * h)
        jac[:, :, 0, i], jac[:, :, 1, i] = diff.real, diff.imag
    expected = np.einsum("wmid,de,wmje->wmij", jac, uncertain.covariance, jac)
    np.testing.assert_allclose(uncertain.freqresp(omega).covariance[:, 0], expected, rtol=1e-5, atol=1e-14)


def test_magnitude_band_contains_the_nominal_response():
    model = ARX2.with_parameters(ARX2.parameters, covariance=1e-3 * np.eye(ARX2.n_params))
    resp = model.freqresp(np.linspace(0.01, 3, 20))
    lo, hi = resp.magnitude_band(0.99)
    assert np.all(lo <= resp.magnitude) and np.all(resp.magnitude <= hi)
    assert np.all(hi - lo > 0)


def test_parameter_draws_have_the_model_mean_and_covariance():
    cov = np.diag([2.0, 1.0, 1.5, 0.5, 0.8])
    cov[0, 1] = cov[1, 0] = 0.5
    cov[1, 2] = cov[2, 1] = 0.2
    model = ARX2.with_parameters(ARX2.parameters, covariance=cov, noise_variance=0.01)
    draws = model.sample(20000, np.random.default_rng(4))
    # Sample mean within 4.5 standard errors; covariance within 5 %.
    se = np.sqrt(np.diag(model.covariance) / 20000)
    assert np.all(np.abs(draws.mean(axis=0) - model.parameters) < 4.5 * se)
    np.testing.assert_allclose(np.cov(draws, rowvar=False), model.covariance, rtol=0.05, atol=2e-4)
    np.testing.assert_array_equal(model.sample(5, np.random.default_rng(9)), model.sample(5, 9))


def test_sampled_models_keep_structure_and_drop_covariance():
    model = ARX2.with_parameters(ARX2.parameters, covariance=np.eye(5))
    drawn = model.sample_models(3, 0)
    assert all(isinstance(m, ARX) and m.nb == ARX2.nb and not m.has_covariance for m in drawn)


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.structure)
def test_json_round_trip_is_exact(model):
    model = model.with_parameters(model.parameters, covariance=np.eye(model.n_params), noise_variance=0.3)
    restored = PolynomialModel.from_dict(json.loads(json.dumps(model.to_dict())))
    assert type(restored) is type(model)
    np.testing.assert_array_equal(restored.parameters, model.parameters)
    np.testing.assert_array_equal(restored.normalized_covariance, model.normalized_covariance)
    assert restored.nk == model.nk and restored.input_names == model.input_names


def test_parameter_names_follow_getpvec_order():
    assert ARX2.parameter_names == ("a1", "a2", "b[FF]1", "b[FF]2", "b[p]0")
    assert BJ.parameter_names == ("b[u0]1", "b[u0]2", "c1", "d1", "f[u0]1")


def test_compare_uses_named_channels_of_iodata():
    y, u = _data(ARX2, 500)
    data = IOData(np.column_stack([y, np.arange(500.0)]), u[:, ::-1], output_names=["SF", "T"],
                  input_names=["p", "FF"])
    fit = ARX2.compare(data, horizon=1)
    assert fit == pytest.approx(ARX2.compare((y, u), horizon=1))
    assert 0 < fit < 100


# ---------------------------------------------------------------- bad input
def test_non_monic_denominator_is_rejected():
    with pytest.raises(ModelError, match="monic"):
        ARX(a=[2.0, 1.0], b=[[1.0]])


def test_arx_refuses_a_noise_polynomial():
    with pytest.raises(ModelError, match="fixes C = 1"):
        ARX(a=[1.0, 0.5], b=[[1.0]], c=[1.0, 0.3])


def test_covariance_of_wrong_size_is_rejected():
    with pytest.raises(DataError, match="shape"):
        ARX2.with_parameters(ARX2.parameters, covariance=np.eye(3))


def test_non_psd_covariance_is_rejected():
    bad = np.diag([1.0, 1.0, -1.0, 1.0, 1.0])
    with pytest.raises(NumericalError, match="positive semidefinite"):
        ARX2.with_parameters(ARX2.parameters, covariance=bad)


def test_missing_covariance_is_explained():
    with pytest.raises(ModelError, match="no parameter covariance"):
        ARX2.std


def test_wrong_number_of_input_channels_is_rejected():
    with pytest.raises(DataError, match="model has 2 inputs"):
        ARX2.simulate(np.ones((10, 3)))


def test_negative_delay_is_rejected():
    with pytest.raises(ModelError, match="nk"):
        ARX(a=[1.0], b=[[1.0]], nk=-1)


def test_theta_of_wrong_length_is_rejected():
    with pytest.raises(ModelError, match="5 entries"):
        ARX2.with_parameters(np.ones(4))


def test_malformed_description_names_the_missing_field():
    values = ARX2.to_dict()
    del values["nk"]
    with pytest.raises(ModelError, match="'nk'"):
        PolynomialModel.from_dict(values)


def test_with_parameters_keeps_structure_copies_theta_and_rejects_bad_values():
    model = ARX(a=[1, -0.5], b=[[1.0, 0.3]], nk=1, Ts=0.5, input_names=["valve"], output_names=["level"],
                noise_variance=0.2)
    theta = np.array([-0.7, 2.0, 0.1])
    new = model.with_parameters(theta, covariance=np.eye(3))
    theta[:] = 0.0
    np.testing.assert_array_equal(new.parameters, [-0.7, 2.0, 0.1])
    assert (new.Ts, new.input_names, new.output_names, new.nk) == (0.5, ("valve",), ("level",), (1,))
    assert new.noise_variance == 0.2 and new.provenance is None
    np.testing.assert_array_equal(new.normalized_covariance, np.eye(3))
    np.testing.assert_allclose(new.simulate(np.ones((5, 1))),
                               ARX(a=[1, -0.7], b=[[2.0, 0.1]], nk=1).simulate(np.ones((5, 1))))
    with pytest.raises(ModelError, match="NaN or inf"):
        model.with_parameters([np.nan, 1.0, 0.0])
    with pytest.raises(ModelError, match="noise_variance"):
        model.with_parameters([0.1, 1.0, 0.0], noise_variance=-1.0)
    with pytest.raises(NumericalError, match="positive semidefinite"):
        model.with_parameters([0.1, 1.0, 0.0], covariance=-np.eye(3))
