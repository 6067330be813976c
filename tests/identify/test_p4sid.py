"""P4SID: oracles (the explicit stacked regression, Gaussian algebra, the true system), priors, bad input.

The reference for the posterior is the multi-step predictor regression written out row by row
on the raw samples, Y_f = L_w W_p + H_f U_f + E (Trnka & Havlena 2009): one dense design
matrix over all (row j, column t) equations with every row's own L_w[j, :] and the shared
Markov parameters as unknowns, a flat prior on L_w and the priors' Gaussian rows on theta.
Nothing of the implementation's Gram conditioning or normal-equation assembly is reused.
"""

from __future__ import annotations

import numpy as np
import pytest

from plantwise.data import IOData, as_chunk_source
from plantwise.errors import InsufficientDataError, ModelError
from plantwise.identify import markov_posterior, moesp, p4sid
from plantwise.identify.priors import (
    GainRatio,
    NoFeedthrough,
    SettlingTime,
    Smooth,
    Stable,
    StaticGain,
    TimeConstant,
    ZeroGain,
)
from plantwise.linalg import hankel_gram
from plantwise.models import StateSpace

INPUTS, OUTPUTS = ["a", "b"], ["y0", "y1"]


def _system() -> StateSpace:
    """2 states (poles 0.7, 0.5), 2 inputs, 2 outputs, no feedthrough; gains [[14/3, 41/15], [8/3, 43/30]]."""
    A = np.array([[1.2, -0.35], [1.0, 0.0]])
    B = np.array([[1.0, 0.5], [0.0, -0.3]])
    C = np.array([[0.4, 0.3], [-0.2, 0.6]])
    return StateSpace(A, B, C, np.zeros((2, 2)), Ts=1.0)


def _data(N: int, seed: int, noise: float, sys: StateSpace | None = None) -> IOData:
    rng = np.random.default_rng(seed)
    sys = _system() if sys is None else sys
    u = rng.standard_normal((N, sys.n_inputs))
    y = sys.simulate(u) + noise * rng.standard_normal((N, sys.n_outputs))
    return IOData(y, u, Ts=1.0, input_names=INPUTS, output_names=OUTPUTS)


