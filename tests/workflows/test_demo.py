"""The demo unit (one boiler of seed Sec. 2.7) and its ARX demo job."""

from __future__ import annotations

import json

import numpy as np

from plantwise.workflows import boiler_arx, boiler_unit, run_unit_demo


def test_boiler_steady_state_follows_the_seed_model():
    # At steady state g = Ks FF and SF = g: unit FF gives Ks of steam; p has no steady effect.
    gain = boiler_unit(Ks=10.0).dcgain()
    np.testing.assert_allclose(gain, [[10.0, 0.0]], atol=1e-12)


def test_arx_form_of_the_sampled_boiler_is_exact():
    rng = np.random.default_rng(0)
    u = rng.standard_normal((300, 2))
    sampled = boiler_unit().discretize(1.0)
    np.testing.assert_allclose(boiler_arx(Ts=1.0).simulate(u), sampled.simulate(u)[:, 0], atol=1e-9)


def test_demo_recovers_the_true_parameters_within_their_uncertainty(tmp_path):
    result = run_unit_demo(tmp_path, n_samples=3000, seed=3)
    z = (result.model.parameters - result.true_model.parameters) / result.model.std
    assert np.all(np.abs(z) < 4.5)
    assert result.validation_fit_one_step > result.validation_fit_simulation > 50
    report = json.loads((tmp_path / "unit_demo.json").read_text())
    assert report["model"]["structure"] == "arx"
