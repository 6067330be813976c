"""Dead time: the delay of one input, by a prediction-error search over integer delays or from an impulse response.

Transport delays (pipes, conveyors, analyser dead time) often matter more than a unit's poles,
and a model with the wrong delay predicts badly however well its poles are placed. Two
estimators:

- :func:`delay_search` (the default of :func:`estimate_delay`): for every candidate delay
  ``d = 0 .. max_delay`` an ARX model ``A(q) y = q^-(1+d) B(q) u + e`` is fitted by least squares
  on the same equations (the rows that every candidate can form), and the delay of least loss
  wins. ARX is consistent under feedback when its noise model is right, so the search holds on
  closed-loop data too. The confidence is the Akaike weight of the winner: with the losses
  ``V_d`` of equally many parameters, ``w_d = exp(-N/2 log V_d) / sum_k exp(-N/2 log V_k)``, the
  probability of each delay given that one of them is right.
- :func:`delay_from_impulse`: a FIR model of ``max_delay + tail`` lags, and the first lag whose
  coefficient differs from zero by more than ``z`` standard deviations (the cross-correlation
  method of MATLAB's ``delayest`` family). Open-loop data only: under feedback the FIR estimate
  has early non-zero lags.

The dead time is the ``nk - 1`` of the polynomial models (seed Sec. 2.1 keeps delays in the
submodels; the ARX structure of Sec. 2.2 is the one searched).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import linalg

from plantwise.data import IOData, as_iodata
from plantwise.errors import DataError, ExcitationError, InsufficientDataError
from plantwise.validation import check_order

__all__ = ["DelayEstimate", "estimate_delay", "delay_search", "delay_from_impulse"]


@dataclass(frozen=True)
class DelayEstimate:
    """The dead time of one input, in samples, with what supports it.

    Attributes
    ----------
    delay : int
        Samples from a change of the input to the first response of the output (``nk - 1``).
    confidence : float
        Probability of ``delay`` among the candidates (Akaike weight; :func:`delay_search`), or
        the two-sided normal probability that its first coefficient is not zero
        (:func:`delay_from_impulse`).
    scores : numpy.ndarray
        Loss per candidate delay (search) or ``|b_k| / std_k`` per lag (impulse).
    method : str
        ``"search"`` or ``"impulse"``.
    input, output : str
        The channels.
    """

    delay: int
    confidence: float
    scores: np.ndarray
    method: str
    input: str
    output: str

    @property
    def nk(self) -> int:
        """The input delay of a polynomial model, ``delay + 1``."""
        return self.delay + 1


def _channels(data: IOData, output: int | str, input: int | str) -> tuple[int, int]:
    def index(which: int | str, names: tuple[str, ...], kind: str) -> int:
        if isinstance(which, str):
            if which not in names:
                raise DataError(f"no {kind} {which!r}; the data have {list(names)}.")
            return names.index(which)
        if isinstance(which, bool) or not isinstance(which, (int, np.integer)) or not 0 <= which < len(names):
            raise DataError(f"{kind} must be a name or an index below {len(names)}; got {which!r}.")
        return int(which)

    if data.n_inputs == 0:
        raise DataError("the data have no input; a delay is that of an input.")
    return index(output, data.output_names, "output"), index(input, data.input_names, "input")


def delay_search(data: IOData, output: int | str = 0, input: int | str | Sequence[int | str] = 0,
                 max_delay: int = 20, na: int = 1, nb: int = 1,
                 known: dict[int | str, int] | None = None) -> DelayEstimate:
    """Delay of ``input`` to ``output`` by a least-squares search over ARX(na, nb, nk) for nk = 1 .. max_delay + 1.

    Other inputs of the data enter every candidate with ``nb`` lags from lag 1 (their delays
    held fixed).

    Parameters
    ----------
    data : IOData or (y, u)
        The data (several experiments allowed).
    output : int or str, default 0
        The output.
    input : int, str or sequence of them, default 0
        The input, or inputs that share one delay (a pipe's inlet and outlet pressures): they
        are shifted together.
    max_delay : int, default 20
        Largest candidate delay, samples.
    na, nb : int, default 1
        ARX orders of every candidate.
    known : dict, optional
        Delays (samples) of other inputs, by name or index; they enter from lag ``1 + delay``
        (default: lag 1).

    Returns
    -------
    DelayEstimate
        The delay of least loss; ``scores`` holds the loss of each candidate.

    Raises
    ------
    DataError
        Unknown channels, bad orders.
    InsufficientDataError
        Fewer equations than four times the parameters.
    ExcitationError
        The input does not vary.
    """
    data = as_iodata(data)
    group = list(input) if isinstance(input, (list, tuple)) else [input]
    if not group:
        raise DataError("input must name at least one input.")
    picked = [_channels(data, output, one) for one in group]
    k, shared = picked[0][0], list(dict.fromkeys(j for _, j in picked))
    j = shared[0]
    max_delay, na, nb = (check_order(v, label, low, DataError) for v, label, low in
                         ((max_delay, "max_delay", 0), (na, "na", 0), (nb, "nb", 1)))
    others = [i for i in range(data.n_inputs) if i not in shared]
    lag = dict.fromkeys(others, 0)
    for which, d in (known or {}).items():
        index = _channels(data, output, which)[1]
        if index in lag:
            lag[index] = check_order(d, f"known delay of {which!r}", 0, DataError)
    start = max(na, max_delay + nb, max(lag.values(), default=0) + nb)
    rows, targets, searched = [], [], []
    for exp in data.experiments:
        n = exp.n_samples
        if n <= start:
            continue
        y, u = exp.y[:, k], exp.u
        t = np.arange(start, n)
        fixed = [-y[t - i] for i in range(1, na + 1)] + [u[t - lag[o] - i, o] for o in others
                                                          for i in range(1, nb + 1)]
        rows.append(np.column_stack(fixed) if fixed else np.empty((t.size, 0)))
        targets.append(y[t])
        searched.append(np.column_stack([u[t - 1 - d - i, c] for d in range(max_delay + 1) for c in shared
                                         for i in range(nb)]))
    width = nb * len(shared)
    n_params = na + nb * len(others) + width
    n_rows = sum(len(t) for t in targets)
    if n_rows < 4 * n_params:
        raise InsufficientDataError(
            f"{n_rows} equations for {n_params} parameters at delays up to {max_delay}; a delay search needs "
            f"more samples than {start} per experiment, and at least {4 * n_params} equations.")
    fixed, target, shifted = np.vstack(rows), np.concatenate(targets), np.vstack(searched)
    if np.ptp(shifted[:, :width]) == 0:
        raise ExcitationError(f"input {data.input_names[j]!r} does not vary; its delay cannot be seen.")
    # Project the fixed regressors out once; each candidate then costs one small QR.
    if fixed.shape[1]:
        q, _ = linalg.qr(fixed, mode="economic")
        target = target - q @ (q.T @ target)
        shifted = shifted - q @ (q.T @ shifted)
    losses = np.empty(max_delay + 1)
    for d in range(max_delay + 1):
        block = shifted[:, d * width:(d + 1) * width]
        coef, *_ = linalg.lstsq(block, target)
        losses[d] = np.sum((target - block @ coef) ** 2) / n_rows
    losses = np.maximum(losses, np.finfo(float).tiny)
    log_like = -0.5 * n_rows * np.log(losses)
    weights = np.exp(log_like - log_like.max())
    best = int(np.argmin(losses))
    return DelayEstimate(best, float(weights[best] / weights.sum()), losses, "search",
                         "+".join(data.input_names[c] for c in shared), data.output_names[k])


def delay_from_impulse(data: IOData, output: int | str = 0, input: int | str = 0, max_delay: int = 20,
                       tail: int = 10, z: float = 3.0) -> DelayEstimate:
    """Delay as the first significant coefficient of a FIR model of ``max_delay + tail`` lags (open loop).

    Parameters
    ----------
    data : IOData or (y, u)
        The data.
    output, input : int or str, default 0
        The channels.
    max_delay : int, default 20
        Largest candidate delay, samples.
    tail : int, default 10
        Lags beyond ``max_delay`` in the FIR model.
    z : float, default 3.0
        Significance threshold in standard deviations.

    Returns
    -------
    DelayEstimate
        ``scores`` holds ``|b_k| / std_k`` for the lags 1 .. max_delay + tail.

    Raises
    ------
    DataError, InsufficientDataError
        As :func:`delay_search`; or no coefficient up to ``max_delay`` is significant.
    """
    from plantwise.identify.arx import fir

    data = as_iodata(data)
    k, j = _channels(data, output, input)
    max_delay, tail = check_order(max_delay, "max_delay", 0, DataError), check_order(tail, "tail", 1, DataError)
    lags = max_delay + tail
    single = data.channels(outputs=[data.output_names[k]], inputs=[data.input_names[j]])
    estimate = fir(single, ([lags], [1]))
    coef = np.asarray(estimate.model.b[0], dtype=float)  # lags 1 .. lags: index d is delay d
    std = np.sqrt(np.diag(estimate.covariance.matrix))
    score = np.abs(coef) / np.where(std > 0, std, np.inf)
    significant = np.flatnonzero(score[:max_delay + 1] > z)
    if significant.size == 0:
        raise ExcitationError(f"no FIR coefficient of {data.input_names[j]!r} up to lag {max_delay + 1} exceeds "
                              f"{z} standard deviations: the response is too weak, or the delay is longer.")
    first = int(significant[0])
    from scipy.stats import norm

    return DelayEstimate(first, float(1 - 2 * norm.sf(score[first])), score, "impulse",
                         data.input_names[j], data.output_names[k])


def estimate_delay(data: IOData, output: int | str = 0, input: int | str | Sequence[int | str] = 0, max_delay: int = 20,
                   method: str = "search", **options: int) -> DelayEstimate:
    """Dead time of one input: :func:`delay_search` (default) or :func:`delay_from_impulse`.

    Parameters
    ----------
    data : IOData or (y, u)
        The data.
    output, input : int or str, default 0
        The channels.
    max_delay : int, default 20
        Largest candidate delay, samples.
    method : {"search", "impulse"}
        The estimator (``input`` may list inputs of a common delay for the search).
    **options
        ``na``, ``nb`` (search) or ``tail``, ``z`` (impulse).

    Returns
    -------
    DelayEstimate
        The delay and its support.

    Raises
    ------
    DataError
        Unknown method or channels.

    Examples
    --------
    >>> import numpy as np
    >>> from plantwise.data import IOData
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(2000)
    >>> y = np.zeros(2000)
    >>> for t in range(8, 2000):
    ...     y[t] = 0.8 * y[t - 1] + 0.5 * u[t - 8]
    >>> found = estimate_delay(IOData(y + 0.05 * rng.standard_normal(2000), u), max_delay=15)
    >>> found.delay, found.nk, found.confidence > 0.99
    (7, 8, True)
    """
    if method == "search":
        return delay_search(data, output, input, max_delay, **options)
    if method == "impulse":
        return delay_from_impulse(data, output, input, max_delay, **options)
    raise DataError(f"method must be 'search' or 'impulse'; got {method!r}.")
