"""Structured diffs: named parameters, matrix entries and shapes, plant submodels and connections."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import scipy.sparse as sp

from plantwise.models import ARX, OE, Provenance, StateSpace
from plantwise.store import ModelStore, diff_documents


def _changes(diff) -> dict[str, tuple]:
    return {c.path: (c.kind, c.old, c.new) for c in diff}


def test_identical_documents_have_no_differences_even_with_nan_figures():
    doc = ARX(a=[1.0, -0.5], b=[[1.0]], provenance=Provenance(method="arx")).to_dict()
    diff = diff_documents(doc, copy.deepcopy(doc), "v1", "v2")
    assert not diff and len(diff) == 0
    assert str(diff) == "v1 -> v2: no differences"


def test_polynomial_parameters_are_compared_by_name():
    old = ARX(a=[1.0, -0.5], b=[[1.0, 0.3], [2.0]], nk=[1, 0], input_names=["FF", "p"]).to_dict()
    new = ARX(a=[1.0, -0.5, 0.1], b=[[1.0, 0.4], [2.0]], nk=[1, 0], input_names=["FF", "p"]).to_dict()
    assert _changes(diff_documents(old, new)) == {
        'parameters."b[FF]2"': ("changed", 0.3, 0.4),
        "parameters.a2": ("added", None, 0.1),
    }


def test_a_changed_delay_shows_as_renamed_parameters():
    old = OE(b=[[1.0]], f=[[1.0, -0.8]], nk=1).to_dict()
    new = OE(b=[[1.0]], f=[[1.0, -0.8]], nk=2).to_dict()
    assert _changes(diff_documents(old, new)) == {
        'parameters."b[u0]1"': ("removed", 1.0, None),
        'parameters."b[u0]2"': ("added", None, 1.0),
        "nk[0]": ("changed", 1, 2),
    }


def test_covariance_entries_are_compared_when_the_parameters_match():
    P = np.eye(2)
    Q = P.copy()
    Q[0, 1] = Q[1, 0] = 0.25
    old = ARX(a=[1.0, -0.5], b=[[1.0]], covariance=P).to_dict()
    new = ARX(a=[1.0, -0.5], b=[[1.0]], covariance=Q).to_dict()
    assert _changes(diff_documents(old, new)) == {
        "covariance[0,1]": ("changed", 0.0, 0.25),
        "covariance[1,0]": ("changed", 0.0, 0.25),
    }
    without = ARX(a=[1.0, -0.5], b=[[1.0]]).to_dict()
    assert _changes(diff_documents(old, without)) == {"covariance": ("changed", [[1.0, 0.0], [0.0, 1.0]], None)}


def test_provenance_changes_are_listed_by_field():
    old = ARX(a=[1.0, -0.5], b=[[1.0]], provenance=Provenance(method="arx", data_fingerprint="aa", fit_percent=80.0))
    new = ARX(a=[1.0, -0.5], b=[[1.0]], provenance=Provenance(method="arx", data_fingerprint="bb", fit_percent=85.0))
    assert _changes(diff_documents(old.to_dict(), new.to_dict())) == {
        "provenance.data_fingerprint": ("changed", "aa", "bb"),
        "provenance.fit_percent": ("changed", 80.0, 85.0),
    }


def test_state_space_matrices_are_compared_entry_by_entry():
    g = StateSpace([[0.9, 0.0], [0.1, 0.8]], [[1.0], [0.0]], [[0.0, 1.0]], state_names=["T", "p"])
    h = StateSpace([[0.9, 0.05], [0.1, 0.8]], [[1.0], [0.0]], [[0.0, 1.0]], D=[[0.5]], state_names=["T", "level"])
    assert _changes(diff_documents(g.to_dict(), h.to_dict())) == {
        "A[0,1]": ("changed", 0.0, 0.05),
        "D[0,0]": ("changed", 0.0, 0.5),
        "state_names[1]": ("changed", "p", "level"),
    }


def test_sparse_state_space_entries_and_format_changes_are_found():
    A = sp.diags_array([0.5] * 50, format="csr")
    A2 = A.tolil()
    A2[3, 40] = 0.01
    A2[7, 7] = 0.0
    B, C = sp.eye_array(50, 1, format="csr"), sp.eye_array(1, 50, format="csr")
    g, h = StateSpace(A, B, C), StateSpace(A2.tocsr(), B, C)
    assert _changes(diff_documents(g.to_dict(), h.to_dict())) == {
        "A[3,40]": ("changed", 0.0, 0.01),
        "A[7,7]": ("changed", 0.5, 0.0),
    }
    dense = StateSpace(A.toarray(), B.toarray(), C.toarray())
    assert set(diff_documents(g.to_dict(), dense.to_dict()).paths) == {"A.format", "B.format", "C.format"}


def test_a_change_of_order_is_one_change_of_shape_per_matrix():
    g = StateSpace([[0.5]], [[1.0]], [[1.0]])
    h = StateSpace(np.diag([0.5, 0.2]), [[1.0], [1.0]], [[1.0, 1.0]])
    changes = _changes(diff_documents(g.to_dict(), h.to_dict()))
    assert changes["A.shape"] == ("changed", [1, 1], [2, 2])
    assert changes["B.shape"] == ("changed", [1, 1], [2, 1])
    assert changes["C.shape"] == ("changed", [1, 1], [1, 2])
    assert changes["state_names[1]"] == ("added", None, "x1")
    assert "D.shape" not in changes


def _plant_document() -> dict:
    """A document in the layout of Plant.to_dict(), built by hand so the test needs no Plant."""
    boiler = StateSpace([[0.8]], [[0.2]], [[1.0]], input_names=["FF"], output_names=["steam"]).to_dict()
    return {
        "kind": "plant",
        "name": "boiler house",
        "Ts": 1.0,
        "inputs": ["FF1", "FF2"],
        "outputs": {"total": {"boiler1.steam": 1.0, "boiler2.steam": 1.0}},
        "submodels": {
            name: {"active": True, "model": copy.deepcopy(boiler), "inputs": ["FF"], "outputs": ["steam"]}
            for name in ("boiler1", "boiler2")
        },
        "connections": {
            "boiler1.FF": {"FF1": 1.0},
            "boiler2.FF": {"FF2": 1.0},
            "header.inflow": {"boiler1.steam": 1.0, "boiler2.steam": 1.0},
        },
    }


def test_plant_diff_names_switched_changed_added_and_removed_submodels_and_connections():
    old, new = _plant_document(), _plant_document()
    new["submodels"]["boiler1"]["active"] = False
    new["submodels"]["boiler2"]["model"]["A"]["data"][0][0] = 0.75
    new["submodels"]["boiler3"] = copy.deepcopy(new["submodels"]["boiler2"])
    new["connections"]["header.inflow"]["boiler1.steam"] = 0.5
    new["connections"]["header.inflow"]["boiler3.steam"] = 1.0
    del new["connections"]["boiler2.FF"]
    changes = _changes(diff_documents(old, new))
    assert list(changes) == [
        "submodels.boiler1.active",
        "submodels.boiler2.model.A[0,0]",
        "submodels.boiler3",
        'connections."boiler2.FF"',
        'connections."header.inflow"."boiler1.steam"',
        'connections."header.inflow"."boiler3.steam"',
    ]
    assert changes["submodels.boiler1.active"] == ("changed", True, False)
    assert changes["submodels.boiler2.model.A[0,0]"] == ("changed", 0.8, 0.75)
    assert changes["submodels.boiler3"][0] == "added"
    assert changes['connections."boiler2.FF"'] == ("removed", {"FF2": 1.0}, None)


def test_str_lists_one_change_per_line_with_short_values():
    old, new = _plant_document(), _plant_document()
    new["submodels"]["boiler1"]["active"] = False
    new["submodels"]["boiler3"] = copy.deepcopy(new["submodels"]["boiler2"])
    new["connections"]["header.inflow"]["boiler1.steam"] = 0.5
    del new["connections"]["boiler2.FF"]
    assert str(diff_documents(old, new, "house v1", "house v2")).splitlines() == [
        "house v1 -> house v2: 4 changes",
        "~ submodels.boiler1.active: True -> False",
        "+ submodels.boiler3: {... 4 keys}",
        "- connections.\"boiler2.FF\": {'FF2': 1.0}",
        '~ connections."header.inflow"."boiler1.steam": 1.0 -> 0.5',
    ]


def test_whole_documents_and_long_lists_are_abbreviated_in_str():
    g = StateSpace(np.eye(3) * 0.5, np.ones((3, 2)), np.ones((1, 3))).to_dict()
    old = {"submodels": {"a": {"model": None, "inputs": list("abcdefgh")}}}
    new = {"submodels": {"a": {"model": g, "inputs": []}}}
    lines = str(diff_documents(old, new)).splitlines()[1:]
    assert lines[0] == "~ submodels.a.model: None -> <StateSpace 3 states, 2 inputs, 1 outputs>"
    assert lines[1] == "- submodels.a.inputs[0]: 'a'"
    poly = {"model": ARX(a=[1.0], b=[[1.0]], input_names=["FF"]).to_dict(), "names": list("abcdefgh")}
    assert str(diff_documents({}, poly)).splitlines()[1:] == [
        "+ model: <arx model, inputs ['FF']>",
        "+ names: [... 8 items]",
    ]


@pytest.mark.parametrize(("old", "new", "same"), [
    (1, 1.0, True), (True, 1, False), (0.0, -0.0, True), (None, 0, False), ("1", 1, False),
])
def test_scalars_compare_by_value_but_bools_and_types_stay_distinct(old, new, same):
    assert (not diff_documents({"x": old}, {"x": new})) is same


def test_store_diff_labels_the_versions(tmp_path):
    with ModelStore(tmp_path / "m.db") as store:
        store.put("boiler1", ARX(a=[1.0, -0.5], b=[[1.0]]))
        store.put("boiler1", ARX(a=[1.0, -0.55], b=[[1.0]]))
        diff = store.diff("boiler1", 1, 2)
    assert (diff.old_label, diff.new_label) == ("boiler1 v1", "boiler1 v2")
    assert diff.paths == ("parameters.a1",)
