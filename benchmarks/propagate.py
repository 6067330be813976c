"""Time ``propagate`` (exact coefficient moments) against ``monte_carlo`` at the same accuracy.

The plant: 20 second-order ARX units ``U01 .. U20`` (na = nb = 2, nk = 1, Ts = 1), a chain
with parallel branches and two feedback loops, one input ``w`` and two outputs::

    w -> U01 -> U02 -+-> U03 -+-> U05 -(+)-> U06 -> U07 -+---> (to U09, U10, U11)
                     +-> U04 -+        ^ -               |
                                       +----- U08 <------+

    U07 -+-> U09 -+
         +-> U10 -+-> U12 -+-(+)-> U13 -> U14 -> U15 -+-> U17 -+-> U18 -+-> U20 ---> z1
         +-> U11 -+        |  ^ -                     |        +-> U19 -+
                           |  +-------- U16 <---------+
                           +---> z2

    U05.u = U03.y + U04.y, U06.u = U05.y - U08.y, U08.u = U07.y, U12.u = U09.y + U10.y + U11.y,
    U13.u = U12.y - U16.y, U16.u = U15.y, U20.u = U18.y + U19.y, z1 = U20.y, z2 = U12.y.

Mean models: poles drawn once (seed 0) from real pairs in U(0.2, 0.7) or complex pairs of
radius U(0.4, 0.75) and angle U(0.2, 0.8) rad, steady gain 1 (0.4 for the feedback units U08
and U16); parameter standard deviations 5 % of |theta| with corr(a1, a2) = -0.8 and
corr(b0, b1) = -0.4 within a unit. Two correlated pairs, (U03, U04) and (U09, U10): the joint
covariance of a pair is D (K (x) R) D with K = [[1, 0.8], [0.8, 1]], R the within-unit
correlation and D the standard deviations.

"The same standard error": the Monte Carlo standard error of every coefficient mean at most
1e-3 times that coefficient's standard deviation, SE = std / sqrt(n) <= 1e-3 std, i.e.
n = 10^6 draws. Monte Carlo is measured on 10^5 draws (``--quick``: 2 * 10^4, one run, batches
of 10^5) and its time extrapolated linearly to 10^6 (its cost is linear in n: independent
batches of fixed size). ``propagate`` is timed as the best of ``--repeats`` calls.
``speedup_vs_mc`` = extrapolated Monte Carlo time / propagate time. As a sanity check the
proper means (and standard deviations) are compared with the measured Monte Carlo: max |z|
over all non-deterministic coefficients of both channels. Also reported (``conditioning``):
the DC gain N(1)/D(1) of the mean coefficients against the state-space global model, a
measure of how many digits the degree-40 coefficient representation keeps near z = 1.

BLAS is single-threaded (``OPENBLAS_NUM_THREADS=1`` unless set).

Writes ``<output>/propagate.json`` (``propagate_quick.json`` with ``--quick``) and a bar chart
under ``<output>/propagate/``.

Last line printed: one JSON object with ``n_units``, ``n_required``, ``n_measured``,
``propagate_s``, ``mc_measured_s``, ``mc_extrapolated_s``, ``speedup_vs_mc``,
``max_abs_z_mean_proper`` and ``max_abs_z_std_proper``.

Usage::

    python benchmarks/propagate.py --quick
    python benchmarks/propagate.py --output benchmarks/results
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
import scipy

from plantwise.combine import monte_carlo, propagate
from plantwise.models import ARX
from plantwise.plant import Plant
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

N_UNITS = 20
SEED = 0
REL_STD = 0.05
CORR = np.array([[1.0, -0.8, 0.0, 0.0], [-0.8, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, -0.4], [0.0, 0.0, -0.4, 1.0]])
PAIR_CORR = 0.8
PAIRS = (("U03", "U04"), ("U09", "U10"))
FEEDBACK = ("U08", "U16")
SE_RATIO = 1e-3  # target: SE of each coefficient mean <= SE_RATIO * its std
BATCH = 100_000
CONNECTIONS = {
    "U01.u": "w", "U02.u": "U01.y", "U03.u": "U02.y", "U04.u": "U02.y", "U05.u": "U03.y + U04.y",
    "U06.u": "U05.y - U08.y", "U07.u": "U06.y", "U08.u": "U07.y",
    "U09.u": "U07.y", "U10.u": "U07.y", "U11.u": "U07.y", "U12.u": "U09.y + U10.y + U11.y",
    "U13.u": "U12.y - U16.y", "U14.u": "U13.y", "U15.u": "U14.y", "U16.u": "U15.y",
    "U17.u": "U15.y", "U18.u": "U17.y", "U19.u": "U17.y", "U20.u": "U18.y + U19.y",
}
OUTPUTS = {"z1": "U20.y", "z2": "U12.y"}


def unit_names() -> list[str]:
    return [f"U{k:02d}" for k in range(1, N_UNITS + 1)]


def mean_models(seed: int = SEED) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(A, B) per unit: stable second-order denominators, steady gain 1 (0.4 in the feedback paths)."""
    rng = np.random.default_rng(seed)
    out = {}
    for name in unit_names():
        if rng.random() < 0.5:
            poles = rng.uniform(0.2, 0.7, size=2)
        else:
            r, phi = rng.uniform(0.4, 0.75), rng.uniform(0.2, 0.8)
            poles = r * np.exp(1j * np.array([phi, -phi]))
        a = np.real(np.poly(poles))
        gain = 0.4 if name in FEEDBACK else 1.0
        split = rng.uniform(0.3, 0.7)
        b = gain * a.sum() * np.array([split, 1.0 - split])
        out[name] = (a, b)
    return out


