"""Compiled inner loops of the residual bank and the change tests on blocks of samples.

Private module: :class:`plantwise.detect.BlockFilter` and the running states of
:mod:`plantwise.detect.changes` call these kernels with C-contiguous float64
arrays, channel- (or group-) major, after validating everything. Each kernel is
the per-sample recursion of the corresponding ``step`` method, run one channel
(or group, or filter block) at a time over the whole block, so that the state of
one recursion stays in registers and its samples are read contiguously.

Events (alarms) go into three buffers ``(sample, statistic, value)`` in the order
found (statistic by statistic); a kernel returns the number of events, and when
that exceeds the buffers the caller restores the state and runs it again with
larger ones (growing arrays inside the loop would slow it several times).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["chi_square", "cusum", "filter_blocks", "glr_variance"]


@njit(cache=True)
def _push(sample, which, value, size, k, c, stat):  # pragma: no cover - compiled
    """Record event number ``size`` if the buffers hold it; returns the new count of events."""
    if size < sample.size:
        sample[size], which[size], value[size] = k, c, stat
    return size + 1


@njit(cache=True)
def filter_blocks(sT, offsets, states, signals, residuals, F, G, H, J, x, out):  # pragma: no cover - compiled
    """Run independent small predictors ``x+ = F x + G s``, ``r = H x + J s`` over ``sT`` (n_s, T).

    Block b has the states ``states[offsets[b, 0]:offsets[b + 1, 0]]``, signals
    ``signals[offsets[b, 1]:...]`` and residuals ``residuals[offsets[b, 2]:...]``
    (indices into ``x``, the rows of ``sT`` and the rows of ``out``); its dense
    matrices are stored row-major from ``offsets[b, 3:7]`` in ``F``, ``G``, ``H``,
    ``J``. ``x`` (every state) is updated in place to the state after the block.

    The signal terms ``G s`` and ``J s`` of all samples are formed first (loops
    over contiguous samples, vectorized); only ``F x`` and ``H x`` remain in the
    recursion.
    """
    T = sT.shape[1]
    widest = 0
    for b in range(offsets.shape[0] - 1):
        widest = max(widest, offsets[b + 1, 0] - offsets[b, 0])
    V = np.empty((widest, T))
    xb = np.empty(widest)
    xn = np.empty(widest)
    for b in range(offsets.shape[0] - 1):
        s0, s1 = offsets[b, 0], offsets[b + 1, 0]
        g0, g1 = offsets[b, 1], offsets[b + 1, 1]
        r0, r1 = offsets[b, 2], offsets[b + 1, 2]
        n, m, p = s1 - s0, g1 - g0, r1 - r0
        f, g, h, j = offsets[b, 3], offsets[b, 4], offsets[b, 5], offsets[b, 6]
        for i in range(n):
            _signal_terms(V[i], G[g + i * m:g + (i + 1) * m], sT, signals[g0:g1])
        for i in range(p):
            _signal_terms(out[residuals[r0 + i]], J[j + i * m:j + (i + 1) * m], sT, signals[g0:g1])
        if n == 2:
            _recursion_2(V, out, residuals[r0:r1], F[f:f + 4], H[h:h + 2 * p], x, states[s0:s1])
            continue
        for i in range(n):
            xb[i] = x[states[s0 + i]]
        for k in range(T):
            for i in range(p):
                acc = 0.0
                for c in range(n):
                    acc += H[h + i * n + c] * xb[c]
                out[residuals[r0 + i], k] += acc
            for i in range(n):
                acc = V[i, k]
                for c in range(n):
                    acc += F[f + i * n + c] * xb[c]
                xn[i] = acc
            for i in range(n):
                xb[i] = xn[i]
        for i in range(n):
            x[states[s0 + i]] = xb[i]


@njit(cache=True)
def _signal_terms(row, coefficients, sT, signals):  # pragma: no cover - compiled
    """``row = sum_l coefficients[l] * sT[signals[l]]`` over the samples (contiguous, vectorized)."""
    row[:] = 0.0
    for l in range(signals.size):
        c = coefficients[l]
        if c != 0.0:
            src = sT[signals[l]]
            for k in range(row.size):
                row[k] += c * src[k]


@njit(cache=True)
def _recursion_2(V, out, rows, F, H, x, states):  # pragma: no cover - compiled
    """The recursion of a block with two states, unrolled (second-order units are the common case)."""
    f00, f01, f10, f11 = F[0], F[1], F[2], F[3]
    x0, x1 = x[states[0]], x[states[1]]
    v0, v1 = V[0], V[1]
    p = rows.size
    if p == 1:
        h0, h1 = H[0], H[1]
        row = out[rows[0]]
        for k in range(V.shape[1]):
            row[k] += h0 * x0 + h1 * x1
            x0, x1 = v0[k] + f00 * x0 + f01 * x1, v1[k] + f10 * x0 + f11 * x1
    else:
        for k in range(V.shape[1]):
            for i in range(p):
                out[rows[i], k] += H[2 * i] * x0 + H[2 * i + 1] * x1
            x0, x1 = v0[k] + f00 * x0 + f01 * x1, v1[k] + f10 * x0 + f11 * x1
    x[states[0]], x[states[1]] = x0, x1


@njit(cache=True)
def cusum(z, shift, h, up, down, stats, keep, sample, which, value):  # pragma: no cover - compiled
    """Two-sided CUSUM per channel of ``z`` (n, T); ``up``/``down`` updated in place.

    An alarmed channel restarts from zero at the next sample (as ``_CusumState.step``).
    With ``keep``, ``stats`` (n, T) receives the statistic of every sample.
    """
    n, T = z.shape
    drift = shift * shift / 2
    size = 0
    for c in range(n):
        a, b, hc = up[c], down[c], h[c]
        for k in range(T):
            v = shift * z[c, k]
            a = max(0.0, a + v - drift)
            b = max(0.0, b - v - drift)
            stat = max(a, b)
            if keep:
                stats[c, k] = stat
            if stat > hc:
                size = _push(sample, which, value, size, k, c, stat)
                a = 0.0
                b = 0.0
        up[c], down[c] = a, b
    return size


@njit(cache=True)
def chi_square(e, window, count, q, h, stats, keep, sample, which, value):  # pragma: no cover - compiled
    """Chi-square sums of ``e`` (groups, T) on consecutive windows; ``q`` updated in place.

    ``count`` samples of the current window have passed before the block (the
    same for every group), so the count after it is ``(count + T) % window``.
    """
    G, T = e.shape
    size = 0
    for g in range(G):
        acc, cnt = q[g], count
        for k in range(T):
            acc += e[g, k]
            cnt += 1
            if keep:
                stats[g, k] = acc
            if cnt == window:
                if acc > h[g]:
                    size = _push(sample, which, value, size, k, g, acc)
                acc = 0.0
                cnt = 0
        q[g] = acc
    return size


@njit(cache=True)
def _variance_statistic(q, end, cap, m):  # pragma: no cover - compiled
    """max over windows n = 2..cap ending at ``end`` of (n m / 2)(v - 1 - ln v), v = Q_n / (n m); 0 if none."""
    best = 0.0
    for n in range(2, cap + 1):
        nm = n * m
        v = (q[end] - q[end - n]) / nm
        g = nm / 2 * (v - 1.0 - np.log(max(v, 1e-300)))
        best = max(best, g)
    return best


@njit(cache=True)
def glr_variance(ext, window, count, dims, h, ends, lo, hi, stats, keep,
                 sample, which, value):  # pragma: no cover - compiled
    """Sliding-window GLR for a variance increase or decrease, per group of ``ext`` (groups, W + T).

    ``ext`` holds each group's last ``W`` sums of squares before the block, then
    the block's; ``count`` (updated in place) the samples since each group's last
    reset, at most W. Without ``keep``, samples whose windows' sums of squares stay
    inside the bounds ``lo``/``hi`` (``(len(ends), groups)``, from
    ``_GLRVarianceState._variance_bounds``) are skipped without logarithms.
    """
    G, total = ext.shape
    W = window
    T = total - W
    size = 0
    q = np.empty(total + 1)
    flag = np.empty(T, dtype=np.uint8)
    hits = np.empty(T, dtype=np.int64)
    for g in range(G):
        q[0] = 0.0
        for i in range(total):
            q[i + 1] = q[i] + ext[g, i]
        # The screen, vectorized over samples. Q_n and the bounds grow with n, so no window
        # is above its upper bound if Q_W <= hi_2, and none of lengths a..b below its lower
        # bound if Q_a >= lo_b (pairs of consecutive lengths in ``ends``). It holds for the
        # windows since a reset too, a subset of all.
        high = hi[0, g]
        for k in range(T):
            flag[k] = keep | (q[W + k + 1] - q[k + 1] > high)
        for i in range(ends.size - 1):
            a, low = ends[i], lo[i + 1, g]
            for k in range(T):
                flag[k] |= q[W + k + 1] - q[W + k + 1 - a] < low
        n = 0
        for k in range(T):
            hits[n] = k
            n += flag[k]
        # Exact statistics at the flagged samples; windows reach back to the sample after the
        # last reset (block-relative index ``last``).
        m = dims[g]
        last = -1 - count[g]
        for j in range(n):
            k = hits[j]
            stat = _variance_statistic(q, W + k + 1, min(W, k - last), m)
            if keep:
                stats[g, k] = stat
            if stat > h[g]:
                size = _push(sample, which, value, size, k, g, stat)
                last = k
        count[g] = min(W, T - 1 - last)
    return size
