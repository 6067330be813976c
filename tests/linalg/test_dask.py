"""The Dask path of hankel_gram and hankel_r_factor gives the serial result, from any source."""

from __future__ import annotations

import sys
import time

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from plantwise.data import ArraySource, ExperimentSource, IOData, ParquetSource, SignalLayout, StreamSource, as_chunk_source
from plantwise.errors import DataError, InsufficientDataError, MissingDependencyError, ModelError, PlantwiseError
from plantwise.linalg import Execution, hankel_gram, hankel_r_factor

distributed = pytest.importorskip("distributed")
dask = pytest.importorskip("dask")

RTOL = 1e-12


@pytest.fixture(scope="module")
def client():
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, protocol="tcp://", host="127.0.0.1",
            dashboard_address="127.0.0.1:0",
        ) as cluster,
        distributed.Client(cluster) as c,
    ):
        yield c


def _data(n, m, l, seed=0):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, m)), rng.standard_normal((n, l))


def _rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def _sources(tmp_path):
    parts = [_data(n, 2, 2, seed=n) for n in (300, 41, 257)]
    np.save(tmp_path / "u.npy", parts[1][0])
    np.save(tmp_path / "y.npy", parts[1][1])
    memmap = ArraySource(u=np.load(tmp_path / "u.npy", mmap_mode="r"), y=np.load(tmp_path / "y.npy", mmap_mode="r"))
    u2, y2 = parts[2]
    pq.write_table(
        pa.table({"a": u2[:, 0], "b": u2[:, 1], "c": y2[:, 0], "d": y2[:, 1]}), tmp_path / "p.parquet", row_group_size=60
    )
    parquet = ParquetSource(tmp_path / "p.parquet", inputs=["a", "b"], outputs=["c", "d"])
    return parts, [IOData(parts[0][1], parts[0][0]), memmap, parquet]


def test_dask_gram_equals_serial_for_memory_memmap_and_parquet(client, tmp_path):
    _, sources = _sources(tmp_path)
    assert [s.portable for s in sources[1:]] == [True, True]  # these are read on the workers
    serial = hankel_gram(as_chunk_source(sources), 5, execution=Execution(chunk_size=37))
    dask = hankel_gram(as_chunk_source(sources), 5, execution=Execution(chunk_size=37, client=client))
    assert _rel(dask.gram, serial.gram) < RTOL
    assert (dask.n_columns, dask.n_samples, dask.experiments) == (serial.n_columns, serial.n_samples, 3)


READS: list[tuple[int, int, bool]] = []


class _Recording(ExperimentSource):
    """A portable source that notes where each of its reads ran."""

    random_access = True
    portable = True

    def __init__(self, u, y):
        self._u, self._y = u, y
        super().__init__(SignalLayout.of(u.shape[1], y.shape[1]), len(y), "recorded")

    def fingerprint(self):
        return None

    def _iter_raw(self, chunk_size):
        raise AssertionError("a portable source is read by row ranges on the cluster")

    def _read_raw(self, start, stop):
        try:
            distributed.get_worker()
            on_worker = True
        except ValueError:
            on_worker = False
        READS.append((start, stop, on_worker))
        return self._u[start:stop], self._y[start:stop]


def test_portable_sources_are_read_by_the_workers_with_the_overlap(client):
    u, y = _data(100, 1, 1)
    READS.clear()
    res = hankel_gram(as_chunk_source(_Recording(u, y)), 3, execution=Execution(chunk_size=30, client=client))
    assert _rel(res.gram, hankel_gram(as_chunk_source((y, u)), 3).gram) < RTOL
    on_workers = sorted(r[:2] for r in READS if r[2])
    assert on_workers == [(0, 30), (25, 60), (55, 90), (85, 100)]  # own rows plus 2i - 1 = 5 before
    assert sorted(r[:2] for r in READS if not r[2]) == [(0, 5), (95, 100)]  # the edges, read here


