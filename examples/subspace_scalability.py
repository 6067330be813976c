"""Standard vs parsimonious MOESP: measured time and memory against the seed's formulas (seed Sec. 2.5.1).

Redraws the two figures of seed Sec. 2.5.1 (Figures 13 and 14) from measured
numbers. "Standard MOESP" is ``subspace_id(..., method="hankel")``: it forms the
block-Hankel data matrix and triangularizes it. "Parsimonious MOESP" is
``method="gram"``: one pass of lagged correlations to the Gram of the Hankel
matrix, then its Cholesky factor; the Hankel matrix is never formed.

The plant is a random stable 10th-order system (spectral radius 0.9, seed 0)
driven by white noise, with white output noise (standard deviation 0.1).
Every call is ``subspace_id(data, order=10, horizon=12, weighting="moesp",
method=...)``, so the Hankel matrix has P = 2 i (m + l) = 24 (m + l) rows (the
seed's j is our 2i). Two sweeps:

- Figure 13: m = l = 1..10 inputs and outputs, N = 10^4 samples;
- Figure 14: m = l = 10, N from 10^3 to 10^5 (to 3 10^4 with ``--quick``).

Time is the best of a few repeats of the whole call (wall clock). Memory is the
tracemalloc peak of one more call (NumPy's allocations, including the Hankel
matrix and the factorization's copies; the data themselves exist before the
call and are not counted), and the growth of the process's peak RSS during that
call (``VmHWM`` after resetting it via ``/proc/self/clear_refs``) as a check,
in the JSON only: it is 0 when the call fits in pages the process already holds.
BLAS is single-threaded (``OPENBLAS_NUM_THREADS=1`` unless set): the comparison
is of algorithms, and threaded BLAS timings were erratic on a shared machine.
Dashed lines are the seed's formulas: FLAMs N P^2 - P^3/3 (orthogonal
triangularization) and P^3/6 (Cholesky) on the right axis, and memory
(m + l) j N = P N elements (the Hankel matrix) and P^2 (the Gram), at 8 bytes
an element.
The dotted line is the one-pass Gram cost N q^2 2i FLAM that the seed's count
leaves out.

Saves the figures under ``examples/output/subspace_scalability/`` (or ``--output``).

Last line printed: one JSON object with ``methods``, ``gram_available``, ``order``, ``horizon``,
``blas_threads``, ``figures`` (paths relative to the working directory), ``by_channels`` and
``by_samples`` (per point: m, l, N, P, seconds and MiB per method) and ``largest`` (the largest N:
seconds, peak MiB, speedup and memory ratio).

Usage::

    python examples/subspace_scalability.py --quick
    python examples/subspace_scalability.py [--output DIR]
"""

from __future__ import annotations

from plantwise.scripting import single_threaded_blas

single_threaded_blas()

import os
import time
import tracemalloc
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from plantwise.data import IOData
from plantwise.errors import PlantwiseWarning
from plantwise.identify import subspace_id
from plantwise.models import StateSpace
from plantwise.scripting import ScriptParser, print_headline, pyplot, save_figure

ORDER, HORIZON = 10, 12
SPECTRAL_RADIUS, NOISE = 0.9, 0.1
METHODS = ("hankel", "gram")
LABELS = {"hankel": "standard MOESP (method='hankel')", "gram": "parsimonious MOESP (method='gram')"}
COLORS = {"hankel": "tab:red", "gram": "tab:blue"}


def gram_available() -> bool:
    """Whether the parsimonious path (``plantwise.linalg.hankel_gram``) is installed yet."""
    try:
        from plantwise.linalg import hankel_gram  # noqa: F401
    except ImportError:
        return False
    return True


def make_data(m: int, l: int, n_samples: int, seed: int = 0) -> IOData:
    """White-noise response of a random stable 10th-order system with output noise."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((ORDER, ORDER))
    A *= SPECTRAL_RADIUS / np.max(np.abs(np.linalg.eigvals(A)))
    system = StateSpace(A, rng.standard_normal((ORDER, m)), rng.standard_normal((l, ORDER)),
                        rng.standard_normal((l, m)))
    u = rng.standard_normal((n_samples, m))
    y = system.simulate(u) + NOISE * rng.standard_normal((n_samples, l))
    return IOData(y, u)


def _rss_high_water() -> int | None:
    """Peak resident set size in bytes (Linux ``VmHWM``), or None elsewhere."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def _rss_now() -> int | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def _reset_rss_high_water() -> bool:
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        return False
    return True


