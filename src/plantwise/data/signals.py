"""Excitation signals for identification experiments, as MATLAB's ``idinput``.

References
----------
L. Ljung, *System Identification: Theory for the User*, 2nd ed., 1999, Sec. 13.3.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from plantwise.errors import DataError
from plantwise.validation import check_order, check_rng

__all__ = ["idinput"]

# Feedback taps (1-based) of maximum-length linear feedback shift registers.
_MLS_TAPS = {
    2: (2, 1), 3: (3, 2), 4: (4, 3), 5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4),
    9: (9, 5), 10: (10, 7), 11: (11, 9), 12: (12, 11, 10, 4), 13: (13, 12, 11, 8),
    14: (14, 13, 12, 2), 15: (15, 14), 16: (16, 15, 13, 4), 17: (17, 14), 18: (18, 11),
}


def _mls(order: int) -> np.ndarray:
    """One period (2^order - 1 samples) of a maximum-length sequence of 0/1."""
    taps = np.array(_MLS_TAPS[order]) - 1
    state = np.ones(order, dtype=np.int8)
    out = np.empty(2**order - 1, dtype=np.int8)
    for i in range(out.size):
        out[i] = state[-1]
        feedback = np.bitwise_xor.reduce(state[taps])
        state[1:] = state[:-1]
        state[0] = feedback
    return out


def idinput(
    n_samples: int,
    kind: str = "rbs",
    band: tuple[float, float] = (0.0, 1.0),
    levels: tuple[float, float] = (-1.0, 1.0),
    n_channels: int = 1,
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """Generate an identification input signal.

    Parameters
    ----------
    n_samples : int
        Number of samples N.
    kind : {"rbs", "rgs", "prbs", "sine"}
        ``"rbs"``: random binary (sign of band-limited Gaussian noise);
        ``"rgs"``: random Gaussian, band-limited; ``"prbs"``: maximum-length
        pseudo-random binary sequence, held for ``round(1/band[1])`` samples per
        bit; ``"sine"``: sum of sinusoids with random phases in the band.
    band : (low, high)
        Pass band as fractions of the Nyquist frequency, ``0 <= low < high <= 1``.
    levels : (low, high)
        Signal levels: the two values of a binary signal, or mean -/+ one
        standard deviation of a Gaussian one.
    n_channels : int
        Number of independent channels.
    rng : Generator or int
        Random source; required except for ``"prbs"`` with one channel.

    Returns
    -------
    ndarray, shape (N, n_channels)

    Examples
    --------
    >>> from plantwise.data import idinput
    >>> u = idinput(100, "rbs", band=(0, 0.3), rng=1)
    >>> sorted(set(u.ravel().tolist()))
    [-1.0, 1.0]
    """
    n = check_order(n_samples, "n_samples", 1)
    channels = check_order(n_channels, "n_channels", 1)
    low, high = (float(v) for v in band)
    if not 0.0 <= low < high <= 1.0:
        raise DataError(f"band must satisfy 0 <= low < high <= 1 (fractions of Nyquist); got {band}.")
    lo_level, hi_level = (float(v) for v in levels)
    if not lo_level < hi_level:
        raise DataError(f"levels must be (low, high) with low < high; got {levels}.")
    mean, half = (lo_level + hi_level) / 2, (hi_level - lo_level) / 2
    if kind == "prbs":
        hold = max(1, int(round(1.0 / high)))
        bits = int(np.clip(np.ceil(np.log2(n / hold + 1)), 2, max(_MLS_TAPS)))
        seq = 2.0 * _mls(bits) - 1.0
        offsets = [0] if channels == 1 else check_rng(rng).integers(0, seq.size, channels)
        cols = [np.resize(np.repeat(np.roll(seq, -int(o)), hold), n) for o in offsets]
        return mean + half * np.column_stack(cols)
    if kind not in ("rbs", "rgs", "sine"):
        raise DataError(f"kind must be one of 'rbs', 'rgs', 'prbs', 'sine'; got {kind!r}.")
    gen = check_rng(rng)
    if kind == "sine":
        t = np.arange(n)
        count = max(1, min(n // 20, 32))
        freqs = np.pi * np.linspace(low, high, count + 2)[1:-1] if low == 0 else np.pi * np.linspace(low, high, count)
        phases = gen.uniform(0, 2 * np.pi, (channels, count))
        sig = np.stack([np.cos(np.outer(t, freqs) + ph).sum(axis=1) for ph in phases], axis=1)
        sig /= np.std(sig, axis=0)
        return mean + half * sig
    white = gen.standard_normal((n + 200, channels))
    if low > 0.0 or high < 1.0:
        edges = [f for f in (low, high) if 0.0 < f < 1.0]
        btype = "bandpass" if len(edges) == 2 else ("lowpass" if high < 1.0 else "highpass")
        sos = signal.butter(8, edges if len(edges) == 2 else edges[0], btype=btype, output="sos")
        white = signal.sosfilt(sos, white, axis=0)
    white = white[200:]
    if kind == "rbs":
        return mean + half * np.where(white >= 0, 1.0, -1.0)
    return mean + half * white / np.std(white, axis=0)
