"""Seed Sec. 2.2 example: merging three ARX models of one 4th-order system by equivalent data.

The system B(s)/A(s) = w1^2 w2^2 / ((s^2 + 2 xi1 w1 s + w1^2)(s^2 + 2 xi2 w2 s + w2^2)),
w1 = 2, w2 = 5, xi1 = 0.3, xi2 = 0.1, sampled with ZOH at Ts = 0.2 s, is identified from
three 300-sample experiments whose inputs are concentrated around the first resonance,
the second resonance and at low frequency (SNR 30 dB, equation-error noise), as ARX models
of orders 2, 3 and 1. They are merged into order 4 with equivalent data (time domain) and,
for comparison, in the frequency domain; the reference is an ARX(4) fitted to the pooled
raw data of all three experiments. Monte Carlo over ``--runs`` repetitions.

Writes ``merge_three_models.png`` and ``merge_three_models.json`` under
``examples/output/merge_three_models/``.

Last line printed: one JSON object with ``runs`` and, for narrow bands with equation-error noise,
``frac_runs_better_than_each`` (runs where the merged model beats every source),
``median_ratio_to_pooled`` (frequency-response error of the merged model / of the pooled ARX(4)),
``median_ratio_fd_to_pooled`` (the same for the frequency-domain merge), ``band_coverage_median``,
and ``same_structure_max_diff`` (merge against the weighted mean of parameters, one structure).

Usage: ``python examples/merge_three_models.py [--quick] [--runs N] [--length L] [--output DIR]``.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
from scipy import signal

from plantwise.combine import merge, merge_frequency, merge_parameters
from plantwise.data import IOData
from plantwise.errors import PlantwiseWarning
from plantwise.identify import arx
from plantwise.models import ARX, StateSpace
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

TS = 0.2
W1, W2, XI1, XI2 = 2.0, 5.0, 0.3, 0.1
BANDS = {"narrow": [(1.9, 2.1), (4.9, 5.1), (0.0, 0.15)], "wide": [(1.5, 2.5), (4.0, 6.0), (0.0, 0.5)]}
ORDERS = (2, 3, 1)
LENGTH = 50  # equivalent-data length of the seed's example


def true_system() -> ARX:
    num = [W1**2 * W2**2]
    den = np.polymul([1, 2 * XI1 * W1, W1**2], [1, 2 * XI2 * W2, W2**2])
    A, B, C, D = signal.tf2ss(num, den)
    sysd = StateSpace(A, B, C, D, Ts=None).discretize(TS)
    b, a = signal.ss2tf(np.asarray(sysd.A), np.asarray(sysd.B), np.asarray(sysd.C), np.asarray(sysd.D))
    return ARX(a=a, b=[b[0][1:]], nk=1, Ts=TS)


def band_input(n: int, band: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    """Sum of sinusoids with random phases in ``band`` (rad/s)."""
    lo, hi = band
    freqs = np.linspace(max(lo, 0.02), hi, 8)
    t = np.arange(n) * TS
    u = sum(np.cos(w * t + rng.uniform(0, 2 * np.pi)) for w in freqs)
    return u / np.std(u)


def experiment(true: ARX, band: tuple[float, float], rng: np.random.Generator, noise: str) -> IOData:
    u = band_input(300, band, rng)
    clean = true.simulate(u[:, None])
    sigma = np.std(clean) / 10 ** (30 / 20)
    e = sigma * rng.standard_normal(300)
    y = true.simulate(u[:, None], e=e) if noise == "equation" else clean + e
    return IOData(y, u, Ts=TS, allow_constant=True)


def relative_error(g: np.ndarray, g0: np.ndarray) -> float:
    """RMS over frequency of g - g0 relative to the RMS of g0."""
    return float(np.sqrt(np.mean(np.abs(g - g0) ** 2)) / np.sqrt(np.mean(np.abs(g0) ** 2)))


def fr_error(model: ARX, true: ARX, omega: np.ndarray) -> float:
    return relative_error(model.freqresp(omega).response[:, 0, 0], true.freqresp(omega).response[:, 0, 0])


def one_run(seed: int, bands: list, noise: str, omega: np.ndarray, length: int = LENGTH) -> dict:
    rng = np.random.default_rng(seed)
    true = true_system()
    data = [experiment(true, band, rng, noise) for band in bands]
    models = [arx(d, (n, n, 1)).model for d, n in zip(data, ORDERS)]
    pooled = arx(IOData.merge(*data), (4, 4, 1)).model
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlantwiseWarning)
        result = merge(models, structure=(4, 4, 1), length=length, rng=seed)
    merged = result.model
    g0 = true.freqresp(omega).response[:, 0, 0]
    fd_err = relative_error(merge_frequency(models, omega).response[:, 0, 0], g0)
    scaled = result.scaled_model().freqresp(omega)
    lo, hi = scaled.magnitude_band(0.95)
    mag0 = np.abs(g0)
    coverage = float(np.mean((mag0 >= lo[:, 0, 0]) & (mag0 <= hi[:, 0, 0])))
    errs = [fr_error(m, true, omega) for m in models]
    return {
        "merged": fr_error(merged, true, omega), "sources": errs, "pooled": fr_error(pooled, true, omega),
        "fd": fd_err, "coverage": coverage, "scale": result.consistency.scale,
    }


def same_structure_check(seed: int) -> float:
    rng = np.random.default_rng(seed)
    true = true_system()
    models = [arx(experiment(true, band, rng, "equation"), (4, 4, 1)).model for band in BANDS["wide"]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlantwiseWarning)
        merged = merge(models).model
    theta, _ = merge_parameters(models)
    return float(np.max(np.abs(merged.parameters - theta)) / np.max(np.abs(theta)))


def figure(seed: int, folder: Path, omega: np.ndarray) -> Path:
    plt = pyplot()

    rng = np.random.default_rng(seed)
    true = true_system()
    data = [experiment(true, band, rng, "equation") for band in BANDS["narrow"]]
    models = [arx(d, (n, n, 1)).model for d, n in zip(data, ORDERS)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlantwiseWarning)
        result = merge(models, structure=(4, 4, 1), rng=seed)
    fig, (ax_m, ax_s) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for label, model in [(f"model {k + 1} (order {n})", m) for k, (n, m) in enumerate(zip(ORDERS, models))] + [
            ("merged (order 4)", result.scaled_model())]:
        resp = model.freqresp(omega)
        ax_m.loglog(omega, resp.magnitude[:, 0, 0], label=label)
        ax_s.loglog(omega, resp.std_magnitude[:, 0, 0], label=label)
    ax_m.loglog(omega, true.freqresp(omega).magnitude[:, 0, 0], "k--", label="true system")
    ax_m.set_ylabel("|G| mean")
    ax_s.set_ylabel("std |G|")
    ax_s.set_xlabel("frequency (rad/s)")
    ax_m.legend(fontsize=7)
    ax_m.set_title("Merging three models by equivalent data (seed Fig. 5)")
    fig.tight_layout()
    return save_figure(fig, folder / "merge_three_models.png")


def summarize(runs: list[dict]) -> dict:
    merged = np.array([r["merged"] for r in runs])
    sources = np.array([r["sources"] for r in runs])
    pooled = np.array([r["pooled"] for r in runs])
    fd = np.array([r["fd"] for r in runs])
    return {
        "frac_runs_better_than_each": float(np.mean(np.all(merged[:, None] < sources, axis=1))),
        "median_ratio_to_pooled": float(np.median(merged / pooled)),
        "median_ratio_fd_to_pooled": float(np.median(fd / pooled)),
        "band_coverage_median": float(np.median([r["coverage"] for r in runs])),
        "median_merged_error": float(np.median(merged)),
        "median_pooled_error": float(np.median(pooled)),
    }


def main(argv: list[str] | None = None) -> dict:
    parser = ScriptParser(__doc__, __file__, quick="20 runs instead of 100")
    parser.add_argument("--runs", type=int, default=None)
    parser.add_argument("--length", type=int, default=LENGTH, help="equivalent-data length (seed: 50)")
    args = parser.parse_args(argv)
    runs = args.runs or (20 if args.quick else 100)

    omega = np.linspace(0.01, np.pi / TS, 400)
    table = {}
    for bands in ("narrow", "wide"):
        for noise in ("equation", "output"):
            results = [one_run(seed, BANDS[bands], noise, omega, args.length) for seed in range(runs)]
            table[f"{bands}/{noise}"] = summarize(results)
    print(f"{'case':<18}{'better than each':>18}{'merged/pooled':>15}{'fd/pooled':>11}{'coverage':>10}")
    for case, row in table.items():
        print(f"{case:<18}{row['frac_runs_better_than_each']:>18.2f}{row['median_ratio_to_pooled']:>15.2f}"
              f"{row['median_ratio_fd_to_pooled']:>11.2f}{row['band_coverage_median']:>10.2f}")
    path = figure(0, args.output, omega)
    head = table["narrow/equation"]
    summary = {
        "runs": runs,
        "frac_runs_better_than_each": head["frac_runs_better_than_each"],
        "median_ratio_to_pooled": head["median_ratio_to_pooled"],
        "median_ratio_fd_to_pooled": head["median_ratio_fd_to_pooled"],
        "band_coverage_median": head["band_coverage_median"],
        "same_structure_max_diff": same_structure_check(123),
    }
    (args.output / "merge_three_models.json").write_text(json.dumps({"summary": summary, "table": table}, indent=2))
    print(f"figure: {path}")
    print_headline(summary)
    return summary


if __name__ == "__main__":
    main()
