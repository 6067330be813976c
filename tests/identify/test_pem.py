"""Prediction-error estimation: OE, ARMAX, BJ and pem (gradients, coverage, convergence, bad input)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from plantwise.data import IOData
from plantwise.errors import ConvergenceError, ModelError, StructureError
from plantwise.identify import armax, bj, oe, pem, predict_k_step
from plantwise.identify.pem import _Structure
from plantwise.models import ARMAX, OE, PolynomialModel

TRUE = {
    "oe": OE(b=[[1.0, 0.5]], f=[[1.0, -1.5, 0.7]], nk=1),
    "armax": ARMAX(a=[1.0, -1.5, 0.7], b=[[1.0, 0.5]], c=[1.0, -0.5], nk=1),
    "bj": PolynomialModel(b=[[1.0, 0.5]], f=[[1.0, -1.5, 0.7]], c=[1.0, 0.3], d=[1.0, -0.9], nk=1),
}
ORDERS = {"oe": (2, 2, 1), "armax": (2, 2, 1, 1), "bj": (2, 1, 1, 2, 1)}
ESTIMATORS = {"oe": oe, "armax": armax, "bj": bj}


def _data(kind: str, N: int, rng: np.random.Generator, noise: float = 0.5) -> IOData:
    u = rng.standard_normal((N, 1))
    return IOData(TRUE[kind].simulate(u, e=noise * rng.standard_normal(N)), u)


def _assert_gradient(structure, theta, experiments):
    """The Jacobian of the prediction errors against central differences (step 1e-6)."""
    _, J = structure.errors(theta, experiments, jacobian=True)
    h = 1e-6
    for i in range(theta.size):
        step = np.zeros_like(theta)
        step[i] = h
        up, _ = structure.errors(theta + step, experiments, jacobian=False)
        down, _ = structure.errors(theta - step, experiments, jacobian=False)
        np.testing.assert_allclose(J[:, i], (up - down) / (2 * h), atol=1e-6, rtol=1e-5)


@pytest.mark.parametrize("kind", sorted(TRUE))
def test_the_analytic_gradient_equals_finite_differences(kind):
    data = _data(kind, 300, np.random.default_rng(0))
    structure = _Structure(TRUE[kind])
    theta = TRUE[kind].parameters * 0.95
    experiments = [(data.y[:, 0], data.u)]
    _assert_gradient(structure, theta, experiments)


@pytest.mark.parametrize("kind", sorted(TRUE))
def test_the_95_percent_intervals_cover_within_binomial_bounds(kind):
    # 100 runs of N = 600: each parameter's interval theta_hat +- 1.96 std must hold the truth in
    # about 95 of them; the binomial 99.9 % range for 100 runs at p = 0.95 is [87, 100].
    rng = np.random.default_rng(1)
    truth = TRUE[kind].parameters
    inside = np.zeros(truth.size)
    for _ in range(100):
        model = ESTIMATORS[kind](_data(kind, 600, rng), ORDERS[kind]).model
        inside += np.abs(model.parameters - truth) <= 1.96 * model.std
    low = stats.binom.ppf(0.0005, 100, 0.95)
    assert np.all(inside >= low), inside
    assert np.mean(inside) <= 99.5, inside  # intervals not grossly too wide either


def test_the_estimate_predicts_as_the_true_model_on_long_records():
    data = _data("bj", 20_000, np.random.default_rng(2))
    fit = bj(data, ORDERS["bj"])
    np.testing.assert_allclose(fit.model.parameters, TRUE["bj"].parameters, atol=0.03)
    assert fit.model.noise_variance == pytest.approx(0.25, rel=0.03)
    # the k-step predictor of the estimate (state-space form) equals the polynomial's own
    np.testing.assert_allclose(predict_k_step(fit, data[:500], 3)[:, 0], fit.model.predict(data[:500], 3), atol=1e-9)


def test_experiments_are_filtered_separately():
    rng = np.random.default_rng(3)
    first, second = _data("oe", 800, rng), _data("oe", 800, rng)
    both = oe(IOData.merge(first, second), ORDERS["oe"])
    glued = oe(IOData(np.vstack([first.y, second.y]), np.vstack([first.u, second.u])), ORDERS["oe"])
    assert both.model.parameters == pytest.approx(TRUE["oe"].parameters, abs=0.06)
    assert not np.allclose(both.model.parameters, glued.model.parameters, rtol=0, atol=1e-9)


def test_multi_start_keeps_the_best_start():
    data = _data("armax", 600, np.random.default_rng(4))
    one = armax(data, ORDERS["armax"])
    several = armax(data, ORDERS["armax"], starts=4, seed=5)
    assert several.diagnostics["starts"] == 5
    assert several.provenance.loss <= one.provenance.loss * (1 + 1e-9)


def test_a_run_that_does_not_converge_raises_with_the_best_iterate():
    data = _data("oe", 600, np.random.default_rng(6))
    start = OE(b=[[0.1, 0.0]], f=[[1.0, 0.0, 0.0]], nk=1)
    with pytest.raises(ConvergenceError, match="best iterate") as caught:
        pem(data, start, max_iterations=1, tolerance=1e-14)
    best = caught.value.best
    assert best.model.structure == "oe" and best.diagnostics["converged"] is False


def test_bad_structures_and_models_are_refused():
    data = _data("oe", 300, np.random.default_rng(7))
    with pytest.raises(StructureError, match="OE orders"):
        oe(data, (2,))
    with pytest.raises(ModelError, match="inputs"):
        pem(data, OE(b=[[1.0], [1.0]], f=[[1.0], [1.0]], nk=1))
    with pytest.raises(ModelError, match="polynomial model"):
        pem(data, "oe")


# ------------------------------------------------------------------ ssest
def _innovations_data(N: int, rng: np.random.Generator) -> IOData:
    from plantwise.models import StateSpace

    A = np.array([[1.5, -0.7], [1.0, 0.0]])
    B, C, K = np.array([[1.0], [0.0]]), np.array([[0.5, 0.3]]), np.array([[0.6], [0.2]])
    u, e = rng.standard_normal((N, 1)), 0.5 * rng.standard_normal((N, 1))
    return IOData(StateSpace(A, np.hstack([B, K]), C, np.array([[0.0, 1.0]])).simulate(np.hstack([u, e])), u)


def test_ssest_local_coordinates_have_the_identifiable_dimension_and_the_analytic_gradient():
    from plantwise.identify import subid
    from plantwise.identify.pem import _StateSpaceStructure

    data = _innovations_data(400, np.random.default_rng(8))
    start = subid(data, 2, horizon=6)
    m = start.model
    for feedthrough, expected in ((True, 2 * (1 + 2) + 1), (False, 2 * (1 + 2))):
        structure = _StateSpaceStructure(np.asarray(m.A), np.asarray(m.B), np.asarray(m.C),
                                         np.asarray(m.D) if feedthrough else np.zeros((1, 1)), start.noise.K,
                                         feedthrough, np.eye(1))
        assert structure.basis.shape[1] == expected
    experiments = [(data.y, data.u)]
    theta = 0.01 * np.arange(structure.basis.shape[1])
    _assert_gradient(structure, theta, experiments)


def test_ssest_never_worsens_the_prediction_error_of_its_start_and_finds_the_noise():
    from plantwise.identify import ssest

    data = _innovations_data(5000, np.random.default_rng(9))
    fit = ssest(data, 2, horizon=6)
    assert fit.diagnostics["loss"] <= fit.diagnostics["start_loss"]
    assert fit.noise_covariance[0, 0] == pytest.approx(0.25, rel=0.05)
    np.testing.assert_allclose(np.sort_complex(fit.model.poles()),
                               np.sort_complex(np.roots([1.0, -1.5, 0.7])), atol=0.02)
    assert fit.covariance is not None and len(fit.covariance.names) == 4 + 2 + 2 + 1 + 2


def test_ssest_without_convergence_raises_with_the_best_iterate_and_refuses_a_start_without_k():
    from plantwise.identify import ssest, subid

    data = _innovations_data(600, np.random.default_rng(10))
    with pytest.raises(ConvergenceError, match="best iterate") as caught:
        ssest(data, 2, horizon=6, max_iterations=1, tolerance=1e-15)
    assert caught.value.best.diagnostics["loss"] <= caught.value.best.diagnostics["start_loss"]
    with pytest.raises(ModelError, match="Kalman gain"):
        ssest(data, initial=subid(data, 2, horizon=6, stochastic=False))
