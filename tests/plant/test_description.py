"""Plant description files: exact round trips, hand-written topologies, bad files, the bundled plant."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from plantwise.errors import FileFormatError, StructureError
from plantwise.models import StateSpace
from plantwise.plant import Plant, matrices_path, read_plant, write_plant
from plantwise.workflows import BOILER_HOUSE_FILE, boiler_house, bundled_boiler_house

SUFFIXES = [".toml", ".yaml", ".yml"]


def _unit(A, B, C, D, Ts, ins, outs, states=None, name=None):
    return StateSpace(A, B, C, D, Ts=Ts, input_names=ins, output_names=outs, state_names=states, name=name)


def _rich_plant() -> Plant:
    """Every feature a description must carry: sparse, static, declared, off, odd names and gains."""
    Ts = 0.5
    plant = Plant("rich plant", Ts=Ts)
    plant.add_input("feed", "demand", "spare")
    plant.add_submodel("tank1", _unit([[0.9, 0.1], [0.0, 1 / 3]], [[0.1], [0.2]], [[1.0, -2.5e-17]],
                                      [[0.125]], Ts, ["inflow"], ["level"], ["volume", "temp"], "tank model"))
    sparse_A = sp.csr_array(np.array([[0.5, 0.0, 0.0], [0.25, 0.5, 0.0], [0.0, 0.0, np.nextafter(0.3, 1)]]))
    plant.add_submodel("tank2", _unit(sparse_A, sp.csr_array(np.ones((3, 1))), sp.csr_array(np.eye(1, 3)),
                                      [[0.0]], Ts, ["inflow"], ["level"]))
    plant.add_submodel("mixer", StateSpace.static([[0.5, -0.5]], Ts, ["a", "b"], ["out"]))
    plant.add_submodel("pump_1", _unit([[0.2]], [[1.0]], [[1.0]], None, Ts * (1 + 1e-12), ["speed"], ["flow-rate"]))
    plant.add_submodel("tank3", _unit([[0.7]], [[1.0]], [[1.0]], None, Ts, ["inflow"], ["level"]), active=False)
    plant.declare_submodel("future", ["u"], ["y"])
    plant.declare_submodel("spare_unit", ["u"], ["y"], active=False)
    plant.connect("tank1.inflow", "feed")
    plant.connect("tank2.inflow", {"tank1.level": 1 / 3, "pump_1.flow-rate": -2.0})
    plant.connect("mixer.a", "sum(tank*.level)")
    plant.connect("mixer.b", "demand - 1e-300*tank1.level")
    plant.connect("pump_1.speed", "0.1*mixer.out")
    plant.connect("future.u", "feed")
    plant.add_output("level", "tank2.level")
    plant.add_output("total", "2.0*sum(tank*.level) - demand")
    plant.add_output("nothing", "spare")
    plant.remove_input("spare")  # leaves the output 'nothing' without terms
    return plant


def _assert_same_plant(read: Plant, written: Plant) -> None:
    assert read.to_dict() == written.to_dict()
    assert list(read.submodels) == list(written.submodels)
    assert list(read.outputs) == list(written.outputs)
    for name, unit in written.submodels.items():
        if unit.model is None:
            continue
        other = read[name].model
        for letter in "ABCD":
            a, b = getattr(unit.model, letter), getattr(other, letter)
            assert sp.issparse(a) == sp.issparse(b)
            a, b = (a.toarray(), b.toarray()) if sp.issparse(a) else (a, b)
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_write_then_read_gives_back_the_same_plant(tmp_path, suffix):
    plant = _rich_plant()
    topology, npz = write_plant(plant, tmp_path / f"plant{suffix}")
    assert npz == tmp_path / "plant.npz" and topology.exists() and npz.exists()
    _assert_same_plant(read_plant(topology), plant)


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_round_trip_keeps_the_global_model_bit_for_bit(tmp_path, suffix):
    plant = _rich_plant()
    plant.switch_off("future")
    write_plant(plant, tmp_path / f"p{suffix}")
    a, b = plant.global_model(), read_plant(tmp_path / f"p{suffix}").global_model()
    for letter in "ABCD":
        assert np.array_equal(getattr(a, letter), getattr(b, letter))
    assert a.state_names == b.state_names


def test_connections_are_written_as_expressions(tmp_path):
    topology, _ = write_plant(boiler_house(), tmp_path / "bh.toml")
    text = topology.read_text()
    assert '"header.SF" = "sum(boiler*.SF)"' in text
    assert '"header.SD" = "SD + 100*header.p"' in text
    assert 'inputs = ["FF", "SD"]' in text


def test_connection_that_text_cannot_express_is_written_as_a_table(tmp_path):
    plant = _rich_plant()
    topology, _ = write_plant(plant, tmp_path / "p.toml")
    assert '[connections."tank2.inflow"]' in topology.read_text()  # "pump_1.flow-rate" does not parse as text
    assert read_plant(topology).connections["tank2.inflow"] == plant.connections["tank2.inflow"]


def test_output_without_terms_is_written_as_zero(tmp_path):
    topology, _ = write_plant(_rich_plant(), tmp_path / "p.yaml")
    assert "nothing: '0'" in topology.read_text()
    assert read_plant(topology).outputs["nothing"] == ()


def test_yaml_lists_signals_on_one_line(tmp_path):
    topology, _ = write_plant(boiler_house(), tmp_path / "bh.yml")
    text = topology.read_text()
    assert "inputs: [FF, p]" in text and "header.SF: sum(boiler*.SF)" in text


def test_written_files_get_the_usual_permissions(tmp_path):
    topology, npz = write_plant(boiler_house(), tmp_path / "p.toml")
    mask = os.umask(0)
    os.umask(mask)
    assert topology.stat().st_mode & 0o777 == npz.stat().st_mode & 0o777 == 0o666 & ~mask


def test_rewriting_replaces_both_files_and_leaves_no_temporary_files(tmp_path):
    write_plant(_rich_plant(), tmp_path / "p.toml")
    write_plant(boiler_house(), tmp_path / "p.toml")
    assert sorted(f.name for f in tmp_path.iterdir()) == ["p.npz", "p.toml"]
    assert read_plant(tmp_path / "p.toml").to_dict() == boiler_house().to_dict()


HAND_WRITTEN = """
inputs = ["FF", "SD"]

