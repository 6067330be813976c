"""Merging into an output-error target: B_j / F_j fitted to the sources' band-limited records (seed Sec. 2.2).

The band records (:mod:`plantwise.combine.band`) drive one input at a time, so the fit separates
by input: for input j, ``sum_i w_i sum_k p_k / 2 |G_i(omega_k) - B_j / F_j|^2`` over the sinusoids
of that input. It starts from Steiglitz-McBride passes (the ARX fit of the records filtered by
1/F of the last pass) and ends with Gauss-Newton steps on the output error itself.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import linalg

from plantwise.combine.band import BandData, band_rows, q_inverse, residual_sensitivity, response_jacobian
from plantwise.errors import ConvergenceError, NumericalError

__all__ = ["fit_output_error"]

_GAUSS_NEWTON_STEPS = 30


def _input_part(data: BandData, j: int) -> BandData:
    on = data.inputs == j
    return BandData(data.omega[on], np.zeros(int(on.sum()), dtype=int), data.power[on], data.response[on], data.Ts,
                    1, data.spectrum_source)


def _ratio(b: np.ndarray, f: np.ndarray, nk: int, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """B(z) z^nk / F(z) and d/d[b, f_1..] at the points z (powers of q^-1)."""
    B = np.polynomial.polynomial.polyval(z, b) * z**nk
    F = np.polynomial.polynomial.polyval(z, np.r_[1.0, f])
    G = B / F
    jac = np.column_stack([z ** (nk + i) / F for i in range(b.size)] + [-G * z**i / F for i in range(1, f.size + 1)])
    return G, jac


def _stacked(parts: list[tuple[float, BandData]], b: np.ndarray, f: np.ndarray, nk: int
             ) -> tuple[np.ndarray, np.ndarray]:
    """Weighted output-error residuals (cos and sin rows) and their Jacobian in [b, f]."""
    res, jac = [], []
    for weight, data in parts:
        G, J = _ratio(b, f, nk, q_inverse(data.omega, data.Ts))
        amp = np.sqrt(weight * data.power / 2.0)
        r = amp * (data.response - G)
        Jw = -amp[:, None] * J
        res += [r.real, r.imag]
        jac += [Jw.real, Jw.imag]
    return np.concatenate(res), np.vstack(jac)


def _fit_input(parts: list[tuple[float, BandData]], nf: int, nb: int, nk: int, passes: int
               ) -> tuple[np.ndarray, np.ndarray, int]:
    """Steiglitz-McBride passes, then Gauss-Newton on the output error, for one input."""
    a_filter = None
    taken = 0
    for _ in range(max(passes, 1) + 1):
        rows, rhs = [], []
        for weight, data in parts:
            Z, y = band_rows(data.omega, data.inputs, data.power, data.response, data.Ts, 1, nf, [nb], [nk], a_filter)
            rows.append(np.sqrt(weight) * Z)
            rhs.append(np.sqrt(weight) * y)
        theta = linalg.lstsq(np.vstack(rows), np.concatenate(rhs))[0]
        new = np.r_[1.0, theta[:nf]]
        if nf == 0 or np.any(np.abs(np.roots(new)) >= 1.0):
            break
        if a_filter is not None and np.max(np.abs(new - a_filter)) <= 1e-10:
            break
        a_filter, taken = new, taken + 1
    f, b = theta[:nf], theta[nf:]
    loss = None
    for _ in range(_GAUSS_NEWTON_STEPS):
        r, J = _stacked(parts, b, f, nk)
        loss = float(r @ r) if loss is None else loss
        step = linalg.lstsq(J, -r)[0]
        for scale in (1.0, 0.5, 0.25, 0.125):
            b_new, f_new = b + scale * step[:nb], f + scale * step[nb:]
            if nf and np.any(np.abs(np.roots(np.r_[1.0, f_new])) >= 1.0):
                continue
            r_new = _stacked(parts, b_new, f_new, nk)[0]
            if r_new @ r_new <= loss:
                break
        else:
            break
        b, f, improvement = b_new, f_new, loss - float(r_new @ r_new)
        loss = float(r_new @ r_new)
        if improvement <= 1e-12 * max(loss, 1e-300):
            break
    return b, f, taken


def fit_output_error(band: Sequence[tuple[float, BandData]], models: Sequence[Any], nf: Sequence[int],
                     nb: Sequence[int], nk: Sequence[int], passes: int
                     ) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray, np.ndarray, np.ndarray, int]:
    """B_j, F_j per input, the residual, the propagated covariance (getpvec order), Sigma R^T R (for the
    chi-square test, as in :func:`plantwise.combine.merging.merge`) and the Steiglitz-McBride passes.

    Raises
    ------
    NumericalError
        The records of an input do not determine its B_j / F_j.
    ConvergenceError
        A source lacks the covariance the propagation needs.
    """
    m = len(nb)
    b_out, f_out, taken = [], [], 0
    for j in range(m):
        parts = [(w, _input_part(d, j)) for w, d in band]
        parts = [(w, d) for w, d in parts if d.omega.size]
        if sum(2 * d.omega.size for _, d in parts) < nb[j] + nf[j]:
            raise NumericalError(
                f"input {j}: the sources' bands hold too few sinusoids for B/F of {nb[j] + nf[j]} parameters; "
                "check that the sources' excitation bands cover what the target needs."
            )
        b, f, t = _fit_input(parts, nf[j], nb[j], nk[j], passes)
        b_out.append(b)
        f_out.append(f)
        taken = max(taken, t)
    # Propagation: d theta = N^-1 J^T d r, r = sqrt(w) amp (G_i - B/F), so dr/dtheta_i = sqrt(w) amp dG_i.
    d = sum(nb) + sum(nf)
    order = [slice(sum(nb[:j]), sum(nb[:j + 1])) for j in range(m)]
    f_cols = [slice(sum(nb) + sum(nf[:j]), sum(nb) + sum(nf[:j + 1])) for j in range(m)]
    J_rows, E_blocks, covs = [], [], []
    for (weight, data), model in zip(band, models):
        J_src = response_jacobian(model, data)
        if J_src is None:
            raise ConvergenceError("an output-error target needs every source's parameter covariance.")
        E_blocks.append(np.sqrt(weight) * residual_sensitivity(data, J_src, np.ones(1), None))
        covs.append(model.covariance)
        rows = np.zeros((2 * data.omega.size, d))
        for j in range(m):
            on = data.inputs == j
            if not np.any(on):
                continue
            _, J = _ratio(b_out[j], f_out[j], nk[j], q_inverse(data.omega[on], data.Ts))
            amp = np.sqrt(weight * data.power[on] / 2.0)
            Jw = amp[:, None] * J
            k = np.flatnonzero(on)
            rows[np.ix_(k, np.r_[np.arange(d)[order[j]], np.arange(d)[f_cols[j]]])] = Jw.real
            rows[np.ix_(k + data.omega.size, np.r_[np.arange(d)[order[j]], np.arange(d)[f_cols[j]]])] = Jw.imag
        J_rows.append(rows)
    J = np.vstack(J_rows)
    info = J.T @ J
    if np.linalg.matrix_rank(info) < d:
        raise NumericalError("the band records do not determine the output-error target (rank-deficient).")
    E = linalg.block_diag(*E_blocks)
    Sigma = linalg.block_diag(*covs)
    D = linalg.solve(info, J.T) @ E
    cov = D @ Sigma @ D.T
    R = E - J @ D  # the residual's sensitivity to the sources' parameters, at the fit
    residual = np.concatenate([_source_residual(w, dt, b_out, f_out, nk) for w, dt in band])
    return b_out, f_out, residual, (cov + cov.T) / 2, Sigma @ (R.T @ R), taken


def _source_residual(weight: float, data: BandData, b: Sequence[np.ndarray], f: Sequence[np.ndarray],
                     nk: Sequence[int]) -> np.ndarray:
    """sqrt(w) amp (G_i - B_j / F_j) of one source's sinusoids, cosine rows then sine rows."""
    fitted = np.zeros(data.omega.size, dtype=complex)
    for j in np.unique(data.inputs):
        on = data.inputs == j
        fitted[on] = _ratio(b[j], f[j], nk[j], q_inverse(data.omega[on], data.Ts))[0]
    r = np.sqrt(weight * data.power / 2.0) * (data.response - fitted)
    return np.concatenate([r.real, r.imag])
