"""Subspace identification with prior information, P4SID (seed Sec. 2.4; Trnka & Havlena 2009 [HPL1]).

The four steps of the seed's outline:

1. Multi-step predictor data. With a past window W_p = [u_p; y_p] and a future window of f
   samples, the bank of predictors for 1..f steps ahead is

       Y_f = L_w W_p + H_f U_f + E,

   H_f the lower block-triangular Toeplitz matrix of the Markov parameters h_0..h_{f-1}
   (causality: future inputs enter only from their own time on; no redundancy: one h_k for
   every diagonal). L_w carries the Kalman-predictor state from the past. With a flat prior
   on L_w, its elimination is exact: the posterior of h depends on the data only through the
   Gram of [W_p; U_f; Y_f] conditioned on W_p, which :func:`plantwise.linalg.hankel_gram`
   computes in one pass without any Hankel matrix.
2. Prior information (:mod:`plantwise.identify.priors`) becomes Gaussian pseudo-measurements
   and kernels on theta_o = [h_0[o, :], ..., h_{f-1}[o, :]], and hard equality constraints.
3. Bayesian inference: the posterior of theta_o is Gaussian with precision N_o + Lambda_o,
   N_o the data precision (rows of the future window weighted by their residual variances),
   conditioned exactly on the hard constraints. Kernel scales and ``Smooth(std="auto")``
   are chosen by maximizing the marginal likelihood (empirical Bayes).
4. Realization by structure-weighted low-rank approximation: (A, B, C, D) of the given order
   whose Markov parameters are closest to the posterior mean in the metric of the posterior
   precision (started from Ho-Kalman), with the gain priors also imposed on the realized
   model's exact static gains.

The posterior covariance treats the Hankel columns as independent, which overstates the
information of overlapping windows (by up to the future window f); soft priors' ``std`` compete with
the data on that scale.

Only the future window f (``future``) is a window length here; ``horizon`` means the number of
block rows in the subspace family (:mod:`plantwise.identify.subspace`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import linalg, optimize

from plantwise.data import IOData, as_chunk_source, as_iodata
from plantwise.errors import ExcitationError, ModelError
from plantwise.identify.estimate import make_estimate, state_space_figures
from plantwise.identify.priors import (
    Layout,
    Prior,
    PriorTerms,
    TimeConstant,
)
from plantwise.identify.registry import register_estimator
from plantwise.identify.subspace import check_finite_gram
from plantwise.linalg import Execution, as_execution, hankel_gram
from plantwise.linalg.markov import markov_parameters
from plantwise.linalg.stability import eigenvalues
from plantwise.models import StateSpace
from plantwise.models.estimate import Estimate, NoiseDescription, ParameterCovariance
from plantwise.validation import check_order

__all__ = ["P4sidEstimate", "p4sid", "markov_posterior", "MarkovPosterior"]

_HARD_WEIGHT = 1e6
# Relative floor on the posterior covariance's eigenvalues in the realization metric: it bounds the
# weight's condition number, so that a few very confident directions do not decide the whole fit
# (on a boiler prototype a floor of 1e-12 gave a 31 % median validation fit, 1e-6 44 %).
_EIG_FLOOR = 1e-6
_EXACT = 1e-13  # relative variance below which a posterior direction is a hard constraint


@dataclass(frozen=True)
class MarkovPosterior:
    """Posterior of the Markov parameters, per output (seed Sec. 2.4, step 3).

    Attributes
    ----------
    mean : ndarray (f, l, m)
        Posterior mean of h_0..h_{f-1}.
    covariance : tuple of ndarray (m f, m f)
        Posterior covariance of theta_o = [h_0[o, :], ..., h_{f-1}[o, :]] for each output o.
    data_mean : ndarray (f, l, m)
        The estimate from the data alone (weighted least squares; minimum norm if the data
        do not determine it).
    noise_variance : ndarray (f, l)
        Residual variance of each row of the future window, per output.
    hyperparameters : tuple of dict
        Kernel scale and smoothing level chosen per output.
    n_columns : int
        Hankel columns of the data.
    layout : Layout
        Channel names, future window and sample time of theta.
    constraints : tuple of (C, d)
        The hard priors of each output, C theta_o = d.
    """

    mean: np.ndarray
    covariance: tuple[np.ndarray, ...]
    data_mean: np.ndarray
    noise_variance: np.ndarray
    hyperparameters: tuple[dict[str, float], ...]
    n_columns: int
    layout: Layout
    constraints: tuple[tuple[np.ndarray, np.ndarray], ...] = ()

    def static_gain(self) -> np.ndarray:
        """Sum of the posterior Markov parameters.

        Returns
        -------
        ndarray (l, m)
            The static gains of the posterior mean over the future window.
        """
        return self.mean.sum(axis=0)


@dataclass(frozen=True, eq=False, repr=False)
class P4sidEstimate(Estimate):
    """The realized model, the posterior it came from and the prior.

    An :class:`plantwise.models.Estimate` whose ``covariance`` is the posterior covariance of
    the Markov parameters (block-diagonal over outputs, names ``h{k}[y,u]``) and whose
    ``noise`` is empty (P4SID estimates no noise model).

    Attributes
    ----------
    posterior : MarkovPosterior
        Mean and covariance of the Markov parameters h_0..h_{f-1}.
    prior : tuple of Prior
        The prior information used.
    """

    posterior: MarkovPosterior | None = None
    prior: tuple[Prior, ...] = ()

    @property
    def markov_covariance(self) -> tuple[np.ndarray, ...]:
        """Posterior covariance of theta_o = [h_0[o, :], ..., h_{f-1}[o, :]] per output o."""
        return self.posterior.covariance


def _conditional_gram(gram: np.ndarray, m: int, l: int, i: int, p: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Blocks of the future Gram conditioned on the last p past samples: (U_f U_f^T, U_f Y_f^T, Y_f Y_f^T)."""
    q = m + l
    past = np.arange((i - p) * q, i * q)
    fut_u = np.concatenate([np.arange(k * q, k * q + m) for k in range(i, 2 * i)])
    fut_y = np.concatenate([np.arange(k * q + m, (k + 1) * q) for k in range(i, 2 * i)])
    fut = np.r_[fut_u, fut_y]
    G_ww = gram[np.ix_(past, past)]
    G_fw = gram[np.ix_(fut, past)]
    # pinv: a past window that is not of full rank (e.g. a constant input) still conditions exactly.
    cond = gram[np.ix_(fut, fut)] - G_fw @ linalg.pinvh(G_ww, atol=1e-12 * np.trace(G_ww)) @ G_fw.T
    n_u = fut_u.size
    return cond[:n_u, :n_u], cond[:n_u, n_u:], cond[n_u:, n_u:]