def measure(call: Callable[[], object], repeats: int) -> dict:
    """Best wall time of ``repeats`` calls, tracemalloc peak and RSS growth of one more call."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        best = min(best, time.perf_counter() - start)
    rss_growth = None
    if _reset_rss_high_water():
        before = _rss_now()
        call()
        after = _rss_high_water()
        if before is not None and after is not None:
            rss_growth = max(after - before, 0)
    tracemalloc.start()
    tracemalloc.reset_peak()
    result = call()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return {"seconds": best, "peak_bytes": peak, "rss_growth_bytes": rss_growth, "result": result}


def flam_standard(N: int, P: int) -> float:
    """Orthogonal triangularization of the N x P transposed Hankel matrix (seed Sec. 2.5.1)."""
    return N * P**2 - P**3 / 3


def flam_cholesky(P: int) -> float:
    return P**3 / 6


def flam_gram_pass(N: int, q: int) -> float:
    """The 2i lagged correlations of z = [u; y]: what the seed's count leaves out."""
    return N * q**2 * 2 * HORIZON


def run_point(m: int, l: int, n_samples: int, methods: tuple[str, ...], repeats: int) -> dict:
    data = make_data(m, l, n_samples)
    q = m + l
    P = 2 * HORIZON * q
    point = {"m": m, "l": l, "N": n_samples, "P": P,
             "flam_standard": flam_standard(n_samples - 2 * HORIZON + 1, P), "flam_cholesky": flam_cholesky(P),
             "flam_gram_pass": flam_gram_pass(n_samples, q),
             "hankel_bytes_formula": 8 * P * (n_samples - 2 * HORIZON + 1), "gram_bytes_formula": 8 * P**2}
    poles = {}
    for method in methods:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PlantwiseWarning)
            out = measure(lambda: subspace_id(data, order=ORDER, horizon=HORIZON, method=method), repeats)
        poles[method] = np.sort_complex(out.pop("result").model.poles())
        point[method] = out
    if len(poles) == 2:
        point["max_pole_difference"] = float(np.max(np.abs(poles["hankel"] - poles["gram"])))
    return point


def _plot_panel(ax_t, ax_m, x: list[float], points: list[dict], methods: tuple[str, ...], xlabel: str,
                log_x: bool) -> None:
    for method in methods:
        ax_t.plot(x, [p[method]["seconds"] for p in points], "o-", color=COLORS[method], label=LABELS[method])
        ax_m.plot(x, [p[method]["peak_bytes"] / 2**20 for p in points], "o-", color=COLORS[method],
                  label=f"{LABELS[method]}, tracemalloc peak")
    flam = ax_t.twinx()
    flam.plot(x, [p["flam_standard"] for p in points], "--", color=COLORS["hankel"],
              label="seed: N P^2 - P^3/3 (triangularization)")
    flam.plot(x, [p["flam_cholesky"] for p in points], "--", color=COLORS["gram"], label="seed: P^3/6 (Cholesky)")
    flam.plot(x, [p["flam_gram_pass"] for p in points], ":", color=COLORS["gram"],
              label="Gram pass N q^2 2i (not in seed)")
    flam.set_yscale("log")
    flam.set_ylabel("FLAM (dashed, dotted)")
    ax_m.plot(x, [p["hankel_bytes_formula"] / 2**20 for p in points], "--", color=COLORS["hankel"],
              label="seed: (m+l) j N elements")
    ax_m.plot(x, [p["gram_bytes_formula"] / 2**20 for p in points], "--", color=COLORS["gram"],
              label="seed: P^2 elements")
    for ax in (ax_t, ax_m):
        ax.set_yscale("log")
        if log_x:
            ax.set_xscale("log")
        ax.set_xlabel(xlabel)
        ax.grid(True, which="both", alpha=0.3)
    if log_x:
        flam.set_xscale("log")
    ax_t.set_ylabel("time of subspace_id [s] (solid)")
    ax_m.set_ylabel("memory [MiB]")
    lines = ax_t.get_legend_handles_labels()
    extra = flam.get_legend_handles_labels()
    ax_t.legend(lines[0] + extra[0], lines[1] + extra[1], fontsize=7, loc="upper left")
    ax_m.legend(fontsize=7, loc="upper left")


