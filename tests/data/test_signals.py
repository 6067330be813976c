"""Excitation signals: levels, spectra, periodicity, reproducibility, bad arguments."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from plantwise.data import idinput
from plantwise.errors import DataError


def test_prbs_is_a_maximum_length_sequence_with_two_valued_autocorrelation():
    u = idinput(2**7 - 1, "prbs")[:, 0]
    assert set(np.unique(u)) == {-1.0, 1.0}
    period = u.size
    circular = np.array([u @ np.roll(u, k) for k in range(period)])
    assert circular[0] == period
    np.testing.assert_array_equal(circular[1:], -1.0)


def test_prbs_holds_each_bit_for_the_inverse_of_the_band_edge():
    u = idinput(400, "prbs", band=(0, 0.25))[:, 0]
    runs = np.diff(np.flatnonzero(np.diff(u) != 0))
    assert np.all(runs % 4 == 0)


def test_band_limited_gaussian_signal_puts_its_power_in_the_band():
    u = idinput(2**15, "rgs", band=(0.0, 0.2), rng=0)[:, 0]
    f, pxx = signal.welch(u, nperseg=1024)
    assert pxx[f <= 0.1].sum() / pxx.sum() > 0.95  # welch uses cycles/sample: Nyquist = 0.5


def test_random_binary_signal_concentrates_power_in_the_band():
    # Taking the sign spreads some power out of the band (as MATLAB's idinput 'rbs');
    # a white binary signal would have equal density in and out of the band.
    u = idinput(2**15, "rbs", band=(0.0, 0.2), rng=0)[:, 0]
    f, pxx = signal.welch(u, nperseg=1024)
    assert pxx[f <= 0.1].mean() > 5 * pxx[f > 0.1].mean()


def test_levels_set_binary_values_and_gaussian_mean_and_spread():
    binary = idinput(1000, "rbs", levels=(2.0, 5.0), rng=1)
    assert set(np.unique(binary)) == {2.0, 5.0}
    gauss = idinput(20000, "rgs", levels=(2.0, 5.0), rng=1)
    assert gauss.mean() == pytest.approx(3.5, abs=0.05)
    assert gauss.std() == pytest.approx(1.5, rel=0.02)


def test_channels_are_independent_and_seeded_signals_reproducible():
    u = idinput(5000, "rgs", n_channels=3, rng=2)
    corr = np.corrcoef(u, rowvar=False)
    assert np.all(np.abs(corr[np.triu_indices(3, 1)]) < 0.06)
    np.testing.assert_array_equal(u, idinput(5000, "rgs", n_channels=3, rng=np.random.default_rng(2)))


def test_multisine_is_normalized_to_the_levels():
    u = idinput(1000, "sine", band=(0.05, 0.3), rng=3)
    assert u.mean() == pytest.approx(0.0, abs=0.05)
    assert u.std() == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"band": (0.5, 0.2)}, "band must satisfy"),
        ({"levels": (1.0, -1.0)}, "levels must be"),
        ({"kind": "chirp"}, "kind must be one of"),
        ({"kind": "rbs", "rng": None}, "rng must be a numpy.random.Generator"),
    ],
)
def test_bad_arguments_are_reported(kwargs, fragment):
    kwargs = {"kind": "rbs", "rng": 0, **kwargs}
    with pytest.raises(DataError, match=fragment):
        idinput(100, **kwargs)
