"""DaISy readers: shapes, columns, sample times and the missing-file message (shared data README)."""

from __future__ import annotations

import numpy as np
import pytest

from plantwise.data.daisy import DAISY_SETS, default_data_root, load_daisy
from plantwise.errors import DataError, FileFormatError

ROOT = default_data_root()
pytestmark = pytest.mark.skipif(not (ROOT / "daisy").is_dir(), reason=f"shared DaISy data not found at {ROOT}")

# N, inputs m, outputs l, Ts: the table of the shared data README.
README_TABLE = {
    "powerplant": (200, 5, 3, 1228.8),
    "glassfurnace": (1247, 3, 6, 1.0),
    "evaporator": (6305, 3, 3, 1.0),
    "steamgen": (9600, 4, 4, 3.0),
    "winding": (2500, 5, 2, 0.1),
    "CD_player_arm": (2048, 2, 2, 1.0),
    "flexible_structure": (8523, 2, 28, 1.0 / 1024.0),
    "destill": (90, 5, 3, 900.0),
    "dryer2": (867, 3, 3, 10.0),
    "cstr": (7500, 1, 2, 6.0),
    "pHdata": (2001, 2, 1, 10.0),
    "thermic_res_wall": (1680, 2, 1, 1.0),
    "dryer": (1000, 1, 1, 1.0),
    "ballbeam": (1000, 1, 1, 0.1),
    "robot_arm": (1024, 1, 1, 1.0),
    "flutter": (1024, 1, 1, 1.0),
    "exchanger": (4000, 1, 1, 1.0),
    "heating_system": (801, 1, 1, 2.0),
}


def test_every_set_of_the_readme_is_covered():
    assert set(DAISY_SETS) == set(README_TABLE)


@pytest.mark.parametrize("name", sorted(README_TABLE))
def test_shapes_and_sample_time_match_the_readme(name):
    n, m, l, Ts = README_TABLE[name]
    data = load_daisy(name)
    assert (data.n_samples, data.n_inputs, data.n_outputs) == (n, m, l)
    assert data.y.shape == (n, l) and data.u.shape == (n, m)
    assert data.Ts == pytest.approx(Ts)
    assert data.name == name
    assert len(set(data.input_names + data.output_names)) == m + l


@pytest.mark.parametrize("name", ["powerplant", "glassfurnace", "steamgen", "dryer2", "cstr", "pHdata", "exchanger",
                                  "heating_system"])
def test_leading_time_column_is_not_an_input(name):
    raw = np.loadtxt(ROOT / "daisy" / DAISY_SETS[name].file)
    data = load_daisy(name)
    step = np.diff(raw[:, 0])
    assert np.allclose(step, step[0]), "column 1 should be the time/sample index"
    np.testing.assert_array_equal(data.u, raw[:, 1 : 1 + data.n_inputs])
    np.testing.assert_array_equal(data.y[:, 0], raw[:, 1 + data.n_inputs])


def test_steamgen_time_column_steps_by_its_sample_time():
    raw = np.loadtxt(ROOT / "daisy" / "steamgen.dat")
    np.testing.assert_allclose(np.diff(raw[:, 0]), load_daisy("steamgen").Ts)


def test_powerplant_set_points_are_not_read_as_outputs():
    raw = np.loadtxt(ROOT / "daisy" / "powerplant.dat")
    np.testing.assert_array_equal(load_daisy("powerplant").y, raw[:, 6:9])


def test_files_without_time_column_start_with_the_first_input():
    raw = np.loadtxt(ROOT / "daisy" / "winding.dat")
    data = load_daisy("winding")
    np.testing.assert_array_equal(data.u, raw[:, :5])
    np.testing.assert_array_equal(data.y, raw[:, 5:7])


def test_root_may_be_the_daisy_folder_itself():
    assert load_daisy("CD_player_arm", root=ROOT / "daisy").n_samples == 2048


def test_environment_variable_sets_the_default_root(monkeypatch, tmp_path):
    monkeypatch.setenv("PLANTWISE_DATA", str(tmp_path))
    with pytest.raises(FileFormatError, match=str(tmp_path)):
        load_daisy("winding")


def test_missing_file_says_where_it_looked(tmp_path):
    with pytest.raises(FileFormatError) as info:
        load_daisy("steamgen", root=tmp_path)
    message = str(info.value)
    assert str(tmp_path / "daisy" / "steamgen.dat") in message and "PLANTWISE_DATA" in message


def test_unknown_name_lists_the_sets():
    with pytest.raises(DataError, match="steamgen"):
        load_daisy("steamgenerator")
