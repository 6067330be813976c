"""Figures of a plant-wide run: structure, frequency and step responses, reduction, validation, alarms.

Every function returns a new :class:`matplotlib.figure.Figure` on its own Agg
canvas. Nothing touches ``matplotlib.pyplot`` and its global figure registry,
so the functions are safe to call from worker threads and need no display.
Matplotlib is the ``plot`` extra; without it the functions raise
:class:`~plantwise.errors.MissingDependencyError`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import special

from plantwise.detect.detector import Alarm
from plantwise.errors import DataError, ModelError
from plantwise.models import LTIModel, StateSpace, nrmse_fit
from plantwise.report.canvas import figure as _figure
from plantwise.report.diagram import plant_diagram

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "plant_diagram",
    "bode",
    "step_responses",
    "singular_values",
    "reduced_vs_full",
    "validation",
    "alarm_timeline",
    "frequency_grid",
]

Model = LTIModel

_N_FREQUENCIES = 300


def _check_models(models: Mapping[str, Any], what: str) -> dict[str, Model]:
    if not isinstance(models, Mapping) or not models:
        raise ModelError(f"{what} needs a non-empty mapping label -> model; got {type(models).__name__}.")
    for label, model in models.items():
        if not isinstance(model, LTIModel):
            raise ModelError(
                f"model {label!r} is a {type(model).__name__}; expected a plantwise model (StateSpace, ARX, ..., "
                "UncertainTransferFunction: plantwise.models.LTIModel)."
            )
    return dict(models)


def _signal_names(model: Model) -> tuple[tuple[str, ...], tuple[str, ...]]:
    return model.input_names, model.output_names


def _union(groups: Sequence[Sequence[str]]) -> list[str]:
    return list(dict.fromkeys(name for names in groups for name in names))


def frequency_grid(models: Sequence[Model], points: int = _N_FREQUENCIES) -> np.ndarray:
    """Frequencies (rad/s) to draw models on: three decades below the lowest Nyquist frequency.

    Parameters
    ----------
    models : sequence of LTIModel
    points : int
        Number of log-spaced frequencies.

    Returns
    -------
    ndarray
        Up to pi / Ts for the smallest Ts among the discrete models; with
        continuous models only, a decade beyond their slowest and fastest poles.
    """
    nyquist = [np.pi / m.Ts for m in models if m.Ts is not None]
    if nyquist:
        top = min(nyquist)
        return np.logspace(np.log10(top) - 3, np.log10(top), points)
    radii = np.concatenate([np.abs(m.poles()) for m in models])
    radii = radii[radii > 1e-12]
    low, high = (radii.min() / 10, radii.max() * 10) if radii.size else (1e-2, 1e2)
    return np.logspace(np.log10(low), np.log10(high), points)


def _check_omega(omega: Any, models: Sequence[Model]) -> np.ndarray:
    if omega is None:
        return frequency_grid(models)
    w = np.atleast_1d(np.asarray(omega, dtype=float)).ravel()
    if w.size < 2 or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise DataError("omega must hold at least two finite frequencies > 0 in rad/s.")
    return np.sort(w)


def _nyquist_lines(axes: Sequence[Any], models: Sequence[Model]) -> None:
    for Ts in sorted({m.Ts for m in models if m.Ts is not None}):
        for ax in axes:
            ax.axvline(np.pi / Ts, color="0.5", lw=0.8, ls=":")


def bode(
    models: Mapping[str, Model],
    omega: Any = None,
    confidence: float = 0.95,
    input_names: Sequence[str] | None = None,
) -> Figure:
    """Bode diagram of one or several models, with confidence bands where they carry a covariance.

    Parameters
    ----------
    models : mapping str -> LTIModel
        Label (legend entry) -> model (StateSpace, ARX, ..., UncertainTransferFunction),
        e.g. ``{"experiment 1": m1, "merged": m}``.
    omega : array_like, optional
        Frequencies in rad/s. Default: 300 points over the three decades
        below the lowest Nyquist frequency pi / Ts among the models, so no
        discrete model is drawn beyond its own (continuous-time models only:
        a decade beyond their poles). A dotted line marks each Nyquist frequency.
    confidence : float
        Probability of the two-sided band on |G|.
    input_names : sequence of str, optional
        Input channels to draw, one column each; default every input of
        every model, in order of appearance.

    Returns
    -------
    Figure
        Magnitude (log-log) above phase (degrees) for each output, one column
        per input. Channels are matched by signal name across models.

    Notes
    -----
    The band is ``|G| +- z sigma_|G|`` with sigma_|G| from the 2x2 covariance
    of (Re G, Im G) by first-order propagation (Ljung 1999, Sec. 9.4; see
    :meth:`plantwise.models.FrequencyResponse.magnitude_band`); its lower
    edge is clipped at |G| / 100 to stay on the log axis.
    """
    models = _check_models(models, "bode")
    if not 0 < confidence < 1:
        raise DataError(f"confidence must be in (0, 1); got {confidence!r}.")
    w = _check_omega(omega, list(models.values()))
    names = {label: _signal_names(m) for label, m in models.items()}
    inputs = list(input_names) if input_names is not None else _union([n[0] for n in names.values()])
    outputs = _union([n[1] for n in names.values()])
    unknown = [u for u in inputs if not any(u in n[0] for n in names.values())]
    if not inputs or unknown:
        raise ModelError(f"no model has the inputs {unknown}; the models have {_union([n[0] for n in names.values()])}.")
    fig = _figure(max(4.5, 3.2 * len(inputs)), 3.6 * len(outputs))
    axes = fig.subplots(2 * len(outputs), len(inputs), sharex=True, squeeze=False)
    for k, (label, model) in enumerate(models.items()):
        color = f"C{k % 10}"
        fr = model.freqresp(w)
        response = fr.response
        band = fr.magnitude_band(confidence) if fr.covariance is not None else None
        model_inputs, model_outputs = names[label]
        for col, u in enumerate(inputs):
            if u not in model_inputs:
                continue
            j = model_inputs.index(u)
            for i, y in enumerate(model_outputs):
                row = 2 * outputs.index(y)
                mag_ax, phase_ax = axes[row, col], axes[row + 1, col]
                mag = np.abs(response[:, i, j])
                mag_ax.loglog(w, mag, color=color, lw=1.2, label=label)
                if band is not None:
                    lower = np.maximum(band[0][:, i, j], mag / 100)
                    mag_ax.fill_between(w, lower, band[1][:, i, j], color=color, alpha=0.2, lw=0,
                                        label=f"{label} {100 * confidence:g}%")
                phase = np.degrees(np.unwrap(np.angle(response[:, i, j])))
                phase_ax.semilogx(w, phase, color=color, lw=1.2)
    for col, u in enumerate(inputs):
        for r, y in enumerate(outputs):
            axes[2 * r, col].set_title(f"{u} \u2192 {y}", fontsize=9)
            axes[2 * r, col].set_ylabel("|G|", fontsize=8)
            axes[2 * r + 1, col].set_ylabel("phase [deg]", fontsize=8)
        axes[-1, col].set_xlabel("\u03c9 [rad/s]", fontsize=8)
    for ax in axes.flat:
        ax.grid(True, which="both", lw=0.3)
        ax.tick_params(labelsize=7)
    _nyquist_lines(axes.flat, list(models.values()))
    axes[0, 0].legend(fontsize=7)
    return fig


def step_responses(models: Mapping[str, Model], n_samples: int | None = None, confidence: float = 0.95) -> Figure:
    """Unit step responses of one or several models, one panel per input (column) and output (row).

    Parameters
    ----------
    models : mapping str -> LTIModel
        Label -> model (StateSpace, ARX, ..., UncertainTransferFunction).
    n_samples : int, optional
        Samples of each response; default each model's own decay horizon
        (:meth:`plantwise.models.StateSpace.step`).
    confidence : float
        Probability of the two-sided band ``y +- z std`` drawn where a model's
        :class:`~plantwise.models.TimeResponse` carries a standard deviation
        (first-order propagation of its parameter covariance).

    Returns
    -------
    Figure
        Channels are matched by signal name across models; discrete-time
        responses are drawn as steps.
    """
    models = _check_models(models, "step_responses")
    if not 0 < confidence < 1:
        raise DataError(f"confidence must be in (0, 1); got {confidence!r}.")
    z = float(np.sqrt(2.0) * special.erfinv(confidence))
    names = {label: _signal_names(m) for label, m in models.items()}
    inputs = _union([n[0] for n in names.values()])
    outputs = _union([n[1] for n in names.values()])
    fig = _figure(max(4.5, 3.2 * len(inputs)), max(2.6, 2.2 * len(outputs)))
    axes = fig.subplots(len(outputs), len(inputs), squeeze=False)
    for k, (label, model) in enumerate(models.items()):
        response = model.step(n_samples)
        t, y = response.t, response.y
        style = "steps-post" if model.Ts is not None else "default"
        model_inputs, model_outputs = names[label]
        for j, u in enumerate(model_inputs):
            for i, out in enumerate(model_outputs):
                ax = axes[outputs.index(out), inputs.index(u)]
                ax.plot(t, y[:, i, j], color=f"C{k % 10}", lw=1.2, drawstyle=style, label=label)
                if response.std is not None:
                    half = z * response.std[:, i, j]
                    ax.fill_between(t, y[:, i, j] - half, y[:, i, j] + half, color=f"C{k % 10}", alpha=0.2, lw=0,
                                    step="post" if model.Ts is not None else None,
                                    label=f"{label} {100 * confidence:g}%")
    for (r, out), (c, u) in ((ro, co) for ro in enumerate(outputs) for co in enumerate(inputs)):
        ax = axes[r, c]
        ax.set_title(f"{u} \u2192 {out}", fontsize=9)
        ax.grid(True, lw=0.3)
        ax.tick_params(labelsize=7)
        if r == len(outputs) - 1:
            ax.set_xlabel("time [s]", fontsize=8)
    axes[0, 0].legend(fontsize=7)
    return fig


def singular_values(values: Any, order: int | None = None, title: str | None = None) -> Figure:
    """Stem plot (log scale) of subspace singular values with the chosen order marked.

    Parameters
    ----------
    values : array_like, shape (k,)
        Singular values, largest first (e.g. ``SubspaceEstimate.singular_values``).
    order : int, optional
        Chosen model order n: the first n values are highlighted and a line
        is drawn between value n and n + 1.
    title : str, optional
        Axes title.

    Returns
    -------
    Figure
    """
    s = np.asarray(values, dtype=float).ravel()
    if s.size == 0 or not np.all(np.isfinite(s)) or np.any(s < 0):
        raise DataError("values must be a non-empty 1-D array of finite singular values >= 0.")
    if order is not None and not 0 <= order <= s.size:
        raise DataError(f"order must be between 0 and {s.size} (the number of values); got {order!r}.")
    index = np.arange(1, s.size + 1)
    floor = s[s > 0].min() / 10 if np.any(s > 0) else 1.0
    shown = np.maximum(s, floor)
    fig = _figure(max(4.0, min(10.0, 0.25 * s.size + 3)), 3.0)
    ax = fig.subplots()
    ax.set_yscale("log")
    kept = index <= (order if order is not None else 0)
    ax.vlines(index, floor, shown, color="0.6", lw=1)
    ax.plot(index[~kept], shown[~kept], "o", color="0.5", ms=4, label="discarded" if order is not None else None)
    if order is not None:
        ax.plot(index[kept], shown[kept], "o", color="C3", ms=5, label="kept")
        ax.axvline(order + 0.5, color="C3", ls="--", lw=1, label=f"order {order}")
        ax.legend(fontsize=7)
    ax.set_xlabel("index", fontsize=8)
    ax.set_ylabel("singular value", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, which="both", lw=0.3)
    if title is not None:
        ax.set_title(title, fontsize=9)
    return fig


def _sigma_max(response: np.ndarray) -> np.ndarray:
    """Largest singular value of each (p, m) slice of an (F, p, m) response."""
    return np.linalg.svd(response, compute_uv=False)[:, 0]


def reduced_vs_full(full: StateSpace, reduced: Mapping[str, StateSpace], omega: Any = None) -> Figure:
    """Sigma plot of a full model, its reductions and the reduction errors.

    Parameters
    ----------
    full : StateSpace
        The full-order model.
    reduced : mapping str -> StateSpace
        Label -> reduced model with the inputs and outputs of ``full``.
    omega : array_like, optional
        Frequencies in rad/s; default as in :func:`bode`.

    Returns
    -------
    Figure
        sigma_max(G(i omega)) of each model (solid) and of the error
        ``G_full - G_reduced`` (dashed, same colour as its reduced model).
    """
    if not isinstance(full, StateSpace):
        raise ModelError(f"full must be a StateSpace; got {type(full).__name__}.")
    reduced = _check_models(reduced, "reduced_vs_full")
    for label, model in reduced.items():
        if not isinstance(model, StateSpace) or (model.n_inputs, model.n_outputs) != (full.n_inputs, full.n_outputs):
            raise ModelError(
                f"reduced model {label!r} must be a StateSpace with {full.n_inputs} inputs and "
                f"{full.n_outputs} outputs, as the full model."
            )
    w = _check_omega(omega, [full, *reduced.values()])
    g_full = full.freqresp(w).response
    fig = _figure(6.4, 3.8)
    ax = fig.subplots()
    ax.loglog(w, _sigma_max(g_full), color="k", lw=1.6, label=f"full (n={full.n_states})")
    for k, (label, model) in enumerate(reduced.items()):
        g = model.freqresp(w).response
        color = f"C{k % 10}"
        ax.loglog(w, _sigma_max(g), color=color, lw=1.2, label=f"{label} (n={model.n_states})")
        error = np.maximum(_sigma_max(g_full - g), np.finfo(float).tiny)
        ax.loglog(w, error, color=color, lw=1.0, ls="--", label=f"error {label}")
    _nyquist_lines([ax], [full])
    ax.set_xlabel("\u03c9 [rad/s]", fontsize=8)
    ax.set_ylabel("\u03c3_max", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=7)
    return fig


def validation(
    time: Any,
    measured: Mapping[str, Any],
    simulated: Mapping[str, Any],
    fits: Mapping[str, float] | None = None,
    max_panels: int = 12,
) -> Figure:
    """Measured against simulated signals, one panel per signal with its fit in the title.

    Parameters
    ----------
    time : array_like, shape (N,)
        Sample times.
    measured, simulated : mapping str -> array_like, shape (N,)
        Signals by name; the signals in both are drawn, in the order of ``measured``.
    fits : mapping str -> float, optional
        Fit in percent per signal; default the NRMSE fit
        (:func:`plantwise.models.nrmse_fit`).
    max_panels : int
        At most this many signals are drawn (the first ones); the title says
        how many were left out.

    Returns
    -------
    Figure
    """
    t = np.asarray(time, dtype=float).ravel()
    names = [name for name in measured if name in simulated]
    if not names:
        raise DataError("measured and simulated share no signal name; nothing to compare.")
    if max_panels < 1:
        raise DataError(f"max_panels must be >= 1; got {max_panels!r}.")
    series = {}
    for name in names:
        y, y_hat = (np.asarray(s[name], dtype=float).ravel() for s in (measured, simulated))
        if y.shape != t.shape or y_hat.shape != t.shape:
            raise DataError(
                f"signal {name!r}: measured ({y.size}), simulated ({y_hat.size}) and time ({t.size}) "
                "must have the same length."
            )
        series[name] = (y, y_hat)
    shown = names[:max_panels]
    n_cols = 1 if len(shown) < 4 else 2
    n_rows = -(-len(shown) // n_cols)
    fig = _figure(6.4 if n_cols == 1 else 10.0, 1.9 * n_rows + 0.6)
    axes = fig.subplots(n_rows, n_cols, sharex=True, squeeze=False)
    for ax, name in zip(axes.flat, shown):
        y, y_hat = series[name]
        ax.plot(t, y, color="0.3", lw=1.0, label="measured")
        ax.plot(t, y_hat, color="C1", lw=1.0, ls="--", label="simulated")
        fit = fits.get(name) if fits is not None else (nrmse_fit(y, y_hat) if np.ptp(y) > 0 else None)
        ax.set_title(name if fit is None else f"{name}: fit {fit:.1f}%", fontsize=9)
        ax.grid(True, lw=0.3)
        ax.tick_params(labelsize=7)
    for ax in axes.flat[len(shown):]:
        ax.set_axis_off()
    for ax in axes[-1]:
        ax.set_xlabel("time [s]", fontsize=8)
    axes[0, 0].legend(fontsize=7)
    if len(names) > len(shown):
        fig.suptitle(f"first {len(shown)} of {len(names)} signals", fontsize=9)
    return fig


def alarm_timeline(
    alarms: Sequence[Alarm],
    time_range: tuple[float, float],
    fault_time: float | None = None,
    signals: Sequence[str] | None = None,
) -> Figure:
    """Alarms on a time axis, one row per residual group, one marker per test.

    Parameters
    ----------
    alarms : sequence of Alarm
        Alarms of a detector run (:class:`plantwise.detect.Alarm`).
    time_range : (float, float)
        Start and end of the monitored period in seconds.
    fault_time : float, optional
        Time a fault was injected; drawn as a vertical line, and the delay of
        the first alarm after it goes into the title.
    signals : sequence of str, optional
        Rows (group names), top to bottom, so quiet groups show too; default
        the groups that raised an alarm, in order of their first alarm.
        Alarms of groups not listed are not drawn.

    Returns
    -------
    Figure
    """
    start, end = (float(v) for v in time_range)
    if not (np.isfinite(start) and np.isfinite(end) and start < end):
        raise DataError(f"time_range must be (start, end) with start < end; got {time_range!r}.")
    alarms = list(alarms)
    rows = list(signals) if signals is not None else _union([[a.group for a in alarms]])
    tests = _union([[a.test for a in alarms]])
    fig = _figure(8.0, max(1.8, 0.32 * len(rows) + 1.2))
    ax = fig.subplots()
    markers = "o^sDvP*X"
    for k, test in enumerate(tests):
        hits = [a for a in alarms if a.test == test and a.group in rows]
        ax.plot([a.time for a in hits], [rows.index(a.group) for a in hits], ls="none",
                marker=markers[k % len(markers)], ms=5, color=f"C{k % 10}", alpha=0.8, label=test)
    title = f"{len(alarms)} alarm{'s' if len(alarms) != 1 else ''}"
    if fault_time is not None:
        ax.axvline(fault_time, color="C3", ls="--", lw=1.2, label="fault injected")
        after = [a.time for a in alarms if a.time >= fault_time]
        title += f"; first after the fault at t = {min(after):.4g} s (delay {min(after) - fault_time:.4g} s)" \
            if after else "; none after the fault"
    ax.set_yticks(range(len(rows)), rows, fontsize=7)
    ax.set_ylim(len(rows) - 0.5, -0.5)
    ax.set_xlim(start, end)
    ax.set_xlabel("time [s]", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, axis="x", lw=0.3)
    ax.set_title(title, fontsize=9)
    if tests or fault_time is not None:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    return fig
