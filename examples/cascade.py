"""Seed Sec. 2.9.5, higher-order cascade: Monte Carlo comparison of cascade identification methods.

    G1(q) = (q - 0.1) / ((q + 0.6)(q - 0.8)),     G2(q) = 1 / (q^2 - 0.5 q + 0.5),

y1 = G1 u + e1, y2 = G2 G1 u + e2, lambda1 = lambda2 = 1, white Gaussian input of unit variance,
500 samples, ``--runs`` Monte Carlo runs (100; ``--quick`` 10). Each run also draws 500 fresh
validation samples for the prediction error V of seed eq. (9).

Methods: Method 1 (indirect, n1 = 2, n3 = 4), Method 1 refined by structured PEM, the two-step
baseline (G2 from G1-filtered u), H-infinity model matching (seed eq. (2), G2 reduced to order 2),
and SIMO PO-MOESP of order 4 (no structure; its "G2" is the ratio G_y2 / G_y1 of its frequency
responses). Method 2 does not apply (n2 = 2; seed: first-order subsystems only).

Writes ``g2_bode.png`` (seed Fig. 3) and ``cascade.json`` under ``examples/output/cascade/``.

Last line printed: one JSON object with ``runs``, ``method1_g2_mean_rel_err`` (relative RMS over
frequency of the Monte Carlo mean response against the true G2), ``method1_v_ratio_to_simo``
(mean V of Method 1 / mean V of SIMO), ``method2_g2_mean_rel_err`` (null: not applicable), the
same figures for Method 1 + PEM (``method1_pem_g2_mean_rel_err``, ``method1_pem_v_ratio_to_simo``),
``two_step_g2_mean_rel_err``, ``hinf_g2_mean_rel_err`` and ``simo_v_mean``.

Usage: ``python examples/cascade.py [--quick] [--runs N] [--output DIR]``.
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import warnings

import numpy as np
from scipy import signal

from plantwise.data import IOData
from plantwise.identify.cascade import (
    cascade_criterion,
    cascade_hinf,
    cascade_method1,
    cascade_simo,
    cascade_two_step,
    refine_cascade,
)
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

N = 500
G1 = ([0.0, 1.0, -0.1], list(np.polymul([1, 0.6], [1, -0.8])))
G2 = ([0.0, 0.0, 1.0], [1.0, -0.5, 0.5])
OMEGA = np.logspace(-2, np.log10(np.pi), 100)


def simulate(rng: np.random.Generator) -> IOData:
    u = rng.standard_normal(N)
    y1 = signal.lfilter(*G1, u)
    y2 = signal.lfilter(*G2, y1)
    return IOData(np.column_stack([y1, y2]) + rng.standard_normal((N, 2)), u[:, None])


def rel_err(G: np.ndarray, G0: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.abs(G - G0) ** 2) / np.mean(np.abs(G0) ** 2)))


def main() -> None:
    parser = ScriptParser(__doc__, __file__, quick="10 runs (about a minute)")
    parser.add_argument("--runs", type=int, default=None)
    args = parser.parse_args()
    runs = args.runs or (10 if args.quick else 100)
    rng = np.random.default_rng(2010)
    z = np.exp(1j * OMEGA)
    G2_true = np.polyval(G2[0], z) / np.polyval(G2[1], z)
    names = ["method1", "method1_pem", "two_step", "hinf", "simo"]
    resp: dict[str, list[np.ndarray]] = {k: [] for k in names}
    V: dict[str, list[float]] = {k: [] for k in names}
    for _ in range(runs):
        est, val = simulate(rng), simulate(rng)
        m1 = cascade_method1(est, (2, 4), rng=rng)
        models = {"method1": m1, "method1_pem": refine_cascade(m1, est),
                  "two_step": cascade_two_step(est, (2, 2)), "hinf": cascade_hinf(est, (2, 4))}
        for k, m in models.items():
            resp[k].append(m.model.g2.freqresp(OMEGA).response[:, 0, 0])
            V[k].append(cascade_criterion(m, val))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            simo = cascade_simo(est, 4)
        F = simo.model.realization().freqresp(OMEGA).response[:, :, 0]
        resp["simo"].append(F[:, 1] / F[:, 0])
        V["simo"].append(cascade_criterion(simo, val))
    table = {}
    print(f"{'method':<13}{'rel err of MC mean G2':>22}{'median run rel err':>20}{'IQR':>18}{'mean V':>10}{'std V':>8}")
    for k in names:
        R = np.array(resp[k])
        per = np.array([rel_err(r, G2_true) for r in R])
        q1, q3 = np.percentile(per, [25, 75])
        table[k] = {"g2_mean_rel_err": rel_err(R.mean(axis=0), G2_true), "g2_median_run_rel_err": float(np.median(per)),
                    "g2_run_rel_err_iqr": [float(q1), float(q3)], "v_mean": float(np.mean(V[k])),
                    "v_std": float(np.std(V[k]))}
        t = table[k]
        print(f"{k:<13}{t['g2_mean_rel_err']:>22.4f}{t['g2_median_run_rel_err']:>20.4f}"
              f"{f'[{q1:.3f}, {q3:.3f}]':>18}{t['v_mean']:>10.4f}{t['v_std']:>8.4f}")
    print("method2: not applicable (n2 = 2; Method 2 needs a first-order second subsystem)")
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for r in resp["method1"]:
        ax.loglog(OMEGA, np.abs(r), color="0.8", lw=0.6)
    ax.loglog(OMEGA, np.abs(np.mean(resp["method1"], axis=0)), "b-", label="Method 1, MC mean")
    ax.loglog(OMEGA, np.abs(np.mean(resp["method1_pem"], axis=0)), "g--", label="Method 1 + PEM, MC mean")
    ax.loglog(OMEGA, np.abs(G2_true), "k-", lw=2, label="true G2")
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("|G2|")
    ax.set_title(f"G2 estimates, {runs} Monte Carlo runs (grey: Method 1 runs)")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, args.output / "g2_bode.png")
    headline = {
        "runs": runs,
        "method1_g2_mean_rel_err": table["method1"]["g2_mean_rel_err"],
        "method1_v_ratio_to_simo": table["method1"]["v_mean"] / table["simo"]["v_mean"],
        "method2_g2_mean_rel_err": None,
        "method1_pem_g2_mean_rel_err": table["method1_pem"]["g2_mean_rel_err"],
        "method1_pem_v_ratio_to_simo": table["method1_pem"]["v_mean"] / table["simo"]["v_mean"],
        "two_step_g2_mean_rel_err": table["two_step"]["g2_mean_rel_err"],
        "hinf_g2_mean_rel_err": table["hinf"]["g2_mean_rel_err"],
        "simo_v_mean": table["simo"]["v_mean"],
    }
    (args.output / "cascade.json").write_text(json.dumps({"table": table, "headline": headline}, indent=2))
    print_headline(headline)


if __name__ == "__main__":
    main()
