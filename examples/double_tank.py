"""Double-tank cascade (seed Sec. 2.9, the issue's case): nonlinear two-tank simulation, Methods 1, 2, SIMO.

The upper tank 3 of Johansson's quadruple tank (Johansson 2000, minimum-phase setting P-) drains into
the lower tank 1; one pump feeds tank 3 only. Parameters (written down, cm, s, V)::

    A1 = A3 = 28 cm^2,  a1 = a3 = 0.071 cm^2,  kc = 0.5 V/cm,  g = 981 cm/s^2,
    h1_0 = 12.4 cm,  h3_0 = 1.8 cm,  k_in = k = 3.33 cm^3/(V s)  (all of the pump's flow into tank 3).

    A3 dh3/dt = k_in v - a3 sqrt(2 g h3)
    A1 dh1/dt = a3 sqrt(2 g h3) - a1 sqrt(2 g h1) + d1

Steady state: v0 = a3 sqrt(2 g h3_0) / k_in = 1.267 V (inflow 4.219 cm^3/s); the outflow of tank 1 at
h1_0 is a1 sqrt(2 g h1_0) = 11.075 cm^3/s, which tank 3 alone cannot supply, so a constant inflow
d1 = 6.856 cm^3/s enters tank 1 (in the quadruple tank this is gamma1 k1 v1 = 0.70 * 3.33 * 3.0 =
6.99 cm^3/s from pump 1, held constant here). Outputs y1 = kc h3 (G1 from u), y2 = kc h1 (G2 G1).

Experiment: v = v0 + u, u white Gaussian (std 0.4 V), held for Ts = 1 s (zero-order hold); the ODE is
integrated by scipy's solve_ivp (RK45, rtol 1e-9) from the operating point; measurement noise white
Gaussian, std 0.005 V (0.01 cm) on both outputs; the operating point (kc h3_0, kc h1_0) is
subtracted. 300 samples: 0..199 for estimation, 200..299 for validation. Orders n1 = 1, n3 = 2
(n2 = 1): Method 1, Method 2, SIMO PO-MOESP (its "G2" is G_y2 / G_y1).

V (seed eq. (9)) on the 100 validation samples: ``v_*`` simulates each model over all 300 inputs
from zero state and scores samples 200..299 (the state at sample 200 is carried, not reset);
``v_zero_state_*`` is :func:`cascade_criterion` on the validation samples alone (zero initial state:
it includes the transient of the ~63 s lower-tank time constant, common to all methods).

Reference G2: the continuous linearization G2(s) = (A3 T1 / (A1 T3)) / (T1 s + 1) with
T_i = (A_i / a_i) sqrt(2 h_i / g), ZOH-discretized at Ts = 1 s. Note that the exact sampled
linear system is not in discrete cascade form: ZOH(G2 G1) / ZOH(G1) has a direct term, which
differs from ZOH(G2) by ``g2_ref_mismatch`` (relative RMS over the grid, reported).

Measured data: ``shared/data/tanks/quadruple_tank_lund.mat`` (if present) is checked but not used:
both pumps are PRBS-excited, so tank 1 also receives gamma1 k1 u1 directly (a two-input system,
not the single-input cascade), and the record is 120 s long (< 300 samples at Ts = 1 s). The
Cascaded Tanks benchmark measures the lower level only.

Writes ``g2_bode.png`` and ``double_tank.json`` under ``examples/output/double_tank/``.

Last line printed: one JSON object with ``runs``, ``v_method1``, ``v_method2``, ``v_simo`` (mean V),
``g2_err_method1``, ``g2_err_method2``, ``g2_err_simo`` (mean over runs of the relative RMS error
of G2 against the linearized model, over the runs where the method succeeded), ``g2_ref_mismatch``,
``failed_runs`` (per method: Method 1 raises NumericalError when the G3 fit from (u, y2) returns a
complex pole pair), ``measured_data`` (false) and ``measured_data_reason``.

Usage: ``python examples/double_tank.py [--quick] [--runs N] [--output DIR]`` (50 runs; ``--quick``: 10).
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import warnings
from pathlib import Path

import numpy as np
from scipy import signal
from scipy.integrate import solve_ivp

from plantwise.data import IOData
from plantwise.errors import PlantwiseError
from plantwise.identify.cascade import (
    cascade_criterion,
    cascade_method1,
    cascade_method2,
    cascade_simo,
)
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

# ---------------------------------------------------------------- physical parameters (Johansson 2000, P-)
A1 = A3 = 28.0  # cm^2
a1 = a3 = 0.071  # cm^2
KC = 0.5  # V/cm
G = 981.0  # cm/s^2
H1, H3 = 12.4, 1.8  # cm, operating levels
K_IN = 3.33  # cm^3/(V s), pump gain (all of it into tank 3)
Q3 = a3 * np.sqrt(2 * G * H3)  # outflow of tank 3 at h3_0 = inflow of tank 1 from tank 3
V0 = Q3 / K_IN  # V, pump voltage at the operating point
D1 = a1 * np.sqrt(2 * G * H1) - Q3  # cm^3/s, constant extra inflow into tank 1
T1 = A1 / a1 * np.sqrt(2 * H1 / G)  # s, time constants of the linearization
T3 = A3 / a3 * np.sqrt(2 * H3 / G)

TS = 1.0
N, N_EST = 300, 200
U_STD = 0.4  # V
NOISE_STD = 0.005  # V on y1 and y2 (0.01 cm of level)
N1, N3 = 1, 2
OMEGA = np.logspace(-3, np.log10(np.pi), 200)  # rad/s (= rad/sample, Ts = 1 s)
DATA_FILE = Path("/work/shared/data/tanks/quadruple_tank_lund.mat")


def rhs(_t: float, h: np.ndarray, v: float) -> list[float]:
    h1, h3 = np.maximum(h, 0.0)
    q3 = a3 * np.sqrt(2 * G * h3)
    return [(q3 - a1 * np.sqrt(2 * G * h1) + D1) / A1, (K_IN * v - q3) / A3]


def simulate(rng: np.random.Generator) -> tuple[IOData, float]:
    """300 samples of the nonlinear plant under a ZOH input; deviations from the operating point."""
    u = U_STD * rng.standard_normal(N)
    h = np.array([H1, H3])
    levels = np.empty((N, 2))
    for t in range(N):
        levels[t] = h  # sample at t, then hold u[t] over [t, t + Ts)
        sol = solve_ivp(rhs, (0.0, TS), h, args=(V0 + u[t],), rtol=1e-9, atol=1e-11)
        h = sol.y[:, -1]
    y = KC * (levels[:, [1, 0]] - [H3, H1]) + NOISE_STD * rng.standard_normal((N, 2))  # (y1, y2)
    return IOData(y, u[:, None], Ts=TS), float(levels.min())


def linearized() -> dict[str, np.ndarray]:
    """Frequency responses of the linearized plant: ZOH(G1), ZOH(G2), and the exact sampled ratio."""
    g1c = ([KC * K_IN * T3 / A3], [T3, 1.0])  # y1 / u
    g2c = ([A3 * T1 / (A1 * T3)], [T1, 1.0])  # y2 / y1
    g3c = (np.polymul(g1c[0], g2c[0]), np.polymul(g1c[1], g2c[1]))
    z = np.exp(1j * OMEGA * TS)

    def zoh(tf: tuple) -> np.ndarray:
        num, den, _ = signal.cont2discrete(tf, TS, method="zoh")
        return np.polyval(np.ravel(num), z) / np.polyval(den, z)

    return {"g1": zoh(g1c), "g2": zoh(g2c), "g2_sampled_ratio": zoh(g3c) / zoh(g1c),
            "g2_zoh_tf": signal.cont2discrete(g2c, TS, method="zoh")}


def rel_err(Gh: np.ndarray, G0: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.abs(Gh - G0) ** 2) / np.mean(np.abs(G0) ** 2)))


def measured_data_status() -> str:
    if not DATA_FILE.exists():
        return (f"{DATA_FILE} not present; shared/data/tanks holds only cascaded_tanks (lower level only, "
                "no upper level), so no measured cascade")
    from scipy.io import loadmat

    d = loadmat(DATA_FILE)
    t = np.ravel(d["t"])
    s1, s2 = float(np.std(d["u1_d"])), float(np.std(d["u2_d"]))
    return (f"{DATA_FILE.name} present but not used: both pumps are excited (std u1 {s1:.2f} V, u2 {s2:.2f} V), so "
            "tank 1 also receives gamma1 k1 u1 directly (two inputs, not the single-input cascade u -> h3 -> h1), "
            f"and the record is {t[-1] - t[0]:.0f} s long (< 300 samples at Ts = 1 s)")


def main() -> None:
    parser = ScriptParser(__doc__, __file__, quick="10 runs (well under a minute)")
    parser.add_argument("--runs", type=int, default=None)
    args = parser.parse_args()
    runs = args.runs or (10 if args.quick else 50)
    rng = np.random.default_rng(2000)
    lin = linearized()
    g2_lin = lin["g2"]
    mismatch = rel_err(lin["g2_sampled_ratio"], g2_lin)
    print(f"operating point: h1 = {H1} cm, h3 = {H3} cm, v0 = {V0:.4f} V (k_in = {K_IN}), "
          f"d1 = {D1:.4f} cm^3/s into tank 1; T1 = {T1:.2f} s, T3 = {T3:.2f} s")
    print(f"ZOH(G2) vs exact sampled ZOH(G2 G1)/ZOH(G1): relative RMS difference {mismatch:.4f}")
    names = ["method1", "method2", "simo"]
    resp: dict[str, list[np.ndarray]] = {k: [] for k in names}
    V: dict[str, list[float]] = {k: [] for k in names}
    V0s: dict[str, list[float]] = {k: [] for k in names}
    failures: dict[str, list[str]] = {k: [] for k in names}
    min_level = np.inf
    for _ in range(runs):
        data, low = simulate(rng)
        min_level = min(min_level, low)
        est = IOData(data.y[:N_EST], data.u[:N_EST], Ts=TS)
        val = IOData(data.y[N_EST:], data.u[N_EST:], Ts=TS)
        fits = {"method1": lambda: cascade_method1(est, (N1, N3), rng=rng),
                "method2": lambda: cascade_method2(est, (N1, N3)), "simo": lambda: cascade_simo(est, N3)}
        models = {}
        for k, fit in fits.items():
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    models[k] = fit()
            except PlantwiseError as exc:  # e.g. Method 1: complex pole pair of G3 (close tank poles)
                failures[k].append(f"{type(exc).__name__}: {exc}")
        for k, estimate in models.items():
            m = estimate.model
            if k == "simo":
                F = m.realization().freqresp(OMEGA).response[:, :, 0]
                resp[k].append(F[:, 1] / F[:, 0])
            else:
                resp[k].append(m.g2.freqresp(OMEGA).response[:, 0, 0])
            yhat = m.simulate(data.u)[N_EST:]
            V[k].append(float(np.sum((val.y - yhat) ** 2) / val.n_samples))
            V0s[k].append(cascade_criterion(m, val))
    table = {}
    print(f"{'method':<9}{'mean V':>11}{'std V':>11}{'mean V0':>11}{'G2 err (mean run)':>19}"
          f"{'median':>9}{'err of MC mean':>16}{'failed':>8}")
    for k in names:
        R = np.array(resp[k])
        per = np.array([rel_err(r, g2_lin) for r in R])
        table[k] = {"v_mean": float(np.mean(V[k])), "v_std": float(np.std(V[k])),
                    "v_zero_state_mean": float(np.mean(V0s[k])), "g2_err_mean": float(np.mean(per)),
                    "g2_err_median": float(np.median(per)), "g2_err_of_mc_mean": rel_err(R.mean(axis=0), g2_lin),
                    "failed_runs": len(failures[k]), "failures": failures[k][:3]}
        t = table[k]
        print(f"{k:<9}{t['v_mean']:>11.3e}{t['v_std']:>11.3e}{t['v_zero_state_mean']:>11.3e}"
              f"{t['g2_err_mean']:>19.4f}{t['g2_err_median']:>9.4f}{t['g2_err_of_mc_mean']:>16.4f}"
              f"{t['failed_runs']:>8d}")
    print(f"noise floor of V: 2 * {NOISE_STD}^2 = {2 * NOISE_STD ** 2:.1e}; "
          f"lowest level in all runs {min_level:.3f} cm")
    reason = measured_data_status()
    print(f"measured data: {reason}")
    plt = pyplot()

    fig, (ax, axp) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
    for r in resp["method2"]:
        ax.loglog(OMEGA, np.abs(r), color="0.8", lw=0.6)
        axp.semilogx(OMEGA, np.degrees(np.angle(r)), color="0.8", lw=0.6)
    styles = {"method1": "b-", "method2": "g--", "simo": "r:"}
    for k in names:
        mean = np.mean(resp[k], axis=0)
        ax.loglog(OMEGA, np.abs(mean), styles[k], label=f"{k}, MC mean")
        axp.semilogx(OMEGA, np.degrees(np.angle(mean)), styles[k])
    ax.loglog(OMEGA, np.abs(g2_lin), "k-", lw=2, label="linearized G2 (ZOH)")
    axp.semilogx(OMEGA, np.degrees(np.angle(g2_lin)), "k-", lw=2)
    ax.set_ylabel("|G2|")
    axp.set_ylabel("phase [deg]")
    axp.set_xlabel("frequency [rad/s]")
    ax.set_title(f"Double tank: G2 estimates, {runs} runs (grey: Method 2 runs)")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, args.output / "g2_bode.png")
    headline = {
        "runs": runs,
        "v_method1": table["method1"]["v_mean"],
        "v_method2": table["method2"]["v_mean"],
        "v_simo": table["simo"]["v_mean"],
        "g2_err_method1": table["method1"]["g2_err_mean"],
        "g2_err_method2": table["method2"]["g2_err_mean"],
        "g2_err_simo": table["simo"]["g2_err_mean"],
        "g2_ref_mismatch": mismatch,
        "failed_runs": {k: table[k]["failed_runs"] for k in names},
        "measured_data": False,
        "measured_data_reason": reason,
    }
    setup = {"A1": A1, "A3": A3, "a1": a1, "a3": a3, "kc": KC, "g": G, "h1": H1, "h3": H3, "k_in": K_IN,
             "v0": V0, "d1": D1, "T1": T1, "T3": T3, "Ts": TS, "N": N, "N_est": N_EST, "u_std": U_STD,
             "noise_std": NOISE_STD, "n1": N1, "n3": N3, "min_level": min_level}
    (args.output / "double_tank.json").write_text(json.dumps({"setup": setup, "table": table, "headline": headline},
                                                             indent=2))
    print_headline(headline)


if __name__ == "__main__":
    main()
