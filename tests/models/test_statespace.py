"""Tests of plantwise.models.statespace against python-control and SciPy.

Random stable systems come from the ``systems`` strategy: a Gaussian state
matrix scaled to a drawn spectral radius in [0.1, 0.95] (discrete) or shifted
so that every pole has real part <= -0.05 (continuous), n = 1..8, m, p = 1..4.
"""

from __future__ import annotations

import json
import sys
from unittest import mock

import numpy as np
import pytest
import scipy.signal as signal
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment

from plantwise.errors import (
    AlgebraicLoopError,
    DataError,
    ModelError,
    MissingDependencyError,
    NumericalError,
    StabilityError,
)
from plantwise.models import StateSpace, feedback, parallel, series

RTOL = 1e-10
PROPERTY = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)


@pytest.fixture(scope="module")
def ct():
    return pytest.importorskip("control")


# ---------------------------------------------------------------------- helpers
def random_system(
    rng: np.random.Generator,
    n: int,
    m: int,
    p: int,
    Ts: float | None = 1.0,
    radius: float = 0.9,
    sparse: bool = False,
) -> StateSpace:
    if n == 0:
        return StateSpace.static(rng.standard_normal((p, m)), Ts)
    M = rng.standard_normal((n, n))
    eig = np.linalg.eigvals(M)
    if Ts is None:
        A = M - (np.max(eig.real) + 0.05 + radius) * np.eye(n)
    else:
        A = radius * M / np.max(np.abs(eig))
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, m))
    if sparse:
        A, B, C = (sp.csr_array(np.where(np.abs(X) > 0.5, X, 0.0)) for X in (A, B, C))
        return StateSpace(A, B, C, D, Ts)
    return StateSpace(A, B, C, D, Ts)


@st.composite
def systems(draw, continuous=False, square=False, n_min=1, n_max=8):
    n = draw(st.integers(n_min, n_max))
    m = draw(st.integers(1, 4))
    p = m if square else draw(st.integers(1, 4))
    Ts = None if continuous else draw(st.sampled_from([1.0, 0.1, 2.5]))
    radius = draw(st.floats(0.1, 0.95))
    seed = draw(st.integers(0, 2**32 - 1))
    return random_system(np.random.default_rng(seed), n, m, p, Ts, radius)


def assert_close(actual, desired, rtol=RTOL):
    """Relative agreement, with the absolute floor scaled to the largest entry."""
    desired = np.asarray(desired)
    scale = max(1.0, float(np.max(np.abs(desired)))) if desired.size else 1.0
    np.testing.assert_allclose(actual, desired, rtol=rtol, atol=rtol * scale)


def assert_same_roots(actual, desired, rtol=1e-8):
    actual, desired = np.asarray(actual), np.asarray(desired)
    assert actual.shape == desired.shape, (actual, desired)
    if actual.size == 0:
        return
    dist = np.abs(actual[:, None] - desired[None, :])
    rows, cols = linear_sum_assignment(dist)
    tol = rtol * np.maximum(1.0, np.abs(desired[cols]))
    assert np.all(dist[rows, cols] <= tol), (actual, desired)


def control_time_axis_last(y):
    """control returns (p, m, N); plantwise (N, p, m)."""
    return np.moveaxis(np.asarray(y), -1, 0)


# ---------------------------------------------------------------------- construction
def test_defaults_give_zero_feedthrough_unit_sample_time_and_generated_names():
    g = StateSpace(np.eye(2) * 0.5, np.ones((2, 3)), np.ones((1, 2)))
    assert g.Ts == 1.0 and g.is_discrete and not g.is_sparse
    assert (g.n_states, g.n_inputs, g.n_outputs) == (2, 3, 1)
    np.testing.assert_array_equal(g.D, np.zeros((1, 3)))
    assert g.input_names == ("u0", "u1", "u2")
    assert g.output_names == ("y0",)
    assert g.state_names == ("x0", "x1")


def test_static_gain_without_states_simulates_freqresps_and_has_dc_gain():
    K = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    g = StateSpace.static(K, Ts=0.5)
    also = StateSpace([], [], [], K, Ts=0.5)
    assert g.n_states == also.n_states == 0
    u = np.arange(10.0).reshape(5, 2)
    assert_close(g.simulate(u), u @ K.T)
    assert_close(g.freqresp([0.0, 1.0]).response, np.broadcast_to(K, (2, 3, 2)))
    assert_close(g.dcgain(), K)
    assert g.poles().size == 0 and g.zeros().size == 0 and g.is_stable()
    response = g.step(3)
    t, y = response.t, response.y
    assert_close(y, np.broadcast_to(K, (3, 3, 2)))


def test_model_is_immutable_and_does_not_alias_caller_arrays():
    A = np.array([[0.5]])
    g = StateSpace(A, [[1.0]], [[1.0]])
    A[0, 0] = 0.9
    assert g.A[0, 0] == 0.5
    with pytest.raises(ValueError):
        g.A[0, 0] = 0.1
    with pytest.raises(AttributeError, match="immutable"):
        g.Ts = 2.0


