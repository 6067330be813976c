"""Subspace identification: oracles (textbook projections, the true system), paths, bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import linalg

from plantwise.data import IOData
from plantwise.errors import ExcitationError, InsufficientDataError, ModelError, PlantwiseWarning
from plantwise.identify import SubspaceEstimate, cva, moesp, n4sid, subspace_id
from plantwise.linalg import Execution
from plantwise.linalg.hankel import block_hankel
from plantwise.models import StateSpace, nrmse_fit

WEIGHTINGS = ["moesp", "n4sid", "cva"]
METHODS = ["hankel", "gram", "tsqr"]


def _system(seed: int, n: int = 4, m: int = 2, l: int = 2, poles=None) -> StateSpace:
    rng = np.random.default_rng(seed)
    poles = np.linspace(0.3, 0.9, n) if poles is None else np.asarray(poles)
    V = rng.standard_normal((n, n))
    A = V @ np.diag(poles) @ np.linalg.inv(V)
    return StateSpace(A, rng.standard_normal((n, m)), rng.standard_normal((l, n)), 0.3 * rng.standard_normal((l, m)))


def _innovations_data(sys: StateSpace, N: int, seed: int, noise: float = 0.3, K=None) -> IOData:
    rng = np.random.default_rng(seed)
    l = sys.n_outputs
    K = 0.2 * rng.standard_normal((sys.n_states, l)) if K is None else K
    u = rng.standard_normal((N, sys.n_inputs))
    e = noise * rng.standard_normal((N, l))
    inn = StateSpace(sys.A, np.hstack([sys.B, K]), sys.C, np.hstack([sys.D, np.eye(l)]))
    return IOData(inn.simulate(np.hstack([u, e])), u)


def _textbook_singular_values(data: IOData, i: int, weighting: str) -> np.ndarray:
    """Van Overschee & De Moor's weighted oblique projection on explicit Hankel matrices."""
    m, l = data.n_inputs, data.n_outputs
    U = block_hankel(data.u, 2 * i)
    Y = block_hankel(data.y, 2 * i)
    j = U.shape[1]
    Up, Uf, Yp, Yf = U[: m * i], U[m * i :], Y[: l * i], Y[l * i :]
    Wp = np.vstack([Up, Yp])
    perp = np.eye(j) - Uf.T @ np.linalg.solve(Uf @ Uf.T, Uf)
    O = Yf @ perp @ Wp.T @ np.linalg.pinv(Wp @ perp @ Wp.T) @ Wp
    if weighting == "n4sid":
        weighted = O
    elif weighting == "moesp":
        weighted = O @ perp
    else:
        w, V = np.linalg.eigh(Yf @ perp @ Yf.T)
        weighted = (V / np.sqrt(w)) @ V.T @ O @ perp
    return linalg.svdvals(weighted) / (1.0 if weighting == "cva" else np.sqrt(j))


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_singular_values_equal_the_textbook_projection_on_explicit_hankel_matrices(weighting):
    data = _innovations_data(_system(0), 400, 1)
    fit = subspace_id(data, order=4, horizon=5, weighting=weighting, method="hankel")
    expected = _textbook_singular_values(data, 5, weighting)
    np.testing.assert_allclose(fit.singular_values, expected[: fit.singular_values.size], rtol=1e-8)


