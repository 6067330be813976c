"""Seed Sec. 2.6 example: grey-box identification of one boiler with a mixed OE / ARMAX criterion.

The plant is boiler 1 of the seed's boiler house (Sec. 2.7 equations, ``boiler_unit``: inputs fuel
flow FF and header pressure p, output steam flow SF; T = 5 s, V = 300, K = 100, Ks = 10) with two
things the grey-box structure does not have:

- a small unmodelled dynamic: the combustion loop adds a lag of 1.5 s to the fuel path,
  FF -> g is Ks / ((T s + 1)(1.5 s + 1)) instead of Ks / (T s + 1);
- coloured output noise: AR(1) with pole 0.9, standard deviation 20 % of the noise-free SF.

Sampled at Ts = 1 s; inputs are random binary signals (band 0-0.2 of Nyquist; p at a tenth of FF's
amplitude). The grey-box model is ``boiler_unit(T, V, K, Ks=10)`` with T, V, K unknown (started at
10, 150, 50), an innovation gain K_e added by the toolkit and an estimated initial state.

For each weight w of the simulation term in ``greyest`` (w = 1 pure output error, w = 0 pure ARMAX,
and a sweep between), and once with the 10-step prediction error added to the w = 0.5 criterion,
the estimate is scored on fresh validation data (2000 samples, initial state fitted per criterion):
NRMSE simulation fit, one-step fit, and the RMS error of 10-step-ahead predictions (k = 10 s, an
MPC horizon). Medians over ``--runs`` data realizations (20; ``--quick`` 5). The winner is the w with
the smallest median 10-step error, the MPC-relevant criterion. For w = 1 the model has no noise
model (K_e = 0), so its predictions at any horizon are its simulation.

Coverage study: ``--coverage-runs`` (100; ``--quick`` 30) fits with w = 1 on data simulated from the
grey-box structure itself (white output noise), counting how often the 95 % intervals of T, V, K
contain the true values; ``coverage_95`` is the fraction over all runs and parameters.

Writes ``validation.png`` (validation simulation of the best mix, OE and ARMAX against the measured
and noise-free output), ``criteria_vs_mix.png`` and ``greybox_boiler.json`` (``_quick`` suffix with
``--quick``) under ``examples/output/greybox_boiler/``.

Usage::

    python examples/greybox_boiler.py --quick
    python examples/greybox_boiler.py [--runs N] [--coverage-runs M] [--output DIR]

Last line printed: one JSON object with ``coverage_95``, ``best_mix`` (the winner on the 10-step
error), ``best_mix_criterion`` (that criterion, in words), ``fit_sim_by_mix`` (w -> median
validation simulation fit, %), ``kstep_err_by_mix`` (w -> median 10-step RMS error),
``fit_pred1_by_mix`` (w -> median one-step fit, %), ``best_mix_sim`` and ``best_mix_pred1`` (the
winners on those two fits), ``runs`` and ``coverage_runs``.
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import time
from pathlib import Path

import numpy as np
from scipy import signal

from plantwise.data import IOData, idinput
from plantwise.identify.greybox import GreyBoxEstimate, GreyBoxModel, greyest
from plantwise.models import StateSpace
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure
from plantwise.workflows.demo import boiler_unit

TS = 1.0
TRUE = {"T": 5.0, "V": 300.0, "K": 100.0}
KS = 10.0
FUEL_LAG = 1.5  # s, the unmodelled combustion dynamics
NOISE_POLE, NOISE_LEVEL = 0.9, 0.2
N_EST = N_VAL = 2000
K_STEP = 10
MIXES = (0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0)
START = {"T": 10.0, "V": 150.0, "K": 50.0}
BOUNDS = {"T": (0.5, 100.0), "V": (10.0, 5000.0), "K": (1.0, 1000.0)}
NAMES = {"input_names": ["FF", "p"], "output_names": ["SF"]}
COVERAGE_N, COVERAGE_NOISE = 1000, 0.2


def true_plant() -> StateSpace:
    """Seed 2.7 boiler with the extra fuel lag: states fuel f, generation g, drum pressure p_d."""
    T, V, K = TRUE["T"], TRUE["V"], TRUE["K"]
    A = [[-1 / FUEL_LAG, 0, 0], [KS / T, -1 / T, 0], [0, 1 / V, -K / V]]
    B = [[1 / FUEL_LAG, 0], [0, 0], [0, K / V]]
    return StateSpace(A, B, [[0, 0, K]], [[0, -K]], Ts=None, **NAMES).discretize(TS)


def greybox_model() -> GreyBoxModel:
    return GreyBoxModel(lambda T, V, K: boiler_unit(T, V, K, KS), START, bounds=BOUNDS, continuous=True, Ts=TS,
                        **NAMES, state_names=["steam_generation", "drum_pressure"])


def inputs(n: int, rng: np.random.Generator) -> np.ndarray:
    return idinput(n, "rbs", band=(0.0, 0.2), n_channels=2, rng=rng) * np.array([1.0, 0.1])


def experiment(plant: StateSpace, n: int, rng: np.random.Generator) -> tuple[IOData, np.ndarray]:
    """Data with AR(1) output noise (the first 500 noise samples discarded as transient)."""
    u = inputs(n, rng)
    clean = plant.simulate(u)
    v = signal.lfilter([1.0], [1.0, -NOISE_POLE], rng.standard_normal(n + 500))[500:]
    v *= NOISE_LEVEL * np.std(clean) / np.std(v)
    return IOData(clean + v[:, None], u, Ts=TS, **NAMES), clean


def scores(fit: GreyBoxEstimate, val: IOData) -> dict:
    return {
        "fit_sim": float(fit.compare(val)[0]),
        "fit_pred1": float(fit.compare(val, 1)[0]),
        "kstep_rms": float(np.sqrt(np.mean((val.y - fit.predict(val, K_STEP)) ** 2))),
        **{k: float(fit.parameters[k]) for k in TRUE},
    }


def sweep(runs: int, plant: StateSpace, model: GreyBoxModel) -> tuple[dict, dict, list]:
    """Scores of every configuration and run; the first run's fits and validation data for the figure."""
    configs = [(f"{w:g}", w, None) for w in MIXES] + [(f"0.5+k{K_STEP}", 0.5, K_STEP)]
    table: dict[str, list[dict]] = {label: [] for label, _, _ in configs}
    keep: dict = {}
    seconds = []
    for run in range(runs):
        rng = np.random.default_rng(100 + run)
        est, _ = experiment(plant, N_EST, rng)
        val, val_clean = experiment(plant, N_VAL, rng)
        for label, w, k in configs:
            start = time.perf_counter()
            fit = greyest(est, model, mix=w, prediction_horizon=k)
            seconds.append(time.perf_counter() - start)
            table[label].append(scores(fit, val))
            if run == 0:
                keep[label] = fit
        if run == 0:
            keep["validation"] = (val, val_clean)
    return table, keep, seconds


