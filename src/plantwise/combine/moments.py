"""Exact moments of products and convolutions of jointly Gaussian vectors (seed Sec. 2.3, [HPL2]).

The coefficients of an interconnection of polynomial models are sums of
convolutions of submodel coefficient vectors. For jointly Gaussian vectors the
mean and covariance of such products follow from Isserlis' theorem: every
moment of a Gaussian vector is a sum over pairings of its covariances, with the
means standing in for unpaired factors. :func:`gaussian_moment` computes the
whole moment tensor E[y_1 (x) ... (x) y_r] of affine functions y_j = L_j z + c_j
of one Gaussian z by Stein's recursion

    E[y_1 prod_{j>1} y_j] = E[y_1] E[prod_{j>1} y_j] + sum_{j>1} Cov(y_1, y_j) E[prod_{k!=1,j} y_k],

so the mean (order r) and covariance (order 2r) of a convolution of r vectors are
exact. The seed computes a chain a_1 * a_2 * ... by the "sequential use of the
two-vector result" (:func:`convolve_pair` applied again to the product and the next
vector, the product treated as Gaussian): that is exact when every next vector is
independent of those before it, and an approximation otherwise, because the
product of correlated Gaussian vectors is not Gaussian and its fourth moments are
not those Isserlis' theorem assumes. :func:`convolution_moments` offers both.
"""

from __future__ import annotations

import string
from collections.abc import Sequence
from typing import Any

import numpy as np

from plantwise.errors import DataError, ModelError
from plantwise.validation import check_covariance, check_finite

__all__ = [
    "gaussian_moment",
    "collapse_convolution",
    "convolve_pair",
    "product_cross_covariance",
    "convolution_moments",
]

Slot = tuple[np.ndarray, np.ndarray]


def gaussian_moment(slots: Sequence[Slot], mean: Any, cov: Any) -> np.ndarray:
    """The moment tensor E[y_1 (x) y_2 (x) ... (x) y_r] of affine functions of a Gaussian vector.

    Parameters
    ----------
    slots : sequence of (L_j, c_j)
        y_j = L_j z + c_j with L_j of shape (n_j, d) and c_j of shape (n_j,).
    mean, cov : array_like
        z ~ N(mean, cov), shapes (d,) and (d, d).

    Returns
    -------
    ndarray of shape (n_1, ..., n_r)
        Exact by Isserlis' theorem (Stein's recursion); the cost grows as (r - 1)!! in the
        number of slots, so it is meant for the few factors of one correlated group.

    Examples
    --------
    >>> import numpy as np
    >>> e = gaussian_moment([(np.eye(1), np.zeros(1))] * 4, [0.0], [[2.0]])
    >>> float(e[0, 0, 0, 0])  # E[z^4] = 3 sigma^4
    12.0
    """
    mu = np.asarray(mean, dtype=float)
    sigma = np.asarray(cov, dtype=float)
    means = [L @ mu + c for L, c in slots]
    covs = {(i, j): slots[i][0] @ sigma @ slots[j][0].T for i in range(len(slots)) for j in range(i + 1, len(slots))}
    return _moment(tuple(range(len(slots))), means, covs)


def _moment(index: tuple[int, ...], means: list[np.ndarray], covs: dict[tuple[int, int], np.ndarray]) -> np.ndarray:
    if not index:
        return np.ones(())
    first, rest = index[0], index[1:]
    letters = string.ascii_letters[: len(index)]
    out = np.einsum(f"{letters[0]},{letters[1:]}->{letters}", means[first], _moment(rest, means, covs))
    for pos, j in enumerate(rest, start=1):
        others = rest[:pos - 1] + rest[pos:]
        sub = letters[1:pos] + letters[pos + 1:]
        out = out + np.einsum(f"{letters[0]}{letters[pos]},{sub}->{letters}", covs[(first, j)],
                              _moment(others, means, covs))
    return out