def test_with_names_returns_a_new_model_and_keeps_the_rest():
    g = StateSpace([[0.5]], [[1.0]], [[1.0]], name="g")
    h = g.with_names(input_names=["valve"], state_names=["level"])
    assert h is not g and g.input_names == ("u0",)
    assert h.input_names == ("valve",) and h.state_names == ("level",)
    assert h.output_names == ("y0",) and h.name == "g"
    assert g.with_names(name=None).name is None


def test_any_sparse_matrix_makes_a_csr_model():
    rng = np.random.default_rng(0)
    dense = random_system(rng, 5, 2, 3)
    g = StateSpace(sp.coo_array(dense.A), dense.B, dense.C, dense.D)
    assert g.is_sparse
    assert all(isinstance(M, sp.csr_array) for M in (g.A, g.B, g.C))
    assert isinstance(g.D, np.ndarray)
    assert "sparse=True" in repr(g)


def test_scalar_feedthrough_is_broadcast():
    g = StateSpace(np.eye(2) * 0.1, np.ones((2, 2)), np.ones((3, 2)), D=0.5)
    np.testing.assert_array_equal(g.D, np.full((3, 2), 0.5))


# ---------------------------------------------------------------------- bad input
GOOD = dict(A=[[0.5, 0.0], [0.0, 0.2]], B=[[1.0], [0.0]], C=[[1.0, 1.0]])


@pytest.mark.parametrize(
    ("changes", "error", "fragment"),
    [
        (dict(A=[[0.5, 0.1]]), ModelError, "A must be square"),
        (dict(B=[[1.0], [0.0], [2.0]]), ModelError,
         "B has shape (3, 1), expected (n_states, n_inputs) = (2, 1)"),
        (dict(C=[[1.0, 1.0, 1.0]]), ModelError,
         "C has shape (1, 3), expected (n_outputs, n_states) = (1, 2)"),
        (dict(D=[[1.0, 2.0]]), ModelError,
         "D has shape (1, 2), expected (n_outputs, n_inputs) = (1, 1)"),
        (dict(A=[[np.nan, 0.0], [0.0, 0.2]]), ModelError, "A contains NaN or inf"),
        (dict(D=[[np.inf]]), ModelError, "D contains NaN or inf"),
        (dict(A=sp.csr_array(np.array([[np.nan, 0.0], [0.0, 1.0]]))), ModelError,
         "A contains NaN or inf"),
        (dict(Ts=0.0), ModelError, "positive"),
        (dict(Ts=-1.0), ModelError, "positive"),
        (dict(input_names=["a", "b"]), ModelError, "input_names: got 2 names for 1 channels"),
        (dict(state_names=["level", "level"]), ModelError, "duplicate names ['level']"),
        (dict(A="abc"), ModelError, "A must be a numeric matrix"),
    ],
)
def test_invalid_construction_raises_model_error_naming_the_problem(changes, error, fragment):
    kwargs = {**GOOD, **changes}
    with pytest.raises(error) as info:
        StateSpace(**kwargs)
    assert fragment in str(info.value)


def test_simulating_a_continuous_model_asks_to_discretize():
    g = StateSpace([[-1.0]], [[1.0]], [[1.0]], Ts=None)
    with pytest.raises(ModelError, match=r"discretize\(Ts\)"):
        g.simulate(np.ones(5))


@pytest.mark.parametrize(
    ("u", "x0", "fragment"),
    [
        (np.ones((5, 2)), None, "u has 2 channels, but the model has 1 inputs"),
        (np.ones((5, 2, 1)), None, "u must have shape (N,) or (N, channels)"),
        (np.array([1.0, np.nan]), None, "u contains NaN or inf"),
        (np.ones(5), [0.0, 0.0, 0.0], "x0 has 3 entries, but the model has 2 states"),
        (np.ones(5), [0.0, np.inf], "x0 contains NaN or inf"),
    ],
)
def test_bad_simulation_data_raise_data_error(u, x0, fragment):
    g = StateSpace(**GOOD)
    with pytest.raises(DataError) as info:
        g.simulate(u, x0)
    assert fragment in str(info.value)


def test_series_of_continuous_and_discrete_models_is_refused():
    gc = StateSpace([[-1.0]], [[1.0]], [[1.0]], Ts=None)
    gd = StateSpace([[0.5]], [[1.0]], [[1.0]], Ts=0.1)
    with pytest.raises(ModelError, match=r"continuous-time .*\.discretize\(0.1\)"):
        series(gc, gd)
    with pytest.raises(ModelError, match="continuous-time"):
        gd * gc


def test_connecting_different_sample_times_is_refused():
    g1 = StateSpace([[0.5]], [[1.0]], [[1.0]], Ts=0.1)
    g2 = StateSpace([[0.5]], [[1.0]], [[1.0]], Ts=0.2)
    for connect in (series, parallel, feedback):
        with pytest.raises(ModelError, match="different sample times Ts=0.1 and Ts=0.2"):
            connect(g1, g2)


