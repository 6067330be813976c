"""Chunk sources: every reader yields the same validated chunks; bad data never get through."""

from __future__ import annotations

import os
import pickle

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from plantwise.data import (
    ArraySource,
    Chunk,
    ChunkSource,
    HDF5Source,
    IOData,
    ParquetSource,
    StreamSource,
    ZarrSource,
    as_chunk_source,
)
from plantwise.errors import DataError, FileFormatError, MissingDependencyError, ModelError

RNG = np.random.default_rng(0)
N, M, L = 23, 2, 3
U = RNG.standard_normal((N, M))
Y = RNG.standard_normal((N, L))


def _collect(source, chunk_size=5):
    chunks = list(source.chunks(chunk_size))
    return np.vstack([c.u for c in chunks]), np.vstack([c.y for c in chunks]), [len(c.u) for c in chunks]


def _parquet(tmp_path, u=U, y=Y, name="data.parquet", row_group_size=7):
    table = pa.table({**{f"in{k}": u[:, k] for k in range(u.shape[1])}, **{f"out{k}": y[:, k] for k in range(y.shape[1])}})
    path = tmp_path / name
    pq.write_table(table, path, row_group_size=row_group_size)
    return ParquetSource(path, inputs=[f"in{k}" for k in range(u.shape[1])], outputs=[f"out{k}" for k in range(y.shape[1])])


def _hdf5(tmp_path, u=U, y=Y):
    h5py = pytest.importorskip("h5py")
    path = tmp_path / "data.h5"
    with h5py.File(path, "w") as f:
        f["exp/u"] = u
        f["exp/y"] = y
    return HDF5Source(path, u_key="exp/u", y_key="exp/y")


def _zarr(tmp_path, u=U, y=Y):
    zarr = pytest.importorskip("zarr")
    path = tmp_path / "data.zarr"
    group = zarr.open_group(str(path), mode="w")
    group.create_array("u", data=u, chunks=(8, u.shape[1]))
    group.create_array("y", data=y, chunks=(8, y.shape[1]))
    return ZarrSource(path, u_key="u", y_key="y")


def _memmaps(tmp_path, u=U, y=Y):
    np.save(tmp_path / "u.npy", u)
    np.save(tmp_path / "y.npy", y)
    return np.load(tmp_path / "u.npy", mmap_mode="r"), np.load(tmp_path / "y.npy", mmap_mode="r")


def _stream(u=U, y=Y, size=6):
    def tables():
        for start in range(0, len(y), size):
            yield pd.DataFrame(
                {**{f"in{k}": u[start : start + size, k] for k in range(u.shape[1])},
                 **{f"out{k}": y[start : start + size, k] for k in range(y.shape[1])}}
            )

    return StreamSource(tables, inputs=[f"in{k}" for k in range(u.shape[1])], outputs=[f"out{k}" for k in range(y.shape[1])])


SOURCES = {
    "arrays": lambda tmp: ArraySource(u=U, y=Y),
    "iodata": lambda tmp: as_chunk_source(IOData(Y, U)).experiments[0],
    "memmap": lambda tmp: ArraySource(**dict(zip(("u", "y"), _memmaps(tmp), strict=True))),
    "parquet": _parquet,
    "hdf5": _hdf5,
    "zarr": _zarr,
    "stream": lambda tmp: _stream(),
}


# ---------------------------------------------------------------------- reading


@pytest.mark.parametrize("kind", SOURCES)
def test_every_source_yields_the_samples_in_order(kind, tmp_path):
    src = SOURCES[kind](tmp_path)
    u, y, sizes = _collect(src, 5)
    np.testing.assert_array_equal(u, U)
    np.testing.assert_array_equal(y, Y)
    assert (src.n_inputs, src.n_outputs) == (M, L)
    assert max(sizes) <= 6 and sum(sizes) == N


@pytest.mark.parametrize("kind", ["arrays", "memmap", "parquet", "hdf5", "zarr"])
def test_random_access_reads_any_row_range(kind, tmp_path):
    src = SOURCES[kind](tmp_path)
    assert src.random_access and src.n_samples == N
    for start, stop in [(0, N), (3, 9), (6, 8), (13, 14), (20, 23), (5, 5)]:
        chunk = src.read(start, stop)
        np.testing.assert_array_equal(chunk.u, U[start:stop])
        np.testing.assert_array_equal(chunk.y, Y[start:stop])
    with pytest.raises(DataError, match="outside"):
        src.read(10, N + 1)


