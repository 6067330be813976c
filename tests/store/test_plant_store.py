"""Plants in the store: exact round trip and a diff that names submodels and connections."""

from __future__ import annotations

import json

import pytest

from plantwise.models import StateSpace
from plantwise.store import ModelStore, from_document, to_document

plant_module = pytest.importorskip("plantwise.plant")


def _boiler(pole: float) -> StateSpace:
    return StateSpace([[pole]], [[1.0 - pole]], [[1.0]], input_names=["FF"], output_names=["steam"])


def _house() -> plant_module.Plant:
    plant = plant_module.Plant("boiler house")
    plant.add_input("FF1", "FF2")
    plant.add_submodel("boiler1", _boiler(0.8))
    plant.add_submodel("boiler2", _boiler(0.9))
    plant.connect("boiler1.FF", "FF1")
    plant.connect("boiler2.FF", "FF2")
    plant.add_output("steam", "boiler1.steam + boiler2.steam")
    return plant


def test_a_plant_round_trips_through_the_store_exactly(store_url):
    plant = _house()
    plant.switch_off("boiler2")
    with ModelStore(store_url) as store:
        assert store.put("house", plant, note="boiler 2 in maintenance") == 1
        back = store.get("house")
        info = store.info("house")
    assert isinstance(back, plant_module.Plant)
    assert json.dumps(to_document(back)) == json.dumps(to_document(plant))
    assert info.kind == "plant" and info.note == "boiler 2 in maintenance"
    assert json.dumps(to_document(from_document(to_document(plant)))) == json.dumps(plant.to_dict())


def test_plant_versions_diff_by_submodel_and_connection(tmp_path):
    v1 = _house()
    v2 = _house()
    v2.switch_off("boiler1")
    v2.replace_submodel("boiler2", _boiler(0.85))
    v2.add_submodel("boiler3", _boiler(0.7))
    v2.connect("boiler3.FF", "0.5*FF2")
    with ModelStore(tmp_path / "m.db") as store:
        store.put("house", v1)
        store.put("house", v2)
        diff = store.diff("house", 1, 2)
    paths = diff.paths
    assert "submodels.boiler1.active" in paths
    assert "submodels.boiler2.model.A[0,0]" in paths and "submodels.boiler2.model.B[0,0]" in paths
    assert "submodels.boiler3" in paths
    assert 'connections."boiler3.FF"' in paths
    lines = str(diff).splitlines()
    assert "~ submodels.boiler1.active: True -> False" in lines
    assert "~ submodels.boiler2.model.A[0,0]: 0.9 -> 0.85" in lines
