"""Streaming TSQR: R^T R = H H^T, R is the Cholesky factor, and it stays accurate where the Gram cannot."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import linalg

from plantwise.data import IOData, ParquetSource, as_chunk_source
from plantwise.errors import DataError, InsufficientDataError, ModelError
from plantwise.linalg import Execution, hankel_gram, hankel_r_factor

RTOL = 1e-12


def _hankel(u, y, i):
    z = np.hstack([u, y])
    j = z.shape[0] - 2 * i + 1
    return np.vstack([z[k : k + j].T for k in range(2 * i)])


def _data(n, m, l, seed=0):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, m)), rng.standard_normal((n, l))


def _rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


@pytest.mark.parametrize(
    ("n", "m", "l", "i", "chunk"),
    [(60, 1, 1, 1, 7), (101, 2, 3, 4, 3), (240, 3, 2, 6, 64), (333, 0, 2, 5, 1000), (12, 2, 1, 3, 5), (8, 1, 1, 4, 1)],
)
def test_r_factor_reproduces_the_gram(n, m, l, i, chunk):
    u, y = _data(n, m, l, seed=n)
    R, j = hankel_r_factor(as_chunk_source((y, u)), i, execution=Execution(chunk_size=chunk))
    H = _hankel(u, y, i)
    assert j == H.shape[1] and R.shape == (H.shape[0],) * 2
    np.testing.assert_array_equal(R, np.triu(R))
    assert np.all(np.diagonal(R) >= 0)
    assert _rel(R.T @ R, H @ H.T) < RTOL


def test_r_factor_is_the_cholesky_factor_up_to_row_signs():
    u, y = _data(500, 2, 2)
    R, _ = hankel_r_factor(as_chunk_source((y, u)), 4, execution=Execution(chunk_size=61))
    H = _hankel(u, y, 4)
    chol = linalg.cholesky(H @ H.T, lower=False)
    np.testing.assert_allclose(np.abs(R), np.abs(chol), rtol=0, atol=1e-10 * np.abs(chol).max())
    np.testing.assert_allclose(R, chol, rtol=0, atol=1e-10 * np.abs(chol).max())  # diag >= 0 fixes the signs


def test_large_blocks_of_windows_are_folded_into_the_running_r():
    # 2iq = 16 columns and 3000 windows per chunk: several QR blocks of window rows per chunk.
    u, y = _data(6000, 1, 1, seed=3)
    R, j = hankel_r_factor(as_chunk_source((y, u)), 8, execution=Execution(chunk_size=3000))
    H = _hankel(u, y, 8)
    assert _rel(R.T @ R, H @ H.T) < RTOL


def test_r_factor_is_accurate_where_the_gram_loses_the_small_directions():
    # An input that is a constant plus a tiny excitation: H has singular values spread over
    # ~1e8, so H H^T spans ~1e16 and its Cholesky factor loses the small ones.
    rng = np.random.default_rng(4)
    n, i = 2000, 3
    u = 1.0 + 1e-7 * rng.standard_normal((n, 1))
    y = rng.standard_normal((n, 1))
    H = _hankel(u, y, i)
    reference = linalg.qr(H.T, mode="r")[0][: H.shape[0]]
    reference *= np.where(np.diagonal(reference) < 0, -1.0, 1.0)[:, None]
    R, _ = hankel_r_factor(as_chunk_source((y, u)), i, execution=Execution(chunk_size=97))
    diag = np.diagonal(reference)
    assert diag.min() < 1e-6 * diag.max()  # the data are as poorly conditioned as intended
    assert np.max(np.abs(np.diagonal(R) - diag) / diag) < 1e-8
    gram = hankel_gram(as_chunk_source((y, u)), i, execution=Execution(chunk_size=97)).gram
    try:
        gram_error = np.max(np.abs(np.diagonal(linalg.cholesky(gram, lower=False)) - diag) / diag)
    except linalg.LinAlgError:
        gram_error = np.inf
    assert gram_error > 1e-4


def test_multi_experiment_r_factor_sums_the_experiments(tmp_path):
    parts = [_data(n, 1, 2, seed=n) for n in (33, 10, 58)]
    data = IOData.merge(*[IOData(y, u) for u, y in parts])
    R, j = hankel_r_factor(as_chunk_source(data), 3, execution=Execution(chunk_size=8))
    gram = sum(_hankel(u, y, 3) @ _hankel(u, y, 3).T for u, y in parts)
    assert j == sum(len(u) - 5 for u, _ in parts)
    assert _rel(R.T @ R, gram) < RTOL


def test_r_factor_from_a_parquet_file(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    u, y = _data(150, 2, 1)
    pq.write_table(pa.table({"a": u[:, 0], "b": u[:, 1], "c": y[:, 0]}), tmp_path / "d.parquet", row_group_size=40)
    R, _ = hankel_r_factor(as_chunk_source(ParquetSource(tmp_path / "d.parquet", inputs=["a", "b"], outputs=["c"])), 3, execution=Execution(chunk_size=17))
    H = _hankel(u, y, 3)
    assert _rel(R.T @ R, H @ H.T) < RTOL


@given(n=st.integers(2, 50), i=st.integers(1, 4), chunk=st.integers(1, 60), seed=st.integers(0, 2**16))
@settings(max_examples=40, deadline=None)
def test_r_factor_does_not_depend_on_the_chunking(n, i, chunk, seed):
    n = max(n, 2 * i)
    u, y = _data(n, 1, 1, seed)
    R, _ = hankel_r_factor(as_chunk_source((y, u)), i, execution=Execution(chunk_size=chunk))
    H = _hankel(u, y, i)
    assert _rel(R.T @ R, H @ H.T) < RTOL


def test_bad_input_is_refused_before_computing():
    u, y = _data(40, 1, 1)
    with pytest.raises(ModelError, match="horizon"):
        hankel_r_factor(as_chunk_source((y, u)), 0)
    with pytest.raises(InsufficientDataError, match="at least 2 \\* horizon = 42"):
        hankel_r_factor(as_chunk_source((y, u)), 21)
    u[31, 0] = np.inf
    with pytest.raises(DataError, match="sample 31"):
        hankel_r_factor(as_chunk_source((y, u)), 2, execution=Execution(chunk_size=10))