def test_connecting_mismatched_sizes_is_refused():
    g12 = StateSpace(np.eye(2) * 0.5, np.ones((2, 1)), np.ones((2, 2)))
    g11 = StateSpace([[0.5]], [[1.0]], [[1.0]])
    with pytest.raises(ModelError, match="sys1 has 2 outputs but sys2 has 1 inputs"):
        series(g12, g11)
    with pytest.raises(ModelError, match="parallel: sys1 has 1 inputs/2 outputs"):
        parallel(g12, g11)
    with pytest.raises(ModelError, match="unity feedback needs as many outputs as inputs"):
        feedback(g12)
    with pytest.raises(ModelError, match="must be a plantwise StateSpace"):
        series(g11, "not a model")


def test_singular_similarity_transform_raises_numerical_error():
    g = StateSpace(**GOOD)
    with pytest.raises(NumericalError, match="singular"):
        g.similarity_transform([[1.0, 2.0], [2.0, 4.0]])
    with pytest.raises(ModelError, match=r"T has shape \(3, 3\)"):
        g.similarity_transform(np.eye(3))
    with pytest.raises(ModelError, match="timescale rescales continuous time only"):
        g.similarity_transform(np.eye(2), timescale=2.0)


@pytest.mark.parametrize(
    ("A", "Ts", "where"),
    [([[1.0, 0.0], [0.0, 0.5]], 1.0, "z = 1"), ([[0.0, 0.0], [0.0, -1.0]], None, "s = 0")],
)
def test_dc_gain_of_an_integrator_raises_stability_error(A, Ts, where):
    for make in (np.array, sp.csr_array):
        g = StateSpace(make(np.array(A)), np.ones((2, 1)), np.ones((1, 2)), Ts=Ts)
        with pytest.raises(StabilityError, match=f"pole at {where}.*infinite"):
            g.dcgain()


def test_algebraic_loop_in_feedback_raises():
    g = StateSpace([[0.5]], [[1.0]], [[1.0]], [[1.0]])
    with pytest.raises(AlgebraicLoopError, match="algebraic loop"):
        feedback(g, sign=1)


def test_frequency_on_a_pole_raises_numerical_error():
    integrator = StateSpace([[0.0]], [[1.0]], [[1.0]], Ts=None)
    with pytest.raises(NumericalError, match="omega = 0.0 rad/s is a pole"):
        integrator.freqresp([0.0, 1.0])
    with pytest.raises(DataError, match="omega contains NaN"):
        integrator.freqresp([np.nan])


def test_discretize_refuses_discrete_models_and_unknown_methods():
    with pytest.raises(ModelError, match="already discrete"):
        StateSpace(**GOOD).discretize(0.1)
    gc = StateSpace([[-1.0]], [[1.0]], [[1.0]], Ts=None)
    with pytest.raises(ModelError, match="method must be 'zoh', 'foh' or 'tustin'"):
        gc.discretize(0.1, method="euler")
    with pytest.raises(ModelError, match="positive"):
        gc.discretize(0.0)


def test_bad_response_arguments_are_refused():
    g = StateSpace(**GOOD)
    with pytest.raises(ModelError, match="n_samples must be >= 1"):
        g.step(0)
    with pytest.raises(ModelError, match="t is for continuous-time models"):
        g.step(t=np.arange(3.0))
    gc = StateSpace([[-1.0]], [[1.0]], [[1.0]], Ts=None)
    with pytest.raises(DataError, match="equal spacing"):
        gc.step(t=[0.0, 0.1, 0.3])
    with pytest.raises(DataError, match="must start at 0"):
        gc.impulse(t=[1.0, 2.0])
    with pytest.raises(ModelError, match="unit_area applies to discrete-time"):
        gc.impulse(unit_area=True)


def test_from_dict_refuses_foreign_or_incomplete_data():
    with pytest.raises(ModelError, match="kind='StateSpace'"):
        StateSpace.from_dict({"kind": "ARX"})
    data = StateSpace(**GOOD).to_dict()
    del data["C"]
    with pytest.raises(ModelError, match=r"lacks the fields \['C'\]"):
        StateSpace.from_dict(data)


def test_missing_python_control_gives_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "control", None)
    with pytest.raises(MissingDependencyError, match=r"pip install 'plantwise\[control\]'"):
        StateSpace(**GOOD).to_control()


def test_unspecified_time_bases_are_refused(ct):
    with pytest.raises(ModelError, match="unspecified time base"):
        StateSpace.from_control(ct.ss([[0.5]], [[1]], [[1]], [[0]], True))
    with pytest.raises(ModelError, match="unspecified sample time"):
        StateSpace.from_scipy(signal.dlti([1.0], [1.0, -0.5]))


