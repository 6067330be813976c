"""Balanced truncation and SPA against an independent balancing (Laub's algorithm) and the error bound."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import linalg

from plantwise.errors import ModelError, StabilityError
from plantwise.models import StateSpace
from plantwise.reduce import balanced_truncation, gramians, hankel_singular_values, stable_part


def _random_stable(seed, n=9, m=2, p=3, discrete=False):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    if discrete:
        A *= rng.uniform(0.5, 0.95) / np.max(np.abs(np.linalg.eigvals(A)))
    else:
        A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.1, 1.0)) * np.eye(n)
    return StateSpace(A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m)),
                      Ts=1.0 if discrete else None)


def _grid(g):
    return np.linspace(0, np.pi, 400) if g.is_discrete else np.logspace(-3, 3, 400)


def _hinf_on_grid(g, h):
    w = _grid(g)
    return float(np.max(np.linalg.svd(g.freqresp(w).response - h.freqresp(w).response, compute_uv=False)))


def _laub_balanced(g):
    """Balanced realization by Laub et al. (1987): P = R R^T, R^T Q R = U S^2 U^T, T = R U S^-1/2."""
    A, B, C = (np.asarray(M) for M in (g.A, g.B, g.C))
    if g.is_discrete:
        P = linalg.solve_discrete_lyapunov(A, B @ B.T)
        Q = linalg.solve_discrete_lyapunov(A.T, C.T @ C)
    else:
        P = linalg.solve_continuous_lyapunov(A, -B @ B.T)
        Q = linalg.solve_continuous_lyapunov(A.T, -C.T @ C)
    R = linalg.cholesky((P + P.T) / 2, lower=True)
    w, U = linalg.eigh(R.T @ Q @ R)
    order = np.argsort(w)[::-1]
    s = np.sqrt(w[order])
    T = R @ U[:, order] / np.sqrt(s)
    Ti = linalg.inv(T)
    return Ti @ A @ T, Ti @ B, C @ T, s


@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_hankel_singular_values_match_the_eigenvalues_of_pq(seed, discrete):
    g = _random_stable(seed, discrete=discrete)
    P, Q = gramians(g)
    reference = np.sort(np.sqrt(np.abs(np.linalg.eigvals(P @ Q).real)))[::-1]
    # sqrt(eig(PQ)) is accurate relative to the largest value only (the product squares the conditioning)
    np.testing.assert_allclose(hankel_singular_values(g), reference, rtol=1e-8, atol=1e-8 * reference[0])


@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_truncation_equals_truncating_an_independently_balanced_realization(seed, discrete):
    g = _random_stable(seed, discrete=discrete)
    Ab, Bb, Cb, _ = _laub_balanced(g)
    r = 4
    ref = StateSpace(Ab[:r, :r], Bb[:r], Cb[:, :r], np.asarray(g.D), Ts=g.Ts)
    ours = balanced_truncation(g, r).model
    w = _grid(g)
    G_ref = ref.freqresp(w).response
    np.testing.assert_allclose(ours.freqresp(w).response, G_ref, rtol=1e-6, atol=1e-6 * np.max(np.abs(G_ref)))


@pytest.mark.parametrize("method", ["truncate", "spa"])
@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize("seed", range(6))
def test_error_bound_holds_and_reduced_models_are_stable(seed, discrete, method):
    g = _random_stable(seed + 10, n=10, discrete=discrete)
    for r in (1, 3, 6):
        result = balanced_truncation(g, r, method=method)
        assert result.model.n_states == r
        assert result.model.is_stable()
        assert _hinf_on_grid(g, result.model) <= result.error_bound * (1 + 1e-9)


def test_singular_perturbation_keeps_the_dc_gain():
    g = _random_stable(3)
    reduced = balanced_truncation(g, 2, method="spa").model
    np.testing.assert_allclose(reduced.dcgain(), g.dcgain(), rtol=1e-9, atol=1e-12)


def test_tolerance_picks_the_smallest_order_within_the_bound():
    g = _random_stable(5)
    result = balanced_truncation(g, tol=0.5)
    assert result.error_bound <= 0.5
    smaller = balanced_truncation(g, result.model.n_states - 1) if result.model.n_states else None
    assert smaller is None or smaller.error_bound > 0.5


def test_integrating_model_is_refused_and_its_stable_part_can_be_reduced():
    g = _random_stable(1, n=6, m=1, p=1)
    integrator = StateSpace([[0.0]], [[1.0]], [[2.0]], Ts=None)
    plant = g.parallel(integrator)
    with pytest.raises(StabilityError, match="stable_only"):
        balanced_truncation(plant, 3)
    result = balanced_truncation(plant, 3, stable_only=True)
    poles = result.model.poles()
    assert result.model.n_states == 3 and np.min(np.abs(poles)) < 1e-9  # the integrator is kept exactly
    s, rest = stable_part(plant)
    assert rest.n_states == 1 and s.is_stable()
    w = np.logspace(-2, 2, 50)
    np.testing.assert_allclose(s.freqresp(w).response + rest.freqresp(w).response, plant.freqresp(w).response, rtol=1e-9)


def test_bad_orders_and_methods_raise_model_errors():
    g = _random_stable(0)
    with pytest.raises(ModelError, match="exceeds"):
        balanced_truncation(g, 20)
    with pytest.raises(ModelError, match="exactly one"):
        balanced_truncation(g)
    with pytest.raises(ModelError, match="method"):
        balanced_truncation(g, 2, method="modal")


def test_balanced_truncation_matches_pymor_where_it_is_installed():
    """python-control's balred needs slycot (no wheel here, no Fortran compiler); pyMOR's BTReductor is the
    independent peer implementation (not a dependency: ``pip install pymor`` to run this)."""
    pymor_iosys = pytest.importorskip("pymor.models.iosys")
    from pymor.reductors.bt import BTReductor

    for seed in range(4):
        g = _random_stable(seed + 20, n=12)
        fom = pymor_iosys.LTIModel.from_matrices(*(np.asarray(M) for M in (g.A, g.B, g.C, g.D)))
        np.testing.assert_allclose(hankel_singular_values(g), fom.hsv()[: g.n_states], rtol=1e-8,
                                   atol=1e-10 * fom.hsv()[0])
        for r in (2, 5):
            rom = BTReductor(fom).reduce(r)
            w = np.logspace(-2, 2, 60)
            G_ref = np.stack([rom.transfer_function.eval_tf(1j * x) for x in w])
            np.testing.assert_allclose(balanced_truncation(g, r).model.freqresp(w).response, G_ref, rtol=1e-6,
                                       atol=1e-8 * np.max(np.abs(G_ref)))


def test_a_model_with_entries_spanning_160_orders_is_reduced_in_balanced_state_coordinates():
    # x = D x', D = diag(1e80, 1e-80), turns A = [[0.5, 1e160], [0, 0.3]] into [[0.5, 1], [0, 0.3]]:
    # the Gramians of the original overflow, those of the scaled realization do not, and the Hankel
    # singular values are the same in both.
    from plantwise.errors import NumericalError

    original = StateSpace([[0.5, 1e160], [0.0, 0.3]], [[1.0], [1.0]], [[1.0, 0.0]], [[0.0]], Ts=1.0)
    scaled = StateSpace([[0.5, 1.0], [0.0, 0.3]], [[1e-80], [1e80]], [[1e80, 0.0]], [[0.0]], Ts=1.0)
    P, Q = gramians(scaled)

    def factor(M):  # M = F F^T by eigh (P Q itself, about 1e320, would overflow)
        w, V = linalg.eigh(M)
        return V * np.sqrt(np.maximum(w, 0.0))

    expected = linalg.svd(factor(Q).T @ factor(P), compute_uv=False)
    np.testing.assert_allclose(hankel_singular_values(original), expected, rtol=1e-8)
    with pytest.raises(NumericalError, match="exceed double precision"):
        gramians(original)
    reduced = balanced_truncation(original, 1).model
    omega = np.array([0.1, 1.0])
    np.testing.assert_allclose(reduced.freqresp(omega).response, balanced_truncation(scaled, 1).model.freqresp(
        omega).response, rtol=1e-8)
