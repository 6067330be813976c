"""First-order (delta-method) uncertainty of plant-wide responses through the sparse interconnection."""

from __future__ import annotations

import numpy as np
import pytest

from plantwise.combine import delta_method, monte_carlo_response, plant_response, propagate
from plantwise.errors import StabilityError, StructureError
from plantwise.models import ARMAX, ARX, OE, PolynomialModel, StateSpace
from plantwise.plant import Plant
from plantwise.workflows.boiler_house import boiler_house
from plantwise.workflows.steam_network import network_spec, steam_network
from support.small_plants import five_unit_loop as _five

OMEGA = np.array([0.02, 0.3, 1.1, 2.9])


def _mixed():
    """Every kind of unit: MISO OE with equal F values, A and F together, ARMAX, an integrator closed by
    a loop, a fixed ARX, a fixed state-space unit with feedthrough; direct w -> z terms, two outputs."""
    p = Plant(Ts=0.5)
    p.add_input("w1", "w2")
    p.add_submodel("O", OE(b=[[0.5, 0.2], [0.3]], f=[[1, -0.5], [1, -0.5]], nk=[1, 0], Ts=0.5,
                           covariance=0.01 * np.eye(5), input_names=["a", "b"], output_names=["y"]))
    p.add_submodel("P", PolynomialModel(a=[1, -0.4], b=[[0.7], [0.2, 0.1]], f=[[1, -0.3], [1.0]], nk=[1, 2], Ts=0.5,
                                        covariance=0.004 * np.eye(5), input_names=["a", "b"], output_names=["y"]))
    p.add_submodel("X", ARMAX(a=[1, -0.6], b=[[0.4]], c=[1, 0.3], Ts=0.5, covariance=0.01 * np.eye(3),
                              input_names=["u"], output_names=["y"]))
    p.add_submodel("I", ARX(a=[1, -1], b=[[0.2]], Ts=0.5, covariance=[[1e-4, 0], [0, 1e-4]],
                            input_names=["u"], output_names=["y"]))
    p.add_submodel("N", ARX(a=[1, -0.2], b=[[1.0]], Ts=0.5, input_names=["u"], output_names=["y"]))
    p.add_submodel("S", StateSpace([[0.7, 0.1], [0.0, 0.5]], [[1.0], [0.5]], [[0.3, 0.2]], [[0.4]], Ts=0.5,
                                   input_names=["u"], output_names=["y"]))
    p.connect("O.a", "w1 - 0.5*X.y")
    p.connect("O.b", "w2")
    p.connect("P.a", "O.y")
    p.connect("P.b", "w1 + S.y")
    p.connect("X.u", "P.y")
    p.connect("I.u", "X.y - 0.8*I.y + w2")
    p.connect("N.u", "I.y")
    p.connect("S.u", "N.y")
    p.add_output("z1", "S.y + 2*w1")
    p.add_output("z2", "I.y")
    return p


def _frozen(plant, keep=()):
    """The plant with every polynomial unit but ``keep`` stripped of its covariance."""
    out = plant.copy()
    for name in out.active_submodels:
        model = out[name].polynomial
        if model is not None and name not in keep:
            out.replace_submodel(name, model.with_parameters(model.parameters))
    return out


@pytest.mark.parametrize("build", [_five, _mixed, lambda: steam_network(network_spec(houses=2)),
                                   lambda: boiler_house(Ts=None)], ids=["five", "mixed", "steam", "continuous"])
def test_sparse_response_equals_the_assembled_global_model(build):
    plant = build()
    dcgain, response = plant_response(plant, OMEGA)
    model = plant.global_model(sparse=False)
    np.testing.assert_allclose(dcgain, model.dcgain(), rtol=1e-10, atol=1e-10 * np.max(np.abs(dcgain)))
    reference = model.freqresp(OMEGA).response
    np.testing.assert_allclose(response, reference, rtol=1e-10, atol=1e-10 * np.max(np.abs(reference)))
    result = delta_method(plant, OMEGA)
    np.testing.assert_array_equal(result.dcgain, dcgain)
    np.testing.assert_array_equal(result.response, response)