# ---------------------------------------------------------------------- simulation
@PROPERTY
@given(g=systems(), n_samples=st.integers(1, 200), with_x0=st.booleans())
def test_simulation_matches_scipy_dlsim(g, n_samples, with_x0):
    rng = np.random.default_rng(n_samples)
    u = rng.standard_normal((n_samples, g.n_inputs))
    x0 = rng.standard_normal(g.n_states) if with_x0 else None
    y, x = g.simulate(u, x0, return_states=True)
    _, y_ref, x_ref = signal.dlsim(g.to_scipy(), u, x0=x0)
    assert y.shape == (n_samples, g.n_outputs) and x.shape == (n_samples, g.n_states)
    assert_close(y, y_ref)
    assert_close(x, x_ref)


@PROPERTY
@given(g=systems(), n_samples=st.integers(2, 200))
def test_simulation_matches_control_forced_response(ct, g, n_samples):
    u = np.random.default_rng(n_samples).standard_normal((n_samples, g.n_inputs))
    t = np.arange(n_samples) * g.Ts
    x0 = np.ones(g.n_states)
    ref = ct.forced_response(g.to_control(), t, u.T, X0=x0, return_states=True)
    y, x = g.simulate(u, x0, return_states=True)
    assert_close(y, np.asarray(ref.y).T)
    assert_close(x, np.asarray(ref.x).T)


@PROPERTY
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 30), m=st.integers(1, 4), p=st.integers(1, 4))
def test_sparse_kernel_matches_dense_kernel(seed, n, m, p):
    rng = np.random.default_rng(seed)
    gs = random_system(rng, n, m, p, sparse=True)
    gd = StateSpace(gs.A.toarray(), gs.B.toarray(), gs.C.toarray(), gs.D)
    u = rng.standard_normal((150, m))
    x0 = rng.standard_normal(n)
    ys, xs = gs.simulate(u, x0, return_states=True)
    yd, xd = gd.simulate(u, x0, return_states=True)
    assert_close(ys, yd)
    assert_close(xs, xd)


def test_simulation_accepts_1d_input_and_any_memory_layout_without_touching_it():
    rng = np.random.default_rng(3)
    g1 = random_system(rng, 4, 1, 2)
    u = rng.standard_normal(50)
    u_before = u.copy()
    assert_close(g1.simulate(u), g1.simulate(u[:, None]))
    np.testing.assert_array_equal(u, u_before)
    g3 = random_system(rng, 4, 3, 2)
    u3 = np.asfortranarray(rng.standard_normal((50, 3)))
    strided = np.repeat(u3, 2, axis=0)[::2]
    assert_close(g3.simulate(u3), g3.simulate(np.ascontiguousarray(u3)))
    assert_close(g3.simulate(strided), g3.simulate(np.ascontiguousarray(u3)))


def test_simulation_of_zero_samples_is_empty():
    y, x = StateSpace(**GOOD).simulate(np.zeros((0, 1)), return_states=True)
    assert y.shape == (0, 1) and x.shape == (0, 2)


def test_chunked_simulation_continues_from_the_documented_next_state():
    rng = np.random.default_rng(5)
    g = random_system(rng, 6, 2, 2)
    u = rng.standard_normal((100, 2))
    y_all = g.simulate(u)
    y1, x1 = g.simulate(u[:60], return_states=True)
    x_next = g.A @ x1[-1] + g.B @ u[59]
    y2 = g.simulate(u[60:], x0=x_next)
    assert_close(np.vstack([y1, y2]), y_all)


# ---------------------------------------------------------------------- frequency response
@PROPERTY
@given(
    g=systems() | systems(continuous=True),
    omega=st.lists(st.floats(0.0, 10.0), min_size=1, max_size=20),
)
def test_frequency_response_matches_control(ct, g, omega):
    w = np.asarray(omega)
    points = 1j * w if g.Ts is None else np.exp(1j * w * g.Ts)
    G = g.freqresp(w).response
    assert G.shape == (w.size, g.n_outputs, g.n_inputs)
    assert_close(G, control_time_axis_last(g.to_control()(points, squeeze=False)))


def test_large_sparse_model_frequency_response_matches_dense_schur_path():
    n = 320
    main = np.full(n, 0.5)
    off = np.full(n - 1, 0.2)
    A = sp.diags_array([off, main, off], offsets=[-1, 0, 1], format="csr")
    rng = np.random.default_rng(0)
    B, C = rng.standard_normal((n, 2)), rng.standard_normal((3, n))
    gs = StateSpace(A, B, C, Ts=0.1)
    gd = StateSpace(A.toarray(), B, C, Ts=0.1)
    w = np.linspace(0.0, np.pi / 0.1, 9)
    assert_close(gs.freqresp(w).response, gd.freqresp(w).response)


def test_scalar_frequency_gives_one_point():
    g = StateSpace(**GOOD)
    assert g.freqresp(0.3).response.shape == (1, 1, 1)


# ---------------------------------------------------------------------- poles, zeros
@PROPERTY
@given(g=systems() | systems(continuous=True))
def test_poles_match_control_and_stability_follows_them(ct, g):
    assert_same_roots(g.poles(), ct.poles(g.to_control()), rtol=1e-10)
    assert g.is_stable()


