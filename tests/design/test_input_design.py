"""Tests of application-oriented input design (seed 2.10-2.11; Jansson & Hjalmarsson 2005 [19]).

Oracles are independent of the implementation: the seed's closed-form cascade information,
brute-force grid searches over (r0, r1), empirical covariances of estimates over Monte Carlo
identification runs, and sample autocovariances of generated inputs.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import optimize, signal

from plantwise.design.information import (
    arx_information,
    cascade_fir_information,
    fir_information,
    oe_information,
    state_space_information,
)
from plantwise.design.input_design import design_input, scenario_count
from plantwise.design.spectrum import FIRSpectrum, Spectrum, WhiteSpectrum, sample_autocovariance
from plantwise.errors import ModelError, StructureError
from plantwise.identify import arx
from plantwise.models import ARX, FIR, OE, StateSpace

B1, B2 = 0.5, -0.3
N_EXP, GAMMA = 100, 10.0


def cascade(l1: float, l2: float):
    """Information of the seed 2.10 cascade G1 = 1 + B1 q^-1, G2 = 1 + B2 q^-1."""
    return cascade_fir_information(FIR(b=[[1.0, B1]], nk=0, noise_variance=l1),
                                   FIR(b=[[1.0, B2]], nk=0, noise_variance=l2))


def lowpass_oe():
    return oe_information(OE(b=[[0.3]], f=[[1.0, -0.9]], noise_variance=1.0))


def two_state(A: np.ndarray, dA, B: np.ndarray, noise, theta0):
    return state_space_information(StateSpace(A, B, np.eye(2)), dA, theta0, noise)


def seed_cascade_information(r0: float, r1: float, l1: float, l2: float) -> np.ndarray:
    """Seed 2.10 closed form (the printed matrix with its rho_2 / rho_3 placed correctly)."""
    i11 = r0 / l1 + ((1 + B2**2) * r0 + 2 * B2 * r1) / l2
    i22 = ((1 + B1**2) * r0 + 2 * B1 * r1) / l2
    i12 = ((1 + B1 * B2) * r0 + (B1 + B2) * r1) / l2
    return np.array([[i11, i12], [i12, i22]])


def grid_least_power(l1: float, l2: float, Q: np.ndarray, ratio_bound: float = 1.0) -> tuple[float, float]:
    """Brute force over x = r1/r0 in [-ratio_bound, ratio_bound]: least r0 with N I >= gamma Q."""
    best = (np.inf, 0.0)
    for x in np.linspace(-ratio_bound, ratio_bound, 4001):
        info = seed_cascade_information(1.0, x, l1, l2)
        vals, vecs = np.linalg.eigh(info)
        if vals.min() <= 0:
            continue
        S = vecs / np.sqrt(vals)
        r0 = GAMMA * np.linalg.eigvalsh(S.T @ Q @ S).max() / N_EXP
        best = min(best, (r0, x))
    return best


def test_cascade_information_equals_seed_closed_form() -> None:
    model = cascade(1.0, 2.0)
    for r0, r1 in [(1.0, 0.0), (1.0, 0.7), (2.0, -1.5)]:
        np.testing.assert_allclose(model.information([r0, r1]), seed_cascade_information(r0, r1, 1.0, 2.0), atol=1e-12)


@pytest.mark.parametrize("l1, l2, Q", [(1.0, 2.0, np.eye(2)), (0.5, 1.0, np.diag([1.0, 4.0])),
                                        (3.0, 0.2, np.array([[2.0, 0.5], [0.5, 1.0]]))])
def test_cascade_sdp_matches_grid_search_over_r0_r1(l1: float, l2: float, Q: np.ndarray) -> None:
    design = design_input(cascade(l1, l2), FIRSpectrum(1, 1, "toeplitz"),
                          N_EXP, GAMMA, Q, whitest=False)
    r0_grid, _ = grid_least_power(l1, l2, Q)
    assert design.status == "optimal"
    assert abs(design.spectrum.autocovariance[1, 0, 0]) <= design.spectrum.autocovariance[0, 0, 0] * (1 + 1e-6)
    assert design.power == pytest.approx(r0_grid, rel=2e-4)
    # the constraint N I >= gamma Q holds at the returned spectrum
    assert np.linalg.eigvalsh(N_EXP * seed_cascade_information(*design.spectrum.autocovariance[:2, 0, 0], l1, l2)
                              - GAMMA * Q).min() > -1e-6


def test_cascade_kyp_fir_spectrum_matches_grid_with_half_ratio() -> None:
    # FIR spectrum r0 + 2 r1 cos w >= 0 is |r1| <= r0/2 (stricter than Toeplitz |r1| <= r0)
    Q = np.diag([0.0, 1.0])
    design = design_input(cascade(1.0, 1.0), FIRSpectrum(1, 1, "kyp"), N_EXP, GAMMA, Q)
    assert design.power == pytest.approx(grid_least_power(1.0, 1.0, Q, ratio_bound=0.5)[0], rel=2e-4)
    assert design.spectrum.evaluate(np.linspace(-np.pi, np.pi, 201)).real.min() > -1e-7


def test_cascade_noisy_second_output_b2_unimportant_gives_white_input() -> None:
    # seed 2.10, first special case: lambda2 >> lambda1, only b1 matters -> r1 = 0
    design = design_input(cascade(1.0, 1e12), FIRSpectrum(1, 1, "toeplitz"),
                          N_EXP, GAMMA, np.diag([1.0, 0.0]))
    r0, r1 = design.spectrum.autocovariance[:, 0, 0]
    assert r0 == pytest.approx(GAMMA * 1.0 / N_EXP, rel=1e-5)
    assert abs(r1) < 1e-6 * r0


def test_cascade_noisy_first_output_makes_G1_filtered_input_white() -> None:
    # seed 2.10, second special case: lambda1 >> lambda2 -> u = w / G1, so G1 u is white.
    # This holds when b1 is the parameter of interest; see the next test for the seed's wording.
    design = design_input(cascade(1e8, 1.0), FIRSpectrum(1, 1, "toeplitz"),
                          N_EXP, GAMMA, np.diag([1.0, 0.0]))
    r0, r1 = design.spectrum.autocovariance[:, 0, 0]
    assert r1 / r0 == pytest.approx(-B1, abs=1e-4)
    u = design.spectrum.realize(200_000, rng=1)
    v = signal.lfilter([1.0, B1], [1.0], u[:, 0])
    acf = sample_autocovariance(v, 3)[:, 0, 0]
    assert np.all(np.abs(acf[1:] / acf[0]) < 4 / np.sqrt(v.size))


def test_cascade_noisy_first_output_b1_unimportant_whitens_through_G2() -> None:
    # The seed's literal wording (b1 unimportant, lambda1 >> lambda2): the optimum is r1/r0 = -b2,
    # i.e. G2 u white -- confirmed by brute force on the seed's own information matrix.
    Q = np.diag([0.0, 1.0])
    design = design_input(cascade(1e8, 1.0), FIRSpectrum(1, 1, "toeplitz"), N_EXP, GAMMA, Q)
    r0, r1 = design.spectrum.autocovariance[:, 0, 0]
    _, x_grid = grid_least_power(1e8, 1.0, Q)
    assert r1 / r0 == pytest.approx(-B2, abs=1e-4)
    assert x_grid == pytest.approx(-B2, abs=1e-3)


def _cascade_pem(y1: np.ndarray, y2: np.ndarray, u: np.ndarray, l1: float, l2: float) -> np.ndarray:
    def residual(theta: np.ndarray) -> np.ndarray:
        g1u = signal.lfilter([1.0, theta[0]], [1.0], u)
        return np.concatenate([(y1 - g1u) / np.sqrt(l1), (y2 - signal.lfilter([1.0, theta[1]], [1.0], g1u)) / np.sqrt(l2)])
    return optimize.least_squares(residual, np.array([B1, B2]), method="lm").x


def _whitened_error(estimates: np.ndarray, predicted_cov: np.ndarray) -> np.ndarray:
    L = np.linalg.cholesky(predicted_cov)
    Li = np.linalg.inv(L)
    S = np.cov(estimates.T)
    return Li @ np.atleast_2d(S) @ Li.T - np.eye(predicted_cov.shape[0])


def test_cascade_information_matches_monte_carlo_covariance() -> None:
    # 400 PEM runs: whitened empirical covariance within 4 standard errors of I
    # (diagonal sd sqrt(2/R) = 0.071, off-diagonal sqrt(1/R) = 0.05), false-alarm rate < 1e-3.
    rng = np.random.default_rng(7)
    l1, l2, N, R = 0.5, 1.0, 1000, 400
    spectrum = Spectrum(np.array([[[1.0]], [[0.6]]]), "partial")
    est = []
    for _ in range(R):
        u = spectrum.realize(N, rng)[:, 0]
        g1u = signal.lfilter([1.0, B1], [1.0], u)
        y1 = g1u + np.sqrt(l1) * rng.standard_normal(N)
        y2 = signal.lfilter([1.0, B2], [1.0], g1u) + np.sqrt(l2) * rng.standard_normal(N)
        est.append(_cascade_pem(y1, y2, u, l1, l2))
    P = np.linalg.inv(N * cascade(l1, l2).information([1.0, 0.6]))
    err = _whitened_error(np.array(est), P)
    assert np.all(np.abs(np.diag(err)) < 4 * np.sqrt(2 / R))
    assert abs(err[0, 1]) < 4 * np.sqrt(1 / R)


def test_arx_information_matches_monte_carlo_covariance() -> None:
    rng = np.random.default_rng(3)
    a, b, lam, N, R = [-0.7], [1.0, 0.5], 0.3, 800, 400
    spectrum = Spectrum(np.array([[[1.64]], [[0.8]]]), "fir", gram=np.array([[1.0, 0.8], [0.8, 0.64]]))
    est = []
    for _ in range(R):
        u = spectrum.realize(N, rng)[:, 0]
        y = signal.lfilter([0.0, *b], [1.0, *a], u) + signal.lfilter([1.0], [1.0, *a], np.sqrt(lam) * rng.standard_normal(N))
        est.append(arx((y, u), (1, 2, 1)).model.parameters)
    model = ARX(a=[1.0, *a], b=[b], nk=1, noise_variance=lam)
    P = np.linalg.inv(N * arx_information(model).information(spectrum.autocovariance))
    err = _whitened_error(np.array(est), P)
    assert np.all(np.abs(np.diag(err)) < 4 * np.sqrt(2 / R))
    off = err[~np.eye(3, dtype=bool)]
    assert np.all(np.abs(off) < 4 * np.sqrt(1 / R))


def test_oe_information_matches_monte_carlo_covariance() -> None:
    rng = np.random.default_rng(5)
    b, f, lam, N, R = [1.0], [-0.8], 0.5, 600, 300

    def residual(theta: np.ndarray, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        return y - signal.lfilter([0.0, theta[0]], [1.0, theta[1]], u)

    est = []
    for _ in range(R):
        u = rng.standard_normal(N)
        y = signal.lfilter([0.0, *b], [1.0, *f], u) + np.sqrt(lam) * rng.standard_normal(N)
        est.append(optimize.least_squares(residual, np.array([*b, *f]), args=(y, u), method="lm").x)
    P = np.linalg.inv(N * oe_information(OE(b=[b], f=[[1.0, *f]], noise_variance=lam)).information([1.0]))
    err = _whitened_error(np.array(est), P)
    assert np.all(np.abs(np.diag(err)) < 4 * np.sqrt(2 / R))


def test_state_space_information_of_first_order_equals_oe() -> None:
    # x+ = a x + b u, y = x + e is OE with F = 1 - a q^-1: d/da = -d/df
    a, b, lam = 0.8, 1.5, 0.4
    ss = state_space_information(StateSpace([[a]], [[b]], [[1.0]]), [np.array([[1.0]])], [a], lam)
    oe = oe_information(OE(b=[[b]], f=[[1.0, -a]], noise_variance=lam))
    R = np.array([[[1.0]], [[0.4]], [[0.1]]])
    assert ss.information(R)[0, 0] == pytest.approx(oe.information(R)[1, 1], rel=1e-9)


def test_fir_white_input_information_is_identity_over_lambda() -> None:
    model = fir_information(FIR(b=[[1, 2, 3]], noise_variance=0.5))
    np.testing.assert_allclose(model.information([2.0]), 4.0 * np.eye(3), atol=1e-12)


def test_fir_spectrum_power_decreases_with_order_for_lowpass_application() -> None:
    # an OE model whose application weight emphasises low frequencies: colouring helps
    model = lowpass_oe()
    Q = np.array([[1.0, 0.2], [0.2, 0.5]])
    powers = [design_input(model, FIRSpectrum(1, M), 500, 50.0, Q).power for M in (0, 1, 2, 4)]
    assert all(p1 < p0 * (1 - 1e-4) for p0, p1 in zip(powers, powers[1:]))


def test_generated_fir_input_has_designed_autocovariance() -> None:
    model = lowpass_oe()
    design = design_input(model, FIRSpectrum(1, 3), 500, 50.0, np.diag([1.0, 0.5]))
    N = 200_000
    u = design.spectrum.realize(N, rng=11)
    acf = sample_autocovariance(u, 6)[:, 0, 0]
    target = design.spectrum.lags(6)[:, 0, 0]
    # Bartlett: sd of a sample autocovariance <= sqrt(sum_k R_k^2 * 2 / N) for an MA process
    sd = np.sqrt(2 * np.sum(target**2) * 2 / N)
    assert np.all(np.abs(acf - target) < 5 * sd)


def test_generated_multivariable_input_has_designed_cross_covariance() -> None:
    rng = np.random.default_rng(2)
    V = rng.standard_normal((4, 2))  # M = 1, m = 2
    gram = V @ V.T
    R = np.stack([gram[:2, :2] + gram[2:, 2:], gram[2:, :2]])
    spectrum = Spectrum(R, "fir", gram=gram)
    u = spectrum.realize(200_000, rng=4)
    acf = sample_autocovariance(u, 2)
    scale = np.abs(R).max()
    np.testing.assert_allclose(acf[:2], R, atol=0.03 * scale)
    np.testing.assert_allclose(acf[2], 0.0, atol=0.03 * scale)


def test_partial_correlation_realization_matches_lags() -> None:
    spectrum = Spectrum(np.array([[[2.0]], [[-1.2]], [[0.5]]]), "partial")
    u = spectrum.realize(200_000, rng=9)
    np.testing.assert_allclose(sample_autocovariance(u, 2)[:, 0, 0], [2.0, -1.2, 0.5], atol=0.05)


def test_multivariable_kyp_spectrum_is_positive_semidefinite_at_all_frequencies() -> None:
    A = np.array([[0.7, 0.1], [0.05, 0.6]])
    dA = [np.array([[1.0, 0.0], [0.0, 0.0]]), np.array([[0.0, 1.0], [1.0, 0.0]])]
    model = two_state(A, dA, np.eye(2), 0.1 * np.eye(2), [0.7, 0.1])
    white = design_input(model, WhiteSpectrum(2), 200, 20.0, np.eye(2))
    fir2 = design_input(model, FIRSpectrum(2, 2), 200, 20.0, np.eye(2))
    assert fir2.power < white.power
    phi = fir2.spectrum.evaluate(np.linspace(-np.pi, np.pi, 181))
    assert np.linalg.eigvalsh(phi).min() > -1e-6 * fir2.power
    np.testing.assert_allclose(phi, np.conj(np.transpose(phi, (0, 2, 1))), atol=1e-12)


def test_infeasible_specification_is_reported_not_raised() -> None:
    design = design_input(cascade(1.0, 1.0), FIRSpectrum(1, 1), N_EXP, GAMMA,
                          np.eye(2), max_power=1e-3)
    assert design.status == "infeasible"
    assert design.spectrum is None and not design.ok
    with pytest.raises(Exception, match="infeasible"):
        design.raise_for_status()


def test_predicted_covariance_is_inverse_of_n_times_information() -> None:
    design = design_input(cascade(1.0, 2.0), FIRSpectrum(1, 1, "toeplitz"),
                          N_EXP, GAMMA, np.eye(2))
    np.testing.assert_allclose(design.covariance @ (N_EXP * design.information), np.eye(2), atol=1e-8)


def test_probability_scales_required_power_by_chi2_quantile() -> None:
    model = fir_information(FIR(b=[[1.0, 0.0]], noise_variance=1.0))
    base = design_input(model, FIRSpectrum(1, 0), N_EXP, GAMMA, np.eye(2))
    p95 = design_input(model, FIRSpectrum(1, 0), N_EXP, GAMMA, np.eye(2), probability=0.95)
    assert p95.power / base.power == pytest.approx(5.991464547, rel=1e-5)


def test_scenario_constraints_match_equivalent_ellipsoid() -> None:
    # scenarios on the eigen-directions of Q with V_app = delta^T Q delta give the same design for a
    # FIR model with white input (I diagonal), both directions active
    model = fir_information(FIR(b=[[1.0, 0.0]], noise_variance=1.0))
    Q = np.diag([2.0, 1.0])
    scen = [(np.array([1.0, 0.0]), 2.0), (np.array([0.0, 1.0]), 1.0)]
    a = design_input(model, WhiteSpectrum(1), N_EXP, GAMMA, Q)
    b = design_input(model, WhiteSpectrum(1), N_EXP, GAMMA, scenarios=scen)
    assert a.power == pytest.approx(b.power, rel=1e-6)


def test_scenario_count_follows_calafiore_campi_bound() -> None:
    eps, beta, d = 0.1, 1e-3, 10
    expected = 2 / eps * np.log(1 / beta) + 2 * d + 2 * d / eps * np.log(2 / eps)
    assert scenario_count(d, eps, beta) == int(np.ceil(expected))


@pytest.mark.parametrize("gamma", [0.0, -1.0, np.inf])
def test_non_positive_gamma_is_rejected(gamma: float) -> None:
    with pytest.raises(ModelError, match="gamma"):
        design_input(FIR(b=[[1.0]]), FIRSpectrum(1, 0), 10, gamma, np.eye(1))


def test_negative_order_is_rejected() -> None:
    with pytest.raises(ModelError, match="order"):
        FIRSpectrum(1, -1)


def test_structure_singular_for_every_input_is_reported() -> None:
    # the second parameter never enters A(theta): no input makes it identifiable
    A = np.array([[0.5, 0.0], [0.2, 0.4]])
    model = two_state(A, [np.array([[1.0, 0.0], [0.0, 0.0]]), np.zeros((2, 2))], np.eye(2), np.eye(2), [0.5, 0.0])
    assert model.unidentifiable_directions().shape[1] == 1
    with pytest.raises(StructureError, match="singular for every input"):
        design_input(model, FIRSpectrum(2, 1), N_EXP, GAMMA, np.eye(2))


def test_singular_structure_is_accepted_when_application_ignores_the_direction() -> None:
    A = np.array([[0.5, 0.0], [0.2, 0.4]])
    model = two_state(A, [np.array([[1.0, 0.0], [0.0, 0.0]]), np.zeros((2, 2))], np.eye(2), np.eye(2), [0.5, 0.0])
    assert design_input(model, FIRSpectrum(2, 1), N_EXP, GAMMA, np.diag([1.0, 0.0])).ok


def test_multivariable_scenario_constraints_hold_at_the_design() -> None:
    A = np.array([[0.7, 0.1], [0.05, 0.6]])
    dA = [np.array([[1.0, 0.0], [0.0, 0.0]]), np.array([[0.0, 1.0], [1.0, 0.0]])]
    model = two_state(A, dA, np.array([[1.0, 0.2], [0.0, 1.0]]), 0.1 * np.eye(2), [0.7, 0.1])
    rng = np.random.default_rng(0)
    scen = [(d, float(d @ np.array([[3.0, 1.0], [1.0, 2.0]]) @ d) * (1 + 0.3 * rng.random()))
            for d in rng.standard_normal((40, 2))]
    design = design_input(model, FIRSpectrum(2, 2), 200, 20.0, scenarios=scen)
    assert design.ok
    info = model.information(design.spectrum.autocovariance)
    lhs = np.array([200 * d @ info @ d for d, _ in scen])
    rhs = np.array([20.0 * v for _, v in scen])
    assert np.all(lhs >= rhs * (1 - 1e-5))
    assert np.max(lhs / rhs) > 0 and np.min(lhs / rhs) == pytest.approx(1.0, rel=1e-4)  # some are active


def test_mpc_first_move_equals_box_constrained_qp_solved_by_cvxpy() -> None:
    import cvxpy as cp

    from plantwise.design.mpc import MPC

    A = np.array([[0.9, 0.1], [0.0, 0.8]])
    B = np.array([[0.5, 0.0], [0.1, 0.4]])
    mpc = MPC(StateSpace(A, B, np.eye(2)), horizon=4, rho=0.2, u_min=-0.3, u_max=0.5)
    x0, r, u_prev = np.array([0.0, -0.2]), np.array([1.0, 0.5]), np.array([0.1, 0.0])
    U = cp.Variable((4, 2))
    cost, x, prev = 0, x0, u_prev
    for k in range(4):
        x = A @ x + B @ U[k]
        cost += cp.sum_squares(x - r) + 0.2 * cp.sum_squares(U[k] - prev)
        prev = U[k]
    cp.Problem(cp.Minimize(cost), [U >= -0.3, U <= 0.5]).solve(solver="CLARABEL")
    np.testing.assert_allclose(mpc.control(x0, r, u_prev), U.value[0], atol=1e-6)


def test_application_cost_is_zero_at_true_parameters_and_positive_elsewhere() -> None:
    from plantwise.design.mpc import application_cost

    def A_of(th: np.ndarray) -> np.ndarray:
        return np.array([[th[0], 0.1], [0.0, th[1]]])

    def G(th: list[float]) -> StateSpace:
        return StateSpace(A_of(np.asarray(th)), np.eye(2), np.eye(2))

    ref = np.ones((15, 2))
    opts = {"horizon": 3, "rho": 0.1, "u_min": -0.2, "u_max": 0.2}
    plant = G([0.8, 0.7])
    assert application_cost(G([0.8, 0.7]), plant, ref, **opts) == 0.0
    assert application_cost(G([0.85, 0.7]), plant, ref, **opts) > 0.0


def test_application_hessian_of_quadratic_is_exact() -> None:
    from plantwise.design.mpc import application_hessian

    H = np.array([[2.0, 0.5], [0.5, 1.0]])
    th0 = np.array([0.3, -0.1])
    np.testing.assert_allclose(application_hessian(lambda t: (t - th0) @ H @ (t - th0), th0, 1e-3), 2 * H, atol=1e-6)


def test_miso_arx_information_matches_sample_regressor_covariance() -> None:
    # oracle: I_F = E[phi phi^T] / lambda for ARX (the PEM gradient is the regressor), with phi
    # built from a long simulation with independent white inputs of variances 1 and 2
    rng = np.random.default_rng(21)
    model = ARX(a=[1.0, -0.6], b=[[1.0, 0.4], [0.5]], nk=[1, 2], noise_variance=0.2, input_names=["p", "q"])
    N = 200_000
    u = rng.standard_normal((N, 2)) * np.sqrt([1.0, 2.0])
    y = model.simulate(u, e=np.sqrt(0.2) * rng.standard_normal(N))
    t = np.arange(3, N)
    phi = np.column_stack([-y[t - 1], u[t - 1, 0], u[t - 2, 0], u[t - 2, 1]])
    sample = phi.T @ phi / (t.size * 0.2)
    info = arx_information(model).information(np.diag([1.0, 2.0])[None])
    # sample second moments: standard error about sqrt(2 / N) of the diagonal scale
    scale = np.sqrt(np.outer(np.diag(sample), np.diag(sample)))
    np.testing.assert_array_less(np.abs(info - sample) / scale, 5 * np.sqrt(2 / N))
    assert arx_information(model).parameter_names == model.parameter_names


def test_information_of_one_input_is_the_block_of_the_full_information() -> None:
    # exciting q only: the b[p] rows carry no information, the rest is the (a, b[q]) block
    model = ARX(a=[1.0, -0.6], b=[[1.0, 0.4], [0.5]], nk=[1, 2], noise_variance=0.2, input_names=["p", "q"])
    full = arx_information(model).information(np.diag([0.0, 1.0])[None])
    one = arx_information(model, input="q")
    assert one.parameter_names == ("a1", "b[q]2")
    np.testing.assert_allclose(one.information([1.0]), full[np.ix_([0, 3], [0, 3])], atol=1e-12)
    np.testing.assert_allclose(full[1:3], 0.0, atol=1e-15)
    with pytest.raises(ModelError, match="inputs"):
        arx_information(model, input="r")


def test_design_input_takes_a_polynomial_model_at_its_own_parameters() -> None:
    model = OE(b=[[0.3]], f=[[1.0, -0.9]], noise_variance=1.0)
    Q = np.diag([1.0, 0.5])
    direct = design_input(model, FIRSpectrum(1, 2), 500, 50.0, Q)
    via = design_input(oe_information(model), FIRSpectrum(1, 2), 500, 50.0, Q)
    assert direct.power == pytest.approx(via.power, rel=1e-9)


def test_state_space_information_from_a_parameter_map_equals_exact_derivatives() -> None:
    def A_of(theta: np.ndarray) -> np.ndarray:
        return np.array([[theta[0], theta[1]], [theta[1], 0.6]])

    theta0 = np.array([0.7, 0.1])
    exact = two_state(A_of(theta0), [np.array([[1.0, 0.0], [0.0, 0.0]]), np.array([[0.0, 1.0], [1.0, 0.0]])],
                      np.eye(2), 0.1 * np.eye(2), theta0)
    mapped = two_state(A_of(theta0), A_of, np.eye(2), 0.1 * np.eye(2), theta0)
    R = np.stack([np.eye(2), 0.3 * np.eye(2)])
    np.testing.assert_allclose(mapped.information(R), exact.information(R), rtol=1e-7)
    with pytest.raises(ModelError, match="differs from model.A"):
        two_state(A_of(theta0 + 0.01), A_of, np.eye(2), 0.1 * np.eye(2), theta0)


@pytest.mark.parametrize("g1", [FIR(b=[[2.0, 0.5]], nk=0), FIR(b=[[1.0, 0.5]], nk=1), ARX(a=[1, 0.5], b=[[1.0]], nk=0)])
def test_cascade_needs_monic_fir_subsystems(g1) -> None:
    with pytest.raises(ModelError, match="monic"):
        cascade_fir_information(g1, FIR(b=[[1.0, B2]], nk=0))