def build_plant(seed: int = SEED) -> tuple[Plant, dict[tuple[str, str], np.ndarray]]:
    models = mean_models(seed)
    stds = {n: REL_STD * np.abs(np.r_[a[1:], b]) for n, (a, b) in models.items()}
    plant = Plant(Ts=1.0)
    plant.add_input("w")
    for name, (a, b) in models.items():
        sd = stds[name]
        plant.add_submodel(name, ARX(a=a, b=[b], nk=1, Ts=1.0, covariance=np.outer(sd, sd) * CORR,
                                     noise_variance=1.0, input_names=["u"], output_names=["y"]))
    for target, expression in CONNECTIONS.items():
        plant.connect(target, expression)
    for name, expression in OUTPUTS.items():
        plant.add_output(name, expression)
    cross = {(p, q): PAIR_CORR * np.outer(stds[p], stds[q]) * CORR for p, q in PAIRS}
    return plant, cross


def best_time(run, repeats: int):
    best, out = float("inf"), None
    for _ in range(repeats):
        start = time.perf_counter()
        out = run()
        best = min(best, time.perf_counter() - start)
    return best, out


def sanity(prop, mc) -> dict:
    """max |z| of the proper means and standard deviations against the measured Monte Carlo."""
    z_mean, z_std, counts = [], [], {}
    for key in prop.channels:
        tf = prop.proper[key]
        se_m, se_s = mc.se_mean[key], mc.se_std[key]
        ok = se_m > 0
        z_mean.append((np.r_[tf.num, tf.den] - mc.mean[key])[ok] / se_m[ok])
        ok_s = ok & (se_s > 0)
        z_std.append((np.r_[tf.num_std, tf.den_std] - mc.std(key))[ok_s] / se_s[ok_s])
        counts["/".join(key)] = {"num": int(tf.num.size), "den": int(tf.den.size), "random": int(ok.sum())}
    return {"max_abs_z_mean_proper": float(np.max(np.abs(np.concatenate(z_mean)))),
            "max_abs_z_std_proper": float(np.max(np.abs(np.concatenate(z_std)))), "coefficients": counts}


def conditioning(plant: Plant, prop) -> dict:
    """DC gain N(1)/D(1) of the mean (simple) coefficients against the state-space global model.

    A degree-40 polynomial with clustered poles loses most float64 digits near z = 1 when it is
    held as coefficients: this measures that loss (it does not affect the moments themselves),
    beside ``UncertainTransferFunction.dcgain()``, which takes N(1), D(1) from the factors
    evaluated at z = 1 and keeps the digits.
    """
    reference = np.asarray(plant.global_model().dcgain(), dtype=float)
    outputs, inputs = list(plant.outputs), list(plant.inputs)
    out = {}
    for key in prop.channels:
        tf = prop.simple[key]
        exact = float(reference[outputs.index(key[1]), inputs.index(key[0])])
        from_coefficients = float(tf.num.sum() / tf.den.sum())
        at_one = float(tf.at_one[0][0] / tf.at_one[0][1])
        out["/".join(key)] = {"dcgain_state_space": exact, "dcgain_from_coefficients": from_coefficients,
                              "rel_error": abs(from_coefficients - exact) / abs(exact),
                              "dcgain_at_one": at_one, "rel_error_at_one": abs(at_one - exact) / abs(exact),
                              "max_abs_den_coefficient": float(np.max(np.abs(tf.den))),
                              "den_at_1": float(tf.den.sum())}
    return out