def collapse_convolution(tensor: np.ndarray, groups: Sequence[int]) -> np.ndarray:
    """Sum a product tensor along anti-diagonals: axes grouped as ``groups`` become convolution axes.

    ``tensor[i_1, ..., i_r]`` holding products of coefficient i_1 of the first vector, ... is
    turned into the coefficients of their convolution (index i_1 + ... + i_r); with
    ``groups = (r, s)`` the first r axes and the next s axes collapse separately.

    Parameters
    ----------
    tensor : ndarray, shape (n_1, ..., n_r, ...)
        Products of coefficients, one axis per factor.
    groups : sequence of int
        Numbers of consecutive axes that form one convolution each.

    Returns
    -------
    ndarray
        One axis per group, of length sum of its axes' lengths minus (count - 1).
    """
    out = tensor
    axis = 0
    for size in groups:
        for _ in range(size - 1):
            a, b = out.shape[axis], out.shape[axis + 1]
            merged = np.zeros(out.shape[:axis] + (a + b - 1,) + out.shape[axis + 2:])
            for i in range(a):
                index = (slice(None),) * axis + (slice(i, i + b),)
                merged[index] += np.take(out, i, axis=axis)
            out = merged
        axis += 1
    return out


def _split_joint(mean: Any, cov: Any, sizes: Sequence[int]) -> tuple[np.ndarray, np.ndarray, list[slice]]:
    sizes = [int(s) for s in sizes]
    if any(s < 1 for s in sizes):
        raise ModelError(f"every vector needs at least one coefficient; got sizes {sizes}.")
    d = sum(sizes)
    mu = np.asarray(mean, dtype=float).ravel()
    if mu.size != d:
        raise DataError(f"mean must have {d} entries (the stacked vectors {sizes}); got {mu.size}.")
    check_finite(mu, "mean")
    sigma = check_covariance(cov, "cov", d)
    edges = np.cumsum([0, *sizes])
    return mu, sigma, [slice(int(edges[k]), int(edges[k + 1])) for k in range(len(sizes))]


