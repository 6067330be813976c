"""markov_parameters against an explicit loop of matrix powers, dense and sparse."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from plantwise.errors import ModelError
from plantwise.linalg.markov import markov_parameters


def _system(seed: int = 3, n: int = 5, m: int = 2, l: int = 3):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    return A, rng.standard_normal((n, m)), rng.standard_normal((l, n)), rng.standard_normal((l, m))


def _loop(A, B, C, D, n):
    return np.stack([D] + [C @ np.linalg.matrix_power(A, k - 1) @ B for k in range(1, n)])


def test_markov_parameters_are_d_then_c_a_powers_b():
    A, B, C, D = _system()
    np.testing.assert_allclose(markov_parameters(A, B, C, D, 12), _loop(A, B, C, D, 12), rtol=1e-12, atol=1e-14)


def test_sparse_matrices_give_the_dense_markov_parameters():
    A, B, C, D = _system(seed=4)
    A[np.abs(A) < 0.5] = 0.0
    h = markov_parameters(sp.csr_array(A), sp.csr_array(B), sp.csr_array(C), D, 9)
    assert isinstance(h, np.ndarray)
    np.testing.assert_allclose(h, _loop(A, B, C, D, 9), rtol=1e-12, atol=1e-14)


def test_one_parameter_is_the_feedthrough():
    A, B, C, D = _system()
    np.testing.assert_array_equal(markov_parameters(A, B, C, D, 1), D[None])


def test_mismatched_matrices_and_lengths_are_refused():
    A, B, C, D = _system()
    with pytest.raises(ModelError, match="do not form"):
        markov_parameters(A, B[:-1], C, D, 3)
    with pytest.raises(ModelError, match="do not form"):
        markov_parameters(A, B, C, D[:, :1], 3)
    with pytest.raises(ModelError, match=">= 1"):
        markov_parameters(A, B, C, D, 0)
