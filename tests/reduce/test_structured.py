"""Structured reduction of a plant's groups, against a dense reference and the boiler house."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import linalg

from plantwise.errors import ModelError, StabilityError, StructureError
from plantwise.reduce import (
    balanced_truncation,
    global_reduction,
    gramians,
    h2_norm,
    hinf_norm,
    naive_reduction,
    reduce_configurations,
    stable_gramians,
    structured_reduction,
)
from plantwise.workflows.boiler_house import boiler_house

BOILERS = ["boiler1", "boiler2", "boiler3"]


@pytest.fixture(scope="module")
def plant():
    return boiler_house(consumer_gain=100.0)


def test_structured_reduction_equals_the_seed_algorithm_written_out_densely(plant):
    full = plant.global_model(sparse=False)
    P, Q = gramians(full)
    idx = np.arange(6)  # the boilers' states come first, header last
    Pg, Qg = P[np.ix_(idx, idx)], Q[np.ix_(idx, idx)]
    # balance the group's own realization with its Gramian blocks (Laub's algorithm, independently)
    R = linalg.cholesky(Pg, lower=True)
    w, U = linalg.eigh(R.T @ Qg @ R)
    order = np.argsort(w)[::-1]
    s = np.sqrt(w[order])
    T = R @ U[:, order] / np.sqrt(s)
    Ti = linalg.inv(T)
    A, B, C, D = (np.asarray(M) for M in (full.A, full.B, full.C, full.D))
    # re-insert: in the global realization, transform the group's states and keep the first r
    Tf = linalg.block_diag(T, np.eye(1))
    Tfi = linalg.block_diag(Ti, np.eye(1))
    r = 2
    keep = np.r_[np.arange(r), 6]
    Ab, Bb, Cb = (Tfi @ A @ Tf)[np.ix_(keep, keep)], (Tfi @ B)[keep], (C @ Tf)[:, keep]
    from plantwise.models import StateSpace

    reference = StateSpace(Ab, Bb, Cb, D, Ts=None)
    ours = structured_reduction(plant, BOILERS, r)
    np.testing.assert_allclose(ours.hsv["group"], s, rtol=1e-8, atol=1e-10 * s[0])
    w_grid = np.logspace(-3, 2, 60)
    G_ref = reference.freqresp(w_grid).response
    np.testing.assert_allclose(ours.model.freqresp(w_grid).response, G_ref, rtol=1e-7, atol=1e-9 * np.max(np.abs(G_ref)))


def test_states_outside_the_group_keep_their_names_and_dynamics(plant):
    result = structured_reduction(plant, BOILERS, 2)
    assert result.model.state_names == ("group.x1", "group.x2", "header.pressure")
    assert result.groups["group"].input_names[:2] == ("boiler1.FF", "boiler1.p")
    np.testing.assert_allclose(np.asarray(result.model.A)[2, 2], np.asarray(plant.global_model().A)[6, 6])


@pytest.mark.parametrize("r", [2, 3, 4])
def test_structured_methods_beat_naive_reduction_on_the_boiler_house(plant, r):
    full = plant.global_model(sparse=False)
    naive = hinf_norm(full - naive_reduction(plant, BOILERS, r).model)
    for method in ("truncate", "spa"):
        assert hinf_norm(full - structured_reduction(plant, BOILERS, r, method=method).model) < naive


def test_lmi_gramians_keep_every_order_stable_within_their_bound(plant):
    pytest.importorskip("cvxpy")
    full = plant.global_model(sparse=False)
    for r in range(0, 7):
        result = structured_reduction(plant, BOILERS, r, gramians="lmi")
        assert result.model.is_stable()
        assert hinf_norm(full - result.model) <= result.error_bound * (1 + 1e-6) + 1e-9


def test_every_configuration_is_reduced(plant):
    results = reduce_configurations(plant, BOILERS, 2)
    assert len(results) == 7
    for on, result in results.items():
        assert result.model.n_states == min(2, 2 * len(on)) + 1


def test_the_integrating_mode_of_the_printed_boiler_house_is_kept_exactly():
    p0 = boiler_house(consumer_gain=0.0)
    with pytest.raises(StabilityError, match="strictly stable"):
        structured_reduction(p0, BOILERS, 2)
    full = p0.global_model(sparse=False)
    P, Q = stable_gramians(full)
    assert np.all(np.linalg.eigvalsh(P) > -1e-9) and np.all(np.linalg.eigvalsh(Q) > -1e-9)
    for r in (1, 2, 3):
        reduced = structured_reduction(p0, BOILERS, r, stable_only=True).model
        assert np.min(np.abs(reduced.poles())) < 1e-9
        t = np.linspace(0, 400, 2001)
        y_full, y_red = full.step(t=t).y, reduced.step(t=t).y
        # both integrate the steam balance: the pressure ramps with the same slope after the transients
        slope_full = (y_full[-1] - y_full[-500]) / (t[-1] - t[-500])
        slope_red = (y_red[-1] - y_red[-500]) / (t[-1] - t[-500])
        np.testing.assert_allclose(slope_red, slope_full, rtol=1e-6, atol=1e-9)


def test_stable_gramians_equal_the_gramians_of_a_stable_model(plant):
    full = plant.global_model(sparse=False)
    for ours, ref in zip(stable_gramians(full), gramians(full)):
        np.testing.assert_allclose(ours, ref, rtol=1e-8, atol=1e-10 * np.max(np.abs(ref)))


def test_global_reduction_and_norms_agree_with_balanced_truncation(plant):
    full = plant.global_model(sparse=False)
    g = global_reduction(plant, 3)
    assert g.model.n_states == 3
    assert hinf_norm(full - g.model) <= balanced_truncation(full, 3).error_bound
    err = full - g.model
    w = np.logspace(-4, 3, 4000)
    assert hinf_norm(err) >= np.max(np.linalg.svd(err.freqresp(w).response, compute_uv=False)) * (1 - 1e-6)
    assert np.isfinite(h2_norm(err))


def test_bad_groups_and_orders_raise(plant):
    with pytest.raises(StructureError, match="not a submodel"):
        structured_reduction(plant, ["boiler9"], 1)
    with pytest.raises(ModelError, match="between 0 and its 6 states"):
        structured_reduction(plant, BOILERS, 7)
    with pytest.raises(StructureError, match="two groups"):
        structured_reduction(plant, {"a": ["boiler1"], "b": ["boiler1"]}, 1)
    with pytest.raises(ModelError, match="method"):
        structured_reduction(plant, BOILERS, 2, method="modal")


def test_models_outside_h_infinity_have_an_infinite_norm():
    from plantwise.models import StateSpace

    assert hinf_norm(StateSpace([[1.0]], [[1.0]], [[1.0]], Ts=None)) == float("inf")
    assert hinf_norm(StateSpace([[1.2]], [[1.0]], [[1.0]], Ts=1.0)) == float("inf")
    assert np.isclose(hinf_norm(StateSpace([[-1.0]], [[1.0]], [[1.0]], Ts=None)), 1.0, rtol=1e-6)