def _normal_equations(Guu: np.ndarray, Guy: np.ndarray, Gyy: np.ndarray, weights: np.ndarray, m: int, l: int, i: int,
                      o: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """N = sum_j w_j E_j Guu E_j^T and b = sum_j w_j E_j Guy[:, (j, o)] for output o, and row sums."""
    G = Guu.reshape(i, m, i, m)
    N = np.zeros((i, m, i, m))
    b = np.zeros((i, m))
    for j in range(i):
        k = np.arange(j + 1)
        # theta block k multiplies u_f(j - k)
        N[np.ix_(k, range(m), k, range(m))] += weights[j] * G[np.ix_(j - k, range(m), j - k, range(m))]
        b[k] += weights[j] * Guy[(j - k)[:, None] * m + np.arange(m)[None, :], j * l + o]
    yy = np.array([Gyy[j * l + o, j * l + o] for j in range(i)])
    return N.reshape(i * m, i * m), b.ravel(), yy


def _row_residuals(theta: np.ndarray, Guu: np.ndarray, Guy: np.ndarray, yy: np.ndarray, m: int, l: int, i: int,
                   o: int) -> np.ndarray:
    h = theta.reshape(i, m)
    out = np.empty(i)
    for j in range(i):
        k = np.arange(j + 1)
        rows = ((j - k)[:, None] * m + np.arange(m)[None, :]).ravel()
        phi = h[k].ravel()
        out[j] = yy[j] - 2 * phi @ Guy[rows, j * l + o] + phi @ Guu[np.ix_(rows, rows)] @ phi
    return np.maximum(out, 0.0)


def _kernel_precision(terms: PriorTerms, size: int, scale: float) -> np.ndarray:
    P = np.zeros((size, size))
    for idx, K in terms.kernels:
        P[np.ix_(idx, idx)] += linalg.pinvh(scale * K)
    return P


def _smooth_precision(terms: PriorTerms, size: int, std: float) -> np.ndarray:
    if not terms.auto_smooth:
        return np.zeros((size, size))
    D = np.vstack(terms.auto_smooth)
    return D.T @ D / std**2


def _neg_log_evidence(N: np.ndarray, b: np.ndarray, prior: np.ndarray) -> float:
    """-2 log p(data | hyperparameters) up to a constant, for theta ~ N(0, prior^-1) (maybe improper)."""
    H = N + prior
    try:
        c = linalg.cho_factor(H)
    except linalg.LinAlgError:
        return np.inf
    w = linalg.eigvalsh(prior)
    pos = w[w > 1e-12 * max(w.max(), 1e-300)]
    return float(-b @ linalg.cho_solve(c, b) + 2 * np.sum(np.log(np.diag(c[0]))) - np.sum(np.log(pos)))


def _hyperparameters(terms: PriorTerms, N: np.ndarray, b: np.ndarray, theta_ls: np.ndarray) -> dict[str, float]:
    """Kernel scale and smoothing level maximizing the marginal likelihood: coarse grid, then Nelder-Mead."""
    size = N.shape[0]
    names = (["kernel_scale"] if terms.kernels else []) + (["smooth_std"] if terms.auto_smooth else [])
    if not names:
        return {}
    level = max(float(np.mean(theta_ls**2)), 1e-300)
    diff = np.vstack(terms.auto_smooth) @ theta_ls if terms.auto_smooth else np.zeros(1)
    d_level = max(float(np.sqrt(np.mean(diff**2))), np.sqrt(level) * 1e-6)
    centre = np.log10([level if n == "kernel_scale" else d_level for n in names])
    # precisions at unit level: the kernel's scales as 1/c, the smoothness prior's as 1/std^2
    unit = {"kernel_scale": _kernel_precision(terms, size, 1.0) if terms.kernels else None,
            "smooth_std": _smooth_precision(terms, size, 1.0)}
    powers = {"kernel_scale": 1.0, "smooth_std": 2.0}

    def objective(x: np.ndarray) -> float:
        P = sum(unit[name] / value ** powers[name] for name, value in zip(names, 10.0 ** (centre + x)))
        return _neg_log_evidence(N, b, P)

    axes = [np.linspace(-4, 2, 7)] * len(names)
    grid = np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(names), -1).T
    start = grid[int(np.argmin([objective(x) for x in grid]))]
    best = optimize.minimize(objective, start, method="Nelder-Mead", options={"xatol": 0.02, "fatol": 1e-3})
    x = best.x if best.fun <= objective(start) else start
    return {name: float(v) for name, v in zip(names, 10.0 ** (centre + x))}


