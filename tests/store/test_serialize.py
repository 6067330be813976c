"""Model documents: every model type round-trips through the store bit for bit, bad documents are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.sparse as sp

from plantwise.data import IOData
from plantwise.errors import StoreError
from plantwise.identify import arx
from plantwise.models import ARMAX, ARX, FIR, OE, PolynomialModel, Provenance, StateSpace
from plantwise.store import ModelStore, document_kind, from_document, to_document
from plantwise.store.serialize import dumps, loads


def _estimated_arx() -> ARX:
    """An ARX model with covariance and full provenance, estimated from simulated data."""
    rng = np.random.default_rng(3)
    true = ARX(a=[1.0, -0.7], b=[[0.5, 0.2], [1.0]], nk=[1, 0], input_names=["FF", "p"], output_names=["SF"])
    u = rng.standard_normal((300, 2))
    y = true.simulate(u, e=0.1 * rng.standard_normal(300))
    return arx(IOData(y, u, Ts=1.0, input_names=["FF", "p"], output_names=["SF"]), (1, [2, 1], [1, 0])).model


def _awkward_floats(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """Floats whose decimal form is long or extreme: a lossy writer would change their bits."""
    x = rng.standard_normal(shape) * 10.0 ** rng.integers(-300, 300, size=shape)
    x.flat[0] = np.nextafter(0.1, 1.0)
    x.flat[-1] = -0.0
    return x


def _models() -> dict[str, object]:
    rng = np.random.default_rng(7)
    n = 6
    A_sparse = sp.random_array((40, 40), density=0.05, rng=rng, format="csr") * 0.1
    return {
        "statespace dense": StateSpace(
            _awkward_floats(rng, (n, n)), _awkward_floats(rng, (n, 2)), _awkward_floats(rng, (1, n)),
            _awkward_floats(rng, (1, 2)), Ts=0.1, input_names=["FF", "p"], output_names=["SF"], name="boiler1",
        ),
        "statespace sparse": StateSpace(A_sparse, sp.eye_array(40, 2, format="csr"), sp.eye_array(3, 40, format="csr")),
        "statespace continuous static": StateSpace.static([[1.0 / 3.0]], Ts=None),
        "arx estimated": _estimated_arx(),
        "fir": FIR(b=[[1.0 / 3.0, 0.5, 0.25]], nk=0, covariance=np.diag([1.0, 2.0, 3.0]) / 7.0),
        "oe": OE(b=[[1.0], [0.5, 0.5]], f=[[1.0, -0.8], [1.0, -0.3, 0.1]], nk=[1, 1], noise_variance=0.1 + 0.2),
        "armax": ARMAX(a=[1.0, -0.7], b=[[1.0, 0.4]], c=[1.0, 0.5, 0.2], nk=2,
                       provenance=Provenance(method="manual", options={"source": "datasheet"})),
        "general polynomial": PolynomialModel(a=[1.0], b=[[0.7, 0.2]], c=[1.0, 0.3], d=[1.0, -0.6], f=[[1.0, -0.5]]),
    }


MODELS = _models()


def _float_arrays(model: object) -> list[np.ndarray]:
    """Every float array of a model, for a bitwise comparison."""
    if isinstance(model, StateSpace):
        return [M.data if sp.issparse(M) else np.asarray(M) for M in (model.A, model.B, model.C, model.D)]
    arrays = [model.parameters, np.array([model.noise_variance])]
    return arrays + ([model.normalized_covariance] if model.has_covariance else [])


def assert_bitwise_equal(a: object, b: object) -> None:
    assert type(a) is type(b)
    # json writes the shortest repr of each float: equal text means equal bits (and -0.0 stays -0.0).
    assert json.dumps(to_document(a)) == json.dumps(to_document(b))
    for x, y in zip(_float_arrays(a), _float_arrays(b), strict=True):
        assert x.dtype == y.dtype == np.float64 and x.shape == y.shape and x.tobytes() == y.tobytes()
    if isinstance(a, StateSpace) and a.is_sparse:
        for x, y in zip((a.A, a.B, a.C), (b.A, b.B, b.C)):
            # Index arrays may come back as int64 where they were int32; their values must not change.
            assert np.array_equal(x.indices, y.indices) and np.array_equal(x.indptr, y.indptr)


@pytest.mark.parametrize("label", list(MODELS))
def test_every_model_type_round_trips_through_the_store_bit_for_bit(store_url, label):
    model = MODELS[label]
    with ModelStore(store_url) as store:
        store.put("unit", model)
    with ModelStore(store_url, read_only=True) as reopened:
        assert_bitwise_equal(model, reopened.get("unit"))


@pytest.mark.parametrize("label", list(MODELS))
def test_every_model_type_round_trips_through_json_text_bit_for_bit(label):
    model = MODELS[label]
    assert_bitwise_equal(model, from_document(loads(dumps(to_document(model)))))


def test_estimated_arx_keeps_its_provenance_and_covariance():
    model = MODELS["arx estimated"]
    back = from_document(loads(dumps(to_document(model))))
    assert back.provenance.method == "arx"
    assert back.provenance.data_fingerprint == model.provenance.data_fingerprint
    assert back.provenance.options == {"na": 1, "nb": [2, 1], "nk": [1, 0], "output": "SF"}
    assert np.array_equal(back.std, model.std)


@pytest.mark.parametrize(("label", "kind"), [
    ("statespace dense", "statespace"), ("arx estimated", "arx"), ("fir", "fir"), ("oe", "oe"),
    ("armax", "armax"), ("general polynomial", "polynomial"),
])
def test_document_kind_names_the_model_type(label, kind):
    assert document_kind(to_document(MODELS[label])) == kind


def test_unsupported_objects_are_refused_with_the_supported_types():
    with pytest.raises(StoreError, match="cannot store a ndarray.*StateSpace"):
        to_document(np.eye(2))


def test_unknown_documents_are_refused():
    with pytest.raises(StoreError, match="not a plantwise model document"):
        from_document({"kind": "spreadsheet"})
    with pytest.raises(StoreError, match="not a plantwise model document"):
        document_kind([1, 2])


def test_a_document_that_fails_to_load_raises_store_error_with_the_reason():
    doc = to_document(MODELS["statespace dense"])
    doc["A"] = {"format": "dense", "shape": [2, 2], "data": [[1.0, 0.0], [0.0, 1.0]]}
    with pytest.raises(StoreError, match="statespace document does not load: B has shape"):
        from_document(doc)
    poly = to_document(MODELS["oe"])
    del poly["nk"]
    with pytest.raises(StoreError, match="oe document does not load.*'nk'"):
        from_document(poly)


def test_documents_with_values_json_cannot_hold_are_refused_before_storing(tmp_path):
    model = ARX(a=[1.0, -0.5], b=[[1.0]], provenance=Provenance(method="arx", options={"na": np.int64(1)}))
    store = ModelStore(tmp_path / "m.db")
    with pytest.raises(StoreError, match="not JSON-safe.*int64"):
        store.put("unit", model)
    assert store.names() == []


def test_text_that_is_not_a_json_object_is_refused():
    with pytest.raises(StoreError, match="not valid JSON"):
        loads('{"A": [1.0,')
    with pytest.raises(StoreError, match="JSON list, not an object"):
        loads("[1.0]")
