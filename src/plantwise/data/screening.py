"""Data-quality screening of routine records: frozen sensors, outliers, saturation, quiet stretches.

:func:`screen` lists the defects of every experiment of an :class:`~plantwise.data.IOData` as
:class:`Defect` records (kind, channel, sample range); :meth:`Screening.exclude` cuts them out,
splitting an experiment where a defect sits in its middle. The tests:

- **frozen**: a run of at least ``frozen_samples`` identical consecutive values (a sensor that
  stopped updating, a historian that repeats its last value);
- **saturation**: a frozen run at the channel's smallest or largest value over the record, or at a
  given limit;
- **outlier**: a sample that jumps away from both of its neighbours, in the same direction, by
  more than ``outlier_threshold`` robust standard deviations (1.4826 MAD) of the channel's
  first differences over the whole record (not per experiment: a segment that is mostly quiet
  would set a scale that makes ordinary moves look wild): a spike, where a step or a controller's kick moves away from one
  neighbour only. Where most differences are zero (a piecewise-constant input), half the
  channel's own robust spread stands in, so that the short pulses of a PRBS are not outliers;
- **quiet**: a window of ``quiet_window`` samples whose inputs add less than ``quiet_fraction``
  of the record's average information to an ARX structure of ``quiet_lags`` input lags: the
  geometric mean of the eigenvalues of ``M_ref^{-1/2} M_w M_ref^{-1/2}``, that is
  ``(det M_w / det M_ref)^(1/d)`` (the D-optimality measure per parameter), with ``M_w`` the
  window's (detrended) input-regressor Gram and ``M_ref`` the average over the record, is below
  ``quiet_fraction``. Such a stretch (set points that do not move) adds nothing to the estimate
  but its noise. (The smallest eigenvalue alone would flag ordinary windows in which one input
  happens to rest.)

The information test is that of seed Sec. 2.10 (the information matrix of the chosen structure
decides what an experiment is worth) applied window by window.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from plantwise.data.historian import _runs
from plantwise.data.iodata import IOData, as_iodata
from plantwise.errors import DataError, InsufficientDataError
from plantwise.validation import check_order

__all__ = ["Defect", "Screening", "screen", "DEFECT_KINDS"]

DEFECT_KINDS = ("frozen", "saturation", "outlier", "quiet")


@dataclass(frozen=True)
class Defect:
    """One defect of one experiment.

    Attributes
    ----------
    kind : str
        One of :data:`DEFECT_KINDS`.
    experiment : int
        Index of the experiment.
    channel : str or None
        The signal (None for ``"quiet"``, a property of all inputs together).
    start, stop : int
        Sample range ``[start, stop)`` in the experiment.
    detail : str
        What was seen (the frozen value, the outlier's size, the information ratio).
    """

    kind: str
    experiment: int
    channel: str | None
    start: int
    stop: int
    detail: str = ""

    @property
    def samples(self) -> int:
        return self.stop - self.start


@dataclass(frozen=True)
class Screening:
    """The defects found by :func:`screen`, and the means to cut them out.

    Attributes
    ----------
    defects : tuple of Defect
        Every defect, by experiment and start.
    n_samples : tuple of int
        Samples per experiment of the screened data.
    """

    defects: tuple[Defect, ...]
    n_samples: tuple[int, ...]

    def of_kind(self, kind: str) -> list[Defect]:
        """The defects of one kind."""
        return [d for d in self.defects if d.kind == kind]

    def table(self) -> str:
        """Defects and flagged samples per kind, as text."""
        total = sum(self.n_samples)
        lines = [f"{'defect':<11} {'count':>6} {'samples':>9} {'% of data':>9}"]
        for kind in DEFECT_KINDS:
            found = self.of_kind(kind)
            flagged = sum(d.samples for d in found)
            lines.append(f"{kind:<11} {len(found):>6} {flagged:>9} {100 * flagged / max(total, 1):>9.3f}")
        return "\n".join(lines)

    def mask(self, experiment: int, margin: int = 0) -> np.ndarray:
        """Boolean mask of the flagged samples of one experiment, widened by ``margin`` on each side."""
        flagged = np.zeros(self.n_samples[experiment], bool)
        for d in self.defects:
            if d.experiment == experiment:
                flagged[max(0, d.start - margin):d.stop + margin] = True
        return flagged

    def exclude(self, data: IOData, margin: int = 0, min_samples: int = 2, kinds: tuple[str, ...] = DEFECT_KINDS
                ) -> IOData:
        """The data without the flagged samples: every clean stretch becomes an experiment.

        Parameters
        ----------
        data : IOData
            The data that were screened.
        margin : int, default 0
            Samples also dropped on each side of a defect (the transient an outlier leaves in a
            model's regressor lasts as long as its lags).
        min_samples : int, default 2
            Clean stretches shorter than this are dropped.
        kinds : tuple of str
            The kinds to exclude.

        Returns
        -------
        IOData
            One experiment per clean stretch, named ``<experiment>/<k>``, each with its start time; the
            whole keeps the name of ``data`` (a single stretch too).

        Raises
        ------
        DataError
            ``data`` are not the data that were screened.
        InsufficientDataError
            Nothing of ``min_samples`` samples is left.
        """
        if data.samples_per_experiment != self.n_samples:
            raise DataError(f"these data have experiments of {data.samples_per_experiment} samples; the screening "
                            f"was of {self.n_samples}.")
        chosen = Screening(tuple(d for d in self.defects if d.kind in kinds), self.n_samples)
        pieces = []
        for e, exp in enumerate(data.experiments):
            for start, stop in _runs(~chosen.mask(e, margin)):
                if stop - start >= min_samples:
                    piece = exp[start:stop]
                    pieces.append(IOData.merge(piece, name=f"{exp.name or f'experiment{e}'}/{len(pieces) + 1}"))
        if not pieces:
            raise InsufficientDataError(f"no clean stretch of {min_samples} samples is left after excluding "
                                        f"{len(chosen.defects)} defects.")
        return IOData.merge(*pieces, name=data.name)


def screen(
    data: IOData,
    *,
    frozen_samples: int = 20,
    outlier_threshold: float = 8.0,
    limits: Mapping[str, tuple[float, float]] | None = None,
    quiet_window: int = 500,
    quiet_fraction: float = 0.01,
    quiet_lags: int = 2,
) -> Screening:
    """Find frozen sensors, outliers, saturation and stretches without excitation.

    Parameters
    ----------
    data : IOData
        The data (multi-experiment allowed).
    frozen_samples : int, default 20
        Shortest run of identical values that counts as frozen.
    outlier_threshold : float, default 8.0
        Outlier threshold in robust standard deviations of the channel's first differences.
    limits : mapping of str to (low, high), optional
        Known limits of channels; a frozen run at a limit (or at the channel's extreme value when
        no limit is given) is saturation.
    quiet_window : int, default 500
        Window length of the quiet test; 0 switches the test off (as do data without inputs).
    quiet_fraction : float, default 0.01
        Smallest information ratio (geometric mean over the directions) of a window that is not quiet.
    quiet_lags : int, default 2
        Input lags of the ARX regressor whose information is measured.

    Returns
    -------
    Screening
        The defects.

    Raises
    ------
    DataError
        Bad settings, or a limit for an unknown channel.
    """
    data = as_iodata(data)
    for label, value, low in (("frozen_samples", frozen_samples, 2), ("quiet_window", quiet_window, 0),
                              ("quiet_lags", quiet_lags, 1)):
        check_order(value, label, low, DataError)
    for label, value in (("outlier_threshold", outlier_threshold), ("quiet_fraction", quiet_fraction)):
        if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
            raise DataError(f"{label} must be a positive number; got {value!r}.")
    channels = [*data.output_names, *data.input_names]
    limits = dict(limits or {})
    unknown = [c for c in limits if c not in channels]
    if unknown:
        raise DataError(f"limits for {unknown}, which are not channels of the data ({channels}).")
    defects: list[Defect] = []
    records = [np.hstack([exp.y, exp.u]) for exp in data.experiments]
    # Scales and extremes of the whole record: a segment that is mostly quiet must not set its own.
    with np.errstate(all="ignore"):
        steps = np.vstack([np.diff(r, axis=0) for r in records])
        whole = np.vstack(records)
        step_scale = 1.4826 * np.median(np.abs(steps - np.median(steps, axis=0)), axis=0) if steps.size else \
            np.zeros(whole.shape[1])
        spread = 1.4826 * np.median(np.abs(whole - np.median(whole, axis=0)), axis=0)
        low, high = np.min(whole, axis=0), np.max(whole, axis=0)
    for e, signals in enumerate(records):
        for c, channel in enumerate(channels):
            x = signals[:, c]
            defects += _frozen(x, e, channel, frozen_samples, limits.get(channel, (low[c], high[c])))
            scale = step_scale[c] if step_scale[c] > 0 else 0.5 * spread[c]
            defects += _outliers(x, e, channel, outlier_threshold, scale)
    if quiet_window and data.n_inputs:
        defects += _quiet(data, quiet_window, quiet_fraction, quiet_lags, defects)
    defects.sort(key=lambda d: (d.experiment, d.start, d.kind))
    return Screening(tuple(defects), data.samples_per_experiment)


def _frozen(x: np.ndarray, e: int, channel: str, length: int, limit: tuple[float, float]) -> list[Defect]:
    same = np.r_[False, x[1:] == x[:-1]]
    low, high = limit
    found = []
    for start, stop in _runs(same):
        start -= 1  # the first of the identical values
        if stop - start >= length:
            value = x[start]
            kind = "saturation" if value <= low or value >= high else "frozen"
            found.append(Defect(kind, e, channel, start, stop, f"{stop - start} samples at {value:.6g}"))
    return found


def _outliers(x: np.ndarray, e: int, channel: str, threshold: float, scale: float) -> list[Defect]:
    if x.size < 3 or not np.isfinite(scale) or scale == 0:
        return []
    with np.errstate(over="ignore", invalid="ignore"):
        back, ahead = x[1:-1] - x[:-2], x[1:-1] - x[2:]
        # A spike leaves both neighbours the same way; an edge (a step, a controller's kick) does not.
        jump = np.where(np.sign(back) == np.sign(ahead), np.minimum(np.abs(back), np.abs(ahead)), 0.0)
        wild = np.r_[False, ~(jump <= threshold * scale), False]
        size = np.r_[0.0, jump, 0.0] / scale
    return [Defect("outlier", e, channel, start, stop,
                   f"{x[start + int(np.argmax(size[start:stop]))]:.6g}, a jump of {np.max(size[start:stop]):.3g} "
                   "robust std of the first differences from both neighbours")
            for start, stop in _runs(wild)]


def _quiet(data: IOData, window: int, fraction: float, lags: int, found: list[Defect]) -> list[Defect]:
    """Quiet windows of every experiment, judged against the average window of the whole record.

    Windows holding an input defect found already are neither judged nor part of the reference
    (a saturated valve excites a direction, the difference of two fuels, that the clean windows
    never do: in the reference it would make every clean window look quiet).
    """
    if window <= lags:
        return []
    with np.errstate(all="ignore"):
        peak = np.max([np.max(np.abs(exp.u), axis=0) for exp in data.experiments], axis=0)
    if not np.all(np.isfinite(peak)) or np.any(peak == 0):
        return []  # a constant input adds nothing anywhere: the frozen test reports it
    windows, grams = [], []
    for e, exp in enumerate(data.experiments):
        flagged = np.zeros(exp.n_samples, bool)
        for d in found:
            if d.experiment == e and d.channel in data.input_names:
                flagged[d.start:d.stop] = True
        u = exp.u / peak  # the ratio is invariant to the scale of each input; this keeps the Grams finite
        for s in range(0, exp.n_samples - window + 1, window):
            if flagged[s:s + window].any():
                continue
            block = u[s:s + window] - np.mean(u[s:s + window], axis=0)
            phi = np.hstack([block[lags - 1 - k: window - k] for k in range(lags)])
            windows.append((e, s))
            grams.append(phi.T @ phi / phi.shape[0])
    if len(grams) < 2:
        return []
    vals, vecs = np.linalg.eigh(np.mean(grams, axis=0))
    if vals[-1] <= 0:
        return []
    keep = vals > 1e-9 * vals[-1]
    whiten = vecs[:, keep] / np.sqrt(vals[keep])
    quiet: list[Defect] = []
    for (e, s), gram in zip(windows, grams):
        eig = np.linalg.eigvalsh(whiten.T @ gram @ whiten)
        ratio = float(np.exp(np.mean(np.log(np.maximum(eig, 1e-300)))))
        if ratio < fraction:
            if quiet and quiet[-1].experiment == e and quiet[-1].stop == s:  # adjacent windows: one stretch
                quiet[-1] = Defect("quiet", e, None, quiet[-1].start, s + window, quiet[-1].detail)
            else:
                quiet.append(Defect("quiet", e, None, s, s + window, f"information ratio {ratio:.3g}"))
    return quiet
