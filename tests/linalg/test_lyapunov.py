"""Gramians: the dense solve satisfies the Lyapunov equation, LR-ADI reproduces it at low rank."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as la
import scipy.sparse as sp

from plantwise.errors import ConvergenceError, ModelError, StabilityError
from plantwise.linalg.lyapunov import gramians, lyapunov_factor, solve_lyapunov

RTOL_EQUATION = 1e-10
RTOL_ADI = 1e-8


# ---------------------------------------------------------------------- test systems
def _random_stable(n, m, seed, discrete):
    """A random dense A moved inside the stability region with some margin."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    poles = la.eigvals(A)
    if discrete:
        A *= 0.9 / np.max(np.abs(poles))
    else:
        A -= (np.max(poles.real) + 0.5) * np.eye(n)
    return A, rng.standard_normal((n, m))


def _heat(nx, convection=20.0):
    """2-D convection-diffusion on the unit square (upwind), heated on two edges: n = nx^2."""
    h = 1.0 / (nx + 1)
    ones = np.ones(nx)
    T = sp.diags_array([ones[1:], -2 * ones, ones[1:]], offsets=[-1, 0, 1]) / h**2
    D = sp.diags_array([-ones[1:], ones], offsets=[-1, 0]) / h
    I = sp.eye_array(nx)
    A = sp.kron(I, T) + sp.kron(T, I) - convection * sp.kron(I, D)
    B = np.zeros((nx * nx, 2))
    B[:nx, 0] = 1 / h
    B[-nx:, 1] = np.linspace(0, 1, nx) / h
    return sp.csr_array(A), B


def _oscillator_chain(units, damping=0.5):
    """Mass-spring-damper units coupled to their neighbours (complex poles): n = 2 units."""
    ones = np.ones(units)
    K = sp.diags_array([-ones[1:], 2 * ones, -ones[1:]], offsets=[-1, 0, 1])
    C = damping * sp.eye_array(units) + 0.1 * K
    A = sp.block_array([[None, sp.eye_array(units)], [-K, -C]], format="csr")
    B = np.zeros((2 * units, 1))
    B[units, 0] = 1.0
    return sp.csr_array(A), B


def _explicit_euler(A):
    """I + A / ||A||_1: a sparse, strictly stable discrete-time matrix for a stable A."""
    return sp.csr_array(sp.eye_array(A.shape[0]) + A / sp.linalg.norm(A, 1))


def _residual(A, P, B, discrete):
    A = A.toarray() if sp.issparse(A) else A
    R = A @ P @ A.T - P + B @ B.T if discrete else A @ P + P @ A.T + B @ B.T
    return np.linalg.norm(R) / np.linalg.norm(B @ B.T)


def _factor_residual(A, Z, B, discrete):
    """||R||_2 / ||B B^T||_2 for P = Z Z^T without n x n products: R = U S U^T, U = [AZ, Z, B]."""
    k, m = Z.shape[1], B.shape[1]
    U = np.hstack([A @ Z, Z, B])
    I, O = np.eye(k), np.zeros((k, k))
    S = la.block_diag(np.block([[I, O], [O, -I]]) if discrete else np.block([[O, I], [I, O]]), np.eye(m))
    _, T = la.qr(U, mode="economic")
    return np.max(np.abs(la.eigvalsh(T @ S @ T.T))) / np.max(la.eigvalsh(B.T @ B))


def _kronecker_solution(A, B, discrete):
    """vec(A P A^T) = (A kron A) vec P and vec(A P + P A^T) = (I kron A + A kron I) vec P."""
    n = A.shape[0]
    I = np.eye(n)
    K = np.kron(A, A) - np.eye(n * n) if discrete else np.kron(I, A) + np.kron(A, I)
    return np.linalg.solve(K, -(B @ B.T).reshape(-1, order="F")).reshape(n, n, order="F")


def _rel(X, Y):
    return np.linalg.norm(X - Y) / np.linalg.norm(Y)


@pytest.fixture(scope="module")
def sparse_cases():
    """Sparse systems of 400 states with their Gramians from SciPy (an independent reference)."""
    heat_A, heat_B = _heat(20)
    chain_A, chain_B = _oscillator_chain(200)
    cases = {
        "heat": (heat_A, heat_B, False),
        "heat-discrete": (_explicit_euler(heat_A), heat_B, True),
        "chain": (chain_A, chain_B, False),
    }
    result = {}
    for name, (A, B, discrete) in cases.items():
        Ad, Q = A.toarray(), B @ B.T
        P = la.solve_discrete_lyapunov(Ad, Q) if discrete else la.solve_continuous_lyapunov(Ad, -Q)
        result[name] = (A, B, discrete, P)
    return result


# ---------------------------------------------------------------------- dense
@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize(("n", "m", "seed"), [(1, 1, 0), (5, 2, 1), (8, 1, 2), (12, 3, 3)])
def test_dense_gramian_solves_the_equation_and_matches_the_kronecker_solve(n, m, seed, discrete):
    A, B = _random_stable(n, m, seed, discrete)
    P = solve_lyapunov(A, B, discrete=discrete)
    assert _residual(A, P, B, discrete) < RTOL_EQUATION
    assert _rel(P, _kronecker_solution(A, B, discrete)) < RTOL_EQUATION
    np.testing.assert_array_equal(P, P.T)
    assert np.min(la.eigvalsh(P)) > -RTOL_EQUATION * np.max(la.eigvalsh(P))