def _constrained_posterior(H: np.ndarray, g: np.ndarray, C: np.ndarray, d: np.ndarray,
                           what: str) -> tuple[np.ndarray, np.ndarray]:
    """argmin theta^T H theta - 2 g^T theta subject to C theta = d, and the covariance Z (Z^T H Z)^-1 Z^T."""
    size = H.shape[0]
    if C.shape[0]:
        theta_p, *_ = linalg.lstsq(C, d)
        miss = np.linalg.norm(C @ theta_p - d)
        if miss > 1e-8 * max(1.0, np.linalg.norm(d)):
            raise ModelError(
                f"{what}: the hard priors contradict each other (no impulse response satisfies them all, "
                f"residual {miss:.3g}); give one of them a finite std or remove it."
            )
        Z = linalg.null_space(C)
    else:
        theta_p, Z = np.zeros(size), np.eye(size)
    H_z = Z.T @ H @ Z
    try:
        c = linalg.cho_factor(H_z)
    except linalg.LinAlgError:
        raise ExcitationError(
            f"{what}: the posterior precision is singular or too ill-conditioned: either the data and the "
            "prior together do not determine the impulse response (excite the inputs independently or add "
            "prior information), or a soft prior's std is so small that it should be a hard one (std=None)."
        ) from None
    alpha = linalg.cho_solve(c, Z.T @ (g - H @ theta_p))
    cov = Z @ linalg.cho_solve(c, Z.T)
    return theta_p + Z @ alpha, (cov + cov.T) / 2