@pytest.mark.parametrize("weighting", ["moesp", "n4sid"])
@pytest.mark.parametrize("method", METHODS)
def test_noise_free_data_recover_the_true_system(weighting, method):
    sys = _system(2, n=3, m=2, l=2)
    u = np.random.default_rng(3).standard_normal((600, 2))
    data = IOData(sys.simulate(u), u)
    if method == "gram":
        # Noise-free data make the Gram singular: the Cholesky fails and TSQR takes over.
        with pytest.warns(PlantwiseWarning, match="falling back to the streaming TSQR"):
            fit = subspace_id(data, order=3, horizon=4, weighting=weighting, method=method, stochastic=False)
    else:
        fit = subspace_id(data, order=3, horizon=4, weighting=weighting, method=method, stochastic=False)
    np.testing.assert_allclose(np.sort_complex(fit.model.poles()), np.sort_complex(sys.poles()), rtol=1e-8)
    omega = np.array([0.0, 0.3, 1.0, 3.0])
    np.testing.assert_allclose(fit.model.freqresp(omega).response, sys.freqresp(omega).response, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("weighting", WEIGHTINGS)
@pytest.mark.parametrize("method", ["gram", "tsqr"])
def test_parsimonious_paths_equal_the_reference_hankel_implementation(weighting, method):
    data = IOData.merge(_innovations_data(_system(4, n=3, m=2, l=3), 500, 5),
                        _innovations_data(_system(4, n=3, m=2, l=3), 350, 6))
    ref = subspace_id(data, order=3, horizon=4, weighting=weighting, method="hankel")
    fit = subspace_id(data, order=3, horizon=4, weighting=weighting, method=method, execution=Execution(chunk_size=97))
    np.testing.assert_allclose(fit.singular_values, ref.singular_values, rtol=1e-8)
    np.testing.assert_allclose(np.sort_complex(fit.model.poles()), np.sort_complex(ref.model.poles()), rtol=1e-8)
    omega = np.linspace(0, np.pi, 7)
    np.testing.assert_allclose(fit.model.freqresp(omega).response, ref.model.freqresp(omega).response,
                               rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(fit.noise_covariance, ref.noise_covariance, rtol=1e-7)


@settings(max_examples=15, deadline=None)
@given(chunk=st.integers(3, 400), weighting=st.sampled_from(WEIGHTINGS), method=st.sampled_from(["gram", "tsqr"]))
def test_any_chunk_size_gives_the_reference_result(chunk, weighting, method):
    data = _innovations_data(_system(28, n=2, m=1, l=2), 420, 29)
    ref = subspace_id(data, order=2, horizon=3, weighting=weighting, method="hankel", input_estimate="moesp")
    fit = subspace_id(data, order=2, horizon=3, weighting=weighting, method=method,
                      execution=Execution(chunk_size=chunk), input_estimate="moesp")
    np.testing.assert_allclose(fit.singular_values, ref.singular_values, rtol=1e-8)
    omega = np.linspace(0, np.pi, 5)
    np.testing.assert_allclose(fit.model.freqresp(omega).response, ref.model.freqresp(omega).response,
                               rtol=1e-8, atol=1e-10)


def test_input_regression_rescues_the_cd_player_arm_where_small_factors_fail():
    # Real data (DaISy CD player arm): A, C are fine but the small-factor B, D are not.
    daisy = pytest.importorskip("plantwise.data.daisy")
    try:
        data = daisy.load_daisy("CD_player_arm").detrend("constant")
    except Exception as exc:  # the shared data folder is not on every machine
        pytest.skip(f"DaISy data not available: {exc}")
    est, val = data.split(2 / 3)
    fits = {}
    for how in ("moesp", "regression"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PlantwiseWarning)
            model = moesp(est, order=8, horizon=10, input_estimate=how, stochastic=False).model
        y = model.simulate(val.u)
        fits[how] = np.mean([nrmse_fit(val.y[:, k], y[:, k]) for k in range(val.n_outputs)])
    assert fits["regression"] > 60 and fits["moesp"] < 0, fits


def test_eigenvalues_converge_to_the_true_ones_as_n_grows():
    true_poles = np.array([0.95, 0.9, 0.8, 0.7, 0.5, 0.3])
    sys = _system(7, n=6, m=3, l=3, poles=true_poles)
    errors = {}
    for N in (10**4, 10**5):
        fit = moesp(_innovations_data(sys, N, 8), order=6, horizon=10)
        est = np.sort(np.abs(fit.model.poles()))
        errors[N] = np.max(np.abs(est - np.sort(true_poles)))
    assert errors[10**5] < 0.02, errors
    assert errors[10**5] < errors[10**4] / 2, errors


def test_innovation_covariance_and_kalman_predictor_are_consistent():
    sys = _system(9, n=3, m=1, l=2)
    # A - K C must be stable for e to be the innovations (minimum-phase noise model).
    K = 0.3 * np.asarray(linalg.lstsq(np.asarray(sys.C), np.eye(2))[0]) @ np.diag([1.0, 0.5])
    assert np.max(np.abs(np.linalg.eigvals(np.asarray(sys.A) - K @ np.asarray(sys.C)))) < 1
    data = _innovations_data(sys, 50_000, 10, noise=0.5, K=K)
    fit = n4sid(data, order=3, horizon=8)
    np.testing.assert_allclose(fit.noise_covariance, 0.25 * np.eye(2), atol=0.02)
    residual = data.y - fit.predict(data, horizon=1)
    np.testing.assert_allclose(np.cov(residual[100:], rowvar=False), 0.25 * np.eye(2), atol=0.02)


def test_order_is_chosen_from_the_canonical_correlations_when_not_given():
    sys = _system(11, n=4, m=2, l=2)
    data = _innovations_data(sys, 20_000, 12)
    for f in (moesp, n4sid, cva):
        assert f(data, horizon=8).order == 4


def test_stable_option_gives_a_stable_model_and_unstable_estimates_warn():
    sys = _system(13, n=2, m=1, l=1, poles=[0.999, 0.5])
    data = _innovations_data(sys, 300, 14, noise=2.0)
    fit = moesp(data, order=2, horizon=10, stable=True)
    assert np.max(np.abs(fit.model.poles())) < 1.0
    unstable = StateSpace([[1.02]], [[1.0]], [[1.0]])
    u = np.random.default_rng(15).standard_normal((200, 1))
    with pytest.warns(PlantwiseWarning, match="unstable"):
        moesp(IOData(unstable.simulate(u), u), order=1, horizon=3, method="hankel", stochastic=False)


def test_estimate_carries_provenance_and_the_singular_values_in_its_diagnostics():
    data = _innovations_data(_system(16), 500, 17)
    fit = cva(data, order=4, horizon=5)
    assert isinstance(fit, SubspaceEstimate)
    prov = fit.model.provenance
    assert prov is fit.provenance
    assert prov.method == "cva" and prov.options["horizon"] == 5 and prov.options["order"] == 4
    assert prov.data_fingerprint == data.fingerprint()
    assert fit.singular_values is fit.diagnostics["singular_values"] and fit.order == 4 and fit.horizon == 5
    assert fit.weighting == "cva" and fit.compression == "gram"


def test_innovations_form_simulates_the_data_generating_structure():
    fit = moesp(_innovations_data(_system(18), 2000, 19), order=4, horizon=6)
    inn = fit.innovations_form()
    assert inn.n_inputs == 4 and inn.input_names[-1] == "e@y1"


def test_cva_on_noise_free_data_truncates_its_weight_with_a_warning_and_recovers_the_system():
    # Y_f Pi_perp Y_f^T has rank n without noise: the weight is a pseudo-inverse on that range.
    sys = _system(2, n=3, m=2, l=2)
    u = np.random.default_rng(3).standard_normal((600, 2))
    with pytest.warns(PlantwiseWarning, match="collinear once the future inputs are removed"):
        fit = cva(IOData(sys.simulate(u), u), order=3, horizon=4, method="hankel", stochastic=False)
    np.testing.assert_allclose(np.sort_complex(fit.model.poles()), np.sort_complex(sys.poles()), rtol=1e-7)


# ---------------------------------------------------------------- bad input
def test_horizon_too_long_for_the_data_is_reported():
    data = _innovations_data(_system(20), 60, 21)
    with pytest.raises(InsufficientDataError, match="shorten the horizon"):
        moesp(data, order=2, horizon=10, method="hankel")


def test_order_above_outputs_times_horizon_is_rejected():
    data = _innovations_data(_system(22), 500, 23)
    with pytest.raises(ModelError, match="below l \\* horizon = 6"):
        moesp(data, order=6, horizon=3, method="hankel")


def test_non_persistently_exciting_input_is_reported():
    sys = _system(24, n=2, m=2, l=1)
    u = np.random.default_rng(25).standard_normal((400, 1)) @ np.ones((1, 2))  # two identical inputs
    data = IOData(sys.simulate(u) + 0.01, u)
    with pytest.raises(ExcitationError, match="persistently exciting"):
        moesp(data, order=2, horizon=4, method="hankel")


@pytest.mark.parametrize(("kwargs", "fragment"), [
    ({"weighting": "pem"}, "weighting must be one of"),
    ({"method": "svd"}, "method must be one of"),
    ({"horizon": 0}, "horizon must be >= 1"),
])
def test_unknown_options_are_rejected(kwargs, fragment):
    data = _innovations_data(_system(26), 300, 27)
    with pytest.raises(ModelError, match=fragment):
        subspace_id(data, order=2, **kwargs)


def test_parquet_source_gives_the_in_memory_result_with_its_channel_names(tmp_path):
    import pandas as pd

    from plantwise.data import ParquetSource

    data = _innovations_data(_system(32, n=3, m=2, l=2), 3000, 33)
    frame = pd.DataFrame(np.hstack([data.u, data.y]), columns=["valve", "fuel", "flow", "level"])
    frame.to_parquet(tmp_path / "plant.parquet")
    source = ParquetSource(tmp_path / "plant.parquet", inputs=["valve", "fuel"], outputs=["flow", "level"],
                           batch_size=700)
    from_file = moesp(source, order=3, horizon=5, input_estimate="moesp")
    in_memory = moesp(data, order=3, horizon=5, input_estimate="moesp")
    np.testing.assert_allclose(from_file.singular_values, in_memory.singular_values, rtol=1e-10)
    assert from_file.model.input_names == ("valve", "fuel") and from_file.model.output_names == ("flow", "level")


def test_input_covariance_given_a_c_k_has_the_monte_carlo_coverage():
    from scipy import stats

    from plantwise.identify import input_regression

    sys = _system(34, n=2, m=2, l=2, poles=[0.8, 0.5])
    K = 0.3 * np.asarray(linalg.lstsq(np.asarray(sys.C), np.eye(2))[0])
    truth = np.concatenate([np.asarray(sys.B).T.ravel(), np.asarray(sys.D).T.ravel()])
    runs, inside, estimates, covariances = 200, 0, [], []
    for run in range(runs):
        data = _innovations_data(sys, 400, 1000 + run, noise=0.5, K=K)
        est = input_regression(data, sys.A, sys.C, K=K)
        theta = np.concatenate([est.B.T.ravel(), est.D.T.ravel()])
        err = theta - truth
        inside += err @ np.linalg.solve(est.covariance, err) <= stats.chi2.ppf(0.99, truth.size)
        estimates.append(theta)
        covariances.append(est.covariance)
    lo, hi = stats.binom.ppf(0.0005, runs, 0.99), stats.binom.isf(0.0005, runs, 0.99)
    assert lo <= inside <= hi, (inside, lo, hi)
    ratio = np.trace(np.linalg.solve(np.mean(covariances, axis=0), np.cov(np.array(estimates), rowvar=False)))
    assert abs(ratio / truth.size - 1) < 0.15, ratio / truth.size


def test_the_observability_estimate_is_in_the_basis_of_the_returned_model():
    rng = np.random.default_rng(7)
    A = np.array([[0.7, 0.2], [-0.2, 0.6]])
    g = StateSpace(A, [[1.0], [0.5]], [[1.0, 0.0], [0.3, 1.0]], np.zeros((2, 1)), Ts=1.0)
    u = rng.standard_normal((2000, 1))
    result = moesp(IOData(g.simulate(u) + 0.01 * rng.standard_normal((2000, 2)), u), 2, horizon=8)
    Gamma = result.observability
    assert Gamma.shape == (16, 2)
    np.testing.assert_allclose(Gamma[:2], np.asarray(result.model.C), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Gamma[:-2] @ np.asarray(result.model.A), Gamma[2:], atol=0.05 * np.abs(Gamma).max())


def test_loss_and_fit_are_those_of_the_one_step_kalman_predictor():
    data = _innovations_data(_system(36, n=2, m=1, l=2), 1500, 37)
    fit = moesp(data, order=2, horizon=6)
    m = fit.model
    A, B, C, D, K = (np.asarray(M) for M in (m.A, m.B, m.C, m.D, fit.K))
    x, errors = np.zeros(2), []
    for u, y in zip(data.u, data.y):  # the predictor written out sample by sample
        errors.append(y - C @ x - D @ u)
        x = A @ x + B @ u + K @ errors[-1]
    E = np.array(errors)
    assert fit.provenance.n_samples == 1500
    assert fit.provenance.loss == pytest.approx(np.linalg.det(E.T @ E / 1500), rel=1e-9)
    fits = [nrmse_fit(data.y[:, k], data.y[:, k] - E[:, k]) for k in range(2)]
    assert fit.provenance.fit_percent == pytest.approx(np.mean(fits), rel=1e-9)


def _explicit_block_row_residuals(data: IOData, fit) -> np.ndarray:
    """Y_i - C X_i - D U_i on explicit Hankel matrices, X_i = Gamma^+ O_i (Van Overschee & De Moor, Sec. 4.3)."""
    i = fit.horizon
    u, y = data.u, data.y
    U, Y = block_hankel(u, 2 * i), block_hankel(y, 2 * i)
    m, l = u.shape[1], y.shape[1]
    Up, Uf, Yp, Yf = U[: i * m], U[i * m:], Y[: i * l], Y[i * l:]
    Wp = np.vstack([Up, Yp])
    proj = np.eye(Uf.shape[1]) - Uf.T @ np.linalg.pinv(Uf @ Uf.T) @ Uf
    O = (Yf @ proj) @ np.linalg.pinv(Wp @ proj) @ Wp
    X = np.linalg.pinv(fit.observability) @ O
    m_ = fit.model
    return Yf[:l] - np.asarray(m_.C) @ X - np.asarray(m_.D) @ Uf[:m]


def test_a_chunk_source_reports_the_block_row_residuals_of_its_one_pass():
    from plantwise.data.sources import as_chunk_source

    data = _innovations_data(_system(38, n=2, m=1, l=2), 900, 39)
    streamed = moesp(as_chunk_source(data, chunk_size=64), order=2, horizon=4)
    E = _explicit_block_row_residuals(data, streamed)
    j = E.shape[1]
    assert streamed.provenance.n_samples == j == 900 - 2 * 4 + 1
    assert streamed.provenance.loss == pytest.approx(np.linalg.det(E @ E.T / j), rel=1e-6)
    Yi = block_hankel(data.y, 8)[8:10]
    fits = 100 * (1 - np.linalg.norm(E, axis=1) / np.linalg.norm(Yi, axis=1))
    assert streamed.provenance.fit_percent == pytest.approx(np.mean(fits), rel=1e-6)
    # both estimate the innovation covariance: close to the in-memory predictor's loss
    in_memory = moesp(data, order=2, horizon=4, input_estimate="moesp")
    assert streamed.provenance.loss == pytest.approx(in_memory.provenance.loss, rel=0.15)


def test_input_covariance_is_named_by_states_inputs_and_outputs():
    data = _innovations_data(_system(41, n=2, m=1, l=2), 800, 42)
    fit = moesp(data, order=2, horizon=5)
    assert fit.covariance.names == ("B[x0,u0]", "B[x1,u0]", "D[y0,u0]", "D[y1,u0]")
    assert fit.covariance.matrix.shape == (4, 4)
    assert moesp(data, order=2, horizon=5, input_estimate="moesp").covariance is None
