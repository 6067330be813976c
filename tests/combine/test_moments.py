"""Exact moments of convolutions of Gaussian vectors against Monte Carlo with computed standard errors."""

from __future__ import annotations

import numpy as np
import pytest

from plantwise.combine import collapse_convolution, convolution_moments, convolve_pair, gaussian_moment
from plantwise.combine import product_cross_covariance
from plantwise.errors import DataError, ModelError, NumericalError

N_DRAWS = 1_000_000
Z_LIMIT = 4.0


def _correlated(sizes, seed, strength=0.8):
    rng = np.random.default_rng(seed)
    d = sum(sizes)
    L = rng.standard_normal((d, d))
    cov = strength * (L @ L.T) / d + (1 - strength) * np.diag(rng.uniform(0.05, 0.2, d))
    return rng.uniform(-1.5, 1.5, d), 0.3 * cov


def _draw_chain(mean, cov, sizes, n, seed):
    z = np.random.default_rng(seed).multivariate_normal(mean, cov, size=n)
    edges = np.cumsum([0, *sizes])
    c = z[:, : edges[1]]
    for k in range(1, len(sizes)):
        b = z[:, edges[k]: edges[k + 1]]
        out = np.zeros((n, c.shape[1] + b.shape[1] - 1))
        for j in range(b.shape[1]):
            out[:, j: j + c.shape[1]] += c * b[:, j: j + 1]
        c = out
    return c


def _z_scores(mean, cov, draws):
    """(mean - sample mean)/SE and (cov - sample cov)/SE entrywise, SE from the draws themselves."""
    n = draws.shape[0]
    m = draws.mean(axis=0)
    centred = draws - m
    z_mean = (mean - m) / (draws.std(axis=0) / np.sqrt(n))
    products = centred[:, :, None] * centred[:, None, :]
    sample_cov = products.mean(axis=0)
    se_cov = products.std(axis=0) / np.sqrt(n)
    return z_mean, (cov - sample_cov) / se_cov


def test_gaussian_moment_matches_closed_form_fourth_moment():
    mu, s2 = 0.7, 1.3
    e4 = gaussian_moment([(np.eye(1), np.zeros(1))] * 4, [mu], [[s2]])
    assert e4.shape == (1, 1, 1, 1)
    assert e4[0, 0, 0, 0] == pytest.approx(mu**4 + 6 * mu**2 * s2 + 3 * s2**2, rel=1e-14)


def test_gaussian_moment_of_affine_slots_is_symmetric_in_slot_order():
    mean, cov = _correlated((3,), 1)
    rng = np.random.default_rng(2)
    slots = [(rng.standard_normal((2, 3)), rng.standard_normal(2)) for _ in range(3)]
    t = gaussian_moment(slots, mean, cov)
    swapped = gaussian_moment([slots[2], slots[0], slots[1]], mean, cov)
    np.testing.assert_allclose(t, np.transpose(swapped, (1, 2, 0)), rtol=1e-13, atol=1e-13)


def test_collapse_convolution_is_convolution_of_outer_product():
    a, b, c = np.array([1.0, 2.0]), np.array([3.0, -1.0, 0.5]), np.array([2.0, 4.0])
    tensor = np.einsum("i,j,k->ijk", a, b, c)
    np.testing.assert_allclose(collapse_convolution(tensor, (3,)), np.convolve(np.convolve(a, b), c), rtol=1e-15)