def _constrained_lstsq(M: np.ndarray, r: np.ndarray, C: np.ndarray, d: np.ndarray) -> np.ndarray:
    """argmin ||M x - r|| subject to C x = d (null-space method, QR-based for ill-conditioned M)."""
    if not C.shape[0]:
        return linalg.lstsq(M, r)[0]
    x_p = linalg.lstsq(C, d)[0]
    Z = linalg.null_space(C)
    return x_p + Z @ linalg.lstsq(M @ Z, r - M @ x_p)[0]


def markov_posterior(gram: Any, prior: Sequence[Prior] = (), *, Ts: float = 1.0, past: int | None = None,
                     input_names: Sequence[str] | None = None, output_names: Sequence[str] | None = None
                     ) -> MarkovPosterior:
    """Steps 1-3 of P4SID (seed Sec. 2.4): the posterior of the Markov parameters from a block-Hankel Gram.

    Parameters
    ----------
    gram : GramResult
        :func:`plantwise.linalg.hankel_gram` of the data with horizon i = the future window f:
        the Markov parameters h_0..h_{f-1} are estimated.
    prior : sequence of Prior
        :mod:`plantwise.identify.priors` descriptions.
    Ts : float, default 1
        Sample time (for priors stated in seconds).
    past : int, optional
        The future window is conditioned on the last ``past`` samples before it (default f).
    input_names, output_names : sequence of str, optional
        Channel names the priors refer to (default: the Gram's, else ``u0``.., ``y0``..).

    Returns
    -------
    MarkovPosterior
        Posterior mean and covariance per output, the data-only estimate, residual variances,
        the chosen hyperparameters and the hard constraints.

    Raises
    ------
    ModelError
        A past window longer than the future one, contradictory hard priors, or a prior naming
        a channel the data do not have.
    ExcitationError
        Data and prior together leave the impulse response undetermined.

    References
    ----------
    P. Trnka and V. Havlena, Automatica 45(4), 2009 (steps 1-3 of their algorithm).
    """
    i, m, l = gram.horizon, gram.n_inputs, gram.n_outputs
    past = i if past is None else check_order(past, "past", 1)
    if past > i:
        raise ModelError(f"past window {past} is longer than the future window {i}; shorten it.")
    layout = Layout(tuple(input_names or gram.input_names or [f"u{j}" for j in range(m)]),
                    tuple(output_names or gram.output_names or [f"y{o}" for o in range(l)]), i, float(Ts))
    Guu, Guy, Gyy = _conditional_gram(gram.gram, m, l, i, past)
    mean, data_mean = np.zeros((i, l, m)), np.zeros((i, l, m))
    noise, covs, hypers, constraints = np.zeros((i, l)), [], [], []
    for o in range(l):
        terms = PriorTerms.empty()
        for p in prior:
            p.terms(layout, o, terms)
        N1, b1, yy = _normal_equations(Guu, Guy, Gyy, np.ones(i), m, l, i, o)
        theta1 = linalg.lstsq(N1, b1, cond=1e-12)[0]
        var = _row_residuals(theta1, Guu, Guy, yy, m, l, i, o) / gram.n_columns
        var = np.maximum(var, 1e-12 * max(var.max(), 1e-300))
        # Each output sample enters i rows of the future window (once per Hankel column it lies in):
        # weights 1 / (i var_j) count its information once.
        N, b, _ = _normal_equations(Guu, Guy, Gyy, 1.0 / (i * var), m, l, i, o)
        theta_ls = linalg.lstsq(N, b, cond=1e-12)[0]
        hyper = _hyperparameters(terms, N, b, theta_ls)
        Lam = np.zeros_like(N)
        eta = np.zeros(N.shape[0])
        if terms.kernels:
            Lam += _kernel_precision(terms, N.shape[0], hyper["kernel_scale"])
        if terms.auto_smooth:
            Lam += _smooth_precision(terms, N.shape[0], hyper["smooth_std"])
        for C, d, s in zip(terms.soft_C, terms.soft_d, terms.soft_std):
            Lam += np.outer(C, C) / s**2
            eta += C * d / s**2
        C_h = np.vstack(terms.hard_C) if terms.hard_C else np.zeros((0, N.shape[0]))
        theta, cov = _constrained_posterior(N + Lam, b + eta, C_h, np.asarray(terms.hard_d, dtype=float),
                                            f"output {layout.outputs[o]!r}")
        mean[:, o, :] = theta.reshape(i, m)
        data_mean[:, o, :] = theta_ls.reshape(i, m)
        noise[:, o] = var
        covs.append(cov)
        hypers.append(hyper)
        constraints.append((C_h, np.asarray(terms.hard_d, dtype=float)))
    return MarkovPosterior(mean, tuple(covs), data_mean, noise, tuple(hypers), gram.n_columns, layout,
                           tuple(constraints))


