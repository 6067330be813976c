"""Why data fail an estimator: the causes an error message should name.

An estimator that finds its regressor rank deficient or its products overflowing knows the
symptom; these functions look at the data for the usual causes, so that the message names the
signal and the sample: an outlier many orders of magnitude above the signal's typical size, and
an input that is a static function of the unit's own outputs (a unit connected to itself).
"""

from __future__ import annotations

import numpy as np

from plantwise.data.iodata import IOData

__all__ = ["largest_sample", "outliers", "inputs_fed_by_outputs", "rank_deficiency_causes"]

# A sample this many robust standard deviations from the median is an outlier beyond any doubt.
_EXTREME = 1e6
# An input whose least-squares residual on the outputs is below this fraction of its norm is their function.
_STATIC_TOL = 1e-9


def _channels(data: IOData):
    for k, exp in enumerate(data.experiments):
        for kind, values, names in (("output", exp.y, data.output_names), ("input", exp.u, data.input_names)):
            for c, name in enumerate(names):
                yield k, kind, name, values[:, c]


def _experiment(data: IOData, k: int) -> str:
    return f"of experiment {k}" if data.n_experiments > 1 or not data.name else f"of {data.name!r}"


def largest_sample(data: IOData) -> str:
    """The largest sample in magnitude, as ``"<value>, <kind> '<name>' at sample <t> of ..."``.

    Parameters
    ----------
    data : IOData
        The data.

    Returns
    -------
    str
        Its description, empty for data without samples.
    """
    best: tuple[float, str] | None = None
    for k, kind, name, x in _channels(data):
        if x.size:
            t = int(np.argmax(np.abs(x)))
            if best is None or abs(x[t]) > best[0]:
                best = (abs(float(x[t])), f"{kind} {name!r} at sample {t} {_experiment(data, k)}")
    return "" if best is None else f"{best[0]:.3g}, {best[1]}"


def outliers(data: IOData, factor: float = _EXTREME) -> list[str]:
    """Samples farther than ``factor`` robust standard deviations from their channel's median.

    The robust standard deviation is 1.4826 times the median absolute deviation (exact for
    Gaussian data); a channel whose median absolute deviation is zero is skipped.

    Parameters
    ----------
    data : IOData
        The data.
    factor : float, default 1e6
        The threshold in robust standard deviations.

    Returns
    -------
    list of str
        One description per channel with outliers: the worst sample, its size relative to the
        channel's scale, and how many such samples there are.
    """
    found = []
    for k, kind, name, x in _channels(data):
        finite = x[np.isfinite(x)]
        if finite.size < 3:
            continue
        centre = np.median(finite)
        with np.errstate(over="ignore", invalid="ignore"):
            deviation = np.abs(x - centre)
            scale = 1.4826 * np.median(np.abs(finite - centre))
            if not np.isfinite(scale) or scale == 0:
                continue
            ratio = deviation / scale
        wild = np.flatnonzero(~(ratio <= factor))
        if wild.size:
            t = int(wild[np.argmax(np.where(np.isfinite(ratio[wild]), ratio[wild], np.inf))])
            found.append(f"{kind} {name!r} has {wild.size} sample(s) beyond {factor:.0e} times its robust scale "
                         f"{scale:.3g}, the worst {x[t]:.3g} at sample {t} {_experiment(data, k)}")
    return found


def inputs_fed_by_outputs(data: IOData, tol: float = _STATIC_TOL) -> list[str]:
    """Inputs that equal a static linear combination of the outputs in every experiment.

    Such an input carries no excitation of its own: the unit is connected to itself (its input
    is its own output), and no estimator can tell the dynamics from the connection.

    Parameters
    ----------
    data : IOData
        The data.
    tol : float, default 1e-9
        Largest relative least-squares residual of the input on the outputs.

    Returns
    -------
    list of str
        One description per such input, with the combination.
    """
    if data.n_inputs == 0 or data.n_outputs == 0:
        return []
    y = np.vstack([exp.y for exp in data.experiments])
    u = np.vstack([exp.u for exp in data.experiments])
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(u))):
        return []
    found = []
    for j, name in enumerate(data.input_names):
        norm = np.linalg.norm(u[:, j])
        if norm == 0:
            continue
        coef, *_ = np.linalg.lstsq(y, u[:, j], rcond=None)
        if np.linalg.norm(u[:, j] - y @ coef) <= tol * norm:
            terms = " + ".join(f"{c:.4g}*{n}" for c, n in zip(coef, data.output_names) if abs(c) > 1e-12)
            found.append(f"input {name!r} equals {terms or '0'} (the unit's own output)")
    return found


def rank_deficiency_causes(data: IOData) -> str:
    """A sentence naming outliers and self-fed inputs in ``data``, or an empty string.

    Parameters
    ----------
    data : IOData
        The data an estimator failed on.

    Returns
    -------
    str
        ``" Likely cause: ..."`` with what to do, or ``""`` when neither cause is present.
    """
    # Outliers first: one huge sample also makes an input look like a multiple of an output.
    wild = outliers(data)
    if wild:
        return f" Likely cause: an outlier: {'; '.join(wild)}. Remove or clip it, or screen the data."
    fed = inputs_fed_by_outputs(data)
    if fed:
        return (f" Likely cause: {'; '.join(fed)}, so it carries no excitation of its own; the unit is "
                "connected to itself. Connect that input to the signal that drives it.")
    return ""
