"""H-infinity and H2 norms of plantwise.linalg.norms (issue 20, item 1)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as la
import scipy.sparse as sp

from plantwise.errors import DataError, ModelError, StabilityError
from plantwise.linalg.norms import h2_norm, hinf_norm, hinf_norm_grid
from plantwise.models import StateSpace
from plantwise.reduce import h2_norm as model_h2_norm, hinf_norm as model_hinf_norm


def random_stable(rng: np.random.Generator, n: int, m: int, p: int, *, discrete: bool, feedthrough: bool = True):
    """A random strictly stable (A, B, C, D), with some lightly damped modes."""
    A = rng.standard_normal((n, n))
    if discrete:
        A /= np.max(np.abs(la.eigvals(A))) * rng.uniform(1.02, 1.5)
    else:
        A -= (np.max(la.eigvals(A).real) + rng.uniform(0.02, 1.0)) * np.eye(n)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, m)) if feedthrough else np.zeros((p, m))
    return A, B, C, D


def sigma_max(A, B, C, D, w, discrete):
    z = np.exp(1j * w) if discrete else 1j * w
    G = C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D
    return np.linalg.svd(G, compute_uv=False)[0]


def slycot_norm(A, B, C, D, discrete):
    slycot = pytest.importorskip("slycot")
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    return slycot.ab13dd("D" if discrete else "C", "I", "N", "D", n, m, p, A, np.eye(n), B, C, D)[0]


CASES = [(discrete, seed) for discrete in (False, True) for seed in range(12)]


@pytest.mark.parametrize(("discrete", "seed"), CASES)
def test_level_set_equals_slycot_ab13dd(discrete, seed):
    rng = np.random.default_rng(seed)
    n, m, p = int(rng.integers(1, 40)), int(rng.integers(1, 8)), int(rng.integers(1, 8))
    A, B, C, D = random_stable(rng, n, m, p, discrete=discrete, feedthrough=seed % 2 == 0)
    norm, peak = hinf_norm(A, B, C, D, discrete=discrete)
    assert norm == pytest.approx(slycot_norm(A, B, C, D, discrete), rel=1e-6)
    assert sigma_max(A, B, C, D, peak, discrete) == pytest.approx(norm, rel=1e-9)


@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize(("m", "p"), [(50, 1), (1, 50), (31, 51)])
def test_tall_and_wide_systems_match_slycot(discrete, m, p):
    rng = np.random.default_rng(m * p)
    A, B, C, D = random_stable(rng, 60, m, p, discrete=discrete)
    assert hinf_norm(A, B, C, D, discrete=discrete)[0] == pytest.approx(slycot_norm(A, B, C, D, discrete), rel=1e-6)


@pytest.mark.parametrize(("discrete", "seed"), [(False, 0), (False, 1), (True, 2), (True, 3)])
def test_never_below_the_grid_and_equal_to_a_very_fine_grid_peak(discrete, seed):
    rng = np.random.default_rng(100 + seed)
    A, B, C, D = random_stable(rng, 20, 3, 2, discrete=discrete)
    norm, _ = hinf_norm(A, B, C, D, discrete=discrete)
    coarse, _ = hinf_norm_grid(A, B, C, D, discrete=discrete, n_points=200)
    fine, _ = hinf_norm_grid(A, B, C, D, discrete=discrete, n_points=20000)
    assert norm >= coarse * (1 - 1e-12)
    assert norm >= fine * (1 - 1e-12)
    assert norm == pytest.approx(fine, rel=1e-6)


@pytest.mark.parametrize("a", [0.01, 1.0, 250.0])
def test_first_order_continuous_norm_is_one_over_a_at_dc(a):
    norm, peak = hinf_norm([[-a]], [[1.0]], [[1.0]], [[0.0]], discrete=False)
    assert norm == pytest.approx(1 / a, rel=1e-12) and peak == 0.0


@pytest.mark.parametrize(("a", "b", "Ts"), [(0.9, 0.5, 1.0), (-0.6, 2.0, 0.01), (0.0, -3.0, 0.5)])
def test_first_order_discrete_norm_is_b_over_one_minus_a(a, b, Ts):
    norm, peak = hinf_norm([[a]], [[b]], [[1.0]], [[0.0]], discrete=True, Ts=Ts)
    assert norm == pytest.approx(abs(b) / (1 - abs(a)), rel=1e-12)
    if a != 0:
        assert peak == pytest.approx(0.0 if a > 0 else np.pi / Ts, abs=1e-9 / Ts)


@pytest.mark.parametrize("zeta", [0.3, 1e-2, 1e-4])
def test_resonance_peak_of_a_second_order_lag(zeta):
    wn = 3.0  # wn^2 / (s^2 + 2 zeta wn s + wn^2): peak 1 / (2 zeta sqrt(1 - zeta^2)) at wn sqrt(1 - 2 zeta^2)
    A = np.array([[0.0, 1.0], [-wn**2, -2 * zeta * wn]])
    norm, peak = hinf_norm(A, [[0.0], [wn**2]], [[1.0, 0.0]], [[0.0]], discrete=False)
    assert norm == pytest.approx(1 / (2 * zeta * np.sqrt(1 - zeta**2)), rel=1e-9)
    assert peak == pytest.approx(wn * np.sqrt(1 - 2 * zeta**2), rel=1e-6)


@pytest.mark.parametrize("discrete", [False, True])
def test_equal_parallel_units_have_the_norm_of_one_unit(discrete):
    # diag(G1, G1, G1): every crossing of the level set is a triple eigenvalue
    for seed in range(6):
        A, B, C, D = random_stable(np.random.default_rng(seed), 8, 2, 2, discrete=discrete, feedthrough=seed % 2 == 0)
        one = hinf_norm(A, B, C, D, discrete=discrete)[0]
        three = hinf_norm(*(la.block_diag(X, X, X) for X in (A, B, C, D)), discrete=discrete)[0]
        assert three == pytest.approx(one, rel=1e-9)


def test_peak_at_infinite_frequency_is_the_feedthrough():
    # the lead (2 s + 1) / (s + 1) = 2 - 1 / (s + 1): its gain rises from 1 at DC to 2 at infinity
    norm, peak = hinf_norm([[-1.0]], [[1.0]], [[-1.0]], [[2.0]], discrete=False)
    assert norm == pytest.approx(2.0, rel=1e-12) and peak == np.inf


@pytest.mark.parametrize("discrete", [False, True])
def test_unstable_or_marginal_model_has_infinite_norm(discrete):
    for pole in ([1.0, 1.2] if discrete else [0.0, 0.5]):
        A = np.diag([0.5 if discrete else -1.0, pole])
        norm, peak = hinf_norm(A, np.ones((2, 1)), np.ones((1, 2)), [[0.0]], discrete=discrete)
        assert norm == np.inf and np.isnan(peak)
    assert model_hinf_norm(StateSpace(A, np.ones((2, 1)), np.ones((1, 2)), Ts=1.0 if discrete else None)) == np.inf


@pytest.mark.parametrize("discrete", [False, True])
def test_feedthrough_only_system_has_the_norm_of_d(discrete):
    D = np.array([[3.0, 0.0], [4.0, 1.0]])
    expected = np.linalg.norm(D, 2)
    assert hinf_norm(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), D, discrete=discrete) == (
        pytest.approx(expected, rel=1e-14), 0.0)
    # states that neither input nor output sees
    A = np.diag([-0.5, -2.0]) if not discrete else np.diag([0.5, -0.2])
    assert hinf_norm(A, np.zeros((2, 2)), np.ones((2, 2)), D, discrete=discrete)[0] == pytest.approx(expected, rel=1e-12)
    assert hinf_norm(A, np.zeros((2, 2)), np.ones((2, 2)), 0 * D, discrete=discrete)[0] == 0.0


def test_model_wrapper_levelset_is_at_least_the_grid():
    rng = np.random.default_rng(7)
    A, B, C, D = random_stable(rng, 30, 4, 3, discrete=True)
    model = StateSpace(A, B, C, D, Ts=0.2)
    exact = model_hinf_norm(model)
    assert exact == hinf_norm(A, B, C, D, discrete=True, Ts=0.2)[0]
    assert model_hinf_norm(model, method="grid") <= exact * (1 + 1e-12)
    with pytest.raises(ModelError, match="method"):
        model_hinf_norm(model, method="bisection")


# ---------------------------------------------------------------------- H2
def test_h2_norm_of_discrete_model_is_the_impulse_response_energy():
    rng = np.random.default_rng(3)
    A, B, C, D = random_stable(rng, 12, 3, 2, discrete=True)
    A *= 0.7 / np.max(np.abs(la.eigvals(A)))  # fast decay: 200 terms are exact to rounding
    energy, Ak = np.sum(D**2), np.eye(12)
    for _ in range(200):
        energy += np.sum((C @ Ak @ B) ** 2)
        Ak = Ak @ A
    assert h2_norm(A, B, C, D, discrete=True) == pytest.approx(np.sqrt(energy), rel=1e-10)
    assert model_h2_norm(StateSpace(A, B, C, D, Ts=1.0)) == pytest.approx(np.sqrt(energy), rel=1e-10)


@pytest.mark.parametrize(("m", "p"), [(2, 5), (5, 2)])
def test_h2_norm_of_continuous_model_equals_the_dense_gramian_formula(m, p):
    rng = np.random.default_rng(m)
    A, B, C, _ = random_stable(rng, 15, m, p, discrete=False)
    Q = la.solve_continuous_lyapunov(A.T, -C.T @ C)
    expected = np.sqrt(np.trace(B.T @ Q @ B))
    assert h2_norm(A, B, C, np.zeros((p, m)), discrete=False) == pytest.approx(expected, rel=1e-9)
    assert h2_norm(A, B, C, np.ones((p, m)), discrete=False) == np.inf


def test_h2_norm_of_first_order_lag_is_one_over_sqrt_two_a():
    assert h2_norm([[-8.0]], [[1.0]], [[1.0]], [[0.0]], discrete=False) == pytest.approx(0.25, rel=1e-12)


def test_h2_norm_of_large_sparse_model_takes_the_low_rank_path():
    rng = np.random.default_rng(11)
    n = 2000
    a = rng.uniform(1.0, 10.0, n)
    b, c = rng.standard_normal(n), rng.standard_normal(n)
    A = sp.diags_array(-a, format="csr")
    # sum_i c_i b_i / (s + a_i): ||G||_2^2 = sum_ij (c_i b_i)(c_j b_j) / (a_i + a_j)
    cb = c * b
    expected = np.sqrt(cb @ (1 / (a[:, None] + a[None, :])) @ cb)
    assert h2_norm(A, b[:, None], c[None, :], [[0.0]], discrete=False) == pytest.approx(expected, rel=1e-6)


def test_h2_norm_of_unstable_model_raises():
    with pytest.raises(StabilityError):
        h2_norm([[0.5]], [[1.0]], [[1.0]], [[0.0]], discrete=False)


# ---------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize("norm", [hinf_norm, hinf_norm_grid, h2_norm])
def test_bad_matrices_raise_model_error(norm):
    with pytest.raises(ModelError, match="B has shape"):
        norm(np.eye(2) * -1, np.ones((3, 1)), np.ones((1, 2)), [[0.0]], discrete=False)
    with pytest.raises(ModelError, match="D has shape"):
        norm(np.eye(2) * -1, np.ones((2, 1)), np.ones((1, 2)), np.zeros((2, 2)), discrete=False)
    with pytest.raises(ModelError, match="square"):
        norm(np.ones((2, 3)), np.ones((2, 1)), np.ones((1, 2)), [[0.0]], discrete=False)
    with pytest.raises(ModelError, match="NaN"):
        norm([[np.nan]], [[1.0]], [[1.0]], [[0.0]], discrete=False)


def test_bad_options_raise():
    system = ([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(ModelError, match="tol"):
        hinf_norm(*system, discrete=False, tol=0.0)
    with pytest.raises(ModelError, match="continuous-time"):
        hinf_norm(*system, discrete=False, Ts=0.1)
    with pytest.raises(DataError, match="Ts"):
        hinf_norm([[0.5]], [[1.0]], [[1.0]], [[0.0]], discrete=True, Ts=-1.0)
    with pytest.raises(ModelError, match="n_points"):
        hinf_norm_grid(*system, discrete=False, n_points=1)


@pytest.mark.parametrize("discrete", [False, True])
def test_a_frequency_hint_changes_the_steps_not_the_norm(discrete):
    rng = np.random.default_rng(7)
    A, B, C, D = random_stable(rng, 30, 4, 3, discrete=discrete)
    norm, peak = hinf_norm(A, B, C, D, discrete=discrete)
    for hint in ([peak], [0.5 * peak + 0.01], [-1.0, np.inf, np.nan]):
        hinted, _ = hinf_norm(A, B, C, D, discrete=discrete, frequencies=hint)
        assert hinted == pytest.approx(norm, rel=1e-9)
