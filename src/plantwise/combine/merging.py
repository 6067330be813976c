"""Merging models of one unit by equivalent data (seed Sec. 2.2, [HPL2]).

A model theta ~ N(theta_hat, s^2 P) of ARX/FIR structure is described by
"equivalent data": a regressor Z with the model's own lag structure and a right
hand side b with Z^T Z = P^-1 and Z theta_hat = b. Such data can be re-ordered
into the regressor of any target structure, stacked over models with weights
1 / s_i^2 and solved by weighted least squares, which for one common structure
is exactly the inverse-covariance weighted mean of the parameters.

Two constructions (:func:`equivalent_data`). "segments": Z = Q R with
P^-1 = R^T R and Q with orthonormal columns; each row of Z becomes one short
noise-free segment (its lagged outputs and inputs are the row's entries, the last
output the model's prediction phi^T theta_hat), exact but with arbitrary spectral
content, so it merges poorly into other structures. "spectral" (default): a
multisine record through the model whose input powers on a frequency grid are
fitted to P^-1 by non-negative least squares, i.e. the excitation spectrum the
information in P came from, and segments for the positive semidefinite rest, so
Z^T Z = P^-1 still holds to rounding.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import linalg, optimize, stats

from plantwise.errors import InsufficientDataError, ModelError, NumericalError, PlantwiseWarning
from plantwise.linalg.markov import markov_parameters
from plantwise.models import ARX, FIR, OE, FrequencyResponse, Provenance, StateSpace
from plantwise.validation import check_array_size, check_order, check_orders_per_input, check_rng

__all__ = [
    "EquivalentData",
    "equivalent_data",
    "Consistency",
    "MergeResult",
    "merge",
    "merge_floor",
    "merge_parameters",
    "merge_frequency",
    "merge_outputs",
    "fir_from_statespace",
]

_GRAM_TOL = 1e-8


@dataclass(frozen=True)
class EquivalentData:
    """Equivalent data of one model: one segment per regressor row.

    Attributes
    ----------
    y : ndarray (rows, span + 1)
        Output samples of each segment, oldest first; the last one is the model's prediction.
    u : ndarray (rows, span + 1, m)
        Input samples of each segment.
    Z, b : ndarray
        The regressor in the model's own structure and the right-hand side.
    gram_error : float
        ||Z^T Z - P^-1|| / ||P^-1|| (Frobenius).
    consistency_error : float
        max |Z theta_hat - b| relative to max |b|.
    record_y, record_u : ndarray or None
        With ``method="spectral"``: one continuous record (multisine input, the model's exact
        output) carrying the part of P^-1 that band-limited excitation explains.
    record_share : float
        Fraction of trace(P^-1) carried by the record (the rest by the segments).
    """

    y: np.ndarray
    u: np.ndarray
    Z: np.ndarray
    b: np.ndarray
    gram_error: float
    consistency_error: float
    record_y: np.ndarray | None = None
    record_u: np.ndarray | None = None
    record_share: float = 0.0

    @property
    def span(self) -> int:
        return self.y.shape[1] - 1

    def rows(self, na: int, nb: Sequence[int], nk: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """Regressor and right-hand side of these data in another ARX/FIR structure."""
        Z = _regressor_rows(self.y, self.u, na, nb, nk)
        b = self.y[:, -1]
        if self.record_y is None:
            return Z, b
        from plantwise.identify.arx import arx_regressor

        phi, target = arx_regressor(self.record_y, self.record_u, na, nb, nk)
        start = self.record_y.size - target.size
        skip = max(0, self.span - start)  # rows whose lags reach before the record's own start
        return np.vstack([phi[skip:], Z]), np.concatenate([target[skip:], b])


def _lags(na: int, nb: Sequence[int], nk: Sequence[int]) -> int:
    return max([na] + [k + b - 1 for k, b in zip(nk, nb) if b > 0] + [0])


def _check_model(model: Any) -> ARX:
    if not isinstance(model, ARX):
        raise ModelError(
            f"merging works on ARX and FIR models; got {type(model).__name__}. Convert other models to an "
            "ARX/FIR description with covariance first."
        )
    if not model.has_covariance:
        raise ModelError("a model to merge needs its parameter covariance (theta ~ N(theta, s^2 P)).")
    return model


def _regressor_rows(y: np.ndarray, u: np.ndarray, na: int, nb: Sequence[int], nk: Sequence[int]) -> np.ndarray:
    """The regressor row at the last sample of every segment: [-y(t-1)..-y(t-na), u_j(t-nk_j-i)..]."""
    t = y.shape[1] - 1
    cols = [-y[:, t - i] for i in range(1, na + 1)]
    for j, (k, b) in enumerate(zip(nk, nb)):
        cols += [u[:, t - k - i, j] for i in range(b)]
    return np.column_stack(cols) if cols else np.zeros((y.shape[0], 0))


def _psd_sqrt(M: np.ndarray) -> np.ndarray:
    w, V = linalg.eigh((M + M.T) / 2)
    return (V * np.sqrt(np.maximum(w, 0.0))) @ V.T


def _spectral_record(model: ARX, P_inv: np.ndarray, length: int, span: int, gen: np.random.Generator,
                     n_frequencies: int, exact: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A multisine record whose regressor Gram explains as much of P^-1 as band-limited inputs can.

    The input power at each grid frequency and input is found by non-negative least squares on
    the realized Grams of single-sinusoid records through the model (so finite length and start-up
    transients are accounted for). With ``exact`` the record is then scaled so that P^-1 minus its
    Gram stays positive semidefinite, for segments to carry the rest exactly.
    """
    from plantwise.identify.arx import arx_regressor

    theta = np.pi * (np.arange(n_frequencies) + 0.5) / n_frequencies
    d, m = P_inv.shape[0], model.n_inputs
    iu = np.triu_indices(d)
    t = np.arange(length + span)
    skip = span - _lags(model.na, model.nb, model.nk)
    phases = gen.uniform(0, 2 * np.pi, (m, n_frequencies))

    def gram_of(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        y = model.simulate(u)
        phi = arx_regressor(y, u, model.na, model.nb, model.nk)[0][skip:]
        return phi.T @ phi, y

    design = np.zeros((iu[0].size, m * n_frequencies))
    for j in range(m):
        for k in range(n_frequencies):
            u = np.zeros((t.size, m))
            u[:, j] = np.cos(theta[k] * t + phases[j, k])
            design[:, j * n_frequencies + k] = gram_of(u)[0][iu]
    power = optimize.nnls(design, P_inv[iu])[0].reshape(m, n_frequencies)
    u = np.stack([(np.sqrt(power[j]) * np.cos(np.outer(t, theta) + phases[j])).sum(axis=1) for j in range(m)], axis=1)
    gram, y = gram_of(u)
    if exact:
        root_inv = linalg.inv(_psd_sqrt(P_inv))
        peak = float(np.max(linalg.eigvalsh(root_inv @ gram @ root_inv))) if np.any(gram) else 0.0
        scale2 = 1.0 if peak == 0 else min(1.0, 0.98 / peak)
    else:
        scale2 = float(np.sum(P_inv * gram) / max(np.sum(gram * gram), 1e-300))
    return np.sqrt(scale2) * y, np.sqrt(scale2) * u, scale2 * gram


def equivalent_data(
    model: ARX,
    length: int = 50,
    span: int | None = None,
    rng: np.random.Generator | int = 0,
    method: str = "spectral",
    n_frequencies: int = 32,
    exact: bool = True,
    spectrum: Any = None,
) -> EquivalentData | Any:
    """Equivalent data of an ARX/FIR model: Z^T Z = P^-1, Z theta_hat = b (seed Sec. 2.2).

    Parameters
    ----------
    model : ARX or FIR
        A MISO model with a normalized covariance P.
    length : int
        ``method="segments"``: number of regressor rows (at least the number of parameters);
        ``"spectral"``: length of the multisine record.
    span : int, optional
        Number of past samples in each segment (default: the model's largest lag); a longer
        span lets the data be re-ordered into structures with longer lags.
    rng : Generator or int
        Source of the orthonormal factor and the multisine phases.
    method : {"spectral", "segments", "band"}
        ``"band"``: band-limited records (:func:`plantwise.combine.band.band_data`, which this
        returns: sinusoids inside the recorded excitation band, the model's steady-state
        responses, powers fitted to the noise-free blocks of P^-1; any LTI source).
        ``"segments"``: one short noise-free segment per row of Z = Q R (P^-1 = R^T R), exact but
        with arbitrary spectral content. ``"spectral"`` (default): first a multisine record
        through the model, its input powers on a frequency grid fitted by non-negative least
        squares to P^-1 (so the record's spectrum is the one the information in P came from),
        then segments for the positive semidefinite rest, so the match stays exact.
    n_frequencies : int
        Size of the frequency grid of the spectral record.
    exact : bool
        With ``method="spectral"``: add the segments so that Z^T Z = P^-1 to rounding (default);
        False keeps only the record, scaled to match P^-1 in least squares, and reports the
        mismatch in ``gram_error`` (its spectrum stays realistic all through).
    spectrum : ExcitationSpectrum or dict, optional
        With ``method="band"``: the excitation of the model's data (default its provenance's).

    Returns
    -------
    EquivalentData or BandData
        The segments (and, for ``"spectral"``, the record), the regressor Z and right-hand side b
        in the model's own structure, and the relative errors of Z^T Z = P^-1 and Z theta_hat = b;
        for ``"band"`` the :class:`plantwise.combine.band.BandData`.

    Raises
    ------
    InsufficientDataError
        ``length`` below the number of parameters.
    NumericalError
        P is singular, or the construction misses Z^T Z = P^-1 by more than 1e-8.
    """
    if method == "band":
        from plantwise.combine.band import band_data

        return band_data(model, spectrum)
    model = _check_model(model)
    if method not in ("spectral", "segments"):
        raise ModelError(f"method must be 'spectral', 'segments' or 'band'; got {method!r}.")
    if method == "segments" and not exact:
        raise ModelError("segments are exact by construction; exact=False applies to method='spectral'.")
    d = model.n_params
    length = check_order(length, "length", 1)
    if length < d:
        raise InsufficientDataError(
            f"length {length} is below the {d} parameters of the model: equivalent data need at least "
            f"{d} rows for Z^T Z = P^-1 to hold; pass length >= {d}."
        )
    lag = _lags(model.na, model.nb, model.nk)
    span = lag if span is None else check_order(span, "span", lag)
    m = model.n_inputs
    check_array_size((max(length, d), span + 1, m + 1), f"equivalent data of span {span} and length {length}")
    P = model.normalized_covariance
    try:
        P_inv = linalg.inv(P)
        linalg.cholesky(P_inv)
    except (linalg.LinAlgError, ValueError):
        raise NumericalError(
            "the model's normalized covariance P is singular or not positive definite; equivalent data need "
            "P^-1 (a model with an unidentifiable parameter cannot be merged)."
        ) from None
    gen = check_rng(rng)
    record_y = record_u = None
    rest = P_inv
    if method == "spectral":
        record_y, record_u, record_gram = _spectral_record(model, P_inv, length, span, gen, n_frequencies, exact)
        rest = P_inv - record_gram if exact else np.zeros_like(P_inv)
    rows = length if method == "segments" else (d if exact else 0)
    if rows:
        Z_seg = linalg.qr(gen.standard_normal((rows, d)), mode="economic")[0] @ _psd_sqrt(rest)
    else:
        Z_seg = np.zeros((0, d))
    y = np.zeros((rows, span + 1))
    u = np.zeros((rows, span + 1, m))
    t = span
    for i in range(1, model.na + 1):
        y[:, t - i] = -Z_seg[:, i - 1]
    col = model.na
    for j, (k, nb) in enumerate(zip(model.nk, model.nb)):
        for i in range(nb):
            u[:, t - k - i, j] = Z_seg[:, col]
            col += 1
    y[:, t] = Z_seg @ model.parameters
    eq = EquivalentData(y, u, Z_seg, y[:, t], 0.0, 0.0, record_y, record_u,
                        0.0 if record_y is None else float(np.trace(P_inv - rest) / np.trace(P_inv)))
    Z, b = eq.rows(model.na, model.nb, model.nk)
    gram_error = float(np.linalg.norm(Z.T @ Z - P_inv) / np.linalg.norm(P_inv))
    consistency = float(np.max(np.abs(Z @ model.parameters - b), initial=0.0) / max(np.max(np.abs(b), initial=0.0), 1e-300))
    if gram_error > _GRAM_TOL and (exact or method == "segments"):
        raise NumericalError(
            f"equivalent data miss Z^T Z = P^-1 by {gram_error:.2e} (relative); P is too ill-conditioned "
            "for an exact construction."
        )
    return EquivalentData(y, u, Z, b, gram_error, consistency, record_y, record_u, eq.record_share)


@dataclass(frozen=True)
class Consistency:
    """Chi-square test that the merged models agree within their uncertainty (as MATLAB's merge).

    ``scale`` = max(1, statistic/dof) inflates the merged covariance when they do not agree;
    ``consistent`` is ``p_value >= level``.

    Attributes
    ----------
    statistic : float
        Weighted residual sum of the stacked equivalent data at the merged estimate,
        ~ chi^2(dof) if the sources describe one system.
    dof : float
        Degrees of freedom: the sources' parameters minus the target's for exact equivalent data;
        with band-limited data the effective degrees of freedom of the residual's distribution
        under the sources' covariances (``statistic`` is then scaled to match chi^2(dof)).
    p_value : float
        Upper tail probability of ``statistic``.
    level : float
        Significance level of the test.
    """

    statistic: float
    dof: float
    p_value: float
    level: float

    @property
    def consistent(self) -> bool:
        return self.dof <= 0 or self.p_value >= self.level

    @property
    def scale(self) -> float:
        return max(1.0, self.statistic / self.dof) if self.dof > 0 else 1.0


@dataclass(frozen=True)
class MergeResult:
    """The merged model, the consistency test and what the sources could give at best.

    Attributes
    ----------
    model : ARX or FIR
        The merged model, covariance s^2 P with s^2 = 1, provenance listing the sources.
    consistency : Consistency
        Chi-square test of the sources' agreement.
    floor : ARX, FIR or None
        The floor: the target fitted to infinite-length records of every source at its
        recorded spectrum times its samples, weighted 1/s_i^2 (:func:`merge_floor`); None
        when a source has no spectrum.
    floor_gap : float or None
        RMS over frequency of the merged response minus the floor's, relative to the floor's
        RMS: how far the merge is from what the sources allow.
    passes : int
        Steiglitz-McBride passes taken (0 without re-fitting).
    """

    model: ARX
    consistency: Consistency
    floor: ARX | None = None
    floor_gap: float | None = None
    passes: int = 0

    def scaled_model(self) -> ARX:
        """The merged model with its covariance scaled by the consistency factor."""
        m = self.model
        return m.with_parameters(m.parameters, covariance=self.consistency.scale * m.normalized_covariance,
                                 noise_variance=1.0, provenance=m.provenance)


def _common(models: Sequence[Any], arx_only: bool = True) -> list[Any]:
    if arx_only:
        models = [_check_model(m) for m in models]
    if len(models) < 2:
        raise ModelError("merge needs at least two models.")
    for k, mdl in enumerate(models):
        if not hasattr(mdl, "freqresp") or not getattr(mdl, "Ts", None):
            raise ModelError(f"source {k} ({type(mdl).__name__}) is not a discrete-time LTI model.")
    ts = {m.Ts for m in models}
    if len(ts) > 1:
        raise ModelError(f"the models have different sample times {sorted(ts)}; resample them to one Ts first.")
    if len({m.n_inputs for m in models}) > 1:
        raise ModelError("the models have different numbers of inputs; merge models of the same unit only.")
    return list(models)


def _weights(models: Sequence[Any], weights: Sequence[float] | None) -> list[float]:
    if weights is not None:
        w = [float(x) for x in weights]
        if len(w) != len(models) or not all(np.isfinite(x) and x > 0 for x in w):
            raise ModelError(f"weights must be {len(models)} finite positive numbers; got {weights!r}.")
        return w
    out = []
    for k, mdl in enumerate(models):
        s2 = getattr(mdl, "noise_variance", None)
        if s2 is None or not np.isfinite(s2) or s2 <= 0:
            raise ModelError(
                f"source {k} has noise variance {s2!r}: its weight 1/s^2 is undefined; pass weights= for every source."
            )
        out.append(1.0 / float(s2))
    return out


def _target(structure: tuple[int, Any, Any] | None, first: Any, m: int) -> tuple[int, list[int], list[int]]:
    if structure is None:
        if not isinstance(first, ARX):
            raise ModelError("give the target structure (na, nb, nk) when the first source is not ARX/FIR.")
        return first.na, list(first.nb), list(first.nk)
    if len(structure) != 3:
        raise ModelError(f"structure must be (na, nb, nk); got {structure!r}.")
    return (check_order(structure[0], "na", 0), list(check_orders_per_input(structure[1], m, "nb", 0)),
            list(check_orders_per_input(structure[2], m, "nk", 0)))


def _solve(rows: list[np.ndarray], rhs: list[np.ndarray], d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    Z, b = np.vstack(rows), np.concatenate(rhs)
    gram = Z.T @ Z
    if d and np.linalg.matrix_rank(gram) < d:
        raise NumericalError(
            "the equivalent data do not determine the target structure (rank-deficient regressor); "
            "choose a target closer to the sources or fewer parameters, or check that the sources' "
            "excitation bands cover what the target needs."
        )
    theta = linalg.solve(gram, Z.T @ b, assume_a="pos") if d else np.zeros(0)
    return theta, Z @ theta - b, gram


def _arx(theta: np.ndarray, na: int, nb: Sequence[int], nk: Sequence[int], cov: np.ndarray, first: Any,
         provenance: Provenance | None) -> ARX:
    splits = np.cumsum([na, *nb])
    b_polys = [theta[splits[j]: splits[j + 1]] for j in range(len(nb))]
    kwargs = dict(nk=list(nk), Ts=first.Ts, noise_variance=1.0, covariance=(cov + cov.T) / 2,
                  input_names=first.input_names, output_names=first.output_names, provenance=provenance)
    return FIR(b=b_polys, **kwargs) if na == 0 else ARX(a=np.r_[1.0, theta[:na]], b=b_polys, **kwargs)


def _refit(band: list[tuple[float, Any]], fixed: tuple[list[np.ndarray], list[np.ndarray]], na: int,
           nb: Sequence[int], nk: Sequence[int], passes: int, a_filter: np.ndarray | None = None
           ) -> _Fit:
    """Least squares on the stacked rows; then up to ``passes`` Steiglitz-McBride passes (band rows filtered by 1/A)."""
    d = na + sum(nb)
    taken = 0
    while True:
        rows, rhs = list(fixed[0]), list(fixed[1])
        for weight, data in band:
            Z_t, b_t = data.rows(na, nb, nk, a_filter)
            rows.append(np.sqrt(weight) * Z_t)
            rhs.append(np.sqrt(weight) * b_t)
        theta, residual, gram = _solve(rows, rhs, d)
        fit = _Fit(theta, residual, gram, np.vstack(rows), taken, a_filter)
        if taken >= passes or na == 0 or not band:
            return fit
        new_a = np.r_[1.0, theta[:na]]
        if np.any(np.abs(np.roots(new_a)) >= 1.0):
            return fit  # an unstable A cannot filter; keep the last fit
        if a_filter is not None and np.max(np.abs(new_a - a_filter)) <= 1e-10 * np.max(np.abs(new_a)):
            return fit
        a_filter = new_a
        taken += 1


@dataclass(frozen=True)
class _Fit:
    theta: np.ndarray
    residual: np.ndarray
    gram: np.ndarray
    Z: np.ndarray  # the weighted rows, fixed sources first, then band sources in order
    passes: int
    a_filter: np.ndarray | None


def _propagated(fit: _Fit, fixed_models: list[tuple[float, Any, np.ndarray]], band_models: list[tuple[float, Any, Any]],
                na: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The merged covariance and Sigma R^T R (for the test), propagated from the sources' covariances.

    The merged theta solves ``N theta = Z^T W b``; to first order ``d theta = N^-1 Z^T W d(b - Z theta)``,
    with the residual's sensitivity to each source's parameters (band rows: through G; exact rows:
    ``b = Z theta_i``). None when a band source has no covariance (its rows then count as data).
    """
    from plantwise.combine.band import residual_sensitivity, response_jacobian

    blocks = []  # per source: sqrt(w) d(residual)/d theta_i and s_i^2 P_i
    for weight, model, Z_t in fixed_models:
        blocks.append((np.sqrt(weight) * Z_t, model.covariance))
    a = np.r_[1.0, fit.theta[:na]]
    for weight, model, data in band_models:
        J = response_jacobian(model, data)
        if J is None:
            return None
        blocks.append((np.sqrt(weight) * residual_sensitivity(data, J, a, fit.a_filter), model.covariance))
    E = linalg.block_diag(*[S for S, _ in blocks])
    Sigma = linalg.block_diag(*[C for _, C in blocks])
    N_inv = linalg.inv(fit.gram)
    D = N_inv @ fit.Z.T @ E  # d theta / d (all source parameters)
    cov = D @ Sigma @ D.T
    R = E - fit.Z @ D  # d (weighted residual) / d (source parameters)
    # The residual's covariance is R Sigma R^T (rows x rows); its trace and Frobenius norm are those
    # of Sigma R^T R (parameters x parameters), which is all the test needs.
    return (cov + cov.T) / 2, Sigma @ (R.T @ R)


def merge_floor(models: Sequence[Any], structure: tuple[int, Any, Any] | None = None,
                spectra: Sequence[Any] | None = None, weights: Sequence[float] | None = None) -> ARX | None:
    """The floor of a merge: the target fitted to every source's records at its recorded spectrum times N_i.

    Parameters
    ----------
    models : sequence of models
        The sources (ARX, FIR, OE, BJ, ARMAX or StateSpace), as for :func:`merge`.
    structure : (na, nb, nk), optional
        The target ARX/FIR structure (default the first source's).
    spectra : sequence of ExcitationSpectrum or None, optional
        Per source, its excitation (default the one in its provenance).
    weights : sequence of float, optional
        Per source, instead of 1 / s_i^2.

    Returns
    -------
    ARX, FIR or None
        The infinite-length, information-weighted merge (its covariance is the inverse of the
        stacked information); None when a source has no spectrum.

    Notes
    -----
    Seed Sec. 2.2. With a source's own spectrum and its N samples, the records carry what an
    infinitely long experiment of that spectrum through the source would: no merge of these
    sources into this structure can do better in expectation.
    """
    from plantwise.combine.band import floor_data

    models = _common(models, arx_only=False)
    spectra = [None] * len(models) if spectra is None else list(spectra)
    na, nb, nk = _target(structure, models[0], models[0].n_inputs)
    band = []
    for weight, model, spectrum in zip(_weights(models, weights), models, spectra):
        data = floor_data(model, spectrum)
        if data is None:
            return None
        band.append((weight, data))
    fit = _refit(band, ([], []), na, nb, nk, 0)
    return _arx(fit.theta, na, nb, nk, linalg.pinv(fit.gram), models[0],
                Provenance(method="merge_floor", options={"structure": [na, list(nb), list(nk)]}))


def _floor_gap(merged: ARX, floor: ARX) -> float:
    omega = np.pi / merged.Ts * (np.arange(256) + 0.5) / 256
    g, g0 = merged.freqresp(omega).response, floor.freqresp(omega).response
    return float(np.sqrt(np.mean(np.abs(g - g0) ** 2)) / max(np.sqrt(np.mean(np.abs(g0) ** 2)), 1e-300))


def merge(
    models: Sequence[Any],
    structure: tuple[int, Any, Any] | None = None,
    length: int = 50,
    level: float = 0.01,
    strict: bool = False,
    rng: np.random.Generator | int = 0,
    method: str = "auto",
    *,
    spectra: Sequence[Any] | None = None,
    weights: Sequence[float] | None = None,
    steiglitz_mcbride: int | bool = 0,
    target: str = "arx",
) -> MergeResult:
    """Merge models of one unit by equivalent data and weighted least squares (seed Sec. 2.2).

    Parameters
    ----------
    models : sequence of models
        Sources with the same sample time and inputs: ARX/FIR with covariance (orders and
        delays may differ), or, with band-limited data, OE, BJ, ARMAX and state-space models.
    structure : (na, nb, nk), optional
        Target ARX/FIR structure; default: the first model's. With ``target="oe"``:
        ``(nf, nb, nk)``, per input.
    length : int
        Equivalent-data rows per model (exact and segment constructions).
    level : float
        Significance level of the consistency test.
    strict : bool
        Raise ModelError when the test rejects; otherwise warn.
    method : {"auto", "band", "spectral", "spectral-approximate", "segments"}
        Construction of the equivalent data. "auto" (default): the exact spectral construction
        (:func:`equivalent_data`) for a source whose structure is the target's, so the merge of
        identical structures is the inverse-covariance weighted mean; band-limited records
        (:func:`plantwise.combine.band.band_data`: sinusoids inside the source's recorded
        excitation band, its steady-state responses, powers fitted to the noise-free blocks of
        P^-1) for the others. "band": band-limited records for every source.
    spectra : sequence of ExcitationSpectrum or None, optional
        Per source, its excitation; default the one in its provenance. A source without one
        falls back to the band estimated from P^-1, with a warning.
    weights : sequence of float, optional
        Per-source weights replacing 1 / s_i^2.
    steiglitz_mcbride : int or bool
        Re-fit the target up to this many times (True: 10) with the band records filtered by
        1 / A of the last fit (Steiglitz & McBride 1965), which moves the ARX fit toward the
        output-error fit of the sources' responses; the passes taken are in ``passes``.
    target : {"arx", "oe"}
        The target's kind. "oe": ``y = sum_j B_j / F_j u_j + e`` fitted to every source's band
        records (Steiglitz-McBride passes, then Gauss-Newton on the output error, per input),
        its covariance propagated from the sources'; ``model`` is then an OE (convert it with
        ``to_statespace()`` for a state-space target) and ``floor`` is None.

    Returns
    -------
    MergeResult
        ``model``: ARX (FIR when na = 0) with covariance (s^2 = 1) and provenance listing the
        sources, their weights and constructions; ``floor`` and ``floor_gap`` (the floor
        diagnostic, :func:`merge_floor`); ``passes``.

    Raises
    ------
    ModelError
        Fewer than two sources, different sample times or inputs, a zero or undefined noise
        variance without ``weights``, a non-ARX source with a construction other than "band"
        or without a spectrum, or a rejected consistency test with ``strict``.
    NumericalError
        The equivalent data do not determine the target (e.g. bands that do not cover what it
        needs), or a source's covariance is singular.
    """
    from plantwise.combine.band import band_data

    if method not in ("auto", "band", "spectral", "spectral-approximate", "segments"):
        raise ModelError(
            f"method must be 'auto', 'band', 'spectral', 'spectral-approximate' or 'segments'; got {method!r}.")
    if target not in ("arx", "oe"):
        raise ModelError(f"target must be 'arx' or 'oe'; got {target!r}.")
    models = _common(models, arx_only=method in ("spectral", "spectral-approximate", "segments"))
    if target == "oe":
        return _merge_output_error(models, structure, spectra, weights, steiglitz_mcbride, level, strict)
    passes = _passes(steiglitz_mcbride, 0)
    length = check_order(length, "length", 1)
    spectra = [None] * len(models) if spectra is None else list(spectra)
    if len(spectra) != len(models):
        raise ModelError(f"spectra must have one entry per source ({len(models)}); got {len(spectra)}.")
    first = models[0]
    m = first.n_inputs
    na, nb, nk = _target(structure, first, m)
    check_array_size((na + sum(nb) + 1, na + sum(nb) + 1), f"a target of {na + sum(nb)} parameters")
    target_lag = _lags(na, nb, nk)
    gen = check_rng(rng)
    fixed: tuple[list[np.ndarray], list[np.ndarray]] = ([], [])
    band, sources, fixed_models, band_models = [], [], [], []
    for model, weight, spectrum in zip(models, _weights(models, weights), spectra):
        is_arx = isinstance(model, ARX)
        same = is_arx and (model.na, tuple(model.nb), tuple(model.nk)) == (na, tuple(nb), tuple(nk))
        kind = "band" if method == "band" or (method == "auto" and not same) else method
        info: dict[str, Any] = {"structure": getattr(model, "structure", type(model).__name__), "weight": weight,
                                "construction": kind,
                                "data_fingerprint": getattr(getattr(model, "provenance", None), "data_fingerprint",
                                                            None)}
        if is_arx:
            info.update(na=model.na, nb=list(model.nb), nk=list(model.nk))
        if kind == "band":
            data = band_data(_check_model(model) if is_arx else model, spectrum)
            band.append((weight, data))
            band_models.append((weight, model, data))
            info.update(spectrum=data.spectrum_source, frequencies=int(data.omega.size))
        else:
            _check_model(model)
            span = max(target_lag, _lags(model.na, model.nb, model.nk))
            exact = method in ("spectral", "segments") or method == "auto"
            eq = equivalent_data(model, max(length, model.n_params), span, rng=gen,
                                 method="segments" if kind == "segments" else "spectral", exact=exact)
            Z_t, b_t = eq.rows(na, nb, nk)
            fixed[0].append(np.sqrt(weight) * Z_t)
            fixed[1].append(np.sqrt(weight) * b_t)
            fixed_models.append((weight, model, Z_t))
            info["gram_error"] = eq.gram_error
        sources.append(info)
    d = na + sum(nb)
    fit = _refit(band, fixed, na, nb, nk, passes)
    theta, taken = fit.theta, fit.passes
    statistic = float(fit.residual @ fit.residual)
    propagated = _propagated(fit, fixed_models, band_models, na)
    if propagated is None:  # band rows of sources without covariance count as data
        cov = linalg.inv(fit.gram)
        consistency = _consistency(statistic, None, level, strict,
                                   float(sum(mdl.n_params for mdl in models if hasattr(mdl, "n_params")) - d))
    else:
        cov, M = propagated
        consistency = _consistency(statistic, M, level, strict)
    provenance = Provenance(method="merge", options={"structure": [na, list(nb), list(nk)], "length": length,
                                                     "method": method, "steiglitz_mcbride": taken},
                            sources=tuple(sources))
    merged = _arx(theta, na, nb, nk, cov, first, provenance)
    try:
        floor = merge_floor(models, (na, nb, nk), spectra, weights)
    except NumericalError:  # the recorded bands alone do not determine the target (exact data did)
        floor = None
    return MergeResult(merged, consistency, floor, None if floor is None else _floor_gap(merged, floor), taken)


def _merge_output_error(models: list[Any], structure: Any, spectra: Sequence[Any] | None,
                        weights: Sequence[float] | None, steiglitz_mcbride: int | bool, level: float,
                        strict: bool) -> MergeResult:
    """:func:`merge` into an output-error target (:mod:`plantwise.combine.output_error`)."""
    from plantwise.combine.band import band_data
    from plantwise.combine.output_error import fit_output_error

    first = models[0]
    m = first.n_inputs
    if structure is None or len(structure) != 3:
        raise ModelError("an output-error target needs structure=(nf, nb, nk), per input.")
    nf = list(check_orders_per_input(structure[0], m, "nf", 0))
    nb = list(check_orders_per_input(structure[1], m, "nb", 1))
    nk = list(check_orders_per_input(structure[2], m, "nk", 0))
    spectra = [None] * len(models) if spectra is None else list(spectra)
    passes = _passes(steiglitz_mcbride, 10)
    band, sources = [], []
    for model, weight, spectrum in zip(models, _weights(models, weights), spectra):
        data = band_data(model, spectrum)
        band.append((weight, data))
        sources.append({"structure": getattr(model, "structure", type(model).__name__), "weight": weight,
                        "construction": "band", "spectrum": data.spectrum_source,
                        "frequencies": int(data.omega.size)})
    b, f, residual, cov, M, taken = fit_output_error(band, models, nf, nb, nk, passes)
    consistency = _consistency(float(residual @ residual), M, level, strict)
    provenance = Provenance(method="merge", options={"structure": [nf, nb, nk], "target": "oe",
                                                     "steiglitz_mcbride": taken}, sources=tuple(sources))
    merged = OE(b=b, f=[np.r_[1.0, fj] for fj in f], nk=nk, Ts=first.Ts, noise_variance=1.0, covariance=cov,
                input_names=first.input_names, output_names=first.output_names, provenance=provenance)
    return MergeResult(merged, consistency, None, None, taken)


def _passes(value: int | bool, off: int) -> int:
    """Steiglitz-McBride passes: True is 10, False ``off``, else a non-negative integer (0 is ``off``)."""
    if value is True:
        return 10
    if value is False:
        return off
    passes = check_order(value, "steiglitz_mcbride", 0)
    return passes or off


def _consistency(statistic: float, M: np.ndarray | None, level: float, strict: bool,
                 dof: float | None = None) -> Consistency:
    """The chi-square test of a residual, warned or raised.

    With M = Sigma R^T R, whose powers have the traces of those of the residual's covariance
    R Sigma R^T under the sources' uncertainty, the statistic is referred to c chi^2(nu) with c
    and nu matching its first two moments (Satterthwaite): exactly chi^2(sum d_i - d) for exact
    equivalent data. Without, to chi^2(dof).
    """
    if M is not None:
        trace, trace2 = float(np.trace(M)), float(np.trace(M @ M))
        c = trace2 / trace if trace > 0 else 1.0
        statistic, dof = statistic / c, (trace * trace / trace2 if trace2 > 0 else 0.0)
    p_value = float(stats.chi2.sf(statistic, dof)) if dof > 0 else 1.0
    consistency = Consistency(statistic, dof, p_value, level)
    if not consistency.consistent:
        message = (f"the models disagree beyond their uncertainty (chi-square {statistic:.3g} on {dof:.3g} degrees "
                   f"of freedom, p = {p_value:.2g}); the merged covariance understates the error: use "
                   "MergeResult.scaled_model() or check the sources.")
        if strict:
            raise ModelError(message)
        warnings.warn(message, PlantwiseWarning, stacklevel=3)
    return consistency


def merge_parameters(models: Sequence[ARX]) -> tuple[np.ndarray, np.ndarray]:
    """Inverse-covariance weighted mean of identical-structure models (as MATLAB's ``merge``).

    Parameters
    ----------
    models : sequence of ARX or FIR
        At least two models of one structure with covariance, same sample time and inputs.

    Returns
    -------
    theta : ndarray, shape (d,)
        ``(sum Sigma_i^-1)^-1 sum Sigma_i^-1 theta_i``.
    covariance : ndarray, shape (d, d)
        ``(sum Sigma_i^-1)^-1``.
    """
    models = _common(models)
    ref = models[0]
    if any((mdl.na, mdl.nb, mdl.nk) != (ref.na, ref.nb, ref.nk) for mdl in models):
        raise ModelError("parameter-domain merging needs identical structures; use merge() for different ones.")
    try:
        info = [linalg.inv(mdl.covariance) for mdl in models]
        total = np.sum(info, axis=0)
        cov = linalg.inv(total)
    except linalg.LinAlgError:
        raise NumericalError(
            "a model's covariance is singular: the weighted mean needs every Sigma_i^-1 (a parameter with zero "
            "variance cannot be weighted); use merge(), or give the model a positive definite covariance."
        ) from None
    theta = cov @ np.sum([I @ mdl.parameters for I, mdl in zip(info, models)], axis=0)
    return theta, (cov + cov.T) / 2


def merge_frequency(models: Sequence[ARX], omega: Any) -> FrequencyResponse:
    """Frequency-domain merge: inverse-variance weighting of the frequency responses.

    Parameters
    ----------
    models : sequence of ARX or FIR
        At least two models with covariance, same sample time and inputs.
    omega : array_like
        Frequencies in rad/s.

    Returns
    -------
    FrequencyResponse
        The weighted mean response; the variance of each source response is the trace of its
        (Re, Im) covariance, and the merged covariance is diagonal with the merged variance
        split equally between Re and Im.
    """
    models = _common(models)
    responses = [mdl.freqresp(omega) for mdl in models]
    variances = [np.trace(r.covariance, axis1=-2, axis2=-1) for r in responses]
    weights = [1.0 / np.maximum(v, 1e-300) for v in variances]
    total = np.sum(weights, axis=0)
    merged = np.sum([w * r.response for w, r in zip(weights, responses)], axis=0) / total
    var = 1.0 / total
    cov = np.zeros(merged.shape + (2, 2))
    cov[..., 0, 0] = cov[..., 1, 1] = var / 2
    return FrequencyResponse(responses[0].omega, merged, cov)


def merge_outputs(models: Sequence[Sequence[ARX]], **options: Any) -> tuple[MergeResult, ...]:
    """Merge MIMO units output by output.

    Parameters
    ----------
    models : sequence of sequences of ARX
        ``models[k]`` holds the MISO models of experiment k, one per output (the ``.model`` of
        the estimates :func:`plantwise.identify.arx` returns for multi-output data); models are
        matched by output name.
    **options
        Passed to :func:`merge`.

    Returns
    -------
    tuple of MergeResult
        One per output, in the order of the first experiment's models.
    """
    if not models:
        raise ModelError("merge_outputs needs the per-output models of at least two experiments.")
    names = [m.output_names[0] for m in models[0]]
    results = []
    for name in names:
        group = []
        for k, per_output in enumerate(models):
            match = [m for m in per_output if m.output_names[0] == name]
            if not match:
                raise ModelError(f"experiment {k} has no model of output {name!r}; outputs must match.")
            group.append(match[0])
        results.append(merge(group, **options))
    return tuple(results)


def fir_from_statespace(model: StateSpace, input_covariance: Any, n_coefficients: int, output: int = 0) -> FIR:
    """FIR description (Markov parameters) of one output of a discrete-time state-space estimate, with covariance.

    Parameters
    ----------
    model : StateSpace
        A discrete-time model (e.g. a subspace estimate).
    input_covariance : array_like, shape (n m + l m, n m + l m)
        Covariance of [vec(B); vec(D)] (column-major), e.g.
        ``SubspaceEstimate.covariance.matrix`` of :func:`plantwise.identify.moesp`, conditional on A and C.
    n_coefficients : int
        Number of FIR coefficients per input (h_0 .. h_{nb-1}).
    output : int
        Index of the output to describe.

    Returns
    -------
    FIR
        ``nk = 0``, coefficients h_0 = D, h_k = C A^(k-1) B of the output (by
        :func:`plantwise.linalg.markov.markov_parameters`), sample time ``model.Ts``, covariance
        mapped exactly from ``input_covariance``.

    Raises
    ------
    ModelError
        The model is continuous-time (discretize it first), or ``input_covariance`` has the
        wrong shape.

    Notes
    -----
    Seed Sec. 2.2. h_k is linear in (B, D) for fixed A and C, so the covariance of
    [vec(B); vec(D)] maps exactly to the FIR coefficients; the uncertainty of A and C is not
    included. The FIR covariance has rank at most n m + l m: ``n_coefficients`` beyond that make
    it singular and such a model cannot give equivalent data.
    """
    if not isinstance(model, StateSpace):
        raise ModelError(f"fir_from_statespace needs a plantwise StateSpace; got {type(model).__name__}.")
    if model.Ts is None:
        raise ModelError(
            "fir_from_statespace needs a discrete-time model (FIR coefficients are per sample), but this one is "
            "continuous (Ts=None); discretize it first with model.discretize(Ts)."
        )
    A, B, C, D = (np.asarray(M.toarray() if hasattr(M, "toarray") else M, dtype=float)
                  for M in (model.A, model.B, model.C, model.D))
    n, m, l = A.shape[0], B.shape[1], C.shape[0]
    nb = check_order(n_coefficients, "n_coefficients", 1)
    if not 0 <= output < l:
        raise ModelError(f"output must be an index in 0..{l - 1}; got {output!r}.")
    cov = np.asarray(input_covariance, dtype=float)
    if cov.shape != (n * m + l * m,) * 2:
        raise ModelError(f"input_covariance must be ({n * m + l * m}, {n * m + l * m}) for vec(B), vec(D).")
    c_row = C[[output]]
    # h_k = (c A^(k-1)) B: the Markov parameters of (A, I, c) are the rows c A^(k-1) that B multiplies.
    rows = markov_parameters(A, np.eye(n), c_row, np.zeros((1, n)), nb)[:, 0, :]  # (nb, n)
    # J maps [vec(B); vec(D)] (column-major) to the coefficients [h_0..h_nb-1] of each input.
    J = np.zeros((m * nb, n * m + l * m))
    for j in range(m):
        J[j * nb, n * m + j * l + output] = 1.0
        J[j * nb + 1 : (j + 1) * nb, j * n : (j + 1) * n] = rows[1:]
    coeffs = markov_parameters(A, B, c_row, D[[output]], nb)[:, 0, :].T  # (m, nb)
    fir_cov = J @ cov @ J.T
    return FIR(b=list(coeffs), nk=0, Ts=model.Ts, noise_variance=1.0, covariance=(fir_cov + fir_cov.T) / 2,
               input_names=model.input_names, output_names=[model.output_names[output]],
               provenance=Provenance(method="fir_from_statespace", options={"n_coefficients": nb}))