def convolve_pair(mean: Any, cov: Any, sizes: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Exact mean and covariance of c = a * b (convolution) for jointly Gaussian a, b.

    Parameters
    ----------
    mean, cov : array_like
        Mean and covariance of the stacked vector [a; b], correlated in general.
    sizes : (n_a, n_b)

    Returns
    -------
    mean_c, cov_c : ndarray, shapes (n_a + n_b - 1,) and its square

    Notes
    -----
    E[a_i b_p] = mu_a,i mu_b,p + S_ab[i, p] and, third central moments of a Gaussian being
    zero, Cov(a_i b_p, a_j b_q) = mu_a,i mu_a,j S_bb[p, q] + mu_a,i mu_b,q S_ba[p, j]
    + mu_b,p mu_a,j S_ab[i, q] + mu_b,p mu_b,q S_aa[i, j] + S_aa[i, j] S_bb[p, q] + S_ab[i, q] S_ba[p, j]
    (Isserlis), summed along the anti-diagonals i + p = k, j + q = l.
    """
    mu, sigma, (ia, ib) = _split_joint(mean, cov, sizes)
    ma, mb = mu[ia], mu[ib]
    Saa, Sbb, Sab = sigma[ia, ia], sigma[ib, ib], sigma[ia, ib]
    mean_c = collapse_convolution(np.outer(ma, mb) + Sab, (2,))
    quad = (np.einsum("i,j,pq->ipjq", ma, ma, Sbb) + np.einsum("i,q,jp->ipjq", ma, mb, Sab)
            + np.einsum("p,j,iq->ipjq", mb, ma, Sab) + np.einsum("p,q,ij->ipjq", mb, mb, Saa)
            + np.einsum("ij,pq->ipjq", Saa, Sbb) + np.einsum("iq,jp->ipjq", Sab, Sab))
    cov_c = collapse_convolution(quad, (2, 2))
    return mean_c, (cov_c + cov_c.T) / 2


def product_cross_covariance(mean: Any, cov: Any, sizes: Sequence[int]) -> np.ndarray:
    """Cov(a * b, c) for jointly Gaussian a, b and further vectors c (stacked after them).

    Cov(a_i b_p, c_k) = mu_a,i S_bc[p, k] + mu_b,p S_ac[i, k] (the third central moment of a
    Gaussian vanishes), collapsed along i + p (seed Sec. 2.3).

    Parameters
    ----------
    mean, cov : array_like
        Mean and covariance of the stacked vector [a; b; c_1; ...].
    sizes : sequence of int
        Lengths of a, b, c_1, ... (at least three).

    Returns
    -------
    ndarray, shape (n_a + n_b - 1, n_c)
        n_c is the total size of the further vectors.
    """
    if len(sizes) < 3:
        raise ModelError("product_cross_covariance needs a, b and at least one further vector c.")
    mu, sigma, parts = _split_joint(mean, cov, sizes)
    ia, ib = parts[0], parts[1]
    ic = slice(parts[2].start, parts[-1].stop)
    tensor = np.einsum("i,pk->ipk", mu[ia], sigma[ib, ic]) + np.einsum("p,ik->ipk", mu[ib], sigma[ia, ic])
    return collapse_convolution(tensor, (2,))


def convolution_moments(mean: Any, cov: Any, sizes: Sequence[int], method: str = "exact") -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of a_1 * a_2 * ... * a_r for jointly Gaussian vectors.

    Parameters
    ----------
    mean, cov : array_like
        Mean and covariance of the stacked vector [a_1; ...; a_r].
    sizes : sequence of int
        Lengths of a_1, ..., a_r.
    method : {"exact", "sequential"}
        "exact": Isserlis' theorem on all r factors (moments of order r and 2r).
        "sequential": the seed's sequential use of :func:`convolve_pair`, carrying the exact
        cross-covariance of each partial product with the vectors still to come; exact when
        each vector is independent of the ones before it, an approximation otherwise (the
        partial product is not Gaussian).

    Returns
    -------
    mean, cov : ndarray
        Shapes (sum(sizes) - r + 1,) and its square (seed Sec. 2.3, Isserlis' theorem).

    Examples
    --------
    >>> import numpy as np
    >>> m, C = convolution_moments([1.0, 2.0, 3.0], np.diag([0.1, 0.2, 0.3]), (1, 1, 1))
    >>> float(m[0]), round(float(C[0, 0]), 6)
    (6.0, 6.966)
    """
    if method not in ("exact", "sequential"):
        raise ModelError(f"method must be 'exact' or 'sequential'; got {method!r}.")
    mu, sigma, parts = _split_joint(mean, cov, sizes)
    r = len(parts)
    if r == 1:
        return mu.copy(), sigma.copy()
    if method == "exact":
        eye = np.eye(mu.size)
        slots = [(eye[p], np.zeros(p.stop - p.start)) for p in parts]
        mean_c = collapse_convolution(gaussian_moment(slots, mu, sigma), (r,))
        second = collapse_convolution(gaussian_moment(slots + slots, mu, sigma), (r, r))
        cov_c = second - np.outer(mean_c, mean_c)
        return mean_c, (cov_c + cov_c.T) / 2
    # Sequential: [c; a_k; a_{k+1..r}] with c the partial product so far.
    m_c, rest_mean = mu[parts[0]], mu[parts[1].start:]
    joint = sigma.copy()
    for k in range(1, r):
        n_c, n_k = m_c.size, parts[k].stop - parts[k].start
        tail = rest_mean.size - n_k
        stacked_mean = np.r_[m_c, rest_mean]
        pair_mean, pair_cov = convolve_pair(stacked_mean[: n_c + n_k], joint[: n_c + n_k, : n_c + n_k], (n_c, n_k))
        if tail:
            cross = product_cross_covariance(stacked_mean, joint, (n_c, n_k, tail))
            tail_cov = joint[n_c + n_k:, n_c + n_k:]
            joint = np.block([[pair_cov, cross], [cross.T, tail_cov]])
        else:
            joint = pair_cov
        m_c, rest_mean = pair_mean, rest_mean[n_k:]
    return m_c, (joint + joint.T) / 2