def test_pair_closed_form_equals_general_isserlis():
    mean, cov = _correlated((3, 2), 3)
    m1, c1 = convolve_pair(mean, cov, (3, 2))
    m2, c2 = convolution_moments(mean, cov, (3, 2))
    np.testing.assert_allclose(m1, m2, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(c1, c2, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("sizes", [(3, 2), (2, 2, 2)])
def test_exact_convolution_moments_agree_with_monte_carlo_of_correlated_vectors(sizes):
    mean, cov = _correlated(sizes, 4)
    exact_mean, exact_cov = convolution_moments(mean, cov, sizes)
    z_mean, z_cov = _z_scores(exact_mean, exact_cov, _draw_chain(mean, cov, sizes, N_DRAWS, 5))
    assert np.max(np.abs(z_mean)) < Z_LIMIT
    assert np.max(np.abs(z_cov)) < Z_LIMIT


def test_means_only_product_is_biased_beyond_sampling_error_for_correlated_vectors():
    sizes = (2, 2)
    mean, cov = _correlated(sizes, 4)
    naive = np.convolve(mean[:2], mean[2:])
    z_mean, _ = _z_scores(naive, np.zeros((3, 3)), _draw_chain(mean, cov, sizes, N_DRAWS, 5))
    assert np.max(np.abs(z_mean)) > 10 * Z_LIMIT


def test_product_cross_covariance_agrees_with_monte_carlo():
    sizes = (2, 2, 3)
    mean, cov = _correlated(sizes, 6)
    cross = product_cross_covariance(mean, cov, sizes)
    z = np.random.default_rng(7).multivariate_normal(mean, cov, size=N_DRAWS)
    a, b = z[:, :2], z[:, 2:4]
    ab = np.column_stack([a[:, 0] * b[:, 0], a[:, 0] * b[:, 1] + a[:, 1] * b[:, 0], a[:, 1] * b[:, 1]])
    products = (ab - ab.mean(0))[:, :, None] * (z[:, 4:] - z[:, 4:].mean(0))[:, None, :]
    zscore = (cross - products.mean(0)) / (products.std(0) / np.sqrt(N_DRAWS))
    assert np.max(np.abs(zscore)) < Z_LIMIT


def test_sequential_equals_exact_for_independent_vectors():
    sizes = (2, 3, 2)
    rng = np.random.default_rng(8)
    mean = rng.uniform(-1, 1, 7)
    blocks = []
    for s in sizes:
        L = rng.standard_normal((s, s))
        blocks.append(0.2 * L @ L.T)
    from scipy.linalg import block_diag

    cov = block_diag(*blocks)
    m_exact, c_exact = convolution_moments(mean, cov, sizes)
    m_seq, c_seq = convolution_moments(mean, cov, sizes, method="sequential")
    np.testing.assert_allclose(m_seq, m_exact, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(c_seq, c_exact, rtol=1e-11, atol=1e-12)


def test_sequential_chain_of_correlated_vectors_is_an_approximation_monte_carlo_rejects():
    sizes = (1, 2, 2)
    mean, cov = _correlated(sizes, 1, strength=0.95)
    m_seq, c_seq = convolution_moments(mean, cov, sizes, method="sequential")
    m_ex, c_ex = convolution_moments(mean, cov, sizes)
    np.testing.assert_allclose(m_seq, m_ex, rtol=1e-12, atol=1e-13)  # means need only third moments
    _, z_cov = _z_scores(m_ex, c_seq, _draw_chain(mean, cov, sizes, N_DRAWS, 9))
    assert np.max(np.abs(z_cov)) > 2 * Z_LIMIT


def test_bad_inputs_raise_package_errors():
    with pytest.raises(NumericalError, match="positive semidefinite"):
        convolve_pair([0, 0], [[1.0, 2.0], [2.0, 1.0]], (1, 1))
    with pytest.raises(DataError, match="2 entries"):
        convolve_pair([0, 0, 0], np.eye(2), (1, 1))
    with pytest.raises(DataError, match="NaN"):
        convolution_moments([np.nan, 0], np.eye(2), (1, 1))
    with pytest.raises(ModelError, match="method"):
        convolution_moments([0, 0], np.eye(2), (1, 1), method="fast")
    with pytest.raises(ModelError, match="at least one coefficient"):
        convolution_moments([0], np.eye(1), (1, 0))