@pytest.mark.parametrize("kind", ["memmap", "parquet", "hdf5", "zarr"])
def test_file_sources_pickle_small_and_read_after_unpickling(kind, tmp_path):
    src = SOURCES[kind](tmp_path)
    assert src.portable
    blob = pickle.dumps(src)
    assert len(blob) < 2000  # a path and keys, not the data
    np.testing.assert_array_equal(pickle.loads(blob).read(4, 11).y, Y[4:11])


def test_in_memory_arrays_and_memmap_slices_are_not_portable(tmp_path):
    u, y = _memmaps(tmp_path)
    assert not ArraySource(u=U, y=Y).portable
    assert not ArraySource(u=u[1:], y=y[1:]).portable  # a slice cannot be re-opened from its offset


def test_parquet_batch_size_sets_the_chunks(tmp_path):
    table = pa.table({"a": U[:, 0], "b": Y[:, 0]})
    pq.write_table(table, tmp_path / "d.parquet")
    src = ParquetSource(tmp_path / "d.parquet", inputs=["a"], outputs=["b"], batch_size=4)
    assert [len(c.u) for c in src.chunks(100)] == [4, 4, 4, 4, 4, 3]
    assert src.input_names == ("a",) and src.output_names == ("b",)


def test_time_series_sources_have_no_inputs(tmp_path):
    src = as_chunk_source((Y, None))
    assert (src.n_inputs, src.n_outputs) == (0, L)
    assert next(src.experiments[0].chunks(4)).u.shape == (4, 0)
    h5py = pytest.importorskip("h5py")
    with h5py.File(tmp_path / "ts.h5", "w") as f:
        f["y"] = Y[:, 0]
    ts = HDF5Source(tmp_path / "ts.h5", u_key=None, y_key="y")
    assert (ts.n_inputs, ts.n_outputs) == (0, 1) and ts.read(0, 3).y.shape == (3, 1)


def test_tuple_is_outputs_first_like_iodata():
    src = as_chunk_source((Y, U))
    np.testing.assert_array_equal(src.experiments[0].read(0, 3).u, U[:3])
    assert (src.n_inputs, src.n_outputs) == (M, L)


def test_iodata_experiments_become_experiments_with_names():
    a = IOData(Y[:10], U[:10], output_names=["T", "p", "L"], input_names=["FF", "Q"], name="day1")
    b = IOData(Y[10:], U[10:], output_names=["T", "p", "L"], input_names=["FF", "Q"], name="day2")
    src = as_chunk_source(IOData.merge(a, b), chunk_size=4)
    assert src.n_experiments == 2 and src.n_samples == N
    assert src.input_names == ("FF", "Q") and src.output_names == ("T", "p", "L")
    assert [e.label for e in src.experiments] == ["experiment 0 ('day1')", "experiment 1 ('day2')"]
    assert [(e, start, len(c.u)) for e, start, c in src.iter_chunks()] == [
        (0, 0, 4), (0, 4, 4), (0, 8, 2), (1, 0, 4), (1, 4, 4), (1, 8, 4), (1, 12, 1)
    ]


def test_a_list_mixes_sources_as_experiments(tmp_path):
    named = IOData(Y, U, input_names=["in0", "in1"], output_names=["out0", "out1", "out2"])
    src = as_chunk_source([named, (Y[:7], U[:7]), _parquet(tmp_path)])
    assert src.n_experiments == 3 and src.n_samples == 2 * N + 7
    assert src.input_names == ("in0", "in1")
    again = as_chunk_source(src, chunk_size=3, progress=False)
    assert again.chunk_size == 3 and again.n_experiments == 3


def test_progress_bar_runs(capsys):
    src = as_chunk_source((Y, U), chunk_size=5, progress=True)
    assert sum(len(c.u) for _, _, c in src.iter_chunks()) == N
    assert "samples" in capsys.readouterr().err


def test_sources_do_not_modify_or_copy_the_callers_arrays():
    u, y = U.copy(), Y.copy()
    chunk = next(ArraySource(u=u, y=y).chunks(5))
    assert np.shares_memory(chunk.u, u)
    np.testing.assert_array_equal(u, U)


