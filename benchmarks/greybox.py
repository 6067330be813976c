"""Time grey-box fits (``greyest``) of the seed 2.7 boiler for N = 10^4 and 10^5 samples.

The problem is that of ``examples/greybox_boiler.py``: boiler 1 (T = 5 s, V = 300, K = 100,
Ks = 10 known) with an unmodelled 1.5 s fuel lag and AR(1) output noise (pole 0.9, 20 %),
random binary inputs, Ts = 1 s; the grey-box model has T, V, K free (started at 10, 150, 50),
the innovation gain (2 entries) and the initial state (2 entries): 7 parameters. Each fit
uses the mixed criterion w = 0.5 with the 10-step prediction term (three error terms,
3 N rows). Times are wall clock, best and median of ``--repeats`` fits (3), after a warm-up
fit on 500 samples that loads the compiled simulator. Also reported: optimizer iterations,
the time of one residual and of one Jacobian (sensitivity) evaluation, and for the smaller
N the fit with scipy's finite-difference Jacobian ("2-point") for comparison.

BLAS is single-threaded (``OPENBLAS_NUM_THREADS=1`` unless set).

Writes ``<output>/greybox.json`` (``greybox_quick.json`` with ``--quick``: N = 10^4 and
3 * 10^4) and a bar chart under ``<output>/greybox/``.

Last line printed: one JSON object with ``n``, ``seconds_per_fit`` (best, per N), ``nfev``,
``njev`` and ``fd_jacobian_seconds``.

Usage::

    python benchmarks/greybox.py --quick
    python benchmarks/greybox.py [--repeats R] [--output benchmarks/results]
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import importlib.util
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import scipy
from scipy import optimize

from plantwise.identify.greybox import _Criterion, greyest
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

MIX, HORIZON = 0.5, 10


def _example():
    """The problem definitions of examples/greybox_boiler.py (one source of truth)."""
    path = Path(__file__).resolve().parent.parent / "examples" / "greybox_boiler.py"
    spec = importlib.util.spec_from_file_location("greybox_boiler", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def best_and_median(run, repeats: int) -> tuple[float, float, object]:
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = run()
        times.append(time.perf_counter() - start)
    return min(times), float(np.median(times)), out


def evaluation_times(data, model) -> tuple[float, float]:
    """Seconds of one residual and one Jacobian evaluation at the initial point (best of 3)."""
    experiments = [(np.array(e.y), np.array(e.u)) for e in data.experiments]
    crit = _Criterion(model, experiments, {"sim": MIX, "pred": 1 - MIX, "kstep": 1.0}, HORIZON, True, 0,
                      experiments[0][0].std(axis=0), model.state_names, ["SF"])
    x = np.zeros(crit.n_params)
    x[: crit.n_phys] = [model.initial[k] for k in model.free]
    residual = best_and_median(lambda: crit.residual(x), 3)[0]
    jacobian = best_and_median(lambda: crit.jacobian(x), 3)[0]
    return residual, jacobian


def finite_difference_fit(data, model) -> tuple[float, int]:
    """The same criterion minimized with scipy's 2-point finite-difference Jacobian."""
    experiments = [(np.array(e.y), np.array(e.u)) for e in data.experiments]
    crit = _Criterion(model, experiments, {"sim": MIX, "pred": 1 - MIX, "kstep": 1.0}, HORIZON, True, 0,
                      experiments[0][0].std(axis=0), model.state_names, ["SF"])
    x = np.zeros(crit.n_params)
    x[: crit.n_phys] = [model.initial[k] for k in model.free]
    lower = np.full(crit.n_params, -np.inf)
    upper = np.full(crit.n_params, np.inf)
    for j, key in enumerate(model.free):
        lower[j], upper[j] = model.bounds[key]
    start = time.perf_counter()
    report = optimize.least_squares(crit.residual, x, jac="2-point", bounds=(lower, upper), x_scale="jac",
                                    ftol=1e-8, xtol=1e-8, gtol=1e-8)
    return time.perf_counter() - start, int(report.nfev)


