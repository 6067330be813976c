"""Seed Sec. 2.4 example: the oil-fired steam boiler identified with prior information (P4SID).

A second-order drum-pressure model with inputs fuel flow F and steam demand SD, simulated
(continuous time, ZOH at Ts = 4 s)::

    heat release  x' = (F - x) / T_f                     T_f = 40 s (firing and heat storage)
    pressure      p' = (12.08 x - SD - p) / T_p          T_p = 8 s

so the steady gains are G_F = 12.08 and G_SD = -1: one unit of fuel makes 12.08 units of steam
(the seed's Fuel2Steam, relative gain 12.08), and pressure answers steam demand fast (settled
within 48 s) but fuel only through the slow firing lag.

Identification data (1000 samples) come from normal operation: the steam demand wanders (AR(1)
noise, pole 0.9) and the fuel follows it by feedforward, SD / 12.08, plus a small independent
part, so the inputs are strongly collinear (correlation about 0.97). The pressure measurement
carries heavy, slowly drifting noise (AR(1), pole 0.95) with 1.5 times the standard deviation
of the noise-free pressure. Validation data (1000 samples) have inputs moving more
independently (correlation 0.5); the fit is the NRMSE of the simulated model output against
the noise-free validation pressure, as in the seed's table.

Methods: P4SID of order 2 (horizon 60 = 240 s, past window 10) with the seed's prior: the gain
ratio G_F / G_SD = -12.08, fast response from steam demand (settled after 48 s, std 0.01),
a smooth step response (``Smooth()``, level by marginal likelihood) and no direct feedthrough;
N4SID and MOESP of order 2 (horizon 20) and ARX with na = 2, nb = (2, 2), nk = (1, 1); over
``--runs`` Monte Carlo runs (100; ``--quick`` 20).

Writes ``step_responses.png`` (seed Figure 12) and ``boiler_prior.json`` under
``examples/output/boiler_prior/``.

Last line printed: one JSON object with ``runs``, ``p4sid_frac_gain_within_1pct``,
``unconstrained_median_gain_err`` (the smallest median relative gain error among the methods
without prior), ``p4sid_median_fit`` and ``best_other_median_fit``.

Usage: ``python examples/boiler_prior.py [--quick] [--runs N] [--output DIR]``.
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import warnings
from pathlib import Path

import numpy as np
from scipy import signal

from plantwise.data import IOData
from plantwise.errors import PlantwiseWarning
from plantwise.identify import arx, moesp, n4sid, p4sid
from plantwise.identify import priors as P
from plantwise.models import StateSpace, nrmse_fit
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

TS, T_F, T_P, RATIO = 4.0, 40.0, 8.0, 12.08
N, HORIZON, PAST = 1000, 60, 10
CORRELATION, VALIDATION_CORRELATION = 0.97, 0.5
NOISE_LEVEL, NOISE_POLE = 1.5, 0.95
PRIOR = (
    P.GainRatio("p", "F", "SD", -RATIO),
    P.NoFeedthrough(),
    P.Smooth(),
    P.SettlingTime("SD", "p", 48.0, std=0.01),
)


def boiler() -> StateSpace:
    A = np.array([[-1 / T_F, 0.0], [RATIO / T_P, -1 / T_P]])
    B = np.array([[1 / T_F, 0.0], [0.0, -1 / T_P]])
    C = np.array([[0.0, 1.0]])
    return StateSpace(A, B, C, np.zeros((1, 2)), Ts=None, input_names=["F", "SD"], output_names=["p"]).discretize(TS)


def _ar1(n: int, pole: float, rng: np.random.Generator) -> np.ndarray:
    x = signal.lfilter([1.0], [1.0, -pole], rng.standard_normal(n))
    return x / np.std(x)


def inputs(n: int, correlation: float, rng: np.random.Generator) -> np.ndarray:
    """Steam demand wandering, fuel = SD / 12.08 + an independent part giving ``correlation``."""
    sd = _ar1(n, 0.9, rng)
    follow = sd / RATIO
    spread = np.std(follow) * np.sqrt(1 - correlation**2) / correlation
    return np.column_stack([follow + spread * _ar1(n, 0.9, rng), sd])


def relative_gain(model: StateSpace) -> float:
    g = np.asarray(model.dcgain())[0]
    return float(-g[0] / g[1])


def arx_as_statespace(data: IOData) -> StateSpace:
    return arx(data, (2, [2, 2], [1, 1])).model.to_statespace()


METHODS = {
    "P4SID": (2, lambda d: p4sid(d, 2, future=HORIZON, prior=PRIOR, past=PAST).model),
    "N4SID": (2, lambda d: n4sid(d, 2, horizon=20).model),
    "MOESP": (2, lambda d: moesp(d, 2, horizon=20).model),
    "ARX": ("[2 2 2 1 1]", arx_as_statespace),
}


def one_run(seed: int) -> tuple[dict, dict[str, StateSpace], float]:
    rng = np.random.default_rng(seed)
    true = boiler()
    u = inputs(N, CORRELATION, rng)
    y0 = true.simulate(u)
    y = y0 + NOISE_LEVEL * np.std(y0) * _ar1(N, NOISE_POLE, rng)[:, None]
    data = IOData(y, u, Ts=TS, input_names=["F", "SD"], output_names=["p"])
    u_val = inputs(N, VALIDATION_CORRELATION, rng)
    y_val = true.simulate(u_val)[:, 0]
    out, models = {}, {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlantwiseWarning)  # e.g. unstable subspace estimates on these data
        for name, (_, fit_method) in METHODS.items():
            model = fit_method(data)
            models[name] = model
            out[name] = {"fit": nrmse_fit(y_val, model.simulate(u_val)[:, 0]), "gain": relative_gain(model)}
    return out, models, float(np.corrcoef(u.T)[0, 1])


def figure(models: dict[str, StateSpace], folder: Path) -> Path:
    plt = pyplot()

    n = 80
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharex=True)
    true = boiler().step(n)
    for j, (ax, name) in enumerate(zip(axes, ["fuel flow F", "steam demand SD"])):
        ax.plot(true.t, true.y[:, 0, j], "k--", lw=2, label="true")
        for label, model in models.items():
            resp = model.step(n)
            ax.plot(resp.t, resp.y[:, 0, j], label=label)
        ax.set_title(f"step from {name} to drum pressure")
        ax.set_xlabel("time (s)")
    axes[0].legend(fontsize=8)
    fig.suptitle("Oil-fired boiler: step responses of the identified models (seed Fig. 12), run 0")
    fig.tight_layout()
    return save_figure(fig, folder / "step_responses.png")


def main(argv: list[str] | None = None) -> dict:
    parser = ScriptParser(__doc__, __file__, quick="20 runs instead of 100")
    parser.add_argument("--runs", type=int, default=None)
    args = parser.parse_args(argv)
    runs = args.runs or (20 if args.quick else 100)

    results, correlations, first = [], [], None
    for seed in range(runs):
        out, models, corr = one_run(seed)
        results.append(out)
        correlations.append(corr)
        first = first or models
    table = {}
    print(f"input correlation (identification data): median {np.median(correlations):.3f}")
    print(f"{'method':<8}{'order':>14}{'median fit %':>14}{'median rel. gain':>18}{'median |err|':>14}{'within 1%':>11}")
    for name, (order, _) in METHODS.items():
        fits = np.array([r[name]["fit"] for r in results])
        gains = np.array([r[name]["gain"] for r in results])
        err = np.abs(gains / RATIO - 1)
        table[name] = {"order": str(order), "median_fit": float(np.median(fits)), "median_gain": float(np.median(gains)),
                       "median_gain_err": float(np.median(err)), "frac_within_1pct": float(np.mean(err <= 0.01))}
        row = table[name]
        print(f"{name:<8}{row['order']:>14}{row['median_fit']:>14.1f}{row['median_gain']:>18.2f}"
              f"{row['median_gain_err']:>14.3f}{row['frac_within_1pct']:>11.2f}")
    path = figure(first, args.output)
    others = [name for name in METHODS if name != "P4SID"]
    summary = {
        "runs": runs,
        "p4sid_frac_gain_within_1pct": table["P4SID"]["frac_within_1pct"],
        "unconstrained_median_gain_err": min(table[name]["median_gain_err"] for name in others),
        "p4sid_median_fit": table["P4SID"]["median_fit"],
        "best_other_median_fit": max(table[name]["median_fit"] for name in others),
    }
    (args.output / "boiler_prior.json").write_text(json.dumps({"summary": summary, "table": table}, indent=2))
    print(f"figure: {path}")
    print_headline(summary)
    return summary


if __name__ == "__main__":
    main()
