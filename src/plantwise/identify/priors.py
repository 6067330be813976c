"""Prior information on a system's impulse response, stated in engineering terms (seed Sec. 2.4, [HPL1]).

The unknowns of :func:`plantwise.identify.p4sid` are, per output o, the Markov parameters
theta_o = [h_0[o, :], h_1[o, :], ..., h_{f-1}[o, :]] (m f entries) of the multi-step
predictor's input part. Every prior here becomes, for the outputs it concerns, either

- linear pseudo-measurements C theta_o = d with standard deviation ``std`` (soft) or
  exactly (hard, ``std=None``: the limit of infinite confidence), or
- a Gaussian kernel prior theta_o ~ N(0, K) on some channels.

Static gains are sums of the Markov parameters over the future window, so a gain prior needs a
future window longer than the settling time (the part of the response beyond it is not counted).

The classes are plain descriptions; :meth:`Prior.terms` turns one into rows and kernels for
a given layout, with the channel names checked there.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from plantwise.errors import ModelError

__all__ = [
    "Prior",
    "StaticGain",
    "ZeroGain",
    "GainRatio",
    "NoFeedthrough",
    "Smooth",
    "SettlingTime",
    "TimeConstant",
    "Stable",
    "Layout",
    "PriorTerms",
]


@dataclass(frozen=True)
class Layout:
    """Where h_k[o, j] sits in theta_o: index k * m + j.

    Attributes
    ----------
    inputs, outputs : tuple of str
        Channel names the priors refer to.
    future : int
        The future window f: theta_o holds h_0..h_{f-1}.
    Ts : float
        Sample time (priors stated in seconds are converted with it).
    """

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    future: int
    Ts: float

    @property
    def size(self) -> int:
        """Length m f of theta_o."""
        return self.future * len(self.inputs)

    def index(self, k: int, j: int) -> int:
        """Position of h_k[o, j] in theta_o.

        Parameters
        ----------
        k : int
            Lag, 0 <= k < f.
        j : int
            Input index.

        Returns
        -------
        int
            ``k * m + j``.
        """
        return k * len(self.inputs) + j

    def input(self, name: str | int | None, what: str) -> list[int]:
        """Indices of the input ``name`` (all inputs for None).

        Parameters
        ----------
        name : str, int or None
            Input name or index.
        what : str
            The prior asking, for the error message.

        Returns
        -------
        list of int

        Raises
        ------
        ModelError
            If the data have no such input; the message lists the inputs.
        """
        return _resolve(name, self.inputs, what, "input")

    def output(self, name: str | int | None, what: str) -> list[int]:
        """Indices of the output ``name`` (all outputs for None); as :meth:`input`.

        Parameters
        ----------
        name : str, int or None
            Output name or index.
        what : str
            The prior asking, for the error message.

        Returns
        -------
        list of int
        """
        return _resolve(name, self.outputs, what, "output")

    def channel_rows(self, j: int) -> np.ndarray:
        """Indices of h_0[o, j] .. h_{f-1}[o, j] in theta_o.

        Parameters
        ----------
        j : int
            Input index.

        Returns
        -------
        ndarray of int, shape (f,)
        """
        return np.arange(self.future) * len(self.inputs) + j


def _resolve(name: str | int | None, names: Sequence[str], what: str, kind: str) -> list[int]:
    if name is None:
        return list(range(len(names)))
    if isinstance(name, (int, np.integer)) and not isinstance(name, bool):
        if 0 <= int(name) < len(names):
            return [int(name)]
    elif name in names:
        return [list(names).index(name)]
    raise ModelError(f"{what}: there is no {kind} {name!r}; the data have {kind}s {list(names)}.")


@dataclass
class PriorTerms:
    """Rows C theta = d (soft with ``std`` or hard) and kernels, for one output.

    Attributes
    ----------
    soft_C, soft_d, soft_std : lists
        Soft pseudo-measurements ``C theta = d + N(0, std^2)``.
    hard_C, hard_d : lists
        Hard constraints ``C theta = d``.
    kernels : list of (indices, K)
        Gaussian priors ``theta[indices] ~ N(0, c K)``, c chosen by marginal likelihood.
    auto_smooth : list of ndarray
        Difference rows whose level is chosen by marginal likelihood.
    """

    soft_C: list[np.ndarray]
    soft_d: list[float]
    soft_std: list[float]
    hard_C: list[np.ndarray]
    hard_d: list[float]
    kernels: list[tuple[np.ndarray, np.ndarray]]  # (indices, K) with theta[indices] ~ N(0, K)
    auto_smooth: list[np.ndarray]  # difference rows whose std is chosen by marginal likelihood

    @classmethod
    def empty(cls) -> PriorTerms:
        """No terms yet.

        Returns
        -------
        PriorTerms
        """
        return cls([], [], [], [], [], [], [])

    def row(self, C: np.ndarray, d: float, std: float | None) -> None:
        """Add the row ``C theta = d``: soft with ``std``, hard for None.

        Parameters
        ----------
        C : ndarray (m f,)
            The row.
        d : float
            Its value.
        std : float or None
            Standard deviation (None: exactly).

        Returns
        -------
        None
        """
        if std is None:
            self.hard_C.append(C)
            self.hard_d.append(float(d))
        else:
            self.soft_C.append(C)
            self.soft_d.append(float(d))
            self.soft_std.append(float(std))


class Prior:
    """Base class: a description that adds rows or kernels to the terms of each output.

    Attributes
    ----------
    input, output : str, int or None
        The channel a prior concerns (None: every one), where the prior has them.
    std : float or None
        Standard deviation of a soft prior (None: hard), where the prior has one.
    """

    def terms(self, layout: Layout, output: int, out: PriorTerms) -> None:
        """Add this prior's rows and kernels for ``output`` to ``out``.

        Parameters
        ----------
        layout : Layout
            Channel names, future window and sample time of theta.
        output : int
            The output o whose theta_o the terms constrain.
        out : PriorTerms
            Collects the terms (modified in place).

        Returns
        -------
        None

        Raises
        ------
        ModelError
            The prior names a channel the data do not have, or does not fit the window.
        """
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """A JSON-safe description for provenance.

        Returns
        -------
        dict
            ``{"kind": <class name>, <its fields that are not None>}``.
        """
        return {"kind": type(self).__name__, **{k: v for k, v in asdict(self).items() if v is not None}}

    def _check_std(self, std: float | None) -> None:
        if std is not None and not (isinstance(std, (int, float, np.floating, np.integer))
                                    and not isinstance(std, bool) and np.isfinite(std) and std > 0):
            raise ModelError(f"{type(self).__name__}: std must be positive (None for a hard constraint); got {std!r}.")

    def _outputs(self, layout: Layout, output: int, name: str | int | None) -> bool:
        return output in layout.output(name, type(self).__name__)


def _gain_row(layout: Layout, j: int) -> np.ndarray:
    C = np.zeros(layout.size)
    C[layout.channel_rows(j)] = 1.0
    return C


@dataclass(frozen=True)
class StaticGain(Prior):
    """The static gain of channel input -> output is ``gain`` (sum of the Markov parameters).

    Parameters
    ----------
    input, output : str or int
        The channel.
    gain : float
        Its static gain.
    std : float, optional
        Standard deviation (soft prior); hard if omitted.
    """

    input: str | int
    output: str | int
    gain: float
    std: float | None = None

    def __post_init__(self) -> None:
        self._check_std(self.std)

    def terms(self, layout: Layout, output: int, out: PriorTerms) -> None:
        (j,) = layout.input(self.input, "StaticGain")
        if self._outputs(layout, output, self.output):
            out.row(_gain_row(layout, j), self.gain, self.std)


@dataclass(frozen=True)
class ZeroGain(Prior):
    """The channel input -> output has no static effect (gain zero).

    Parameters
    ----------
    input, output : str or int
        The channel.
    std : float, optional
        Standard deviation of the gain (soft prior); hard if omitted.
    """

    input: str | int
    output: str | int
    std: float | None = None

    def __post_init__(self) -> None:
        self._check_std(self.std)

    @property
    def gain(self) -> float:
        """The stated gain, 0."""
        return 0.0

    def terms(self, layout: Layout, output: int, out: PriorTerms) -> None:
        StaticGain(self.input, self.output, 0.0, self.std).terms(layout, output, out)


@dataclass(frozen=True)
class GainRatio(Prior):
    """G_numerator(1) = ratio * G_denominator(1) on ``output`` (e.g. the boiler's Fuel2Steam).

    Parameters
    ----------
    output : str or int
        The output.
    numerator, denominator : str or int
        Two different inputs.
    ratio : float
        The gain ratio.
    std : float, optional
        Standard deviation of G_num(1) - ratio G_den(1) in output units; hard if omitted.
    """

    output: str | int
    numerator: str | int
    denominator: str | int
    ratio: float
    std: float | None = None

    def __post_init__(self) -> None:
        self._check_std(self.std)
        if not np.isfinite(self.ratio):
            raise ModelError(f"GainRatio: ratio must be finite; got {self.ratio!r}.")

    def terms(self, layout: Layout, output: int, out: PriorTerms) -> None:
        (a,) = layout.input(self.numerator, "GainRatio")
        (b,) = layout.input(self.denominator, "GainRatio")
        if a == b:
            raise ModelError("GainRatio: numerator and denominator must be different inputs.")
        if self._outputs(layout, output, self.output):
            # G_a - r G_b = 0; std is that of G_a - r G_b in output units.
            out.row(_gain_row(layout, a) - self.ratio * _gain_row(layout, b), 0.0, self.std)


@dataclass(frozen=True)
class NoFeedthrough(Prior):
    """h(0) = 0 on the given channels (all by default).

    Parameters
    ----------
    input, output : str or int, optional
        The channels (every one by default).
    std : float, optional
        Standard deviation of h(0) (soft prior); hard if omitted.
    """

    input: str | int | None = None
    output: str | int | None = None
    std: float | None = None

    def terms(self, layout: Layout, output: int, out: PriorTerms) -> None:
        self._check_std(self.std)
        inputs = layout.input(self.input, "NoFeedthrough")
        if self._outputs(layout, output, self.output):
            for j in inputs:
                C = np.zeros(layout.size)
                C[layout.index(0, j)] = 1.0
                out.row(C, 0.0, self.std)


@dataclass(frozen=True)
class Smooth(Prior):
    """A smooth step response: its second differences h_{k+1} - h_k are ~ N(0, std^2).

    Parameters
    ----------
    std : float or "auto"
        The level; ``"auto"`` chooses it by maximizing the marginal likelihood of the data.
    input, output : str or int, optional
        The channels (every one by default).
    """

    std: float | str = "auto"
    input: str | int | None = None
    output: str | int | None = None

    def __post_init__(self) -> None:
        if isinstance(self.std, str):
            if self.std != "auto":
                raise ModelError(f"Smooth: std must be a positive number or 'auto'; got {self.std!r}.")
        else:
            self._check_std(self.std)

    def terms(self, layout: Layout, output: int, out: PriorTerms) -> None:
        inputs = layout.input(self.input, "Smooth")
        if not self._outputs(layout, output, self.output):
            return
        for j in inputs:
            rows = layout.channel_rows(j)
            for k in range(1, layout.future - 1):  # h_0 is left free (feedthrough has its own prior)
                C = np.zeros(layout.size)
                C[rows[k + 1]], C[rows[k]] = 1.0, -1.0
                if self.std == "auto":
                    out.auto_smooth.append(C)
                else:
                    out.row(C, 0.0, float(self.std))


@dataclass(frozen=True)
class SettlingTime(Prior):
    """The response of input -> output has settled after ``time`` seconds: h_k ~ N(0, std^2) beyond it.

    States "fast response from steam demand" in numbers.

    Parameters
    ----------
    input, output : str or int
        The channel.
    time : float
        Settling time in seconds (must lie within the future window).
    std : float, optional
        Standard deviation of the Markov parameters after it; zero (hard) if omitted.
    """

    input: str | int
    output: str | int
    time: float
    std: float | None = None

    def terms(self, layout: Layout, output: int, out: PriorTerms) -> None:
        self._check_std(self.std)
        if not self.time > 0:
            raise ModelError(f"SettlingTime: time must be positive; got {self.time!r}.")
        (j,) = layout.input(self.input, "SettlingTime")
        if self._outputs(layout, output, self.output):
            first = int(np.floor(self.time / layout.Ts)) + 1  # the first sample after ``time``
            if first >= layout.future:
                raise ModelError(f"SettlingTime {self.time} s is beyond the future window ({layout.future} samples of "
                                 f"{layout.Ts} s); lengthen the future window.")
            for k in range(first, layout.future):
                C = np.zeros(layout.size)
                C[layout.index(k, j)] = 1.0
                out.row(C, 0.0, self.std)


@dataclass(frozen=True)
class TimeConstant(Prior):
    """Dominant time constant ``tau`` (s), or a range (lo, hi): a tuned/correlated (TC) kernel prior.

    h_k ~ N(0, K) with K[k, k'] = c lambda^max(k, k') and lambda = exp(-Ts / tau_hi): responses
    decaying no slower than tau_hi, smooth (Chen, Ohlsson & Ljung, Automatica 2012). The scale c
    is chosen by marginal likelihood. A lower bound is checked on the realized model's poles.

    Parameters
    ----------
    tau : float or (float, float)
        Time constant in seconds, or the range (lo, hi).
    input, output : str or int, optional
        The channels (every one by default).
    """

    tau: float | tuple[float, float]
    input: str | int | None = None
    output: str | int | None = None

    @property
    def bounds(self) -> tuple[float, float]:
        """(lo, hi) in seconds; a ModelError unless 0 < lo <= hi < inf."""
        lo, hi = (self.tau, self.tau) if np.ndim(self.tau) == 0 else tuple(self.tau)
        if not (0 < lo <= hi and np.isfinite(hi)):
            raise ModelError(f"TimeConstant: need 0 < lo <= hi; got {self.tau!r}.")
        return float(lo), float(hi)

    def terms(self, layout: Layout, output: int, out: PriorTerms) -> None:
        _, hi = self.bounds
        inputs = layout.input(self.input, "TimeConstant")
        if not self._outputs(layout, output, self.output):
            return
        lam = np.exp(-layout.Ts / hi)
        k = np.arange(layout.future)
        K = lam ** np.maximum.outer(k, k)
        for j in inputs:
            out.kernels.append((layout.channel_rows(j), K))


@dataclass(frozen=True)
class Stable(Prior):
    """Input/output stability: the impulse response decays within the future window (TC kernel with
    lambda^f = 0.01), and the realized model must be stable.

    Parameters
    ----------
    input, output : str or int, optional
        The channels (every one by default).
    """

    input: str | int | None = None
    output: str | int | None = None

    def terms(self, layout: Layout, output: int, out: PriorTerms) -> None:
        TimeConstant(layout.Ts * layout.future / np.log(100.0), self.input, self.output).terms(layout, output, out)
