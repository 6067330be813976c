"""Historian records onto the sample grid: gaps split or are filled as asked, row defects are listed.

The oracle is the record before it was damaged: every segment must equal the matching slice of
it exactly, with the start time of its first sample.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from plantwise.data.historian import read_historian, segment_record
from plantwise.errors import DataError, FileFormatError, InsufficientDataError

TS = 2.0
RNG = np.random.default_rng(3)
N = 400
CLEAN = RNG.standard_normal((N, 3))
TIME = 1000.0 + TS * np.arange(N)
NAMES = ["u1", "u2", "y"]


def _segment(time, values, **options):
    return segment_record(time, values, NAMES, ["u1", "u2"], ["y"], TS, **options)


def test_a_complete_record_is_one_experiment_equal_to_it():
    seg = _segment(TIME, CLEAN)
    assert seg.data.n_experiments == 1 and seg.events == ()
    np.testing.assert_array_equal(seg.data.u, CLEAN[:, :2])
    np.testing.assert_array_equal(seg.data.y, CLEAN[:, 2:])
    assert seg.data.tstart == 1000.0


def test_missing_rows_and_nan_values_split_the_record_into_segments_that_keep_their_start_times():
    keep = np.ones(N, bool)
    keep[100:105] = False          # five missing rows
    values = CLEAN.copy()
    values[250, 1] = np.nan        # one sensor off line for one sample
    seg = _segment(TIME[keep], values[keep])
    assert [(s.tstart, s.n_samples) for s in seg.segments] == [(1000.0, 100), (1000.0 + 105 * TS, 145),
                                                               (1000.0 + 251 * TS, 149)]
    assert [(e.kind, e.time, e.samples) for e in seg.events] == [("gap", 1000.0 + 100 * TS, 5),
                                                                 ("gap", 1000.0 + 250 * TS, 1)]
    for exp, (a, b) in zip(seg.data.experiments, [(0, 100), (105, 250), (251, 400)]):
        np.testing.assert_array_equal(exp.y[:, 0], CLEAN[a:b, 2])
        assert exp.tstart == TIME[a]


def test_short_gaps_are_filled_only_when_asked_and_marked():
    keep = np.ones(N, bool)
    keep[100:103] = False
    keep[300:310] = False
    seg = _segment(TIME[keep], CLEAN[keep], fill_gaps=3)
    assert [s.n_samples for s in seg.segments] == [300, 90]
    assert seg.segments[0].filled == ((100, 103),)
    assert [e.kind for e in seg.events] == ["filled", "gap"]
    w = np.array([1, 2, 3]) / 4
    np.testing.assert_allclose(seg.data.experiments[0].y[100:103, 0], CLEAN[99, 2] + w * (CLEAN[103, 2] - CLEAN[99, 2]),
                               rtol=0, atol=1e-15)


def test_repeated_out_of_order_and_off_grid_rows_are_listed_with_their_lines(tmp_path):
    frame = pd.DataFrame(CLEAN, columns=NAMES)
    frame.insert(0, "time", TIME + RNG.uniform(-0.1, 0.1, N) * TS)   # jitter within the grid tolerance
    rows = list(range(N))
    rows[50], rows[51] = 51, 50            # swapped
    rows.insert(200, 199)                  # repeated
    frame = frame.iloc[rows].reset_index(drop=True)
    frame.loc[300, "time"] += 0.5 * TS     # off grid
    path = tmp_path / "historian.csv"
    frame.to_csv(path, index=False)
    seg = read_historian(path, ["u1", "u2"], ["y"], TS)
    found = {(e.kind, e.line) for e in seg.events if e.kind != "gap"}
    assert found == {("out_of_order", 53), ("duplicate", 202), ("off_grid", 302)}
    assert seg.count("gap") == 1 and seg.data.n_experiments == 2  # the off-grid row leaves a gap
    np.testing.assert_array_equal(seg.data.experiments[0].y[:, 0], CLEAN[:299, 2])


def test_a_parquet_export_with_date_times_is_read_as_seconds(tmp_path):
    frame = pd.DataFrame(CLEAN, columns=NAMES)
    frame.insert(0, "time", pd.Timestamp("2026-11-01", tz="UTC") + pd.to_timedelta(TS * np.arange(N), unit="s"))
    path = tmp_path / "november.parquet"
    frame.to_parquet(path)
    seg = read_historian(path, ["u1", "u2"], ["y"], TS)
    assert seg.data.tstart == pd.Timestamp("2026-11-01", tz="UTC").timestamp()
    assert seg.data.name == "november"


def test_segments_shorter_than_min_samples_are_dropped_and_listed():
    keep = np.ones(N, bool)
    keep[10:12] = False
    seg = _segment(TIME[keep], CLEAN[keep], min_samples=20)
    assert [s.n_samples for s in seg.segments] == [388]
    assert [(e.kind, e.samples) for e in seg.events] == [("short", 10), ("gap", 2)]


def test_irregular_time_stamps_are_refused_with_the_cure():
    with pytest.raises(DataError, match=r"irregular: \d+ of 400 rows .* resample"):
        _segment(np.sort(RNG.uniform(0, 800, N)), CLEAN)


@pytest.mark.parametrize("options, error, match", [
    ({"fill_gaps": -1}, DataError, "fill_gaps"),
    ({"min_samples": 1}, DataError, "min_samples"),
])
def test_bad_settings_are_refused(options, error, match):
    with pytest.raises(error, match=match):
        _segment(TIME, CLEAN, **options)


def test_a_record_of_gaps_only_is_insufficient_data():
    values = CLEAN.copy()
    values[::2, 0] = np.nan
    with pytest.raises(InsufficientDataError, match="no stretch of 2 complete samples"):
        _segment(TIME, values)


def test_a_file_without_the_time_column_is_a_file_format_error(tmp_path):
    path = tmp_path / "x.csv"
    pd.DataFrame(CLEAN, columns=NAMES).to_csv(path, index=False)
    with pytest.raises(FileFormatError, match="no time column 'time'"):
        read_historian(path, ["u1", "u2"], ["y"], TS)


def test_text_or_complex_stamps_and_values_are_data_errors():
    with pytest.raises(DataError, match="time must be real numbers"):
        _segment("t", CLEAN)
    with pytest.raises(DataError, match="values must be real numbers"):
        _segment(TIME, CLEAN + 1j)
