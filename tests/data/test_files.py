"""The one Parquet reader serves IOData and ParquetSource alike; readers take their columns by keyword."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from plantwise.data import IOData, ParquetSource
from plantwise.data.files import ParquetReader
from plantwise.errors import FileFormatError

RNG = np.random.default_rng(3)
U = RNG.standard_normal((40, 2))
Y = RNG.standard_normal((40, 1))


def _file(tmp_path, row_group_size=9):
    path = tmp_path / "plant.parquet"
    table = pa.table({"t": 0.5 * np.arange(40), "FF": U[:, 0], "SD": U[:, 1], "p": Y[:, 0], "tag": ["x"] * 40})
    pq.write_table(table, path, row_group_size=row_group_size)
    return path


def test_iodata_and_the_source_read_the_same_samples(tmp_path):
    path = _file(tmp_path)
    data = IOData.from_parquet(path, outputs="p", inputs=["FF", "SD"], time_column="t")
    source = ParquetSource(path, inputs=["FF", "SD"], outputs="p")
    chunks = list(source.chunks(7))
    np.testing.assert_array_equal(np.vstack([c.u for c in chunks]), data.u)
    np.testing.assert_array_equal(np.vstack([c.y for c in chunks]), data.y)
    np.testing.assert_array_equal(source.read(8, 19).u, U[8:19])  # across row groups
    assert (data.input_names, data.output_names) == (source.input_names, source.output_names)
    assert data.Ts == 0.5


def test_the_reader_reads_row_ranges_batches_and_frames_alike(tmp_path):
    reader = ParquetReader(_file(tmp_path, row_group_size=6))
    assert reader.n_rows == 40 and reader.columns == ["t", "FF", "SD", "p", "tag"]
    whole = reader.channels(reader.rows(["FF", "p"], 0, 40), ["FF", "p"])
    np.testing.assert_array_equal(whole, np.column_stack([U[:, 0], Y[:, 0]]))
    np.testing.assert_array_equal(reader.channels(reader.rows(["FF"], 5, 13), ["FF"])[:, 0], U[5:13, 0])
    batches = [reader.channels(b, ["SD"]) for b in reader.batches(["SD"], 11)]
    assert [len(b) for b in batches] == [11, 11, 11, 7]
    np.testing.assert_array_equal(np.vstack(batches)[:, 0], U[:, 1])
    pd.testing.assert_series_equal(reader.frame(["p"])["p"], pd.Series(Y[:, 0], name="p"))


@pytest.mark.parametrize(
    ("read", "fragment"),
    [
        (lambda p: IOData.from_parquet(p, outputs="q", Ts=1.0), r"no column\(s\) \['q'\]; available columns are"),
        (lambda p: ParquetSource(p, outputs="q"), r"no column\(s\) \['q'\]; available columns are"),
        (lambda p: ParquetSource(p, outputs="tag"), "column 'tag' has type string; channels must be numeric"),
        (lambda p: IOData.from_parquet(p.with_name("none.parquet"), outputs="p", Ts=1.0), "does not exist"),
        (lambda p: ParquetSource(p.with_name("none.parquet"), outputs="p"), "does not exist"),
        (lambda p: ParquetSource(p.parent, outputs="p"), "is a directory"),
    ],
)
def test_both_paths_report_file_problems_in_the_same_words(tmp_path, read, fragment):
    path = _file(tmp_path)
    with pytest.raises(FileFormatError, match=fragment) as info:
        read(path)
    assert str(info.value).startswith(str(path.parent))


def test_not_parquet_is_reported_by_both(tmp_path):
    path = tmp_path / "junk.parquet"
    path.write_text("not parquet")
    for read in (lambda: IOData.from_parquet(path, outputs="p", Ts=1.0), lambda: ParquetSource(path, outputs="p")):
        with pytest.raises(FileFormatError, match="not a readable Parquet file"):
            read()


def test_readers_take_outputs_and_inputs_by_keyword_only(tmp_path):
    path = _file(tmp_path)
    data = IOData(Y, U, Ts=0.5)
    data.to_csv(tmp_path / "d.csv")
    with pytest.raises(TypeError):
        IOData.from_parquet(path, "p", ["FF"])
    with pytest.raises(TypeError):
        IOData.from_csv(tmp_path / "d.csv", "y0")
    with pytest.raises(TypeError):
        IOData.from_pandas(data.to_pandas(), "y0")
    back = IOData.from_csv(tmp_path / "d.csv", outputs="y0", inputs=["u0", "u1"], time_column="time")
    assert back.fingerprint() == data.fingerprint()
