"""Screening finds injected defects where they were put, and nothing in clean data.

The oracle is the injection itself: a record of an ARX unit driven by a random-level input with
known frozen, saturated, outlying and quiet stretches.
"""

from __future__ import annotations

import numpy as np
import pytest

from plantwise.data import IOData
from plantwise.data.screening import DEFECT_KINDS, screen
from plantwise.errors import DataError, InsufficientDataError

N = 6000


def _record(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.uniform(-1, 1, N // 5), 5)
    y = np.zeros(N)
    for t in range(1, N):
        y[t] = 0.9 * y[t - 1] + 0.5 * u[t - 1]
    return y + 0.05 * rng.standard_normal(N), u


def test_clean_data_have_no_defects():
    y, u = _record()
    found = screen(IOData(y, u, output_names=["y"], input_names=["u"]))
    assert found.defects == ()


def test_each_injected_defect_is_found_where_it_was_put():
    y, u = _record()
    y[1000:1060] = y[1000]                     # frozen sensor
    y[2000] += 40.0                            # outlier
    y[2500] -= 25.0
    u[3000:3100] = 1.0                         # valve against its upper limit
    u[4000:5000] = u[4000] + 1e-3 * np.sin(np.arange(1000))   # nobody moves the set point
    found = screen(IOData(y, u, output_names=["y"], input_names=["u"]), limits={"u": (-1.0, 1.0)})
    got = {(d.kind, d.channel, d.start, d.stop) for d in found.defects}
    assert ("frozen", "y", 1000, 1060) in got
    assert ("outlier", "y", 2000, 2001) in got and ("outlier", "y", 2500, 2501) in got
    assert ("saturation", "u", 3000, 3100) in got
    quiet = found.of_kind("quiet")
    assert len(quiet) == 1 and quiet[0].start == 4000 and quiet[0].stop == 5000
    assert len(found.defects) == 5, found.table()


def test_exclude_cuts_the_defects_out_and_keeps_the_rest_exactly():
    y, u = _record()
    y[2000] += 40.0
    data = IOData(y, u, output_names=["y"], input_names=["u"], tstart=10.0, name="routine")
    found = screen(data)
    clean = found.exclude(data, margin=2)
    assert clean.samples_per_experiment == (1998, N - 2003)
    assert clean.experiments[1].tstart == 10.0 + 2003
    np.testing.assert_array_equal(clean.experiments[1].y[:, 0], y[2003:])
    assert clean.experiment_names == ("routine/1", "routine/2")


def test_the_table_counts_defects_per_kind():
    y, u = _record()
    y[500:540] = 0.25
    table = screen(IOData(y, u)).table()
    assert table.splitlines()[0].split() == ["defect", "count", "samples", "%", "of", "data"]
    assert [line.split()[0] for line in table.splitlines()[1:]] == list(DEFECT_KINDS)
    assert table.splitlines()[1].split()[1:3] == ["1", "40"]


@pytest.mark.parametrize("options, match", [
    ({"frozen_samples": 1}, "frozen_samples"), ({"outlier_threshold": 0}, "outlier_threshold"),
    ({"quiet_fraction": np.nan}, "quiet_fraction"), ({"limits": {"nosuch": (0, 1)}}, "nosuch"),
])
def test_bad_settings_are_refused(options, match):
    y, u = _record()
    with pytest.raises(DataError, match=match):
        screen(IOData(y, u), **options)


def test_excluding_everything_is_insufficient_data():
    y, u = _record()
    data = IOData(y[:100], u[:100])
    found = screen(data)
    with pytest.raises(InsufficientDataError):
        type(found)(found.defects, found.n_samples).exclude(data, min_samples=101)


def test_a_pair_of_arrays_is_screened_as_data_and_huge_inputs_do_not_overflow():
    y, u = _record()
    assert screen((y, u)).defects == ()
    assert screen(IOData(y, 1e300 * u)).of_kind("quiet") == []