def coverage(runs: int, model: GreyBoxModel) -> tuple[float, list[float]]:
    """Fraction of 95 % intervals (OE, w = 1) containing the truth, data from the structure itself."""
    oe = GreyBoxModel(lambda T, V, K: boiler_unit(T, V, K, KS), START, bounds=BOUNDS, continuous=True, Ts=TS,
                      **NAMES, noise="none", x0="zero")
    sys = oe.statespace(TRUE)
    hits = []
    for run in range(runs):
        rng = np.random.default_rng(10_000 + run)
        u = inputs(COVERAGE_N, rng)
        clean = sys.simulate(u)
        y = clean + COVERAGE_NOISE * np.std(clean) * rng.standard_normal(clean.shape)
        intervals = greyest(IOData(y, u, Ts=TS, **NAMES), oe, mix=1.0).intervals(0.95)
        hits.append([intervals[k][0] <= v <= intervals[k][1] for k, v in TRUE.items()])
    hits = np.array(hits)
    return float(hits.mean()), hits.mean(axis=0).tolist()


def figures(keep: dict, medians: dict, quartiles: dict, best: str, folder: Path) -> list[Path]:
    plt = pyplot()

    val, clean = keep["validation"]
    window = slice(0, 200)
    t = np.arange(val.y.shape[0])[window] * TS
    fig, (ax, ax_err) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    ax.plot(t, val.y[window, 0], color="0.7", lw=1, label="measured SF")
    ax.plot(t, clean[window, 0], "k", lw=1.2, label="noise-free SF")
    for label, name, style in (("1", "OE (w = 1)", "--"), ("0", "ARMAX (w = 0)", ":"), (best, f"mix w = {best}", "-")):
        sim = keep[label].predict(val)[window, 0]
        ax.plot(t, sim, style, lw=1.2, label=f"{name} simulation")
        ax_err.plot(t, sim - clean[window, 0], style, lw=1.2, label=name)
    ax.set_ylabel("steam flow SF")
    ax.set_title("Validation: open-loop simulation of the grey-box boiler models")
    ax.legend(fontsize=7, ncol=2)
    ax_err.axhline(0.0, color="k", lw=0.6)
    ax_err.set_ylabel("simulation - noise-free")
    ax_err.set_xlabel("time (s)")
    ax_err.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    paths = [save_figure(fig, folder / "validation.png")]

    w = np.array(MIXES)
    labels = [f"{x:g}" for x in MIXES]
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
    for ax, key, title in zip(axes, ("fit_sim", "fit_pred1", "kstep_rms"),
                              ("simulation fit (%)", "one-step fit (%)", f"{K_STEP}-step RMS error")):
        ax.plot(w, [medians[lab][key] for lab in labels], "o-", label="median over runs")
        ax.fill_between(w, [quartiles[lab][key][0] for lab in labels], [quartiles[lab][key][1] for lab in labels],
                        alpha=0.25, label="quartiles")
        ax.set_xlabel("mix w (1 = OE, 0 = ARMAX)")
        ax.set_title(title)
    axes[0].legend(fontsize=7)
    fig.suptitle("Validation criteria against the weight of the simulation term")
    fig.tight_layout()
    paths.append(save_figure(fig, folder / "criteria_vs_mix.png"))
    return paths


