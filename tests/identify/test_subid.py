"""The robust combined algorithm (subid) and the book's relative error."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from plantwise.data import IOData
from plantwise.data.daisy import BOOK_RESULTS, load_daisy
from plantwise.errors import DataError, ExcitationError, FileFormatError, ModelError, PlantwiseWarning
from plantwise.identify import moesp, relative_error, subid
from plantwise.linalg import Execution
from plantwise.models import StateSpace

def _system(seed: int, n: int = 3, m: int = 2, l: int = 2) -> StateSpace:
    rng = np.random.default_rng(seed)
    V = rng.standard_normal((n, n))
    A = V @ np.diag(np.linspace(0.3, 0.85, n)) @ np.linalg.inv(V)
    return StateSpace(A, rng.standard_normal((n, m)), rng.standard_normal((l, n)), 0.3 * rng.standard_normal((l, m)))


def _noisy(sys: StateSpace, N: int, seed: int) -> IOData:
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((N, sys.n_inputs))
    K = 0.2 * rng.standard_normal((sys.n_states, sys.n_outputs))
    e = 0.3 * rng.standard_normal((N, sys.n_outputs))
    inn = StateSpace(sys.A, np.hstack([sys.B, K]), sys.C, np.hstack([sys.D, np.eye(sys.n_outputs)]))
    return IOData(inn.simulate(np.hstack([u, e])), u)


@pytest.mark.parametrize("name", sorted(BOOK_RESULTS))
def test_subid_reproduces_the_books_published_errors_within_half_a_point(name):
    try:
        data = load_daisy(name)
    except FileFormatError as exc:
        pytest.skip(f"the shared data are not on this machine ({exc})")
    book = BOOK_RESULTS[name]
    if book.detrend:
        data = data.detrend("constant")
    n_id = book.identification
    fit = subid(data[:n_id], book.order, horizon=book.horizon)
    parts = [(0, n_id), (n_id, data.n_samples)]
    errors = [relative_error(fit.model, data, K=fit.noise.K, scored=p).mean() for p in parts]
    errors += [relative_error(fit.model, data, scored=p).mean() for p in parts]
    np.testing.assert_allclose(errors, book.errors, atol=0.5)


@pytest.mark.parametrize("method", ["gram", "tsqr"])
def test_subid_on_the_one_pass_factor_equals_the_explicit_hankel_implementation(method):
    data = IOData.merge(_noisy(_system(1), 500, 2), _noisy(_system(1), 400, 3))
    ref = subid(data, 3, horizon=5, method="hankel")
    fit = subid(data, 3, horizon=5, method=method, execution=Execution(chunk_size=83))
    omega = np.linspace(0, np.pi, 6)
    np.testing.assert_allclose(fit.model.freqresp(omega).response, ref.model.freqresp(omega).response,
                               rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(fit.noise.K, ref.noise.K, rtol=1e-6, atol=1e-9)


def test_subid_recovers_a_noise_free_system_exactly():
    sys = _system(4)
    u = np.random.default_rng(5).standard_normal((700, 2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlantwiseWarning)  # the Gram of noise-free data is singular
        fit = subid(IOData(sys.simulate(u), u), 3, horizon=4, stochastic=False)
    np.testing.assert_allclose(np.sort_complex(fit.model.poles()), np.sort_complex(sys.poles()), rtol=1e-7)
    omega = np.array([0.0, 0.4, 2.0])
    np.testing.assert_allclose(fit.model.freqresp(omega).response, sys.freqresp(omega).response,
                               rtol=1e-6, atol=1e-9)


def test_subid_gives_a_model_with_a_warning_where_moesp_refuses_collinear_inputs():
    sys = _system(6)
    rng = np.random.default_rng(7)
    u = rng.standard_normal((800, 1)) @ np.array([[1.0, 2.0]])  # the second input is twice the first
    data = IOData(sys.simulate(u) + 0.01 * rng.standard_normal((800, 2)), u)
    with pytest.raises(ExcitationError), warnings.catch_warnings():
        warnings.simplefilter("ignore", PlantwiseWarning)  # the Gram is singular: TSQR takes over
        moesp(data, 3, horizon=5)
    with pytest.warns(PlantwiseWarning) as caught:
        fit = subid(data, 3, horizon=5)
    assert any("input rows have numerical rank" in str(w.message) for w in caught)
    # Only the response to the excited direction is identifiable, and it is found.
    error = relative_error(fit.model, data, x0_samples=0)
    assert np.all(error < 5.0), error


def test_subid_refuses_zero_inputs_and_the_stable_option():
    y = np.random.default_rng(8).standard_normal((300, 1))
    with pytest.raises(ExcitationError, match="inputs are zero"), warnings.catch_warnings():
        warnings.simplefilter("ignore", PlantwiseWarning)
        subid(IOData(y, np.zeros((300, 1)), allow_constant=True), 1, horizon=3, method="hankel")
    with pytest.raises(ModelError, match="stable=True"):
        subid(_noisy(_system(9), 300, 10), 2, horizon=3, stable=True)


def test_relative_error_equals_the_dense_formula_with_a_least_squares_initial_state():
    sys = _system(11)
    rng = np.random.default_rng(12)
    u = rng.standard_normal((200, 2))
    x0 = np.array([1.0, -2.0, 0.5])
    y = sys.simulate(u, x0=x0) + 0.05 * rng.standard_normal((200, 2))
    model = StateSpace(np.asarray(sys.A) * 0.98, sys.B, sys.C, sys.D, Ts=1.0)
    A, B, C, D = (np.asarray(M) for M in (model.A, model.B, model.C, model.D))
    N0 = 9
    O = np.vstack([C @ np.linalg.matrix_power(A, k) for k in range(N0)])
    x_ls = np.linalg.lstsq(O, (y[:N0] - model.simulate(u[:N0])).reshape(-1), rcond=None)[0]
    y_hat = model.simulate(u, x0=x_ls)
    expected = 100 * np.sqrt(np.sum((y[50:] - y_hat[50:]) ** 2, axis=0) / np.sum(y**2, axis=0))
    got = relative_error(model, IOData(y, u), scored=(50, 200))
    np.testing.assert_allclose(got, np.minimum(expected, 100), rtol=1e-9)
    # The parts add up in squares to the whole.
    head = relative_error(model, IOData(y, u), scored=(0, 50))
    whole = relative_error(model, IOData(y, u))
    np.testing.assert_allclose(head**2 + got**2, whole**2, rtol=1e-9)


def test_relative_error_rejects_bad_arguments():
    sys = StateSpace([[0.5]], [[1.0]], [[1.0]], Ts=1.0)
    rng = np.random.default_rng(13)
    data = IOData(rng.standard_normal((20, 1)), rng.standard_normal((20, 1)))
    with pytest.raises(DataError, match="scored part"):
        relative_error(sys, data, scored=(10, 30))
    with pytest.raises(ModelError, match="K must have shape"):
        relative_error(sys, data, K=np.ones((2, 1)))
    with pytest.raises(DataError, match="inputs"):
        relative_error(sys, IOData(rng.standard_normal((20, 1)), rng.standard_normal((20, 2))))