def complexity_figure(points: list[dict], x: list[float], methods: tuple[str, ...], xlabel: str, title: str,
                      log_x: bool, path: Path) -> Path:
    plt = pyplot()

    fig, (ax_t, ax_m) = plt.subplots(1, 2, figsize=(13, 4.8))
    _plot_panel(ax_t, ax_m, x, points, methods, xlabel, log_x)
    ax_t.set_title("computational complexity")
    ax_m.set_title("memory")
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def main(argv: list[str] | None = None) -> dict:
    parser = ScriptParser(__doc__, __file__, quick="fewer points, N up to 3e4, best of 2")
    args = parser.parse_args(argv)
    methods = METHODS if gram_available() else ("hankel",)
    sizes = (1, 2, 4, 6, 8, 10) if args.quick else (1, 2, 3, 4, 5, 6, 7, 8, 9, 10)
    lengths = (1000, 3000, 10_000, 30_000) if args.quick else (1000, 2000, 5000, 10_000, 20_000, 50_000, 100_000)
    repeats = 2 if args.quick else 3
    run_point(2, 2, 500, methods, 1)  # warm-up: imports and the simulation kernel's compilation

    by_size = [run_point(k, k, 10_000, methods, repeats) for k in sizes]
    by_length = [run_point(10, 10, n, methods, repeats) for n in lengths]
    figures = [
        complexity_figure(by_size, [2 * k for k in sizes], methods, "number of inputs + outputs m + l (m = l)",
                          "Seed Fig. 13 measured: 10th-order system, N = 10^4, horizon i = 12", False,
                          args.output / "complexity_memory_vs_channels.png"),
        complexity_figure(by_length, list(lengths), methods, "number of samples N",
                          "Seed Fig. 14 measured: 10th-order system, 10 inputs, 10 outputs, horizon i = 12", True,
                          args.output / "complexity_memory_vs_samples.png"),
    ]
    largest = by_length[-1]
    summary = {
        "methods": list(methods),
        "gram_available": "gram" in methods,
        "order": ORDER,
        "horizon": HORIZON,
        "blas_threads": os.environ["OPENBLAS_NUM_THREADS"],
        "figures": [os.path.relpath(f) for f in figures],
        "by_channels": [_compact(p, methods) for p in by_size],
        "by_samples": [_compact(p, methods) for p in by_length],
        "largest": {"N": largest["N"], "m": 10, "l": 10, "P": largest["P"]}
        | {f"{m}_seconds": round(largest[m]["seconds"], 4) for m in methods}
        | {f"{m}_peak_MiB": round(largest[m]["peak_bytes"] / 2**20, 2) for m in methods},
    }
    if "gram" in methods:
        summary["largest"]["speedup"] = round(largest["hankel"]["seconds"] / largest["gram"]["seconds"], 2)
        summary["largest"]["memory_ratio"] = round(largest["hankel"]["peak_bytes"] / largest["gram"]["peak_bytes"], 1)
    print_headline(summary)
    return summary


def _compact(point: dict, methods: tuple[str, ...]) -> dict:
    out = {"m": point["m"], "l": point["l"], "N": point["N"], "P": point["P"]}
    for m in methods:
        out[f"{m}_s"] = round(point[m]["seconds"], 4)
        out[f"{m}_peak_MiB"] = round(point[m]["peak_bytes"] / 2**20, 3)
        rss = point[m]["rss_growth_bytes"]
        out[f"{m}_rss_MiB"] = None if rss is None else round(rss / 2**20, 2)
    if "max_pole_difference" in point:
        out["max_pole_difference"] = point["max_pole_difference"]
    return out


if __name__ == "__main__":
    main()