def main(argv: list[str] | None = None) -> dict:
    parser = ScriptParser(__doc__, __file__, quick="5 realizations and 30 coverage runs")
    parser.add_argument("--runs", type=int, default=None, help="data realizations of the sweep (default 20)")
    parser.add_argument("--coverage-runs", type=int, default=None, help="recovery runs (default 100)")
    args = parser.parse_args(argv)
    runs = args.runs or (5 if args.quick else 20)
    coverage_runs = args.coverage_runs or (30 if args.quick else 100)
    started = time.perf_counter()

    plant, model = true_plant(), greybox_model()
    table, keep, seconds = sweep(runs, plant, model)
    medians = {lab: {k: float(np.median([r[k] for r in rows])) for k in rows[0]} for lab, rows in table.items()}
    quartiles = {lab: {k: np.percentile([r[k] for r in rows], [25, 75]).tolist() for k in rows[0]}
                 for lab, rows in table.items()}
    mix_labels = [f"{w:g}" for w in MIXES]
    best = min(mix_labels, key=lambda lab: medians[lab]["kstep_rms"])
    best_sim = max(mix_labels, key=lambda lab: medians[lab]["fit_sim"])
    best_pred = max(mix_labels, key=lambda lab: medians[lab]["fit_pred1"])
    kstep = {lab: np.array([r["kstep_rms"] for r in table[lab]]) for lab in table}
    beats_oe = float(np.mean(kstep[best] < kstep["1"])) if best != "1" else None
    beats_armax = float(np.mean(kstep[best] < kstep["0"])) if best != "0" else None
    cov95, cov_per_parameter = coverage(coverage_runs, model)

    print(f"grey-box boiler (seed 2.6/2.7): true T={TRUE['T']}, V={TRUE['V']}, K={TRUE['K']}; "
          f"unmodelled fuel lag {FUEL_LAG} s, AR(1) {NOISE_POLE} output noise at {NOISE_LEVEL:.0%}")
    print(f"validation medians over {runs} realizations (N = {N_EST} estimation, {N_VAL} validation), k = {K_STEP}")
    header = f"{'w':>8} {'sim fit %':>10} {'1-step %':>10} {f'{K_STEP}-step rms':>12} {'T':>7} {'V':>8} {'K':>8}"
    print(header)
    for lab in table:
        m = medians[lab]
        mark = "  <- best k-step" if lab == best else ""
        print(f"{lab:>8} {m['fit_sim']:10.3f} {m['fit_pred1']:10.3f} {m['kstep_rms']:12.4f} "
              f"{m['T']:7.3f} {m['V']:8.2f} {m['K']:8.3f}{mark}")
    print(f"winner on the {K_STEP}-step prediction error (MPC horizon): w = {best}; "
          f"best simulation fit: w = {best_sim}; best one-step fit: w = {best_pred}")
    if beats_oe is not None and beats_armax is not None:
        print(f"w = {best} has a smaller {K_STEP}-step error than OE in {beats_oe:.0%} and than ARMAX in "
              f"{beats_armax:.0%} of the realizations")
    print(f"coverage of 95 % intervals (OE, data from the structure, {coverage_runs} runs): {cov95:.3f} "
          f"(T, V, K: {', '.join(f'{c:.2f}' for c in cov_per_parameter)})")
    print(f"time per fit: median {np.median(seconds):.3f} s (N = {N_EST})")

    folder = args.output
    paths = figures(keep, medians, quartiles, best, folder)
    summary = {
        "coverage_95": cov95,
        "best_mix": float(best),
        "best_mix_criterion": f"median validation RMS error of {K_STEP}-step predictions",
        "fit_sim_by_mix": {lab: medians[lab]["fit_sim"] for lab in mix_labels},
        "kstep_err_by_mix": {lab: medians[lab]["kstep_rms"] for lab in mix_labels},
        "fit_pred1_by_mix": {lab: medians[lab]["fit_pred1"] for lab in mix_labels},
        "best_mix_sim": float(best_sim),
        "best_mix_pred1": float(best_pred),
        "runs": runs,
        "coverage_runs": coverage_runs,
    }
    record = {
        **summary,
        "medians": medians,
        "quartiles": quartiles,
        "best_beats_oe_fraction": beats_oe,
        "best_beats_armax_fraction": beats_armax,
        "coverage_per_parameter": dict(zip(TRUE, cov_per_parameter)),
        "seconds_per_fit_median": float(np.median(seconds)),
        "setup": {
            "true": TRUE, "Ks": KS, "fuel_lag_s": FUEL_LAG, "noise_pole": NOISE_POLE, "noise_level": NOISE_LEVEL,
            "Ts": TS, "n_estimation": N_EST, "n_validation": N_VAL, "k_step": K_STEP, "start": START,
            "bounds": BOUNDS, "coverage_n": COVERAGE_N, "coverage_noise": COVERAGE_NOISE,
        },
        "figures": [str(p) for p in paths],
        "wall_seconds": time.perf_counter() - started,
    }
    path = folder / ("greybox_boiler_quick.json" if args.quick else "greybox_boiler.json")
    path.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {path} and {', '.join(str(p) for p in paths)}")
    print_headline(summary)
    return summary


if __name__ == "__main__":
    main()
