"""Configuration norms and stability from the all-on plant's port responses, against the assembled models."""

from __future__ import annotations

import fnmatch
import importlib
import itertools
import pickle

import numpy as np
import pytest

from plantwise.errors import ModelError, StructureError
from plantwise.models import StateSpace
from plantwise.plant import Plant
from plantwise.reduce import PortResponses, group_model, hinf_norm, insert_group, structured_reduction

sn = importlib.import_module("plantwise.workflows.steam_network")
HOUSES = 3
GROUPS = {f"h{h}": tuple(f"h{h}_boiler{b}" for b in range(1, 4)) for h in range(1, HOUSES + 1)}


@pytest.fixture(scope="module")
def plant():
    plant = sn.steam_network(sn.network_spec(HOUSES, 0))
    for name in [o for o in plant.outputs if not any(fnmatch.fnmatch(o, p) for p in ("h*_header_p", "main_p"))]:
        plant.remove_output(name)
    return plant


@pytest.fixture(scope="module")
def ports(plant):
    return PortResponses(plant, GROUPS, n_points=96)


def _configurations(group):
    units = GROUPS[group]
    return [on for size in (3, 2, 1) for on in itertools.combinations(units, size)]


def _variant(plant, group, on):
    variant = plant.copy()
    off = [u for u in GROUPS[group] if u not in on]
    if off:
        variant.switch_off(*off)
    return variant


def test_the_port_model_closed_around_the_change_is_the_plant_with_units_off(plant):
    units = GROUPS["h2"]
    P = plant.port_model(units, sparse=False)
    n_w, n_z = len(plant.inputs), len(plant.outputs)
    delta0 = group_model(plant, units)
    off = StateSpace(np.zeros((0, 0)), np.zeros((0, delta0.n_inputs)), np.zeros((delta0.n_outputs, 0)),
                     np.zeros((delta0.n_outputs, delta0.n_inputs)), Ts=1.0)
    omega = np.array([0.0, 1e-3, 0.05, 0.7, np.pi])
    Pr = P.freqresp(omega).response
    delta = off.freqresp(omega).response - delta0.freqresp(omega).response  # every unit of the group off
    variant = plant.copy()
    variant.switch_off(*units)
    want = variant.global_model(sparse=False).freqresp(omega).response
    for k in range(omega.size):
        Pzw, Pzd = Pr[k, :n_z, :n_w], Pr[k, :n_z, n_w:]
        Pvw, Pvd = Pr[k, n_z:, :n_w], Pr[k, n_z:, n_w:]
        T = delta[k] @ np.linalg.inv(np.eye(Pvd.shape[0]) - Pvd @ delta[k])
        np.testing.assert_allclose(Pzw + Pzd @ T @ Pvw, want[k], rtol=1e-9, atol=1e-9 * np.abs(want[k]).max())


@pytest.mark.parametrize("group", ["h1", "h3"])
def test_configuration_norms_equal_the_exact_norms_of_the_assembled_models(plant, ports, group):
    for on in _configurations(group):
        variant = _variant(plant, group, on)
        result = structured_reduction(variant, list(on), min(2, 2 * len(on)))
        norms = ports.configuration(group, group_model(variant, list(on)), result.groups["group"])
        full = variant.global_model(sparse=False)
        exact_full = hinf_norm(full)
        assert norms.stable and result.model.is_stable()
        assert norms.hinf_error == pytest.approx(hinf_norm(full - result.model), rel=1e-7, abs=1e-9 * exact_full)
        # a refined sweep: a lower bound, close to the norm
        assert exact_full * (1 - 1e-5) <= norms.hinf_full <= exact_full * (1 + 1e-9)


@pytest.mark.parametrize("gain", [1.0, 40.0, -40.0, 400.0, -4000.0])
def test_unstable_poles_are_counted_as_the_assembled_model_has_them(plant, ports, gain):
    # the group replaced by a copy of itself with its pressure feedthrough scaled: a stable
    # block that, for large gains, destabilizes the loop through the header (or not)
    on = GROUPS["h2"]
    block = group_model(plant, list(on))
    D = np.array(block.D, dtype=float)
    D[:, [k for k, n in enumerate(block.input_names) if n.endswith(".p")]] *= gain
    changed = StateSpace(block.A, block.B, block.C, D, Ts=1.0, input_names=block.input_names,
                         output_names=block.output_names)
    model = insert_group(plant, on, changed)
    A = model.A.toarray() if hasattr(model.A, "toarray") else model.A
    outside = int(np.sum(np.abs(np.linalg.eigvals(A)) >= 1.0))
    assert ports.configuration("h2", block, changed).unstable_poles == outside