# ---------------------------------------------------------------------- bad data


def _with_nan(x, row, col):
    x = x.copy()
    x[row, col] = np.nan
    return x


@pytest.mark.parametrize("kind", ["arrays", "memmap", "parquet", "hdf5", "zarr", "stream"])
def test_nan_in_the_third_chunk_names_experiment_channel_and_sample(kind, tmp_path):
    y = _with_nan(Y, 13, 1)  # chunk size 5: sample 13 is in the third chunk
    makers = {
        "arrays": lambda: ArraySource(u=U, y=y),
        "memmap": lambda: ArraySource(**dict(zip(("u", "y"), _memmaps(tmp_path, y=y), strict=True))),
        "parquet": lambda: _parquet(tmp_path, y=y),
        "hdf5": lambda: _hdf5(tmp_path, y=y),
        "zarr": lambda: _zarr(tmp_path, y=y),
        "stream": lambda: _stream(y=y, size=5),
    }
    src = as_chunk_source([(Y, U), makers[kind]()], chunk_size=5)
    chunks = src.iter_chunks()
    for _ in range(7):  # the 5 chunks of experiment 0 and 2 of experiment 1 are fine
        next(chunks)
    with pytest.raises(DataError, match=r"output '(y1|out1)' is NaN or inf at sample 13 of experiment 1"):
        next(chunks)


def test_parquet_nulls_are_missing_samples(tmp_path):
    table = pa.table({"a": pa.array([1.0, 2.0, None, 4.0]), "b": pa.array([1, 2, 3, 4])})
    pq.write_table(table, tmp_path / "n.parquet")
    src = ParquetSource(tmp_path / "n.parquet", inputs=["a"], outputs=["b"])
    with pytest.raises(DataError, match="input 'a' is NaN or inf at sample 2"):
        list(src.chunks(10))


def test_random_access_reads_are_validated_with_absolute_indices():
    src = as_chunk_source([(Y, U), (Y, _with_nan(U, 17, 0))]).experiments[1]
    np.testing.assert_array_equal(src.read(0, 17).u, U[:17])
    with pytest.raises(DataError, match="input 'u0' is NaN or inf at sample 17 of experiment 1"):
        src.read(15, 20)


def test_inf_is_refused_too():
    u = U.copy()
    u[4, 1] = -np.inf
    with pytest.raises(DataError, match="input 'u1' is NaN or inf at sample 4 "):
        list(ArraySource(u=u, y=Y).chunks(50))


def test_unequal_lengths_are_refused(tmp_path):
    with pytest.raises(DataError, match="23 samples but the outputs have 20"):
        ArraySource(u=U, y=Y[:20])
    h5py = pytest.importorskip("h5py")
    with h5py.File(tmp_path / "bad.h5", "w") as f:
        f["u"], f["y"] = U, Y[:20]
    with pytest.raises(DataError, match="23 samples but the outputs have 20"):
        HDF5Source(tmp_path / "bad.h5", u_key="u", y_key="y")


def test_stream_with_changing_columns_is_refused():
    def tables():
        yield pd.DataFrame({"a": [1.0, 2.0], "b": [1.0, 2.0]})
        yield pd.DataFrame({"a": [1.0, 2.0], "c": [1.0, 2.0]})

    src = StreamSource(tables, inputs=["a"], outputs=["b"])
    with pytest.raises(DataError, match=r"table at sample 2 .* schema changed"):
        list(src.chunks())


def test_stream_chunk_of_unequal_lengths_is_refused():
    class Broken(StreamSource):
        def _iter_raw(self, chunk_size):
            yield np.ones((3, 1)), np.ones((3, 1))
            yield np.ones((3, 1)), np.ones((2, 1))

    with pytest.raises(DataError, match="chunk at sample 3 .* 3 input rows but 2 output rows"):
        list(Broken(lambda: (), inputs=["a"], outputs=["b"]).chunks())