def test_dense_observability_gramian_from_the_transposed_pair():
    A, C = _random_stable(6, 2, seed=7, discrete=False)
    C = C.T
    Q = solve_lyapunov(A.T, C.T, discrete=False)
    assert np.linalg.norm(A.T @ Q + Q @ A + C.T @ C) < RTOL_EQUATION * np.linalg.norm(C.T @ C)


def test_dense_factor_reproduces_the_gramian_and_reveals_its_rank():
    # Half of the states are not reachable: the Gramian has rank 4 of 8.
    A1, B1 = _random_stable(4, 1, seed=4, discrete=False)
    A2, _ = _random_stable(4, 1, seed=5, discrete=False)
    A = la.block_diag(A1, A2)
    B = np.vstack([B1, np.zeros((4, 1))])
    fac = lyapunov_factor(A, B, discrete=False)
    assert fac.method == "dense" and fac.iterations == 0
    assert fac.rank == 4
    assert _rel(fac.gramian(), solve_lyapunov(A, B, discrete=False)) < RTOL_EQUATION
    assert fac.residual < RTOL_EQUATION
    ZtZ = fac.Z.T @ fac.Z
    np.testing.assert_allclose(ZtZ, np.diag(np.diag(ZtZ)), atol=1e-12 * ZtZ[0, 0])
    assert np.all(np.diff(np.diag(ZtZ)) <= 0)


def test_dense_accepts_a_sparse_state_matrix():
    A, B = _heat(5)
    np.testing.assert_allclose(
        solve_lyapunov(A, B, discrete=False), solve_lyapunov(A.toarray(), B, discrete=False), rtol=1e-13
    )


# ---------------------------------------------------------------------- ADI
@pytest.mark.parametrize("name", ["heat", "heat-discrete", "chain"])
def test_adi_factor_matches_the_dense_gramian_at_low_rank(sparse_cases, name):
    A, B, discrete, P = sparse_cases[name]
    fac = lyapunov_factor(A, B, discrete=discrete, method="adi")
    n = A.shape[0]
    assert fac.method == "adi" and fac.iterations > 0
    assert fac.rank < n // 5
    assert fac.residual < 1e-10
    assert _rel(fac.gramian(), P) < RTOL_ADI
    v = np.random.default_rng(0).standard_normal(n)
    assert _rel(fac.Z @ (fac.Z.T @ v), P @ v) < RTOL_ADI
    assert _factor_residual(A, fac.Z, B, discrete) < 1e-8


def test_adi_complex_shift_pairs_give_a_real_factor_and_finite_termination():
    # With every pole as a shift the ADI error prod (A - conj(p) I)(A + p I)^{-1} is the
    # characteristic polynomial of A, zero after one cycle (Cayley-Hamilton).
    A, B = _oscillator_chain(6)
    poles = la.eigvals(A.toarray())
    assert np.all(poles.imag != 0)
    fac = lyapunov_factor(A, B, discrete=False, method="adi", shifts=poles, tol=1e-14)
    assert fac.Z.dtype == float
    assert fac.iterations == A.shape[0]
    assert _rel(fac.gramian(), solve_lyapunov(A, B, discrete=False)) < 1e-12


def test_auto_uses_adi_for_a_large_sparse_model_and_dense_otherwise():
    A, B = _heat(40)  # 1600 states
    fac = lyapunov_factor(A, B, discrete=False)
    assert fac.method == "adi"
    assert fac.residual < 1e-10 and fac.rank < 60
    ZtZ = fac.Z.T @ fac.Z
    np.testing.assert_allclose(ZtZ, np.diag(np.diag(ZtZ)), atol=1e-10 * ZtZ[0, 0])
    small_A, small_B = _heat(6)
    assert lyapunov_factor(small_A, small_B, discrete=False).method == "dense"
    assert lyapunov_factor(small_A, small_B, discrete=False, method="adi").method == "adi"


def test_adi_zero_input_matrix_gives_an_empty_factor():
    A, B = _heat(6)
    fac = lyapunov_factor(A, np.zeros_like(B), discrete=False, method="adi")
    assert fac.Z.shape == (36, 0) and fac.residual == 0.0


def test_adi_stops_with_convergence_error_after_max_iter():
    A, B = _heat(10)
    with pytest.raises(ConvergenceError, match="max_iter"):
        lyapunov_factor(A, B, discrete=False, method="adi", max_iter=1)


# ---------------------------------------------------------------------- stability
def _unstable_heat(margin):
    """Heat equation shifted so its slowest pole sits at s = margin."""
    A, B = _heat(12)
    slowest = np.max(la.eigvals(A.toarray()).real)
    return sp.csr_array(A + (margin - slowest) * sp.eye_array(A.shape[0])), B


