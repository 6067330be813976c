"""The excitation spectrum that travels with a model: level, bands, round trip, provenance."""

from __future__ import annotations

import numpy as np
import pytest

from plantwise.data import IOData
from plantwise.data.spectrum import ExcitationSpectrum, excitation_spectrum
from plantwise.errors import DataError
from plantwise.identify import arx


def _band_input(n: int, lo: float, hi: float, Ts: float, rng: np.random.Generator) -> np.ndarray:
    t = np.arange(n) * Ts
    return sum(np.cos(w * t + rng.uniform(0, 2 * np.pi)) for w in np.linspace(lo, hi, 8))


def test_white_noise_has_a_flat_density_at_its_variance_and_one_band_to_nyquist():
    rng = np.random.default_rng(0)
    u = 2.0 * rng.standard_normal((200_000, 1))
    s = excitation_spectrum(u, Ts=0.5)
    assert s.variance()[0] == pytest.approx(np.var(u), rel=1e-10)
    # white noise of variance 4 over (0, pi/Ts): density 4 / (pi / 0.5) on average, flat across the
    # cells (about 24 averaged segments of 64 independent bins per cell: 2-3 % scatter, 5 % allowed)
    level = 4.0 / (np.pi / 0.5)
    assert np.mean(s.density[0]) == pytest.approx(np.var(u) / (np.pi / 0.5), rel=1e-10)
    assert np.std(s.density[0] / level - 1) < 0.05
    assert s.bands[0] == ((0.0, np.pi / 0.5),)


@pytest.mark.parametrize(("lo", "hi"), [(1.9, 2.1), (4.0, 6.0)])
def test_a_band_limited_input_is_found_within_the_periodogram_resolution(lo, hi):
    Ts = 0.2
    s = excitation_spectrum(_band_input(300, lo, hi, Ts, np.random.default_rng(1))[:, None], Ts)
    (band,) = s.bands[0]
    resolution = 2 * np.pi / (300 * Ts)
    assert band[0] <= lo and band[1] >= hi
    assert band[0] >= lo - 2.5 * resolution and band[1] <= hi + 2.5 * resolution
    assert np.all(s.in_band(0, s.band_frequencies(0)))


def test_powers_carry_the_samples_times_the_in_band_variance():
    Ts = 0.2
    u = _band_input(2000, 1.0, 1.5, Ts, np.random.default_rng(2))
    s = excitation_spectrum(u[:, None], Ts)
    omega = s.band_frequencies(0)
    # a cosine of squared amplitude p has mean square p / 2: the powers hold N var(u) in band
    assert s.powers(0, omega).sum() / 2 == pytest.approx(2000 * np.var(u), rel=0.02)


def test_spectrum_round_trips_through_its_json_form_and_is_in_every_estimate():
    rng = np.random.default_rng(3)
    u, y = rng.standard_normal(500), rng.standard_normal(500)
    model = arx(IOData(y, u, Ts=0.1), (1, 1, 1)).model
    recorded = ExcitationSpectrum.from_dict(model.provenance.excitation)
    direct = excitation_spectrum(u[:, None], 0.1)
    np.testing.assert_array_equal(recorded.density, direct.density)
    assert recorded.bands == direct.bands and recorded.n_samples == 500 and recorded.Ts == 0.1


def test_bad_samples_and_malformed_spectra_are_refused():
    with pytest.raises(DataError, match="finite"):
        excitation_spectrum(np.array([[1.0], [np.nan], [2.0]]))
    with pytest.raises(DataError, match="not an excitation spectrum"):
        ExcitationSpectrum.from_dict({"Ts": 1.0})


def test_the_model_store_keeps_the_recorded_spectrum(tmp_path):
    from plantwise.store import ModelStore

    rng = np.random.default_rng(4)
    model = arx(IOData(rng.standard_normal(300), rng.standard_normal(300)), (1, 1, 1)).model
    store = ModelStore(tmp_path / "models.db")
    store.put("unit", model)
    assert store.get("unit").provenance.excitation == model.provenance.excitation
