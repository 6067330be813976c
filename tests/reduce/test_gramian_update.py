"""Gramian blocks of on/off configurations by low-rank updates, against dense Gramians of each configuration."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from plantwise.errors import ModelError, StructureError
from plantwise.linalg.lyapunov import gramians
from plantwise.linalg.norms import hinf_norm, hinf_norm_sweep
from plantwise.reduce import ConfigurationGramians, structured_reduction, structured_reduction_from_blocks

sn = importlib.import_module("plantwise.workflows.steam_network")
BOILERS = ("h2_boiler1", "h2_boiler2", "h2_boiler3")


@pytest.fixture(scope="module")
def plant():
    return sn.steam_network(sn.network_spec(4, 0))


@pytest.fixture(scope="module")
def all_on(plant):
    return ConfigurationGramians(plant)


def _variant(plant, off):
    variant = plant.copy()
    if off:
        variant.switch_off(*off)
    return variant


def _states(variant, units):
    return [f"{u}.{s}" for u in units for s in variant[u].model.state_names]


@pytest.mark.parametrize("off", [(), ("h2_boiler2",), ("h2_boiler1", "h2_boiler3")])
def test_updated_blocks_equal_the_dense_gramians_of_the_configuration(plant, all_on, off):
    variant = _variant(plant, off)
    model = variant.global_model(sparse=True)
    on = [u for u in BOILERS if u not in off]
    P, Q = all_on.blocks(model, _states(variant, on))
    P_dense, Q_dense = gramians(model.A, model.B, model.C, discrete=True)
    idx = [model.state_names.index(s) for s in _states(variant, on)]
    for got, want in ((P, P_dense), (Q, Q_dense)):
        block = want[np.ix_(idx, idx)]
        np.testing.assert_allclose(got, block, rtol=0, atol=1e-9 * np.abs(block).max())


def test_the_update_changes_the_blocks_of_a_switched_configuration(plant, all_on):
    # the oracle above could pass by returning the all-on blocks unchanged: they differ
    variant = _variant(plant, ("h2_boiler2",))
    states = _states(variant, ["h2_boiler1", "h2_boiler3"])
    P, _ = all_on.blocks(variant.global_model(sparse=True), states)
    idx = [all_on.state_names.index(s) for s in states]
    assert np.abs(P - all_on.P[np.ix_(idx, idx)]).max() > 1e-3 * np.abs(P).max()


def test_reduction_from_updated_blocks_equals_the_dense_structured_reduction(plant, all_on):
    variant = _variant(plant, ("h2_boiler3",))
    on = ["h2_boiler1", "h2_boiler2"]
    blocks = all_on.blocks(variant.global_model(sparse=True), _states(variant, on))
    mine = structured_reduction_from_blocks(variant, on, blocks, 2, name="group").model
    dense = structured_reduction(variant, on, 2).model
    w = np.linspace(0, np.pi, 40)
    np.testing.assert_allclose(mine.freqresp(w).response, dense.freqresp(w).response, rtol=1e-7, atol=1e-9)


def test_sparse_sweep_finds_the_exact_norm_of_a_group_error(plant, all_on):
    variant = _variant(plant, ())
    blocks = all_on.blocks(variant.global_model(sparse=True), _states(variant, BOILERS))
    full = variant.global_model(sparse=True)
    error = full - structured_reduction_from_blocks(variant, BOILERS, blocks, 2).model
    dense = [M.toarray() if hasattr(M, "toarray") else np.asarray(M) for M in (error.A, error.B, error.C, error.D)]
    exact, _ = hinf_norm(*dense, discrete=True)
    swept, _ = hinf_norm_sweep(error.A, error.B, error.C, error.D, discrete=True, block=8, power_steps=1)
    assert swept <= exact * (1 + 1e-9)
    assert swept == pytest.approx(exact, rel=1e-6)


def test_blocks_of_unknown_states_and_wrong_block_sizes_are_refused(plant, all_on):
    variant = _variant(plant, ())
    with pytest.raises(StructureError, match="not states of this configuration"):
        all_on.blocks(variant.global_model(sparse=True), ["h2_boiler1.nonsense"])
    with pytest.raises(ModelError, match="Gramian blocks must be"):
        structured_reduction_from_blocks(variant, BOILERS, (np.eye(2), np.eye(2)), 2)


def test_workflow_reductions_with_updated_gramians_equal_the_dense_ones(plant, monkeypatch):
    steps = importlib.import_module("plantwise.workflows.steps")
    from plantwise.workflows.settings import ReductionSettings

    settings = ReductionSettings(groups={"h2": BOILERS}, order=2)
    monkeypatch.setattr(steps, "GRAMIAN_UPDATE_STATES", 10**9)
    dense = steps.reduce_groups(plant, settings)
    monkeypatch.setattr(steps, "GRAMIAN_UPDATE_STATES", 0)
    updated = steps.reduce_groups(plant, settings)
    assert [r.units_on for r in dense] == [r.units_on for r in updated] and len(dense) == 7
    for a, b in zip(dense, updated):
        assert b.hinf_error == pytest.approx(a.hinf_error, rel=1e-6, abs=1e-9 * a.hinf_full)
        assert b.hinf_full == pytest.approx(a.hinf_full, rel=1e-12)