def test_some_changed_group_is_unstable_so_the_count_above_can_fail(plant):
    on = GROUPS["h2"]
    block = group_model(plant, list(on))
    D = np.array(block.D, dtype=float)
    D[:, [k for k, n in enumerate(block.input_names) if n.endswith(".p")]] *= -4000.0
    changed = StateSpace(block.A, block.B, block.C, D, Ts=1.0, input_names=block.input_names,
                         output_names=block.output_names)
    assert not insert_group(plant, on, changed).is_stable()


def test_workflow_reductions_through_the_ports_equal_the_assembled_ones(monkeypatch):
    steps = importlib.import_module("plantwise.workflows.steps")
    from plantwise.workflows.settings import ReductionSettings

    plant = sn.steam_network(sn.network_spec(4, 0))
    settings = ReductionSettings(groups={"h2": GROUPS["h2"]}, order=2, outputs=("h1_header_p", "main_p"))
    monkeypatch.setattr(steps, "GRAMIAN_UPDATE_STATES", 10**9)
    monkeypatch.setattr(steps, "PORT_NORM_STATES", 10**9)
    dense = steps.reduce_groups(plant, settings)
    monkeypatch.setattr(steps, "GRAMIAN_UPDATE_STATES", 0)
    monkeypatch.setattr(steps, "PORT_NORM_STATES", 0)
    ported = steps.reduce_groups(plant, settings)
    assert [r.units_on for r in dense] == [r.units_on for r in ported] and len(ported) == 7
    omega = np.array([0.0, 0.003, 0.2, np.pi])
    for a, b in zip(dense, ported):
        assert b.hinf_method == "ports" and b.full is None and b.reduced is None
        assert b.hinf_error == pytest.approx(a.hinf_error, rel=1e-6, abs=1e-9 * a.hinf_full)
        assert b.hinf_full == pytest.approx(a.hinf_full, rel=1e-5)
        assert (b.states_full, b.states_reduced, b.stable) == (a.states_full, a.states_reduced, a.stable)
        full, reduced = steps.configuration_models(plant, b, GROUPS["h2"], settings.outputs)
        for got, want in ((full, a.full), (reduced, a.reduced)):
            np.testing.assert_allclose(got.freqresp(omega).response, want.freqresp(omega).response,
                                       rtol=1e-7, atol=1e-9)


def test_bad_arguments_are_refused(plant, ports):
    with pytest.raises(StructureError, match="two groups"):
        PortResponses(plant, {"a": GROUPS["h1"], "b": GROUPS["h1"][:1]})
    with pytest.raises(ModelError, match="n_points"):
        PortResponses(plant, GROUPS, n_points=3)
    with pytest.raises(StructureError, match="not a group"):
        ports.configuration("h9", group_model(plant, ["h1_boiler1"]), group_model(plant, ["h1_boiler1"]))
    with pytest.raises(StructureError, match="not ports of this group"):
        ports.configuration("h2", group_model(plant, ["h1_boiler1"]), group_model(plant, ["h1_boiler1"]))
    continuous = Plant("continuous", Ts=None)
    continuous.add_input("w")
    continuous.add_submodel("lag", StateSpace([[-1.0]], [[1.0]], [[1.0]], Ts=None,
                                                 input_names=["a"], output_names=["b"]))
    continuous.connect("lag.a", "w")
    continuous.add_output("z", "lag.b")
    with pytest.raises(ModelError, match="discrete-time"):
        PortResponses(continuous, {"g": ("lag",)})


def test_port_responses_travel_to_workers_by_pickle_with_the_same_results(plant, ports):
    # Dask ships them to its workers; SuperLU factors do not pickle and are rebuilt there
    on = GROUPS["h2"][:2]
    variant = _variant(plant, "h2", on)
    reduced = structured_reduction(variant, list(on), 2).groups["group"]
    here = ports.configuration("h2", group_model(variant, list(on)), reduced)
    there = pickle.loads(pickle.dumps(ports)).configuration("h2", group_model(variant, list(on)), reduced)
    assert there == here
