"""IOData: construction checks, experiments, slicing, trends, fingerprints, pandas/CSV/Parquet."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from plantwise.data import IOData, Trend, merge_experiments
from plantwise.errors import DataError, FileFormatError, InsufficientDataError


def _random_data(n: int = 50, p: int = 2, m: int = 2, seed: int = 0, **kwargs) -> IOData:
    rng = np.random.default_rng(seed)
    return IOData(rng.standard_normal((n, p)), rng.standard_normal((n, m)), **kwargs)


def _assert_same(a: IOData, b: IOData) -> None:
    """Bit-identical samples, timing, names and experiments."""
    assert a.fingerprint() == b.fingerprint()
    assert (a.name, a.experiment_names, a.Ts) == (b.name, b.experiment_names, b.Ts)
    for ea, eb in zip(a.experiments, b.experiments, strict=True):
        np.testing.assert_array_equal(ea.y, eb.y)
        np.testing.assert_array_equal(ea.u, eb.u)
        assert ea.tstart == eb.tstart


# ---------------------------------------------------------------------- construction


def test_vectors_become_single_channels_with_default_names():
    data = IOData([1.0, 2.0, 4.0], [0.0, 1.0, 0.0], Ts=0.5, tstart=2.0)
    assert data.y.shape == (3, 1) and data.u.shape == (3, 1)
    assert data.output_names == ("y0",) and data.input_names == ("u0",)
    assert (data.n_outputs, data.n_inputs, data.n_samples, len(data)) == (1, 1, 3, 3)
    np.testing.assert_array_equal(data.time, [2.0, 2.5, 3.0])


def test_time_series_has_an_empty_input_array():
    data = IOData(np.arange(5.0))
    assert data.u.shape == (5, 0)
    assert data.n_inputs == 0 and data.input_names == ()


def test_default_names_count_channels():
    data = _random_data(p=3, m=2)
    assert data.output_names == ("y0", "y1", "y2")
    assert data.input_names == ("u0", "u1")


def test_caller_arrays_are_copied_and_stored_read_only():
    y = np.arange(10.0).reshape(5, 2)
    u = np.array([0.0, 1.0, 0.0, 2.0, 1.0])
    y_before, u_before = y.copy(), u.copy()
    data = IOData(y, u)
    data.detrend("linear")
    data.channels(outputs=["y1"])
    y[0, 0] = 99.0
    assert data.y[0, 0] == 0.0
    np.testing.assert_array_equal(u, u_before)
    assert y_before[0, 0] == 0.0 and y.flags.writeable
    assert not data.y.flags.writeable and not data.u.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        data.y[0, 0] = 1.0


def test_properties_cannot_be_reassigned():
    data = _random_data()
    with pytest.raises(AttributeError):
        data.Ts = 2.0
    with pytest.raises(AttributeError):
        data.extra = 1


def test_integer_and_fortran_ordered_input_is_stored_as_float():
    y = np.asfortranarray(np.arange(12).reshape(6, 2))
    data = IOData(y)
    assert data.y.dtype == np.float64
    np.testing.assert_array_equal(data.y, y)


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"y": np.ones((5, 1)) * np.arange(5)[:, None], "u": np.arange(4.0)}, DataError,
         "y has 5 samples but u has 4"),
        ({"y": np.arange(5.0), "u": np.ones((2, 5))}, DataError, r"pass arrays of shape \(N, channels\)"),
        ({"y": np.arange(5.0), "Ts": 0.0}, DataError, "Ts must be a positive, finite sample time"),
        ({"y": np.arange(5.0), "Ts": -0.1}, DataError, "Ts must be a positive"),
        ({"y": np.arange(5.0), "Ts": np.nan}, DataError, "Ts must be a positive, finite"),
        ({"y": np.arange(5.0), "Ts": np.inf}, DataError, "Ts must be a positive, finite"),
        ({"y": np.arange(5.0), "Ts": "fast"}, DataError, "Ts must be a positive number"),
        ({"y": np.arange(5.0), "tstart": np.nan}, DataError, "tstart must be a finite time"),
        ({"y": np.c_[np.arange(5.0), -np.arange(5.0)], "output_names": ["T", "T"]}, DataError,
         re.escape("output_names: duplicate names ['T']")),
        ({"y": np.arange(5.0), "u": np.arange(5.0) ** 2, "output_names": ["p"], "input_names": ["p"]},
         DataError, re.escape("names ['p'] are used for both an input and an output")),
        ({"y": np.arange(5.0), "output_names": ["a", "b"]}, DataError, "got 2 names for 1 channels"),
        ({"y": np.zeros((2, 2, 2))}, DataError, r"shape \(N,\) or \(N, channels\)"),
        ({"y": ["a", "b"]}, DataError, "y must be numeric"),
        ({"y": np.arange(3) * 1j}, DataError, "y must be real-valued"),
        ({"y": np.empty((0, 1))}, InsufficientDataError, "at least one sample"),
        ({"y": np.empty((5, 0))}, InsufficientDataError, "at least one output channel"),
    ],
)
def test_constructor_rejects_bad_input(kwargs, error, message):
    with pytest.raises(error, match=message):
        IOData(**kwargs)


def test_nan_is_reported_with_channel_name_and_first_sample():
    y = np.c_[np.arange(6.0), np.arange(6.0) ** 2]
    y[[3, 5], 1] = np.nan
    with pytest.raises(DataError, match=r"output 'flow' contains NaN or inf at sample 3 \(2 bad"):
        IOData(y, output_names=["level", "flow"])


def test_inf_in_an_input_is_reported_with_its_name():
    u = np.arange(6.0)
    u[4] = np.inf
    with pytest.raises(DataError, match="input 'FF' contains NaN or inf at sample 4"):
        IOData(np.arange(6.0) ** 2, u, input_names=["FF"])


def test_constant_channel_is_rejected_with_the_fix():
    u = np.c_[np.arange(6.0) % 2, np.full(6, 3.5)]
    with pytest.raises(DataError, match=r"constant channels: input 'valve' \(always 3.5\)") as info:
        IOData(np.arange(6.0) ** 2, u, input_names=["FF", "valve"])
    assert "not a detrending problem" in str(info.value)
    assert "allow_constant=True" in str(info.value)


def test_constant_channel_is_kept_when_allowed():
    data = IOData(np.full(4, 2.0), np.arange(4.0), allow_constant=True)
    np.testing.assert_array_equal(data.y.ravel(), 2.0)


def test_a_single_sample_is_valid_data():
    data = IOData([1.0], [2.0])
    assert len(data) == 1


# ---------------------------------------------------------------------- experiments


def test_merge_keeps_experiments_apart():
    a = _random_data(n=30, seed=1, Ts=0.5, name="Monday")
    b = _random_data(n=20, seed=2, Ts=0.5, tstart=100.0, name="Friday")
    both = IOData.merge(a, b, name="campaign")
    assert both.n_experiments == 2
    assert both.samples_per_experiment == (30, 20) and both.n_samples == len(both) == 50
    assert both.experiment_names == ("Monday", "Friday") and both.name == "campaign"
    _assert_same(both.experiments[0], a)
    _assert_same(both.experiments[1], b)


def test_merge_flattens_multi_experiment_data():
    parts = [_random_data(n=10, seed=s) for s in range(3)]
    nested = IOData.merge(IOData.merge(parts[0], parts[1]), parts[2])
    assert nested.samples_per_experiment == (10, 10, 10)
    assert nested.fingerprint() == IOData.merge(*parts).fingerprint()


def test_merge_experiments_function_equals_classmethod():
    a, b = _random_data(seed=1), _random_data(seed=2)
    assert merge_experiments(a, b).fingerprint() == IOData.merge(a, b).fingerprint()


def test_merge_of_one_dataset_keeps_its_name():
    a = _random_data(name="run 1")
    assert IOData.merge(a).name == "run 1"
    assert IOData.merge(a, name="renamed").experiments[0].name == "renamed"


def test_merge_rejects_different_sample_times():
    with pytest.raises(DataError, match="different sample times: dataset 0 has Ts=0.1, dataset 1 has Ts=0.2"):
        IOData.merge(_random_data(Ts=0.1), _random_data(Ts=0.2))


def test_merge_rejects_different_output_names():
    a = _random_data(output_names=["T", "p"])
    b = _random_data(output_names=["T", "level"])
    with pytest.raises(DataError, match=re.escape("different output names: dataset 0 has ('T', 'p'), "
                                                  "dataset 1 has ('T', 'level')")):
        IOData.merge(a, b)


def test_merge_suggests_reordering_when_only_the_input_order_differs():
    a = _random_data(input_names=["FF", "p"])
    b = _random_data(input_names=["p", "FF"])
    with pytest.raises(DataError, match=re.escape("reorder with .channels(inputs=['FF', 'p'])")):
        IOData.merge(a, b)


def test_merge_rejects_empty_and_foreign_arguments():
    with pytest.raises(DataError, match="at least one IOData"):
        IOData.merge()
    with pytest.raises(DataError, match="argument 1 is ndarray"):
        IOData.merge(_random_data(), np.ones((5, 2)))


@pytest.mark.parametrize(
    "access",
    [
        lambda d: d.y,
        lambda d: d.u,
        lambda d: d.time,
        lambda d: d.tstart,
        lambda d: d[0:5],
        lambda d: d.time_slice(0.0, 1.0),
        lambda d: d.split(),
        lambda d: d.to_pandas(),
    ],
)
def test_single_experiment_operations_refuse_multi_experiment_data(access):
    both = IOData.merge(_random_data(seed=1), _random_data(seed=2))
    with pytest.raises(DataError, match="holds 2 experiments: iterate over data.experiments"):
        access(both)


def test_channels_select_in_every_experiment():
    a, b = _random_data(seed=1), _random_data(seed=2, tstart=50.0)
    both = IOData.merge(a, b).channels(outputs="y1", inputs=())
    assert both.n_experiments == 2 and both.output_names == ("y1",)
    np.testing.assert_array_equal(both.experiments[1].y, b.y[:, [1]])


# ---------------------------------------------------------------------- slicing


def test_slice_shifts_tstart_and_keeps_samples():
    data = _random_data(n=20, Ts=0.25, tstart=10.0, name="run")
    part = data[4:9]
    assert part.tstart == 11.0 and part.Ts == 0.25 and part.name == "run"
    np.testing.assert_array_equal(part.y, data.y[4:9])
    np.testing.assert_array_equal(part.u, data.u[4:9])
    np.testing.assert_allclose(part.time, data.time[4:9], rtol=0, atol=1e-12)


def test_step_slice_multiplies_the_sample_time():
    data = _random_data(n=20, Ts=0.1)
    every_third = data[1::3]
    assert every_third.Ts == pytest.approx(0.3) and every_third.tstart == 0.1
    np.testing.assert_array_equal(every_third.y, data.y[1::3])


def test_samples_equals_slicing_including_negative_indices():
    data = _random_data(n=20)
    assert data.samples(3, 8).fingerprint() == data[3:8].fingerprint()
    assert data.samples(-5).fingerprint() == data[-5:].fingerprint()


@settings(max_examples=60, deadline=None)
@given(
    i=st.integers(0, 99),
    length=st.integers(1, 100),
    Ts=st.sampled_from([0.1, 0.3, 1 / 3, 2.5, 1e-3]),
    tstart=st.sampled_from([0.0, 0.7, -12.3, 1.7e9]),
)
def test_time_slice_between_sample_instants_equals_sample_slice(i, length, Ts, tstart):
    data = _random_data(n=100, Ts=Ts, tstart=tstart)
    j = min(i + length, 99)
    if j <= i:
        return
    by_time = data.time_slice(data.time[i], data.time[j])
    by_index = data.samples(i, j)
    np.testing.assert_array_equal(by_time.y, by_index.y)
    np.testing.assert_array_equal(by_time.u, by_index.u)
    assert by_time.tstart == by_index.tstart


def test_time_slice_is_half_open_and_accepts_open_ends():
    data = _random_data(n=10, Ts=0.5, tstart=1.0)
    assert data.time_slice(2.0, 3.0).time.tolist() == [2.0, 2.5]
    assert data.time_slice(2.1, 3.1).time.tolist() == [2.5, 3.0]
    assert len(data.time_slice(t1=2.0)) == 2
    assert len(data.time_slice(5.5)) == 1
    assert len(data.time_slice(-np.inf, np.inf)) == 10


@pytest.mark.parametrize(
    ("select", "message"),
    [
        (lambda d: d[20:30], re.escape("data[20:30] selects no samples of the 10 available")),
        (lambda d: d[5:5], "selects no samples"),
        (lambda d: d.samples(8, 2), "selects no samples"),
        (lambda d: d.time_slice(100.0, 200.0), re.escape("the data cover [1.0, 5.5] s")),
        (lambda d: d.time_slice(3.0, 3.0), "selects no samples"),
        (lambda d: d.channels(outputs=[]), "at least one output channel"),
    ],
)
def test_empty_selections_raise_insufficient_data(select, message):
    data = _random_data(n=10, Ts=0.5, tstart=1.0)
    with pytest.raises(InsufficientDataError, match=message):
        select(data)


def test_indexing_needs_a_slice_with_positive_step():
    data = _random_data()
    with pytest.raises(DataError, match="slice bounds must be integers"):
        data[0.5:3]
    with pytest.raises(DataError, match="indexed by a slice of samples"):
        data[3]
    with pytest.raises(DataError, match="indexed by a slice"):
        data["y0"]
    with pytest.raises(DataError, match="positive step"):
        data[::-1]
    with pytest.raises(TypeError, match="not iterable"):
        iter(data)


def test_time_slice_rejects_nan_bounds():
    with pytest.raises(DataError, match="t0 must be a finite time"):
        _random_data().time_slice(np.nan, 1.0)


def test_channels_selects_and_reorders_by_name():
    data = _random_data(p=3, m=2, output_names=["a", "b", "c"], input_names=["u", "v"])
    picked = data.channels(outputs=["c", "a"], inputs="v")
    assert picked.output_names == ("c", "a") and picked.input_names == ("v",)
    np.testing.assert_array_equal(picked.y, data.y[:, [2, 0]])
    np.testing.assert_array_equal(picked.u, data.u[:, [1]])
    assert data.channels(inputs=()).n_inputs == 0


def test_channels_lists_valid_names_for_an_unknown_one():
    data = _random_data(output_names=["T", "p"])
    message = re.escape("unknown output names ['q']; valid output names are ['T', 'p']")
    with pytest.raises(DataError, match=message):
        data.channels(outputs=["T", "q"])
    with pytest.raises(DataError, match="selected more than once"):
        data.channels(outputs=["T", "T"])


# ---------------------------------------------------------------------- split


def test_split_partitions_the_samples():
    data = _random_data(n=10, Ts=0.5, tstart=3.0)
    est, val = data.split(0.7)
    assert (len(est), len(val)) == (7, 3)
    assert est.tstart == 3.0 and val.tstart == 6.5
    np.testing.assert_array_equal(np.vstack([est.y, val.y]), data.y)


@pytest.mark.parametrize(("n", "fraction"), [(10, 0.9), (10, 0.1), (3, 0.5)])
def test_split_rejects_parts_shorter_than_two_samples(n, fraction):
    with pytest.raises(InsufficientDataError, match="each part needs at least 2"):
        _random_data(n=n).split(fraction)


@pytest.mark.parametrize("fraction", [0.0, 1.0, -0.5, 1.5, np.nan, "half"])
def test_split_rejects_a_fraction_outside_the_unit_interval(fraction):
    with pytest.raises(DataError, match="fraction must be"):
        _random_data().split(fraction)


# ---------------------------------------------------------------------- trends


@pytest.mark.parametrize("kind", ["constant", "linear"])
def test_detrend_matches_scipy_per_experiment(kind):
    rng = np.random.default_rng(3)
    parts = []
    for n, t0 in ((40, 0.0), (25, 1e4)):
        k = np.arange(n)[:, None]
        parts.append(IOData(3.0 + 0.2 * k + rng.standard_normal((n, 2)),
                            -1.0 + 0.05 * k + rng.standard_normal((n, 1)), Ts=0.2, tstart=t0))
    detrended = IOData.merge(*parts).detrend(kind)
    for part, exp in zip(parts, detrended.experiments, strict=True):
        np.testing.assert_allclose(exp.y, signal.detrend(part.y, axis=0, type=kind), atol=1e-12)
        np.testing.assert_allclose(exp.u, signal.detrend(part.u, axis=0, type=kind), atol=1e-12)


def test_trend_reports_offsets_and_slopes_per_second():
    t = 0.5 * np.arange(20)
    data = IOData(np.c_[2.0 + 3.0 * t, 1.0 - t], 5.0 - 0.25 * t, Ts=0.5, tstart=0.0)
    detrended, trend = data.detrend("linear", return_trend=True)
    assert isinstance(trend, Trend) and trend.kind == "linear"
    np.testing.assert_allclose(trend.output_offset, [[2.0, 1.0]])
    np.testing.assert_allclose(trend.output_slope, [[3.0, -1.0]])
    np.testing.assert_allclose(trend.input_slope, [[-0.25]])
    np.testing.assert_allclose(detrended.y, 0.0, atol=1e-12)
    constant = data.trend("constant")
    np.testing.assert_allclose(constant.output_offset, [data.y.mean(axis=0)])
    np.testing.assert_array_equal(constant.output_slope, 0.0)


@pytest.mark.parametrize("kind", ["constant", "linear"])
def test_trend_restore_inverts_detrend(kind):
    data = IOData.merge(_random_data(seed=1, Ts=0.1, tstart=5.0), _random_data(seed=2, Ts=0.1))
    detrended, trend = data.detrend(kind, return_trend=True)
    restored = trend.restore(detrended)
    for a, b in zip(restored.experiments, data.experiments, strict=True):
        np.testing.assert_allclose(a.y, b.y, atol=1e-12)
        np.testing.assert_allclose(a.u, b.u, atol=1e-12)


def test_estimation_trend_removes_the_same_line_from_validation_data():
    t = 0.1 * np.arange(100)
    data = IOData(4.0 + 0.3 * t, np.sin(t) + 2.0 + 0.1 * t, Ts=0.1)
    est, val = data.split(0.6)
    trend = est.channels(inputs=()).trend("linear")
    np.testing.assert_allclose(trend.remove(val.channels(inputs=())).y, 0.0, atol=1e-10)


def test_trend_restores_a_subset_of_channels_such_as_a_model_output():
    data = _random_data(seed=4, output_names=["T", "p"], input_names=["FF", "SD"], Ts=0.5)
    detrended, trend = data.detrend("linear", return_trend=True)
    simulated = detrended.channels(outputs=["p"], inputs=())
    np.testing.assert_allclose(trend.restore(simulated).y, data.y[:, [1]], atol=1e-12)


def test_trend_rejects_data_it_does_not_describe():
    trend = _random_data(output_names=["T", "p"]).trend()
    with pytest.raises(DataError, match=re.escape("unknown trend output names ['level']")):
        trend.remove(_random_data(output_names=["T", "level"]))
    two = IOData.merge(_random_data(output_names=["T", "p"]), _random_data(output_names=["T", "p"]))
    with pytest.raises(DataError, match=r"the trend has 1 experiment\(s\) but the data have 2"):
        trend.restore(two)


def test_a_known_operating_point_can_be_removed_with_a_hand_made_trend():
    k = np.arange(8.0)
    data = IOData(5.0 + np.sin(k), k % 2, output_names=["T"], input_names=["FF"])
    point = Trend("constant", ["T"], ["FF"], [0.0], [[5.0]], [[0.0]], [[0.5]], [[0.0]])
    deviations = point.remove(data)
    np.testing.assert_allclose(deviations.y.ravel(), np.sin(k), atol=1e-12)
    np.testing.assert_allclose(deviations.u.ravel(), k % 2 - 0.5)


def test_trend_validates_its_arrays():
    with pytest.raises(DataError, match="output_offset has shape"):
        Trend("constant", ("y0",), (), (0.0,), np.zeros((1, 2)), np.zeros((1, 1)), np.zeros((1, 0)),
              np.zeros((1, 0)))


def test_detrend_rejects_an_unknown_kind():
    with pytest.raises(DataError, match="kind must be 'constant' or 'linear'; got 'quadratic'"):
        _random_data().detrend("quadratic")


def test_detrended_data_may_hold_constant_channels():
    data = IOData(2.0 + 0.5 * np.arange(6.0), np.arange(6.0) % 2)
    np.testing.assert_allclose(data.detrend("linear").y, 0.0, atol=1e-12)


# ---------------------------------------------------------------------- fingerprint


# Builds `data` both in this process and in a fresh interpreter.
_GOLDEN_DATA = """
import numpy as np
from plantwise.data import IOData
k = np.arange(40.0)
a = IOData(np.c_[np.sin(k), np.cos(k)], k % 3, Ts=0.1, tstart=2.0, output_names=["T", "p"], input_names=["FF"])
data = IOData.merge(a, a[5:12])
"""


def _golden_fingerprint() -> str:
    namespace: dict = {}
    exec(_GOLDEN_DATA, namespace)
    return namespace["data"].fingerprint()


def test_fingerprint_ignores_dtype_layout_copies_and_labels():
    y = np.arange(12).reshape(6, 2)
    reference = IOData(y, np.arange(6) % 2, Ts=0.1).fingerprint()
    assert IOData(y.astype(np.float32), np.arange(6.0) % 2, Ts=0.1, name="x").fingerprint() == reference
    assert IOData(np.asfortranarray(y), (np.arange(6) % 2).tolist(), Ts=0.1).fingerprint() == reference
    assert IOData(y[::-1][::-1], np.arange(6) % 2, Ts=0.1).fingerprint() == reference


def test_fingerprint_treats_negative_zero_as_zero():
    y = np.array([0.0, 1.0, 2.0])
    assert IOData(y).fingerprint() == IOData(np.array([-0.0, 1.0, 2.0])).fingerprint()
    assert IOData(y, tstart=-0.0).fingerprint() == IOData(y).fingerprint()


@pytest.mark.parametrize(
    "change",
    [
        lambda y, u: IOData(y + np.eye(len(y), y.shape[1], -3) * 1e-12, u, Ts=0.1),
        lambda y, u: IOData(y, u, Ts=0.1, output_names=["y0", "level"]),
        lambda y, u: IOData(y, u, Ts=0.1, input_names=["FF"]),
        lambda y, u: IOData(y, u, Ts=0.1 + 1e-15),
        lambda y, u: IOData(y, u, Ts=0.1, tstart=1e-9),
        lambda y, u: IOData(y[:, ::-1], u, Ts=0.1, output_names=["y1", "y0"]),
        lambda y, u: IOData(y, None, Ts=0.1),
        lambda y, u: IOData.merge(IOData(y, u, Ts=0.1)[:5], IOData(y, u, Ts=0.1)[5:]),
    ],
)
def test_fingerprint_changes_with_any_sample_name_or_timing(change):
    rng = np.random.default_rng(5)
    y, u = rng.standard_normal((10, 2)), rng.standard_normal(10)
    assert change(y, u).fingerprint() != IOData(y, u, Ts=0.1).fingerprint()


def test_fingerprint_is_identical_in_another_process():
    # The child imports plantwise from where this process did, with other hash seeds.
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p), "PYTHONHASHSEED": "12345"}
    code = _GOLDEN_DATA + "print(data.fingerprint())"
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                            text=True, check=True, timeout=60)
    assert result.stdout.strip() == _golden_fingerprint()


def test_fingerprint_format_is_stable():
    # Models store this digest as provenance; changing the encoding orphans them.
    assert _golden_fingerprint() == "689c37d9ae31d46a70d0b2e4218c6c4288ff02a4d17f76f97f1fbce088b73164"


# ---------------------------------------------------------------------- repr


def test_repr_summarises_size_channels_sample_time_and_experiments():
    data = IOData(np.arange(5.0), np.arange(5.0) % 2, Ts=0.5, output_names=["T"], input_names=["FF"],
                  name="s")
    assert repr(data) == "IOData(N=5, outputs=('T',), inputs=('FF',), Ts=0.5, tstart=0.0, name='s')"
    both = IOData.merge(data, data[1:])
    assert repr(both) == "IOData(N=9 in 2 experiments (5, 4), outputs=('T',), inputs=('FF',), Ts=0.5)"
    wide = _random_data(p=12, m=0)
    assert "outputs=(12 channels: 'y0', 'y1', 'y2', 'y3', ..., 'y11')" in repr(wide)


# ---------------------------------------------------------------------- pandas


def test_numpy_round_trip_is_exact():
    data = _random_data(n=30, seed=10, Ts=0.25, tstart=7.0, output_names=["T", "p"], input_names=["FF", "SD"])
    again = IOData(data.y, data.u, data.Ts, data.output_names, data.input_names, data.tstart)
    _assert_same(again, data)


def test_pandas_round_trip_is_exact():
    data = _random_data(n=200, seed=6, Ts=0.1, tstart=12.3, output_names=["T", "p"], input_names=["FF", "SD"])
    df = data.to_pandas()
    assert list(df.columns) == ["FF", "SD", "T", "p"] and df.index.name == "time"
    untouched = df.copy()
    back = IOData.from_pandas(df, outputs=["T", "p"], inputs=["FF", "SD"])
    pd.testing.assert_frame_equal(df, untouched)
    assert back.Ts == 0.1 and back.tstart == 12.3
    _assert_same(back.channels(), data)


@pytest.mark.parametrize(
    ("Ts", "tstart"),
    [(0.1, 3.0), (1 / 3, 3.0), (0.007, -0.3), (60.0, 0.0), (0.1, 1.7e9), (0.007, 1.7e9)],
)
def test_pandas_round_trip_recovers_the_exact_sample_time(Ts, tstart):
    data = _random_data(n=1000, Ts=Ts, tstart=tstart)
    back = IOData.from_pandas(data.to_pandas(), outputs=["y0", "y1"], inputs=["u0", "u1"])
    assert (back.Ts, back.tstart) == (Ts, tstart)


def test_sample_time_is_the_simplest_value_consistent_with_the_time_stamps():
    # k / 10 and 0.1 * k differ in the last bit for some k; both mean Ts = 0.1.
    df = pd.DataFrame({"p": np.sin(np.arange(1000.0))}, index=np.arange(1000) / 10 + 1.7e9)
    assert IOData.from_pandas(df, outputs="p").Ts == 0.1


def test_to_pandas_returns_an_independent_frame():
    data = _random_data()
    df = data.to_pandas()
    df.iloc[0, 0] = 123.0
    assert data.u[0, 0] != 123.0


def test_from_pandas_infers_timing_from_a_datetime_index():
    index = pd.date_range("2024-05-01 12:00", periods=30, freq="100ms", tz="Europe/Berlin")
    df = pd.DataFrame({"p": np.sin(np.arange(30.0)), "FF": np.arange(30.0) % 4}, index=index)
    data = IOData.from_pandas(df, outputs="p", inputs="FF")
    assert data.Ts == 0.1
    assert data.tstart == pd.Timestamp("2024-05-01 10:00", tz="UTC").timestamp()


def test_from_pandas_infers_timing_from_a_timedelta_index():
    df = pd.DataFrame({"p": np.sin(np.arange(10.0))}, index=pd.timedelta_range("5s", periods=10, freq="2s"))
    data = IOData.from_pandas(df, outputs="p")
    assert (data.Ts, data.tstart) == (2.0, 5.0)


def test_from_pandas_with_ts_ignores_the_index():
    df = pd.DataFrame({"p": np.sin(np.arange(10.0))}, index=np.arange(10.0) ** 2)
    data = IOData.from_pandas(df, outputs="p", Ts=0.5)
    assert (data.Ts, data.tstart) == (0.5, 0.0)


@pytest.mark.parametrize(
    ("index", "error", "message"),
    [
        (pd.Index([0.0, 1.0, 2.0, 4.0, 5.0]), DataError,
         "not uniformly sampled: from row 2 to 3 the step is 2.0 s"),
        (pd.Index([0.0, 1.0, 1.0, 2.0, 3.0]), DataError, "not uniformly sampled"),
        (pd.Index([4.0, 3.0, 2.0, 1.0, 0.0]), DataError, "not uniformly sampled"),
        (pd.to_datetime(["2024-01-01 00:00:00", "2024-01-01 00:00:01", "2024-01-01 00:00:03",
                         "2024-01-01 00:00:04", "2024-01-01 00:00:05"]), DataError,
         "from row 1 to 2 the step is 2.0 s"),
        (pd.RangeIndex(5), DataError, "cannot infer Ts from the default row numbers of the DataFrame; pass Ts="),
        (pd.Index(list("abcde")), DataError, "cannot infer Ts from an index of dtype str"),
    ],
)
def test_from_pandas_rejects_an_index_without_uniform_times(index, error, message):
    df = pd.DataFrame({"p": np.sin(np.arange(5.0))}, index=index)
    with pytest.raises(error, match=message):
        IOData.from_pandas(df, outputs="p")


def test_from_pandas_needs_two_rows_to_infer_the_sample_time():
    with pytest.raises(InsufficientDataError, match="cannot infer Ts from 1 sample"):
        IOData.from_pandas(pd.DataFrame({"p": [1.0]}, index=[0.0]), outputs="p")


def test_from_pandas_lists_the_available_columns():
    df = pd.DataFrame({"T": np.arange(3.0), "p": np.arange(3.0) ** 2})
    with pytest.raises(DataError, match=re.escape("no column(s) ['q']; available columns are ['T', 'p']")):
        IOData.from_pandas(df, outputs=["T"], inputs=["q"], Ts=1.0)


def test_from_pandas_rejects_a_non_numeric_column_with_its_first_bad_row():
    df = pd.DataFrame({"T": ["1.0", "2.5", "high", "3"], "p": np.arange(4.0) ** 2})
    with pytest.raises(DataError, match="column 'T' is not numeric: row 2 .* holds 'high'"):
        IOData.from_pandas(df, outputs="T", inputs="p", Ts=1.0)


def test_from_pandas_accepts_numeric_strings_and_reports_nan_by_channel():
    df = pd.DataFrame({"T": ["1.0", "2.5", "3"], "p": [0.0, np.nan, 1.0]})
    np.testing.assert_array_equal(IOData.from_pandas(df, outputs="T", Ts=1.0).y.ravel(), [1.0, 2.5, 3.0])
    with pytest.raises(DataError, match="output 'p' contains NaN or inf at sample 1"):
        IOData.from_pandas(df, outputs="p", Ts=1.0)


def test_from_pandas_reads_nullable_dtypes_and_reports_their_missing_values():
    df = pd.DataFrame({"n": pd.array([1, 2, 4], dtype="Int64"), "on": pd.array([True, False, True], dtype="boolean")})
    data = IOData.from_pandas(df, outputs="n", inputs="on", Ts=1.0)
    np.testing.assert_array_equal(data.u.ravel(), [1.0, 0.0, 1.0])
    df.loc[1, "n"] = pd.NA
    with pytest.raises(DataError, match="output 'n' contains NaN or inf at sample 1"):
        IOData.from_pandas(df, outputs="n", Ts=1.0)


def test_from_pandas_rejects_ambiguous_and_non_numeric_dtypes():
    twice = pd.DataFrame(np.ones((3, 2)), columns=["T", "T"])
    with pytest.raises(DataError, match="several columns named 'T'"):
        IOData.from_pandas(twice, outputs="T", Ts=1.0)
    stamps = pd.DataFrame({"when": pd.date_range("2024-01-01", periods=3)})
    with pytest.raises(DataError, match="column 'when' has dtype datetime64"):
        IOData.from_pandas(stamps, outputs="when", Ts=1.0)


def test_from_pandas_rejects_non_frames():
    with pytest.raises(DataError, match="needs a pandas.DataFrame; got Series"):
        IOData.from_pandas(pd.Series([1.0, 2.0]), outputs="p")


# ---------------------------------------------------------------------- CSV


def test_csv_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(7)
    y = rng.standard_normal((300, 2)) * 10.0 ** rng.integers(-200, 200, (300, 2))
    data = IOData(y, rng.standard_normal(300), Ts=0.02, tstart=-4.0, output_names=["T", "p"],
                  input_names=["FF"])
    path = tmp_path / "step.csv"
    data.to_csv(path)
    assert path.read_text().splitlines()[0] == "time,FF,T,p"
    back = IOData.from_csv(path, outputs=["T", "p"], inputs="FF", time_column="time")
    _assert_same(back, data)


def test_csv_with_a_given_sample_time_needs_no_time_column(tmp_path):
    path = tmp_path / "plain.csv"
    path.write_text("a,b\n1,4\n2,5\n3,7\n")
    data = IOData.from_csv(path, outputs="b", inputs="a", Ts=0.5)
    np.testing.assert_array_equal(data.y.ravel(), [4.0, 5.0, 7.0])
    assert data.Ts == 0.5


def test_csv_time_column_may_hold_iso_timestamps(tmp_path):
    path = tmp_path / "logger.csv"
    path.write_text("stamp,T\n2024-05-01 12:00:00,1\n2024-05-01 12:00:05,2\n2024-05-01 12:00:10,4\n")
    data = IOData.from_csv(path, outputs="T", time_column="stamp")
    assert data.Ts == 5.0 and data.tstart == pd.Timestamp("2024-05-01 12:00:00").timestamp()


@pytest.mark.parametrize(
    ("content", "kwargs", "message"),
    [
        (None, {"outputs": "T", "Ts": 1.0}, "the file does not exist"),
        ("", {"outputs": "T", "Ts": 1.0}, "the file is empty"),
        ("time,T\n", {"outputs": "T", "time_column": "time"}, "columns but no data rows"),
        ("time,T\n0,1\n1,2,3,4\n", {"outputs": "T", "time_column": "time"}, "could not parse the CSV data"),
        ("time,T\n0,1\n1,warm\n2,3\n", {"outputs": "T", "time_column": "time"},
         "column 'T' is not numeric: row 1 .* holds 'warm'"),
        ("time,T\n0,1\n1,\n2,3\n", {"outputs": "T", "time_column": "time"},
         "output 'T' contains NaN or inf at sample 1"),
        ("time,T\n0,1\n1,2\n", {"outputs": ["T", "p"], "time_column": "time"},
         re.escape("no column(s) ['p']; available columns are ['time', 'T']")),
        ("time,T\n0,1\n1,2\n", {"outputs": "T", "time_column": "t"}, re.escape("no column(s) ['t']")),
        ("time,T\nnoon,1\nlater,2\n", {"outputs": "T", "time_column": "time"},
         "time column 'time' holds neither numbers .* nor ISO 8601"),
        ("time,T\n0,1\n1,2\n3,3\n", {"outputs": "T", "time_column": "time"}, "not uniformly sampled"),
    ],
)
def test_malformed_csv_raises_file_format_error_naming_the_path(tmp_path, content, kwargs, message):
    path = tmp_path / "bad.csv"
    if content is not None:
        path.write_text(content)
    with pytest.raises(FileFormatError, match=message) as info:
        IOData.from_csv(path, **kwargs)
    assert str(info.value).startswith(str(path))


def test_csv_of_binary_garbage_raises_file_format_error(tmp_path):
    path = tmp_path / "garbage.csv"
    path.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(FileFormatError, match=re.escape(str(path))):
        IOData.from_csv(path, outputs="T", Ts=1.0)


def test_from_csv_needs_a_sample_time_or_a_time_column(tmp_path):
    path = tmp_path / "plain.csv"
    path.write_text("a,b\n1,4\n2,5\n")
    with pytest.raises(DataError, match=r"pass Ts=\.\.\. .* or time_column=\.\.\."):
        IOData.from_csv(path, outputs="b")


def test_to_csv_refuses_multi_experiment_data_and_clashing_names(tmp_path):
    with pytest.raises(DataError, match="to_csv is defined for single-experiment data only"):
        IOData.merge(_random_data(), _random_data()).to_csv(tmp_path / "x.csv")
    with pytest.raises(DataError, match=re.escape("channel names ['time'] clash")):
        _random_data(output_names=["time", "p"]).to_csv(tmp_path / "x.csv")


# ---------------------------------------------------------------------- Parquet


def _campaign() -> IOData:
    a = _random_data(n=40, seed=8, Ts=0.1, tstart=1.7e9, output_names=["T", "p"], input_names=["FF", "SD"],
                     name="Monday")
    b = _random_data(n=25, seed=9, Ts=0.1, tstart=1.7e9 + 86400, output_names=["T", "p"],
                     input_names=["FF", "SD"], name="Tuesday")
    return IOData.merge(a, b, name="campaign")


def test_parquet_round_trip_restores_everything_without_column_arguments(tmp_path):
    data = _campaign()
    path = tmp_path / "campaign.parquet"
    data.to_parquet(path)
    back = IOData.from_parquet(path)
    assert (back.output_names, back.input_names) == (data.output_names, data.input_names)
    _assert_same(back, data)


def test_parquet_round_trip_of_a_time_series(tmp_path):
    data = IOData(np.sin(np.arange(20.0)), Ts=1 / 3, name="noise")
    data.to_parquet(tmp_path / "ts.parquet")
    _assert_same(IOData.from_parquet(tmp_path / "ts.parquet"), data)


def test_parquet_file_is_plain_columns_with_json_metadata(tmp_path):
    data = _campaign()
    path = tmp_path / "campaign.parquet"
    data.to_parquet(path, time_column="t")
    table = pq.read_table(path)
    assert table.column_names == ["experiment", "t", "FF", "SD", "T", "p"]
    frame = table.to_pandas()
    np.testing.assert_array_equal(frame["experiment"], [0] * 40 + [1] * 25)
    np.testing.assert_array_equal(frame["t"][:40], data.experiments[0].time)
    meta = json.loads(table.schema.metadata[b"plantwise"])
    assert meta["Ts"] == 0.1 and meta["samples_per_experiment"] == [40, 25]
    assert b"pandas" not in table.schema.metadata


def test_parquet_roles_can_be_reassigned_when_reading(tmp_path):
    data = _campaign()
    path = tmp_path / "campaign.parquet"
    data.to_parquet(path)
    inverse = IOData.from_parquet(path, outputs=["FF"], inputs=["T"])
    assert inverse.samples_per_experiment == (40, 25)
    np.testing.assert_array_equal(inverse.experiments[1].u, data.experiments[1].y[:, [0]])


def test_parquet_inputs_alone_do_not_replace_the_stored_roles(tmp_path):
    _campaign().to_parquet(tmp_path / "campaign.parquet")
    with pytest.raises(DataError, match="give outputs=... together with inputs="):
        IOData.from_parquet(tmp_path / "campaign.parquet", inputs=["FF"])


def test_foreign_parquet_is_read_with_a_time_column(tmp_path):
    path = tmp_path / "foreign.parquet"
    stamps = pd.date_range("2024-01-01", periods=6, freq="1s")
    pq.write_table(pa.table({"ts": stamps, "level": np.arange(6.0) ** 2, "pump": np.arange(6.0) % 2}), path)
    data = IOData.from_parquet(path, outputs="level", inputs="pump", time_column="ts")
    assert data.Ts == 1.0 and data.tstart == stamps[0].timestamp()


def test_foreign_parquet_needs_outputs(tmp_path):
    path = tmp_path / "foreign.parquet"
    pq.write_table(pa.table({"level": np.arange(6.0)}), path)
    with pytest.raises(FileFormatError, match=re.escape("pass outputs=... (and inputs=...)")):
        IOData.from_parquet(path)


def _altered_metadata(path: Path, edit) -> None:
    table = pq.read_table(path)
    meta = json.loads(table.schema.metadata[b"plantwise"])
    edit(meta)
    pq.write_table(table.replace_schema_metadata({b"plantwise": json.dumps(meta).encode()}), path)


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda p: p.write_text("not parquet at all"), "not a readable Parquet file"),
        (lambda p: p.unlink(), "the file does not exist"),
        (lambda p: _altered_metadata(p, lambda m: m.pop("Ts")), "the plantwise metadata are corrupt"),
        (lambda p: _altered_metadata(p, lambda m: m.update(samples_per_experiment=[40, 30])),
         "record 70 samples but the file has 65 rows"),
        (lambda p: _altered_metadata(p, lambda m: m.update(Ts=-1.0)), "Ts must be a positive"),
        (lambda p: _altered_metadata(p, lambda m: m.update(output_names=["T", "q"])),
         re.escape("no column(s) ['q']")),
        (lambda p: pq.write_table(pq.read_table(p).set_column(4, "T", pa.array(["x"] * 65)), p),
         "column 'T' is not numeric"),
    ],
)
def test_malformed_parquet_raises_file_format_error_naming_the_path(tmp_path, damage, message):
    path = tmp_path / "campaign.parquet"
    _campaign().to_parquet(path)
    damage(path)
    with pytest.raises(FileFormatError, match=message) as info:
        IOData.from_parquet(path)
    assert str(info.value).startswith(str(path))


def test_a_directory_is_not_a_parquet_file(tmp_path):
    with pytest.raises(FileFormatError, match="is a directory, not a file"):
        IOData.from_parquet(tmp_path)


def test_to_parquet_refuses_channels_named_like_its_own_columns(tmp_path):
    with pytest.raises(DataError, match=re.escape("channel names ['experiment'] clash")):
        _random_data(input_names=["experiment", "FF"]).to_parquet(tmp_path / "x.parquet")


def test_constant_channel_in_a_file_needs_allow_constant(tmp_path):
    data = IOData(np.arange(5.0), np.zeros(5), allow_constant=True)
    data.to_parquet(tmp_path / "c.parquet")
    with pytest.raises(FileFormatError, match="allow_constant=True"):
        IOData.from_parquet(tmp_path / "c.parquet")
    _assert_same(IOData.from_parquet(tmp_path / "c.parquet", allow_constant=True), data)
