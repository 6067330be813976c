"""The excitation spectrum of estimation data, compact enough to travel with the model (seed Sec. 2.2).

A model's covariance says how much information its data carried, not at which frequencies:
merging a model into another structure needs the band its input excited. Every estimator
records :func:`excitation_spectrum` of its inputs in the model's provenance; the merge
(:mod:`plantwise.combine.band`) reads it back with :meth:`ExcitationSpectrum.from_dict`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal

from plantwise.errors import DataError
from plantwise.validation import check_sample_time

__all__ = ["ExcitationSpectrum", "excitation_spectrum"]

_GRID = 128  # frequencies of the stored, smoothed spectrum
_SEGMENT = 1 << 14  # longest periodogram segment: resolution 2 pi / (2^14 Ts) for long records
_THRESHOLD = 1e-2  # band: where the fine spectrum exceeds this fraction of its peak


@dataclass(frozen=True)
class ExcitationSpectrum:
    """One-sided input spectra of estimation data and the bands they excite.

    Attributes
    ----------
    Ts : float
        Sample time of the data.
    n_samples : int
        Samples over all experiments.
    omega : ndarray (K,)
        Centres of the stored grid, rad/s, on ``(0, pi / Ts)``.
    density : ndarray (m, K)
        Mean power spectral density of each input on the grid's cells (units^2 per rad/s):
        ``sum(density[j] * cell) = var(u_j)`` with ``cell = pi / (Ts K)``.
    bands : tuple of tuple of (float, float)
        Per input, the intervals (rad/s) where the input's spectrum exceeds 1 % of its peak,
        from the periodogram at full resolution.
    resolution : float
        Frequency resolution of that periodogram, ``2 pi / (n Ts)`` for its segment length n.
    """

    Ts: float
    n_samples: int
    omega: np.ndarray
    density: np.ndarray
    bands: tuple[tuple[tuple[float, float], ...], ...]
    resolution: float

    @property
    def n_inputs(self) -> int:
        return self.density.shape[0]

    @property
    def cell(self) -> float:
        """Width of a grid cell in rad/s."""
        return np.pi / (self.Ts * self.omega.size)

    def variance(self) -> np.ndarray:
        """Variance of each input, ``sum(density * cell)``."""
        return self.density.sum(axis=1) * self.cell

    def in_band(self, j: int, omega: np.ndarray) -> np.ndarray:
        """Whether each of ``omega`` lies in one of input j's bands."""
        omega = np.asarray(omega, dtype=float)
        inside = np.zeros(omega.shape, dtype=bool)
        for lo, hi in self.bands[j]:
            inside |= (omega >= lo) & (omega <= hi)
        return inside

    def band_frequencies(self, j: int, per_resolution: int = 4, least: int = 8, most: int = 64) -> np.ndarray:
        """A grid inside input j's bands: ``per_resolution`` points per resolution cell, 8 to 64 per band."""
        grids = []
        nyquist = np.pi / self.Ts
        for lo, hi in self.bands[j]:
            count = int(np.clip(np.ceil((hi - lo) / self.resolution * per_resolution), least, most))
            lo, hi = max(lo, 1e-6 * nyquist), min(hi, nyquist * (1 - 1e-6))
            grids.append(lo + (hi - lo) * (np.arange(count) + 0.5) / count)
        return np.concatenate(grids) if grids else np.zeros(0)

    def powers(self, j: int, omega: np.ndarray) -> np.ndarray:
        """Sinusoid powers at ``omega`` (a grid from :meth:`band_frequencies`) with the data's information.

        ``p_k`` is the squared amplitude of a cosine, so that ``sum(p_k) / 2`` is ``n_samples``
        times input j's variance (the bands hold all but what lies below 1 % of the peak), spread
        by the stored density.
        """
        omega = np.asarray(omega, dtype=float)
        shape = np.interp(omega, self.omega, self.density[j])
        shape = np.where(self.in_band(j, omega), np.maximum(shape, 0.0), 0.0)
        if not np.any(shape):
            return np.zeros_like(omega)
        return 2.0 * self.n_samples * float(self.variance()[j]) * shape / shape.sum()

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form, for provenance and the model store."""
        return {"Ts": self.Ts, "n_samples": self.n_samples, "omega": self.omega.tolist(),
                "density": self.density.tolist(), "bands": [[list(b) for b in per] for per in self.bands],
                "resolution": self.resolution}

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> ExcitationSpectrum:
        """Inverse of :meth:`to_dict`."""
        try:
            return cls(float(values["Ts"]), int(values["n_samples"]), np.asarray(values["omega"], dtype=float),
                       np.atleast_2d(np.asarray(values["density"], dtype=float)),
                       tuple(tuple((float(lo), float(hi)) for lo, hi in per) for per in values["bands"]),
                       float(values["resolution"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise DataError(f"not an excitation spectrum: {exc}") from None


def _bands(freq: np.ndarray, psd: np.ndarray, resolution: float) -> tuple[tuple[float, float], ...]:
    peak = float(psd.max(initial=0.0))
    if peak <= 0:
        return ()
    above = psd >= _THRESHOLD * peak
    edges = np.flatnonzero(np.diff(np.r_[0, above.astype(int), 0]))
    bands: list[list[float]] = []
    for start, stop in zip(edges[::2], edges[1::2]):
        lo, hi = float(freq[start]), float(freq[stop - 1])
        if bands and lo - bands[-1][1] <= 2 * resolution:  # one band that the periodogram split
            bands[-1][1] = hi
        else:
            bands.append([lo, hi])
    return tuple((lo, hi) for lo, hi in bands)


def excitation_spectrum(u: Any, Ts: float = 1.0) -> ExcitationSpectrum:
    """The excitation spectrum of input samples (one array, or a list of experiments).

    Parameters
    ----------
    u : array_like (N, m), or a list of arrays
        Input samples; a list of arrays is several experiments of one sample time (their
        periodograms are averaged, weighted by length).
    Ts : float
        Sample time in seconds.

    Returns
    -------
    ExcitationSpectrum
        Densities on a grid of 128 cells and each input's bands (Welch periodograms with a
        Hann window, means removed, segments of at most 2^14 samples).

    Raises
    ------
    DataError
        No samples, or non-finite ones.
    """
    Ts = check_sample_time(Ts)
    raw = list(u) if isinstance(u, (list, tuple)) and u and all(isinstance(x, np.ndarray) for x in u) else [u]
    experiments = []
    for x in raw:
        try:
            x = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            raise DataError(f"input samples must be real numbers; got {type(x).__name__}.") from None
        if x.ndim not in (1, 2):
            raise DataError(f"input samples must be an array of shape (N, m); got shape {x.shape}.")
        experiments.append(x[:, None] if x.ndim == 1 else x)
    experiments = [x for x in experiments if len(x) >= 2]
    if not experiments or not all(np.all(np.isfinite(x)) for x in experiments):
        raise DataError("an excitation spectrum needs finite input samples (at least 2 per experiment).")
    m = experiments[0].shape[1]
    if m == 0 or any(x.shape[1] != m for x in experiments):
        raise DataError("an excitation spectrum needs at least one input, the same number in every experiment.")
    nperseg = min(max(len(x) for x in experiments), _SEGMENT)
    # Short records are zero-padded 4 x, for band edges finer than a bin; long ones resolve their bands
    # without it, and every estimate computes this (4 x the FFT length was 3.6 x the time at 10^5 samples).
    nfft = max(4 * nperseg, 1024) if nperseg <= 1024 else nperseg
    fine = np.zeros((m, nfft // 2 + 1))
    variance = np.zeros(m)
    total = 0
    for x in experiments:
        seg = min(len(x), nperseg)
        f, p = signal.welch(x, fs=1.0, window="hann", nperseg=seg, nfft=nfft, detrend="constant", axis=0)
        fine += len(x) * p.T
        variance += len(x) * x.var(axis=0)
        total += len(x)
    freq = 2 * np.pi * f / Ts  # rad/s
    dfreq = freq[1] - freq[0]
    # The taper gives the shape; the level is the samples' own variance (a tapered periodogram of a
    # few sinusoids weighs the record's middle and misses it).
    level = fine.sum(axis=1) * dfreq
    fine_density = fine * np.divide(variance, level, out=np.zeros(m), where=level > 0)[:, None] / total
    resolution = 2 * np.pi / (nperseg * Ts)
    edges = np.linspace(0.0, np.pi / Ts, _GRID + 1)
    power = np.stack([np.histogram(freq, edges, weights=fd * dfreq)[0] for fd in fine_density])
    cell = edges[1] - edges[0]
    return ExcitationSpectrum(float(Ts), int(total), (edges[:-1] + edges[1:]) / 2, power / cell,
                              tuple(_bands(freq, fd, resolution) for fd in fine_density), float(resolution))