[plant]
name = "boiler house to identify"
Ts = 1

[submodels.boiler1]
inputs = ["FF", "p"]
outputs = ["SF"]

[submodels.boiler2]
inputs = ["FF", "p"]
outputs = ["SF"]
active = false

[submodels.header]
inputs = ["SF", "SD"]
outputs = ["p"]

[connections]
"boiler1.FF" = "FF"
"boiler2.FF" = "FF"
"boiler1.p" = "header.p"
"boiler2.p" = "header.p"
"header.SF" = "sum(boiler*.SF)"
"header.SD" = "SD + 100*header.p"

[outputs]
p = "header.p"
"""


def test_hand_written_topology_declares_submodels_without_matrices(tmp_path):
    (tmp_path / "bh.toml").write_text(HAND_WRITTEN)
    plant = read_plant(tmp_path / "bh.toml")
    assert plant.Ts == 1.0 and plant.name == "boiler house to identify"
    assert [u.identified for u in plant.submodels.values()] == [False, False, False]
    assert plant.active_submodels == ("boiler1", "header")
    assert plant.connections["header.SD"] == plant.connections["header.SD"][:1] + plant.connections["header.SD"][1:]
    assert {t.source: t.gain for t in plant.connections["header.SD"]} == {"SD": 1.0, "header.p": 100.0}
    with pytest.raises(StructureError, match="no model yet"):
        plant.global_model()


def test_identified_submodels_are_filled_in_and_written_with_matrices(tmp_path):
    (tmp_path / "bh.toml").write_text(HAND_WRITTEN)
    plant = read_plant(tmp_path / "bh.toml")
    code = boiler_house(Ts=1.0)
    for name in ("boiler1", "header"):
        plant.replace_submodel(name, code[name].model)
    write_plant(plant, tmp_path / "bh.toml")
    again = read_plant(tmp_path / "bh.toml")
    assert again.to_dict() == plant.to_dict()
    assert again["boiler1"].identified and not again["boiler2"].identified
    assert again.global_model().n_states == 3


def test_inputs_may_also_be_listed_in_the_plant_table(tmp_path):
    text = '[plant]\nTs = "continuous"\ninputs = ["w"]\n[submodels.g]\ninputs = ["u"]\noutputs = ["y"]\n'
    (tmp_path / "p.toml").write_text(text + '[connections]\n"g.u" = "w"\n')
    assert read_plant(tmp_path / "p.toml").inputs == ("w",)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_units=st.integers(1, 5), sparse=st.booleans(),
       suffix=st.sampled_from(SUFFIXES))
def test_random_plants_survive_a_round_trip(tmp_path_factory, seed, n_units, sparse, suffix):
    rng = np.random.default_rng(seed)
    plant = Plant(f"random {seed}", Ts=float(rng.uniform(0.01, 10)))
    plant.add_input("w0", "w1")
    for i in range(n_units):
        n, m, p = (int(rng.integers(0, 4)), int(rng.integers(1, 3)), int(rng.integers(1, 3)))
        mats = [rng.standard_normal(s) for s in ((n, n), (n, m), (p, n))]
        if sparse:
            mats = [sp.csr_array(M * (rng.random(M.shape) < 0.5)) for M in mats]
        model = StateSpace(*mats, rng.standard_normal((p, m)), Ts=plant.Ts,
                           input_names=[f"in{j}" for j in range(m)], output_names=[f"out{j}" for j in range(p)])
        plant.add_submodel(f"unit{i}", model, active=bool(rng.random() < 0.8))
    sources = plant.sources()
    for unit in plant.submodels.values():
        for s in unit.inputs:
            picks = rng.choice(len(sources), size=min(len(sources), int(rng.integers(1, 4))), replace=False)
            plant.connect(f"{unit.name}.{s}", {sources[k]: float(rng.standard_normal()) for k in picks})
    plant.add_output("z", "sum(unit*.out0) - 3.5*w1")
    path = tmp_path_factory.mktemp("rt") / f"random{suffix}"
    write_plant(plant, path)
    _assert_same_plant(read_plant(path), plant)


# ------------------------------------------------------------------ bad files
def _toml(tmp_path: Path, text: str, name: str = "p.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


MINIMAL = '[plant]\nTs = 1.0\ninputs = ["w"]\n[submodels.g]\ninputs = ["u"]\noutputs = ["y"]\n'


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("[plant\nTs = 1.0\n", "is not valid TOML"),
        ('inputs = ["w"]\n', "the [plant] table is missing"),
        ("[plant]\nname = 'x'\n", "lacks Ts"),
        ("[plant]\nTs = -1.0\n", "plant.Ts = -1.0"),
        ("[plant]\nTs = 'discrete'\n", 'write "continuous" or a positive sample time'),
        ("[plant]\nTs = 1.0\nversion = 7\n", "reads version 1"),
        ("[plant]\nTs = 1.0\n[connection]\n", "unknown keys ['connection'] in the top level"),
        ("[plant]\nTs = 1.0\n[submodels.g]\ninputs = ['u']\noutputs = ['y']\nacitve = false\n",
         "unknown keys ['acitve'] in [submodels.g]"),
        ("[plant]\nTs = 1.0\n[submodels.g]\noutputs = ['y']\n", "[submodels.g] lacks inputs"),
        ("[plant]\nTs = 1.0\n[submodels.g]\ninputs = 'u'\noutputs = ['y']\n", "submodels.g.inputs must be a list"),
        ("[plant]\nTs = 1.0\n[submodels.g]\ninputs = ['u']\noutputs = ['y']\nactive = 'yes'\n",
         "submodels.g.active must be true or false"),
        ("[plant]\nTs = 1.0\n[submodels.g]\ninputs = ['u']\noutputs = ['y']\nmatrices = true\n",
         "has matrices = true but no states"),
        ("[plant]\nTs = 1.0\n[submodels.g]\ninputs = ['u']\noutputs = ['y']\nstates = ['x']\n",
         "but matrices = false"),
        ("[plant]\nTs = 1.0\ninputs = ['a']\n[submodels.g]\ninputs = ['u']\noutputs = ['y']\n"
         "[connections]\ng.u = 'a'\n", "quote a target that contains a dot"),
        (MINIMAL + "[connections]\n'g.u' = 3\n", "expected an expression string"),
        (MINIMAL + "[outputs]\nz = 'g.y'\n[plant2]\n", "unknown keys ['plant2']"),
    ],
)
def test_malformed_topology_raises_file_format_error_naming_the_key(tmp_path, text, fragment):
    path = _toml(tmp_path, text)
    with pytest.raises(FileFormatError) as info:
        read_plant(path)
    assert fragment in str(info.value) and str(path) in str(info.value)


@pytest.mark.parametrize(
    "connections, fragment",
    [
        ("'boiler9.FF' = 'w'", "'boiler9' is not a submodel"),
        ("'g.v' = 'w'", "'g.v' is not an input of any submodel"),
        ("'g.u' = 'nowhere.y'", "reads 'nowhere.y'"),
        ("'g.u' = 'sum(pump*.y)'", "matches no signal"),
        ("'g.u' = 'w & g.y'", "cannot read the connection"),
        ("'g.u' = 'w + w'", "appear twice"),
    ],
)
def test_inconsistent_topology_raises_structure_error_naming_the_connection(tmp_path, connections, fragment):
    path = _toml(tmp_path, MINIMAL + "[connections]\n" + connections + "\n")
    with pytest.raises(StructureError) as info:
        read_plant(path)
    assert fragment in str(info.value) and "[connections]" in str(info.value) and str(path) in str(info.value)


def test_unknown_source_in_an_output_names_the_output(tmp_path):
    path = _toml(tmp_path, MINIMAL + "[outputs]\nz = 'g.nope'\n")
    with pytest.raises(StructureError, match=r'\[outputs\] "z"'):
        read_plant(path)


def test_name_clash_names_the_submodel(tmp_path):
    path = _toml(tmp_path, MINIMAL.replace('["w"]', '["g"]'))
    with pytest.raises(StructureError, match=r"\[submodels.g\]"):
        read_plant(path)


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("plant: {Ts: 1.0\n", "is not valid YAML"),
        ("plant: {Ts: 1.0}\nplant: {Ts: 2.0}\n", "found the key 'plant' twice"),
        ("plant: {Ts: 1.0}\ninputs: [on, off]\n", "quote every name"),
        ("- plant\n", "the topology must be a table"),
        ("plant: {Ts: 1.0}\nsubmodels: [g]\n", "submodels must be a table"),
        ("plant: {Ts: 1e-3}\n", "YAML reads 1e-3 as text; write 1.0e-3"),
    ],
)
def test_malformed_yaml_raises_file_format_error(tmp_path, text, fragment):
    path = _toml(tmp_path, text, "p.yaml")
    with pytest.raises(FileFormatError, match=None) as info:
        read_plant(path)
    assert fragment in str(info.value) and str(path) in str(info.value)


@pytest.mark.parametrize("name, fragment", [("p.json", "suffix '.json'"), ("p.npz", "pass the topology file")])
def test_unknown_suffix_is_refused_on_read_and_write(tmp_path, name, fragment):
    with pytest.raises(FileFormatError, match=fragment):
        read_plant(tmp_path / name)
    with pytest.raises(FileFormatError, match=fragment):
        write_plant(boiler_house(), tmp_path / name)


def test_missing_topology_file_raises_file_format_error(tmp_path):
    with pytest.raises(FileFormatError, match="No such file"):
        read_plant(tmp_path / "absent.toml")


def test_writing_into_a_missing_folder_raises_file_format_error(tmp_path):
    with pytest.raises(FileFormatError, match="cannot write"):
        write_plant(boiler_house(), tmp_path / "no" / "such" / "p.toml")


def test_write_plant_refuses_a_non_plant(tmp_path):
    with pytest.raises(StructureError, match="expects a plantwise Plant"):
        write_plant({"kind": "plant"}, tmp_path / "p.toml")


# ------------------------------------------------------------------ bad matrices
@pytest.fixture
def written(tmp_path) -> tuple[Path, dict[str, np.ndarray]]:
    topology, npz = write_plant(_rich_plant(), tmp_path / "p.toml")
    with np.load(npz) as f:
        arrays = {k: f[k] for k in f.files}
    return topology, arrays


def _rewrite(topology: Path, arrays: dict[str, np.ndarray]) -> None:
    np.savez(matrices_path(topology), **arrays)


def test_missing_npz_raises_file_format_error(written):
    topology, _ = written
    matrices_path(topology).unlink()
    with pytest.raises(FileFormatError, match=r"p\.npz is missing.*matrices = false"):
        read_plant(topology)


def test_npz_is_not_needed_when_no_submodel_has_matrices(tmp_path):
    path = _toml(tmp_path, MINIMAL + "[connections]\n'g.u' = 'w'\n")
    assert not read_plant(path)["g"].identified


def test_npz_lacking_a_matrix_names_the_key(written):
    topology, arrays = written
    del arrays["tank1/B"]
    _rewrite(topology, arrays)
    with pytest.raises(FileFormatError, match=r"lacks the matrix 'tank1/B' of submodel 'tank1'"):
        read_plant(topology)


def test_matrix_shape_not_matching_declared_signals_is_reported(written):
    topology, arrays = written
    arrays["tank1/C"] = np.zeros((2, 2))
    _rewrite(topology, arrays)
    with pytest.raises(FileFormatError, match=r"'tank1/C' has shape \(2, 2\).*\(outputs, states\) = \(1, 2\)"):
        read_plant(topology)


def test_extra_state_in_topology_is_a_shape_error(written):
    topology, _ = written
    text = topology.read_text().replace('states = ["volume", "temp"]', 'states = ["volume", "temp", "x"]')
    topology.write_text(text)
    with pytest.raises(FileFormatError, match=r"'tank1/A' has shape \(2, 2\).*\(3, 3\)"):
        read_plant(topology)


def test_sparse_matrix_with_wrong_shape_is_reported(written):
    topology, arrays = written
    arrays["tank2/A.shape"] = np.array([4, 4])
    _rewrite(topology, arrays)
    with pytest.raises(FileFormatError, match=r"'tank2/A' has shape \[4, 4\]"):
        read_plant(topology)


def test_inconsistent_csr_parts_are_reported(written):
    topology, arrays = written
    arrays["tank2/A.indices"] = arrays["tank2/A.indices"] + 5
    _rewrite(topology, arrays)
    with pytest.raises(FileFormatError, match="CSR parts of 'tank2/A' are inconsistent"):
        read_plant(topology)


def test_incomplete_csr_parts_are_reported(written):
    topology, arrays = written
    del arrays["tank2/B.indptr"]
    _rewrite(topology, arrays)
    with pytest.raises(FileFormatError, match=r"'tank2/B' lacks \['tank2/B.indptr'\]"):
        read_plant(topology)


def test_non_finite_matrix_is_reported_with_the_submodel(written):
    topology, arrays = written
    arrays["tank1/A"] = np.full((2, 2), np.nan)
    _rewrite(topology, arrays)
    with pytest.raises(FileFormatError, match=r"matrices of submodel 'tank1' do not form a model.*NaN"):
        read_plant(topology)


def test_complex_matrix_is_refused(written):
    topology, arrays = written
    arrays["tank1/D"] = arrays["tank1/D"] + 1j
    _rewrite(topology, arrays)
    with pytest.raises(FileFormatError, match=r"'tank1/D' has dtype complex128"):
        read_plant(topology)


def test_object_array_is_refused_without_unpickling(written):
    topology, arrays = written
    arrays["tank1/D"] = np.array([[{"evil": 1}]], dtype=object)
    _rewrite(topology, arrays)
    with pytest.raises(FileFormatError, match=r"cannot read the array 'tank1/D'.*no pickle"):
        read_plant(topology)


def test_arrays_for_a_submodel_without_matrices_are_reported(written):
    topology, arrays = written
    arrays["future/A"] = np.zeros((1, 1))
    _rewrite(topology, arrays)
    with pytest.raises(FileFormatError, match=r"holds arrays \['future/A'\] for \['future'\]"):
        read_plant(topology)


def test_corrupt_npz_is_reported(written):
    topology, _ = written
    matrices_path(topology).write_bytes(b"not a zip archive")
    with pytest.raises(FileFormatError, match="not a readable .npz archive"):
        read_plant(topology)


# ------------------------------------------------------------------ the bundled boiler house
def test_bundled_boiler_house_equals_the_boiler_house_built_in_code():
    assert BOILER_HOUSE_FILE.is_file() and matrices_path(BOILER_HOUSE_FILE).is_file()
    plant = bundled_boiler_house()
    assert plant.to_dict() == boiler_house().to_dict()
    assert plant.Ts is None and plant.global_model().is_stable()


def test_every_boiler_configuration_of_the_bundled_plant_matches_the_code_built_one():
    boilers = ["boiler1", "boiler2", "boiler3"]
    configurations = list(bundled_boiler_house().configurations(boilers))
    assert len(configurations) == 7
    for on, model in configurations:
        reference = boiler_house()
        off = [b for b in boilers if b not in on]
        if off:
            reference.switch_off(*off)
        expected = reference.global_model()
        assert model.n_states == 1 + 2 * len(on) and model.state_names == expected.state_names
        for letter in "ABCD":
            np.testing.assert_allclose(getattr(model, letter), getattr(expected, letter), rtol=0, atol=1e-12)