# ------------------------------------------------------------------------------ realization
def _ho_kalman(h: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    f, l, m = h.shape
    r = (f - 1) // 2
    c = f - 1 - r
    H = np.block([[h[1 + a + b] for b in range(c)] for a in range(r)])
    U, s, Vt = linalg.svd(H, full_matrices=False)
    O = U[:, :n] * np.sqrt(s[:n])
    R = np.sqrt(s[:n])[:, None] * Vt[:n]
    A = linalg.lstsq(O[:-l], O[l:])[0]
    return A, R[:, :m], O[:l]


def _whitener(cov: np.ndarray) -> np.ndarray:
    """W with W^T W the posterior precision, small eigenvalues of cov floored; directions of zero
    variance (the hard constraints, imposed exactly by :func:`_input_matrices`) get no weight."""
    w, V = linalg.eigh(cov)
    top = max(float(w.max()), 1e-300)
    keep = w > _EXACT * top
    return (V[:, keep] / np.sqrt(np.maximum(w[keep], _EIG_FLOOR * top))).T


def _realize(post: MarkovPosterior, n: int, prior: Sequence[Prior]) -> tuple[np.ndarray, ...]:
    """Structure-weighted low-rank approximation by variable projection.

    The Markov parameters are linear in (B, D) for fixed (A, C), so only (A, C) are searched
    (observer canonical form for one output, so no similarity freedom is left; full matrices
    otherwise), each trial's (B, D) by the constrained weighted least squares of
    :func:`_input_matrices`. The misfit is weighted by the posterior precision, and the
    spectral radius is kept below one (and within TimeConstant bounds) by a penalty.
    """
    f, l, m = post.mean.shape
    A0, _, C0 = _ho_kalman(post.mean, n)
    rho = np.max(np.abs(eigenvalues(A0)))
    if rho >= 1:  # start from a stable model: shrink the spectrum
        A0 = A0 * (0.98 / rho)
    whiteners = [_whitener(c) for c in post.covariance]
    bounds = [p.bounds for p in prior if isinstance(p, TimeConstant)]
    Ts = post.layout.Ts
    hi = min([np.exp(-Ts / b[1]) for b in bounds] + [0.999])
    lo = max([np.exp(-Ts / b[0]) for b in bounds] + [0.0])
    target = np.concatenate([post.mean[:, o, :].ravel() for o in range(l)])
    canonical = l == 1

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if canonical:
            A = np.zeros((n, n))
            A[:, 0] = -x
            A[: n - 1, 1:] = np.eye(n - 1)
            C = np.zeros((1, n))
            C[0, 0] = 1.0
            return A, C
        return x[: n * n].reshape(n, n), x[n * n:].reshape(l, n)

    def residual(x: np.ndarray) -> np.ndarray:
        A, C = unpack(x)
        B, D = _input_matrices(A, C, post, whiteners)
        h = markov_parameters(A, B, C, D, f)
        res = [W @ (h[:, o, :].ravel() - post.mean[:, o, :].ravel()) for o, W in enumerate(whiteners)]
        top = float(np.max(np.abs(eigenvalues(A))))
        penalty = _HARD_WEIGHT * (max(0.0, top - hi) + max(0.0, lo - top)) * max(1.0, np.linalg.norm(target))
        return np.concatenate(res + [[penalty]])

    x0 = np.poly(A0)[1:].real if canonical else np.concatenate([A0.ravel(), C0.ravel()])
    sol = optimize.least_squares(residual, x0, method="trf", x_scale="jac", max_nfev=100 * (x0.size + 1))
    A, C = unpack(sol.x)
    B, D = _input_matrices(A, C, post, whiteners)
    return A, B, C, D


def _input_matrices(A: np.ndarray, C: np.ndarray, post: MarkovPosterior,
                    whiteners: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """B, D for fixed A, C: the Markov parameters are linear in them, so the weighted fit to the
    posterior is a least-squares problem, and every hard prior holds exactly on the realized
    model. A hard row on the Markov parameters maps through that linear map; a hard row that is
    a combination of channel sums (a static gain, gain ratio or zero gain) is imposed on the
    model's exact static gains D + C (I - A)^-1 B instead of the truncated sums, so the response
    beyond the future window does not fight it."""
    f, l, m = post.mean.shape
    n = A.shape[0]
    nb = n * m  # x = [vec(B) row-major (n, m); vec(D) row-major (l, m)]
    powers = [np.eye(n)]
    for _ in range(f - 2):
        powers.append(A @ powers[-1])
    try:
        resolvent = C @ linalg.inv(np.eye(n) - A)
    except linalg.LinAlgError:
        resolvent = None
    rows_H, rows_g, hard_C, hard_d = [], [], [], []
    for o, W in enumerate(whiteners):
        J = np.zeros((f * m, nb + l * m))
        for j in range(m):
            J[j, nb + o * m + j] = 1.0
            for k in range(1, f):
                J[k * m + j, np.arange(n) * m + j] = C[o] @ powers[k - 1]
        rows_H.append(W @ J)
        rows_g.append(W @ post.mean[:, o, :].ravel())
        G = np.zeros((m, nb + l * m))  # row j: the exact static gain of channel (o, j)
        if resolvent is not None:
            for j in range(m):
                G[j, np.arange(n) * m + j] = resolvent[o]
                G[j, nb + o * m + j] = 1.0
        rows, values = post.constraints[o]
        for row, value in zip(rows, values):
            per_channel = row.reshape(f, m)
            is_gain = resolvent is not None and f > 1 and np.allclose(per_channel, per_channel[0])
            hard_C.append(per_channel[0] @ G if is_gain else row @ J)
            hard_d.append(value)
    Ch = np.vstack(hard_C) if hard_C else np.zeros((0, nb + l * m))
    x = _constrained_lstsq(np.vstack(rows_H), np.concatenate(rows_g), Ch, np.asarray(hard_d, dtype=float))
    return x[:nb].reshape(n, m), x[nb:].reshape(l, m)


@register_estimator("p4sid", structure="order n", data_forms=("iodata", "arrays", "chunks"))
def p4sid(
    data: Any,
    order: int,
    *,
    prior: Sequence[Prior] | Prior = (),
    future: int = 20,
    past: int | None = None,
    Ts: float | None = None,
    execution: Execution | None = None,
) -> P4sidEstimate:
    """Identify a state-space model with prior information on its impulse response (seed Sec. 2.4).

    Parameters
    ----------
    data : IOData, tuple (y, u), or a chunk source
        As for :func:`plantwise.identify.subspace_id`; only the block-Hankel Gram is formed.
    order : int
        State dimension n; at most min(l r, m (f - 1 - r)) with r = (f - 1) // 2.
    prior : Prior or sequence of Prior
        :mod:`plantwise.identify.priors` descriptions; none gives an ordinary (weighted)
        subspace estimate.
    future : int, default 20
        Future window f (>= 3); the Markov parameters h_0..h_{f-1} are estimated, so gain
        priors need f * Ts beyond the settling time.
    past : int, optional
        Past window p <= f (default f): samples of past inputs and outputs that carry the
        predictor's state; a few times the order suffices, and a short one keeps more degrees
        of freedom on short records.
    Ts : float, optional
        Sample time (default: the data's, else 1).
    execution : Execution, optional
        Chunk size, Dask client/scheduler/local cluster and progress bar of the Gram pass.

    Returns
    -------
    P4sidEstimate
        ``model`` (StateSpace), ``posterior`` (mean and covariance of the Markov parameters),
        ``prior``, ``covariance`` (the posterior covariance with names ``h{k}[y,u]``),
        ``diagnostics`` (hyperparameters per output, Hankel columns, windows) and
        ``provenance`` (options with the prior's descriptions; loss and fit of the realized
        model's simulation errors from a zero state, for a chunk source from a second serial
        pass; n (m + l) + l m parameters for FPE/AIC).

    Raises
    ------
    ModelError
        An order beyond what the future window allows, contradictory hard priors, a prior naming
        a channel the data do not have.
    ExcitationError
        Data and prior together leave the impulse response undetermined.
    InsufficientDataError
        Records shorter than twice the future window.
    DataError
        NaN or inf in the data.

    References
    ----------
    P. Trnka and V. Havlena, "Subspace like identification incorporating prior information",
    Automatica 45(4), 1086-1091, 2009.
    """
    priors = (prior,) if isinstance(prior, Prior) else tuple(prior)
    for p in priors:
        if not isinstance(p, Prior):
            raise ModelError(f"prior entries must be plantwise.identify.priors objects; got {type(p).__name__}.")
    execution = as_execution(execution)
    future = check_order(future, "future", 3)
    order = check_order(order, "order", 1)
    if isinstance(data, tuple):
        data = as_iodata(data)
    gram = hankel_gram(as_chunk_source(data), future, execution=execution)
    check_finite_gram(gram.gram, data)
    m, l = gram.n_inputs, gram.n_outputs
    r = (future - 1) // 2
    limit = min(l * r, m * (future - 1 - r))
    if order > limit:
        raise ModelError(f"order {order} is larger than the future window {future} allows (at most {limit} for "
                         f"{m} inputs and {l} outputs); lengthen the future window.")
    in_memory = isinstance(data, IOData)
    if Ts is None:
        Ts = data.Ts if in_memory else 1.0
    post = markov_posterior(gram, priors, Ts=Ts, past=past,
                            input_names=data.input_names if in_memory else None,
                            output_names=data.output_names if in_memory else None)
    A, B, C, D = _realize(post, order, priors)
    model = StateSpace(A, B, C, D, Ts=Ts, input_names=post.layout.inputs, output_names=post.layout.outputs)
    names = [f"h{k}[{y},{u}]" for y in post.layout.outputs for k in range(future) for u in post.layout.inputs]
    options = {"order": order, "future": future, "past": past, "Ts": Ts, "prior": list(priors)}
    diagnostics = {"hyperparameters": post.hyperparameters, "n_columns": post.n_columns, "future": future,
                   "past": future if past is None else past}
    return make_estimate(
        "p4sid", options, data, model, n_params=order * (m + l) + l * m,
        **state_space_figures(data, model, None, execution),
        covariance=ParameterCovariance(linalg.block_diag(*post.covariance), names), noise=NoiseDescription(),
        diagnostics=diagnostics, cls=P4sidEstimate, posterior=post, prior=priors,
    )