def test_stability_margin_is_distance_from_the_boundary():
    g = StateSpace([[0.95]], [[1.0]], [[1.0]])
    assert g.is_stable() and not g.is_stable(margin=0.1)
    gc = StateSpace([[-0.5]], [[1.0]], [[1.0]], Ts=None)
    assert gc.is_stable(margin=0.4) and not gc.is_stable(margin=0.6)
    assert not StateSpace([[1.0]], [[1.0]], [[1.0]]).is_stable()
    with pytest.raises(ModelError, match="margin must be < 1"):
        g.is_stable(margin=1.0)


def _control_zeros(ct, g):
    """python-control's zeros; through its own SciPy QZ path when there are more inputs than states:
    with slycot 0.7.1 installed (the test extra, as the H-inf reference), python-control 0.10.2
    calls AB08ND with an ldwork that slycot rejects then (SlycotParameterError: ldwork)."""
    if g.n_inputs <= g.n_states:
        return ct.zeros(g.to_control())
    with mock.patch.dict(sys.modules, {"slycot": None}):
        return ct.zeros(g.to_control())


def _well_conditioned_d(rng, m):
    U, _ = np.linalg.qr(rng.standard_normal((m, m)))
    V, _ = np.linalg.qr(rng.standard_normal((m, m)))
    return U @ np.diag(rng.uniform(0.5, 2.0, m)) @ V.T


@PROPERTY
@given(g=systems(square=True), seed=st.integers(0, 2**32 - 1))
def test_zeros_of_square_models_match_control_and_the_inverse_system(ct, g, seed):
    D = _well_conditioned_d(np.random.default_rng(seed), g.n_inputs)
    g = StateSpace(g.A, g.B, g.C, D, g.Ts)
    z = g.zeros()
    A_inverse = g.A - g.B @ np.linalg.solve(D, g.C)
    assert_same_roots(z, np.linalg.eigvals(A_inverse))
    z_control = _control_zeros(ct, g)
    assert_same_roots(z, z_control[np.abs(z_control) < 1e8])


@PROPERTY
@given(g=systems(square=True, n_min=2))
def test_zeros_without_feedthrough_match_controls_finite_zeros(ct, g):
    g = StateSpace(g.A, g.B, g.C, np.zeros_like(g.D), g.Ts)
    z = g.zeros()
    # python-control's slycot-free fallback keeps near-infinite pencil
    # eigenvalues (~1e16) as zeros; only its finite ones are comparable.
    z_control = _control_zeros(ct, g)
    assert_same_roots(z, z_control[np.abs(z_control) < 1e8], rtol=1e-7)
    if g.n_inputs == 1:
        cb = (g.C @ g.B).item()
        if abs(cb) > 1e-3:
            assert z.size == g.n_states - 1  # relative degree one


@PROPERTY
@given(g=systems(square=True), shape=st.sampled_from(["tall", "wide"]))
def test_non_square_models_keep_the_zeros_of_their_square_factor(g, shape):
    # A nearly singular D puts zeros near infinity, where the rank decisions
    # of any staircase algorithm (SLICOT's too) become guesses: keep D tame.
    rng = np.random.default_rng(g.n_states)
    g = StateSpace(g.A, g.B, g.C, _well_conditioned_d(rng, g.n_inputs), g.Ts)
    expected = g.zeros()
    if shape == "tall":
        K = rng.standard_normal((g.n_outputs + 2, g.n_outputs))
        h = series(g, StateSpace.static(K, Ts=g.Ts))
    else:
        K = rng.standard_normal((g.n_inputs, g.n_inputs + 2))
        h = series(StateSpace.static(K, Ts=g.Ts), g)
    assert (h.n_outputs == h.n_inputs) is False
    assert_same_roots(h.zeros(), expected, rtol=1e-7)


@PROPERTY
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 6), m=st.integers(1, 3), extra=st.integers(1, 2))
def test_generic_non_square_models_have_no_zeros(seed, n, m, extra):
    rng = np.random.default_rng(seed)
    assert random_system(rng, n, m, m + extra).zeros().size == 0
    assert random_system(rng, n, m + extra, m).zeros().size == 0


def test_zeros_include_decoupling_zeros_of_uncontrollable_modes():
    # mode 0.3 is not reachable from u: the system matrix loses rank at 0.3
    g = StateSpace([[0.5, 0.0], [0.0, 0.3]], [[1.0], [0.0]], [[1.0, 1.0]])
    assert_same_roots(g.zeros(), np.array([0.3]))


def test_every_computed_zero_makes_the_system_matrix_lose_rank():
    rng = np.random.default_rng(11)
    g = series(random_system(rng, 5, 2, 2), StateSpace.static(rng.standard_normal((3, 2))))
    S = lambda s: np.block([[g.A - s * np.eye(5), g.B], [g.C, g.D]])  # noqa: E731
    normal_rank = np.linalg.matrix_rank(S(0.123 + 0.456j))
    for z in g.zeros():
        assert np.linalg.matrix_rank(S(z), tol=1e-8 * np.linalg.norm(S(z))) < normal_rank


