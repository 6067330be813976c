"""Seed Sec. 2.11.6: least-costly input design for MPC of the railcar temperatures (Table 1, Fig. 5).

Railcar model (after Barcelli & Bemporad 2009 [44]; their exact numbers are not in the seed, the
ones below are ours). 18 compartments, state = compartment temperatures (deviations, degC)::

    [ante L] | c0  c1  c2  c3  c4  c5  c6  c7 | [ante R]      two rows (upper, lower) of 8
             | c0' c1' c2' c3' c4' c5' c6' c7'|               passenger compartments

Heater j (8 inputs) sits in column j, in the upper compartment for even j and the lower one for
odd j (gain 0.1 per step and unit input): the layout is symmetric under a half-turn, which maps
heaters 1-4 onto 8-5 (the identical blocks of seed Fig. 5); the antechambers have no heater.
(Heating both compartments of a column alike would keep the rows equal and make the lateral
conduction theta_2 unidentifiable for every input -- design_input reports that.) Heat conduction per sampling step::

    T+ = A(theta) T + B u,  A(theta) = I - sum_edges theta_e (e_i - e_j)(e_i - e_j)^T - theta_4 W

    theta_1 = 0.10  longitudinal (neighbouring columns, same row)
    theta_2 = 0.15  lateral (upper and lower compartment of a column)
    theta_3 = 0.05  antechamber to the end columns
    theta_4 = 0.02  loss to ambient (W = 1, antechambers 3: doors)

``A`` is affine in theta (seed eqs. (15), (20)); ``y = T + e``, ``e`` white, variance 0.05 per
output (seed eq. (21)). The MPC (horizon 5, move weight 0.1, ``-1 <= u <= 1``) tracks +1 degC
in every passenger compartment and +0.5 degC in the antechambers over 30 steps;
``V_app(theta)`` is seed eq. (10) over this run.

Design (seed (17)-(19)): N = 500 samples, accuracy gamma = 2e4 (``V_app <= 5e-5``), probability
p = 0.9 (``kappa = chi2_4(0.9)``); the application set is given by its quadratic approximation
``delta^T (V_app''/2) delta <= 1/gamma`` (Hessian of the MPC cost by central differences)
together with scenario constraints (18): scenarios ``delta ~ N(0, (0.05 theta_0)^2)``, their
number from the Calafiore-Campi bound with epsilon = 0.1, beta = 0.01 (``--quick``: 0.3) for
the number of spectrum parameters. Spectra: white (sigma^2 I), FIR with M = 0, 1, 2 (KYP).

Verification: 100 Monte Carlo identification experiments (``--quick``: 40) with the M = 2
design and with the white design: an input realization, output-error PEM of theta from
y = T + e, and the MPC run with the estimate; the fraction with ``V_app <= 1/gamma`` is
compared with p.

Writes ``spectrum_blocks.png`` (seed Fig. 5: |Phi_u(w)| of the upper-left 4x4 block for
M = 0, 1, 2) and ``railcar_design.json`` under ``examples/output/railcar_design/``.

Last line printed: one JSON object with ``power_white``, ``power_fir_m0``, ``power_fir_m1``,
``power_fir_m2``, ``mc_runs``, ``mc_fraction_in_app_set`` (M = 2 design), ``promised_fraction``,
``mc_fraction_white``, ``scenarios`` (spectrum -> count), ``epsilon``, ``beta``, ``gamma``,
``n_samples``, ``theta0``, ``median_v_app_m2`` and ``seconds``.

Usage: ``python examples/railcar_design.py [--quick] [--output DIR]``.
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import time
from pathlib import Path

import numpy as np
from scipy import optimize

from plantwise.design.information import state_space_information
from plantwise.design.input_design import design_input, scenario_count
from plantwise.design.mpc import MPC, application_cost, application_hessian, closed_loop
from plantwise.design.spectrum import FIRSpectrum, WhiteSpectrum
from plantwise.models import StateSpace
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

THETA0 = np.array([0.10, 0.15, 0.05, 0.02])
N_COL, HEAT_GAIN, NOISE_VAR = 8, 0.1, 0.05
N_EXP, GAMMA, PROBABILITY = 500, 2.0e4, 0.9
MPC_OPTIONS = {"horizon": 5, "rho": 0.1, "u_min": -1.0, "u_max": 1.0}
T_RUN = 30


def compartment(row: int, col: int) -> int:
    return 1 + 2 * col + row


def railcar() -> tuple[list[np.ndarray], np.ndarray]:
    """Basis ``S_i`` with ``A(theta) = I + sum theta_i S_i``, and B (18 x 8)."""
    n = 2 * N_COL + 2
    S = [np.zeros((n, n)) for _ in range(4)]

    def edge(k: int, i: int, j: int) -> None:
        e = np.zeros(n)
        e[i], e[j] = 1.0, -1.0
        S[k] -= np.outer(e, e)

    for row in range(2):
        for col in range(N_COL - 1):
            edge(0, compartment(row, col), compartment(row, col + 1))
        edge(2, 0, compartment(row, 0))
        edge(2, n - 1, compartment(row, N_COL - 1))
    for col in range(N_COL):
        edge(1, compartment(0, col), compartment(1, col))
    W = np.ones(n)
    W[[0, n - 1]] = 3.0
    S[3] = -np.diag(W)
    B = np.zeros((n, N_COL))
    for col in range(N_COL):
        B[compartment(col % 2, col), col] = HEAT_GAIN
    return S, B


def main() -> None:
    parser = ScriptParser(__doc__, __file__, quick="fewer scenarios and Monte Carlo runs (< 3 min)")
    args = parser.parse_args()
    epsilon, beta, mc_runs = (0.3, 0.01, 40) if args.quick else (0.1, 0.01, 100)
    rng = np.random.default_rng(2011)
    start = time.perf_counter()

    S, B = railcar()
    n = B.shape[0]

    def A_of(theta: np.ndarray) -> np.ndarray:
        return np.eye(n) + sum(t * s for t, s in zip(theta, S))

    def G(theta: np.ndarray) -> StateSpace:
        """The railcar at theta: y = T (every compartment temperature measured, seed eq. (16))."""
        return StateSpace(A_of(theta), B, np.eye(n))

    reference = np.tile(np.r_[0.5, np.ones(n - 2), 0.5], (T_RUN, 1))
    plant = G(THETA0)
    A0 = plant.A
    ideal = closed_loop(plant, MPC(plant, **MPC_OPTIONS), reference)

    def v_app(theta: np.ndarray) -> float:
        return application_cost(G(theta), plant, reference, ideal, **MPC_OPTIONS)

    hessian = application_hessian(v_app, THETA0, 1e-3)
    weight = (hessian + hessian.T) / 4
    model = state_space_information(plant, S, THETA0, NOISE_VAR)
    print(f"railcar: {n} states, {B.shape[1]} inputs, rho(A0) = {max(abs(np.linalg.eigvals(A0))):.4f}; "
          f"eig(V_app''/2) = {np.array2string(np.linalg.eigvalsh(weight), precision=3)}")

    spectra = {"white": WhiteSpectrum(N_COL), "fir_m0": FIRSpectrum(N_COL, 0),
               "fir_m1": FIRSpectrum(N_COL, 1), "fir_m2": FIRSpectrum(N_COL, 2)}
    counts = {k: scenario_count(s.n_decision_variables(), epsilon, beta) for k, s in spectra.items()}
    pool_size = max(counts.values())
    deltas = rng.standard_normal((pool_size, THETA0.size)) * (0.05 * THETA0)
    t0 = time.perf_counter()
    pool = [(d, v_app(THETA0 + d)) for d in deltas]
    print(f"{pool_size} scenarios (epsilon = {epsilon}, beta = {beta}) in {time.perf_counter() - t0:.1f} s")

    designs = {}
    for key, spec in spectra.items():
        t0 = time.perf_counter()
        designs[key] = design_input(model, spec, N_EXP, GAMMA, weight, probability=PROBABILITY,
                                    scenarios=pool[: counts[key]]).raise_for_status()
        print(f"design {key}: {time.perf_counter() - t0:.1f} s")
    print("\nTable 1 (seed 2.11.6): total input power for the identification goal")
    print(f"{'spectrum':<12}{'scenarios':>10}{'power':>10}{'status':>10}")
    for key, d in designs.items():
        print(f"{key:<12}{counts[key]:>10}{d.power:>10.3f}{d.status:>10}")

    def estimate(u: np.ndarray, y: np.ndarray) -> np.ndarray:
        def residual(theta: np.ndarray) -> np.ndarray:
            A = A_of(theta)
            if max(abs(np.linalg.eigvals(A))) >= 1:
                return np.full(y.size, 1e6)  # unstable trial step of the search: reject it
            x = np.zeros(n)
            out = np.empty_like(y)
            for t in range(y.shape[0]):
                out[t] = x
                x = A @ x + B @ u[t]
            return (y - out).ravel()
        return optimize.least_squares(residual, THETA0, method="lm", x_scale=THETA0).x

    def verify(design: object) -> tuple[float, list[float]]:
        costs = []
        for _ in range(mc_runs):
            # the experiment starts at rest (x(0) = 0, known to the PEM)
            u = design.spectrum.realize(N_EXP, rng)
            x = np.zeros(n)
            T = np.empty((N_EXP, n))
            for t in range(N_EXP):
                T[t] = x
                x = A0 @ x + B @ u[t]
            y = T + np.sqrt(NOISE_VAR) * rng.standard_normal(T.shape)
            costs.append(v_app(estimate(u, y)))
        return float(np.mean(np.array(costs) <= 1 / GAMMA)), costs

    t0 = time.perf_counter()
    frac_m2, costs_m2 = verify(designs["fir_m2"])
    frac_white, _ = verify(designs["white"])
    print(f"\nverification ({mc_runs} runs each, {time.perf_counter() - t0:.1f} s): fraction with "
          f"V_app <= 1/gamma = {1 / GAMMA}: M = 2 {frac_m2:.2f}, white {frac_white:.2f} (promised {PROBABILITY})")

    _figure(designs, args.output)
    result = {
        "power_white": designs["white"].power, "power_fir_m0": designs["fir_m0"].power,
        "power_fir_m1": designs["fir_m1"].power, "power_fir_m2": designs["fir_m2"].power,
        "mc_runs": mc_runs, "mc_fraction_in_app_set": frac_m2, "promised_fraction": PROBABILITY,
        "mc_fraction_white": frac_white, "scenarios": counts, "epsilon": epsilon, "beta": beta,
        "gamma": GAMMA, "n_samples": N_EXP, "theta0": THETA0.tolist(),
        "median_v_app_m2": float(np.median(costs_m2)), "seconds": time.perf_counter() - start,
    }
    (args.output / "railcar_design.json").write_text(json.dumps(result, indent=2))
    print_headline(result)


def _figure(designs: dict, output: Path) -> None:
    plt = pyplot()

    w = np.linspace(0, np.pi, 200)
    fig, axes = plt.subplots(4, 4, figsize=(10, 8), sharex=True)
    for key, style in (("fir_m0", ":"), ("fir_m1", "--"), ("fir_m2", "-")):
        phi = designs[key].spectrum.evaluate(w)
        for i in range(4):
            for j in range(4):
                axes[i, j].plot(w, np.abs(phi[:, i, j]), style, label=key)
    for ax in axes[-1]:
        ax.set_xlabel("omega [rad/sample]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("|Phi_u(omega)|, upper-left 4x4 block (heaters 1-4), seed Fig. 5")
    fig.tight_layout()
    save_figure(fig, output / "spectrum_blocks.png")


if __name__ == "__main__":
    main()