def test_first_order_covariance_equals_the_finite_difference_gradient():
    """With a rank-one covariance v v^T on one unit, Cov(Re T, Im T) = (dT/dtheta v)(dT/dtheta v)^T."""
    plant = _mixed()
    rng = np.random.default_rng(1)
    eps = 1e-6
    for name in ("O", "P", "X", "I"):
        model = plant[name].polynomial
        v = rng.normal(size=model.n_params)
        one = _frozen(plant)
        one.replace_submodel(name, model.with_parameters(model.parameters, covariance=np.outer(v, v),
                                                         noise_variance=1.0))
        result = delta_method(one, OMEGA)
        assert result.uncertain_units == (name,)
        shifted = []
        for sign in (1.0, -1.0):
            moved = one.copy()
            moved.replace_submodel(name, model.with_parameters(model.parameters + sign * eps * v))
            shifted.append(plant_response(moved, OMEGA))
        g_dc = (shifted[0][0] - shifted[1][0]) / (2 * eps)
        g = (shifted[0][1] - shifted[1][1]) / (2 * eps)
        tol = 1e-7 * max(1.0, np.max(np.abs(g)) ** 2)
        np.testing.assert_allclose(result.dcgain_std, np.abs(g_dc), atol=1e-7 * max(1.0, np.max(np.abs(g_dc))))
        np.testing.assert_allclose(result.response_covariance[..., 0, 0], g.real**2, atol=tol)
        np.testing.assert_allclose(result.response_covariance[..., 1, 1], g.imag**2, atol=tol)
        np.testing.assert_allclose(result.response_covariance[..., 0, 1], g.real * g.imag, atol=tol)


def test_adjoint_and_forward_gradients_agree():
    """Two outputs and one uncertain unit: forward solves from the unit's row; one output: the adjoint."""
    plant = _frozen(_mixed(), keep=("P",))
    forward = delta_method(plant, OMEGA)
    adjoint = delta_method(plant, OMEGA, outputs=["z1"])
    np.testing.assert_allclose(adjoint.response_covariance[:, 0], forward.response_covariance[:, 0], rtol=1e-10,
                               atol=1e-14)
    np.testing.assert_allclose(adjoint.dcgain_std[0], forward.dcgain_std[0], rtol=1e-10)


def test_units_without_covariance_and_state_space_units_are_fixed():
    result = delta_method(_mixed(), [])
    assert result.uncertain_units == ("O", "P", "X", "I")
    assert set(result.fixed_units) == {"N", "S"}
    assert result.omega.size == 0 and result.response.shape == (0, 2, 2)
    fixed = delta_method(_frozen(_mixed()), OMEGA)
    assert fixed.uncertain_units == ()
    np.testing.assert_array_equal(fixed.dcgain_std, 0.0)
    np.testing.assert_array_equal(fixed.response_std, 0.0)


def test_delta_method_equals_the_exact_propagation_to_first_order():
    """Against propagate: its first-order (simple) DC variance to rounding; its exact (proper) variance to
    O(sigma^2) relative (100-fold smaller when the parameter stds shrink 10-fold) and its exact mean to a
    bias of O(sigma^2), i.e. O(sigma) in units of the std (10-fold smaller)."""
    errors = []
    for scale in (0.1, 0.01):
        plant = _five(scale)
        result = delta_method(plant, OMEGA)
        exact = propagate(plant)
        tf_simple, tf_proper = exact.simple[("w", "z")], exact.proper[("w", "z")]
        np.testing.assert_allclose(result.dcgain_std[0, 0] ** 2, tf_simple.dcgain_variance()[0, 0], rtol=1e-9)
        np.testing.assert_allclose(result.dcgain[0, 0], plant.global_model().dcgain()[0, 0], rtol=1e-12)
        var = result.dcgain_std[0, 0] ** 2
        errors.append((abs(tf_proper.dcgain_variance()[0, 0] - var) / var,
                       abs(tf_proper.dcgain()[0, 0] - result.dcgain[0, 0]) / result.dcgain_std[0, 0]))
        freq = tf_simple.freqresp(OMEGA)
        np.testing.assert_allclose(result.response_covariance[:, 0, 0], freq.covariance[:, 0, 0], rtol=1e-7,
                                   atol=1e-12 * np.max(np.abs(freq.covariance)))
    (var_1, mean_1), (var_2, mean_2) = errors
    assert var_1 < 0.05 and var_2 < 1e-3 and var_2 < 0.02 * var_1
    assert mean_2 < 0.01 and mean_2 < 0.15 * mean_1