# ---------------------------------------------------------------------- steady state
@PROPERTY
@given(g=systems() | systems(continuous=True))
def test_dc_gain_matches_control_and_the_zero_frequency_response(ct, g):
    K = g.dcgain()
    assert_close(K, ct.dcgain(g.to_control()).reshape(g.n_outputs, g.n_inputs))
    assert_close(K, g.freqresp([0.0]).response[0].real)


def test_sparse_dc_gain_matches_dense():
    rng = np.random.default_rng(2)
    gs = random_system(rng, 12, 2, 3, sparse=True)
    gd = StateSpace(gs.A.toarray(), gs.B.toarray(), gs.C.toarray(), gs.D)
    assert_close(gs.dcgain(), gd.dcgain())


# ---------------------------------------------------------------------- step and impulse
@PROPERTY
@given(g=systems(), n_samples=st.integers(2, 60))
def test_discrete_step_matches_control_step_response(ct, g, n_samples):
    response = g.step(n_samples)
    t, y = response.t, response.y
    ref = ct.step_response(g.to_control(), T=t, squeeze=False)
    assert y.shape == (n_samples, g.n_outputs, g.n_inputs)
    assert_close(t, ref.time)
    assert_close(y, control_time_axis_last(ref.outputs))


@PROPERTY
@given(g=systems(), n_samples=st.integers(2, 40))
def test_discrete_impulse_is_markov_parameters_and_control_divides_by_ts(ct, g, n_samples):
    response = g.impulse(n_samples)
    t, h = response.t, response.y
    A, B, C, D = g.A, g.B, g.C, g.D
    markov = [D] + [C @ np.linalg.matrix_power(A, k - 1) @ B for k in range(1, n_samples)]
    assert_close(h, np.array(markov))
    ref = ct.impulse_response(g.to_control(), T=t, squeeze=False)
    assert_close(g.impulse(n_samples, unit_area=True).y, control_time_axis_last(ref.outputs))
    assert_close(h / g.Ts, control_time_axis_last(ref.outputs))


@PROPERTY
@given(g=systems(continuous=True), dt=st.sampled_from([0.01, 0.1, 0.5]), n_samples=st.integers(2, 80))
def test_continuous_step_and_impulse_match_control_on_a_grid(ct, g, dt, n_samples):
    t = np.arange(n_samples) * dt
    sys_c = g.to_control()
    y = g.step(t=t).y
    ref = ct.step_response(sys_c, T=t, squeeze=False)
    assert_close(y, control_time_axis_last(ref.outputs), rtol=1e-9)
    h = g.impulse(t=t).y
    with pytest.warns(UserWarning, match="direct feedthrough"):
        ref = ct.impulse_response(sys_c, T=t, squeeze=False)
    assert_close(h, control_time_axis_last(ref.outputs), rtol=1e-9)


def test_default_horizon_lets_the_slowest_mode_decay():
    g = StateSpace([[0.99]], [[0.01]], [[1.0]])
    response = g.step()
    t, y = response.t, response.y
    assert abs(y[-1, 0, 0] - 1.0) < 1e-3
    gc = StateSpace([[-0.2]], [[0.2]], [[1.0]], Ts=None)
    response = gc.step()
    t, y = response.t, response.y
    assert t.size == 1000 and abs(y[-1, 0, 0] - 1.0) < 1e-3


# ---------------------------------------------------------------------- discretization
@PROPERTY
@given(g=systems(continuous=True), Ts=st.floats(0.01, 2.0))
def test_zoh_discretization_matches_control_and_scipy(ct, g, Ts):
    gd = g.discretize(Ts)
    ref = ct.sample_system(g.to_control(), Ts, method="zoh")
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((g.A, g.B, g.C, g.D), Ts, method="zoh")
    for M, R1, R2 in ((gd.A, ref.A, Ad), (gd.B, ref.B, Bd), (gd.C, ref.C, Cd), (gd.D, ref.D, Dd)):
        assert_close(M, R1)
        assert_close(M, R2)
    assert gd.Ts == Ts and gd.input_names == g.input_names and gd.state_names == g.state_names


@pytest.mark.parametrize(("method", "scipy_method"), [("foh", "foh"), ("tustin", "bilinear")])
def test_foh_and_tustin_match_scipy(method, scipy_method):
    g = random_system(np.random.default_rng(7), 4, 2, 3, Ts=None)
    gd = g.discretize(0.2, method=method)
    ref = signal.cont2discrete((g.A, g.B, g.C, g.D), 0.2, method=scipy_method)
    for M, R in zip((gd.A, gd.B, gd.C, gd.D), ref[:4]):
        assert_close(M, R)


def test_sampled_step_response_equals_continuous_step_response_at_the_samples():
    g = random_system(np.random.default_rng(8), 3, 2, 2, Ts=None)
    response = g.step(t=np.arange(25) * 0.3)
    t, y_c = response.t, response.y
    y_d = g.discretize(0.3).step(25).y
    assert_close(y_d, y_c)


