"""Plant: global model vs co-simulation, structural changes, interconnection, loops."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from support.cosim import CoSimulation, cosimulate
from plantwise.errors import AlgebraicLoopError, ModelError, StructureError
from plantwise.models import ARX, StateSpace
from plantwise.plant import Plant
from plantwise.workflows import boiler_house, bundled_boiler_house


def _random_unit(rng, n, m, p, feedthrough, Ts=1.0):
    A = rng.standard_normal((n, n))
    if n:
        A *= 0.8 / max(np.max(np.abs(np.linalg.eigvals(A))), 1e-9)
    D = 0.5 * rng.standard_normal((p, m)) * (rng.random((p, m)) < 0.6) if feedthrough else np.zeros((p, m))
    return StateSpace(
        A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), D, Ts=Ts,
        input_names=[f"in{i}" for i in range(m)], output_names=[f"out{i}" for i in range(p)],
    )


def _random_plant(seed, n_units, n_w, feedthrough, Ts=1.0):
    rng = np.random.default_rng(seed)
    plant = Plant("random", Ts=Ts)
    plant.add_input(*[f"w{k}" for k in range(n_w)])
    for i in range(n_units):
        plant.add_submodel(f"unit{i}", _random_unit(rng, int(rng.integers(0, 4)), int(rng.integers(1, 3)),
                                                    int(rng.integers(1, 3)), feedthrough, Ts))
    sources = plant.sources()
    for unit in plant.submodels.values():
        for s in unit.inputs:
            picks = rng.choice(len(sources), size=min(len(sources), int(rng.integers(1, 4))), replace=False)
            plant.connect(f"{unit.name}.{s}", {sources[k]: float(rng.uniform(-0.4, 0.4)) for k in picks})
    plant.add_output("z0", {sources[-1]: 1.0, sources[0]: 0.5})
    plant.add_output("z1", "sum(unit*.out0)")
    return plant


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_units=st.integers(1, 6), n_w=st.integers(1, 3), feedthrough=st.booleans())
def test_global_model_equals_cosimulation_of_random_plants(seed, n_units, n_w, feedthrough):
    plant = _random_plant(seed, n_units, n_w, feedthrough)
    model = plant.global_model()
    rng = np.random.default_rng(seed + 1)
    w = rng.standard_normal((25, n_w))
    x0 = rng.standard_normal(model.n_states)
    z_ref, x_ref = cosimulate(plant, w, x0)
    z, x = model.simulate(w, x0=x0, return_states=True)
    scale = np.max(np.abs(z_ref), initial=1.0)
    np.testing.assert_allclose(z, z_ref, atol=1e-9 * scale, rtol=0)
    np.testing.assert_allclose(x, x_ref, atol=1e-9 * np.max(np.abs(x_ref), initial=1.0), rtol=0)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_units=st.integers(1, 5))
def test_continuous_global_model_has_the_cosimulated_derivative_and_outputs(seed, n_units):
    rng = np.random.default_rng(seed)
    plant = Plant("continuous", Ts=None)
    plant.add_input("w0", "w1")
    for i in range(n_units):
        unit = _random_unit(rng, int(rng.integers(1, 4)), 2, 1, True, Ts=1.0)
        plant.add_submodel(f"u{i}", StateSpace(unit.A - 1.5 * np.eye(unit.n_states), unit.B, unit.C, unit.D,
                                               Ts=None, input_names=unit.input_names, output_names=unit.output_names))
    for i in range(n_units):
        plant.connect(f"u{i}.in0", {"w0": 1.0, f"u{(i + 1) % n_units}.out0": 0.3})
        plant.connect(f"u{i}.in1", {"w1": -1.0, f"u{i}.out0": 0.2})
    plant.add_output("total", "sum(u*.out0)")
    model = plant.global_model()
    cs = CoSimulation(plant)
    sizes = [u.model.n_states for u in cs.units]
    for _ in range(3):
        x = rng.standard_normal(model.n_states)
        w = rng.standard_normal(2)
        dx, z = cs.derivative(np.split(x, np.cumsum(sizes)[:-1]), w)
        np.testing.assert_allclose(model.A @ x + model.B @ w, np.concatenate(dx), atol=1e-10)
        np.testing.assert_allclose(model.C @ x + model.D @ w, z, atol=1e-10)


def test_continuous_boiler_house_trajectory_matches_integrated_cosimulation():
    plant = boiler_house()
    model = plant.global_model()
    cs = CoSimulation(plant)
    sizes = np.cumsum([u.model.n_states for u in cs.units])[:-1]
    steps = [(1.0, 0.0), (1.0, 5.0), (0.0, 5.0), (-0.5, 0.0)]
    Ts = 2.0
    x = np.zeros(model.n_states)
    sampled = model.discretize(Ts)
    z_ref, z = [], []
    for w in steps:
        w = np.array(w)
        z_ref.append(cs.derivative(np.split(x, sizes), w)[1])
        sol = solve_ivp(lambda t, s: np.concatenate(cs.derivative(np.split(s, sizes), w)[0]), (0, Ts), x,
                        method="DOP853", rtol=1e-12, atol=1e-12)
        x = sol.y[:, -1]
    z = sampled.simulate(np.array(steps))
    np.testing.assert_allclose(z, np.array(z_ref), atol=1e-9, rtol=1e-9)


def test_boiler_house_has_the_physical_steady_state():
    gain = boiler_house(consumer_gain=100.0).global_model().dcgain()
    # Unit FF: each boiler makes Ks = 10, so SF = 30 and the consumer (k_L = 100) sets p = 0.3.
    np.testing.assert_allclose(gain, [[0.3, -0.01], [30.0, 0.0]], atol=1e-12)


def test_printed_boiler_house_integrates():
    poles = boiler_house(consumer_gain=0.0).global_model().poles()
    assert np.min(np.abs(poles)) < 1e-12


@pytest.mark.parametrize("Ts", [None, 1.0])
def test_all_seven_boiler_configurations_match_cosimulation(Ts):
    # Continuous: the bundled description file; sampled: each unit discretized in code.
    plant = bundled_boiler_house() if Ts is None else boiler_house(Ts=Ts)
    configs = list(plant.configurations(["boiler1", "boiler2", "boiler3"]))
    assert len(configs) == 7
    rng = np.random.default_rng(0)
    for on, model in configs:
        assert model.n_states == 1 + 2 * len(on)
        variant = plant.copy()
        variant.switch_off(*[b for b in ("boiler1", "boiler2", "boiler3") if b not in on])
        assert variant.n_states == variant.global_model().n_states == model.n_states
        if Ts is None:
            cs = CoSimulation(variant)
            sizes = np.cumsum([u.model.n_states for u in cs.units])[:-1]
            for _ in range(3):
                x, w = rng.standard_normal(model.n_states), rng.standard_normal(2)
                dx, z = cs.derivative(np.split(x, sizes), w)
                np.testing.assert_allclose(model.A @ x + model.B @ w, np.concatenate(dx), atol=1e-12)
                np.testing.assert_allclose(model.C @ x + model.D @ w, z, atol=1e-12)
        else:
            w = rng.standard_normal((40, 2))
            np.testing.assert_allclose(model.simulate(w), cosimulate(variant, w)[0], atol=1e-9)
        assert all(name.split(".")[0] in on + ("header",) for name in model.state_names)


def test_global_state_names_keep_the_unit_and_physical_state():
    model = boiler_house().global_model()
    assert "boiler2.drum_pressure" in model.state_names
    assert model.input_names == ("FF", "SD") and model.output_names == ("p", "SF")


def test_feedthrough_loop_needs_the_factor_g_in_d_that_the_seed_omits():
    plant = Plant("loop")
    plant.add_input("w")
    plant.add_submodel("a", StateSpace.static([[2.0, 1.0]], input_names=["ext", "fb"], output_names=["y"]))
    plant.add_submodel("b", StateSpace.static([[0.5]], input_names=["x"], output_names=["y"]))
    plant.connect("a.ext", "w")
    plant.connect("a.fb", "b.y")
    plant.connect("b.x", "a.y")
    plant.add_output("z", "a.y")
    conn = plant.interconnection()
    model = plant.global_model()
    # y_a = 2 w + 0.5 y_a  =>  z = 4 w; the seed's D = L_zw + L_zy D_M L_uw would give 2.
    assert model.D[0, 0] == pytest.approx(4.0)
    D_M = np.array([[2.0, 1.0, 0.0], [0.0, 0.0, 0.5]])
    seed_d = conn.L_zw.toarray() + conn.L_zy.toarray() @ D_M @ conn.L_uw.toarray()
    assert seed_d[0, 0] == pytest.approx(2.0)


def test_singular_feedthrough_loop_names_its_submodels():
    plant = Plant("bad loop")
    plant.add_input("w")
    plant.add_submodel("left", StateSpace.static([[1.0, 1.0]], input_names=["ext", "fb"], output_names=["y"]))
    plant.add_submodel("right", StateSpace.static([[1.0]], input_names=["x"], output_names=["y"]))
    plant.add_submodel("bystander", StateSpace([[0.5]], [[1.0]], [[1.0]], input_names=["x"], output_names=["y"]))
    plant.connect("left.ext", "w")
    plant.connect("left.fb", "right.y")
    plant.connect("right.x", "left.y")
    plant.connect("bystander.x", "left.y")
    plant.add_output("z", "bystander.y")
    with pytest.raises(AlgebraicLoopError, match=r"left -> right") as info:
        plant.global_model()
    assert "bystander" not in str(info.value)


def test_switching_a_unit_off_removes_its_states_and_its_outputs_from_sums():
    plant = boiler_house(Ts=1.0)
    plant.switch_off("boiler2")
    model = plant.global_model()
    assert model.n_states == 5 and not any(s.startswith("boiler2.") for s in model.state_names)
    assert model.dcgain()[1, 0] == pytest.approx(20.0)
    plant.switch_on("boiler2")
    assert plant.global_model().n_states == 7


@pytest.mark.parametrize("off", [("boiler2",), ("boiler1", "boiler3"), ()])
def test_a_configuration_assembled_from_the_all_on_interconnection_equals_a_fresh_assembly(off):
    plant = boiler_house(Ts=1.0)
    conn = plant.interconnection()
    if off:
        plant.switch_off(*off)
    fresh, restricted = plant.global_model(sparse=True), plant.global_model(sparse=True, interconnection=conn)
    assert restricted.state_names == fresh.state_names and restricted.input_names == fresh.input_names
    for a, b in ((fresh.A, restricted.A), (fresh.B, restricted.B), (fresh.C, restricted.C), (fresh.D, restricted.D)):
        np.testing.assert_array_equal(_dense(a), _dense(b))


def test_an_interconnection_without_the_active_units_is_refused():
    plant = boiler_house(Ts=1.0)
    plant.switch_off("boiler2")
    conn = plant.interconnection()
    plant.switch_on("boiler2")
    with pytest.raises(StructureError, match="lacks signals of active units"):
        plant.global_model(interconnection=conn)


def _dense(M):
    return M.toarray() if hasattr(M, "toarray") else np.asarray(M)


def test_replacing_a_unit_with_a_reidentified_model_changes_only_that_unit():
    plant = boiler_house(Ts=1.0)
    before = plant.global_model()
    new = plant["boiler1"].model
    fuel_gain = np.diag([1.1, 1.0])  # 10 % more steam per unit fuel
    new = StateSpace(new.A, np.asarray(new.B) @ fuel_gain, new.C, new.D, Ts=1.0, input_names=new.input_names,
                     output_names=new.output_names, state_names=new.state_names)
    plant.replace_submodel("boiler1", new)
    after = plant.global_model()
    assert after.dcgain()[1, 0] == pytest.approx(before.dcgain()[1, 0] + 1.0)


def test_polynomial_models_are_converted_to_state_space():
    plant = Plant("arx plant")
    plant.add_input("u")
    plant.add_submodel("m", ARX(a=[1, -0.5], b=[[1.0]], nk=1, input_names=["u"], output_names=["y"]))
    plant.connect("m.u", "u")
    plant.add_output("y", "m.y")
    np.testing.assert_allclose(plant.global_model().dcgain(), [[2.0]])


def test_failed_change_leaves_the_plant_as_it_was():
    plant = boiler_house(Ts=1.0)
    snapshot = plant.to_dict()
    wrong_ts = StateSpace([[0.5]], [[1.0, 0.0]], [[1.0]], Ts=2.0, input_names=["FF", "p"], output_names=["SF"])
    with pytest.raises(ModelError, match="Ts=2.0"):
        plant.replace_submodel("boiler1", wrong_ts)
    with pytest.raises(StructureError, match="inputs"):
        plant.replace_submodel("boiler1", StateSpace([[0.5]], [[1.0]], [[1.0]], input_names=["fuel"], output_names=["SF"]))
    with pytest.raises(StructureError, match="neither an external input nor a submodel output"):
        plant.connect("header.SD", "boiler9.SF")
    with pytest.raises(StructureError, match="matches no signal"):
        plant.connect("header.SD", "sum(turbine*.SF)")
    with pytest.raises(StructureError, match="exists"):
        plant.add_submodel("boiler1", plant["boiler2"].model)
    assert plant.to_dict() == snapshot


def test_removing_a_unit_removes_its_connections():
    plant = boiler_house(Ts=1.0)
    plant.remove_submodel("boiler3")
    assert not any(t.startswith("boiler3.") for t in plant.connections)
    assert plant.global_model().n_states == 5


def test_renaming_a_unit_renames_its_signals_and_connections():
    plant = boiler_house(Ts=1.0)
    before = plant.global_model()
    plant.rename_submodel("header", "main_header")
    assert "main_header.SF" in plant.connections
    after = plant.global_model()
    np.testing.assert_allclose(after.A, before.A)
    assert "main_header.pressure" in after.state_names


def test_unconnected_inputs_are_reported_or_made_external():
    plant = Plant("open")
    plant.add_input("w")
    plant.add_submodel("m", StateSpace([[0.5]], [[1.0, 2.0]], [[1.0]], input_names=["a", "b"], output_names=["y"]))
    plant.connect("m.a", "w")
    plant.add_output("y", "m.y")
    with pytest.raises(StructureError, match=r"\['m.b'\] are not connected"):
        plant.global_model()
    model = plant.global_model(unconnected="external")
    assert model.input_names == ("w", "m.b")
    np.testing.assert_allclose(model.B, [[1.0, 2.0]])


def test_unidentified_submodels_block_assembly_until_switched_off_or_filled_in():
    plant = boiler_house(Ts=1.0)
    plant.declare_submodel("boiler4", ["FF", "p"], ["SF"])
    plant.connect("boiler4.FF", "FF")
    plant.connect("boiler4.p", "header.p")
    with pytest.raises(StructureError, match=r"\['boiler4'\] have no model yet"):
        plant.global_model()
    plant.switch_off("boiler4")
    assert plant.global_model().n_states == 7
    plant.switch_on("boiler4")
    plant.replace_submodel("boiler4", plant["boiler1"].model)
    model = plant.global_model()
    assert model.n_states == 9
    assert model.dcgain()[1, 0] == pytest.approx(40.0)


def test_interconnection_matrix_is_built_from_names_and_inspectable():
    conn = boiler_house().interconnection()
    assert conn.column_names == ("FF", "SD", "boiler1.SF", "boiler2.SF", "boiler3.SF", "header.p")
    L = conn.L.toarray()
    row = conn.row_names.index("header.SD")
    np.testing.assert_array_equal(L[row], [0, 1, 0, 0, 0, 100])
    row = conn.row_names.index("SF")
    np.testing.assert_array_equal(L[row], [0, 0, 1, 1, 1, 0])


def test_sparse_and_dense_assembly_agree():
    plant = _random_plant(7, 30, 2, True)
    dense = plant.global_model(sparse=False)
    sparse = plant.global_model(sparse=True)
    assert sparse.is_sparse
    np.testing.assert_allclose(sparse.A.toarray(), dense.A, atol=1e-14)
    np.testing.assert_allclose(sparse.C.toarray(), dense.C, atol=1e-14)


def test_plant_dictionary_round_trip_rebuilds_the_same_plant():
    plant = boiler_house(Ts=1.0)
    plant.switch_off("boiler3")
    again = Plant.from_dict(plant.to_dict())
    assert again.to_dict() == plant.to_dict()
    np.testing.assert_array_equal(again.global_model().A, plant.global_model().A)


@pytest.mark.parametrize(
    ("action", "error", "fragment"),
    [
        (lambda p: p.add_submodel("bad.name", p["boiler1"].model), StructureError, "not valid"),
        (lambda p: p.add_input("FF"), StructureError, "already declared"),
        (lambda p: p.connect("header.SF", "boiler1.SF"), StructureError, "already reads"),
        (lambda p: p.connect("nowhere.x", "FF"), StructureError, "not an input of any submodel"),
        (lambda p: p.disconnect("header.SF", "FF"), StructureError, "does not read"),
        (lambda p: p.switch_off("boiler7"), StructureError, "no submodel 'boiler7'"),
        (lambda p: p.connect("header.SD", "2 SD"), StructureError, "cannot read the connection"),
        (lambda p: p.add_submodel("x", np.eye(2)), ModelError, "must be a StateSpace"),
    ],
)
def test_bad_changes_raise_clear_errors(action, error, fragment):
    plant = boiler_house(Ts=1.0)
    with pytest.raises(error, match=fragment):
        action(plant)


@pytest.mark.parametrize("name", ["Fé", "débit", "x.y", "2x"])
def test_signal_and_unit_names_outside_ascii_identifiers_are_refused_by_the_rule_they_break(name):
    from plantwise.plant.plant import _check_external_name, _check_unit_name

    with pytest.raises(StructureError, match="ASCII letters, digits and '_'"):
        _check_external_name(name, "external input")
    with pytest.raises(StructureError, match="ASCII letters, digits and '_'"):
        _check_unit_name(name)