@pytest.mark.parametrize("margin", [0.5, 0.0])
@pytest.mark.parametrize("method", ["dense", "adi"])
def test_unstable_or_marginal_continuous_model_raises_stability_error(margin, method):
    A, B = _unstable_heat(margin)
    with pytest.raises(StabilityError, match="s = "):
        lyapunov_factor(A, B, discrete=False, method=method)
    if method == "dense":
        with pytest.raises(StabilityError):
            solve_lyapunov(A, B, discrete=False)


@pytest.mark.parametrize("method", ["dense", "adi"])
@pytest.mark.parametrize("pole", [1.0, -1.0, 1.02])
def test_unstable_or_marginal_discrete_model_raises_stability_error(method, pole):
    A, B = _heat(12)
    Ad = sp.lil_array(_explicit_euler(A))
    Ad[0, :] = 0.0
    Ad[0, 0] = pole  # a decoupled state with this pole
    with pytest.raises(StabilityError, match="z = "):
        lyapunov_factor(sp.csr_array(Ad), B, discrete=True, method=method)


def test_dense_marginal_integrator_raises_stability_error():
    with pytest.raises(StabilityError, match=r"s = 0"):
        solve_lyapunov([[0.0, 1.0], [0.0, -1.0]], [[0.0], [1.0]], discrete=False)


# ---------------------------------------------------------------------- input errors
def test_caller_arrays_are_left_untouched():
    A, B = _heat(6)
    A_before, B_before = A.copy(), B.copy()
    for method in ("dense", "adi"):
        lyapunov_factor(A, B, discrete=False, method=method)
    assert (A != A_before).nnz == 0
    np.testing.assert_array_equal(B, B_before)


@pytest.mark.parametrize(
    ("A", "B"),
    [
        (np.zeros((2, 3)), np.ones((2, 1))),
        (-np.eye(3), np.ones((2, 1))),
        (-np.eye(2), np.ones((2, 1, 1))),
        ([[-1.0, np.nan], [0.0, -1.0]], np.ones((2, 1))),
        (sp.csr_array(np.zeros((2, 3))), np.ones((2, 1))),
    ],
)
def test_malformed_matrices_raise_model_error(A, B):
    with pytest.raises(ModelError):
        solve_lyapunov(A, B, discrete=False)
    with pytest.raises(ModelError):
        lyapunov_factor(A, B, discrete=False)


@pytest.mark.parametrize(
    "options",
    [
        {"method": "cholesky"},
        {"tol": 0.0},
        {"tol": 2.0},
        {"max_iter": 0},
        {"max_iter": 2.5},
        {"method": "adi", "shifts": [1.0]},
        {"method": "adi", "shifts": [-1 + 1j]},
        {"method": "adi", "shifts": []},
        {"method": "dense", "shifts": [-1.0]},
    ],
)
def test_invalid_options_raise_model_error(options):
    A, B = _heat(4)
    with pytest.raises(ModelError):
        lyapunov_factor(A, B, discrete=False, **options)


@pytest.mark.parametrize("name", ["heat", "heat-discrete", "chain"])
def test_adi_reports_the_exact_residual_of_its_iterate(sparse_cases, name, monkeypatch):
    # Without the final column compression Z is the ADI iterate, whose residual
    # (of the model's own equation, also in discrete time) is ||W^T W||.
    import plantwise.linalg.lyapunov as lyapunov

    monkeypatch.setattr(lyapunov, "_compress", lambda Z, tol: Z)
    A, B, discrete, _ = sparse_cases[name]
    fac = lyapunov_factor(A, B, discrete=discrete, method="adi", tol=1e-8)
    assert fac.residual < 1e-8
    assert _factor_residual(A, fac.Z, B, discrete) == pytest.approx(fac.residual, rel=1e-3)


# ---------------------------------------------------------------------- both Gramians
@pytest.mark.parametrize("discrete", [False, True])
def test_gramians_are_the_kronecker_solutions_of_both_equations(discrete):
    A, B = _random_stable(7, 2, seed=11, discrete=discrete)
    C = np.random.default_rng(12).standard_normal((3, 7))
    P, Q = gramians(A, B, C, discrete=discrete)
    assert _rel(P, _kronecker_solution(A, B, discrete)) < RTOL_EQUATION
    assert _rel(Q, _kronecker_solution(A.T, C.T, discrete)) < RTOL_EQUATION


def test_gramians_of_a_sparse_model_equal_those_of_its_dense_copy():
    A, B = _heat(6)
    C = B.T
    P, Q = gramians(A, B, C, discrete=False)
    P_dense, Q_dense = gramians(A.toarray(), B, C, discrete=False)
    np.testing.assert_allclose(P, P_dense, rtol=1e-13)
    np.testing.assert_allclose(Q, Q_dense, rtol=1e-13)


def test_gramians_refuse_an_integrator_and_a_wrong_output_matrix():
    with pytest.raises(StabilityError, match="s = 0"):
        gramians([[-1.0, 0.0], [0.0, 0.0]], [[1.0], [1.0]], [[1.0, 1.0]], discrete=False)
    with pytest.raises(ModelError, match="C"):
        gramians([[-1.0]], [[1.0]], [[1.0, 2.0]], discrete=False)