def test_chunk_with_other_column_count_is_refused():
    class Widening(StreamSource):
        def _iter_raw(self, chunk_size):
            yield np.ones((3, 1)), np.ones((3, 1))
            yield np.ones((3, 2)), np.ones((3, 1))

    with pytest.raises(DataError, match=r"chunk at sample 3 .* shape \(3, 2\).*schema changed"):
        list(Widening(lambda: (), inputs=["a"], outputs=["b"]).chunks())


def test_one_shot_stream_refuses_a_second_pass():
    tables = iter([{"a": np.ones(3), "b": np.zeros(3)}])
    src = StreamSource(tables, inputs=["a"], outputs=["b"])
    assert len(list(src.chunks())) == 1
    with pytest.raises(DataError, match="already read"):
        list(src.chunks())
    again = StreamSource(iter([{"a": np.ones(3), "b": np.zeros(3)}]), inputs=["a"], outputs=["b"])
    list(as_chunk_source(again).experiments[0].chunks())
    with pytest.raises(DataError, match="already read"):  # the labelled copy used the one pass
        list(again.chunks())


def test_stream_missing_column_is_named():
    src = StreamSource(lambda: iter([{"a": np.ones(3)}]), inputs=["a"], outputs=["b"])
    with pytest.raises(DataError, match=r"no column\(s\) \['b'\]"):
        list(src.chunks())


def test_experiments_with_other_channels_are_refused(tmp_path):
    named = IOData(Y, U, input_names=["FF", "Q"], output_names=["T", "p", "L"])
    with pytest.raises(DataError, match="experiment 1 has 1 inputs and 3 outputs"):
        as_chunk_source([(Y, U), (Y, U[:, :1])])
    with pytest.raises(DataError, match=r"experiment 1 \('data.parquet'\) has inputs \['in0', 'in1'\]"):
        as_chunk_source([named, _parquet(tmp_path)])
    # unnamed arrays take the names of the named experiments
    assert as_chunk_source([(Y, U), named]).input_names == ("FF", "Q")


@pytest.mark.parametrize(
    ("make", "error", "fragment"),
    [
        (lambda tmp: as_chunk_source(str(tmp / "x.parquet")), DataError, "ParquetSource"),
        (lambda tmp: as_chunk_source({"u": U}), DataError, "cannot read data from a dict"),
        (lambda tmp: as_chunk_source([]), DataError, "empty list"),
        (lambda tmp: ChunkSource([]), DataError, "at least one experiment"),
        (lambda tmp: ParquetSource(tmp / "missing.parquet", inputs=["a"], outputs=["b"]), FileFormatError, "does not exist"),
        (lambda tmp: _parquet(tmp).__class__(tmp / "data.parquet", inputs=["in0", "zz"], outputs=["out0"]), FileFormatError,
         r"no column\(s\) \['zz'\]"),
        (lambda tmp: as_chunk_source((Y, U), chunk_size=0), ModelError, "chunk_size must be >= 1"),
        (lambda tmp: ArraySource(u=U, y=Y + 1j), DataError, "real-valued"),
        (lambda tmp: ArraySource(u=U[:, :, None], y=Y), DataError, r"shape \(N,\) or \(N, channels\)"),
    ],
)
def test_bad_arguments_raise_plantwise_errors(make, error, fragment, tmp_path):
    with pytest.raises(error, match=fragment):
        make(tmp_path)


def test_parquet_non_numeric_column_is_refused(tmp_path):
    pq.write_table(pa.table({"a": ["x", "y"], "b": [1.0, 2.0]}), tmp_path / "s.parquet")
    with pytest.raises(FileFormatError, match="column 'a' has type string"):
        ParquetSource(tmp_path / "s.parquet", inputs=["a"], outputs=["b"])
    (tmp_path / "junk.parquet").write_text("not parquet")
    with pytest.raises(FileFormatError, match="not a readable Parquet file"):
        ParquetSource(tmp_path / "junk.parquet", inputs=["a"], outputs=["b"])


def test_hdf5_and_zarr_name_a_missing_array(tmp_path):
    _hdf5(tmp_path)
    with pytest.raises(FileFormatError, match="no HDF5 dataset 'exp/v'"):
        HDF5Source(tmp_path / "data.h5", u_key="exp/v", y_key="exp/y")
    _zarr(tmp_path)
    with pytest.raises(FileFormatError, match="no Zarr array 'v'"):
        ZarrSource(tmp_path / "data.zarr", u_key="v", y_key="y")


