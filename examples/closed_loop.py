"""Closed-loop identification: SSARX and SSEST against MOESP, N4SID and SIPPY's PARSIM-K (seed Sec. 2.5).

The unit: a second-order plant in innovations form, ``x+ = A x + B u + K e``, ``y = C x + e``,
poles 0.9 and 0.7, DC gain 6, white noise e (std 0.3) entering before the feedback. A PI
controller (kp = 0.05, ki = 0.01) acts on ``r - y(t-1)`` (one sample of delay), r a random
telegraph set point (switching with probability 0.05 per sample): the set-point changes and the
noise are the only excitation, as in routine operation.

For N = 10^3, 10^4, 10^5 samples, ``--runs`` Monte Carlo runs (100; ``--quick`` 6) identify
order 2 with the horizon (past = future) 10, 15, 20: the predictor poles have modulus 0.8, so a
past of p leaves a truncation bias of order 0.8^p, and the past grows with N:
:func:`plantwise.identify.ssarx`, MOESP and N4SID
(:func:`plantwise.identify.subspace_id`, small-factor B, D), :func:`plantwise.identify.ssest`
started from the SSARX estimate (prediction error on the innovations form, consistent in closed
loop when the noise model is in the class), and SIPPY's PARSIM-K
(``sippy_unipi``, the same f = p, when it is installed: a peer for the comparison, not a dependency).
Errors: the largest distance of the sorted estimated poles from the true ones, and the relative
error of the DC gain; medians over the runs.

Then the demo plant under control (:func:`plantwise.workflows.steam_network.closed_loop_record`:
five boiler houses, each header's pressure held by a PI on its boilers' fuel, set-point changes
and the demand's routine variation the only excitation, 10^5 samples, both runs): the main header
(inputs F and SD, output p; a true integrator, gain ratio -1) and the first house header from
their boundary signals, order 1, horizon 10, D = 0, by SSARX and by MOESP: the pole and the
relative error of the gain ratio G_F / G_SD (G_SF / G_F for the house) at 0.01 rad/s.

Writes ``pole_errors.png`` and ``closed_loop.json`` under ``examples/output/closed_loop/`` (or
``--output``).

Last line printed: one JSON object with ``runs``, ``cl_pole_err_1e3``, ``cl_pole_err_1e5`` (SSARX's
median pole errors), ``moesp_pole_err_1e5``, ``n4sid_pole_err_1e5``, ``ssest_pole_err_1e5``, ``parsimk_pole_err_1e5`` (null
without SIPPY), ``cl_dc_err_1e5``, ``moesp_dc_err_1e5``, ``header_pole`` and
``header_gain_ratio_err`` (SSARX on the controlled plant's main header), ``header_pole_moesp``,
``header_gain_ratio_err_moesp``, ``house_header`` (method -> pole and gain-ratio error of h1's
header), ``medians`` (method -> N -> pole and DC-gain errors) and ``seconds`` per method.

Usage: ``python examples/closed_loop.py [--quick] [--runs N] [--output DIR]``.
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import json
import time
import warnings

import numpy as np

from plantwise.data import IOData
from plantwise.errors import PlantwiseWarning
from plantwise.errors import ConvergenceError
from plantwise.identify import moesp, n4sid, ssarx, ssest
from plantwise.models import StateSpace
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

A = np.array([[1.6, -0.63], [1.0, 0.0]])
B = np.array([[1.0], [0.0]])
C = np.array([[0.1, 0.08]])
K = np.array([[0.8], [0.3]])
KP, KI = 0.05, 0.01
TRUE_POLES = np.sort_complex(np.array([0.7, 0.9], dtype=complex))
DC_GAIN = 6.0
# Past = future horizon per record length: the past must grow with N (the predictor poles have
# modulus 0.8, so 0.8^p is the truncation bias) while the VARX's p (m + l) parameters stay few.
HORIZONS = {1_000: 10, 10_000: 15, 100_000: 20}
SIZES = tuple(HORIZONS)


def closed_loop_system() -> StateSpace:
    """Plant, one-sample delay and PI controller as one system from (r, e) to (y, u).

    States [x, y(t-1), I]: ``u = g (r - y(t-1)) + ki I`` with ``g = kp + ki``, ``I+ = I + r - y(t-1)``.
    """
    g = KP + KI
    z2 = np.zeros((1, 2))
    F = np.block([[A, -g * B, KI * B], [C, np.zeros((1, 2))], [z2, np.array([[-1.0, 1.0]])]])
    G = np.block([[g * B, K], [np.array([[0.0, 1.0]])], [np.array([[1.0, 0.0]])]])
    H = np.block([[C, np.zeros((1, 2))], [z2, np.array([[-g, KI]])]])
    J = np.array([[0.0, 1.0], [g, 0.0]])
    return StateSpace(F, G, H, J)


def record(system: StateSpace, N: int, rng: np.random.Generator) -> IOData:
    r = np.where(np.cumsum(rng.random(N) < 0.05) % 2 == 0, 1.0, -1.0)
    e = 0.3 * rng.standard_normal(N)
    yu = system.simulate(np.column_stack([r, e]))
    return IOData(yu[:, :1], yu[:, 1:])


def errors(Am: np.ndarray, model: StateSpace | None) -> tuple[float, float]:
    poles = np.sort_complex(np.linalg.eigvals(Am))
    pole_error = float(np.max(np.abs(poles - TRUE_POLES))) if poles.size == 2 else float("nan")
    dc = float("nan") if model is None else float(model.freqresp(np.array([0.0])).response.ravel()[0].real)
    return pole_error, abs(dc - DC_GAIN) / DC_GAIN


def ssarx_then_ssest(data: IOData, horizon: int):
    """SSEST from the SSARX estimate; a non-converged run keeps its best iterate (never worse than the start)."""
    start = ssarx(data, 2, horizon=horizon)
    try:
        return ssest(data, 2, initial=start)
    except ConvergenceError as exc:
        return exc.best


def parsim_k(data: IOData, horizon: int) -> tuple[np.ndarray, StateSpace] | None:
    try:
        import sippy_unipi
    except ImportError:
        return None
    model = sippy_unipi.system_identification(data.y.T, data.u.T, "PARSIM-K", SS_fixed_order=2, SS_f=horizon,
                                              SS_p=horizon, SS_D_required=False)
    A_, B_, C_, D_ = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (model.A, model.B, model.C, model.D))
    return A_, StateSpace(A_, B_, C_, D_)


def headers() -> dict[str, dict[str, list[float]]]:
    """Pole and gain-ratio error of the controlled demo plant's main header and first house header."""
    from plantwise.workflows.steam_network import closed_loop_record, network_spec, steam_network
    from plantwise.workflows.steps import boundary_datasets

    spec = network_spec(houses=5, seed=0)
    record_ = closed_loop_record(spec, 100_000, seed=7)
    local = boundary_datasets(steam_network(spec), record_, ["main", "h1_header"])
    out: dict[str, dict[str, list[float]]] = {}
    for unit in ("main", "h1_header"):
        for name, estimator in (("ssarx", ssarx), ("moesp", moesp)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", PlantwiseWarning)
                options = {"input_estimate": "states"} if name == "ssarx" else {"input_estimate": "moesp"}
                fit = estimator(local[unit], 1, horizon=10, feedthrough=False, **options)
            g = fit.model.freqresp(np.array([0.01])).response[0, 0]
            ratio = float((g[0] / g[1]).real)
            out.setdefault(unit, {})[name] = [float(fit.model.poles()[0].real), abs(ratio / -1.0 - 1.0)]
    return out


def main() -> None:
    parser = ScriptParser(__doc__, __file__, quick="6 runs per size")
    parser.add_argument("--runs", type=int, default=None)
    args = parser.parse_args()
    runs = args.runs or (6 if args.quick else 100)
    system = closed_loop_system()
    methods = {
        "ssarx": lambda d, i: ssarx(d, 2, horizon=i),
        "moesp": lambda d, i: moesp(d, 2, horizon=i, input_estimate="moesp"),
        "n4sid": lambda d, i: n4sid(d, 2, horizon=i, input_estimate="moesp"),
        "ssest": ssarx_then_ssest,
    }
    results = {name: {N: [] for N in SIZES} for name in [*methods, "parsimk"]}
    seconds = {name: 0.0 for name in results}
    rng = np.random.default_rng(2026)
    for N in SIZES:
        for _ in range(runs):
            data = record(system, N, rng)
            for name, identify in methods.items():
                start = time.perf_counter()
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", PlantwiseWarning)
                    fit = identify(data, HORIZONS[N])
                seconds[name] += time.perf_counter() - start
                results[name][N].append(errors(np.asarray(fit.model.A), fit.model))
            start = time.perf_counter()
            peer = parsim_k(data, HORIZONS[N])
            seconds["parsimk"] += time.perf_counter() - start
            if peer is not None:
                results["parsimk"][N].append(errors(*peer))
    medians = {name: {N: (None if not v else [float(np.nanmedian([p for p, _ in v])),
                                               float(np.nanmedian([d for _, d in v]))])
                      for N, v in by_size.items()} for name, by_size in results.items()}

    def pole(name: str, N: int) -> float | None:
        m = medians[name][N]
        return None if m is None else round(m[0], 5)

    def dc(name: str, N: int) -> float | None:
        m = medians[name][N]
        return None if m is None else round(m[1], 5)

    args.output.mkdir(parents=True, exist_ok=True)
    try:
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(5.5, 3.8))
        for name in results:
            xs = [N for N in SIZES if medians[name][N] is not None]
            if xs:
                ax.loglog(xs, [medians[name][N][0] for N in xs], "o-", label=name.upper())
        ax.loglog(SIZES, [medians["ssarx"][SIZES[0]][0] * np.sqrt(SIZES[0] / N) for N in SIZES], "k:", lw=0.8,
                  label="1/sqrt(N)")
        ax.set_xlabel("samples N")
        ax.set_ylabel("median pole error")
        ax.set_title(f"PI loop, {runs} runs per N")
        ax.legend(fontsize=8)
        fig.tight_layout()
        save_figure(fig, args.output / "pole_errors.png")
    except ImportError:
        pass
    for name in results:
        print(f"{name:8s} " + "  ".join(
            f"N={N}: pole {pole(name, N)}, dc {dc(name, N)}" for N in SIZES) + f"  ({seconds[name]:.1f} s)")
    controlled = headers()
    for unit, by in controlled.items():
        print(f"{unit:10s} " + "  ".join(f"{m}: pole {v[0]:.5f}, gain-ratio error {v[1]:.4f}" for m, v in by.items()))
    headline = {
        "runs": runs,
        "cl_pole_err_1e3": pole("ssarx", 1_000),
        "cl_pole_err_1e5": pole("ssarx", 100_000),
        "moesp_pole_err_1e5": pole("moesp", 100_000),
        "n4sid_pole_err_1e5": pole("n4sid", 100_000),
        "ssest_pole_err_1e5": pole("ssest", 100_000),
        "parsimk_pole_err_1e5": pole("parsimk", 100_000),
        "cl_dc_err_1e5": dc("ssarx", 100_000),
        "moesp_dc_err_1e5": dc("moesp", 100_000),
        "header_pole": round(controlled["main"]["ssarx"][0], 6),
        "header_gain_ratio_err": round(controlled["main"]["ssarx"][1], 5),
        "header_pole_moesp": round(controlled["main"]["moesp"][0], 6),
        "header_gain_ratio_err_moesp": round(controlled["main"]["moesp"][1], 5),
        "house_header": controlled["h1_header"],
        "medians": {name: {str(N): v for N, v in by_size.items()} for name, by_size in medians.items()},
        "seconds": {k: round(v, 2) for k, v in seconds.items()},
    }
    (args.output / "closed_loop.json").write_text(json.dumps(headline, indent=1) + "\n", encoding="utf-8")
    print_headline(headline)


if __name__ == "__main__":
    main()