# ------------------------------------------------------------------ the explicit regression (oracle)
def _stacked_regression(data: IOData, f: int, p: int, o: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Design X, target y and row index j of every equation y_o(s + j) = L_w[j] w_p(s) + sum_k h_k u(s + j - k).

    Columns s = f .. N - f (one per Hankel column of a horizon-f Gram), w_p(s) = [z(s - p); ...; z(s - 1)],
    z = [u; y]. Unknowns: [L_w[0, :], ..., L_w[f-1, :], theta_o] with theta_o[k m + j] = h_k[o, j].
    """
    u, y = data.u, data.y
    N, m = u.shape
    z = np.hstack([u, y])
    q = z.shape[1]
    s = np.arange(f, N - f + 1)
    W_p = np.hstack([z[s - p + a] for a in range(p)])
    n_l = f * p * q
    blocks, targets, rows = [], [], []
    for j in range(f):
        X = np.zeros((s.size, n_l + f * m))
        X[:, j * p * q:(j + 1) * p * q] = W_p
        for k in range(j + 1):
            X[:, n_l + k * m:n_l + (k + 1) * m] = u[s + j - k]
        blocks.append(X)
        targets.append(y[s + j, o])
        rows.append(np.full(s.size, j))
    return np.vstack(blocks), np.concatenate(targets), np.concatenate(rows), n_l


def _row_variances(X: np.ndarray, y: np.ndarray, rows: np.ndarray, f: int) -> np.ndarray:
    """Unweighted joint least squares of the stacked regression; residual variance of each row j."""
    coef = np.linalg.lstsq(X, y, rcond=None)[0]
    r = y - X @ coef
    n_cols = np.sum(rows == 0)
    return np.array([r[rows == j] @ r[rows == j] for j in range(f)]) / n_cols


def _dense_posterior(data: IOData, f: int, p: int, o: int, Lam: np.ndarray, eta: np.ndarray,
                     hard: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Posterior mean and covariance of theta_o: joint Gaussian over [L_w, theta], flat on L_w, then the
    theta marginal; hard rows C theta = d by conditioning that Gaussian (not a null-space method)."""
    X, y, rows, n_l = _stacked_regression(data, f, p, o)
    var = _row_variances(X, y, rows, f)
    w = 1.0 / (f * var[rows])  # weights 1 / (f var_j): each sample counts once over the f rows it enters
    P = X.T @ (w[:, None] * X)
    P[n_l:, n_l:] += Lam
    info = X.T @ (w * y)
    info[n_l:] += eta
    joint_cov = np.linalg.inv(P)
    joint_mean = joint_cov @ info
    mean, cov = joint_mean[n_l:], joint_cov[n_l:, n_l:]
    if hard is not None:
        C, d = hard
        gain = cov @ C.T @ np.linalg.inv(C @ cov @ C.T)
        mean = mean - gain @ (C @ mean - d)
        cov = cov - gain @ C @ cov
    return mean, (cov + cov.T) / 2, var


def _gain_row(f: int, m: int, j: int) -> np.ndarray:
    c = np.zeros(f * m)
    c[j::m] = 1.0
    return c


def _difference_rows(f: int, m: int, j: int) -> list[np.ndarray]:
    """h_{k+1}[., j] - h_k[., j] for k = 1 .. f-2 (Smooth leaves h_0, the feedthrough, free)."""
    out = []
    for k in range(1, f - 1):
        c = np.zeros(f * m)
        c[(k + 1) * m + j], c[k * m + j] = 1.0, -1.0
        out.append(c)
    return out


def _tc_kernel(f: int, lam: float) -> np.ndarray:
    k = np.arange(f)
    return lam ** np.maximum.outer(k, k)


# ------------------------------------------------------------------ 1. closed-form posterior
CASES = {
    # soft gain on (a -> y1) and a fixed-std Smooth on every channel; y0 only sees the Smooth rows
    "soft_gain_and_smooth": [StaticGain("a", "y1", 2.5, std=0.05), Smooth(0.3)],
    # a hard gain ratio on y0 (conditioned exactly), a soft feedthrough row on y1
    "hard_ratio_soft_feedthrough": [GainRatio("y0", "a", "b", 1.7), NoFeedthrough(output="y1", std=0.01)],
    # a TC kernel on input b; its scale is the implementation's marginal-likelihood choice (taken from
    # posterior.hyperparameters), everything else is rebuilt here
    "kernel_and_soft_gain": [TimeConstant(2.0, input="b"), StaticGain("b", "y0", 2.7, std=0.1)],
}


def _oracle_prior(name: str, f: int, m: int, o: int, hyper: dict[str, float]):
    size = f * m
    Lam, eta, hard = np.zeros((size, size)), np.zeros(size), None
    if name == "soft_gain_and_smooth":
        for j in range(m):
            for c in _difference_rows(f, m, j):
                Lam += np.outer(c, c) / 0.3**2
        if o == 1:
            c = _gain_row(f, m, 0)
            Lam += np.outer(c, c) / 0.05**2
            eta += c * 2.5 / 0.05**2
    elif name == "hard_ratio_soft_feedthrough":
        if o == 0:
            hard = ((_gain_row(f, m, 0) - 1.7 * _gain_row(f, m, 1))[None, :], np.zeros(1))
        else:
            for j in range(m):
                c = np.zeros(size)
                c[j] = 1.0
                Lam += np.outer(c, c) / 0.01**2
    else:
        idx = np.arange(f) * m + 1
        Lam[np.ix_(idx, idx)] += np.linalg.inv(hyper["kernel_scale"] * _tc_kernel(f, np.exp(-1.0 / 2.0)))
        if o == 0:
            c = _gain_row(f, m, 1)
            Lam += np.outer(c, c) / 0.1**2
            eta += c * 2.7 / 0.1**2
    return Lam, eta, hard


@pytest.mark.parametrize("case", list(CASES))
def test_posterior_equals_the_dense_gaussian_posterior_of_the_explicit_stacked_regression(case):
    data = _data(300, seed=11, noise=0.3)
    f, p, m = 4, 2, 2
    post = markov_posterior(hankel_gram(as_chunk_source(data), f), CASES[case], Ts=1.0, past=p, input_names=INPUTS,
                            output_names=OUTPUTS)
    assert post.n_columns == 300 - 2 * f + 1
    assert post.mean.shape == (f, 2, m)
    for o in range(2):
        Lam, eta, hard = _oracle_prior(case, f, m, o, post.hyperparameters[o])
        mean, cov, var = _dense_posterior(data, f, p, o, Lam, eta, hard)
        np.testing.assert_allclose(post.noise_variance[:, o], var, rtol=1e-8)
        np.testing.assert_allclose(post.mean[:, o, :].ravel(), mean, rtol=1e-8, atol=1e-10 * np.abs(mean).max())
        np.testing.assert_allclose(post.covariance[o], cov, rtol=1e-7, atol=1e-9 * np.abs(cov).max())
        # the data-only estimate is the same regression with no prior at all
        data_mean, _, _ = _dense_posterior(data, f, p, o, np.zeros((f * m, f * m)), np.zeros(f * m))
        np.testing.assert_allclose(post.data_mean[:, o, :].ravel(), data_mean, rtol=1e-8,
                                   atol=1e-10 * np.abs(data_mean).max())


def test_kernel_scale_maximizes_the_marginal_likelihood_of_the_explicit_regression():
    # Restricted likelihood of the stacked regression: the flat L_w is integrated out by keeping only the
    # (whitened) data orthogonal to the L_w columns, r = Q_perp^T W^1/2 y, G = Q_perp^T W^1/2 X_theta.
    # With theta ~ N(0, c K): -2 log p(r | c) = log det S + r^T S^-1 r + const, S = I + c G K G^T,
    # evaluated through the SVD of G K^1/2 on a fine grid of c.
    data = _data(200, seed=12, noise=0.3)
    f, p, m = 4, 2, 2
    post = markov_posterior(hankel_gram(as_chunk_source(data), f), [TimeConstant(3.0)], Ts=1.0, past=p)
    K = np.kron(_tc_kernel(f, np.exp(-1.0 / 3.0)), np.eye(m))  # the same TC kernel on both inputs
    for o in range(2):
        X, y, rows, n_l = _stacked_regression(data, f, p, o)
        sw = np.sqrt(1.0 / (f * _row_variances(X, y, rows, f)[rows]))
        Q_perp = np.linalg.qr(sw[:, None] * X[:, :n_l], mode="complete")[0][:, n_l:]
        r = Q_perp.T @ (sw * y)
        U, s, _ = np.linalg.svd(Q_perp.T @ (sw[:, None] * X[:, n_l:]) @ np.linalg.cholesky(K), full_matrices=False)
        proj = U.T @ r

        def neg2_log_evidence(c: float) -> float:
            e = c * s**2
            return float(np.sum(np.log1p(e)) + r @ r - np.sum(e / (1 + e) * proj**2))

        grid = np.logspace(-8, 3, 441)
        best = min(neg2_log_evidence(c) for c in grid)
        chosen = post.hyperparameters[o]["kernel_scale"]
        assert neg2_log_evidence(chosen) <= best + 1e-2, (o, chosen, best)


# ------------------------------------------------------------------ 2. hard priors hold exactly
def _single_output(data: IOData) -> IOData:
    return IOData(data.y[:, :1], data.u, Ts=data.Ts, input_names=INPUTS, output_names=OUTPUTS[:1])


HARD = {  # near the true gains [[14/3, 41/15], [8/3, 43/30]], not at them
    "static_gain": [StaticGain("a", "y0", 4.5)],
    "gain_ratio": [GainRatio("y0", "b", "a", 0.6)],
    "no_feedthrough": [NoFeedthrough()],
    "all_three": [StaticGain("b", "y0", 2.6), GainRatio("y0", "a", "b", 1.8), NoFeedthrough(input="a")],
}


@pytest.mark.parametrize("n_outputs", [1, 2])  # observer canonical form (l = 1) and full (A, C) search
@pytest.mark.parametrize("case", list(HARD))
def test_hard_priors_hold_exactly_on_the_posterior_and_on_the_realized_model(case, n_outputs):
    data = _data(1200, seed=21, noise=0.2)
    data = _single_output(data) if n_outputs == 1 else data
    prior = HARD[case]
    # horizon 25: the gain priors are sums over it, while the model's gain is the infinite sum (see the
    # note at test_a_hard_true_gain_does_not_degrade_the_model_much)
    fit = p4sid(data, order=2, future=25, prior=prior)
    h = fit.posterior.mean
    post_gain, model_gain, D = h.sum(axis=0), fit.model.dcgain(), fit.model.D
    checked = 0
    for p in prior:
        if isinstance(p, StaticGain):
            j = INPUTS.index(p.input)
            np.testing.assert_allclose(post_gain[0, j], p.gain, rtol=1e-10)
            np.testing.assert_allclose(model_gain[0, j], p.gain, rtol=1e-8)
            checked += 1
        elif isinstance(p, GainRatio):
            a, b = INPUTS.index(p.numerator), INPUTS.index(p.denominator)
            np.testing.assert_allclose(post_gain[0, a], p.ratio * post_gain[0, b], rtol=1e-10)
            np.testing.assert_allclose(model_gain[0, a], p.ratio * model_gain[0, b], rtol=1e-8)
            checked += 1
        elif isinstance(p, NoFeedthrough):
            inputs = range(2) if p.input is None else [INPUTS.index(p.input)]
            outputs = range(n_outputs)
            for o in outputs:
                for j in inputs:
                    assert h[0, o, j] == pytest.approx(0.0, abs=1e-12)
                    assert D[o, j] == pytest.approx(0.0, abs=1e-12)
                    # and the constraint has no posterior variance
                    assert fit.posterior.covariance[o][j, j] == pytest.approx(0.0, abs=1e-12)
            checked += 1
    assert checked == len(prior)
    # the priors here are close to the truth, so the model stays close to the true system
    omega = np.linspace(0.0, np.pi, 16)
    G, G_true = fit.model.freqresp(omega).response, _system().freqresp(omega).response[:, :n_outputs]
    assert np.linalg.norm(G - G_true) / np.linalg.norm(G_true) < 0.1


def test_a_hard_prior_on_one_output_leaves_the_other_output_as_without_it():
    data = _data(600, seed=22, noise=0.3)
    gram = hankel_gram(as_chunk_source(data), 8)
    free = markov_posterior(gram, [], past=4)
    tied = markov_posterior(gram, [StaticGain("a", "y1", 2.0), NoFeedthrough(output="y1")], past=4)
    np.testing.assert_allclose(tied.mean[:, 0], free.mean[:, 0], rtol=1e-12)
    np.testing.assert_allclose(tied.covariance[0], free.covariance[0], rtol=1e-12)
    assert tied.static_gain()[1, 0] == pytest.approx(2.0, rel=1e-10)


def test_hard_priors_are_the_limit_of_ever_more_confident_soft_priors_on_the_posterior():
    # the soft posterior differs from the hard one by O(std^2 / gain variance): 100x closer per decade
    gram = hankel_gram(as_chunk_source(_data(500, seed=3, noise=0.3)), 10)
    hard = markov_posterior(gram, [StaticGain("a", "y0", 3.0), NoFeedthrough(output="y1")])
    mean_gap, cov_gap = [], []
    for s in [1e-2, 1e-3, 1e-4, 1e-5]:
        soft = markov_posterior(gram, [StaticGain("a", "y0", 3.0, std=s), NoFeedthrough(output="y1", std=s)])
        mean_gap.append(np.abs(soft.mean - hard.mean).max() / np.abs(hard.mean).max())
        cov_gap.append(max(np.abs(a - b).max() / np.abs(b).max() for a, b in zip(soft.covariance, hard.covariance)))
    assert np.all(np.diff(np.log10(mean_gap)) < -1.5) and mean_gap[-1] < 1e-7, mean_gap
    assert np.all(np.diff(np.log10(cov_gap)) < -1.5) and cov_gap[-1] < 1e-7, cov_gap


@pytest.mark.xfail(strict=True, reason="soft rows enter the precision as c c^T / std^2 next to the data's N: for "
                   "std <~ 1e-7 the posterior loses accuracy (std=1e-9: 35 % off the hard posterior) and at "
                   "std=1e-10 the Cholesky fails (an ExcitationError that says to use std=None); a limit, documented")
@pytest.mark.parametrize("std", [1e-9, 1e-10])
def test_a_very_confident_soft_prior_gives_the_hard_prior_posterior(std):
    gram = hankel_gram(as_chunk_source(_data(500, seed=3, noise=0.3)), 10)
    hard = markov_posterior(gram, [StaticGain("a", "y0", 3.0), NoFeedthrough(output="y1")])
    soft = markov_posterior(gram, [StaticGain("a", "y0", 3.0, std=std), NoFeedthrough(output="y1", std=std)])
    np.testing.assert_allclose(soft.mean, hard.mean, rtol=0, atol=1e-6 * np.abs(hard.mean).max())


def test_a_hard_true_gain_does_not_degrade_the_model_much():
    # Horizon 15 with the dominant pole 0.7 (0.7^15 = 0.005; the package's own Stable prior calls a response
    # decayed within f when lambda^f = 0.01). A hard prior at the true gain should not hurt.
    sys, omega = _system(), np.linspace(0.0, np.pi, 16)
    data = _data(1200, seed=22, noise=0.2)
    G_true = sys.freqresp(omega).response

    def error(prior) -> float:
        G = p4sid(data, order=2, future=15, prior=prior).model.freqresp(omega).response
        return float(np.linalg.norm(G - G_true) / np.linalg.norm(G_true))

    free = error([])
    soft = error([StaticGain("a", "y0", 14 / 3, std=1e-5)])
    hard = error([StaticGain("a", "y0", 14 / 3)])
    assert soft < 2 * free + 0.01  # holds: 1.8 % vs 1.2 %
    assert hard < 2 * free + 0.01, (free, soft, hard)


# ------------------------------------------------------------------ 3. soft priors act as their algebra says
F3 = 10


@pytest.fixture(scope="module")
def gram3():
    return hankel_gram(as_chunk_source(_data(500, seed=3, noise=0.3)), F3)


@pytest.fixture(scope="module")
def free3(gram3):
    return markov_posterior(gram3, [])


def _assert_loewner_smaller(post, free):
    for o in range(2):
        gap = np.linalg.eigvalsh(free.covariance[o] - post.covariance[o])
        assert gap.min() >= -1e-10 * np.abs(free.covariance[o]).max(), (o, gap.min())


def test_soft_static_gain_is_the_precision_weighted_average_of_data_and_prior(gram3, free3):
    # One soft row c^T theta ~ N(d, s^2) on a Gaussian with gain c^T theta ~ N(g0, v0):
    # posterior gain (g0 / v0 + d / s^2) / (1 / v0 + 1 / s^2), variance 1 / (1 / v0 + 1 / s^2).
    c = _gain_row(F3, 2, 0)
    g0, v0, d = free3.static_gain()[0, 0], c @ free3.covariance[0] @ c, 3.0
    assert abs(g0 - d) > 1.0  # the prior disagrees with the data
    gains, variances = [g0], [v0]
    for s in [3.0, 0.3, 0.1, 0.03, 1e-3]:
        post = markov_posterior(gram3, [StaticGain("a", "y0", d, std=s)])
        gain, var = post.static_gain()[0, 0], c @ post.covariance[0] @ c
        np.testing.assert_allclose(gain, (g0 / v0 + d / s**2) / (1 / v0 + 1 / s**2), rtol=1e-9)
        np.testing.assert_allclose(var, 1 / (1 / v0 + 1 / s**2), rtol=1e-7)
        np.testing.assert_allclose(post.mean[:, 1], free3.mean[:, 1], rtol=1e-12)  # y1 untouched
        _assert_loewner_smaller(post, free3)
        gains.append(gain)
        variances.append(var)
    steps = np.diff(gains) * np.sign(d - g0)
    assert np.all(steps > 0), gains  # monotone from the data value to the prior value
    assert np.all(np.diff(variances) < 0), variances
    assert gains[-1] == pytest.approx(d, abs=1e-3)


def test_zero_gain_pulls_the_gain_to_zero(gram3, free3):
    g0 = free3.static_gain()[1, 1]
    gains = [abs(g0)]
    for s in [1.0, 0.1, 0.01, 1e-4]:
        post = markov_posterior(gram3, [ZeroGain("b", "y1", std=s)])
        gains.append(abs(post.static_gain()[1, 1]))
        _assert_loewner_smaller(post, free3)
    assert np.all(np.diff(gains) < 0), gains
    assert gains[-1] < 1e-3 * abs(g0)


def test_settling_time_with_a_tiny_std_zeroes_the_response_after_it(gram3, free3):
    post = markov_posterior(gram3, [SettlingTime("b", "y1", time=3.0, std=1e-7)])
    # h_k[y1, b] for k Ts > 3 s, i.e. k >= 4
    assert np.abs(free3.mean[4:, 1, 1]).min() > 0.05  # the data say otherwise
    assert np.abs(post.mean[4:, 1, 1]).max() < 1e-6
    assert np.abs(post.mean[:4, 1, 1] - free3.mean[:4, 1, 1]).max() > 1e-3  # the early part re-fits
    _assert_loewner_smaller(post, free3)


def test_settling_time_between_samples_constrains_every_sample_after_it(gram3):
    post = markov_posterior(gram3, [SettlingTime("b", "y1", time=2.5)])
    assert post.mean[3, 1, 1] == pytest.approx(0.0, abs=1e-10)


def _roughness(h: np.ndarray) -> np.ndarray:
    return np.sum(np.diff(h[1:], axis=0) ** 2, axis=0)


def test_smooth_with_a_smaller_std_gives_a_smoother_response(gram3, free3):
    rough = [_roughness(free3.mean)]
    for s in [1.0, 0.1, 0.01, 1e-3]:
        post = markov_posterior(gram3, [Smooth(s)])
        rough.append(_roughness(post.mean))
        _assert_loewner_smaller(post, free3)
    rough = np.array(rough)
    assert np.all(np.diff(rough, axis=0) < 0), rough
    assert np.all(rough[-1] < 1e-3 * rough[0])
    # h_0 (the feedthrough, truly 0 here) is left free: it is not pulled toward h_1 (truly C B)
    np.testing.assert_allclose(post.mean[0], free3.mean[0], atol=0.05)
    assert np.all(np.abs(post.mean[1] - post.mean[0]) > 0.1)
    # std="auto": chosen by marginal likelihood, and still smoother than the data alone
    auto = markov_posterior(gram3, [Smooth()])
    assert np.all(_roughness(auto.mean) < rough[0])
    assert all(set(hp) == {"smooth_std"} for hp in auto.hyperparameters)


@pytest.mark.parametrize("prior", [TimeConstant(2.0), TimeConstant((1.0, 3.0)), Stable()], ids=repr)
def test_decay_kernels_shrink_the_tail_and_reduce_the_error_on_noisy_data(prior):
    sys, f = _system(), 20
    h_true = np.array([sys.D] + [sys.C @ np.linalg.matrix_power(sys.A, k - 1) @ sys.B for k in range(1, f)])
    gram = hankel_gram(as_chunk_source(_data(300, seed=0, noise=1.0)), f)
    free, post = markov_posterior(gram, []), markov_posterior(gram, [prior])
    tail = slice(f // 2, None)
    assert np.sum(post.mean[tail] ** 2) < 0.5 * np.sum(free.mean[tail] ** 2)
    assert np.sum((post.mean - h_true) ** 2) < 0.6 * np.sum((free.mean - h_true) ** 2)
    _assert_loewner_smaller(post, free)
    assert all(hp["kernel_scale"] > 0 for hp in post.hyperparameters)


def test_time_constant_bounds_the_realized_dominant_pole():
    # the truth's dominant pole 0.7 is a 2.8 s time constant; the prior insists on 5..10 s
    data = _data(800, seed=31, noise=0.2)
    fit = p4sid(data, order=2, future=15, prior=[TimeConstant((5.0, 10.0))])
    top = np.max(np.abs(fit.model.poles()))
    assert np.exp(-1 / 5.0) - 1e-6 <= top <= np.exp(-1 / 10.0) + 1e-6, top


# ------------------------------------------------------------------ 4. no prior: an ordinary subspace estimate
def test_without_prior_the_model_agrees_with_moesp_and_the_truth():
    sys = _system()
    data = _data(4000, seed=41, noise=0.05)
    ours = p4sid(data, order=2, future=10).model
    ref = moesp(data, order=2, horizon=10).model
    omega = np.linspace(0.0, np.pi, 64)
    G, G_ref, G_true = ours.freqresp(omega).response, ref.freqresp(omega).response, sys.freqresp(omega).response

    def rel(X, Y):
        return np.linalg.norm(X - Y) / np.linalg.norm(Y)

    assert rel(G, G_ref) < 0.01
    assert rel(G, G_true) < 0.01
    assert rel(G_ref, G_true) < 0.01
    np.testing.assert_allclose(np.sort(np.abs(ours.poles())), [0.5, 0.7], atol=5e-3)


# ------------------------------------------------------------------ 5. provenance
def test_provenance_records_the_method_and_the_prior():
    data = _data(400, seed=51, noise=0.2)
    prior = [StaticGain("a", "y0", 4.6, std=0.1), Smooth(), NoFeedthrough(), TimeConstant((1.0, 3.0), input="b")]
    fit = p4sid(data, order=2, future=10, prior=prior)
    prov = fit.model.provenance
    assert prov.method == "p4sid"
    assert [d["kind"] for d in prov.options["prior"]] == ["StaticGain", "Smooth", "NoFeedthrough", "TimeConstant"]
    assert prov.options["prior"][0] == {"kind": "StaticGain", "input": "a", "output": "y0", "gain": 4.6, "std": 0.1}
    assert prov.options["order"] == 2 and prov.options["future"] == 10
    assert [set(hp) for hp in fit.diagnostics["hyperparameters"]] == [{"kernel_scale", "smooth_std"}] * 2
    assert prov.data_fingerprint == data.fingerprint()
    assert prov.n_samples == 400 and fit.posterior.n_columns == 400 - 2 * 10 + 1
    assert fit.prior == tuple(prior)
    assert fit.markov_covariance is fit.posterior.covariance
    assert fit.model.input_names == tuple(INPUTS) and fit.model.output_names == tuple(OUTPUTS)
    # one prior need not be wrapped in a list
    single = p4sid(data, order=2, future=10, prior=NoFeedthrough())
    assert single.model.provenance.options["prior"] == [{"kind": "NoFeedthrough"}]


# ------------------------------------------------------------------ 6. bad input
DATA6 = _data(200, seed=61, noise=0.2)


def _fit6(prior=(), **options):
    return p4sid(DATA6, 2, future=8, prior=prior, **options)


BAD = {
    "contradicting_hard_gains": (lambda: _fit6([StaticGain("a", "y0", 1.0), StaticGain("a", "y0", 2.0)]),
                                 ModelError, "contradict"),
    "contradicting_gain_and_ratio": (lambda: _fit6([StaticGain("a", "y0", 1.0), StaticGain("b", "y0", 1.0),
                                                    GainRatio("y0", "a", "b", 2.0)]),
                                     ModelError, "contradict"),
    "unknown_input": (lambda: _fit6([StaticGain("c", "y0", 1.0)]), ModelError, "no input 'c'"),
    "unknown_output": (lambda: _fit6([Smooth(output="y7")]), ModelError, "no output 'y7'"),
    "input_index_out_of_range": (lambda: _fit6([NoFeedthrough(input=2)]), ModelError, "no input 2"),
    "order_beyond_horizon": (lambda: p4sid(DATA6, 9, future=10), ModelError, "larger than the future window"),
    "short_record": (lambda: p4sid(_data(19, seed=62, noise=0.1), 2, future=10), InsufficientDataError,
                    "at least 2 \\* horizon = 20"),
    "settling_beyond_horizon": (lambda: _fit6([SettlingTime("a", "y0", time=8.0, std=0.1)]),
                                ModelError, "beyond the future window"),
    "not_a_prior": (lambda: _fit6([{"kind": "StaticGain"}]), ModelError, "prior entries"),
    "past_beyond_horizon": (lambda: _fit6(past=9), ModelError, "past window"),
    "negative_std": (lambda: StaticGain("a", "y0", 1.0, std=-1.0), ModelError, "std must be positive"),
    "zero_smooth_std": (lambda: _fit6([Smooth(0.0)]), ModelError, "std must be positive"),
    "ratio_of_a_channel_to_itself": (lambda: _fit6([GainRatio("y0", "a", "a", 2.0)]), ModelError,
                                     "different inputs"),
    "time_constant_range_reversed": (lambda: _fit6([TimeConstant((5.0, 2.0))]), ModelError,
                                     "lo <= hi"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_raises_the_packages_error_with_a_hint(case):
    call, error, match = BAD[case]
    with pytest.raises(error, match=match):
        call()


def test_a_smooth_std_that_is_neither_a_number_nor_auto_is_a_model_error():
    with pytest.raises(ModelError, match="std"):
        p4sid(DATA6, 2, future=8, prior=[Smooth("fast")])


def test_zero_gain_always_states_a_zero_gain():
    prior = ZeroGain("a", "y0", 0.1)
    assert prior.gain == 0.0 and prior.std == 0.1


def test_the_estimate_covariance_is_the_block_diagonal_posterior_with_markov_names():
    data = _data(300, seed=63, noise=0.2)
    fit = p4sid(data, order=2, future=6, prior=NoFeedthrough(std=0.1))
    f, m = 6, len(INPUTS)
    names = fit.covariance.names
    assert len(names) == len(OUTPUTS) * f * m
    assert names[: m + 1] == (f"h0[{OUTPUTS[0]},{INPUTS[0]}]", f"h0[{OUTPUTS[0]},{INPUTS[1]}]",
                              f"h1[{OUTPUTS[0]},{INPUTS[0]}]")
    for o, cov in enumerate(fit.posterior.covariance):
        block = slice(o * f * m, (o + 1) * f * m)
        np.testing.assert_array_equal(fit.covariance.matrix[block, block], cov)
    np.testing.assert_array_equal(fit.covariance.matrix[: f * m, f * m:], 0.0)


def test_a_chunk_source_gives_the_in_memory_model_and_figures():
    from plantwise.data.sources import as_chunk_source

    data = IOData.merge(_data(300, seed=64, noise=0.2), _data(250, seed=65, noise=0.2))
    in_memory = p4sid(data, order=2, future=6)
    streamed = p4sid(as_chunk_source(data, chunk_size=41), order=2, future=6, Ts=data.Ts)
    np.testing.assert_allclose(streamed.posterior.mean, in_memory.posterior.mean, rtol=1e-7, atol=1e-10)
    omega = np.linspace(0.0, np.pi, 9)
    np.testing.assert_allclose(streamed.model.freqresp(omega).response, in_memory.model.freqresp(omega).response,
                               rtol=1e-5, atol=1e-8)
    assert streamed.provenance.n_samples == in_memory.provenance.n_samples == 550
    for name in ("loss", "fit_percent", "fpe", "aic"):  # the models agree to the optimizer's tolerance
        assert getattr(streamed.provenance, name) == pytest.approx(getattr(in_memory.provenance, name), rel=1e-4)
    # the chunked second pass itself is exact: the same model gives the in-memory figures
    from plantwise.identify import make_estimate, state_space_figures

    for K in (None, np.full((2, 2), 0.1)):
        figures = [make_estimate("p4sid", {}, d, in_memory.model, n_params=3,
                                 **state_space_figures(d, in_memory.model, K)).provenance
                   for d in (data, as_chunk_source(data, chunk_size=41))]
        for name in ("n_samples", "loss", "fit_percent", "fpe", "aic"):
            assert getattr(figures[1], name) == pytest.approx(getattr(figures[0], name), rel=1e-10)