def test_delta_method_std_agrees_with_a_large_monte_carlo():
    """Small uncertainty (1 % parameter stds, 0.1 % on the integrator I, whose closed-loop pole 0.84 moves by
    the whole change of a1 + 0.16): the first-order stds within 10 % of 4000 draws.

    With 4000 draws the relative standard error of a sample std is 1/sqrt(2 * 3999) = 1.1 %, so 10 %
    is 9 standard errors: the check fails by chance with probability below 1e-15 per entry.
    """
    plant = _mixed()
    for name in plant.active_submodels:
        model = plant[name].polynomial
        if model is not None and model.has_covariance:
            scale = (0.001 if name == "I" else 0.01) * np.abs(model.parameters) + 1e-4
            plant.replace_submodel(name, model.with_parameters(model.parameters, covariance=np.diag(scale**2),
                                                               noise_variance=1.0))
    delta = delta_method(plant, OMEGA)
    mc = monte_carlo_response(plant, 4000, OMEGA, rng=3, batch_size=1000)
    assert mc.method == "monte carlo" and mc.draws == 4000
    np.testing.assert_allclose(mc.dcgain_std, delta.dcgain_std, rtol=0.1)
    np.testing.assert_allclose(mc.response_std, delta.response_std, rtol=0.1)
    np.testing.assert_allclose(mc.dcgain, delta.dcgain, atol=0.2 * np.max(delta.dcgain_std))
    band = delta.frequency_response().magnitude_band(0.95)
    assert np.all(band[0] <= np.abs(delta.response)) and np.all(np.abs(delta.response) <= band[1])


def test_monte_carlo_is_reproducible_and_batch_and_client_independent():
    plant = _five(0.1)
    one = monte_carlo_response(plant, 60, OMEGA[:2], rng=7, batch_size=20)
    again = monte_carlo_response(plant, 60, OMEGA[:2], rng=7, batch_size=20)
    np.testing.assert_array_equal(one.dcgain_std, again.dcgain_std)
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp://",
                                 host="127.0.0.1", dashboard_address="127.0.0.1:0") as cluster,
        distributed.Client(cluster) as client,
    ):
        on_dask = monte_carlo_response(plant, 60, OMEGA[:2], rng=7, batch_size=20, client=client)
    np.testing.assert_allclose(on_dask.dcgain, one.dcgain, rtol=1e-12)
    np.testing.assert_allclose(on_dask.response_covariance, one.response_covariance, rtol=1e-9, atol=1e-15)


def test_integrating_plant_and_bad_names_raise_package_errors():
    p = Plant(Ts=1.0)
    p.add_input("w")
    p.add_submodel("I", ARX(a=[1, -1], b=[[0.2]], covariance=1e-4 * np.eye(2), input_names=["u"],
                            output_names=["y"]))
    p.connect("I.u", "w")
    p.add_output("z", "I.y")
    with pytest.raises(StabilityError, match="integrates"):
        delta_method(p, OMEGA)
    with pytest.raises(StructureError, match="outputs"):
        delta_method(_five(), OMEGA, outputs=["nope"])
    with pytest.raises(StructureError, match="Plant"):
        delta_method("plant")
