"""Seed Sec. 2.8 example: LQID, identification inputs from a relaxed LQ controller in closed loop.

Plant G(s) = w^2 / (s^2 + 2 w xi s + w^2), w = 0.2 pi, xi = 1, ZOH at Ts = 1 s, written as the
ARX(2, 2) model y_t = -a1 y_{t-1} - a2 y_{t-2} + b1 u_{t-1} + b2 u_{t-2} + e_t with white
equation noise e (std 0.05), so the plant is in the model set. LQ weights q = 1 on the output
error, rho = 0.1 on the input deviation; horizon h = 5.

(a) Seed Figure 20: fixed model pair S1 (xi = 1) and S2 (xi = 0.05), controller on S1, LQID
    against plain LQ; the allowance k is raised from 0.02 to 0.2 at t = 150.
(b) Seed Figure 21: recursive identification (RLS, prior mean from xi = 0.5, prior std 0.3 per
    parameter), model pair from the largest-variance direction at the 95 % level; k lowered
    from 0.2 to 0.02 at t = 160, step reference at t = 200.
(c) Monte Carlo over ``--runs`` runs (50; ``--quick`` 12) of 300 samples with the step
    reference at t = 200, constant k over a grid: final covariance trace and squared parameter
    error of LQID with the discrimination objective, LQID with the information objective
    (predicted decrease of the covariance trace), LQ plus white dither scaled to the same mean
    extra input energy as each LQID variant, and plain LQ. The realized extra LQ cost (cost of
    the run minus the plain-LQ run with the same noise) is reported for every method.

Writes ``figure20.png``, ``figure21.png`` and ``lqid.json`` under ``examples/output/lqid/``.

Last line printed: one JSON object with ``runs``, ``best_variant`` (the LQID objective with the
smaller ratio below), ``median_cov_trace_ratio`` (best LQID variant / LQ + dither at equal extra
cost, median over the k grid of the per-k median of paired ratios), ``max_cov_trace_ratio`` (worst
k), ``discrimination_median_ratio`` and ``information_median_ratio`` (the same median for each
objective), ``k0_max_abs_diff`` and ``max_constraint_violation``.

Usage: ``python examples/lqid.py [--quick] [--runs N] [--output DIR]``.
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy import signal

from plantwise.design import RecursiveARX, RelaxedLQ, simulate_lqid
from plantwise.models import ARX
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

OMEGA, TS, NOISE, Q, RHO, H = 0.2 * np.pi, 1.0, 0.05, 1.0, 0.1, 5
N = 300
PRIOR_STD = 0.3
K_GRID = (0.02, 0.05, 0.1)


def arx_of(xi: float, covariance: np.ndarray | None = None) -> ARX:
    """The ZOH-sampled plant with damping xi as ARX(2, 2) with white equation noise (std NOISE)."""
    num, den, _ = signal.cont2discrete(([OMEGA**2], [1, 2 * OMEGA * xi, OMEGA**2]), TS, "zoh")
    return ARX(a=den, b=[np.ravel(num)[1:]], nk=1, Ts=TS, noise_variance=NOISE**2, covariance=covariance)


S1, S2 = arx_of(1.0), arx_of(0.05)
STEP = np.where(np.arange(N) >= 200, 1.0, 0.0)


def estimator() -> RecursiveARX:
    return RecursiveARX(arx_of(0.5, covariance=np.eye(4) * PRIOR_STD**2 / NOISE**2))


def run(objective: str, seed: int, k: float = 0.0, dither: float = 0.0):
    est = estimator()
    res = simulate_lqid(S1, N, objective=objective, h=H, k=k, q=Q, rho=RHO,
                        reference=STEP, estimator=est, dither_std=dither, rng=seed)
    return {
        "trace": float(np.trace(res.estimate.covariance)),
        "mse": float(np.sum((est.parameters - S1.parameters) ** 2)),
        "cost": res.cost,
        "energy": res.extra_input_energy,
        "violation": res.max_constraint_violation,
    }


def phase1(seed: int) -> dict:
    out = {"lq": run("lq", seed)}
    for k in K_GRID:
        for obj in ("discrimination", "information"):
            out[f"{obj}@{k}"] = run(obj, seed, k)
    out["k0"] = float(np.max(np.abs(
        simulate_lqid(S1, N, objective="information", h=H, k=0.0, q=Q, rho=RHO,
                      reference=STEP, estimator=estimator(), rng=seed).u
        - simulate_lqid(S1, N, objective="lq", h=H, q=Q, rho=RHO,
                        reference=STEP, estimator=estimator(), rng=seed).u)))
    return out


def phase2(args: tuple[int, dict[str, float]]) -> dict:
    seed, sigmas = args
    return {name: run("dither", seed, dither=s) for name, s in sigmas.items()}


def figure20(outdir: Path) -> dict:
    plt = pyplot()

    k = np.where(np.arange(N) < 150, 0.02, 0.2)
    lqid = simulate_lqid(S1, N, objective="discrimination", h=H, k=k, q=Q, rho=RHO, models=(S1, S2), rng=1)
    lq = simulate_lqid(S1, N, objective="lq", h=H, q=Q, rho=RHO, rng=1)
    t = np.arange(N)
    fig, ax = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    ax[0].plot(t, lq.y[1:], label="LQ")
    ax[0].plot(t, lqid.y[1:], label="LQID (S1 vs S2)")
    ax[0].set_ylabel("y")
    ax[0].legend()
    ax[1].step(t, lq.u, where="post", label="LQ")
    ax[1].step(t, lqid.u, where="post", label="LQID")
    ax[1].axvline(150, color="k", ls=":")
    ax[1].set_ylabel("u")
    ax[1].set_xlabel("t [s]")
    fig.suptitle("LQID with a fixed model pair; k raised from 0.02 to 0.2 at t = 150 (seed Fig. 20)")
    fig.tight_layout()
    save_figure(fig, outdir / "figure20.png")
    du = lqid.u - lq.u
    return {"perturbation_energy_before_150": float(np.sum(du[:150] ** 2)),
            "perturbation_energy_after_150": float(np.sum(du[150:] ** 2)),
            "max_constraint_violation": lqid.max_constraint_violation}


def figure21(outdir: Path) -> dict:
    plt = pyplot()

    k = np.where(np.arange(N) < 160, 0.2, 0.02)
    runs = {}
    for name, obj in (("LQ", "lq"), ("LQID", "discrimination")):
        est = estimator()
        runs[name] = simulate_lqid(S1, N, objective=obj, h=H, k=k, q=Q, rho=RHO,
                                   reference=STEP, estimator=est, rng=2)
    t = np.arange(N)
    fig, ax = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
    for name, res in runs.items():
        ax[0].plot(t, res.y[1:], label=name)
        ax[1].step(t, res.u, where="post", label=name)
        ax[2].semilogy(np.arange(N + 1), res.cov_trace, label=name)
    ax[0].plot(t, STEP, "k--", lw=0.8, label="reference")
    ax[0].set_ylabel("y")
    ax[0].legend()
    ax[1].set_ylabel("u")
    ax[2].set_ylabel("trace cov(theta)")
    ax[2].set_xlabel("t [s]")
    for a in ax:
        a.axvline(160, color="k", ls=":")
    fig.suptitle("LQID identification vs LQ, RLS each step; k lowered at t = 160, step at t = 200 (seed Fig. 21)")
    fig.tight_layout()
    save_figure(fig, outdir / "figure21.png")
    return {name: {"final_cov_trace": float(res.cov_trace[-1]),
                   "tracking_rms_after_200": float(np.sqrt(np.mean((res.y[201:] - STEP[200:]) ** 2)))}
            for name, res in runs.items()}


def main() -> None:
    parser = ScriptParser(__doc__, __file__, quick="12 Monte Carlo runs")
    parser.add_argument("--runs", type=int, default=None)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    runs = args.runs or (12 if args.quick else 50)
    outdir = args.output

    fig20 = figure20(outdir)
    fig21 = figure21(outdir)
    rb = float(RelaxedLQ(S1.to_nonminimal_statespace(), np.diag([Q, 0.0, 0.0]), [[RHO]]).Rb[0, 0])
    seeds = list(range(1000, 1000 + runs))
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        p1 = list(pool.map(phase1, seeds))
        variants = [key for key in p1[0] if "@" in key]
        # white dither of variance s^2 adds rb s^2 expected extra cost per sample: match mean energy
        sigmas = {key: float(np.sqrt(np.mean([r[key]["energy"] for r in p1]) / (N * rb))) for key in variants}
        p2 = list(pool.map(phase2, [(s, sigmas) for s in seeds]))

    table = []
    for key in variants:
        obj, k = key.split("@")
        lqid_tr = np.array([r[key]["trace"] for r in p1])
        dith_tr = np.array([r[key]["trace"] for r in p2])
        lq_tr = np.array([r["lq"]["trace"] for r in p1])
        lq_cost = np.array([r["lq"]["cost"] for r in p1])
        table.append({
            "objective": obj, "k": float(k), "dither_std": sigmas[key],
            "extra_cost_lqid": float(np.mean([r[key]["cost"] for r in p1] - lq_cost)),
            "extra_cost_dither": float(np.mean([r[key]["cost"] for r in p2] - lq_cost)),
            "median_trace_lqid": float(np.median(lqid_tr)), "median_trace_dither": float(np.median(dith_tr)),
            "median_trace_lq": float(np.median(lq_tr)),
            "median_ratio": float(np.median(lqid_tr / dith_tr)),
            "mean_ratio": float(np.mean(lqid_tr) / np.mean(dith_tr)),
            "mse_lqid": float(np.mean([r[key]["mse"] for r in p1])),
            "mse_dither": float(np.mean([r[key]["mse"] for r in p2])),
            "mse_lq": float(np.mean([r["lq"]["mse"] for r in p1])),
        })
    head = f"{'objective':15s} {'k':>5s} {'xcost LQID':>10s} {'xcost dith':>10s} {'tr LQID':>9s} {'tr dith':>9s} " \
           f"{'tr LQ':>9s} {'med ratio':>9s} {'mse LQID':>9s} {'mse dith':>9s} {'mse LQ':>9s}"
    print(head)
    for row in table:
        print(f"{row['objective']:15s} {row['k']:5.2f} {row['extra_cost_lqid']:10.3f} {row['extra_cost_dither']:10.3f} "
              f"{row['median_trace_lqid']:9.2e} {row['median_trace_dither']:9.2e} {row['median_trace_lq']:9.2e} "
              f"{row['median_ratio']:9.3f} {row['mse_lqid']:9.2e} {row['mse_dither']:9.2e} {row['mse_lq']:9.2e}")
    best = {}
    for obj in ("discrimination", "information"):
        ratios = [row["median_ratio"] for row in table if row["objective"] == obj]
        best[obj] = (float(np.median(ratios)), float(np.max(ratios)))
    best_obj = min(best, key=lambda o: best[o][0])
    violation = max(max(r[key]["violation"] for key in variants) for r in p1)
    violation = max(violation, fig20["max_constraint_violation"])
    summary = {
        "runs": runs,
        "best_variant": best_obj,
        "median_cov_trace_ratio": round(best[best_obj][0], 4),
        "max_cov_trace_ratio": round(best[best_obj][1], 4),
        "discrimination_median_ratio": round(best["discrimination"][0], 4),
        "information_median_ratio": round(best["information"][0], 4),
        "k0_max_abs_diff": float(max(r["k0"] for r in p1)),
        "max_constraint_violation": float(violation),
    }
    (outdir / "lqid.json").write_text(json.dumps(
        {"summary": summary, "table": table, "figure20": fig20, "figure21": fig21,
         "settings": {"h": H, "q": Q, "rho": RHO, "noise_std": NOISE, "N": N, "k_grid": K_GRID,
                      "prior_std": PRIOR_STD}}, indent=2))
    print_headline(summary)


if __name__ == "__main__":
    main()