def time_figure(result: dict, folder: Path, suffix: str) -> Path:
    plt = pyplot()

    labels = ["propagate", f"monte_carlo\nmeasured n={result['n_measured']:,}",
              f"monte_carlo\nextrapolated n={result['n_required']:,}"]
    times = [result["propagate_s"], result["mc_measured_s"], result["mc_extrapolated_s"]]
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    ax.bar(labels, times, color=["tab:green", "tab:blue", "tab:orange"])
    ax.set_yscale("log")
    ax.tick_params(axis="x", labelsize=8)
    ax.set_ylabel("wall time (s)")
    ax.set_title(f"{N_UNITS} uncertain ARX units: exact moments vs Monte Carlo "
                 f"(x{result['speedup_vs_mc']:.0f})", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, folder / f"propagate{suffix}.png")


def main(argv: list[str] | None = None) -> dict:
    parser = ScriptParser(__doc__, __file__, quick="measure Monte Carlo on 2 * 10^4 draws instead of 10^5")
    parser.add_argument("--mc-draws", type=int, default=None,
                        help="Monte Carlo draws actually run (default 10^5, --quick 2 * 10^4)")
    parser.add_argument("--repeats", type=int, default=5, help="propagate timing repeats (best is kept)")
    args = parser.parse_args(argv)

    n_required = math.ceil(1.0 / SE_RATIO**2)
    n_measured = args.mc_draws or (2 * 10**4 if args.quick else 10**5)
    plant, cross = build_plant()

    propagate_s, prop = best_time(lambda: propagate(plant, cross), args.repeats)
    start = time.perf_counter()
    mc = monte_carlo(plant, n_measured, rng=SEED, cross_covariances=cross, batch_size=BATCH, keep=0)
    mc_measured_s = time.perf_counter() - start
    mc_extrapolated_s = mc_measured_s * n_required / n_measured
    check = sanity(prop, mc)
    cond = conditioning(plant, prop)

    result = {
        "n_units": N_UNITS,
        "n_required": n_required,
        "n_measured": n_measured,
        "propagate_s": propagate_s,
        "mc_measured_s": mc_measured_s,
        "mc_extrapolated_s": mc_extrapolated_s,
        "speedup_vs_mc": mc_extrapolated_s / propagate_s,
        "max_abs_z_mean_proper": check["max_abs_z_mean_proper"],
        "max_abs_z_std_proper": check["max_abs_z_std_proper"],
    }
    record = {
        **result,
        "coefficients": check["coefficients"],
        "conditioning": cond,
        "definition": "same accuracy: MC standard error of every coefficient mean <= 1e-3 x its std, "
                      "i.e. n = 1/1e-3^2 = 10^6 draws; MC time measured on n_measured draws and scaled by "
                      "n_required / n_measured",
        "plant": {"connections": CONNECTIONS, "outputs": OUTPUTS, "correlated_pairs": [list(p) for p in PAIRS],
                  "pair_correlation": PAIR_CORR, "rel_std": REL_STD, "seed": SEED,
                  "models": {n: {"a": a.tolist(), "b": b.tolist()} for n, (a, b) in mean_models().items()}},
        "repeats": args.repeats,
        "batch_size": BATCH,
        "timing": "propagate: best of repeats; monte_carlo: one run; wall clock (time.perf_counter)",
        "blas_threads": os.environ["OPENBLAS_NUM_THREADS"],
        "versions": {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__},
        "machine": platform.platform(),
    }
    suffix = "_quick" if args.quick else ""
    path = args.output / f"propagate{suffix}.json"
    path.write_text(json.dumps(record, indent=2) + "\n")
    figure = time_figure(result, args.output / "propagate", suffix)

    sizes = ", ".join(f"{k}: num {v['num']}, den {v['den']}" for k, v in check["coefficients"].items())
    print(f"propagate vs monte_carlo: {N_UNITS} second-order ARX units, 2 loops, pairs {PAIRS}; {sizes}")
    print(f"  propagate (best of {args.repeats})       {propagate_s:10.4f} s")
    print(f"  monte_carlo n = {n_measured:>9,}      {mc_measured_s:10.2f} s (measured)")
    print(f"  monte_carlo n = {n_required:>9,}      {mc_extrapolated_s:10.2f} s (extrapolated)   "
          f"x{result['speedup_vs_mc']:.0f}")
    print(f"  proper vs measured MC: max |z| mean {result['max_abs_z_mean_proper']:.2f}, "
          f"std {result['max_abs_z_std_proper']:.2f}")
    for key, c in cond.items():
        print(f"  {key}: DC gain from the mean coefficients {c['dcgain_from_coefficients']:.6g} vs state space "
              f"{c['dcgain_state_space']:.6g} (rel. error {c['rel_error']:.1e}; max |den coef| "
              f"{c['max_abs_den_coefficient']:.3g}, D(1) = {c['den_at_1']:.3g}); from the factors at z = 1 "
              f"{c['dcgain_at_one']:.6g} (rel. error {c['rel_error_at_one']:.1e})")
    print(f"  wrote {path} and {figure}")
    print_headline(result)
    return result


if __name__ == "__main__":
    main()
