"""Seed Sec. 2.2 example: merging three ARX models of one 4th-order system by equivalent data.

The system B(s)/A(s) = w1^2 w2^2 / ((s^2 + 2 xi1 w1 s + w1^2)(s^2 + 2 xi2 w2 s + w2^2)),
w1 = 2, w2 = 5, xi1 = 0.3, xi2 = 0.1, sampled with ZOH at Ts = 0.2 s, is identified from
three 300-sample experiments whose inputs are concentrated around the first resonance,
the second resonance and at low frequency (SNR 30 dB), as ARX models of orders 2, 3 and 1
(each records its input's spectrum in its provenance). They are merged into order 4 by
band-limited equivalent data (:func:`plantwise.combine.merge`, the default across structures),
with Steiglitz-McBride re-fitting, and in the frequency domain; the references are an ARX(4)
fitted to the pooled raw data of all three experiments and the merge's floor
(``MergeResult.floor``: the infinite-length merge at the recorded spectra). Bands:
wide (+-0.5 / +-1 rad/s around the resonances, below 0.5), +-15 % of the centres
(1.7-2.3 / 4.25-5.75, below 0.3) and narrow (+-0.1, below 0.15); noise in the equation
(ARX) or at the output. Monte Carlo over ``--runs`` repetitions.

The narrow +-0.1 case cannot do much better than its floor, whatever the merge: a 60 s record
resolves 2 pi / 60 = 0.105 rad/s, so each source carries about one complex gain near its
centre frequency, and four such gains cannot pin down an eighth-order ARX(4) between them.

Writes ``merge_three_models.png`` and ``merge_three_models.json`` under
``examples/output/merge_three_models/``.

Last line printed: one JSON object with ``runs``; ``wide_frac_better``, ``rel15_frac_better`` and
``narrow_oe_frac_better`` (runs where the merged model beats every source: wide and +-15 % bands
with equation error, narrow bands with output error) and ``wide_ratio_to_pooled``,
``rel15_ratio_to_pooled``, ``narrow_oe_ratio_to_pooled`` (median frequency-response error of the
merged model over the pooled ARX(4)'s); ``narrow_ratio_to_floor`` (narrow, equation error: median
of the merged error over the floor's); ``band_coverage_median`` (the lowest, over those four cases,
of the median fraction of frequencies where the 95 % band of the chi-square-scaled merged model
covers the true magnitude), ``band_width_ratio_median`` (the highest, over the cases, of the median
RMS band half-width over the RMS actual magnitude error); ``same_structure_max_diff`` (merge against
the weighted mean of parameters, one structure); ``table`` (every case, with the Steiglitz-McBride
and frequency-domain merges, the floor, and the bands without the chi-square scaling).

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
BANDS = {"narrow": [(1.9, 2.1), (4.9, 5.1), (0.0, 0.15)], "wide": [(1.5, 2.5), (4.0, 6.0), (0.0, 0.5)],
         "rel15": [(1.7, 2.3), (4.25, 5.75), (0.0, 0.3)]}
CASES = {"wide": ("wide", "equation"), "rel15": ("rel15", "equation"), "narrow_oe": ("narrow", "output"),
         "narrow": ("narrow", "equation"), "wide_oe": ("wide", "output")}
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


def _band_figures(model: ARX, g0: np.ndarray, omega: np.ndarray) -> tuple[float, float]:
    """Coverage of |g0| by the 95 % magnitude band, and RMS half-width over RMS magnitude error."""
    resp = model.freqresp(omega)
    lo, hi = resp.magnitude_band(0.95)
    lo, hi = lo[:, 0, 0], hi[:, 0, 0]
    mag0 = np.abs(g0)
    coverage = float(np.mean((mag0 >= lo) & (mag0 <= hi)))
    error = np.abs(resp.magnitude[:, 0, 0] - mag0)
    width = float(np.sqrt(np.mean(((hi - lo) / 2) ** 2)) / max(np.sqrt(np.mean(error**2)), 1e-300))
    return coverage, width


def one_run(seed: int, bands: list, noise: str, omega: np.ndarray, length: int = LENGTH) -> dict:
    rng = np.random.default_rng(seed)
    true = true_system()
    data = [experiment(true, band, rng, noise) for band in bands]
    models = [arx(d, (n, n, 1)).model for d, n in zip(data, ORDERS)]
    pooled = arx(IOData.merge(*data), (4, 4, 1)).model
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlantwiseWarning)
        result = merge(models, structure=(4, 4, 1), length=length, rng=seed)
        refitted = merge(models, structure=(4, 4, 1), length=length, rng=seed, steiglitz_mcbride=True)
    g0 = true.freqresp(omega).response[:, 0, 0]
    fd_err = relative_error(merge_frequency(models, omega).response[:, 0, 0], g0)
    coverage, width = _band_figures(result.scaled_model(), g0, omega)
    raw_coverage, raw_width = _band_figures(result.model, g0, omega)
    return {
        "merged": fr_error(result.model, true, omega), "sm": fr_error(refitted.model, true, omega),
        "sm_passes": refitted.passes, "floor": fr_error(result.floor, true, omega),
        "sources": [fr_error(m, true, omega) for m in models], "pooled": fr_error(pooled, true, omega),
        "fd": fd_err, "coverage": coverage, "width": width, "scale": result.consistency.scale,
        "raw_coverage": raw_coverage, "raw_width": raw_width,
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
    sm = np.array([r["sm"] for r in runs])
    sources = np.array([r["sources"] for r in runs])
    pooled = np.array([r["pooled"] for r in runs])
    floor = np.array([r["floor"] for r in runs])
    fd = np.array([r["fd"] for r in runs])
    return {
        "frac_better": float(np.mean(np.all(merged[:, None] < sources, axis=1))),
        "ratio_to_pooled": float(np.median(merged / pooled)),
        "ratio_to_floor": float(np.median(merged / floor)),
        "floor_ratio_to_pooled": float(np.median(floor / pooled)),
        "sm_frac_better": float(np.mean(np.all(sm[:, None] < sources, axis=1))),
        "sm_ratio_to_pooled": float(np.median(sm / pooled)),
        "sm_passes_median": float(np.median([r["sm_passes"] for r in runs])),
        "fd_ratio_to_pooled": float(np.median(fd / pooled)),
        "band_coverage_median": float(np.median([r["coverage"] for r in runs])),
        "band_width_ratio_median": float(np.median([r["width"] for r in runs])),
        "scale_median": float(np.median([r["scale"] for r in runs])),
        "unscaled_coverage_median": float(np.median([r["raw_coverage"] for r in runs])),
        "unscaled_width_ratio_median": float(np.median([r["raw_width"] for r in runs])),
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
    for case, (bands, noise) in CASES.items():
        table[case] = summarize([one_run(seed, BANDS[bands], noise, omega, args.length) for seed in range(runs)])
    columns = ("frac_better", "ratio_to_pooled", "ratio_to_floor", "floor_ratio_to_pooled", "sm_frac_better",
               "sm_ratio_to_pooled", "fd_ratio_to_pooled", "band_coverage_median", "band_width_ratio_median")
    print(f"{'case':<11}" + "".join(f"{c:>24}" for c in columns))
    for case, row in table.items():
        print(f"{case:<11}" + "".join(f"{row[c]:>24.3f}" for c in columns))
    path = figure(0, args.output, omega)
    required = ("wide", "rel15", "narrow_oe", "narrow")
    summary = {
        "runs": runs,
        "wide_frac_better": table["wide"]["frac_better"],
        "wide_ratio_to_pooled": table["wide"]["ratio_to_pooled"],
        "rel15_frac_better": table["rel15"]["frac_better"],
        "rel15_ratio_to_pooled": table["rel15"]["ratio_to_pooled"],
        "narrow_oe_frac_better": table["narrow_oe"]["frac_better"],
        "narrow_oe_ratio_to_pooled": table["narrow_oe"]["ratio_to_pooled"],
        "narrow_ratio_to_floor": table["narrow"]["ratio_to_floor"],
        "band_coverage_median": min(table[c]["band_coverage_median"] for c in required),
        "band_width_ratio_median": max(table[c]["band_width_ratio_median"] for c in required),
        "same_structure_max_diff": same_structure_check(123),
        "table": table,
    }
    (args.output / "merge_three_models.json").write_text(json.dumps(summary, indent=2))
    print(f"figure: {path}")
    print_headline(summary)
    return summary


if __name__ == "__main__":
    main()
