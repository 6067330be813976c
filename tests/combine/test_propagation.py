"""Plant-wide transfer functions of uncertain submodels: co-simulation, Monte Carlo and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from plantwise.combine import convolve_pair, monte_carlo, propagate
from plantwise.errors import AlgebraicLoopError, ModelError, NumericalError
from plantwise.models import ARX, FIR, UncertainTransferFunction
from plantwise.plant import Plant
from support.small_plants import five_unit_loop
from support.small_plants import uncertain_arx as _arx

Z_LIMIT = 4.0
OMEGA = np.linspace(0.05, 3.0, 7)


def _five(cross=0.015):
    """The five-unit loop with a cross-covariance ``cross`` between M2 and M3."""
    return five_unit_loop(), {("M2", "M3"): np.array([[cross, 0.5 * cross], [0.5 * cross, cross]])}


def _mimo():
    """Two inputs, two outputs, a MISO unit, direct feedthrough in series and a direct w -> z term."""
    p = Plant(Ts=1.0)
    p.add_input("w1", "w2")
    p.add_submodel("G", _arx([1, -0.7], [[0.5, 0.2], [1.0]], nk=[1, 2], inputs=("a", "b")))
    p.add_submodel("F", FIR(b=[[0.3, 0.4, 0.1]], nk=0, Ts=1.0, covariance=0.01 * np.eye(3), noise_variance=1.0,
                            input_names=["u"], output_names=["y"]))
    p.add_submodel("H", _arx([1, -0.2, 0.1], [0.4], nk=1))
    p.connect("G.a", "w1 - 0.5*H.y")
    p.connect("G.b", "w2")
    p.connect("F.u", "G.y")
    p.connect("H.u", "F.y + w2")
    p.add_output("z1", "F.y + 2*w1")
    p.add_output("z2", "H.y")
    return p


def _with_draw(plant, rng):
    """The plant with every polynomial submodel replaced by one draw of its parameters."""
    out = plant.copy()
    for name in out.active_submodels:
        model = out[name].polynomial
        draw = rng.multivariate_normal(model.parameters, model.covariance)
        out.replace_submodel(name, model.with_parameters(draw, covariance=model.normalized_covariance,
                                                         noise_variance=model.noise_variance))
    return out


@pytest.mark.parametrize("build", [lambda: _five()[0], _mimo])
def test_simple_connection_is_the_transfer_function_of_the_assembled_state_space(build):
    plant = build()
    rng = np.random.default_rng(0)
    for _ in range(3):
        drawn = _with_draw(plant, rng)
        result = propagate(drawn)
        G = drawn.global_model().freqresp(OMEGA).response
        for k, w in enumerate(drawn.inputs):
            for l, z in enumerate(drawn.outputs):
                tf = result.simple[(w, z)]
                np.testing.assert_allclose(tf.freqresp(OMEGA).response[:, 0, 0], G[:, l, k], rtol=1e-9, atol=1e-12)


def test_channels_keep_only_units_on_a_path():
    result = propagate(_mimo())
    assert set(result.channels) == {(w, z) for w in ("w1", "w2") for z in ("z1", "z2")}
    # w2 reaches z2 through G, F, H and through H directly; the loop H -> G -> F -> H is kept.
    assert len(result.proper[("w2", "z2")].den) == 1 + 1 + 2 + 2  # A_G A_H and the loop's B products
    assert result.proper[("w1", "z1")].den[0] == pytest.approx(1.0)


def test_independent_submodels_give_exact_means_by_the_simple_connection():
    plant, _ = _five()
    result = propagate(plant)
    tf, simple = result.proper[("w", "z")], result.simple[("w", "z")]
    np.testing.assert_allclose(tf.num, simple.num, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(tf.den, simple.den, rtol=1e-12, atol=1e-14)
    assert np.max(np.abs(tf.covariance - simple.covariance)) > 1e-4  # but not the covariance


def test_series_of_two_firs_matches_the_two_vector_formula():
    p = Plant(Ts=1.0)
    p.add_input("w")
    c1, c2 = np.array([[0.02, 0.01], [0.01, 0.03]]), np.diag([0.01, 0.02, 0.04])
    p.add_submodel("A", FIR(b=[[1.0, 0.5]], nk=0, Ts=1.0, covariance=c1, noise_variance=1.0, input_names=["u"],
                               output_names=["y"]))
    p.add_submodel("B", FIR(b=[[0.2, -0.4, 0.3]], nk=1, Ts=1.0, covariance=c2, noise_variance=1.0, input_names=["u"],
                               output_names=["y"]))
    p.connect("A.u", "w")
    p.connect("B.u", "A.y")
    p.add_output("z", "B.y")
    cross = np.array([[0.005, 0.0, 0.002], [0.0, 0.004, 0.0]])
    tf = propagate(p, {("A", "B"): cross}).proper[("w", "z")]
    joint = np.block([[c1, cross], [cross.T, c2]])
    mean, cov = convolve_pair(np.r_[1.0, 0.5, 0.2, -0.4, 0.3], joint, (2, 3))
    np.testing.assert_allclose(tf.num, np.r_[0.0, mean], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(tf.covariance[1:5, 1:5], cov, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(tf.den, [1.0])


def test_proper_connection_agrees_with_monte_carlo_and_the_simple_one_is_biased():
    plant, cross = _five()
    result = propagate(plant, cross)
    mc = monte_carlo(plant, 400_000, rng=1, cross_covariances=cross, batch_size=100_000)
    key = ("w", "z")
    tf, simple = result.proper[key], result.simple[key]
    random = mc.se_mean[key] > 0
    assert np.count_nonzero(~random) == 4  # num[0..2] = 0 (three unit delays) and den[0] = 1 are deterministic
    z_mean = (np.r_[tf.num, tf.den] - mc.mean[key])[random] / mc.se_mean[key][random]
    z_std = (np.sqrt(np.diag(tf.covariance)) - mc.std(key))[random] / mc.se_std[key][random]
    z_simple = (np.r_[simple.num, simple.den] - mc.mean[key])[random] / mc.se_mean[key][random]
    assert np.max(np.abs(z_mean)) < Z_LIMIT
    assert np.max(np.abs(z_std)) < Z_LIMIT
    assert np.max(np.abs(z_simple)) > 5 * Z_LIMIT
    assert mc.samples[key].shape == (2000, tf.num.size + tf.den.size)


def test_monte_carlo_is_reproducible_and_batch_independent():
    plant, cross = _five()
    a = monte_carlo(plant, 5000, rng=3, cross_covariances=cross, batch_size=5000)
    b = monte_carlo(plant, 5000, rng=3, cross_covariances=cross, batch_size=5000)
    np.testing.assert_array_equal(a.mean[("w", "z")], b.mean[("w", "z")])
    c = monte_carlo(plant, 5000, rng=3, cross_covariances=cross, batch_size=1000)
    assert c.samples[("w", "z")].shape[0] == 2000
    assert np.max(np.abs(c.mean[("w", "z")] - a.mean[("w", "z")]) / a.se_mean[("w", "z")].clip(1e-300)) < 10


def test_derived_quantities_are_first_order_in_the_coefficients():
    plant, cross = _five()
    tf = propagate(plant, cross).proper[("w", "z")]
    theta = np.r_[tf.num, tf.den]

    def numeric_jacobian(f):
        eps = 1e-6
        cols = []
        for k in range(theta.size):
            hi, lo = theta.copy(), theta.copy()
            hi[k] += eps
            lo[k] -= eps
            cols.append((f(hi) - f(lo)) / (2 * eps))
        return np.column_stack(cols)

    from scipy import signal

    n = tf.num.size
    J = numeric_jacobian(lambda t: signal.lfilter(t[:n], t[n:], np.ones(30)))
    response = tf.step(30)
    s, std = response.y[:, 0, 0], response.std[:, 0, 0]
    np.testing.assert_allclose(s, signal.lfilter(tf.num, tf.den, np.ones(30)), rtol=1e-12)
    np.testing.assert_allclose(std, np.sqrt(np.einsum("ti,ij,tj->t", J, tf.covariance, J)), rtol=1e-4, atol=1e-9)
    var = tf.dcgain_variance().item()
    g = numeric_jacobian(lambda t: np.array([t[:n].sum() / t[n:].sum()]))
    assert var == pytest.approx((g @ tf.covariance @ g.T).item(), rel=1e-4)
    # The second-order mean removes most of the bias of N(1)/D(1) that a Monte Carlo of the
    # coefficients' Gaussian shows (small uncertainty: the rest is of fourth order).
    small = UncertainTransferFunction(tf.num, tf.den, 0.05 * tf.covariance, tf.Ts)
    num_draws, den_draws = small.sample(400_000, rng=2)
    ratio = num_draws.sum(axis=1) / den_draws.sum(axis=1)
    se = ratio.std() / np.sqrt(ratio.size)
    first_order_bias = abs(tf.num.sum() / tf.den.sum() - ratio.mean())
    assert first_order_bias > 10 * se
    assert abs(small.dcgain().item() - ratio.mean()) < max(0.2 * first_order_bias, 4 * se)
    assert tf.pole_samples(50, rng=0).size == 50 * tf.poles().size


def test_plant_round_trip_keeps_polynomial_submodels():
    plant, cross = _five()
    again = Plant.from_dict(plant.to_dict())
    a, b = propagate(plant, cross).proper[("w", "z")], propagate(again, cross).proper[("w", "z")]
    np.testing.assert_allclose(a.covariance, b.covariance, rtol=1e-12)


def test_bad_input_raises_package_errors():
    plant, cross = _five()
    with pytest.raises(NumericalError, match="positive semidefinite"):
        propagate(plant, {("M2", "M3"): np.array([[0.5, 0.0], [0.0, 0.5]])})
    with pytest.raises(ModelError, match="shape"):
        propagate(plant, {("M2", "M3"): np.zeros((2, 3))})
    with pytest.raises(Exception, match="two different active submodels"):
        propagate(plant, {("M2", "M9"): np.zeros((2, 2))})
    ss = plant.copy()
    ss.replace_submodel("M5", plant["M5"].model)
    with pytest.raises(ModelError, match="StateSpace"):
        propagate(ss)
    no_cov = plant.copy()
    no_cov.replace_submodel("M2", ARX(a=[1, -0.5], b=[[0.5]], nk=1, Ts=1.0, input_names=["u"], output_names=["y"]))
    with pytest.raises(ModelError, match="covariance"):
        propagate(no_cov)
    with pytest.raises(ModelError, match="Ts"):
        plant.replace_submodel("M2", ARX(a=[1, -0.5], b=[[0.5]], nk=1, Ts=0.5, covariance=np.eye(2),
                                         input_names=["u"], output_names=["y"]))
    loop = Plant(Ts=1.0)
    loop.add_input("w")
    loop.add_submodel("P", _arx([1, -0.5], [1.0], nk=0))
    loop.add_submodel("Q", _arx([1, -0.2], [1.0], nk=0))
    loop.connect("P.u", "w + Q.y")
    loop.connect("Q.u", "P.y")
    loop.add_output("z", "P.y")
    with pytest.raises(AlgebraicLoopError, match="P"):
        propagate(loop)


def test_monte_carlo_on_dask_equals_the_serial_run():
    distributed = pytest.importorskip("distributed")
    plant, cross = _five()
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp://",
                                 host="127.0.0.1", dashboard_address="127.0.0.1:0") as cluster,
        distributed.Client(cluster) as client,
    ):
        on_dask = monte_carlo(plant, 20_000, rng=5, cross_covariances=cross, batch_size=5000, client=client)
    serial = monte_carlo(plant, 20_000, rng=5, cross_covariances=cross, batch_size=5000)
    np.testing.assert_allclose(on_dask.mean[("w", "z")], serial.mean[("w", "z")], rtol=1e-12, atol=1e-15)
    scale = np.max(np.abs(serial.covariance[("w", "z")]))
    np.testing.assert_allclose(on_dask.covariance[("w", "z")], serial.covariance[("w", "z")], rtol=1e-10,
                               atol=1e-12 * scale)


def test_monte_carlo_moments_stay_accurate_for_tiny_uncertainty():
    plant, cross = _five()
    tiny = plant.copy()
    for name in tiny.active_submodels:
        model = tiny[name].polynomial
        tiny.replace_submodel(name, model.with_parameters(model.parameters, covariance=1e-10 * model.normalized_covariance,
                                                          noise_variance=model.noise_variance))
    cross = {k: 1e-10 * v for k, v in cross.items()}
    tf = propagate(tiny, cross).proper[("w", "z")]
    mc = monte_carlo(tiny, 200_000, rng=4, cross_covariances=cross, batch_size=50_000)
    key = ("w", "z")
    random = mc.se_mean[key] > 0
    assert np.all(mc.se_std[key][random] > 0)
    z_std = (np.sqrt(np.diag(tf.covariance)) - mc.std(key))[random] / mc.se_std[key][random]
    z_mean = (np.r_[tf.num, tf.den] - mc.mean[key])[random] / mc.se_mean[key][random]
    assert np.max(np.abs(z_std)) < Z_LIMIT
    assert np.max(np.abs(z_mean)) < Z_LIMIT
