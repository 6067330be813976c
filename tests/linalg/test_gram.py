"""hankel_gram equals H H^T of the explicit block-Hankel matrix, for every chunking and source."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plantwise.data import HDF5Source, IOData, ParquetSource, StreamSource, ZarrSource, as_chunk_source
from plantwise.errors import DataError, InsufficientDataError, ModelError
from plantwise.linalg import Execution, GramResult, block_toeplitz, hankel_edge_terms, hankel_gram, lagged_correlations

RTOL = 1e-12


def _hankel(u: np.ndarray, y: np.ndarray, i: int) -> np.ndarray:
    """Explicit block-Hankel matrix, block row k = [u(k..k+j-1); y(k..k+j-1)] (the oracle)."""
    z = np.hstack([u, y])
    j = z.shape[0] - 2 * i + 1
    return np.vstack([z[k : k + j].T for k in range(2 * i)])


def _gram(experiments, i):
    return sum(_hankel(u, y, i) @ _hankel(u, y, i).T for u, y in experiments)


def _rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def _data(n, m, l, seed=0):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, m)), rng.standard_normal((n, l))


# ---------------------------------------------------------------------- building blocks


def test_lagged_correlations_are_the_sums_of_lagged_outer_products():
    z = np.random.default_rng(1).standard_normal((37, 3))
    C = lagged_correlations(z, 9)
    assert C.shape == (10, 3, 3)
    for d in range(10):
        np.testing.assert_allclose(C[d], z[d:].T @ z[: 37 - d], rtol=1e-13, atol=1e-12)


def test_lagged_correlations_beyond_the_record_are_zero():
    C = lagged_correlations(np.arange(1.0, 4.0), 5)
    np.testing.assert_array_equal(C.ravel(), [14.0, 8.0, 3.0, 0.0, 0.0, 0.0])


def test_lagged_correlations_validate():
    with pytest.raises(DataError, match="NaN or inf"):
        lagged_correlations(np.array([1.0, np.nan]), 1)
    with pytest.raises(ModelError, match="max_lag"):
        lagged_correlations(np.ones(3), -1)


def test_block_toeplitz_puts_lag_a_minus_b_in_block_a_b():
    C = np.random.default_rng(2).standard_normal((4, 2, 2))
    C[0] = C[0] + C[0].T
    T = block_toeplitz(C)
    for a in range(4):
        for b in range(4):
            block = T[2 * a : 2 * a + 2, 2 * b : 2 * b + 2]
            np.testing.assert_array_equal(block, C[a - b] if a >= b else C[b - a].T)
    with pytest.raises(DataError, match=r"\(K, q, q\)"):
        block_toeplitz(np.ones((3, 2)))


@pytest.mark.parametrize(("n", "i"), [(4, 2), (7, 2), (20, 3), (9, 1)])
def test_edge_terms_are_what_the_hankel_matrix_misses(n, i):
    u, y = _data(n, 1, 2, seed=n)
    z = np.hstack([u, y])
    C = lagged_correlations(z, 2 * i - 1)
    E = hankel_edge_terms(z[: 2 * i - 1], z[n - 2 * i + 1 :], i)
    np.testing.assert_allclose(block_toeplitz(C) - E, _gram([(u, y)], i), rtol=1e-13, atol=1e-12)
    np.testing.assert_array_equal(E, E.T)


def test_edge_terms_validate_shapes():
    with pytest.raises(DataError, match="head"):
        hankel_edge_terms(np.ones((4, 2)), np.ones((3, 2)), 2)
    with pytest.raises(DataError, match="tail"):
        hankel_edge_terms(np.ones((3, 2)), np.ones((3, 1)), 2)


# ---------------------------------------------------------------------- hankel_gram


@pytest.mark.parametrize(
    ("n", "m", "l", "i", "chunk"),
    [
        (50, 1, 1, 1, 7),
        (101, 2, 3, 4, 3),  # chunks shorter than 2i
        (101, 2, 3, 4, 1),  # one sample per chunk
        (240, 3, 2, 6, 64),  # chunk size not dividing N
        (240, 3, 2, 6, 240),  # one chunk
        (333, 0, 2, 5, 50),  # no inputs
        (12, 2, 1, 3, 5),  # j = 7 columns, fewer than the 18 rows
        (8, 1, 1, 4, 3),  # exactly 2i samples: one column
        (3000, 10, 10, 20, 1000),  # the benchmark's channels and horizon
    ],
)
def test_gram_equals_explicit_hankel_product(n, m, l, i, chunk):
    u, y = _data(n, m, l, seed=n + i)
    res = hankel_gram(as_chunk_source((y, u)), i, execution=Execution(chunk_size=chunk))
    H = _hankel(u, y, i)
    assert isinstance(res, GramResult)
    assert res.gram.shape == (2 * i * (m + l),) * 2
    assert _rel(res.gram, H @ H.T) < RTOL
    np.testing.assert_array_equal(res.gram, res.gram.T)
    assert (res.n_columns, res.n_samples, res.n_inputs, res.n_outputs, res.horizon, res.experiments) == (
        n - 2 * i + 1, n, m, l, i, 1,
    )


def test_gram_of_data_with_a_large_mean_keeps_its_accuracy():
    u, y = _data(500, 2, 2)
    u, y = u + 1e3, 50.0 * y - 7e2
    res = hankel_gram(as_chunk_source((y, u)), 5, execution=Execution(chunk_size=37))
    assert _rel(res.gram, _gram([(u, y)], 5)) < RTOL


def test_multi_experiment_gram_is_the_sum_without_columns_across_joins():
    parts = [_data(n, 2, 1, seed=n) for n in (40, 9, 73)]
    data = IOData.merge(*[IOData(y, u) for u, y in parts])
    res = hankel_gram(as_chunk_source(data), 3, execution=Execution(chunk_size=8))
    assert _rel(res.gram, _gram(parts, 3)) < RTOL
    assert res.n_columns == sum(len(u) - 5 for u, _ in parts) and res.experiments == 3
    joined = np.vstack([u for u, _ in parts]), np.vstack([y for _, y in parts])
    assert _rel(hankel_gram(as_chunk_source((joined[1], joined[0])), 3).gram, res.gram) > 1e-3  # joining would differ


def test_names_follow_the_data():
    u, y = _data(30, 2, 1)
    res = hankel_gram(as_chunk_source(IOData(y, u, input_names=["FF", "p"], output_names=["T"])), 2)
    assert res.input_names == ("FF", "p") and res.output_names == ("T",)


@given(
    n=st.integers(2, 60),
    i=st.integers(1, 5),
    m=st.integers(0, 2),
    l=st.integers(1, 2),
    chunk=st.integers(1, 70),
    seed=st.integers(0, 2**16),
)
@settings(max_examples=60, deadline=None)
def test_gram_does_not_depend_on_the_chunking(n, i, m, l, chunk, seed):
    if n < 2 * i:
        n = 2 * i
    u, y = _data(n, m, l, seed)
    assert _rel(hankel_gram(as_chunk_source((y, u)), i, execution=Execution(chunk_size=chunk)).gram, _gram([(u, y)], i)) < RTOL


# ---------------------------------------------------------------------- sources


def _write_parquet(path, u, y, row_group_size=50):
    columns = {f"u{k}": u[:, k] for k in range(u.shape[1])} | {f"y{k}": y[:, k] for k in range(y.shape[1])}
    pq.write_table(pa.table(columns), path, row_group_size=row_group_size)
    return ParquetSource(path, inputs=[f"u{k}" for k in range(u.shape[1])], outputs=[f"y{k}" for k in range(y.shape[1])])


def test_gram_from_memmaps(tmp_path):
    u, y = _data(400, 2, 2)
    np.save(tmp_path / "u.npy", u.astype(np.float32))
    np.save(tmp_path / "y.npy", y)
    mu, my = np.load(tmp_path / "u.npy", mmap_mode="r"), np.load(tmp_path / "y.npy", mmap_mode="r")
    res = hankel_gram(as_chunk_source((my, mu)), 4, execution=Execution(chunk_size=33))
    assert _rel(res.gram, _gram([(u.astype(np.float32).astype(float), y)], 4)) < RTOL


def test_gram_from_parquet_hdf5_zarr_and_streams(tmp_path):
    h5py = pytest.importorskip("h5py")
    zarr = pytest.importorskip("zarr")
    parts = [_data(n, 2, 1, seed=n) for n in (120, 77, 95, 60)]
    parquet = _write_parquet(tmp_path / "a.parquet", *parts[0], row_group_size=31)
    with h5py.File(tmp_path / "b.h5", "w") as f:
        f["u"], f["y"] = parts[1]
    group = zarr.open_group(str(tmp_path / "c.zarr"), mode="w")
    group.create_array("u", data=parts[2][0], chunks=(16, 2))
    group.create_array("y", data=parts[2][1], chunks=(16, 1))
    u3, y3 = parts[3]
    stream = StreamSource(
        lambda: ({"u0": u3[s : s + 13, 0], "u1": u3[s : s + 13, 1], "y0": y3[s : s + 13, 0]} for s in range(0, 60, 13)),
        inputs=["u0", "u1"], outputs=["y0"],
    )
    sources = [
        parquet, HDF5Source(tmp_path / "b.h5", u_key="u", y_key="y"), ZarrSource(tmp_path / "c.zarr", u_key="u", y_key="y"),
        stream,
    ]
    res = hankel_gram(as_chunk_source(sources), 4, execution=Execution(chunk_size=10))
    assert _rel(res.gram, _gram(parts, 4)) < RTOL
    assert res.experiments == 4 and res.n_samples == 352


# ---------------------------------------------------------------------- bad input


def test_nan_in_the_third_chunk_names_the_sample():
    u, y = _data(100, 2, 2)
    u[25, 1] = np.nan
    with pytest.raises(DataError, match="input 'u1' is NaN or inf at sample 25 of experiment 0"):
        hankel_gram(as_chunk_source((y, u)), 3, execution=Execution(chunk_size=10))


def test_too_short_experiment_names_it_and_the_minimum():
    parts = [IOData(*_data(50, 1, 1)[::-1]), IOData(*_data(7, 1, 1)[::-1], name="short")]
    with pytest.raises(InsufficientDataError, match=r"experiment 1 \('short'\) has 7 samples.*at least 2 \* horizon = 8"):
        hankel_gram(as_chunk_source(IOData.merge(*parts)), 4)


def test_too_short_stream_is_found_after_reading():
    stream = StreamSource(lambda: iter([{"u": np.ones(3), "y": np.arange(3.0)}]), inputs=["u"], outputs=["y"])
    with pytest.raises(InsufficientDataError, match="experiment 0 has 3 samples"):
        hankel_gram(as_chunk_source(stream), 2)


@pytest.mark.parametrize("horizon", [0, -1, 1.5, True])
def test_horizon_must_be_a_positive_integer(horizon):
    u, y = _data(30, 1, 1)
    with pytest.raises(ModelError, match="horizon"):
        hankel_gram(as_chunk_source((y, u)), horizon)


def test_schema_mismatch_between_experiments():
    with pytest.raises(DataError, match="experiment 1 has 1 inputs and 1 outputs"):
        hankel_gram(as_chunk_source([_data(30, 2, 1)[::-1], _data(30, 1, 1)[::-1]]), 2)


def test_callers_arrays_are_untouched():
    u, y = _data(60, 2, 1)
    u0, y0 = u.copy(), y.copy()
    hankel_gram(as_chunk_source((y, u)), 3, execution=Execution(chunk_size=7))
    np.testing.assert_array_equal(u, u0)
    np.testing.assert_array_equal(y, y0)
