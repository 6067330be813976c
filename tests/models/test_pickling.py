"""Models cross process boundaries (Dask workers, multiprocessing) by pickle."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import scipy.sparse as sp

from plantwise.models import ARX, StateSpace
from plantwise.models.provenance import Provenance


@pytest.mark.parametrize("sparse", [False, True])
def test_statespace_survives_pickle_with_names_provenance_and_immutability(sparse):
    A = np.array([[0.5, 0.1], [0.0, 0.8]])
    model = StateSpace(sp.csr_array(A) if sparse else A, [[1.0], [0.5]], [[1.0, 0.0]], [[0.2]], Ts=0.5,
                       input_names=["u"], output_names=["y"], state_names=["a", "b"], name="unit",
                       provenance=Provenance(method="moesp", n_samples=100))
    back = pickle.loads(pickle.dumps(model))
    u = np.random.default_rng(0).standard_normal((50, 1))
    np.testing.assert_array_equal(back.simulate(u), model.simulate(u))
    assert (back.input_names, back.state_names, back.name, back.Ts) == (("u",), ("a", "b"), "unit", 0.5)
    assert (back.provenance.method, back.provenance.n_samples) == ("moesp", 100)
    A_back = back.A.data if sparse else back.A
    assert not A_back.flags.writeable
    with pytest.raises(AttributeError, match="immutable"):
        back.Ts = 1.0


def test_arx_with_covariance_survives_pickle():
    model = ARX(a=[1, -0.7], b=[[0.5, 0.2]], nk=1, noise_variance=0.3, covariance=np.diag([1e-3, 2e-3, 3e-3]))
    back = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(back.parameters, model.parameters)
    np.testing.assert_array_equal(back.covariance, model.covariance)
