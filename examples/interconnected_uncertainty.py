"""Seed Sec. 2.3 example: the plant-wide transfer function of five uncertain, partly correlated submodels.

Structure (all submodels ARX with nk = 1, Ts = 1)::

                        +--> M2 --+
                        |         |  +
      w --> M1 ---------+         (+)---->(+)--> M4 --+---> z
                        |         |  +     ^ -        |
                        +--> M3 --+        |          |
                                           +---- M5 <-+

    M2.u = M3.u = M1.y,   M4.u = M2.y + M3.y - M5.y,   M5.u = M4.y,   z = M4.y

so that G_wz = G1 (G2 + G3) G4 / (1 + G4 G5), whose denominator is
A1 A2 A3 (A4 A5 + B4 B5) (order 8) and numerator B1 (B2 A3 + B3 A2) B4 A5.

The mean models are a stable, well damped process: M1 feed valve and pump (poles 0.5, 0.3,
gain 1), M2 and M3 two parallel heat exchangers (poles 0.6 and 0.45, gains 1 and 0.6), M4 the
reactor (poles 0.6 +- 0.3j, gain 1) and M5 the recycle/measurement path in negative feedback
(poles 0.5, 0.3, gain 0.3). The uncertainty is exaggerated on purpose: parameter standard
deviations are 10-15 % of the values (second order: a1 10 %, a2 12 %, b0 and b1 15 %,
corr(a1, a2) = -0.85, corr(b0, b1) = -0.4; first order: 15 %, corr(a, b) = 0.5). M2 and M3
were "identified together" (one two-output experiment), so their coefficients are strongly
correlated: corr(a_M2, a_M3) = 0.9, corr(b_M2, b_M3) = 0.85 and corr(a_M2, b_M3) =
corr(b_M2, a_M3) = 0.45. The correlation enters the products A2 A3 (denominator) and
B2 A3, B3 A2 (numerator), where it biases the "simple connection" (the expansion evaluated
at the parameter means) by Cov(a_M2, a_M3), Cov(b_M2, a_M3) and Cov(a_M2, b_M3).

It compares, coefficient by coefficient, the exact moments of ``propagate`` ("proper"), the
simple connection (mean-parameter coefficients with the delta-method covariance) and a Monte
Carlo over 10^6 joint parameter draws (``--quick``: 2 * 10^5), with z-scores against the
Monte Carlo standard errors. Figures (seed Figs. 7 and 8): the global poles in the z-plane
(Monte Carlo cloud of the kept draws, roots of the proper mean denominator and of the simple
one) and the coefficient means and standard deviations.

Writes ``poles.png``, ``coefficients.png`` and ``interconnected_uncertainty.json`` (``_quick``
suffix with ``--quick``) under ``examples/output/interconnected_uncertainty/``.

Usage::

    python examples/interconnected_uncertainty.py --quick
    python examples/interconnected_uncertainty.py [--draws N] [--progress] [--output DIR]

Last line printed: one JSON object with ``mc_draws``, ``max_abs_z_mean_proper``,
``max_abs_z_std_proper``, ``max_abs_z_mean_simple``, ``max_abs_z_std_simple``,
``max_abs_rel_bias_simple``, ``stable_fraction_kept`` (of the kept Monte Carlo draws),
``propagate_s`` and ``monte_carlo_s``.
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import time
from pathlib import Path

import numpy as np

from plantwise.combine import monte_carlo, propagate
from plantwise.models import ARX
from plantwise.plant import Plant
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

TS = 1.0
CHANNEL = ("w", "z")
# name: (A = [1, a1, ...], B = [b0, ...]); nk = 1 everywhere.
MODELS = {
    "M1": ([1.0, -0.8, 0.15], [0.2, 0.15]),      # feed valve + pump: poles 0.5, 0.3, gain 1
    "M2": ([1.0, -0.6], [0.4]),                  # heat exchanger A: pole 0.6, gain 1
    "M3": ([1.0, -0.45], [0.33]),                # heat exchanger B: pole 0.45, gain 0.6
    "M4": ([1.0, -1.2, 0.45], [0.15, 0.10]),     # reactor: poles 0.6 +- 0.3j, gain 1
    "M5": ([1.0, -0.8, 0.15], [0.07, 0.035]),    # recycle / measurement: poles 0.5, 0.3, gain 0.3
}
# Relative standard deviations (of |theta|) and correlations within a submodel.
REL_STD_2 = np.array([0.10, 0.12, 0.15, 0.15])  # a1, a2, b0, b1
CORR_2 = np.array([[1.0, -0.85, 0.0, 0.0],
                   [-0.85, 1.0, 0.0, 0.0],
                   [0.0, 0.0, 1.0, -0.4],
                   [0.0, 0.0, -0.4, 1.0]])
REL_STD_1 = np.array([0.15, 0.15])  # a, b
CORR_1 = np.array([[1.0, 0.5], [0.5, 1.0]])
# corr([a_M2, b_M2], [a_M3, b_M3]): rows M2 (a, b), columns M3 (a, b).
CROSS_CORR_23 = np.array([[0.90, 0.45],
                          [0.45, 0.85]])
DRAWS, QUICK_DRAWS, KEEP, BATCH = 10**6, 2 * 10**5, 3000, 100_000


def _std(name: str) -> np.ndarray:
    a, b = MODELS[name]
    theta = np.r_[a[1:], b]
    return np.abs(theta) * (REL_STD_2 if len(a) == 3 else REL_STD_1)


def build_plant() -> tuple[Plant, dict[tuple[str, str], np.ndarray]]:
    """The five-submodel plant and the cross-covariance of M2 and M3."""
    plant = Plant(Ts=TS)
    plant.add_input("w")
    for name, (a, b) in MODELS.items():
        sd = _std(name)
        corr = CORR_2 if len(a) == 3 else CORR_1
        plant.add_submodel(name, ARX(a=a, b=[b], nk=1, Ts=TS, covariance=np.outer(sd, sd) * corr,
                                     noise_variance=1.0, input_names=["u"], output_names=["y"]))
    plant.connect("M1.u", "w")
    plant.connect("M2.u", "M1.y")
    plant.connect("M3.u", "M1.y")
    plant.connect("M4.u", "M2.y + M3.y - M5.y")
    plant.connect("M5.u", "M4.y")
    plant.add_output("z", "M4.y")
    cross = {("M2", "M3"): np.outer(_std("M2"), _std("M3")) * CROSS_CORR_23}
    return plant, cross


def _roots(coefficients: np.ndarray) -> np.ndarray:
    c = np.trim_zeros(np.asarray(coefficients, dtype=float), "f")
    return np.roots(c) if c.size > 1 else np.zeros(0, dtype=complex)


def compare(prop, mc) -> dict:
    """Per-coefficient table and z-scores (deterministic coefficients, se = 0, are skipped)."""
    proper, simple = prop.proper[CHANNEL], prop.simple[CHANNEL]
    n_num, _ = mc.sizes[CHANNEL]
    mc_mean, mc_std = mc.mean[CHANNEL], mc.std(CHANNEL)
    se_mean, se_std = mc.se_mean[CHANNEL], mc.se_std[CHANNEL]
    p_mean, s_mean = np.r_[proper.num, proper.den], np.r_[simple.num, simple.den]
    p_std, s_std = np.r_[proper.num_std, proper.den_std], np.r_[simple.num_std, simple.den_std]
    random = se_mean > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        z_mp = np.where(random, (p_mean - mc_mean) / se_mean, np.nan)
        z_ms = np.where(random, (s_mean - mc_mean) / se_mean, np.nan)
        z_sp = np.where(random & (se_std > 0), (p_std - mc_std) / se_std, np.nan)
        z_ss = np.where(random & (se_std > 0), (s_std - mc_std) / se_std, np.nan)
        rel = np.where(random, (s_mean - mc_mean) / np.abs(mc_mean), np.nan)
    labels = [f"num[{k}]" for k in range(n_num)] + [f"den[{k}]" for k in range(p_mean.size - n_num)]
    rows = [{"coefficient": lab, "mc_mean": float(mc_mean[k]), "proper_mean": float(p_mean[k]),
             "simple_mean": float(s_mean[k]), "z_mean_proper": _num(z_mp[k]), "z_mean_simple": _num(z_ms[k]),
             "mc_std": float(mc_std[k]), "proper_std": float(p_std[k]), "z_std_proper": _num(z_sp[k]),
             "simple_std": float(s_std[k]), "z_std_simple": _num(z_ss[k]), "rel_bias_simple": _num(rel[k]),
             "se_mean": float(se_mean[k]), "se_std": float(se_std[k])}
            for k, lab in enumerate(labels)]
    return {"rows": rows, "max_abs_z_mean_proper": float(np.nanmax(np.abs(z_mp))),
            "max_abs_z_std_proper": float(np.nanmax(np.abs(z_sp))),
            "max_abs_z_mean_simple": float(np.nanmax(np.abs(z_ms))),
            "max_abs_z_std_simple": float(np.nanmax(np.abs(z_ss))),
            "max_abs_rel_bias_simple": float(np.nanmax(np.abs(rel)))}


def _num(x: float) -> float | None:
    return None if not np.isfinite(x) else float(x)


def print_table(rows: list[dict]) -> None:
    def z(x: float | None) -> str:
        return f"{'-':>8}" if x is None else f"{x:8.2f}"

    print(f"{'coef':<8}{'MC mean':>12}{'proper':>12}{'simple':>12}{'z prop':>8}{'z simp':>8}"
          f"{'MC std':>11}{'prop std':>11}{'z std':>8}{'simp std':>11}{'rel bias simp':>15}")
    for r in rows:
        rel = f"{'-':>15}" if r["rel_bias_simple"] is None else f"{r['rel_bias_simple']:15.2e}"
        print(f"{r['coefficient']:<8}{r['mc_mean']:12.5g}{r['proper_mean']:12.5g}{r['simple_mean']:12.5g}"
              f"{z(r['z_mean_proper'])}{z(r['z_mean_simple'])}{r['mc_std']:11.4g}{r['proper_std']:11.4g}"
              f"{z(r['z_std_proper'])}{r['simple_std']:11.4g}{rel}")


def figures(prop, mc, folder: Path, suffix: str) -> list[Path]:
    plt = pyplot()

    proper, simple = prop.proper[CHANNEL], prop.simple[CHANNEL]
    n_num, _ = mc.sizes[CHANNEL]
    cloud = np.concatenate([_roots(d) for d in mc.samples[CHANNEL][:, n_num:]])
    circle = np.exp(1j * np.linspace(0, 2 * np.pi, 400))

    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    for ax, zoom in zip(axes, (False, True)):
        ax.plot(cloud.real, cloud.imag, ".", ms=1.5, alpha=0.25, color="tab:gray",
                label=f"Monte Carlo ({mc.samples[CHANNEL].shape[0]} draws)")
        ax.plot(circle.real, circle.imag, "k-", lw=0.8)
        ax.plot(proper.poles().real, proper.poles().imag, "x", color="tab:red", ms=9, mew=2,
                label="proper connection (roots of E[D])")
        ax.plot(simple.poles().real, simple.poles().imag, "o", mfc="none", color="tab:blue", ms=9, mew=1.5,
                label="simple connection (mean models)")
        ax.set_aspect("equal")
        ax.axhline(0, color="k", lw=0.3)
        ax.axvline(0, color="k", lw=0.3)
        ax.set_xlabel("Re z")
        ax.set_ylabel("Im z")
        if zoom:
            ax.set_xlim(0.1, 1.05)
            ax.set_ylim(-0.5, 0.5)
            ax.set_title("zoom")
        else:
            ax.set_xlim(-1.1, 1.1)
            ax.set_ylim(-1.1, 1.1)
            ax.set_title("global poles of G_wz (seed Fig. 7)")
            ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    poles = save_figure(fig, folder / f"poles{suffix}.png", dpi=130)

    mc_mean, mc_std = mc.mean[CHANNEL], mc.std(CHANNEL)
    se_mean, se_std = mc.se_mean[CHANNEL], mc.se_std[CHANNEL]
    p_mean, s_mean = np.r_[proper.num, proper.den], np.r_[simple.num, simple.den]
    p_std, s_std = np.r_[proper.num_std, proper.den_std], np.r_[simple.num_std, simple.den_std]
    fig, axes = plt.subplots(3, 2, figsize=(11, 9), sharex="col")
    for col, (name, part) in enumerate((("numerator", slice(0, n_num)), ("denominator", slice(n_num, None)))):
        k = np.arange(mc_mean[part].size)
        ax = axes[0, col]
        ax.errorbar(k, mc_mean[part], yerr=2 * se_mean[part], fmt="s", color="tab:gray", ms=6, capsize=3,
                    label="Monte Carlo +- 2 SE")
        ax.plot(k + 0.12, p_mean[part], "x", color="tab:red", ms=8, mew=2, label="proper")
        ax.plot(k - 0.12, s_mean[part], "o", mfc="none", color="tab:blue", ms=7, label="simple")
        ax.set_title(f"{name}: mean")
        ax = axes[1, col]
        ax.errorbar(k, mc_std[part], yerr=2 * se_std[part], fmt="s", color="tab:gray", ms=6, capsize=3,
                    label="Monte Carlo +- 2 SE")
        ax.plot(k + 0.12, p_std[part], "x", color="tab:red", ms=8, mew=2, label="proper")
        ax.plot(k - 0.12, s_std[part], "o", mfc="none", color="tab:blue", ms=7, label="simple (delta method)")
        ax.set_title(f"{name}: standard deviation")
        ax = axes[2, col]
        ok = se_mean[part] > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            zp = (p_mean[part] - mc_mean[part]) / se_mean[part]
            zs = (s_mean[part] - mc_mean[part]) / se_mean[part]
        ax.bar(k[ok] + 0.2, zp[ok], width=0.4, color="tab:red", label="proper")
        ax.bar(k[ok] - 0.2, zs[ok], width=0.4, color="tab:blue", label="simple")
        for level in (-4, 4):
            ax.axhline(level, color="k", ls="--", lw=0.7)
        ax.set_title(f"{name}: (mean - MC mean) / SE")
        ax.set_xlabel("coefficient index (power of q^-1)")
        ax.set_xticks(k)
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    axes[1, 0].legend(fontsize=7)
    axes[2, 0].legend(fontsize=7)
    fig.suptitle(f"coefficients of G_wz (seed Fig. 8), Monte Carlo n = {mc.n:,}")
    fig.tight_layout()
    coefficients = save_figure(fig, folder / f"coefficients{suffix}.png", dpi=130)
    return [poles, coefficients]


def main(argv: list[str] | None = None) -> dict:
    parser = ScriptParser(__doc__, __file__, quick="2 * 10^5 Monte Carlo draws instead of 10^6")
    parser.add_argument("--draws", type=int, default=None, help="Monte Carlo draws (overrides --quick)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--progress", action="store_true", help="Monte Carlo progress bar (tqdm)")
    args = parser.parse_args(argv)
    draws = args.draws or (QUICK_DRAWS if args.quick else DRAWS)
    suffix = "_quick" if args.quick and args.draws is None else ""

    plant, cross = build_plant()
    start = time.perf_counter()
    prop = propagate(plant, cross)
    propagate_s = time.perf_counter() - start
    start = time.perf_counter()
    mc = monte_carlo(plant, draws, rng=args.seed, cross_covariances=cross, batch_size=BATCH, keep=KEEP,
                     progress=args.progress)
    mc_s = time.perf_counter() - start

    result = compare(prop, mc)
    proper, simple = prop.proper[CHANNEL], prop.simple[CHANNEL]
    n_num, _ = mc.sizes[CHANNEL]
    radius = np.array([np.max(np.abs(_roots(d))) for d in mc.samples[CHANNEL][:, n_num:]])
    stable = float(np.mean(radius < 1))

    print(f"G_wz of 5 uncertain submodels (M2, M3 correlated); Monte Carlo n = {draws:,} "
          f"(batches of {BATCH:,}), seed {args.seed}")
    print(f"propagate: {propagate_s:.3f} s   monte_carlo: {mc_s:.2f} s")
    print_table(result["rows"])
    print("simple-connection poles (mean models): " + ", ".join(f"{p:.3f}" for p in simple.poles()))
    print("proper-connection poles (roots of E[D]): " + ", ".join(f"{p:.3f}" for p in proper.poles()))
    print(f"stable fraction of the {radius.size} kept draws: {stable:.4f} (max pole radius {radius.max():.3f})")
    paths = figures(prop, mc, args.output, suffix)

    summary = {
        "mc_draws": draws,
        "max_abs_z_mean_proper": result["max_abs_z_mean_proper"],
        "max_abs_z_std_proper": result["max_abs_z_std_proper"],
        "max_abs_z_mean_simple": result["max_abs_z_mean_simple"],
        "max_abs_z_std_simple": result["max_abs_z_std_simple"],
        "max_abs_rel_bias_simple": result["max_abs_rel_bias_simple"],
        "stable_fraction_kept": stable,
        "propagate_s": propagate_s,
        "monte_carlo_s": mc_s,
    }
    record = {
        "summary": summary,
        "table": result["rows"],
        "poles": {"simple": [[p.real, p.imag] for p in simple.poles()],
                  "proper": [[p.real, p.imag] for p in proper.poles()]},
        "models": {name: {"a": a, "b": b, "nk": 1, "std": _std(name).tolist()} for name, (a, b) in MODELS.items()},
        "correlations": {"second_order": CORR_2.tolist(), "first_order": CORR_1.tolist(),
                         "cross_M2_M3": CROSS_CORR_23.tolist()},
        "seed": args.seed, "keep": KEEP, "batch_size": BATCH,
    }
    path = args.output / f"interconnected_uncertainty{suffix}.json"
    path.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {path}, " + ", ".join(str(p) for p in paths))
    print_headline(summary)
    return summary


if __name__ == "__main__":
    main()