# ---------------------------------------------------------------------- similarity transform
@PROPERTY
@given(g=systems() | systems(continuous=True), inverse=st.booleans(), seed=st.integers(0, 2**32 - 1))
def test_similarity_transform_matches_control(ct, g, inverse, seed):
    T = np.random.default_rng(seed).standard_normal((g.n_states, g.n_states)) + 3 * np.eye(g.n_states)
    timescale = 1.0 if g.is_discrete else 2.0
    h = g.similarity_transform(T, timescale=timescale, inverse=inverse)
    ref = ct.similarity_transform(g.to_control(), T, timescale=timescale, inverse=inverse)
    for M, R in zip((h.A, h.B, h.C, h.D), (ref.A, ref.B, ref.C, ref.D)):
        assert_close(M, R, rtol=1e-9)


def test_similarity_transform_keeps_the_transfer_function():
    g = random_system(np.random.default_rng(9), 5, 2, 3)
    T = np.random.default_rng(10).standard_normal((5, 5)) + 2 * np.eye(5)
    w = np.linspace(0.0, np.pi, 11)
    for inverse in (False, True):
        h = g.similarity_transform(T, inverse=inverse)
        assert_close(h.freqresp(w).response, g.freqresp(w).response, rtol=1e-9)
    z = g.similarity_transform(T)
    assert_close(z.A, T @ g.A @ np.linalg.inv(T), rtol=1e-9)  # z = T x convention
    assert z.state_names == ("x0", "x1", "x2", "x3", "x4")


# ---------------------------------------------------------------------- conversions
@PROPERTY
@given(g=systems() | systems(continuous=True))
def test_round_trip_through_control_is_lossless(ct, g):
    named = g.with_names(
        input_names=[f"in{i}" for i in range(g.n_inputs)],
        state_names=[f"s{i}" for i in range(g.n_states)],
        name="unit",
    )
    for model in (g, named):
        sys_c = model.to_control()
        assert sys_c.dt == (0 if model.Ts is None else model.Ts)
        back = StateSpace.from_control(sys_c)
        for M, R in zip((back.A, back.B, back.C, back.D), (model.A, model.B, model.C, model.D)):
            np.testing.assert_array_equal(M, R)
        assert back.Ts == model.Ts and back.name == model.name
        assert (back.input_names, back.output_names, back.state_names) == (
            model.input_names, model.output_names, model.state_names
        )


@PROPERTY
@given(g=systems() | systems(continuous=True))
def test_round_trip_through_scipy_is_lossless(g):
    sys_s = g.to_scipy()
    assert isinstance(sys_s, signal.dlti if g.is_discrete else signal.lti)
    back = StateSpace.from_scipy(sys_s)
    for M, R in zip((back.A, back.B, back.C, back.D), (g.A, g.B, g.C, g.D)):
        np.testing.assert_array_equal(M, R)
    assert back.Ts == g.Ts


def test_from_control_and_scipy_accept_transfer_functions(ct):
    g = StateSpace.from_control(ct.tf([1.0], [1.0, -0.5], 0.1))
    assert g.Ts == 0.1
    assert_same_roots(g.poles(), np.array([0.5 + 0j]))
    h = StateSpace.from_scipy(signal.lti([1.0], [1.0, 2.0]), name="lag")
    assert h.Ts is None and h.name == "lag"
    assert_close(h.dcgain(), [[0.5]])


@pytest.mark.parametrize("sparse", [False, True])
def test_dict_round_trip_through_json_is_exact(sparse):
    g = random_system(np.random.default_rng(4), 6, 2, 3, Ts=0.25, sparse=sparse)
    g = g.with_names(output_names=["T", "p", "F"], name="reactor")
    back = StateSpace.from_dict(json.loads(json.dumps(g.to_dict())))
    assert back.is_sparse == sparse
    dense = lambda M: M.toarray() if sp.issparse(M) else M  # noqa: E731
    for M, R in zip((back.A, back.B, back.C, back.D), (g.A, g.B, g.C, g.D)):
        np.testing.assert_array_equal(dense(M), dense(R))
    assert (back.Ts, back.name, back.output_names) == (0.25, "reactor", ("T", "p", "F"))
    static = StateSpace.static(np.ones((2, 3)), Ts=None)
    again = StateSpace.from_dict(json.loads(json.dumps(static.to_dict())))
    assert (again.n_states, again.n_inputs, again.n_outputs, again.Ts) == (0, 3, 2, None)


# ---------------------------------------------------------------------- interconnection
@st.composite
def pairs(draw, kind):
    continuous = draw(st.booleans())
    Ts = None if continuous else 0.5
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n1, n2 = draw(st.integers(0, 6)), draw(st.integers(1, 6))
    m, p = draw(st.integers(1, 3)), draw(st.integers(1, 3))
    if kind == "series":
        q = draw(st.integers(1, 3))
        return random_system(rng, n1, m, p, Ts), random_system(rng, n2, p, q, Ts)
    if kind == "parallel":
        return random_system(rng, n1, m, p, Ts), random_system(rng, n2, m, p, Ts)
    g1 = random_system(rng, n2, m, p, Ts)
    g2 = random_system(rng, n1, p, m, Ts)
    # keep I - sign D2 D1 well away from singular
    g2 = StateSpace(g2.A, g2.B, g2.C, 0.2 * g2.D, Ts)
    return g1, g2


