"""Tests of LQID (seed Sec. 2.8): relaxed LQ, the global QCQP, recursive ARX and the closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from plantwise.design import (
    PredictionMonitor,
    RecursiveARX,
    RelaxedLQ,
    arx_steady_state,
    discrimination_objective,
    information_objective,
    lqid_input,
    maximize_norm_on_ellipsoid,
    maximize_quadratic_on_ellipsoid,
    model_pair,
    regressor_prediction,
    simulate_lqid,
)
from plantwise.errors import ModelError, StabilityError
from plantwise.models import ARX, StateSpace

OMEGA = 0.2 * np.pi


def arx_of(xi: float, covariance=None, Ts: float = 1.0) -> ARX:
    num, den, _ = signal.cont2discrete(([OMEGA**2], [1, 2 * OMEGA * xi, OMEGA**2]), Ts, "zoh")
    return ARX(a=den, b=[np.ravel(num)[1:]], nk=1, Ts=Ts, noise_variance=0.05**2, covariance=covariance)


S1, S2 = arx_of(1.0), arx_of(0.05)


def lq_of(model=S1, rho=0.1, S=None) -> RelaxedLQ:
    return RelaxedLQ(model.to_nonminimal_statespace(), np.diag([1.0, 0.0, 0.0]), [[rho]], S=S)


def estimator(xi: float, prior_variance: float) -> RecursiveARX:
    return RecursiveARX(arx_of(xi, covariance=np.eye(4) * prior_variance))


def direct_relaxed_value(lq: RelaxedLQ, x, U, k) -> float:
    """J(U) + V_{t+h} - V_t - k by explicit simulation (independent of the stacked matrices)."""
    xi = np.array(x, dtype=float)
    J = 0.0
    for u in U:
        J += lq.stage_cost(xi, [u])
        xi = lq.A @ xi + lq.B[:, 0] * u
    return J + xi @ lq.P @ xi - x @ lq.P @ x - k


def test_relaxed_constraint_equals_simulated_cost_difference():
    rng = np.random.default_rng(0)
    lq = lq_of(S=np.array([[0.05], [0.0], [0.0]]))
    for h in (1, 3, 6):
        x = rng.standard_normal(3)
        con = lq.constraint(x, h, 0.2)
        for _ in range(5):
            U = rng.standard_normal(h)
            assert con.value(U) == pytest.approx(direct_relaxed_value(lq, x, U, 0.2), rel=1e-10, abs=1e-10)


def test_lq_trajectory_is_the_unique_minimizer_with_value_minus_k():
    lq = lq_of(S=np.array([[0.05], [0.0], [0.0]]))
    x = np.array([1.0, 0.4, -0.3])
    for h in (1, 2, 5, 10):
        con = lq.constraint(x, h, 0.7)
        U_min = -0.5 * np.linalg.solve(con.H2, con.f2)
        np.testing.assert_allclose(U_min, con.U_lq, atol=1e-10)
        assert con.value(con.U_lq) == pytest.approx(-0.7, abs=1e-10)
        assert np.linalg.eigvalsh(con.H2)[0] > 0


def test_k_zero_gives_exactly_the_lq_input():
    lq = lq_of()
    rng = np.random.default_rng(1)
    for _ in range(10):
        x = rng.standard_normal(3)
        M, m = discrimination_objective(S1, S2, x, 5)
        U, _ = lqid_input(lq, x, 5, 0.0, M, m)
        assert abs(U[0] - lq.lq_input(x)[0]) <= 1e-10


def test_k_zero_closed_loop_equals_plain_lq_run():
    ref = np.where(np.arange(200) >= 100, 1.0, 0.0)
    runs = []
    for obj in ("discrimination", "lq"):
        runs.append(simulate_lqid(S1, 200, objective=obj, k=0.0, estimator=estimator(0.6, 40.0), reference=ref, rng=4))
    assert np.max(np.abs(runs[0].u - runs[1].u)) <= 1e-10


def _brute_force_max(M, m, H, r, h, rng):
    L = np.linalg.cholesky(H)
    if h == 1:
        Z = np.array([[-1.0], [1.0]])
    elif h == 2:
        ang = np.linspace(0, 2 * np.pi, 200001)
        Z = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    else:
        Z = rng.standard_normal((400000, h))
        Z /= np.linalg.norm(Z, axis=1, keepdims=True)
        Z *= rng.random((Z.shape[0], 1)) ** (1 / h)
    D = np.linalg.solve(L.T, np.sqrt(r) * Z.T).T
    vals = np.sum((D @ M.T + m) ** 2, axis=1)
    return float(np.max(vals))


@pytest.mark.parametrize("h", [1, 2, 3])
def test_qcqp_global_maximum_matches_brute_force(h):
    rng = np.random.default_rng(10 + h)
    for _ in range(5):
        M = rng.standard_normal((h + 2, h))
        m = rng.standard_normal(h + 2)
        G = rng.standard_normal((h, h))
        H = G @ G.T + 0.3 * np.eye(h)
        r = float(rng.uniform(0.1, 3.0))
        sol = maximize_norm_on_ellipsoid(M, m, H, r)
        brute = _brute_force_max(M, m, H, r, h, rng)
        assert sol.delta @ H @ sol.delta <= r * (1 + 1e-12)
        assert sol.value >= brute - 1e-9 * max(1.0, brute)
        if h <= 2:
            assert sol.value == pytest.approx(brute, rel=1e-6)


def test_qcqp_hard_case_fills_the_leading_eigenvector():
    W = np.diag([3.0, 1.0])
    w = np.array([0.0, 0.5])
    sol = maximize_quadratic_on_ellipsoid(W, w, np.eye(2), 4.0)
    # optimum: d2 = 0.5 / (3 - 1) = 0.25, d1 = +-sqrt(4 - 0.0625)
    assert sol.hard_case
    assert sol.delta[1] == pytest.approx(0.25, abs=1e-12)
    assert abs(sol.delta[0]) == pytest.approx(np.sqrt(4 - 0.0625), abs=1e-12)
    assert sol.value == pytest.approx(3 * (4 - 0.0625) + 0.0625 + 2 * 0.5 * 0.25, abs=1e-10)


def test_qcqp_concave_objective_returns_interior_maximizer():
    sol = maximize_quadratic_on_ellipsoid(-np.eye(2), np.array([0.2, -0.1]), np.eye(2), 1.0)
    np.testing.assert_allclose(sol.delta, [0.2, -0.1], atol=1e-12)


def test_discrimination_objective_is_difference_of_simulated_outputs():
    rng = np.random.default_rng(3)
    x, U, h = rng.standard_normal(3), rng.standard_normal(4), 4
    M, m = discrimination_objective(S1, S2, x, h)

    def sim(model):
        y, u_prev = [x[1], x[0]], x[2]
        out = []
        for u in U:
            a1, a2, b1, b2 = model.parameters
            y_new = -a1 * y[-1] - a2 * y[-2] + b1 * u + b2 * u_prev
            y.append(y_new)
            u_prev = u
            out.append(y_new)
        return np.array(out)

    np.testing.assert_allclose(M @ U + m, sim(S1) - sim(S2), atol=1e-12)


def test_information_objective_is_sum_of_weighted_regressor_norms():
    rng = np.random.default_rng(5)
    x, U, h = rng.standard_normal(3), rng.standard_normal(3), 3
    P = np.diag([1.0, 2.0, 0.5, 3.0])
    M, m = information_objective(S1.with_parameters(S1.parameters, covariance=P), x, h)
    F, E = regressor_prediction(S1, h)
    phis = (F @ x + E @ U).reshape(h, 4)
    # the first regressor is known exactly: [-y_t, -y_{t-1}, u_t, u_{t-1}]
    np.testing.assert_allclose(phis[0], [-x[0], -x[1], U[0], x[2]], atol=1e-12)
    expected = sum(float(p @ P @ P @ p) for p in phis)
    assert float(np.sum((M @ U + m) ** 2)) == pytest.approx(expected, rel=1e-12)


def test_model_pair_lies_on_largest_variance_direction_at_the_level():
    from scipy.stats import chi2

    cov = np.diag([1.0, 4.0, 0.25, 0.5])
    theta = np.arange(4.0)
    model = ARX(a=[1.0, *theta[:2]], b=[theta[2:]], nk=1, noise_variance=2.0, covariance=cov / 2.0)
    t1, t2 = (m.parameters for m in model_pair(model, level=0.9))
    d = (t1 - t2) / 2
    np.testing.assert_allclose(np.abs(d) / np.linalg.norm(d), [0, 1, 0, 0], atol=1e-12)
    assert float(d @ np.linalg.solve(cov, d)) == pytest.approx(chi2.ppf(0.9, 4), rel=1e-12)
    W = np.diag([0.0, 0.0, 1.0, 0.0])
    t1w, t2w = (m.parameters for m in model_pair(model, level=0.9, weight=W))
    assert np.argmax(np.abs(t1w - t2w)) == 2


def test_recursive_arx_equals_regularized_batch_least_squares():
    rng = np.random.default_rng(6)
    Phi = rng.standard_normal((50, 4))
    y = Phi @ S1.parameters + 0.1 * rng.standard_normal(50)
    P0 = 10.0 * np.eye(4)
    est = RecursiveARX(ARX(a=[1.0, 0.0, 0.0], b=[[0.0, 0.0]], nk=1, noise_variance=0.01, covariance=P0))
    for p, yy in zip(Phi, y):
        est.update(p, yy)
    G = Phi.T @ Phi + np.linalg.inv(P0)
    np.testing.assert_allclose(est.parameters, np.linalg.solve(G, Phi.T @ y), atol=1e-10)
    np.testing.assert_allclose(est.normalized_covariance, np.linalg.inv(G), atol=1e-10)
    model = est.model
    assert isinstance(model, ARX) and model.parameter_names == S1.parameter_names
    np.testing.assert_allclose(model.covariance, 0.01 * np.linalg.inv(G), atol=1e-12)


def test_constraint_is_never_violated_in_closed_loop():
    ref = np.where(np.arange(300) >= 200, 1.0, 0.0)
    for obj in ("discrimination", "information"):
        res = simulate_lqid(S1, 300, objective=obj, k=lambda t: 0.2 if t < 160 else 0.05,
                            estimator=estimator(0.5, 40.0), reference=ref, rng=7)
        assert res.max_constraint_violation <= 1e-9
        assert res.extra_input_energy > 0


def test_fixed_pair_lqid_excites_more_than_lq_and_raising_k_raises_energy():
    k = np.where(np.arange(300) < 150, 0.02, 0.2)
    res = simulate_lqid(S1, 300, objective="discrimination", k=k, models=(S1, S2), rng=8)
    base = simulate_lqid(S1, 300, objective="lq", rng=8)
    du = res.u - base.u
    assert np.sum(du[150:] ** 2) > 3 * np.sum(du[:150] ** 2)
    assert res.max_constraint_violation <= 1e-9


def test_monitor_raises_k_after_a_plant_change():
    est = RecursiveARX(S1.with_parameters(S1.parameters, covariance=np.eye(4) * 0.5))
    res = simulate_lqid(S1, 400, objective="discrimination", k=0.01, k_raise=0.3, estimator=est,
                        monitor=PredictionMonitor(memory=0.9, threshold=3.0, hold=30),
                        plant_change=(200, arx_of(0.3)), rng=9)
    assert res.alarms and min(res.alarms) >= 200
    assert np.max(res.k[200:]) == pytest.approx(0.3)


def test_closed_loop_stays_bounded_over_a_long_run():
    n = 4000
    ref = np.where((np.arange(n) // 500) % 2 == 1, 1.0, 0.0)
    res = simulate_lqid(S1, n, objective="information", k=0.1, estimator=estimator(0.4, 40.0), reference=ref, rng=11)
    err = res.y[1:] - ref
    assert np.max(np.abs(err[n // 2:])) < 2.0
    assert np.std(err[3 * n // 4:]) < 1.5 * np.std(err[n // 4:n // 2]) + 1e-3
    assert res.max_constraint_violation <= 1e-9


def test_negative_k_is_rejected():
    with pytest.raises(ModelError, match="k"):
        lq_of().constraint(np.zeros(3), 3, -0.1)
    with pytest.raises(ModelError, match="k"):
        simulate_lqid(S1, 10, objective="discrimination", k=-1.0, models=(S1, S2))


def test_non_stabilizable_pair_is_rejected():
    model = StateSpace(np.diag([1.2, 0.5]), [[0.0], [1.0]], np.eye(2))
    with pytest.raises(StabilityError, match="stabilizable"):
        RelaxedLQ(model, np.eye(2), [[1.0]])


def test_indefinite_q_is_rejected():
    with pytest.raises(ModelError, match="Q"):
        RelaxedLQ(S1.to_nonminimal_statespace(), np.diag([1.0, -0.5, 0.0]), [[0.1]])


@pytest.mark.parametrize("R", [[[0.0]], [[-1.0]]])
def test_r_not_positive_definite_is_rejected(R):
    with pytest.raises(ModelError, match="R"):
        RelaxedLQ(S1.to_nonminimal_statespace(), np.diag([1.0, 0.0, 0.0]), R)


@pytest.mark.parametrize("model", [
    S1,
    ARX(a=[1.0, -0.5, 0.1], b=[[1.0, 0.3, -0.2], [0.4]], nk=[2, 1]),
    ARX(a=[1.0], b=[[0.5, 0.25]], nk=3),
])
def test_nonminimal_realization_simulates_like_the_difference_equation(model):
    # oracle: the model's own simulation (lfilter of the difference equation)
    u = np.random.default_rng(12).standard_normal((60, model.n_inputs))
    realization = model.to_nonminimal_statespace()
    np.testing.assert_allclose(realization.simulate(u).ravel(), model.simulate(u), atol=1e-12)


def test_steady_state_is_a_fixed_point_holding_the_reference():
    x_ss, u_ss = arx_steady_state(S1, 0.7)
    realization = S1.to_nonminimal_statespace()
    np.testing.assert_allclose(realization.A @ x_ss + realization.B[:, 0] * u_ss, x_ss, atol=1e-12)
    assert x_ss[0] == pytest.approx(0.7)


def test_lqid_returns_the_final_estimate_as_a_model():
    est = estimator(0.5, 40.0)
    res = simulate_lqid(S1, 50, objective="information", k=0.05, estimator=est, rng=3)
    assert isinstance(res.estimate, ARX)
    np.testing.assert_array_equal(res.estimate.parameters, res.theta[-1])
    assert np.trace(res.estimate.covariance) == pytest.approx(res.cov_trace[-1], rel=1e-12)


@pytest.mark.parametrize("plant", [
    ARX(a=[1.0, -0.5], b=[[1.0]], nk=2),
    ARX(a=[1.0, -0.5], b=[[1.0], [0.5]], nk=1),
])
def test_lqid_rejects_models_it_cannot_control(plant):
    with pytest.raises(ModelError, match="delay nk = 1"):
        simulate_lqid(plant, 10, objective="lq")


def test_lqid_rejects_a_controller_of_other_orders():
    other = ARX(a=[1.0, -0.5], b=[[1.0, 0.2]], nk=1)
    with pytest.raises(ModelError, match="orders"):
        simulate_lqid(S1, 10, objective="lq", controller=other)