def time_figure(rows: list[dict], folder: Path) -> Path:
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(5, 3.2))
    labels = [f"N = {r['n']:,}" for r in rows]
    ax.bar(labels, [r["best_s"] for r in rows], color="tab:green", label="sensitivity Jacobian")
    fd = [(lab, r["fd_jacobian_s"]) for lab, r in zip(labels, rows) if r["fd_jacobian_s"] is not None]
    if fd:
        ax.scatter([f[0] for f in fd], [f[1] for f in fd], color="tab:red", zorder=3, label="finite differences")
    ax.set_ylabel("seconds per fit (best of repeats)")
    ax.set_title(f"greyest, boiler, w = {MIX}, k = {HORIZON}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, folder / "greybox_time_per_fit.png")


def main(argv: list[str] | None = None) -> dict:
    parser = ScriptParser(__doc__, __file__, quick="N = 10^4 and 3 * 10^4 instead of 10^4 and 10^5")
    parser.add_argument("--repeats", type=int, default=3, help="timed fits per N (best and median kept)")
    args = parser.parse_args(argv)
    sizes = (10**4, 3 * 10**4) if args.quick else (10**4, 10**5)

    ex = _example()
    plant, model = ex.true_plant(), ex.greybox_model()
    warm, _ = ex.experiment(plant, 500, np.random.default_rng(0))
    start = time.perf_counter()
    greyest(warm, model, mix=MIX, prediction_horizon=HORIZON)
    warmup_s = time.perf_counter() - start

    rows = []
    for n in sizes:
        data, _ = ex.experiment(plant, n, np.random.default_rng(n))
        best_s, median_s, fit = best_and_median(lambda: greyest(data, model, mix=MIX, prediction_horizon=HORIZON),
                                              args.repeats)
        residual_s, jacobian_s = evaluation_times(data, model)
        optimizer = fit.diagnostics["optimizer"]
        fd_s, fd_nfev = finite_difference_fit(data, model) if n == sizes[0] else (None, None)
        rows.append({
            "n": n, "best_s": best_s, "median_s": median_s, "nfev": int(optimizer.nfev),
            "njev": int(optimizer.njev), "rows": int(optimizer.fun.size), "n_params": len(fit.parameter_names),
            "residual_eval_s": residual_s, "jacobian_eval_s": jacobian_s,
            "fd_jacobian_s": fd_s, "fd_jacobian_nfev": fd_nfev,
            "estimate": {k: fit.parameters[k] for k in ("T", "V", "K")},
        })

    result = {
        "n": [r["n"] for r in rows],
        "seconds_per_fit": [r["best_s"] for r in rows],
        "nfev": [r["nfev"] for r in rows],
        "njev": [r["njev"] for r in rows],
        "fd_jacobian_seconds": rows[0]["fd_jacobian_s"],
    }
    record = {
        **result,
        "rows": rows,
        "problem": {"mix": MIX, "horizon": HORIZON, "parameters": list(rows[0]["estimate"]),
                    "noise": "kalman", "x0": "estimate", "example": "examples/greybox_boiler.py"},
        "repeats": args.repeats,
        "timing": "wall clock (time.perf_counter); best and median of repeats",
        "warmup_s": warmup_s,
        "blas_threads": os.environ["OPENBLAS_NUM_THREADS"],
        "versions": {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__},
        "machine": platform.platform(),
    }
    path = args.output / ("greybox_quick.json" if args.quick else "greybox.json")
    path.write_text(json.dumps(record, indent=2) + "\n")
    figure = time_figure(rows, args.output / "greybox")

    print(f"greyest on the boiler example: w = {MIX}, k = {HORIZON}, {rows[0]['n_params']} parameters "
          f"(warm-up {warmup_s:.2f} s excluded)")
    print(f"{'N':>8} {'best s':>8} {'median s':>9} {'nfev':>5} {'njev':>5} {'residual s':>11} {'jacobian s':>11} "
          f"{'FD-jac fit s':>13}")
    for r in rows:
        fd = "" if r["fd_jacobian_s"] is None else f"{r['fd_jacobian_s']:13.3f}"
        print(f"{r['n']:>8} {r['best_s']:8.3f} {r['median_s']:9.3f} {r['nfev']:>5} {r['njev']:>5} "
              f"{r['residual_eval_s']:11.4f} {r['jacobian_eval_s']:11.4f} {fd}")
    print(f"wrote {path} and {figure}")
    print_headline(result)
    return result


if __name__ == "__main__":
    main()