def assert_same_matrices(model, ref):
    for M, R in zip((model.A, model.B, model.C, model.D), (ref.A, ref.B, ref.C, ref.D)):
        M = M.toarray() if sp.issparse(M) else M
        assert M.shape == np.asarray(R).shape
        assert_close(M, R)


@PROPERTY
@given(pair=pairs("series"))
def test_series_matches_control(ct, pair):
    g1, g2 = pair
    assert_same_matrices(series(g1, g2), ct.series(g1.to_control(), g2.to_control()))
    assert_same_matrices(g2 * g1, ct.series(g1.to_control(), g2.to_control()))
    assert_same_matrices(g1.series(g2), series(g1, g2))


@PROPERTY
@given(pair=pairs("parallel"))
def test_parallel_and_difference_match_control(ct, pair):
    g1, g2 = pair
    c1, c2 = g1.to_control(), g2.to_control()
    assert_same_matrices(parallel(g1, g2), ct.parallel(c1, c2))
    assert_same_matrices(g1 + g2, c1 + c2)
    assert_same_matrices(g1 - g2, c1 - c2)
    assert_same_matrices(-g1, -c1)


@PROPERTY
@given(pair=pairs("feedback"), sign=st.sampled_from([-1, 1, -0.5]))
def test_feedback_matches_control(ct, pair, sign):
    g1, g2 = pair
    assert_same_matrices(feedback(g1, g2, sign), ct.feedback(g1.to_control(), g2.to_control(), sign))
    assert_same_matrices(g1.feedback(g2, sign), feedback(g1, g2, sign))


def test_unity_and_gain_feedback_match_control(ct):
    g = random_system(np.random.default_rng(12), 4, 2, 2)
    assert_same_matrices(feedback(g), ct.feedback(g.to_control(), np.eye(2)))
    assert_same_matrices(feedback(g, 0.5), ct.feedback(g.to_control(), 0.5 * np.eye(2)))
    K = np.array([[1.0, 0.0], [0.5, 2.0]])
    assert_same_matrices(feedback(g, K, sign=1), ct.feedback(g.to_control(), K, sign=1))


def test_gains_in_operators_match_control(ct):
    g = random_system(np.random.default_rng(13), 3, 2, 3)
    c = g.to_control()
    assert_same_matrices(2.0 * g, 2.0 * c)
    assert_same_matrices(g * 2.0, c * 2.0)
    K = np.arange(6.0).reshape(2, 3)
    assert_same_matrices(g * K, c * K)
    assert_same_matrices(np.ones((4, 3)) * g, ct.series(c, ct.ss([], [], [], np.ones((4, 3)), c.dt)))
    assert_same_matrices(g + 1.0, c + 1.0)
    assert_same_matrices(1.0 - g, 1.0 - c)


def test_interconnection_names_follow_the_signal_flow():
    g1 = StateSpace([[0.5]], [[1.0]], [[1.0]], input_names=["F"], output_names=["T"], name="heater")
    g2 = StateSpace([[0.2]], [[1.0]], [[1.0]], input_names=["T"], output_names=["p"], name="vessel")
    s = series(g1, g2)
    assert s.input_names == ("F",) and s.output_names == ("p",)
    assert s.state_names == ("heater.x0", "vessel.x0")
    assert parallel(g1, g1.with_names(name=None)).state_names == ("heater.x0", "sys2.x0")
    assert feedback(g1).state_names == ("x0",) and feedback(g1).output_names == ("T",)
    distinct = g2.with_names(state_names=["level"])
    assert series(g1, distinct).state_names == ("x0", "level")
    assert series(g1, g1).state_names == ("x0", "x1")  # same model twice: fall back to defaults


def test_static_gain_adopts_the_sample_time_of_the_dynamic_model():
    g = StateSpace([[-1.0]], [[1.0]], [[1.0]], Ts=None)
    k = StateSpace.static([[2.0]], Ts=0.1)
    assert series(g, k).Ts is None and series(k, g).Ts is None
    assert (3.0 * g).Ts is None


@pytest.mark.parametrize("connect", [series, parallel, feedback])
def test_sparse_interconnection_is_sparse_and_matches_dense(connect):
    rng = np.random.default_rng(14)
    gs = random_system(rng, 8, 2, 2, sparse=True)
    gd = StateSpace(gs.A.toarray(), gs.B.toarray(), gs.C.toarray(), gs.D)
    other = random_system(rng, 3, 2, 2)
    other = StateSpace(other.A, other.B, other.C, 0.2 * other.D)
    result = connect(gs, other)
    assert result.is_sparse
    assert_same_matrices(result, connect(gd, other))
    assert_close(result.simulate(np.ones((20, 2))), connect(gd, other).simulate(np.ones((20, 2))))