def test_missing_optional_reader_names_the_extra(tmp_path, monkeypatch):
    _hdf5(tmp_path)
    monkeypatch.setitem(__import__("sys").modules, "h5py", None)
    with pytest.raises(MissingDependencyError, match=r"plantwise\[scale\]"):
        HDF5Source(tmp_path / "data.h5", u_key="exp/u", y_key="exp/y")


def test_chunk_is_a_named_pair():
    chunk = Chunk(U, Y)
    u, y = chunk
    assert u is chunk.u and y is chunk.y


# ---------------------------------------------------------------------- fingerprints


def test_array_fingerprints_follow_the_samples_not_their_layout():
    base = ArraySource(u=U, y=Y).fingerprint()
    assert ArraySource(u=np.asfortranarray(U), y=Y).fingerprint() == base
    ints = np.arange(12).reshape(6, 2)
    assert ArraySource(y=ints).fingerprint() == ArraySource(y=ints.astype(float)).fingerprint()
    assert ArraySource(u=U, y=Y, name="other label").fingerprint() == base
    changed = Y.copy()
    changed[7, 1] += 1e-12
    assert ArraySource(u=U, y=changed).fingerprint() != base
    assert ArraySource(u=U, y=Y, output_names=["a", "b", "c"]).fingerprint() != base
    assert ArraySource(u=Y, y=U).fingerprint() != base  # roles swapped


def test_memmap_fingerprint_equals_that_of_the_same_arrays(tmp_path):
    mu, my = _memmaps(tmp_path)
    assert ArraySource(u=mu, y=my).fingerprint() == ArraySource(u=U, y=Y).fingerprint()


def _touch(path, seconds):
    """Move the modification time of a file (every file of a store) by ``seconds``."""
    files = [path] if path.is_file() else [p for p in path.rglob("*") if p.is_file()]
    for f in files:
        st = f.stat()
        os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + int(seconds * 1e9)))


@pytest.mark.parametrize("kind", ["parquet", "hdf5", "zarr"])
def test_file_fingerprints_change_when_the_file_changes(kind, tmp_path):
    make = {"parquet": _parquet, "hdf5": _hdf5, "zarr": _zarr}[kind]
    src = make(tmp_path)
    path = src._reader.path if kind == "parquet" else src._path
    first = src.fingerprint()
    assert len(first) == 64 and src.fingerprint() == first
    _touch(path, 5)  # rewritten in place: same size, later modification time
    assert src.fingerprint() != first
    longer = make(tmp_path, u=np.vstack([U, U]), y=np.vstack([Y, Y])).fingerprint()  # other size and rows
    assert longer not in (first, src.fingerprint())


def test_file_fingerprint_is_stable_while_the_file_is_untouched_and_depends_on_the_columns(tmp_path):
    src = _parquet(tmp_path)
    assert src.fingerprint() == ParquetSource(src._reader.path, inputs=["in0", "in1"],
                                              outputs=["out0", "out1", "out2"]).fingerprint()
    fewer = ParquetSource(src._reader.path, inputs=["in0"], outputs=["out0", "out1", "out2"])
    assert fewer.fingerprint() != src.fingerprint()


def test_chunk_source_fingerprint_combines_its_experiments_and_ignores_the_chunk_size(tmp_path):
    a, b = ArraySource(u=U, y=Y), ArraySource(u=U[:9], y=Y[:9])
    both = ChunkSource([a, b], chunk_size=4)
    assert both.fingerprint() == ChunkSource([a, b], chunk_size=99).fingerprint()
    assert both.fingerprint() != ChunkSource([b, a]).fingerprint()
    assert both.fingerprint() != ChunkSource([a]).fingerprint()
    assert ChunkSource([a, _stream()]).fingerprint() is None
    assert _stream().fingerprint() is None


def test_sources_take_their_columns_and_keys_by_keyword_only(tmp_path):
    path = _parquet(tmp_path)._reader.path
    with pytest.raises(TypeError):
        ParquetSource(path, ["in0"], ["out0"])
    with pytest.raises(TypeError):
        StreamSource(lambda: iter(()), ["a"], ["b"])
    with pytest.raises(TypeError):
        HDF5Source(tmp_path / "x.h5", "u", "y")