def test_dask_r_factor_equals_serial(client, tmp_path):
    _, sources = _sources(tmp_path)
    R_serial, j_serial = hankel_r_factor(as_chunk_source(sources), 3, execution=Execution(chunk_size=29))
    R_dask, j_dask = hankel_r_factor(as_chunk_source(sources), 3, execution=Execution(chunk_size=29, client=client))
    assert j_dask == j_serial
    assert _rel(R_dask, R_serial) < 1e-10
    assert _rel(R_dask.T @ R_dask, R_serial.T @ R_serial) < RTOL


def test_dask_reads_streams_here_and_ships_the_chunks(client):
    u, y = _data(90, 1, 1)
    stream = StreamSource(
        lambda: ({"u": u[s : s + 11, 0], "y": y[s : s + 11, 0]} for s in range(0, 90, 11)), inputs=["u"], outputs=["y"]
    )
    serial = hankel_gram(as_chunk_source((y, u)), 4)
    assert _rel(hankel_gram(as_chunk_source(stream), 4, execution=Execution(chunk_size=11, client=client)).gram, serial.gram) < RTOL


def test_progress_bar_on_the_cluster_and_here(client, capsys):
    u, y = _data(300, 1, 1)
    a = hankel_gram(as_chunk_source((y, u)), 2, execution=Execution(chunk_size=40, client=client, progress=True))
    b = hankel_gram(as_chunk_source((y, u)), 2, execution=Execution(chunk_size=40, progress=True))
    assert _rel(a.gram, b.gram) < RTOL
    assert capsys.readouterr().err.count("300/300") >= 2


def test_scheduler_address_connects_and_disconnects(client):
    u, y = _data(200, 2, 1)
    address = client.scheduler.address
    assert address.startswith("tcp://")
    res = hankel_gram(as_chunk_source((y, u)), 3, execution=Execution(chunk_size=50, scheduler=address))
    assert _rel(res.gram, hankel_gram(as_chunk_source((y, u)), 3).gram) < RTOL


def test_worker_errors_reach_the_caller_as_plantwise_errors(client, tmp_path):
    u, y = _data(120, 1, 1)
    y[77, 0] = np.nan
    pq.write_table(pa.table({"u": u[:, 0], "y": y[:, 0]}), tmp_path / "nan.parquet", row_group_size=20)
    source = ParquetSource(tmp_path / "nan.parquet", inputs=["u"], outputs=["y"])
    with pytest.raises(DataError, match="output 'y' is NaN or inf at sample 77 of experiment 0"):
        hankel_gram(as_chunk_source(source), 2, execution=Execution(chunk_size=25, client=client))
    with pytest.raises(DataError, match="sample 77"):
        hankel_r_factor(as_chunk_source((y, u)), 2, execution=Execution(chunk_size=25, client=client))
    with pytest.raises(InsufficientDataError, match="experiment 1"):
        hankel_gram(as_chunk_source([(y[:20], u[:20]), (y[:3], u[:3])]), 2, execution=Execution(client=client))


def test_cluster_options_are_checked(client):
    u, y = _data(30, 1, 1)
    with pytest.raises(ModelError, match="at most one of"):
        hankel_gram(as_chunk_source((y, u)), 2, execution=Execution(client=client, parallel=True))
    with pytest.raises(ModelError, match="dask.distributed.Client"):
        hankel_gram(as_chunk_source((y, u)), 2, execution=Execution(client="tcp://127.0.0.1:1"))
    with (
        dask.config.set({"distributed.comm.timeouts.connect": "1s"}),
        pytest.raises(PlantwiseError, match="cannot reach the Dask scheduler"),
    ):
        hankel_gram(as_chunk_source((y, u)), 2, execution=Execution(scheduler="tcp://127.0.0.1:9"))


def test_missing_dask_is_a_missing_dependency(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    u, y = _data(30, 1, 1)
    with pytest.raises(MissingDependencyError, match=r"plantwise\[scale\]"):
        hankel_gram(as_chunk_source((y, u)), 2, execution=Execution(parallel=True))


def test_parallel_starts_and_closes_a_local_cluster():
    u, y = _data(400, 2, 2)
    start = time.perf_counter()
    res = hankel_gram(as_chunk_source((y, u)), 4, execution=Execution(chunk_size=100, parallel=True))
    assert _rel(res.gram, hankel_gram(as_chunk_source((y, u)), 4).gram) < RTOL
    assert time.perf_counter() - start < 60
